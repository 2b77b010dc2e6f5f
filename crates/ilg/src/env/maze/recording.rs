//! Replays trajectories recorded from MuJoCo's PointMaze (schema: `tests/data/pointmaze/README.md`)
//! through [`Walls::step`] and measures how far this simulator departs from them.

use serde::Deserialize;
use std::path::Path;

use super::{MazeMap, State, Walls};

/// A recorded trajectory file.
#[derive(Debug, Clone, Deserialize)]
pub struct Recording {
    /// Where the recording came from.
    pub source: String,
    /// Rows top (+y) to bottom, 1 = wall.
    pub maze_map: Vec<Vec<u8>>,
    /// Cell side length (m).
    pub maze_size_scaling: f64,
    /// Seconds per step.
    pub dt: f64,
    /// The episodes.
    pub episodes: Vec<RecordedEpisode>,
}

/// One recorded episode.
#[derive(Debug, Clone, Deserialize)]
pub struct RecordedEpisode {
    /// Position before the first action.
    pub init_qpos: [f64; 2],
    /// Velocity before the first action.
    pub init_qvel: [f64; 2],
    /// Raw actions passed to `env.step`.
    pub actions: Vec<[f64; 2]>,
    /// Position after each step.
    pub qpos: Vec<[f64; 2]>,
    /// Velocity after each step.
    pub qvel: Vec<[f64; 2]>,
}

/// How far one episode's replay departs from the recording (max abs over qpos and qvel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deviation {
    /// Steps in the episode.
    pub steps: usize,
    /// Largest deviation of a single step started from the recorded state.
    pub per_step: f64,
    /// Largest deviation over the first `open_loop_steps` steps run without re-syncing.
    pub open_loop: f64,
    /// The number of open-loop steps compared.
    pub open_loop_steps: usize,
}

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be read.
    #[error("cannot read {path}: {cause}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// Not the recording format.
    #[error("{path}: not a PointMaze recording: {cause}")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What the parser said.
        cause: serde_json::Error,
    },
    /// An episode whose arrays disagree in length.
    #[error("{path}: episode {episode} has {actions} actions, {qpos} qpos, {qvel} qvel")]
    Lengths {
        /// The file.
        path: std::path::PathBuf,
        /// The episode.
        episode: usize,
        /// Its actions.
        actions: usize,
        /// Its positions.
        qpos: usize,
        /// Its velocities.
        qvel: usize,
    },
}

impl Recording {
    /// Reads a recording.
    pub fn load(path: &Path) -> Result<Self, RecordingError> {
        let text = std::fs::read_to_string(path).map_err(|cause| RecordingError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        let r: Recording = serde_json::from_str(&text).map_err(|cause| RecordingError::Format {
            path: path.to_path_buf(),
            cause,
        })?;
        for (k, ep) in r.episodes.iter().enumerate() {
            if ep.qpos.len() != ep.actions.len() || ep.qvel.len() != ep.actions.len() {
                return Err(RecordingError::Lengths {
                    path: path.to_path_buf(),
                    episode: k,
                    actions: ep.actions.len(),
                    qpos: ep.qpos.len(),
                    qvel: ep.qvel.len(),
                });
            }
        }
        Ok(r)
    }

    /// Replays every episode; open loop over the first `open_loop_steps` steps.
    pub fn replay(&self, open_loop_steps: usize) -> Vec<Deviation> {
        let walls = Walls::new(MazeMap::from_grid(&self.maze_map), self.maze_size_scaling);
        let dev = |s: &State, p: &[f64; 2], v: &[f64; 2]| {
            (0..2)
                .map(|k| (s.pos[k] - p[k]).abs().max((s.vel[k] - v[k]).abs()))
                .fold(0.0, f64::max)
        };
        self.episodes
            .iter()
            .map(|ep| {
                let mut per_step: f64 = 0.0;
                let mut prev = State {
                    pos: ep.init_qpos,
                    vel: ep.init_qvel,
                };
                for k in 0..ep.actions.len() {
                    let mut s = prev;
                    walls.step(&mut s, ep.actions[k]);
                    per_step = per_step.max(dev(&s, &ep.qpos[k], &ep.qvel[k]));
                    prev = State {
                        pos: ep.qpos[k],
                        vel: ep.qvel[k],
                    };
                }
                let n = open_loop_steps.min(ep.actions.len());
                let mut s = State {
                    pos: ep.init_qpos,
                    vel: ep.init_qvel,
                };
                let mut open_loop: f64 = 0.0;
                for k in 0..n {
                    walls.step(&mut s, ep.actions[k]);
                    open_loop = open_loop.max(dev(&s, &ep.qpos[k], &ep.qvel[k]));
                }
                Deviation {
                    steps: ep.actions.len(),
                    per_step,
                    open_loop,
                    open_loop_steps: n,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn replay(name: &str) -> Vec<Deviation> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/pointmaze")
            .join(name);
        Recording::load(&path).expect("fixture").replay(200)
    }

    #[test]
    fn diagonal_3x3_fixture_replays_within_tolerance() {
        for (k, d) in replay("A1_diagonal3x3_s0.6.json").iter().enumerate() {
            assert!(
                d.per_step <= 1e-12,
                "episode {k}: per step {:e}",
                d.per_step
            );
            assert!(
                d.open_loop <= 1e-6,
                "episode {k}: open loop {:e}",
                d.open_loop
            );
        }
    }

    #[test]
    fn umaze_fixture_replays_within_tolerance() {
        for (k, d) in replay("A2_umaze_s1.json").iter().enumerate() {
            assert!(
                d.per_step <= 1e-12,
                "episode {k}: per step {:e}",
                d.per_step
            );
            assert!(
                d.open_loop <= 1e-6,
                "episode {k}: open loop {:e}",
                d.open_loop
            );
        }
    }
}
