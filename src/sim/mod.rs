//! The stacking world as a bevy plugin: spawning, the attempt state machine, judging,
//! observation and reward. It knows nothing about rendering; the window adds that on top.
//!
//! One attempt: the theme is picked up as it lies, placed at the action's offset with its
//! lowest point just on the destination's top (or on the ground beside it on a miss),
//! released with a jitter impulse, simulated until it rests, has lain on the ground for a
//! while, or the settle limit passes, then judged.
//!
//! The physics step and the cycle run in their own schedule, [`SimStep`], which the driver
//! runs: as often as it needs headless, k times a frame, once a frame, or not at all in a
//! window. What happens is published as messages ([`events`]).

pub mod bench;
pub mod drive;
pub mod events;
pub mod geometry;
pub mod rules;
pub mod summary;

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
pub use events::{AttemptFinished, EpisodeStarted, Released};
pub use rules::{Outcome, reward};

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

    /// The action that aims at the world point `point` (its x and z).
    pub fn action_at(&self, point: Vec3) -> [f32; 2] {
        let a = &self.scene.action;
        geometry::offset_to_action(
            [point.x, point.z],
            a.optimum(),
            self.dest_width(),
            a.width_per_unit,
        )
    }

    /// Where `action` aims: its point on the destination's top.
    pub fn target_of(&self, action: [f32; 2]) -> Vec3 {
        let a = &self.scene.action;
        let [x, z] =
            geometry::action_to_offset(action, a.optimum(), self.dest_width(), a.width_per_unit);
        Vec3::new(x, dest_top(self), z)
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

/// Marks the theme object being stacked.
#[derive(Component)]
pub struct Theme;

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
}

/// The attempt state machine, driven by whoever supplies actions (an agent, a person, a test).
#[derive(Resource, Debug)]
pub struct AttemptCycle {
    phase: Phase,
    episode: u32,
    attempt: u32,
    cum_reward: f64,
    rng: ChaCha8Rng,
    episode_request: Option<(u32, u64)>,
    pending: Option<[f32; 2]>,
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
            rng: ChaCha8Rng::seed_from_u64(0),
            episode_request: None,
            pending: None,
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
            .add_systems(Startup, spawn_static_world)
            .add_systems(SimStep, spawn_episode.in_set(CycleSet::Spawn))
            .add_systems(SimStep, judge_attempt.in_set(CycleSet::Judge))
            .add_systems(SimStep, start_attempt.in_set(CycleSet::Act))
            .add_systems(SimStep, tick_clock.after(PhysicsSet::StepSimulation));
    }
}

fn tick_clock(mut clock: ResMut<SimClock>) {
    clock.steps += 1;
}

/// The rapier collider of an object's shape.
pub fn collider(shape: &Shape) -> Collider {
    match shape {
        Shape::Cuboid { size } => Collider::cuboid(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0),
        Shape::Ball { diameter } => Collider::ball(diameter / 2.0),
        Shape::Cylinder { diameter, height } => Collider::cylinder(height / 2.0, diameter / 2.0),
        Shape::Capsule { diameter, length } => {
            Collider::capsule_y((length - diameter) / 2.0, diameter / 2.0)
        }
        Shape::Cone { diameter, height } => Collider::cone(height / 2.0, diameter / 2.0),
        Shape::ConvexHull { points } => {
            let pts: Vec<Vec3> = points.iter().map(|p| Vec3::from_array(*p)).collect();
            // Validation guarantees >= 4 finite points; a degenerate (flat) hull falls back to its box.
            Collider::convex_hull(&pts).unwrap_or_else(|| {
                let (lo, hi) = geometry::local_aabb(shape);
                let h = (hi - lo).max(Vec3::splat(1e-4)) / 2.0;
                Collider::cuboid(h.x, h.y, h.z)
            })
        }
    }
}

fn material_bundle(def: &ObjectDef) -> (Collider, Friction, Restitution, ColliderMassProperties) {
    (
        collider(&def.shape),
        Friction::coefficient(def.material.friction),
        Restitution::coefficient(def.material.restitution),
        ColliderMassProperties::Density(def.material.density),
    )
}

/// Height of the destination's top surface, metres.
fn dest_top(settings: &SimSettings) -> f32 {
    let (lo, hi) = geometry::local_aabb(&settings.destination.shape);
    hi.y - lo.y
}

fn spawn_static_world(mut commands: Commands, settings: Res<SimSettings>) {
    let ground_half = 5.0;
    commands.spawn((
        Ground,
        Name::new("ground"),
        RigidBody::Fixed,
        Collider::cuboid(ground_half, 0.5, ground_half),
        Friction::coefficient(settings.scene.physics.ground_friction),
        Transform::from_xyz(0.0, -0.5, 0.0),
    ));
    let (lo, _) = geometry::local_aabb(&settings.destination.shape);
    commands.spawn((
        Destination,
        Name::new(settings.destination.pred.clone()),
        RigidBody::Fixed,
        material_bundle(&settings.destination),
        Transform::from_xyz(0.0, -lo.y, 0.0),
    ));
}

/// Where a theme waits at the start of an episode: on the ground, three widths from the destination.
fn home_position(settings: &SimSettings, rot: Quat) -> Vec3 {
    let (lo, _) = geometry::aabb(&settings.theme.shape, rot);
    Vec3::new(
        -3.0 * settings.dest_width(),
        -lo.y + settings.scene.place_gap,
        0.0,
    )
}

fn start_rotation(mode: StartRotation, rng: &mut ChaCha8Rng) -> Quat {
    match mode {
        StartRotation::Identity => Quat::IDENTITY,
        StartRotation::RandomAxisAligned => {
            let quarter = |r: &mut ChaCha8Rng| {
                f32::from(r.random_range(0u8..4)) * std::f32::consts::FRAC_PI_2
            };
            let (x, y, z) = (quarter(rng), quarter(rng), quarter(rng));
            Quat::from_euler(EulerRot::XYZ, x, y, z)
        }
    }
}

fn spawn_episode(
    mut commands: Commands,
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    themes: Query<Entity, With<Theme>>,
    mut started: MessageWriter<EpisodeStarted>,
) {
    let Some((episode, seed)) = cycle.episode_request.take() else {
        return;
    };
    for e in &themes {
        commands.entity(e).despawn();
    }
    cycle.rng = ChaCha8Rng::seed_from_u64(seed);
    let rot = start_rotation(settings.scene.start_rotation, &mut cycle.rng);
    let physics = &settings.scene.physics;
    commands.spawn((
        Theme,
        Name::new(settings.theme.pred.clone()),
        RigidBody::Dynamic,
        material_bundle(&settings.theme),
        Velocity::zero(),
        ExternalImpulse::default(),
        Damping {
            linear_damping: physics.linear_damping,
            angular_damping: physics.angular_damping,
        },
        Transform::from_translation(home_position(&settings, rot)).with_rotation(rot),
        Sleeping {
            sleeping: settings.scene.start_asleep,
            ..default()
        },
    ));
    cycle.episode = episode;
    cycle.attempt = 0;
    cycle.cum_reward = 0.0;
    cycle.flight = InFlight::default();
    cycle.phase = Phase::Ready;
    started.write(EpisodeStarted {
        object: settings.theme.pred.clone(),
        episode,
        seed,
    });
}

/// Where the theme goes for an action: its position (lowest point just above the surface it
/// lands on) and the action's point on that surface.
fn placement(s: &SimSettings, action: [f32; 2], rot: Quat) -> (Vec3, Vec3) {
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    let [off_x, off_z] = geometry::action_to_offset(
        action,
        s.scene.action.optimum(),
        s.dest_width(),
        s.scene.action.width_per_unit,
    );
    let (dlo, dhi) = geometry::local_aabb(&s.destination.shape);
    let overlaps = off_x + lo.x < dhi.x
        && off_x + hi.x > dlo.x
        && off_z + lo.z < dhi.z
        && off_z + hi.z > dlo.z;
    let surface = if overlaps { dest_top(s) } else { 0.0 };
    let pos = Vec3::new(
        off_x - 0.5 * (lo.x + hi.x),
        surface - lo.y + s.scene.place_gap,
        off_z - 0.5 * (lo.z + hi.z),
    );
    (pos, Vec3::new(off_x, surface, off_z))
}

/// A misfire (`noise.voxsim_misfire`): the theme set down on the ground beside the
/// destination, along the larger offset of `intended`, clear of it by 5 mm.
fn misfire_position(s: &SimSettings, intended: Vec3, rot: Quat) -> Vec3 {
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    let (dlo, dhi) = geometry::local_aabb(&s.destination.shape);
    let gap = 0.005;
    let along_x = intended.x.abs() >= intended.z.abs();
    let (mut x, mut z) = (intended.x, intended.z);
    if along_x {
        x = if x >= 0.0 {
            dhi.x - lo.x + gap
        } else {
            dlo.x - hi.x - gap
        };
    } else {
        z = if z >= 0.0 {
            dhi.z - lo.z + gap
        } else {
            dlo.z - hi.z - gap
        };
    }
    Vec3::new(x, -lo.y + s.scene.place_gap, z)
}

/// After a misfire (`noise.voxsim_drag`): `action` moved `widths` destination widths
/// toward `lies_at` (where the missed theme lies), along the axis it lies further off on,
/// but never past it.
fn dragged_action(s: &SimSettings, action: [f32; 2], lies_at: Vec3, widths: f32) -> [f32; 2] {
    let act = &s.scene.action;
    let aim = s.target_of(action);
    let delta = [lies_at.x - aim.x, lies_at.z - aim.z];
    let axis = usize::from(delta[1].abs() > delta[0].abs());
    let shift = (widths * s.dest_width()).min(delta[axis].abs()) * delta[axis].signum();
    let mut out = action;
    out[axis] = (action[axis] + shift / (s.dest_width() * act.width_per_unit)).clamp(0.0, act.n);
    out
}

fn start_attempt(
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    mut theme: Query<(&mut Transform, &mut Velocity, &mut ExternalImpulse), With<Theme>>,
    mut released: MessageWriter<Released>,
) {
    if cycle.phase != Phase::Ready {
        return;
    }
    let Some(action) = cycle.pending.take() else {
        return;
    };
    let Ok((mut transform, mut velocity, mut impulse)) = theme.single_mut() else {
        return;
    };
    let s = &*settings;
    let noise = s.scene.noise;
    let rot = transform.rotation;
    // Draws happen only for the noise models that are on, so a scene without them gives
    // the same rows as before they existed.
    let placed = if noise.placement_sd > 0.0 {
        let n = s.scene.action.n;
        let mut wobble = |v: f32| {
            let e: f32 = rand_distr::StandardNormal.sample(&mut cycle.rng);
            (v + e * noise.placement_sd).clamp(0.0, n)
        };
        [wobble(action[0]), wobble(action[1])]
    } else {
        action
    };
    let [drag_lo, drag_hi] = noise.voxsim_drag;
    let placed = if cycle.flight.misfire && drag_hi > 0.0 {
        let widths = drag_lo + (drag_hi - drag_lo) * cycle.rng.random::<f32>();
        dragged_action(s, placed, transform.translation, widths)
    } else {
        placed
    };
    let misfire = noise.voxsim_misfire > 0.0 && cycle.rng.random::<f32>() < noise.voxsim_misfire;
    let (intended, target) = placement(s, placed, rot);
    let angle = cycle.rng.random_range(0.0..std::f32::consts::TAU);
    let jitter = if misfire {
        Vec3::ZERO
    } else {
        let vertical = match s.scene.jitter.vertical_axis {
            crate::scene::VerticalAxisJitter::Random => None,
            crate::scene::VerticalAxisJitter::Along(v) => Some(Vec3::from_array(v)),
        };
        geometry::jitter_direction_with(&s.theme.rotat_sym, rot, angle, vertical)
            * s.jitter_magnitude()
    };
    transform.translation = if misfire {
        misfire_position(s, intended, rot)
    } else {
        intended
    };
    *velocity = Velocity::zero();
    impulse.impulse = jitter;
    impulse.torque_impulse = Vec3::ZERO;
    cycle.flight = InFlight {
        rot_before: rot,
        action,
        jitter,
        release_pos: intended,
        misfire,
        ..default()
    };
    cycle.phase = Phase::Settling;
    released.write(Released {
        episode: cycle.episode,
        attempt: cycle.attempt + 1,
        action,
        target,
        release: *transform,
        jitter,
    });
}

fn in_contact(ctx: &RapierContext, a: Entity, b: Entity) -> bool {
    ctx.contact_pair(a, b)
        .is_some_and(|p| p.has_any_active_contact())
}

fn euler(rot: Quat) -> [f64; 3] {
    let (x, y, z) = rot.to_euler(EulerRot::XYZ);
    [f64::from(x), f64::from(y), f64::from(z)]
}

fn v3(v: Vec3) -> [f64; 3] {
    [f64::from(v.x), f64::from(v.y), f64::from(v.z)]
}

/// The record of the attempt just judged (counted in `cycle`, reward `r`), and the
/// observation it leaves: stacked height and the centre of gravity in destination widths.
fn attempt_record(
    s: &SimSettings,
    cycle: &AttemptCycle,
    transform: &Transform,
    stacked: bool,
    r: f64,
) -> (EpisodeRecord, [f32; 3]) {
    let flight = &cycle.flight;
    let cog_pos = match s.scene.cog_at {
        CogAt::Release => flight.release_pos,
        CogAt::Settled => transform.translation,
    };
    let width = s.dest_width();
    let height = if stacked { 2.0 } else { 1.0 };
    let obs = [height, cog_pos.x / width, cog_pos.z / width];
    let rot = transform.rotation;
    let (lo, hi) = geometry::aabb(&s.theme.shape, rot);
    let record = EpisodeRecord {
        episode: cycle.episode,
        theme_type: s.theme.type_id,
        dest_type: s.destination.type_id,
        rot_before: euler(flight.rot_before),
        tilt_before: f64::from(geometry::tilt(flight.rot_before)),
        action: [f64::from(flight.action[0]), f64::from(flight.action[1])],
        rot_after: euler(rot),
        tilt_after: f64::from(geometry::tilt(rot)),
        jitter: v3(flight.jitter),
        centre_after: v3(transform.translation),
        bbox_size: v3(hi - lo),
        observation: obs.map(f64::from),
        reward: r,
        cum_reward: cycle.cum_reward,
        cum_mean_reward: cycle.cum_reward / f64::from(cycle.attempt),
    };
    (record, obs)
}

fn judge_attempt(
    mut finished: MessageWriter<AttemptFinished>,
    mut cycle: ResMut<AttemptCycle>,
    settings: Res<SimSettings>,
    context: ReadRapierContext,
    theme: Query<(Entity, &Transform, &Velocity), With<Theme>>,
    dest: Query<Entity, With<Destination>>,
    ground: Query<Entity, With<Ground>>,
) {
    if cycle.phase != Phase::Settling {
        return;
    }
    let (Ok((theme_e, transform, velocity)), Ok(dest_e), Ok(ground_e), Ok(ctx)) = (
        theme.single(),
        dest.single(),
        ground.single(),
        context.single(),
    ) else {
        return;
    };
    let s = &*settings;
    let lost = transform.translation.y < -1.0;
    let on_dest = in_contact(&ctx, theme_e, dest_e);
    let on_ground = in_contact(&ctx, theme_e, ground_e);
    let still = velocity.linear.length() < s.scene.settle.linear_threshold
        && velocity.angular.length() < s.scene.settle.angular_threshold;
    if !cycle.flight.settles(s, on_dest, on_ground, still) && !lost {
        return;
    }
    let flight = cycle.flight;
    let stacked = on_dest && !on_ground && !lost && transform.translation.y > dest_top(s);
    let outcome = if stacked {
        Outcome::Stacked
    } else if flight.touched_dest {
        Outcome::Fell
    } else {
        Outcome::Missed
    };
    cycle.attempt += 1;
    let attempt = cycle.attempt;
    let max_attempts = s.scene.attempts_per_episode;
    let r = reward(outcome, attempt, max_attempts);
    cycle.cum_reward += r;
    let (record, obs) = attempt_record(s, &cycle, transform, stacked, r);
    let done = stacked || attempt >= max_attempts;
    cycle.phase = if done {
        Phase::EpisodeOver
    } else {
        Phase::Ready
    };
    finished.write(AttemptFinished(AttemptResult {
        record,
        outcome,
        obs,
        done,
        steps: flight.steps,
        attempt,
    }));
}
