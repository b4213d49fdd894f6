//! End-to-end coarse meshing of self-made and shared skeletons: topology, counts, quality.

use crate::util::{
    assert_no_duplicate_vertices, assert_valid_mesh, assert_valid_topology, fibonacci,
    has_coincident_vertices, star,
};
use glam::DVec3;
use tubehex::Skeleton;
use tubehex::connection::ConnectionKind;
use tubehex::pipeline::{MeshOptions, Silent, mesh_skeleton};

/// The coarse mesh (issue 2's construction alone: no fitting, no optimization).
fn mesh(s: &Skeleton) -> tubehex::pipeline::MeshOutput {
    mesh_skeleton(s, &MeshOptions::COARSE, &Silent).expect("meshing")
}

#[test]
fn straight_tube_is_perfect_sweep() {
    let s = star(&[DVec3::X], 20.0, 1, 1.0);
    let out = mesh(&s);
    assert_eq!(out.report.skeleton_edges, 20);
    assert_eq!(out.mesh.hexes.len(), 80);
    assert_eq!(out.mesh.positions.len(), 21 * 9);
    assert_valid_mesh(&out.mesh, 0, 1);
    assert_eq!(out.report.quality.inverted_count, 0);
    assert!(out.report.quality.min > 0.7, "{:?}", out.report.quality);
    assert_eq!(out.mesh.caps.len(), 2);
}

#[test]
fn planar_junctions_have_no_inverted_hex() {
    let y: Vec<DVec3> = (0..3)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 3.0;
            DVec3::new(a.cos(), a.sin(), 0.0)
        })
        .collect();
    let t = [DVec3::X, -DVec3::X, DVec3::Y];
    let plus = [DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y];
    let jack = [
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ];
    for (name, dirs) in [
        ("y", &y[..]),
        ("t", &t[..]),
        ("plus", &plus[..]),
        ("jack", &jack[..]),
    ] {
        let out = mesh(&star(dirs, 10.0, 1, 1.0));
        assert_valid_mesh(&out.mesh, 0, 1);
        let q = &out.report.quality;
        eprintln!(
            "{name}: min {:.3} mean {:.3} kinds {:?}",
            q.min,
            q.mean,
            out.report
                .branching_points
                .iter()
                .map(|b| b.kind)
                .collect::<Vec<_>>()
        );
        assert_eq!(q.inverted_count, 0, "{name}: {q:?}");
        let cube = out.report.branching_points[0].kind == ConnectionKind::Cube;
        let expected = 4 * out.report.skeleton_edges + if cube { 8 } else { 0 };
        assert_eq!(out.mesh.hexes.len(), expected, "{name}");
    }
}

#[test]
fn high_degree_stars_are_valid() {
    // The sphere partition itself, at every degree: no junction splitting.
    let unsplit = MeshOptions {
        junctions: tubehex::skeleton::SplitOptions::OFF,
        ..MeshOptions::COARSE
    };
    for n in [5, 7, 9, 12, 16, 20, 32] {
        let s = star(&fibonacci(n), 8.0, 1, 1.0);
        let out = mesh_skeleton(&s, &unsplit, &Silent).expect("meshing");
        assert_valid_mesh(&out.mesh, 0, 1);
        let bp = &out.report.branching_points[0];
        eprintln!(
            "star{n}: kind {:?} min {:.3} outside {}",
            bp.kind, out.report.quality.min, bp.entry_points_outside
        );
        assert_eq!(bp.degree, n);
        assert!(out.report.junction_splits.is_empty());
        // By default the star becomes a cluster of junctions of degree 7 at most, as valid.
        let split = mesh(&s);
        assert_valid_mesh(&split.mesh, 0, 1);
        // The centre is split in the first pass; a sub-centre still of degree ≥ 5 in a later.
        let first = &split.report.junction_splits[0];
        assert_eq!((first.pass, first.degree), (0, n), "star{n}");
        assert!(split.report.junction_splits[1..].iter().all(|j| j.pass > 0));
        let degrees: Vec<usize> = split
            .report
            .branching_points
            .iter()
            .map(|b| b.degree)
            .collect();
        assert!(degrees.iter().all(|&d| d <= 7), "star{n}: {degrees:?}");
        assert_eq!(first.group_sizes.iter().sum::<usize>(), n);
    }
}

#[test]
fn ring_with_arms_has_genus_one() {
    let mut s = Skeleton::default();
    let m = 40;
    for i in 0..m {
        let a = i as f64 * std::f64::consts::TAU / m as f64;
        s.positions.push(10.0 * DVec3::new(a.cos(), a.sin(), 0.0));
        s.radii.push(1.0);
        s.edges.push([i as u32, ((i + 1) % m) as u32]);
    }
    for k in 0..4 {
        let i = k * m / 4;
        let p = s.positions[i];
        let mut prev = i as u32;
        for j in 1..=5 {
            s.positions.push(p * (1.0 + 0.12 * j as f64));
            s.radii.push(1.0);
            let id = s.positions.len() as u32 - 1;
            s.edges.push([prev, id]);
            prev = id;
        }
    }
    let out = mesh(&s);
    assert_valid_mesh(&out.mesh, 1, 1);
    assert_eq!(
        out.report.quality.inverted_count, 0,
        "{:?}",
        out.report.quality
    );
}

#[test]
fn pure_cycle_closes() {
    let mut s = Skeleton::default();
    let m = 30;
    for i in 0..m {
        let a = i as f64 * std::f64::consts::TAU / m as f64;
        s.positions
            .push(10.0 * DVec3::new(a.cos(), a.sin(), 0.2 * (3.0 * a).sin()));
        s.radii.push(1.0);
        s.edges.push([i as u32, ((i + 1) % m) as u32]);
    }
    let out = mesh(&s);
    assert_valid_mesh(&out.mesh, 1, 1);
    assert_eq!(out.report.quality.inverted_count, 0);
}

/// Reads a skeleton file of the project or the shared data.
fn read(path: &std::path::Path) -> Skeleton {
    let opts = tubehex::skeleton::ReadOptions {
        default_radius: Some(0.05),
    };
    tubehex::skeleton::read_skeleton(path, &opts)
        .expect("readable")
        .0
}

/// The invariants of every coarse mesh: valid topology, genus = skeleton cycles, one boundary
/// per component, 4 hexes per resampled edge plus 8 per cube branching point.
fn assert_coarse_mesh_invariants(name: &str, s: &Skeleton) -> tubehex::pipeline::MeshOutput {
    let out = mesh(s);
    let cubes = out
        .report
        .branching_points
        .iter()
        .filter(|b| b.kind == ConnectionKind::Cube)
        .count();
    assert_eq!(
        out.mesh.hexes.len(),
        4 * out.report.skeleton_edges + 8 * cubes,
        "{name}"
    );
    assert_eq!(
        out.report.skeleton_cycles,
        s.cycle_count(),
        "{name}: resampling kept the cycles"
    );
    assert_valid_topology(&out.mesh, s.cycle_count(), s.component_count());
    if has_coincident_vertices(s) {
        eprintln!(
            "{name}: two skeleton vertices coincide; not checking mesh vertices for duplicates"
        );
    } else {
        assert_no_duplicate_vertices(&out.mesh);
    }
    assert_eq!(
        out.mesh.caps.len(),
        out.skeleton.degrees().iter().filter(|&&d| d == 1).count()
    );
    assert!(out.report.quality.min.is_finite(), "{name}");
    out
}

#[test]
fn self_made_skeletons_give_valid_meshes() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).expect("tests/data") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_string();
        let out = assert_coarse_mesh_invariants(&name, &read(&path));
        if ["straight_tube", "arc", "y", "t", "plus", "jack"].contains(&name.as_str()) {
            assert_eq!(
                out.report.quality.inverted_count, 0,
                "{name}: {:?}",
                out.report.quality.min
            );
        }
        seen += 1;
    }
    assert!(seen >= 11, "only {seen} self-made skeletons");
}

#[test]
fn shared_skeletons_and_graphs_give_valid_meshes() {
    for sub in ["skeletons", "graphs"] {
        let Some(dir) = crate::util::shared_data(sub) else {
            return;
        };
        for entry in std::fs::read_dir(&dir).expect("shared data") {
            let path = entry.expect("entry").path();
            let name = path
                .file_name()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string();
            assert_coarse_mesh_invariants(&name, &read(&path));
        }
    }
}

mod invariance {
    use super::*;
    use glam::DQuat;
    use proptest::prelude::*;

    fn moved(s: &Skeleton, rotation: DQuat, scale: f64, shift: DVec3) -> Skeleton {
        Skeleton {
            positions: s
                .positions
                .iter()
                .map(|p| rotation * (*p * scale) + shift)
                .collect(),
            radii: s.radii.iter().map(|r| r * scale).collect(),
            edges: s.edges.clone(),
        }
    }

    fn assert_same(a: &tubehex::pipeline::MeshOutput, b: &tubehex::pipeline::MeshOutput) {
        assert_eq!(a.mesh.hexes.len(), b.mesh.hexes.len());
        let (qa, qb) = (&a.report.quality, &b.report.quality);
        assert!(
            (qa.min - qb.min).abs() <= 1e-6 * qa.min.abs().max(1e-3),
            "{} vs {}",
            qa.min,
            qb.min
        );
        assert!(
            (qa.mean - qb.mean).abs() <= 1e-6 * qa.mean.abs(),
            "{} vs {}",
            qa.mean,
            qb.mean
        );
    }

    fn fixture(name: &str) -> Skeleton {
        read(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data")
                .join(name),
        )
    }

    #[test]
    fn scaled_by_powers_of_ten() {
        for name in ["y.json", "t.json", "star7.json", "tree.json"] {
            let s = fixture(name);
            let base = mesh(&s);
            for scale in [1e-2, 1e2] {
                assert_same(
                    &base,
                    &mesh(&moved(
                        &s,
                        DQuat::IDENTITY,
                        scale,
                        DVec3::new(3.0, -7.0, 1e3 * scale),
                    )),
                );
            }
        }
    }

    /// With `canonical_pose`, a rigidly moved and scaled copy gets the moved mesh, bit for bit
    /// in its qualities: on star7.json and the thin tree2.cgr (whose minimum the input's own
    /// pose moved by ±0.2 under motions), which have distinct principal axes and are skewed
    /// along them. A symmetric input (the Y, the T, tree.json) is meshed in one of its
    /// symmetric poses, which one depending on the last bits, and is not asserted here.
    #[test]
    fn canonical_pose_meshes_a_moved_copy_as_the_moved_mesh() {
        let opts = MeshOptions {
            canonical_pose: true,
            ..MeshOptions::DEFAULT
        };
        let motion = (
            DQuat::from_axis_angle(DVec3::new(-2.0, 1.0, 0.5).normalize(), 2.1),
            0.35,
            DVec3::new(10.0, 3.0, -1.0),
        );
        let mut inputs = vec![("star7.json".to_string(), fixture("star7.json"))];
        if let Some(dir) = crate::util::shared_data("graphs") {
            let read_opts = tubehex::skeleton::ReadOptions {
                default_radius: Some(0.05),
            };
            let path = dir.join("tree2.cgr");
            let (s, _) = tubehex::skeleton::read_skeleton(&path, &read_opts).unwrap();
            inputs.push(("tree2.cgr".to_string(), s));
        }
        for (name, s) in inputs {
            let base = mesh_skeleton(&s, &opts, &Silent).unwrap();
            let copy = moved(&s, motion.0, motion.1, motion.2);
            let other = mesh_skeleton(&copy, &opts, &Silent).unwrap();
            crate::util::assert_moved_mesh(&name, &base, &other, motion);
            // The reported positions move too.
            let (pa, pb) = (
                &base.report.branching_points,
                &other.report.branching_points,
            );
            assert_eq!(pa.len(), pb.len());
            for (x, y) in pa.iter().zip(pb) {
                let expected = motion.0 * (DVec3::from(x.position) * motion.1) + motion.2;
                assert!(
                    (expected - DVec3::from(y.position)).length() < 1e-9,
                    "{name}"
                );
            }
            assert_eq!(
                base.skeleton.positions.len(),
                other.skeleton.positions.len()
            );
            for (r, q) in base.skeleton.radii.iter().zip(&other.skeleton.radii) {
                assert!(
                    (r * motion.1 - q).abs() <= 1e-9 * r,
                    "{name}: radius {q} for {r}"
                );
            }
        }
    }

    /// A skeleton job whose chosen run still misses `retry_below` after its retries is made
    /// again in its canonical pose, and the better run is kept. With a floor no mesh reaches
    /// (0.99) and the other retries off, star7.json (distinct principal axes) and a moved copy
    /// of it each get three more runs (the default for skeleton jobs), in the canonical pose and
    /// its first two turns: the same draws for both, so the same minima. `pose_retries` 2 makes
    /// the first two of them; 0 adds nothing, and a run at the default floor asks for no pose
    /// retry.
    #[test]
    fn a_skeleton_run_below_its_floor_is_made_again_in_the_canonical_pose() {
        let s = fixture("star7.json");
        let opts = MeshOptions {
            retries: 0,
            retry_below: Some(0.99),
            ..MeshOptions::DEFAULT
        };
        let motion = (
            DQuat::from_axis_angle(DVec3::new(-2.0, 1.0, 0.5).normalize(), 2.1),
            0.35,
            DVec3::new(10.0, 3.0, -1.0),
        );
        let turns = |out: &tubehex::pipeline::MeshOutput| -> Vec<Option<usize>> {
            out.report
                .attempts
                .iter()
                .map(|a| a.canonical_turn)
                .collect()
        };
        let base = mesh_skeleton(&s, &opts, &Silent).unwrap();
        let copy = mesh_skeleton(&moved(&s, motion.0, motion.1, motion.2), &opts, &Silent).unwrap();
        for out in [&base, &copy] {
            let attempts = &out.report.attempts;
            assert_eq!(
                turns(out),
                [None, Some(0), Some(1), Some(2)],
                "{attempts:?}"
            );
            let chosen: Vec<_> = attempts.iter().filter(|a| a.chosen).collect();
            assert_eq!(chosen.len(), 1, "{attempts:?}");
            let highest = attempts
                .iter()
                .map(|a| a.min_scaled_jacobian)
                .fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(chosen[0].min_scaled_jacobian, highest);
            assert_eq!(out.report.quality.min, highest);
            assert!(
                out.report
                    .timings_ms
                    .iter()
                    .any(|t| t.stage == "pose_retry"),
                "{:?}",
                out.report.timings_ms
            );
        }
        for turn in 1..4 {
            assert_eq!(
                base.report.attempts[turn].min_scaled_jacobian,
                copy.report.attempts[turn].min_scaled_jacobian
            );
        }
        let two = MeshOptions {
            pose_retries: Some(2),
            ..opts.clone()
        };
        let out = mesh_skeleton(&s, &two, &Silent).unwrap();
        assert_eq!(turns(&out), [None, Some(0), Some(1)]);
        let none = MeshOptions {
            pose_retries: Some(0),
            ..opts
        };
        let out = mesh_skeleton(&s, &none, &Silent).unwrap();
        assert_eq!(turns(&out), [None]);
        let out = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
        assert!(out.report.quality.min >= 0.5);
        assert_eq!(turns(&out), [None]);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
        #[test]
        fn rigid_motions_keep_count_and_quality(
            axis in prop::array::uniform3(-1.0f64..1.0),
            angle in -3.1f64..3.1,
            shift in prop::array::uniform3(-100.0f64..100.0),
            which in 0usize..4,
        ) {
            let axis = DVec3::from_array(axis);
            prop_assume!(axis.length() > 0.1);
            let s = fixture(["y.json", "t.json", "star7.json", "tree.json"][which]);
            let base = mesh(&s);
            let other = mesh(&moved(&s, DQuat::from_axis_angle(axis.normalize(), angle), 1.0, DVec3::from_array(shift)));
            assert_same(&base, &other);
        }
    }
}

/// Records the stages an observer is told about.
struct Recorder(std::sync::Mutex<Vec<(&'static str, usize, usize)>>);

impl tubehex::pipeline::Observer for Recorder {
    fn stage(&self, name: &'static str, index: usize, count: usize) {
        if let Ok(mut v) = self.0.lock() {
            v.push((name, index, count));
        }
    }
}

#[test]
fn observers_see_every_stage_in_order_with_its_place() {
    let s = star(&[DVec3::X, DVec3::Y, DVec3::Z], 4.0, 4, 0.5);
    let recorder = Recorder(std::sync::Mutex::new(Vec::new()));
    let out = tubehex::pipeline::mesh_skeleton(&s, &MeshOptions::DEFAULT, &recorder).unwrap();
    let seen = recorder.0.into_inner().unwrap();
    let names: Vec<&str> = seen.iter().map(|s| s.0).collect();
    assert_eq!(
        names,
        [
            "junctions",
            "resample",
            "connections",
            "frames",
            "chunks",
            "untangle",
            "subdivide",
            "pad",
            "fit",
            "optimize",
            "quality"
        ]
    );
    // Places strictly increase and stay below the count (a skeleton job skips "extract", the
    // first), so a progress fraction index / count never goes back nor past 1.
    let count = seen[0].2;
    assert!(seen.iter().all(|s| s.2 == count && s.1 < count));
    assert!(seen.windows(2).all(|w| w[0].1 < w[1].1), "{seen:?}");
    assert_eq!(seen[0].1, 1);
    // The report's timings name the same stages.
    let timed: Vec<&str> = out
        .report
        .timings_ms
        .iter()
        .map(|t| t.stage.as_str())
        .collect();
    assert_eq!(timed, names);
}

/// Inputs and options that would ask for more hexes than 32-bit indices address are refused
/// with [`PipelineError::TooManyHexes`] before any allocation, whether resampling (a radius far
/// too small for its edge) or subdivision would make them; levels beyond
/// [`MAX_SUBDIVISION_LEVELS`](tubehex::pipeline::MAX_SUBDIVISION_LEVELS) are refused by the
/// options' range rules first.
#[test]
fn runs_beyond_the_index_space_are_refused() {
    use tubehex::pipeline::{MAX_HEXES, PipelineError};
    let thin = Skeleton {
        positions: vec![DVec3::ZERO, DVec3::X],
        radii: vec![1e-12; 2],
        edges: vec![[0, 1]],
    };
    match mesh_skeleton(&thin, &MeshOptions::default(), &Silent) {
        Err(PipelineError::TooManyHexes { estimate }) => {
            assert!(estimate > f64::from(MAX_HEXES), "{estimate}")
        }
        other => panic!("expected TooManyHexes, got {:?}", other.map(|o| o.report)),
    }
    let tube = Skeleton {
        positions: vec![DVec3::ZERO, DVec3::X],
        radii: vec![0.2; 2],
        edges: vec![[0, 1]],
    };
    let opts = MeshOptions {
        subdivision_levels: 40,
        ..MeshOptions::default()
    };
    // So many levels are refused by the options' range rules before any estimate.
    let e = mesh_skeleton(&tube, &opts, &Silent).map(|o| o.report.hex_count);
    assert!(
        matches!(&e, Err(PipelineError::Options(o)) if o.field == "subdivision_levels"),
        "{e:?}"
    );
    // Three levels, within the rules, on a tube a few million radii long.
    let long = Skeleton {
        radii: vec![1e-7; 2],
        ..tube.clone()
    };
    let opts = MeshOptions {
        subdivision_levels: 3,
        ..MeshOptions::default()
    };
    let e = mesh_skeleton(&long, &opts, &Silent).map(|o| o.report.hex_count);
    assert!(
        matches!(e, Err(PipelineError::TooManyHexes { .. })),
        "{e:?}"
    );
    // The same tube with the default options is well inside the bound.
    let ok = mesh_skeleton(&tube, &MeshOptions::default(), &Silent).map(|o| o.report.hex_count);
    assert!(ok.is_ok_and(|n| n > 0));
}

/// A copy of an input scaled by 2^±300 is meshed at an exact power-of-two rescaling and
/// gets the same mesh, scaled: the quality measures (products of three squared lengths)
/// would otherwise overflow or underflow. Inputs near unit size take the plain path.
#[test]
fn far_from_unit_size_inputs_get_the_same_mesh_scaled() {
    // A Y whose bounding-box diagonal is in [1, 2), so that the rescaled copies land on it.
    let y = star(
        &[
            DVec3::X,
            DVec3::new(-0.5, 0.8, 0.1),
            DVec3::new(-0.4, -0.9, -0.2),
        ],
        0.6,
        4,
        0.08,
    );
    let unit = mesh_skeleton(&y, &MeshOptions::default(), &Silent).expect("unit copy");
    assert_eq!(unit.report.quality.inverted_count, 0);
    for k in [-300, 300] {
        let factor = 2f64.powi(k);
        let scaled = Skeleton {
            positions: y.positions.iter().map(|&p| p * factor).collect(),
            radii: y.radii.iter().map(|&r| r * factor).collect(),
            edges: y.edges.clone(),
        };
        let out = mesh_skeleton(&scaled, &MeshOptions::default(), &Silent).expect("scaled copy");
        assert_eq!(out.mesh.hexes, unit.mesh.hexes, "k = {k}");
        for (p, q) in out.mesh.positions.iter().zip(&unit.mesh.positions) {
            assert_eq!(*p, *q * factor, "k = {k}");
        }
        assert_eq!(out.report.quality.min, unit.report.quality.min);
        assert_eq!(out.report.quality.mean, unit.report.quality.mean);
    }
}
