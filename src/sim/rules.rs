//! The judging rules of an attempt: outcome and reward.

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

/// Reward of an outcome on the 1-based attempt `attempt` of an episode of `max_attempts`.
///
/// A miss costs 1, a touch that fell earns 9, and a stack earns 1000 on the first attempt,
/// 100 less for each later one (100 on the tenth of ten).
pub fn reward(outcome: Outcome, attempt: u32, max_attempts: u32) -> f64 {
    match outcome {
        Outcome::Missed => -1.0,
        Outcome::Fell => 9.0,
        Outcome::Stacked => {
            let later = f64::from(
                attempt
                    .saturating_sub(1)
                    .min(max_attempts.saturating_sub(1)),
            );
            (1000.0 - 100.0 * later).max(100.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_outcome_has_its_reward() {
        assert_eq!(reward(Outcome::Missed, 1, 10), -1.0);
        assert_eq!(reward(Outcome::Fell, 3, 10), 9.0);
        assert_eq!(reward(Outcome::Stacked, 1, 10), 1000.0);
        assert_eq!(reward(Outcome::Stacked, 2, 10), 900.0);
        assert_eq!(reward(Outcome::Stacked, 10, 10), 100.0);
    }
}
