//! Running one unit (`stackplay sweep run DIR --unit K`): it reads only its inputs' output
//! folders and writes only its own, whole (a hidden folder swapped in at the end), with a
//! manifest of its files' hashes and of its inputs' manifests. A unit whose outputs are
//! complete and current is skipped; one whose inputs are missing fails with the list of
//! what it waits for; one run by another process (its lock, `DIR/locks/<id>.lock`) is refused.

use std::collections::BTreeMap;
use std::path::Path;

use super::SweepError;
use super::lock::{LOCKS_WORK, Lock};
use super::outputs::{
    EvalOutput, Failure, Manifest, NoveltyOutput, TrainOutput, failure_path, hash_tree,
    read_manifest, temporaries, unit_dir, verify, write_json, write_ron,
};
use super::plan::{Plan, Stage, Unit, Work};
use crate::dataset::Dataset;
use crate::observe::Observer;
use crate::scene::Scene;
use crate::study::plan::PolicySpec;
use crate::study::run::{cca_of, evaluate_policy, experiment_template, train_policy};
use crate::study::summary::{ExperimentSummary, threshold_sweep};

/// What running a unit came to.
#[derive(Debug, Clone, PartialEq)]
pub enum Ran {
    /// Its outputs were complete already.
    Skipped,
    /// It ran and wrote its outputs.
    Done,
}

/// Runs `unit` of `plan` in `dir`, unless its outputs are complete (for the merge: and
/// every input still is), holding the unit's lock throughout (refused while another
/// process holds it) and first removing what a stopped run of it left. A failure is
/// recorded under `DIR/failed/` with `log`, where the unit's output goes, for `sweep status`.
pub fn run_unit(
    plan: &Plan,
    dir: &Path,
    unit: &Unit,
    log: &str,
    observer: &dyn Observer,
) -> Result<Ran, SweepError> {
    let _lock = Lock::unit(dir, &unit.id)?;
    if LOCKS_WORK {
        // nobody else runs this unit: what a stopped run of it left can go
        super::status::remove_all(&temporaries(dir, unit));
    }
    if is_done(plan, dir, unit) {
        return Ok(Ran::Skipped);
    }
    // the merge names its missing and corrupt inputs itself
    let missing: Vec<String> = unit
        .inputs
        .iter()
        .filter(|i| unit.stage != Stage::Merge && !input_done(plan, dir, i))
        .cloned()
        .collect();
    if !missing.is_empty() {
        return Err(SweepError::Waiting {
            unit: unit.id.clone(),
            missing,
        });
    }
    let failed = failure_path(dir, &unit.id);
    let _ = std::fs::remove_file(&failed);
    let result = execute(plan, dir, unit, observer);
    if let Err(e) = &result {
        let record = Failure {
            error: e.to_string(),
            log: log.to_owned(),
        };
        if let Ok(bytes) = serde_json::to_vec_pretty(&record) {
            // the error itself is what the caller reports; the record only helps `status`
            let _ = crate::fsutil::write_file_atomic(&failed, &bytes);
        }
    }
    result.map(|()| Ran::Done)
}

/// Whether `unit`'s outputs are complete and current; the merge's also re-checks every
/// input's outputs against its manifest.
fn is_done(plan: &Plan, dir: &Path, unit: &Unit) -> bool {
    verify(dir, unit).is_ok()
        && (unit.stage != Stage::Merge || super::merge::check_complete(plan, dir).is_ok())
}

/// Whether input `id` of a unit is done.
fn input_done(plan: &Plan, dir: &Path, id: &str) -> bool {
    plan.unit(id).is_some_and(|u| verify(dir, u).is_ok())
}

/// Each input's manifest digest, as the unit reads it.
fn input_digests(dir: &Path, unit: &Unit) -> Result<BTreeMap<String, String>, SweepError> {
    unit.inputs
        .iter()
        .map(|i| -> Result<(String, String), SweepError> {
            let m = read_manifest(dir, i).map_err(|e| SweepError::Waiting {
                unit: unit.id.clone(),
                missing: vec![format!("{i} ({e})")],
            })?;
            Ok((i.clone(), m.digest()))
        })
        .collect()
}

fn execute(
    plan: &Plan,
    dir: &Path,
    unit: &Unit,
    observer: &dyn Observer,
) -> Result<(), SweepError> {
    let started = std::time::Instant::now();
    let out = unit_dir(dir, &unit.id);
    // a unit's folder is filled under a hidden name, its manifest last, then swapped in
    let filled = |fill: &dyn Fn(&Path) -> Result<(), SweepError>| {
        let inputs = input_digests(dir, unit)?;
        crate::fsutil::write_dir_atomic(&out, |tmp| {
            fill(tmp)?;
            write_manifest(tmp, &unit.id, inputs, started)
        })
    };
    match &unit.work {
        Work::Train { policy, scene } => {
            filled(&|tmp| train(plan, unit, (policy, scene), tmp, observer))
        }
        Work::Eval {
            policy,
            scene,
            train,
        } => {
            let train_dir = unit_dir(dir, train);
            filled(&|tmp| eval(plan, unit, (policy, scene), &train_dir, tmp, observer))
        }
        Work::Novelty { .. } => filled(&|tmp| novelty(plan, dir, unit, tmp, observer)),
        // the merge writes into the plan folder itself, each file whole
        Work::Merge => super::merge::merge(plan, dir, started),
    }
}

/// Hashes the unit's files (as they will lie in `dir/units/<id>`) into its manifest.
fn write_manifest(
    tmp: &Path,
    id: &str,
    inputs: BTreeMap<String, String>,
    started: std::time::Instant,
) -> Result<(), SweepError> {
    let mut files = BTreeMap::new();
    hash_tree(tmp, tmp, &mut files).map_err(|e| SweepError::io(tmp, e))?;
    let rel = unit_dir(Path::new(""), id);
    let files = files
        .into_iter()
        .map(|(f, h)| (rel.join(f).to_string_lossy().into_owned(), h))
        .collect();
    let m = Manifest {
        unit: id.to_owned(),
        files,
        seconds: started.elapsed().as_secs_f64(),
        inputs,
    };
    write_json(&tmp.join("manifest.json"), &m)
}

/// The study's policy `name`.
fn policy_spec(plan: &Plan, name: &str) -> Result<(crate::study::Study, PolicySpec), SweepError> {
    let study = crate::study::Study::load(&plan.study)?;
    let spec = study
        .file
        .policies
        .iter()
        .find(|p| p.name == name)
        .cloned()
        .ok_or_else(|| SweepError::Plan(format!("the study has no policy {name:?}")))?;
    Ok((study, spec))
}

fn train(
    plan: &Plan,
    unit: &Unit,
    (policy, scene): (&str, &Path),
    tmp: &Path,
    observer: &dyn Observer,
) -> Result<(), SweepError> {
    let (study, p) = policy_spec(plan, policy)?;
    let scene = Scene::load(scene)?;
    let job = (&p, &scene, unit.seed, plan.sizes);
    let trained = train_policy(&study, job, &tmp.join("policy"), None, observer)?;
    let out = TrainOutput {
        summary: trained.summary,
        curve: trained.curve,
    };
    write_ron(&tmp.join("policy.ron"), &out)
}

fn eval(
    plan: &Plan,
    unit: &Unit,
    (policy, scene): (&str, &Path),
    train_dir: &Path,
    tmp: &Path,
    observer: &dyn Observer,
) -> Result<(), SweepError> {
    let (_, p) = policy_spec(plan, policy)?;
    let scene = Scene::load(scene)?;
    let policy_dir = train_dir.join("policy");
    let loaded = crate::agents::stacking::ScenePolicy::load(&policy_dir, &scene)
        .map_err(crate::study::StudyError::from)?;
    let run = (&loaded, unit.seed, plan.sizes.timesteps);
    let ds = evaluate_policy(&p, &scene, run, &policy_dir, None, observer)?;
    ds.write(&tmp.join("dataset"))
        .map_err(crate::study::StudyError::from)?;
    let out = EvalOutput {
        episodes: ds
            .objects
            .iter()
            .map(|o| (o.name.clone(), o.episode_count()))
            .collect(),
        cca: cca_of(&ds)?,
    };
    write_ron(&tmp.join("eval.ron"), &out)
}

fn novelty(
    plan: &Plan,
    dir: &Path,
    unit: &Unit,
    tmp: &Path,
    observer: &dyn Observer,
) -> Result<(), SweepError> {
    let Work::Novelty {
        experiment,
        eval,
        threshold,
        protocol,
        reps,
    } = &unit.work
    else {
        return Err(SweepError::Plan(format!(
            "{} is not a novelty unit",
            unit.id
        )));
    };
    let study = crate::study::Study::load(&plan.study)?;
    let suite = crate::novelty::suite::Suite::load(&study.resolve(&study.file.suite))?;
    let ds = Dataset::load(&unit_dir(dir, eval).join("dataset"))
        .map_err(crate::study::StudyError::from)?;
    let sizes = crate::study::plan::Sizes {
        reps: *reps,
        ..plan.sizes
    };
    let template = crate::novelty::experiment::ExperimentSpec {
        protocol: *protocol,
        until_loss: sizes.until_loss,
        ..experiment_template(sizes, *threshold, unit.seed)
    };
    let spec = suite
        .specs(&template)
        .into_iter()
        .find(|s| &s.name == experiment)
        .ok_or_else(|| SweepError::Plan(format!("the suite has no experiment {experiment:?}")))?;
    let r = spec
        .validate()
        .and_then(|()| crate::novelty::experiment::run_experiment(&ds, &spec, observer))
        .map_err(|e| crate::study::StudyError::Experiment {
            dataset: eval.clone(),
            experiment: experiment.clone(),
            source: Box::new(e),
        })?;
    let out = NoveltyOutput {
        summary: ExperimentSummary::of(&r, suite.entry(&r.name)),
        threshold_sweep: threshold_sweep(&r, &study.file.sweep),
    };
    write_ron(&tmp.join("experiment.ron"), &out)
}
