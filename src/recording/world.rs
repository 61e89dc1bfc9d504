//! The world, attempts and episodes of a run, sent to rerun in the run's order.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use super::capture::{WorldBatches, WorldEvent};
use super::sequencer::{BatchSink, Sequencer};
use super::{Context, Recorder, shapes};
use crate::sim::{AttemptResult, Outcome};

/// The hook of one run: every environment it builds hands its batches to one sequencer.
pub(super) struct WorldHook {
    shared: Arc<RunShared>,
}

impl WorldHook {
    pub(super) fn new(recorder: Recorder, context: Context) -> Self {
        let start = recorder.inner.totals.lock().map(|t| *t).unwrap_or_default();
        Self {
            shared: Arc::new(RunShared {
                state: Mutex::new((
                    Sequencer::default(),
                    Emitter {
                        recorder,
                        context,
                        start_seconds: start.sim_seconds,
                        episodes: BTreeMap::new(),
                        all_episodes: (0, 0.0),
                    },
                )),
            }),
        }
    }

    pub(super) fn batches(&self) -> Arc<dyn WorldBatches> {
        self.shared.clone()
    }

    pub(super) fn every(&self) -> u32 {
        self.shared
            .state
            .lock()
            .map(|s| s.1.recorder.inner.every)
            .unwrap_or(1)
    }
}

struct RunShared {
    state: Mutex<(Sequencer<Vec<WorldEvent>>, Emitter)>,
}

impl WorldBatches for RunShared {
    fn push(&self, order: u64, batch: Vec<WorldEvent>) {
        if let Ok(mut guard) = self.state.lock() {
            let (seq, emitter) = &mut *guard;
            seq.push(order, batch, emitter);
        }
    }

    fn finish(&self, order: u64, sim_seconds: f64) {
        if let Ok(mut guard) = self.state.lock() {
            let (seq, emitter) = &mut *guard;
            seq.finish(order, sim_seconds, emitter);
        }
    }
}

impl Drop for RunShared {
    fn drop(&mut self) {
        if let Ok(mut guard) = self.state.lock() {
            let (seq, emitter) = &mut *guard;
            seq.drain(emitter);
        }
    }
}

/// Turns a run's events into rerun logs, with timelines that continue across environments.
struct Emitter {
    recorder: Recorder,
    context: Context,
    start_seconds: f64,
    /// Per object: episodes ended and the sum of their rewards (for the running mean).
    episodes: BTreeMap<String, (u64, f64)>,
    /// All objects together.
    all_episodes: (u64, f64),
}

impl BatchSink<Vec<WorldEvent>> for Emitter {
    fn emit(&mut self, _order: u64, sim_offset: f64, batch: Vec<WorldEvent>) {
        let mut object = String::new();
        for event in batch {
            self.event(sim_offset, &mut object, event);
        }
    }
}

fn level(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Stacked => rerun::TextLogLevel::INFO,
        Outcome::Fell => rerun::TextLogLevel::WARN,
        Outcome::Missed => rerun::TextLogLevel::ERROR,
    }
}

impl Emitter {
    fn rec(&self) -> &rerun::RecordingStream {
        &self.recorder.inner.rec
    }

    /// Sets the timelines for something that happened at `t` of an environment that began at
    /// `offset` (both in seconds of the run).
    fn at(&self, offset: f64, t: f64, episode: Option<u32>) {
        let rec = self.rec();
        let seconds = self.start_seconds + offset + t;
        rec.reset_time();
        rec.set_duration_secs("sim_time", seconds);
        if let Ok(mut totals) = self.recorder.inner.totals.lock() {
            totals.sim_seconds = totals.sim_seconds.max(seconds);
            rec.set_time_sequence("attempt", totals.attempts as i64);
            if self.context == Context::Train {
                rec.set_time_sequence("train_step", totals.attempts as i64);
            }
        }
        if let Some(e) = episode {
            rec.set_time_sequence("episode", i64::from(e));
        }
    }

    fn event(&mut self, offset: f64, object: &mut String, event: WorldEvent) {
        match event {
            WorldEvent::Begin {
                destination,
                theme,
                destination_pose,
            } => {
                self.at(offset, 0.0, None);
                shapes::log_world(self.rec(), &destination, &theme, &destination_pose);
                object.clone_from(&theme.pred);
            }
            WorldEvent::Episode { t, started } => {
                self.at(offset, t, Some(started.episode));
                let rec = self.rec();
                let _ = rec.log("world/target", &rerun::Clear::flat());
                let _ = rec.log("world/jitter", &rerun::Clear::flat());
            }
            WorldEvent::Pose { t, pose } => {
                self.at(offset, t, None);
                let _ = self.rec().log("world/theme", &shapes::transform(&pose));
            }
            WorldEvent::Released { t, released } => {
                self.at(offset, t, Some(released.episode));
                shapes::log_release(self.rec(), &released);
            }
            WorldEvent::Finished { t, result } => self.finished(offset, t, object, &result),
        }
    }

    fn finished(&mut self, offset: f64, t: f64, object: &str, result: &AttemptResult) {
        if let Ok(mut totals) = self.recorder.inner.totals.lock() {
            totals.attempts += 1;
        }
        let r = &result.record;
        self.at(offset, t, Some(r.episode));
        let rec = self.rec();
        let text = format!(
            "{object} episode {} attempt {}: action ({:.1}, {:.1}) -> {:?}, reward {}",
            r.episode, result.attempt, r.action[0], r.action[1], result.outcome, r.reward
        );
        let _ = rec.log(
            "attempts",
            &rerun::TextLog::new(text).with_level(level(result.outcome)),
        );
        let _ = rec.log("attempts/reward", &rerun::Scalars::single(r.reward));
        if !result.done {
            return;
        }
        let (n, sum) = self.episodes.entry(object.to_owned()).or_default();
        *n += 1;
        *sum += r.cum_reward;
        let object_mean = *sum / *n as f64;
        self.all_episodes.0 += 1;
        self.all_episodes.1 += r.cum_reward;
        let mean = self.all_episodes.1 / self.all_episodes.0 as f64;
        let rec = self.rec();
        let _ = rec.log("episodes/reward", &rerun::Scalars::single(r.cum_reward));
        let _ = rec.log("episodes/mean_reward", &rerun::Scalars::single(mean));
        if self.context == Context::Eval {
            let _ = rec.log(
                format!("eval/{object}/reward"),
                &rerun::Scalars::single(r.cum_reward),
            );
            let _ = rec.log(
                format!("eval/{object}/mean_reward"),
                &rerun::Scalars::single(object_mean),
            );
        }
    }
}
