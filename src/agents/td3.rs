//! TD3 (Fujimoto et al. 2018) as Stable-Baselines3 implements it, and DDPG as its special
//! case (one critic, policy delay 1, no target smoothing), on candle tensors.
//!
//! The networks are plain multilayer perceptrons; the matrix products run through candle's
//! CPU matmul (gemm), while the backward pass is written out by hand: for these small
//! 400-300 networks a general autograd graph costs more than the arithmetic, and the hand
//! pass skips gradients nobody needs (the critic's weights during the actor update).
//! Element-wise work (bias, ReLU, tanh, Adam, Polyak) runs on the tensors' buffers in place
//! of chains of allocating tensor ops. Weights are drawn from a seeded ChaCha RNG with
//! PyTorch's default `Linear` init, so the same seed gives the same networks bit for bit.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};

use candle_core::{Device, Storage, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::environment::Environment;
use super::error::AgentError;
use super::replay::{Batch, ReplayBuffer};

/// Which member of the family: the two differ only in the defaults of [`Td3Config`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// Twin critics, delayed actor updates, target policy smoothing.
    Td3,
    /// One critic, actor updated every step, no target smoothing.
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

/// Runs `f` on the contiguous f32 buffer of a CPU tensor, without copying.
fn read<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R, AgentError> {
    let (storage, layout) = t.storage_and_layout();
    match (&*storage, layout.contiguous_offsets()) {
        (Storage::Cpu(cpu), Some((a, b))) => Ok(f(&cpu.as_slice::<f32>()?[a..b])),
        _ => Err(candle_core::Error::Msg("expected a contiguous f32 CPU tensor".into()).into()),
    }
}

/// A multilayer perceptron: ReLU between layers, identity or tanh at the output.
///
/// Parameters live in host vectors (`w` row-major `[in, out]`, so `y = x w + b`); the weight
/// matrices are mirrored as candle tensors for the matmuls, refreshed after each change.
#[derive(Debug, Clone)]
pub(crate) struct Mlp {
    pub(crate) dims: Vec<usize>,
    /// `w0, b0, w1, b1, ...`
    pub(crate) params: Vec<Vec<f32>>,
    weights: Vec<Tensor>,
    tanh_out: bool,
}

/// What a forward pass keeps for the backward pass: every layer's input, and the output.
struct Cache {
    inputs: Vec<Tensor>,
    out: Vec<f32>,
}

impl Mlp {
    /// PyTorch's default `Linear` init: weights and biases uniform in +-1/sqrt(fan_in).
    fn new(dims: Vec<usize>, tanh_out: bool, rng: &mut ChaCha8Rng) -> Result<Self, AgentError> {
        let mut params = Vec::new();
        for l in dims.windows(2) {
            let (fan_in, fan_out) = (l[0], l[1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let mut w: Vec<f32> = (0..fan_in * fan_out)
                .map(|_| rng.random_range(-bound..bound))
                .collect();
            // Drawn in PyTorch's [out, in] order, stored transposed.
            w = transpose(&w, fan_out, fan_in);
            let b: Vec<f32> = (0..fan_out)
                .map(|_| rng.random_range(-bound..bound))
                .collect();
            params.push(w);
            params.push(b);
        }
        Self::from_params(dims, params, tanh_out)
    }

    pub(crate) fn from_params(
        dims: Vec<usize>,
        params: Vec<Vec<f32>>,
        tanh_out: bool,
    ) -> Result<Self, AgentError> {
        let mut m = Self {
            dims,
            params,
            weights: Vec::new(),
            tanh_out,
        };
        m.refresh()?;
        Ok(m)
    }

    /// Shapes of the parameters, in `params` order.
    pub(crate) fn shapes(dims: &[usize]) -> Vec<Vec<usize>> {
        dims.windows(2)
            .flat_map(|l| [vec![l[0], l[1]], vec![l[1]]])
            .collect()
    }

    fn refresh(&mut self) -> Result<(), AgentError> {
        self.weights.clear();
        for (l, d) in self.dims.windows(2).enumerate() {
            self.weights.push(Tensor::from_vec(
                self.params[2 * l].clone(),
                (d[0], d[1]),
                &Device::Cpu,
            )?);
        }
        Ok(())
    }

    /// The output for one input row.
    pub(crate) fn act_one(&self, x: &[f32]) -> Result<Vec<f32>, AgentError> {
        Ok(self.forward(x.to_vec(), 1)?.out)
    }

    /// Forward pass of a row-major `rows x in` input.
    fn forward(&self, x: Vec<f32>, rows: usize) -> Result<Cache, AgentError> {
        let _scope = MatmulScope::enter();
        let n_layers = self.weights.len();
        let mut h = Tensor::from_vec(x, (rows, self.dims[0]), &Device::Cpu)?;
        let mut inputs = Vec::with_capacity(n_layers);
        for (l, w) in self.weights.iter().enumerate() {
            let z = h.matmul(w)?;
            let bias = &self.params[2 * l + 1];
            let last = l + 1 == n_layers;
            let tanh = self.tanh_out;
            let out = read(&z, |z| {
                let mut out = Vec::with_capacity(z.len());
                for row in z.chunks_exact(bias.len()) {
                    let row = row.iter().zip(bias).map(|(v, b)| v + b);
                    if !last {
                        out.extend(row.map(|s| s.max(0.0)));
                    } else if tanh {
                        out.extend(row.map(f32::tanh));
                    } else {
                        out.extend(row);
                    }
                }
                out
            })?;
            inputs.push(h);
            if last {
                return Ok(Cache { inputs, out });
            }
            h = Tensor::from_vec(out, (rows, self.dims[l + 1]), &Device::Cpu)?;
        }
        Ok(Cache {
            inputs,
            out: Vec::new(),
        })
    }

    /// Backward pass from `g`, the loss gradient at the last layer's pre-activation.
    /// Returns the parameter gradients (when `params`) and the input gradient (when `input`).
    fn backward(
        &self,
        cache: &Cache,
        mut g: Vec<f32>,
        params: bool,
        input: bool,
    ) -> Result<(Vec<Tensor>, Option<Vec<f32>>), AgentError> {
        let _scope = MatmulScope::enter();
        let rows = cache.inputs[0].dims()[0];
        let mut grads = vec![None; self.params.len()];
        for l in (0..self.weights.len()).rev() {
            let out = self.dims[l + 1];
            if params {
                let mut db = vec![0.0f32; out];
                for row in g.chunks_exact(out) {
                    for (d, v) in db.iter_mut().zip(row) {
                        *d += v;
                    }
                }
                grads[2 * l + 1] = Some(Tensor::from_vec(db, out, &Device::Cpu)?);
            }
            let gt = Tensor::from_vec(g, (rows, out), &Device::Cpu)?;
            if params {
                grads[2 * l] = Some(cache.inputs[l].t()?.matmul(&gt)?);
            }
            if l == 0 && !input {
                break;
            }
            let gp = gt.matmul(&self.weights[l].t()?)?;
            g = if l == 0 {
                read(&gp, <[f32]>::to_vec)?
            } else {
                read(&gp, |gp| {
                    read(&cache.inputs[l], |h| {
                        gp.iter()
                            .zip(h)
                            .map(|(g, h)| if *h > 0.0 { *g } else { 0.0 })
                            .collect()
                    })
                })??
            };
            if l == 0 {
                return Ok((grads.into_iter().flatten().collect(), Some(g)));
            }
        }
        Ok((grads.into_iter().flatten().collect(), None))
    }

    /// Polyak step towards `online`: `self = (1 - tau) self + tau online`.
    fn polyak(&mut self, online: &Mlp, tau: f32) -> Result<(), AgentError> {
        for (t, o) in self.params.iter_mut().zip(&online.params) {
            for (t, o) in t.iter_mut().zip(o) {
                *t = *t * (1.0 - tau) + o * tau;
            }
        }
        self.refresh()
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

/// Moments below this are flushed to zero (see [`Adam::step`]).
const TINY: f32 = 1e-30;

/// Adam without weight decay, as `torch.optim.Adam` computes it; its state can be saved.
#[derive(Debug, Clone)]
pub(crate) struct Adam {
    pub(crate) t: u64,
    pub(crate) m: Vec<Vec<f32>>,
    pub(crate) v: Vec<Vec<f32>>,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    fn new(net: &Mlp, c: &Td3Config) -> Self {
        let zeros: Vec<Vec<f32>> = net.params.iter().map(|p| vec![0.0; p.len()]).collect();
        Self {
            t: 0,
            m: zeros.clone(),
            v: zeros,
            lr: c.learning_rate,
            beta1: c.adam_beta1,
            beta2: c.adam_beta2,
            eps: c.adam_eps,
        }
    }

    pub(crate) fn restore(c: &Td3Config, t: u64, m: Vec<Vec<f32>>, v: Vec<Vec<f32>>) -> Self {
        Self {
            t,
            m,
            v,
            lr: c.learning_rate,
            beta1: c.adam_beta1,
            beta2: c.adam_beta2,
            eps: c.adam_eps,
        }
    }

    fn step(&mut self, net: &mut Mlp, grads: &[Tensor]) -> Result<(), AgentError> {
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2_sqrt = (1.0 - self.beta2.powi(t)).sqrt();
        let step_size = (self.lr / bc1) as f32;
        let (b1, b2, eps, inv_bc2) = (
            self.beta1 as f32,
            self.beta2 as f32,
            self.eps as f32,
            (1.0 / bc2_sqrt) as f32,
        );
        for (((p, m), v), g) in net
            .params
            .iter_mut()
            .zip(&mut self.m)
            .zip(&mut self.v)
            .zip(grads)
        {
            read(g, |g| {
                let n = p.len().min(g.len()).min(m.len()).min(v.len());
                let (p, m, v, g) = (&mut p[..n], &mut m[..n], &mut v[..n], &g[..n]);
                for i in 0..n {
                    // Moments of parameters whose gradient stays zero (dead ReLU units) decay
                    // geometrically into subnormal floats, which are ~100x slower on x86:
                    // flush them to zero (their contribution is below 1e-30 anyway).
                    let nm = b1 * m[i] + (1.0 - b1) * g[i];
                    let nv = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                    m[i] = if nm.abs() < TINY { 0.0 } else { nm };
                    v[i] = if nv < TINY { 0.0 } else { nv };
                    p[i] -= step_size * m[i] / (v[i].sqrt() * inv_bc2 + eps);
                }
            })?;
        }
        net.refresh()
    }
}

/// Whether TD3's candle matmuls (the gemm crate) may split across threads; single by default.
///
/// gemm's threading threshold is process-wide, so a learner sets it only for the duration
/// of its own calls ([`MatmulScope`]) and restores it after: the CNN in the same process
/// keeps its own threading. Single-threaded is the default because for batch-100 400-300
/// networks the products are too small to split well (on the 2-core reference machine one
/// thread gave more updates/s than two; see `bench td3`).
static MATMUL_MULTITHREADED: AtomicBool = AtomicBool::new(false);

/// Chooses whether TD3's matmuls may use several threads (for `bench td3`).
pub fn set_matmul_multithreaded(multi: bool) {
    MATMUL_MULTITHREADED.store(multi, Ordering::SeqCst);
}

/// gemm's threading threshold set for TD3's calls while alive; the previous value comes back on drop.
pub(crate) struct MatmulScope(usize);

impl MatmulScope {
    pub(crate) fn enter() -> Self {
        let previous = gemm::get_threading_threshold();
        if !MATMUL_MULTITHREADED.load(Ordering::SeqCst) {
            gemm::set_threading_threshold(usize::MAX);
        }
        Self(previous)
    }
}

impl Drop for MatmulScope {
    fn drop(&mut self) {
        gemm::set_threading_threshold(self.0);
    }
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
            actor_opt: Adam::new(&actor, config),
            critic_opts: critics.iter().map(|c| Adam::new(c, config)).collect(),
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
        Ok(self.actor.forward(obs.to_vec(), 1)?.out)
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
        Ok(self.actor.forward(obs.to_vec(), rows)?.out)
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
        let _scope = MatmulScope::enter();
        self.n_updates += 1;
        // Target: r + gamma (1 - terminated) min_i Q'_i(s', clip(pi'(s') + clip(eps))).
        let mut next_act = self.actor_target.forward(batch.next_obs.clone(), rows)?.out;
        if c.target_policy_noise > 0.0 {
            let (sigma, clip) = (c.target_policy_noise as f32, c.target_noise_clip as f32);
            for a in &mut next_act {
                let eps: f32 = StandardNormal.sample(rng);
                *a = (*a + (eps * sigma).clamp(-clip, clip)).clamp(-1.0, 1.0);
            }
        }
        let xn = self.critic_input(&batch.next_obs, &next_act, rows);
        let mut next_q = vec![f32::INFINITY; rows];
        for t in &self.critic_targets {
            let q = t.forward(xn.clone(), rows)?.out;
            for (m, q) in next_q.iter_mut().zip(q) {
                *m = m.min(q);
            }
        }
        let gamma = c.gamma as f32;
        let y: Vec<f32> = (0..rows)
            .map(|i| batch.reward[i] + (1.0 - batch.done[i]) * gamma * next_q[i])
            .collect();

        // Critics: minimise sum_i mean (Q_i(s, a) - y)^2.
        let x = self.critic_input(&batch.obs, &batch.act, rows);
        let mut critic_loss = 0.0f32;
        for (critic, opt) in self.critics.iter_mut().zip(&mut self.critic_opts) {
            let cache = critic.forward(x.clone(), rows)?;
            let mut g = Vec::with_capacity(rows);
            for (q, y) in cache.out.iter().zip(&y) {
                critic_loss += (q - y) * (q - y) / rows as f32;
                g.push(2.0 * (q - y) / rows as f32);
            }
            let (grads, _) = critic.backward(&cache, g, true, false)?;
            opt.step(critic, &grads)?;
        }

        // Delayed actor: minimise -mean Q1(s, pi(s)); then move all targets.
        let mut actor_loss = None;
        if self.n_updates.is_multiple_of(c.policy_delay) {
            let tau = c.tau as f32;
            let acache = self.actor.forward(batch.obs.clone(), rows)?;
            let xa = self.critic_input(&batch.obs, &acache.out, rows);
            let qcache = self.critics[0].forward(xa, rows)?;
            actor_loss = Some(-qcache.out.iter().sum::<f32>() / rows as f32);
            let (_, dx) =
                self.critics[0].backward(&qcache, vec![-1.0 / rows as f32; rows], false, true)?;
            let dx = dx.unwrap_or_default();
            let (od, ad) = (self.obs_dim, self.act_dim);
            let mut ga = Vec::with_capacity(rows * ad);
            for (dxr, ar) in dx.chunks_exact(od + ad).zip(acache.out.chunks_exact(ad)) {
                for (d, a) in dxr[od..].iter().zip(ar) {
                    ga.push(d * (1.0 - a * a));
                }
            }
            let (grads, _) = self.actor.backward(&acache, ga, true, false)?;
            self.actor_opt.step(&mut self.actor, &grads)?;
            for (t, o) in self.critic_targets.iter_mut().zip(&self.critics) {
                t.polyak(o, tau)?;
            }
            self.actor_target.polyak(&self.actor, tau)?;
        }
        Ok(UpdateStats {
            critic_loss,
            actor_loss,
        })
    }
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
        let (od, ad) = self.agent.dims();
        if env.obs_dim() != od || env.act_dim() != ad {
            let (what, policy, e) = if env.obs_dim() != od {
                ("observation", od, env.obs_dim())
            } else {
                ("action", ad, env.act_dim())
            };
            return Err(AgentError::DimMismatch {
                path: "<trainer>".into(),
                what,
                policy,
                env: e,
            });
        }
        let obs = match self.obs.take() {
            Some(o) => o,
            None => {
                let o = env.reset(episode_seed(self.seed, self.episodes_started));
                self.episodes_started += 1;
                self.episode_return = 0.0;
                if o.len() != od {
                    return Err(AgentError::Size {
                        what: "observation",
                        expected: od,
                        found: o.len(),
                    });
                }
                o
            }
        };
        let c = &self.agent.config;
        let action: Vec<f32> = if self.steps_done < c.learning_starts {
            (0..ad)
                .map(|_| self.explore_rng.random_range(-1.0f32..=1.0))
                .collect()
        } else {
            let sigma = c.exploration_noise as f32;
            let mut a = self.agent.act(&obs)?;
            for a in &mut a {
                let eps: f32 = StandardNormal.sample(&mut self.explore_rng);
                *a = (*a + sigma * eps).clamp(-1.0, 1.0);
            }
            a
        };
        let tr = env.step(&action)?;
        if tr.obs.len() != od {
            return Err(AgentError::Size {
                what: "observation",
                expected: od,
                found: tr.obs.len(),
            });
        }
        self.buffer
            .push(&obs, &action, tr.reward, &tr.obs, tr.terminated)?;
        self.steps_done += 1;
        self.episode_return += tr.reward;

        // Curve.
        self.window.push_back(tr.reward);
        self.window_sum += f64::from(tr.reward);
        if self.window.len() > self.curve.window {
            self.window_sum -= f64::from(self.window.pop_front().unwrap_or(0.0));
        }
        let running = (self.window_sum / self.window.len() as f64) as f32;
        self.curve.running_mean_reward.push(running);
        let mut episode_return = None;
        if tr.done() {
            self.curve.episode_rewards.push(self.episode_return);
            self.curve.episode_end_steps.push(self.steps_done);
            episode_return = Some(self.episode_return);
        } else {
            self.obs = Some(tr.obs);
        }

        // Training.
        let mut update = None;
        let c = &self.agent.config;
        if self.steps_done > c.learning_starts && self.steps_done.is_multiple_of(c.train_freq) {
            let (n, bs) = (c.gradient_steps, c.batch_size);
            for _ in 0..n {
                self.buffer
                    .sample_into(bs, &mut self.sample_rng, &mut self.batch);
                update = Some(self.agent.update(&self.batch, &mut self.smooth_rng)?);
            }
        }
        Ok(StepInfo {
            step: self.steps_done,
            action,
            reward: tr.reward,
            episode_return,
            running_mean_reward: running,
            update,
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
