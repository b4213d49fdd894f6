//! A triangle surface as a fit target: closest point through a bounding-volume hierarchy
//! (parry's `TriMesh`), and an outward normal that makes the sign of the distance robust.
//!
//! The normal at the closest point is that of the feature the point lands on: the face normal
//! inside a triangle, else the angle-weighted pseudo-normal of the edge (sum of its two face
//! normals) or of the vertex (face normals weighted by the incident angles). With these, the
//! sign of (p − q) · n tells inside from outside for every p, including where the closest point
//! is an edge or a vertex (Bærentzen & Aanæs, "Signed distance computation using the angle
//! weighted pseudonormal", 2005). The surface must be closed and outward oriented, as
//! [`crate::surface::validate()`] makes it.

use super::crease::is_crease;
use super::{Creases, Target};
use crate::surface::{Place, SurfaceError, TriangleSurface};
use glam::DVec3;
use parry3d_f64::query::{PointQuery, PointQueryWithLocation, Ray, RayCast};
use parry3d_f64::shape::{TriMesh, TrianglePointLocation};
use std::collections::HashMap;

/// The closest point of a surface to a query point, with the feature it lands on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceProjection {
    /// The closest point.
    pub point: DVec3,
    /// The unit outward (pseudo-)normal there.
    pub normal: DVec3,
    /// The triangle (index into the surface's triangles) the point is on.
    pub triangle: u32,
    /// The distance, negative inside.
    pub signed_distance: f64,
}

/// A triangle surface as an implicit target: closest point, outward normal, signed distance.
/// `Sync`: one target serves all threads of an optimizer sweep.
pub struct SurfaceTarget {
    mesh: TriMesh,
    triangles: Vec<[u32; 3]>,
    face_normals: Vec<DVec3>,
    /// Per triangle, the pseudo-normals of its edges corner k → k + 1.
    edge_normals: Vec<[DVec3; 3]>,
    vertex_normals: Vec<DVec3>,
    /// Triangle centroids and areas ([`Target::coverage_samples`]).
    samples: Vec<(DVec3, f64)>,
    creases: Creases,
}

impl std::fmt::Debug for SurfaceTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SurfaceTarget")
            .field("vertices", &self.vertex_normals.len())
            .field("triangles", &self.triangles.len())
            .finish()
    }
}

impl SurfaceTarget {
    /// Builds the target (BVH and pseudo-normals) of a validated surface. Fails when it has no
    /// triangle or a triangle indexes a missing vertex.
    pub fn new(surface: &TriangleSurface) -> Result<SurfaceTarget, SurfaceError> {
        if surface.triangles.is_empty() {
            return Err(SurfaceError::NoFaces { dropped: 0 });
        }
        let n = surface.positions.len();
        for (t, tri) in surface.triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
                return Err(SurfaceError::IndexOutOfRange {
                    at: Place::Index(t),
                    index: v as i64,
                    vertex_count: n,
                });
            }
        }
        let p = |v: u32| surface.positions[v as usize];
        let face_normals: Vec<DVec3> = surface
            .triangles
            .iter()
            .map(|&[a, b, c]| (p(b) - p(a)).cross(p(c) - p(a)).normalize_or_zero())
            .collect();
        let mut vertex_normals = vec![DVec3::ZERO; surface.positions.len()];
        for (t, tri) in surface.triangles.iter().enumerate() {
            for k in 0..3 {
                let (v, next, prev) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                let angle = (p(next) - p(v)).angle_between(p(prev) - p(v));
                if angle.is_finite() {
                    vertex_normals[v as usize] += face_normals[t] * angle;
                }
            }
        }
        for n in &mut vertex_normals {
            *n = n.normalize_or_zero();
        }
        let mut by_edge: HashMap<(u32, u32), (u32, usize)> =
            HashMap::with_capacity(surface.triangles.len() * 3 / 2);
        let mut edge_normals: Vec<[DVec3; 3]> = face_normals.iter().map(|&n| [n; 3]).collect();
        let mut crease_edges = Vec::new();
        for (t, tri) in surface.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if let Some((u, j)) = by_edge.remove(&(a.min(b), a.max(b))) {
                    let (nt, nu) = (face_normals[t], face_normals[u as usize]);
                    if is_crease(nt, nu) {
                        crease_edges.push([a.min(b), a.max(b)]);
                    }
                    let n = (nt + nu).normalize_or_zero();
                    edge_normals[t][k] = n;
                    edge_normals[u as usize][j] = n;
                } else {
                    by_edge.insert((a.min(b), a.max(b)), (t as u32, k));
                }
            }
        }
        let samples = surface
            .triangles
            .iter()
            .map(|&[a, b, c]| {
                let area = 0.5 * (p(b) - p(a)).cross(p(c) - p(a)).length();
                ((p(a) + p(b) + p(c)) / 3.0, area)
            })
            .filter(|(c, area)| c.is_finite() && area.is_finite() && *area > 0.0)
            .collect();
        let creases = Creases::new(surface, crease_edges);
        let mesh = TriMesh::new(surface.positions.clone(), surface.triangles.clone())
            .map_err(|_| SurfaceError::NoFaces { dropped: 0 })?;
        Ok(SurfaceTarget {
            mesh,
            triangles: surface.triangles.clone(),
            face_normals,
            edge_normals,
            vertex_normals,
            samples,
            creases,
        })
    }

    /// The closest point to `p`, its normal, triangle and signed distance.
    pub fn project(&self, p: DVec3) -> SurfaceProjection {
        let (proj, (t, location)) = self.mesh.project_local_point_and_get_location(p, false);
        self.finish(p, proj.point, t, location)
    }

    /// Like [`SurfaceTarget::project`], but only looking within `max_distance` of `p` (`None`
    /// when the surface is farther): a caller that knows a bound, like the previous distance of
    /// a vertex that moved little, prunes the search sooner.
    pub fn project_within(&self, p: DVec3, max_distance: f64) -> Option<SurfaceProjection> {
        let (proj, (t, location)) = self
            .mesh
            .project_local_point_and_get_location_with_max_dist(p, false, max_distance)?;
        Some(self.finish(p, proj.point, t, location))
    }

    /// [`SurfaceTarget::project`] through [`SurfaceTarget::project_within`] `hint` first: the
    /// optimizer's trial points are within a step of the surface, and a search bounded there
    /// skips most of the hierarchy.
    fn project_near(&self, p: DVec3, hint: f64) -> SurfaceProjection {
        if hint.is_finite()
            && hint > 0.0
            && let Some(q) = self.project_within(p, hint)
        {
            return q;
        }
        self.project(p)
    }

    /// The normal of the feature the closest point `q` (on triangle `t`) lands on, and the sign.
    fn finish(
        &self,
        p: DVec3,
        q: DVec3,
        t: u32,
        location: TrianglePointLocation,
    ) -> SurfaceProjection {
        let ti = (t as usize).min(self.triangles.len() - 1);
        let normal = match location {
            TrianglePointLocation::OnVertex(i) => {
                self.vertex_normals[self.triangles[ti][i as usize % 3] as usize]
            }
            TrianglePointLocation::OnEdge(..) => {
                // The edge is the one whose opposite corner has weight 0; going by the weights
                // keeps us independent of the library's edge numbering.
                let w = location
                    .barycentric_coordinates()
                    .unwrap_or([1.0, 1.0, 1.0]);
                let opposite = (0..3)
                    .min_by(|&i, &j| w[i].abs().total_cmp(&w[j].abs()))
                    .unwrap_or(0);
                self.edge_normals[ti][(opposite + 1) % 3]
            }
            _ => self.face_normals[ti],
        };
        let d = p - q;
        let distance = d.length();
        let signed_distance = if d.dot(normal) < 0.0 {
            -distance
        } else {
            distance
        };
        SurfaceProjection {
            point: q,
            normal,
            triangle: t,
            signed_distance,
        }
    }

    /// The (unsigned) distance from `p` to the surface; cheaper than [`SurfaceTarget::project`].
    pub fn distance(&self, p: DVec3) -> f64 {
        self.mesh.distance_to_local_point(p, false)
    }

    /// The distance along the ray from `origin` in direction `dir` (any length, not zero)
    /// to its first meeting with the surface, in units of `dir`'s length: the smallest t > 0
    /// with `origin + t·dir` on the surface, `None` when the ray meets nothing.
    pub fn ray_hit(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        if dir == DVec3::ZERO || !dir.is_finite() {
            return None;
        }
        self.mesh
            .cast_local_ray(&Ray::new(origin, dir), f64::MAX, false)
            .filter(|t| *t > 0.0)
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
}

impl Target for SurfaceTarget {
    fn closest(&self, p: DVec3) -> (DVec3, DVec3) {
        let q = self.project(p);
        (q.point, q.normal)
    }

    fn signed_distance(&self, p: DVec3) -> f64 {
        self.project(p).signed_distance
    }

    fn closest_point_near(&self, p: DVec3, hint: f64) -> DVec3 {
        self.project_near(p, hint).point
    }

    fn normal_near(&self, p: DVec3, hint: f64) -> DVec3 {
        self.project_near(p, hint).normal
    }

    fn coverage_samples(&self) -> &[(DVec3, f64)] {
        &self.samples
    }

    fn creases(&self) -> Option<&Creases> {
        (!self.creases.is_empty()).then_some(&self.creases)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_sync<T: Sync + Send>() {}

    #[test]
    fn is_sync_and_send() {
        assert_sync::<SurfaceTarget>();
    }

    #[test]
    fn icosahedron_vertices_and_edges_get_pseudo_normals() {
        // Closest points on a vertex or an edge: the sign comes from the pseudo-normals.
        let s = TriangleSurface::icosphere(DVec3::ZERO, 1.0, 0);
        let t = SurfaceTarget::new(&s).unwrap();
        // At a vertex of the icosahedron, from outside along the vertex direction.
        let v = s.positions[0];
        let q = t.project(v * 1.5);
        assert!((q.point - v).length() < 1e-12);
        assert!((q.normal - v.normalize()).length() < 0.2, "{:?}", q.normal);
        assert!(q.signed_distance > 0.0);
        assert!(t.project(v * 0.9).signed_distance < 0.0);
        // Past an edge midpoint, outside and inside.
        let m = (s.positions[0] + s.positions[11]) / 2.0;
        assert!(t.project(m * 1.2).signed_distance > 0.0);
        assert!(t.project(m * 0.8).signed_distance < 0.0);
        // A bounded search finds the same point, or nothing when the bound is too small.
        let p = m * 1.2;
        let d = t.project(p).signed_distance;
        assert_eq!(t.project_within(p, 1.01 * d), Some(t.project(p)));
        assert_eq!(t.project_within(p, 0.99 * d), None);
        // A hinted query gives what the full one does, whether the hint holds or not.
        for hint in [1e-6 * d, 0.99 * d, 1.01 * d, 100.0, f64::NAN, 0.0] {
            assert_eq!(t.closest_point_near(p, hint), t.closest_point(p), "{hint}");
            assert_eq!(t.normal_near(p, hint), t.normal(p), "{hint}");
        }
        // Bad input: no panic.
        let _ = t.project(DVec3::NAN);
        let bad = TriangleSurface {
            positions: vec![DVec3::ZERO; 2],
            triangles: vec![[0, 1, 2]],
        };
        assert!(matches!(
            SurfaceTarget::new(&bad),
            Err(SurfaceError::IndexOutOfRange { index: 2, .. })
        ));
    }
}
