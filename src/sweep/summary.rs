//! The merged `summary.json`: every point's numbers, and per combination of the factors'
//! values their spread across training seeds. It holds no times and no paths.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::analysis::stats::{mean, std_sample, t_interval95};
use crate::novelty::experiment::Truth;
use crate::study::plan::{PairTable, Sizes};
use crate::study::summary::{ExperimentSummary, PolicySummary};

/// A value across training seeds: its mean, 95% interval (Student's t), sd and count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Mean over the seeds.
    pub mean: f64,
    /// 95% interval of the mean.
    pub ci95: [f64; 2],
    /// Sample standard deviation.
    pub sd: f64,
    /// Seeds.
    pub n: usize,
}

impl Spread {
    /// The spread of `xs`, the interval clipped to `range`.
    pub fn of(xs: &[f64], range: (f64, f64)) -> Self {
        Self {
            mean: mean(xs),
            ci95: t_interval95(xs, range),
            sd: std_sample(xs),
            n: xs.len(),
        }
    }
}

/// One dataset of a point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointData {
    /// Episodes per object.
    pub episodes: BTreeMap<String, usize>,
    /// Its CCA table.
    pub cca: PairTable,
    /// Experiments by name.
    pub experiments: BTreeMap<String, ExperimentSummary>,
    /// Per experiment, `[T, mean accuracy]` at each threshold of the study's sweep.
    pub threshold_sweep: BTreeMap<String, Vec<[f64; 2]>>,
}

/// One point's numbers: those of `stackplay paper` with its seed and values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// The training seed.
    pub seed: u64,
    /// The other factors' values.
    pub factors: BTreeMap<String, String>,
    /// Policies by name (`scene`: the scene's file name, not its path).
    pub policies: BTreeMap<String, PolicySummary>,
    /// Datasets by name.
    pub datasets: BTreeMap<String, PointData>,
    /// Mean of the datasets' CCA tables.
    pub cca_average: PairTable,
    /// Each finding: true when it holds on every dataset it is judged on.
    pub findings: BTreeMap<String, bool>,
    /// Each finding on each dataset.
    pub findings_per_dataset: BTreeMap<String, BTreeMap<String, bool>>,
}

/// One candidate of an experiment across seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupCandidate {
    /// Novel or known.
    pub truth: Truth,
    /// Its accuracy across seeds.
    pub accuracy: Spread,
}

/// One experiment across seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupExperiment {
    /// Mean accuracy over the scored candidates, across seeds.
    pub mean_accuracy: Spread,
    /// Per candidate.
    pub candidates: BTreeMap<String, GroupCandidate>,
}

/// A table's element-wise mean and sd across seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableSpread {
    /// Row and column names.
    pub objects: Vec<String>,
    /// Mean, row by row.
    pub mean: Vec<Vec<f64>>,
    /// Sample sd, row by row.
    pub sd: Vec<Vec<f64>>,
}

/// The points that share every factor's value but the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupResult {
    /// The factors' values.
    pub factors: BTreeMap<String, String>,
    /// The seeds of its points.
    pub seeds: Vec<u64>,
    /// Per dataset, per experiment.
    pub datasets: BTreeMap<String, BTreeMap<String, GroupExperiment>>,
    /// The CCA average's spread.
    pub cca_average: TableSpread,
    /// Each finding: the share of seeds for which it holds.
    pub findings: BTreeMap<String, f64>,
    /// Each policy's mean action error across seeds.
    pub action_error: BTreeMap<String, Spread>,
}

/// Everything the merged `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSummary {
    /// The sweep file's name.
    pub sweep: String,
    /// Whether the study's reduced sizes were used.
    pub quick: bool,
    /// The sizes.
    pub sizes: Sizes,
    /// The factors varied besides the seed.
    pub factors: BTreeMap<String, Vec<String>>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Per combination of the factors' values.
    pub groups: Vec<GroupResult>,
    /// Per point.
    pub points: Vec<PointResult>,
}
