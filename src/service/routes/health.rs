//! Service routes: liveness, readiness, Prometheus metrics, the OpenAPI document.

use crate::service::error::Problem;
use crate::service::state::AppState;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// Body of the health routes.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok`, `ready`, `not_ready`.
    status: &'static str,
    /// Why not ready, if so.
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    /// Jobs waiting.
    queue_depth: usize,
    /// Jobs running.
    running: usize,
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "service", operation_id = "healthz",
    responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz(State(state): State<AppState>) -> axum::Json<Health> {
    axum::Json(Health {
        status: "ok",
        reason: None,
        queue_depth: state.queue.depth(),
        running: state.queue.running(),
    })
}

/// Readiness: the store answers and the service is not shutting down.
#[utoipa::path(get, path = "/readyz", tag = "service", operation_id = "readyz",
    responses((status = 200, description = "Ready", body = Health),
              (status = 503, description = "Not ready", body = Health)))]
pub async fn readyz(State(state): State<AppState>) -> Response {
    let reason = if state.is_shutting_down() {
        Some("shutting down".to_string())
    } else {
        state.store.check().await.err().map(|e| {
            tracing::error!(error = %e, "store check failed");
            "the job store does not answer".to_string()
        })
    };
    let body = Health {
        status: if reason.is_some() {
            "not_ready"
        } else {
            "ready"
        },
        queue_depth: state.queue.depth(),
        running: state.queue.running(),
        reason,
    };
    let status = if body.reason.is_some() {
        StatusCode::SERVICE_UNAVAILABLE
    } else {
        StatusCode::OK
    };
    (status, axum::Json(body)).into_response()
}

/// Prometheus metrics: jobs by status, queue depth, job and stage durations, min scaled
/// Jacobian of finished jobs, HTTP requests.
#[utoipa::path(get, path = "/metrics", tag = "service", operation_id = "metrics",
    responses((status = 200, description = "Prometheus text format", body = String, content_type = "text/plain"),
              (status = 500, description = "The store does not answer", body = Problem, content_type = "application/problem+json")))]
pub async fn metrics(State(state): State<AppState>) -> Response {
    match state.store.counts().await {
        Ok(counts) => {
            for (status, n) in counts {
                metrics::gauge!("tubehex_jobs", "status" => status.as_str()).set(n as f64);
            }
        }
        Err(e) => tracing::warn!(error = %e, "cannot count jobs for metrics"),
    }
    metrics::gauge!("tubehex_queue_depth").set(state.queue.depth() as f64);
    metrics::gauge!("tubehex_jobs_running").set(state.queue.running() as f64);
    let text = state.metrics.render();
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
        )],
        text,
    )
        .into_response()
}

/// This API's OpenAPI 3.1 document.
#[utoipa::path(get, path = "/openapi.json", tag = "service", operation_id = "openapi",
    responses((status = 200, description = "The OpenAPI document", body = Object)))]
pub async fn openapi_json(State(state): State<AppState>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        state.openapi_json.clone(),
    )
        .into_response()
}
