//! The planner's bookkeeping and `selectEdge` (Algorithm 2, Appendix A), with the ambiguities of
//! the printed pseudo-code resolved as in `reference/planner.md` §3. Pure: no env, no networks.

use serde::{Deserialize, Serialize};

use super::PlannerConfig;
use crate::graph::{EdgeId, Ilg, VertexId};

/// Everything Algorithm 1 and 2 keep between learning intervals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerState {
    /// reachProb per vertex: the best path estimate found to it (1 for the source).
    pub reach: Vec<f64>,
    /// The best known path (edges from the source) to each vertex, if any.
    pub path: Vec<Option<Vec<EdgeId>>>,
    /// intervalsElapsed per edge.
    pub intervals: Vec<u32>,
    /// bestSuccessProb per edge: the best estimate over its intervals.
    pub best_p: Vec<f64>,
    /// learnedEdges (frozen).
    pub learned: Vec<bool>,
    /// abandonedEdges.
    pub abandoned: Vec<bool>,
    /// exploredVertices.
    pub explored: Vec<bool>,
}

/// What `select_edge` decided, with the scores it compared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// The chosen edge.
    pub edge: EdgeId,
    /// Every frontier edge with its score, in spec order.
    pub scores: Vec<(EdgeId, f64)>,
}

impl PlannerState {
    /// Algorithm 1's initial state: reach 1 at the source, 0 elsewhere, all sets empty.
    pub fn new(ilg: &Ilg) -> Self {
        let (n, m) = (ilg.len(), ilg.edges.len());
        let mut s = PlannerState {
            reach: vec![0.0; n],
            path: vec![None; n],
            intervals: vec![0; m],
            best_p: vec![0.0; m],
            learned: vec![false; m],
            abandoned: vec![false; m],
            explored: vec![false; n],
        };
        s.reach[ilg.source] = 1.0;
        s.path[ilg.source] = Some(Vec::new());
        s.explored[ilg.source] = true;
        s
    }

    /// The final vertex with the highest reach (first in file order on ties) among those with
    /// a path: a path comes with an estimate above 0, or, without estimation (`none`), with
    /// the first interval of the edge into it.
    pub fn best_final(&self, ilg: &Ilg) -> Option<VertexId> {
        let mut best: Option<VertexId> = None;
        for &f in &ilg.finals {
            if self.path[f].is_some() && best.is_none_or(|b| self.reach[f] > self.reach[b]) {
                best = Some(f);
            }
        }
        best
    }

    /// The early stop of the paper's experiments: some final is reached better than
    /// success_threshold (`planner.md` §3, Termination).
    pub fn final_reached(&self, ilg: &Ilg, cfg: &PlannerConfig) -> Option<VertexId> {
        self.best_final(ilg)
            .filter(|&f| self.reach[f] > cfg.success_threshold)
    }

    /// Lines 13–17 of Algorithm 1 for one finished interval of `edge` with path estimate `p`.
    /// Returns true if the path through `edge` became the best known path to its target.
    pub fn record(&mut self, ilg: &Ilg, edge: EdgeId, p: f64) -> bool {
        let e = ilg.edges[edge];
        self.intervals[edge] += 1;
        self.best_p[edge] = self.best_p[edge].max(p);
        if p > self.reach[e.to] {
            self.reach[e.to] = p;
            let mut path = self.path[e.from]
                .clone()
                .expect("invariant: edges are only trained out of vertices with a path");
            path.push(edge);
            self.path[e.to] = Some(path);
            true
        } else {
            false
        }
    }

    /// An interval of `edge` that was not estimated (`estimation = "none"`): counted, and the
    /// path through `edge` becomes the path to its target with no estimate (reach stays as it
    /// was; 0 for a final).
    pub fn record_unestimated(&mut self, ilg: &Ilg, edge: EdgeId) {
        let e = ilg.edges[edge];
        self.intervals[edge] += 1;
        let mut path = self.path[e.from]
            .clone()
            .expect("invariant: edges are only trained out of vertices with a path");
        path.push(edge);
        self.path[e.to] = Some(path);
    }

    /// Updates the four sets and returns the frontier edge with the highest score, or `None`
    /// when the frontier is empty (Algorithm 2).
    pub fn select_edge(&mut self, ilg: &Ilg, cfg: &PlannerConfig) -> Option<Selection> {
        let m = ilg.edges.len();
        // 1–2. Frozen edges: at the interval limit, or estimated above the threshold. The
        // printed "∨" in the second rule is a typo (planner.md §3.2).
        // Without estimation (the plain RCE baseline) an edge trains until the budget is spent.
        for e in 0..m {
            let limit = self.intervals[e] >= cfg.intervals_limit && cfg.estimation.asks();
            if limit || self.best_p[e] > cfg.success_threshold {
                self.learned[e] = true;
            }
        }
        // 3–4, applied until neither changes anything, so that a vertex explored in this call
        // has its out-edges checked for abandonment before the frontier is formed.
        loop {
            let mut changed = false;
            // 3. Abandon (u,v) once u is explored (reach[u] final) and v is already reached at
            // least as well as any path through u could reach it (planner.md §3.3). If the best
            // path to v is the one through (u,v) itself (its estimate matched or beat its
            // prefix's), the edge is done, not abandoned: it is frozen as learned, so that v can
            // be explored by rule 4 (abandoning it would strand v when it is v's only way in).
            for (e, edge) in ilg.edges.iter().enumerate() {
                if !self.learned[e]
                    && !self.abandoned[e]
                    && self.explored[edge.from]
                    && self.reach[edge.to] >= self.reach[edge.from]
                {
                    let own = self.path[edge.to].as_ref().and_then(|p| p.last()) == Some(&e);
                    if own {
                        self.learned[e] = true;
                    } else {
                        self.abandoned[e] = true;
                    }
                    changed = true;
                }
            }
            // 4. v is explored once some in-edge is learned and every in-edge whose source is
            // explored is learned or abandoned: Dijkstra's rule, not the printed "every in-edge",
            // which stalls on graphs with cycles (planner.md §3.4). Explored vertices stay explored.
            for v in 0..ilg.len() {
                if self.explored[v] {
                    continue;
                }
                let mut some_learned = false;
                let mut all_settled = true;
                for e in ilg.in_edges(v) {
                    some_learned |= self.learned[e];
                    if self.explored[ilg.edges[e].from] && !self.learned[e] && !self.abandoned[e] {
                        all_settled = false;
                    }
                }
                if some_learned && all_settled {
                    self.explored[v] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        // 5. Frontier: out-edges of explored vertices, neither learned nor abandoned. An edge
        // into a vertex from which no final can be reached is never worth an interval.
        let frontier: Vec<EdgeId> = (0..m)
            .filter(|&e| {
                let edge = ilg.edges[e];
                self.explored[edge.from]
                    && !self.learned[e]
                    && !self.abandoned[e]
                    && ilg.dist_to_final(edge.to).is_some()
            })
            .collect();
        if frontier.is_empty() {
            return None;
        }
        // 6. Score (Appendix A.2) exactly as printed: best_ext is the best reach of the frontier's
        // TARGETS (using the sources instead breaks the Figure 4 trace, planner.md §3).
        let best_ext = frontier
            .iter()
            .map(|&e| self.reach[ilg.edges[e].to])
            .fold(f64::NEG_INFINITY, f64::max);
        let scores: Vec<(EdgeId, f64)> = frontier
            .iter()
            .map(|&e| (e, self.score(ilg, cfg, e, best_ext)))
            .collect();
        // Ties go to the edge that comes first in the spec file (the first maximum).
        let mut best = scores[0];
        for &s in &scores[1..] {
            if s.1 > best.1 {
                best = s;
            }
        }
        Some(Selection {
            edge: best.0,
            scores,
        })
    }

    fn score(&self, ilg: &Ilg, cfg: &PlannerConfig, e: EdgeId, best_ext: f64) -> f64 {
        let edge = ilg.edges[e];
        let incentive = if self.reach[edge.from] >= best_ext {
            cfg.exploitation_bonus
        } else {
            0.0
        };
        let dist = ilg
            .dist_to_final(edge.to)
            .expect("invariant: frontier targets can reach a final") as f64;
        incentive - self.intervals[e] as f64 - dist * cfg.edge_extension_penalty
    }
}
