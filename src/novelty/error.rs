//! What can go wrong in a novelty run: the dataset, the suite, the classifier, the
//! settings, a stop request, writing the results.

use crate::dataset::DatasetError;
use crate::dataset::encode::EncodeError;

use super::cnn::CnnError;

/// Experiment errors.
#[derive(Debug, thiserror::Error)]
pub enum NoveltyError {
    /// Reading the dataset failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// An output folder stackplay may not write.
    #[error(transparent)]
    Out(#[from] crate::fsutil::OutError),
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
