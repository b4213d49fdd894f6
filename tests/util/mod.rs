//! Shared test helpers: programmatic skeletons and mesh invariant checks.
#![allow(dead_code)]

use glam::DVec3;
use tubehex::Skeleton;
use tubehex::hexmesh::{HexMesh, check_topology};

/// Path of the shared data folder, or None (with a message) when absent.
pub fn shared_data(sub: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(sub);
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

/// The self-made skeleton `tests/data/{name}.json`.
pub fn self_made(name: &str) -> Skeleton {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(format!("{name}.json"));
    tubehex::skeleton::read_skeleton(&path, &Default::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .0
}

/// A skeleton of straight arms from the origin in the given directions, `segments` edges each
/// of length `len / segments`, radius `r`.
pub fn star(dirs: &[DVec3], len: f64, segments: usize, r: f64) -> Skeleton {
    let mut s = Skeleton {
        positions: vec![DVec3::ZERO],
        radii: vec![r],
        edges: vec![],
    };
    for d in dirs {
        let d = d.normalize();
        let mut prev = 0u32;
        for k in 1..=segments {
            s.positions.push(d * len * k as f64 / segments as f64);
            s.radii.push(r);
            let id = s.positions.len() as u32 - 1;
            s.edges.push([prev, id]);
            prev = id;
        }
    }
    s
}

/// Unit directions spread on the sphere (Fibonacci lattice).
pub fn fibonacci(n: usize) -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = golden * i as f64;
            DVec3::new(r * t.cos(), r * t.sin(), z)
        })
        .collect()
}

/// Asserts the invariants every coarse mesh must satisfy, for a skeleton with `cycles`
/// independent cycles and `components` components.
pub fn assert_valid_mesh(mesh: &HexMesh, cycles: usize, components: usize) {
    assert_valid_topology(mesh, cycles, components);
    assert_no_duplicate_vertices(mesh);
}

/// Asserts valid topology, genus and component count.
pub fn assert_valid_topology(mesh: &HexMesh, cycles: usize, components: usize) {
    let t = check_topology(mesh);
    assert!(t.is_valid(), "{t:?}");
    assert_eq!(t.boundary_components, components, "{t:?}");
    assert_eq!(t.boundary_genus, cycles as i64, "{t:?}");
}

/// Asserts that mesh vertices are pairwise distinct (relative tolerance).
pub fn assert_no_duplicate_vertices(mesh: &HexMesh) {
    // No duplicate vertices: positions are pairwise distinct (relative tolerance).
    let diag = {
        let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
        for p in &mesh.positions {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (hi - lo).length()
    };
    let tol = 1e-9 * diag;
    let mut sorted: Vec<DVec3> = mesh.positions.clone();
    sorted.sort_by(|a, b| a.x.total_cmp(&b.x));
    for i in 0..sorted.len() {
        for j in i + 1..sorted.len() {
            if sorted[j].x - sorted[i].x > tol {
                break;
            }
            assert!(
                (sorted[j] - sorted[i]).length() > tol,
                "duplicate vertex at {:?}",
                sorted[i]
            );
        }
    }
}

/// Whether two distinct skeleton vertices sit at the same place (overlapping tubes in the
/// input: their mesh vertices coincide too, legitimately).
pub fn has_coincident_vertices(s: &Skeleton) -> bool {
    let tol = 1e-9 * s.bbox_diagonal();
    let mut p = s.positions.clone();
    p.sort_by(|a, b| a.x.total_cmp(&b.x));
    (0..p.len()).any(|i| {
        (i + 1..p.len())
            .take_while(|&j| p[j].x - p[i].x <= tol)
            .any(|j| (p[j] - p[i]).length() <= tol)
    })
}

/// Whether `p` lies inside some hex of `mesh`: the trilinear map of a hex whose bounding box
/// holds `p` is inverted by Newton's method, and `p` is inside when its parameters lie in
/// [0, 1]³ (to 1e-6).
pub fn point_in_mesh(mesh: &HexMesh, p: DVec3) -> bool {
    // Parametric corners in VTK node order.
    const CORNERS: [[f64; 3]; 8] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    mesh.hexes.iter().any(|h| {
        let x = h.map(|v| mesh.positions[v as usize]);
        let (lo, hi) = x
            .iter()
            .fold((x[0], x[0]), |(lo, hi), q| (lo.min(*q), hi.max(*q)));
        let pad = (hi - lo) * 1e-6;
        if p.cmplt(lo - pad).any() || p.cmpgt(hi + pad).any() {
            return false;
        }
        let mut u = DVec3::splat(0.5);
        for _ in 0..30 {
            let (mut f, mut du, mut dv, mut dw) =
                (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
            for (c, xc) in CORNERS.iter().zip(&x) {
                let w = |k: usize, t: f64| if c[k] == 1.0 { t } else { 1.0 - t };
                let s = |k: usize| if c[k] == 1.0 { 1.0 } else { -1.0 };
                let (a, b, g) = (w(0, u.x), w(1, u.y), w(2, u.z));
                f += a * b * g * *xc;
                du += s(0) * b * g * *xc;
                dv += a * s(1) * g * *xc;
                dw += a * b * s(2) * *xc;
            }
            let jac = glam::DMat3::from_cols(du, dv, dw);
            if jac.determinant().abs() < 1e-300 {
                return false;
            }
            let step = jac.inverse() * (f - p);
            u -= step;
            if step.length() < 1e-12 {
                break;
            }
        }
        u.cmpge(DVec3::splat(-1e-6)).all() && u.cmple(DVec3::splat(1.0 + 1e-6)).all()
    })
}

/// The library's self-overlap count (hexcheck's "boundary faces inside the volume").
pub use tubehex::quality::boundary_faces_inside_other_hexes;

/// Asserts that `b` is `a` moved by `motion`: the same hexes, every vertex where the motion
/// takes `a`'s (to 1e-9 of the mesh's size), the same qualities.
pub fn assert_moved_mesh(
    name: &str,
    a: &tubehex::pipeline::MeshOutput,
    b: &tubehex::pipeline::MeshOutput,
    motion: (glam::DQuat, f64, DVec3),
) {
    let (rotation, scale, shift) = motion;
    assert_eq!(a.mesh.positions.len(), b.mesh.positions.len(), "{name}");
    assert_eq!(a.mesh.hexes, b.mesh.hexes, "{name}");
    let size = a
        .mesh
        .positions
        .iter()
        .map(|p| (*p - a.mesh.positions[0]).length())
        .fold(0.0, f64::max);
    for (p, q) in a.mesh.positions.iter().zip(&b.mesh.positions) {
        let expected = rotation * (*p * scale) + shift;
        assert!(
            (expected - *q).length() <= 1e-9 * size * scale,
            "{name}: {q} for {expected}"
        );
    }
    assert_eq!(a.scaled_jacobian, b.scaled_jacobian, "{name}");
}

/// A closed tube around the x axis: the cylinder of radius `r` from 0 to `length`, closed by
/// hemispheres (a capsule) or by flat disks (`flat`, the shape a skeleton tube's mesh has);
/// `n_around` vertices per ring, rings every `step` along the cylinder.
pub fn capsule_surface(
    length: f64,
    r: f64,
    n_around: u32,
    step: f64,
    flat: bool,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    use std::f64::consts::{FRAC_PI_2, TAU};
    // Rings as (x, radius), from the start pole to the end pole (poles excluded).
    let cap = n_around / 4;
    let end = |k: u32| {
        let f = k as f64 / (cap + 1) as f64;
        if flat {
            (0.0, r * f)
        } else {
            let th = FRAC_PI_2 * f;
            (r * th.cos(), r * th.sin())
        }
    };
    let mut rings = Vec::new();
    for k in 1..=cap {
        let (dx, rho) = end(k);
        rings.push((-dx, rho));
    }
    let n = (length / step).ceil() as u32;
    for i in 0..=n {
        rings.push((length * i as f64 / n as f64, r));
    }
    for k in (1..=cap).rev() {
        let (dx, rho) = end(k);
        rings.push((length + dx, rho));
    }
    let pole = if flat { 0.0 } else { r };
    let mut positions = vec![[-pole, 0.0, 0.0]];
    for &(x, rho) in &rings {
        for j in 0..n_around {
            let a = TAU * j as f64 / n_around as f64;
            positions.push([x, rho * a.cos(), rho * a.sin()]);
        }
    }
    positions.push([length + pole, 0.0, 0.0]);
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
    (positions, triangles)
}
