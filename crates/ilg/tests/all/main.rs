//! The library's integration tests, compiled into one binary.

mod architecture;
mod baseline;
mod env_runner;
mod gym;
mod learn;
mod maze;
mod planner;
mod run;
mod spec_errors;
#[cfg(feature = "stack")]
mod stack;
