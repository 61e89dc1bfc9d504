//! `stackplay sweep local DIR --jobs N`: the plan's units on N worker processes of this
//! machine, each `stackplay sweep run DIR --unit ID` with its output in `DIR/logs/ID.log`,
//! started once all its inputs are done. A failed unit's dependents do not run; the
//! others do, and the run ends with the failures and the units not run named.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use super::SweepError;
use super::outputs::verify;
use super::plan::{Plan, Stage, Unit};
use super::status::activity;
use crate::observe::{Observer, Report};

/// How to run a plan locally.
#[derive(Debug, Clone)]
pub struct LocalRun<'a> {
    /// The plan folder.
    pub dir: &'a Path,
    /// The `stackplay` program each worker runs.
    pub exe: &'a Path,
    /// Worker processes at once.
    pub jobs: usize,
}

/// The log of unit `id` run by `sweep local`.
pub fn local_log(dir: &Path, id: &str) -> PathBuf {
    dir.join("logs").join(format!("{id}.log"))
}

/// Runs every unit not yet done, reporting `Report::Stage` once per stage (with its
/// unit count) and `Report::UnitDone` for each finished unit to `observer`, which can stop
/// it (running units are then killed and what they left removed). The caller holds the
/// plan's lock ([`super::lock::Lock::plan`]). Fails naming every unit not done.
pub fn run_local(plan: &Plan, run: &LocalRun, observer: &dyn Observer) -> Result<(), SweepError> {
    let logs = run.dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| SweepError::io(&logs, e))?;
    for u in &plan.units {
        activity(run.dir, u);
    }
    let mut done = done_already(plan, run.dir);
    report_stages(plan, &done, observer);
    let mut failed: BTreeMap<String, String> = BTreeMap::new();
    let mut running: Vec<(&Unit, Child)> = Vec::new();
    let threads = (std::thread::available_parallelism().map_or(1, |n| n.get()) / run.jobs).max(1);
    loop {
        if observer.should_stop() {
            stop(run.dir, running);
            return Err(SweepError::Stopped);
        }
        reap(run, &mut running, &mut done, &mut failed, observer)?;
        let busy: BTreeSet<&str> = running.iter().map(|(u, _)| u.id.as_str()).collect();
        let ready: Vec<&Unit> = plan
            .units
            .iter()
            .filter(|u| !done.contains(u.id.as_str()) && !busy.contains(u.id.as_str()))
            .filter(|u| !failed.contains_key(&u.id))
            .filter(|u| u.inputs.iter().all(|i| done.contains(i.as_str())))
            .take(run.jobs.saturating_sub(running.len()))
            .collect();
        if ready.is_empty() && running.is_empty() {
            break;
        }
        for u in ready {
            running.push((u, spawn(run, u, threads)?));
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    outcome(plan, &done, failed)
}

/// The units done whose inputs are all done too, stage by stage (a unit whose input runs
/// again is run again too: `sweep run` skips it if the input came out the same).
fn done_already<'a>(plan: &'a Plan, dir: &Path) -> BTreeSet<&'a str> {
    let mut done = BTreeSet::new();
    for stage in Stage::ALL {
        for u in plan.stage_units(stage) {
            if u.inputs.iter().all(|i| done.contains(i.as_str())) && verify(dir, u).is_ok() {
                done.insert(u.id.as_str());
            }
        }
    }
    done
}

/// Reports each stage with its unit count, and the units done already.
fn report_stages(plan: &Plan, done: &BTreeSet<&str>, observer: &dyn Observer) {
    for stage in Stage::ALL {
        let units = plan.stage_units(stage);
        let finished = units
            .iter()
            .filter(|u| done.contains(u.id.as_str()))
            .count();
        let name = stage.name();
        observer.report(&Report::Stage {
            name,
            units: units.len() as u64,
        });
        for _ in 0..finished {
            observer.report(&Report::UnitDone { stage: name });
        }
    }
}

/// Moves the workers that ended into `done` or `failed`.
fn reap<'a>(
    run: &LocalRun,
    running: &mut Vec<(&'a Unit, Child)>,
    done: &mut BTreeSet<&'a str>,
    failed: &mut BTreeMap<String, String>,
    observer: &dyn Observer,
) -> Result<(), SweepError> {
    let mut i = 0;
    while i < running.len() {
        let status = running[i]
            .1
            .try_wait()
            .map_err(|e| SweepError::io(run.exe, e))?;
        let Some(st) = status else {
            i += 1;
            continue;
        };
        let (u, _) = running.swap_remove(i);
        if st.success() {
            done.insert(u.id.as_str());
            observer.report(&Report::UnitDone {
                stage: u.stage.name(),
            });
        } else {
            let log = local_log(run.dir, &u.id);
            failed.insert(u.id.clone(), log.display().to_string());
        }
    }
    Ok(())
}

/// Kills the running workers and removes what they left.
fn stop(dir: &Path, running: Vec<(&Unit, Child)>) {
    for (u, mut c) in running {
        let _ = c.kill();
        let _ = c.wait();
        activity(dir, u);
    }
}

/// Ok where every unit is done; else the failed units and those that did not run.
fn outcome(
    plan: &Plan,
    done: &BTreeSet<&str>,
    failed: BTreeMap<String, String>,
) -> Result<(), SweepError> {
    let not_run: Vec<String> = plan
        .units
        .iter()
        .filter(|u| !done.contains(u.id.as_str()) && !failed.contains_key(&u.id))
        .map(|u| u.id.clone())
        .collect();
    if !failed.is_empty() {
        return Err(SweepError::Failed {
            failed: failed.into_iter().collect(),
            waiting: not_run,
        });
    }
    if !not_run.is_empty() {
        return Err(SweepError::NotReady { units: not_run });
    }
    Ok(())
}

fn spawn(run: &LocalRun, u: &Unit, threads: usize) -> Result<Child, SweepError> {
    let log = local_log(run.dir, &u.id);
    let file = std::fs::File::create(&log).map_err(|e| SweepError::io(&log, e))?;
    let err = file.try_clone().map_err(|e| SweepError::io(&log, e))?;
    Command::new(run.exe)
        .args(["sweep", "run"])
        .arg(run.dir)
        .args(["--unit", &u.id, "--quiet"])
        .env("STACKPLAY_SWEEP_LOG", &log)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(err)
        .spawn()
        .map_err(|e| SweepError::io(run.exe, e))
}
