//! A time-bounded fuzzer of what `ilg` reads: task files (parse, summary, maze building); the
//! files of a run directory (run.json, result.json, trace.jsonl, a checkpoint's state.json and
//! safetensors, policy.safetensors) through `Run::open`, an evaluation of what it opened,
//! `evaluate_saved` and `ilg trace`'s text; and the files of finished BC, Diffusion Policy and HRM runs
//! (policy.safetensors, run.json, task.toml, checksums.json) through their evaluation and
//! drawing, and of stopped ones through a resume. Checkpoint manifests, checksums.json and
//! result.json's policy checksum are rewritten to match each mutated file, so the damage reaches
//! the loaders instead of stopping at the checksum. Every case must end in a value or an error:
//! a panic is a finding (printed, its input saved), a case that runs past `--case-limit` seconds
//! is a hang (saved, exit 3).
//!
//!   cargo run --release -p ilg --example fuzz -- [--seconds 60] [--seed N]
//!       [--target all|tasks|runs|baselines] [--out DIR]
//!
//! (bench/fuzz/run.sh runs it under a memory limit.)
//! Prints one summary line per target and exits 1 if anything panicked.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use ilg::fuzz::{NEAR, copy_dir, damage, mutate_text};
use ilg::run::{Run, RunInfo};
use ilg::spec::Task;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Args {
    seconds: f64,
    seed: u64,
    target: String,
    out: PathBuf,
    case_limit: f64,
}

fn args() -> Args {
    let mut a = Args {
        seconds: 60.0,
        seed: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64),
        target: "all".into(),
        out: std::env::temp_dir().join(format!("ilg-fuzz-{}", std::process::id())),
        case_limit: 20.0,
    };
    let v: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < v.len() {
        let val = v.get(i + 1).cloned().unwrap_or_default();
        match v[i].as_str() {
            "--seconds" => a.seconds = val.parse().expect("--seconds takes a number"),
            "--seed" => a.seed = val.parse().expect("--seed takes an integer"),
            "--target" => a.target = val,
            "--out" => a.out = PathBuf::from(val),
            "--case-limit" => a.case_limit = val.parse().expect("--case-limit takes seconds"),
            other => panic!("unknown argument {other}"),
        }
        i += 2;
    }
    a
}

#[derive(Default)]
struct Tally {
    cases: u64,
    accepted: u64,
    rejected: u64,
    panics: u64,
}

/// Starts a thread that ends the process (exit 3) when one case runs longer than `limit`.
/// `started` holds the running case's start in milliseconds since `t0` (0: between cases).
fn watchdog(started: Arc<AtomicU64>, t0: Instant, limit: f64, what: Arc<std::sync::Mutex<String>>) {
    std::thread::spawn(move || {
        loop {
            std::thread::sleep(Duration::from_millis(200));
            let s = started.load(Ordering::SeqCst);
            if s > 0
                && (t0.elapsed().as_millis() as u64).saturating_sub(s) > (limit * 1000.0) as u64
            {
                eprintln!(
                    "HANG: a case ran past {limit} s: {}",
                    what.lock().map(|w| w.clone()).unwrap_or_default()
                );
                std::process::exit(3);
            }
        }
    });
}

/// Every task file under the repository's tasks/ and examples/ (their subfolders too: the
/// geometry variants, the Gymnasium tasks).
fn sources() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut out = Vec::new();
    let mut dirs = vec![root.join("tasks"), root.join("examples")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).expect("the repository's task files") {
            let p = e.expect("a directory entry").path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                let text = std::fs::read_to_string(&p).expect("readable");
                if text.contains("[ilg]") {
                    out.push((p.display().to_string(), text));
                }
            }
        }
    }
    // In a fixed order, so a seed gives the same cases.
    out.sort();
    out
}

fn fuzz_tasks(a: &Args, budget: Duration, guard: &Guard) -> Tally {
    let until = Instant::now() + budget;
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let srcs = sources();
    let mut t = Tally::default();
    while Instant::now() < until {
        let (name, src) = &srcs[rng.random_range(0..srcs.len())];
        let text = String::from_utf8_lossy(&mutate_text(src.as_bytes(), &mut rng)).into_owned();
        let input = a.out.join("task-input.toml");
        std::fs::write(&input, &text).expect("the fuzzer's directory is writable");
        t.cases += 1;
        let outcome = guard.case(
            format!(
                "task case {} (a mutation of {name}), saved as {}",
                t.cases,
                input.display()
            ),
            || match Task::parse(Path::new("fuzz.toml"), &text) {
                Err(e) => {
                    let shown = e.to_string();
                    assert!(
                        shown.contains("fuzz.toml"),
                        "an error without the file: {shown}"
                    );
                    false
                }
                Ok(task) => {
                    let _ = task.summary();
                    if matches!(task.env, Some(ilg::env::config::EnvSpec::PointMaze(_))) {
                        let _ = ilg::run::maze_task::MazeTask::new(&task);
                    }
                    true
                }
            },
        );
        match outcome {
            Some(true) => t.accepted += 1,
            Some(false) => t.rejected += 1,
            None => {
                t.panics += 1;
                save_finding(a, "task", t.cases, &[(input, text.into_bytes())]);
            }
        }
    }
    t
}

/// Runs cases under catch_unwind and the watchdog.
struct Guard {
    started: Arc<AtomicU64>,
    what: Arc<std::sync::Mutex<String>>,
    t0: Instant,
}

impl Guard {
    fn case<T>(&self, what: String, f: impl FnOnce() -> T) -> Option<T> {
        if let Ok(mut w) = self.what.lock() {
            *w = what.clone();
        }
        self.started
            .store(self.t0.elapsed().as_millis() as u64 + 1, Ordering::SeqCst);
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
        self.started.store(0, Ordering::SeqCst);
        match r {
            Ok(v) => Some(v),
            Err(_) => {
                eprintln!("PANIC in {what}");
                None
            }
        }
    }
}

fn save_finding(a: &Args, kind: &str, case: u64, files: &[(PathBuf, Vec<u8>)]) {
    let d = a.out.join(format!("finding-{kind}-{case}"));
    std::fs::create_dir_all(&d).ok();
    for (p, bytes) in files {
        let name = p
            .file_name()
            .map_or("input".into(), |n| n.to_string_lossy().into_owned());
        std::fs::write(d.join(name), bytes).ok();
    }
    eprintln!("  input saved in {}", d.display());
}

/// A finished run of NEAR (reached its final) in `dir`.
fn make_run(dir: &Path) {
    let task = Task::parse(Path::new("near.toml"), NEAR).expect("the fuzzer's task is valid");
    let info = RunInfo {
        header: ilg::run::RunHeader::now(0, &task, 0),
        overrides: vec![],
        planner: task.planner.clone(),
        learner: task.learner.clone(),
        kernels: String::new(),
        teacher: "simulated".into(),
        resumes: Vec::new(),
    };
    let mut run = Run::create(task, NEAR, info, dir).expect("a run directory");
    let r = run.run(5, |_| {}).expect("the fuzzer's run trains");
    assert!(r.path.is_some(), "the fuzzer's run reaches its final");
}

fn fuzz_runs(a: &Args, budget: Duration, guard: &Guard) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed ^ 0x5eed);
    let base = a.out.join("base");
    make_run(&base);
    let ckpt = ilg::run::latest_checkpoint(&base)
        .expect("readable")
        .expect("a checkpoint");
    let ckpt_name = ckpt
        .file_name()
        .expect("a name")
        .to_string_lossy()
        .into_owned();
    let files = [
        format!("checkpoints/{ckpt_name}/state.json"),
        format!("checkpoints/{ckpt_name}/learner.safetensors"),
        format!("checkpoints/{ckpt_name}/policies.safetensors"),
        "policy.safetensors".to_string(),
        "result.json".to_string(),
        "run.json".to_string(),
        "trace.jsonl".to_string(),
    ];
    let copy = a.out.join("case");
    std::fs::remove_dir_all(&copy).ok();
    copy_dir(&base, &copy).expect("the fuzzer's directory is writable");
    // The time is the cases', not the making of the run they damage.
    let until = Instant::now() + budget;
    let mut t = Tally::default();
    while Instant::now() < until {
        let f = &files[rng.random_range(0..files.len())];
        let (damaged, fixed) = damage(&base, &copy, f, &mut rng).expect("the copy is writable");
        t.cases += 1;
        let what = format!(
            "run case {}: {f} mutated, saved in {}",
            t.cases,
            copy.display()
        );
        let train = t.cases % 20 == 0;
        let outcome = guard.case(what, || {
            let mut ok = false;
            if let Ok(mut run) = Run::open(&copy) {
                ok = true;
                let _ = run.evaluate(2);
                // `ilg render`'s pick: the final policy, and each edge as it is now.
                for e in std::iter::once(None).chain((0..run.task.ilg.edges.len()).map(Some)) {
                    if let Ok((p, _)) = run.shown_policy(e) {
                        drop(run.policy_rollouts(&p, 1));
                    }
                }
                if train {
                    let _ = run.step();
                }
            }
            if let Ok(Some(_)) = ilg::run::evaluate_saved(&copy, 2) {
                ok = true;
            }
            // `ilg trace`: every record and the outcome drawn by name.
            if let Ok(t) = ilg::run::read_trace(&copy) {
                ok = true;
                drop(t.text(&copy, false));
            }
            ok
        });
        match outcome {
            Some(true) => t.accepted += 1,
            Some(false) => t.rejected += 1,
            None => {
                t.panics += 1;
                save_finding(a, "run", t.cases, &[(copy.join(f), damaged.clone())]);
            }
        }
        // Back to the intact run for the next case.
        if train {
            std::fs::remove_dir_all(&copy).ok();
            copy_dir(&base, &copy).expect("the fuzzer's directory is writable");
        } else {
            std::fs::copy(base.join(f), copy.join(f)).expect("restored");
            for p in fixed {
                let rel = p
                    .strip_prefix(&copy)
                    .expect("inside the copy")
                    .to_path_buf();
                std::fs::copy(base.join(rel), &p).expect("restored");
            }
        }
    }
    t
}

/// Damaged copies of finished BC, Diffusion Policy and HRM runs, each evaluated and drawn from
/// its saved policy, and of stopped Diffusion Policy and HRM runs, each resumed to its end
/// ([`ilg::fuzz::baseline_runs`]).
fn fuzz_baselines(a: &Args, budget: Duration, guard: &Guard) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed ^ 0xba5e);
    let runs = ilg::fuzz::baseline_runs(&a.out.join("baselines")).expect("the fuzzer's runs");
    let copy = a.out.join("baseline-case");
    let until = Instant::now() + budget;
    let mut t = Tally::default();
    while Instant::now() < until {
        // One case in four resumes a stopped run.
        let resume = rng.random_range(0..4) == 0;
        let (base, files) = if resume {
            let b = &runs.stopped[rng.random_range(0..runs.stopped.len())];
            (b, &ilg::fuzz::RESUME_FILES[..])
        } else {
            let b = &runs.finished[rng.random_range(0..runs.finished.len())];
            (b, &ilg::fuzz::BASELINE_FILES[..])
        };
        let f = files[rng.random_range(0..files.len())];
        std::fs::remove_dir_all(&copy).ok();
        copy_dir(base, &copy).expect("the fuzzer's directory is writable");
        let (damaged, _) = damage(base, &copy, f, &mut rng).expect("the copy is writable");
        t.cases += 1;
        let what = format!(
            "baseline case {}: {f} of {} mutated{}, saved in {}",
            t.cases,
            base.display(),
            if resume { ", resumed" } else { "" },
            copy.display()
        );
        let outcome = guard.case(what, || {
            if resume {
                return ilg::fuzz::resume_baseline(&copy).is_ok();
            }
            let ok = ilg::baseline::evaluate_saved_baseline(&copy, 2).is_ok();
            let _ = ilg::baseline::baseline_rollouts(&copy, 2);
            ok
        });
        match outcome {
            Some(true) => t.accepted += 1,
            Some(false) => t.rejected += 1,
            None => {
                t.panics += 1;
                save_finding(a, "baseline", t.cases, &[(copy.join(f), damaged.clone())]);
            }
        }
    }
    t
}

fn main() {
    let a = args();
    std::fs::remove_dir_all(&a.out).ok();
    std::fs::create_dir_all(&a.out).expect("the fuzzer's directory");
    println!(
        "fuzz: seed {}, {} s per target, case limit {} s, inputs in {}",
        a.seed,
        a.seconds,
        a.case_limit,
        a.out.display()
    );
    let t0 = Instant::now();
    let guard = Guard {
        started: Arc::new(AtomicU64::new(0)),
        what: Arc::new(std::sync::Mutex::new(String::new())),
        t0,
    };
    watchdog(guard.started.clone(), t0, a.case_limit, guard.what.clone());
    // Findings print their own one-line report; the panic messages of the cases go to stderr.
    let mut panics = 0;
    for target in ["tasks", "runs", "baselines"] {
        if a.target != "all" && a.target != target {
            continue;
        }
        let budget = Duration::from_secs_f64(a.seconds);
        let t = match target {
            "tasks" => fuzz_tasks(&a, budget, &guard),
            "runs" => fuzz_runs(&a, budget, &guard),
            _ => fuzz_baselines(&a, budget, &guard),
        };
        panics += t.panics;
        println!(
            "fuzz {target}: {} cases ({} accepted, {} rejected with an error), panics {}, hangs 0",
            t.cases, t.accepted, t.rejected, t.panics
        );
    }
    if panics > 0 {
        std::process::exit(1);
    }
}
