//! SAC on Pendulum-v1: `cargo run --release --example sac_pendulum -- SEED [STEPS] [f32|bf16]`.
//! Prints the evaluation curve (mean return of 10 deterministic episodes) and the wall time.

use ilg::env::pendulum::Pendulum;
use ilg::learn::bf16::Precision;
use ilg::learn::sac::{SacConfig, train_sac};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let steps: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let precision = match args.get(3).map(String::as_str) {
        Some("bf16") => Precision::Bf16,
        Some("f32") | None => Precision::F32,
        Some(other) => panic!("precision must be f32 or bf16, not {other}"),
    };
    let cfg = SacConfig {
        steps,
        precision,
        action_scale: 2.0,
        ..SacConfig::default()
    };
    let t = Instant::now();
    let run = train_sac(
        &mut Pendulum::default(),
        &mut Pendulum::default(),
        &cfg,
        seed,
    );
    for (s, r) in &run.evals {
        println!("seed {seed} step {s} eval_return {r:.1}");
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "seed {seed} ({}): {} updates in {secs:.1} s ({:.0} updates/s incl. env and evaluation)",
        precision.name(),
        run.critic_losses.len(),
        run.critic_losses.len() as f64 / secs
    );
}
