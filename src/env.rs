//! `StackEnv`: reset/step over a headless App running the `StackingPlugin`, and its
//! batch and vectorised forms across threads.

use std::sync::mpsc;
use std::time::Duration;

use bevy::app::App;
use bevy::app::TaskPoolOptions;
use bevy::time::{TimePlugin, TimeUpdateStrategy};
use rayon::prelude::*;

use crate::dataset::record::EpisodeRecord;
use crate::objects::ObjectDef;
use crate::scene::Scene;
use crate::sim::{AttemptCycle, AttemptResult, Outcome, Phase, SimSettings, StackingPlugin};

/// Errors of driving the environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("action ({0}, {1}) is outside [0, {2}]^2 or not finite")]
    ActionOutOfRange(f32, f32, f32),
    #[error("the episode is over: call reset before the next step")]
    EpisodeOver,
    #[error("step called before reset")]
    NotReset,
    #[error("the physics did not settle within {0} updates")]
    Stuck(u32),
    #[error("environment worker thread stopped")]
    WorkerGone,
    #[error(transparent)]
    Config(#[from] crate::error::ConfigError),
    #[error("policy failed: {0}")]
    Policy(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// What one step returns: the observation after it, its reward, whether the episode ended,
/// and the full record row.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    pub obs: [f32; 3],
    pub reward: f32,
    pub done: bool,
    pub outcome: Outcome,
    pub record: EpisodeRecord,
}

/// The observation at the start of an episode: nothing stacked, nothing released.
pub const INITIAL_OBS: [f32; 3] = [1.0, 0.0, 0.0];

/// One stacking environment over its own headless bevy App.
pub struct StackEnv {
    app: App,
    n: f32,
    next_episode: u32,
    max_updates: u32,
    /// Physics steps taken by all attempts so far.
    pub physics_steps: u64,
}

impl StackEnv {
    /// An environment in which the theme `theme` is stacked on the scene's destination.
    pub fn new(scene: &Scene, theme: &ObjectDef) -> Self {
        let settings = SimSettings::new(scene, theme);
        let dt = settings.scene.physics.dt;
        let mut app = App::new();
        // MinimalPlugins less its per-update task-pool ticking (a fifth of a step's cost here):
        // the pools exist for any system that asks, but nothing async runs headless.
        TaskPoolOptions::default().create_default_pools();
        app.add_plugins(TimePlugin)
            .add_plugins(StackingPlugin {
                settings: settings.clone(),
            })
            // Headless time advances by one physics step per update, never by the wall clock.
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f32(
                dt,
            )));
        app.finish();
        app.cleanup();
        app.update();
        let f = &settings.scene;
        let max_updates = (f.settle.limit_s / f.physics.dt).ceil() as u32 + 10;
        Self {
            app,
            n: f.action.n,
            next_episode: 0,
            max_updates,
            physics_steps: 0,
        }
    }

    /// Starts the next episode with fresh objects; returns the first observation.
    pub fn reset(&mut self, seed: u64) -> [f32; 3] {
        let episode = self.next_episode;
        self.reset_episode(episode, seed)
    }

    /// Starts episode number `episode` (as written to the records) with random choices from `seed`.
    pub fn reset_episode(&mut self, episode: u32, seed: u64) -> [f32; 3] {
        self.cycle_mut().request_episode(episode, seed);
        self.app.update();
        self.next_episode = episode + 1;
        INITIAL_OBS
    }

    /// Makes one attempt with `action` in [0, n]^2 and returns what happened.
    pub fn step(&mut self, action: [f32; 2]) -> Result<Step, EnvError> {
        let [ax, az] = action;
        if !(ax.is_finite()
            && az.is_finite()
            && (0.0..=self.n).contains(&ax)
            && (0.0..=self.n).contains(&az))
        {
            return Err(EnvError::ActionOutOfRange(ax, az, self.n));
        }
        match self.cycle_mut().phase() {
            Phase::Ready => {}
            Phase::EpisodeOver => return Err(EnvError::EpisodeOver),
            Phase::NoEpisode | Phase::Settling => return Err(EnvError::NotReset),
        }
        self.cycle_mut().submit_action(action);
        for _ in 0..self.max_updates {
            self.app.update();
            if let Some(AttemptResult {
                record,
                outcome,
                obs,
                done,
                steps,
            }) = self.cycle_mut().take_finished()
            {
                self.physics_steps += u64::from(steps);
                return Ok(Step {
                    obs,
                    reward: record.reward as f32,
                    done,
                    outcome,
                    record,
                });
            }
        }
        Err(EnvError::Stuck(self.max_updates))
    }

    /// Plays episode `episode` (seeded `seed`) with `policy`, appending each attempt's record
    /// to `rows` and calling `on_attempt` after it, until the episode ends or `rows` holds
    /// `limit` records.
    pub fn play_episode(
        &mut self,
        episode: u32,
        seed: u64,
        policy: &mut impl Policy,
        rows: &mut Vec<EpisodeRecord>,
        limit: usize,
        on_attempt: &impl Fn(),
    ) -> Result<(), EnvError> {
        let mut obs = self.reset_episode(episode, seed);
        while rows.len() < limit {
            let step = self.step(policy.act(obs)?)?;
            rows.push(step.record);
            on_attempt();
            if step.done {
                break;
            }
            obs = step.obs;
        }
        Ok(())
    }

    /// The action-space bound n.
    pub fn action_bound(&self) -> f32 {
        self.n
    }

    fn cycle_mut(&mut self) -> bevy::prelude::Mut<'_, AttemptCycle> {
        self.app.world_mut().resource_mut::<AttemptCycle>()
    }

    /// The App, for inspection in tests.
    pub fn app(&mut self) -> &mut App {
        &mut self.app
    }
}

/// A policy that chooses an action in [0, n]^2 from an observation.
pub trait Policy {
    /// The action for `obs`.
    fn act(&mut self, obs: [f32; 3]) -> Result<[f32; 2], EnvError>;
}

pub use crate::seeds::episode_seed;

/// Episodes per App in a batch run; fixed, so the split does not depend on the thread count.
pub const EPISODES_PER_SHARD: u32 = 32;

/// Runs `episodes` episodes of `theme` with the policies `make_policy(episode_seed)` makes,
/// spread over rayon's threads, and returns every record in episode order.
///
/// `progress` is called once per finished episode (from any thread).
pub fn run_episodes<P: Policy>(
    scene: &Scene,
    theme: &ObjectDef,
    episodes: u32,
    seed: u64,
    make_policy: impl Fn(u64) -> P + Sync,
    progress: impl Fn() + Sync,
) -> Result<Vec<EpisodeRecord>, EnvError> {
    let shards: Vec<u32> = (0..episodes.div_ceil(EPISODES_PER_SHARD)).collect();
    let per_shard: Result<Vec<Vec<EpisodeRecord>>, EnvError> = shards
        .par_iter()
        .map(|&shard| {
            let mut env = StackEnv::new(scene, theme);
            let mut rows = Vec::new();
            let first = shard * EPISODES_PER_SHARD;
            for episode in first..(first + EPISODES_PER_SHARD).min(episodes) {
                let s = episode_seed(seed, u64::from(episode));
                env.play_episode(
                    episode,
                    s,
                    &mut make_policy(s),
                    &mut rows,
                    usize::MAX,
                    &|| {},
                )?;
                progress();
            }
            Ok(rows)
        })
        .collect();
    Ok(per_shard?.into_iter().flatten().collect())
}

/// Runs episodes of `theme` on one environment until `attempts` attempts are recorded, as
/// the paper's evaluation runs of a fixed number of timesteps (the last episode may be cut
/// short). Episode i is seeded by `episode_seed(seed, i)`, its policy by `make_policy`.
pub fn run_attempts<P: Policy>(
    scene: &Scene,
    theme: &ObjectDef,
    attempts: usize,
    seed: u64,
    mut make_policy: impl FnMut(u64) -> P,
    progress: impl Fn(),
) -> Result<Vec<EpisodeRecord>, EnvError> {
    let mut env = StackEnv::new(scene, theme);
    let mut rows = Vec::with_capacity(attempts);
    let mut episode = 0;
    while rows.len() < attempts {
        let s = episode_seed(seed, u64::from(episode));
        env.play_episode(
            episode,
            s,
            &mut make_policy(s),
            &mut rows,
            attempts,
            &progress,
        )?;
        episode += 1;
    }
    Ok(rows)
}

enum Command {
    Reset(u64),
    Step([f32; 2]),
}

enum Reply {
    Reset([f32; 3]),
    Step(Box<Result<Step, EnvError>>),
}

/// k environments, each on its own thread, stepped together (for RL and batch evaluation).
pub struct VecStackEnv {
    workers: Vec<(mpsc::Sender<Command>, mpsc::Receiver<Reply>)>,
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl VecStackEnv {
    /// Starts `k` environments of `theme` on `k` threads.
    pub fn new(scene: &Scene, theme: &ObjectDef, k: usize) -> Self {
        let mut workers = Vec::new();
        let mut handles = Vec::new();
        for _ in 0..k.max(1) {
            let (tx_cmd, rx_cmd) = mpsc::channel::<Command>();
            let (tx_reply, rx_reply) = mpsc::channel::<Reply>();
            let (scene, theme) = (scene.clone(), theme.clone());
            handles.push(std::thread::spawn(move || {
                let mut env = StackEnv::new(&scene, &theme);
                for cmd in rx_cmd {
                    let reply = match cmd {
                        Command::Reset(seed) => Reply::Reset(env.reset(seed)),
                        Command::Step(a) => Reply::Step(Box::new(env.step(a))),
                    };
                    if tx_reply.send(reply).is_err() {
                        break;
                    }
                }
            }));
            workers.push((tx_cmd, rx_reply));
        }
        Self { workers, handles }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.workers.len()
    }

    /// Always false: there is at least one environment.
    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    /// Resets environment i with `seeds[i]`.
    pub fn reset(&self, seeds: &[u64]) -> Result<Vec<[f32; 3]>, EnvError> {
        for ((tx, _), s) in self.workers.iter().zip(seeds) {
            tx.send(Command::Reset(*s))
                .map_err(|_| EnvError::WorkerGone)?;
        }
        self.workers
            .iter()
            .take(seeds.len())
            .map(|(_, rx)| match rx.recv() {
                Ok(Reply::Reset(obs)) => Ok(obs),
                _ => Err(EnvError::WorkerGone),
            })
            .collect()
    }

    /// Steps environment i with `actions[i]`, all at once.
    pub fn step(&self, actions: &[[f32; 2]]) -> Vec<Result<Step, EnvError>> {
        let sent: Vec<bool> = self
            .workers
            .iter()
            .zip(actions)
            .map(|((tx, _), a)| tx.send(Command::Step(*a)).is_ok())
            .collect();
        self.workers
            .iter()
            .zip(sent)
            .map(|((_, rx), ok)| match (ok, rx.recv()) {
                (true, Ok(Reply::Step(r))) => *r,
                _ => Err(EnvError::WorkerGone),
            })
            .collect()
    }
}

impl Drop for VecStackEnv {
    fn drop(&mut self) {
        self.workers.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
