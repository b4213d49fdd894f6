//! The pipeline's inputs taken to their canonical pose ([`Pose`]), or rescaled by a power of
//! two when far from unit size, and its outputs brought back.

use super::{MeshOptions, MeshOutput};
use crate::pose::Pose;
use crate::skeleton::Skeleton;
use crate::surface::TriangleSurface;
use glam::DVec3;

/// The pose an input whose points are `points` is meshed in: its canonical pose when
/// `canonical` (see [`MeshOptions::canonical_pose`]) and the input has one; else, for an
/// input too large or too small for the quality measures, an exact power-of-two scaling
/// ([`Pose::rescaling`]); else None, and the input is meshed as given.
pub(super) fn chosen(canonical: bool, points: &[DVec3]) -> Option<Pose> {
    if canonical {
        Pose::of_points(points)
    } else {
        Pose::rescaling(points)
    }
}

/// `skeleton` in canonical coordinates.
pub(super) fn skeleton_to_canonical(pose: &Pose, skeleton: &Skeleton) -> Skeleton {
    Skeleton {
        positions: skeleton
            .positions
            .iter()
            .map(|&p| pose.point_to_canonical(p))
            .collect(),
        radii: skeleton
            .radii
            .iter()
            .map(|&r| pose.length_to_canonical(r))
            .collect(),
        edges: skeleton.edges.clone(),
    }
}

/// `surface` in canonical coordinates.
pub(super) fn surface_to_canonical(pose: &Pose, surface: &TriangleSurface) -> TriangleSurface {
    TriangleSurface {
        positions: surface
            .positions
            .iter()
            .map(|&p| pose.point_to_canonical(p))
            .collect(),
        triangles: surface.triangles.clone(),
    }
}

/// `opts` with its lengths in canonical units (the others are relative).
pub(super) fn options_to_canonical(pose: &Pose, opts: &MeshOptions) -> MeshOptions {
    let mut opts = opts.clone();
    let size = &mut opts.local_refinement.max_hex_size;
    if *size > 0.0 {
        *size = pose.length_to_canonical(*size);
    }
    opts
}

fn skeleton_from_canonical(pose: &Pose, skeleton: &mut Skeleton) {
    for p in &mut skeleton.positions {
        *p = pose.point_from_canonical(*p);
    }
    for r in &mut skeleton.radii {
        *r = pose.length_from_canonical(*r);
    }
}

/// A run's output moved back from canonical coordinates: the mesh, the skeletons and the
/// report's positions and lengths. Its qualities are those measured in the canonical pose
/// (scaled Jacobians do not change under similarities).
pub(super) fn output_from_canonical(pose: &Pose, mut out: MeshOutput) -> MeshOutput {
    for p in &mut out.mesh.positions {
        *p = pose.point_from_canonical(*p);
    }
    skeleton_from_canonical(pose, &mut out.skeleton);
    if let Some(extracted) = &mut out.extracted {
        skeleton_from_canonical(pose, extracted);
    }
    let report = &mut out.report;
    let back = |p: [f64; 3]| pose.point_from_canonical(p.into()).to_array();
    for b in &mut report.branching_points {
        b.position = back(b.position);
    }
    for s in &mut report.junction_splits {
        s.position = back(s.position);
    }
    if let Some(fit) = &mut report.fit {
        fit.max_distance = pose.length_from_canonical(fit.max_distance);
    }
    out
}
