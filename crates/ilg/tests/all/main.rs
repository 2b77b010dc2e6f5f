//! The library's integration tests, compiled into one binary.

mod env_runner;
mod planner;
mod spec_errors;
