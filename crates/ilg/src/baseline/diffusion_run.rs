//! A Diffusion Policy run directory (`ilg baseline diffusion`): resumable at epoch boundaries.
//!
//! ```text
//! RUN/run.json                what was asked: command, seed, task, settings
//! RUN/task.toml               the task file as given
//! RUN/metrics.csv             one row per epoch: loss, validation action error, success
//! RUN/checkpoint.safetensors  the learner after the last epoch, with the best EMA so far
//! RUN/policy.safetensors      the kept EMA network (lowest validation action error)
//! RUN/result.json             the outcome, with the evaluation of the kept network
//! ```

use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

use super::diffusion::{DiffusionConfig, DiffusionLearner, DiffusionPolicy};
use super::{demos, evaluate_on_route, write_rows};
use crate::env::Env;
use crate::learn::checkpoint::{Loaded, TensorFile};
use crate::run::dir::io;
use crate::run::eval::EvalResult;
use crate::run::world::World;
use crate::run::{self, RunError, RunHeader, RunKind, write_atomic};
use crate::spec::Task;

/// What `ilg baseline diffusion` was asked, in run.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiffusionInfo {
    /// Version, command line, seed, task, evaluation rollouts.
    #[serde(flatten)]
    pub header: RunHeader,
    /// The settings.
    pub diffusion: DiffusionConfig,
}

/// One row of a Diffusion Policy run's metrics.csv (one per epoch).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiffusionRow {
    /// Epochs so far.
    pub epoch: usize,
    /// Gradient steps so far.
    pub step: u64,
    /// Mean noise-prediction loss of the epoch.
    #[serde(rename = "train/loss")]
    pub train_loss: f64,
    /// The EMA network's action-reconstruction error on the validation windows (if measured).
    #[serde(rename = "val/action_mse")]
    pub val_mse: Option<f64>,
    /// Whole-task any-time success of the EMA network (if evaluated).
    #[serde(rename = "eval/success_rate")]
    pub success_rate: Option<f64>,
    /// Wall-clock seconds so far.
    #[serde(rename = "time/wall_s")]
    pub wall_s: f64,
}

/// The outcome of a Diffusion Policy run, in result.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiffusionResult {
    /// The task.
    pub task: String,
    /// The seed.
    pub seed: u64,
    /// Training demonstrations.
    pub demos: usize,
    /// Training windows (samples per epoch).
    pub windows: usize,
    /// Demonstrations that missed the final landmark and were replaced.
    pub failed_demos: usize,
    /// Network parameters.
    pub params: usize,
    /// Epochs trained.
    pub epochs: usize,
    /// Gradient steps taken.
    pub steps: u64,
    /// The epoch of the kept network (lowest validation action error; the last without
    /// validation data).
    pub best_epoch: usize,
    /// The gradient steps behind it.
    pub best_step: u64,
    /// Its validation action error.
    pub best_val_mse: Option<f64>,
    /// Its evaluation.
    pub eval: EvalResult,
    /// Wall-clock seconds (demonstrations, training, validation, evaluations).
    pub wall_s: f64,
}

/// Called after each epoch (and its checkpoint) with the row and whether it is the best so
/// far; returning false stops the run there, as a kill would (then `Ok(None)`).
pub type DiffusionProgress<'a> = &'a mut dyn FnMut(&DiffusionRow, bool) -> bool;

/// Called after each gradient step with the step count (for a progress bar).
pub type StepProgress<'a> = &'a mut dyn FnMut(u64);

/// Starts (`start`: task, its text, the settings; `dir` new or empty) or continues (`None`:
/// from `dir`'s run.json, task.toml and checkpoint) a Diffusion Policy run; trains the epochs,
/// checkpointing after each, then evaluates the kept network over `final_episodes` rollouts.
pub fn run_diffusion(
    dir: &Path,
    start: Option<(&Task, &str, &DiffusionInfo)>,
    final_episodes: usize,
    progress: DiffusionProgress,
    steps: StepProgress,
) -> Result<Option<DiffusionResult>, RunError> {
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).map_err(io(&dir.join(name)));
    let (task, info, _lock) = match start {
        Some((task, text, info)) => {
            info.diffusion.validate()?;
            if let Some(crate::env::config::EnvSpec::Gymnasium(_)) = task.env {
                return Err(RunError::Dir(super::NO_DEMONSTRATOR.into()));
            }
            World::new(task).map_err(RunError::World)?;
            let lock = run::dir::create(dir, RunKind::Diffusion, text, info, &[])?;
            (task.clone(), info.clone(), lock)
        }
        None => {
            let lock = run::dir::lock(dir)?;
            if dir.join("result.json").exists() {
                return Err(RunError::Dir(format!(
                    "{}: this Diffusion Policy run has finished (result.json); nothing to resume",
                    dir.display()
                )));
            }
            let info: DiffusionInfo = serde_json::from_str(&read("run.json")?).map_err(|e| {
                RunError::Dir(format!(
                    "{}: damaged run.json: {e}",
                    dir.join("run.json").display()
                ))
            })?;
            info.diffusion
                .validate()
                .map_err(|e| run::dir::edited_run_json(dir, &e))?;
            let task = run::dir::read_task(dir)?;
            (task, info, lock)
        }
    };
    let cfg = &info.diffusion;
    let seed = info.header.seed;
    let world = World::new(&task).map_err(RunError::World)?;
    let started = Instant::now();
    let data = demos(&world, cfg.demos, cfg.val_demos, seed)?;
    let failed = data.failed;
    let (od, ad) = (world.env.obs_dim(), world.env.act_dim());
    let mut learner = DiffusionLearner::new(cfg.clone(), data, od, ad, seed)?;
    let mut rows: Vec<DiffusionRow> = Vec::new();
    let mut best: (Vec<f32>, usize, Option<f64>) = (learner.ema.params.clone(), 0, None);
    let mut elapsed_before = 0.0;
    let ckpt = dir.join("checkpoint.safetensors");
    if start.is_none() && ckpt.exists() {
        let l = Loaded::read(&ckpt)?;
        learner.load(&l, "learner")?;
        rows = l.meta("rows")?;
        elapsed_before = l.meta("elapsed_s")?;
        let (epoch, mse): (usize, Option<f64>) = l.meta("best")?;
        let params = l.f32("best.ema")?;
        if params.len() != learner.params() {
            return Err(RunError::Dir(format!(
                "{}: best.ema does not fit the network",
                ckpt.display()
            )));
        }
        best = (params, epoch, mse);
    }
    let wall = |s: &Instant| elapsed_before + s.elapsed().as_secs_f64();
    let policy_of = |params: &[f32], l: &DiffusionLearner| {
        let mut p = l.policy(seed ^ 0x5a3_91e5);
        p.set_params(params);
        p
    };
    let evaluate =
        |p: &DiffusionPolicy, episodes: usize| evaluate_on_route(&world, &task, p, episodes);
    while learner.epochs_done() < cfg.epochs {
        let train_loss = learner.train_epoch(&mut *steps)?;
        let epoch = learner.epochs_done();
        let validate = epoch.is_multiple_of(cfg.val_every) || epoch == cfg.epochs;
        let val_mse = if validate { learner.val_mse() } else { None };
        let improved = match (val_mse, best.2) {
            (Some(v), Some(b)) => v < b,
            (Some(_), None) => true,
            // Without validation data the last network is kept.
            (None, _) => validate && best.2.is_none(),
        };
        if improved {
            best = (learner.ema.params.clone(), epoch, val_mse);
        }
        let success_rate = (info.header.eval_episodes > 0).then(|| {
            let p = policy_of(&learner.ema.params, &learner);
            evaluate(&p, info.header.eval_episodes).success_rate
        });
        let row = DiffusionRow {
            epoch,
            step: learner.steps(),
            train_loss,
            val_mse,
            success_rate,
            wall_s: wall(&started),
        };
        rows.push(row.clone());
        write_rows(dir, &rows)?;
        let mut tf = TensorFile::default();
        learner.save(&mut tf, "learner");
        tf.f32("best.ema".into(), &best.0);
        tf.meta("best".into(), &(best.1, best.2));
        tf.meta("rows".into(), &rows);
        tf.meta("elapsed_s".into(), &wall(&started));
        tf.write(&ckpt)?;
        if !progress(&row, improved) {
            return Ok(None);
        }
    }
    let kept = policy_of(&best.0, &learner);
    let eval = evaluate(&kept, final_episodes.max(1));
    let mut tf = TensorFile::default();
    kept.save(&mut tf);
    tf.meta("dp.horizon".into(), &world.eval_horizon);
    tf.write(&dir.join("policy.safetensors"))?;
    let result = DiffusionResult {
        task: task.name.clone(),
        seed,
        demos: cfg.demos,
        windows: learner.windows(),
        failed_demos: failed,
        params: learner.params(),
        epochs: learner.epochs_done(),
        steps: learner.steps(),
        best_epoch: best.1,
        best_step: rows
            .iter()
            .find(|r| r.epoch == best.1)
            .map_or(0, |r| r.step),
        best_val_mse: best.2,
        eval,
        wall_s: wall(&started),
    };
    let json = serde_json::to_vec_pretty(&result).expect("invariant: plain data serialises");
    write_atomic(&dir.join("result.json"), &json)?;
    Ok(Some(result))
}

/// Reads a run's kept policy with its whole-task horizon.
pub fn load_diffusion_policy(path: &Path) -> Result<(DiffusionPolicy, usize), RunError> {
    let l = Loaded::read(path)?;
    Ok((DiffusionPolicy::load(&l)?, l.meta("dp.horizon")?))
}
