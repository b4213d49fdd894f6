//! Results of finished jobs: the quality report, the mesh files and the skeleton meshed.

use super::{cache_headers, etag_matches, load_job, retry_after};
use crate::io::MeshFormat;
use crate::service::auth::Owner;
use crate::service::error::{ApiError, Problem};
use crate::service::job::{
    INPUT_FILE, JobRecord, JobResult, JobStatus, Quality, SKELETON_FILE, SkeletonDocument,
    mesh_file_name,
};
use crate::service::state::AppState;
use crate::skeleton::{ReadOptions, SkeletonFormat, parse_skeleton};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use tokio::io::AsyncReadExt;
use utoipa::IntoParams;

/// The result of a job, or 409 saying why there is none (yet).
fn result_of(job: &JobRecord) -> Result<&JobResult, ApiError> {
    match (job.status, &job.result) {
        (JobStatus::Succeeded, Some(r)) => Ok(r),
        (JobStatus::Succeeded, None) => Err(ApiError::Internal(format!(
            "job {} succeeded without a result",
            job.id
        ))),
        (JobStatus::Failed, _) => Err(ApiError::Conflict(format!(
            "job {} failed ({}), so it has no mesh",
            job.id,
            job.error
                .as_ref()
                .map_or("no detail", |e| e.detail.as_str())
        ))),
        (JobStatus::Canceled, _) => Err(ApiError::Conflict(format!(
            "job {} was canceled, so it has no mesh",
            job.id
        ))),
        (status, _) => Err(ApiError::Conflict(format!(
            "job {} is {status}; its results are available once it has succeeded",
            job.id
        ))),
    }
}

fn unfinished(err: ApiError, job: &JobRecord) -> Response {
    let mut resp = err.into_response();
    if !job.status.is_finished() {
        resp.headers_mut()
            .insert(header::RETRY_AFTER, retry_after());
    }
    resp
}

/// The quality of a finished job's mesh: scaled-Jacobian statistics with a fixed-bin
/// histogram, inversions, branching points; for jobs with a surface, the distances between the
/// mesh boundary and the surface (and what the skeleton extraction found, when it ran).
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/quality",
    tag = "meshes",
    operation_id = "get_quality",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The quality report", body = Quality),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (for this key)", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has not succeeded (Retry-After while it may)", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn get_quality(
    State(state): State<AppState>,
    owner: Owner,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = load_job(&state, &owner, &id).await?;
    match result_of(&job) {
        Ok(r) => Ok(axum::Json(r.quality.clone()).into_response()),
        Err(e) => Ok(unfinished(e, &job)),
    }
}

/// The skeleton a finished job was meshed from, in the JSON skeleton format (it reads back as
/// a job's `skeleton`): for a job sent with a surface alone, the skeleton extracted from it
/// (before resampling); otherwise the skeleton sent, as read.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/skeleton",
    tag = "meshes",
    operation_id = "get_skeleton",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The skeleton", body = SkeletonDocument),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (for this key)", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has not succeeded (Retry-After while it may)", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn get_skeleton(
    State(state): State<AppState>,
    owner: Owner,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = load_job(&state, &owner, &id).await?;
    if let Err(e) = result_of(&job) {
        return Ok(unfinished(e, &job));
    }
    let json = |bytes: Vec<u8>| {
        (
            [(
                header::CONTENT_TYPE,
                HeaderValue::from_static("application/json"),
            )],
            bytes,
        )
            .into_response()
    };
    if let Some(bytes) = state
        .store
        .get_file(job.id, SKELETON_FILE.to_string())
        .await?
    {
        return Ok(json(bytes.to_vec()));
    }
    // Jobs that succeeded before the skeleton was stored: their input is the answer.
    let format = job
        .input
        .format
        .as_deref()
        .and_then(|f| f.parse::<SkeletonFormat>().ok())
        .ok_or_else(|| ApiError::Internal(format!("job {id}: the skeleton file is missing")))?;
    let bytes = state
        .store
        .get_file(job.id, INPUT_FILE.to_string())
        .await?
        .ok_or_else(|| ApiError::Internal(format!("job {id}: the input file is missing")))?;
    let read = ReadOptions {
        default_radius: job.input.default_radius,
    };
    let (skeleton, _) = parse_skeleton(&bytes, format, &read)
        .map_err(|e| ApiError::Internal(format!("job {id}: the stored input: {e}")))?;
    Ok(json(skeleton.to_json().into_bytes()))
}

/// Query of the mesh download.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct MeshParams {
    /// The format (default `vtu`; `msh` means `msh41`).
    #[param(value_type = Option<FormatName>)]
    format: Option<String>,
}

/// Mesh format names accepted by `?format=`.
#[derive(Debug, utoipa::ToSchema)]
#[allow(dead_code)] // documents the parameter; parsing uses `MeshFormat::from_name`
#[schema(rename_all = "lowercase")]
pub enum FormatName {
    /// VTK XML unstructured grid.
    Vtu,
    /// Legacy VTK 4.2.
    Vtk,
    /// Gmsh MSH 4.1.
    Msh,
    /// Gmsh MSH 4.1.
    Msh41,
    /// Gmsh MSH 2.2.
    Msh22,
    /// MEDIT.
    Mesh,
    /// Abaqus / CalculiX.
    Inp,
}

/// Downloads a finished job's mesh in one format.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/mesh",
    tag = "meshes",
    operation_id = "download_mesh",
    params(("id" = String, Path, description = "Job id"), MeshParams,
           ("If-None-Match" = Option<String>, Header, description = "The ETag of a copy you have"),
           ("Range" = Option<String>, Header, description = "One byte range: bytes=a-b, bytes=a- or bytes=-n"),
           ("If-Range" = Option<String>, Header, description = "Apply Range only if this is the file's ETag")),
    responses(
        (status = 200, description = "The mesh file (gzip-encoded when Accept-Encoding allows)",
            content(("application/xml"), ("text/plain")),
            headers(("ETag" = String, description = "SHA-256 of the file"),
                    ("Content-Disposition" = String, description = "attachment; filename=…"))),
        (status = 206, description = "The asked byte range (never gzip-encoded)",
            headers(("Content-Range" = String, description = "bytes a-b/length"))),
        (status = 304, description = "Unchanged"),
        (status = 400, description = "Unknown format", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or unknown API key", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (for this key)", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has not succeeded (Retry-After while it may)", body = Problem, content_type = "application/problem+json"),
        (status = 416, description = "The range starts beyond the file (Content-Range: bytes */length)", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = []))
)]
pub async fn download_mesh(
    State(state): State<AppState>,
    owner: Owner,
    Path(id): Path<String>,
    Query(params): Query<MeshParams>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let name = params.format.as_deref().unwrap_or("vtu");
    let format = MeshFormat::from_name(name).ok_or_else(|| {
        ApiError::BadQuery(format!(
            "unknown format '{name}' (expected vtu, vtk, msh, msh41, msh22, mesh or inp)"
        ))
    })?;
    let job = load_job(&state, &owner, &id).await?;
    let result = match result_of(&job) {
        Ok(r) => r,
        Err(e) => return Ok(unfinished(e, &job)),
    };
    let file = result
        .file(format)
        .ok_or_else(|| ApiError::Internal(format!("job {id} has no {format} file recorded")))?;
    let etag = format!("\"{}\"", file.sha256);
    if etag_matches(&headers, &etag) {
        let mut resp = StatusCode::NOT_MODIFIED.into_response();
        cache_headers(resp.headers_mut(), &etag, true);
        return Ok(resp);
    }
    let file = state
        .store
        .open_file(job.id, mesh_file_name(format))
        .await?
        .ok_or_else(|| ApiError::Internal(format!("job {id}: the {format} file is missing")))?;
    let filename = match format {
        MeshFormat::Msh22 => format!("tubehex-{}-msh22.msh", job.id),
        f => format!("tubehex-{}.{}", job.id, f.extension()),
    };
    // A single byte range, when asked for and the copy the client has is this one.
    let range = headers
        .get(header::RANGE)
        .and_then(|v| v.to_str().ok())
        .filter(|_| if_range_matches(&headers, &etag))
        .map(|v| byte_range(v, file.len))
        .unwrap_or(ByteRange::Whole);
    let (mut reader, len) = (file.reader, file.len);
    let (status, sent) = match range {
        ByteRange::Whole => (StatusCode::OK, len),
        ByteRange::Unsatisfiable => return Err(ApiError::RangeNotSatisfiable { len }),
        ByteRange::Part { start, end } => {
            // The store gives a stream: skip to the start.
            tokio::io::copy(&mut (&mut reader).take(start), &mut tokio::io::sink())
                .await
                .map_err(|e| ApiError::Internal(format!("job {id}: reading the mesh: {e}")))?;
            (StatusCode::PARTIAL_CONTENT, end - start + 1)
        }
    };
    let body = axum::body::Body::from_stream(tokio_util::io::ReaderStream::with_capacity(
        reader.take(sent),
        1 << 16,
    ));
    let mut resp = (status, body).into_response();
    let h = resp.headers_mut();
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(sent));
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    if let ByteRange::Part { start, end } = range
        && let Ok(v) = HeaderValue::from_str(&format!("bytes {start}-{end}/{len}"))
    {
        // The compression layer leaves responses with a Content-Range alone.
        h.insert(header::CONTENT_RANGE, v);
    }
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(format.mime_type()),
    );
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{filename}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    cache_headers(h, &etag, true);
    Ok(resp)
}

/// What a `Range` header asks of a file of `len` bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ByteRange {
    /// No usable range (absent, several ranges, another unit, malformed): the whole file.
    Whole,
    /// Bytes `start..=end`.
    Part { start: u64, end: u64 },
    /// A range that starts beyond the file.
    Unsatisfiable,
}

/// Parses one `bytes=` range (RFC 9110 §14.1.2): `a-b`, `a-` or the suffix `-n`.
fn byte_range(value: &str, len: u64) -> ByteRange {
    let Some(spec) = value.trim().strip_prefix("bytes=") else {
        return ByteRange::Whole;
    };
    if spec.contains(',') {
        return ByteRange::Whole;
    }
    let Some((first, last)) = spec.trim().split_once('-') else {
        return ByteRange::Whole;
    };
    // Digits only: `parse` alone would take a leading `+`.
    let number = |s: &str| -> Option<u64> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        s.parse().ok()
    };
    let (first, last) = (first.trim(), last.trim());
    if first.is_empty() {
        // Suffix: the last n bytes.
        return match number(last) {
            Some(0) => ByteRange::Unsatisfiable,
            Some(_) if len == 0 => ByteRange::Unsatisfiable,
            Some(n) => ByteRange::Part {
                start: len.saturating_sub(n),
                end: len - 1,
            },
            None => ByteRange::Whole,
        };
    }
    let Some(start) = number(first) else {
        return ByteRange::Whole;
    };
    let end = if last.is_empty() {
        None
    } else {
        match number(last) {
            Some(e) => Some(e),
            None => return ByteRange::Whole,
        }
    };
    if end.is_some_and(|e| e < start) {
        return ByteRange::Whole;
    }
    if start >= len {
        return ByteRange::Unsatisfiable;
    }
    ByteRange::Part {
        start,
        end: end.map_or(len - 1, |e| e.min(len - 1)),
    }
}

/// `If-Range`: absent, or the file's current `ETag` (then the range applies).
fn if_range_matches(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get(header::IF_RANGE)
        .and_then(|v| v.to_str().ok())
        .is_none_or(|v| v.trim() == etag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_ranges_follow_rfc_9110() {
        let part = |start, end| ByteRange::Part { start, end };
        assert_eq!(byte_range("bytes=0-99", 1000), part(0, 99));
        assert_eq!(byte_range("bytes=500-", 1000), part(500, 999));
        assert_eq!(byte_range("bytes=900-5000", 1000), part(900, 999));
        assert_eq!(byte_range("bytes=-100", 1000), part(900, 999));
        assert_eq!(byte_range("bytes=-5000", 1000), part(0, 999));
        assert_eq!(byte_range("bytes=1000-", 1000), ByteRange::Unsatisfiable);
        assert_eq!(byte_range("bytes=-0", 1000), ByteRange::Unsatisfiable);
        // Ignored: several ranges, other units, malformed, reversed.
        for v in [
            "bytes=0-1,5-6",
            "items=0-1",
            "bytes=a-b",
            "bytes=9-3",
            "bytes=",
            "0-1",
        ] {
            assert_eq!(byte_range(v, 1000), ByteRange::Whole, "{v}");
        }
    }
}
