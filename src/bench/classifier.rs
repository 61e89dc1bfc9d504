//! The classifier benchmark: seconds to train experiment A's classifier (reference
//! protocol, 500 epochs) on one thread and on all cores.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::dataset::Dataset;
use crate::dataset::encode::{Encoded, Standardizer, encode_episodes};
use crate::novelty::cnn::{Activation, Cnn, CnnShape, TrainConfig, with_threads};
use crate::novelty::experiment::{DEV_EPISODES, NoveltyError};
use crate::novelty::suite::SuiteEntry;

/// Benchmark results (JSON keys `median_s_1`, `median_s_all`, plus details).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// Median seconds on one thread.
    pub median_s_1: f64,
    /// Median seconds on all cores.
    pub median_s_all: f64,
    /// Number of threads of "all".
    pub threads_all: usize,
    /// Every run on one thread.
    pub runs_1: Vec<f64>,
    /// Every run on all cores.
    pub runs_all: Vec<f64>,
    /// Process CPU seconds per wall second on one thread (about 1 when only one thread
    /// works); `None` where /proc is unavailable.
    pub cpu_per_wall_1: Option<f64>,
    /// The same on all cores.
    pub cpu_per_wall_all: Option<f64>,
    /// Where the training data came from.
    pub data: String,
}

/// Process CPU time (user + system) in seconds, from /proc/self/stat (Linux).
pub fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = s.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    // fields 14 and 15 of the whole line are 12 and 13 after the command name
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        0.0
    } else if s.len() % 2 == 1 {
        s[s.len() / 2]
    } else {
        (s[s.len() / 2 - 1] + s[s.len() / 2]) / 2.0
    }
}

/// The standardized training set of experiment `spec` from `ds`, or synthetic data of
/// that shape.
fn training_set(
    ds: Option<&Dataset>,
    spec: &SuiteEntry,
) -> Result<(Encoded, Vec<u32>, String), NoveltyError> {
    if let Some(ds) = ds {
        let mut parts = Vec::new();
        for name in &spec.known {
            let o = ds.object(name).ok_or_else(|| NoveltyError::UnknownObject {
                name: name.clone(),
                available: ds.object_names().join(", "),
            })?;
            let e = encode_episodes(&o.records, spec.features).map_err(|source| {
                NoveltyError::Encode {
                    object: o.name.clone(),
                    source,
                }
            })?;
            parts.push(e);
        }
        let min = parts.iter().map(Encoded::len).min().unwrap_or(0);
        let n = min.saturating_sub(DEV_EPISODES);
        let sliced: Vec<Encoded> = parts.iter().map(|p| p.slice(0..n)).collect();
        let x = Encoded::concat(&sliced.iter().collect::<Vec<_>>());
        let labels = (0..sliced.len() as u32)
            .flat_map(|c| std::iter::repeat_n(c, n))
            .collect();
        let std = Standardizer::fit(&x);
        Ok((
            std.apply(&x),
            labels,
            format!("dataset, known {}", spec.known.join(", ")),
        ))
    } else {
        let width = 10 * spec.features.len();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let n = 180;
        let data = (0..n * width)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let x = Encoded {
            width,
            data,
            episodes: (0..n as u32).collect(),
        };
        let labels = (0..n as u32).map(|i| u32::from(i >= 90)).collect();
        Ok((
            x,
            labels,
            "synthetic episodes, 2 x 90 of 190 values".to_owned(),
        ))
    }
}

fn time_runs(
    x: &Encoded,
    labels: &[u32],
    shape: CnnShape,
    threads: usize,
    runs: usize,
) -> Result<(Vec<f64>, Option<f64>), NoveltyError> {
    let cfg = TrainConfig::default();
    with_threads(threads, || {
        let mut times = Vec::with_capacity(runs);
        let cpu0 = process_cpu_seconds();
        let t_all = Instant::now();
        for run in 0..runs {
            let mut net = Cnn::new(shape, Activation::Tanh, run as u64)?;
            let t = Instant::now();
            net.train(x, labels, &cfg, run as u64, |_, _| {})?;
            times.push(t.elapsed().as_secs_f64());
        }
        let wall = t_all.elapsed().as_secs_f64();
        let ratio = cpu0
            .zip(process_cpu_seconds())
            .map(|(a, b)| (b - a) / wall.max(1e-9));
        Ok((times, ratio))
    })
    .map_err(|e| NoveltyError::Threads(e.to_string()))?
}

/// Trains the classifier of experiment `spec` (the paper's A by default in the CLI)
/// `runs` times on one thread and on all cores.
pub fn bench_classifier(
    ds: Option<&Dataset>,
    spec: &SuiteEntry,
    runs: usize,
) -> Result<BenchReport, NoveltyError> {
    let (x, labels, data) = training_set(ds, spec)?;
    let classes = labels.iter().max().map_or(1, |m| *m as usize + 1);
    let shape = CnnShape::new(x.width, spec.features.len(), classes)?;
    let threads_all = std::thread::available_parallelism().map_or(1, usize::from);
    let (runs_1, cpu_per_wall_1) = time_runs(&x, &labels, shape, 1, runs)?;
    let (runs_all, cpu_per_wall_all) = time_runs(&x, &labels, shape, threads_all, runs)?;
    Ok(BenchReport {
        median_s_1: median(&runs_1),
        median_s_all: median(&runs_all),
        threads_all,
        runs_1,
        runs_all,
        cpu_per_wall_1,
        cpu_per_wall_all,
        data,
    })
}
