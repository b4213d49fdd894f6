//! Eigenvectors of symmetric 3 × 3 matrices by cyclic Jacobi rotations: the plane of an
//! orange slice's entry points and the principal axes of the canonical pose.

use glam::DVec3;

/// The diagonal that cyclic Jacobi rotations leave of the symmetric matrix `a` (its
/// eigenvalues, in no particular order) and the matching unit eigenvectors. The rotations
/// stop once the off-diagonal entries sum below 1e-15, so `a` should be of order 1.
pub(crate) fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-15 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            // The rotation in the (p, q) plane that zeroes a[p][q].
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let values = [a[0][0], a[1][1], a[2][2]];
    let vectors = [0, 1, 2].map(|k| DVec3::new(v[0][k], v[1][k], v[2][k]).normalize());
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn jacobi_finds_the_eigenpairs() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 1.0]];
        let (values, vectors) = symmetric_eigen(m);
        let a = DMat3::from_cols_array_2d(&m);
        for (l, v) in values.iter().zip(vectors) {
            assert!((a * v - v * *l).length() < 1e-12, "{l} {v}");
        }
        let trace: f64 = values.iter().sum();
        assert!((trace - 8.0).abs() < 1e-12);
        // Already diagonal: no rotation, the axes themselves.
        let (values, vectors) =
            symmetric_eigen([[2.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(values, [2.0, 5.0, 1.0]);
        assert_eq!(vectors, [DVec3::X, DVec3::Y, DVec3::Z]);
    }
}
