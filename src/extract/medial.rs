//! Medial points by the shrinking-ball method (Ma, Bae and Choi 2012): for a surface point p
//! with inward normal n, the largest ball touching p whose centre is on p + r·n and that holds
//! no surface sample. The contraction pulls each vertex toward its medial point.

use crate::kdtree::KdTree;
use glam::DVec3;
use rayon::prelude::*;

/// Area-weighted outward unit normals per vertex (zero for isolated vertices).
pub(crate) fn vertex_normals(pos: &[DVec3], faces: &[[u32; 3]]) -> Vec<DVec3> {
    let mut n = vec![DVec3::ZERO; pos.len()];
    for t in faces {
        let [a, b, c] = t.map(|v| pos[v as usize]);
        let fn_ = (b - a).cross(c - a);
        for &v in t {
            n[v as usize] += fn_;
        }
    }
    for v in &mut n {
        *v = v.normalize_or_zero();
    }
    n
}

/// The shrinking-ball medial point of each vertex in `which`, against all of `pos` (through
/// `tree`, built on `pos`). `None` when the ball degenerates (no inward normal).
pub(crate) fn shrinking_ball_points(
    pos: &[DVec3],
    normals: &[DVec3],
    tree: &KdTree,
    which: &[u32],
    initial_radius: f64,
) -> Vec<Option<DVec3>> {
    which
        .par_iter()
        .map(|&v| {
            let p = pos[v as usize];
            let inward = -normals[v as usize];
            if inward == DVec3::ZERO {
                return None;
            }
            let mut r = initial_radius;
            for _ in 0..64 {
                let c = p + inward * r;
                let (q, d2) = tree.nearest(c, v)?;
                // Empty ball (up to rounding): converged.
                if d2 >= r * r * (1.0 - 1e-9) {
                    break;
                }
                let q = pos[q as usize];
                let along = inward.dot(q - p);
                if along <= 0.0 {
                    break;
                }
                let next = (q - p).length_squared() / (2.0 * along);
                if next.is_nan() || next >= r {
                    break;
                }
                r = next;
            }
            let m = p + inward * r;
            m.is_finite().then_some(m)
        })
        .collect()
}
