//! SAC on a Gymnasium env through the Python bridge:
//! `ILG_PYTHON=... cargo run --release --example sac_gym -- ENV_ID SEED [STEPS] [ACTION_SCALE]`
//! (e.g. `Pendulum-v1 0 20000 2`). Prints the evaluation curve (mean return of 10
//! deterministic episodes), the wall time, and the bridge's share of it.

use ilg::env::gym::{GymEnv, GymSpec};
use ilg::learn::sac::{SacConfig, train_sac};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let id = args.get(1).cloned().unwrap_or_else(|| "Pendulum-v1".into());
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let steps: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let action_scale: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let spec = GymSpec {
        id: id.clone(),
        kwargs: Default::default(),
        rescale_actions: false,
    };
    let mut env = GymEnv::new(spec).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2)
    });
    let mut eval_env = env.clone();
    let cfg = SacConfig {
        steps,
        action_scale,
        ..SacConfig::default()
    };
    let t = Instant::now();
    let run = train_sac(&mut env, &mut eval_env, &cfg, seed);
    for (s, r) in &run.evals {
        println!("{id} seed {seed} step {s} eval_return {r:.1}");
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{id} seed {seed}: {} updates in {secs:.1} s ({:.0} updates/s incl. env and evaluation)",
        run.critic_losses.len(),
        run.critic_losses.len() as f64 / secs
    );
}
