//! The surface stage: a triangle surface (the boundary of the shape), its readers and
//! validation.
//!
//! Input: bytes or a file (OFF, OBJ, STL, PLY). Output: a validated [`TriangleSurface`], used
//! to extract a skeleton (`extract`) and as a fit target (`fit::SurfaceTarget`).

pub mod read;
mod validate;

pub use read::{
    SurfaceError, SurfaceFormat, SurfaceReadOptions, UnknownSurfaceFormat, parse_raw,
    parse_surface, read_surface, read_surface_as,
};
pub use validate::{
    AREA_TOLERANCE, Degeneracy, Place, RawFace, RawSurface, SurfaceTopology, SurfaceWarning,
    component_labels, components, topology, validate,
};

use glam::DVec3;

/// A triangle surface: vertex positions and triangles indexing them (counter-clockwise seen
/// from outside after validation).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TriangleSurface {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Triangles, as three vertex indices each.
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleSurface {
    /// The length of the diagonal of the axis-aligned bounding box (0 when empty).
    pub fn bbox_diagonal(&self) -> f64 {
        let Some(&first) = self.positions.first() else {
            return 0.0;
        };
        let (lo, hi) = self
            .positions
            .iter()
            .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        (hi - lo).length()
    }

    /// The signed volume enclosed (positive when the triangles face outward; meaningful for
    /// closed surfaces).
    pub fn signed_volume(&self) -> f64 {
        let Some(&o) = self.positions.first() else {
            return 0.0;
        };
        // About a vertex rather than the origin, for accuracy far from it.
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| self.positions[v as usize] - o);
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0
    }
}
