//! Novel class detection: the 1D-CNN classifier, the embedding-based novelty test,
//! standard OOD scores, the experiment runner and the requests that drive it.

pub mod cnn;
pub mod curriculum;
pub mod detect;
pub mod experiment;
pub mod ood;
pub mod request;
pub mod rule;
pub mod suite;
mod training;
