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

impl SlurmOptions {
    /// Whether every option can be written into an sbatch script as it is: the first one
    /// that cannot, named.
    pub fn check(&self) -> Result<(), SweepError> {
        let bad = |option, value: &str, why| SweepError::SlurmOption {
            option,
            value: value.to_owned(),
            why,
        };
        if let Some(t) = &self.time {
            let ok = t
                .chars()
                .all(|c| c.is_ascii_digit() || c == ':' || c == '-');
            if t.is_empty() || !ok {
                return Err(bad(
                    "--time",
                    t,
                    "only digits, ':' and '-' (e.g. 30:00, 1-12:00:00)",
                ));
            }
        }
        if let Some(m) = &self.mem {
            let digits = m.strip_suffix(['K', 'M', 'G', 'T']).unwrap_or(m);
            if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) {
                return Err(bad(
                    "--mem",
                    m,
                    "only digits with an optional K, M, G or T (e.g. 4G)",
                ));
            }
        }
        if let Some(p) = &self.partition {
            let ok = p
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_.,-".contains(c));
            if p.is_empty() || !ok {
                return Err(bad("--partition", p, "only letters, digits and _ . , -"));
            }
        }
        if self.cpus == Some(0) {
            return Err(bad("--cpus", "0", "a unit needs at least one core"));
        }
        Ok(())
    }
}

/// `s` quoted for a POSIX shell: in single quotes, each `'` written as `'\''`.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// A path for a script, quoted; refused where sbatch cannot read it back (its `#SBATCH`
/// lines take a backslash as an escape even in quotes, and end at a newline).
fn script_path(what: &'static str, p: &Path) -> Result<String, SweepError> {
    let text = p.to_str().ok_or_else(|| SweepError::SlurmOption {
        option: what,
        value: p.display().to_string(),
        why: "the path is not UTF-8",
    })?;
    if text.chars().any(|c| c.is_control() || c == '\\') {
        return Err(SweepError::SlurmOption {
            option: what,
            value: text.to_owned(),
            why: "a path with a backslash or a control character; use another folder",
        });
    }
    Ok(shell_quote(text))
}

/// Writes `DIR/slurm/<stage>.sbatch` for every stage with units, running `exe`, and
/// returns their paths in stage order. Options and paths that cannot be written into a
/// script safely are refused, naming them.
pub fn write_scripts(
    plan: &Plan,
    dir: &Path,
    exe: &Path,
    opts: &SlurmOptions,
) -> Result<Vec<(Stage, PathBuf)>, SweepError> {
    opts.check()?;
    script_path("the plan folder", dir)?;
    script_path("the stackplay program", exe)?;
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
        let text = script(dir, exe, stage, n, opts)?;
        crate::fsutil::write_file_atomic(&path, text.as_bytes())
            .map_err(|e| SweepError::io(&path, e))?;
        out.push((stage, path));
    }
    Ok(out)
}

/// One stage's script: every path and option single-quoted (sbatch unquotes its
/// `#SBATCH` lines as a shell does).
fn script(
    dir: &Path,
    exe: &Path,
    stage: Stage,
    n: usize,
    o: &SlurmOptions,
) -> Result<String, SweepError> {
    let q = shell_quote;
    let (qdir, qexe) = (
        script_path("the plan folder", dir)?,
        script_path("the stackplay program", exe)?,
    );
    let log = script_path("the plan folder", &log_pattern(dir, stage))?;
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "#SBATCH --job-name={}",
        q(&format!("stackplay-{}", stage.name()))
    );
    let _ = writeln!(s, "#SBATCH --array={}", q(&format!("0-{}", n - 1)));
    let _ = writeln!(s, "#SBATCH --output={log}");
    let _ = writeln!(s, "#SBATCH --kill-on-invalid-dep=yes");
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    if let Some(p) = &o.partition {
        let _ = writeln!(s, "#SBATCH --partition={}", q(p));
    }
    if let Some(t) = &o.time {
        let _ = writeln!(s, "#SBATCH --time={}", q(t));
    }
    if let Some(m) = &o.mem {
        let _ = writeln!(s, "#SBATCH --mem={}", q(m));
    }
    if let Some(c) = o.cpus {
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", q(&c.to_string()));
    }
    // a unit's threads: the cores Slurm gave it (one unless --cpus)
    let _ = writeln!(
        s,
        "export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\""
    );
    let _ = writeln!(
        s,
        "# unit $SLURM_ARRAY_TASK_ID of stage {} of the plan in {qdir}",
        stage.name()
    );
    let _ = writeln!(
        s,
        "exec {qexe} sweep run {qdir} --stage {} --unit \"$SLURM_ARRAY_TASK_ID\" --quiet",
        q(stage.name())
    );
    Ok(s)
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
