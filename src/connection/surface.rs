//! [`ConnectionSurface`]: a quad partition of the unit sphere with one quad per branch.

use glam::DVec3;
use std::collections::HashMap;

/// A quad mesh on the unit sphere around a skeleton vertex, with exactly one quad per incident
/// branch: `quads[i]` belongs to the i-th incident edge of the vertex and contains (ideally)
/// `entry_points[i]`, that branch's direction.
#[derive(Debug, Clone, PartialEq)]
pub struct ConnectionSurface {
    /// Unit directions of the surface's vertices.
    pub vertices: Vec<DVec3>,
    /// One quad per branch, counter-clockwise seen from outside the sphere.
    pub quads: Vec<[u32; 4]>,
    /// For each quad, the ids of its 4 edges; edge k joins corners k and k + 1.
    pub quad_edges: Vec<[u32; 4]>,
    /// Unit direction of the midpoint of each edge (where the section's corner goes).
    pub edge_points: Vec<DVec3>,
    /// The branch directions the quads were built for.
    pub entry_points: Vec<DVec3>,
    /// Branches whose entry point is not inside its quad.
    pub outside: Vec<u32>,
}

impl ConnectionSurface {
    /// Builds the edge structure from vertices and quads and checks which entry points fall
    /// outside their quad. Returns `None` when the quads do not form a closed, all-quad
    /// surface of genus 0 (v = f + 2, e = 2f, every edge in exactly two quads).
    pub fn from_quads(
        vertices: Vec<DVec3>,
        quads: Vec<[u32; 4]>,
        entry_points: Vec<DVec3>,
    ) -> Option<ConnectionSurface> {
        let f = quads.len();
        if vertices.len() != f + 2 || entry_points.len() != f {
            return None;
        }
        let mut edge_ids: HashMap<(u32, u32), u32> = HashMap::new();
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        let mut quad_edges = Vec::with_capacity(f);
        let mut ends: Vec<(u32, u32)> = Vec::new();
        for q in &quads {
            let mut qe = [0u32; 4];
            for k in 0..4 {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                if a == b || a as usize >= vertices.len() || b as usize >= vertices.len() {
                    return None;
                }
                *directed.entry((a, b)).or_default() += 1;
                let key = (a.min(b), a.max(b));
                let next = edge_ids.len() as u32;
                let id = *edge_ids.entry(key).or_insert_with(|| {
                    ends.push(key);
                    next
                });
                qe[k] = id;
            }
            quad_edges.push(qe);
        }
        // Closed and consistently oriented: each directed edge once, its twin once.
        if ends.len() != 2 * f
            || directed
                .iter()
                .any(|(&(a, b), &n)| n != 1 || directed.get(&(b, a)) != Some(&1))
        {
            return None;
        }
        let edge_points = ends
            .iter()
            .map(|&(a, b)| {
                let m = vertices[a as usize] + vertices[b as usize];
                if m.length() > 1e-9 {
                    m.normalize()
                } else {
                    vertices[a as usize]
                }
            })
            .collect();
        let mut s = ConnectionSurface {
            vertices,
            quads,
            quad_edges,
            edge_points,
            entry_points,
            outside: Vec::new(),
        };
        s.outside = (0..f as u32)
            .filter(|&i| !s.contains_entry_point(i as usize))
            .collect();
        Some(s)
    }

    /// The 8 ring directions of quad `i`: corner, edge point, corner, … counter-clockwise.
    pub fn ring(&self, i: usize) -> [DVec3; 8] {
        let q = self.quads[i];
        let e = self.quad_edges[i];
        let mut r = [DVec3::ZERO; 8];
        for k in 0..4 {
            r[2 * k] = self.vertices[q[k] as usize];
            r[2 * k + 1] = self.edge_points[e[k] as usize];
        }
        r
    }

    /// Whether entry point `i` lies inside the ring polygon of its quad: winding number +1 in
    /// the gnomonic projection on the tangent plane at the entry point.
    pub fn contains_entry_point(&self, i: usize) -> bool {
        winds_once_around(self.entry_points[i], &self.ring(i))
    }
}

/// Whether the spherical polygon `ring` winds exactly once counter-clockwise (seen from
/// outside) around direction `p`.
pub fn winds_once_around(p: DVec3, ring: &[DVec3]) -> bool {
    let (e1, e2) = tangent_basis(p);
    // Azimuths around p: along a great-circle arc that avoids ±p, the azimuth turns by the
    // angle of the spherical triangle at p, always less than π, so the increments add up to
    // the winding number even for quads that span a hemisphere (orange slices).
    let mut pts = Vec::with_capacity(ring.len());
    for &x in ring {
        let t = x - p * x.dot(p);
        if t.length() <= 1e-9 {
            return false; // on ±p: a corner on the entry point is not "inside"
        }
        pts.push((t.dot(e1), t.dot(e2)));
    }
    let mut total = 0.0;
    for k in 0..pts.len() {
        let (ax, ay) = pts[k];
        let (bx, by) = pts[(k + 1) % pts.len()];
        total += (ax * by - ay * bx).atan2(ax * bx + ay * by);
    }
    // any_orthonormal_pair gives e1 × e2 = p, so counter-clockwise seen from outside is +2π.
    (total - std::f64::consts::TAU).abs() < 1e-6
}

/// An orthonormal basis (e1, e2) of the plane orthogonal to unit `p`, with e1 × e2 = p.
pub fn tangent_basis(p: DVec3) -> (DVec3, DVec3) {
    let (e1, _) = p.any_orthonormal_pair();
    (e1, p.cross(e1))
}
