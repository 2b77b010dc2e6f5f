//! Environments with Gymnasium semantics. The planner and learners use only [`Env`]; an env
//! knows nothing of landmarks except through the teacher.

pub mod gym;
pub mod maze;
pub mod pendulum;
pub mod spec;
pub mod world;

use crate::spec::Landmark;
use spec::{EnvSpec, MazeLayout, MazeLocation};

/// What a step reports besides the observation (Gymnasium's reward, `terminated`,
/// `truncated`). ILG tasks have no reward (0); it serves the SAC validation envs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcome {
    /// The env's own reward, if it has one.
    pub reward: f64,
    /// The episode reached a terminal state of the MDP.
    pub terminated: bool,
    /// The episode was cut by a time limit or similar.
    pub truncated: bool,
}

/// A reinforcement-learning environment. Observations and actions are f64 slices written into
/// caller-owned buffers, so stepping allocates nothing.
pub trait Env {
    /// Length of an observation.
    fn obs_dim(&self) -> usize;
    /// Length of an action.
    fn act_dim(&self) -> usize;
    /// Starts an episode from the reset distribution, drawn with `seed`; writes the observation.
    fn reset(&mut self, seed: u64, obs: &mut [f64]);
    /// Applies `action` (clipped by the env to its bounds); writes the next observation.
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome;
}

/// Checks that `landmark` makes sense in `env`: its kind, and for mazes that it names a room
/// or free cell of the map.
pub fn check_landmark(env: &EnvSpec, landmark: &Landmark) -> Result<(), String> {
    match (env, landmark) {
        (EnvSpec::PointMaze(m), Landmark::Room(rc)) => maze_map(m)
            .and_then(|map| map.locate(&MazeLocation::Room(*rc), m.maze_size_scaling))
            .map(drop),
        (EnvSpec::PointMaze(m), Landmark::Cell(ij)) => maze_map(m)
            .and_then(|map| map.locate(&MazeLocation::Cell(*ij), m.maze_size_scaling))
            .map(drop),
        (EnvSpec::PointMaze(_), Landmark::Disk { radius, .. }) => {
            if *radius > 0.0 && radius.is_finite() {
                Ok(())
            } else {
                Err(format!("disk radius must be > 0, got {radius}"))
            }
        }
        (EnvSpec::RobosuiteStack(_), Landmark::Grasp(_) | Landmark::Stack(_)) => Ok(()),
        (EnvSpec::PointMaze(_), _) => {
            Err("a point-maze task takes `room`, `cell` or `disk` landmarks".into())
        }
        (EnvSpec::RobosuiteStack(_), _) => {
            Err("a robosuite-stack task takes `grasp` or `stack` landmarks".into())
        }
        (EnvSpec::Gymnasium(_), Landmark::ObsBox { low, high }) => {
            if low.is_empty() || low.len() != high.len() {
                return Err(format!(
                    "a box needs as many `low` as `high` bounds, at least one: got {} and {}",
                    low.len(),
                    high.len()
                ));
            }
            match low
                .iter()
                .zip(high)
                .position(|(l, h)| !(l.is_finite() && h.is_finite() && l <= h))
            {
                Some(i) => Err(format!(
                    "box component {i}: need finite low ≤ high, got {} and {}",
                    low[i], high[i]
                )),
                None => Ok(()),
            }
        }
        (EnvSpec::Gymnasium(_), _) => Err("a gymnasium task takes `box` landmarks".into()),
    }
}

fn maze_map(m: &spec::MazeSpec) -> Result<maze::MazeMap, String> {
    if let MazeLayout::Diagonal(0) | MazeLayout::RoomGrid(0) = m.layout {
        return Err("a generated layout needs at least 1 room per side".into());
    }
    let map = maze::MazeMap::from_layout(&m.layout)?;
    if map.rows == 0 || map.cols == 0 {
        return Err("the map is empty".into());
    }
    Ok(map)
}

/// Checks the env settings on their own.
pub fn check_env(env: &EnvSpec) -> Result<(), String> {
    match env {
        EnvSpec::PointMaze(m) => {
            if !(m.maze_size_scaling > 0.0 && m.maze_size_scaling.is_finite()) {
                return Err(format!(
                    "maze_size_scaling must be > 0, got {}",
                    m.maze_size_scaling
                ));
            }
            if !(m.landmark_radius > 0.0 && m.landmark_radius.is_finite()) {
                return Err(format!(
                    "landmark_radius must be > 0, got {}",
                    m.landmark_radius
                ));
            }
            if !(m.reset_noise >= 0.0 && m.reset_noise <= 0.5) {
                return Err(format!(
                    "reset_noise must be in [0, 0.5], got {}",
                    m.reset_noise
                ));
            }
            maze_map(m)?
                .locate(&m.start, m.maze_size_scaling)
                .map(drop)
                .map_err(|e| format!("start: {e}"))
        }
        EnvSpec::Gymnasium(g) => {
            if g.id.trim().is_empty() {
                return Err("id must name a registered Gymnasium env, e.g. \"Pendulum-v1\"".into());
            }
            Ok(())
        }
        EnvSpec::RobosuiteStack(s) => {
            if !(s.cube_size > 0.0 && s.x_range > 0.0 && s.min_separation >= 0.0) {
                return Err("cube_size and x_range must be > 0, min_separation ≥ 0".into());
            }
            if s.min_separation >= 2.0 * s.x_range {
                return Err(format!(
                    "min_separation {} cannot be met inside ±x_range {}",
                    s.min_separation, s.x_range
                ));
            }
            Ok(())
        }
    }
}

/// N copies of an env stepped together, observations and actions laid out row after row, so a
/// policy can act on the whole batch at once.
#[derive(Debug, Clone)]
pub struct VecEnv<E> {
    /// The environments.
    pub envs: Vec<E>,
}

impl<E: Env> VecEnv<E> {
    /// A batch of `envs` (at least one, all of the same dimensions).
    pub fn new(envs: Vec<E>) -> Self {
        assert!(!envs.is_empty(), "a VecEnv needs at least one env");
        VecEnv { envs }
    }
    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// Always false: a VecEnv holds at least one env.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Observation length of one env.
    pub fn obs_dim(&self) -> usize {
        self.envs[0].obs_dim()
    }
    /// Action length of one env.
    pub fn act_dim(&self) -> usize {
        self.envs[0].act_dim()
    }
    /// Resets env k with `seeds[k]`; observations into `obs` (len × obs_dim).
    pub fn reset(&mut self, seeds: &[u64], obs: &mut [f64]) {
        let od = self.obs_dim();
        for ((e, &s), o) in self
            .envs
            .iter_mut()
            .zip(seeds)
            .zip(obs.chunks_exact_mut(od))
        {
            e.reset(s, o);
        }
    }
    /// Steps env k with action row k; observations into `obs`, outcomes into `out`.
    pub fn step(&mut self, actions: &[f64], obs: &mut [f64], out: &mut [Outcome]) {
        let (od, ad) = (self.obs_dim(), self.act_dim());
        for (((e, a), o), r) in self
            .envs
            .iter_mut()
            .zip(actions.chunks_exact(ad))
            .zip(obs.chunks_exact_mut(od))
            .zip(out.iter_mut())
        {
            *r = e.step(a, o);
        }
    }
}
