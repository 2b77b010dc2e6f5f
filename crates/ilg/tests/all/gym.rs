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
    let python = std::env::var("ILG_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = std::process::Command::new(&python)
        .args(["-c", "import gymnasium, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("ILG_REQUIRE_GYM").is_none(),
            "ILG_REQUIRE_GYM is set but `{python}` cannot import gymnasium and numpy"
        );
        eprintln!("skipped: `{python}` cannot import gymnasium and numpy (set ILG_PYTHON)");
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
    use ilg::run::{Run, RunInfo};
    use ilg::spec::Task;
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/pendulum-upright.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut task = Task::parse(&path, &text).unwrap();
    for o in [
        "planner.interval_length=600",
        "planner.budget_steps=3600",
        "planner.estimation_queries=3",
        "learner.hidden=16",
        "learner.batch_size=16",
        "learner.random_steps=200",
    ] {
        task.apply_override(o).unwrap();
    }
    let info = RunInfo {
        header: ilg::run::RunHeader {
            version: "test".into(),
            command: vec![],
            seed: 4,
            task: task.name.clone(),
            eval_episodes: 3,
        },
        overrides: vec![],
        planner: task.planner.clone(),
        learner: task.learner.clone(),
        kernels: String::new(),
        teacher: "simulated".into(),
    };
    Run::create(task, &text, info, dir).unwrap()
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
