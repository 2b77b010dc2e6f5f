//! A maze task assembled from a task file: the env, the landmark disks, the simulated teacher,
//! and the demonstrator along the ILG's shortest source→final route.

use super::world::TaskError;
use crate::env::config::{EnvSpec, MazeSpec};
use crate::env::maze::{Demonstrator, Disk, PointMaze};
use crate::graph::VertexId;
use crate::spec::Task;
use crate::teacher::maze::{MazeTeacher, landmark_disks};

/// Everything a maze task needs at run time.
#[derive(Debug, Clone)]
pub struct MazeTask {
    /// The environment.
    pub env: PointMaze,
    /// The landmark disk of each vertex.
    pub disks: Vec<Option<Disk>>,
    /// The ILG's shortest source→final path, as vertices.
    pub route: Vec<VertexId>,
    /// Steps a whole-task rollout gets: route edges × episode_length.
    pub horizon: usize,
}

/// The `[env.point-maze]` section of `task`, or why there is none.
fn maze_spec(task: &Task) -> Result<&MazeSpec, TaskError> {
    match &task.env {
        Some(EnvSpec::PointMaze(spec)) => Ok(spec),
        _ => Err(TaskError::NotMaze {
            task: task.name.clone(),
        }),
    }
}

impl MazeTask {
    /// Builds the maze task of `task`, which must use `[env.point-maze]`.
    pub fn new(task: &Task) -> Result<Self, TaskError> {
        let spec = maze_spec(task)?;
        let env = PointMaze::from_spec(spec)?;
        let disks = landmark_disks(&task.ilg, spec)?;
        let route = task
            .ilg
            .shortest_path_to_final()
            .ok_or(TaskError::NoFinal)?;
        for &v in &route[1..] {
            if disks[v].is_none() {
                return Err(TaskError::NoLandmark(task.ilg.name(v).to_string()));
            }
        }
        let horizon = (route.len() - 1) * task.planner.episode_length;
        Ok(MazeTask {
            env,
            disks,
            route,
            horizon,
        })
    }

    /// The simulated teacher, with illustrations drawn from `seed`.
    pub fn teacher(&self, task: &Task, seed: u64) -> Result<MazeTeacher, TaskError> {
        let spec = maze_spec(task)?;
        Ok(MazeTeacher::new(&task.ilg, spec, seed)?)
    }

    /// The demonstrator along [`MazeTask::route`].
    pub fn demonstrator(&self) -> Demonstrator {
        let route = self.route[1..]
            .iter()
            .map(|&v| self.disks[v].expect("invariant: route vertices have disks"))
            .collect();
        Demonstrator::new(&self.env, route)
    }
}
