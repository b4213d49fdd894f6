//! The one error type of the handlers, [`ApiError`], and its single mapping to HTTP: an RFC 9457
//! `application/problem+json` body with a stable `code` and a `detail` for people. Internal
//! errors answer an opaque 500; the real error is logged here, once.
//!
//! [`problem_layer`] turns every other error response (axum's extractor rejections, the body
//! limit, timeouts, caught panics, unknown routes) into the same shape.

use super::store::StoreError;
use crate::skeleton::SkeletonError;
use crate::surface::SurfaceError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// The media type of problem documents.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// An RFC 9457 problem document.
#[derive(Debug, Clone, Serialize, serde::Deserialize, ToSchema)]
pub struct Problem {
    /// A URI reference naming the problem type: `/problems/<code>`.
    #[serde(rename = "type")]
    pub type_: String,
    /// Short summary of the problem type.
    pub title: String,
    /// The HTTP status.
    pub status: u16,
    /// What went wrong with this request.
    pub detail: String,
    /// Stable machine-readable code (the last segment of `type`).
    pub code: String,
    /// The 1-based line of the input the problem is about, when known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
}

/// Everything a handler can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not what the endpoint takes (400).
    #[error("{0}")]
    BadRequest(String),
    /// A query parameter is wrong (400).
    #[error("{0}")]
    BadQuery(String),
    /// The skeleton does not read or validate (422), with its line when known.
    #[error("skeleton: {source}")]
    InvalidSkeleton {
        /// The reader's error.
        source: SkeletonError,
    },
    /// The surface does not read or validate (422), with its line when known.
    #[error("surface: {source}")]
    InvalidSurface {
        /// The reader's error.
        source: SurfaceError,
    },
    /// The request is well-formed but not acceptable (422).
    #[error("{0}")]
    Unprocessable(String),
    /// An input is over a configured limit (413).
    #[error("{0}")]
    TooLarge(String),
    /// The content type is not JSON or multipart (415).
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// Missing or unknown API key (401).
    #[error("{0}")]
    Unauthorized(String),
    /// No such job (for this key) (404).
    #[error("no job {0}")]
    JobNotFound(String),
    /// The job is not in a state that allows this (409).
    #[error("{0}")]
    Conflict(String),
    /// Same idempotency key, different request (422).
    #[error(
        "the Idempotency-Key was already used for job {0} with a different request; \
         use a new key for a new request"
    )]
    IdempotencyMismatch(String),
    /// The queue is full (503 + Retry-After).
    #[error("the queue is full ({capacity} jobs waiting); retry later")]
    QueueFull {
        /// The queue capacity.
        capacity: usize,
    },
    /// The service is stopping (503).
    #[error("the service is shutting down")]
    ShuttingDown,
    /// A `Range` that starts beyond the file (416 + `Content-Range: bytes */len`).
    #[error("range not satisfiable: the file has {len} bytes")]
    RangeNotSatisfiable {
        /// The file's length.
        len: u64,
    },
    /// A bug or an infrastructure failure (500, opaque to the client).
    #[error("internal: {0}")]
    Internal(String),
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::BadCursor => {
                ApiError::BadQuery("cursor: not a cursor of this listing".into())
            }
            other => ApiError::Internal(other.to_string()),
        }
    }
}

impl ApiError {
    /// Status and stable code.
    pub fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            ApiError::BadRequest(_) => (StatusCode::BAD_REQUEST, "bad-request"),
            ApiError::BadQuery(_) => (StatusCode::BAD_REQUEST, "bad-query"),
            ApiError::InvalidSkeleton { .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, "invalid-skeleton")
            }
            ApiError::InvalidSurface { .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, "invalid-surface")
            }
            ApiError::Unprocessable(_) => (StatusCode::UNPROCESSABLE_ENTITY, "invalid-request"),
            ApiError::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "too-large"),
            ApiError::UnsupportedMediaType(_) => {
                (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported-media-type")
            }
            ApiError::Unauthorized(_) => (StatusCode::UNAUTHORIZED, "unauthorized"),
            ApiError::JobNotFound(_) => (StatusCode::NOT_FOUND, "job-not-found"),
            ApiError::Conflict(_) => (StatusCode::CONFLICT, "conflict"),
            ApiError::IdempotencyMismatch(_) => {
                (StatusCode::UNPROCESSABLE_ENTITY, "idempotency-key-reused")
            }
            ApiError::QueueFull { .. } => (StatusCode::SERVICE_UNAVAILABLE, "queue-full"),
            ApiError::ShuttingDown => (StatusCode::SERVICE_UNAVAILABLE, "shutting-down"),
            ApiError::RangeNotSatisfiable { .. } => {
                (StatusCode::RANGE_NOT_SATISFIABLE, "range-not-satisfiable")
            }
            ApiError::Internal(_) => (StatusCode::INTERNAL_SERVER_ERROR, "internal"),
        }
    }
}

/// A problem response.
pub fn problem(status: StatusCode, code: &str, detail: String, line: Option<usize>) -> Response {
    let body = Problem {
        type_: format!("/problems/{code}"),
        title: status.canonical_reason().unwrap_or("Error").to_string(),
        status: status.as_u16(),
        detail,
        code: code.to_string(),
        line,
    };
    let json = serde_json::to_vec(&body).unwrap_or_default();
    let mut resp = (status, json).into_response();
    resp.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    resp
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        let (detail, line) = match &self {
            ApiError::Internal(real) => {
                tracing::error!(error = %real, "internal error");
                (
                    "internal error; the service log has the details".to_string(),
                    None,
                )
            }
            ApiError::InvalidSkeleton { source } => (self.to_string(), source.line()),
            ApiError::InvalidSurface { source } => (self.to_string(), source.line()),
            other => (other.to_string(), None),
        };
        let mut resp = problem(status, code, detail, line);
        match self {
            ApiError::QueueFull { .. } | ApiError::ShuttingDown => {
                resp.headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from_static("5"));
            }
            ApiError::RangeNotSatisfiable { len } => {
                if let Ok(v) = HeaderValue::from_str(&format!("bytes */{len}")) {
                    resp.headers_mut().insert(header::CONTENT_RANGE, v);
                }
            }
            ApiError::Unauthorized(_) => {
                resp.headers_mut().insert(
                    header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer realm=\"tubehex\""),
                );
            }
            _ => {}
        }
        resp
    }
}

/// Middleware: error responses that are not problem documents yet (from extractors, the body
/// limit, timeouts, caught panics, the fallback) become one, keeping their status and headers.
pub async fn problem_layer(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let resp = next.run(req).await;
    let status = resp.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return resp;
    }
    let is_problem = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with(PROBLEM_JSON));
    if is_problem {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let text = axum::body::to_bytes(body, 64 * 1024)
        .await
        .map(|b| String::from_utf8_lossy(&b).trim().to_string())
        .unwrap_or_default();
    let (code, detail) = match status {
        StatusCode::PAYLOAD_TOO_LARGE => (
            "too-large",
            "the request body is larger than this service accepts (see --max-body-bytes)"
                .to_string(),
        ),
        StatusCode::REQUEST_TIMEOUT => (
            "timeout",
            "the request took longer than this service allows".to_string(),
        ),
        StatusCode::METHOD_NOT_ALLOWED => (
            "method-not-allowed",
            "this method is not allowed on this resource".to_string(),
        ),
        StatusCode::NOT_FOUND => ("no-route", "no such resource".to_string()),
        s if s.is_server_error() => {
            tracing::error!(status = %s, body = %text, "internal error response");
            (
                "internal",
                "internal error; the service log has the details".to_string(),
            )
        }
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ("unsupported-media-type", text),
        _ => ("bad-request", text),
    };
    let detail = if detail.is_empty() {
        status.canonical_reason().unwrap_or("error").to_string()
    } else {
        detail
    };
    let mut out = problem(status, code, detail, None);
    for (name, value) in parts.headers.iter() {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            out.headers_mut().append(name.clone(), value.clone());
        }
    }
    out
}
