//! Steps/s of a Gymnasium env through the bridge, with actions read from a little-endian f64
//! file: `gym_steps ENV_ID ACTIONS.f64 ACT_DIM`. Prints JSON {steps, seconds, obs_last}.
//! Used by `bench/gym`.

use ilg::env::Env;
use ilg::env::gym::{GymEnv, GymSpec};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let id = args[1].clone();
    let bytes = std::fs::read(&args[2]).expect("the actions file");
    let ad: usize = args[3].parse().expect("ACT_DIM");
    let actions: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let mut env = GymEnv::new(GymSpec {
        id,
        kwargs: Default::default(),
        rescale_actions: false,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(0, &mut obs);
    let t = Instant::now();
    let mut steps = 0;
    for a in actions.chunks_exact(ad) {
        let out = env.step(a, &mut obs);
        steps += 1;
        if out.terminated || out.truncated {
            env.reset(steps as u64, &mut obs);
        }
    }
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{{\"steps\": {steps}, \"seconds\": {secs}, \"obs_last\": {:?}}}",
        obs
    );
}
