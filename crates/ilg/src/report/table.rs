//! `ilg table`: one row per run directory (ILG-Learn, RCE end to end, BC or HRM), and one row per
//! configuration (task, method, settings; any seed) with the mean, min and max success, as
//! Markdown, so that result tables are generated from the runs, not copied by hand.

use serde::Deserialize;
use std::collections::BTreeSet;
use std::fmt::Write;
use std::path::{Path, PathBuf};

use crate::baseline::diffusion_run::{DiffusionInfo, DiffusionResult};
use crate::baseline::{BcInfo, BcResult, HrmInfo, HrmResult, HrmRow};
use crate::env::config::EnvSpec;
use crate::planner::StopReason;
use crate::run::dir::Writer;
use crate::run::planner_run_method;
use crate::run::{RunError, RunInfo, RunKind, RunResult};
use crate::spec::overrides::changed_settings;

/// What a run directory holds, in a table's terms.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// The run directory.
    pub dir: PathBuf,
    /// The task (for RCE end to end, the task it was derived from).
    pub task: String,
    /// "ILG-Learn", "RCE end to end, N examples", "BC (MLP), N demos", "BC (DiffP), N demos"
    /// or "HRM".
    pub method: String,
    /// The settings that tell configurations of one method apart (overrides, or BC settings
    /// that differ from the defaults).
    pub config: String,
    /// The seed.
    pub seed: u64,
    /// Any-time whole-task success of the final policy and its rollouts (None: unfinished;
    /// 0 rollouts: finished without a path to a final).
    pub success: Option<(f64, usize)>,
    /// All env steps (ILG-Learn, RCE); None for BC, which uses no env steps to learn.
    pub env_steps: Option<u64>,
    /// BC's gradient steps, and the step of the kept network.
    pub grad_steps: Option<(usize, usize)>,
    /// Success queries answered.
    pub queries: Option<u64>,
    /// Distinct illustration observations handed out (counted from teacher.jsonl, so runs
    /// recorded before repeated requests were counted once agree with later ones).
    pub illustrations: Option<u64>,
    /// Wall-clock seconds.
    pub wall_s: Option<f64>,
    /// Why it stopped, or how far it got.
    pub stop: String,
    /// The final path, for ILG-Learn.
    pub path: Option<String>,
}

impl RunSummary {
    /// A row with nothing measured yet.
    fn new(dir: &Path, task: &str, method: String, config: String, seed: u64) -> Self {
        RunSummary {
            dir: dir.to_path_buf(),
            task: task.to_string(),
            method,
            config,
            seed,
            success: None,
            env_steps: None,
            grad_steps: None,
            queries: None,
            illustrations: None,
            wall_s: None,
            stop: String::new(),
            path: None,
        }
    }
}

fn read(dir: &Path, name: &str) -> Result<String, RunError> {
    let p = dir.join(name);
    std::fs::read_to_string(&p).map_err(|cause| RunError::Io { path: p, cause })
}

fn parse<T: for<'de> Deserialize<'de>>(dir: &Path, name: &str, text: &str) -> Result<T, RunError> {
    serde_json::from_str(text)
        .map_err(|e| RunError::Dir(format!("{}: {e}", dir.join(name).display())))
}

/// The distinct illustration observations in a run's teacher.jsonl.
fn distinct_illustrations(dir: &Path) -> Result<u64, RunError> {
    #[derive(Deserialize)]
    struct Event {
        kind: String,
        #[serde(default)]
        vertex: usize,
        #[serde(default)]
        path: Vec<usize>,
        #[serde(default)]
        count: usize,
    }
    let text = read(dir, "teacher.jsonl")?;
    let mut seen = BTreeSet::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let e: Event = parse(dir, "teacher.jsonl", line)?;
        if e.kind == "illustration" {
            seen.insert((e.vertex, e.path, e.count));
        }
    }
    Ok(seen.iter().map(|(_, _, c)| *c as u64).sum())
}

/// Reads the run directory `dir`.
pub fn summarise(dir: &Path) -> Result<RunSummary, RunError> {
    let mut s = summarise_kind(dir)?;
    // Stack runs of the two demonstrators are different configurations of every method.
    if let Ok(task) = crate::run::dir::read_task(dir)
        && let Some(EnvSpec::RobosuiteStack(st)) = &task.env
    {
        let d = format!("demonstrator={}", st.demonstrator.name());
        s.config = if s.config.is_empty() {
            d
        } else {
            format!("{d} {}", s.config)
        };
    }
    Ok(s)
}

fn summarise_kind(dir: &Path) -> Result<RunSummary, RunError> {
    let (kind, info_text) = RunKind::read(dir)?;
    match kind {
        RunKind::Bc => return summarise_bc(dir, parse(dir, "run.json", &info_text)?),
        RunKind::Hrm => return summarise_hrm(dir, parse(dir, "run.json", &info_text)?),
        RunKind::Diffusion => {
            return summarise_diffusion(dir, parse(dir, "run.json", &info_text)?);
        }
        RunKind::Ilg => {}
    }
    let info: RunInfo = parse(dir, "run.json", &info_text)?;
    let (task, method) = planner_run_method(&info);
    let mut s = RunSummary::new(
        dir,
        &task,
        method,
        info.overrides.join(" "),
        info.header.seed,
    );
    s.illustrations = distinct_illustrations(dir).ok();
    match read(dir, "result.json") {
        Ok(text) => {
            let r: RunResult = parse(dir, "result.json", &text)?;
            let st = r.outcome.steps;
            s.env_steps = Some(st.edge + st.prefix + st.estimation);
            // A finished run without a path to a final succeeds nowhere: 0 (0 rollouts).
            s.success = Some(r.eval.map_or((0.0, 0), |e| (e.success_rate, e.episodes)));
            s.queries = Some(r.teacher.queries);
            s.wall_s = Some(r.wall_s);
            s.stop = match r.outcome.stop {
                StopReason::FinalReached { .. } => "final reached".into(),
                StopReason::FrontierEmpty => "frontier empty".into(),
                StopReason::BudgetExhausted => "budget spent".into(),
            };
            s.path = r.path.map(|p| p.join(" → "));
        }
        Err(_) => {
            let metrics = read(dir, "metrics.csv").unwrap_or_default();
            let intervals = metrics.lines().count().saturating_sub(1);
            // metrics.csv's first column is the env steps so far.
            let steps = metrics
                .lines()
                .nth(intervals)
                .filter(|_| intervals > 0)
                .and_then(|l| l.split(',').next()?.parse::<u64>().ok())
                .unwrap_or(0);
            s.stop = unfinished(
                dir,
                format!(
                    "{intervals} interval{}, {} of {} env steps on disk",
                    if intervals == 1 { "" } else { "s" },
                    thousands(steps),
                    thousands(info.planner.budget_steps)
                ),
                Some(info.planner.budget_steps.saturating_sub(steps)),
            );
        }
    }
    // Code other than the starting build's made part of the run: say so beside how it ended.
    for (build, steps) in info.other_builds() {
        s.stop += &format!(
            "; continued by another build ({build}) from {} env steps",
            thousands(steps)
        );
    }
    Ok(s)
}

/// How far an unfinished run got (`progress`), and whether a process is writing it now; for
/// a running run with a step budget (`left` env steps to go), the time that takes at the pace
/// of its last two metrics rows.
fn unfinished(dir: &Path, progress: String, left: Option<u64>) -> String {
    match crate::run::dir::writer(dir) {
        Writer::Pid(pid) => {
            let eta = left
                .zip(read(dir, "metrics.csv").ok().and_then(|m| recent_pace(&m)))
                .map(|(left, per_s)| {
                    format!(
                        ", ~{} min to the budget at the recent pace",
                        minutes(left, per_s)
                    )
                })
                .unwrap_or_default();
            format!("running (pid {pid}): {progress}{eta}")
        }
        Writer::None => format!("stopped: {progress} (`ilg resume` continues it)"),
        Writer::Unknown => format!("unfinished: {progress}"),
    }
}

/// Env steps per second between the last two rows of a metrics.csv with `env_steps` and
/// `time/wall_s` columns (the wall time runs on across resumes), if it has two such rows.
fn recent_pace(metrics: &str) -> Option<f64> {
    let mut rows = csv::Reader::from_reader(metrics.as_bytes());
    let head = rows.headers().ok()?.clone();
    let col = |name: &str| head.iter().position(|h| h == name);
    let (steps, wall) = (col("env_steps")?, col("time/wall_s")?);
    let points: Vec<(f64, f64)> = rows
        .records()
        .filter_map(Result::ok)
        .filter_map(|r| Some((r.get(steps)?.parse().ok()?, r.get(wall)?.parse().ok()?)))
        .collect();
    let [.., (s0, w0), (s1, w1)] = points.as_slice() else {
        return None;
    };
    let per_s = (s1 - s0) / (w1 - w0);
    (per_s.is_finite() && per_s > 0.0).then_some(per_s)
}

/// `left` env steps at `per_s` steps per second, in whole minutes (at least 1).
fn minutes(left: u64, per_s: f64) -> u64 {
    ((left as f64 / per_s / 60.0).ceil() as u64).max(1)
}

fn summarise_bc(dir: &Path, info: BcInfo) -> Result<RunSummary, RunError> {
    let defaults = crate::baseline::bc::BcConfig {
        demos: info.bc.demos,
        ..Default::default()
    };
    let mut s = RunSummary::new(
        dir,
        &info.header.task,
        format!("BC (MLP), {} demos", info.bc.demos),
        changed_settings("bc", &defaults, &info.bc),
        info.header.seed,
    );
    s.stop = unfinished(
        dir,
        "BC keeps no checkpoint; a resume trains it again".into(),
        None,
    );
    if let Ok(text) = read(dir, "result.json") {
        let r: BcResult = parse(dir, "result.json", &text)?;
        s.success = Some((r.eval.success_rate, r.eval.episodes));
        s.grad_steps = Some((r.steps, r.best_step));
        s.wall_s = Some(r.wall_s);
        s.stop = if r.steps >= info.bc.max_steps {
            "max_steps".into()
        } else {
            "validation loss stopped falling".into()
        };
    }
    Ok(s)
}

fn summarise_diffusion(dir: &Path, info: DiffusionInfo) -> Result<RunSummary, RunError> {
    let cfg = &info.diffusion;
    // Settings are told apart from the profile they most resemble (paper or CPU-sized).
    let paper = crate::baseline::diffusion::DiffusionConfig::paper();
    let (profile, base) = if cfg.down_dims == paper.down_dims {
        ("paper", paper)
    } else {
        ("cpu", Default::default())
    };
    let base = crate::baseline::diffusion::DiffusionConfig {
        demos: cfg.demos,
        ..base
    };
    let changed = changed_settings("diffusion", &base, cfg);
    let mut s = RunSummary::new(
        dir,
        &info.header.task,
        format!("BC (DiffP), {} demos", cfg.demos),
        format!("profile {profile} {changed}")
            .trim_end()
            .to_string(),
        info.header.seed,
    );
    match read(dir, "result.json") {
        Ok(text) => {
            let r: DiffusionResult = parse(dir, "result.json", &text)?;
            s.success = Some((r.eval.success_rate, r.eval.episodes));
            s.grad_steps = Some((r.steps as usize, r.best_step as usize));
            s.wall_s = Some(r.wall_s);
            s.stop = format!(
                "{} epochs; kept epoch {} (lowest validation action error)",
                r.epochs, r.best_epoch
            );
        }
        Err(_) => {
            let epochs = read(dir, "metrics.csv")
                .map(|m| m.lines().count().saturating_sub(1))
                .unwrap_or(0);
            s.stop = unfinished(
                dir,
                format!("{epochs} of {} epochs on disk", cfg.epochs),
                None,
            );
        }
    }
    Ok(s)
}

fn summarise_hrm(dir: &Path, info: HrmInfo) -> Result<RunSummary, RunError> {
    let defaults = crate::baseline::hrm::HrmConfig::default();
    let mut s = RunSummary::new(
        dir,
        &info.header.task,
        "HRM".into(),
        changed_settings("hrm", &defaults, &info.hrm),
        info.header.seed,
    );
    match read(dir, "result.json") {
        Ok(text) => {
            let r: HrmResult = parse(dir, "result.json", &text)?;
            s.success = Some((r.success_rate, r.episodes));
            s.env_steps = Some(r.env_steps);
            s.wall_s = Some(r.wall_s);
            // The final hierarchy is what is reported; the best evaluation during training
            // is only a diagnostic (it would leak a selection into the number).
            s.stop = format!(
                "budget spent; the final hierarchy (best evaluation during training: {:.2} at \
                 {} env steps)",
                r.best_success,
                thousands(r.best_step)
            );
        }
        Err(_) => {
            let rows = read(dir, "metrics.csv").unwrap_or_default();
            let last: Option<HrmRow> = csv::Reader::from_reader(rows.as_bytes())
                .deserialize()
                .filter_map(Result::ok)
                .last();
            let steps = last.map_or(0, |r| r.env_steps);
            s.stop = unfinished(
                dir,
                format!(
                    "{} of {} env steps on disk",
                    thousands(steps),
                    thousands(info.hrm.budget_steps)
                ),
                Some(info.hrm.budget_steps.saturating_sub(steps)),
            );
        }
    }
    Ok(s)
}

fn thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn opt<T>(v: Option<T>, f: impl Fn(T) -> String) -> String {
    v.map_or("–".into(), f)
}

/// The per-run table and the per-configuration table, as Markdown.
pub fn markdown(rows: &[RunSummary]) -> String {
    let mut out = String::new();
    out.push_str(
        "| task | method | settings | seed | success | env steps | gradient steps (kept) | queries | illustrations | wall | stop | path |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.task,
            r.method,
            if r.config.is_empty() {
                "–"
            } else {
                &r.config
            },
            r.seed,
            opt(r.success, |(s, n)| if n == 0 {
                format!("**{s:.3}** (no final path)")
            } else {
                let (lo, hi) = crate::run::eval::wilson95(s, n);
                format!("**{s:.3}** ({n}; 95% {lo:.3}–{hi:.3})")
            }),
            opt(r.env_steps, thousands),
            opt(r.grad_steps, |(a, b)| format!(
                "{} ({})",
                thousands(a as u64),
                thousands(b as u64)
            )),
            opt(r.queries, thousands),
            opt(r.illustrations, thousands),
            opt(r.wall_s, |w| format!("{w:.0} s")),
            r.stop,
            r.path.as_deref().unwrap_or("–"),
        );
    }
    // Configurations, in order of first appearance.
    let mut keys: Vec<(&str, &str, &str)> = Vec::new();
    for r in rows {
        let k = (r.task.as_str(), r.method.as_str(), r.config.as_str());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    out.push_str(
        "\n| task | method | settings | runs (finished) | mean success | min | max | median env steps | paper |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for (task, method, config) in keys {
        let group: Vec<&RunSummary> = rows
            .iter()
            .filter(|r| r.task == task && r.method == method && r.config == config)
            .collect();
        let done: Vec<f64> = group
            .iter()
            .filter_map(|r| r.success.map(|s| s.0))
            .collect();
        let mut steps: Vec<u64> = group.iter().filter_map(|r| r.env_steps).collect();
        steps.sort_unstable();
        let stat = |f: &dyn Fn(&[f64]) -> f64| {
            if done.is_empty() {
                "–".to_string()
            } else {
                format!("{:.3}", f(&done))
            }
        };
        let _ = writeln!(
            out,
            "| {task} | {method} | {} | {} ({}) | {} | {} | {} | {} | {} |",
            if config.is_empty() { "–" } else { config },
            group.len(),
            done.len(),
            stat(&|d| d.iter().sum::<f64>() / d.len() as f64),
            stat(&|d| d.iter().cloned().fold(f64::MAX, f64::min)),
            stat(&|d| d.iter().cloned().fold(f64::MIN, f64::max)),
            if steps.is_empty() {
                "–".to_string()
            } else {
                thousands(steps[steps.len() / 2])
            },
            super::paper::reported(task, method, config)
                .map_or("–".into(), |p| format!("{p:.3}")),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pace_is_that_of_the_last_two_rows() {
        let hrm = "env_steps,eval/success_rate,time/wall_s\n100000,0.0,50.0\n\
                   200000,0.0,100.0\n300000,0.0,125.0\n";
        assert_eq!(recent_pace(hrm), Some(4000.0));
        // 2.7M steps left at 4000 steps/s: 675 s, 12 minutes rounded up.
        assert_eq!(minutes(2_700_000, 4000.0), 12);
        assert_eq!(minutes(10, 4000.0), 1);
        // Columns found by name, wherever they are.
        let ilg = "env_steps,interval,time/wall_s,time/steps_per_s\n22400,1,100.0,224\n\
                   44800,2,150.0,448\n";
        assert_eq!(recent_pace(ilg), Some(448.0));
        for few in [
            "env_steps,time/wall_s\n",
            "env_steps,time/wall_s\n5,1.0\n",
            "epoch,time/wall_s\n1,1.0\n2,2.0\n",
            "env_steps,time/wall_s\n5,1.0\n5,2.0\n",
            "env_steps,time/wall_s\n5,1.0\n9,1.0\n",
            "",
        ] {
            assert_eq!(recent_pace(few), None, "{few:?}");
        }
    }

    #[test]
    fn stack_runs_of_the_two_demonstrators_are_told_apart() {
        use crate::env::config::Demonstrator;
        use crate::run::RunHeader;
        use crate::spec::Task;
        let dir = std::env::temp_dir().join(format!("ilg-table-demo-{}", std::process::id()));
        let (path, text) = Task::resolve_text("stack-ab").unwrap();
        let fixed = text.replace("demonstrator = \"varied\"", "demonstrator = \"fixed\"");
        let (maze_path, maze) = Task::resolve_text("diagonal-maze-3x3").unwrap();
        for (task_path, task_text, recorded, want) in [
            (
                &path,
                &text,
                Some(Demonstrator::Varied),
                "demonstrator=varied",
            ),
            (
                &path,
                &fixed,
                Some(Demonstrator::Fixed),
                "demonstrator=fixed",
            ),
            // A Stack run from before the choice drew from the fixed script.
            (&path, &text, None, "demonstrator=fixed"),
            (&maze_path, &maze, None, ""),
        ] {
            let task = Task::parse(task_path, task_text).unwrap();
            let mut header = RunHeader::now(0, &task, 0);
            header.demonstrator = recorded;
            let info = RunInfo {
                header,
                overrides: vec![],
                planner: task.planner.clone(),
                learner: task.learner.clone(),
                kernels: String::new(),
                teacher: "simulated".into(),
                resumes: Vec::new(),
            };
            std::fs::remove_dir_all(&dir).ok();
            crate::run::dir::create(&dir, RunKind::Ilg, task_text, &info, &[]).unwrap();
            assert_eq!(summarise(&dir).unwrap().config, want);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn thousands_groups_digits() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        assert_eq!(thousands(3310710), "3,310,710");
    }
}
