//! SAC (Haarnoja et al. 2018, JaxRL's form) trained on an env with a reward: the validation of the
//! shared actor-critic machinery (`rce.md`, "Validating the machinery").

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::agent::{AcConfig, ActorCritic, Combine};
use super::bf16::Precision;
use super::replay::Replay;
use crate::env::Env;

/// SAC's settings (CleanRL / JaxRL defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct SacConfig {
    /// Environment steps in all.
    pub steps: u64,
    /// Uniform-random steps before the first update.
    pub random_steps: u64,
    /// Batch size.
    pub batch: usize,
    /// Hidden width.
    pub hidden: usize,
    /// Learning rate of actor, critics and temperature.
    pub lr: f32,
    /// Discount.
    pub gamma: f32,
    /// Soft target rate.
    pub tau: f32,
    /// The env's action is the policy's (in [−1, 1]) times this.
    pub action_scale: f64,
    /// Evaluate every this many steps.
    pub eval_every: u64,
    /// Evaluation episodes.
    pub eval_episodes: usize,
    /// Arithmetic of the networks' matrix products.
    pub precision: Precision,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            steps: 20_000,
            random_steps: 1_000,
            batch: 256,
            hidden: 256,
            lr: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            action_scale: 1.0,
            eval_every: 5_000,
            eval_episodes: 10,
            precision: Precision::F32,
        }
    }
}

/// What a SAC run measured: (env steps, mean evaluation return) after each evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct SacRun {
    /// Evaluation curve.
    pub evals: Vec<(u64, f64)>,
    /// Critic loss of every update (for determinism checks).
    pub critic_losses: Vec<f64>,
}

/// Mean return of `episodes` deterministic episodes (seeds from `seed`).
pub fn evaluate<E: Env>(
    ac: &mut ActorCritic,
    env: &mut E,
    cfg: &SacConfig,
    episodes: usize,
    seed: u64,
) -> f64 {
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let (mut obs, mut a) = (vec![0.0; od], vec![0.0; ad]);
    let mut total = 0.0;
    for k in 0..episodes {
        env.reset(seed.wrapping_add(k as u64), &mut obs);
        loop {
            ac.act_mean(&obs, &mut a);
            a.iter_mut().for_each(|x| *x *= cfg.action_scale);
            let out = env.step(&a, &mut obs);
            total += out.reward;
            if out.terminated || out.truncated {
                break;
            }
        }
    }
    total / episodes as f64
}

/// Trains SAC on `env` from `seed`; returns the evaluation curve.
pub fn train_sac<E: Env>(env: &mut E, eval_env: &mut E, cfg: &SacConfig, seed: u64) -> SacRun {
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut ac = ActorCritic::new(
        AcConfig {
            obs_dim: od,
            act_dim: ad,
            hidden: cfg.hidden,
            actor_lr: cfg.lr,
            critic_lr: cfg.lr,
            alpha_lr: cfg.lr,
            init_alpha: 1.0,
            gamma: cfg.gamma,
            tau: cfg.tau,
            batch: cfg.batch,
            precision: cfg.precision,
        },
        seed,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xe4e1_0000);
    let mut replay = Replay::new(od, ad, cfg.steps as usize);
    let (mut obs, mut next, mut a, mut scaled) =
        (vec![0.0; od], vec![0.0; od], vec![0.0; ad], vec![0.0; ad]);
    env.reset(rng.random(), &mut obs);
    let mut run = SacRun {
        evals: Vec::new(),
        critic_losses: Vec::new(),
    };
    for step in 1..=cfg.steps {
        if step <= cfg.random_steps {
            a.iter_mut().for_each(|x| *x = rng.random_range(-1.0..1.0));
        } else {
            ac.act_sample(&obs, &mut a);
        }
        scaled
            .iter_mut()
            .zip(&a)
            .for_each(|(s, x)| *s = x * cfg.action_scale);
        let out = env.step(&scaled, &mut next);
        replay.push(&obs, &a, out.reward, &next, out.terminated);
        if out.terminated || out.truncated {
            replay.end_episode();
            env.reset(rng.random(), &mut obs);
        } else {
            obs.copy_from_slice(&next);
        }
        if step > cfg.random_steps {
            let idx = ac.sample_batch(&replay, cfg.batch);
            let m = ac.sac_critic(&replay, &idx);
            run.critic_losses.push(m[0].1);
            let alpha = ac.log_alpha.exp();
            ac.actor_step(&replay, &idx, alpha, Combine::Min, false);
            ac.temperature_step(-(ad as f32));
            ac.soft_update();
        }
        if step % cfg.eval_every == 0 {
            let r = evaluate(&mut ac, eval_env, cfg, cfg.eval_episodes, 1_000_000 + step);
            run.evals.push((step, r));
        }
    }
    run
}
