//! Refinement stages on hand-made blocks and on coarse pipeline meshes (self-made skeletons in
//! `tests/data`, and `../shared/data/graphs/*.cgr` when present): subdivision counts, topology,
//! tags, volume and orientation; padding counts, topology, caps and the one-boundary-face rule.

use crate::util::shared_data;
use glam::DVec3;
use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;
use tubehex::hexmesh::{BoundaryTag, HEX_FACES, HexMesh, TopologyReport, check_topology};
use tubehex::pipeline::{MeshOptions, Silent, mesh_skeleton};
use tubehex::quality::scaled_jacobians;
use tubehex::refine::{PadOptions, PadStats, pad, subdivide};
use tubehex::skeleton::{ReadOptions, read_skeleton};

// ---------------------------------------------------------------------------------------------
// helpers

/// An n × n × n block over [0, 1]³, x-layers turned by `twist · x` about the x axis; faces
/// x = 0 and x = 1 are caps 0 and 1, the rest wall.
fn block(n: u32, twist: f64) -> HexMesh {
    let id = |i: u32, j: u32, k: u32| i + (n + 1) * (j + (n + 1) * k);
    let mut m = HexMesh {
        caps: vec![0, 1],
        ..HexMesh::default()
    };
    for k in 0..=n {
        for j in 0..=n {
            for i in 0..=n {
                let x = i as f64 / n as f64;
                let (y, z) = (j as f64 / n as f64 - 0.5, k as f64 / n as f64 - 0.5);
                let (s, c) = (twist * x).sin_cos();
                m.positions
                    .push(DVec3::new(x, 0.5 + c * y - s * z, 0.5 + s * y + c * z));
            }
        }
    }
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let h = [
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ];
                let on = [k == 0, k + 1 == n, j == 0, i + 1 == n, j + 1 == n, i == 0];
                for f in 0..6 {
                    if on[f] {
                        m.boundary_quads.push(HEX_FACES[f].map(|c| h[c]));
                        m.boundary_tags.push(match f {
                            3 => BoundaryTag::Cap(1),
                            5 => BoundaryTag::Cap(0),
                            _ => BoundaryTag::Wall,
                        });
                    }
                }
                m.hexes.push(h);
            }
        }
    }
    m
}

/// Distinct edges and faces of the hexes, counted with hash sets (independently of the crate).
fn edges_and_faces(m: &HexMesh) -> (usize, usize) {
    const EDGES: [[usize; 2]; 12] = [
        [0, 1],
        [1, 2],
        [2, 3],
        [3, 0],
        [4, 5],
        [5, 6],
        [6, 7],
        [7, 4],
        [0, 4],
        [1, 5],
        [2, 6],
        [3, 7],
    ];
    let mut e = HashSet::new();
    let mut f = HashSet::new();
    for h in &m.hexes {
        for [a, b] in EDGES {
            e.insert((h[a].min(h[b]), h[a].max(h[b])));
        }
        for face in &HEX_FACES {
            let mut k = face.map(|i| h[i]);
            k.sort_unstable();
            f.insert(k);
        }
    }
    (e.len(), f.len())
}

fn tag_counts(m: &HexMesh) -> BTreeMap<u32, usize> {
    let mut c = BTreeMap::new();
    for t in &m.boundary_tags {
        *c.entry(t.id()).or_default() += 1;
    }
    c
}

/// Volume enclosed by the boundary quads, each split into 4 triangles at its centroid.
fn enclosed_volume(m: &HexMesh) -> f64 {
    quads_volume(&m.positions, &m.boundary_quads)
}

fn quads_volume(p: &[DVec3], quads: &[[u32; 4]]) -> f64 {
    let mut v = 0.0;
    for q in quads {
        let c = q.iter().map(|&i| p[i as usize]).sum::<DVec3>() * 0.25;
        for k in 0..4 {
            let (a, b) = (p[q[k] as usize], p[q[(k + 1) % 4] as usize]);
            v += c.dot(a.cross(b)) / 6.0;
        }
    }
    v
}

/// For each hex, how many of its faces are boundary quads with a tag passing `filter`.
fn faces_on(m: &HexMesh, filter: impl Fn(BoundaryTag) -> bool) -> Vec<usize> {
    let key = |q: [u32; 4]| {
        let mut k = q;
        k.sort_unstable();
        k
    };
    let on: HashSet<[u32; 4]> = m
        .boundary_quads
        .iter()
        .zip(&m.boundary_tags)
        .filter(|(_, t)| filter(**t))
        .map(|(q, _)| key(*q))
        .collect();
    m.hexes
        .iter()
        .map(|h| {
            HEX_FACES
                .iter()
                .filter(|f| on.contains(&key(f.map(|i| h[i]))))
                .count()
        })
        .collect()
}

fn is_wall(t: BoundaryTag) -> bool {
    t == BoundaryTag::Wall
}

fn inverted(m: &HexMesh) -> usize {
    scaled_jacobians(m).iter().filter(|&&s| s <= 0.0).count()
}

/// Determinant of every corner triad of a hex (Verdict's corner order) is positive.
fn corners_positive(p: &[DVec3; 8]) -> bool {
    const CORNERS: [[usize; 4]; 8] = [
        [0, 1, 3, 4],
        [1, 2, 0, 5],
        [2, 3, 1, 6],
        [3, 0, 2, 7],
        [4, 7, 5, 0],
        [5, 4, 6, 1],
        [6, 5, 7, 2],
        [7, 6, 4, 3],
    ];
    CORNERS.iter().all(|c| {
        let o = p[c[0]];
        (p[c[1]] - o).dot((p[c[2]] - o).cross(p[c[3]] - o)) > 0.0
    })
}

/// The coarse meshes of the self-made skeletons, then of the shared `.cgr` graphs if present.
fn coarse_meshes(include_shared: bool) -> Vec<(String, HexMesh)> {
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data"))
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
    files.retain(|p| p.extension().is_some_and(|e| e == "json"));
    files.sort();
    assert!(files.len() >= 10, "tests/data has the self-made skeletons");
    if include_shared && let Some(dir) = shared_data("graphs") {
        let mut cgr: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        cgr.retain(|p| p.extension().is_some_and(|e| e == "cgr"));
        cgr.sort();
        files.extend(cgr);
    }
    let opts = ReadOptions {
        default_radius: None,
    };
    files
        .iter()
        .map(|path| {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let (s, _) = read_skeleton(path, &opts).unwrap_or_else(|e| panic!("{name}: {e}"));
            let out = mesh_skeleton(&s, &MeshOptions::COARSE, &Silent)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            (name, out.mesh)
        })
        .collect()
}

fn shape(t: &TopologyReport) -> (usize, i64) {
    (t.boundary_components, t.boundary_genus)
}

/// Asserts what subdividing `coarse` once must give.
fn assert_subdivision(name: &str, coarse: &HexMesh, fine: &HexMesh, before: &TopologyReport) {
    let (e, f) = edges_and_faces(coarse);
    let (v, h) = (coarse.positions.len(), coarse.hexes.len());
    assert_eq!(fine.hexes.len(), 8 * h, "{name}");
    assert_eq!(
        fine.positions.len(),
        v + e + f + h,
        "{name}: V' = V + E + F + H"
    );
    assert_eq!(
        fine.boundary_quads.len(),
        4 * coarse.boundary_quads.len(),
        "{name}"
    );
    let expected: BTreeMap<u32, usize> = tag_counts(coarse)
        .into_iter()
        .map(|(t, n)| (t, 4 * n))
        .collect();
    assert_eq!(tag_counts(fine), expected, "{name}: tags × 4");
    assert_eq!(fine.caps, coarse.caps, "{name}");
    let after = check_topology(fine);
    assert!(after.is_valid(), "{name}: {after:?}");
    assert_eq!(shape(&after), shape(before), "{name}");
}

/// Asserts what padding `coarse` must give.
fn assert_padding(name: &str, coarse: &HexMesh, padded: &HexMesh, stats: &PadStats) {
    let walls = coarse.boundary_tags.iter().filter(|t| is_wall(**t)).count();
    assert_eq!(stats.padded_quads, walls, "{name}");
    assert_eq!(padded.hexes.len(), coarse.hexes.len() + walls, "{name}");
    assert_eq!(
        padded.boundary_tags.len(),
        padded.boundary_quads.len(),
        "{name}"
    );
    let before = check_topology(coarse);
    let after = check_topology(padded);
    assert!(after.is_valid(), "{name}: {after:?}");
    assert_eq!(shape(&after), shape(&before), "{name}");
    let two = faces_on(padded, is_wall)
        .iter()
        .filter(|&&n| n >= 2)
        .count();
    assert_eq!(two, 0, "{name}: hexes with ≥ 2 wall faces after padding");
    // Same wall count, caps grown by their rim ring, every cap still a flat closed disk.
    let (tb, ta) = (tag_counts(coarse), tag_counts(padded));
    assert_eq!(ta.get(&1), tb.get(&1), "{name}: wall quads");
    assert_eq!(ta.len(), tb.len(), "{name}: same tags");
    for cap in 0..coarse.caps.len() as u32 {
        assert_cap_disk(name, padded, cap);
    }
    assert_eq!(stats.unmoved_vertices, 0, "{name}: {stats:?}");
    // Every hex meets its bound on the self-made skeletons. The shared graphs' raw coarse
    // meshes have near-flat hexes at tight junctions (connection vertices on the creases)
    // where halving a move down to its floor may not suffice; padding reports those, and
    // the pipeline only pads untangled meshes.
    if name.ends_with(".json") {
        assert_eq!(stats.unresolved_hexes, 0, "{name}: {stats:?}");
    }
    // No new inverted hex, but exempt ones (on quads of hexes inverted already, or at folds)
    // and unresolved ones (reported).
    let (i0, i1) = (inverted(coarse), inverted(padded));
    assert!(
        i1 <= i0 + stats.exempt_new_hexes + stats.unresolved_hexes,
        "{name}: padding inverted hexes ({i0} → {i1}, {stats:?})"
    );
    if i0 == 0 {
        assert!(i1 <= stats.unresolved_hexes, "{name}: {stats:?}");
        assert_eq!(stats.exempt_new_hexes, 0, "{name}");
        assert_eq!(stats.folded_vertices, 0, "{name}");
    }
}

/// The quads tagged `Cap(cap)` form one flat disk (connected, χ = 1) with vertices in a plane.
fn assert_cap_disk(name: &str, m: &HexMesh, cap: u32) {
    let quads: Vec<[u32; 4]> = m
        .boundary_quads
        .iter()
        .zip(&m.boundary_tags)
        .filter(|(_, t)| **t == BoundaryTag::Cap(cap))
        .map(|(q, _)| *q)
        .collect();
    assert!(!quads.is_empty(), "{name}: cap {cap} lost");
    let mut verts: Vec<u32> = quads.iter().flatten().copied().collect();
    verts.sort_unstable();
    verts.dedup();
    let mut edges: Vec<(u32, u32)> = quads
        .iter()
        .flat_map(|q| (0..4).map(move |k| (q[k].min(q[(k + 1) % 4]), q[k].max(q[(k + 1) % 4]))))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    let chi = verts.len() as i64 - edges.len() as i64 + quads.len() as i64;
    assert_eq!(chi, 1, "{name}: cap {cap} is not a disk");
    // Connected: union-find over the cap's edges.
    let index = |v: u32| verts.binary_search(&v).unwrap_or(0);
    let mut parent: Vec<usize> = (0..verts.len()).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for &(a, b) in &edges {
        let (ra, rb) = (find(&mut parent, index(a)), find(&mut parent, index(b)));
        parent[ra] = rb;
    }
    let roots: HashSet<usize> = (0..verts.len()).map(|i| find(&mut parent, i)).collect();
    assert_eq!(roots.len(), 1, "{name}: cap {cap} is not connected");
    // Flat: every vertex within 1e-9 × cap size of the plane of the area-weighted normal.
    let p = |v: u32| m.positions[v as usize];
    let c = verts.iter().map(|&v| p(v)).sum::<DVec3>() / verts.len() as f64;
    let n = quads
        .iter()
        .map(|q| (p(q[2]) - p(q[0])).cross(p(q[3]) - p(q[1])))
        .sum::<DVec3>()
        .normalize();
    let size = verts
        .iter()
        .map(|&v| (p(v) - c).length())
        .fold(0.0, f64::max);
    let off = verts
        .iter()
        .map(|&v| (p(v) - c).dot(n).abs())
        .fold(0.0, f64::max);
    assert!(
        off <= 1e-9 * size,
        "{name}: cap {cap} not flat ({off} vs size {size})"
    );
}

// ---------------------------------------------------------------------------------------------
// hand-made blocks

#[test]
fn refine_blocks_subdivide_exactly() {
    for (n, twist) in [(2, 0.0), (2, 0.8), (3, 0.4)] {
        let name = format!("block {n} twist {twist}");
        let coarse = block(n, twist);
        let before = check_topology(&coarse);
        assert!(before.is_valid());
        let fine = subdivide(&coarse, 1);
        assert_subdivision(&name, &coarse, &fine, &before);
        assert!(scaled_jacobians(&fine).iter().all(|&s| s > 0.0), "{name}");
        let two = subdivide(&coarse, 2);
        assert_eq!(two, subdivide(&fine, 1), "{name}: levels compose");
        assert_eq!(two.hexes.len(), 64 * coarse.hexes.len());
        if twist == 0.0 {
            assert!((enclosed_volume(&fine) - 1.0).abs() < 1e-12, "{name}");
            assert!((enclosed_volume(&two) - 1.0).abs() < 1e-12, "{name}");
        }
    }
    assert_eq!(subdivide(&block(2, 0.5), 0), block(2, 0.5));
}

#[test]
fn refine_blocks_pad() {
    for twist in [0.0, 0.8] {
        let name = format!("block twist {twist}");
        let coarse = block(2, twist);
        let before = faces_on(&coarse, is_wall)
            .iter()
            .filter(|&&n| n >= 2)
            .count();
        assert_eq!(
            before, 8,
            "every hex of a 2×2×2 block has 2 or 3 wall faces"
        );
        let (padded, stats) = pad(&coarse, &PadOptions::DEFAULT);
        assert_padding(&name, &coarse, &padded, &stats);
        assert_eq!(stats.limited_vertices, 0, "{name}: {stats:?}");
        assert!(scaled_jacobians(&padded).iter().all(|&s| s > 0.0));
        // The outer surface does not move: the enclosed volume is kept.
        let (v0, v1) = (enclosed_volume(&coarse), enclosed_volume(&padded));
        assert!((v0 - v1).abs() < 1e-12 * v0.abs(), "{name}: {v0} → {v1}");
    }
}

// ---------------------------------------------------------------------------------------------
// coarse pipeline meshes

#[test]
fn refine_subdivides_coarse_meshes() {
    for (name, coarse) in coarse_meshes(true) {
        let before = check_topology(&coarse);
        assert!(before.is_valid(), "{name}: coarse {before:?}");
        let fine = subdivide(&coarse, 1);
        assert_subdivision(&name, &coarse, &fine, &before);
        // Children of a hex whose 8 corners are positive are not inverted — on the self-made
        // skeletons. It is no theorem (a trilinear map positive at its corners can fold
        // inside, and test10.cgr's raw coarse mesh has such hexes), which is why the
        // pipeline's coarse untangle judges hexes by their children.
        let self_made = name.ends_with(".json");
        let sj = scaled_jacobians(&fine);
        let mut bad_children = 0;
        for h in 0..coarse.hexes.len() {
            if corners_positive(&coarse.hex_points(h)) {
                bad_children += sj[8 * h..8 * h + 8].iter().filter(|&&s| s <= 0.0).count();
            }
        }
        let (i0, i1) = (inverted(&coarse), inverted(&fine));
        eprintln!(
            "{name}: {} → {} hexes, inverted {i0} → {i1}, children of positive parents inverted {bad_children}",
            coarse.hexes.len(),
            fine.hexes.len()
        );
        if self_made {
            assert_eq!(bad_children, 0, "{name}");
        }
        if ["straight_tube.json", "y.json", "t.json"].contains(&name.as_str()) {
            assert_eq!((i0, i1), (0, 0), "{name}");
        }
    }
}

#[test]
fn refine_subdivides_twice_and_deterministically() {
    let meshes = coarse_meshes(false);
    for (name, coarse) in meshes
        .iter()
        .filter(|(n, _)| ["y.json", "ring_arms.json"].contains(&n.as_str()))
    {
        let before = check_topology(coarse);
        let fine = subdivide(coarse, 2);
        assert_eq!(fine.hexes.len(), 64 * coarse.hexes.len(), "{name}");
        assert_eq!(
            fine.boundary_quads.len(),
            16 * coarse.boundary_quads.len(),
            "{name}"
        );
        let after = check_topology(&fine);
        assert!(after.is_valid(), "{name}: {after:?}");
        assert_eq!(shape(&after), shape(&before), "{name}");
        let single = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .map(|pool| pool.install(|| subdivide(coarse, 2)));
        if let Ok(single) = single {
            assert_eq!(single, fine, "{name}: thread count changed the result");
        }
    }
}

#[test]
fn refine_pads_coarse_meshes() {
    for (name, coarse) in coarse_meshes(true) {
        let before = faces_on(&coarse, is_wall)
            .iter()
            .filter(|&&n| n >= 2)
            .count();
        let (padded, stats) = pad(&coarse, &PadOptions::DEFAULT);
        eprintln!(
            "{name}: {before} hexes with ≥ 2 wall faces; {stats:?}; min SJ {:.3} → {:.3}",
            min_sj(&coarse),
            min_sj(&padded)
        );
        assert!(
            before > 0,
            "{name}: coarse sections of 4 hexes have 2 wall faces each"
        );
        assert_padding(&name, &coarse, &padded, &stats);
    }
}

fn min_sj(m: &HexMesh) -> f64 {
    scaled_jacobians(m)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn refine_pads_subdivided_meshes_and_caps() {
    for (name, coarse) in coarse_meshes(false) {
        let fine = subdivide(&coarse, 1);
        let (padded, stats) = pad(&fine, &PadOptions::DEFAULT);
        assert_padding(&name, &fine, &padded, &stats);
        // With padded caps, no hex keeps two boundary faces at all, and caps stay tagged.
        let opts = PadOptions {
            pad_caps: true,
            ..PadOptions::DEFAULT
        };
        let (all, stats) = pad(&coarse, &opts);
        assert_eq!(stats.padded_quads, coarse.boundary_quads.len(), "{name}");
        assert_eq!(stats.side_quads, 0, "{name}");
        let t = check_topology(&all);
        assert!(t.is_valid(), "{name}: {t:?}");
        assert_eq!(shape(&t), shape(&check_topology(&coarse)), "{name}");
        assert!(faces_on(&all, |_| true).iter().all(|&n| n <= 1), "{name}");
        assert_eq!(tag_counts(&all), tag_counts(&coarse), "{name}");
        for cap in 0..all.caps.len() as u32 {
            assert_cap_disk(&name, &all, cap);
        }
        assert!(
            inverted(&all) <= inverted(&coarse) + stats.exempt_new_hexes,
            "{name}"
        );
    }
}

#[test]
fn refine_padding_moves_respect_the_bounds() {
    for (name, coarse) in coarse_meshes(true) {
        let (padded, stats) = pad(&coarse, &PadOptions::DEFAULT);
        // Every hex that misses its bound is reported: as low when it was and is valid, as
        // unresolved otherwise.
        let (mut missed, mut missed_valid) = (0, 0);
        let (old, new) = (scaled_jacobians(&coarse), scaled_jacobians(&padded));
        let nh = coarse.hexes.len();
        for h in 0..nh {
            let least = if old[h] >= 0.1 {
                0.1
            } else if old[h] > 0.0 {
                0.5 * old[h]
            } else {
                old[h] - 0.1
            };
            if new[h] < least.min(old[h]) {
                if old[h] > 0.0 && new[h] > 0.0 {
                    missed_valid += 1;
                } else {
                    missed += 1;
                }
                eprintln!("{name}: hex {h} went {} → {}", old[h], new[h]);
            }
        }
        let bad_new = new[nh..].iter().filter(|&&s| s <= 0.0).count();
        let missed_new = bad_new.saturating_sub(stats.exempt_new_hexes);
        assert!(
            missed + missed_new <= stats.unresolved_hexes,
            "{name}: {missed} old and {missed_new} new hexes miss their bound, {stats:?}"
        );
        assert!(
            missed_valid <= stats.low_hexes + stats.unresolved_hexes,
            "{name}: {missed_valid} valid old hexes below their bound, {stats:?}"
        );
        // The self-made skeletons' coarse meshes keep every bound, but the broom's: its 33°
        // crotch, which only a retry splits, is as tight as the thin trees' (5 hexes of
        // 0.13–0.19 left low, and reported so above).
        if name.ends_with(".json") && name != "broom.json" {
            assert_eq!(missed + missed_new + missed_valid, 0, "{name}");
        }
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        eprintln!(
            "{name}: min SJ {:.3} → old hexes {:.3}, new hexes {:.3}",
            min(&old),
            min(&new[..nh]),
            min(&new[nh..])
        );
    }
}

/// Padding before the subdivision (`padding.before_subdivision`) lays the layer on the coarse
/// mesh, and the subdivision splits it in two: each coarse wall quad gives 8 hexes instead of
/// the 4 the subdivided wall's padding gives it, no hex keeps two wall faces, and a smaller
/// share of each section's hexes touches its four valence-3 edges, which raises the mean.
#[test]
fn padding_before_subdivision_lays_two_layers_and_raises_the_mean() {
    let first = MeshOptions {
        padding: PadOptions {
            before_subdivision: Some(true),
            ..PadOptions::DEFAULT
        },
        ..MeshOptions::DEFAULT
    };
    for name in ["straight_tube", "y", "star7"] {
        let s = crate::util::self_made(name);
        let coarse = mesh_skeleton(&s, &MeshOptions::COARSE, &Silent)
            .unwrap()
            .mesh;
        let hexes = coarse.hexes.len();
        let walls = faces_on(&coarse, is_wall).iter().sum::<usize>();
        let after = mesh_skeleton(&s, &MeshOptions::DEFAULT, &Silent).unwrap();
        let before = mesh_skeleton(&s, &first, &Silent).unwrap();
        assert_eq!(after.report.hex_count, 8 * hexes + 4 * walls, "{name}");
        assert_eq!(before.report.hex_count, 8 * (hexes + walls), "{name}");
        assert_eq!(
            before.report.padding.as_ref().map(|p| p.padded_quads),
            Some(walls)
        );
        // The padding is a stage of the coarse mesh, before the subdivision.
        let stages: Vec<&str> = (before.report.stage_quality.iter())
            .map(|s| s.stage.as_str())
            .collect();
        assert_eq!(
            stages,
            ["chunks", "untangle", "pad", "subdivide", "fit", "optimize"],
            "{name}"
        );
        let t = check_topology(&before.mesh);
        assert!(t.is_valid(), "{name}: {t:?}");
        assert_eq!(shape(&t), shape(&check_topology(&after.mesh)), "{name}");
        assert!(
            faces_on(&before.mesh, is_wall).iter().all(|&n| n <= 1),
            "{name}"
        );
        let (q, q_after) = (&before.report.quality, &after.report.quality);
        eprintln!("{name}: padded first {q:?}, after the subdivision {q_after:?}");
        assert_eq!(q.inverted_count, 0, "{name}");
        assert!(q.min >= 0.5 && q.mean > q_after.mean, "{name}");
    }
}

/// The hexes and wall quads of `s`'s coarse mesh, which the refined meshes' counts follow.
fn coarse_hexes_and_wall_quads(s: &tubehex::skeleton::Skeleton) -> (usize, usize) {
    let coarse = mesh_skeleton(s, &MeshOptions::COARSE, &Silent)
        .unwrap()
        .mesh;
    (
        coarse.hexes.len(),
        faces_on(&coarse, is_wall).iter().sum::<usize>(),
    )
}

/// With two subdivision levels, the layer is laid before the last one: still two layers (a
/// coarse wall quad gives 4 wall quads, each 8 hexes), not the four that padding the coarse
/// mesh would make.
#[test]
fn padding_before_subdivision_is_laid_before_the_last_level() {
    let s = crate::util::self_made("straight_tube");
    let (hexes, walls) = coarse_hexes_and_wall_quads(&s);
    let opts = MeshOptions {
        subdivision_levels: 2,
        padding: PadOptions {
            before_subdivision: Some(true),
            ..PadOptions::DEFAULT
        },
        ..MeshOptions::DEFAULT
    };
    let out = mesh_skeleton(&s, &opts, &Silent).unwrap();
    assert_eq!(out.report.hex_count, 8 * (8 * hexes + 4 * walls));
    let stages: Vec<&str> = (out.report.stage_quality.iter())
        .map(|s| s.stage.as_str())
        .collect();
    assert_eq!(
        stages,
        [
            "chunks",
            "untangle",
            "subdivide",
            "pad",
            "subdivide",
            "fit",
            "optimize"
        ]
    );
    assert!(faces_on(&out.mesh, is_wall).iter().all(|&n| n <= 1));
    let q = &out.report.quality;
    assert!(q.inverted_count == 0 && q.min >= 0.5, "{q:?}");
}

/// A subdivision that splits edges in three (`subdivision_factor` 3): 27 hexes for each
/// coarse one, and the layer laid before it split into three layers of 9 per coarse wall
/// quad. On the straight tube its means rise above those of the 1 → 8 split, with the padding
/// laid after it (0.942 → 0.964 measured) and before it (0.952 → 0.974), as more of the
/// hexes lie in the regular inside of the sections.
#[test]
fn trisection_makes_27_hexes_of_each_and_raises_the_mean() {
    let s = crate::util::self_made("straight_tube");
    let (hexes, walls) = coarse_hexes_and_wall_quads(&s);
    for pad_first in [false, true] {
        let with = |factor: u32| {
            let opts = MeshOptions {
                subdivision_factor: factor,
                padding: PadOptions {
                    before_subdivision: Some(pad_first),
                    ..PadOptions::DEFAULT
                },
                ..MeshOptions::DEFAULT
            };
            mesh_skeleton(&s, &opts, &Silent).unwrap()
        };
        let (halved, trisected) = (with(2), with(3));
        let expected = if pad_first {
            27 * (hexes + walls)
        } else {
            27 * hexes + 9 * walls
        };
        assert_eq!(
            trisected.report.hex_count, expected,
            "padded first: {pad_first}"
        );
        assert!(check_topology(&trisected.mesh).is_valid());
        assert!(faces_on(&trisected.mesh, is_wall).iter().all(|&n| n <= 1));
        let (q2, q3) = (&halved.report.quality, &trisected.report.quality);
        eprintln!("padded first {pad_first}: split in two {q2:?}, in three {q3:?}");
        assert!(q3.inverted_count == 0 && q3.min >= 0.8, "{q3:?}");
        assert!(q3.mean > q2.mean + 0.015, "{q2:?} {q3:?}");
    }
}
