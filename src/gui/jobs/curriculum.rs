//! A curriculum job: `stackplay curriculum` on a worker thread. Its feed fills in as each
//! stage of each repetition ends: the verdict and the embeddings of every object met so
//! far, projected to 2-D; then the whole result.

use std::path::PathBuf;
use std::sync::Arc;

use super::novelty::{ScatterPoint, project};
use super::{Control, Feed, JobEnd, JobKind, Jobs};
use crate::dataset::Dataset;
use crate::novelty::curriculum::{
    CurriculumRequest, CurriculumResult, CurriculumSpec, run_curriculum, total_epochs, write_result,
};
use crate::novelty::experiment::NoveltyError;
use crate::observe::{Observer, Observers, Report};

/// One stage of one repetition, as the curriculum tab shows it.
#[derive(Debug, Clone)]
pub struct StageView {
    /// The order, its candidates joined by `-`.
    pub order: String,
    pub rep: usize,
    /// 0 for the start classes, then 1, 2, .. per candidate.
    pub stage: usize,
    /// The verdict in words (`None` at stage 0).
    pub verdict: Option<String>,
    /// The embeddings of every object met so far, on this stage's own principal components.
    pub scatter: Vec<ScatterPoint>,
}

/// What the curriculum tab draws.
#[derive(Debug, Default)]
pub struct CurriculumFeed {
    pub title: String,
    /// Object names in dataset order (the scatter points index them).
    pub objects: Vec<String>,
    /// The start classes.
    pub start: Vec<String>,
    /// The orders, each its candidates joined by `-`, in the spec's order.
    pub orders: Vec<String>,
    /// Candidates per order.
    pub candidates: usize,
    pub reps: usize,
    /// Stages ended so far, in the order they ended.
    pub stages: Vec<StageView>,
    pub epochs_done: u64,
    pub epochs_total: u64,
    /// The whole result, once the curriculum is done.
    pub result: Option<CurriculumResult>,
    /// Where the result was written, once it is.
    pub written: Option<PathBuf>,
}

struct CurriculumObserver {
    feed: Feed<CurriculumFeed>,
    control: Control,
}

impl Observer for CurriculumObserver {
    fn report(&self, report: &Report<'_>) {
        match report {
            Report::CnnEpoch { units, .. } => super::read(&self.feed).epochs_done += *units as u64,
            Report::CurriculumStage(s) => {
                let view = StageView {
                    order: s.order.to_owned(),
                    rep: s.rep,
                    stage: s.stage,
                    verdict: s.verdict.clone(),
                    scatter: project(&s.embeddings),
                };
                super::read(&self.feed).stages.push(view);
            }
            _ => return,
        }
        self.control.wait_while_paused();
    }

    fn should_stop(&self) -> bool {
        self.control.stop.is_raised()
    }
}

/// Starts the curriculum `req`, writing (with `out`) what `stackplay curriculum --out`
/// writes. The dataset is read, and the request checked against it, on the job's thread
/// (a bad request ends the job with the CLI's message).
pub fn start(jobs: &mut Jobs, req: &CurriculumRequest) -> Result<(), String> {
    let mut req = req.clone();
    req.threads = super::worker_threads();
    let feed = Arc::clone(&jobs.curriculum);
    let recorder = jobs.recorder();
    *super::read(&feed) = CurriculumFeed {
        title: format!("{}: reading the dataset", req.dataset.display()),
        ..CurriculumFeed::default()
    };
    jobs.start(JobKind::Curriculum, move |control| {
        let loaded = Dataset::load(&req.dataset)
            .map_err(|e| e.to_string())
            .and_then(|ds| Ok((req.spec(&ds).map_err(|e| e.to_string())?, ds)));
        let (spec, ds) = match loaded {
            Ok(both) => both,
            Err(e) => return JobEnd::failed(format!("curriculum not started: {e}")),
        };
        *super::read(&feed) = feed_for(&req, &spec, &ds);
        if let Some(r) = &recorder {
            r.log_dataset(&ds);
        }
        let observer = CurriculumObserver {
            feed: Arc::clone(&feed),
            control: control.clone(),
        };
        let mut observers = Observers(vec![&observer]);
        if let Some(r) = &recorder {
            observers.0.push(r);
        }
        let result = run_curriculum(&ds, &spec, &observers).and_then(|r| {
            if let Some(dir) = &req.out {
                write_result(&r, dir)?;
            }
            Ok(r)
        });
        let r = match result {
            Ok(r) => r,
            Err(NoveltyError::Stopped) => {
                return JobEnd::stopped("curriculum stopped; nothing written".to_owned());
            }
            Err(e) => return JobEnd::failed(format!("curriculum failed: {e}")),
        };
        let lines: Vec<String> = r
            .orders
            .iter()
            .map(|o| format!("{} {:.2}", o.order.join("-"), o.accuracy))
            .collect();
        let mut f = super::read(&feed);
        f.result = Some(r);
        f.written = req.out.clone();
        let place = req
            .out
            .as_ref()
            .map_or_else(String::new, |d| format!("; written to {}", d.display()));
        JobEnd::finished(format!(
            "curriculum: verdicts right {}{place}",
            lines.join(", ")
        ))
    })
}

/// The feed of a curriculum about to run: its title and the shape of what it will show.
fn feed_for(req: &CurriculumRequest, spec: &CurriculumSpec, ds: &Dataset) -> CurriculumFeed {
    CurriculumFeed {
        title: format!(
            "{}: start {} ({} orders, {} reps, {}, {} encoder, T = {}, {} protocol, seed {})",
            req.dataset.display(),
            spec.start.join(", "),
            spec.orders.len(),
            spec.reps,
            spec.strategy.name(),
            spec.encoder.name(),
            spec.threshold,
            spec.protocol.name(),
            spec.seed
        ),
        objects: ds.objects.iter().map(|o| o.name.clone()).collect(),
        start: spec.start.clone(),
        orders: spec.orders.iter().map(|o| o.join("-")).collect(),
        candidates: spec.orders.first().map_or(0, Vec::len),
        reps: spec.reps,
        epochs_total: total_epochs(spec),
        ..CurriculumFeed::default()
    }
}
