//! One observer for long work: training steps, attempts, CNN epochs and novelty repetitions
//! are reported through [`Observer`], which can also ask the work to stop. The CLI's progress
//! bars and Ctrl-C, the window's plots and Stop button, and the rerun recorder are observers
//! of the same jobs.

use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::dataset::record::EpisodeRecord;

pub mod reports;
pub use reports::{RepReport, StageReport, StepInfo};

/// What long work reports, as it happens.
#[derive(Debug, Clone, Copy)]
pub enum Report<'a> {
    /// An attempt was made and recorded (run, eval, a person's click).
    Attempt {
        /// The theme's object name.
        object: &'a str,
        /// Its record row.
        record: &'a EpisodeRecord,
        /// Whether the episode ended with it.
        done: bool,
    },
    /// One training timestep (reward, running mean, losses when an update ran).
    TrainStep {
        /// The step.
        info: &'a StepInfo,
        /// Steps the training runs to.
        total: u64,
    },
    /// A CNN training epoch ended.
    CnnEpoch {
        /// Experiment name.
        experiment: &'a str,
        /// Repetition index.
        rep: usize,
        /// 0-based epoch.
        epoch: usize,
        /// Epochs in all.
        epochs: usize,
        /// Mean training loss of the epoch.
        loss: f32,
        /// Epochs of the budget this report accounts for: 1, or the rest of `epochs` when
        /// the training ends early after this epoch (`until_loss`), so progress adds up.
        units: usize,
    },
    /// A novelty repetition finished: its verdicts and embeddings.
    NoveltyRep(&'a RepReport<'a>),
    /// A curriculum's stage finished (or its start classes were learnt).
    CurriculumStage(&'a StageReport<'a>),
    /// A stage of a longer job began (`stackplay paper`): its name and its units of work
    /// (training steps, attempts or classifier epochs, reported as they are done).
    Stage {
        /// What the stage does.
        name: &'a str,
        /// Units of work it reports.
        units: u64,
    },
    /// A unit of a sweep's stage finished (`stackplay sweep local`).
    UnitDone {
        /// The stage's name.
        stage: &'a str,
    },
}

/// Receives reports of long work and may ask it to stop.
///
/// Reports may come from several threads at once.
pub trait Observer: Sync {
    /// Takes one report.
    fn report(&self, report: &Report<'_>);

    /// Whether the work should stop at its next safe point (training leaves a checkpoint;
    /// other work ends with a "stopped" error and writes nothing).
    fn should_stop(&self) -> bool {
        false
    }
}

/// Observes nothing and never stops.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Observer for Silent {
    fn report(&self, _: &Report<'_>) {}
}

/// Several observers as one: every report goes to each; stops when any asks.
#[derive(Default)]
pub struct Observers<'a>(pub Vec<&'a dyn Observer>);

impl Observer for Observers<'_> {
    fn report(&self, report: &Report<'_>) {
        for o in &self.0 {
            o.report(report);
        }
    }

    fn should_stop(&self) -> bool {
        self.0.iter().any(|o| o.should_stop())
    }
}

/// A stop request shared between whoever asks (Ctrl-C, a Stop button, a test) and the work.
#[derive(Debug, Clone, Default)]
pub struct StopSignal(Arc<AtomicBool>);

impl StopSignal {
    /// A signal nobody has raised.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the work to stop.
    pub fn raise(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was asked for.
    pub fn is_raised(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// The process's stop signal: raised when the user presses Ctrl-C (SIGINT) or the
    /// process is asked to end (SIGTERM, on Linux: as `kill` and Slurm do), so that the
    /// work stops where it can leave a resumable state. The handlers are installed once per
    /// process; later calls share the same signal.
    pub fn ctrl_c() -> Result<Self, ObserveError> {
        PROCESS_SIGNAL
            .get_or_init(|| {
                let s = StopSignal::new();
                let raised = s.clone();
                ctrlc::set_handler(move || {
                    RECEIVED.store(SIGINT, Ordering::SeqCst);
                    raised.raise();
                })
                .map_err(|e| e.to_string())?;
                catch_sigterm()?;
                Ok(s)
            })
            .clone()
            .map_err(ObserveError::CtrlC)
    }

    /// The signal that raised the process's stop signal, if one did: 2 (SIGINT) or 15
    /// (SIGTERM). The binary exits with 128 + it, as shells expect.
    pub fn received() -> Option<u8> {
        match RECEIVED.load(Ordering::SeqCst) {
            0 => None,
            n => Some(n),
        }
    }
}

const SIGINT: u8 = 2;

/// The process's stop signal, once [`StopSignal::ctrl_c`] made it.
static PROCESS_SIGNAL: OnceLock<Result<StopSignal, String>> = OnceLock::new();

/// The signal that raised [`PROCESS_SIGNAL`] (0 while none has).
static RECEIVED: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Raises the process's stop signal on SIGTERM.
#[cfg(target_os = "linux")]
fn catch_sigterm() -> Result<(), String> {
    extern "C" fn on_term(_: libc::c_int) {
        // async-signal-safe: two atomic stores, no allocation, no lock
        RECEIVED.store(libc::SIGTERM as u8, Ordering::SeqCst);
        if let Some(Ok(s)) = PROCESS_SIGNAL.get() {
            s.raise();
        }
    }
    let handler = on_term as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: installs a handler that only performs atomic stores (async-signal-safe).
    let previous = unsafe { libc::signal(libc::SIGTERM, handler) };
    if previous == libc::SIG_ERR {
        return Err(std::io::Error::last_os_error().to_string());
    }
    Ok(())
}

#[cfg(not(target_os = "linux"))]
fn catch_sigterm() -> Result<(), String> {
    Ok(())
}

impl Observer for StopSignal {
    fn report(&self, _: &Report<'_>) {}

    fn should_stop(&self) -> bool {
        self.is_raised()
    }
}

/// Errors of setting up observers.
#[derive(Debug, thiserror::Error)]
pub enum ObserveError {
    #[error("cannot catch Ctrl-C: {0}")]
    CtrlC(String),
}
