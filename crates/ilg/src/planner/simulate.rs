//! The dry run: a script gives each edge's path estimate interval by interval, and
//! [`ScriptRunner`] plays a learner that produces exactly those estimates, spending the steps
//! a real run would (interval_length edge steps, the prefix before each training episode, and
//! estimation_queries rollouts), so a user sees how the planner will spend effort on an ILG.
//!
//! ```toml
//! [[edge]]
//! from = "start"
//! to = "grasp A"
//! estimates = [0.0, 0.3, 0.86]   # one per interval; the last one repeats
//! entry_step = 40                # optional: latest successful entry step (sets the horizon)
//! ```
//! Edges the script does not name estimate 0.

use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

use super::{
    Budget, IntervalResult, IntervalRunner, PlanError, PlannerConfig, PlannerState, StepKind,
};
use crate::diag::{Diagnostic, SpecErrors};
use crate::graph::{EdgeId, Ilg};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptRaw {
    #[serde(rename = "edge", default)]
    edges: Vec<ScriptEdgeRaw>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptEdgeRaw {
    from: Spanned<String>,
    to: Spanned<String>,
    estimates: Spanned<Vec<f64>>,
    entry_step: Option<usize>,
}

/// Scripted estimates per edge of one ILG.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// Per edge: the estimate of each interval (the last repeats); empty means always 0.
    pub estimates: Vec<Vec<f64>>,
    /// Per edge: the latest successful entry step its estimations report.
    pub entry_step: Vec<Option<usize>>,
}

impl Script {
    /// Parses a script for `ilg`; errors name the file, line and the offending edge.
    pub fn parse(file: &Path, source: &str, ilg: &Ilg) -> Result<Script, SpecErrors> {
        let at = |span, msg| Diagnostic::new(file, source, Some(span), msg);
        let raw: ScriptRaw = toml::from_str(source).map_err(|e| {
            SpecErrors(vec![Diagnostic::new(
                file,
                source,
                e.span(),
                e.message().trim_end().to_string(),
            )])
        })?;
        let m = ilg.edges.len();
        let mut script = Script {
            estimates: vec![Vec::new(); m],
            entry_step: vec![None; m],
        };
        let mut seen = vec![false; m];
        let mut errors = Vec::new();
        for e in &raw.edges {
            let Some(id) = ilg.edge_id(e.from.get_ref(), e.to.get_ref()) else {
                errors.push(at(
                    e.from.span().start..e.to.span().end,
                    format!(
                        "the ILG has no edge \"{}\" -> \"{}\"",
                        e.from.get_ref(),
                        e.to.get_ref()
                    ),
                ));
                continue;
            };
            if seen[id] {
                errors.push(at(
                    e.to.span(),
                    format!("edge \"{}\" is scripted twice", ilg.edge_label(id)),
                ));
                continue;
            }
            seen[id] = true;
            let est = e.estimates.get_ref();
            if est.is_empty() || est.iter().any(|p| !(0.0..=1.0).contains(p)) {
                errors.push(at(
                    e.estimates.span(),
                    format!(
                        "estimates of \"{}\" must be a non-empty list of probabilities in [0, 1]",
                        ilg.edge_label(id)
                    ),
                ));
            }
            script.estimates[id] = est.clone();
            script.entry_step[id] = e.entry_step;
        }
        if errors.is_empty() {
            Ok(script)
        } else {
            Err(SpecErrors(errors))
        }
    }

    /// The scripted estimate of interval `k` (0-based) of `edge`.
    pub fn estimate(&self, edge: EdgeId, k: usize) -> f64 {
        let list = &self.estimates[edge];
        list.get(k).or(list.last()).copied().unwrap_or(0.0)
    }
}

/// An interval runner that replays a [`Script`].
#[derive(Debug, Clone)]
pub struct ScriptRunner {
    script: Script,
    /// horizon[π_v] of each vertex's adopted path policy.
    horizon: Vec<usize>,
}

impl ScriptRunner {
    /// A runner for `script` on `ilg`.
    pub fn new(ilg: &Ilg, script: Script) -> Self {
        ScriptRunner {
            script,
            horizon: vec![0; ilg.len()],
        }
    }
}

impl IntervalRunner for ScriptRunner {
    fn run_interval(
        &mut self,
        ilg: &Ilg,
        cfg: &PlannerConfig,
        state: &PlannerState,
        edge: EdgeId,
        budget: &mut Budget,
    ) -> Result<IntervalResult, PlanError> {
        let prefix = self.horizon[ilg.edges[edge].from] as u64;
        let before = budget.used;
        let mut left = cfg.interval_length;
        let mut spent = |kind, n| budget.take(kind, n) == n;
        let mut complete = true;
        // Training: episodes of (prefix, then up to episode_length edge steps).
        while left > 0 && complete {
            let n = left.min(cfg.episode_length as u64);
            complete = spent(StepKind::Prefix, prefix) && spent(StepKind::Edge, n);
            left -= n;
        }
        // Estimation only if all its rollouts fit: queries are the teacher's time.
        let cost = cfg.estimation_queries as u64 * (prefix + cfg.episode_length as u64);
        let estimate = if complete && budget.remaining() >= cost {
            budget.take(StepKind::Estimation, cost);
            Some(self.script.estimate(edge, state.intervals[edge] as usize))
        } else {
            None
        };
        let horizon = match (self.script.entry_step[edge], estimate) {
            (Some(t), Some(p)) if p > 0.0 => t + cfg.horizon_slack,
            _ => cfg.episode_length,
        };
        Ok(IntervalResult {
            estimate,
            horizon,
            steps: budget.used.since(&before),
        })
    }

    fn adopt(&mut self, ilg: &Ilg, edge: EdgeId, horizon: usize) {
        let e = ilg.edges[edge];
        self.horizon[e.to] = self.horizon[e.from] + horizon;
    }
}
