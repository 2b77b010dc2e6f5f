//! `ilg env replay`: a recorded MuJoCo PointMaze or robosuite Stack trajectory file against
//! this simulator.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use ilg::env::maze::recording::Recording;

/// Per-step (re-synced) tolerance of `ilg env replay`.
const REPLAY_PER_STEP_TOL: f64 = 1e-12;

/// Open-loop tolerance of `ilg env replay`, over the first [`REPLAY_OPEN_LOOP_STEPS`] steps.
const REPLAY_OPEN_LOOP_TOL: f64 = 1e-6;

/// Open-loop steps compared by `ilg env replay`.
const REPLAY_OPEN_LOOP_STEPS: usize = 200;

/// Per-step deviations up to this much are MuJoCo's solver stopping at its tolerance at a
/// resting contact (measured on random maps, `python/record_point_maze.py`): said, still a FAIL.
const SOLVER_ACCURACY: f64 = 1e-9;

/// Is `fixture` a Stack recording (it names its physics substeps)?
fn is_stack(fixture: &Path) -> Result<bool> {
    let bytes = ilg::env::read_maybe_gzip(fixture)
        .with_context(|| format!("cannot read {}", fixture.display()))?;
    let v: serde_json::Value = serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not JSON", fixture.display()))?;
    Ok(v.get("substeps").is_some())
}

pub(crate) fn replay(fixture: &Path) -> Result<ExitCode> {
    if is_stack(fixture)? {
        return stack_replay(fixture);
    }
    let rec = Recording::load(fixture)?;
    println!(
        "{} ({}), {} episodes",
        fixture.display(),
        rec.source,
        rec.episodes.len()
    );
    let mut ok = true;
    let mut near = Vec::new();
    for (k, d) in rec.replay(REPLAY_OPEN_LOOP_STEPS).iter().enumerate() {
        let pass = d.per_step <= REPLAY_PER_STEP_TOL && d.open_loop <= REPLAY_OPEN_LOOP_TOL;
        ok &= pass;
        if !pass && d.per_step <= SOLVER_ACCURACY && d.open_loop <= REPLAY_OPEN_LOOP_TOL {
            near.push(k);
        }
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
    if !near.is_empty() {
        println!(
            "note: episodes {near:?} deviate by at most {SOLVER_ACCURACY:e} per step, the accuracy of \
             MuJoCo's own contact solve: at a ball resting on a wall its Newton solver stops at \
             its tolerance (1e-8) with a residual normal velocity of ~1e-10 m/s, where this \
             simulator solves the contact exactly (docs/results.md, \"Random maps\")"
        );
    }
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[cfg(not(feature = "stack"))]
fn stack_replay(fixture: &Path) -> Result<ExitCode> {
    anyhow::bail!(
        "{} is a Stack recording, and this ilg was built without Stack support: run scripts/setup-stack and use target/release/ilg",
        fixture.display()
    )
}

/// Stack tolerances: per step (re-synced qpos, qvel, obs55), open loop over the first
/// [`STACK_OPEN_LOOP_STEPS`] steps.
#[cfg(feature = "stack")]
const STACK_PER_STEP_TOL: f64 = 1e-8;
#[cfg(feature = "stack")]
const STACK_OPEN_LOOP_TOL: f64 = 1e-6;
#[cfg(feature = "stack")]
const STACK_OPEN_LOOP_STEPS: usize = 50;

#[cfg(feature = "stack")]
fn stack_replay(fixture: &Path) -> Result<ExitCode> {
    use ilg::env::config::StackSpec;
    use ilg::env::stack::replay::{Fixture, replay};
    use ilg::env::stack::{Scene, StackEnv};
    let fx = Fixture::load(fixture)?;
    let scene = Scene::load_default()?;
    let mut env = StackEnv::new(scene, StackSpec::default());
    println!(
        "{} ({}), {} episodes; MuJoCo {}",
        fixture.display(),
        fx.source,
        fx.episodes.len(),
        ilg::env::stack::mj::version()
    );
    let mut ok = true;
    for (k, e) in fx.episodes.iter().enumerate() {
        let d = replay(&mut env, &fx, e, STACK_OPEN_LOOP_STEPS);
        let pass = d.per_step <= STACK_PER_STEP_TOL
            && d.obs <= STACK_PER_STEP_TOL
            && d.open_loop <= STACK_OPEN_LOOP_TOL
            && d.disagreements == 0;
        ok &= pass;
        println!(
            "episode {k}: {} steps  per-step (re-synced) qpos/qvel {:.3e} obs55 {:.3e} (steps beyond {STACK_PER_STEP_TOL:e}: {})  first-substep ctrl {:.1e}  open-loop over {} steps {:.3e}  landmark disagreements {}  {}",
            d.steps,
            d.per_step,
            d.obs,
            d.steps_beyond(STACK_PER_STEP_TOL),
            d.first_ctrl,
            d.open_loop_steps,
            d.open_loop,
            d.disagreements,
            if pass { "ok" } else { "FAIL" }
        );
    }
    println!(
        "{}: tolerances {STACK_PER_STEP_TOL:e} per step, {STACK_OPEN_LOOP_TOL:e} open loop, 0 landmark disagreements",
        if ok { "ok" } else { "FAIL" }
    );
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
