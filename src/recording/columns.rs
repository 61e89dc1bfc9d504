//! Rows of a run buffered per entity and sent as columns: one chunk per entity every few
//! hundred rows instead of one log call per row, which keeps recording cheap next to a
//! physics step of about 10 µs.

use super::rerun;
use super::warn::logged;
use std::collections::BTreeMap;

use bevy::prelude::Transform;

use super::shapes;

/// When a row happened, on the run's timelines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct When {
    /// Simulated seconds.
    pub sim: f64,
    /// Global attempt index (also the training step in a training run).
    pub attempt: i64,
    /// Episode number.
    pub episode: i64,
}

/// One row's value.
#[derive(Debug, Clone)]
pub(super) enum Value {
    Pose(Transform),
    Scalar(f64),
    Text(String, &'static str),
    Point([f32; 3], String),
    Arrow([f32; 3], [f32; 3], String),
}

#[derive(Debug, Default)]
struct Rows {
    when: Vec<When>,
    values: Vec<Value>,
}

/// Buffered rows of every entity of a run.
#[derive(Debug, Default)]
pub(super) struct ColumnBuffer {
    entities: BTreeMap<String, Rows>,
    rows: usize,
    /// Also index rows by `train_step`.
    pub train: bool,
}

/// Rows held before they are sent.
const FLUSH_ROWS: usize = 2048;

impl ColumnBuffer {
    /// An empty buffer; `train` also indexes rows by `train_step`.
    pub fn new(train: bool) -> Self {
        Self {
            train,
            ..Self::default()
        }
    }

    /// Adds a row to `path`; sends everything once enough rows are held.
    pub fn push(&mut self, rec: &rerun::RecordingStream, path: &str, when: When, value: Value) {
        let rows = self.entities.entry(path.to_owned()).or_default();
        rows.when.push(when);
        rows.values.push(value);
        self.rows += 1;
        if self.rows >= FLUSH_ROWS {
            self.flush(rec);
        }
    }

    /// Sends every held row.
    pub fn flush(&mut self, rec: &rerun::RecordingStream) {
        for (path, rows) in std::mem::take(&mut self.entities) {
            self.send(rec, &path, &rows);
        }
        self.rows = 0;
    }

    fn send(&self, rec: &rerun::RecordingStream, path: &str, rows: &Rows) {
        let w = &rows.when;
        let mut indexes = vec![
            rerun::TimeColumn::new_duration_secs("sim_time", w.iter().map(|w| w.sim)),
            rerun::TimeColumn::new_sequence("attempt", w.iter().map(|w| w.attempt)),
            rerun::TimeColumn::new_sequence("episode", w.iter().map(|w| w.episode)),
        ];
        if self.train {
            indexes.push(rerun::TimeColumn::new_sequence(
                "train_step",
                w.iter().map(|w| w.attempt),
            ));
        }
        let columns: Result<Vec<_>, _> = match rows.values.first() {
            Some(Value::Pose(_)) => {
                shapes::pose_columns(rows.values.iter().filter_map(|v| match v {
                    Value::Pose(p) => Some(p),
                    _ => None,
                }))
                .map(Iterator::collect)
            }
            Some(Value::Scalar(_)) => rerun::Scalars::update_fields()
                .with_scalars(rows.values.iter().filter_map(|v| match v {
                    Value::Scalar(x) => Some(*x),
                    _ => None,
                }))
                .columns_of_unit_batches()
                .map(Iterator::collect),
            Some(Value::Text(..)) => {
                let (texts, levels): (Vec<&str>, Vec<&str>) = rows
                    .values
                    .iter()
                    .filter_map(|v| match v {
                        Value::Text(t, l) => Some((t.as_str(), *l)),
                        _ => None,
                    })
                    .unzip();
                rerun::TextLog::update_fields()
                    .with_many_text(texts)
                    .with_many_level(levels)
                    .columns_of_unit_batches()
                    .map(Iterator::collect)
            }
            Some(Value::Point(..)) => {
                let (points, labels): (Vec<[f32; 3]>, Vec<&str>) = rows
                    .values
                    .iter()
                    .filter_map(|v| match v {
                        Value::Point(p, l) => Some((*p, l.as_str())),
                        _ => None,
                    })
                    .unzip();
                rerun::Points3D::update_fields()
                    .with_positions(points)
                    .with_labels(labels)
                    .columns_of_unit_batches()
                    .map(Iterator::collect)
            }
            Some(Value::Arrow(..)) => {
                let mut origins = Vec::new();
                let mut vectors = Vec::new();
                let mut labels = Vec::new();
                for v in &rows.values {
                    if let Value::Arrow(o, d, l) = v {
                        origins.push(*o);
                        vectors.push(*d);
                        labels.push(l.as_str());
                    }
                }
                rerun::Arrows3D::update_fields()
                    .with_origins(origins)
                    .with_vectors(vectors)
                    .with_labels(labels)
                    .columns_of_unit_batches()
                    .map(Iterator::collect)
            }
            None => return,
        };
        if let Ok(columns) = columns {
            logged(rec.send_columns(path, indexes, columns));
        }
    }
}
