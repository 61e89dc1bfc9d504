//! The outcome of an attempt (its reward is the scene's rule, `scene::RewardRule`).

use serde::{Deserialize, Serialize};

/// What happened to the theme in one attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Outcome {
    /// Never touched the destination.
    Missed,
    /// Touched the destination but did not stay on it.
    Fell,
    /// Rests on the destination.
    Stacked,
}
