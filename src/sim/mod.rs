//! The stacking world as a bevy plugin: spawning, the attempt state machine, judging,
//! observation and reward. It knows nothing about rendering; the window adds that on top.
//!
//! One attempt: the theme is picked up as it lies, placed at the action's offset with its
//! lowest point just on the attempt's destination's top (or on the ground beside it on a miss),
//! released with a jitter impulse, simulated until it rests, has lain on the ground for a
//! while, or the settle limit passes, then judged.
//!
//! The physics step and the cycle run in their own schedule, [`SimStep`], which the driver
//! runs: as often as it needs headless, k times a frame, once a frame, or not at all in a
//! window. What happens is published as messages ([`events`]).
//!
//! A tower scene (`tower.objects` > 2) holds several theme objects: each attempt takes the
//! first one not in the tower and puts it on the tower's top ([`Surface`]); the tower is
//! counted after every attempt by following resting contacts up from the destination.

pub mod behaviour;
pub mod drive;
pub mod episodes;
pub mod events;
pub mod geometry;
pub mod rules;
pub mod vector;

mod attempt;
mod spawn;

use bevy::ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};
use bevy::prelude::*;
use bevy_rapier3d::prelude::*;
use bevy_rapier3d::rapier::dynamics::IntegrationParameters;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;

use crate::dataset::record::EpisodeRecord;
use crate::objects::{ObjectDef, Shape};
use crate::scene::{CogAt, Scene, SceneFile, StartRotation};
use attempt::{judge_attempt, start_attempt};
pub use events::{AttemptFinished, EpisodeStarted, Released};
pub use rules::Outcome;
pub use spawn::collider;
use spawn::{dest_top, spawn_episode, spawn_static_world};

/// The schedule of one physics step and the attempt cycle around it.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct SimStep;

/// Physics steps run in this App so far, and the step length: simulated time, never the wall clock.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Default)]
pub struct SimClock {
    /// Steps run.
    pub steps: u64,
    /// Seconds per step.
    pub dt: f32,
}

impl SimClock {
    /// Simulated seconds so far.
    pub fn seconds(&self) -> f64 {
        self.steps as f64 * f64::from(self.dt)
    }
}

/// An action the cycle refuses: outside [0, n]^2 or not finite.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("action ({0}, {1}) is outside [0, {2}]^2 or not finite")]
pub struct BadAction(pub f32, pub f32, pub f32);

/// Everything the plugin needs from a scene, with the theme object chosen.
#[derive(Resource, Debug, Clone)]
pub struct SimSettings {
    pub scene: SceneFile,
    pub destination: ObjectDef,
    pub theme: ObjectDef,
}

impl SimSettings {
    /// Settings for stacking `theme` on the scene's destination.
    pub fn new(scene: &Scene, theme: &ObjectDef) -> Self {
        Self {
            scene: scene.file.clone(),
            destination: scene.destination.clone(),
            theme: theme.clone(),
        }
    }

    /// The destination's width along x, metres.
    pub fn dest_width(&self) -> f32 {
        let (lo, hi) = geometry::local_aabb(&self.destination.shape);
        hi.x - lo.x
    }

    /// The action that aims at the world point `point` (its x and z) on `surface`.
    pub fn action_at(&self, point: Vec3, surface: &Surface) -> [f32; 2] {
        let a = &self.scene.action;
        geometry::offset_to_action(
            [point.x - surface.origin.x, point.z - surface.origin.y],
            a.optimum(),
            self.dest_width(),
            a.width_per_unit,
        )
    }

    /// Where `action` aims: its point on the top of `surface`.
    pub fn target_of(&self, action: [f32; 2], surface: &Surface) -> Vec3 {
        let a = &self.scene.action;
        let [x, z] =
            geometry::action_to_offset(action, a.optimum(), self.dest_width(), a.width_per_unit);
        Vec3::new(x + surface.origin.x, surface.hi.y, z + surface.origin.y)
    }

    /// The scene's destination as an attempt's surface: its origin at the world's, its
    /// bottom on the ground.
    pub fn base_surface(&self) -> Surface {
        let (lo, hi) = geometry::local_aabb(&self.destination.shape);
        Surface {
            piece: None,
            origin: Vec2::ZERO,
            lo: Vec3::new(lo.x, 0.0, lo.z),
            hi: Vec3::new(hi.x, dest_top(self), hi.z),
        }
    }

    /// A theme object lying at `t` as an attempt's surface.
    fn piece_surface(&self, piece: Entity, t: &Transform) -> Surface {
        let (lo, hi) = geometry::aabb(&self.theme.shape, t.rotation);
        Surface {
            piece: Some(piece),
            origin: Vec2::new(t.translation.x, t.translation.z),
            lo: t.translation + lo,
            hi: t.translation + hi,
        }
    }

    fn jitter_magnitude(&self) -> f32 {
        let j = &self.scene.jitter;
        if j.scale_with_footprint {
            j.base * self.theme.footprint_area() / j.reference_footprint
        } else {
            j.base
        }
    }
}

/// Marks the destination object.
#[derive(Component)]
pub struct Destination;

/// Marks a theme object: the one being stacked, or in a tower scene any of them
/// ([`AttemptCycle::active_theme`] says which one the attempt moves).
#[derive(Component)]
pub struct Theme;

/// Where an attempt puts its theme: the scene's destination or, in a tower scene with
/// `Highest` destinations, the theme object on top of the tower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// The theme object it is; `None` for the scene's destination.
    pub piece: Option<Entity>,
    /// The point actions are offsets from (x, z): the body's origin.
    pub origin: Vec2,
    /// Its world box, low and high corners.
    pub lo: Vec3,
    pub hi: Vec3,
}

/// Marks the ground.
#[derive(Component)]
pub struct Ground;

/// Where the attempt cycle stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    /// No episode has begun.
    #[default]
    NoEpisode,
    /// Waiting for the next action.
    Ready,
    /// The theme was released; physics runs until it rests.
    Settling,
    /// The episode ended (a stack, or the last attempt); waiting for a reset.
    EpisodeOver,
}

/// The state before release of the attempt in flight, and its settling counters.
#[derive(Debug, Clone, Copy, Default)]
struct InFlight {
    rot_before: Quat,
    action: [f32; 2],
    jitter: Vec3,
    release_pos: Vec3,
    steps: u32,
    quiet_steps: u32,
    ground_steps: u32,
    touched_dest: bool,
    /// Set down beside the destination by `noise.voxsim_misfire`.
    misfire: bool,
}

impl InFlight {
    /// Counts one physics step of settling; whether the attempt is over: the theme still
    /// for `settle.quiet_s`, on the ground for `settle.ground_s`, or out of time.
    fn settles(&mut self, s: &SimSettings, on_dest: bool, on_ground: bool, still: bool) -> bool {
        let rules = &s.scene.settle;
        let secs = |n: u32| n as f32 * s.scene.physics.dt;
        self.steps += 1;
        self.touched_dest |= on_dest;
        self.quiet_steps = if still { self.quiet_steps + 1 } else { 0 };
        // Once on the ground the theme cannot end up stacked (a stack needs it off the ground).
        self.ground_steps = if on_ground { self.ground_steps + 1 } else { 0 };
        secs(self.quiet_steps) >= rules.quiet_s
            || secs(self.ground_steps) >= rules.ground_s
            || secs(self.steps) >= rules.limit_s
    }
}

/// A finished attempt: its record, outcome and the observation after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttemptResult {
    pub record: EpisodeRecord,
    pub outcome: Outcome,
    pub obs: [f32; 3],
    pub done: bool,
    /// Physics steps the attempt took.
    pub steps: u32,
    /// 1-based attempt in its episode.
    pub attempt: u32,
    /// The episode ended with its task done: every object of the world in one tower (with
    /// two objects, the theme stacked), in a scene that does not use every attempt. A
    /// learner's terminal state; any other end is the attempt limit's.
    pub terminated: bool,
}

/// The attempt state machine, driven by whoever supplies actions (an agent, a person, a test).
#[derive(Resource, Debug)]
pub struct AttemptCycle {
    phase: Phase,
    episode: u32,
    attempt: u32,
    cum_reward: f64,
    /// The episode's theme objects, in the order they are taken.
    pieces: Vec<Entity>,
    /// The theme object of the next (or current) attempt.
    active: Option<Entity>,
    /// The theme objects standing in the tower, bottom up.
    tower: Vec<Entity>,
    /// Where the next (or current) attempt puts its theme.
    surface: Option<Surface>,
    rng: ChaCha8Rng,
    episode_request: Option<(u32, u64)>,
    pending: Option<[f32; 2]>,
    /// This step's cycle moved, made or removed bodies (an attempt's start, an episode's
    /// spawn): rapier's sync systems have work (see [`bodies_edited`]).
    edited: bool,
    flight: InFlight,
    /// The action-space bound n.
    bound: f32,
}

impl AttemptCycle {
    /// A cycle with no episode yet, for actions in [0, `bound`]^2.
    pub fn new(bound: f32) -> Self {
        Self {
            phase: Phase::NoEpisode,
            episode: 0,
            attempt: 0,
            cum_reward: 0.0,
            pieces: Vec::new(),
            active: None,
            tower: Vec::new(),
            surface: None,
            rng: ChaCha8Rng::seed_from_u64(0),
            episode_request: None,
            pending: None,
            edited: true,
            flight: InFlight::default(),
            bound,
        }
    }

    /// Asks for a fresh episode numbered `episode`, its random choices drawn from `seed`.
    pub fn request_episode(&mut self, episode: u32, seed: u64) {
        self.episode_request = Some((episode, seed));
        self.pending = None;
    }

    /// Queues the next action (taken when the cycle is `Ready`); refuses one outside
    /// [0, n]^2 or not finite, whoever sent it (an agent, a click, a script).
    pub fn submit_action(&mut self, action: [f32; 2]) -> Result<(), BadAction> {
        self.check_action(action)?;
        self.pending = Some(action);
        Ok(())
    }

    /// Whether `action` is one the cycle takes: finite and in [0, n]^2.
    pub fn check_action(&self, action: [f32; 2]) -> Result<(), BadAction> {
        let [x, z] = action;
        let inside = |v: f32| v.is_finite() && (0.0..=self.bound).contains(&v);
        if inside(x) && inside(z) {
            Ok(())
        } else {
            Err(BadAction(x, z, self.bound))
        }
    }

    /// Whether a new episode was asked for and has not begun yet.
    pub fn has_episode_request(&self) -> bool {
        self.episode_request.is_some()
    }

    /// Whether an action is queued and not yet taken.
    pub fn has_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// The action-space bound n.
    pub fn bound(&self) -> f32 {
        self.bound
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Attempts made in the current episode.
    pub fn attempt(&self) -> u32 {
        self.attempt
    }

    /// The current episode number.
    pub fn episode(&self) -> u32 {
        self.episode
    }

    /// The episode's cumulative reward so far.
    pub fn cum_reward(&self) -> f64 {
        self.cum_reward
    }

    /// Says that a system outside the cycle moved, made or removed bodies this step, so
    /// that rapier's sync systems run even while an attempt settles (they are skipped
    /// while it settles untouched).
    pub fn touch_bodies(&mut self) {
        self.edited = true;
    }

    /// Objects in the tower now (1: the destination alone).
    pub fn height(&self) -> u32 {
        1 + self.tower.len() as u32
    }

    /// The theme object the next (or current) attempt moves; none before an episode.
    pub fn active_theme(&self) -> Option<Entity> {
        self.active
    }

    /// Where the next (or current) attempt puts its theme; the scene's destination
    /// before an episode.
    pub fn surface(&self, settings: &SimSettings) -> Surface {
        self.surface.unwrap_or_else(|| settings.base_surface())
    }
}

/// System sets of [`SimStep`], in the order they run: the cycle, then rapier's physics
/// step, then `Observe` (recorders and mirrors that see every step).
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum CycleSet {
    Spawn,
    Judge,
    Act,
    Observe,
}

/// The stacking world: ground, destination, theme, physics at a fixed step, the attempt cycle.
///
/// One run of [`SimStep`] is one physics step; the driver decides how often it runs
/// (see [`drive`]). No wall-clock time is read anywhere.
pub struct StackingPlugin {
    pub settings: SimSettings,
}

impl Plugin for StackingPlugin {
    fn build(&self, app: &mut App) {
        let s = &self.settings;
        let physics = &s.scene.physics;
        let integration_parameters = IntegrationParameters {
            dt: physics.dt,
            length_unit: physics.length_unit,
            num_solver_iterations: physics.solver_iterations,
            ..default()
        };
        let mut rapier_configuration = RapierConfiguration::new(physics.length_unit);
        rapier_configuration.gravity = Vec3::new(0.0, physics.gravity, 0.0);
        let mut schedule = Schedule::new(SimStep);
        schedule.set_executor(SingleThreadedExecutor::new());
        app.add_schedule(schedule)
            .insert_resource(
                RapierContextInitialization::InitializeDefaultRapierContext {
                    integration_parameters,
                    rapier_configuration,
                },
            )
            .add_plugins(RapierPhysicsPlugin::<NoUserData>::default().in_schedule(SimStep))
            .insert_resource(TimestepMode::Fixed {
                dt: physics.dt,
                substeps: 1,
            })
            .insert_resource(s.clone())
            // Rapier runs bevy's transform propagation itself; its parallel form (bevy's
            // `multi_threaded`) reads this resource even in an App without TransformPlugin.
            .init_resource::<bevy::transform::StaticTransformOptimizations>()
            .insert_resource(AttemptCycle::new(s.scene.action.n))
            .insert_resource(SimClock {
                steps: 0,
                dt: physics.dt,
            })
            .add_message::<EpisodeStarted>()
            .add_message::<Released>()
            .add_message::<AttemptFinished>()
            .configure_sets(
                SimStep,
                (CycleSet::Spawn, CycleSet::Judge, CycleSet::Act)
                    .chain()
                    .before(PhysicsSet::SyncBackend),
            )
            .configure_sets(SimStep, CycleSet::Observe.after(PhysicsSet::Writeback))
            .configure_sets(SimStep, PhysicsSet::SyncBackend.run_if(bodies_edited))
            .add_systems(Startup, spawn_static_world)
            .add_systems(SimStep, spawn_episode.in_set(CycleSet::Spawn))
            .add_systems(SimStep, judge_attempt.in_set(CycleSet::Judge))
            .add_systems(SimStep, start_attempt.in_set(CycleSet::Act))
            .add_systems(SimStep, tick_clock.after(PhysicsSet::StepSimulation));
    }
}

fn tick_clock(mut clock: ResMut<SimClock>, mut cycle: ResMut<AttemptCycle>) {
    clock.steps += 1;
    cycle.edited = false;
}

/// Whether bevy_rapier's sync systems (transform propagation, new and removed bodies, the
/// user's changes) run this step: not while an attempt settles untouched. Then only
/// rapier's own writeback has changed the bodies' components, and the sync would compare
/// them with what it wrote and find them equal: the same physics, a third less work per
/// step (docs/performance.md). A system that moves bodies during a settle says so with
/// [`AttemptCycle::touch_bodies`].
fn bodies_edited(cycle: Res<AttemptCycle>) -> bool {
    cycle.phase != Phase::Settling || cycle.edited
}
