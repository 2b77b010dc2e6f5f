//! [`PointMaze`]: the maze as an [`Env`] — observation (x, y, vx, vy), action 2-D in [−1, 1],
//! reset at the start's centre with uniform noise of ±reset_noise·s per axis, velocity 0.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::map::MapError;
use super::{MazeMap, State, Walls};
use crate::env::config::MazeSpec;
use crate::env::{Env, Outcome};

/// A point-mass maze episode (Gymnasium-Robotics' PointMaze, continuing, no time limit).
#[derive(Debug, Clone)]
pub struct PointMaze {
    walls: Walls,
    start: [f64; 2],
    noise: f64,
    state: State,
}

impl PointMaze {
    /// The maze a task's `[env.point-maze]` section describes.
    pub fn from_spec(spec: &MazeSpec) -> Result<Self, MapError> {
        let map = MazeMap::from_spec(spec)?;
        let start = map.locate(&spec.start, spec.maze_size_scaling)?;
        Ok(PointMaze {
            walls: Walls::new(map, spec.maze_size_scaling),
            start,
            noise: spec.reset_noise * spec.maze_size_scaling,
            state: State::default(),
        })
    }

    /// The walls (map and scaling).
    pub fn walls(&self) -> &Walls {
        &self.walls
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Sets the state (e.g. to replay or to start from a recorded state).
    pub fn set_state(&mut self, s: State) {
        self.state = s;
    }

    fn write_obs(&self, obs: &mut [f64]) {
        obs[..2].copy_from_slice(&self.state.pos);
        obs[2..4].copy_from_slice(&self.state.vel);
    }
}

impl Env for PointMaze {
    fn obs_dim(&self) -> usize {
        4
    }
    fn act_dim(&self) -> usize {
        2
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut jitter = || {
            if self.noise > 0.0 {
                rng.random_range(-self.noise..self.noise)
            } else {
                0.0
            }
        };
        let (dx, dy) = (jitter(), jitter());
        self.state = State {
            pos: [self.start[0] + dx, self.start[1] + dy],
            vel: [0.0; 2],
        };
        self.write_obs(obs);
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome {
        self.walls.step(&mut self.state, [action[0], action[1]]);
        self.write_obs(obs);
        Outcome::default()
    }
}
