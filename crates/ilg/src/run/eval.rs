//! Evaluation of a path policy: any-time success of the whole task (some final landmark
//! reached at any step of a rollout, `baselines-and-results.md`), and the any-time reach rate
//! of every landmark on the path.

use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::planner::{PathPolicy, Policy};
use crate::spec::VertexId;

/// What an evaluation measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Rollouts run.
    pub episodes: usize,
    /// Steps per rollout (the path policy's horizon).
    pub horizon: usize,
    /// Fraction of rollouts that reached a final landmark at some step.
    pub success_rate: f64,
    /// Per landmark on the path: the fraction of rollouts that reached it at some step.
    pub reach: Vec<(VertexId, f64)>,
}

/// Runs `episodes` rollouts of `policy` from `env.reset(seed0 + k)` for the policy's horizon.
/// `inside(v, obs)` judges landmarks (the simulated teacher's definition, not counted as queries).
pub fn evaluate_path<E: Env, P: Policy>(
    env: &mut E,
    policy: &PathPolicy<P>,
    path: &[VertexId],
    finals: &[VertexId],
    inside: &dyn Fn(VertexId, &[f64]) -> bool,
    episodes: usize,
    seed0: u64,
) -> EvalResult {
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let (mut obs, mut act) = (vec![0.0; od], vec![0.0; ad]);
    let horizon = policy.horizon();
    let mut success = 0usize;
    let mut reached = vec![0usize; path.len()];
    for k in 0..episodes {
        env.reset(seed0.wrapping_add(k as u64), &mut obs);
        let mut hit = vec![false; path.len()];
        let mut done = false;
        let look = |obs: &[f64], hit: &mut [bool], done: &mut bool| {
            for (h, &v) in hit.iter_mut().zip(path) {
                *h |= inside(v, obs);
            }
            *done |= finals.iter().any(|&f| inside(f, obs));
        };
        look(&obs, &mut hit, &mut done);
        for t in 0..horizon {
            policy.act(t, &obs, &mut act);
            let out = env.step(&act, &mut obs);
            look(&obs, &mut hit, &mut done);
            if out.terminated {
                break;
            }
        }
        success += done as usize;
        for (r, h) in reached.iter_mut().zip(&hit) {
            *r += *h as usize;
        }
    }
    let n = episodes.max(1) as f64;
    EvalResult {
        episodes,
        horizon,
        success_rate: success as f64 / n,
        reach: path
            .iter()
            .zip(&reached)
            .map(|(&v, &r)| (v, r as f64 / n))
            .collect(),
    }
}
