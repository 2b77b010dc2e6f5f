//! The Stack env's own measurements (needs `--features stack` and `scripts/setup-stack`):
//!
//! `stack_steps speed STEPS [--outward]` — env steps/s of the scripted noisy demonstrator with
//! a soft reset every 80 steps (what `bench/stack` compares with robosuite), then the same
//! physics replayed alone (recorded controls through mj_step1/mj_step2: the floor); JSON.
//!
//! `stack_steps demo EPISODES [--fixed]` — the scripted demonstrator's (varied, or with
//! `--fixed` the fixtures' script) any-time success within 200 steps on StackAB (A on B),
//! StackBA (B on A) and StackChoice (either), and the step each reading of the grasp rule
//! first fires on its pick-ups; JSON.
//!
//! `stack_steps visible EPISODES OUT.json` — qpos and the outward camera's verdict (cube A /
//! cube B visible) after every step of Outwardview demonstrations, for the occlusion test.

use std::time::Instant;

use ilg::env::Env;
use ilg::env::config::{Demonstrator, StackSpec};
use ilg::env::cubes::GraspRule;
use ilg::env::stack::{Scene, StackEnv};
use ilg::teacher::stack::{DEMO_STEPS, Goal, demonstrate};

fn env(outward: bool) -> StackEnv {
    let scene = Scene::load_default().unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    StackEnv::new(
        scene,
        StackSpec {
            outward_view: outward,
            ..StackSpec::default()
        },
    )
}

fn speed(steps: usize, outward: bool) {
    use ilg::env::stack::demo::{Script, noisy};
    use rand::SeedableRng;
    let mut e = env(outward);
    let mut obs = vec![0.0; e.obs_dim()];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut ctrl: Vec<f64> = Vec::with_capacity(steps * 25 * 9);
    let mut starts = Vec::new();
    let t0 = Instant::now();
    let mut script = Script::new(0);
    for t in 0..steps {
        if t % 80 == 0 {
            e.reset(t as u64, &mut obs);
            script = Script::new(0);
            let mut s = Vec::new();
            e.data().get_state(&mut s);
            starts.push((s, e.osc().initial_joint));
        }
        let a = noisy(&script.act(&e), 0.1, &mut rng);
        e.step(&a, &mut obs);
    }
    let full = t0.elapsed().as_secs_f64();
    // The same steps again, recording each substep's controls (not timed), then the physics
    // alone replaying them.
    let mut r = env(false);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for t in 0..steps {
        if t % 80 == 0 {
            r.reset(t as u64, &mut obs);
            script = Script::new(0);
        }
        let a = noisy(&script.act(&r), 0.1, &mut rng);
        r.advance_with(&a, |_, c| ctrl.extend_from_slice(c));
        r.observe_raw(&mut obs);
    }
    let mut p = env(false);
    let t0 = Instant::now();
    for t in 0..steps {
        if t % 80 == 0 {
            let (s, j) = &starts[t / 80];
            p.reset_to(s, *j, &mut obs);
        }
        p.physics_substeps(&ctrl[t * 25 * 9..(t + 1) * 25 * 9]);
    }
    let physics = t0.elapsed().as_secs_f64();
    println!(
        "{{\"steps\": {steps}, \"outward\": {outward}, \"seconds\": {full}, \"physics_seconds\": {physics}}}"
    );
}

fn demo(episodes: u64, demonstrator: Demonstrator) {
    let plain = env(false);
    let mut e = StackEnv::new(
        plain.scene().clone(),
        StackSpec {
            demonstrator,
            ..plain.spec().clone()
        },
    );
    let mut report = Vec::new();
    for (name, goals) in [
        ("StackAB", vec![Goal::Stack(0)]),
        ("StackBA", vec![Goal::Stack(1)]),
        ("StackChoice", vec![Goal::Stack(0), Goal::Stack(1)]),
    ] {
        let (mut ok, mut centre, mut bottom, mut lifted) = (0, 0usize, 0usize, 0usize);
        for k in 0..episodes {
            // StackChoice: the demonstrator picks one order per episode (alternating);
            // either counts.
            let goal = goals[k as usize % goals.len()];
            let (mut c, mut b) = (None, None);
            let mut step = 0;
            let mut any = false;
            let (mut was_c, mut was_b) = (true, true);
            // The first step each reading turns true after being false: at reset the cubes
            // still drop 1 cm, and their centres are then 0.03 m above the table.
            demonstrate(&mut e, goal, 1000 + k, DEMO_STEPS, |_, truth, _| {
                let top = goal.top();
                let (now_c, now_b) = (
                    truth.lifted(top, GraspRule::Centre),
                    truth.lifted(top, GraspRule::Bottom),
                );
                if c.is_none() && now_c && !was_c {
                    c = Some(step);
                }
                if b.is_none() && now_b && !was_b {
                    b = Some(step);
                }
                (was_c, was_b) = (now_c, now_b);
                any |= truth.stacked(0) || truth.stacked(1);
                step += 1;
            });
            ok += usize::from(any);
            if let (Some(c), Some(b)) = (c, b) {
                centre += c;
                bottom += b;
                lifted += 1;
            }
        }
        report.push(format!(
            "{{\"task\": \"{name}\", \"episodes\": {episodes}, \"successes\": {ok}, \"lifted\": {lifted}, \"mean_first_step_centre\": {:.2}, \"mean_first_step_bottom\": {:.2}}}",
            centre as f64 / lifted.max(1) as f64,
            bottom as f64 / lifted.max(1) as f64
        ));
    }
    println!("[{}]", report.join(",\n "));
}

fn visible(episodes: u64, out: &str) {
    let mut e = env(true);
    let mut qpos = Vec::new();
    let mut seen = Vec::new();
    for k in 0..episodes {
        let goal = Goal::Stack((k % 2) as usize);
        let mut obs = vec![0.0; e.obs_dim()];
        e.reset(5000 + k, &mut obs);
        let mut script = ilg::env::stack::demo::Script::new(goal.top());
        for t in 0..80 {
            if t % 4 == 0 {
                let q = e.data().qpos().to_vec();
                seen.push(e.sees_at(&q));
                qpos.push(q);
            }
            let a = script.act(&e);
            e.step(&a, &mut obs);
        }
    }
    let json = serde_json::json!({ "qpos": qpos, "visible": seen });
    std::fs::write(out, json.to_string()).expect("write");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("speed") => speed(
            args.get(2).and_then(|s| s.parse().ok()).unwrap_or(4000),
            args.iter().any(|a| a == "--outward"),
        ),
        Some("rays") => {
            let mut e = env(false);
            let mut obs = vec![0.0; 55];
            e.reset(3, &mut obs);
            let q = e.data().qpos().to_vec();
            let t0 = Instant::now();
            let mut v = [false; 2];
            for _ in 0..1000 {
                v = e.sees_at(&q);
            }
            println!(
                "sees_at x1000: {:?} {:.3} ms each",
                v,
                t0.elapsed().as_secs_f64()
            );
        }
        Some("demo") => demo(
            args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200),
            if args.iter().any(|a| a == "--fixed") {
                Demonstrator::Fixed
            } else {
                Demonstrator::Varied
            },
        ),
        Some("visible") => visible(
            args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10),
            args.get(3).map_or("visible.json", String::as_str),
        ),
        _ => eprintln!(
            "usage: stack_steps speed STEPS [--outward] | demo EPISODES | visible EPISODES OUT.json"
        ),
    }
}
