//! DDPG (Lillicrap et al. 2016): a deterministic actor a = tanh(μ(s)), a critic Q(s, a), both
//! with Polyak-averaged targets. The critic regresses y = r + γ(1 − d)·Q'(s', μ'(s')); the actor
//! ascends Q(s, μ(s)) through the critic's input gradient. HRM's option learner.

use rand_chacha::ChaCha8Rng;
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
}
