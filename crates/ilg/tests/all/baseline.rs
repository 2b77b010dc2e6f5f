//! Baselines: behaviour cloning learns DiagonalMaze3x3 from demonstrations, deterministically,
//! and rejects bad settings by name.

use ilg::baseline::bc::BcConfig;
use ilg::baseline::{BcInfo, BcResult, load_bc_policy, run_bc};
use ilg::spec::Task;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ilg-bc-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

/// A small, quick BC configuration on DiagonalMaze3x3.
fn small() -> BcConfig {
    BcConfig {
        demos: 20,
        hidden: 64,
        eval_every: 250,
        patience: 4,
        max_steps: 3000,
        lr: 1e-3,
        ..BcConfig::default()
    }
}

fn run(seed: u64, dir: &Path) -> (BcResult, String) {
    let (path, text) = Task::resolve_text("diagonal-maze-3x3").unwrap();
    let task = Task::parse(&path, &text).unwrap();
    let info = BcInfo {
        header: ilg::run::RunHeader::now(seed, &task, 0),
        bc: small(),
    };
    let r = run_bc(&task, &text, &info, dir, 200, &mut |_, _| {}).unwrap();
    (r, std::fs::read_to_string(dir.join("metrics.csv")).unwrap())
}

#[test]
fn bc_clones_the_demonstrator_on_diagonal_maze_3x3_deterministically() {
    let (a, b) = (tmp("a"), tmp("b"));
    let (ra, ma) = run(1, &a);
    assert!(
        ra.eval.success_rate >= 0.9,
        "BC on 20 demonstrations reached only {}",
        ra.eval.success_rate
    );
    assert_eq!(ra.failed_demos, 0);
    assert!(ra.train_pairs > 20 * 50 && ra.val_pairs > 5 * 50, "{ra:?}");
    // The same seed gives the same losses, row for row (the wall-clock column aside).
    let (rb, mb) = run(1, &b);
    let strip = |m: &str| -> Vec<String> {
        m.lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(strip(&ma), strip(&mb));
    assert_eq!(ra.eval, rb.eval);
    // The saved network is the kept one: it acts like the result says.
    let (p, horizon) = load_bc_policy(&a.join("policy.safetensors")).unwrap();
    // The evaluation horizon of every method: 2 route edges × (400 + 15 slack).
    assert_eq!((horizon, ra.eval.horizon), (830, 830));
    // `ilg eval` of the finished run measures the saved network as the run's end did.
    let (_, again) = ilg::baseline::evaluate_saved_baseline(&a, 200)
        .unwrap()
        .unwrap();
    assert_eq!(again, ra.eval);
    assert!(
        ilg::baseline::evaluate_saved_baseline(&a.join("missing"), 10).is_err(),
        "not a run directory"
    );
    assert_eq!(p.net.sizes, vec![4, 64, 64, 2]);
    for d in [a, b] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn bc_settings_are_checked_by_name() {
    let mut c = BcConfig::default();
    c.apply_override("bc.hidden=128").unwrap();
    assert_eq!(c.hidden, 128);
    let e = c.apply_override("bc.hiden=128").unwrap_err().to_string();
    assert!(e.contains("bc.hiden") && e.contains("hidden"), "{e}");
    let e = c.apply_override("bc.lr=\"fast\"").unwrap_err().to_string();
    assert!(e.contains("bc.lr=\"fast\""), "{e}");
    let e = c
        .apply_override("learner.hidden=1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bc.<key>"), "{e}");
    c.apply_override("bc.demos=0").unwrap();
    assert!(c.validate().unwrap_err().to_string().contains("bc.demos"));
}

/// The final landmark's illustrations file stays the task's own (resolved against the task
/// file's folder) in the derived task, which is parsed from elsewhere.
#[test]
fn rce_end_to_end_keeps_the_final_landmarks_illustrations_file() {
    use ilg::baseline::rce::{RceVariant, end_to_end_task};
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/gym/reacher-tip.toml"),
    )
    .unwrap();
    let task = Task::parse(Path::new("/data/tasks/reacher.toml"), &text).unwrap();
    let want = Path::new("/data/tasks/reacher-at-target.jsonl");
    assert_eq!(task.ilg.vertices[1].illustrations.as_deref(), Some(want));
    let derived = end_to_end_task(&task, &text, 10, RceVariant::Plain).unwrap();
    let t = Task::parse(Path::new("/elsewhere/derived.toml"), &derived).unwrap();
    let g = t.ilg.finals[0];
    assert_eq!(
        t.ilg.vertices[g].illustrations.as_deref(),
        Some(want),
        "{derived}"
    );
    assert!(t.ilg.vertices[g].illustrations_are_states);
}

#[test]
fn rce_end_to_end_is_the_one_edge_ilg_source_to_final() {
    use ilg::baseline::rce::{RceVariant, end_to_end_task};
    for (name, edges) in [("diagonal-maze-3x3", 2), ("maze4x4-fine", 6)] {
        let (path, text) = Task::resolve_text(name).unwrap();
        let task = Task::parse(&path, &text).unwrap();
        let derived = end_to_end_task(&task, &text, 1000, RceVariant::Plain).unwrap();
        let t = Task::parse(Path::new("derived.toml"), &derived).unwrap();
        assert_eq!(t.ilg.len(), 2, "{derived}");
        assert_eq!(t.ilg.edges.len(), 1);
        assert_eq!(t.ilg.finals.len(), 1);
        assert_eq!(t.planner.illustration_count, 1000);
        assert_eq!(
            t.planner.episode_length,
            edges * task.planner.episode_length
        );
        assert_eq!(t.learner, task.learner);
        assert_eq!(t.env, task.env);
        // The paper's baseline asks nothing; it is judged over the original task's horizon.
        assert_eq!(t.planner.estimation, ilg::planner::Estimation::NoQueries);
        let h = edges * (task.planner.episode_length + task.planner.horizon_slack);
        assert_eq!(t.planner.eval_horizon, Some(h));
        assert_eq!(
            t.planner.eval_horizon_for(1),
            task.planner.eval_horizon_for(edges)
        );
        let variant = end_to_end_task(&task, &text, 1000, RceVariant::Estimated).unwrap();
        let v = Task::parse(Path::new("derived.toml"), &variant).unwrap();
        assert_eq!(v.planner.estimation, task.planner.estimation);
        assert_eq!(v.planner.eval_horizon, Some(h));
        let (s, g) = (t.ilg.source, t.ilg.finals[0]);
        assert_eq!(t.ilg.name(s), task.ilg.name(task.ilg.source));
        assert_eq!(t.ilg.name(g), task.ilg.name(task.ilg.finals[0]));
    }
    let (path, text) = Task::resolve_text("diagonal-maze-3x3").unwrap();
    let task = Task::parse(&path, &text).unwrap();
    assert!(
        end_to_end_task(&task, &text, 0, RceVariant::Plain)
            .unwrap_err()
            .to_string()
            .contains("at least 1")
    );
}

#[test]
fn hrm_stopped_and_resumed_equals_an_uninterrupted_run() {
    use ilg::baseline::hrm::HrmConfig;
    use ilg::baseline::run_hrm;
    let (task, text, info) = two_rooms_hrm(
        2,
        5,
        HrmConfig {
            hidden: 16,
            meta_hidden: 8,
            batch_size: 16,
            meta_batch_size: 4,
            random_steps: 300,
            budget_steps: 1500,
            eval_every: 500,
            ..HrmConfig::default()
        },
    );
    let (a, b) = (tmp("hrm-a"), tmp("hrm-b"));
    let whole = run_hrm(&a, Some((&task, &text, &info)), 10, &mut |_| true)
        .unwrap()
        .unwrap();
    // Stopped after the first evaluation, as a kill after its checkpoint would.
    let mut seen = 0;
    let stopped = run_hrm(&b, Some((&task, &text, &info)), 10, &mut |_| {
        seen += 1;
        false
    })
    .unwrap();
    assert!(stopped.is_none() && seen == 1);
    assert!(b.join("checkpoint.safetensors").exists() && !b.join("result.json").exists());
    let resumed = run_hrm(&b, None, 10, &mut |_| true).unwrap().unwrap();
    assert_eq!(whole.env_steps, 1500);
    assert_eq!(
        (resumed.env_steps, resumed.best_step, resumed.success_rate),
        (whole.env_steps, whole.best_step, whole.success_rate)
    );
    let rows = |d: &Path| -> Vec<String> {
        std::fs::read_to_string(d.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(rows(&a), rows(&b));
    assert_eq!(
        rows(&a).len(),
        4,
        "a header and evaluations at 500, 1000, 1500 steps"
    );
    // The kept hierarchy is the same, weight for weight.
    let weights = |d: &Path| {
        let l = ilg::learn::checkpoint::Loaded::read(&d.join("policy.safetensors")).unwrap();
        (l.f32("hrm.options").unwrap(), l.f32("hrm.meta").unwrap())
    };
    assert!(weights(&a) == weights(&b), "the kept hierarchies differ");
    // Byte for byte, too: the metadata is written in a fixed order.
    assert!(
        std::fs::read(a.join("policy.safetensors")).unwrap()
            == std::fs::read(b.join("policy.safetensors")).unwrap(),
        "policy.safetensors differs"
    );
    // And the agents at the end of training, trained across the stop, are the same too.
    let last = |d: &Path| {
        let l = ilg::learn::checkpoint::Loaded::read(&d.join("checkpoint.safetensors")).unwrap();
        (
            l.f32("agent.options.actor").unwrap(),
            l.f32("agent.options.critic").unwrap(),
            l.f32("agent.meta").unwrap(),
            l.f32("agent.options.critic_opt.v").unwrap(),
        )
    };
    let (la, lb) = (last(&a), last(&b));
    assert!(la == lb, "the agents differ after the resume");
    assert!(
        la.0 == weights(&a).0,
        "the policy kept is the final hierarchy (the paper's protocol), not a selected one"
    );
    // `ilg eval` of the finished run measures the saved hierarchy as the run's end did.
    let (_, again) = ilg::baseline::evaluate_saved_baseline(&a, 10)
        .unwrap()
        .unwrap();
    assert_eq!(
        (again.success_rate, again.episodes, again.horizon),
        (whole.success_rate, whole.episodes, whole.horizon)
    );
    for d in [a, b] {
        std::fs::remove_dir_all(d).ok();
    }
}

mod diffusion {
    use super::tmp;
    use ilg::baseline::diffusion::DiffusionConfig;
    use ilg::baseline::diffusion_run::{DiffusionInfo, DiffusionResult, run_diffusion};
    use ilg::spec::Task;
    use std::path::{Path, PathBuf};

    /// A Diffusion Policy small enough for the default suite.
    fn small() -> DiffusionConfig {
        DiffusionConfig {
            demos: 40,
            val_demos: 4,
            down_dims: vec![16, 32, 32],
            step_embed: 16,
            epochs: 6,
            batch_size: 32,
            warmup_steps: 50,
            lr: 1e-3,
            val_windows: 64,
            ..DiffusionConfig::default()
        }
    }

    fn start(dir: &Path, stop_after: Option<usize>) -> Option<DiffusionResult> {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/two-rooms.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let task = Task::parse(&path, &text).unwrap();
        let info = DiffusionInfo {
            header: ilg::run::RunHeader::now(2, &task, 0),
            diffusion: small(),
        };
        let mut progress = |row: &ilg::baseline::diffusion_run::DiffusionRow, _: bool| {
            stop_after.is_none_or(|n| row.epoch < n)
        };
        run_diffusion(
            dir,
            Some((&task, &text, &info)),
            100,
            &mut progress,
            &mut |_| {},
        )
        .unwrap()
    }

    fn strip(dir: &Path) -> Vec<String> {
        std::fs::read_to_string(dir.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    }

    #[test]
    fn diffusion_policy_learns_two_rooms_and_resumes_to_the_same_result() {
        let (a, b) = (tmp("dp-a"), tmp("dp-b"));
        let ra = start(&a, None).expect("runs to its end");
        assert!(
            ra.eval.success_rate >= 0.8,
            "Diffusion Policy on 40 demonstrations of the two-room task: {}",
            ra.eval.success_rate
        );
        assert_eq!(ra.epochs, 6);
        assert!(ra.best_val_mse.is_some() && ra.best_epoch >= 1);
        // Stopped after epoch 3 (as a kill at that checkpoint), then resumed: the same rows
        // and result as the uninterrupted run.
        assert!(start(&b, Some(3)).is_none());
        let rb = run_diffusion(&b, None, 100, &mut |_, _| true, &mut |_| {})
            .unwrap()
            .unwrap();
        assert_eq!(strip(&a), strip(&b));
        assert_eq!(ra.eval, rb.eval);
        assert_eq!(
            (ra.best_epoch, ra.best_val_mse),
            (rb.best_epoch, rb.best_val_mse)
        );
        // A finished run is not resumed again; the policy file reads back with its horizon.
        let e = run_diffusion(&b, None, 100, &mut |_, _| true, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("finished"), "{e}");
        let (p, horizon) =
            ilg::baseline::diffusion_run::load_diffusion_policy(&a.join("policy.safetensors"))
                .unwrap();
        assert_eq!(horizon, ra.eval.horizon);
        drop(p);
        for d in [a, b] {
            std::fs::remove_dir_all(d).ok();
        }
    }

    #[test]
    fn diffusion_settings_are_checked_by_name() {
        let mut c = DiffusionConfig::default();
        c.apply_override("diffusion.down_dims=[16,32]").unwrap();
        assert_eq!(c.down_dims, vec![16, 32]);
        let e = c
            .apply_override("diffusion.epoch=3")
            .unwrap_err()
            .to_string();
        assert!(e.contains("diffusion.epoch") && e.contains("epochs"), "{e}");
        c.apply_override("diffusion.down_dims=[12,24]").unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("diffusion.down_dims") && e.contains("groups"),
            "{e}"
        );
        assert!(DiffusionConfig::profile("fast").is_err());
    }
}

#[test]
fn hrm_with_the_authors_settings_learns_the_two_room_task() {
    use ilg::baseline::hrm::HrmConfig;
    use ilg::baseline::run_hrm;
    // The fork's settings (parameter noise, critic L2, 50 updates per 100 steps, dense
    // reward) at 64 units and a 40k-step budget.
    let (task, text, info) = two_rooms_hrm(
        0,
        10,
        HrmConfig {
            hidden: 64,
            budget_steps: 40_000,
            eval_every: 20_000,
            ..HrmConfig::default()
        },
    );
    let dir = tmp("hrm-learns");
    let r = run_hrm(&dir, Some((&task, &text, &info)), 200, &mut |_| true)
        .unwrap()
        .unwrap();
    assert!(r.success_rate >= 0.9, "{r:?}");
    // `ilg eval` of the saved hierarchy: the same rollouts, and every route landmark's reach
    // (the source's at the reset; the final's whenever the task succeeds).
    let (_, e) = ilg::baseline::evaluate_saved_baseline(&dir, 200)
        .unwrap()
        .unwrap();
    assert_eq!(e.success_rate, r.success_rate);
    let route: Vec<_> = e.reach.iter().map(|&(v, _)| v).collect();
    assert_eq!(route, [task.ilg.source, task.ilg.finals[0]], "{e:?}");
    assert_eq!(e.reach[0].1, 1.0, "{e:?}");
    assert_eq!(e.reach[1].1, e.success_rate, "{e:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The two-room example task, its text, and the run.json settings of an HRM test run on it.
fn two_rooms_hrm(
    seed: u64,
    eval_episodes: usize,
    hrm: ilg::baseline::hrm::HrmConfig,
) -> (Task, String, ilg::baseline::HrmInfo) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/two-rooms.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let task = Task::parse(&path, &text).unwrap();
    let info = crate::hrm_info(&task, seed, eval_episodes, hrm);
    (task, text, info)
}

/// HRM's reward machine of StackChoice-Outwardview: each grasp edge rewards reaching its cube,
/// each edge into the "either" stack rewards lifting the cube its source vertex grasped.
#[test]
fn hrm_on_stack_choice_rewards_the_grasped_cube_on_top() {
    use ilg::baseline::hrm::{Dense, RewardMachine};
    use ilg::env::config::EnvSpec;
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tasks/stack-choice-outwardview.toml");
    let task = Task::parse(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
    let Some(EnvSpec::RobosuiteStack(spec)) = &task.env else {
        panic!("a Stack task")
    };
    let regions = ilg::run::world::stack_regions(&task.ilg, spec);
    let rm = RewardMachine::new(&task.ilg, regions).unwrap();
    let name = |v: usize| task.ilg.name(v).to_string();
    let edges: Vec<(String, String, Dense)> = rm
        .edges
        .iter()
        .zip(&rm.dense)
        .map(|(&(u, v), &d)| (name(u), name(v), d))
        .collect();
    let want = [
        ("start", "grasp A", Dense::Reach(0)),
        ("start", "grasp B", Dense::Reach(1)),
        ("grasp A", "stack", Dense::Lift(0)),
        ("grasp B", "stack", Dense::Lift(1)),
    ];
    assert_eq!(edges.len(), want.len());
    for (got, want) in edges.iter().zip(want) {
        assert_eq!((got.0.as_str(), got.1.as_str(), got.2), want);
    }
    // A step's labels: which landmarks hold (on the true state), then the dense rewards.
    let truth = {
        let t = ilg::env::cubes::Truth {
            cube: [[0.1, 0.0, 0.87], [0.1, 0.0, 0.82]],
            grasped: [false, false],
            touching: true,
        };
        let mut v = [0.0; ilg::env::cubes::Truth::DIM];
        t.write(&mut v);
        v
    };
    let mut obs = vec![0.0; 55];
    obs[21..24].copy_from_slice(&[0.1, 0.0, 0.92]);
    let mut labels = vec![0.0; rm.label_dim()];
    rm.label(&obs, &truth, &mut labels);
    // A on B: A is lifted (its bottom 0.05 m up), the stack holds; neither cube is grasped.
    assert_eq!(&labels[..4], &[0.0, 1.0, 0.0, 1.0]);
    let reach_a = 0.25 * (1.0 - (10.0f64 * 0.05).tanh());
    assert!((labels[4] - reach_a).abs() < 1e-6, "{labels:?}");
    assert!(
        (labels[6] - 1.5).abs() < 1e-6 && labels[7] == 0.0,
        "{labels:?}"
    );
}

/// `ilg render` of an HRM run: rollouts of the saved hierarchy from the evaluation starts, each
/// ending at the horizon or once it enters the final landmark (as the evaluation judges it).
#[test]
fn hrm_runs_are_drawn_from_their_saved_hierarchy() {
    use ilg::baseline::hrm::HrmConfig;
    use ilg::baseline::{Drawn, baseline_rollouts, run_hrm};
    use ilg::env::Env;
    let (task, text, info) = two_rooms_hrm(
        0,
        2,
        HrmConfig {
            hidden: 16,
            budget_steps: 2000,
            eval_every: 1000,
            ..HrmConfig::default()
        },
    );
    let dir = tmp("hrm-drawn");
    run_hrm(&dir, Some((&task, &text, &info)), 4, &mut |_| true)
        .unwrap()
        .unwrap();
    let Some((t, Drawn::Positions(paths))) = baseline_rollouts(&dir, 3).unwrap() else {
        panic!("an HRM run is drawn as positions");
    };
    assert_eq!((t.name.as_str(), paths.len()), ("TwoRooms", 3));
    let world = ilg::run::world::World::new(&task).unwrap();
    let mut env = world.env.clone();
    let mut obs = vec![0.0; env.obs_dim()];
    let final_v = task.ilg.finals[0];
    for (k, p) in paths.iter().enumerate() {
        env.reset(ilg::run::EVAL_SEED + k as u64, &mut obs);
        assert_eq!(p[0], [obs[0] as f32 as f64, obs[1] as f32 as f64]);
        assert!(p.len() >= 2 && p.len() <= world.eval_horizon + 1);
        let last = p[p.len() - 1];
        let inside = world.inside(final_v, &[last[0], last[1], 0.0, 0.0], &[]);
        // A rollout that stopped before the horizon did so because it entered the final.
        assert!(p.len() == world.eval_horizon + 1 || inside, "path {k}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Fuzzing the baseline loaders: finished BC, Diffusion Policy and HRM runs of the two-cell
/// corridor, their files (policy.safetensors with its checksum rewritten to match, run.json,
/// task.toml, checksums.json) damaged a few hundred times, then evaluated and drawn from the
/// saved policy, and stopped Diffusion Policy and HRM runs damaged and resumed: every case ends
/// in a value or an error, never a panic. Directed: Diffusion Policy files whose normalisation
/// or shape does not fit the network are refused by name (they used to index out of range when
/// the policy acted, and to ask for a network too large to allocate). The seed changes per run
/// unless ILG_FUZZ_SEED fixes it.
#[test]
fn damaged_baseline_run_files_never_panic_the_loaders() {
    use ilg::baseline::{baseline_rollouts, evaluate_saved_baseline};
    use rand::SeedableRng;
    let root = tmp("fuzz-baselines");
    let runs = ilg::fuzz::baseline_runs(&root).unwrap();
    let dp = &runs.finished[1];
    // Directed: Diffusion Policy files rewritten with one setting that does not fit the
    // network, each refused by name (the first used to index out of range when the policy
    // acted, the second to ask for a network too large to allocate).
    let rewritten = |key: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        use ilg::learn::checkpoint::{Loaded, TensorFile};
        let bad = tmp("fuzz-dp-rewritten");
        ilg::fuzz::copy_dir(dp, &bad).unwrap();
        let file = bad.join("policy.safetensors");
        let l = Loaded::read(&file).unwrap();
        let mut tf = TensorFile::default();
        tf.f32("dp.net".into(), &l.f32("dp.net").unwrap());
        for k in [
            "dp.shape",
            "dp.settings",
            "dp.obs_norm",
            "dp.act_norm",
            "dp.seed",
            "dp.horizon",
        ] {
            let mut v: serde_json::Value = l.meta(k).unwrap();
            if k == key {
                edit(&mut v);
            }
            tf.meta(k.into(), &v);
        }
        tf.write(&file).unwrap();
        let bytes = std::fs::read(&file).unwrap();
        ilg::fuzz::match_checksums(&bad, "policy.safetensors", &bytes).unwrap();
        let e = match evaluate_saved_baseline(&bad, 2) {
            Ok(_) => panic!("{key}: the rewritten policy file was accepted"),
            Err(e) => e.to_string(),
        };
        std::fs::remove_dir_all(bad).ok();
        e
    };
    let e = rewritten("dp.obs_norm", &|v| {
        for part in ["scale", "offset"] {
            v[part].as_array_mut().unwrap().pop();
        }
    });
    assert!(
        e.contains("policy file: dp.obs_norm (3 and 3 values)") && e.contains("dp.shape"),
        "{e}"
    );
    let e = rewritten("dp.shape", &|v| {
        v["act_dim"] = serde_json::json!(u64::MAX / 2)
    });
    assert!(e.contains("act_dim must be 1 to"), "{e}");
    let seed = crate::fuzz_seed();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let files = ilg::fuzz::BASELINE_FILES;
    let copy = tmp("fuzz-baseline-copy");
    // A fresh copy of `base` in `copy` with its file `f` damaged (and its checksum matched).
    let damage = |base: &Path, f: &str, copy: &Path, rng: &mut rand_chacha::ChaCha8Rng| {
        std::fs::remove_dir_all(copy).ok();
        ilg::fuzz::copy_dir(base, copy).unwrap();
        ilg::fuzz::damage(base, copy, f, rng).unwrap();
    };
    let mut opened = 0;
    for k in 0..450 {
        let base = &runs.finished[k % 3];
        let f = files[(k / 3) % files.len()];
        damage(base, f, &copy, &mut rng);
        let r = std::panic::catch_unwind(|| {
            let ok = evaluate_saved_baseline(&copy, 2).is_ok();
            let _ = baseline_rollouts(&copy, 2);
            ok
        });
        match r {
            Ok(ok) => opened += ok as usize,
            Err(_) => panic!(
                "seed {seed}, case {k}: damage to {f} of {} panicked",
                base.display()
            ),
        }
    }
    // Some damage (a changed comment, a number that still fits) leaves a run usable: the cases
    // reached the loaders' success paths as well as their errors.
    assert!(opened > 0 && opened < 450, "{opened} of 450 cases opened");
    // Stopped runs (as a kill leaves them) with a damaged checkpoint, task.toml or
    // checksums.json, resumed: they train on or stop with an error.
    let files = ilg::fuzz::RESUME_FILES;
    for k in 0..90 {
        let base = &runs.stopped[k % 2];
        let f = files[(k / 2) % files.len()];
        damage(base, f, &copy, &mut rng);
        let r = std::panic::catch_unwind(|| ilg::fuzz::resume_baseline(&copy));
        assert!(
            r.is_ok(),
            "seed {seed}, resume case {k}: damage to {f} of {} panicked",
            base.display()
        );
    }
    for d in [root, copy] {
        std::fs::remove_dir_all(d).ok();
    }
}
