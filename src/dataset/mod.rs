//! Datasets of attempt records.

pub mod record;
