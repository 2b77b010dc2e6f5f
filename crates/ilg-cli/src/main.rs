//! The `ilg` command: parse the arguments (`args.rs`), dispatch to `commands/`, map the outcome
//! to an exit code (0 ok, 1 a check failed, 2 error).

mod args;
mod commands;

use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;
use ilg::run::RunError;
use ilg::spec::LoadError;

use args::{Cli, Command, EnvCommand};
use commands::{baseline, env, inspect, sweep, train};

fn main() -> ExitCode {
    let cli = Cli::parse();
    ilg::env::quiet_env_faults();
    // An env that died mid-run (the Gymnasium bridge's Python killed or stuck) unwinds to here:
    // an error that says how to go on, not a crash.
    let outcome = ilg::env::catch_env_fault(|| run(cli)).unwrap_or_else(|fault| {
        Err(match ilg::run::dir::last_locked() {
            Some(dir) => anyhow::anyhow!(
                "{fault}\nthe run directory {0} keeps everything up to its last checkpoint: \
                 continue it with `ilg resume {0}`",
                dir.display()
            ),
            None => anyhow::anyhow!("{fault}"),
        })
    });
    match outcome {
        Ok(code) => code,
        Err(e) => {
            // A task file's diagnostics already name file, line and field: print them as is.
            if let Some(LoadError::Invalid(errors)) = e.downcast_ref::<LoadError>() {
                eprintln!("{errors}");
            } else if let Some(RunError::Spec(errors)) = e.downcast_ref::<RunError>() {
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
        Command::Check { task } => inspect::check(&task),
        Command::Plan {
            task,
            simulate,
            json,
        } => inspect::plan(&task, &simulate, json),
        Command::Env {
            command: EnvCommand::Replay { fixture },
        } => env::replay(&fixture),
        Command::Render {
            task,
            output,
            rollouts,
            demos,
            policy_rollouts,
            edge,
        } => inspect::render(
            &task,
            &output,
            rollouts.as_deref(),
            demos,
            policy_rollouts,
            edge.as_deref(),
        ),
        Command::Plot {
            runs,
            output,
            title,
            metric,
        } => inspect::plot(&runs, &output, title.as_deref(), metric.as_deref()),
        Command::Table { runs } => inspect::table(&runs),
        Command::Graph { run, output } => inspect::graph(&run, output),
        Command::Trace { run, brief } => inspect::trace(&run, brief),
        Command::Train(a) => train::train(a),
        Command::Resume(a) => train::resume(a),
        Command::Eval { run, episodes } => inspect::eval(&run, episodes),
        Command::Baseline { command } => baseline::baseline(command),
        Command::Sweep {
            spec,
            out,
            backend,
            address,
            jobs,
        } => sweep::sweep(&spec, &out, backend, address.as_deref(), jobs),
        Command::SweepOne { dir, index } => sweep::sweep_one(&dir, index),
    }
}
