//! The maze family: the demonstrator, the simulated teacher, the env's reset.

use ilg::env::Env;
use ilg::run::maze_task::MazeTask;
use ilg::spec::Task;
use ilg::teacher::{Rollout, Teacher};

const MAZES: [&str; 6] = [
    "diagonal-maze-3x3",
    "diagonal-maze-5x5",
    "diagonal-maze-7x7",
    "diagonal-maze-7x7-coarse",
    "maze4x4-fine",
    "maze4x4-coarse",
];

#[test]
fn the_demonstrator_reaches_the_final_landmark_in_99_percent_of_1000_episodes() {
    for name in MAZES {
        let task = Task::resolve(name).unwrap();
        let mut mt = MazeTask::new(&task).unwrap();
        let demo = mt.demonstrator();
        let episodes = 1000;
        let reached = (0..episodes)
            .filter(|&k| demo.run(&mut mt.env, k, mt.horizon).reached.is_some())
            .count();
        let rate = reached as f64 / episodes as f64;
        println!(
            "{name}: demonstrator success {rate:.3} ({reached}/{episodes}), horizon {}",
            mt.horizon
        );
        assert!(rate >= 0.99, "{name}: {rate}");
    }
}

#[test]
fn illustrations_are_in_the_disk_and_repeat_for_the_same_request() {
    let task = Task::resolve("diagonal-maze-3x3").unwrap();
    let mt = MazeTask::new(&task).unwrap();
    let mut teacher = mt.teacher(&task, 11).unwrap();
    let g = task.ilg.vertex_id("G").unwrap();
    let one = task.ilg.vertex_id("1").unwrap();
    let a = teacher.request_illustration(g, &[0, one], 10).unwrap();
    let b = teacher.request_illustration(g, &[0, one], 10).unwrap();
    assert_eq!(a, b, "same request, same answer");
    let c = teacher.request_illustration(g, &[0], 10).unwrap();
    assert_ne!(a, c, "another path, another draw");
    let disk = mt.disks[g].unwrap();
    assert_eq!(
        a[0],
        vec![disk.center[0], disk.center[1], 0.0, 0.0],
        "first at the centre"
    );
    assert!(
        a.iter()
            .all(|o| disk.contains(o) && o[2] == 0.0 && o[3] == 0.0)
    );
    // Room (0, 2) of the 19x19 map at s = 0.6: cell (3, 15) -> (3.6, 3.6).
    assert!((disk.center[0] - 3.6).abs() < 1e-12 && (disk.center[1] - 3.6).abs() < 1e-12);
}

#[test]
fn success_queries_judge_the_last_step_and_report_the_entry_step() {
    let task = Task::resolve("diagonal-maze-3x3").unwrap();
    let mt = MazeTask::new(&task).unwrap();
    let mut teacher = mt.teacher(&task, 0).unwrap();
    let one = task.ilg.vertex_id("1").unwrap();
    let c = mt.disks[one].unwrap().center;
    let mut r = Rollout::new(4);
    r.push(&[c[0] - 2.0, c[1], 0.0, 0.0]);
    r.push(&[c[0] - 0.4, c[1], 0.0, 0.0]);
    r.push(&[c[0] + 0.6, c[1], 0.0, 0.0]);
    r.push(&[c[0], c[1] + 0.3, 0.0, 0.0]);
    let v = teacher.query_success(one, &r).unwrap();
    assert!(v.success);
    assert_eq!(v.entry_step, Some(1));
    r.push(&[c[0] + 0.51, c[1], 0.0, 0.0]);
    let v = teacher.query_success(one, &r).unwrap();
    assert!(!v.success && v.entry_step.is_none());
}

#[test]
fn reset_noise_is_uniform_within_a_quarter_cell_and_seeded() {
    let task = Task::resolve("diagonal-maze-3x3").unwrap();
    let mut mt = MazeTask::new(&task).unwrap();
    let mut obs = [0.0; 4];
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for seed in 0..2000 {
        mt.env.reset(seed, &mut obs);
        for x in &obs[..2] {
            let d = x + 3.6;
            lo = lo.min(d);
            hi = hi.max(d);
        }
        assert_eq!(&obs[2..], &[0.0, 0.0]);
    }
    assert!(
        lo >= -0.15 && hi < 0.15 && lo < -0.14 && hi > 0.14,
        "{lo} {hi}"
    );
    let mut again = [0.0; 4];
    mt.env.reset(7, &mut obs);
    mt.env.reset(7, &mut again);
    assert_eq!(obs, again);
}

#[test]
fn a_batch_of_envs_steps_like_each_env_alone() {
    use ilg::env::{Outcome, VecEnv};
    let task = Task::resolve("diagonal-maze-3x3").unwrap();
    let mt = MazeTask::new(&task).unwrap();
    let mut batch = VecEnv::new(vec![mt.env.clone(); 3]);
    let mut alone: Vec<_> = vec![mt.env.clone(); 3];
    let (mut obs, mut out) = (vec![0.0; 12], vec![Outcome::default(); 3]);
    batch.reset(&[1, 2, 3], &mut obs);
    let mut single = [0.0; 4];
    for (k, e) in alone.iter_mut().enumerate() {
        e.reset(k as u64 + 1, &mut single);
        assert_eq!(&obs[4 * k..4 * k + 4], &single);
    }
    for t in 0..300 {
        let acts: Vec<f64> = (0..6)
            .map(|i| ((t * 7 + i * 3) % 11) as f64 / 5.0 - 1.0)
            .collect();
        batch.step(&acts, &mut obs, &mut out);
        for (k, e) in alone.iter_mut().enumerate() {
            e.step(&acts[2 * k..2 * k + 2], &mut single);
            assert_eq!(&obs[4 * k..4 * k + 4], &single, "env {k} step {t}");
        }
    }
}
