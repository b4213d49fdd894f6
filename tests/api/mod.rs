//! The HTTP service, driven from outside: a real server on an ephemeral port (and, for the
//! crash test, the real `tubehex serve` binary) driven by `reqwest`, plus `oneshot` calls on the
//! router. Covers submission (JSON and multipart), polling, quality against the downloaded
//! mesh, every format, bad inputs, cancellation, restarts, API keys, idempotency, callbacks,
//! metrics, the committed OpenAPI document and the deploy manifests. The helpers are here,
//! the tests in one module per area.

use base64::Engine;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tubehex::service::{AppState, Config, Server};

mod callbacks;
mod durability;
mod jobs;
mod operations;
mod surface;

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

    /// GET `path` and read its body as JSON (whatever the status).
    async fn get_json(&self, path: &str) -> Value {
        self.get(path).send().await.unwrap().json().await.unwrap()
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
    // stage before the write, and surface jobs made again with the other padding a
    // `padding_retry` stage.
    let last_stages: Vec<&str> = (stages.iter().copied())
        .filter(|&s| s != "retry" && s != "padding_retry")
        .collect();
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
