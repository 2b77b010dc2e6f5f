//! The env of a run, whichever env the task file names: a point maze in Rust or a Gymnasium env
//! through the Python bridge.

use super::gym::GymEnv;
use super::maze::PointMaze;
use super::{Env, Outcome};

/// The env of a run.
#[derive(Clone)]
pub enum AnyEnv {
    /// A point mass in a maze, in Rust.
    Maze(PointMaze),
    /// A Gymnasium env through the Python bridge.
    Gym(GymEnv),
}

impl Env for AnyEnv {
    fn obs_dim(&self) -> usize {
        match self {
            AnyEnv::Maze(e) => e.obs_dim(),
            AnyEnv::Gym(e) => e.obs_dim(),
        }
    }
    fn act_dim(&self) -> usize {
        match self {
            AnyEnv::Maze(e) => e.act_dim(),
            AnyEnv::Gym(e) => e.act_dim(),
        }
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        match self {
            AnyEnv::Maze(e) => e.reset(seed, obs),
            AnyEnv::Gym(e) => e.reset(seed, obs),
        }
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome {
        match self {
            AnyEnv::Maze(e) => e.step(action, obs),
            AnyEnv::Gym(e) => e.step(action, obs),
        }
    }
}
