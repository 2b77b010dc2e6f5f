//! Gymnasium environments through a Python bridge: one `python3` process (the bundled
//! `python/ilg_bridge.py`, run with `-c`) hosts every instance; each [`GymEnv`] is one instance
//! in it, and a clone is a new instance of the same spec (as [`crate::env::VecEnv`] and the
//! planner's estimation rollouts need). Requests and answers are JSON lines; floats cross
//! exactly (Python writes `repr`, serde_json reads with `float_roundtrip`).
//!
//! The interpreter is `$ILG_PYTHON` if set, else `scripts/setup-gym`'s `target/gym-venv` if it
//! exists, else `python3`; it needs `gymnasium` and `numpy` (and whatever package registers
//! the env: an id `module:Env-v0` imports `module` first, e.g.
//! `gymnasium_robotics:PointMaze_UMaze-v3`). A Dict observation space is flattened in its own
//! key order ([`GymEnv::obs_keys`]).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::{Env, EnvFault, Outcome};

/// The bridge script, bundled so that `ilg` works from any directory.
const SCRIPT: &str = include_str!("../../../../python/ilg_bridge.py");

/// Which Gymnasium env to make, and how actions map onto it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GymSpec {
    /// The registered id, e.g. `Pendulum-v1`.
    pub id: String,
    /// Keyword arguments of `gymnasium.make`.
    #[serde(default)]
    pub kwargs: serde_json::Map<String, Value>,
    /// Map actions in [−1, 1] (a tanh policy's range) affinely onto the action space's bounds;
    /// otherwise actions pass as they are.
    #[serde(default)]
    pub rescale_actions: bool,
}

/// Why the bridge failed.
#[derive(Debug, thiserror::Error)]
pub enum GymError {
    /// The interpreter could not be started.
    #[error(
        "cannot start the Gymnasium bridge with `{python}`: {cause} (run scripts/setup-gym, or set ILG_PYTHON to a Python with gymnasium and numpy)"
    )]
    Spawn {
        /// The interpreter.
        python: String,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The bridge process ended or its pipe broke.
    #[error("the Gymnasium bridge stopped answering ({0})")]
    Gone(String),
    /// The bridge answered with an error.
    #[error("Gymnasium ({env}): {message}")]
    Env {
        /// The env id.
        env: String,
        /// Python's message.
        message: String,
    },
}

struct Bridge {
    child: Child,
    stdin: ChildStdin,
    /// The bridge's answers, one line each, read by a thread so that a wait can time out.
    lines: Receiver<std::io::Result<String>>,
    next_id: u64,
    timeout: Duration,
}

/// How long the bridge may take to answer one request (`ILG_BRIDGE_TIMEOUT`, in seconds;
/// default 600: an env's `make` may import a large package, a step is milliseconds). A bridge
/// that is stopped (`kill -STOP`) or stuck ends the run with an error after this, not a hang.
fn bridge_timeout() -> Duration {
    let secs = std::env::var("ILG_BRIDGE_TIMEOUT")
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(600.0);
    Duration::from_secs_f64(secs.min(1e9))
}

fn read_lines(stdout: ChildStdout, tx: Sender<std::io::Result<String>>) {
    let mut r = BufReader::new(stdout);
    loop {
        let mut line = String::new();
        match r.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) => {
                if tx.send(Ok(line)).is_err() {
                    return;
                }
            }
            Err(e) => {
                let _ = tx.send(Err(e));
                return;
            }
        }
    }
}

/// The bridge's Python: `$ILG_PYTHON`, else the venv `scripts/setup-gym` makes
/// (`target/gym-venv`, found among this executable's ancestor folders, as `target/release/ilg`
/// sits in `target`), else `python3`.
fn bridge_python() -> String {
    if let Ok(p) = std::env::var("ILG_PYTHON") {
        return p;
    }
    let exe = std::env::current_exe().ok();
    for dir in exe.iter().flat_map(|e| e.ancestors().skip(1).take(3)) {
        let p = dir.join("gym-venv/bin/python");
        if p.is_file() {
            return p.to_string_lossy().into_owned();
        }
    }
    "python3".into()
}

impl Bridge {
    fn spawn() -> Result<Self, GymError> {
        let python = bridge_python();
        let mut child = Command::new(&python)
            .args(["-u", "-c", SCRIPT])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|cause| GymError::Spawn {
                python: python.clone(),
                cause,
            })?;
        let stdin = child.stdin.take().expect("invariant: piped");
        let stdout = child.stdout.take().expect("invariant: piped");
        let (tx, lines) = channel();
        std::thread::spawn(move || read_lines(stdout, tx));
        Ok(Bridge {
            child,
            stdin,
            lines,
            next_id: 0,
            timeout: bridge_timeout(),
        })
    }

    fn call(&mut self, env: &str, req: &Value) -> Result<Value, GymError> {
        let sent = writeln!(self.stdin, "{req}").and_then(|()| self.stdin.flush());
        if let Err(e) = sent {
            return Err(GymError::Gone(match self.exit_status() {
                Some(s) => format!("the Python process ended ({s})"),
                None => e.to_string(),
            }));
        }
        let gone = |e: &dyn std::fmt::Display| GymError::Gone(e.to_string());
        let line = match self.lines.recv_timeout(self.timeout) {
            Ok(Ok(line)) => line,
            Ok(Err(e)) => return Err(gone(&e)),
            Err(RecvTimeoutError::Timeout) => {
                // Stopped or stuck: it will not answer; end it so nothing waits on it.
                let _ = self.child.kill();
                return Err(GymError::Gone(format!(
                    "no answer within {:.0} s: the Python process is stopped or stuck \
                     (ILG_BRIDGE_TIMEOUT sets the limit, in seconds)",
                    self.timeout.as_secs_f64()
                )));
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(GymError::Gone(match self.exit_status() {
                    Some(s) => format!("end of output: the Python process ended ({s})"),
                    None => "end of output: the Python process closed its output".into(),
                }));
            }
        };
        let rep: Value = serde_json::from_str(&line)
            .map_err(|e| GymError::Gone(format!("unreadable answer {:?}: {e}", line.trim())))?;
        if let Some(msg) = rep.get("error").and_then(Value::as_str) {
            return Err(GymError::Env {
                env: env.to_string(),
                message: msg.to_string(),
            });
        }
        Ok(rep)
    }
}

impl Bridge {
    /// The bridge's exit status, if it has ended or ends within a second (its pipe closed:
    /// it is ending; give it a moment to say how).
    fn exit_status(&mut self) -> Option<std::process::ExitStatus> {
        for _ in 0..50 {
            if let Some(s) = self.child.try_wait().ok().flatten() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // Closing stdin ends the bridge's loop; kill in case it is stuck.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One Gymnasium env instance in the shared bridge process.
pub struct GymEnv {
    bridge: Arc<Mutex<Bridge>>,
    id: u64,
    spec: GymSpec,
    obs_dim: usize,
    act_dim: usize,
    low: Vec<f64>,
    high: Vec<f64>,
    obs_keys: Vec<(String, usize)>,
}

#[derive(Deserialize)]
struct Made {
    obs_dim: usize,
    act_dim: usize,
    act_low: Vec<f64>,
    act_high: Vec<f64>,
    #[serde(default)]
    obs_keys: Vec<(String, usize)>,
}

#[derive(Deserialize)]
struct Stepped {
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    truncated: bool,
}

#[derive(Deserialize)]
struct Observed {
    obs: Vec<f64>,
}

fn parse<T: for<'de> Deserialize<'de>>(env: &str, v: Value) -> Result<T, GymError> {
    serde_json::from_value(v).map_err(|e| GymError::Env {
        env: env.to_string(),
        message: format!("unexpected answer: {e}"),
    })
}

impl GymEnv {
    /// Starts a bridge process and makes the first instance of `spec` in it.
    pub fn new(spec: GymSpec) -> Result<Self, GymError> {
        Self::make(Arc::new(Mutex::new(Bridge::spawn()?)), spec).map_err(|e| match e {
            // A bridge that dies on its first request most likely lacks its packages.
            GymError::Gone(m) => GymError::Gone(format!(
                "{m}; is gymnasium installed for it? (scripts/setup-gym makes a venv with it)"
            )),
            e => e,
        })
    }

    fn make(bridge: Arc<Mutex<Bridge>>, spec: GymSpec) -> Result<Self, GymError> {
        let (id, made) = {
            let mut b = bridge
                .lock()
                .expect("invariant: the bridge lock is not poisoned");
            let id = b.next_id;
            b.next_id += 1;
            let rep = b.call(
                &spec.id,
                &json!({"op": "make", "id": id, "env": spec.id, "kwargs": spec.kwargs}),
            )?;
            (id, parse::<Made>(&spec.id, rep)?)
        };
        let parts: usize = made.obs_keys.iter().map(|(_, n)| n).sum();
        if !made.obs_keys.is_empty() && parts != made.obs_dim {
            return Err(GymError::Env {
                env: spec.id.clone(),
                message: format!(
                    "the observation's keys add up to {parts} values where the env said {}",
                    made.obs_dim
                ),
            });
        }
        Ok(GymEnv {
            bridge,
            id,
            obs_dim: made.obs_dim,
            act_dim: made.act_dim,
            low: made.act_low,
            high: made.act_high,
            obs_keys: made.obs_keys,
            spec,
        })
    }

    /// Another instance of the same spec in the same process.
    pub fn try_clone(&self) -> Result<Self, GymError> {
        Self::make(self.bridge.clone(), self.spec.clone())
    }

    fn call(&self, req: Value) -> Result<Value, GymError> {
        self.bridge
            .lock()
            .expect("invariant: the bridge lock is not poisoned")
            .call(&self.spec.id, &req)
    }

    /// The registered id the env was made from.
    pub fn spec_id(&self) -> &str {
        &self.spec.id
    }

    /// For a Dict observation space, its parts (name, size) in the order the flattened
    /// observation holds them (the space's key order, nested Dicts depth first with names
    /// joined by "."); empty for a Box observation space.
    pub fn obs_keys(&self) -> &[(String, usize)] {
        &self.obs_keys
    }

    /// Action bounds (low, high) per component.
    pub fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&self.low, &self.high)
    }

    /// Resets with `seed`; writes the observation.
    pub fn try_reset(&mut self, seed: u64, obs: &mut [f64]) -> Result<(), GymError> {
        let rep = self.call(json!({"op": "reset", "id": self.id, "seed": seed}))?;
        let o: Observed = parse(&self.spec.id, rep)?;
        self.write_obs(&o.obs, obs)
    }

    /// Copies an answer's observation into `obs`, or says that its length is wrong.
    fn write_obs(&self, got: &[f64], obs: &mut [f64]) -> Result<(), GymError> {
        if got.len() != obs.len() {
            return Err(GymError::Env {
                env: self.spec.id.clone(),
                message: format!(
                    "an observation of {} values where the env said {}",
                    got.len(),
                    obs.len()
                ),
            });
        }
        obs.copy_from_slice(got);
        Ok(())
    }

    /// Steps with `action`; writes the next observation.
    pub fn try_step(&mut self, action: &[f64], obs: &mut [f64]) -> Result<Outcome, GymError> {
        let a: Vec<f64> = if self.spec.rescale_actions {
            action
                .iter()
                .zip(self.low.iter().zip(&self.high))
                .map(|(&x, (&lo, &hi))| lo + (x.clamp(-1.0, 1.0) + 1.0) * 0.5 * (hi - lo))
                .collect()
        } else {
            action.to_vec()
        };
        let rep = self.call(json!({"op": "step", "id": self.id, "action": a}))?;
        let s: Stepped = parse(&self.spec.id, rep)?;
        self.write_obs(&s.obs, obs)?;
        Ok(Outcome {
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        })
    }

    /// Sets `env.unwrapped.<attr>` to `value` (e.g. Pendulum's `state`) and writes the
    /// observation of the new state (for replaying recorded trajectories).
    pub fn set_state(
        &mut self,
        attr: &str,
        value: &[f64],
        obs: &mut [f64],
    ) -> Result<(), GymError> {
        let rep = self.call(json!({"op": "set", "id": self.id, "attr": attr, "value": value}))?;
        let o: Observed = parse(&self.spec.id, rep)?;
        self.write_obs(&o.obs, obs)
    }
}

impl GymEnv {
    /// Puts the env in `state` and writes the observation there (a MuJoCo env's qpos then
    /// qvel, else the unwrapped env's `state`, e.g. Pendulum's [θ, θ̇]): illustrations given as
    /// states. The env must have been reset once.
    pub fn observe_state(&mut self, state: &[f64], obs: &mut [f64]) -> Result<(), GymError> {
        let rep = self.call(json!({"op": "observe", "id": self.id, "state": state}))?;
        let o: Observed = parse(&self.spec.id, rep)?;
        self.write_obs(&o.obs, obs)
    }
}

/// A Gymnasium-Robotics maze's layout, as its `maze` attribute holds it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MazeGrid {
    /// The grid, row by row: 1 for a wall cell, 0 for a free one (its "r", "g" and "c"
    /// cells included).
    pub map: Vec<Vec<u8>>,
    /// The side of a cell (`maze_size_scaling`), m.
    pub scaling: f64,
}

impl GymEnv {
    /// The maze of a Gymnasium-Robotics maze env (PointMaze, AntMaze): what `ilg render`
    /// draws; an error for any other env.
    pub fn maze_grid(&self) -> Result<MazeGrid, GymError> {
        let rep = self.call(json!({"op": "maze", "id": self.id}))?;
        let grid: MazeGrid = parse(&self.spec.id, rep)?;
        let cols = grid.map.first().map_or(0, Vec::len);
        let fault = |message: String| GymError::Env {
            env: self.spec.id.clone(),
            message,
        };
        if cols == 0 || grid.map.iter().any(|row| row.len() != cols) {
            return Err(fault(format!(
                "the maze's grid is not a rectangle of cells ({} rows of lengths {:?})",
                grid.map.len(),
                grid.map.iter().map(Vec::len).collect::<Vec<_>>()
            )));
        }
        if !(grid.scaling > 0.0 && grid.scaling.is_finite()) {
            return Err(fault(format!(
                "the maze's cell size is {}, not a positive length",
                grid.scaling
            )));
        }
        Ok(grid)
    }
}

impl Drop for GymEnv {
    fn drop(&mut self) {
        if let Ok(mut b) = self.bridge.lock() {
            let _ = b.call(&self.spec.id, &json!({"op": "close", "id": self.id}));
        }
    }
}

impl Clone for GymEnv {
    /// A new instance of the same spec; raises an [`EnvFault`] if the bridge cannot make one
    /// (it made this one already, so that means the process died).
    fn clone(&self) -> Self {
        self.try_clone()
            .unwrap_or_else(|e| EnvFault::raise(format!("making another {}: {e}", self.spec.id)))
    }
}

impl Env for GymEnv {
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// Raises an [`EnvFault`] with the bridge's message if it fails (use
    /// [`GymEnv::try_reset`] to handle it in place).
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        self.try_reset(seed, obs)
            .unwrap_or_else(|e| EnvFault::raise(format!("resetting {}: {e}", self.spec.id)))
    }
    /// Raises an [`EnvFault`] with the bridge's message if it fails (use
    /// [`GymEnv::try_step`] to handle it in place).
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome {
        self.try_step(action, obs)
            .unwrap_or_else(|e| EnvFault::raise(format!("stepping {}: {e}", self.spec.id)))
    }
}
