//! Baselines the paper compares ILG-Learn with (§5, App. D), run on the same tasks and judged
//! by the same any-time whole-task success from the same evaluation starts
//! (`docs/baselines.md`): [`rce`] (RCE end to end, an ILG-Learn run on a one-edge task file),
//! [`bc`] (behaviour cloning with an MLP) and [`hrm`] (hierarchical RL with reward machines).
//!
//! A BC or HRM run directory:
//! ```text
//! RUN/run.json                what was asked: command, seed, task, settings
//! RUN/task.toml               the task file as given
//! RUN/metrics.csv             one row per validation measurement (BC) or evaluation (HRM)
//! RUN/checkpoint.safetensors  HRM: the whole agent after the last evaluation (for resume)
//! RUN/result.json             the outcome, with the evaluation of the kept policy
//! RUN/policy.safetensors      the kept policy (BC: with its observation standardisation)
//! ```

pub mod bc;
pub mod diffusion;
pub mod diffusion_run;
pub mod hrm;
pub mod rce;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::env::Env;
use crate::graph::VertexId;
use crate::learn::checkpoint::{Loaded, TensorFile};
use crate::planner::PathPolicy;
use crate::run::dir::io;
use crate::run::eval::{EvalResult, Trajectory, evaluate_path};
use crate::run::world::World;
use crate::run::{self, EVAL_SEED, LabelledCurve, RunError, RunHeader, RunKind, write_atomic};
use crate::spec::Task;
use bc::{BcConfig, BcLearner, BcPolicy, Episodes, maze_demos};

/// Why a baseline cannot start or go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BaselineError {
    /// A setting out of range.
    #[error("{section}.{key} must be {requirement}")]
    Setting {
        /// The settings section (`bc`, `hrm`).
        section: &'static str,
        /// The key.
        key: &'static str,
        /// What it must be (and what it is).
        requirement: String,
    },
    /// The scripted demonstrator could not make the demonstrations asked for.
    #[error("the demonstrator reached the final landmark in only {reached} of {attempts} attempts")]
    Demonstrations {
        /// Successful demonstrations.
        reached: usize,
        /// Attempts.
        attempts: u64,
    },
    /// Nothing to train on.
    #[error("no training pairs")]
    NoPairs,
    /// Training produced a non-finite loss.
    #[error("the {what} loss became {loss} at gradient step {step}")]
    Diverged {
        /// Which loss.
        what: &'static str,
        /// Its value.
        loss: f64,
        /// The step (1-based).
        step: u64,
    },
    /// A vertex the baseline needs a landmark for has none.
    #[error("vertex \"{vertex}\" has no landmark: {why}")]
    NoLandmark {
        /// The vertex.
        vertex: String,
        /// Why the baseline needs it.
        why: &'static str,
    },
    /// HRM has no dense reward for the RM transition into this vertex's landmark.
    #[error(
        "vertex \"{0}\" has a box landmark: HRM needs a dense reward for each RM transition, \
         which a point-maze disk or a Stack grasp or stack landmark gives and a box does not"
    )]
    NoDenseReward(String),
    /// RCE end to end cannot be derived from the task file.
    #[error("RCE end to end: {0}")]
    EndToEnd(String),
}

impl From<BaselineError> for RunError {
    fn from(e: BaselineError) -> Self {
        RunError::Task(e.to_string())
    }
}

/// What `ilg baseline bc` was asked, in run.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcInfo {
    /// Version, command line, seed, task, evaluation rollouts.
    #[serde(flatten)]
    pub header: RunHeader,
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
    info.bc.validate()?;
    if let Some(crate::env::config::EnvSpec::Gymnasium(_)) = task.env {
        return Err(RunError::Dir(NO_DEMONSTRATOR.into()));
    }
    let world = World::new(task).map_err(RunError::World)?;
    let _lock = run::dir::create(dir, RunKind::Bc, task_text, info, &[])?;
    train_bc(&world, task, info, dir, final_episodes, progress)
}

/// `ilg resume` of a BC run that stopped before its result.json: BC trains offline in minutes
/// and keeps no checkpoint, so it trains again from its run.json and task.toml (the same seed
/// gives the same demonstrations, network and result), replacing the partial metrics.csv.
pub fn rerun_bc(
    dir: &Path,
    final_episodes: usize,
    progress: BcProgress,
) -> Result<BcResult, RunError> {
    let _lock = run::dir::lock(dir)?;
    if dir.join("result.json").exists() {
        return Err(RunError::Dir(format!(
            "{}: this BC run has finished (result.json); nothing to resume",
            dir.display()
        )));
    }
    let (kind, text) = RunKind::read(dir)?;
    if kind != RunKind::Bc {
        return Err(RunError::Dir(format!("{}: not a BC run", dir.display())));
    }
    let info: BcInfo = serde_json::from_str(&text).map_err(|e| {
        RunError::Dir(format!(
            "{}: damaged run.json: {e}",
            dir.join("run.json").display()
        ))
    })?;
    info.bc
        .validate()
        .map_err(|e| run::dir::edited_run_json(dir, &e))?;
    let task = run::dir::read_task(dir)?;
    let world = World::new(&task).map_err(RunError::World)?;
    train_bc(&world, &task, &info, dir, final_episodes, progress)
}

/// BC's training and final evaluation, into the locked run directory `dir`.
fn train_bc(
    world: &World,
    task: &Task,
    info: &BcInfo,
    dir: &Path,
    final_episodes: usize,
    progress: BcProgress,
) -> Result<BcResult, RunError> {
    let started = Instant::now();
    let data = demos(world, info.bc.demos, info.bc.val_demos, info.header.seed)?.pooled();
    let failed = data.failed;
    let (od, ad) = (world.env.obs_dim(), world.env.act_dim());
    let mut learner = BcLearner::new(info.bc.clone(), data, od, ad, info.header.seed);
    let evaluate = |p: &BcPolicy, episodes: usize| evaluate_on_route(world, task, p, episodes);
    let cfg = &info.bc;
    let mut rows: Vec<BcRow> = Vec::new();
    let (mut best, mut best_step, mut best_val, mut since) = (learner.policy(), 0, f64::MAX, 0);
    while learner.steps() < cfg.max_steps && since < cfg.patience {
        let k = cfg.eval_every.min(cfg.max_steps - learner.steps());
        let train_loss = learner.train_steps(k)?;
        let val_loss = learner.val_loss();
        let improved = val_loss < best_val;
        if improved {
            best = learner.policy();
            (best_step, best_val, since) = (learner.steps(), val_loss, 0);
        } else {
            since += 1;
        }
        let success_rate = (info.header.eval_episodes > 0)
            .then(|| evaluate(&learner.policy(), info.header.eval_episodes));
        let row = BcRow {
            step: learner.steps(),
            train_loss,
            val_loss,
            success_rate: success_rate.map(|e| e.success_rate),
            wall_s: started.elapsed().as_secs_f64(),
        };
        progress(&row, improved);
        rows.push(row);
        write_rows(dir, &rows)?;
    }
    let eval = evaluate(&best, final_episodes.max(1));
    save_bc_policy(&dir.join("policy.safetensors"), &best, world.eval_horizon)?;
    let result = BcResult {
        task: task.name.clone(),
        seed: info.header.seed,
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

/// Any-time whole-task success of `p` (a policy of the whole task) over `episodes` rollouts of
/// the task's evaluation horizon from the evaluation starts, judged by the simulated teacher's
/// landmarks: the protocol of every method.
pub(crate) fn evaluate_on_route<P: crate::planner::Policy + Clone>(
    world: &World,
    task: &Task,
    p: &P,
    episodes: usize,
) -> EvalResult {
    let policy = PathPolicy::default().then(p.clone(), world.eval_horizon);
    let inside = |v: VertexId, obs: &[f64], truth: &[f64]| world.inside(v, obs, truth);
    let mut env = world.env.clone();
    evaluate_path(
        &mut env,
        &policy,
        &world.route,
        &task.ilg.finals,
        &inside,
        world.eval_plan(episodes),
    )
}

/// The demonstrations of a BC or Diffusion Policy run on `world`: the maze demonstrator along
/// the route, or the Stack pick-and-place.
pub(crate) fn demos(
    world: &World,
    demos: usize,
    val_demos: usize,
    seed: u64,
) -> Result<Episodes, RunError> {
    if let Some(mt) = &world.maze {
        return Ok(maze_demos(mt, demos, val_demos, seed)?);
    }
    #[cfg(feature = "stack")]
    if let crate::env::any::AnyEnv::Stack(_) = world.env {
        return Ok(bc::stack_demos(world, demos, val_demos, seed)?);
    }
    Err(RunError::Dir(NO_DEMONSTRATOR.into()))
}

pub(crate) const NO_DEMONSTRATOR: &str = "behaviour cloning (BC, Diffusion Policy) needs a scripted \
     demonstrator: point-maze and Stack tasks have one";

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
    let net = l.mlp_of("bc.net", "bc.sizes", None)?;
    let (mean, std) = (l.f32("bc.obs_mean")?, l.f32("bc.obs_std")?);
    if mean.len() != net.input() || std.len() != net.input() {
        return Err(RunError::Dir(format!(
            "{}: the observation standardisation has {} and {} values for a network of {} \
             inputs: the file is damaged",
            path.display(),
            mean.len(),
            std.len(),
            net.input()
        )));
    }
    let p = BcPolicy::new(net, mean, std);
    Ok((p, l.meta("bc.horizon")?))
}

// ---------------------------------------------------------------------------------------
// HRM runs.

use hrm::{HrmAgent, HrmConfig, RewardMachine};

/// What `ilg baseline hrm` was asked, in run.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HrmInfo {
    /// Version, command line, seed, task, evaluation rollouts.
    #[serde(flatten)]
    pub header: RunHeader,
    /// The settings.
    pub hrm: HrmConfig,
}

/// One row of an HRM run's metrics.csv (one per evaluation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HrmRow {
    /// Env steps so far.
    pub env_steps: u64,
    /// Whole-task any-time success of the greedy hierarchy.
    #[serde(rename = "eval/success_rate")]
    pub success_rate: f64,
    /// Wall-clock seconds so far.
    #[serde(rename = "time/wall_s")]
    pub wall_s: f64,
}

/// The outcome of an HRM run, in result.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HrmResult {
    /// The task.
    pub task: String,
    /// The seed.
    pub seed: u64,
    /// Env steps trained.
    pub env_steps: u64,
    /// Env steps at the best evaluation during training (a diagnostic, not what is reported).
    pub best_step: u64,
    /// That best evaluation's success (over `eval_episodes` rollouts; a diagnostic).
    #[serde(default)]
    pub best_success: f64,
    /// Any-time whole-task success of the final hierarchy over `episodes` rollouts.
    pub success_rate: f64,
    /// Rollouts of that evaluation.
    pub episodes: usize,
    /// Steps per rollout.
    pub horizon: usize,
    /// Wall-clock seconds.
    pub wall_s: f64,
}

/// Called after each evaluation (and its checkpoint) with the row; returning false stops the
/// run there, as a kill would (then [`run_hrm`] returns `Ok(None)`).
pub type HrmProgress<'a> = &'a mut dyn FnMut(&HrmRow) -> bool;

/// Starts (`resume` false: `dir` new or empty) or continues (from `dir`'s checkpoint) an HRM
/// run; trains to the budget, evaluating and checkpointing every `eval_every` env steps, then
/// evaluates the final hierarchy over `final_episodes` rollouts (the paper's protocol; the
/// best evaluation during training is recorded, not reported).
pub fn run_hrm(
    dir: &Path,
    start: Option<(&Task, &str, &HrmInfo)>,
    final_episodes: usize,
    progress: HrmProgress,
) -> Result<Option<HrmResult>, RunError> {
    // The world (a Gymnasium bridge, the Stack model) is built once, and a task HRM cannot run
    // is refused before the run directory is made.
    let (task, info, world, rm, _lock) = match start {
        Some((task, text, info)) => {
            info.hrm.validate()?;
            let world = World::new(task).map_err(RunError::World)?;
            let rm = RewardMachine::new(&task.ilg, world.regions.clone())?;
            let lock = run::dir::create(dir, RunKind::Hrm, text, info, &[])?;
            (task.clone(), info.clone(), world, rm, lock)
        }
        None => {
            let read =
                |name: &str| std::fs::read_to_string(dir.join(name)).map_err(io(&dir.join(name)));
            let info: HrmInfo = serde_json::from_str(&read("run.json")?)
                .map_err(|e| RunError::Dir(format!("{}: {e}", dir.join("run.json").display())))?;
            // run.json is a file a user can edit: its settings pass the same checks again.
            info.hrm
                .validate()
                .map_err(|e| run::dir::edited_run_json(dir, &e))?;
            let task = run::dir::read_task(dir)?;
            let lock = run::dir::lock(dir)?;
            let world = World::new(&task).map_err(RunError::World)?;
            let rm = RewardMachine::new(&task.ilg, world.regions.clone())?;
            (task, info, world, rm, lock)
        }
    };
    let cfg = &info.hrm;
    // Episodes train over the whole route (route edges × episode_length, the paper's); every
    // evaluation runs over the task's evaluation horizon, as every method's does.
    let eval_horizon = world.eval_horizon;
    let (od, ad) = (world.env.obs_dim(), world.env.act_dim());
    let mut agent = HrmAgent::new(cfg.clone(), rm, od, ad, info.header.seed);
    let mut rows: Vec<HrmRow> = Vec::new();
    let mut best = (f64::NEG_INFINITY, 0u64);
    let mut elapsed_before = 0.0;
    let ckpt = dir.join("checkpoint.safetensors");
    if start.is_none() && ckpt.exists() {
        let l = Loaded::read(&ckpt)?;
        agent.load(&l, "agent")?;
        rows = l.meta("rows")?;
        elapsed_before = l.meta("elapsed_s")?;
        best = l.meta("best")?;
    }
    let started = Instant::now();
    let wall = |s: &Instant| elapsed_before + s.elapsed().as_secs_f64();
    let mut env = world.env.clone();
    while agent.steps < cfg.budget_steps {
        let next = ((agent.steps / cfg.eval_every + 1) * cfg.eval_every).min(cfg.budget_steps);
        while agent.steps < next {
            agent.train_episode(&mut env, world.horizon);
        }
        let o = &agent.options;
        if let Some(net) = [("critic", &o.critic), ("actor", &o.actor)]
            .into_iter()
            .find(|(_, n)| n.params.iter().any(|x| !x.is_finite()))
            .map(|(name, _)| name)
        {
            return Err(RunError::Task(format!(
                "HRM diverged: the option {net} has a non-finite weight at {} env steps",
                agent.steps
            )));
        }
        let success = agent.evaluate(
            &world.env,
            eval_horizon,
            info.header.eval_episodes,
            EVAL_SEED,
        );
        if success > best.0 {
            best = (success, agent.steps);
        }
        let row = HrmRow {
            env_steps: agent.steps,
            success_rate: success,
            wall_s: wall(&started),
        };
        rows.push(row.clone());
        write_rows(dir, &rows)?;
        let mut tf = TensorFile::default();
        agent.save(&mut tf, "agent");
        tf.meta("best".into(), &best);
        tf.meta("rows".into(), &rows);
        tf.meta("elapsed_s".into(), &wall(&started));
        tf.write(&ckpt)?;
        if !progress(&row) {
            return Ok(None);
        }
    }
    // The paper reports HRM's final hierarchy (Table 4: "final success rates"); the best
    // evaluation during training is kept only as a diagnostic (best_step, best_success), since
    // choosing by evaluations would leak the selection into the number.
    let episodes = final_episodes.max(1);
    let success_rate = agent.evaluate(&world.env, eval_horizon, episodes, EVAL_SEED);
    let (actor, meta) = agent.snapshot();
    let mut tf = TensorFile::default();
    tf.f32("hrm.options".into(), &actor.params);
    tf.meta("hrm.options.sizes".into(), &actor.sizes);
    tf.f32("hrm.meta".into(), &meta.params);
    tf.meta("hrm.meta.sizes".into(), &meta.sizes);
    tf.write(&dir.join("policy.safetensors"))?;
    let result = HrmResult {
        task: task.name.clone(),
        seed: info.header.seed,
        env_steps: agent.steps,
        best_step: best.1,
        best_success: best.0,
        success_rate,
        episodes,
        horizon: eval_horizon,
        wall_s: wall(&started),
    };
    let json = serde_json::to_vec_pretty(&result).expect("invariant: plain data serialises");
    write_atomic(&dir.join("result.json"), &json)?;
    Ok(Some(result))
}

fn write_rows<T: Serialize>(dir: &Path, rows: &[T]) -> Result<(), RunError> {
    let path: PathBuf = dir.join("metrics.csv");
    let err = |e: &dyn std::fmt::Display| RunError::Dir(format!("{}: {e}", path.display()));
    let mut csv = csv::Writer::from_writer(Vec::new());
    for r in rows {
        csv.serialize(r).map_err(|e| err(&e))?;
    }
    let bytes = csv.into_inner().map_err(|e| err(&e))?;
    write_atomic(&path, &bytes)
}

/// An HRM run's learning curve for `ilg plot`: its task, a legend label (task, "HRM", the
/// settings that differ from the defaults) and (env steps, success) per evaluation.
pub fn hrm_curve(dir: &Path) -> Result<LabelledCurve, RunError> {
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).map_err(io(&dir.join(name)));
    let info: HrmInfo = serde_json::from_str(&read("run.json")?)
        .map_err(|e| RunError::Dir(format!("{}: {e}", dir.join("run.json").display())))?;
    // A run that has not reached its first evaluation has no metrics.csv yet: no points.
    let text = if dir.join("metrics.csv").exists() || dir.join("result.json").exists() {
        read("metrics.csv")?
    } else {
        String::new()
    };
    let mut curve = Vec::new();
    for row in csv::Reader::from_reader(text.as_bytes()).deserialize::<HrmRow>() {
        let r =
            row.map_err(|e| RunError::Dir(format!("{}: {e}", dir.join("metrics.csv").display())))?;
        curve.push((r.env_steps, r.success_rate));
    }
    let settings =
        crate::spec::overrides::changed_settings("hrm", &HrmConfig::default(), &info.hrm);
    let label = format!("{} HRM {settings}", info.header.task)
        .trim_end()
        .to_string();
    Ok(LabelledCurve {
        task: info.header.task,
        label,
        curve,
        offline: false,
        unfinished: false,
        seed: info.header.seed,
    })
}

// ---------------------------------------------------------------------------------------
// Evaluating a finished baseline run again.

/// The saved final policy of a finished BC, Diffusion Policy or HRM run.
pub enum SavedBaseline {
    /// BC's kept network.
    Bc(Box<BcPolicy>),
    /// Diffusion Policy's kept EMA network.
    Diffusion(Box<diffusion::DiffusionPolicy>),
    /// HRM's final hierarchy (options and meta-controller).
    Hrm(Box<HrmAgent>),
}

/// A finished BC, Diffusion Policy or HRM run: its task, world and saved policy
/// (policy.safetensors). `None` for an ILG-Learn or RCE run.
pub fn open_saved_baseline(dir: &Path) -> Result<Option<(Task, World, SavedBaseline)>, RunError> {
    let (kind, info_text) = RunKind::read(dir)?;
    if kind == RunKind::Ilg {
        return Ok(None);
    }
    let task = run::dir::read_task(dir)?;
    let policy_path = dir.join("policy.safetensors");
    if !policy_path.exists() {
        return Err(RunError::Dir(format!(
            "{} has no policy.safetensors: the run has not finished (continue it with `ilg \
             resume`, or for BC start it again)",
            dir.display()
        )));
    }
    let world = World::new(&task).map_err(RunError::World)?;
    let saved = match kind {
        RunKind::Bc => {
            let (p, _) = load_bc_policy(&policy_path)?;
            check_dims(&policy_path, p.net.input(), p.net.output(), &world)?;
            SavedBaseline::Bc(Box::new(p))
        }
        RunKind::Diffusion => {
            let (p, _) = diffusion_run::load_diffusion_policy(&policy_path)?;
            let (od, ad) = p.dims();
            check_dims(&policy_path, od, ad, &world)?;
            SavedBaseline::Diffusion(Box::new(p))
        }
        RunKind::Hrm => {
            let run_json = dir.join("run.json");
            let info: HrmInfo = serde_json::from_str(&info_text)
                .map_err(|e| RunError::Dir(format!("{}: {e}", run_json.display())))?;
            info.hrm
                .validate()
                .map_err(|e| RunError::Dir(format!("{}: {e}", run_json.display())))?;
            let rm = RewardMachine::new(&task.ilg, world.regions.clone())?;
            let (od, ad) = (world.env.obs_dim(), world.env.act_dim());
            let mut agent = HrmAgent::new(info.hrm.clone(), rm, od, ad, info.header.seed);
            let l = Loaded::read(&policy_path)?;
            let options = od + task.ilg.edges.len();
            let actor = l.mlp_of("hrm.options", "hrm.options.sizes", Some((options, ad)))?;
            let meta = l.mlp_of("hrm.meta", "hrm.meta.sizes", None)?;
            if meta.sizes != agent.meta.net.sizes {
                return Err(RunError::Dir(format!(
                    "{}: a meta-controller of sizes {:?} for run.json's {:?}: the files disagree",
                    policy_path.display(),
                    meta.sizes,
                    agent.meta.net.sizes
                )));
            }
            agent.set_acting(&actor, &meta);
            SavedBaseline::Hrm(Box::new(agent))
        }
        RunKind::Ilg => unreachable!("invariant: handled above"),
    };
    Ok(Some((task, world, saved)))
}

/// `ilg eval` of a finished BC, Diffusion Policy or HRM run: `episodes` rollouts of its saved
/// policy (policy.safetensors) under today's protocol (the task's evaluation horizon from the
/// evaluation starts), so numbers measured under an older protocol can be measured again.
/// `None` for an ILG-Learn or RCE run (`run::evaluate_saved`).
pub fn evaluate_saved_baseline(
    dir: &Path,
    episodes: usize,
) -> Result<Option<(Task, EvalResult)>, RunError> {
    let Some((task, world, saved)) = open_saved_baseline(dir)? else {
        return Ok(None);
    };
    let eval = match saved {
        SavedBaseline::Bc(p) => evaluate_on_route(&world, &task, &*p, episodes),
        SavedBaseline::Diffusion(p) => evaluate_on_route(&world, &task, &*p, episodes),
        SavedBaseline::Hrm(mut agent) => {
            // The greedy hierarchy's rollouts (those of its training evaluations), watched for
            // the route's landmarks as every other method's are. A rollout ends once it enters
            // a final landmark, so a landmark it skipped on the way stays unreached.
            let horizon = world.eval_horizon;
            let route = &world.route;
            let mut env = world.env.clone();
            let mut truth = vec![0.0; env.truth_dim()];
            let (mut wins, mut reached) = (0usize, vec![0usize; route.len()]);
            for k in 0..episodes {
                let mut hit = vec![false; route.len()];
                let seed = EVAL_SEED.wrapping_add(k as u64);
                wins += agent.play(&mut env, horizon, seed, |e, obs| {
                    e.truth(&mut truth);
                    for (h, &v) in hit.iter_mut().zip(route) {
                        *h |= world.inside(v, obs, &truth);
                    }
                }) as usize;
                for (r, h) in reached.iter_mut().zip(hit) {
                    *r += h as usize;
                }
            }
            EvalResult::of_counts(episodes, horizon, wins, route, &reached)
        }
    };
    Ok(Some((task, eval)))
}

/// What `ilg render` draws of a finished baseline run's policy.
pub enum Drawn {
    /// (x, y) of each rollout on a maze ([`World::position_offset`]).
    Positions(Vec<Trajectory>),
    /// The first rollout's states on Stack.
    #[cfg(feature = "stack")]
    Stack(crate::env::stack::StackRollout),
}

/// Rollouts of a finished BC, Diffusion Policy or HRM run's saved policy from the evaluation
/// starts over the task's evaluation horizon, for pictures: `n` of them as positions on a maze,
/// or the first one's states on Stack. `None` for an ILG-Learn or RCE run.
pub fn baseline_rollouts(dir: &Path, n: u64) -> Result<Option<(Task, Drawn)>, RunError> {
    let Some((task, world, saved)) = open_saved_baseline(dir)? else {
        return Ok(None);
    };
    let horizon = world.eval_horizon;
    let drawn = match saved {
        SavedBaseline::Bc(p) => draw_path(&world, PathPolicy::default().then(*p, horizon), n),
        SavedBaseline::Diffusion(p) => {
            draw_path(&world, PathPolicy::default().then(*p, horizon), n)
        }
        SavedBaseline::Hrm(mut agent) => match &world.env {
            #[cfg(feature = "stack")]
            crate::env::any::AnyEnv::Stack(env) => {
                let mut env = (**env).clone();
                let mut r = crate::env::stack::StackRollout::default();
                agent.play(&mut env, horizon, EVAL_SEED, |e, _| {
                    r.qpos.push(e.data().qpos().to_vec());
                    r.truth.push(e.true_state());
                });
                Drawn::Stack(r)
            }
            env => {
                let xy = world.position_offset();
                let mut env = env.clone();
                let paths = (0..n)
                    .map(|k| {
                        let mut path = Vec::new();
                        agent.play(&mut env, horizon, EVAL_SEED.wrapping_add(k), |_, obs| {
                            path.push([obs[xy], obs[xy + 1]])
                        });
                        path
                    })
                    .collect();
                Drawn::Positions(paths)
            }
        },
    };
    Ok(Some((task, drawn)))
}

/// Rollouts of a path policy for pictures, as [`baseline_rollouts`] draws them.
fn draw_path<P: crate::planner::Policy>(world: &World, policy: PathPolicy<P>, n: u64) -> Drawn {
    match &world.env {
        #[cfg(feature = "stack")]
        crate::env::any::AnyEnv::Stack(env) => {
            let mut env = (**env).clone();
            policy.begin(1);
            Drawn::Stack(env.record(EVAL_SEED, policy.horizon(), |t, _, obs, act| {
                policy.act(t, obs, act)
            }))
        }
        env => {
            let xy = world.position_offset();
            Drawn::Positions(crate::run::eval::rollout_positions(
                &mut env.clone(),
                &policy,
                n,
                EVAL_SEED,
                xy,
            ))
        }
    }
}

/// A saved network of `input` inputs and `output` outputs must fit the task's env.
fn check_dims(path: &Path, input: usize, output: usize, world: &World) -> Result<(), RunError> {
    let (od, ad) = (world.env.obs_dim(), world.env.act_dim());
    if (input, output) != (od, ad) {
        return Err(RunError::Dir(format!(
            "{}: a network of {input} inputs and {output} outputs for an env of {od}-D \
             observations and {ad}-D actions: the file does not belong to this task",
            path.display()
        )));
    }
    Ok(())
}
