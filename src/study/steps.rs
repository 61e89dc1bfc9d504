//! What the study's stages share: their progress reports, the experiments' template and
//! the errors of a failed experiment.

use super::StudyError;
use super::plan::Sizes;
use crate::dataset::encode::FeatureSet;
use crate::novelty::experiment::{ExperimentSpec, NoveltyError};
use crate::observe::{Observer, Report};

pub(super) fn stage(observer: &dyn Observer, name: &str, units: u64) -> Result<(), StudyError> {
    if observer.should_stop() {
        return Err(StudyError::Stopped);
    }
    observer.report(&Report::Stage { name, units });
    Ok(())
}

/// The template every experiment of a run is made from (the suite fills in the rest).
pub fn experiment_template(sz: Sizes, threshold: f64, seed: u64) -> ExperimentSpec {
    let mut t = ExperimentSpec::new("template", Vec::new(), FeatureSet::All);
    t.reps = sz.reps;
    t.epochs = sz.epochs;
    t.threshold = threshold;
    t.seed = seed;
    t
}

/// A failed experiment of dataset `name` as a study error (a stop stays a stop).
pub(super) fn experiment_error(name: &str, e: NoveltyError) -> StudyError {
    match e {
        NoveltyError::Stopped => StudyError::Stopped,
        NoveltyError::Experiment {
            name: experiment,
            source,
        } => StudyError::Experiment {
            dataset: name.to_owned(),
            experiment,
            source,
        },
        other => StudyError::Novelty(other),
    }
}
