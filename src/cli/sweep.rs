//! `stackplay sweep plan|run|local|slurm|status|merge`: a study over crossed factors as
//! independent units, run here or on Slurm, merged into one report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use indicatif::{MultiProgress, ProgressBar};
use stackplay::observe::{Observer, Observers, Report, StopSignal};
use stackplay::sweep::local::{LocalRun, run_local};
use stackplay::sweep::lock::Lock;
use stackplay::sweep::slurm::{SlurmOptions, submit, write_scripts};
use stackplay::sweep::status::status;
use stackplay::sweep::unit::{Ran, run_unit};
use stackplay::sweep::{Plan, Stage, Sweep, plan_into, unit_log};

/// The sweep subcommands.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Expand a sweep file into work units: writes DIR/plan.json, prints the units per stage.
    Plan(PlanArgs),
    /// Run one unit (skipped when its outputs are complete).
    Run(RunArgs),
    /// Run every unit not yet done on worker processes of this machine.
    Local(LocalArgs),
    /// Write one sbatch script per stage (job arrays); --submit submits them in order.
    Slurm(SlurmArgs),
    /// Per stage, how many units are done, running, stopped, stale, failed or waiting.
    Status(DirArg),
    /// Merge a complete plan into DIR/report.md, DIR/summary.json and DIR/figures/.
    Merge(DirArg),
}

/// Arguments of `sweep plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The sweep file (e.g. studies/seeds-quick.ron).
    sweep: PathBuf,
    /// The plan folder.
    #[arg(long)]
    out: PathBuf,
    /// The study's reduced sizes, whatever the sweep file says (as `paper --quick`).
    #[arg(long)]
    quick: bool,
}

/// A plan folder.
#[derive(Debug, Args)]
pub struct DirArg {
    /// The plan folder (from `sweep plan`).
    dir: PathBuf,
}

/// Arguments of `sweep run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The plan folder.
    dir: PathBuf,
    /// The unit: its id, or its index (within --stage, as $SLURM_ARRAY_TASK_ID gives it).
    #[arg(long)]
    unit: String,
    /// The stage --unit counts within (train, eval, novelty, merge).
    #[arg(long)]
    stage: Option<Stage>,
    #[arg(long)]
    quiet: bool,
}

/// Arguments of `sweep local`.
#[derive(Debug, Args)]
pub struct LocalArgs {
    /// The plan folder.
    dir: PathBuf,
    /// Worker processes at once [default: the cores].
    #[arg(long, value_parser = super::count::<usize>(1, stackplay::limits::MAX_THREADS))]
    jobs: Option<usize>,
    #[arg(long)]
    quiet: bool,
}

/// Arguments of `sweep slurm`.
#[derive(Debug, Args)]
pub struct SlurmArgs {
    /// The plan folder (on storage every node sees).
    dir: PathBuf,
    #[arg(long)]
    partition: Option<String>,
    /// Time limit of each unit (e.g. 30:00).
    #[arg(long)]
    time: Option<String>,
    /// Memory of each unit (e.g. 4G).
    #[arg(long)]
    mem: Option<String>,
    /// Cores of each unit.
    #[arg(long)]
    cpus: Option<u32>,
    /// Submit the scripts with sbatch and print the job ids.
    #[arg(long)]
    submit: bool,
}

/// Runs a sweep subcommand.
pub fn sweep(cmd: SweepCommand) -> Result<()> {
    match cmd {
        SweepCommand::Plan(a) => plan(&a),
        SweepCommand::Run(a) => run(&a),
        SweepCommand::Local(a) => local(&a),
        SweepCommand::Slurm(a) => slurm(&a),
        SweepCommand::Status(a) => print_status(&a.dir),
        SweepCommand::Merge(a) => merge(&a.dir),
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("{}", p.display()))
}

fn load(dir: &Path) -> Result<(PathBuf, Plan)> {
    let dir = absolute(dir)?;
    let plan = Plan::load(&dir)?;
    Ok((dir, plan))
}

fn plan(a: &PlanArgs) -> Result<()> {
    let mut sweep = Sweep::load(&a.sweep)?;
    sweep.file.quick |= a.quick;
    let dir = absolute(&a.out)?;
    let plan = plan_into(&sweep, &dir)?;
    println!(
        "{} points, {} units in {}",
        plan.points.len(),
        plan.units.len(),
        dir.join("plan.json").display()
    );
    let mut total = 0.0;
    for (stage, n, cost) in plan.counts() {
        total += cost;
        println!(
            "  {:<8} {n:>5} units, about {:.0} CPU-minutes",
            stage.name(),
            cost / 60.0
        );
    }
    println!("  in all about {:.1} CPU-hours", total / 3600.0);
    Ok(())
}

fn run(a: &RunArgs) -> Result<()> {
    let (dir, plan) = load(&a.dir)?;
    let unit = plan.find(&a.unit, a.stage)?.clone();
    let stop = StopSignal::ctrl_c()?;
    let bars = super::paper::StageBars::new(a.quiet);
    let observers = Observers(vec![&bars, &stop]);
    let log = unit_log(&dir, unit.stage);
    let ran = run_unit(&plan, &dir, &unit, &log, &observers)
        .with_context(|| format!("unit {}", unit.id))?;
    bars.finish();
    match ran {
        Ran::Skipped => println!("{}: outputs complete, skipped", unit.id),
        Ran::Done => println!("{}: done", unit.id),
    }
    Ok(())
}

/// One bar per stage, counting its finished units.
struct UnitBars {
    multi: MultiProgress,
    bars: Mutex<BTreeMap<String, ProgressBar>>,
    quiet: bool,
}

impl Observer for UnitBars {
    fn report(&self, report: &Report<'_>) {
        let Ok(mut bars) = self.bars.lock() else {
            return;
        };
        match report {
            Report::Stage { name, units } => {
                let bar = self.multi.add(super::progress(*units, self.quiet, name));
                bars.insert((*name).to_owned(), bar);
            }
            Report::UnitDone { stage } => {
                if let Some(b) = bars.get(*stage) {
                    b.inc(1);
                }
            }
            _ => {}
        }
    }
}

fn local(a: &LocalArgs) -> Result<()> {
    let (dir, plan) = load(&a.dir)?;
    // held until the run ends: a second `sweep local` of this plan is refused
    let _lock = Lock::plan(&dir)?;
    let exe = std::env::current_exe().context("the stackplay program's path")?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let bars = UnitBars {
        multi: MultiProgress::new(),
        bars: Mutex::new(BTreeMap::new()),
        quiet: a.quiet,
    };
    let stop = StopSignal::ctrl_c()?;
    let observers = Observers(vec![&bars, &stop]);
    let started = std::time::Instant::now();
    let run = LocalRun {
        dir: &dir,
        exe: &exe,
        jobs,
    };
    run_local(&plan, &run, &observers)?;
    if let Ok(bars) = bars.bars.lock() {
        bars.values().for_each(ProgressBar::finish);
    }
    println!(
        "{} units done in {:.0} s on {jobs} workers; report in {}",
        plan.units.len(),
        started.elapsed().as_secs_f64(),
        dir.join("report.md").display()
    );
    Ok(())
}

fn slurm(a: &SlurmArgs) -> Result<()> {
    let (dir, plan) = load(&a.dir)?;
    let exe = std::env::current_exe().context("the stackplay program's path")?;
    let opts = SlurmOptions {
        partition: a.partition.clone(),
        time: a.time.clone(),
        mem: a.mem.clone(),
        cpus: a.cpus,
    };
    let scripts = write_scripts(&plan, &dir, &exe, &opts)?;
    if !a.submit {
        println!("sbatch scripts (submit each after the one before, or pass --submit):");
        for (_, p) in &scripts {
            println!("  {}", p.display());
        }
        return Ok(());
    }
    for (stage, id) in submit(&scripts)? {
        println!("{} {id}", stage.name());
    }
    Ok(())
}

fn print_status(dir: &Path) -> Result<()> {
    let (dir, plan) = load(dir)?;
    for (stage, s) in status(&plan, &dir) {
        println!(
            "{:<8} done {:>4}  running {:>3}  stopped {:>3}  stale {:>3}  failed {:>3}  waiting {:>4}",
            stage.name(),
            s.done,
            s.running,
            s.stopped.len(),
            s.stale.len(),
            s.failed.len(),
            s.waiting
        );
        for id in &s.stopped {
            println!("  stopped {id}: what its stopped run left was removed; it runs again");
        }
        for (id, why) in &s.stale {
            println!("  stale {id}: {why}; it runs again");
        }
        for (id, f) in &s.failed {
            println!("  failed {id}: {} (log: {})", f.error, f.log);
        }
    }
    Ok(())
}

fn merge(dir: &Path) -> Result<()> {
    let (dir, plan) = load(dir)?;
    let unit = plan.find("merge", Some(Stage::Merge))?.clone();
    let stop = StopSignal::ctrl_c()?;
    let log = unit_log(&dir, Stage::Merge);
    run_unit(&plan, &dir, &unit, &log, &stop)?;
    println!("report written to {}", dir.join("report.md").display());
    Ok(())
}
