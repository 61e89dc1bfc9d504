//! `stackplay paper`: the whole study in one command, each stage on a progress bar.

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::ProgressBar;
use stackplay::observe::{Observer, Observers, Report, StopSignal};
use stackplay::study::{DEFAULT_STUDY, Study, StudyOptions, run_study};

/// Arguments of `stackplay paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// The report folder to create [default: recordings/paper-<timestamp>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Novelty repetitions [default: the study's, 10; 2 with --quick].
    #[arg(long)]
    reps: Option<usize>,
    /// The reduced study of the study file's `quick` sizes, for a first look.
    #[arg(long)]
    quick: bool,
    /// A folder of original VoxSim CSV files, named by their prefix (e.g. the
    /// `trial-data/122521` folder of a BabyVW clone), imported and compared with.
    #[arg(long)]
    voxsim: Option<PathBuf>,
    /// The study file [default: studies/paper.ron].
    #[arg(long)]
    study: Option<PathBuf>,
    /// The scene of every evaluated policy, for its training and its evaluation, instead
    /// of the study's (e.g. scenes/voxsim-judged.ron).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Print summary.json instead of where the report is.
    #[arg(long)]
    json: bool,
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    rerun: super::RerunArgs,
}

/// One progress bar per stage, counting the stage's units as the library reports them.
pub struct StageBars {
    quiet: bool,
    bar: Mutex<ProgressBar>,
}

impl StageBars {
    /// No bar yet; hidden ones when `quiet`.
    pub fn new(quiet: bool) -> Self {
        Self {
            quiet,
            bar: Mutex::new(ProgressBar::hidden()),
        }
    }

    /// Clears the last bar.
    pub fn finish(&self) {
        if let Ok(bar) = self.bar.lock() {
            bar.finish_and_clear();
        }
    }
}

impl Observer for StageBars {
    fn report(&self, report: &Report<'_>) {
        let Ok(mut bar) = self.bar.lock() else { return };
        match report {
            Report::Stage { name, units } => {
                bar.finish_and_clear();
                *bar = super::progress(*units, self.quiet, name);
            }
            Report::TrainStep { info, .. } => bar.set_position(info.step),
            Report::Attempt { .. } => bar.inc(1),
            Report::CnnEpoch { units, .. } => bar.inc(*units as u64),
            _ => {}
        }
    }
}

fn default_out() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from(format!("recordings/paper-{secs}"))
}

/// Runs the study and says where its report is (or prints its summary).
pub fn paper(args: PaperArgs) -> Result<()> {
    let path = args
        .study
        .clone()
        .unwrap_or_else(|| super::shipped(std::path::Path::new(DEFAULT_STUDY)));
    let mut study = Study::load(&path)?;
    if let Some(scene) = &args.scene {
        study = study.on_scene(scene)?;
    }
    let opts = StudyOptions {
        out: args.out.clone().unwrap_or_else(default_out),
        seed: args.seed,
        reps: args.reps,
        quick: args.quick,
        voxsim: args.voxsim.clone(),
    };
    let recorder = args.rerun.open("stackplay paper")?;
    let stop = StopSignal::ctrl_c()?;
    let bars = StageBars::new(args.quiet || args.json);
    let observers = Observers(vec![&bars, &stop]);
    let summary = run_study(&study, &opts, recorder.as_ref(), &observers)
        .with_context(|| format!("study {}", path.display()))?;
    bars.finish();
    super::finish_recording(recorder)?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        let found: Vec<String> = summary
            .findings
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect();
        println!(
            "report written to {} ({:.0} s); findings: {}",
            opts.out.join("report.md").display(),
            summary.seconds,
            found.join(", ")
        );
    }
    Ok(())
}
