//! Job routes: create (JSON or multipart), read (with ETag / 304), list, cancel, delete.
//!
//! A submission is read and validated before it is accepted: the skeleton and the surface go
//! through the same readers as the CLI, so a malformed one gets a 422 with the reader's message
//! (line, JSON index, face or vertex index). Only then does it take a place in the queue, get
//! its input stored and its record inserted, and answer 202.

use super::{cache_headers, etag_matches, load_job, retry_after};
use crate::pipeline::{MeshOptions, hex_count_estimate, named_branches};
use crate::service::auth::Owner;
use crate::service::config::Limits;
use crate::service::error::{ApiError, Problem};
use crate::service::job::{
    INPUT_FILE, JobDocument, JobId, JobInput, JobRecord, JobStatus, SURFACE_FILE, SurfaceInput,
    now_ms,
};
use crate::service::queue::{ReserveError, StopReason, hex};
use crate::service::state::AppState;
use crate::service::store::{CancelOutcome, Inserted, ListQuery};
use crate::service::surface::{SurfaceRefusal, read_upload, surface_format};
use crate::skeleton::{
    ReadOptions, Skeleton, SkeletonFormat, parse_skeleton, resampled_vertex_estimate,
};
use crate::surface::SurfaceFormat;
use axum::extract::{FromRequest, Multipart, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use utoipa::{IntoParams, ToSchema};

/// The JSON body of `POST /v1/jobs`.
#[derive(Debug, ToSchema)]
#[allow(dead_code)] // documents the body; parsing goes through `JsonBody`
pub struct CreateJobRequest {
    /// The skeleton, in the JSON skeleton format.
    skeleton: SkeletonJson,
    /// Pipeline options; every field is optional and defaults as in `tubehex mesh`.
    #[schema(value_type = Option<Object>)]
    options: Option<serde_json::Value>,
    /// Where to POST the final job document (http or https).
    callback_url: Option<String>,
    /// Radius of vertices that have none (when `radii` and `radius` are absent).
    #[schema(exclusive_minimum = 0)]
    default_radius: Option<f64>,
}

/// The JSON skeleton format.
#[derive(Debug, ToSchema)]
#[allow(dead_code)]
pub struct SkeletonJson {
    /// Vertex positions `[x, y, z]`.
    #[schema(min_items = 2)]
    vertices: Vec<[f64; 3]>,
    /// One radius per vertex, each > 0.
    radii: Option<Vec<f64>>,
    /// One radius for every vertex (when `radii` is absent).
    #[schema(exclusive_minimum = 0)]
    radius: Option<f64>,
    /// Edges `[i, j]`, 0-based vertex indices.
    #[schema(min_items = 1)]
    edges: Vec<[u32; 2]>,
}

/// The multipart body of `POST /v1/jobs`: a `skeleton` part, a `surface` part, or both (at
/// least one).
///
/// - `skeleton` alone: the skeleton is meshed and the wall fitted to its tube;
/// - `surface` alone: the skeleton is extracted from the surface (mean curvature flow; the
///   stage `extract`), then meshed, and the wall fitted to the surface;
/// - both: the skeleton is meshed and the wall fitted to the surface.
///
/// With a surface, the quality report adds `surface_distance` (mesh boundary to surface), and
/// `GET /v1/jobs/{id}/skeleton` returns the skeleton the mesh was built from.
#[derive(Debug, ToSchema)]
#[allow(dead_code)]
pub struct CreateJobForm {
    /// The skeleton file: `.json`, `.skel`, `.cg`/`.cgr` or `.graph` (by file name, else by
    /// content).
    #[schema(value_type = Option<String>, format = Binary)]
    skeleton: Option<Vec<u8>>,
    /// A closed, manifold triangle surface bounding the shape: `.off`, `.obj`, `.stl` (ASCII or
    /// binary) or `.ply` (ASCII or binary), by file name, else by content. Read and validated
    /// at acceptance (422 with the reader's located message when malformed); polygons are
    /// triangulated; at most the service's triangle limit (413).
    #[schema(value_type = Option<String>, format = Binary)]
    surface: Option<Vec<u8>>,
    /// Surface format, overriding the file name: `off`, `obj`, `stl`, `ply`.
    surface_format: Option<String>,
    /// Pipeline options as JSON text.
    options: Option<String>,
    /// Completion callback URL.
    callback_url: Option<String>,
    /// Radius of vertices that have none.
    default_radius: Option<f64>,
    /// Skeleton format, overriding the file name: `json`, `skel`, `cg`, `graph`.
    skeleton_format: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonBody<'a> {
    #[serde(borrow)]
    skeleton: &'a serde_json::value::RawValue,
    #[serde(default, borrow)]
    options: Option<&'a serde_json::value::RawValue>,
    #[serde(default)]
    callback_url: Option<String>,
    #[serde(default)]
    default_radius: Option<f64>,
}

struct Upload {
    bytes: Bytes,
    filename: Option<String>,
}

/// A submission, read but not yet validated: a skeleton, a surface, or both.
struct Submission {
    skeleton: Option<(Upload, SkeletonFormat)>,
    options: MeshOptions,
    callback_url: Option<String>,
    default_radius: Option<f64>,
    surface: Option<Upload>,
    /// The surface format the client named, if any.
    surface_format: Option<SurfaceFormat>,
}

/// What validation learned.
struct Checked {
    vertices: usize,
    edges: usize,
    warnings: Vec<String>,
    surface: Option<SurfaceInput>,
}

/// Most optimizer sweeps of each kind a job may ask for (the job time limit is only checked
/// between stages).
const MAX_SWEEPS: usize = 1000;
/// Most surface vertices the skeleton extraction may keep (its linear solves grow with them).
const MAX_EXTRACTION_VERTICES: usize = 50_000;
/// Most contraction iterations of the skeleton extraction.
const MAX_EXTRACTION_ITERATIONS: u32 = 1000;

fn parse_options(text: &str) -> Result<MeshOptions, ApiError> {
    let opts: MeshOptions =
        serde_json::from_str(text).map_err(|e| ApiError::Unprocessable(format!("options: {e}")))?;
    // The pipeline's range rules first, then what this shared machine allows.
    opts.check()
        .map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let o = &opts.optimization;
    for (what, v) in [
        ("untangle_sweeps", o.untangle_sweeps),
        ("quality_sweeps", o.quality_sweeps),
        ("polish_sweeps", o.polish_sweeps),
        ("finish_sweeps", o.finish_sweeps),
        ("refinish_sweeps", o.refinish_sweeps),
    ] {
        if v > MAX_SWEEPS {
            return Err(ApiError::Unprocessable(format!(
                "options.optimization.{what} = {v}: at most {MAX_SWEEPS}"
            )));
        }
    }
    let x = &opts.extraction;
    if x.target_vertices > MAX_EXTRACTION_VERTICES {
        return Err(ApiError::Unprocessable(format!(
            "options.extraction.target_vertices = {}: at most {MAX_EXTRACTION_VERTICES}",
            x.target_vertices
        )));
    }
    if x.max_iterations > MAX_EXTRACTION_ITERATIONS {
        return Err(ApiError::Unprocessable(format!(
            "options.extraction.max_iterations = {}: at most {MAX_EXTRACTION_ITERATIONS}",
            x.max_iterations
        )));
    }
    if x.smoothing_iterations > MAX_SWEEPS as u32 {
        return Err(ApiError::Unprocessable(format!(
            "options.extraction.smoothing_iterations = {}: at most {MAX_SWEEPS}",
            x.smoothing_iterations
        )));
    }
    Ok(opts)
}

fn parse_callback(url: Option<String>) -> Result<Option<String>, ApiError> {
    let Some(url) = url.filter(|u| !u.is_empty()) else {
        return Ok(None);
    };
    let parsed = reqwest::Url::parse(&url)
        .map_err(|e| ApiError::Unprocessable(format!("callback_url '{url}': {e}")))?;
    if !matches!(parsed.scheme(), "http" | "https") || parsed.host().is_none() {
        return Err(ApiError::Unprocessable(format!(
            "callback_url '{url}': must be an http or https URL with a host"
        )));
    }
    Ok(Some(url))
}

fn parse_radius(text: &str) -> Result<f64, ApiError> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| ApiError::Unprocessable(format!("default_radius: '{text}' is not a number")))
}

fn rejection(status: StatusCode, text: String) -> ApiError {
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::TooLarge("the request body is larger than this service accepts".into())
    } else {
        ApiError::BadRequest(text)
    }
}

async fn read_json(state: &AppState, req: Request) -> Result<Submission, ApiError> {
    let body = Bytes::from_request(req, state)
        .await
        .map_err(|e| rejection(e.status(), e.body_text()))?;
    let parsed: JsonBody<'_> = serde_json::from_slice(&body).map_err(|e| {
        if e.is_data() {
            ApiError::Unprocessable(format!("request body: {e}"))
        } else {
            // Point at the usual culprit: JSON has no NaN or infinities.
            let text = String::from_utf8_lossy(&body);
            let hint = if ["NaN", "Infinity", "inf"].iter().any(|t| text.contains(t)) {
                " (JSON numbers must be finite: it has no NaN or Infinity)"
            } else {
                ""
            };
            ApiError::BadRequest(format!("the request body is not valid JSON: {e}{hint}"))
        }
    })?;
    let options = match parsed.options {
        Some(raw) => parse_options(raw.get())?,
        None => MeshOptions::DEFAULT,
    };
    Ok(Submission {
        skeleton: Some((
            Upload {
                bytes: Bytes::copy_from_slice(parsed.skeleton.get().as_bytes()),
                filename: None,
            },
            SkeletonFormat::Json,
        )),
        options,
        callback_url: parse_callback(parsed.callback_url)?,
        default_radius: parsed.default_radius,
        surface: None,
        surface_format: None,
    })
}

async fn read_multipart(state: &AppState, req: Request) -> Result<Submission, ApiError> {
    let mut form = Multipart::from_request(req, state)
        .await
        .map_err(|e| rejection(e.status(), e.body_text()))?;
    let mut skeleton = None;
    let mut surface = None;
    let mut options = MeshOptions::DEFAULT;
    let mut callback_url = None;
    let mut default_radius = None;
    let mut format_name = None;
    let mut surface_format_name = None;
    let text = |b: Bytes, name: &str| {
        String::from_utf8(b.to_vec())
            .map_err(|_| ApiError::Unprocessable(format!("part '{name}' is not UTF-8 text")))
    };
    while let Some(field) = form
        .next_field()
        .await
        .map_err(|e| rejection(e.status(), e.body_text()))?
    {
        let name = field.name().unwrap_or("").to_string();
        let filename = field.file_name().map(str::to_string);
        let bytes = field
            .bytes()
            .await
            .map_err(|e| rejection(e.status(), e.body_text()))?;
        match name.as_str() {
            "skeleton" => skeleton = Some(Upload { bytes, filename }),
            "surface" => surface = Some(Upload { bytes, filename }),
            "options" => options = parse_options(&text(bytes, "options")?)?,
            "callback_url" => callback_url = Some(text(bytes, "callback_url")?),
            "default_radius" => {
                default_radius = Some(parse_radius(&text(bytes, "default_radius")?)?)
            }
            "skeleton_format" => format_name = Some(text(bytes, "skeleton_format")?),
            "surface_format" => surface_format_name = Some(text(bytes, "surface_format")?),
            other => {
                return Err(ApiError::Unprocessable(format!(
                    "unknown part '{other}' (expected skeleton, surface, options, callback_url, \
                     default_radius, skeleton_format, surface_format)"
                )));
            }
        }
    }
    if skeleton.is_none() && surface.is_none() {
        return Err(ApiError::Unprocessable(
            "the form has neither a 'skeleton' nor a 'surface' part (send either or both)".into(),
        ));
    }
    let skeleton = match skeleton {
        None if format_name.is_some() => {
            return Err(ApiError::Unprocessable(
                "the form has a 'skeleton_format' part but no 'skeleton' part".into(),
            ));
        }
        None => None,
        Some(skeleton) => {
            let format = match format_name {
                Some(name) => name
                    .trim()
                    .parse::<SkeletonFormat>()
                    .map_err(|e| ApiError::Unprocessable(e.to_string()))?,
                None => skeleton
                    .filename
                    .as_deref()
                    .and_then(|n| SkeletonFormat::from_extension(std::path::Path::new(n)))
                    .unwrap_or_else(|| SkeletonFormat::sniff(&skeleton.bytes)),
            };
            Some((skeleton, format))
        }
    };
    let surface_format = match surface_format_name {
        Some(name) => Some(
            name.trim()
                .parse::<SurfaceFormat>()
                .map_err(|e| ApiError::Unprocessable(format!("surface_format: {e}")))?,
        ),
        None => None,
    };
    Ok(Submission {
        skeleton,
        options,
        callback_url: parse_callback(callback_url)?,
        default_radius,
        surface,
        surface_format,
    })
}

fn validate(sub: &Submission, limits: &Limits) -> Result<Checked, ApiError> {
    let mut notes = Vec::new();
    let (mut vertices, mut edges) = (0, 0);
    if let Some((upload, format)) = &sub.skeleton {
        let (v, e, warnings) = validate_skeleton(sub, upload, *format, limits)?;
        (vertices, edges) = (v, e);
        notes.extend(warnings);
    }
    let surface = match &sub.surface {
        None => None,
        Some(up) => {
            let format = surface_format(&up.bytes, up.filename.as_deref(), sub.surface_format)
                .map_err(|source| ApiError::InvalidSurface { source })?;
            let checked = read_upload(&up.bytes, format, limits.max_surface_triangles).map_err(
                |e| match e {
                    SurfaceRefusal::Invalid(source) => ApiError::InvalidSurface { source },
                    SurfaceRefusal::TooLarge { triangles, limit } => ApiError::TooLarge(format!(
                        "the surface has {triangles} triangles, more than the limit of {limit}"
                    )),
                },
            )?;
            notes.extend(checked.warnings.iter().map(|w| format!("surface: {w}")));
            Some(SurfaceInput {
                format: checked.format.name().to_string(),
                filename: up.filename.clone(),
                bytes: up.bytes.len() as u64,
                triangles: checked.surface.triangles.len() as u64,
                vertices: checked.surface.positions.len() as u64,
            })
        }
    };
    Ok(Checked {
        vertices,
        edges,
        warnings: notes,
        surface,
    })
}

/// Reads the skeleton and checks the size limits; returns its vertex and edge counts and the
/// reader's warnings.
fn validate_skeleton(
    sub: &Submission,
    upload: &Upload,
    format: SkeletonFormat,
    limits: &Limits,
) -> Result<(usize, usize, Vec<String>), ApiError> {
    let read = ReadOptions {
        default_radius: sub.default_radius,
    };
    let (skeleton, warnings) = parse_skeleton(&upload.bytes, format, &read)
        .map_err(|source| ApiError::InvalidSkeleton { source })?;
    let vertices = skeleton.positions.len();
    if vertices > limits.max_vertices {
        return Err(ApiError::TooLarge(format!(
            "the skeleton has {vertices} vertices, more than the limit of {}",
            limits.max_vertices
        )));
    }
    let skeleton_vertices = if sub.options.resample {
        let estimate = resampled_vertex_estimate(&skeleton, &sub.options.resampling);
        if estimate > limits.max_vertices as f64 {
            return Err(ApiError::TooLarge(format!(
                "with options.resampling.sampling = {}, the resampled skeleton would have about \
                 {estimate:.0} vertices, more than the limit of {}; use a larger sampling",
                sub.options.resampling.sampling, limits.max_vertices
            )));
        }
        estimate
    } else {
        vertices as f64
    };
    let refined_share = refined_share(&skeleton, &sub.options)?;
    // A skeleton given with a surface is meshed with the surface job's options.
    let options = match &sub.surface {
        Some(_) => sub.options.for_surface_job(),
        None => sub.options.clone(),
    };
    let hexes = hex_count_estimate(skeleton_vertices, refined_share, &options);
    if hexes > limits.max_hexes as f64 {
        return Err(ApiError::TooLarge(format!(
            "the mesh would have about {hexes:.0} hexes, more than the limit of {}; use fewer \
             options.subdivision_levels or a larger options.resampling.sampling",
            limits.max_hexes
        )));
    }
    Ok((
        vertices,
        skeleton.edges.len(),
        warnings.iter().map(|w| w.to_string()).collect(),
    ))
}

/// The share of the skeleton's edges that the local refinement may split: all of them when
/// `max_hex_size` is on (any branch may be wide), else those of the branches it names, which
/// must exist.
fn refined_share(skeleton: &Skeleton, opts: &MeshOptions) -> Result<f64, ApiError> {
    let local = &opts.local_refinement;
    if local.max_hex_size > 0.0 {
        return Ok(1.0);
    }
    if local.branches.is_empty() {
        return Ok(0.0);
    }
    let (list, wanted) = named_branches(skeleton, &local.branches)
        .map_err(|e| ApiError::Unprocessable(format!("options.{e}")))?;
    let edges: usize = list
        .iter()
        .zip(wanted)
        .filter(|(_, w)| *w)
        .map(|(b, _)| b.edges.len())
        .sum();
    Ok(edges as f64 / skeleton.edges.len().max(1) as f64)
}

/// SHA-256 of the normalized submission: what an idempotent retry must repeat.
fn request_hash(sub: &Submission) -> String {
    let mut h = Sha256::new();
    let mut field = |name: &str, bytes: &[u8]| {
        h.update(name.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    match &sub.skeleton {
        Some((upload, format)) => {
            field("format", format.name().as_bytes());
            field("skeleton", &upload.bytes);
        }
        None => {
            field("format", b"");
            field("skeleton", b"");
        }
    }
    field(
        "options",
        serde_json::to_string(&sub.options)
            .unwrap_or_default()
            .as_bytes(),
    );
    field(
        "callback",
        sub.callback_url.as_deref().unwrap_or("").as_bytes(),
    );
    field(
        "radius",
        sub.default_radius
            .map(f64::to_bits)
            .unwrap_or(0)
            .to_le_bytes()
            .as_slice(),
    );
    if let Some(s) = &sub.surface {
        field("surface", &s.bytes);
        if let Some(name) = s.filename.as_deref() {
            field("surface_name", name.as_bytes());
        }
    }
    if let Some(f) = sub.surface_format {
        field("surface_format", f.name().as_bytes());
    }
    hex(&h.finalize())
}

fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let key = v
        .to_str()
        .ok()
        .map(|s| s.trim().trim_matches('"'))
        .filter(|s| !s.is_empty() && s.len() <= 255)
        .ok_or_else(|| {
            ApiError::BadRequest("Idempotency-Key must be 1 to 255 visible ASCII characters".into())
        })?;
    Ok(Some(key.to_string()))
}

fn accepted(job: &JobRecord, replayed: bool) -> Response {
    let mut resp = (StatusCode::ACCEPTED, axum::Json(JobDocument::of(job))).into_response();
    let h = resp.headers_mut();
    if let Ok(loc) = HeaderValue::from_str(&format!("/v1/jobs/{}", job.id)) {
        h.insert(header::LOCATION, loc);
    }
    if !job.status.is_finished() {
        h.insert(header::RETRY_AFTER, retry_after());
    }
    if replayed {
        h.insert("idempotent-replayed", HeaderValue::from_static("true"));
    }
    resp
}

fn replay(job: JobRecord, hash: &str) -> Result<Response, ApiError> {
    if job.request_hash == hash {
        Ok(accepted(&job, true))
    } else {
        Err(ApiError::IdempotencyMismatch(job.id.to_string()))
    }
}

/// Submits a job.
#[utoipa::path(
    post,
    path = "/v1/jobs",
    tag = "jobs",
    operation_id = "create_job",
    params(("Idempotency-Key" = Option<String>, Header,
        description = "Same key and same request: the same job (replayed); same key, another request: 422")),
    request_body(
        description = "A skeleton as JSON, or a multipart form with a skeleton file, a surface \
            file (the skeleton is then extracted from it), or both (the wall is then fitted to \
            the surface)",
        content(
            (CreateJobRequest = "application/json"),
            (CreateJobForm = "multipart/form-data")
        )
    ),
    responses(
        (status = 202, description = "Accepted and queued", body = JobDocument,
            headers(("Location" = String, description = "The job's URL"),
                    ("Retry-After" = u32, description = "Seconds before the first poll"))),
        (status = 400, description = "The body does not parse", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Over a size limit", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Neither JSON nor multipart", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid skeleton, surface or options, or an Idempotency-Key reused for another request", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The queue is full or the service is stopping", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u32, description = "Seconds to wait"))),
    ),
    security((), ("bearer" = []))
)]
pub async fn create_job(
    State(state): State<AppState>,
    owner: Owner,
    headers: HeaderMap,
    req: Request,
) -> Result<Response, ApiError> {
    if state.is_shutting_down() {
        return Err(ApiError::ShuttingDown);
    }
    let key = idempotency_key(&headers)?;
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    let sub = if content_type.starts_with("application/json") {
        read_json(&state, req).await?
    } else if content_type.starts_with("multipart/form-data") {
        read_multipart(&state, req).await?
    } else {
        return Err(ApiError::UnsupportedMediaType(format!(
            "send application/json or multipart/form-data, not '{}'",
            if content_type.is_empty() {
                "no Content-Type"
            } else {
                &content_type
            }
        )));
    };
    if let Some(url) = &sub.callback_url {
        let parsed = reqwest::Url::parse(url)
            .map_err(|e| ApiError::Unprocessable(format!("callback_url '{url}': {e}")))?;
        super::super::callback::check_target(&parsed, &state.config.callbacks)
            .map_err(|why| ApiError::Unprocessable(format!("callback_url '{url}': {why}")))?;
    }
    let limits = state.config.limits.clone();
    let (sub, checked) = tokio::task::spawn_blocking(move || {
        let checked = validate(&sub, &limits);
        (sub, checked)
    })
    .await
    .map_err(|e| ApiError::Internal(format!("validation task: {e}")))?;
    let checked = checked?;
    let hash = request_hash(&sub);
    if let Some(key) = &key
        && let Some(existing) = state
            .store
            .find_by_key(owner.0.clone(), key.clone())
            .await?
    {
        return replay(existing, &hash);
    }
    let reservation = state.queue.reserve().map_err(|e| match e {
        ReserveError::Full { capacity } => {
            metrics::counter!("tubehex_jobs_rejected_total", "reason" => "queue_full").increment(1);
            ApiError::QueueFull { capacity }
        }
        ReserveError::Closed => ApiError::ShuttingDown,
    })?;
    let id = JobId::random();
    if let Some((upload, _)) = &sub.skeleton {
        state
            .store
            .put_file(id, INPUT_FILE.into(), upload.bytes.clone())
            .await?;
    }
    if let Some(s) = &sub.surface {
        state
            .store
            .put_file(id, SURFACE_FILE.into(), s.bytes.clone())
            .await?;
    }
    let record = JobRecord {
        id,
        owner: owner.0,
        status: JobStatus::Queued,
        stage: None,
        progress: 0.0,
        attempts: 0,
        created_at: now_ms(),
        started_at: None,
        finished_at: None,
        cancel_requested: false,
        idempotency_key: key,
        request_hash: hash.clone(),
        callback_url: sub.callback_url,
        options: sub.options,
        input: JobInput {
            format: sub.skeleton.as_ref().map(|(_, f)| f.name().to_string()),
            filename: sub.skeleton.as_ref().and_then(|(u, _)| u.filename.clone()),
            bytes: sub
                .skeleton
                .as_ref()
                .map_or(0, |(u, _)| u.bytes.len() as u64),
            vertices: checked.vertices,
            edges: checked.edges,
            default_radius: sub.default_radius,
            surface: checked.surface,
        },
        warnings: checked.warnings,
        error: None,
        result: None,
    };
    match state.store.insert(record).await? {
        Inserted::New(job) => {
            reservation.commit(job.id);
            metrics::counter!("tubehex_jobs_accepted_total").increment(1);
            tracing::info!(
                job = %job.id,
                vertices = job.input.vertices,
                surface_triangles = job.input.surface.as_ref().map_or(0, |s| s.triangles),
                "job accepted"
            );
            Ok(accepted(&job, false))
        }
        Inserted::Existing(job) => {
            // A concurrent request with the same key won; drop our files.
            drop(reservation);
            let _ = state.store.delete(id).await;
            replay(job, &hash)
        }
    }
}

/// A job's status, progress, timings and quality summary.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    operation_id = "get_job",
    params(("id" = String, Path, description = "Job id"),
           ("If-None-Match" = Option<String>, Header, description = "An ETag from a previous answer")),
    responses(
        (status = 200, description = "The job", body = JobDocument,
            headers(("ETag" = String, description = "Weak validator of this document"),
                    ("Retry-After" = u32, description = "Seconds before the next poll, while not finished"))),
        (status = 304, description = "Unchanged since the ETag given"),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (for this key)", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn get_job(
    State(state): State<AppState>,
    owner: Owner,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let job = load_job(&state, &owner, &id).await?;
    let body = serde_json::to_vec(&JobDocument::of(&job))
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let etag = format!("W/\"{}\"", hex(&Sha256::digest(&body)[..12]));
    let finished = job.status.is_finished();
    if etag_matches(&headers, &etag) {
        let mut resp = StatusCode::NOT_MODIFIED.into_response();
        cache_headers(resp.headers_mut(), &etag, finished);
        return Ok(resp);
    }
    let mut resp = (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        body,
    )
        .into_response();
    cache_headers(resp.headers_mut(), &etag, finished);
    Ok(resp)
}

/// Query of `GET /v1/jobs`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Only jobs in this status.
    #[param(value_type = Option<JobStatus>)]
    status: Option<String>,
    /// Page size, 1 to 100 (default 20).
    #[param(minimum = 1, maximum = 100)]
    limit: Option<usize>,
    /// `next_cursor` of the previous page.
    cursor: Option<String>,
}

/// A page of jobs.
#[derive(Debug, serde::Serialize, ToSchema)]
pub struct ListJobsResponse {
    /// Jobs, newest first.
    jobs: Vec<JobDocument>,
    /// Pass as `cursor` for the next page; null on the last page.
    next_cursor: Option<String>,
}

/// Lists the caller's jobs, newest first.
#[utoipa::path(
    get,
    path = "/v1/jobs",
    tag = "jobs",
    operation_id = "list_jobs",
    params(ListParams),
    responses(
        (status = 200, description = "A page of jobs", body = ListJobsResponse),
        (status = 400, description = "Bad status, limit or cursor", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn list_jobs(
    State(state): State<AppState>,
    owner: Owner,
    Query(params): Query<ListParams>,
) -> Result<axum::Json<ListJobsResponse>, ApiError> {
    let status = match params.status.as_deref() {
        None | Some("") => None,
        Some(s) => Some(JobStatus::parse(s).ok_or_else(|| {
            ApiError::BadQuery(format!(
                "status '{s}': expected queued, running, succeeded, failed or canceled"
            ))
        })?),
    };
    let limit = params.limit.unwrap_or(20);
    if !(1..=100).contains(&limit) {
        return Err(ApiError::BadQuery(format!(
            "limit {limit}: must be between 1 and 100"
        )));
    }
    let page = state
        .store
        .list(ListQuery {
            owner: owner.0,
            status,
            limit,
            cursor: params.cursor.filter(|c| !c.is_empty()),
        })
        .await?;
    Ok(axum::Json(ListJobsResponse {
        jobs: page.jobs.iter().map(JobDocument::of).collect(),
        next_cursor: page.next_cursor,
    }))
}

/// Cancels a queued or running job (a running one stops at its next check).
#[utoipa::path(
    post,
    path = "/v1/jobs/{id}/cancel",
    tag = "jobs",
    operation_id = "cancel_job",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 202, description = "Canceled, or cancel requested (running)", body = JobDocument),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (for this key)", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has already finished", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn cancel_job(
    State(state): State<AppState>,
    owner: Owner,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = load_job(&state, &owner, &id).await?;
    match state.store.cancel(job.id).await? {
        CancelOutcome::Canceled(job) => {
            state.queue.remove(job.id);
            metrics::counter!("tubehex_jobs_finished_total", "status" => "canceled").increment(1);
            Ok((StatusCode::ACCEPTED, axum::Json(JobDocument::of(&job))).into_response())
        }
        CancelOutcome::Requested(job) => {
            state.queue.stop(job.id, StopReason::Canceled);
            Ok((StatusCode::ACCEPTED, axum::Json(JobDocument::of(&job))).into_response())
        }
        CancelOutcome::Finished(job) => Err(ApiError::Conflict(format!(
            "job {} has already {}",
            job.id,
            match job.status {
                JobStatus::Canceled => "been canceled",
                JobStatus::Failed => "failed",
                _ => "succeeded",
            }
        ))),
        CancelOutcome::NotFound => Err(ApiError::JobNotFound(id)),
    }
}

/// Deletes a job and its files (a running one is stopped first).
#[utoipa::path(
    delete,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    operation_id = "delete_job",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (for this key)", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn delete_job(
    State(state): State<AppState>,
    owner: Owner,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let job = load_job(&state, &owner, &id).await?;
    state.queue.remove(job.id);
    state.queue.stop(job.id, StopReason::Deleted);
    if state.store.delete(job.id).await? {
        tracing::info!(job = %job.id, "job deleted");
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::JobNotFound(id))
    }
}
