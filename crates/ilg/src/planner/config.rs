//! ILG-Learn's own hyperparameters (Section 4, Appendix B); defaults are Table 3's.

use serde::{Deserialize, Serialize};

/// The `[planner]` section of a task file. Every default is the paper's Table 3 value
/// (`episode_length` defaults to the DiagonalMaze value; each task file sets its own).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Illustrative observations the teacher gives per request (illustrationCount).
    pub illustration_count: usize,
    /// Steps of the edge policy per training episode, and an edge's initial horizon
    /// (episodeLength).
    pub episode_length: usize,
    /// Environment steps of the edge segment per learning interval (intervalLength); prefix
    /// and estimation steps are not counted here.
    pub interval_length: u64,
    /// Learning intervals after which an edge is frozen as learned (intervalsLimit).
    pub intervals_limit: u32,
    /// An edge whose best path estimate exceeds this is learned; a final above it stops the
    /// run (successThreshold), in (0, 1].
    pub success_threshold: f64,
    /// Rollouts, each with one success query, per estimate (estimationQueries).
    pub estimation_queries: usize,
    /// Score bonus for edges out of a vertex as well reached as the best frontier target
    /// (exploitationBonus, App. A.2).
    pub exploitation_bonus: f64,
    /// Score penalty per edge between an edge's target and the nearest final
    /// (edgeExtensionPenalty, App. A.2).
    pub edge_extension_penalty: f64,
    /// Global budget of environment steps, prefix and estimation steps included (10M).
    pub budget_steps: u64,
    /// Steps added to the latest successful entry step to give an edge's horizon (App. D).
    pub horizon_slack: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            illustration_count: 10,
            episode_length: 400,
            interval_length: 100_000,
            intervals_limit: 100,
            success_threshold: 0.8,
            estimation_queries: 30,
            exploitation_bonus: 101.0,
            edge_extension_penalty: 3.0,
            budget_steps: 10_000_000,
            horizon_slack: 15,
        }
    }
}

impl PlannerConfig {
    /// Every out-of-range value, as (field, what is wrong).
    pub fn check(&self) -> Vec<(&'static str, String)> {
        let mut bad = Vec::new();
        let mut positive = |name: &'static str, v: u64| {
            if v == 0 {
                bad.push((name, format!("`{name}` must be at least 1, got 0")));
            }
        };
        positive("illustration_count", self.illustration_count as u64);
        positive("episode_length", self.episode_length as u64);
        positive("interval_length", self.interval_length);
        positive("intervals_limit", self.intervals_limit as u64);
        positive("estimation_queries", self.estimation_queries as u64);
        positive("budget_steps", self.budget_steps);
        // Sizes that allocate (illustrations, rollouts, queries) have limits, and step counts
        // stay within TOML's integers so that a run's settings can be written back.
        for (name, v, max) in [
            (
                "illustration_count",
                self.illustration_count as u64,
                100_000,
            ),
            ("episode_length", self.episode_length as u64, 1_000_000),
            (
                "estimation_queries",
                self.estimation_queries as u64,
                100_000,
            ),
            ("intervals_limit", self.intervals_limit as u64, 1_000_000),
            ("interval_length", self.interval_length, i64::MAX as u64),
            ("budget_steps", self.budget_steps, i64::MAX as u64),
        ] {
            if v > max {
                bad.push((name, format!("`{name}` must be at most {max}, got {v}")));
            }
        }
        let t = self.success_threshold;
        if !(t > 0.0 && t <= 1.0) {
            bad.push((
                "success_threshold",
                format!("`success_threshold` must be in (0, 1], got {t}"),
            ));
        }
        if !self.exploitation_bonus.is_finite() {
            bad.push((
                "exploitation_bonus",
                format!(
                    "`exploitation_bonus` must be finite, got {}",
                    self.exploitation_bonus
                ),
            ));
        }
        let p = self.edge_extension_penalty;
        if !(p.is_finite() && p >= 0.0) {
            bad.push((
                "edge_extension_penalty",
                format!("`edge_extension_penalty` must be finite and ≥ 0, got {p}"),
            ));
        }
        bad
    }
}
