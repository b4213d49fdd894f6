//! [`ConnectionSurface`]: a quad partition of the unit sphere with one quad per branch.

use glam::DVec3;
use rustc_hash::FxHashMap as HashMap;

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
        let mut edge_ids: HashMap<(u32, u32), u32> =
            HashMap::with_capacity_and_hasher(2 * f, Default::default());
        let mut directed: HashMap<(u32, u32), u32> =
            HashMap::with_capacity_and_hasher(4 * f, Default::default());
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

    /// How far entry point `i` is on the inner side of the great circle of edge `k` of its
    /// quad: sin of its angular distance to that circle, positive inside. The centre corner of
    /// the hex on that edge is inverted unless this is positive.
    pub fn margin(&self, i: usize, k: usize) -> f64 {
        let q = self.quads[i];
        let (a, b) = (
            self.vertices[q[k] as usize],
            self.vertices[q[(k + 1) % 4] as usize],
        );
        self.entry_points[i].dot(a.cross(b).normalize_or_zero())
    }

    /// True when `other` is the same partition up to the numbering of its vertices and
    /// where each quad's corner cycle starts: quad i of both has the same corners (within
    /// `tol`) in the same cyclic order. Three coplanar branches get such a pair from the
    /// orange slice and the sphere partition. The two differ only in each port's first ring
    /// vertex, which sets where the frames of the branch leaving it start.
    pub fn same_partition(&self, other: &ConnectionSurface, tol: f64) -> bool {
        if self.quads.len() != other.quads.len() || self.vertices.len() != other.vertices.len() {
            return false;
        }
        let corner = |s: &ConnectionSurface, q: [u32; 4], k: usize| s.vertices[q[k % 4] as usize];
        self.quads.iter().zip(&other.quads).all(|(&a, &b)| {
            (0..4).any(|shift| {
                (0..4).all(|k| corner(self, a, k).distance(corner(other, b, k + shift)) <= tol)
            })
        })
    }

    /// The smallest [`margin`](Self::margin) over all quads and edges.
    pub fn min_margin(&self) -> f64 {
        (0..self.quads.len())
            .flat_map(|i| (0..4).map(move |k| (i, k)))
            .map(|(i, k)| self.margin(i, k))
            .fold(f64::INFINITY, f64::min)
    }

    /// Moves the surface's vertices on the sphere to raise the smallest margin: each vertex in
    /// turn tries small steps in six tangent directions and keeps the best one if it raises the
    /// smallest margin of the edges around it (so the global minimum never decreases); steps
    /// shrink when nothing helps. This repairs entry points left outside their quad by the
    /// combinatorial remeshing (the paper's Figure 9) and centres the others.
    pub fn relax(&mut self, iterations: usize) {
        let nv = self.vertices.len();
        // Quad edges touching each vertex, as (quad, edge index).
        let mut around: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nv];
        for (i, q) in self.quads.iter().enumerate() {
            for k in 0..4 {
                around[q[k] as usize].push((i, k));
                around[q[(k + 1) % 4] as usize].push((i, k));
            }
        }
        let local_min = |s: &ConnectionSurface, v: usize| {
            around[v]
                .iter()
                .map(|&(i, k)| s.margin(i, k))
                .fold(f64::INFINITY, f64::min)
        };
        // Neighbours along quad edges: the step directions point to and away from them, so
        // that the result does not depend on how the input is rotated.
        let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); nv];
        for q in &self.quads {
            for k in 0..4 {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                if !neighbours[a as usize].contains(&b) {
                    neighbours[a as usize].push(b);
                    neighbours[b as usize].push(a);
                }
            }
        }
        let mut step = vec![0.2f64; nv];
        let mut previous = self.min_margin();
        let mut stalled = 0;
        for _ in 0..iterations {
            let mut moved = false;
            for v in 0..nv {
                if step[v] < 1e-4 {
                    continue;
                }
                let original = self.vertices[v];
                let current = local_min(self, v);
                let mut best = (current, original);
                for &w in &neighbours[v] {
                    let t = self.vertices[w as usize] - original;
                    let dir = (t - original * original.dot(t)).normalize_or_zero();
                    for sign in [1.0, -1.0] {
                        self.vertices[v] = (original + sign * step[v] * dir).normalize();
                        let m = local_min(self, v);
                        if m > best.0 + 1e-12 {
                            best = (m, self.vertices[v]);
                        }
                    }
                }
                self.vertices[v] = best.1;
                if best.1 == original {
                    step[v] *= 0.5;
                } else {
                    moved = true;
                }
            }
            if !moved && step.iter().all(|&s| s < 1e-4) {
                break;
            }
            // Stop once the smallest margin has not risen for a few sweeps.
            let now = self.min_margin();
            stalled = if now > previous + 1e-4 {
                0
            } else {
                stalled + 1
            };
            previous = previous.max(now);
            if stalled >= 8 {
                break;
            }
        }
        self.refresh();
    }

    /// Recomputes the edge points and the entry points outside their quad.
    fn refresh(&mut self) {
        let mut ends = vec![(0u32, 0u32); self.edge_points.len()];
        for (q, qe) in self.quads.iter().zip(&self.quad_edges) {
            for k in 0..4 {
                ends[qe[k] as usize] = (q[k], q[(k + 1) % 4]);
            }
        }
        for (p, &(a, b)) in self.edge_points.iter_mut().zip(&ends) {
            let m = self.vertices[a as usize] + self.vertices[b as usize];
            *p = if m.length() > 1e-9 {
                m.normalize()
            } else {
                self.vertices[a as usize]
            };
        }
        self.outside = (0..self.quads.len() as u32)
            .filter(|&i| !self.contains_entry_point(i as usize))
            .collect();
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
