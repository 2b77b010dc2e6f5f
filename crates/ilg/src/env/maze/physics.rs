//! One MuJoCo 3.x step of Gymnasium-Robotics' point mass among box walls, in f64
//! (`reference/point-maze.md`): motor and joint damping (implicit in Euler), soft frictionless
//! contacts with margin 0.002 solved exactly as the small convex QP MuJoCo's solver converges
//! to, then semi-implicit Euler.

use super::map::MazeMap;

/// Ball radius (m).
pub const RADIUS: f64 = 0.1;
/// Ball mass: a sphere of radius 0.1 at density 1000 (kg).
pub const MASS: f64 = 4.0 / 3.0 * std::f64::consts::PI * RADIUS * RADIUS * RADIUS * 1000.0;
/// Joint damping (N·s/m).
pub const DAMPING: f64 = 1.0;
/// Motor gear: ctrl 1 gives 100 N.
pub const GEAR: f64 = 100.0;
/// Time step (s); frame_skip 1.
pub const DT: f64 = 0.01;
/// Gymnasium clips the velocity to ±5 before each step.
pub const MAX_SPEED: f64 = 5.0;
/// Contact margin of a ball–box pair: the larger of the two geoms' 0.002 (MuJoCo 3.x; 4.0 adds them).
pub const MARGIN: f64 = 0.002;
// solref (timeconst 0.02, dampratio 1) and solimp (0.9, 0.95, 0.001, 0.5, 2).
const TIMECONST: f64 = 0.02;
const DMIN: f64 = 0.9;
const DMAX: f64 = 0.95;
const WIDTH: f64 = 0.001;
const B_REF: f64 = 2.0 / (DMAX * TIMECONST);
const K_REF: f64 = 1.0 / (DMAX * DMAX * TIMECONST * TIMECONST);
/// Contacts handled per step; a ball touches at most a few boxes.
const MAX_CONTACTS: usize = 8;

/// Position and velocity of the ball.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// (x, y) in metres.
    pub pos: [f64; 2],
    /// (vx, vy) in m/s.
    pub vel: [f64; 2],
}

/// The walls of a map as axis-aligned boxes, with a cell index for finding nearby ones.
#[derive(Debug, Clone)]
pub struct Walls {
    map: MazeMap,
    s: f64,
    /// Cells to look at on each side of the ball's cell.
    reach: usize,
}

impl Walls {
    /// The walls of `map` with cells of side `s` metres.
    pub fn new(map: MazeMap, s: f64) -> Self {
        let reach = ((RADIUS + MARGIN) / s).ceil() as usize;
        Walls { map, s, reach }
    }

    /// The map.
    pub fn map(&self) -> &MazeMap {
        &self.map
    }

    /// Cell side length (m).
    pub fn scaling(&self) -> f64 {
        self.s
    }

    /// Active contacts at `pos`: (normal from box to ball, distance ball surface to box), in
    /// row-major wall order (MuJoCo's geom order).
    fn contacts(&self, pos: [f64; 2], out: &mut [([f64; 2], f64); MAX_CONTACTS]) -> usize {
        let (m, s) = (&self.map, self.s);
        let fj = (pos[0] + m.cols as f64 * s / 2.0) / s;
        let fi = (m.rows as f64 * s / 2.0 - pos[1]) / s;
        let (ci, cj) = (fi.floor() as i64, fj.floor() as i64);
        let r = self.reach as i64;
        let half = s / 2.0;
        let mut n = 0;
        for i in (ci - r).max(0)..=(ci + r).min(m.rows as i64 - 1) {
            for j in (cj - r).max(0)..=(cj + r).min(m.cols as i64 - 1) {
                let (i, j) = (i as usize, j as usize);
                if !m.wall[i * m.cols + j] {
                    continue;
                }
                let c = m.cell_center(i, j, s);
                let (dx, dy) = (pos[0] - c[0], pos[1] - c[1]);
                let (px, py) = (dx.clamp(-half, half), dy.clamp(-half, half));
                let (ex, ey) = (dx - px, dy - py);
                let d2 = ex * ex + ey * ey;
                let (normal, dist) = if d2 > 0.0 {
                    let d = d2.sqrt();
                    ([ex / d, ey / d], d - RADIUS)
                } else {
                    // The centre is inside the box: push out along the least-penetrated axis.
                    let (pen_x, pen_y) = (half - dx.abs(), half - dy.abs());
                    if pen_x <= pen_y {
                        ([dx.signum(), 0.0], -pen_x - RADIUS)
                    } else {
                        ([0.0, dy.signum()], -pen_y - RADIUS)
                    }
                };
                if dist < MARGIN && n < MAX_CONTACTS {
                    out[n] = (normal, dist);
                    n += 1;
                }
            }
        }
        n
    }

    /// One env step: clip the action to [−1, 1] and the velocity to ±5, then MuJoCo's step.
    pub fn step(&self, st: &mut State, action: [f64; 2]) {
        let u = [action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)];
        let v = [
            st.vel[0].clamp(-MAX_SPEED, MAX_SPEED),
            st.vel[1].clamp(-MAX_SPEED, MAX_SPEED),
        ];
        // Smooth force: motor minus damping.
        let f = [GEAR * u[0] - DAMPING * v[0], GEAR * u[1] - DAMPING * v[1]];
        let mut total = f;
        let mut contacts = [([0.0; 2], 0.0); MAX_CONTACTS];
        let n = self.contacts(st.pos, &mut contacts);
        if n > 0 {
            let fc = solve_contacts(&contacts[..n], f, v);
            total[0] += fc[0];
            total[1] += fc[1];
        }
        // Euler with implicit damping: (m + h·b)·acc = F + Jᵀf.
        for k in 0..2 {
            let acc = total[k] / (MASS + DT * DAMPING);
            st.vel[k] = v[k] + DT * acc;
            st.pos[k] += DT * st.vel[k];
        }
    }
}

/// The contact force Jᵀf, with f = argmin_{f ≥ 0} ½ fᵀ(J M⁻¹ Jᵀ + R) f + fᵀ(J a0 − aref).
fn solve_contacts(contacts: &[([f64; 2], f64)], force: [f64; 2], v: [f64; 2]) -> [f64; 2] {
    let n = contacts.len();
    let a0 = [force[0] / MASS, force[1] / MASS];
    let mut a = [[0.0; MAX_CONTACTS]; MAX_CONTACTS];
    let mut b = [0.0; MAX_CONTACTS];
    for (i, &(ni, dist)) in contacts.iter().enumerate() {
        let pos = dist - MARGIN;
        let x = pos.abs() / WIDTH;
        let imp = if x >= 1.0 {
            DMAX
        } else if x <= 0.5 {
            DMIN + (DMAX - DMIN) * 2.0 * x * x
        } else {
            DMIN + (DMAX - DMIN) * (1.0 - 2.0 * (1.0 - x) * (1.0 - x))
        };
        let jv = ni[0] * v[0] + ni[1] * v[1];
        let aref = -B_REF * jv - K_REF * imp * pos;
        b[i] = ni[0] * a0[0] + ni[1] * a0[1] - aref;
        for (j, &(nj, _)) in contacts.iter().enumerate() {
            a[i][j] = (ni[0] * nj[0] + ni[1] * nj[1]) / MASS;
        }
        a[i][i] += (1.0 - imp) / imp / MASS;
    }
    let f = solve_lcp(&a, &b, n);
    let mut out = [0.0; 2];
    for (i, &(ni, _)) in contacts.iter().enumerate() {
        out[0] += ni[0] * f[i];
        out[1] += ni[1] * f[i];
    }
    out
}

/// Solves the LCP w = A f + b ≥ 0, f ≥ 0, fᵀw = 0 for a small positive-definite A by trying
/// active sets, fewest contacts first (exact up to round-off; the solution is unique).
fn solve_lcp(
    a: &[[f64; MAX_CONTACTS]; MAX_CONTACTS],
    b: &[f64; MAX_CONTACTS],
    n: usize,
) -> [f64; MAX_CONTACTS] {
    let mut best = [0.0; MAX_CONTACTS];
    let mut best_violation = f64::INFINITY;
    let mut masks: Vec<u32> = (0..1u32 << n).collect();
    masks.sort_by_key(|m| m.count_ones());
    for mask in masks {
        let idx: Vec<usize> = (0..n).filter(|&i| mask >> i & 1 == 1).collect();
        let mut f = [0.0; MAX_CONTACTS];
        if !solve_sub(a, b, &idx, &mut f) {
            continue;
        }
        // Violation of f ≥ 0 on the active set and w ≥ 0 off it.
        let mut violation: f64 = 0.0;
        for i in 0..n {
            if mask >> i & 1 == 1 {
                violation = violation.max(-f[i]);
            } else {
                let w: f64 = b[i] + (0..n).map(|j| a[i][j] * f[j]).sum::<f64>();
                violation = violation.max(-w);
            }
        }
        if violation <= 0.0 {
            return f;
        }
        if violation < best_violation {
            best_violation = violation;
            best = f;
        }
    }
    best
}

/// Solves A[idx, idx] f[idx] = −b[idx] by Gaussian elimination with partial pivoting.
fn solve_sub(
    a: &[[f64; MAX_CONTACTS]; MAX_CONTACTS],
    b: &[f64; MAX_CONTACTS],
    idx: &[usize],
    f: &mut [f64; MAX_CONTACTS],
) -> bool {
    let k = idx.len();
    let mut m = [[0.0; MAX_CONTACTS + 1]; MAX_CONTACTS];
    for (r, &i) in idx.iter().enumerate() {
        for (c, &j) in idx.iter().enumerate() {
            m[r][c] = a[i][j];
        }
        m[r][k] = -b[i];
    }
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&x, &y| m[x][col].abs().total_cmp(&m[y][col].abs()))
            .expect("invariant: non-empty range");
        if m[piv][col].abs() < 1e-300 {
            return false;
        }
        m.swap(col, piv);
        let pivot_row = m[col];
        for row in m.iter_mut().take(k).skip(col + 1) {
            let factor = row[col] / pivot_row[col];
            for (x, p) in row.iter_mut().zip(pivot_row.iter()).take(k + 1).skip(col) {
                *x -= factor * p;
            }
        }
    }
    for r in (0..k).rev() {
        let mut s = m[r][k];
        for c in r + 1..k {
            s -= m[r][c] * f[idx[c]];
        }
        f[idx[r]] = s / m[r][r];
    }
    true
}
