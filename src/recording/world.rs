//! The world, attempts and episodes of a run, sent to rerun in the run's order.

use super::rerun;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use super::capture::{WorldBatches, WorldEvent};
use super::columns::{ColumnBuffer, Value, When};
use super::sequencer::{BatchSink, Sequencer};
use super::{Context, Recorder, shapes};
use crate::sim::{AttemptResult, Outcome, Released};

/// The hook of one run: every environment it builds hands its batches to one sequencer.
pub(super) struct WorldHook {
    shared: Arc<RunShared>,
    every: u32,
}

impl WorldHook {
    pub(super) fn new(recorder: Recorder, context: Context) -> Self {
        let start = recorder.inner.totals.lock().map(|t| *t).unwrap_or_default();
        let every = recorder.inner.every;
        let columns = ColumnBuffer::new(context == Context::Train);
        let emitter = Emitter {
            recorder,
            context,
            start_seconds: start.sim_seconds,
            attempts: start.attempts,
            episodes: BTreeMap::new(),
            all_episodes: (0, 0.0),
            themes: BTreeMap::new(),
            episode: 0,
            columns,
        };
        Self {
            shared: Arc::new(RunShared {
                state: Mutex::new((Sequencer::default(), emitter)),
            }),
            every,
        }
    }

    pub(super) fn batches(&self) -> Arc<dyn WorldBatches> {
        self.shared.clone()
    }

    pub(super) fn every(&self) -> u32 {
        self.every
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
    /// The run is over: what is still held goes out, and the recording's totals move on.
    fn drop(&mut self) {
        if let Ok(mut guard) = self.state.lock() {
            let (seq, emitter) = &mut *guard;
            seq.drain(emitter);
            emitter.close();
        }
    }
}

/// Turns a run's events into rerun rows, with timelines that continue across environments.
struct Emitter {
    recorder: Recorder,
    context: Context,
    /// Simulated seconds of the recording before this run.
    start_seconds: f64,
    /// Attempts told so far in the recording (the `attempt` timeline).
    attempts: u64,
    /// Per object: episodes ended and the sum of their rewards (for the running mean).
    episodes: BTreeMap<String, (u64, f64)>,
    /// All objects together.
    all_episodes: (u64, f64),
    /// The theme of each environment of the run.
    themes: BTreeMap<u64, String>,
    /// The episode being told.
    episode: i64,
    columns: ColumnBuffer,
}

impl BatchSink<Vec<WorldEvent>> for Emitter {
    fn emit(&mut self, order: u64, sim_offset: f64, batch: Vec<WorldEvent>) {
        let mut object = self.themes.remove(&order).unwrap_or_default();
        for event in batch {
            self.event(sim_offset, &mut object, event);
        }
        self.themes.insert(order, object);
    }
}

fn level(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Stacked => rerun::TextLogLevel::INFO,
        Outcome::Fell => rerun::TextLogLevel::WARN,
        Outcome::Missed => rerun::TextLogLevel::ERROR,
    }
}

fn v3(v: bevy::prelude::Vec3) -> [f32; 3] {
    [v.x, v.y, v.z]
}

impl Emitter {
    fn when(&self, offset: f64, t: f64) -> When {
        When {
            sim: self.start_seconds + offset + t,
            attempt: self.attempts as i64,
            episode: self.episode,
        }
    }

    fn push(&mut self, path: &str, when: When, value: Value) {
        self.columns
            .push(&self.recorder.inner.rec, path, when, value);
    }

    fn close(&mut self) {
        self.columns.flush(&self.recorder.inner.rec);
        if let Ok(mut totals) = self.recorder.inner.totals.lock() {
            totals.attempts = totals.attempts.max(self.attempts);
        }
    }

    fn event(&mut self, offset: f64, object: &mut String, event: WorldEvent) {
        match event {
            WorldEvent::Begin {
                destination,
                theme,
                destination_pose,
            } => {
                let rec = &self.recorder.inner.rec;
                rec.reset_time();
                rec.set_duration_secs("sim_time", self.start_seconds + offset);
                rec.set_time_sequence("attempt", self.attempts as i64);
                shapes::log_world(rec, &destination, &theme, &destination_pose);
                object.clone_from(&theme.pred);
            }
            WorldEvent::Theme { t, theme } => {
                let when = self.when(offset, t);
                self.columns.flush(&self.recorder.inner.rec);
                shapes::log_theme(&self.recorder.inner.rec, &theme, when.sim, when.attempt);
                object.clone_from(&theme.pred);
            }
            WorldEvent::Episode { started, .. } => self.episode = i64::from(started.episode),
            WorldEvent::Pose { t, pose } => {
                let when = self.when(offset, t);
                self.push("world/theme", when, Value::Pose(pose));
            }
            WorldEvent::Released { t, released } => self.released(self.when(offset, t), &released),
            WorldEvent::Finished { t, result } => {
                // A capture begun mid-episode (a window's) has not seen its start.
                self.episode = i64::from(result.record.episode);
                self.attempts += 1;
                let when = self.when(offset, t);
                self.finished(when, object, &result);
                // A run that starts while this one goes on (a job beside the window's
                // world) continues the timelines after what has been told.
                if let Ok(mut totals) = self.recorder.inner.totals.lock() {
                    totals.sim_seconds = totals.sim_seconds.max(when.sim);
                    totals.attempts = totals.attempts.max(self.attempts);
                }
            }
        }
    }

    fn released(&mut self, when: When, r: &Released) {
        let label = format!("({:.0}, {:.0})", r.action[0], r.action[1]);
        self.push("world/target", when, Value::Point(v3(r.target), label));
        // Impulses are tiny (N s): drawn 5 cm long in their direction, labelled with their size.
        let len = r.jitter.length();
        let arrow = if len > 0.0 {
            r.jitter / len * 0.05
        } else {
            bevy::prelude::Vec3::ZERO
        };
        let label = format!("jitter {len:.2e} N s");
        let origin = v3(r.release.translation);
        self.push("world/jitter", when, Value::Arrow(origin, v3(arrow), label));
        self.push("world/theme", when, Value::Pose(r.release));
    }

    fn finished(&mut self, when: When, object: &str, result: &AttemptResult) {
        let r = &result.record;
        let text = format!(
            "{object} episode {} attempt {}: action ({:.1}, {:.1}) -> {:?}, reward {}",
            r.episode, result.attempt, r.action[0], r.action[1], result.outcome, r.reward
        );
        self.push("attempts", when, Value::Text(text, level(result.outcome)));
        self.push("attempts/reward", when, Value::Scalar(r.reward));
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
        self.push("episodes/reward", when, Value::Scalar(r.cum_reward));
        self.push("episodes/mean_reward", when, Value::Scalar(mean));
        if self.context == Context::Eval {
            self.push(
                &format!("eval/{object}/reward"),
                when,
                Value::Scalar(r.cum_reward),
            );
            self.push(
                &format!("eval/{object}/mean_reward"),
                when,
                Value::Scalar(object_mean),
            );
        }
    }
}
