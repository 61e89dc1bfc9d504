//! Novel class detection: the 1D-CNN classifier, the embedding-based novelty test,
//! standard OOD scores, the experiment runner and the requests that drive it.

pub mod cnn;
pub mod curriculum;
pub mod detect;
pub mod encoder;
mod error;
pub mod experiment;
pub mod gru;
pub mod ood;
pub mod pretext;
mod protocol;
pub mod request;
pub mod rule;
pub mod suite;
mod training;
