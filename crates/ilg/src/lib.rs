//! ilg: teach an agent long-horizon tasks with Illustrated Landmark Graphs and learn them with
//! ILG-Learn (Watson et al.). The modules are layers, each using only the layers below it
//! (`docs/architecture.md`, checked by a test), bottom first: file diagnostics ([`diag`]) and
//! the graph ([`graph`]); environments ([`env`]); teachers ([`teacher`]); the planner
//! ([`planner`]); learners ([`learn`]); task files ([`spec`]); run directories ([`run`]);
//! baselines ([`baseline`]); reports on runs ([`report`]).

pub mod baseline;
pub mod diag;
pub mod env;
pub mod fuzz;
pub mod graph;
pub mod learn;
pub mod planner;
pub mod report;
pub mod run;
pub mod spec;
pub mod sweep;
pub mod teacher;

/// This build: ilg's version and, for a build from a git checkout, the commit it was built
/// from, marked "(modified)" when tracked files other than the documentation differed from it
/// (`0.1.0, git 88d795e1a2b3`). Run directories record it (`run.json`'s `build`, and each
/// resume's), so a run says which code made which part of it.
pub fn build() -> String {
    match option_env!("ILG_GIT_COMMIT") {
        Some(commit) => format!("{}, git {commit}", env!("CARGO_PKG_VERSION")),
        None => env!("CARGO_PKG_VERSION").to_string(),
    }
}
