//! The default pipeline (coarse → untangle → subdivide → pad → fit → optimize) on the
//! self-made skeletons: valid, inversion-free meshes that follow the tube, and the quality
//! floors of the quality issue where they are reached today.

use crate::util::assert_valid_topology;
use tubehex::fit::{Target, TubeTarget};
use tubehex::pipeline::{MeshOptions, Silent, mesh_skeleton};
use tubehex::skeleton::read_skeleton;

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Skeletons whose meshes reach the quality issue's floors (min ≥ 0.5, mean ≥ 0.90).
const AT_FLOOR: [&str; 9] = [
    "straight_tube",
    "arc",
    "y",
    "t",
    "plus",
    "jack",
    "ring_arms",
    "grid3x3",
    "tree",
];
/// High-degree stars: valid and inversion-free, below the floors until high-degree branching
/// points get a better connectivity (measured: star7 0.57 / 0.89, star12 0.40 / 0.88).
const BELOW_FLOOR: [&str; 2] = ["star7", "star12"];

#[test]
fn default_pipeline_on_self_made_skeletons() {
    for name in AT_FLOOR.iter().chain(&BELOW_FLOOR) {
        let (s, _) = read_skeleton(&data(&format!("{name}.json")), &Default::default()).unwrap();
        let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
        let q = &out.report.quality;
        assert_eq!(q.inverted_count, 0, "{name}: {q:?}");
        assert_valid_topology(&out.mesh, s.cycle_count(), s.component_count());
        if AT_FLOOR.contains(name) {
            assert!(
                q.min >= 0.5 && q.mean >= 0.90,
                "{name}: min {} mean {}",
                q.min,
                q.mean
            );
        }
        // The boundary follows the tube: every wall vertex within 2 % of the bounding-box
        // diagonal of the target (one-sided: mesh → tube).
        let target = TubeTarget::new(&out.skeleton, MeshOptions::DEFAULT.tube_blend);
        let diag = out.skeleton.bbox_diagonal()
            + 2.0 * out.skeleton.radii.iter().copied().fold(0.0, f64::max);
        let worst = out
            .mesh
            .boundary_quads
            .iter()
            .zip(&out.mesh.boundary_tags)
            .filter(|(_, t)| **t == tubehex::hexmesh::BoundaryTag::Wall)
            .flat_map(|(q, _)| q.iter())
            .map(|&v| target.signed_distance(out.mesh.positions[v as usize]).abs())
            .fold(0.0, f64::max);
        assert!(
            worst <= 0.02 * diag,
            "{name}: wall vertex {worst} from the tube (diag {diag})"
        );
        // Subdivision and padding happened: 8× the coarse hexes plus one per padded quad.
        let coarse = out.report.stage_quality[0].hex_count;
        assert!(out.mesh.hexes.len() > 8 * coarse, "{name}");
    }
}
