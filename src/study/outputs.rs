//! What the study's stages produce, handed to the report and its figures: the summary and
//! the data behind it (training curves, datasets, every experiment's results).

use super::summary::Summary;
use crate::dataset::Dataset;
use crate::novelty::experiment::ExperimentResult;
use crate::novelty::suite::Suite;

/// What the stages produce, for the report and its figures.
pub struct Outputs {
    /// The summary.
    pub summary: Summary,
    /// Per policy: reward of each training episode.
    pub training: Vec<(String, Vec<f64>)>,
    /// Per evaluated dataset: the dataset.
    pub datasets: Vec<(String, Dataset)>,
    /// Per dataset: the suite's results.
    pub results: Vec<(String, Vec<ExperimentResult>)>,
    /// The suite.
    pub suite: Suite,
    /// The VoxSim dataset's name, with `--voxsim`.
    pub voxsim: Option<String>,
    /// The study's curriculum, if it has one.
    pub study_curriculum: Option<super::plan::CurriculumStudy>,
    /// The suite experiment the beyond experiments are shown beside, if the study has them.
    pub beyond_beside: Option<String>,
}
