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
    AREA_TOLERANCE, Degeneracy, MAX_COORDINATE, Place, RawFace, RawSurface, SurfaceTopology,
    SurfaceWarning, component_labels, components, topology, validate,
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
        crate::bounds::bbox_diagonal(&self.positions)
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

    /// The cube [lo, hi]³ as 12 outward triangles (two a face), vertex x + 2y + 4z: a shape
    /// with a known answer, for tests.
    pub fn cube(lo: f64, hi: f64) -> TriangleSurface {
        let positions = (0..8)
            .map(|i: u32| {
                let c = |bit: u32| if i >> bit & 1 == 1 { hi } else { lo };
                DVec3::new(c(0), c(1), c(2))
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = quads
            .iter()
            .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
            .collect();
        TriangleSurface {
            positions,
            triangles,
        }
    }

    /// A geodesic sphere: the icosahedron with each triangle split `subdivisions` times into
    /// four, vertices pushed onto the sphere; 20 × 4^subdivisions outward triangles. A shape
    /// with a known answer, for tests and benchmarks.
    pub fn icosphere(center: DVec3, radius: f64, subdivisions: u32) -> TriangleSurface {
        let g = (1.0 + 5f64.sqrt()) / 2.0;
        let mut unit: Vec<DVec3> = [
            [-1.0, g, 0.0],
            [1.0, g, 0.0],
            [-1.0, -g, 0.0],
            [1.0, -g, 0.0],
            [0.0, -1.0, g],
            [0.0, 1.0, g],
            [0.0, -1.0, -g],
            [0.0, 1.0, -g],
            [g, 0.0, -1.0],
            [g, 0.0, 1.0],
            [-g, 0.0, -1.0],
            [-g, 0.0, 1.0],
        ]
        .iter()
        .map(|p| DVec3::from_array(*p).normalize())
        .collect();
        let mut triangles: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..subdivisions {
            let mut midpoint = std::collections::HashMap::new();
            let mut mid = |a: u32, b: u32, unit: &mut Vec<DVec3>| -> u32 {
                *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    unit.push((unit[a as usize] + unit[b as usize]).normalize());
                    unit.len() as u32 - 1
                })
            };
            let mut next = Vec::with_capacity(triangles.len() * 4);
            for [a, b, c] in triangles {
                let (ab, bc, ca) = (
                    mid(a, b, &mut unit),
                    mid(b, c, &mut unit),
                    mid(c, a, &mut unit),
                );
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            triangles = next;
        }
        TriangleSurface {
            positions: unit.iter().map(|&u| center + u * radius).collect(),
            triangles,
        }
    }
}
