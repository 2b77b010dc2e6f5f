//! The scripted pick-and-place demonstrator (App. E.1): above the top cube, down, close, lift,
//! over the bottom cube, down, release and rise. Its labels are the clean actions; the actions
//! it executes carry uniform ±`noise` on the six arm components (DART-style), so its
//! illustrations and demonstrations cover states near its path.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::{ACT_DIM, StackEnv, TABLE_TOP};

/// The demonstrator's state in one episode.
#[derive(Debug, Clone, Default)]
pub struct Script {
    /// Which cube goes on top (0 = A, 1 = B).
    pub top: usize,
    phase: usize,
    t: usize,
}

/// Phase that releases the cube (the last).
pub const RELEASE: usize = 6;

impl Script {
    /// A script that puts cube `top` (0 = A, 1 = B) on the other.
    pub fn new(top: usize) -> Self {
        Script {
            top,
            phase: 0,
            t: 0,
        }
    }
    /// The current phase (0 approach … 6 release).
    pub fn phase(&self) -> usize {
        self.phase
    }

    /// The clean action for the env's state now, advancing the phase.
    pub fn act(&mut self, env: &StackEnv) -> [f64; ACT_DIM] {
        let d = env.data();
        let s = env.scene();
        let eef = d.site_xpos(s.eef_site);
        let top = d.xpos(s.cube_body[self.top]);
        let bottom = d.xpos(s.cube_body[1 - self.top]);
        let add = |p: [f64; 3], z: f64| [p[0], p[1], p[2] + z];
        let (target, grip) = match self.phase {
            0 => (add(top, 0.08), -1.0),
            1 => (top, -1.0),
            2 => (top, 1.0),
            3 => ([top[0], top[1], TABLE_TOP + 0.15], 1.0),
            4 => (add(bottom, 0.09), 1.0),
            5 => (add(bottom, 0.045), 1.0),
            _ => (add(eef, 0.02), -1.0),
        };
        let delta = [target[0] - eef[0], target[1] - eef[1], target[2] - eef[2]];
        let mut act = [0.0; ACT_DIM];
        for i in 0..3 {
            act[i] = (delta[i] / 0.05 * 1.5).clamp(-1.0, 1.0);
        }
        act[6] = grip;
        self.t += 1;
        let dist = (delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]).sqrt();
        let next = match self.phase {
            0 | 4 => dist < 0.01,
            1 | 5 => dist < 0.008,
            2 => self.t > 8,
            3 => delta[2] < 0.01,
            _ => false,
        };
        if next || self.t > 60 {
            self.phase = (self.phase + 1).min(RELEASE);
            self.t = 0;
        }
        act
    }
}

/// `clean` with uniform ±`noise` on the arm components, clipped to [−1, 1].
pub fn noisy(clean: &[f64; ACT_DIM], noise: f64, rng: &mut ChaCha8Rng) -> [f64; ACT_DIM] {
    let mut a = *clean;
    if noise > 0.0 {
        for x in &mut a[..6] {
            *x = (*x + rng.random_range(-noise..noise)).clamp(-1.0, 1.0);
        }
    }
    a
}
