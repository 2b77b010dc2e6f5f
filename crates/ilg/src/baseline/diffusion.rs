//! Behaviour cloning with Diffusion Policy (the paper's "BC (DiffP)" baseline, App. D.3, Table
//! 5; Chi et al. 2023's CNN-based policy on low-dimensional observations,
//! `DiffusionUnetLowdimPolicy` with the observation as global condition): action sequences of
//! `horizon` steps are denoised by the temporal U-Net of `learn/unet.rs`, conditioned on the
//! last `obs_horizon` observations; the policy executes `action_horizon` of them, then plans
//! again.
//!
//! Training (Chi's `train_diffusion_unet_lowdim_workspace`): windows of `horizon` steps cut from
//! every training demonstration, padded at the start by `obs_horizon − 1` and at the end by
//! `action_horizon − 1` repeated edge steps (`SequenceSampler`); observations and actions mapped
//! to [−1, 1] by their per-component minimum and maximum over the training demonstrations
//! (`LinearNormalizer`, "limits"); for each window a diffusion step k uniform in [0, K) and
//! Gaussian noise ε, loss = mean (ε̂ − ε)²; AdamW (β = (0.95, 0.999), decoupled weight decay on
//! every parameter), a cosine learning-rate schedule after a linear warm-up, an exponential
//! moving average of the weights (`EMAModel`: decay 1 − (1 + step)^−power, at most 0.9999), one
//! epoch = every window once in a shuffled order.
//!
//! Which checkpoint: the paper keeps the one with the lowest action-reconstruction loss. Here,
//! after every `val_every` epochs the EMA network samples actions for a fixed set of windows
//! from held-out validation demonstrations (fixed noise), and the mean squared error of the
//! executed steps against the demonstrated actions (normalised units) picks the kept network.
//! Choices where the paper and Chi are silent are in `docs/baselines.md`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

use super::BaselineError;
use super::bc::{Episodes, Pairs};
use crate::learn::adam::Adam;
use crate::learn::bf16::Precision;
use crate::learn::checkpoint::{Loaded, TensorFile};
use crate::learn::ddpm::Schedule;
use crate::learn::denormal::FlushDenormals;
use crate::learn::gemm::Workspace;
use crate::learn::unet::{Unet, UnetCache, UnetShape};
use crate::planner::{Policy, retain_rows};
use crate::run::RunError;
use crate::spec::overrides::{self, OverrideError};

/// How actions are sampled from the trained network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// DDPM's ancestral sampling (Chi et al.'s; every training step, `sampling_steps` =
    /// `diffusion_steps`).
    Ddpm,
    /// DDIM, deterministic (η = 0), over `sampling_steps` evenly spaced steps.
    Ddim,
}

/// Settings of Diffusion Policy; `Default` is the CPU-sized profile, [`DiffusionConfig::paper`]
/// the paper's (Table 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiffusionConfig {
    /// Training demonstrations (the paper: 1000).
    pub demos: usize,
    /// Held-out demonstrations for choosing the checkpoint.
    pub val_demos: usize,
    /// Observations the policy is conditioned on (Chi's n_obs_steps).
    pub obs_horizon: usize,
    /// Actions predicted per plan (the paper's "prediction horizon").
    pub horizon: usize,
    /// Actions executed per plan before planning again (Chi's n_action_steps).
    pub action_horizon: usize,
    /// Channels per level of the U-Net's down path.
    pub down_dims: Vec<usize>,
    /// Width of the diffusion-step embedding.
    pub step_embed: usize,
    /// Kernel taps of the U-Net's convolutions.
    pub kernel: usize,
    /// Groups of its group normalisations.
    pub groups: usize,
    /// Diffusion steps K of training.
    pub diffusion_steps: usize,
    /// Sampler at evaluation and validation: "ddpm" or "ddim".
    pub sampler: Sampler,
    /// Denoising steps per plan (≤ diffusion_steps; DDPM uses all of them in the paper).
    pub sampling_steps: usize,
    /// AdamW's peak learning rate.
    pub lr: f32,
    /// AdamW's decoupled weight decay.
    pub weight_decay: f32,
    /// Adam's first-moment decay.
    pub beta1: f32,
    /// Adam's second-moment decay.
    pub beta2: f32,
    /// Gradient steps of linear learning-rate warm-up before the cosine decay.
    pub warmup_steps: usize,
    /// Windows per gradient step.
    pub batch_size: usize,
    /// Passes over all training windows.
    pub epochs: usize,
    /// The EMA's power.
    pub ema_power: f32,
    /// Epochs between validations (the last epoch is always validated).
    pub val_every: usize,
    /// Validation windows, spread evenly over the validation demonstrations.
    pub val_windows: usize,
    /// Arithmetic of the network's matrix products: "f32" or "bf16".
    pub precision: Precision,
}

impl Default for DiffusionConfig {
    fn default() -> Self {
        DiffusionConfig {
            demos: 1000,
            val_demos: 10,
            obs_horizon: 2,
            horizon: 8,
            action_horizon: 4,
            down_dims: vec![32, 64, 128],
            step_embed: 64,
            kernel: 5,
            groups: 8,
            diffusion_steps: 100,
            sampler: Sampler::Ddim,
            sampling_steps: 10,
            lr: 3e-4,
            weight_decay: 1e-4,
            beta1: 0.95,
            beta2: 0.999,
            warmup_steps: 500,
            batch_size: 128,
            epochs: 10,
            ema_power: 0.75,
            val_every: 1,
            val_windows: 256,
            precision: Precision::F32,
        }
    }
}

/// Largest accepted sizes: beyond them a run could not fit this machine's memory or time, and
/// a typo should not start it.
const MAX_WIDTH: usize = 8192;
const MAX_HORIZON: usize = 1024;
const MAX_PARAMS: usize = 400_000_000;

impl DiffusionConfig {
    /// The paper's settings (Table 5; Chi et al. for what Table 5 leaves out): down dims 256,
    /// 512, 1024, step embedding 256, DDPM with all 100 steps, 100 epochs.
    pub fn paper() -> Self {
        DiffusionConfig {
            down_dims: vec![256, 512, 1024],
            step_embed: 256,
            sampler: Sampler::Ddpm,
            sampling_steps: 100,
            epochs: 100,
            ..DiffusionConfig::default()
        }
    }

    /// The settings of a named profile: "cpu" (the default) or "paper".
    pub fn profile(name: &str) -> Result<Self, BaselineError> {
        match name {
            "cpu" | "default" => Ok(DiffusionConfig::default()),
            "paper" => Ok(DiffusionConfig::paper()),
            _ => Err(BaselineError::Setting {
                section: "diffusion",
                key: "profile",
                requirement: format!("\"cpu\" or \"paper\", not \"{name}\""),
            }),
        }
    }

    /// Applies `diffusion.key=value`, e.g. `diffusion.epochs=50` (`spec::overrides`).
    pub fn apply_override(&mut self, text: &str) -> Result<(), OverrideError> {
        overrides::apply(self, "diffusion", text)
    }

    /// The U-Net these settings build for `od`-wide observations and `ad`-wide actions.
    pub fn shape(&self, od: usize, ad: usize) -> UnetShape {
        UnetShape {
            act_dim: ad,
            cond_dim: self.obs_horizon * od,
            step_embed: self.step_embed,
            down_dims: self.down_dims.clone(),
            kernel: self.kernel,
            groups: self.groups,
        }
    }

    /// Checks the settings, naming the first bad one.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let bad = |key: &'static str, requirement: String| BaselineError::Setting {
            section: "diffusion",
            key,
            requirement,
        };
        let ranges = [
            ("demos", self.demos, 1_000_000),
            ("val_demos", self.val_demos, 100_000),
            ("obs_horizon", self.obs_horizon, MAX_HORIZON),
            ("horizon", self.horizon, MAX_HORIZON),
            ("action_horizon", self.action_horizon, MAX_HORIZON),
            ("step_embed", self.step_embed, MAX_WIDTH),
            ("kernel", self.kernel, 63),
            ("groups", self.groups, MAX_WIDTH),
            ("diffusion_steps", self.diffusion_steps, 100_000),
            (
                "sampling_steps",
                self.sampling_steps,
                self.diffusion_steps.max(1),
            ),
            ("batch_size", self.batch_size, 65_536),
            ("epochs", self.epochs, 1_000_000),
            ("val_every", self.val_every, 1_000_000),
            ("val_windows", self.val_windows, 1_000_000),
        ];
        for (key, v, max) in ranges {
            if v == 0 || v > max {
                return Err(bad(key, format!("between 1 and {max}, not {v}")));
            }
        }
        if self.down_dims.is_empty() || self.down_dims.len() > 8 {
            return Err(bad("down_dims", "a list of 1 to 8 widths".into()));
        }
        if let Some(d) = self.down_dims.iter().find(|&&d| d > MAX_WIDTH) {
            return Err(bad(
                "down_dims",
                format!("widths of at most {MAX_WIDTH}, not {d}"),
            ));
        }
        if self.obs_horizon + self.action_horizon > self.horizon + 1 {
            return Err(bad(
                "action_horizon",
                format!(
                    "at most horizon − obs_horizon + 1 = {} (the executed actions start at the \
                     last observed step), not {}",
                    (self.horizon + 1).saturating_sub(self.obs_horizon),
                    self.action_horizon
                ),
            ));
        }
        let shape = self.shape(1, 1);
        shape.check(self.horizon).map_err(|e| bad("down_dims", e))?;
        // Weights, gradients, two Adam moments, the EMA and the best EMA: 6 copies in f32.
        let n = Unet::param_count(&shape);
        if n > MAX_PARAMS {
            return Err(bad(
                "down_dims",
                format!(
                    "a network of at most {MAX_PARAMS} parameters (6 f32 copies are kept), not \
                     {n} (down_dims {:?}, step_embed {})",
                    self.down_dims, self.step_embed
                ),
            ));
        }
        for (key, v) in [
            ("lr", self.lr),
            ("ema_power", self.ema_power),
            ("beta1", self.beta1),
            ("beta2", self.beta2),
        ] {
            if !(v.is_finite() && v > 0.0) || (key.starts_with("beta") && v >= 1.0) {
                return Err(bad(
                    key,
                    format!("a positive number (betas below 1), not {v}"),
                ));
            }
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(bad(
                "weight_decay",
                format!("a number ≥ 0, not {}", self.weight_decay),
            ));
        }
        Ok(())
    }
}

/// A per-component affine map to [−1, 1] (Chi's `LinearNormalizer` in "limits" mode): x ↦
/// x·scale + offset; a component whose range is below 1e-4 is only centred.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Per component.
    pub scale: Vec<f32>,
    /// Per component.
    pub offset: Vec<f32>,
}

impl Limits {
    /// The map of the rows (each `d` wide) of every episode's `pick`.
    fn fit<'a>(rows: impl Iterator<Item = &'a [f32]>, d: usize) -> Self {
        let (mut lo, mut hi) = (vec![f32::INFINITY; d], vec![f32::NEG_INFINITY; d]);
        for r in rows {
            for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(r) {
                *l = l.min(v);
                *h = h.max(v);
            }
        }
        let (mut scale, mut offset) = (vec![1.0; d], vec![0.0; d]);
        for j in 0..d {
            if !(lo[j].is_finite() && hi[j].is_finite()) {
                continue;
            }
            let range = hi[j] - lo[j];
            if range < 1e-4 {
                offset[j] = -(lo[j] + hi[j]) / 2.0;
            } else {
                scale[j] = 2.0 / range;
                offset[j] = -1.0 - scale[j] * lo[j];
            }
        }
        Limits { scale, offset }
    }

    fn apply(&self, x: f32, j: usize) -> f32 {
        x * self.scale[j] + self.offset[j]
    }

    fn invert(&self, y: f32, j: usize) -> f32 {
        (y - self.offset[j]) / self.scale[j]
    }
}

/// A window: demonstration index and first step (negative: padded before the start).
type Window = (u32, i64);

/// Chi's `SequenceSampler` windows of every episode.
fn windows(eps: &[Pairs], ad: usize, cfg: &DiffusionConfig) -> Vec<Window> {
    let mut out = Vec::new();
    for (e, p) in eps.iter().enumerate() {
        let len = p.len(ad) as i64;
        let lo = -(cfg.obs_horizon as i64 - 1);
        let hi = len - cfg.horizon as i64 + cfg.action_horizon as i64 - 1;
        out.extend((lo..=hi).map(|s| (e as u32, s)));
    }
    out
}

/// The normalised condition (obs_horizon × od) and action sequence (horizon × ad) of `w`.
#[allow(clippy::too_many_arguments)]
fn gather(
    eps: &[Pairs],
    w: Window,
    cfg: &DiffusionConfig,
    od: usize,
    ad: usize,
    on: &Limits,
    an: &Limits,
    cond: &mut Vec<f32>,
    act: &mut Vec<f32>,
) {
    let p = &eps[w.0 as usize];
    let len = p.len(ad) as i64;
    let at = |j: usize| (w.1 + j as i64).clamp(0, len - 1) as usize;
    for j in 0..cfg.obs_horizon {
        let i = at(j);
        cond.extend((0..od).map(|c| on.apply(p.obs[i * od + c], c)));
    }
    for j in 0..cfg.horizon {
        let i = at(j);
        act.extend((0..ad).map(|c| an.apply(p.act[i * ad + c], c)));
    }
}

/// Denoises `b` action sequences under the normalised conditions `cond`, starting from noise
/// drawn from `rng`; returns them normalised (b × horizon × ad).
#[allow(clippy::too_many_arguments)]
fn sample(
    net: &Unet,
    sched: &Schedule,
    cfg: &DiffusionConfig,
    cond: &[f32],
    b: usize,
    rng: &mut ChaCha8Rng,
    cache: &mut UnetCache,
    ws: &mut Workspace,
) -> Vec<f32> {
    let n = b * cfg.horizon * net.shape.act_dim;
    let mut x: Vec<f32> = (0..n).map(|_| rng.sample(StandardNormal)).collect();
    let steps = cfg.sampling_steps;
    let mut z = vec![0.0f32; n];
    let mut kv = vec![0.0f32; b];
    for k in sched.timesteps(steps) {
        kv.fill(k as f32);
        net.forward(&x, &kv, cond, b, cfg.horizon, cache, ws);
        match cfg.sampler {
            Sampler::Ddpm => {
                for v in z.iter_mut() {
                    *v = rng.sample(StandardNormal);
                }
                sched.ddpm_step(k, steps, &mut x, cache.output(), &z);
            }
            Sampler::Ddim => sched.ddim_step(k, steps, &mut x, cache.output()),
        }
    }
    x
}

/// The EMA decay after `updates` earlier updates (Chi's `EMAModel.get_decay`, inv_gamma 1,
/// update_after_step 0, max 0.9999): 0 for the first two, then 1 − (1 + s)^−power, s = updates − 1.
fn ema_decay(updates: u64, power: f32) -> f32 {
    let s = updates as f64 - 1.0;
    if s <= 0.0 {
        return 0.0;
    }
    (1.0 - (1.0 + s).powf(-(power as f64))).clamp(0.0, 0.9999) as f32
}

/// A Diffusion Policy learner: the network, its EMA, AdamW and the windows of the data.
pub struct DiffusionLearner {
    cfg: DiffusionConfig,
    net: Unet,
    /// The exponential moving average of the weights (what is evaluated and kept).
    pub ema: Unet,
    adam: Adam,
    sched: Schedule,
    rng: ChaCha8Rng,
    train: Vec<Pairs>,
    val: Vec<Pairs>,
    windows: Vec<Window>,
    val_set: Vec<Window>,
    obs_norm: Limits,
    act_norm: Limits,
    od: usize,
    ad: usize,
    steps: u64,
    epochs_done: usize,
    ws: Workspace,
    cache: UnetCache,
    grads: Vec<f32>,
}

impl DiffusionLearner {
    /// A learner on `data` (observations `od` wide, actions `ad` wide), its weights, noise and
    /// order drawn from `seed`.
    pub fn new(
        cfg: DiffusionConfig,
        data: Episodes,
        od: usize,
        ad: usize,
        seed: u64,
    ) -> Result<Self, BaselineError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd1ff_0000_0000_d1ff);
        let net = Unet::new(&cfg.shape(od, ad), &mut rng);
        let obs_norm = Limits::fit(data.train.iter().flat_map(|p| p.obs.chunks_exact(od)), od);
        let act_norm = Limits::fit(data.train.iter().flat_map(|p| p.act.chunks_exact(ad)), ad);
        let windows = windows(&data.train, ad, &cfg);
        if windows.is_empty() {
            return Err(BaselineError::NoPairs);
        }
        let all_val = self::windows(&data.val, ad, &cfg);
        let val_set = spread(&all_val, cfg.val_windows);
        let mut adam = Adam::new(net.params.len(), cfg.lr);
        (adam.beta1, adam.beta2) = (cfg.beta1, cfg.beta2);
        let grads = vec![0.0; net.params.len()];
        Ok(DiffusionLearner {
            ema: net.clone(),
            sched: Schedule::squaredcos_cap_v2(cfg.diffusion_steps),
            ws: Workspace::new(cfg.precision),
            cfg,
            net,
            adam,
            rng,
            train: data.train,
            val: data.val,
            windows,
            val_set,
            obs_norm,
            act_norm,
            od,
            ad,
            steps: 0,
            epochs_done: 0,
            cache: UnetCache::default(),
            grads,
        })
    }

    /// Gradient steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Epochs finished.
    pub fn epochs_done(&self) -> usize {
        self.epochs_done
    }

    /// Training windows (one epoch's samples).
    pub fn windows(&self) -> usize {
        self.windows.len()
    }

    /// Validation windows measured.
    pub fn val_windows(&self) -> usize {
        self.val_set.len()
    }

    /// The network's parameter count.
    pub fn params(&self) -> usize {
        self.net.params.len()
    }

    /// Multiply-adds of one forward pass per window.
    pub fn macs_per_window(&self) -> u64 {
        self.net.macs_per_sample(self.cfg.horizon)
    }

    fn steps_per_epoch(&self) -> u64 {
        self.windows.len().div_ceil(self.cfg.batch_size) as u64
    }

    /// The learning rate of gradient step `s` (0-based): linear warm-up, then cosine to 0 at
    /// the last step (`diffusers`' "cosine" schedule).
    fn lr_at(&self, s: u64) -> f32 {
        let warm = self.cfg.warmup_steps as u64;
        let total = self.steps_per_epoch() * self.cfg.epochs as u64;
        let f = if s < warm {
            s as f64 / warm.max(1) as f64
        } else {
            let p = (s - warm) as f64 / (total.saturating_sub(warm)).max(1) as f64;
            0.5 * (1.0 + (std::f64::consts::PI * p.min(1.0)).cos())
        };
        (self.cfg.lr as f64 * f) as f32
    }

    /// One epoch: every training window once, shuffled; returns the mean loss per step.
    pub fn train_epoch(&mut self, mut each: impl FnMut(u64)) -> Result<f64, BaselineError> {
        let _ftz = FlushDenormals::new();
        let (cfg, od, ad) = (self.cfg.clone(), self.od, self.ad);
        let mut order: Vec<usize> = (0..self.windows.len()).collect();
        for i in (1..order.len()).rev() {
            let j = self.rng.random_range(0..=i);
            order.swap(i, j);
        }
        let (mut cond, mut x0, mut total, mut count) = (Vec::new(), Vec::new(), 0.0, 0u64);
        for chunk in order.chunks(cfg.batch_size) {
            let b = chunk.len();
            cond.clear();
            x0.clear();
            for &i in chunk {
                let (on, an) = (&self.obs_norm, &self.act_norm);
                gather(
                    &self.train,
                    self.windows[i],
                    &cfg,
                    od,
                    ad,
                    on,
                    an,
                    &mut cond,
                    &mut x0,
                );
            }
            let per = cfg.horizon * ad;
            let eps: Vec<f32> = (0..b * per)
                .map(|_| self.rng.sample(StandardNormal))
                .collect();
            let ks: Vec<usize> = (0..b)
                .map(|_| self.rng.random_range(0..cfg.diffusion_steps))
                .collect();
            let mut xk = vec![0.0f32; b * per];
            for (s, &k) in ks.iter().enumerate() {
                let r = s * per..(s + 1) * per;
                self.sched
                    .add_noise(k, &x0[r.clone()], &eps[r.clone()], &mut xk[r]);
            }
            let kf: Vec<f32> = ks.iter().map(|&k| k as f32).collect();
            self.net.forward(
                &xk,
                &kf,
                &cond,
                b,
                cfg.horizon,
                &mut self.cache,
                &mut self.ws,
            );
            let scale = 1.0 / (b * per) as f32;
            let mut loss = 0.0f64;
            let dy: Vec<f32> = self
                .cache
                .output()
                .iter()
                .zip(&eps)
                .map(|(&p, &e)| {
                    let d = p - e;
                    loss += (d * d) as f64;
                    2.0 * d * scale
                })
                .collect();
            loss *= scale as f64;
            if !loss.is_finite() {
                return Err(BaselineError::Diverged {
                    what: "Diffusion Policy noise-prediction",
                    loss,
                    step: self.steps + 1,
                });
            }
            self.grads.fill(0.0);
            self.net
                .backward(&mut self.cache, &dy, &mut self.grads, &mut self.ws);
            // AdamW: decoupled weight decay, then Adam, at this step's learning rate.
            let lr = self.lr_at(self.steps);
            self.adam.lr = lr;
            let shrink = 1.0 - lr * cfg.weight_decay;
            for p in self.net.params.iter_mut() {
                *p *= shrink;
            }
            self.adam.step(&mut self.net.params, &self.grads);
            let d = ema_decay(self.steps, cfg.ema_power);
            for (e, &p) in self.ema.params.iter_mut().zip(&self.net.params) {
                *e = d * *e + (1.0 - d) * p;
            }
            self.steps += 1;
            total += loss;
            count += 1;
            each(self.steps);
        }
        self.epochs_done += 1;
        Ok(total / count.max(1) as f64)
    }

    /// The action-reconstruction error of the EMA network: mean squared error (normalised
    /// units) of the executed steps of its sampled plans against the demonstrated actions, over
    /// the fixed validation windows and fixed sampling noise; None without validation data.
    pub fn val_mse(&mut self) -> Option<f64> {
        if self.val_set.is_empty() {
            return None;
        }
        let _ftz = FlushDenormals::new();
        let (cfg, od, ad) = (self.cfg.clone(), self.od, self.ad);
        let mut rng = ChaCha8Rng::seed_from_u64(0x7a1_5e7);
        let (mut sum, mut n) = (0.0f64, 0usize);
        for chunk in self.val_set.clone().chunks(cfg.batch_size.max(64)) {
            let (mut cond, mut act) = (Vec::new(), Vec::new());
            for &w in chunk {
                gather(
                    &self.val,
                    w,
                    &cfg,
                    od,
                    ad,
                    &self.obs_norm,
                    &self.act_norm,
                    &mut cond,
                    &mut act,
                );
            }
            let b = chunk.len();
            let x = sample(
                &self.ema,
                &self.sched,
                &cfg,
                &cond,
                b,
                &mut rng,
                &mut self.cache,
                &mut self.ws,
            );
            let per = cfg.horizon * ad;
            for s in 0..b {
                for j in cfg.obs_horizon - 1..cfg.obs_horizon - 1 + cfg.action_horizon {
                    for c in 0..ad {
                        let i = s * per + j * ad + c;
                        sum += ((x[i] - act[i]) as f64).powi(2);
                        n += 1;
                    }
                }
            }
        }
        Some(sum / n.max(1) as f64)
    }

    /// The EMA network as a policy (its sampling noise drawn from `seed`).
    pub fn policy(&self, seed: u64) -> DiffusionPolicy {
        DiffusionPolicy::new(
            self.ema.clone(),
            self.cfg.clone(),
            self.obs_norm.clone(),
            self.act_norm.clone(),
            seed,
        )
    }

    /// Writes everything needed to go on under `p` (weights, EMA, AdamW, RNG, counters).
    pub fn save(&self, tf: &mut TensorFile, p: &str) {
        tf.f32(format!("{p}.net"), &self.net.params);
        tf.f32(format!("{p}.ema"), &self.ema.params);
        tf.f32(format!("{p}.adam.m"), &self.adam.m);
        tf.f32(format!("{p}.adam.v"), &self.adam.v);
        tf.meta(format!("{p}.adam.t"), &self.adam.t);
        tf.meta(format!("{p}.rng"), &self.rng);
        tf.meta(format!("{p}.steps"), &self.steps);
        tf.meta(format!("{p}.epochs"), &self.epochs_done);
    }

    /// Reads what [`DiffusionLearner::save`] wrote.
    pub fn load(&mut self, l: &Loaded, p: &str) -> Result<(), RunError> {
        let n = self.net.params.len();
        let get = |name: &str| -> Result<Vec<f32>, RunError> {
            let v = l.f32(&format!("{p}.{name}"))?;
            if v.len() != n {
                return Err(RunError::Dir(format!(
                    "checkpoint tensor {p}.{name} holds {} values, the network has {n}",
                    v.len()
                )));
            }
            Ok(v)
        };
        self.net.params = get("net")?;
        self.ema.params = get("ema")?;
        self.adam.m = get("adam.m")?;
        self.adam.v = get("adam.v")?;
        self.adam.t = l.meta(&format!("{p}.adam.t"))?;
        self.rng = l.meta(&format!("{p}.rng"))?;
        self.steps = l.meta(&format!("{p}.steps"))?;
        self.epochs_done = l.meta(&format!("{p}.epochs"))?;
        Ok(())
    }
}

/// At most `n` of `all`, evenly spread.
fn spread(all: &[Window], n: usize) -> Vec<Window> {
    if all.len() <= n {
        return all.to_vec();
    }
    (0..n).map(|i| all[i * all.len() / n]).collect()
}

/// A trained Diffusion Policy acting in lockstep on `n` rollouts: it remembers the last
/// `obs_horizon` observations (the first repeated at the start, as Chi's `MultiStepWrapper`),
/// plans `horizon` actions every `action_horizon` steps and executes the plan's steps from the
/// last observed one on, clipped to [−1, 1].
pub struct DiffusionPolicy {
    net: Unet,
    cfg: DiffusionConfig,
    obs_norm: Limits,
    act_norm: Limits,
    seed: u64,
    sched: Schedule,
    state: RefCell<PolicyState>,
}

#[derive(Default)]
struct PolicyState {
    n: usize,
    t: usize,
    hist: Vec<f32>,
    plan: Vec<f32>,
    rng: Option<ChaCha8Rng>,
    cache: UnetCache,
    ws: Workspace,
}

impl std::fmt::Debug for DiffusionPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DiffusionPolicy")
            .field("shape", &self.net.shape)
            .field("seed", &self.seed)
            .finish()
    }
}

impl Clone for DiffusionPolicy {
    fn clone(&self) -> Self {
        DiffusionPolicy::new(
            self.net.clone(),
            self.cfg.clone(),
            self.obs_norm.clone(),
            self.act_norm.clone(),
            self.seed,
        )
    }
}

impl DiffusionPolicy {
    /// A policy of `net` with the data's normalisations; sampling noise from `seed`.
    pub fn new(
        net: Unet,
        cfg: DiffusionConfig,
        obs_norm: Limits,
        act_norm: Limits,
        seed: u64,
    ) -> Self {
        let state = PolicyState {
            ws: Workspace::new(cfg.precision),
            ..PolicyState::default()
        };
        DiffusionPolicy {
            sched: Schedule::squaredcos_cap_v2(cfg.diffusion_steps),
            net,
            cfg,
            obs_norm,
            act_norm,
            seed,
            state: RefCell::new(state),
        }
    }

    /// The (observation, action) widths this policy takes and gives.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_norm.scale.len(), self.net.shape.act_dim)
    }

    /// Replaces the network's parameters (another snapshot of the same network).
    pub fn set_params(&mut self, params: &[f32]) {
        self.net.params.copy_from_slice(params);
    }

    /// Saves the policy under `dp`.
    pub fn save(&self, tf: &mut TensorFile) {
        tf.f32("dp.net".into(), &self.net.params);
        tf.meta("dp.shape".into(), &self.net.shape);
        tf.meta("dp.settings".into(), &self.cfg);
        tf.meta("dp.obs_norm".into(), &self.obs_norm);
        tf.meta("dp.act_norm".into(), &self.act_norm);
        tf.meta("dp.seed".into(), &self.seed);
    }

    /// Reads a policy written by [`DiffusionPolicy::save`].
    pub fn load(l: &Loaded) -> Result<Self, RunError> {
        let shape: UnetShape = l.meta("dp.shape")?;
        let cfg: DiffusionConfig = l.meta("dp.settings")?;
        cfg.validate()?;
        shape
            .check(cfg.horizon)
            .map_err(|e| RunError::Dir(format!("policy file: {e}")))?;
        let net = Unet::with_params(&shape, l.f32("dp.net")?).ok_or_else(|| {
            RunError::Dir("policy file: dp.net does not fit dp.shape".to_string())
        })?;
        let (obs_norm, act_norm): (Limits, Limits) =
            (l.meta("dp.obs_norm")?, l.meta("dp.act_norm")?);
        let od = obs_norm.scale.len();
        if obs_norm.offset.len() != od
            || act_norm.scale.len() != shape.act_dim
            || act_norm.offset.len() != shape.act_dim
            || od.checked_mul(cfg.obs_horizon) != Some(shape.cond_dim)
        {
            return Err(RunError::Dir(format!(
                "policy file: dp.obs_norm ({} and {} values) and dp.act_norm ({} and {}) do not \
                 fit dp.shape ({} actions, a condition of {} = {} observation steps × the \
                 observation width)",
                obs_norm.scale.len(),
                obs_norm.offset.len(),
                act_norm.scale.len(),
                act_norm.offset.len(),
                shape.act_dim,
                shape.cond_dim,
                cfg.obs_horizon
            )));
        }
        Ok(DiffusionPolicy::new(
            net,
            cfg,
            obs_norm,
            act_norm,
            l.meta("dp.seed")?,
        ))
    }
}

impl Policy for DiffusionPolicy {
    fn act(&self, obs: &[f64], action: &mut [f64]) {
        self.act_batch(obs, 1, action);
    }

    fn begin(&self, n: usize) {
        let mut s = self.state.borrow_mut();
        s.n = n;
        s.t = 0;
    }

    fn retain(&self, keep: &[bool]) {
        let mut s = self.state.borrow_mut();
        let left = keep.iter().filter(|&&k| k).count();
        if keep.len() != s.n || s.t == 0 {
            // Nothing remembered for these rows yet (or not these rows): the next call starts
            // afresh with whatever rows it gets.
            s.n = left;
            s.t = 0;
            return;
        }
        let (to, ta, ad) = (
            self.cfg.obs_horizon,
            self.cfg.action_horizon,
            self.net.shape.act_dim,
        );
        let od = s.hist.len() / (s.n * to).max(1);
        retain_rows(&mut s.hist, keep, to * od);
        retain_rows(&mut s.plan, keep, ta * ad);
        s.n = left;
    }

    fn act_batch(&self, obs: &[f64], n: usize, actions: &mut [f64]) {
        if n == 0 {
            return;
        }
        let _ftz = FlushDenormals::new();
        let cfg = &self.cfg;
        let (to, ta) = (cfg.obs_horizon, cfg.action_horizon);
        let (od, ad) = (obs.len() / n, self.net.shape.act_dim);
        let mut guard = self.state.borrow_mut();
        let s = &mut *guard;
        if s.n != n || s.hist.len() != n * to * od {
            s.n = n;
            s.t = 0;
        }
        let norm = |o: &[f64]| -> Vec<f32> {
            o.iter()
                .enumerate()
                .map(|(c, &v)| self.obs_norm.apply(v as f32, c))
                .collect()
        };
        if s.t == 0 {
            s.hist.clear();
            for row in obs.chunks_exact(od) {
                let r = norm(row);
                for _ in 0..to {
                    s.hist.extend_from_slice(&r);
                }
            }
        } else {
            for (k, row) in obs.chunks_exact(od).enumerate() {
                let h = &mut s.hist[k * to * od..(k + 1) * to * od];
                h.copy_within(od.., 0);
                h[(to - 1) * od..].copy_from_slice(&norm(row));
            }
        }
        if s.t.is_multiple_of(ta) {
            let rng = s
                .rng
                .get_or_insert_with(|| ChaCha8Rng::seed_from_u64(self.seed));
            let x = sample(
                &self.net,
                &self.sched,
                cfg,
                &s.hist,
                n,
                rng,
                &mut s.cache,
                &mut s.ws,
            );
            s.plan.clear();
            let per = cfg.horizon * ad;
            for k in 0..n {
                for j in to - 1..to - 1 + ta {
                    s.plan
                        .extend((0..ad).map(|c| self.act_norm.invert(x[k * per + j * ad + c], c)));
                }
            }
        }
        let j = s.t % ta;
        for (k, a) in actions.chunks_exact_mut(ad).take(n).enumerate() {
            for (c, v) in a.iter_mut().enumerate() {
                *v = s.plan[(k * ta + j) * ad + c].clamp(-1.0, 1.0) as f64;
            }
        }
        s.t += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_pad_as_chis_sequence_sampler() {
        // An episode of 6 steps, obs_horizon 2, horizon 8, action_horizon 4: starts −1 … 1.
        let cfg = DiffusionConfig::default();
        let p = Pairs {
            obs: (0..6).map(|v| v as f32).collect(),
            act: (0..6).map(|v| 10.0 + v as f32).collect(),
        };
        let w = windows(std::slice::from_ref(&p), 1, &cfg);
        assert_eq!(w, vec![(0, -1), (0, 0), (0, 1)]);
        let id = Limits {
            scale: vec![1.0],
            offset: vec![0.0],
        };
        let (mut c, mut a) = (Vec::new(), Vec::new());
        gather(
            std::slice::from_ref(&p),
            (0, -1),
            &cfg,
            1,
            1,
            &id,
            &id,
            &mut c,
            &mut a,
        );
        assert_eq!(c, vec![0.0, 0.0]);
        assert_eq!(a, vec![10.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 15.0]);
    }

    #[test]
    fn limits_map_the_range_to_plus_minus_one() {
        let rows = [[0.0f32, 5.0], [4.0, 5.0], [2.0, 5.0]];
        let l = Limits::fit(rows.iter().map(|r| &r[..]), 2);
        assert_eq!(
            (l.apply(0.0, 0), l.apply(4.0, 0), l.apply(2.0, 0)),
            (-1.0, 1.0, 0.0)
        );
        assert_eq!(l.apply(5.0, 1), 0.0, "a constant component is centred");
        assert_eq!(l.invert(l.apply(3.0, 0), 0), 3.0);
    }

    #[test]
    fn ema_decay_follows_chis_schedule() {
        assert_eq!(ema_decay(0, 0.75), 0.0);
        assert_eq!(ema_decay(1, 0.75), 0.0);
        assert!((ema_decay(2, 0.75) - (1.0 - 2f32.powf(-0.75))).abs() < 1e-6);
        assert_eq!(ema_decay(u64::MAX / 2, 0.75), 0.9999);
    }

    #[test]
    fn settings_are_checked() {
        assert!(DiffusionConfig::default().validate().is_ok());
        assert!(DiffusionConfig::paper().validate().is_ok());
        let mut c = DiffusionConfig {
            action_horizon: 8,
            ..DiffusionConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("diffusion.action_horizon"), "{e}");
        c = DiffusionConfig {
            horizon: 6,
            ..DiffusionConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("divisible"));
        c = DiffusionConfig {
            down_dims: vec![usize::MAX],
            ..DiffusionConfig::default()
        };
        assert!(c.validate().is_err());
        c = DiffusionConfig {
            down_dims: vec![4096, 8192, 8192],
            ..DiffusionConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("at most 400000000 parameters"), "{e}");
        c = DiffusionConfig {
            sampling_steps: 101,
            ..DiffusionConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("sampling_steps")
        );
    }
}

#[cfg(test)]
mod toy {
    use super::*;

    /// Demonstrations whose actions are all +0.5 or all −0.5 (alternating) from the same
    /// observations: a regression would average them to 0; a diffusion model samples both.
    fn two_modes(n: usize, len: usize) -> Vec<Pairs> {
        (0..n)
            .map(|e| {
                let a = if e % 2 == 0 { 0.5 } else { -0.5 };
                Pairs {
                    obs: (0..len).map(|t| t as f32 / len as f32).collect(),
                    act: vec![a; len],
                }
            })
            .collect()
    }

    /// A U-Net of `width`·(1, 2) channels (groups of 4, kernel 3), DDIM with `sampling_steps`,
    /// f32: small enough for a unit test.
    fn tiny(width: usize, sampling_steps: usize) -> DiffusionConfig {
        DiffusionConfig {
            down_dims: vec![width, 2 * width],
            step_embed: width,
            groups: 4,
            kernel: 3,
            sampler: Sampler::Ddim,
            sampling_steps,
            precision: Precision::F32,
            ..DiffusionConfig::default()
        }
    }

    #[test]
    fn a_tiny_diffusion_model_samples_both_modes_of_a_bimodal_action() {
        let cfg = DiffusionConfig {
            horizon: 4,
            obs_horizon: 1,
            action_horizon: 2,
            batch_size: 64,
            epochs: 30,
            warmup_steps: 20,
            lr: 1e-3,
            ..tiny(16, 10)
        };
        let data = Episodes {
            train: two_modes(200, 8),
            val: two_modes(4, 8),
            failed: 0,
        };
        let mut l = DiffusionLearner::new(cfg, data, 1, 1, 7).unwrap();
        let first = l.train_epoch(|_| {}).unwrap();
        let first_val = l.val_mse().unwrap();
        let mut last = first;
        for _ in 1..30 {
            last = l.train_epoch(|_| {}).unwrap();
        }
        assert!(last < 0.6 * first, "noise-prediction loss {first} → {last}");
        let val = l.val_mse().unwrap();
        let p = l.policy(3);
        let n = 400;
        let obs = vec![0.25f64; n];
        let mut act = vec![0.0f64; n];
        p.begin(n);
        p.act_batch(&obs, n, &mut act);
        let up = act.iter().filter(|&&a| (a - 0.5).abs() < 0.15).count();
        let down = act.iter().filter(|&&a| (a + 0.5).abs() < 0.15).count();
        let between = act.iter().filter(|&&a| a.abs() < 0.3).count();
        assert!(
            up > n / 5 && down > n / 5 && between < n / 10,
            "+0.5: {up}, −0.5: {down}, near 0: {between} of {n} (validation error {first_val} → {val})"
        );
    }

    #[test]
    fn rows_that_end_leave_the_others_plans_and_histories_as_they_were() {
        let cfg = tiny(8, 2);
        let (to, ta) = (cfg.obs_horizon, cfg.action_horizon);
        assert!(
            to >= 2 && ta >= 3,
            "the test looks inside one chunk and one history"
        );
        let data = Episodes {
            train: two_modes(8, 8),
            val: two_modes(2, 8),
            failed: 0,
        };
        let l = DiffusionLearner::new(cfg, data, 1, 1, 7).unwrap();
        let (all, some) = (l.policy(3), l.policy(3));
        let n = 3;
        let obs = |t: usize| -> Vec<f64> { (0..n).map(|k| 0.1 * (k + t) as f64).collect() };
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        all.begin(n);
        some.begin(n);
        for t in 0..2 {
            all.act_batch(&obs(t), n, &mut a);
            some.act_batch(&obs(t), n, &mut b);
            assert_eq!(a, b);
        }
        // Row 1 ends within the first action chunk: rows 0 and 2 go on with their own plans.
        some.retain(&[true, false, true]);
        all.act_batch(&obs(2), n, &mut a);
        let kept: Vec<f64> = [0, 2].iter().map(|&k| obs(2)[k]).collect();
        let mut c = vec![0.0; 2];
        some.act_batch(&kept, 2, &mut c);
        assert_eq!(c, [a[0], a[2]]);
        let (sa, ss) = (all.state.borrow(), some.state.borrow());
        assert_eq!(ss.n, 2);
        let od = 1;
        let row = |h: &[f32], k: usize| h[k * to * od..(k + 1) * to * od].to_vec();
        assert_eq!(row(&ss.hist, 0), row(&sa.hist, 0));
        assert_eq!(row(&ss.hist, 1), row(&sa.hist, 2));
    }
}
