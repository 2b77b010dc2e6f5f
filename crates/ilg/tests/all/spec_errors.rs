//! Every invalid-task case gives an error naming the line and the offending name or field.

use ilg::diag::SpecErrors;
use ilg::spec::Task;
use std::path::Path;

const GOOD: &str = r#"name = "t"

[ilg]
source = "S"

[[ilg.vertex]]
name = "S"

[[ilg.vertex]]
name = "A"

[[ilg.vertex]]
name = "G"

[[ilg.edge]]
from = "S"
to = "A"

[[ilg.edge]]
from = "A"
to = "G"
"#;

fn errors(src: &str) -> SpecErrors {
    match Task::parse(Path::new("bad.toml"), src) {
        Ok(_) => panic!("accepted an invalid task:\n{src}"),
        Err(e) => e,
    }
}

/// Asserts there is exactly one error, on `line`, whose message contains every one of `names`.
fn assert_one(src: &str, line: usize, names: &[&str]) {
    let e = errors(src);
    assert_eq!(e.0.len(), 1, "expected one error, got: {e}");
    let d = &e.0[0];
    assert_eq!(d.line, Some(line), "wrong line in: {d}");
    let shown = d.to_string();
    assert!(shown.starts_with(&format!("bad.toml:{line}:")), "{shown}");
    for n in names {
        assert!(shown.contains(n), "{shown:?} does not name {n:?}");
    }
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines()
        .position(|l| l.contains(needle))
        .expect("needle in source")
        + 1
}

#[test]
fn the_good_task_parses() {
    let t = Task::parse(Path::new("good.toml"), GOOD).expect("valid");
    assert_eq!(t.ilg.len(), 3);
    assert_eq!(t.ilg.finals, vec![2], "the sink G is the default final");
    assert_eq!(t.ilg.diameter(), 2);
}

#[test]
fn toml_syntax_error() {
    let src = GOOD.replace("to = \"G\"", "to = \"G");
    assert_one(&src, line_of(&src, "to = \"G"), &["string"]);
}

#[test]
fn unknown_field_at_top_level() {
    let src = format!("colour = 3\n{GOOD}");
    assert_one(&src, 1, &["colour"]);
}

#[test]
fn unknown_field_in_a_vertex() {
    let src = GOOD.replace("name = \"A\"", "name = \"A\"\nlandmrk = 1");
    assert_one(&src, line_of(&src, "landmrk"), &["landmrk"]);
}

#[test]
fn unknown_field_in_an_edge() {
    let src = GOOD.replace("from = \"A\"", "from = \"A\"\nweight = 2");
    assert_one(&src, line_of(&src, "weight"), &["weight"]);
}

#[test]
fn unknown_field_in_the_planner() {
    let src = format!("{GOOD}\n[planner]\nsuccess_treshold = 0.5\n");
    assert_one(
        &src,
        line_of(&src, "success_treshold"),
        &["success_treshold"],
    );
}

#[test]
fn unknown_field_in_a_landmark() {
    let src = format!(
        "{}\n[env.point-maze]\nlayout = {{ diagonal = 3 }}\nstart = {{ room = [2, 0] }}\n",
        GOOD.replace(
            "name = \"A\"",
            "name = \"A\"\nlandmark = { rooom = [1, 1] }"
        )
    );
    assert_one(&src, line_of(&src, "rooom"), &["rooom"]);
}

#[test]
fn duplicate_vertex() {
    let src = GOOD.replace(
        "[[ilg.vertex]]\nname = \"G\"",
        "[[ilg.vertex]]\nname = \"G\"\n\n[[ilg.vertex]]\nname = \"A\"",
    );
    let line = src
        .lines()
        .enumerate()
        .filter(|(_, l)| *l == "name = \"A\"")
        .nth(1)
        .expect("second A")
        .0
        + 1;
    assert_one(&src, line, &["duplicate vertex", "\"A\"", "line 10"]);
}

#[test]
fn edge_naming_an_unknown_vertex() {
    let src = GOOD.replace("to = \"G\"", "to = \"Q\"");
    assert_one(
        &src,
        line_of(&src, "to = \"Q\""),
        &["unknown vertex", "\"Q\"", "`to`"],
    );
    let src = GOOD.replace("from = \"A\"", "from = \"Z\"");
    assert_one(
        &src,
        line_of(&src, "from = \"Z\""),
        &["unknown vertex", "\"Z\"", "`from`"],
    );
}

#[test]
fn source_naming_an_unknown_vertex() {
    let src = GOOD.replace("source = \"S\"", "source = \"X\"");
    assert_one(&src, 4, &["`source`", "\"X\""]);
}

#[test]
fn final_naming_an_unknown_vertex() {
    let src = GOOD.replace("source = \"S\"", "source = \"S\"\nfinals = [\"G\", \"H\"]");
    assert_one(&src, 5, &["`finals`", "\"H\""]);
}

#[test]
fn self_loop() {
    let src = format!("{GOOD}\n[[ilg.edge]]\nfrom = \"A\"\nto = \"A\"\n");
    assert_one(&src, src.lines().count(), &["self-loop", "\"A\""]);
}

#[test]
fn duplicate_edge() {
    let src = format!("{GOOD}\n[[ilg.edge]]\nfrom = \"A\"\nto = \"G\"\n");
    assert_one(
        &src,
        src.lines().count(),
        &["duplicate edge", "\"A\" -> \"G\""],
    );
}

#[test]
fn no_final_reachable_from_the_source() {
    // G is named final, but the only edges run S -> A and A -> S.
    let src = GOOD
        .replace("source = \"S\"", "source = \"S\"\nfinals = [\"G\"]")
        .replace("from = \"A\"\nto = \"G\"", "from = \"A\"\nto = \"S\"");
    assert_one(&src, 4, &["no final", "\"G\"", "reachable", "\"S\""]);
}

#[test]
fn no_final_at_all_in_a_cycle() {
    let src = GOOD.replace("from = \"A\"\nto = \"G\"", "from = \"A\"\nto = \"S\"");
    // G is now a sink (a final by default) but unreachable.
    assert_one(&src, 4, &["no final", "\"G\""]);
    let src = format!("{src}\n[[ilg.edge]]\nfrom = \"G\"\nto = \"S\"\n");
    assert_one(&src, 4, &["no final vertex", "finals"]);
}

#[test]
fn success_threshold_out_of_range() {
    for bad in ["0.0", "1.5", "-0.2", "nan"] {
        let src = format!("{GOOD}\n[planner]\nsuccess_threshold = {bad}\n");
        assert_one(&src, src.lines().count(), &["success_threshold", "(0, 1]"]);
    }
    let src = format!("{GOOD}\n[planner]\nsuccess_threshold = 1.0\n");
    assert!(
        Task::parse(Path::new("ok.toml"), &src).is_ok(),
        "1.0 is allowed"
    );
}

#[test]
fn zero_interval_length() {
    let src = format!("{GOOD}\n[planner]\ninterval_length = 0\n");
    assert_one(
        &src,
        src.lines().count(),
        &["interval_length", "at least 1"],
    );
}

#[test]
fn learner_parameter_out_of_range() {
    let src = format!("{GOOD}\n[learner]\ngamma = 1.0\n");
    assert_one(&src, src.lines().count(), &["gamma", "(0, 1)"]);
}

#[test]
fn landmark_of_the_wrong_environment() {
    let src = format!(
        "{}\n[env.point-maze]\nlayout = {{ diagonal = 3 }}\nstart = {{ room = [2, 0] }}\n",
        GOOD.replace("name = \"A\"", "name = \"A\"\nlandmark = { grasp = \"A\" }")
    );
    assert_one(&src, line_of(&src, "grasp"), &["\"A\"", "point-maze"]);
}

#[test]
fn gymnasium_boxes_are_checked() {
    let gym = "\n[env.gymnasium]\nid = \"Pendulum-v1\"\n";
    let with = |landmark: &str| {
        format!(
            "{}{gym}",
            GOOD.replace(
                "name = \"A\"",
                &format!("name = \"A\"\nlandmark = {landmark}")
            )
        )
    };
    let src = with("{ box = { low = [0.0, 1.0], high = [1.0] } }");
    assert_one(&src, line_of(&src, "box"), &["\"A\"", "2 and 1"]);
    let src = with("{ box = { low = [0.0, 1.0], high = [1.0, 0.5] } }");
    assert_one(
        &src,
        line_of(&src, "box"),
        &["\"A\"", "component 1", "low ≤ high"],
    );
    let src = with("{ room = [0, 0] }");
    assert_one(
        &src,
        line_of(&src, "room"),
        &["\"A\"", "gymnasium", "`box`"],
    );
    let src = format!(
        "{}\n[env.point-maze]\nlayout = {{ diagonal = 3 }}\nstart = {{ room = [2, 0] }}\n",
        GOOD.replace(
            "name = \"A\"",
            "name = \"A\"\nlandmark = { box = { low = [0.0], high = [1.0] } }"
        )
    );
    assert_one(&src, line_of(&src, "box"), &["\"A\"", "point-maze"]);
    let good = with("{ box = { low = [0.9, -0.3, -1.0], high = [1.0, 0.3, 1.0] } }");
    Task::parse(Path::new("good.toml"), &good).unwrap();
    // Infinite bounds are allowed, an empty side is not.
    let good = with("{ box = { low = [0.9, -inf, -1.0], high = [1.0, inf, 1.0] } }");
    Task::parse(Path::new("good.toml"), &good).unwrap();
    let src = with("{ box = { low = [inf], high = [inf] } }");
    assert_one(
        &src,
        line_of(&src, "box"),
        &["\"A\"", "component 0", "low ≤ high"],
    );
    // Bounds by key: either keys or low/high, each key's bounds checked.
    let good =
        with("{ box = { keys = { achieved_goal = { low = [0.0, 0.0], high = [1.0, 1.0] } } } }");
    Task::parse(Path::new("good.toml"), &good).unwrap();
    let src = with(
        "{ box = { low = [0.0], high = [1.0], keys = { a = { low = [0.0], high = [1.0] } } } }",
    );
    assert_one(&src, line_of(&src, "box"), &["\"A\"", "not both"]);
    let src = with("{ box = { keys = { a = { low = [2.0], high = [1.0] } } } }");
    assert_one(
        &src,
        line_of(&src, "box"),
        &["\"A\"", "key `a`", "low ≤ high"],
    );
    let src = with("{ box = { keys = { a = { low = [0.0], hi = [1.0] } } } }");
    assert_one(&src, line_of(&src, "box"), &["hi"]);
}

#[test]
fn illustrations_files_are_checked() {
    let gym = "\n[env.gymnasium]\nid = \"Pendulum-v1\"\n";
    let with = |file: &str, env: &str| {
        format!(
            "{}{env}",
            GOOD.replace(
                "name = \"A\"",
                &format!("name = \"A\"\nillustrations = \"{file}\"")
            )
        )
    };
    let t = Task::parse(Path::new("tasks/good.toml"), &with("ill/a.jsonl", gym)).unwrap();
    let a = t.ilg.vertices.iter().find(|v| v.name == "A").unwrap();
    assert_eq!(
        a.illustrations.as_deref(),
        Some(Path::new("tasks/ill/a.jsonl"))
    );
    let src = with("a.txt", gym);
    assert_one(
        &src,
        line_of(&src, "a.txt"),
        &["\"A\"", ".csv, .jsonl or .npy"],
    );
    let maze = "\n[env.point-maze]\nlayout = { diagonal = 3 }\nstart = { room = [2, 0] }\n";
    let src = with("a.csv", maze);
    assert_one(
        &src,
        line_of(&src, "a.csv"),
        &["\"A\"", "Gymnasium box teacher"],
    );
    let src = with("a.csv", gym).replace(
        "illustrations = \"a.csv\"",
        "illustrations = \"a.csv\"\nillustration_states = \"s.csv\"",
    );
    assert_one(&src, line_of(&src, "s.csv"), &["\"A\"", "give one"]);
}

#[test]
fn room_outside_the_maze() {
    let src = format!(
        "{}\n[env.point-maze]\nlayout = {{ diagonal = 3 }}\nstart = {{ room = [2, 0] }}\n",
        GOOD.replace("name = \"A\"", "name = \"A\"\nlandmark = { room = [3, 1] }")
    );
    assert_one(
        &src,
        line_of(&src, "room = [3, 1]"),
        &["\"A\"", "[3, 1]", "3×3"],
    );
}

#[test]
fn several_errors_are_all_reported() {
    let src = GOOD
        .replace("to = \"G\"", "to = \"Q\"")
        .replace("source = \"S\"", "source = \"X\"");
    let e = errors(&src);
    assert_eq!(e.0.len(), 2, "{e}");
}

#[test]
fn every_builtin_task_is_valid() {
    for (name, text) in ilg::spec::BUILTIN {
        let t = Task::parse(Path::new(name), text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(t.env.is_some(), "{name} names its environment");
        for (v, vertex) in t.ilg.vertices.iter().enumerate() {
            assert!(
                v == t.ilg.source || vertex.landmark.is_some(),
                "{name}: vertex {} has no landmark",
                vertex.name
            );
        }
    }
    let fine = Task::resolve("Maze4x4-Fine").expect("paper spelling resolves");
    assert_eq!((fine.ilg.len(), fine.ilg.edges.len()), (16, 48));
    assert_eq!(fine.ilg.source_final_paths(1000).0.len(), 184);
}

/// The sweep files that docs/results.md names as the commands of its tables still plan: a
/// renamed setting, method or task would otherwise surface only when a long sweep is resumed.
#[test]
fn every_committed_sweep_file_plans() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut planned = Vec::new();
    for dir in ["bench/protocol", "examples"] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            if !text.contains("[sweep]") {
                continue; // a task file beside the sweeps
            }
            let plan = ilg::sweep::Plan::from_file(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(!plan.runs.is_empty(), "{}", path.display());
            planned.push((path.file_name().unwrap().to_owned(), plan.runs.len()));
        }
    }
    planned.sort();
    let count = |name: &str| planned.iter().find(|(f, _)| f == name).map(|(_, n)| *n);
    // The sizes docs/results.md states for them.
    assert_eq!(count("baselines.toml"), Some(27), "{planned:?}");
    assert_eq!(count("stack-baselines.toml"), Some(9), "{planned:?}");
    assert_eq!(count("ilg-paper.toml"), Some(10), "{planned:?}");
    assert_eq!(count("stack-ilg.toml"), Some(3), "{planned:?}");
    assert_eq!(count("stack-ilg-3m.toml"), Some(3), "{planned:?}");
}

/// Sizes that allocate have limits; each is refused once, naming the limit, before anything is
/// built (these used to panic or try to allocate hundreds of GB).
#[test]
fn sizes_that_allocate_have_limits() {
    let maze = |layout: &str| {
        format!(
            "name = \"t\"\n\n[env.point-maze]\nlayout = {layout}\nstart = {{ cell = [1, 1] }}\n\n\
             [ilg]\nsource = \"S\"\n\n[[ilg.vertex]]\nname = \"S\"\nlandmark = {{ cell = [1, 1] }}\n\n\
             [[ilg.vertex]]\nname = \"G\"\nlandmark = {{ cell = [1, 2] }}\n\n[[ilg.edge]]\nfrom = \"S\"\nto = \"G\"\n"
        )
    };
    let e = errors(&maze("{ room-grid = 1000000000 }")).to_string();
    assert!(
        e.contains("at most 256 rooms") && e.matches("error:").count() == 1,
        "{e}"
    );
    let e = errors(&maze("{ diagonal = 100000 }")).to_string();
    assert!(e.contains("at most 256 rooms"), "{e}");
    let row = format!("\"{}\"", ".".repeat(5000));
    let e = errors(&maze(&format!("{{ map = [{row}] }}"))).to_string();
    assert!(e.contains("at most 4096 rows and 4096 columns"), "{e}");
    for (section, key, value, limit) in [
        ("learner", "hidden", "9223372036854775807", "4096"),
        ("learner", "batch_size", "1000000", "65536"),
        ("learner", "replay_capacity", "1000000000", "10000000"),
        (
            "planner",
            "illustration_count",
            "9223372036854775807",
            "100000",
        ),
        ("planner", "episode_length", "100000000", "1000000"),
    ] {
        let src = format!("{GOOD}\n[{section}]\n{key} = {value}\n");
        assert_one(&src, GOOD.lines().count() + 3, &[key, limit]);
        let mut t = Task::parse(Path::new("good.toml"), GOOD).unwrap();
        let e = t
            .apply_override(&format!("{section}.{key}={value}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("at most {limit}")), "{e}");
    }
}

/// Fuzzing the task-file parser: thousands of mutations of every built-in task (bytes cut,
/// duplicated, replaced by TOML punctuation or digits, lines swapped, numbers made huge,
/// negative, NaN) parse to a task or to errors, never a panic; every error names the file and
/// a line. The seed changes per run unless ILG_FUZZ_SEED fixes it, so each run tries new inputs.
#[test]
fn mutated_task_files_never_panic_the_parser() {
    use rand::SeedableRng;
    let seed = crate::fuzz_seed();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let tasks = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks");
    let sources: Vec<String> = std::fs::read_dir(&tasks)
        .unwrap()
        .map(|e| std::fs::read_to_string(e.unwrap().path()).unwrap())
        .collect();
    for k in 0..20_000 {
        let s = ilg::fuzz::mutate_text(sources[k % sources.len()].as_bytes(), &mut rng);
        let text = String::from_utf8_lossy(&s).into_owned();
        let out =
            std::panic::catch_unwind(|| Task::parse(std::path::Path::new("fuzz.toml"), &text));
        let Ok(parsed) = out else {
            panic!("seed {seed}, case {k}: the parser panicked on\n{text}");
        };
        match parsed {
            Err(errs) => {
                let shown = errs.to_string();
                assert!(
                    shown.contains("fuzz.toml"),
                    "seed {seed}, case {k}: an error without the file: {shown}"
                );
            }
            // A task that parses builds its maze (or says why not) without panicking.
            Ok(task) if matches!(task.env, Some(ilg::env::config::EnvSpec::PointMaze(_))) => {
                let built =
                    std::panic::catch_unwind(|| ilg::run::maze_task::MazeTask::new(&task).is_ok());
                assert!(
                    built.is_ok(),
                    "seed {seed}, case {k}: building panicked on\n{text}"
                );
            }
            Ok(_) => {}
        }
    }
}

/// A graph at the size limit is checked and described quickly (searches are O(V + E); the
/// diameter is skipped above 2,000 vertices); one vertex more is a single clear error.
#[test]
fn a_huge_graph_is_bounded() {
    let chain = |n: usize| {
        let mut s = String::from(
            "name = \"chain\"\n\n[env.point-maze]\nlayout = { diagonal = 3 }\nstart = { room = [2, 0] }\n\n[ilg]\nsource = \"v0\"\n",
        );
        for i in 0..n {
            s += &format!("\n[[ilg.vertex]]\nname = \"v{i}\"\n");
            if i > 0 {
                s += "landmark = { room = [1, 1] }\n";
            }
        }
        for i in 1..n {
            s += &format!("\n[[ilg.edge]]\nfrom = \"v{}\"\nto = \"v{i}\"\n", i - 1);
        }
        s
    };
    let n = ilg::graph::MAX_VERTICES;
    let t = Task::parse(Path::new("chain.toml"), &chain(n)).unwrap();
    assert_eq!(t.ilg.len(), n);
    let shown = t.summary();
    assert!(
        shown.contains("diameter  not computed"),
        "{}",
        &shown[shown.len() - 400..]
    );
    let e = errors(&chain(n + 1)).to_string();
    assert!(
        e.contains("at most 10000 vertices") && e.matches("error:").count() == 1,
        "{e}"
    );
}

#[test]
fn stack_demonstrator_is_varied_unless_fixed_is_asked() {
    use ilg::env::config::{Demonstrator, EnvSpec};
    let stack = |extra: &str| {
        GOOD.replace("name = \"A\"", "name = \"A\"\nlandmark = { grasp = \"A\" }")
            .replace(
                "name = \"G\"",
                "name = \"G\"\nlandmark = { stack = \"a-on-b\" }",
            )
            + "\n[env.robosuite-stack]\n"
            + extra
    };
    let demonstrator =
        |src: &str| match Task::parse(Path::new("good.toml"), src).expect("valid").env {
            Some(EnvSpec::RobosuiteStack(s)) => s.demonstrator,
            other => panic!("not a Stack env: {other:?}"),
        };
    assert_eq!(demonstrator(&stack("")), Demonstrator::Varied);
    assert_eq!(
        demonstrator(&stack("demonstrator = \"fixed\"\n")),
        Demonstrator::Fixed
    );
    let src = stack("demonstrator = \"wobbly\"\n");
    assert_one(
        &src,
        line_of(&src, "wobbly"),
        &["wobbly", "varied", "fixed"],
    );
    // The cubes' yaw range: robosuite's full turn unless asked, within [0, 2π].
    let yaw = |src: &str| match Task::parse(Path::new("good.toml"), src).expect("valid").env {
        Some(EnvSpec::RobosuiteStack(s)) => s.yaw_range,
        other => panic!("not a Stack env: {other:?}"),
    };
    assert_eq!(yaw(&stack("")), std::f64::consts::TAU);
    assert_eq!(
        yaw(&stack("yaw_range = 1.5707963267948966\n")),
        std::f64::consts::FRAC_PI_2
    );
    assert_eq!(yaw(&stack("yaw_range = 0.0\n")), 0.0);
    for bad in ["7.0", "-0.5", "nan", "inf"] {
        let src = stack(&format!("yaw_range = {bad}\n"));
        let e = errors(&src);
        assert_eq!(e.0.len(), 1, "{bad}: {e}");
        let shown = e.0[0].to_string();
        assert!(
            shown.contains("yaw_range") && shown.contains("2π"),
            "{bad}: {shown}"
        );
    }
}

/// Fuzzing the sweep-file planner: mutations of `examples/sweep.toml` (its task files resolved
/// beside it, so the tasks named are real) plan to runs or to errors naming the sweep file,
/// never a panic or a plan too large to hold. The seed changes per run unless ILG_FUZZ_SEED
/// fixes it.
#[test]
fn mutated_sweep_files_never_panic_the_planner() {
    use rand::SeedableRng;
    let seed = crate::fuzz_seed();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let examples = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let source = std::fs::read_to_string(examples.join("sweep.toml")).unwrap();
    // A path beside the real one: `two-rooms.toml` resolves, errors name this file.
    let file = examples.join("fuzz-sweep.toml");
    let mut planned = 0;
    for k in 0..3_000 {
        let s = ilg::fuzz::mutate_text(source.as_bytes(), &mut rng);
        let text = String::from_utf8_lossy(&s).into_owned();
        let out = std::panic::catch_unwind(|| ilg::sweep::Plan::parse(&file, &text));
        let Ok(parsed) = out else {
            panic!("seed {seed}, case {k}: the sweep planner panicked on\n{text}");
        };
        match parsed {
            Err(errs) => {
                let shown = errs.to_string();
                assert!(
                    shown.contains("fuzz-sweep.toml"),
                    "seed {seed}, case {k}: an error without the file: {shown}"
                );
            }
            Ok(plan) => {
                planned += 1;
                assert!(plan.runs.len() <= 100_000, "seed {seed}, case {k}");
            }
        }
    }
    assert!(
        planned > 0,
        "no mutation planned: the test reaches only errors"
    );
}
