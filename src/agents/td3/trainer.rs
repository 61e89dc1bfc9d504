//! The step-wise training loop [`Trainer`] (SB3's `learn`: explore, store, update when due)
//! and the [`TrainingCurve`] it records, resumable between any two steps.

use std::collections::VecDeque;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::config::Td3Config;
use super::learner::Td3;
use super::{STREAM_EXPLORE, STREAM_SAMPLE, STREAM_SMOOTH, rng_with_stream};
use crate::agents::environment::Environment;
use crate::agents::error::AgentError;
use crate::agents::replay::{Batch, ReplayBuffer};
use crate::observe::reports::{StepInfo, UpdateStats};
use crate::seeds::episode_seed;

/// The training curve: the return of every finished episode and, per timestep, the mean
/// reward of the last `window` timesteps.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingCurve {
    /// Timesteps the running mean covers.
    pub window: usize,
    /// Return (sum of rewards) of each finished episode, in order.
    pub episode_rewards: Vec<f32>,
    /// Timestep (1-based) at which each of those episodes ended.
    pub episode_end_steps: Vec<u64>,
    /// Running mean reward after each timestep.
    pub running_mean_reward: Vec<f32>,
}

/// Step-wise TD3/DDPG training (SB3's `learn` loop: one environment step, then
/// `gradient_steps` updates every `train_freq` steps once past `learning_starts`), so a GUI
/// can drive it and an interrupt can checkpoint between steps.
///
/// Every random choice comes from the seed: weights, random and noisy actions, minibatches,
/// smoothing noise and the environment's episode seeds ([`episode_seed`]).
#[derive(Debug, Clone)]
pub struct Trainer {
    pub(crate) agent: Td3,
    pub(crate) buffer: ReplayBuffer,
    pub(crate) seed: u64,
    pub(crate) explore_rng: ChaCha8Rng,
    pub(crate) sample_rng: ChaCha8Rng,
    pub(crate) smooth_rng: ChaCha8Rng,
    pub(crate) steps_done: u64,
    pub(crate) episodes_started: u64,
    pub(crate) curve: TrainingCurve,
    obs: Option<Vec<f32>>,
    episode_return: f32,
    window: VecDeque<f32>,
    window_sum: f64,
    batch: Batch,
}

impl Trainer {
    /// A fresh run for an environment of these sizes.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        config: &Td3Config,
        seed: u64,
    ) -> Result<Self, AgentError> {
        let agent = Td3::new(obs_dim, act_dim, config, seed)?;
        let buffer = ReplayBuffer::new(obs_dim, act_dim, config.buffer_size);
        Ok(Self::from_parts(
            agent,
            buffer,
            seed,
            0,
            0,
            TrainingCurve {
                window: config.curve_window,
                ..Default::default()
            },
        ))
    }

    pub(crate) fn from_parts(
        agent: Td3,
        buffer: ReplayBuffer,
        seed: u64,
        steps_done: u64,
        episodes_started: u64,
        curve: TrainingCurve,
    ) -> Self {
        let window = curve.window.max(1);
        Self {
            agent,
            buffer,
            seed,
            explore_rng: rng_with_stream(seed, STREAM_EXPLORE),
            sample_rng: rng_with_stream(seed, STREAM_SAMPLE),
            smooth_rng: rng_with_stream(seed, STREAM_SMOOTH),
            steps_done,
            episodes_started,
            curve: TrainingCurve { window, ..curve },
            obs: None,
            episode_return: 0.0,
            window: VecDeque::with_capacity(window),
            window_sum: 0.0,
            batch: Batch::default(),
        }
    }

    /// The learner (for greedy actions and saving).
    pub fn agent(&self) -> &Td3 {
        &self.agent
    }

    /// The learner, mutably (e.g. to inspect or replace parts).
    pub fn agent_mut(&mut self) -> &mut Td3 {
        &mut self.agent
    }

    /// The run's seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Timesteps done.
    pub fn steps_done(&self) -> u64 {
        self.steps_done
    }

    /// The training curve so far.
    pub fn curve(&self) -> &TrainingCurve {
        &self.curve
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// One environment step and the training it triggers. Pass the same environment every
    /// time; a new episode starts (seeded) whenever the last one ended.
    pub fn step(&mut self, env: &mut impl Environment) -> Result<StepInfo, AgentError> {
        self.check_dims(env)?;
        let obs = self.current_obs(env)?;
        let action = self.choose_action(&obs)?;
        let tr = env.step(&action)?;
        check_obs_len(tr.obs.len(), self.agent.dims().0)?;
        self.buffer
            .push(&obs, &action, tr.reward, &tr.obs, tr.terminated)?;
        self.steps_done += 1;
        self.episode_return += tr.reward;
        let running = self.push_curve(tr.reward);
        let episode_return = if tr.done() {
            self.curve.episode_rewards.push(self.episode_return);
            self.curve.episode_end_steps.push(self.steps_done);
            Some(self.episode_return)
        } else {
            self.obs = Some(tr.obs);
            None
        };
        Ok(StepInfo {
            step: self.steps_done,
            action,
            reward: tr.reward,
            episode_return,
            running_mean_reward: running,
            update: self.train_if_due()?,
        })
    }

    fn check_dims(&self, env: &impl Environment) -> Result<(), AgentError> {
        let (od, ad) = self.agent.dims();
        if env.obs_dim() == od && env.act_dim() == ad {
            return Ok(());
        }
        let (what, policy, e) = if env.obs_dim() != od {
            ("observation", od, env.obs_dim())
        } else {
            ("action", ad, env.act_dim())
        };
        Err(AgentError::DimMismatch {
            path: "<trainer>".into(),
            what,
            policy,
            env: e,
        })
    }

    /// The observation to act on: the last step's, or a fresh (seeded) episode's.
    fn current_obs(&mut self, env: &mut impl Environment) -> Result<Vec<f32>, AgentError> {
        if let Some(o) = self.obs.take() {
            return Ok(o);
        }
        let o = env.reset(episode_seed(self.seed, self.episodes_started));
        self.episodes_started += 1;
        self.episode_return = 0.0;
        check_obs_len(o.len(), self.agent.dims().0)?;
        Ok(o)
    }

    /// Uniform random actions until `learning_starts`, then the actor's with Gaussian
    /// exploration noise, clamped to [-1, 1].
    fn choose_action(&mut self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        let c = &self.agent.config;
        if self.steps_done < c.learning_starts {
            let ad = self.agent.dims().1;
            return Ok((0..ad)
                .map(|_| self.explore_rng.random_range(-1.0f32..=1.0))
                .collect());
        }
        let sigma = c.exploration_noise as f32;
        let mut a = self.agent.act(obs)?;
        for a in &mut a {
            let eps: f32 = StandardNormal.sample(&mut self.explore_rng);
            *a = (*a + sigma * eps).clamp(-1.0, 1.0);
        }
        Ok(a)
    }

    /// Adds a step's reward to the curve; the running mean over the curve's window.
    fn push_curve(&mut self, reward: f32) -> f32 {
        self.window.push_back(reward);
        self.window_sum += f64::from(reward);
        if self.window.len() > self.curve.window {
            self.window_sum -= f64::from(self.window.pop_front().unwrap_or(0.0));
        }
        let running = (self.window_sum / self.window.len() as f64) as f32;
        self.curve.running_mean_reward.push(running);
        running
    }

    /// The gradient steps due after this timestep (every `train_freq` steps past
    /// `learning_starts`); the losses of the last one.
    fn train_if_due(&mut self) -> Result<Option<UpdateStats>, AgentError> {
        let c = &self.agent.config;
        let mut update = None;
        if self.steps_done > c.learning_starts && self.steps_done.is_multiple_of(c.train_freq) {
            let (n, bs) = (c.gradient_steps, c.batch_size);
            for _ in 0..n {
                self.buffer
                    .sample_into(bs, &mut self.sample_rng, &mut self.batch);
                update = Some(self.agent.update(&self.batch, &mut self.smooth_rng)?);
            }
        }
        Ok(update)
    }
}

fn check_obs_len(found: usize, expected: usize) -> Result<(), AgentError> {
    if found == expected {
        Ok(())
    } else {
        Err(AgentError::Size {
            what: "observation",
            expected,
            found,
        })
    }
}
