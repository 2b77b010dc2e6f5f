//! Learner checks: RCE's critic and actor losses against finite differences, determinism.

use ilg::learn::agent::{AcConfig, ActorCritic, Combine};
use ilg::learn::replay::Replay;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn small(od: usize, ad: usize, seed: u64) -> ActorCritic {
    ActorCritic::new(
        AcConfig {
            obs_dim: od,
            act_dim: ad,
            hidden: 16,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            init_alpha: 1.0,
            gamma: 0.99,
            tau: 0.005,
            batch: 8,
            precision: ilg::learn::bf16::Precision::F32,
        },
        seed,
    )
}

fn replay(od: usize, ad: usize, rng: &mut ChaCha8Rng) -> Replay {
    let mut r = Replay::new(od, ad, 1000);
    for t in 0..300 {
        let o: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let n: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f64> = (0..ad).map(|_| rng.random_range(-1.0..1.0)).collect();
        r.push(&o, &a, rng.random_range(-1.0..0.0), &n, false);
        if t % 37 == 36 {
            r.end_episode();
        }
    }
    r
}

/// Central differences of `loss` over a spread of parameters, against `grads`.
fn check(name: &str, params: usize, grads: &[f32], mut loss: impl FnMut(usize, f32) -> f64) {
    let h = 2e-3f32;
    let mut worst: f64 = 0.0;
    for p in (0..params).step_by(params / 60 + 1) {
        let fd = (loss(p, h) - loss(p, -h)) / (2.0 * h as f64);
        let g = grads[p] as f64;
        let err = (fd - g).abs() / (1e-2 + g.abs());
        worst = worst.max(err);
        assert!(
            (fd - g).abs() <= 2e-3 + 2e-2 * g.abs(),
            "{name} param {p}: finite difference {fd} vs gradient {g}"
        );
    }
    println!("{name}: worst relative error {worst:.2e}");
}

#[test]
fn rce_critic_loss_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (od, ad) = (4, 2);
    let r = replay(od, ad, &mut rng);
    let examples: Vec<Vec<f32>> = (0..5)
        .map(|_| (0..od).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect();
    let mut base = small(od, ad, 1);
    // Make the targets differ from the critics, as after some training.
    base.target[0].params.iter_mut().for_each(|x| *x *= 0.7);
    let idx = base.sample_batch(&r, 8);
    for combine in [Combine::Max, Combine::Min] {
        for k in 0..2 {
            let mut ac = base.clone();
            ac.rce_critic_grads(&r, &idx, 10, combine, &examples);
            let grads = ac.last_grads().0[k].clone();
            let n = base.critic[k].params.len();
            check(&format!("rce critic {k} {combine:?}"), n, &grads, |p, h| {
                let mut c = base.clone();
                c.critic[k].params[p] += h;
                let m = c.rce_critic_grads(&r, &idx, 10, combine, &examples);
                m[0].1
            });
        }
    }
}

#[test]
fn actor_loss_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (od, ad) = (4, 2);
    let r = replay(od, ad, &mut rng);
    let base = small(od, ad, 2);
    let mut probe = base.clone();
    let idx = probe.sample_batch(&r, 8);
    for (classifier, combine, alpha) in [(true, Combine::Max, 1e-4f32), (false, Combine::Min, 0.2)]
    {
        let mut ac = base.clone();
        ac.actor_grads(&r, &idx, alpha, combine, classifier);
        let grads = ac.last_grads().1.to_vec();
        check(
            &format!("actor classifier={classifier}"),
            base.actor.params.len(),
            &grads,
            |p, h| {
                let mut c = base.clone();
                c.actor.params[p] += h;
                c.actor_grads(&r, &idx, alpha, combine, classifier)[0].1
            },
        );
    }
}

#[test]
fn same_seed_gives_bit_identical_losses() {
    let run = |seed: u64| -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let r = replay(4, 2, &mut rng);
        let examples: Vec<Vec<f32>> = vec![vec![0.5, 0.5, 0.0, 0.0]; 3];
        let mut ac = small(4, 2, seed);
        let mut out = Vec::new();
        for _ in 0..20 {
            let idx = ac.sample_batch(&r, 8);
            out.push(ac.rce_critic(&r, &idx, 10, Combine::Max, &examples)[0].1);
            out.push(ac.actor_step(&r, &idx, 1e-4, Combine::Max, true)[0].1);
            ac.soft_update();
        }
        out
    };
    let (a, b) = (run(3), run(3));
    assert_eq!(a, b);
    assert_ne!(a, run(4));
}

mod checkpoint {
    use ilg::learn::edge::{RceEdgeLearner, rce_update};
    use ilg::planner::{EnvRunner, Planner};
    use ilg::run::maze_task::MazeTask;
    use ilg::spec::Task;
    use std::path::Path;

    fn tiny_task() -> Task {
        let src = "name = \"room\"\n[env.point-maze]\nlayout = { map = [\"######\", \"#....#\", \"#....#\", \"######\"] }\n\
                   maze_size_scaling = 1.0\nstart = { cell = [1, 1] }\n[ilg]\nsource = \"S\"\n\
                   [[ilg.vertex]]\nname = \"S\"\nlandmark = { cell = [1, 1] }\n[[ilg.vertex]]\nname = \"G\"\nlandmark = { cell = [2, 4] }\n\
                   [[ilg.edge]]\nfrom = \"S\"\nto = \"G\"\n\
                   [planner]\nepisode_length = 50\ninterval_length = 400\nestimation_queries = 2\n\
                   [learner]\nhidden = 16\nbatch_size = 16\nrandom_steps = 100\n";
        Task::parse(Path::new("room.toml"), src).unwrap()
    }

    #[test]
    fn save_load_continue_equals_an_uninterrupted_learner() {
        let task = tiny_task();
        let mt = MazeTask::new(&task).unwrap();
        let teacher = mt.teacher(&task, 0).unwrap();
        let learner = RceEdgeLearner::new(task.learner.clone(), 7);
        let mut runner = EnvRunner::new(&task.ilg, mt.env.clone(), learner, teacher, 7);
        let mut planner = Planner::new(&task.ilg, &task.planner);
        planner.step(&task.ilg, &task.planner, &mut runner).unwrap();
        let dir = std::env::temp_dir().join(format!("ilg-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("learner.safetensors");
        runner.learner.save(&path).unwrap();
        // The point mass: 4 observations, 2 actions.
        let mut loaded = RceEdgeLearner::load(&path, task.learner.clone(), (4, 2)).unwrap();
        let mut original = runner.learner.clone();
        let (a, b) = (
            original.edges.get_mut(&0).unwrap(),
            loaded.edges.get_mut(&0).unwrap(),
        );
        assert_eq!(a.replay, b.replay);
        assert_eq!(a.steps, b.steps);
        assert!(a.updates > 0);
        assert_eq!(a.ac.actor.params, b.ac.actor.params, "actor");
        assert_eq!(a.ac.critic[0].params, b.ac.critic[0].params, "critic");
        assert_eq!(a.ac.actor_opt, b.ac.actor_opt, "adam");
        assert_eq!(a.ac.critic_opt, b.ac.critic_opt, "adam c");
        assert_eq!(a.examples, b.examples, "examples");
        assert_eq!(a.ac.log_alpha, b.ac.log_alpha, "alpha");
        for _ in 0..25 {
            rce_update(a, &task.learner).unwrap();
            rce_update(b, &task.learner).unwrap();
            assert_eq!(a.last, b.last, "same losses after loading");
        }
        assert_eq!(a.ac.actor.params, b.ac.actor.params);
        assert_eq!(a.ac.critic[1].params, b.ac.critic[1].params);
        assert_eq!(a.ac.target[0].params, b.ac.target[0].params);
        let (mut x, mut y) = ([0.0; 2], [0.0; 2]);
        a.ac.act_sample(&[0.1, 0.2, 0.0, 0.0], &mut x);
        b.ac.act_sample(&[0.1, 0.2, 0.0, 0.0], &mut y);
        assert_eq!(x, y, "the RNG state was restored too");
        use rand::Rng;
        assert_eq!(
            a.rng.next_u64(),
            b.rng.next_u64(),
            "and the exploration RNG"
        );
        // A learner saved for another env's sizes is refused before any network is built
        // (a damaged `dims` once asked for a network too large to allocate: a panic).
        let err = RceEdgeLearner::load(&path, task.learner.clone(), (55, 7))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("learner.safetensors")
                && err.contains("edge 0 was learned on 4 observations and 2 actions")
                && err.contains("55 and 7"),
            "{err}"
        );
        // A truncated file is an error naming the file, not a panic.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = RceEdgeLearner::load(&path, task.learner.clone(), (4, 2))
            .unwrap_err()
            .to_string();
        assert!(err.contains("learner.safetensors"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn a_batched_policy_acts_like_one_row_at_a_time() {
    use ilg::learn::edge::RcePolicy;
    use ilg::planner::Policy;
    // A maze-sized actor (16 units) and a Stack-sized one (55 observations, 7 actions, 64
    // units: every layer takes the tiled product in a batch and the row path alone).
    for (od, ad, hidden) in [(4, 2, 16), (55, 7, 64)] {
        let mut cfg = small(od, ad, 8).cfg;
        cfg.hidden = hidden;
        let ac = ActorCritic::new(cfg, 8);
        let policy = RcePolicy::new(ac.actor.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 37;
        let obs: Vec<f64> = (0..n * od).map(|_| rng.random_range(-3.0..3.0)).collect();
        let mut batch = vec![0.0; n * ad];
        policy.act_batch(&obs, n, &mut batch);
        for k in 0..n {
            let mut one = vec![0.0; ad];
            policy.act(&obs[od * k..od * (k + 1)], &mut one);
            // Bit for bit (f32 products): one rollout run alone acts as it does in a batch.
            assert_eq!(
                one,
                batch[ad * k..ad * (k + 1)],
                "{od}x{ad}x{hidden}: row {k}"
            );
        }
    }
}

/// An RCE learner wide enough (64 units, batch 32) that its products take the bf16 path.
fn wide(precision: ilg::learn::bf16::Precision, seed: u64) -> ActorCritic {
    ActorCritic::new(
        AcConfig {
            obs_dim: 4,
            act_dim: 2,
            hidden: 64,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            init_alpha: 1.0,
            gamma: 0.99,
            tau: 0.005,
            batch: 32,
            precision,
        },
        seed,
    )
}

/// Twenty RCE updates; returns the actor's and first critic's parameters.
fn rce_updates(mut ac: ActorCritic) -> (Vec<f32>, Vec<f32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let r = replay(4, 2, &mut rng);
    let examples: Vec<Vec<f32>> = (0..5)
        .map(|_| (0..4).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect();
    for _ in 0..20 {
        let idx = ac.sample_batch(&r, 32);
        ac.rce_critic(&r, &idx, 10, Combine::Max, &examples);
        ac.actor_step(&r, &idx, 1e-4, Combine::Max, true);
        ac.soft_update();
    }
    (ac.actor.params.clone(), ac.critic[0].params.clone())
}

#[test]
fn bf16_updates_are_deterministic_and_close_to_f32() {
    use ilg::learn::bf16::Precision;
    let bf = rce_updates(wide(Precision::Bf16, 4));
    assert_eq!(
        bf,
        rce_updates(wide(Precision::Bf16, 4)),
        "same seed, same bits"
    );
    let f = rce_updates(wide(Precision::F32, 4));
    assert_ne!(bf, f, "bf16 products must change the arithmetic");
    // Twenty small Adam steps from the same start: bf16 rounding moves each parameter by far
    // less than the steps themselves (lr 3e-4 · 20 = 6e-3 at most).
    let worst =
        bf.0.iter()
            .chain(&bf.1)
            .zip(f.0.iter().chain(&f.1))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
    assert!(worst < 3e-3, "bf16 and f32 parameters differ by {worst}");
}

/// Golden values of RCE's critic loss (`rce.md`, after google-research `rce_agent.py`), on
/// critics made constant (all weights 0, the output bias set), so every quantity is a number
/// computed here by hand from the formulas:
///   target c_i = (σ(t_i) + γⁿ σ(t_i)) / 2 on full n-step windows, c = max(c_1, c_2),
///   w = c / (1 − c), label y = γw / (γw + 1), replay weight 1 + γw, example label 1 and
///   weight 1 − γ, L = ½ · 1/(2B) · Σ weight · [BCE(σ(o_1), label) + BCE(σ(o_2), label)].
/// With t = (0.3, −0.4), o = (0.2, 0.7), γ = 0.99, n = 10:
///   σ(0.3) = 0.574442516811659, c = 0.574442516811659 · (1 + 0.99¹⁰)/2 = 0.547283…,
///   w = c/(1 − c), y = 0.99w/(0.99w + 1), and L = ¼ · [(1 + 0.99w)(BCE(σ(0.2), y) +
///   BCE(σ(0.7), y)) + 0.01 (BCE(σ(0.2), 1) + BCE(σ(0.7), 1))].
#[test]
fn rce_critic_loss_equals_the_formula_by_hand() {
    let (od, ad) = (2, 1);
    let mut ac = small(od, ad, 5);
    let set = |net: &mut ilg::learn::mlp::Mlp, bias: f32| {
        net.params.iter_mut().for_each(|p| *p = 0.0);
        *net.params.last_mut().unwrap() = bias;
    };
    let (t, o) = ([0.3f32, -0.4], [0.2f32, 0.7]);
    for k in 0..2 {
        set(&mut ac.target[k], t[k]);
        set(&mut ac.critic[k], o[k]);
    }
    // One episode of 40 steps: windows of 10 from the first 20 steps are all full.
    let mut r = Replay::new(od, ad, 100);
    for s in 0..40 {
        let x = s as f64 / 40.0;
        r.push(&[x, -x], &[0.5], 0.0, &[x + 0.01, -x], false);
    }
    r.end_episode();
    let idx: Vec<usize> = (0..8).collect();
    let examples = vec![vec![0.9f32, -0.9], vec![0.1, 0.2]];
    let m = ac.rce_critic_grads(&r, &idx, 10, Combine::Max, &examples);
    let got = m.iter().find(|(k, _)| *k == "critic_loss").unwrap().1;

    let sig = |z: f64| 1.0 / (1.0 + (-z).exp());
    let bce = |p: f64, y: f64| -(y * p.ln() + (1.0 - y) * (1.0 - p).ln());
    let gamma: f64 = 0.99;
    let gn = gamma.powi(10);
    let c = (0..2)
        .map(|k| (sig(t[k] as f64) + gn * sig(t[k] as f64)) / 2.0)
        .fold(f64::MIN, f64::max);
    assert!((c - 0.574442516811659 * (1.0 + gn) / 2.0).abs() < 1e-7);
    let w = c / (1.0 - c);
    let y = gamma * w / (gamma * w + 1.0);
    let (p1, p2) = (sig(o[0] as f64), sig(o[1] as f64));
    let want = 0.25
        * ((1.0 + gamma * w) * (bce(p1, y) + bce(p2, y))
            + (1.0 - gamma) * (bce(p1, 1.0) + bce(p2, 1.0)));
    assert!(
        (got - want).abs() < 1e-5 * want,
        "critic loss {got} vs the formula's {want}"
    );
    // The same with the min combinator picks the other target critic.
    let m = ac.rce_critic_grads(&r, &idx, 10, Combine::Min, &examples);
    let got_min = m.iter().find(|(k, _)| *k == "critic_loss").unwrap().1;
    let c = (sig(t[1] as f64) + gn * sig(t[1] as f64)) / 2.0;
    let w = c / (1.0 - c);
    let y = gamma * w / (gamma * w + 1.0);
    let want_min = 0.25
        * ((1.0 + gamma * w) * (bce(p1, y) + bce(p2, y))
            + (1.0 - gamma) * (bce(p1, 1.0) + bce(p2, 1.0)));
    assert!(
        (got_min - want_min).abs() < 1e-5 * want_min,
        "min: {got_min} vs {want_min}"
    );
}

/// A golden value of RCE's actor objective (`rce.md`: mean over replay s of 1e-4·log π(a|s) −
/// max(C1(s, a), C2(s, a)), C the classifier probability): with both critics constant (all
/// weights 0, output biases 0.2 and −0.4) the value term is −max(σ(0.2), σ(−0.4)) =
/// −σ(0.2) = −0.549833997312478 for every row whatever the sampled action, so actor_loss −
/// α·mean log π must equal it exactly (and −σ(−0.4) = −0.401312339887548 with the min
/// combinator). A loss that used the logit, Q instead of C, or min for max would miss it.
#[test]
fn rce_actor_objective_equals_the_formula_by_hand() {
    let (od, ad) = (2, 1);
    let mut ac = small(od, ad, 9);
    for (k, bias) in [0.2f32, -0.4].into_iter().enumerate() {
        ac.critic[k].params.iter_mut().for_each(|p| *p = 0.0);
        *ac.critic[k].params.last_mut().unwrap() = bias;
    }
    let mut r = Replay::new(od, ad, 100);
    for s in 0..30 {
        let x = s as f64 / 30.0;
        r.push(&[x, 1.0 - x], &[0.1], 0.0, &[x + 0.01, 1.0 - x], false);
    }
    r.end_episode();
    let idx: Vec<usize> = (0..16).collect();
    let alpha = 1e-4;
    for (combine, want) in [
        (Combine::Max, -0.549833997312478),
        (Combine::Min, -0.401312339887548),
    ] {
        let m = ac.actor_grads(&r, &idx, alpha, combine, true);
        let get = |name: &str| m.iter().find(|(k, _)| *k == name).unwrap().1;
        let mean_lp = -get("entropy");
        let value_term = get("actor_loss") - alpha as f64 * mean_lp;
        assert!(
            (value_term - want).abs() < 1e-6,
            "{combine:?}: value term {value_term} vs {want}"
        );
    }
}
