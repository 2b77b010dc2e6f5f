//! A scripted, noisy maze demonstrator: drives through a sequence of landmark disks along
//! shortest cell paths with a saturated PD controller; executed actions get uniform ±0.1
//! noise as in DART, recorded labels do not. The source of demonstrations and goal examples
//! for the baselines.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

use super::{Disk, MazeMap, PointMaze};
use crate::env::Env;

/// Proportional gain of the steering (action per metre of error).
const KP: f64 = 5.0;
/// Derivative gain (action per m/s).
const KD: f64 = 0.5;
/// Cells to look ahead along the shortest path.
const LOOKAHEAD: usize = 2;

/// One demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// Observations, one per step plus the initial one.
    pub obs: Vec<[f64; 4]>,
    /// The clean (noise-free) action label of each step.
    pub actions: Vec<[f64; 2]>,
    /// The first step at which the final disk was reached, if it was.
    pub reached: Option<usize>,
}

/// Drives a [`PointMaze`] through `route`, one disk after another.
#[derive(Debug, Clone)]
pub struct Demonstrator {
    map: MazeMap,
    s: f64,
    route: Vec<Disk>,
    /// Per route stage: BFS distance (cells) of every cell to the stage's target cell.
    dist: Vec<Vec<u32>>,
    /// Uniform noise half-width on executed actions.
    pub noise: f64,
}

impl Demonstrator {
    /// A demonstrator through `route` in `maze`.
    pub fn new(maze: &PointMaze, route: Vec<Disk>) -> Self {
        let map = maze.walls().map().clone();
        let s = maze.walls().scaling();
        let dist = route
            .iter()
            .map(|d| bfs(&map, cell_of(&map, s, d.center)))
            .collect();
        Demonstrator {
            map,
            s,
            route,
            dist,
            noise: 0.1,
        }
    }

    /// The clean action at `pos`, `vel` for route stage `stage`.
    pub fn action(&self, stage: usize, pos: [f64; 2], vel: [f64; 2]) -> [f64; 2] {
        let target = &self.route[stage];
        let dist = &self.dist[stage];
        let (m, s) = (&self.map, self.s);
        let mut cell = cell_of(m, s, pos);
        let mut aim = target.center;
        if dist[cell.0 * m.cols + cell.1] > LOOKAHEAD as u32 {
            for _ in 0..LOOKAHEAD {
                cell = downhill(m, dist, cell);
            }
            aim = m.cell_center(cell.0, cell.1, s);
        }
        let mut a = [0.0; 2];
        for k in 0..2 {
            a[k] = (KP * (aim[k] - pos[k]) - KD * vel[k]).clamp(-1.0, 1.0);
        }
        a
    }

    /// Runs one noisy demonstration of at most `horizon` steps from `env.reset(seed)`.
    pub fn run(&self, env: &mut PointMaze, seed: u64, horizon: usize) -> Demo {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_de30);
        let mut obs = [0.0; 4];
        env.reset(seed, &mut obs);
        let mut demo = Demo {
            obs: vec![obs],
            actions: Vec::with_capacity(horizon),
            reached: None,
        };
        let last = self.route.len() - 1;
        let mut stage = 0;
        for t in 0..horizon {
            let (pos, vel) = ([obs[0], obs[1]], [obs[2], obs[3]]);
            while stage < last && self.route[stage].contains(&pos) {
                stage += 1;
            }
            if demo.reached.is_none() && self.route[last].contains(&pos) {
                demo.reached = Some(t);
            }
            let a = self.action(stage, pos, vel);
            let exec = [
                a[0] + rng.random_range(-self.noise..=self.noise),
                a[1] + rng.random_range(-self.noise..=self.noise),
            ];
            env.step(&exec, &mut obs);
            demo.obs.push(obs);
            demo.actions.push(a);
        }
        if demo.reached.is_none() && self.route[last].contains(&obs[..2]) {
            demo.reached = Some(horizon);
        }
        demo
    }
}

fn cell_of(m: &MazeMap, s: f64, p: [f64; 2]) -> (usize, usize) {
    let j = ((p[0] + m.cols as f64 * s / 2.0) / s).floor();
    let i = ((m.rows as f64 * s / 2.0 - p[1]) / s).floor();
    (
        (i.max(0.0) as usize).min(m.rows - 1),
        (j.max(0.0) as usize).min(m.cols - 1),
    )
}

const STEPS: [(i64, i64); 4] = [(-1, 0), (0, 1), (1, 0), (0, -1)];

fn neighbours(m: &MazeMap, (i, j): (usize, usize)) -> impl Iterator<Item = (usize, usize)> + '_ {
    STEPS.iter().filter_map(move |&(di, dj)| {
        let (a, b) = (i as i64 + di, j as i64 + dj);
        (a >= 0 && b >= 0 && !m.is_wall(a as usize, b as usize)).then_some((a as usize, b as usize))
    })
}

fn bfs(m: &MazeMap, goal: (usize, usize)) -> Vec<u32> {
    let mut d = vec![u32::MAX; m.rows * m.cols];
    d[goal.0 * m.cols + goal.1] = 0;
    let mut q = VecDeque::from([goal]);
    while let Some(c) = q.pop_front() {
        let dc = d[c.0 * m.cols + c.1];
        for n in neighbours(m, c) {
            if d[n.0 * m.cols + n.1] == u32::MAX {
                d[n.0 * m.cols + n.1] = dc + 1;
                q.push_back(n);
            }
        }
    }
    d
}

fn downhill(m: &MazeMap, d: &[u32], c: (usize, usize)) -> (usize, usize) {
    neighbours(m, c)
        .min_by_key(|n| d[n.0 * m.cols + n.1])
        .filter(|n| d[n.0 * m.cols + n.1] < d[c.0 * m.cols + c.1])
        .unwrap_or(c)
}
