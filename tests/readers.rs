//! Skeleton readers and validation: the shared data files (`../shared/data`, skipped when
//! absent), the self-made `tests/data/*.json`, bad inputs (right error variant and place, for
//! JSON, `.skel`, `.cg` and `.graph`), format detection, round trips through every format, and
//! fuzzing (random bytes, mutated valid files, token soup: never a panic, and `Ok` always means
//! a skeleton that satisfies the invariants).

use proptest::prelude::*;
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tubehex::Skeleton;
use tubehex::skeleton::{
    RawEdge, RawSkeleton, RawVertex, ReadOptions, SkeletonError, SkeletonFormat, Source, Warning,
    parse_skeleton, read_skeleton, read_skeleton_as, validate,
};

use SkeletonFormat::{Cg, Graph, Json, Skel};

// ---------------------------------------------------------------------------------------------
// helpers

const NO_DEFAULT: ReadOptions = ReadOptions {
    default_radius: None,
};

fn with_radius(r: f64) -> ReadOptions {
    ReadOptions {
        default_radius: Some(r),
    }
}

fn parse(text: &str, format: SkeletonFormat) -> Result<(Skeleton, Vec<Warning>), SkeletonError> {
    parse_skeleton(text.as_bytes(), format, &NO_DEFAULT)
}

fn ok(text: &str, format: SkeletonFormat) -> (Skeleton, Vec<Warning>) {
    match parse(text, format) {
        Ok(r) => r,
        Err(e) => panic!("expected {format} to load, got: {e}\n{text}"),
    }
}

fn err(text: &str, format: SkeletonFormat) -> SkeletonError {
    match parse(text, format) {
        Ok((s, w)) => panic!("expected an error for {format}, got {s:?} {w:?}\n{text}"),
        Err(e) => e,
    }
}

/// The shared data directory, or `None` (with a message) when it is absent.
fn shared_data() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: {} is absent", dir.display());
        None
    }
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

fn name(p: &Path) -> &str {
    p.file_name().unwrap().to_str().unwrap()
}

/// degree → number of vertices with it.
fn degree_histogram(s: &Skeleton) -> BTreeMap<u32, usize> {
    let mut h = BTreeMap::new();
    for d in s.degrees() {
        *h.entry(d).or_insert(0) += 1;
    }
    h
}

/// The invariants [`validate`] promises.
fn assert_invariants(s: &Skeleton) {
    let n = s.positions.len();
    assert!(n > 0 && !s.edges.is_empty());
    assert_eq!(s.radii.len(), n);
    assert!(s.positions.iter().all(|p| p.is_finite()));
    assert!(s.radii.iter().all(|r| r.is_finite() && *r > 0.0));
    let mut seen = HashSet::new();
    for &[a, b] in &s.edges {
        assert!((a as usize) < n && (b as usize) < n);
        assert_ne!(a, b);
        assert!(seen.insert((a.min(b), a.max(b))), "duplicate edge");
        assert!(s.positions[a as usize] != s.positions[b as usize]);
    }
    assert!(s.degrees().iter().all(|&d| d > 0), "isolated vertex");
}

fn sorted_edges(s: &Skeleton) -> Vec<[u32; 2]> {
    let mut e: Vec<[u32; 2]> = s.edges.iter().map(|&[a, b]| [a.min(b), a.max(b)]).collect();
    e.sort();
    e
}

// ---------------------------------------------------------------------------------------------
// shared data

/// (file, V, E, degree histogram, radius range as printed in SOURCES.md)
type SkelRow = (
    &'static str,
    usize,
    usize,
    &'static [(u32, usize)],
    (f64, f64),
);

const SKEL_TABLE: &[SkelRow] = &[
    (
        "block.skel",
        694,
        696,
        &[(1, 2), (2, 689), (3, 1), (4, 1), (5, 1)],
        (0.013, 0.082),
    ),
    (
        "cactus.skel",
        180,
        179,
        &[(1, 4), (2, 174), (3, 2)],
        (0.025, 0.064),
    ),
    (
        "dino.skel",
        199,
        198,
        &[(1, 6), (2, 191), (4, 2)],
        (0.018, 0.24),
    ),
    (
        "dinopet.skel",
        336,
        335,
        &[(1, 12), (2, 318), (3, 2), (4, 4)],
        (0.011, 0.59),
    ),
    (
        "santa_edited.skel",
        28,
        27,
        &[(1, 5), (2, 21), (3, 1), (4, 1)],
        (0.0022, 0.0092),
    ),
];

/// `a` rounds to the 2-significant-digit `printed`.
fn close(a: f64, printed: f64) -> bool {
    (a - printed).abs() <= 0.05 * printed
}

#[test]
fn shared_skel_files_match_the_table() {
    let Some(dir) = shared_data() else { return };
    let files = files_in(&dir.join("skeletons"));
    assert_eq!(files.len(), SKEL_TABLE.len(), "{files:?}");
    for &(file, v, e, degrees, (rmin, rmax)) in SKEL_TABLE {
        let path = dir.join("skeletons").join(file);
        let (s, warnings) = read_skeleton(&path, &NO_DEFAULT).unwrap_or_else(|e| panic!("{e}"));
        assert!(warnings.is_empty(), "{file}: {warnings:?}");
        assert_invariants(&s);
        assert_eq!((s.positions.len(), s.edges.len()), (v, e), "{file}");
        let expected: BTreeMap<u32, usize> = degrees.iter().copied().collect();
        assert_eq!(degree_histogram(&s), expected, "{file}");
        let lo = s.radii.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = s.radii.iter().copied().fold(0.0, f64::max);
        assert!(
            close(lo, rmin) && close(hi, rmax),
            "{file}: radii {lo} – {hi}"
        );
    }
    // block.skel has 3 cycles; cactus is planar.
    let (block, _) = read_skeleton(&dir.join("skeletons/block.skel"), &NO_DEFAULT).unwrap();
    assert_eq!(block.cycle_count(), 3);
    let (cactus, _) = read_skeleton(&dir.join("skeletons/cactus.skel"), &NO_DEFAULT).unwrap();
    assert!(cactus.positions.iter().all(|p| p.z.abs() < 0.01));
}

#[test]
fn santa_loads_despite_the_id_gap() {
    let Some(dir) = shared_data() else { return };
    let path = dir.join("skeletons/santa_edited.skel");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(
        !text.lines().any(|l| l.starts_with("7 ")),
        "id 7 should be missing"
    );
    let (s, _) = read_skeleton(&path, &NO_DEFAULT).unwrap();
    // id 28 (the last line) is vertex 27, joined to ids 1 and 2 (vertices 1 and 2).
    assert_eq!(s.positions.len(), 28);
    let e = sorted_edges(&s);
    assert!(e.contains(&[1, 27]) && e.contains(&[2, 27]), "{e:?}");
    assert!((s.positions[27].x - -0.001312).abs() < 1e-12);
}

#[test]
fn shared_graph_files_load() {
    let Some(dir) = shared_data() else { return };
    let files = files_in(&dir.join("graphs"));
    assert!(files.len() >= 30, "{files:?}");
    for path in &files {
        let file = name(path);
        let text = std::fs::read_to_string(path).unwrap();
        let count = |c: &str| {
            text.lines()
                .filter(|l| l.trim_start().starts_with(c))
                .count()
        };
        let (s, w) = read_skeleton(path, &with_radius(0.1)).unwrap_or_else(|e| panic!("{e}"));
        assert_invariants(&s);
        // tree1.cgr has two equal edges leaving a vertex in one direction: their far ends are
        // one point, merged; big_tree0.cgr has a one-edge branch ending inside its branching
        // point's ball, dropped; tree6.cgr has four terminal branches beside a neighbour
        // (3°–20° apart), big_tree0.cgr and tree1.cgr two, tree0.cgr and tree2.cgr one, and
        // tree_filtered.cgr two (two-radius twigs whose ends' balls overlap; with the first gone, the stub that used to end inside that
        // junction's ball continues the trunk instead), dropped. tree6.cgr has two pairs of edges
        // 7° apart whose tubes overlap over their whole 12.5 radii, tree0.cgr and tree3.cgr one,
        // merged. No other shared graph needs a repair.
        let overlaps = w
            .iter()
            .filter(|w| matches!(w, Warning::OverlappingEdge { .. }))
            .count();
        let dropped = w
            .iter()
            .filter(|w| matches!(w, Warning::IsolatedVertex { .. }))
            .count();
        let buried = w
            .iter()
            .filter(|w| matches!(w, Warning::BuriedBranch { .. }))
            .count();
        let enclosed = w
            .iter()
            .filter(|w| matches!(w, Warning::EnclosedBranch { .. }))
            .count();
        let merged = w
            .iter()
            .filter(|w| matches!(w, Warning::MergedEdges { .. }))
            .count();
        assert_eq!(
            (overlaps, dropped, buried, enclosed, merged),
            (
                usize::from(file == "tree1.cgr"),
                overlaps,
                usize::from(file == "big_tree0.cgr"),
                match file {
                    "tree6.cgr" => 4,
                    "big_tree0.cgr" | "tree1.cgr" | "tree_filtered.cgr" => 2,
                    "tree0.cgr" | "tree2.cgr" => 1,
                    _ => 0,
                },
                match file {
                    "tree6.cgr" => 2,
                    "tree0.cgr" | "tree3.cgr" => 1,
                    _ => 0,
                }
            ),
            "{file}: {w:?}"
        );
        // A dropped terminal branch takes as many vertices as edges with it, one at least; a
        // merge one vertex and one edge.
        let removed_vertices = count("v ") - dropped - s.positions.len();
        let removed_edges = count("e ") - overlaps - s.edges.len();
        assert_eq!(removed_vertices, removed_edges, "{file}");
        assert!(removed_vertices >= buried + enclosed + merged, "{file}");
        assert_eq!(
            buried + enclosed + merged == 0,
            removed_vertices == 0,
            "{file}"
        );
        let no_default = read_skeleton(path, &NO_DEFAULT);
        if file.ends_with(".cgr") {
            assert_eq!(
                w.len(),
                2 * overlaps + buried + enclosed + merged,
                "{file}: {w:?}"
            );
            let (s2, _) = no_default.unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s2, s);
            assert!(s.radii.iter().all(|&r| r != 0.1 || text.contains(" 0.1")));
        } else {
            // .cg: no radius (moebius) or on one vertex only (stickwoman).
            let e = no_default.expect_err(file);
            let msg = e.to_string();
            assert!(msg.starts_with(&path.display().to_string()), "{msg}");
            assert!(msg.contains("--radius"), "{msg}");
            match (file, e.inner()) {
                ("moebius.cg", SkeletonError::MissingRadius { line: None }) => {
                    assert!(msg.contains("the file has no radius"), "{msg}");
                    assert!(w.is_empty());
                    assert!(s.radii.iter().all(|&r| r == 0.1));
                }
                ("stickwoman.cg", SkeletonError::MissingRadius { line: Some(2) }) => {
                    assert!(matches!(
                        w.as_slice(),
                        [Warning::PartialRadius {
                            with_radius: 1,
                            vertices: 19,
                            ..
                        }]
                    ));
                    assert_eq!(s.radii[1], 1.5);
                    assert_eq!(s.radii[0], 0.1);
                }
                other => panic!("unexpected {other:?}"),
            }
        }
    }
    let load = |f: &str| {
        read_skeleton(&dir.join("graphs").join(f), &with_radius(0.1))
            .unwrap()
            .0
    };
    assert_eq!(load("tri_tore.cgr").cycle_count(), 10);
    assert_eq!(load("moebius.cg").cycle_count(), 11);
    assert_eq!(load("stickwoman.cg").cycle_count(), 1);
    assert_eq!(load("truncated_oct.cgr").degrees().iter().max(), Some(&12));
    assert_eq!(load("crasher3.cgr").positions.len(), 257); // header "NE: 256"
    assert_eq!(load("tree4.cgr").positions.len(), 34); // lines starting with a tab
}

// ---------------------------------------------------------------------------------------------
// self-made data

/// (file, V, E, cycles, max degree, leaves)
const OWN_TABLE: &[(&str, usize, usize, usize, u32, usize)] = &[
    ("arc.json", 32, 31, 0, 2, 2),
    ("broom.json", 9, 8, 0, 4, 4),
    ("grid3x3.json", 81, 84, 4, 4, 0),
    ("jack.json", 61, 60, 0, 6, 6),
    ("plus.json", 41, 40, 0, 4, 4),
    ("ring_arms.json", 96, 96, 1, 3, 4),
    ("star12.json", 97, 96, 0, 12, 12),
    ("star7.json", 57, 56, 0, 7, 7),
    ("straight_tube.json", 21, 20, 0, 2, 2),
    ("t.json", 31, 30, 0, 3, 3),
    ("taper.json", 21, 20, 0, 2, 2),
    ("tight.json", 33, 32, 0, 4, 4),
    ("tree.json", 311, 310, 0, 3, 17),
    ("y.json", 31, 30, 0, 3, 3),
];

#[test]
fn own_json_files_load() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let files: Vec<PathBuf> = files_in(&dir)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    let names: Vec<&str> = files.iter().map(|p| name(p)).collect();
    let expected: Vec<&str> = OWN_TABLE.iter().map(|t| t.0).collect();
    assert_eq!(names, expected);
    for &(file, v, e, cycles, max_degree, leaves) in OWN_TABLE {
        let (s, w) = read_skeleton(&dir.join(file), &NO_DEFAULT).unwrap_or_else(|e| panic!("{e}"));
        assert!(w.is_empty(), "{file}: {w:?}");
        assert_invariants(&s);
        assert_eq!((s.positions.len(), s.edges.len()), (v, e), "{file}");
        assert_eq!(s.component_count(), 1, "{file}");
        assert_eq!(s.cycle_count(), cycles, "{file}");
        let deg = s.degrees();
        assert_eq!(deg.iter().max(), Some(&max_degree), "{file}");
        assert_eq!(deg.iter().filter(|&&d| d == 1).count(), leaves, "{file}");
        // realistic spacing: edges 0.8–1.5 × the mean radius of their ends (but on the taper,
        // spaced 1 apart on purpose: the test of radius-adaptive resampling;
        if file == "taper.json" {
            let lengths: Vec<f64> = s
                .edges
                .iter()
                .map(|&[a, b]| s.positions[a as usize].distance(s.positions[b as usize]))
                .collect();
            assert!(lengths.iter().all(|l| (l - 1.0).abs() < 1e-12), "{file}");
            continue;
        }
        // and on the broom, 12.5 radii long as the thin trees' edges (whose junctions it is)
        if file == "broom.json" {
            for &[a, b] in &s.edges {
                let len = s.positions[a as usize].distance(s.positions[b as usize]);
                assert!((len - 12.5).abs() < 1e-6, "{file}: {len}");
            }
            continue;
        }
        for &[a, b] in &s.edges {
            let (a, b) = (a as usize, b as usize);
            let len = s.positions[a].distance(s.positions[b]);
            let r = 0.5 * (s.radii[a] + s.radii[b]);
            assert!(
                (0.8..=1.5).contains(&(len / r)),
                "{file}: edge {a}-{b}: {len} vs {r}"
            );
        }
    }
    let (tree, _) = read_skeleton(&dir.join("tree.json"), &NO_DEFAULT).unwrap();
    let (lo, hi) = tree
        .radii
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
    assert!((lo - 0.7f64.powi(4)).abs() < 1e-9 && hi == 1.0, "{lo} {hi}");
    assert!(
        tree.positions.iter().any(|p| p.x.abs() > 1.0)
            && tree.positions.iter().any(|p| p.y.abs() > 1.0)
    );
}

// ---------------------------------------------------------------------------------------------
// bad inputs: JSON (places are array indices)

fn json(vertices: &str, radii: &str, edges: &str) -> String {
    format!("{{\"vertices\": {vertices},\n \"radii\": {radii},\n \"edges\": {edges}}}")
}

const V3: &str = "[[0,0,0],[1,0,0],[2,0,0]]";

#[test]
fn json_good() {
    let (s, w) = ok(&json(V3, "[1, 1, 0.5]", "[[0,1],[1,2]]"), Json);
    assert!(w.is_empty());
    assert_eq!(s.radii, vec![1.0, 1.0, 0.5]);
    assert_eq!(s.edges, vec![[0, 1], [1, 2]]);
}

#[test]
fn json_infinite_coordinate() {
    let e = err(
        &json("[[0,0,0],[1,0,1e999],[2,0,0]]", "[1,1,1]", "[[0,1]]"),
        Json,
    );
    let SkeletonError::Json { path, line, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(path.as_deref(), Some("vertices[1][2]"));
    assert_eq!(*line, 1);
    assert!(e.to_string().contains("number out of range"), "{e}");
}

#[test]
fn json_nan_coordinate_via_validate() {
    // JSON has no NaN literal; the check itself is exercised on a raw skeleton.
    let raw = RawSkeleton {
        vertices: vec![
            RawVertex {
                position: [0.0; 3],
                radius: 1.0,
                source: Source::Index(0),
                radius_source: Source::Index(0),
            },
            RawVertex {
                position: [1.0, f64::NAN, 0.0],
                radius: 1.0,
                source: Source::Index(1),
                radius_source: Source::Index(1),
            },
        ],
        edges: vec![RawEdge {
            ends: [0, 1],
            source: Source::Index(0),
        }],
    };
    let e = validate(raw).unwrap_err();
    assert!(matches!(
        e,
        SkeletonError::NonFiniteCoordinate {
            at: Source::Index(1),
            axis: 1,
            ..
        }
    ));
    assert_eq!(e.to_string(), "vertices[1]: coordinate 1 is NaN");
}

#[test]
fn json_bad_radius() {
    for (r, shown) in [("-0.5", "-0.5"), ("0", "0")] {
        let e = err(&json(V3, &format!("[1, {r}, 1]"), "[[0,1],[1,2]]"), Json);
        assert!(
            matches!(
                e,
                SkeletonError::BadRadius {
                    at: Source::Index(1),
                    ..
                }
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            format!("radii[1]: radius {shown} must be > 0")
        );
    }
    let text = "{\"vertices\": [[0,0,0],[1,0,0]], \"radius\": -2, \"edges\": [[0,1]]}";
    assert!(matches!(
        err(text, Json),
        SkeletonError::BadDefaultRadius { .. }
    ));
}

#[test]
fn json_edge_out_of_range() {
    for (edges, index) in [("[[0,1],[1,3]]", 3), ("[[0,1],[-1,2]]", -1)] {
        let e = err(&json(V3, "[1,1,1]", edges), Json);
        match &e {
            SkeletonError::EdgeOutOfRange {
                at: Source::Index(1),
                index: i,
                vertex_count: 3,
            } => {
                assert_eq!(*i, index)
            }
            _ => panic!("{e:?}"),
        }
        assert!(e.to_string().starts_with("edges[1]: vertex index"), "{e}");
    }
}

#[test]
fn json_self_loop() {
    let e = err(&json(V3, "[1,1,1]", "[[0,1],[1,2],[2,2]]"), Json);
    assert!(
        matches!(
            e,
            SkeletonError::SelfLoop {
                at: Source::Index(2),
                vertex: Source::Index(2)
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "edges[2]: edge joins the vertex at vertices[2] to itself"
    );
}

#[test]
fn json_duplicate_edge_is_merged() {
    let (s, w) = ok(&json(V3, "[1,1,1]", "[[0,1],[1,2],[1,0]]"), Json);
    assert_eq!(s.edges, vec![[0, 1], [1, 2]]);
    assert_eq!(
        w,
        vec![Warning::DuplicateEdge {
            at: Source::Index(2),
            first: Source::Index(0)
        }]
    );
    assert_eq!(
        w[0].to_string(),
        "edges[2]: duplicate of the edge at edges[0], merged"
    );
}

#[test]
fn json_isolated_vertex_is_dropped() {
    let (s, w) = ok(
        &json(
            "[[0,0,0],[9,9,9],[1,0,0],[2,0,0]]",
            "[1,7,1,1]",
            "[[0,2],[2,3]]",
        ),
        Json,
    );
    assert_eq!(s.positions.len(), 3);
    assert_eq!(s.radii, vec![1.0, 1.0, 1.0]);
    assert_eq!(s.edges, vec![[0, 1], [1, 2]]);
    assert_eq!(
        w,
        vec![Warning::IsolatedVertex {
            at: Source::Index(1)
        }]
    );
}

#[test]
fn json_empty() {
    assert!(matches!(
        err(&json("[]", "[]", "[]"), Json),
        SkeletonError::NoVertices
    ));
    assert!(matches!(
        err(&json(V3, "[1,1,1]", "[]"), Json),
        SkeletonError::NoEdges
    ));
}

#[test]
fn json_coincident_joined_vertices() {
    let e = err(
        &json("[[0,0,0],[1,0,0],[1,0,0]]", "[1,1,1]", "[[0,1],[1,2]]"),
        Json,
    );
    assert!(matches!(
        e,
        SkeletonError::CoincidentVertices {
            at: Source::Index(1),
            a: Source::Index(1),
            b: Source::Index(2),
            ..
        }
    ));
    // Coincident but not joined: fine.
    ok(
        &json("[[0,0,0],[1,0,0],[1,0,0]]", "[1,1,1]", "[[0,1],[0,2]]"),
        Json,
    );
}

#[test]
fn json_truncated_and_garbage() {
    let full = json(V3, "[1,1,1]", "[[0,1],[1,2]]");
    for cut in [1, 10, full.len() / 2, full.len() - 1] {
        let e = err(&full[..cut], Json);
        assert!(matches!(e, SkeletonError::Json { .. }), "{e:?}");
        assert!(e.to_string().contains("EOF"), "{e}");
    }
    let e = err(&json("[[0,0,0],[1,\"a\",0]]", "[1,1]", "[[0,1]]"), Json);
    let SkeletonError::Json { path, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(path.as_deref(), Some("vertices[1][1]"));
    let e = err(&json("[[0,0,0],[1,0]]", "[1,1]", "[[0,1]]"), Json);
    let SkeletonError::Json { path, message, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(path.as_deref(), Some("vertices[1]"), "{message}");
    let e = err(&json(V3, "[1,1,1]", "[[0,1.5]]"), Json);
    let SkeletonError::Json { path, line, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!((path.as_deref(), *line), (Some("edges[0][1]"), 3));
    assert!(matches!(
        err("[1, 2]", Json),
        SkeletonError::Json { path: None, .. }
    ));
    assert!(matches!(
        err("{\"vertices\": [[0,0,0]]}", Json),
        SkeletonError::Json { .. }
    ));
}

#[test]
fn json_radius_sources() {
    let no_radii = format!("{{\"vertices\": {V3}, \"edges\": [[0,1],[1,2]]}}");
    let e = err(&no_radii, Json);
    assert!(matches!(e, SkeletonError::MissingRadius { line: None }));
    assert!(e.to_string().contains("--radius"));
    let (s, _) = parse_skeleton(no_radii.as_bytes(), Json, &with_radius(0.3)).unwrap();
    assert_eq!(s.radii, vec![0.3; 3]);
    let one = format!("{{\"vertices\": {V3}, \"radius\": 2, \"edges\": [[0,1],[1,2]]}}");
    assert_eq!(ok(&one, Json).0.radii, vec![2.0; 3]);
    let e = err(&json(V3, "[1,1]", "[[0,1]]"), Json);
    assert!(
        matches!(
            e,
            SkeletonError::CountMismatch {
                expected: 3,
                found: 2,
                ..
            }
        ),
        "{e:?}"
    );
    // A bad default radius is refused up front.
    let e = parse_skeleton(no_radii.as_bytes(), Json, &with_radius(-1.0)).unwrap_err();
    assert!(matches!(e, SkeletonError::BadDefaultRadius { .. }));
}

// ---------------------------------------------------------------------------------------------
// bad inputs: .skel (places are line numbers)

/// A .skel file from vertex lines (after the header and count lines, so the first is line 3).
fn skel(lines: &[&str]) -> String {
    let mut s = format!(
        "ID Cx Cy Cz RADIUS #NEIGHBORS NEIGHBORS_LIST\n{}\n",
        lines.len()
    );
    for l in lines {
        s.push_str(l);
        s.push_str(" \n");
    }
    s
}

const S0: &str = "0 0 0 0 0.1 1 1";
const S1: &str = "1 1 0 0 0.1 2 0 2";
const S2: &str = "2 2 0 0 0.1 1 1";

#[test]
fn skel_good() {
    let (s, w) = ok(&skel(&[S0, S1, S2]), Skel);
    assert!(w.is_empty());
    assert_eq!(sorted_edges(&s), vec![[0, 1], [1, 2]]);
    // listed at one end only, ids with a gap, CRLF line ends
    let text =
        skel(&["10 0 0 0 0.1 1 30", "30 1 0 0 0.1 0", "20 2 0 0 0.1 1 30"]).replace('\n', "\r\n");
    let (s, _) = ok(&text, Skel);
    assert_eq!(sorted_edges(&s), vec![[0, 1], [1, 2]]);
}

#[test]
fn skel_non_finite_coordinate() {
    let e = err(&skel(&[S0, "1 1 nan 0 0.1 2 0 2", S2]), Skel);
    assert!(
        matches!(
            e,
            SkeletonError::NonFiniteCoordinate {
                at: Source::Line(4),
                axis: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "line 4: coordinate 1 is NaN");
    let e = err(&skel(&[S0, S1, "2 2 0 1e999 0.1 1 1"]), Skel);
    assert_eq!(e.to_string(), "line 5: coordinate 2 is infinite");
}

#[test]
fn skel_bad_radius() {
    let e = err(&skel(&[S0, "1 1 0 0 -0.5 2 0 2", S2]), Skel);
    assert!(matches!(
        e,
        SkeletonError::BadRadius {
            at: Source::Line(4),
            ..
        }
    ));
    assert_eq!(e.to_string(), "line 4: radius -0.5 must be > 0");
    let e = err(&skel(&[S0, S1, "2 2 0 0 0 1 1"]), Skel);
    assert!(matches!(
        e,
        SkeletonError::BadRadius {
            at: Source::Line(5),
            ..
        }
    ));
}

/// Coordinates and radii beyond ±1e100 would overflow once cubed (volumes, scaled Jacobians):
/// they are refused with the place, like non-finite ones.
#[test]
fn too_large_coordinates_and_radii_are_refused() {
    let e = err(&skel(&[S0, "1 1 -3e231 0 0.1 2 0 2", S2]), Skel);
    assert!(
        matches!(
            e,
            SkeletonError::CoordinateTooLarge {
                at: Source::Line(4),
                axis: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "line 4: coordinate 1 is -3e231, beyond ±1e100 (volumes would overflow)"
    );
    assert_eq!(e.line(), Some(4));
    let e = err(&json(V3, "[1, 2e150, 1]", "[[0,1],[1,2]]"), Json);
    assert!(
        matches!(
            e,
            SkeletonError::RadiusTooLarge {
                at: Source::Index(1),
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "radii[1]: radius 2e150 is beyond 1e100 (volumes would overflow)"
    );
    // The bound itself is accepted.
    let (s, _) = ok(&skel(&[S0, "1 1 1e100 0 0.1 2 0 2", S2]), Skel);
    assert_eq!(s.positions[1].y, 1e100);
}

#[test]
fn skel_unknown_neighbor() {
    let e = err(&skel(&[S0, "1 1 0 0 0.1 2 0 7", S2]), Skel);
    assert!(
        matches!(e, SkeletonError::UnknownNeighbor { line: 4, id: 7 }),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "line 4: neighbor id 7 is not the id of any vertex"
    );
}

#[test]
fn skel_self_loop() {
    let e = err(&skel(&[S0, S1, "2 2 0 0 0.1 2 1 2"]), Skel);
    assert!(
        matches!(
            e,
            SkeletonError::SelfLoop {
                at: Source::Line(5),
                vertex: Source::Line(5)
            }
        ),
        "{e:?}"
    );
}

#[test]
fn skel_duplicate_edge_and_isolated_vertex() {
    let (s, w) = ok(
        &skel(&[S0, "1 1 0 0 0.1 3 0 2 2", S2, "3 5 5 5 0.1 0"]),
        Skel,
    );
    assert_eq!(sorted_edges(&s), vec![[0, 1], [1, 2]]);
    assert_eq!(s.positions.len(), 3);
    assert_eq!(
        w,
        vec![
            Warning::DuplicateEdge {
                at: Source::Line(4),
                first: Source::Line(4)
            },
            Warning::IsolatedVertex {
                at: Source::Line(6)
            }
        ]
    );
}

#[test]
fn skel_empty() {
    assert!(matches!(
        err("header\n0\n", Skel),
        SkeletonError::NoVertices
    ));
    assert!(matches!(
        err("header\n", Skel),
        SkeletonError::MissingValue { line: 2, .. }
    ));
    assert!(matches!(err("", Skel), SkeletonError::MissingValue { .. }));
    let e = err(&skel(&["0 0 0 0 1 0", "1 1 0 0 1 0"]), Skel);
    assert!(matches!(e, SkeletonError::NoEdges));
}

#[test]
fn skel_coincident_joined_vertices() {
    let e = err(&skel(&[S0, "1 0 0 0 0.1 2 0 2", S2]), Skel);
    assert!(
        matches!(
            e,
            SkeletonError::CoincidentVertices {
                at: Source::Line(3),
                a: Source::Line(3),
                b: Source::Line(4),
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .starts_with("line 3: edge joins coincident vertices at line 3 and line 4"),
        "{e}"
    );
}

#[test]
fn skel_truncated() {
    let full = skel(&[S0, S1, S2]);
    let two_lines: String = full.lines().take(4).map(|l| format!("{l}\n")).collect();
    let e = err(&two_lines, Skel);
    assert!(
        matches!(
            e,
            SkeletonError::CountMismatch {
                line: Some(2),
                expected: 3,
                found: 2,
                ..
            }
        ),
        "{e:?}"
    );
    let cut = &full[..full.len() - 4]; // "2 2 0 0 0.1 1 1 \n" loses "1 1 \n"
    let e = err(cut, Skel);
    assert!(
        matches!(e, SkeletonError::MissingValue { line: 5, .. }),
        "{e:?}"
    );
    let e = err(&skel(&[S0, "1 1 0 0 0.1 3 0 2", S2]), Skel);
    assert!(
        matches!(e, SkeletonError::MissingValue { line: 4, .. }),
        "{e:?}"
    );
}

#[test]
fn skel_garbage() {
    let e = err(&skel(&[S0, "1 1 0 zero 0.1 2 0 2", S2]), Skel);
    assert!(
        matches!(&e, SkeletonError::BadNumber { line: 4, text, .. } if text == "zero"),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "line 4: z coordinate: 'zero' is not a number"
    );
    let e = err(&skel(&[S0, "1.5 1 0 0 0.1 2 0 2", S2]), Skel);
    assert!(matches!(
        e,
        SkeletonError::BadNumber {
            line: 4,
            integer: true,
            ..
        }
    ));
    let e = err(&skel(&[S0, "1 1 0 0 0.1 2 0 2 9", S2]), Skel);
    assert!(matches!(e, SkeletonError::ExtraValues { line: 4, .. }));
    let e = err(&skel(&[S0, S1, "1 2 0 0 0.1 1 1"]), Skel);
    assert!(matches!(
        e,
        SkeletonError::DuplicateId {
            line: 5,
            id: 1,
            first_line: 4
        }
    ));
    let e = err(&format!("{}extra line\n", skel(&[S0, S1, S2])), Skel);
    assert!(
        matches!(e, SkeletonError::UnexpectedLine { line: 6, .. }),
        "{e:?}"
    );
    let e = err("header\nthree\n", Skel);
    assert!(matches!(e, SkeletonError::BadNumber { line: 2, .. }));
    let mut bytes = skel(&[S0, "1 1 0 X0 0.1 2 0 2", S2]).into_bytes();
    let at = bytes.iter().position(|&b| b == b'X').unwrap();
    bytes[at] = 0xFF; // invalid UTF-8
    let e = parse_skeleton(&bytes, Skel, &NO_DEFAULT).unwrap_err();
    assert!(
        matches!(e, SkeletonError::BadNumber { line: 4, .. }),
        "{e:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// bad inputs: .cg / .cgr (places are line numbers)

fn cg(vertices: &[&str], edges: &[&str]) -> String {
    let mut s = format!("# D:3 NV:{} NE:{}\n", vertices.len(), edges.len());
    for v in vertices {
        let _ = writeln!(s, "v {v}");
    }
    for e in edges {
        let _ = writeln!(s, "e {e}");
    }
    s
}

const C3: [&str; 3] = ["0 0 0 0.5", "1 0 0 0.5", "2 0 0 0.5"];

#[test]
fn cg_good() {
    let (s, w) = ok(&cg(&C3, &["0 1", "1 2"]), Cg);
    assert!(w.is_empty());
    assert_eq!(s.edges, vec![[0, 1], [1, 2]]);
    // 1-based, tabs, comments, blank lines, "NE: 2"
    let text =
        "\n# D:3 NV:3 NE: 2\n\tv 0 0 0 0.5\n# comment\nv 1 0 0 0.5\n\nv 2 0 0 0.5\n\te 1 2\ne 2 3";
    let (s, _) = ok(text, Cg);
    assert_eq!(s.edges, vec![[0, 1], [1, 2]]);
}

#[test]
fn cg_non_finite_coordinate() {
    let e = err(
        &cg(&["0 0 0 0.5", "1 NaN 0 0.5", "2 0 0 0.5"], &["0 1", "1 2"]),
        Cg,
    );
    assert!(
        matches!(
            e,
            SkeletonError::NonFiniteCoordinate {
                at: Source::Line(3),
                axis: 1,
                ..
            }
        ),
        "{e:?}"
    );
    let e = err(
        &cg(&["0 0 0 0.5", "1 0 0 0.5", "-inf 0 0 0.5"], &["0 1", "1 2"]),
        Cg,
    );
    assert_eq!(e.to_string(), "line 4: coordinate 0 is infinite");
}

#[test]
fn cg_bad_radius() {
    let e = err(
        &cg(&["0 0 0 0.5", "1 0 0 -0.5", "2 0 0 0.5"], &["0 1", "1 2"]),
        Cg,
    );
    assert_eq!(e.to_string(), "line 3: radius -0.5 must be > 0");
    let e = err(
        &cg(&["0 0 0 0.5", "1 0 0 0.5", "2 0 0 0"], &["0 1", "1 2"]),
        Cg,
    );
    assert!(matches!(
        e,
        SkeletonError::BadRadius {
            at: Source::Line(4),
            ..
        }
    ));
}

#[test]
fn cg_edge_out_of_range() {
    let e = err(&cg(&C3, &["0 1", "1 5"]), Cg);
    assert!(
        matches!(
            e,
            SkeletonError::EdgeOutOfRange {
                at: Source::Line(6),
                index: 5,
                vertex_count: 3
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .starts_with("line 6: vertex index 5 out of range"),
        "{e}"
    );
    let e = err(&cg(&C3, &["0 -1", "1 2"]), Cg);
    assert!(
        matches!(
            e,
            SkeletonError::EdgeOutOfRange {
                at: Source::Line(5),
                index: -1,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn cg_self_loop() {
    let e = err(&cg(&C3, &["0 1", "1 1"]), Cg);
    assert!(
        matches!(
            e,
            SkeletonError::SelfLoop {
                at: Source::Line(6),
                vertex: Source::Line(3)
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "line 6: edge joins the vertex at line 3 to itself"
    );
}

#[test]
fn cg_duplicate_edge_and_isolated_vertex() {
    let (s, w) = ok(
        &cg(
            &["0 0 0 0.5", "1 0 0 0.5", "5 5 5 0.5", "2 0 0 0.5"],
            &["0 1", "1 3", "3 1"],
        ),
        Cg,
    );
    assert_eq!(s.edges, vec![[0, 1], [1, 2]]);
    assert_eq!(s.positions[2].x, 2.0);
    assert_eq!(
        w,
        vec![
            Warning::DuplicateEdge {
                at: Source::Line(8),
                first: Source::Line(7)
            },
            Warning::IsolatedVertex {
                at: Source::Line(4)
            }
        ]
    );
    assert_eq!(
        w[1].to_string(),
        "line 4: isolated vertex (no edge), dropped"
    );
}

#[test]
fn cg_empty() {
    assert!(matches!(
        err("# D:3 NV:0 NE:0\n", Cg),
        SkeletonError::NoVertices
    ));
    assert!(matches!(err(&cg(&C3, &[]), Cg), SkeletonError::NoEdges));
    assert!(matches!(
        err("", Cg),
        SkeletonError::MissingValue { line: 1, .. }
    ));
}

#[test]
fn cg_coincident_joined_vertices() {
    let e = err(
        &cg(&["0 0 0 0.5", "0 0 0 0.5", "2 0 0 0.5"], &["1 2", "0 1"]),
        Cg,
    );
    assert!(
        matches!(
            e,
            SkeletonError::CoincidentVertices {
                at: Source::Line(6),
                a: Source::Line(2),
                b: Source::Line(3),
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn cg_truncated() {
    let full = cg(&C3, &["0 1", "1 2"]);
    let short: String = full.lines().take(5).map(|l| format!("{l}\n")).collect();
    let e = err(&short, Cg);
    assert!(
        matches!(
            e,
            SkeletonError::CountMismatch {
                line: Some(1),
                expected: 2,
                found: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "line 1: expected 2 edge lines (NE in the header), found 1"
    );
    let short: String = full.lines().take(3).map(|l| format!("{l}\n")).collect();
    let e = err(&short, Cg);
    assert!(
        matches!(
            e,
            SkeletonError::CountMismatch {
                line: Some(1),
                expected: 3,
                found: 2,
                ..
            }
        ),
        "{e:?}"
    );
    let e = err(&full[..full.len() - 3], Cg); // "e 1 2\n" → "e 1"
    assert!(
        matches!(e, SkeletonError::MissingValue { line: 6, .. }),
        "{e:?}"
    );
}

#[test]
fn cg_garbage() {
    let e = err(
        &cg(&["0 0 0 0.5", "1 0 0 x", "2 0 0 0.5"], &["0 1", "1 2"]),
        Cg,
    );
    assert_eq!(e.to_string(), "line 3: the radius: 'x' is not a number");
    let e = err(&cg(&C3, &["0 1", "1 two"]), Cg);
    assert!(
        matches!(
            e,
            SkeletonError::BadNumber {
                line: 6,
                integer: true,
                ..
            }
        ),
        "{e:?}"
    );
    let e = err(
        &cg(&["0 0 0 0.5 9", "1 0 0 0.5", "2 0 0 0.5"], &["0 1", "1 2"]),
        Cg,
    );
    assert!(
        matches!(e, SkeletonError::ExtraValues { line: 2, .. }),
        "{e:?}"
    );
    let e = err(&cg(&C3, &["0 1", "1 2"]).replace("e 0 1", "f 0 1"), Cg);
    assert!(
        matches!(e, SkeletonError::UnexpectedLine { line: 5, .. }),
        "{e:?}"
    );
    let e = err("D:3 NV:1 NE:0\n", Cg);
    assert!(
        matches!(e, SkeletonError::UnexpectedLine { line: 1, .. }),
        "{e:?}"
    );
    let e = err("# D:3 NV:x NE:0\n", Cg);
    assert!(
        matches!(e, SkeletonError::BadNumber { line: 1, .. }),
        "{e:?}"
    );
}

#[test]
fn cg_missing_radius() {
    let none = cg(&["0 0 0", "1 0 0", "2 0 0"], &["0 1", "1 2"]);
    let e = err(&none, Cg);
    assert!(matches!(e, SkeletonError::MissingRadius { line: None }));
    assert!(
        e.to_string().contains("the file has no radius") && e.to_string().contains("--radius R")
    );
    let (s, w) = parse_skeleton(none.as_bytes(), Cg, &with_radius(0.25)).unwrap();
    assert_eq!((s.radii, w), (vec![0.25; 3], vec![]));
    let some = cg(&["0 0 0 0.5", "1 0 0", "2 0 0"], &["0 1", "1 2"]);
    let e = err(&some, Cg);
    assert!(matches!(e, SkeletonError::MissingRadius { line: Some(3) }));
    assert!(
        e.to_string().starts_with("line 3: vertex has no radius"),
        "{e}"
    );
    let (s, w) = parse_skeleton(some.as_bytes(), Cg, &with_radius(0.25)).unwrap();
    assert_eq!(s.radii, vec![0.5, 0.25, 0.25]);
    assert!(matches!(
        w.as_slice(),
        [Warning::PartialRadius {
            with_radius: 1,
            vertices: 3,
            ..
        }]
    ));
}

// ---------------------------------------------------------------------------------------------
// bad inputs: .graph

const G_GOOD: &str = "nodes\n0 0 0\n1 0 0\n2 0 0\nedges\n0 1\n1 2\nradii\n0.5\n0.5\n0.25\n";

#[test]
fn graph_good_and_bad() {
    let (s, _) = ok(G_GOOD, Graph);
    assert_eq!(s.radii, vec![0.5, 0.5, 0.25]);
    let no_radii = G_GOOD.split("radii").next().unwrap();
    assert!(matches!(
        err(no_radii, Graph),
        SkeletonError::MissingRadius { line: None }
    ));
    assert_eq!(
        parse_skeleton(no_radii.as_bytes(), Graph, &with_radius(2.0))
            .unwrap()
            .0
            .radii,
        vec![2.0; 3]
    );
    let e = err(&G_GOOD.replace("0.25\n", ""), Graph);
    assert!(
        matches!(
            e,
            SkeletonError::CountMismatch {
                line: Some(8),
                expected: 3,
                found: 2,
                ..
            }
        ),
        "{e:?}"
    );
    let e = err(&G_GOOD.replace("1 2\n", "1 3\n"), Graph);
    assert!(
        matches!(
            e,
            SkeletonError::EdgeOutOfRange {
                at: Source::Line(7),
                index: 3,
                ..
            }
        ),
        "{e:?}"
    );
    let e = err(&G_GOOD.replace("1 0 0\n", "1 0 -0.5e\n"), Graph);
    assert!(
        matches!(e, SkeletonError::BadNumber { line: 3, .. }),
        "{e:?}"
    );
    let e = err(&G_GOOD.replace("0.5\n0.5", "0.5\n-1"), Graph);
    assert_eq!(e.to_string(), "line 10: radius -1 must be > 0");
    let e = err(&format!("0 0 0\n{G_GOOD}"), Graph);
    assert!(
        matches!(e, SkeletonError::UnexpectedLine { line: 1, .. }),
        "{e:?}"
    );
    let e = err(&format!("{G_GOOD}arcs\n0 1 2\n"), Graph);
    assert!(
        matches!(e, SkeletonError::UnsupportedSection { line: 12, .. }),
        "{e:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// files, paths and format detection

#[test]
fn file_errors_carry_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.skel");
    std::fs::write(&path, skel(&[S0, "1 1 0 0 -0.5 2 0 2", S2])).unwrap();
    let e = read_skeleton(&path, &NO_DEFAULT).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("{}: line 4: radius -0.5 must be > 0", path.display())
    );
    assert_eq!(e.path(), Some(path.as_path()));
    assert_eq!(e.line(), Some(4));
    assert!(matches!(e.inner(), SkeletonError::BadRadius { .. }));
    assert!(!e.to_string().contains('\n'));

    let missing = dir.path().join("missing.json");
    let e = read_skeleton(&missing, &NO_DEFAULT).unwrap_err();
    assert!(
        matches!(&e, SkeletonError::Io { path, .. } if path == &missing),
        "{e:?}"
    );
    assert!(e.to_string().starts_with(&missing.display().to_string()));
}

#[test]
fn formats_by_extension_and_content() {
    for (file, format) in [
        ("a.json", Json),
        ("a.SKEL", Skel),
        ("a.cg", Cg),
        ("b.cgr", Cg),
        ("x/y.graph", Graph),
    ] {
        assert_eq!(
            SkeletonFormat::from_extension(Path::new(file)),
            Some(format),
            "{file}"
        );
        assert_eq!(
            file.rsplit('.')
                .next()
                .unwrap()
                .parse::<SkeletonFormat>()
                .unwrap(),
            format
        );
    }
    assert_eq!(SkeletonFormat::from_extension(Path::new("a.txt")), None);
    assert_eq!(SkeletonFormat::from_extension(Path::new("noext")), None);
    assert!("obj".parse::<SkeletonFormat>().is_err());

    let samples = [
        (json(V3, "[1,1,1]", "[[0,1],[1,2]]"), Json),
        (
            format!("\n  {}", json(V3, "[1,1,1]", "[[0,1],[1,2]]")),
            Json,
        ),
        (cg(&C3, &["0 1", "1 2"]), Cg),
        (format!("\n{}", cg(&C3, &["0 1", "1 2"])), Cg),
        (G_GOOD.to_string(), Graph),
        (format!("# PySkelton\n{G_GOOD}"), Graph),
        (skel(&[S0, S1, S2]), Skel),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (i, (text, format)) in samples.iter().enumerate() {
        assert_eq!(SkeletonFormat::sniff(text.as_bytes()), *format, "{text}");
        let path = dir.path().join(format!("sample{i}.txt"));
        std::fs::write(&path, text).unwrap();
        let (s, _) = read_skeleton(&path, &NO_DEFAULT).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.positions.len(), 3);
        // an explicit format overrides the extension
        let wrong = dir.path().join(format!("sample{i}.json"));
        std::fs::write(&wrong, text).unwrap();
        assert!(read_skeleton_as(&wrong, Some(*format), &NO_DEFAULT).is_ok());
    }
}

// ---------------------------------------------------------------------------------------------
// round trips: a random skeleton written in each format reads back identically

fn write_as(s: &Skeleton, format: SkeletonFormat, variant: u8) -> String {
    let mut out = String::new();
    match format {
        Json => {
            let v: Vec<[f64; 3]> = s.positions.iter().map(|p| p.to_array()).collect();
            out =
                serde_json::json!({"vertices": v, "radii": s.radii, "edges": s.edges}).to_string();
        }
        Skel => {
            // ids with gaps; an edge listed at both ends or (variant odd) only at its first end
            let inc = s.incident_edges();
            let _ = writeln!(
                out,
                "ID Cx Cy Cz RADIUS #NEIGHBORS NEIGHBORS_LIST\n{}",
                s.positions.len()
            );
            for (i, p) in s.positions.iter().enumerate() {
                let ns: Vec<u32> = inc[i]
                    .iter()
                    .map(|&e| s.edges[e as usize])
                    .filter(|&[a, _]| variant.is_multiple_of(2) || a as usize == i)
                    .map(|[a, b]| if a as usize == i { b } else { a })
                    .collect();
                let _ = write!(
                    out,
                    "{} {} {} {} {} {}",
                    3 * i + 1,
                    p.x,
                    p.y,
                    p.z,
                    s.radii[i],
                    ns.len()
                );
                for n in ns {
                    let _ = write!(out, " {}", 3 * n + 1);
                }
                out.push_str(" \n");
            }
        }
        Cg => {
            let base = u32::from(variant % 2 == 1);
            let _ = writeln!(out, "# D:3 NV:{} NE:{}", s.positions.len(), s.edges.len());
            for (p, r) in s.positions.iter().zip(&s.radii) {
                let _ = writeln!(out, "\tv {} {} {} {}", p.x, p.y, p.z, r);
            }
            for [a, b] in &s.edges {
                let _ = writeln!(out, "e {} {}", a + base, b + base);
            }
        }
        Graph => {
            out.push_str("nodes\n");
            for p in &s.positions {
                let _ = writeln!(out, "{} {} {}", p.x, p.y, p.z);
            }
            out.push_str("edges\n");
            for [a, b] in &s.edges {
                let _ = writeln!(out, "{a} {b} ");
            }
            out.push_str("radii\n");
            for r in &s.radii {
                let _ = writeln!(out, "{r}");
            }
        }
    }
    out
}

/// A random connected skeleton: a random tree plus a few extra (non-duplicate) edges.
fn has_overlapping_edges(s: &Skeleton) -> bool {
    let dirs = |v: u32| -> Vec<glam::DVec3> {
        s.edges
            .iter()
            .filter_map(|&[a, b]| match (a == v, b == v) {
                (true, _) => Some(b),
                (_, true) => Some(a),
                _ => None,
            })
            .map(|w| (s.positions[w as usize] - s.positions[v as usize]).normalize())
            .collect()
    };
    (0..s.positions.len() as u32).any(|v| {
        let d = dirs(v);
        (0..d.len()).any(|i| (i + 1..d.len()).any(|j| d[i].dot(d[j]) >= 1e-2f64.cos()))
    })
}

fn arb_skeleton() -> impl Strategy<Value = Skeleton> {
    (2usize..40)
        .prop_flat_map(|n| {
            (
                prop::collection::vec(prop::array::uniform3(-1e3f64..1e3), n),
                prop::collection::vec(1e-4f64..10.0, n),
                prop::collection::vec(any::<prop::sample::Index>(), n - 1),
                prop::collection::vec(
                    (any::<prop::sample::Index>(), any::<prop::sample::Index>()),
                    0..5,
                ),
            )
                .prop_map(move |(pos, radii, parents, extra)| {
                    let mut edges: Vec<[u32; 2]> = parents
                        .iter()
                        .enumerate()
                        .map(|(i, p)| [p.index(i + 1) as u32, i as u32 + 1])
                        .collect();
                    let mut seen: HashSet<(u32, u32)> =
                        edges.iter().map(|&[a, b]| (a.min(b), a.max(b))).collect();
                    for (a, b) in extra {
                        let (a, b) = (a.index(n) as u32, b.index(n) as u32);
                        if a != b && seen.insert((a.min(b), a.max(b))) {
                            edges.push([a, b]);
                        }
                    }
                    Skeleton {
                        positions: pos.into_iter().map(glam::DVec3::from_array).collect(),
                        radii,
                        edges,
                    }
                })
        })
        // validation reroutes edges leaving a vertex in one direction (0.01 rad apart)
        .prop_filter("overlapping edges", |s| !has_overlapping_edges(s))
        // joined vertices must be apart (the bounding box is at most ~3500 across)
        .prop_filter("joined vertices too close", |s| {
            s.edges
                .iter()
                .all(|&[a, b]| s.positions[a as usize].distance(s.positions[b as usize]) > 1e-6)
        })
        // nor may validation have anything to repair: a terminal branch buried in its
        // junction's ball or inside a neighbour's tube (radii up to 10 make one now and then)
        // is dropped with a warning, which the validation tests check
        .prop_filter("the reader would repair it", |s| {
            tubehex::skeleton::repair(s).is_some_and(|(_, warnings)| warnings.is_empty())
        })
}

proptest! {
    #[test]
    fn round_trip_through_every_format(s in arb_skeleton(), variant in 0u8..4) {
        for format in SkeletonFormat::ALL {
            let text = write_as(&s, format, variant);
            let (back, warnings) = parse(&text, format).map_err(|e| TestCaseError::fail(format!("{format}: {e}\n{text}")))?;
            prop_assert!(warnings.is_empty(), "{format}: {warnings:?}");
            assert_invariants(&back);
            if format == Json {
                // serde_json without its `float_roundtrip` feature may be 1 ulp off
                let near = |a: f64, b: f64| (a - b).abs() <= 2.0 * f64::EPSILON * a.abs().max(b.abs());
                let same = back.positions.iter().zip(&s.positions).all(|(p, q)| (0..3).all(|k| near(p[k], q[k])));
                prop_assert!(same && back.positions.len() == s.positions.len(), "{:?}", back.positions);
                prop_assert!(back.radii.iter().zip(&s.radii).all(|(a, b)| near(*a, *b)));
            } else {
                prop_assert_eq!(&back.positions, &s.positions, "{}", format);
                prop_assert_eq!(&back.radii, &s.radii, "{}", format);
            }
            if format == Skel {
                prop_assert_eq!(sorted_edges(&back), sorted_edges(&s));
            } else {
                prop_assert_eq!(&back.edges, &s.edges, "{}", format);
            }
            prop_assert_eq!(SkeletonFormat::sniff(text.as_bytes()), format);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// fuzzing: never a panic, and Ok means the invariants hold

fn check_never_panics(bytes: &[u8]) -> Result<(), TestCaseError> {
    for format in SkeletonFormat::ALL {
        for opts in [NO_DEFAULT, with_radius(1.0)] {
            if let Ok((s, _)) = parse_skeleton(bytes, format, &opts) {
                assert_invariants(&s);
            }
        }
    }
    Ok(())
}

fn interesting_byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        any::<u8>(),
        prop::sample::select(b"0123456789-+.eE \t\n\r:#[]{},\"vnaif".to_vec()),
    ]
}

/// A valid file of each format, to mutate.
fn valid_files() -> Vec<String> {
    vec![
        include_str!("data/t.json").to_string(),
        json(V3, "[1,1,1]", "[[0,1],[1,2]]"),
        skel(&[S0, S1, S2]),
        cg(&C3, &["0 1", "1 2"]),
        G_GOOD.to_string(),
    ]
}

#[derive(Debug, Clone)]
enum Mutation {
    Replace(prop::sample::Index, u8),
    Insert(prop::sample::Index, u8),
    Delete(prop::sample::Index),
    Truncate(prop::sample::Index),
    Duplicate(prop::sample::Index, prop::sample::Index),
}

fn arb_mutation() -> impl Strategy<Value = Mutation> {
    use prop::sample::Index;
    prop_oneof![
        4 => (any::<Index>(), interesting_byte()).prop_map(|(i, b)| Mutation::Replace(i, b)),
        3 => (any::<Index>(), interesting_byte()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        3 => any::<Index>().prop_map(Mutation::Delete),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::Duplicate(a, b)),
    ]
}

fn mutate(mut bytes: Vec<u8>, mutations: &[Mutation]) -> Vec<u8> {
    for m in mutations {
        if bytes.is_empty() {
            break;
        }
        let n = bytes.len();
        match m {
            Mutation::Replace(i, b) => bytes[i.index(n)] = *b,
            Mutation::Insert(i, b) => bytes.insert(i.index(n + 1), *b),
            Mutation::Delete(i) => {
                bytes.remove(i.index(n));
            }
            Mutation::Truncate(i) => bytes.truncate(i.index(n)),
            Mutation::Duplicate(a, b) => {
                let (a, b) = (a.index(n), b.index(n));
                let chunk = bytes[a.min(b)..a.max(b)].to_vec();
                bytes.splice(a.max(b)..a.max(b), chunk).for_each(drop);
            }
        }
    }
    bytes
}

/// Lines of plausible tokens, to reach deeper into the text readers than random bytes do.
fn token_soup() -> impl Strategy<Value = String> {
    let token = prop::sample::select(vec![
        "v",
        "e",
        "#",
        "# D:3",
        "NV:",
        "NE:",
        "D:",
        "nodes",
        "edges",
        "radii",
        "arcs",
        "0",
        "1",
        "2",
        "3",
        "-1",
        "0.5",
        "-0.5",
        "1e999",
        "nan",
        "inf",
        "-0",
        "99999999999999999999",
        "x",
        "{",
        "}",
        "[",
        "]",
        ",",
        "\"vertices\":",
        "\"edges\":",
        "\"radii\":",
        "\t",
    ]);
    let line = prop::collection::vec(token, 0..8).prop_map(|t| t.join(" "));
    prop::collection::vec(line, 0..20).prop_map(|l| l.join("\n"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(interesting_byte(), 0..400)) {
        check_never_panics(&bytes)?;
    }

    #[test]
    fn mutated_files_never_panic(
        file in any::<prop::sample::Index>(),
        mutations in prop::collection::vec(arb_mutation(), 1..4),
    ) {
        let files = valid_files();
        let base = files[file.index(files.len())].clone().into_bytes();
        check_never_panics(&mutate(base, &mutations))?;
    }

    #[test]
    fn token_soup_never_panics(text in token_soup()) {
        check_never_panics(text.as_bytes())?;
        // also behind each format's usual header
        for header in ["# D:3 NV:3 NE:2\n", "ID\n3\n", "nodes\n"] {
            check_never_panics(format!("{header}{text}").as_bytes())?;
        }
    }
}
