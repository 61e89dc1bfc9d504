//! Agents that choose actions: scripted policies here; learned ones (TD3, DDPG) beside them.

pub mod scripted;
