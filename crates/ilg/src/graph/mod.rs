//! The ground floor: an Illustrated Landmark Graph ([`Ilg`]: vertices, edges, source, finals,
//! paths) and the landmark definitions its vertices carry ([`Landmark`]). Everything else may
//! use this; it uses nothing of the crate.

mod ilg;
mod landmark;

pub use ilg::{DIAMETER_VERTICES, Edge, EdgeId, Ilg, MAX_EDGES, MAX_VERTICES, Vertex, VertexId};
pub use landmark::{Cube, KeyBounds, Landmark, StackOrder, check_bounds, key_span, resolve_box};
