//! The Stack family's true state as a simulated teacher reads it, and its landmark tests
//! (`stack.md` §5), apart from the simulator so teachers and judges need no MuJoCo.

pub use crate::env::config::GraspRule;

/// Height of the table's top, metres.
pub const TABLE_TOP: f64 = 0.8;
/// Half the cubes' side, metres (App. E.1's 0.04 m cubes).
pub const HALF: f64 = 0.02;
/// Where a Stack observation holds the end effector's position (robosuite's `robot0_eef_pos`):
/// (start, length).
pub const EEF_POS: (usize, usize) = (21, 3);
/// Where a Stack observation holds the fingers' joint positions (`robot0_gripper_qpos`):
/// (start, length); their difference is the gap between the fingers (0.08 m wide open).
pub const GRIPPER_QPOS: (usize, usize) = (28, 2);

/// The gap between the fingers, metres, of a Stack observation.
pub fn finger_gap(obs: &[f64]) -> f64 {
    obs[GRIPPER_QPOS.0] - obs[GRIPPER_QPOS.0 + 1]
}

/// The true state a simulated Stack teacher judges (not shown to the learner).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Cube positions (A, B), as robosuite reads them after a step.
    pub cube: [[f64; 3]; 2],
    /// robosuite's `_check_grasp`: both finger pads touch the cube (A, B).
    pub grasped: [bool; 2],
    /// The cubes touch.
    pub touching: bool,
}

impl Truth {
    /// Length of [`Truth::write`]'s vector.
    pub const DIM: usize = 9;
    /// Flat form: A xyz, B xyz, grasped A, grasped B, touching (1 or 0).
    pub fn write(&self, out: &mut [f64]) {
        out[..3].copy_from_slice(&self.cube[0]);
        out[3..6].copy_from_slice(&self.cube[1]);
        out[6] = f64::from(u8::from(self.grasped[0]));
        out[7] = f64::from(u8::from(self.grasped[1]));
        out[8] = f64::from(u8::from(self.touching));
    }
    /// Is cube `c` lifted, by `rule`? Centre: its centre ≥ 0.021 m above the table (lifted
    /// ≥ 1 mm); bottom: its bottom face ≥ 0.021 m above it (lifted ≥ 2.1 cm).
    pub fn lifted(&self, c: usize, rule: GraspRule) -> bool {
        let h = self.cube[c][2] - TABLE_TOP - if rule == GraspRule::Bottom { HALF } else { 0.0 };
        h >= 0.021
    }
    /// robosuite's stack test with cube `top` on the other: `top` not grasped, its centre
    /// more than a cube height above the table, the cubes touching.
    pub fn stacked(&self, top: usize) -> bool {
        !self.grasped[top] && self.cube[top][2] > TABLE_TOP + 2.0 * HALF && self.touching
    }
    /// robosuite Stack's reaching-and-grasping term (the first of `staged_rewards`) for cube
    /// `c`, the end effector at `eef`: 0.25·(1 − tanh(10·‖eef − cube‖)), plus 0.25 while the
    /// cube is grasped.
    pub fn reach_reward(&self, c: usize, eef: [f64; 3]) -> f64 {
        let d = (0..3)
            .map(|i| (eef[i] - self.cube[c][i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let grasp = if self.grasped[c] { 0.25 } else { 0.0 };
        (1.0 - (10.0 * d).tanh()) * 0.25 + grasp
    }
    /// robosuite Stack's lifting-and-aligning term (the second of `staged_rewards`) for cube `c`
    /// over the other: 0 unless its centre is more than 0.04 m above the table, else 1 + 0.5·(1
    /// − tanh(the cubes' horizontal distance)).
    pub fn lift_reward(&self, c: usize) -> f64 {
        let (top, other) = (self.cube[c], self.cube[1 - c]);
        // robosuite's margin is 0.04 m whatever the cube size.
        if top[2] <= TABLE_TOP + 0.04 {
            return 0.0;
        }
        let d = ((top[0] - other[0]).powi(2) + (top[1] - other[1]).powi(2)).sqrt();
        1.0 + 0.5 * (1.0 - d.tanh())
    }
    /// Reads [`Truth::write`]'s form.
    pub fn read(v: &[f64]) -> Truth {
        Truth {
            cube: [[v[0], v[1], v[2]], [v[3], v[4], v[5]]],
            grasped: [v[6] > 0.5, v[7] > 0.5],
            touching: v[8] > 0.5,
        }
    }
}
