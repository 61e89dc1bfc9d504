//! The window's long work: training, evaluation, novelty runs and curricula, each on a
//! worker thread that calls the same library function as its CLI command and reports
//! through the same observer. The frame thread only starts jobs, reads their feeds and asks
//! them to pause or stop. One job runs at a time; starting another while one runs is
//! refused with a message.

pub mod curriculum;
pub mod eval;
pub mod novelty;
pub mod train;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use bevy::prelude::*;

use crate::observe::StopSignal;
use crate::recording::Recorder;

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JobKind {
    Train,
    Evaluate,
    Novelty,
    Curriculum,
}

impl JobKind {
    /// The word panels use.
    pub fn noun(self) -> &'static str {
        match self {
            Self::Train => "training",
            Self::Evaluate => "evaluation",
            Self::Novelty => "novelty run",
            Self::Curriculum => "curriculum",
        }
    }
}

/// How a job stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Running,
    /// Done; its files are written.
    Finished,
    /// Stopped on request: training left a checkpoint, other jobs wrote nothing.
    Stopped,
    /// Ended with an error; nothing partial was written.
    Failed,
}

/// How a worker ended, with a line for the person.
#[derive(Debug, Clone)]
pub struct JobEnd {
    pub status: JobStatus,
    pub message: String,
}

impl JobEnd {
    fn finished(message: String) -> Self {
        Self {
            status: JobStatus::Finished,
            message,
        }
    }

    fn stopped(message: String) -> Self {
        Self {
            status: JobStatus::Stopped,
            message,
        }
    }

    fn failed(message: String) -> Self {
        Self {
            status: JobStatus::Failed,
            message,
        }
    }
}

/// One job of the session, for the panels and the stats file.
#[derive(Debug, Clone, serde::Serialize)]
pub struct JobRecord {
    pub kind: JobKind,
    pub status: JobStatus,
    /// Wall seconds from start to end.
    pub seconds: f64,
    pub message: String,
}

/// What a worker and the frame thread share: the stop request and the pause.
#[derive(Debug, Clone, Default)]
pub struct Control {
    pub stop: StopSignal,
    pub pause: Arc<AtomicBool>,
}

impl Control {
    /// Blocks the worker while the job is paused (and not stopped).
    pub fn wait_while_paused(&self) {
        while self.pause.load(Ordering::Relaxed) && !self.stop.is_raised() {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

struct Running {
    kind: JobKind,
    started: Instant,
    control: Control,
    handle: JoinHandle<JobEnd>,
    /// Whether it records to the session's recording (it was on when the job started).
    records: bool,
}

/// Threads a job may use: all cores but one, which stays with the window.
pub fn worker_threads() -> usize {
    std::thread::available_parallelism()
        .map_or(1, |n| n.get().saturating_sub(1))
        .max(1)
}

/// Puts the calling thread in the idle scheduling class (Linux's SCHED_IDLE) and on the
/// cores a job may use (all allowed cores but the first): it runs only when the window's
/// threads leave its core free, so frames come first and a job takes the time they leave.
/// Kept off one core, it does not chase the window's threads from core to core: an idle-class
/// thread free to move cost the frames more than one held to a core. Where either is
/// refused, the job runs as it is.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sched_setscheduler reads the one sched_param passed; pid 0 is this thread.
        unsafe {
            let param = libc::sched_param { sched_priority: 0 };
            libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
        }
        keep_off_first_core();
    }
}

/// Restricts the calling thread to the cores it may use except the lowest one (nothing
/// changes where only one is allowed).
#[cfg(target_os = "linux")]
fn keep_off_first_core() {
    if let Some(cores) = allowed_cores()
        && cores.len() >= 2
    {
        restrict_to(&cores[1..]);
    }
}

/// The cores the calling thread may run on, lowest first (None where the system does not
/// say).
#[cfg(target_os = "linux")]
fn allowed_cores() -> Option<Vec<usize>> {
    let size = std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: cpu_set_t is plain data (all zeros is the empty set); sched_getaffinity writes
    // exactly `size` bytes of it for this thread (pid 0), and CPU_ISSET indexes within its
    // fixed size of `8 * size` cores.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, size, &mut set) != 0 {
            return None;
        }
        Some(
            (0..8 * size)
                .filter(|&c| libc::CPU_ISSET(c, &set))
                .collect(),
        )
    }
}

/// Lets the calling thread run on `cores` only (where the system allows it).
#[cfg(target_os = "linux")]
fn restrict_to(cores: &[usize]) {
    let size = std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: as in `allowed_cores`; the cores come from there, so each is below `8 * size`,
    // and sched_setaffinity reads exactly `size` bytes of the set.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cores {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, size, &set);
    }
}

/// A feed: what a worker reports and the panels draw.
pub type Feed<T> = Arc<Mutex<T>>;

/// Reads a feed; a worker that panicked while holding it leaves its data readable.
pub fn read<T>(feed: &Mutex<T>) -> MutexGuard<'_, T> {
    feed.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The session's jobs: the one running, the ended ones, and each kind's feed.
#[derive(Resource, Default)]
pub struct Jobs {
    running: Option<Running>,
    pub history: Vec<JobRecord>,
    pub train: Feed<train::TrainFeed>,
    pub eval: Feed<eval::EvalFeed>,
    pub novelty: Feed<novelty::NoveltyFeed>,
    pub curriculum: Feed<curriculum::CurriculumFeed>,
    /// Training runs at real speed while set, so its attempts can be followed.
    pub watch: Arc<AtomicBool>,
    /// The recording jobs go to, while the recording toggle is on.
    pub recorder: Option<(Recorder, String)>,
}

impl Jobs {
    /// The running job's kind, if one runs.
    pub fn running(&self) -> Option<JobKind> {
        self.running.as_ref().map(|r| r.kind)
    }

    /// The running job's seconds so far.
    pub fn running_seconds(&self) -> Option<f64> {
        self.running
            .as_ref()
            .map(|r| r.started.elapsed().as_secs_f64())
    }

    /// Whether the running job is paused.
    pub fn paused(&self) -> bool {
        self.running
            .as_ref()
            .is_some_and(|r| r.control.pause.load(Ordering::Relaxed))
    }

    /// Starts `work` on a worker thread, or says why not (another job runs).
    fn start(
        &mut self,
        kind: JobKind,
        work: impl FnOnce(&Control) -> JobEnd + Send + 'static,
    ) -> Result<(), String> {
        if let Some(r) = &self.running {
            return Err(format!(
                "a {} is running: wait for it or stop it before starting a {}",
                r.kind.noun(),
                kind.noun()
            ));
        }
        let control = Control::default();
        let worker = control.clone();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(worker_threads())
            .thread_name(move |i| format!("stackplay {} {i}", kind.noun()))
            .spawn_handler(|t| {
                std::thread::Builder::new()
                    .name(t.name().unwrap_or("stackplay job").to_owned())
                    .spawn(move || {
                        lower_priority();
                        t.run();
                    })?;
                Ok(())
            })
            .build()
            .map_err(|e| format!("cannot start the job's threads: {e}"))?;
        let handle = std::thread::Builder::new()
            .name(format!("stackplay {}", kind.noun()))
            .spawn(move || {
                lower_priority();
                pool.install(|| work(&worker))
            })
            .map_err(|e| format!("cannot start a worker thread: {e}"))?;
        self.running = Some(Running {
            kind,
            started: Instant::now(),
            control,
            handle,
            records: self.recorder.is_some(),
        });
        Ok(())
    }

    /// Asks the running job to stop at its next safe point.
    pub fn stop(&self) {
        if let Some(r) = &self.running {
            r.control.stop.raise();
        }
    }

    /// Pauses or continues the running job.
    pub fn pause(&self, on: bool) {
        if let Some(r) = &self.running {
            r.control.pause.store(on, Ordering::Relaxed);
        }
    }

    /// Takes the running job's end once its worker is done.
    fn poll(&mut self) -> Option<JobRecord> {
        if !self.running.as_ref()?.handle.is_finished() {
            return None;
        }
        let r = self.running.take()?;
        let seconds = r.started.elapsed().as_secs_f64();
        let end = r.handle.join().unwrap_or_else(|panic| {
            let what = crate::gui::panic_text(panic.as_ref());
            JobEnd::failed(format!("the {} failed: {what}", r.kind.noun()))
        });
        let record = JobRecord {
            kind: r.kind,
            status: end.status,
            seconds,
            message: end.message,
        };
        self.history.push(record.clone());
        Some(record)
    }

    /// Every job of the session, the running one included (for the stats file).
    pub fn records(&self) -> Vec<JobRecord> {
        let mut all = self.history.clone();
        if let Some(r) = &self.running {
            all.push(JobRecord {
                kind: r.kind,
                status: JobStatus::Running,
                seconds: r.started.elapsed().as_secs_f64(),
                message: String::new(),
            });
        }
        all
    }

    /// Whether a running job records to the session's recording.
    pub fn job_is_recording(&self) -> bool {
        self.running.as_ref().is_some_and(|r| r.records) && self.recorder.is_some()
    }

    /// Writes the recording and turns it off (refused while a job still records to it);
    /// the file's path, or `None` when nothing was being recorded.
    pub fn finish_recording(&mut self) -> Result<Option<String>, String> {
        if self.job_is_recording() {
            return Err(RECORDING_BUSY.to_owned());
        }
        let Some((r, path)) = self.recorder.take() else {
            return Ok(None);
        };
        let warnings = r
            .finish()
            .map_err(|e| format!("recording not written: {e}"))?;
        for w in warnings {
            eprintln!("warning: {w}");
        }
        Ok(Some(path))
    }

    /// The recorder jobs started now report to.
    fn recorder(&self) -> Option<Recorder> {
        self.recorder.as_ref().map(|(r, _)| r.clone())
    }
}

/// Why the recording cannot be written yet.
pub const RECORDING_BUSY: &str = "a job is recording: stop it or wait for it first";

/// Takes each job's end as it comes and tells the person.
/// A recorded job's end gives the recording back to the window's world.
pub fn poll_jobs(
    mut jobs: ResMut<Jobs>,
    mut session: ResMut<crate::gui::session::Session>,
    live: Res<crate::recording::capture::LiveCapture>,
    mut commands: Commands,
) {
    let Some(r) = jobs.poll() else {
        return;
    };
    session.hint = Some(r.message);
    if let Some((recorder, _)) = &jobs.recorder
        && !live.is_on()
    {
        let recorder = recorder.clone();
        commands.queue(move |world: &mut World| recorder.record_live(world));
    }
}

/// Stops the running job and waits for it as the window closes, so a stopped training
/// leaves its checkpoint and nothing is left half-written.
pub fn stop_on_exit(jobs: &mut Jobs) {
    jobs.stop();
    jobs.pause(false);
    if let Some(r) = jobs.running.take() {
        let seconds = r.started.elapsed().as_secs_f64();
        let status = r.handle.join().map_or(JobStatus::Failed, |e| e.status);
        jobs.history.push(JobRecord {
            kind: r.kind,
            status,
            seconds,
            message: "stopped as the window closed".to_owned(),
        });
    }
    if let Err(e) = jobs.finish_recording() {
        eprintln!("warning: {e}");
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn a_job_thread_leaves_the_first_core_to_the_window() {
        let allowed = || allowed_cores().expect("the thread's cores");
        let before = allowed();
        let after = std::thread::spawn(move || {
            keep_off_first_core();
            allowed()
        })
        .join()
        .expect("thread");
        if before.len() >= 2 {
            assert_eq!(after, before[1..].to_vec());
        } else {
            assert_eq!(after, before, "one core: nothing to leave");
        }
        assert_eq!(allowed(), before, "only the job's thread moves");
    }
}
