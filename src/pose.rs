//! The canonical pose of an input: its centroid at the origin, its principal axes along x, y
//! and z, its root-mean-square distance to the centroid 1, and its coordinates rounded to a
//! grid. The pipeline meshes every input in this pose and moves the result back, so that a
//! rigidly moved or uniformly scaled copy of an input gets the same mesh, moved and scaled with
//! it: its canonical coordinates are the same numbers. Without it, the last bits a rotation
//! changes take the optimizer down another path (the thin trees' minima moved by ±0.2 under
//! rigid motions).
//!
//! The same transform also serves, without rounding, to mesh an input far from unit size at
//! an exact power-of-two scale ([`Pose::rescaling`]), when the canonical pose is off.
//!
//! Invariance is exact when the input's principal axes are distinct and it is not symmetric
//! about them (the sign of each axis follows the input's third moment along it). A shape with
//! a symmetry, like a straight tube or a regular star, is meshed in one of its symmetric poses,
//! which one depending on the last bits.

use crate::eigen::symmetric_eigen;
use glam::{DMat3, DVec3};

/// Canonical coordinates are rounded to multiples of this (the input's RMS radius being 1):
/// coarse enough that the rounding errors of the transform (about 1e-16, divided by the gap
/// between principal moments) land on the same grid point, fine enough to be far below any
/// mesh feature (2^-26 ≈ 1.5e-8 of the input's size).
const GRID: f64 = 1.0 / (1u64 << 26) as f64;

/// Radii are rounded to this many bits of mantissa (relative, as a radius may be far smaller
/// than the grid).
const RADIUS_BITS: i32 = 26;

/// A similarity transform to an input's canonical pose: `canonical = scale · axes · (x − centre)`,
/// rounded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    centre: DVec3,
    /// Rows: the principal axes (largest moment first), a proper rotation.
    axes: DMat3,
    scale: f64,
    /// Whether canonical coordinates and radii are rounded (not for [`Pose::rescaling`]).
    rounded: bool,
}

impl Pose {
    /// The canonical pose of a point set, or None when it has none: empty, or with a point or
    /// a moment that is not finite (coordinates near 1e154 and beyond square to infinity).
    /// The points must not all coincide.
    pub fn of_points(points: &[DVec3]) -> Option<Pose> {
        if points.is_empty() || !points.iter().all(|p| p.is_finite()) {
            return None;
        }
        let n = points.len() as f64;
        let centre = points.iter().copied().sum::<DVec3>() / n;
        let mut moments = [[0.0f64; 3]; 3];
        for p in points {
            let d = (*p - centre).to_array();
            for i in 0..3 {
                for j in 0..3 {
                    moments[i][j] += d[i] * d[j];
                }
            }
        }
        let trace = moments[0][0] + moments[1][1] + moments[2][2];
        if !(trace > 0.0 && trace.is_finite()) {
            return None;
        }
        let scale = 1.0 / (trace / n).sqrt();
        // Normalized, the moments suit the rotations' absolute stopping threshold.
        moments = moments.map(|row| row.map(|m| m / trace));
        let (values, unsorted) = symmetric_eigen(moments);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| values[j].total_cmp(&values[i]));
        let vectors = order.map(|i| unsorted[i]);
        // Each axis points where the input reaches farther (its third moment along it is
        // positive); to keep a proper rotation, the axis whose third moment is the least
        // decided gives way.
        let third = |axis: DVec3| {
            points
                .iter()
                .map(|p| (*p - centre).dot(axis).powi(3))
                .sum::<f64>()
        };
        let moments3 = vectors.map(third);
        let mut axes = [0, 1, 2].map(|i| {
            if moments3[i] < 0.0 {
                -vectors[i]
            } else {
                vectors[i]
            }
        });
        if axes[0].cross(axes[1]).dot(axes[2]) < 0.0 {
            let weakest = (0..3)
                .min_by(|&i, &j| moments3[i].abs().total_cmp(&moments3[j].abs()))
                .unwrap_or(2);
            axes[weakest] = -axes[weakest];
        }
        let [e0, e1, e2] = axes;
        let axes = DMat3::from_cols(e0, e1, e2).transpose();
        (centre.is_finite() && axes.is_finite() && scale.is_finite() && scale > 0.0).then_some(
            Pose {
                centre,
                axes,
                scale,
                rounded: true,
            },
        )
    }

    /// The same pose turned by the `k`-th of the 24 rotations that map the coordinate axes
    /// onto each other (`k` modulo 24; 0 is no turn, 1 and 2 turn the axes cyclically, x → y →
    /// z → x, once and twice): another canonical pose of the input.
    pub fn turned(mut self, k: usize) -> Pose {
        let [x, y, z] = [self.axes.row(0), self.axes.row(1), self.axes.row(2)];
        self.axes = DMat3::from_cols_array_2d(
            &cube_rotation(k % 24).map(|(row, sign)| ([x, y, z][row] * sign).to_array()),
        )
        .transpose();
        self
    }

    /// For an input whose bounding box has a diagonal outside [2^-64, 2^64], a scaling by a
    /// power of two that brings the diagonal into [1, 2); None for every other input (and
    /// for an empty or non-finite one). The quality measures multiply three squared lengths,
    /// which overflow near 1e51 and underflow near 1e-51; a power of two scales without
    /// rounding, both ways, and leaves ordinary inputs untouched.
    pub fn rescaling(points: &[DVec3]) -> Option<Pose> {
        let (lo, hi) = crate::bounds::bounding_box(points)?;
        let extent = hi - lo;
        // Divided by its largest component first, so that the square cannot overflow.
        let largest = extent.max_element();
        if !(largest.is_finite() && largest > 0.0) {
            return None;
        }
        let diagonal = largest * (extent / largest).length();
        let window = 2f64.powi(64);
        if (1.0 / window..=window).contains(&diagonal) {
            return None;
        }
        // Within ±1000 the power of two is a normal number; the clamp only matters for
        // subnormal inputs, which come out smaller than [1, 2) but far from underflow.
        let exponent = (-diagonal.log2().floor()).clamp(-1000.0, 1000.0) as i32;
        Some(Pose {
            centre: DVec3::ZERO,
            axes: DMat3::IDENTITY,
            scale: 2f64.powi(exponent),
            rounded: false,
        })
    }

    /// A point in canonical coordinates (on the grid when the pose rounds).
    pub fn point_to_canonical(&self, x: DVec3) -> DVec3 {
        let y = self.axes * (x - self.centre) * self.scale;
        if self.rounded {
            y.map(|c| (c / GRID).round() * GRID)
        } else {
            y
        }
    }

    /// A point back from canonical coordinates.
    pub fn point_from_canonical(&self, y: DVec3) -> DVec3 {
        self.centre + self.axes.transpose() * (y / self.scale)
    }

    /// A length (a radius) in canonical units, rounded to 26 bits of mantissa (`RADIUS_BITS`)
    /// when the pose rounds.
    pub fn length_to_canonical(&self, l: f64) -> f64 {
        if self.rounded {
            round_to_bits(l * self.scale, RADIUS_BITS)
        } else {
            l * self.scale
        }
    }

    /// A length back from canonical units.
    pub fn length_from_canonical(&self, l: f64) -> f64 {
        l / self.scale
    }
}

/// The `k`-th (0..24) rotation that maps the coordinate axes onto each other, as the source
/// row and sign of each new row: the even permutations (identity, then the cyclic turns) with
/// an even number of sign flips first, then the odd ones with an odd number.
fn cube_rotation(k: usize) -> [(usize, f64); 3] {
    const EVEN: [[usize; 3]; 3] = [[0, 1, 2], [2, 0, 1], [1, 2, 0]];
    const ODD: [[usize; 3]; 3] = [[1, 0, 2], [0, 2, 1], [2, 1, 0]];
    const EVEN_SIGNS: [[f64; 3]; 4] = [
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ];
    const ODD_SIGNS: [[f64; 3]; 4] = [
        [-1.0, -1.0, -1.0],
        [-1.0, 1.0, 1.0],
        [1.0, -1.0, 1.0],
        [1.0, 1.0, -1.0],
    ];
    let (perm, signs) = if k < 12 {
        (EVEN[k % 3], EVEN_SIGNS[k / 3])
    } else {
        (ODD[(k - 12) % 3], ODD_SIGNS[(k - 12) / 3])
    };
    [0, 1, 2].map(|i| (perm[i], signs[i]))
}

/// `x` rounded to `bits` bits of mantissa (unchanged when zero or not finite).
fn round_to_bits(x: f64, bits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let step = 2f64.powi(x.abs().log2().floor() as i32 - bits);
    if step == 0.0 || !step.is_finite() {
        return x;
    }
    (x / step).round() * step
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An irregular point set: no symmetry, distinct principal moments.
    fn cloud() -> Vec<DVec3> {
        (0..40)
            .map(|i| {
                let t = i as f64;
                DVec3::new(
                    3.0 * (0.7 * t).sin() + 0.1 * t,
                    (1.3 * t).cos() + 0.02 * t * t,
                    0.5 * (2.1 * t).sin(),
                )
            })
            .collect()
    }

    fn moved(points: &[DVec3], axis: DVec3, angle: f64, scale: f64, shift: DVec3) -> Vec<DVec3> {
        let r = DMat3::from_axis_angle(axis.normalize(), angle);
        points.iter().map(|&p| r * p * scale + shift).collect()
    }

    #[test]
    fn canonical_coordinates_ignore_rigid_motions_and_scaling() {
        let points = cloud();
        let canonical = |p: &[DVec3]| {
            let pose = Pose::of_points(p).unwrap();
            p.iter()
                .map(|&x| pose.point_to_canonical(x))
                .collect::<Vec<_>>()
        };
        let reference = canonical(&points);
        let motions = [
            (
                DVec3::new(1.0, 2.0, 3.0),
                0.7,
                1.7,
                DVec3::new(0.3, -2.0, 5.0),
            ),
            (
                DVec3::new(-2.0, 1.0, 0.5),
                2.1,
                0.35,
                DVec3::new(10.0, 3.0, -1.0),
            ),
            (
                DVec3::Z,
                std::f64::consts::PI,
                1000.0,
                DVec3::new(-1e3, 0.0, 2e3),
            ),
        ];
        for (axis, angle, scale, shift) in motions {
            let copy = moved(&points, axis, angle, scale, shift);
            assert_eq!(canonical(&copy), reference, "motion about {axis}");
            let pose = Pose::of_points(&copy).unwrap();
            // Lengths scale with the input, and points come back where they were.
            let r = pose.length_to_canonical(0.25 * scale);
            assert!(
                (r - Pose::of_points(&points).unwrap().length_to_canonical(0.25)).abs() < 1e-7 * r
            );
            for &x in &copy {
                let back = pose.point_from_canonical(pose.point_to_canonical(x));
                assert!((back - x).length() < 1e-6 * scale, "{back} {x}");
            }
        }
        // The canonical pose is centred and of unit spread.
        let c = reference.iter().copied().sum::<DVec3>() / reference.len() as f64;
        assert!(c.length() < 1e-6, "{c}");
        let spread =
            reference.iter().map(|p| p.length_squared()).sum::<f64>() / reference.len() as f64;
        assert!((spread - 1.0).abs() < 1e-6, "{spread}");
    }

    #[test]
    fn rescaling_is_a_power_of_two_only_far_from_unit_size() {
        let points = cloud();
        assert_eq!(Pose::rescaling(&points), None);
        for k in [-300, -80, 70, 300] {
            let factor = 2f64.powi(k);
            let big: Vec<DVec3> = points.iter().map(|&p| p * factor).collect();
            let pose = Pose::rescaling(&big).expect("far from unit size");
            // The scale is a power of two and undoes the factor's size up to the window.
            assert_eq!(pose.scale.log2().fract(), 0.0, "{}", pose.scale);
            for (&p, &q) in points.iter().zip(&big) {
                let y = pose.point_to_canonical(q);
                assert_eq!(pose.point_from_canonical(y), q, "exact both ways");
                assert_eq!(y, q * pose.scale, "no rounding");
                assert_eq!(
                    y,
                    p * (factor * pose.scale),
                    "a power of two times the input"
                );
            }
            let diagonal = {
                let (lo, hi) = big
                    .iter()
                    .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| {
                        (lo.min(p), hi.max(p))
                    });
                pose.length_to_canonical((hi - lo).length())
            };
            assert!((1.0..2.0).contains(&diagonal), "k = {k}: {diagonal}");
        }
        assert_eq!(Pose::rescaling(&[]), None);
        assert_eq!(Pose::rescaling(&[DVec3::ONE; 3]), None);
        assert_eq!(Pose::rescaling(&[DVec3::ZERO, DVec3::NAN]), None);
    }

    #[test]
    fn degenerate_inputs_get_a_usable_pose() {
        assert_eq!(Pose::of_points(&[]), None);
        assert_eq!(Pose::of_points(&[DVec3::NAN, DVec3::ONE]), None);
        assert_eq!(Pose::of_points(&[DVec3::ONE; 3]), None);
        // Finite, but its moments overflow.
        assert_eq!(
            Pose::of_points(&[DVec3::splat(-1e200), DVec3::splat(1e200)]),
            None
        );
        // A straight row of points: any rotation about it is a symmetry; the pose is still a
        // proper rotation that maps the row onto the first axis.
        let row: Vec<DVec3> = (0..5).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
        let pose = Pose::of_points(&row).unwrap();
        assert!((pose.axes.determinant() - 1.0).abs() < 1e-12);
        let y = pose.point_to_canonical(row[4]);
        assert!(y.y.abs() < 1e-7 && y.z.abs() < 1e-7 && y.x > 0.0, "{y}");
        assert_eq!(round_to_bits(0.0, 26), 0.0);
        assert_eq!(round_to_bits(1.0 + 1e-12, 26), 1.0);
    }

    #[test]
    fn the_24_turns_are_the_rotations_of_the_axes() {
        let pose = Pose::of_points(&cloud()).unwrap();
        let mut seen: Vec<DMat3> = Vec::new();
        for k in 0..24 {
            let a = pose.turned(k).axes;
            // A proper rotation whose rows are the original rows, permuted and signed.
            assert!((a.determinant() - 1.0).abs() < 1e-12, "{k}");
            for row in [a.row(0), a.row(1), a.row(2)] {
                let matches = [pose.axes.row(0), pose.axes.row(1), pose.axes.row(2)]
                    .iter()
                    .filter(|r| (row - **r).length() < 1e-12 || (row + **r).length() < 1e-12)
                    .count();
                assert_eq!(matches, 1, "{k}");
            }
            assert!(seen.iter().all(|b| !b.abs_diff_eq(a, 0.5)), "{k}");
            seen.push(a);
        }
        assert_eq!(pose.turned(0), pose);
        assert_eq!(pose.turned(24), pose);
        // The first two turns are the cyclic ones: x → y → z → x.
        let once = pose.turned(1).axes;
        assert!((once.row(1) - pose.axes.row(0)).length() < 1e-12);
        assert!((once.row(2) - pose.axes.row(1)).length() < 1e-12);
        assert!((once.row(0) - pose.axes.row(2)).length() < 1e-12);
    }
}
