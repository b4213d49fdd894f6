//! Queries against the original surface: unsigned distance (through a k-d tree of its
//! vertices and their faces), first ray hit and generalized winding number.

use super::kdtree::KdTree;
use crate::fit::SurfaceTarget;
use crate::surface::TriangleSurface;
use glam::DVec3;
use rayon::prelude::*;

pub(crate) struct SurfaceQuery<'a> {
    pos: &'a [DVec3],
    faces: &'a [[u32; 3]],
    tree: KdTree,
    vf: Vec<Vec<u32>>,
    /// Exact closest points and signed distances (a BVH over the triangles): on coarse
    /// surfaces the faces round the nearest vertex miss the closest one by a lot.
    exact: Option<SurfaceTarget>,
}

impl<'a> SurfaceQuery<'a> {
    pub fn new(pos: &'a [DVec3], faces: &'a [[u32; 3]]) -> SurfaceQuery<'a> {
        let mut vf = vec![Vec::new(); pos.len()];
        for (f, t) in faces.iter().enumerate() {
            for &v in t {
                vf[v as usize].push(f as u32);
            }
        }
        let surface = TriangleSurface {
            positions: pos.to_vec(),
            triangles: faces.to_vec(),
        };
        SurfaceQuery {
            pos,
            faces,
            tree: KdTree::new(pos),
            vf,
            exact: SurfaceTarget::new(&surface).ok(),
        }
    }

    pub fn tree(&self) -> &KdTree {
        &self.tree
    }

    /// Distance to the surface.
    pub fn distance(&self, p: DVec3) -> f64 {
        self.closest(p).map_or(f64::INFINITY, |c| c.1.abs())
    }

    /// The closest surface point and the signed distance to it (negative inside); `None`
    /// for an empty surface. Exact through the BVH; without it (a surface the BVH refused),
    /// through the faces around the nearest vertex — exact up to the local edge length —
    /// and signed by the normal of the face the point lies on.
    pub fn closest(&self, p: DVec3) -> Option<(DVec3, f64)> {
        if let Some(exact) = &self.exact {
            let q = exact.project(p);
            return Some((q.point, q.signed_distance));
        }
        let (v, _) = self.tree.nearest(p, u32::MAX)?;
        let mut best = (self.pos[v as usize], DVec3::ZERO, f64::INFINITY);
        for &f in &self.vf[v as usize] {
            let [a, b, c] = self.faces[f as usize].map(|w| self.pos[w as usize]);
            let q = closest_on_triangle(p, a, b, c);
            let d = q.distance_squared(p);
            if d < best.2 {
                best = (q, (b - a).cross(c - a).normalize_or_zero(), d);
            }
        }
        let d = best.0.distance(p);
        Some((
            best.0,
            if (p - best.0).dot(best.1) < 0.0 {
                -d
            } else {
                d
            },
        ))
    }

    /// The smallest t > 0 with `origin + t·dir` on the surface.
    pub fn ray_hit(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        if let Some(exact) = &self.exact {
            return exact.ray_hit(origin, dir);
        }
        self.faces
            .par_iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|w| self.pos[w as usize]);
                ray_triangle(origin, dir, a, b, c)
            })
            .min_by(f64::total_cmp)
    }

    /// Generalized winding number (≈ 1 inside a closed outward surface, ≈ 0 outside).
    #[cfg(test)]
    pub fn winding_number(&self, p: DVec3) -> f64 {
        let total: f64 = self
            .faces
            .par_iter()
            .map(|t| {
                let [a, b, c] = t.map(|w| self.pos[w as usize] - p);
                let (la, lb, lc) = (a.length(), b.length(), c.length());
                let num = a.dot(b.cross(c));
                let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
                2.0 * num.atan2(den)
            })
            .sum();
        total / (4.0 * std::f64::consts::PI)
    }
}

fn ray_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > 0.0).then_some(t)
}

/// The point of triangle (a, b, c) closest to p (Ericson, Real-Time Collision Detection 5.1.5).
pub(crate) fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}
