//! `StackEnv`: reset/step over a headless App running the `StackingPlugin`, and its
//! batch form across threads (the vectorised forms are in `sim::vector`).

use std::sync::Arc;
use std::time::Duration;

use bevy::app::App;
use bevy::app::TaskPoolOptions;
use bevy::ecs::message::{MessageCursor, Messages};
use bevy::time::{TimePlugin, TimeUpdateStrategy};
use rayon::prelude::*;

use crate::dataset::record::EpisodeRecord;
use crate::objects::ObjectDef;
use crate::observe::{Observer, Report};
use crate::scene::Scene;
use crate::sim::{
    AttemptCycle, AttemptFinished, AttemptResult, Outcome, Phase, SimSettings, SimStep,
    StackingPlugin,
};

/// Errors of driving the environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("action ({0}, {1}) is outside [0, {2}]^2 or not finite")]
    ActionOutOfRange(f32, f32, f32),
    #[error("the episode is over: call reset before the next step")]
    EpisodeOver,
    #[error("step called before reset")]
    NotReset,
    #[error("world {0} does not exist: there are {1}")]
    NoSuchWorld(usize, usize),
    #[error("world {0} has not handed back its last step yet: receive it first")]
    WorldBusy(usize),
    #[error("world {0} is sent two actions at once")]
    WorldTwice(usize),
    #[error("waiting for {0} worlds, but {1} are working")]
    NothingToReceive(usize, usize),
    #[error("the physics did not settle within {0} updates")]
    Stuck(u32),
    #[error("environment worker thread stopped")]
    WorkerGone,
    #[error("environment worker thread panicked: {0}")]
    WorkerPanicked(String),
    #[error(transparent)]
    Config(#[from] crate::error::ConfigError),
    #[error("policy failed: {0}")]
    Policy(#[source] Box<dyn std::error::Error + Send + Sync>),
    #[error("stopped on request")]
    Stopped,
}

/// Which environment of a run an App belongs to: its theme and its place in the run's
/// order (shard, object or worker index), so a recorder can tell a run's story in order
/// however the environments were spread over threads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnvKey {
    /// The theme's object name.
    pub object: String,
    /// Position of this environment in the run.
    pub order: u64,
}

/// Something that joins the App of every environment a run builds (a recorder, a mirror).
///
/// Systems it adds that must see every attempt belong in [`crate::sim::SimStep`]
/// (set [`crate::sim::CycleSet::Observe`]): the headless env runs that schedule only.
pub trait EnvHook: Send + Sync {
    /// Adds plugins, systems or resources to a new environment's App.
    fn attach(&self, app: &mut App, env: &EnvKey);
}

/// The hooks every environment of a run gets; empty by default.
#[derive(Clone, Default)]
pub struct EnvHooks(Vec<Arc<dyn EnvHook>>);

impl EnvHooks {
    /// No hooks.
    pub fn none() -> Self {
        Self::default()
    }

    /// These hooks and `hook`.
    pub fn with(mut self, hook: Arc<dyn EnvHook>) -> Self {
        self.0.push(hook);
        self
    }

    /// Lets every hook join `app` (a window's App joins this way too).
    pub fn attach(&self, app: &mut App, env: &EnvKey) {
        for h in &self.0 {
            h.attach(app, env);
        }
    }
}

impl std::fmt::Debug for EnvHooks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EnvHooks({})", self.0.len())
    }
}

/// What one step returns: the observation after it, its reward, whether the episode ended
/// and whether with its task done, and the full record row.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    pub obs: [f32; 3],
    pub reward: f32,
    pub done: bool,
    /// The episode ended with its task done ([`AttemptResult::terminated`]): gymnasium's
    /// `terminated`; an end that is not is the attempt limit's (`truncated`).
    pub terminated: bool,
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
    finished: MessageCursor<AttemptFinished>,
    /// Physics steps taken by all attempts so far.
    pub physics_steps: u64,
}

impl StackEnv {
    /// An environment in which the theme `theme` is stacked on the scene's destination.
    pub fn new(scene: &Scene, theme: &ObjectDef) -> Self {
        Self::with_hooks(scene, theme, &EnvHooks::none(), 0)
    }

    /// As [`StackEnv::new`], with `hooks` joining the App as environment number `order` of its run.
    pub fn with_hooks(scene: &Scene, theme: &ObjectDef, hooks: &EnvHooks, order: u64) -> Self {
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
        let key = EnvKey {
            object: theme.pred.clone(),
            order,
        };
        hooks.attach(&mut app, &key);
        app.finish();
        app.cleanup();
        // Startup (the static world), then one physics step with it alone.
        app.update();
        app.world_mut().run_schedule(SimStep);
        let f = &settings.scene;
        let max_updates = crate::limits::update_budget(f.settle.limit_s, f.physics.dt);
        Self {
            app,
            n: f.action.n,
            next_episode: 0,
            max_updates,
            finished: MessageCursor::default(),
            physics_steps: 0,
        }
    }

    fn physics_step(&mut self) {
        self.app.world_mut().run_schedule(SimStep);
    }

    fn take_finished(&mut self) -> Option<AttemptResult> {
        let messages = self.app.world().resource::<Messages<AttemptFinished>>();
        let last = self.finished.read(messages).last().map(|m| m.0);
        if last.is_some() {
            crate::sim::events::rotate(self.app.world_mut());
        }
        last
    }

    /// Starts the next episode with fresh objects; returns the first observation.
    pub fn reset(&mut self, seed: u64) -> [f32; 3] {
        let episode = self.next_episode;
        self.reset_episode(episode, seed)
    }

    /// Starts episode number `episode` (as written to the records) with random choices from `seed`.
    pub fn reset_episode(&mut self, episode: u32, seed: u64) -> [f32; 3] {
        self.cycle_mut().request_episode(episode, seed);
        self.physics_step();
        self.next_episode = episode + 1;
        INITIAL_OBS
    }

    /// Makes one attempt with `action` in [0, n]^2 and returns what happened.
    pub fn step(&mut self, action: [f32; 2]) -> Result<Step, EnvError> {
        let bad = |crate::sim::BadAction(x, z, n)| EnvError::ActionOutOfRange(x, z, n);
        self.cycle_mut().check_action(action).map_err(bad)?;
        match self.cycle_mut().phase() {
            Phase::Ready => {}
            Phase::EpisodeOver => return Err(EnvError::EpisodeOver),
            Phase::NoEpisode | Phase::Settling => return Err(EnvError::NotReset),
        }
        self.cycle_mut().submit_action(action).map_err(bad)?;
        for _ in 0..self.max_updates {
            self.physics_step();
            if let Some(AttemptResult {
                record,
                outcome,
                obs,
                done,
                steps,
                terminated,
                ..
            }) = self.take_finished()
            {
                self.physics_steps += u64::from(steps);
                return Ok(Step {
                    obs,
                    reward: record.reward as f32,
                    done,
                    terminated,
                    outcome,
                    record,
                });
            }
        }
        Err(EnvError::Stuck(self.max_updates))
    }

    /// Plays episode `episode` (seeded `seed`) with `policy`, appending each attempt's record
    /// to `rows` and reporting it to `observer`, until the episode ends or `rows` holds
    /// `limit` records. Ends with [`EnvError::Stopped`] when the observer asks to stop.
    pub fn play_episode(
        &mut self,
        episode: u32,
        seed: u64,
        policy: &mut impl Policy,
        rows: &mut Vec<EpisodeRecord>,
        limit: usize,
        observer: &dyn Observer,
    ) -> Result<(), EnvError> {
        let object = self.object().to_owned();
        let mut obs = self.reset_episode(episode, seed);
        while rows.len() < limit {
            if observer.should_stop() {
                return Err(EnvError::Stopped);
            }
            let step = self.step(policy.act(obs)?)?;
            rows.push(step.record);
            observer.report(&Report::Attempt {
                object: &object,
                record: &step.record,
                done: step.done,
            });
            if step.done {
                break;
            }
            obs = step.obs;
        }
        Ok(())
    }

    /// The theme's object name.
    pub fn object(&self) -> &str {
        &self.app.world().resource::<SimSettings>().theme.pred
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

/// What a batch run plays: the scene, the theme, the seed its episodes' seeds derive from,
/// and the hooks its environments get.
#[derive(Debug, Clone, Copy)]
pub struct RunSpec<'a> {
    pub scene: &'a Scene,
    pub theme: &'a ObjectDef,
    pub seed: u64,
    pub hooks: &'a EnvHooks,
}

/// Runs `episodes` episodes with the policies `make_policy(episode_seed)` makes, spread over
/// rayon's threads, and returns every record in episode order.
///
/// Every attempt is reported to `observer` (from any thread); a stop request ends the run
/// with [`EnvError::Stopped`]. Environment k of the run is shard k (episodes 32k..32k+31).
pub fn run_episodes<P: Policy>(
    run: RunSpec<'_>,
    episodes: u32,
    make_policy: impl Fn(u64) -> P + Sync,
    observer: &dyn Observer,
) -> Result<Vec<EpisodeRecord>, EnvError> {
    let shards: Vec<u32> = (0..episodes.div_ceil(EPISODES_PER_SHARD)).collect();
    let per_shard: Result<Vec<Vec<EpisodeRecord>>, EnvError> = shards
        .par_iter()
        .map(|&shard| {
            let mut env = StackEnv::with_hooks(run.scene, run.theme, run.hooks, u64::from(shard));
            let mut rows = Vec::new();
            let first = shard * EPISODES_PER_SHARD;
            for episode in first..(first + EPISODES_PER_SHARD).min(episodes) {
                let s = episode_seed(run.seed, u64::from(episode));
                env.play_episode(
                    episode,
                    s,
                    &mut make_policy(s),
                    &mut rows,
                    usize::MAX,
                    observer,
                )?;
            }
            Ok(rows)
        })
        .collect();
    Ok(per_shard?.into_iter().flatten().collect())
}

/// Runs episodes on one environment (number `order` of its run) until `attempts` attempts
/// are recorded, as the paper's evaluation runs of a fixed number of timesteps (the last
/// episode may be cut short). Episode i is seeded by `episode_seed(seed, i)`, its policy by
/// `make_policy`; attempts are reported to `observer`, which can stop the run.
pub fn run_attempts<P: Policy>(
    run: RunSpec<'_>,
    order: u64,
    attempts: usize,
    mut make_policy: impl FnMut(u64) -> P,
    observer: &dyn Observer,
) -> Result<Vec<EpisodeRecord>, EnvError> {
    let mut env = StackEnv::with_hooks(run.scene, run.theme, run.hooks, order);
    let mut rows = Vec::with_capacity(attempts);
    let mut episode = 0;
    while rows.len() < attempts {
        let s = episode_seed(run.seed, u64::from(episode));
        env.play_episode(
            episode,
            s,
            &mut make_policy(s),
            &mut rows,
            attempts,
            observer,
        )?;
        episode += 1;
    }
    Ok(rows)
}
