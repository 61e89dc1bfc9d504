//! The stacking world as a learning environment: actions normalised to [-1, 1], observations
//! and rewards scaled to about unit range, the 10-attempt limit a truncation; a trained
//! policy acting in it. Training runs are in [`train`], evaluations in [`eval`].

mod eval;
mod train;

pub use eval::{
    EvalJob, PolicyCheck, check_records, evaluate, evaluate_objects, evaluation_dataset,
};
pub use train::{TrainJob, TrainOutcome, TrainPlan, TrainStart, train_preset};

use std::path::Path;

use crate::agents::environment::{Environment, Transition, check_action};
use crate::agents::error::AgentError;
use crate::agents::policy::{PolicyMeta, read_meta};
use crate::dataset::record::EpisodeRecord;
use crate::objects::ObjectDef;
use crate::observe::{Observer, Report};
use crate::scene::{ObservationSpec, Scene};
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
    spec.keep([2.0 * (obs[0] - 1.5), obs[1] / COG_SCALE, obs[2] / COG_SCALE])
}

/// A `StackEnv` behind the learning contract; it keeps the record row of every attempt.
/// The learner sees observations with the scene's observation noise.
pub struct StackTask {
    env: StackEnv,
    records: Vec<EpisodeRecord>,
    noise: ObservationNoise,
    spec: ObservationSpec,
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
        Ok(Transition {
            obs: scale_obs(self.noise.apply(step.obs), self.spec),
            reward: step.reward * REWARD_SCALE,
            terminated: step.terminated,
            truncated: step.done && !step.terminated,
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

/// Errors unless the policy in `dir` (trained with `info`) observes what `scene` gives.
pub(super) fn check_observation(
    dir: &Path,
    info: &crate::agents::policy::StackingInfo,
    scene: &Scene,
) -> Result<(), StackingError> {
    let ours = scene.file.observation.layout();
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
        let meta = read_meta(dir)?;
        let Some(info) = meta.info.stacking.clone() else {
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
        let policy = crate::agents::policy::load_actor(dir, meta, info.observation.len(), 2)?;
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
