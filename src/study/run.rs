//! The study's stages, in order: train, evaluate, compare (CCA), detect novelty, import
//! and compare with VoxSim, sweep the threshold, write the report. Everything is written
//! into a hidden folder beside `out` that is swapped in as `out` at the very end, so an
//! interrupted or failed study leaves no `out` at all.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::outputs::Outputs;
use super::plan::{PairTable, PolicySpec, Sizes, Study};
pub use super::steps::experiment_template;
use super::steps::{experiment_error, stage};
use super::summary::{
    DatasetSummary, ExperimentSummary, PolicySummary, Summary, average_tables, judge_findings,
    threshold_sweep,
};
use super::{StudyError, figures, report};
use crate::agents::stacking::{
    EvalJob, REWARD_SCALE, ScenePolicy, TrainJob, TrainOutcome, TrainPlan, TrainStart,
    check_records, train_preset,
};
use crate::agents::td3::Algorithm;
use crate::analysis::fingerprint::Fingerprint;
use crate::dataset::Dataset;
use crate::novelty::experiment::{
    EncoderKind, ExperimentResult, ExperimentSpec, Protocol, run_experiments,
};
use crate::novelty::suite::Suite;
use crate::observe::{Observer, Report};
use crate::recording::{Context, Recorder};
use crate::scene::Scene;
use crate::sim::episodes::{RunSpec, run_episodes};

/// How to run a study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// The report folder to create (it must not exist).
    pub out: PathBuf,
    /// Seed of training, evaluation and the classifiers.
    pub seed: u64,
    /// Novelty repetitions (default: the study's, or its quick ones).
    pub reps: Option<usize>,
    /// The study's reduced sizes.
    pub quick: bool,
    /// A folder of original VoxSim CSV files to import and compare with.
    pub voxsim: Option<PathBuf>,
}

/// Runs `study`, reporting stages and their work to `observer` (which can stop it), and
/// returns the summary written to `<out>/summary.json`.
pub fn run_study(
    study: &Study,
    opts: &StudyOptions,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
) -> Result<Summary, StudyError> {
    let started = Instant::now();
    let inputs: Vec<&Path> = opts.voxsim.iter().map(PathBuf::as_path).collect();
    crate::fsutil::check_out_dir(&opts.out, &inputs)?;
    let timer = StageTimer::default();
    let observers = crate::observe::Observers(vec![observer, &timer]);
    let mut summary = None;
    crate::fsutil::write_dir_atomic(&opts.out, |dir| {
        summary = Some(stages(
            study,
            opts,
            recorder,
            &observers,
            dir,
            (started, &timer),
        )?);
        Ok::<(), StudyError>(())
    })?;
    summary.ok_or(StudyError::Stopped)
}

/// When each stage began, from the stage reports.
#[derive(Default)]
struct StageTimer(std::sync::Mutex<Vec<(String, Instant)>>);

impl Observer for StageTimer {
    fn report(&self, report: &Report<'_>) {
        if let (Report::Stage { name, .. }, Ok(mut v)) = (report, self.0.lock()) {
            v.push(((*name).to_owned(), Instant::now()));
        }
    }
}

impl StageTimer {
    /// Seconds of each stage, in order, the last one up to now.
    fn seconds(&self) -> Vec<(String, f64)> {
        let Ok(v) = self.0.lock() else {
            return Vec::new();
        };
        let now = Instant::now();
        v.iter()
            .enumerate()
            .map(|(i, (name, t))| {
                let end = v.get(i + 1).map_or(now, |n| n.1);
                (name.clone(), end.duration_since(*t).as_secs_f64())
            })
            .collect()
    }
}

/// What the policy stages leave: each policy's summary and training curve, and the
/// datasets of those evaluated.
struct Played {
    policies: BTreeMap<String, PolicySummary>,
    training: Vec<(String, Vec<f64>)>,
    datasets: Vec<(String, Dataset)>,
}

/// Trains every policy of the study and evaluates those marked for it.
fn play(
    study: &Study,
    opts: &StudyOptions,
    sz: Sizes,
    dir: &Path,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
) -> Result<Played, StudyError> {
    let mut played = Played {
        policies: BTreeMap::new(),
        training: Vec::new(),
        datasets: Vec::new(),
    };
    for p in &study.file.policies {
        let scene = Scene::load(&study.resolve(&p.scene))?;
        let out = dir.join("policies").join(&p.name);
        let job = (p, &scene, opts.seed, sz);
        let trained = train_policy(study, job, &out, recorder, observer)?;
        played.training.push((p.name.clone(), trained.curve));
        played.policies.insert(p.name.clone(), trained.summary);
        if p.evaluate {
            let run = (&trained.policy, opts.seed, sz.timesteps);
            let ds = evaluate_policy(p, &scene, run, &out, recorder, observer)?;
            ds.write(&dir.join("datasets").join(&p.name))?;
            played.datasets.push((p.name.clone(), ds));
        }
    }
    Ok(played)
}

/// The VoxSim logs imported for a study: their dataset name, the dataset, the folder.
type Voxsim = (String, Dataset, PathBuf);

/// Per dataset, its summary and the suite's results.
type Judged = (
    BTreeMap<String, DatasetSummary>,
    Vec<(String, Vec<ExperimentResult>)>,
);

/// Runs the suite with `encoder` on each of our datasets (the study's protocol) and on the
/// VoxSim logs (their protocol, every epoch, as the notebooks ran them).
#[allow(clippy::too_many_arguments)]
fn judge_datasets<'a>(
    study: &Study,
    (opts, sz): (&StudyOptions, Sizes),
    suite: &Suite,
    encoder: EncoderKind,
    datasets: impl IntoIterator<Item = &'a (String, Dataset)>,
    voxsim: Option<&Voxsim>,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
) -> Result<Judged, StudyError> {
    let template = ExperimentSpec {
        encoder,
        ..experiment_template(sz, study.file.threshold, opts.seed)
    };
    let mut runs: Vec<(&str, &Dataset, Protocol, Option<f32>, String)> = datasets
        .into_iter()
        .map(|(n, d)| {
            let source = format!("policy {n}");
            (n.as_str(), d, study.file.protocol, sz.until_loss, source)
        })
        .collect();
    if let Some((name, ds, dir)) = voxsim {
        let source = format!("VoxSim logs {}", dir.display());
        runs.push((name.as_str(), ds, study.file.voxsim_protocol, None, source));
    }
    let mut summaries = BTreeMap::new();
    let mut results = Vec::new();
    for (name, ds, protocol, until_loss, source) in runs {
        let spec = ExperimentSpec {
            protocol,
            until_loss,
            ..template.clone()
        };
        let (s, r) = novelty(name, ds, suite, &spec, recorder, observer)?;
        summaries.insert(
            name.to_owned(),
            DatasetSummary {
                source,
                protocol,
                ..s
            },
        );
        results.push((name.to_owned(), r));
    }
    Ok((summaries, results))
}

/// Each of our datasets' behavioural fingerprint against the VoxSim logs (none without them).
fn fingerprints(
    datasets: &[(String, Dataset)],
    voxsim: Option<&Voxsim>,
) -> Result<BTreeMap<String, Fingerprint>, StudyError> {
    let mut out = BTreeMap::new();
    if let Some((vname, vds, _)) = voxsim {
        for (n, ds) in datasets {
            let fp = crate::analysis::fingerprint::fingerprint((ds, n), &[], Some((vds, vname)))?;
            out.insert(n.clone(), fp);
        }
    }
    Ok(out)
}

fn stages(
    study: &Study,
    opts: &StudyOptions,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
    dir: &Path,
    (started, timer): (Instant, &StageTimer),
) -> Result<Summary, StudyError> {
    let sz = study.sizes(opts.quick, opts.reps);
    let suite = Suite::load(&study.resolve(&study.file.suite))?;
    let voxsim = opts.voxsim.as_deref().map(import_voxsim_logs).transpose()?;
    let played = play(study, opts, sz, dir, recorder, observer)?;
    let datasets = played.datasets;
    let (summaries, results) = judge_datasets(
        study,
        (opts, sz),
        &suite,
        EncoderKind::Cnn,
        &datasets,
        voxsim.as_ref(),
        recorder,
        observer,
    )?;
    let ours: Vec<&PairTable> = datasets
        .iter()
        .filter_map(|(n, _)| summaries.get(n).map(|s| &s.cca))
        .collect();
    let cca_average = average_tables(&ours);
    let fingerprints = fingerprints(&datasets, voxsim.as_ref())?;
    let threshold_sweep = results
        .iter()
        .map(|(n, rs)| {
            let per: BTreeMap<String, Vec<[f64; 2]>> = rs
                .iter()
                .map(|r| (r.name.clone(), threshold_sweep(r, &study.file.sweep)))
                .collect();
            (n.clone(), per)
        })
        .collect();
    let (findings, findings_per_dataset) = findings(study, &results);
    let curricula =
        super::beyond_runs::curricula(study, (opts.quick, opts.seed), sz, &datasets, observer)?;
    let beyond = super::beyond_runs::beyond_experiments(study, sz, opts.seed, &datasets, observer)?;
    let mut encoders = BTreeMap::new();
    let only_on = study.encoders_only_on(opts.quick);
    for &encoder in study
        .file
        .encoders
        .iter()
        .filter(|e| **e != EncoderKind::Cnn)
    {
        let (summaries, _) = judge_datasets(
            study,
            (opts, sz),
            &suite,
            encoder,
            datasets
                .iter()
                .filter(|(n, _)| only_on.is_none_or(|on| on.contains(n))),
            voxsim.as_ref().filter(|_| only_on.is_none()),
            None,
            observer,
        )?;
        encoders.insert(encoder.name().to_owned(), summaries);
    }
    let summary = Summary {
        seconds: 0.0,
        stage_seconds: Vec::new(),
        seed: opts.seed,
        quick: opts.quick,
        reps: sz.reps,
        threshold: study.file.threshold,
        epochs: sz.epochs,
        until_loss: sz.until_loss,
        policies: played.policies,
        datasets: summaries,
        cca_average,
        cca_paper: study.file.paper_cca.clone(),
        threshold_sweep,
        findings,
        findings_per_dataset,
        curricula,
        beyond,
        encoders,
        fingerprints,
    };
    stage(observer, "report", 1)?;
    let mut outputs = Outputs {
        summary,
        training: played.training,
        datasets,
        results,
        suite,
        voxsim: voxsim.map(|v| v.0),
        study_curriculum: study.file.curriculum.clone(),
        beyond_beside: study.file.beyond.as_ref().map(|b| b.beside.clone()),
    };
    let figs = figures::draw_all(&outputs, &dir.join("figures"))?;
    outputs.summary.seconds = started.elapsed().as_secs_f64();
    outputs.summary.stage_seconds = timer.seconds();
    let md = report::markdown(&outputs, &figs);
    write(&dir.join("report.md"), md.as_bytes())?;
    let json = serde_json::to_vec_pretty(&outputs.summary).map_err(StudyError::Json)?;
    write(&dir.join("summary.json"), &json)?;
    Ok(outputs.summary)
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), StudyError> {
    crate::fsutil::write_file_atomic(path, bytes).map_err(|e| StudyError::io(path, e))
}

fn import_voxsim_logs(dir: &Path) -> Result<Voxsim, StudyError> {
    let prefix = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ds = crate::dataset::voxsim::import_voxsim(dir, &prefix)?;
    if ds.objects.is_empty() {
        return Err(StudyError::NoVoxsim(dir.to_path_buf()));
    }
    Ok((format!("voxsim-{prefix}"), ds, dir.to_path_buf()))
}

/// A trained policy: its summary, its training curve, and the policy loaded for acting.
pub struct Trained {
    /// How it does.
    pub summary: PolicySummary,
    /// Reward of each training episode.
    pub curve: Vec<f64>,
    /// The policy, loaded for acting.
    pub policy: ScenePolicy,
}

/// Trains policy `p` of `study` on `scene` from `seed` into the folder `out`, then checks
/// it for the study's `check_episodes` episodes.
pub fn train_policy(
    study: &Study,
    (p, scene, seed, sz): (&PolicySpec, &Scene, u64, Sizes),
    out: &Path,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
) -> Result<Trained, StudyError> {
    let plan = TrainPlan::new(scene, &p.preset, Algorithm::Td3, sz.train_steps)?;
    stage(observer, &format!("train {}", p.name), plan.steps)?;
    let hooks = crate::recording::hooks(recorder, Context::Train);
    let job = TrainJob {
        scene,
        plan: &plan,
        seed,
        out,
        start: TrainStart::Fresh,
        hooks: &hooks,
    };
    let meta = match train_preset(job, observer)? {
        TrainOutcome::Finished(meta) => meta,
        TrainOutcome::Stopped { .. } => return Err(StudyError::Stopped),
    };
    let curve: Vec<f64> = meta
        .curve
        .episode_rewards
        .iter()
        .map(|r| f64::from(*r / REWARD_SCALE))
        .collect();
    let last = &curve[curve.len().saturating_sub(20)..];
    let policy = ScenePolicy::load(out, scene)?;
    let run = RunSpec {
        scene,
        theme: &plan.theme,
        seed,
        hooks: &hooks,
    };
    let episodes = study.file.check_episodes;
    let records = run_episodes(run, episodes, |s| policy.actor(s), observer)?;
    let check = check_records(scene, &plan.theme.pred, &records);
    let summary = PolicySummary {
        scene: study.resolve(&p.scene).display().to_string(),
        preset: p.preset.clone(),
        steps: meta.steps,
        final_mean_reward: crate::analysis::stats::mean(last),
        mean_abs_action_error: check.mean_abs_action_error,
        stacked_fraction: check.stacked_fraction,
    };
    Ok(Trained {
        summary,
        curve,
        policy,
    })
}

/// Lets `policy` (trained for `p`, kept in `policy_dir`) play `timesteps` attempts with
/// each theme, from `seed`, giving its dataset.
pub fn evaluate_policy(
    p: &PolicySpec,
    scene: &Scene,
    (policy, seed, timesteps): (&ScenePolicy, u64, usize),
    policy_dir: &Path,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
) -> Result<Dataset, StudyError> {
    stage(
        observer,
        &format!("evaluate {}", p.name),
        (timesteps * scene.file.themes.len()) as u64,
    )?;
    let hooks = crate::recording::hooks(recorder, Context::Eval);
    let job = EvalJob {
        scene,
        policy,
        policy_dir,
        objects: &[],
        attempts: timesteps,
        seed,
        hooks: &hooks,
    };
    let ds = crate::agents::stacking::evaluate(job, observer)?;
    if let Some(r) = recorder {
        r.log_dataset(&ds);
    }
    Ok(ds)
}

/// The dataset's table of first canonical correlations between its objects.
pub fn cca_of(ds: &Dataset) -> Result<PairTable, StudyError> {
    let t = crate::analysis::cca::cca_table(ds, 1000, 1)?;
    Ok(PairTable {
        objects: t.objects,
        first: t.first,
    })
}

type Novelty = (DatasetSummary, Vec<ExperimentResult>);

fn novelty(
    name: &str,
    ds: &Dataset,
    suite: &Suite,
    template: &ExperimentSpec,
    recorder: Option<&Recorder>,
    observer: &dyn Observer,
) -> Result<Novelty, StudyError> {
    let specs = suite.specs(template);
    let epochs: usize = specs.iter().map(|s| s.reps * s.epochs).sum();
    let label = match template.encoder {
        EncoderKind::Cnn => format!("novelty {name}"),
        other => format!("novelty {name} ({other})"),
    };
    stage(observer, &label, epochs as u64)?;
    let cca = cca_of(ds)?;
    // the first experiment keeps its embeddings for the scatter figure
    let specs: Vec<ExperimentSpec> = specs
        .into_iter()
        .enumerate()
        .map(|(i, spec)| ExperimentSpec {
            keep_embeddings: i == 0,
            ..spec
        })
        .collect();
    let mut experiments = BTreeMap::new();
    let results = run_experiments(ds, &specs, observer, |r| {
        if let Some(rec) = recorder {
            rec.log_experiment(r);
        }
        experiments.insert(
            r.name.clone(),
            ExperimentSummary::of(r, suite.entry(&r.name)),
        );
    })
    .map_err(|e| experiment_error(name, e))?;
    let episodes = ds
        .objects
        .iter()
        .map(|o| (o.name.clone(), o.episode_count()))
        .collect();
    let summary = DatasetSummary {
        source: String::new(),
        protocol: template.protocol,
        episodes,
        cca,
        experiments,
    };
    Ok((summary, results))
}

fn findings(
    study: &Study,
    results: &[(String, Vec<ExperimentResult>)],
) -> super::summary::Findings {
    let per_dataset: Vec<(String, Vec<ExperimentSummary>)> = results
        .iter()
        .map(|(n, rs)| {
            (
                n.clone(),
                rs.iter().map(|r| ExperimentSummary::of(r, None)).collect(),
            )
        })
        .collect();
    judge_findings(&study.file.findings, &study.file.findings_on, &per_dataset)
}
