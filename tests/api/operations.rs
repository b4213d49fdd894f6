//! API keys, health, metrics, the oneshot router and the committed OpenAPI document.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_keys_isolate_jobs() {
    let mut s =
        TestServer::with(|c| c.api_keys = vec!["alpha-key".into(), "beta-key".into()]).await;
    // No key, a wrong key: 401 with a Bearer challenge.
    let resp = s.get("/v1/jobs").send().await.unwrap();
    assert_eq!(
        resp.headers()["www-authenticate"],
        "Bearer realm=\"tubehex\""
    );
    problem(resp, StatusCode::UNAUTHORIZED).await;
    s.key = Some("gamma-key".into());
    problem(
        s.get("/v1/jobs").send().await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    // Health and metrics need no key.
    assert_eq!(
        s.get("/healthz").send().await.unwrap().status(),
        StatusCode::OK
    );
    s.key = Some("alpha-key".into());
    let id = s.submit(&y_job()).await;
    s.wait(&id).await;
    s.key = Some("beta-key".into());
    for path in [
        format!("/v1/jobs/{id}"),
        format!("/v1/jobs/{id}/quality"),
        format!("/v1/jobs/{id}/mesh"),
    ] {
        problem(s.get(&path).send().await.unwrap(), StatusCode::NOT_FOUND).await;
    }
    problem(
        s.post(&format!("/v1/jobs/{id}/cancel"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    problem(
        s.req(reqwest::Method::DELETE, &format!("/v1/jobs/{id}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    let list = s.get_json("/v1/jobs").await;
    assert_eq!(list["jobs"].as_array().unwrap().len(), 0);
    s.key = Some("alpha-key".into());
    let list = s.get_json("/v1/jobs").await;
    assert_eq!(list["jobs"][0]["id"], id.as_str());
    assert_eq!(s.job(&id).await.0, StatusCode::OK);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_health_metrics_openapi() {
    let s = TestServer::start().await;
    let id = s.submit(&y_job()).await;
    s.wait(&id).await;
    let health = s.get_json("/healthz").await;
    assert_eq!(health["status"], "ok");
    let ready = s.get("/readyz").send().await.unwrap();
    assert_eq!(ready.status(), StatusCode::OK);
    let (status, headers, text) = s.bytes("/metrics").await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        headers["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/plain")
    );
    let text = String::from_utf8(text).unwrap();
    for needle in [
        "tubehex_jobs{status=\"succeeded\"}",
        "tubehex_queue_depth",
        "tubehex_jobs_finished_total{status=\"succeeded\"}",
        "tubehex_job_duration_seconds_bucket",
        "tubehex_stage_duration_seconds_bucket{stage=\"connections\"",
        "tubehex_job_min_scaled_jacobian_bucket",
        "tubehex_http_requests_total",
    ] {
        assert!(text.contains(needle), "/metrics lacks {needle}");
    }
    let (_, headers, spec) = s.bytes("/openapi.json").await;
    assert_eq!(headers["content-type"], "application/json");
    let committed =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json"))
            .expect("openapi/openapi.json is committed");
    assert!(
        spec == committed,
        "served spec differs from openapi/openapi.json"
    );
    // Request ids: generated, and echoed when given.
    let resp = s
        .get("/healthz")
        .header("x-request-id", "abc-123")
        .send()
        .await
        .unwrap();
    assert_eq!(resp.headers()["x-request-id"], "abc-123");
    let resp = s.get("/healthz").send().await.unwrap();
    assert!(resp.headers().contains_key("x-request-id"));
    // Shutdown: readiness drops, the server stops.
    s.stop().await;
}

/// Oneshot calls on the router, no socket: the queue drained synchronously.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_oneshot_router() {
    use axum::body::Body;
    use axum::http::Request;
    use tower::ServiceExt;
    let dir = tempfile::tempdir().unwrap();
    let state = AppState::open(config(dir.path())).await.unwrap();
    let app = tubehex::service::app(state.clone());
    let body = serde_json::to_vec(&y_job()).unwrap();
    let resp = app
        .clone()
        .oneshot(
            Request::post("/v1/jobs")
                .header("content-type", "application/json")
                .body(Body::from(body))
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(resp.status(), axum::http::StatusCode::ACCEPTED);
    let loc = resp.headers()["location"].to_str().unwrap().to_string();
    assert_eq!(state.run_pending_jobs().await, 1);
    let resp = app
        .clone()
        .oneshot(Request::get(&loc).body(Body::empty()).unwrap())
        .await
        .unwrap();
    let doc: Value = serde_json::from_slice(
        &axum::body::to_bytes(resp.into_body(), 1 << 20)
            .await
            .unwrap(),
    )
    .unwrap();
    assert_eq!(doc["status"], "succeeded");
    assert_eq!(doc["attempts"], 1);
}

/// The committed OpenAPI document is exactly the generated one, and every operation in it is
/// served (no 404 "no-route", no 405). Regenerate with `UPDATE_OPENAPI=1`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn openapi_spec_is_committed_and_matches_routes() {
    use axum::body::Body;
    use axum::http::Request;
    use tower::ServiceExt;
    let generated = tubehex::service::openapi::spec_json();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("openapi/openapi.json");
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "openapi/openapi.json is stale: run `UPDATE_OPENAPI=1 cargo test --test integration \
         openapi_spec` and commit it"
    );
    let spec: Value = serde_json::from_str(&generated).unwrap();
    assert_eq!(spec["openapi"], "3.1.0");
    // Every schema reference resolves.
    let schemas = spec["components"]["schemas"].as_object().unwrap();
    for piece in generated.split("\"#/components/schemas/").skip(1) {
        let name = piece.split('"').next().unwrap();
        assert!(
            schemas.contains_key(name),
            "dangling schema reference {name}"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let mut c = config(dir.path());
    c.workers = 0;
    let app = tubehex::service::app(AppState::open(c).await.unwrap());
    let mut operations = 0;
    for (path, item) in spec["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            let uri = path.replace("{id}", &uuid::Uuid::new_v4().to_string());
            let req = Request::builder()
                .method(method.to_uppercase().as_str())
                .uri(&uri)
                .header("content-type", "application/json")
                .body(Body::from("{}"))
                .unwrap();
            let resp = app.clone().oneshot(req).await.unwrap();
            assert_ne!(
                resp.status(),
                axum::http::StatusCode::METHOD_NOT_ALLOWED,
                "{method} {path}"
            );
            let body = axum::body::to_bytes(resp.into_body(), 1 << 22)
                .await
                .unwrap();
            let text = String::from_utf8_lossy(&body);
            assert!(
                !text.contains("/problems/no-route"),
                "{method} {path} is not routed"
            );
            operations += 1;
        }
    }
    assert_eq!(operations, 12);
}

// ---------------------------------------------------------------------------------------------
// Surface jobs
