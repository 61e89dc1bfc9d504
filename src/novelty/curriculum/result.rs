//! What a curriculum reports: every repetition's stages, and per order each stage's
//! verdict accuracy with its interval, the held-out accuracy after it, and the forgetting.

use serde::Serialize;

use super::{CurriculumSpec, Strategy};
use crate::analysis::stats::{mean, wilson_ci95};
use crate::dataset::encode::FeatureSet;
use crate::novelty::experiment::{Protocol, Truth};

/// One stage of one repetition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stage {
    /// The candidate met.
    pub candidate: String,
    /// Whether it is truly novel (no object met before it is of its kind).
    pub truth: Truth,
    /// The class its batch voted for.
    pub most_similar: String,
    /// The verdict.
    pub novel: bool,
    /// D against that class (`null` in JSON where undefined).
    pub dissimilarity: f64,
    /// T of this stage (fixed, or calibrated on the classes known before it).
    pub threshold: f64,
    /// The classes after the stage, each its objects joined by `+`.
    pub classes: Vec<String>,
    /// After the stage's training: accuracy on every class's held-out episodes.
    pub dev_accuracy: f64,
    /// The same on the start classes' held-out episodes only.
    pub start_dev_accuracy: f64,
}

/// One repetition of one order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RepRun {
    /// Index of the order in the spec.
    pub order: usize,
    /// Repetition.
    pub rep: usize,
    /// Held-out accuracy on the start classes before any candidate.
    pub start_dev_accuracy: f64,
    /// The stages in order.
    pub stages: Vec<Stage>,
}

/// One stage of an order over the repetitions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageSummary {
    /// The candidate.
    pub candidate: String,
    /// Its truth at this point of the order.
    pub truth: Truth,
    /// Share of repetitions whose verdict was right.
    pub accuracy: f64,
    /// Wilson 95% interval.
    pub ci95: [f64; 2],
    /// Share of repetitions that judged it novel.
    pub novel_share: f64,
    /// Mean held-out accuracy on every class after the stage.
    pub dev_accuracy: f64,
    /// Mean held-out accuracy on the start classes after the stage.
    pub start_dev_accuracy: f64,
}

/// One order over the repetitions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderResult {
    /// The candidates in order.
    pub order: Vec<String>,
    /// Per stage.
    pub stages: Vec<StageSummary>,
    /// Share of all verdicts of the order that were right.
    pub accuracy: f64,
    /// Wilson 95% interval of it.
    pub ci95: [f64; 2],
    /// Share of repetitions with every verdict right.
    pub all_right: f64,
    /// Mean held-out accuracy on the start classes before the first candidate.
    pub start_dev_accuracy: f64,
    /// That accuracy less the same after the last stage: what learning the candidates cost
    /// the start classes.
    pub forgetting: f64,
    /// Every repetition.
    pub reps: Vec<RepRun>,
}

/// Everything a curriculum reports (`curriculum.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurriculumResult {
    /// The start classes.
    pub start: Vec<String>,
    /// Strategy.
    pub strategy: Strategy,
    /// Feature set.
    pub features: FeatureSet,
    /// Protocol.
    pub protocol: Protocol,
    /// The network that encodes the episodes.
    pub encoder: crate::novelty::encoder::EncoderKind,
    /// T as asked for: a number, or `auto:ALPHA`.
    pub threshold: String,
    /// Repetitions of every order.
    pub reps: usize,
    /// The seed every repetition's seeds derive from.
    pub seed: u64,
    /// Epochs of every stage, at most.
    pub epochs: usize,
    /// Per order.
    pub orders: Vec<OrderResult>,
}

impl CurriculumResult {
    /// The summary of `runs` (any order of repetitions) for `spec`.
    pub fn of(spec: &CurriculumSpec, runs: Vec<RepRun>) -> Self {
        let orders = spec
            .orders
            .iter()
            .enumerate()
            .map(|(i, order)| {
                let mut reps: Vec<RepRun> = runs.iter().filter(|r| r.order == i).cloned().collect();
                reps.sort_by_key(|r| r.rep);
                order_result(order, reps)
            })
            .collect();
        Self {
            start: spec.start.clone(),
            strategy: spec.strategy,
            features: spec.features,
            protocol: spec.protocol,
            encoder: spec.encoder,
            threshold: spec.threshold.to_string(),
            reps: spec.reps,
            seed: spec.seed,
            epochs: spec.epochs,
            orders,
        }
    }
}

fn right(s: &Stage) -> bool {
    s.novel == (s.truth == Truth::Novel)
}

fn order_result(order: &[String], reps: Vec<RepRun>) -> OrderResult {
    let n = reps.len();
    let stages = (0..order.len())
        .map(|k| {
            let at: Vec<&Stage> = reps.iter().filter_map(|r| r.stages.get(k)).collect();
            let ok = at.iter().filter(|s| right(s)).count();
            let (lo, hi) = wilson_ci95(ok, at.len());
            StageSummary {
                candidate: order[k].clone(),
                truth: at.first().map_or(Truth::Novel, |s| s.truth),
                accuracy: ok as f64 / at.len().max(1) as f64,
                ci95: [lo, hi],
                novel_share: at.iter().filter(|s| s.novel).count() as f64 / at.len().max(1) as f64,
                dev_accuracy: mean(&at.iter().map(|s| s.dev_accuracy).collect::<Vec<_>>()),
                start_dev_accuracy: mean(
                    &at.iter().map(|s| s.start_dev_accuracy).collect::<Vec<_>>(),
                ),
            }
        })
        .collect();
    let verdicts: Vec<bool> = reps
        .iter()
        .flat_map(|r| r.stages.iter().map(right))
        .collect();
    let ok = verdicts.iter().filter(|&&v| v).count();
    let (lo, hi) = wilson_ci95(ok, verdicts.len());
    let start_dev: Vec<f64> = reps.iter().map(|r| r.start_dev_accuracy).collect();
    let end_dev: Vec<f64> = reps
        .iter()
        .map(|r| {
            r.stages
                .last()
                .map_or(r.start_dev_accuracy, |s| s.start_dev_accuracy)
        })
        .collect();
    OrderResult {
        order: order.to_vec(),
        stages,
        accuracy: ok as f64 / verdicts.len().max(1) as f64,
        ci95: [lo, hi],
        all_right: reps.iter().filter(|r| r.stages.iter().all(right)).count() as f64
            / n.max(1) as f64,
        start_dev_accuracy: mean(&start_dev),
        forgetting: mean(&start_dev) - mean(&end_dev),
        reps,
    }
}
