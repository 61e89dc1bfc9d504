//! Statistics and canonical correlation analysis of object logs.

pub mod cca;
pub mod fingerprint;
pub mod pca;
pub mod stats;
