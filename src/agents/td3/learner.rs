//! The TD3/DDPG learner [`Td3`]: its networks, targets and optimisers, greedy actions, and
//! one gradient step (twin critics side by side, then the delayed actor and Polyak targets).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use super::STREAM_INIT;
use super::config::Td3Config;
use super::mlp::Mlp;
use crate::agents::error::AgentError;
use crate::agents::replay::Batch;
use crate::nn::{Activation, Adam, Parallelism, act_grad};
use crate::observe::reports::UpdateStats;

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

    pub(super) fn critic_input(&self, obs: &[f32], act: &[f32], rows: usize) -> Vec<f32> {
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
