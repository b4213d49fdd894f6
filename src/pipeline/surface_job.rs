//! Surface jobs: the skeleton extracted from a triangle surface (or given with it), the wall
//! fitted to the surface, the padding retried where laying it first cost the distance, a
//! poor run made again in the surface's canonical pose, and a mesh still too far from the
//! surface made again one subdivision level finer.

use super::check::MAX_SUBDIVISION_LEVELS;
use super::retry::{first_turn, keep_either, pose_retries, retry_in_turns};
use super::{
    CancelOnly, Clock, MeshOptions, MeshOutput, Observer, PipelineError, SURFACE_POSE_RETRIES,
    mesh_with_retries, pads_before_subdivision, pose,
};
use crate::extract::{ExtractError, ExtractOptions, ExtractStats, extract_skeleton_with_target};
use crate::fit::{SurfaceDistance, SurfaceTarget, boundary_distance_to};
use crate::hexmesh::HexMesh;
use crate::pose::Pose;
use crate::skeleton::Skeleton;
use crate::surface::TriangleSurface;
use std::sync::{Arc, Mutex};

/// The Hausdorff distance between a surface job's mesh boundary and its surface, relative to
/// the surface's bounding-box diagonal, that the padding retry aims at (issue 5's bound).
pub const SURFACE_DISTANCE_BOUND: f64 = 0.015;

/// A surface job padded before the subdivision by default is made again with the padding
/// after it when its distance is over [`SURFACE_DISTANCE_BOUND`] but within this many times
/// it. Beyond, the other padding has never met the bound: on the five shared surfaces and two
/// rigid motions of each, the padding laid first was at most 1.33 × farther (cactus.obj: 1.76
/// against 1.32 %), and where it missed the bound by more than this (horse.off 2.76 %,
/// santa.off 2.63 %, fertility.off 5.02 %) the other missed it too.
pub const PADDING_RETRY_REACH: f64 = 1.5;

/// A surface job over [`SURFACE_DISTANCE_BOUND`] is made again one subdivision level finer
/// only when its distance is within this many times the bound: one more level brought the
/// distance down by a factor of 1.35–1.88 (santa.off 2.81 → 1.53 %, its two rigid motions
/// 1.98 → 1.43 and 2.77 → 1.47 %, fertility.off's first 5.24 → 3.87 %), so a run farther
/// than this cannot be expected to meet the bound, and its finer run costs more than the
/// first (fertility.off's 11 s, its mesh not kept).
pub const FINER_LEVEL_REACH: f64 = 2.0;

impl MeshOptions {
    /// The options a surface job runs with: `self` with the surface's own defaults filled in
    /// (what the service's size checks must see too).
    pub fn for_surface_job(&self) -> MeshOptions {
        let mut opts = self.clone();
        // The mesh fills the surface: its ends follow the surface's rounded tips too, under a
        // padding layer of their own (a curved cap without one leaves its rim hexes two faces
        // on the boundary), and the finish holds the vertices on the surface's creases (the
        // angle-only measure would round a closed cylinder's sharp rims: 0.19 r → 0.29 r).
        opts.optimization.fit_caps = true;
        opts.padding.pad_caps = true;
        opts.optimization.hold_creases = true;
        // Unless told otherwise, the fit carries the interior with the wall and aims the wall
        // at the parts of the surface nearest to it, not only at its closest points: a round
        // tube in a section that is not round, or under a bulge, then covers it (16 surface
        // runs, the shared models and two rigid motions of each: the mean distance fell on 15
        // and stayed on one, by 17 % summed). The optimizer then closes the gaps the fit left
        // (15 runs: summed Hausdorff distance 45.1 → 37.1 % of the diagonals).
        opts.optimization.carry_interior.get_or_insert(true);
        opts.optimization.close_gaps.get_or_insert(true);
        // And after the finish, the wall round its farthest quads is slid nearer to the
        // surface (15 runs: summed Hausdorff 30.75 → 27.42 %; santa.off within the bound).
        opts.optimization.fit_farthest.get_or_insert(true);
        opts.retry_below.get_or_insert(0.0);
        opts.fit_between_levels.get_or_insert(true);
        // The padding laid before the subdivision (15 runs: summed minima 6.740 → 7.822,
        // means 13.446 → 13.640; horse.off and vessel.off beat Table 1 on both numbers). Where
        // it rounds a sharp rim over the bound, [`mesh_surface`] retries the other padding.
        opts.padding.before_subdivision.get_or_insert(true);
        opts
    }
}

/// Meshes the shape bounded by a validated surface: its skeleton is extracted (mean curvature
/// flow) unless one is given, and the wall is fitted to the surface, with the options
/// [`MeshOptions::for_surface_job`] makes. The report adds the extraction's statistics and the
/// distances between the mesh boundary and the surface. With [`MeshOptions::canonical_pose`],
/// the surface's pose is the canonical one. While the mesh asks for it, the job is made again
/// in canonical poses of the surface ([`MeshOptions::pose_retries`]; their time is the
/// `pose_retry` stage, their runs are in the report's attempts with their `canonical_turn`).
///
/// When the padding was laid before the subdivision by default (`padding.before_subdivision`
/// not set) and the mesh's Hausdorff distance to the surface is over [`SURFACE_DISTANCE_BOUND`]
/// of its diagonal, but within [`PADDING_RETRY_REACH`] times that, the job is made again with
/// the padding after the subdivision, and that mesh is kept if it meets the bound. The report's
/// attempts then list both runs with their distances, and the second run's time is its
/// `padding_retry` stage. A first run made as given that asks for a pose retry gets its
/// padding retry after the pose retries, and only if none of them is better.
///
/// A mesh still over the distance bound after all of that is made again, with all of that,
/// one subdivision level finer when that mesh is estimated within
/// [`MeshOptions::finer_level_max_hexes`]; the finer one is kept on the terms given there.
pub fn mesh_surface(
    surface: &TriangleSurface,
    skeleton: Option<&Skeleton>,
    opts: &MeshOptions,
    observer: &dyn Observer,
) -> Result<MeshOutput, PipelineError> {
    opts.check()?;
    let poses = PoseCache::default();
    let first = mesh_surface_at_level(surface, skeleton, &poses, opts, observer)?;
    retry_finer(first, surface, skeleton, &poses, opts, observer)
}

/// [`mesh_surface`] at the subdivision levels of `opts`: the first run and its pose and
/// padding retries.
fn mesh_surface_at_level(
    surface: &TriangleSurface,
    skeleton: Option<&Skeleton>,
    poses: &PoseCache,
    opts: &MeshOptions,
    observer: &dyn Observer,
) -> Result<MeshOutput, PipelineError> {
    let first_pose = pose::chosen(opts.canonical_pose, &surface.positions);
    // A first run made as given that a pose retry may replace gets its padding retry only
    // if it is kept (horse.off under three rigid motions: 0.48–0.75 s for a run the canonical
    // pose then beat).
    let retries = pose_retries(opts, SURFACE_POSE_RETRIES);
    let deferred = first_pose.is_none() && retries > 0;
    let mut best = match &first_pose {
        Some(pose) => mesh_surface_in(surface, skeleton, poses, opts, observer, pose)?,
        None => mesh_surface_as_posed(surface, skeleton, poses, opts, observer, !deferred)?,
    };
    let padding_later = |out: MeshOutput| {
        if deferred {
            retry_padding_of(out, surface, skeleton, poses, opts, observer)
        } else {
            Ok(out)
        }
    };
    if best.report.surface_distance.is_none() {
        best.report.surface_distance = Some(poses.distance_to(&best.mesh, surface, observer)?);
    }
    let first_turn = first_turn(&mut best, first_pose.as_ref(), opts);
    if retries == 0 || !wants_pose_retry(&best) {
        return padding_later(best);
    }
    let (best, retried) = retry_in_turns(
        best,
        first_pose,
        &surface.positions,
        first_turn,
        retries,
        observer,
        &wants_pose_retry,
        &|pose, quiet| mesh_surface_in(surface, skeleton, poses, opts, quiet, pose),
    )?;
    if !retried {
        return padding_later(best);
    }
    Ok(best)
}

/// `first`, or its run with one more subdivision level when `first` is farther from
/// `surface` than the distance bound and that run is estimated within
/// [`MeshOptions::finer_level_max_hexes`] (see there for which is kept).
fn retry_finer(
    first: MeshOutput,
    surface: &TriangleSurface,
    skeleton: Option<&Skeleton>,
    poses: &PoseCache,
    opts: &MeshOptions,
    observer: &dyn Observer,
) -> Result<MeshOutput, PipelineError> {
    let far = |out: &MeshOutput| {
        out.report
            .surface_distance
            .map_or(f64::INFINITY, |d| d.hausdorff_relative)
    };
    let distance = far(&first);
    if distance <= SURFACE_DISTANCE_BOUND
        || distance > FINER_LEVEL_REACH * SURFACE_DISTANCE_BOUND
        || !opts.optimize
        || opts.subdivision_levels >= MAX_SUBDIVISION_LEVELS
        || finer_hex_count_of(&first, opts) > opts.finer_level_max_hexes as f64
    {
        return Ok(first);
    }
    let mut clock = Clock::new(observer);
    clock.start("level_retry")?;
    let finer_opts = MeshOptions {
        subdivision_levels: opts.subdivision_levels + 1,
        finer_level_max_hexes: 0,
        ..opts.clone()
    };
    let quiet = CancelOnly(observer);
    let finer = mesh_surface_at_level(surface, skeleton, poses, &finer_opts, &quiet)?;
    clock.stop();
    let faults = |out: &MeshOutput| {
        let r = &out.report;
        (r.quality.inverted_count, r.self_overlap_faces)
    };
    let (f, g) = (faults(&finer), faults(&first));
    // Another pose's extraction may make more chunks than the first run's: the budget holds
    // for the mesh kept, not only for the estimate.
    let keep_finer = far(&finer) < distance
        && finer.report.hex_count <= opts.finer_level_max_hexes
        && f.0 <= g.0
        && f.1 <= g.1
        && finer.report.quality.min >= first.report.quality.min.min(POSE_RETRY_BELOW);
    Ok(keep_either(first, finer, keep_finer, clock.timings))
}

/// The hexes a run with `hexes` would have with one more subdivision level splitting each
/// edge in `factor` (k): each hex makes k³, but the padding, whose `padded_quads` (p) hexes
/// are laid on a wall of k² times as many quads. Padded before the last level, the p hexes
/// were split in k³ by that level: k³·n − k³·p·(k³ − k²) for n hexes; padded after the
/// subdivision, k³·n − p·(k³ − k²).
fn finer_hex_count(hexes: usize, padded_quads: usize, padded_first: bool, factor: u32) -> f64 {
    let k = f64::from(factor);
    let (k2, k3) = (k * k, k * k * k);
    let split = if padded_first { k3 } else { 1.0 };
    k3 * hexes as f64 - split * padded_quads as f64 * (k3 - k2)
}

/// [`finer_hex_count`] of `out`'s chosen run.
fn finer_hex_count_of(out: &MeshOutput, opts: &MeshOptions) -> f64 {
    let r = &out.report;
    let padded_first = r
        .attempts
        .iter()
        .find(|a| a.chosen)
        .is_some_and(|a| a.padded_before_subdivision);
    let padded_quads = r.padding.as_ref().map_or(0, |p| p.padded_quads);
    finer_hex_count(
        r.hex_count,
        padded_quads,
        padded_first,
        opts.subdivision_factor,
    )
}

/// The padding retry of `out`, a run of `surface` made as given without it (see
/// [`mesh_surface`]): on the skeleton it was meshed from, against the surface's kept target,
/// with the distances `out` was measured at.
fn retry_padding_of(
    out: MeshOutput,
    surface: &TriangleSurface,
    skeleton: Option<&Skeleton>,
    poses: &PoseCache,
    opts: &MeshOptions,
    observer: &dyn Observer,
) -> Result<MeshOutput, PipelineError> {
    let padding_chosen = opts.padding.before_subdivision.is_some();
    let opts = opts.for_surface_job();
    if padding_chosen || !pads_before_subdivision(&opts) {
        return Ok(out);
    }
    let Some(input) = skeleton.or(out.extracted.as_ref()).cloned() else {
        return Ok(out);
    };
    let posed = poses.target_of(surface, None, observer)?;
    let job = Job {
        input: &input,
        surface,
        target: &posed.target,
        observer,
    };
    // The extraction is the first run's, whichever run is kept.
    let (extracted, extraction) = (out.extracted.clone(), out.report.extraction.clone());
    let mut kept = job.retry_padding(out, &opts)?;
    kept.extracted = extracted;
    kept.report.extraction = extraction;
    Ok(kept)
}

/// The most [`MeshOptions::pose_retries`]: the rotations of the canonical pose that map its
/// axes onto each other, but the first.
pub const MAX_POSE_RETRIES: usize = 23;

/// A surface job's run below this minimum scaled Jacobian is made again in another canonical
/// pose (see [`MeshOptions::pose_retries`]): the floor issue 3 asks of skeleton jobs.
pub const POSE_RETRY_BELOW: f64 = 0.5;

/// Whether a surface job's run asks for another pose (see [`MeshOptions::pose_retries`]).
fn wants_pose_retry(out: &MeshOutput) -> bool {
    let r = &out.report;
    // A NaN minimum (a degenerate hex) asks too.
    let low = r.quality.min.is_nan() || r.quality.min < POSE_RETRY_BELOW;
    r.quality.inverted_count > 0 || r.self_overlap_faces > 0 || low
}

/// [`mesh_surface_as_posed`] in `pose`, the output moved back, with its distances to
/// `surface` measured there.
fn mesh_surface_in(
    surface: &TriangleSurface,
    skeleton: Option<&Skeleton>,
    poses: &PoseCache,
    opts: &MeshOptions,
    observer: &dyn Observer,
    pose: &Pose,
) -> Result<MeshOutput, PipelineError> {
    let posed_surface = pose::surface_to_canonical(pose, surface);
    let posed_skeleton = skeleton.map(|s| pose::skeleton_to_canonical(pose, s));
    let opts = pose::options_to_canonical(pose, opts);
    let out = mesh_surface_as_posed(
        &posed_surface,
        posed_skeleton.as_ref(),
        poses,
        &opts,
        observer,
        true,
    )?;
    let mut out = pose::output_from_canonical(pose, out);
    // The distances of the padding retry were measured in the canonical pose, relative to
    // its bounding box; the report's are the returned mesh's.
    out.report.surface_distance = Some(poses.distance_to(&out.mesh, surface, observer)?);
    Ok(out)
}

/// [`mesh_surface`] in the pose it is given, with its padding retry when `retry_padding`. The
/// distances are reported only when the padding retry measured them (in this pose, relative
/// to this pose's bounding box: the choice is the same for a moved copy meshed in its
/// canonical pose).
fn mesh_surface_as_posed(
    surface: &TriangleSurface,
    skeleton: Option<&Skeleton>,
    poses: &PoseCache,
    opts: &MeshOptions,
    observer: &dyn Observer,
    retry_padding: bool,
) -> Result<MeshOutput, PipelineError> {
    let mut clock = Clock::new(observer);
    // The target (BVH and pseudo-normals) serves the extraction and the fit; its building is
    // timed with the extraction when there is one.
    if skeleton.is_none() {
        clock.start("extract")?;
    }
    let posed = poses.target_of(
        surface,
        skeleton.is_none().then_some(&opts.extraction),
        observer,
    )?;
    let target = &posed.target;
    let (extracted, stats) = match &posed.extraction {
        Some(e) => (Some(e.skeleton.clone()), Some(e.stats.clone())),
        None => (None, None),
    };
    let input = match (skeleton, &extracted) {
        (Some(sk), _) | (None, Some(sk)) => sk,
        (None, None) => return Err(PipelineError::EmptySkeleton),
    };
    let padding_chosen = opts.padding.before_subdivision.is_some();
    let opts = opts.for_surface_job();
    let mut out = mesh_with_retries(input, Some(target), &opts, clock)?;
    if retry_padding && !padding_chosen && pads_before_subdivision(&opts) {
        let job = Job {
            input,
            surface,
            target,
            observer,
        };
        out = job.retry_padding(out, &opts)?;
    }
    out.report.extraction = stats;
    out.extracted = extracted;
    Ok(out)
}

/// The targets and extractions of the first [`POSES_KEPT`] poses a surface job has been
/// meshed in. Both are functions of the posed surface (and the extraction options) alone, so
/// a later run in a pose met before — the finer level's runs, the padding retry — starts from
/// them (santa.off's finer run made as given extracted again the skeleton of its first run),
/// and every run's distances are measured against the target of the surface as given.
#[derive(Default)]
struct PoseCache {
    kept: Mutex<Vec<Arc<PosedSurface>>>,
}

/// How many poses' targets [`PoseCache`] keeps: the first run's and its canonical pose's (the
/// default pose retry); every run's distances are measured against the surface as given, the
/// first run's pose unless the job asks for the canonical one first. A target (its BVH,
/// normals and the posed surface) takes several times the surface's own memory, and a job
/// with more pose retries would keep one per pose.
const POSES_KEPT: usize = 2;

/// One pose's surface, with its target and, unless a skeleton was given, its extraction.
struct PosedSurface {
    surface: TriangleSurface,
    target: SurfaceTarget,
    extraction: Option<Extraction>,
}

/// A skeleton extracted from a posed surface, what the extraction reported, and the options it
/// ran with.
struct Extraction {
    skeleton: Skeleton,
    stats: ExtractStats,
    options: ExtractOptions,
}

impl PoseCache {
    /// The target of `surface`, and its skeleton extracted with `extraction` when asked for:
    /// made before, or made now and kept.
    fn target_of(
        &self,
        surface: &TriangleSurface,
        extraction: Option<&ExtractOptions>,
        observer: &dyn Observer,
    ) -> Result<Arc<PosedSurface>, PipelineError> {
        let fits = |p: &PosedSurface| {
            let extracted_with = p.extraction.as_ref().map(|e| &e.options);
            p.surface == *surface && extraction.is_none_or(|o| extracted_with == Some(o))
        };
        let kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = kept.iter().find(|p| fits(p)) {
            tracing::debug!("pose met before: its target and extraction reused");
            return Ok(Arc::clone(p));
        }
        drop(kept);
        let target = SurfaceTarget::new(surface)?;
        let extraction = match extraction {
            None => None,
            Some(&options) => {
                let (skeleton, stats) =
                    extract_skeleton_with_target(surface, &target, &options, &|| {
                        observer.canceled()
                    })
                    .map_err(|e| match e {
                        ExtractError::Canceled => PipelineError::Canceled { stage: "extract" },
                        other => PipelineError::Extraction(other),
                    })?;
                Some(Extraction {
                    skeleton,
                    stats,
                    options,
                })
            }
        };
        let p = Arc::new(PosedSurface {
            surface: surface.clone(),
            target,
            extraction,
        });
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        if kept.len() < POSES_KEPT {
            kept.push(Arc::clone(&p));
        }
        Ok(p)
    }

    /// The distances between `mesh`'s wall and `surface`, measured against `surface`'s kept
    /// target (a job's runs are all measured against its surface as given: the first run's
    /// pose, by default).
    fn distance_to(
        &self,
        mesh: &HexMesh,
        surface: &TriangleSurface,
        observer: &dyn Observer,
    ) -> Result<SurfaceDistance, PipelineError> {
        let posed = self.target_of(surface, None, observer)?;
        Ok(boundary_distance_to(mesh, surface, &posed.target))
    }
}

/// What a second run of a surface job needs.
struct Job<'a> {
    input: &'a Skeleton,
    surface: &'a TriangleSurface,
    target: &'a SurfaceTarget,
    observer: &'a dyn Observer,
}

impl Job<'_> {
    /// `first`, a run padded before the subdivision by default, or the run padded after it
    /// when `first` misses the distance bound by little and that one meets it (see
    /// [`mesh_surface`]). The returned report has its distances.
    fn retry_padding(
        &self,
        mut first: MeshOutput,
        opts: &MeshOptions,
    ) -> Result<MeshOutput, PipelineError> {
        let bound = SURFACE_DISTANCE_BOUND;
        // A run made as given whose padding retry was deferred was measured already, against
        // this same surface; a run made in this pose was not.
        let distance = match first.report.surface_distance {
            Some(d) => d,
            None => boundary_distance_to(&first.mesh, self.surface, self.target),
        };
        let far = distance.hausdorff_relative;
        mark_chosen_distance(&mut first, far);
        first.report.surface_distance = Some(distance);
        if !(far > bound && far <= PADDING_RETRY_REACH * bound) {
            return Ok(first);
        }
        let mut clock = Clock::new(self.observer);
        clock.start("padding_retry")?;
        let mut o = opts.clone();
        o.padding.before_subdivision = Some(false);
        let quiet = CancelOnly(self.observer);
        let mut second = mesh_with_retries(self.input, Some(self.target), &o, Clock::new(&quiet))?;
        clock.stop();
        let distance = boundary_distance_to(&second.mesh, self.surface, self.target);
        mark_chosen_distance(&mut second, distance.hausdorff_relative);
        second.report.surface_distance = Some(distance);
        let keep_second = distance.hausdorff_relative <= bound;
        Ok(keep_either(first, second, keep_second, clock.timings))
    }
}

/// Records `hausdorff_relative` on the chosen attempt of `out`.
fn mark_chosen_distance(out: &mut MeshOutput, hausdorff_relative: f64) {
    if let Some(a) = out.report.attempts.iter_mut().find(|a| a.chosen) {
        a.hausdorff_relative = Some(hausdorff_relative);
    }
}

#[cfg(test)]
mod tests {
    use super::super::hex_count_estimate;
    use super::*;

    /// The estimate of the finer run's hexes is the count one more level makes, with the
    /// padding laid first or after, edges halved or split in three (y.json, not optimized).
    #[test]
    fn the_finer_hex_count_is_that_of_one_more_level() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/y.json");
        let (y, _) = crate::skeleton::read_skeleton(path.as_ref(), &Default::default()).unwrap();
        for padded_first in [true, false] {
            for factor in [2, 3] {
                let run = |levels: u32| {
                    let mut o = MeshOptions {
                        subdivision_levels: levels,
                        subdivision_factor: factor,
                        optimize: false,
                        ..MeshOptions::DEFAULT
                    };
                    o.padding.before_subdivision = Some(padded_first);
                    let out = crate::pipeline::mesh_skeleton(&y, &o, &super::super::Silent);
                    let out = out.unwrap();
                    let p = out.report.padding.as_ref().unwrap().padded_quads;
                    assert_eq!(
                        out.report.attempts[0].padded_before_subdivision,
                        padded_first
                    );
                    (out.report.hex_count, p)
                };
                let (hexes, padded) = run(1);
                let (finer, _) = run(2);
                let estimate = finer_hex_count(hexes, padded, padded_first, factor);
                assert_eq!(estimate, finer as f64, "{padded_first} {factor}");
            }
        }
        // santa.off's first run (6 688 hexes, 564 padded first) and its finer run as given.
        assert_eq!(finer_hex_count(6688, 564, true, 2), 35456.0);
    }

    /// A pose met before gets the target and extraction made then (the same objects); another
    /// surface, or other extraction options, get their own, and only the first
    /// [`POSES_KEPT`] are kept. The job's output is the same whether the finer level's run
    /// extracts again or not (checked on santa.off and its two rigid motions: the same bits).
    #[test]
    fn a_pose_met_before_reuses_its_target_and_extraction() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/capsule.off");
        let (capsule, _) =
            crate::surface::read_surface(path.as_ref(), &Default::default()).unwrap();
        let mut moved = capsule.clone();
        for p in &mut moved.positions {
            p.x += 0.5;
        }
        let poses = PoseCache::default();
        let silent = super::super::Silent;
        let options = ExtractOptions::default();
        let first = poses.target_of(&capsule, Some(&options), &silent).unwrap();
        let skeleton = &first.extraction.as_ref().unwrap().skeleton;
        assert!(skeleton.positions.len() >= 2);
        let again = poses.target_of(&capsule, Some(&options), &silent).unwrap();
        assert!(Arc::ptr_eq(&first, &again));
        // A target alone (the padding retry's) is the one made with the extraction.
        let target_only = poses.target_of(&capsule, None, &silent).unwrap();
        assert!(Arc::ptr_eq(&first, &target_only));
        let other = poses.target_of(&moved, Some(&options), &silent).unwrap();
        assert!(!Arc::ptr_eq(&first, &other));
        let moved_skeleton = &other.extraction.as_ref().unwrap().skeleton;
        assert_ne!(moved_skeleton.positions, skeleton.positions);
        let finer = ExtractOptions {
            smoothing_iterations: options.smoothing_iterations + 1,
            ..options
        };
        let refined = poses.target_of(&capsule, Some(&finer), &silent).unwrap();
        assert!(!Arc::ptr_eq(&first, &refined));
        assert_eq!(POSES_KEPT, 2);
        assert_eq!(poses.kept.lock().unwrap().len(), 2);
        let again = poses.target_of(&capsule, Some(&finer), &silent).unwrap();
        assert!(!Arc::ptr_eq(&refined, &again), "a third pose is not kept");
        let a = &refined.extraction.as_ref().unwrap().skeleton;
        let b = &again.extraction.as_ref().unwrap().skeleton;
        assert_eq!(a.positions, b.positions);
        assert!(Arc::ptr_eq(
            &other,
            &poses.target_of(&moved, None, &silent).unwrap()
        ));
    }

    #[test]
    fn distances_against_the_kept_target_are_those_of_a_new_one() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/capsule.off");
        let (capsule, _) =
            crate::surface::read_surface(path.as_ref(), &Default::default()).unwrap();
        let mesh = crate::hexmesh::two_cubes();
        let poses = PoseCache::default();
        let silent = super::super::Silent;
        let made = poses.target_of(&capsule, None, &silent).unwrap();
        let kept = poses.distance_to(&mesh, &capsule, &silent).unwrap();
        assert_eq!(kept, crate::fit::boundary_distance(&mesh, &capsule));
        assert!(kept.hausdorff.is_finite() && kept.hausdorff > 0.0);
        // Measured against the target already kept: no other one is made.
        assert_eq!(poses.kept.lock().unwrap().len(), 1);
        assert!(Arc::ptr_eq(
            &made,
            &poses.target_of(&capsule, None, &silent).unwrap()
        ));

        // A run measured already (made as given, its padding retry deferred) keeps its
        // distances through the padding retry instead of being measured again.
        let opts = MeshOptions::DEFAULT;
        let mut out = mesh_surface_as_posed(&capsule, None, &poses, &opts, &silent, false).unwrap();
        assert!(out.report.surface_distance.is_none());
        let measured = SurfaceDistance {
            hausdorff_relative: 0.0,
            ..kept
        };
        out.report.surface_distance = Some(measured);
        let job = Job {
            input: out.extracted.as_ref().unwrap(),
            surface: &capsule,
            target: &made.target,
            observer: &silent,
        };
        let kept_run = job
            .retry_padding(out.clone(), &opts.for_surface_job())
            .unwrap();
        assert_eq!(kept_run.report.surface_distance, Some(measured));
        // Unmeasured, the retry measures it.
        out.report.surface_distance = None;
        let measured_now = job
            .retry_padding(out.clone(), &opts.for_surface_job())
            .unwrap();
        assert_eq!(
            measured_now.report.surface_distance,
            Some(crate::fit::boundary_distance(&out.mesh, &capsule))
        );
    }

    #[test]
    fn surface_jobs_fill_in_their_defaults_and_keep_what_is_set() {
        let o = MeshOptions::DEFAULT.for_surface_job();
        assert_eq!(o.padding.before_subdivision, Some(true));
        assert!(o.padding.pad_caps && o.optimization.fit_caps && o.optimization.hold_creases);
        assert_eq!(o.optimization.carry_interior, Some(true));
        assert_eq!(o.optimization.close_gaps, Some(true));
        assert_eq!(o.optimization.fit_farthest, Some(true));
        assert_eq!(
            (o.retry_below, o.fit_between_levels),
            (Some(0.0), Some(true))
        );
        let mut set = MeshOptions::DEFAULT;
        set.padding.before_subdivision = Some(false);
        set.retry_below = Some(0.5);
        set.optimization.close_gaps = Some(false);
        set.optimization.fit_farthest = Some(false);
        let o = set.for_surface_job();
        assert_eq!(o.padding.before_subdivision, Some(false));
        assert_eq!(o.retry_below, Some(0.5));
        assert_eq!(o.optimization.close_gaps, Some(false));
        assert_eq!(o.optimization.fit_farthest, Some(false));
        // The size estimate counts the layer laid first (× 3 instead of × 2).
        let surface = hex_count_estimate(100.0, 0.0, &MeshOptions::DEFAULT.for_surface_job());
        let skeleton = hex_count_estimate(100.0, 0.0, &MeshOptions::DEFAULT);
        assert_eq!(surface, 1.5 * skeleton);
        assert_eq!(hex_count_estimate(100.0, 0.0, &o), skeleton);
        // Edges split in three count 27 hexes per level instead of 8.
        let trisected = MeshOptions {
            subdivision_factor: 3,
            ..MeshOptions::DEFAULT
        };
        let estimate = hex_count_estimate(100.0, 0.0, &trisected);
        assert!((estimate - 27.0 / 8.0 * skeleton).abs() < 1e-9 * skeleton);
    }
}
