//! Reports on run directories of any kind: Markdown tables ([`table`]), learning curves and ILG
//! pictures ([`plot`]), maze pictures with trajectories ([`render`]), and the paper's reported
//! numbers to set beside them ([`paper`]).

/// A picture that could not be drawn (plotters' SVG backend failed).
#[derive(Debug, thiserror::Error)]
#[error("drawing {what}: {reason}")]
pub struct DrawError {
    /// The picture.
    pub what: &'static str,
    /// What the backend said.
    pub reason: String,
}

pub mod paper;
pub mod plot;
pub mod render;
pub mod table;
