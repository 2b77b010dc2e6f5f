//! The simulated maze teacher: landmarks are disks judged on position only. Illustrations are
//! one observation at the centre plus uniform draws in the disk, velocity 0, the same set for
//! the same request (`point-maze.md`).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::config::{MazeLocation, MazeSpec};
use crate::env::maze::{Disk, MapError, MazeMap};
use crate::graph::{Ilg, Landmark, VertexId};
use crate::teacher::{Rollout, Teacher, TeacherError, Verdict};

/// Why a vertex's landmark has no place in the maze.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LandmarkError {
    /// The maze itself is not usable.
    #[error(transparent)]
    Map(MapError),
    /// The landmark names a wall or a place outside the maze.
    #[error("vertex \"{vertex}\": {cause}")]
    Place {
        /// The vertex.
        vertex: String,
        /// Why.
        cause: MapError,
    },
    /// Not a maze landmark.
    #[error("vertex \"{vertex}\": {landmark} is not a maze landmark")]
    NotMaze {
        /// The vertex.
        vertex: String,
        /// The landmark, as written.
        landmark: String,
    },
}

/// The disk of every vertex that has a maze landmark.
pub fn landmark_disks(ilg: &Ilg, spec: &MazeSpec) -> Result<Vec<Option<Disk>>, LandmarkError> {
    let map = MazeMap::from_spec(spec).map_err(LandmarkError::Map)?;
    let s = spec.maze_size_scaling;
    ilg.vertices
        .iter()
        .map(|v| {
            let at = |loc| {
                map.locate(&loc, s).map_err(|cause| LandmarkError::Place {
                    vertex: v.name.clone(),
                    cause,
                })
            };
            Ok(match &v.landmark {
                None => None,
                Some(Landmark::Room(rc)) => Some(Disk {
                    center: at(MazeLocation::Room(*rc))?,
                    radius: spec.landmark_radius,
                }),
                Some(Landmark::Cell(ij)) => Some(Disk {
                    center: at(MazeLocation::Cell(*ij))?,
                    radius: spec.landmark_radius,
                }),
                Some(Landmark::Disk { center, radius }) => Some(Disk {
                    center: *center,
                    radius: *radius,
                }),
                Some(other) => {
                    return Err(LandmarkError::NotMaze {
                        vertex: v.name.clone(),
                        landmark: format!("{other:?}"),
                    });
                }
            })
        })
        .collect()
}

/// Answers illustration requests and success queries from the landmark disks.
#[derive(Debug, Clone)]
pub struct MazeTeacher {
    names: Vec<String>,
    disks: Vec<Option<Disk>>,
    seed: u64,
}

impl MazeTeacher {
    /// A teacher for `ilg` in the maze `spec`; `seed` fixes the illustrations.
    pub fn new(ilg: &Ilg, spec: &MazeSpec, seed: u64) -> Result<Self, LandmarkError> {
        Ok(MazeTeacher {
            names: ilg.vertices.iter().map(|v| v.name.clone()).collect(),
            disks: landmark_disks(ilg, spec)?,
            seed,
        })
    }

    /// The disks, per vertex.
    pub fn disks(&self) -> &[Option<Disk>] {
        &self.disks
    }

    fn disk(&self, v: VertexId) -> Result<Disk, TeacherError> {
        self.disks[v].ok_or_else(|| TeacherError::Unknown {
            vertex: self.names[v].clone(),
            reason: "it has no landmark in the task file".into(),
        })
    }
}

impl Teacher for MazeTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        let d = self.disk(v)?;
        // The same request gets the same answer: seed from (teacher seed, vertex, path).
        let mut rng = ChaCha8Rng::seed_from_u64(request_seed(self.seed, v, path));
        Ok((0..count)
            .map(|k| {
                if k == 0 {
                    vec![d.center[0], d.center[1], 0.0, 0.0]
                } else {
                    // Uniform in the disk: radius ∝ √u.
                    let r = d.radius * rng.random::<f64>().sqrt();
                    let a = rng.random_range(0.0..std::f64::consts::TAU);
                    vec![
                        d.center[0] + r * a.cos(),
                        d.center[1] + r * a.sin(),
                        0.0,
                        0.0,
                    ]
                }
            })
            .collect())
    }

    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        let d = self.disk(v)?;
        Ok(judge(rollout, |o, _| d.contains(o)))
    }
}

/// The seed of an illustration request: fixed by (teacher seed, vertex, path), so the same
/// request gets the same answer.
pub(crate) fn request_seed(seed: u64, v: VertexId, path: &[VertexId]) -> u64 {
    path.iter()
        .fold(splitmix64(seed ^ splitmix64(v as u64)), |acc, &u| {
            splitmix64(acc ^ splitmix64(u as u64 + 1))
        })
}

/// A simulated teacher's verdict on `rollout` for a landmark given by `inside(obs, truth)`:
/// success if the last step is inside; the entry step is the first step inside.
pub(crate) fn judge(rollout: &Rollout, inside: impl Fn(&[f64], &[f64]) -> bool) -> Verdict {
    let n = rollout.len();
    let at = |t: usize| inside(rollout.at(t), rollout.truth_at(t));
    let success = n > 0 && at(n - 1);
    Verdict {
        success,
        entry_step: if success {
            (0..n).find(|&t| at(t))
        } else {
            None
        },
    }
}

/// [`judge`] for landmarks that may already hold when a segment starts: the entry step is the
/// first step at which the rollout came into the landmark from outside it, or 0 if it holds at
/// every step. A landmark that holds at the first step and then stops holding was not entered
/// by the segment's actions: under the Stack teacher's centre reading, a cube dropped from
/// 1 cm at reset is "lifted" until it lands one step later, and counting that as the entry
/// would cut the edge's horizon to the slack.
#[cfg_attr(not(any(feature = "stack", test)), allow(dead_code))]
pub(crate) fn judge_entered(rollout: &Rollout, inside: impl Fn(&[f64], &[f64]) -> bool) -> Verdict {
    let n = rollout.len();
    let held: Vec<bool> = (0..n)
        .map(|t| inside(rollout.at(t), rollout.truth_at(t)))
        .collect();
    let success = held.last() == Some(&true);
    let entry = (1..n).find(|&t| held[t] && !held[t - 1]).unwrap_or(0);
    Verdict {
        success,
        entry_step: success.then_some(entry),
    }
}

/// SplitMix64's finaliser: a fixed, well-mixing map from u64 to u64 (stable across Rust
/// versions, unlike `DefaultHasher`), to derive the seed of an illustration request.
pub(crate) fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rollout of one-component observations, the values given.
    fn rollout(xs: &[f64]) -> Rollout {
        let mut r = Rollout::new(1);
        for &x in xs {
            r.push(&[x]);
        }
        r
    }

    #[test]
    fn a_landmark_held_only_at_the_start_is_entered_when_the_rollout_comes_back() {
        let inside = |o: &[f64], _: &[f64]| o[0] > 0.5;
        // (values, judge's entry, judge_entered's entry); success = the last step inside.
        for (xs, first, entered) in [
            (&[0.0, 1.0, 1.0][..], Some(1), Some(1)),
            (&[0.0, 1.0, 0.0, 1.0][..], Some(1), Some(1)),
            // Held at reset (the dropped cube), left, then lifted at step 3.
            (&[1.0, 0.0, 0.0, 1.0, 1.0][..], Some(0), Some(3)),
            // Held all along: entered at the start.
            (&[1.0, 1.0, 1.0][..], Some(0), Some(0)),
            (&[1.0, 0.0][..], None, None),
            (&[][..], None, None),
        ] {
            let r = rollout(xs);
            let (a, b) = (judge(&r, inside), judge_entered(&r, inside));
            assert_eq!(a.success, first.is_some(), "{xs:?}");
            assert_eq!(b.success, a.success, "{xs:?}");
            assert_eq!((a.entry_step, b.entry_step), (first, entered), "{xs:?}");
        }
    }
}
