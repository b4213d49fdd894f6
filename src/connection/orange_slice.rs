//! The "orange slice" connection surface for flat branching points: two poles on the normal of
//! the branches' plane, and one meridian vertex between each pair of consecutive branches.
//!
//! Input: n ≥ 2 unit directions. Output: a [`ConnectionSurface`] (quad i for direction i) and
//! the flatness (largest distance of a direction to the least-squares plane).

use super::surface::{ConnectionSurface, tangent_basis};
use crate::eigen::symmetric_eigen;
use glam::{DMat3, DVec3};

/// Normal of the least-squares plane through the origin and the directions, and the largest
/// |d · n| (0 for exactly coplanar directions).
pub fn best_plane(dirs: &[DVec3]) -> (DVec3, f64) {
    let mut m = DMat3::ZERO;
    for d in dirs {
        m += DMat3::from_cols(*d * d.x, *d * d.y, *d * d.z);
    }
    let n = smallest_eigenvector(m);
    let flatness = dirs.iter().map(|d| d.dot(n).abs()).fold(0.0, f64::max);
    (n, flatness)
}

/// Builds the orange slice around `normal` (the poles are ±normal).
pub fn orange_slice(dirs: &[DVec3], normal: DVec3) -> Option<ConnectionSurface> {
    let n = dirs.len();
    if n < 2 || !normal.is_finite() {
        return None;
    }
    let normal = normal.normalize();
    let (e1, e2) = tangent_basis(normal);
    let mut order: Vec<(f64, usize)> = dirs
        .iter()
        .enumerate()
        .map(|(i, d)| (d.dot(e2).atan2(d.dot(e1)), i))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Vertex 0 and 1 are the poles; vertex 2 + k is the meridian after sorted branch k.
    let mut vertices = vec![normal, -normal];
    for k in 0..n {
        let (a0, _) = order[k];
        let (mut a1, _) = order[(k + 1) % n];
        if k + 1 == n {
            a1 += std::f64::consts::TAU;
        }
        let mid = 0.5 * (a0 + a1);
        vertices.push(mid.cos() * e1 + mid.sin() * e2);
    }
    let mut quads = vec![[0u32; 4]; n];
    for k in 0..n {
        let before = 2 + ((k + n - 1) % n) as u32;
        let after = 2 + k as u32;
        // Counter-clockwise seen from outside: after, north, before, south.
        quads[order[k].1] = [after, 0, before, 1];
    }
    ConnectionSurface::from_quads(vertices, quads, dirs.to_vec())
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix.
fn smallest_eigenvector(m: DMat3) -> DVec3 {
    let (values, vectors) = symmetric_eigen(m.to_cols_array_2d());
    let k = (0..3)
        .min_by(|&i, &j| values[i].total_cmp(&values[j]))
        .unwrap_or(0);
    vectors[k]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_of_planar_directions() {
        let dirs: Vec<DVec3> = (0..5)
            .map(|i| {
                let a = i as f64 * 1.3;
                DVec3::new(a.cos(), 0.0, a.sin())
            })
            .collect();
        let (n, flat) = best_plane(&dirs);
        assert!(flat < 1e-9);
        assert!((n.y.abs() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn y_gets_three_slices_with_entry_points_inside() {
        let dirs: Vec<DVec3> = (0..3)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 3.0;
                DVec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let s = orange_slice(&dirs, DVec3::Z).unwrap();
        assert_eq!(s.quads.len(), 3);
        assert_eq!(s.vertices.len(), 5);
        assert!(s.outside.is_empty());
    }
}
