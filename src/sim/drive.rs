//! How often a driver runs the physics: a window runs [`SimStep`] k times a frame
//! (fast-forward), once a frame, or not at all (paused, single step).

use bevy::prelude::*;

use super::SimStep;

/// How many physics steps each `App::update` runs.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Default)]
pub struct SimRate {
    /// Steps per update while running.
    pub steps_per_update: u32,
    /// No steps while paused, except a requested single step.
    pub paused: bool,
    /// Run exactly one step at the next update, paused or not.
    pub single_step: bool,
}

/// Runs [`SimStep`] from `Update` at the rate of [`SimRate`]; for drivers with a frame loop
/// (the window). The headless env does not add it: it runs [`SimStep`] itself.
pub struct SimDriverPlugin {
    /// The rate to start at.
    pub rate: SimRate,
}

impl Plugin for SimDriverPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.rate)
            .add_systems(Update, run_sim_steps);
    }
}

fn run_sim_steps(world: &mut World) {
    let mut rate = *world.resource::<SimRate>();
    let steps = if rate.single_step {
        1
    } else if rate.paused {
        0
    } else {
        rate.steps_per_update
    };
    rate.single_step = false;
    *world.resource_mut::<SimRate>() = rate;
    for _ in 0..steps {
        world.run_schedule(SimStep);
    }
}
