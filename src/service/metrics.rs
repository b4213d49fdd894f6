//! Prometheus metrics through the `metrics` facade: one process-wide recorder (installed on
//! first use), rendered by `GET /metrics`. Gauges of jobs by status and queue depth are read
//! from the store and the queue at scrape time; counters and histograms are recorded where
//! things happen (HTTP middleware, workers, callbacks).

use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;
use std::time::Instant;

static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();

const SECONDS: &[f64] = &[
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0,
    120.0, 300.0, 600.0,
];

fn build() -> PrometheusHandle {
    let sj: Vec<f64> = (0..=20).map(|i| -1.0 + 0.1 * i as f64).collect();
    let builder = PrometheusBuilder::new()
        .set_buckets_for_metric(Matcher::Suffix("_seconds".into()), SECONDS)
        .and_then(|b| {
            b.set_buckets_for_metric(Matcher::Full("tubehex_job_min_scaled_jacobian".into()), &sj)
        });
    let builder = match builder {
        Ok(b) => b,
        Err(_) => PrometheusBuilder::new(),
    };
    match builder.install_recorder() {
        Ok(handle) => {
            describe();
            handle
        }
        // Another recorder is installed (an embedding application): render our own, empty one.
        Err(_) => PrometheusBuilder::new().build_recorder().handle(),
    }
}

fn describe() {
    use metrics::{describe_counter, describe_gauge, describe_histogram};
    describe_gauge!("tubehex_jobs", "Jobs in the store by status");
    describe_gauge!("tubehex_queue_depth", "Jobs waiting in the queue");
    describe_gauge!("tubehex_queue_capacity", "Capacity of the queue");
    describe_gauge!("tubehex_jobs_running", "Jobs being meshed");
    describe_counter!("tubehex_jobs_accepted_total", "Jobs accepted (202)");
    describe_counter!(
        "tubehex_jobs_rejected_total",
        "Jobs refused because the queue was full"
    );
    describe_counter!(
        "tubehex_jobs_finished_total",
        "Jobs finished, by final status"
    );
    describe_histogram!("tubehex_job_duration_seconds", "Run time of finished jobs");
    describe_histogram!(
        "tubehex_stage_duration_seconds",
        "Run time of pipeline stages"
    );
    describe_histogram!(
        "tubehex_job_min_scaled_jacobian",
        "Minimum scaled Jacobian of succeeded jobs' meshes"
    );
    describe_counter!("tubehex_callbacks_total", "Completion callbacks by outcome");
    describe_counter!(
        "tubehex_http_requests_total",
        "HTTP requests by route and status"
    );
    describe_histogram!(
        "tubehex_http_request_duration_seconds",
        "HTTP request latency"
    );
}

/// The process-wide handle.
pub fn handle() -> PrometheusHandle {
    HANDLE.get_or_init(build).clone()
}

/// Middleware: counts requests and records their latency by matched route.
pub async fn track_http(
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    let route = req
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = req.method().to_string();
    let t = Instant::now();
    let resp = next.run(req).await;
    let status = resp.status().as_u16().to_string();
    metrics::counter!("tubehex_http_requests_total", "method" => method.clone(), "route" => route.clone(), "status" => status).increment(1);
    metrics::histogram!("tubehex_http_request_duration_seconds", "method" => method, "route" => route)
        .record(t.elapsed().as_secs_f64());
    resp
}
