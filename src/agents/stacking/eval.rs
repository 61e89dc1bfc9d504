//! Evaluating a trained policy: how it does on one object (`policy-check`), and its
//! episodes on several objects written as a dataset (`eval`).

use super::*;

/// How a policy does on one object: the figures `stackplay policy-check --json` prints.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PolicyCheck {
    /// Mean over attempts and both axes of |action - optimum|, action units.
    pub mean_abs_action_error: f64,
    pub stacked_fraction: f64,
    pub first_attempt_fraction: f64,
    pub mean_episode_reward: f64,
    /// Mean action (x, z).
    pub mean_action: [f64; 2],
    pub episodes: usize,
    pub attempts: usize,
    /// In a tower scene, the share of episodes reaching each height (see [`RunSummary`]).
    ///
    /// [`RunSummary`]: crate::sim::behaviour::RunSummary
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub towers: Vec<crate::sim::behaviour::TowerShare>,
}

/// Figures of a policy from the records of its episodes, against the scene's optimum.
pub fn check_records(
    scene: &Scene,
    object: &str,
    records: &[crate::dataset::record::EpisodeRecord],
) -> PolicyCheck {
    let s = crate::sim::behaviour::RunSummary::of(object, records, scene.file.tower.objects);
    let m = scene.file.action.optimum();
    let k = records.len().max(1) as f64;
    let err: f64 = records
        .iter()
        .map(|r| {
            0.5 * ((r.action[0] - f64::from(m[0])).abs() + (r.action[1] - f64::from(m[1])).abs())
        })
        .sum();
    let mean = |i: usize| records.iter().map(|r| r.action[i]).sum::<f64>() / k;
    PolicyCheck {
        mean_abs_action_error: err / k,
        stacked_fraction: s.stacked_fraction,
        first_attempt_fraction: s.first_attempt_fraction,
        mean_episode_reward: s.mean_episode_reward,
        mean_action: [mean(0), mean(1)],
        episodes: s.episodes,
        attempts: s.attempts,
        towers: s.towers,
    }
}

/// Lets `policy` try each of `objects` for `attempts` timesteps, one object per thread
/// (object i is environment i of the run), and returns each object's records, in the
/// order given. Attempts are reported to `observer`, which can stop the evaluation.
pub fn evaluate_objects(
    scene: &Scene,
    policy: &ScenePolicy,
    objects: &[ObjectDef],
    attempts: usize,
    seed: u64,
    hooks: &EnvHooks,
    observer: &dyn Observer,
) -> Result<Vec<Vec<EpisodeRecord>>, StackingError> {
    use rayon::prelude::*;
    let runs: Result<Vec<_>, EnvError> = objects
        .par_iter()
        .enumerate()
        .map(|(i, o)| {
            let run = RunSpec {
                scene,
                theme: o,
                seed,
                hooks,
            };
            crate::sim::episodes::run_attempts(
                run,
                i as u64,
                attempts,
                |s| policy.actor(s),
                observer,
            )
        })
        .collect();
    Ok(runs?)
}

/// The dataset of an evaluation: each object's records, with the scene, the policy and
/// the seed as its provenance (what `stackplay eval` writes).
pub fn evaluation_dataset(
    scene: &Scene,
    policy: &ScenePolicy,
    policy_dir: &Path,
    objects: &[ObjectDef],
    runs: Vec<Vec<EpisodeRecord>>,
    seed: u64,
) -> Result<crate::dataset::Dataset, crate::dataset::DatasetError> {
    let meta = &policy.policy.meta;
    let field = |f: fn(&crate::agents::policy::StackingInfo) -> &str| {
        meta.info.stacking.as_ref().map_or("?", f).to_owned()
    };
    let provenance = crate::dataset::Provenance {
        source: "stackplay eval".to_owned(),
        scene: Some(scene.path.display().to_string()),
        policy: Some(policy_dir.display().to_string()),
        seed: Some(seed),
        notes: Some(format!(
            "policy: {:?}, preset {}, trained {} steps with seed {} on scene {} ({}); tremor {} action units",
            meta.algorithm,
            field(|i| &i.preset),
            meta.steps,
            meta.seed,
            field(|i| &i.scene_file),
            field(|i| &i.scene_hash),
            policy.tremor
        )),
    };
    let parts = objects
        .iter()
        .zip(runs)
        .map(|(o, rows)| crate::dataset::DatasetObject {
            kind: o.kind.clone(),
            ..crate::dataset::DatasetObject::new(o.pred.clone(), o.type_id, rows)
        })
        .collect();
    crate::dataset::Dataset::new(provenance, parts)
}

/// An evaluation as `stackplay eval` runs it: a loaded policy, the objects it plays with
/// and for how long.
#[derive(Clone, Copy)]
pub struct EvalJob<'a> {
    pub scene: &'a Scene,
    pub policy: &'a ScenePolicy,
    /// Where the policy was loaded from (the dataset's provenance names it).
    pub policy_dir: &'a Path,
    /// Object names, in order [empty: the scene's themes].
    pub objects: &'a [String],
    /// Timesteps (attempts) per object.
    pub attempts: usize,
    pub seed: u64,
    pub hooks: &'a EnvHooks,
}

/// Runs an evaluation and returns its dataset (not yet written): what `stackplay eval`,
/// the study and the window's evaluation panel all do.
pub fn evaluate(
    job: EvalJob<'_>,
    observer: &dyn Observer,
) -> Result<crate::dataset::Dataset, StackingError> {
    if job.attempts == 0 {
        return Err(StackingError::NoTimesteps);
    }
    let objects = job.scene.themes(job.objects)?;
    let runs = evaluate_objects(
        job.scene,
        job.policy,
        &objects,
        job.attempts,
        job.seed,
        job.hooks,
        observer,
    )?;
    Ok(evaluation_dataset(
        job.scene,
        job.policy,
        job.policy_dir,
        &objects,
        runs,
        job.seed,
    )?)
}
