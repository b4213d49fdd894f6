//! Surface jobs: extraction over HTTP, the skeleton-plus-surface path, the triangle limit, the shared cactus.

use super::*;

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
        let (cp, ct) = crate::util::capsule_surface(length, 1.0, 24, 0.25, flat);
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
    // Where the farthest points are: on the mesh boundary and on the surface.
    for side in ["mesh_to_surface_at", "surface_to_mesh_at"] {
        let at = q["surface_distance"][side].as_array().expect("a point");
        assert!(at.len() == 3 && at.iter().all(|x| x.is_f64()), "{q}");
    }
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
