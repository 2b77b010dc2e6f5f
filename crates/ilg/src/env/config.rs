//! The `[env]` section of a task file: which environment, with what settings. Tagged by kind:
//! `[env.point-maze]`, `[env.robosuite-stack]` or `[env.gymnasium]`.

use serde::{Deserialize, Serialize};

/// Which environment a task runs in, and its settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum EnvSpec {
    /// Gymnasium-Robotics' PointMaze, simulated in Rust (`point-maze.md`).
    PointMaze(MazeSpec),
    /// robosuite's Stack as the paper modified it (`stack.md`), through the Python bridge.
    RobosuiteStack(StackSpec),
    /// Any Gymnasium env with a Box action space, through the Python bridge
    /// ([`crate::env::gym`]); landmarks are boxes in its observation space.
    Gymnasium(GymTaskSpec),
}

/// Settings of a Gymnasium task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymTaskSpec {
    /// The registered env id, e.g. `Pendulum-v1`.
    pub id: String,
    /// Keyword arguments of `gymnasium.make`.
    #[serde(default)]
    pub kwargs: toml::Table,
    /// Map the learner's actions in [−1, 1] onto the action space's bounds (default true: the
    /// RCE actor is tanh-squashed).
    #[serde(default = "GymTaskSpec::default_rescale")]
    pub rescale_actions: bool,
    /// Env steps of random-action exploration the simulated teacher may spend finding one
    /// landmark's illustrations (a landmark without an illustrations file); a landmark far down
    /// a path, which random rollouts reach rarely, may need more (at most 100M).
    #[serde(default = "GymTaskSpec::default_explore_steps")]
    pub explore_steps: u64,
}

impl GymTaskSpec {
    fn default_rescale() -> bool {
        true
    }
    fn default_explore_steps() -> u64 {
        Self::DEFAULT_EXPLORE_STEPS
    }
    /// `explore_steps` when a task does not set it.
    pub const DEFAULT_EXPLORE_STEPS: u64 = 100_000;
    /// The largest `explore_steps`.
    pub const MAX_EXPLORE_STEPS: u64 = 100_000_000;
}

/// Settings of a point-mass maze.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MazeSpec {
    /// The map: generated (`diagonal`, `room-grid`) or given as text rows.
    pub layout: MazeLayout,
    /// Side length of one map cell in metres (the paper: 0.6, so a 5-cell room is 3 m wide).
    #[serde(default = "MazeSpec::default_scaling")]
    pub maze_size_scaling: f64,
    /// Where each episode starts: a room of a generated map or a cell of a text map.
    pub start: MazeLocation,
    /// Radius of a landmark disk in metres (the paper: 0.5).
    #[serde(default = "MazeSpec::default_radius")]
    pub landmark_radius: f64,
    /// Reset noise, uniform ± this fraction of `maze_size_scaling` per axis (Gymnasium: 0.25).
    #[serde(default = "MazeSpec::default_noise")]
    pub reset_noise: f64,
    /// Generated layouts: open cells per room side (the paper's 5; walls are one cell).
    #[serde(default = "MazeSpec::default_room_cells")]
    pub room_cells: usize,
    /// Generated layouts: open cells of a door, centred on its wall (the paper's 1).
    #[serde(default = "MazeSpec::default_door_cells")]
    pub door_cells: usize,
}

impl MazeSpec {
    fn default_scaling() -> f64 {
        0.6
    }
    fn default_radius() -> f64 {
        0.5
    }
    fn default_noise() -> f64 {
        0.25
    }
    fn default_room_cells() -> usize {
        5
    }
    fn default_door_cells() -> usize {
        1
    }
}

/// How the maze map is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum MazeLayout {
    /// N×N rooms, those with |r + c − (N − 1)| ≤ 1 (the paper's DiagonalMaze).
    Diagonal(usize),
    /// N×N rooms, every pair of 4-adjacent rooms joined by a door (the paper's Maze4x4).
    RoomGrid(usize),
    /// Text rows, `#` wall and `.` free, row 0 at the top (+y).
    Map(Vec<String>),
}

/// A place in a maze.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum MazeLocation {
    /// The centre of room `[row, column]` of a generated map.
    Room([usize; 2]),
    /// The centre of cell `[row, column]` of the map.
    Cell([usize; 2]),
}

/// Which reading of App. E.1's "at least 0.021 m above the surface of the table" a grasp
/// landmark uses (`stack.md` §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GraspRule {
    /// The cube's bottom face is ≥ 0.021 m above the table: lifted ~2 cm, as the grasp
    /// illustrations are; a cube tipped onto an edge does not count.
    #[default]
    Bottom,
    /// The cube's centre is ≥ 0.021 m above the table (robosuite's lift test).
    Centre,
}

/// Which scripted demonstrator draws a Stack task's illustrations and demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Demonstrator {
    /// Each demonstration draws its own grip point, approach and lift heights, via point,
    /// placement and speed (App. E.1: "a variety of grip locations and arm paths"), then
    /// carries ±0.1 action noise.
    #[default]
    Varied,
    /// One script for every demonstration (the fixtures' recording script), ±0.1 action
    /// noise only: what this project used before the varied demonstrator.
    Fixed,
}

impl Demonstrator {
    /// Its name in a task file.
    pub fn name(self) -> &'static str {
        match self {
            Demonstrator::Varied => "varied",
            Demonstrator::Fixed => "fixed",
        }
    }
}

/// Settings of the Stack family (`stack.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StackSpec {
    /// Mask a cube's observation components with −2 while the outward camera cannot see it
    /// (the `-Outwardview` variants).
    #[serde(default)]
    pub outward_view: bool,
    /// Cube side length in metres (the paper: both 0.04).
    #[serde(default = "StackSpec::default_cube")]
    pub cube_size: f64,
    /// Least x distance between the cubes at reset, metres (App. E.1: 0.05).
    #[serde(default = "StackSpec::default_sep")]
    pub min_separation: f64,
    /// Half-width of the x range the cubes are drawn from, metres (App. E.1: 0.2).
    #[serde(default = "StackSpec::default_range")]
    pub x_range: f64,
    /// Each cube's yaw at reset is drawn uniform in [0, yaw_range) radians (default 2π,
    /// robosuite's `UniformRandomSampler` with `rotation=None`; the paper is silent). A cube
    /// looks the same turned by a quarter turn, so π/2 gives the same physical resets with the
    /// cube quaternions the learner observes on a quarter of the arc; 0 turns no cube.
    #[serde(default = "StackSpec::default_yaw")]
    pub yaw_range: f64,
    /// How the simulated teacher reads a grasp landmark (default: bottom face).
    #[serde(default)]
    pub grasp_rule: GraspRule,
    /// The scripted demonstrator of the illustrations and the BC / Diffusion Policy
    /// demonstrations (default: varied).
    #[serde(default)]
    pub demonstrator: Demonstrator,
}

impl Default for StackSpec {
    /// StackAB's settings: no Outwardview, App. E.1's cubes and placement.
    fn default() -> Self {
        StackSpec {
            outward_view: false,
            cube_size: Self::default_cube(),
            min_separation: Self::default_sep(),
            x_range: Self::default_range(),
            yaw_range: Self::default_yaw(),
            grasp_rule: GraspRule::default(),
            demonstrator: Demonstrator::default(),
        }
    }
}

impl StackSpec {
    fn default_cube() -> f64 {
        0.04
    }
    fn default_sep() -> f64 {
        0.05
    }
    fn default_range() -> f64 {
        0.2
    }
    fn default_yaw() -> f64 {
        std::f64::consts::TAU
    }
}
