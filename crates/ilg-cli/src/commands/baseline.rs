//! `ilg baseline rce|bc|hrm|diffusion`: the paper's baselines, each a normal run directory.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use ilg::baseline::bc::BcConfig;
use ilg::baseline::diffusion::DiffusionConfig;
use ilg::baseline::diffusion_run::{DiffusionInfo, DiffusionRow, run_diffusion};
use ilg::baseline::hrm::HrmConfig;
use ilg::baseline::rce::{RceVariant, end_to_end_task, rce_quick_profile};
use ilg::baseline::{BcInfo, HrmInfo, rerun_bc, run_bc, run_hrm};
use ilg::run::{RunHeader, RunKind};
use ilg::spec::{LoadError, Task};
use indicatif::{ProgressBar, ProgressStyle};

use crate::args::{BaselineCommand, BaselineRun};
use crate::commands::train::{TrainJob, profile_sets, set_threads, train_one};

/// `ilg baseline ...`.
pub fn baseline(command: BaselineCommand) -> Result<ExitCode> {
    match command {
        BaselineCommand::Hrm { run } => hrm(run),
        BaselineCommand::Rce {
            run,
            examples,
            estimated,
            profile,
        } => {
            let variant = if estimated {
                RceVariant::Estimated
            } else {
                RceVariant::Plain
            };
            rce(run, examples, variant, &profile)
        }
        BaselineCommand::Bc { run, demos } => bc(run, demos),
        BaselineCommand::Diffusion {
            run,
            demos,
            profile,
        } => diffusion(run, demos, &profile),
    }
}

fn diffusion(run: BaselineRun, demos: Option<usize>, profile: &str) -> Result<ExitCode> {
    let (path, text) = Task::resolve_text(&run.task)?;
    let t = Task::parse(&path, &text).map_err(LoadError::Invalid)?;
    let mut cfg = DiffusionConfig::profile(profile)?;
    if let Some(d) = demos {
        cfg.demos = d;
    }
    for o in &run.overrides {
        cfg.apply_override(o)?;
    }
    cfg.validate()?;
    let name = format!("{}-diffusion{}", t.name.to_lowercase(), cfg.demos);
    if let Some(done) = run.seeds(&name) {
        return done;
    }
    set_threads(run.threads)?;
    let info = DiffusionInfo {
        header: RunHeader::now(run.seed, &t, run.eval_episodes.unwrap_or(0)),
        diffusion: cfg,
    };
    baseline_diffusion(
        &run.dir(&name),
        Some((&t, &text, &info)),
        run.final_episodes,
        run.quiet,
    )
}

/// True if `dir` holds a Diffusion Policy run.
pub(crate) fn is_diffusion_run(dir: &Path) -> bool {
    RunKind::read(dir).is_ok_and(|(kind, _)| kind == RunKind::Diffusion)
}

/// `ilg baseline diffusion` and `ilg resume` of a Diffusion Policy run: a bar over gradient
/// steps naming the epoch, loss and validation error, then the summary.
pub(crate) fn baseline_diffusion(
    dir: &Path,
    start: Option<(&Task, &str, &DiffusionInfo)>,
    final_episodes: usize,
    quiet: bool,
) -> Result<ExitCode> {
    let info = match start {
        Some((_, _, info)) => info.clone(),
        None => {
            let text = std::fs::read_to_string(dir.join("run.json"))?;
            serde_json::from_str::<DiffusionInfo>(&text)?
        }
    };
    let cfg = &info.diffusion;
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(cfg.epochs as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "Diffusion Policy [{bar:30}] epoch {pos}/{len}, {elapsed}, ETA {eta} | {msg}",
        )
        .expect("invariant: valid template")
        .progress_chars("=> "),
    );
    bar.set_message(format!(
        "{} demonstrations of {}; making them",
        cfg.demos, info.header.task
    ));
    let b = bar.clone();
    let mut progress = move |row: &DiffusionRow, best: bool| {
        b.set_position(row.epoch as u64);
        let val = row
            .val_mse
            .map_or(String::new(), |v| format!("  val action error {v:.4}"));
        let success = row
            .success_rate
            .map_or(String::new(), |s| format!("  whole-task success {s:.2}"));
        b.set_message(format!(
            "loss {:.4}{val}{}{success}",
            row.train_loss,
            if best { " (best)" } else { "" }
        ));
        true
    };
    let b2 = bar.clone();
    let mut steps = move |s: u64| {
        if s.is_multiple_of(50) {
            b2.tick();
        }
    };
    let r = run_diffusion(dir, start, final_episodes, &mut progress, &mut steps)?
        .expect("invariant: the progress callback never stops the run");
    bar.finish_and_clear();
    println!(
        "{} Diffusion Policy seed {}: {}; {} \
         demonstrations ({} windows), {} parameters, kept the EMA network of epoch {} of {} \
         (validation action error {}); {:.0} s; run directory {}",
        r.task,
        r.seed,
        success_line(r.eval.success_rate, r.eval.episodes, r.eval.horizon),
        r.demos,
        r.windows,
        r.params,
        r.best_epoch,
        r.epochs,
        r.best_val_mse
            .map_or("not measured".into(), |v| format!("{v:.4}")),
        r.wall_s,
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn hrm(run: BaselineRun) -> Result<ExitCode> {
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
        header: RunHeader::now(run.seed, &t, run.eval_episodes.unwrap_or(100)),
        hrm: cfg,
    };
    let start = Some((&t, text.as_str(), &info));
    baseline_hrm(&run.dir(&name), start, run.final_episodes, run.quiet)
}

fn rce(run: BaselineRun, examples: usize, variant: RceVariant, profile: &str) -> Result<ExitCode> {
    let (path, text) = Task::resolve_text(&run.task)?;
    let t = Task::parse(&path, &text).map_err(LoadError::Invalid)?;
    let derived = end_to_end_task(&t, &text, examples, variant)?;
    let name = match variant {
        RceVariant::Plain => format!("{}-rce{examples}", t.name.to_lowercase()),
        RceVariant::Estimated => format!("{}-rce{examples}-estimated", t.name.to_lowercase()),
    };
    if let Some(done) = run.seeds(&name) {
        return done;
    }
    set_threads(run.threads)?;
    let job = TrainJob {
        seed: run.seed,
        profile: profile_sets(profile, rce_quick_profile)?,
        out: Some(run.dir(&name)),
        overrides: run.overrides,
        eval_episodes: run.eval_episodes.unwrap_or(100),
        final_episodes: run.final_episodes,
        quiet: run.quiet,
        teacher: crate::commands::browser::TeacherChoice::Simulated,
        listen: String::new(),
    };
    let derived_path = PathBuf::from(format!("<{} as RCE end to end>", path.display()));
    train_one(&derived_path, &derived, job)
}

fn bc(run: BaselineRun, demos: usize) -> Result<ExitCode> {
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
        header: RunHeader::now(run.seed, &t, run.eval_episodes.unwrap_or(100)),
        bc: cfg,
    };
    baseline_bc(
        &run.dir(&name),
        Some((&t, &text, &info)),
        run.final_episodes,
        run.quiet,
    )
}

/// True if `dir` holds an HRM run.
pub(crate) fn is_hrm_run(dir: &Path) -> bool {
    RunKind::read(dir).is_ok_and(|(kind, _)| kind == RunKind::Hrm)
}

/// `ilg baseline hrm` and `ilg resume` of an HRM run: a bar over env steps, then the summary.
pub(crate) fn baseline_hrm(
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
        "{} HRM seed {}: {} of the final \
         hierarchy after {} env steps (best evaluation during training {:.2} at {} steps, not \
         reported); {:.0} s; run directory {}",
        r.task,
        r.seed,
        success_line(r.success_rate, r.episodes, r.horizon),
        r.env_steps,
        r.best_success,
        r.best_step,
        r.wall_s,
        dir.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// True if `dir` holds a BC run.
pub(crate) fn is_bc_run(dir: &Path) -> bool {
    RunKind::read(dir).is_ok_and(|(kind, _)| kind == RunKind::Bc)
}

/// `ilg baseline bc` (`start`: the task, its text and the settings) and `ilg resume` of a BC
/// run that stopped early (`None`: trained again from its directory): a bar naming the step
/// and losses, then the summary.
pub(crate) fn baseline_bc(
    dir: &Path,
    start: Option<(&Task, &str, &BcInfo)>,
    final_episodes: usize,
    quiet: bool,
) -> Result<ExitCode> {
    let info = match start {
        Some((_, _, info)) => info.clone(),
        None => {
            let text = std::fs::read_to_string(dir.join("run.json"))?;
            serde_json::from_str::<BcInfo>(&text)?
        }
    };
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
    bar.set_message(format!(
        "{} demonstrations of {}",
        info.bc.demos, info.header.task
    ));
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
    let r = match start {
        Some((t, text, info)) => run_bc(t, text, info, dir, final_episodes, &mut progress)?,
        None => rerun_bc(dir, final_episodes, &mut progress)?,
    };
    bar.finish_and_clear();
    println!(
        "{} BC seed {}: {}; {} demonstrations \
         ({} pairs, {} validation pairs), kept the network of step {} of {} (validation loss \
         {:.5}); {:.0} s; run directory {}",
        r.task,
        r.seed,
        success_line(r.eval.success_rate, r.eval.episodes, r.eval.horizon),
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

/// A baseline summary's measurement: the success rate, over how many rollouts of how many
/// steps, and the 95% interval those rollouts leave for the true rate.
fn success_line(rate: f64, episodes: usize, horizon: usize) -> String {
    let interval = super::interval95(rate, episodes);
    format!("whole-task success {rate:.3} over {episodes} rollouts (horizon {horizon}; {interval})")
}
