//! The summary `ilg check` prints: vertices, edges, source→final paths, diameter.

use super::Task;
use crate::env::config::{EnvSpec, MazeLayout};

/// How many source→final paths the summary lists by name before it only counts.
const LISTED_PATHS: usize = 8;
/// How many paths are counted at most.
const COUNTED_PATHS: usize = 100_000;

impl Task {
    /// A human summary of the task, several lines.
    pub fn summary(&self) -> String {
        let g = &self.ilg;
        let mut s = self.name.to_string();
        if !self.description.is_empty() {
            s += &format!(": {}", self.description);
        }
        s += "\n";
        let env = match &self.env {
            None => "none (dry runs only)".to_string(),
            Some(EnvSpec::PointMaze(m)) => {
                let layout = match &m.layout {
                    MazeLayout::Diagonal(n) => format!("diagonal {n}x{n} rooms"),
                    MazeLayout::RoomGrid(n) => format!("room grid {n}x{n}"),
                    MazeLayout::Map(rows) => format!(
                        "text map {}x{} cells",
                        rows.len(),
                        rows.first().map_or(0, |r| r.chars().count())
                    ),
                };
                let s = m.maze_size_scaling;
                let shape = if matches!(m.layout, MazeLayout::Map(_)) {
                    String::new()
                } else {
                    format!(
                        ", rooms {} cells = {:.2} m open, doors {} cells = {:.2} m",
                        m.room_cells,
                        m.room_cells as f64 * s,
                        m.door_cells,
                        m.door_cells as f64 * s
                    )
                };
                format!("point-maze ({layout}, {s} m per cell{shape})")
            }
            Some(EnvSpec::RobosuiteStack(st)) => {
                format!(
                    "robosuite-stack (outward_view {}, {} demonstrator, cube yaw in [0, {:.4}) rad)",
                    st.outward_view,
                    st.demonstrator.name(),
                    st.yaw_range
                )
            }
            Some(EnvSpec::Gymnasium(g)) => {
                format!("gymnasium {} (through the Python bridge)", g.id)
            }
        };
        s += &format!("  env       {env}\n");
        let names: Vec<String> = (0..g.len())
            .map(|v| {
                let mut n = g.name(v).to_string();
                if v == g.source {
                    n += " (source)";
                }
                if g.is_final(v) {
                    n += " (final)";
                }
                n
            })
            .collect();
        s += &format!("  vertices  {}: {}\n", g.len(), listed(&names));
        let edges: Vec<String> = (0..g.edges.len()).map(|e| g.edge_label(e)).collect();
        s += &format!("  edges     {}: {}\n", g.edges.len(), listed(&edges));
        let (paths, more) = g.source_final_paths(COUNTED_PATHS);
        let count = if more {
            format!("more than {COUNTED_PATHS}")
        } else {
            paths.len().to_string()
        };
        s += &format!("  paths     {count} source->final\n");
        for p in paths.iter().take(LISTED_PATHS) {
            let n: Vec<&str> = p.iter().map(|&v| g.name(v)).collect();
            s += &format!("            {}\n", n.join(" -> "));
        }
        if paths.len() > LISTED_PATHS {
            s += &format!("            ... and {} more\n", paths.len() - LISTED_PATHS);
        }
        let diameter = (g.len() <= crate::graph::DIAMETER_VERTICES).then(|| g.diameter());
        match diameter {
            Some(d) => s += &format!("  diameter  {d}\n"),
            None => {
                s += &format!(
                    "  diameter  not computed (more than {} vertices)\n",
                    crate::graph::DIAMETER_VERTICES
                )
            }
        }
        let p = &self.planner;
        s += &format!(
            "  planner   illustrations {}, episode_length {}, interval_length {}, intervals_limit {}, \
             success_threshold {}, estimation_queries {}{}, budget_steps {}\n",
            p.illustration_count,
            p.episode_length,
            p.interval_length,
            p.intervals_limit,
            p.success_threshold,
            p.estimation_queries,
            match p.estimation {
                crate::planner::Estimation::Fixed => String::new(),
                crate::planner::Estimation::NoQueries =>
                    " (estimation none: no queries, the whole budget is spent)".into(),
                crate::planner::Estimation::Sequential => format!(
                    " (sequential: SPRT, margin {}, error {})",
                    p.sequential_margin, p.sequential_error
                ),
            },
            p.budget_steps
        );
        if let Some(d) = diameter
            && p.exploitation_bonus
                <= p.intervals_limit as f64 + d as f64 * p.edge_extension_penalty
        {
            let bound = p.intervals_limit as f64 + d as f64 * p.edge_extension_penalty;
            s += &format!(
                "  note      exploitation_bonus {} is not above intervals_limit + diameter * \
                 edge_extension_penalty = {bound}, Appendix B's advice for a strictly best-first \
                 search (the paper's own Table 3 value, 101, is not either)\n",
                p.exploitation_bonus
            );
        }
        s
    }
}

/// How many vertex or edge names a summary lists before counting the rest.
const LISTED_NAMES: usize = 40;

/// `items` joined with commas, the ones past [`LISTED_NAMES`] counted instead of listed.
fn listed(items: &[String]) -> String {
    let shown = items[..items.len().min(LISTED_NAMES)].join(", ");
    match items.len().checked_sub(LISTED_NAMES) {
        Some(rest) if rest > 0 => format!("{shown}, … and {rest} more"),
        _ => shown,
    }
}
