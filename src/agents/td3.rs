//! TD3 (Fujimoto et al. 2018) as Stable-Baselines3 implements it, and DDPG as its special
//! case (one critic, policy delay 1, no target smoothing), on candle tensors.
//!
//! The networks are plain multilayer perceptrons on the network core [`crate::nn`] (dense
//! layers, Adam, torch's default `Linear` init), whose backward pass skips gradients nobody
//! needs (the critic's weights during the actor update). Each product runs on one thread;
//! the critics, which do not depend on each other, run side by side on the current rayon
//! pool. Weights are drawn from a seeded ChaCha RNG, so the same seed gives the same
//! networks bit for bit, on any number of threads.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::environment::Environment;
use super::error::AgentError;
use super::replay::{Batch, ReplayBuffer};
pub(crate) use crate::nn::Adam;
use crate::nn::{
    Activation, AdamConfig, Dense, Parallelism, act_grad, dense_backward, dense_forward,
    torch_uniform,
};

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

/// A multilayer perceptron: ReLU between layers, identity or tanh at the output.
///
/// Parameters live in host vectors (`w` row-major `[in, out]`, so `y = x w + b`).
#[derive(Debug, Clone)]
pub(crate) struct Mlp {
    pub(crate) dims: Vec<usize>,
    /// `w0, b0, w1, b1, ...`
    pub(crate) params: Vec<Vec<f32>>,
    tanh_out: bool,
}

/// What a forward pass keeps for the backward pass: every layer's input, and the output.
struct Cache {
    rows: usize,
    inputs: Vec<Vec<f32>>,
    out: Vec<f32>,
}

impl Mlp {
    /// PyTorch's default `Linear` init: weights and biases uniform in +-1/sqrt(fan_in).
    fn new(dims: Vec<usize>, tanh_out: bool, rng: &mut ChaCha8Rng) -> Result<Self, AgentError> {
        let mut params = Vec::new();
        for l in dims.windows(2) {
            let (fan_in, fan_out) = (l[0], l[1]);
            let mut w = Vec::new();
            torch_uniform(rng, fan_in * fan_out, fan_in, &mut w);
            // Drawn in PyTorch's [out, in] order, stored transposed.
            params.push(transpose(&w, fan_out, fan_in));
            let mut b = Vec::new();
            torch_uniform(rng, fan_out, fan_in, &mut b);
            params.push(b);
        }
        Self::from_params(dims, params, tanh_out)
    }

    /// A network from its parameters; errors when they do not match the layer sizes.
    pub(crate) fn from_params(
        dims: Vec<usize>,
        params: Vec<Vec<f32>>,
        tanh_out: bool,
    ) -> Result<Self, AgentError> {
        let shapes = Self::shapes(&dims);
        let fits = params.len() == shapes.len()
            && params
                .iter()
                .zip(&shapes)
                .all(|(p, s)| p.len() == s.iter().product::<usize>());
        if dims.len() < 2 || !fits {
            return Err(AgentError::Config(format!(
                "network parameters do not match the layer sizes {dims:?}"
            )));
        }
        Ok(Self {
            dims,
            params,
            tanh_out,
        })
    }

    /// Shapes of the parameters, in `params` order.
    pub(crate) fn shapes(dims: &[usize]) -> Vec<Vec<usize>> {
        dims.windows(2)
            .flat_map(|l| [vec![l[0], l[1]], vec![l[1]]])
            .collect()
    }

    /// Layer `l`.
    fn layer(&self, l: usize) -> Dense<'_> {
        Dense {
            params: &self.params[2 * l],
            w_off: 0,
            bias: &self.params[2 * l + 1],
            n_in: self.dims[l],
            n_out: self.dims[l + 1],
        }
    }

    /// Layer `l`'s activation: ReLU, and at the output tanh or none.
    fn activation(&self, l: usize) -> Option<Activation> {
        if l + 2 < self.dims.len() {
            Some(Activation::Relu)
        } else if self.tanh_out {
            Some(Activation::ExactTanh)
        } else {
            None
        }
    }

    /// The output for one input row.
    pub(crate) fn act_one(&self, x: &[f32]) -> Result<Vec<f32>, AgentError> {
        if x.len() != self.dims[0] {
            return Err(AgentError::Size {
                what: "network input",
                expected: self.dims[0],
                found: x.len(),
            });
        }
        Ok(self.forward(x.to_vec(), 1).out)
    }

    /// Forward pass of a row-major `rows x in` input (its length checked by the caller).
    fn forward(&self, x: Vec<f32>, rows: usize) -> Cache {
        let n_layers = self.dims.len() - 1;
        let mut inputs = Vec::with_capacity(n_layers);
        let mut h = x;
        for l in 0..n_layers {
            let mut y = vec![0.0; rows * self.dims[l + 1]];
            dense_forward(
                self.layer(l),
                rows,
                &h,
                &mut y,
                self.activation(l),
                Parallelism::None,
            );
            inputs.push(h);
            h = y;
        }
        Cache {
            rows,
            inputs,
            out: h,
        }
    }

    /// Backward pass from `g`, the loss gradient at the last layer's pre-activation.
    /// Returns the parameter gradients (when `params`; else none) and the input gradient
    /// (when `input`).
    fn backward(
        &self,
        cache: &Cache,
        mut g: Vec<f32>,
        params: bool,
        input: bool,
    ) -> (Vec<Vec<f32>>, Option<Vec<f32>>) {
        let rows = cache.rows;
        let mut grads: Vec<Vec<f32>> = if params {
            self.params.iter().map(|p| vec![0.0; p.len()]).collect()
        } else {
            Vec::new()
        };
        for l in (0..self.dims.len() - 1).rev() {
            let need_dx = l > 0 || input;
            let mut dx = vec![0.0; if need_dx { rows * self.dims[l] } else { 0 }];
            let layer_grads = grads.get_mut(2 * l..2 * l + 2).and_then(|wb| match wb {
                [w, b] => Some((&mut w[..], &mut b[..])),
                _ => None,
            });
            let dx_out = need_dx.then_some(&mut dx[..]);
            let x = &cache.inputs[l];
            dense_backward(
                self.layer(l),
                rows,
                x,
                &g,
                layer_grads,
                dx_out,
                Parallelism::None,
            );
            if l == 0 {
                return (grads, input.then_some(dx));
            }
            act_grad(&mut dx, x, Activation::Relu);
            g = dx;
        }
        (grads, None)
    }

    /// Polyak step towards `online`: `self = (1 - tau) self + tau online`.
    fn polyak(&mut self, online: &Mlp, tau: f32) {
        for (t, o) in self.params.iter_mut().zip(&online.params) {
            for (t, o) in t.iter_mut().zip(o) {
                *t = *t * (1.0 - tau) + o * tau;
            }
        }
    }
}

fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0.0; w.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = w[r * cols + c];
        }
    }
    t
}

/// Losses of one gradient step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Sum over critics of the mean squared TD error.
    pub critic_loss: f32,
    /// `-mean Q1(s, actor(s))`, when the actor was updated this step.
    pub actor_loss: Option<f32>,
}

/// The TD3/DDPG learner: actor, critics, their targets and optimisers.
#[derive(Debug, Clone)]
pub struct Td3 {
    pub(crate) config: Td3Config,
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
    pub(crate) actor: Mlp,
    pub(crate) actor_target: Mlp,
    pub(crate) critics: Vec<Mlp>,
    pub(crate) critic_targets: Vec<Mlp>,
    pub(crate) actor_opt: Adam,
    pub(crate) critic_opts: Vec<Adam>,
    pub(crate) n_updates: u64,
}

impl Td3 {
    /// Fresh networks for `obs_dim`/`act_dim`, initialised from `seed` (targets = online).
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        config: &Td3Config,
        seed: u64,
    ) -> Result<Self, AgentError> {
        config.validate()?;
        if obs_dim == 0 || act_dim == 0 {
            return Err(AgentError::Config(
                "observation and action sizes must be >= 1".into(),
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(STREAM_INIT);
        let actor_dims = [&[obs_dim][..], &config.hidden, &[act_dim]].concat();
        let critic_dims = [&[obs_dim + act_dim][..], &config.hidden, &[1]].concat();
        let actor = Mlp::new(actor_dims, true, &mut rng)?;
        let critics = (0..config.n_critics)
            .map(|_| Mlp::new(critic_dims.clone(), false, &mut rng))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            config: config.clone(),
            obs_dim,
            act_dim,
            actor_target: actor.clone(),
            actor_opt: adam_for(&actor, config),
            critic_opts: critics.iter().map(|c| adam_for(c, config)).collect(),
            critic_targets: critics.clone(),
            actor,
            critics,
            n_updates: 0,
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &Td3Config {
        &self.config
    }

    /// Observation and action sizes.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// Gradient steps taken so far.
    pub fn n_updates(&self) -> u64 {
        self.n_updates
    }

    /// The greedy action (no exploration noise), components in [-1, 1].
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        if obs.len() != self.obs_dim {
            return Err(AgentError::Size {
                what: "observation",
                expected: self.obs_dim,
                found: obs.len(),
            });
        }
        Ok(self.actor.forward(obs.to_vec(), 1).out)
    }

    /// Greedy actions of `rows` observations stacked row-major.
    pub fn act_batch(&self, obs: &[f32], rows: usize) -> Result<Vec<f32>, AgentError> {
        if obs.len() != rows * self.obs_dim {
            return Err(AgentError::Size {
                what: "observation batch",
                expected: rows * self.obs_dim,
                found: obs.len(),
            });
        }
        Ok(self.actor.forward(obs.to_vec(), rows).out)
    }

    /// Every parameter as flat vectors, named (`actor.0.weight` is `[in, out]` row-major).
    pub fn named_params(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        fn add<'a>(out: &mut Vec<(String, Vec<usize>, &'a [f32])>, prefix: &str, net: &'a Mlp) {
            for (i, (p, shape)) in net.params.iter().zip(Mlp::shapes(&net.dims)).enumerate() {
                let kind = if i % 2 == 0 { "weight" } else { "bias" };
                out.push((format!("{prefix}.{}.{kind}", i / 2), shape, p.as_slice()));
            }
        }
        let mut out = Vec::new();
        add(&mut out, "actor", &self.actor);
        add(&mut out, "actor_target", &self.actor_target);
        for (k, (c, t)) in self.critics.iter().zip(&self.critic_targets).enumerate() {
            add(&mut out, &format!("critic{k}"), c);
            add(&mut out, &format!("critic_target{k}"), t);
        }
        out
    }

    fn critic_input(&self, obs: &[f32], act: &[f32], rows: usize) -> Vec<f32> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut x = Vec::with_capacity(rows * (od + ad));
        for (o, a) in obs.chunks_exact(od).zip(act.chunks_exact(ad)) {
            x.extend_from_slice(o);
            x.extend_from_slice(a);
        }
        x
    }

    /// One gradient step on `batch` (SB3's `TD3.train` with `gradient_steps = 1`); `rng`
    /// draws the target smoothing noise.
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> Result<UpdateStats, AgentError> {
        let rows = batch.reward.len();
        let c = &self.config;
        if rows == 0
            || batch.obs.len() != rows * self.obs_dim
            || batch.act.len() != rows * self.act_dim
        {
            return Err(AgentError::Size {
                what: "batch",
                expected: rows * self.obs_dim,
                found: batch.obs.len(),
            });
        }
        self.n_updates += 1;
        // Target: r + gamma (1 - terminated) min_i Q'_i(s', clip(pi'(s') + clip(eps))).
        let mut next_act = self.actor_target.forward(batch.next_obs.clone(), rows).out;
        if c.target_policy_noise > 0.0 {
            let (sigma, clip) = (c.target_policy_noise as f32, c.target_noise_clip as f32);
            for a in &mut next_act {
                let eps: f32 = StandardNormal.sample(rng);
                *a = (*a + (eps * sigma).clamp(-clip, clip)).clamp(-1.0, 1.0);
            }
        }
        let xn = self.critic_input(&batch.next_obs, &next_act, rows);
        let target_qs: Vec<Vec<f32>> = self
            .critic_targets
            .par_iter()
            .map(|t| t.forward(xn.clone(), rows).out)
            .collect();
        let mut next_q = vec![f32::INFINITY; rows];
        for q in target_qs {
            for (m, q) in next_q.iter_mut().zip(q) {
                *m = m.min(q);
            }
        }
        let gamma = c.gamma as f32;
        let y: Vec<f32> = (0..rows)
            .map(|i| batch.reward[i] + (1.0 - batch.done[i]) * gamma * next_q[i])
            .collect();

        // Critics, side by side: minimise sum_i mean (Q_i(s, a) - y)^2.
        let x = self.critic_input(&batch.obs, &batch.act, rows);
        let squared_errors: Vec<Vec<f32>> = self
            .critics
            .par_iter_mut()
            .zip(self.critic_opts.par_iter_mut())
            .map(|(critic, opt)| critic_step(critic, opt, x.clone(), &y))
            .collect();
        // summed in critic order, so that the loss does not depend on the threads
        let critic_loss = squared_errors.iter().flatten().fold(0.0f32, |s, e| s + e);

        // Delayed actor: minimise -mean Q1(s, pi(s)); then move all targets.
        let mut actor_loss = None;
        let tau = c.tau as f32;
        if self.n_updates.is_multiple_of(c.policy_delay) {
            actor_loss = Some(self.actor_step(batch));
            self.critic_targets
                .par_iter_mut()
                .zip(self.critics.par_iter())
                .for_each(|(t, o)| t.polyak(o, tau));
            self.actor_target.polyak(&self.actor, tau);
        }
        Ok(UpdateStats {
            critic_loss,
            actor_loss,
        })
    }

    /// One actor step through the first critic; returns the actor loss.
    fn actor_step(&mut self, batch: &Batch) -> f32 {
        let rows = batch.reward.len();
        let acache = self.actor.forward(batch.obs.clone(), rows);
        let xa = self.critic_input(&batch.obs, &acache.out, rows);
        let qcache = self.critics[0].forward(xa, rows);
        let loss = -qcache.out.iter().sum::<f32>() / rows as f32;
        let (_, dx) =
            self.critics[0].backward(&qcache, vec![-1.0 / rows as f32; rows], false, true);
        let dx = dx.unwrap_or_default();
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut ga = Vec::with_capacity(rows * ad);
        for dxr in dx.chunks_exact(od + ad) {
            ga.extend_from_slice(&dxr[od..]);
        }
        act_grad(&mut ga, &acache.out, Activation::ExactTanh);
        let (grads, _) = self.actor.backward(&acache, ga, true, false);
        self.actor_opt
            .step(&mut self.actor.params, &grads, Parallelism::None);
        loss
    }
}

/// One step of `critic` towards the targets `y` on inputs `x`; returns each row's share of
/// the mean squared error.
fn critic_step(critic: &mut Mlp, opt: &mut Adam, x: Vec<f32>, y: &[f32]) -> Vec<f32> {
    let rows = y.len();
    let cache = critic.forward(x, rows);
    let mut errors = Vec::with_capacity(rows);
    let mut g = Vec::with_capacity(rows);
    for (q, y) in cache.out.iter().zip(y) {
        errors.push((q - y) * (q - y) / rows as f32);
        g.push(2.0 * (q - y) / rows as f32);
    }
    let (grads, _) = critic.backward(&cache, g, true, false);
    opt.step(&mut critic.params, &grads, Parallelism::None);
    errors
}

/// Fresh Adam state for `net`'s parameters.
fn adam_for(net: &Mlp, c: &Td3Config) -> Adam {
    Adam::new(c.adam(), net.params.iter().map(Vec::len))
}

const STREAM_INIT: u64 = 0;
pub(crate) const STREAM_EXPLORE: u64 = 1;
pub(crate) const STREAM_SAMPLE: u64 = 2;
pub(crate) const STREAM_SMOOTH: u64 = 3;

pub use crate::seeds::episode_seed;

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

/// What one [`Trainer::step`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// Timesteps done, this one included.
    pub step: u64,
    /// The action taken (normalised).
    pub action: Vec<f32>,
    /// The reward received.
    pub reward: f32,
    /// The return of the episode this step finished, if it finished one.
    pub episode_return: Option<f32>,
    /// Running mean reward over the curve window.
    pub running_mean_reward: f32,
    /// Losses of the last gradient step taken in this timestep, if any.
    pub update: Option<UpdateStats>,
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

pub(crate) fn rng_with_stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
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

#[cfg(test)]
mod oracle;
