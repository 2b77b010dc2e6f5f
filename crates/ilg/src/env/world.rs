//! The world a run trains in, whichever env the task file names: the env itself
//! ([`AnyEnv`]), each vertex's landmark as a region of observations ([`Region`]), the
//! simulated teacher that judges them ([`AnyTeacher`]), and the whole-task horizon.
//! Point mazes run in Rust; Gymnasium envs through the Python bridge with `box` landmarks.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use super::gym::{GymEnv, GymSpec};
use super::maze::teacher::{judge, request_seed};
use super::maze::{Disk, MazeTask, MazeTeacher, PointMaze};
use super::spec::EnvSpec;
use super::{Env, Outcome};
use crate::spec::{Ilg, Landmark, Task, VertexId};
use crate::teacher::{Rollout, Teacher, TeacherError, Verdict};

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

/// A landmark as a set of observations.
#[derive(Debug, Clone, PartialEq)]
pub enum Region {
    /// A maze disk around a position (obs[0], obs[1]).
    Disk(Disk),
    /// A box in observation space.
    Box {
        /// Lower bounds.
        low: Vec<f64>,
        /// Upper bounds.
        high: Vec<f64>,
    },
}

impl Region {
    /// Is `obs` in the region?
    pub fn contains(&self, obs: &[f64]) -> bool {
        match self {
            Region::Disk(d) => d.contains(obs),
            Region::Box { low, high } => Landmark::box_contains(low, high, obs),
        }
    }
}

/// The simulated teacher of `box` landmarks: illustrations drawn uniformly in the box (the
/// same request gets the same answer), success when the last observation is in the box.
#[derive(Debug, Clone)]
pub struct BoxTeacher {
    names: Vec<String>,
    regions: Vec<Option<Region>>,
    seed: u64,
}

impl BoxTeacher {
    fn region(&self, v: VertexId) -> Result<&Region, TeacherError> {
        self.regions[v]
            .as_ref()
            .ok_or_else(|| TeacherError::Unknown {
                vertex: self.names[v].clone(),
                reason: "it has no landmark in the task file".into(),
            })
    }
}

impl Teacher for BoxTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        let Region::Box { low, high } = self.region(v)? else {
            unreachable!("invariant: a box teacher holds boxes")
        };
        let mut rng = ChaCha8Rng::seed_from_u64(request_seed(self.seed, v, path));
        Ok((0..count)
            .map(|_| {
                low.iter()
                    .zip(high)
                    .map(|(&l, &h)| if l < h { rng.random_range(l..=h) } else { l })
                    .collect()
            })
            .collect())
    }

    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        let r = self.region(v)?;
        Ok(judge(rollout, |o| r.contains(o)))
    }
}

/// The teacher of a run.
pub enum AnyTeacher {
    /// Maze disks.
    Maze(MazeTeacher),
    /// Observation boxes.
    Box(BoxTeacher),
}

impl Teacher for AnyTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        match self {
            AnyTeacher::Maze(t) => t.request_illustration(v, path, count),
            AnyTeacher::Box(t) => t.request_illustration(v, path, count),
        }
    }
    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        match self {
            AnyTeacher::Maze(t) => t.query_success(v, rollout),
            AnyTeacher::Box(t) => t.query_success(v, rollout),
        }
    }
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
            None => Ok(AnyTeacher::Box(BoxTeacher {
                names: task.ilg.vertices.iter().map(|v| v.name.clone()).collect(),
                regions: self.regions.clone(),
                seed,
            })),
        }
    }

    /// Is `obs` in vertex `v`'s landmark (the simulated teacher's definition)?
    pub fn inside(&self, v: VertexId, obs: &[f64]) -> bool {
        self.regions[v].as_ref().is_some_and(|r| r.contains(obs))
    }
}
