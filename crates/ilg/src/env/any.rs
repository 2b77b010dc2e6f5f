//! The env of a run, whichever env the task file names: a point maze in Rust or a Gymnasium env
//! through the Python bridge, or (built with the `stack` feature) the Stack family on MuJoCo.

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
    /// The Stack family on MuJoCo.
    #[cfg(feature = "stack")]
    Stack(Box<super::stack::StackEnv>),
}

/// Calls `$f` on whichever env `$self` holds.
macro_rules! each {
    ($self:expr, $e:ident => $f:expr) => {
        match $self {
            AnyEnv::Maze($e) => $f,
            AnyEnv::Gym($e) => $f,
            #[cfg(feature = "stack")]
            AnyEnv::Stack($e) => $f,
        }
    };
}

impl Env for AnyEnv {
    fn obs_dim(&self) -> usize {
        each!(self, e => e.obs_dim())
    }
    fn act_dim(&self) -> usize {
        each!(self, e => e.act_dim())
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        each!(self, e => e.reset(seed, obs))
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome {
        each!(self, e => e.step(action, obs))
    }
    fn truth_dim(&self) -> usize {
        each!(self, e => e.truth_dim())
    }
    fn truth(&self, out: &mut [f64]) {
        each!(self, e => e.truth(out))
    }
}
