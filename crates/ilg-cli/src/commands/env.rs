//! `ilg env replay`: a recorded MuJoCo PointMaze trajectory file against this simulator.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;
use ilg::env::maze::recording::Recording;

/// Per-step (re-synced) tolerance of `ilg env replay`.
const REPLAY_PER_STEP_TOL: f64 = 1e-12;

/// Open-loop tolerance of `ilg env replay`, over the first [`REPLAY_OPEN_LOOP_STEPS`] steps.
const REPLAY_OPEN_LOOP_TOL: f64 = 1e-6;

/// Open-loop steps compared by `ilg env replay`.
const REPLAY_OPEN_LOOP_STEPS: usize = 200;

pub(crate) fn replay(fixture: &Path) -> Result<ExitCode> {
    let rec = Recording::load(fixture)?;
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
