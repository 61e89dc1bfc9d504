//! Errors of the learning agents: tensor failures, policy files, environment contract breaches.

use std::path::PathBuf;

/// Everything that can go wrong while training, saving, loading or running a learned policy.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A tensor operation failed (shape bug or allocation failure).
    #[error("tensor computation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A policy file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The policy was trained for other observation or action sizes than the environment has.
    #[error(
        "{}: policy does not fit the environment: {what} size is {policy} in the policy, {env} in the environment",
        path.display()
    )]
    DimMismatch {
        path: PathBuf,
        what: &'static str,
        policy: usize,
        env: usize,
    },
    /// A policy directory whose files are missing, malformed or inconsistent.
    #[error("{}: corrupt policy: {reason}", path.display())]
    Corrupt { path: PathBuf, reason: String },
    /// A hyperparameter out of range.
    #[error("invalid TD3 configuration: {0}")]
    Config(String),
    /// An action or observation of the wrong length reached the environment or the agent.
    #[error("{what} has {found} components, expected {expected}")]
    Size {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    /// An environment adapter failed (the wrapped error says why).
    #[error("environment: {0}")]
    Env(#[source] Box<dyn std::error::Error + Send + Sync>),
}

impl AgentError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn corrupt(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Corrupt {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
