//! A novelty job: `stackplay novelty` (one experiment or a suite) on a worker thread. Its
//! feed fills in as each repetition finishes: verdicts and D per object, the dev-test
//! confusion, the embeddings projected to 2-D; the dataset's CCA table; the final results.

use std::path::PathBuf;
use std::sync::Arc;

use super::{Control, Feed, JobEnd, JobKind, Jobs};
use crate::analysis::cca::{CcaTable, cca_table};
use crate::dataset::Dataset;
use crate::dataset::encode::FeatureSet;
use crate::novelty::experiment::{
    DecisionRule, ExperimentResult, ExperimentSpec, NoveltyError, RepVerdict, run_experiments,
    write_all_outputs,
};
use crate::novelty::request::NoveltyRequest;
use crate::observe::reports::EmbeddingRow;
use crate::observe::{Observer, Observers, Report};

/// One finished repetition, as the panel shows it.
#[derive(Debug, Clone)]
pub struct LiveRep {
    pub rep: usize,
    /// Per object, in dataset order.
    pub verdicts: Vec<RepVerdict>,
    /// Dev-test confusion (rows: true class, columns: predicted).
    pub confusion: Vec<Vec<usize>>,
}

/// One embedding projected on the first two principal components.
#[derive(Debug, Clone, Copy)]
pub struct ScatterPoint {
    /// Object index in the dataset.
    pub object: usize,
    pub episode: u32,
    pub xy: [f64; 2],
}

/// One experiment of the job.
#[derive(Debug, Clone)]
pub struct ExperimentView {
    pub name: String,
    pub known: Vec<String>,
    pub features: FeatureSet,
    /// The fixed T on D the strip plot marks (`None` where T is calibrated or another
    /// rule decides).
    pub threshold: Option<f64>,
    pub reps: usize,
    /// Repetitions finished so far, in the order they finished.
    pub done: Vec<LiveRep>,
    /// The latest finished repetition's embeddings, projected.
    pub scatter: Vec<ScatterPoint>,
    /// The whole result, once the experiment is done.
    pub result: Option<ExperimentResult>,
}

/// What the novelty panel draws.
#[derive(Debug, Default)]
pub struct NoveltyFeed {
    pub title: String,
    /// Object names in dataset order.
    pub objects: Vec<String>,
    /// The dataset's first canonical correlations (or why there are none).
    pub cca: Option<Result<CcaTable, String>>,
    pub experiments: Vec<ExperimentView>,
    pub epochs_done: u64,
    pub epochs_total: u64,
    /// Where the results were written, once they are.
    pub written: Option<PathBuf>,
}

struct NoveltyObserver {
    feed: Feed<NoveltyFeed>,
    control: Control,
}

impl Observer for NoveltyObserver {
    fn report(&self, report: &Report<'_>) {
        match report {
            Report::CnnEpoch { units, .. } => super::read(&self.feed).epochs_done += *units as u64,
            Report::NoveltyRep(r) => {
                let scatter = project(r.embeddings);
                let mut f = super::read(&self.feed);
                if let Some(x) = f.experiments.iter_mut().find(|x| x.name == r.experiment) {
                    x.done.push(LiveRep {
                        rep: r.rep,
                        verdicts: r.verdicts.clone(),
                        confusion: r.confusion.to_vec(),
                    });
                    x.scatter = scatter;
                }
            }
            _ => return,
        }
        self.control.wait_while_paused();
    }

    fn should_stop(&self) -> bool {
        self.control.stop.is_raised()
    }
}

/// Embeddings projected on their own first two principal components (none where they
/// have fewer than two dimensions).
pub fn project(rows: &[EmbeddingRow]) -> Vec<ScatterPoint> {
    let values: Vec<f32> = rows.iter().flat_map(|e| e.values.clone()).collect();
    let dim = rows.first().map_or(0, |e| e.values.len());
    if dim < 2 {
        return Vec::new();
    }
    let xy = crate::analysis::pca::project(&values, dim, 2);
    rows.iter()
        .zip(xy.chunks_exact(2))
        .map(|(e, p)| ScatterPoint {
            object: e.object,
            episode: e.episode,
            xy: [f64::from(p[0]), f64::from(p[1])],
        })
        .collect()
}

fn view(spec: &ExperimentSpec) -> ExperimentView {
    ExperimentView {
        name: spec.name.clone(),
        known: spec.known.clone(),
        features: spec.features,
        threshold: (spec.rule == DecisionRule::Paper && spec.calibration.is_none())
            .then_some(spec.threshold),
        reps: spec.reps,
        done: Vec::new(),
        scatter: Vec::new(),
        result: None,
    }
}

/// Starts the novelty run `cmd`, writing (with `out`) what `stackplay novelty --out` writes.
pub fn start(jobs: &mut Jobs, cmd: &NoveltyRequest) -> Result<(), String> {
    let mut cmd = cmd.clone();
    // the panel draws every episode's embedding
    cmd.keep_embeddings = true;
    cmd.threads = super::worker_threads();
    let (specs, _) = cmd.specs().map_err(|e| e.to_string())?;
    let feed = Arc::clone(&jobs.novelty);
    let recorder = jobs.recorder();
    *super::read(&feed) = NoveltyFeed {
        title: format!(
            "{}: {} ({} reps, {} encoder, rule {}, T = {}, {} protocol, seed {})",
            cmd.dataset.display(),
            cmd.suite.as_ref().map_or_else(
                || format!("known {}", cmd.known.join(", ")),
                |s| format!("suite {s}")
            ),
            cmd.reps,
            cmd.encoder.name(),
            cmd.rule,
            specs
                .first()
                .map_or_else(String::new, |s| s.threshold_choice().to_string()),
            cmd.protocol.name(),
            cmd.seed
        ),
        experiments: specs.iter().map(view).collect(),
        epochs_total: specs.iter().map(|s| (s.reps * s.epochs) as u64).sum(),
        ..NoveltyFeed::default()
    };
    jobs.start(JobKind::Novelty, move |control| {
        let ds = match Dataset::load(&cmd.dataset) {
            Ok(ds) => ds,
            Err(e) => return JobEnd::failed(format!("novelty run failed: {e}")),
        };
        {
            let mut f = super::read(&feed);
            f.objects = ds.objects.iter().map(|o| o.name.clone()).collect();
            f.cca = Some(cca_table(&ds, 1000, 1).map_err(|e| e.to_string()));
        }
        if let Some(r) = &recorder {
            r.log_dataset(&ds);
        }
        let observer = NoveltyObserver {
            feed: Arc::clone(&feed),
            control: control.clone(),
        };
        let mut observers = Observers(vec![&observer]);
        if let Some(r) = &recorder {
            observers.0.push(r);
        }
        let results = run_experiments(&ds, &specs, &observers, |r| {
            if let Some(rec) = &recorder {
                rec.log_experiment(r);
            }
            let mut f = super::read(&feed);
            if let Some(x) = f.experiments.iter_mut().find(|x| x.name == r.name) {
                x.result = Some(r.clone());
            }
        });
        let out = cmd.out.clone();
        let written = results.and_then(|rs| {
            if let Some(dir) = &out {
                write_all_outputs(&rs, dir)?;
            }
            Ok(rs)
        });
        let rs = match written {
            Ok(rs) => rs,
            Err(NoveltyError::Stopped) => {
                return JobEnd::stopped("novelty run stopped; nothing written".to_owned());
            }
            Err(e) => return JobEnd::failed(format!("novelty run failed: {e}")),
        };
        super::read(&feed).written = out.clone();
        let mean: Vec<String> = rs
            .iter()
            .map(|r| format!("{} {:.2}", r.name, r.mean_accuracy))
            .collect();
        let place = out.map_or_else(String::new, |d| format!("; written to {}", d.display()));
        JobEnd::finished(format!(
            "novelty ({} encoder): mean accuracy {}{place}",
            cmd.encoder.name(),
            mean.join(", ")
        ))
    })
}
