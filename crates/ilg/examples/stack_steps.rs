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
//! `stack_steps hold RUN [EPISODES] [--first]` — where a StackAB run's path policy through its last
//! trained edge ends: per rollout (from the evaluation's reset seeds) the step `stack` is
//! first reached and whether it still holds at the path's horizon (what the estimate's query
//! asks) and later; of the rollouts that do not hold, what the cubes and the gripper are doing;
//! and how often A is lifted (at some step; still up at the first segment's end) and the tower
//! stacked, by the start's cube spacing and A's yaw. `--first`: the first edge's policy alone,
//! acting on past its horizon (what the grasp edge's estimates asked).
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

/// `shots N`: N StackAB demonstrations' states at the first stacked step, at the step a stack
/// illustration shows (the gripper open) and at their end.
fn shots(n: u64) {
    let mut e = env(false);
    for k in 0..n {
        let mut rows = Vec::new();
        let mut step = 0;
        let first = demonstrate(
            &mut e,
            Goal::Stack(0),
            5000 + k,
            DEMO_STEPS,
            |obs, truth, _| {
                rows.push((
                    step,
                    truth.stacked(0),
                    truth.grasped[0],
                    ilg::env::cubes::finger_gap(obs),
                    obs[46..49].to_vec(),
                ));
                step += 1;
            },
        );
        let show = |t: usize| {
            let (s, st, g, f, d) = &rows[t];
            format!(
                "t {s} stacked {st} grasped {g} fingers {f:.3} A-eef {:.3},{:.3},{:.3}",
                d[0], d[1], d[2]
            )
        };
        let stacked = rows.iter().filter(|r| r.1).count();
        match first {
            Some(t) => {
                let shown = rows
                    .iter()
                    .position(|r| r.1 && r.3 >= ilg::teacher::stack::RELEASED_GAP);
                println!(
                    "{k}: first [{}] illustrated [{}] end [{}] stacked steps {stacked}",
                    show(t),
                    shown.map_or("none".into(), show),
                    show(DEMO_STEPS)
                )
            }
            None => println!("{k}: never stacked"),
        }
    }
}

/// `hold`: see the module's doc.
fn hold(dir: &str, n: u64, first_only: bool) {
    let n = n.max(1);
    let run = ilg::run::Run::open(std::path::Path::new(dir)).unwrap_or_else(|e| {
        eprintln!("{dir}: {e}");
        std::process::exit(2)
    });
    let (mut policy, what) = run.shown_policy(None).unwrap_or_else(|e| {
        eprintln!("{dir}: {e}");
        std::process::exit(2)
    });
    if first_only {
        // The first edge's policy alone, acting on past its horizon.
        policy.segments.truncate(1);
    }
    let ilg::env::any::AnyEnv::Stack(env) = &run.world().env else {
        eprintln!("{dir}: not a Stack run");
        std::process::exit(2)
    };
    let mut env = (**env).clone();
    let horizons: Vec<usize> = policy.segments.iter().map(|(_, h)| *h).collect();
    let h = policy.horizon();
    let eval_h = run.world().eval_horizon;
    let steps = h.max(eval_h);
    println!("{dir}: {what}; segment horizons {horizons:?} (sum {h}), evaluation horizon {eval_h}");
    // Per step: rollouts stacked then; per rollout: first stacked step.
    let mut stacked_at = vec![0usize; steps + 1];
    let mut up_at = vec![0usize; steps + 1];
    let mut first: Vec<Option<usize>> = Vec::new();
    let mut ends = std::collections::BTreeMap::<&str, usize>::new();
    let mut grip_end = Vec::new();
    let (mut never_lifted, mut dropped_first) = (0usize, 0usize);
    let h0 = horizons.first().copied().unwrap_or(0);
    // Per rollout: the start (B's x minus A's, A's yaw folded into [0, pi/4]: 0 = square to
    // the table's axes, pi/4 = diagonal), whether A was ever lifted, whether it stacked.
    struct Start {
        gap: f64,
        yaw: f64,
        lifted: bool,
        held: bool,
        stacked: bool,
    }
    let mut starts = Vec::new();
    for k in 0..n {
        let mut start = (0.0, 0.0);
        let r = env.record(ilg::run::EVAL_SEED + k, steps, |t, _, obs, act| {
            if t == 0 {
                let [x, y, z, w] = [obs[35], obs[36], obs[37], obs[38]];
                let yaw = (2.0 * (w * z + x * y))
                    .atan2(1.0 - 2.0 * (y * y + z * z))
                    .rem_euclid(std::f64::consts::FRAC_PI_2);
                start = (
                    obs[39] - obs[32],
                    yaw.min(std::f64::consts::FRAC_PI_2 - yaw),
                );
            }
            policy.act(t, obs, act)
        });
        let lifted = r.truth.iter().any(|s| s.lifted(0, GraspRule::Bottom));
        starts.push(Start {
            gap: start.0,
            yaw: start.1,
            lifted,
            held: r.truth[h0].lifted(0, GraspRule::Bottom) || r.truth[h0].stacked(0),
            stacked: r.truth.iter().any(|s| s.stacked(0)),
        });
        for (t, s) in r.truth.iter().enumerate() {
            stacked_at[t] += usize::from(s.stacked(0));
            up_at[t] += usize::from(s.lifted(0, GraspRule::Bottom));
        }
        first.push(r.truth.iter().position(|s| s.stacked(0)));
        never_lifted += usize::from(!lifted);
        // Lifted during the first segment but down again when it hands over.
        dropped_first += usize::from(
            r.truth[..h0].iter().any(|s| s.lifted(0, GraspRule::Bottom))
                && !r.truth[h0].lifted(0, GraspRule::Bottom)
                && !r.truth[h0].stacked(0),
        );
        let s = r.truth[h];
        let on_b = s.touching && s.cube[0][2] > ilg::env::cubes::TABLE_TOP + 0.04;
        let why = match (
            s.stacked(0),
            s.grasped[0],
            on_b,
            s.lifted(0, GraspRule::Bottom),
        ) {
            (true, ..) => "stacked",
            (false, true, true, _) => "A gripped, resting on B",
            (false, true, false, true) => "A gripped in the air",
            (false, true, false, false) => "A gripped, low",
            (false, false, _, true) => "A free, up but not on B",
            (false, false, _, false) => "A free, on the table",
        };
        *ends.entry(why).or_default() += 1;
        grip_end.push(r.qpos[h][7] - r.qpos[h][8]);
    }
    let nf = n as f64;
    let reached = first.iter().flatten().count();
    println!(
        "stacked at the horizon ({h}): {:.3}; any time by {h}: {:.3}; any time by {eval_h}: {:.3}",
        stacked_at[h] as f64 / nf,
        first.iter().filter(|f| f.is_some_and(|t| t <= h)).count() as f64 / nf,
        reached as f64 / nf
    );
    let mut f: Vec<usize> = first.iter().flatten().copied().collect();
    f.sort_unstable();
    if !f.is_empty() {
        println!(
            "first stacked step: min {} median {} max {}",
            f[0],
            f[f.len() / 2],
            f[f.len() - 1]
        );
    }
    println!(
        "at the horizon: {ends:?}; A never lifted 2.1 cm in {never_lifted}, lifted in the first \
         segment but not at its end in {dropped_first}"
    );
    let fr: Vec<String> = (0..=steps)
        .step_by(10)
        .map(|t| format!("{t}:{:.2}", stacked_at[t] as f64 / nf))
        .collect();
    println!("stacked by step: {}", fr.join(" "));
    let fr: Vec<String> = (0..=steps)
        .step_by(10)
        .map(|t| format!("{t}:{:.2}", up_at[t] as f64 / nf))
        .collect();
    println!(
        "A up (bottom 2.1 cm above the table) by step: {}",
        fr.join(" ")
    );
    let lost = first
        .iter()
        .enumerate()
        .filter(|(_, f)| f.is_some_and(|t| t <= h))
        .count()
        - stacked_at[h];
    println!("reached by the horizon but not stacked at it: {lost} of {n}");
    let bins = |name: &str, edges: &[f64], key: &dyn Fn(&Start) -> f64| {
        let cells: Vec<String> = edges
            .windows(2)
            .map(|w| {
                let inside: Vec<_> = starts
                    .iter()
                    .filter(|s| (w[0]..w[1]).contains(&key(s)))
                    .collect();
                let lifted = inside.iter().filter(|s| s.lifted).count();
                let held = inside.iter().filter(|s| s.held).count();
                let stacked = inside.iter().filter(|s| s.stacked).count();
                format!(
                    "[{:.3}, {:.3}): {} starts, A lifted {lifted}, up at the hand-over {held}, \
                     stacked {stacked}",
                    w[0],
                    w[1],
                    inside.len()
                )
            })
            .collect();
        println!("by {name}: {}", cells.join("; "));
    };
    bins(
        "B's x minus A's (m)",
        &[0.05, 0.08, 0.12, 0.2, 0.41],
        &|s| s.gap,
    );
    let q = std::f64::consts::FRAC_PI_4;
    bins(
        "A's yaw off square (rad)",
        &[0.0, q / 4.0, q / 2.0, 3.0 * q / 4.0, q + 1e-9],
        &|s| s.yaw,
    );
    grip_end.sort_by(f64::total_cmp);
    println!(
        "finger opening at the horizon (qpos 7 - 8): min {:.3} median {:.3} max {:.3}",
        grip_end[0],
        grip_end[grip_end.len() / 2],
        grip_end[grip_end.len() - 1]
    );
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
        Some("shots") => shots(args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20)),
        Some("hold") => hold(
            args.get(2).map_or(".", String::as_str),
            args.get(3).and_then(|s| s.parse().ok()).unwrap_or(100),
            args.iter().any(|a| a == "--first"),
        ),
        Some("visible") => visible(
            args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10),
            args.get(3).map_or("visible.json", String::as_str),
        ),
        _ => eprintln!(
            "usage: stack_steps speed STEPS [--outward] | demo EPISODES | hold RUN [EPISODES] | visible EPISODES OUT.json"
        ),
    }
}
