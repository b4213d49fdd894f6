//! The sharp creases of a triangle surface (the rim of a flat end, the edge of a cut), where
//! the optimizer holds the wall vertices that lie on them.
//!
//! A wall vertex outside a convex rim is projected onto the rim itself (its closest point),
//! but the optimizer's corner measures prefer a rounded wall and slide it off again, onto one
//! of the two faces: the rim is then cut off by a chamfer that grows with every sweep (a
//! closed cylinder's, 0.32 of its radius, 3.75 % of its diagonal, with the padding laid before
//! the subdivision). Held where the fit put them, the vertices keep the rim (1.18 %).

use crate::surface::TriangleSurface;
use glam::DVec3;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::Polyline;
use std::collections::HashMap;

/// Two faces whose normals turn by more than this (degrees) meet at a crease.
pub const CREASE_ANGLE_DEG: f64 = 60.0;

/// Creases shorter in all than this share of the surface's bounding-box diagonal are details
/// the mesh does not follow: a connected set of crease edges counts only when longer. The
/// shared surfaces' creases, each set's length over the diagonal: cactus.obj's base rim 0.35
/// and its elbows 0.07–0.16; horse.off's 28 sets at most 0.048, santa.off's 14 at most
/// 0.026, fertility.off's 59 at most 0.062 (one set); vessel.off has none. Holding
/// santa.off's lowered its minimum 0.525 → 0.483.
const MIN_CREASE_LENGTH: f64 = 0.05;

/// The creases of a surface: its edges where the faces turn by more than
/// [`CREASE_ANGLE_DEG`], in connected sets longer than [`MIN_CREASE_LENGTH`].
pub struct Creases {
    /// The crease segments, for closest-point queries; `None` without any.
    polyline: Option<Polyline>,
    segment_count: usize,
    /// How near a point must be to count as on a crease.
    tolerance: f64,
}

impl std::fmt::Debug for Creases {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Creases")
            .field("segments", &self.segment_count)
            .finish()
    }
}

/// Whether two faces with these unit normals meet at a crease (zero for a degenerate face,
/// which makes none).
pub(super) fn is_crease(n: DVec3, m: DVec3) -> bool {
    n != DVec3::ZERO && m != DVec3::ZERO && n.dot(m) < CREASE_ANGLE_DEG.to_radians().cos()
}

impl Creases {
    /// The creases of `surface` from its crease edges (vertex pairs, [`is_crease`]): those
    /// in connected sets longer than [`MIN_CREASE_LENGTH`].
    pub(super) fn new(surface: &TriangleSurface, edges: Vec<[u32; 2]>) -> Creases {
        let diagonal = surface.bbox_diagonal();
        let (tolerance, min_length) = if diagonal.is_finite() {
            (1e-9 * diagonal, MIN_CREASE_LENGTH * diagonal)
        } else {
            (0.0, f64::INFINITY)
        };
        let edges = long_components(&surface.positions, edges, min_length);
        let segment_count = edges.len();
        // The polyline holds only the crease vertices, renumbered.
        let mut index: HashMap<u32, u32> = HashMap::new();
        let mut vertices = Vec::new();
        let segments: Vec<[u32; 2]> = (edges.iter())
            .map(|e| {
                e.map(|v| {
                    *index.entry(v).or_insert_with(|| {
                        vertices.push(surface.positions[v as usize]);
                        vertices.len() as u32 - 1
                    })
                })
            })
            .collect();
        let polyline = (!segments.is_empty()).then(|| Polyline::new(vertices, Some(segments)));
        Creases {
            polyline,
            segment_count,
            tolerance,
        }
    }

    /// Whether the surface has no crease.
    pub fn is_empty(&self) -> bool {
        self.polyline.is_none()
    }

    /// The number of crease edges.
    pub fn segment_count(&self) -> usize {
        self.segment_count
    }

    /// Whether `p` lies on a crease, within a billionth of the surface's diagonal: where the
    /// fit's projection puts a vertex outside a convex crease.
    pub fn holds(&self, p: DVec3) -> bool {
        let Some(line) = &self.polyline else {
            return false;
        };
        p.is_finite() && line.distance_to_local_point(p, false) <= self.tolerance
    }
}

/// The segments of the connected sets of `segments` (vertex pairs) longer in all than
/// `min_length`.
fn long_components(positions: &[DVec3], segments: Vec<[u32; 2]>, min_length: f64) -> Vec<[u32; 2]> {
    let mut parent: HashMap<u32, u32> = HashMap::new();
    fn root(parent: &HashMap<u32, u32>, mut v: u32) -> u32 {
        while let Some(&p) = parent.get(&v) {
            if p == v {
                break;
            }
            v = p;
        }
        v
    }
    for &[a, b] in &segments {
        parent.entry(a).or_insert(a);
        parent.entry(b).or_insert(b);
        let (ra, rb) = (root(&parent, a), root(&parent, b));
        if ra != rb {
            parent.insert(ra.max(rb), ra.min(rb));
        }
    }
    let mut length: HashMap<u32, f64> = HashMap::new();
    for &[a, b] in &segments {
        *length.entry(root(&parent, a)).or_default() +=
            positions[a as usize].distance(positions[b as usize]);
    }
    segments
        .into_iter()
        .filter(|&[a, _]| length[&root(&parent, a)] >= min_length)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::{SurfaceTarget, Target};

    #[test]
    fn a_cube_creases_on_its_edges_a_sphere_nowhere() {
        // The unit cube, two triangles a face (their shared diagonal is flat: no crease).
        let cube = SurfaceTarget::new(&TriangleSurface::cube(0.0, 1.0)).unwrap();
        let c = cube.creases().expect("the cube's edges");
        assert_eq!(c.segment_count(), 12, "{c:?}");
        assert!(c.holds(DVec3::new(0.5, 0.0, 0.0)));
        assert!(c.holds(DVec3::new(1.0, 1.0, 0.25)));
        assert!(!c.holds(DVec3::new(0.5, 0.5, 0.0)));
        assert!(!c.holds(DVec3::new(0.5, 1e-6, 0.0)));
        assert!(!c.holds(DVec3::NAN));
        // A fine sphere turns by a few degrees between faces.
        let sphere = TriangleSurface::icosphere(DVec3::ZERO, 1.0, 3);
        assert!(SurfaceTarget::new(&sphere).unwrap().creases().is_none());
    }

    #[test]
    fn short_crease_sets_are_left_out() {
        // Two sets: a path of two unit segments (length 2) and one of length 0.1.
        let positions = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(5.0, 0.0, 0.0),
            DVec3::new(5.1, 0.0, 0.0),
        ];
        let segments = vec![[0, 1], [3, 4], [1, 2]];
        assert_eq!(
            long_components(&positions, segments.clone(), 1.0),
            [[0, 1], [1, 2]]
        );
        assert_eq!(
            long_components(&positions, segments.clone(), 0.05),
            segments
        );
        assert!(long_components(&positions, segments, 3.0).is_empty());
    }
}
