//! The planner trace: one record per learning interval (chosen edge, every frontier score, the
//! estimate, reach, the sets), and its text form for `ilg plan` and run logs.

use serde::{Deserialize, Serialize};

use super::select::PlannerState;
use super::{PlanOutcome, StepCounts, StopReason};
use crate::graph::{EdgeId, Ilg, VertexId};

/// The planner's sets as they stood when an edge was selected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sets {
    /// learnedEdges.
    pub learned: Vec<EdgeId>,
    /// abandonedEdges.
    pub abandoned: Vec<EdgeId>,
    /// exploredVertices.
    pub explored: Vec<VertexId>,
}

impl Sets {
    pub(crate) fn of(s: &PlannerState) -> Self {
        let on = |v: &[bool]| (0..v.len()).filter(|&i| v[i]).collect();
        Sets {
            learned: on(&s.learned),
            abandoned: on(&s.abandoned),
            explored: on(&s.explored),
        }
    }
}

/// What happened in one learning interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntervalRecord {
    /// 1-based interval number.
    pub interval: usize,
    /// The edge trained.
    pub edge: EdgeId,
    /// Every frontier edge's score at selection, in spec order.
    pub scores: Vec<(EdgeId, f64)>,
    /// The path estimate (`None`: the budget ran out first).
    pub estimate: Option<f64>,
    /// Whether the path through this edge became its target's best path.
    pub improved: bool,
    /// The edge horizon this interval's estimation gave.
    pub horizon: usize,
    /// reachProb of every vertex after the interval.
    pub reach: Vec<f64>,
    /// The sets at selection.
    pub sets: Sets,
    /// Steps this interval spent.
    pub steps: StepCounts,
    /// Steps spent by the whole run up to the end of this interval.
    pub total_steps: u64,
}

/// Renders trace records and outcomes with vertex names.
pub struct TraceView<'a> {
    /// The graph the names come from.
    pub ilg: &'a Ilg,
}

impl TraceView<'_> {
    /// A record as text, several lines.
    pub fn record(&self, r: &IntervalRecord) -> String {
        let g = self.ilg;
        let mut s = String::new();
        let est = r
            .estimate
            .map_or("none (budget spent)".to_string(), |p| format!("{p:.3}"));
        s += &format!(
            "interval {:>3}  edge {}  estimate {}{}  horizon {}  steps {} (edge {}, prefix {}, estimation {})  total {}\n",
            r.interval,
            g.edge_label(r.edge),
            est,
            if r.improved { " (new best path)" } else { "" },
            r.horizon,
            r.steps.total(),
            r.steps.edge,
            r.steps.prefix,
            r.steps.estimation,
            r.total_steps
        );
        let scores: Vec<String> = r
            .scores
            .iter()
            .map(|(e, sc)| format!("{} = {}", g.edge_label(*e), fmt_num(*sc)))
            .collect();
        s += &format!("  scores    {}\n", scores.join(" | "));
        let reach: Vec<String> = (0..g.len())
            .map(|v| format!("{} {:.3}", g.name(v), r.reach[v]))
            .collect();
        s += &format!("  reach     {}\n", reach.join(", "));
        let edges = |es: &[EdgeId]| {
            let v: Vec<String> = es.iter().map(|&e| g.edge_label(e)).collect();
            format!("{{{}}}", v.join(", "))
        };
        let verts: Vec<&str> = r.sets.explored.iter().map(|&v| g.name(v)).collect();
        s += &format!(
            "  learned   {}\n  abandoned {}\n  explored  {{{}}}\n",
            edges(&r.sets.learned),
            edges(&r.sets.abandoned),
            verts.join(", ")
        );
        s
    }

    /// The outcome as text.
    pub fn outcome(&self, o: &PlanOutcome, cfg_threshold: f64) -> String {
        let g = self.ilg;
        let why = match &o.stop {
            StopReason::FinalReached { vertex, reach } => format!(
                "final \"{}\" reached with estimate {reach:.3} > success_threshold {cfg_threshold}",
                g.name(*vertex)
            ),
            StopReason::FrontierEmpty => "the frontier is empty".to_string(),
            StopReason::BudgetExhausted => "the step budget is spent".to_string(),
        };
        let mut s = format!(
            "stopped after {} intervals and {} env steps: {why}\n",
            o.intervals,
            o.steps.total()
        );
        match (&o.path, o.final_vertex) {
            (Some(path), Some(_)) => {
                let names: Vec<&str> = super::path_vertices(g, path)
                    .into_iter()
                    .map(|v| g.name(v))
                    .collect();
                s += &format!("path: {} (estimate {:.3})\n", names.join(" -> "), o.reach);
            }
            _ => s += "path: none (no final vertex was reached)\n",
        }
        s
    }
}

fn fmt_num(x: f64) -> String {
    if x.fract() == 0.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.3}")
    }
}
