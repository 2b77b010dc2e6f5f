//! ilg: teach an agent long-horizon tasks with Illustrated Landmark Graphs and learn them with
//! ILG-Learn (Watson et al.). Data flows one way: task file ([`spec`]) → planner
//! ([`planner`]) → teacher, learner and environment ([`teacher`], [`learn`], [`env`]) → run records
//! ([`run`]).

pub mod baseline;
pub mod env;
pub mod learn;
pub mod planner;
pub mod run;
pub mod spec;
pub mod teacher;
