//! The agent's options in a scene, as BabyVW's `StackingAgent` names them: the reward
//! formula and its multipliers, whether an episode goes on after a stack
//! (`useAllAttempts`), what the agent observes (`useHeight`, `useCenterOfGravity`), and
//! how many objects the world holds and which is the destination (`numInteractableObjs`,
//! `destSelectionMethod`).
//! Observation noise (`noisyVectors`) is `noise.observation_sd`; `randomizeStartRotation`
//! is `start_rotation: RandomAxisAligned`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// The reward of an attempt: BabyVW's formula (`StackingAgent.Update`) on the stack's height
/// before (`l`) and after (`c`) it, `n` objects, attempt `a` of `A`:
///
/// ```text
/// r = c > l ? (c - l)(c - 1) : c == n ? (c - 1)^2 : (c - l) - 1
/// r = r > 0 ? r * positive_multiplier : r * negative_multiplier
/// r = r > 0 && decay ? r / A * (A - a + 1) : r
/// r = r > 0 ? r : r + partial_success (+ touched_destination if the theme touched it)
/// ```
///
/// The default is the paper scene's: a stack 1000 (A - a + 1) / A (with its 10 attempts,
/// 1000 on the first and 100 less per later one), a touch that fell 9, a miss -1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardRule {
    /// `posRewardMultiplier`: scales a positive reward (default 1000).
    pub positive_multiplier: f64,
    /// `negRewardMultiplier`: scales a negative one (default 1).
    pub negative_multiplier: f64,
    /// `partialSuccessReward`: added to every reward that is not positive (default 0).
    pub partial_success: f64,
    /// Positive rewards decay over the attempts, as BabyVW's always do (default true).
    pub decay: bool,
    /// stackplay's, not BabyVW's: added to a reward that is not positive when the theme
    /// touched the destination (default 10; 0 gives BabyVW's formula exactly).
    pub touched_destination: f64,
}

impl Default for RewardRule {
    fn default() -> Self {
        Self {
            positive_multiplier: 1000.0,
            negative_multiplier: 1.0,
            partial_success: 0.0,
            decay: true,
            touched_destination: 10.0,
        }
    }
}

/// How an attempt left the stack, for its reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StackChange {
    /// Objects in the stack before the attempt (1: the destination alone).
    pub before: u32,
    /// Objects in the stack after it.
    pub after: u32,
    /// Objects in the world (a full stack holds them all).
    pub objects: u32,
    /// The 1-based attempt, of `max_attempts`.
    pub attempt: u32,
    pub max_attempts: u32,
    /// The theme touched the destination (or the stack) during the attempt.
    pub touched: bool,
}

impl RewardRule {
    /// The reward of `change` (the formula above).
    pub fn reward(&self, change: StackChange) -> f64 {
        let (c, l) = (f64::from(change.after), f64::from(change.before));
        let base = if c > l {
            (c - l) * (c - 1.0)
        } else if change.after == change.objects {
            (c - 1.0) * (c - 1.0)
        } else {
            (c - l) - 1.0
        };
        let scaled = if base > 0.0 {
            base * self.positive_multiplier
        } else {
            base * self.negative_multiplier
        };
        let (a, max) = (f64::from(change.attempt), f64::from(change.max_attempts));
        let decayed = if scaled > 0.0 && self.decay {
            scaled / max * (max - a + 1.0)
        } else {
            scaled
        };
        if decayed > 0.0 {
            decayed
        } else {
            let touch = if change.touched {
                self.touched_destination
            } else {
                0.0
            };
            decayed + self.partial_success + touch
        }
    }

    pub(super) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        for (field, v) in [
            ("reward.positive_multiplier", self.positive_multiplier),
            ("reward.negative_multiplier", self.negative_multiplier),
            ("reward.partial_success", self.partial_success),
            ("reward.touched_destination", self.touched_destination),
        ] {
            crate::limits::REWARD.check(path, field, v)?;
        }
        Ok(())
    }
}

/// How each attempt's destination is chosen (BabyVW's `DestinationSelection`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum DestinationSelection {
    /// Always the scene's destination (BabyVW: only for two-object tasks; the default).
    #[default]
    Consistent,
    /// The top of the tower: the highest object whose top is clear.
    Highest,
}

/// The objects of the world: the destination and `objects - 1` theme objects of the kind
/// being stacked, waiting on the ground in a row behind the first one's place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TowerSpec {
    /// `numInteractableObjs`: objects in the world, the destination included (default 2).
    /// An episode ends when they all stand in one tower, or after the last attempt.
    pub objects: u32,
    /// `destSelectionMethod`: where each attempt puts its theme (default `Consistent`).
    pub destination: DestinationSelection,
}

impl Default for TowerSpec {
    fn default() -> Self {
        Self {
            objects: 2,
            destination: DestinationSelection::Consistent,
        }
    }
}

/// The most objects a tower scene may hold.
pub const MAX_OBJECTS: u32 = 8;

impl TowerSpec {
    pub(super) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        if !(2..=MAX_OBJECTS).contains(&self.objects) {
            return Err(ConfigError::invalid(
                path,
                "tower.objects",
                format!(
                    "must be from 2 to {MAX_OBJECTS} (the destination and at least one theme), got {}",
                    self.objects
                ),
            ));
        }
        if self.objects > 2 && self.destination == DestinationSelection::Consistent {
            return Err(ConfigError::invalid(
                path,
                "tower.destination",
                "with more than two objects the destination must be `Highest` (`Consistent` puts every theme on the same spot)",
            ));
        }
        Ok(())
    }
}

/// The observation's components, in order: the stack's height (1 to the scene's objects),
/// then the theme's centre of gravity x and z relative to the attempt's destination, in
/// destination widths.
pub const OBSERVATION_LAYOUT: [&str; 3] = ["stack_height", "cog_x", "cog_z"];

/// What the agent observes after each attempt, in this order. The records keep all three
/// components whatever the agent sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationSpec {
    /// `useHeight`: the stack's height, 1 to the scene's objects (default on).
    pub height: bool,
    /// `useCenterOfGravity`: the theme's centre of gravity x and z relative to the
    /// destination, in destination widths (default on).
    pub centre_of_gravity: bool,
}

impl Default for ObservationSpec {
    fn default() -> Self {
        Self {
            height: true,
            centre_of_gravity: true,
        }
    }
}

impl ObservationSpec {
    /// Which of the record's three observation components (height, x, z) the agent sees.
    pub fn mask(&self) -> [bool; 3] {
        [self.height, self.centre_of_gravity, self.centre_of_gravity]
    }

    /// The components of `values` (height, x, z) the agent sees, in order.
    pub fn keep(&self, values: [f32; 3]) -> Vec<f32> {
        values
            .into_iter()
            .zip(self.mask())
            .filter_map(|(v, on)| on.then_some(v))
            .collect()
    }

    /// The names of the components the agent sees, in order.
    pub fn layout(&self) -> Vec<String> {
        OBSERVATION_LAYOUT
            .iter()
            .zip(self.mask())
            .filter(|(_, on)| *on)
            .map(|(n, _)| (*n).to_owned())
            .collect()
    }

    pub(super) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        if self.height || self.centre_of_gravity {
            return Ok(());
        }
        Err(ConfigError::invalid(
            path,
            "observation",
            "the agent must observe something: turn on height or centre_of_gravity",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(before: u32, after: u32, attempt: u32, touched: bool) -> StackChange {
        StackChange {
            before,
            after,
            objects: 2,
            attempt,
            max_attempts: 10,
            touched,
        }
    }

    #[test]
    fn the_default_rule_is_the_papers_scheme() {
        let r = RewardRule::default();
        assert_eq!(r.reward(change(1, 2, 1, true)), 1000.0);
        assert_eq!(r.reward(change(1, 2, 3, true)), 800.0);
        assert_eq!(r.reward(change(1, 2, 10, true)), 100.0);
        assert_eq!(r.reward(change(1, 1, 4, true)), 9.0);
        assert_eq!(r.reward(change(1, 1, 4, false)), -1.0);
    }

    #[test]
    fn babyvws_formula_by_hand_for_a_sequence_of_outcomes() {
        let r = RewardRule {
            positive_multiplier: 2.0,
            negative_multiplier: 3.0,
            partial_success: 0.5,
            decay: true,
            touched_destination: 0.0,
        };
        // Three objects, five attempts: a miss, a stack of two, a fall back to one, a
        // tower of three, then the full tower kept.
        let three = |before, after, attempt| StackChange {
            before,
            after,
            objects: 3,
            attempt,
            max_attempts: 5,
            touched: true,
        };
        // miss: (1-1)-1 = -1, * 3 = -3, + 0.5
        assert_eq!(r.reward(three(1, 1, 1)), -2.5);
        // two: (2-1)(2-1) = 1, * 2 = 2, / 5 * (5-2+1) = 1.6
        assert!((r.reward(three(1, 2, 2)) - 1.6).abs() < 1e-12);
        // fall: (1-2)-1 = -2, * 3 = -6, + 0.5
        assert_eq!(r.reward(three(2, 1, 3)), -5.5);
        // three from one: (3-1)(3-1) = 4, * 2 = 8, / 5 * (5-4+1) = 3.2
        assert!((r.reward(three(1, 3, 4)) - 3.2).abs() < 1e-12);
        // kept full: (3-1)^2 = 4, * 2 = 8, / 5 * (5-5+1) = 1.6
        assert!((r.reward(three(3, 3, 5)) - 1.6).abs() < 1e-12);
        // Without decay the positive rewards are the multiplied ones.
        let flat = RewardRule { decay: false, ..r };
        assert_eq!(flat.reward(three(1, 3, 4)), 8.0);
    }

    #[test]
    fn the_layout_follows_the_switches() {
        let both = ObservationSpec::default();
        assert_eq!(both.layout(), ["stack_height", "cog_x", "cog_z"]);
        let cog = ObservationSpec {
            height: false,
            ..both
        };
        assert_eq!(cog.layout(), ["cog_x", "cog_z"]);
        assert_eq!(cog.mask(), [false, true, true]);
    }
}
