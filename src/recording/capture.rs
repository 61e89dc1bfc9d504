//! The part of a recorder that joins an environment's App: it captures, at every physics
//! step, what the attempt cycle published and where the theme is, and hands the run's
//! sequencer one batch per attempt.

use std::sync::Arc;

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;

use crate::objects::ObjectDef;
use crate::sim::{
    AttemptFinished, AttemptResult, CycleSet, EpisodeStarted, Released, SimClock, SimSettings,
    SimStep, Theme,
};

/// One thing that happened in an environment, at its own simulated time `t` (seconds).
#[derive(Debug, Clone, PartialEq)]
pub enum WorldEvent {
    /// The environment began: its objects.
    Begin {
        destination: Box<ObjectDef>,
        theme: Box<ObjectDef>,
        /// The destination's pose.
        destination_pose: Transform,
    },
    /// An episode began.
    Episode { t: f64, started: EpisodeStarted },
    /// The theme changed to another object (a window's choice) before an episode.
    Theme { t: f64, theme: Box<ObjectDef> },
    /// The theme's pose after a physics step.
    Pose { t: f64, pose: Transform },
    /// The theme was released.
    Released { t: f64, released: Released },
    /// An attempt was judged.
    Finished { t: f64, result: AttemptResult },
}

/// Where an environment's batches go: shared by every environment of a run.
pub trait WorldBatches: Send + Sync {
    /// A batch of environment `order` (one attempt's events, or what is left at the end).
    fn push(&self, order: u64, batch: Vec<WorldEvent>);
    /// Environment `order` is done after `sim_seconds` of simulated time.
    fn finish(&self, order: u64, sim_seconds: f64);
}

/// The capture state of one environment; hands in what is left when the App is dropped.
#[derive(Resource)]
struct Capture {
    sink: Arc<dyn WorldBatches>,
    order: u64,
    every: u64,
    batch: Vec<WorldEvent>,
    seconds: f64,
    /// The theme last told (a window can change it between episodes).
    theme: String,
    /// The environment's clock when the capture began (a window's runs on before).
    clock0: f64,
}

/// Events a batch holds at most before it is handed in without an attempt's end (a window
/// left idle steps on without one).
const HAND_IN: usize = 512;

impl Drop for Capture {
    fn drop(&mut self) {
        if !self.batch.is_empty() {
            self.sink.push(self.order, std::mem::take(&mut self.batch));
        }
        self.sink.finish(self.order, self.seconds);
    }
}

impl Capture {
    /// A capture whose first event tells `world`'s objects as they are now.
    fn new(world: &World, sink: Arc<dyn WorldBatches>, order: u64, every: u32) -> Self {
        let settings = world.resource::<SimSettings>();
        let clock0 = world
            .get_resource::<SimClock>()
            .map_or(0.0, SimClock::seconds);
        let (lo, _) = crate::sim::geometry::local_aabb(&settings.destination.shape);
        let begin = WorldEvent::Begin {
            destination: Box::new(settings.destination.clone()),
            theme: Box::new(settings.theme.clone()),
            destination_pose: Transform::from_xyz(0.0, -lo.y, 0.0),
        };
        Self {
            sink,
            order,
            every: u64::from(every.max(1)),
            batch: vec![begin],
            seconds: 0.0,
            theme: settings.theme.pred.clone(),
            clock0,
        }
    }

    /// Takes what one physics step published; an attempt's end hands its batch in.
    fn observe(&mut self, seen: &mut Seen) {
        let t = seen.clock.seconds() - self.clock0;
        self.seconds = t;
        let mut pose_due = seen.clock.steps.is_multiple_of(self.every);
        for m in seen.started.read() {
            if m.object != self.theme && seen.settings.theme.pred == m.object {
                self.theme.clone_from(&m.object);
                self.batch.push(WorldEvent::Theme {
                    t,
                    theme: Box::new(seen.settings.theme.clone()),
                });
            }
            self.batch.push(WorldEvent::Episode {
                t,
                started: m.clone(),
            });
            pose_due = true;
        }
        for m in seen.released.read() {
            self.batch.push(WorldEvent::Released { t, released: *m });
            pose_due = true;
        }
        let ended: Vec<AttemptResult> = seen.finished.read().map(|m| m.0).collect();
        if (pose_due || !ended.is_empty())
            && let Some(Ok(pose)) = seen.cycle.active_theme().map(|e| seen.theme.get(e))
        {
            self.batch.push(WorldEvent::Pose { t, pose: *pose });
        }
        if ended.is_empty() {
            if self.batch.len() >= HAND_IN {
                self.sink.push(self.order, std::mem::take(&mut self.batch));
            }
            return;
        }
        for result in ended {
            self.batch.push(WorldEvent::Finished { t, result });
        }
        let batch = std::mem::take(&mut self.batch);
        self.sink.push(self.order, batch);
    }
}

/// What a physics step published, as a capture reads it.
#[derive(SystemParam)]
struct Seen<'w, 's> {
    clock: Res<'w, SimClock>,
    settings: Res<'w, SimSettings>,
    started: MessageReader<'w, 's, EpisodeStarted>,
    released: MessageReader<'w, 's, Released>,
    finished: MessageReader<'w, 's, AttemptFinished>,
    cycle: Res<'w, crate::sim::AttemptCycle>,
    theme: Query<'w, 's, &'static Transform, With<Theme>>,
}

/// Adds capturing to an environment's App (after [`crate::sim::StackingPlugin`]).
pub fn attach(app: &mut App, sink: Arc<dyn WorldBatches>, order: u64, every: u32) {
    let state = Capture::new(app.world(), sink, order, every);
    app.insert_resource(state)
        .add_systems(SimStep, capture.in_set(CycleSet::Observe));
}

fn capture(mut cap: ResMut<Capture>, mut seen: Seen) {
    cap.observe(&mut seen);
}

/// A capture a running App turns on and off (the window's *Record* toggle); none at first.
#[derive(Resource, Default)]
pub struct LiveCapture(Option<Capture>);

impl LiveCapture {
    /// Whether it is capturing.
    pub fn is_on(&self) -> bool {
        self.0.is_some()
    }
}

/// Lets `app` capture while it runs: [`start_live`] and [`stop_live`] turn it on and off.
pub fn allow_live(app: &mut App) {
    app.init_resource::<LiveCapture>()
        .add_systems(SimStep, capture_live.in_set(CycleSet::Observe));
}

/// Starts capturing `world` (an App given [`allow_live`]) into `sink`, from its objects now.
pub fn start_live(world: &mut World, sink: Arc<dyn WorldBatches>, order: u64, every: u32) {
    let state = Capture::new(world, sink, order, every);
    world.insert_resource(LiveCapture(Some(state)));
}

/// Stops the live capture, handing in what it holds.
pub fn stop_live(world: &mut World) {
    if let Some(mut live) = world.get_resource_mut::<LiveCapture>() {
        live.0 = None;
    }
}

fn capture_live(mut live: ResMut<LiveCapture>, mut seen: Seen) {
    match live.0.as_mut() {
        Some(cap) => cap.observe(&mut seen),
        None => {
            seen.started.clear();
            seen.released.clear();
            seen.finished.clear();
        }
    }
}
