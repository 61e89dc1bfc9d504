//! rerun recordings of runs: the world over simulated time, every attempt, training curves,
//! evaluation figures and novelty embeddings, with a blueprint so a recording opens as a
//! useful layout. Off unless asked for; one [`Recorder`] per command.
//!
//! Entity tree and timelines: see the README's "Recordings" section.

pub mod blueprint;
pub mod capture;
mod columns;
mod rerun;
pub mod sequencer;
mod shapes;
mod warn;
mod world;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use rerun::RecordingStream;
use warn::logged;

use crate::analysis::pca;
use crate::dataset::Dataset;
use crate::novelty::experiment::{ExperimentResult, RepReport};
use crate::observe::{Observer, Report, StageReport};
use crate::sim::episodes::{EnvHook, EnvHooks, EnvKey};

/// Where the environments of a run came from, which decides where their figures go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Context {
    /// `run`: scripted play.
    Run,
    /// `eval`: a trained policy on each object (`eval/<object>/...`).
    Eval,
    /// Training: one attempt per training step (`train_step` timeline).
    Train,
}

/// What to record to; everything off by default.
#[derive(Debug, Clone, Default)]
pub struct RecorderOptions {
    /// Save to this .rrd file (written whole when the run ends).
    pub file: Option<PathBuf>,
    /// Start the rerun viewer and stream to it.
    pub spawn: bool,
    /// Stream to a running viewer at this URL.
    pub connect: Option<String>,
    /// Log the world's transforms every K-th physics step (1 = every step).
    pub every: u32,
    /// The application id the viewer shows.
    pub application: &'static str,
}

/// Errors of recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file at `--rerun` that is not a recording stackplay could have written.
    #[error("--rerun: {0}")]
    Out(#[from] crate::fsutil::OutError),
    #[error("--rerun {}: the directory {} does not exist", path.display(), dir.display())]
    NoDirectory { path: PathBuf, dir: PathBuf },
    #[error("--rerun {}: cannot write there", path.display())]
    Unwritable {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("--rerun-every must be at least 1")]
    Every,
    #[error("--rerun-connect {url}: not a rerun URL (for example {example}): {reason}")]
    BadUrl {
        url: String,
        example: &'static str,
        reason: String,
    },
    #[error("rerun: {0}")]
    Stream(String),
    #[error("--rerun {}: cannot put the recording in place", path.display())]
    Finish {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// A recorder and the warnings opening it gave (a viewer that could not be reached).
pub struct Opened {
    /// `None` when recording is off, or no sink could be opened.
    pub recorder: Option<Recorder>,
    /// One line each; the run goes on.
    pub warnings: Vec<String>,
}

/// The file a recording goes to: written under a temporary name, renamed when finished.
#[derive(Debug)]
struct FileTarget {
    path: PathBuf,
    temp: PathBuf,
}

/// Running totals that keep the timelines going across the runs of one recording.
#[derive(Debug, Default, Clone, Copy)]
struct Totals {
    attempts: u64,
    sim_seconds: f64,
}

struct Inner {
    rec: RecordingStream,
    every: u32,
    file: Option<FileTarget>,
    totals: Mutex<Totals>,
    finished: std::sync::atomic::AtomicBool,
}

impl Drop for Inner {
    fn drop(&mut self) {
        // A recording that was not finished (the run failed) leaves nothing behind.
        if let Some(f) = &self.file
            && !self.finished.load(std::sync::atomic::Ordering::SeqCst)
        {
            self.rec.disconnect();
            let _ = std::fs::remove_file(&f.temp);
        }
    }
}

/// A rerun recording of one command; cheap to clone and shared by threads.
#[derive(Clone)]
pub struct Recorder {
    inner: Arc<Inner>,
}

/// The hooks that record a run's environments, or none when there is no recorder.
pub fn hooks(recorder: Option<&Recorder>, context: Context) -> EnvHooks {
    recorder.map_or_else(EnvHooks::none, |r| r.env_hooks(context))
}

/// An example of a viewer URL, for messages.
pub const EXAMPLE_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

fn check_file(path: &Path) -> Result<FileTarget, RecordingError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(RecordingError::NoDirectory {
            path: path.to_path_buf(),
            dir,
        });
    }
    let name = path.file_name().map_or_else(
        || "recording.rrd".into(),
        |n| n.to_string_lossy().into_owned(),
    );
    // an existing file is replaced only when it is a recording (rerun's RRF header)
    crate::fsutil::check_out_file(path, b"RRF", &[])?;
    let temp = dir.join(format!(".{name}.{}", crate::fsutil::unique_suffix()));
    // Probe that the directory takes a file, before any work starts.
    std::fs::File::create(&temp)
        .and_then(|_| std::fs::remove_file(&temp))
        .map_err(|source| RecordingError::Unwritable {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(FileTarget {
        path: path.to_path_buf(),
        temp,
    })
}

/// Whether something listens at the URL's host and port (a quick probe, so that a missing
/// viewer is a warning at the start rather than silence).
fn probe(url: &str) -> Option<String> {
    use std::net::ToSocketAddrs;
    let rest = url.split("://").nth(1)?;
    let host_port = rest.split('/').next()?;
    let addr = host_port.to_socket_addrs().ok()?.next()?;
    match std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_millis(500)) {
        Ok(_) => None,
        Err(e) => Some(format!(
            "no rerun viewer at {url} ({e}); the run goes on and rerun keeps trying to connect"
        )),
    }
}

fn sinks(
    options: &RecorderOptions,
    file: Option<&FileTarget>,
    warnings: &mut Vec<String>,
) -> Result<Vec<Box<dyn rerun::sink::LogSink>>, RecordingError> {
    let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
    if let Some(f) = file {
        let sink = rerun::sink::FileSink::new(&f.temp)
            .map_err(|e| RecordingError::Stream(e.to_string()))?;
        sinks.push(Box::new(sink));
    }
    let mut urls = Vec::new();
    if options.spawn {
        let spawn = rerun::SpawnOptions::default();
        match rerun::spawn(&spawn) {
            Ok(_) => urls.push(format!(
                "rerun+http://{}/proxy",
                spawn.connect_addr()
            )),
            Err(e) => warnings.push(format!(
                "--rerun-spawn: cannot start the rerun viewer ({}); install it with `pip install rerun-sdk==0.36.3`; the run goes on",
                e.to_string().lines().next().unwrap_or("not found")
            )),
        }
    }
    if let Some(url) = &options.connect {
        if let Some(w) = probe(url) {
            warnings.push(w);
        }
        urls.push(url.clone());
    }
    for url in urls {
        let uri: rerun::external::re_uri::ProxyUri =
            url.parse()
                .map_err(|e: rerun::external::re_uri::Error| RecordingError::BadUrl {
                    url: url.clone(),
                    example: EXAMPLE_URL,
                    reason: e.to_string(),
                })?;
        sinks.push(Box::new(TolerantGrpc {
            inner: rerun::sink::GrpcSink::new(uri),
            url,
            queued: std::sync::atomic::AtomicUsize::new(0),
        }));
    }
    Ok(sinks)
}

/// How long a viewer may take to accept the connection before its messages are dropped.
const CONNECT_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

/// Messages held for a viewer that has not connected yet (rerun's queue holds 100, then blocks).
const CONNECT_BACKLOG: usize = 64;

/// The longest a flush waits for a viewer.
const VIEWER_FLUSH: std::time::Duration = std::time::Duration::from_secs(5);

/// A gRPC sink that holds only a bounded backlog while its viewer is connecting and stops
/// sending once the viewer is gone (or never came), so that a long run neither fills
/// rerun's queue nor hangs at the end waiting for a viewer.
struct TolerantGrpc {
    inner: rerun::sink::GrpcSink,
    url: String,
    queued: std::sync::atomic::AtomicUsize,
}

impl TolerantGrpc {
    fn usable(&self) -> bool {
        use rerun::sink::GrpcSinkConnectionState as State;
        use std::sync::atomic::Ordering;
        match self.inner.status() {
            State::Connected => true,
            State::Connecting { started } => {
                started.elapsed() < CONNECT_GRACE
                    && self.queued.fetch_add(1, Ordering::SeqCst) < CONNECT_BACKLOG
            }
            State::Disconnected(_) => false,
        }
    }
}

impl rerun::sink::LogSink for TolerantGrpc {
    fn send(&self, msg: rerun::log::LogMsg) {
        if self.usable() {
            self.inner.send(msg);
        }
    }

    fn flush_blocking(
        &self,
        timeout: std::time::Duration,
    ) -> Result<(), rerun::sink::SinkFlushError> {
        use rerun::sink::GrpcSinkConnectionState as State;
        if matches!(self.inner.status(), State::Connected) {
            self.inner.flush_blocking(timeout.min(VIEWER_FLUSH))
        } else {
            Err(rerun::sink::SinkFlushError::failed(format!(
                "the viewer at {} is not connected; what it missed is not in it",
                self.url
            )))
        }
    }
}

impl Recorder {
    /// Opens the recording `options` ask for, checking a file's directory before any work starts.
    pub fn open(options: &RecorderOptions) -> Result<Opened, RecordingError> {
        let mut warnings = Vec::new();
        if options.every == 0 {
            return Err(RecordingError::Every);
        }
        let file = options.file.as_deref().map(check_file).transpose()?;
        let sinks = sinks(options, file.as_ref(), &mut warnings)?;
        if sinks.is_empty() {
            return Ok(Opened {
                recorder: None,
                warnings,
            });
        }
        let rec = rerun::RecordingStreamBuilder::new(options.application)
            .set_sinks(sinks)
            .map_err(|e| RecordingError::Stream(e.to_string()))?;
        blueprint::default_blueprint()
            .send(&rec, rerun::blueprint::BlueprintActivation::default())
            .map_err(|e| RecordingError::Stream(e.to_string()))?;
        Ok(Opened {
            recorder: Some(Recorder {
                inner: Arc::new(Inner {
                    rec,
                    every: options.every,
                    file,
                    totals: Mutex::new(Totals::default()),
                    finished: false.into(),
                }),
            }),
            warnings,
        })
    }

    /// The stream, for logging what the library does not.
    pub fn stream(&self) -> &RecordingStream {
        &self.inner.rec
    }

    /// Hooks that record every environment of one run (its world, attempts and episodes).
    pub fn env_hooks(&self, context: Context) -> EnvHooks {
        EnvHooks::none().with(Arc::new(world::WorldHook::new(self.clone(), context)))
    }

    /// Starts recording a running App's world (one given [`capture::allow_live`]) as a run of
    /// its own, until [`capture::stop_live`]: the window's *Record* toggle.
    pub fn record_live(&self, world: &mut bevy::ecs::world::World) {
        let hook = world::WorldHook::new(self.clone(), Context::Run);
        capture::start_live(world, hook.batches(), 0, hook.every());
    }

    /// An observer that records a training run's curves (`training/...`), rewards divided
    /// by `reward_scale` back to world units.
    pub fn training(&self, reward_scale: f32) -> TrainingRecorder {
        TrainingRecorder {
            recorder: self.clone(),
            reward_scale,
        }
    }

    /// Logs a dataset's CCA table (`novelty/cca`) and the class annotations of its objects.
    pub fn log_dataset(&self, ds: &Dataset) {
        let rec = &self.inner.rec;
        let names: Vec<String> = ds.objects.iter().map(|o| o.name.clone()).collect();
        logged(rec.log_static("novelty", &shapes::annotations(&names)));
        let rows = ds
            .objects
            .iter()
            .map(|o| o.records.len())
            .min()
            .unwrap_or(0);
        if let Ok(t) = crate::analysis::cca::cca_table(ds, rows, 1) {
            let n = t.objects.len();
            let values: Vec<f32> = t.first.iter().flatten().map(|v| *v as f32).collect();
            logged(rec.log_static(
                "novelty/cca",
                &shapes::tensor(vec![n as u64, n as u64], values, ["object", "object"]),
            ));
        }
    }

    /// Logs an experiment's summed dev-test confusion matrix (`novelty/<experiment>/confusion`).
    pub fn log_experiment(&self, r: &ExperimentResult) {
        let n = r.confusion.classes.len();
        let values: Vec<f32> = r
            .confusion
            .counts
            .iter()
            .flatten()
            .map(|&c| c as f32)
            .collect();
        logged(self.inner.rec.log_static(
            format!("novelty/{}/confusion", r.name),
            &shapes::tensor(vec![n as u64, n as u64], values, ["true", "predicted"]),
        ));
    }

    /// Flushes the recording and puts a file in place; returns warnings (a viewer that
    /// could not take everything).
    pub fn finish(self) -> Result<Vec<String>, RecordingError> {
        let inner = &self.inner;
        let mut warnings = Vec::new();
        if let Err(e) = inner
            .rec
            .flush_with_timeout(std::time::Duration::from_secs(120))
        {
            warnings.push(format!("rerun: not everything was sent: {e}"));
        }
        if let Some(f) = &inner.file {
            inner.rec.disconnect();
            std::fs::rename(&f.temp, &f.path).map_err(|source| RecordingError::Finish {
                path: f.path.clone(),
                source,
            })?;
            inner
                .finished
                .store(true, std::sync::atomic::Ordering::SeqCst);
        }
        Ok(warnings)
    }

    /// A curriculum stage on the `stage` timeline: the embeddings of every object met so
    /// far (start classes large) and the verdict.
    fn log_stage(&self, r: &StageReport<'_>) {
        let rec = &self.inner.rec;
        let base = format!("curriculum/{}/rep{}", r.order, r.rep);
        let flat: Vec<f32> = r
            .embeddings
            .iter()
            .flat_map(|e| e.values.iter().copied())
            .collect();
        let dim = r.embeddings.first().map_or(0, |e| e.values.len());
        let xyz = pca::project(&flat, dim, 3);
        rec.reset_time();
        rec.set_time_sequence("stage", r.stage as i64);
        logged(rec.log(
            format!("{base}/embeddings"),
            &shapes::points_of(&r.embeddings, r.objects, r.start, &xyz),
        ));
        if let Some(text) = &r.verdict {
            logged(rec.log(
                format!("{base}/verdicts"),
                &rerun::TextLog::new(text.as_str()),
            ));
        }
    }

    fn log_rep(&self, r: &RepReport<'_>) {
        let rec = &self.inner.rec;
        let base = format!("novelty/{}/rep{}", r.experiment, r.rep);
        let dim = r.embeddings.first().map_or(0, |e| e.values.len());
        let flat: Vec<f32> = r
            .embeddings
            .iter()
            .flat_map(|e| e.values.iter().copied())
            .collect();
        let xyz = pca::project(&flat, dim, 3);
        let points = shapes::embedding_points(r, &xyz);
        logged(rec.log_static(format!("{base}/embeddings"), &points));
        logged(rec.log_static(
            format!("{base}/embeddings_raw"),
            &shapes::tensor(
                vec![r.embeddings.len() as u64, dim as u64],
                flat,
                ["episode", "feature"],
            ),
        ));
        let n = r.classes.len();
        let confusion: Vec<f32> = r.confusion.iter().flatten().map(|&c| c as f32).collect();
        logged(rec.log_static(
            format!("{base}/confusion"),
            &shapes::tensor(vec![n as u64, n as u64], confusion, ["true", "predicted"]),
        ));
        for v in &r.verdicts {
            let text = format!(
                "rep {}: {} judged {} (most like {}, D {:.3}); dev-test accuracy {:.3}",
                r.rep,
                v.object,
                if v.novel { "NOVEL" } else { "known" },
                v.most_similar,
                v.dissimilarity,
                r.dev_accuracy
            );
            let level = if v.novel {
                rerun::TextLogLevel::WARN
            } else {
                rerun::TextLogLevel::INFO
            };
            rec.reset_time();
            rec.set_time_sequence("repetition", r.rep as i64);
            logged(rec.log(
                format!("novelty/{}/verdicts", r.experiment),
                &rerun::TextLog::new(text).with_level(level),
            ));
        }
    }
}

impl Observer for Recorder {
    fn report(&self, report: &Report<'_>) {
        match report {
            Report::NoveltyRep(r) => self.log_rep(r),
            Report::CurriculumStage(r) => self.log_stage(r),
            Report::CnnEpoch {
                experiment,
                rep,
                epoch,
                loss,
                ..
            } => {
                let rec = &self.inner.rec;
                rec.reset_time();
                rec.set_time_sequence("epoch", *epoch as i64);
                logged(rec.log(
                    format!("novelty/{experiment}/rep{rep}/loss"),
                    &rerun::Scalars::single(f64::from(*loss)),
                ));
            }
            _ => {}
        }
    }
}

/// Records a training run's curves: `training/reward`, `training/mean_reward`,
/// `training/critic_loss`, `training/actor_loss` on the `train_step` timeline.
pub struct TrainingRecorder {
    recorder: Recorder,
    reward_scale: f32,
}

impl Observer for TrainingRecorder {
    fn report(&self, report: &Report<'_>) {
        let Report::TrainStep { info, .. } = report else {
            return;
        };
        let rec = &self.recorder.inner.rec;
        let scale = f64::from(self.reward_scale);
        rec.reset_time();
        rec.set_time_sequence("train_step", info.step as i64);
        let scalar = |path: &str, v: f64| {
            logged(rec.log(path, &rerun::Scalars::single(v)));
        };
        scalar("training/reward", f64::from(info.reward) / scale);
        scalar(
            "training/mean_reward",
            f64::from(info.running_mean_reward) / scale,
        );
        if let Some(u) = &info.update {
            scalar("training/critic_loss", f64::from(u.critic_loss));
            if let Some(a) = u.actor_loss {
                scalar("training/actor_loss", f64::from(a));
            }
        }
    }
}

impl EnvHook for world::WorldHook {
    fn attach(&self, app: &mut bevy::app::App, env: &EnvKey) {
        capture::attach(app, self.batches(), env.order, self.every());
    }
}
