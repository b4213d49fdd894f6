//! Closed triangle surfaces generated in code for the tests: tubes swept along a centreline
//! with hemispherical or flat ends, and tori.

use crate::surface::TriangleSurface;
use glam::DVec3;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Reverses every triangle when the enclosed signed volume is negative, so that the surface
/// is outward-oriented.
fn orient_outward(mut s: TriangleSurface) -> TriangleSurface {
    let vol: f64 = s
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| s.positions[v as usize]);
            a.dot(b.cross(c))
        })
        .sum();
    if vol < 0.0 {
        for t in &mut s.triangles {
            t.swap(1, 2);
        }
    }
    s
}

/// A torus around the z axis: core circle of radius `big`, tube radius `small`.
pub(crate) fn torus(big: f64, small: f64, n_u: u32, n_v: u32) -> TriangleSurface {
    let mut positions = Vec::new();
    for i in 0..n_u {
        let u = TAU * i as f64 / n_u as f64;
        for j in 0..n_v {
            let v = TAU * j as f64 / n_v as f64;
            let rho = big + small * v.cos();
            positions.push(DVec3::new(rho * u.cos(), rho * u.sin(), small * v.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % n_u) * n_v + (j % n_v);
    let mut triangles = Vec::new();
    for i in 0..n_u {
        for j in 0..n_v {
            triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    orient_outward(TriangleSurface {
        positions,
        triangles,
    })
}

/// A tube of radius `r` around the polyline `centre` (at least two points), closed by
/// hemispheres, with `n_around` vertices per ring.
pub(crate) fn tube(centre: &[DVec3], r: f64, n_around: u32) -> TriangleSurface {
    swept(centre, r, n_around, true)
}

/// A tube of radius `r` around the polyline `centre`, closed by flat discs (a cylinder's
/// ends), with `n_around` vertices per ring.
pub(crate) fn flat_tube(centre: &[DVec3], r: f64, n_around: u32) -> TriangleSurface {
    swept(centre, r, n_around, false)
}

fn swept(centre: &[DVec3], r: f64, n_around: u32, hemispheres: bool) -> TriangleSurface {
    let n = centre.len();
    let tangent = |i: usize| (centre[(i + 1).min(n - 1)] - centre[i.saturating_sub(1)]).normalize();
    let t0 = tangent(0);
    let mut u = t0.any_orthonormal_vector();
    // Rings as (centre, u, w, radius).
    let mut rings = Vec::new();
    let cap = if hemispheres {
        (n_around / 4).max(2)
    } else {
        0
    };
    let w0 = t0.cross(u);
    for k in 1..=cap {
        let th = FRAC_PI_2 * k as f64 / (cap + 1) as f64;
        rings.push((centre[0] - t0 * r * th.cos(), u, w0, r * th.sin()));
    }
    for i in 0..n {
        let t = tangent(i);
        u = (u - t * u.dot(t)).normalize();
        rings.push((centre[i], u, t.cross(u), r));
    }
    let tn = tangent(n - 1);
    let wn = tn.cross(u);
    for k in (1..=cap).rev() {
        let th = FRAC_PI_2 * k as f64 / (cap + 1) as f64;
        rings.push((centre[n - 1] + tn * r * th.cos(), u, wn, r * th.sin()));
    }
    let pole = if hemispheres { r } else { 0.0 };
    let mut positions = vec![centre[0] - t0 * pole];
    for &(c, u, w, rho) in &rings {
        for j in 0..n_around {
            let a = TAU * j as f64 / n_around as f64;
            positions.push(c + (u * a.cos() + w * a.sin()) * rho);
        }
    }
    positions.push(centre[n - 1] + tn * pole);
    let last = positions.len() as u32 - 1;
    let id = |ring: u32, j: u32| 1 + ring * n_around + j % n_around;
    let mut triangles = Vec::new();
    for j in 0..n_around {
        triangles.push([0, id(0, j + 1), id(0, j)]);
    }
    for ring in 0..rings.len() as u32 - 1 {
        for j in 0..n_around {
            triangles.push([id(ring, j), id(ring, j + 1), id(ring + 1, j + 1)]);
            triangles.push([id(ring, j), id(ring + 1, j + 1), id(ring + 1, j)]);
        }
    }
    let top = rings.len() as u32 - 1;
    for j in 0..n_around {
        triangles.push([last, id(top, j), id(top, j + 1)]);
    }
    orient_outward(TriangleSurface {
        positions,
        triangles,
    })
}

/// Points from `a` to `b`, `steps` segments.
pub(crate) fn segment(a: DVec3, b: DVec3, steps: u32) -> Vec<DVec3> {
    (0..=steps)
        .map(|i| a.lerp(b, i as f64 / steps as f64))
        .collect()
}

/// An L: a straight leg along +x, a quarter-circle bend of radius `bend`, a leg along +y.
pub(crate) fn l_centreline(leg: f64, bend: f64, step: f64) -> Vec<DVec3> {
    let mut pts = segment(
        DVec3::ZERO,
        DVec3::new(leg, 0.0, 0.0),
        (leg / step).ceil() as u32,
    );
    let arc = ((FRAC_PI_2 * bend) / step).ceil() as u32;
    for k in 1..=arc {
        let a = FRAC_PI_2 * k as f64 / arc as f64;
        pts.push(DVec3::new(
            leg + bend * a.sin(),
            bend * (1.0 - a.cos()),
            0.0,
        ));
    }
    let start = DVec3::new(leg + bend, bend, 0.0);
    let legs = (leg / step).ceil() as u32;
    pts.extend(
        segment(start, start + DVec3::new(0.0, leg, 0.0), legs)
            .into_iter()
            .skip(1),
    );
    pts
}
