//! The pipeline: the stages run in order on one skeleton, with timings and a report.
//!
//! `resample → connections (per vertex, in parallel) → frames → chunks → quality`.
//! Callers follow progress and request cancellation through an [`Observer`].

use crate::connection::{self, Connection, ConnectionKind, ConnectionOptions};
use crate::extract::{ExtractError, ExtractOptions, ExtractStats};
use crate::fit::{SurfaceDistance, SurfaceTarget, Target, TubeTarget};
use crate::frames::{compute_frames, section_axes};
use crate::hexmesh::{HexMesh, build_hex_mesh};
use crate::optimize::{
    CornerMeasure, FitStats, OptimizeOptions, OptimizeStats, children_scaled_jacobians,
    fit_boundary, optimize_until,
};
use crate::pose::Pose;
use crate::quality::{
    QualitySummary, max_edge_ratio, min_mean_inverted, min_scaled_jacobian, scaled_jacobians,
    summarize,
};
use crate::refine::{LocalRefineError, PadOptions, PadStats, pad, subdivide, trisect};
use crate::skeleton::{
    Incidence, JunctionSplit, ResampleOptions, Skeleton, SplitOptions, branches, resample,
    resampled_vertex_estimate, split_junctions_at,
};
use crate::surface::SurfaceError;
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

mod check;
mod local_refinement;
mod pose;
mod retry;
mod surface_job;
pub use check::{MAX_SUBDIVISION_LEVELS, OptionError};
use local_refinement::refine_branches;
pub use local_refinement::{LocalRefinementOptions, LocalRefinementReport, named_branches};
use retry::{mesh_with_retries, retry_in_canonical_poses};
pub use surface_job::{
    FINER_LEVEL_REACH, MAX_POSE_RETRIES, PADDING_RETRY_REACH, POSE_RETRY_BELOW,
    SURFACE_DISTANCE_BOUND, mesh_surface,
};

/// Options of the whole pipeline.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshOptions {
    /// Resample the skeleton first. Default value: true.
    pub resample: bool,
    /// Resampling parameters.
    pub resampling: ResampleOptions,
    /// Splitting of high-degree branching points into clusters (before resampling).
    pub junctions: SplitOptions,
    /// Connection-surface parameters.
    pub connection: ConnectionOptions,
    /// Global subdivisions after the coarse mesh. Default value: 1.
    pub subdivision_levels: u32,
    /// How many parts each subdivision level splits a hex edge into: 2 (1 → 8 hexes) or 3
    /// (1 → 27, a step of resolution between one level and two). Not with local refinement,
    /// whose transitions are laid out for halved edges. Default value: 2. Measured with the
    /// padding laid before the subdivision: on `santa_edited.skel`, 3 gave 0.718 / 0.966 at
    /// 17 496 hexes (Table 1: .514 / .965 at 21 312; 2 gave 0.722 / 0.941 at 5 184); on the
    /// straight tube of the tests 0.974 against 0.952.
    pub subdivision_factor: u32,
    /// Branches split 3 × 3 × 3 after the subdivision, joined to the rest by transitions.
    /// Default value: none.
    pub local_refinement: LocalRefinementOptions,
    /// Add a padding layer over the wall. Default value: true.
    pub pad: bool,
    /// Padding parameters.
    pub padding: PadOptions,
    /// Fit the wall to the tube of the skeleton and optimize the geometry. Default value:
    /// true.
    pub optimize: bool,
    /// Smooth-union blend of the target tube at junctions, relative to the radius. Default
    /// value: 0.15.
    pub tube_blend: f64,
    /// Optimizer parameters.
    pub optimization: OptimizeOptions,
    /// Skeleton-extraction parameters (surface jobs without a skeleton).
    pub extraction: ExtractOptions,
    /// When the optimized mesh keeps an inverted hex, or a minimum below
    /// [`MeshOptions::retry_below`], the run is repeated, at most this many times: first with
    /// degree-3 branching points split from 45° (when
    /// [`SplitOptions::tight_angle_deg_degree_3`] is below that but not 0, and the split
    /// changes anything; otherwise this retry is not made, nor counted), then with degree-4
    /// ones split from 50° (the same way, for [`SplitOptions::tight_angle_deg`]), then with
    /// each branching point split as the one of these runs that meshed it best did (the
    /// per-junction retry: the hexes within 8 radii of a branching point are its own; one
    /// whose minimum in the best of these runs is below the floor takes the options of the
    /// run with the highest minimum there, and so do the branching points within 16 radii of
    /// it that run did not mesh worse than the floor and the best run; then once more, from
    /// the best of all these runs; not made, nor counted, when the splits are those of a run
    /// made), then with
    /// other resampling densities (× 0.8, × 1.5, × 0.65, in that order), last with the best
    /// run's options and its padding laid before the subdivision
    /// ([`PadOptions::before_subdivision`]; not made, nor counted, when it already was or
    /// cannot be). The first mesh without those faults is kept, else the one with the fewest
    /// inverted hexes, then without self-overlap (a boundary quad inside another hex), then
    /// with the highest minimum. Default value: 8 (all of them).
    /// The per-junction retry (thirty-first session) lifted tree6.cgr 0.347 → 0.593 over the
    /// floor, in its fifth run instead of seven (73 s against 105 s): each of its three runs
    /// at the first density had its worst hexes at other branching points (0.226, 0.218,
    /// 0.083), and the best run near each of the eight poor points was over 0.56 there; the
    /// first per-junction run left one point at 0.351, the second none.
    /// The degree-4 split (twenty-seventh session) lifted tree0.cgr 0.401 → 0.737 over the
    /// floor, after three runs instead of six, and tri_tore.cgr 0.555 → 0.612: tree0's
    /// worst hexes sat in the crotch of a 31.2° pair, whose tubes overlap for 3.7 radii. It
    /// is not the first run's threshold: from 50° tree6.cgr's first run has 22 boundary faces
    /// inside other hexes, and from 35° in every run tree3.cgr fell 0.570 → 0.529 (twenty-fifth
    /// session).
    /// The padding retry (twenty-third session) lifted block.skel 0.461 → 0.518 over the floor
    /// (its 0.8 density); not the first run's padding, as it lowers others: tree3.cgr 0.606 →
    /// 0.490, tri_tore.cgr 0.555 → 0.451 with all of their retries padded first.
    /// The wider split (twenty-second session) lifted tree1.cgr 0.212 → 0.736, tree2.cgr
    /// 0.413 → 0.519 and tree5.cgr 0.314 → 0.686 over the floor of 0.5: their worst hexes sat
    /// in the crotch of a degree-3 pair 24°–45° apart (tree5: 44.2°), and split, the pair
    /// leaves a sub-centre of its own twice as wide apart. From 40° instead, tree5 was
    /// unchanged and tree0.cgr rose 0.200 → 0.368 (at 45° its run has boundary faces inside
    /// other hexes, and is not kept). It is not the first run's threshold, as it lowers
    /// others: from 45°, tree3.cgr's first run falls 0.429 → 0.343 (27° dropped it 0.562 →
    /// 0.380 in the twentieth session).
    pub retries: usize,
    /// The run is also repeated (see [`MeshOptions::retries`]) while its minimum scaled
    /// Jacobian is below this, if its first mesh has at most 200 000 hexes (beyond, a run
    /// takes minutes); 0 repeats only for inverted hexes. Default value: `None`,
    /// which the pipeline makes 0.5 for skeleton jobs and 0 for surface jobs: on the thin
    /// trees and their two rigid motions (27 runs) it raised the summed minima 7.62 → 9.56,
    /// the floor of 0.5 reached on 7 against 3, at up to four times their time; on a surface
    /// another density trades the distance (santa.off 0.356 → 0.589, but Hausdorff 2.52 →
    /// 4.87 %).
    pub retry_below: Option<f64>,
    /// Mesh the input in its canonical pose ([`Pose`](crate::pose::Pose): centred, on its
    /// principal axes, of unit size, rounded to a grid) and move the mesh back: a rigidly
    /// moved or uniformly scaled copy of an input then gets the same mesh, moved and scaled
    /// with it, where otherwise the last bits a motion changes take the optimizer down another
    /// path (an input without a canonical pose, whose moments overflow, is meshed as given).
    /// Default value: false, as the canonical pose is one more draw from the spread the
    /// motions make (README, Status): it lowered the summed minima over the 55 skeleton
    /// inputs 36.20 → 36.04 (the floor reached on 45 against 44) and over the five shared
    /// surfaces 2.41 → 1.92 (vessel.off 0.676 → 0.358); on fertility.off every one of its 24
    /// turns ([`MeshOptions::pose_retries`]) has boundary quads inside other hexes, where the
    /// surface as given has none. Off, an input whose bounding box diagonal is outside
    /// [2^-64, 2^64] is still meshed at an exact power-of-two scaling
    /// ([`Pose::rescaling`](crate::pose::Pose::rescaling)), as the quality measures would
    /// overflow or underflow.
    pub canonical_pose: bool,
    /// A skeleton job whose chosen run, after its [`MeshOptions::retries`], keeps an inverted
    /// hex or (at most 200 000 hexes) a minimum below [`MeshOptions::retry_below`] is made
    /// again with its retries, at most this many times, in canonical poses of the skeleton as
    /// below; the better run is kept (fewest inverted hexes, then without self-overlap, then
    /// the highest minimum). A rigidly moved or scaled copy of an input with a canonical pose
    /// gets the same draw: tree2.cgr's second moved copy in README's Status 0.342 → 0.618.
    ///
    /// A surface job whose mesh keeps an inverted hex, a boundary quad inside another hex or a
    /// minimum scaled Jacobian below 0.5 is made again, at most this many times (at most 23),
    /// each time in another canonical pose of the surface ([`Pose::turned`]: its canonical
    /// pose turned by one of the 24 rotations that map the axes onto each other; the first
    /// retry is the canonical pose itself unless [`MeshOptions::canonical_pose`] made the first
    /// run in it). Another pose is another draw of the extraction's and the optimizer's paths.
    /// The best run is kept: fewest inverted hexes, then without self-overlap, then within the
    /// distance bound ([`SURFACE_DISTANCE_BOUND`](surface_job::SURFACE_DISTANCE_BOUND)), then
    /// the highest minimum. Twenty-sixth session, the five shared surfaces each unmoved and
    /// under four rigid motions with scaling: horse.off's worst minimum of its five poses
    /// 0.094 → 0.606 (its canonical pose has 0.627).
    ///
    /// Default value: `None`, which the pipeline makes 3 for skeleton jobs and 1 for surface
    /// jobs. Thirty-third session: tree6.cgr's moved copies below the floor (0.456 and 0.425
    /// after 17 runs, README's Status) reach 0.510 in the canonical pose turned twice (0.362
    /// and 0.378 before); fertility.off, the only shared surface that asks for a pose retry,
    /// has inverted hexes or boundary quads inside other hexes in each of its turns 1–4.
    ///
    /// [`Pose::turned`]: crate::pose::Pose::turned
    pub pose_retries: Option<usize>,
    /// Turn the frames of each branch towards the principal axes of the target surface's
    /// cross-sections (surface jobs; a skeleton's tube is round), measured by rays in the
    /// plane normal to the skeleton at each joint: an elongated section stretches the quads of
    /// a chunk along its long axis, where they only lengthen, rather than across, where they
    /// shear. On an elliptic cylinder of aspect 3 the mean scaled Jacobian was 0.835 with the
    /// section at 45° to the frames, 0.912 with them turned. Default value: true.
    pub align_to_sections: bool,
    /// With more than one subdivision level, fit the wall to the target and optimize after
    /// each level but the last, so that the wall the next level splits already lies on the
    /// target: otherwise the new wall vertices sit on the coarse wall's chords, across the
    /// bulges between its vertices, further than the last fit can move them without folding
    /// a hex. Default value: `None`, which the pipeline makes true for surface jobs and false
    /// for skeleton jobs. Measured with `--subdivide 2` on santa.off, its two rigid motions,
    /// horse.off and fertility.off: the Hausdorff distance fell on all five (santa.off 4.54 →
    /// 1.89 % of its diagonal; summed 18.9 → 13.0 %), the means stayed (summed 4.665 →
    /// 4.664), the minima fell (santa.off 0.251 → 0.224; summed 1.363 → 1.016): on a surface
    /// job the distance is what a finer level is asked for. On the tube of a skeleton, which
    /// subdivision follows anyway, it lowered the minima (dinopet.skel 0.669 → 0.611, star7.json
    /// 0.760 → 0.724). With one level (the default) it changes nothing.
    pub fit_between_levels: Option<bool>,
    /// A surface job whose mesh is farther from the surface than the distance bound
    /// ([`SURFACE_DISTANCE_BOUND`](surface_job::SURFACE_DISTANCE_BOUND): Hausdorff 1.5 % of
    /// the surface's bounding-box diagonal), but within twice it
    /// ([`FINER_LEVEL_REACH`](surface_job::FINER_LEVEL_REACH)), after its retries is made
    /// again with one more subdivision level, when that mesh would have at most this many
    /// hexes (estimated from the first one's hex and padding counts); the finer mesh is kept
    /// when it is nearer to the surface, has no more inverted hexes nor boundary quads inside
    /// other hexes, is within the budget, and its minimum scaled Jacobian is at least the
    /// first one's or 0.5. Its time is the `level_retry` stage, its runs are in the report's
    /// attempts with their `subdivision_levels`. 0: never. Default value: 40 000.
    /// Thirty-third session: santa.off (6 688 hexes, Hausdorff 2.81 %, min 0.536, mean 0.921)
    /// gets 33 920 hexes at 1.53 %, 0.558 / 0.962, in 10 s instead of 1.3 s; the other shared
    /// surfaces meet the bound or are more than twice as far (fertility.off: 5.26 %, its
    /// finer run estimated at 37 504 hexes).
    pub finer_level_max_hexes: usize,
}

/// [`MeshOptions::tube_blend`]'s default.
const DEFAULT_TUBE_BLEND: f64 = 0.15;
/// [`MeshOptions::retries`]' default.
const DEFAULT_RETRIES: usize = 8;
/// [`MeshOptions::pose_retries`]' value for skeleton jobs.
const SKELETON_POSE_RETRIES: usize = 3;
/// [`MeshOptions::pose_retries`]' value for surface jobs.
const SURFACE_POSE_RETRIES: usize = 1;
/// [`MeshOptions::finer_level_max_hexes`]' default.
const DEFAULT_FINER_LEVEL_MAX_HEXES: usize = 40_000;
/// [`MeshOptions::retry_below`]'s value for skeleton jobs: the floor issue 3 asks for.
const DEFAULT_RETRY_BELOW: f64 = 0.5;
/// Runs whose first mesh has more hexes than this are not repeated for a low minimum (see
/// [`MeshOptions::retry_below`]); the thin trees have up to 121 152.
const RETRY_BELOW_MAX_HEXES: usize = 200_000;

impl MeshOptions {
    /// The defaults.
    pub const DEFAULT: MeshOptions = MeshOptions {
        resample: true,
        resampling: ResampleOptions::DEFAULT,
        junctions: SplitOptions::DEFAULT,
        connection: ConnectionOptions::DEFAULT,
        subdivision_levels: 1,
        subdivision_factor: 2,
        local_refinement: LocalRefinementOptions::NONE,
        pad: true,
        padding: PadOptions::DEFAULT,
        optimize: true,
        tube_blend: DEFAULT_TUBE_BLEND,
        optimization: OptimizeOptions::DEFAULT,
        extraction: ExtractOptions::DEFAULT,
        retries: DEFAULT_RETRIES,
        retry_below: None,
        canonical_pose: false,
        pose_retries: None,
        align_to_sections: true,
        fit_between_levels: None,
        finer_level_max_hexes: DEFAULT_FINER_LEVEL_MAX_HEXES,
    };
}

impl MeshOptions {
    /// The coarse mesh only (the paper's sections 3 and 4.2): no subdivision, padding,
    /// fitting or optimization.
    pub const COARSE: MeshOptions = MeshOptions {
        resample: true,
        resampling: ResampleOptions::DEFAULT,
        junctions: SplitOptions::DEFAULT,
        connection: ConnectionOptions::DEFAULT,
        subdivision_levels: 0,
        subdivision_factor: 2,
        local_refinement: LocalRefinementOptions::NONE,
        pad: false,
        padding: PadOptions::DEFAULT,
        optimize: false,
        tube_blend: DEFAULT_TUBE_BLEND,
        optimization: OptimizeOptions::DEFAULT,
        extraction: ExtractOptions::DEFAULT,
        retries: DEFAULT_RETRIES,
        retry_below: None,
        canonical_pose: false,
        pose_retries: None,
        align_to_sections: true,
        fit_between_levels: None,
        finer_level_max_hexes: DEFAULT_FINER_LEVEL_MAX_HEXES,
    };
}

impl Default for MeshOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Follows a pipeline run: told when each stage starts, asked whether to stop.
pub trait Observer: Sync {
    /// Stage `name` (the `index`-th of `count`) starts.
    fn stage(&self, _name: &'static str, _index: usize, _count: usize) {}
    /// Whether the run should stop at the next check.
    fn canceled(&self) -> bool {
        false
    }
}

/// An observer that does nothing.
pub struct Silent;
impl Observer for Silent {}

/// Why a run stopped without a mesh.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// An option is outside its range ([`MeshOptions::check`]).
    #[error(transparent)]
    Options(#[from] OptionError),
    /// The observer asked to stop.
    #[error("canceled during stage {stage}")]
    Canceled {
        /// The stage that was about to start.
        stage: &'static str,
    },
    /// The skeleton has nothing to mesh.
    #[error("the skeleton has no edges")]
    EmptySkeleton,
    /// No skeleton could be extracted from the surface.
    #[error("skeleton extraction: {0}")]
    Extraction(#[from] ExtractError),
    /// The surface cannot serve as a fit target.
    #[error("surface: {0}")]
    Surface(#[from] SurfaceError),
    /// A branch asked for by `local_refinement.branches` does not exist.
    #[error(
        "local_refinement.branches: branch {index} does not exist (the skeleton has {count} branches)"
    )]
    NoSuchBranch {
        /// The index asked for.
        index: u32,
        /// Branches of the input skeleton.
        count: usize,
    },
    /// The chosen branches cannot be refined conformingly.
    #[error("local refinement: {0}")]
    LocalRefinement(#[from] LocalRefineError),
    /// The mesh would have more hexes than 32-bit indices address (an edge thousands of
    /// radii long meets a small radius, or too many subdivision levels).
    #[error(
        "the mesh would have about {estimate:.3e} hexes, more than the {MAX_HEXES} that 32-bit \
         indices address; use a larger resampling.sampling or fewer subdivision_levels"
    )]
    TooManyHexes {
        /// The estimate ([`hex_count_estimate`]).
        estimate: f64,
    },
}

/// The most hexes a run may make: hexes and their vertices are numbered with `u32`.
pub const MAX_HEXES: u32 = u32::MAX;

/// Upper estimate of a run's hex count from the (resampled) skeleton's vertex count: 4 hexes
/// per skeleton edge, ×8 per subdivision level (×27 with `subdivision_factor` 3), the
/// locally refined share (0 to 1 of the edges) ×27, padding up to ×2 (×3 laid before the last
/// subdivision level: a hex there has up to two faces on the boundary). Plain arithmetic on `f64`, so absurd options give a large number
/// rather than an overflow.
pub fn hex_count_estimate(skeleton_vertices: f64, refined_share: f64, opts: &MeshOptions) -> f64 {
    let padding = match (opts.pad, pads_before_subdivision(opts)) {
        (false, _) => 1.0,
        (true, false) => 2.0,
        (true, true) => 3.0,
    };
    skeleton_vertices
        * 4.0
        * f64::from(opts.subdivision_factor)
            .powi(3)
            .powf(f64::from(opts.subdivision_levels))
        * (1.0 + 26.0 * refined_share)
        * padding
}

/// How a branching point was connected.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BranchingPointReport {
    /// Vertex index in the resampled skeleton.
    pub vertex: u32,
    /// Its position.
    pub position: [f64; 3],
    /// Number of incident branches.
    pub degree: usize,
    /// The construction it got.
    pub kind: ConnectionKind,
    /// The kinds that were applicable.
    pub candidates: Vec<ConnectionKind>,
    /// Entry points outside their quad.
    pub entry_points_outside: usize,
    /// Minimum scaled Jacobian of the local mesh (its chunks) with the chosen kind.
    pub local_min_scaled_jacobian: f64,
}

/// Time spent in one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageTiming {
    /// Stage name.
    pub stage: String,
    /// Wall-clock milliseconds.
    pub ms: f64,
}

/// The quality of the mesh after one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageQuality {
    /// Stage name.
    pub stage: String,
    /// Hexes after the stage.
    pub hex_count: usize,
    /// Minimum scaled Jacobian.
    pub min: f64,
    /// Mean scaled Jacobian.
    pub mean: f64,
    /// Hexes with a scaled Jacobian ≤ 0.
    pub inverted_count: usize,
    /// The largest edge ratio of a hex (longest edge over shortest, see
    /// [`MeshReport::max_edge_ratio`]): which stage stretches a hex, where the scaled Jacobian
    /// does not see it.
    #[serde(default)]
    pub max_edge_ratio: f64,
}

/// Everything a run reports besides the mesh.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshReport {
    /// Input skeleton vertices.
    pub input_vertices: usize,
    /// Input skeleton edges.
    pub input_edges: usize,
    /// Skeleton vertices after resampling.
    pub skeleton_vertices: usize,
    /// Skeleton edges after resampling.
    pub skeleton_edges: usize,
    /// Independent cycles of the skeleton.
    pub skeleton_cycles: usize,
    /// Hexes in the mesh.
    pub hex_count: usize,
    /// Vertices in the mesh.
    pub vertex_count: usize,
    /// Boundary quads in the mesh.
    pub boundary_quad_count: usize,
    /// Scaled-Jacobian summary.
    pub quality: QualitySummary,
    /// Every branching point (degree ≥ 3), and every bend that got a cube, with its
    /// construction.
    pub branching_points: Vec<BranchingPointReport>,
    /// The high-degree branching points of the input that were split into clusters.
    #[serde(default)]
    pub junction_splits: Vec<JunctionSplit>,
    /// Total entry points outside their quad.
    pub entry_points_outside: usize,
    /// Per-stage timings, in order.
    pub timings_ms: Vec<StageTiming>,
    /// Quality after each stage that changes the geometry.
    pub stage_quality: Vec<StageQuality>,
    /// The largest edge ratio (longest over shortest edge) of a hex: the aspect ratio.
    #[serde(default)]
    pub max_edge_ratio: f64,
    /// Boundary quads whose outside lies inside another hex
    /// ([`boundary_faces_inside_other_hexes`](crate::quality::boundary_faces_inside_other_hexes)):
    /// 0 unless tubes interpenetrate.
    #[serde(default)]
    pub self_overlap_faces: usize,
    /// What the local refinement did, when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local_refinement: Option<LocalRefinementReport>,
    /// What the padding did, when it ran.
    pub padding: Option<PadStats>,
    /// What the boundary fit did, when it ran.
    pub fit: Option<FitStats>,
    /// What the optimizer did, when it ran.
    pub optimization: Option<OptimizeStats>,
    /// Surface jobs: what the skeleton extraction did, when it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction: Option<ExtractStats>,
    /// Surface jobs: distances between the mesh boundary and the input surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_distance: Option<SurfaceDistance>,
    /// Every run made (more than one when the first mesh kept inverted hexes or a minimum
    /// below [`MeshOptions::retry_below`]), in order; the mesh is
    /// the one marked `chosen`.
    #[serde(default)]
    pub attempts: Vec<Attempt>,
}

/// One run of the stages after extraction, as [`MeshOptions::retries`] makes them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Attempt {
    /// The resampling density used.
    pub sampling: f64,
    /// The angle below which degree-3 branching points were split
    /// ([`SplitOptions::tight_angle_deg_degree_3`]).
    #[serde(default = "default_tight_angle_deg_degree_3")]
    pub tight_angle_deg_degree_3: f64,
    /// The angle below which degree-4 branching points were split
    /// ([`SplitOptions::tight_angle_deg`]).
    #[serde(default = "default_tight_angle_deg")]
    pub tight_angle_deg: f64,
    /// Branching points split with the angles of another run (the per-junction retry; see
    /// [`MeshOptions::retries`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub junction_overrides: usize,
    /// Hexes of its mesh.
    pub hex_count: usize,
    /// Smallest scaled Jacobian of its mesh.
    pub min_scaled_jacobian: f64,
    /// Inverted hexes of its mesh.
    pub inverted_count: usize,
    /// Boundary quads of its mesh whose outside lies inside another hex.
    #[serde(default)]
    pub self_overlap_faces: usize,
    /// Its subdivision levels ([`MeshOptions::subdivision_levels`]; one more than asked in a
    /// surface job's finer run, see [`MeshOptions::finer_level_max_hexes`]).
    #[serde(default = "default_subdivision_levels")]
    pub subdivision_levels: u32,
    /// Whether its padding was laid before the subdivision
    /// ([`PadOptions::before_subdivision`]).
    #[serde(default)]
    pub padded_before_subdivision: bool,
    /// Surface jobs whose padding retry was considered (see [`mesh_surface`]): the Hausdorff
    /// distance between its mesh boundary and the surface, relative to the surface's
    /// bounding-box diagonal. Measured on the best run of each padding only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hausdorff_relative: Option<f64>,
    /// Surface jobs: the turn of the canonical pose it was made in (see
    /// [`MeshOptions::pose_retries`]; 0 is the canonical pose itself), none when made in the
    /// pose given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub canonical_turn: Option<usize>,
    /// Whether its mesh is the one returned.
    pub chosen: bool,
}

/// Reports stored before attempts said their subdivision levels had the default ones.
fn default_subdivision_levels() -> u32 {
    MeshOptions::DEFAULT.subdivision_levels
}

/// Reports stored before attempts said their split angle had the default one.
fn default_tight_angle_deg_degree_3() -> f64 {
    SplitOptions::DEFAULT.tight_angle_deg_degree_3
}

/// Reports stored before attempts said their degree-4 split angle had the default one.
fn default_tight_angle_deg() -> f64 {
    SplitOptions::DEFAULT.tight_angle_deg
}

/// Counts left out of a report when 0.
fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The quality sweeps of a mesh that will be subdivided or padded: those stages want
/// near-isotropic hexes, which the mean ratio shapes and the finish does not.
const INTERMEDIATE_QUALITY_SWEEPS: usize = 40;

/// The result of a run.
#[derive(Debug, Clone)]
pub struct MeshOutput {
    /// The resampled skeleton the mesh was built on.
    pub skeleton: Skeleton,
    /// Surface jobs: the skeleton extracted from the surface (before resampling).
    pub extracted: Option<Skeleton>,
    /// The hex mesh.
    pub mesh: HexMesh,
    /// Per-hex scaled Jacobian.
    pub scaled_jacobian: Vec<f64>,
    /// The report.
    pub report: MeshReport,
}

/// Every stage, in the order they run; a run skips some (no extraction for a skeleton, no
/// optimization when switched off), and reports each one's place in this list.
const STAGES: [&str; 16] = [
    "extract",
    "junctions",
    "resample",
    "connections",
    "frames",
    "chunks",
    "untangle",
    "subdivide",
    "refine",
    "pad",
    "fit",
    "optimize",
    "quality",
    "retry",
    "padding_retry",
    "pose_retry",
];

/// Times the stages of a run and tells the observer where it is.
struct Clock<'a> {
    observer: &'a dyn Observer,
    timings: Vec<StageTiming>,
    started: Option<(&'static str, Instant)>,
}

impl<'a> Clock<'a> {
    fn new(observer: &'a dyn Observer) -> Clock<'a> {
        Clock {
            observer,
            timings: Vec::new(),
            started: None,
        }
    }

    /// Ends the running stage and starts `stage` (one of [`STAGES`]), unless the observer
    /// asks to stop.
    fn start(&mut self, stage: &'static str) -> Result<(), PipelineError> {
        self.stop();
        if self.observer.canceled() {
            return Err(PipelineError::Canceled { stage });
        }
        let index = STAGES.iter().position(|s| *s == stage).unwrap_or(0);
        self.observer.stage(stage, index, STAGES.len());
        self.started = Some((stage, Instant::now()));
        Ok(())
    }
    fn stop(&mut self) {
        if let Some((stage, t)) = self.started.take() {
            let ms = t.elapsed().as_secs_f64() * 1e3;
            self.timings.push(StageTiming {
                stage: stage.to_string(),
                ms,
            });
        }
    }
}

/// Meshes a validated skeleton; the wall is fitted to the tube of the skeleton (in its
/// canonical pose with [`MeshOptions::canonical_pose`]).
pub fn mesh_skeleton(
    input: &Skeleton,
    opts: &MeshOptions,
    observer: &dyn Observer,
) -> Result<MeshOutput, PipelineError> {
    opts.check()?;
    let clock = Clock::new(observer);
    let first_pose = pose::chosen(opts.canonical_pose, &input.positions);
    let first = match &first_pose {
        None => mesh_with_retries(input, None, opts, clock)?,
        Some(pose) => mesh_skeleton_in(input, opts, clock, pose)?,
    };
    retry_in_canonical_poses(input, opts, observer, first, first_pose)
}

/// [`mesh_with_retries`] of `input` in `pose`, the output moved back.
fn mesh_skeleton_in(
    input: &Skeleton,
    opts: &MeshOptions,
    clock: Clock<'_>,
    pose: &Pose,
) -> Result<MeshOutput, PipelineError> {
    let posed = pose::skeleton_to_canonical(pose, input);
    let posed_opts = pose::options_to_canonical(pose, opts);
    let out = mesh_with_retries(&posed, None, &posed_opts, clock)?;
    Ok(pose::output_from_canonical(pose, out))
}

/// Whether a run with `opts` lays its padding before the subdivision: when asked, with at
/// least one level and no local refinement ([`PadOptions::before_subdivision`]).
fn pads_before_subdivision(opts: &MeshOptions) -> bool {
    opts.pad
        && opts.padding.before_subdivision == Some(true)
        && opts.subdivision_levels > 0
        && !opts.local_refinement.any()
}

/// Forwards only cancellation: retries must not move the progress an observer shows back.
struct CancelOnly<'a>(&'a dyn Observer);
impl Observer for CancelOnly<'_> {
    fn canceled(&self) -> bool {
        self.0.canceled()
    }
}

/// `levels` subdivisions of `mesh`, each splitting the edges into `factor` parts
/// ([`MeshOptions::subdivision_factor`]); with `fit_between`, the wall is fitted to it and the
/// mesh optimized after each but the last ([`MeshOptions::fit_between_levels`]).
fn subdivide_levels(
    mut mesh: HexMesh,
    levels: u32,
    factor: u32,
    fit_between: Option<&dyn Target>,
    intermediate: &OptimizeOptions,
    observer: &dyn Observer,
) -> Result<HexMesh, PipelineError> {
    if factor == 2 && fit_between.is_none() {
        return Ok(subdivide(&mesh, levels));
    }
    for level in 1..=levels {
        mesh = if factor == 3 {
            trisect(&mesh)?
        } else {
            subdivide(&mesh, 1)
        };
        let Some(target) = fit_between else {
            continue;
        };
        if level < levels {
            fit_boundary(&mut mesh, target, intermediate);
            improve(&mut mesh, target, intermediate, observer, "subdivide")?;
        }
    }
    Ok(mesh)
}

/// The stages after the skeleton is known; `surface` replaces the skeleton's tube as target.
/// Optimizes `mesh` against `target`; a stop the observer asks for ends the run as canceled
/// during `stage`.
fn improve(
    mesh: &mut HexMesh,
    target: &dyn Target,
    opts: &OptimizeOptions,
    observer: &dyn Observer,
    stage: &'static str,
) -> Result<OptimizeStats, PipelineError> {
    let stats = optimize_until(mesh, Some(target), opts, &|| observer.canceled());
    if stats.stopped {
        return Err(PipelineError::Canceled { stage });
    }
    Ok(stats)
}

fn mesh_with_target(
    input: &Skeleton,
    surface: Option<&SurfaceTarget>,
    opts: &MeshOptions,
    split_overrides: &[(u32, SplitOptions)],
    mut clock: Clock<'_>,
) -> Result<MeshOutput, PipelineError> {
    let observer = clock.observer;
    if input.edges.is_empty() {
        return Err(PipelineError::EmptySkeleton);
    }
    clock.start("junctions")?;
    let fits_template = |dirs: &[DVec3]| connection::fits_template(dirs, &opts.connection);
    let (split, junction_splits) =
        split_junctions_at(input, &opts.junctions, split_overrides, &fits_template);
    clock.start("resample")?;
    // Refused before anything is allocated. Any refinement counts as refining everything:
    // the bound is the index space, far above what named branches could add.
    let vertices = if opts.resample {
        resampled_vertex_estimate(&split, &opts.resampling)
    } else {
        split.positions.len() as f64
    };
    let local = &opts.local_refinement;
    let refined_share = if local.max_hex_size > 0.0 || !local.branches.is_empty() {
        1.0
    } else {
        0.0
    };
    let estimate = hex_count_estimate(vertices, refined_share, opts);
    // NaN (no vertex count can give it) is refused too.
    if estimate.is_nan() || estimate > f64::from(MAX_HEXES) {
        return Err(PipelineError::TooManyHexes { estimate });
    }
    let skeleton = if opts.resample {
        resample(&split, &opts.resampling)
    } else {
        split
    };
    clock.start("connections")?;
    let incident = skeleton.incident_edges();
    // The branches and the cycle count need only the skeleton: they are found on one thread
    // while the other starts on the connections, and joins them when done.
    let ((connections, branching_points), (branch_list, skeleton_cycles)) = rayon::join(
        || connect(&skeleton, &incident, &opts.connection),
        || (branches(&skeleton), skeleton.cycle_count()),
    );
    clock.start("frames")?;
    let sections = surface
        .filter(|_| opts.align_to_sections)
        .map(|s| section_axes(&skeleton, &incident, &|o, d| s.ray_hit(o, d)));
    let frames = compute_frames(
        &skeleton,
        &branch_list,
        &connections,
        &incident,
        sections.as_deref(),
    );
    clock.start("chunks")?;
    let (mut mesh, _) = build_hex_mesh(&skeleton, &connections, &frames, &incident);
    // The scaled Jacobians of the mesh as it is now: every stage that moves or replaces
    // hexes recomputes them for its stage quality, and the last ones are the result's.
    let mut stage_quality = Vec::new();
    let mut current = measure("chunks", &mesh, &mut stage_quality);
    let (mut fit, mut optimization, mut padding, mut local_refinement) = (None, None, None, None);
    let tube =
        (opts.optimize && surface.is_none()).then(|| TubeTarget::new(&skeleton, opts.tube_blend));
    let target: Option<&dyn Target> = match (opts.optimize, surface, &tube) {
        (false, _, _) => None,
        (true, Some(s), _) => Some(s),
        (true, None, Some(t)) => Some(t),
        (true, None, None) => None,
    };
    // The meshes before the last stage are shaped for the stages that build on them:
    // subdivision and padding want near-isotropic hexes, which the mean ratio keeps and the
    // inverse scaled Jacobian does not (a leaf of big_tree0.cgr then folds when padded); one
    // round of polish and finish is enough for them. Their finish tries the long steps
    // every time: remembered steps there cost dinopet.skel, under one of the tests' rigid
    // motions, a padding hex the last polish could no longer free (0.412).
    // Their quality phase runs to convergence (at most INTERMEDIATE_QUALITY_SWEEPS); the last
    // mesh's takes `optimization.quality_sweeps` (5 by default), as the finish raises the mean
    // anyway.
    let intermediate = OptimizeOptions {
        finish_measure: CornerMeasure::MeanRatio,
        hold_creases: false,
        refinish_sweeps: 0,
        remember_steps: false,
        quality_sweeps: INTERMEDIATE_QUALITY_SWEEPS,
        // The wall's quads are split again after these: the last mesh's are the ones to fit.
        fit_farthest: Some(false),
        ..opts.optimization
    };
    if let Some(target) = target {
        // Untangle and improve the coarse mesh first: subdivision and padding need valid
        // hexes, and moving few vertices is cheap.
        clock.start("untangle")?;
        fit_boundary(&mut mesh, target, &intermediate);
        improve(&mut mesh, target, &intermediate, observer, "untangle")?;
        // A hex valid at its corners and centre (Verdict's test) can still fold inside, and
        // subdivision would then invert some of its children: if any would be, the coarse
        // mesh is optimized again judging each hex by its children (8 times the work per
        // hex, so half the sweeps).
        if opts.subdivision_levels > 0 && children_scaled_jacobians(&mesh).iter().any(|&s| s <= 0.0)
        {
            let o = &intermediate;
            let coarse = OptimizeOptions {
                judge_children: true,
                untangle_sweeps: o.untangle_sweeps / 2,
                quality_sweeps: o.quality_sweeps / 2,
                polish_sweeps: o.polish_sweeps / 2,
                finish_sweeps: o.finish_sweeps / 2,
                ..*o
            };
            improve(&mut mesh, target, &coarse, observer, "untangle")?;
        }
        current = measure("untangle", &mesh, &mut stage_quality);
    }
    // The layer laid before the last subdivision level ([`PadOptions::before_subdivision`])
    // is fitted and optimized with the mesh, as the untangling does for the chunks:
    // subdivision wants valid, near-isotropic hexes, and the padding leaves its outer wall off
    // the target. The last level then splits it into two layers.
    let pad_first = pads_before_subdivision(opts);
    let fit_between = target.filter(|_| opts.fit_between_levels == Some(true));
    let mut levels = opts.subdivision_levels;
    if pad_first {
        if levels > 1 {
            clock.start("subdivide")?;
            mesh = subdivide_levels(
                mesh,
                levels - 1,
                opts.subdivision_factor,
                fit_between,
                &intermediate,
                observer,
            )?;
            measure("subdivide", &mesh, &mut stage_quality);
            levels = 1;
        }
        clock.start("pad")?;
        let (padded, stats) = pad(&mesh, &opts.padding);
        mesh = padded;
        padding = Some(stats);
        if let Some(target) = target {
            fit_boundary(&mut mesh, target, &intermediate);
            improve(&mut mesh, target, &intermediate, observer, "pad")?;
        }
        current = measure("pad", &mesh, &mut stage_quality);
    }
    if levels > 0 {
        clock.start("subdivide")?;
        mesh = subdivide_levels(
            mesh,
            levels,
            opts.subdivision_factor,
            fit_between,
            &intermediate,
            observer,
        )?;
        // A hex valid at its corners and centre (Verdict's test) can still fold inside, and
        // then some of its children are inverted: repair them before padding builds on them.
        // When the padding is laid already, only the fit and the last optimization follow,
        // which shape the mesh anyway: the repair only untangles (fertility.off's stage took
        // 680 ms of its 1.7 s with the quality phases, 2.7 ms without).
        let mut q = scaled_jacobians(&mesh);
        if let Some(target) = target
            && q.iter().any(|&s| s <= 0.0)
        {
            let untangle_only = OptimizeOptions {
                quality_sweeps: 0,
                polish_sweeps: 0,
                finish_sweeps: 0,
                close_gaps: Some(false),
                ..intermediate
            };
            let repair = if pad_first {
                &untangle_only
            } else {
                &intermediate
            };
            improve(&mut mesh, target, repair, observer, "subdivide")?;
            q = scaled_jacobians(&mesh);
        }
        stage_quality.push(stage_quality_from("subdivide", &mesh, &q));
        current = q;
    }
    if opts.local_refinement.any() {
        clock.start("refine")?;
        if let Some((refined, report)) =
            refine_branches(&mesh, input, &skeleton, &branch_list, opts)?
        {
            mesh = refined;
            local_refinement = Some(report);
            current = measure("refine", &mesh, &mut stage_quality);
        }
    }
    if opts.pad && !pad_first {
        clock.start("pad")?;
        let (padded, stats) = pad(&mesh, &opts.padding);
        mesh = padded;
        padding = Some(stats);
        current = measure("pad", &mesh, &mut stage_quality);
    }
    if let Some(target) = target {
        clock.start("fit")?;
        fit = Some(fit_boundary(&mut mesh, target, &opts.optimization));
        measure("fit", &mesh, &mut stage_quality);
        clock.start("optimize")?;
        optimization = Some(improve(
            &mut mesh,
            target,
            &opts.optimization,
            observer,
            "optimize",
        )?);
        current = measure("optimize", &mesh, &mut stage_quality);
    }
    clock.start("quality")?;
    let scaled_jacobian = current;
    let quality = summarize(&scaled_jacobian);
    let self_overlap_faces = crate::quality::boundary_faces_inside_other_hexes(&mesh);
    clock.stop();
    // The last stage recorded is the mesh returned: its aspect ratio is already measured.
    let max_edge_ratio = stage_quality.last().map_or(1.0, |s| s.max_edge_ratio);
    let report = MeshReport {
        input_vertices: input.positions.len(),
        input_edges: input.edges.len(),
        skeleton_vertices: skeleton.positions.len(),
        skeleton_edges: skeleton.edges.len(),
        skeleton_cycles,
        hex_count: mesh.hexes.len(),
        vertex_count: mesh.positions.len(),
        boundary_quad_count: mesh.boundary_quads.len(),
        quality,
        entry_points_outside: branching_points
            .iter()
            .map(|b| b.entry_points_outside)
            .sum(),
        branching_points,
        junction_splits,
        timings_ms: clock.timings,
        stage_quality,
        max_edge_ratio,
        self_overlap_faces,
        local_refinement,
        padding,
        fit,
        optimization,
        extraction: None,
        surface_distance: None,
        attempts: Vec::new(),
    };
    Ok(MeshOutput {
        extracted: None,
        skeleton,
        mesh,
        scaled_jacobian,
        report,
    })
}

/// The scaled Jacobians of `mesh`, recorded as the quality after `stage`.
fn measure(stage: &str, mesh: &HexMesh, stage_quality: &mut Vec<StageQuality>) -> Vec<f64> {
    let q = scaled_jacobians(mesh);
    stage_quality.push(stage_quality_from(stage, mesh, &q));
    q
}

/// The quality of `mesh` after `stage`, given its scaled Jacobians `q`.
fn stage_quality_from(stage: &str, mesh: &HexMesh, q: &[f64]) -> StageQuality {
    let (min, mean, inverted_count) = min_mean_inverted(q);
    StageQuality {
        stage: stage.to_string(),
        hex_count: q.len(),
        min,
        mean: if q.is_empty() { 0.0 } else { mean },
        inverted_count,
        max_edge_ratio: max_edge_ratio(mesh),
    }
}

/// The connection stage: every vertex's connection, in parallel, and the report of each
/// branching point (degree ≥ 3, or a cube at a bend).
fn connect(
    skeleton: &Skeleton,
    incident: &Incidence,
    opts: &ConnectionOptions,
) -> (Vec<Connection>, Vec<BranchingPointReport>) {
    type Reports = Vec<Option<Box<BranchingPointReport>>>;
    let (connections, reports): (Vec<Connection>, Reports) = (0..skeleton.positions.len())
        .into_par_iter()
        .map(|v| {
            let (c, kinds, local) = choose_connection(skeleton, incident, v, opts);
            let degree = incident[v].len();
            // Boxed: the few reports ride along the many joints' `None`s.
            let report = (degree >= 3 || c.kind() == ConnectionKind::Cube).then(|| {
                Box::new(BranchingPointReport {
                    vertex: v as u32,
                    position: skeleton.positions[v].to_array(),
                    degree,
                    kind: c.kind(),
                    candidates: kinds,
                    entry_points_outside: c.entry_points_outside(),
                    local_min_scaled_jacobian: local,
                })
            });
            (c, report)
        })
        .unzip();
    let reports = reports.into_iter().flatten().map(|b| *b).collect();
    (connections, reports)
}

/// The connection of vertex `v`: with `choose_best`, the applicable kind whose local mesh
/// (the vertex and its incident chunks) has the best minimum scaled Jacobian. Also returns the
/// applicable kinds and the local minimum of the chosen one (NaN for joints and extremities).
fn choose_connection(
    skeleton: &Skeleton,
    incident: &Incidence,
    v: usize,
    opts: &ConnectionOptions,
) -> (Connection, Vec<ConnectionKind>, f64) {
    let x = skeleton.positions[v];
    let other = |e: u32| {
        let [a, b] = skeleton.edges[e as usize];
        if a as usize == v { b } else { a }
    };
    // Fast path for the vast majority: extremities and joints that are not sharp bends.
    match incident[v] {
        [_] => return (Connection::Cap, Vec::new(), f64::NAN),
        [e0, e1] => {
            let d0 = skeleton.positions[other(e0) as usize] - x;
            let d1 = skeleton.positions[other(e1) as usize] - x;
            if d0.dot(d1) <= -0.5 * d0.length() * d1.length() {
                return (Connection::Dihedron, Vec::new(), f64::NAN);
            }
        }
        _ => {}
    }
    let neighbours: Vec<u32> = incident[v].iter().map(|&e| other(e)).collect();
    let dirs: Vec<DVec3> = neighbours
        .iter()
        .map(|&w| (skeleton.positions[w as usize] - x).normalize_or_zero())
        .collect();
    let mut cands = connection::candidates(&dirs, opts);
    let kinds: Vec<ConnectionKind> = cands.iter().map(Connection::kind).collect();
    if cands.len() == 1 && dirs.len() < 3 {
        return (cands.swap_remove(0), kinds, f64::NAN);
    }
    let scored: Vec<f64> = if opts.choose_best || cands.len() == 1 {
        let mut scored: Vec<f64> = Vec::with_capacity(cands.len());
        for (i, c) in cands.iter().enumerate() {
            // A candidate that is the same partition as an earlier one is not scored again:
            // the earlier one (the paper's priority) is kept. Only where its ports' rings start
            // differs, and with it the start of the branches' frames; on every shared and
            // self-made input the choice and the mesh are the same as when both were scored.
            let twin = (0..i).find(|&j| same_connection(&cands[j], c));
            scored.push(match twin {
                Some(j) => scored[j],
                None => local_min_sj(skeleton, v, &neighbours, c),
            });
        }
        scored
    } else {
        vec![local_min_sj(skeleton, v, &neighbours, &cands[0])]
    };
    // Prefer the better minimum; on ties keep the paper's priority order.
    let mut best = 0;
    for i in 1..scored.len() {
        if scored[i] > scored[best] + 1e-9 {
            best = i;
        }
    }
    let local = scored[best];
    (cands.swap_remove(best), kinds, local)
}

/// Whether two candidate connections are the same partition (see
/// [`ConnectionSurface::same_partition`](crate::connection::ConnectionSurface::same_partition)).
fn same_connection(a: &Connection, b: &Connection) -> bool {
    match (a, b) {
        (Connection::Surface { surface: s, .. }, Connection::Surface { surface: t, .. }) => {
            s.same_partition(t, 1e-12)
        }
        _ => false,
    }
}

/// Minimum scaled Jacobian of the chunks around vertex `v` with connection `c`, the neighbours
/// standing in as extremities.
fn local_min_sj(skeleton: &Skeleton, v: usize, neighbours: &[u32], c: &Connection) -> f64 {
    let mut star = Skeleton::default();
    star.positions.push(skeleton.positions[v]);
    star.radii.push(skeleton.radii[v]);
    for (i, &w) in neighbours.iter().enumerate() {
        star.positions.push(skeleton.positions[w as usize]);
        star.radii.push(skeleton.radii[w as usize]);
        star.edges.push([0, i as u32 + 1]);
    }
    let incident = star.incident_edges();
    let mut connections = vec![c.clone()];
    connections.extend(std::iter::repeat_n(Connection::Cap, neighbours.len()));
    let frames = compute_frames(&star, &branches(&star), &connections, &incident, None);
    let (mesh, _) = build_hex_mesh(&star, &connections, &frames, &incident);
    // A few dozen hexes, inside a parallel pass over the vertices already: sequentially.
    min_scaled_jacobian(&mesh)
}

#[cfg(test)]
mod frames_tests {
    use super::*;
    use crate::frames::SectionAxis;
    use glam::DQuat;

    /// A Y of wavy branches (their frames transported round bends, and twisted), the
    /// waves set by `seed`.
    fn wavy_y(seed: u32) -> Skeleton {
        let mut skeleton = Skeleton::default();
        skeleton.positions.push(DVec3::ZERO);
        skeleton.radii.push(0.3);
        let s = f64::from(seed);
        for dir in [
            DVec3::X,
            DVec3::new(-0.5, 0.8, 0.1),
            DVec3::new(-0.5, -0.8, -0.2),
        ] {
            let (u, w) = dir.normalize().any_orthonormal_pair();
            let mut last = 0;
            for k in 1..=6 {
                let t = k as f64;
                let wave = u * (0.4 * ((0.9 + 0.07 * s) * t).sin())
                    + w * (0.3 * ((1.3 + 0.05 * s) * t).cos() - 0.3);
                skeleton.positions.push(dir * t + wave);
                skeleton.radii.push(0.3 + 0.01 * t);
                let v = skeleton.positions.len() as u32 - 1;
                skeleton.edges.push([last, v]);
                last = v;
            }
        }
        skeleton
    }

    /// Sections that want no turn leave every frame as it was without sections, bit for bit
    /// (a skeleton job's meshes must not move by a rounding); sections that want one turn
    /// them.
    #[test]
    fn sections_without_wishes_leave_the_frames_unchanged() {
        for seed in 0..64 {
            let skeleton = wavy_y(seed);
            let incident = skeleton.incident_edges();
            let (connections, _) = connect(&skeleton, &incident, &ConnectionOptions::DEFAULT);
            let branch_list = branches(&skeleton);
            let frames = |s: Option<&[SectionAxis]>| {
                compute_frames(&skeleton, &branch_list, &connections, &incident, s)
            };
            let plain = frames(None);
            let n = skeleton.positions.len();
            let same = frames(Some(&vec![SectionAxis::default(); n]));
            for (a, b) in plain.iter().zip(&same) {
                assert_eq!(a.normal.to_array(), b.normal.to_array(), "{seed}");
                assert_eq!(a.tangent.to_array(), b.tangent.to_array(), "{seed}");
            }
            // Every joint wanting its frame 30° round: the free ends turn towards it (as far as
            // the twist from the fixed branching point allows).
            let wish: Vec<SectionAxis> = (0..n)
                .map(|v| SectionAxis {
                    axis: DQuat::from_axis_angle(plain[v].tangent, 30f64.to_radians())
                        * plain[v].normal,
                    weight: 1.0,
                })
                .collect();
            let turned = frames(Some(&wish));
            let angle = plain[n - 1].normal.angle_between(turned[n - 1].normal);
            let degrees = angle.to_degrees();
            assert!(degrees > 10.0 && degrees < 30.5, "{seed}: {degrees}");
        }
    }
}
