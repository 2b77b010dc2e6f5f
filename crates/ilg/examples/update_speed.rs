//! Updates/s of one SAC and one RCE update (batch 256 replay [+ 256 examples]) at 1 thread, for
//! obs 4 / act 2 and obs 55 / act 7, 64 and 256 hidden units, f32 and bf16 products; and
//! one-observation actor latency. Used by `bench/update`.
//! `update_speed [SECONDS] [THREADS] [OBS:HIDDEN:PRECISION]` (threads default 1; the third keeps
//! one case, e.g. `55:64:f32`, to profile it alone).

use ilg::learn::agent::{AcConfig, ActorCritic, Combine};
use ilg::learn::bf16::{Precision, kernel_report};
use ilg::learn::replay::Replay;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

fn main() {
    let secs: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    let threads: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .expect("first use of the global pool");
    println!("# {}", kernel_report());
    let cases = [(4usize, 2usize), (55, 7)]
        .into_iter()
        .flat_map(|s| [64, 256].map(move |h| (s, h)))
        .flat_map(|c| [Precision::F32, Precision::Bf16].map(move |p| (c, p)));
    // An optional third argument keeps one case, as OBS:HIDDEN:PRECISION (e.g. 55:64:f32), to
    // profile it alone.
    let only = std::env::args().nth(3);
    for (((od, ad), hidden), precision) in cases {
        if only
            .as_deref()
            .is_some_and(|o| o != format!("{od}:{hidden}:{}", precision.name()))
        {
            continue;
        }
        let cfg = AcConfig {
            obs_dim: od,
            act_dim: ad,
            hidden,
            precision,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            init_alpha: 1.0,
            gamma: 0.99,
            tau: 0.005,
            batch: 256,
        };
        let mut ac = ActorCritic::new(cfg, 0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut replay = Replay::new(od, ad, 100_000);
        for t in 0..20_000 {
            let o: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a: Vec<f64> = (0..ad).map(|_| rng.random_range(-1.0..1.0)).collect();
            replay.push(&o, &a, 0.0, &o, false);
            if t % 200 == 199 {
                replay.end_episode();
            }
        }
        let examples: Vec<Vec<f32>> = (0..10)
            .map(|_| (0..od).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let t = Instant::now();
        let mut n = 0;
        while t.elapsed().as_secs_f64() < secs {
            let idx = ac.sample_batch(&replay, 256);
            ac.rce_critic(&replay, &idx, 10, Combine::Max, &examples);
            ac.actor_step(&replay, &idx, 1e-4, Combine::Max, true);
            ac.soft_update();
            n += 1;
        }
        let rce = n as f64 / t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut n = 0;
        while t.elapsed().as_secs_f64() < secs {
            let idx = ac.sample_batch(&replay, 256);
            ac.sac_critic(&replay, &idx);
            ac.actor_step(&replay, &idx, 0.1, Combine::Min, false);
            ac.temperature_step(-(ad as f32));
            ac.soft_update();
            n += 1;
        }
        let sac = n as f64 / t.elapsed().as_secs_f64();
        let obs = vec![0.1f64; od];
        let mut a = vec![0.0f64; ad];
        let t = Instant::now();
        let reps = 20_000;
        for _ in 0..reps {
            ac.act_mean(&obs, &mut a);
        }
        let lat = t.elapsed().as_secs_f64() / reps as f64 * 1e6;
        println!(
            "{{\"obs\": {od}, \"act\": {ad}, \"hidden\": {hidden}, \"precision\": \"{}\", \"threads\": {threads}, \"rce_updates_per_s\": {rce:.1}, \"sac_updates_per_s\": {sac:.1}, \"actor_latency_us\": {lat:.2}}}",
            precision.name()
        );
    }
}
