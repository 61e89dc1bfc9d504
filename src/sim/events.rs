//! What the attempt cycle publishes: bevy messages that any number of systems read (the
//! env, a recorder, the window's panels), each through its own cursor.

use bevy::prelude::*;

use super::AttemptResult;

/// A fresh episode began: the theme waits at its start pose.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct EpisodeStarted {
    /// The theme's object name.
    pub object: String,
    /// Episode number, as written to the records.
    pub episode: u32,
    /// The seed the episode's random choices come from.
    pub seed: u64,
}

/// The theme was placed and released: what the action aimed at and how it was pushed.
#[derive(Message, Debug, Clone, Copy, PartialEq)]
pub struct Released {
    /// Episode number.
    pub episode: u32,
    /// 1-based attempt in the episode.
    pub attempt: u32,
    /// The action, in [0, n]^2.
    pub action: [f32; 2],
    /// Where the action aimed: on the destination's top (or the ground on a miss), world space.
    pub target: Vec3,
    /// The theme's pose at release.
    pub release: Transform,
    /// The jitter impulse applied at release (N s), world space.
    pub jitter: Vec3,
}

/// An attempt was judged: its record row, outcome, reward, observation and whether the
/// episode ended.
#[derive(Message, Debug, Clone, Copy, PartialEq)]
pub struct AttemptFinished(pub AttemptResult);

/// Swaps the buffers of the cycle's messages, dropping those older than one rotation.
///
/// A windowed App does this once a frame (bevy's own message update); the headless env
/// runs [`super::SimStep`] without the main schedule and calls this after each attempt,
/// once every reader has seen the attempt's messages.
pub fn rotate(world: &mut World) {
    world.resource_mut::<Messages<EpisodeStarted>>().update();
    world.resource_mut::<Messages<Released>>().update();
    world.resource_mut::<Messages<AttemptFinished>>().update();
}
