//! What the optimizer minimizes: the energy of hex corners (mean ratio or inverse scaled
//! Jacobian, regularized; module documentation of [`super`]) and its gradient, four corners at
//! a time in packed lanes, summed over the corners around a vertex; and the children a
//! subdivision would make of a hex, for [`OptimizeOptions::judge_children`](super::OptimizeOptions::judge_children).

use super::{Adjacency, CornerMeasure, Judge};
use crate::hexmesh::HexMesh;
use crate::lanes::{F64x4, Vec3, gather};
use crate::quality::CORNER_TRIADS as CORNERS;
use crate::refine::HEX_CORNER_PARAMETRIC as PARAMETRIC;
use glam::DVec3;
use rayon::prelude::*;

/// Coefficients of the nodes in Verdict's principal axes (the centre triad).
const CENTRE_SIGNS: [[f64; 8]; 3] = [
    [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0],
    [-1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0, 1.0],
];

/// For each local node k, the 4 corners whose triad involves it, with its slot in the triad.
const INVOLVED: [[(usize, usize); 4]; 8] = {
    let mut table = [[(0usize, 0usize); 4]; 8];
    let mut k = 0;
    while k < 8 {
        let mut n = 0;
        let mut c = 0;
        while c < 8 {
            let mut slot = 0;
            while slot < 4 {
                if CORNERS[c][slot] == k {
                    table[k][n] = (c, slot);
                    n += 1;
                }
                slot += 1;
            }
            c += 1;
        }
        k += 1;
    }
    table
};

/// What a vertex's energy sums over the corners around it: `measure` to the `power`, with
/// the determinant regularized by `eps_rel`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Energy {
    pub(super) measure: CornerMeasure,
    pub(super) power: i32,
    pub(super) eps_rel: f64,
}

impl Energy {
    /// The untangling's energy: mean ratio, linear, barrier softened by `eps_rel`.
    pub(super) fn untangling(eps_rel: f64) -> Energy {
        Energy {
            measure: CornerMeasure::MeanRatio,
            power: 1,
            eps_rel,
        }
    }

    /// The quality phases' energy for `measure`: the squared mean ratio, or the inverse scaled
    /// Jacobian to the 8th power (so that the worst corners dominate: against the 4th power
    /// it raised the minimum on 11 of the 54 shared and self-made skeletons, tree00.cgr
    /// 0.470 → 0.521, at the same means to ±0.003).
    pub(super) fn quality(measure: CornerMeasure) -> Energy {
        let power = match measure {
            CornerMeasure::MeanRatio => 2,
            CornerMeasure::InverseScaledJacobian => 8,
        };
        Energy {
            measure,
            power,
            eps_rel: 1e-9,
        }
    }
}

/// `f^power` for the small powers used here; `powi` is a libm call, and `f * f` is what it
/// computes for 2, bit for bit.
#[inline]
pub(super) fn small_power(f: f64, power: i32) -> f64 {
    match power {
        0 => 1.0,
        1 => f,
        2 => f * f,
        4 => (f * f) * (f * f),
        8 => {
            let f4 = (f * f) * (f * f);
            f4 * f4
        }
        _ => f.powi(power),
    }
}

/// What the value and the gradient of four corners share, lane by lane (see [`lane_terms`]).
struct LaneTerms {
    edges: [Vec3; 3],
    l2: [F64x4; 3],
    j: F64x4,
    eps: F64x4,
    root: F64x4,
    /// The regularized determinant χ.
    chi: F64x4,
    /// The measure before its power: c·s^{3/2} / χ or |e₁||e₂||e₃| / χ.
    ratio: F64x4,
    /// The terms only one measure has.
    measure: LaneMeasure,
}

/// The terms of [`LaneTerms`] that belong to one measure.
enum LaneMeasure {
    /// √s, s^{3/2} and c (s the sum of the squared edge lengths).
    MeanRatio { sq: F64x4, s15: F64x4, c: F64x4 },
    /// |e₁||e₂||e₃|.
    InverseScaledJacobian { lp: F64x4 },
}

impl LaneTerms {
    /// Whether lane `lane` has a finite energy (what `scalar::corner_terms` and
    /// `scalar::inverse_terms` test).
    fn valid(&self, lane: usize) -> bool {
        let chi = self.chi.0[lane];
        let lp_ok = match self.measure {
            LaneMeasure::MeanRatio { .. } => true,
            LaneMeasure::InverseScaledJacobian { lp } => lp.0[lane] > 0.0,
        };
        chi > 0.0 && chi.is_finite() && lp_ok
    }
}

/// The shared terms of four corners: in each lane the operations of `scalar::corner_terms`
/// (mean ratio) or `scalar::inverse_terms` in the same order, so that what is built on them is the
/// one-corner functions' result bit for bit (tested).
fn lane_terms(p: &[[DVec3; 4]; 4], energy: Energy) -> LaneTerms {
    let node = |i: usize| gather(std::array::from_fn(|lane| p[lane][i]));
    let origin = node(0);
    let edges = [
        node(1).sub(origin),
        node(2).sub(origin),
        node(3).sub(origin),
    ];
    let l2 = edges.map(|x| x.dot(x));
    let j = edges[0].dot(edges[1].cross(edges[2]));
    let splat = F64x4::splat;
    let eps_rel = splat(energy.eps_rel);
    let half = splat(0.5);
    // ε and the ratio's numerator per measure (in the scalar forms' orders); the regularized
    // determinant and the ratio follow the same way for both.
    let (eps, numerator, measure) = match energy.measure {
        CornerMeasure::MeanRatio => {
            let s = l2[0] + l2[1] + l2[2];
            let sq = s.sqrt();
            let s15 = s * sq;
            let c = splat(1.0 / (3.0 * 3f64.sqrt()));
            (
                eps_rel * s15 * c,
                c * s15,
                LaneMeasure::MeanRatio { sq, s15, c },
            )
        }
        CornerMeasure::InverseScaledJacobian => {
            let lp = (l2[0] * l2[1] * l2[2]).sqrt();
            (eps_rel * lp, lp, LaneMeasure::InverseScaledJacobian { lp })
        }
    };
    let root = (j * j + eps * eps).sqrt();
    let chi = half * (j + root);
    let ratio = numerator / chi;
    LaneTerms {
        edges,
        l2,
        j,
        eps,
        root,
        chi,
        ratio,
        measure,
    }
}

/// `scalar::corner_value` of four corners at once, from [`lane_terms`]: each value is
/// `scalar::corner_value`'s bit for bit (tested), in packed registers.
pub(super) fn corner_values_x4(p: &[[DVec3; 4]; 4], energy: Energy) -> [f64; 4] {
    let t = lane_terms(p, energy);
    std::array::from_fn(|lane| {
        if t.valid(lane) {
            small_power(t.ratio.0[lane], energy.power)
        } else {
            f64::INFINITY
        }
    })
}

/// `scalar::corner_energy` of four corners at once: on [`lane_terms`], lane by lane the
/// operations of `scalar::mean_ratio_energy` or `scalar::inverse_sj_energy` in the same order,
/// so each value and gradient is `scalar::corner_energy`'s bit for bit (tested), in packed
/// registers.
pub(super) fn corner_energies_x4(
    p: &[[DVec3; 4]; 4],
    energy: Energy,
) -> ([f64; 4], [[DVec3; 4]; 4]) {
    let t = lane_terms(p, energy);
    let e = t.edges;
    let splat = F64x4::splat;
    let eps_rel = splat(energy.eps_rel);
    let gj = [e[1].cross(e[2]), e[2].cross(e[0]), e[0].cross(e[1])];
    let dchi = splat(0.5) * (splat(1.0) + t.j / t.root);
    let dchi_deps = t
        .root
        .select_gt(splat(0.0), splat(0.5) * t.eps / t.root, splat(0.0));
    let mut g = [gather([DVec3::ZERO; 4]); 4];
    let chi = t.chi;
    match t.measure {
        LaneMeasure::MeanRatio { sq, s15, c } => {
            for i in 0..3 {
                let dchi_de = gj[i]
                    .scale(dchi)
                    .add(e[i].scale(dchi_deps * splat(3.0) * eps_rel * c * sq));
                let a = e[i].scale(splat(3.0) * sq).div(chi);
                let b = dchi_de.scale(s15 / (chi * chi));
                g[i + 1] = a.sub(b).scale(c);
            }
        }
        LaneMeasure::InverseScaledJacobian { lp } => {
            for i in 0..3 {
                let dl = e[i].scale(lp / t.l2[i]);
                let dchi_de = gj[i].scale(dchi).add(dl.scale(dchi_deps * eps_rel));
                g[i + 1] = dl.div(chi).sub(dchi_de.scale(lp / (chi * chi)));
            }
        }
    }
    g[0] = g[1].add(g[2]).add(g[3]).neg();
    let power = energy.power;
    let f = t.ratio;
    let fp = f.each(|f| small_power(f, power));
    let scale = f.each(|f| power as f64 * small_power(f, power - 1));
    let g = g.map(|x| x.scale(scale));
    let mut values = [f64::INFINITY; 4];
    let mut gradients = [[DVec3::ZERO; 4]; 4];
    for lane in 0..4 {
        if t.valid(lane) {
            values[lane] = fp.0[lane];
            gradients[lane] = g.map(|v| v.lane(lane));
        }
    }
    (values, gradients)
}

/// How a triad's gradient maps to the moved vertex: through one of its 4 nodes, or (Verdict's
/// centre triad, the principal axes, linear in all 8 nodes) through the node's signs.
#[derive(Clone, Copy)]
enum Role {
    Node(usize),
    Centre(usize),
    /// A child's triad: the moved vertex's weight in each of the 4 points.
    Weights([f64; 4]),
}

/// The 3 × 3 × 3 grid of one subdivision: point `x + 3y + 9z` sits at parametric
/// (x/2, y/2, z/2); `GRID_WEIGHTS[g][i]` is the weight of parent node i in point g (the
/// trilinear map, so each point is the mean of 1, 2, 4 or 8 parent nodes).
const GRID_WEIGHTS: [[f64; 8]; 27] = {
    let mut w = [[0.0; 8]; 27];
    let mut g = 0;
    while g < 27 {
        let t = [
            (g % 3) as f64 * 0.5,
            (g / 3 % 3) as f64 * 0.5,
            (g / 9) as f64 * 0.5,
        ];
        let mut i = 0;
        while i < 8 {
            let mut weight = 1.0;
            let mut axis = 0;
            while axis < 3 {
                weight *= if PARAMETRIC[i][axis] == 1 {
                    t[axis]
                } else {
                    1.0 - t[axis]
                };
                axis += 1;
            }
            w[g][i] = weight;
            i += 1;
        }
        g += 1;
    }
    w
};

/// `CHILD_GRID[c][m]`: the grid point that is node m of child c. Child c is the octant at
/// parent corner c, a half-size copy of the parent's parameter cube, so its node m sits at
/// the parametric midpoint of parent nodes c and m (VTK order, same orientation).
const CHILD_GRID: [[usize; 8]; 8] = {
    let mut out = [[0; 8]; 8];
    let mut c = 0;
    while c < 8 {
        let mut m = 0;
        while m < 8 {
            let (a, b) = (PARAMETRIC[c], PARAMETRIC[m]);
            out[c][m] = (a[0] + b[0]) + 3 * (a[1] + b[1]) + 9 * (a[2] + b[2]);
            m += 1;
        }
        c += 1;
    }
    out
};

/// The 27 points of one subdivision of the hex `p` (see [`GRID_WEIGHTS`]).
pub(super) fn subdivision_grid(p: &[DVec3; 8]) -> [DVec3; 27] {
    std::array::from_fn(|g| {
        let mut x = DVec3::ZERO;
        for (i, &w) in GRID_WEIGHTS[g].iter().enumerate() {
            if w != 0.0 {
                x += p[i] * w;
            }
        }
        x
    })
}

/// Per hex, the smallest scaled Jacobian of the 8 children one 1 → 8 subdivision makes of it.
pub fn children_scaled_jacobians(mesh: &HexMesh) -> Vec<f64> {
    mesh.hexes
        .par_iter()
        .map(|h| Judge::Children.quality(&h.map(|v| mesh.positions[v as usize])))
        .collect()
}

/// The 8 nodes of child `c`, from the subdivision grid.
pub(super) fn child_nodes(grid: &[DVec3; 27], c: usize) -> [DVec3; 8] {
    CHILD_GRID[c].map(|g| grid[g])
}

/// Σ signs[i]·p[i], added from zero in node order as `Iterator::sum` adds (the same bits),
/// without the iterator's closure calls.
#[inline]
fn signed_sum(p: &[DVec3; 8], signs: &[f64; 8]) -> DVec3 {
    let mut sum = DVec3::ZERO;
    for i in 0..8 {
        sum += p[i] * signs[i];
    }
    sum
}

/// Calls `visit` with every triad involving vertex `v` moved to `x`, hex by hex, in a fixed
/// order (so that energies summed over it are the same bits whoever sums them).
#[inline]
fn for_each_triad(
    mesh: &HexMesh,
    adj: &Adjacency,
    v: usize,
    x: DVec3,
    mut visit: impl FnMut([DVec3; 4], Role),
) {
    for &(h, k) in adj.of(v) {
        let hex = &mesh.hexes[h as usize];
        let pos = |i: usize| {
            if i == k as usize {
                x
            } else {
                mesh.positions[hex[i] as usize]
            }
        };
        if adj.judge == Judge::Children {
            let p: [DVec3; 8] = std::array::from_fn(pos);
            let grid = subdivision_grid(&p);
            let k = k as usize;
            for c in 0..8 {
                let n = child_nodes(&grid, c);
                let w = CHILD_GRID[c].map(|g| GRID_WEIGHTS[g][k]);
                for t in &CORNERS {
                    visit(
                        [n[t[0]], n[t[1]], n[t[2]], n[t[3]]],
                        Role::Weights([w[t[0]], w[t[1]], w[t[2]], w[t[3]]]),
                    );
                }
                let axes = CENTRE_SIGNS.map(|signs| (0..8).map(|m| n[m] * signs[m]).sum::<DVec3>());
                let axis_weight =
                    CENTRE_SIGNS.map(|signs| (0..8).map(|m| w[m] * signs[m]).sum::<f64>());
                visit(
                    [DVec3::ZERO, axes[0], axes[1], axes[2]],
                    Role::Weights([0.0, axis_weight[0], axis_weight[1], axis_weight[2]]),
                );
            }
            continue;
        }
        for &(corner, slot) in &INVOLVED[k as usize] {
            let t = &CORNERS[corner];
            visit(
                [pos(t[0]), pos(t[1]), pos(t[2]), pos(t[3])],
                Role::Node(slot),
            );
        }
        // Plain loops: `array::from_fn` and `array::map` are not inlined here (7 % of the
        // time in their closure calls).
        let mut p = [DVec3::ZERO; 8];
        for (i, slot) in p.iter_mut().enumerate() {
            *slot = pos(i);
        }
        let axes = [
            signed_sum(&p, &CENTRE_SIGNS[0]),
            signed_sum(&p, &CENTRE_SIGNS[1]),
            signed_sum(&p, &CENTRE_SIGNS[2]),
        ];
        visit(
            [DVec3::ZERO, axes[0], axes[1], axes[2]],
            Role::Centre(k as usize),
        );
    }
}

/// [`vertex_energy`] without the gradient: the line search's trial positions. The corners are
/// valued four at a time ([`corner_values_x4`]) and summed in the same order as one by one.
pub(super) fn vertex_value(
    mesh: &HexMesh,
    adj: &Adjacency,
    v: usize,
    x: DVec3,
    energy: Energy,
) -> f64 {
    let mut e = 0.0;
    let mut batch = [[DVec3::ZERO; 4]; 4];
    let mut n = 0;
    for_each_triad(mesh, adj, v, x, |p, _| {
        batch[n] = p;
        n += 1;
        if n == 4 {
            for f in corner_values_x4(&batch, energy) {
                e += f;
            }
            n = 0;
        }
    });
    if n > 0 {
        for &f in &corner_values_x4(&batch, energy)[..n] {
            e += f;
        }
    }
    e
}

/// Energy of vertex `v` at position `x` (its incident corners) and its gradient.
pub(super) fn vertex_energy(
    mesh: &HexMesh,
    adj: &Adjacency,
    v: usize,
    x: DVec3,
    energy: Energy,
) -> (f64, DVec3) {
    let mut e = 0.0;
    let mut g = DVec3::ZERO;
    // Four corners at a time ([`corner_energies_x4`]), summed in the same order as one by one.
    let mut batch = [[DVec3::ZERO; 4]; 4];
    let mut roles = [Role::Node(0); 4];
    let mut n = 0;
    let add = |batch: &[[DVec3; 4]; 4], roles: &[Role], e: &mut f64, g: &mut DVec3| {
        let (values, gradients) = corner_energies_x4(batch, energy);
        for (lane, role) in roles.iter().enumerate() {
            let grad = &gradients[lane];
            *e += values[lane];
            *g += match *role {
                Role::Node(slot) => grad[slot],
                Role::Weights(w) => {
                    grad[0] * w[0] + grad[1] * w[1] + grad[2] * w[2] + grad[3] * w[3]
                }
                Role::Centre(k) => {
                    grad[1] * CENTRE_SIGNS[0][k]
                        + grad[2] * CENTRE_SIGNS[1][k]
                        + grad[3] * CENTRE_SIGNS[2][k]
                }
            };
        }
    };
    for_each_triad(mesh, adj, v, x, |p, role| {
        batch[n] = p;
        roles[n] = role;
        n += 1;
        if n == 4 {
            add(&batch, &roles, &mut e, &mut g);
            n = 0;
        }
    });
    if n > 0 {
        add(&batch, &roles[..n], &mut e, &mut g);
    }
    (e, g)
}
