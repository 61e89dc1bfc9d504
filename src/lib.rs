//! stackplay: can an agent tell that an object is of a kind it has never seen, only from how
//! it behaves when the agent plays with it? A workbench for Krishnaswamy & Ghaffari (CogSci 2022).
//!
//! Data flow: objects and scenes (data files) -> the stacking world (`sim`, driven through
//! `env`) -> attempt records (`dataset`) -> analysis and novelty detection; `study` runs
//! the whole pipeline as the paper did.

pub mod agents;
pub mod analysis;
pub mod bench;
pub mod command;
pub mod dataset;
pub mod error;
pub mod fsutil;
#[cfg(feature = "gui")]
pub mod gui;
pub mod limits;
pub mod nn;
pub mod novelty;
pub mod objects;
pub mod observe;
pub mod recording;
pub mod scene;
pub mod seeds;
pub mod sim;
pub mod study;
pub mod sweep;
