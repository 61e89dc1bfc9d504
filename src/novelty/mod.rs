//! Novel class detection: the 1D-CNN classifier, the embedding-based novelty test,
//! standard OOD scores, the experiment runner and the requests that drive it.

pub mod cnn;
pub mod curriculum;
pub mod detect;
mod error;
pub mod experiment;
pub mod ood;
mod protocol;
pub mod request;
pub mod rule;
pub mod suite;
mod training;
