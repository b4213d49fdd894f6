//! The cube case: for 3 to 6 branches that are mutually orthogonal or aligned, a cube split
//! into 2 × 2 × 2 hexes at the branching point, one branch per pierced face.
//!
//! Input: unit directions and an angle threshold. Output: a [`CubeFrame`] (axes and which
//! branch pierces which face), or `None` when the case does not apply.

use glam::DVec3;

/// A cube fitted at a branching point.
#[derive(Debug, Clone, PartialEq)]
pub struct CubeFrame {
    /// Orthonormal, right-handed axes of the cube.
    pub axes: [DVec3; 3],
    /// For faces +X, −X, +Y, −Y, +Z, −Z: the incident-branch slot piercing it, if any.
    pub faces: [Option<u32>; 6],
    /// Largest angle between a branch and its face normal, in radians.
    pub worst_angle_rad: f64,
}

impl CubeFrame {
    /// Unit outward normal of face `f` (0..6 in the order +X, −X, +Y, −Y, +Z, −Z).
    pub fn face_normal(&self, f: usize) -> DVec3 {
        let s = if f.is_multiple_of(2) { 1.0 } else { -1.0 };
        s * self.axes[f / 2]
    }
}

/// Fits a cube to the directions: tries each pair of branches as the first two axes and keeps
/// the frame with the smallest worst angle. `None` unless 2 ≤ n ≤ 6, every branch is within
/// `max_angle_rad` of a face normal, and no face is pierced twice.
pub fn fit_cube(dirs: &[DVec3], max_angle_rad: f64) -> Option<CubeFrame> {
    let n = dirs.len();
    if !(2..=6).contains(&n) {
        return None;
    }
    // Pairwise angles must be near 0°, 90° or 180° (strictly within the threshold).
    for (i, a) in dirs.iter().enumerate() {
        for b in &dirs[i + 1..] {
            let angle = a.dot(*b).clamp(-1.0, 1.0).acos();
            let q = std::f64::consts::FRAC_PI_2;
            if (angle - q * (angle / q).round()).abs() >= max_angle_rad - 1e-9 {
                return None;
            }
        }
    }
    let cos_max = max_angle_rad.cos();
    let mut best: Option<CubeFrame> = None;
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let x = dirs[i];
            let y = dirs[j] - x * x.dot(dirs[j]);
            if y.length() < 0.5 {
                continue; // far from orthogonal: this pair cannot be two axes
            }
            let y = y.normalize();
            let axes = [x, y, x.cross(y)];
            let Some(frame) = assign(dirs, axes, cos_max) else {
                continue;
            };
            if best
                .as_ref()
                .is_none_or(|b| frame.worst_angle_rad < b.worst_angle_rad)
            {
                best = Some(frame);
            }
        }
    }
    best
}

fn assign(dirs: &[DVec3], axes: [DVec3; 3], cos_max: f64) -> Option<CubeFrame> {
    let mut faces = [None; 6];
    let mut worst = 0.0f64;
    for (slot, d) in dirs.iter().enumerate() {
        let (mut f, mut c) = (0, f64::NEG_INFINITY);
        for (a, axis) in axes.iter().enumerate() {
            let dot = d.dot(*axis);
            if dot.abs() > c {
                c = dot.abs();
                f = 2 * a + usize::from(dot < 0.0);
            }
        }
        if c < cos_max || faces[f].is_some() {
            return None;
        }
        faces[f] = Some(slot as u32);
        worst = worst.max(c.clamp(-1.0, 1.0).acos());
    }
    Some(CubeFrame {
        axes,
        faces,
        worst_angle_rad: worst,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jack_fits_and_y_does_not() {
        let jack = [
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ];
        let c = fit_cube(&jack, 30f64.to_radians()).unwrap();
        assert!(c.worst_angle_rad < 1e-9);
        assert!(c.faces.iter().all(|f| f.is_some()));
        let y: Vec<DVec3> = (0..3)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 3.0;
                DVec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        assert!(fit_cube(&y, 30f64.to_radians()).is_none());
    }

    #[test]
    fn t_fits_with_three_faces() {
        let t = [DVec3::X, -DVec3::X, DVec3::Y];
        let c = fit_cube(&t, 30f64.to_radians()).unwrap();
        assert_eq!(c.faces.iter().filter(|f| f.is_some()).count(), 3);
    }
}
