//! The world a run trains in, wired from its task file: the env ([`AnyEnv`]), each vertex's
//! landmark as a region of observations ([`Region`]), the simulated teacher that judges them
//! ([`AnyTeacher`]), and the whole-task horizon. Point mazes run in Rust; Gymnasium envs through
//! the Python bridge with `box` landmarks.

use serde_json::Value;

use super::maze_task::MazeTask;
use crate::env::Env;
use crate::env::any::AnyEnv;
use crate::env::config::EnvSpec;
use crate::env::gym::{GymEnv, GymSpec};
use crate::graph::{Ilg, Landmark, VertexId};
use crate::spec::Task;
use crate::teacher::region::{AnyTeacher, BoxTeacher, Region};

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
    pub fn new(task: &Task) -> Result<Self, String> {
        match &task.env {
            Some(EnvSpec::Gymnasium(g)) => {
                let route = task
                    .ilg
                    .shortest_path_to_final()
                    .ok_or("no final is reachable from the source")?;
                let regions = gym_regions(&task.ilg);
                for &v in &route[1..] {
                    if regions[v].is_none() {
                        return Err(format!("vertex \"{}\" has no landmark", task.ilg.name(v)));
                    }
                }
                let kwargs = serde_json::to_value(&g.kwargs)
                    .map_err(|e| format!("[env.gymnasium] kwargs: {e}"))?;
                let Value::Object(kwargs) = kwargs else {
                    unreachable!("invariant: a TOML table is a JSON object")
                };
                let env = GymEnv::new(GymSpec {
                    id: g.id.clone(),
                    kwargs,
                    rescale_actions: g.rescale_actions,
                })
                .map_err(|e| e.to_string())?;
                for (v, r) in regions.iter().enumerate() {
                    if let Some(Region::Box { low, .. }) = r
                        && low.len() != env.obs_dim()
                    {
                        return Err(format!(
                            "the box of vertex \"{}\" has {} components; {}'s observation has {}",
                            task.ilg.name(v),
                            low.len(),
                            g.id,
                            env.obs_dim()
                        ));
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
    pub fn teacher(&self, task: &Task, seed: u64) -> Result<AnyTeacher, String> {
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
