//! The `ilg` command: parse arguments, resolve them, call the library. No algorithm lives here.
//! Exit codes: 0 ok, 1 a check failed, 2 an error (bad input, missing file).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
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
}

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
    }
}

fn load_script(path: &Path, task: &Task) -> Result<Script> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read script {}", path.display()))?;
    Script::parse(path, &text, &task.ilg).map_err(|e| LoadError::Invalid(e).into())
}
