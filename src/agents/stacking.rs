//! The stacking world as a learning environment: actions normalised to [-1, 1], observations
//! and rewards scaled to about unit range, the 10-attempt limit a truncation.

use std::path::Path;

use crate::agents::environment::{Environment, Transition, check_action};
use crate::agents::error::AgentError;
use crate::agents::policy::{PolicyMeta, load_trainer, read_meta, save_trainer};
use crate::agents::td3::Trainer;
use crate::dataset::record::EpisodeRecord;
use crate::objects::ObjectDef;
use crate::observe::{Observer, Report};
use crate::scene::{ObservationSpec, Scene};
use crate::sim::Outcome;
use crate::sim::episodes::{EnvError, EnvHooks, Policy, RunSpec, StackEnv};

/// Rewards reach the networks multiplied by this (1000 for a first-attempt stack becomes 10).
pub const REWARD_SCALE: f32 = 0.01;

/// Destination widths that the observation's centre of gravity is divided by (the action
/// space reaches 5 widths either side of the centre).
const COG_SCALE: f32 = 5.0;

/// Maps a normalised action (components in [-1, 1]) to the world's [0, n]^2.
pub fn to_world_action(a: &[f32], n: f32) -> [f32; 2] {
    let map = |v: f32| ((v.clamp(-1.0, 1.0) + 1.0) * 0.5 * n).clamp(0.0, n);
    [map(a[0]), map(a[1])]
}

/// Scales a world observation [height 1|2, cog x, cog z] to about unit range, keeping the
/// components the scene's agent observes (`spec`).
pub fn scale_obs(obs: [f32; 3], spec: ObservationSpec) -> Vec<f32> {
    let scaled = [2.0 * (obs[0] - 1.5), obs[1] / COG_SCALE, obs[2] / COG_SCALE];
    scaled
        .into_iter()
        .zip(spec.mask())
        .filter_map(|(v, on)| on.then_some(v))
        .collect()
}

/// A `StackEnv` behind the learning contract; it keeps the record row of every attempt.
/// The learner sees observations with the scene's observation noise.
pub struct StackTask {
    env: StackEnv,
    records: Vec<EpisodeRecord>,
    noise: ObservationNoise,
    spec: ObservationSpec,
    /// A stack does not end the episode (`use_all_attempts`).
    use_all_attempts: bool,
}

/// Gaussian noise on each observation component a learned policy sees, from a seeded RNG.
struct ObservationNoise {
    sd: f32,
    rng: rand_chacha::ChaCha8Rng,
}

impl ObservationNoise {
    fn new(sd: f32, seed: u64) -> Self {
        use rand::SeedableRng;
        Self {
            sd,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x0B5E_7A71_0515_E000),
        }
    }

    fn apply(&mut self, obs: [f32; 3]) -> [f32; 3] {
        use rand_distr::Distribution;
        if self.sd <= 0.0 {
            return obs;
        }
        obs.map(|v| {
            let e: f32 = rand_distr::StandardNormal.sample(&mut self.rng);
            v + e * self.sd
        })
    }
}

impl StackTask {
    /// Stacking `theme` in `scene`.
    pub fn new(scene: &Scene, theme: &ObjectDef) -> Self {
        Self::with_hooks(scene, theme, &EnvHooks::none())
    }

    /// As [`StackTask::new`], with `hooks` joining the environment's App.
    pub fn with_hooks(scene: &Scene, theme: &ObjectDef, hooks: &EnvHooks) -> Self {
        Self {
            env: StackEnv::with_hooks(scene, theme, hooks, 0),
            records: Vec::new(),
            noise: ObservationNoise::new(scene.file.noise.observation_sd, 0),
            spec: scene.file.observation,
            use_all_attempts: scene.file.use_all_attempts,
        }
    }

    /// The record row of every attempt made so far, in order.
    pub fn records(&self) -> &[EpisodeRecord] {
        &self.records
    }
}

impl Environment for StackTask {
    fn obs_dim(&self) -> usize {
        self.spec.layout().len()
    }

    fn act_dim(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.noise = ObservationNoise::new(self.noise.sd, seed);
        let obs = self.env.reset(seed);
        scale_obs(self.noise.apply(obs), self.spec)
    }

    fn step(&mut self, action: &[f32]) -> Result<Transition, AgentError> {
        check_action(action, 2)?;
        let world_action = to_world_action(action, self.env.action_bound());
        let step = self
            .env
            .step(world_action)
            .map_err(|e| AgentError::Env(Box::new(e)))?;
        self.records.push(step.record);
        // A stack ends the episode unless every attempt is used; the attempt limit truncates it.
        let terminated = step.outcome == Outcome::Stacked && !self.use_all_attempts;
        Ok(Transition {
            obs: scale_obs(self.noise.apply(step.obs), self.spec),
            reward: step.reward * REWARD_SCALE,
            terminated,
            truncated: step.done && !terminated,
        })
    }
}

/// A learned policy acting in world units, optionally with a seeded hand tremor of `noise`
/// action units (the `imprecise` preset), for evaluation runs and checks.
pub struct LearnedPolicy<'a> {
    policy: &'a crate::agents::policy::LoadedPolicy,
    n: f32,
    tremor: Option<(rand_distr::Normal<f32>, rand_chacha::ChaCha8Rng)>,
    noise: ObservationNoise,
    spec: ObservationSpec,
}

impl<'a> LearnedPolicy<'a> {
    /// Acts greedily with `policy` in [0, n]^2, plus Gaussian noise of `noise` units when > 0,
    /// on the components `spec` names of observations with Gaussian noise of `obs_sd` each.
    pub fn new(
        policy: &'a crate::agents::policy::LoadedPolicy,
        n: f32,
        noise: f32,
        (obs_sd, spec): (f32, ObservationSpec),
        seed: u64,
    ) -> Self {
        use rand::SeedableRng;
        let tremor = rand_distr::Normal::new(0.0, noise)
            .ok()
            .filter(|_| noise > 0.0)
            .map(|d| {
                (
                    d,
                    rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7E3B_1E55),
                )
            });
        Self {
            policy,
            n,
            tremor,
            noise: ObservationNoise::new(obs_sd, seed),
            spec,
        }
    }
}

impl Policy for LearnedPolicy<'_> {
    fn act(&mut self, obs: [f32; 3]) -> Result<[f32; 2], EnvError> {
        use rand_distr::Distribution;
        let a = self
            .policy
            .act(&scale_obs(self.noise.apply(obs), self.spec))
            .map_err(|e| EnvError::Policy(Box::new(e)))?;
        let a = to_world_action(&a, self.n);
        Ok(match &mut self.tremor {
            Some((d, rng)) => a.map(|v| (v + d.sample(rng)).clamp(0.0, self.n)),
            None => a,
        })
    }
}

/// Errors of training and evaluating policies on the stacking world.
#[derive(Debug, thiserror::Error)]
pub enum StackingError {
    #[error(transparent)]
    Config(#[from] crate::error::ConfigError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error("an evaluation needs at least 1 timestep per object")]
    NoTimesteps,
    #[error("{}: not a stacking policy (policy.json records no stacking scene)", .0.display())]
    NotStacking(std::path::PathBuf),
    #[error("{}: the policy observes [{policy}], this scene gives [{scene}]: it cannot act here, nor be fine-tuned here", path.display())]
    OtherObservation {
        path: std::path::PathBuf,
        policy: String,
        scene: String,
    },
    #[error("{}: the policy was trained on scene `{trained}`, not on this one (`{given}`); pass --scene {trained}", path.display())]
    OtherScene {
        path: std::path::PathBuf,
        trained: String,
        given: String,
    },
}

/// What a training run needs from a scene preset, resolved.
#[derive(Debug, Clone)]
pub struct TrainPlan {
    /// Preset name.
    pub preset: String,
    /// The object trained on.
    pub theme: ObjectDef,
    /// Timesteps to train.
    pub steps: u64,
    /// Hand tremor (action units) the policy acts with afterwards.
    pub tremor: f32,
    /// Every hyperparameter.
    pub config: crate::agents::td3::Td3Config,
}

impl TrainPlan {
    /// The plan for preset `name` of `scene` with `algorithm`; `steps` overrides the preset's.
    pub fn new(
        scene: &Scene,
        name: &str,
        algorithm: crate::agents::td3::Algorithm,
        steps: Option<u64>,
    ) -> Result<Self, StackingError> {
        let p = scene.preset(name)?;
        let theme = match &p.theme {
            Some(t) => scene.theme(t)?.clone(),
            None => scene.destination.clone(),
        };
        let config = match algorithm {
            crate::agents::td3::Algorithm::Td3 => crate::agents::td3::Td3Config::td3(),
            crate::agents::td3::Algorithm::Ddpg => crate::agents::td3::Td3Config::ddpg(),
        };
        Ok(Self {
            preset: name.to_owned(),
            theme,
            steps: steps.unwrap_or(p.steps),
            tremor: p.tremor,
            config,
        })
    }

    /// Provenance written into `policy.json`: what the policy was trained on.
    pub fn info(&self, scene: &Scene) -> crate::agents::policy::PolicyInfo {
        crate::agents::policy::PolicyInfo {
            stacking: Some(crate::agents::policy::StackingInfo {
                scene_file: scene.path.display().to_string(),
                scene_name: scene.file.name.clone(),
                scene_hash: scene.hash.clone(),
                preset: self.preset.clone(),
                theme: self.theme.pred.clone(),
                tremor: self.tremor,
                noise: scene.file.noise,
                observation: observation_layout(scene),
                parent: None,
            }),
        }
    }
}

/// The components of the observation `scene` gives a policy, in order.
pub fn observation_layout(scene: &Scene) -> Vec<String> {
    scene.file.observation.layout()
}

/// Errors unless the policy in `dir` (trained with `info`) observes what `scene` gives.
fn check_observation(
    dir: &Path,
    info: &crate::agents::policy::StackingInfo,
    scene: &Scene,
) -> Result<(), StackingError> {
    let ours = observation_layout(scene);
    if info.observation == ours {
        return Ok(());
    }
    Err(StackingError::OtherObservation {
        path: dir.to_path_buf(),
        policy: info.observation.join(", "),
        scene: ours.join(", "),
    })
}

/// A trained policy loaded for a scene, with the tremor its preset asks for.
pub struct ScenePolicy {
    pub policy: crate::agents::policy::LoadedPolicy,
    pub tremor: f32,
    pub n: f32,
    /// The scene's observation noise (sd per component).
    pub obs_sd: f32,
    /// What the scene's agent observes.
    pub spec: ObservationSpec,
}

impl ScenePolicy {
    /// Loads the policy in `dir` for `scene`: refuses other sizes, corrupt weights, or a
    /// policy trained on a scene with another action space.
    pub fn load(dir: &std::path::Path, scene: &Scene) -> Result<Self, StackingError> {
        let Some(info) = read_meta(dir)?.info.stacking else {
            return Err(StackingError::NotStacking(dir.to_path_buf()));
        };
        // A policy learns where the optimum is: another action space is another task.
        if info.scene_name != scene.file.name {
            return Err(StackingError::OtherScene {
                path: dir.to_path_buf(),
                trained: info.scene_file,
                given: scene.path.display().to_string(),
            });
        }
        check_observation(dir, &info, scene)?;
        let policy = crate::agents::policy::load_policy(dir, info.observation.len(), 2)?;
        Ok(Self {
            policy,
            tremor: info.tremor,
            n: scene.file.action.n,
            obs_sd: scene.file.noise.observation_sd,
            spec: scene.file.observation,
        })
    }

    /// The policy acting in the world, its tremor seeded by `seed`.
    pub fn actor(&self, seed: u64) -> LearnedPolicy<'_> {
        LearnedPolicy::new(
            &self.policy,
            self.n,
            self.tremor,
            (self.obs_sd, self.spec),
            seed,
        )
    }
}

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
}

/// Figures of a policy from the records of its episodes, against the scene's optimum.
pub fn check_records(
    scene: &Scene,
    object: &str,
    records: &[crate::dataset::record::EpisodeRecord],
) -> PolicyCheck {
    let s = crate::sim::behaviour::RunSummary::of(object, records);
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

/// How a training run begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainStart<'a> {
    /// Fresh networks from the seed.
    Fresh,
    /// Continue the checkpoint in the job's `out` up to the plan's steps (`--resume`).
    Resume,
    /// The networks of the policy in this directory, on this scene and preset, with a fresh
    /// optimiser, replay buffer and random streams from the seed (`--init-from`).
    InitFrom(&'a Path),
}

impl<'a> TrainStart<'a> {
    /// The start that `--resume` and `--init-from` ask for (resuming wins: a resumed
    /// fine-tuning already holds its parent's networks).
    pub fn of(resume: bool, init_from: Option<&'a Path>) -> Self {
        match (resume, init_from) {
            (true, _) => Self::Resume,
            (false, Some(dir)) => Self::InitFrom(dir),
            (false, None) => Self::Fresh,
        }
    }
}

/// A training run of a scene preset: where it saves, how it begins.
#[derive(Debug, Clone, Copy)]
pub struct TrainJob<'a> {
    pub scene: &'a Scene,
    pub plan: &'a TrainPlan,
    pub seed: u64,
    /// The policy directory written (and read with [`TrainStart::Resume`]).
    pub out: &'a Path,
    pub start: TrainStart<'a>,
    pub hooks: &'a EnvHooks,
}

/// How a training run ended.
#[derive(Debug, Clone)]
pub enum TrainOutcome {
    /// All steps done; the policy is saved.
    Finished(Box<PolicyMeta>),
    /// Stopped on request at `step`; a checkpoint that `resume` continues is saved.
    Stopped { step: u64, meta: Box<PolicyMeta> },
}

/// Trains a policy for `job`, reporting every step to `observer`. A stop request saves a
/// checkpoint (weights, optimiser state, RNGs, replay buffer) that `resume` continues, so
/// an interrupted and resumed run ends with the same weights as an uninterrupted one.
pub fn train_preset(
    job: TrainJob<'_>,
    observer: &dyn Observer,
) -> Result<TrainOutcome, StackingError> {
    let plan = job.plan;
    let mut env = StackTask::with_hooks(job.scene, &plan.theme, job.hooks);
    let mut info = plan.info(job.scene);
    let mut trainer = match job.start {
        TrainStart::Resume => {
            // A resumed fine-tuning keeps naming its parent.
            set_parent(
                &mut info,
                read_meta(job.out)?.info.stacking.and_then(|s| s.parent),
            );
            load_trainer(job.out, env.obs_dim(), env.act_dim())?
        }
        TrainStart::Fresh => Trainer::new(env.obs_dim(), env.act_dim(), &plan.config, job.seed)?,
        TrainStart::InitFrom(dir) => {
            let mut trainer = Trainer::new(env.obs_dim(), env.act_dim(), &plan.config, job.seed)?;
            let parent = init_from(dir, job.scene, &mut trainer)?;
            set_parent(&mut info, Some(parent));
            trainer
        }
    };
    while trainer.steps_done() < plan.steps {
        if observer.should_stop() {
            let meta = save_trainer(job.out, &trainer, &info, true)?;
            return Ok(TrainOutcome::Stopped {
                step: trainer.steps_done(),
                meta: Box::new(meta),
            });
        }
        let step = trainer.step(&mut env)?;
        observer.report(&Report::TrainStep {
            info: &step,
            total: plan.steps,
        });
    }
    let meta = save_trainer(job.out, &trainer, &info, false)?;
    Ok(TrainOutcome::Finished(Box::new(meta)))
}

fn set_parent(
    info: &mut crate::agents::policy::PolicyInfo,
    parent: Option<crate::agents::policy::ParentPolicy>,
) {
    if let Some(s) = info.stacking.as_mut() {
        s.parent = parent;
    }
}

/// Loads the networks of the stacking policy in `dir` into `trainer`, refusing a policy
/// that observes other components than `scene` gives; what it was is returned.
fn init_from(
    dir: &Path,
    scene: &Scene,
    trainer: &mut Trainer,
) -> Result<crate::agents::policy::ParentPolicy, StackingError> {
    let meta = read_meta(dir)?;
    let Some(info) = meta.info.stacking else {
        return Err(StackingError::NotStacking(dir.to_path_buf()));
    };
    check_observation(dir, &info, scene)?;
    let meta = crate::agents::policy::init_networks(dir, trainer)?;
    Ok(crate::agents::policy::ParentPolicy {
        dir: dir.display().to_string(),
        scene_name: info.scene_name,
        preset: info.preset,
        theme: info.theme,
        steps: meta.steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_actions_span_the_world_range() {
        assert_eq!(to_world_action(&[-1.0, 1.0], 1000.0), [0.0, 1000.0]);
        assert_eq!(to_world_action(&[0.0, 0.5], 1000.0), [500.0, 750.0]);
        assert_eq!(to_world_action(&[-3.0, 2.0], 1000.0), [0.0, 1000.0]);
        let both = ObservationSpec::default();
        assert_eq!(scale_obs([2.0, 0.5, -5.0], both), vec![1.0, 0.1, -1.0]);
        let cog = ObservationSpec {
            height: false,
            ..both
        };
        assert_eq!(scale_obs([2.0, 0.5, -5.0], cog), vec![0.1, -1.0]);
        let height = ObservationSpec {
            centre_of_gravity: false,
            ..both
        };
        assert_eq!(scale_obs([1.0, 0.5, -5.0], height), vec![-1.0]);
    }
}
