//! Landmarks as regions of observations ([`Region`]), the simulated teacher of `box` landmarks
//! ([`BoxTeacher`]) and the teacher of a run, whichever kind ([`AnyTeacher`]).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::maze::{MazeTeacher, judge, request_seed};
use super::{Rollout, Teacher, TeacherError, Verdict};
use crate::env::maze::Disk;
use crate::graph::{Landmark, VertexId};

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
    /// A teacher of the vertices `names`, whose landmarks are `regions` (boxes), drawing
    /// illustrations from `seed`.
    pub fn new(names: Vec<String>, regions: Vec<Option<Region>>, seed: u64) -> Self {
        BoxTeacher {
            names,
            regions,
            seed,
        }
    }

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
