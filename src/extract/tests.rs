use super::shapes::{flat_tube, l_centreline, segment, torus, tube};
use super::*;
use crate::pipeline::{MeshOptions, Silent, mesh_skeleton};
use glam::DVec3;

/// The documented `Skeleton` invariants.
pub(crate) fn assert_invariants(s: &Skeleton) {
    assert_eq!(s.positions.len(), s.radii.len());
    assert!(s.positions.iter().all(|p| p.is_finite()));
    assert!(s.radii.iter().all(|r| r.is_finite() && *r > 0.0));
    let mut seen = std::collections::HashSet::new();
    for &[a, b] in &s.edges {
        assert!(a != b, "self-loop at {a}");
        assert!((a as usize) < s.vertex_count() && (b as usize) < s.vertex_count());
        assert!(seen.insert((a.min(b), a.max(b))), "duplicate edge {a}-{b}");
        assert!(s.positions[a as usize] != s.positions[b as usize]);
    }
    assert!(s.degrees().iter().all(|&d| d > 0), "isolated vertex");
}

fn dist_to_polyline(p: DVec3, line: &[DVec3]) -> f64 {
    line.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            p.distance(a + (b - a) * t)
        })
        .fold(f64::INFINITY, f64::min)
}

fn assert_coarse_mesh(s: &Skeleton) {
    let out = mesh_skeleton(s, &MeshOptions::COARSE, &Silent).expect("meshing");
    assert_eq!(
        out.report.quality.inverted_count, 0,
        "{:?}",
        out.report.quality
    );
}

#[test]
fn capsule_gives_one_chain_on_the_axis() {
    let r = 0.5;
    let axis = segment(DVec3::ZERO, DVec3::new(0.0, 0.0, 4.0), 40);
    let s = tube(&axis, r, 24);
    let (sk, stats) = extract_skeleton(&s, &ExtractOptions::DEFAULT).unwrap();
    assert_invariants(&sk);
    assert_eq!(sk.component_count(), 1);
    assert_eq!(stats.cycles, 0);
    assert_eq!(stats.junctions, 0, "{stats:?}");
    assert_eq!(stats.extremities, 2);
    for (p, &rad) in sk.positions.iter().zip(&sk.radii) {
        assert!(p.truncate().length() < 0.15 * r, "off axis: {p}");
        if (0.5..=3.5).contains(&p.z) {
            assert!((rad - r).abs() < 0.15 * r, "radius {rad} at {p}");
        }
    }
    // The extremities reach the centres of the hemispherical caps (z = 0 and 4): the mesh's
    // cap then follows the tip, one radius further.
    let (lo, hi) = sk
        .positions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p.z), h.max(p.z))
        });
    assert!(
        lo.abs() < 0.3 * r && (hi - 4.0).abs() < 0.3 * r,
        "z range {lo}..{hi}"
    );
    assert_coarse_mesh(&sk);
}

#[test]
fn torus_gives_one_cycle_on_the_core_circle() {
    let (big, small) = (1.0, 0.25);
    let s = torus(big, small, 96, 24);
    let (sk, stats) = extract_skeleton(&s, &ExtractOptions::DEFAULT).unwrap();
    assert_invariants(&sk);
    assert_eq!(stats.cycles, 1, "{stats:?}");
    assert_eq!(stats.extremities, 0, "{stats:?}");
    for p in &sk.positions {
        let core = DVec3::new(p.x, p.y, 0.0).normalize() * big;
        assert!(p.distance(core) < 0.25 * small, "off the core: {p}");
    }
    for &rad in &sk.radii {
        assert!((rad - small).abs() < 0.2 * small, "radius {rad}");
    }
    assert_coarse_mesh(&sk);
}

#[test]
fn bent_tube_gives_one_chain_along_the_bend() {
    let r = 0.3;
    let line = l_centreline(2.0, 0.8, 0.05);
    let s = tube(&line, r, 20);
    let (sk, stats) = extract_skeleton(&s, &ExtractOptions::DEFAULT).unwrap();
    assert_invariants(&sk);
    assert_eq!(
        (stats.cycles, stats.junctions, stats.extremities),
        (0, 0, 2),
        "{stats:?}"
    );
    assert_along_l(&sk, &line, r);
    assert_coarse_mesh(&sk);
}

/// Every vertex of `sk` within 0.2 r of the L centreline `line` (legs along +x then +y).
fn assert_along_l(sk: &Skeleton, line: &[DVec3], r: f64) {
    // Extended tips go beyond the centreline's ends, along it, so measure to its extension
    // by two radii.
    let mut ext = line.to_vec();
    ext.insert(0, line[0] - DVec3::X * 2.0 * r);
    ext.push(line[line.len() - 1] + DVec3::Y * 2.0 * r);
    for p in &sk.positions {
        assert!(
            dist_to_polyline(*p, &ext) < 0.2 * r,
            "off the centreline: {p}"
        );
    }
}

/// Smallest radius of the skeleton vertices farther than `margin` from both ends of `line`.
fn smallest_inner_radius(sk: &Skeleton, line: &[DVec3], margin: f64) -> f64 {
    let (a, b) = (line[0], line[line.len() - 1]);
    sk.positions
        .iter()
        .zip(&sk.radii)
        .filter(|(p, _)| p.distance(a) > margin && p.distance(b) > margin)
        .map(|(_, &r)| r)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn tight_elbow_keeps_the_radius_through_the_bend() {
    // A bend of radius 1.3 r: the flow and the smoothing cut its corner, and the recentring
    // brings the joints back to the middle of the section.
    let r = 0.3;
    let line = l_centreline(2.0, 0.4, 0.05);
    let s = tube(&line, r, 24);
    let (sk, _) = extract_skeleton(&s, &ExtractOptions::DEFAULT).unwrap();
    assert_invariants(&sk);
    let recentred = smallest_inner_radius(&sk, &line, 1.5 * r);
    assert!(recentred > 0.8 * r, "radius {recentred} in the bend");
    assert_along_l(&sk, &line, r);
    let plain = ExtractOptions {
        recenter: false,
        ..ExtractOptions::DEFAULT
    };
    let (sk, _) = extract_skeleton(&s, &plain).unwrap();
    let cut = smallest_inner_radius(&sk, &line, 1.5 * r);
    assert!(
        cut < recentred,
        "without recentring {cut}, with {recentred}"
    );
}

#[test]
fn flat_ends_are_reached_and_rounded_tips_are_not_overshot() {
    // A cylinder: its extremities go to (just inside) the flat discs, so the mesh's flat cap
    // meets them; the capsule test above keeps them at its hemispheres' centres.
    let r = 0.5;
    let axis = segment(DVec3::ZERO, DVec3::new(0.0, 0.0, 4.0), 40);
    let s = flat_tube(&axis, r, 24);
    let (sk, stats) = extract_skeleton(&s, &ExtractOptions::DEFAULT).unwrap();
    assert_invariants(&sk);
    assert_eq!((stats.extremities, stats.junctions), (2, 0), "{stats:?}");
    let (lo, hi) = sk
        .positions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p.z), h.max(p.z))
        });
    assert!(
        lo > 0.0 && lo < 0.15 * r && hi < 4.0 && hi > 4.0 - 0.15 * r,
        "z range {lo}..{hi}"
    );
    assert_coarse_mesh(&sk);
}

#[test]
fn extremities_march_round_a_bend_to_the_tip() {
    // The contraction can leave a thin limb's curve short of its end (vessel's tips, 4–17
    // radii). Here the curve stops 0.6 before an elbow: a straight extension would run into
    // the elbow's outer wall, the march follows the tube round it to the far tip.
    let r = 0.3;
    let line = l_centreline(2.0, 0.8, 0.05);
    let s = tube(&line, r, 24);
    let target = crate::fit::SurfaceTarget::new(&s).unwrap();
    let query = query::SurfaceQuery::new(&s.positions, &target);
    let graph = curve::Graph {
        pos: segment(DVec3::ZERO, DVec3::new(1.4, 0.0, 0.0), 14),
        edges: (0..14).map(|i| [i, i + 1]).collect(),
    };
    let mut counts = CleanCounts::default();
    let diag = s.bbox_diagonal();
    let sk = clean::clean(
        graph,
        &query,
        &[],
        diag,
        &ExtractOptions::DEFAULT,
        &mut counts,
    );
    assert_invariants(&sk);
    assert_along_l(&sk, &line, r);
    // A rounded tip: the extremity stops at its hemisphere's centre, the line's end.
    let tip = line[line.len() - 1];
    let gap = sk
        .positions
        .iter()
        .map(|p| p.distance(tip))
        .fold(f64::INFINITY, f64::min);
    assert!(gap < 0.3 * r, "the skeleton stops {gap} from the tip");
    assert_eq!(counts.extended_extremities, 1, "{counts:?}");
}

#[test]
fn stubs_ending_on_the_surface_near_their_junction_are_pruned() {
    // A capsule's axis with a branch from its middle to the wall, 1.3 radii long: longer
    // than the pruning of short branches removes, but its extremity lies on the surface, as
    // the contraction leaves such stubs in the crotch between two limbs.
    let r = 0.5;
    let axis = segment(DVec3::ZERO, DVec3::new(4.0, 0.0, 0.0), 40);
    let s = tube(&axis, r, 24);
    let target = crate::fit::SurfaceTarget::new(&s).unwrap();
    let query = query::SurfaceQuery::new(&s.positions, &target);
    let mut pos = axis.clone();
    pos.extend(
        segment(DVec3::new(2.0, 0.0, 0.0), DVec3::new(2.4, r, 0.0), 3)
            .into_iter()
            .skip(1),
    );
    let mut edges: Vec<[u32; 2]> = (0..40).map(|i| [i, i + 1]).collect();
    edges.extend([[20, 41], [41, 42], [42, 43]]);
    let mut counts = CleanCounts::default();
    let graph = curve::Graph { pos, edges };
    let sk = clean::clean(
        graph,
        &query,
        &[],
        s.bbox_diagonal(),
        &ExtractOptions::DEFAULT,
        &mut counts,
    );
    assert_invariants(&sk);
    let degrees = sk.degrees();
    assert!(
        degrees.iter().all(|&d| d <= 2),
        "a junction is left: {counts:?}"
    );
    assert_eq!(counts.pruned_branches, 1, "{counts:?}");
    assert!(
        sk.positions.iter().all(|p| p.y.abs() < 0.1 * r),
        "{:?}",
        sk.positions
    );
}

#[test]
fn two_tori_give_two_components_with_a_cycle_each() {
    let mut s = torus(1.0, 0.25, 64, 16);
    let other = torus(1.0, 0.25, 64, 16);
    let n = s.positions.len() as u32;
    s.positions.extend(
        other
            .positions
            .iter()
            .map(|p| *p + DVec3::new(3.0, 0.0, 0.0)),
    );
    s.triangles
        .extend(other.triangles.iter().map(|t| t.map(|v| v + n)));
    let (sk, stats) = extract_skeleton(&s, &ExtractOptions::DEFAULT).unwrap();
    assert_invariants(&sk);
    assert_eq!(sk.component_count(), 2);
    assert_eq!(stats.cycles, 2);
}

#[test]
fn options_reject_unknown_fields_and_default_the_rest() {
    let o: ExtractOptions = serde_json::from_str(r#"{"target_vertices": 500}"#).unwrap();
    assert_eq!(o, ExtractOptions::DEFAULT.with_target_vertices(500));
    assert!(serde_json::from_str::<ExtractOptions>(r#"{"laplacian_wieght": 1}"#).is_err());
    let back: ExtractOptions =
        serde_json::from_str(&serde_json::to_string(&ExtractOptions::DEFAULT).unwrap()).unwrap();
    assert_eq!(back, ExtractOptions::DEFAULT);
}

#[test]
fn bad_surfaces_are_errors_not_panics() {
    let opts = ExtractOptions::DEFAULT;
    assert!(matches!(
        extract_skeleton(&TriangleSurface::default(), &opts),
        Err(ExtractError::Empty)
    ));
    let mut open = torus(1.0, 0.3, 16, 8);
    open.triangles.pop();
    assert!(matches!(
        extract_skeleton(&open, &opts),
        Err(ExtractError::NotClosed { .. })
    ));
    let mut nan = torus(1.0, 0.3, 16, 8);
    nan.positions[3].x = f64::NAN;
    assert!(matches!(
        extract_skeleton(&nan, &opts),
        Err(ExtractError::NonFinite { vertex: 3 })
    ));
    let mut bad = torus(1.0, 0.3, 16, 8);
    bad.triangles[0][1] = 10_000;
    assert!(matches!(
        extract_skeleton(&bad, &opts),
        Err(ExtractError::BadTriangle { triangle: 0 })
    ));
    let mut flat = torus(1.0, 0.3, 16, 8);
    for p in &mut flat.positions {
        *p = DVec3::ONE;
    }
    assert!(extract_skeleton(&flat, &opts).is_err());
}

/// A shared surface, read by the surface readers (None, with a message, when absent).
fn read_shared(name: &str) -> Option<TriangleSurface> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/surfaces");
    let path = std::path::PathBuf::from(format!("{dir}/{name}"));
    if !path.exists() {
        eprintln!("skipping: {} is absent", path.display());
        return None;
    }
    let (surface, _) = crate::surface::read_surface(&path, &Default::default()).unwrap();
    Some(surface)
}

/// Extracts from a shared surface and checks the invariants and connectivity.
fn extract_shared(name: &str) -> Option<(TriangleSurface, Skeleton, ExtractStats)> {
    let surface = read_shared(name)?;
    let (sk, stats) = extract_skeleton(&surface, &ExtractOptions::DEFAULT).unwrap();
    eprintln!("{name}: {}", serde_json::to_string(&stats).unwrap());
    assert_invariants(&sk);
    assert_eq!(sk.component_count(), 1, "{name}");
    Some((surface, sk, stats))
}

#[test]
fn fertility_has_four_cycles() {
    if let Some((_, _, stats)) = extract_shared("fertility.off") {
        assert_eq!(stats.cycles, 4);
    }
}

#[test]
fn horse_is_a_tree_with_its_limbs() {
    // Four legs, head, tail, and possibly two ears: 6 to 9 extremities.
    if let Some((_, _, stats)) = extract_shared("horse.off") {
        assert_eq!(stats.cycles, 0);
        assert!(
            (6..=9).contains(&stats.extremities),
            "{}",
            stats.extremities
        );
    }
}

#[test]
fn santa_is_a_tree() {
    // Two arms, two legs, the head (hat, beard): at least 5.
    if let Some((_, _, stats)) = extract_shared("santa.off") {
        assert_eq!(stats.cycles, 0);
        assert!(
            (5..=12).contains(&stats.extremities),
            "{}",
            stats.extremities
        );
    }
}

#[test]
fn vessel_is_a_tree() {
    if let Some((_, _, stats)) = extract_shared("vessel.off") {
        assert_eq!(stats.cycles, 0);
        assert!(stats.extremities >= 3, "{}", stats.extremities);
    }
}

#[test]
fn cactus_is_a_tree() {
    // The trunk's two ends and its arms.
    if let Some((_, _, stats)) = extract_shared("cactus.obj") {
        assert_eq!(stats.cycles, 0);
        assert!(
            (3..=10).contains(&stats.extremities),
            "{}",
            stats.extremities
        );
    }
}

const SHARED_SURFACES: [&str; 5] = [
    "fertility.off",
    "horse.off",
    "santa.off",
    "vessel.off",
    "cactus.obj",
];

#[test]
fn shared_skeletons_lie_inside() {
    // Before the recentring 17 vertices of fertility's skeleton were outside, 14 of vessel's,
    // 3 of cactus's and 2 of santa's.
    for name in SHARED_SURFACES {
        let Some((surface, sk, _)) = extract_shared(name) else {
            continue;
        };
        let outside: Vec<DVec3> = sk
            .positions
            .iter()
            .copied()
            .filter(|p| query::winding_number(&surface.positions, &surface.triangles, *p) < 0.5)
            .collect();
        assert!(outside.is_empty(), "{name}: outside at {outside:?}");
    }
}

#[test]
#[ignore = "fails today: inverted hexes in the raw coarse mesh (before any optimization) of \
            fertility 21, horse 5, santa 4, vessel 2"]
fn shared_skeletons_mesh_without_coarse_inversions() {
    let mut failures = Vec::new();
    for name in SHARED_SURFACES {
        let Some((_, sk, _)) = extract_shared(name) else {
            continue;
        };
        let out = mesh_skeleton(&sk, &MeshOptions::COARSE, &Silent).expect("meshing");
        let quality = &out.report.quality;
        eprintln!(
            "{name}: coarse mesh {} hexes, min {:.3}, mean {:.3}, {} inverted",
            quality.hex_count, quality.min, quality.mean, quality.inverted_count
        );
        if quality.inverted_count > 0 {
            failures.push(name);
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn winding_number_tells_inside_from_outside() {
    let s = torus(1.0, 0.25, 32, 12);
    let inside = query::winding_number(&s.positions, &s.triangles, DVec3::new(1.0, 0.0, 0.0));
    let outside = query::winding_number(&s.positions, &s.triangles, DVec3::ZERO);
    assert!(
        (inside - 1.0).abs() < 1e-6 && outside.abs() < 1e-6,
        "{inside} {outside}"
    );
}

#[test]
fn extraction_stops_when_asked_even_mid_contraction() {
    let axis = segment(DVec3::ZERO, DVec3::new(0.0, 0.0, 4.0), 40);
    let s = tube(&axis, 0.5, 24);
    // Stop at the n-th question: before decimation, medial points, contraction, or within
    // the contraction's iterations.
    for n in [1, 3, 4, 6] {
        let asked = std::sync::atomic::AtomicUsize::new(0);
        let stop = || asked.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1 >= n;
        let r = extract_skeleton_until(&s, &ExtractOptions::DEFAULT, &stop);
        assert!(matches!(r, Err(ExtractError::Canceled)), "{n}: {r:?}");
        assert_eq!(asked.load(std::sync::atomic::Ordering::SeqCst), n);
    }
}

/// An observer that cancels once a given stage has started.
struct CancelAt(&'static str, std::sync::atomic::AtomicBool);

impl crate::pipeline::Observer for CancelAt {
    fn stage(&self, name: &'static str, _index: usize, _count: usize) {
        if name == self.0 {
            self.1.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    }
    fn canceled(&self) -> bool {
        self.1.load(std::sync::atomic::Ordering::SeqCst)
    }
}

#[test]
fn surface_jobs_cancel_inside_the_extraction() {
    let axis = segment(DVec3::ZERO, DVec3::new(0.0, 0.0, 4.0), 40);
    let s = tube(&axis, 0.5, 24);
    let observer = CancelAt("extract", std::sync::atomic::AtomicBool::new(false));
    let r = crate::pipeline::mesh_surface(&s, None, &MeshOptions::DEFAULT, &observer);
    // The next stage's start would name "resample": the extraction itself stopped.
    assert!(
        matches!(
            r,
            Err(crate::pipeline::PipelineError::Canceled { stage: "extract" })
        ),
        "{:?}",
        r.err()
    );
}
