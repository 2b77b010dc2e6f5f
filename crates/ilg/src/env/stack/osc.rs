//! robosuite 1.5.2's Panda "BASIC" composite controller, restated: operational-space control
//! of the arm's pose (OSC_POSE: kp 150, damping ratio 1, fixed impedance, delta input in the
//! robot base's frame, goal from the achieved pose) and the gripper's "GRIP" controller.
//!
//! What makes its controls equal robosuite's (to ~1e-12 on most steps of the fixture, 5.4e-9 at
//! worst; `docs/stack.md` says how each point was found):
//! - the goal is set once per env step, after the first substep's `mj_step1`;
//! - `quat2mat` rounds the quaternion to f32 and squares its norm as OpenBLAS `sdot` does;
//! - `axisangle2quat` treats only an exactly zero rotation as none (`math.isclose(a, 0)`);
//! - the first substep of an episode uses the mass matrix of the controller's construction
//!   (arm at its reset joints, fingers and cubes at qpos0);
//! - torques and finger controls are clipped to the actuators' control ranges.

use super::mj::{Data, Model};

/// Arm joints.
pub const ARM: usize = 7;
const KP: f64 = 150.0;
const NULL_KP: f64 = 10.0;
/// The arm's translation per unit action, metres, and rotation, radians (output limits).
const POS_SCALE: f64 = 0.05;
const ROT_SCALE: f64 = 0.5;
/// The gripper's state moves this much per env step toward open (−1) or closed (+1).
const GRIP_SPEED: f64 = 0.2;

type Mat3 = [f64; 9];

/// The controller of one env.
#[derive(Clone)]
pub struct Osc {
    eef_site: usize,
    base_site: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    grip: [f64; 2],
    goal_pos: [f64; 3],
    goal_ori: Mat3,
    /// The nullspace posture target: the arm's joints at reset.
    pub initial_joint: [f64; ARM],
    stale_mass: Option<[f64; ARM * ARM]>,
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    mass: Vec<f64>,
}

impl Osc {
    /// A controller for the model's Panda (grip site and base site ids).
    pub fn new(model: &Model, eef_site: usize, base_site: usize) -> Self {
        let nv = model.nv();
        let range = model.ctrl_range();
        Osc {
            eef_site,
            base_site,
            lo: range.iter().step_by(2).copied().collect(),
            hi: range.iter().skip(1).step_by(2).copied().collect(),
            grip: [0.0; 2],
            goal_pos: [0.0; 3],
            goal_ori: [0.0; 9],
            initial_joint: [0.0; ARM],
            stale_mass: None,
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
            mass: vec![0.0; nv * nv],
        }
    }

    /// Starts an episode: the posture target, the gripper state at 0, and the arm's block of
    /// the mass matrix the first substep will use (robosuite's stale one).
    pub fn reset(&mut self, initial_joint: [f64; ARM], stale_mass: [f64; ARM * ARM]) {
        self.initial_joint = initial_joint;
        self.grip = [0.0; 2];
        self.stale_mass = Some(stale_mass);
    }

    /// The gripper state (robosuite's `current_action` of the Panda gripper).
    pub fn grip(&self) -> [f64; 2] {
        self.grip
    }
    /// Sets the gripper state (replaying a recording from the middle).
    pub fn set_grip(&mut self, grip: [f64; 2]) {
        self.grip = grip;
    }

    /// The arm block of the current mass matrix.
    pub fn arm_mass(&mut self, d: &Data) -> [f64; ARM * ARM] {
        let nv = d.model().nv();
        d.full_m(&mut self.mass);
        let mut m = [0.0; ARM * ARM];
        for i in 0..ARM {
            m[i * ARM..(i + 1) * ARM].copy_from_slice(&self.mass[i * nv..i * nv + ARM]);
        }
        m
    }

    /// The policy step: the new pose goal from the achieved pose and the scaled delta, and the
    /// gripper state. Call after the first substep's `mj_step1`.
    pub fn set_goal(&mut self, d: &Data, action: &[f64]) {
        let mut delta = [0.0; 6];
        for (k, x) in delta.iter_mut().enumerate() {
            let a = action[k].clamp(-1.0, 1.0);
            *x = a * if k < 3 { POS_SCALE } else { ROT_SCALE };
        }
        let (p0, r0) = (d.site_xpos(self.base_site), d.site_xmat(self.base_site));
        let (pe, re) = (d.site_xpos(self.eef_site), d.site_xmat(self.eef_site));
        // The achieved pose in the base frame: (R0ᵀ, −R0ᵀ p0) applied to the eef pose.
        let r0t = transpose(&r0);
        let minus = mat_vec(&r0t, &p0);
        let local = mat_vec(&r0t, &pe);
        for i in 0..3 {
            self.goal_pos[i] = (local[i] - minus[i]) + delta[i];
        }
        let rot = quat2mat(axisangle2quat([delta[3], delta[4], delta[5]]));
        self.goal_ori = mat_mul(&rot, &mat_mul(&r0t, &re));
        let s = action[6].signum_or_zero();
        self.grip[0] = (self.grip[0] - GRIP_SPEED * s).clamp(-1.0, 1.0);
        self.grip[1] = (self.grip[1] + GRIP_SPEED * s).clamp(-1.0, 1.0);
    }

    /// One substep's controls (7 joint torques, 2 finger positions), clipped to the ranges.
    /// Call after `mj_step1`.
    pub fn control(&mut self, d: &Data, ctrl: &mut [f64]) {
        let nv = d.model().nv();
        let kd = 2.0 * KP.sqrt();
        let (p0, r0) = (d.site_xpos(self.base_site), d.site_xmat(self.base_site));
        let (pe, re) = (d.site_xpos(self.eef_site), d.site_xmat(self.eef_site));
        d.jac_site(self.eef_site, &mut self.jacp, &mut self.jacr);
        let qvel = d.qvel();
        let (mut v, mut w) = ([0.0; 3], [0.0; 3]);
        for i in 0..3 {
            v[i] = dot(&self.jacp[i * nv..(i + 1) * nv], qvel);
            w[i] = dot(&self.jacr[i * nv..(i + 1) * nv], qvel);
        }
        let g = mat_vec(&r0, &self.goal_pos);
        let desired_ori = mat_mul(&r0, &self.goal_ori);
        let oerr = orientation_error(&desired_ori, &re);
        let (mut force, mut torque) = ([0.0; 3], [0.0; 3]);
        for i in 0..3 {
            let pos_err = (p0[i] + g[i]) - pe[i];
            force[i] = pos_err * KP + (-v[i]) * kd;
            torque[i] = oerr[i] * KP + (-w[i]) * kd;
        }
        let mass = match self.stale_mass.take() {
            Some(m) => m,
            None => self.arm_mass(d),
        };
        // J = [Jp; Jr] over the arm's joints, 6 × 7.
        let mut j = [0.0; 6 * ARM];
        for i in 0..3 {
            j[i * ARM..(i + 1) * ARM].copy_from_slice(&self.jacp[i * nv..i * nv + ARM]);
            j[(3 + i) * ARM..(4 + i) * ARM].copy_from_slice(&self.jacr[i * nv..i * nv + ARM]);
        }
        let mut minv = [0.0; ARM * ARM];
        inverse(&mass, ARM, &mut minv);
        let mut jm = [0.0; 6 * ARM]; // J M⁻¹
        mul(&j, &minv, 6, ARM, ARM, &mut jm);
        let mut lam_full = [0.0; 36];
        let mut tmp = [0.0; 36];
        mul_t(&jm, &j, 6, ARM, 6, &mut tmp);
        inverse(&tmp, 6, &mut lam_full);
        let (jp, jr) = j.split_at(3 * ARM);
        let mut lam_pos = [0.0; 9];
        let mut lam_ori = [0.0; 9];
        for (jx, lam) in [(jp, &mut lam_pos), (jr, &mut lam_ori)] {
            let mut jxm = [0.0; 3 * ARM];
            mul(jx, &minv, 3, ARM, ARM, &mut jxm);
            let mut inv = [0.0; 9];
            mul_t(&jxm, jx, 3, ARM, 3, &mut inv);
            inverse(&inv, 3, lam);
        }
        // Jbar = M⁻¹ Jᵀ Λ, N = I − Jbar J.
        let mut minv_jt = [0.0; ARM * 6];
        mul_t(&minv, &j, ARM, ARM, 6, &mut minv_jt);
        let mut jbar = [0.0; ARM * 6];
        mul(&minv_jt, &lam_full, ARM, 6, 6, &mut jbar);
        let mut jbar_j = [0.0; ARM * ARM];
        mul(&jbar, &j, ARM, 6, ARM, &mut jbar_j);
        let mut wrench = [0.0; 6];
        wrench[..3].copy_from_slice(&mat_vec(&lam_pos, &force));
        wrench[3..].copy_from_slice(&mat_vec(&lam_ori, &torque));
        let bias = d.qfrc_bias();
        let qpos = d.qpos();
        let null_kv = NULL_KP.sqrt() * 2.0;
        let pose: [f64; ARM] = std::array::from_fn(|i| {
            NULL_KP * (self.initial_joint[i] - qpos[i]) - null_kv * qvel[i]
        });
        let pose_torque: [f64; ARM] =
            std::array::from_fn(|i| dot(&mass[i * ARM..(i + 1) * ARM], &pose));
        for i in 0..ARM {
            // Jᵀ · wrench + bias, then Nᵀ · pose torques (column i of N).
            let mut t = 0.0;
            for (r, wr) in wrench.iter().enumerate() {
                t += j[r * ARM + i] * wr;
            }
            t += bias[i];
            let mut null = 0.0;
            for (r, pt) in pose_torque.iter().enumerate() {
                let n = if r == i { 1.0 } else { 0.0 } - jbar_j[r * ARM + i];
                null += n * pt;
            }
            ctrl[i] = (t + null).clamp(self.lo[i], self.hi[i]);
        }
        // Each finger: bias + weight · grip over its control range.
        for k in 0..2 {
            let (lo, hi) = (self.lo[ARM + k], self.hi[ARM + k]);
            let (bias, weight) = (0.5 * (hi + lo), 0.5 * (hi - lo));
            ctrl[ARM + k] = (bias + weight * self.grip[k]).clamp(lo, hi);
        }
    }
}

trait SignumOrZero {
    fn signum_or_zero(self) -> f64;
}
impl SignumOrZero for f64 {
    /// numpy's sign: 0 for 0 (and NaN for NaN, which the env never passes).
    fn signum_or_zero(self) -> f64 {
        if self > 0.0 {
            1.0
        } else if self < 0.0 {
            -1.0
        } else {
            0.0
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn transpose(m: &Mat3) -> Mat3 {
    [m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]
}

fn mat_vec(m: &[f64], v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| m[3 * i] * v[0] + m[3 * i + 1] * v[1] + m[3 * i + 2] * v[2])
}

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [0.0; 9];
    mul(a, b, 3, 3, 3, &mut out);
    out
}

/// out (r×c) = a (r×k) · b (k×c), row-major.
fn mul(a: &[f64], b: &[f64], r: usize, k: usize, c: usize, out: &mut [f64]) {
    for i in 0..r {
        for jj in 0..c {
            let mut s = 0.0;
            for x in 0..k {
                s += a[i * k + x] * b[x * c + jj];
            }
            out[i * c + jj] = s;
        }
    }
}

/// out (r×c) = a (r×k) · bᵀ, b being c×k, row-major.
fn mul_t(a: &[f64], b: &[f64], r: usize, k: usize, c: usize, out: &mut [f64]) {
    for i in 0..r {
        for jj in 0..c {
            out[i * c + jj] = dot(&a[i * k..(i + 1) * k], &b[jj * k..(jj + 1) * k]);
        }
    }
}

/// The inverse of an n×n matrix by Gauss–Jordan elimination with partial pivoting (the
/// matrices here are symmetric positive definite: the arm's inertia and its operational-space
/// inverses, full rank away from singular poses, where robosuite's pseudo-inverse equals it).
fn inverse(a: &[f64], n: usize, out: &mut [f64]) {
    let mut m = [0.0; 49];
    let m = &mut m[..n * n];
    m.copy_from_slice(&a[..n * n]);
    for (i, o) in out[..n * n].iter_mut().enumerate() {
        *o = if i / n == i % n { 1.0 } else { 0.0 };
    }
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&x, &y| m[x * n + col].abs().total_cmp(&m[y * n + col].abs()))
            .expect("n > 0");
        if pivot != col {
            for k in 0..n {
                m.swap(col * n + k, pivot * n + k);
                out.swap(col * n + k, pivot * n + k);
            }
        }
        let p = m[col * n + col];
        for k in 0..n {
            m[col * n + k] /= p;
            out[col * n + k] /= p;
        }
        for row in 0..n {
            if row == col {
                continue;
            }
            let f = m[row * n + col];
            if f != 0.0 {
                for k in 0..n {
                    m[row * n + k] -= f * m[col * n + k];
                    out[row * n + k] -= f * out[col * n + k];
                }
            }
        }
    }
}

/// robosuite's orientation error: ½ Σ cᵢ × dᵢ over the columns of current and desired.
fn orientation_error(desired: &Mat3, current: &Mat3) -> [f64; 3] {
    let col = |m: &Mat3, k: usize| [m[k], m[3 + k], m[6 + k]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let (c1, c2, c3) = (
        cross(col(current, 0), col(desired, 0)),
        cross(col(current, 1), col(desired, 1)),
        cross(col(current, 2), col(desired, 2)),
    );
    std::array::from_fn(|i| 0.5 * ((c1[i] + c2[i]) + c3[i]))
}

/// robosuite's axisangle2quat, (x, y, z, w); only an exactly zero rotation is none.
fn axisangle2quat(v: [f64; 3]) -> [f64; 4] {
    let angle = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if angle == 0.0 {
        return [0.0, 0.0, 0.0, 1.0];
    }
    let s = (angle / 2.0).sin();
    [
        v[0] / angle * s,
        v[1] / angle * s,
        v[2] / angle * s,
        (angle / 2.0).cos(),
    ]
}

/// robosuite's quat2mat (numba) of an (x, y, z, w) quaternion, with its f32 arithmetic: the
/// quaternion rounded to f32 and reordered (w, x, y, z); its squared norm as OpenBLAS sdot
/// sums it (f64 sum of f32 squares, rounded to f32); scaled by √(2/n) in f64 and rounded to
/// f32; the outer product in f32; the diagonal 1 − a − b in f64, the rest f32 sums.
pub fn quat2mat(q: [f64; 4]) -> Mat3 {
    let q = [q[3] as f32, q[0] as f32, q[1] as f32, q[2] as f32];
    let n = q.iter().map(|&x| f64::from(x * x)).sum::<f64>() as f32;
    if f64::from(n) < f64::EPSILON * 4.0 {
        return [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    }
    let s = (2.0 / f64::from(n)).sqrt();
    let q = q.map(|x| (f64::from(x) * s) as f32);
    let p = |i: usize, j: usize| q[i] * q[j];
    let f = f64::from;
    [
        1.0 - f(p(2, 2)) - f(p(3, 3)),
        f(p(1, 2) - p(3, 0)),
        f(p(1, 3) + p(2, 0)),
        f(p(1, 2) + p(3, 0)),
        1.0 - f(p(1, 1)) - f(p(3, 3)),
        f(p(2, 3) - p(1, 0)),
        f(p(1, 3) - p(2, 0)),
        f(p(2, 3) + p(1, 0)),
        1.0 - f(p(1, 1)) - f(p(2, 2)),
    ]
}
