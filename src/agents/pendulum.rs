//! Pendulum-v1 written to gymnasium's equations: a check of the learning code that does not
//! depend on our physics (RL-Zoo's TD3 reaches a mean return of -152 +/- 90 on it).

use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::environment::{Environment, Transition, check_action};
use super::error::AgentError;

/// Gymnasium's `Pendulum-v1` under its default 200-step time limit.
///
/// Observation `[cos th, sin th, thdot]`; the action in [-1, 1] is scaled to a torque in
/// [-2, 2]; reward `-(angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2)`; the episode is
/// truncated (never terminated) after 200 steps. State in f64, as numpy computes it.
#[derive(Debug, Clone)]
pub struct Pendulum {
    th: f64,
    thdot: f64,
    t: u32,
}

impl Pendulum {
    /// Maximum torque (N m).
    pub const MAX_TORQUE: f64 = 2.0;
    /// Maximum angular speed (rad/s).
    pub const MAX_SPEED: f64 = 8.0;
    /// Time step (s).
    pub const DT: f64 = 0.05;
    /// Gravity.
    pub const G: f64 = 10.0;
    /// Mass.
    pub const M: f64 = 1.0;
    /// Length.
    pub const L: f64 = 1.0;
    /// Steps per episode (gymnasium's TimeLimit).
    pub const EPISODE_LEN: u32 = 200;

    /// A pendulum hanging still (reset it before use).
    pub fn new() -> Self {
        Self {
            th: PI,
            thdot: 0.0,
            t: 0,
        }
    }

    fn obs(&self) -> Vec<f32> {
        vec![
            self.th.cos() as f32,
            self.th.sin() as f32,
            self.thdot as f32,
        ]
    }
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

/// Angle wrapped to [-pi, pi), as gymnasium's `angle_normalize` (Python's floored modulo).
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Environment for Pendulum {
    fn obs_dim(&self) -> usize {
        3
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.th = rng.random_range(-PI..=PI);
        self.thdot = rng.random_range(-1.0..=1.0);
        self.t = 0;
        self.obs()
    }
    fn step(&mut self, action: &[f32]) -> Result<Transition, AgentError> {
        check_action(action, 1)?;
        let u =
            (f64::from(action[0]) * Self::MAX_TORQUE).clamp(-Self::MAX_TORQUE, Self::MAX_TORQUE);
        let (g, m, l, dt) = (Self::G, Self::M, Self::L, Self::DT);
        let cost = angle_normalize(self.th).powi(2) + 0.1 * self.thdot.powi(2) + 0.001 * u * u;
        let newthdot =
            self.thdot + (3.0 * g / (2.0 * l) * self.th.sin() + 3.0 / (m * l * l) * u) * dt;
        let newthdot = newthdot.clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
        self.th += newthdot * dt;
        self.thdot = newthdot;
        self.t += 1;
        Ok(Transition {
            obs: self.obs(),
            reward: -cost as f32,
            terminated: false,
            truncated: self.t >= Self::EPISODE_LEN,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_wraps_like_python() {
        assert!((angle_normalize(3.0 * PI / 2.0) - (-PI / 2.0)).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - (PI / 2.0)).abs() < 1e-12);
        assert!((angle_normalize(0.25) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn one_step_matches_gymnasium_equations() {
        let mut p = Pendulum {
            th: 1.0,
            thdot: 0.5,
            t: 0,
        };
        let tr = p.step(&[0.5]).unwrap();
        // u = 1; thdot' = 0.5 + (15 sin 1 + 3) * 0.05; th' = 1 + thdot' * 0.05
        let thdot = 0.5 + (15.0 * 1f64.sin() + 3.0) * 0.05;
        let th = 1.0 + thdot * 0.05;
        assert!((p.thdot - thdot).abs() < 1e-12 && (p.th - th).abs() < 1e-12);
        let cost = 1.0 + 0.1 * 0.25 + 0.001;
        assert!((f64::from(tr.reward) + cost).abs() < 1e-6);
        assert!(!tr.terminated && !tr.truncated);
    }

    #[test]
    fn episodes_are_truncated_after_200_steps() {
        let mut p = Pendulum::new();
        p.reset(3);
        for i in 1..=200 {
            let tr = p.step(&[0.0]).unwrap();
            assert_eq!(tr.truncated, i == 200);
            assert!(!tr.terminated);
        }
    }
}
