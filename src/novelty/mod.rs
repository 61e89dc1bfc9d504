//! Novel class detection: episode encoding, the 1D-CNN classifier, the embedding-based
//! novelty test, standard OOD scores and the experiment runner.

pub mod bench;
pub mod cnn;
pub mod detect;
pub mod encode;
pub mod experiment;
pub mod ood;
pub mod suite;
