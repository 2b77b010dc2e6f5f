//! The actor-critic machinery shared by SAC and RCE, in the JaxRL split: a learner holds the
//! actor, twin critics with targets and their optimisers; an update is a critic step (SAC's or
//! RCE's — the only part that differs), an actor step, a temperature step (SAC only) and a soft
//! target update. Each step returns named metrics.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::actor::{self, ActorSample};
use super::adam::Adam;
use super::bf16::Precision;
use super::denormal::FlushDenormals;
use super::gemm::Workspace;
use super::mlp::{Mlp, MlpCache};
use super::replay::Replay;

/// Named scalar metrics of one update, e.g. `("critic_loss", 0.3)`.
pub type Metrics = Vec<(&'static str, f64)>;

/// How the actor's objective and SAC's target combine the twin critics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Combine {
    /// Take the smaller value.
    Min,
    /// Take the larger value.
    Max,
}

impl Combine {
    fn pick(self, a: f32, b: f32) -> (f32, usize) {
        match self {
            Combine::Min if b < a => (b, 1),
            Combine::Max if b > a => (b, 1),
            _ => (a, 0),
        }
    }
}

/// Sizes and rates of an actor-critic learner.
#[derive(Debug, Clone, PartialEq)]
pub struct AcConfig {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Hidden width (two hidden layers).
    pub hidden: usize,
    /// Actor learning rate.
    pub actor_lr: f32,
    /// Critic learning rate.
    pub critic_lr: f32,
    /// Temperature learning rate (SAC).
    pub alpha_lr: f32,
    /// Initial temperature (SAC).
    pub init_alpha: f32,
    /// Discount.
    pub gamma: f32,
    /// Soft target update rate.
    pub tau: f32,
    /// Batch size.
    pub batch: usize,
    /// Arithmetic of the networks' matrix products.
    pub precision: Precision,
}

/// Actor, twin critics, targets, optimisers, and the RNG for batches and noise.
#[derive(Debug, Clone)]
pub struct ActorCritic {
    /// Settings.
    pub cfg: AcConfig,
    /// obs → 2·act (means, pre-stds).
    pub actor: Mlp,
    /// (obs, act) → 1, twice.
    pub critic: [Mlp; 2],
    /// Polyak-averaged copies of the critics.
    pub target: [Mlp; 2],
    /// Optimiser of the actor.
    pub actor_opt: Adam,
    /// Optimisers of the critics.
    pub critic_opt: [Adam; 2],
    /// ln α (SAC's temperature).
    pub log_alpha: f32,
    /// Optimiser of ln α.
    pub alpha_opt: Adam,
    /// Draws batches and noise.
    pub rng: ChaCha8Rng,
    s: Scratch,
}

/// Buffers reused by every update, so the hot loop does not allocate. Each call site with its
/// own batch size has its own buffers: a buffer shared between batch sizes shrinks and is
/// zero-filled again as it regrows, every step (7% of a Stack run's time went to that memset).
#[derive(Debug, Clone, Default)]
struct Scratch {
    ws: Workspace,
    obs: Vec<f32>,
    next: Vec<f32>,
    x: Vec<f32>,
    noise: Vec<f32>,
    /// The critic step's actor samples (next and window-end observations, examples).
    sample: ActorSample,
    /// The actor step's samples.
    asample: ActorSample,
    /// Acting, one observation at a time.
    act: ActorSample,
    /// The critic step's critic activations.
    cache: [MlpCache; 2],
    /// The actor step's critic activations, and the rows of them one critic backs.
    acache: [MlpCache; 2],
    gcache: MlpCache,
    /// Target-network activations.
    tcache: MlpCache,
    /// The deterministic action, one observation at a time.
    mcache: MlpCache,
    grads: Vec<f32>,
    critic_grads: [Vec<f32>; 2],
    dy: Vec<f32>,
    dx: Vec<f32>,
    da: Vec<f32>,
    dlp: Vec<f32>,
    target_y: Vec<f32>,
    weight: Vec<f32>,
    label: Vec<f32>,
    q: [Vec<f32>; 2],
    gamma_k: Vec<f32>,
    which: Vec<usize>,
    dv: Vec<f32>,
    rows: Vec<usize>,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// BCE of logit z against label y, computed from the logit for stability.
fn bce_logit(z: f32, y: f32) -> f32 {
    z.max(0.0) - z * y + (-z.abs()).exp().ln_1p()
}

impl ActorCritic {
    /// A learner with weights drawn from `seed`.
    pub fn new(cfg: AcConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (od, ad, h, precision) = (cfg.obs_dim, cfg.act_dim, cfg.hidden, cfg.precision);
        let actor = Mlp::new(&[od, h, h, 2 * ad], &mut rng);
        let critic = [
            Mlp::new(&[od + ad, h, h, 1], &mut rng),
            Mlp::new(&[od + ad, h, h, 1], &mut rng),
        ];
        let target = critic.clone();
        ActorCritic {
            actor_opt: Adam::new(actor.params.len(), cfg.actor_lr),
            critic_opt: [
                Adam::new(critic[0].params.len(), cfg.critic_lr),
                Adam::new(critic[1].params.len(), cfg.critic_lr),
            ],
            log_alpha: cfg.init_alpha.ln(),
            alpha_opt: Adam::new(1, cfg.alpha_lr),
            actor,
            critic,
            target,
            rng,
            cfg,
            s: Scratch {
                ws: Workspace::new(precision),
                ..Scratch::default()
            },
        }
    }

    /// The deterministic action tanh(μ(obs)).
    pub fn act_mean(&mut self, obs: &[f64], action: &mut [f64]) {
        let s = &mut self.s;
        s.obs.clear();
        s.obs.extend(obs.iter().map(|&x| x as f32));
        let mut a = [0.0f32; 32];
        let ad = self.cfg.act_dim;
        actor::act_mean(&self.actor, &s.obs, &mut s.mcache, &mut s.ws, &mut a[..ad]);
        for (o, &v) in action.iter_mut().zip(&a[..ad]) {
            *o = v as f64;
        }
    }

    /// A stochastic action a ~ π(·|obs) (used while collecting experience).
    pub fn act_sample(&mut self, obs: &[f64], action: &mut [f64]) {
        let ad = self.cfg.act_dim;
        let s = &mut self.s;
        s.obs.clear();
        s.obs.extend(obs.iter().map(|&x| x as f32));
        s.noise.clear();
        for _ in 0..ad {
            s.noise.push(self.rng.sample(StandardNormal));
        }
        actor::sample(&self.actor, &s.obs, 1, &s.noise, &mut s.act, &mut s.ws);
        for (o, &v) in action.iter_mut().zip(&s.act.action) {
            *o = v as f64;
        }
    }

    fn fill_noise(&mut self, n: usize) {
        self.s.noise.clear();
        for _ in 0..n {
            let e: f32 = self.rng.sample(StandardNormal);
            self.s.noise.push(e);
        }
    }

    /// Concatenates rows of obs (od) and act (ad) into x.
    fn concat(x: &mut Vec<f32>, obs: &[f32], act: &[f32], od: usize, ad: usize) {
        x.clear();
        for (o, a) in obs.chunks_exact(od).zip(act.chunks_exact(ad)) {
            x.extend_from_slice(o);
            x.extend_from_slice(a);
        }
    }

    /// SAC's critic step: y = r + γ(1 − terminal)(min Q̄(s', a') − α log π(a'|s')),
    /// loss = mean (Q1 − y)² + mean (Q2 − y)².
    pub fn sac_critic(&mut self, replay: &Replay, idx: &[usize]) -> Metrics {
        let _ftz = FlushDenormals::new();
        let (od, ad, b) = (self.cfg.obs_dim, self.cfg.act_dim, idx.len());
        let alpha = self.log_alpha.exp();
        self.fill_noise(b * ad);
        let s = &mut self.s;
        s.next.clear();
        for &i in idx {
            s.next.extend_from_slice(replay.next_obs(i));
        }
        actor::sample(&self.actor, &s.next, b, &s.noise, &mut s.sample, &mut s.ws);
        Self::concat(&mut s.x, &s.next, &s.sample.action, od, ad);
        for k in 0..2 {
            self.target[k].forward(&s.x, b, &mut s.tcache, &mut s.ws);
            s.q[k].clear();
            s.q[k].extend_from_slice(s.tcache.output());
        }
        s.target_y.clear();
        for (r, &i) in idx.iter().enumerate() {
            let q = s.q[0][r].min(s.q[1][r]) - alpha * s.sample.log_prob[r];
            let not_done = if replay.terminal(i) { 0.0 } else { 1.0 };
            s.target_y
                .push(replay.reward(i) + self.cfg.gamma * not_done * q);
        }
        s.obs.clear();
        s.next.clear();
        for &i in idx {
            s.obs.extend_from_slice(replay.obs(i));
            s.next.extend_from_slice(replay.action(i));
        }
        Self::concat(&mut s.x, &s.obs, &s.next, od, ad);
        let mut loss = 0.0;
        let mut mean_q = 0.0;
        for k in 0..2 {
            let net = &self.critic[k];
            net.forward(&s.x, b, &mut s.cache[k], &mut s.ws);
            s.dy.clear();
            for (q, y) in s.cache[k].output().iter().zip(&s.target_y) {
                loss += ((q - y) * (q - y)) as f64 / b as f64;
                mean_q += *q as f64 / (2 * b) as f64;
                s.dy.push(2.0 * (q - y) / b as f32);
            }
            s.grads.resize(net.params.len(), 0.0);
            net.backward(&mut s.cache[k], &s.dy, Some(&mut s.grads), None, &mut s.ws);
            self.critic_opt[k].step(&mut self.critic[k].params, &s.grads);
        }
        vec![("critic_loss", loss), ("q", mean_q)]
    }

    /// RCE's critic step (`rce.md`): classifier critics trained with BCE on logits; replay
    /// windows labelled y = γw/(γw + 1) with weight 1 + γw, success examples labelled 1 with
    /// weight 1 − γ; c = combine over the targets of the average of the 1-step and n-step
    /// target classifier values.
    pub fn rce_critic(
        &mut self,
        replay: &Replay,
        idx: &[usize],
        n_step: usize,
        combine: Combine,
        examples: &[Vec<f32>],
    ) -> Metrics {
        let _ftz = FlushDenormals::new();
        let metrics = self.rce_critic_grads(replay, idx, n_step, combine, examples);
        for k in 0..2 {
            self.critic_opt[k].step(&mut self.critic[k].params, &self.s.critic_grads[k]);
        }
        metrics
    }

    /// RCE's critic loss and its gradients (left in the scratch space), without the step.
    pub fn rce_critic_grads(
        &mut self,
        replay: &Replay,
        idx: &[usize],
        n_step: usize,
        combine: Combine,
        examples: &[Vec<f32>],
    ) -> Metrics {
        let (od, ad, b) = (self.cfg.obs_dim, self.cfg.act_dim, idx.len());
        let gamma = self.cfg.gamma;
        // Rows: s_{t+1} (b), s_{t+k} (b), examples s* (b).
        let ex: Vec<usize> = (0..b)
            .map(|_| self.rng.random_range(0..examples.len()))
            .collect();
        self.fill_noise(3 * b * ad);
        let s = &mut self.s;
        s.next.clear();
        s.gamma_k.clear();
        for &i in idx {
            s.next.extend_from_slice(replay.next_obs(i));
        }
        for &i in idx {
            let (j, k) = replay.window_end(i, n_step);
            s.next.extend_from_slice(replay.next_obs(j));
            // A full window reaches s_{t+n−1} and is discounted by γ^n; a window cut by the
            // episode's end at s_{t+k} by γ^{k+1}.
            s.gamma_k.push(gamma.powi(k as i32 + 1));
        }
        for &e in &ex {
            s.next.extend_from_slice(&examples[e]);
        }
        actor::sample(
            &self.actor,
            &s.next,
            3 * b,
            &s.noise,
            &mut s.sample,
            &mut s.ws,
        );
        // Target classifier values on (s_{t+1}, a') and (s_{t+k}, a'').
        Self::concat(
            &mut s.x,
            &s.next[..2 * b * od],
            &s.sample.action[..2 * b * ad],
            od,
            ad,
        );
        for k in 0..2 {
            self.target[k].forward(&s.x, 2 * b, &mut s.tcache, &mut s.ws);
            s.q[k].clear();
            let z = s.tcache.output();
            for r in 0..b {
                let c1 = sigmoid(z[r]);
                let cn = sigmoid(z[b + r]);
                s.q[k].push(0.5 * (c1 + s.gamma_k[r] * cn));
            }
        }
        // Labels and weights of the 2b critic rows: replay then examples.
        s.label.clear();
        s.weight.clear();
        let mut mean_w = 0.0;
        for r in 0..b {
            let c = combine.pick(s.q[0][r], s.q[1][r]).0.min(1.0 - 1e-6);
            let w = c / (1.0 - c);
            mean_w += w as f64 / b as f64;
            s.label.push(gamma * w / (gamma * w + 1.0));
            s.weight.push(1.0 + gamma * w);
        }
        for _ in 0..b {
            s.label.push(1.0);
            s.weight.push(1.0 - gamma);
        }
        // Critic inputs: (s_t, a_t) then (s*, a*).
        s.obs.clear();
        s.dx.clear();
        for &i in idx {
            s.obs.extend_from_slice(replay.obs(i));
            s.dx.extend_from_slice(replay.action(i));
        }
        s.obs.extend_from_slice(&s.next[2 * b * od..]);
        s.dx.extend_from_slice(&s.sample.action[2 * b * ad..]);
        Self::concat(&mut s.x, &s.obs, &s.dx, od, ad);
        let scale = 0.5 / (2 * b) as f32;
        let mut loss = 0.0;
        let mut mean_c_replay = 0.0;
        let mut mean_c_example = 0.0;
        for k in 0..2 {
            let net = &self.critic[k];
            net.forward(&s.x, 2 * b, &mut s.cache[k], &mut s.ws);
            s.dy.clear();
            for (r, &z) in s.cache[k].output().iter().enumerate() {
                let (y, w) = (s.label[r], s.weight[r]);
                loss += (scale * w * bce_logit(z, y)) as f64;
                let c = sigmoid(z);
                if r < b {
                    mean_c_replay += c as f64 / (2 * b) as f64;
                } else {
                    mean_c_example += c as f64 / (2 * b) as f64;
                }
                s.dy.push(scale * w * (c - y));
            }
            let g = &mut s.critic_grads[k];
            g.resize(net.params.len(), 0.0);
            net.backward(&mut s.cache[k], &s.dy, Some(g), None, &mut s.ws);
        }
        vec![
            ("critic_loss", loss),
            ("c_replay", mean_c_replay),
            ("c_examples", mean_c_example),
            ("w", mean_w),
        ]
    }

    /// The actor step: minimise mean[α·log π(a|s) − combine(V1(s,a), V2(s,a))], where V is Q
    /// (SAC, `classifier = false`) or the classifier probability sigmoid(logit) (RCE).
    pub fn actor_step(
        &mut self,
        replay: &Replay,
        idx: &[usize],
        alpha: f32,
        combine: Combine,
        classifier: bool,
    ) -> Metrics {
        let _ftz = FlushDenormals::new();
        let metrics = self.actor_grads(replay, idx, alpha, combine, classifier);
        self.actor_opt.step(&mut self.actor.params, &self.s.grads);
        metrics
    }

    /// The actor loss and its gradient (left in the scratch space), without the step.
    pub fn actor_grads(
        &mut self,
        replay: &Replay,
        idx: &[usize],
        alpha: f32,
        combine: Combine,
        classifier: bool,
    ) -> Metrics {
        let (od, ad, b) = (self.cfg.obs_dim, self.cfg.act_dim, idx.len());
        self.fill_noise(b * ad);
        let s = &mut self.s;
        s.obs.clear();
        for &i in idx {
            s.obs.extend_from_slice(replay.obs(i));
        }
        actor::sample(&self.actor, &s.obs, b, &s.noise, &mut s.asample, &mut s.ws);
        Self::concat(&mut s.x, &s.obs, &s.asample.action, od, ad);
        for k in 0..2 {
            self.critic[k].forward(&s.x, b, &mut s.acache[k], &mut s.ws);
        }
        // Which critic each row's objective comes from, and d(objective)/d(critic output).
        let mut which = std::mem::take(&mut s.which);
        let mut dv = std::mem::take(&mut s.dv);
        which.clear();
        which.resize(b, 0);
        dv.clear();
        dv.resize(b, 0.0);
        let mut value = 0.0;
        for r in 0..b {
            let (z0, z1) = (s.acache[0].output()[r], s.acache[1].output()[r]);
            let (v0, v1) = if classifier {
                (sigmoid(z0), sigmoid(z1))
            } else {
                (z0, z1)
            };
            let (v, k) = combine.pick(v0, v1);
            which[r] = k;
            value += v as f64 / b as f64;
            dv[r] = if classifier { v * (1.0 - v) } else { 1.0 };
        }
        // dL/da through the chosen critic only: L has −V/b per row. Each critic's backward runs
        // over just the rows it was chosen for.
        s.da.clear();
        s.da.resize(b * ad, 0.0);
        for k in 0..2 {
            s.rows.clear();
            s.rows.extend((0..b).filter(|&r| which[r] == k));
            if s.rows.is_empty() {
                continue;
            }
            s.acache[k].gather(&s.rows, &mut s.gcache);
            s.dy.clear();
            s.dy.extend(s.rows.iter().map(|&r| -dv[r] / b as f32));
            s.dx.resize(s.rows.len() * (od + ad), 0.0);
            self.critic[k].backward(&mut s.gcache, &s.dy, None, Some(&mut s.dx), &mut s.ws);
            for (j, &r) in s.rows.iter().enumerate() {
                for i in 0..ad {
                    s.da[r * ad + i] = s.dx[j * (od + ad) + od + i];
                }
            }
        }
        s.which = which;
        s.dv = dv;
        s.dlp.clear();
        s.dlp.resize(b, alpha / b as f32);
        s.grads.resize(self.actor.params.len(), 0.0);
        let mean_lp = s.asample.log_prob.iter().map(|&x| x as f64).sum::<f64>() / b as f64;
        actor::backward(
            &self.actor,
            &mut s.asample,
            &s.da,
            &s.dlp,
            &mut s.grads,
            &mut s.ws,
        );
        vec![
            ("actor_loss", alpha as f64 * mean_lp - value),
            ("entropy", -mean_lp),
        ]
    }

    /// SAC's temperature step towards the target entropy, from the last actor step's log π.
    pub fn temperature_step(&mut self, target_entropy: f32) -> Metrics {
        let _ftz = FlushDenormals::new();
        let lp = &self.s.asample.log_prob;
        let mean_lp = lp.iter().sum::<f32>() / lp.len() as f32;
        let alpha = self.log_alpha.exp();
        // loss = α·(−mean log π − H̄): d/d ln α = α·(−mean log π − H̄).
        let g = [alpha * (-mean_lp - target_entropy)];
        let mut p = [self.log_alpha];
        self.alpha_opt.step(&mut p, &g);
        self.log_alpha = p[0];
        vec![("alpha", self.log_alpha.exp() as f64)]
    }

    /// The gradients of the last `rce_critic_grads` (per critic) and `actor_grads` calls.
    pub fn last_grads(&self) -> (&[Vec<f32>; 2], &[f32]) {
        (&self.s.critic_grads, &self.s.grads)
    }

    /// Polyak-averages the targets towards the critics.
    pub fn soft_update(&mut self) {
        let _ftz = FlushDenormals::new();
        for k in 0..2 {
            self.target[k].soft_update(&self.critic[k], self.cfg.tau);
        }
    }

    /// `b` uniformly drawn replay indices.
    pub fn sample_batch(&mut self, replay: &Replay, b: usize) -> Vec<usize> {
        (0..b).map(|_| replay.sample_index(&mut self.rng)).collect()
    }

    /// A fresh random u64 from the learner's stream.
    pub fn next_u64(&mut self) -> u64 {
        self.rng.next_u64()
    }
}
