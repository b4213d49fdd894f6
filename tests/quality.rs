//! The default pipeline (coarse → untangle → subdivide → pad → fit → optimize) on the
//! self-made skeletons: valid, inversion-free meshes that follow the tube, and the quality
//! floors of the quality issue where they are reached today.

use crate::util::assert_valid_topology;
use tubehex::fit::{Target, TubeTarget};
use tubehex::pipeline::{Attempt, MeshOptions, Silent, mesh_skeleton};
use tubehex::skeleton::{SplitOptions, read_skeleton};

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Skeletons whose meshes reach the quality issue's floors (min ≥ 0.5, mean ≥ 0.90) — all of
/// the self-made ones. The closest: the degree-12 star, split into a cluster (measured 0.637 /
/// 0.916; 0.392 / 0.874 unsplit), and branches 25° apart, the close pair moved to its own
/// sub-centre (0.593 / 0.913; 0.204 / 0.823 unsplit); the broom (degree 4, a 33° pair)
/// reaches them by its second retry, split (0.802 / 0.939; 0.285 / 0.935 unsplit).
const AT_FLOOR: [&str; 14] = [
    "straight_tube",
    "taper",
    "arc",
    "y",
    "t",
    "plus",
    "jack",
    "star7",
    "ring_arms",
    "grid3x3",
    "tree",
    "star12",
    "tight",
    "broom",
];

#[test]
fn default_pipeline_on_self_made_skeletons() {
    for name in AT_FLOOR {
        let (s, _) = read_skeleton(&data(&format!("{name}.json")), &Default::default()).unwrap();
        let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
        let q = &out.report.quality;
        assert_eq!(q.inverted_count, 0, "{name}: {q:?}");
        // The coarse mesh is untangled as its children will be: subdivision inverts nothing.
        for stage in &out.report.stage_quality {
            if stage.stage == "untangle" || stage.stage == "subdivide" {
                assert_eq!(stage.inverted_count, 0, "{name}: {stage:?}");
            }
            assert!(stage.max_edge_ratio >= 1.0, "{name}: {stage:?}");
        }
        // Each stage's aspect ratio is its mesh's: the last stage's, which the report gives,
        // is the returned mesh's.
        let last = out.report.stage_quality.last().unwrap();
        let measured = tubehex::quality::max_edge_ratio(&out.mesh);
        assert_eq!(last.max_edge_ratio, measured, "{name}");
        assert_eq!(out.report.max_edge_ratio, measured, "{name}");
        assert_valid_topology(&out.mesh, s.cycle_count(), s.component_count());
        // No self-overlap: no tube runs inside another, also at `tight` (branches 25° apart).
        assert_eq!(
            crate::util::boundary_faces_inside_other_hexes(&out.mesh),
            0,
            "{name}: boundary faces inside other hexes"
        );
        assert!(
            q.min >= 0.5 && q.mean >= 0.90,
            "{name}: min {} mean {}",
            q.min,
            q.mean
        );
        // Every input skeleton vertex lies inside the mesh (also where a junction was split
        // and its nearest vertices dropped).
        for (v, &p) in s.positions.iter().enumerate() {
            assert!(
                crate::util::point_in_mesh(&out.mesh, p),
                "{name}: skeleton vertex {v} at {p} outside the mesh"
            );
        }
        // (The test can fail: a point 3 radii beyond an extremity's cap is outside.)
        if let Some(&[a, b]) = s.edges.iter().find(|e| s.degrees()[e[0] as usize] == 1) {
            let (a, b) = (a as usize, b as usize);
            let beyond =
                s.positions[a] + (s.positions[a] - s.positions[b]).normalize() * 3.0 * s.radii[a];
            assert!(!crate::util::point_in_mesh(&out.mesh, beyond), "{name}");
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

/// Retries whenever the minimum is below 0.99, which no mesh here reaches: every retry that
/// changes anything is made; not the pose retry, which would make them all again in the
/// canonical pose (tested on its own: `pipeline::invariance`).
fn every_retry() -> MeshOptions {
    MeshOptions {
        retry_below: Some(0.99),
        pose_retries: Some(0),
        ..MeshOptions::DEFAULT
    }
}

/// The attempt with the highest minimum: the one the retries keep when none has an inverted
/// hex or self-overlap.
fn highest_minimum(attempts: &[Attempt]) -> &Attempt {
    attempts
        .iter()
        .max_by(|a, b| a.min_scaled_jacobian.total_cmp(&b.min_scaled_jacobian))
        .unwrap()
}

/// A run whose minimum is below `retry_below` is repeated with the other resampling densities
/// and the best minimum kept; with 0 (what surface jobs get) an inversion-free run is final.
#[test]
fn low_minima_are_retried_and_the_best_run_kept() {
    let (s, _) = read_skeleton(&data("y.json"), &Default::default()).unwrap();
    // No mesh of the Y reaches 0.99: every density is tried, then the padding before the
    // subdivision. Its branches are 120° apart, so splitting degree-3 points from 45° changes
    // nothing, and that retry is not made; nor the degree-4 split's (it has none), nor the
    // two per-junction ones (no other split to choose).
    let out = mesh_skeleton(&s, &every_retry(), &Silent).unwrap();
    let attempts = &out.report.attempts;
    assert_eq!(attempts.len(), 1 + 3 + 1, "{attempts:?}");
    assert!(attempts.iter().all(|a| a.junction_overrides == 0));
    let default_angle = SplitOptions::DEFAULT.tight_angle_deg_degree_3;
    assert!(
        attempts
            .iter()
            .all(|a| a.tight_angle_deg_degree_3 == default_angle),
        "{attempts:?}"
    );
    let best = highest_minimum(attempts).min_scaled_jacobian;
    let chosen: Vec<_> = attempts.iter().filter(|a| a.chosen).collect();
    assert_eq!(chosen.len(), 1, "{attempts:?}");
    assert_eq!(chosen[0].min_scaled_jacobian, best);
    assert_eq!(out.report.quality.min, best);
    assert_eq!(out.report.hex_count, chosen[0].hex_count);
    // The densities differ, so do the meshes.
    assert!(
        attempts
            .iter()
            .any(|a| a.hex_count != attempts[0].hex_count)
    );
    // The last retry is the best of the others, its padding laid before the subdivision.
    let (last, others) = attempts.split_last().unwrap();
    let best_other = highest_minimum(others);
    assert!(last.padded_before_subdivision, "{attempts:?}");
    assert!(others.iter().all(|a| !a.padded_before_subdivision));
    assert_eq!(last.sampling, best_other.sampling);
    assert_ne!(last.hex_count, best_other.hex_count);
    // A retry not made does not count: one retry on the Y is the first density.
    let one = MeshOptions {
        retries: 1,
        ..every_retry()
    };
    let out = mesh_skeleton(&s, &one, &Silent).unwrap();
    let attempts_of_one = &out.report.attempts;
    assert_eq!(attempts_of_one.len(), 2, "{attempts_of_one:?}");
    assert_eq!(
        attempts_of_one[1].sampling,
        0.8 * attempts_of_one[0].sampling
    );
    let content = MeshOptions {
        retry_below: Some(0.0),
        ..MeshOptions::DEFAULT
    };
    let once = mesh_skeleton(&s, &content, &Silent).unwrap();
    assert_eq!(once.report.attempts.len(), 1);
    assert_eq!(once.report.quality.min, attempts[0].min_scaled_jacobian);
}

/// The first retry splits degree-3 branching points from 45° instead of 24°: on the 25° and
/// 37° pairs of `tight.json` it is made (before the densities), at the first run's density,
/// and its junctions differ from the first run's; with the split switched off (0°) it is
/// not made. The second retry, the degree-4 split from 50°, is not made either: the 25°
/// pair's point is split already, the same way; nor the per-junction ones: each point's
/// choice splits as one of the two runs made.
#[test]
fn the_first_retry_splits_wider_degree_3_junctions() {
    let (s, _) = read_skeleton(&data("tight.json"), &Default::default()).unwrap();
    let out = mesh_skeleton(&s, &every_retry(), &Silent).unwrap();
    let attempts = &out.report.attempts;
    assert_eq!(attempts.len(), 2 + 3 + 1, "{attempts:?}");
    assert!(attempts.iter().all(|a| a.junction_overrides == 0));
    assert!(
        attempts.iter().all(|a| a.tight_angle_deg == 30.0),
        "{attempts:?}"
    );
    let (first, wider) = (&attempts[0], &attempts[1]);
    assert_eq!(first.tight_angle_deg_degree_3, 24.0);
    assert_eq!(wider.tight_angle_deg_degree_3, 45.0);
    assert_eq!(wider.sampling, first.sampling);
    // The densities keep the user's angle; the last retry, padded before the subdivision,
    // has the best run's.
    let (padded, densities) = attempts[2..].split_last().unwrap();
    assert!(densities.iter().all(|a| a.tight_angle_deg_degree_3 == 24.0));
    let best = highest_minimum(&attempts[..attempts.len() - 1]);
    assert!(padded.padded_before_subdivision, "{attempts:?}");
    assert_eq!(
        (padded.tight_angle_deg_degree_3, padded.sampling),
        (best.tight_angle_deg_degree_3, best.sampling)
    );
    let split_at = |angle: f64| {
        let o = MeshOptions {
            junctions: SplitOptions {
                tight_angle_deg_degree_3: angle,
                ..SplitOptions::DEFAULT
            },
            retries: 0,
            ..MeshOptions::DEFAULT
        };
        mesh_skeleton(&s, &o, &Silent).unwrap()
    };
    let (at_24, at_45) = (split_at(24.0), split_at(45.0));
    assert_ne!(at_24.report.junction_splits, at_45.report.junction_splits);
    assert_eq!(at_45.report.hex_count, wider.hex_count);
    assert_eq!(at_45.report.quality.min, wider.min_scaled_jacobian);
    let never = MeshOptions {
        junctions: SplitOptions {
            tight_angle_deg_degree_3: 0.0,
            ..SplitOptions::DEFAULT
        },
        ..every_retry()
    };
    let out = mesh_skeleton(&s, &never, &Silent).unwrap();
    let attempts = &out.report.attempts;
    assert_eq!(attempts.len(), 1 + 3 + 1, "{attempts:?}");
    assert!(attempts.iter().all(|a| a.tight_angle_deg_degree_3 == 0.0));
}

/// The second retry splits degree-4 branching points from 50° instead of 30°. The broom's
/// three forward branches leave its centre 33°, 58° and 86° apart: the first run leaves it
/// whole, and its 33° crotch falls below the floor; the retry moves the pair to a sub-centre
/// of its own (at the first run's density), and is kept. With the degree-4 split switched
/// off (0°) the retry is not made.
#[test]
fn the_second_retry_splits_wider_degree_4_junctions() {
    let (s, _) = read_skeleton(&data("broom.json"), &Default::default()).unwrap();
    let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
    let attempts = &out.report.attempts;
    assert!(attempts.len() >= 2, "{attempts:?}");
    let (first, wider) = (&attempts[0], &attempts[1]);
    assert_eq!((first.tight_angle_deg, wider.tight_angle_deg), (30.0, 50.0));
    // No degree-3 point: the first retry changes nothing, and is not made.
    assert_eq!(wider.tight_angle_deg_degree_3, 24.0);
    assert_eq!(wider.sampling, first.sampling);
    assert!(first.min_scaled_jacobian < 0.5, "{attempts:?}");
    assert!(wider.chosen, "{attempts:?}");
    let q = &out.report.quality;
    assert!(
        q.min >= 0.5 && q.mean >= 0.90 && q.inverted_count == 0,
        "{q:?}"
    );
    assert_eq!(out.report.self_overlap_faces, 0);
    let splits = &out.report.junction_splits;
    assert!(
        splits
            .iter()
            .any(|j| j.degree == 4 && j.min_angle_before_deg > 30.0),
        "{splits:?}"
    );
    let never = MeshOptions {
        junctions: SplitOptions {
            tight_angle_deg: 0.0,
            ..SplitOptions::DEFAULT
        },
        ..every_retry()
    };
    let out = mesh_skeleton(&s, &never, &Silent).unwrap();
    let attempts = &out.report.attempts;
    assert!(
        attempts.iter().all(|a| a.tight_angle_deg == 0.0),
        "{attempts:?}"
    );
}

/// Branches 25° and 37° apart (`tight.json`): their tubes overlap for 4.5 radii. Besides what
/// every self-made skeleton gets, every stage from the coarse untangle on is inversion-free
/// and the first joints lie beyond the overlap.
#[test]
fn tight_junctions_are_inversion_free() {
    let (s, _) = read_skeleton(&data("tight.json"), &Default::default()).unwrap();
    let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
    assert_eq!(
        out.report.quality.inverted_count, 0,
        "{:?}",
        out.report.quality
    );
    for stage in &out.report.stage_quality[1..] {
        assert_eq!(stage.inverted_count, 0, "{stage:?}");
    }
    assert_valid_topology(&out.mesh, s.cycle_count(), s.component_count());
    // The first joints of the two branches 25° apart lie beyond their overlap.
    let overlap = 1.0 / 12.5f64.to_radians().tan();
    for y in [1.0, -1.0] {
        let dir = glam::DVec3::new(
            12.5f64.to_radians().cos(),
            y * 12.5f64.to_radians().sin(),
            0.0,
        );
        let first = out
            .skeleton
            .positions
            .iter()
            .filter(|p| p.length() > 1e-9 && p.normalize().dot(dir) > 0.999)
            .map(|p| p.length())
            .fold(f64::INFINITY, f64::min);
        assert!(first >= overlap, "{first} < {overlap}");
    }
}

/// Shared inputs whose meshes reach the minimum floor (min SJ ≥ 0.5) today — the degree 5–12
/// branching points among them since they are split into clusters (test13: 0.187 → 0.704);
/// tree5_1 and stickwoman since a sliding vertex left off the target approaches it by at
/// most its step (0.358 → 0.617, 0.299 → 0.690). tree4 was on the list from the polish's
/// long last step (0.329 → 0.542) to then (0.456: a padding hex flattened to a tenth of its
/// width where two tubes overlap, as on the other thin trees), and is back on it since the
/// padding cuts its layer below an eighth only where a hex would invert (0.428 → 0.505;
/// 0.738 with degree-3 splits from 21°). tree3, tree5_2, tree_filtered and tri_tore reach it
/// since a run below 0.5 is repeated at other densities (0.452 → 0.562, 0.441 → 0.570, 0.382
/// → 0.537, 0.416 → 0.567). big_tree0 since the reader drops a leaf beside its neighbour
/// (`Warning::EnclosedBranch`: 0.316 → 0.752). tree1, tree2 and tree5 since the first retry
/// splits degree-3 points from 45° (0.212 → 0.736, 0.413 → 0.519, 0.314 → 0.686). block
/// since the last retry pads its best run before the subdivision (0.461 → 0.518). tree0
/// since the second retry splits degree-4 points from 50° (0.401 → 0.737: a 31.2° pair).
/// tree6 since the per-junction retries split each branching point as the run that meshed
/// it best did (0.347 → 0.593: its runs at the first density had their worst hexes at
/// other points).
const SHARED_AT_MIN_FLOOR: [&str; 42] = [
    "block.skel",
    "cactus.skel",
    "dino.skel",
    "dinopet.skel",
    "santa_edited.skel",
    "2_3s_1_4.cgr",
    "2_3s_1_5.cgr",
    "2_3s_1_6.cgr",
    "big_tree0.cgr",
    "crasher0.cgr",
    "crasher1.cgr",
    "crasher3.cgr",
    "crasher4.cgr",
    "inter4.cgr",
    "inter5.cgr",
    "inter6.cgr",
    "inter6-2.cgr",
    "inter6_cube.cgr",
    "test10.cgr",
    "test13.cgr",
    "test14.cgr",
    "test15.cgr",
    "test16.cgr",
    "test18.cgr",
    "test19.cgr",
    "test20.cgr",
    "tree0.cgr",
    "tree00.cgr",
    "tree01.cgr",
    "tree1.cgr",
    "tree2.cgr",
    "tree3.cgr",
    "tree4.cgr",
    "tree5.cgr",
    "tree5_1.cgr",
    "tree5_2.cgr",
    "tree6.cgr",
    "tree_filtered.cgr",
    "tri_tore.cgr",
    "truncated_oct.cgr",
    "moebius.cg",
    "stickwoman.cg",
];

/// Shared inputs whose meshes do not reach the mean floor (mean SJ ≥ 0.90) yet: none since
/// degree-3 junctions split from 24° (tree1's branches are five radii long and most of its
/// junctions have a pair 20°–24° apart: 0.892 → 0.907). inter4 reaches it since its
/// tetrahedral 4-way junction, which no template fits, is split into two 3-way ones (0.875 →
/// 0.924).
const SHARED_BELOW_MEAN_FLOOR: [&str; 0] = [];

/// Every file of `../shared/data/skeletons`, then of `../shared/data/graphs`, each sorted by
/// name, read with radius 0.05 where it gives none; None (with a message) when a folder is
/// absent.
fn shared_skeletons() -> Option<Vec<(std::path::PathBuf, tubehex::Skeleton)>> {
    let opts = tubehex::skeleton::ReadOptions {
        default_radius: Some(0.05),
    };
    let mut all = Vec::new();
    for sub in ["skeletons", "graphs"] {
        let dir = crate::util::shared_data(sub)?;
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .expect("shared data")
            .map(|e| e.expect("entry").path())
            .collect();
        files.sort();
        for path in files {
            let (s, _) = read_skeleton(&path, &opts).unwrap_or_else(|e| panic!("{e}"));
            all.push((path, s));
        }
    }
    Some(all)
}

/// The default pipeline on every file of `../shared/data/skeletons` and `../shared/data/graphs`
/// (`--radius 0.05` where a file gives none): a valid mesh without a single inverted hex, and
/// the minimum floor on [`SHARED_AT_MIN_FLOOR`], the mean floor on all but
/// [`SHARED_BELOW_MEAN_FLOOR`]. The other floors are not reached everywhere yet (README,
/// Status).
#[test]
fn default_pipeline_on_shared_skeletons_has_no_inverted_hex() {
    let Some(shared) = shared_skeletons() else {
        return;
    };
    let (mut seen, mut floors, mut mean_floors, mut overlapped) = (0, 0, 0, 0);
    for (path, s) in shared {
        let name = path.display().to_string();
        let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let q = &out.report.quality;
        assert_eq!(
            q.inverted_count, 0,
            "{name}: {q:?} {:?}",
            out.report.attempts
        );
        assert!(q.min > 0.0, "{name}: {q:?}");
        let file = path
            .file_name()
            .and_then(|f| f.to_str())
            .unwrap_or_default();
        if SHARED_AT_MIN_FLOOR.contains(&file) {
            assert!(q.min >= 0.5, "{name}: min {}", q.min);
            floors += 1;
        }
        if file == "tree6.cgr" {
            // Its floor is the per-junction retries' doing.
            let attempts = &out.report.attempts;
            assert!(
                attempts
                    .iter()
                    .any(|a| a.chosen && a.junction_overrides > 0),
                "{attempts:?}"
            );
        }
        if !SHARED_BELOW_MEAN_FLOOR.contains(&file) {
            assert!(q.mean >= 0.90, "{name}: mean {}", q.mean);
            mean_floors += 1;
        }
        assert_valid_topology(&out.mesh, s.cycle_count(), s.component_count());
        let overlapping = crate::util::boundary_faces_inside_other_hexes(&out.mesh);
        eprintln!("{name}: {overlapping} boundary faces inside other hexes");
        if SHARED_SELF_OVERLAP.contains(&file) {
            // The check sees it (hexcheck agreed on the last ones: tree5 29 faces, 30);
            // once it is gone, the file leaves the list.
            assert!(overlapping > 0, "{name}: no overlap any more");
            overlapped += 1;
        } else {
            assert_eq!(overlapping, 0, "{name}: boundary faces inside other hexes");
        }
        seen += 1;
    }
    assert!(seen >= 40, "only {seen} shared skeletons");
    assert_eq!(floors, SHARED_AT_MIN_FLOOR.len());
    assert_eq!(mean_floors, seen - SHARED_BELOW_MEAN_FLOOR.len());
    assert_eq!(overlapped, SHARED_SELF_OVERLAP.len());
}

/// The shared inputs whose tubes still interpenetrate (README, Status: leaves inside a
/// neighbouring branch's tube on the thin trees); every other one is asserted free of it.
/// tree2 joined with the finish's stretch guard (fifteenth session: one face; hexcheck
/// agrees), which moved the thin trees' paths as any change does. tree1 left it (41 faces →
/// none, hexcheck agrees) with the untangling's leash and the padding's eighth (seventeenth
/// session), tree0 (5 faces → none) and tree2 (1 → none) when degree-3 junctions split from
/// 21° (was 18°). tree6 left it (277 faces → none) when the reader began dropping the
/// terminal branches that run beside a neighbour (four there), tree5 (29 → none) when
/// degree-3 junctions split from 24°: its 22.4° pair's crotch.
const SHARED_SELF_OVERLAP: [&str; 0] = [];

/// Three fixed rigid motions with uniform scalings: (rotation, scale, shift).
fn motions() -> [(glam::DQuat, f64, glam::DVec3); 3] {
    use glam::{DQuat, DVec3};
    [
        (
            DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            1e-2,
            DVec3::new(5.0, -3.0, 1.0),
        ),
        (
            DQuat::from_axis_angle(DVec3::new(-2.0, 0.5, 1.0).normalize(), 2.3),
            1e2,
            DVec3::new(-40.0, 7.0, 0.5),
        ),
        (
            DQuat::from_axis_angle(DVec3::new(0.3, -1.0, 0.2).normalize(), -1.1),
            3.7,
            DVec3::ZERO,
        ),
    ]
}

/// `s` moved by `rotation`, scaled by `scale` and shifted by `shift`.
fn moved(s: &tubehex::Skeleton, motion: (glam::DQuat, f64, glam::DVec3)) -> tubehex::Skeleton {
    let (rotation, scale, shift) = motion;
    let mut m = s.clone();
    for p in &mut m.positions {
        *p = rotation * *p * scale + shift;
    }
    for r in &mut m.radii {
        *r *= scale;
    }
    m
}

/// The floors survive rigid motions and uniform scalings (the quality issue asks for them
/// under any): three fixed motions of the Y, the jack, the split degree-7 and degree-12 stars
/// and the 25° pair keep min ≥ 0.5 and mean ≥ 0.90 and the same hex count. The optimizer is
/// not exactly invariant (last-bit differences change its path): star12's minimum is
/// 0.518–0.660 under these motions (0.637 unmoved); before the second polish-and-finish
/// round it was 0.489–0.633 and star12 was left out. The broom keeps the floors under them
/// too, without a hex count of its own (below).
#[test]
fn floors_hold_under_rigid_motions_and_scaling() {
    for name in ["y", "jack", "star7", "star12", "tight"] {
        let (s, _) = read_skeleton(&data(&format!("{name}.json")), &Default::default()).unwrap();
        let base = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
        for (k, &motion) in motions().iter().enumerate() {
            let out = mesh_skeleton(&moved(&s, motion), &MeshOptions::DEFAULT, &Silent).unwrap();
            let q = &out.report.quality;
            assert_eq!(
                out.mesh.hexes.len(),
                base.mesh.hexes.len(),
                "{name} motion {k}: {q:?} {:?}",
                out.report.attempts
            );
            assert!(
                q.min >= 0.5 && q.mean >= 0.90,
                "{name} motion {k}: min {} mean {}",
                q.min,
                q.mean
            );
        }
    }
    // The broom's floors hold too, but not always with the same mesh: its unsplit first run
    // is a draw near the floor (0.285 unmoved, 0.509 under the second motion, which is then
    // kept), the retry's split mesh about 0.80.
    let (s, _) = read_skeleton(&data("broom.json"), &Default::default()).unwrap();
    for (k, &motion) in motions().iter().enumerate() {
        assert_floors_hold(&format!("broom motion {k}"), &moved(&s, motion));
    }
}

/// The default pipeline on `s` (called `name` in messages) keeps the floors (min ≥ 0.5, mean
/// ≥ 0.90), without an inverted hex or a boundary face inside another hex, with a valid
/// topology.
fn assert_floors_hold(name: &str, s: &tubehex::Skeleton) {
    let out =
        mesh_skeleton(s, &MeshOptions::DEFAULT, &Silent).unwrap_or_else(|e| panic!("{name}: {e}"));
    let q = &out.report.quality;
    assert!(
        q.min >= 0.5 && q.mean >= 0.90 && q.inverted_count == 0,
        "{name}: {q:?} {:?}",
        out.report.attempts
    );
    assert_eq!(out.report.self_overlap_faces, 0, "{name}");
    assert_valid_topology(&out.mesh, s.cycle_count(), s.component_count());
}

/// The thin trees: their floors under one motion each are asserted in
/// [`thin_trees_keep_the_floors_under_rigid_motions`] (under more, measured: README,
/// Status), their freedom from inverted hexes under two more motions below.
const THIN_TREES: [&str; 13] = [
    "big_tree0",
    "tree0",
    "tree00",
    "tree01",
    "tree1",
    "tree2",
    "tree3",
    "tree4",
    "tree5",
    "tree5_1",
    "tree5_2",
    "tree6",
    "tri_tore",
];

/// Every other shared skeleton and graph keeps the floors (min ≥ 0.5, mean ≥ 0.90), no
/// inverted hex, no boundary face inside another hex and a valid topology under a rigid
/// motion with scaling: each file under one of the three [`motions`] in turn (by its place
/// in the sorted listing), as are the self-made skeletons the test above leaves out, under
/// all three. Thirty-second session: these 29 shared files under six other motions (seeds
/// 3–8 of `docs/scripts/move_skeleton.py`, scales 0.37, 2.9 and 13) all kept them too.
#[test]
fn other_shared_skeletons_keep_the_floors_under_rigid_motions() {
    for name in [
        "straight_tube",
        "taper",
        "arc",
        "t",
        "plus",
        "ring_arms",
        "grid3x3",
        "tree",
    ] {
        let (s, _) = read_skeleton(&data(&format!("{name}.json")), &Default::default()).unwrap();
        for (k, &motion) in motions().iter().enumerate() {
            assert_floors_hold(&format!("{name} motion {k}"), &moved(&s, motion));
        }
    }
    let Some(shared) = shared_skeletons() else {
        return;
    };
    let mut seen = 0;
    for (path, s) in shared {
        let stem = path
            .file_stem()
            .and_then(|f| f.to_str())
            .unwrap_or_default();
        if THIN_TREES.contains(&stem) {
            continue;
        }
        let k = seen % motions().len();
        let name = format!("{} motion {k}", path.display());
        assert_floors_hold(&name, &moved(&s, motions()[k]));
        seen += 1;
    }
    assert!(seen >= 29, "only {seen} shared skeletons");
}

/// The thin trees keep the floors under a rigid motion with scaling too: each under one of
/// the three [`motions`] in turn (by its place in [`THIN_TREES`]).
#[test]
fn thin_trees_keep_the_floors_under_rigid_motions() {
    let Some(dir) = crate::util::shared_data("graphs") else {
        return;
    };
    let opts = tubehex::skeleton::ReadOptions {
        default_radius: Some(0.05),
    };
    for (i, name) in THIN_TREES.iter().enumerate() {
        let (s, _) = read_skeleton(&dir.join(format!("{name}.cgr")), &opts).unwrap();
        let k = i % motions().len();
        let started = std::time::Instant::now();
        assert_floors_hold(&format!("{name} motion {k}"), &moved(&s, motions()[k]));
        println!(
            "{name} motion {k}: {:.1} s",
            started.elapsed().as_secs_f64()
        );
    }
}

/// dinopet.skel beats the paper's Table 1 (min .540, mean .919), inversion-free, under the
/// three motions too. Before the polish got its long last step, one motion left a padding
/// hex whose wall quad was a dart (angles 28°–156°) at 0.412.
#[test]
fn dinopet_beats_table_1_under_rigid_motions() {
    let Some(dir) = crate::util::shared_data("skeletons") else {
        return;
    };
    let (s, _) = read_skeleton(&dir.join("dinopet.skel"), &Default::default()).unwrap();
    for (k, &motion) in motions().iter().enumerate() {
        let out = mesh_skeleton(&moved(&s, motion), &MeshOptions::DEFAULT, &Silent).unwrap();
        let q = &out.report.quality;
        println!("dinopet motion {k}: min {:.3} mean {:.4}", q.min, q.mean);
        assert!(
            q.min >= 0.540 && q.mean >= 0.919 && q.inverted_count == 0,
            "dinopet motion {k}: min {} mean {} inverted {}",
            q.min,
            q.mean,
            q.inverted_count
        );
    }
}

/// The other two Table-1 skeletons beat the paper (min / mean SJ) at no more than twice its
/// hex count, unmoved and under the three motions: cactus.skel with the defaults (.635 /
/// .930, 2 400 hexes), santa_edited.skel at two subdivision levels (.514 / .965, 21 312
/// hexes: the paper's Santa is that fine; ours at one level has 3 456 hexes and a mean of
/// 0.929). Measured unmoved: 0.815 / 0.937 at 2 336 hexes, 0.665 / 0.967 at 20 736; the
/// finish's straightening up to 0.98 lifted santa's mean from 0.957. Santa also beats it
/// with fewer hexes than the paper's, at one level that splits edges in three, padded before
/// it: 0.718 / 0.966 at 17 496 hexes.
#[test]
fn cactus_and_santa_beat_table_1_under_rigid_motions() {
    let Some(dir) = crate::util::shared_data("skeletons") else {
        return;
    };
    let two_levels = MeshOptions {
        subdivision_levels: 2,
        ..MeshOptions::DEFAULT
    };
    let mut trisected = MeshOptions {
        subdivision_factor: 3,
        ..MeshOptions::DEFAULT
    };
    trisected.padding.before_subdivision = Some(true);
    for (file, opts, min, mean, max_hexes) in [
        ("cactus.skel", &MeshOptions::DEFAULT, 0.635, 0.930, 2 * 2400),
        ("santa_edited.skel", &two_levels, 0.514, 0.965, 2 * 21312),
        ("santa_edited.skel", &trisected, 0.514, 0.965, 21312),
    ] {
        let (s, _) = read_skeleton(&dir.join(file), &Default::default()).unwrap();
        let unmoved = (glam::DQuat::IDENTITY, 1.0, glam::DVec3::ZERO);
        for (k, motion) in std::iter::once(unmoved).chain(motions()).enumerate() {
            let out = mesh_skeleton(&moved(&s, motion), opts, &Silent).unwrap();
            let q = &out.report.quality;
            println!(
                "{file} motion {k}: {} hexes, min {:.3} mean {:.4}",
                q.hex_count, q.min, q.mean
            );
            assert!(
                q.min >= min && q.mean >= mean && q.inverted_count == 0,
                "{file} motion {k}: {q:?}"
            );
            assert!(
                q.hex_count <= max_hexes,
                "{file} motion {k}: {}",
                q.hex_count
            );
        }
    }
}

/// The thin trees, whose tubes overlap at tight junctions, stay free of inverted hexes
/// under two more rigid motions with scaling (with their own radii, 0.05 where a file gives
/// none). Under the second, tree6.cgr's coarse mesh used to spread over 300 radii while it
/// was untangled and kept 3 inverted hexes (min −0.886) through every retry; the untangling
/// now keeps each vertex within 1.5 of its edges of where it started (0.182 then; 0.020
/// since degree-3 junctions split from 21°).
#[test]
fn thin_trees_stay_inversion_free_under_rigid_motions() {
    use glam::{DQuat, DVec3};
    let Some(dir) = crate::util::shared_data("graphs") else {
        return;
    };
    let opts = tubehex::skeleton::ReadOptions {
        default_radius: Some(0.05),
    };
    let thin_motions = [
        (
            DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            1.7,
            DVec3::new(0.3, -2.0, 5.0),
        ),
        (
            DQuat::from_axis_angle(DVec3::new(-2.0, 1.0, 0.5).normalize(), 2.1),
            0.35,
            DVec3::new(10.0, 3.0, -1.0),
        ),
    ];
    for name in [
        "big_tree0",
        "tree0",
        "tree1",
        "tree2",
        "tree3",
        "tree4",
        "tree5",
        "tree6",
        "tri_tore",
    ] {
        let (s, _) = read_skeleton(&dir.join(format!("{name}.cgr")), &opts).unwrap();
        // Retries for a low minimum only add runs (the kept one never has more inverted
        // hexes than the first) and would triple this test's time: off here.
        let mesh_opts = MeshOptions {
            retry_below: Some(0.0),
            ..MeshOptions::DEFAULT
        };
        for (k, &motion) in thin_motions.iter().enumerate() {
            let m = moved(&s, motion);
            let out = mesh_skeleton(&m, &mesh_opts, &Silent).unwrap();
            let q = &out.report.quality;
            println!("{name} motion {k}: min {:.3} mean {:.3}", q.min, q.mean);
            assert!(
                q.inverted_count == 0 && q.min > 0.0,
                "{name} motion {k}: {q:?} {:?}",
                out.report.attempts
            );
            assert_valid_topology(&out.mesh, m.cycle_count(), m.component_count());
        }
    }
}

/// A Y whose third branch (length `length`, radius 0.5 like the others) leaves beside the
/// branch along x, its end `offset` from that branch's axis. Those ending within 2 radii
/// (1.0) are dropped by the reader, as the two tubes never part (at 0.45–0.65 from the axis
/// they left inverted hexes before: `Warning::EnclosedBranch`); those ending farther are
/// meshed, and neither may fold.
#[test]
fn a_branch_beside_its_neighbour_never_folds_the_mesh() {
    use tubehex::skeleton::{ReadOptions, SkeletonFormat, Warning, parse_skeleton};
    for (length, offset) in [
        (2.0f64, 0.07),
        (2.0, 0.35),
        (5.0, 0.52),
        (8.0, 0.45),
        (8.0, 0.65),
        (3.0, 0.85),
        (3.0, 1.2),
        (5.0, 1.2),
        (8.0, 1.2),
    ] {
        let angle = (offset / length).asin();
        let json = format!(
            r#"{{"vertices": [[0, 0, 0], [0, 0, -6], [10, 0, 0], [{}, {}, 0]],
                "radii": [0.5, 0.5, 0.5, 0.5], "edges": [[0, 1], [0, 2], [0, 3]]}}"#,
            length * angle.cos(),
            length * angle.sin()
        );
        let (s, warnings) = parse_skeleton(
            json.as_bytes(),
            SkeletonFormat::Json,
            &ReadOptions::default(),
        )
        .unwrap();
        let beside = offset < 1.0;
        assert_eq!(
            s.edges.len(),
            if beside { 2 } else { 3 },
            "{length} {offset}"
        );
        assert_eq!(
            warnings
                .iter()
                .filter(|w| matches!(w, Warning::EnclosedBranch { .. }))
                .count(),
            usize::from(beside)
        );
        let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
        let q = &out.report.quality;
        eprintln!("length {length}, offset {offset}: min {:.3}", q.min);
        assert_eq!(
            q.inverted_count, 0,
            "length {length}, offset {offset}: {q:?}"
        );
        assert!(q.min > 0.2, "length {length}, offset {offset}: {q:?}");
        assert_valid_topology(&out.mesh, 0, 1);
    }
}
