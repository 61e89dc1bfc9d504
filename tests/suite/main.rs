//! stackplay's integration tests, one binary: each module below was once a binary of its
//! own, and each linked the whole library (bevy, rapier, rerun, candle) again.
//!
//! `cargo test --release` runs every test that needs no outside data. The tests that read
//! the original VoxSim logs are ignored unless asked for:
//! `STACKPLAY_VOXSIM=DIR cargo test --release -- --include-ignored` (README, "Tests").
//! A module's tests alone: `cargo test --release -- novelty_reference::`.

mod common;

mod adversarial;
mod agent_options;
mod atomic;
mod behaviour;
mod bounds;
mod cli;
mod config_files;
mod curriculum;
mod decision_rules;
mod determinism;
mod docs_commands;
mod docs_links;
mod fidelity;
mod headless;
mod learn;
mod novelty_reference;
mod objects;
mod one_class;
mod paper;
mod recording;
mod seams;
mod size_features;
mod sweep;
mod td3;
mod td3_pendulum;
mod tower;
mod voxsim_layouts;
mod window;
