//! Policy directories: `weights.safetensors` (every network, Adam state), optional
//! `replay.safetensors`, and `policy.json` (algorithm, hyperparameters, seed, steps, program
//! version, training curve, sizes, what it was trained on). Written whole or not at all.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use super::error::AgentError;
use super::replay::ReplayBuffer;
use super::td3::{Adam, Algorithm, Mlp, Td3, Td3Config, Trainer, TrainingCurve};

/// Name of the metadata file in a policy directory.
pub const POLICY_JSON: &str = "policy.json";
/// Name of the weights file in a policy directory.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// Name of the optional replay buffer file in a policy directory.
pub const REPLAY_FILE: &str = "replay.safetensors";
/// Version of the policy directory layout.
pub const POLICY_FORMAT: u32 = 2;

/// What a stacking policy was trained on: everything that changes how it behaves when
/// loaded again, as typed fields (a policy without them is refused, not run unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StackingInfo {
    /// The scene file.
    pub scene_file: String,
    /// The scene's name (its action space and optimum; checked on loading).
    pub scene_name: String,
    /// A hash of the scene file.
    pub scene_hash: String,
    /// The preset trained.
    pub preset: String,
    /// The object it learned to stack.
    pub theme: String,
    /// The hand tremor it acts with afterwards (action units).
    pub tremor: f32,
    /// The scene's noise models during training (observation noise reaches the policy).
    pub noise: crate::scene::Noise,
    /// The observation's components, in order: a policy acts, or is fine-tuned, only where
    /// they are the same (policies written before this field had the paper's layout).
    #[serde(default = "paper_observation")]
    pub observation: Vec<String>,
    /// The policy this one was fine-tuned from (`train --init-from`), if any.
    #[serde(default)]
    pub parent: Option<ParentPolicy>,
}

fn paper_observation() -> Vec<String> {
    crate::scene::ObservationSpec::default().layout()
}

/// The policy a fine-tuned one started from: where it was and what it had learned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParentPolicy {
    /// Its directory, as given.
    pub dir: String,
    /// The scene, preset and object it was trained on.
    pub scene_name: String,
    pub preset: String,
    pub theme: String,
    /// Its timesteps.
    pub steps: u64,
}

/// Provenance of a policy: set for the stacking world; absent for other environments
/// (the pendulum benchmark).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyInfo {
    /// What the stacking policy was trained on.
    pub stacking: Option<StackingInfo>,
}

/// What `--resume` needs beyond the weights: optimiser steps and RNG positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResumeState {
    /// Episodes begun so far (the next reset uses the next episode seed).
    pub episodes_started: u64,
    /// Adam step counts: actor, then each critic.
    pub adam_steps: Vec<u64>,
    /// ChaCha word positions (decimal u128) of the exploration, sampling, smoothing RNGs.
    pub rng_word_pos: [String; 3],
    /// Capacity and next slot of the saved replay buffer, when saved.
    pub replay: Option<(usize, usize)>,
}

/// The contents of `policy.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// Layout version ([`POLICY_FORMAT`]).
    pub format: u32,
    /// TD3 or DDPG.
    pub algorithm: Algorithm,
    /// Every hyperparameter.
    pub config: Td3Config,
    /// The run's seed.
    pub seed: u64,
    /// Timesteps trained.
    pub steps: u64,
    /// Gradient steps taken.
    pub n_updates: u64,
    /// `CARGO_PKG_VERSION` of the program that wrote it.
    pub program_version: String,
    /// Observation size the policy expects.
    pub obs_dim: usize,
    /// Action size the policy produces.
    pub act_dim: usize,
    /// Caller-provided provenance.
    pub info: PolicyInfo,
    /// Reward per episode and running mean reward per timestep.
    pub curve: TrainingCurve,
    /// State for continuing the run.
    pub resume: ResumeState,
}

fn tensor(data: &[f32], shape: &[usize]) -> Result<Tensor, AgentError> {
    Ok(Tensor::from_slice(data, shape, &Device::Cpu)?)
}

/// Writes `trainer` (networks, Adam state, curve, and the replay buffer when `with_replay`)
/// to the directory `dir`, replacing it atomically. Returns the metadata written.
pub fn save_trainer(
    dir: &Path,
    trainer: &Trainer,
    info: &PolicyInfo,
    with_replay: bool,
) -> Result<PolicyMeta, AgentError> {
    let agent = trainer.agent();
    let mut tensors: HashMap<String, Tensor> = HashMap::new();
    for (name, shape, data) in agent.named_params() {
        tensors.insert(name, tensor(data, &shape)?);
    }
    let opts = std::iter::once(("actor".to_owned(), &agent.actor_opt, &agent.actor)).chain(
        agent
            .critic_opts
            .iter()
            .zip(&agent.critics)
            .enumerate()
            .map(|(k, (o, c))| (format!("critic{k}"), o, c)),
    );
    let mut adam_steps = Vec::new();
    for (name, opt, net) in opts {
        adam_steps.push(opt.t);
        for (i, shape) in Mlp::shapes(&net.dims).iter().enumerate() {
            tensors.insert(format!("adam.{name}.m.{i}"), tensor(&opt.m[i], shape)?);
            tensors.insert(format!("adam.{name}.v.{i}"), tensor(&opt.v[i], shape)?);
        }
    }
    let (od, ad) = agent.dims();
    let replay_tensors = if with_replay {
        let b = trainer.buffer();
        let n = b.len();
        let [o, a, r, no, t] = b.columns();
        let mut m = HashMap::new();
        m.insert("obs".to_owned(), tensor(o, &[n, od])?);
        m.insert("act".to_owned(), tensor(a, &[n, ad])?);
        m.insert("reward".to_owned(), tensor(r, &[n])?);
        m.insert("next_obs".to_owned(), tensor(no, &[n, od])?);
        m.insert("terminated".to_owned(), tensor(t, &[n])?);
        Some(m)
    } else {
        None
    };
    let meta = PolicyMeta {
        format: POLICY_FORMAT,
        algorithm: agent.config.algorithm,
        config: agent.config.clone(),
        seed: trainer.seed(),
        steps: trainer.steps_done(),
        n_updates: agent.n_updates(),
        program_version: env!("CARGO_PKG_VERSION").to_owned(),
        obs_dim: od,
        act_dim: ad,
        info: info.clone(),
        curve: trainer.curve().clone(),
        resume: ResumeState {
            episodes_started: trainer.episodes_started,
            adam_steps,
            rng_word_pos: [
                &trainer.explore_rng,
                &trainer.sample_rng,
                &trainer.smooth_rng,
            ]
            .map(|r| r.get_word_pos().to_string()),
            replay: with_replay.then(|| (trainer.buffer().capacity(), trainer.buffer().position())),
        },
    };
    let json = serde_json::to_vec_pretty(&meta)
        .map_err(|e| AgentError::Config(format!("cannot serialise policy.json: {e}")))?;
    crate::fsutil::write_dir_atomic(dir, |tmp| -> Result<(), WriteError> {
        candle_core::safetensors::save(&tensors, tmp.join(WEIGHTS_FILE))
            .map_err(AgentError::from)?;
        if let Some(rt) = &replay_tensors {
            candle_core::safetensors::save(rt, tmp.join(REPLAY_FILE)).map_err(AgentError::from)?;
        }
        std::fs::write(tmp.join(POLICY_JSON), &json)?;
        Ok(())
    })
    .map_err(|e| match e {
        WriteError::Io(e) => AgentError::io(dir, e),
        WriteError::Agent(e) => e,
    })?;
    Ok(meta)
}

/// Errors inside the atomic directory write (I/O ones get the directory's path after).
enum WriteError {
    Io(std::io::Error),
    Agent(AgentError),
}

impl From<std::io::Error> for WriteError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

impl From<AgentError> for WriteError {
    fn from(e: AgentError) -> Self {
        Self::Agent(e)
    }
}

/// A saved policy loaded for acting: the actor network and the metadata.
#[derive(Debug, Clone)]
pub struct LoadedPolicy {
    /// The directory's `policy.json`.
    pub meta: PolicyMeta,
    actor: Mlp,
}

impl LoadedPolicy {
    /// The greedy action for `obs` (components in [-1, 1]).
    pub fn act(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        if obs.len() != self.meta.obs_dim {
            return Err(AgentError::Size {
                what: "observation",
                expected: self.meta.obs_dim,
                found: obs.len(),
            });
        }
        self.actor.act_one(obs)
    }
}

/// Reads `policy.json` of the policy directory `dir` (refusing other formats).
pub fn read_meta(dir: &Path) -> Result<PolicyMeta, AgentError> {
    let p = dir.join(POLICY_JSON);
    let bytes = crate::limits::read_bounded(&p, crate::limits::MAX_MANIFEST_BYTES, "policy.json")
        .map_err(|e| match e {
        crate::limits::LimitError::Io { file, source } => AgentError::io(file, source),
        other => AgentError::corrupt(&p, other.to_string()),
    })?;
    let value: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| AgentError::corrupt(&p, format!("policy.json: {e}")))?;
    let format = value.get("format").and_then(serde_json::Value::as_u64);
    if format != Some(u64::from(POLICY_FORMAT)) {
        let found = format.map_or("none".to_owned(), |f| f.to_string());
        return Err(AgentError::corrupt(
            &p,
            format!(
                "policy format {found}; this program reads format {POLICY_FORMAT}: train the policy again"
            ),
        ));
    }
    let meta: PolicyMeta = serde_json::from_value(value)
        .map_err(|e| AgentError::corrupt(&p, format!("policy.json: {e}")))?;
    meta.config
        .validate()
        .map_err(|e| AgentError::corrupt(&p, e.to_string()))?;
    if meta.obs_dim == 0 || meta.act_dim == 0 {
        return Err(AgentError::corrupt(&p, "zero observation or action size"));
    }
    Ok(meta)
}

fn check_dims(
    dir: &Path,
    meta: &PolicyMeta,
    obs_dim: usize,
    act_dim: usize,
) -> Result<(), AgentError> {
    let path = dir.to_path_buf();
    if meta.obs_dim != obs_dim {
        return Err(AgentError::DimMismatch {
            path,
            what: "observation",
            policy: meta.obs_dim,
            env: obs_dim,
        });
    }
    if meta.act_dim != act_dim {
        return Err(AgentError::DimMismatch {
            path,
            what: "action",
            policy: meta.act_dim,
            env: act_dim,
        });
    }
    Ok(())
}

/// The tensors of a safetensors file, with shape-checked extraction.
struct Store {
    path: PathBuf,
    map: HashMap<String, Tensor>,
}

impl Store {
    fn open(path: PathBuf) -> Result<Self, AgentError> {
        if !path.exists() {
            return Err(AgentError::corrupt(&path, "file missing"));
        }
        let map = candle_core::safetensors::load(&path, &Device::Cpu)
            .map_err(|e| AgentError::corrupt(&path, format!("unreadable safetensors: {e}")))?;
        Ok(Self { path, map })
    }

    fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, AgentError> {
        let t = self
            .map
            .get(name)
            .ok_or_else(|| AgentError::corrupt(&self.path, format!("tensor `{name}` missing")))?;
        if t.dtype() != DType::F32 || t.dims() != shape {
            return Err(AgentError::corrupt(
                &self.path,
                format!(
                    "tensor `{name}` is {:?} {:?}, expected f32 {shape:?}",
                    t.dtype(),
                    t.dims()
                ),
            ));
        }
        let v = t.flatten_all()?.to_vec1::<f32>()?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(AgentError::corrupt(
                &self.path,
                format!("tensor `{name}` has non-finite values"),
            ));
        }
        Ok(v)
    }

    fn net(&self, prefix: &str, dims: &[usize], tanh_out: bool) -> Result<Mlp, AgentError> {
        let params = Mlp::shapes(dims)
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let kind = if i % 2 == 0 { "weight" } else { "bias" };
                self.get(&format!("{prefix}.{}.{kind}", i / 2), s)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Mlp::from_params(dims.to_vec(), params, tanh_out)
    }
}

fn net_dims(meta: &PolicyMeta) -> (Vec<usize>, Vec<usize>) {
    let h = &meta.config.hidden;
    (
        [&[meta.obs_dim][..], h, &[meta.act_dim]].concat(),
        [&[meta.obs_dim + meta.act_dim][..], h, &[1]].concat(),
    )
}

/// Loads the policy in `dir` for an environment with these sizes; errors (never panics) on
/// other sizes, missing files, or corrupt or mis-shaped weights.
pub fn load_policy(dir: &Path, obs_dim: usize, act_dim: usize) -> Result<LoadedPolicy, AgentError> {
    load_actor(dir, read_meta(dir)?, obs_dim, act_dim)
}

/// As [`load_policy`], with `dir`'s `policy.json` already read as `meta`.
pub fn load_actor(
    dir: &Path,
    meta: PolicyMeta,
    obs_dim: usize,
    act_dim: usize,
) -> Result<LoadedPolicy, AgentError> {
    check_dims(dir, &meta, obs_dim, act_dim)?;
    let store = Store::open(dir.join(WEIGHTS_FILE))?;
    let (adims, _) = net_dims(&meta);
    let actor = store.net("actor", &adims, true)?;
    Ok(LoadedPolicy { meta, actor })
}

/// Replaces `trainer`'s networks (actor, critics and their targets) by those of the policy
/// in `dir` (`train --init-from`, BabyVW's load-one-save-another); its optimiser state,
/// replay buffer and random streams stay the fresh run's. The policy's sizes, hidden layers
/// and critic count must be the run's; `meta` is `dir`'s `policy.json`, already read.
pub fn init_networks(
    dir: &Path,
    meta: &PolicyMeta,
    trainer: &mut Trainer,
) -> Result<(), AgentError> {
    let agent = trainer.agent_mut();
    check_dims(dir, meta, agent.obs_dim, agent.act_dim)?;
    let (ours, theirs) = (&agent.config, &meta.config);
    if ours.hidden != theirs.hidden || ours.n_critics != theirs.n_critics {
        return Err(AgentError::Config(format!(
            "{}: its networks (hidden {:?}, {} critics) are not this run's (hidden {:?}, {} critics)",
            dir.display(),
            theirs.hidden,
            theirs.n_critics,
            ours.hidden,
            ours.n_critics
        )));
    }
    let store = Store::open(dir.join(WEIGHTS_FILE))?;
    let (adims, cdims) = net_dims(meta);
    agent.actor = store.net("actor", &adims, true)?;
    agent.actor_target = store.net("actor_target", &adims, true)?;
    let critics = agent
        .critics
        .iter_mut()
        .zip(agent.critic_targets.iter_mut());
    for (k, (critic, target)) in critics.enumerate() {
        *critic = store.net(&format!("critic{k}"), &cdims, false)?;
        *target = store.net(&format!("critic_target{k}"), &cdims, false)?;
    }
    Ok(())
}

/// Loads a whole run from `dir` to continue it (`--resume`): networks, targets, Adam state,
/// RNG positions, curve, and the replay buffer if one was saved (else an empty one).
/// The interrupted episode is not restored: the next step starts a new one.
pub fn load_trainer(dir: &Path, obs_dim: usize, act_dim: usize) -> Result<Trainer, AgentError> {
    let meta = read_meta(dir)?;
    check_dims(dir, &meta, obs_dim, act_dim)?;
    let store = Store::open(dir.join(WEIGHTS_FILE))?;
    let (adims, cdims) = net_dims(&meta);
    let cfg = &meta.config;
    let json_path = dir.join(POLICY_JSON);
    let rs = &meta.resume;
    if rs.adam_steps.len() != 1 + cfg.n_critics {
        return Err(AgentError::corrupt(
            &json_path,
            "resume.adam_steps does not match n_critics",
        ));
    }
    let adam = |name: &str, dims: &[usize], t: u64| -> Result<Adam, AgentError> {
        let shapes = Mlp::shapes(dims);
        let m = shapes
            .iter()
            .enumerate()
            .map(|(i, s)| store.get(&format!("adam.{name}.m.{i}"), s))
            .collect::<Result<_, _>>()?;
        let v = shapes
            .iter()
            .enumerate()
            .map(|(i, s)| store.get(&format!("adam.{name}.v.{i}"), s))
            .collect::<Result<_, _>>()?;
        Ok(Adam::restore(cfg.adam(), t, m, v))
    };
    let mut critics = Vec::new();
    let mut critic_targets = Vec::new();
    let mut critic_opts = Vec::new();
    for k in 0..cfg.n_critics {
        critics.push(store.net(&format!("critic{k}"), &cdims, false)?);
        critic_targets.push(store.net(&format!("critic_target{k}"), &cdims, false)?);
        critic_opts.push(adam(&format!("critic{k}"), &cdims, rs.adam_steps[k + 1])?);
    }
    let agent = Td3 {
        config: cfg.clone(),
        obs_dim,
        act_dim,
        actor: store.net("actor", &adims, true)?,
        actor_target: store.net("actor_target", &adims, true)?,
        critics,
        critic_targets,
        actor_opt: adam("actor", &adims, rs.adam_steps[0])?,
        critic_opts,
        n_updates: meta.n_updates,
    };
    let buffer = match rs.replay {
        Some((capacity, pos)) => {
            let rp = dir.join(REPLAY_FILE);
            let rstore = Store::open(rp.clone())?;
            let n = rstore
                .map
                .get("reward")
                .map(|t| t.elem_count())
                .unwrap_or(0);
            let cols = [
                rstore.get("obs", &[n, obs_dim])?,
                rstore.get("act", &[n, act_dim])?,
                rstore.get("reward", &[n])?,
                rstore.get("next_obs", &[n, obs_dim])?,
                rstore.get("terminated", &[n])?,
            ];
            ReplayBuffer::from_columns(obs_dim, act_dim, capacity, pos, cols)
                .ok_or_else(|| AgentError::corrupt(&rp, "replay buffer sizes disagree"))?
        }
        None => ReplayBuffer::new(obs_dim, act_dim, cfg.buffer_size),
    };
    let mut trainer = Trainer::from_parts(
        agent,
        buffer,
        meta.seed,
        meta.steps,
        rs.episodes_started,
        meta.curve.clone(),
    );
    for (rng, pos) in [
        &mut trainer.explore_rng,
        &mut trainer.sample_rng,
        &mut trainer.smooth_rng,
    ]
    .into_iter()
    .zip(&rs.rng_word_pos)
    {
        let p: u128 = pos
            .parse()
            .map_err(|_| AgentError::corrupt(&json_path, "bad RNG position"))?;
        rng.set_word_pos(p);
    }
    Ok(trainer)
}
