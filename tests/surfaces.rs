//! Surface readers and validation: a cube and a tetrahedron written in every format (OFF, OBJ,
//! ASCII and binary STL, ASCII and both binary PLY encodings) and read back, bad inputs (right
//! error and place), the shared surfaces (`../shared/data/surfaces`, skipped when absent) with
//! their counts and topology, and fuzzing (random bytes, mutated valid files: never a panic, and
//! `Ok` always means a surface that satisfies the invariants).

use glam::DVec3;
use proptest::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tubehex::fit::{SurfaceTarget, Target};
use tubehex::surface::read::{ply, stl};
use tubehex::surface::{
    Place, SurfaceError, SurfaceFormat, SurfaceReadOptions, SurfaceWarning, TriangleSurface,
    components, parse_surface, read_surface, topology,
};

const OPTS: SurfaceReadOptions = SurfaceReadOptions::DEFAULT;

// ---------------------------------------------------------------------------------------------
// self-made inputs and writers

/// The unit cube: vertex x + 2y + 4z, six outward quads.
fn cube() -> (Vec<[f64; 3]>, Vec<Vec<u32>>) {
    let pos = (0..8)
        .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64])
        .collect();
    let faces = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    (pos, faces.iter().map(|f| f.to_vec()).collect())
}

fn tetra() -> (Vec<[f64; 3]>, Vec<Vec<u32>>) {
    let pos = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let faces = vec![vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]];
    (pos, faces)
}

fn fan(faces: &[Vec<u32>]) -> Vec<[u32; 3]> {
    faces
        .iter()
        .flat_map(|f| (1..f.len() - 1).map(move |k| [f[0], f[k], f[k + 1]]))
        .collect()
}

fn write_off(pos: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut s = format!(
        "OFF\n# made by the tests\n{} {} 0\n",
        pos.len(),
        faces.len()
    );
    for p in pos {
        writeln!(s, "{} {} {}", p[0], p[1], p[2]).unwrap();
    }
    for f in faces {
        let list: Vec<String> = f.iter().map(|v| v.to_string()).collect();
        writeln!(s, "{} {}", f.len(), list.join(" ")).unwrap();
    }
    s.into_bytes()
}

fn write_obj(pos: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut s = String::from("mtllib x.mtl\ng part\n");
    for p in pos {
        writeln!(s, "v {} {} {}", p[0], p[1], p[2]).unwrap();
    }
    for f in faces {
        let list: Vec<String> = f.iter().map(|v| format!("{}//1", v + 1)).collect();
        writeln!(s, "f {}", list.join(" ")).unwrap();
    }
    s.into_bytes()
}

fn write_stl_ascii(pos: &[[f64; 3]], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut s = String::from("solid test\n");
    for t in fan(faces) {
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for v in t {
            let p = pos[v as usize];
            writeln!(s, "      vertex {} {} {}", p[0], p[1], p[2]).unwrap();
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid test\n");
    s.into_bytes()
}

/// Every encoding of a surface: (name, format, bytes).
fn all_encodings(
    pos: &[[f64; 3]],
    faces: &[Vec<u32>],
) -> Vec<(&'static str, SurfaceFormat, Vec<u8>)> {
    vec![
        ("off", SurfaceFormat::Off, write_off(pos, faces)),
        ("obj", SurfaceFormat::Obj, write_obj(pos, faces)),
        ("stl ascii", SurfaceFormat::Stl, write_stl_ascii(pos, faces)),
        (
            "stl binary",
            SurfaceFormat::Stl,
            stl::write_binary(pos, &fan(faces)),
        ),
        (
            "ply ascii",
            SurfaceFormat::Ply,
            ply::write(pos, faces, None),
        ),
        (
            "ply little",
            SurfaceFormat::Ply,
            ply::write(pos, faces, Some(false)),
        ),
        (
            "ply big",
            SurfaceFormat::Ply,
            ply::write(pos, faces, Some(true)),
        ),
    ]
}

/// The invariants of a validated surface: finite, in range, no degenerate triangle, every
/// vertex used, edge-manifold, consistently oriented, closed, each part of positive volume.
fn assert_invariants(s: &TriangleSurface, closed: bool) {
    assert!(!s.triangles.is_empty());
    assert!(s.positions.iter().all(|p| p.is_finite()));
    let mut used = vec![false; s.positions.len()];
    for t in &s.triangles {
        for &v in t {
            assert!((v as usize) < s.positions.len());
            used[v as usize] = true;
        }
        assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2], "{t:?}");
    }
    assert!(used.iter().all(|&u| u), "unreferenced vertex");
    let topo = topology(s);
    assert_eq!(topo.non_manifold_edges, 0);
    assert_eq!(topo.misoriented_edges, 0);
    if closed {
        assert_eq!(topo.boundary_edges, 0);
        for part in components(s) {
            assert!(part.signed_volume() > 0.0, "an inward part");
        }
    }
}

fn ok(bytes: &[u8], format: SurfaceFormat) -> (TriangleSurface, Vec<SurfaceWarning>) {
    match parse_surface(bytes, format, &OPTS) {
        Ok(r) => r,
        Err(e) => panic!("expected {format} to load, got: {e}"),
    }
}

fn err(bytes: &[u8], format: SurfaceFormat) -> SurfaceError {
    match parse_surface(bytes, format, &OPTS) {
        Ok((s, w)) => panic!("expected an error for {format}, got {s:?} {w:?}"),
        Err(e) => e,
    }
}

// ---------------------------------------------------------------------------------------------
// every format, self-made

#[test]
fn cube_and_tetra_in_every_format() {
    for (shape, (pos, faces), volume, triangles) in
        [("cube", cube(), 1.0, 12), ("tetra", tetra(), 1.0 / 6.0, 4)]
    {
        for (name, format, bytes) in all_encodings(&pos, &faces) {
            let (s, w) = ok(&bytes, format);
            assert!(w.is_empty(), "{shape} {name}: {w:?}");
            assert_eq!(s.positions.len(), pos.len(), "{shape} {name}");
            assert_eq!(s.triangles.len(), triangles, "{shape} {name}");
            assert!((s.signed_volume() - volume).abs() < 1e-12, "{shape} {name}");
            assert_invariants(&s, true);
            assert_eq!(topology(&s).euler_characteristic, 2, "{shape} {name}");
            assert_eq!(SurfaceFormat::sniff(&bytes), Some(format), "{shape} {name}");
        }
    }
}

#[test]
fn inward_files_are_turned_outward() {
    let (pos, faces) = cube();
    let inward: Vec<Vec<u32>> = faces
        .iter()
        .map(|f| f.iter().rev().copied().collect())
        .collect();
    for (name, format, bytes) in all_encodings(&pos, &inward) {
        let (s, w) = ok(&bytes, format);
        assert_eq!(
            w,
            vec![SurfaceWarning::InwardOrientation { components: 1 }],
            "{name}"
        );
        assert!((s.signed_volume() - 1.0).abs() < 1e-12, "{name}");
    }
}

#[test]
fn files_are_read_by_extension_or_content() {
    let dir = tempfile::tempdir().unwrap();
    let (pos, faces) = cube();
    for (i, (name, format, bytes)) in all_encodings(&pos, &faces).into_iter().enumerate() {
        for file in [
            format!("c{i}.{}", format.name()),
            format!("c{i}"),
            format!("c{i}.dat"),
        ] {
            let path = dir.path().join(&file);
            std::fs::write(&path, &bytes).unwrap();
            let (s, _) =
                read_surface(&path, &OPTS).unwrap_or_else(|e| panic!("{name} {file}: {e}"));
            assert_eq!(s.triangles.len(), 12);
        }
    }
    let path = dir.path().join("noise.bin");
    std::fs::write(&path, b"\x01\x02 not a mesh").unwrap();
    let e = read_surface(&path, &OPTS).unwrap_err();
    assert!(matches!(e.inner(), SurfaceError::UnknownFormat), "{e}");
    assert!(
        e.to_string().starts_with(&path.display().to_string()),
        "{e}"
    );
    let e = read_surface(&dir.path().join("missing.off"), &OPTS).unwrap_err();
    assert!(matches!(e, SurfaceError::Io { .. }), "{e}");
}

// ---------------------------------------------------------------------------------------------
// bad inputs: the right error, at the right place

#[test]
fn text_errors_name_their_line() {
    use SurfaceFormat::{Obj, Off, Ply, Stl};
    let cases: Vec<(SurfaceFormat, String, usize, &str)> = vec![
        (Off, "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 nan\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n".into(), 5, "NaN"),
        (Off, "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 9\n3 1 2 3\n".into(), 9, "index 9"),
        (Off, "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n2 0 1\n".into(), 7, "at least 3"),
        (Obj, "v 0 0 0\nv 1 0 0\n# c\nv 0 1 0\nf 1 2 4\n".into(), 5, "index 3"),
        (Obj, "v 0 0 0\nv 1 0 0\nv 0 1 zz\n".into(), 3, "z coordinate"),
        (Stl, "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\nendloop\nendfacet\n".into(), 5, "z coordinate"),
        (Ply, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n".into(), 13, "index 5"),
    ];
    for (format, text, line, needle) in cases {
        let e = err(text.as_bytes(), format);
        assert_eq!(e.line(), Some(line), "{format}: {e}\n{text}");
        assert!(
            e.to_string().contains(needle),
            "{format}: '{e}' lacks '{needle}'"
        );
        assert!(e.to_string().starts_with(&format!("line {line}: ")), "{e}");
    }
}

#[test]
fn topology_errors_say_where() {
    // A cube with one face missing: an open boundary of 4 vertices.
    let (pos, mut faces) = cube();
    faces.remove(1);
    let e = err(&write_off(&pos, &faces), SurfaceFormat::Off);
    match &e {
        SurfaceError::OpenBoundary {
            loops: 1,
            loop_vertices: 4,
            vertex,
            vertex_at,
        } => {
            assert!([4, 5, 6, 7].contains(vertex), "{e}");
            // OFF: vertex v is on line 4 + v.
            assert_eq!(*vertex_at, Place::Line(4 + *vertex as usize));
        }
        e => panic!("{e}"),
    }
    let open = SurfaceReadOptions::DEFAULT.with_allow_open(true);
    let (s, w) = parse_surface(&write_off(&pos, &faces), SurfaceFormat::Off, &open).unwrap();
    assert!(matches!(
        w.last(),
        Some(SurfaceWarning::OpenBoundary {
            loop_vertices: 4,
            ..
        })
    ));
    assert_eq!(topology(&s).boundary_edges, 4);

    // A fin on the cube's edge 0–1: non-manifold, in binary PLY (face index).
    let (mut pos, mut faces) = cube();
    pos.push([0.5, -1.0, -1.0]);
    faces.push(vec![0, 1, 8]);
    let e = err(&ply::write(&pos, &faces, Some(false)), SurfaceFormat::Ply);
    assert!(
        matches!(
            e,
            SurfaceError::NonManifoldEdge {
                a: 0,
                b: 1,
                triangles: 3,
                at: Place::Index(_)
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("face "), "{e}");

    // Binary STL: a corrupt count is a truncation, a NaN names its facet.
    let (pos, faces) = tetra();
    let mut bytes = stl::write_binary(&pos, &fan(&faces));
    bytes[80..84].copy_from_slice(&1000u32.to_le_bytes());
    assert!(matches!(
        err(&bytes, SurfaceFormat::Stl),
        SurfaceError::Truncated { .. }
    ));
    let mut bytes = stl::write_binary(&pos, &fan(&faces));
    let o = 84 + 2 * 50 + 12 + 4; // facet 2, first vertex, y
    bytes[o..o + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = err(&bytes, SurfaceFormat::Stl);
    assert!(
        matches!(
            e,
            SurfaceError::NonFiniteCoordinate {
                at: Place::Index(2),
                axis: 1,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn huge_declared_counts_do_not_allocate() {
    let t = 1_000_000_000_000u64;
    let off = format!("OFF\n{t} {t} 0\n0 0 0\n");
    let ply_ascii = format!(
        "ply\nformat ascii 1.0\nelement vertex {t}\nproperty float x\nproperty float y\n\
         property float z\nelement face {t}\nproperty list uint int vertex_indices\nend_header\n0 0 0\n"
    );
    let ply_bin = format!(
        "ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
         property float z\nelement face {t}\nproperty list uint int vertex_indices\nend_header\n"
    );
    let mut ply_list =
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n\
        property float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\n\
        end_header\n"
            .to_vec();
    ply_list.extend(u32::MAX.to_le_bytes());
    let mut stl_bin = vec![0u8; 80];
    stl_bin.extend(u32::MAX.to_le_bytes());
    for (format, bytes) in [
        (SurfaceFormat::Off, off.into_bytes()),
        (SurfaceFormat::Ply, ply_ascii.into_bytes()),
        (SurfaceFormat::Ply, {
            let mut b = ply_bin.into_bytes();
            b.extend([0u8; 12]);
            b
        }),
        (SurfaceFormat::Ply, ply_list),
        (SurfaceFormat::Stl, stl_bin),
    ] {
        let e = err(&bytes, format);
        assert!(
            matches!(
                e,
                SurfaceError::CountMismatch { .. } | SurfaceError::Truncated { .. }
            ),
            "{format}: {e}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// the shared surfaces

fn shared_surfaces() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/surfaces");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: {} is absent", dir.display());
        None
    }
}

#[test]
fn shared_surfaces_load_closed_manifold_outward() {
    let Some(dir) = shared_surfaces() else {
        return;
    };
    // (file, vertices, triangles) from SOURCES.md; tree_filtered has 63 744 quads.
    for (file, nv, nt) in [
        ("horse.off", 19851, 39698),
        ("fertility.off", 17827, 35666),
        ("santa.off", 10241, 20478),
        ("vessel.off", 49698, 99392),
        ("cactus.obj", 620, 1236),
        ("tree_filtered.off", 63746, 2 * 63744),
    ] {
        let path = dir.join(file);
        if !path.exists() {
            println!("skipped: {} is absent", path.display());
            continue;
        }
        let start = Instant::now();
        let (s, w) = read_surface(&path, &OPTS).unwrap_or_else(|e| panic!("{e}"));
        println!(
            "{file}: {nv} vertices, {nt} triangles in {:.1} ms",
            start.elapsed().as_secs_f64() * 1e3
        );
        assert!(
            w.is_empty(),
            "{file}: {:?}",
            w.iter().map(|w| w.to_string()).collect::<Vec<_>>()
        );
        assert_eq!((s.positions.len(), s.triangles.len()), (nv, nt), "{file}");
        assert_invariants(&s, true);
        assert_eq!(topology(&s).components, 1, "{file}");
        assert!(s.signed_volume() > 0.0, "{file}");
        let genus = if file == "fertility.off" { 4 } else { 0 };
        assert_eq!(topology(&s).euler_characteristic, 2 - 2 * genus, "{file}");
    }
}

#[test]
fn shared_surfaces_survive_every_format() {
    // horse written as binary PLY (both endiannesses) and binary STL reads back the same.
    let Some(dir) = shared_surfaces() else {
        return;
    };
    let path = dir.join("horse.off");
    if !path.exists() {
        return;
    }
    let (s, _) = read_surface(&path, &OPTS).unwrap();
    let pos: Vec<[f64; 3]> = s.positions.iter().map(|p| p.to_array()).collect();
    let faces: Vec<Vec<u32>> = s.triangles.iter().map(|t| t.to_vec()).collect();
    for big in [false, true] {
        let (back, w) = ok(&ply::write(&pos, &faces, Some(big)), SurfaceFormat::Ply);
        assert!(w.is_empty());
        assert_eq!(back, s);
    }
    // Binary STL stores f32 and repeats vertices: welding must find the same vertex count.
    let (back, _) = ok(&stl::write_binary(&pos, &s.triangles), SurfaceFormat::Stl);
    assert_eq!(
        (back.positions.len(), back.triangles.len()),
        (s.positions.len(), s.triangles.len())
    );
    // Welded vertices come in order of first use: compare as sets.
    let key = |p: &glam::DVec3| p.to_array().map(f64::to_bits);
    let mut a: Vec<_> = back.positions.iter().map(key).collect();
    let mut b: Vec<_> = s
        .positions
        .iter()
        .map(|q| key(&q.as_vec3().as_dvec3()))
        .collect();
    a.sort_unstable();
    b.sort_unstable();
    assert_eq!(a, b);
    assert_invariants(&back, true);
}

// ---------------------------------------------------------------------------------------------
// the fit target

/// A small seeded generator of points in a box (xorshift64*).
struct Points(u64);

impl Points {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn in_box(&mut self, lo: DVec3, hi: DVec3) -> DVec3 {
        lo + (hi - lo) * DVec3::new(self.unit(), self.unit(), self.unit())
    }
}

/// The closest point of triangle abc to p, by its Voronoi regions (written for the test).
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// The winding number of the surface around p (1 inside, 0 outside), from solid angles.
fn winding_number(s: &TriangleSurface, p: DVec3) -> f64 {
    let mut total = 0.0;
    for t in &s.triangles {
        let [a, b, c] = t.map(|v| s.positions[v as usize] - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let det = a.dot(b.cross(c));
        let div = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
        total += 2.0 * det.atan2(div);
    }
    total / (4.0 * std::f64::consts::PI)
}

/// Closest point, sign and normal against brute force over all triangles.
fn check_target_against_brute_force(s: &TriangleSurface, samples: usize, seed: u64) {
    let target = SurfaceTarget::new(s).unwrap();
    let (lo, hi) = s.positions.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let margin = (hi - lo) * 0.2;
    let mut points = Points(seed);
    let scale = s.bbox_diagonal();
    for _ in 0..samples {
        let p = points.in_box(lo - margin, hi + margin);
        let brute = s
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| s.positions[v as usize]);
                p.distance(closest_on_triangle(p, a, b, c))
            })
            .fold(f64::INFINITY, f64::min);
        let q = target.project(p);
        assert!(
            (q.signed_distance.abs() - brute).abs() <= 1e-12 * scale,
            "{p:?}: {} vs {brute}",
            q.signed_distance
        );
        assert!((p.distance(q.point) - brute).abs() <= 1e-12 * scale);
        assert!((target.distance(p) - brute).abs() <= 1e-12 * scale);
        assert!((q.normal.length() - 1.0).abs() < 1e-9);
        let inside = winding_number(s, p) > 0.5;
        assert_eq!(q.signed_distance < 0.0, inside, "{p:?}: {q:?}");
        assert_eq!(target.signed_distance(p), q.signed_distance);
    }
}

#[test]
fn target_on_a_sphere_matches_the_analytic_answer() {
    let (c, r) = (DVec3::new(1.0, -2.0, 0.5), 2.0);
    let s = TriangleSurface::icosphere(c, r, 4);
    assert!(s.signed_volume() > 0.0);
    let target = SurfaceTarget::new(&s).unwrap();
    let mut points = Points(7);
    for _ in 0..2000 {
        let p = points.in_box(c - DVec3::splat(2.0 * r), c + DVec3::splat(2.0 * r));
        let radial = (p - c).normalize();
        let (q, n) = target.closest(p);
        // The mesh is inscribed, with edges about 0.066 r: q lies within the sagitta (~6e-4 r)
        // of the sphere, and is as far from p as the sphere is, up to the sagitta.
        let sphere = ((p - c).length() - r).abs();
        assert!(
            (q - c).length() <= r + 1e-12 && (q - c).length() > 0.998 * r,
            "{q:?}"
        );
        assert!((p.distance(q) - sphere).abs() < 2e-3 * r, "{p:?} → {q:?}");
        assert!((n - radial).length() < 0.08, "{n:?} vs {radial:?}");
        let sd = target.signed_distance(p);
        assert!((sd - ((p - c).length() - r)).abs() < 2e-3 * r, "{sd}");
    }
    assert!(target.signed_distance(c) < -0.99 * r);
}

#[test]
fn target_agrees_with_brute_force() {
    check_target_against_brute_force(&TriangleSurface::icosphere(DVec3::ZERO, 1.0, 2), 500, 1);
    // The cube: closest points on its edges and corners, where face normals alone fail.
    let (pos, faces) = cube();
    let (s, _) = ok(&write_off(&pos, &faces), SurfaceFormat::Off);
    check_target_against_brute_force(&s, 2000, 2);
    if let Some(dir) = shared_surfaces() {
        for file in ["cactus.obj", "fertility.off"] {
            let path = dir.join(file);
            if path.exists() {
                let (s, _) = read_surface(&path, &OPTS).unwrap();
                check_target_against_brute_force(&s, 100, 3);
            }
        }
    }
}

#[test]
fn distance_of_a_mesh_to_itself_and_to_a_scaled_copy() {
    use tubehex::fit::{boundary_distance, boundary_trimesh};
    use tubehex::hexmesh::HexMesh;
    // One hex, slightly sheared.
    let mut mesh = HexMesh {
        positions: vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.1, 0.0, 1.0),
            DVec3::new(1.1, 0.0, 1.0),
            DVec3::new(1.1, 1.0, 1.0),
            DVec3::new(0.1, 1.0, 1.0),
        ],
        hexes: vec![[0, 1, 2, 3, 4, 5, 6, 7]],
        ..Default::default()
    };
    let own = boundary_trimesh(&mesh);
    assert_eq!(own.triangles.len(), 12);
    let d = boundary_distance(&mesh, &own);
    assert!(d.hausdorff < 1e-12, "{d:?}");
    // The same hex scaled by 2 about vertex 0: the far corner is its own distance away.
    let big = TriangleSurface {
        positions: own.positions.iter().map(|p| *p * 2.0).collect(),
        triangles: own.triangles.clone(),
    };
    let d = boundary_distance(&mesh, &big);
    assert!(d.hausdorff > 0.9 && d.mean > 0.0, "{d:?}");
    // Moving the mesh onto the big copy brings it back to zero.
    for p in &mut mesh.positions {
        *p *= 2.0;
    }
    assert!(boundary_distance(&mesh, &big).hausdorff < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// fuzzing

fn check_never_panics(bytes: &[u8]) -> Result<(), TestCaseError> {
    let _ = SurfaceFormat::sniff(bytes);
    for format in SurfaceFormat::ALL {
        for allow_open in [false, true] {
            let opts = SurfaceReadOptions::DEFAULT.with_allow_open(allow_open);
            if let Ok((s, _)) = parse_surface(bytes, format, &opts) {
                assert_invariants(&s, !allow_open);
            }
        }
    }
    Ok(())
}

fn interesting_byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        any::<u8>(),
        prop::sample::select(b"0123456789-+.eE \t\n\r#/vfOFsolidplyn".to_vec()),
    ]
}

fn valid_files() -> Vec<Vec<u8>> {
    let mut files = Vec::new();
    for (pos, faces) in [cube(), tetra()] {
        files.extend(all_encodings(&pos, &faces).into_iter().map(|(_, _, b)| b));
    }
    files
}

#[derive(Debug, Clone)]
enum Mutation {
    Replace(prop::sample::Index, u8),
    Insert(prop::sample::Index, u8),
    Delete(prop::sample::Index),
    Truncate(prop::sample::Index),
    Duplicate(prop::sample::Index, prop::sample::Index),
}

fn arb_mutation() -> impl Strategy<Value = Mutation> {
    use prop::sample::Index;
    prop_oneof![
        4 => (any::<Index>(), interesting_byte()).prop_map(|(i, b)| Mutation::Replace(i, b)),
        3 => (any::<Index>(), interesting_byte()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        3 => any::<Index>().prop_map(Mutation::Delete),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::Duplicate(a, b)),
    ]
}

fn mutate(mut bytes: Vec<u8>, mutations: &[Mutation]) -> Vec<u8> {
    for m in mutations {
        if bytes.is_empty() {
            break;
        }
        let n = bytes.len();
        match m {
            Mutation::Replace(i, b) => bytes[i.index(n)] = *b,
            Mutation::Insert(i, b) => bytes.insert(i.index(n + 1), *b),
            Mutation::Delete(i) => {
                bytes.remove(i.index(n));
            }
            Mutation::Truncate(i) => bytes.truncate(i.index(n)),
            Mutation::Duplicate(a, b) => {
                let (a, b) = (a.index(n), b.index(n));
                let chunk = bytes[a.min(b)..a.max(b)].to_vec();
                bytes.splice(a.max(b)..a.max(b), chunk).for_each(drop);
            }
        }
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(interesting_byte(), 0..400)) {
        check_never_panics(&bytes)?;
        // also behind each format's header
        for header in [&b"OFF\n"[..], b"solid x\n", b"ply\nformat binary_little_endian 1.0\n"] {
            check_never_panics(&[header, &bytes].concat())?;
        }
    }

    #[test]
    fn mutated_files_never_panic(
        file in any::<prop::sample::Index>(),
        mutations in prop::collection::vec(arb_mutation(), 1..4),
    ) {
        let files = valid_files();
        let base = files[file.index(files.len())].clone();
        check_never_panics(&mutate(base, &mutations))?;
    }
}
