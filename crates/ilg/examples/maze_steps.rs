//! Benchmark helper for `bench/maze`: `maze_steps map` prints the DiagonalMaze3x3 map as a 0/1
//! grid (JSON); `maze_steps run ACTIONS.f64` steps the Rust PointMaze through the actions
//! (little-endian f64 pairs) repeatedly for at least a second and prints steps/s as JSON.

use ilg::env::Env;
use ilg::env::config::{MazeLayout, MazeLocation, MazeSpec};
use ilg::env::maze::{MazeMap, PointMaze};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let map = MazeMap::diagonal(3);
    match args.get(1).map(String::as_str) {
        Some("map") => {
            let grid: Vec<Vec<u8>> = (0..map.rows)
                .map(|i| (0..map.cols).map(|j| map.is_wall(i, j) as u8).collect())
                .collect();
            println!("{}", serde_json::to_string(&grid).expect("serialises"));
        }
        Some("run") => {
            let bytes = std::fs::read(&args[2]).expect("actions file");
            let actions: Vec<[f64; 2]> = bytes
                .chunks_exact(16)
                .map(|c| {
                    let f = |b: &[u8]| f64::from_le_bytes(b.try_into().expect("8 bytes"));
                    [f(&c[..8]), f(&c[8..])]
                })
                .collect();
            // Gymnasium's PointMazeEnv hard-codes maze_size_scaling = 1: match it. Start at
            // room (2, 0)'s centre at rest (no reset noise), as the peer does.
            let spec = MazeSpec {
                layout: MazeLayout::Diagonal(3),
                maze_size_scaling: 1.0,
                start: MazeLocation::Room([2, 0]),
                landmark_radius: 0.5,
                reset_noise: 0.0,
                room_cells: 5,
                door_cells: 1,
            };
            let mut env = PointMaze::from_spec(&spec).expect("valid maze");
            let mut obs = [0.0; 4];
            let mut at_200 = [0.0; 2];
            let mut steps = 0u64;
            let t = Instant::now();
            while t.elapsed().as_secs_f64() < 1.0 {
                env.reset(0, &mut obs);
                for (k, a) in actions.iter().enumerate() {
                    env.step(a, &mut obs);
                    if k == 199 {
                        at_200 = [obs[0], obs[1]];
                    }
                }
                steps += actions.len() as u64;
            }
            let secs = t.elapsed().as_secs_f64();
            println!(
                "{{\"steps\": {steps}, \"seconds\": {secs}, \"qpos_200\": [{}, {}]}}",
                at_200[0], at_200[1]
            );
        }
        _ => eprintln!("usage: maze_steps map | maze_steps run ACTIONS.f64"),
    }
}
