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
