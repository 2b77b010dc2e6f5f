//! `ilg train` (one seed, or several as child processes) and `ilg resume`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use ilg::learn::bf16::kernel_report;
use ilg::run::{Run, RunHeader, RunInfo, quick_profile};
use ilg::spec::{LoadError, Task};
use indicatif::{ProgressBar, ProgressStyle};

use crate::args::{ResumeArgs, TrainArgs};
use crate::commands::baseline::{
    baseline_bc, baseline_diffusion, baseline_hrm, is_bc_run, is_diffusion_run, is_hrm_run,
};
use crate::commands::browser::{TeacherChoice, attach};
use crate::commands::children::run_children;
use ilg::teacher::remote::Desk;
use std::sync::Arc;

/// `ilg train`.
pub fn train(a: TrainArgs) -> Result<ExitCode> {
    if a.seeds.is_some() && a.teacher != "simulated" {
        // The children's output is collected until they end: nobody would see the page's
        // address, and every run would wait for an answer forever.
        anyhow::bail!(
            "--teacher {} teaches one run: run each seed with its own `ilg train --seed N`",
            a.teacher
        );
    }
    if let Some(seeds) = &a.seeds {
        // One naming scheme for every default run directory: runs/<task name>[-<method>] with
        // -seed<N> for one seed and /seed<N> under it for several.
        let base = match a.out.clone() {
            Some(out) => out,
            None => PathBuf::from("runs").join(Task::resolve(&a.task)?.name.to_lowercase()),
        };
        return train_seeds(seeds, a.jobs, &base);
    }
    set_threads(a.threads)?;
    let (path, text) = Task::resolve_text(&a.task)?;
    let job = TrainJob {
        seed: a.seed,
        overrides: a.overrides,
        profile: profile_sets(&a.profile, quick_profile)?,
        out: a.out,
        eval_episodes: a.eval_episodes,
        final_episodes: a.final_episodes,
        quiet: a.quiet,
        teacher: TeacherChoice::parse(&a.teacher)?,
        listen: a.listen,
    };
    train_one(&path, &text, job)
}

/// `ilg resume`.
pub fn resume(a: ResumeArgs) -> Result<ExitCode> {
    set_threads(a.threads)?;
    anyhow::ensure!(
        a.intervals_limit.is_none()
            || !(is_hrm_run(&a.run) || is_diffusion_run(&a.run) || is_bc_run(&a.run)),
        "{}: --intervals-limit is for ILG-Learn and RCE runs (baselines have no planner)",
        a.run.display()
    );
    if is_hrm_run(&a.run) {
        return baseline_hrm(&a.run, None, a.final_episodes, a.quiet);
    }
    if is_diffusion_run(&a.run) {
        if a.run.join("result.json").exists() {
            eprintln!(
                "{}: this Diffusion Policy run had already finished; nothing to do",
                a.run.display()
            );
            return Ok(ExitCode::SUCCESS);
        }
        return baseline_diffusion(&a.run, None, a.final_episodes, a.quiet);
    }
    if is_bc_run(&a.run) {
        if a.run.join("result.json").exists() {
            eprintln!(
                "{}: this BC run had already finished; nothing to do",
                a.run.display()
            );
            return Ok(ExitCode::SUCCESS);
        }
        return baseline_bc(&a.run, None, a.final_episodes, a.quiet);
    }
    let mut r = Run::open(&a.run)?;
    r.lock()?;
    // The teacher the run was started with answers again (a person's page is served anew;
    // answers already given come from RUN/answers.jsonl).
    let teacher = TeacherChoice::parse(&r.info.teacher)?;
    let desk = attach(&mut r, &teacher, &a.listen)?;
    if let Some(n) = a.intervals_limit {
        r.extend_intervals_limit(n)?;
        eprintln!("{}: intervals limit now {n} per edge", a.run.display());
    }
    if let Some(b) = a.budget_steps {
        r.extend_budget(b)?;
        eprintln!("{}: budget now {b} env steps", a.run.display());
    } else if r.planner.stop.is_some() {
        eprintln!(
            "{}: the run had already finished; writing its result again",
            a.run.display()
        );
    }
    r.record_resume()?;
    drive(r, a.quiet, a.final_episodes, desk)
}

/// `ilg train --seeds`: one child process per seed (the same command line with --seed N and
/// --out DIR/seedN), `jobs` at a time; prints each run's summary as it finishes.
pub(crate) fn train_seeds(seeds: &str, jobs: Option<usize>, base: &Path) -> Result<ExitCode> {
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
    let commands = list.into_iter().map(|seed| {
        let dir = base.join(format!("seed{seed}"));
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(&args)
            .args(["--seed", &seed.to_string(), "--quiet", "--out"])
            .arg(&dir);
        ((seed, dir), cmd)
    });
    let mut failed = 0;
    run_children(
        jobs,
        commands,
        |(seed, dir)| eprintln!("seed {seed}: started in {}", dir.display()),
        |(seed, _), out| {
            print!("{}", String::from_utf8_lossy(&out.stdout));
            if !out.status.success() {
                eprintln!("seed {seed}: failed ({})", out.status);
                failed += 1;
            }
            Ok(())
        },
    )?;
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

/// "0-4" or "0,2,5" (`ilg::sweep::parse_seeds`).
pub(crate) fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    ilg::sweep::parse_seeds(s).map_err(|e| anyhow::anyhow!("--seeds {e}"))
}

/// An interval's training reach for its summary line, after `sep` (empty without one).
fn reached_text(row: &ilg::run::MetricsRow, sep: &str) -> String {
    row.reached.map_or(String::new(), |r| {
        format!("{sep}training episodes reaching it {r:.2}")
    })
}

/// A profile's overrides for a task with the given planner settings.
pub(crate) type Profile = fn(&ilg::planner::PlannerConfig) -> Vec<String>;

/// The overrides of `--profile NAME`, with `quick` meaning `quick`.
pub(crate) fn profile_sets(name: &str, quick: Profile) -> Result<Profile> {
    match name {
        "paper" => Ok(|_| Vec::new()),
        "quick" => Ok(quick),
        other => anyhow::bail!("unknown --profile {other}: use quick or paper"),
    }
}

/// What one `ilg train` run (or `ilg baseline rce` run) was asked.
pub(crate) struct TrainJob {
    pub(crate) seed: u64,
    pub(crate) overrides: Vec<String>,
    /// The profile's overrides (applied before `overrides`).
    pub(crate) profile: Profile,
    pub(crate) out: Option<PathBuf>,
    pub(crate) eval_episodes: usize,
    pub(crate) final_episodes: usize,
    pub(crate) quiet: bool,
    /// Who answers the questions.
    pub(crate) teacher: TeacherChoice,
    /// With a browser teacher: where to serve.
    pub(crate) listen: String,
}

/// Trains ILG-Learn on the task file `text` (read from `path`) and prints the summary.
pub(crate) fn train_one(path: &Path, text: &str, job: TrainJob) -> Result<ExitCode> {
    let TrainJob {
        seed,
        overrides,
        profile,
        out,
        eval_episodes,
        final_episodes,
        quiet,
        teacher,
        listen,
    } = job;
    let mut t = Task::parse(path, text).map_err(LoadError::Invalid)?;
    let mut all: Vec<String> = profile(&t.planner);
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
        header: RunHeader::now(seed, &t, eval_episodes),
        overrides,
        planner: t.planner.clone(),
        learner: t.learner.clone(),
        kernels: kernel_report(),
        teacher: teacher.name(),
        resumes: Vec::new(),
    };
    let mut run = Run::create(t, text, info, &dir)?;
    let desk = attach(&mut run, &teacher, &listen)?;
    drive(run, quiet, final_episodes, desk)
}

/// Sizes the learner's thread pool. Default 1: on this project's 2-vCPU machine two threads
/// measured slower (114 vs 125 RCE updates/s, docs/learners.md); run a second seed instead.
pub(crate) fn set_threads(threads: Option<usize>) -> Result<()> {
    let n = threads.unwrap_or(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(n.max(1))
        .build_global()
        .context("starting the thread pool")
}

/// Runs to the end with a progress display, then prints the summary.
/// With `desk` (a person teaching): its page's header says which edge trains and what the
/// last estimates were.
pub(crate) fn drive(
    mut run: Run,
    quiet: bool,
    final_episodes: usize,
    desk: Option<Arc<Desk>>,
) -> Result<ExitCode> {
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
    let asks = match cfg.estimation {
        ilg::planner::Estimation::Fixed => format!("{} questions", cfg.estimation_queries),
        ilg::planner::Estimation::Sequential => {
            format!("at most {} questions", cfg.estimation_queries)
        }
        ilg::planner::Estimation::NoQueries => "no questions".into(),
    };
    let (d, last) = (desk.clone(), Arc::new(std::sync::Mutex::new(String::new())));
    let l = last.clone();
    run.on_progress(Box::new(move |edge, left, budget| {
        b.set_position(interval_length - left);
        b.set_message(format!(
            "{} | env steps {}/{budget_steps}",
            labels[edge],
            budget.used.total()
        ));
        if let Some(d) = &d {
            let last = l.lock().map(|s| s.clone()).unwrap_or_default();
            d.note(format!(
                "training {}: {}/{interval_length} edge steps, then its estimate ({asks}); \
                 env steps {}/{budget_steps}{last}",
                labels[edge],
                interval_length - left,
                budget.used.total()
            ));
        }
    }));
    let summary = run.run(final_episodes, |row| {
        let line = format!(
            "interval {:>3}  {}  estimate {}{}  whole-task success {:.2}  env steps {}  queries {}",
            row.interval,
            row.edge,
            row.estimate.map_or("-".into(), |p| format!("{p:.3}")),
            reached_text(row, "  "),
            row.success_rate,
            row.env_steps,
            row.queries
        );
        if !quiet {
            bar.suspend(|| println!("{line}"));
        }
        bar.set_prefix(format!("interval {}", row.interval + 1));
        bar.set_position(0);
        if let Ok(mut l) = last.lock() {
            *l = format!(
                "; last: interval {} {} estimate {}{}",
                row.interval,
                row.edge,
                row.estimate.map_or("-".into(), |p| format!("{p:.2}")),
                reached_text(row, ", ")
            );
        }
    })?;
    bar.finish_and_clear();
    let path = summary
        .path
        .as_ref()
        .map_or("none".to_string(), |p| p.join(" -> "));
    let success = summary.eval.as_ref().map_or(0.0, |e| e.success_rate);
    // How many rollouts measured it, and the 95% interval they leave for the true rate.
    let measured = summary.eval.as_ref().map_or("0 rollouts".to_string(), |e| {
        let interval = super::interval95(e.success_rate, e.episodes);
        format!("{} rollouts, {interval}", e.episodes)
    });
    println!(
        "{} seed {}: whole-task success {success:.3} ({measured}); path {path}; {} intervals, {} env steps, {} teacher queries, {:.0} s",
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
