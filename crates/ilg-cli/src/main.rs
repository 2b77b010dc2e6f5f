//! The `ilg` command: parse arguments, resolve them, call the library. No algorithm lives here.
//! Exit codes: 0 ok, 1 a check failed, 2 an error (bad input, missing file).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ilg::env::maze::MazeTask;
use ilg::env::maze::render::render_svg;
use ilg::env::maze::replay::Recording;
use ilg::planner::{Planner, Script, ScriptRunner, TraceView};
use ilg::spec::{LoadError, Task};

/// Teach long-horizon tasks with Illustrated Landmark Graphs; learn them with ILG-Learn.
#[derive(Parser)]
#[command(name = "ilg", version, about)]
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
    /// Draw a maze task as SVG: walls, landmark disks, the ILG's edges, and trajectories.
    Render {
        /// A built-in maze task name or a path to a task file.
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
    },
    /// Environment tools.
    Env {
        #[command(subcommand)]
        command: EnvCommand,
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
        } => render(&task, &output, rollouts.as_deref(), demos),
    }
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

fn render(task: &str, output: &Path, rollouts: Option<&Path>, demos: u64) -> Result<ExitCode> {
    let t = Task::resolve(task)?;
    let mut mt = MazeTask::new(&t).map_err(anyhow::Error::msg)?;
    let mut paths: Vec<Vec<[f64; 2]>> = Vec::new();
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
    write_atomic(output, svg.as_bytes())?;
    println!("wrote {} ({} trajectories)", output.display(), paths.len());
    Ok(ExitCode::SUCCESS)
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a reader never sees a
/// half-written file.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn load_script(path: &Path, task: &Task) -> Result<Script> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read script {}", path.display()))?;
    Script::parse(path, &text, &task.ilg).map_err(|e| LoadError::Invalid(e).into())
}
