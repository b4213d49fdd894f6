//! Queries against the original surface: its vertices' k-d tree (for the shrinking balls),
//! and closest point, signed distance and first ray hit through the surface's
//! [`SurfaceTarget`] (a BVH over the triangles: exact, where the faces round the nearest
//! vertex miss the closest one by a lot on coarse surfaces).

use crate::fit::SurfaceTarget;
use crate::kdtree::KdTree;
use glam::DVec3;

pub(crate) struct SurfaceQuery<'a> {
    tree: KdTree,
    target: &'a SurfaceTarget,
}

impl<'a> SurfaceQuery<'a> {
    /// The queries of the surface with vertex positions `pos` and target `target` (built
    /// from that same surface).
    pub fn new(pos: &[DVec3], target: &'a SurfaceTarget) -> SurfaceQuery<'a> {
        SurfaceQuery {
            tree: KdTree::new(pos),
            target,
        }
    }

    pub fn tree(&self) -> &KdTree {
        &self.tree
    }

    /// Distance to the surface.
    pub fn distance(&self, p: DVec3) -> f64 {
        self.target.distance(p)
    }

    /// The closest surface point and the signed distance to it (negative inside).
    pub fn closest(&self, p: DVec3) -> (DVec3, f64) {
        let q = self.target.project(p);
        (q.point, q.signed_distance)
    }

    /// The smallest t > 0 with `origin + t·dir` on the surface.
    pub fn ray_hit(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        self.target.ray_hit(origin, dir)
    }
}

/// Generalized winding number of the triangles `faces` over `pos` at `p` (≈ 1 inside a
/// closed outward surface, ≈ 0 outside).
#[cfg(test)]
pub(crate) fn winding_number(pos: &[DVec3], faces: &[[u32; 3]], p: DVec3) -> f64 {
    use rayon::prelude::*;
    let total: f64 = faces
        .par_iter()
        .map(|t| {
            let [a, b, c] = t.map(|w| pos[w as usize] - p);
            let (la, lb, lc) = (a.length(), b.length(), c.length());
            let num = a.dot(b.cross(c));
            let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
            2.0 * num.atan2(den)
        })
        .sum();
    total / (4.0 * std::f64::consts::PI)
}
