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
    /// How many of the `estimation_queries` rollouts the teacher is asked about: all of them
    /// (`fixed`, the paper's), one at a time until a sequential test decides (`sequential`), or
    /// none at all (`none`: the plain RCE baseline, one-edge ILGs only).
    pub estimation: Estimation,
    /// `sequential`: the test tells p ≤ threshold − this from p ≥ threshold + this.
    pub sequential_margin: f64,
    /// `sequential`: the test's error rate at those two points (each way).
    pub sequential_error: f64,
    /// Steps of every evaluation rollout, the one whole-task horizon every method is judged
    /// over (`docs/baselines.md`); unset: the edges of the ILG's shortest source→final route ×
    /// (`episode_length` + `horizon_slack`). `ilg baseline rce` writes its task's value here.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eval_horizon: Option<usize>,
}

/// How an estimate asks its queries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Estimation {
    /// Every rollout is asked about (estimateProbability as the paper states it).
    Fixed,
    /// Wald's sequential probability ratio test, truncated at `estimation_queries`: the
    /// rollouts (already run) are asked about one at a time, and the questions stop as soon as
    /// the test decides "below" or "above" the success threshold (`Sprt`).
    Sequential,
    /// No estimation and no teacher queries (the paper's RCE baseline, on a one-edge ILG): each
    /// interval's snapshot becomes the final policy with horizon `episode_length`, the
    /// intervals limit and the early stop do not apply, and the run spends its whole budget.
    #[serde(rename = "none")]
    NoQueries,
}

impl Estimation {
    /// Whether intervals are estimated with teacher queries.
    pub fn asks(self) -> bool {
        self != Estimation::NoQueries
    }
}

/// Wald's SPRT of H0: p = p0 against H1: p = p1 (p0 < p1) on Bernoulli outcomes, with error
/// rates α (deciding H1 under p0) and β (deciding H0 under p1): after s successes and f
/// failures, the log-likelihood ratio s·ln(p1/p0) + f·ln((1−p1)/(1−p0)) is compared with
/// ln(β/(1−α)) and ln((1−β)/α) (Wald's bounds, which keep the errors at most about α and β).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sprt {
    win: f64,
    loss: f64,
    lower: f64,
    upper: f64,
}

impl Sprt {
    /// The test of the planner's settings: p0, p1 = threshold ∓ margin (kept inside
    /// [0.001, 0.999]), α = β = `sequential_error`.
    pub fn new(cfg: &PlannerConfig) -> Sprt {
        let t = cfg.success_threshold;
        let p0 = (t - cfg.sequential_margin).clamp(1e-3, 1.0 - 2e-3);
        let p1 = (t + cfg.sequential_margin).clamp(p0 + 1e-3, 1.0 - 1e-3);
        let a = cfg.sequential_error;
        Sprt {
            win: (p1 / p0).ln(),
            loss: ((1.0 - p1) / (1.0 - p0)).ln(),
            lower: (a / (1.0 - a)).ln(),
            upper: ((1.0 - a) / a).ln(),
        }
    }

    /// Whether `successes` of `asked` outcomes decide the test (either way).
    pub fn decided(&self, successes: usize, asked: usize) -> bool {
        let llr = successes as f64 * self.win + (asked - successes) as f64 * self.loss;
        llr <= self.lower || llr >= self.upper
    }
}

/// The longest evaluation rollout a task may ask for (`eval_horizon`).
pub const MAX_EVAL_HORIZON: usize = 10_000_000;

impl PlannerConfig {
    /// The evaluation horizon of a task whose shortest source→final route has `route_edges`
    /// edges: `eval_horizon` if set, else route edges × (episode_length + horizon_slack), the
    /// longest a path policy along that route can run (each edge's horizon is at most its
    /// latest entry step, ≤ episode_length, + slack).
    pub fn eval_horizon_for(&self, route_edges: usize) -> usize {
        self.eval_horizon.unwrap_or_else(|| {
            route_edges
                .saturating_mul(self.episode_length.saturating_add(self.horizon_slack))
                .min(MAX_EVAL_HORIZON)
        })
    }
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
            estimation: Estimation::Fixed,
            sequential_margin: 0.1,
            sequential_error: 0.05,
            eval_horizon: None,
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
        positive("eval_horizon", self.eval_horizon.unwrap_or(1) as u64);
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
            (
                "eval_horizon",
                self.eval_horizon.unwrap_or(1) as u64,
                MAX_EVAL_HORIZON as u64,
            ),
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
        let m = self.sequential_margin;
        if !(m > 0.0 && m < 0.5) {
            bad.push((
                "sequential_margin",
                format!("`sequential_margin` must be in (0, 0.5), got {m}"),
            ));
        }
        let e = self.sequential_error;
        if !(e > 0.0 && e < 0.5) {
            bad.push((
                "sequential_error",
                format!("`sequential_error` must be in (0, 0.5), got {e}"),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Exactly (by dynamic programming over (asked, successes)): the probability that an
    /// estimate of a policy of true success rate `p` lands at or above the threshold, and the
    /// expected number of questions, for `cfg`'s estimation.
    pub(crate) fn operating(cfg: &PlannerConfig, p: f64) -> (f64, f64) {
        let n = cfg.estimation_queries;
        let sprt = (cfg.estimation == Estimation::Sequential).then(|| Sprt::new(cfg));
        // live[s]: probability of having s successes after k questions and not having stopped.
        let mut live = vec![0.0; n + 1];
        live[0] = 1.0;
        let (mut above, mut questions) = (0.0, 0.0);
        for k in 1..=n {
            let mut next = vec![0.0; n + 1];
            for s in 0..k {
                next[s] += live[s] * (1.0 - p);
                next[s + 1] += live[s] * p;
            }
            for (s, q) in next.iter_mut().enumerate() {
                if *q == 0.0 {
                    continue;
                }
                let stop = k == n || sprt.is_some_and(|t| t.decided(s, k));
                if stop {
                    questions += *q * k as f64;
                    if s as f64 / k as f64 >= cfg.success_threshold {
                        above += *q;
                    }
                    *q = 0.0;
                }
            }
            live = next;
        }
        (above, questions)
    }

    #[test]
    fn the_sequential_test_asks_less_and_errs_no_more_than_thirty_questions() {
        let fixed = PlannerConfig::default();
        let seq = PlannerConfig {
            estimation: Estimation::Sequential,
            ..PlannerConfig::default()
        };
        let t = seq.success_threshold;
        for i in 0..=20 {
            let p = i as f64 / 20.0;
            let (fa, fq) = operating(&fixed, p);
            let (sa, sq) = operating(&seq, p);
            assert!((fq - 30.0).abs() < 1e-9);
            // The wrong side's probability: landing above when p < t, below when p > t.
            let (ferr, serr) = if p < t {
                (fa, sa)
            } else {
                (1.0 - fa, 1.0 - sa)
            };
            println!(
                "p {p:.2}: fixed error {ferr:.4}, sequential error {serr:.4}, questions {sq:.1}"
            );
            // Below the margin the sequential estimate errs about as rarely as the fixed one
            // (at p = 0.7: 0.151 vs 0.160); above it a little more often (at p = 0.9: 0.038
            // vs 0.026). No test that stops by 30 questions can beat the fixed one at both
            // points: for its size, the fixed test is the most powerful (Neyman–Pearson).
            if p <= t - seq.sequential_margin + 1e-9 {
                assert!(serr <= ferr + 1e-3, "p {p}: {serr} vs {ferr}");
            }
            if p >= t + seq.sequential_margin - 1e-9 {
                assert!(serr <= ferr + 0.015, "p {p}: {serr} vs {ferr}");
            }
        }
        // Policies far from the threshold, the usual case (App. B), need few questions.
        assert!(operating(&seq, 0.0).1 <= 3.0 + 1e-9);
        assert!(operating(&seq, 1.0).1 <= 12.0 + 1e-9);
    }
}
