//! Behaviour cloning with an MLP (the paper's "BC (MLP)" baseline, App. D): (observation, clean
//! action) pairs pooled from the scripted noisy demonstrator along the ILG's room sequence, an
//! MLP of 2 × 512 ReLU units regressing the action under a Huber loss with Adam (lr 1e-4), and
//! early stopping on the loss over held-out validation demonstrations.
//!
//! Choices where the paper is silent (`docs/baselines.md`): the validation demonstrations come
//! on top of the training ones (Table 4 trains on a single demonstration); each demonstration
//! is recorded up to the step it first reaches the final landmark; observations are
//! standardised with the training pairs' mean and standard deviation; minibatches of 256 pairs
//! are drawn with replacement; the validation loss is measured every 500 steps and training
//! stops after 10 measurements without a new minimum, keeping the best network.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

use super::BaselineError;
use crate::env::maze::Demo;
use crate::learn::adam::Adam;
use crate::learn::bf16::Precision;
use crate::learn::denormal::FlushDenormals;
use crate::learn::gemm::Workspace;
use crate::learn::mlp::{Mlp, MlpCache};
use crate::planner::Policy;
use crate::run::maze_task::MazeTask;
use crate::spec::overrides::{self, OverrideError};

/// Settings of behaviour cloning; the defaults are the paper's where it gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcConfig {
    /// Training demonstrations.
    pub demos: usize,
    /// Held-out validation demonstrations (5 for mazes in the paper).
    pub val_demos: usize,
    /// Units per hidden layer.
    pub hidden: usize,
    /// Hidden layers.
    pub layers: usize,
    /// Adam's learning rate.
    pub lr: f32,
    /// Pairs per gradient step.
    pub batch_size: usize,
    /// The Huber loss's δ (optax's default, 1).
    pub huber_delta: f32,
    /// Gradient steps between validation measurements.
    pub eval_every: usize,
    /// Measurements without a new validation minimum after which training stops.
    pub patience: usize,
    /// Gradient steps at most.
    pub max_steps: usize,
    /// Arithmetic of the network's matrix products: "f32" or "bf16" (as `learner.precision`).
    pub precision: Precision,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            demos: 100,
            val_demos: 5,
            hidden: 512,
            layers: 2,
            lr: 1e-4,
            batch_size: 256,
            huber_delta: 1.0,
            eval_every: 500,
            patience: 10,
            max_steps: 100_000,
            precision: Precision::F32,
        }
    }
}

impl BcConfig {
    /// Applies `bc.key=value`, e.g. `bc.hidden=256` (`spec::overrides`).
    pub fn apply_override(&mut self, text: &str) -> Result<(), OverrideError> {
        overrides::apply(self, "bc", text)
    }

    /// Checks the settings, naming the first bad one.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let positive = [
            ("demos", self.demos),
            ("val_demos", self.val_demos),
            ("hidden", self.hidden),
            ("layers", self.layers),
            ("batch_size", self.batch_size),
            ("eval_every", self.eval_every),
            ("patience", self.patience),
            ("max_steps", self.max_steps),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(BaselineError::Setting {
                section: "bc",
                key: name,
                requirement: "at least 1".into(),
            });
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(BaselineError::Setting {
                section: "bc",
                key: "lr",
                requirement: format!("a positive number, not {}", self.lr),
            });
        }
        if !(self.huber_delta.is_finite() && self.huber_delta > 0.0) {
            return Err(BaselineError::Setting {
                section: "bc",
                key: "huber_delta",
                requirement: format!("a positive number, not {}", self.huber_delta),
            });
        }
        Ok(())
    }
}

/// Observation/action pairs, row after row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Pairs {
    /// Observations (n × obs_dim).
    pub obs: Vec<f32>,
    /// Action labels (n × act_dim).
    pub act: Vec<f32>,
}

impl Pairs {
    /// Number of pairs.
    pub fn len(&self, act_dim: usize) -> usize {
        self.act.len() / act_dim
    }

    /// Appends a demonstration's pairs up to the step it reached the final landmark (all of
    /// them if it never did).
    pub fn push_demo(&mut self, d: &Demo) {
        let end = d.reached.unwrap_or(d.actions.len()).min(d.actions.len());
        for t in 0..end {
            self.obs.extend(d.obs[t].iter().map(|&x| x as f32));
            self.act.extend(d.actions[t].iter().map(|&x| x as f32));
        }
    }
}

/// The demonstrations of a BC run, pooled into pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoSet {
    /// Training pairs.
    pub train: Pairs,
    /// Validation pairs.
    pub val: Pairs,
    /// Demonstrations drawn that never reached the final landmark and were replaced.
    pub failed: usize,
}

/// Demonstrations one by one (Diffusion Policy learns from their sequences).
#[derive(Debug, Clone, PartialEq)]
pub struct Episodes {
    /// Training demonstrations, each its pairs in order.
    pub train: Vec<Pairs>,
    /// Validation demonstrations.
    pub val: Vec<Pairs>,
    /// Demonstrations drawn that never reached the final landmark and were replaced.
    pub failed: usize,
}

impl Episodes {
    /// All pairs of the training and of the validation demonstrations, pooled.
    pub fn pooled(self) -> DemoSet {
        let pool = |eps: Vec<Pairs>| {
            let mut all = Pairs::default();
            for p in eps {
                all.obs.extend(p.obs);
                all.act.extend(p.act);
            }
            all
        };
        DemoSet {
            train: pool(self.train),
            val: pool(self.val),
            failed: self.failed,
        }
    }
}

/// Demonstration `k` of a run with seed `seed` starts from this env seed (far from the
/// evaluation seeds, which start at 2^40).
fn demo_seed(seed: u64, k: u64) -> u64 {
    (seed << 24) | k
}

/// `demos` training and `val_demos` validation demonstrations of the demonstrator along the
/// task's route, each of at most the task's whole-task horizon; demonstrations that miss the
/// final landmark are replaced by further ones (up to 10× the number asked).
pub fn maze_demos(
    mt: &MazeTask,
    demos: usize,
    val_demos: usize,
    seed: u64,
) -> Result<Episodes, BaselineError> {
    let demo = mt.demonstrator();
    let mut env = mt.env.clone();
    collect_demos(demos, val_demos, |k| {
        let d = demo.run(&mut env, demo_seed(seed, k), mt.horizon);
        d.reached.map(|_| {
            let mut pairs = Pairs::default();
            pairs.push_demo(&d);
            pairs
        })
    })
}

/// Demonstrations 0, 1, … from `attempt(k)` (the pairs of demonstration k, or None if it
/// missed the final landmark) until `demos` training and then `val_demos` validation ones have
/// succeeded, giving up after 10× the number asked.
fn collect_demos(
    demos: usize,
    val_demos: usize,
    mut attempt: impl FnMut(u64) -> Option<Pairs>,
) -> Result<Episodes, BaselineError> {
    let want = demos + val_demos;
    let (mut train, mut val, mut failed, mut k) = (Vec::new(), Vec::new(), 0, 0u64);
    while train.len() + val.len() < want {
        if k as usize >= want.saturating_mul(10) {
            return Err(BaselineError::Demonstrations {
                reached: train.len() + val.len(),
                attempts: k,
            });
        }
        let got = attempt(k);
        k += 1;
        match got {
            None => failed += 1,
            Some(pairs) if train.len() < demos => train.push(pairs),
            Some(pairs) => val.push(pairs),
        }
    }
    Ok(Episodes { train, val, failed })
}

/// Stack demonstrations (`--features stack`): `cfg.demos` training and `cfg.val_demos`
/// validation demonstrations of the scripted pick-and-place toward the task's final landmark
/// (the cube the route grasps on top; A if none), each the paper's 200 steps long (done by
/// ~150), pairs of the observation and the clean action (the executed one carries the ±0.1
/// noise); demonstrations that never stack are replaced (up to 10× the number asked).
#[cfg(feature = "stack")]
pub fn stack_demos(
    world: &crate::run::world::World,
    demos: usize,
    val_demos: usize,
    seed: u64,
) -> Result<Episodes, BaselineError> {
    use crate::teacher::region::Region;
    use crate::teacher::stack::{DEMO_STEPS, Goal, demonstrate};
    let crate::env::any::AnyEnv::Stack(env) = &world.env else {
        unreachable!("invariant: called for Stack worlds")
    };
    let mut env = (**env).clone();
    let last = *world.route.last().expect("invariant: a route has a final");
    let grasped = world.route.iter().find_map(|&v| match world.regions[v] {
        Some(Region::Grasp { cube, .. }) => Some(cube),
        _ => None,
    });
    let top = match world.regions[last] {
        Some(Region::Stacked { top: Some(c) }) => c,
        _ => grasped.unwrap_or(0),
    };
    let goal = Goal::Stack(top);
    collect_demos(demos, val_demos, |k| {
        let mut pairs = Pairs::default();
        let reached = demonstrate(&mut env, goal, demo_seed(seed, k), DEMO_STEPS, |o, _, a| {
            if let Some(a) = a {
                pairs.obs.extend(o.iter().map(|&x| x as f32));
                pairs.act.extend(a.iter().map(|&x| x as f32));
            }
        });
        reached.map(|_| pairs)
    })
}

/// A cloned policy: the network's output on the standardised observation, clipped to [−1, 1].
#[derive(Debug)]
pub struct BcPolicy {
    /// The network (standardised observation → action).
    pub net: Mlp,
    /// Per observation component: the training mean.
    pub mean: Vec<f32>,
    /// Per observation component: the training standard deviation (floored at 1e-6).
    pub std: Vec<f32>,
    scratch: RefCell<(MlpCache, Workspace, Vec<f32>)>,
}

impl Clone for BcPolicy {
    fn clone(&self) -> Self {
        BcPolicy::new(self.net.clone(), self.mean.clone(), self.std.clone())
    }
}

impl BcPolicy {
    /// A policy acting with `net` on observations standardised by `mean` and `std`.
    pub fn new(net: Mlp, mean: Vec<f32>, std: Vec<f32>) -> Self {
        BcPolicy {
            net,
            mean,
            std,
            scratch: RefCell::default(),
        }
    }
}

impl Policy for BcPolicy {
    fn act(&self, obs: &[f64], action: &mut [f64]) {
        self.act_batch(obs, 1, action);
    }

    fn act_batch(&self, obs: &[f64], n: usize, actions: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        let (cache, ws, x) = &mut *s;
        x.clear();
        let od = self.mean.len();
        for row in obs.chunks_exact(od).take(n) {
            x.extend(
                row.iter()
                    .zip(self.mean.iter().zip(&self.std))
                    .map(|(&o, (m, s))| (o as f32 - m) / s),
            );
        }
        self.net.forward(x, n, cache, ws);
        for (a, &y) in actions.iter_mut().zip(cache.output()) {
            *a = y.clamp(-1.0, 1.0) as f64;
        }
    }
}

/// Standardises `obs` (n × od) in place with `mean` and `std`.
fn standardise(obs: &mut [f32], mean: &[f32], std: &[f32]) {
    for row in obs.chunks_exact_mut(mean.len()) {
        for ((x, m), s) in row.iter_mut().zip(mean).zip(std) {
            *x = (*x - m) / s;
        }
    }
}

/// Per-component mean and standard deviation (floored at 1e-6) of `obs` (n × od).
fn moments(obs: &[f32], od: usize) -> (Vec<f32>, Vec<f32>) {
    let n = (obs.len() / od).max(1) as f64;
    let mut mean = vec![0.0f64; od];
    for row in obs.chunks_exact(od) {
        for (m, &x) in mean.iter_mut().zip(row) {
            *m += x as f64 / n;
        }
    }
    let mut var = vec![0.0f64; od];
    for row in obs.chunks_exact(od) {
        for ((v, &x), m) in var.iter_mut().zip(row).zip(&mean) {
            *v += (x as f64 - m).powi(2) / n;
        }
    }
    (
        mean.iter().map(|&m| m as f32).collect(),
        var.iter().map(|&v| (v.sqrt() as f32).max(1e-6)).collect(),
    )
}

/// The Huber loss of `pred` against `target`, summed, and (if `grad` is given) its gradient
/// scaled by `scale`.
fn huber(pred: &[f32], target: &[f32], delta: f32, scale: f32, grad: Option<&mut [f32]>) -> f64 {
    let mut sum = 0.0f64;
    let loss = |e: f32| {
        if e.abs() <= delta {
            0.5 * e * e
        } else {
            delta * (e.abs() - 0.5 * delta)
        }
    };
    match grad {
        Some(g) => {
            for ((g, &p), &y) in g.iter_mut().zip(pred).zip(target) {
                let e = p - y;
                sum += loss(e) as f64;
                *g = e.clamp(-delta, delta) * scale;
            }
        }
        None => {
            for (&p, &y) in pred.iter().zip(target) {
                sum += loss(p - y) as f64;
            }
        }
    }
    sum
}

/// A BC learner: the network, Adam and the standardised data.
pub struct BcLearner {
    cfg: BcConfig,
    net: Mlp,
    adam: Adam,
    rng: ChaCha8Rng,
    train: Pairs,
    val: Pairs,
    mean: Vec<f32>,
    std: Vec<f32>,
    od: usize,
    ad: usize,
    steps: usize,
    ws: Workspace,
    cache: MlpCache,
    grads: Vec<f32>,
    xb: Vec<f32>,
    yb: Vec<f32>,
    dy: Vec<f32>,
}

impl BcLearner {
    /// A learner on `data` with observation width `od` and action width `ad`, its weights and
    /// minibatches drawn from `seed`.
    pub fn new(cfg: BcConfig, data: DemoSet, od: usize, ad: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xbc00_0000_0000_0bc0);
        let mut sizes = vec![od];
        sizes.extend(std::iter::repeat_n(cfg.hidden, cfg.layers));
        sizes.push(ad);
        let net = Mlp::new(&sizes, &mut rng);
        let (mean, std) = moments(&data.train.obs, od);
        let (mut train, mut val) = (data.train, data.val);
        standardise(&mut train.obs, &mean, &std);
        standardise(&mut val.obs, &mean, &std);
        let adam = Adam::new(net.params.len(), cfg.lr);
        let grads = vec![0.0; net.params.len()];
        let ws = Workspace::new(cfg.precision);
        BcLearner {
            cfg,
            net,
            adam,
            rng,
            train,
            val,
            mean,
            std,
            od,
            ad,
            steps: 0,
            ws,
            cache: MlpCache::default(),
            grads,
            xb: Vec::new(),
            yb: Vec::new(),
            dy: Vec::new(),
        }
    }

    /// Gradient steps taken.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Training pairs.
    pub fn train_pairs(&self) -> usize {
        self.train.len(self.ad)
    }

    /// Validation pairs.
    pub fn val_pairs(&self) -> usize {
        self.val.len(self.ad)
    }

    /// `k` gradient steps; returns their mean minibatch loss (Huber, per action component).
    pub fn train_steps(&mut self, k: usize) -> Result<f64, BaselineError> {
        let _ftz = FlushDenormals::new();
        let (od, ad, b) = (self.od, self.ad, self.cfg.batch_size);
        let n = self.train_pairs();
        if n == 0 {
            return Err(BaselineError::NoPairs);
        }
        let mut total = 0.0;
        for _ in 0..k {
            self.xb.clear();
            self.yb.clear();
            for _ in 0..b {
                let i = self.rng.random_range(0..n);
                self.xb
                    .extend_from_slice(&self.train.obs[i * od..(i + 1) * od]);
                self.yb
                    .extend_from_slice(&self.train.act[i * ad..(i + 1) * ad]);
            }
            self.net.forward(&self.xb, b, &mut self.cache, &mut self.ws);
            self.dy.resize(b * ad, 0.0);
            let scale = 1.0 / (b * ad) as f32;
            let loss = huber(
                self.cache.output(),
                &self.yb,
                self.cfg.huber_delta,
                scale,
                Some(&mut self.dy),
            ) * scale as f64;
            if !loss.is_finite() {
                return Err(BaselineError::Diverged {
                    what: "BC",
                    loss,
                    step: self.steps as u64 + 1,
                });
            }
            self.net.backward(
                &mut self.cache,
                &self.dy,
                Some(&mut self.grads),
                None,
                &mut self.ws,
            );
            self.adam.step(&mut self.net.params, &self.grads);
            self.steps += 1;
            total += loss;
        }
        Ok(total / k.max(1) as f64)
    }

    /// The mean Huber loss (per action component) over the validation pairs.
    pub fn val_loss(&mut self) -> f64 {
        let (od, ad) = (self.od, self.ad);
        let n = self.val_pairs();
        let mut sum = 0.0;
        for start in (0..n).step_by(4096) {
            let m = 4096.min(n - start);
            self.net.forward(
                &self.val.obs[start * od..(start + m) * od],
                m,
                &mut self.cache,
                &mut self.ws,
            );
            sum += huber(
                self.cache.output(),
                &self.val.act[start * ad..(start + m) * ad],
                self.cfg.huber_delta,
                1.0,
                None,
            );
        }
        sum / (n * ad).max(1) as f64
    }

    /// The current network as a policy.
    pub fn policy(&self) -> BcPolicy {
        BcPolicy::new(self.net.clone(), self.mean.clone(), self.std.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huber_is_quadratic_inside_delta_and_linear_outside() {
        let mut g = [0.0; 3];
        let l = huber(&[0.5, 3.0, -2.0], &[0.0, 0.0, 0.0], 1.0, 1.0, Some(&mut g));
        assert!((l - (0.125 + 2.5 + 1.5)).abs() < 1e-9, "{l}");
        assert_eq!(g, [0.5, 1.0, -1.0]);
    }

    #[test]
    fn moments_standardise_to_zero_mean_unit_variance() {
        let obs = [1.0, 10.0, 3.0, 10.0, 5.0, 10.0];
        let (m, s) = moments(&obs, 2);
        assert!((m[0] - 3.0).abs() < 1e-6 && (m[1] - 10.0).abs() < 1e-6);
        assert!((s[0] - (8.0f32 / 3.0).sqrt()).abs() < 1e-5);
        assert_eq!(
            s[1], 1e-6,
            "a constant component keeps a floor, not a 0 divisor"
        );
    }
}
