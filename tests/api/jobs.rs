//! Skeleton jobs end to end: submission (JSON and multipart), results in every format, bad inputs, cancellation, idempotency, the queue limit, caching headers and listing.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_self_made_skeletons_json_and_multipart() {
    let s = TestServer::start().await;
    let mut ids = Vec::new();
    for name in CLEAN {
        let skeleton: Value = serde_json::from_slice(&read_data(name)).unwrap();
        ids.push((*name, s.submit(&json!({ "skeleton": skeleton })).await));
    }
    for name in OTHERS {
        let file = format!("{name}.json");
        let options = if optimized_build() {
            json!({})
        } else {
            coarse()
        };
        ids.push((
            *name,
            s.submit_file(&file, read_data(name), Some(&options)).await,
        ));
    }
    for (name, id) in &ids {
        let doc = s.wait(id).await;
        let q = check_result(&s, id, &doc).await;
        let min = q["scaled_jacobian"]["min"].as_f64().unwrap();
        eprintln!(
            "{name}: {} hexes, min SJ {min:.3}, inverted {}",
            q["hex_count"], q["inverted_count"]
        );
        if CLEAN.contains(name) || optimized_build() {
            assert_eq!(q["inverted_count"], 0, "{name}");
            if let Some(floor) = MIN_SJ_FLOOR {
                assert!(min >= floor, "{name}: min SJ {min} < {floor}");
            }
        }
    }
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_shared_skeletons() {
    let Some(dir) = shared_skeletons() else {
        return;
    };
    let s = TestServer::start().await;
    let mut ids = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("skel") {
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let bytes = std::fs::read(&path).unwrap();
        // The full pipeline when optimized; the coarse mesh in debug builds.
        let options = if optimized_build() {
            json!({})
        } else {
            coarse()
        };
        ids.push((
            name.clone(),
            s.submit_file(&name, bytes, Some(&options)).await,
        ));
    }
    assert!(ids.len() >= 5, "{ids:?}");
    for (name, id) in &ids {
        let doc = s.wait(id).await;
        assert_eq!(doc["status"], "succeeded", "{name}: {doc}");
        let q = check_result(&s, id, &doc).await;
        eprintln!(
            "{name}: {} hexes, min SJ {:.3}, inverted {}",
            q["hex_count"], q["scaled_jacobian"]["min"], q["inverted_count"]
        );
        if !optimized_build() {
            continue;
        }
        assert_eq!(q["inverted_count"], 0, "{name}: {q}");
        if let Some((_, floor, mean_floor)) = TABLE_1_SJ.iter().find(|(model, _, _)| model == name)
        {
            let min = q["scaled_jacobian"]["min"].as_f64().unwrap();
            assert!(min >= *floor, "{name}: min SJ {min} < the paper's {floor}");
            if let Some(mean_floor) = mean_floor {
                let mean = q["scaled_jacobian"]["mean"].as_f64().unwrap();
                assert!(
                    mean >= *mean_floor,
                    "{name}: mean SJ {mean} < the paper's {mean_floor}"
                );
            }
        }
    }
    s.stop().await;
}

fn shared_skeletons() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/skeletons");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_bad_inputs_get_the_right_4xx() {
    let s = TestServer::start().await;
    let post_raw = |body: Vec<u8>, ct: &str| {
        s.post("/v1/jobs")
            .header("content-type", ct)
            .body(body)
            .send()
    };
    let json_ct = "application/json";
    // Broken JSON: 400, with serde's position.
    let p = problem(
        post_raw(br#"{"skeleton": {"vertices": [[0,0,0]"#.to_vec(), json_ct)
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("line 1 column"),
        "{p}"
    );
    // NaN is not JSON: 400.
    let nan = br#"{"skeleton": {"vertices": [[NaN,0,0],[1,0,0]], "radius": 1, "edges": [[0,1]]}}"#;
    let p = problem(
        post_raw(nan.to_vec(), json_ct).await.unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("no NaN"), "{p}");
    // NaN in a .skel file: 422 naming the line.
    let skel =
        b"ID Cx Cy Cz RADIUS #NEIGHBORS NEIGHBORS_LIST\n2\n0 0 0 nan 0.1 1 1\n1 1 0 0 0.1 1 0\n";
    let form = reqwest::multipart::Form::new().part(
        "skeleton",
        reqwest::multipart::Part::bytes(skel.to_vec()).file_name("bad.skel"),
    );
    let p = problem(
        s.post("/v1/jobs").multipart(form).send().await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["line"], 3, "{p}");
    assert!(p["detail"].as_str().unwrap().contains("NaN"), "{p}");
    // Negative radius, out-of-range edge: the reader's messages.
    let cases = [
        (
            json!({"skeleton": {"vertices": [[0,0,0],[1,0,0]], "radii": [1, -0.5], "edges": [[0,1]]}}),
            "radii[1]: radius -0.5 must be > 0",
        ),
        (
            json!({"skeleton": {"vertices": [[0,0,0],[1,0,0]], "radius": 1, "edges": [[0,7]]}}),
            "edges[0]: vertex index 7 out of range",
        ),
        (
            json!({"skeleton": {"vertices": [[0,0,0],[1,0,0]], "edges": [[0,1]]}}),
            "no radius",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"resampling": {"sampling": -1}}}),
            "options.resampling.sampling",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"colour": "red"}}),
            "unknown field `colour`",
        ),
        (
            json!({"skeleton": y_skeleton(), "callback_url": "ftp://example.invalid/x"}),
            "callback_url",
        ),
        (json!({"options": {}}), "missing field `skeleton`"),
        (
            json!({"skeleton": y_skeleton(), "options": {"subdivision_levels": 9}}),
            "options.subdivision_levels = 9",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"optimization": {"quality_sweeps": 1000000}}}),
            "options.optimization.quality_sweeps",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"optimization": {"finish_sweeps": 5000}}}),
            "options.optimization.finish_sweeps = 5000",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"optimization": {"refinish_sweeps": 1001}}}),
            "options.optimization.refinish_sweeps = 1001",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"local_refinement": {"branches": [3]}}}),
            "options.local_refinement.branches: branch 3 does not exist (the skeleton has 3 branches)",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"local_refinement": {"max_hex_size": -1}}}),
            "options.local_refinement.max_hex_size = -1",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"retry_below": 1.5}}),
            "options.retry_below = 1.5: must be between 0 and 1",
        ),
        (
            json!({"skeleton": y_skeleton(), "options": {"junctions": {"tight_angle_deg_degree_3": 200}}}),
            "options.junctions.tight_angle_deg_degree_3 = 200: must be between 0 and 180",
        ),
    ];
    for (body, expected) in cases {
        let resp = s.post("/v1/jobs").json(&body).send().await.unwrap();
        let p = problem(resp, StatusCode::UNPROCESSABLE_ENTITY).await;
        assert!(
            p["detail"].as_str().unwrap().contains(expected),
            "{body}: {p}"
        );
    }
    // A 50 MB body: 413 (the default limit is 32 MiB), answered from the Content-Length before
    // the body is read. Raw TCP: an HTTP client would see the connection closed mid-upload.
    let (head, body) = send_huge_body(&s.base).await;
    assert!(head.starts_with("HTTP/1.1 413"), "{head}");
    assert!(
        head.to_ascii_lowercase()
            .contains("content-type: application/problem+json")
    );
    let p: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(p["code"], "too-large", "{p}");
    // Too fine a sampling: refused before it runs.
    let body = json!({"skeleton": y_skeleton(), "options": {"resampling": {"sampling": 1e-6}}});
    let p = problem(
        s.post("/v1/jobs").json(&body).send().await.unwrap(),
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("resampled"), "{p}");
    // Neither JSON nor multipart: 415.
    problem(
        post_raw(b"hello".to_vec(), "text/plain").await.unwrap(),
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
    )
    .await;
    // Unknown mesh format: 400; unknown job: 404; malformed id: 404; bad listing: 400.
    let id = s.submit(&y_job()).await;
    s.wait(&id).await;
    let p = problem(
        s.get(&format!("/v1/jobs/{id}/mesh?format=stl"))
            .send()
            .await
            .unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("unknown format 'stl'")
    );
    let missing = uuid::Uuid::new_v4();
    problem(
        s.get(&format!("/v1/jobs/{missing}")).send().await.unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    problem(
        s.get("/v1/jobs/12").send().await.unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    for q in ["status=done", "limit=0", "limit=x", "cursor=garbage!"] {
        problem(
            s.get(&format!("/v1/jobs?{q}")).send().await.unwrap(),
            StatusCode::BAD_REQUEST,
        )
        .await;
    }
    // Unknown route and method: problem documents too.
    problem(
        s.get("/v2/nothing").send().await.unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    problem(
        s.req(reqwest::Method::PUT, "/v1/jobs")
            .send()
            .await
            .unwrap(),
        StatusCode::METHOD_NOT_ALLOWED,
    )
    .await;
    // A form with neither a skeleton nor a surface.
    let form = reqwest::multipart::Form::new().text("options", "{}");
    let p = problem(
        s.post("/v1/jobs").multipart(form).send().await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("surface"), "{p}");
    // An open surface (one triangle) bounds no solid, alone or with a skeleton.
    let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
    for with_skeleton in [false, true] {
        let mut form = reqwest::multipart::Form::new().part(
            "surface",
            reqwest::multipart::Part::bytes(obj.clone()).file_name("s.obj"),
        );
        if with_skeleton {
            form = form.part(
                "skeleton",
                reqwest::multipart::Part::bytes(serde_json::to_vec(&y_skeleton()).unwrap())
                    .file_name("y.json"),
            );
        }
        let p = problem(
            s.post("/v1/jobs").multipart(form).send().await.unwrap(),
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert_eq!(p["code"], "invalid-surface", "{p}");
        assert!(p["detail"].as_str().unwrap().contains("not closed"), "{p}");
    }
    s.stop().await;
}

/// Announces a 50 MB JSON body, sends its first megabyte, and reads the answer.
async fn send_huge_body(base: &str) -> (String, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let addr = base.trim_start_matches("http://");
    let mut tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST /v1/jobs HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\n\
         content-length: {}\r\nconnection: close\r\n\r\n",
        50 << 20
    );
    tcp.write_all(head.as_bytes()).await.unwrap();
    // The server may close before taking it all; that is its right.
    let _ = tcp.write_all(&vec![b' '; 1 << 20]).await;
    let mut answer = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), tcp.read_to_end(&mut answer)).await;
    let text = String::from_utf8_lossy(&answer).to_string();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    // The body may be chunked: keep the JSON object.
    let body = match (body.find('{'), body.rfind('}')) {
        (Some(a), Some(b)) => body[a..=b].to_string(),
        _ => body.to_string(),
    };
    (head.to_string(), body)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_cancel_delete_and_unfinished_results() {
    // No workers: jobs stay queued.
    let s = TestServer::with(|c| c.workers = 0).await;
    let id = s.submit(&y_job()).await;
    let (status, doc) = s.job(&id).await;
    assert_eq!(
        (status, doc["status"].as_str()),
        (StatusCode::OK, Some("queued"))
    );
    for path in [
        format!("/v1/jobs/{id}/quality"),
        format!("/v1/jobs/{id}/mesh"),
        format!("/v1/jobs/{id}/skeleton"),
    ] {
        let resp = s.get(&path).send().await.unwrap();
        assert_eq!(resp.headers()["retry-after"], "1");
        problem(resp, StatusCode::CONFLICT).await;
    }
    let resp = s
        .post(&format!("/v1/jobs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let doc: Value = resp.json().await.unwrap();
    assert_eq!(doc["status"], "canceled");
    problem(
        s.post(&format!("/v1/jobs/{id}/cancel"))
            .send()
            .await
            .unwrap(),
        StatusCode::CONFLICT,
    )
    .await;
    problem(
        s.get(&format!("/v1/jobs/{id}/mesh?format=vtu"))
            .send()
            .await
            .unwrap(),
        StatusCode::CONFLICT,
    )
    .await;
    let resp = s
        .req(reqwest::Method::DELETE, &format!("/v1/jobs/{id}"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::NO_CONTENT);
    assert_eq!(s.job(&id).await.0, StatusCode::NOT_FOUND);
    assert!(!s.dir.join("jobs").join(&id).exists(), "files left behind");
    problem(
        s.req(reqwest::Method::DELETE, &format!("/v1/jobs/{id}"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_cancel_running_job_and_time_limit() {
    // A long job (the tree with the full pipeline: seconds), canceled while it runs.
    let s = TestServer::start().await;
    let tree: Value = serde_json::from_slice(&read_data("tree")).unwrap();
    let body = json!({ "skeleton": tree });
    let id = s.submit(&body).await;
    let t = Instant::now();
    loop {
        let (_, doc) = s.job(&id).await;
        if doc["status"] != "queued" {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(30));
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let resp = s
        .post(&format!("/v1/jobs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    let status = resp.status();
    let doc = s.wait(&id).await;
    if status == StatusCode::ACCEPTED {
        assert_eq!(doc["status"], "canceled", "{doc}");
    } else {
        // It finished before the cancel arrived.
        assert_eq!(status, StatusCode::CONFLICT);
        eprintln!("the job finished before the cancel: {}", doc["status"]);
    }
    s.stop().await;
    // A zero time limit fails every job at its first check.
    let s = TestServer::with(|c| c.limits.job_timeout = Duration::ZERO).await;
    let id = s.submit(&y_job()).await;
    let doc = s.wait(&id).await;
    assert_eq!(doc["status"], "failed");
    assert_eq!(doc["error"]["code"], "time_limit", "{doc}");
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_idempotency_key() {
    let s = TestServer::with(|c| c.workers = 0).await;
    let body = y_job();
    let send = |key: &'static str, body: Value| {
        s.post("/v1/jobs")
            .header("idempotency-key", key)
            .json(&body)
            .send()
    };
    let first = send("k1", body.clone()).await.unwrap();
    assert_eq!(first.status(), StatusCode::ACCEPTED);
    let first: Value = first.json().await.unwrap();
    let again = send("k1", body.clone()).await.unwrap();
    assert_eq!(again.status(), StatusCode::ACCEPTED);
    assert_eq!(again.headers()["idempotent-replayed"], "true");
    let again: Value = again.json().await.unwrap();
    assert_eq!(first["id"], again["id"]);
    let other =
        json!({ "skeleton": y_skeleton(), "options": coarse_with(json!({"resample": false})) });
    problem(
        send("k1", other).await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    let third: Value = send("k2", body).await.unwrap().json().await.unwrap();
    assert_ne!(third["id"], first["id"]);
    s.stop().await;
}

/// A job asking for a branch refined locally: the `refine` stage runs, the mesh has more
/// hexes than the same job without it, and the quality report has the aspect ratio.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_local_refinement_job() {
    let s = TestServer::start().await;
    let options = json!({"subdivision_levels": 1, "pad": false, "optimize": false});
    let plain = s
        .submit(&json!({ "skeleton": y_skeleton(), "options": options }))
        .await;
    let refined_options = coarse_with(json!({
        "subdivision_levels": 1,
        "local_refinement": {"branches": [0]}
    }));
    let refined = s
        .submit(&json!({ "skeleton": y_skeleton(), "options": refined_options }))
        .await;
    let plain = s.wait(&plain).await;
    let doc = s.wait(&refined).await;
    assert_eq!(doc["status"], "succeeded", "{doc}");
    let stages = stage_names(&doc);
    assert!(stages.contains(&"refine"), "{stages:?}");
    let hexes = |d: &Value| d["quality"]["hex_count"].as_u64().unwrap();
    assert!(hexes(&doc) > hexes(&plain), "{doc}");
    let (status, _, q) = s.bytes(&format!("/v1/jobs/{refined}/quality")).await;
    assert_eq!(status, StatusCode::OK);
    let q: Value = serde_json::from_slice(&q).unwrap();
    assert!(
        q["max_edge_ratio"].as_f64().is_some_and(|r| r >= 1.0),
        "{q}"
    );
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_queue_full_answers_503() {
    let s = TestServer::with(|c| {
        c.workers = 0;
        c.queue_capacity = 2;
    })
    .await;
    for _ in 0..2 {
        s.submit(&y_job()).await;
    }
    let resp = s.post("/v1/jobs").json(&y_job()).send().await.unwrap();
    assert!(resp.headers().contains_key("retry-after"));
    problem(resp, StatusCode::SERVICE_UNAVAILABLE).await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_etags_gzip_and_listing() {
    let s = TestServer::start().await;
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(s.submit(&y_job()).await);
    }
    for id in &ids {
        s.wait(id).await;
    }
    let id = &ids[0];
    // Job document: weak ETag, 304 on an unchanged poll, no Retry-After once finished.
    let resp = s.get(&format!("/v1/jobs/{id}")).send().await.unwrap();
    assert!(!resp.headers().contains_key("retry-after"));
    let etag = resp.headers()["etag"].clone();
    assert!(etag.to_str().unwrap().starts_with("W/\""));
    let resp = s
        .get(&format!("/v1/jobs/{id}"))
        .header("if-none-match", etag)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::NOT_MODIFIED);
    // Mesh: content-hash ETag, 304, gzip when asked.
    let (_, headers, plain) = s.bytes(&format!("/v1/jobs/{id}/mesh?format=vtk")).await;
    let etag = headers["etag"].to_str().unwrap().to_string();
    use sha2::Digest;
    assert_eq!(
        etag,
        format!(
            "\"{}\"",
            tubehex::service::queue::hex(&sha2::Sha256::digest(&plain))
        )
    );
    let resp = s
        .get(&format!("/v1/jobs/{id}/mesh?format=vtk"))
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::NOT_MODIFIED);
    let resp = s
        .get(&format!("/v1/jobs/{id}/mesh?format=vtk"))
        .header("accept-encoding", "gzip")
        .send()
        .await
        .unwrap();
    assert_eq!(resp.headers()["content-encoding"], "gzip");
    assert_eq!(resp.headers()["etag"], format!("W/{etag}").as_str());
    let zipped = resp.bytes().await.unwrap();
    assert!(zipped.len() < plain.len());
    let mut unzipped = Vec::new();
    std::io::Read::read_to_end(
        &mut flate2::read::GzDecoder::new(&zipped[..]),
        &mut unzipped,
    )
    .unwrap();
    assert_eq!(unzipped, plain);
    // Ranges: one byte range, 206 with Content-Range, never gzipped; 416 beyond the end;
    // an If-Range that names another copy gets the whole file.
    let mesh = format!("/v1/jobs/{id}/mesh?format=vtk");
    let n = plain.len();
    assert_eq!(s.bytes(&mesh).await.1["accept-ranges"], "bytes");
    for (range, start, end) in [
        ("bytes=10-99".to_string(), 10, 99),
        ("bytes=-50".to_string(), n - 50, n - 1),
        (format!("bytes={}-", n - 7), n - 7, n - 1),
    ] {
        let resp = s
            .get(&mesh)
            .header("range", &range)
            .header("accept-encoding", "gzip")
            .send()
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::PARTIAL_CONTENT, "{range}");
        let h = resp.headers().clone();
        assert_eq!(
            h["content-range"],
            format!("bytes {start}-{end}/{n}").as_str()
        );
        assert!(h.get("content-encoding").is_none(), "{range}: {h:?}");
        assert_eq!(
            &resp.bytes().await.unwrap()[..],
            &plain[start..=end],
            "{range}"
        );
    }
    let resp = s
        .get(&mesh)
        .header("range", format!("bytes={n}-"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::RANGE_NOT_SATISFIABLE);
    assert_eq!(
        resp.headers()["content-range"],
        format!("bytes */{n}").as_str()
    );
    assert_eq!(resp.headers()["content-type"], "application/problem+json");
    let resp = s
        .get(&mesh)
        .header("range", "bytes=0-9")
        .header("if-range", "\"someone-else\"")
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert_eq!(resp.bytes().await.unwrap().len(), n);
    let resp = s
        .get(&mesh)
        .header("range", "bytes=0-9")
        .header("if-range", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::PARTIAL_CONTENT);
    // Listing: newest first, pages joined by the cursor, status filter.
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let path = match &cursor {
            Some(c) => format!("/v1/jobs?limit=2&cursor={c}"),
            None => "/v1/jobs?limit=2".to_string(),
        };
        let page = s.get_json(&path).await;
        for j in page["jobs"].as_array().unwrap() {
            seen.push(j["id"].as_str().unwrap().to_string());
        }
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => break,
        }
    }
    let newest_first: Vec<String> = ids.iter().rev().cloned().collect();
    assert_eq!(seen, newest_first);
    let page = s.get_json("/v1/jobs?status=failed").await;
    assert_eq!(page["jobs"].as_array().unwrap().len(), 0);
    let page = s.get_json("/v1/jobs?status=succeeded&limit=100").await;
    assert_eq!(page["jobs"].as_array().unwrap().len(), 5);
    s.stop().await;
}

/// The reader's repairs reach the job document: a duplicate edge and a branch beside its
/// neighbour (dropped) are listed in `warnings`, each naming the JSON index, and the
/// skeleton the job meshed lacks the dropped branch.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_job_lists_the_readers_repairs() {
    let s = TestServer::start().await;
    let skeleton = json!({
        "vertices": [[0, 0, 0], [0, 0, -6], [10, 0, 0], [5.0, 0.2, 0]],
        "radii": [0.5, 0.5, 0.5, 0.5],
        "edges": [[0, 1], [0, 2], [0, 3], [1, 0]]
    });
    let id = s
        .submit(&json!({ "skeleton": skeleton, "options": coarse() }))
        .await;
    let doc = s.wait(&id).await;
    assert_eq!(doc["status"], "succeeded", "{doc}");
    let warnings: Vec<&str> = doc["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings[0].contains("edges[3]") && warnings[0].contains("duplicate"),
        "{warnings:?}"
    );
    assert!(
        warnings[1].contains("vertices[3]") && warnings[1].contains("tube of another branch"),
        "{warnings:?}"
    );
    let (status, _, body) = s.bytes(&format!("/v1/jobs/{id}/skeleton")).await;
    assert_eq!(status, StatusCode::OK);
    let sk: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(sk["edges"].as_array().unwrap().len(), 2, "{sk}");
    s.stop().await;
}
