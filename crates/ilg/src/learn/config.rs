//! RCE's hyperparameters (`rce.md`; Eysenbach et al. 2021 with the ILG paper's App. D.1
//! overrides: width 256, 10-step returns, the `max` q-combinator).

use serde::{Deserialize, Serialize};

use super::bf16::Precision;

/// How the two target critics' values are combined in RCE's target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QCombinator {
    /// The larger of the two (the paper's choice).
    Max,
    /// The smaller of the two (RCE's original default).
    Min,
}

/// The `[learner]` section of a task file: the edge learner's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RceConfig {
    /// Units in each of the two hidden layers of actor and critics.
    pub hidden: usize,
    /// Adam learning rate of the actor.
    pub actor_lr: f64,
    /// Adam learning rate of the critics.
    pub critic_lr: f64,
    /// Discount γ per step.
    pub gamma: f64,
    /// Length n of the n-step window whose target is averaged with the 1-step one.
    pub n_step: usize,
    /// How the twin target critics are combined.
    pub q_combinator: QCombinator,
    /// Replay windows per update; the same number of success examples is added.
    pub batch_size: usize,
    /// Transitions the replay buffer holds.
    pub replay_capacity: usize,
    /// Uniform-random environment steps before the first update.
    pub random_steps: u64,
    /// Soft target update rate per update.
    pub tau: f64,
    /// Fixed entropy coefficient of the actor loss.
    pub entropy_coef: f64,
    /// Gradient updates per environment step (the update-to-data ratio; the paper: 1).
    pub updates_per_step: f64,
    /// Arithmetic of the networks' matrix products: "f32", or "bf16" (bf16 inputs, f32
    /// accumulation, f32 weights, optimiser and losses; AMX tiles where the CPU has them).
    pub precision: Precision,
}

impl Default for RceConfig {
    fn default() -> Self {
        RceConfig {
            hidden: 256,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            gamma: 0.99,
            n_step: 10,
            q_combinator: QCombinator::Max,
            batch_size: 256,
            replay_capacity: 1_000_000,
            random_steps: 10_000,
            tau: 0.005,
            entropy_coef: 1e-4,
            updates_per_step: 1.0,
            precision: Precision::F32,
        }
    }
}

impl RceConfig {
    /// Every out-of-range value, as (field, what is wrong).
    pub fn check(&self) -> Vec<(&'static str, String)> {
        let mut bad = Vec::new();
        for (name, v) in [
            ("hidden", self.hidden),
            ("n_step", self.n_step),
            ("batch_size", self.batch_size),
            ("replay_capacity", self.replay_capacity),
        ] {
            if v == 0 {
                bad.push((name, format!("`{name}` must be at least 1, got 0")));
            }
        }
        // Sizes that allocate: a 4096-unit net is already ~17M weights per critic; 10M replay
        // transitions of a 55-D observation are ~10 GB.
        for (name, v, max) in [
            ("hidden", self.hidden as u64, 4096),
            ("n_step", self.n_step as u64, 10_000),
            ("batch_size", self.batch_size as u64, 65_536),
            ("replay_capacity", self.replay_capacity as u64, 10_000_000),
            ("random_steps", self.random_steps, i64::MAX as u64),
        ] {
            if v > max {
                bad.push((name, format!("`{name}` must be at most {max}, got {v}")));
            }
        }
        for (name, v) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("tau", self.tau),
            ("updates_per_step", self.updates_per_step),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bad.push((name, format!("`{name}` must be finite and > 0, got {v}")));
            }
        }
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            bad.push((
                "gamma",
                format!("`gamma` must be in (0, 1), got {}", self.gamma),
            ));
        }
        if self.tau > 1.0 {
            bad.push(("tau", format!("`tau` must be at most 1, got {}", self.tau)));
        }
        if !(self.entropy_coef.is_finite() && self.entropy_coef >= 0.0) {
            bad.push((
                "entropy_coef",
                format!(
                    "`entropy_coef` must be finite and ≥ 0, got {}",
                    self.entropy_coef
                ),
            ));
        }
        bad
    }
}
