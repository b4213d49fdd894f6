//! The scaled Jacobian of four hexes at a time, for the passes over whole meshes (reports,
//! stage qualities, inversion checks): plain per-lane arithmetic on [`F64x4`] that the
//! compiler turns into packed instructions, and one square root and nine divisions per hex
//! instead of [`super::scaled_jacobian`]'s thirteen and thirty-seven (the edges are not
//! rescaled unless their lengths are extreme). The values agree with
//! it to rounding (tested), not bit for bit; the optimizer keeps the one-hex form, whose
//! comparisons decide its moves, so that its meshes do not change with this pass.

use crate::lanes::{F64x4, Vec3, gather};
use glam::DVec3;

use super::DEGENERATE_EDGE_REL;

/// The 12 edges of four hexes (VTK order): bottom ring, top ring, verticals — in the order
/// and direction of [`super::scaled_jacobian`]'s.
fn hex_edges(p: &[Vec3; 8]) -> [Vec3; 12] {
    [
        p[1].sub(p[0]),
        p[2].sub(p[1]),
        p[3].sub(p[2]),
        p[0].sub(p[3]),
        p[5].sub(p[4]),
        p[6].sub(p[5]),
        p[7].sub(p[6]),
        p[4].sub(p[7]),
        p[4].sub(p[0]),
        p[5].sub(p[1]),
        p[6].sub(p[2]),
        p[7].sub(p[3]),
    ]
}

/// The longest squared edge, per lane, for which the corner terms are computed from the raw
/// edges: products of three squared lengths of edges between 10⁻³⁰ and 10³⁰ (and down to
/// 10⁻¹² of the longest, the degenerate bound) stay far from overflow and underflow.
const RAW_RANGE2: std::ops::RangeInclusive<f64> = 1e-60..=1e60;

/// The scaled Jacobians of the first four of `hexes` (node indices into `positions`, VTK
/// order); see [`super::scaled_jacobian`] for the definition.
#[inline(always)]
pub(super) fn scaled_jacobians_x4(positions: &[DVec3], hexes: &[[u32; 8]]) -> [f64; 4] {
    let p: [Vec3; 8] =
        std::array::from_fn(|k| gather(std::array::from_fn(|i| positions[hexes[i][k] as usize])));
    let raw = hex_edges(&p);
    let l = squared_lengths(&raw);
    let longest2 = l.iter().fold(F64x4::splat(0.0), |m, &v| m.max(v));
    let rel2 = DEGENERATE_EDGE_REL * DEGENERATE_EDGE_REL;
    if longest2.0.iter().all(|m| RAW_RANGE2.contains(m)) {
        return least_corner(&raw, &l, longest2 * F64x4::splat(rel2));
    }
    // Scaled so that the longest edge is 1. A zero or non-finite longest edge (which the
    // range test above sends here) makes the lane NaN, which the mask turns into −1.
    let unit = F64x4::splat(1.0) / longest2.sqrt();
    let e = per_edge(|i| raw[i].scale(unit));
    least_corner(&e, &squared_lengths(&e), F64x4::splat(rel2))
}

/// `[f(0), …, f(11)]`, written out: an array `map` or `from_fn` here was not inlined, and
/// was not compiled for AVX2 with its caller.
#[inline(always)]
fn per_edge<T>(f: impl Fn(usize) -> T) -> [T; 12] {
    [
        f(0),
        f(1),
        f(2),
        f(3),
        f(4),
        f(5),
        f(6),
        f(7),
        f(8),
        f(9),
        f(10),
        f(11),
    ]
}

/// The squared lengths of 12 edges.
#[inline(always)]
fn squared_lengths(e: &[Vec3; 12]) -> [F64x4; 12] {
    per_edge(|i| e[i].dot(e[i]))
}

/// The smallest of the 9 corner terms of four hexes given their 12 edges `e` and squared
/// lengths `l` (clamped to [−1, 1]); −1 in the lanes where an edge or principal axis is not
/// longer than `tiny2` (squared), or not finite.
#[inline(always)]
fn least_corner(e: &[Vec3; 12], l: &[F64x4; 12], tiny2: F64x4) -> [f64; 4] {
    // The principal axes (Verdict's centre term) as sums of the edges.
    let x = e[0].sub(e[2]).add(e[4]).sub(e[6]);
    let y = e[1].sub(e[3]).add(e[5]).sub(e[7]);
    let z = e[8].add(e[9]).add(e[10]).add(e[11]);
    let (lx, ly, lz) = (x.dot(x), y.dot(y), z.dot(z));
    let det = |a: Vec3, b: Vec3, c: Vec3| a.dot(b.cross(c));
    // The 8 corners and the centre: det(a, b, c) with the signs folded in, and
    // |a|² |b|² |c|².
    let dets = [
        -det(e[0], e[3], e[8]),
        -det(e[1], e[0], e[9]),
        -det(e[2], e[1], e[10]),
        -det(e[3], e[2], e[11]),
        det(e[7], e[4], e[8]),
        det(e[4], e[5], e[9]),
        det(e[5], e[6], e[10]),
        det(e[6], e[7], e[11]),
        det(x, y, z),
    ];
    let lengths2 = [
        l[0] * l[3] * l[8],
        l[1] * l[0] * l[9],
        l[2] * l[1] * l[10],
        l[3] * l[2] * l[11],
        l[7] * l[4] * l[8],
        l[4] * l[5] * l[9],
        l[5] * l[6] * l[10],
        l[6] * l[7] * l[11],
        lx * ly * lz,
    ];
    // The smallest det / √lengths² is the smallest signed square det·|det| / lengths²
    // (monotone in it): one square root per hex instead of one per corner.
    let least = dets
        .iter()
        .zip(&lengths2)
        .fold(F64x4::splat(f64::INFINITY), |m, (&d, &l2)| {
            m.min(d * d.abs() / l2)
        });
    let best = least.abs().sqrt().with_sign_of(least);
    let best = best.max(F64x4::splat(-1.0)).min(F64x4::splat(1.0));
    // A (near) zero-length edge or principal axis, or a non-finite one (NaN fails every
    // comparison), gives −1.
    // (A plain loop: the chained iterator's fold was not inlined.)
    let mut valid = F64x4::splat(1.0);
    for &v in l.iter().chain(&[lx, ly, lz]) {
        valid = v.select_gt(tiny2, valid, F64x4::splat(0.0));
    }
    valid
        .select_gt(F64x4::splat(0.5), best, F64x4::splat(-1.0))
        .0
}

/// [`super::scaled_jacobian`] of four hexes: in each lane its operations in its order (so
/// each value is its value bit for bit, tested), the early returns as masks. The optimizer's
/// comparisons decide on these values.
pub(crate) fn scaled_jacobians_exact_x4(p: &[[DVec3; 8]; 4]) -> [f64; 4] {
    let node = |i: usize| gather(std::array::from_fn(|lane| p[lane][i]));
    let n: [Vec3; 8] = std::array::from_fn(node);
    let raw = hex_edges(&n);
    let len2 = raw.map(|e| e.dot(e));
    let longest2 = len2
        .iter()
        .fold(F64x4::splat(0.0), |m, &l| m.zip(l, f64::max));
    let tiny2 = longest2 * F64x4::splat(DEGENERATE_EDGE_REL) * F64x4::splat(DEGENERATE_EDGE_REL);
    let u: [Vec3; 12] = std::array::from_fn(|i| raw[i].div(len2[i].sqrt()));
    let det = |a: Vec3, b: Vec3, c: Vec3| a.dot(b.cross(c));
    let corners = [
        det(u[0], u[3].neg(), u[8]),
        det(u[1], u[0].neg(), u[9]),
        det(u[2], u[1].neg(), u[10]),
        det(u[3], u[2].neg(), u[11]),
        det(u[7].neg(), u[4], u[8].neg()),
        det(u[4].neg(), u[5], u[9].neg()),
        det(u[5].neg(), u[6], u[10].neg()),
        det(u[6].neg(), u[7], u[11].neg()),
    ];
    let best = corners
        .iter()
        .fold(F64x4::splat(f64::INFINITY), |m, &c| m.zip(c, f64::min));
    let sum = |a: usize, b: usize, c: usize, d: usize| n[a].add(n[b]).add(n[c]).add(n[d]);
    let x = sum(1, 2, 5, 6).sub(sum(0, 3, 4, 7));
    let y = sum(2, 3, 6, 7).sub(sum(0, 1, 4, 5));
    let z = sum(4, 5, 6, 7).sub(sum(0, 1, 2, 3));
    let (lx, ly, lz) = (x.dot(x), y.dot(y), z.dot(z));
    let centre = det(x, y, z) / (lx * ly * lz).sqrt();
    std::array::from_fn(|lane| {
        let at = |v: F64x4| v.0[lane];
        let (longest2, tiny2) = (at(longest2), at(tiny2));
        let degenerate = longest2 == 0.0
            || !longest2.is_finite()
            || len2.iter().any(|&l| at(l) <= tiny2)
            || at(lx) <= tiny2
            || at(ly) <= tiny2
            || at(lz) <= tiny2;
        if degenerate {
            -1.0
        } else {
            at(best).min(at(centre)).clamp(-1.0, 1.0)
        }
    })
}
