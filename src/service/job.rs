//! The job model: ids, states, the durable record a [`JobStore`](super::store::JobStore) keeps,
//! the result of a finished run, and the JSON documents the API shows for them.
//!
//! Input: a pipeline [`MeshOutput`](crate::pipeline::MeshOutput)'s report. Output: serde
//! types, stored as JSON and served as such. Non-finite numbers (a NaN statistic) become
//! `null`, so that every stored document reads back.

use crate::io::MeshFormat;
use crate::pipeline::{MeshOptions, MeshReport};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use utoipa::ToSchema;

/// A job id: a random UUID (version 4), never sequential.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct JobId(pub uuid::Uuid);

impl JobId {
    /// A fresh random id.
    pub fn random() -> JobId {
        JobId(uuid::Uuid::new_v4())
    }
}

impl fmt::Display for JobId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.hyphenated().fmt(f)
    }
}

impl FromStr for JobId {
    type Err = uuid::Error;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        uuid::Uuid::parse_str(s).map(JobId)
    }
}

/// Where a job is in its life: `queued → running → succeeded | failed | canceled`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    /// Accepted, waiting for a worker.
    Queued,
    /// A worker is meshing it.
    Running,
    /// Finished with a mesh.
    Succeeded,
    /// Finished without a mesh; `error` says why.
    Failed,
    /// Stopped on request.
    Canceled,
}

impl JobStatus {
    /// Every status, in life order.
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Canceled,
    ];

    /// The lower-case name used in the API and the store.
    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Canceled => "canceled",
        }
    }

    /// The status of a name, if it is one.
    pub fn parse(s: &str) -> Option<JobStatus> {
        JobStatus::ALL.into_iter().find(|st| st.as_str() == s)
    }

    /// Whether the job has reached a final state.
    pub fn is_finished(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Canceled
        )
    }
}

impl fmt::Display for JobStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a job failed: a stable machine-readable code and a sentence for people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobFailure {
    /// `pipeline`, `time_limit`, `result_too_large`, `interrupted`, `input`, `internal`.
    pub code: String,
    /// What happened.
    pub detail: String,
}

impl JobFailure {
    /// A failure with this code and detail.
    pub fn new(code: &str, detail: impl Into<String>) -> JobFailure {
        JobFailure {
            code: code.to_string(),
            detail: detail.into(),
        }
    }
}

/// The input of a job as stored: the skeleton file, the surface file, or both.
///
/// | sent | the mesher |
/// |---|---|
/// | skeleton | meshes the skeleton, fits the wall to its tube |
/// | surface | extracts the skeleton from the surface, fits the wall to the surface |
/// | skeleton + surface | meshes the skeleton, fits the wall to the surface |
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobInput {
    /// Skeleton format: `json`, `skel`, `cg` or `graph`; null when no skeleton was sent (the
    /// skeleton is extracted from the surface).
    pub format: Option<String>,
    /// The skeleton file name the client gave, if any.
    pub filename: Option<String>,
    /// Size of the skeleton file in bytes (0 without a skeleton).
    pub bytes: u64,
    /// Skeleton vertices after reading (0 without a skeleton).
    pub vertices: usize,
    /// Skeleton edges after reading (0 without a skeleton).
    pub edges: usize,
    /// Radius given to vertices whose file gives none.
    pub default_radius: Option<f64>,
    /// The surface file, when one was sent.
    pub surface: Option<SurfaceInput>,
}

impl JobInput {
    /// Whether the job's skeleton is extracted from its surface.
    pub fn extracts(&self) -> bool {
        self.format.is_none()
    }
}

/// A surface file sent with a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SurfaceInput {
    /// `off`, `obj`, `stl` or `ply`.
    pub format: String,
    /// The file name the client gave, if any.
    #[serde(default)]
    pub filename: Option<String>,
    /// Size in bytes.
    pub bytes: u64,
    /// Triangles after validation (polygons triangulated, degenerate triangles dropped).
    pub triangles: u64,
    /// Vertices after validation.
    #[serde(default)]
    pub vertices: u64,
}

/// One mesh file of a finished job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MeshFile {
    /// Format name, as accepted by `?format=`.
    pub format: String,
    /// Size in bytes.
    pub bytes: u64,
    /// SHA-256 of the content, lower-case hex (the download's `ETag`).
    pub sha256: String,
}

/// A fixed-bin histogram: `counts[i]` counts values in `[edges[i], edges[i+1])`, the last bin
/// closed. The edges are the same for every job, so dashboards can stack histograms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Histogram {
    /// Bin edges (one more than bins): −1 to 1 by 0.05.
    pub edges: Vec<f64>,
    /// Count per bin.
    pub counts: Vec<u64>,
}

/// Statistics of the per-hex scaled Jacobian (Verdict's definition).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ScaledJacobianStats {
    /// Minimum over the mesh; equals the minimum recomputed from the downloaded mesh.
    pub min: Option<f64>,
    /// Mean.
    pub mean: Option<f64>,
    /// First percentile.
    pub p01: Option<f64>,
    /// Fixed-bin histogram.
    pub histogram: Histogram,
}

/// A branching point (skeleton vertex of degree ≥ 3) and how it was connected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BranchingPoint {
    /// Vertex index in the resampled skeleton.
    pub vertex: u32,
    /// Position.
    pub position: [f64; 3],
    /// Number of incident branches.
    pub degree: usize,
    /// Construction: `sphere_partition`, `orange_slice` or `cube`.
    pub kind: String,
    /// The constructions that applied.
    pub candidates: Vec<String>,
    /// Branch directions that fall outside their quad.
    pub entry_points_outside: usize,
    /// Minimum scaled Jacobian of the hexes around this point.
    pub local_min_scaled_jacobian: Option<f64>,
}

/// The quality of a finished job's mesh: the body of `GET /v1/jobs/{id}/quality`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Quality {
    /// Hexes in the mesh.
    pub hex_count: usize,
    /// Vertices in the mesh.
    pub vertex_count: usize,
    /// Boundary quads in the mesh.
    pub boundary_quad_count: usize,
    /// Scaled-Jacobian statistics.
    pub scaled_jacobian: ScaledJacobianStats,
    /// Hexes with a scaled Jacobian ≤ 0.
    pub inverted_count: usize,
    /// Boundary quads whose outer side lies inside another hex: tubes that interpenetrate
    /// where branches meet at a small angle. Null in results stored before it was counted.
    #[serde(default)]
    pub self_overlap_faces: Option<usize>,
    /// The largest edge ratio of a hex (longest over shortest edge, Verdict's hex edge
    /// ratio): the aspect ratio. Null for an infinite ratio (an edge of no length).
    #[serde(default)]
    pub max_edge_ratio: Option<f64>,
    /// Every branching point.
    pub branching_points: Vec<BranchingPoint>,
    /// Quality after each pipeline stage that changes the geometry (coarse, subdivision,
    /// padding, fit, optimization), in order.
    #[serde(default)]
    pub stages: Vec<StageQuality>,
    /// Jobs with a surface: distances between the mesh boundary and the surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_distance: Option<SurfaceDistance>,
    /// Jobs whose skeleton was extracted from the surface: what the extraction found.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction: Option<Extraction>,
}

/// Distances between the mesh boundary and the input surface, sampled on both (a two-sided
/// Hausdorff distance and a mean distance), absolute and relative to the surface's
/// bounding-box diagonal, and where the farthest points are. The means are over fixed samples
/// (each boundary quad's corners, centre and four points of its bilinear patch; the surface's
/// vertices and triangle centroids); the maxima are refined from them, splitting the quads and
/// triangles that could hold a farther point, to 0.5 % of the distance. Null values stand for
/// infinities (an empty side).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SurfaceDistance {
    /// The larger of the two one-sided maxima.
    pub hausdorff: Option<f64>,
    /// The average of the two one-sided sample means.
    pub mean: Option<f64>,
    /// `hausdorff / bbox_diagonal`.
    pub hausdorff_relative: Option<f64>,
    /// `mean / bbox_diagonal`.
    pub mean_relative: Option<f64>,
    /// The diagonal of the surface's bounding box.
    pub bbox_diagonal: Option<f64>,
    /// The largest distance from a mesh-boundary sample to the surface.
    pub mesh_to_surface: Option<f64>,
    /// The largest distance from a surface sample to the mesh boundary.
    pub surface_to_mesh: Option<f64>,
    /// Where on the mesh boundary `mesh_to_surface` was found, `[x, y, z]`.
    pub mesh_to_surface_at: Option<[f64; 3]>,
    /// Where on the surface `surface_to_mesh` was found, `[x, y, z]`.
    pub surface_to_mesh_at: Option<[f64; 3]>,
}

impl SurfaceDistance {
    fn of(d: &crate::fit::SurfaceDistance) -> SurfaceDistance {
        SurfaceDistance {
            hausdorff: finite(d.hausdorff),
            mean: finite(d.mean),
            hausdorff_relative: finite(d.hausdorff_relative),
            mean_relative: finite(d.mean_relative),
            bbox_diagonal: finite(d.bbox_diagonal),
            mesh_to_surface: finite(d.mesh_to_surface),
            surface_to_mesh: finite(d.surface_to_mesh),
            mesh_to_surface_at: d.mesh_to_surface_at,
            surface_to_mesh_at: d.surface_to_mesh_at,
        }
    }
}

/// What the skeleton extraction (mean curvature flow) did and found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Extraction {
    /// Surface vertices the contraction started from (after decimation).
    pub decimated_vertices: usize,
    /// Contraction iterations.
    pub iterations: u32,
    /// Whether a stopping criterion was met before the iteration limit.
    pub converged: bool,
    /// Final area over initial area.
    pub area_ratio: Option<f64>,
    /// Vertices of the extracted skeleton (before resampling).
    pub skeleton_vertices: usize,
    /// Edges of the extracted skeleton.
    pub skeleton_edges: usize,
    /// Independent cycles.
    pub cycles: usize,
    /// Vertices of degree 1.
    pub extremities: usize,
    /// Vertices of degree ≥ 3.
    pub junctions: usize,
    /// Terminal branches dropped after cleaning, as a skeleton reader drops them (buried in
    /// a junction's ball, or beside a neighbour's tube); the counts above are after it.
    #[serde(default)]
    pub dropped_branches: usize,
}

impl Extraction {
    fn of(s: &crate::extract::ExtractStats) -> Extraction {
        Extraction {
            decimated_vertices: s.decimated_vertices,
            iterations: s.iterations,
            converged: s.converged,
            area_ratio: finite(s.area_ratio),
            skeleton_vertices: s.skeleton_vertices,
            skeleton_edges: s.skeleton_edges,
            cycles: s.cycles,
            extremities: s.extremities,
            junctions: s.junctions,
            dropped_branches: s.cleaning.dropped_branches,
        }
    }
}

/// The mesh quality after one pipeline stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StageQuality {
    /// Stage name.
    pub stage: String,
    /// Hexes after the stage.
    pub hex_count: usize,
    /// Minimum scaled Jacobian.
    pub min: Option<f64>,
    /// Mean scaled Jacobian.
    pub mean: Option<f64>,
    /// Hexes with a scaled Jacobian ≤ 0.
    pub inverted_count: usize,
    /// The largest edge ratio of a hex (longest over shortest edge). Null for an infinite
    /// ratio (an edge of no length).
    #[serde(default)]
    pub max_edge_ratio: Option<f64>,
}

/// Counts of the skeleton a job meshed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SkeletonCounts {
    /// Vertices after resampling.
    pub vertices: usize,
    /// Edges after resampling.
    pub edges: usize,
    /// Independent cycles.
    pub cycles: usize,
}

/// Wall-clock time of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StageTiming {
    /// Stage name (`extract` for surface jobs without a skeleton, `junctions`, `resample`,
    /// `connections`, `frames`, `chunks`, `untangle`, `subdivide`, `refine` when branches
    /// are refined locally, `pad`, `fit`, `optimize`, `quality`, `retry` when the first mesh
    /// kept inverted hexes or, for a skeleton job, a minimum below `options.retry_below`,
    /// `padding_retry` when a surface job padded first missed the distance bound by little,
    /// `pose_retry` when a job's mesh asked to be made again in its surface's or skeleton's
    /// canonical pose (`options.pose_retries`), `level_retry` when a surface job's mesh still
    /// missed the distance bound and was made again one subdivision level finer
    /// (`options.finer_level_max_hexes`), `write`).
    pub stage: String,
    /// Milliseconds.
    pub ms: f64,
}

/// What a successful run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    /// Mesh quality.
    pub quality: Quality,
    /// The resampled skeleton's counts.
    pub skeleton: SkeletonCounts,
    /// Per-stage timings, in order.
    pub timings_ms: Vec<StageTiming>,
    /// The mesh files, one per format.
    pub files: Vec<MeshFile>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl JobResult {
    /// The result of a pipeline report; `files` and the write timing are added by the caller.
    pub fn from_report(report: &MeshReport) -> JobResult {
        let q = &report.quality;
        JobResult {
            quality: Quality {
                hex_count: report.hex_count,
                vertex_count: report.vertex_count,
                boundary_quad_count: report.boundary_quad_count,
                scaled_jacobian: ScaledJacobianStats {
                    min: finite(q.min),
                    mean: finite(q.mean),
                    p01: finite(q.p01),
                    histogram: Histogram {
                        edges: q.histogram.edges.clone(),
                        counts: q.histogram.counts.clone(),
                    },
                },
                inverted_count: q.inverted_count,
                self_overlap_faces: Some(report.self_overlap_faces),
                max_edge_ratio: finite(report.max_edge_ratio),
                branching_points: report
                    .branching_points
                    .iter()
                    .map(|b| BranchingPoint {
                        vertex: b.vertex,
                        position: b.position,
                        degree: b.degree,
                        kind: b.kind.name().to_string(),
                        candidates: b.candidates.iter().map(|k| k.name().to_string()).collect(),
                        entry_points_outside: b.entry_points_outside,
                        local_min_scaled_jacobian: finite(b.local_min_scaled_jacobian),
                    })
                    .collect(),
                stages: report
                    .stage_quality
                    .iter()
                    .map(|q| StageQuality {
                        stage: q.stage.clone(),
                        hex_count: q.hex_count,
                        min: finite(q.min),
                        mean: finite(q.mean),
                        inverted_count: q.inverted_count,
                        max_edge_ratio: finite(q.max_edge_ratio),
                    })
                    .collect(),
                surface_distance: report.surface_distance.as_ref().map(SurfaceDistance::of),
                extraction: report.extraction.as_ref().map(Extraction::of),
            },
            skeleton: SkeletonCounts {
                vertices: report.skeleton_vertices,
                edges: report.skeleton_edges,
                cycles: report.skeleton_cycles,
            },
            timings_ms: report
                .timings_ms
                .iter()
                .map(|t| StageTiming {
                    stage: t.stage.clone(),
                    ms: t.ms,
                })
                .collect(),
            files: Vec::new(),
        }
    }

    /// The stored file of a format, if any.
    pub fn file(&self, format: MeshFormat) -> Option<&MeshFile> {
        self.files.iter().find(|f| f.format == format.name())
    }
}

/// A job as the store keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    /// The id.
    pub id: JobId,
    /// The owner: an API key's fingerprint, or empty when keys are off.
    pub owner: String,
    /// Where the job is.
    pub status: JobStatus,
    /// The stage running (or last run), if any.
    pub stage: Option<String>,
    /// Fraction done, 0 to 1.
    pub progress: f64,
    /// Runs started so far (more than one after a crash or a restart).
    pub attempts: u32,
    /// Unix milliseconds of acceptance.
    pub created_at: i64,
    /// Unix milliseconds of the (last) start.
    pub started_at: Option<i64>,
    /// Unix milliseconds of the end.
    pub finished_at: Option<i64>,
    /// A cancel was requested while running.
    pub cancel_requested: bool,
    /// The client's `Idempotency-Key`, if any.
    pub idempotency_key: Option<String>,
    /// SHA-256 of the normalized request, to compare idempotent retries.
    pub request_hash: String,
    /// Where to POST the final document.
    pub callback_url: Option<String>,
    /// Pipeline options.
    pub options: MeshOptions,
    /// What was sent.
    pub input: JobInput,
    /// Reader warnings (duplicate edges, isolated vertices, …) and service notes.
    pub warnings: Vec<String>,
    /// Why it failed.
    pub error: Option<JobFailure>,
    /// What it produced.
    pub result: Option<JobResult>,
}

/// Store file name of the skeleton input.
pub const INPUT_FILE: &str = "input";
/// Store file name of the surface input.
pub const SURFACE_FILE: &str = "surface";
/// Store file name of the skeleton a succeeded job was meshed from (JSON skeleton format).
pub const SKELETON_FILE: &str = "skeleton.json";

// The schema of what `Skeleton::to_json` writes (the route serves that text).
/// A skeleton in the JSON skeleton format (the body of `GET /v1/jobs/{id}/skeleton`, which
/// reads back as a job's `skeleton`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SkeletonDocument {
    /// Vertex positions `[x, y, z]`.
    pub vertices: Vec<[f64; 3]>,
    /// One radius per vertex.
    pub radii: Vec<f64>,
    /// Edges `[i, j]`, 0-based vertex indices.
    pub edges: Vec<[u32; 2]>,
}

/// Store file name of a mesh format.
pub fn mesh_file_name(format: MeshFormat) -> String {
    format!("mesh.{}", format.name())
}

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// RFC 3339 UTC time with milliseconds, like `2025-01-31T12:34:56.789Z`.
pub fn rfc3339(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let millis = ms.rem_euclid(1000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// Links from a job document to its resources.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobLinks {
    /// This job.
    #[serde(rename = "self")]
    pub self_: String,
    /// Cancel it (POST).
    pub cancel: String,
    /// Its quality (when succeeded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<String>,
    /// Its mesh in every format (when succeeded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mesh: Option<std::collections::BTreeMap<String, String>>,
    /// The skeleton it was meshed from (when succeeded).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<String>,
}

/// Short quality summary inside a job document.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct QualitySummary {
    /// Hexes in the mesh.
    pub hex_count: usize,
    /// Vertices in the mesh.
    pub vertex_count: usize,
    /// Minimum scaled Jacobian.
    pub min: Option<f64>,
    /// Mean scaled Jacobian.
    pub mean: Option<f64>,
    /// First percentile.
    pub p01: Option<f64>,
    /// Hexes with a scaled Jacobian ≤ 0.
    pub inverted_count: usize,
    /// Boundary quads inside another hex (see the quality document). Null in results
    /// stored before it was counted.
    pub self_overlap_faces: Option<usize>,
}

/// The job document: the body of `GET /v1/jobs/{id}` and of completion callbacks.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobDocument {
    /// Job id.
    pub id: String,
    /// Status.
    pub status: JobStatus,
    /// The stage running (or the last one run).
    pub stage: Option<String>,
    /// Fraction done, 0 to 1.
    pub progress: f64,
    /// Runs started (more than 1 after a restart).
    pub attempts: u32,
    /// Why it failed (status `failed`), else null.
    pub error: Option<JobFailure>,
    /// Acceptance time, RFC 3339.
    pub created_at: String,
    /// Start of the last run, RFC 3339.
    pub started_at: Option<String>,
    /// End, RFC 3339.
    pub finished_at: Option<String>,
    /// Per-stage timings of a finished run.
    pub timings_ms: Vec<StageTiming>,
    /// Quality summary, when succeeded.
    pub quality: Option<QualitySummary>,
    /// What was sent.
    pub input: JobInput,
    /// Pipeline options (the defaults filled in).
    #[schema(value_type = Object)]
    pub options: serde_json::Value,
    /// Reader warnings and service notes.
    pub warnings: Vec<String>,
    /// Links.
    pub links: JobLinks,
}

impl JobDocument {
    /// The document of a record.
    pub fn of(job: &JobRecord) -> JobDocument {
        let base = format!("/v1/jobs/{}", job.id);
        let succeeded = job.status == JobStatus::Succeeded && job.result.is_some();
        JobDocument {
            id: job.id.to_string(),
            status: job.status,
            stage: job.stage.clone(),
            progress: job.progress,
            attempts: job.attempts,
            error: job.error.clone(),
            created_at: rfc3339(job.created_at),
            started_at: job.started_at.map(rfc3339),
            finished_at: job.finished_at.map(rfc3339),
            timings_ms: job
                .result
                .as_ref()
                .map(|r| r.timings_ms.clone())
                .unwrap_or_default(),
            quality: job.result.as_ref().map(|r| QualitySummary {
                hex_count: r.quality.hex_count,
                vertex_count: r.quality.vertex_count,
                min: r.quality.scaled_jacobian.min,
                mean: r.quality.scaled_jacobian.mean,
                p01: r.quality.scaled_jacobian.p01,
                inverted_count: r.quality.inverted_count,
                self_overlap_faces: r.quality.self_overlap_faces,
            }),
            input: job.input.clone(),
            options: serde_json::to_value(&job.options).unwrap_or(serde_json::Value::Null),
            warnings: job.warnings.clone(),
            links: JobLinks {
                cancel: format!("{base}/cancel"),
                quality: succeeded.then(|| format!("{base}/quality")),
                skeleton: succeeded.then(|| format!("{base}/skeleton")),
                mesh: succeeded.then(|| {
                    MeshFormat::ALL
                        .iter()
                        .map(|f| (f.name().to_string(), format!("{base}/mesh?format={f}")))
                        .collect()
                }),
                self_: base,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_formats_known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(951_782_400_123), "2000-02-29T00:00:00.123Z");
        assert_eq!(rfc3339(1_735_689_599_999), "2024-12-31T23:59:59.999Z");
    }

    #[test]
    fn inputs_stored_before_surface_jobs_read_back() {
        let old = r#"{"format": "json", "filename": null, "bytes": 10, "vertices": 2,
            "edges": 1, "default_radius": null,
            "surface": {"format": "obj", "bytes": 40, "triangles": 1}}"#;
        let input: JobInput = serde_json::from_str(old).unwrap();
        assert_eq!(input.format.as_deref(), Some("json"));
        assert!(!input.extracts());
        let s = input.surface.unwrap();
        assert_eq!((s.triangles, s.vertices, s.filename), (1, 0, None));
        let q = r#"{"hex_count": 1, "vertex_count": 8, "boundary_quad_count": 6,
            "scaled_jacobian": {"min": 1.0, "mean": 1.0, "p01": 1.0,
                "histogram": {"edges": [], "counts": []}},
            "inverted_count": 0, "branching_points": []}"#;
        let q: Quality = serde_json::from_str(q).unwrap();
        assert!(q.surface_distance.is_none() && q.extraction.is_none());
        assert_eq!(q.self_overlap_faces, None, "not counted then");
        assert!(
            !serde_json::to_string(&q)
                .unwrap()
                .contains("surface_distance")
        );
    }

    #[test]
    fn status_names_round_trip() {
        for s in JobStatus::ALL {
            assert_eq!(JobStatus::parse(s.as_str()), Some(s));
        }
        assert_eq!(JobStatus::parse("done"), None);
    }
}
