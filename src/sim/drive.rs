//! How often a driver runs the physics: a window runs [`SimStep`] k times a frame
//! (fast-forward), at a fraction of real time, or not at all (paused, single step).

use std::time::{Duration, Instant};

use bevy::prelude::*;

use super::{SimClock, SimStep};

/// How the steps of an update are chosen while running.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimMode {
    /// A fixed number of steps per update.
    Steps(u32),
    /// Simulated time follows the wall clock at `speed` (1.0 = real time).
    RealTime { speed: f32 },
    /// As many steps as fit `budget_ms` of wall time per update.
    FastForward { budget_ms: f32 },
}

/// How many physics steps each `App::update` runs.
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct SimRate {
    /// The mode while running.
    pub mode: SimMode,
    /// No steps while paused, except a requested single step.
    pub paused: bool,
    /// Run exactly one step at the next update, paused or not.
    pub single_step: bool,
    /// Simulated seconds owed to real time, not yet stepped.
    owed_s: f64,
}

impl SimRate {
    /// Running in `mode`.
    pub fn new(mode: SimMode) -> Self {
        Self {
            mode,
            paused: false,
            single_step: false,
            owed_s: 0.0,
        }
    }
}

impl Default for SimRate {
    fn default() -> Self {
        Self::new(SimMode::Steps(1))
    }
}

/// Steps the last update ran and what they cost, for a HUD.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Default)]
pub struct SimLoad {
    /// Physics steps of the last update.
    pub steps: u32,
    /// Wall time they took.
    pub wall: Duration,
}

/// The set of the system that runs the physics; drivers order their own systems around it.
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub struct DriveSet;

/// Runs [`SimStep`] from `Update` at the rate of [`SimRate`]; for drivers with a frame loop
/// (the window). The headless env does not add it: it runs [`SimStep`] itself.
pub struct SimDriverPlugin {
    /// The rate to start at.
    pub rate: SimRate,
}

impl Plugin for SimDriverPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.rate)
            .init_resource::<SimLoad>()
            .add_systems(Update, run_sim_steps.in_set(DriveSet));
    }
}

/// Upper bound of steps in one update, so a stalled frame cannot run away.
const MAX_STEPS: u32 = 10_000;

fn run_sim_steps(world: &mut World) {
    let mut rate = *world.resource::<SimRate>();
    let dt = f64::from(world.resource::<SimClock>().dt.max(1e-6));
    let frame_s = world
        .get_resource::<Time<Real>>()
        .map_or(0.0, |t| t.delta_secs_f64());
    let start = Instant::now();
    let run = |world: &mut World, n: u32| {
        for _ in 0..n {
            world.run_schedule(SimStep);
        }
        n
    };
    let steps = if rate.single_step {
        run(world, 1)
    } else if rate.paused {
        0
    } else {
        match rate.mode {
            SimMode::Steps(k) => run(world, k.min(MAX_STEPS)),
            SimMode::RealTime { speed } => {
                rate.owed_s += frame_s * f64::from(speed.max(0.0));
                let due = ((rate.owed_s / dt).floor() as u32).min(MAX_STEPS);
                rate.owed_s -= f64::from(due) * dt;
                run(world, due)
            }
            SimMode::FastForward { budget_ms } => {
                let budget = Duration::from_secs_f32(budget_ms.max(0.0) / 1000.0);
                let mut n = 0;
                while start.elapsed() < budget && n < MAX_STEPS {
                    world.run_schedule(SimStep);
                    n += 1;
                }
                n
            }
        }
    };
    rate.single_step = false;
    if rate.paused {
        rate.owed_s = 0.0;
    }
    *world.resource_mut::<SimRate>() = rate;
    *world.resource_mut::<SimLoad>() = SimLoad {
        steps,
        wall: start.elapsed(),
    };
}
