//! The extraction stage: a curve skeleton from a closed triangle surface, by mean curvature
//! flow (Tagliasacchi, Alhashim, Olson and Zhang, *Mean Curvature Skeletons*, 2012).
//!
//! Input: a closed, manifold, outward-oriented [`TriangleSurface`]. Output: a [`Skeleton`]
//! (positions, radii = distance to the surface, edges) meeting the skeleton invariants, and
//! [`ExtractStats`].
//!
//! ```text
//! surface ──decimate──▶ coarse mesh ──shrinking balls──▶ medial point per vertex
//!         ──contract (solve + remesh, repeated)──▶ degenerate mesh
//!         ──collapse triangles──▶ graph ──clean (prune, merge, smooth, extend, radii)──▶ Skeleton
//! ```
//!
//! The contraction runs on a decimated copy (half-edge collapses, so every surviving vertex
//! is an input vertex and keeps its medial point): the solve is a sparse Cholesky
//! factorization per iteration, and a few thousand vertices are enough for tubular shapes.

mod clean;
mod contract;
mod curve;
mod medial;
mod mesh;
mod query;
#[cfg(test)]
pub(crate) mod shapes;

use crate::fit::SurfaceTarget;
use crate::skeleton::Skeleton;
use crate::surface::TriangleSurface;
use glam::DVec3;
use std::time::Instant;

/// Parameters of the extraction. Lengths are relative to the bounding-box diagonal or to the
/// local radius.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct ExtractOptions {
    /// Decimate the surface to at most this many vertices before the contraction (0: never).
    /// Default value: 3000.
    pub target_vertices: usize,
    /// Solve the normal equations of the least-squares system [wL·L; wH·I; wM·I] (the paper's
    /// biharmonic form) instead of the first-order implicit form (wH² + wM²)·x − wL²·L·x.
    /// The biharmonic form overshoots on irregular triangulations (vertices jump by several
    /// radii on the shared models); the implicit one is an M-matrix and stays inside.
    /// Default value: false.
    pub biharmonic: bool,
    /// Weight wL of the Laplacian (contraction) rows. Default value: 0.6.
    pub laplacian_weight: f64,
    /// Weight wH keeping free vertices near their current position. Default value: 0.1.
    pub velocity_weight: f64,
    /// Weight wM of the attraction to the shrinking-ball medial points. The authors' 0.1 is
    /// for the biharmonic form; the implicit form weighs the Laplacian linearly, and with 0.1
    /// the flow drags curves off the medial axis (out of bent limbs), hence 0.3 (the ratio
    /// wL²/wM² = 4 keeps contracted points inside on every shared model). Default value: 0.3.
    pub medial_weight: f64,
    /// Weight wH of fixed (skeletal) vertices. Default value: 1e6.
    pub fixed_weight: f64,
    /// Edges shorter than this × the bounding-box diagonal collapse. Default value: 0.004.
    pub min_edge_rel: f64,
    /// An edge flips when both its opposite angles exceed this. Default value: 140.
    pub flip_angle_deg: f64,
    /// Maximum number of contraction iterations. Default value: 100.
    pub max_iterations: u32,
    /// Stop when the area falls below this fraction of the initial area. Default value: 1e-4.
    pub area_ratio_stop: f64,
    /// Stop when one iteration reduces the area by less than this fraction of the initial
    /// area. Default value: 1e-4.
    pub area_variation_stop: f64,
    /// A terminal branch shorter than this × the radius at its junction is pruned. Default
    /// value: 1.0.
    pub prune_ratio: f64,
    /// Junctions joined by a branch shorter than this × their radius merge. Default value:
    /// 0.5.
    pub merge_ratio: f64,
    /// Laplacian smoothing passes over the curve (degree-2 vertices). Default value: 3.
    pub smoothing_iterations: u32,
    /// Extend every extremity up to the surface: along its tube while the tube ahead is one
    /// of its own (the contraction leaves thin limbs short of their tips), then straight to
    /// a flat end or a rounded tip's centre. Default value: true.
    pub extend_extremities: bool,
    /// Move every joint of the cleaned curve, within its normal plane, to the ridge of the
    /// distance to the surface (the medial axis of its section), and every junction up that
    /// distance within 0.3 of its shortest edge: the flow and the smoothing cut the corners
    /// of bent limbs. Default value: true.
    pub recenter: bool,
    /// Grow a branch into each limb the contraction flattened away: a thin, flat limb (a
    /// horse's ear) contracts into a sheet that folds into its parent's curve, and keeps only
    /// its medial points, far outside every tube of the skeleton. A limb is grown where a
    /// cluster of them lies more than 1 % of the bounding-box diagonal and 3 of its own radii
    /// outside, and the shape half-way out is narrower than it is long (the rim of a flat or
    /// wide section is not). Default value: true.
    pub grow_protrusions: bool,
    /// Prune the terminal branches, once extended to the surface, whose section three
    /// quarters of the way out is wider than the branch is long (rays across): the
    /// contraction of a flat part (fertility's base slab) leaves a curve with spurs towards
    /// the part's rim, whose junctions crowd the slab; a limb narrows towards its tip.
    /// Default value: true (thirty-fourth session: fertility.off 8 096 → 7 040 hexes, 0.130 /
    /// 0.849 / 5.73 % → 0.272 / 0.880 / 5.26 %; the other shared surfaces' meshes the same).
    pub prune_rims: bool,
}

impl ExtractOptions {
    /// The defaults (the authors' contraction parameters).
    pub const DEFAULT: ExtractOptions = ExtractOptions {
        target_vertices: 3000,
        biharmonic: false,
        laplacian_weight: 0.6,
        velocity_weight: 0.1,
        medial_weight: 0.3,
        fixed_weight: 1e6,
        min_edge_rel: 0.004,
        flip_angle_deg: 140.0,
        max_iterations: 100,
        area_ratio_stop: 1e-4,
        area_variation_stop: 1e-4,
        prune_ratio: 1.0,
        merge_ratio: 0.5,
        smoothing_iterations: 3,
        extend_extremities: true,
        recenter: true,
        grow_protrusions: true,
        prune_rims: true,
    };

    /// Sets [`ExtractOptions::target_vertices`].
    pub const fn with_target_vertices(mut self, n: usize) -> Self {
        self.target_vertices = n;
        self
    }
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why no skeleton could be extracted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExtractError {
    /// The surface has no triangle.
    #[error("the surface has no triangles")]
    Empty,
    /// A triangle names a vertex that does not exist or names one vertex twice.
    #[error("triangle {triangle} is invalid (bad or repeated vertex index)")]
    BadTriangle {
        /// Index of the triangle.
        triangle: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// Index of the vertex.
        vertex: usize,
    },
    /// An edge does not have exactly two triangles (the surface is open or non-manifold).
    #[error("the surface is not closed and manifold: an edge has {faces} triangle(s)")]
    NotClosed {
        /// Number of triangles on the offending edge.
        faces: usize,
    },
    /// The caller asked to stop (see [`extract_skeleton_until`]).
    #[error("canceled")]
    Canceled,
    /// The surface has no extent or no area.
    #[error("degenerate surface: {0}")]
    Degenerate(&'static str),
    /// The sparse solve failed (the system was not positive definite or not finite).
    #[error("sparse solve failed: {0}")]
    Solver(String),
    /// The contraction did not shrink the surface toward a curve.
    #[error("the contraction did not converge (area ratio {area_ratio:.3e})")]
    NotContracted {
        /// Remaining area over initial area.
        area_ratio: f64,
    },
    /// Nothing was left after cleaning.
    #[error("the extracted skeleton has no edges")]
    EmptySkeleton,
}

/// Wall-clock milliseconds per phase.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExtractTimings {
    /// Input checks.
    pub validate_ms: f64,
    /// Decimation of the input.
    pub decimate_ms: f64,
    /// Shrinking-ball medial points.
    pub medial_ms: f64,
    /// Contraction (solves and remeshing).
    pub contract_ms: f64,
    /// Collapse of the contracted mesh to a graph.
    pub curve_ms: f64,
    /// Cleaning and radii.
    pub clean_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

/// What the cleaning changed.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CleanCounts {
    /// Spurious terminal branches removed.
    pub pruned_branches: usize,
    /// Pairs of junctions merged (and small loops dropped).
    pub merged_junctions: usize,
    /// Nearly coincident nodes merged.
    pub merged_nodes: usize,
    /// Extremities extended to the surface.
    pub extended_extremities: usize,
    /// Terminal branches the reader's repair dropped afterwards
    /// ([`skeleton::repair`](crate::skeleton::repair): buried in a junction's ball or beside
    /// a neighbour's tube).
    #[serde(default)]
    pub dropped_branches: usize,
    /// Branches grown into protrusions the contraction had flattened away (a thin ear).
    #[serde(default)]
    pub grown_branches: usize,
    /// Terminal branches pruned as spurs towards the rim of a flat part
    /// ([`ExtractOptions::prune_rims`]).
    #[serde(default)]
    pub pruned_rims: usize,
}

/// What the extraction did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExtractStats {
    /// Input vertices.
    pub input_vertices: usize,
    /// Input triangles.
    pub input_triangles: usize,
    /// Vertices after decimation (contraction input).
    pub decimated_vertices: usize,
    /// Vertices left at the end of the contraction.
    pub contracted_vertices: usize,
    /// Fixed (skeletal) vertices at the end of the contraction.
    pub fixed_vertices: usize,
    /// Contraction iterations.
    pub iterations: u32,
    /// Whether a stopping criterion was met before the iteration limit.
    pub converged: bool,
    /// Final area over initial area.
    pub area_ratio: f64,
    /// Graph vertices before cleaning.
    pub curve_vertices: usize,
    /// Graph edges before cleaning.
    pub curve_edges: usize,
    /// What the cleaning changed.
    pub cleaning: CleanCounts,
    /// Skeleton vertices.
    pub skeleton_vertices: usize,
    /// Skeleton edges.
    pub skeleton_edges: usize,
    /// Independent cycles of the skeleton.
    pub cycles: usize,
    /// Vertices of degree 1.
    pub extremities: usize,
    /// Vertices of degree ≥ 3.
    pub junctions: usize,
    /// Per-phase timings.
    pub timings: ExtractTimings,
}

/// Area ratio above which the contraction is deemed to have failed.
const NOT_CONTRACTED: f64 = 0.2;

/// Extracts a curve skeleton from a closed triangle surface.
pub fn extract_skeleton(
    surface: &TriangleSurface,
    opts: &ExtractOptions,
) -> Result<(Skeleton, ExtractStats), ExtractError> {
    extract_skeleton_until(surface, opts, &|| false)
}

/// [`extract_skeleton`], asking `stop` between its steps and before every contraction
/// iteration: when it answers true, [`ExtractError::Canceled`].
pub fn extract_skeleton_until(
    surface: &TriangleSurface,
    opts: &ExtractOptions,
    stop: &dyn Fn() -> bool,
) -> Result<(Skeleton, ExtractStats), ExtractError> {
    extract(surface, None, opts, stop)
}

/// [`extract_skeleton_until`] with the surface's fit target already built (a surface job
/// needs it for the fit too): `target` must be [`SurfaceTarget::new`] of `surface`.
pub fn extract_skeleton_with_target(
    surface: &TriangleSurface,
    target: &SurfaceTarget,
    opts: &ExtractOptions,
    stop: &dyn Fn() -> bool,
) -> Result<(Skeleton, ExtractStats), ExtractError> {
    extract(surface, Some(target), opts, stop)
}

fn extract(
    surface: &TriangleSurface,
    target: Option<&SurfaceTarget>,
    opts: &ExtractOptions,
    stop: &dyn Fn() -> bool,
) -> Result<(Skeleton, ExtractStats), ExtractError> {
    let check = || {
        if stop() {
            Err(ExtractError::Canceled)
        } else {
            Ok(())
        }
    };
    let start = Instant::now();
    let mut clock = Instant::now();
    let mut lap = || {
        let ms = clock.elapsed().as_secs_f64() * 1e3;
        clock = Instant::now();
        ms
    };
    let mut stats = ExtractStats {
        input_vertices: surface.positions.len(),
        input_triangles: surface.triangles.len(),
        ..ExtractStats::default()
    };
    validate(surface)?;
    let diag = surface.bbox_diagonal();
    if diag.is_nan() || diag <= 0.0 {
        return Err(ExtractError::Degenerate("the bounding box has no extent"));
    }
    stats.timings.validate_ms = lap();

    check()?;
    let mut m = mesh::Mesh::new(surface.positions.clone(), surface.triangles.clone());
    if opts.target_vertices > 0 {
        mesh::decimate(&mut m, opts.target_vertices.max(8));
    }
    let (pos, faces, original) = m.compact();
    stats.decimated_vertices = pos.len();
    stats.timings.decimate_ms = lap();

    check()?;
    let built;
    let target = match target {
        Some(t) => t,
        None => {
            // `validate` has checked what the target needs (triangles, indices in range).
            built = SurfaceTarget::new(surface).map_err(|_| ExtractError::Empty)?;
            &built
        }
    };
    let query = query::SurfaceQuery::new(&surface.positions, target);
    let normals = medial::vertex_normals(&surface.positions, &surface.triangles);
    let medial_points =
        medial::shrinking_ball_points(&surface.positions, &normals, query.tree(), &original, diag);
    stats.timings.medial_ms = lap();

    let mut m = mesh::Mesh::new(pos, faces);
    check()?;
    // The medial points also find the limbs the contraction flattens away (clean::protrude).
    let medial: Vec<DVec3> = medial_points.iter().flatten().copied().collect();
    let outcome = contract::contract(&mut m, medial_points, opts.min_edge_rel * diag, opts, stop)?;
    stats.iterations = outcome.iterations;
    stats.converged = outcome.converged;
    stats.area_ratio = outcome.area_ratio;
    stats.fixed_vertices = outcome.fixed;
    stats.contracted_vertices = m.alive_vertices;
    stats.timings.contract_ms = lap();
    if outcome.area_ratio.is_nan() || outcome.area_ratio >= NOT_CONTRACTED {
        return Err(ExtractError::NotContracted {
            area_ratio: outcome.area_ratio,
        });
    }

    let (pos, faces, _) = m.compact();
    let graph = curve::collapse_to_curve(&pos, &faces);
    stats.curve_vertices = graph.pos.len();
    stats.curve_edges = graph.edges.len();
    stats.timings.curve_ms = lap();

    let skeleton = clean::clean(graph, &query, &medial, diag, opts, &mut stats.cleaning);
    // The repairs a read skeleton gets: a branch beside a neighbour's tube cannot be meshed
    // as a tube of its own (fertility.off has two; 0.190 / 0.821 → 0.197 / 0.828, its
    // Hausdorff distance 5.14 → 4.81 %).
    let skeleton = match crate::skeleton::repair(&skeleton) {
        Some((repaired, warnings)) => {
            stats.cleaning.dropped_branches =
                warnings.iter().filter(|w| w.drops_a_branch()).count();
            repaired
        }
        None => skeleton,
    };
    stats.timings.clean_ms = lap();
    if skeleton.edges.is_empty() {
        return Err(ExtractError::EmptySkeleton);
    }
    let degrees = skeleton.degrees();
    stats.skeleton_vertices = skeleton.vertex_count();
    stats.skeleton_edges = skeleton.edges.len();
    stats.cycles = skeleton.cycle_count();
    stats.extremities = degrees.iter().filter(|&&d| d == 1).count();
    stats.junctions = degrees.iter().filter(|&&d| d >= 3).count();
    stats.timings.total_ms = start.elapsed().as_secs_f64() * 1e3;
    Ok((skeleton, stats))
}

/// Checks what the extraction relies on: valid distinct indices, finite coordinates, every
/// edge on exactly two triangles.
fn validate(s: &TriangleSurface) -> Result<(), ExtractError> {
    if s.triangles.is_empty() {
        return Err(ExtractError::Empty);
    }
    if let Some(vertex) = s.positions.iter().position(|p| !p.is_finite()) {
        return Err(ExtractError::NonFinite { vertex });
    }
    let n = s.positions.len() as u32;
    let mut keys = Vec::with_capacity(3 * s.triangles.len());
    for (triangle, t) in s.triangles.iter().enumerate() {
        if t.iter().any(|&v| v >= n) || t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            return Err(ExtractError::BadTriangle { triangle });
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            keys.push((u64::from(a.min(b)) << 32) | u64::from(a.max(b)));
        }
    }
    keys.sort_unstable();
    for run in keys.chunk_by(|a, b| a == b) {
        if run.len() != 2 {
            return Err(ExtractError::NotClosed { faces: run.len() });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
