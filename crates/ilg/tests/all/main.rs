//! The library's integration tests, compiled into one binary.

mod env_runner;
mod learn;
mod maze;
mod planner;
mod spec_errors;
