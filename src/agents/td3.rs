//! TD3 (Fujimoto et al. 2018) as Stable-Baselines3 implements it, and DDPG as its special
//! case (one critic, policy delay 1, no target smoothing), on candle tensors.
//!
//! The networks are plain multilayer perceptrons on the network core [`crate::nn`] (dense
//! layers, Adam, torch's default `Linear` init), whose backward pass skips gradients nobody
//! needs (the critic's weights during the actor update). Each product runs on one thread;
//! the critics, which do not depend on each other, run side by side on the current rayon
//! pool. Weights are drawn from a seeded ChaCha RNG, so the same seed gives the same
//! networks bit for bit, on any number of threads.

mod config;
mod learner;
mod mlp;
mod run;
mod trainer;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub(crate) use crate::nn::Adam;
pub use crate::observe::reports::{StepInfo, UpdateStats};
pub use crate::seeds::episode_seed;

pub use config::{Algorithm, Td3Config};
pub use learner::Td3;
pub(crate) use mlp::Mlp;
pub use run::{evaluate, train};
pub use trainer::{Trainer, TrainingCurve};

const STREAM_INIT: u64 = 0;
pub(crate) const STREAM_EXPLORE: u64 = 1;
pub(crate) const STREAM_SAMPLE: u64 = 2;
pub(crate) const STREAM_SMOOTH: u64 = 3;

pub(crate) fn rng_with_stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

#[cfg(test)]
mod oracle;
