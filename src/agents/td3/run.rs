//! Whole runs on an environment: training a fresh learner for a number of timesteps, and
//! the returns of a policy over seeded evaluation episodes.

use super::config::Td3Config;
use super::trainer::Trainer;
use crate::agents::environment::Environment;
use crate::agents::error::AgentError;
use crate::observe::reports::StepInfo;
use crate::seeds::episode_seed;

/// Trains a fresh learner for `steps` timesteps, calling `on_step` after each; returns the
/// trainer (learner, curve, buffer) for evaluation or saving.
pub fn train(
    env: &mut impl Environment,
    config: &Td3Config,
    steps: u64,
    seed: u64,
    mut on_step: impl FnMut(&StepInfo),
) -> Result<Trainer, AgentError> {
    let mut trainer = Trainer::new(env.obs_dim(), env.act_dim(), config, seed)?;
    for _ in 0..steps {
        let info = trainer.step(env)?;
        on_step(&info);
    }
    Ok(trainer)
}

/// Returns of `episodes` episodes of `act` (e.g. a greedy policy), seeded from `seed`.
pub fn evaluate(
    env: &mut impl Environment,
    episodes: u64,
    seed: u64,
    mut act: impl FnMut(&[f32]) -> Result<Vec<f32>, AgentError>,
) -> Result<Vec<f32>, AgentError> {
    let mut returns = Vec::new();
    for k in 0..episodes {
        let mut obs = env.reset(episode_seed(seed, k));
        let mut ret = 0.0;
        loop {
            let tr = env.step(&act(&obs)?)?;
            ret += tr.reward;
            if tr.done() {
                break;
            }
            obs = tr.obs;
        }
        returns.push(ret);
    }
    Ok(returns)
}
