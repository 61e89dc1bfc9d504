//! Command handlers of the binary: parse, call the library, print. No experiment logic here.

pub mod curriculum;
pub mod dataset;
pub mod gui;
pub mod learn;
pub mod novelty;
pub mod paper;
pub mod sim;
pub mod sweep;
pub mod td3;

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};

/// The scene to use: the given path, else `scenes/paper.ron` in the working directory,
/// else the one shipped beside the program's sources.
pub fn scene_path(given: Option<&Path>) -> PathBuf {
    match given {
        Some(p) => p.to_path_buf(),
        None => shipped(Path::new(stackplay::scene::DEFAULT_SCENE)),
    }
}

/// A project file by its path relative to the project root: in the working directory when
/// it is there, else the one shipped beside the program's sources. Absolute paths and
/// paths that exist are returned as they are.
pub fn shipped(rel: &Path) -> PathBuf {
    stackplay::fsutil::shipped(rel)
}

/// The suite `name` (`assets/suites/<name>.ron`) or the suite file at a `.ron` path.
pub fn load_suite(name: &str) -> anyhow::Result<stackplay::novelty::suite::Suite> {
    Ok(stackplay::novelty::suite::Suite::named(name)?)
}

/// A progress bar of `len` steps, hidden when `quiet`.
pub fn progress(len: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} {msg} ({eta})")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_owned());
    bar
}

/// What a progress bar counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Count {
    /// Every recorded attempt.
    Attempts,
    /// Every finished episode.
    Episodes,
    /// Training timesteps, with the running mean reward (divided by `reward_scale`).
    TrainSteps { reward_scale: f32 },
    /// CNN epochs.
    Epochs,
}

/// A terminal progress bar as one more observer of the library's long work.
pub struct Bar {
    pub bar: ProgressBar,
    count: Count,
}

impl Bar {
    /// A bar of `len` units of `count`, hidden when `quiet`.
    pub fn new(len: u64, quiet: bool, what: &str, count: Count) -> Self {
        Self {
            bar: progress(len, quiet, what),
            count,
        }
    }
}

impl stackplay::observe::Observer for Bar {
    fn report(&self, report: &stackplay::observe::Report<'_>) {
        use stackplay::observe::Report;
        match (self.count, report) {
            (Count::Attempts, Report::Attempt { .. }) => self.bar.inc(1),
            (Count::Episodes, Report::Attempt { done: true, .. }) => self.bar.inc(1),
            (Count::TrainSteps { reward_scale }, Report::TrainStep { info, .. }) => {
                self.bar.set_position(info.step);
                if info.step % 50 == 0 {
                    self.bar.set_message(format!(
                        "mean reward {:.1}",
                        info.running_mean_reward / reward_scale
                    ));
                }
            }
            (
                Count::Epochs,
                Report::CnnEpoch {
                    experiment, units, ..
                },
            ) => {
                if self.bar.prefix() != format!("exp {experiment}") {
                    self.bar.set_prefix(format!("exp {experiment}"));
                }
                self.bar.inc(*units as u64);
            }
            _ => {}
        }
    }
}

/// The rerun options every long command takes.
#[derive(Debug, Clone, clap::Args)]
pub struct RerunArgs {
    /// Save a rerun recording of the run to this .rrd file (open it with `rerun FILE.rrd`).
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// Start the rerun viewer and stream to it (a warning if `rerun` is not on PATH).
    #[arg(long)]
    pub rerun_spawn: bool,
    /// Stream to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    pub rerun_connect: Option<String>,
    /// Log the world's transforms every K-th physics step.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub rerun_every: u32,
}

impl Default for RerunArgs {
    /// Recording off, as with no rerun flags.
    fn default() -> Self {
        Self {
            rerun: None,
            rerun_spawn: false,
            rerun_connect: None,
            rerun_every: 1,
        }
    }
}

impl RerunArgs {
    /// The recorder these options ask for (`None` when recording is off); warnings (no
    /// viewer on PATH, no viewer at the URL) are printed and the run goes on.
    pub fn open(
        &self,
        application: &'static str,
    ) -> anyhow::Result<Option<stackplay::recording::Recorder>> {
        let options = stackplay::recording::RecorderOptions {
            file: self.rerun.clone(),
            spawn: self.rerun_spawn,
            connect: self.rerun_connect.clone(),
            every: self.rerun_every,
            application,
        };
        let opened = stackplay::recording::Recorder::open(&options)?;
        for w in &opened.warnings {
            eprintln!("warning: {w}");
        }
        Ok(opened.recorder)
    }
}

/// Flushes a recording and, for a file, puts it in place.
pub fn finish_recording(recorder: Option<stackplay::recording::Recorder>) -> anyhow::Result<()> {
    if let Some(r) = recorder {
        for w in r.finish()? {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

/// A command-line count in `lo..=hi` (a number outside it is refused by clap, naming the
/// flag, before any work).
pub fn count<T: TryFrom<u64>>(lo: u64, hi: u64) -> clap::builder::RangedU64ValueParser<T> {
    clap::builder::RangedU64ValueParser::new().range(lo..=hi)
}

/// Refuses, before any work, an `--out` folder stackplay may not write
/// ([`stackplay::fsutil::check_out_dir`]).
pub fn check_out(out: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    Ok(stackplay::fsutil::check_out_dir(out, inputs)?)
}

/// A run that stopped before it finished because the user asked: reported as its message
/// with the shell's exit code for the signal (130 after Ctrl-C, 143 after SIGTERM), so a
/// script can tell it from a finished run.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Interrupted {
    /// What was kept and how to go on.
    pub message: String,
}

impl Interrupted {
    /// The error for a run stopped by a signal, saying `message`.
    pub fn error(message: impl Into<String>) -> anyhow::Error {
        anyhow::Error::new(Self {
            message: message.into(),
        })
    }

    /// The exit code: 128 + the signal that stopped the run (130 when none is known).
    pub fn code() -> u8 {
        128 + stackplay::observe::StopSignal::received().unwrap_or(2)
    }
}

/// The error and its causes on one line, each cause once ([`stackplay::error::message`]).
pub fn message(e: &anyhow::Error) -> String {
    stackplay::error::message(e.as_ref())
}
