//! The experiment runner: per repetition train the classifier on the known classes,
//! evaluate it on their dev-test episodes and judge every object of the dataset.
//!
//! Splits per known class: training = its first `min over known classes of episodes - 10`
//! episodes (90 on dataset 122521), dev-test = its last 10 episodes. Training episodes are
//! stacked class by class in dataset order (as the notebooks do, which with in-order
//! batches of 100 and the last partial batch dropped means some episodes are never seen).

use std::path::Path;

use rayon::prelude::*;
use serde::{Serialize, Serializer, ser::SerializeMap};

use super::cnn::{CnnShape, HIDDEN, Outputs, argmax_rows, valid_loss_target};
use super::detect::{Judgement, judge_with_floor, majority};
pub use super::encoder::EncoderKind;
pub use super::error::NoveltyError;
use super::ood::{OodModel, SCORE_NAMES};
pub use super::protocol::Protocol;
pub use super::rule::{DEFAULT_THRESHOLD, DecisionRule, ThresholdChoice};
use crate::analysis::stats::{auroc, fpr_at_95_tpr, mean, wilson_ci95};
use crate::dataset::Dataset;
use crate::dataset::encode::{Encoded, FeatureSet, Standardizer, encode_episodes};
use crate::observe::{Observer, Report};

/// Dev-test episodes per known class (the last ones).
pub const DEV_EPISODES: usize = 10;

pub use crate::observe::reports::{EmbeddingRow, RepReport, RepVerdict, Truth};

mod files;
mod repetition;
mod result;

pub use files::{embeddings_csv, write_all_outputs, write_outputs};
pub(crate) use repetition::encode_objects;
use repetition::{RepOutcome, prepare, run_rep};
pub use result::{
    CalibrationResult, CandidateResult, Confusion, ExperimentResult, OodResult, RuleResult,
};
use result::{
    candidate_results, degenerate_classes, ood_results, ood_sets, rule_results, summed_confusion,
};

/// Which episodes form a candidate batch and the known reference set; written and read as
/// `"all"` or `"held-out"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case", try_from = "String")]
pub enum BatchPolicy {
    /// All episodes of the candidate and of the predicted class (the reference; needed on
    /// 122521, whose sphere has only 100 episodes).
    All,
    /// Only episodes unused in training (for datasets large enough).
    HeldOut,
}

impl TryFrom<String> for BatchPolicy {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for BatchPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "all" => Ok(BatchPolicy::All),
            "held-out" => Ok(BatchPolicy::HeldOut),
            _ => Err(format!("unknown batch policy {s:?} (all | held-out)")),
        }
    }
}

/// One experiment to run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentSpec {
    /// Name shown in reports.
    pub name: String,
    /// Known classes (object names of the dataset).
    pub known: Vec<String>,
    /// Features the classifier sees.
    pub features: FeatureSet,
    /// Repetitions (each a freshly initialised classifier).
    pub reps: usize,
    /// Threshold T, where it is fixed (`calibration` is `None`).
    pub threshold: f64,
    /// With `Some(alpha)` (`--threshold auto:ALPHA`), T is calibrated in each repetition
    /// on the known classes alone (see [`super::rule`]) instead of fixed.
    pub calibration: Option<f64>,
    /// The statistic that decides the verdicts (the paper's D unless told).
    pub rule: DecisionRule,
    /// Method variant.
    pub protocol: Protocol,
    /// The network that encodes the episodes (the paper's CNN unless told).
    pub encoder: EncoderKind,
    /// Batch policy.
    pub batch: BatchPolicy,
    /// Seed from which each repetition's seed is derived.
    pub seed: u64,
    /// Training epochs (500): the most each repetition trains.
    pub epochs: usize,
    /// Ends a repetition's training after the first epoch whose mean loss is at or below
    /// this (`None`, the default: every one of `epochs`).
    pub until_loss: Option<f32>,
    /// Objects averaged into `mean_accuracy` (`None`: every object of the dataset).
    pub scored: Option<Vec<String>>,
    /// Threads (0 = all cores); repetitions run in parallel on them.
    #[serde(skip)]
    pub threads: usize,
    /// Keep the novelty test's embeddings of every episode (for `--out`).
    #[serde(skip)]
    pub keep_embeddings: bool,
}

impl ExperimentSpec {
    /// An experiment with the reference defaults: 10 repetitions, T = 25, seed 0, 500 epochs.
    pub fn new(name: impl Into<String>, known: Vec<String>, features: FeatureSet) -> Self {
        Self {
            name: name.into(),
            known,
            features,
            reps: 10,
            threshold: DEFAULT_THRESHOLD,
            calibration: None,
            rule: DecisionRule::Paper,
            protocol: Protocol::Reference,
            encoder: EncoderKind::Cnn,
            batch: BatchPolicy::All,
            seed: 0,
            epochs: 500,
            until_loss: None,
            scored: None,
            threads: 0,
            keep_embeddings: false,
        }
    }

    /// Errors on settings that cannot give a result: no repetitions or epochs, or a
    /// threshold that is not a finite number >= 0.
    pub fn validate(&self) -> Result<(), NoveltyError> {
        let bad = |what: String| {
            Err(NoveltyError::Spec {
                name: self.name.clone(),
                what,
            })
        };
        if self.reps == 0 || self.epochs == 0 {
            return bad(format!(
                "{} repetitions of {} epochs: both must be at least 1",
                self.reps, self.epochs
            ));
        }
        if let Some(l) = self.until_loss.filter(|&l| !valid_loss_target(l)) {
            return bad(format!(
                "training until loss {l}: expected a finite number > 0"
            ));
        }
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return bad(format!(
                "threshold {}: expected a finite number >= 0",
                self.threshold
            ));
        }
        if let Some(a) = self.calibration.filter(|a| !(*a > 0.0 && *a < 1.0)) {
            return bad(format!(
                "calibration share {a}: expected a number strictly between 0 and 1"
            ));
        }
        Ok(())
    }

    /// The threshold as asked for.
    pub fn threshold_choice(&self) -> ThresholdChoice {
        match self.calibration {
            Some(alpha) => ThresholdChoice::Auto { alpha },
            None => ThresholdChoice::Fixed(self.threshold),
        }
    }

    /// Sets the threshold as asked for (a fixed T, or a calibration).
    pub fn set_threshold(&mut self, choice: ThresholdChoice) {
        match choice {
            ThresholdChoice::Fixed(t) => {
                self.threshold = t;
                self.calibration = None;
            }
            ThresholdChoice::Auto { alpha } => self.calibration = Some(alpha),
        }
    }
}

/// Runs one experiment, reporting every CNN epoch and every finished repetition to
/// `observer` (from the worker threads); a stop request ends it with [`NoveltyError::Stopped`].
pub fn run_experiment(
    ds: &Dataset,
    spec: &ExperimentSpec,
    observer: &dyn Observer,
) -> Result<ExperimentResult, NoveltyError> {
    let p = prepare(ds, spec)?;
    let outcomes: Vec<RepOutcome> = super::cnn::with_threads(spec.threads, || {
        (0..spec.reps)
            .into_par_iter()
            .map(|rep| run_rep(ds, spec, &p, rep, observer))
            .collect::<Result<Vec<_>, _>>()
    })
    .map_err(|e| NoveltyError::Threads(e.to_string()))??;
    let classes: Vec<String> = p
        .known_idx
        .iter()
        .map(|&i| ds.objects[i].name.clone())
        .collect();
    let candidates = candidate_results(ds, &p, &outcomes, &classes);
    let scored: Vec<String> = spec
        .scored
        .clone()
        .unwrap_or_else(|| ds.objects.iter().map(|o| o.name.clone()).collect());
    let mean_accuracy = mean(
        &candidates
            .iter()
            .filter(|c| scored.contains(&c.object))
            .map(|c| c.accuracy)
            .collect::<Vec<_>>(),
    );
    let counts = summed_confusion(&outcomes, classes.len());
    let dev_correct: usize = outcomes.iter().map(|r| r.dev_correct).sum();
    let dev_total: usize = outcomes.iter().map(|r| r.dev_total).sum();
    let (ood_positives, ood_negatives) = ood_sets(ds, &p, &classes);
    let alpha = spec.calibration.unwrap_or(super::rule::DEFAULT_ALPHA);
    let rules = rule_results(ds, &p, &outcomes, alpha, &scored);
    let calibration = spec.calibration.and_then(|_| {
        rules
            .iter()
            .find(|r| r.rule == spec.rule)
            .map(|r| r.calibration.clone())
    });
    let threshold = calibration
        .as_ref()
        .map_or(spec.threshold, |c| mean(&c.threshold_per_rep));
    Ok(ExperimentResult {
        name: spec.name.clone(),
        known: classes.clone(),
        features: spec.features,
        reps: spec.reps,
        threshold,
        calibration,
        rule: spec.rule,
        rules,
        protocol: spec.protocol,
        encoder: spec.encoder,
        batch: spec.batch,
        seed: spec.seed,
        candidates,
        scored,
        mean_accuracy,
        dev_accuracy: dev_correct as f64 / dev_total.max(1) as f64,
        dev_accuracy_per_rep: outcomes
            .iter()
            .map(|r| r.dev_correct as f64 / r.dev_total.max(1) as f64)
            .collect(),
        epochs: spec.epochs,
        epochs_per_rep: outcomes.iter().map(|r| r.epochs).collect(),
        degenerate: degenerate_classes(&outcomes, &classes),
        confusion: Confusion { classes, counts },
        ood: ood_results(&outcomes),
        mahalanobis_identity_reps: outcomes.iter().filter(|r| r.mahalanobis_identity).count(),
        ood_positives,
        ood_negatives,
        embeddings: outcomes.into_iter().flat_map(|r| r.embeddings).collect(),
        objects: ds.objects.iter().map(|o| o.name.clone()).collect(),
    })
}

/// Runs `specs` in order on `ds`, handing each result to `each` as it is done (a recorder
/// logs it, a panel shows it). Ends at the first failure, naming the experiment; a stop
/// request ends it with [`NoveltyError::Stopped`].
pub fn run_experiments(
    ds: &Dataset,
    specs: &[ExperimentSpec],
    observer: &dyn Observer,
    mut each: impl FnMut(&ExperimentResult),
) -> Result<Vec<ExperimentResult>, NoveltyError> {
    // all checked before the first one runs for minutes
    specs.iter().try_for_each(ExperimentSpec::validate)?;
    let mut results = Vec::with_capacity(specs.len());
    for spec in specs {
        let r = run_experiment(ds, spec, observer).map_err(|source| match source {
            NoveltyError::Stopped => NoveltyError::Stopped,
            source => NoveltyError::Experiment {
                name: spec.name.clone(),
                source: Box::new(source),
            },
        })?;
        each(&r);
        results.push(r);
    }
    Ok(results)
}
