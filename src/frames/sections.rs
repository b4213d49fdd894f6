//! Frames turned to follow the shape of the cross-sections of a target surface.
//!
//! A chunk's section is four quads whose edges at the centre point along the frame's normal
//! and the quarter turns of it. On a round tube any turn is as good as another, but an
//! elongated section (a flat part of a surface) stretches the quads along its long axis: when
//! their edges lie along that axis they only lengthen, when they lie across it at 45° they
//! shear. On an elliptic cylinder of aspect 3 meshed from its axis, the mean scaled Jacobian
//! was 0.910 with the section's axes along the frame's and 0.835 with them 45° apart.
//!
//! [`section_axes`] measures each section's principal axes by casting rays in the plane
//! normal to the skeleton, and [`alignment_twists`] turns the frames of a branch towards them,
//! as far as a twist between neighbouring sections stays gentle and the branch's ends (fixed
//! by the quads of their connection surfaces) allow.

use super::SectionAxis;
use crate::skeleton::{Incidence, Skeleton};
use glam::DVec3;
use rayon::prelude::*;

/// Rays cast round each section.
const SECTION_RAYS: usize = 16;

/// A ray that meets the surface farther than this many radii away (or never) counts as
/// meeting it there: it has left through a gap, or run along another part.
const RAY_CAP_RADII: f64 = 4.0;

/// A vertex with a ray meeting the surface nearer than this many radii lies on it, as does
/// an extremity with a ray meeting nothing (on a flat end, the rays run along it): its section
/// is not measured.
const ON_SURFACE_RADII: f64 = 0.1;

/// Sections whose principal axes differ less than this in length (ratio) get no preferred
/// turn; from `FULL_WEIGHT_ASPECT` on, the full weight.
const MIN_ASPECT: f64 = 1.1;
const FULL_WEIGHT_ASPECT: f64 = 1.6;

/// How much a twist between neighbouring sections costs against a misaligned section: the
/// energy of an edge is `TWIST_STIFFNESS · (Δangle · r / h)²` (a twist's shear at the wall,
/// r the radius and h the edge length), a vertex's `weight · (misalignment)²`.
const TWIST_STIFFNESS: f64 = 10.0;

/// The principal axes of the section of `surface` through each joint and extremity of
/// `skeleton` (vertices of degree 1 and 2; branching points get none, nor does a vertex on
/// the surface, like an extremity on a flat end, whose rays run along it), from where `ray`
/// (origin, direction → distance along it to the surface, in units of the direction) meets
/// the surface in the plane normal to the skeleton there.
pub fn section_axes(
    skeleton: &Skeleton,
    incident: &Incidence,
    ray: &(dyn Fn(DVec3, DVec3) -> Option<f64> + Sync),
) -> Vec<SectionAxis> {
    (0..skeleton.positions.len())
        .into_par_iter()
        .with_min_len(32)
        .map(|v| section_axis(skeleton, incident, v, ray).unwrap_or_default())
        .collect()
}

fn section_axis(
    skeleton: &Skeleton,
    incident: &Incidence,
    v: usize,
    ray: &(dyn Fn(DVec3, DVec3) -> Option<f64> + Sync),
) -> Option<SectionAxis> {
    let p = skeleton.positions[v];
    let r = skeleton.radii[v];
    let edges = &incident[v];
    if edges.is_empty() || edges.len() > 2 || !(r > 0.0 && r.is_finite()) {
        return None;
    }
    // The tangent: the mean of the unit directions through the vertex.
    let mut tangent = DVec3::ZERO;
    for (k, &e) in edges.iter().enumerate() {
        let [a, b] = skeleton.edges[e as usize];
        let other = if a as usize == v { b } else { a };
        let d = (skeleton.positions[other as usize] - p).normalize_or_zero();
        tangent += if k == 0 { -d } else { d };
    }
    let tangent = tangent.try_normalize()?;
    let u = tangent.any_orthonormal_vector();
    let w = tangent.cross(u);
    let cap = RAY_CAP_RADII * r;
    // Second moments of the section's boundary points, in the (u, w) plane.
    let (mut uu, mut uw, mut ww) = (0.0, 0.0, 0.0);
    for k in 0..SECTION_RAYS {
        let angle = std::f64::consts::TAU * k as f64 / SECTION_RAYS as f64;
        let (s, c) = angle.sin_cos();
        let dist = match ray(p, c * u + s * w) {
            Some(t) if t >= ON_SURFACE_RADII * r => t.min(cap),
            // On the surface: an extremity on a flat end, whose rays run along it.
            Some(_) => return None,
            None if edges.len() == 1 => return None,
            None => cap,
        };
        let (x, y) = (dist * c, dist * s);
        uu += x * x;
        uw += x * y;
        ww += y * y;
    }
    // The eigenvalues of [[uu, uw], [uw, ww]] and the direction of the larger.
    let half_gap = (0.25 * (uu - ww).powi(2) + uw * uw).sqrt();
    let mean = 0.5 * (uu + ww);
    let (large, small) = (mean + half_gap, mean - half_gap);
    if !(small > 0.0 && large.is_finite()) {
        return None;
    }
    let aspect = (large / small).sqrt();
    let weight = ((aspect - MIN_ASPECT) / (FULL_WEIGHT_ASPECT - MIN_ASPECT)).clamp(0.0, 1.0);
    let theta = 0.5 * (2.0 * uw).atan2(uu - ww);
    let axis = theta.cos() * u + theta.sin() * w;
    Some(SectionAxis { axis, weight })
}

/// The extra turns about the tangent that bring a branch's frames towards its sections' axes:
/// `misalignment[i]` is the signed angle from frame i to the nearest quarter turn of its
/// section's axis (in [−π/4, π/4]), `weight[i]` how much that section wants it (0: not at
/// all), `stiffness[e]` the edge's r / h. A fixed start keeps its frame (its turn is 0); a fixed
/// end may turn by a whole number of quarter turns only (its connection's quads are matched
/// modulo a quarter turn). Minimizes the weighted squared misalignments plus
/// [`TWIST_STIFFNESS`] times the squared twists, with the misalignments unwrapped along the
/// branch so that the turns follow them continuously.
pub fn alignment_twists(
    misalignment: &[f64],
    weight: &[f64],
    stiffness: &[f64],
    start_fixed: bool,
    end_fixed: bool,
) -> Vec<f64> {
    let n = misalignment.len();
    if n == 0 || weight.len() != n || stiffness.len() + 1 != n {
        return vec![0.0; n];
    }
    let quarter = std::f64::consts::FRAC_PI_2;
    // Each wanted turn is the quarter turn of its misalignment nearest to the one before.
    let mut target = vec![0.0; n];
    let mut last: Option<f64> = start_fixed.then_some(0.0);
    for i in 0..n {
        let m = misalignment[i];
        target[i] = match last {
            Some(l) => m + quarter * ((l - m) / quarter).round(),
            None => m,
        };
        if weight[i] > 0.0 {
            last = Some(target[i]);
        }
    }
    let k: Vec<f64> = stiffness.iter().map(|s| TWIST_STIFFNESS * s * s).collect();
    if !end_fixed {
        return solve_twists(&target, weight, &k, start_fixed, None).0;
    }
    // A fixed end may take either whole quarter turn next to the last wanted one (or none):
    // the one of least energy, so that a wish near the start does not turn the whole branch.
    let last = last.unwrap_or(0.0) / quarter;
    let mut best: Option<(f64, Vec<f64>)> = None;
    for end in [last.floor(), last.ceil(), 0.0] {
        let (turns, energy) = solve_twists(&target, weight, &k, start_fixed, Some(end * quarter));
        if best.as_ref().is_none_or(|(e, _)| energy < *e) {
            best = Some((energy, turns));
        }
    }
    best.map_or_else(|| vec![0.0; n], |(_, turns)| turns)
}

/// The turns minimizing `Σ weight·(turn − target)² + Σ k·(Δturn)²` with the given ends, and
/// that energy (infinite when the solve fails).
fn solve_twists(
    target: &[f64],
    weight: &[f64],
    k: &[f64],
    start_fixed: bool,
    end: Option<f64>,
) -> (Vec<f64>, f64) {
    let n = target.len();
    // The normal equations: tridiagonal, with fixed values on their own rows.
    let (mut lower, mut diag, mut upper, mut rhs) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        if i == 0 && start_fixed {
            diag[i] = 1.0;
            continue;
        }
        if i == n - 1
            && let Some(end) = end
        {
            diag[i] = 1.0;
            rhs[i] = end;
            continue;
        }
        let w = weight[i].max(0.0);
        // A little pull towards no turn keeps a branch without preferences determined.
        diag[i] = w + 1e-9;
        rhs[i] = w * target[i];
        if i > 0 {
            diag[i] += k[i - 1];
            lower[i] = -k[i - 1];
        }
        if i + 1 < n {
            diag[i] += k[i];
            upper[i] = -k[i];
        }
    }
    solve_tridiagonal(&lower, &diag, &upper, &mut rhs);
    let energy = (0..n)
        .map(|i| weight[i].max(0.0) * (rhs[i] - target[i]).powi(2))
        .chain((0..n - 1).map(|e| k[e] * (rhs[e + 1] - rhs[e]).powi(2)))
        .sum::<f64>();
    if energy.is_finite() {
        (rhs, energy)
    } else {
        (vec![0.0; n], f64::INFINITY)
    }
}

/// Thomas's algorithm for a diagonally dominant tridiagonal system; the solution replaces
/// `rhs`.
fn solve_tridiagonal(lower: &[f64], diag: &[f64], upper: &[f64], rhs: &mut [f64]) {
    let n = rhs.len();
    let mut c = vec![0.0; n];
    let mut denom = diag[0];
    c[0] = upper[0] / denom;
    rhs[0] /= denom;
    for i in 1..n {
        denom = diag[i] - lower[i] * c[i - 1];
        c[i] = upper[i] / denom;
        rhs[i] = (rhs[i] - lower[i] * rhs[i - 1]) / denom;
    }
    for i in (0..n - 1).rev() {
        rhs[i] -= c[i] * rhs[i + 1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn straight(n: usize) -> Skeleton {
        Skeleton {
            positions: (0..n).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect(),
            radii: vec![1.0; n],
            edges: (0..n as u32 - 1).map(|i| [i, i + 1]).collect(),
        }
    }

    /// The distance from `o` along `d` to the elliptic cylinder y²/a² + z²/b² = 1 about x,
    /// turned by `phi` about x.
    fn elliptic(a: f64, b: f64, phi: f64) -> impl Fn(DVec3, DVec3) -> Option<f64> + Sync {
        move |o: DVec3, d: DVec3| {
            let (s, c) = phi.sin_cos();
            let local = |v: DVec3| DVec3::new(v.x, c * v.y + s * v.z, -s * v.y + c * v.z);
            let (o, d) = (local(o), local(d));
            let qa = d.y * d.y / (a * a) + d.z * d.z / (b * b);
            let qb = 2.0 * (o.y * d.y / (a * a) + o.z * d.z / (b * b));
            let qc = o.y * o.y / (a * a) + o.z * o.z / (b * b) - 1.0;
            let disc = qb * qb - 4.0 * qa * qc;
            (qa > 0.0 && disc >= 0.0).then(|| (-qb + disc.sqrt()) / (2.0 * qa))
        }
    }

    #[test]
    fn an_elliptic_section_has_its_long_axis_and_full_weight() {
        let skeleton = straight(5);
        let incident = skeleton.incident_edges();
        for phi in [0.0, 0.3, 1.0, 2.5] {
            let axes = section_axes(&skeleton, &incident, &elliptic(3.0, 1.0, phi));
            let long = DVec3::new(0.0, phi.cos(), phi.sin());
            for s in &axes {
                // Sixteen rays see the ellipse's axis to within a degree (0.3° at 0.3 rad).
                assert!(
                    s.axis.dot(long).abs() > 1f64.to_radians().cos(),
                    "{phi}: {s:?}"
                );
                assert_eq!(s.weight, 1.0);
            }
        }
    }

    #[test]
    fn a_round_section_wants_no_turn() {
        let skeleton = straight(4);
        let incident = skeleton.incident_edges();
        let axes = section_axes(&skeleton, &incident, &elliptic(1.0, 1.0, 0.0));
        assert!(axes.iter().all(|s| s.weight == 0.0), "{axes:?}");
    }

    #[test]
    fn branching_points_and_rays_that_miss_get_no_axis() {
        // A star: its centre has degree 3.
        let star = Skeleton {
            positions: vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
            radii: vec![1.0; 4],
            edges: vec![[0, 1], [0, 2], [0, 3]],
        };
        let incident = star.incident_edges();
        let axes = section_axes(&star, &incident, &elliptic(3.0, 1.0, 0.0));
        assert_eq!(axes[0].weight, 0.0);
        // Every ray missing: all at the cap, a round section.
        let none = section_axes(&star, &incident, &|_, _| None);
        assert!(none.iter().all(|s| s.weight == 0.0));
    }

    #[test]
    fn twists_follow_wanted_turns_between_fixed_ends() {
        let n = 21;
        let want = vec![0.6; n];
        let weight = vec![1.0; n];
        // Edges twice as long as the radius: a twist spreads over a couple of them.
        let stiffness = vec![0.5; n - 1];
        let c = alignment_twists(&want, &weight, &stiffness, true, true);
        assert_eq!(c[0], 0.0);
        assert_eq!(c[n - 1], 0.0);
        // The middle reaches the wanted turn; no twist between neighbours is abrupt.
        assert!((c[n / 2] - 0.6).abs() < 0.01, "{c:?}");
        assert!(c.windows(2).all(|w| (w[1] - w[0]).abs() < 0.3), "{c:?}");
        // With a free end, the end follows too.
        let free = alignment_twists(&want, &weight, &stiffness, true, false);
        assert!((free[n - 1] - 0.6).abs() < 0.01, "{free:?}");
        // Without any wish, no turn.
        let none = alignment_twists(&want, &vec![0.0; n], &stiffness, true, false);
        assert!(none.iter().all(|x| x.abs() < 1e-6), "{none:?}");
    }

    #[test]
    fn wanted_turns_are_unwrapped_across_the_quarter_turn() {
        // The section's axis turns steadily past 45°: the misalignments jump from π/4 to
        // −π/4, the turns must not.
        let n = 16;
        let turns: Vec<f64> = (0..n).map(|i| 0.1 * i as f64).collect();
        let want: Vec<f64> = turns
            .iter()
            .map(|t| t - FRAC_PI_2 * (t / FRAC_PI_2).round())
            .collect();
        assert!(want.iter().any(|w| *w < -FRAC_PI_4 + 0.2));
        let c = alignment_twists(&want, &vec![1.0; n], &vec![0.1; n - 1], false, false);
        for (ci, t) in c.iter().zip(&turns) {
            assert!((ci - t).abs() < 0.05, "{c:?}");
        }
    }

    #[test]
    fn a_fixed_end_turns_by_whole_quarter_turns_only() {
        let n = 30;
        let turns: Vec<f64> = (0..n).map(|i| 0.06 * i as f64).collect();
        let want: Vec<f64> = turns
            .iter()
            .map(|t| t - FRAC_PI_2 * (t / FRAC_PI_2).round())
            .collect();
        let c = alignment_twists(&want, &vec![1.0; n], &vec![0.2; n - 1], true, true);
        let end = c[n - 1] / FRAC_PI_2;
        assert!(
            (end - end.round()).abs() < 1e-12 && end.round() == 1.0,
            "{c:?}"
        );
    }
}
