//! `stackplay sweep status DIR`: per stage, how many units are done, running (a unit's
//! hidden output folder is being filled), failed (with the failing unit's log) or waiting.

use std::path::Path;

use super::outputs::{Failure, failure_path, read_json, verify};
use super::plan::{Plan, Stage, Unit};

/// Where one unit stands.
#[derive(Debug, Clone, PartialEq)]
pub enum UnitState {
    /// Its outputs are complete and match its manifest.
    Done,
    /// Its output folder is being written (or was left by a killed run: it runs again).
    Running,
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
    /// Failed units.
    pub failed: Vec<(String, Failure)>,
    /// Units waiting.
    pub waiting: usize,
}

/// Where `unit` stands in `dir`.
pub fn unit_state(dir: &Path, unit: &Unit) -> UnitState {
    if verify(dir, &unit.id).is_ok() {
        return UnitState::Done;
    }
    if let Ok(f) = read_json::<Failure>(&failure_path(dir, &unit.id)) {
        return UnitState::Failed(f);
    }
    let prefix = format!(".{}.tmp-", unit.id);
    let filling = std::fs::read_dir(dir.join("units"))
        .map(|rd| {
            rd.flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        })
        .unwrap_or(false);
    if filling {
        UnitState::Running
    } else {
        UnitState::Waiting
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
                    UnitState::Failed(f) => s.failed.push((u.id.clone(), f)),
                    UnitState::Waiting => s.waiting += 1,
                }
            }
            (stage, s)
        })
        .collect()
}
