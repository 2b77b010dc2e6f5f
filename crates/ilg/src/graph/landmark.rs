//! Landmark definitions: what region of the state space a vertex stands for. Only simulated
//! teachers read them; the learner sees a landmark through illustrations and query answers.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// (`landmark = { box = { low = [...], high = [...] } }`, `inf` allowed), or, for a Dict
    /// observation space, bounds on named parts with the rest unbounded
    /// (`landmark = { box = { keys = { achieved_goal = { low = [...], high = [...] } } } }`).
    #[serde(rename = "box")]
    ObsBox {
        /// Lower bounds, one per observation component (empty when `keys` is given).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        low: Vec<f64>,
        /// Upper bounds, one per observation component (empty when `keys` is given).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        high: Vec<f64>,
        /// Bounds on parts of a Dict observation, by key (`ilg check` lists the keys).
        #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
        keys: BTreeMap<String, KeyBounds>,
    },
}

/// The bounds of one named part of a Dict observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyBounds {
    /// Lower bounds, one per component of the part.
    pub low: Vec<f64>,
    /// Upper bounds, one per component of the part.
    pub high: Vec<f64>,
}

/// Checks one list of box bounds: as many `low` as `high`, at least one, low ≤ high with no
/// NaN (infinities allowed, but not an empty side such as low = +inf).
pub fn check_bounds(low: &[f64], high: &[f64]) -> Result<(), String> {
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
        .position(|(l, h)| !(l <= h && *l < f64::INFINITY && *h > f64::NEG_INFINITY))
    {
        Some(i) => Err(format!(
            "box component {i}: need low ≤ high (not NaN; inf allowed), got {} and {}",
            low[i], high[i]
        )),
        None => Ok(()),
    }
}

/// Where key `key` lies in a flattened Dict observation whose parts are `obs_keys` (name,
/// size, in order): its first component and its size; None if there is no such key.
pub fn key_span(obs_keys: &[(String, usize)], key: &str) -> Option<(usize, usize)> {
    let mut at = 0;
    for (k, n) in obs_keys {
        if k == key {
            return Some((at, *n));
        }
        at += n;
    }
    None
}

/// A `box` landmark's bounds over the whole flattened observation: `low`/`high` as written, or
/// for bounds by key, each part placed where `obs_keys` (name, size, in order) puts it and
/// every other component unbounded. The error names the unknown key or the wrong size.
pub fn resolve_box(
    low: &[f64],
    high: &[f64],
    keys: &BTreeMap<String, KeyBounds>,
    obs_keys: &[(String, usize)],
) -> Result<(Vec<f64>, Vec<f64>), String> {
    if keys.is_empty() {
        return Ok((low.to_vec(), high.to_vec()));
    }
    if obs_keys.is_empty() {
        return Err(
            "bounds by `keys` need a Dict observation space; this env's is a Box (give `low` \
             and `high` over the whole observation)"
                .into(),
        );
    }
    let dim: usize = obs_keys.iter().map(|(_, n)| n).sum();
    let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; dim], vec![f64::INFINITY; dim]);
    for (key, b) in keys {
        let Some((start, n)) = key_span(obs_keys, key) else {
            let names: Vec<&str> = obs_keys.iter().map(|(k, _)| k.as_str()).collect();
            return Err(format!(
                "no observation key `{key}` (the env's keys, in order: {})",
                names.join(", ")
            ));
        };
        let at = start + n;
        if b.low.len() != n || b.high.len() != n {
            return Err(format!(
                "key `{key}` has {n} components, its bounds {} and {}",
                b.low.len(),
                b.high.len()
            ));
        }
        lo[start..at].copy_from_slice(&b.low);
        hi[start..at].copy_from_slice(&b.high);
    }
    Ok((lo, hi))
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
