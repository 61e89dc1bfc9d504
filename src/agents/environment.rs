//! The environment contract the learning agents train on, in a normalised action space.
//!
//! Actions are `act_dim` components in [-1, 1]; the adapter of a concrete world maps them to
//! its own action range. Observations are `obs_dim` floats that the adapter should already
//! have scaled to about unit range: the agents apply no observation normalisation.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::error::AgentError;

/// What one environment step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// The observation after the step (`obs_dim` components).
    pub obs: Vec<f32>,
    /// The reward of the step.
    pub reward: f32,
    /// The episode ended in a terminal state: no bootstrapping from `obs`.
    pub terminated: bool,
    /// The episode was cut off (time limit): the value of `obs` is still bootstrapped.
    pub truncated: bool,
}

impl Transition {
    /// Whether the episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An episodic environment with continuous actions in [-1, 1]^act_dim.
pub trait Environment {
    /// Length of every observation.
    fn obs_dim(&self) -> usize;
    /// Length of every action.
    fn act_dim(&self) -> usize;
    /// Starts a new episode, seeded so that the same seed gives the same start.
    fn reset(&mut self, seed: u64) -> Vec<f32>;
    /// Applies one action (components in [-1, 1]) and returns what followed.
    fn step(&mut self, action: &[f32]) -> Result<Transition, AgentError>;
}

impl<E: Environment + ?Sized> Environment for &mut E {
    fn obs_dim(&self) -> usize {
        (**self).obs_dim()
    }
    fn act_dim(&self) -> usize {
        (**self).act_dim()
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> Result<Transition, AgentError> {
        (**self).step(action)
    }
}

/// Checks that `action` has `expected` components (for adapters and the built-in envs).
pub fn check_action(action: &[f32], expected: usize) -> Result<(), AgentError> {
    if action.len() == expected {
        Ok(())
    } else {
        Err(AgentError::Size {
            what: "action",
            expected,
            found: action.len(),
        })
    }
}

/// A trivial stand-in with the stacking task's shapes (3-d observation, 2-d action, 10-step
/// episodes that end by time limit): for benchmarks and smoke tests, not for science.
///
/// The observation is a random point in [-1, 1]^3, fixed for the episode; the reward is
/// `1 - |a - target|^2` with the target (0.5, -0.25), so the best action is learnable.
#[derive(Debug, Clone)]
pub struct StandInEnv {
    rng: ChaCha8Rng,
    obs: [f32; 3],
    t: u32,
}

impl StandInEnv {
    /// Steps per episode.
    pub const EPISODE_LEN: u32 = 10;
    /// The optimal action.
    pub const TARGET: [f32; 2] = [0.5, -0.25];

    /// A stand-in environment (reset it before use).
    pub fn new() -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(0),
            obs: [0.0; 3],
            t: 0,
        }
    }
}

impl Default for StandInEnv {
    fn default() -> Self {
        Self::new()
    }
}

impl Environment for StandInEnv {
    fn obs_dim(&self) -> usize {
        3
    }
    fn act_dim(&self) -> usize {
        2
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        for o in &mut self.obs {
            *o = self.rng.random_range(-1.0..=1.0);
        }
        self.t = 0;
        self.obs.to_vec()
    }
    fn step(&mut self, action: &[f32]) -> Result<Transition, AgentError> {
        check_action(action, 2)?;
        let d2: f32 = action
            .iter()
            .zip(Self::TARGET)
            .map(|(a, t)| (a.clamp(-1.0, 1.0) - t).powi(2))
            .sum();
        self.t += 1;
        Ok(Transition {
            obs: self.obs.to_vec(),
            reward: 1.0 - d2,
            terminated: false,
            truncated: self.t >= Self::EPISODE_LEN,
        })
    }
}
