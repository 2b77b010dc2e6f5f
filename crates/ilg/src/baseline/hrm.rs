//! HRM, hierarchical RL with reward machines (Toro Icarte et al. 2022), the paper's HRM
//! baseline (App. D), set up as the authors ran it (their fork `cwatson1998/reward_machines`:
//! `rl_agents/dhrm`, `dhrm/defaults.py`'s `ilg_environment`): the ILG as a reward machine, one
//! RM state per vertex and one transition per edge (taken when the agent enters the edge's
//! target landmark); one option per RM transition, all learned by ONE DDPG learner whose input
//! is [observation, one-hot option] (baselines' `OptionDDPG`), on the RM's dense reward
//! exp(−‖position − target landmark centre‖) plus a bonus on entering the target; adaptive
//! parameter-space noise; 50 updates every 100 env steps; a DQN meta-controller over the
//! options of the current RM state, rewarded with the discounted RM reward over each option
//! and a final reward on reaching a final RM state. Every option learns from every transition
//! (HRM's counterfactual experience): the shared replay holds (s, a, s') and each option
//! computes its own reward and termination from s'.
//!
//! Choices where the paper and the fork are silent are in `docs/baselines.md`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::env::cubes::{EEF_POS, Truth};
use crate::graph::{EdgeId, Ilg, VertexId};
use crate::learn::adam::Adam;
use crate::learn::bf16::Precision;
use crate::learn::ddpg::{Batch, Ddpg, DdpgConfig};
use crate::learn::denormal::FlushDenormals;
use crate::learn::gemm::Workspace;
use crate::learn::mlp::{Mlp, MlpCache};
use crate::learn::replay::Replay;
use crate::teacher::region::Region;

/// HRM's settings; the defaults are the paper's where it gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HrmConfig {
    /// Option networks: units per hidden layer (2 layers).
    pub hidden: usize,
    /// Option actor learning rate.
    pub actor_lr: f32,
    /// Option critic learning rate.
    pub critic_lr: f32,
    /// Option minibatch.
    pub batch_size: usize,
    /// Target averaging rate (options and meta-controller).
    pub tau: f32,
    /// Discount (options and meta-controller).
    pub gamma: f32,
    /// Meta-controller: units per hidden layer (2 layers).
    pub meta_hidden: usize,
    /// Meta-controller learning rate.
    pub meta_lr: f32,
    /// Meta-controller minibatch.
    pub meta_batch_size: usize,
    /// ε of the meta-controller's ε-greedy choice.
    pub epsilon: f32,
    /// Reward of the meta-controller on reaching a final RM state.
    pub final_reward: f32,
    /// Bonus of an option on completing its RM transition (the fork's `r_max`).
    pub option_bonus: f32,
    /// Adaptive parameter-space noise of the option learner: initial σ and desired action
    /// distance (the fork's `adaptive-param_0.2`); 0 for none.
    pub param_noise: f64,
    /// Option updates between two adaptations of σ (the fork's 50, once per training round).
    pub param_noise_adapt_every: usize,
    /// Standard deviation of extra Gaussian noise on option actions (0: none, the fork's).
    pub action_noise: f64,
    /// L2 penalty on the option critic's hidden-layer weights (the fork's `critic_l2_reg`).
    pub critic_l2: f32,
    /// Env steps between two training rounds of the option learner (`nb_rollout_steps`).
    pub train_every: u64,
    /// Option updates per training round (`nb_train_steps`); each averages the targets by tau.
    pub train_steps: usize,
    /// Meta-controller transitions before it learns (`learning_starts`).
    pub meta_learning_starts: u64,
    /// Meta-controller transitions between copies of its target network
    /// (`target_network_update_freq`).
    pub meta_target_every: u64,
    /// Meta transitions its replay holds (`buffer_size`).
    pub meta_replay_capacity: usize,
    /// Env steps of uniformly random actions before learning starts (0: none, the fork's).
    pub random_steps: u64,
    /// Transitions the shared replay holds (the fork's 1M per option: this × options).
    pub replay_capacity: usize,
    /// Env steps of training.
    pub budget_steps: u64,
    /// Env steps between evaluations.
    pub eval_every: u64,
    /// Arithmetic of the networks' matrix products: "f32" or "bf16" (as `learner.precision`).
    pub precision: Precision,
}

impl Default for HrmConfig {
    fn default() -> Self {
        HrmConfig {
            hidden: 256,
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            batch_size: 100,
            tau: 0.01,
            gamma: 0.99,
            meta_hidden: 64,
            meta_lr: 1e-3,
            meta_batch_size: 32,
            epsilon: 0.1,
            final_reward: 1000.0,
            option_bonus: 1000.0,
            param_noise: 0.2,
            param_noise_adapt_every: 50,
            action_noise: 0.0,
            critic_l2: 1e-2,
            train_every: 100,
            train_steps: 50,
            meta_learning_starts: 100,
            meta_target_every: 100,
            meta_replay_capacity: 50_000,
            random_steps: 0,
            replay_capacity: 1_000_000,
            budget_steps: 10_000_000,
            eval_every: 100_000,
            precision: Precision::F32,
        }
    }
}

impl HrmConfig {
    /// Checks the settings, naming the first bad one (sizes that allocate are bounded, rates
    /// finite and in range).
    pub fn validate(&self) -> Result<(), super::BaselineError> {
        let bad = |key: &'static str, requirement: String| super::BaselineError::Setting {
            section: "hrm",
            key,
            requirement,
        };
        let sizes = [
            ("hidden", self.hidden, 4096),
            ("meta_hidden", self.meta_hidden, 4096),
            ("batch_size", self.batch_size, 65_536),
            ("meta_batch_size", self.meta_batch_size, 65_536),
            ("replay_capacity", self.replay_capacity, 10_000_000),
            (
                "meta_replay_capacity",
                self.meta_replay_capacity,
                10_000_000,
            ),
            ("train_steps", self.train_steps, 100_000),
            (
                "param_noise_adapt_every",
                self.param_noise_adapt_every,
                100_000,
            ),
        ];
        for (key, v, most) in sizes {
            if v == 0 || v > most {
                return Err(bad(key, format!("from 1 to {most}, got {v}")));
            }
        }
        let steps = [
            ("budget_steps", self.budget_steps, 1),
            ("eval_every", self.eval_every, 1),
            ("random_steps", self.random_steps, 0),
            ("train_every", self.train_every, 1),
            ("meta_learning_starts", self.meta_learning_starts, 0),
            ("meta_target_every", self.meta_target_every, 1),
        ];
        for (key, v, least) in steps {
            if v < least || v > i64::MAX as u64 {
                return Err(bad(key, format!("from {least} to {}, got {v}", i64::MAX)));
            }
        }
        let rates = [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("meta_lr", self.meta_lr),
        ];
        for (key, v) in rates {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, format!("a positive number, got {v}")));
            }
        }
        // (key, value, lowest allowed, highest allowed, the bounds as said)
        let unit = [
            ("tau", self.tau, f32::MIN_POSITIVE, 1.0, "in (0, 1]"),
            (
                "gamma",
                self.gamma,
                f32::MIN_POSITIVE,
                1.0 - f32::EPSILON,
                "in (0, 1)",
            ),
            ("epsilon", self.epsilon, 0.0, 1.0, "in [0, 1]"),
        ];
        for (key, v, lo, hi, said) in unit {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(bad(key, format!("{said}, got {v}")));
            }
        }
        for (key, v) in [
            ("final_reward", self.final_reward),
            ("option_bonus", self.option_bonus),
        ] {
            if !v.is_finite() {
                return Err(bad(key, format!("a finite number, got {v}")));
            }
        }
        for (key, v) in [
            ("action_noise", self.action_noise),
            ("param_noise", self.param_noise),
            ("critic_l2", self.critic_l2 as f64),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("a number ≥ 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// How an RM transition's dense reward is read off a step (`docs/baselines.md`, HRM).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dense {
    /// exp(−‖(obs[0], obs[1]) − centre‖), in (0, 1]: into a maze landmark disk (the fork's
    /// `IlgVertexRewardFunction`).
    Centre([f64; 2]),
    /// robosuite Stack's reaching-and-grasping term for cube c ([`Truth::reach_reward`]): into
    /// a grasp landmark.
    Reach(usize),
    /// robosuite Stack's lifting-and-aligning term for cube c ([`Truth::lift_reward`]): into a
    /// stack landmark with c on top.
    Lift(usize),
}

/// The ILG as a reward machine: one state per vertex, one transition per edge, taken when the
/// step is in the target's landmark (the simulated teacher's regions), with a dense reward per
/// transition. A step is read once, as its labels ([`RewardMachine::label`]): a 0/1 flag per
/// vertex (in its landmark or not), then each transition's dense reward; the replay stores
/// them beside the observation, so every option's counterfactual reward comes from them.
#[derive(Debug, Clone)]
pub struct RewardMachine {
    /// Edges (u, v).
    pub edges: Vec<(VertexId, VertexId)>,
    /// Outgoing edges per vertex.
    pub out: Vec<Vec<EdgeId>>,
    /// Final vertices.
    pub finals: Vec<VertexId>,
    /// Landmark per vertex.
    pub regions: Vec<Option<Region>>,
    /// Dense reward per edge.
    pub dense: Vec<Dense>,
    /// The start state.
    pub source: VertexId,
}

impl RewardMachine {
    /// The reward machine of `ilg` with landmarks `regions`: every edge's target needs a
    /// landmark with a dense reward (a point-maze disk, a Stack grasp or stack landmark).
    pub fn new(ilg: &Ilg, regions: Vec<Option<Region>>) -> Result<Self, super::BaselineError> {
        let edges: Vec<(VertexId, VertexId)> = ilg.edges.iter().map(|e| (e.from, e.to)).collect();
        let mut out = vec![Vec::new(); ilg.len()];
        let mut dense = Vec::with_capacity(edges.len());
        for (k, &(u, v)) in edges.iter().enumerate() {
            out[u].push(k);
            dense.push(match &regions[v] {
                None => {
                    return Err(super::BaselineError::NoLandmark {
                        vertex: ilg.name(v).to_string(),
                        why: "HRM needs one per RM state",
                    });
                }
                Some(Region::Disk(d)) => Dense::Centre(d.center),
                Some(Region::Grasp { cube, .. }) => Dense::Reach(*cube),
                Some(Region::Stacked { top: Some(c) }) => Dense::Lift(*c),
                // Either order: the cube the edge's source grasped goes on top (A if none).
                Some(Region::Stacked { top: None }) => Dense::Lift(match &regions[u] {
                    Some(Region::Grasp { cube, .. }) => *cube,
                    _ => 0,
                }),
                Some(Region::Box { .. }) => {
                    return Err(super::BaselineError::NoDenseReward(ilg.name(v).to_string()));
                }
            });
        }
        Ok(RewardMachine {
            edges,
            out,
            finals: ilg.finals.clone(),
            regions,
            dense,
            source: ilg.source,
        })
    }

    /// Vertices.
    pub fn len(&self) -> usize {
        self.out.len()
    }

    /// True if there are no vertices.
    pub fn is_empty(&self) -> bool {
        self.out.is_empty()
    }

    /// Length of a step's labels: one flag per vertex, one dense reward per edge.
    pub fn label_dim(&self) -> usize {
        self.len() + self.edges.len()
    }

    /// Writes the labels of the step with observation `obs` and true state `truth` into `out`
    /// (`label_dim` values).
    pub fn label(&self, obs: &[f64], truth: &[f64], out: &mut [f64]) {
        let n = self.len();
        for (v, l) in out[..n].iter_mut().enumerate() {
            let inside = self.regions[v]
                .as_ref()
                .is_some_and(|r| r.contains(obs, truth));
            *l = f64::from(u8::from(inside));
        }
        let stack = || {
            (truth.len() == Truth::DIM).then(|| {
                let (s, _) = EEF_POS;
                (Truth::read(truth), [obs[s], obs[s + 1], obs[s + 2]])
            })
        };
        for (l, d) in out[n..].iter_mut().zip(&self.dense) {
            let r = match *d {
                Dense::Centre(c) => {
                    let (dx, dy) = (obs[0] - c[0], obs[1] - c[1]);
                    (-(dx * dx + dy * dy).sqrt()).exp()
                }
                Dense::Reach(c) => stack().map_or(0.0, |(t, eef)| t.reach_reward(c, eef)),
                Dense::Lift(c) => stack().map_or(0.0, |(t, _)| t.lift_reward(c)),
            };
            // Stored as the replay stores it.
            *l = r as f32 as f64;
        }
    }

    fn inside(&self, v: VertexId, labels: &[f32]) -> bool {
        labels[v] > 0.5
    }

    /// The RM state after a step with `labels` in state `u`: the target of the first outgoing
    /// edge whose landmark holds it, else `u`.
    pub fn next(&self, u: VertexId, labels: &[f32]) -> VertexId {
        self.out[u]
            .iter()
            .map(|&e| self.edges[e].1)
            .find(|&v| self.inside(v, labels))
            .unwrap_or(u)
    }

    /// Is `u` final?
    pub fn is_final(&self, u: VertexId) -> bool {
        self.finals.contains(&u)
    }

    /// Has a step with `labels` reached a final landmark?
    pub fn won(&self, labels: &[f32]) -> bool {
        self.finals.iter().any(|&f| self.inside(f, labels))
    }

    /// The RM's dense reward along edge `e` for a step with `labels`.
    pub fn dense_reward(&self, e: EdgeId, labels: &[f32]) -> f32 {
        labels[self.len() + e]
    }

    /// Option `e`'s reward and termination for arriving at a step with `labels`: the dense
    /// reward, plus `bonus` on entering the target landmark; it ends when the RM state would
    /// change.
    fn option_reward(&self, e: EdgeId, labels: &[f32], bonus: f32) -> (f32, bool) {
        let (u, v) = self.edges[e];
        let arrived = self.inside(v, labels);
        let left = self.next(u, labels) != u;
        let r = self.dense_reward(e, labels) + if arrived { bonus } else { 0.0 };
        (r, arrived || left)
    }
}

/// The meta-controller: Q(s, RM state, option) with a target network.
#[derive(Debug, Clone)]
pub struct Meta {
    /// Q: [obs, one-hot RM state] → one value per edge.
    pub net: Mlp,
    /// Target network.
    pub target: Mlp,
    /// Optimiser.
    pub opt: Adam,
    ws: Workspace,
    cache: MlpCache,
}

/// An HRM agent: options, meta-controller, shared replay, meta replay, RNG.
pub struct HrmAgent {
    /// Settings.
    pub cfg: HrmConfig,
    /// The reward machine.
    pub rm: RewardMachine,
    /// The option learner: one DDPG on [observation, one-hot option] for every RM transition.
    pub options: Ddpg,
    /// The meta-controller.
    pub meta: Meta,
    /// (s, a, s') of every env step, each observation followed by its step's labels
    /// ([`RewardMachine::label`]).
    pub replay: Replay,
    /// Meta transitions: obs = [s, one-hot u], act = [option, duration k], reward = the
    /// discounted return over the option, next_obs = [s', one-hot u'], terminal = final or
    /// stuck.
    pub meta_replay: Replay,
    /// Exploration, minibatches, resets.
    pub rng: ChaCha8Rng,
    /// Env steps so far.
    pub steps: u64,
    /// Meta-controller transitions so far.
    pub meta_steps: u64,
    od: usize,
    ad: usize,
    batch: Batch,
}

fn one_hot(obs: &[f32], u: usize, n: usize, out: &mut Vec<f32>) {
    out.extend_from_slice(obs);
    out.extend((0..n).map(|k| if k == u { 1.0 } else { 0.0 }));
}

impl HrmAgent {
    /// A fresh agent for `rm` in an env with observation width `od` and action width `ad`.
    pub fn new(cfg: HrmConfig, rm: RewardMachine, od: usize, ad: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4a3d_0000_0000_0001);
        let dcfg = DdpgConfig {
            obs_dim: od + rm.edges.len(),
            act_dim: ad,
            hidden: cfg.hidden,
            actor_lr: cfg.actor_lr,
            critic_lr: cfg.critic_lr,
            gamma: cfg.gamma,
            tau: cfg.tau,
            precision: cfg.precision,
            critic_l2: cfg.critic_l2,
        };
        let options = Ddpg::new(dcfg, &mut rng).with_param_noise(cfg.param_noise);
        let n = rm.len();
        let net = Mlp::new(
            &[od + n, cfg.meta_hidden, cfg.meta_hidden, rm.edges.len()],
            &mut rng,
        );
        let meta = Meta {
            opt: Adam::new(net.params.len(), cfg.meta_lr),
            target: net.clone(),
            net,
            ws: Workspace::new(cfg.precision),
            cache: MlpCache::default(),
        };
        HrmAgent {
            replay: Replay::new(od + rm.label_dim(), ad, cfg.replay_capacity),
            meta_replay: Replay::new(od + n, 2, cfg.meta_replay_capacity),
            cfg,
            rm,
            options,
            meta,
            rng,
            steps: 0,
            meta_steps: 0,
            od,
            ad,
            batch: Batch::default(),
        }
    }

    /// The greedy option at (obs, u) among u's outgoing edges, or None if u has none.
    pub fn greedy_option(&mut self, obs: &[f32], u: VertexId) -> Option<EdgeId> {
        let out = &self.rm.out[u];
        if out.is_empty() {
            return None;
        }
        let mut x = Vec::with_capacity(obs.len() + self.rm.len());
        one_hot(obs, u, self.rm.len(), &mut x);
        let m = &mut self.meta;
        m.net.forward(&x, 1, &mut m.cache, &mut m.ws);
        let q = m.cache.output();
        out.iter()
            .copied()
            .max_by(|&a, &b| q[a].total_cmp(&q[b]).then(b.cmp(&a)))
    }

    fn choose_option(&mut self, obs: &[f32], u: VertexId) -> Option<EdgeId> {
        let out = &self.rm.out[u];
        if out.is_empty() {
            return None;
        }
        if self.rng.random::<f32>() < self.cfg.epsilon {
            let k = self.rng.random_range(0..out.len());
            return Some(out[k]);
        }
        self.greedy_option(obs, u)
    }

    /// Trains for one episode of at most `horizon` steps from `env.reset(seed)`, never past
    /// `budget_steps`: the option learner acts with a fresh parameter perturbation and trains
    /// `train_steps` times every `train_every` env steps; the meta-controller learns from each
    /// option's outcome.
    pub fn train_episode<E: Env>(&mut self, env: &mut E, horizon: usize) {
        let (od, ad, ne) = (self.od, self.ad, self.rm.edges.len());
        let seed = self.rng.random::<u64>();
        let mut look = Look::new(&self.rm, env);
        let mut row = look.reset(&self.rm, env, seed);
        self.options.perturb(&mut self.rng);
        let mut obs: Vec<f32> = row.iter().map(|&x| x as f32).collect();
        let mut u = self.rm.source;
        let noise = (self.cfg.action_noise > 0.0)
            .then(|| Normal::new(0.0, self.cfg.action_noise).expect("invariant: a positive σ"));
        let mut option: Option<(EdgeId, Vec<f32>, VertexId, f32, usize)> = None;
        let (mut a32, mut a64) = (vec![0.0f32; ad], vec![0.0f64; ad]);
        let mut x = Vec::with_capacity(od + ne);
        self.replay.end_episode();
        for _ in 0..horizon {
            if self.steps >= self.cfg.budget_steps {
                break;
            }
            if option.is_none() {
                let Some(e) = self.choose_option(&obs[..od], u) else {
                    break;
                };
                option = Some((e, obs[..od].to_vec(), u, 0.0, 0));
            }
            let (e, ..) = *option.as_ref().expect("invariant: set above");
            if self.steps < self.cfg.random_steps {
                for a in a64.iter_mut() {
                    *a = self.rng.random_range(-1.0..1.0);
                }
            } else {
                x.clear();
                one_hot(&obs[..od], e, ne, &mut x);
                self.options.act_explore(&x, 1, &mut a32);
                for (a, &m) in a64.iter_mut().zip(&a32) {
                    let n = noise.map_or(0.0, |d| d.sample(&mut self.rng));
                    *a = (m as f64 + n).clamp(-1.0, 1.0);
                }
            }
            let next_row = look.step(&self.rm, env, &a64);
            self.steps += 1;
            self.replay.push(&row, &a64, 0.0, &next_row, false);
            let next: Vec<f32> = next_row.iter().map(|&x| x as f32).collect();
            let labels = &next[od..];
            let u2 = self.rm.next(u, labels);
            // The meta-controller's reward: the RM's dense reward every step, and the final
            // reward on reaching a final RM state, discounted over the option.
            let mut r = self.rm.dense_reward(e, labels);
            if u2 != u && self.rm.is_final(u2) {
                r += self.cfg.final_reward;
            }
            let (_, _, _, ret, k) = option.as_mut().expect("invariant: set above");
            *ret += self.cfg.gamma.powi(*k as i32) * r;
            *k += 1;
            if u2 != u {
                let (e, s0, u0, ret, k) = option.take().expect("invariant: set above");
                let done = self.rm.is_final(u2) || self.rm.out[u2].is_empty();
                self.push_meta(&s0, u0, e, ret, k, &next[..od], u2, done);
            }
            row = next_row;
            obs = next;
            u = u2;
            let t = self.steps;
            if t > self.cfg.random_steps
                && t >= self.cfg.train_every
                && t.is_multiple_of(self.cfg.train_every)
            {
                self.train_options();
            }
            if self.rm.is_final(u) {
                break;
            }
        }
        // An option cut off by the horizon: its return so far, not terminal.
        if let Some((e, s0, u0, ret, k)) = option.take()
            && k > 0
        {
            self.push_meta(&s0, u0, e, ret, k, &obs[..od], u, false);
        }
    }

    /// Records a finished option for the meta-controller, which then learns (after
    /// `meta_learning_starts` transitions) and copies its target every `meta_target_every`.
    #[allow(clippy::too_many_arguments)]
    fn push_meta(
        &mut self,
        s0: &[f32],
        u0: VertexId,
        e: EdgeId,
        ret: f32,
        k: usize,
        s1: &[f32],
        u1: VertexId,
        done: bool,
    ) {
        let n = self.rm.len();
        let (mut x0, mut x1) = (Vec::new(), Vec::new());
        one_hot(s0, u0, n, &mut x0);
        one_hot(s1, u1, n, &mut x1);
        let x0: Vec<f64> = x0.iter().map(|&x| x as f64).collect();
        let x1: Vec<f64> = x1.iter().map(|&x| x as f64).collect();
        self.meta_replay
            .push(&x0, &[e as f64, k as f64], ret as f64, &x1, done);
        let t = self.meta_steps;
        if t > self.cfg.meta_learning_starts && self.meta_replay.len() >= self.cfg.meta_batch_size {
            self.meta_update();
        }
        if t > self.cfg.meta_learning_starts && t.is_multiple_of(self.cfg.meta_target_every) {
            self.meta.target = self.meta.net.clone();
        }
        self.meta_steps += 1;
    }

    /// A minibatch of `batch_size` × options rows for the option learner: a uniform transition
    /// and a uniform option per row, with that option's counterfactual reward and termination.
    fn option_batch(&mut self) {
        let (od, ne) = (self.od, self.rm.edges.len());
        self.batch.clear();
        for _ in 0..self.cfg.batch_size * ne {
            let i = self.replay.sample_index(&mut self.rng);
            let e = self.rng.random_range(0..ne);
            let next = self.replay.next_obs(i);
            let (r, done) = self.rm.option_reward(e, &next[od..], self.cfg.option_bonus);
            one_hot(&self.replay.obs(i)[..od], e, ne, &mut self.batch.obs);
            self.batch.act.extend_from_slice(self.replay.action(i));
            one_hot(&next[..od], e, ne, &mut self.batch.next_obs);
            self.batch.reward.push(r);
            self.batch.done.push(done as u8 as f32);
        }
        debug_assert_eq!(self.batch.obs.len(), self.batch.len() * (od + ne));
    }

    /// One training round of the option learner: `train_steps` DDPG updates (each with its
    /// target averaging), the parameter noise adapted every `param_noise_adapt_every`.
    fn train_options(&mut self) {
        let _ftz = FlushDenormals::new();
        let rows = self.cfg.batch_size * self.rm.edges.len();
        for j in 0..self.cfg.train_steps {
            if self.replay.len() >= rows && j % self.cfg.param_noise_adapt_every == 0 {
                self.option_batch();
                let obs = std::mem::take(&mut self.batch.obs);
                self.options.adapt_param_noise(&obs, rows, &mut self.rng);
                self.batch.obs = obs;
            }
            self.option_batch();
            self.options.update(&self.batch);
        }
    }

    fn meta_update(&mut self) {
        let b = self.cfg.meta_batch_size;
        let (n, ne) = (self.rm.len(), self.rm.edges.len());
        let w = self.od + n;
        let idx: Vec<usize> = (0..b)
            .map(|_| self.meta_replay.sample_index(&mut self.rng))
            .collect();
        let (mut x0, mut x1) = (Vec::with_capacity(b * w), Vec::with_capacity(b * w));
        for &i in &idx {
            x0.extend_from_slice(self.meta_replay.obs(i));
            x1.extend_from_slice(self.meta_replay.next_obs(i));
        }
        let m = &mut self.meta;
        m.target.forward(&x1, b, &mut m.cache, &mut m.ws);
        let mut y = Vec::with_capacity(b);
        for (row, &i) in idx.iter().enumerate() {
            let x = &x1[row * w..(row + 1) * w];
            let u1 = (0..n).find(|&k| x[self.od + k] > 0.5).unwrap_or(0);
            let q = &m.cache.output()[row * ne..(row + 1) * ne];
            let best = self.rm.out[u1]
                .iter()
                .map(|&e| q[e])
                .fold(f32::NEG_INFINITY, f32::max);
            let k = self.meta_replay.action(i)[1];
            let boot = if self.meta_replay.terminal(i) || !best.is_finite() {
                0.0
            } else {
                self.cfg.gamma.powf(k) * best
            };
            y.push(self.meta_replay.reward(i) + boot);
        }
        m.net.forward(&x0, b, &mut m.cache, &mut m.ws);
        let mut dq = vec![0.0f32; b * ne];
        for (row, &i) in idx.iter().enumerate() {
            let e = self.meta_replay.action(i)[0] as usize;
            let q = m.cache.output()[row * ne + e];
            dq[row * ne + e] = 2.0 * (q - y[row]) / b as f32;
        }
        let mut g = vec![0.0f32; m.net.params.len()];
        m.net
            .backward(&mut m.cache, &dq, Some(&mut g), None, &mut m.ws);
        m.opt.step(&mut m.net.params, &g);
    }

    /// Any-time whole-task success of the greedy hierarchy (ε = 0, no noise) over `episodes`
    /// rollouts of `horizon` steps from `env.reset(seed0 + k)`; a rollout succeeds when it
    /// enters a final landmark.
    pub fn evaluate<E: Env + Clone>(
        &mut self,
        env: &E,
        horizon: usize,
        episodes: usize,
        seed0: u64,
    ) -> f64 {
        let mut env = env.clone();
        let wins = (0..episodes)
            .filter(|&k| self.play(&mut env, horizon, seed0.wrapping_add(k as u64), |_, _| {}))
            .count();
        wins as f64 / episodes.max(1) as f64
    }

    /// One greedy rollout (ε = 0, no noise) of at most `horizon` steps from
    /// `env.reset(seed)`, calling `each(env, obs)` after the reset and after every step; it ends
    /// once a final landmark is entered. Whether it was.
    pub fn play<E: Env>(
        &mut self,
        env: &mut E,
        horizon: usize,
        seed: u64,
        mut each: impl FnMut(&E, &[f64]),
    ) -> bool {
        let (od, ad, ne) = (self.od, self.ad, self.rm.edges.len());
        let mut look = Look::new(&self.rm, env);
        let mut x = Vec::with_capacity(od + ne);
        let (mut a64, mut a32) = (vec![0.0; ad], vec![0.0f32; ad]);
        let f32s = |row: &[f64]| -> Vec<f32> { row.iter().map(|&x| x as f32).collect() };
        let row = look.reset(&self.rm, env, seed);
        each(env, &row[..od]);
        let mut obs = f32s(&row);
        let mut u = self.rm.source;
        let mut option = None;
        let mut won = self.rm.won(&obs[od..]);
        for _ in 0..horizon {
            if won {
                break;
            }
            if option.is_none() {
                option = self.greedy_option(&obs[..od], u);
            }
            let Some(e) = option else { break };
            x.clear();
            one_hot(&obs[..od], e, ne, &mut x);
            self.options.act(&x, 1, &mut a32);
            for (a, &m) in a64.iter_mut().zip(&a32) {
                *a = m as f64;
            }
            let row = look.step(&self.rm, env, &a64);
            each(env, &row[..od]);
            obs = f32s(&row);
            let u2 = self.rm.next(u, &obs[od..]);
            if u2 != u {
                option = None;
                u = u2;
            }
            won = self.rm.won(&obs[od..]);
        }
        won
    }
}

/// Steps an env and reads each step as the replay stores it: the observation (rounded to f32,
/// as the learner sees it), then its labels ([`RewardMachine::label`]).
struct Look {
    od: usize,
    truth: Vec<f64>,
    row: Vec<f64>,
}

impl Look {
    fn new<E: Env>(rm: &RewardMachine, env: &E) -> Self {
        let od = env.obs_dim();
        Look {
            od,
            truth: vec![0.0; env.truth_dim()],
            row: vec![0.0; od + rm.label_dim()],
        }
    }

    fn reset<E: Env>(&mut self, rm: &RewardMachine, env: &mut E, seed: u64) -> Vec<f64> {
        env.reset(seed, &mut self.row[..self.od]);
        self.read(rm, env)
    }

    fn step<E: Env>(&mut self, rm: &RewardMachine, env: &mut E, action: &[f64]) -> Vec<f64> {
        env.step(action, &mut self.row[..self.od]);
        self.read(rm, env)
    }

    fn read<E: Env>(&mut self, rm: &RewardMachine, env: &E) -> Vec<f64> {
        let (obs, labels) = self.row.split_at_mut(self.od);
        for x in obs.iter_mut() {
            *x = *x as f32 as f64;
        }
        env.truth(&mut self.truth);
        rm.label(obs, &self.truth, labels);
        self.row.clone()
    }
}

// ---------------------------------------------------------------------------------------
// Checkpoints: every network, optimiser, both replays, the RNG and the counters.

use crate::learn::checkpoint::{
    CheckpointError, Loaded, TensorFile, load_adam, load_replay, save_adam, save_replay,
};

impl HrmAgent {
    /// Adds the whole agent to `tf` under `p`.
    pub fn save(&self, tf: &mut TensorFile, p: &str) {
        let o = &self.options;
        let q = format!("{p}.options");
        tf.f32(format!("{q}.actor"), &o.actor.params);
        tf.f32(format!("{q}.critic"), &o.critic.params);
        tf.f32(format!("{q}.actor_target"), &o.actor_target.params);
        tf.f32(format!("{q}.critic_target"), &o.critic_target.params);
        save_adam(tf, &format!("{q}.actor_opt"), &o.actor_opt);
        save_adam(tf, &format!("{q}.critic_opt"), &o.critic_opt);
        if let Some(n) = &o.param_noise {
            tf.f32(format!("{q}.perturbed"), &n.perturbed.params);
            tf.meta(format!("{q}.param_std"), &n.std);
        }
        tf.f32(format!("{p}.meta"), &self.meta.net.params);
        tf.f32(format!("{p}.meta_target"), &self.meta.target.params);
        save_adam(tf, &format!("{p}.meta_opt"), &self.meta.opt);
        save_replay(tf, &format!("{p}.replay"), &self.replay);
        save_replay(tf, &format!("{p}.meta_replay"), &self.meta_replay);
        tf.meta(format!("{p}.rng"), &self.rng);
        tf.meta(format!("{p}.steps"), &self.steps);
        tf.meta(format!("{p}.meta_steps"), &self.meta_steps);
    }

    /// Restores an agent saved under `p` into a fresh agent of the same shape.
    pub fn load(&mut self, l: &Loaded, p: &str) -> Result<(), CheckpointError> {
        let read = |name: String, into: &mut Vec<f32>| -> Result<(), CheckpointError> {
            let v = l.f32(&name)?;
            if v.len() != into.len() {
                return Err(CheckpointError::Invalid {
                    path: std::path::PathBuf::from(&name),
                    what: format!("{name} has {} values, expected {}", v.len(), into.len()),
                });
            }
            *into = v;
            Ok(())
        };
        let o = &mut self.options;
        let q = format!("{p}.options");
        read(format!("{q}.actor"), &mut o.actor.params)?;
        read(format!("{q}.critic"), &mut o.critic.params)?;
        read(format!("{q}.actor_target"), &mut o.actor_target.params)?;
        read(format!("{q}.critic_target"), &mut o.critic_target.params)?;
        load_adam(l, &format!("{q}.actor_opt"), &mut o.actor_opt)?;
        load_adam(l, &format!("{q}.critic_opt"), &mut o.critic_opt)?;
        if let Some(n) = o.param_noise.as_mut() {
            read(format!("{q}.perturbed"), &mut n.perturbed.params)?;
            n.std = l.meta(&format!("{q}.param_std"))?;
        }
        read(format!("{p}.meta"), &mut self.meta.net.params)?;
        read(format!("{p}.meta_target"), &mut self.meta.target.params)?;
        load_adam(l, &format!("{p}.meta_opt"), &mut self.meta.opt)?;
        for (name, into) in [
            ("replay", &mut self.replay),
            ("meta_replay", &mut self.meta_replay),
        ] {
            let r = load_replay(l, &format!("{p}.{name}"))?;
            if (r.obs_dim, r.act_dim) != (into.obs_dim, into.act_dim) {
                // An older ilg stored the HRM replay without the labels of each step.
                return Err(l.invalid(format!(
                    "{p}.{name} holds rows of {} + {} values where this run needs {} + {} \
                     (a checkpoint of another task or ilg version): start the run again",
                    r.obs_dim, r.act_dim, into.obs_dim, into.act_dim
                )));
            }
            *into = r;
        }
        self.rng = l.meta(&format!("{p}.rng"))?;
        self.steps = l.meta(&format!("{p}.steps"))?;
        self.meta_steps = l.meta(&format!("{p}.meta_steps"))?;
        Ok(())
    }

    /// The acting parts (the option actor, the meta-controller), for keeping the best.
    pub fn snapshot(&self) -> (Mlp, Mlp) {
        (self.options.actor.clone(), self.meta.net.clone())
    }

    /// Puts acting parts taken by [`HrmAgent::snapshot`] back (for evaluating them).
    pub fn set_acting(&mut self, actor: &Mlp, meta: &Mlp) {
        self.options.actor = actor.clone();
        self.meta.net = meta.clone();
    }
}
