//! The validated landmark graph `(U, E, u0)` with its finals, plus the graph facts the planner
//! and `ilg check` need: distances to a final, source→final paths, the diameter.

use serde::Serialize;
use std::collections::VecDeque;

use super::landmark::Landmark;

/// Index of a vertex in [`Ilg::vertices`].
pub type VertexId = usize;
/// Index of an edge in [`Ilg::edges`]; the order of the spec file, which is the planner's
/// tie-break order (`planner.md` §3.6).
pub type EdgeId = usize;

/// One landmark of the ILG.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Vertex {
    /// The name the spec file gives it.
    pub name: String,
    /// Its definition for a simulated teacher, if the file gives one (the learner never sees it).
    pub landmark: Option<Landmark>,
    /// A file of the user's own illustrations of it (`illustrations = "FILE"`, resolved against
    /// the task file's folder), which the simulated box teacher hands out instead of exploring.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub illustrations: Option<std::path::PathBuf>,
    /// The file holds env states, not observations (`illustration_states = "FILE"`): the
    /// teacher puts the env in each and hands out the observation there.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub illustrations_are_states: bool,
}

/// A directed edge: a sub-task from one landmark to the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Edge {
    /// Source vertex.
    pub from: VertexId,
    /// Target vertex.
    pub to: VertexId,
}

/// The most vertices a task's ILG may have (a teacher illustrates each landmark by hand).
pub const MAX_VERTICES: usize = 10_000;
/// The most edges.
pub const MAX_EDGES: usize = 100_000;
/// Above this many vertices the diameter (one BFS per vertex) is not computed.
pub const DIAMETER_VERTICES: usize = 2_000;

/// A validated Illustrated Landmark Graph: every name resolved, no self-loops, at least one
/// final reachable from the source.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ilg {
    /// All vertices, in file order.
    pub vertices: Vec<Vertex>,
    /// All edges, in file order.
    pub edges: Vec<Edge>,
    /// The source landmark u0 (the reset distribution).
    pub source: VertexId,
    /// The final landmarks: named in the file, or else the sinks.
    pub finals: Vec<VertexId>,
    /// Least number of edges from each vertex to a final; `None` if no final is reachable.
    #[serde(skip)]
    dist_to_final: Vec<Option<usize>>,
}

impl Ilg {
    /// Builds the graph from resolved parts and precomputes distances to a final.
    pub(crate) fn new(
        vertices: Vec<Vertex>,
        edges: Vec<Edge>,
        source: VertexId,
        finals: Vec<VertexId>,
    ) -> Self {
        let mut g = Ilg {
            vertices,
            edges,
            source,
            finals,
            dist_to_final: Vec::new(),
        };
        g.dist_to_final = g.bfs(&g.finals, true);
        g
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// True if the graph has no vertices (never for a validated graph).
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// The vertex called `name`.
    pub fn vertex_id(&self, name: &str) -> Option<VertexId> {
        self.vertices.iter().position(|v| v.name == name)
    }

    /// The edge `from → to`, by names.
    pub fn edge_id(&self, from: &str, to: &str) -> Option<EdgeId> {
        let (f, t) = (self.vertex_id(from)?, self.vertex_id(to)?);
        self.edges.iter().position(|e| e.from == f && e.to == t)
    }

    /// The name of vertex `v`.
    pub fn name(&self, v: VertexId) -> &str {
        &self.vertices[v].name
    }

    /// `u -> v` with the vertices' names.
    pub fn edge_label(&self, e: EdgeId) -> String {
        let Edge { from, to } = self.edges[e];
        format!("{} -> {}", self.name(from), self.name(to))
    }

    /// True if `v` is a final landmark.
    pub fn is_final(&self, v: VertexId) -> bool {
        self.finals.contains(&v)
    }

    /// Least number of edges from `v` to any final (0 for a final), `None` if none is reachable.
    pub fn dist_to_final(&self, v: VertexId) -> Option<usize> {
        self.dist_to_final[v]
    }

    /// Edges leaving `u`, in file order.
    pub fn out_edges(&self, u: VertexId) -> impl Iterator<Item = EdgeId> + '_ {
        (0..self.edges.len()).filter(move |&e| self.edges[e].from == u)
    }

    /// Edges entering `v`, in file order.
    pub fn in_edges(&self, v: VertexId) -> impl Iterator<Item = EdgeId> + '_ {
        (0..self.edges.len()).filter(move |&e| self.edges[e].to == v)
    }

    /// Breadth-first distances (in edges) from `starts`; along edges, or against them if `reverse`.
    fn bfs(&self, starts: &[VertexId], reverse: bool) -> Vec<Option<usize>> {
        let n = self.vertices.len();
        // Adjacency once, so the search is O(V + E).
        let mut adj: Vec<Vec<VertexId>> = vec![Vec::new(); n];
        for e in &self.edges {
            let (a, b) = if reverse {
                (e.to, e.from)
            } else {
                (e.from, e.to)
            };
            adj[a].push(b);
        }
        let mut dist = vec![None; n];
        let mut queue = VecDeque::new();
        for &s in starts {
            dist[s] = Some(0);
            queue.push_back(s);
        }
        while let Some(x) = queue.pop_front() {
            let d = dist[x].expect("invariant: queued vertices have a distance");
            for &b in &adj[x] {
                if dist[b].is_none() {
                    dist[b] = Some(d + 1);
                    queue.push_back(b);
                }
            }
        }
        dist
    }

    /// Finals reachable from the source.
    pub fn reachable_finals(&self) -> Vec<VertexId> {
        let d = self.bfs(&[self.source], false);
        self.finals
            .iter()
            .copied()
            .filter(|&f| d[f].is_some())
            .collect()
    }

    /// A shortest source→final path (fewest edges; ties by file order of edges), as vertices.
    pub fn shortest_path_to_final(&self) -> Option<Vec<VertexId>> {
        let mut parent: Vec<Option<VertexId>> = vec![None; self.vertices.len()];
        let mut seen = vec![false; self.vertices.len()];
        let mut queue = VecDeque::from([self.source]);
        seen[self.source] = true;
        while let Some(u) = queue.pop_front() {
            if self.is_final(u) {
                let mut path = vec![u];
                while let Some(p) = parent[*path.last().expect("non-empty")] {
                    path.push(p);
                }
                path.reverse();
                return Some(path);
            }
            for e in self.out_edges(u) {
                let v = self.edges[e].to;
                if !seen[v] {
                    seen[v] = true;
                    parent[v] = Some(u);
                    queue.push_back(v);
                }
            }
        }
        None
    }

    /// The diameter: the longest shortest path (in edges) between any two vertices where the
    /// second is reachable from the first (Appendix B uses it to bound exploitation_bonus).
    /// One BFS per vertex: O(V·(V + E)).
    pub fn diameter(&self) -> usize {
        (0..self.vertices.len())
            .flat_map(|s| self.bfs(&[s], false))
            .flatten()
            .max()
            .unwrap_or(0)
    }

    /// Simple source→final paths as vertex sequences, at most `limit` of them, and whether
    /// there were more.
    pub fn source_final_paths(&self, limit: usize) -> (Vec<Vec<VertexId>>, bool) {
        let mut out = Vec::new();
        let mut more = false;
        let mut path = vec![self.source];
        let mut on_path = vec![false; self.vertices.len()];
        on_path[self.source] = true;
        self.dfs_paths(&mut path, &mut on_path, limit, &mut out, &mut more);
        (out, more)
    }

    fn dfs_paths(
        &self,
        path: &mut Vec<VertexId>,
        on_path: &mut [bool],
        limit: usize,
        out: &mut Vec<Vec<VertexId>>,
        more: &mut bool,
    ) {
        let u = *path.last().expect("invariant: path holds the source");
        if self.is_final(u) {
            if out.len() == limit {
                *more = true;
                return;
            }
            out.push(path.clone());
        }
        for e in self.out_edges(u) {
            if *more {
                return;
            }
            let v = self.edges[e].to;
            // A path may continue through a final (explicit finals can have out-edges) but
            // never revisits a vertex, and never goes on past a path to a final it counts.
            if !on_path[v] && self.dist_to_final[v].is_some() {
                on_path[v] = true;
                path.push(v);
                self.dfs_paths(path, on_path, limit, out, more);
                path.pop();
                on_path[v] = false;
            }
        }
    }
}
