//! ILG task files: TOML → raw serde types → validated [`Task`]. Every problem is a
//! [`Diagnostic`] naming the file, line, column and the offending name or field.
//!
//! The ILG part has a fixed shape that users and tools rely on:
//! ```toml
//! [ilg]
//! source = "S"
//! finals = ["G"]          # optional: defaults to the sinks
//! [[ilg.vertex]]
//! name = "S"
//! landmark = { room = [2, 0] }   # optional, env-specific, read only by simulated teachers
//! [[ilg.edge]]            # the order of edges is the planner's tie-break order
//! from = "S"
//! to = "1"
//! ```

mod builtin;
mod check;
mod describe;
pub mod overrides;

pub use overrides::{Override, OverrideError};

pub use builtin::{BUILTIN, builtin};

use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

use crate::diag::{Diagnostic, SpecErrors};
use crate::env::config::EnvSpec;
use crate::graph::{Edge, Ilg, Landmark, Vertex, VertexId};
use crate::learn::config::RceConfig;
use crate::planner::PlannerConfig;

/// A validated task: environment, ILG, and the planner's and learner's parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Task {
    /// The task's name (e.g. "DiagonalMaze3x3").
    pub name: String,
    /// One line for people.
    pub description: String,
    /// The environment, if the task names one (a dry run needs none).
    pub env: Option<EnvSpec>,
    /// The landmark graph.
    pub ilg: Ilg,
    /// ILG-Learn's parameters.
    pub planner: PlannerConfig,
    /// The edge learner's parameters.
    pub learner: RceConfig,
    /// Advice that is not an error (e.g. Appendix B's bound on exploitation_bonus).
    #[serde(skip)]
    pub warnings: Vec<Diagnostic>,
}

/// Why a task file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read (or is not a regular file, or is too large).
    #[error("{0}")]
    Read(String),
    /// Neither a file nor a built-in task.
    #[error("no task file or built-in task \"{name}\" (built-in: {known})")]
    Unknown {
        /// What was asked for.
        name: String,
        /// The built-in names.
        known: String,
    },
    /// The file was read but is not a valid task.
    #[error("{0}")]
    Invalid(#[from] SpecErrors),
}

/// Why `illustrations = "FILE"` cannot stand in a task of `env`, if it cannot: only the
/// Gymnasium box teacher reads such files (the maze and Stack teachers make their own), and the
/// file's extension names its format.
fn illustrations_file_error(file: &str, env: Option<&EnvSpec>) -> Option<String> {
    if !matches!(env, Some(EnvSpec::Gymnasium(_))) {
        return Some(
            "an illustrations file is read by the Gymnasium box teacher; point-maze and Stack \
             teachers make their own illustrations"
                .into(),
        );
    }
    let ext = Path::new(file)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("csv" | "jsonl" | "npy") => None,
        _ => Some(format!(
            "\"{file}\": give a .csv, .jsonl or .npy file (one observation per row)"
        )),
    }
}

/// The largest task (or sweep) file read, in bytes: a task file is a page of TOML; anything
/// near this is a mistake (a log or a data file named by accident).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// The text of the task or sweep file at `path`: a regular file (not a FIFO or a device, which
/// could block forever) of at most [`MAX_FILE_BYTES`], in UTF-8. The error names the file.
pub fn read_task_text(path: &Path) -> Result<String, String> {
    let fail = |what: String| format!("cannot read {}: {what}", path.display());
    let bytes = crate::diag::read_bounded(path, MAX_FILE_BYTES, "a task file").map_err(fail)?;
    String::from_utf8(bytes).map_err(|e| fail(format!("not UTF-8 ({e})")))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskRaw {
    name: String,
    #[serde(default)]
    description: String,
    env: Option<Spanned<EnvSpec>>,
    ilg: IlgRaw,
    #[serde(default)]
    planner: PlannerConfig,
    #[serde(default)]
    learner: RceConfig,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IlgRaw {
    source: Spanned<String>,
    finals: Option<Spanned<Vec<Spanned<String>>>>,
    #[serde(rename = "vertex", default)]
    vertices: Vec<VertexRaw>,
    #[serde(rename = "edge", default)]
    edges: Vec<EdgeRaw>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VertexRaw {
    name: Spanned<String>,
    landmark: Option<Spanned<Landmark>>,
    illustrations: Option<Spanned<String>>,
    illustration_states: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EdgeRaw {
    from: Spanned<String>,
    to: Spanned<String>,
}

impl Task {
    /// Reads and validates the task file at `path`.
    pub fn from_file(path: &Path) -> Result<Task, LoadError> {
        let source = read_task_text(path).map_err(LoadError::Read)?;
        Ok(Task::parse(path, &source)?)
    }

    /// The text of a task by built-in name or path, with the path used in messages.
    pub fn resolve_text(name_or_path: &str) -> Result<(PathBuf, String), LoadError> {
        let path = Path::new(name_or_path);
        if !path.exists() && !name_or_path.ends_with(".toml") {
            if let Some((name, text)) = builtin(name_or_path) {
                return Ok((
                    PathBuf::from(format!("<built-in {name}>")),
                    text.to_string(),
                ));
            }
            return Err(LoadError::Unknown {
                name: name_or_path.to_string(),
                known: BUILTIN
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let text = read_task_text(path).map_err(LoadError::Read)?;
        Ok((path.to_path_buf(), text))
    }

    /// Applies `section.key=value` to the `planner` or `learner` settings (`overrides.rs`) and
    /// re-checks the section's ranges.
    pub fn apply_override(&mut self, text: &str) -> Result<(), OverrideError> {
        let o = Override::parse(text)?;
        let bad = match o.section.as_str() {
            "planner" => {
                o.set(&mut self.planner)?;
                self.planner.check()
            }
            "learner" => {
                o.set(&mut self.learner)?;
                self.learner.check()
            }
            _ => {
                return Err(OverrideError::UnknownSection {
                    text: text.to_string(),
                    known: "planner.<key> or learner.<key>".into(),
                });
            }
        };
        let graph = unestimated_graph_error(&self.planner, &self.ilg);
        match bad.into_iter().map(|(_, msg)| msg).chain(graph).next() {
            Some(msg) => Err(o.invalid(msg)),
            None => Ok(()),
        }
    }

    /// Loads a task by built-in name (see [`BUILTIN`]) or by path to a task file. A name that
    /// is an existing file, or ends in `.toml`, is a path.
    pub fn resolve(name_or_path: &str) -> Result<Task, LoadError> {
        let (path, text) = Task::resolve_text(name_or_path)?;
        Ok(Task::parse(&path, &text)?)
    }

    /// Validates `source`, the text of the task file `file` (used in messages only).
    pub fn parse(file: &Path, source: &str) -> Result<Task, SpecErrors> {
        let at = |span: Option<Range<usize>>, msg: String| Diagnostic::new(file, source, span, msg);
        let raw: TaskRaw = toml::from_str(source)
            .map_err(|e| SpecErrors(vec![at(e.span(), e.message().trim_end().to_string())]))?;
        let mut errors = Vec::new();

        // Sizes first: a graph past these is an input error, not a job (and one error, not
        // one per vertex).
        let (nv, ne) = (raw.ilg.vertices.len(), raw.ilg.edges.len());
        if nv > crate::graph::MAX_VERTICES || ne > crate::graph::MAX_EDGES {
            return Err(SpecErrors(vec![at(
                Some(raw.ilg.source.span()),
                format!(
                    "the ILG has {nv} vertices and {ne} edges: at most {} vertices and {} edges",
                    crate::graph::MAX_VERTICES,
                    crate::graph::MAX_EDGES
                ),
            )]));
        }

        // Vertices: unique names.
        let mut index: HashMap<&str, VertexId> = HashMap::new();
        let mut vertices = Vec::new();
        for v in &raw.ilg.vertices {
            let name = v.name.get_ref().as_str();
            if name.trim().is_empty() {
                errors.push(at(Some(v.name.span()), "vertex name is empty".into()));
            }
            if let Some(&first) = index.get(name) {
                let first_line = at(Some(raw.ilg.vertices[first].name.span()), String::new()).line;
                errors.push(at(
                    Some(v.name.span()),
                    format!(
                        "duplicate vertex \"{name}\" (first defined on line {})",
                        first_line.unwrap_or(0)
                    ),
                ));
                continue;
            }
            index.insert(name, vertices.len());
            if let (Some(_), Some(st)) = (&v.illustrations, &v.illustration_states) {
                errors.push(at(
                    Some(st.span()),
                    format!(
                        "vertex \"{name}\" has both `illustrations` and `illustration_states`: give one"
                    ),
                ));
            }
            let illustrations_are_states = v.illustration_states.is_some();
            let given = v.illustrations.as_ref().or(v.illustration_states.as_ref());
            let illustrations = given.and_then(|f| {
                let why =
                    illustrations_file_error(f.get_ref(), raw.env.as_ref().map(|e| e.get_ref()));
                if let Some(msg) = why {
                    errors.push(at(
                        Some(f.span()),
                        format!("illustrations of vertex \"{name}\": {msg}"),
                    ));
                    return None;
                }
                // Relative to the task file's folder, as a user reads it.
                let base = file.parent().unwrap_or(Path::new(""));
                Some(base.join(f.get_ref()))
            });
            vertices.push(Vertex {
                name: name.to_string(),
                landmark: v.landmark.as_ref().map(|l| l.get_ref().clone()),
                illustrations,
                illustrations_are_states,
            });
        }
        if raw.ilg.vertices.is_empty() {
            errors.push(at(None, "the ILG has no vertices ([[ilg.vertex]])".into()));
        }
        let lookup = |s: &Spanned<String>, what: &str, errors: &mut Vec<Diagnostic>| {
            let id = index.get(s.get_ref().as_str()).copied();
            if id.is_none() {
                errors.push(at(
                    Some(s.span()),
                    format!("{what} names unknown vertex \"{}\"", s.get_ref()),
                ));
            }
            id
        };

        // Edges: known endpoints, no self-loops, no duplicates.
        let mut edges: Vec<Edge> = Vec::new();
        let mut edge_spans: Vec<Range<usize>> = Vec::new();
        for e in &raw.ilg.edges {
            let from = lookup(&e.from, "edge `from`", &mut errors);
            let to = lookup(&e.to, "edge `to`", &mut errors);
            let (Some(from), Some(to)) = (from, to) else {
                continue;
            };
            let span = e.from.span().start..e.to.span().end;
            if from == to {
                errors.push(at(
                    Some(e.to.span()),
                    format!("self-loop on vertex \"{}\"", e.from.get_ref()),
                ));
            } else if let Some(k) = edges.iter().position(|x| x.from == from && x.to == to) {
                let first_line = at(Some(edge_spans[k].clone()), String::new()).line;
                errors.push(at(
                    Some(e.to.span()),
                    format!(
                        "duplicate edge \"{}\" -> \"{}\" (first on line {})",
                        e.from.get_ref(),
                        e.to.get_ref(),
                        first_line.unwrap_or(0)
                    ),
                ));
            } else {
                edges.push(Edge { from, to });
                edge_spans.push(span);
            }
        }

        let source_id = lookup(&raw.ilg.source, "`source`", &mut errors);
        let finals: Vec<VertexId> = match &raw.ilg.finals {
            Some(list) => {
                if list.get_ref().is_empty() {
                    errors.push(at(
                        Some(list.span()),
                        "`finals` is empty: name at least one final vertex, or omit it to use the sinks".into(),
                    ));
                }
                let mut ids = Vec::new();
                for f in list.get_ref() {
                    if let Some(id) = lookup(f, "`finals`", &mut errors)
                        && !ids.contains(&id)
                    {
                        ids.push(id);
                    }
                }
                ids
            }
            None => (0..vertices.len())
                .filter(|&v| !edges.iter().any(|e| e.from == v))
                .collect(),
        };

        // The env section on its own, then (if it is usable) every landmark against it: a bad
        // map is reported once, not once per landmark.
        let mut env_ok = true;
        if let Some(env) = &raw.env
            && let Err(msg) = check::check_env(env.get_ref())
        {
            errors.push(at(Some(env.span()), format!("[env]: {msg}")));
            env_ok = false;
        }
        let env = raw.env.as_ref().map(|e| e.get_ref().clone());
        for v in &raw.ilg.vertices {
            if let (Some(lm), Some(env), true) = (&v.landmark, &env, env_ok)
                && let Err(msg) = check::check_landmark(env, lm.get_ref())
            {
                errors.push(at(
                    Some(lm.span()),
                    format!("landmark of vertex \"{}\": {msg}", v.name.get_ref()),
                ));
            }
        }

        // Parameters in range, each error at the offending key.
        let spans = toml::de::DeTable::parse(source).ok();
        let key_span = |section: &str, key: &str| {
            let root = spans.as_ref()?;
            let table = root.get_ref().get(section)?;
            match table.get_ref().get(key) {
                Some(v) => Some(v.span()),
                None => Some(table.span()),
            }
        };
        for (key, msg) in raw.planner.check() {
            errors.push(at(key_span("planner", key), format!("[planner] {msg}")));
        }
        for (key, msg) in raw.learner.check() {
            errors.push(at(key_span("learner", key), format!("[learner] {msg}")));
        }

        if !errors.is_empty() {
            return Err(SpecErrors(errors));
        }
        let source_id = source_id.expect("invariant: no errors means the source resolved");
        if finals.is_empty() {
            return Err(SpecErrors(vec![at(
                Some(raw.ilg.source.span()),
                "the ILG has no final vertex: every vertex has an out-edge, so name the finals with `finals = [...]`".into(),
            )]));
        }
        if finals.contains(&source_id) {
            return Err(SpecErrors(vec![at(
                Some(raw.ilg.source.span()),
                format!(
                    "the source \"{}\" is itself a final vertex: there is nothing to learn",
                    raw.ilg.source.get_ref()
                ),
            )]));
        }
        let ilg = Ilg::new(vertices, edges, source_id, finals);
        if ilg.reachable_finals().is_empty() {
            let names: Vec<String> = ilg
                .finals
                .iter()
                .map(|&f| format!("\"{}\"", ilg.name(f)))
                .collect();
            return Err(SpecErrors(vec![at(
                Some(raw.ilg.source.span()),
                format!(
                    "no final vertex ({}) is reachable from the source \"{}\"",
                    names.join(", "),
                    raw.ilg.source.get_ref()
                ),
            )]));
        }

        if let Some(msg) = unestimated_graph_error(&raw.planner, &ilg) {
            return Err(SpecErrors(vec![at(
                key_span("planner", "estimation"),
                format!("[planner] {msg}"),
            )]));
        }

        let mut warnings = Vec::new();
        for (v, raw_v) in ilg.vertices.iter().zip(&raw.ilg.vertices) {
            if v.landmark.is_none() && index[v.name.as_str()] != ilg.source && env.is_some() {
                warnings.push(at(
                    Some(raw_v.name.span()),
                    format!(
                        "vertex \"{}\" has no `landmark`: a simulated teacher cannot illustrate or judge it",
                        v.name
                    ),
                ));
            }
        }

        Ok(Task {
            name: raw.name,
            description: raw.description,
            env,
            ilg,
            planner: raw.planner,
            learner: raw.learner,
            warnings,
        })
    }
}

/// Why `estimation = "none"` cannot run on `ilg`: without estimates the planner cannot choose
/// between edges, so it is for one-edge ILGs, source → final (the plain RCE baseline).
fn unestimated_graph_error(planner: &PlannerConfig, ilg: &Ilg) -> Option<String> {
    (!planner.estimation.asks() && ilg.edges.len() != 1).then(|| {
        format!(
            "`estimation = \"none\"` (no teacher queries) needs an ILG of one edge, source → \
             final, as `ilg baseline rce` makes; this ILG has {} edges",
            ilg.edges.len()
        )
    })
}
