//! Refinement stages: global 1→8 subdivision and one padding layer over the boundary.
//!
//! Input: a conforming [`HexMesh`](crate::HexMesh) (typically the coarse mesh of
//! [`pipeline::mesh_skeleton`](crate::pipeline::mesh_skeleton)). Output: a new `HexMesh`, with
//! the same boundary topology (components, genus) and every boundary quad tagged.
//!
//! - [`subdivide`]: every hex into 8, `levels` times.
//! - [`pad`]: one layer of hexes over the boundary (wall, optionally caps), so that no hex has
//!   more than one face on the padded boundary; returns [`PadStats`].
//!
//! Both are pure functions, parallel with rayon, and deterministic.

mod numbering;
mod pad;
mod subdivide;

pub use pad::{MIN_FRACTION, PadOptions, PadStats, pad};
pub use subdivide::subdivide;
