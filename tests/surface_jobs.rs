//! Surface jobs end to end on the shared surfaces (`../shared/data/surfaces`, skipped when
//! absent): skeleton extraction, meshing fitted to the surface, distances. What holds today is
//! asserted; the paper's Table 1 and the 1.5 % Hausdorff bound are asserted by an ignored test
//! that states the gap (see the README status).

use crate::util::{assert_valid_topology, shared_data};
use glam::DVec3;
use tubehex::fit::{SurfaceTarget, Target, boundary_trimesh};
use tubehex::pipeline::{
    FINER_LEVEL_REACH, MeshOptions, MeshOutput, PADDING_RETRY_REACH, POSE_RETRY_BELOW,
    SURFACE_DISTANCE_BOUND, Silent, mesh_surface,
};
use tubehex::skeleton::{ReadOptions, Warning, read_skeleton};
use tubehex::surface::{TriangleSurface, read_surface};

/// (file, genus, paper's min SJ, paper's mean SJ, paper's hex count)
const TABLE_1: [(&str, usize, f64, f64, usize); 4] = [
    ("horse.off", 0, 0.449, 0.912, 5568),
    ("fertility.off", 4, 0.543, 0.933, 6848),
    ("santa.off", 0, 0.514, 0.965, 21312),
    ("vessel.off", 0, 0.615, 0.930, 24592),
];

/// Issue 5's bound for the shared surfaces: Hausdorff distance ≤ 1.5 % of the diagonal, at
/// no more than twice the paper's hex count.
fn assert_near_the_surface_within_budget(name: &str, out: &MeshOutput, paper_hexes: usize) {
    let r = &out.report;
    let d = r.surface_distance.as_ref().unwrap();
    assert!(d.hausdorff_relative <= 0.015, "{name}: {d:?}");
    assert!(r.hex_count <= 2 * paper_hexes, "{name}: {}", r.hex_count);
}

fn mesh(name: &str) -> Option<MeshOutput> {
    let dir = shared_data("surfaces")?;
    let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
    Some(mesh_surface(&surface, None, &MeshOptions::DEFAULT, &Silent).unwrap())
}

#[test]
fn shared_surfaces_give_valid_inversion_free_meshes_near_the_surface() {
    for (name, genus) in [
        ("cactus.obj", 0),
        ("horse.off", 0),
        ("fertility.off", 4),
        ("santa.off", 0),
        ("vessel.off", 0),
    ] {
        let Some(out) = mesh(name) else { return };
        let r = &out.report;
        eprintln!(
            "{name}: {} hexes, min {:.3} mean {:.3}, {:?}",
            r.hex_count, r.quality.min, r.quality.mean, r.surface_distance
        );
        assert_eq!(r.quality.inverted_count, 0, "{name}");
        // Children that subdivision inverts (fertility's) are untangled in that stage, before
        // the fit, which moves the wall only.
        let subdivided = r.stage_quality.iter().find(|s| s.stage == "subdivide");
        assert_eq!(subdivided.map(|s| s.inverted_count), Some(0), "{name}");
        // One closed boundary whose genus is the surface's: the extracted skeleton has its
        // cycles (fertility: 4).
        assert_valid_topology(&out.mesh, genus, 1);
        assert_eq!(out.extracted.as_ref().map(|s| s.cycle_count()), Some(genus));
        // Only santa is made again one level finer: the others meet the distance bound at
        // one level, or are more than twice as far (fertility: 5.26 %).
        let finer = r.attempts.iter().any(|a| a.subdivision_levels == 2);
        assert_eq!(finer, name == "santa.off", "{name}: {:?}", r.attempts);
        // Only fertility's base slab has spurs towards a flat rim (measured: 5 pruned).
        let rims = r.extraction.as_ref().map_or(0, |e| e.cleaning.pruned_rims);
        assert_eq!(rims > 0, name == "fertility.off", "{name}: {rims}");
        // The extracted skeleton had the reader's repairs: a second one drops nothing.
        let extracted = out.extracted.as_ref().unwrap();
        let (_, again) = tubehex::skeleton::repair(extracted).unwrap();
        assert!(
            !again.iter().any(Warning::drops_a_branch),
            "{name}: {again:?}"
        );
        // No tube runs inside another (fertility had 531 such faces with a first version of
        // the extremities' march).
        assert_eq!(
            crate::util::boundary_faces_inside_other_hexes(&out.mesh),
            0,
            "{name}: boundary faces inside other hexes"
        );
        let d = r.surface_distance.as_ref().unwrap();
        // On average the boundary lies on the surface (measured 0.2–0.7 % of the diagonal).
        assert!(d.mean_relative < 0.01, "{name}: {d:?}");
        assert!(
            d.hausdorff >= d.mean && d.hausdorff_relative > 0.0,
            "{name}: {d:?}"
        );
        // The four within the bound (thirty-sixth session, the farthest quads slid nearer:
        // cactus 1.38, horse 1.21, santa 1.26, vessel 0.52 %), and where the farthest points
        // are: on the mesh boundary and on the surface, at those distances.
        if name != "fertility.off" {
            assert!(
                d.hausdorff_relative <= SURFACE_DISTANCE_BOUND,
                "{name}: {d:?}"
            );
        }
        let dir = shared_data("surfaces").unwrap();
        let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
        let target = SurfaceTarget::new(&surface).unwrap();
        let at = |p: Option<[f64; 3]>| target.distance(DVec3::from_array(p.unwrap()));
        let tiny = 1e-9 * d.bbox_diagonal;
        assert!(
            (at(d.mesh_to_surface_at) - d.mesh_to_surface).abs() < tiny,
            "{name}"
        );
        assert!(at(d.surface_to_mesh_at) < tiny, "{name}");
    }
}

/// The surface job on `surface` (the shared model `name`) with the default options as
/// `change` leaves them; checked free of inverted hexes.
fn mesh_changed(
    surface: &TriangleSurface,
    name: &str,
    change: impl FnOnce(&mut MeshOptions),
) -> MeshOutput {
    let mut opts = MeshOptions::DEFAULT;
    change(&mut opts);
    let out = mesh_surface(surface, None, &opts, &Silent).unwrap();
    assert_eq!(out.report.quality.inverted_count, 0, "{name}");
    out
}

/// Carrying the interior with the wall, and aiming the wall at the surface samples nearest to
/// it, brings the boundary nearer to the surface than projecting the wall vertex by vertex:
/// on average on santa and vessel, and at its farthest on santa, whose belly bulges two radii
/// from the skeleton (measured: mean 0.19 → 0.15 % and 0.13 → 0.10 % of the diagonal,
/// Hausdorff 4.3 → 2.6 %).
#[test]
fn the_carried_covering_fit_lies_nearer_to_the_surface() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    for name in ["santa.off", "vessel.off"] {
        let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
        let distance = |carry: Option<bool>| {
            let out = mesh_changed(&surface, name, |o| {
                o.optimization.carry_interior = carry;
                // Both at one level.
                o.finer_level_max_hexes = 0;
            });
            out.report.surface_distance.unwrap()
        };
        let (carried, alone) = (distance(None), distance(Some(false)));
        eprintln!("{name}: carried {carried:?}, vertex by vertex {alone:?}");
        assert!(carried.mean < alone.mean, "{name}");
        if name == "santa.off" {
            assert!(carried.hausdorff < alone.hausdorff, "{name}");
        }
    }
}

/// The optimizer's gap closing brings back the wall the fit left below the surface: on horse,
/// the crease between the front legs and the chest, on santa its bulges (measured with the
/// padding after the subdivision: the farthest wall point from the surface 4.62 → 1.60 % and
/// 2.78 → 2.10 % of the diagonal, twenty-sixth session; Hausdorff 4.36 → 2.84 % and 3.35 →
/// 2.52 % before the frames followed the sections).
/// With the padding laid first (the surface default), the distances were 2.74 → 2.76 % and
/// 2.11 → 2.63 %, but santa's minimum 0.501 → 0.525 (beating Table 1's 0.514), so it stays on.
/// Measured with the maxima refined (thirty-fifth session; the fixed samples had missed the
/// middles of the quads stretched over santa's bulges): the farthest wall point 4.85 → 1.68 %
/// on horse, 3.08 → 2.78 % on santa; Hausdorff 4.85 → 1.68 % and 3.29 → 2.84 %.
#[test]
fn closing_the_gaps_brings_the_wall_nearer_to_the_surface() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    for name in ["horse.off", "santa.off"] {
        let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
        let run = |close: Option<bool>| {
            mesh_changed(&surface, name, |o| {
                o.optimization.close_gaps = close;
                o.padding.before_subdivision = Some(false);
                // The same extraction for both, at one level.
                o.pose_retries = Some(0);
                o.finer_level_max_hexes = 0;
            })
        };
        let (closed, open) = (run(None), run(Some(false)));
        let distance = |out: &MeshOutput| out.report.surface_distance.unwrap();
        eprintln!(
            "{name}: gaps closed {:?}, left {:?}",
            distance(&closed),
            distance(&open)
        );
        let moves = |out: &MeshOutput| out.report.optimization.as_ref().map(|o| o.gap_moves);
        assert!(
            moves(&closed) > Some(0) && moves(&open) == Some(0),
            "{name}"
        );
        // Horse's crease is closed; on santa's bulges the wall comes nearer, but the quads
        // the closing stretches over them keep their middles off the surface.
        let nearer = if name == "horse.off" { 0.8 } else { 1.0 };
        assert!(
            distance(&closed).mesh_to_surface < nearer * distance(&open).mesh_to_surface,
            "{name}"
        );
        assert!(distance(&closed).hausdorff < distance(&open).hausdorff);
    }
}

/// With two subdivision levels, fitting the wall between them keeps the second level's new
/// wall vertices off the first level's chords across santa's bulges (measured: Hausdorff
/// 2.95 → 1.84 % of the diagonal, twenty-sixth session; 4.54 → 1.89 % before the frames
/// followed the sections), with the padding after the subdivision: laid first, it is laid,
/// fitted and optimized between the levels anyway. Asserted without the last mesh's
/// fidelity polish, which slides the wall off chords too, and with it (measured 1.98 →
/// 1.50 %, thirty-sixth session).
#[test]
fn fitting_between_levels_follows_the_bulges() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let name = "santa.off";
    let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
    let run = |between: Option<bool>, polish: Option<bool>| {
        mesh_changed(&surface, name, |o| {
            o.subdivision_levels = 2;
            o.fit_between_levels = between;
            o.padding.before_subdivision = Some(false);
            o.optimization.fit_farthest = polish;
            // The same extraction for both.
            o.pose_retries = Some(0);
        })
    };
    let distance = |out: &MeshOutput| out.report.surface_distance.unwrap();
    for (polish, nearer) in [(Some(false), 0.7), (None, 1.0)] {
        let (fitted, chords) = (run(None, polish), run(Some(false), polish));
        eprintln!(
            "{name}, fidelity polish {polish:?}: fitted between levels {:?}, not {:?}",
            distance(&fitted),
            distance(&chords)
        );
        assert_eq!(fitted.report.hex_count, chords.report.hex_count);
        assert!(distance(&fitted).hausdorff < nearer * distance(&chords).hausdorff);
    }
}

/// Surface jobs lay the padding before the subdivision unless their options say otherwise: the
/// subdivision splits the layer in two, so a smaller share of each section's hexes touches its
/// valence-3 edges. horse.off beats Table 1 on both numbers and santa.off on its minimum,
/// within the hex budget (twenty-sixth session, measured 0.627 / 0.9176 at 10 112 hexes and
/// 0.614 / 0.920 at 6 400).
#[test]
fn surface_jobs_pad_first_and_beat_table_1_on_horse() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    for name in ["horse.off", "santa.off"] {
        let (_, _, min, mean, paper_hexes) = TABLE_1.into_iter().find(|t| t.0 == name).unwrap();
        let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
        // Both at one level (santa.off's finer run has its own test).
        let first = mesh_changed(&surface, name, |o| o.finer_level_max_hexes = 0);
        let after = mesh_changed(&surface, name, |o| {
            o.padding.before_subdivision = Some(false);
            o.finer_level_max_hexes = 0;
        });
        let (q, q_after) = (&first.report.quality, &after.report.quality);
        eprintln!("{name}: padded first {q:?}, after the subdivision {q_after:?}");
        let attempts = &first.report.attempts;
        assert!(
            attempts.iter().all(|a| a.padded_before_subdivision),
            "{name}: {attempts:?}"
        );
        assert!(!after.report.attempts[0].padded_before_subdivision);
        assert!(q.min >= min && q.mean > q_after.mean, "{name}");
        assert!(first.report.hex_count <= 2 * paper_hexes, "{name}");
        if name == "horse.off" {
            assert!(q.mean >= mean, "{name}: {q:?}");
        }
    }
}

/// fertility.off is farther from its surface at one level (5.26 %) than one more level has
/// ever brought a mesh down from (a factor of at most 1.88): even with a budget above its
/// estimate (37 504 hexes), no finer run is made.
#[test]
fn a_surface_job_far_beyond_the_bound_makes_no_finer_run() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let name = "fertility.off";
    let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
    let out = mesh_changed(&surface, name, |o| o.finer_level_max_hexes = 100_000);
    let r = &out.report;
    assert!(
        r.attempts.iter().all(|a| a.subdivision_levels == 1),
        "{:?}",
        r.attempts
    );
    assert!(!r.timings_ms.iter().any(|t| t.stage == "level_retry"));
    let far = r.surface_distance.unwrap().hausdorff_relative;
    assert!(far > FINER_LEVEL_REACH * SURFACE_DISTANCE_BOUND, "{far}");
}

/// santa.off misses the distance bound at one level (its belly bulges two radii from the
/// skeleton, and the wall's chords cut across it): the job is made again one level finer,
/// as its estimate (35 456 hexes) is within the budget, and that mesh is kept, nearer to
/// the surface and above Table 1's minimum at less than twice the paper's hexes (measured
/// 2.81 → 1.53 %, 0.536 / 0.921 → 0.558 / 0.962, 6 688 → 33 920 hexes; with the farthest
/// quads slid nearer, thirty-sixth session, 2.39 → 1.26 % and 0.558 / 0.9614). A budget one
/// hex short of the estimate makes no finer run.
#[test]
fn santa_too_far_from_its_surface_is_made_one_level_finer() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let name = "santa.off";
    let (_, _, min, _, paper_hexes) = TABLE_1.into_iter().find(|t| t.0 == name).unwrap();
    let (surface, _) = read_surface(&dir.join(name), &Default::default()).unwrap();
    let out = mesh_changed(&surface, name, |_| {});
    let r = &out.report;
    let attempts = &r.attempts;
    eprintln!(
        "{name}: {:?} {:?} {attempts:?}",
        r.quality, r.surface_distance
    );
    let first = &attempts[0];
    assert_eq!(first.subdivision_levels, 1, "{attempts:?}");
    let far = first.hausdorff_relative.unwrap();
    assert!(far > SURFACE_DISTANCE_BOUND, "{attempts:?}");
    let chosen: Vec<_> = attempts.iter().filter(|a| a.chosen).collect();
    assert_eq!(chosen.len(), 1, "{attempts:?}");
    assert_eq!(chosen[0].subdivision_levels, 2, "{attempts:?}");
    assert_eq!(chosen[0].hex_count, r.hex_count);
    assert!(r.timings_ms.iter().any(|t| t.stage == "level_retry"));
    let d = r.surface_distance.unwrap();
    assert!(d.hausdorff_relative < far, "{d:?}");
    assert!(r.quality.min >= min, "{:?}", r.quality);
    assert!(r.hex_count <= 2 * paper_hexes, "{}", r.hex_count);
    // The finer run as given is the estimate's count.
    let as_given = attempts
        .iter()
        .find(|a| a.subdivision_levels == 2 && a.canonical_turn.is_none())
        .unwrap();
    let short = mesh_changed(&surface, name, |o| {
        o.finer_level_max_hexes = as_given.hex_count - 1
    });
    let levels: Vec<u32> = short
        .report
        .attempts
        .iter()
        .map(|a| a.subdivision_levels)
        .collect();
    assert!(levels.iter().all(|&l| l == 1), "{levels:?}");
    assert!(
        !short
            .report
            .timings_ms
            .iter()
            .any(|t| t.stage == "level_retry")
    );
}

/// The distance from `p` to the boundary of `out`'s mesh, relative to its surface's diagonal.
fn from_boundary(out: &MeshOutput, p: DVec3) -> f64 {
    let boundary = SurfaceTarget::new(&boundary_trimesh(&out.mesh)).unwrap();
    boundary.distance(p) / out.report.surface_distance.unwrap().bbox_diagonal
}

/// horse.off's ears are thin, flat limbs that the contraction folds into the head: the left
/// one has no branch of its own, and the mesh stops short of its tip (measured 2.48 % of the
/// diagonal from its boundary). The extraction grows a branch into it, and the mesh reaches
/// it (0.32 %); the right ear's tip is reached either way (0.82 %, 0.96 % without).
#[test]
fn horse_ears_are_meshed_to_their_tips() {
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let (surface, _) = read_surface(&dir.join("horse.off"), &Default::default()).unwrap();
    // Vertices of horse.off at the tips of its left and right ear.
    let tips = [
        DVec3::new(-0.108082, 0.410004, -0.369871),
        DVec3::new(-0.049556, 0.415037, -0.463578),
    ];
    for tip in tips {
        assert!(surface.positions.iter().any(|p| p.distance(tip) < 1e-6));
    }
    let out = mesh_changed(&surface, "horse.off", |_| {});
    let cleaning = &out.report.extraction.as_ref().unwrap().cleaning;
    assert!(cleaning.grown_branches >= 1, "{cleaning:?}");
    let [left, right] = tips.map(|tip| from_boundary(&out, tip));
    assert!(left < 0.005 && right < 0.01, "{left} {right}");
    let without = mesh_changed(&surface, "horse.off", |o| {
        o.extraction.grow_protrusions = false
    });
    let cleaning = &without.report.extraction.as_ref().unwrap().cleaning;
    assert_eq!(cleaning.grown_branches, 0);
    let [left, right] = tips.map(|tip| from_boundary(&without, tip));
    assert!(left > 0.02 && right < 0.01, "{left} {right}");
}

/// A surface job whose mesh has a minimum below 0.5 is made again in the surface's canonical
/// pose, and the better run kept; asked for no retry, the first run is the result. horse.off
/// under a rigid motion with scaling: 0.219 as given, 0.627 in its canonical pose.
#[test]
fn a_low_minimum_is_made_again_in_the_canonical_pose() {
    use glam::DQuat;
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let (surface, _) = read_surface(&dir.join("horse.off"), &Default::default()).unwrap();
    let turn = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    let moved = TriangleSurface {
        positions: surface
            .positions
            .iter()
            .map(|p| turn * (*p * 3.7) + DVec3::new(10.0, -4.0, 2.5))
            .collect(),
        triangles: surface.triangles.clone(),
    };
    let out = mesh_changed(&moved, "horse.off moved", |_| {});
    let r = &out.report;
    let given = || r.attempts.iter().filter(|a| a.canonical_turn.is_none());
    let canonical = || r.attempts.iter().filter(|a| a.canonical_turn == Some(0));
    let given_best = given()
        .map(|a| a.min_scaled_jacobian)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(given_best < POSE_RETRY_BELOW, "{:?}", r.attempts);
    assert!(given().all(|a| !a.chosen), "{:?}", r.attempts);
    assert!(canonical().any(|a| a.chosen), "{:?}", r.attempts);
    assert_eq!(
        given().count() + canonical().count(),
        r.attempts.len(),
        "one retry by default: {:?}",
        r.attempts
    );
    assert!(
        r.quality.min >= 0.449 && r.quality.mean >= 0.912,
        "{:?}",
        r.quality
    );
    let stages = r
        .timings_ms
        .iter()
        .filter(|t| t.stage == "pose_retry")
        .count();
    assert_eq!(stages, 1);
    // The first run's padding retry waits for the pose retry, which is better: it is not made.
    let padding_retried =
        |r: &tubehex::pipeline::MeshReport| r.timings_ms.iter().any(|t| t.stage == "padding_retry");
    assert!(!padding_retried(r), "{:?}", r.timings_ms);
    assert!(r.attempts.iter().all(|a| a.padded_before_subdivision));
    let once = mesh_changed(&moved, "horse.off moved", |o| o.pose_retries = Some(0));
    let r = &once.report;
    assert!(given().any(|a| a.min_scaled_jacobian == r.quality.min));
    assert!(r.attempts.iter().all(|a| a.canonical_turn.is_none()));
    assert!(!r.timings_ms.iter().any(|t| t.stage == "pose_retry"));
    // Kept as given, the run gets its padding retry (its distance is within the retry's
    // reach).
    assert!(padding_retried(r), "{:?}", r.timings_ms);
}

#[test]
fn cactus_surface_beats_the_paper_minimum_near_its_surface() {
    // The cactus's elbows and flat base used to defeat the extraction (radii a tenth of the
    // arm's at the elbows, the base uncovered): 0.165 / 0.831 and Hausdorff 6.7 %.
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let (surface, _) = read_surface(&dir.join("cactus.obj"), &Default::default()).unwrap();
    let out = mesh_changed(&surface, "cactus.obj", |_| {});
    // The paper's Table 1 gives cactus 0.635 / 0.930 at 2 400 hexes (from its skeleton).
    assert!(out.report.quality.min >= 0.635, "{:?}", out.report.quality);
    // Measured 1.38 %, padded first (thirty-sixth session: 1.76 % before the farthest quads
    // were slid nearer, and the padding retry below kept the other padding's 1.32 %).
    assert_near_the_surface_within_budget("cactus.obj", &out, 2400);
    let attempts = &out.report.attempts;
    assert_eq!(attempts.len(), 1, "{attempts:?}");
    assert!(attempts[0].padded_before_subdivision && attempts[0].chosen);
    assert!(out.report.optimization.as_ref().unwrap().fidelity_moves > 0);
    // Without that polish, the padding laid first rounds the flat base's sharp rim across
    // the thicker layer, just over the bound: the job is made again with the padding after
    // the subdivision, which meets it, and that mesh is kept.
    let out = mesh_changed(&surface, "cactus.obj", |o| {
        o.optimization.fit_farthest = Some(false)
    });
    assert!(out.report.quality.min >= 0.635, "{:?}", out.report.quality);
    assert_near_the_surface_within_budget("cactus.obj", &out, 2400);
    let attempts = &out.report.attempts;
    assert_eq!(attempts.len(), 2, "{attempts:?}");
    let (first, second) = (&attempts[0], &attempts[1]);
    assert!(
        first.padded_before_subdivision && !first.chosen,
        "{attempts:?}"
    );
    let far = first.hausdorff_relative.unwrap();
    assert!(far > SURFACE_DISTANCE_BOUND && far <= PADDING_RETRY_REACH * SURFACE_DISTANCE_BOUND);
    assert!(
        !second.padded_before_subdivision && second.chosen,
        "{attempts:?}"
    );
    let d = out.report.surface_distance.unwrap();
    assert_eq!(second.hausdorff_relative, Some(d.hausdorff_relative));
    assert!(d.hausdorff_relative <= SURFACE_DISTANCE_BOUND);
    assert_eq!(second.hex_count, out.report.hex_count);
    let stages = || out.report.timings_ms.iter().map(|t| t.stage.as_str());
    assert_eq!(stages().filter(|&s| s == "padding_retry").count(), 1);
    // Asked for, the padding is laid first and kept, with no retry (nor, here, the finer
    // level a mesh over the bound gets otherwise).
    let asked = mesh_changed(&surface, "cactus.obj", |o| {
        o.padding.before_subdivision = Some(true);
        o.finer_level_max_hexes = 0;
        o.optimization.fit_farthest = Some(false);
    });
    let r = &asked.report;
    assert_eq!(r.attempts.len(), 1, "{:?}", r.attempts);
    assert!(r.attempts[0].padded_before_subdivision && r.attempts[0].hausdorff_relative.is_none());
    assert!(!r.timings_ms.iter().any(|t| t.stage == "padding_retry"));
    assert_eq!(r.hex_count, first.hex_count);
    assert_eq!(
        r.surface_distance.unwrap().hausdorff_relative,
        first.hausdorff_relative.unwrap()
    );
}

#[test]
fn vessel_surface_is_covered_to_its_thinnest_tips() {
    // The contraction leaves the curves of vessel's thinnest limbs 4–17 radii short of their
    // tips; the extremities now march along the tube to them (measured 2.67 % → 0.59 %; 1.54
    // and 1.12 % under two rigid motions).
    let Some(out) = mesh("vessel.off") else {
        return;
    };
    assert_near_the_surface_within_budget("vessel.off", &out, 24592);
    // Table 1: 0.615 / 0.930. The minimum beats it since the optimizer closes the fit's gaps
    // (measured 0.676 with the padding after the subdivision; 0.599 before), the mean since
    // the finish straightens the hexes up to 0.98 (measured 0.9322 in the three poses of the
    // README's runs; 0.92994 at 0.95). Padded first: 0.672 / 0.9434.
    let q = &out.report.quality;
    assert!(q.min >= 0.615 && q.mean >= 0.930, "{q:?}");
}

#[test]
#[ignore = "not met yet: Hausdorff 5.2 % of the diagonal on fertility, santa's mean and \
            fertility's min/mean SJ below the paper (README, Status)"]
fn shared_surfaces_beat_table_1() {
    for (name, _, min, mean, paper_hexes) in TABLE_1 {
        let Some(out) = mesh(name) else { return };
        assert_near_the_surface_within_budget(name, &out, paper_hexes);
        let r = &out.report;
        assert!(
            r.quality.min >= min && r.quality.mean >= mean,
            "{name}: {:?}",
            r.quality
        );
    }
}

#[test]
fn tree_filtered_skeleton_is_fitted_to_its_surface() {
    let (Some(graphs), Some(surfaces)) = (shared_data("graphs"), shared_data("surfaces")) else {
        return;
    };
    let (skeleton, _) =
        read_skeleton(&graphs.join("tree_filtered.cgr"), &ReadOptions::default()).unwrap();
    let (surface, _) =
        read_surface(&surfaces.join("tree_filtered.off"), &Default::default()).unwrap();
    let out = mesh_surface(&surface, Some(&skeleton), &MeshOptions::DEFAULT, &Silent).unwrap();
    let r = &out.report;
    eprintln!("tree_filtered: {:?} {:?}", r.quality, r.surface_distance);
    assert!(out.extracted.is_none() && r.extraction.is_none());
    assert_eq!(r.quality.inverted_count, 0);
    assert_valid_topology(&out.mesh, 0, 1);
    let d = r.surface_distance.as_ref().unwrap();
    assert!(d.mean_relative < 0.01, "{d:?}");
    // Issue 5's bound (measured 1.23 %).
    assert!(d.hausdorff_relative <= 0.015, "{d:?}");
}

/// With `canonical_pose`, a rigidly moved and scaled copy of a surface gets the moved mesh:
/// the same extraction, hexes and qualities, and the same distances, scaled (the report's
/// relative distances divide them by the axis-aligned bounding box's diagonal, which a
/// rotation changes).
#[test]
fn canonical_pose_meshes_a_moved_surface_as_the_moved_mesh() {
    use glam::{DQuat, DVec3};
    let Some(dir) = shared_data("surfaces") else {
        return;
    };
    let (surface, _) = read_surface(&dir.join("cactus.obj"), &Default::default()).unwrap();
    let motion = (
        DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
        1.7,
        DVec3::new(0.3, -2.0, 5.0),
    );
    let copy = TriangleSurface {
        positions: surface
            .positions
            .iter()
            .map(|p| motion.0 * (*p * motion.1) + motion.2)
            .collect(),
        triangles: surface.triangles.clone(),
    };
    let opts = MeshOptions {
        canonical_pose: true,
        ..MeshOptions::DEFAULT
    };
    let base = mesh_surface(&surface, None, &opts, &Silent).unwrap();
    // Its minimum asks for no pose retry: with none allowed, the same mesh.
    let once = MeshOptions {
        pose_retries: Some(0),
        ..opts.clone()
    };
    let other = mesh_surface(&copy, None, &once, &Silent).unwrap();
    crate::util::assert_moved_mesh("cactus.obj", &base, &other, motion);
    // Each run says it was made in the canonical pose, unturned.
    for out in [&base, &other] {
        let attempts = &out.report.attempts;
        assert!(
            attempts.iter().all(|a| a.canonical_turn == Some(0)),
            "{attempts:?}"
        );
    }
    let (a, b) = (base.extracted.unwrap(), other.extracted.unwrap());
    assert_eq!(a.edges, b.edges);
    for (p, q) in a.positions.iter().zip(&b.positions) {
        assert!((motion.0 * (*p * motion.1) + motion.2 - *q).length() < 1e-9);
    }
    let (da, db) = (
        base.report.surface_distance.unwrap(),
        other.report.surface_distance.unwrap(),
    );
    let scale = motion.1;
    assert!(
        (da.hausdorff * scale - db.hausdorff).abs() < 1e-9,
        "{da:?} {db:?}"
    );
    assert!((da.mean * scale - db.mean).abs() < 1e-9, "{da:?} {db:?}");
}

/// A closed tube of radius 1 along x from 0 to 8 with flat ends, and its straight skeleton.
fn closed_cylinder() -> (TriangleSurface, tubehex::skeleton::Skeleton) {
    let (positions, triangles) = crate::util::capsule_surface(8.0, 1.0, 24, 0.25, true);
    let surface = TriangleSurface {
        positions: positions.into_iter().map(DVec3::from).collect(),
        triangles,
    };
    let skeleton = tubehex::skeleton::Skeleton {
        positions: (0..=8)
            .map(|i| DVec3::new(f64::from(i), 0.0, 0.0))
            .collect(),
        radii: vec![1.0; 9],
        edges: (0..8).map(|i| [i, i + 1]).collect(),
    };
    (surface, skeleton)
}

/// A closed cylinder's rims are its creases (48 edges). The wall vertices the fit puts on them
/// are held there, so the optimizer no longer rounds the rims: the API's closed-cylinder job,
/// padded first, had a Hausdorff distance of 3.75 % of the diagonal before, 1.18 % with the
/// hold (and 1.44 % with the padding after the subdivision, 2.5 % before the hold).
#[test]
fn closed_cylinder_rims_are_held_on_their_creases() {
    let (surface, skeleton) = closed_cylinder();
    let target = SurfaceTarget::new(&surface).unwrap();
    let creases = target.creases().expect("the rims are creases");
    assert_eq!(creases.segment_count(), 48, "{creases:?}");
    assert!(creases.holds(DVec3::new(0.0, 1.0, 0.0)));
    assert!(creases.holds(DVec3::new(8.0, 0.0, -1.0)));
    assert!(!creases.holds(DVec3::new(0.0, 0.5, 0.0)));
    assert!(!creases.holds(DVec3::new(4.0, 1.0, 0.0)));
    let out = mesh_surface(&surface, Some(&skeleton), &MeshOptions::DEFAULT, &Silent).unwrap();
    let r = &out.report;
    let wall: std::collections::BTreeSet<u32> =
        out.mesh.boundary_quads.iter().flatten().copied().collect();
    let on_rims = (wall.iter())
        .filter(|&&v| creases.holds(out.mesh.positions[v as usize]))
        .count();
    let d = r.surface_distance.unwrap();
    eprintln!("{on_rims} wall vertices on the rims, {d:?}");
    assert_eq!(r.quality.inverted_count, 0);
    assert!(r.quality.min >= 0.5, "{:?}", r.quality);
    assert_valid_topology(&out.mesh, 0, 1);
    assert!(d.hausdorff_relative <= SURFACE_DISTANCE_BOUND, "{d:?}");
    // Measured 16, 8 on each rim.
    assert!(on_rims >= 16, "{on_rims}");
}
