//! The planner's edge learner, with RCE: one actor-critic, replay buffer and example set per
//! edge, kept across every interval dovetailed onto that edge (`planner.md` §2). Training
//! episodes start where the frozen prefix policy leaves the env; only the edge segment's
//! transitions enter the edge's buffer. The first `random_steps` steps of an edge act
//! uniformly at random; after that, `updates_per_step` RCE updates per env step.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cell::RefCell;
use std::collections::BTreeMap;

use super::actor;
use super::agent::{AcConfig, ActorCritic, Combine, Metrics};
use super::config::{QCombinator, RceConfig};
use super::gemm::Workspace;
use super::mlp::{Mlp, MlpCache};
use super::replay::Replay;
use crate::env::Env;
use crate::graph::EdgeId;
use crate::planner::{EdgeLearner, IntervalJob, LearnError, Policy};

/// A frozen edge policy: the actor's mean action tanh(μ(s)).
#[derive(Debug)]
pub struct RcePolicy {
    /// The actor network.
    pub actor: Mlp,
    scratch: RefCell<(MlpCache, Workspace, Vec<f32>, Vec<f32>)>,
}

impl RcePolicy {
    /// A policy acting with `actor`.
    pub fn new(actor: Mlp) -> Self {
        RcePolicy {
            actor,
            scratch: RefCell::default(),
        }
    }
}

impl Clone for RcePolicy {
    fn clone(&self) -> Self {
        RcePolicy::new(self.actor.clone())
    }
}

impl Policy for RcePolicy {
    fn act_batch(&self, obs: &[f64], n: usize, actions: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        let (cache, ws, o, _) = &mut *s;
        o.clear();
        o.extend(obs.iter().map(|&x| x as f32));
        let ad = self.actor.output() / 2;
        self.actor.forward(o, n, cache, ws);
        for (row, out) in cache
            .output()
            .chunks_exact(2 * ad)
            .zip(actions.chunks_exact_mut(ad))
        {
            for (a, mu) in out.iter_mut().zip(&row[..ad]) {
                *a = mu.tanh() as f64;
            }
        }
    }

    fn act(&self, obs: &[f64], action: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        let (cache, ws, o, a) = &mut *s;
        o.clear();
        o.extend(obs.iter().map(|&x| x as f32));
        a.resize(action.len(), 0.0);
        actor::act_mean(&self.actor, o, cache, ws, a);
        for (x, &v) in action.iter_mut().zip(a.iter()) {
            *x = v as f64;
        }
    }
}

/// One edge's learner state.
#[derive(Debug, Clone)]
pub struct EdgeState {
    /// Actor, critics, targets, optimisers, RNG.
    pub ac: ActorCritic,
    /// The edge's transitions.
    pub replay: Replay,
    /// The landmark's illustrations (the success examples).
    pub examples: Vec<Vec<f32>>,
    /// Env steps this edge has taken.
    pub steps: u64,
    /// Updates performed.
    pub updates: u64,
    /// Fractional updates owed (updates_per_step may be below 1).
    pub debt: f64,
    /// Metrics of the last update.
    pub last: Metrics,
    /// Explores during the random phase.
    pub rng: ChaCha8Rng,
}

/// RCE as the planner's edge learner.
#[derive(Debug, Clone)]
pub struct RceEdgeLearner {
    /// RCE's settings.
    pub cfg: RceConfig,
    /// The run's seed; each edge's learner is seeded from it and the edge index.
    pub seed: u64,
    /// Learner state per edge trained so far.
    pub edges: BTreeMap<EdgeId, EdgeState>,
}

impl RceEdgeLearner {
    /// A learner with no edge trained yet.
    pub fn new(cfg: RceConfig, seed: u64) -> Self {
        RceEdgeLearner {
            cfg,
            seed,
            edges: BTreeMap::new(),
        }
    }

    /// Drops the transitions of `edge`, which the planner has settled (learned or abandoned:
    /// it is never trained again), keeping its networks, examples and counters; returns
    /// whether it held any. A Stack edge's full buffer is ~0.48 GB of memory and of every
    /// checkpoint.
    pub fn release_replay(&mut self, edge: EdgeId) -> bool {
        match self.edges.get_mut(&edge) {
            Some(st) if !st.replay.is_empty() => {
                let r = &st.replay;
                st.replay = Replay::new(r.obs_dim, r.act_dim, r.capacity);
                true
            }
            _ => false,
        }
    }

    fn state(&mut self, edge: EdgeId, od: usize, ad: usize) -> &mut EdgeState {
        let (cfg, seed) = (&self.cfg, self.seed);
        self.edges.entry(edge).or_insert_with(|| {
            let s = seed
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .wrapping_add(edge as u64 + 1);
            EdgeState {
                ac: ActorCritic::new(ac_config(cfg, od, ad), s),
                replay: Replay::new(od, ad, cfg.replay_capacity),
                examples: Vec::new(),
                steps: 0,
                updates: 0,
                debt: 0.0,
                last: Vec::new(),
                rng: ChaCha8Rng::seed_from_u64(s ^ 0x0e8b_10e5),
            }
        })
    }
}

/// The actor-critic settings RCE's configuration implies.
pub fn ac_config(cfg: &RceConfig, od: usize, ad: usize) -> AcConfig {
    AcConfig {
        obs_dim: od,
        act_dim: ad,
        hidden: cfg.hidden,
        actor_lr: cfg.actor_lr as f32,
        critic_lr: cfg.critic_lr as f32,
        alpha_lr: 0.0,
        init_alpha: cfg.entropy_coef.max(1e-30) as f32,
        gamma: cfg.gamma as f32,
        tau: cfg.tau as f32,
        batch: cfg.batch_size,
        precision: cfg.precision,
    }
}

/// One RCE update (`rce.md`): critic step, actor step with the updated critics, soft targets.
pub fn rce_update(st: &mut EdgeState, cfg: &RceConfig) -> Result<(), LearnError> {
    let combine = match cfg.q_combinator {
        QCombinator::Max => Combine::Max,
        QCombinator::Min => Combine::Min,
    };
    let idx = st.ac.sample_batch(&st.replay, cfg.batch_size);
    let mut m = st
        .ac
        .rce_critic(&st.replay, &idx, cfg.n_step, combine, &st.examples);
    // The actor maximises the classifier's probability, combined like the target.
    m.extend(
        st.ac
            .actor_step(&st.replay, &idx, cfg.entropy_coef as f32, combine, true),
    );
    st.ac.soft_update();
    st.updates += 1;
    if let Some((name, v)) = m.iter().find(|(_, v)| !v.is_finite()) {
        return Err(LearnError::Diverged(format!(
            "{name} = {v} at update {} (env step {} of this edge)",
            st.updates, st.steps
        )));
    }
    st.last = m;
    Ok(())
}

impl<E: Env> EdgeLearner<E> for RceEdgeLearner {
    type Policy = RcePolicy;

    fn train_interval(
        &mut self,
        edge: EdgeId,
        job: &mut IntervalJob<'_, E, RcePolicy>,
    ) -> Result<(), LearnError> {
        let (od, ad) = (job.obs_dim(), job.act_dim());
        let cfg = self.cfg.clone();
        let st = self.state(edge, od, ad);
        st.examples = job
            .illustrations()
            .iter()
            .map(|o| o.iter().map(|&x| x as f32).collect())
            .collect();
        if st.examples.is_empty() {
            return Err(LearnError::Other(
                "the teacher gave no illustrations".into(),
            ));
        }
        let mut obs = vec![0.0; od];
        let mut action = vec![0.0; ad];
        'episodes: while let Some(start) = job.start_episode() {
            obs.copy_from_slice(start);
            loop {
                if st.steps < cfg.random_steps {
                    action
                        .iter_mut()
                        .for_each(|a| *a = st.rng.random_range(-1.0..1.0));
                } else {
                    st.ac.act_sample(&obs, &mut action);
                }
                let Some((next, out)) = job.step(&action) else {
                    break 'episodes;
                };
                st.replay.push(&obs, &action, 0.0, next, out.terminated);
                obs.copy_from_slice(next);
                st.steps += 1;
                if st.steps > cfg.random_steps {
                    st.debt += cfg.updates_per_step;
                    while st.debt >= 1.0 {
                        st.debt -= 1.0;
                        rce_update(st, &cfg)?;
                    }
                }
                if out.terminated || out.truncated {
                    break;
                }
            }
            st.replay.end_episode();
        }
        st.replay.end_episode();
        Ok(())
    }

    fn policy(&self, edge: EdgeId) -> RcePolicy {
        let st = self
            .edges
            .get(&edge)
            .expect("invariant: the planner asks for a policy only after training the edge");
        RcePolicy::new(st.ac.actor.clone())
    }
}
