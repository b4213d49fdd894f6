//! Jobs survive restarts, graceful shutdowns and kill -9 of the real binary.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_restart_keeps_every_job() {
    let dir = tempfile::tempdir().unwrap();
    // First run: no workers, so every job is still queued at shutdown.
    let s = TestServer::on(dir.path(), |c| c.workers = 0).await;
    let mut ids = Vec::new();
    for _ in 0..3 {
        ids.push(s.submit(&y_job()).await);
    }
    s.stop().await;
    // Second run: they run.
    let s = TestServer::on(dir.path(), |_| {}).await;
    let mut etags = Vec::new();
    for id in &ids {
        let doc = s.wait(id).await;
        assert_eq!(doc["status"], "succeeded");
        let (_, headers, _) = s.bytes(&format!("/v1/jobs/{id}/mesh")).await;
        etags.push(headers["etag"].clone());
    }
    s.stop().await;
    // Third run: the results are still there, unchanged.
    let s = TestServer::on(dir.path(), |_| {}).await;
    let resp = s.get("/v1/jobs?limit=100").send().await.unwrap();
    let list: Value = resp.json().await.unwrap();
    let listed: Vec<&str> = list["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap())
        .collect();
    let newest_first: Vec<&str> = ids.iter().rev().map(String::as_str).collect();
    assert_eq!(listed, newest_first);
    for (id, etag) in ids.iter().zip(&etags) {
        let (_, doc) = s.job(id).await;
        let q = check_result(&s, id, &doc).await;
        assert_eq!(q["inverted_count"], 0);
        let (_, headers, _) = s.bytes(&format!("/v1/jobs/{id}/mesh")).await;
        assert_eq!(&headers["etag"], etag);
    }
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_shutdown_requeues_running_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::on(dir.path(), |c| {
        c.workers = 1;
        c.shutdown_grace = Duration::ZERO;
    })
    .await;
    // A job of seconds: the tree with the full pipeline.
    let tree: Value = serde_json::from_slice(&read_data("tree")).unwrap();
    let body = json!({ "skeleton": tree });
    let id = s.submit(&body).await;
    let t = Instant::now();
    while s.job(&id).await.1["status"] == "queued" {
        assert!(t.elapsed() < Duration::from_secs(30));
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    s.stop().await;
    // Stopped while running: back in the queue, the attempt not counted.
    let s = TestServer::on(dir.path(), |c| c.workers = 0).await;
    let (_, doc) = s.job(&id).await;
    if doc["status"] == "succeeded" {
        eprintln!("the job finished before the shutdown reached it");
    } else {
        assert_eq!(doc["status"], "queued", "{doc}");
        assert_eq!(doc["attempts"], 0, "{doc}");
    }
    s.stop().await;
    // Next start: it runs again, as its first attempt (then cancel it: it is long).
    let s = TestServer::on(dir.path(), |_| {}).await;
    let t = Instant::now();
    let doc = loop {
        let (_, doc) = s.job(&id).await;
        if doc["status"] != "queued" {
            break doc;
        }
        assert!(t.elapsed() < Duration::from_secs(30));
        tokio::time::sleep(Duration::from_millis(5)).await;
    };
    assert_eq!(doc["attempts"], 1, "{doc}");
    if doc["status"] == "running" {
        s.post(&format!("/v1/jobs/{id}/cancel"))
            .send()
            .await
            .unwrap();
        assert_eq!(s.wait(&id).await["status"], "canceled");
    } else {
        assert_eq!(doc["status"], "succeeded", "{doc}");
    }
    s.stop().await;
}

/// Starts the real binary on an ephemeral port; returns the child and its address.
async fn spawn_binary(dir: &Path) -> (tokio::process::Child, String) {
    use tokio::io::AsyncBufReadExt;
    let mut child = tokio::process::Command::new(env!("CARGO_BIN_EXE_tubehex"))
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--workers",
            "1",
            "--threads",
            "1",
        ])
        .arg("--data-dir")
        .arg(dir)
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let mut lines = tokio::io::BufReader::new(stderr).lines();
    let addr = tokio::time::timeout(Duration::from_secs(30), async {
        while let Some(line) = lines.next_line().await.unwrap() {
            if let Some(rest) = line.split("addr=").nth(1) {
                return rest.split_whitespace().next().unwrap().to_string();
            }
        }
        panic!("the server exited before listening");
    })
    .await
    .expect("the server listens within 30 s");
    // Keep draining stderr so the child never blocks on a full pipe.
    tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
    (child, format!("http://{addr}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_kill_9_loses_no_accepted_job() {
    let dir = tempfile::tempdir().unwrap();
    let (mut child, base) = spawn_binary(dir.path()).await;
    let client = reqwest::Client::new();
    let tree: Value = serde_json::from_slice(&read_data("tree")).unwrap();
    let mut ids = Vec::new();
    for i in 0..20 {
        let skeleton = if i % 3 == 0 {
            tree.clone()
        } else {
            y_skeleton()
        };
        let resp = client
            .post(format!("{base}/v1/jobs"))
            .json(&json!({ "skeleton": skeleton, "options": coarse() }))
            .send()
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::ACCEPTED);
        let doc: Value = resp.json().await.unwrap();
        ids.push(doc["id"].as_str().unwrap().to_string());
    }
    child.start_kill().unwrap(); // SIGKILL
    child.wait().await.unwrap();
    let (mut child, base) = spawn_binary(dir.path()).await;
    for id in &ids {
        let t = Instant::now();
        loop {
            let resp = client
                .get(format!("{base}/v1/jobs/{id}"))
                .send()
                .await
                .unwrap();
            assert_eq!(resp.status(), StatusCode::OK, "job {id} lost");
            let doc: Value = resp.json().await.unwrap();
            if doc["status"] == "succeeded" {
                break;
            }
            assert!(
                matches!(doc["status"].as_str(), Some("queued" | "running")),
                "{doc}"
            );
            assert!(t.elapsed() < Duration::from_secs(120), "{doc}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    // SIGTERM: a graceful exit with status 0.
    let pid = child.id().unwrap().to_string();
    // The shell's builtin `kill`: no procps needed.
    let killed = std::process::Command::new("sh")
        .args(["-c", &format!("kill -TERM {pid}")])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = tokio::time::timeout(Duration::from_secs(30), child.wait())
        .await
        .expect("exits within 30 s of SIGTERM")
        .unwrap();
    assert!(status.success(), "{status}");
}
