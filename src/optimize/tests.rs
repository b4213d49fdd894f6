use super::energy::{corner_energies_x4, corner_values_x4};
use super::scalar::{corner_energy, corner_value};
use super::*;
use crate::hexmesh::boundary_faces;

#[test]
fn four_corner_values_and_gradients_are_the_one_corner_ones_bit_for_bit() {
    let mut rng = crate::random::XorShift64::new(11);
    let mut corners = Vec::new();
    for i in 0..400 {
        // Near-cube corners, random ones (some inverted), flat and degenerate ones, at
        // scales from 1e-6 to 1e6.
        let scale = 10f64.powi((i % 13) - 6);
        let mut c: [DVec3; 4] = std::array::from_fn(|k| {
            let unit = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z][k];
            let noise = DVec3::new(rng.centered(), rng.centered(), rng.centered());
            (unit + noise * if i % 3 == 0 { 0.2 } else { 1.5 }) * scale
        });
        match i % 17 {
            0 => c[2] = c[1],
            1 => c[3] = c[0] + (c[1] - c[0]) + (c[2] - c[0]),
            2 => c[1] = DVec3::splat(f64::NAN),
            _ => {}
        }
        corners.push(c);
    }
    let energies = [
        Energy::quality(CornerMeasure::MeanRatio),
        Energy::quality(CornerMeasure::InverseScaledJacobian),
        Energy::untangling(0.1),
        Energy {
            power: 8,
            ..Energy::quality(CornerMeasure::MeanRatio)
        },
    ];
    for energy in energies {
        for four in corners.chunks_exact(4) {
            let batch: [[DVec3; 4]; 4] = std::array::from_fn(|l| four[l]);
            let lanes = corner_values_x4(&batch, energy);
            let (values, gradients) = corner_energies_x4(&batch, energy);
            for (l, c) in four.iter().enumerate() {
                let (f, g) = corner_energy(*c, energy);
                let same =
                    |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                assert!(same(values[l], f), "{energy:?} {c:?}: {} vs {f}", values[l]);
                for (a, b) in gradients[l].iter().zip(&g) {
                    assert!(
                        same(a.x, b.x) && same(a.y, b.y) && same(a.z, b.z),
                        "{energy:?} {c:?}: {a:?} vs {b:?}"
                    );
                }
                let one = corner_value(*c, energy);
                assert!(
                    lanes[l].to_bits() == one.to_bits() || (lanes[l].is_nan() && one.is_nan()),
                    "{energy:?} {c:?}: {} vs {one}",
                    lanes[l]
                );
            }
        }
    }
}

/// An n×n×n block of unit cubes with its boundary tagged as wall.
fn block(n: usize) -> HexMesh {
    let id = |i: usize, j: usize, k: usize| (i + (n + 1) * (j + (n + 1) * k)) as u32;
    let mut m = HexMesh::default();
    for k in 0..=n {
        for j in 0..=n {
            for i in 0..=n {
                m.positions.push(DVec3::new(i as f64, j as f64, k as f64));
            }
        }
    }
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                m.hexes.push([
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ]);
            }
        }
    }
    m.boundary_quads = boundary_faces(&m);
    m.boundary_tags = vec![BoundaryTag::Wall; m.boundary_quads.len()];
    m
}

fn min_sj(m: &HexMesh) -> f64 {
    crate::quality::scaled_jacobians(m)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn corner_energy_is_one_for_a_cube_corner_and_gradient_matches() {
    let p = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
    let (f, g) = corner_energy(p, Energy::untangling(1e-12));
    assert!((f - 1.0).abs() < 1e-9);
    assert!(
        g.iter().all(|v| v.length() < 1e-6),
        "a cube corner is a minimum"
    );
    let q = [
        DVec3::new(0.1, -0.2, 0.05),
        DVec3::new(1.2, 0.3, 0.0),
        DVec3::new(-0.3, 0.8, 0.4),
        DVec3::new(0.2, 0.1, 1.3),
    ];
    for measure in [
        CornerMeasure::MeanRatio,
        CornerMeasure::InverseScaledJacobian,
    ] {
        let energy = Energy {
            measure,
            power: 2,
            eps_rel: 0.05,
        };
        let (f, g) = corner_energy(q, energy);
        assert_eq!(f, corner_value(q, energy), "{measure:?}: same bits");
        for node in 0..4 {
            for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
                let h = 1e-6;
                let (mut a, mut b) = (q, q);
                a[node] += axis * h;
                b[node] -= axis * h;
                let fd = (corner_energy(a, energy).0 - corner_energy(b, energy).0) / (2.0 * h);
                assert!(
                    (fd - g[node].dot(axis)).abs() < 1e-5 * fd.abs().max(1.0),
                    "{measure:?}: {fd} vs {}",
                    g[node].dot(axis)
                );
            }
        }
    }
}

/// The inverse scaled Jacobian measures angles only: 1 at any right-angled corner
/// however long its edges, the inverse of the corner's scaled Jacobian otherwise; the
/// mean ratio charges the long edge.
#[test]
fn inverse_sj_energy_is_blind_to_edge_lengths() {
    let energy = |measure| Energy {
        measure,
        power: 1,
        eps_rel: 1e-12,
    };
    let brick = [DVec3::ZERO, DVec3::X * 3.0, DVec3::Y, DVec3::Z * 0.5];
    let inverse = corner_value(brick, energy(CornerMeasure::InverseScaledJacobian));
    assert!((inverse - 1.0).abs() < 1e-9, "{inverse}");
    assert!(corner_value(brick, energy(CornerMeasure::MeanRatio)) > 1.5);
    // 60° between the first two edges: scaled Jacobian sin 60°.
    let skew = [
        DVec3::ZERO,
        DVec3::X * 2.0,
        DVec3::new(0.5, 3f64.sqrt() / 2.0, 0.0),
        DVec3::Z * 4.0,
    ];
    let inverse = corner_value(skew, energy(CornerMeasure::InverseScaledJacobian));
    assert!(
        (inverse - 1.0 / 60f64.to_radians().sin()).abs() < 1e-9,
        "{inverse}"
    );
    let flat = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::X + DVec3::Y];
    assert!(corner_value(flat, energy(CornerMeasure::InverseScaledJacobian)) > 1e6);
}

/// A 2×2×2 block whose vertices are moved by up to ±0.15 (still valid).
fn perturbed_block(seed: u64) -> HexMesh {
    let mut m = block(2);
    let mut rng = crate::random::XorShift64::new(seed);
    let mut rnd = || rng.centered();
    for p in &mut m.positions {
        *p += 0.3 * DVec3::new(rnd(), rnd(), rnd());
    }
    m
}

#[test]
fn judged_by_children_a_hex_is_its_worst_child_after_subdivision() {
    let m = perturbed_block(11);
    let adj = Adjacency::new(&m, Judge::Children);
    let children = crate::refine::subdivide(&m, 1);
    let q = crate::quality::scaled_jacobians(&children);
    for (h, hex) in m.hexes.iter().enumerate() {
        let p = hex.map(|v| m.positions[v as usize]);
        // subdivide() writes hex h's children as hexes 8h .. 8h + 8.
        let worst = q[8 * h..8 * h + 8]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!((adj.judge.quality(&p) - worst).abs() < 1e-12, "hex {h}");
    }
}

#[test]
fn children_energy_gradient_matches_finite_differences() {
    let m = perturbed_block(5);
    let adj = Adjacency::new(&m, Judge::Children);
    let v = 13; // the block's centre vertex: 8 hexes around it
    let x = m.positions[v];
    let energy = Energy {
        eps_rel: 0.05,
        ..Energy::quality(CornerMeasure::MeanRatio)
    };
    let (_, g) = vertex_energy(&m, &adj, v, x, energy);
    for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
        let h = 1e-6;
        let fd = (vertex_value(&m, &adj, v, x + axis * h, energy)
            - vertex_value(&m, &adj, v, x - axis * h, energy))
            / (2.0 * h);
        assert!(
            (fd - g.dot(axis)).abs() < 1e-5 * fd.abs().max(1.0),
            "{fd} vs {}",
            g.dot(axis)
        );
    }
}

/// A 3×3×3 block whose bottom and top faces are caps: the inside of each cap spreads in
/// its plane, the rims and the wall stay, and the skewed first layer straightens.
#[test]
fn cap_vertices_move_in_their_plane_and_rims_stay() {
    let mut m = block(3);
    m.caps = vec![0, 1];
    for (q, tag) in m.boundary_quads.iter().zip(m.boundary_tags.iter_mut()) {
        let z = q.map(|v| m.positions[v as usize].z);
        if z.iter().all(|&z| z == 0.0) {
            *tag = BoundaryTag::Cap(0);
        } else if z.iter().all(|&z| z == 3.0) {
            *tag = BoundaryTag::Cap(1);
        }
    }
    let grid = m.positions.clone();
    let inside_cap =
        |p: DVec3| (p.z == 0.0 || p.z == 3.0) && p.x > 0.0 && p.x < 3.0 && p.y > 0.0 && p.y < 3.0;
    let shifts = [DVec3::new(0.3, -0.25, 0.0), DVec3::new(-0.2, 0.35, 0.0)];
    let mut k = 0;
    for p in &mut m.positions {
        if inside_cap(*p) {
            *p += shifts[k % 2];
            k += 1;
        }
    }
    assert_eq!(k, 8);
    let before = min_sj(&m);
    optimize(&mut m, None, &OptimizeOptions::DEFAULT);
    for (v, (&p, &g)) in m.positions.iter().zip(&grid).enumerate() {
        if inside_cap(g) {
            assert_eq!(p.z, g.z, "vertex {v} left its cap's plane");
            let shifted = shifts[0].length().min(shifts[1].length());
            assert!((p - g).length() < 0.5 * shifted, "vertex {v}: {p} for {g}");
        } else if g.z == 0.0 || g.z == 3.0 || g.x == 0.0 || g.x == 3.0 || g.y == 0.0 || g.y == 3.0 {
            assert_eq!(p, g, "boundary vertex {v} moved");
        }
    }
    assert!(min_sj(&m) > before.max(0.9), "{before} → {}", min_sj(&m));
}

/// The surface of the box [0, n]³, faces chosen by the smallest distance.
struct BoxSurface(f64);

impl Target for BoxSurface {
    fn closest(&self, p: DVec3) -> (DVec3, DVec3) {
        let n = self.0;
        let faces = [
            (p.x, -DVec3::X),
            (n - p.x, DVec3::X),
            (p.y, -DVec3::Y),
            (n - p.y, DVec3::Y),
            (p.z, -DVec3::Z),
            (n - p.z, DVec3::Z),
        ];
        let (d, normal) = faces
            .into_iter()
            .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
            .unwrap_or((0.0, DVec3::Z));
        (p - normal * -d, normal)
    }
}

/// The boundary of the block [0, n]³ moved by a vector, as far as the fit asks: a point of
/// the block's boundary has that point moved as its closest point, and any other point
/// (the wall once moved) is taken to lie on the target.
struct Translated(DVec3, f64);

impl Target for Translated {
    fn closest(&self, p: DVec3) -> (DVec3, DVec3) {
        let on_block = p
            .to_array()
            .iter()
            .any(|&c| c.abs() < 1e-9 || (c - self.1).abs() < 1e-9);
        (if on_block { p + self.0 } else { p }, DVec3::Z)
    }
}

/// A wall that must move by one and a half cells: vertex by vertex, the bottom wall
/// would have to pass the layer above it, which the fit refuses; carried, the whole
/// block moves with its wall, every hex keeps its shape and the wall reaches the target.
#[test]
fn the_carried_fit_moves_the_interior_with_the_wall() {
    let shift = DVec3::new(0.3, -0.2, 1.5);
    let target = Translated(shift, 4.0);
    let before = block(4);
    let mut alone = before.clone();
    let opts = OptimizeOptions::default();
    assert_eq!(opts.carry_interior, None, "the pipeline chooses");
    let stats = fit_boundary(&mut alone, &target, &opts);
    assert!(stats.partial > 0, "{stats:?}");
    let farthest_off = |m: &HexMesh| {
        m.positions
            .iter()
            .zip(&before.positions)
            .map(|(a, b)| (*a - (*b + shift)).length())
            .fold(0.0, f64::max)
    };
    assert!(farthest_off(&alone) > 1.0);
    assert!(min_sj(&alone) > 0.0);

    let mut carried = before.clone();
    let carry = OptimizeOptions {
        carry_interior: Some(true),
        ..opts
    };
    let stats = fit_boundary(&mut carried, &target, &carry);
    assert_eq!(stats.carried, before.positions.len(), "{stats:?}");
    assert_eq!(stats.partial, 0, "{stats:?}");
    assert!(farthest_off(&carried) < 1e-6);
    assert!(min_sj(&carried) > 1.0 - 1e-9);
}

/// An inverted hex bounds nothing (any move keeps it above its own negative value), so
/// the carried move leaves its vertices where they are, for the untangler.
#[test]
fn the_carried_fit_leaves_the_vertices_of_inverted_hexes_alone() {
    let shift = DVec3::new(0.0, 0.0, 0.5);
    let mut mesh = block(3);
    // The interior vertex (1, 1, 1) pushed through the top of its lower hexes.
    let centre = 1 + 4 * (1 + 4);
    mesh.positions[centre] = DVec3::new(1.0, 1.0, 2.6);
    let inverted: Vec<bool> = crate::quality::scaled_jacobians(&mesh)
        .iter()
        .map(|&q| q <= 0.0)
        .collect();
    assert!(inverted.iter().any(|&i| i));
    let held: Vec<bool> = (0..mesh.positions.len() as u32)
        .map(|v| {
            mesh.hexes
                .iter()
                .zip(&inverted)
                .any(|(h, &i)| i && h.contains(&v))
        })
        .collect();
    let before = mesh.positions.clone();
    let carry = OptimizeOptions {
        carry_interior: Some(true),
        ..OptimizeOptions::default()
    };
    let stats = fit_boundary(&mut mesh, &Translated(shift, 3.0), &carry);
    assert!(stats.carried > 0, "{stats:?}");
    for v in 0..before.len() {
        let free = !mesh.boundary_quads.iter().any(|q| q.contains(&(v as u32)));
        if held[v] && free {
            assert_eq!(mesh.positions[v], before[v], "vertex {v}");
        }
    }
}

/// A cube inside a prolate ellipsoid: the closest-point fit sends the cube's top and
/// bottom to the ellipsoid's waist and leaves its tips uncovered; aimed at the centroids
/// of the surface samples nearest to them, those wall vertices move out towards the tips.
#[test]
fn covering_the_target_reaches_the_tips_the_closest_points_leave_bare() {
    let mut ellipsoid = crate::surface::TriangleSurface::icosphere(DVec3::ZERO, 1.0, 3);
    for p in &mut ellipsoid.positions {
        p.z *= 2.0;
    }
    let target = crate::fit::SurfaceTarget::new(&ellipsoid).unwrap();
    let mut cube = block(4);
    for p in &mut cube.positions {
        *p = (*p - DVec3::splat(2.0)) * 0.25;
    }
    let cover = OptimizeOptions {
        carry_interior: Some(true),
        ..OptimizeOptions::default()
    };
    assert!(cover.cover_target);
    let carry = OptimizeOptions {
        cover_target: false,
        ..cover
    };
    let (mut closest, mut covered) = (cube.clone(), cube.clone());
    fit_boundary(&mut closest, &target, &carry);
    fit_boundary(&mut covered, &target, &cover);
    let bare = crate::fit::boundary_distance(&closest, &ellipsoid).surface_to_mesh;
    let reached = crate::fit::boundary_distance(&covered, &ellipsoid).surface_to_mesh;
    let top = |m: &HexMesh| m.positions.iter().map(|p| p.z).fold(f64::MIN, f64::max);
    assert!(reached < 0.75 * bare, "{reached} vs {bare}");
    assert!(top(&covered) > top(&closest) + 0.25);
    assert!(min_sj(&covered) > 0.0 && min_sj(&closest) > 0.0);
}

/// What `close_gaps` needs, for a mesh and a target: adjacency, freedoms, colours and
/// live qualities.
fn gap_setup(
    m: &HexMesh,
    target: &dyn Target,
) -> (Adjacency, Vec<Freedom>, Vec<Vec<u32>>, Vec<f64>) {
    let adj = Adjacency::new(m, Judge::Verdict);
    let freedom = freedoms(m, Some(target), &OptimizeOptions::DEFAULT);
    let movable: Vec<bool> = freedom.iter().map(|f| *f != Freedom::Fixed).collect();
    let classes = colour(m, &adj, &movable);
    let q = adj.qualities(m);
    (adj, freedom, classes, q)
}

/// A wall vertex left 0.8 of an edge inside the target goes back onto it, and its hexes'
/// live qualities follow; one left 0.2 inside (below the tolerance) is left to the
/// sliding trials.
#[test]
fn closing_gaps_brings_back_the_wall_vertices_left_far_inside() {
    let target = BoxSurface(4.0);
    let mut m = block(4);
    let id = |i: usize, j: usize, k: usize| i + 5 * (j + 5 * k);
    let (deep, shallow) = (id(2, 2, 4), id(2, 4, 2));
    m.positions[deep].z -= 0.8;
    m.positions[shallow].y -= 0.2;
    let (adj, freedom, classes, mut q) = gap_setup(&m, &target);
    let moved = close_gaps(&mut m, &adj, &mut q, &classes, &freedom, &target, 10.0);
    assert_eq!(moved, vec![deep as u32]);
    assert_eq!(m.positions[deep], DVec3::new(2.0, 2.0, 4.0));
    assert_eq!(m.positions[shallow], DVec3::new(2.0, 3.8, 2.0));
    assert_eq!(q, adj.qualities(&m));
}

/// A target three and a half cells below the whole wall: moved alone, no wall vertex can
/// reach it, and each goes only as far as keeps its hexes above the floor.
#[test]
fn closing_gaps_keeps_every_hex_above_the_floor() {
    let shift = DVec3::new(0.0, 0.0, -3.5);
    let target = Translated(shift, 4.0);
    let mut m = block(4);
    let before = m.positions.clone();
    let (adj, freedom, classes, mut q) = gap_setup(&m, &target);
    let moved = close_gaps(&mut m, &adj, &mut q, &classes, &freedom, &target, 10.0);
    assert!(!moved.is_empty());
    for &v in &moved {
        let travelled = (m.positions[v as usize] - before[v as usize]).length();
        assert!(
            travelled > 0.0 && travelled < 3.5,
            "vertex {v}: {travelled}"
        );
    }
    assert!(min_sj(&m) >= fit::GAP_FLOOR - 1e-12, "{}", min_sj(&m));
    assert_eq!(q, adj.qualities(&m));
}

/// A sliding trial point lands on the target when it is within the step's reach, and
/// otherwise moves towards its closest point by the reach, no further; other freedoms
/// keep the point.
#[test]
fn a_sliding_trial_approaches_the_target_by_at_most_its_reach() {
    let target = BoxSurface(4.0);
    let near = DVec3::new(2.0, 2.0, 4.1);
    assert_eq!(
        Freedom::Slide.place(Some(&target), near, 0.25),
        DVec3::new(2.0, 2.0, 4.0)
    );
    let far = DVec3::new(2.0, 2.0, 5.0);
    let placed = Freedom::Slide.place(Some(&target), far, 0.25);
    assert!(
        (placed - DVec3::new(2.0, 2.0, 4.75)).length() < 1e-12,
        "{placed}"
    );
    assert_eq!(Freedom::Free.place(Some(&target), far, 0.25), far);
    assert_eq!(Freedom::Slide.place(None, far, 0.25), far);
}

/// On a box's surface the vertices along its edges are held in the finish, those in the
/// middle of a face slide.
#[test]
fn creases_of_the_target_are_held() {
    let m = block(4);
    let target = BoxSurface(4.0);
    let opts = OptimizeOptions {
        fit_caps: true,
        ..OptimizeOptions::DEFAULT
    };
    let freedom = freedoms(&m, Some(&target), &opts);
    let held = hold_creases(&m, &target, &freedom);
    let on_edge = |p: DVec3| {
        p.to_array()
            .iter()
            .filter(|&&c| c == 0.0 || c == 4.0)
            .count()
            >= 2
    };
    for (v, &p) in m.positions.iter().enumerate() {
        if on_edge(p) {
            assert_eq!(freedom[v], Freedom::Slide, "{p}");
            assert_eq!(held[v], Freedom::Fixed, "{p}");
        }
    }
    let face_centre = m
        .positions
        .iter()
        .position(|&p| p == DVec3::new(2.0, 2.0, 0.0))
        .unwrap();
    assert_eq!(held[face_centre], Freedom::Slide);
    let interior = m
        .positions
        .iter()
        .position(|&p| p == DVec3::splat(2.0))
        .unwrap();
    assert_eq!(held[interior], Freedom::Free);
}

#[test]
fn the_stretch_guard_refuses_only_moves_that_stretch_a_hex_past_the_cap() {
    let m = block(2);
    let adj = Adjacency::new(&m, Judge::Verdict);
    let v = 13; // the centre vertex (1, 1, 1)
    let x = m.positions[v];
    // Towards +x by 0.9: the edges on that side shrink to 0.1, the ratio to 19.
    let squashed = x + DVec3::X * 0.9;
    assert!(!keeps_shape(&m, &adj, v, x, squashed, 10.0));
    assert!(keeps_shape(&m, &adj, v, x, squashed, 20.0));
    assert!(keeps_shape(&m, &adj, v, x, squashed, 0.0), "0 is off");
    assert!(keeps_shape(&m, &adj, v, x, x + DVec3::X * 0.2, 10.0));
    // From a stretched place, a move that stretches less is taken though it stays
    // above the cap.
    let mut stretched = m.clone();
    stretched.positions[v] = squashed;
    let easier = x + DVec3::X * 0.85;
    assert!(keeps_shape(&stretched, &adj, v, squashed, easier, 4.0));
    assert!(!keeps_shape(&stretched, &adj, v, easier, squashed, 4.0));
}

#[test]
fn untangles_an_inverted_interior_vertex() {
    let mut m = block(3);
    // Push an interior vertex through its neighbours: several hexes invert.
    let v = 1 + 4 * (1 + 4);
    m.positions[v] += DVec3::new(1.4, 0.9, 0.0);
    assert!(min_sj(&m) < 0.0);
    let stats = optimize(&mut m, None, &OptimizeOptions::DEFAULT);
    assert!(stats.untangled, "{stats:?}");
    assert!(min_sj(&m) > 0.5, "{}", min_sj(&m));
}

/// [`block`] with its interior vertices moved at random by up to `amount` per axis.
fn jittered_block(n: usize, seed: u64, amount: f64) -> HexMesh {
    let mut m = block(n);
    let mut rng = crate::random::XorShift64::new(seed);
    let mut rnd = || rng.centered();
    let boundary: std::collections::HashSet<u32> =
        m.boundary_quads.iter().flatten().copied().collect();
    for (v, p) in m.positions.iter_mut().enumerate() {
        if !boundary.contains(&(v as u32)) {
            *p += amount * DVec3::new(rnd(), rnd(), rnd());
        }
    }
    m
}

#[test]
fn quality_never_lowers_the_minimum_of_a_valid_mesh() {
    let mut m = jittered_block(4, 3, 0.35);
    let before = min_sj(&m);
    assert!(before > 0.0);
    let stats = optimize(&mut m, None, &OptimizeOptions::DEFAULT);
    let after = min_sj(&m);
    assert!(
        after >= before.min(OptimizeOptions::DEFAULT.keep_threshold),
        "{before} → {after}"
    );
    assert!(after > before, "{before} → {after}");
    // The optimizer measures with the one-hex scaled Jacobian, the mesh-wide pass with the
    // four-lane one: the same values to rounding.
    assert!(
        (stats.min_after - after).abs() < 1e-13,
        "{} vs {after}",
        stats.min_after
    );
}

/// The second round of polish and finish starts from the first's result and keeps its
/// floor: the minimum it ends with is never below the first round's.
#[test]
fn second_round_never_lowers_the_minimum() {
    let mut rng = crate::random::XorShift64::new(5u64);
    let mut rnd = || rng.centered();
    let mut m = block(4);
    let boundary: std::collections::HashSet<u32> =
        m.boundary_quads.iter().flatten().copied().collect();
    for (v, p) in m.positions.iter_mut().enumerate() {
        if !boundary.contains(&(v as u32)) {
            *p += 0.4 * DVec3::new(rnd(), rnd(), rnd());
        }
    }
    let one_round = OptimizeOptions {
        refinish_sweeps: 0,
        ..OptimizeOptions::DEFAULT
    };
    let mut first = m.clone();
    let a = optimize(&mut first, None, &one_round);
    let b = optimize(&mut m, None, &OptimizeOptions::DEFAULT);
    assert!(a.min_after > 0.0);
    assert!(
        b.min_after >= a.min_after,
        "{} < {}",
        b.min_after,
        a.min_after
    );
    assert!(b.polish_sweeps > a.polish_sweeps, "the second polish ran");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let make = || {
        let mut m = block(3);
        m.positions[21] += DVec3::new(0.6, 0.4, -0.3);
        m
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut m = make();
            optimize(&mut m, None, &OptimizeOptions::DEFAULT);
            m.positions
        })
    };
    assert_eq!(run(1), run(3));
}

/// A jittered block with one vertex pushed through its neighbours (several hexes
/// invert), with what the sweeps need: adjacency, freedoms and colours.
fn tangled_block() -> (HexMesh, Adjacency, Vec<Freedom>, Vec<Vec<u32>>) {
    let mut m = jittered_block(4, 11, 0.35);
    m.positions[1 + 5 * (1 + 5)] += DVec3::new(1.4, 0.9, 0.0);
    let adj = Adjacency::new(&m, Judge::Verdict);
    let freedom = freedoms(&m, None, &OptimizeOptions::DEFAULT);
    let movable: Vec<bool> = freedom.iter().map(|f| *f != Freedom::Fixed).collect();
    let classes = colour(&m, &adj, &movable);
    (m, adj, freedom, classes)
}

#[test]
fn untangling_keeps_every_vertex_on_its_leash() {
    // Twenty untangling sweeps on a leash of a tenth of each vertex's reach: moves are
    // made, and none goes past it; with no leash, some vertex does.
    let (start, adj, freedom, classes) = tangled_block();
    let all = vec![true; start.positions.len()];
    let untangle = |leash: &Leash| {
        let mut m = start.clone();
        let mut q = adj.qualities(&m);
        let mut moves = 0;
        for _ in 0..20 {
            let energy = Energy::untangling(0.1);
            moves += sweep(
                &mut m,
                &adj,
                &mut q,
                &classes,
                &all,
                &freedom,
                None,
                energy,
                Some(leash),
                0.7,
                0.0,
                None,
                None,
            )
            .len();
        }
        (m, moves)
    };
    let mut leash = Leash::new(&start, &adj);
    for r in &mut leash.reach {
        *r *= 0.1;
    }
    let past = |m: &HexMesh, v: usize| (m.positions[v] - leash.origin[v]).length() > leash.reach[v];
    let (held, moves) = untangle(&leash);
    assert!(moves > 0);
    assert!((0..held.positions.len()).all(|v| !past(&held, v)));
    let roomy = Leash {
        origin: leash.origin.clone(),
        reach: vec![f64::INFINITY; leash.reach.len()],
    };
    let (free, _) = untangle(&roomy);
    assert!((0..free.positions.len()).any(|v| past(&free, v)));
}

#[test]
fn live_qualities_follow_every_move_bit_for_bit() {
    // A tangled block: the untangling, quality, finish (with its remembered steps) and
    // polish sweeps all move vertices; after each, the live array must be what a fresh
    // pass over the mesh gives.
    let (mut m, adj, freedom, classes) = tangled_block();
    let mut q = adj.qualities(&m);
    assert!(
        q.iter().any(|&s| s <= 0.0),
        "the block should start tangled"
    );
    let all = vec![true; m.positions.len()];
    let mut steps = vec![FIRST_STEP; m.positions.len()];
    let mut moves = 0;
    let leash = Leash::new(&m, &adj);
    let phases = [
        (Energy::untangling(0.1), Some(&leash), None),
        (Energy::quality(CornerMeasure::MeanRatio), None, None),
        (
            Energy::quality(CornerMeasure::InverseScaledJacobian),
            None,
            Some(()),
        ),
    ];
    for (energy, untangling, remember) in phases {
        for _ in 0..3 {
            let steps = remember.map(|()| &mut steps[..]);
            let moved = sweep(
                &mut m, &adj, &mut q, &classes, &all, &freedom, None, energy, untangling, 0.7, 0.0,
                steps, None,
            );
            moves += moved.len();
            assert_eq!(q, adj.qualities(&m));
        }
    }
    moves += polish(&mut m, &adj, &mut q, &classes, &all, &freedom, None, 0.0).len();
    assert_eq!(q, adj.qualities(&m));
    assert!(moves > 0);
    // The finish remembered steps: some below the first one.
    assert!(steps.iter().any(|&s| s < FIRST_STEP));
}

/// The finish straightens the hexes up to `finish_active_below`, above the quality phase's
/// `active_below`: on a block whose jitter left a fifth of its hexes between 0.95 and 0.98,
/// the finish alone (no quality phase, no polish) ends with a higher mean than one that
/// stops at `active_below`, and neither lowers the minimum.
#[test]
fn the_finish_straightens_hexes_above_the_quality_threshold() {
    let m = jittered_block(5, 23, 0.15);
    let start = Adjacency::new(&m, Judge::Verdict).qualities(&m);
    let between = start.iter().filter(|&&s| (0.95..0.98).contains(&s)).count();
    assert!(between * 5 > start.len(), "{between} of {}", start.len());
    let run = |finish_active_below: f64| {
        let mut m = m.clone();
        let opts = OptimizeOptions {
            quality_sweeps: 0,
            polish_sweeps: 0,
            refinish_sweeps: 0,
            finish_active_below,
            ..OptimizeOptions::DEFAULT
        };
        let stats = optimize(&mut m, None, &opts);
        let q = Adjacency::new(&m, Judge::Verdict).qualities(&m);
        (stats.min_after, mean(&q))
    };
    let (min_low, mean_low) = run(OptimizeOptions::DEFAULT.active_below);
    let (min_default, mean_default) = run(OptimizeOptions::DEFAULT.finish_active_below);
    assert!(
        mean_default > mean_low + 1e-3,
        "{mean_default} vs {mean_low}"
    );
    assert!(min_default >= minimum(&start), "{min_default}");
    assert!(min_low >= minimum(&start), "{min_low}");
}

/// A sphere as a target, with coverage samples spread over it (a Fibonacci lattice).
struct Sphere {
    centre: DVec3,
    radius: f64,
    samples: Vec<(DVec3, f64)>,
}

impl Sphere {
    fn new(centre: DVec3, radius: f64, n: usize) -> Sphere {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let samples = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                let dir = DVec3::new(r * a.cos(), r * a.sin(), z);
                (centre + dir * radius, 1.0)
            })
            .collect();
        Sphere {
            centre,
            radius,
            samples,
        }
    }

    fn distance(&self, p: DVec3) -> f64 {
        ((p - self.centre).length() - self.radius).abs()
    }
}

impl Target for Sphere {
    fn closest(&self, p: DVec3) -> (DVec3, DVec3) {
        let n = (p - self.centre).normalize_or(DVec3::Z);
        (self.centre + n * self.radius, n)
    }

    fn coverage_samples(&self) -> &[(DVec3, f64)] {
        &self.samples
    }
}

/// The farthest a 21 × 21 grid of bilinear points of the wall quads lies from the sphere,
/// and the farthest a sample of the sphere lies from the wall (its quads split in two).
fn sphere_distances(m: &HexMesh, sphere: &Sphere) -> (f64, f64) {
    let mut wall = 0.0f64;
    for quad in &m.boundary_quads {
        let p = quad.map(|v| m.positions[v as usize]);
        for i in 0..=20 {
            for j in 0..=20 {
                let (u, v) = (i as f64 / 20.0, j as f64 / 20.0);
                let x = p[0] * ((1.0 - u) * (1.0 - v))
                    + p[1] * (u * (1.0 - v))
                    + p[2] * (u * v)
                    + p[3] * ((1.0 - u) * v);
                wall = wall.max(sphere.distance(x));
            }
        }
    }
    let boundary = crate::fit::SurfaceTarget::new(&crate::fit::boundary_trimesh(m)).unwrap();
    let surface = sphere
        .samples
        .iter()
        .map(|&(s, _)| boundary.distance(s))
        .fold(0.0, f64::max);
    (wall, surface)
}

/// A 2 × 2 × 2 block whose wall lies on its circumscribed sphere, one face's middle vertex
/// slid on the sphere towards a corner: that face's quads on the far side cut deep under the
/// sphere. The polish slides the wall back towards the even spread, nearer both ways, with
/// every hex above min(its minimum before, 0.5), the wall still on the sphere and the live
/// qualities following the moves.
#[test]
fn the_fidelity_polish_brings_the_farthest_quads_nearer() {
    let mut m = block(2);
    let centre = DVec3::splat(1.0);
    let sphere = Sphere::new(centre, 3f64.sqrt(), 4000);
    let wall: Vec<bool> = {
        let mut on = vec![false; m.positions.len()];
        for q in &m.boundary_quads {
            for &v in q {
                on[v as usize] = true;
            }
        }
        on
    };
    for (v, p) in m.positions.iter_mut().enumerate() {
        if wall[v] {
            *p = sphere.closest_point(*p);
        }
    }
    // The top face's middle vertex, (1, 1, 2) before the projection.
    let middle = 1 + 3 * (1 + 3 * 2);
    m.positions[middle] = sphere.closest_point(m.positions[middle] + DVec3::new(0.35, 0.35, 0.0));
    let (adj, freedom, classes, mut q) = gap_setup(&m, &sphere);
    let before_min = minimum(&q);
    let (wall_before, surface_before) = sphere_distances(&m, &sphere);
    let moves = fidelity::fit_farthest(
        &mut m,
        &adj,
        &mut q,
        &classes,
        &freedom,
        &sphere,
        10.0,
        &|| false,
    );
    let (wall_after, surface_after) = sphere_distances(&m, &sphere);
    eprintln!(
        "{moves} moves: wall {wall_before} → {wall_after}, surface {surface_before} → \
         {surface_after}, min {before_min} → {}",
        minimum(&q)
    );
    assert!(moves > 0);
    assert!(
        wall_after < 0.9 * wall_before,
        "{wall_before} → {wall_after}"
    );
    assert!(
        surface_after < 0.9 * surface_before,
        "{surface_before} → {surface_after}"
    );
    assert!(
        minimum(&q) >= before_min.min(0.5) - 1e-12,
        "{before_min} → {}",
        minimum(&q)
    );
    assert_eq!(q, adj.qualities(&m));
    for (v, p) in m.positions.iter().enumerate() {
        if wall[v] {
            assert!(sphere.distance(*p) < 1e-9, "vertex {v} left the sphere");
        }
    }
}

/// Sweeps of the mean ratio over `m` at floor `keep` as the optimizer runs them (a vertex
/// tried when a hex of it changed in the previous sweep, every hex below 1 counting), with
/// or without [`Settled`]; returns how many of the vertices to try were settled at the
/// start of their sweep.
#[allow(clippy::too_many_arguments)]
fn settled_sweeps(
    m: &mut HexMesh,
    adj: &Adjacency,
    q: &mut [f64],
    freedom: &[Freedom],
    classes: &[Vec<u32>],
    keep: f64,
    sweeps: usize,
    mut settled: Option<&mut Settled>,
) -> usize {
    let energy = Energy::quality(CornerMeasure::MeanRatio);
    let mut changed = vec![true; m.hexes.len()];
    let mut skipped = 0;
    for _ in 0..sweeps {
        let active = active_changed(m, adj, q, &changed, 1.0);
        if let Some(s) = settled.as_deref() {
            skipped += (0..m.positions.len())
                .filter(|&v| active[v] && s.is_settled(v as u32))
                .count();
        }
        let moved = sweep(
            m,
            adj,
            q,
            classes,
            &active,
            freedom,
            None,
            energy,
            None,
            keep,
            0.0,
            None,
            settled.as_deref_mut(),
        );
        changed = hexes_touching(m, &moved);
        if moved.is_empty() {
            break;
        }
    }
    skipped
}

/// A vertex whose trial was refused, with nothing moved around it since, is skipped by the
/// next sweeps: the same moves, bit for bit, as trying it again, and some skipped. A phase
/// at a lower floor tries again the vertices the old floor refused: without that, the mesh
/// would differ.
#[test]
fn settled_vertices_are_skipped_without_changing_any_move() {
    let start = jittered_block(6, 23, 0.45);
    let adj = Adjacency::new(&start, Judge::Verdict);
    let freedom = freedoms(&start, None, &OptimizeOptions::DEFAULT);
    let movable: Vec<bool> = freedom.iter().map(|f| *f != Freedom::Fixed).collect();
    let classes = colour(&start, &adj, &movable);
    let q0 = adj.qualities(&start);
    // The first phase's floor refuses every move that lowers a vertex's worst hex; the
    // second's (0) takes any that keeps the hexes valid. The first runs to convergence, so
    // that in the second only the vertices its floor refused can move.
    let (high, low) = (1.0, 0.0);
    let run = |new_floor: bool| {
        let (mut m, mut q) = (start.clone(), q0.clone());
        let mut s = Settled::new(start.positions.len());
        let mut skipped = settled_sweeps(
            &mut m,
            &adj,
            &mut q,
            &freedom,
            &classes,
            high,
            40,
            Some(&mut s),
        );
        let floored = s.floored.iter().filter(|&&f| f).count();
        if new_floor {
            s.new_floor();
        }
        skipped += settled_sweeps(
            &mut m,
            &adj,
            &mut q,
            &freedom,
            &classes,
            low,
            6,
            Some(&mut s),
        );
        (m.positions, q, skipped, floored)
    };
    let plain = {
        let (mut m, mut q) = (start.clone(), q0.clone());
        settled_sweeps(&mut m, &adj, &mut q, &freedom, &classes, high, 40, None);
        settled_sweeps(&mut m, &adj, &mut q, &freedom, &classes, low, 6, None);
        (m.positions, q)
    };
    let (positions, q, skipped, floored) = run(true);
    assert_eq!(positions, plain.0);
    assert_eq!(q, plain.1);
    assert_eq!(
        q,
        adj.qualities(&{
            let mut m = start.clone();
            m.positions = positions.clone();
            m
        })
    );
    assert!(skipped > 0, "no trial was skipped");
    assert!(floored > 0, "the high floor refused nothing");
    let (stale, ..) = run(false);
    assert_ne!(
        stale, plain.0,
        "the floored vertices were never tried again"
    );
}
