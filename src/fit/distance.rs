//! How far a hex mesh's boundary is from a target triangle surface: a two-sided, sampled
//! Hausdorff distance and mean distance, absolute and relative to the surface's bounding-box
//! diagonal, for the job report.
//!
//! Mesh → surface: the boundary vertices, the centre of each boundary quad and four points of
//! its bilinear patch (at (¼, ¼), (¾, ¼), (¾, ¾), (¼, ¾)), each to the surface through the
//! surface's BVH. Surface → mesh: the surface vertices (those of triangles) and triangle centroids, each to the
//! boundary quads split into triangles (along the shorter diagonal). The distances are exact for
//! the samples, so the Hausdorff value is a lower bound of the true one that tightens as the
//! meshes are finer than the sampling.

use super::SurfaceTarget;
use crate::hexmesh::{HexMesh, boundary_faces};
use crate::surface::TriangleSurface;
use glam::DVec3;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::TriMesh;
use rayon::prelude::*;

/// Distances between a mesh boundary and a surface. Empty inputs give infinite distances
/// (serialized as `null`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SurfaceDistance {
    /// The larger of the two one-sided maxima.
    pub hausdorff: f64,
    /// The average of the two one-sided sample means.
    pub mean: f64,
    /// `hausdorff / bbox_diagonal`.
    pub hausdorff_relative: f64,
    /// `mean / bbox_diagonal`.
    pub mean_relative: f64,
    /// The diagonal of the surface's bounding box.
    pub bbox_diagonal: f64,
    /// The largest distance from a mesh-boundary sample to the surface.
    pub mesh_to_surface: f64,
    /// The largest distance from a surface sample to the mesh boundary.
    pub surface_to_mesh: f64,
}

/// The boundary of a hex mesh as triangles (each boundary quad split along its shorter
/// diagonal), over all the mesh's positions. Uses [`HexMesh::boundary_quads`], or the faces
/// found from the hexes when that is empty.
pub fn boundary_trimesh(mesh: &HexMesh) -> TriangleSurface {
    let quads = boundary_quads(mesh);
    let p = |v: u32| mesh.positions[v as usize];
    let mut triangles = Vec::with_capacity(2 * quads.len());
    for &[a, b, c, d] in quads.iter() {
        if p(a).distance_squared(p(c)) <= p(b).distance_squared(p(d)) {
            triangles.extend([[a, b, c], [a, c, d]]);
        } else {
            triangles.extend([[a, b, d], [b, c, d]]);
        }
    }
    TriangleSurface {
        positions: mesh.positions.clone(),
        triangles,
    }
}

fn boundary_quads(mesh: &HexMesh) -> std::borrow::Cow<'_, [[u32; 4]]> {
    if mesh.boundary_quads.is_empty() {
        boundary_faces(mesh).into()
    } else {
        mesh.boundary_quads.as_slice().into()
    }
}

/// (max, sum, count) of the distances of the points to a shape: measured in parallel, summed
/// in the points' order, so that the same input always reports the same mean (a parallel
/// reduction's order follows the threads' work stealing, and the last bit of the sum with it).
fn reduce(points: &[DVec3], distance: impl Fn(DVec3) -> f64 + Sync) -> (f64, f64, usize) {
    let distances: Vec<f64> = points.par_iter().map(|&p| distance(p)).collect();
    let max = distances.iter().copied().fold(0.0, f64::max);
    (max, distances.iter().sum(), distances.len())
}

/// The distances between the boundary of `mesh` and `surface` (see the module documentation).
pub fn boundary_distance(mesh: &HexMesh, surface: &TriangleSurface) -> SurfaceDistance {
    match SurfaceTarget::new(surface) {
        Ok(target) => boundary_distance_to(mesh, surface, &target),
        Err(_) => infinite_distance(surface.bbox_diagonal()),
    }
}

/// Distances when there is nothing to measure between.
fn infinite_distance(bbox_diagonal: f64) -> SurfaceDistance {
    SurfaceDistance {
        hausdorff: f64::INFINITY,
        mean: f64::INFINITY,
        hausdorff_relative: f64::INFINITY,
        mean_relative: f64::INFINITY,
        bbox_diagonal,
        mesh_to_surface: f64::INFINITY,
        surface_to_mesh: f64::INFINITY,
    }
}

/// [`boundary_distance`] with the surface's target already built (a caller that fits to it
/// has one).
pub fn boundary_distance_to(
    mesh: &HexMesh,
    surface: &TriangleSurface,
    target: &SurfaceTarget,
) -> SurfaceDistance {
    let bbox_diagonal = surface.bbox_diagonal();
    let boundary = boundary_trimesh(mesh);
    let Ok(boundary_bvh) = TriMesh::new(boundary.positions.clone(), boundary.triangles.clone())
    else {
        return infinite_distance(bbox_diagonal);
    };

    // Mesh samples: boundary vertices, quad centres and four bilinear points per quad.
    let quads = boundary_quads(mesh);
    let mut used = vec![false; mesh.positions.len()];
    let mut mesh_samples = Vec::with_capacity(quads.len() * 6);
    for q in quads.iter() {
        let [a, b, c, d] = q.map(|v| mesh.positions[v as usize]);
        let bilinear = |u: f64, v: f64| {
            a * ((1.0 - u) * (1.0 - v)) + b * (u * (1.0 - v)) + c * (u * v) + d * ((1.0 - u) * v)
        };
        mesh_samples.push(bilinear(0.5, 0.5));
        for (u, v) in [(0.25, 0.25), (0.75, 0.25), (0.75, 0.75), (0.25, 0.75)] {
            mesh_samples.push(bilinear(u, v));
        }
        for &v in q {
            if !std::mem::replace(&mut used[v as usize], true) {
                mesh_samples.push(mesh.positions[v as usize]);
            }
        }
    }
    // Surface samples: the vertices triangles use, and the centroids.
    let mut referenced = vec![false; surface.positions.len()];
    let mut surface_samples = Vec::with_capacity(surface.positions.len() + surface.triangles.len());
    for t in &surface.triangles {
        let [a, b, c] = t.map(|v| surface.positions[v as usize]);
        surface_samples.push((a + b + c) / 3.0);
        for &v in t {
            if !std::mem::replace(&mut referenced[v as usize], true) {
                surface_samples.push(surface.positions[v as usize]);
            }
        }
    }
    let (max_ms, sum_ms, n_ms) = reduce(&mesh_samples, |p| target.distance(p));
    let (max_sm, sum_sm, n_sm) = reduce(&surface_samples, |p| {
        boundary_bvh.distance_to_local_point(p, false)
    });
    let hausdorff = max_ms.max(max_sm);
    let mean = 0.5 * (sum_ms / n_ms.max(1) as f64 + sum_sm / n_sm.max(1) as f64);
    let relative = |x: f64| {
        if bbox_diagonal > 0.0 {
            x / bbox_diagonal
        } else {
            f64::INFINITY
        }
    };
    SurfaceDistance {
        hausdorff,
        mean,
        hausdorff_relative: relative(hausdorff),
        mean_relative: relative(mean),
        bbox_diagonal,
        mesh_to_surface: max_ms,
        surface_to_mesh: max_sm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube as n³ hexes (VTK order), boundary quads found from the hexes.
    fn hex_cube(n: u32) -> HexMesh {
        let id = |i: u32, j: u32, k: u32| i + (n + 1) * (j + (n + 1) * k);
        let mut mesh = HexMesh::default();
        for k in 0..=n {
            for j in 0..=n {
                for i in 0..=n {
                    mesh.positions
                        .push(DVec3::new(i as f64, j as f64, k as f64) / n as f64);
                }
            }
        }
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let b = [
                        id(i, j, k),
                        id(i + 1, j, k),
                        id(i + 1, j + 1, k),
                        id(i, j + 1, k),
                    ];
                    let t = b.map(|v| v + (n + 1) * (n + 1));
                    mesh.hexes
                        .push([b[0], b[1], b[2], b[3], t[0], t[1], t[2], t[3]]);
                }
            }
        }
        mesh.boundary_quads = boundary_faces(&mesh);
        mesh
    }

    #[test]
    fn a_mesh_is_at_zero_distance_from_its_own_boundary() {
        let mesh = hex_cube(3);
        let d = boundary_distance(&mesh, &boundary_trimesh(&mesh));
        assert!(d.hausdorff < 1e-12 && d.mean < 1e-12, "{d:?}");
        assert!((d.bbox_diagonal - 3f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn an_offset_cube_gives_the_known_distances() {
        let delta = 0.05;
        let big = TriangleSurface::cube(-delta, 1.0 + delta);
        let d = boundary_distance(&hex_cube(2), &big);
        // A caller's own target gives the same distances.
        let target = SurfaceTarget::new(&big).unwrap();
        assert_eq!(boundary_distance_to(&hex_cube(2), &big, &target), d);
        // Every mesh sample is on a face of the unit cube: exactly δ from the larger cube.
        assert!((d.mesh_to_surface - delta).abs() < 1e-12, "{d:?}");
        // Surface corners are δ√3 from the unit cube's corners; centroids (2 + δ)/3 lie over
        // a face, δ away.
        assert!(
            (d.surface_to_mesh - delta * 3f64.sqrt()).abs() < 1e-12,
            "{d:?}"
        );
        assert_eq!(d.hausdorff, d.surface_to_mesh);
        let surface_mean = (8.0 * delta * 3f64.sqrt() + 12.0 * delta) / 20.0;
        assert!(
            (d.mean - 0.5 * (delta + surface_mean)).abs() < 1e-12,
            "{d:?}"
        );
        let diagonal = (1.0 + 2.0 * delta) * 3f64.sqrt();
        assert!((d.hausdorff_relative - d.hausdorff / diagonal).abs() < 1e-15);
        assert!((d.mean_relative - d.mean / diagonal).abs() < 1e-15);
        let json = serde_json::to_value(d).unwrap();
        assert!(json["hausdorff_relative"].as_f64().is_some());
    }

    #[test]
    fn empty_inputs_are_infinitely_far() {
        let d = boundary_distance(&HexMesh::default(), &TriangleSurface::cube(0.0, 1.0));
        assert!(d.hausdorff.is_infinite());
    }
}
