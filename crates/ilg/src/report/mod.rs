//! Reports on run directories of any kind: Markdown tables ([`table`]), learning curves and ILG
//! pictures ([`plot`]), maze pictures with trajectories ([`render`]), and the paper's reported
//! numbers to set beside them ([`paper`]).

pub mod paper;
pub mod plot;
pub mod render;
pub mod table;
