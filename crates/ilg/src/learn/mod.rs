//! Learners: networks, optimiser, replay, SAC and RCE. So far: their configuration.

pub mod config;
