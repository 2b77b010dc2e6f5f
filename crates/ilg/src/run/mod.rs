//! Runs of ILG-Learn on a task (a point maze, or a Gymnasium env through the Python bridge):
//! the run directory, metrics, planner trace, teacher log,
//! a checkpoint after every learning interval, resume, and the final path policy.
//!
//! ```text
//! RUN/run.json             command line, seed, resolved configuration
//! RUN/task.toml            the task file as given
//! RUN/metrics.csv|.jsonl   one row per interval; x = all env steps (edge, prefix, estimation)
//! RUN/trace.jsonl          the planner's record of every interval
//! RUN/teacher.jsonl        every illustration request and success query
//! RUN/checkpoints/ckpt-N/  the state after interval N (state.json, learner.safetensors,
//!                          policies.safetensors); written as ckpt-N.tmp, then renamed
//! RUN/result.json          the outcome; RUN/policy.safetensors the final path policy
//! ```
//! Every file is written whole and atomically (temporary file, then rename), so a killed run
//! leaves the last complete interval on disk and `ilg resume` continues from it exactly.

pub mod dir;
pub mod eval;
pub mod maze_task;
pub mod world;

use dir::io;
pub use dir::{RunError, RunHeader, RunKind, write_atomic};

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::env::Env;
use crate::env::any::AnyEnv;
use crate::graph::{EdgeId, Ilg, VertexId};
use crate::learn::checkpoint::{Loaded, TensorFile};
use crate::learn::config::RceConfig;
use crate::learn::edge::{RceEdgeLearner, RcePolicy};
use crate::planner::{
    EdgeLearner, EnvRunner, PathPolicy, PlanOutcome, Planner, PlannerConfig, ProgressFn,
    path_vertices,
};
use crate::run::world::World;
use crate::spec::Task;
use crate::teacher::region::AnyTeacher;
use crate::teacher::{TeacherCounts, TeacherEvent, TeacherLog};
use eval::{EvalResult, evaluate_path};

/// The quick profile's interval length, edge steps.
const QUICK_INTERVAL: u64 = 20_000;

/// The overrides of `--profile quick`, the default of `ilg train`, for a task whose planner
/// settings are `p`: the settings that make DiagonalMaze3x3 train in minutes on a 2-core laptop.
/// Each departs from Table 3 / the paper's RCE and is recorded as an override in run.json: 64
/// hidden units instead of 256 (about 4x cheaper updates; the maze observation is 4-D) and
/// 20k-step intervals instead of 100k (more frequent estimates, so an edge that is learned stops
/// being trained sooner). The budget stays the task file's (10M for the paper's tasks): runs
/// stop on their own when a final is reached. `--profile paper` uses the task file as written.
///
/// When the profile shortens the task's intervals (the paper's are 100k), the three settings
/// the planner counts in intervals (`intervals_limit`, `exploitation_bonus`,
/// `edge_extension_penalty`, Algorithm 2's score) are multiplied by `interval_length / 20000`,
/// so that every choice of the planner is the task file's in edge steps, only estimated more
/// often: an edge is frozen after the same 10M edge steps (Table 3: 100 intervals of 100k;
/// unscaled, 100 quick intervals froze StackAB's grasp edge after 2M), and an interval of 20k
/// weighs a fifth of one of 100k against the bonus and the extension penalty. A task whose
/// intervals are 20k or shorter keeps its counts (the profile lengthens short intervals, as it
/// always has: `examples/two-rooms.toml`'s 5k become 20k with its limit of 10).
pub fn quick_profile(p: &crate::planner::PlannerConfig) -> Vec<String> {
    let mut sets = vec![
        "learner.hidden=64".to_string(),
        format!("planner.interval_length={QUICK_INTERVAL}"),
    ];
    if p.interval_length > QUICK_INTERVAL {
        let f = p.interval_length as f64 / QUICK_INTERVAL as f64;
        let limit = (f64::from(p.intervals_limit) * f).round().clamp(1.0, 1e6) as u32;
        sets.push(format!("planner.intervals_limit={limit}"));
        sets.push(format!(
            "planner.exploitation_bonus={:?}",
            p.exploitation_bonus * f
        ));
        sets.push(format!(
            "planner.edge_extension_penalty={:?}",
            p.edge_extension_penalty * f
        ));
    }
    sets
}

/// One point of a learning curve: (env steps, whole-task success, or the value of the column
/// `ilg plot --metric` draws).
pub type CurvePoint = (u64, f64);

/// A run's learning curve with its task and legend label.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledCurve {
    /// The task.
    pub task: String,
    /// The legend label.
    pub label: String,
    /// (env steps, whole-task success) per evaluation; for an offline run, one point: (0, the
    /// final policy's success).
    pub curve: Vec<CurvePoint>,
    /// Trained on demonstrations without env steps (BC, Diffusion Policy): drawn as a level
    /// line at its final success, not as a curve.
    pub offline: bool,
    /// Not finished (no result.json): the curve ends at its last evaluation instead of being
    /// extended flat, since what comes after is not known yet.
    pub unfinished: bool,
    /// The run's seed (two runs of one seed, say a fork and its original, are two runs, not
    /// two seeds, in the legend).
    pub seed: u64,
}

/// Seeds of evaluation rollouts start here (fixed, so every evaluation sees the same starts).
pub const EVAL_SEED: u64 = 1 << 40;

/// What `ilg train` was asked, recorded in `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Version, command line, seed, task, rollouts of each evaluation after an interval.
    #[serde(flatten)]
    pub header: RunHeader,
    /// `--set` overrides applied to the task file.
    pub overrides: Vec<String>,
    /// The planner's resolved parameters.
    pub planner: PlannerConfig,
    /// The learner's resolved parameters.
    pub learner: RceConfig,
    /// The matrix-product kernels active on the machine that started the run
    /// (`ilg::learn::bf16::kernel_report`); empty in runs from before it was recorded.
    #[serde(default)]
    pub kernels: String,
    /// Who answers the teacher's questions: `simulated` (the task file's landmark rule),
    /// `browser` (a person or script through `--teacher browser`'s API), or `replay:FILE` (only
    /// the recorded answers in FILE, an absolute path).
    #[serde(default = "simulated")]
    pub teacher: String,
    /// Each `ilg resume` of the run, in order: which build continued it, from how many env
    /// steps (empty in runs never resumed, and in runs from before it was recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumes: Vec<Resume>,
}

/// One `ilg resume` of a run (`run.json`'s `resumes`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resume {
    /// The build that continued the run ([`crate::build`]).
    pub build: String,
    /// The env steps the run had spent when it was resumed (those of its latest checkpoint).
    pub env_steps: u64,
    /// When, in seconds since 1970 (UTC).
    pub unix_s: u64,
}

impl RunInfo {
    /// The builds other than the starting one that resumed the run, each once, in order of
    /// their first resume, with the env steps from which it first ran. Empty when the run
    /// records no build (from before builds were recorded): nothing to compare with.
    pub fn other_builds(&self) -> Vec<(&str, u64)> {
        let mut out: Vec<(&str, u64)> = Vec::new();
        if self.header.build.is_empty() {
            return out;
        }
        for r in &self.resumes {
            if r.build != self.header.build && !out.iter().any(|(b, _)| *b == r.build) {
                out.push((&r.build, r.env_steps));
            }
        }
        out
    }
}

fn simulated() -> String {
    "simulated".into()
}

/// One row of `metrics.csv` (written after every interval).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsRow {
    /// All env steps so far (edge, prefix, estimation): the x-axis.
    pub env_steps: u64,
    /// Learning intervals so far.
    pub interval: usize,
    /// The edge of this interval.
    pub edge: String,
    /// Its path estimate.
    #[serde(rename = "planner/estimate")]
    pub estimate: Option<f64>,
    /// The best reach of a final vertex so far.
    #[serde(rename = "planner/final_reach")]
    pub final_reach: f64,
    /// Whole-task any-time success of the current best final path (0 while there is none).
    #[serde(rename = "eval/success_rate")]
    pub success_rate: f64,
    /// Edge-segment steps so far.
    #[serde(rename = "steps/edge")]
    pub edge_steps: u64,
    /// Prefix steps so far.
    #[serde(rename = "steps/prefix")]
    pub prefix_steps: u64,
    /// Estimation steps so far.
    #[serde(rename = "steps/estimation")]
    pub estimation_steps: u64,
    /// Success queries answered so far.
    #[serde(rename = "teacher/queries")]
    pub queries: u64,
    /// Illustrations handed out so far.
    #[serde(rename = "teacher/illustrations")]
    pub illustrations: u64,
    /// RCE critic loss at the end of the interval.
    #[serde(rename = "train/critic_loss")]
    pub critic_loss: Option<f64>,
    /// Actor loss at the end of the interval.
    #[serde(rename = "train/actor_loss")]
    pub actor_loss: Option<f64>,
    /// Mean classifier value on replay.
    #[serde(rename = "train/c_replay")]
    pub c_replay: Option<f64>,
    /// Mean classifier value on the examples.
    #[serde(rename = "train/c_examples")]
    pub c_examples: Option<f64>,
    /// The fraction of this interval's training episodes (the learner's stochastic policy)
    /// that reached the edge's target landmark, as the task's landmark rule judges it; no
    /// teacher query is asked for it and the learner never sees it. Empty where the landmark
    /// has no rule, and in runs written before it existed.
    #[serde(rename = "train/reached", default)]
    pub reached: Option<f64>,
    /// Wall-clock seconds so far.
    #[serde(rename = "time/wall_s")]
    pub wall_s: f64,
    /// Env steps per wall-clock second so far.
    #[serde(rename = "time/steps_per_s")]
    pub steps_per_s: f64,
}

impl MetricsRow {
    /// The row without its wall-clock columns (what determinism can promise).
    pub fn without_time(&self) -> MetricsRow {
        MetricsRow {
            wall_s: 0.0,
            steps_per_s: 0.0,
            ..self.clone()
        }
    }
}

/// The outcome of a run, in `result.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The task.
    pub task: String,
    /// The seed.
    pub seed: u64,
    /// Why the planner stopped, the best final and its estimate, steps.
    pub outcome: PlanOutcome,
    /// The final path as vertex names.
    pub path: Option<Vec<String>>,
    /// The final path policy's segment horizons.
    pub horizons: Option<Vec<usize>>,
    /// The last evaluation of the final path policy.
    pub eval: Option<EvalResult>,
    /// Teacher burden.
    pub teacher: TeacherCounts,
    /// Wall-clock seconds of training.
    pub wall_s: f64,
    /// Size and CRC-32 of policy.safetensors (the final path policy), checked when it is read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy_file: Option<FileSum>,
    /// The checkpoint this result was made at (its interval count): a later checkpoint means
    /// the run was resumed to train on, and this result is no longer its latest state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<usize>,
}

/// The checkpointed state besides the learner and the policies' weights.
#[derive(Serialize, Deserialize)]
struct RunState {
    planner: Planner,
    rng: ChaCha8Rng,
    teacher_counts: TeacherCounts,
    teacher_events: Vec<TeacherEvent>,
    policy_horizons: Vec<Option<Vec<usize>>>,
    metrics: Vec<MetricsRow>,
    last_eval: Option<EvalResult>,
    elapsed_s: f64,
}

/// A run's record up to its latest checkpoint, without its world and learner ([`Run::peek`]).
pub struct RunView {
    /// The task (with overrides applied).
    pub task: Task,
    /// What was asked.
    pub info: RunInfo,
    /// The planner state.
    pub planner: Planner,
    /// Rows so far.
    pub metrics: Vec<MetricsRow>,
}

impl RunView {
    /// The run's learning curve, as [`Run::curve`].
    pub fn curve(&self) -> LabelledCurve {
        labelled_curve(&self.info, &self.metrics)
    }
}

/// The task name `ilg baseline rce` gives the one-edge task it derives from `task`
/// (`baseline::rce::end_to_end_task`): `<task>-RCE<examples>`.
pub fn end_to_end_name(task: &str, examples: usize) -> String {
    format!("{task}-RCE{examples}")
}

/// The base task and example count of a name made by [`end_to_end_name`].
pub fn parse_end_to_end_name(name: &str) -> Option<(&str, usize)> {
    let (base, n) = name.rsplit_once("-RCE")?;
    Some((base, n.parse().ok()?))
}

/// The method column of an RCE-end-to-end run with `examples` final-goal examples: the plain
/// baseline (the paper's), or the variant estimated with success queries.
pub fn rce_method(examples: impl std::fmt::Display, estimated: bool) -> String {
    if estimated {
        format!("RCE end to end, {examples} examples, estimated with queries")
    } else {
        format!("RCE, {examples} examples")
    }
}

/// The task of a planner run (for RCE end to end, the task its own was derived from) and its
/// method, as `ilg table` and `ilg plot` name them: "ILG-Learn" or [`rce_method`]'s name.
pub fn planner_run_method(info: &RunInfo) -> (String, String) {
    match parse_end_to_end_name(&info.header.task) {
        Some((base, examples)) => (
            base.to_string(),
            rce_method(examples, info.planner.estimation.asks()),
        ),
        None => (info.header.task.clone(), "ILG-Learn".to_string()),
    }
}

/// A learning curve of whole-task success over env steps, labelled by task, method and
/// overrides as `ilg table` names them (`ilg plot`'s legend).
fn labelled_curve(info: &RunInfo, metrics: &[MetricsRow]) -> LabelledCurve {
    let (task, method) = planner_run_method(info);
    let label = if info.overrides.is_empty() {
        format!("{task} {method} (the task file's settings)")
    } else {
        format!("{task} {method} {}", info.overrides.join(" "))
    };
    LabelledCurve {
        task,
        label,
        curve: metrics
            .iter()
            .map(|m| (m.env_steps, m.success_rate))
            .collect(),
        offline: false,
        unfinished: false,
        seed: info.header.seed,
    }
}

/// A run in progress.
pub struct Run {
    /// The task (with overrides applied).
    pub task: Task,
    /// What was asked.
    pub info: RunInfo,
    /// The run directory.
    pub dir: PathBuf,
    world: World,
    runner: EnvRunner<AnyEnv, RceEdgeLearner, AnyTeacher>,
    /// The planner state.
    pub planner: Planner,
    /// Rows so far.
    pub metrics: Vec<MetricsRow>,
    last_eval: Option<EvalResult>,
    /// What `last_eval` evaluated, when an interval's evaluation made it: the next interval
    /// reuses the result while the final path policy is unchanged (the evaluation is a pure
    /// function of it: fixed reset seeds, the deterministic policy, the world's own env).
    evaluated: Option<EvalKey>,
    elapsed_before: f64,
    started: Instant,
    lock: Option<dir::RunLock>,
}

/// A final path policy as evaluated: its final vertex and edges, each segment's actor
/// (widths, parameters) and horizon, and the rollouts.
#[derive(Debug, Clone, PartialEq)]
struct EvalKey {
    vertex: VertexId,
    path: Vec<EdgeId>,
    segments: Vec<(Vec<usize>, Vec<f32>, usize)>,
    episodes: usize,
}

fn world(task: &Task) -> Result<World, RunError> {
    World::new(task).map_err(RunError::World)
}

impl Run {
    /// Starts a new run of `task` (whose file text is `task_text`) in the empty or new `dir`.
    pub fn create(
        task: Task,
        task_text: &str,
        info: RunInfo,
        dir: &Path,
    ) -> Result<Self, RunError> {
        dir::ensure_new(dir)?;
        // Build everything first, so a task that cannot run leaves no directory behind.
        let mut run = Self::fresh(task, info, dir)?;
        run.lock = Some(dir::create_with_files(
            dir,
            RunKind::Ilg,
            task_text,
            &run.info,
            &["checkpoints"],
            &illustration_copies(&run.task),
        )?);
        Ok(run)
    }

    /// Answers this run's questions through `source` instead of the simulated teacher: a
    /// person's [`Desk`](crate::teacher::remote::Desk), or only the answer book `book`
    /// (default RUN/answers.jsonl, where a desk's answers are recorded).
    pub fn use_remote_teacher(
        &mut self,
        source: crate::teacher::remote::Source,
        book: Option<&Path>,
    ) -> Result<(), RunError> {
        let names = self
            .task
            .ilg
            .vertices
            .iter()
            .map(|v| v.name.clone())
            .collect();
        let book = book.map_or_else(|| self.dir.join("answers.jsonl"), Path::to_path_buf);
        let t = crate::teacher::remote::RemoteTeacher::new(
            names,
            crate::env::Env::obs_dim(&self.world.env),
            source,
            &book,
        )
        .map_err(|e| RunError::Dir(e.to_string()))?;
        *self.runner.teacher.inner_mut() = crate::teacher::region::AnyTeacher::Remote(Box::new(t));
        Ok(())
    }

    /// What a remote teacher's page shows of this run: the task and its ILG.
    pub fn remote_status(&self) -> crate::teacher::remote::Status {
        let g = &self.task.ilg;
        let plane = self.world.maze.as_ref().map(|mt| {
            let map = mt.env.walls().map();
            let s = mt.env.walls().scaling();
            let mut walls = Vec::new();
            for i in 0..map.rows {
                for j in 0..map.cols {
                    if map.is_wall(i, j) {
                        let [x, y] = map.cell_center(i, j, s);
                        walls.push([x - s / 2.0, y - s / 2.0, x + s / 2.0, y + s / 2.0]);
                    }
                }
            }
            let (w, h) = (map.cols as f64 * s / 2.0, map.rows as f64 * s / 2.0);
            let disks = mt
                .disks
                .iter()
                .enumerate()
                .filter_map(|(v, d)| d.map(|d| (g.name(v).to_string(), d.center, d.radius)))
                .collect();
            crate::teacher::remote::Plane {
                bounds: [-w, -h, w, h],
                walls,
                disks,
            }
        });
        crate::teacher::remote::Status {
            task: self.task.name.clone(),
            vertices: g.vertices.iter().map(|v| v.name.clone()).collect(),
            edges: g.edges.iter().map(|e| (e.from, e.to)).collect(),
            obs_dim: crate::env::Env::obs_dim(&self.world.env),
            plane,
            ..Default::default()
        }
    }

    /// A run at its start: Algorithm 1's initial state, untrained learners.
    fn fresh(task: Task, info: RunInfo, dir: &Path) -> Result<Self, RunError> {
        let world = world(&task)?;
        let teacher = world
            .teacher(&task, info.header.seed)
            .map_err(RunError::World)?;
        let learner = RceEdgeLearner::new(info.learner.clone(), info.header.seed);
        let mut runner = EnvRunner::new(
            &task.ilg,
            world.env.clone(),
            learner,
            teacher,
            info.header.seed,
        );
        runner.landmarks = world.regions.clone();
        let planner = Planner::new(&task.ilg, &task.planner);
        Ok(Run {
            task,
            info,
            dir: dir.to_path_buf(),
            world,
            runner,
            planner,
            metrics: Vec::new(),
            last_eval: None,
            evaluated: None,
            elapsed_before: 0.0,
            started: Instant::now(),
            lock: None,
        })
    }

    /// Takes the run directory for writing (training on): fails, naming the other process,
    /// if one already writes it. [`Run::create`] holds the lock already.
    pub fn lock(&mut self) -> Result<(), RunError> {
        if self.lock.is_none() {
            self.lock = Some(dir::lock(&self.dir)?);
        }
        Ok(())
    }

    /// The run's learning curve, labelled by task, method and overrides (`ilg plot`'s legend).
    pub fn curve(&self) -> LabelledCurve {
        labelled_curve(&self.info, &self.metrics)
    }

    /// Opens the run in `dir` at its latest checkpoint (or at the start, if it has none and
    /// has not trained yet).
    pub fn open(dir: &Path) -> Result<Self, RunError> {
        let (task, info) = open_settings(dir)?;
        let Some(ckpt) = latest_checkpoint(dir)? else {
            if let Some(trained) = trained_without_checkpoint(dir) {
                return Err(RunError::Dir(trained));
            }
            return Self::fresh(task, info, dir);
        };
        Self::open_at(task, info, dir, &ckpt)
    }

    /// What the run in `dir` has recorded up to its latest checkpoint (its settings, planner
    /// and metrics), read without loading its world, learner or replay: what `ilg plot` and
    /// `ilg graph` need, cheap for a Stack run whose checkpoint holds a replay of ~0.5 GB.
    /// Only the checkpoint's state.json is checked against its manifest.
    pub fn peek(dir: &Path) -> Result<RunView, RunError> {
        let (task, info) = open_settings(dir)?;
        let Some(ckpt) = latest_checkpoint(dir)? else {
            if let Some(trained) = trained_without_checkpoint(dir) {
                return Err(RunError::Dir(trained));
            }
            let planner = Planner::new(&task.ilg, &task.planner);
            return Ok(RunView {
                task,
                info,
                planner,
                metrics: Vec::new(),
            });
        };
        let state_path = ckpt.join("state.json");
        if let Some(want) = read_manifest(&ckpt)?.get("state.json") {
            check_sum(&state_path, want, "the checkpoint's manifest")?;
        }
        let state = read_state(&state_path, &task)?;
        Ok(RunView {
            task,
            info,
            planner: state.planner,
            metrics: state.metrics,
        })
    }

    fn open_at(task: Task, info: RunInfo, dir: &Path, ckpt: &Path) -> Result<Self, RunError> {
        verify_checkpoint(ckpt)?;
        let world = world(&task)?;
        let teacher = world
            .teacher(&task, info.header.seed)
            .map_err(RunError::World)?;
        let state_path = ckpt.join("state.json");
        let state = read_state(&state_path, &task)?;
        let damaged = |why: String| damaged_state(&state_path, &why);
        if state.policy_horizons.len() != task.ilg.len() {
            return Err(damaged(format!(
                "{} policies for a graph of {} vertices",
                state.policy_horizons.len(),
                task.ilg.len()
            )));
        }
        let (od, ad) = (world.env.obs_dim(), world.env.act_dim());
        let learner = RceEdgeLearner::load(
            &ckpt.join("learner.safetensors"),
            info.learner.clone(),
            (od, ad),
        )?;
        let pol = Loaded::read(&ckpt.join("policies.safetensors"))?;
        let mut policies = Vec::with_capacity(state.policy_horizons.len());
        for (v, h) in state.policy_horizons.iter().enumerate() {
            policies.push(match h {
                None => None,
                Some(hs) => {
                    let mut p = PathPolicy::default();
                    for (i, &horizon) in hs.iter().enumerate() {
                        check_horizon(horizon, &task.planner, &state_path)?;
                        let net = pol.mlp(&format!("v{v}.s{i}"), od, 2 * ad)?;
                        p = p.then(RcePolicy::new(net), horizon);
                    }
                    Some(p)
                }
            });
        }
        let teacher = TeacherLog::restore(teacher, state.teacher_counts, state.teacher_events);
        let mut runner =
            EnvRunner::restore(world.env.clone(), learner, teacher, policies, state.rng);
        runner.landmarks = world.regions.clone();
        Ok(Run {
            task,
            info,
            dir: dir.to_path_buf(),
            world,
            runner,
            planner: state.planner,
            metrics: state.metrics,
            last_eval: state.last_eval,
            evaluated: None,
            elapsed_before: state.elapsed_s,
            started: Instant::now(),
            lock: None,
        })
    }

    /// Raises the global step budget to `steps` (recorded in run.json as an override) and, if
    /// the run had stopped because the old budget was spent, lets it continue.
    pub fn extend_budget(&mut self, steps: u64) -> Result<(), RunError> {
        if steps < self.planner.budget.used.total() {
            return Err(RunError::Dir(format!(
                "--budget-steps {steps} is below the {} env steps this run has already spent",
                self.planner.budget.used.total()
            )));
        }
        self.planner.budget.limit = steps;
        self.task.planner.budget_steps = steps;
        self.info.planner.budget_steps = steps;
        if self.planner.stop == Some(crate::planner::StopReason::BudgetExhausted) {
            self.planner.stop = None;
        }
        self.record_resume_override(format!("planner.budget_steps={steps}"))
    }

    /// Records in run.json that this build resumes the run now, from its latest checkpoint's
    /// env steps (`ilg resume` calls it once the run is locked).
    pub fn record_resume(&mut self) -> Result<(), RunError> {
        let unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        self.info.resumes.push(Resume {
            build: crate::build(),
            env_steps: self.planner.budget.used.total(),
            unix_s,
        });
        self.write_info()
    }

    /// Records `set` in run.json's overrides as a change made on resuming, and writes run.json.
    fn record_resume_override(&mut self, set: String) -> Result<(), RunError> {
        self.info.overrides.push(format!("{set} (resume)"));
        self.write_info()
    }

    fn write_info(&self) -> Result<(), RunError> {
        let json = serde_json::to_vec_pretty(&self.info).expect("invariant: plain data serialises");
        write_atomic(&self.dir.join("run.json"), &json)
    }

    /// Raises the interval limit per edge to `limit` (recorded in run.json as an override), for
    /// a run started with a lower one, as quick-profile runs before its limit was scaled to its
    /// shorter intervals were. Refused below the current limit, and once some edge has had the
    /// current limit's intervals: that edge is already frozen, so the continued run would not
    /// be the run a start with `limit` gives.
    pub fn extend_intervals_limit(&mut self, limit: u32) -> Result<(), RunError> {
        let old = self.task.planner.intervals_limit;
        if limit < old {
            return Err(RunError::Dir(format!(
                "--intervals-limit {limit} is below the run's {old}"
            )));
        }
        let ilg = &self.task.ilg;
        if let Some(e) = (0..ilg.edges.len()).find(|&e| self.planner.state.intervals[e] >= old) {
            let edge = ilg.edges[e];
            return Err(RunError::Dir(format!(
                "--intervals-limit: edge {} -> {} has had {} intervals, the run's limit {old}, \
                 and is frozen",
                ilg.name(edge.from),
                ilg.name(edge.to),
                self.planner.state.intervals[e]
            )));
        }
        self.task.planner.intervals_limit = limit;
        self.info.planner.intervals_limit = limit;
        self.record_resume_override(format!("planner.intervals_limit={limit}"))
    }

    /// Seconds of training so far, over every session of this run.
    pub fn elapsed(&self) -> f64 {
        self.elapsed_before + self.started.elapsed().as_secs_f64()
    }

    /// Installs a callback called every 1000 edge steps (edge, steps left in its interval, budget).
    pub fn on_progress(&mut self, f: ProgressFn) {
        self.runner.progress = Some(f);
    }

    /// Runs one learning interval, evaluates, records and checkpoints. Returns its metrics row,
    /// or `None` once the planner has stopped.
    pub fn step(&mut self) -> Result<Option<MetricsRow>, RunError> {
        let (g, cfg) = (&self.task.ilg, &self.task.planner);
        let Some(rec) = self.planner.step(g, cfg, &mut self.runner)?.cloned() else {
            return Ok(None);
        };
        // A settled edge is never trained again: its replay, the bulk of a checkpoint, goes.
        for e in 0..g.edges.len() {
            if self.planner.state.learned[e] || self.planner.state.abandoned[e] {
                self.runner.learner.release_replay(e);
            }
        }
        let episodes = self.info.header.eval_episodes;
        let key = self.eval_key(episodes);
        if key.is_none() || key != self.evaluated {
            self.last_eval = self.evaluate(episodes);
            self.evaluated = key;
        }
        let edge_state = self.runner.learner.edges.get(&rec.edge);
        let metric = |name: &str| {
            edge_state.and_then(|s| s.last.iter().find(|(n, _)| *n == name).map(|(_, v)| *v))
        };
        let used = self.planner.budget.used;
        let counts = self.runner.teacher.counts();
        let wall = self.elapsed();
        let row = MetricsRow {
            env_steps: used.total(),
            interval: rec.interval,
            edge: g.edge_label(rec.edge),
            estimate: rec.estimate,
            final_reach: self
                .planner
                .state
                .best_final(g)
                .map_or(0.0, |f| self.planner.state.reach[f]),
            success_rate: self.last_eval.as_ref().map_or(0.0, |e| e.success_rate),
            edge_steps: used.edge,
            prefix_steps: used.prefix,
            estimation_steps: used.estimation,
            queries: counts.queries,
            illustrations: counts.illustrations,
            critic_loss: metric("critic_loss"),
            actor_loss: metric("actor_loss"),
            c_replay: metric("c_replay"),
            c_examples: metric("c_examples"),
            reached: self.runner.last_reached(),
            wall_s: wall,
            steps_per_s: used.total() as f64 / wall.max(1e-9),
        };
        self.metrics.push(row.clone());
        self.write_logs()?;
        self.checkpoint()?;
        Ok(Some(row))
    }

    /// Runs until the planner stops; writes the result and the final policy, with a final
    /// evaluation of `final_episodes` rollouts (0: the last per-interval evaluation).
    pub fn run(
        &mut self,
        final_episodes: usize,
        mut on_interval: impl FnMut(&MetricsRow),
    ) -> Result<RunResult, RunError> {
        while let Some(row) = self.step()? {
            on_interval(&row);
        }
        self.finish(final_episodes)
    }

    /// The best final's path policy, if a final has been reached.
    fn final_policy(&self) -> Option<(VertexId, &PathPolicy<RcePolicy>)> {
        let f = self.planner.state.best_final(&self.task.ilg)?;
        Some((f, self.runner.policies[f].as_ref()?))
    }

    /// What [`Run::evaluate`] would evaluate now over `episodes` rollouts (None: no final
    /// path policy yet).
    fn eval_key(&self, episodes: usize) -> Option<EvalKey> {
        let (f, policy) = self.final_policy()?;
        Some(EvalKey {
            vertex: f,
            path: self.planner.state.path[f].clone()?,
            segments: policy
                .segments
                .iter()
                .map(|(p, h)| (p.actor.sizes.clone(), p.actor.params.clone(), *h))
                .collect(),
            episodes,
        })
    }

    /// Any-time whole-task success of the current final path policy over `episodes` rollouts.
    pub fn evaluate(&self, episodes: usize) -> Option<EvalResult> {
        let (f, policy) = self.final_policy()?;
        let g = &self.task.ilg;
        let path = path_vertices(g, self.planner.state.path[f].as_deref()?);
        let world = &self.world;
        let inside = |v: VertexId, obs: &[f64], truth: &[f64]| world.inside(v, obs, truth);
        let mut env = self.world.env.clone();
        Some(evaluate_path(
            &mut env,
            policy,
            &path,
            &g.finals,
            &inside,
            world.eval_plan(episodes),
        ))
    }

    /// The path policy a picture of the run shows, and what it is in words: with `edge`, the
    /// path through that edge as it is now (the adopted policy of the edge's source, then the
    /// edge's current actor for the horizon its last interval gave), which shows an edge while
    /// it is still being learned; without, the final path policy, or before a final has been
    /// reached the path through the edge of the last interval. Err says why there is none.
    pub fn shown_policy(
        &self,
        edge: Option<EdgeId>,
    ) -> Result<(PathPolicy<RcePolicy>, String), String> {
        let g = &self.task.ilg;
        let edge = match edge {
            Some(e) => e,
            None => {
                if let Some((_, p)) = self.final_policy() {
                    return Ok((p.clone(), "the final path policy".into()));
                }
                match self.planner.trace.last() {
                    Some(r) => r.edge,
                    None => return Err("the run has not trained any edge yet".into()),
                }
            }
        };
        let label = g.edge_label(edge);
        let Some(last) = self.planner.trace.iter().rev().find(|r| r.edge == edge) else {
            return Err(format!("edge {label} has not been trained yet"));
        };
        let intervals = self.planner.trace.iter().filter(|r| r.edge == edge).count();
        let prefix = self.runner.policies[g.edges[edge].from]
            .as_ref()
            .ok_or_else(|| format!("edge {label}: its source has no path policy"))?;
        if !self.runner.learner.edges.contains_key(&edge) {
            return Err(format!("edge {label}: the learner holds no actor for it"));
        }
        horizon_in_range(last.horizon, &self.task.planner).map_err(|most| {
            format!(
                "edge {label}: its last interval's horizon of {} steps is outside 1 to {most} \
                 (episode_length + horizon_slack): the checkpoint is damaged",
                last.horizon
            )
        })?;
        let policy = prefix.then(
            EdgeLearner::<AnyEnv>::policy(&self.runner.learner, edge),
            last.horizon,
        );
        let estimate = last
            .estimate
            .map_or("not estimated".into(), |e| format!("estimate {e:.2}"));
        Ok((
            policy,
            format!(
                "edge {label} after {intervals} interval{} ({estimate})",
                if intervals == 1 { "" } else { "s" }
            ),
        ))
    }

    /// A Stack task's rollout of `policy` (from the evaluation's first reset seed) for
    /// pictures: per step the qpos and the true state; None for other envs.
    #[cfg(feature = "stack")]
    pub fn stack_rollout(
        &self,
        policy: &PathPolicy<RcePolicy>,
    ) -> Option<crate::env::stack::StackRollout> {
        let crate::env::any::AnyEnv::Stack(env) = &self.world.env else {
            return None;
        };
        let mut env = (**env).clone();
        Some(env.record(EVAL_SEED, policy.horizon(), |t, _, obs, act| {
            policy.act(t, obs, act)
        }))
    }

    /// Transitions each trained edge's learner holds (none once the planner has settled the
    /// edge, learned or abandoned: it is never trained again).
    pub fn replay_sizes(&self) -> BTreeMap<EdgeId, usize> {
        self.runner
            .learner
            .edges
            .iter()
            .map(|(&e, st)| (e, st.replay.len()))
            .collect()
    }

    /// The run's world: its env, landmark regions, route and horizons.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Positions (x, y) of `n` rollouts of `policy` from the evaluation's reset seeds, for
    /// pictures ([`World::position_offset`]).
    pub fn policy_rollouts(&self, policy: &PathPolicy<RcePolicy>, n: u64) -> Vec<Vec<[f64; 2]>> {
        let xy = self.world.position_offset();
        eval::rollout_positions(&mut self.world.env.clone(), policy, n, EVAL_SEED, xy)
    }

    /// Writes result.json and policy.safetensors; the result carries an evaluation of
    /// `final_episodes` rollouts (or the last per-interval one if 0).
    pub fn finish(&mut self, final_episodes: usize) -> Result<RunResult, RunError> {
        if final_episodes > 0 {
            self.last_eval = self.evaluate(final_episodes).or(self.last_eval.take());
            // last_eval is no longer the per-interval evaluation `evaluated` describes.
            self.evaluated = None;
        }
        let g = &self.task.ilg;
        let outcome = self.planner.outcome(g);
        let path = outcome.path.as_ref().map(|p| {
            path_vertices(g, p)
                .iter()
                .map(|&v| g.name(v).to_string())
                .collect()
        });
        let horizons = self
            .final_policy()
            .map(|(_, p)| p.segments.iter().map(|s| s.1).collect());
        let mut policy_file = None;
        if let Some((_, p)) = self.final_policy() {
            let mut tf = TensorFile::default();
            save_path_policy(&mut tf, "policy", p);
            let path = self.dir.join(POLICY_FILE);
            tf.write(&path)?;
            policy_file = Some(file_sum(&path)?);
        }
        let result = RunResult {
            task: self.task.name.clone(),
            seed: self.info.header.seed,
            outcome,
            path,
            horizons,
            eval: self.last_eval.clone(),
            teacher: self.runner.teacher.counts(),
            wall_s: self.elapsed(),
            policy_file,
            checkpoint: Some(self.planner.trace.len()),
        };
        let json = serde_json::to_vec_pretty(&result).expect("invariant: plain data serialises");
        write_atomic(&self.dir.join("result.json"), &json)?;
        Ok(result)
    }

    fn write_logs(&self) -> Result<(), RunError> {
        let mut csv = csv::Writer::from_writer(Vec::new());
        for r in &self.metrics {
            csv.serialize(r)
                .map_err(|e| RunError::Dir(format!("metrics.csv: {e}")))?;
        }
        let bytes = csv
            .into_inner()
            .map_err(|e| RunError::Dir(format!("metrics.csv: {e}")))?;
        write_atomic(&self.dir.join("metrics.csv"), &bytes)?;
        write_atomic(
            &self.dir.join("metrics.jsonl"),
            jsonl(&self.metrics).as_bytes(),
        )?;
        write_atomic(
            &self.dir.join("trace.jsonl"),
            jsonl(&self.planner.trace).as_bytes(),
        )?;
        let events = jsonl(self.runner.teacher.events());
        write_atomic(&self.dir.join("teacher.jsonl"), events.as_bytes())?;
        Ok(())
    }

    fn checkpoint(&self) -> Result<(), RunError> {
        let n = self.planner.trace.len();
        let root = self.dir.join("checkpoints");
        let tmp = root.join(format!("ckpt-{n:06}.tmp"));
        let done = root.join(format!("ckpt-{n:06}"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        let state = RunState {
            planner: self.planner.clone(),
            rng: self.runner.rng().clone(),
            teacher_counts: self.runner.teacher.counts(),
            teacher_events: self.runner.teacher.events().to_vec(),
            policy_horizons: self
                .runner
                .policies
                .iter()
                .map(|p| p.as_ref().map(|p| p.segments.iter().map(|s| s.1).collect()))
                .collect(),
            metrics: self.metrics.clone(),
            last_eval: self.last_eval.clone(),
            elapsed_s: self.elapsed(),
        };
        let json = serde_json::to_vec(&state).expect("invariant: plain data serialises");
        std::fs::write(tmp.join("state.json"), json).map_err(io(&tmp))?;
        self.runner.learner.save(&tmp.join("learner.safetensors"))?;
        let mut tf = TensorFile::default();
        for (v, p) in self.runner.policies.iter().enumerate() {
            if let Some(p) = p {
                save_path_policy(&mut tf, &format!("v{v}"), p);
            }
        }
        tf.write(&tmp.join("policies.safetensors"))?;
        // The manifest last: the size and CRC-32 of each file, checked when the run is
        // opened, so a file damaged later is an error naming it, not silently wrong weights.
        let mut manifest = std::collections::BTreeMap::new();
        for f in CHECKPOINT_FILES {
            manifest.insert(f.to_string(), file_sum(&tmp.join(f))?);
        }
        let json = serde_json::to_vec_pretty(&manifest).expect("invariant: plain data serialises");
        std::fs::write(tmp.join(MANIFEST), json).map_err(io(&tmp))?;
        std::fs::rename(&tmp, &done).map_err(io(&done))?;
        // Older checkpoints go once the new one is complete.
        for entry in std::fs::read_dir(&root).map_err(io(&root))? {
            let path = entry.map_err(io(&root))?.path();
            if path != done
                && path
                    .file_name()
                    .is_some_and(|f| f.to_string_lossy().starts_with("ckpt-"))
            {
                std::fs::remove_dir_all(&path).map_err(io(&path))?;
            }
        }
        Ok(())
    }
}

/// Where a run keeps the copy of vertex `v`'s illustrations file `file` (the extension kept:
/// it names the format).
fn illustration_copy(v: usize, file: &Path) -> String {
    let ext = file
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    format!("illustrations/v{v}.{ext}")
}

/// The illustrations files of `task` to copy into its run (name in the run, source).
fn illustration_copies(task: &Task) -> Vec<(String, PathBuf)> {
    (task.ilg.vertices.iter().enumerate())
        .filter_map(|(v, x)| {
            let f = x.illustrations.as_ref()?;
            Some((illustration_copy(v, f), f.clone()))
        })
        .collect()
}

/// What the planner did in an ILG-Learn (or RCE end-to-end) run, read from its files without
/// making its env: `ilg trace`.
pub struct RunTrace {
    /// The task, with the run's settings.
    pub task: Task,
    /// One record per learning interval on disk (trace.jsonl).
    pub trace: Vec<crate::planner::IntervalRecord>,
    /// result.json, if the run finished.
    pub result: Option<RunResult>,
    /// eval.json, if `ilg eval` measured the final policy again.
    pub eval: Option<EvalResult>,
}

impl RunTrace {
    /// What `ilg trace` prints: every record in `ilg plan`'s form (`brief`: its first line
    /// only), then why the run stopped, the estimate at the stop and the final policy's latest
    /// measured success (eval.json, else result.json's), or how far an unfinished run got.
    pub fn text(&self, dir: &Path, brief: bool) -> String {
        let view = crate::planner::TraceView {
            ilg: &self.task.ilg,
        };
        let mut s = String::new();
        for rec in &self.trace {
            let text = view.record(rec);
            if brief {
                s += text.lines().next().unwrap_or_default();
                s.push('\n');
            } else {
                s += &text;
            }
        }
        let Some(r) = &self.result else {
            s += &format!(
                "unfinished: {} intervals on disk (`ilg resume {}` continues it)\n",
                self.trace.len(),
                dir.display()
            );
            return s;
        };
        s += &view.outcome(&r.outcome, self.task.planner.success_threshold);
        if let Some(at) = r.checkpoint
            && at < self.trace.len()
        {
            s += &format!(
                "note: result.json is of interval {at}; the run was resumed and trained on to \
                 interval {}\n",
                self.trace.len()
            );
        }
        s += &match self.eval.as_ref().or(r.eval.as_ref()) {
            Some(e) => format!(
                "final path policy: whole-task success {:.3} over {} rollouts of {} steps (the \
                 planner's estimate at the stop: {:.3})\n",
                e.success_rate, e.episodes, e.horizon, r.outcome.reach
            ),
            None => "final path policy: none (no final landmark was reached)\n".to_string(),
        };
        s
    }
}

/// Reads the trace of the run in `dir` (see [`RunTrace`]); a damaged line of trace.jsonl, or a
/// damaged result.json or eval.json, is an error naming the file (and line).
pub fn read_trace(dir: &Path) -> Result<RunTrace, RunError> {
    let (task, _) = open_settings(dir)?;
    // Every id the files name is drawn by name: none may lie outside the ILG.
    let (edges, vertices) = (task.ilg.edges.len(), task.ilg.len());
    let optional = |name: &str| -> Result<Option<String>, RunError> {
        let p = dir.join(name);
        match std::fs::read_to_string(&p) {
            Ok(t) => Ok(Some(t)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io(&p)(e)),
        }
    };
    let parse_err = |name: &str, e: serde_json::Error| {
        RunError::Dir(format!("{}: {e}", dir.join(name).display()))
    };
    // A run that has not finished its first interval has no trace yet.
    let text = optional("trace.jsonl")?.unwrap_or_default();
    let path = dir.join("trace.jsonl");
    let mut trace = Vec::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let rec: crate::planner::IntervalRecord = serde_json::from_str(line)
            .map_err(|e| RunError::Dir(format!("{} line {}: {e}", path.display(), i + 1)))?;
        let sets = &rec.sets;
        let bad_edge = rec.edge >= edges
            || rec.scores.iter().any(|(e, _)| *e >= edges)
            || sets
                .learned
                .iter()
                .chain(&sets.abandoned)
                .any(|&e| e >= edges);
        let bad_vertex = sets.explored.iter().any(|&v| v >= vertices);
        if bad_edge || bad_vertex || rec.reach.len() != vertices {
            return Err(RunError::Dir(format!(
                "{} line {}: the record does not fit the run's ILG ({vertices} vertices, {edges} \
                 edges)",
                path.display(),
                i + 1
            )));
        }
        trace.push(rec);
    }
    let result: Option<RunResult> = match optional("result.json")? {
        Some(t) => Some(serde_json::from_str(&t).map_err(|e| parse_err("result.json", e))?),
        None => None,
    };
    if let Some(o) = result.as_ref().map(|r| &r.outcome) {
        let stop_vertex = match o.stop {
            crate::planner::StopReason::FinalReached { vertex, .. } => Some(vertex),
            _ => None,
        };
        let bad = stop_vertex
            .into_iter()
            .chain(o.final_vertex)
            .any(|v| v >= vertices)
            || o.path.iter().flatten().any(|&e| e >= edges);
        if bad {
            return Err(RunError::Dir(format!(
                "{}: its outcome names a vertex or edge outside the run's ILG ({vertices} \
                 vertices, {edges} edges)",
                dir.join("result.json").display()
            )));
        }
    }
    let eval = match optional("eval.json")? {
        Some(t) => Some(serde_json::from_str(&t).map_err(|e| parse_err("eval.json", e))?),
        None => None,
    };
    Ok(RunTrace {
        task,
        trace,
        result,
        eval,
    })
}

/// The task and settings of the ILG-Learn run in `dir` (task.toml with run.json's settings,
/// which pass the task file's checks again: run.json is a file a user can edit).
fn open_settings(dir: &Path) -> Result<(Task, RunInfo), RunError> {
    let (kind, info_text) = RunKind::read(dir)?;
    if let Some(note) = baseline_run_note(dir, kind) {
        return Err(RunError::Dir(note));
    }
    let info: RunInfo = serde_json::from_str(&info_text)
        .map_err(|e| RunError::Dir(format!("{}: {e}", dir.join("run.json").display())))?;
    let mut task = dir::read_task(dir)?;
    // Illustrations files: the run's own copies, made when it was created.
    for (v, x) in task.ilg.vertices.iter_mut().enumerate() {
        if let Some(f) = &mut x.illustrations {
            *f = dir.join(illustration_copy(v, f));
        }
    }
    task.planner = info.planner.clone();
    task.learner = info.learner.clone();
    // run.json is a file a user can edit: its settings pass the task file's checks again.
    let bad: Vec<String> = (task
        .planner
        .check()
        .into_iter()
        .map(|(k, m)| format!("planner.{k}: {m}")))
    .chain(
        task.learner
            .check()
            .into_iter()
            .map(|(k, m)| format!("learner.{k}: {m}")),
    )
    .collect();
    if !bad.is_empty() {
        return Err(dir::edited_run_json(dir, &bad.join("; ")));
    }
    Ok((task, info))
}

/// The file a finished run keeps its final path policy in.
pub const POLICY_FILE: &str = "policy.safetensors";

/// Any-time whole-task success over `episodes` rollouts of the final path policy a finished
/// run saved (policy.safetensors, checked against the size and CRC-32 in result.json; the path
/// from result.json), with the task's graph. `Ok(None)` if the run has not finished (no
/// result.json), finished without reaching a final landmark, or was resumed to train on since
/// (a checkpoint newer than the result: evaluate that instead).
pub fn evaluate_saved(dir: &Path, episodes: usize) -> Result<Option<(Ilg, EvalResult)>, RunError> {
    let (task, _) = open_settings(dir)?;
    let result_path = dir.join("result.json");
    if !result_path.exists() {
        return Ok(None);
    }
    let result: RunResult =
        serde_json::from_str(&std::fs::read_to_string(&result_path).map_err(io(&result_path))?)
            .map_err(|e| RunError::Dir(format!("{}: {e}", result_path.display())))?;
    // Resumed to train on since this result: the latest checkpoint is the run's state.
    let latest = latest_checkpoint(dir)?.and_then(|c| {
        let name = c.file_name()?.to_string_lossy().into_owned();
        name.strip_prefix("ckpt-")?.parse::<usize>().ok()
    });
    if let (Some(at), Some(made)) = (latest, result.checkpoint)
        && at > made
    {
        return Ok(None);
    }
    let Some(names) = result.path else {
        return Ok(None);
    };
    let g = &task.ilg;
    let path: Vec<VertexId> = names
        .iter()
        .map(|n| {
            g.vertex_id(n).ok_or_else(|| {
                RunError::Dir(format!(
                    "{}: its path names `{n}`, which task.toml has no vertex of",
                    result_path.display()
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let chain = path.first() == Some(&g.source)
        && path
            .windows(2)
            .all(|w| g.edges.iter().any(|e| e.from == w[0] && e.to == w[1]));
    if !chain {
        return Err(RunError::Dir(format!(
            "{}: its path {} is not a path of the task's graph from its source",
            result_path.display(),
            names.join(" -> ")
        )));
    }
    let policy_path = dir.join(POLICY_FILE);
    if !policy_path.is_file() {
        return Err(RunError::Dir(format!(
            "{} is missing: result.json says the run reached {}, whose policy it holds",
            policy_path.display(),
            names.last().map_or("a final", String::as_str)
        )));
    }
    if let Some(want) = &result.policy_file {
        check_sum(&policy_path, want, "result.json")?;
    }
    let world = world(&task)?;
    let policy = load_path_policy(
        &policy_path,
        "policy",
        world.env.obs_dim(),
        world.env.act_dim(),
        &task.planner,
    )?;
    if policy.segments.len() + 1 != path.len() {
        return Err(RunError::Dir(format!(
            "{}: {} policy segments for the {} edges of result.json's path: the files disagree",
            policy_path.display(),
            policy.segments.len(),
            path.len() - 1
        )));
    }
    let inside = |v: VertexId, obs: &[f64], truth: &[f64]| world.inside(v, obs, truth);
    let mut env = world.env.clone();
    let eval = evaluate_path(
        &mut env,
        &policy,
        &path,
        &g.finals,
        &inside,
        world.eval_plan(episodes),
    );
    Ok(Some((task.ilg, eval)))
}

/// If the run in `dir` has trained (metrics.csv has rows, or result.json exists) yet holds no
/// checkpoint, why it can be neither continued nor started again in place.
fn trained_without_checkpoint(dir: &Path) -> Option<String> {
    let rows = std::fs::read_to_string(dir.join("metrics.csv"))
        .map_or(0, |t| t.lines().count().saturating_sub(1));
    let finished = dir.join("result.json").exists();
    let saved = dir.join(POLICY_FILE).exists();
    (rows > 0 || finished).then(|| {
        format!(
            "{} has trained ({rows} intervals in metrics.csv{}) but {} holds no checkpoint \
             (deleted or moved?): it cannot continue, nor start again over its own files{}",
            dir.display(),
            if finished { ", result.json" } else { "" },
            dir.join("checkpoints").display(),
            if saved {
                "; `ilg eval` still evaluates its saved final policy (policy.safetensors)"
            } else {
                ""
            }
        )
    })
}

/// Saves a path policy's segment actors as `{p}.s{i}` with their sizes.
fn save_path_policy(tf: &mut TensorFile, p: &str, policy: &PathPolicy<RcePolicy>) {
    for (i, (seg, horizon)) in policy.segments.iter().enumerate() {
        tf.f32(format!("{p}.s{i}"), &seg.actor.params);
        tf.meta(format!("{p}.s{i}.sizes"), &seg.actor.sizes);
        tf.meta(format!("{p}.s{i}.horizon"), horizon);
    }
    tf.meta(format!("{p}.segments"), &policy.segments.len());
}

/// Reads a path policy saved under `p` (e.g. `policy` in policy.safetensors).
/// Its networks must take `obs_dim` values and give the mean and log-std of `act_dim` actions,
/// its horizons be ones `planner` can give.
pub fn load_path_policy(
    path: &Path,
    p: &str,
    obs_dim: usize,
    act_dim: usize,
    planner: &PlannerConfig,
) -> Result<PathPolicy<RcePolicy>, RunError> {
    let l = Loaded::read(path)?;
    let n: usize = l.meta(&format!("{p}.segments"))?;
    let mut policy = PathPolicy::default();
    for i in 0..n {
        let horizon: usize = l.meta(&format!("{p}.s{i}.horizon"))?;
        check_horizon(horizon, planner, path)?;
        let net = l.mlp(&format!("{p}.s{i}"), obs_dim, 2 * act_dim)?;
        policy = policy.then(RcePolicy::new(net), horizon);
    }
    Ok(policy)
}

/// A segment horizon is a successful entry step plus `horizon_slack`, or `episode_length`: one
/// above that is damage (and a huge one would make every rollout endless).
fn check_horizon(horizon: usize, planner: &PlannerConfig, file: &Path) -> Result<(), RunError> {
    horizon_in_range(horizon, planner).map_err(|most| {
        RunError::Dir(format!(
            "{}: a policy segment's horizon of {horizon} steps, where this run's settings allow \
             1 to {most} (episode_length + horizon_slack): the file is damaged",
            file.display()
        ))
    })
}

/// Ok if `horizon` is in 1..=episode_length + horizon_slack, else Err(that largest one).
fn horizon_in_range(horizon: usize, planner: &PlannerConfig) -> Result<(), usize> {
    let most = planner.episode_length.saturating_add(planner.horizon_slack);
    if horizon == 0 || horizon > most {
        return Err(most);
    }
    Ok(())
}

/// If `dir` holds a BC or HRM baseline run, what can be done with it instead of what
/// only an ILG-Learn run (or RCE end to end) supports.
fn baseline_run_note(dir: &Path, kind: RunKind) -> Option<String> {
    let d = dir.display();
    match kind {
        RunKind::Bc => Some(format!(
            "{d} is a BC baseline run (`ilg baseline bc`), not an ILG-Learn run: it has no planner \
             to resume, evaluate or draw; its result.json holds its 1000-rollout evaluation \
             (`ilg table {d}`), `ilg render {d}` draws its rollouts"
        )),
        RunKind::Hrm => Some(format!(
            "{d} is an HRM baseline run (`ilg baseline hrm`), not an ILG-Learn run: `ilg resume \
             {d}` continues it, `ilg table {d}` and `ilg plot {d}` show it"
        )),
        RunKind::Diffusion => Some(format!(
            "{d} is a Diffusion Policy baseline run (`ilg baseline diffusion`), not an ILG-Learn \
             run: `ilg resume {d}` continues it, `ilg table {d}` shows it, `ilg render {d}` \
             draws its rollouts"
        )),
        RunKind::Ilg => None,
    }
}

/// The newest complete checkpoint directory of a run, if any.
pub fn latest_checkpoint(dir: &Path) -> Result<Option<PathBuf>, RunError> {
    let root = dir.join("checkpoints");
    if !root.exists() {
        return Ok(None);
    }
    let mut all: Vec<PathBuf> = Vec::new();
    for entry in std::fs::read_dir(&root).map_err(io(&root))? {
        let path = entry.map_err(io(&root))?.path();
        let name = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with("ckpt-") && !name.ends_with(".tmp") {
            all.push(path);
        }
    }
    all.sort();
    let Some(best) = all.last() else {
        return Ok(None);
    };
    // ilg writes a checkpoint into ckpt-N.tmp and renames it when complete, so a ckpt-N
    // without its files was made or damaged by something else: say so, and what to do.
    let complete = |p: &Path| CHECKPOINT_FILES.iter().all(|f| p.join(f).is_file());
    if !complete(best) {
        let missing: Vec<&str> = CHECKPOINT_FILES
            .iter()
            .copied()
            .filter(|f| !best.join(f).is_file())
            .collect();
        let before = all[..all.len() - 1].iter().rev().find(|p| complete(p));
        return Err(RunError::Dir(format!(
            "{} is not a complete checkpoint (no {}): ilg did not write it so; move it away{}",
            best.display(),
            missing.join(", "),
            before.map_or(
                " (there is no earlier complete checkpoint)".to_string(),
                |p| { format!(" and the run continues from {}", p.display()) }
            )
        )));
    }
    Ok(Some(best.clone()))
}

/// A checkpoint's manifest: each file's size and CRC-32 (written since session 5; older
/// checkpoints have none and are read unchecked).
const MANIFEST: &str = "manifest.json";

/// The size and CRC-32 of a file, as a checkpoint's manifest (and result.json, for
/// policy.safetensors) records them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    /// Size in bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE), 8 hex digits.
    pub crc32: String,
}

/// Checks `path` against `want`, or says it is damaged.
fn check_sum(path: &Path, want: &FileSum, whose: &str) -> Result<(), RunError> {
    let got = file_sum(path)?;
    if got == *want {
        return Ok(());
    }
    Err(RunError::Dir(format!(
        "{} is damaged: {} bytes with CRC-32 {}, where {whose} says {} bytes with CRC-32 {}",
        path.display(),
        got.bytes,
        got.crc32,
        want.bytes,
        want.crc32
    )))
}

fn file_sum(path: &Path) -> Result<FileSum, RunError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    Ok(FileSum {
        bytes: bytes.len() as u64,
        crc32: format!("{:08x}", crc32fast::hash(&bytes)),
    })
}

/// Checks checkpoint `ckpt`'s files against its manifest, if it has one.
fn verify_checkpoint(ckpt: &Path) -> Result<(), RunError> {
    for (name, want) in &read_manifest(ckpt)? {
        check_sum(&ckpt.join(name), want, "the checkpoint's manifest").map_err(|e| {
            RunError::Dir(format!(
                "{e}; the run cannot continue from it (a copy of the run directory from before \
                 the damage can)"
            ))
        })?;
    }
    Ok(())
}

/// A checkpoint's state.json, its planner checked against the task's graph.
fn read_state(state_path: &Path, task: &Task) -> Result<RunState, RunError> {
    let state: RunState =
        serde_json::from_str(&std::fs::read_to_string(state_path).map_err(io(state_path))?)
            .map_err(|e| RunError::Dir(format!("{}: {e}", state_path.display())))?;
    state
        .planner
        .check(&task.ilg)
        .map_err(|why| damaged_state(state_path, &why))?;
    Ok(state)
}

/// "state.json: why: the checkpoint is damaged".
fn damaged_state(state_path: &Path, why: &str) -> RunError {
    RunError::Dir(format!(
        "{}: {why}: the checkpoint is damaged",
        state_path.display()
    ))
}

/// Checkpoint `ckpt`'s manifest (file name to size and CRC-32); empty if it has none.
fn read_manifest(ckpt: &Path) -> Result<std::collections::BTreeMap<String, FileSum>, RunError> {
    let path = ckpt.join(MANIFEST);
    if !path.exists() {
        return Ok(Default::default());
    }
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text)
        .map_err(|e| RunError::Dir(format!("{}: damaged manifest: {e}", path.display())))
}

/// The files every checkpoint directory holds.
const CHECKPOINT_FILES: &[&str] = &["state.json", "learner.safetensors", "policies.safetensors"];

/// One JSON line per record.
fn jsonl<T: Serialize>(items: &[T]) -> String {
    let mut s = String::new();
    for item in items {
        s.push_str(&serde_json::to_string(item).expect("invariant: plain data serialises"));
        s.push('\n');
    }
    s
}
