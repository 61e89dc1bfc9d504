//! A training job: `stackplay train` on a worker thread. Its feed holds the curves the
//! training panel plots and the pose of the training world's theme, which the 3D view shows.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use bevy::prelude::*;

use super::{Control, Feed, JobEnd, JobKind, Jobs};
use crate::agents::stacking::{
    REWARD_SCALE, TrainJob, TrainOutcome, TrainPlan, TrainStart, train_preset,
};
use crate::command::TrainCommand;
use crate::objects::ObjectDef;
use crate::observe::{Observer, Observers, Report};
use crate::recording::Context;
use crate::scene::Scene;
use crate::sim::episodes::{EnvHook, EnvKey};
use crate::sim::{CycleSet, SimClock, SimStep, Theme};

/// What the training panel draws.
#[derive(Debug, Default)]
pub struct TrainFeed {
    /// What is being trained (`preset, algorithm, seed -> out`).
    pub title: String,
    pub steps_done: u64,
    pub total: u64,
    /// Steps done when this run started (a resumed run starts past 0).
    pub first_step: u64,
    pub started: Option<Instant>,
    /// Reward of each finished episode (world units), with the timestep it ended at.
    pub episodes: Vec<[f64; 2]>,
    /// Critic and actor losses by timestep.
    pub critic_loss: Vec<[f64; 2]>,
    pub actor_loss: Vec<[f64; 2]>,
    /// Gradient updates so far.
    pub updates: u64,
    /// The training world's theme and where it is now.
    pub live: Option<(ObjectDef, Transform)>,
    /// The policy directory written.
    pub out: PathBuf,
}

impl TrainFeed {
    /// Gradient updates per wall second of this run.
    pub fn updates_per_second(&self) -> f64 {
        let s = self.started.map_or(0.0, |t| t.elapsed().as_secs_f64());
        if s > 0.0 {
            self.updates as f64 / s
        } else {
            0.0
        }
    }

    /// Wall seconds left at this run's pace.
    pub fn seconds_left(&self) -> Option<f64> {
        let s = self.started?.elapsed().as_secs_f64();
        let done = self.steps_done.saturating_sub(self.first_step);
        (done > 0).then(|| s / done as f64 * self.total.saturating_sub(self.steps_done) as f64)
    }
}

/// Steps not yet handed to the feed.
#[derive(Default)]
struct Pending {
    steps_done: u64,
    total: u64,
    episodes: Vec<[f64; 2]>,
    critic_loss: Vec<[f64; 2]>,
    actor_loss: Vec<[f64; 2]>,
    updates: u64,
    flushed: Option<Instant>,
}

/// How often the worker hands what it has to the panels: the feed's lock is taken about
/// 20 times a second, not at every step, so the frames seldom wait for a worker that the
/// scheduler has put behind them.
const FLUSH_EVERY: Duration = Duration::from_millis(50);

/// Takes each training step into the feed; holds the worker while paused.
struct TrainObserver {
    feed: Feed<TrainFeed>,
    pending: std::sync::Mutex<Pending>,
    control: Control,
}

impl TrainObserver {
    /// Hands the pending steps to the feed.
    fn flush(&self) {
        let mut p = super::read(&self.pending);
        let mut f = super::read(&self.feed);
        f.steps_done = p.steps_done.max(f.steps_done);
        f.total = p.total.max(f.total);
        f.episodes.append(&mut p.episodes);
        f.critic_loss.append(&mut p.critic_loss);
        f.actor_loss.append(&mut p.actor_loss);
        f.updates += std::mem::take(&mut p.updates);
        p.flushed = Some(Instant::now());
    }
}

impl Observer for TrainObserver {
    fn report(&self, report: &Report<'_>) {
        let Report::TrainStep { info, total } = report else {
            return;
        };
        let due = {
            let mut p = super::read(&self.pending);
            p.steps_done = info.step;
            p.total = *total;
            let x = info.step as f64;
            if let Some(r) = info.episode_return {
                p.episodes.push([x, f64::from(r / REWARD_SCALE)]);
            }
            if let Some(u) = &info.update {
                p.updates += 1;
                p.critic_loss.push([x, f64::from(u.critic_loss)]);
                if let Some(a) = u.actor_loss {
                    p.actor_loss.push([x, f64::from(a)]);
                }
            }
            info.step == *total || p.flushed.is_none_or(|t| t.elapsed() >= FLUSH_EVERY)
        };
        if due || self.control.pause.load(Ordering::Relaxed) {
            self.flush();
        }
        self.control.wait_while_paused();
    }

    fn should_stop(&self) -> bool {
        self.control.stop.is_raised()
    }
}

/// Joins the training world: hands its theme's pose to the feed (about 60 times a second),
/// and with `watch` on sleeps each physics step's simulated time, so training runs at real
/// speed. Neither changes what is learned.
struct LiveHook {
    feed: Feed<TrainFeed>,
    watch: Arc<AtomicBool>,
}

#[derive(Resource)]
struct Live {
    feed: Feed<TrainFeed>,
    watch: Arc<AtomicBool>,
    shown: Option<Instant>,
}

impl EnvHook for LiveHook {
    fn attach(&self, app: &mut App, _: &EnvKey) {
        app.insert_resource(Live {
            feed: self.feed.clone(),
            watch: self.watch.clone(),
            shown: None,
        })
        .add_systems(SimStep, copy_pose.in_set(CycleSet::Observe));
    }
}

fn copy_pose(
    mut live: ResMut<Live>,
    clock: Res<SimClock>,
    settings: Res<crate::sim::SimSettings>,
    cycle: Res<crate::sim::AttemptCycle>,
    theme: Query<&Transform, With<Theme>>,
) {
    let watch = live.watch.load(Ordering::Relaxed);
    let due = watch
        || live
            .shown
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(16));
    if due && let Some(Ok(pose)) = cycle.active_theme().map(|e| theme.get(e)) {
        let mut f = super::read(&live.feed);
        match &mut f.live {
            Some((_, p)) => *p = *pose,
            None => f.live = Some((settings.theme.clone(), *pose)),
        }
        drop(f);
        live.shown = Some(Instant::now());
    }
    if watch {
        std::thread::sleep(Duration::from_secs_f32(clock.dt));
    }
}

/// Starts training `cmd` on `scene` (continuing the checkpoint in `cmd.out` with `resume`,
/// else from `cmd.init_from`'s networks when given), as `stackplay train [--resume |
/// --init-from DIR]` does; the same preset and seed give the same weights.
pub fn start(
    jobs: &mut Jobs,
    scene: &Scene,
    cmd: &TrainCommand,
    resume: bool,
) -> Result<(), String> {
    let algo = cmd.algo;
    let plan = TrainPlan::new(scene, &cmd.preset, algo, cmd.steps).map_err(|e| e.to_string())?;
    let out = cmd.out.clone();
    let init_from = cmd.init_from.clone();
    let first_step = if resume {
        crate::agents::policy::read_meta(&out)
            .map_err(|e| format!("nothing to resume in {}: {e}", out.display()))?
            .steps
    } else {
        0
    };
    let feed = Arc::clone(&jobs.train);
    let recorder = jobs.recorder();
    let watch = Arc::clone(&jobs.watch);
    let scene = scene.clone();
    let seed = cmd.seed;
    let title = format!(
        "{} ({algo:?}, seed {seed}) -> {}",
        plan.preset,
        out.display()
    );
    jobs.start(JobKind::Train, move |control| {
        *super::read(&feed) = TrainFeed {
            title,
            total: plan.steps,
            first_step,
            steps_done: first_step,
            started: Some(Instant::now()),
            out: out.clone(),
            ..TrainFeed::default()
        };
        let hooks =
            crate::recording::hooks(recorder.as_ref(), Context::Train).with(Arc::new(LiveHook {
                feed: Arc::clone(&feed),
                watch,
            }));
        let observer = TrainObserver {
            feed: Arc::clone(&feed),
            pending: std::sync::Mutex::default(),
            control: control.clone(),
        };
        let curves = recorder.as_ref().map(|r| r.training(REWARD_SCALE));
        let mut observers = Observers(vec![&observer]);
        if let Some(c) = &curves {
            observers.0.push(c);
        }
        let job = TrainJob {
            scene: &scene,
            plan: &plan,
            seed,
            out: &out,
            start: TrainStart::of(resume, init_from.as_deref()),
            hooks: &hooks,
        };
        let outcome = train_preset(job, &observers);
        observer.flush();
        let end = match outcome {
            Ok(TrainOutcome::Finished(meta)) => JobEnd::finished(format!(
                "trained `{}` for {} steps ({} episodes); saved to {}",
                plan.preset,
                meta.steps,
                meta.curve.episode_rewards.len(),
                out.display()
            )),
            Ok(TrainOutcome::Stopped { step, .. }) => JobEnd::stopped(format!(
                "stopped at step {step}: checkpoint saved to {}; Resume continues it",
                out.display()
            )),
            Err(e) => JobEnd::failed(format!("training failed: {e}")),
        };
        super::read(&feed).live = None;
        end
    })
}
