//! Sweeps (`studies/seeds.ron`): a study over crossed factors (training seeds, scenes,
//! thresholds, protocols, repetitions), planned as independent work units
//! (`plan`), each a command that writes its outputs whole (`unit`), run in one process, on
//! this machine's cores (`local`) or as Slurm job arrays (`slurm`), watched (`status`) and
//! merged into the same bytes however they ran (`outputs`, `merge`, `summary`, `report`,
//! `figures`).

pub mod figures;
pub mod file;
pub mod local;
pub mod lock;
pub mod merge;
pub mod outputs;
pub mod plan;
pub mod report;
pub mod slurm;
pub mod status;
pub mod summary;
pub mod unit;

pub use file::Sweep;
pub use plan::{Plan, Stage, Unit, plan};

use std::path::{Path, PathBuf};

/// Errors of planning, running and merging a sweep.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The plan folder is one stackplay may not write.
    #[error(transparent)]
    Out(#[from] crate::fsutil::OutError),
    #[error(transparent)]
    Config(#[from] crate::error::ConfigError),
    #[error(transparent)]
    Study(#[from] crate::study::StudyError),
    #[error("{}: {msg}", path.display())]
    Json { path: PathBuf, msg: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing a unit's outputs: {0}")]
    Write(#[from] std::io::Error),
    #[error("{0}")]
    Plan(String),
    #[error("no unit {key:?} ({count} units to choose from, by id or index)")]
    NoUnit { key: String, count: usize },
    #[error("unit {unit} waits for {}", missing.join(", "))]
    Waiting { unit: String, missing: Vec<String> },
    #[error("the plan is not complete: {}{}{}",
        if missing.is_empty() { String::new() } else { format!("{} units not run ({})", missing.len(), missing.join(", ")) },
        if missing.is_empty() || corrupt.is_empty() { "" } else { "; " },
        if corrupt.is_empty() { String::new() } else { format!("corrupt: {}", corrupt.join("; ")) })]
    Incomplete {
        missing: Vec<String>,
        corrupt: Vec<String>,
    },
    #[error("{} units failed ({}); {} units did not run{}", failed.len(),
        failed.iter().map(|(u, log)| format!("{u}: see {log}")).collect::<Vec<_>>().join(", "),
        waiting.len(), if waiting.is_empty() { String::new() } else { format!(" ({})", some(waiting)) })]
    Failed {
        failed: Vec<(String, String)>,
        waiting: Vec<String>,
    },
    #[error("{} units can never run, their inputs never done: {}", units.len(), some(units))]
    NotReady { units: Vec<String> },
    #[error("{what} is being run by {holder}; wait for it or stop it")]
    Locked { what: String, holder: String },
    #[error("{} does not match {} beside it: it was edited by hand; run `sweep plan` again", plan.display(), hash.display())]
    EditedPlan { plan: PathBuf, hash: PathBuf },
    #[error("{}: {msg}; run `sweep plan` again", path.display())]
    InvalidPlan { path: PathBuf, msg: String },
    #[error("{option} {value:?} cannot be passed to sbatch: {why}")]
    SlurmOption {
        option: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("figure {name}: {msg}")]
    Figure { name: String, msg: String },
    #[error("slurm: {0}")]
    Slurm(String),
    #[error("{} exists and holds another plan; give another --out (nothing was written)", .0.display())]
    OtherPlan(PathBuf),
    #[error("stopped on request; running units were killed and left no outputs")]
    Stopped,
}

/// The first ten of `ids`, and how many more.
fn some(ids: &[String]) -> String {
    let shown = ids.iter().take(10).cloned().collect::<Vec<_>>().join(", ");
    match ids.len().saturating_sub(10) {
        0 => shown,
        more => format!("{shown} and {more} more"),
    }
}

impl SweepError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Plans `sweep` into `dir`: writes `dir/plan.json` and its hash (refusing a folder that
/// holds another plan; the same plan again is harmless, and so is planning the same sweep
/// over its plan edited by hand) and returns the plan.
pub fn plan_into(sweep: &Sweep, dir: &Path) -> Result<Plan, SweepError> {
    let p = plan(sweep, dir)?;
    let path = dir.join("plan.json");
    if path.exists() {
        let same = std::fs::read(&path).ok() == Some(p.to_bytes()?);
        let replaces_edited = match Plan::load(dir) {
            Err(SweepError::EditedPlan { .. }) => Plan::same_sweep(&path, &p),
            _ => false,
        };
        if !same && !replaces_edited {
            return Err(SweepError::OtherPlan(dir.to_path_buf()));
        }
    } else {
        // a new plan folder: never one of the user's own files
        crate::fsutil::claim_dir(dir)?;
    }
    p.write(dir)?;
    Ok(p)
}

/// Where the running unit's output goes, for its failure record: Slurm's log of the array
/// task, the log `sweep local` gives it (`STACKPLAY_SWEEP_LOG`), or the terminal.
pub fn unit_log(dir: &Path, stage: Stage) -> String {
    slurm::task_log(dir, stage)
        .or_else(|| std::env::var_os("STACKPLAY_SWEEP_LOG").map(PathBuf::from))
        .map_or_else(|| "the terminal".to_owned(), |p| p.display().to_string())
}
