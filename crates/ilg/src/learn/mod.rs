//! Learners: networks, optimiser, replay, SAC and RCE. So far: their configuration.

pub mod actor;
pub mod adam;
pub mod agent;
pub mod checkpoint;
pub mod config;
pub mod denormal;
pub mod edge;
pub mod gemm;
pub mod mlp;
pub mod replay;
pub mod sac;
