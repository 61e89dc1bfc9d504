//! `stackplay sweep slurm DIR`: one sbatch script per stage, each a job array over the
//! stage's units (`sweep run DIR --stage S --unit $SLURM_ARRAY_TASK_ID`), each stage after
//! the one before (`afterok`, with `--kill-on-invalid-dep=yes` so that a failed stage's
//! dependents are cancelled rather than left pending), logs in `DIR/logs/`. `--submit`
//! submits them in order with `sbatch` and returns the job ids.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::SweepError;
use super::plan::{Plan, Stage};

/// Slurm's largest array index by default (`MaxArraySize=1001`).
pub const MAX_ARRAY: usize = 1000;

/// The resources each array task asks for; `None` leaves the site's default.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (e.g. `30:00`).
    pub time: Option<String>,
    /// `--mem` (e.g. `4G`).
    pub mem: Option<String>,
    /// `--cpus-per-task`.
    pub cpus: Option<u32>,
}

/// The log of array task `%a` of job `%A` of `stage`, as sbatch names it.
pub fn log_pattern(dir: &Path, stage: Stage) -> PathBuf {
    dir.join("logs").join(format!("{}_%A_%a.log", stage.name()))
}

/// The log of the running array task, from Slurm's environment (`None` outside Slurm).
pub fn task_log(dir: &Path, stage: Stage) -> Option<PathBuf> {
    let job = std::env::var("SLURM_ARRAY_JOB_ID").ok()?;
    let task = std::env::var("SLURM_ARRAY_TASK_ID").ok()?;
    Some(
        dir.join("logs")
            .join(format!("{}_{job}_{task}.log", stage.name())),
    )
}

/// Writes `DIR/slurm/<stage>.sbatch` for every stage with units, running `exe`, and
/// returns their paths in stage order.
pub fn write_scripts(
    plan: &Plan,
    dir: &Path,
    exe: &Path,
    opts: &SlurmOptions,
) -> Result<Vec<(Stage, PathBuf)>, SweepError> {
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| SweepError::io(&logs, e))?;
    let mut out = Vec::new();
    for stage in Stage::ALL {
        let n = plan.stage_units(stage).len();
        if n == 0 {
            continue;
        }
        if n > MAX_ARRAY {
            return Err(SweepError::Plan(format!(
                "stage {} has {n} units, more than a Slurm array takes ({MAX_ARRAY}); split the sweep",
                stage.name()
            )));
        }
        let path = dir.join("slurm").join(format!("{}.sbatch", stage.name()));
        let text = script(dir, exe, stage, n, opts);
        crate::fsutil::write_file_atomic(&path, text.as_bytes())
            .map_err(|e| SweepError::io(&path, e))?;
        out.push((stage, path));
    }
    Ok(out)
}

fn script(dir: &Path, exe: &Path, stage: Stage, n: usize, o: &SlurmOptions) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name=stackplay-{}", stage.name());
    let _ = writeln!(s, "#SBATCH --array=0-{}", n - 1);
    let _ = writeln!(s, "#SBATCH --output={}", log_pattern(dir, stage).display());
    let _ = writeln!(s, "#SBATCH --kill-on-invalid-dep=yes");
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    if let Some(p) = &o.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(t) = &o.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    if let Some(m) = &o.mem {
        let _ = writeln!(s, "#SBATCH --mem={m}");
    }
    if let Some(c) = o.cpus {
        let _ = writeln!(s, "#SBATCH --cpus-per-task={c}");
    }
    // a unit's threads: the cores Slurm gave it (one unless --cpus)
    let _ = writeln!(s, "export RAYON_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-1}}");
    let _ = writeln!(
        s,
        "# unit $SLURM_ARRAY_TASK_ID of stage {} of the plan in {}",
        stage.name(),
        dir.display()
    );
    let _ = writeln!(
        s,
        "exec '{}' sweep run '{}' --stage {} --unit \"$SLURM_ARRAY_TASK_ID\" --quiet",
        exe.display(),
        dir.display(),
        stage.name()
    );
    s
}

/// Submits the scripts in order, each stage `afterok` on the one before, and returns
/// each stage's job id.
pub fn submit(scripts: &[(Stage, PathBuf)]) -> Result<Vec<(Stage, String)>, SweepError> {
    let mut ids: Vec<(Stage, String)> = Vec::new();
    for (stage, path) in scripts {
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable");
        if let Some((_, prev)) = ids.last() {
            cmd.arg(format!("--dependency=afterok:{prev}"));
        }
        let out = cmd
            .arg(path)
            .output()
            .map_err(|e| SweepError::Slurm(format!("sbatch: {e}")))?;
        if !out.status.success() {
            return Err(SweepError::Slurm(format!(
                "sbatch {}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        // `--parsable` prints `jobid` or `jobid;cluster`
        let id = text.trim().split(';').next().unwrap_or("").to_owned();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
            return Err(SweepError::Slurm(format!(
                "sbatch printed {text:?}, not a job id"
            )));
        }
        ids.push((*stage, id));
    }
    Ok(ids)
}
