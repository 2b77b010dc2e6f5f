//! The `ilg` command end to end: exit codes, messages, the dry-run trace.

use std::path::PathBuf;
use std::process::{Command, Output};

fn ilg(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("runs")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn text(o: &[u8]) -> String {
    String::from_utf8_lossy(o).into_owned()
}

/// A run's metrics.csv rows without the wall-time column (the 15 columns before it).
fn metrics_but_time(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').take(15).collect::<Vec<_>>().join(","))
        .collect()
}

/// A run's result.json without `wall_s`.
fn result_but_wall(dir: &std::path::Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("wall_s");
    v
}

#[test]
fn check_passes_on_all_nine_task_files() {
    let mut n = 0;
    for entry in std::fs::read_dir(root().join("tasks")).unwrap() {
        let path = entry.unwrap().path();
        let o = ilg(&["check", path.to_str().unwrap()]);
        assert!(
            o.status.success(),
            "{}: {}",
            path.display(),
            text(&o.stderr)
        );
        let out = text(&o.stdout);
        assert!(out.starts_with("ok: "), "{out}");
        assert!(out.contains("diameter"), "{out}");
        n += 1;
    }
    assert_eq!(n, 9);
}

#[test]
fn check_summarises_the_graph() {
    let o = ilg(&["check", "stack-choice-outwardview"]);
    let out = text(&o.stdout);
    assert!(
        out.contains("vertices  4: start (source), grasp A, grasp B, stack (final)"),
        "{out}"
    );
    assert!(out.contains("paths     2 source->final"), "{out}");
    assert!(out.contains("start -> grasp A -> stack"), "{out}");
    assert!(out.contains("start -> grasp B -> stack"), "{out}");
    assert!(out.contains("diameter  2"), "{out}");
}

#[test]
fn check_reports_errors_with_file_and_line_and_exits_2() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let good = std::fs::read_to_string(root().join("tasks/diagonal-maze-3x3.toml")).unwrap();
    std::fs::write(&bad, good.replacen("to = \"G\"", "to = \"H\"", 1)).unwrap();
    let o = ilg(&["check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o.stderr);
    let line = good.lines().position(|l| l == "to = \"G\"").unwrap() + 1;
    assert!(
        err.contains(&format!(
            "bad.toml:{line}:6: edge `to` names unknown vertex \"H\""
        )),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_missing_file_or_unknown_task_exits_2() {
    let o = ilg(&["check", "no/such/task.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("no/such/task.toml"));
    let o = ilg(&["check", "diagonal-maze-4x4"]);
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o.stderr);
    assert!(
        err.contains("diagonal-maze-4x4") && err.contains("diagonal-maze-3x3"),
        "{err}"
    );
}

#[test]
fn plan_simulate_prints_the_figure4_trace() {
    let o = ilg(&[
        "plan",
        "stack-choice-outwardview",
        "--simulate",
        "examples/stack-choice-figure4.script.toml",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    let chosen: Vec<&str> = out
        .lines()
        .filter(|l| l.starts_with("interval"))
        .map(|l| {
            l.split("edge ")
                .nth(1)
                .unwrap()
                .split("  estimate")
                .next()
                .unwrap()
        })
        .collect();
    let (sa, sb, ast) = ("start -> grasp A", "start -> grasp B", "grasp A -> stack");
    assert_eq!(chosen, vec![sa, sb, sa, sb, sa, ast, ast, ast]);
    assert!(
        out.contains("scores    start -> grasp B = 96 | grasp A -> stack = 101"),
        "{out}"
    );
    assert!(out.contains("stopped after 8 intervals"), "{out}");
    assert!(
        out.contains("final \"stack\" reached with estimate 0.860 > success_threshold 0.8"),
        "{out}"
    );
    assert!(
        out.contains("path: start -> grasp A -> stack (estimate 0.860)"),
        "{out}"
    );
}

#[test]
fn plan_json_gives_one_record_per_interval_then_the_outcome() {
    let o = ilg(&[
        "plan",
        "stack-choice-outwardview",
        "--simulate",
        "examples/stack-choice-figure4.script.toml",
        "--json",
    ]);
    assert!(o.status.success());
    let lines: Vec<serde_json::Value> = text(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 9);
    assert_eq!(lines[7]["estimate"], 0.86);
    assert_eq!(lines[8]["stop"]["reason"], "final_reached");
}

#[test]
fn a_script_naming_a_missing_edge_is_an_error_with_its_line() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-script-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = dir.join("s.toml");
    std::fs::write(
        &s,
        "[[edge]]\nfrom = \"grasp B\"\nto = \"grasp A\"\nestimates = [0.5]\n",
    )
    .unwrap();
    let o = ilg(&[
        "plan",
        "stack-choice-outwardview",
        "--simulate",
        s.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o.stderr);
    assert!(
        err.contains("s.toml:2:") && err.contains("no edge \"grasp B\" -> \"grasp A\""),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn env_replay_passes_on_both_fixtures() {
    for f in ["A1_diagonal3x3_s0.6.json", "A2_umaze_s1.json"] {
        let path = root().join("crates/ilg/tests/data/pointmaze").join(f);
        let o = ilg(&["env", "replay", path.to_str().unwrap()]);
        assert!(o.status.success(), "{f}: {}", text(&o.stdout));
        let out = text(&o.stdout);
        assert_eq!(out.matches(" ok\n").count(), 4, "{out}");
    }
}

/// An episode recorded on a random map (`python/record_point_maze.py --seed 10`, map 1, its
/// episode 1) where MuJoCo's solver stops at its tolerance at a resting contact: 1.5e-10 per
/// step. `ilg env replay` still fails it (the criterion is 1e-12) and says what such a
/// deviation is.
#[test]
fn env_replay_names_a_deviation_at_mujocos_solver_accuracy() {
    let path = root().join("crates/ilg/tests/data/pointmaze/resting_contact_seed10.json");
    let o = ilg(&["env", "replay", path.to_str().unwrap()]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("per-step (re-synced) max 1.504e-10")
            && out.contains("note: episodes [0] deviate by at most 1e-9 per step")
            && out.contains("Newton solver"),
        "{out}"
    );
}

#[test]
fn render_draws_walls_landmarks_and_trajectories() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rollouts = dir.join("r.json");
    std::fs::write(
        &rollouts,
        "[[[-3.6, -3.6, 0, 0], [-3.0, -3.6, 0, 0], [-2.4, -3.0, 0, 0]]]",
    )
    .unwrap();
    let svg = dir.join("m.svg");
    let o = ilg(&[
        "render",
        "diagonal-maze-3x3",
        "-o",
        svg.to_str().unwrap(),
        "--rollouts",
        rollouts.to_str().unwrap(),
        "--demos",
        "2",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("3 trajectories"));
    let s = std::fs::read_to_string(&svg).unwrap();
    assert!(s.starts_with("<svg"), "{}", &s[..50]);
    for name in ["S", "1", "G"] {
        assert!(
            s.contains(&format!(">\n{name}\n</text>")),
            "landmark label {name}"
        );
    }
    // One background plus one rectangle per wall cell: 19x19 cells minus 7 rooms of 25 cells
    // and 8 doors.
    assert_eq!(s.matches("<rect").count(), 1 + 19 * 19 - 7 * 25 - 8);
    assert_eq!(
        s.matches("<polyline").count(),
        3 + 2,
        "3 trajectories + 2 ILG edges"
    );
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "[[[1.0]]]").unwrap();
    let o = ilg(&[
        "render",
        "diagonal-maze-3x3",
        "-o",
        svg.to_str().unwrap(),
        "--rollouts",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("rollout 0, step 0"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A run still learning its first edge is drawn through that edge as it is now; `--edge`
/// picks an edge by name and refuses edges that are unknown or not trained yet, and tasks.
#[test]
fn render_draws_an_edge_that_is_still_being_learned() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-render-edge-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let d = dir.to_str().unwrap();
    let o = ilg(&[
        "train",
        "diagonal-maze-3x3",
        "--out",
        d,
        "--quiet",
        "--threads",
        "1",
        "--final-episodes",
        "0",
        "--set",
        "planner.interval_length=1500",
        "--set",
        "planner.budget_steps=1600",
        "--set",
        "learner.hidden=16",
        "--set",
        "learner.random_steps=500",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let svg = dir.join("edge.svg");
    let s = svg.to_str().unwrap();
    let o = ilg(&["render", d, "-o", s, "--policy-rollouts", "2"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("drawing 2 rollouts of edge S -> 1 after 1 interval (")
            && out.contains("(2 trajectories)"),
        "{out}"
    );
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(
        picture.matches("<polyline").count(),
        2 + 2,
        "2 rollouts + 2 ILG edges"
    );
    let o = ilg(&[
        "render",
        d,
        "-o",
        s,
        "--edge",
        "S->1",
        "--policy-rollouts",
        "1",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("(1 trajectories)"),
        "{}",
        text(&o.stdout)
    );
    for (args, says) in [
        (
            vec!["render", d, "-o", s, "--edge", "1 -> G"],
            "edge 1 -> G has not been trained yet",
        ),
        (
            vec!["render", d, "-o", s, "--edge", "S -> 2"],
            "its edges: S -> 1, 1 -> G",
        ),
        (
            vec!["render", "diagonal-maze-3x3", "-o", s, "--edge", "S -> 1"],
            "give its run directory",
        ),
    ] {
        let o = ilg(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(
            text(&o.stderr).contains(says),
            "{args:?}: {}",
            text(&o.stderr)
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_train_process_resumes_to_the_same_result() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-kill-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let args = |out: &PathBuf| -> Vec<String> {
        [
            "train",
            "examples/two-rooms.toml",
            "--seed",
            "3",
            "--set",
            "planner.interval_length=1500",
            "--set",
            "planner.budget_steps=12000",
            "--set",
            "learner.hidden=16",
            "--set",
            "learner.random_steps=500",
            "--final-episodes",
            "50",
            "--quiet",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let whole = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(args(&a))
        .current_dir(root())
        .output()
        .unwrap();
    assert!(whole.status.success(), "{}", text(&whole.stderr));
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(args(&b))
        .current_dir(root())
        .spawn()
        .unwrap();
    let first = b.join("checkpoints/ckpt-000001");
    let t0 = std::time::Instant::now();
    while !first.exists() && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().ok();
    child.wait().unwrap();
    assert!(
        first.exists() || b.join("checkpoints/ckpt-000002").exists(),
        "a checkpoint was written"
    );
    let resumed = ilg(&[
        "resume",
        b.to_str().unwrap(),
        "--quiet",
        "--final-episodes",
        "50",
        "--threads",
        "1",
    ]);
    assert!(resumed.status.success(), "{}", text(&resumed.stderr));
    assert_eq!(
        metrics_but_time(&a),
        metrics_but_time(&b),
        "metrics other than wall time agree"
    );
    assert_eq!(result_but_wall(&a), result_but_wall(&b));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn training_a_task_that_cannot_run_here_fails_cleanly() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-stack-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    if cfg!(not(feature = "stack")) {
        let o = ilg(&["train", "stack-ab", "--out", dir.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2));
        let err = text(&o.stderr);
        assert!(
            err.contains("StackAB") && err.contains("scripts/setup-stack"),
            "{err}"
        );
        assert!(!dir.exists(), "no run directory is left behind");
    }
    let o = ilg(&[
        "train",
        "diagonal-maze-3x3",
        "--set",
        "planner.succes_threshold=0.5",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("succes_threshold"),
        "{}",
        text(&o.stderr)
    );
    let o = ilg(&[
        "train",
        "diagonal-maze-3x3",
        "--set",
        "planner.success_threshold=1.5",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("(0, 1]"), "{}", text(&o.stderr));
}

#[test]
fn train_seeds_runs_one_child_per_seed() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-seeds-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--seeds",
        "3,5",
        "--jobs",
        "2",
        "--set",
        "planner.interval_length=1000",
        "--set",
        "planner.budget_steps=6000",
        "--set",
        "learner.hidden=16",
        "--final-episodes",
        "10",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("TwoRooms seed 3:") && out.contains("TwoRooms seed 5:"),
        "{out}"
    );
    for s in [3, 5] {
        let r: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("seed{s}/result.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(r["seed"], s);
    }
    let (s3, s5) = (dir.join("seed3"), dir.join("seed5"));
    // One table row per seed, one group row for both.
    let o = ilg(&["table", s3.to_str().unwrap(), s5.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    assert_eq!(t.matches("| TwoRooms | ILG-Learn |").count(), 3, "{t}");
    assert!(t.contains(" | 2 (2) | "), "{t}");
    // Pictures of the runs.
    let curves = dir.join("curves.svg");
    let o = ilg(&[
        "plot",
        s3.to_str().unwrap(),
        s5.to_str().unwrap(),
        "-o",
        curves.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("2 runs in 1 groups"),
        "{}",
        text(&o.stdout)
    );
    let svg = std::fs::read_to_string(&curves).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("2 seeds, mean and min"),
        "legend names the seeds"
    );
    assert!(
        svg.contains("TwoRooms ILG-Learn "),
        "legend names the method"
    );
    assert!(
        svg.contains("Whole-task success: TwoRooms"),
        "the default title"
    );
    let o = ilg(&[
        "plot",
        s3.to_str().unwrap(),
        "--title",
        "Two rooms, seed 3",
        "-o",
        curves.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let svg = std::fs::read_to_string(&curves).unwrap();
    assert!(svg.contains("Two rooms, seed 3"), "a title of one's own");
    // Another column of metrics.csv over env steps; a column that is not there is an error.
    let (s3s, out) = (s3.to_str().unwrap(), curves.to_str().unwrap());
    let o = ilg(&["plot", s3s, "--metric", "train/reached", "-o", out]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let svg = std::fs::read_to_string(&curves).unwrap();
    assert!(
        svg.contains("train/reached: TwoRooms"),
        "the metric's title"
    );
    let o = ilg(&["plot", s3s, "--metric", "train/nope", "-o", out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("no column \"train/nope\""),
        "{}",
        text(&o.stderr)
    );
    // The planner's trace of the run, one line per interval, then how it ended.
    let o = ilg(&["trace", s3.to_str().unwrap(), "--brief"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s3.join("result.json")).unwrap()).unwrap();
    let intervals = result["outcome"]["intervals"].as_u64().unwrap() as usize;
    assert_eq!(out.matches("\ninterval ").count() + 1, intervals, "{out}");
    assert!(out.starts_with("interval   1  edge "), "{out}");
    assert!(
        out.contains(&format!("stopped after {intervals} intervals")),
        "{out}"
    );
    assert!(out.contains("final path policy: "), "{out}");
    let full = text(&ilg(&["trace", s3.to_str().unwrap()]).stdout);
    assert_eq!(full.matches("  scores    ").count(), intervals, "{full}");
    let o = ilg(&["graph", s3.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let g = std::fs::read_to_string(s3.join("graph.svg")).unwrap();
    assert!(
        g.contains(">\nA\n</text>") && g.contains(">\nB\n</text>"),
        "vertex labels"
    );
    let o = ilg(&["eval", s3.to_str().unwrap(), "--episodes", "20"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // eval.json exactly when the run has a path to a final landmark (result.json says).
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s3.join("result.json")).unwrap()).unwrap();
    let reached = result["path"].as_array().is_some_and(|p| !p.is_empty());
    assert_eq!(
        s3.join("eval.json").exists(),
        reached,
        "{}",
        text(&o.stdout)
    );
    assert_eq!(
        text(&o.stdout).contains("no final landmark"),
        !reached,
        "{}",
        text(&o.stdout)
    );
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--seeds",
        "0-1",
        "--teacher",
        "browser",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("teaches one run"),
        "{}",
        text(&o.stderr)
    );
    let o = ilg(&["train", "examples/two-rooms.toml", "--seeds", "4-2"]);
    assert_eq!(o.status.code(), Some(2));
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--seeds",
        "0-18446744073709551615",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("at most 10000 seeds"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `ilg resume --intervals-limit N` raises the per-edge interval limit of a run no edge of
/// which has reached it (recorded in run.json), and refuses a lower limit and a run whose edge
/// the old limit has already frozen.
#[test]
fn resume_can_raise_the_interval_limit_before_an_edge_reaches_it() {
    let base = std::env::temp_dir().join(format!("ilg-cli-limit-{}", std::process::id()));
    std::fs::remove_dir_all(&base).ok();
    let train = |d: &PathBuf, limit: &str, budget: &str| {
        ilg(&[
            "train",
            "examples/two-rooms.toml",
            "--profile",
            "paper",
            "--set",
            "planner.interval_length=1000",
            "--set",
            &format!("planner.intervals_limit={limit}"),
            "--set",
            &format!("planner.budget_steps={budget}"),
            "--set",
            "learner.hidden=16",
            "--set",
            "learner.random_steps=500",
            "--set",
            "planner.estimation_queries=2",
            "--final-episodes",
            "5",
            "--eval-episodes",
            "2",
            "--quiet",
            "--out",
            d.to_str().unwrap(),
        ])
    };
    let intervals = |d: &PathBuf| -> u64 {
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("result.json")).unwrap()).unwrap();
        r["outcome"]["intervals"].as_u64().unwrap()
    };
    // Stopped by its budget before its limit of 3 intervals.
    let d = base.join("below");
    let o = train(&d, "3", "2000");
    assert!(o.status.success(), "{}", text(&o.stderr));
    let before = intervals(&d);
    assert!(before < 3, "{before}");
    let o = ilg(&["resume", d.to_str().unwrap(), "--intervals-limit", "2"]);
    assert_eq!(o.status.code(), Some(2), "a lower limit is refused");
    assert!(
        text(&o.stderr).contains("below the run's 3"),
        "{}",
        text(&o.stderr)
    );
    let o = ilg(&[
        "resume",
        d.to_str().unwrap(),
        "--intervals-limit",
        "10",
        "--budget-steps",
        "9000",
        "--quiet",
        "--final-episodes",
        "5",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let info = std::fs::read_to_string(d.join("run.json")).unwrap();
    assert!(
        info.contains("planner.intervals_limit=10 (resume)"),
        "{info}"
    );
    assert!(info.contains("\"intervals_limit\": 10"), "{info}");
    assert!(
        intervals(&d) > 3.max(before),
        "{before} -> {}",
        intervals(&d)
    );
    // An edge at its limit is frozen: raising the limit then would not give the run that a
    // start with the higher limit gives.
    let d = base.join("frozen");
    let o = train(&d, "1", "5000");
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(intervals(&d), 1);
    let kept = std::fs::read(d.join("run.json")).unwrap();
    let o = ilg(&["resume", d.to_str().unwrap(), "--intervals-limit", "5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("A -> B has had 1 intervals"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(
        std::fs::read(d.join("run.json")).unwrap(),
        kept,
        "run.json untouched"
    );
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn resume_can_raise_a_spent_budget() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-budget-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--set",
        "planner.interval_length=1000",
        "--set",
        "planner.budget_steps=5000",
        "--set",
        "learner.hidden=16",
        "--final-episodes",
        "10",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let steps = |d: &PathBuf| -> u64 {
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("result.json")).unwrap()).unwrap();
        let s = &r["outcome"]["steps"];
        s["edge"].as_u64().unwrap()
            + s["prefix"].as_u64().unwrap()
            + s["estimation"].as_u64().unwrap()
    };
    let before = steps(&dir);
    assert!(before <= 5000);
    let o = ilg(&["resume", dir.to_str().unwrap(), "--budget-steps", "500"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "cannot lower a budget below what was spent"
    );
    let o = ilg(&[
        "resume",
        dir.to_str().unwrap(),
        "--budget-steps",
        "20000",
        "--quiet",
        "--final-episodes",
        "10",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let after = steps(&dir);
    assert!(after > before && after <= 20000, "{before} -> {after}");
    let info = std::fs::read_to_string(dir.join("run.json")).unwrap();
    assert!(
        info.contains("planner.budget_steps=20000 (resume)"),
        "{info}"
    );
    // run.json says which build started the run and which resumed it, from where: this one,
    // once (the refused resume above did not continue it), from the first budget's steps.
    let mut v: serde_json::Value = serde_json::from_str(&info).unwrap();
    let version = text(&ilg(&["--version"]).stdout);
    let build = v["build"].as_str().unwrap().to_string();
    assert!(
        version.starts_with(&format!("ilg {build}\n")),
        "{version} vs {build}"
    );
    let resumes = v["resumes"].as_array().unwrap();
    assert_eq!(resumes.len(), 1, "{info}");
    assert_eq!(resumes[0]["build"].as_str(), Some(build.as_str()));
    assert_eq!(resumes[0]["env_steps"].as_u64(), Some(before));
    let o = ilg(&["table", dir.to_str().unwrap()]);
    assert!(
        !text(&o.stdout).contains("another build"),
        "{}",
        text(&o.stdout)
    );
    // Had another build resumed it, `ilg table` says so beside how the run ended.
    v["resumes"][0]["build"] = "0.0.9, git 0123456789ab".into();
    std::fs::write(dir.join("run.json"), v.to_string()).unwrap();
    let o = ilg(&["table", dir.to_str().unwrap()]);
    let want = format!(
        "budget spent; continued by another build (0.0.9, git 0123456789ab) from {} env steps",
        if before >= 1000 {
            format!("{},{:03}", before / 1000, before % 1000)
        } else {
            before.to_string()
        }
    );
    assert!(text(&o.stdout).contains(&want), "{}", text(&o.stdout));
    std::fs::write(dir.join("run.json"), &info).unwrap();
    // A picture never overwrites the run's own record; zero evaluation rollouts are refused.
    let metrics = dir.join("metrics.csv");
    let kept = std::fs::read(&metrics).unwrap();
    let o = ilg(&[
        "plot",
        dir.to_str().unwrap(),
        "-o",
        metrics.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("is a file of the run directory"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(std::fs::read(&metrics).unwrap(), kept);
    let o = ilg(&["eval", dir.to_str().unwrap(), "--episodes", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("at least 1"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn baseline_bc_trains_and_rejects_bad_input() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-bc-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let o = ilg(&[
        "baseline",
        "bc",
        "diagonal-maze-3x3",
        "--demos",
        "5",
        "--set",
        "bc.hidden=32",
        "--set",
        "bc.max_steps=500",
        "--set",
        "bc.eval_every=250",
        "--eval-episodes",
        "10",
        "--final-episodes",
        "20",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("DiagonalMaze3x3 BC seed 0: whole-task success") && out.contains("over 20"),
        "{out}"
    );
    // The summary's measurement carries the 95% interval of result.json's success.
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).unwrap()).unwrap();
    let (lo, hi) = ilg::run::eval::wilson95(r["eval"]["success_rate"].as_f64().unwrap(), 20);
    let line = format!("over 20 rollouts (horizon 830; 95% interval {lo:.3}–{hi:.3})");
    assert!(out.contains(&line), "{line}: {out}");
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 3, "a header and two measurements");
    for f in ["run.json", "task.toml", "result.json", "policy.safetensors"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // `ilg table` names the method and the settings that differ from the defaults.
    let o = ilg(&["table", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    assert!(
        t.contains("| DiagonalMaze3x3 | BC (MLP), 5 demos | bc.eval_every=250 bc.hidden=32 bc.max_steps=500 | 0 | **"),
        "{t}"
    );
    // Its success cell: the rate, the rollouts and the same 95% interval as the summary.
    let p = r["eval"]["success_rate"].as_f64().unwrap();
    let cell = format!("| **{p:.3}** (20; 95% {lo:.3}–{hi:.3}) |");
    assert!(t.contains(&cell), "{cell}: {t}");
    // Its kept network's rollouts drawn over the maze.
    let svg = dir.join("rollouts.svg");
    let o = ilg(&[
        "render",
        dir.to_str().unwrap(),
        "-o",
        svg.to_str().unwrap(),
        "--policy-rollouts",
        "3",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("(3 trajectories)"),
        "{}",
        text(&o.stdout)
    );
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<polyline"));
    // Resume of a finished BC run: nothing to do, nothing touched.
    let before = std::fs::read(dir.join("result.json")).unwrap();
    let o = ilg(&["resume", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("had already finished"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(std::fs::read(dir.join("result.json")).unwrap(), before);
    // Alone, a BC run has no curve over env steps to plot: said, nothing written.
    let svg = dir.join("curves.svg");
    let o = ilg(&["plot", dir.to_str().unwrap(), "-o", svg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("trained offline"),
        "{}",
        text(&o.stderr)
    );
    assert!(!svg.exists());
    // Commands of ILG-Learn runs say what a BC run is instead.
    for cmd in ["graph", "trace"] {
        let o = ilg(&[cmd, dir.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{cmd}");
        assert!(
            text(&o.stderr).contains("is a BC baseline run"),
            "{cmd}: {}",
            text(&o.stderr)
        );
    }
    // The same directory again: refused, nothing overwritten.
    let o = ilg(&[
        "baseline",
        "bc",
        "diagonal-maze-3x3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o.stderr).contains("not empty"), "{}", text(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(dir.join("metrics.csv")).unwrap(),
        metrics
    );
    let o = ilg(&["baseline", "bc", "diagonal-maze-3x3", "--set", "bc.hiden=3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("unknown key bc.hiden"),
        "{}",
        text(&o.stderr)
    );
    if cfg!(not(feature = "stack")) {
        let o = ilg(&["baseline", "bc", "stack-ab"]);
        assert_eq!(o.status.code(), Some(2));
        assert!(
            text(&o.stderr).contains("without Stack support"),
            "{}",
            text(&o.stderr)
        );
    }
    let o = ilg(&["baseline", "bc", "examples/pendulum-upright.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("scripted demonstrator"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn baseline_rce_runs_the_one_edge_task_as_a_resumable_run() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-rce-{}", std::process::id()));
    let est = dir.with_extension("estimated");
    for d in [&dir, &est] {
        std::fs::remove_dir_all(d).ok();
    }
    let rce = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "baseline",
            "rce",
            "diagonal-maze-3x3",
            "--examples",
            "50",
            "--set",
            "planner.interval_length=1000",
            "--set",
            "planner.budget_steps=3000",
            "--set",
            "planner.estimation_queries=2",
            "--set",
            "learner.hidden=16",
            "--set",
            "learner.random_steps=200",
            "--final-episodes",
            "10",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ilg(&args)
    };
    let o = rce(&dir, &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("DiagonalMaze3x3-RCE50 seed 0"),
        "{}",
        text(&o.stdout)
    );
    let task = std::fs::read_to_string(dir.join("task.toml")).unwrap();
    assert!(task.contains("illustration_count = 50"), "{task}");
    assert!(task.contains("episode_length = 800"), "{task}");
    assert!(task.contains("estimation = \"none\""), "{task}");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["learner"]["hidden"], 16);
    assert_eq!(
        run["overrides"][0], "learner.hidden=64",
        "the quick profile comes first"
    );
    // The paper's baseline: no success query, the whole budget spent interval after interval,
    // the final policy evaluated over the task's evaluation horizon (2 edges x (400 + 15)).
    let log = std::fs::read_to_string(dir.join("teacher.jsonl")).unwrap();
    assert!(!log.contains("\"query\""), "{log}");
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let steps: Vec<&str> = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(steps, ["1000", "2000", "3000"], "{metrics}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["outcome"]["stop"]["reason"], "budget_exhausted");
    assert_eq!(r["teacher"]["queries"], 0);
    assert_eq!(
        (
            r["eval"]["episodes"].as_u64(),
            r["eval"]["horizon"].as_u64()
        ),
        (Some(10), Some(830))
    );
    assert_eq!(r["horizons"][0], 800);
    assert!(dir.join("policy.safetensors").exists());
    let o = ilg(&["table", dir.to_str().unwrap()]);
    let t = text(&o.stdout);
    assert!(
        t.contains("| DiagonalMaze3x3 | RCE, 50 examples | learner.hidden=64 "),
        "{t}"
    );
    // Its curve is named as the table names it, under the task it was derived from.
    let svg_path = dir.with_extension("svg");
    let o = ilg(&[
        "plot",
        dir.to_str().unwrap(),
        "-o",
        svg_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    std::fs::remove_file(&svg_path).ok();
    assert!(
        svg.contains("DiagonalMaze3x3 RCE, 50 examples learner.hidden=64")
            && svg.contains("Whole-task success: DiagonalMaze3x3\n"),
        "{svg}"
    );
    // A finished baseline run opens like any run.
    let o = ilg(&[
        "resume",
        dir.to_str().unwrap(),
        "--final-episodes",
        "10",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // The variant with a teacher asks after every interval.
    let o = rce(&est, &["--estimated"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(est.join("result.json")).unwrap()).unwrap();
    assert!(r["teacher"]["queries"].as_u64().unwrap() >= 2, "{r}");
    let o = ilg(&["table", est.to_str().unwrap()]);
    assert!(
        text(&o.stdout).contains("RCE end to end, 50 examples, estimated with queries"),
        "{}",
        text(&o.stdout)
    );
    let o = ilg(&["baseline", "rce", "diagonal-maze-3x3", "--examples", "0"]);
    assert_eq!(o.status.code(), Some(2));
    // No queries is only for one edge: the planner cannot choose between edges unestimated.
    let o = ilg(&[
        "train",
        "diagonal-maze-3x3",
        "--set",
        "planner.estimation=none",
        "--quiet",
        "--out",
        est.with_extension("none").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("needs an ILG of one edge"),
        "{}",
        text(&o.stderr)
    );
    assert!(!est.with_extension("none").exists());
    for d in [&dir, &est] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn baseline_bc_seeds_run_as_children_and_tabulate_as_one_group() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-bc-seeds-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let o = ilg(&[
        "baseline",
        "bc",
        "diagonal-maze-3x3",
        "--seeds",
        "0,1",
        "--jobs",
        "2",
        "--demos",
        "3",
        "--set",
        "bc.hidden=16",
        "--set",
        "bc.max_steps=250",
        "--set",
        "bc.eval_every=250",
        "--eval-episodes",
        "0",
        "--final-episodes",
        "10",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("BC seed 0:") && out.contains("BC seed 1:"),
        "{out}"
    );
    let (s0, s1) = (dir.join("seed0"), dir.join("seed1"));
    let o = ilg(&["table", s0.to_str().unwrap(), s1.to_str().unwrap()]);
    let t = text(&o.stdout);
    assert!(
        t.contains(
            "| BC (MLP), 3 demos | bc.eval_every=250 bc.hidden=16 bc.max_steps=250 | 2 (2) |"
        ),
        "{t}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn baseline_hrm_trains_resumes_and_tabulates() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-hrm-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let o = ilg(&[
        "baseline",
        "hrm",
        "examples/two-rooms.toml",
        "--set",
        "hrm.hidden=16",
        "--set",
        "hrm.meta_hidden=8",
        "--set",
        "hrm.budget_steps=1000",
        "--set",
        "hrm.eval_every=500",
        "--set",
        "hrm.random_steps=300",
        "--eval-episodes",
        "5",
        "--final-episodes",
        "10",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("TwoRooms HRM seed 0: whole-task success"),
        "{}",
        text(&o.stdout)
    );
    let o = ilg(&[
        "resume",
        dir.to_str().unwrap(),
        "--final-episodes",
        "10",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("final hierarchy after 1000 env steps"),
        "{}",
        text(&o.stdout)
    );
    let o = ilg(&["table", dir.to_str().unwrap()]);
    let t = text(&o.stdout);
    assert!(t.contains("| TwoRooms | HRM | hrm.budget_steps=1000 hrm.eval_every=500 hrm.hidden=16 hrm.meta_hidden=8 hrm.random_steps=300 | 0 | **"), "{t}");
    let svg = dir.join("curves.svg");
    let o = ilg(&["plot", dir.to_str().unwrap(), "-o", svg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        std::fs::read_to_string(&svg)
            .unwrap()
            .contains("TwoRooms HRM hrm.budget_steps=1000")
    );
    let o = ilg(&[
        "baseline",
        "hrm",
        "diagonal-maze-3x3",
        "--set",
        "hrm.hiden=3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("unknown key hrm.hiden"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_example_task_files_check() {
    for f in ["examples/two-rooms.toml", "examples/pendulum-upright.toml"] {
        let o = ilg(&["check", f]);
        assert!(o.status.success(), "{f}: {}", text(&o.stderr));
    }
    let o = ilg(&["check", "examples/pendulum-upright.toml"]);
    assert!(
        text(&o.stdout).contains("gymnasium Pendulum-v1 (through the Python bridge)"),
        "{}",
        text(&o.stdout)
    );
}

/// The Stack smoke test CI runs after `scripts/setup-stack`: one short interval of StackAB's
/// first edge learns its classifier (the illustrations of `grasp A` told apart from the states
/// the learner visits), is estimated with 30 queries, and the run resumes, evaluates, plots,
/// draws its graph and renders a strip of frames.
#[cfg(feature = "stack")]
#[test]
fn stack_ab_trains_a_first_interval() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-stack-ab-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let d = dir.to_str().unwrap();
    let o = ilg(&[
        "train",
        "stack-ab",
        "--out",
        d,
        "--quiet",
        "--set",
        "planner.interval_length=15000",
        "--set",
        "planner.budget_steps=20000",
        "--set",
        "learner.random_steps=2000",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().expect("one interval").split(',').collect();
    let col = |name: &str| -> f64 {
        row[head.iter().position(|h| *h == name).unwrap()]
            .parse()
            .unwrap()
    };
    assert_eq!(col("teacher/queries"), 30.0);
    assert_eq!(col("teacher/illustrations"), 10.0);
    let (examples, replay) = (col("train/c_examples"), col("train/c_replay"));
    assert!(
        examples > 0.9 && replay < examples - 0.3,
        "the classifier tells the illustrations (C {examples:.3}) from visited states (C {replay:.3})"
    );
    let e = col("planner/estimate");
    assert!((0.0..=1.0).contains(&e));
    let reached = col("train/reached");
    assert!((0.0..=1.0).contains(&reached), "train/reached {reached}");
    let o = ilg(&["resume", d, "--budget-steps", "20000"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    for args in [
        vec!["plot", d, "-o", &format!("{d}/curves.svg")],
        vec!["graph", d, "-o", &format!("{d}/graph.svg")],
        vec!["table", d],
    ] {
        let o = ilg(&args);
        assert!(o.status.success(), "{args:?}: {}", text(&o.stderr));
    }
    let table = text(&ilg(&["table", d]).stdout);
    assert!(table.contains("demonstrator=varied"), "{table}");
    // The grasp-edge probe reads the newest checkpoint (replay, actor, critic).
    let mut ckpts: Vec<PathBuf> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    ckpts.sort();
    let py = std::env::var_os("ILG_STACK_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/stack-venv/bin/python"));
    let newest = ckpts.last().expect("a checkpoint");
    let o = Command::new(py)
        .arg("python/stack_grasp_probe.py")
        .arg(newest)
        .arg("--held-out")
        .arg(newest)
        .current_dir(root())
        .output()
        .expect("runs the probe");
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}{}", text(&o.stderr));
    assert!(
        out.contains("edge steps written")
            && out.contains("critic C(s, pi(s)): illustrations")
            && out.contains("held-out illustrations: none"),
        "{out}"
    );
    let info = std::fs::read_to_string(dir.join("run.json")).unwrap();
    assert!(info.contains("\"demonstrator\": \"varied\""), "{info}");
    if std::env::var_os("ILG_STACK_NO_GL").is_none() {
        let strip = dir.join("strip.png");
        let o = ilg(&["render", "stack-ab", "-o", strip.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(std::fs::metadata(&strip).unwrap().len() > 10_000);
        // The run itself, still learning its first edge: drawn through that edge.
        let o = ilg(&["render", d, "-o", strip.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(
            text(&o.stdout).contains("frames of edge start -> grasp A after "),
            "{}",
            text(&o.stdout)
        );
    } else {
        eprintln!("skipped the strip: ILG_STACK_NO_GL (no offscreen rendering here)");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A second process on a run directory that one is training: a clear error naming the first;
/// once that one is killed, the directory is free again (the OS drops the lock).
#[test]
fn a_second_process_on_a_training_run_is_refused() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-lock-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let d = dir.to_str().unwrap();
    let mut first = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(["train", "examples/two-rooms.toml", "--quiet", "--out", d])
        .args(["--set", "planner.budget_steps=100000000"])
        .current_dir(root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !dir.join("run.json").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    for args in [
        vec!["resume", d],
        vec!["train", "examples/two-rooms.toml", "--out", d],
    ] {
        let o = ilg(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = text(&o.stderr);
        assert!(
            err.contains(&format!("pid {}", first.id())) || err.contains("not empty"),
            "{args:?}: {err}"
        );
    }
    first.kill().unwrap();
    first.wait().unwrap();
    let o = ilg(&["resume", d, "--budget-steps", "1"]);
    let err = text(&o.stderr);
    assert!(!err.contains("is writing the run directory"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Two trains started together into one directory, then two resumes of it started together:
/// each time one proceeds and the other is refused (the directory is taken, or in use by the
/// other's pid); the run left is intact, equal to the same train and resume of the winner's seed
/// done one process at a time.
#[test]
fn concurrent_trains_and_resumes_of_one_run_leave_one_intact_run() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-race-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    let (run, alone) = (dir.join("run"), dir.join("alone"));
    let small = [
        "--set",
        "planner.interval_length=1500",
        "--set",
        "learner.hidden=16",
        "--set",
        "learner.random_steps=500",
        "--final-episodes",
        "20",
        "--quiet",
    ];
    let together = |argss: [Vec<String>; 2]| -> Vec<Output> {
        let children: Vec<_> = argss
            .iter()
            .map(|a| {
                Command::new(env!("CARGO_BIN_EXE_ilg"))
                    .args(a)
                    .current_dir(root())
                    .stdout(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect()
    };
    let train = |seed: &str, out: &PathBuf, budget: &str| -> Vec<String> {
        let mut a: Vec<String> = ["train", "examples/two-rooms.toml", "--seed", seed]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend(small.iter().map(|s| s.to_string()));
        a.extend(["--set".into(), format!("planner.budget_steps={budget}")]);
        a.extend(["--out".into(), out.to_str().unwrap().into()]);
        a
    };
    let outs = together([train("0", &run, "4500"), train("1", &run, "4500")]);
    let codes: Vec<_> = outs.iter().map(|o| o.status.code()).collect();
    assert!(
        codes.contains(&Some(0)) && codes.contains(&Some(2)),
        "one train proceeds, one is refused: {codes:?}"
    );
    let loser = outs.iter().find(|o| o.status.code() == Some(2)).unwrap();
    let err = text(&loser.stderr);
    assert!(
        err.contains("not empty") || err.contains("is writing the run directory"),
        "{err}"
    );
    let json = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(run.join(f)).unwrap()).unwrap()
    };
    let seed = json("run.json")["seed"].as_u64().unwrap().to_string();
    let winner = outs.iter().find(|o| o.status.success()).unwrap();
    assert!(
        text(&winner.stdout).contains(&format!("seed {seed}:")),
        "run.json is the winner's"
    );
    let resume = || -> Vec<String> {
        [
            "resume",
            run.to_str().unwrap(),
            "--budget-steps",
            "9000",
            "--final-episodes",
            "20",
            "--quiet",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let outs = together([resume(), resume()]);
    let codes: Vec<_> = outs.iter().map(|o| o.status.code()).collect();
    assert!(
        codes.contains(&Some(0)) && codes.contains(&Some(2)),
        "one resume proceeds, one is refused: {codes:?}"
    );
    let loser = outs.iter().find(|o| o.status.code() == Some(2)).unwrap();
    let err = text(&loser.stderr);
    assert!(
        err.contains("is writing the run directory") && err.contains("pid "),
        "{err}"
    );
    // The same two steps, one process at a time.
    let o = ilg(&train(&seed, &alone, "4500")
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = ilg(&[
        "resume",
        alone.to_str().unwrap(),
        "--budget-steps",
        "9000",
        "--final-episodes",
        "20",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        metrics_but_time(&run).len() >= 4,
        "{:?}",
        metrics_but_time(&run)
    );
    assert_eq!(
        metrics_but_time(&run),
        metrics_but_time(&alone),
        "the raced run equals the unraced one"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// BC on StackAB: demonstrations of the pick-and-place, a few gradient steps, evaluation on
/// the true state; the run directory holds the result.
#[cfg(feature = "stack")]
#[test]
fn stack_ab_bc_trains_and_evaluates() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-stack-bc-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let d = dir.to_str().unwrap();
    let o = ilg(&[
        "baseline",
        "bc",
        "stack-ab",
        "--demos",
        "3",
        "--out",
        d,
        "--eval-episodes",
        "0",
        "--final-episodes",
        "5",
        "--set",
        "bc.max_steps=1000",
        "--set",
        "bc.val_demos=1",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["demos"], 3);
    assert_eq!(r["eval"]["episodes"], 5);
    // The evaluation horizon of every method on StackAB: 2 route edges × (80 + 15).
    assert_eq!(r["eval"]["horizon"], 190);
    // The source has no landmark of its own (the reset distribution): every rollout is in it.
    assert_eq!(
        r["eval"]["reach"][0],
        serde_json::json!([0, 1.0]),
        "{}",
        r["eval"]
    );
    assert!(r["train_pairs"].as_u64().unwrap() >= 3 * 200);
    std::fs::remove_dir_all(&dir).ok();
}

/// Every file of a run directory damaged in turn (cut in half, or garbage): resume and eval
/// fail with exit 2 and a message naming the file, never a panic; the other files are left
/// as they were.
#[test]
fn damaged_run_files_give_clear_errors() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-damage-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let run = dir.join("run");
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--set",
        "planner.interval_length=1500",
        "--set",
        "planner.budget_steps=3200",
        "--set",
        "learner.hidden=16",
        "--set",
        "learner.random_steps=500",
        "--final-episodes",
        "10",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let ckpt = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .max()
        .unwrap();
    let files = [
        "run.json".to_string(),
        "task.toml".to_string(),
        format!("checkpoints/{ckpt}/state.json"),
        format!("checkpoints/{ckpt}/learner.safetensors"),
        format!("checkpoints/{ckpt}/policies.safetensors"),
    ];
    for (k, f) in files.iter().enumerate() {
        for garbage in [false, true] {
            let copy = dir.join(format!("copy{k}{garbage}"));
            copy_dir(&run, &copy);
            let path = copy.join(f);
            let bytes = std::fs::read(&path).unwrap();
            let damaged = if garbage {
                b"\x00\xffnot what was written".to_vec()
            } else {
                bytes[..bytes.len() / 2].to_vec()
            };
            std::fs::write(&path, &damaged).unwrap();
            for args in [
                vec!["resume", copy.to_str().unwrap(), "--quiet"],
                vec!["eval", copy.to_str().unwrap(), "--episodes", "5"],
            ] {
                let o = ilg(&args);
                let err = text(&o.stderr);
                assert_eq!(o.status.code(), Some(2), "{f} ({garbage}) {args:?}: {err}");
                let name = std::path::Path::new(f)
                    .file_name()
                    .unwrap()
                    .to_str()
                    .unwrap();
                assert!(
                    err.contains(name),
                    "{f} {args:?}: the error names it: {err}"
                );
                assert_eq!(std::fs::read(&path).unwrap(), damaged, "{f} left as it was");
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A finished run whose checkpoints/ was deleted: `eval` evaluates its saved final policy
/// (policy.safetensors) to the success result.json records; `resume` and `graph` refuse with
/// the reason instead of training again from zero or drawing an empty graph. A flipped bit
/// in policy.safetensors is an error naming it (its CRC-32 is in result.json). A result older
/// than the latest checkpoint is not used: eval evaluates the checkpoint.
#[test]
fn a_finished_run_is_evaluated_from_its_saved_policy_and_never_retrained_over() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-saved-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    let task = root().join("examples/near.toml");
    let run = dir.join("run");
    let r = run.to_str().unwrap();
    let o = ilg(&[
        "train",
        task.to_str().unwrap(),
        "--profile",
        "paper",
        "--final-episodes",
        "20",
        "--quiet",
        "--out",
        r,
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("result.json")).unwrap()).unwrap();
    assert!(result["path"].is_array(), "the final is reached: {result}");
    let success = result["eval"]["success_rate"].as_f64().unwrap();
    // The summary says how many rollouts measured it and the interval they leave.
    let (lo, hi) = ilg::run::eval::wilson95(success, 20);
    let interval = format!("95% interval {lo:.3}–{hi:.3}");
    let line = format!("whole-task success {success:.3} (20 rollouts, {interval})");
    assert!(
        text(&o.stdout).contains(&line),
        "{line}: {}",
        text(&o.stdout)
    );
    // A result older than the latest checkpoint (the run was resumed to train on since): eval
    // evaluates the checkpoint, not the saved policy (removed here to show it).
    let resumed = dir.join("resumed");
    copy_dir(&run, &resumed);
    let mut stale = result.clone();
    stale["checkpoint"] = 0.into();
    std::fs::write(resumed.join("result.json"), stale.to_string()).unwrap();
    std::fs::remove_file(resumed.join("policy.safetensors")).unwrap();
    let o = ilg(&["eval", resumed.to_str().unwrap(), "--episodes", "20"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("over 20 rollouts"),
        "{}",
        text(&o.stdout)
    );
    std::fs::remove_dir_all(run.join("checkpoints")).unwrap();
    let metrics = std::fs::read(run.join("metrics.csv")).unwrap();
    let o = ilg(&["eval", r, "--episodes", "20"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains(&format!("success {success:.3} over 20 rollouts")),
        "the saved policy's success is result.json's ({success}): {}",
        text(&o.stdout)
    );
    // The line carries the same interval.
    assert!(
        text(&o.stdout).contains(&format!("({interval})")),
        "{interval}: {}",
        text(&o.stdout)
    );
    for args in [
        vec!["resume", r, "--quiet"],
        vec!["graph", r, "-o", dir.join("g.svg").to_str().unwrap()],
    ] {
        let o = ilg(&args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("holds no checkpoint"), "{args:?}: {err}");
    }
    assert_eq!(std::fs::read(run.join("metrics.csv")).unwrap(), metrics);
    let policy = run.join("policy.safetensors");
    let mut bytes = std::fs::read(&policy).unwrap();
    let n = bytes.len();
    bytes[n - 9] ^= 0x10;
    std::fs::write(&policy, &bytes).unwrap();
    let o = ilg(&["eval", r, "--episodes", "20"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("policy.safetensors is damaged"), "{err}");
    std::fs::remove_file(&policy).unwrap();
    let o = ilg(&["eval", r, "--episodes", "20"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("policy.safetensors is missing"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// A sweep directory with two short ILG-Learn runs and one short BC run of the two-room task.
fn small_sweep(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ilg-cli-sweep-{tag}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(
        root().join("examples/two-rooms.toml"),
        dir.join("two-rooms.toml"),
    )
    .unwrap();
    std::fs::write(
        dir.join("sweep.toml"),
        "[[sweep]]\ntasks = [\"two-rooms.toml\"]\nseeds = \"0-1\"\nmethod = \"ilg\"\n\
         set = [\"planner.budget_steps=8000\", \"planner.interval_length=4000\", \
         \"learner.random_steps=1000\"]\nfinal_episodes = 20\neval_episodes = 5\n\
         [[sweep]]\ntasks = [\"two-rooms.toml\"]\nseeds = \"0\"\nmethod = \"bc\"\ndemos = 2\n\
         set = [\"bc.max_steps=300\", \"bc.eval_every=150\"]\nfinal_episodes = 20\n",
    )
    .unwrap();
    dir
}

fn in_dir(dir: &std::path::Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("runs")
}

#[test]
fn sweep_runs_every_run_then_skips_finished_ones_and_reports() {
    let dir = small_sweep("local");
    let o = in_dir(
        &dir,
        &["sweep", "sweep.toml", "--out", "out", "--jobs", "2"],
    );
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", text(&o.stderr));
    assert!(out.contains("3 runs, 3 finished now, 0 skipped"), "{out}");
    for run in [
        "tworooms-ilg-seed0",
        "tworooms-ilg-seed1",
        "tworooms-bc2-seed0",
    ] {
        assert!(
            dir.join("out").join(run).join("result.json").exists(),
            "{run}"
        );
        assert!(
            dir.join("out/logs").join(format!("{run}.log")).exists(),
            "{run}"
        );
    }
    let table = std::fs::read_to_string(dir.join("out/table.md")).unwrap();
    assert!(
        table.contains("BC (MLP), 2 demos") && table.contains("ILG-Learn"),
        "{table}"
    );
    // The task's figure: ILG-Learn's curves, BC (trained offline) as a level line beside them.
    let svg = std::fs::read_to_string(dir.join("out/tworooms.svg")).unwrap();
    assert!(
        svg.contains("TwoRooms BC (MLP), 2 demos")
            && svg.contains("(offline: final success, 1 seed)"),
        "{svg}"
    );
    assert!(dir.join("out/tasks/tworooms.toml").exists());
    let before = std::fs::read(dir.join("out/tworooms-ilg-seed1/result.json")).unwrap();

    // Again: nothing to do. A run whose directory was made but never got its run.json (killed
    // in its first moments) starts afresh; the others are skipped.
    std::fs::remove_dir_all(dir.join("out/tworooms-ilg-seed1")).unwrap();
    std::fs::create_dir_all(dir.join("out/tworooms-ilg-seed1/checkpoints")).unwrap();
    std::fs::write(dir.join("out/tworooms-ilg-seed1/task.toml"), "partial").unwrap();
    // `ilg table` of the sweep directory: a row per run that exists, in the plan's order, and
    // the one not started named after it.
    let o = in_dir(&dir, &["table", "out"]);
    let t = text(&o.stdout);
    assert!(o.status.success(), "{t}\n{}", text(&o.stderr));
    let (ilg_row, bc_row) = (t.find("| ILG-Learn |"), t.find("| BC (MLP), 2 demos |"));
    assert!(
        ilg_row.is_some_and(|i| bc_row.is_some_and(|b| i < b)),
        "{t}"
    );
    assert!(
        t.contains("not started (1 of the sweep's runs): out/tworooms-ilg-seed1"),
        "{t}"
    );
    // A run stopped before its end (here: a finished one without its result) says how far it
    // got of its budget and that nothing is writing it.
    let stopped = dir.join("stopped-copy");
    copy_dir(&dir.join("out/tworooms-ilg-seed0"), &stopped);
    std::fs::remove_file(stopped.join("result.json")).unwrap();
    let t = text(&in_dir(&dir, &["table", "stopped-copy"]).stdout);
    assert!(
        t.contains("| stopped: ")
            && t.contains(" of 8,000 env steps on disk (`ilg resume` continues it)"),
        "{t}"
    );
    let o = in_dir(&dir, &["sweep", "sweep.toml", "--out", "out"]);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", text(&o.stderr));
    assert!(out.contains("1 finished now, 2 skipped"), "{out}");
    let after = std::fs::read(dir.join("out/tworooms-ilg-seed1/result.json")).unwrap();
    let strip = |b: &[u8]| {
        let mut v: serde_json::Value = serde_json::from_slice(b).unwrap();
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    assert_eq!(
        strip(&before),
        strip(&after),
        "the re-made run equals the first"
    );

    // A different sweep into the same directory is refused.
    let other = std::fs::read_to_string(dir.join("sweep.toml"))
        .unwrap()
        .replace("seeds = \"0-1\"", "seeds = \"0-2\"");
    std::fs::write(dir.join("other.toml"), other).unwrap();
    let o = in_dir(&dir, &["sweep", "other.toml", "--out", "out"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("holds another sweep"),
        "{}",
        text(&o.stderr)
    );

    // A worker asked for a run the plan does not have.
    let o = in_dir(&dir, &["sweep-one", "out", "7"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("has 3 runs"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sweep_file_mistakes_stop_before_any_run() {
    let dir = small_sweep("bad");
    std::fs::write(
        dir.join("bad.toml"),
        "[sweep]\ntasks = [\"two-rooms.toml\"]\nseeds = \"0\"\nmethod = \"ilg\"\n\
         set = [\"learner.hiden=3\"]\n",
    )
    .unwrap();
    let o = in_dir(&dir, &["sweep", "bad.toml", "--out", "out"]);
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o.stderr);
    assert!(
        err.contains("bad.toml:5:") && err.contains("hiden"),
        "{err}"
    );
    assert!(!dir.join("out").exists(), "nothing made");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sweep_slurm_writes_an_array_script_of_one_index_per_run() {
    let dir = small_sweep("slurm");
    let o = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args([
            "sweep",
            "sweep.toml",
            "--out",
            "out it's",
            "--backend",
            "slurm",
        ])
        .args(["--jobs", "2"])
        .current_dir(&dir)
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("no sbatch"), "{}", text(&o.stdout));
    let out = dir.join("out it's").canonicalize().unwrap();
    let script = std::fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-2%2\n"), "{script}");
    assert!(script.contains("#SBATCH --cpus-per-task=1\n"), "{script}");
    let quoted = format!("'{}'", out.display().to_string().replace('\'', r"'\''"));
    assert!(
        script.contains(&format!(" sweep-one {quoted} \"$SLURM_ARRAY_TASK_ID\"")),
        "{script}"
    );
    // What an array index runs: the worker, which starts run 2 (BC) of the plan.
    let o = in_dir(&dir, &["sweep-one", "out it's", "2"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("\"status\":\"finished\""),
        "{}",
        text(&o.stdout)
    );
    assert!(out.join("tworooms-bc2-seed0/result.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// The Ray backend on a local Ray cluster. Runs when a Python with ray is found
/// (`scripts/setup-ray`'s target/ray-venv, or ILG_RAY_PYTHON); `.ci/run` sets ILG_REQUIRE_RAY=1
/// after making it, so there it must run.
#[test]
fn sweep_on_a_local_ray_cluster() {
    let venv = root().join("target/ray-venv/bin/python");
    let python = std::env::var_os("ILG_RAY_PYTHON")
        .map(PathBuf::from)
        .or_else(|| venv.exists().then_some(venv));
    let Some(python) = python else {
        assert!(
            std::env::var_os("ILG_REQUIRE_RAY").is_none(),
            "ILG_REQUIRE_RAY is set but no Python with ray was found"
        );
        eprintln!("skipped: no Python with ray (run scripts/setup-ray)");
        return;
    };
    let dir = small_sweep("ray");
    let o = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args([
            "sweep",
            "sweep.toml",
            "--out",
            "out",
            "--backend",
            "ray",
            "--jobs",
            "2",
        ])
        .current_dir(&dir)
        .env("ILG_RAY_PYTHON", &python)
        .output()
        .unwrap();
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", text(&o.stderr));
    assert!(out.contains("3 runs, 3 finished now"), "{out}");
    assert!(dir.join("out/table.md").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// The same seed with fixed and with sequential estimation: the sequential run takes the same
/// env steps (an estimate's rollouts all run; it only stops asking once the answer is sure),
/// reaches the same success, and asks far fewer questions.
#[test]
fn sequential_estimation_asks_fewer_questions_for_the_same_run() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-seq-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let run = |estimation: &str| {
        let out = dir.join(estimation);
        let o = ilg(&[
            "train",
            "examples/two-rooms.toml",
            "--set",
            &format!("planner.estimation={estimation}"),
            "--quiet",
            "--final-episodes",
            "100",
            "--out",
            out.to_str().unwrap(),
        ]);
        let s = text(&o.stdout);
        assert!(o.status.success(), "{s}{}", text(&o.stderr));
        assert!(s.contains("whole-task success 1.000"), "{estimation}: {s}");
        let steps = s
            .split(" env steps")
            .next()
            .and_then(|x| x.rsplit(' ').next())
            .and_then(|x| x.parse::<u64>().ok())
            .unwrap_or_else(|| panic!("no env steps in {s}"));
        let log = std::fs::read_to_string(out.join("teacher.jsonl")).unwrap();
        let queries = log.lines().filter(|l| l.contains("\"query\"")).count();
        (steps, queries)
    };
    let (fixed_steps, fixed_queries) = run("fixed");
    let (steps, queries) = run("sequential");
    assert_eq!(steps, fixed_steps, "the same env steps");
    assert!(
        queries >= 4 && 5 * queries <= 2 * fixed_queries,
        "{queries} queries (fixed: {fixed_queries})"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// An HRM run's run.json edited out of range (a huge network, a discount of 7): resume refuses
/// naming run.json and the key, as for ILG-Learn runs; the same values as `--set` are refused
/// before any directory is made; a flipped bit in its checkpoint is an error naming the file.
#[test]
fn hrm_resume_rechecks_the_settings_in_run_json() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-hrm-json-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let out = dir.join("run");
    let o = ilg(&[
        "baseline",
        "hrm",
        "examples/two-rooms.toml",
        "--set",
        "hrm.budget_steps=600",
        "--set",
        "hrm.random_steps=100",
        "--set",
        "hrm.hidden=16",
        "--final-episodes",
        "2",
        "--eval-episodes",
        "1",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let path = out.join("run.json");
    let original = std::fs::read_to_string(&path).unwrap();
    for (key, value) in [
        ("hidden", "9223372036854775807"),
        ("gamma", "7.0"),
        ("batch_size", "0"),
    ] {
        let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
        v["hrm"][key] = serde_json::from_str(value).unwrap();
        v["hrm"]["budget_steps"] = 1200.into();
        std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        let o = ilg(&["resume", out.to_str().unwrap(), "--quiet"]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{key}: {err}");
        assert!(
            err.contains("run.json") && err.contains(&format!("hrm.{key}")),
            "{key}: {err}"
        );
        let fresh = dir.join(format!("fresh-{key}"));
        let o = ilg(&[
            "baseline",
            "hrm",
            "examples/two-rooms.toml",
            "--set",
            &format!("hrm.{key}={value}"),
            "--out",
            fresh.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{key}: {}", text(&o.stderr));
        assert!(!fresh.exists(), "{key}: no directory is made");
    }
    // One flipped bit in the agent's checkpoint (which still parses): checksums.json catches
    // it and names the file.
    let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
    v["hrm"]["budget_steps"] = 1200.into();
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let ckpt = out.join("checkpoint.safetensors");
    let mut bytes = std::fs::read(&ckpt).unwrap();
    let k = bytes.len() - 9;
    bytes[k] ^= 0x10;
    std::fs::write(&ckpt, &bytes).unwrap();
    let o = ilg(&["resume", out.to_str().unwrap(), "--quiet"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("checkpoint.safetensors") && err.contains("damaged"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Whether `ILG_PYTHON` (or python3) has gymnasium; with ILG_REQUIRE_GYM set it must.
fn gym_available() -> bool {
    let python = std::env::var("ILG_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", "import gymnasium, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("ILG_REQUIRE_GYM").is_none(),
        "ILG_REQUIRE_GYM is set but `{python}` cannot import gymnasium and numpy"
    );
    ok
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/stat")).is_ok_and(|s| {
                // Fields after the command's closing parenthesis: state, then the parent's pid.
                s.rsplit_once(')')
                    .and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok())
                    == Some(pid)
            })
        })
        .collect()
}

/// The Gymnasium bridge's Python killed (-9) in the middle of a run: `ilg` ends with exit 2 and
/// an error that names the run and says to resume it (no panic); `ilg resume` then finishes
/// the run with the result of an uninterrupted one.
#[test]
fn a_bridge_killed_mid_run_is_an_error_and_the_run_resumes_to_the_same_result() {
    if !gym_available() {
        eprintln!("skipped: no gymnasium (set ILG_PYTHON)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("ilg-cli-bridge-kill-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let args = |out: &PathBuf| -> Vec<String> {
        [
            "train",
            "examples/pendulum-upright.toml",
            "--set",
            "planner.interval_length=600",
            "--set",
            "planner.budget_steps=6000",
            "--set",
            "planner.estimation_queries=2",
            "--set",
            "learner.hidden=16",
            "--set",
            "learner.random_steps=300",
            "--set",
            "planner.illustration_count=3",
            "--final-episodes",
            "4",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let whole = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(args(&a))
        .current_dir(root())
        .output()
        .unwrap();
    assert!(whole.status.success(), "{}", text(&whole.stderr));
    let child = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args(args(&b))
        .current_dir(root())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let first = b.join("checkpoints/ckpt-000001");
    let t0 = std::time::Instant::now();
    while !first.exists() && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(first.exists(), "a first checkpoint");
    let pythons = children_of(child.id());
    assert!(!pythons.is_empty(), "the bridge is a child of ilg");
    for p in pythons {
        Command::new("kill")
            .args(["-9", &p.to_string()])
            .status()
            .unwrap();
    }
    let o = child.wait_with_output().unwrap();
    let err = text(&o.stderr);
    if o.status.success() {
        // The run ended between the checkpoint and the kill: nothing to check.
        eprintln!("the run finished before its bridge was killed");
    } else {
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(err.contains("the Python process ended"), "{err}");
        assert!(
            err.contains(&format!("ilg resume {}", b.display())),
            "it says to resume: {err}"
        );
        let resumed = ilg(&["resume", b.to_str().unwrap(), "--quiet"]);
        assert!(resumed.status.success(), "{}", text(&resumed.stderr));
    }
    assert!(metrics_but_time(&a).len() >= 3, "several intervals");
    assert_eq!(
        metrics_but_time(&a),
        metrics_but_time(&b),
        "metrics other than wall time agree"
    );
    assert_eq!(result_but_wall(&a), result_but_wall(&b));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_stopped_or_dead_gymnasium_bridge_ends_the_run_with_an_error_not_a_hang() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("ilg-cli-bridge-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    // A "Python" that reads its requests and never answers (as a process under kill -STOP
    // would), and one that dies at once.
    for (name, body, expect) in [
        (
            "silent",
            "#!/bin/sh\nexec sleep 1000\n",
            "no answer within 1 s",
        ),
        ("dead", "#!/bin/sh\nexit 3\n", "the Python process ended"),
    ] {
        let py = dir.join(name);
        std::fs::write(&py, body).unwrap();
        std::fs::set_permissions(&py, std::fs::Permissions::from_mode(0o755)).unwrap();
        let started = std::time::Instant::now();
        // A script just written may be "Text file busy" for a moment while another test's
        // child (forked before it was closed) still holds it: try again then.
        let mut attempts = 0;
        let (o, err) = loop {
            let o = Command::new(env!("CARGO_BIN_EXE_ilg"))
                .args([
                    "train",
                    "examples/pendulum-upright.toml",
                    "--quiet",
                    "--out",
                ])
                .arg(dir.join(format!("run-{name}-{attempts}")))
                .current_dir(root())
                .env("ILG_PYTHON", &py)
                .env("ILG_BRIDGE_TIMEOUT", "1")
                .output()
                .unwrap();
            let err = text(&o.stderr);
            attempts += 1;
            if !err.contains("Text file busy") || attempts == 20 {
                break (o, err);
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        };
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(expect), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(started.elapsed().as_secs() < 60, "{name}: it ended");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn resume_rechecks_the_settings_in_run_json() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-rerun-json-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let out = dir.to_str().unwrap();
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--set",
        "planner.budget_steps=6000",
        "--set",
        "planner.interval_length=3000",
        "--set",
        "learner.random_steps=500",
        "--quiet",
        "--final-episodes",
        "10",
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let path = dir.join("run.json");
    let original = std::fs::read_to_string(&path).unwrap();
    for (key, value) in [("hidden", "9223372036854775807"), ("batch_size", "0")] {
        let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
        v["learner"][key] = serde_json::from_str(value).unwrap();
        std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        let o = ilg(&["resume", out, "--quiet"]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{key}: {err}");
        assert!(
            err.contains("run.json") && err.contains(key),
            "{key}: {err}"
        );
        assert!(!err.contains("panicked"), "{key}: {err}");
    }
    std::fs::write(&path, &original).unwrap();
    // A checkpoint directory ilg did not write (empty): refused with what to do, not skipped
    // silently nor a bare "No such file".
    std::fs::create_dir_all(dir.join("checkpoints/ckpt-999999")).unwrap();
    let o = ilg(&["resume", out, "--quiet"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("ckpt-999999 is not a complete checkpoint") && err.contains("move it away"),
        "{err}"
    );
    std::fs::remove_dir(dir.join("checkpoints/ckpt-999999")).unwrap();
    // One flipped bit deep in the weights still parses as safetensors: the checkpoint's
    // manifest (size and CRC-32 per file) catches it and names the file.
    let ckpt = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .max()
        .unwrap();
    let weights = ckpt.join("learner.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let k = bytes.len() - 17;
    bytes[k] ^= 0x01;
    std::fs::write(&weights, &bytes).unwrap();
    let o = ilg(&["resume", out, "--quiet"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("learner.safetensors is damaged") && err.contains("CRC-32"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// One HTTP/1.1 request to 127.0.0.1:`port` (no client crate needed for a test): (status, body).
fn http(port: u16, method: &str, path: &str, bearer: Option<&str>, body: &str) -> (u16, String) {
    use std::io::{Read, Write};
    // (0, "") when the server is gone (the run has ended).
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return (0, String::new());
    };
    let auth = bearer.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{auth}Content-Length: {}\r\n\
         Connection: close\r\n\r\n{body}",
        body.len()
    );
    let mut out = String::new();
    if s.write_all(req.as_bytes()).is_err() || s.read_to_string(&mut out).is_err() || out.len() < 12
    {
        return (0, String::new());
    }
    let code = out[9..12].parse().unwrap_or(0);
    let body = out
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (code, body)
}

/// A two-room run taught through `--teacher browser` with `extra` arguments, into `dir`: the
/// child, the rest of its stdout, and the page's port and token (from its first line).
fn browser_run(
    extra: &[&str],
    dir: &std::path::Path,
) -> (
    std::process::Child,
    std::io::Lines<std::io::BufReader<std::process::ChildStdout>>,
    u16,
    String,
) {
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilg"))
        .args([
            "train",
            "examples/two-rooms.toml",
            "--teacher",
            "browser",
            "--quiet",
        ])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .current_dir(root())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let url = first
        .strip_prefix("teacher: open http://127.0.0.1:")
        .unwrap_or_else(|| panic!("{first}"));
    let (port, token) = url.split_once("/?token=").unwrap();
    (child, lines, port.parse().unwrap(), token.to_string())
}

/// A person-like script through the JSON API: it judges a rollout by whether its (x, y) comes
/// within the landmark's disk (the first such step is the entry step), and illustrates a
/// landmark with points near its centre at rest.
#[test]
fn a_scripted_person_teaches_the_two_room_task_through_the_api() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-browser-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let (mut child, lines, port, token) = browser_run(&["--final-episodes", "200"], &dir);
    let token = token.as_str();
    // Without the token: 401, on every route.
    assert_eq!(http(port, "GET", "/api/pending", None, "").0, 401);
    assert_eq!(http(port, "GET", "/?token=wrong", None, "").0, 401);
    let (code, page) = http(port, "GET", &format!("/?token={token}"), None, "");
    assert!(code == 200 && page.contains("<svg") || page.contains("ilg teacher"));
    let (_, status) = http(port, "GET", "/api/status", Some(token), "");
    let status: serde_json::Value = serde_json::from_str(&status).unwrap();
    let disks = status["plane"]["disks"].as_array().unwrap().clone();
    let disk = |name: &str| {
        let d = disks.iter().find(|d| d[0] == name).unwrap();
        (
            d[1][0].as_f64().unwrap(),
            d[1][1].as_f64().unwrap(),
            d[2].as_f64().unwrap(),
        )
    };
    let (mut queries, mut illustrations, mut bad_checked) = (0, 0, false);
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            assert!(st.success());
            break;
        }
        let (code, body) = http(port, "GET", "/api/pending", Some(token), "");
        if code != 200 {
            break;
        }
        let pending: Vec<serde_json::Value> = serde_json::from_str(&body).unwrap();
        let Some(p) = pending.first() else {
            std::thread::sleep(std::time::Duration::from_millis(5));
            continue;
        };
        let id = p["id"].as_u64().unwrap();
        let (cx, cy, r) = disk(p["vertex"].as_str().unwrap());
        let answer = if p["kind"] == "illustration" {
            illustrations += 1;
            let n = p["count"].as_u64().unwrap() as usize;
            let obs: Vec<Vec<f64>> = (0..n)
                .map(|k| {
                    let a = k as f64 * 2.4;
                    vec![cx + 0.3 * r * a.cos(), cy + 0.3 * r * a.sin(), 0.0, 0.0]
                })
                .collect();
            if !bad_checked {
                // Wrong answers are refused with a reason, and the request stays.
                let short = serde_json::json!({"id": id, "observations": [[0.0, 0.0]]});
                let (c, b) = http(port, "POST", "/api/answer", Some(token), &short.to_string());
                assert_eq!(c, 400, "{b}");
                let (c, _) = http(
                    port,
                    "POST",
                    "/api/answer",
                    Some(token),
                    "{\"id\": 0, \"observations\": [[NaN]]}",
                );
                assert_eq!(c, 400);
                let (c, b) = http(
                    port,
                    "POST",
                    "/api/answer",
                    Some(token),
                    &serde_json::json!({"id": id + 7, "observations": obs}).to_string(),
                );
                assert!(c == 400 && b.contains("waiting"), "{b}");
                bad_checked = true;
            }
            serde_json::json!({"id": id, "observations": obs})
        } else {
            queries += 1;
            let obs = p["observations"].as_array().unwrap();
            let entry = obs.iter().position(|o| {
                let (x, y) = (o[0].as_f64().unwrap(), o[1].as_f64().unwrap());
                (x - cx).hypot(y - cy) <= r
            });
            serde_json::json!({"id": id, "success": entry.is_some(), "entry_step": entry})
        };
        let (c, b) = http(
            port,
            "POST",
            "/api/answer",
            Some(token),
            &answer.to_string(),
        );
        assert_eq!(c, 200, "{b}");
    }
    let rest: Vec<String> = lines.map(|l| l.unwrap()).collect();
    let summary = rest.join("\n");
    assert!(
        bad_checked && illustrations >= 1 && queries >= 30,
        "{summary}"
    );
    // The path policy the person taught reaches B (measured with the task file's rule).
    let s = summary
        .split("whole-task success ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(s >= 0.9, "{summary}");
    let book = std::fs::read_to_string(dir.join("answers.jsonl")).unwrap();
    assert_eq!(book.lines().count(), queries + illustrations);
    let run = std::fs::read_to_string(dir.join("run.json")).unwrap();
    assert!(run.contains("\"teacher\": \"browser\""), "{run}");
    // The run re-done from the person's answers alone, with no person.
    let again = dir.with_extension("replay");
    std::fs::remove_dir_all(&again).ok();
    let replay = format!("replay:{}", dir.join("answers.jsonl").display());
    let o = ilg(&[
        "train",
        "examples/two-rooms.toml",
        "--teacher",
        &replay,
        "--quiet",
        "--final-episodes",
        "200",
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains(&format!("whole-task success {s:.3}")),
        "{}",
        text(&o.stdout)
    );
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&again).ok();
}

/// The page itself in headless Chromium (Debian's `chromium`): it loads with the token, shows
/// the waiting illustration request over the maze, then a success query with its trajectory.
/// Runs when `chromium` is on PATH; `.ci/run` installs it and sets ILG_REQUIRE_CHROMIUM=1.
#[test]
fn the_teacher_page_renders_requests_in_headless_chromium() {
    let chromium = ["chromium", "chromium-browser"].into_iter().find(|c| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let Some(chromium) = chromium else {
        assert!(
            std::env::var_os("ILG_REQUIRE_CHROMIUM").is_none(),
            "ILG_REQUIRE_CHROMIUM is set but there is no chromium"
        );
        eprintln!("skipped: no chromium on PATH");
        return;
    };
    let dir = std::env::temp_dir().join(format!("ilg-cli-page-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let extra = [
        "--set",
        "planner.interval_length=3000",
        "--set",
        "learner.random_steps=500",
    ];
    let (mut child, _lines, port, token) = browser_run(&extra, &dir);
    let token = token.as_str();
    let url = format!("http://127.0.0.1:{port}/?token={token}");
    let dom = |url: &str| {
        let o = Command::new(chromium)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--virtual-time-budget=4000",
            ])
            .arg("--dump-dom")
            .arg(url)
            .output()
            .unwrap();
        text(&o.stdout)
    };
    let page = dom(&url);
    assert!(page.contains("observations of <b>B</b>"), "{page}");
    assert!(
        page.contains("<rect") && page.contains("click 10 points"),
        "the maze to click on"
    );
    let wrong = dom(&format!("http://127.0.0.1:{port}/?token=nope"));
    assert!(!wrong.contains("observations of"), "{wrong}");
    let obs: Vec<Vec<f64>> = (0..10).map(|_| vec![1.8, 0.0, 0.0, 0.0]).collect();
    let a = serde_json::json!({"id": 0, "observations": obs});
    assert_eq!(
        http(port, "POST", "/api/answer", Some(token), &a.to_string()).0,
        200
    );
    // The first success query comes after one short interval.
    let mut query = String::new();
    for _ in 0..600 {
        let (_, p) = http(port, "GET", "/api/pending", Some(token), "");
        if p.contains("\"query\"") {
            query = dom(&url);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert!(query.contains("Did this rollout reach <b>B</b>"), "{query}");
    assert!(
        query.contains("<polyline") && query.contains("type=\"range\""),
        "{query}"
    );
    assert!(
        query.contains("training A -&gt; B"),
        "the header names the edge in training: {query}"
    );
    child.kill().ok();
    child.wait().ok();
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn baseline_diffusion_trains_resumes_and_tables() {
    let dir = std::env::temp_dir().join(format!("ilg-cli-dp-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let args = [
        "baseline",
        "diffusion",
        "examples/two-rooms.toml",
        "--demos",
        "20",
        "--set",
        "diffusion.down_dims=[16,32]",
        "--set",
        "diffusion.step_embed=16",
        "--set",
        "diffusion.epochs=2",
        "--set",
        "diffusion.batch_size=32",
        "--eval-episodes",
        "0",
        "--final-episodes",
        "20",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ];
    let o = ilg(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("TwoRooms Diffusion Policy seed 0: whole-task success")
            && out.contains("over 20 rollouts")
            && out.contains("kept the EMA network of epoch"),
        "{out}"
    );
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 3, "{metrics}");
    let o = ilg(&["resume", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("already finished"),
        "{}",
        text(&o.stderr)
    );
    let o = ilg(&["table", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("BC (DiffP), 20 demos"),
        "{}",
        text(&o.stdout)
    );
    // The same directory again is refused; bad settings and envs without a demonstrator are
    // errors that name the cause, with no directory left behind.
    let o = ilg(&args);
    assert_eq!(o.status.code(), Some(2));
    let o = ilg(&[
        "baseline",
        "diffusion",
        "diagonal-maze-3x3",
        "--set",
        "diffusion.epoch=3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("unknown key diffusion.epoch"),
        "{}",
        text(&o.stderr)
    );
    let o = ilg(&[
        "baseline",
        "diffusion",
        "diagonal-maze-3x3",
        "--profile",
        "fast",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("\"cpu\" or \"paper\""),
        "{}",
        text(&o.stderr)
    );
    let gym = dir.with_extension("gym");
    let o = ilg(&[
        "baseline",
        "diffusion",
        "examples/pendulum-upright.toml",
        "--out",
        gym.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("scripted demonstrator"),
        "{}",
        text(&o.stderr)
    );
    assert!(!gym.exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// `ilg check` of a Gymnasium task makes the env: it prints the observation's layout (a Dict's
/// keys in order), reads the illustrations files, and a box of the wrong size is an error.
#[test]
fn check_of_a_gymnasium_task_shows_the_observation_and_reads_illustrations() {
    if !gym_available() {
        eprintln!("skipped: no gymnasium (set ILG_PYTHON)");
        return;
    }
    let out = ilg(&["check", "examples/gym/reacher-tip.toml"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("observation  10 values (a Box)"), "{text}");
    assert!(
        text.contains("illustrations  tip-at-target: 200 env states in ")
            && text.contains("each request draws 200 of them"),
        "{text}"
    );
    let out = ilg(&["check", "examples/gym/point-maze-medium-via.toml"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for line in [
        "a Dict flattened in this order",
        "achieved_goal          2  components 0..2",
        "observation            4  components 4..8",
    ] {
        assert!(text.contains(line), "{line:?} in {text}");
    }
    let dir = std::env::temp_dir().join(format!("ilg-cli-check-gym-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = std::fs::read_to_string(root().join("examples/gym/reacher-tip.toml"))
        .unwrap()
        .replace(
            "illustration_states = \"reacher-at-target.jsonl\"",
            "illustrations = \"tip.csv\"",
        );
    std::fs::write(dir.join("t.toml"), bad).unwrap();
    std::fs::write(dir.join("tip.csv"), "1,2,3\n").unwrap();
    let out = ilg(&["check", dir.join("t.toml").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("\"tip-at-target\"")
            && err.contains("tip.csv")
            && err.contains("row 1 has 3 values"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
