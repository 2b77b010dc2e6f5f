//! `ilg sweep SPEC --out DIR`: every (task, method, seed) of a sweep file as a run directory
//! under DIR, on one of three backends; and `ilg sweep-one DIR K`, what every backend's worker
//! runs: start, resume or skip run K of DIR's plan.
//!
//! DIR holds `sweep.json` (the plan), `tasks/` (copies of the task files), `logs/<run>.log`
//! (each run's output) and the run directories; at the end `table.md` and one `<task>.svg` of
//! learning curves per task. Only DIR (and the `ilg` executable) must be visible to workers.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use anyhow::{Context, Result};
use ilg::run::{RunError, write_atomic};
use ilg::sweep::{Plan, PlannedRun, SweepError};
use indicatif::{ProgressBar, ProgressStyle};

use crate::commands::children::run_children;
use serde::{Deserialize, Serialize};

/// The plan's file in a sweep directory.
const PLAN_FILE: &str = "sweep.json";

/// The Ray driver, shipped inside the binary like the Gymnasium bridge.
const RAY_DRIVER: &str = include_str!("../../../../python/ilg_ray.py");

/// Where a sweep's runs execute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// Child processes on this machine, --jobs at a time (one per core by default).
    Local,
    /// One Ray task per run (num_cpus=1) on a Ray cluster: --address joins one, else a local
    /// one is started and stopped. Needs `scripts/setup-ray` (or ILG_RAY_PYTHON).
    Ray,
    /// A Slurm job array (one index per run), submitted with sbatch if it exists.
    Slurm,
}

/// One run's outcome, printed by `ilg sweep-one` as its last stdout line (JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Outcome {
    index: usize,
    name: String,
    /// "finished" (trained or continued to its end now), "skipped" (finished before), "failed".
    status: String,
    detail: String,
    wall_s: f64,
}

/// `ilg sweep`.
pub fn sweep(
    spec: &Path,
    out: &Path,
    backend: Backend,
    address: Option<&str>,
    jobs: Option<usize>,
) -> Result<ExitCode> {
    let plan = Plan::from_file(spec).map_err(|e| match e {
        SweepError::Read(m) => anyhow::anyhow!(m),
        SweepError::Invalid(errors) => anyhow::Error::new(RunError::Spec(errors)),
    })?;
    anyhow::ensure!(
        address.is_none() || backend == Backend::Ray,
        "--address is for --backend ray"
    );
    std::fs::create_dir_all(out).with_context(|| format!("making {}", out.display()))?;
    let dir = out
        .canonicalize()
        .with_context(|| format!("finding {}", out.display()))?;
    // One `ilg sweep` per directory at a time (each run also locks its own directory).
    let _lock = ilg::run::dir::lock(&dir)
        .map_err(|e| anyhow::anyhow!("{e} (another `ilg sweep` is using {})", dir.display()))?;
    write_plan(&dir, &plan)?;
    std::fs::create_dir_all(dir.join("logs"))?;
    let exe = std::env::current_exe().context("finding the ilg executable")?;
    let throttle = jobs;
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    eprintln!(
        "sweep {}: {} runs in {} ({} backend)",
        spec.display(),
        plan.runs.len(),
        dir.display(),
        format!("{backend:?}").to_lowercase()
    );
    let started = Instant::now();
    let outcomes = match backend {
        Backend::Local => local(&exe, &dir, &plan, jobs)?,
        Backend::Ray => ray(&exe, &dir, &plan, address, jobs)?,
        Backend::Slurm => return slurm(&exe, &dir, &plan, throttle),
    };
    let failed: Vec<&Outcome> = outcomes.iter().filter(|o| o.status == "failed").collect();
    let missing = plan.runs.len() - outcomes.len();
    println!(
        "sweep: {} runs, {} finished now, {} skipped (finished before), {} failed{}; {:.0} s",
        plan.runs.len(),
        outcomes.iter().filter(|o| o.status == "finished").count(),
        outcomes.iter().filter(|o| o.status == "skipped").count(),
        failed.len(),
        if missing > 0 {
            format!(", {missing} without an answer from the backend")
        } else {
            String::new()
        },
        started.elapsed().as_secs_f64()
    );
    for o in &failed {
        println!("  failed: {} ({})", o.name, o.detail);
    }
    report(&dir, &plan)?;
    Ok(if failed.is_empty() && missing == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// Writes DIR/sweep.json and the task copies, or checks them against an earlier `ilg sweep` of
/// the same directory: a directory holds one sweep.
fn write_plan(dir: &Path, plan: &Plan) -> Result<()> {
    let path = dir.join(PLAN_FILE);
    if path.exists() {
        let old: Plan = read_plan(dir)?;
        if old != *plan {
            let what = match old.runs.iter().zip(&plan.runs).find(|(a, b)| a != b) {
                Some((a, b)) => format!("run `{}` there, `{}` here", a.name, b.name),
                None if old.runs.len() != plan.runs.len() => {
                    format!("{} runs there, {} here", old.runs.len(), plan.runs.len())
                }
                None => "the task files differ".into(),
            };
            anyhow::bail!(
                "{} holds another sweep ({what}): re-run the sweep file that made it, or choose \
                 another --out",
                dir.display()
            );
        }
    }
    for f in &plan.task_files {
        let p = dir.join(&f.path);
        std::fs::create_dir_all(p.parent().expect("invariant: tasks/NAME.toml"))?;
        write_atomic(&p, f.text.as_bytes())?;
    }
    let json = serde_json::to_vec_pretty(plan)?;
    write_atomic(&path, &json)?;
    Ok(())
}

/// The plan of `dir` if it is a sweep directory (it holds sweep.json), else None.
pub(crate) fn plan_of(dir: &Path) -> Result<Option<Plan>> {
    if dir.join(PLAN_FILE).is_file() {
        read_plan(dir).map(Some)
    } else {
        Ok(None)
    }
}

fn read_plan(dir: &Path) -> Result<Plan> {
    let path = dir.join(PLAN_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading {} (is this a sweep directory?)", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: damaged plan", path.display()))
}

fn bar(n: usize) -> ProgressBar {
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template("sweep [{bar:30}] {pos}/{len} runs, {elapsed} | {msg}")
            .expect("invariant: valid template")
            .progress_chars("=> "),
    );
    bar
}

fn show(bar: &ProgressBar, o: &Outcome) {
    bar.inc(1);
    // (The bar's state is locked inside `suspend`: read it before.)
    let (done, all) = (bar.position(), bar.length().unwrap_or(0));
    bar.suspend(|| {
        println!(
            "[{done}/{all}] {}: {} ({:.0} s){}",
            o.name,
            o.status,
            o.wall_s,
            if o.detail.is_empty() {
                String::new()
            } else {
                format!(": {}", o.detail)
            }
        )
    });
}

/// `--backend local`: `ilg sweep-one DIR K` child processes, `jobs` at a time.
fn local(exe: &Path, dir: &Path, plan: &Plan, jobs: usize) -> Result<Vec<Outcome>> {
    let bar = bar(plan.runs.len());
    let commands = (0..plan.runs.len()).map(|k| {
        let mut cmd = Command::new(exe);
        cmd.arg("sweep-one").arg(dir).arg(k.to_string());
        die_with_parent(&mut cmd);
        (k, cmd)
    });
    let mut outcomes = Vec::new();
    run_children(
        jobs,
        commands,
        |_| {},
        |k, out| {
            let o =
                parse_outcome(&String::from_utf8_lossy(&out.stdout)).unwrap_or_else(|| Outcome {
                    index: k,
                    name: plan.runs[k].name.clone(),
                    status: "failed".into(),
                    detail: format!("its worker stopped without an answer ({})", out.status),
                    wall_s: 0.0,
                });
            show(&bar, &o);
            outcomes.push(o);
            Ok(())
        },
    )?;
    bar.finish_and_clear();
    Ok(outcomes)
}

fn parse_outcome(stdout: &str) -> Option<Outcome> {
    stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Outcome>(l.trim()).ok())
}

/// The Python that runs the Ray driver: ILG_RAY_PYTHON, else the venv `scripts/setup-ray` makes
/// (`target/ray-venv`, found next to this executable's target directory), else `python3`.
fn ray_python(exe: &Path) -> PathBuf {
    if let Some(p) = std::env::var_os("ILG_RAY_PYTHON") {
        return PathBuf::from(p);
    }
    // target/release/ilg → target/ray-venv/bin/python.
    if let Some(target) = exe.parent().and_then(Path::parent) {
        let p = target.join("ray-venv/bin/python");
        if p.exists() {
            return p;
        }
    }
    PathBuf::from("python3")
}

/// `--backend ray`: the shipped driver submits one Ray task per run and prints each outcome as
/// it arrives.
fn ray(
    exe: &Path,
    dir: &Path,
    plan: &Plan,
    address: Option<&str>,
    jobs: usize,
) -> Result<Vec<Outcome>> {
    let python = ray_python(exe);
    let script = dir.join(".ilg_ray.py");
    write_atomic(&script, RAY_DRIVER.as_bytes())?;
    let mut cmd = Command::new(&python);
    cmd.arg(&script)
        .arg("--ilg")
        .arg(exe)
        .arg("--dir")
        .arg(dir)
        .args(["--runs", &plan.runs.len().to_string()])
        .args(["--num-cpus", &jobs.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(a) = address {
        cmd.args(["--address", a]);
    }
    die_with_parent(&mut cmd);
    let mut child = cmd.spawn().with_context(|| {
        format!(
            "starting the Ray driver with {} (run scripts/setup-ray, or set ILG_RAY_PYTHON to a \
             Python with ray)",
            python.display()
        )
    })?;
    // The driver's stderr (Ray's own chatter) goes to a log; its last lines explain a failure.
    let log_path = dir.join("logs/ray-driver.log");
    let mut log = std::fs::File::create(&log_path)?;
    let mut err = child.stderr.take().expect("invariant: piped");
    let copier = std::thread::spawn(move || std::io::copy(&mut err, &mut log));
    let bar = bar(plan.runs.len());
    let mut outcomes = Vec::new();
    let stdout = child.stdout.take().expect("invariant: piped");
    for line in BufReader::new(stdout).lines() {
        let line = line?;
        if let Ok(o) = serde_json::from_str::<Outcome>(line.trim()) {
            show(&bar, &o);
            outcomes.push(o);
        }
    }
    bar.finish_and_clear();
    let status = child.wait()?;
    let _ = copier.join();
    if !status.success() {
        let text = std::fs::read_to_string(&log_path).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(8).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        anyhow::bail!(
            "the Ray driver failed ({status}); the end of {}:\n{}",
            log_path.display(),
            tail.join("\n")
        );
    }
    Ok(outcomes)
}

/// Single-quotes `s` for a POSIX shell.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The sbatch script of a sweep: one array index per run, each `ilg sweep-one DIR $INDEX`.
pub(crate) fn sbatch_script(exe: &Path, dir: &Path, runs: usize, jobs: Option<usize>) -> String {
    let throttle = jobs.map_or(String::new(), |j| format!("%{j}"));
    let logs = dir.join("logs");
    format!(
        "#!/bin/bash\n\
         #SBATCH --job-name=ilg-sweep\n\
         #SBATCH --array=0-{last}{throttle}\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={logs}/slurm-%A_%a.out\n\
         # Written by `ilg sweep --backend slurm`: array index K starts, resumes or skips run K\n\
         # of {plan} (its output in {logs}/<run>.log), so submitting this script again\n\
         # continues the sweep. Afterwards: `ilg sweep SPEC --out DIR` (local backend) skips the\n\
         # finished runs and writes the table and the figures.\n\
         set -euo pipefail\n\
         exec {exe} sweep-one {dir} \"$SLURM_ARRAY_TASK_ID\"\n",
        last = runs.saturating_sub(1),
        logs = logs.display(),
        plan = dir.join(PLAN_FILE).display(),
        exe = sh_quote(&exe.display().to_string()),
        dir = sh_quote(&dir.display().to_string()),
    )
}

/// `--backend slurm`: writes DIR/sweep.sbatch (at most `throttle` indices at once, if given)
/// and submits it if sbatch exists.
fn slurm(exe: &Path, dir: &Path, plan: &Plan, throttle: Option<usize>) -> Result<ExitCode> {
    let script = dir.join("sweep.sbatch");
    let text = sbatch_script(exe, dir, plan.runs.len(), throttle);
    write_atomic(&script, text.as_bytes())?;
    let submitted = Command::new("sbatch").arg(&script).output();
    match submitted {
        Ok(o) if o.status.success() => {
            print!("{}", String::from_utf8_lossy(&o.stdout));
            println!(
                "submitted {} ({} array indices); when they are done, `ilg sweep` with the \
                 default backend writes the table and figures",
                script.display(),
                plan.runs.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        Ok(o) => anyhow::bail!(
            "sbatch {} failed ({}): {}",
            script.display(),
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(_) => {
            println!(
                "wrote {} ({} array indices); no sbatch on this machine: submit it with `sbatch \
                 {}` on the cluster",
                script.display(),
                plan.runs.len(),
                script.display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The sweep's table (DIR/table.md, printed) and one learning-curve figure per task.
fn report(dir: &Path, plan: &Plan) -> Result<()> {
    let done: Vec<&PlannedRun> = plan
        .runs
        .iter()
        .filter(|r| dir.join(&r.name).join("result.json").exists())
        .collect();
    if done.is_empty() {
        return Ok(());
    }
    let rows = done
        .iter()
        .map(|r| {
            let d = dir.join(&r.name);
            ilg::report::table::summarise(&d)
                .with_context(|| format!("reading run {}", d.display()))
        })
        .collect::<Result<Vec<_>>>()?;
    let table = ilg::report::table::markdown(&rows);
    write_atomic(&dir.join("table.md"), table.as_bytes())?;
    print!("{table}");
    for (task, runs) in plan.by_task() {
        let curves = runs
            .iter()
            .filter(|r| dir.join(&r.name).join("result.json").exists())
            .map(|r| ilg::report::plot::run_curve(&dir.join(&r.name)))
            .collect::<Result<Vec<_>, _>>()?;
        // BC and Diffusion Policy train offline: level lines beside the curves of the others,
        // no figure of their own.
        if curves.iter().all(|c| c.offline) {
            continue;
        }
        let (groups, _) = ilg::report::plot::group_curves(curves);
        let svg = ilg::report::plot::curves_svg(&groups, &format!("Whole-task success: {task}"))?;
        let path = dir.join(format!("{}.svg", task.to_lowercase()));
        write_atomic(&path, svg.as_bytes())?;
        println!("wrote {}", path.display());
    }
    println!("wrote {}", dir.join("table.md").display());
    Ok(())
}

/// `ilg sweep-one DIR K`: starts run K of DIR's plan, resumes it, or skips it if finished; its
/// output goes to DIR/logs/<run>.log; the last stdout line is the outcome as JSON.
pub fn sweep_one(dir: &Path, index: usize) -> Result<ExitCode> {
    // A worker whose parent (the sweep, a Ray worker) dies goes with it, and its run too.
    set_die_with_parent();
    let plan = read_plan(dir)?;
    let run = plan.runs.get(index).with_context(|| {
        format!(
            "{}: the plan has {} runs (0 to {}), not {index}",
            dir.join(PLAN_FILE).display(),
            plan.runs.len(),
            plan.runs.len().saturating_sub(1)
        )
    })?;
    let started = Instant::now();
    let outcome = |status: &str, detail: String| Outcome {
        index,
        name: run.name.clone(),
        status: status.into(),
        detail,
        wall_s: started.elapsed().as_secs_f64(),
    };
    let o = match one(dir, run) {
        Ok(None) => outcome("skipped", String::new()),
        Ok(Some(detail)) => outcome("finished", detail),
        Err(e) => outcome("failed", format!("{e:#}")),
    };
    println!("{}", serde_json::to_string(&o)?);
    Ok(if o.status == "failed" {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}

/// Runs `run` to its end: `None` if it had finished before, else its summary line.
fn one(dir: &Path, run: &PlannedRun) -> Result<Option<String>> {
    let rd = dir.join(&run.name);
    if rd.join("result.json").exists() {
        return Ok(None);
    }
    let args: Vec<String> = if rd.join("run.json").exists() {
        let mut a = vec!["resume".to_string(), run.name.clone(), "--quiet".into()];
        if let Some(i) = run.args.iter().position(|a| a == "--final-episodes") {
            a.extend(run.args[i..i + 2].iter().cloned());
        }
        a
    } else {
        clear_unborn(&rd)?;
        run.args.clone()
    };
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let log_path = logs.join(format!("{}.log", run.name));
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    writeln!(log, "$ ilg {}", args.join(" "))?;
    let from = log.metadata()?.len() as usize;
    let exe = std::env::current_exe().context("finding the ilg executable")?;
    let mut cmd = Command::new(exe);
    cmd.args(&args)
        .current_dir(dir)
        .stdout(log.try_clone()?)
        .stderr(log.try_clone()?);
    die_with_parent(&mut cmd);
    let status = cmd
        .status()
        .with_context(|| format!("starting `ilg {}`", args.join(" ")))?;
    // This attempt's summary: its line naming the success, else its last line.
    let text = std::fs::read_to_string(&log_path).unwrap_or_default();
    let mine = text.get(from..).unwrap_or("");
    let lines = || mine.lines().rev().filter(|l| !l.trim().is_empty());
    let last = lines()
        .find(|l| l.contains("success"))
        .or_else(|| lines().next())
        .unwrap_or("");
    if !status.success() {
        anyhow::bail!("`ilg {}` failed ({status}): {last}", args.join(" "));
    }
    anyhow::ensure!(
        rd.join("result.json").exists(),
        "`ilg {}` ended without a result.json in {}",
        args.join(" "),
        rd.display()
    );
    Ok(Some(last.to_string()))
}

/// A run directory without run.json was killed while being made (it holds at most its lock,
/// task.toml and empty subdirectories): those are removed so the run starts afresh. Anything
/// else in it is not this sweep's to delete.
fn clear_unborn(rd: &Path) -> Result<()> {
    if !rd.exists() {
        return Ok(());
    }
    let mut leftovers = Vec::new();
    for e in std::fs::read_dir(rd)? {
        let e = e?;
        let p = e.path();
        let name = e.file_name();
        let empty_dir = p.is_dir() && std::fs::read_dir(&p)?.next().is_none();
        if name == "task.toml" || name == ilg::run::dir::LOCK_FILE || empty_dir {
            leftovers.push(p);
        } else {
            anyhow::bail!(
                "{} holds {} but no run.json: not a run this sweep can continue; move it away",
                rd.display(),
                p.display()
            );
        }
    }
    // Another worker may be making it right now: its lock says so.
    let _lock = ilg::run::dir::lock(rd)?;
    for p in leftovers {
        if p.is_dir() {
            std::fs::remove_dir(&p)?;
        } else if p.file_name() != Some(std::ffi::OsStr::new(ilg::run::dir::LOCK_FILE)) {
            std::fs::remove_file(&p)?;
        }
    }
    Ok(())
}

/// Makes `cmd`'s process receive SIGKILL when this one dies (Linux), so a killed sweep leaves
/// no run behind holding a lock; elsewhere a no-op.
fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl and getppid are async-signal-safe; the closure allocates nothing.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

/// The same for this process (a worker started by a backend).
fn set_die_with_parent() {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a signal for this process.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
    }
}
