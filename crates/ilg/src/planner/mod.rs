//! ILG-Learn's planner: Algorithm 1's loop over learning intervals, `selectEdge` (Algorithm 2),
//! sequencing (Algorithm 3) and estimation, as settled in `reference/planner.md`.
//!
//! The loop ([`Planner`]) knows nothing of networks or environments: each interval is carried
//! out by an [`IntervalRunner`] — [`EnvRunner`] trains an edge learner in an environment and
//! estimates with teacher queries; [`ScriptRunner`] replays scripted estimates (the dry run).

mod config;
mod env_runner;
mod policy;
mod select;
mod simulate;
mod trace;

pub use config::{Estimation, PlannerConfig, Sprt};
pub use env_runner::{EdgeLearner, EnvRunner, IntervalJob, LearnError, ProgressFn};
pub use policy::{PathPolicy, Policy, retain_rows};
pub use select::{PlannerState, Selection};
pub use simulate::{Script, ScriptRunner};
pub use trace::{IntervalRecord, TraceView};

use serde::{Deserialize, Serialize};

use crate::graph::{EdgeId, Ilg, VertexId};
use crate::teacher::TeacherError;

/// Environment steps by what they were spent on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StepCounts {
    /// Steps of the edge segment being trained (these make up intervalLength).
    pub edge: u64,
    /// Steps of the frozen prefix policy before each training episode.
    pub prefix: u64,
    /// Steps of estimation rollouts.
    pub estimation: u64,
}

impl StepCounts {
    /// All environment steps.
    pub fn total(&self) -> u64 {
        self.edge + self.prefix + self.estimation
    }
    /// The steps spent since `before` was taken.
    pub fn since(&self, before: &StepCounts) -> StepCounts {
        StepCounts {
            edge: self.edge - before.edge,
            prefix: self.prefix - before.prefix,
            estimation: self.estimation - before.estimation,
        }
    }
    /// Adds another count into this one.
    pub fn accumulate(&mut self, o: &StepCounts) {
        self.edge += o.edge;
        self.prefix += o.prefix;
        self.estimation += o.estimation;
    }
}

/// What kind of step is being spent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepKind {
    /// A step of the edge being trained.
    Edge,
    /// A step of a frozen prefix.
    Prefix,
    /// A step of an estimation rollout.
    Estimation,
}

/// The global environment-step budget (10M in the paper), counting every kind of step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Budget {
    /// Steps allowed in all.
    pub limit: u64,
    /// Steps spent so far.
    pub used: StepCounts,
}

impl Budget {
    /// A fresh budget of `limit` steps.
    pub fn new(limit: u64) -> Self {
        Budget {
            limit,
            used: StepCounts::default(),
        }
    }
    /// Steps left.
    pub fn remaining(&self) -> u64 {
        self.limit.saturating_sub(self.used.total())
    }
    /// Spends up to `n` steps of `kind`; returns how many could be spent.
    pub fn take(&mut self, kind: StepKind, n: u64) -> u64 {
        let n = n.min(self.remaining());
        match kind {
            StepKind::Edge => self.used.edge += n,
            StepKind::Prefix => self.used.prefix += n,
            StepKind::Estimation => self.used.estimation += n,
        }
        n
    }
}

/// What one learning interval produced.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalResult {
    /// The path estimate; `None` if the budget ran out before the interval could be estimated.
    pub estimate: Option<f64>,
    /// The edge's horizon from this estimation: latest successful entry step + slack, or
    /// episode_length if no rollout succeeded.
    pub horizon: usize,
    /// Steps this interval spent.
    pub steps: StepCounts,
}

/// Carries out learning intervals for the planner.
pub trait IntervalRunner {
    /// One learning interval on `edge` (Algorithm 1, lines 9–12): illustrations, training from
    /// the start states that the frozen policy of the edge's source reaches, estimation.
    fn run_interval(
        &mut self,
        ilg: &Ilg,
        cfg: &PlannerConfig,
        state: &PlannerState,
        edge: EdgeId,
        budget: &mut Budget,
    ) -> Result<IntervalResult, PlanError>;

    /// The interval just run on `edge` gave its target a better path: policy[v] becomes the
    /// source's policy sequenced with this interval's edge policy, with `horizon`.
    fn adopt(&mut self, ilg: &Ilg, edge: EdgeId, horizon: usize);
}

/// Why the planner stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum StopReason {
    /// A final vertex was reached better than success_threshold (early stop).
    FinalReached {
        /// The final vertex.
        vertex: VertexId,
        /// Its reach.
        reach: f64,
    },
    /// No frontier edge is left.
    FrontierEmpty,
    /// The global step budget is spent.
    BudgetExhausted,
}

/// Errors that end a planner run.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The teacher could not answer.
    #[error(transparent)]
    Teacher(#[from] TeacherError),
    /// The edge learner failed.
    #[error("learning edge {edge}: {source}")]
    Learn {
        /// `u -> v`.
        edge: String,
        /// What went wrong.
        source: LearnError,
    },
}

/// The result of a planner run: the best final, its path, and how it got there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanOutcome {
    /// Why the run stopped.
    pub stop: StopReason,
    /// The final vertex with the highest reach, if any was reached at all.
    pub final_vertex: Option<VertexId>,
    /// Its path from the source (edges).
    pub path: Option<Vec<EdgeId>>,
    /// Its reach (0 if none).
    pub reach: f64,
    /// Learning intervals run.
    pub intervals: usize,
    /// Environment steps spent.
    pub steps: StepCounts,
}

/// Algorithm 1 as a resumable state machine: call [`Planner::step`] until it returns `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Planner {
    /// Reach, paths, interval counts and the four sets.
    pub state: PlannerState,
    /// The global step budget.
    pub budget: Budget,
    /// One record per learning interval.
    pub trace: Vec<IntervalRecord>,
    /// Set once the run has stopped.
    pub stop: Option<StopReason>,
}

impl Planner {
    /// Algorithm 1's initial state for `ilg`.
    pub fn new(ilg: &Ilg, cfg: &PlannerConfig) -> Self {
        Planner {
            state: PlannerState::new(ilg),
            budget: Budget::new(cfg.budget_steps),
            trace: Vec::new(),
            stop: None,
        }
    }

    /// Checks a planner read back from a file against `ilg`: one entry per vertex and edge,
    /// ids in range, every path a chain of edges from the source, estimates in [0, 1]. A
    /// damaged checkpoint is an error here rather than an index panic later.
    pub fn check(&self, ilg: &Ilg) -> Result<(), String> {
        let (n, m) = (ilg.len(), ilg.edges.len());
        let s = &self.state;
        let lens = [
            ("reach", s.reach.len(), n),
            ("path", s.path.len(), n),
            ("explored", s.explored.len(), n),
            ("intervals", s.intervals.len(), m),
            ("best_p", s.best_p.len(), m),
            ("learned", s.learned.len(), m),
            ("abandoned", s.abandoned.len(), m),
        ];
        for (what, got, want) in lens {
            if got != want {
                return Err(format!(
                    "planner.{what} has {got} entries for a graph of {want}"
                ));
            }
        }
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        if let Some(x) = s.reach.iter().chain(&s.best_p).find(|&&x| !unit(x)) {
            return Err(format!("an estimate of {x}, outside [0, 1]"));
        }
        for (v, p) in s.path.iter().enumerate() {
            let Some(p) = p else { continue };
            let mut at = ilg.source;
            for &e in p {
                if e >= m || ilg.edges[e].from != at {
                    return Err(format!("the path to vertex {v} is not a chain of edges"));
                }
                at = ilg.edges[e].to;
            }
            if at != v {
                return Err(format!("the path to vertex {v} ends at vertex {at}"));
            }
        }
        for r in &self.trace {
            let edges = std::iter::once(r.edge)
                .chain(r.scores.iter().map(|s| s.0))
                .chain(r.sets.learned.iter().copied())
                .chain(r.sets.abandoned.iter().copied());
            let bad_vertex = r.sets.explored.iter().any(|&v| v >= n) || r.reach.len() != n;
            if edges.into_iter().any(|e| e >= m) || bad_vertex {
                return Err(format!(
                    "the record of interval {} names edges or vertices the graph lacks",
                    r.interval
                ));
            }
        }
        Ok(())
    }

    /// Runs one learning interval; returns its record, or `None` once the run has stopped
    /// (see [`Planner::stop`]).
    pub fn step<R: IntervalRunner>(
        &mut self,
        ilg: &Ilg,
        cfg: &PlannerConfig,
        runner: &mut R,
    ) -> Result<Option<&IntervalRecord>, PlanError> {
        if self.stop.is_some() {
            return Ok(None);
        }
        if let Some(stop) = self.should_stop(ilg, cfg) {
            self.stop = Some(stop);
            return Ok(None);
        }
        let Some(sel) = self.state.select_edge(ilg, cfg) else {
            self.stop = Some(StopReason::FrontierEmpty);
            return Ok(None);
        };
        let sets = trace::Sets::of(&self.state);
        let edge = sel.edge;
        let result = runner.run_interval(ilg, cfg, &self.state, edge, &mut self.budget)?;
        let improved = match result.estimate {
            Some(p) => {
                let improved = self.state.record(ilg, edge, p);
                if improved {
                    runner.adopt(ilg, edge, result.horizon);
                }
                improved
            }
            // Without queries every interval's snapshot is the policy (the plain RCE baseline).
            None if !cfg.estimation.asks() => {
                self.state.record_unestimated(ilg, edge);
                runner.adopt(ilg, edge, result.horizon);
                true
            }
            None => false,
        };
        self.trace.push(IntervalRecord {
            interval: self.trace.len() + 1,
            edge,
            scores: sel.scores,
            estimate: result.estimate,
            improved,
            horizon: result.horizon,
            reach: self.state.reach.clone(),
            sets,
            steps: result.steps,
            total_steps: self.budget.used.total(),
        });
        if result.estimate.is_none() && cfg.estimation.asks() {
            self.stop = Some(StopReason::BudgetExhausted);
        } else if let Some(stop) = self.should_stop(ilg, cfg) {
            self.stop = Some(stop);
        }
        Ok(self.trace.last())
    }

    /// Runs intervals until the planner stops.
    pub fn run<R: IntervalRunner>(
        &mut self,
        ilg: &Ilg,
        cfg: &PlannerConfig,
        runner: &mut R,
    ) -> Result<PlanOutcome, PlanError> {
        while self.step(ilg, cfg, runner)?.is_some() {}
        Ok(self.outcome(ilg))
    }

    /// The best final found so far (Algorithm 1's return value).
    pub fn outcome(&self, ilg: &Ilg) -> PlanOutcome {
        let final_vertex = self.state.best_final(ilg);
        PlanOutcome {
            stop: self.stop.clone().unwrap_or(StopReason::FrontierEmpty),
            final_vertex,
            path: final_vertex.and_then(|f| self.state.path[f].clone()),
            reach: final_vertex.map_or(0.0, |f| self.state.reach[f]),
            intervals: self.trace.len(),
            steps: self.budget.used,
        }
    }

    fn should_stop(&self, ilg: &Ilg, cfg: &PlannerConfig) -> Option<StopReason> {
        if let Some(f) = self.state.final_reached(ilg, cfg) {
            return Some(StopReason::FinalReached {
                vertex: f,
                reach: self.state.reach[f],
            });
        }
        if self.budget.remaining() == 0 {
            return Some(StopReason::BudgetExhausted);
        }
        None
    }
}

/// The vertices of `path` (edges from the source), starting with the source.
pub fn path_vertices(ilg: &Ilg, path: &[EdgeId]) -> Vec<VertexId> {
    let mut out = vec![ilg.source];
    out.extend(path.iter().map(|&e| ilg.edges[e].to));
    out
}
