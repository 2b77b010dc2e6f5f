//! Evaluation of a path policy: any-time success of the whole task (some final landmark
//! reached at any step of a rollout, `baselines-and-results.md`), and the any-time reach rate
//! of every landmark on the path.

use serde::{Deserialize, Serialize};

use crate::env::{Env, Outcome, VecEnv};
use crate::graph::VertexId;
use crate::planner::{PathPolicy, Policy, retain_rows};

/// What an evaluation measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Rollouts run.
    pub episodes: usize,
    /// Steps per rollout (the task's evaluation horizon; before session 8, the path policy's
    /// own horizon for ILG-Learn and RCE).
    pub horizon: usize,
    /// Fraction of rollouts that reached a final landmark at some step.
    pub success_rate: f64,
    /// Per landmark on the path: the fraction of rollouts that reached it at some step.
    pub reach: Vec<(VertexId, f64)>,
    /// Where the rollouts are at the path policy's own horizon, the one step an estimate's
    /// query asks about (planner.md §5), when that horizon ends before the evaluation's.
    /// Absent in results written before it was measured and for baselines (no horizon of
    /// their own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_horizon: Option<AtHorizon>,
    /// Per segment of the path policy that ends before the evaluation does: where the
    /// rollouts are when it hands over (the step its edge's estimates asked about, frozen with
    /// the edge). Shows which edge of the chain loses the rollouts. Empty for baselines and in
    /// results written before it was measured.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segment_ends: Vec<SegmentEnd>,
}

/// The rollouts at the end of one segment of the path policy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SegmentEnd {
    /// The landmark the segment's edge leads to.
    pub vertex: VertexId,
    /// The segment's last step, from the start (the sum of the horizons up to it).
    pub step: usize,
    /// Fraction of rollouts in that landmark after that many steps (a rollout that
    /// terminated sooner is judged at its last state).
    pub in_it: f64,
}

/// The rollouts at the path policy's horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AtHorizon {
    /// The path policy's horizon (steps from the start).
    pub step: usize,
    /// Fraction of rollouts in a final landmark after that many steps (a rollout that
    /// terminated sooner is judged at its last state).
    pub in_final: f64,
}

impl EvalResult {
    /// The result of `episodes` rollouts of `horizon` steps of which `wins` reached a final
    /// landmark and `reached[i]` reached `path[i]`.
    pub fn of_counts(
        episodes: usize,
        horizon: usize,
        wins: usize,
        path: &[VertexId],
        reached: &[usize],
    ) -> Self {
        let n = episodes.max(1) as f64;
        EvalResult {
            episodes,
            horizon,
            success_rate: wins as f64 / n,
            reach: path
                .iter()
                .zip(reached)
                .map(|(&v, &r)| (v, r as f64 / n))
                .collect(),
            at_horizon: None,
            segment_ends: Vec::new(),
        }
    }

    /// The 95% Wilson score interval of the success rate over these rollouts: where the
    /// policy's true rate lies, given how many rollouts measured it (1000 rollouts at 0.891:
    /// 0.870–0.909, so such a run cannot be told from 0.9).
    pub fn success_interval(&self) -> (f64, f64) {
        wilson95(self.success_rate, self.episodes)
    }
}

/// The 95% Wilson score interval of a fraction `p` measured over `n` trials (z = 1.96); the
/// whole of [0, 1] when there were none.
pub fn wilson95(p: f64, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    const Z: f64 = 1.959_963_984_540_054;
    let n = n as f64;
    let z2 = Z * Z / n;
    let centre = (p + z2 / 2.0) / (1.0 + z2);
    let half = Z / (1.0 + z2) * (p * (1.0 - p) / n + z2 / (4.0 * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Judges landmarks: `inside(v, obs, truth)`.
pub type Judge<'a> = dyn Fn(VertexId, &[f64], &[f64]) -> bool + 'a;

/// Rollouts evaluated together in lockstep (one batched policy call per step).
const EVAL_BATCH: usize = 256;

/// The rollouts of one evaluation: how many, how long, from which starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalPlan {
    /// Rollouts.
    pub episodes: usize,
    /// Steps of each (the task's evaluation horizon, the same for every method): a path
    /// policy whose segments end sooner hands over to its last segment.
    pub horizon: usize,
    /// Rollout k starts from `env.reset(seed0 + k)`.
    pub seed0: u64,
}

/// Where each rollout of a batch stands, row by row: what it has reached, where it is now,
/// and what it was at the checkpoints an evaluation reports (the path policy's horizon, each
/// segment's end).
struct Rows<'a> {
    path: &'a [VertexId],
    finals: &'a [VertexId],
    /// (index in `path` of segment i's landmark, the step segment i ends after).
    ends: &'a [(usize, usize)],
    /// The path policy's horizon, when it ends before the evaluation does.
    ph: Option<usize>,
    /// Per row and path landmark: reached at some step; in it at the last state looked at.
    hit: Vec<bool>,
    now_at: Vec<bool>,
    /// Per row and segment end: in that segment's landmark after its last step.
    at_end: Vec<bool>,
    /// Per row: reached a final; terminated; in a final at the last state looked at; in one
    /// after `ph` steps.
    done: Vec<bool>,
    stopped: Vec<bool>,
    now_in: Vec<bool>,
    held: Vec<bool>,
}

impl Rows<'_> {
    fn p(&self) -> usize {
        self.path.len()
    }

    fn e(&self) -> usize {
        self.ends.len()
    }

    /// Looks at the states after `steps` steps (`obs`, `truth`: rows of `od`, `td`) of the
    /// rollouts still running, and freezes the checkpoints that fall on that step.
    fn look(
        &mut self,
        steps: usize,
        obs: &[f64],
        truth: &[f64],
        dims: (usize, usize),
        inside: &Judge<'_>,
    ) {
        let (od, td, p) = (dims.0, dims.1, self.p());
        for (k, o) in obs.chunks_exact(od).enumerate() {
            if self.stopped[k] {
                continue;
            }
            let s = &truth[k * td..(k + 1) * td];
            let row = k * p..(k + 1) * p;
            for ((h, a), &v) in self.hit[row.clone()]
                .iter_mut()
                .zip(&mut self.now_at[row])
                .zip(self.path)
            {
                *a = inside(v, o, s);
                *h |= *a;
            }
            self.now_in[k] = self.finals.iter().any(|&f| inside(f, o, s));
            self.done[k] |= self.now_in[k];
        }
        let rows = self.done.len();
        self.freeze(0..rows, |at| at == steps);
    }

    /// For rows `rows`: the checkpoints whose step `due` accepts take the row's last state.
    fn freeze(&mut self, rows: std::ops::Range<usize>, due: impl Fn(usize) -> bool) {
        let (p, e) = (self.p(), self.e());
        let held_due = self.ph.is_some_and(&due);
        let ends_due: Vec<(usize, usize)> = (self.ends.iter().enumerate())
            .filter(|(_, (_, at))| due(*at))
            .map(|(i, &(v, _))| (i, v))
            .collect();
        if !held_due && ends_due.is_empty() {
            return;
        }
        for k in rows {
            if held_due {
                self.held[k] = self.now_in[k];
            }
            for &(i, v) in &ends_due {
                self.at_end[k * e + i] = self.now_at[k * p + v];
            }
        }
    }

    /// After the step that made `steps` steps: rows whose rollout terminated then are judged at
    /// that last state for every checkpoint still ahead.
    fn stop(&mut self, steps: usize, out: &[Outcome]) {
        for (k, o) in out.iter().enumerate() {
            if o.terminated && !self.stopped[k] {
                self.stopped[k] = true;
                self.freeze(k..k + 1, |at| at > steps);
            }
        }
    }

    /// Nothing can change any more for row `k` once states after 0..=`t` steps have been
    /// looked at: its rollout terminated, or it has reached a final and every landmark of the
    /// path and every checkpoint is behind it.
    fn settled(&self, k: usize, t: usize) -> bool {
        let p = self.p();
        self.stopped[k]
            || (self.ph.is_none_or(|h| t >= h)
                && self.done[k]
                && self.hit[k * p..(k + 1) * p].iter().all(|&h| h))
    }

    fn retain(&mut self, keep: &[bool]) {
        let (p, e) = (self.p(), self.e());
        retain_rows(&mut self.hit, keep, p);
        retain_rows(&mut self.now_at, keep, p);
        retain_rows(&mut self.at_end, keep, e);
        for v in [
            &mut self.done,
            &mut self.stopped,
            &mut self.now_in,
            &mut self.held,
        ] {
            retain_rows(v, keep, 1);
        }
    }
}

/// What the rollouts that have left their batches add up to.
struct Tally {
    success: usize,
    reached: Vec<usize>,
    held: usize,
    at_end: Vec<usize>,
}

impl Tally {
    /// Adds row `k` of `rows`, whose every checkpoint is behind it or frozen.
    fn add(&mut self, rows: &Rows<'_>, k: usize) {
        let (p, e) = (rows.p(), rows.e());
        self.success += rows.done[k] as usize;
        // Set only when the path policy has a horizon of its own.
        self.held += rows.held[k] as usize;
        for (r, &h) in self.reached.iter_mut().zip(&rows.hit[k * p..(k + 1) * p]) {
            *r += h as usize;
        }
        for (c, &a) in self.at_end.iter_mut().zip(&rows.at_end[k * e..(k + 1) * e]) {
            *c += a as usize;
        }
    }
}

/// Runs the rollouts of `plan` with `policy`, in lockstep batches. `inside(v, obs, truth)`
/// judges landmarks (the simulated teacher's definition, not counted as queries).
pub fn evaluate_path<E: Env + Clone, P: Policy>(
    env: &mut E,
    policy: &PathPolicy<P>,
    path: &[VertexId],
    finals: &[VertexId],
    inside: &Judge<'_>,
    plan: EvalPlan,
) -> EvalResult {
    let (od, ad, td) = (env.obs_dim(), env.act_dim(), env.truth_dim());
    let EvalPlan {
        episodes,
        horizon,
        seed0,
    } = plan;
    let p = path.len();
    // The step an estimate's query asks about, if it comes before the evaluation's last (a
    // baseline's policy, given the evaluation's horizon as its own, asks no other question).
    let ph = Some(policy.horizon()).filter(|&h| h < horizon);
    // Segment i leads to path[i + 1] and ends after `ends[i]` steps; only those ending before
    // the evaluation does (all of them end by `ph`), and only when the segments are the path's
    // edges.
    let ends: Vec<(usize, usize)> = if policy.segments.len() + 1 == p {
        policy
            .segments
            .iter()
            .scan(0, |sum, (_, h)| {
                *sum += h;
                Some(*sum)
            })
            .enumerate()
            .map(|(i, step)| (i + 1, step))
            .filter(|&(_, step)| step < horizon)
            .collect()
    } else {
        Vec::new()
    };
    let e = ends.len();
    let mut tally = Tally {
        success: 0,
        reached: vec![0; p],
        held: 0,
        at_end: vec![0; e],
    };
    let mut start = 0;
    while start < episodes {
        let n = EVAL_BATCH.min(episodes - start);
        let mut envs = VecEnv::new(vec![env.clone(); n]);
        let seeds: Vec<u64> = (start..start + n)
            .map(|k| seed0.wrapping_add(k as u64))
            .collect();
        let (mut obs, mut act) = (vec![0.0; n * od], vec![0.0; n * ad]);
        let mut truth = vec![0.0; n * td];
        let mut out = vec![Outcome::default(); n];
        envs.reset(&seeds, &mut obs);
        policy.begin(n);
        let mut rows = Rows {
            path,
            finals,
            ends: &ends,
            ph,
            hit: vec![false; n * p],
            now_at: vec![false; n * p],
            at_end: vec![false; n * e],
            done: vec![false; n],
            stopped: vec![false; n],
            now_in: vec![false; n],
            held: vec![false; n],
        };
        envs.truth(&mut truth);
        rows.look(0, &obs, &truth, (od, td), inside);
        // A settled rollout leaves the batch (its tally is final), and the others go on
        // without it; the result is exactly that of running it to the end (for a policy whose
        // actions for one row do not depend on the other rows).
        let mut m = n;
        for t in 0..horizon {
            // States after 0..=t steps have been looked at.
            let keep: Vec<bool> = (0..m).map(|k| !rows.settled(k, t)).collect();
            if keep.contains(&false) {
                for k in (0..m).filter(|&k| !keep[k]) {
                    tally.add(&rows, k);
                }
                m = keep.iter().filter(|&&k| k).count();
                if m == 0 {
                    break;
                }
                envs.retain(&keep);
                policy.retain(&keep);
                retain_rows(&mut obs, &keep, od);
                rows.retain(&keep);
                act.truncate(m * ad);
                truth.truncate(m * td);
                out.truncate(m);
            }
            policy.act_batch(t, &obs, m, &mut act);
            envs.step(&act, &mut obs, &mut out);
            envs.truth(&mut truth);
            rows.look(t + 1, &obs, &truth, (od, td), inside);
            rows.stop(t + 1, &out);
        }
        for k in 0..m {
            tally.add(&rows, k);
        }
        start += n;
    }
    let mut result = EvalResult::of_counts(episodes, horizon, tally.success, path, &tally.reached);
    let n = episodes.max(1) as f64;
    result.at_horizon = ph.map(|step| AtHorizon {
        step,
        in_final: tally.held as f64 / n,
    });
    result.segment_ends = ends
        .iter()
        .zip(&tally.at_end)
        .map(|(&(v, step), &c)| SegmentEnd {
            vertex: path[v],
            step,
            in_it: c as f64 / n,
        })
        .collect();
    result
}

/// The (x, y) positions of one rollout.
pub type Trajectory = Vec<[f64; 2]>;

/// Positions (x, y) — observation components `xy` and `xy + 1` — of `n` rollouts of `policy`
/// from `env.reset(seed0 + k)` over its horizon, for pictures.
pub fn rollout_positions<E: Env, P: Policy>(
    env: &mut E,
    policy: &PathPolicy<P>,
    n: u64,
    seed0: u64,
    xy: usize,
) -> Vec<Trajectory> {
    let (mut obs, mut act) = (vec![0.0; env.obs_dim()], vec![0.0; env.act_dim()]);
    (0..n)
        .map(|k| {
            env.reset(seed0.wrapping_add(k), &mut obs);
            policy.begin(1);
            let mut path = vec![[obs[xy], obs[xy + 1]]];
            for t in 0..policy.horizon() {
                policy.act(t, &obs, &mut act);
                env.step(&act, &mut obs);
                path.push([obs[xy], obs[xy + 1]]);
            }
            path
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Wilson intervals worked by hand: with z = 1.96, p = k/n, z2 = z²/n, the centre is
    /// (p + z2/2)/(1 + z2) and the half-width z/(1 + z2)·sqrt(p(1 − p)/n + z2/(4n)).
    /// 891 of 1000: z2 = 0.0038415, centre 0.889504, half 0.019336 → 0.87017–0.90884.
    /// 30 of 30: z2 = 0.128049, centre 0.943243, half 0.056757 → 0.88649–1.
    /// 0 of 30: centre 0.056757, the same half → 0–0.11351.
    #[test]
    fn wilson_intervals_match_the_hand_worked_values() {
        let close = |(lo, hi): (f64, f64), (a, b): (f64, f64)| {
            assert!((lo - a).abs() < 5e-5 && (hi - b).abs() < 5e-5, "{lo} {hi}")
        };
        close(wilson95(0.891, 1000), (0.87017, 0.90884));
        close(wilson95(1.0, 30), (0.88649, 1.0));
        close(wilson95(0.0, 30), (0.0, 0.11351));
        assert_eq!(wilson95(0.5, 0), (0.0, 1.0));
        let r = EvalResult::of_counts(1000, 190, 891, &[], &[]);
        close(r.success_interval(), (0.87017, 0.90884));
    }

    /// x = 0 at reset, one more each step whatever the action; the episode reset with seed T
    /// terminates after T steps.
    #[derive(Clone)]
    struct Walk {
        x: u64,
        stop: u64,
    }

    impl Env for Walk {
        fn obs_dim(&self) -> usize {
            1
        }
        fn act_dim(&self) -> usize {
            1
        }
        fn reset(&mut self, seed: u64, obs: &mut [f64]) {
            (self.x, self.stop) = (0, seed);
            obs[0] = 0.0;
        }
        fn step(&mut self, _: &[f64], obs: &mut [f64]) -> Outcome {
            self.x += 1;
            obs[0] = self.x as f64;
            Outcome {
                terminated: self.x >= self.stop,
                ..Outcome::default()
            }
        }
    }

    #[derive(Clone)]
    struct Still;

    impl Policy for Still {
        fn act(&self, _: &[f64], action: &mut [f64]) {
            action.fill(0.0);
        }
    }

    /// A rollout that terminates is judged at its last state for every checkpoint still
    /// ahead: the one that stops in M at step 2 counts as in M when the first segment ends
    /// at step 3, and the ones that stop short of G as not in G at the path's horizon.
    #[test]
    fn a_terminated_rollout_is_judged_at_its_last_state_at_later_checkpoints() {
        // S: x = 0; M: x in {2, 3}; G: x ≥ 5.
        let inside = |v: VertexId, o: &[f64], _: &[f64]| match v {
            0 => o[0] == 0.0,
            1 => (2.0..=3.0).contains(&o[0]),
            _ => o[0] >= 5.0,
        };
        let policy = PathPolicy::default().then(Still, 3).then(Still, 3);
        let plan = EvalPlan {
            episodes: 8,
            horizon: 10,
            seed0: 1,
        };
        // Rollouts stop after 1, 2, ..., 8 steps.
        let mut env = Walk { x: 0, stop: 0 };
        let r = evaluate_path(&mut env, &policy, &[0, 1, 2], &[2], &inside, plan);
        assert_eq!(r.success_rate, 4.0 / 8.0);
        assert_eq!(r.reach, [(0, 1.0), (1, 7.0 / 8.0), (2, 4.0 / 8.0)]);
        let ends: Vec<_> = r
            .segment_ends
            .iter()
            .map(|e| (e.vertex, e.step, e.in_it))
            .collect();
        assert_eq!(ends, [(1, 3, 7.0 / 8.0), (2, 6, 4.0 / 8.0)]);
        assert_eq!(
            r.at_horizon,
            Some(AtHorizon {
                step: 6,
                in_final: 4.0 / 8.0
            })
        );
    }
}
