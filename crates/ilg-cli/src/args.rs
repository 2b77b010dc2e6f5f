//! The command line: every subcommand and its arguments (parsed by clap, then dispatched by
//! `main.rs` to `commands/`).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};
use ilg::learn::bf16::kernel_report;
use std::process::ExitCode;

use crate::commands::train::train_seeds;

/// `ilg --version`: the version and git commit, then which matrix-product kernels this machine
/// runs.
fn long_version() -> &'static str {
    static TEXT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TEXT.get_or_init(|| format!("{}\n{}", ilg::build(), kernel_report()))
}

/// Teach long-horizon tasks with Illustrated Landmark Graphs; learn them with ILG-Learn.
#[derive(Parser)]
#[command(name = "ilg", version, long_version = long_version(), about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Validate a task file and print a summary of its ILG.
    Check {
        /// A built-in task name (e.g. diagonal-maze-3x3) or a path to a task file.
        task: String,
    },
    /// Dry-run the planner on scripted estimates: how will it spend effort on this ILG?
    Plan {
        /// A built-in task name or a path to a task file.
        task: String,
        /// The script: each edge's estimate, interval by interval (see `ilg::planner::Script`).
        #[arg(long)]
        simulate: PathBuf,
        /// Print the trace as JSON lines (one record per interval, then the outcome).
        #[arg(long)]
        json: bool,
    },
    /// Train ILG-Learn on a task: writes a run directory (metrics, trace, teacher log,
    /// checkpoints, final policy) and prints the success rate.
    Train(TrainArgs),
    /// Train a baseline of the paper's comparison on a task (`docs/baselines.md`).
    Baseline {
        #[command(subcommand)]
        command: BaselineCommand,
    },
    /// Continue a killed or stopped run from its last checkpoint.
    Resume(ResumeArgs),
    /// Evaluate a run's final policy (ILG-Learn, RCE, BC, Diffusion Policy, HRM) under the one
    /// protocol of every method: any-time whole-task success over the task's evaluation
    /// horizon from the fixed evaluation starts, and per-landmark reach; writes RUN/eval.json.
    Eval {
        /// The run directory.
        run: PathBuf,
        /// Rollouts.
        #[arg(long, default_value_t = 1000)]
        episodes: usize,
    },
    /// Draw a maze task as SVG (built-in or Gymnasium-Robotics; Stack: a strip of frames):
    /// walls, landmarks, the ILG's edges, and trajectories.
    Render {
        /// A built-in maze task name, a path to a task file, or a run directory (then its
        /// final policy's rollouts are drawn too).
        task: String,
        /// Where to write the SVG.
        #[arg(short, long)]
        output: PathBuf,
        /// Trajectories to draw: JSON, a list of rollouts, each a list of observations; the
        /// position (x, y) is their first two components, or a Dict observation's
        /// `achieved_goal` (Gymnasium-Robotics' mazes).
        #[arg(long)]
        rollouts: Option<PathBuf>,
        /// Also draw this many rollouts of the scripted noisy demonstrator.
        #[arg(long, default_value_t = 0)]
        demos: u64,
        /// For a run directory: this many rollouts of its final path policy.
        #[arg(long, default_value_t = 5)]
        policy_rollouts: u64,
        /// For an ILG-Learn run directory: draw the path through this edge as it is now
        /// ("FROM -> TO", as metrics.csv names it): the adopted policy of FROM, then the
        /// edge's latest actor; works while the run is still learning. Without it a run with
        /// no final policy yet draws the edge of its last interval.
        #[arg(long)]
        edge: Option<String>,
    },
    /// Learning curves of runs as SVG: whole-task success against env steps; runs of one
    /// configuration (same task and overrides, any seed) as a mean line with a min–max band;
    /// finished BC and Diffusion Policy runs (trained offline) as dashed level lines at their
    /// final success beside them.
    Plot {
        /// Run directories.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Where to write the SVG.
        #[arg(short, long, default_value = "curves.svg")]
        output: PathBuf,
        /// The figure's title (default: "Whole-task success: " and the runs' tasks).
        #[arg(long)]
        title: Option<String>,
        /// Draw this metrics.csv column instead of whole-task success, e.g. planner/estimate
        /// (the teacher's estimate of each interval), train/reached (how often the interval's
        /// training episodes got into the edge's target landmark), train/c_replay; runs that
        /// learn from env steps only (ILG-Learn, RCE, HRM).
        #[arg(long, value_name = "COLUMN")]
        metric: Option<String>,
    },
    /// A Markdown table of runs (ILG-Learn, RCE end to end, BC, Diffusion Policy, HRM): one row
    /// per run, then one per configuration (task, method, settings) with the mean, min and max
    /// success. An unfinished run's row says how far it got and whether a process is writing it
    /// now; a sweep directory stands for its runs (those not started yet are named after the
    /// table).
    Table {
        /// Run directories, or sweep directories (`ilg sweep --out`).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
    },
    /// The ILG of a run as SVG: each edge's intervals and best estimate, the explored tree,
    /// the chosen path.
    Graph {
        /// The run directory.
        run: PathBuf,
        /// Where to write the SVG (default RUN/graph.svg).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// What the planner did in a run, interval by interval, in `ilg plan`'s form: the edge
    /// trained, every frontier score, the estimate, reach and the sets; then why it stopped, the
    /// estimate at the stop and the final policy's 1000-rollout success.
    Trace {
        /// The run directory (ILG-Learn or RCE end to end).
        run: PathBuf,
        /// One line per interval (edge, estimate, steps) instead of the full records.
        #[arg(long)]
        brief: bool,
    },
    /// Run a sweep file (tasks × seeds × methods) as one run directory each under --out, on
    /// this machine, a Ray cluster or Slurm; re-running it skips finished runs and resumes the
    /// others; at the end the table of every run and a learning-curve figure per task.
    Sweep {
        /// The sweep file (`[sweep]` or `[[sweep]]` tables: tasks, seeds, method, set; see
        /// docs/sweeps.md).
        spec: PathBuf,
        /// The sweep directory (with --backend ray on a cluster: storage every worker sees).
        #[arg(long)]
        out: PathBuf,
        /// Where the runs execute.
        #[arg(long, value_enum, default_value = "local")]
        backend: crate::commands::sweep::Backend,
        /// With --backend ray: the address of a running Ray cluster (else a local one is
        /// started and stopped).
        #[arg(long)]
        address: Option<String>,
        /// Runs at a time (local: child processes, default one per core; ray: the CPUs of the
        /// local cluster; slurm: the array's throttle, default none).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Start, resume or skip run K of a sweep directory's plan (what every sweep backend's
    /// workers run).
    SweepOne {
        /// The sweep directory.
        dir: PathBuf,
        /// The run's index in DIR/sweep.json (0-based).
        index: usize,
    },
    /// Environment tools.
    Env {
        #[command(subcommand)]
        command: EnvCommand,
    },
}

/// `ilg train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// A built-in task name (e.g. diagonal-maze-3x3) or a path to a task file.
    pub task: String,
    /// The run's seed (weights, resets, illustrations, exploration).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Several seeds, e.g. 0-4 or 0,2,5: one run each, as child processes, --jobs at a
    /// time (one per core by default), in --out/seedN.
    #[arg(long, conflicts_with = "seed")]
    pub seeds: Option<String>,
    /// Runs at a time with --seeds.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Override a parameter: section.key=value, e.g. planner.interval_length=20000.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// The run directory (default runs/<task>-seed<N>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Rollouts of the whole-task evaluation after each interval.
    #[arg(long, default_value_t = 100)]
    pub eval_episodes: usize,
    /// Rollouts of the final evaluation printed at the end.
    #[arg(long, default_value_t = 1000)]
    pub final_episodes: usize,
    /// A named set of overrides applied before --set: `quick` (64 hidden units, 20k-step
    /// intervals, and the planner's interval limit, exploitation bonus and extension penalty
    /// scaled to them, 5x for the paper's 100k; minutes per maze run) or `paper` (the task file
    /// as written: for the built-in tasks, the paper's Table 3).
    #[arg(long, default_value = "quick")]
    pub profile: String,
    /// Worker threads for the learner's matrix products (default 1; results do not depend on it).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress display; only the final summary.
    #[arg(long)]
    pub quiet: bool,
    /// Who answers the questions: `simulated` (the task file's landmark rule), `browser` (a
    /// person, or a script, through a page and JSON API on loopback; the address is printed),
    /// or `replay:FILE` (a run's recorded answers.jsonl).
    #[arg(long, default_value = "simulated")]
    pub teacher: String,
    /// With --teacher browser: where to serve (loopback only; port 0 = any free port).
    #[arg(long, default_value = "127.0.0.1:0")]
    pub listen: String,
}

/// `ilg resume`.
#[derive(clap::Args)]
pub struct ResumeArgs {
    /// The run directory.
    pub run: PathBuf,
    /// Rollouts of the final evaluation printed at the end.
    #[arg(long, default_value_t = 1000)]
    pub final_episodes: usize,
    /// Raise the run's global step budget and continue a run that had spent it (the
    /// interval the old budget cut short keeps its partial training; recorded in run.json).
    #[arg(long)]
    pub budget_steps: Option<u64>,
    /// Raise the run's learning intervals per edge (planner.intervals_limit) before an edge has
    /// reached the old limit, e.g. to the quick profile's scaled limit for a run started
    /// before it was scaled (recorded in run.json).
    #[arg(long)]
    pub intervals_limit: Option<u32>,
    /// Worker threads for the learner's matrix products (default 1; results do not depend on it).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress display; only the final summary.
    #[arg(long)]
    pub quiet: bool,
    /// With a run taught through --teacher browser: where to serve its page again (loopback
    /// only; port 0 = any free port). The teacher is the one the run was started with.
    #[arg(long, default_value = "127.0.0.1:0")]
    pub listen: String,
}

/// What every baseline command takes besides its own settings.
#[derive(clap::Args)]
pub struct BaselineRun {
    /// A built-in maze task name or a path to a task file.
    pub task: String,
    /// The seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Several seeds, e.g. 0-4: one run each as child processes, --jobs at a time, in
    /// --out/seedN.
    #[arg(long, conflicts_with = "seed")]
    pub seeds: Option<String>,
    /// Runs at a time with --seeds (one per core by default).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Override a setting, as section.key=value (docs/baselines.md names the keys).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
    /// The run directory (default runs/<task>-<baseline>-seed<N>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Rollouts of each evaluation during training (0: none) [default: 100; 0 for Diffusion
    /// Policy, whose rollouts plan every 4 steps and cost minutes per evaluation].
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Rollouts of the final evaluation.
    #[arg(long, default_value_t = 1000)]
    pub final_episodes: usize,
    /// Worker threads for the matrix products (default 1; results do not depend on it).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress display; only the final summary.
    #[arg(long)]
    pub quiet: bool,
}

impl BaselineRun {
    /// With --seeds: runs every seed as a child process into `out` (default runs/`name`).
    pub fn seeds(&self, name: &str) -> Option<Result<ExitCode>> {
        let seeds = self.seeds.as_ref()?;
        let base = self
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(name));
        Some(train_seeds(seeds, self.jobs, &base))
    }

    /// The run directory of a single seed.
    pub fn dir(&self, name: &str) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(format!("{name}-seed{}", self.seed)))
    }
}

#[derive(Subcommand)]
pub enum BaselineCommand {
    /// HRM: the ILG as a reward machine; one DDPG option per edge on the shaped reward
    /// (-distance to the target landmark's centre, +1000 on entering it), a DQN meta-controller
    /// over the current RM state's options; resumable with `ilg resume`. Settings: --set
    /// hrm.key=value.
    Hrm {
        #[command(flatten)]
        run: BaselineRun,
    },
    /// RCE end to end, the paper's baseline: the same RCE learner from the source straight to
    /// the final landmark, with --examples examples of it and an episode as long as the whole
    /// route, no teacher queries, no early stop: it spends the whole budget and its final
    /// policy is evaluated. Run as ILG-Learn on that one-edge ILG with `estimation = "none"`
    /// (resumable with `ilg resume`, plotted with `ilg plot`). Settings: --set
    /// planner.key=value / learner.key=value, as for `ilg train`.
    Rce {
        #[command(flatten)]
        run: BaselineRun,
        /// Examples of the final landmark (the paper: 100 and 1000).
        #[arg(long, default_value_t = 100)]
        examples: usize,
        /// The variant with a teacher: estimate the edge with success queries after every
        /// interval, keep the best-estimated policy and stop early once it passes the success
        /// threshold (run directory `…-rceN-estimated-seedS`).
        #[arg(long)]
        estimated: bool,
        /// `quick` (64 hidden units; the intervals stay the task file's, 100k for the paper's
        /// tasks) or `paper` (the task file's settings).
        #[arg(long, default_value = "quick")]
        profile: String,
    },
    /// Behaviour cloning (MLP, 2 x 512, Huber, Adam 1e-4) on demonstrations of the scripted
    /// noisy demonstrator along the ILG's route; early stopping on held-out demonstrations.
    /// Settings: --set bc.key=value.
    Bc {
        #[command(flatten)]
        run: BaselineRun,
        /// Training demonstrations (the paper's Table 1 uses 100; Table 4 1, 10, 100).
        #[arg(long, default_value_t = 100)]
        demos: usize,
    },
    /// Behaviour cloning with Diffusion Policy (Chi et al. 2023's 1-D U-Net, FiLM on the last
    /// 2 observations, 8-step plans of which 4 are executed) on demonstrations of the scripted
    /// demonstrator; keeps the EMA network with the lowest action-reconstruction error on
    /// held-out demonstrations; resumable with `ilg resume` (per epoch). Settings: --set
    /// diffusion.key=value (docs/baselines.md).
    Diffusion {
        #[command(flatten)]
        run: BaselineRun,
        /// Training demonstrations (the paper: 1000).
        #[arg(long)]
        demos: Option<usize>,
        /// `cpu` (down dims 32/64/128, DDIM with 10 steps, 10 epochs: under an hour for a maze
        /// on 2 cores without AVX-512) or `paper` (Table 5: 256/512/1024, DDPM with 100 steps,
        /// 100 epochs).
        #[arg(long, default_value = "cpu")]
        profile: String,
    },
}

#[derive(Subcommand)]
pub enum EnvCommand {
    /// Replay a trajectory file recorded from MuJoCo's PointMaze or from robosuite's Stack and
    /// report the deviations. PointMaze: exit 0 within 1e-12 per step (re-synced) and 1e-6
    /// open loop over the first 200 steps. Stack (needs a build with Stack support): exit 0
    /// within 1e-8 per step (qpos, qvel, obs55), 1e-6 open loop over the first 50 steps and no
    /// landmark disagreement.
    Replay {
        /// The recording (JSON, gzipped or not; schemas in crates/ilg/tests/data/*/README.md).
        fixture: PathBuf,
    },
}
