//! The Gymnasium bridge: Pendulum-v1 through it replays the recorded Gymnasium trajectories
//! exactly; clones are independent instances; failures name the env and the cause.
//!
//! Needs a Python with gymnasium 1.4.0 and numpy: `$ILG_PYTHON`, else `python3`. Without one
//! these tests say so and pass, unless `ILG_REQUIRE_GYM` is set (as `.ci/run` does, after
//! making that Python), when they fail.

use ilg::env::Env;
use ilg::env::gym::{GymEnv, GymError, GymSpec};
use serde::Deserialize;

fn available() -> bool {
    python_imports(&["gymnasium", "numpy"])
}

/// Can the bridge's Python (`$ILG_PYTHON`, else `python3`) import `modules`? If not, the test
/// says it skipped, unless `ILG_REQUIRE_GYM` is set (`.ci/run`), when that is a failure.
fn python_imports(modules: &[&str]) -> bool {
    let python = std::env::var("ILG_PYTHON").unwrap_or_else(|_| "python3".into());
    let names = modules.join(", ");
    let ok = std::process::Command::new(&python)
        .args(["-c", &format!("import {names}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("ILG_REQUIRE_GYM").is_none(),
            "ILG_REQUIRE_GYM is set but `{python}` cannot import {names}"
        );
        eprintln!("skipped: `{python}` cannot import {names} (set ILG_PYTHON)");
    }
    ok
}

fn pendulum() -> GymEnv {
    GymEnv::new(GymSpec {
        id: "Pendulum-v1".into(),
        kwargs: Default::default(),
        rescale_actions: false,
    })
    .unwrap()
}

#[derive(Deserialize)]
struct Fixture {
    episodes: Vec<Episode>,
}
#[derive(Deserialize)]
struct Episode {
    init_state: [f64; 2],
    actions: Vec<[f64; 1]>,
    obs: Vec<[f64; 3]>,
    rewards: Vec<f64>,
}

#[test]
fn pendulum_through_the_bridge_replays_the_gymnasium_fixture_exactly() {
    if !available() {
        return;
    }
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/pendulum/pendulum_v1.json"
    );
    let f: Fixture = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut env = pendulum();
    assert_eq!((env.obs_dim(), env.act_dim()), (3, 1));
    assert_eq!(env.action_bounds(), (&[-2.0][..], &[2.0][..]));
    let mut obs = [0.0; 3];
    for (e, ep) in f.episodes.iter().enumerate() {
        env.reset(e as u64, &mut obs);
        env.set_state("state", &ep.init_state, &mut obs).unwrap();
        for (k, a) in ep.actions.iter().enumerate() {
            let out = env.step(a, &mut obs);
            assert_eq!(obs, ep.obs[k], "episode {e}, step {k}: observation");
            assert!(
                (out.reward - ep.rewards[k]).abs() <= 1e-12,
                "episode {e}, step {k}: reward {} vs {}",
                out.reward,
                ep.rewards[k]
            );
            assert_eq!(out.truncated, k + 1 == 200, "episode {e}, step {k}");
            assert!(!out.terminated);
        }
    }
}

#[test]
fn clones_are_independent_instances_with_seeded_resets() {
    if !available() {
        return;
    }
    let mut a = pendulum();
    let mut b = a.clone();
    let (mut oa, mut ob) = ([0.0; 3], [0.0; 3]);
    a.reset(7, &mut oa);
    b.reset(7, &mut ob);
    assert_eq!(oa, ob, "the same seed, the same start");
    let first = oa;
    a.step(&[2.0], &mut oa);
    assert_ne!(oa, first);
    b.step(&[2.0], &mut ob);
    assert_eq!(oa, ob, "b was not moved by a's step");
    b.reset(8, &mut ob);
    assert_ne!(ob, first, "another seed, another start");
    // Rescaled actions: 1.0 maps to the upper bound, 2.0.
    let mut c = GymEnv::new(GymSpec {
        id: "Pendulum-v1".into(),
        kwargs: Default::default(),
        rescale_actions: true,
    })
    .unwrap();
    let mut oc = [0.0; 3];
    c.reset(7, &mut oc);
    c.step(&[1.0], &mut oc);
    assert_eq!(oc, oa);
}

#[test]
fn bridge_failures_name_the_env_and_the_cause() {
    if !available() {
        return;
    }
    let err = |id: &str| {
        GymEnv::new(GymSpec {
            id: id.into(),
            kwargs: Default::default(),
            rescale_actions: false,
        })
        .err()
        .unwrap()
    };
    match err("NoSuchEnv-v0") {
        GymError::Env { env, message } => {
            assert_eq!(env, "NoSuchEnv-v0");
            assert!(message.contains("NoSuchEnv"), "{message}");
        }
        other => panic!("{other}"),
    }
    let e = err("CartPole-v1").to_string();
    assert!(e.contains("only Box action spaces"), "{e}");
    let mut env = pendulum();
    let mut obs = [0.0; 3];
    env.reset(0, &mut obs);
    let e = env.try_step(&[1.0, 2.0], &mut obs).unwrap_err().to_string();
    assert!(e.contains("Pendulum-v1") && e.contains("reshape"), "{e}");
    // The bridge keeps serving after a failed request.
    env.try_step(&[1.0], &mut obs).unwrap();
}

/// `examples/pendulum-upright.toml` with tiny settings, as a run in `dir`.
fn pendulum_run(dir: &std::path::Path) -> ilg::run::Run {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/pendulum-upright.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let task = ilg::spec::Task::parse(&path, &text).unwrap();
    tiny_run(&task, &text, dir, &[600, 3600, 3, 200], 3)
}

/// A run of `task` (file text `text`) in `dir`, seed 4, 16 units, with `[interval_length,
/// budget_steps, estimation_queries, random_steps]` and `eval_episodes`.
fn tiny_run(
    task: &ilg::spec::Task,
    text: &str,
    dir: &std::path::Path,
    settings: &[u64; 4],
    eval_episodes: usize,
) -> ilg::run::Run {
    use ilg::run::{Run, RunInfo};
    let mut task = task.clone();
    let [interval, budget, queries, random] = settings;
    for o in [
        format!("planner.interval_length={interval}"),
        format!("planner.budget_steps={budget}"),
        format!("planner.estimation_queries={queries}"),
        "learner.hidden=16".into(),
        "learner.batch_size=16".into(),
        format!("learner.random_steps={random}"),
    ] {
        task.apply_override(&o).unwrap();
    }
    let info = RunInfo {
        header: ilg::run::RunHeader::now(4, &task, eval_episodes),
        overrides: vec![],
        planner: task.planner.clone(),
        learner: task.learner.clone(),
        kernels: String::new(),
        teacher: "simulated".into(),
        resumes: Vec::new(),
    };
    Run::create(task, text, info, dir).unwrap()
}

#[test]
fn ilg_learn_runs_on_a_gymnasium_task_and_resumes_exactly() {
    if !available() {
        return;
    }
    use ilg::run::Run;
    let tmp = |n: &str| {
        let d = std::env::temp_dir().join(format!("ilg-gym-{n}-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        d
    };
    let (a, b) = (tmp("a"), tmp("b"));
    let whole = pendulum_run(&a).run(0, |_| {}).unwrap();
    {
        let mut killed = pendulum_run(&b);
        assert!(killed.step().unwrap().is_some());
    }
    let rest = Run::open(&b).unwrap().run(0, |_| {}).unwrap();
    let rows = |d: &std::path::Path| -> Vec<_> {
        Run::open(d)
            .unwrap()
            .metrics
            .iter()
            .map(|m| m.without_time())
            .collect()
    };
    let ra = rows(&a);
    assert!(ra.len() >= 3, "several intervals: {}", ra.len());
    assert_eq!(ra, rows(&b));
    assert_eq!(whole.outcome, rest.outcome);
    assert_eq!(whole.teacher, rest.teacher);
    // Every interval (600 edge steps + 3 estimation episodes of 200) fits the budget, so each
    // was estimated with success queries against the upright box.
    assert!(ra.iter().all(|r| r.estimate.is_some()), "{ra:?}");
    assert_eq!(whole.teacher.queries, 3 * ra.len() as u64);
    assert_eq!(whole.teacher.illustrations, 10, "one request, served once");
    for d in [a, b] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// The simulated teacher of a `box` landmark hands out observations Pendulum really produced
/// (random-action rollouts from its resets), not points drawn in the box: cos² θ + sin² θ = 1
/// (to float32 precision) and |θ̇| ≤ 8, all inside the box, the same ones for the same request;
/// a box no rollout reaches is an error naming the landmark.
#[test]
fn box_illustrations_are_real_observations_inside_the_box() {
    if !available() {
        return;
    }
    use ilg::teacher::Teacher;
    use ilg::teacher::region::{BoxTeacher, Region};
    let env = ilg::env::any::AnyEnv::Gym(pendulum());
    let upright = Region::Box {
        low: vec![0.95, -0.32, -1.0],
        high: vec![1.0, 0.32, 1.0],
    };
    let unreachable = Region::Box {
        low: vec![-1.0, -1.0, 9.0],
        high: vec![1.0, 1.0, 10.0],
    };
    let names = vec!["hanging".to_string(), "upright".into(), "spinning".into()];
    let regions = vec![None, Some(upright.clone()), Some(unreachable)];
    let mut t = BoxTeacher::new(names.clone(), regions.clone(), 4)
        .exploring(env.clone(), 200)
        .explore_budget(5_000);
    let ill = t.request_illustration(1, &[0], 10).unwrap();
    assert_eq!(ill.len(), 10);
    for o in &ill {
        let r = o[0] * o[0] + o[1] * o[1];
        assert!((r - 1.0).abs() < 1e-6, "cos² + sin² = {r} in {o:?}");
        assert!(upright.contains(o, &[]), "{o:?} outside the box");
    }
    let mut distinct = ill.clone();
    distinct.dedup();
    assert!(distinct.len() > 5, "{ill:?}");
    let mut again = BoxTeacher::new(names, regions, 4)
        .exploring(env, 200)
        .explore_budget(5_000);
    assert_eq!(again.request_illustration(1, &[0], 10).unwrap(), ill);
    let e = t.request_illustration(2, &[0], 10).unwrap_err().to_string();
    assert!(
        e.contains("\"spinning\"") && e.contains("5000 env steps of random actions"),
        "{e}"
    );
}

/// `[env.gymnasium] explore_steps` caps the simulated teacher's exploration (and out of range
/// it is an error before any env is made).
#[test]
fn explore_steps_bound_the_teachers_search() {
    let with = |steps: &str| {
        let text = pendulum_example_text().replace(
            "rescale_actions = true",
            &format!("rescale_actions = true\nexplore_steps = {steps}"),
        );
        ilg::spec::Task::parse(std::path::Path::new("p.toml"), &text).unwrap()
    };
    for bad in ["0", "100_000_001"] {
        match ilg::run::world::World::new(&with(bad)) {
            Ok(_) => panic!("explore_steps = {bad} was accepted"),
            Err(e) => assert!(
                e.to_string().contains("[env.gymnasium] explore_steps"),
                "{e}"
            ),
        }
    }
    if !available() {
        return;
    }
    use ilg::teacher::Teacher;
    let task = with("30");
    let world = ilg::run::world::World::new(&task).unwrap();
    let e = world
        .teacher(&task, 0)
        .unwrap()
        .request_illustration(1, &[0], 10)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("30 env steps of random actions") && e.contains("explore_steps"),
        "{e}"
    );
}

/// Can the bridge's Python import Gymnasium-Robotics (for its Dict-observation PointMaze)?
/// `.ci/run` installs it, and with `ILG_REQUIRE_GYM` set its absence is a failure.
fn robotics_available() -> bool {
    available() && python_imports(&["gymnasium_robotics", "mujoco"])
}

const POINT_MAZE: &str = "gymnasium_robotics:PointMaze_UMaze-v3";

/// A Dict observation (PointMaze: achieved_goal, desired_goal, observation) is flattened in
/// the space's key order, and the layout says where each key is.
#[test]
fn dict_observations_are_flattened_in_key_order() {
    if !robotics_available() {
        return;
    }
    let mut env = GymEnv::new(GymSpec {
        id: POINT_MAZE.into(),
        kwargs: Default::default(),
        rescale_actions: false,
    })
    .unwrap();
    let keys: Vec<(&str, usize)> = env
        .obs_keys()
        .iter()
        .map(|(k, n)| (k.as_str(), *n))
        .collect();
    assert_eq!(
        keys,
        [
            ("achieved_goal", 2),
            ("desired_goal", 2),
            ("observation", 4)
        ]
    );
    assert_eq!(env.obs_dim(), 8);
    let mut obs = [0.0; 8];
    env.reset(3, &mut obs);
    for t in 0..20 {
        // achieved_goal is the ball's position, the first two components of `observation`.
        assert_eq!(obs[0..2], obs[4..6], "step {t}: {obs:?}");
        env.step(&[0.7, -0.3], &mut obs);
    }
    assert!(obs[6].abs() + obs[7].abs() > 0.0, "it moved: {obs:?}");
    // Pendulum's observation is a Box: no keys.
    assert!(pendulum().obs_keys().is_empty());
}

/// A one-edge PointMaze task whose landmark is `landmark` (TOML).
fn point_maze_task(landmark: &str, extra: &str) -> String {
    format!(
        "name = \"UMazeCorner\"\n\
         [env.gymnasium]\nid = \"{POINT_MAZE}\"\n\
         [ilg]\nsource = \"S\"\n\
         [[ilg.vertex]]\nname = \"S\"\n\
         [[ilg.vertex]]\nname = \"G\"\nlandmark = {landmark}\n{extra}\n\
         [[ilg.edge]]\nfrom = \"S\"\nto = \"G\"\n\
         [planner]\nepisode_length = 100\n"
    )
}

/// Bounds by key land where the Dict layout puts the key, the rest unbounded; an unknown key,
/// a wrong size, or keys on a Box observation are errors naming the vertex and the cause.
#[test]
fn boxes_by_key_follow_the_dict_layout() {
    if !robotics_available() {
        return;
    }
    use ilg::run::world::World;
    use ilg::spec::Task;
    use ilg::teacher::region::Region;
    let parse = |src: &str| Task::parse(std::path::Path::new("t.toml"), src).unwrap();
    let task = parse(&point_maze_task(
        "{ box = { keys = { achieved_goal = { low = [0.5, -1.5], high = [1.5, -0.5] } } } }",
        "",
    ));
    let world = World::new(&task).unwrap();
    let inf = f64::INFINITY;
    assert_eq!(
        world.regions[1],
        Some(Region::Box {
            low: [vec![0.5, -1.5], vec![-inf; 6]].concat(),
            high: [vec![1.5, -0.5], vec![inf; 6]].concat(),
        })
    );
    let err = |landmark: &str| match World::new(&parse(&point_maze_task(landmark, ""))) {
        Ok(_) => panic!("{landmark} was accepted"),
        Err(e) => e.to_string(),
    };
    let e = err("{ box = { keys = { position = { low = [0.0], high = [1.0] } } } }");
    assert!(
        e.contains("\"G\"")
            && e.contains("`position`")
            && e.contains("achieved_goal, desired_goal, observation"),
        "{e}"
    );
    let e = err("{ box = { keys = { observation = { low = [0.0], high = [1.0] } } } }");
    assert!(e.contains("`observation` has 4 components"), "{e}");
    let pendulum = pendulum_example_text().replace(
        "{ box = { low = [0.95, -0.32, -1.0], high = [1.0, 0.32, 1.0] } }",
        "{ box = { keys = { theta = { low = [0.0], high = [1.0] } } } }",
    );
    match World::new(&parse(&pendulum)) {
        Ok(_) => panic!("keys on a Box observation were accepted"),
        Err(e) => assert!(
            e.to_string().contains("need a Dict observation space"),
            "{e}"
        ),
    }
}

/// The text of `examples/pendulum-upright.toml`.
fn pendulum_example_text() -> String {
    std::fs::read_to_string(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/pendulum-upright.toml"),
    )
    .unwrap()
}

/// A fresh temporary folder (named after `name`) holding `file` with `body` and a copy of
/// `examples/pendulum-upright.toml` whose "upright" vertex has `key = "file"`: the folder, the
/// task file and its text.
fn pendulum_task_with(
    name: &str,
    key: &str,
    file: &str,
    body: &str,
) -> (std::path::PathBuf, std::path::PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("ilg-gym-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(file), body).unwrap();
    let text = pendulum_example_text().replace(
        "name = \"upright\"",
        &format!("name = \"upright\"\n{key} = \"{file}\""),
    );
    let task_path = dir.join("task.toml");
    std::fs::write(&task_path, &text).unwrap();
    (dir, task_path, text)
}

/// The error the task file at `task_path` gets when its world makes the teacher (`what` names
/// the input that should have been refused).
fn teacher_error(task_path: &std::path::Path, what: &str) -> String {
    let task = ilg::spec::Task::resolve(task_path.to_str().unwrap()).unwrap();
    match ilg::run::world::World::new(&task)
        .unwrap()
        .teacher(&task, 2)
    {
        Ok(_) => panic!("{what} was accepted"),
        Err(e) => e.to_string(),
    }
}

/// `illustrations = "FILE"`: the teacher hands out the file's observations (the same for the
/// same request, only rows of the file), the run keeps a copy and resumes without the original;
/// a row outside the box, too few rows or a wrong length stop the run before it starts, naming
/// the vertex, the file and the row.
#[test]
fn an_illustrations_file_is_what_the_teacher_hands_out() {
    if !available() {
        return;
    }
    use ilg::run::Run;
    use ilg::teacher::Teacher;
    // Twelve upright observations: cos θ, sin θ, θ̇ with |θ| ≤ 0.3.
    let rows: Vec<[f64; 3]> = (0..12)
        .map(|i| {
            let th = -0.3 + 0.05 * i as f64;
            [th.cos(), th.sin(), 0.1 * (i as f64 - 6.0)]
        })
        .collect();
    let csv: String = rows
        .iter()
        .map(|r| format!("{},{},{}\n", r[0], r[1], r[2]))
        .collect();
    let (dir, task_path, text) = pendulum_task_with(
        "given",
        "illustrations",
        "upright.csv",
        &format!("cos,sin,dtheta\n{csv}"),
    );
    let task = ilg::spec::Task::resolve(task_path.to_str().unwrap()).unwrap();
    assert_eq!(
        task.ilg.vertices[1].illustrations,
        Some(dir.join("upright.csv"))
    );

    let world = ilg::run::world::World::new(&task).unwrap();
    let mut t = world.teacher(&task, 9).unwrap();
    let got = t.request_illustration(1, &[0], 10).unwrap();
    assert_eq!(got.len(), 10);
    for o in &got {
        assert!(
            rows.iter().any(|r| r[..] == o[..]),
            "{o:?} is not a row of the file"
        );
    }
    let mut distinct = got.clone();
    distinct.sort_by(|a, b| a.partial_cmp(b).unwrap());
    distinct.dedup();
    assert_eq!(distinct.len(), 10, "drawn without replacement");
    assert_eq!(
        world
            .teacher(&task, 9)
            .unwrap()
            .request_illustration(1, &[0], 10)
            .unwrap(),
        got
    );

    // A run keeps its own copy: it resumes after the original is gone.
    let run_dir = dir.join("run");
    {
        let mut run = tiny_run(&task, &text, &run_dir, &[400, 2000, 2, 100], 2);
        assert!(run.step().unwrap().is_some());
    }
    assert!(run_dir.join("illustrations/v1.csv").is_file());
    std::fs::remove_file(dir.join("upright.csv")).unwrap();
    let mut resumed = Run::open(&run_dir).unwrap();
    assert!(resumed.step().unwrap().is_some());

    let bad = |body: &str, wants: &[&str]| {
        std::fs::write(dir.join("upright.csv"), body).unwrap();
        let e = teacher_error(&task_path, &format!("{body:?}"));
        for w in wants.iter().chain(&["\"upright\"", "upright.csv"]) {
            assert!(e.contains(w), "{e}");
        }
    };
    bad(&csv.replace("\n", ",0\n"), &["row 1 has 4 values", "has 3"]);
    bad(
        &format!("{csv}-1,0,0\n"),
        &["row 13 is outside", "component 0 is -1"],
    );
    bad(
        &csv.lines().take(4).collect::<Vec<_>>().join("\n"),
        &["4 observations", "asks for 10"],
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `illustration_states = "FILE"`: each row is an env state (Pendulum's [θ, θ̇]); the teacher
/// hands out the observation the env gives in it. A state of the wrong size is an error naming
/// the file and the row.
#[test]
fn illustration_states_become_the_envs_observations() {
    if !available() {
        return;
    }
    use ilg::teacher::Teacher;
    let states: Vec<[f64; 2]> = (0..10)
        .map(|i| [0.03 * i as f64 - 0.15, 0.1 * i as f64 - 0.5])
        .collect();
    let jsonl: String = states
        .iter()
        .map(|s| format!("[{}, {}]\n", s[0], s[1]))
        .collect();
    let (dir, task_path, _) =
        pendulum_task_with("states", "illustration_states", "upright.jsonl", &jsonl);
    let task = ilg::spec::Task::resolve(task_path.to_str().unwrap()).unwrap();
    assert!(task.ilg.vertices[1].illustrations_are_states);
    let world = ilg::run::world::World::new(&task).unwrap();
    let got = world
        .teacher(&task, 2)
        .unwrap()
        .request_illustration(1, &[0], 10)
        .unwrap();
    for o in &got {
        // Pendulum's observation is float32: [cos θ, sin θ, θ̇].
        let s = states
            .iter()
            .find(|s| (s[1] - o[2]).abs() < 1e-6)
            .unwrap_or_else(|| panic!("{o:?} is no state's observation"));
        assert!(
            (o[0] - s[0].cos()).abs() < 1e-6 && (o[1] - s[0].sin()).abs() < 1e-6,
            "{o:?} vs {s:?}"
        );
    }
    std::fs::write(dir.join("upright.jsonl"), "[0.1, 0.2, 0.3]\n").unwrap();
    let e = teacher_error(&task_path, "a state of 3 values");
    assert!(
        e.contains("upright.jsonl: row 1") && e.contains("`state` has 2"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `illustration_states` on a Gymnasium-Robotics maze: each row is the ball's qpos then qvel
/// (the PointMaze env wraps the MuJoCo ball); the observation read back has the ball where the
/// row put it (`achieved_goal` and `observation`), and a goal as a reset draws it, which varies
/// from row to row (the U-maze's goal cell is drawn at each reset).
#[test]
fn point_maze_states_become_observations_with_the_goals_resets_draw() {
    if !robotics_available() {
        return;
    }
    use ilg::teacher::Teacher;
    // Cell (1, 1) of the U-maze has its centre at x = -1, y = 1.
    let states: Vec<[f64; 4]> = (0..12)
        .map(|i| {
            let f = i as f64 / 11.0;
            [-1.2 + 0.4 * f, 0.8 + 0.3 * f, 0.5 - f, 0.2 * f]
        })
        .collect();
    let jsonl: String = states.iter().map(|s| format!("{s:?}\n")).collect();
    let dir = std::env::temp_dir().join(format!("ilg-gym-pmstates-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("corner.jsonl"), jsonl).unwrap();
    let task_path = dir.join("task.toml");
    std::fs::write(
        &task_path,
        point_maze_task(
            "{ box = { keys = { achieved_goal = { low = [-1.4, 0.6], high = [-0.6, 1.4] } } } }",
            "illustration_states = \"corner.jsonl\"",
        ),
    )
    .unwrap();
    let task = ilg::spec::Task::resolve(task_path.to_str().unwrap()).unwrap();
    let world = ilg::run::world::World::new(&task).unwrap();
    let got = world
        .teacher(&task, 4)
        .unwrap()
        .request_illustration(1, &[0], 10)
        .unwrap();
    assert_eq!(got.len(), 10);
    for o in &got {
        // [achieved_goal (2), desired_goal (2), observation: x, y, vx, vy]
        let s = states
            .iter()
            .find(|s| s[..] == o[4..8])
            .unwrap_or_else(|| panic!("{o:?} is no row's ball"));
        assert_eq!(o[0..2], s[0..2], "{o:?}");
    }
    let mut goals: Vec<[f64; 2]> = got.iter().map(|o| [o[2], o[3]]).collect();
    goals.sort_by(|a, b| a.partial_cmp(b).unwrap());
    goals.dedup();
    assert!(goals.len() > 1, "every row has the goal {goals:?}");

    // The ball's state is 4 values; 2 are an error naming the file and the row.
    std::fs::write(dir.join("corner.jsonl"), "[-1.0, 1.0]\n").unwrap();
    let e = teacher_error(&task_path, "a state of 2 values");
    assert!(
        e.contains("corner.jsonl: row 1") && e.contains("qpos (2) then qvel (2)"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `ilg render` on a Gymnasium-Robotics maze: the bridge gives the maze's grid and cell size,
/// box landmarks on `achieved_goal` are drawn as rectangles, and positions are read from
/// `achieved_goal`; an env that is no maze says so.
#[test]
fn gymnasium_robotics_mazes_are_drawn_with_their_box_landmarks() {
    if !robotics_available() {
        return;
    }
    use ilg::env::any::AnyEnv;
    use ilg::report::render::{Mark, MazePicture, render_svg};
    use ilg::run::world::World;
    let task = ilg::spec::Task::parse(
        std::path::Path::new("t.toml"),
        &point_maze_task(
            "{ box = { keys = { achieved_goal = { low = [-1.4, 0.6], high = [-0.6, 1.4] } } } }",
            "",
        ),
    )
    .unwrap();
    let world = World::new(&task).unwrap();
    let AnyEnv::Gym(env) = &world.env else {
        panic!("not a Gymnasium env")
    };
    let grid = env.maze_grid().unwrap();
    // Gymnasium-Robotics' U-maze.
    assert_eq!(
        grid.map,
        [
            vec![1, 1, 1, 1, 1],
            vec![1, 0, 0, 0, 1],
            vec![1, 1, 1, 0, 1],
            vec![1, 0, 0, 0, 1],
            vec![1, 1, 1, 1, 1],
        ]
    );
    assert_eq!(grid.scaling, 1.0);
    assert_eq!(world.position_offset(), 0, "achieved_goal comes first");
    let pic = MazePicture::of_gym_maze(&grid, &world.regions, world.position_offset());
    assert_eq!(
        pic.marks,
        [
            None,
            Some(Mark::Rect {
                low: [-1.4, 0.6],
                high: [-0.6, 1.4]
            })
        ]
    );
    let svg = render_svg(&task, &pic, &[vec![[-1.0, 1.0], [0.0, 1.0], [1.0, 1.0]]]).unwrap();
    // The background, 18 wall cells, the landmark's fill and outline.
    assert_eq!(svg.matches("<rect").count(), 1 + 18 + 2, "{svg}");
    assert_eq!(svg.matches("<polyline").count(), 1, "one trajectory");
    assert!(svg.contains(">\nG\n</text>"), "the landmark's label");

    let e = pendulum().maze_grid().unwrap_err().to_string();
    assert!(e.contains("not a Gymnasium-Robotics maze"), "{e}");
}

/// HRM needs a dense reward per RM transition, which a box landmark does not give: the run
/// is refused before anything is written, naming the vertex.
#[test]
fn hrm_refuses_box_landmarks_naming_the_vertex() {
    if !available() {
        return;
    }
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/pendulum-upright.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let task = ilg::spec::Task::parse(&path, &text).unwrap();
    let info = crate::hrm_info(&task, 0, 1, Default::default());
    let dir = std::env::temp_dir().join(format!("ilg-hrm-box-{}", std::process::id()));
    let err = ilg::baseline::run_hrm(&dir, Some((&task, &text, &info)), 1, &mut |_| true)
        .expect_err("HRM on a box landmark is refused")
        .to_string();
    assert!(
        err.contains("\"upright\"") || err.contains("upright"),
        "names the vertex: {err}"
    );
    assert!(
        err.contains("box landmark") && err.contains("dense reward"),
        "says why: {err}"
    );
    assert!(!dir.exists(), "nothing written");
}

/// The point-mass simulator against MuJoCo on maps no fixture has: `python/record_point_maze.py`
/// records Gymnasium-Robotics PointMaze on 3 random maps (random sizes, walls, cell sizes 0.3 to
/// 1.3 m; starts at rest, moving, above the clip; actions held 3 to 40 steps, some beyond the
/// clip), 4 episodes of 300 steps each, with a new seed each run (ILG_FUZZ_SEED fixes it), and
/// each episode is replayed. The open loop must hold 1e-6 over 200 steps, as for the fixtures.
/// Per step (re-synced), most episodes hold the fixtures' 1e-12 (~3e-14 typically); about 1 in
/// 200 does not, up to 1.5e-10 in 1,000 episodes tried: a ball resting on a wall, where
/// MuJoCo's Newton solver stops at its tolerance (1e-8) with a residual normal velocity of
/// ~1e-10 m/s and this simulator solves the contact exactly. So every episode must hold 1e-9 per
/// step and at least 10 of the 12 the fixtures' 1e-12.
#[test]
fn the_maze_simulator_matches_mujoco_on_random_maps() {
    if !robotics_available() {
        return;
    }
    use ilg::env::maze::recording::Recording;
    let python = std::env::var("ILG_PYTHON").unwrap_or_else(|_| "python3".into());
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python/record_point_maze.py");
    let seed = crate::fuzz_seed() % (1 << 31);
    let out = std::env::temp_dir().join(format!("ilg-random-maps-{}", std::process::id()));
    std::fs::remove_dir_all(&out).ok();
    let rec = std::process::Command::new(&python)
        .arg(&script)
        .arg(&out)
        .args(["--seed", &seed.to_string()])
        .output()
        .unwrap();
    assert!(
        rec.status.success(),
        "the recorder failed: {}",
        String::from_utf8_lossy(&rec.stderr)
    );
    let mut exact = 0;
    for k in 0..3 {
        let file = out.join(format!("map-{k}.json"));
        let r = Recording::load(&file).unwrap();
        assert_eq!(r.episodes.len(), 4);
        for (e, d) in r.replay(200).iter().enumerate() {
            let at = format!(
                "seed {seed}, map {k} (s = {}), episode {e}",
                r.maze_size_scaling
            );
            assert_eq!((d.steps, d.open_loop_steps), (300, 200), "{at}");
            assert!(d.open_loop <= 1e-6, "{at}: open loop {:e}", d.open_loop);
            assert!(d.per_step <= 1e-9, "{at}: per step {:e}", d.per_step);
            exact += (d.per_step <= 1e-12) as usize;
        }
    }
    assert!(
        exact >= 10,
        "seed {seed}: only {exact} of 12 episodes within 1e-12 per step"
    );
    std::fs::remove_dir_all(&out).ok();
}
