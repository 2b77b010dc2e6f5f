//! The scripted pick-and-place demonstrator (App. E.1): above the top cube, down, close, lift,
//! over the bottom cube, down, release and rise. Its labels are the clean actions; the actions
//! it executes carry uniform ±`noise` on the six arm components (DART-style), so its
//! illustrations and demonstrations cover states near its path.
//!
//! App. E.1 also "inject[s] noise into this scripted policy so that it covers a variety of grip
//! locations and arm paths". [`Plan::varied`] is this project's reading of that: each
//! demonstration draws where on the cube it grips, how high it approaches and lifts, a via point
//! it carries the cube through, where on the bottom cube it places it and how fast it moves.
//! [`Plan::FIXED`] is the fixtures' script, the one the recorded robosuite episodes ran.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{ACT_DIM, HALF, StackEnv, TABLE_TOP};
use crate::env::config::Demonstrator;

/// The numbers one demonstration follows (metres unless said).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Height above the top cube's centre the gripper first goes to.
    pub approach: f64,
    /// Where the gripper closes, relative to the top cube's centre.
    pub grip: [f64; 3],
    /// Height above the table the cube is lifted to.
    pub lift: f64,
    /// A point the cube is carried through, as (sideways y offset, height above the table)
    /// halfway to the bottom cube; none in the fixed script.
    pub via: Option<[f64; 2]>,
    /// Height above the bottom cube's centre the carried cube hovers at before the descent.
    pub hover: f64,
    /// Where the carried cube's centre is put down, relative to the bottom cube's centre.
    pub place: [f64; 3],
    /// Proportional gain of the position actions (action = gain · error / 0.05 m, clipped).
    pub gain: f64,
    /// Steps the gripper opens in place before it rises (the fixed script rises at once).
    pub settle: usize,
    /// Aim the hover and place by the carried cube (true) or by the gripper (the fixed script,
    /// which grips the cube's centre, so the two agree).
    pub by_cube: bool,
}

impl Plan {
    /// The fixtures' script (`scripted_action` of the fixtures' `stack_paper.py`).
    pub const FIXED: Plan = Plan {
        approach: 0.08,
        grip: [0.0; 3],
        lift: 0.15,
        via: None,
        hover: 0.09,
        place: [0.0, 0.0, 0.045],
        gain: 1.5,
        settle: 0,
        by_cube: false,
    };

    /// A plan drawn from `rng`: grip within ±8 mm of the centre sideways and −4…+10 mm in
    /// height, approach 5–12 cm above, lift to 10–20 cm, a via point ±8 cm sideways at
    /// 10–22 cm, hover 6–11 cm above the bottom cube, place within ±4 mm of its centre, gain
    /// 1.0–2.0; it opens the gripper for 6 steps before rising.
    pub fn varied(rng: &mut ChaCha8Rng) -> Plan {
        let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
        Plan {
            approach: u(0.05, 0.12),
            grip: [u(-0.008, 0.008), u(-0.008, 0.008), u(-0.004, 0.010)],
            lift: u(0.10, 0.20),
            via: Some([u(-0.08, 0.08), u(0.10, 0.22)]),
            hover: u(0.06, 0.11),
            place: [u(-0.004, 0.004), u(-0.004, 0.004), 2.0 * HALF + 0.002],
            gain: u(1.0, 2.0),
            settle: 6,
            by_cube: true,
        }
    }
}

/// The demonstrator's state in one episode.
#[derive(Debug, Clone)]
pub struct Script {
    /// Which cube goes on top (0 = A, 1 = B).
    pub top: usize,
    plan: Plan,
    phase: usize,
    t: usize,
    /// Where the via point is, fixed when the lift ends.
    via_at: [f64; 3],
}

/// Phase that carries the cube through the via point.
const VIA: usize = 4;
/// Phase that releases the cube (the last).
pub const RELEASE: usize = 7;

impl Script {
    /// The fixtures' script putting cube `top` (0 = A, 1 = B) on the other.
    pub fn new(top: usize) -> Self {
        Self::with_plan(top, Plan::FIXED)
    }

    /// A script putting cube `top` on the other along `plan`.
    pub fn with_plan(top: usize, plan: Plan) -> Self {
        Script {
            top,
            plan,
            phase: 0,
            t: 0,
            via_at: [0.0; 3],
        }
    }

    /// The plan it follows.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The current phase (0 approach, 1 descend, 2 close, 3 lift, 4 via, 5 hover, 6 place,
    /// 7 release).
    pub fn phase(&self) -> usize {
        self.phase
    }

    /// The clean action for the env's state now, advancing the phase.
    pub fn act(&mut self, env: &StackEnv) -> [f64; ACT_DIM] {
        let d = env.data();
        let s = env.scene();
        let p = self.plan;
        let eef = d.site_xpos(s.eef_site);
        let top = d.xpos(s.cube_body[self.top]);
        let bottom = d.xpos(s.cube_body[1 - self.top]);
        let add = |a: [f64; 3], b: [f64; 3]| [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
        // The gripper target that brings the carried cube (or the gripper) to `at`.
        let carry = |at: [f64; 3]| {
            if p.by_cube {
                add(eef, [at[0] - top[0], at[1] - top[1], at[2] - top[2]])
            } else {
                at
            }
        };
        let (target, grip) = match self.phase {
            0 => (add(top, [p.grip[0], p.grip[1], p.approach]), -1.0),
            1 | 2 => (add(top, p.grip), if self.phase == 1 { -1.0 } else { 1.0 }),
            3 => (
                [top[0] + p.grip[0], top[1] + p.grip[1], TABLE_TOP + p.lift],
                1.0,
            ),
            VIA => (carry(self.via_at), 1.0),
            5 => (carry(add(bottom, [p.place[0], p.place[1], p.hover])), 1.0),
            6 => (carry(add(bottom, p.place)), 1.0),
            _ if self.t < p.settle => (eef, -1.0),
            _ => (add(eef, [0.0, 0.0, 0.02]), -1.0),
        };
        let delta = [target[0] - eef[0], target[1] - eef[1], target[2] - eef[2]];
        let mut act = [0.0; ACT_DIM];
        for i in 0..3 {
            act[i] = (delta[i] / 0.05 * p.gain).clamp(-1.0, 1.0);
        }
        act[6] = grip;
        self.t += 1;
        let dist = (delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]).sqrt();
        let next = match self.phase {
            0 | 5 => dist < 0.01,
            1 | 6 => dist < 0.008,
            2 => self.t > 8,
            3 => delta[2] < 0.01,
            VIA => dist < 0.02,
            _ => false,
        };
        if self.phase < RELEASE && (next || self.t > 60) {
            if self.phase == 3 {
                self.via_at = match p.via {
                    Some([side, height]) => [
                        (top[0] + bottom[0]) / 2.0,
                        (top[1] + bottom[1]) / 2.0 + side,
                        TABLE_TOP + height,
                    ],
                    None => top,
                };
            }
            self.phase = (self.phase + 1).min(RELEASE);
            if self.phase == VIA && p.via.is_none() {
                self.phase += 1;
            }
            self.t = 0;
        }
        act
    }
}

/// The script and the action-noise stream of the demonstration from reset seed `seed` that puts
/// cube `top` on the other, with the demonstrator `env`'s settings name (a varied plan takes its
/// numbers from the stream first; the fixed script draws nothing).
pub fn start(env: &StackEnv, top: usize, seed: u64) -> (Script, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_de30);
    let script = match env.spec().demonstrator {
        Demonstrator::Varied => Script::with_plan(top, Plan::varied(&mut rng)),
        Demonstrator::Fixed => Script::new(top),
    };
    (script, rng)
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
