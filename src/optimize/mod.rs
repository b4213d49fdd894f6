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
//!
//! Layout: `options` (what a caller sets and gets back), `energy` (the corner energies and
//! their gradients, and the children a subdivision makes of a hex), `fit` (the wall's move
//! onto the target, and the closing of the gaps it leaves); the phases and sweeps are here.

use crate::fit::Target;
use crate::hexmesh::{BoundaryTag, HexMesh};
use crate::quality::{edge_ratio, scaled_jacobian, scaled_jacobians_exact_x4};
use glam::DVec3;
use rayon::prelude::*;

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
        let corners = mesh.hexes.iter().enumerate().flat_map(|(hi, h)| {
            h.iter()
                .enumerate()
                .map(move |(k, &v)| (v as usize, (hi as u32, k as u8)))
        });
        let (offsets, entries) = crate::csr::csr(mesh.positions.len(), corners);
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
) -> Trial {
    // Refused before any trial: no floor involved.
    const NOT_TRIED: Trial = Trial::Failed { floored: false };
    if freedom == Freedom::Fixed {
        return NOT_TRIED;
    }
    let x = mesh.positions[v];
    let (e0, g) = vertex_energy(mesh, adj, v, x, energy);
    let len = mean_edge(mesh, adj, v);
    if !g.is_finite() || g.length_squared() == 0.0 || len == 0.0 {
        return NOT_TRIED;
    }
    let dir = tangent(-g, freedom.normal(target, x, LAST_STEP * len)).normalize_or_zero();
    if dir == DVec3::ZERO {
        return NOT_TRIED;
    }
    let old_min = if untangling.is_some() {
        f64::NEG_INFINITY
    } else {
        live_min(adj, v, q)
    };
    let mut after = Vec::with_capacity(adj.of(v).len());
    let mut floored = false;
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
                let above_floor = least >= old_min.min(keep);
                floored |= !above_floor;
                above_floor
                    && (old_min > 0.0 || keeps_valid(adj, v, q, &after))
                    && keeps_shape(mesh, adj, v, x, y, stretch)
            };
            if accepted {
                let to = Move {
                    to: y,
                    qualities: after,
                };
                return Trial::Moved(to, fraction);
            }
        }
        fraction *= 0.5;
    }
    Trial::Failed { floored }
}

/// What [`try_move`] did with a vertex.
enum Trial {
    /// Accepted: the move, and the step it took (in mean edges).
    Moved(Move, f64),
    /// Turned down; `floored` when a trial was refused only because it went below the floor
    /// (`keep`), so that a phase with another floor may accept it.
    Failed { floored: bool },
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
    let creases = target.and_then(|t| t.creases());
    let on_crease = |v: usize| creases.is_some_and(|c| c.holds(mesh.positions[v]));
    (0..n)
        .map(|v| match (on_wall[v], cap_of[v]) {
            (false, NO_CAP) => Freedom::Free,
            // A vertex on a sharp crease of the target, where the fit projected it, stays
            // there: sliding would round the crease ([`crate::fit::Creases`]).
            _ if slides && on_crease(v) => Freedom::Fixed,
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
            None,
        );
        eps_rel = (eps_rel * 0.7).max(1e-4);
        stats.untangle_sweeps += 1;
    }
    stats.untangled = q.iter().all(|&s| s > 0.0);
    trace_phase("untangle", stats.untangle_sweeps, &q);
    // A sweep of the quality phase and of the finish: a vertex is tried again only if a hex
    // around it changed in the previous sweep and is below `active_below` (in the finish with
    // the inverse scaled Jacobian, `finish_active_below`), and it is not `settled`.
    let sweep_changed = |mesh: &mut HexMesh,
                         q: &mut [f64],
                         changed: &[bool],
                         freedom: &[Freedom],
                         energy: Energy,
                         keep: f64,
                         steps: Option<&mut [f64]>,
                         settled: &mut Settled| {
        // The mean ratio sees edge lengths; the finish's measure needs the guard, and it
        // straightens hexes the mean ratio leaves alone.
        let (below, stretch) = if energy.measure == CornerMeasure::MeanRatio {
            (opts.active_below, 0.0)
        } else {
            (opts.finish_active_below, opts.max_stretch)
        };
        let active = active_changed(mesh, &adj, q, changed, below);
        sweep(
            mesh,
            &adj,
            q,
            &classes,
            &active,
            freedom,
            target,
            energy,
            None,
            keep,
            stretch,
            steps,
            Some(settled),
        )
    };
    // Quality: the acceptance test never lets a vertex's worst hex get worse below
    // `keep_threshold`, so it runs on partly tangled meshes too.
    let quality_sweep =
        |mesh: &mut HexMesh, q: &mut [f64], changed: &[bool], settled: &mut Settled| {
            let energy = Energy::quality(CornerMeasure::MeanRatio);
            sweep_changed(
                mesh,
                q,
                changed,
                &freedom,
                energy,
                opts.keep_threshold,
                None,
                settled,
            )
        };
    let mut quality_settled = Settled::new(mesh.positions.len());
    let mut last = (minimum(&q), mean(&q));
    let mut changed = vec![true; mesh.hexes.len()];
    while stats.quality_sweeps < opts.quality_sweeps && !stats.stopped {
        if stop() {
            stats.stopped = true;
            break;
        }
        let moved = quality_sweep(mesh, &mut q, &changed, &mut quality_settled);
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
            for &v in &moved {
                quality_settled.unsettle_around(mesh, &adj, v);
            }
            let mut changed = hexes_touching(mesh, &moved);
            for _ in 0..GAP_QUALITY_SWEEPS {
                let moved = quality_sweep(mesh, &mut q, &changed, &mut quality_settled);
                stats.quality_sweeps += 1;
                changed = hexes_touching(mesh, &moved);
            }
        }
        trace_phase("gaps", stats.quality_sweeps, &q);
    }
    // Max-min polish of the worst hexes: a pattern search on the smallest scaled
    // Jacobian around each of their vertices, kept only when it rises.
    // Returns the vertices it moved.
    let polish_phase =
        |mesh: &mut HexMesh, q: &mut Vec<f64>, freedom: &[Freedom], stats: &mut OptimizeStats| {
            let mut all_moved = Vec::new();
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
                let none = moved.is_empty();
                all_moved.extend(moved);
                if none || now < worst + 1e-4 {
                    break;
                }
            }
            all_moved
        };
    polish_phase(mesh, &mut q, &freedom, &mut stats);
    trace_phase("polish", stats.polish_sweeps, &q);
    // Finish: raise the mean with `finish_measure` (the polish traded some of it for the
    // minimum) without letting any hex fall below the minimum reached.
    let floor = minimum(&q);
    // The fidelity polish lets the vertices the finish holds on creases move too: they are
    // held so that the finish's measure, blind to the surface, does not round a sharp rim,
    // and the polish only brings the wall nearer to it.
    let held = match target {
        Some(t) if opts.hold_creases => Some(hold_creases(mesh, t, &freedom)),
        _ => None,
    };
    let (sliding, freedom): (&[Freedom], &[Freedom]) =
        (&freedom, held.as_deref().unwrap_or(&freedom));
    let keep = floor.max(opts.keep_threshold.min(floor + 0.05));
    let finish = Energy::quality(opts.finish_measure);
    let finish_phase = |mesh: &mut HexMesh,
                        q: &mut Vec<f64>,
                        keep: f64,
                        sweeps: usize,
                        steps: &mut [f64],
                        settled: &mut Settled,
                        stats: &mut OptimizeStats| {
        let mut changed = vec![true; mesh.hexes.len()];
        for _ in 0..sweeps {
            if stats.stopped || stop() {
                stats.stopped = true;
                break;
            }
            let remembered = opts.remember_steps.then_some(&mut *steps);
            let moved = sweep_changed(
                mesh, q, &changed, freedom, finish, keep, remembered, settled,
            );
            changed = hexes_touching(mesh, &moved);
            stats.quality_sweeps += 1;
            tracing::trace!(
                moved = moved.len(),
                min = minimum(q),
                mean = mean(q),
                "finish sweep"
            );
            if moved.is_empty() {
                break;
            }
        }
    };
    let mut finish_steps = vec![FIRST_STEP; mesh.positions.len()];
    let mut finish_settled = Settled::new(mesh.positions.len());
    finish_phase(
        mesh,
        &mut q,
        keep,
        opts.finish_sweeps,
        &mut finish_steps,
        &mut finish_settled,
        &mut stats,
    );
    trace_phase("finish", stats.quality_sweeps, &q);
    // A second round: the finish's hexes polished again (from there the pattern search climbs
    // higher than it did before the finish), then a short finish at the raised floor to win
    // back the mean. The same energy, freedoms and steps: what the first round settled and
    // the polish did not touch stays settled.
    if opts.refinish_sweeps > 0 && !stats.stopped {
        let polished = polish_phase(mesh, &mut q, freedom, &mut stats);
        trace_phase("second polish", stats.polish_sweeps, &q);
        for &v in &polished {
            finish_settled.unsettle_around(mesh, &adj, v);
        }
        let floor = minimum(&q);
        if floor != keep {
            finish_settled.new_floor();
        }
        finish_phase(
            mesh,
            &mut q,
            floor,
            opts.refinish_sweeps,
            &mut finish_steps,
            &mut finish_settled,
            &mut stats,
        );
        trace_phase("second finish", stats.quality_sweeps, &q);
    }
    if let Some(target) = target
        && opts.fit_farthest == Some(true)
        && !stats.stopped
    {
        stats.fidelity_moves = fidelity::fit_farthest(
            mesh,
            &adj,
            &mut q,
            &classes,
            sliding,
            target,
            opts.max_stretch,
            stop,
        );
        trace_phase("fidelity", stats.quality_sweeps, &q);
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
    steps: Option<&mut [f64]>,
    settled: Option<&mut Settled>,
) -> Vec<u32> {
    let mut moved = Vec::new();
    over_classes(
        mesh,
        q,
        classes,
        &mut (steps, settled),
        |mesh, live, (steps, settled), v| {
            let skip = settled.as_deref().is_some_and(|s| s.is_settled(v as u32));
            if !active[v] || skip {
                return None;
            }
            let start = steps.as_deref().map_or(FIRST_STEP, |s| s[v]);
            Some(try_move(
                mesh, adj, live, v, freedom[v], target, energy, untangling, keep, stretch, start,
            ))
        },
        |mesh, q, (steps, settled), v, result| {
            let next = match result {
                Trial::Moved(to, step) => {
                    apply(mesh, adj, q, v, to);
                    moved.push(v);
                    if let Some(s) = settled.as_deref_mut() {
                        s.unsettle_around(mesh, adj, v);
                    }
                    (2.0 * step).min(FIRST_STEP)
                }
                Trial::Failed { floored } => {
                    if let Some(s) = settled.as_deref_mut() {
                        s.settle(v, floored);
                    }
                    FIRST_STEP
                }
            };
            if let Some(s) = steps.as_deref_mut() {
                s[v as usize] = next;
            }
        },
    );
    moved
}

/// Tries vertices colour by colour: within a class, `trial` runs on each of its vertices in
/// parallel (the vertices of a colour share no hex, so each sees the others' hexes as they
/// were) and gives `None` for one it does not try; then `outcome` takes the class's results in
/// its order, applying the moves and updating `state`, which the next class's trials read
/// (remembered steps, settled vertices).
pub(super) fn over_classes<S: Sync, T: Send>(
    mesh: &mut HexMesh,
    q: &mut [f64],
    classes: &[Vec<u32>],
    state: &mut S,
    trial: impl Fn(&HexMesh, &[f64], &S, usize) -> Option<T> + Sync,
    mut outcome: impl FnMut(&mut HexMesh, &mut [f64], &mut S, u32, T),
) {
    for class in classes {
        let (now, live, known) = (&*mesh, &*q, &*state);
        let results: Vec<(u32, T)> = class
            .par_iter()
            .filter_map(|&v| trial(now, live, known, v as usize).map(|t| (v, t)))
            .collect();
        for (v, t) in results {
            outcome(mesh, q, state, v, t);
        }
    }
}

/// The vertices whose last trial in a phase was turned down and around which nothing moved
/// since: trying one again with the same energy, freedoms, floor and first step would
/// compute the same refusal, so a sweep skips it. (The sweeps' own rule, a vertex is tried
/// when a hex of it changed in the previous sweep, also tries those whose neighbours moved
/// before their own trial, in an earlier colour, and every vertex at the start of the second
/// finish.) A phase with another floor tries again those refused by the floor
/// ([`Settled::new_floor`]).
struct Settled {
    settled: Vec<bool>,
    /// Settled, and some trial of it was refused only by the floor.
    floored: Vec<bool>,
}

impl Settled {
    fn new(vertices: usize) -> Settled {
        Settled {
            settled: vec![false; vertices],
            floored: vec![false; vertices],
        }
    }

    fn is_settled(&self, v: u32) -> bool {
        self.settled[v as usize]
    }

    fn settle(&mut self, v: u32, floored: bool) {
        self.settled[v as usize] = true;
        self.floored[v as usize] = floored;
    }

    /// The vertices of the hexes around `v`, which moved, are to be tried again.
    fn unsettle_around(&mut self, mesh: &HexMesh, adj: &Adjacency, v: u32) {
        for &(h, _) in adj.of(v as usize) {
            for &w in &mesh.hexes[h as usize] {
                self.settled[w as usize] = false;
                self.floored[w as usize] = false;
            }
        }
    }

    /// The floor changes: the vertices it refused are to be tried again.
    fn new_floor(&mut self) {
        for (s, f) in self.settled.iter_mut().zip(&mut self.floored) {
            if *f {
                *s = false;
                *f = false;
            }
        }
    }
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
/// active vertex. Returns the vertices moved.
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
) -> Vec<u32> {
    let mut moved = Vec::new();
    over_classes(
        mesh,
        q,
        classes,
        &mut (),
        |mesh, live, (), v| {
            if !active[v] {
                return None;
            }
            polish_vertex(mesh, adj, live, v, freedom[v], target, stretch)
        },
        |mesh, q, (), v, to| {
            apply(mesh, adj, q, v, to);
            moved.push(v);
        },
    );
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
    // The axes, and the descent direction of a high power of the energy (close to max-min).
    let max_min = Energy {
        power: 8,
        ..Energy::quality(CornerMeasure::MeanRatio)
    };
    let (_, g) = vertex_energy(mesh, adj, v, x, max_min);
    let descent = (-g).normalize_or_zero();
    let dirs: [DVec3; 7] = std::array::from_fn(|k| AXES.get(k).copied().unwrap_or(descent));
    // Steps in edge lengths, the first that raises the local minimum wins; the long one
    // comes last, for a vertex the short ones cannot free (a wall quad stuck as a dart
    // between its hexes' minima: dinopet.skel under a rigid motion, 0.412 without it).
    // The search minimizes: the score is the minimum's negative.
    pattern_search(
        mesh,
        adj,
        v,
        freedom,
        target,
        &dirs,
        &[0.1, 0.03, 0.01, 0.3],
        -current,
        |y, best, after| {
            let m = qualities_at(mesh, adj, v, y, after);
            (-m < best - 1e-6
                && (current > 0.0 || keeps_valid(adj, v, q, after))
                && keeps_shape(mesh, adj, v, x, y, stretch))
            .then_some(-m)
        },
    )
}

/// The pattern searches' trial directions (with a descent direction where there is one).
const AXES: [DVec3; 6] = [
    DVec3::X,
    DVec3::NEG_X,
    DVec3::Y,
    DVec3::NEG_Y,
    DVec3::Z,
    DVec3::NEG_Z,
];

/// A pattern search for vertex `v`: at each of the `steps` (in its mean edge lengths) in
/// turn, every direction of `dirs` brought into the plane the vertex moves in is tried, the
/// trial point placed as its freedom says; `score(y, best, after)` scores a trial against the
/// best score so far (lower is better), leaving the qualities of the hexes around `v` at `y`
/// in `after`, or refuses it. The best trial at the first step where one is taken wins over
/// `start`, the current position's score.
#[allow(clippy::too_many_arguments)]
fn pattern_search(
    mesh: &HexMesh,
    adj: &Adjacency,
    v: usize,
    freedom: Freedom,
    target: Option<&dyn Target>,
    dirs: &[DVec3],
    steps: &[f64],
    start: f64,
    mut score: impl FnMut(DVec3, f64, &mut Vec<f64>) -> Option<f64>,
) -> Option<Move> {
    let x = mesh.positions[v];
    let len = mean_edge(mesh, adj, v);
    let normal = freedom.normal(target, x, LAST_STEP * len);
    let mut best = (start, x);
    let (mut best_qualities, mut after) = (Vec::new(), Vec::with_capacity(adj.of(v).len()));
    for &h in steps {
        for &d in dirs {
            let d = tangent(d, normal);
            if d.length_squared() < 1e-12 {
                continue;
            }
            let y = freedom.place(target, x + d.normalize() * (h * len), h * len);
            if let Some(s) = score(y, best.0, &mut after) {
                best = (s, y);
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

mod energy;
mod fidelity;
mod fit;
mod options;
#[cfg(test)]
mod scalar;
#[cfg(test)]
mod tests;

pub use energy::children_scaled_jacobians;
use energy::{Energy, child_nodes, subdivision_grid, vertex_energy, vertex_value};
pub use options::{CornerMeasure, OptimizeOptions, OptimizeStats};

pub use fit::{FitStats, fit_boundary};
use fit::{GAP_QUALITY_SWEEPS, GAP_ROUNDS, close_gaps};
