//! Landmark definitions: what region of the state space a vertex stands for. Only simulated
//! teachers read them; the learner sees a landmark through illustrations and query answers.

use serde::{Deserialize, Serialize};

/// A landmark definition, tagged by its kind (`landmark = { room = [2, 0] }`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Landmark {
    /// Point maze: the disk of the env's `landmark_radius` around the centre of room
    /// `[row, column]` (row 0 at the top) of a generated maze.
    Room([usize; 2]),
    /// Point maze: the disk around the centre of cell `[row, column]` of the map.
    Cell([usize; 2]),
    /// Point maze: an explicit disk, `center` in metres and `radius` in metres.
    Disk {
        /// Centre (x, y) in metres, in the maze's world frame.
        center: [f64; 2],
        /// Radius in metres.
        radius: f64,
    },
    /// Stack: the named cube ("A" or "B") held with its bottom face ≥ 0.021 m above the table.
    Grasp(Cube),
    /// Stack: one cube on the other, not grasped, in contact (robosuite's success test);
    /// `either` accepts both orders (StackChoice).
    Stack(StackOrder),
    /// Gymnasium: the observations with low[i] ≤ obs[i] ≤ high[i] for every component
    /// (`landmark = { box = { low = [...], high = [...] } }`).
    #[serde(rename = "box")]
    ObsBox {
        /// Lower bounds, one per observation component.
        low: Vec<f64>,
        /// Upper bounds, one per observation component.
        high: Vec<f64>,
    },
}

impl Landmark {
    /// For a `box` landmark: is `obs` inside it?
    pub fn box_contains(low: &[f64], high: &[f64], obs: &[f64]) -> bool {
        obs.len() == low.len()
            && obs
                .iter()
                .zip(low.iter().zip(high))
                .all(|(o, (l, h))| *l <= *o && *o <= *h)
    }
}

/// One of the two cubes of the Stack family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cube {
    /// The red cube, nearer the robot.
    A,
    /// The green cube, farther from the robot.
    B,
}

/// Which cube must end up on top.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StackOrder {
    /// A on B.
    AOnB,
    /// B on A.
    BOnA,
    /// Either order.
    Either,
}

impl Landmark {
    /// True for landmarks of the point-maze family.
    pub fn is_maze(&self) -> bool {
        matches!(
            self,
            Landmark::Room(_) | Landmark::Cell(_) | Landmark::Disk { .. }
        )
    }
}
