//! Resolution: hexes keep their aspect ratio along a tube whose radius falls 5×, and chosen
//! branches are refined 3 × 3 × 3, joined to the rest by conforming transitions.

use crate::util::{assert_valid_topology, boundary_faces_inside_other_hexes, self_made};
use glam::DVec3;
use tubehex::hexmesh::BoundaryTag;
use tubehex::pipeline::{
    LocalRefinementOptions, MeshOptions, MeshOutput, PipelineError, Silent, mesh_skeleton,
};
use tubehex::quality::{edge_ratio, max_edge_ratio};
use tubehex::skeleton::branches;

fn refined(branches: Vec<u32>, max_hex_size: f64) -> MeshOptions {
    MeshOptions {
        local_refinement: LocalRefinementOptions {
            branches,
            max_hex_size,
        },
        ..MeshOptions::DEFAULT
    }
}

/// Mean length of the wall quads' edges whose centres satisfy `pick`.
fn wall_edge_length(out: &MeshOutput, pick: impl Fn(DVec3) -> bool) -> f64 {
    let m = &out.mesh;
    let (mut sum, mut n) = (0.0, 0usize);
    for (q, _) in m
        .boundary_quads
        .iter()
        .zip(&m.boundary_tags)
        .filter(|(_, t)| **t == BoundaryTag::Wall)
    {
        let p = q.map(|v| m.positions[v as usize]);
        if pick((p[0] + p[1] + p[2] + p[3]) / 4.0) {
            sum += (0..4).map(|i| p[i].distance(p[(i + 1) % 4])).sum::<f64>();
            n += 4;
        }
    }
    assert!(n > 0, "no wall quad picked");
    sum / n as f64
}

/// The radius-adaptive resolution asked of the quality issue: on a tube whose radius falls
/// 1 → 0.2 along its length, no hex is more than 4 times longer than wide. The resampling
/// sets the spacing of the sections from the local radius; without it (the input's vertices
/// 1 apart) the thin end's hexes are long needles and the check fails.
#[test]
fn hexes_keep_their_aspect_ratio_along_a_tube_tapering_5x() {
    let s = self_made("taper");
    let (lo, hi) = s
        .radii
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
    assert!((hi / lo - 5.0).abs() < 1e-9);
    let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
    let q = &out.report.quality;
    assert_eq!(q.inverted_count, 0);
    assert!(q.min >= 0.5 && q.mean >= 0.90, "{q:?}");
    let worst = (0..out.mesh.hexes.len())
        .map(|h| edge_ratio(&out.mesh.hex_points(h)))
        .fold(0.0, f64::max);
    assert!(worst <= 4.0, "edge ratio {worst}");
    assert_eq!(out.report.max_edge_ratio, worst);
    // Both ends are meshed at their own scale: the wall's edges shrink with the radius.
    let thick = wall_edge_length(&out, |c| c.x < 3.0);
    let thin = wall_edge_length(&out, |c| c.x > 17.0);
    assert!(
        thick > 2.5 * thin,
        "wall edges {thick} at the thick end, {thin} at the thin"
    );

    let fixed = MeshOptions {
        resample: false,
        ..MeshOptions::DEFAULT
    };
    let out = mesh_skeleton(&s, &fixed, &Silent).unwrap();
    assert!(
        max_edge_ratio(&out.mesh) > 4.0,
        "without resampling: {}",
        max_edge_ratio(&out.mesh)
    );
}

/// One branch of the Y split 3 × 3 × 3: a valid mesh of the same shape and floors, whose wall
/// along that branch has edges a third as long as along the others.
#[test]
fn a_chosen_branch_is_refined_and_joined_by_transitions() {
    let s = self_made("y");
    let plain = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
    let out = mesh_skeleton(&s, &refined(vec![0], 0.0), &Silent).unwrap();
    let q = &out.report.quality;
    assert_eq!(q.inverted_count, 0);
    assert_valid_topology(&out.mesh, 0, 1);
    assert_eq!(boundary_faces_inside_other_hexes(&out.mesh), 0);
    // Measured: 0.675 / 0.957 (0.833 / 0.935 unrefined); 0.560 / 0.956 with the transitions
    // right at the junction.
    assert!(q.min >= 0.5 && q.mean >= 0.90, "{q:?}");
    let report = out.report.local_refinement.as_ref().expect("refined");
    assert_eq!(report.branches, 1);
    assert!(report.stats.refined_hexes > 0 && report.stats.transition_hexes > 0);
    // Every refined hex became 27 and every transition 16; padding then adds one hex per
    // wall quad, and the refined wall has 9 quads for each.
    let before = plain
        .report
        .stage_quality
        .iter()
        .find(|x| x.stage == "subdivide");
    let before = before.expect("subdivided").hex_count;
    assert_eq!(
        report.stats.hexes_after,
        before + 26 * report.stats.refined_hexes + 15 * report.stats.transition_hexes
    );
    // Branch 0 of the input runs from the centre along +y; compare its wall far from the
    // junction with the other branches' walls.
    let dir0 = (s.positions[1] - s.positions[0]).normalize();
    let along = |c: DVec3| c.dot(dir0);
    let fine = wall_edge_length(&out, |c| along(c) > 4.0);
    let coarse = wall_edge_length(&out, |c| along(c) < -3.0);
    let ratio = fine / coarse;
    assert!(
        (0.25..0.45).contains(&ratio),
        "wall edges {fine} on the refined branch, {coarse} elsewhere"
    );
    let unrefined = wall_edge_length(&plain, |c| along(c) > 4.0);
    assert!((unrefined / coarse - 1.0).abs() < 0.2);
    // The mesh still holds the skeleton.
    for &p in &s.positions {
        assert!(crate::util::point_in_mesh(&out.mesh, p), "{p}");
    }
}

/// `max_hex_size` refines exactly the branches whose hexes would be wider than it (mean
/// radius over 2 at one subdivision level): on the tree, whose radii shrink 0.7× a level, the
/// thick ones and not the thin.
#[test]
fn max_hex_size_refines_the_wide_branches() {
    let s = self_made("tree");
    let size = 0.3;
    let out = mesh_skeleton(&s, &refined(Vec::new(), size), &Silent).unwrap();
    let q = &out.report.quality;
    assert_eq!(q.inverted_count, 0);
    assert_valid_topology(&out.mesh, 0, 1);
    let wide = branches(&out.skeleton)
        .iter()
        .filter(|b| {
            let r: f64 = b
                .vertices
                .iter()
                .map(|&v| out.skeleton.radii[v as usize])
                .sum();
            r / b.vertices.len() as f64 / 2.0 > size
        })
        .count();
    let report = out.report.local_refinement.as_ref().expect("refined");
    assert_eq!(report.branches, wide);
    let total = branches(&out.skeleton).len();
    assert!(wide > 0 && wide < total, "{wide} of {total}");
    // Switched off, nothing is refined.
    let off = mesh_skeleton(&s, &refined(Vec::new(), 0.0), &Silent).unwrap();
    assert!(off.report.local_refinement.is_none());
}

#[test]
fn a_branch_that_does_not_exist_is_an_error() {
    let s = self_made("y");
    match mesh_skeleton(&s, &refined(vec![1, 3], 0.0), &Silent) {
        Err(e @ PipelineError::NoSuchBranch { index: 3, count: 3 }) => {
            assert!(e.to_string().contains("branch 3 does not exist"), "{e}");
        }
        other => panic!("{:?}", other.map(|o| o.report.hex_count)),
    }
}
