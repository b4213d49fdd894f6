//! How far a hex mesh's boundary is from a target triangle surface: a two-sided, sampled
//! Hausdorff distance and mean distance, absolute and relative to the surface's bounding-box
//! diagonal, for the job report.
//!
//! Mesh → surface: the boundary vertices, the centre of each boundary quad and four points of
//! its bilinear patch (at (¼, ¼), (¾, ¼), (¾, ¾), (¼, ¾)), each to the surface through the
//! surface's BVH. Surface → mesh: the surface vertices (those of triangles) and triangle centroids, each to the
//! boundary quads split into triangles (along the shorter diagonal). The means are those
//! samples'. The maxima are then refined ([`farthest`]): the quads and triangles that could
//! hold a point farther than the largest distance found are split and sampled again, until
//! none could by more than 0.5 % of it (or 10⁻⁴ of the diagonal), within a budget of as many
//! evaluations again as the first samples and 10⁵ more. The distances are exact for the
//! samples, so the Hausdorff value is a lower bound of the true one, within that tolerance
//! of it unless the budget ran out.

mod farthest;

use super::SurfaceTarget;
use crate::hexmesh::{HexMesh, boundary_faces};
use crate::surface::TriangleSurface;
use farthest::{ABSOLUTE_TOLERANCE, EXTRA_EVALUATIONS, Piece, farthest};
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
    /// Where on the mesh boundary [`mesh_to_surface`](Self::mesh_to_surface) was found (none
    /// when a side is empty).
    pub mesh_to_surface_at: Option<[f64; 3]>,
    /// Where on the surface [`surface_to_mesh`](Self::surface_to_mesh) was found.
    pub surface_to_mesh_at: Option<[f64; 3]>,
}

/// The point at parameters (`u`, `v`) of the bilinear patch on the quad `p` (corners in
/// order: `p[0]` at (0, 0), `p[1]` at (1, 0), `p[2]` at (1, 1)).
pub(crate) fn bilinear(p: &[DVec3; 4], u: f64, v: f64) -> DVec3 {
    p[0] * ((1.0 - u) * (1.0 - v))
        + p[1] * (u * (1.0 - v))
        + p[2] * (u * v)
        + p[3] * ((1.0 - u) * v)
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

/// The distances of the points to a shape, measured in parallel; the largest (the first
/// point at it; 0 at the origin when there are none) and the mean: summed in the points'
/// order, so that the same input always reports the same mean (a parallel reduction's order
/// follows the threads' work stealing, and the last bit of the sum with it).
fn reduce(
    points: &[DVec3],
    distance: impl Fn(DVec3) -> f64 + Sync,
) -> (Vec<f64>, (f64, DVec3), f64) {
    let distances: Vec<f64> = points.par_iter().map(|&p| distance(p)).collect();
    let mut max = (0.0, DVec3::ZERO);
    for (&d, &p) in distances.iter().zip(points) {
        if d > max.0 {
            max = (d, p);
        }
    }
    let mean = distances.iter().sum::<f64>() / distances.len().max(1) as f64;
    (distances, max, mean)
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
        mesh_to_surface_at: None,
        surface_to_mesh_at: None,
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

    // Mesh samples: boundary vertices, quad centres and four bilinear points per quad; where
    // each quad's centre and each vertex went.
    let quads = boundary_quads(mesh);
    const UNSAMPLED: usize = usize::MAX;
    let mut vertex_sample = vec![UNSAMPLED; mesh.positions.len()];
    let mut mesh_samples = Vec::with_capacity(quads.len() * 6);
    let mut centre_sample = Vec::with_capacity(quads.len());
    for q in quads.iter() {
        let corners = q.map(|v| mesh.positions[v as usize]);
        centre_sample.push(mesh_samples.len());
        mesh_samples.push(bilinear(&corners, 0.5, 0.5));
        for (u, v) in [(0.25, 0.25), (0.75, 0.25), (0.75, 0.75), (0.25, 0.75)] {
            mesh_samples.push(bilinear(&corners, u, v));
        }
        for &v in q {
            if vertex_sample[v as usize] == UNSAMPLED {
                vertex_sample[v as usize] = mesh_samples.len();
                mesh_samples.push(mesh.positions[v as usize]);
            }
        }
    }
    // Surface samples: the vertices triangles use, and the centroids.
    let mut surface_vertex_sample = vec![UNSAMPLED; surface.positions.len()];
    let mut surface_samples = Vec::with_capacity(surface.positions.len() + surface.triangles.len());
    let mut centroid_sample = Vec::with_capacity(surface.triangles.len());
    for t in &surface.triangles {
        let [a, b, c] = t.map(|v| surface.positions[v as usize]);
        centroid_sample.push(surface_samples.len());
        surface_samples.push((a + b + c) / 3.0);
        for &v in t {
            if surface_vertex_sample[v as usize] == UNSAMPLED {
                surface_vertex_sample[v as usize] = surface_samples.len();
                surface_samples.push(surface.positions[v as usize]);
            }
        }
    }
    let to_surface = |p: DVec3| target.distance(p);
    let to_mesh = |p: DVec3| boundary_bvh.distance_to_local_point(p, false);
    let (ms, first_ms, mean_ms) = reduce(&mesh_samples, to_surface);
    let (sm, first_sm, mean_sm) = reduce(&surface_samples, to_mesh);
    // The maxima refined from the first samples, each piece from its corners and centre.
    let mesh_pieces: Vec<Piece> = quads
        .iter()
        .zip(&centre_sample)
        .map(|(q, &centre)| {
            Piece::quad(
                q.map(|v| mesh.positions[v as usize]),
                q.map(|v| ms[vertex_sample[v as usize]]),
                ms[centre],
            )
        })
        .collect();
    let surface_pieces: Vec<Piece> = surface
        .triangles
        .iter()
        .zip(&centroid_sample)
        .map(|(t, &centroid)| {
            Piece::triangle(
                t.map(|v| surface.positions[v as usize]),
                t.map(|v| sm[surface_vertex_sample[v as usize]]),
                sm[centroid],
            )
        })
        .collect();
    let absolute = ABSOLUTE_TOLERANCE * bbox_diagonal;
    let budget = |first: usize| first + EXTRA_EVALUATIONS;
    let (max_ms, ms_at) = farthest(
        mesh_pieces,
        first_ms,
        absolute,
        budget(ms.len()),
        to_surface,
    );
    let (max_sm, sm_at) = farthest(
        surface_pieces,
        first_sm,
        absolute,
        budget(sm.len()),
        to_mesh,
    );
    let hausdorff = max_ms.max(max_sm);
    let mean = 0.5 * (mean_ms + mean_sm);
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
        mesh_to_surface_at: Some(ms_at.to_array()),
        surface_to_mesh_at: Some(sm_at.to_array()),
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
        // (One mesh for both: its boundary quads, found through a hash map, come in another
        // order in another copy, and the first of the samples tied at the largest distance
        // with them.)
        let mesh = hex_cube(2);
        let d = boundary_distance(&mesh, &big);
        // A caller's own target gives the same distances.
        let target = SurfaceTarget::new(&big).unwrap();
        assert_eq!(boundary_distance_to(&mesh, &big, &target), d);
        // Every mesh sample is on a face of the unit cube: exactly δ from the larger cube.
        assert!((d.mesh_to_surface - delta).abs() < 1e-12, "{d:?}");
        // Surface corners are δ√3 from the unit cube's corners; centroids (2 + δ)/3 lie over
        // a face, δ away.
        assert!(
            (d.surface_to_mesh - delta * 3f64.sqrt()).abs() < 1e-12,
            "{d:?}"
        );
        assert_eq!(d.hausdorff, d.surface_to_mesh);
        // At a corner of the larger cube.
        let corner = DVec3::from_array(d.surface_to_mesh_at.unwrap());
        let at_corner = corner
            .to_array()
            .iter()
            .all(|&x| x == -delta || x == 1.0 + delta);
        assert!(at_corner, "{corner}");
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

    /// A cube inside a sphere: the boundary point farthest from the sphere is the nearest to
    /// its centre, off the samples of the first pass (a face's corners, centre and quarter
    /// points); the refined maximum reaches what a dense grid over that face finds.
    #[test]
    fn the_farthest_point_between_the_first_samples_is_found() {
        let centre = DVec3::new(0.37, 0.61, 0.5);
        let sphere = TriangleSurface::icosphere(centre, 2.0, 4);
        let mesh = hex_cube(1);
        let target = SurfaceTarget::new(&sphere).unwrap();
        let d = boundary_distance(&mesh, &sphere);
        let face_x0 = |u: f64, v: f64| target.distance(DVec3::new(0.0, u, v));
        let grid = 200;
        let mut dense: f64 = 0.0;
        for i in 0..=grid {
            for j in 0..=grid {
                dense = dense.max(face_x0(i as f64 / grid as f64, j as f64 / grid as f64));
            }
        }
        let quarters = [0.25, 0.5, 0.75].map(|u| [0.25, 0.5, 0.75].map(|v| face_x0(u, v)));
        let first = quarters.iter().flatten().fold(0.0f64, |m, &x| m.max(x));
        assert!(first < 0.995 * dense, "{first} {dense}");
        assert!(d.mesh_to_surface >= 0.995 * dense, "{d:?} {dense}");
        assert!(d.mesh_to_surface <= dense + 0.02, "{d:?} {dense}");
        // Found where it is: on the face x = 0, nearest the sphere's centre.
        let at = DVec3::from_array(d.mesh_to_surface_at.unwrap());
        assert_eq!(target.distance(at), d.mesh_to_surface);
        assert!(
            at.x == 0.0 && (at.y - 0.61).abs() < 0.05 && (at.z - 0.5).abs() < 0.05,
            "{at}"
        );
    }

    #[test]
    fn empty_inputs_are_infinitely_far() {
        let d = boundary_distance(&HexMesh::default(), &TriangleSurface::cube(0.0, 1.0));
        assert!(d.hausdorff.is_infinite());
        assert_eq!((d.mesh_to_surface_at, d.surface_to_mesh_at), (None, None));
    }
}
