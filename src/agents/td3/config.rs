//! The hyperparameters of a run: which member of the family ([`Algorithm`]) and every
//! setting of [`Td3Config`], with the paper's, DDPG's and RL-Zoo's defaults and validation.

use serde::{Deserialize, Serialize};

use crate::agents::error::AgentError;
use crate::nn::AdamConfig;

/// Which member of the family: the two differ only in the defaults of [`Td3Config`].
/// Named `td3` and `ddpg` in files, on the command line and in window scripts alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// Twin critics, delayed actor updates, target policy smoothing (the paper's text).
    Td3,
    /// One critic, actor updated every step, no target smoothing (what the reference
    /// implementation ran).
    Ddpg,
}

/// Every hyperparameter of a TD3/DDPG run (serialised into `policy.json`).
///
/// Defaults ([`Td3Config::td3`]) are the paper's settings: SB3's TD3 with batch 100,
/// 400-300 networks, 100 random steps first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Td3Config {
    /// Label of the algorithm (the flags below are what the code reads).
    pub algorithm: Algorithm,
    /// Hidden layer sizes of actor and critics (ReLU); default `[400, 300]`.
    pub hidden: Vec<usize>,
    /// Discount factor; default 0.99.
    pub gamma: f64,
    /// Polyak coefficient of the target networks; default 0.005.
    pub tau: f64,
    /// Adam learning rate of actor and critics; default 1e-3.
    pub learning_rate: f64,
    /// Adam first-moment decay; default 0.9 (PyTorch).
    pub adam_beta1: f64,
    /// Adam second-moment decay; default 0.999 (PyTorch).
    pub adam_beta2: f64,
    /// Adam epsilon; default 1e-8 (PyTorch). No weight decay.
    pub adam_eps: f64,
    /// Minibatch size; default 100.
    pub batch_size: usize,
    /// Replay capacity; default 1_000_000.
    pub buffer_size: usize,
    /// Steps of uniformly random actions before learning; default 100.
    pub learning_starts: u64,
    /// Std of the Gaussian exploration noise in normalised action units; default 0.1.
    pub exploration_noise: f64,
    /// Std of the target policy smoothing noise; default 0.2 (0 disables smoothing).
    pub target_policy_noise: f64,
    /// Clip of the target smoothing noise; default 0.5.
    pub target_noise_clip: f64,
    /// Critic updates per actor (and target) update; default 2.
    pub policy_delay: u64,
    /// Number of critics (the target takes their minimum); default 2.
    pub n_critics: usize,
    /// Environment steps between training rounds; default 1.
    pub train_freq: u64,
    /// Gradient steps per training round; default 1.
    pub gradient_steps: usize,
    /// Window (timesteps) of the running mean reward of the training curve; default 100.
    pub curve_window: usize,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self::td3()
    }
}

impl Td3Config {
    /// TD3 with the paper's settings (see the field docs for each default).
    pub fn td3() -> Self {
        Self {
            algorithm: Algorithm::Td3,
            hidden: vec![400, 300],
            gamma: 0.99,
            tau: 0.005,
            learning_rate: 1e-3,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            batch_size: 100,
            buffer_size: 1_000_000,
            learning_starts: 100,
            exploration_noise: 0.1,
            target_policy_noise: 0.2,
            target_noise_clip: 0.5,
            policy_delay: 2,
            n_critics: 2,
            train_freq: 1,
            gradient_steps: 1,
            curve_window: 100,
        }
    }

    /// DDPG: the TD3 settings with one critic, policy delay 1 and no target smoothing.
    pub fn ddpg() -> Self {
        Self {
            algorithm: Algorithm::Ddpg,
            n_critics: 1,
            policy_delay: 1,
            target_policy_noise: 0.0,
            target_noise_clip: 0.0,
            ..Self::td3()
        }
    }

    /// RL-Zoo's TD3 hyperparameters for Pendulum-v1: gamma 0.98, buffer 200k, 10000 random
    /// steps, noise 0.1, 400-300, batch 256 (SB3's default), for [`Self::RL_ZOO_PENDULUM_STEPS`].
    pub fn rl_zoo_pendulum() -> Self {
        Self {
            gamma: 0.98,
            buffer_size: 200_000,
            learning_starts: 10_000,
            batch_size: 256,
            ..Self::td3()
        }
    }

    /// RL-Zoo's training length for Pendulum-v1.
    pub const RL_ZOO_PENDULUM_STEPS: u64 = 20_000;

    /// The optimiser's settings (actor and critics alike).
    pub fn adam(&self) -> AdamConfig {
        AdamConfig {
            lr: self.learning_rate,
            beta1: self.adam_beta1,
            beta2: self.adam_beta2,
            eps: self.adam_eps,
        }
    }

    /// Errors on values that cannot train (zero sizes, rates out of range).
    pub fn validate(&self) -> Result<(), AgentError> {
        let bad = |m: &str| Err(AgentError::Config(m.to_owned()));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden layers must be non-empty and non-zero");
        }
        if !(0.0..=1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.tau) {
            return bad("gamma and tau must lie in [0, 1]");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad("learning_rate must be > 0");
        }
        if !(0.0..1.0).contains(&self.adam_beta1)
            || !(0.0..1.0).contains(&self.adam_beta2)
            || self.adam_eps.is_nan()
            || self.adam_eps <= 0.0
        {
            return bad("Adam betas must lie in [0, 1) and eps be > 0");
        }
        if self.batch_size == 0 || self.buffer_size == 0 || self.n_critics == 0 {
            return bad("batch_size, buffer_size and n_critics must be >= 1");
        }
        if self.policy_delay == 0 || self.train_freq == 0 || self.curve_window == 0 {
            return bad("policy_delay, train_freq and curve_window must be >= 1");
        }
        for (name, v) in [
            ("exploration_noise", self.exploration_noise),
            ("target_policy_noise", self.target_policy_noise),
            ("target_noise_clip", self.target_noise_clip),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(AgentError::Config(format!(
                    "{name} must be finite and >= 0"
                )));
            }
        }
        Ok(())
    }
}
