//! The routes, declared once with their OpenAPI descriptions ([`api_router`]); handlers are
//! thin: they check the caller, call the store or the queue, and shape the answer.

pub mod health;
pub mod jobs;
pub mod meshes;

use super::auth::Owner;
use super::error::ApiError;
use super::job::{JobId, JobRecord};
use super::openapi::ApiDoc;
use super::state::AppState;
use axum::http::{HeaderMap, HeaderValue, header};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Every route with its OpenAPI operation. The served router and the spec both come from here.
pub fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(jobs::create_job, jobs::list_jobs))
        .routes(routes!(jobs::get_job, jobs::delete_job))
        .routes(routes!(jobs::cancel_job))
        .routes(routes!(meshes::get_quality))
        .routes(routes!(meshes::download_mesh))
        .routes(routes!(meshes::get_skeleton))
        .routes(routes!(health::healthz))
        .routes(routes!(health::readyz))
        .routes(routes!(health::metrics))
        .routes(routes!(health::openapi_json))
}

/// The job `id` if it exists and belongs to `owner`; otherwise 404 (a malformed id, another
/// key's job and a missing job look the same).
pub(crate) async fn load_job(
    state: &AppState,
    owner: &Owner,
    id: &str,
) -> Result<JobRecord, ApiError> {
    let not_found = || ApiError::JobNotFound(id.to_string());
    let job_id: JobId = id.parse().map_err(|_| not_found())?;
    match state.store.get(job_id).await? {
        Some(job) if job.owner == owner.0 => Ok(job),
        _ => Err(not_found()),
    }
}

/// The `Retry-After` of an unfinished job: poll again in a second.
pub(crate) fn retry_after() -> HeaderValue {
    HeaderValue::from_static("1")
}

/// Whether `If-None-Match` names `etag` (weak comparison, as RFC 9110 asks for it).
pub(crate) fn etag_matches(headers: &HeaderMap, etag: &str) -> bool {
    let strip = |t: &str| t.trim().trim_start_matches("W/").to_string();
    let want = strip(etag);
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|t| t.trim() == "*" || strip(t) == want)
}

/// `ETag`, `Cache-Control: no-cache` and, while unfinished, `Retry-After`.
pub(crate) fn cache_headers(h: &mut HeaderMap, etag: &str, finished: bool) {
    if let Ok(v) = HeaderValue::from_str(etag) {
        h.insert(header::ETAG, v);
    }
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if !finished {
        h.insert(header::RETRY_AFTER, retry_after());
    }
}
