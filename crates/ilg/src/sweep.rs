//! Sweep files (`ilg sweep`): tasks × seeds × methods, validated like task files, planned as one
//! run directory per (task, method, seed) with a stable name.
//!
//! ```toml
//! [sweep]                       # or several [[sweep]] tables, one per method or setting
//! tasks = ["diagonal-maze-3x3", "two-rooms.toml"]   # built-in names, or files relative to this one
//! seeds = "0-4"                 # a range or a list: "0,2,5"
//! method = "ilg"                # ilg | rce | bc | hrm
//! set = ["planner.budget_steps=3000000"]
//! # profile = "quick"           # ilg and rce: quick (default) or paper
//! # examples = 100              # rce: examples of the final landmark
//! # demos = 100                 # bc: training demonstrations
//! # name = "ilg-3m"             # the label in the run names (default: the method's)
//! # final_episodes = 1000       # rollouts of each run's final evaluation
//! ```
//!
//! A run's directory is `<task>-<label>-seed<N>` (task: the task's name in lower case; label:
//! `name`, else `ilg`, `rce<examples>`, `bc<demos>` or `hrm`). A plan refers to task files by
//! copies under the sweep directory (`tasks/<task>.toml`), so the sweep directory alone is what
//! every worker needs to see.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::baseline::bc::BcConfig;
use crate::baseline::diffusion::DiffusionConfig;
use crate::baseline::hrm::HrmConfig;
use crate::baseline::rce::{RceVariant, end_to_end_task, rce_quick_profile};
use crate::diag::{Diagnostic, SpecErrors};
use crate::planner::PlannerConfig;
use crate::run::quick_profile;
use crate::spec::{Task, builtin, overrides};

/// Runs one sweep may plan (each is a process and a run directory).
pub const MAX_RUNS: usize = 10_000;

/// Seeds one seed list may name.
pub const MAX_SEEDS: u64 = 10_000;

/// What trains a run of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// `ilg train`.
    Ilg,
    /// `ilg baseline rce`.
    Rce,
    /// `ilg baseline bc`.
    Bc,
    /// `ilg baseline hrm`.
    Hrm,
    /// `ilg baseline diffusion`.
    Diffusion,
}

impl Method {
    fn parse(s: &str) -> Result<Method, String> {
        match s {
            "ilg" => Ok(Method::Ilg),
            "rce" => Ok(Method::Rce),
            "bc" => Ok(Method::Bc),
            "hrm" => Ok(Method::Hrm),
            "diffusion" => Ok(Method::Diffusion),
            other => Err(format!(
                "unknown method `{other}`: methods are ilg, rce, bc, hrm, diffusion"
            )),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Ilg => "ilg",
            Method::Rce => "rce",
            Method::Bc => "bc",
            Method::Hrm => "hrm",
            Method::Diffusion => "diffusion",
        })
    }
}

/// One run of a plan.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlannedRun {
    /// The run directory's name under the sweep directory.
    pub name: String,
    /// The task's name (as in its file).
    pub task: String,
    /// What trains it.
    pub method: Method,
    /// Its seed.
    pub seed: u64,
    /// ilg's arguments that start it, run in the sweep directory (paths relative to it).
    pub args: Vec<String>,
}

/// A task file a plan refers to: its copy's path relative to the sweep directory and its text.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskCopy {
    /// Where the copy goes, relative to the sweep directory.
    pub path: String,
    /// The file's text.
    pub text: String,
}

/// A validated sweep: every run, in the file's order (table, task, seed).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Plan {
    /// The runs.
    pub runs: Vec<PlannedRun>,
    /// The task files the runs refer to.
    pub task_files: Vec<TaskCopy>,
}

impl Plan {
    /// The plan of the sweep file `file` whose text is `source`; task files are resolved
    /// relative to `file`'s directory. Every problem is reported with file, line and field.
    pub fn parse(file: &Path, source: &str) -> Result<Plan, SpecErrors> {
        let at = |span: Option<Range<usize>>, msg: String| Diagnostic::new(file, source, span, msg);
        let raw: FileRaw = toml::from_str(source)
            .map_err(|e| SpecErrors(vec![at(e.span(), e.message().trim_end().to_string())]))?;
        let base = file.parent().unwrap_or(Path::new(""));
        let mut errors = Vec::new();
        let mut plan = Plan {
            runs: Vec::new(),
            task_files: Vec::new(),
        };
        // Task name → (copy path, text), to refuse two different files with one name.
        let mut copies: BTreeMap<String, (String, String)> = BTreeMap::new();
        let mut names: BTreeSet<String> = BTreeSet::new();
        if raw.sweep.0.is_empty() {
            errors.push(at(None, "the sweep has no [[sweep]] table".into()));
        }
        for t in &raw.sweep.0 {
            let method = match Method::parse(t.method.get_ref()) {
                Ok(m) => m,
                Err(msg) => {
                    errors.push(at(Some(t.method.span()), msg));
                    continue;
                }
            };
            let seeds = match parse_seeds(t.seeds.get_ref()) {
                Ok(s) => s,
                Err(msg) => {
                    errors.push(at(Some(t.seeds.span()), format!("seeds: {msg}")));
                    continue;
                }
            };
            let misplaced = [
                (
                    "profile",
                    t.profile.as_ref().map(|p| p.span()),
                    [Method::Ilg, Method::Rce, Method::Diffusion],
                ),
                (
                    "examples",
                    t.examples.as_ref().map(|p| p.span()),
                    [Method::Rce, Method::Rce, Method::Rce],
                ),
                (
                    "demos",
                    t.demos.as_ref().map(|p| p.span()),
                    [Method::Bc, Method::Diffusion, Method::Diffusion],
                ),
            ];
            let mut table_ok = true;
            for (field, span, allowed) in misplaced {
                if let Some(span) = span
                    && !allowed.contains(&method)
                {
                    errors.push(at(
                        Some(span),
                        format!("`{field}` does not apply to method `{method}`"),
                    ));
                    table_ok = false;
                }
            }
            let profile = t.profile.as_ref().map(|p| p.get_ref().as_str());
            let profiles: &[&str] = if method == Method::Diffusion {
                &["cpu", "paper"]
            } else {
                &["quick", "paper"]
            };
            if let Some(p) = &t.profile
                && table_ok
                && !profiles.contains(&p.get_ref().as_str())
            {
                errors.push(at(
                    Some(p.span()),
                    format!(
                        "unknown profile `{}`: use {}",
                        p.get_ref(),
                        profiles.join(" or ")
                    ),
                ));
                table_ok = false;
            }
            let examples = t.examples.as_ref().map_or(100, |e| *e.get_ref());
            let default_demos = if method == Method::Diffusion {
                1000
            } else {
                100
            };
            let demos = t.demos.as_ref().map_or(default_demos, |d| *d.get_ref());
            if let Some(e) = &t.examples
                && !(1..=1_000_000).contains(e.get_ref())
            {
                errors.push(at(Some(e.span()), "examples: 1 to 1000000".into()));
                table_ok = false;
            }
            if let Some(d) = &t.demos
                && !(1..=1_000_000).contains(d.get_ref())
            {
                errors.push(at(Some(d.span()), "demos: 1 to 1000000".into()));
                table_ok = false;
            }
            if let Some(n) = &t.name
                && !is_label(n.get_ref())
            {
                errors.push(at(
                    Some(n.span()),
                    "name: letters, digits, `-`, `_` and `.` only (it is part of directory names)"
                        .into(),
                ));
                table_ok = false;
            }
            if t.tasks.is_empty() {
                errors.push(at(Some(t.method.span()), "tasks: the list is empty".into()));
                table_ok = false;
            }
            if !table_ok {
                continue;
            }
            let label = match (&t.name, method) {
                (Some(n), _) => n.get_ref().clone(),
                (None, Method::Ilg) => "ilg".into(),
                (None, Method::Rce) => format!("rce{examples}"),
                (None, Method::Bc) => format!("bc{demos}"),
                (None, Method::Hrm) => "hrm".into(),
                (None, Method::Diffusion) => format!("diffusion{demos}"),
            };
            for task in &t.tasks {
                let resolved = match resolve_task(base, task.get_ref()) {
                    Ok(r) => r,
                    Err(msg) => {
                        errors.push(at(Some(task.span()), msg));
                        continue;
                    }
                };
                if let Err(msg) =
                    check_settings(&resolved, method, profile, examples, demos, &t.set)
                {
                    errors.push(at(Some(msg.0.unwrap_or(task.span())), msg.1));
                    continue;
                }
                let slug = resolved.task.name.to_lowercase();
                let task_arg = match &resolved.file {
                    None => task.get_ref().clone(),
                    Some(text) => {
                        let path = format!("tasks/{slug}.toml");
                        match copies.get(&slug) {
                            Some((_, old)) if old != text => {
                                errors.push(at(
                                    Some(task.span()),
                                    format!(
                                        "two different task files name their task `{}`; run \
                                         directories are named by it: rename one",
                                        resolved.task.name
                                    ),
                                ));
                                continue;
                            }
                            _ => {
                                copies.insert(slug.clone(), (path.clone(), text.clone()));
                            }
                        }
                        path
                    }
                };
                for &seed in &seeds {
                    let name = format!("{slug}-{label}-seed{seed}");
                    if !names.insert(name.clone()) {
                        errors.push(at(
                            Some(task.span()),
                            format!(
                                "run `{name}` is planned twice: give one of the tables a \
                                 different `name`"
                            ),
                        ));
                        continue;
                    }
                    if names.len() > MAX_RUNS {
                        return Err(SpecErrors(vec![at(
                            Some(t.seeds.span()),
                            format!("more than {MAX_RUNS} runs in one sweep"),
                        )]));
                    }
                    let args =
                        run_args(method, &task_arg, seed, &name, profile, examples, demos, t);
                    plan.runs.push(PlannedRun {
                        name,
                        task: resolved.task.name.clone(),
                        method,
                        seed,
                        args,
                    });
                }
            }
        }
        if !errors.is_empty() {
            return Err(SpecErrors(errors));
        }
        plan.task_files = copies
            .into_values()
            .map(|(path, text)| TaskCopy { path, text })
            .collect();
        Ok(plan)
    }

    /// The plan of the sweep file at `path`.
    pub fn from_file(path: &Path) -> Result<Plan, SweepError> {
        let text = crate::spec::read_task_text(path).map_err(SweepError::Read)?;
        Plan::parse(path, &text).map_err(SweepError::Invalid)
    }

    /// The runs of each task, in plan order (for one learning-curve figure per task).
    pub fn by_task(&self) -> BTreeMap<String, Vec<&PlannedRun>> {
        let mut m: BTreeMap<String, Vec<&PlannedRun>> = BTreeMap::new();
        for r in &self.runs {
            m.entry(r.task.clone()).or_default().push(r);
        }
        m
    }
}

/// Why a sweep file gave no plan.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The file could not be read.
    #[error("{0}")]
    Read(String),
    /// The file is not a valid sweep.
    #[error("{0}")]
    Invalid(SpecErrors),
}

/// "0-4" or "0,2,5": at most [`MAX_SEEDS`] seeds.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, String> {
    let bad = || format!("`{s}`: expected a range like 0-4 or a list like 0,2,5");
    let too_many = || format!("`{s}`: at most {MAX_SEEDS} seeds");
    if let Some((a, b)) = s.split_once('-') {
        let a: u64 = a.trim().parse().map_err(|_| bad())?;
        let b: u64 = b.trim().parse().map_err(|_| bad())?;
        if a > b {
            return Err(bad());
        }
        if b - a >= MAX_SEEDS {
            return Err(too_many());
        }
        return Ok((a..=b).collect());
    }
    let list: Vec<u64> = s
        .split(',')
        .map(|x| x.trim().parse().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    if list.len() as u64 > MAX_SEEDS {
        return Err(too_many());
    }
    let distinct: BTreeSet<u64> = list.iter().copied().collect();
    if distinct.len() != list.len() {
        return Err(format!("`{s}`: a seed is listed twice"));
    }
    Ok(list)
}

fn is_label(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !s.starts_with('.')
}

/// A task of a sweep: parsed, with its file's text if it is a file (not a built-in name).
struct Resolved {
    task: Task,
    text: String,
    file: Option<String>,
}

/// A built-in name, else a file relative to the sweep file's directory `base`.
fn resolve_task(base: &Path, entry: &str) -> Result<Resolved, String> {
    let looks_like_path = entry.ends_with(".toml") || entry.contains('/');
    if !looks_like_path && let Some((name, text)) = builtin(entry) {
        let task = Task::parse(&PathBuf::from(format!("<built-in {name}>")), text)
            .map_err(|e| format!("task `{entry}`: {e}"))?;
        return Ok(Resolved {
            task,
            text: text.to_string(),
            file: None,
        });
    }
    let path = base.join(entry);
    if !path.is_file() {
        return Err(format!(
            "task `{entry}`: not a built-in task and no file {} (files are relative to the \
             sweep file's directory)",
            path.display()
        ));
    }
    let text = crate::spec::read_task_text(&path).map_err(|e| format!("task `{entry}`: {e}"))?;
    let task = Task::parse(&path, &text).map_err(|e| format!("task `{entry}`: {e}"))?;
    Ok(Resolved {
        task,
        file: Some(text.clone()),
        text,
    })
}

/// Applies the table's profile and overrides to a copy of the task's (or baseline's) settings,
/// as the run itself will: an override the run would refuse is refused here, before any run
/// starts. The error's span is the offending override's, if it is one.
fn check_settings(
    r: &Resolved,
    method: Method,
    profile: Option<&str>,
    examples: u64,
    demos: u64,
    set: &[Spanned<String>],
) -> Result<(), (Option<Range<usize>>, String)> {
    let paper = profile == Some("paper");
    let each = |f: &mut dyn FnMut(&str) -> Result<(), String>| {
        for o in set {
            f(o.get_ref()).map_err(|e| (Some(o.span()), format!("set `{}`: {e}", o.get_ref())))?;
        }
        Ok(())
    };
    let task_err = |e: String| (None, e);
    match method {
        Method::Ilg | Method::Rce => {
            let (mut t, quick): (Task, fn(&PlannerConfig) -> Vec<String>) = if method == Method::Ilg
            {
                (r.task.clone(), quick_profile)
            } else {
                let derived =
                    end_to_end_task(&r.task, &r.text, examples as usize, RceVariant::Plain)
                        .map_err(|e| task_err(format!("task `{}`: {e}", r.task.name)))?;
                let t = Task::parse(Path::new("<RCE end to end>"), &derived)
                    .map_err(|e| task_err(format!("task `{}`: {e}", r.task.name)))?;
                (t, rce_quick_profile)
            };
            let sets = if paper { Vec::new() } else { quick(&t.planner) };
            for s in &sets {
                t.apply_override(s).map_err(|e| task_err(e.to_string()))?;
            }
            each(&mut |o| t.apply_override(o).map_err(|e| e.to_string()))
        }
        Method::Bc => {
            let mut cfg = BcConfig {
                demos: demos as usize,
                ..BcConfig::default()
            };
            each(&mut |o| cfg.apply_override(o).map_err(|e| e.to_string()))?;
            cfg.validate().map_err(|e| task_err(e.to_string()))
        }
        Method::Hrm => {
            let mut cfg = HrmConfig::default();
            each(&mut |o| overrides::apply(&mut cfg, "hrm", o).map_err(|e| e.to_string()))
        }
        Method::Diffusion => {
            let mut cfg = DiffusionConfig::profile(profile.unwrap_or("cpu"))
                .map_err(|e| task_err(e.to_string()))?;
            cfg.demos = demos as usize;
            each(&mut |o| cfg.apply_override(o).map_err(|e| e.to_string()))?;
            cfg.validate().map_err(|e| task_err(e.to_string()))
        }
    }
}

/// The arguments of `ilg` that start run `name`.
#[allow(clippy::too_many_arguments)]
fn run_args(
    method: Method,
    task: &str,
    seed: u64,
    name: &str,
    profile: Option<&str>,
    examples: u64,
    demos: u64,
    t: &TableRaw,
) -> Vec<String> {
    let mut a: Vec<String> = match method {
        Method::Ilg => vec!["train".into()],
        Method::Rce => vec!["baseline".into(), "rce".into()],
        Method::Bc => vec!["baseline".into(), "bc".into()],
        Method::Hrm => vec!["baseline".into(), "hrm".into()],
        Method::Diffusion => vec!["baseline".into(), "diffusion".into()],
    };
    a.push(task.into());
    a.extend(["--seed".into(), seed.to_string(), "--quiet".into()]);
    a.extend(["--out".into(), name.into()]);
    if let Some(p) = profile {
        a.extend(["--profile".into(), p.into()]);
    }
    match method {
        Method::Rce => a.extend(["--examples".into(), examples.to_string()]),
        Method::Bc | Method::Diffusion => a.extend(["--demos".into(), demos.to_string()]),
        Method::Ilg | Method::Hrm => {}
    }
    if let Some(n) = &t.final_episodes {
        a.extend(["--final-episodes".into(), n.get_ref().to_string()]);
    }
    if let Some(n) = &t.eval_episodes {
        a.extend(["--eval-episodes".into(), n.get_ref().to_string()]);
    }
    for o in &t.set {
        a.extend(["--set".into(), o.get_ref().clone()]);
    }
    a
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRaw {
    sweep: Tables,
}

/// `[sweep]` (one table) or `[[sweep]]` (several).
struct Tables(Vec<TableRaw>);

impl<'de> Deserialize<'de> for Tables {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Tables;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a [sweep] table or [[sweep]] tables")
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Tables, A::Error> {
                let t = TableRaw::deserialize(de::value::MapAccessDeserializer::new(map))?;
                Ok(Tables(vec![t]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Tables, A::Error> {
                let v = Vec::<TableRaw>::deserialize(de::value::SeqAccessDeserializer::new(seq))?;
                Ok(Tables(v))
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TableRaw {
    tasks: Vec<Spanned<String>>,
    seeds: Spanned<String>,
    method: Spanned<String>,
    #[serde(default)]
    set: Vec<Spanned<String>>,
    profile: Option<Spanned<String>>,
    examples: Option<Spanned<u64>>,
    demos: Option<Spanned<u64>>,
    name: Option<Spanned<String>>,
    final_episodes: Option<Spanned<u32>>,
    eval_episodes: Option<Spanned<u32>>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan, String> {
        Plan::parse(Path::new("sweep.toml"), text).map_err(|e| e.to_string())
    }

    #[test]
    fn one_table_plans_a_run_per_task_and_seed_with_stable_names() {
        let p = plan(
            "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"3-4\"\nmethod = \"ilg\"\n\
             set = [\"planner.budget_steps=5000\"]\n",
        )
        .unwrap();
        let names: Vec<_> = p.runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            ["diagonalmaze3x3-ilg-seed3", "diagonalmaze3x3-ilg-seed4"]
        );
        assert_eq!(
            p.runs[0].args,
            [
                "train",
                "diagonal-maze-3x3",
                "--seed",
                "3",
                "--quiet",
                "--out",
                "diagonalmaze3x3-ilg-seed3",
                "--set",
                "planner.budget_steps=5000"
            ]
        );
        assert!(p.task_files.is_empty());
    }

    #[test]
    fn several_tables_several_methods() {
        let p = plan(
            "[[sweep]]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0,2\"\nmethod = \"bc\"\n\
             demos = 10\n[[sweep]]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\n\
             method = \"rce\"\nexamples = 1000\nprofile = \"paper\"\n",
        )
        .unwrap();
        let names: Vec<_> = p.runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "diagonalmaze3x3-bc10-seed0",
                "diagonalmaze3x3-bc10-seed2",
                "diagonalmaze3x3-rce1000-seed0"
            ]
        );
        assert_eq!(
            &p.runs[2].args[..3],
            ["baseline", "rce", "diagonal-maze-3x3"]
        );
        assert!(
            p.runs[2]
                .args
                .windows(2)
                .any(|w| w == ["--examples", "1000"])
        );
        assert!(
            p.runs[2]
                .args
                .windows(2)
                .any(|w| w == ["--profile", "paper"])
        );
    }

    #[test]
    fn mistakes_are_refused_with_line_and_field() {
        let cases = [
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"ilg\"\nsed = 1\n",
                "sed",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"4-1\"\nmethod = \"ilg\"\n",
                ":3:",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"dqn\"\n",
                "unknown method",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"diffusion\"\nprofile = \"quick\"\n",
                "use cpu or paper",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"diffusion\"\nset = [\"diffusion.horizon=6\"]\n",
                "divisible",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"diffusion\"\nexamples = 10\n",
                "does not apply",
            ),
            (
                "[sweep]\ntasks = [\"no-such-task\"]\nseeds = \"0\"\nmethod = \"ilg\"\n",
                ":2:",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"ilg\"\nset = [\"planner.nope=1\"]\n",
                ":5:",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"bc\"\nset = [\"bc.hidden=-3\"]\n",
                "bc.hidden",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"ilg\"\ndemos = 3\n",
                "does not apply",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"ilg\"\nname = \"../x\"\n",
                "name:",
            ),
            (
                "[[sweep]]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0\"\nmethod = \"ilg\"\n[[sweep]]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0-1\"\nmethod = \"ilg\"\n",
                "planned twice",
            ),
            (
                "[sweep]\ntasks = []\nseeds = \"0\"\nmethod = \"ilg\"\n",
                "empty",
            ),
            (
                "[sweep]\ntasks = [\"diagonal-maze-3x3\"]\nseeds = \"0-18446744073709551615\"\nmethod = \"ilg\"\n",
                "at most",
            ),
            ("sweep = []\n", "no [[sweep]]"),
            ("[other]\n", "sweep"),
        ];
        for (text, needle) in cases {
            let e = plan(text).expect_err(text);
            assert!(e.contains(needle), "{text}\n→ {e}\n(expected `{needle}`)");
        }
    }

    #[test]
    fn the_example_sweep_is_valid() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/sweep.toml");
        let p = Plan::from_file(&path).unwrap();
        assert_eq!(p.runs.len(), 12);
        assert_eq!(p.by_task().len(), 2);
    }

    #[test]
    fn task_files_are_relative_to_the_sweep_file_and_copied() {
        let dir = std::env::temp_dir().join(format!("ilg-sweep-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (_, text) = builtin("diagonal-maze-3x3").unwrap();
        let text = text.replacen("DiagonalMaze3x3", "MyMaze", 1);
        std::fs::write(dir.join("mine.toml"), &text).unwrap();
        let sweep = dir.join("sweep.toml");
        let p = Plan::parse(
            &sweep,
            "[sweep]\ntasks = [\"mine.toml\"]\nseeds = \"0\"\nmethod = \"ilg\"\n",
        )
        .unwrap();
        assert_eq!(p.runs[0].name, "mymaze-ilg-seed0");
        assert_eq!(p.runs[0].args[1], "tasks/mymaze.toml");
        assert_eq!(p.task_files[0].text, text);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
