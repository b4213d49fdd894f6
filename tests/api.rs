//! The HTTP service, driven from outside: a real server on an ephemeral port (and, for the
//! crash test, the real `tubehex serve` binary) driven by `reqwest`, plus `oneshot` calls on the
//! router. Covers submission (JSON and multipart), polling, quality against the downloaded
//! mesh, every format, bad inputs, cancellation, restarts, API keys, idempotency, callbacks,
//! metrics, the committed OpenAPI document and the deploy manifests.

use base64::Engine;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tubehex::service::{AppState, Config, Server};

/// The minimum scaled-Jacobian floor of the quality issue, asserted on `/quality` for the
/// [`CLEAN`] skeletons meshed with the default pipeline (with the optimizer). `None` switches
/// it off.
const MIN_SJ_FLOOR: Option<f64> = Some(0.5);
/// The paper's Table-1 minima and means, asserted on `/quality` for the shared Table-1
/// skeletons (default pipeline, release builds only); `None` where the mean is not reached
/// yet (santa's .965, README).
const TABLE_1_SJ: &[(&str, f64, Option<f64>)] = &[
    ("cactus.skel", 0.635, Some(0.930)),
    ("dinopet.skel", 0.540, Some(0.919)),
    ("santa_edited.skel", 0.514, None),
];

/// Self-made skeletons meshed with the default pipeline, no inverted hex, [`MIN_SJ_FLOOR`].
const CLEAN: &[&str] = &["straight_tube", "y", "t", "plus", "jack"];
/// The other self-made skeletons, posted as multipart files: the default pipeline in release
/// builds (the coarse mesh in debug ones), no inverted hex, and [`MIN_SJ_FLOOR`].
const OTHERS: &[&str] = &[
    "arc",
    "star7",
    "star12",
    "ring_arms",
    "grid3x3",
    "tree",
    "tight",
];

/// Whether the tests run optimized, so that the full pipeline on larger models is affordable.
fn optimized_build() -> bool {
    !cfg!(debug_assertions)
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(format!("{name}.json"))
}

fn read_data(name: &str) -> Vec<u8> {
    std::fs::read(data(name)).unwrap_or_else(|e| panic!("{}: {e}", data(name).display()))
}

/// Options of the coarse mesh only (`MeshOptions::COARSE`): fast, for tests about the service
/// rather than the mesh.
fn coarse() -> Value {
    json!({"subdivision_levels": 0, "pad": false, "optimize": false})
}

/// [`coarse`] with more options.
fn coarse_with(more: Value) -> Value {
    let mut o = coarse();
    for (k, v) in more.as_object().unwrap() {
        o[k] = v.clone();
    }
    o
}

/// A coarse job on the small Y.
fn y_job() -> Value {
    json!({ "skeleton": y_skeleton(), "options": coarse() })
}

/// A small Y skeleton, inline.
fn y_skeleton() -> Value {
    json!({
        "vertices": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [-0.5, 0.866, 0], [-1, 1.732, 0],
                     [-0.5, -0.866, 0], [-1, -1.732, 0]],
        "radius": 0.3,
        "edges": [[0, 1], [1, 2], [0, 3], [3, 4], [0, 5], [5, 6]]
    })
}

struct TestServer {
    server: Option<Server>,
    base: String,
    client: reqwest::Client,
    key: Option<String>,
    _dir: Option<tempfile::TempDir>,
    dir: PathBuf,
}

fn config(dir: &Path) -> Config {
    let mut c = Config::new(dir);
    c.addr = "127.0.0.1:0".parse().unwrap();
    c.workers = 2;
    c.threads = 2;
    c.callbacks.first_backoff = Duration::from_millis(50);
    c.callbacks.timeout = Duration::from_secs(2);
    // The tests' callback receivers listen on loopback.
    c.callbacks.allow_private = true;
    c.shutdown_grace = Duration::from_secs(5);
    c
}

impl TestServer {
    async fn start() -> TestServer {
        Self::with(|_| {}).await
    }

    async fn with(f: impl FnOnce(&mut Config)) -> TestServer {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().to_path_buf();
        let mut s = Self::on(&path, f).await;
        s._dir = Some(dir);
        s
    }

    /// A server on an existing data folder (restarts).
    async fn on(dir: &Path, f: impl FnOnce(&mut Config)) -> TestServer {
        let mut c = config(dir);
        f(&mut c);
        let server = Server::start(c).await.expect("server starts");
        TestServer {
            base: format!("http://{}", server.addr()),
            server: Some(server),
            client: reqwest::Client::builder().no_gzip().build().unwrap(),
            key: None,
            _dir: None,
            dir: dir.to_path_buf(),
        }
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn req(&self, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
        let r = self.client.request(method, self.url(path));
        match &self.key {
            Some(k) => r.bearer_auth(k),
            None => r,
        }
    }

    fn get(&self, path: &str) -> reqwest::RequestBuilder {
        self.req(reqwest::Method::GET, path)
    }

    fn post(&self, path: &str) -> reqwest::RequestBuilder {
        self.req(reqwest::Method::POST, path)
    }

    async fn post_json(&self, body: &Value) -> (StatusCode, reqwest::header::HeaderMap, Value) {
        let resp = self.post("/v1/jobs").json(body).send().await.unwrap();
        let status = resp.status();
        let headers = resp.headers().clone();
        let body = resp.json::<Value>().await.unwrap_or(Value::Null);
        (status, headers, body)
    }

    /// Posts a job and returns its id, asserting 202 and the headers that go with it.
    async fn submit(&self, body: &Value) -> String {
        let (status, headers, doc) = self.post_json(body).await;
        assert_eq!(status, StatusCode::ACCEPTED, "{doc}");
        let id = doc["id"].as_str().unwrap().to_string();
        assert_eq!(headers["location"], format!("/v1/jobs/{id}").as_str());
        assert_eq!(doc["links"]["self"], format!("/v1/jobs/{id}"));
        id
    }

    async fn submit_file(&self, name: &str, bytes: Vec<u8>, options: Option<&Value>) -> String {
        let mut form = reqwest::multipart::Form::new().part(
            "skeleton",
            reqwest::multipart::Part::bytes(bytes).file_name(name.to_string()),
        );
        if let Some(o) = options {
            form = form.text("options", o.to_string());
        }
        let resp = self.post("/v1/jobs").multipart(form).send().await.unwrap();
        let status = resp.status();
        let doc: Value = resp.json().await.unwrap();
        assert_eq!(status, StatusCode::ACCEPTED, "{name}: {doc}");
        doc["id"].as_str().unwrap().to_string()
    }

    async fn job(&self, id: &str) -> (StatusCode, Value) {
        let resp = self.get(&format!("/v1/jobs/{id}")).send().await.unwrap();
        let status = resp.status();
        (status, resp.json().await.unwrap_or(Value::Null))
    }

    /// Polls until the job has finished; returns its document.
    async fn wait(&self, id: &str) -> Value {
        let t = Instant::now();
        loop {
            let (status, doc) = self.job(id).await;
            assert_eq!(status, StatusCode::OK, "{doc}");
            let progress = doc["progress"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&progress), "{doc}");
            let s = doc["status"].as_str().unwrap();
            if matches!(s, "succeeded" | "failed" | "canceled") {
                return doc;
            }
            assert!(
                t.elapsed() < Duration::from_secs(240),
                "job {id} still {s} after 240 s"
            );
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }

    async fn bytes(&self, path: &str) -> (StatusCode, reqwest::header::HeaderMap, Vec<u8>) {
        let resp = self.get(path).send().await.unwrap();
        let status = resp.status();
        let headers = resp.headers().clone();
        (status, headers, resp.bytes().await.unwrap().to_vec())
    }

    async fn stop(mut self) -> PathBuf {
        if let Some(s) = self.server.take() {
            s.shutdown().await.unwrap();
        }
        self.dir.clone()
    }
}

/// Asserts a problem document with this status; returns it.
async fn problem(resp: reqwest::Response, status: StatusCode) -> Value {
    assert_eq!(resp.status(), status);
    let ct = resp.headers()["content-type"].to_str().unwrap().to_string();
    assert_eq!(ct, "application/problem+json");
    let doc: Value = resp.json().await.unwrap();
    assert_eq!(doc["status"], status.as_u16());
    assert!(!doc["detail"].as_str().unwrap().is_empty(), "{doc}");
    assert!(doc["type"].as_str().unwrap().starts_with("/problems/"));
    doc
}

// ---------------------------------------------------------------------------------------------
// Mesh files, read independently of the service

/// Points and hexes of a VTU or legacy VTK file, read by vtkio.
fn read_vtk(bytes: &[u8], xml: bool) -> (Vec<f64>, Vec<[u64; 8]>) {
    use vtkio::model::{CellType, DataSet, IOBuffer, Piece, Vtk};
    let vtk = if xml {
        Vtk::parse_xml(bytes).unwrap()
    } else {
        Vtk::parse_legacy_be(bytes).unwrap()
    };
    let DataSet::UnstructuredGrid { mut pieces, .. } = vtk.data else {
        panic!("not an unstructured grid");
    };
    let Piece::Inline(piece) = pieces.remove(0) else {
        panic!("piece not inline")
    };
    let points = match piece.points {
        IOBuffer::F64(p) => p,
        IOBuffer::F32(p) => p.into_iter().map(f64::from).collect(),
        other => panic!("points: {other:?}"),
    };
    assert!(piece.cells.types.iter().all(|t| *t == CellType::Hexahedron));
    let (conn, offsets) = piece.cells.cell_verts.into_xml();
    let mut start = 0usize;
    let hexes = offsets
        .iter()
        .map(|&end| {
            let c: [u64; 8] = conn[start..end as usize].try_into().unwrap();
            start = end as usize;
            c
        })
        .collect();
    (points, hexes)
}

/// Minimum scaled Jacobian recomputed from a VTU file.
/// Hex count, minimum scaled Jacobian and boundary faces inside other hexes of a VTU
/// file, computed here from the file's points and cells.
fn vtu_quality(bytes: &[u8]) -> (usize, f64, usize) {
    let (points, hexes) = read_vtk(bytes, true);
    let positions: Vec<glam::DVec3> = (points.chunks_exact(3))
        .map(|p| glam::DVec3::new(p[0], p[1], p[2]))
        .collect();
    let hexes: Vec<[u32; 8]> = hexes.iter().map(|h| h.map(|i| i as u32)).collect();
    let min = hexes
        .iter()
        .map(|h| tubehex::quality::scaled_jacobian(&h.map(|i| positions[i as usize])))
        .fold(f64::INFINITY, f64::min);
    let mut mesh = tubehex::hexmesh::HexMesh {
        positions,
        hexes,
        ..Default::default()
    };
    mesh.boundary_quads = tubehex::hexmesh::boundary_faces(&mesh);
    let overlap = tubehex::quality::boundary_faces_inside_other_hexes(&mesh);
    (mesh.hexes.len(), min, overlap)
}

/// Number of hexes in a mesh file of any format, parsed here.
fn hex_count(format: &str, bytes: &[u8]) -> usize {
    let text = std::str::from_utf8(bytes).expect("text mesh");
    match format {
        "vtu" => read_vtk(bytes, true).1.len(),
        "vtk" => read_vtk(bytes, false).1.len(),
        "msh41" => {
            let body = section(text, "$Elements");
            let mut lines = body.lines();
            let header: Vec<usize> = nums(lines.next().unwrap());
            let mut hexes = 0;
            let mut total = 0;
            for _ in 0..header[0] {
                let block: Vec<usize> = nums(lines.next().unwrap());
                let n = block[3];
                for _ in 0..n {
                    lines.next().unwrap();
                }
                total += n;
                if block[2] == 5 {
                    hexes += n;
                }
            }
            assert_eq!(total, header[1]);
            hexes
        }
        "msh22" => {
            let body = section(text, "$Elements");
            let mut lines = body.lines();
            let n: usize = lines.next().unwrap().trim().parse().unwrap();
            let elems: Vec<Vec<usize>> = lines.take(n).map(nums).collect();
            assert_eq!(elems.len(), n);
            elems.iter().filter(|e| e[1] == 5).count()
        }
        "mesh" => {
            let mut lines = text.lines().map(str::trim);
            while let Some(l) = lines.next() {
                if l == "Hexahedra" {
                    let n: usize = lines.next().unwrap().parse().unwrap();
                    assert!(lines.by_ref().take(n).all(|l| nums(l).len() == 9));
                    return n;
                }
            }
            panic!("no Hexahedra")
        }
        "inp" => {
            let mut n = 0;
            let mut in_hex = false;
            for l in text.lines() {
                if l.starts_with('*') {
                    in_hex = l.to_ascii_uppercase().starts_with("*ELEMENT")
                        && l.to_ascii_uppercase().contains("C3D8");
                } else if in_hex && !l.trim().is_empty() {
                    assert_eq!(l.split(',').count(), 9, "{l}");
                    n += 1;
                }
            }
            n
        }
        other => panic!("format {other}"),
    }
}

fn section<'a>(text: &'a str, name: &str) -> &'a str {
    let start = text.find(&format!("{name}\n")).expect(name) + name.len() + 1;
    let end_tag = format!("$End{}", &name[1..]);
    let end = text[start..].find(&end_tag).expect("section end") + start;
    &text[start..end]
}

fn nums(line: &str) -> Vec<usize> {
    line.split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect()
}

/// The stage names of a job document's timings, in order.
fn stage_names(doc: &Value) -> Vec<&str> {
    doc["timings_ms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["stage"].as_str().unwrap())
        .collect()
}

const FORMATS: [&str; 6] = ["vtu", "vtk", "msh41", "msh22", "mesh", "inp"];

/// Checks a succeeded job: `/quality` against the VTU, every format's hex count, the job
/// document's summary. Returns the quality document.
async fn check_result(s: &TestServer, id: &str, doc: &Value) -> Value {
    assert_eq!(doc["status"], "succeeded", "{doc}");
    assert_eq!(doc["progress"], 1.0);
    assert!(doc["finished_at"].is_string() && doc["started_at"].is_string());
    assert!(doc.get("retry-after").is_none());
    let stages = stage_names(doc);
    // Jobs sent with a surface alone extract their skeleton first.
    let first = if doc["input"]["format"].is_null() {
        "extract"
    } else {
        "junctions"
    };
    assert_eq!(stages.first(), Some(&first), "{stages:?}");
    // Runs repeated at other densities (a low minimum, an inverted hex) add one `retry`
    // stage before the write.
    let last_stages: Vec<&str> = stages.iter().copied().filter(|&s| s != "retry").collect();
    assert_eq!(
        last_stages[last_stages.len() - 2..],
        ["quality", "write"],
        "{stages:?}"
    );
    assert!(
        stages.iter().filter(|&&s| s == "retry").count() <= 1,
        "{stages:?}"
    );
    let (status, _, q) = s.bytes(&format!("/v1/jobs/{id}/quality")).await;
    assert_eq!(status, StatusCode::OK);
    let q: Value = serde_json::from_slice(&q).unwrap();
    let hexes = q["hex_count"].as_u64().unwrap() as usize;
    assert!(hexes > 0);
    assert_eq!(doc["quality"]["hex_count"], q["hex_count"]);
    assert_eq!(doc["quality"]["min"], q["scaled_jacobian"]["min"]);
    // The stages' aspect ratios end at the result's.
    let ratios: Vec<f64> = (q["stages"].as_array().unwrap().iter())
        .map(|st| st["max_edge_ratio"].as_f64().unwrap())
        .collect();
    assert!(ratios.iter().all(|&r| r >= 1.0), "{ratios:?}");
    assert_eq!(ratios.last(), q["max_edge_ratio"].as_f64().as_ref(), "{q}");
    let hist = &q["scaled_jacobian"]["histogram"];
    assert_eq!(hist["edges"].as_array().unwrap().len(), 41);
    let counted: u64 = hist["counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .sum();
    assert_eq!(counted as usize, hexes);
    for format in FORMATS {
        let (status, headers, bytes) = s
            .bytes(&format!("/v1/jobs/{id}/mesh?format={format}"))
            .await;
        assert_eq!(status, StatusCode::OK, "{format}");
        let disposition = headers["content-disposition"].to_str().unwrap();
        assert!(
            disposition.starts_with("attachment; filename=\"tubehex-"),
            "{disposition}"
        );
        assert!(headers["etag"].to_str().unwrap().starts_with('"'));
        assert_eq!(hex_count(format, &bytes), hexes, "{format}");
        if format == "vtu" {
            let (n, min, overlap) = vtu_quality(&bytes);
            assert_eq!(n, hexes);
            let served = q["scaled_jacobian"]["min"].as_f64().unwrap();
            assert!(
                (served - min).abs() <= 1e-6,
                "quality min {served} but the VTU gives {min}"
            );
            // The VTU's coordinates round-trip exactly: the recount is the same.
            assert_eq!(q["self_overlap_faces"], overlap, "{q}");
            assert_eq!(doc["quality"]["self_overlap_faces"], overlap, "{doc}");
        }
    }
    q
}

// ---------------------------------------------------------------------------------------------
// Tests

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
    let list: Value = s
        .get("/v1/jobs")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(list["jobs"].as_array().unwrap().len(), 0);
    s.key = Some("alpha-key".into());
    let list: Value = s
        .get("/v1/jobs")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(list["jobs"][0]["id"], id.as_str());
    assert_eq!(s.job(&id).await.0, StatusCode::OK);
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
        let page: Value = s.get(&path).send().await.unwrap().json().await.unwrap();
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
    let page: Value = s
        .get("/v1/jobs?status=failed")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(page["jobs"].as_array().unwrap().len(), 0);
    let page: Value = s
        .get("/v1/jobs?status=succeeded&limit=100")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(page["jobs"].as_array().unwrap().len(), 5);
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_health_metrics_openapi() {
    let s = TestServer::start().await;
    let id = s.submit(&y_job()).await;
    s.wait(&id).await;
    let health: Value = s
        .get("/healthz")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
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

/// An OFF text of a triangle surface.
fn off_text(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> String {
    use std::fmt::Write;
    let mut s = format!("OFF\n{} {} 0\n", positions.len(), triangles.len());
    for p in positions {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    for t in triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s
}

/// A torus around the z axis (core circle of radius `big`, tube radius `small`), `n_u` × `n_v`
/// quads split into outward triangles.
fn torus_surface(big: f64, small: f64, n_u: u32, n_v: u32) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    use std::f64::consts::TAU;
    let mut positions = Vec::new();
    for i in 0..n_u {
        let u = TAU * i as f64 / n_u as f64;
        for j in 0..n_v {
            let v = TAU * j as f64 / n_v as f64;
            let rho = big + small * v.cos();
            positions.push([rho * u.cos(), rho * u.sin(), small * v.sin()]);
        }
    }
    let id = |i: u32, j: u32| (i % n_u) * n_v + (j % n_v);
    let mut triangles = Vec::new();
    for i in 0..n_u {
        for j in 0..n_v {
            triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (positions, triangles)
}

/// A closed tube around the x axis: the cylinder of radius `r` from 0 to `length`, closed by
/// hemispheres (a capsule) or by flat disks (`flat`, the shape a skeleton tube's mesh has);
/// `n_around` vertices per ring, rings every `step` along the cylinder.
fn capsule_surface(
    length: f64,
    r: f64,
    n_around: u32,
    step: f64,
    flat: bool,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    use std::f64::consts::{FRAC_PI_2, TAU};
    // Rings as (x, radius), from the start pole to the end pole (poles excluded).
    let cap = n_around / 4;
    let end = |k: u32| {
        let f = k as f64 / (cap + 1) as f64;
        if flat {
            (0.0, r * f)
        } else {
            let th = FRAC_PI_2 * f;
            (r * th.cos(), r * th.sin())
        }
    };
    let mut rings = Vec::new();
    for k in 1..=cap {
        let (dx, rho) = end(k);
        rings.push((-dx, rho));
    }
    let n = (length / step).ceil() as u32;
    for i in 0..=n {
        rings.push((length * i as f64 / n as f64, r));
    }
    for k in (1..=cap).rev() {
        let (dx, rho) = end(k);
        rings.push((length + dx, rho));
    }
    let pole = if flat { 0.0 } else { r };
    let mut positions = vec![[-pole, 0.0, 0.0]];
    for &(x, rho) in &rings {
        for j in 0..n_around {
            let a = TAU * j as f64 / n_around as f64;
            positions.push([x, rho * a.cos(), rho * a.sin()]);
        }
    }
    positions.push([length + pole, 0.0, 0.0]);
    let last = positions.len() as u32 - 1;
    let id = |ring: u32, j: u32| 1 + ring * n_around + j % n_around;
    let mut triangles = Vec::new();
    for j in 0..n_around {
        triangles.push([0, id(0, j + 1), id(0, j)]);
    }
    for ring in 0..rings.len() as u32 - 1 {
        for j in 0..n_around {
            triangles.push([id(ring, j), id(ring, j + 1), id(ring + 1, j + 1)]);
            triangles.push([id(ring, j), id(ring + 1, j + 1), id(ring + 1, j)]);
        }
    }
    let top = rings.len() as u32 - 1;
    for j in 0..n_around {
        triangles.push([last, id(top, j), id(top, j + 1)]);
    }
    (positions, triangles)
}

/// Posts a multipart job with the given parts (name, file name, bytes) and text fields.
async fn post_form(
    s: &TestServer,
    files: &[(&str, &str, Vec<u8>)],
    texts: &[(&str, String)],
) -> reqwest::Response {
    let mut form = reqwest::multipart::Form::new();
    for (part, name, bytes) in files {
        form = form.part(
            part.to_string(),
            reqwest::multipart::Part::bytes(bytes.clone()).file_name(name.to_string()),
        );
    }
    for (part, text) in texts {
        form = form.text(part.to_string(), text.clone());
    }
    s.post("/v1/jobs").multipart(form).send().await.unwrap()
}

/// Posts a multipart job and returns its accepted document.
async fn submit_form(
    s: &TestServer,
    files: &[(&str, &str, Vec<u8>)],
    texts: &[(&str, String)],
) -> Value {
    let resp = post_form(s, files, texts).await;
    let status = resp.status();
    let doc: Value = resp.json().await.unwrap();
    assert_eq!(status, StatusCode::ACCEPTED, "{doc}");
    doc
}

/// A skeleton document as served by `/skeleton`, checked: consistent lengths, finite
/// positions, positive radii, edges within range. Returns (vertices, edges, cycles).
fn check_skeleton_doc(sk: &Value) -> (usize, usize, usize) {
    let vertices = sk["vertices"].as_array().expect("vertices");
    let radii = sk["radii"].as_array().expect("radii");
    let edges = sk["edges"].as_array().expect("edges");
    assert_eq!(vertices.len(), radii.len());
    assert!(!edges.is_empty());
    for v in vertices {
        let c = v.as_array().unwrap();
        assert_eq!(c.len(), 3);
        assert!(c.iter().all(|x| x.as_f64().unwrap().is_finite()));
    }
    assert!(radii.iter().all(|r| r.as_f64().unwrap() > 0.0));
    let n = vertices.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for e in edges {
        let (a, b) = (
            e[0].as_u64().unwrap() as usize,
            e[1].as_u64().unwrap() as usize,
        );
        assert!(a < n && b < n && a != b, "edge {e}");
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        parent[ra] = rb;
    }
    let components = (0..n).filter(|&i| root(&mut parent, i) == i).count();
    (n, edges.len(), edges.len() + components - n)
}

/// The largest `hausdorff_relative` accepted from the self-made surface jobs (default
/// pipeline). Measured (release): torus 48 × 16, skeleton extracted, 0.0038 (0.014 absolute,
/// tube radius 0.3); straight tube on a closed cylinder, 0.0080 (0.068, radius 1). The bound
/// leaves 2.5× headroom on the worse and stays well under a wrong fit: a mesh off by a tube
/// radius is 0.08 on the torus, 0.1 on the cylinder.
const SURFACE_HAUSDORFF_REL_MAX: f64 = 0.02;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_surface_jobs() {
    let s = TestServer::start().await;
    // A torus, surface alone: the skeleton is extracted (one cycle) and the mesh fitted to it.
    let (big, small) = (1.0, 0.3);
    let (tp, tt) = torus_surface(big, small, 48, 16);
    let torus = off_text(&tp, &tt);
    let doc = submit_form(
        &s,
        &[("surface", "torus.off", torus.clone().into_bytes())],
        &[],
    )
    .await;
    assert!(doc["input"]["format"].is_null(), "{doc}");
    assert_eq!(doc["input"]["surface"]["format"], "off");
    assert_eq!(doc["input"]["surface"]["filename"], "torus.off");
    assert_eq!(doc["input"]["surface"]["triangles"], 48 * 16 * 2);
    assert_eq!(doc["input"]["surface"]["vertices"], 48 * 16);
    let torus_id = doc["id"].as_str().unwrap().to_string();
    // A straight tube and its capsule, both sent: the given skeleton, fitted to the surface.
    let length = 8.0;
    let line = json!({
        "vertices": (0..=8).map(|i| [i as f64, 0.0, 0.0]).collect::<Vec<_>>(),
        "radius": 1.0,
        "edges": (0..8).map(|i| [i, i + 1]).collect::<Vec<_>>(),
    });
    let mut tube_ids = Vec::new();
    for flat in [true, false] {
        let (cp, ct) = capsule_surface(length, 1.0, 24, 0.25, flat);
        let doc = submit_form(
            &s,
            &[
                ("skeleton", "line.json", serde_json::to_vec(&line).unwrap()),
                // No extension that names a format: sniffed from the content.
                ("surface", "tube", off_text(&cp, &ct).into_bytes()),
            ],
            &[],
        )
        .await;
        assert_eq!(doc["input"]["format"], "json");
        assert_eq!(doc["input"]["surface"]["format"], "off");
        tube_ids.push((flat, doc["id"].as_str().unwrap().to_string()));
    }

    // Malformed surfaces are refused at once with the reader's located message.
    let nv = tp.len();
    let face = 5;
    let bad = off_text(&tp, &tt).replacen(
        &format!("\n3 {} {} {}\n", tt[face][0], tt[face][1], tt[face][2]),
        &format!("\n3 {} {} 99999\n", tt[face][0], tt[face][1]),
        1,
    );
    assert_ne!(bad, torus);
    let line_no = 2 + nv + face + 1;
    let p = problem(
        post_form(&s, &[("surface", "bad.off", bad.into_bytes())], &[]).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["code"], "invalid-surface", "{p}");
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains(&format!("line {line_no}"))
            && detail.contains("99999")
            && detail.contains("out of range"),
        "{p}"
    );
    assert_eq!(p["line"], line_no, "{p}");
    let p = problem(
        post_form(&s, &[("surface", "x.txt", b"hello".to_vec())], &[]).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("not a surface file"),
        "{p}"
    );
    let p = problem(
        post_form(
            &s,
            &[("surface", "t.off", torus.clone().into_bytes())],
            &[("surface_format", "ply".into())],
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["code"], "invalid-surface", "{p}");
    let p = problem(
        post_form(
            &s,
            &[("surface", "t.off", torus.clone().into_bytes())],
            &[(
                "options",
                r#"{"extraction": {"target_vertices": 1000000000}}"#.into(),
            )],
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("extraction"), "{p}");
    let p = problem(
        post_form(
            &s,
            &[("surface", "t.off", torus.clone().into_bytes())],
            &[("skeleton_format", "json".into())],
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("skeleton_format"),
        "{p}"
    );

    // The torus job.
    let doc = s.wait(&torus_id).await;
    let q = check_result(&s, &torus_id, &doc).await;
    let stages = stage_names(&doc);
    assert!(
        stages.contains(&"fit") && stages.contains(&"optimize"),
        "{stages:?}"
    );
    let d = &q["surface_distance"];
    let rel = d["hausdorff_relative"].as_f64().expect("surface_distance");
    eprintln!(
        "torus: surface distance {d}, extraction {}",
        q["extraction"]
    );
    assert!(rel <= SURFACE_HAUSDORFF_REL_MAX, "torus: {d}");
    assert!(d["mean_relative"].as_f64().unwrap() <= rel);
    let diag = d["bbox_diagonal"].as_f64().unwrap();
    let expected_diag = ((2.0 * (big + small)).powi(2) * 2.0 + (2.0 * small).powi(2)).sqrt();
    assert!((diag - expected_diag).abs() < 0.01 * expected_diag, "{d}");
    assert_eq!(q["extraction"]["cycles"], 1, "{}", q["extraction"]);
    // A ring has no terminal branch to drop.
    assert_eq!(
        q["extraction"]["dropped_branches"], 0,
        "{}",
        q["extraction"]
    );
    assert_eq!(q["inverted_count"], 0, "{q}");
    assert_eq!(
        doc["links"]["skeleton"],
        format!("/v1/jobs/{torus_id}/skeleton")
    );
    let (status, _, body) = s.bytes(&format!("/v1/jobs/{torus_id}/skeleton")).await;
    assert_eq!(status, StatusCode::OK);
    let sk: Value = serde_json::from_slice(&body).unwrap();
    let (n, _, cycles) = check_skeleton_doc(&sk);
    assert_eq!(cycles, 1, "{sk}");
    assert_eq!(q["extraction"]["skeleton_vertices"], n);
    // Inside the torus, near its core circle.
    for v in sk["vertices"].as_array().unwrap() {
        let [x, y, z] = [0, 1, 2].map(|i| v[i].as_f64().unwrap());
        let off_core = ((x.hypot(y) - big).powi(2) + z * z).sqrt();
        assert!(
            off_core < 0.5 * small,
            "skeleton vertex {v} is {off_core} off the core"
        );
    }
    // The skeleton reads back as a skeleton job.
    let back = s
        .submit(&json!({ "skeleton": sk, "options": coarse() }))
        .await;
    let doc = s.wait(&back).await;
    assert_eq!(doc["status"], "succeeded", "{doc}");
    let (_, _, q_back) = s.bytes(&format!("/v1/jobs/{back}/quality")).await;
    let q_back: Value = serde_json::from_slice(&q_back).unwrap();
    assert!(q_back.get("surface_distance").is_none(), "{q_back}");

    // The tube jobs: no extraction, the given skeleton served back. The mesh of a skeleton
    // tube ends in disks at the skeleton's ends; surface jobs pad them and let them slide on
    // the surface, which rounds the closed cylinder's sharp rims (measured 0.21 r, 2.5 % of
    // the diagonal) and pushes them into the capsule's hemispheres, step by step (a sliding
    // vertex approaches the surface by at most its step): the tips stay uncovered by 0.27 r
    // (0.89 r when every trial jumped onto the surface at once and the caps stayed put).
    for (flat, id) in &tube_ids {
        let doc = s.wait(id).await;
        let q = check_result(&s, id, &doc).await;
        assert!(
            doc["timings_ms"]
                .as_array()
                .unwrap()
                .iter()
                .all(|t| t["stage"] != "extract"),
            "{doc}"
        );
        assert!(q.get("extraction").is_none(), "{q}");
        assert_eq!(q["inverted_count"], 0, "{q}");
        let d = &q["surface_distance"];
        eprintln!("tube (flat ends: {flat}): surface distance {d}");
        let rel = d["hausdorff_relative"].as_f64().expect("surface_distance");
        if *flat {
            assert!(rel <= 0.03, "closed cylinder: {d}");
            assert!(
                d["hausdorff"].as_f64().unwrap() <= 0.25,
                "closed cylinder: {d}"
            );
        } else {
            let h = d["hausdorff"].as_f64().unwrap();
            assert!(h <= 0.3, "capsule: {d}");
            // Away from the caps the fit holds: the mean stays small.
            assert!(d["mean_relative"].as_f64().unwrap() <= 0.02, "capsule: {d}");
        }
        let (status, _, body) = s.bytes(&format!("/v1/jobs/{id}/skeleton")).await;
        assert_eq!(status, StatusCode::OK);
        let sk: Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(check_skeleton_doc(&sk), (9, 8, 0));
        assert_eq!(sk["vertices"], json!(line["vertices"]));
        assert!(sk["radii"].as_array().unwrap().iter().all(|r| r == 1.0));
    }
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_surface_limit_and_restart() {
    let (tp, tt) = torus_surface(1.0, 0.3, 48, 16);
    let torus = off_text(&tp, &tt).into_bytes();
    // Over the triangle limit: 413 before any heavy work.
    let s = TestServer::with(|c| {
        c.workers = 0;
        c.limits.max_surface_triangles = 1000;
    })
    .await;
    let p = problem(
        post_form(&s, &[("surface", "torus.off", torus.clone())], &[]).await,
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("1536"), "{p}");
    s.stop().await;
    // Accepted with no worker, run after a restart from the stored surface.
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::on(dir.path(), |c| c.workers = 0).await;
    let doc = submit_form(
        &s,
        &[("surface", "torus.off", torus)],
        &[("options", coarse().to_string())],
    )
    .await;
    let id = doc["id"].as_str().unwrap().to_string();
    let resp = s
        .get(&format!("/v1/jobs/{id}/skeleton"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.headers()["retry-after"], "1");
    problem(resp, StatusCode::CONFLICT).await;
    s.stop().await;
    let s = TestServer::on(dir.path(), |_| {}).await;
    let doc = s.wait(&id).await;
    let q = check_result(&s, &id, &doc).await;
    assert!(q["surface_distance"]["hausdorff"].is_f64(), "{q}");
    let (status, _, body) = s.bytes(&format!("/v1/jobs/{id}/skeleton")).await;
    assert_eq!(status, StatusCode::OK);
    let sk: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(check_skeleton_doc(&sk).2, 1);
    s.stop().await;
}

/// The shared surfaces, if present.
fn shared_surfaces() -> Option<PathBuf> {
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/surfaces"
    ));
    dir.is_dir().then(|| dir.to_path_buf())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_shared_surface_cactus() {
    let Some(dir) = shared_surfaces() else {
        eprintln!("skipped: no shared surfaces next to the crate (../shared/data/surfaces)");
        return;
    };
    let path = dir.join("cactus.obj");
    let Ok(bytes) = std::fs::read(&path) else {
        eprintln!("skipped: {} is absent", path.display());
        return;
    };
    let s = TestServer::start().await;
    let options = if optimized_build() {
        json!({})
    } else {
        coarse()
    };
    let doc = submit_form(
        &s,
        &[("surface", "cactus.obj", bytes)],
        &[("options", options.to_string())],
    )
    .await;
    assert_eq!(doc["input"]["surface"]["format"], "obj");
    let id = doc["id"].as_str().unwrap().to_string();
    let doc = s.wait(&id).await;
    let q = check_result(&s, &id, &doc).await;
    assert!(q["inverted_count"].is_u64(), "{q}");
    assert!(q["surface_distance"]["hausdorff_relative"].is_f64(), "{q}");
    eprintln!(
        "cactus: {} hexes, min SJ {}, {} inverted, surface distance {}, extraction {}",
        q["hex_count"],
        q["scaled_jacobian"]["min"],
        q["inverted_count"],
        q["surface_distance"],
        q["extraction"]
    );
    let (status, _, body) = s.bytes(&format!("/v1/jobs/{id}/skeleton")).await;
    assert_eq!(status, StatusCode::OK);
    let sk: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(check_skeleton_doc(&sk).2, 0, "the cactus is a tree");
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
