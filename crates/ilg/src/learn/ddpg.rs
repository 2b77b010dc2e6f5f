//! DDPG (Lillicrap et al. 2016): a deterministic actor a = tanh(μ(s)), a critic Q(s, a), both
//! with Polyak-averaged targets. The critic regresses y = r + γ(1 − d)·Q'(s', μ'(s')) (plus an
//! optional L2 penalty on its hidden layers' weights, as OpenAI baselines' `critic_l2_reg`);
//! the actor ascends Q(s, μ(s)) through the critic's input gradient. Exploration by adaptive
//! parameter-space noise (Plappert et al. 2018, [`ParamNoise`]) is available. HRM's option
//! learner.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::adam::Adam;
use super::bf16::Precision;
use super::denormal::FlushDenormals;
use super::gemm::Workspace;
use super::mlp::{Mlp, MlpCache};

/// DDPG's sizes and rates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DdpgConfig {
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Units per hidden layer (two layers, actor and critic alike).
    pub hidden: usize,
    /// Actor learning rate.
    pub actor_lr: f32,
    /// Critic learning rate.
    pub critic_lr: f32,
    /// Discount.
    pub gamma: f32,
    /// Target averaging rate.
    pub tau: f32,
    /// Arithmetic of the networks' matrix products.
    #[serde(default)]
    pub precision: Precision,
    /// L2 penalty λ on the critic's hidden-layer weights (not biases, not the output layer):
    /// the loss gains λ/2 · Σ w², the gradient λ · w (baselines' `critic_l2_reg`).
    #[serde(default)]
    pub critic_l2: f32,
}

/// Adaptive parameter-space noise (Plappert et al. 2018, as OpenAI baselines' DDPG runs it):
/// the acting actor is the actor with N(0, σ²) added to every parameter, drawn afresh at each
/// episode start; σ adapts so that the perturbed actor's actions stay about `desired` away
/// from the actor's (root mean square over a minibatch): ÷1.01 if farther, ×1.01 if not.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamNoise {
    /// The current σ.
    pub std: f64,
    /// The target action distance (baselines' desired_action_stddev).
    pub desired: f64,
    /// The perturbed actor the agent acts with.
    pub perturbed: Mlp,
}

/// One minibatch, row after row.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Observations (B × obs_dim).
    pub obs: Vec<f32>,
    /// Actions (B × act_dim).
    pub act: Vec<f32>,
    /// Rewards (B).
    pub reward: Vec<f32>,
    /// Next observations (B × obs_dim).
    pub next_obs: Vec<f32>,
    /// 1 where s' is terminal, else 0 (B).
    pub done: Vec<f32>,
}

impl Batch {
    /// Rows.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// True if empty.
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.obs.clear();
        self.act.clear();
        self.reward.clear();
        self.next_obs.clear();
        self.done.clear();
    }
}

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DdpgMetrics {
    /// Mean squared TD error of the critic before its step.
    pub critic_loss: f64,
    /// Mean Q(s, μ(s)) before the actor's step.
    pub q_pi: f64,
}

/// A DDPG learner.
#[derive(Debug, Clone)]
pub struct Ddpg {
    /// Settings.
    pub cfg: DdpgConfig,
    /// μ: obs → pre-tanh action.
    pub actor: Mlp,
    /// Q: [obs, action] → value.
    pub critic: Mlp,
    /// Target actor.
    pub actor_target: Mlp,
    /// Target critic.
    pub critic_target: Mlp,
    /// The actor's optimiser.
    pub actor_opt: Adam,
    /// The critic's optimiser.
    pub critic_opt: Adam,
    /// Exploration by parameter-space noise, if used.
    pub param_noise: Option<ParamNoise>,
    ws: Workspace,
    ca: MlpCache,
    cc: MlpCache,
    x: Vec<f32>,
    a: Vec<f32>,
    d: Vec<f32>,
    dx: Vec<f32>,
    ga: Vec<f32>,
    gc: Vec<f32>,
}

fn concat(obs: &[f32], act: &[f32], od: usize, ad: usize, out: &mut Vec<f32>) {
    out.clear();
    for (o, a) in obs.chunks_exact(od).zip(act.chunks_exact(ad)) {
        out.extend_from_slice(o);
        out.extend_from_slice(a);
    }
}

impl Ddpg {
    /// A learner with Glorot-initialised networks drawn from `rng`; targets start equal.
    pub fn new(cfg: DdpgConfig, rng: &mut ChaCha8Rng) -> Self {
        let (od, ad, h) = (cfg.obs_dim, cfg.act_dim, cfg.hidden);
        let actor = Mlp::new(&[od, h, h, ad], rng);
        let critic = Mlp::new(&[od + ad, h, h, 1], rng);
        Ddpg {
            cfg,
            actor_opt: Adam::new(actor.params.len(), cfg.actor_lr),
            critic_opt: Adam::new(critic.params.len(), cfg.critic_lr),
            ga: vec![0.0; actor.params.len()],
            gc: vec![0.0; critic.params.len()],
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            param_noise: None,
            actor,
            critic,
            ws: Workspace::new(cfg.precision),
            ca: MlpCache::default(),
            cc: MlpCache::default(),
            x: Vec::new(),
            a: Vec::new(),
            d: Vec::new(),
            dx: Vec::new(),
        }
    }

    /// tanh(μ(s)) for `n` observations into `out` (n × act_dim).
    pub fn act(&mut self, obs: &[f32], n: usize, out: &mut [f32]) {
        self.actor.forward(obs, n, &mut self.ca, &mut self.ws);
        for (o, &y) in out.iter_mut().zip(self.ca.output()) {
            *o = y.tanh();
        }
    }

    /// Acts with parameter-space noise of initial and desired action distance `std` (0: none).
    pub fn with_param_noise(mut self, std: f64) -> Self {
        self.param_noise = (std > 0.0).then(|| ParamNoise {
            std,
            desired: std,
            perturbed: self.actor.clone(),
        });
        self
    }

    /// The actor with N(0, σ²) added to every parameter.
    fn perturbed(&self, std: f64, rng: &mut ChaCha8Rng) -> Mlp {
        let normal = Normal::new(0.0, std.max(1e-12)).expect("invariant: a positive σ");
        let mut p = self.actor.clone();
        for w in &mut p.params {
            *w += normal.sample(rng) as f32;
        }
        p
    }

    /// A new episode: the acting actor is perturbed afresh (no-op without parameter noise).
    pub fn perturb(&mut self, rng: &mut ChaCha8Rng) {
        if let Some(std) = self.param_noise.as_ref().map(|p| p.std) {
            let p = self.perturbed(std, rng);
            self.param_noise
                .as_mut()
                .expect("invariant: checked above")
                .perturbed = p;
        }
    }

    /// Adapts σ on the observations `obs` (n rows): a fresh perturbation's actions are compared
    /// with the actor's. Returns the distance measured (None without parameter noise).
    pub fn adapt_param_noise(
        &mut self,
        obs: &[f32],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Option<f64> {
        let std = self.param_noise.as_ref()?.std;
        let probe = self.perturbed(std, rng);
        self.actor.forward(obs, n, &mut self.ca, &mut self.ws);
        self.a.clear();
        self.a.extend(self.ca.output().iter().map(|y| y.tanh()));
        probe.forward(obs, n, &mut self.ca, &mut self.ws);
        let sq: f64 = self
            .a
            .iter()
            .zip(self.ca.output())
            .map(|(&a, &y)| ((a - y.tanh()) as f64).powi(2))
            .sum();
        let d = (sq / self.a.len().max(1) as f64).sqrt();
        let p = self.param_noise.as_mut().expect("invariant: checked above");
        p.std = if d > p.desired {
            p.std / 1.01
        } else {
            p.std * 1.01
        };
        Some(d)
    }

    /// The exploring action for `n` observations into `out`: tanh of the perturbed actor with
    /// parameter noise, else of the actor.
    pub fn act_explore(&mut self, obs: &[f32], n: usize, out: &mut [f32]) {
        let net = match &self.param_noise {
            Some(p) => &p.perturbed,
            None => &self.actor,
        };
        net.forward(obs, n, &mut self.ca, &mut self.ws);
        for (o, &y) in out.iter_mut().zip(self.ca.output()) {
            *o = y.tanh();
        }
    }

    /// One critic step, one actor step and the target averaging, on `b`.
    pub fn update(&mut self, b: &Batch) -> DdpgMetrics {
        let _ftz = FlushDenormals::new();
        let (od, ad, n) = (self.cfg.obs_dim, self.cfg.act_dim, b.len());
        let (gamma, tau) = (self.cfg.gamma, self.cfg.tau);
        // Targets y = r + γ(1 − d)·Q'(s', tanh μ'(s')).
        self.actor_target
            .forward(&b.next_obs, n, &mut self.ca, &mut self.ws);
        self.a.clear();
        self.a.extend(self.ca.output().iter().map(|y| y.tanh()));
        concat(&b.next_obs, &self.a, od, ad, &mut self.x);
        self.critic_target
            .forward(&self.x, n, &mut self.cc, &mut self.ws);
        let y: Vec<f32> = (0..n)
            .map(|i| b.reward[i] + gamma * (1.0 - b.done[i]) * self.cc.output()[i])
            .collect();
        // Critic: mean (Q(s, a) − y)².
        concat(&b.obs, &b.act, od, ad, &mut self.x);
        self.critic.forward(&self.x, n, &mut self.cc, &mut self.ws);
        let mut loss = 0.0f64;
        self.d.clear();
        for (q, y) in self.cc.output().iter().zip(&y) {
            let e = q - y;
            loss += (e * e) as f64;
            self.d.push(2.0 * e / n as f32);
        }
        self.critic.backward(
            &mut self.cc,
            &self.d,
            Some(&mut self.gc),
            None,
            &mut self.ws,
        );
        let l2 = self.cfg.critic_l2;
        if l2 != 0.0 {
            for l in 0..self.critic.layers() - 1 {
                let (wo, bo) = self.critic.offsets(l);
                for (g, &w) in self.gc[wo..bo].iter_mut().zip(&self.critic.params[wo..bo]) {
                    *g += l2 * w;
                }
            }
        }
        self.critic_opt.step(&mut self.critic.params, &self.gc);
        // Actor: maximise Q(s, tanh μ(s)).
        self.actor.forward(&b.obs, n, &mut self.ca, &mut self.ws);
        self.a.clear();
        self.a.extend(self.ca.output().iter().map(|y| y.tanh()));
        concat(&b.obs, &self.a, od, ad, &mut self.x);
        self.critic.forward(&self.x, n, &mut self.cc, &mut self.ws);
        let q_pi = self.cc.output().iter().map(|&q| q as f64).sum::<f64>() / n.max(1) as f64;
        self.d.clear();
        self.d.resize(n, -1.0 / n as f32);
        self.dx.resize(n * (od + ad), 0.0);
        self.critic.backward(
            &mut self.cc,
            &self.d,
            None,
            Some(&mut self.dx),
            &mut self.ws,
        );
        // dL/dpre = dL/da · (1 − a²).
        let mut dpre = Vec::with_capacity(n * ad);
        for (row, a) in self.dx.chunks_exact(od + ad).zip(self.a.chunks_exact(ad)) {
            for (g, a) in row[od..].iter().zip(a) {
                dpre.push(g * (1.0 - a * a));
            }
        }
        self.actor
            .backward(&mut self.ca, &dpre, Some(&mut self.ga), None, &mut self.ws);
        self.actor_opt.step(&mut self.actor.params, &self.ga);
        self.actor_target.soft_update(&self.actor, tau);
        self.critic_target.soft_update(&self.critic, tau);
        DdpgMetrics {
            critic_loss: loss / n.max(1) as f64,
            q_pi,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// A one-step task: reward −(a − s/2)², every step terminal. The critic learns the
    /// parabola; the actor its peak a = s/2.
    #[test]
    fn ddpg_finds_the_best_action_of_a_one_step_task() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let cfg = DdpgConfig {
            obs_dim: 1,
            act_dim: 1,
            hidden: 32,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            gamma: 0.99,
            tau: 0.01,
            precision: Precision::F32,
            critic_l2: 0.0,
        };
        let mut ddpg = Ddpg::new(cfg, &mut rng);
        let mut b = Batch::default();
        for _ in 0..3000 {
            b.clear();
            for _ in 0..64 {
                let s: f32 = rng.random_range(-1.0..1.0);
                let a: f32 = rng.random_range(-1.0..1.0);
                b.obs.push(s);
                b.act.push(a);
                b.reward.push(-(a - s / 2.0).powi(2));
                b.next_obs.push(s);
                b.done.push(1.0);
            }
            ddpg.update(&b);
        }
        let obs = [-0.8f32, 0.0, 0.6];
        let mut act = [0.0f32; 3];
        ddpg.act(&obs, 3, &mut act);
        for (s, a) in obs.iter().zip(act) {
            assert!((a - s / 2.0).abs() < 0.1, "s {s}: a {a}, best {}", s / 2.0);
        }
    }

    fn small(critic_l2: f32) -> DdpgConfig {
        DdpgConfig {
            obs_dim: 3,
            act_dim: 2,
            hidden: 16,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            gamma: 0.99,
            tau: 0.01,
            precision: Precision::F32,
            critic_l2,
        }
    }

    /// Adaptive parameter noise: σ moves by 1 % per adaptation toward the σ whose perturbed
    /// actions are `desired` away from the actor's, and then stays near it.
    #[test]
    fn parameter_noise_adapts_to_the_desired_action_distance() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut ddpg = Ddpg::new(small(0.0), &mut rng).with_param_noise(0.2);
        let obs: Vec<f32> = (0..64 * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let first = ddpg.adapt_param_noise(&obs, 64, &mut rng).unwrap();
        let mut last = first;
        for _ in 0..600 {
            last = ddpg.adapt_param_noise(&obs, 64, &mut rng).unwrap();
        }
        let p = ddpg.param_noise.as_ref().unwrap();
        assert!(
            (last - 0.2).abs() < 0.08,
            "distance {first} at σ 0.2, {last} at σ {} after adapting",
            p.std
        );
        assert!((p.std - 0.2).abs() > 1e-3, "σ never moved");
        // Acting uses the perturbed actor, drawn afresh per episode; without noise, the actor.
        let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
        ddpg.perturb(&mut rng);
        ddpg.act_explore(&obs[..3], 1, &mut a);
        ddpg.act(&obs[..3], 1, &mut b);
        assert_ne!(a, b);
        let mut plain = Ddpg::new(small(0.0), &mut rng);
        assert!(plain.adapt_param_noise(&obs, 64, &mut rng).is_none());
        plain.act_explore(&obs[..3], 1, &mut a);
        plain.act(&obs[..3], 1, &mut b);
        assert_eq!(a, b);
    }

    /// The critic's L2 penalty pulls its hidden-layer weights (only those) toward 0: on a
    /// batch whose TD errors are all 0 (terminal steps rewarded with Q(s, a) itself) the hidden
    /// weights shrink, and the output layer and the biases stay where they were.
    #[test]
    fn critic_l2_shrinks_only_the_hidden_weights() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut d = Ddpg::new(small(0.5), &mut rng);
        let mut b = Batch::default();
        for _ in 0..32 {
            b.obs.extend((0..3).map(|_| rng.random_range(-1.0f32..1.0)));
            b.act.extend((0..2).map(|_| rng.random_range(-1.0f32..1.0)));
            b.next_obs.extend((0..3).map(|_| 0.0f32));
            b.done.push(1.0);
        }
        // Rewards equal to Q(s, a): the TD error, hence the critic's data gradient, is 0.
        let mut x = Vec::new();
        concat(&b.obs, &b.act, 3, 2, &mut x);
        let mut cache = MlpCache::default();
        let mut ws = Workspace::new(Precision::F32);
        d.critic.forward(&x, 32, &mut cache, &mut ws);
        b.reward = cache.output().to_vec();
        let before = d.critic.clone();
        d.update(&b);
        let (w0, b0) = before.offsets(0);
        let (w2, b2) = before.offsets(2);
        let norm =
            |m: &Mlp, r: std::ops::Range<usize>| m.params[r].iter().map(|w| w * w).sum::<f32>();
        assert!(norm(&d.critic, w0..b0) < norm(&before, w0..b0));
        assert_eq!(
            d.critic.params[b0..b0 + 16],
            before.params[b0..b0 + 16],
            "biases move"
        );
        assert_eq!(
            d.critic.params[w2..b2],
            before.params[w2..b2],
            "output layer moves"
        );
    }
}
