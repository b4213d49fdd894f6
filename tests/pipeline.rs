//! End-to-end coarse meshing of self-made and shared skeletons: topology, counts, quality.

use crate::util::{assert_valid_mesh, fibonacci, star};
use glam::DVec3;
use tubehex::Skeleton;
use tubehex::connection::ConnectionKind;
use tubehex::pipeline::{MeshOptions, Silent, mesh_skeleton};

fn mesh(s: &Skeleton) -> tubehex::pipeline::MeshOutput {
    mesh_skeleton(s, &MeshOptions::DEFAULT, &Silent).expect("meshing")
}

#[test]
fn straight_tube_is_perfect_sweep() {
    let s = star(&[DVec3::X], 20.0, 1, 1.0);
    let out = mesh(&s);
    assert_eq!(out.report.skeleton_edges, 20);
    assert_eq!(out.mesh.hexes.len(), 80);
    assert_eq!(out.mesh.positions.len(), 21 * 9);
    assert_valid_mesh(&out.mesh, 0, 1);
    assert_eq!(out.report.quality.inverted_count, 0);
    assert!(out.report.quality.min > 0.7, "{:?}", out.report.quality);
    assert_eq!(out.mesh.caps.len(), 2);
}

#[test]
fn planar_junctions_have_no_inverted_hex() {
    let y: Vec<DVec3> = (0..3)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 3.0;
            DVec3::new(a.cos(), a.sin(), 0.0)
        })
        .collect();
    let t = [DVec3::X, -DVec3::X, DVec3::Y];
    let plus = [DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y];
    let jack = [
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ];
    for (name, dirs) in [
        ("y", &y[..]),
        ("t", &t[..]),
        ("plus", &plus[..]),
        ("jack", &jack[..]),
    ] {
        let out = mesh(&star(dirs, 10.0, 1, 1.0));
        assert_valid_mesh(&out.mesh, 0, 1);
        let q = &out.report.quality;
        eprintln!(
            "{name}: min {:.3} mean {:.3} kinds {:?}",
            q.min,
            q.mean,
            out.report
                .branching_points
                .iter()
                .map(|b| b.kind)
                .collect::<Vec<_>>()
        );
        assert_eq!(q.inverted_count, 0, "{name}: {q:?}");
        let cube = out.report.branching_points[0].kind == ConnectionKind::Cube;
        let expected = 4 * out.report.skeleton_edges + if cube { 8 } else { 0 };
        assert_eq!(out.mesh.hexes.len(), expected, "{name}");
    }
}

#[test]
fn high_degree_stars_are_valid() {
    for n in [5, 7, 9, 12, 16, 20, 32] {
        let out = mesh(&star(&fibonacci(n), 8.0, 1, 1.0));
        assert_valid_mesh(&out.mesh, 0, 1);
        let bp = &out.report.branching_points[0];
        eprintln!(
            "star{n}: kind {:?} min {:.3} outside {}",
            bp.kind, out.report.quality.min, bp.entry_points_outside
        );
        assert_eq!(bp.degree, n);
    }
}

#[test]
fn ring_with_arms_has_genus_one() {
    let mut s = Skeleton::default();
    let m = 40;
    for i in 0..m {
        let a = i as f64 * std::f64::consts::TAU / m as f64;
        s.positions.push(10.0 * DVec3::new(a.cos(), a.sin(), 0.0));
        s.radii.push(1.0);
        s.edges.push([i as u32, ((i + 1) % m) as u32]);
    }
    for k in 0..4 {
        let i = k * m / 4;
        let p = s.positions[i];
        let mut prev = i as u32;
        for j in 1..=5 {
            s.positions.push(p * (1.0 + 0.12 * j as f64));
            s.radii.push(1.0);
            let id = s.positions.len() as u32 - 1;
            s.edges.push([prev, id]);
            prev = id;
        }
    }
    let out = mesh(&s);
    assert_valid_mesh(&out.mesh, 1, 1);
    assert_eq!(
        out.report.quality.inverted_count, 0,
        "{:?}",
        out.report.quality
    );
}

#[test]
fn pure_cycle_closes() {
    let mut s = Skeleton::default();
    let m = 30;
    for i in 0..m {
        let a = i as f64 * std::f64::consts::TAU / m as f64;
        s.positions
            .push(10.0 * DVec3::new(a.cos(), a.sin(), 0.2 * (3.0 * a).sin()));
        s.radii.push(1.0);
        s.edges.push([i as u32, ((i + 1) % m) as u32]);
    }
    let out = mesh(&s);
    assert_valid_mesh(&out.mesh, 1, 1);
    assert_eq!(out.report.quality.inverted_count, 0);
}
