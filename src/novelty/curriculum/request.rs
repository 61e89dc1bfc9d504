//! What a user asks of a curriculum: a dataset, the start classes, the orders as text and
//! the run's settings. `stackplay curriculum`, the novelty panel's curriculum tab and window
//! scripts all build their run from it here, and write its result with [`write_result`].

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{CurriculumResult, CurriculumSpec, Strategy, orders_named};
use crate::dataset::Dataset;
use crate::dataset::encode::FeatureSet;
use crate::novelty::encoder::EncoderKind;
use crate::novelty::experiment::{DEFAULT_THRESHOLD, NoveltyError, Protocol};
use crate::novelty::rule::ThresholdChoice;

/// The file a curriculum's result is written to, in its output directory.
pub const RESULT_FILE: &str = "curriculum.json";

/// A curriculum as asked for. In a window script every field but `dataset`, `start` and
/// `order` may be left out; the defaults are those of `stackplay curriculum`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CurriculumRequest {
    /// The dataset directory.
    pub dataset: PathBuf,
    /// The classes known at the start.
    pub start: Vec<String>,
    /// `all` (every order of the other objects) or one comma-separated order.
    pub order: String,
    /// What happens to a class that is found.
    pub strategy: Strategy,
    /// Threshold T: a number, or `"auto"` / `"auto:ALPHA"` (`None`: T = 25).
    pub threshold: Option<ThresholdChoice>,
    /// Features the classifier sees.
    pub features: FeatureSet,
    /// Method variant.
    pub protocol: Protocol,
    /// The network that encodes the episodes.
    pub encoder: EncoderKind,
    /// Repetitions of every order.
    pub reps: usize,
    /// Seed the repetitions' seeds derive from.
    pub seed: u64,
    /// Training epochs of every stage, at most.
    pub epochs: usize,
    /// Ends each stage's training at the first epoch whose mean loss is at or below it.
    pub until_loss: Option<f32>,
    /// Threads (0 = all cores).
    pub threads: usize,
    /// Where [`RESULT_FILE`] is written (none: nowhere).
    pub out: Option<PathBuf>,
}

impl Default for CurriculumRequest {
    fn default() -> Self {
        Self {
            dataset: PathBuf::new(),
            start: Vec::new(),
            order: "all".to_owned(),
            strategy: Strategy::Finetune,
            threshold: None,
            features: FeatureSet::All,
            protocol: Protocol::default(),
            encoder: EncoderKind::Cnn,
            reps: 10,
            seed: 0,
            epochs: 500,
            until_loss: None,
            threads: 0,
            out: None,
        }
    }
}

impl CurriculumRequest {
    /// T as asked for, or the paper's T = 25.
    pub fn threshold_choice(&self) -> ThresholdChoice {
        self.threshold
            .unwrap_or(ThresholdChoice::Fixed(DEFAULT_THRESHOLD))
    }

    /// The curriculum asked for on `ds`, checked.
    pub fn spec(&self, ds: &Dataset) -> Result<CurriculumSpec, NoveltyError> {
        let spec = CurriculumSpec {
            start: self.start.clone(),
            orders: orders_named(&self.order, &self.start, ds),
            strategy: self.strategy,
            features: self.features,
            protocol: self.protocol,
            encoder: self.encoder,
            threshold: self.threshold_choice(),
            reps: self.reps,
            seed: self.seed,
            epochs: self.epochs,
            until_loss: self.until_loss,
            threads: self.threads,
        };
        spec.validate(ds)?;
        Ok(spec)
    }
}

/// Writes `result` as [`RESULT_FILE`] in `dir` (created if need be), whole or not at all.
pub fn write_result(result: &CurriculumResult, dir: &Path) -> Result<(), NoveltyError> {
    let path = dir.join(RESULT_FILE);
    let json = serde_json::to_string_pretty(result).map_err(|e| NoveltyError::Json {
        path: path.clone(),
        msg: e.to_string(),
    })?;
    let io = |source| NoveltyError::Io {
        path: path.clone(),
        source,
    };
    crate::fsutil::claim_dir(dir)?;
    crate::fsutil::write_file_atomic(&path, json.as_bytes()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_script_names_only_what_differs_from_the_cli_defaults() {
        // as a window script writes it: an optional value bare
        let r: CurriculumRequest = ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .from_str(
                r#"(dataset: "d", start: ["cube"], order: "sphere,cylinder", strategy: "retrain",
                    threshold: "auto:0.1", encoder: "gru", reps: 2)"#,
            )
            .expect("request");
        assert_eq!(r.strategy, Strategy::Retrain);
        assert_eq!(r.threshold, Some(ThresholdChoice::Auto { alpha: 0.1 }));
        assert_eq!(r.encoder, EncoderKind::Gru);
        assert_eq!((r.reps, r.epochs, r.seed), (2, 500, 0));
        let bad = ron::from_str::<CurriculumRequest>(r#"(dataset: "d", strat: "retrain")"#);
        assert!(bad.is_err(), "an unknown field is refused");
    }
}
