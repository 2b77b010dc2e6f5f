//! The `ilg` command: parse arguments, resolve them, call the library. No algorithm lives here.
//! Exit codes: 0 ok, 1 a check failed, 2 an error (bad input, missing file).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ilg::baseline::bc::BcConfig;
use ilg::baseline::hrm::HrmConfig;
use ilg::baseline::rce::{RCE_QUICK_PROFILE, end_to_end_task};
use ilg::baseline::{BcInfo, HrmInfo, run_bc, run_hrm};
use ilg::env::maze::recording::Recording;
use ilg::learn::bf16::kernel_report;
use ilg::planner::{Planner, Script, ScriptRunner, TraceView};
use ilg::report::render::render_svg;
use ilg::run::maze_task::MazeTask;
use ilg::run::{QUICK_PROFILE, Run, RunInfo, RunKind};
use ilg::spec::{LoadError, Task};
use indicatif::{ProgressBar, ProgressStyle};

/// `ilg --version`: the version, then which matrix-product kernels this machine runs.
fn long_version() -> &'static str {
    static TEXT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TEXT.get_or_init(|| format!("{}\n{}", env!("CARGO_PKG_VERSION"), kernel_report()))
}

/// Teach long-horizon tasks with Illustrated Landmark Graphs; learn them with ILG-Learn.
#[derive(Parser)]
#[command(name = "ilg", version, long_version = long_version(), about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
    Train {
        /// A built-in task name (e.g. diagonal-maze-3x3) or a path to a task file.
        task: String,
        /// The run's seed (weights, resets, illustrations, exploration).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Several seeds, e.g. 0-4 or 0,2,5: one run each, as child processes, --jobs at a
        /// time (one per core by default), in --out/seedN.
        #[arg(long, conflicts_with = "seed")]
        seeds: Option<String>,
        /// Runs at a time with --seeds.
        #[arg(long)]
        jobs: Option<usize>,
        /// Override a parameter: section.key=value, e.g. planner.interval_length=20000.
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        overrides: Vec<String>,
        /// The run directory (default runs/<task>-seed<N>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Rollouts of the whole-task evaluation after each interval.
        #[arg(long, default_value_t = 100)]
        eval_episodes: usize,
        /// Rollouts of the final evaluation printed at the end.
        #[arg(long, default_value_t = 1000)]
        final_episodes: usize,
        /// A named set of overrides applied before --set: `quick` (64 hidden units, 20k-step
        /// intervals; minutes per maze run) or `paper` (the task file as written: for the
        /// built-in tasks, the paper's Table 3).
        #[arg(long, default_value = "quick")]
        profile: String,
        /// Worker threads for the learner's matrix products (default 1; results do not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress display; only the final summary.
        #[arg(long)]
        quiet: bool,
    },
    /// Train a baseline of the paper's comparison on a task (`docs/baselines.md`).
    Baseline {
        #[command(subcommand)]
        command: BaselineCommand,
    },
    /// Continue a killed or stopped run from its last checkpoint.
    Resume {
        /// The run directory.
        run: PathBuf,
        /// Rollouts of the final evaluation printed at the end.
        #[arg(long, default_value_t = 1000)]
        final_episodes: usize,
        /// Raise the run's global step budget and continue a run that had spent it (the
        /// interval the old budget cut short keeps its partial training; recorded in run.json).
        #[arg(long)]
        budget_steps: Option<u64>,
        /// Worker threads for the learner's matrix products (default 1; results do not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress display; only the final summary.
        #[arg(long)]
        quiet: bool,
    },
    /// Evaluate a run's final path policy: any-time whole-task success and per-landmark reach.
    Eval {
        /// The run directory.
        run: PathBuf,
        /// Rollouts.
        #[arg(long, default_value_t = 1000)]
        episodes: usize,
    },
    /// Draw a maze task as SVG: walls, landmark disks, the ILG's edges, and trajectories.
    Render {
        /// A built-in maze task name, a path to a task file, or a run directory (then its
        /// final policy's rollouts are drawn too).
        task: String,
        /// Where to write the SVG.
        #[arg(short, long)]
        output: PathBuf,
        /// Trajectories to draw: JSON, a list of rollouts, each a list of observations whose
        /// first two components are (x, y).
        #[arg(long)]
        rollouts: Option<PathBuf>,
        /// Also draw this many rollouts of the scripted noisy demonstrator.
        #[arg(long, default_value_t = 0)]
        demos: u64,
        /// For a run directory: this many rollouts of its final path policy.
        #[arg(long, default_value_t = 5)]
        policy_rollouts: u64,
    },
    /// Learning curves of runs as SVG: whole-task success against env steps; runs of one
    /// configuration (same task and overrides, any seed) as a mean line with a min–max band.
    Plot {
        /// Run directories.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Where to write the SVG.
        #[arg(short, long, default_value = "curves.svg")]
        output: PathBuf,
    },
    /// A Markdown table of runs (ILG-Learn, RCE end to end, BC): one row per run, then one per
    /// configuration (task, method, settings) with the mean, min and max success.
    Table {
        /// Run directories.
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
    /// Environment tools.
    Env {
        #[command(subcommand)]
        command: EnvCommand,
    },
}

/// What every baseline command takes besides its own settings.
#[derive(clap::Args)]
struct BaselineRun {
    /// A built-in maze task name or a path to a task file.
    task: String,
    /// The seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Several seeds, e.g. 0-4: one run each as child processes, --jobs at a time, in
    /// --out/seedN.
    #[arg(long, conflicts_with = "seed")]
    seeds: Option<String>,
    /// Runs at a time with --seeds (one per core by default).
    #[arg(long)]
    jobs: Option<usize>,
    /// Override a setting, as section.key=value (docs/baselines.md names the keys).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    overrides: Vec<String>,
    /// The run directory (default runs/<task>-<baseline>-seed<N>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Rollouts of each evaluation during training (0: none, for BC).
    #[arg(long, default_value_t = 100)]
    eval_episodes: usize,
    /// Rollouts of the final evaluation.
    #[arg(long, default_value_t = 1000)]
    final_episodes: usize,
    /// Worker threads for the matrix products (default 1; results do not depend on it).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress display; only the final summary.
    #[arg(long)]
    quiet: bool,
}

impl BaselineRun {
    /// With --seeds: runs every seed as a child process into `out` (default runs/`name`).
    fn seeds(&self, name: &str) -> Option<Result<ExitCode>> {
        let seeds = self.seeds.as_ref()?;
        let base = self
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(name));
        Some(train_seeds(seeds, self.jobs, &base))
    }

    /// The run directory of a single seed.
    fn dir(&self, name: &str) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(format!("{name}-seed{}", self.seed)))
    }
}

#[derive(Subcommand)]
enum BaselineCommand {
    /// HRM: the ILG as a reward machine; one DDPG option per edge on the shaped reward
    /// (-distance to the target landmark's centre, +1000 on entering it), a DQN meta-controller
    /// over the current RM state's options; resumable with `ilg resume`. Settings: --set
    /// hrm.key=value.
    Hrm {
        #[command(flatten)]
        run: BaselineRun,
    },
    /// RCE end to end: the same RCE learner from the source straight to the final landmark,
    /// with --examples examples of it and an episode as long as the whole route; run as
    /// ILG-Learn on that one-edge ILG (resumable with `ilg resume`, plotted with `ilg plot`).
    /// Settings: --set planner.key=value / learner.key=value, as for `ilg train`.
    Rce {
        #[command(flatten)]
        run: BaselineRun,
        /// Examples of the final landmark (the paper: 100 and 1000).
        #[arg(long, default_value_t = 100)]
        examples: usize,
        /// `quick` (64 hidden units; the paper's 100k-step intervals are kept, as one
        /// estimate costs 30 whole-route episodes) or `paper` (the task file's settings).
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
}

#[derive(Subcommand)]
enum EnvCommand {
    /// Replay a trajectory file recorded from MuJoCo's PointMaze and report the deviations:
    /// exit 0 within 1e-12 per step (re-synced) and 1e-6 open loop over the first 200 steps.
    Replay {
        /// The recording (JSON; schema in crates/ilg/tests/data/pointmaze/README.md).
        fixture: PathBuf,
    },
}

/// Per-step (re-synced) tolerance of `ilg env replay`.
const REPLAY_PER_STEP_TOL: f64 = 1e-12;
/// Open-loop tolerance of `ilg env replay`, over the first [`REPLAY_OPEN_LOOP_STEPS`] steps.
const REPLAY_OPEN_LOOP_TOL: f64 = 1e-6;
/// Open-loop steps compared by `ilg env replay`.
const REPLAY_OPEN_LOOP_STEPS: usize = 200;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            // A task file's diagnostics already name file, line and field: print them as is.
            if let Some(LoadError::Invalid(errors)) = e.downcast_ref::<LoadError>() {
                eprintln!("{errors}");
            } else {
                eprintln!("error: {e:#}");
            }
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Check { task } => {
            let t = Task::resolve(&task)?;
            for w in &t.warnings {
                eprintln!("warning: {w}");
            }
            print!("ok: {}", t.summary());
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan {
            task,
            simulate,
            json,
        } => {
            let t = Task::resolve(&task)?;
            let script = load_script(&simulate, &t)?;
            let mut runner = ScriptRunner::new(&t.ilg, script);
            let mut planner = Planner::new(&t.ilg, &t.planner);
            let view = TraceView { ilg: &t.ilg };
            while let Some(rec) = planner.step(&t.ilg, &t.planner, &mut runner)? {
                if json {
                    println!("{}", serde_json::to_string(rec)?);
                } else {
                    print!("{}", view.record(rec));
                }
            }
            let outcome = planner.outcome(&t.ilg);
            if json {
                println!("{}", serde_json::to_string(&outcome)?);
            } else {
                print!("{}", view.outcome(&outcome, t.planner.success_threshold));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Env {
            command: EnvCommand::Replay { fixture },
        } => replay(&fixture),
        Command::Render {
            task,
            output,
            rollouts,
            demos,
            policy_rollouts,
        } => render(&task, &output, rollouts.as_deref(), demos, policy_rollouts),
        Command::Plot { runs, output } => plot(&runs, &output),
        Command::Table { runs } => {
            let rows = runs
                .iter()
                .map(|d| {
                    ilg::report::table::summarise(d)
                        .with_context(|| format!("reading run {}", d.display()))
                })
                .collect::<Result<Vec<_>>>()?;
            print!("{}", ilg::report::table::markdown(&rows));
            Ok(ExitCode::SUCCESS)
        }
        Command::Graph { run, output } => {
            let r = Run::open(&run)?;
            let title = format!(
                "{} seed {}: the ILG after {} intervals",
                r.task.name,
                r.info.seed,
                r.planner.trace.len()
            );
            let svg = ilg::report::plot::graph_svg(&r.task.ilg, &r.planner, &title)
                .map_err(anyhow::Error::msg)?;
            let out = output.unwrap_or_else(|| run.join("graph.svg"));
            ilg::run::write_atomic(&out, svg.as_bytes())?;
            println!("wrote {}", out.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Train {
            task,
            seeds: Some(seeds),
            jobs,
            out,
            ..
        } => {
            let base = out.unwrap_or_else(|| {
                PathBuf::from("runs").join(task.trim_end_matches(".toml").replace(['/', '\\'], "_"))
            });
            train_seeds(&seeds, jobs, &base)
        }
        Command::Train {
            task,
            seed,
            seeds: None,
            jobs: _,
            overrides,
            out,
            eval_episodes,
            final_episodes,
            profile,
            threads,
            quiet,
        } => {
            set_threads(threads)?;
            let (path, text) = Task::resolve_text(&task)?;
            let job = TrainJob {
                seed,
                overrides,
                profile: profile_sets(&profile, QUICK_PROFILE)?,
                out,
                eval_episodes,
                final_episodes,
                quiet,
            };
            train_one(&path, &text, job)
        }
        Command::Resume {
            run,
            final_episodes,
            budget_steps,
            threads,
            quiet,
        } => {
            set_threads(threads)?;
            if is_hrm_run(&run) {
                return baseline_hrm(&run, None, final_episodes, quiet);
            }
            let mut r = Run::open(&run)?;
            if let Some(b) = budget_steps {
                r.extend_budget(b)?;
                eprintln!("{}: budget now {b} env steps", run.display());
            } else if r.planner.stop.is_some() {
                eprintln!(
                    "{}: the run had already finished; writing its result again",
                    run.display()
                );
            }
            drive(r, quiet, final_episodes)
        }
        Command::Eval { run, episodes } => eval(&run, episodes),
        Command::Baseline {
            command: BaselineCommand::Hrm { run },
        } => {
            let (path, text) = Task::resolve_text(&run.task)?;
            let t = Task::parse(&path, &text).map_err(LoadError::Invalid)?;
            let mut cfg = HrmConfig::default();
            for o in &run.overrides {
                ilg::spec::overrides::apply(&mut cfg, "hrm", o)?;
            }
            let name = format!("{}-hrm", t.name.to_lowercase());
            if let Some(done) = run.seeds(&name) {
                return done;
            }
            set_threads(run.threads)?;
            let info = HrmInfo {
                version: env!("CARGO_PKG_VERSION").to_string(),
                command: std::env::args().collect(),
                seed: run.seed,
                task: t.name.clone(),
                eval_episodes: run.eval_episodes,
                hrm: cfg,
            };
            let start = Some((&t, text.as_str(), &info));
            baseline_hrm(&run.dir(&name), start, run.final_episodes, run.quiet)
        }
        Command::Baseline {
            command:
                BaselineCommand::Rce {
                    run,
                    examples,
                    profile,
                },
        } => {
            let (path, text) = Task::resolve_text(&run.task)?;
            let t = Task::parse(&path, &text).map_err(LoadError::Invalid)?;
            let derived = end_to_end_task(&t, &text, examples).map_err(anyhow::Error::msg)?;
            let name = format!("{}-rce{examples}", t.name.to_lowercase());
            if let Some(done) = run.seeds(&name) {
                return done;
            }
            set_threads(run.threads)?;
            let job = TrainJob {
                seed: run.seed,
                profile: profile_sets(&profile, RCE_QUICK_PROFILE)?,
                out: Some(run.dir(&name)),
                overrides: run.overrides,
                eval_episodes: run.eval_episodes,
                final_episodes: run.final_episodes,
                quiet: run.quiet,
            };
            let derived_path = PathBuf::from(format!("<{} as RCE end to end>", path.display()));
            train_one(&derived_path, &derived, job)
        }
        Command::Baseline {
            command: BaselineCommand::Bc { run, demos },
        } => {
            let (path, text) = Task::resolve_text(&run.task)?;
            let t = Task::parse(&path, &text).map_err(LoadError::Invalid)?;
            let mut cfg = BcConfig {
                demos,
                ..BcConfig::default()
            };
            for o in &run.overrides {
                cfg.apply_override(o)?;
            }
            let name = format!("{}-bc{}", t.name.to_lowercase(), cfg.demos);
            if let Some(done) = run.seeds(&name) {
                return done;
            }
            set_threads(run.threads)?;
            let info = BcInfo {
                version: env!("CARGO_PKG_VERSION").to_string(),
                command: std::env::args().collect(),
                seed: run.seed,
                task: t.name.clone(),
                eval_episodes: run.eval_episodes,
                bc: cfg,
            };
            baseline_bc(
                &t,
                &text,
                &info,
                &run.dir(&name),
                run.final_episodes,
                run.quiet,
            )
        }
    }
}

/// Runs to the end with a progress display, then prints the summary.
/// `ilg train --seeds`: one child process per seed (the same command line with --seed N and
/// --out DIR/seedN), `jobs` at a time; prints each run's summary as it finishes.
fn train_seeds(seeds: &str, jobs: Option<usize>, base: &Path) -> Result<ExitCode> {
    let list = parse_seeds(seeds)?;
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    // The child gets this command line minus --seeds/--jobs/--out, plus its own.
    let mut args: Vec<String> = Vec::new();
    let mut it = std::env::args().skip(1).peekable();
    while let Some(a) = it.next() {
        let takes_value = ["--seeds", "--jobs", "--out"].contains(&a.as_str());
        if takes_value {
            it.next();
        } else if !(a.starts_with("--seeds=")
            || a.starts_with("--jobs=")
            || a.starts_with("--out="))
        {
            args.push(a);
        }
    }
    let exe = std::env::current_exe().context("finding the ilg executable")?;
    let mut pending = list.into_iter();
    let mut running: Vec<(u64, std::process::Child)> = Vec::new();
    let mut failed = 0;
    loop {
        while running.len() < jobs {
            let Some(seed) = pending.next() else { break };
            let dir = base.join(format!("seed{seed}"));
            let child = std::process::Command::new(&exe)
                .args(&args)
                .args(["--seed", &seed.to_string(), "--quiet", "--out"])
                .arg(&dir)
                .stdout(std::process::Stdio::piped())
                .spawn()
                .with_context(|| format!("starting the run of seed {seed}"))?;
            eprintln!("seed {seed}: started in {}", dir.display());
            running.push((seed, child));
        }
        if running.is_empty() {
            break;
        }
        // Collect whichever run finishes first (a quiet run prints two lines, so its pipe
        // never fills while it waits here).
        let done = loop {
            let mut found = None;
            for (k, (_, child)) in running.iter_mut().enumerate() {
                if child.try_wait().context("polling a run")?.is_some() {
                    found = Some(k);
                    break;
                }
            }
            match found {
                Some(k) => break k,
                None => std::thread::sleep(std::time::Duration::from_millis(200)),
            }
        };
        let (seed, child) = running.remove(done);
        let out = child
            .wait_with_output()
            .with_context(|| format!("waiting for seed {seed}"))?;
        print!("{}", String::from_utf8_lossy(&out.stdout));
        if !out.status.success() {
            eprintln!("seed {seed}: failed ({})", out.status);
            failed += 1;
        }
    }
    println!(
        "runs in {}: tabulate them with `ilg table {}/seed*`",
        base.display(),
        base.display()
    );
    Ok(if failed > 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// "0-4" or "0,2,5".
fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let bad = || anyhow::anyhow!("--seeds {s}: expected a range like 0-4 or a list like 0,2,5");
    if let Some((a, b)) = s.split_once('-') {
        let (a, b): (u64, u64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        anyhow::ensure!(a <= b, bad());
        return Ok((a..=b).collect());
    }
    s.split(',')
        .map(|x| x.trim().parse().map_err(|_| bad()))
        .collect()
}

/// Sizes the learner's thread pool. Default 1: on this project's 2-vCPU machine two threads
/// measured slower (114 vs 125 RCE updates/s, docs/learners.md); run a second seed instead.
/// The overrides of `--profile NAME`, with `quick` meaning `quick`.
fn profile_sets(name: &str, quick: &'static [&'static str]) -> Result<&'static [&'static str]> {
    match name {
        "paper" => Ok(&[]),
        "quick" => Ok(quick),
        other => anyhow::bail!("unknown --profile {other}: use quick or paper"),
    }
}

/// What one `ilg train` run (or `ilg baseline rce` run) was asked.
struct TrainJob {
    seed: u64,
    overrides: Vec<String>,
    /// The profile's overrides (applied before `overrides`).
    profile: &'static [&'static str],
    out: Option<PathBuf>,
    eval_episodes: usize,
    final_episodes: usize,
    quiet: bool,
}

/// Trains ILG-Learn on the task file `text` (read from `path`) and prints the summary.
fn train_one(path: &Path, text: &str, job: TrainJob) -> Result<ExitCode> {
    let TrainJob {
        seed,
        overrides,
        profile,
        out,
        eval_episodes,
        final_episodes,
        quiet,
    } = job;
    let mut t = Task::parse(path, text).map_err(LoadError::Invalid)?;
    let mut all: Vec<String> = profile.iter().map(|s| s.to_string()).collect();
    if !quiet {
        if all.is_empty() {
            eprintln!("profile paper: the task file's settings as written");
        } else {
            eprintln!(
                "profile quick: {} (over the task file's settings; --profile paper uses them as \
                 written)",
                all.join(" ")
            );
        }
    }
    all.extend(overrides);
    let overrides = all;
    for o in &overrides {
        t.apply_override(o)?;
    }
    if !quiet {
        eprintln!(
            "learner.precision = {}; {}",
            t.learner.precision.name(),
            kernel_report()
        );
    }
    let dir = out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("{}-seed{seed}", t.name.to_lowercase()))
    });
    let info = RunInfo {
        version: env!("CARGO_PKG_VERSION").to_string(),
        command: std::env::args().collect(),
        seed,
        task: t.name.clone(),
        overrides,
        eval_episodes,
        planner: t.planner.clone(),
        learner: t.learner.clone(),
        kernels: kernel_report(),
    };
    let run = Run::create(t, text, info, &dir)?;
    drive(run, quiet, final_episodes)
}

/// True if `dir` holds an HRM run.
fn is_hrm_run(dir: &Path) -> bool {
    RunKind::read(dir).is_ok_and(|(kind, _)| kind == RunKind::Hrm)
}

/// `ilg baseline hrm` and `ilg resume` of an HRM run: a bar over env steps, then the summary.
fn baseline_hrm(
    dir: &Path,
    start: Option<(&Task, &str, &HrmInfo)>,
    final_episodes: usize,
    quiet: bool,
) -> Result<ExitCode> {
    let budget = match start {
        Some((_, _, info)) => info.hrm.budget_steps,
        None => {
            let text = std::fs::read_to_string(dir.join("run.json"))?;
            serde_json::from_str::<HrmInfo>(&text)?.hrm.budget_steps
        }
    };
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(budget)
    };
    bar.set_style(
        ProgressStyle::with_template("HRM [{bar:30}] {pos}/{len} env steps, ETA {eta} | {msg}")
            .expect("invariant: valid template")
            .progress_chars("=> "),
    );
    let b = bar.clone();
    let mut progress = move |row: &ilg::baseline::HrmRow| {
        b.set_position(row.env_steps);
        b.set_message(format!("whole-task success {:.2}", row.success_rate));
        true
    };
    let r = run_hrm(dir, start, final_episodes, &mut progress)?
        .expect("invariant: the progress callback never stops the run");
    bar.finish_and_clear();
    println!(
        "{} HRM seed {}: whole-task success {:.3} over {} rollouts (horizon {}) of the hierarchy \
         evaluated best (at {} env steps) in {} env steps; {:.0} s; run directory {}",
        r.task,
        r.seed,
        r.success_rate,
        r.episodes,
        r.horizon,
        r.best_step,
        r.env_steps,
        r.wall_s,
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `ilg baseline bc`: trains with a spinner naming the step and losses, prints the summary.
fn baseline_bc(
    t: &Task,
    text: &str,
    info: &BcInfo,
    dir: &Path,
    final_episodes: usize,
    quiet: bool,
) -> Result<ExitCode> {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(info.bc.max_steps as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "BC [{bar:30}] {pos}/{len} gradient steps (stops early), {elapsed} | {msg}",
        )
        .expect("invariant: valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("{} demonstrations of {}", info.bc.demos, info.task));
    let b = bar.clone();
    let mut progress = move |row: &ilg::baseline::BcRow, best: bool| {
        b.set_position(row.step as u64);
        let success = row
            .success_rate
            .map_or(String::new(), |s| format!("  whole-task success {s:.2}"));
        b.set_message(format!(
            "train loss {:.5}  val loss {:.5}{}{success}",
            row.train_loss,
            row.val_loss,
            if best { " (best)" } else { "" }
        ));
    };
    let r = run_bc(t, text, info, dir, final_episodes, &mut progress)?;
    bar.finish_and_clear();
    println!(
        "{} BC seed {}: whole-task success {:.3} over {} rollouts (horizon {}); {} demonstrations \
         ({} pairs, {} validation pairs), kept the network of step {} of {} (validation loss \
         {:.5}); {:.0} s; run directory {}",
        r.task,
        r.seed,
        r.eval.success_rate,
        r.eval.episodes,
        r.eval.horizon,
        r.demos,
        r.train_pairs,
        r.val_pairs,
        r.best_step,
        r.steps,
        r.best_val_loss,
        r.wall_s,
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn set_threads(threads: Option<usize>) -> Result<()> {
    let n = threads.unwrap_or(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(n.max(1))
        .build_global()
        .context("starting the thread pool")
}

fn drive(mut run: Run, quiet: bool, final_episodes: usize) -> Result<ExitCode> {
    let cfg = run.task.planner.clone();
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(cfg.interval_length)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} edge steps, ETA {eta} | {msg}",
        )
        .expect("invariant: valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("interval {}", run.planner.trace.len() + 1));
    let b = bar.clone();
    let (interval_length, budget_steps) = (cfg.interval_length, cfg.budget_steps);
    let labels: Vec<String> = (0..run.task.ilg.edges.len())
        .map(|e| run.task.ilg.edge_label(e))
        .collect();
    run.on_progress(Box::new(move |edge, left, budget| {
        b.set_position(interval_length - left);
        b.set_message(format!(
            "{} | env steps {}/{budget_steps}",
            labels[edge],
            budget.used.total()
        ));
    }));
    let summary = run.run_with(final_episodes, |row| {
        let line = format!(
            "interval {:>3}  {}  estimate {}  whole-task success {:.2}  env steps {}  queries {}",
            row.interval,
            row.edge,
            row.estimate.map_or("-".into(), |p| format!("{p:.3}")),
            row.success_rate,
            row.env_steps,
            row.queries
        );
        if !quiet {
            bar.suspend(|| println!("{line}"));
        }
        bar.set_prefix(format!("interval {}", row.interval + 1));
        bar.set_position(0);
    })?;
    bar.finish_and_clear();
    let path = summary
        .path
        .as_ref()
        .map_or("none".to_string(), |p| p.join(" -> "));
    let success = summary.eval.as_ref().map_or(0.0, |e| e.success_rate);
    let n = summary.eval.as_ref().map_or(0, |e| e.episodes);
    println!(
        "{} seed {}: whole-task success {success:.3} ({n} rollouts); path {path}; {} intervals, {} env steps, {} teacher queries, {:.0} s",
        summary.task,
        summary.seed,
        summary.outcome.intervals,
        summary.outcome.steps.total(),
        summary.teacher.queries,
        summary.wall_s
    );
    println!(
        "run directory: {} (ilg eval {} for 1000 rollouts)",
        run.dir.display(),
        run.dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn eval(dir: &Path, episodes: usize) -> Result<ExitCode> {
    let run = Run::open(dir)?;
    let Some(result) = run.evaluate(episodes) else {
        println!(
            "{}: no final landmark has been reached yet: success 0",
            dir.display()
        );
        return Ok(ExitCode::SUCCESS);
    };
    let g = &run.task.ilg;
    println!(
        "{}: whole-task any-time success {:.3} over {} rollouts of {} steps",
        dir.display(),
        result.success_rate,
        result.episodes,
        result.horizon
    );
    for (v, r) in &result.reach {
        println!("  reach {:>10} {r:.3}", g.name(*v));
    }
    let json = serde_json::to_vec_pretty(&result)?;
    ilg::run::write_atomic(&dir.join("eval.json"), &json)?;
    Ok(ExitCode::SUCCESS)
}

fn replay(fixture: &Path) -> Result<ExitCode> {
    let rec = Recording::load(fixture).map_err(anyhow::Error::msg)?;
    println!(
        "{} ({}), {} episodes",
        fixture.display(),
        rec.source,
        rec.episodes.len()
    );
    let mut ok = true;
    for (k, d) in rec.replay(REPLAY_OPEN_LOOP_STEPS).iter().enumerate() {
        let pass = d.per_step <= REPLAY_PER_STEP_TOL && d.open_loop <= REPLAY_OPEN_LOOP_TOL;
        ok &= pass;
        println!(
            "episode {k}: {} steps  per-step (re-synced) max {:.3e}  open-loop max over {} steps {:.3e}  {}",
            d.steps,
            d.per_step,
            d.open_loop_steps,
            d.open_loop,
            if pass { "ok" } else { "FAIL" }
        );
    }
    println!(
        "{}: tolerances {REPLAY_PER_STEP_TOL:e} per step, {REPLAY_OPEN_LOOP_TOL:e} open loop",
        if ok { "ok" } else { "FAIL" }
    );
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn plot(runs: &[PathBuf], output: &Path) -> Result<ExitCode> {
    let mut groups: Vec<ilg::report::plot::CurveGroup> = Vec::new();
    let mut tasks = Vec::new();
    for dir in runs {
        let (task, label, curve) = if is_hrm_run(dir) {
            let c = ilg::baseline::hrm_curve(dir)
                .with_context(|| format!("reading run {}", dir.display()))?;
            (c.task, c.label, c.curve)
        } else {
            let r = Run::open(dir).with_context(|| format!("reading run {}", dir.display()))?;
            let label = if r.info.overrides.is_empty() {
                format!("{} (the task file's settings)", r.task.name)
            } else {
                format!("{} {}", r.task.name, r.info.overrides.join(" "))
            };
            let curve = r
                .metrics
                .iter()
                .map(|m| (m.env_steps, m.success_rate))
                .collect();
            (r.task.name.clone(), label, curve)
        };
        if !tasks.contains(&task) {
            tasks.push(task);
        }
        match groups.iter_mut().find(|g| g.label == label) {
            Some(g) => g.runs.push(curve),
            None => groups.push(ilg::report::plot::CurveGroup {
                label,
                runs: vec![curve],
            }),
        }
    }
    let title = format!("Whole-task success: {}", tasks.join(", "));
    let svg = ilg::report::plot::curves_svg(&groups, &title).map_err(anyhow::Error::msg)?;
    ilg::run::write_atomic(output, svg.as_bytes())?;
    println!(
        "wrote {} ({} runs in {} groups)",
        output.display(),
        runs.len(),
        groups.len()
    );
    Ok(ExitCode::SUCCESS)
}

fn render(
    task: &str,
    output: &Path,
    rollouts: Option<&Path>,
    demos: u64,
    policy_rollouts: u64,
) -> Result<ExitCode> {
    let is_run = Path::new(task).join("run.json").exists();
    let bc = if is_run {
        ilg::baseline::bc_run_rollouts(Path::new(task), policy_rollouts)?
    } else {
        None
    };
    let mut paths: Vec<Vec<[f64; 2]>> = Vec::new();
    let t = match bc {
        Some((t, p)) => {
            paths.extend(p);
            t
        }
        None if is_run => {
            let r = Run::open(Path::new(task))?;
            paths.extend(r.policy_rollouts(policy_rollouts));
            r.task
        }
        None => Task::resolve(task)?,
    };
    if !matches!(t.env, Some(ilg::env::config::EnvSpec::PointMaze(_))) {
        anyhow::bail!(
            "ilg render draws point-maze tasks; \"{}\" is not one (ilg plot and ilg graph draw any run)",
            t.name
        );
    }
    let mut mt = MazeTask::new(&t).map_err(anyhow::Error::msg)?;
    if let Some(file) = rollouts {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("cannot read rollouts {}", file.display()))?;
        let raw: Vec<Vec<Vec<f64>>> = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: expected a list of rollouts, each a list of observations",
                file.display()
            )
        })?;
        for (k, r) in raw.iter().enumerate() {
            let mut path = Vec::with_capacity(r.len());
            for (t, o) in r.iter().enumerate() {
                anyhow::ensure!(
                    o.len() >= 2,
                    "{}: rollout {k}, step {t} has {} components, need (x, y)",
                    file.display(),
                    o.len()
                );
                path.push([o[0], o[1]]);
            }
            paths.push(path);
        }
    }
    let demo = mt.demonstrator();
    for seed in 0..demos {
        let d = demo.run(&mut mt.env, seed, mt.horizon);
        paths.push(d.obs.iter().map(|o| [o[0], o[1]]).collect());
    }
    let svg = render_svg(&t, &mt, &paths).map_err(anyhow::Error::msg)?;
    ilg::run::write_atomic(output, svg.as_bytes())?;
    println!("wrote {} ({} trajectories)", output.display(), paths.len());
    Ok(ExitCode::SUCCESS)
}

fn load_script(path: &Path, task: &Task) -> Result<Script> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read script {}", path.display()))?;
    Script::parse(path, &text, &task.ilg).map_err(|e| LoadError::Invalid(e).into())
}
