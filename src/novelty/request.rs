//! What a user asks of a novelty run: a dataset, one experiment of known classes or a
//! suite, and the run's settings. `stackplay novelty`, the novelty panel and window scripts
//! all build their experiments from it here, so one request gives the same experiments
//! whichever driver sends it.

use std::path::PathBuf;

use serde::Deserialize;

use super::experiment::{BatchPolicy, EncoderKind, ExperimentSpec, NoveltyError, Protocol};
use super::rule::{DecisionRule, ThresholdChoice};
use super::suite::Suite;
use crate::dataset::encode::FeatureSet;

/// A novelty run as asked for. In a window script every field but `dataset` may be left
/// out; the defaults are those of `stackplay novelty`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoveltyRequest {
    /// The dataset directory.
    pub dataset: PathBuf,
    /// Known classes of a single experiment (empty with `suite`).
    pub known: Vec<String>,
    /// A suite (a name in assets/suites/ or a suite file) instead of one experiment.
    pub suite: Option<String>,
    /// The single experiment's name.
    pub name: String,
    /// Features the classifier sees.
    pub features: FeatureSet,
    /// Repetitions.
    pub reps: usize,
    /// Threshold T: a number, or `"auto"` / `"auto:ALPHA"` to calibrate it on the known
    /// classes (`None`: the rule's default, see [`ThresholdChoice::default_for`]).
    pub threshold: Option<ThresholdChoice>,
    /// The statistic that decides the verdicts.
    pub rule: DecisionRule,
    /// Method variant.
    pub protocol: Protocol,
    /// The network that encodes the episodes.
    pub encoder: EncoderKind,
    /// Candidate batches.
    pub batch: BatchPolicy,
    /// Seed the repetitions' seeds derive from.
    pub seed: u64,
    /// Training epochs: the most each repetition trains.
    pub epochs: usize,
    /// Ends each repetition's training at the first epoch whose mean loss is at or below it.
    pub until_loss: Option<f32>,
    /// Objects averaged into the mean accuracy (empty: all).
    pub scored: Vec<String>,
    /// Threads (0 = all cores).
    pub threads: usize,
    /// Where results and embeddings are written (none: nowhere).
    pub out: Option<PathBuf>,
    /// Keep every episode's embedding (for `out`, a recording or the window's scatter).
    pub keep_embeddings: bool,
}

impl Default for NoveltyRequest {
    fn default() -> Self {
        let spec = ExperimentSpec::new("experiment", Vec::new(), FeatureSet::All);
        Self {
            dataset: PathBuf::new(),
            known: Vec::new(),
            suite: None,
            name: spec.name,
            features: spec.features,
            reps: spec.reps,
            threshold: None,
            rule: spec.rule,
            protocol: Protocol::default(),
            encoder: spec.encoder,
            batch: spec.batch,
            seed: spec.seed,
            epochs: spec.epochs,
            until_loss: spec.until_loss,
            scored: Vec::new(),
            threads: spec.threads,
            out: None,
            keep_embeddings: false,
        }
    }
}

impl NoveltyRequest {
    /// The experiments asked for, each checked, and the suite they come from. A request
    /// with neither known classes nor a suite is an error.
    pub fn specs(&self) -> Result<(Vec<ExperimentSpec>, Option<Suite>), NoveltyError> {
        let base = self.base_spec();
        let (specs, suite) = match &self.suite {
            Some(name) => {
                let suite = Suite::named(name)?;
                (suite.specs(&base), Some(suite))
            }
            None if self.known.is_empty() => return Err(NoveltyError::NoKnown),
            None => (vec![base], None),
        };
        specs.iter().try_for_each(ExperimentSpec::validate)?;
        Ok((specs, suite))
    }

    /// The single experiment, or the template a suite's experiments start from.
    fn base_spec(&self) -> ExperimentSpec {
        let mut base = ExperimentSpec::new(self.name.clone(), self.known.clone(), self.features);
        base.reps = self.reps;
        base.rule = self.rule;
        base.set_threshold(
            self.threshold
                .unwrap_or_else(|| ThresholdChoice::default_for(self.rule)),
        );
        base.protocol = self.protocol;
        base.encoder = self.encoder;
        base.batch = self.batch;
        base.seed = self.seed;
        base.epochs = self.epochs;
        base.until_loss = self.until_loss;
        base.threads = self.threads;
        base.keep_embeddings = self.keep_embeddings || self.out.is_some();
        base.scored = (!self.scored.is_empty()).then(|| self.scored.clone());
        base
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_gives_the_experiment_it_names_and_a_suite_its_entries() {
        let one = NoveltyRequest {
            known: vec!["cube".into(), "sphere".into()],
            reps: 3,
            seed: 9,
            ..Default::default()
        };
        let (specs, suite) = one.specs().expect("one experiment");
        assert!(suite.is_none());
        assert_eq!(specs.len(), 1);
        let s = &specs[0];
        assert_eq!((s.reps, s.seed, s.threshold, s.epochs), (3, 9, 25.0, 500));
        assert_eq!(s.known, ["cube", "sphere"]);
        let suite = NoveltyRequest {
            suite: Some("paper".into()),
            ..one.clone()
        };
        let (specs, from) = suite.specs().expect("the paper suite");
        let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C", "D", "E", "F", "G", "H"]);
        assert!(from.is_some() && specs.iter().all(|s| s.reps == 3 && s.seed == 9));
    }

    #[test]
    fn a_request_without_classes_or_with_an_impossible_setting_is_refused() {
        let none = NoveltyRequest::default();
        assert!(matches!(none.specs(), Err(NoveltyError::NoKnown)));
        let zero = NoveltyRequest {
            known: vec!["cube".into()],
            reps: 0,
            ..Default::default()
        };
        assert!(matches!(zero.specs(), Err(NoveltyError::Spec { .. })));
    }
}
