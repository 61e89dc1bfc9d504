//! `stackplay sweep status DIR`: per stage, how many units are done, running (someone
//! holds the unit's lock), stopped (a stopped or killed run left a hidden folder, removed
//! now: the unit runs again), stale (an input changed after the unit ran), failed (with
//! the failing unit's log) or waiting.

use std::path::Path;

use super::lock::{Lock, Probe, unit_lock_path};
use super::outputs::{Failure, Unverified, failure_path, read_json, temporaries, verify};
use super::plan::{Plan, Stage, Unit};

/// Where one unit stands.
#[derive(Debug, Clone, PartialEq)]
pub enum UnitState {
    /// Its outputs are complete, match its manifest, and no input changed after it.
    Done,
    /// A process holds its lock: it is being run.
    Running,
    /// A run of it was stopped or killed; what it left is removed (it runs again).
    Stopped,
    /// Its outputs are whole but an input changed after it ran (it runs again): why.
    Stale(String),
    /// It failed: the error and where its output went.
    Failed(Failure),
    /// Not run yet (or its outputs are corrupt: it runs again).
    Waiting,
}

/// One stage's counts, and its failed units with their failures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageStatus {
    /// Units done.
    pub done: usize,
    /// Units running.
    pub running: usize,
    /// Units whose stopped run was cleaned up.
    pub stopped: Vec<String>,
    /// Units whose inputs changed after them, with why.
    pub stale: Vec<(String, String)>,
    /// Failed units.
    pub failed: Vec<(String, Failure)>,
    /// Units waiting.
    pub waiting: usize,
}

/// Whether someone runs `unit` now, or what a stopped run of it left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activity {
    /// Its lock is held.
    Running,
    /// Nobody held its lock, and a stopped run's temporaries were removed.
    Cleaned,
    /// Nobody runs it (or nobody can tell), and nothing was left.
    Idle,
}

/// Whether `unit` is being run; where nobody holds its lock, removes the hidden
/// temporaries a stopped or killed run of it left.
pub fn activity(dir: &Path, unit: &Unit) -> Activity {
    let lock = unit_lock_path(dir, &unit.id);
    let left = temporaries(dir, unit);
    if left.is_empty() && !lock.exists() {
        return Activity::Idle;
    }
    match Lock::probe(&lock) {
        Probe::Held => Activity::Running,
        Probe::Free(_held_while_cleaning) if !left.is_empty() => {
            remove_all(&left);
            Activity::Cleaned
        }
        Probe::Free(_) | Probe::Unknown => Activity::Idle,
    }
}

/// Removes `paths` (folders or files); what cannot be removed is left for the next try.
pub(crate) fn remove_all(paths: &[std::path::PathBuf]) {
    for p in paths {
        let _ = if p.is_dir() {
            std::fs::remove_dir_all(p)
        } else {
            std::fs::remove_file(p)
        };
    }
}

/// Where `unit` stands in `dir` (cleaning up after a stopped run of it).
pub fn unit_state(dir: &Path, unit: &Unit) -> UnitState {
    match activity(dir, unit) {
        Activity::Running => return UnitState::Running,
        Activity::Cleaned => return UnitState::Stopped,
        Activity::Idle => {}
    }
    match verify(dir, unit) {
        Ok(_) => return UnitState::Done,
        Err(Unverified::Stale(why)) => return UnitState::Stale(why),
        Err(_) => {}
    }
    match read_json::<Failure>(&failure_path(dir, &unit.id)) {
        Ok(f) => UnitState::Failed(f),
        Err(_) => UnitState::Waiting,
    }
}

/// Every stage's status, in order.
pub fn status(plan: &Plan, dir: &Path) -> Vec<(Stage, StageStatus)> {
    Stage::ALL
        .iter()
        .map(|&stage| {
            let mut s = StageStatus::default();
            for u in plan.stage_units(stage) {
                match unit_state(dir, u) {
                    UnitState::Done => s.done += 1,
                    UnitState::Running => s.running += 1,
                    UnitState::Stopped => s.stopped.push(u.id.clone()),
                    UnitState::Stale(why) => s.stale.push((u.id.clone(), why)),
                    UnitState::Failed(f) => s.failed.push((u.id.clone(), f)),
                    UnitState::Waiting => s.waiting += 1,
                }
            }
            (stage, s)
        })
        .collect()
}
