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

use super::cnn::{
    Activation, AdamConfig, Cnn, CnnError, CnnShape, HIDDEN, Outputs, TrainConfig, argmax_rows,
    valid_loss_target,
};
use super::detect::{Judgement, NoveltyParams, judge_with_floor, majority};
use super::ood::{OodModel, SCORE_NAMES};
pub use super::rule::{DecisionRule, ThresholdChoice};
use crate::analysis::stats::{auroc, fpr_at_95_tpr, mean, wilson_ci95};
use crate::dataset::encode::{EncodeError, Encoded, FeatureSet, Standardizer, encode_episodes};
use crate::dataset::{Dataset, DatasetError};
use crate::observe::{Observer, Report};

/// The paper's threshold T on D.
pub const DEFAULT_THRESHOLD: f64 = 25.0;
/// Dev-test episodes per known class (the last ones).
pub const DEV_EPISODES: usize = 10;

pub use crate::observe::reports::{EmbeddingRow, RepReport, RepVerdict, Truth};

mod files;
mod repetition;
mod result;

pub use files::{embeddings_csv, write_all_outputs, write_outputs};
use repetition::{RepOutcome, prepare, run_rep};
pub use result::{
    CalibrationResult, CandidateResult, Confusion, ExperimentResult, OodResult, RuleResult,
};
use result::{
    candidate_results, degenerate_classes, ood_results, ood_sets, rule_results, summed_confusion,
};

/// Which variant of the method to run (docs/novelty.md, "Protocols": where the paper's
/// text and its reference notebooks differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum Protocol {
    /// The notebooks: tanh, batches of 100 in order (last partial dropped), embeddings of
    /// the raw inputs (votes from standardized ones), undefined z-scores drop outliers,
    /// `D = OR x cos / base x sum rho_S`.
    Reference,
    /// The paper's text: ReLU, shuffled batches of 10 episodes, standardized inputs for
    /// votes and embeddings, outliers kept when z is undefined, `D = OR x cos / (base x sum rho_S)`.
    Paper,
    /// The notebooks' method, their training included, with a remedy for degenerate known
    /// classes: a class whose embeddings have no spread takes the known classes' mean
    /// within-class spread, and one without outliers the smallest outlier mass it could
    /// have shown; each case is reported as `degenerate`.
    Robust,
}

impl Protocol {
    /// Every protocol, in the order the window offers them.
    pub const ALL: [Protocol; 3] = [Protocol::Reference, Protocol::Paper, Protocol::Robust];

    /// Its name in files, on the command line and in window scripts.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Reference => "reference",
            Protocol::Paper => "paper",
            Protocol::Robust => "robust",
        }
    }

    /// Hidden activation.
    pub fn activation(self) -> Activation {
        match self {
            Protocol::Reference | Protocol::Robust => Activation::Tanh,
            Protocol::Paper => Activation::Relu,
        }
    }

    /// Training configuration for `epochs` epochs.
    pub fn train_config(self, epochs: usize) -> TrainConfig {
        match self {
            // The robust protocol keeps the notebooks' fixed order, in which the last known
            // classes are partly trained (the last partial batch is dropped): with every
            // class fully trained (batches shuffled every epoch) the embedding moved the
            // cylinder onto the cube (novel in A of the VoxSim logs in 1 of 10 repetitions
            // instead of 9, in C of the judged scene's accurate evaluation in 6 instead of
            // 10; README, "Fidelity to VoxSim").
            Protocol::Reference | Protocol::Robust => TrainConfig {
                epochs,
                ..TrainConfig::default()
            },
            Protocol::Paper => TrainConfig {
                epochs,
                batch_size: 10,
                shuffle: true,
                adam: AdamConfig::default(),
                until_loss: None,
            },
        }
    }

    /// Whether the novelty test's embeddings come from the raw (unstandardized) inputs.
    pub fn embeddings_from_raw(self) -> bool {
        matches!(self, Protocol::Reference | Protocol::Robust)
    }

    /// The novelty test's parameters with threshold `t`.
    pub fn params(self, t: f64) -> NoveltyParams {
        match self {
            Protocol::Reference => NoveltyParams::reference(t),
            Protocol::Paper => NoveltyParams::paper(t),
            Protocol::Robust => NoveltyParams::robust(t),
        }
    }
}

impl TryFrom<String> for Protocol {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown protocol {s:?} (reference | paper | robust)"))
    }
}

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

/// Experiment errors.
#[derive(Debug, thiserror::Error)]
pub enum NoveltyError {
    /// Reading the dataset failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// A suite file that cannot be read or is not a suite.
    #[error(transparent)]
    Suite(#[from] crate::error::ConfigError),
    /// A name that is not an object of the dataset.
    #[error("no object {name:?} in the dataset (objects: {available})")]
    UnknownObject { name: String, available: String },
    /// No known class given.
    #[error("at least one known class is needed")]
    NoKnown,
    /// An object's episodes cannot be encoded.
    #[error("object {object}: {source}")]
    Encode {
        object: String,
        #[source]
        source: EncodeError,
    },
    /// A known class has too few episodes for training plus dev-test.
    #[error("known class {object} has {episodes} episodes; at least {needed} are needed")]
    TooFewEpisodes {
        object: String,
        episodes: usize,
        needed: usize,
    },
    /// The classifier failed.
    #[error(transparent)]
    Cnn(#[from] CnnError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Threads(String),
    /// Settings that cannot give a result (see [`ExperimentSpec::validate`]).
    #[error("experiment {name:?}: {what}")]
    Spec { name: String, what: String },
    /// The observer asked to stop; nothing was written.
    #[error("stopped on request")]
    Stopped,
    /// An experiment of a run of several failed.
    #[error("experiment {name:?}: {source}")]
    Experiment {
        name: String,
        #[source]
        source: Box<NoveltyError>,
    },
    /// The results could not be written as JSON (nothing was written).
    #[error("{}: cannot write the results as JSON: {msg}", path.display())]
    Json {
        path: std::path::PathBuf,
        msg: String,
    },
    /// Writing an output file failed.
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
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
