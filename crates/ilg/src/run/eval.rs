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
    let mut success = 0usize;
    let mut reached = vec![0usize; path.len()];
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
    let mut held_count = 0usize;
    let mut in_at_end = vec![0usize; e];
    // What a rollout leaves behind: whether it reached a final, each path landmark, whether it
    // was in a final at the path's horizon, and in each segment's landmark at its end.
    let mut tally = |done: bool, hit: &[bool], held: bool, at_end: &[bool]| {
        success += done as usize;
        held_count += held as usize;
        for (r, &h) in reached.iter_mut().zip(hit) {
            *r += h as usize;
        }
        for (c, &a) in in_at_end.iter_mut().zip(at_end) {
            *c += a as usize;
        }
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
        let mut hit = vec![false; n * p];
        // In each path landmark at the last state looked at, and in segment i's landmark at its
        // end.
        let mut now_at = vec![false; n * p];
        let mut at_end = vec![false; n * e];
        let mut done = vec![false; n];
        let mut stopped = vec![false; n];
        // In a final at the last state looked at (a terminated rollout's: its last), and that
        // value frozen at the path's horizon.
        let mut now_in = vec![false; n];
        let mut held = vec![false; n];
        let look = |obs: &[f64],
                    truth: &[f64],
                    stopped: &[bool],
                    hit: &mut [bool],
                    now_at: &mut [bool],
                    done: &mut [bool],
                    now_in: &mut [bool]| {
            for (k, o) in obs.chunks_exact(od).enumerate() {
                if stopped[k] {
                    continue;
                }
                let s = &truth[k * td..(k + 1) * td];
                let row = k * p..(k + 1) * p;
                for ((h, a), &v) in hit[row.clone()].iter_mut().zip(&mut now_at[row]).zip(path) {
                    *a = inside(v, o, s);
                    *h |= *a;
                }
                now_in[k] = finals.iter().any(|&f| inside(f, o, s));
                done[k] |= now_in[k];
            }
        };
        // After `steps` steps: freeze what the path's horizon and the segment ends ask.
        let mark = |steps: usize,
                    m: usize,
                    now_in: &[bool],
                    now_at: &[bool],
                    held: &mut [bool],
                    at_end: &mut [bool]| {
            if ph == Some(steps) {
                held.copy_from_slice(now_in);
            }
            for (i, &(v, _)) in ends.iter().enumerate().filter(|(_, (_, s))| *s == steps) {
                for k in 0..m {
                    at_end[k * e + i] = now_at[k * p + v];
                }
            }
        };
        envs.truth(&mut truth);
        look(
            &obs,
            &truth,
            &stopped,
            &mut hit,
            &mut now_at,
            &mut done,
            &mut now_in,
        );
        mark(0, n, &now_in, &now_at, &mut held, &mut at_end);
        // Nothing can change any more for a rollout that has terminated, or that has reached a
        // final and every landmark of the path and has been looked at at the path's horizon:
        // it leaves the batch (its tally is final), and the others go on without it; the
        // result is exactly that of running it to the end (for a policy whose actions for one
        // row do not depend on the other rows).
        let mut m = n;
        for t in 0..horizon {
            // States after 0..=t steps have been looked at.
            let past_ph = ph.is_none_or(|h| t >= h);
            let keep: Vec<bool> = (0..m)
                .map(|k| {
                    !(stopped[k]
                        || (past_ph && done[k] && hit[k * p..(k + 1) * p].iter().all(|&h| h)))
                })
                .collect();
            if keep.contains(&false) {
                for k in (0..m).filter(|&k| !keep[k]) {
                    let at_ph = ph.is_some() && if past_ph { held[k] } else { now_in[k] };
                    // A terminated rollout judged at its last state for the ends still ahead.
                    let row_end: Vec<bool> = ends
                        .iter()
                        .enumerate()
                        .map(|(i, &(v, s))| {
                            if t >= s {
                                at_end[k * e + i]
                            } else {
                                now_at[k * p + v]
                            }
                        })
                        .collect();
                    tally(done[k], &hit[k * p..(k + 1) * p], at_ph, &row_end);
                }
                m = keep.iter().filter(|&&k| k).count();
                if m == 0 {
                    break;
                }
                envs.retain(&keep);
                policy.retain(&keep);
                retain_rows(&mut obs, &keep, od);
                retain_rows(&mut hit, &keep, p);
                retain_rows(&mut now_at, &keep, p);
                retain_rows(&mut at_end, &keep, e);
                retain_rows(&mut done, &keep, 1);
                retain_rows(&mut stopped, &keep, 1);
                retain_rows(&mut now_in, &keep, 1);
                retain_rows(&mut held, &keep, 1);
                act.truncate(m * ad);
                truth.truncate(m * td);
                out.truncate(m);
            }
            policy.act_batch(t, &obs, m, &mut act);
            envs.step(&act, &mut obs, &mut out);
            envs.truth(&mut truth);
            look(
                &obs,
                &truth,
                &stopped,
                &mut hit,
                &mut now_at,
                &mut done,
                &mut now_in,
            );
            mark(t + 1, m, &now_in, &now_at, &mut held, &mut at_end);
            for (s, o) in stopped.iter_mut().zip(&out) {
                *s |= o.terminated;
            }
        }
        for k in 0..m {
            let row_end = &at_end[k * e..(k + 1) * e];
            tally(
                done[k],
                &hit[k * p..(k + 1) * p],
                ph.is_some() && held[k],
                row_end,
            );
        }
        start += n;
    }
    let mut result = EvalResult::of_counts(episodes, horizon, success, path, &reached);
    let n = episodes.max(1) as f64;
    result.at_horizon = ph.map(|step| AtHorizon {
        step,
        in_final: held_count as f64 / n,
    });
    result.segment_ends = ends
        .iter()
        .zip(&in_at_end)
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
