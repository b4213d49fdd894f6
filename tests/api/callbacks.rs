//! Completion callbacks: signed, retried, sent again after a restart, never to internal addresses.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_interrupted_callbacks_are_sent_again_after_a_restart() {
    use std::sync::{Arc, Mutex};
    let got: Arc<Mutex<Vec<String>>> = Arc::default();
    let receiver = {
        let got = got.clone();
        axum::Router::new().route(
            "/hook",
            axum::routing::post(move |headers: axum::http::HeaderMap| {
                let got = got.clone();
                async move {
                    let id = headers["webhook-id"].to_str().unwrap_or("").to_string();
                    got.lock().unwrap().push(id);
                    axum::http::StatusCode::NO_CONTENT
                }
            }),
        )
    };
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let hook = format!("http://{}/hook", listener.local_addr().unwrap());
    tokio::spawn(async move { axum::serve(listener, receiver).await });
    let dir = tempfile::tempdir().unwrap();
    let pending = |id: &str| -> i64 {
        let db = rusqlite::Connection::open(dir.path().join("tubehex.sqlite3")).unwrap();
        db.query_row(
            "SELECT callback_pending FROM jobs WHERE id = ?1",
            [id],
            |r| r.get(0),
        )
        .unwrap()
    };
    let delivered = |n: usize| {
        let got = got.clone();
        async move {
            let t = Instant::now();
            while got.lock().unwrap().len() < n {
                assert!(t.elapsed() < Duration::from_secs(20), "no delivery {n}");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    };
    // First run: delivered once, then marked done.
    let s = TestServer::on(dir.path(), |_| {}).await;
    let id = s
        .submit(&json!({ "skeleton": y_skeleton(), "options": coarse(), "callback_url": hook }))
        .await;
    assert_eq!(s.wait(&id).await["status"], "succeeded");
    delivered(1).await;
    let t = Instant::now();
    while pending(&id) != 0 {
        assert!(t.elapsed() < Duration::from_secs(10), "never marked done");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    s.stop().await;
    // A crash during the delivery leaves it pending (simulated on the stopped store).
    rusqlite::Connection::open(dir.path().join("tubehex.sqlite3"))
        .unwrap()
        .execute("UPDATE jobs SET callback_pending = 1 WHERE id = ?1", [&id])
        .unwrap();
    // Second run: sent again, same webhook-id, done again.
    let s = TestServer::on(dir.path(), |_| {}).await;
    delivered(2).await;
    assert_eq!(*got.lock().unwrap(), vec![id.clone(), id.clone()]);
    let t = Instant::now();
    while pending(&id) != 0 {
        assert!(t.elapsed() < Duration::from_secs(10), "never marked done");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    s.stop().await;
    // Third run: nothing pending, nothing sent.
    let s = TestServer::on(dir.path(), |_| {}).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(got.lock().unwrap().len(), 2);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_callbacks_may_not_reach_internal_addresses() {
    // The default: internal callback targets are refused at acceptance.
    let s = TestServer::with(|c| c.callbacks.allow_private = false).await;
    for url in [
        "http://127.0.0.1:9/hook",
        "http://[::1]:9/hook",
        "http://localhost:9/hook",
        "http://169.254.169.254/latest/meta-data",
        "http://10.0.0.7/hook",
    ] {
        let body = json!({"skeleton": y_skeleton(), "options": coarse(), "callback_url": url});
        let resp = s.post("/v1/jobs").json(&body).send().await.unwrap();
        let p = problem(resp, StatusCode::UNPROCESSABLE_ENTITY).await;
        let detail = p["detail"].as_str().unwrap();
        assert!(
            detail.contains("callback_url") && detail.contains("--allow-private-callbacks"),
            "{url}: {p}"
        );
    }
    // A public name is accepted (delivery fails later, never the job).
    let id = s
        .submit(&json!({"skeleton": y_skeleton(), "options": coarse(),
                        "callback_url": "https://hooks.example.invalid/x"}))
        .await;
    assert_eq!(s.wait(&id).await["status"], "succeeded");
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_callbacks_are_signed_and_retried() {
    use axum::http::HeaderMap;
    use std::sync::{Arc, Mutex};
    // A receiver that refuses the first delivery.
    type Got = Arc<Mutex<Vec<(HeaderMap, Vec<u8>)>>>;
    let got: Got = Arc::default();
    let receiver = {
        let got = got.clone();
        axum::Router::new().route(
            "/hook",
            axum::routing::post(move |headers: HeaderMap, body: axum::body::Bytes| {
                let got = got.clone();
                async move {
                    let mut g = got.lock().unwrap();
                    g.push((headers, body.to_vec()));
                    if g.len() == 1 {
                        axum::http::StatusCode::INTERNAL_SERVER_ERROR
                    } else {
                        axum::http::StatusCode::NO_CONTENT
                    }
                }
            }),
        )
    };
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let hook = format!("http://{}/hook", listener.local_addr().unwrap());
    tokio::spawn(async move { axum::serve(listener, receiver).await });
    let s = TestServer::with(|c| c.callbacks.secret = Some("s3cret".into())).await;
    let id = s
        .submit(&json!({ "skeleton": y_skeleton(), "options": coarse(), "callback_url": hook }))
        .await;
    // A callback to nowhere never fails its job.
    let dead = s
        .submit(&json!({ "skeleton": y_skeleton(), "options": coarse(), "callback_url": "http://127.0.0.1:9/none" }))
        .await;
    assert_eq!(s.wait(&id).await["status"], "succeeded");
    assert_eq!(s.wait(&dead).await["status"], "succeeded");
    let t = Instant::now();
    while got.lock().unwrap().len() < 2 {
        assert!(t.elapsed() < Duration::from_secs(10), "no retry");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (headers, body) = got.lock().unwrap()[1].clone();
    let doc: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(doc["id"], id.as_str());
    assert_eq!(doc["status"], "succeeded");
    assert_eq!(headers["webhook-id"], id.as_str());
    let ts: i64 = headers["webhook-timestamp"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let sig = headers["webhook-signature"].to_str().unwrap();
    assert_eq!(
        sig,
        tubehex::service::callback::signature(b"s3cret", &id, ts, &body)
    );
    // Independently: HMAC-SHA256 over "id.timestamp.body", base64.
    use hmac::Mac;
    let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(b"s3cret").unwrap();
    mac.update(format!("{id}.{ts}.").as_bytes());
    mac.update(&body);
    let expected = base64::engine::general_purpose::STANDARD.encode(mac.finalize().into_bytes());
    assert_eq!(sig, format!("v1,{expected}"));
    s.stop().await;
}
