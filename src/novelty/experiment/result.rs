//! What an experiment reports: per candidate its accuracy, verdicts and D over the
//! repetitions, the dev-test confusion, the OOD scores, and how the repetitions' outcomes
//! are summed into them. `ExperimentResult` is the JSON a novelty run writes.

use super::repetition::{Prepared, RepOutcome};
use super::*;

/// Results for one candidate object over the repetitions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateResult {
    /// Object name.
    #[serde(skip)]
    pub object: String,
    /// Ground truth.
    pub truth: Truth,
    /// Fraction of repetitions whose verdict matches the truth.
    pub accuracy: f64,
    /// Wilson 95% interval of the accuracy.
    pub ci95: [f64; 2],
    /// Verdict per repetition (`true` = novel).
    pub verdicts: Vec<bool>,
    /// D per repetition (`null` in JSON where undefined, i.e. OR infinite).
    pub dissimilarity: Vec<f64>,
    /// OR per repetition (`null` in JSON where infinite).
    pub outlier_ratio: Vec<f64>,
    /// The value the experiment's rule compared with T, per repetition: D for the paper's
    /// rule, the batch's mean score for the others.
    pub statistic: Vec<f64>,
    /// Most similar known class per repetition.
    pub most_similar: Vec<String>,
}

/// AUROC and FPR at 95% TPR of one OOD score, averaged over repetitions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OodResult {
    /// Mean AUROC (`None` without positives or negatives).
    pub auroc: Option<f64>,
    /// Mean FPR at 95% TPR.
    pub fpr95: Option<f64>,
}

/// How a calibrated threshold was found, and what it came to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationResult {
    /// The share of known pseudo-batches T may call novel.
    pub alpha: f64,
    /// How the known pseudo-batches were drawn.
    pub method: String,
    /// T in each repetition (`null` in JSON where infinite: more than `alpha` of the
    /// pseudo-batches were novel whatever T).
    pub threshold_per_rep: Vec<f64>,
}

/// One decision rule's verdicts at its calibrated threshold, over the repetitions: every
/// experiment reports every rule, so that they compare on the same classifiers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuleResult {
    /// The rule.
    pub rule: DecisionRule,
    /// Its calibration.
    pub calibration: CalibrationResult,
    /// Mean accuracy over the scored candidates.
    pub mean_accuracy: f64,
    /// Wilson 95% interval of the scored candidates' pooled verdicts.
    pub ci95: [f64; 2],
    /// Accuracy per candidate, in dataset order.
    pub accuracy: Vec<(String, f64)>,
}

/// Dev-test confusion matrix summed over repetitions (rows: true class, columns: predicted).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Confusion {
    /// Class names in index order.
    pub classes: Vec<String>,
    /// Counts.
    pub counts: Vec<Vec<usize>>,
}

/// Everything an experiment reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentResult {
    /// Experiment name.
    pub name: String,
    /// Known classes (dataset order).
    pub known: Vec<String>,
    /// Feature set.
    pub features: FeatureSet,
    /// Repetitions.
    pub reps: usize,
    /// Threshold T: the fixed one, or the mean of the calibrated ones.
    pub threshold: f64,
    /// How T was calibrated (`None`: fixed).
    pub calibration: Option<CalibrationResult>,
    /// The rule that decided the verdicts.
    pub rule: DecisionRule,
    /// Every rule at its calibrated threshold, in [`DecisionRule::ALL`] order.
    pub rules: Vec<RuleResult>,
    /// Protocol.
    pub protocol: Protocol,
    /// The network that encoded the episodes.
    pub encoder: EncoderKind,
    /// Batch policy.
    pub batch: BatchPolicy,
    /// The seed the repetitions' seeds were derived from.
    pub seed: u64,
    /// Per candidate, in dataset order.
    #[serde(serialize_with = "candidates_map")]
    pub candidates: Vec<CandidateResult>,
    /// Objects averaged into `mean_accuracy`.
    pub scored: Vec<String>,
    /// Mean accuracy over `scored`.
    pub mean_accuracy: f64,
    /// Dev-test accuracy over all repetitions.
    pub dev_accuracy: f64,
    /// Dev-test accuracy per repetition.
    pub dev_accuracy_per_rep: Vec<f64>,
    /// The most epochs a repetition trains.
    pub epochs: usize,
    /// Epochs each repetition trained (fewer than the spec's `epochs` where `until_loss`
    /// ended its training).
    pub epochs_per_rep: Vec<usize>,
    /// Dev-test confusion matrix summed over repetitions.
    pub confusion: Confusion,
    /// Known classes that were degenerate (no spread or no outliers) in some repetition,
    /// where the robust protocol's remedy applied (or, in the other protocols, would have).
    pub degenerate: Vec<String>,
    /// OOD scores, in [`SCORE_NAMES`] order.
    #[serde(serialize_with = "ood_map")]
    pub ood: Vec<(String, OodResult)>,
    /// Repetitions whose Mahalanobis score fell back to the identity (the embeddings'
    /// covariance could not be inverted): there it is a Euclidean distance.
    pub mahalanobis_identity_reps: usize,
    /// What the OOD positives were.
    pub ood_positives: String,
    /// What the OOD negatives were.
    pub ood_negatives: String,
    /// Embeddings used by the novelty test (only with `keep_embeddings`).
    #[serde(skip)]
    pub embeddings: Vec<EmbeddingRow>,
    /// Object names in dataset order (for the embedding rows).
    #[serde(skip)]
    pub objects: Vec<String>,
}

fn candidates_map<S: Serializer>(c: &[CandidateResult], s: S) -> Result<S::Ok, S::Error> {
    let mut m = s.serialize_map(Some(c.len()))?;
    for r in c {
        m.serialize_entry(&r.object, r)?;
    }
    m.end()
}

fn ood_map<S: Serializer>(c: &[(String, OodResult)], s: S) -> Result<S::Ok, S::Error> {
    let mut m = s.serialize_map(Some(c.len()))?;
    for (k, v) in c {
        m.serialize_entry(k, v)?;
    }
    m.end()
}

pub(super) fn degenerate_classes(outcomes: &[RepOutcome], classes: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (s, j) in outcomes.iter().flat_map(|r| &r.judgements) {
        let name = &classes[*s as usize];
        if j.degenerate.is_some() && !out.contains(name) {
            out.push(name.clone());
        }
    }
    out
}

pub(super) fn mean_some(xs: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = xs.flatten().collect();
    (!v.is_empty()).then(|| mean(&v))
}

/// Each object's verdicts over the repetitions, with its accuracy against its truth.
pub(super) fn candidate_results(
    ds: &Dataset,
    p: &Prepared,
    outcomes: &[RepOutcome],
    classes: &[String],
) -> Vec<CandidateResult> {
    ds.objects
        .iter()
        .enumerate()
        .map(|(o, obj)| {
            let js: Vec<&(u32, Judgement)> = outcomes.iter().map(|r| &r.judgements[o]).collect();
            let verdicts: Vec<bool> = outcomes.iter().map(|r| r.verdict.novel[o]).collect();
            let truth = p.truth[o];
            let correct = verdicts
                .iter()
                .filter(|&&v| v == (truth == Truth::Novel))
                .count();
            let (lo, hi) = wilson_ci95(correct, verdicts.len());
            CandidateResult {
                object: obj.name.clone(),
                truth,
                accuracy: correct as f64 / verdicts.len().max(1) as f64,
                ci95: [lo, hi],
                verdicts,
                dissimilarity: js.iter().map(|(_, j)| j.dissimilarity).collect(),
                outlier_ratio: js.iter().map(|(_, j)| j.outlier_ratio).collect(),
                statistic: outcomes.iter().map(|r| r.verdict.statistic[o]).collect(),
                most_similar: js
                    .iter()
                    .map(|(s, _)| classes[*s as usize].clone())
                    .collect(),
            }
        })
        .collect()
}

/// Accuracy per object of one rule's verdicts over the repetitions (`novel[rep][object]`),
/// their mean over `scored` and the Wilson interval of the scored ones pooled.
fn rule_accuracy(
    ds: &Dataset,
    p: &Prepared,
    novel: &[&[bool]],
    scored: &[String],
) -> (Vec<(String, f64)>, f64, [f64; 2]) {
    let (mut right, mut total) = (0, 0);
    let mut per = Vec::new();
    for (o, obj) in ds.objects.iter().enumerate() {
        let truth = p.truth[o] == Truth::Novel;
        let r = novel.iter().filter(|v| v[o] == truth).count();
        if scored.contains(&obj.name) {
            right += r;
            total += novel.len();
        }
        per.push((obj.name.clone(), r as f64 / novel.len().max(1) as f64));
    }
    let accs: Vec<f64> = per
        .iter()
        .filter(|(n, _)| scored.contains(n))
        .map(|x| x.1)
        .collect();
    let (lo, hi) = wilson_ci95(right, total);
    (per, mean(&accs), [lo, hi])
}

/// Every rule's results at its calibrated threshold.
pub(super) fn rule_results(
    ds: &Dataset,
    p: &Prepared,
    outcomes: &[RepOutcome],
    alpha: f64,
    scored: &[String],
) -> Vec<RuleResult> {
    DecisionRule::ALL
        .iter()
        .enumerate()
        .map(|(i, &rule)| {
            let novel: Vec<&[bool]> = outcomes.iter().map(|r| &r.rules[i].novel[..]).collect();
            let (accuracy, mean_accuracy, ci95) = rule_accuracy(ds, p, &novel, scored);
            RuleResult {
                rule,
                calibration: CalibrationResult {
                    alpha,
                    method: rule.calibration_method().to_owned(),
                    threshold_per_rep: outcomes.iter().map(|r| r.rules[i].threshold).collect(),
                },
                mean_accuracy,
                ci95,
                accuracy,
            }
        })
        .collect()
}

/// The dev-test confusion matrices of every repetition, summed.
pub(super) fn summed_confusion(outcomes: &[RepOutcome], n: usize) -> Vec<Vec<usize>> {
    let mut counts = vec![vec![0usize; n]; n];
    for r in outcomes {
        for (row, add) in counts.iter_mut().zip(&r.confusion) {
            for (c, a) in row.iter_mut().zip(add) {
                *c += a;
            }
        }
    }
    counts
}

/// Each OOD score's AUROC and FPR95, averaged over the repetitions where defined.
pub(super) fn ood_results(outcomes: &[RepOutcome]) -> Vec<(String, OodResult)> {
    SCORE_NAMES
        .iter()
        .enumerate()
        .map(|(k, name)| {
            (
                (*name).to_owned(),
                OodResult {
                    auroc: mean_some(outcomes.iter().map(|r| r.ood[k].0)),
                    fpr95: mean_some(outcomes.iter().map(|r| r.ood[k].1)),
                },
            )
        })
        .collect()
}

/// What the OOD scores count as positives and as negatives, in words.
pub(super) fn ood_sets(ds: &Dataset, p: &Prepared, classes: &[String]) -> (String, String) {
    let names = |keep: &dyn Fn(usize) -> bool| -> Vec<String> {
        ds.objects
            .iter()
            .enumerate()
            .filter(|(o, _)| keep(*o))
            .map(|(_, obj)| obj.name.clone())
            .collect()
    };
    let known_kind_candidates = names(&|o| !p.known_idx.contains(&o) && p.truth[o] == Truth::Known);
    let novel = names(&|o| p.truth[o] == Truth::Novel);
    let negatives = if known_kind_candidates.is_empty() {
        format!(
            "dev-test episodes of the known classes ({})",
            classes.join(", ")
        )
    } else {
        format!(
            "dev-test episodes of the known classes ({}) and all episodes of known-kind candidates ({})",
            classes.join(", "),
            known_kind_candidates.join(", ")
        )
    };
    let positives = if novel.is_empty() {
        "none (no candidate is novel)".to_owned()
    } else {
        format!(
            "all episodes of the truly novel candidates ({})",
            novel.join(", ")
        )
    };
    (positives, negatives)
}
