//! The world a run trains in, wired from its task file: the env ([`AnyEnv`]), each vertex's
//! landmark as a region of observations ([`Region`]), the simulated teacher that judges them
//! ([`AnyTeacher`]), and the whole-task horizon. Point mazes run in Rust; Gymnasium envs through
//! the Python bridge with `box` landmarks.

use serde_json::Value;

use super::maze_task::MazeTask;
use crate::env::Env;
use crate::env::any::AnyEnv;
use crate::env::config::{EnvSpec, StackSpec};
use crate::env::gym::{GymEnv, GymError, GymSpec};
use crate::env::maze::MapError;
use crate::graph::{Cube, StackOrder};
use crate::graph::{Ilg, Landmark, VertexId, key_span, resolve_box};
use crate::spec::Task;
use crate::teacher::given;
use crate::teacher::maze::LandmarkError;
use crate::teacher::region::{AnyTeacher, BoxTeacher, Region};

/// Why a task cannot be run here.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The task's env is not one this needs (a point maze).
    #[error("task \"{task}\" is not a point-maze task")]
    NotMaze {
        /// The task.
        task: String,
    },
    /// A Stack task in a build without MuJoCo.
    #[error(
        "task \"{task}\" is a Stack task, and this ilg was built without Stack support: run scripts/setup-stack, then use target/release/ilg"
    )]
    NoStack {
        /// The task.
        task: String,
    },
    /// The Stack model.
    #[cfg(feature = "stack")]
    #[error(transparent)]
    Mujoco(#[from] crate::env::stack::mj::MjError),
    /// A Stack setting the exported model cannot honour.
    #[error("[env.robosuite-stack] {0}")]
    StackSetting(String),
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
    /// `explore_steps` out of range.
    #[error(
        "[env.gymnasium] explore_steps = {0}: must be between 1 and {max}",
        max = crate::env::config::GymTaskSpec::MAX_EXPLORE_STEPS
    )]
    ExploreSteps(u64),
    /// A vertex's illustrations file that cannot be used.
    #[error("the illustrations of vertex \"{vertex}\": {message}")]
    Illustrations {
        /// The vertex.
        vertex: String,
        /// What is wrong, naming the file.
        message: String,
    },
    /// A box landmark by keys that the env's Dict observation does not have.
    #[error("the box of vertex \"{vertex}\": {message}")]
    BoxKeys {
        /// The vertex.
        vertex: String,
        /// What is wrong.
        message: String,
    },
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
    /// Steps of a whole-task exploration rollout or demonstration: route edges ×
    /// episode_length.
    pub horizon: usize,
    /// Steps of every evaluation rollout, for every method (`PlannerConfig::eval_horizon_for`).
    pub eval_horizon: usize,
    /// The maze, for a point-maze task (pictures, demonstrations).
    pub maze: Option<MazeTask>,
}

/// Each vertex's grasp or stack landmark as a region of the Stack env's true state.
pub fn stack_regions(ilg: &Ilg, spec: &StackSpec) -> Vec<Option<Region>> {
    ilg.vertices
        .iter()
        .map(|v| match &v.landmark {
            Some(Landmark::Grasp(c)) => Some(Region::Grasp {
                cube: cube_index(*c),
                rule: spec.grasp_rule,
            }),
            Some(Landmark::Stack(order)) => Some(Region::Stacked {
                top: match order {
                    StackOrder::AOnB => Some(0),
                    StackOrder::BOnA => Some(1),
                    StackOrder::Either => None,
                },
            }),
            _ => None,
        })
        .collect()
}

fn cube_index(c: Cube) -> usize {
    match c {
        Cube::A => 0,
        Cube::B => 1,
    }
}

/// Each vertex's `box` landmark as a region of `env`'s flattened observation (bounds by key
/// placed where the env's Dict layout puts them); the error names the vertex.
fn gym_regions(ilg: &Ilg, env: &GymEnv) -> Result<Vec<Option<Region>>, TaskError> {
    ilg.vertices
        .iter()
        .map(|v| match &v.landmark {
            Some(Landmark::ObsBox { low, high, keys }) => {
                let (low, high) =
                    resolve_box(low, high, keys, env.obs_keys()).map_err(|message| {
                        TaskError::BoxKeys {
                            vertex: v.name.clone(),
                            message,
                        }
                    })?;
                if low.len() != env.obs_dim() {
                    return Err(TaskError::BoxSize {
                        vertex: v.name.clone(),
                        components: low.len(),
                        env: env.spec_id().to_string(),
                        obs: env.obs_dim(),
                    });
                }
                Ok(Some(Region::Box { low, high }))
            }
            _ => Ok(None),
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
                if !(1..=crate::env::config::GymTaskSpec::MAX_EXPLORE_STEPS)
                    .contains(&g.explore_steps)
                {
                    return Err(TaskError::ExploreSteps(g.explore_steps));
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
                let regions = gym_regions(&task.ilg, &env)?;
                for &v in &route[1..] {
                    if regions[v].is_none() {
                        return Err(TaskError::NoLandmark(task.ilg.name(v).to_string()));
                    }
                }
                Ok(World {
                    env: AnyEnv::Gym(env),
                    regions,
                    horizon: (route.len() - 1) * task.planner.episode_length,
                    eval_horizon: task.planner.eval_horizon_for(route.len() - 1),
                    route,
                    maze: None,
                })
            }
            Some(EnvSpec::RobosuiteStack(spec)) => Self::stack(task, spec),
            _ => {
                let mt = MazeTask::new(task)?;
                Ok(World {
                    env: AnyEnv::Maze(mt.env.clone()),
                    regions: mt.disks.iter().map(|d| d.map(Region::Disk)).collect(),
                    route: mt.route.clone(),
                    horizon: mt.horizon,
                    eval_horizon: task.planner.eval_horizon_for(mt.route.len() - 1),
                    maze: Some(mt),
                })
            }
        }
    }

    #[cfg(not(feature = "stack"))]
    fn stack(task: &Task, _spec: &StackSpec) -> Result<Self, TaskError> {
        Err(TaskError::NoStack {
            task: task.name.clone(),
        })
    }

    /// A Stack task: the env on the exported model, grasp and stack regions on its true state.
    #[cfg(feature = "stack")]
    fn stack(task: &Task, spec: &StackSpec) -> Result<Self, TaskError> {
        use crate::env::stack::{HALF, Scene, StackEnv};
        if (spec.cube_size - 2.0 * HALF).abs() > 1e-12 {
            return Err(TaskError::StackSetting(format!(
                "cube_size = {}: the exported robosuite model has {} m cubes",
                spec.cube_size,
                2.0 * HALF
            )));
        }
        let route = task
            .ilg
            .shortest_path_to_final()
            .ok_or(TaskError::NoFinal)?;
        let regions = stack_regions(&task.ilg, spec);
        for &v in &route[1..] {
            if regions[v].is_none() {
                return Err(TaskError::NoLandmark(task.ilg.name(v).to_string()));
            }
        }
        let env = StackEnv::new(Scene::load_default()?, spec.clone());
        Ok(World {
            env: AnyEnv::Stack(Box::new(env)),
            regions,
            horizon: (route.len() - 1) * task.planner.episode_length,
            eval_horizon: task.planner.eval_horizon_for(route.len() - 1),
            route,
            maze: None,
        })
    }

    /// The simulated teacher, with illustrations drawn from `seed`.
    pub fn teacher(&self, task: &Task, seed: u64) -> Result<AnyTeacher, TaskError> {
        #[cfg(feature = "stack")]
        if let AnyEnv::Stack(env) = &self.env {
            return Ok(AnyTeacher::Stack(Box::new(
                crate::teacher::stack::StackTeacher::new(
                    task.ilg.vertices.iter().map(|v| v.name.clone()).collect(),
                    self.regions.clone(),
                    (**env).clone(),
                    seed,
                ),
            )));
        }
        match &self.maze {
            Some(mt) => mt.teacher(task, seed).map(AnyTeacher::Maze),
            None => {
                let mut t = BoxTeacher::new(
                    task.ilg.vertices.iter().map(|v| v.name.clone()).collect(),
                    self.regions.clone(),
                    seed,
                )
                .exploring(self.env.clone(), self.horizon);
                if let Some(EnvSpec::Gymnasium(g)) = &task.env {
                    t = t.explore_budget(g.explore_steps);
                }
                for (v, vertex) in task.ilg.vertices.iter().enumerate() {
                    if let Some(file) = &vertex.illustrations {
                        t = t.with_given(v, self.given_illustrations(task, v, file)?);
                    }
                }
                Ok(AnyTeacher::Box(t))
            }
        }
    }

    /// The observations of vertex `v`'s illustrations file, checked: the env's observation
    /// size, inside the landmark, at least `planner.illustrations` of them.
    fn given_illustrations(
        &self,
        task: &Task,
        v: VertexId,
        file: &std::path::Path,
    ) -> Result<Vec<Vec<f64>>, TaskError> {
        let name = task.ilg.name(v);
        let fail = |message: String| TaskError::Illustrations {
            vertex: name.to_string(),
            message,
        };
        let rows = if task.ilg.vertices[v].illustrations_are_states {
            self.observe_states(file).map_err(fail)?
        } else {
            given::load(file, Some(self.env.obs_dim())).map_err(|e| fail(e.to_string()))?
        };
        if let Some(region) = &self.regions[v]
            && let Some(i) = rows.iter().position(|r| !region.contains(r, &[]))
        {
            let outside = match region {
                Region::Box { low, high } => (0..low.len())
                    .find(|&j| !(low[j] <= rows[i][j] && rows[i][j] <= high[j]))
                    .map(|j| {
                        format!(
                            " (component {j} is {}, the box {}..{})",
                            rows[i][j], low[j], high[j]
                        )
                    })
                    .unwrap_or_default(),
                _ => String::new(),
            };
            return Err(fail(format!(
                "{}: row {} is outside the landmark{outside}",
                file.display(),
                i + 1
            )));
        }
        let want = task.planner.illustration_count;
        if rows.len() < want {
            return Err(fail(format!(
                "{}: {} observations; planner.illustration_count asks for {want}",
                file.display(),
                rows.len()
            )));
        }
        Ok(rows)
    }

    /// Where the agent's position (x, y) starts in the observation, for pictures: a Dict
    /// observation's `achieved_goal` (Gymnasium-Robotics' goal envs), else 0 (the built-in
    /// mazes' observation starts with it).
    pub fn position_offset(&self) -> usize {
        let AnyEnv::Gym(g) = &self.env else {
            return 0;
        };
        match key_span(g.obs_keys(), "achieved_goal") {
            Some((at, n)) if n >= 2 => at,
            _ => 0,
        }
    }

    /// The observations of the env states in `file` (`illustration_states`), each read by
    /// resetting an instance of the env (seed: the row's index, so a goal env's goal varies as
    /// its resets draw it) and putting it in the state.
    fn observe_states(&self, file: &std::path::Path) -> Result<Vec<Vec<f64>>, String> {
        let states = given::load(file, None).map_err(|e| e.to_string())?;
        let AnyEnv::Gym(g) = &self.env else {
            return Err("only a Gymnasium env can be put in a state".into());
        };
        let mut env = g.try_clone().map_err(|e| e.to_string())?;
        let mut obs = vec![0.0; env.obs_dim()];
        states
            .iter()
            .enumerate()
            .map(|(i, s)| {
                env.try_reset(i as u64, &mut obs)
                    .and_then(|()| env.observe_state(s, &mut obs))
                    .map(|()| obs.clone())
                    .map_err(|e| format!("{}: row {}: {e}", file.display(), i + 1))
            })
            .collect()
    }

    /// `episodes` evaluation rollouts over the task's evaluation horizon from the fixed
    /// evaluation starts ([`EVAL_SEED`](super::EVAL_SEED) onwards): every method's protocol.
    pub fn eval_plan(&self, episodes: usize) -> super::eval::EvalPlan {
        super::eval::EvalPlan {
            episodes,
            horizon: self.eval_horizon,
            seed0: super::EVAL_SEED,
        }
    }

    /// Is the step with observation `obs` and true state `truth` in vertex `v`'s landmark
    /// (the simulated teacher's definition)? A source without a landmark of its own (Stack,
    /// Gymnasium: the env's reset distribution) holds everywhere, so its reach reads 1, not 0;
    /// any other vertex without one holds nowhere.
    pub fn inside(&self, v: VertexId, obs: &[f64], truth: &[f64]) -> bool {
        match &self.regions[v] {
            Some(r) => r.contains(obs, truth),
            None => self.route.first() == Some(&v),
        }
    }
}
