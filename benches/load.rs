//! Load benchmark of the HTTP service (not a timed test): starts the real `tubehex serve`
//! binary on a loopback port with a fresh data folder, then N concurrent clients each submit
//! small jobs and poll them to completion. Reports jobs/s, p50/p99 latency of
//! `GET /v1/jobs/{id}` and of `POST /v1/jobs`, and the server's peak memory (VmHWM).
//!
//! ```text
//! cargo bench --bench load                     # 16 clients × 25 coarse jobs
//! LOAD_CLIENTS=64 LOAD_JOBS=10 cargo bench --bench load
//! LOAD_PIPELINE=full LOAD_CLIENTS=8 LOAD_JOBS=4 cargo bench --bench load
//! ```
//!
//! LOAD_PIPELINE=coarse (default) meshes with `MeshOptions::COARSE` (about a millisecond of
//! meshing: the numbers are the service's own cost); `full` uses the default pipeline
//! (subdivision, padding, fitting, optimization: about a second of CPU per job).
//!
//! Bounded: LOAD_CLIENTS × LOAD_JOBS jobs and at most LOAD_MAX_SECS (default 300) seconds;
//! traffic goes to 127.0.0.1 only.

use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio::io::AsyncBufReadExt;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A small Y skeleton (three branches), a few hundred hexes after resampling.
fn skeleton(i: usize) -> Value {
    let len = 2.0 + (i % 5) as f64 * 0.25; // vary the input a little
    json!({
        "vertices": [[0, 0, 0], [len, 0, 0], [-0.5 * len, 0.866 * len, 0],
                     [-0.5 * len, -0.866 * len, 0]],
        "radius": 0.3,
        "edges": [[0, 1], [0, 2], [0, 3]]
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
}

#[derive(Default)]
struct ClientStats {
    jobs: usize,
    failed: usize,
    get_ms: Vec<f64>,
    post_ms: Vec<f64>,
    rejected: usize,
}

async fn client(
    http: reqwest::Client,
    base: String,
    index: usize,
    jobs: usize,
    options: Value,
    deadline: Instant,
) -> ClientStats {
    let mut stats = ClientStats::default();
    for j in 0..jobs {
        if Instant::now() > deadline {
            break;
        }
        let t = Instant::now();
        let resp = match http
            .post(format!("{base}/v1/jobs"))
            .json(&json!({ "skeleton": skeleton(index * jobs + j), "options": options }))
            .send()
            .await
        {
            Ok(r) => r,
            Err(_) => {
                stats.failed += 1;
                continue;
            }
        };
        stats.post_ms.push(t.elapsed().as_secs_f64() * 1e3);
        if resp.status() == reqwest::StatusCode::SERVICE_UNAVAILABLE {
            stats.rejected += 1;
            tokio::time::sleep(Duration::from_millis(200)).await;
            continue;
        }
        let doc: Value = match resp.json().await {
            Ok(d) => d,
            Err(_) => {
                stats.failed += 1;
                continue;
            }
        };
        let Some(id) = doc["id"].as_str().map(str::to_string) else {
            stats.failed += 1;
            continue;
        };
        loop {
            if Instant::now() > deadline {
                return stats;
            }
            let t = Instant::now();
            let resp = http.get(format!("{base}/v1/jobs/{id}")).send().await;
            let doc: Value = match resp {
                Ok(r) => r.json().await.unwrap_or(Value::Null),
                Err(_) => Value::Null,
            };
            stats.get_ms.push(t.elapsed().as_secs_f64() * 1e3);
            match doc["status"].as_str() {
                Some("succeeded") => {
                    stats.jobs += 1;
                    break;
                }
                Some("failed" | "canceled") | None => {
                    stats.failed += 1;
                    break;
                }
                _ => tokio::time::sleep(Duration::from_millis(20)).await,
            }
        }
    }
    stats
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let clients = env_usize("LOAD_CLIENTS", 16);
    let jobs = env_usize("LOAD_JOBS", 25);
    let max_secs = env_usize("LOAD_MAX_SECS", 300) as u64;
    let pipeline = std::env::var("LOAD_PIPELINE").unwrap_or_else(|_| "coarse".into());
    let options = match pipeline.as_str() {
        "full" => json!({}),
        _ => json!({"subdivision_levels": 0, "pad": false, "optimize": false}),
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let mut child = tokio::process::Command::new(env!("CARGO_BIN_EXE_tubehex"))
        .args(["serve", "--addr", "127.0.0.1:0"])
        .arg("--data-dir")
        .arg(dir.path())
        .env("RUST_LOG", "info,tower_http=warn")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .expect("starts tubehex serve");
    let pid = child.id().expect("pid");
    let stderr = child.stderr.take().expect("stderr");
    let mut lines = tokio::io::BufReader::new(stderr).lines();
    let mut addr = None;
    while let Ok(Some(line)) = lines.next_line().await {
        if let Some(rest) = line.split("addr=").nth(1) {
            addr = rest.split_whitespace().next().map(str::to_string);
            break;
        }
    }
    let Some(addr) = addr else {
        eprintln!("the server did not start");
        std::process::exit(1);
    };
    tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
    let base = format!("http://{addr}");
    let http = reqwest::Client::builder()
        .pool_max_idle_per_host(clients)
        .build()
        .expect("client");
    let idle_rss = peak_rss_kib(pid).unwrap_or(0);
    println!(
        "load: {clients} clients x {jobs} {pipeline} jobs against tubehex serve (pid {pid}, {} cores)",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let start = Instant::now();
    let deadline = start + Duration::from_secs(max_secs);
    let tasks: Vec<_> = (0..clients)
        .map(|i| {
            tokio::spawn(client(
                http.clone(),
                base.clone(),
                i,
                jobs,
                options.clone(),
                deadline,
            ))
        })
        .collect();
    let mut total = ClientStats::default();
    for t in tasks {
        if let Ok(s) = t.await {
            total.jobs += s.jobs;
            total.failed += s.failed;
            total.rejected += s.rejected;
            total.get_ms.extend(s.get_ms);
            total.post_ms.extend(s.post_ms);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let peak = peak_rss_kib(pid).unwrap_or(0);
    let _ = child.start_kill();
    let _ = child.wait().await;
    total.get_ms.sort_by(f64::total_cmp);
    total.post_ms.sort_by(f64::total_cmp);
    println!(
        "jobs: {} succeeded, {} failed, {} rejected (503) in {wall:.2} s = {:.1} jobs/s",
        total.jobs,
        total.failed,
        total.rejected,
        total.jobs as f64 / wall
    );
    println!(
        "GET /v1/jobs/{{id}}: {} requests, p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        total.get_ms.len(),
        percentile(&total.get_ms, 0.50),
        percentile(&total.get_ms, 0.99),
        total.get_ms.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "POST /v1/jobs: {} requests, p50 {:.2} ms, p99 {:.2} ms",
        total.post_ms.len(),
        percentile(&total.post_ms, 0.50),
        percentile(&total.post_ms, 0.99)
    );
    println!(
        "server peak memory (VmHWM): {:.1} MiB (after start-up: {:.1} MiB)",
        peak as f64 / 1024.0,
        idle_rss as f64 / 1024.0
    );
}
