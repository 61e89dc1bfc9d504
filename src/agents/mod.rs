//! Agents that choose actions: scripted policies here; learned ones (TD3, DDPG) beside them.
//!
//! The learning core works in a normalised action space ([-1, 1] per component) through the
//! [`environment::Environment`] contract; adapters map that to a concrete world's actions and
//! scale its observations to about unit range (the networks see observations as given).

pub mod environment;
pub mod error;
pub mod pendulum;
pub mod policy;
pub mod replay;
pub mod scripted;
pub mod stacking;
pub mod td3;

pub use environment::{Environment, StandInEnv, Transition};
pub use error::AgentError;
pub use pendulum::Pendulum;
pub use policy::{LoadedPolicy, PolicyInfo, PolicyMeta, load_policy, load_trainer, save_trainer};
pub use replay::{Batch, ReplayBuffer};
pub use td3::{Algorithm, StepInfo, Td3, Td3Config, Trainer, TrainingCurve, train};
