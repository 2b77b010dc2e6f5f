//! Diffusion Policy training steps per second in ilg (`bench/diffusion`): the real learner
//! (`DiffusionLearner::train_epoch`: window gathering, DDPM noising, U-Net forward and backward,
//! AdamW, EMA) on synthetic maze-sized data: 2 observation steps of 4, 8-step plans of 2
//! actions, batch 128, the default (CPU) profile's network unless DIMS/STEP_EMBED are given.
//!
//!   diffusion_step_speed SECONDS [DIMS] [STEP_EMBED]      e.g. 5 32,64,128 64
//!
//! Prints one JSON line: parameters and training steps per second.

use ilg::baseline::bc::{Episodes, Pairs};
use ilg::baseline::diffusion::{DiffusionConfig, DiffusionLearner};
use rand::{RngExt, SeedableRng};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let secs: f64 = args.get(1).map_or(5.0, |s| s.parse().expect("SECONDS"));
    let mut cfg = DiffusionConfig::default();
    if let Some(d) = args.get(2) {
        cfg.down_dims = d.split(',').map(|v| v.parse().expect("DIMS")).collect();
    }
    if let Some(e) = args.get(3) {
        cfg.step_embed = e.parse().expect("STEP_EMBED");
    }
    let (od, ad) = (4, 2);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    // 40 training episodes of 300 steps and one for validation, random within the maze's ranges.
    let episode = |rng: &mut rand_chacha::ChaCha8Rng| Pairs {
        obs: (0..300 * od)
            .map(|_| rng.random_range(-3.0f32..3.0))
            .collect(),
        act: (0..300 * ad)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect(),
    };
    let data = Episodes {
        train: (0..40).map(|_| episode(&mut rng)).collect(),
        val: vec![episode(&mut rng)],
        failed: 0,
    };
    let mut learner = DiffusionLearner::new(cfg, data, od, ad, 0).expect("a learner");
    // Warm-up: one epoch (the workspaces grow to size).
    learner.train_epoch(|_| {}).expect("trains");
    let (start, t0) = (learner.steps(), Instant::now());
    while t0.elapsed().as_secs_f64() < secs {
        learner.train_epoch(|_| {}).expect("trains");
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{{\"params\": {}, \"steps_per_s\": {}}}",
        learner.params(),
        (learner.steps() - start) as f64 / dt
    );
}
