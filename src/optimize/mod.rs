//! The optimize stage: moves vertices to untangle inverted hexes, then to raise the scaled
//! Jacobian, with boundary vertices sliding on a [`Target`] surface.
//!
//! Phases: untangle, quality, a max-min polish of the worst hexes, and a finish that raises
//! the mean. The first two minimize the mean ratio: per hex corner with edge vectors e₁, e₂,
//! e₃ (Verdict's triads), f = (|e₁|² + |e₂|² + |e₃|²)^{3/2} / (3√3 · χ(J, ε)), J = det(e₁,
//! e₂, e₃), where
//! χ(J, ε) = (J + √(J² + ε²)) / 2 is Garanzha et al.'s regularized determinant: f is 1 for a
//! cube corner, scale-free, finite for inverted corners while ε > 0 and a barrier as ε → 0.
//! A vertex minimizes the sum of fᵖ over the corners it takes part in by a gradient step with
//! backtracking (from a quarter of its mean edge, halving four times; in the finish from
//! twice the step the vertex took last, [`OptimizeOptions::remember_steps`]). While untangling, ε shrinks each sweep and any energy decrease is taken; for
//! quality, a step is kept only if it lowers the energy *and* the smallest scaled Jacobian of
//! the hexes around the vertex stays ≥ min(its old value, `keep_threshold`): from an
//! untangled mesh the global minimum never decreases and no hex inverts. The finish minimizes
//! (by default) the inverse of each corner's scaled Jacobian, |e₁||e₂||e₃| / χ(J, ε), which
//! like the scaled Jacobian ignores edge lengths ([`CornerMeasure`]), under the same test
//! with the minimum reached as its floor.
//!
//! Wall vertices slide on the target; the inside of a flat cap moves in its plane; rims and,
//! without a target, the wall stay.
//!
//! Vertices are greedily coloured so that no two of a colour share a hex; colours run in a
//! fixed order and the vertices of one colour move in parallel, so results do not depend on
//! the thread count.
//!
//! Input: a mesh, an optional target surface for its wall, options. Output: the mesh moved in
//! place, and [`OptimizeStats`].

use crate::fit::Target;
use crate::hexmesh::{BoundaryTag, HexMesh};
use crate::lanes::{F64x4, Vec3, gather};
use crate::quality::{edge_ratio, scaled_jacobian, scaled_jacobians_exact_x4};
use glam::DVec3;
use rayon::prelude::*;

use crate::quality::CORNER_TRIADS as CORNERS;
use crate::refine::HEX_CORNER_PARAMETRIC as PARAMETRIC;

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

/// Options of [`optimize`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct OptimizeOptions {
    /// Maximum untangling sweeps. Default value: 100.
    pub untangle_sweeps: usize,
    /// Maximum sweeps of the quality phase (the mean ratio, before the polish and the
    /// finish). Default value: 5: on a mesh that is final the finish raises the mean anyway,
    /// and on the 54 shared and self-made skeletons 5 sweeps instead of up to 40 cut the
    /// optimizer's time by a quarter (dinopet.skel by a third) at the same floors; the
    /// pipeline's intermediate meshes, which subdivision and padding build on, take 40.
    pub quality_sweeps: usize,
    /// A step may lower a vertex's local minimum scaled Jacobian, but never below this.
    /// Default value: 0.7.
    pub keep_threshold: f64,
    /// Only vertices of hexes whose scaled Jacobian is below this move in the quality phase.
    /// Default value: 0.95.
    pub active_below: f64,
    /// Let wall vertices slide on the target (when one is given). Default value: true.
    pub slide_boundary: bool,
    /// Let cap vertices slide on the target too, instead of keeping the caps flat (surface
    /// jobs: the mesh fills the surface's rounded ends). Default value: false.
    pub fit_caps: bool,
    /// Maximum max-min polish sweeps on the worst hexes. Default value: 20.
    pub polish_sweeps: usize,
    /// Maximum sweeps of the finish (the first round's). Default value: 20.
    pub finish_sweeps: usize,
    /// Judge each hex by the 8 children one 1 → 8 subdivision would make of it, and let the
    /// energy see them: a hex valid at its corners and centre can still fold inside, and
    /// then some children are inverted. For a mesh that will be subdivided. Default value:
    /// false.
    pub judge_children: bool,
    /// The corner measure of the last phase, which raises the mean scaled Jacobian without
    /// letting any hex fall below the minimum reached. Default value:
    /// `inverse_scaled_jacobian`.
    pub finish_measure: CornerMeasure,
    /// In the finish, hold the sliding vertices that lie on a crease of the target (their
    /// normal and a boundary neighbour's more than 40° apart). Default value: false; surface
    /// jobs turn it on (the pipeline sets it).
    pub hold_creases: bool,
    /// Sweeps of the second round's finish, after a second polish (0: no second round).
    /// Default value: 5.
    pub refinish_sweeps: usize,
    /// In the finish, start each vertex's backtracking at twice the step it last took (back
    /// to a quarter of its mean edge after a try that failed) instead of always at a quarter:
    /// most finish moves are short, and the long trials cost evaluations for nothing.
    /// Default value: true; the pipeline's intermediate meshes turn it off.
    pub remember_steps: bool,
    /// Before the wall vertices are projected one by one, move the whole mesh with them:
    /// the wall's moves onto the target, carried into the interior as a harmonic field
    /// (see `fit_boundary`). Default value: `None`, which the pipeline makes `true` for
    /// surface jobs and `false` for skeleton jobs: on the skeletons' own tubes it lowered the
    /// thin trees' minima (tree6.cgr 0.20 → 0.04, tree5_1.cgr 0.62 → 0.22) more than it
    /// raised the graphs'.
    pub carry_interior: Option<bool>,
    /// In that carried move, aim each wall vertex at the centroid of the target's samples
    /// nearest to it (brought onto the target) instead of its own closest point, so that the
    /// wall covers bulges the tube does not reach. Only targets with coverage samples
    /// (triangle surfaces) have any. Default value: true.
    pub cover_target: bool,
    /// In the polish and the finish (whose measures ignore edge lengths), refuse a move that
    /// leaves a hex around the vertex with an edge ratio (longest over shortest edge) above
    /// both this and its ratio before the move: they would otherwise shrink edges freely,
    /// down to hexes that are wedges in all but name (santa_edited.skel had a hex whose edges
    /// were 1 : 2 253 at a scaled Jacobian of 0.74, fertility.off one of 1 : 1 579). 0
    /// switches the guard off. Default value: 10.
    pub max_stretch: f64,
    /// After the quality phase, bring back towards the target the wall vertices left more
    /// than 0.3 of their mean edge off it, in three rounds of one move per vertex and three
    /// quality sweeps (see `close_gaps`). The fit's moves are all made before the interior
    /// has room for them, and where the wall must fill a crease between two tubes (horse.off
    /// between its front legs and its chest) or a bulge, it stays below the surface.
    /// Default value: `None`, which the pipeline makes `true` for surface jobs and `false`
    /// for skeleton jobs (on the skeletons' own tubes it changed nothing on the floors and
    /// lowered tree1.cgr's mean, 0.894 → 0.873).
    pub close_gaps: Option<bool>,
}

/// The corner measure an optimization phase minimizes (summed over hex corners, to a power).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CornerMeasure {
    /// The mean ratio (module documentation): skewed angles and unequal edge lengths both
    /// cost. It untangles and, first, shapes the hexes.
    MeanRatio,
    /// The inverse of the corner's scaled Jacobian: angles only, what the scaled Jacobian
    /// judges, so hexes as long as a tube section is wide cost nothing.
    InverseScaledJacobian,
}

impl OptimizeOptions {
    /// The defaults.
    pub const DEFAULT: OptimizeOptions = OptimizeOptions {
        untangle_sweeps: 100,
        quality_sweeps: 5,
        keep_threshold: 0.7,
        active_below: 0.95,
        slide_boundary: true,
        fit_caps: false,
        polish_sweeps: 20,
        finish_sweeps: 20,
        judge_children: false,
        finish_measure: CornerMeasure::InverseScaledJacobian,
        hold_creases: false,
        refinish_sweeps: 5,
        remember_steps: true,
        carry_interior: None,
        cover_target: true,
        max_stretch: 10.0,
        close_gaps: None,
    };
}

impl Default for OptimizeOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What [`optimize`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptimizeStats {
    /// Untangling sweeps run.
    pub untangle_sweeps: usize,
    /// Quality sweeps run.
    pub quality_sweeps: usize,
    /// Max-min polish sweeps run.
    pub polish_sweeps: usize,
    /// Moves of wall vertices towards the target by `close_gaps`.
    pub gap_moves: usize,
    /// Whether the mesh ended with no inverted hex.
    pub untangled: bool,
    /// Whether the quality phase stopped because it stopped improving.
    pub converged: bool,
    /// Minimum scaled Jacobian before and after.
    pub min_before: f64,
    /// Minimum scaled Jacobian after.
    pub min_after: f64,
    /// Number of colours of the parallel sweeps.
    pub colours: usize,
    /// Whether the caller asked to stop before the end.
    pub stopped: bool,
}

/// How a vertex may move.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Freedom {
    Free,
    /// On the target surface.
    Slide,
    /// In the plane through the vertex with this unit normal: the inside of a flat cap, which
    /// stays flat while its vertices spread.
    InPlane(DVec3),
    Fixed,
}

impl Freedom {
    /// The normal of the plane the vertex at `x` moves in (to first order, when sliding), if
    /// it is held to one.
    /// A sliding vertex is expected within `hint` of the target.
    fn normal(self, target: Option<&dyn Target>, x: DVec3, hint: f64) -> Option<DVec3> {
        match (self, target) {
            (Freedom::Slide, Some(t)) => Some(t.normal_near(x, hint)),
            (Freedom::InPlane(n), _) => Some(n),
            _ => None,
        }
    }

    /// The trial point `y` of a step of length `reach` brought back onto the target (a
    /// sliding vertex), or towards it by at most `reach`: a vertex the fit left off the
    /// surface (its full move would have hurt its hexes) then still makes small moves, and
    /// closes the gap over the sweeps, where a full projection of every trial would be the
    /// same large jump each time and keep it stuck where it is.
    fn place(self, target: Option<&dyn Target>, y: DVec3, reach: f64) -> DVec3 {
        match (self, target) {
            (Freedom::Slide, Some(t)) => {
                // From a vertex on the target, `y` is within `reach` of it.
                let c = t.closest_point_near(y, 2.0 * reach);
                let to_target = c - y;
                let gap = to_target.length();
                if gap <= reach {
                    c
                } else {
                    y + to_target * (reach / gap)
                }
            }
            _ => y,
        }
    }
}

/// How the optimizer judges a hex ([`OptimizeOptions::judge_children`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Judge {
    /// Verdict's scaled Jacobian of the hex.
    Verdict,
    /// The smallest scaled Jacobian of the 8 children one subdivision makes of it.
    Children,
}

impl Judge {
    fn of(opts: &OptimizeOptions) -> Judge {
        if opts.judge_children {
            Judge::Children
        } else {
            Judge::Verdict
        }
    }

    /// The scaled Jacobian the optimizer works on.
    fn quality(self, p: &[DVec3; 8]) -> f64 {
        match self {
            Judge::Verdict => scaled_jacobian(p),
            Judge::Children => {
                let grid = subdivision_grid(p);
                (0..8)
                    .map(|c| scaled_jacobian(&child_nodes(&grid, c)))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// [`Judge::quality`] of four hexes (the Verdict one in packed lanes, the same bits).
    fn quality_x4(self, p: &[[DVec3; 8]; 4]) -> [f64; 4] {
        match self {
            Judge::Verdict => scaled_jacobians_exact_x4(p),
            Judge::Children => p.map(|p| self.quality(&p)),
        }
    }
}

/// The hexes around each vertex, and the [`Judge`] of those hexes (carried along so that
/// every local evaluation uses the same one).
struct Adjacency {
    offsets: Vec<u32>,
    /// (hex, local index of the vertex in it)
    entries: Vec<(u32, u8)>,
    judge: Judge,
}

impl Adjacency {
    /// [`Judge::quality`] of every hex, in parallel, four at a time.
    fn qualities(&self, mesh: &HexMesh) -> Vec<f64> {
        let mut out = vec![0.0; mesh.hexes.len()];
        out.par_chunks_mut(256)
            .zip(mesh.hexes.par_chunks(256))
            .for_each(|(out, hexes)| {
                let mut batch = [[DVec3::ZERO; 8]; 4];
                for (dst, four) in out.chunks_mut(4).zip(hexes.chunks(4)) {
                    for (lane, slot) in batch.iter_mut().enumerate() {
                        let hex = &four[lane.min(four.len() - 1)];
                        for (o, &v) in slot.iter_mut().zip(hex) {
                            *o = mesh.positions[v as usize];
                        }
                    }
                    dst.copy_from_slice(&self.judge.quality_x4(&batch)[..four.len()]);
                }
            });
        out
    }

    /// [`Judge::quality`] of the hexes around vertex `v` with `v` at `x`, in their order,
    /// four at a time.
    fn qualities_around(&self, mesh: &HexMesh, v: usize, x: DVec3, mut each: impl FnMut(f64)) {
        let around = self.of(v);
        // Filled in place: building the arrays with `array::from_fn` copies them (memmove
        // was 5 % of the time).
        let points = |&(h, k): &(u32, u8), out: &mut [DVec3; 8]| {
            let hex = &mesh.hexes[h as usize];
            for (i, o) in out.iter_mut().enumerate() {
                *o = if i == k as usize {
                    x
                } else {
                    mesh.positions[hex[i] as usize]
                };
            }
        };
        let mut batch = [[DVec3::ZERO; 8]; 4];
        for four in around.chunks(4) {
            for (lane, slot) in batch.iter_mut().enumerate() {
                points(&four[lane.min(four.len() - 1)], slot);
            }
            for &q in &self.judge.quality_x4(&batch)[..four.len()] {
                each(q);
            }
        }
    }
    fn new(mesh: &HexMesh, judge: Judge) -> Adjacency {
        let n = mesh.positions.len();
        let mut offsets = vec![0u32; n + 1];
        for h in &mesh.hexes {
            for &v in h {
                offsets[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        let mut fill = offsets.clone();
        let mut entries = vec![(0u32, 0u8); offsets[n] as usize];
        for (hi, h) in mesh.hexes.iter().enumerate() {
            for (k, &v) in h.iter().enumerate() {
                entries[fill[v as usize] as usize] = (hi as u32, k as u8);
                fill[v as usize] += 1;
            }
        }
        Adjacency {
            offsets,
            entries,
            judge,
        }
    }
    fn of(&self, v: usize) -> &[(u32, u8)] {
        &self.entries[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

/// Greedy colouring: no two vertices of a colour share a hex. Returns the vertices per colour.
fn colour(mesh: &HexMesh, adj: &Adjacency, movable: &[bool]) -> Vec<Vec<u32>> {
    let n = mesh.positions.len();
    let mut colour_of = vec![u32::MAX; n];
    let mut classes: Vec<Vec<u32>> = Vec::new();
    let mut used: Vec<u32> = Vec::new();
    for v in 0..n {
        if !movable[v] {
            continue;
        }
        used.clear();
        for &(h, _) in adj.of(v) {
            for &w in &mesh.hexes[h as usize] {
                let c = colour_of[w as usize];
                if c != u32::MAX {
                    used.push(c);
                }
            }
        }
        let mut c = 0u32;
        while used.contains(&c) {
            c += 1;
        }
        colour_of[v] = c;
        if classes.len() <= c as usize {
            classes.push(Vec::new());
        }
        classes[c as usize].push(v as u32);
    }
    classes
}

/// What a vertex's energy sums over the corners around it: `measure` to the `power`, with
/// the determinant regularized by `eps_rel`.
#[derive(Debug, Clone, Copy)]
struct Energy {
    measure: CornerMeasure,
    power: i32,
    eps_rel: f64,
}

impl Energy {
    /// The untangling's energy: mean ratio, linear, barrier softened by `eps_rel`.
    fn untangling(eps_rel: f64) -> Energy {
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
    fn quality(measure: CornerMeasure) -> Energy {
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
fn small_power(f: f64, power: i32) -> f64 {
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
fn corner_values_x4(p: &[[DVec3; 4]; 4], energy: Energy) -> [f64; 4] {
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
fn corner_energies_x4(p: &[[DVec3; 4]; 4], energy: Energy) -> ([f64; 4], [[DVec3; 4]; 4]) {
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
fn subdivision_grid(p: &[DVec3; 8]) -> [DVec3; 27] {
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
fn child_nodes(grid: &[DVec3; 27], c: usize) -> [DVec3; 8] {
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
fn vertex_value(mesh: &HexMesh, adj: &Adjacency, v: usize, x: DVec3, energy: Energy) -> f64 {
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
fn vertex_energy(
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

fn local_min_sj(mesh: &HexMesh, adj: &Adjacency, v: usize, x: DVec3) -> f64 {
    let mut least = f64::INFINITY;
    adj.qualities_around(mesh, v, x, |q| least = least.min(q));
    least
}

/// The smallest of the live qualities `q` of the hexes around `v`: [`local_min_sj`] at its
/// current position, without computing them again.
fn live_min(adj: &Adjacency, v: usize, q: &[f64]) -> f64 {
    let mut least = f64::INFINITY;
    for &(h, _) in adj.of(v) {
        least = least.min(q[h as usize]);
    }
    least
}

/// The qualities of the hexes around `v` with `v` at `y`, in adjacency order, into `out`;
/// returns their smallest (the same as [`local_min_sj`]).
fn qualities_at(mesh: &HexMesh, adj: &Adjacency, v: usize, y: DVec3, out: &mut Vec<f64>) -> f64 {
    out.clear();
    let mut least = f64::INFINITY;
    adj.qualities_around(mesh, v, y, |s| {
        least = least.min(s);
        out.push(s);
    });
    least
}

/// Whether the hexes around `v` that are valid in the live qualities `q` stay valid with the
/// qualities `after` (in adjacency order).
fn keeps_valid(adj: &Adjacency, v: usize, q: &[f64], after: &[f64]) -> bool {
    adj.of(v)
        .iter()
        .zip(after)
        .all(|(&(h, _), &s)| q[h as usize] <= 0.0 || s > 0.0)
}

/// Whether moving `v` from `x` to `y` keeps every hex around it within `cap` of edge ratio,
/// or no more stretched than it was (always true when `cap` is 0).
fn keeps_shape(mesh: &HexMesh, adj: &Adjacency, v: usize, x: DVec3, y: DVec3, cap: f64) -> bool {
    if cap <= 0.0 {
        return true;
    }
    adj.of(v).iter().all(|&(h, k)| {
        let mut p = mesh.hex_points(h as usize);
        p[k as usize] = y;
        let after = edge_ratio(&p);
        after <= cap || {
            p[k as usize] = x;
            after <= edge_ratio(&p)
        }
    })
}

/// An accepted move of one vertex: where to, and the qualities of its hexes there (in
/// adjacency order), so that the live qualities follow the mesh without a new pass.
struct Move {
    to: DVec3,
    qualities: Vec<f64>,
}

fn mean_edge(mesh: &HexMesh, adj: &Adjacency, v: usize) -> f64 {
    let x = mesh.positions[v];
    let (mut sum, mut n) = (0.0, 0);
    for &(h, k) in adj.of(v) {
        let hex = &mesh.hexes[h as usize];
        let k = k as usize;
        // The three hex edges at node k: along the ring and to the opposite face.
        let ring = if k < 4 {
            [(k + 1) % 4, (k + 3) % 4, k + 4]
        } else {
            [4 + (k - 3) % 4, 4 + (k - 1) % 4, k - 4]
        };
        for i in ring {
            sum += (mesh.positions[hex[i] as usize] - x).length();
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// How far from where the untangling found it a vertex may go: [`UNTANGLE_REACH`] of its mean
/// edge length then. The untangling energy of a fold can keep falling as a vertex walks away,
/// and its steps grow with the edges it stretches: without a bound, tree6.cgr's coarse mesh
/// under a rigid motion spread over 300 radii and stayed tangled.
struct Leash {
    origin: Vec<DVec3>,
    reach: Vec<f64>,
}

/// See [`Leash`], in mean edge lengths.
const UNTANGLE_REACH: f64 = 1.5;

impl Leash {
    fn new(mesh: &HexMesh, adj: &Adjacency) -> Self {
        let reach = (0..mesh.positions.len())
            .into_par_iter()
            .map(|v| UNTANGLE_REACH * mean_edge(mesh, adj, v))
            .collect();
        Leash {
            origin: mesh.positions.clone(),
            reach,
        }
    }

    fn holds(&self, v: usize, y: DVec3) -> bool {
        (y - self.origin[v]).length() <= self.reach[v]
    }
}

/// `dir` without its component along `normal`.
fn tangent(dir: DVec3, normal: Option<DVec3>) -> DVec3 {
    match normal {
        Some(n) => dir - n * n.dot(dir),
        None => dir,
    }
}

/// One trial move of vertex `v`; returns the accepted new position.
#[allow(clippy::too_many_arguments)]
fn try_move(
    mesh: &HexMesh,
    adj: &Adjacency,
    q: &[f64],
    v: usize,
    freedom: Freedom,
    target: Option<&dyn Target>,
    energy: Energy,
    untangling: Option<&Leash>,
    keep: f64,
    stretch: f64,
    start: f64,
) -> Option<(Move, f64)> {
    if freedom == Freedom::Fixed {
        return None;
    }
    let x = mesh.positions[v];
    let (e0, g) = vertex_energy(mesh, adj, v, x, energy);
    let len = mean_edge(mesh, adj, v);
    if !g.is_finite() || g.length_squared() == 0.0 || len == 0.0 {
        return None;
    }
    let dir = tangent(-g, freedom.normal(target, x, LAST_STEP * len)).normalize_or_zero();
    if dir == DVec3::ZERO {
        return None;
    }
    let old_min = if untangling.is_some() {
        f64::NEG_INFINITY
    } else {
        live_min(adj, v, q)
    };
    let mut after = Vec::with_capacity(adj.of(v).len());
    let mut fraction = start;
    while fraction >= LAST_STEP {
        let step = fraction * len;
        let y = freedom.place(target, x + dir * step, step);
        if untangling.is_some_and(|leash| !leash.holds(v, y)) {
            fraction *= 0.5;
            continue;
        }
        let e1 = vertex_value(mesh, adj, v, y, energy);
        if e1 < e0 && e1.is_finite() {
            let least = qualities_at(mesh, adj, v, y, &mut after);
            // While untangling any decrease is taken, except one that inverts a hex that was
            // valid: the set of valid hexes only grows. For quality, around an inverted hex
            // the old minimum is negative: a valid hex may still not invert.
            let accepted = if untangling.is_some() {
                keeps_valid(adj, v, q, &after)
            } else {
                least >= old_min.min(keep)
                    && (old_min > 0.0 || keeps_valid(adj, v, q, &after))
                    && keeps_shape(mesh, adj, v, x, y, stretch)
            };
            if accepted {
                let to = Move {
                    to: y,
                    qualities: after,
                };
                return Some((to, fraction));
            }
        }
        fraction *= 0.5;
    }
    None
}

fn freedoms(mesh: &HexMesh, target: Option<&dyn Target>, opts: &OptimizeOptions) -> Vec<Freedom> {
    const NO_CAP: u32 = u32::MAX;
    const SEVERAL_CAPS: u32 = u32::MAX - 1;
    let n = mesh.positions.len();
    let (mut on_wall, mut cap_of) = (vec![false; n], vec![NO_CAP; n]);
    for (q, tag) in mesh.boundary_quads.iter().zip(&mesh.boundary_tags) {
        for &v in q {
            let v = v as usize;
            match *tag {
                BoundaryTag::Wall => on_wall[v] = true,
                BoundaryTag::Cap(c) if cap_of[v] == NO_CAP || cap_of[v] == c => cap_of[v] = c,
                BoundaryTag::Cap(_) => cap_of[v] = SEVERAL_CAPS,
            }
        }
    }
    let slides = target.is_some() && opts.slide_boundary;
    let planes = cap_planes(mesh);
    (0..n)
        .map(|v| match (on_wall[v], cap_of[v]) {
            (false, NO_CAP) => Freedom::Free,
            // Surface jobs: the whole boundary follows the surface.
            _ if opts.fit_caps && slides => Freedom::Slide,
            (true, NO_CAP) if slides => Freedom::Slide,
            (true, NO_CAP) => Freedom::Fixed,
            // The inside of a flat cap spreads in its plane; its rim stays where it is (flat
            // inlets and outlets of the tube's own section).
            (false, c) if c != SEVERAL_CAPS => match planes.get(c as usize) {
                Some(Some(normal)) => Freedom::InPlane(*normal),
                _ => Freedom::Fixed,
            },
            _ => Freedom::Fixed,
        })
        .collect()
}

/// Per cap, the unit normal of its plane, or None when its vertices are not coplanar (to
/// 1e-9 of its size) — such a cap's vertices stay where they are.
fn cap_planes(mesh: &HexMesh) -> Vec<Option<DVec3>> {
    let mut quads: Vec<Vec<[u32; 4]>> = vec![Vec::new(); mesh.caps.len()];
    for (q, tag) in mesh.boundary_quads.iter().zip(&mesh.boundary_tags) {
        if let BoundaryTag::Cap(c) = *tag
            && let Some(list) = quads.get_mut(c as usize)
        {
            list.push(*q);
        }
    }
    quads
        .iter()
        .map(|quads| {
            let p = |v: u32| mesh.positions[v as usize];
            let normal = quads
                .iter()
                .map(|q| (p(q[2]) - p(q[0])).cross(p(q[3]) - p(q[1])))
                .sum::<DVec3>()
                .try_normalize()?;
            let first = p(quads.first()?[0]);
            let size = quads
                .iter()
                .flatten()
                .map(|&v| (p(v) - first).length())
                .fold(0.0, f64::max);
            let flat = quads
                .iter()
                .flatten()
                .all(|&v| normal.dot(p(v) - first).abs() <= 1e-9 * size);
            flat.then_some(normal)
        })
        .collect()
}

/// Optimizes `mesh` in place (see the module documentation).
pub fn optimize(
    mesh: &mut HexMesh,
    target: Option<&dyn Target>,
    opts: &OptimizeOptions,
) -> OptimizeStats {
    optimize_until(mesh, target, opts, &|| false)
}

/// [`optimize`], asking `stop` before every sweep: when it answers true the mesh is left as
/// it is (accepted moves only) and [`OptimizeStats::stopped`] is set.
pub fn optimize_until(
    mesh: &mut HexMesh,
    target: Option<&dyn Target>,
    opts: &OptimizeOptions,
    stop: &(dyn Fn() -> bool + Sync),
) -> OptimizeStats {
    let adj = Adjacency::new(mesh, Judge::of(opts));
    let freedom = freedoms(mesh, target, opts);
    let movable: Vec<bool> = freedom.iter().map(|f| *f != Freedom::Fixed).collect();
    // Wall vertices leave the surface while untangling (tubes that meet at a tight junction
    // may need it); the fit afterwards brings them back under the acceptance test. Caps stay
    // put: a cap that spreads while its hexes are still folded can trap the untangling (a
    // leaf inside its neighbour's tube).
    let loose: Vec<Freedom> = freedom
        .iter()
        .map(|&f| match f {
            Freedom::Slide => Freedom::Free,
            Freedom::InPlane(_) => Freedom::Fixed,
            f => f,
        })
        .collect();
    // The untangling has its own colours, over the vertices it moves.
    let loose_movable: Vec<bool> = loose.iter().map(|f| *f != Freedom::Fixed).collect();
    let untangle_classes = colour(mesh, &adj, &loose_movable);
    let classes = if loose_movable == movable {
        untangle_classes.clone()
    } else {
        colour(mesh, &adj, &movable)
    };
    let sj = |m: &HexMesh| adj.qualities(m);
    let mut q = sj(mesh);
    let mut stats = OptimizeStats {
        min_before: minimum(&q),
        colours: classes.len(),
        ..OptimizeStats::default()
    };
    // Untangle: every vertex of a hex that is inverted (or nearly flat), ε shrinking.
    let mut eps_rel = 0.1;
    // Taken on the first sweep: most meshes have nothing to untangle.
    let mut leash: Option<Leash> = None;
    while stats.untangle_sweeps < opts.untangle_sweeps && q.iter().any(|&s| s <= 1e-3) {
        if stop() {
            stats.stopped = true;
            break;
        }
        let active = active_vertices(mesh, &q, 1e-3, 2);
        let leash = &*leash.get_or_insert_with(|| Leash::new(mesh, &adj));
        sweep(
            mesh,
            &adj,
            &mut q,
            &untangle_classes,
            &active,
            &loose,
            target,
            Energy::untangling(eps_rel),
            Some(leash),
            opts.keep_threshold,
            0.0,
            None,
        );
        eps_rel = (eps_rel * 0.7).max(1e-4);
        stats.untangle_sweeps += 1;
    }
    stats.untangled = q.iter().all(|&s| s > 0.0);
    trace_phase("untangle", stats.untangle_sweeps, &q);
    // A sweep of the quality phase and of the finish: a vertex is tried again only if a hex
    // around it changed in the previous sweep and is below `active_below`.
    let sweep_changed = |mesh: &mut HexMesh,
                         q: &mut [f64],
                         changed: &[bool],
                         freedom: &[Freedom],
                         energy: Energy,
                         keep: f64,
                         steps: Option<&mut [f64]>| {
        let active = active_changed(mesh, &adj, q, changed, opts.active_below);
        // The mean ratio sees edge lengths; the finish's measure needs the guard.
        let stretch = if energy.measure == CornerMeasure::MeanRatio {
            0.0
        } else {
            opts.max_stretch
        };
        sweep(
            mesh, &adj, q, &classes, &active, freedom, target, energy, None, keep, stretch, steps,
        )
    };
    // Quality: the acceptance test never lets a vertex's worst hex get worse below
    // `keep_threshold`, so it runs on partly tangled meshes too.
    let quality_sweep = |mesh: &mut HexMesh, q: &mut [f64], changed: &[bool]| {
        let energy = Energy::quality(CornerMeasure::MeanRatio);
        sweep_changed(
            mesh,
            q,
            changed,
            &freedom,
            energy,
            opts.keep_threshold,
            None,
        )
    };
    let mut last = (minimum(&q), mean(&q));
    let mut changed = vec![true; mesh.hexes.len()];
    while stats.quality_sweeps < opts.quality_sweeps && !stats.stopped {
        if stop() {
            stats.stopped = true;
            break;
        }
        let moved = quality_sweep(mesh, &mut q, &changed);
        changed = hexes_touching(mesh, &moved);
        stats.quality_sweeps += 1;
        let now = (minimum(&q), mean(&q));
        if moved.is_empty() || (now.0 - last.0 < 1e-4 && now.1 - last.1 < 1e-5) {
            stats.converged = true;
            break;
        }
        last = now;
    }
    trace_phase("quality", stats.quality_sweeps, &q);
    if let Some(target) = target
        && opts.close_gaps == Some(true)
    {
        for _ in 0..GAP_ROUNDS {
            if stop() {
                stats.stopped = true;
                break;
            }
            let moved = close_gaps(
                mesh,
                &adj,
                &mut q,
                &classes,
                &freedom,
                target,
                opts.max_stretch,
            );
            stats.gap_moves += moved.len();
            let mut changed = hexes_touching(mesh, &moved);
            for _ in 0..GAP_QUALITY_SWEEPS {
                let moved = quality_sweep(mesh, &mut q, &changed);
                stats.quality_sweeps += 1;
                changed = hexes_touching(mesh, &moved);
            }
        }
        trace_phase("gaps", stats.quality_sweeps, &q);
    }
    // Max-min polish of the worst hexes: a pattern search on the smallest scaled
    // Jacobian around each of their vertices, kept only when it rises.
    let polish_phase =
        |mesh: &mut HexMesh, q: &mut Vec<f64>, freedom: &[Freedom], stats: &mut OptimizeStats| {
            for _ in 0..opts.polish_sweeps {
                if stats.stopped || stop() {
                    stats.stopped = true;
                    break;
                }
                let worst = minimum(q);
                let active = active_vertices(mesh, q, worst + 0.02, 1);
                let moved = polish(
                    mesh,
                    &adj,
                    q,
                    &classes,
                    &active,
                    freedom,
                    target,
                    opts.max_stretch,
                );
                stats.polish_sweeps += 1;
                let now = minimum(q);
                if moved == 0 || now < worst + 1e-4 {
                    break;
                }
            }
        };
    polish_phase(mesh, &mut q, &freedom, &mut stats);
    trace_phase("polish", stats.polish_sweeps, &q);
    // Finish: raise the mean with `finish_measure` (the polish traded some of it for the
    // minimum) without letting any hex fall below the minimum reached.
    let floor = minimum(&q);
    let freedom = match target {
        Some(t) if opts.hold_creases => hold_creases(mesh, t, &freedom),
        _ => freedom,
    };
    let keep = floor.max(opts.keep_threshold.min(floor + 0.05));
    let finish = Energy::quality(opts.finish_measure);
    let finish_phase = |mesh: &mut HexMesh,
                        q: &mut Vec<f64>,
                        keep: f64,
                        sweeps: usize,
                        steps: &mut [f64],
                        stats: &mut OptimizeStats| {
        let mut changed = vec![true; mesh.hexes.len()];
        for _ in 0..sweeps {
            if stats.stopped || stop() {
                stats.stopped = true;
                break;
            }
            let remembered = opts.remember_steps.then_some(&mut *steps);
            let moved = sweep_changed(mesh, q, &changed, &freedom, finish, keep, remembered);
            changed = hexes_touching(mesh, &moved);
            stats.quality_sweeps += 1;
            if moved.is_empty() {
                break;
            }
        }
    };
    let mut finish_steps = vec![FIRST_STEP; mesh.positions.len()];
    finish_phase(
        mesh,
        &mut q,
        keep,
        opts.finish_sweeps,
        &mut finish_steps,
        &mut stats,
    );
    trace_phase("finish", stats.quality_sweeps, &q);
    // A second round: the finish's hexes polished again (from there the pattern search climbs
    // higher than it did before the finish), then a short finish at the raised floor to win
    // back the mean.
    if opts.refinish_sweeps > 0 && !stats.stopped {
        polish_phase(mesh, &mut q, &freedom, &mut stats);
        trace_phase("second polish", stats.polish_sweeps, &q);
        let floor = minimum(&q);
        finish_phase(
            mesh,
            &mut q,
            floor,
            opts.refinish_sweeps,
            &mut finish_steps,
            &mut stats,
        );
        trace_phase("second finish", stats.quality_sweeps, &q);
    }
    stats.min_after = minimum(&q);
    stats
}

/// The quality after a phase, for `RUST_LOG=tubehex=debug`.
fn trace_phase(phase: &str, sweeps: usize, q: &[f64]) {
    tracing::debug!(
        phase,
        sweeps,
        min = minimum(q),
        mean = mean(q),
        "optimizer phase done"
    );
}

/// The smallest scaled Jacobian (∞ for none).
fn minimum(q: &[f64]) -> f64 {
    q.iter().copied().fold(f64::INFINITY, f64::min)
}

fn mean(q: &[f64]) -> f64 {
    if q.is_empty() {
        0.0
    } else {
        q.iter().sum::<f64>() / q.len() as f64
    }
}

/// `freedom` with the sliding vertices on a crease of the target held
/// ([`OptimizeOptions::hold_creases`]). Blind to edge lengths, the inverse scaled Jacobian
/// would slide them off a sharp rim and round it (a closed cylinder's, 0.19 r → 0.29 r).
fn hold_creases(mesh: &HexMesh, target: &dyn Target, freedom: &[Freedom]) -> Vec<Freedom> {
    let normals: Vec<Option<DVec3>> = (0..mesh.positions.len())
        .into_par_iter()
        .map(|v| (freedom[v] == Freedom::Slide).then(|| target.normal(mesh.positions[v])))
        .collect();
    let cos_max = 40f64.to_radians().cos();
    let mut held = freedom.to_vec();
    for q in &mesh.boundary_quads {
        for i in 0..4 {
            let (a, b) = (q[i] as usize, q[(i + 1) % 4] as usize);
            if let (Some(na), Some(nb)) = (normals[a], normals[b])
                && na.dot(nb) < cos_max
            {
                held[a] = Freedom::Fixed;
                held[b] = Freedom::Fixed;
            }
        }
    }
    held
}

/// Vertices of hexes whose scaled Jacobian is below `below`, grown by `rings` hex rings.
fn active_vertices(mesh: &HexMesh, q: &[f64], below: f64, rings: usize) -> Vec<bool> {
    let mut active = vec![false; mesh.positions.len()];
    for (h, &s) in mesh.hexes.iter().zip(q) {
        if s < below {
            for &v in h {
                active[v as usize] = true;
            }
        }
    }
    for _ in 1..rings {
        let grown: Vec<bool> = active.clone();
        for h in &mesh.hexes {
            if h.iter().any(|&v| grown[v as usize]) {
                for &v in h {
                    active[v as usize] = true;
                }
            }
        }
    }
    active
}

/// One sweep over the colour classes; `q` holds the live qualities and follows every move.
/// Returns the moved vertices.
#[allow(clippy::too_many_arguments)]
fn sweep(
    mesh: &mut HexMesh,
    adj: &Adjacency,
    q: &mut [f64],
    classes: &[Vec<u32>],
    active: &[bool],
    freedom: &[Freedom],
    target: Option<&dyn Target>,
    energy: Energy,
    untangling: Option<&Leash>,
    keep: f64,
    stretch: f64,
    mut steps: Option<&mut [f64]>,
) -> Vec<u32> {
    let mut moved = Vec::new();
    for class in classes {
        let live: &[f64] = q;
        let tried: Vec<(u32, Option<(Move, f64)>)> = class
            .par_iter()
            .filter(|&&v| active[v as usize])
            .map(|&v| {
                let f = freedom[v as usize];
                let start = steps.as_deref().map_or(FIRST_STEP, |s| s[v as usize]);
                let tried = try_move(
                    mesh, adj, live, v as usize, f, target, energy, untangling, keep, stretch,
                    start,
                );
                (v, tried)
            })
            .collect();
        for (v, result) in tried {
            let next = match result {
                Some((to, step)) => {
                    apply(mesh, adj, q, v, to);
                    moved.push(v);
                    (2.0 * step).min(FIRST_STEP)
                }
                None => FIRST_STEP,
            };
            if let Some(s) = steps.as_deref_mut() {
                s[v as usize] = next;
            }
        }
    }
    moved
}

/// Moves vertex `v` and its hexes' live qualities. The vertices of a colour share no hex,
/// so the other corners of those hexes did not move since the qualities were computed.
fn apply(mesh: &mut HexMesh, adj: &Adjacency, q: &mut [f64], v: u32, to: Move) {
    mesh.positions[v as usize] = to.to;
    for (&(h, _), &s) in adj.of(v as usize).iter().zip(&to.qualities) {
        q[h as usize] = s;
    }
}

/// The first trial step of a vertex, in mean edge lengths.
const FIRST_STEP: f64 = 0.25;
/// The last: the trials halve from the first down to this one.
const LAST_STEP: f64 = FIRST_STEP / 16.0;

/// Hexes with a vertex in `moved`.
fn hexes_touching(mesh: &HexMesh, moved: &[u32]) -> Vec<bool> {
    let mut flag = vec![false; mesh.positions.len()];
    for &v in moved {
        flag[v as usize] = true;
    }
    mesh.hexes
        .iter()
        .map(|h| h.iter().any(|&v| flag[v as usize]))
        .collect()
}

/// Vertices of changed hexes whose scaled Jacobian is below `below`.
fn active_changed(
    mesh: &HexMesh,
    adj: &Adjacency,
    q: &[f64],
    changed: &[bool],
    below: f64,
) -> Vec<bool> {
    (0..mesh.positions.len())
        .map(|v| {
            adj.of(v)
                .iter()
                .any(|&(h, _)| changed[h as usize] && q[h as usize] < below)
        })
        .collect()
}

/// One max-min polish sweep: a pattern search on the smallest scaled Jacobian around each
/// active vertex. Returns the number of vertices moved.
#[allow(clippy::too_many_arguments)]
fn polish(
    mesh: &mut HexMesh,
    adj: &Adjacency,
    q: &mut [f64],
    classes: &[Vec<u32>],
    active: &[bool],
    freedom: &[Freedom],
    target: Option<&dyn Target>,
    stretch: f64,
) -> usize {
    let mut moved = 0;
    for class in classes {
        let live: &[f64] = q;
        let updates: Vec<(u32, Move)> = class
            .par_iter()
            .filter(|&&v| active[v as usize])
            .filter_map(|&v| {
                let f = freedom[v as usize];
                polish_vertex(mesh, adj, live, v as usize, f, target, stretch).map(|to| (v, to))
            })
            .collect();
        moved += updates.len();
        for (v, to) in updates {
            apply(mesh, adj, q, v, to);
        }
    }
    moved
}

fn polish_vertex(
    mesh: &HexMesh,
    adj: &Adjacency,
    q: &[f64],
    v: usize,
    freedom: Freedom,
    target: Option<&dyn Target>,
    stretch: f64,
) -> Option<Move> {
    if freedom == Freedom::Fixed {
        return None;
    }
    let x = mesh.positions[v];
    let current = live_min(adj, v, q);
    let len = mean_edge(mesh, adj, v);
    let normal = freedom.normal(target, x, LAST_STEP * len);
    // The axes, and the descent direction of a high power of the energy (close to max-min).
    let max_min = Energy {
        power: 8,
        ..Energy::quality(CornerMeasure::MeanRatio)
    };
    let (_, g) = vertex_energy(mesh, adj, v, x, max_min);
    let dirs = [
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
        (-g).normalize_or_zero(),
    ];
    let mut best = (current, x);
    let (mut best_qualities, mut after) = (Vec::new(), Vec::with_capacity(adj.of(v).len()));
    // Steps in edge lengths, the first that raises the local minimum wins; the long one
    // comes last, for a vertex the short ones cannot free (a wall quad stuck as a dart
    // between its hexes' minima: dinopet.skel under a rigid motion, 0.412 without it).
    for h in [0.1, 0.03, 0.01, 0.3] {
        for d in dirs {
            let d = tangent(d, normal);
            if d.length_squared() < 1e-12 {
                continue;
            }
            let y = freedom.place(target, x + d.normalize() * (h * len), h * len);
            let m = qualities_at(mesh, adj, v, y, &mut after);
            if m > best.0 + 1e-6
                && (current > 0.0 || keeps_valid(adj, v, q, &after))
                && keeps_shape(mesh, adj, v, x, y, stretch)
            {
                best = (m, y);
                std::mem::swap(&mut best_qualities, &mut after);
            }
        }
        if best.1 != x {
            break;
        }
    }
    (best.1 != x).then_some(Move {
        to: best.1,
        qualities: best_qualities,
    })
}

mod fit;
#[cfg(test)]
mod scalar;

pub use fit::{FitStats, fit_boundary};
use fit::{GAP_QUALITY_SWEEPS, GAP_ROUNDS, close_gaps};

#[cfg(test)]
mod tests {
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
        let inside_cap = |p: DVec3| {
            (p.z == 0.0 || p.z == 3.0) && p.x > 0.0 && p.x < 3.0 && p.y > 0.0 && p.y < 3.0
        };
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
            } else if g.z == 0.0
                || g.z == 3.0
                || g.x == 0.0
                || g.x == 3.0
                || g.y == 0.0
                || g.y == 3.0
            {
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
                )
                .len();
            }
            (m, moves)
        };
        let mut leash = Leash::new(&start, &adj);
        for r in &mut leash.reach {
            *r *= 0.1;
        }
        let past =
            |m: &HexMesh, v: usize| (m.positions[v] - leash.origin[v]).length() > leash.reach[v];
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
                    &mut m, &adj, &mut q, &classes, &all, &freedom, None, energy, untangling, 0.7,
                    0.0, steps,
                );
                moves += moved.len();
                assert_eq!(q, adj.qualities(&m));
            }
        }
        moves += polish(&mut m, &adj, &mut q, &classes, &all, &freedom, None, 0.0);
        assert_eq!(q, adj.qualities(&m));
        assert!(moves > 0);
        // The finish remembered steps: some below the first one.
        assert!(steps.iter().any(|&s| s < FIRST_STEP));
    }
}
