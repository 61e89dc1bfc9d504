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
use super::encode::{EncodeError, Encoded, FeatureSet, Standardizer, encode_episodes};
use super::ood::{OodModel, SCORE_NAMES};
use crate::analysis::stats::{auroc, fpr_at_95_tpr, mean, wilson_ci95};
use crate::dataset::{Dataset, DatasetError};
use crate::observe::{Observer, Report};

/// The paper's threshold T on D.
pub const DEFAULT_THRESHOLD: f64 = 25.0;
/// Dev-test episodes per known class (the last ones).
pub const DEV_EPISODES: usize = 10;

/// Which variant of the method to run (see `DESIGN.md`, "Where the paper's text and its
/// reference notebooks differ").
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
        match s {
            "reference" => Ok(Protocol::Reference),
            "paper" => Ok(Protocol::Paper),
            "robust" => Ok(Protocol::Robust),
            _ => Err(format!(
                "unknown protocol {s:?} (reference | paper | robust)"
            )),
        }
    }
}

/// Which episodes form a candidate batch and the known reference set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BatchPolicy {
    /// All episodes of the candidate and of the predicted class (the reference; needed on
    /// 122521, whose sphere has only 100 episodes).
    All,
    /// Only episodes unused in training (for datasets large enough).
    HeldOut,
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
    /// Threshold T on D.
    pub threshold: f64,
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
        Ok(())
    }
}

/// Experiment errors.
#[derive(Debug, thiserror::Error)]
pub enum NoveltyError {
    /// Reading the dataset failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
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

/// Ground truth of a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Truth {
    /// Its kind is not among the known classes.
    Novel,
    /// Its kind is a known class (a small cube is a cube).
    Known,
}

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

/// Dev-test confusion matrix summed over repetitions (rows: true class, columns: predicted).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Confusion {
    /// Class names in index order.
    pub classes: Vec<String>,
    /// Counts.
    pub counts: Vec<Vec<usize>>,
}

/// One embedding row for the `--out` CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct EmbeddingRow {
    /// Repetition index.
    pub repetition: usize,
    /// Object index in the dataset.
    pub object: usize,
    /// Episode number.
    pub episode: u32,
    /// The 64 values.
    pub values: Vec<f32>,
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
    /// Threshold T.
    pub threshold: f64,
    /// Protocol.
    pub protocol: Protocol,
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

/// Per-repetition outcome.
/// One repetition's verdict on one object.
#[derive(Debug, Clone, PartialEq)]
pub struct RepVerdict {
    /// Object name.
    pub object: String,
    /// The known class its batch was most like.
    pub most_similar: String,
    /// Whether it was judged novel.
    pub novel: bool,
    /// Whether it truly is novel (its kind is not a known class).
    pub truth: Truth,
    /// D (NaN where undefined).
    pub dissimilarity: f64,
}

/// What a finished repetition reports as it finishes: verdicts, dev-test results and the
/// embeddings the novelty test used.
#[derive(Debug, Clone)]
pub struct RepReport<'a> {
    /// Experiment name.
    pub experiment: &'a str,
    /// Repetition index.
    pub rep: usize,
    /// Repetitions in all.
    pub reps: usize,
    /// Object names in dataset order (the embedding rows index them).
    pub objects: Vec<String>,
    /// Known classes (the confusion matrix's order).
    pub classes: Vec<String>,
    /// Per object, in dataset order.
    pub verdicts: Vec<RepVerdict>,
    /// Dev-test accuracy of this repetition.
    pub dev_accuracy: f64,
    /// Dev-test confusion (rows: true class, columns: predicted).
    pub confusion: &'a [Vec<usize>],
    /// Embeddings of every object's test batch.
    pub embeddings: &'a [EmbeddingRow],
}

struct RepOutcome {
    epochs: usize,
    dev_correct: usize,
    dev_total: usize,
    confusion: Vec<Vec<usize>>,
    judgements: Vec<(u32, Judgement)>,
    ood: OodPairs,
    mahalanobis_identity: bool,
    embeddings: Vec<EmbeddingRow>,
}

/// Prepared, repetition-independent inputs.
struct Prepared {
    known_idx: Vec<usize>,
    encoded: Vec<Encoded>,
    standardized: Vec<Encoded>,
    train: Encoded,
    labels: Vec<u32>,
    dev: Encoded,
    dev_labels: Vec<u32>,
    train_eps: usize,
    truth: Vec<Truth>,
    shape: CnnShape,
}

fn prepare(ds: &Dataset, spec: &ExperimentSpec) -> Result<Prepared, NoveltyError> {
    spec.validate()?;
    let known_idx = known_indices(ds, spec)?;
    let encoded = ds
        .objects
        .iter()
        .map(|o| {
            encode_episodes(&o.records, spec.features).map_err(|source| NoveltyError::Encode {
                object: o.name.clone(),
                source,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let train_eps = training_episodes(ds, &encoded, &known_idx)?;
    let part = |range: &dyn Fn(usize) -> std::ops::Range<usize>| {
        let parts: Vec<Encoded> = known_idx
            .iter()
            .map(|&i| encoded[i].slice(range(encoded[i].len())))
            .collect();
        Encoded::concat(&parts.iter().collect::<Vec<_>>())
    };
    let train_raw = part(&|_| 0..train_eps);
    let dev_raw = part(&|n| n - DEV_EPISODES..n);
    let class_labels = |per_class: usize| -> Vec<u32> {
        (0..known_idx.len() as u32)
            .flat_map(|c| std::iter::repeat_n(c, per_class))
            .collect()
    };
    let std = Standardizer::fit(&train_raw);
    let known_kinds: Vec<&str> = known_idx.iter().map(|&i| ds.objects[i].kind()).collect();
    let truth = ds
        .objects
        .iter()
        .map(|o| {
            if known_kinds.contains(&o.kind()) {
                Truth::Known
            } else {
                Truth::Novel
            }
        })
        .collect();
    let shape = CnnShape::new(train_raw.width, spec.features.len(), known_idx.len())?;
    Ok(Prepared {
        standardized: encoded.iter().map(|e| std.apply(e)).collect(),
        train: std.apply(&train_raw),
        dev: std.apply(&dev_raw),
        labels: class_labels(train_eps),
        dev_labels: class_labels(DEV_EPISODES),
        known_idx,
        encoded,
        train_eps,
        truth,
        shape,
    })
}

/// The dataset indices of the known classes, sorted and without repeats; every known and
/// scored name must be one of the dataset's objects.
fn known_indices(ds: &Dataset, spec: &ExperimentSpec) -> Result<Vec<usize>, NoveltyError> {
    let unknown = |name: &str| NoveltyError::UnknownObject {
        name: name.to_owned(),
        available: ds.object_names().join(", "),
    };
    let mut known_idx = Vec::new();
    for k in &spec.known {
        let i = ds
            .objects
            .iter()
            .position(|o| &o.name == k)
            .ok_or_else(|| unknown(k))?;
        if !known_idx.contains(&i) {
            known_idx.push(i);
        }
    }
    if known_idx.is_empty() {
        return Err(NoveltyError::NoKnown);
    }
    known_idx.sort_unstable();
    if let Some(s) = spec
        .scored
        .iter()
        .flatten()
        .find(|s| ds.object(s).is_none())
    {
        return Err(unknown(s));
    }
    Ok(known_idx)
}

/// Training episodes per known class: the smallest known class's episodes less the
/// [`DEV_EPISODES`] held out for the dev test, of which there must be at least one.
fn training_episodes(
    ds: &Dataset,
    encoded: &[Encoded],
    known_idx: &[usize],
) -> Result<usize, NoveltyError> {
    let Some(&fewest) = known_idx.iter().min_by_key(|&&i| encoded[i].len()) else {
        return Err(NoveltyError::NoKnown);
    };
    let min_eps = encoded[fewest].len();
    if min_eps <= DEV_EPISODES {
        return Err(NoveltyError::TooFewEpisodes {
            object: ds.objects[fewest].name.clone(),
            episodes: min_eps,
            needed: DEV_EPISODES + 1,
        });
    }
    Ok(min_eps - DEV_EPISODES)
}

fn rows(x: &[f32], dim: usize, range: std::ops::Range<usize>) -> &[f32] {
    &x[range.start * dim..range.end * dim]
}

/// The dev-test confusion matrix (rows: truth, columns: prediction).
fn dev_confusion(truth: &[u32], predicted: &[u32], classes: usize) -> Vec<Vec<usize>> {
    let mut confusion = vec![vec![0usize; classes]; classes];
    for (&t, &y) in truth.iter().zip(predicted) {
        confusion[t as usize][y as usize] += 1;
    }
    confusion
}

/// AUROC and FPR95 of each OOD score, in the order of [`SCORE_NAMES`] (`None` where undefined).
type OodPairs = Vec<(Option<f64>, Option<f64>)>;

/// Each OOD score's AUROC and FPR95 on standardized inputs: the known classes' dev-test
/// episodes and the known-kind candidates against the truly novel candidates.
fn ood_scores(
    cnn: &Cnn,
    p: &Prepared,
    std_out: &[Outputs],
) -> Result<(OodPairs, OodModel), NoveltyError> {
    let classes = p.known_idx.len();
    let train_out = cnn.outputs(&p.train)?;
    let model = OodModel::fit(&train_out.embeddings, &p.labels, HIDDEN, classes);
    let dev_out = cnn.outputs(&p.dev)?;
    let mut neg = model.scores(&dev_out.embeddings, &dev_out.logits, classes);
    let mut pos: [Vec<f64>; 4] = Default::default();
    for (o, out) in std_out.iter().enumerate() {
        if p.known_idx.contains(&o) {
            continue;
        }
        let sc = model.scores(&out.embeddings, &out.logits, classes);
        let target = if p.truth[o] == Truth::Novel {
            &mut pos
        } else {
            &mut neg
        };
        for (t, s) in target.iter_mut().zip(sc) {
            t.extend(s);
        }
    }
    let ood = (0..SCORE_NAMES.len())
        .map(|k| (auroc(&pos[k], &neg[k]), fpr_at_95_tpr(&pos[k], &neg[k])))
        .collect();
    Ok((ood, model))
}

fn run_rep(
    ds: &Dataset,
    spec: &ExperimentSpec,
    p: &Prepared,
    rep: usize,
    observer: &dyn Observer,
) -> Result<RepOutcome, NoveltyError> {
    if observer.should_stop() {
        return Err(NoveltyError::Stopped);
    }
    let (cnn, epochs) = train_rep(spec, p, rep, observer)?;
    let dev_pred = cnn.predict(&p.dev)?;
    let dev_correct = p
        .dev_labels
        .iter()
        .zip(&dev_pred)
        .filter(|(a, b)| a == b)
        .count();
    let out = RepOutputs::of(&cnn, spec, p)?;
    let (ood, model) = ood_scores(&cnn, p, &out.standardized)?;
    let mut outcome = RepOutcome {
        epochs,
        dev_correct,
        dev_total: dev_pred.len(),
        confusion: dev_confusion(&p.dev_labels, &dev_pred, p.known_idx.len()),
        judgements: out.judgements(spec, p),
        ood,
        mahalanobis_identity: model.identity_fallback,
        embeddings: out.embedding_rows(p, rep),
    };
    observer.report(&Report::NoveltyRep(&rep_report(ds, spec, p, rep, &outcome)));
    if !spec.keep_embeddings {
        outcome.embeddings.clear();
    }
    Ok(outcome)
}

/// Trains one repetition's classifier (seeded by the experiment's seed and the repetition),
/// reporting each epoch; the classifier and the epochs it trained.
fn train_rep(
    spec: &ExperimentSpec,
    p: &Prepared,
    rep: usize,
    observer: &dyn Observer,
) -> Result<(Cnn, usize), NoveltyError> {
    let seed = crate::seeds::episode_seed(spec.seed, rep as u64);
    let mut cnn = Cnn::new(p.shape, spec.protocol.activation(), seed)?;
    let cfg = TrainConfig {
        until_loss: spec.until_loss,
        ..spec.protocol.train_config(spec.epochs)
    };
    let trace = cnn.train(&p.train, &p.labels, &cfg, seed, |epoch, loss| {
        observer.report(&Report::CnnEpoch {
            experiment: &spec.name,
            rep,
            epoch,
            epochs: spec.epochs,
            loss,
            units: if cfg.stops_at(loss) {
                spec.epochs - epoch
            } else {
                1
            },
        })
    })?;
    Ok((cnn, trace.len()))
}

/// One repetition's classifier outputs on every object: of the standardized inputs (votes,
/// OOD scores), and of the raw ones where the protocol takes its test embeddings there.
struct RepOutputs {
    standardized: Vec<Outputs>,
    raw: Option<Vec<Outputs>>,
}

impl RepOutputs {
    fn of(cnn: &Cnn, spec: &ExperimentSpec, p: &Prepared) -> Result<Self, NoveltyError> {
        let all = |inputs: &[Encoded]| -> Result<Vec<Outputs>, NoveltyError> {
            Ok(inputs
                .iter()
                .map(|e| cnn.outputs(e))
                .collect::<Result<_, _>>()?)
        };
        Ok(Self {
            standardized: all(&p.standardized)?,
            raw: if spec.protocol.embeddings_from_raw() {
                Some(all(&p.encoded)?)
            } else {
                None
            },
        })
    }

    /// The embeddings the novelty test uses for object `o`.
    fn test_embeddings(&self, o: usize) -> &[f32] {
        match &self.raw {
            Some(r) => &r[o].embeddings,
            None => &self.standardized[o].embeddings,
        }
    }

    /// Per object, the known class its batch votes for and the test against that class.
    fn judgements(&self, spec: &ExperimentSpec, p: &Prepared) -> Vec<(u32, Judgement)> {
        let classes = p.known_idx.len();
        let params = spec.protocol.params(spec.threshold);
        let batch = |o: usize| batch_range(spec, p, o);
        let floor = known_spread(p, &|o| self.test_embeddings(o), &batch);
        self.standardized
            .iter()
            .enumerate()
            .map(|(o, out)| {
                let votes = argmax_rows(rows(&out.logits, classes, batch(o)), classes);
                let s = majority(&votes, classes);
                let so = p.known_idx[s as usize];
                let j = judge_with_floor(
                    rows(self.test_embeddings(so), HIDDEN, batch(so)),
                    rows(self.test_embeddings(o), HIDDEN, batch(o)),
                    HIDDEN,
                    &params,
                    Some(&floor),
                );
                (s, j)
            })
            .collect()
    }

    /// Every episode's test embedding, for the embeddings file and the panels' scatter.
    fn embedding_rows(&self, p: &Prepared, rep: usize) -> Vec<EmbeddingRow> {
        (0..p.encoded.len())
            .flat_map(|o| {
                self.test_embeddings(o)
                    .chunks(HIDDEN)
                    .enumerate()
                    .map(move |(i, v)| EmbeddingRow {
                        repetition: rep,
                        object: o,
                        episode: p.encoded[o].episodes[i],
                        values: v.to_vec(),
                    })
            })
            .collect()
    }
}

/// The episodes of object `o` that make its batch: all of them, or with `--batch held-out`
/// only those a known class did not train on.
fn batch_range(spec: &ExperimentSpec, p: &Prepared, o: usize) -> std::ops::Range<usize> {
    let n = p.encoded[o].len();
    match spec.batch {
        BatchPolicy::HeldOut if p.known_idx.contains(&o) => p.train_eps..n,
        _ => 0..n,
    }
}

/// The known classes' mean within-class spread of the test embeddings (per dimension).
fn known_spread<'e>(
    p: &Prepared,
    test_emb: &impl Fn(usize) -> &'e [f32],
    batch_range: &impl Fn(usize) -> std::ops::Range<usize>,
) -> Vec<f64> {
    let mut floor = vec![0.0; HIDDEN];
    for &k in &p.known_idx {
        let sd = super::detect::spread(rows(test_emb(k), HIDDEN, batch_range(k)), HIDDEN);
        for (f, s) in floor.iter_mut().zip(sd) {
            *f += s / p.known_idx.len() as f64;
        }
    }
    floor
}

fn rep_report<'a>(
    ds: &Dataset,
    spec: &'a ExperimentSpec,
    p: &Prepared,
    rep: usize,
    r: &'a RepOutcome,
) -> RepReport<'a> {
    let classes: Vec<String> = p
        .known_idx
        .iter()
        .map(|&i| ds.objects[i].name.clone())
        .collect();
    let verdicts = ds
        .objects
        .iter()
        .zip(&r.judgements)
        .zip(&p.truth)
        .map(|((o, (s, j)), truth)| RepVerdict {
            object: o.name.clone(),
            most_similar: classes[*s as usize].clone(),
            novel: j.novel,
            truth: *truth,
            dissimilarity: j.dissimilarity,
        })
        .collect();
    RepReport {
        experiment: &spec.name,
        rep,
        reps: spec.reps,
        objects: ds.objects.iter().map(|o| o.name.clone()).collect(),
        classes,
        verdicts,
        dev_accuracy: r.dev_correct as f64 / r.dev_total.max(1) as f64,
        confusion: &r.confusion,
        embeddings: &r.embeddings,
    }
}

fn degenerate_classes(outcomes: &[RepOutcome], classes: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (s, j) in outcomes.iter().flat_map(|r| &r.judgements) {
        let name = &classes[*s as usize];
        if j.degenerate.is_some() && !out.contains(name) {
            out.push(name.clone());
        }
    }
    out
}

fn mean_some(xs: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = xs.flatten().collect();
    (!v.is_empty()).then(|| mean(&v))
}

/// Each object's verdicts over the repetitions, with its accuracy against its truth.
fn candidate_results(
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
            let verdicts: Vec<bool> = js.iter().map(|(_, j)| j.novel).collect();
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
                most_similar: js
                    .iter()
                    .map(|(s, _)| classes[*s as usize].clone())
                    .collect(),
            }
        })
        .collect()
}

/// The dev-test confusion matrices of every repetition, summed.
fn summed_confusion(outcomes: &[RepOutcome], n: usize) -> Vec<Vec<usize>> {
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
fn ood_results(outcomes: &[RepOutcome]) -> Vec<(String, OodResult)> {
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
fn ood_sets(ds: &Dataset, p: &Prepared, classes: &[String]) -> (String, String) {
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
    Ok(ExperimentResult {
        name: spec.name.clone(),
        known: classes.clone(),
        features: spec.features,
        reps: spec.reps,
        threshold: spec.threshold,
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

/// Writes every result's outputs into `dir` (see [`write_outputs`]) once all are made,
/// so a run stopped half-way leaves none.
pub fn write_all_outputs(results: &[ExperimentResult], dir: &Path) -> Result<(), NoveltyError> {
    results.iter().try_for_each(|r| write_outputs(r, dir))
}

/// The embeddings as CSV text: `repetition,object,episode,e0..e63`.
pub fn embeddings_csv(result: &ExperimentResult) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("repetition,object,episode");
    for i in 0..HIDDEN {
        let _ = write!(s, ",e{i}");
    }
    s.push('\n');
    for r in &result.embeddings {
        let name = result.objects.get(r.object).map_or("", String::as_str);
        let _ = write!(s, "{},{},{}", r.repetition, name, r.episode);
        for v in &r.values {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

/// Writes `<dir>/<name>-embeddings.csv` and `<dir>/<name>.json` atomically.
pub fn write_outputs(result: &ExperimentResult, dir: &Path) -> Result<(), NoveltyError> {
    let stem = crate::dataset::io::sanitize(&result.name);
    let csv_path = dir.join(format!("{stem}-embeddings.csv"));
    let json_path = dir.join(format!("{stem}.json"));
    // both are made before either is written, so a failure leaves neither
    let json = serde_json::to_string_pretty(result).map_err(|e| NoveltyError::Json {
        path: json_path.clone(),
        msg: e.to_string(),
    })?;
    let csv = embeddings_csv(result);
    for (path, text) in [(csv_path, csv), (json_path, json)] {
        crate::fsutil::write_file_atomic(&path, text.as_bytes())
            .map_err(|source| NoveltyError::Io { path, source })?;
    }
    Ok(())
}
