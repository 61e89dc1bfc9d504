//! `summary.json`: every number of the report, and the findings computed from them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::plan::{FindingSpec, PairTable, Rule};
use crate::analysis::fingerprint::Fingerprint;
use crate::dataset::encode::FeatureSet;
use crate::novelty::experiment::{ExperimentResult, Protocol, Truth};

/// How a trained policy does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySummary {
    /// The scene it was trained (and evaluated) on, as the study resolved its path.
    pub scene: String,
    /// Scene preset.
    pub preset: String,
    /// Training timesteps.
    pub steps: u64,
    /// Mean episode reward of the last 20 training episodes.
    pub final_mean_reward: f64,
    /// Mean |action - optimum| over the check's attempts (action units).
    pub mean_abs_action_error: f64,
    /// Share of the check's episodes that ended stacked.
    pub stacked_fraction: f64,
}

/// One candidate's result in an experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateSummary {
    /// Novel or known.
    pub truth: Truth,
    /// Share of repetitions judged right.
    pub accuracy: f64,
    /// Wilson 95% interval.
    pub ci95: [f64; 2],
    /// The notebooks' accuracy on VoxSim 122521, where reported.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub notebook: Option<f64>,
}

/// One decision rule at its calibrated threshold, in one experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuleSummary {
    /// The share of the known classes' pseudo-batches T may call novel.
    pub alpha: f64,
    /// The calibrated T, mean over the repetitions (`None` where it was infinite in one).
    pub threshold: Option<f64>,
    /// Mean accuracy over the suite's scored candidates.
    pub mean_accuracy: f64,
    /// Wilson 95% interval of their pooled verdicts.
    pub ci95: [f64; 2],
}

/// One experiment's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentSummary {
    /// Known classes.
    pub known: Vec<String>,
    /// Feature set.
    pub features: FeatureSet,
    /// The network that encoded the episodes.
    #[serde(default)]
    pub encoder: crate::novelty::encoder::EncoderKind,
    /// Per candidate.
    pub candidates: BTreeMap<String, CandidateSummary>,
    /// Mean accuracy over the suite's scored candidates.
    pub mean_accuracy: f64,
    /// Wilson 95% interval of the pooled verdicts of the scored candidates.
    pub ci95: [f64; 2],
    /// Dev-test accuracy.
    pub dev_accuracy: f64,
    /// Epochs each repetition's classifier trained.
    pub epochs_per_rep: Vec<usize>,
    /// Known classes that were degenerate in some repetition.
    pub degenerate: Vec<String>,
    /// OOD scores: AUROC and FPR at 95% TPR.
    pub ood: BTreeMap<String, [Option<f64>; 2]>,
    /// The notebooks' mean accuracy, where reported.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub notebook_mean: Option<f64>,
    /// Each decision rule at its calibrated threshold, by rule name.
    #[serde(default)]
    pub rules: BTreeMap<String, RuleSummary>,
}

impl ExperimentSummary {
    /// The summary of `r`, with the notebooks' numbers of its suite entry.
    pub fn of(r: &ExperimentResult, entry: Option<&crate::novelty::suite::SuiteEntry>) -> Self {
        let scored: Vec<_> = r
            .candidates
            .iter()
            .filter(|c| r.scored.contains(&c.object))
            .collect();
        let right: usize = scored
            .iter()
            .map(|c| {
                let novel = c.truth == Truth::Novel;
                c.verdicts.iter().filter(|&&v| v == novel).count()
            })
            .sum();
        let total: usize = scored.iter().map(|c| c.verdicts.len()).sum();
        let (lo, hi) = crate::analysis::stats::wilson_ci95(right, total);
        Self {
            known: r.known.clone(),
            features: r.features,
            encoder: r.encoder,
            candidates: r
                .candidates
                .iter()
                .map(|c| {
                    let s = CandidateSummary {
                        truth: c.truth,
                        accuracy: c.accuracy,
                        ci95: c.ci95,
                        notebook: entry.and_then(|e| e.notebook.get(&c.object).copied()),
                    };
                    (c.object.clone(), s)
                })
                .collect(),
            mean_accuracy: r.mean_accuracy,
            ci95: [lo, hi],
            dev_accuracy: r.dev_accuracy,
            epochs_per_rep: r.epochs_per_rep.clone(),
            degenerate: r.degenerate.clone(),
            ood: r
                .ood
                .iter()
                .map(|(k, o)| (k.clone(), [o.auroc, o.fpr95]))
                .collect(),
            notebook_mean: entry.and_then(|e| e.notebook_mean),
            rules: r
                .rules
                .iter()
                .map(|x| {
                    let ts = &x.calibration.threshold_per_rep;
                    let t = crate::analysis::stats::mean(ts);
                    let s = RuleSummary {
                        alpha: x.calibration.alpha,
                        threshold: t.is_finite().then_some(t),
                        mean_accuracy: x.mean_accuracy,
                        ci95: x.ci95,
                    };
                    (x.rule.name().to_owned(), s)
                })
                .collect(),
        }
    }
}

/// One dataset's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Where the episodes came from (a policy of the study, or VoxSim logs).
    pub source: String,
    /// Novelty protocol used on it.
    pub protocol: Protocol,
    /// Episodes per object.
    pub episodes: BTreeMap<String, usize>,
    /// Its CCA table.
    pub cca: PairTable,
    /// Experiments by name.
    pub experiments: BTreeMap<String, ExperimentSummary>,
}

/// Everything `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Wall time of the whole study.
    pub seconds: f64,
    /// Wall time of each stage, in order.
    pub stage_seconds: Vec<(String, f64)>,
    /// The seed every random choice came from.
    pub seed: u64,
    /// Whether the reduced sizes of `--quick` were used.
    pub quick: bool,
    /// Novelty repetitions.
    pub reps: usize,
    /// Threshold T.
    pub threshold: f64,
    /// Classifier epochs at most.
    pub epochs: usize,
    /// The loss at which our datasets' classifiers stop training (none: every epoch).
    pub until_loss: Option<f32>,
    /// Policies by name.
    pub policies: BTreeMap<String, PolicySummary>,
    /// Datasets by name.
    pub datasets: BTreeMap<String, DatasetSummary>,
    /// Mean of our datasets' CCA tables (the paper averaged its two VoxSim datasets).
    pub cca_average: PairTable,
    /// The paper's Table 1.
    pub cca_paper: PairTable,
    /// Per dataset and experiment, `[T, mean accuracy]` at each threshold of the sweep.
    pub threshold_sweep: BTreeMap<String, BTreeMap<String, Vec<[f64; 2]>>>,
    /// Each finding: true when it holds on every dataset of the study's `findings_on`.
    pub findings: BTreeMap<String, bool>,
    /// Each finding on each dataset, for comparison (the VoxSim logs' included).
    pub findings_per_dataset: BTreeMap<String, BTreeMap<String, bool>>,
    /// Per dataset and strategy, the curriculum's orders (with a `curriculum` in the study).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub curricula: BTreeMap<String, BTreeMap<String, Vec<OrderSummary>>>,
    /// Per dataset, the study's experiments beyond the paper (a one-class start, size
    /// features) by name (with a `beyond` in the study).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub beyond: BTreeMap<String, BTreeMap<String, ExperimentSummary>>,
    /// Per encoder other than the paper's CNN (the study's `encoders`), every dataset's
    /// suite results with it.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub encoders: BTreeMap<String, BTreeMap<String, DatasetSummary>>,
    /// Our datasets' behavioural fingerprints against the VoxSim logs (with `--voxsim`).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub fingerprints: BTreeMap<String, Fingerprint>,
}

/// One order of a curriculum over its repetitions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderSummary {
    /// The candidates in order.
    pub order: Vec<String>,
    /// Share of the order's verdicts that were right, and its Wilson 95% interval.
    pub accuracy: f64,
    pub ci95: [f64; 2],
    /// Share of repetitions with every verdict right.
    pub all_right: f64,
    /// Repetitions of the order.
    pub reps: usize,
    /// The start classes' held-out accuracy lost from the first stage to the last.
    pub forgetting: f64,
    /// Per stage: verdict accuracy, interval and held-out accuracy after it.
    pub stages: Vec<crate::novelty::curriculum::StageSummary>,
}

impl OrderSummary {
    /// The summary of one order's result (its repetitions left out).
    pub fn of(o: &crate::novelty::curriculum::OrderResult) -> Self {
        Self {
            order: o.order.clone(),
            accuracy: o.accuracy,
            ci95: o.ci95,
            all_right: o.all_right,
            reps: o.reps.len(),
            forgetting: o.forgetting,
            stages: o.stages.clone(),
        }
    }
}

/// The accuracies of `object` as a candidate of truth `truth`, with the feature set of
/// the experiment they come from.
fn accuracy_of<'a>(
    experiments: &'a [ExperimentSummary],
    object: &'a str,
    truth: Truth,
) -> impl Iterator<Item = (FeatureSet, f64)> + 'a {
    experiments.iter().filter_map(move |e| {
        e.candidates
            .get(object)
            .filter(|c| c.truth == truth)
            .map(|c| (e.features, c.accuracy))
    })
}

/// Each finding overall (true when it holds on every dataset of `findings_on`), and on
/// each dataset.
pub type Findings = (
    BTreeMap<String, bool>,
    BTreeMap<String, BTreeMap<String, bool>>,
);

/// Judges `findings` on each dataset's experiment summaries.
pub fn judge_findings(
    findings: &[FindingSpec],
    findings_on: &[String],
    per_dataset: &[(String, Vec<ExperimentSummary>)],
) -> Findings {
    let mut all = BTreeMap::new();
    let mut per = BTreeMap::new();
    for f in findings {
        let each: BTreeMap<String, bool> = per_dataset
            .iter()
            .map(|(name, ex)| (name.clone(), judge_summaries(f, ex)))
            .collect();
        let judged: Vec<bool> = findings_on
            .iter()
            .filter_map(|n| each.get(n).copied())
            .collect();
        all.insert(
            f.key.clone(),
            !judged.is_empty() && judged.iter().all(|&v| v),
        );
        per.insert(f.key.clone(), each);
    }
    (all, per)
}

/// Whether `finding` holds on a suite's experiment summaries (false when the object is in
/// none of them).
pub fn judge_summaries(finding: &FindingSpec, experiments: &[ExperimentSummary]) -> bool {
    let o = finding.object.as_str();
    let all_at_least = |truth, at_least| {
        let accs: Vec<f64> = accuracy_of(experiments, o, truth).map(|x| x.1).collect();
        !accs.is_empty() && accs.iter().all(|&a| a >= at_least)
    };
    match finding.rule {
        Rule::NovelWhereUnknown { at_least } => all_at_least(Truth::Novel, at_least),
        Rule::KnownEverywhere { at_least } => all_at_least(Truth::Known, at_least),
        Rule::FeaturesHelp { at_least } => {
            let mean_with = |f: FeatureSet| {
                let v: Vec<f64> = accuracy_of(experiments, o, Truth::Novel)
                    .filter(|(g, _)| *g == f)
                    .map(|x| x.1)
                    .collect();
                (!v.is_empty()).then(|| crate::analysis::stats::mean(&v))
            };
            match (mean_with(FeatureSet::All), mean_with(FeatureSet::NoVoxml)) {
                (Some(with), Some(without)) => with >= at_least && with >= without,
                _ => false,
            }
        }
    }
}

/// Whether repetition `rep` of candidate `c` is judged novel at threshold `t`: D against
/// `t`, or the original verdict where D is undefined (an infinite outlier ratio decides
/// whatever the threshold).
fn novel_at(c: &crate::novelty::experiment::CandidateResult, rep: usize, t: f64) -> bool {
    let d = c.dissimilarity[rep];
    if d.is_finite() {
        d > t
    } else {
        c.verdicts[rep]
    }
}

/// The experiment's mean accuracy over its scored candidates at each threshold of `sweep`,
/// from the repetitions already run.
pub fn threshold_sweep(r: &ExperimentResult, sweep: &[f64]) -> Vec<[f64; 2]> {
    let scored: Vec<_> = r
        .candidates
        .iter()
        .filter(|c| r.scored.contains(&c.object))
        .collect();
    sweep
        .iter()
        .map(|&t| {
            let accs: Vec<f64> = scored
                .iter()
                .map(|c| {
                    let right = (0..c.verdicts.len())
                        .filter(|&k| novel_at(c, k, t) == (c.truth == Truth::Novel))
                        .count();
                    right as f64 / c.verdicts.len().max(1) as f64
                })
                .collect();
            [t, crate::analysis::stats::mean(&accs)]
        })
        .collect()
}

/// The element-wise mean of tables over the objects they all share, in the first's order.
pub fn average_tables(tables: &[&PairTable]) -> PairTable {
    let objects: Vec<String> = tables
        .first()
        .map(|t| {
            t.objects
                .iter()
                .filter(|o| tables.iter().all(|u| u.objects.contains(o)))
                .cloned()
                .collect()
        })
        .unwrap_or_default();
    let first = objects
        .iter()
        .map(|a| {
            objects
                .iter()
                .map(|b| {
                    let v: Vec<f64> = tables.iter().filter_map(|t| t.get(a, b)).collect();
                    crate::analysis::stats::mean(&v)
                })
                .collect()
        })
        .collect();
    PairTable { objects, first }
}

/// The sweep's mean accuracy over the experiments at each T, and the T where it is highest.
pub fn sweep_means(per: &BTreeMap<String, Vec<[f64; 2]>>) -> Vec<(f64, f64)> {
    let n = per.len().max(1) as f64;
    let Some(ts) = per.values().next() else {
        return Vec::new();
    };
    (0..ts.len())
        .map(|i| (ts[i][0], per.values().map(|v| v[i][1]).sum::<f64>() / n))
        .collect()
}

/// The T of the sweep with the highest mean accuracy, and that accuracy.
pub fn sweep_best(per: &BTreeMap<String, Vec<[f64; 2]>>) -> Option<(f64, f64)> {
    sweep_means(per)
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
}
