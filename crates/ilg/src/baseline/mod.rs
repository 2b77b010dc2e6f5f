//! Baselines the paper compares ILG-Learn with (§5, App. D), run on the same tasks and judged
//! by the same 1000-rollout any-time whole-task success.
//!
//! ```text
//! RUN/run.json          what was asked: command, seed, task, settings
//! RUN/task.toml         the task file as given
//! RUN/metrics.csv       one row per validation measurement
//! RUN/result.json       the outcome, with the evaluation of the kept network
//! RUN/policy.safetensors the kept network and its observation standardisation
//! ```

pub mod bc;
pub mod rce;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::env::maze::MazeTask;
use crate::learn::checkpoint::{Loaded, TensorFile};
use crate::learn::mlp::Mlp;
use crate::planner::PathPolicy;
use crate::run::eval::{EvalResult, Trajectory, evaluate_path};
use crate::run::{EVAL_SEED, RunError, write_atomic};
use crate::spec::{Task, VertexId};
use bc::{BcConfig, BcLearner, BcPolicy, maze_demos};

/// What `ilg baseline bc` was asked, in run.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcInfo {
    /// ilg's version.
    pub version: String,
    /// The command line.
    pub command: Vec<String>,
    /// The seed (demonstrations, weights, minibatches).
    pub seed: u64,
    /// The task's name.
    pub task: String,
    /// Rollouts of the evaluation at each validation measurement (0: none).
    pub eval_episodes: usize,
    /// The settings.
    pub bc: BcConfig,
}

/// One row of a BC run's metrics.csv.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcRow {
    /// Gradient steps so far.
    pub step: usize,
    /// Mean minibatch loss since the previous row.
    #[serde(rename = "train/loss")]
    pub train_loss: f64,
    /// Loss over the validation pairs.
    #[serde(rename = "val/loss")]
    pub val_loss: f64,
    /// Whole-task any-time success of the current network (if evaluated).
    #[serde(rename = "eval/success_rate")]
    pub success_rate: Option<f64>,
    /// Wall-clock seconds so far.
    #[serde(rename = "time/wall_s")]
    pub wall_s: f64,
}

/// The outcome of a BC run, in result.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcResult {
    /// The task.
    pub task: String,
    /// The seed.
    pub seed: u64,
    /// Training demonstrations, and the pairs they gave.
    pub demos: usize,
    /// Training pairs.
    pub train_pairs: usize,
    /// Validation pairs.
    pub val_pairs: usize,
    /// Demonstrations that missed the final landmark and were replaced.
    pub failed_demos: usize,
    /// Gradient steps taken.
    pub steps: usize,
    /// The step of the kept (lowest validation loss) network.
    pub best_step: usize,
    /// Its validation loss.
    pub best_val_loss: f64,
    /// Its evaluation.
    pub eval: EvalResult,
    /// Wall-clock seconds (demonstrations, training, evaluations).
    pub wall_s: f64,
}

/// Called after each validation measurement: the row and whether it is the best so far.
pub type BcProgress<'a> = &'a mut dyn FnMut(&BcRow, bool);

/// Trains behaviour cloning on `task` into the new or empty `dir`; evaluates the kept network
/// over `final_episodes` rollouts.
pub fn run_bc(
    task: &Task,
    task_text: &str,
    info: &BcInfo,
    dir: &Path,
    final_episodes: usize,
    progress: BcProgress,
) -> Result<BcResult, RunError> {
    info.bc.validate().map_err(RunError::Task)?;
    let mt = MazeTask::new(task).map_err(RunError::Task)?;
    if dir.exists() && std::fs::read_dir(dir).map_err(io(dir))?.next().is_some() {
        return Err(RunError::Dir(format!(
            "run directory {} already exists and is not empty: choose another --out",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    write_atomic(&dir.join("task.toml"), task_text.as_bytes())?;
    let json = serde_json::to_vec_pretty(info).expect("invariant: plain data serialises");
    write_atomic(&dir.join("run.json"), &json)?;

    let started = Instant::now();
    let data = maze_demos(&mt, &info.bc, info.seed).map_err(RunError::Task)?;
    let failed = data.failed;
    let (od, ad) = (4, 2);
    let mut learner = BcLearner::new(info.bc.clone(), data, od, ad, info.seed);
    let evaluate = |p: &BcPolicy, episodes: usize| {
        let policy = PathPolicy::default().then(p.clone(), mt.horizon);
        let disks = &mt.disks;
        let inside = |v: VertexId, obs: &[f64]| disks[v].is_some_and(|d| d.contains(obs));
        let mut env = mt.env.clone();
        evaluate_path(
            &mut env,
            &policy,
            &mt.route,
            &task.ilg.finals,
            &inside,
            episodes,
            EVAL_SEED,
        )
    };
    let cfg = &info.bc;
    let mut rows: Vec<BcRow> = Vec::new();
    let (mut best, mut best_step, mut best_val, mut since) = (learner.policy(), 0, f64::MAX, 0);
    while learner.steps() < cfg.max_steps && since < cfg.patience {
        let k = cfg.eval_every.min(cfg.max_steps - learner.steps());
        let train_loss = learner.train_steps(k).map_err(RunError::Task)?;
        let val_loss = learner.val_loss();
        let improved = val_loss < best_val;
        if improved {
            best = learner.policy();
            (best_step, best_val, since) = (learner.steps(), val_loss, 0);
        } else {
            since += 1;
        }
        let success_rate =
            (info.eval_episodes > 0).then(|| evaluate(&learner.policy(), info.eval_episodes));
        let row = BcRow {
            step: learner.steps(),
            train_loss,
            val_loss,
            success_rate: success_rate.map(|e| e.success_rate),
            wall_s: started.elapsed().as_secs_f64(),
        };
        progress(&row, improved);
        rows.push(row);
        write_metrics(dir, &rows)?;
    }
    let eval = evaluate(&best, final_episodes.max(1));
    save_bc_policy(&dir.join("policy.safetensors"), &best, mt.horizon)?;
    let result = BcResult {
        task: task.name.clone(),
        seed: info.seed,
        demos: cfg.demos,
        train_pairs: learner.train_pairs(),
        val_pairs: learner.val_pairs(),
        failed_demos: failed,
        steps: learner.steps(),
        best_step,
        best_val_loss: best_val,
        eval,
        wall_s: started.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_vec_pretty(&result).expect("invariant: plain data serialises");
    write_atomic(&dir.join("result.json"), &json)?;
    Ok(result)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |cause| RunError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

fn write_metrics(dir: &Path, rows: &[BcRow]) -> Result<(), RunError> {
    let path: PathBuf = dir.join("metrics.csv");
    let err = |e: &dyn std::fmt::Display| RunError::Dir(format!("{}: {e}", path.display()));
    let mut csv = csv::Writer::from_writer(Vec::new());
    for r in rows {
        csv.serialize(r).map_err(|e| err(&e))?;
    }
    let bytes = csv.into_inner().map_err(|e| err(&e))?;
    write_atomic(&path, &bytes)
}

/// Saves a BC policy (network, standardisation, whole-task horizon) under `bc`.
pub fn save_bc_policy(path: &Path, p: &BcPolicy, horizon: usize) -> Result<(), RunError> {
    let mut tf = TensorFile::default();
    tf.f32("bc.net".into(), &p.net.params);
    tf.f32("bc.obs_mean".into(), &p.mean);
    tf.f32("bc.obs_std".into(), &p.std);
    tf.meta("bc.sizes".into(), &p.net.sizes);
    tf.meta("bc.horizon".into(), &horizon);
    Ok(tf.write(path)?)
}

/// Reads a BC policy saved by [`save_bc_policy`], with its horizon.
pub fn load_bc_policy(path: &Path) -> Result<(BcPolicy, usize), RunError> {
    let l = Loaded::read(path)?;
    let net = Mlp {
        sizes: l.meta("bc.sizes")?,
        params: l.f32("bc.net")?,
    };
    let p = BcPolicy::new(net, l.f32("bc.obs_mean")?, l.f32("bc.obs_std")?);
    Ok((p, l.meta("bc.horizon")?))
}

/// A finished BC run directory: its task and `n` rollouts (x, y) of its kept network from the
/// evaluation starts, for pictures. `None` if `dir` is not a BC run.
pub fn bc_run_rollouts(dir: &Path, n: u64) -> Result<Option<(Task, Vec<Trajectory>)>, RunError> {
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).map_err(io(&dir.join(name)));
    if serde_json::from_str::<BcInfo>(&read("run.json")?).is_err() {
        return Ok(None);
    }
    let task = Task::parse(&dir.join("task.toml"), &read("task.toml")?)
        .map_err(|e| RunError::Task(e.to_string()))?;
    let mt = MazeTask::new(&task).map_err(RunError::Task)?;
    let (p, horizon) = load_bc_policy(&dir.join("policy.safetensors"))?;
    let policy = PathPolicy::default().then(p, horizon);
    let paths = crate::run::eval::rollout_positions(&mut mt.env.clone(), &policy, n, EVAL_SEED);
    Ok(Some((task, paths)))
}
