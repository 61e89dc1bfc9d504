//! The part of a recorder that joins an environment's App: it captures, at every physics
//! step, what the attempt cycle published and where the theme is, and hands the run's
//! sequencer one batch per attempt.

use std::sync::Arc;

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
}

impl Drop for Capture {
    fn drop(&mut self) {
        if !self.batch.is_empty() {
            self.sink.push(self.order, std::mem::take(&mut self.batch));
        }
        self.sink.finish(self.order, self.seconds);
    }
}

/// Adds capturing to an environment's App (after [`crate::sim::StackingPlugin`]).
pub fn attach(app: &mut App, sink: Arc<dyn WorldBatches>, order: u64, every: u32) {
    let settings = app.world().resource::<SimSettings>().clone();
    let (lo, _) = crate::sim::geometry::local_aabb(&settings.destination.shape);
    let begin = WorldEvent::Begin {
        destination: Box::new(settings.destination.clone()),
        theme: Box::new(settings.theme.clone()),
        destination_pose: Transform::from_xyz(0.0, -lo.y, 0.0),
    };
    app.insert_resource(Capture {
        sink,
        order,
        every: u64::from(every.max(1)),
        batch: vec![begin],
        seconds: 0.0,
    })
    .add_systems(SimStep, capture.in_set(CycleSet::Observe));
}

fn capture(
    mut cap: ResMut<Capture>,
    clock: Res<SimClock>,
    mut started: MessageReader<EpisodeStarted>,
    mut released: MessageReader<Released>,
    mut finished: MessageReader<AttemptFinished>,
    theme: Query<&Transform, With<Theme>>,
) {
    let t = clock.seconds();
    cap.seconds = t;
    let mut pose_due = clock.steps.is_multiple_of(cap.every);
    for m in started.read() {
        cap.batch.push(WorldEvent::Episode {
            t,
            started: m.clone(),
        });
        pose_due = true;
    }
    for m in released.read() {
        cap.batch.push(WorldEvent::Released { t, released: *m });
        pose_due = true;
    }
    let ended: Vec<AttemptResult> = finished.read().map(|m| m.0).collect();
    if (pose_due || !ended.is_empty())
        && let Ok(pose) = theme.single()
    {
        cap.batch.push(WorldEvent::Pose { t, pose: *pose });
    }
    if ended.is_empty() {
        return;
    }
    for result in ended {
        cap.batch.push(WorldEvent::Finished { t, result });
    }
    let batch = std::mem::take(&mut cap.batch);
    cap.sink.push(cap.order, batch);
}
