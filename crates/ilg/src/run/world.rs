//! The world a run trains in, wired from its task file: the env ([`AnyEnv`]), each vertex's
//! landmark as a region of observations ([`Region`]), the simulated teacher that judges them
//! ([`AnyTeacher`]), and the whole-task horizon. Point mazes run in Rust; Gymnasium envs through
//! the Python bridge with `box` landmarks.

use serde_json::Value;

use super::maze_task::MazeTask;
use crate::env::Env;
use crate::env::any::AnyEnv;
use crate::env::config::EnvSpec;
use crate::env::gym::{GymEnv, GymError, GymSpec};
use crate::env::maze::MapError;
use crate::graph::{Ilg, Landmark, VertexId};
use crate::spec::Task;
use crate::teacher::maze::LandmarkError;
use crate::teacher::region::{AnyTeacher, BoxTeacher, Region};

/// Why a task cannot be run here.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The task's env is not one this needs (a point maze).
    #[error(
        "task \"{task}\" is not a point-maze task: training runs point-maze and gymnasium tasks so far (the Stack family needs the robosuite bridge, not built yet)"
    )]
    NotMaze {
        /// The task.
        task: String,
    },
    /// No final vertex can be reached.
    #[error("no final is reachable from the source")]
    NoFinal,
    /// A vertex on the route has no landmark for the simulated teacher.
    #[error("vertex \"{0}\" has no landmark")]
    NoLandmark(String),
    /// The maze.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A landmark in the maze.
    #[error(transparent)]
    Landmark(#[from] LandmarkError),
    /// The Gymnasium bridge.
    #[error(transparent)]
    Gym(#[from] GymError),
    /// `[env.gymnasium] kwargs` that JSON cannot carry.
    #[error("[env.gymnasium] kwargs: {0}")]
    Kwargs(String),
    /// A box landmark whose size is not the env's observation size.
    #[error(
        "the box of vertex \"{vertex}\" has {components} components; {env}'s observation has {obs}"
    )]
    BoxSize {
        /// The vertex.
        vertex: String,
        /// The box's components.
        components: usize,
        /// The Gymnasium id.
        env: String,
        /// The observation's length.
        obs: usize,
    },
}

/// Everything a run needs of its env.
#[derive(Clone)]
pub struct World {
    /// The env.
    pub env: AnyEnv,
    /// Each vertex's landmark as a region (None where the task file gives none).
    pub regions: Vec<Option<Region>>,
    /// The ILG's shortest source→final path.
    pub route: Vec<VertexId>,
    /// Steps a whole-task rollout gets: route edges × episode_length.
    pub horizon: usize,
    /// The maze, for a point-maze task (pictures, demonstrations).
    pub maze: Option<MazeTask>,
}

fn gym_regions(ilg: &Ilg) -> Vec<Option<Region>> {
    ilg.vertices
        .iter()
        .map(|v| match &v.landmark {
            Some(Landmark::ObsBox { low, high }) => Some(Region::Box {
                low: low.clone(),
                high: high.clone(),
            }),
            _ => None,
        })
        .collect()
}

impl World {
    /// The world of `task`: a point maze, or a Gymnasium env (which starts its bridge).
    pub fn new(task: &Task) -> Result<Self, TaskError> {
        match &task.env {
            Some(EnvSpec::Gymnasium(g)) => {
                let route = task
                    .ilg
                    .shortest_path_to_final()
                    .ok_or(TaskError::NoFinal)?;
                let regions = gym_regions(&task.ilg);
                for &v in &route[1..] {
                    if regions[v].is_none() {
                        return Err(TaskError::NoLandmark(task.ilg.name(v).to_string()));
                    }
                }
                let kwargs = serde_json::to_value(&g.kwargs)
                    .map_err(|e| TaskError::Kwargs(e.to_string()))?;
                let Value::Object(kwargs) = kwargs else {
                    unreachable!("invariant: a TOML table is a JSON object")
                };
                let env = GymEnv::new(GymSpec {
                    id: g.id.clone(),
                    kwargs,
                    rescale_actions: g.rescale_actions,
                })?;
                for (v, r) in regions.iter().enumerate() {
                    if let Some(Region::Box { low, .. }) = r
                        && low.len() != env.obs_dim()
                    {
                        return Err(TaskError::BoxSize {
                            vertex: task.ilg.name(v).to_string(),
                            components: low.len(),
                            env: g.id.clone(),
                            obs: env.obs_dim(),
                        });
                    }
                }
                Ok(World {
                    env: AnyEnv::Gym(env),
                    regions,
                    horizon: (route.len() - 1) * task.planner.episode_length,
                    route,
                    maze: None,
                })
            }
            _ => {
                let mt = MazeTask::new(task)?;
                Ok(World {
                    env: AnyEnv::Maze(mt.env.clone()),
                    regions: mt.disks.iter().map(|d| d.map(Region::Disk)).collect(),
                    route: mt.route.clone(),
                    horizon: mt.horizon,
                    maze: Some(mt),
                })
            }
        }
    }

    /// The simulated teacher, with illustrations drawn from `seed`.
    pub fn teacher(&self, task: &Task, seed: u64) -> Result<AnyTeacher, TaskError> {
        match &self.maze {
            Some(mt) => mt.teacher(task, seed).map(AnyTeacher::Maze),
            None => Ok(AnyTeacher::Box(BoxTeacher::new(
                task.ilg.vertices.iter().map(|v| v.name.clone()).collect(),
                self.regions.clone(),
                seed,
            ))),
        }
    }

    /// Is `obs` in vertex `v`'s landmark (the simulated teacher's definition)?
    pub fn inside(&self, v: VertexId, obs: &[f64]) -> bool {
        self.regions[v].as_ref().is_some_and(|r| r.contains(obs))
    }
}
