//! Errors of configuration input: object files, scene files, command arguments.

use std::path::{Path, PathBuf};

/// The error and its causes on one line, each cause once: a library error that already
/// names its cause in its own text (`cannot read: {source}`) does not repeat it. What the
/// command line prints after `error: `, and what the Python package raises.
pub fn message(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = String::new();
    let mut cause = Some(e);
    while let Some(c) = cause {
        let part = c.to_string();
        if !text.ends_with(&part) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&part);
        }
        cause = c.source();
    }
    text
}

/// A problem with an input file or value, naming the file, the place and the problem.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}:{col}: {msg}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        col: usize,
        msg: String,
    },
    #[error("{}: `{field}`: {problem}", path.display())]
    Invalid {
        path: PathBuf,
        field: String,
        problem: String,
    },
    #[error("unknown object `{name}` (objects in {}: {known})", dir.display())]
    UnknownObject {
        name: String,
        dir: PathBuf,
        known: String,
    },
    #[error("{0}")]
    Argument(String),
}

impl ConfigError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn parse(path: &Path, e: &ron::error::SpannedError) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            line: e.position.line,
            col: e.position.col,
            msg: e.code.to_string(),
        }
    }

    /// Reads and parses the RON file at `path`, naming the file (and the place) on failure.
    /// The file's size is bounded ([`crate::limits::MAX_RON_BYTES`]).
    pub(crate) fn read_ron<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, Self> {
        crate::limits::read_ron(path)
    }

    pub(crate) fn invalid(path: &Path, field: &str, problem: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.to_path_buf(),
            field: field.to_owned(),
            problem: problem.into(),
        }
    }
}
