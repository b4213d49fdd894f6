//! The command line: exit codes, one-line errors naming file and line, output files.

use std::process::Command;

fn tubehex() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tubehex"))
}

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// The message of a run refused as the CLI refuses bad input: exit code 1, one line on
/// stderr.
fn one_line_failure(out: &std::process::Output) -> String {
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    err
}

#[test]
fn mesh_writes_the_file_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let (out, report) = (dir.path().join("y.msh"), dir.path().join("y.json"));
    let status = tubehex()
        .args(["mesh"])
        .arg(data("y.json"))
        .arg("-o")
        .arg(&out)
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    assert!(
        status.stderr.is_empty(),
        "piped runs print nothing: {:?}",
        String::from_utf8_lossy(&status.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("$MeshFormat\n4.1 0 8"));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    // The default pipeline: coarse chunks, then one subdivision (×8) and a padding layer.
    let stages = r["stage_quality"].as_array().unwrap();
    assert_eq!(
        stages[0]["hex_count"],
        4 * r["skeleton_edges"].as_u64().unwrap()
    );
    assert_eq!(r["hex_count"], stages[stages.len() - 1]["hex_count"]);
    assert_eq!(r["branching_points"][0]["degree"], 3);
    assert!(
        r["timings_ms"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t["stage"] == "chunks")
    );
    assert_eq!(r["quality"]["inverted_count"], 0);
}

#[test]
fn msh_version_22() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.msh");
    let s = tubehex()
        .arg("mesh")
        .arg(data("t.json"))
        .arg("-o")
        .arg(&out)
        .args(["--msh-version", "2.2"])
        .output()
        .unwrap();
    assert!(s.status.success());
    assert!(
        std::fs::read_to_string(&out)
            .unwrap()
            .starts_with("$MeshFormat\n2.2 0 8")
    );
}

#[test]
fn bad_input_fails_with_one_line_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.skel");
    std::fs::write(
        &bad,
        "ID Cx Cy Cz RADIUS #NEIGHBORS NEIGHBORS_LIST\n2\n0 0 0 0 1 1 1\n1 1 0 0 -0.5 1 0\n",
    )
    .unwrap();
    let s = tubehex()
        .arg("mesh")
        .arg(&bad)
        .arg("-o")
        .arg(dir.path().join("o.vtu"))
        .output()
        .unwrap();
    let err = one_line_failure(&s);
    assert!(
        err.contains("bad.skel") && err.contains("line 4") && err.contains("radius"),
        "{err}"
    );
    assert!(!dir.path().join("o.vtu").exists());
}

#[test]
fn missing_radius_asks_for_radius_flag_and_accepts_it() {
    let dir = tempfile::tempdir().unwrap();
    let cg = dir.path().join("line.cg");
    std::fs::write(
        &cg,
        "# D:3 NV:3 NE:2\nv 0 0 0\nv 1 0 0\nv 2 0 0\ne 0 1\ne 1 2\n",
    )
    .unwrap();
    let out = dir.path().join("o.vtu");
    let s = tubehex()
        .arg("mesh")
        .arg(&cg)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!s.status.success());
    assert!(String::from_utf8_lossy(&s.stderr).contains("--radius"));
    let s = tubehex()
        .arg("mesh")
        .arg(&cg)
        .arg("-o")
        .arg(&out)
        .args(["--radius", "0.2"])
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    assert!(out.exists());
}

#[test]
fn unknown_output_format_and_missing_file_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let s = tubehex()
        .arg("mesh")
        .arg(data("y.json"))
        .arg("-o")
        .arg(dir.path().join("o.xyz"))
        .output()
        .unwrap();
    assert!(!s.status.success());
    assert!(String::from_utf8_lossy(&s.stderr).contains("unknown mesh format"));
    let s = tubehex()
        .arg("mesh")
        .arg(dir.path().join("nope.json"))
        .arg("-o")
        .arg(dir.path().join("o.vtu"))
        .output()
        .unwrap();
    assert!(!s.status.success());
    assert!(String::from_utf8_lossy(&s.stderr).contains("nope.json"));
}

#[test]
fn options_file_sets_the_pipeline_and_flags_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let (out, report, options) = (
        dir.path().join("y.vtu"),
        dir.path().join("r.json"),
        dir.path().join("o.json"),
    );
    std::fs::write(
        &options,
        r#"{"subdivision_levels": 0, "pad": false, "optimize": false}"#,
    )
    .unwrap();
    let run = |extra: &[&str]| {
        tubehex()
            .arg("mesh")
            .arg(data("y.json"))
            .arg("-o")
            .arg(&out)
            .arg("--report")
            .arg(&report)
            .arg("--options")
            .arg(&options)
            .args(extra)
            .output()
            .unwrap()
    };
    let hexes = || -> (u64, u64) {
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
        (
            r["hex_count"].as_u64().unwrap(),
            r["skeleton_edges"].as_u64().unwrap(),
        )
    };
    assert!(run(&[]).status.success());
    let (h, e) = hexes();
    assert_eq!(h, 4 * e, "the options file asked for the coarse mesh only");
    assert!(run(&["--subdivide", "1"]).status.success());
    let (h, e) = hexes();
    assert_eq!(h, 32 * e, "--subdivide overrides the file");
    assert!(
        run(&["--subdivide", "1", "--subdivision-factor", "3"])
            .status
            .success()
    );
    let (h, e) = hexes();
    assert_eq!(h, 108 * e, "27 hexes of each of the 4 a chunk has");

    std::fs::write(&options, r#"{"subdivision_levels": 0, "padd": true}"#).unwrap();
    let bad = run(&[]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("o.json") && err.contains("padd"), "{err}");

    // A value out of range in the file is refused by the pipeline's rules, naming the file and
    // the field; the same value from a flag is named by the flag.
    std::fs::write(&options, r#"{"tube_blend": -1, "subdivision_levels": 7}"#).unwrap();
    let bad = run(&["--subdivide", "1"]);
    let err = one_line_failure(&bad);
    assert!(
        err.contains("o.json: options.tube_blend = -1: must be a number ≥ 0"),
        "{err}"
    );
    std::fs::write(&options, "{}").unwrap();
    let bad = run(&["--subdivide", "7"]);
    let err = one_line_failure(&bad);
    assert!(err.contains("--subdivide 7: must be at most 3"), "{err}");
    let bad = run(&["--subdivide", "1", "--subdivision-factor", "4"]);
    let err = one_line_failure(&bad);
    assert!(
        err.contains("--subdivision-factor 4: must be 2 or 3"),
        "{err}"
    );
}

#[test]
fn surface_input_extracts_a_skeleton_and_fits_the_mesh_to_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let (out, report, saved) = (
        dir.path().join("c.vtu"),
        dir.path().join("r.json"),
        dir.path().join("sk.json"),
    );
    let run = tubehex()
        .arg("mesh")
        .arg(data("capsule.off"))
        .arg("-o")
        .arg(&out)
        .arg("--report")
        .arg(&report)
        .arg("--save-skeleton")
        .arg(&saved)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["quality"]["inverted_count"], 0);
    assert_eq!(r["timings_ms"][0]["stage"], "extract");
    assert!(r["extraction"].is_object());
    // The capsule (radius 1, 6 long): the mesh boundary within 1.5 % of the bounding-box
    // diagonal of the surface, both ways (measured 1.28 %).
    let d = &r["surface_distance"];
    assert!(d["hausdorff_relative"].as_f64().unwrap() <= 0.015, "{d}");
    assert!(d["mean_relative"].as_f64().unwrap() <= 0.005, "{d}");
    // The saved skeleton reads back as a skeleton: one chain along the axis.
    let (sk, _) =
        tubehex::skeleton::read_skeleton(&saved, &tubehex::skeleton::ReadOptions::default())
            .unwrap();
    assert_eq!(sk.cycle_count(), 0);
    assert_eq!(sk.edges.len() + 1, sk.positions.len());
    assert!(sk.positions.iter().all(|p| p.x.hypot(p.y) < 0.2), "{sk:?}");
}

#[test]
fn skeleton_with_a_surface_is_fitted_to_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let (skeleton, out, report) = (
        dir.path().join("axis.json"),
        dir.path().join("c.vtu"),
        dir.path().join("r.json"),
    );
    // The capsule's axis, ending where its hemispheres begin.
    let n = 13;
    let vertices: Vec<[f64; 3]> = (0..n).map(|i| [0.0, 0.0, 6.0 * i as f64 / 12.0]).collect();
    let edges: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
    let doc = serde_json::json!({"vertices": vertices, "radii": vec![1.0; n], "edges": edges});
    std::fs::write(&skeleton, doc.to_string()).unwrap();
    let run = |surface: &std::path::Path| {
        tubehex()
            .arg("mesh")
            .arg(&skeleton)
            .arg("--surface")
            .arg(surface)
            .arg("-o")
            .arg(&out)
            .arg("--report")
            .arg(&report)
            .output()
            .unwrap()
    };
    let ok = run(&data("capsule.off"));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["quality"]["inverted_count"], 0);
    assert!(r.get("extraction").is_none(), "the given skeleton is used");
    assert!(r["surface_distance"]["hausdorff"].as_f64().unwrap() > 0.0);
    // A broken surface: one line naming the file and the line.
    let bad = dir.path().join("bad.off");
    std::fs::write(&bad, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").unwrap();
    let err = run(&bad);
    assert!(!err.status.success());
    let msg = String::from_utf8_lossy(&err.stderr);
    assert!(msg.contains("bad.off") && msg.contains("line 6"), "{msg}");
}

#[test]
fn help_states_the_library_defaults() {
    // The defaults in `mesh --help` are written by hand (the flags are optional so that an
    // options file can set them): they must be the pipeline's.
    use tubehex::pipeline::MeshOptions;
    let out = tubehex().args(["mesh", "--help"]).output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8(out.stdout).unwrap().replace('\n', " ");
    let help = help.split_whitespace().collect::<Vec<_>>().join(" ");
    let d = MeshOptions::DEFAULT;
    for (flag, value) in [
        ("--sampling", format!("{}", d.resampling.sampling)),
        (
            "--flat-threshold",
            format!("{}", d.connection.flat_threshold),
        ),
        ("--cube-angle", format!("{}", d.connection.cube_angle_deg)),
        ("--split-degree", format!("{}", d.junctions.min_degree)),
        ("--subdivide", format!("{}", d.subdivision_levels)),
        ("--subdivision-factor", format!("{}", d.subdivision_factor)),
    ] {
        let at = help
            .find(&format!("{flag} <"))
            .unwrap_or_else(|| panic!("{flag} in {help}"));
        let rest = &help[at..];
        let next_flag = rest[2..].find(" --").map_or(rest.len(), |i| i + 2);
        assert!(
            rest[..next_flag].contains(&format!("[default: {value}]")),
            "{flag}: {}",
            &rest[..next_flag]
        );
    }
}

#[test]
fn refining_a_branch_that_does_not_exist_fails_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("y.vtu");
    let mesh_y = |flags: [&str; 2]| {
        tubehex()
            .args(["mesh"])
            .arg(data("y.json"))
            .arg("-o")
            .arg(&out_file)
            .args(flags)
            .output()
            .unwrap()
    };
    let out = mesh_y(["--refine-branch", "0,7"]);
    let err = one_line_failure(&out);
    assert!(
        err.contains("branch 7 does not exist (the skeleton has 3 branches)"),
        "{err}"
    );
    // Said once, not once per layer of the error chain.
    assert_eq!(err.matches("does not exist").count(), 1, "{err}");
    assert!(!out_file.exists());
    let nan = mesh_y(["--max-hex-size", "NaN"]);
    assert!(!nan.status.success());
    assert!(String::from_utf8_lossy(&nan.stderr).contains("--max-hex-size NaN"));
}

/// A skeleton whose edges are astronomically many radii long would ask resampling for more
/// joints than memory holds: it is refused with one line before anything is allocated.
#[test]
fn skeleton_too_long_for_its_radius_fails_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("thin.skel");
    std::fs::write(
        &input,
        "ID Cx Cy Cz RADIUS #NEIGHBORS NEIGHBORS_LIST\n2\n0 0 0 0 1e-200 1 1\n1 1 0 0 1e-200 1 0\n",
    )
    .unwrap();
    let out_file = dir.path().join("thin.vtu");
    let out = tubehex()
        .args(["mesh"])
        .arg(&input)
        .arg("-o")
        .arg(&out_file)
        .output()
        .unwrap();
    let err = one_line_failure(&out);
    assert!(err.contains("hexes, more than the 4294967295"), "{err}");
    assert!(!out_file.exists());
}

/// `--retry-below` sets the minimum under which a run is repeated: 0.99 (above the Y's
/// minimum) makes five runs (the first, the three densities and the best of them padded
/// before the subdivision: the Y has no tight pair to split wider), and as the best of them
/// is still below it, the same five again in each of the canonical pose's first three turns
/// (`pose_retries`, 3 for skeleton jobs); 0 makes one; outside [0, 1] it is refused.
#[test]
fn retry_below_flag_sets_the_retries() {
    let dir = tempfile::tempdir().unwrap();
    // The runs made as given, and in the canonical pose's turns.
    let attempts = |below: &str| {
        let (out, r) = mesh_y_with_report(dir.path(), &["--retry-below", below]);
        assert!(out.status.success(), "{out:?}");
        let r = r.unwrap();
        assert!(r["quality"]["min"].as_f64().unwrap() < 0.99, "{r}");
        let runs = r["attempts"].as_array().unwrap();
        let posed = runs
            .iter()
            .filter(|a| a["canonical_turn"].as_u64().is_some())
            .count();
        (runs.len() - posed, posed)
    };
    assert_eq!(attempts("0.99"), (5, 15));
    assert_eq!(attempts("0"), (1, 0));
    let (out, _) = mesh_y_with_report(dir.path(), &["--retry-below", "1.5"]);
    let err = one_line_failure(&out);
    assert!(
        err.contains("--retry-below 1.5: must be between 0 and 1"),
        "{err}"
    );
}

/// `--finer-level-max-hexes 0` keeps santa.off at one subdivision level, which by default is
/// made again one level finer (`surface_jobs::santa_too_far_from_its_surface_is_made_one_level_finer`).
#[test]
fn finer_level_flag_sets_the_budget() {
    let Some(dir) = crate::util::shared_data("surfaces") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let report = tmp.path().join("r.json");
    let run = tubehex()
        .arg("mesh")
        .arg(dir.join("santa.off"))
        .arg("-o")
        .arg(tmp.path().join("s.mesh"))
        .arg("--report")
        .arg(&report)
        .args(["--finer-level-max-hexes", "0"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{run:?}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let attempts = r["attempts"].as_array().unwrap();
    assert!(
        attempts.iter().all(|a| a["subdivision_levels"] == 1),
        "{attempts:?}"
    );
    let stages = r["timings_ms"].as_array().unwrap();
    assert!(
        !stages.iter().any(|t| t["stage"] == "level_retry"),
        "{stages:?}"
    );
    assert!(
        r["surface_distance"]["hausdorff_relative"]
            .as_f64()
            .unwrap()
            > 0.015
    );
}

/// `tubehex mesh y.json -o DIR/y.vtu --report DIR/y.json FLAGS`: the process's output, and the
/// report when the run wrote one.
fn mesh_y_with_report(
    dir: &std::path::Path,
    flags: &[&str],
) -> (std::process::Output, Option<serde_json::Value>) {
    let report = dir.join("y.json");
    let _ = std::fs::remove_file(&report);
    let out = tubehex()
        .args(["mesh"])
        .arg(data("y.json"))
        .arg("-o")
        .arg(dir.join("y.vtu"))
        .arg("--report")
        .arg(&report)
        .args(flags)
        .output()
        .unwrap();
    let r = std::fs::read(&report)
        .ok()
        .map(|bytes| serde_json::from_slice(&bytes).unwrap());
    (out, r)
}

/// `--pad-before-subdivision` lays the layer on the coarse mesh: the report's stages put the
/// padding before the subdivision, and the mesh has more hexes (the layer is split in two).
#[test]
fn pad_before_subdivision_flag_pads_the_coarse_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let run = |flags: &[&str]| {
        let (out, r) = mesh_y_with_report(dir.path(), flags);
        assert!(out.status.success(), "{out:?}");
        let r = r.unwrap();
        let stages: Vec<String> = r["stage_quality"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["stage"].as_str().unwrap().to_owned())
            .collect();
        (stages, r["hex_count"].as_u64().unwrap())
    };
    let (stages, hexes) = run(&[]);
    let (first_stages, first_hexes) = run(&["--pad-before-subdivision"]);
    let at = |list: &[String], name: &str| list.iter().position(|s| s == name).unwrap();
    assert!(at(&stages, "subdivide") < at(&stages, "pad"), "{stages:?}");
    assert!(
        at(&first_stages, "pad") < at(&first_stages, "subdivide"),
        "{first_stages:?}"
    );
    assert!(first_hexes > hexes, "{first_hexes} {hexes}");
}
