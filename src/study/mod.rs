//! The whole study in one run (`stackplay paper`): train the policies, evaluate them on
//! every object, compare the objects by CCA, detect the novel ones in experiments A-H,
//! compare with VoxSim's logs, sweep the threshold, and write a report with the paper's
//! tables and figures beside ours.

mod bars;
mod beyond;
mod beyond_encoders;
mod beyond_runs;
mod beyond_suite;
pub mod figures;
pub mod outputs;
pub mod plan;
pub mod report;
pub mod run;
mod steps;
pub mod summary;
pub mod svg;

pub use plan::{DEFAULT_STUDY, Study};
pub use run::{StudyOptions, run_study};

use std::path::{Path, PathBuf};

/// Errors of a study run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Config(#[from] crate::error::ConfigError),
    #[error(transparent)]
    Stacking(#[from] crate::agents::stacking::StackingError),
    #[error(transparent)]
    Env(#[from] crate::sim::episodes::EnvError),
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error(transparent)]
    Novelty(#[from] crate::novelty::experiment::NoveltyError),
    #[error("dataset {dataset}, experiment {experiment:?}: {source}")]
    Experiment {
        dataset: String,
        experiment: String,
        source: Box<crate::novelty::experiment::NoveltyError>,
    },
    #[error(transparent)]
    Cca(#[from] crate::analysis::cca::CcaError),
    #[error(transparent)]
    Fingerprint(#[from] crate::analysis::fingerprint::FingerprintError),
    #[error(transparent)]
    Out(#[from] crate::fsutil::OutError),
    #[error("{}: no VoxSim CSV files named after the folder (e.g. {}/122521-2cubes.csv)", .0.display(), .0.display())]
    NoVoxsim(PathBuf),
    #[error("figure {name}: {msg}")]
    Figure { name: String, msg: String },
    #[error("summary.json: {0}")]
    Json(serde_json::Error),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing the report folder: {0}")]
    Write(#[from] std::io::Error),
    #[error("stopped on request; nothing was written")]
    Stopped,
}

impl StudyError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
