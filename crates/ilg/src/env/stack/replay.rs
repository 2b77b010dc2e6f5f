//! Replays a Stack fixture (recorded from robosuite by the fixtures' `record_fixture.py`:
//! per episode the initial integration state, the controller's posture target, and per env
//! step the action, the resulting qpos, qvel, warm start, unmasked obs55 and 8 landmark
//! flags) through [`StackEnv`], and measures how far this env departs from robosuite.

use std::path::Path;

use serde::Deserialize;

use super::osc::ARM;
use super::{GraspRule, OBS_DIM, StackEnv};

/// Why a fixture cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum FixtureError {
    /// Unreadable.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// Not the fixture format.
    #[error("{path}: not a Stack fixture: {reason}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// One recorded episode.
#[derive(Debug, Clone, Deserialize)]
pub struct Episode {
    /// mj_getState(mjSTATE_INTEGRATION) after reset.
    pub init_state: Vec<f64>,
    /// The controller's nullspace target.
    pub initial_joint: Vec<f64>,
    /// Actions, 7 per step.
    pub actions: Vec<Vec<f64>>,
    /// qpos after each step.
    pub qpos: Vec<Vec<f64>>,
    /// qvel after each step.
    pub qvel: Vec<Vec<f64>>,
    /// The solver's warm start after each step.
    pub qacc_warmstart: Vec<Vec<f64>>,
    /// The unmasked 55-D observation after each step.
    pub obs55: Vec<Vec<f64>>,
    /// The landmark flags after each step, in [`Fixture::landmark_cols`] order.
    pub landmarks: Vec<Vec<u8>>,
    /// The controls robosuite wrote at each substep of each step (25 × 9 per step).
    #[serde(default)]
    pub ctrl: Vec<Vec<Vec<f64>>>,
}

/// A fixture file.
#[derive(Debug, Clone, Deserialize)]
pub struct Fixture {
    /// Where it was recorded.
    pub source: String,
    /// Physics substeps per env step (25).
    pub substeps: usize,
    /// Names of the landmark flags.
    pub landmark_cols: Vec<String>,
    /// The episodes.
    pub episodes: Vec<Episode>,
}

/// The flags this replay can compute, by fixture column name.
const COLUMNS: [&str; 8] = [
    "graspA_centre",
    "graspB_centre",
    "graspA_bottom",
    "graspB_bottom",
    "stackAB",
    "stackBA",
    "check_grasp_A",
    "check_grasp_B",
];

impl Fixture {
    /// Reads a fixture, gzipped (by its magic bytes) or not.
    pub fn load(path: &Path) -> Result<Fixture, FixtureError> {
        let shown = path.display().to_string();
        let text = crate::env::read_maybe_gzip(path).map_err(|source| FixtureError::Io {
            path: shown.clone(),
            source,
        })?;
        let f: Fixture = serde_json::from_slice(&text).map_err(|e| FixtureError::Format {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        f.check().map_err(|reason| FixtureError::Format {
            path: shown,
            reason,
        })?;
        Ok(f)
    }

    fn check(&self) -> Result<(), String> {
        if self.substeps != super::SUBSTEPS {
            return Err(format!("{} substeps; the env takes 25", self.substeps));
        }
        for c in &self.landmark_cols {
            if !COLUMNS.contains(&c.as_str()) {
                return Err(format!("unknown landmark column \"{c}\""));
            }
        }
        for (k, e) in self.episodes.iter().enumerate() {
            let t = e.actions.len();
            let lens = [
                e.qpos.len(),
                e.qvel.len(),
                e.qacc_warmstart.len(),
                e.obs55.len(),
            ];
            if lens.iter().any(|&n| n != t) || (!e.landmarks.is_empty() && e.landmarks.len() != t) {
                return Err(format!("episode {k}: per-step arrays of different lengths"));
            }
            if e.initial_joint.len() != ARM {
                return Err(format!("episode {k}: initial_joint needs {ARM} values"));
            }
            let bad = e.actions.iter().any(|a| a.len() != 7)
                || e.qpos.iter().any(|q| q.len() != 23)
                || e.qvel
                    .iter()
                    .chain(&e.qacc_warmstart)
                    .any(|v| v.len() != 21)
                || e.obs55.iter().any(|o| o.len() != OBS_DIM)
                || e.landmarks
                    .iter()
                    .any(|l| l.len() != self.landmark_cols.len());
            if bad {
                return Err(format!(
                    "episode {k}: a step has the wrong number of values"
                ));
            }
        }
        Ok(())
    }
}

/// How one episode's replay departed from the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Deviation {
    /// Steps replayed.
    pub steps: usize,
    /// Largest |Δ| of qpos and qvel after a step started from the recorded state.
    pub per_step: f64,
    /// Largest |Δ| of the unmasked obs55 after a re-synced step.
    pub obs: f64,
    /// Steps compared open loop.
    pub open_loop_steps: usize,
    /// Largest |Δ| of qpos and qvel over the first `open_loop_steps` steps of the episode run
    /// from its initial state with the recorded actions.
    pub open_loop: f64,
    /// Steps where a landmark flag computed here differs from the recorded one (re-synced).
    pub disagreements: usize,
    /// Largest |Δ| of the controls at each step's first substep, from the recorded state,
    /// against robosuite's (NaN if the fixture has no controls).
    pub first_ctrl: f64,
    /// Each re-synced step's largest |Δ| of qpos and qvel.
    pub step_devs: Vec<f64>,
}

impl Deviation {
    /// Re-synced steps whose deviation exceeds `tol`.
    pub fn steps_beyond(&self, tol: f64) -> usize {
        self.step_devs.iter().filter(|&&d| d > tol).count()
    }
}

fn max_dev(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn flags(env: &StackEnv) -> [bool; 8] {
    let t = env.true_state();
    [
        t.lifted(0, GraspRule::Centre),
        t.lifted(1, GraspRule::Centre),
        t.lifted(0, GraspRule::Bottom),
        t.lifted(1, GraspRule::Bottom),
        t.stacked(0),
        t.stacked(1),
        t.grasped[0],
        t.grasped[1],
    ]
}

/// Replays `episode` in `env` (its spec's Outwardview is irrelevant: obs55 is compared
/// unmasked), `open_loop_steps` of it open loop.
pub fn replay(
    env: &mut StackEnv,
    fixture: &Fixture,
    episode: &Episode,
    open_loop_steps: usize,
) -> Deviation {
    let initial: [f64; ARM] = episode.initial_joint[..].try_into().expect("checked");
    let mut obs = vec![0.0; OBS_DIM];
    let cols: Vec<usize> = fixture
        .landmark_cols
        .iter()
        .map(|c| COLUMNS.iter().position(|x| x == c).expect("checked"))
        .collect();
    let steps = episode.actions.len();
    let (mut per_step, mut obs_dev, mut disagreements) = (0.0f64, 0.0f64, 0);
    let mut first_ctrl = if episode.ctrl.len() == steps {
        0.0f64
    } else {
        f64::NAN
    };
    let mut step_devs = Vec::with_capacity(steps);
    env.reset_to(&episode.init_state, initial, &mut obs);
    let mut grip = [0.0; 2];
    for t in 0..steps {
        if t > 0 {
            env.resync(
                &episode.qpos[t - 1],
                &episode.qvel[t - 1],
                &episode.qacc_warmstart[t - 1],
                grip,
            );
        }
        env.advance_with(&episode.actions[t], |k, c| {
            if k == 0
                && let Some(rec) = episode.ctrl.get(t).and_then(|r| r.first())
            {
                first_ctrl = first_ctrl.max(max_dev(c, rec));
            }
        });
        grip = env.osc().grip();
        env.observe_raw(&mut obs);
        let d = env.data();
        let dev = max_dev(d.qpos(), &episode.qpos[t]).max(max_dev(d.qvel(), &episode.qvel[t]));
        step_devs.push(dev);
        per_step = per_step.max(dev);
        obs_dev = obs_dev.max(max_dev(&obs, &episode.obs55[t]));
        if let Some(rec) = episode.landmarks.get(t) {
            let mine = flags(env);
            if cols.iter().zip(rec).any(|(&c, &r)| mine[c] != (r != 0)) {
                disagreements += 1;
            }
        }
    }
    let n = open_loop_steps.min(steps);
    env.reset_to(&episode.init_state, initial, &mut obs);
    let mut open_loop = 0.0f64;
    for t in 0..n {
        env.advance(&episode.actions[t]);
        let d = env.data();
        open_loop = open_loop
            .max(max_dev(d.qpos(), &episode.qpos[t]))
            .max(max_dev(d.qvel(), &episode.qvel[t]));
    }
    Deviation {
        steps,
        per_step,
        obs: obs_dev,
        open_loop_steps: n,
        open_loop,
        disagreements,
        first_ctrl,
        step_devs,
    }
}
