//! The Stack env against robosuite (built with `--features stack` after `scripts/setup-stack`):
//! replay of the recorded fixture, the demonstrator, the reset distribution and the occlusion
//! test against robosuite's own segmentation render (these two run robosuite's Python, found
//! at `ILG_STACK_PYTHON` or `target/stack-venv/bin/python`).

use std::path::{Path, PathBuf};
use std::process::Command;

use ilg::env::Env;
use ilg::env::config::{Demonstrator, StackSpec};
use ilg::env::stack::replay::{Fixture, replay};
use ilg::env::stack::{Scene, StackEnv};
use ilg::teacher::stack::{DEMO_STEPS, Goal, demonstrate};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn env(outward: bool) -> StackEnv {
    let scene = Scene::load_default().expect("the Stack model (run scripts/setup-stack)");
    StackEnv::new(
        scene,
        StackSpec {
            outward_view: outward,
            ..StackSpec::default()
        },
    )
}

fn python() -> PathBuf {
    std::env::var_os("ILG_STACK_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("target/stack-venv/bin/python"))
}

/// Runs python/ilg_stack.py with `args` in robosuite's venv (MuJoCo's library on the path,
/// headless EGL rendering unless MUJOCO_GL says otherwise).
fn robosuite(args: &[&str]) {
    let py = python();
    let lib = Command::new(&py)
        .args([
            "-c",
            "import mujoco, os; print(os.path.dirname(mujoco.__file__))",
        ])
        .output()
        .expect("robosuite's Python (scripts/setup-stack)");
    let lib = String::from_utf8(lib.stdout).unwrap().trim().to_string();
    let out = Command::new(&py)
        .arg(repo().join("python/ilg_stack.py"))
        .args(args)
        .env("LD_LIBRARY_PATH", lib)
        .env(
            "MUJOCO_GL",
            std::env::var("MUJOCO_GL").unwrap_or_else(|_| "egl".into()),
        )
        .output()
        .expect("run python/ilg_stack.py");
    assert!(
        out.status.success(),
        "python/ilg_stack.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs python/ilg_stack.py's `op` (STATES.json OUT.json) on the recorded `qpos` and returns
/// what it wrote.
fn robosuite_on_states(op: &str, qpos: &[Vec<f64>]) -> serde_json::Value {
    let dir = std::env::temp_dir();
    let states = dir.join(format!("ilg-{op}-in-{}.json", std::process::id()));
    let out = dir.join(format!("ilg-{op}-out-{}.json", std::process::id()));
    std::fs::write(&states, serde_json::json!({ "qpos": qpos }).to_string()).unwrap();
    robosuite(&[op, states.to_str().unwrap(), out.to_str().unwrap()]);
    let theirs = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    std::fs::remove_file(&states).ok();
    std::fs::remove_file(&out).ok();
    theirs
}

#[test]
fn the_controller_and_observation_replay_robosuites_episodes() {
    let path = repo().join("crates/ilg/tests/data/stack/stack_fixture_dev.json.gz");
    let fx = Fixture::load(&path).unwrap();
    let mut e = env(false);
    let (mut steps, mut off) = (0, 0);
    for (k, ep) in fx.episodes.iter().enumerate() {
        let d = replay(&mut e, &fx, ep, 50);
        assert!(d.open_loop <= 1e-6, "episode {k}: open loop {d:?}");
        assert_eq!(d.disagreements, 0, "episode {k}: landmark flags {d:?}");
        // Per step: the controller's first-substep controls, from the recorded state, equal
        // robosuite's; the state after the step too, except where MuJoCo's Newton solver
        // sits on a branch point that any last-bit difference in the torques decides
        // (docs/stack.md): at most one step in 500.
        assert!(
            d.first_ctrl <= 1e-8,
            "episode {k}: first-substep controls differ by {:e}",
            d.first_ctrl
        );
        assert!(
            d.obs <= 1e-8 || d.steps_beyond(1e-8) > 0,
            "episode {k}: obs55 {d:?}"
        );
        steps += d.steps;
        off += d.steps_beyond(1e-8);
    }
    assert!(off * 500 <= steps, "{off} of {steps} steps beyond 1e-8");
}

#[test]
fn the_demonstrator_stacks_both_ways() {
    for demonstrator in [Demonstrator::Varied, Demonstrator::Fixed] {
        let mut e = with_demonstrator(demonstrator);
        for goal in [Goal::Stack(0), Goal::Stack(1)] {
            let n = 10;
            let ok = (0..n)
                .filter(|&k| {
                    let mut any = false;
                    demonstrate(&mut e, goal, 40 + k, DEMO_STEPS, |_, t, _| {
                        any |= goal.reached(t)
                    });
                    any
                })
                .count();
            assert!(ok >= 9, "{demonstrator:?} {goal:?}: {ok} of {n}");
        }
    }
}

fn with_demonstrator(demonstrator: Demonstrator) -> StackEnv {
    let e = env(false);
    StackEnv::new(
        e.scene().clone(),
        StackSpec {
            demonstrator,
            ..e.spec().clone()
        },
    )
}

/// Where the gripper holds cube A (gripper minus cube centre) when its bottom is first 2.1 cm
/// up, and the highest the cube is carried, over `n` demonstrations of grasp A → A on B.
fn grips_and_lifts(demonstrator: Demonstrator, n: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut e = with_demonstrator(demonstrator);
    let goal = Goal::Stack(0);
    let (mut grips, mut lifts) = (Vec::new(), Vec::new());
    for k in 0..n {
        let (mut grip, mut top) = (None, 0.0f64);
        demonstrate(&mut e, goal, 300 + k, DEMO_STEPS, |obs, t, _| {
            if grip.is_none() && Goal::Lift(0).reached(t) {
                grip = Some([0, 1, 2].map(|i| obs[21 + i] - t.cube[0][i]));
            }
            top = top.max(t.cube[0][2]);
        });
        grips.extend(grip);
        lifts.push(top);
    }
    (grips, lifts)
}

fn spread(xs: impl Iterator<Item = f64> + Clone) -> f64 {
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
        (l.min(x), h.max(x))
    });
    hi - lo
}

#[test]
fn the_varied_demonstrator_grips_and_carries_in_many_ways() {
    // App. E.1: noise in the scripted policy "so that it covers a variety of grip locations
    // and arm paths". The fixed script grips the cube's centre and lifts to 15 cm every time
    // (its ±0.1 action noise moves both by a few millimetres); the varied one draws them.
    let n = 12;
    let (fixed_grips, fixed_lifts) = grips_and_lifts(Demonstrator::Fixed, n);
    let (varied_grips, varied_lifts) = grips_and_lifts(Demonstrator::Varied, n);
    assert_eq!(fixed_grips.len(), n as usize);
    assert_eq!(varied_grips.len(), n as usize);
    // Along x and z. Along y the spread stays small (measured 7.2 mm of the 16 mm drawn, fixed
    // 3.1 mm): the closing fingers probably re-centre the cube there; not asserted.
    for axis in [0, 2] {
        let f = spread(fixed_grips.iter().map(|g| g[axis]));
        let v = spread(varied_grips.iter().map(|g| g[axis]));
        assert!(
            v > 0.008 && v > 1.8 * f,
            "grip axis {axis}: spread {v} varied vs {f} fixed"
        );
    }
    let (f, v) = (
        spread(fixed_lifts.iter().copied()),
        spread(varied_lifts.iter().copied()),
    );
    assert!(
        v > 0.04 && v > 3.0 * f,
        "carried height: spread {v} varied vs {f} fixed"
    );
}

#[test]
fn same_seed_same_episode() {
    let (mut a, mut b) = (env(true), env(true));
    let (mut oa, mut ob) = (vec![0.0; 55], vec![0.0; 55]);
    a.reset(9, &mut oa);
    b.reset(9, &mut ob);
    assert_eq!(oa, ob);
    let mut script = ilg::env::stack::demo::Script::new(0);
    for _ in 0..40 {
        let act = script.act(&a);
        a.step(&act, &mut oa);
        b.step(&act, &mut ob);
        assert_eq!(oa, ob);
    }
    b.reset(10, &mut ob);
    a.reset(9, &mut oa);
    assert_ne!(oa, ob);
}

#[test]
fn outwardview_masks_what_the_camera_cannot_see() {
    let mut e = env(true);
    let mut obs = vec![0.0; 55];
    let mut hidden_b = 0;
    for seed in 0..20 {
        e.reset(seed, &mut obs);
        let [a, b] = e.visible();
        assert!(
            a,
            "seed {seed}: cube A, nearer the camera, is seen at reset"
        );
        if !b {
            hidden_b += 1;
            assert!(obs[39..46].iter().chain(&obs[49..55]).all(|&x| x == -2.0));
        }
        assert!(obs[32..39].iter().all(|&x| x != -2.0));
    }
    assert!(
        hidden_b >= 15,
        "A hides B at most resets ({hidden_b} of 20)"
    );
}

/// Kolmogorov–Smirnov distance between two samples.
fn ks(mut a: Vec<f64>, mut b: Vec<f64>) -> f64 {
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        if a[i] <= b[j] {
            i += 1;
        } else {
            j += 1;
        }
        d = d.max((i as f64 / a.len() as f64 - j as f64 / b.len() as f64).abs());
    }
    d
}

#[test]
fn resets_follow_robosuites_distribution() {
    let n = 400;
    let out = std::env::temp_dir().join(format!("ilg-resets-{}.json", std::process::id()));
    robosuite(&["resets", &n.to_string(), out.to_str().unwrap()]);
    let theirs: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    std::fs::remove_file(&out).ok();
    let mut e = env(false);
    let mut obs = vec![0.0; 55];
    let mut ours = Vec::new();
    for seed in 0..n as u64 {
        e.reset(seed, &mut obs);
        let q = e.data().qpos().to_vec();
        let yaw = |i: usize| (2.0 * q[i + 6].atan2(q[i + 3])).rem_euclid(std::f64::consts::TAU);
        ours.push((q[9], q[16], yaw(9), yaw(16), q[..7].to_vec()));
    }
    let col = |f: &dyn Fn(&serde_json::Value) -> f64| theirs.iter().map(f).collect::<Vec<_>>();
    let x = |v: &serde_json::Value, i: usize| v["x"][i].as_f64().unwrap();
    // KS critical distance at α = 0.001 for two samples of 400: 1.95·√(2/400) ≈ 0.138.
    let crit = 1.95 * (2.0 / n as f64).sqrt();
    let checks: Vec<(&str, Vec<f64>, Vec<f64>)> = vec![
        ("x_A", col(&|v| x(v, 0)), ours.iter().map(|o| o.0).collect()),
        ("x_B", col(&|v| x(v, 1)), ours.iter().map(|o| o.1).collect()),
        (
            "x_B - x_A",
            col(&|v| x(v, 1) - x(v, 0)),
            ours.iter().map(|o| o.1 - o.0).collect(),
        ),
        (
            "yaw A",
            col(&|v| v["yaw"][0].as_f64().unwrap()),
            ours.iter().map(|o| o.2).collect(),
        ),
        (
            "joint 4",
            col(&|v| v["arm"][3].as_f64().unwrap()),
            ours.iter().map(|o| o.4[3]).collect(),
        ),
    ];
    for (name, a, b) in checks {
        let d = ks(a, b);
        assert!(d < crit, "{name}: KS distance {d:.3} ≥ {crit:.3}");
    }
    assert!(
        ours.iter()
            .all(|o| o.1 - o.0 >= 0.05 && o.0.abs() < 0.2 && o.1.abs() < 0.2)
    );
}

#[test]
fn occlusion_agrees_with_robosuites_segmentation_render() {
    if std::env::var_os("ILG_STACK_NO_GL").is_some() {
        eprintln!("skipped: ILG_STACK_NO_GL (no offscreen rendering here)");
        return;
    }
    let mut e = env(true);
    let mut qpos: Vec<Vec<f64>> = Vec::new();
    let mut ours = Vec::new();
    let mut obs = vec![0.0; 55];
    for k in 0..10u64 {
        e.reset(700 + k, &mut obs);
        let mut script = ilg::env::stack::demo::Script::new((k % 2) as usize);
        for t in 0..80 {
            if t % 5 == 0 {
                let q = e.data().qpos().to_vec();
                ours.push(e.sees_at(&q));
                qpos.push(q);
            }
            let a = script.act(&e);
            e.step(&a, &mut obs);
        }
    }
    let theirs: Vec<[bool; 2]> =
        serde_json::from_value(robosuite_on_states("segment", &qpos)["visible"].clone()).unwrap();
    assert_eq!(theirs.len(), ours.len());
    let agree = ours.iter().zip(&theirs).filter(|(a, b)| a == b).count();
    assert_eq!(agree, ours.len(), "{agree} of {} states agree", ours.len());
    assert!(theirs.iter().any(|v| !v[1]) && theirs.iter().any(|v| v[1]));
}

#[test]
fn stackchoice_illustrations_follow_the_path() {
    use ilg::env::cubes::GraspRule;
    use ilg::teacher::Teacher;
    use ilg::teacher::region::Region;
    use ilg::teacher::stack::StackTeacher;
    // start, grasp A, grasp B, stack (either order), as in StackChoice.
    let regions = vec![
        None,
        Some(Region::Grasp {
            cube: 0,
            rule: GraspRule::Bottom,
        }),
        Some(Region::Grasp {
            cube: 1,
            rule: GraspRule::Bottom,
        }),
        Some(Region::Stacked { top: None }),
    ];
    let names = ["start", "grasp A", "grasp B", "stack"]
        .map(String::from)
        .to_vec();
    let mut t = StackTeacher::new(names, regions, env(false), 3);
    let (a_pos, b_pos) = (32, 39);
    for (path, top) in [(vec![0, 1], 0), (vec![0, 2], 1)] {
        let ill = t.request_illustration(3, &path, 4).unwrap();
        assert_eq!(ill.len(), 4);
        for o in &ill {
            let (za, zb) = (o[a_pos + 2], o[b_pos + 2]);
            let (hi, lo) = if top == 0 { (za, zb) } else { (zb, za) };
            assert!(
                hi > lo + 0.03,
                "path {path:?}: the grasped cube is on top ({za}, {zb})"
            );
            // A released tower: the gripper open, not the instant the finger pads part.
            let gap = ilg::env::cubes::finger_gap(o);
            assert!(
                gap >= ilg::teacher::stack::RELEASED_GAP,
                "path {path:?}: the fingers {gap} m apart"
            );
        }
        // The same request, the same answer.
        assert_eq!(t.request_illustration(3, &path, 4).unwrap(), ill);
    }
    // Grasp illustrations: that cube's bottom lifted ≥ 0.021 m.
    for (v, c) in [(1, 0), (2, 1)] {
        for o in t.request_illustration(v, &[0], 3).unwrap() {
            let z = o[if c == 0 { a_pos } else { b_pos } + 2];
            assert!(
                z - 0.02 - 0.8 >= 0.021,
                "grasp {c}: bottom at {}",
                z - 0.02 - 0.8
            );
        }
    }
}

/// Under the centre reading a grasp landmark holds at every reset (the cubes are dropped from
/// 1 cm); the teacher's entry step is where a demonstration lifts the cube after it has
/// landed, as with the bottom reading a few steps later, never the reset.
#[test]
fn a_centre_read_grasp_is_entered_at_the_lift_not_at_the_reset() {
    use ilg::env::cubes::{GraspRule, Truth};
    use ilg::teacher::stack::StackTeacher;
    use ilg::teacher::{Rollout, Teacher, region::Region};
    let names = ["start", "grasp A (centre)", "grasp A (bottom)"]
        .map(String::from)
        .to_vec();
    let rule = |rule| Some(Region::Grasp { cube: 0, rule });
    let regions = vec![None, rule(GraspRule::Centre), rule(GraspRule::Bottom)];
    let mut t = StackTeacher::new(names, regions, env(false), 5);
    let mut e = env(false);
    for seed in [11, 12, 13] {
        let mut r = Rollout::with_truth(e.obs_dim(), Truth::DIM);
        let mut truths = Vec::new();
        let lifted = demonstrate(&mut e, Goal::Lift(0), seed, 60, |obs, truth, _| {
            if truths.len() < 60 {
                let mut v = vec![0.0; Truth::DIM];
                truth.write(&mut v);
                r.push_with(obs, &v);
                truths.push(*truth);
            }
        })
        .expect("the demonstrator lifts A within 60 steps");
        assert!(truths[0].lifted(0, GraspRule::Centre), "dropped at reset");
        let centre = t.query_success(1, &r).unwrap();
        let bottom = t.query_success(2, &r).unwrap();
        assert!(
            centre.success && bottom.success,
            "seed {seed}: held at step 60"
        );
        let (c, b) = (centre.entry_step.unwrap(), bottom.entry_step.unwrap());
        assert_eq!(b, lifted, "seed {seed}");
        assert!(
            c > 0 && c <= b && !truths[c - 1].lifted(0, GraspRule::Centre),
            "seed {seed}: centre entry {c}, bottom {b}"
        );
    }
}

/// HRM's dense Stack rewards are robosuite's own `staged_rewards()` terms (reach and grasp,
/// lift and align, and the stack test they feed): compared on states of noisy pick-and-place
/// demonstrations, set in robosuite's env and in ours.
#[test]
fn hrm_stack_rewards_are_robosuites_staged_rewards() {
    use rand::SeedableRng;
    let mut e = env(false);
    let mut qpos: Vec<Vec<f64>> = Vec::new();
    let mut obs = vec![0.0; 55];
    for k in 0..6u64 {
        e.reset(900 + k, &mut obs);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(k);
        let mut script = ilg::env::stack::demo::Script::new(0);
        for t in 0..160 {
            if t % 4 == 0 {
                qpos.push(e.data().qpos().to_vec());
            }
            let a = ilg::env::stack::demo::noisy(&script.act(&e), 0.1, &mut rng);
            e.step(&a, &mut obs);
        }
    }
    let theirs: Vec<[f64; 3]> =
        serde_json::from_value(robosuite_on_states("staged", &qpos)["staged"].clone()).unwrap();
    assert_eq!(theirs.len(), qpos.len());
    let (mut grasped, mut lifted, mut stacked) = (0, 0, 0);
    for (q, r) in qpos.iter().zip(&theirs) {
        let (t, eef) = e.truth_at(q);
        let (reach, lift) = (t.reach_reward(0, eef), t.lift_reward(0));
        let stack = if !t.grasped[0] && lift > 0.0 && t.touching {
            2.0
        } else {
            0.0
        };
        assert!(
            (reach - r[0]).abs() < 1e-9 && (lift - r[1]).abs() < 1e-9 && stack == r[2],
            "ours (reach, lift, stack) = ({reach}, {lift}, {stack}), robosuite's {r:?}"
        );
        grasped += usize::from(r[0] > 0.25);
        lifted += usize::from(r[1] > 0.0);
        stacked += usize::from(r[2] > 0.0);
    }
    // The states cover every stage: grasped, lifted and stacked, and none of them.
    assert!(
        grasped > 5 && lifted > 5 && stacked > 0,
        "{grasped} {lifted} {stacked}"
    );
    assert!(theirs.iter().any(|r| r[0] < 0.25 && r[1] == 0.0));
}

/// `ilg baseline hrm` on StackAB: the 55-D observations and 7-D actions reach the options, and
/// every stored step carries its labels (three landmark flags, then robosuite's reach term of
/// the grasp edge and the lift term of the stack edge).
#[test]
fn hrm_runs_on_stack_ab_with_robosuites_staged_rewards() {
    use ilg::baseline::hrm::HrmConfig;
    let path = repo().join("tasks/stack-ab.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let task = ilg::spec::Task::parse(&path, &text).unwrap();
    let info = crate::hrm_info(
        &task,
        0,
        1,
        HrmConfig {
            hidden: 16,
            meta_hidden: 8,
            batch_size: 8,
            budget_steps: 300,
            eval_every: 150,
            train_every: 50,
            train_steps: 2,
            replay_capacity: 1000,
            ..HrmConfig::default()
        },
    );
    let dir = std::env::temp_dir().join(format!("ilg-hrm-stack-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let r = ilg::baseline::run_hrm(&dir, Some((&task, &text, &info)), 2, &mut |_| true)
        .unwrap()
        .unwrap();
    assert_eq!((r.env_steps, r.episodes, r.horizon), (300, 2, 190));
    let l = ilg::learn::checkpoint::Loaded::read(&dir.join("checkpoint.safetensors")).unwrap();
    let obs = l.f32("agent.replay.obs").unwrap();
    let width = 55 + 3 + 2;
    assert_eq!(obs.len(), 300 * width);
    for row in obs.chunks_exact(width) {
        let labels = &row[55..];
        assert!(labels[..3].iter().all(|&f| f == 0.0 || f == 1.0));
        // The reach term is in (0, 0.5] everywhere; the cube never leaves the table here.
        assert!(labels[3] > 0.0 && labels[3] <= 0.5, "{labels:?}");
        assert_eq!(labels[4], 0.0, "{labels:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `yaw_range`: the cubes' yaw at reset is drawn in [0, yaw_range), the rest of the reset
/// (arm, cube x) is the default's for the same seed; at 0 no cube is turned; the demonstrator
/// still stacks with a quarter-turn range (a cube looks the same turned by π/2).
#[test]
fn the_yaw_range_bounds_the_cubes_turn_and_leaves_the_rest_of_the_reset() {
    let full = env(false);
    let with_range = |r: f64| {
        StackEnv::new(
            full.scene().clone(),
            StackSpec {
                yaw_range: r,
                ..full.spec().clone()
            },
        )
    };
    let quarter = std::f64::consts::FRAC_PI_2;
    let (mut a, mut b, mut z) = (full.clone(), with_range(quarter), with_range(0.0));
    let mut obs = vec![0.0; 55];
    let mut widest: f64 = 0.0;
    for seed in 0..200 {
        a.reset(seed, &mut obs);
        b.reset(seed, &mut obs);
        z.reset(seed, &mut obs);
        let (qa, qb, qz) = (a.data().qpos(), b.data().qpos(), z.data().qpos());
        for c in [9, 16] {
            let yaw = (2.0 * qb[c + 6].atan2(qb[c + 3])).rem_euclid(std::f64::consts::TAU);
            assert!(yaw < quarter, "seed {seed}: yaw {yaw} outside [0, π/2)");
            widest = widest.max(yaw);
            assert_eq!(&qz[c + 3..c + 7], &[1.0, 0.0, 0.0, 0.0], "seed {seed}");
            assert_eq!(qa[c], qb[c], "seed {seed}: the cube's x");
            assert_eq!(qa[c], qz[c], "seed {seed}: the cube's x");
        }
        assert_eq!(&qa[..7], &qb[..7], "seed {seed}: the arm");
    }
    assert!(widest > 0.9 * quarter, "yaws up to {widest} only");
    let mut b = with_range(quarter);
    let ok = (0..10)
        .filter(|&k| {
            let mut any = false;
            demonstrate(&mut b, Goal::Stack(0), 40 + k, DEMO_STEPS, |_, t, _| {
                any |= Goal::Stack(0).reached(t)
            });
            any
        })
        .count();
    assert!(ok >= 9, "{ok} of 10 demonstrations stacked A on B");
}
