//! Mean-curvature-flow contraction (Tagliasacchi, Alhashim, Olson and Zhang 2012): each
//! iteration solves the least-squares system [wL·L; wH·I; wM·I] x = [0; wH·x; wM·medial]
//! by its normal equations (sparse Cholesky), then remeshes locally: short edges collapse,
//! edges facing two very obtuse angles flip, and vertices whose short edges cannot collapse
//! (the neighbourhood has become a curve) are fixed.
//!
//! Input: a manifold [`Mesh`] and a medial point per vertex. Output: the same mesh,
//! contracted toward its curve skeleton.

use super::mesh::Mesh;
use super::{ExtractError, ExtractOptions};
use faer::Side;
use faer::prelude::Solve;
use faer::sparse::{SparseColMat, Triplet};
use glam::DVec3;

/// What the contraction did.
pub(crate) struct ContractOutcome {
    pub iterations: u32,
    pub converged: bool,
    pub area_ratio: f64,
    pub fixed: usize,
}

/// Cotangents are clamped to [0, COT_MAX]: negative weights (obtuse angles, frequent once the
/// mesh degenerates) let the solve overshoot and blow the surface up, and needle triangles
/// must not dominate the system.
const COT_MAX: f64 = 1e3;

pub(crate) fn mesh_area(mesh: &Mesh) -> f64 {
    mesh.faces
        .iter()
        .zip(&mesh.face_alive)
        .filter(|(_, a)| **a)
        .map(|(t, _)| 0.5 * mesh.face_normal(*t).length())
        .sum()
}

/// Contracts `mesh` in place. `medial[v]` is the attraction point of vertex v (None: no
/// attraction); `fixed[v]` marks skeletal vertices. `min_edge` is the collapse length.
pub(crate) fn contract(
    mesh: &mut Mesh,
    mut medial: Vec<Option<DVec3>>,
    min_edge: f64,
    opts: &ExtractOptions,
    stop: &dyn Fn() -> bool,
) -> Result<ContractOutcome, ExtractError> {
    let mut va = VertexAttributes {
        medial: std::mem::take(&mut medial),
        fixed: vec![false; mesh.pos.len()],
        area0: one_ring_areas(mesh),
    };
    let area0 = mesh_area(mesh);
    if area0.is_nan() || area0 <= 0.0 {
        return Err(ExtractError::Degenerate("the surface has zero area"));
    }
    let mut prev = area0;
    let mut outcome = ContractOutcome {
        iterations: 0,
        converged: false,
        area_ratio: 1.0,
        fixed: 0,
    };
    let fixed = &mut va.fixed.clone();
    remesh(mesh, &mut va, min_edge, opts.flip_angle_deg.to_radians());
    for _ in 0..opts.max_iterations {
        if stop() {
            return Err(ExtractError::Canceled);
        }
        outcome.iterations += 1;
        solve_step(mesh, &va, opts)?;
        remesh(mesh, &mut va, min_edge, opts.flip_angle_deg.to_radians());
        fixed.clone_from(&va.fixed);
        let area = mesh_area(mesh);
        outcome.area_ratio = area / area0;
        let all_fixed = (0..mesh.pos.len()).all(|v| !mesh.vert_alive[v] || fixed[v]);
        if outcome.area_ratio < opts.area_ratio_stop
            || (prev - area).abs() / area0 < opts.area_variation_stop
            || all_fixed
        {
            outcome.converged = true;
            break;
        }
        prev = area;
    }
    outcome.fixed = (0..mesh.pos.len())
        .filter(|&v| mesh.vert_alive[v] && fixed[v])
        .count();
    Ok(outcome)
}

fn cot(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    // Cotangent of the angle at a in triangle (a, b, c).
    let (u, v) = (b - a, c - a);
    let s = u.cross(v).length();
    let d = u.dot(v);
    if s <= 1e-300 {
        return if d > 0.0 { COT_MAX } else { 0.0 };
    }
    (d / s).clamp(0.0, COT_MAX)
}

/// Per-vertex data carried through the remeshing.
struct VertexAttributes {
    /// Attraction point (None: no attraction).
    medial: Vec<Option<DVec3>>,
    /// Skeletal vertices, held in place.
    fixed: Vec<bool>,
    /// One-ring area at the start (summed over merged vertices).
    area0: Vec<f64>,
}

/// A third of the area of the faces around each vertex.
fn one_ring_areas(mesh: &Mesh) -> Vec<f64> {
    let mut a = vec![0.0; mesh.pos.len()];
    for (t, _) in mesh.faces.iter().zip(&mesh.face_alive).filter(|(_, a)| **a) {
        let area = mesh.face_normal(*t).length() / 6.0;
        for &v in t {
            a[v as usize] += area;
        }
    }
    a
}

fn solve_step(
    mesh: &mut Mesh,
    va: &VertexAttributes,
    opts: &ExtractOptions,
) -> Result<(), ExtractError> {
    let (medial, fixed) = (&va.medial, &va.fixed);
    let areas = one_ring_areas(mesh);
    let mut index = vec![u32::MAX; mesh.pos.len()];
    let mut verts = Vec::new();
    for v in 0..mesh.pos.len() {
        if mesh.vert_alive[v] {
            index[v] = verts.len() as u32;
            verts.push(v as u32);
        }
    }
    let n = verts.len();
    // Rows of the cotangent Laplacian, L_ij = cot α + cot β, L_ii = −Σ_j L_ij.
    let mut rows: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
    for (t, _) in mesh.faces.iter().zip(&mesh.face_alive).filter(|(_, a)| **a) {
        for k in 0..3 {
            let (i, j, o) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let w = cot(
                mesh.pos[o as usize],
                mesh.pos[i as usize],
                mesh.pos[j as usize],
            );
            let (ii, jj) = (index[i as usize], index[j as usize]);
            rows[ii as usize].push((jj, w));
            rows[jj as usize].push((ii, w));
            rows[ii as usize].push((ii, -w));
            rows[jj as usize].push((jj, -w));
        }
    }
    for row in &mut rows {
        row.sort_unstable_by_key(|e| e.0);
        row.dedup_by(|b, a| {
            if a.0 == b.0 {
                a.1 += b.1;
                true
            } else {
                false
            }
        });
    }
    // Normal equations wL²·LᵀL + diag(wH² + wM²) (biharmonic), or the first-order implicit
    // form wL²·(−L) + diag(wH² + wM²): an M-matrix, so each solve obeys a maximum principle
    // and cannot throw vertices out. Upper triangle only.
    let wl2 = opts.laplacian_weight * opts.laplacian_weight;
    let mut acc = vec![0.0; n];
    let mut seen = vec![false; n];
    let mut touched = Vec::new();
    let mut triplets = Vec::new();
    let mut rhs = faer::Mat::<f64>::zeros(n, 3);
    for i in 0..n {
        for &(k, lik) in &rows[i] {
            if !opts.biharmonic {
                if (k as usize) >= i {
                    if !seen[k as usize] {
                        seen[k as usize] = true;
                        touched.push(k);
                    }
                    acc[k as usize] -= wl2 * lik;
                }
                continue;
            }
            for &(j, lkj) in &rows[k as usize] {
                if (j as usize) < i {
                    continue;
                }
                if !seen[j as usize] {
                    seen[j as usize] = true;
                    touched.push(j);
                }
                acc[j as usize] += wl2 * lik * lkj;
            }
        }
        let v = verts[i] as usize;
        let (wh, wm) = if fixed[v] {
            (opts.fixed_weight, 0.0)
        } else {
            // Tagliasacchi et al.'s rule wH = wH0·sqrt(A0/A): contracted regions stiffen,
            // which keeps the biharmonic-like solve from overshooting.
            let stiff = (va.area0[v] / areas[v].max(1e-300)).sqrt().max(1.0);
            (
                (opts.velocity_weight * stiff).min(opts.fixed_weight),
                if medial[v].is_some() {
                    opts.medial_weight
                } else {
                    0.0
                },
            )
        };
        if !seen[i] {
            seen[i] = true;
            touched.push(i as u32);
        }
        acc[i] += wh * wh + wm * wm;
        let b = mesh.pos[v] * (wh * wh) + medial[v].unwrap_or(DVec3::ZERO) * (wm * wm);
        for c in 0..3 {
            rhs[(i, c)] = b[c];
        }
        for &j in &touched {
            triplets.push(Triplet::new(i as u32, j, acc[j as usize]));
            acc[j as usize] = 0.0;
            seen[j as usize] = false;
        }
        touched.clear();
    }
    let matrix = SparseColMat::<u32, f64>::try_new_from_triplets(n, n, &triplets)
        .map_err(|e| ExtractError::Solver(format!("{e:?}")))?;
    let llt = matrix
        .sp_cholesky(Side::Upper)
        .map_err(|e| ExtractError::Solver(format!("{e:?}")))?;
    llt.solve_in_place(rhs.as_mut());
    for (i, &v) in verts.iter().enumerate() {
        let p = DVec3::new(rhs[(i, 0)], rhs[(i, 1)], rhs[(i, 2)]);
        if !p.is_finite() {
            return Err(ExtractError::Solver("non-finite solution".into()));
        }
        mesh.pos[v as usize] = p;
    }
    Ok(())
}

/// Collapses edges shorter than `min_edge` (fixing the ends of those that cannot collapse)
/// and flips edges whose two opposite angles both exceed `flip_angle`.
fn remesh(mesh: &mut Mesh, va: &mut VertexAttributes, min_edge: f64, flip_angle: f64) {
    let VertexAttributes {
        medial,
        fixed,
        area0,
    } = va;
    let mut scratch = (Vec::new(), Vec::new());
    for _ in 0..8 {
        let mut short = Vec::new();
        for (t, _) in mesh.faces.iter().zip(&mesh.face_alive).filter(|(_, a)| **a) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let len = mesh.pos[a as usize].distance(mesh.pos[b as usize]);
                if a < b && len < min_edge {
                    short.push((len, a, b));
                }
            }
        }
        short.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let mut collapsed = 0;
        for (_, a, b) in short {
            let (au, bu) = (a as usize, b as usize);
            if !mesh.vert_alive[au] || !mesh.vert_alive[bu] {
                continue;
            }
            if mesh.pos[au].distance(mesh.pos[bu]) >= min_edge
                || mesh.edge_faces(a, b).next().is_none()
            {
                continue;
            }
            if !mesh.can_collapse(a, b, &mut scratch) {
                fixed[au] = true;
                fixed[bu] = true;
                continue;
            }
            // Keep a fixed vertex where it is; otherwise meet half-way.
            let (from, to) = if fixed[au] && !fixed[bu] {
                (b, a)
            } else {
                (a, b)
            };
            let target = if fixed[from as usize] || fixed[to as usize] {
                mesh.pos[to as usize]
            } else {
                mesh.pos[au].lerp(mesh.pos[bu], 0.5)
            };
            if medial[to as usize].is_none() {
                medial[to as usize] = medial[from as usize];
            }
            fixed[to as usize] |= fixed[from as usize];
            area0[to as usize] += area0[from as usize];
            mesh.collapse(from, to, target);
            collapsed += 1;
        }
        if collapsed == 0 {
            break;
        }
    }
    let cos_limit = flip_angle.cos();
    for f in 0..mesh.faces.len() {
        if !mesh.face_alive[f] {
            continue;
        }
        for k in 0..3 {
            if !mesh.face_alive[f] {
                break;
            }
            let t = mesh.faces[f];
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            if fixed[a as usize] && fixed[b as usize] {
                continue;
            }
            let Some(g) = mesh.edge_faces(a, b).find(|&g| g as usize != f) else {
                continue;
            };
            let d = mesh.faces[g as usize]
                .into_iter()
                .find(|&w| w != a && w != b)
                .unwrap_or(a);
            let angle_cos = |o: u32| {
                let p = mesh.pos[o as usize];
                let (u, v) = (mesh.pos[a as usize] - p, mesh.pos[b as usize] - p);
                u.dot(v) / (u.length() * v.length()).max(1e-300)
            };
            if angle_cos(c) < cos_limit && angle_cos(d) < cos_limit && mesh.flip(a, b) {
                break;
            }
        }
    }
}
