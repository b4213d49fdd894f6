//! The fit: the mesh's wall brought onto the target before the optimizer runs, with the
//! interior carried along ([`OptimizeOptions::carry_interior`]) and each wall vertex then
//! projected as far as its hexes allow; and, inside the optimizer, the same projection again
//! for the wall vertices left far off the target ([`OptimizeOptions::close_gaps`]).

use super::{
    Adjacency, Freedom, Judge, Move, OptimizeOptions, apply, colour, freedoms, keeps_shape,
    keeps_valid, live_min, local_min_sj, mean_edge, over_classes, qualities_at,
};
use crate::fit::Target;
use crate::hexmesh::{HEX_EDGES, HexMesh};
use crate::kdtree::KdTree;
use glam::DVec3;
use rayon::prelude::*;

/// What [`fit_boundary`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FitStats {
    /// Wall vertices.
    pub wall_vertices: usize,
    /// Vertices (wall and interior) the carried move displaced, in full or in part.
    pub carried: usize,
    /// Moved all the way onto the target.
    pub projected: usize,
    /// Moved part of the way (a full move would have lowered the quality too much).
    pub partial: usize,
    /// Largest distance from a wall vertex to the target afterwards.
    pub max_distance: f64,
}

/// A hex may fall to this scaled Jacobian when the fit moves its vertices (or stay at what it
/// had, when that was less): low enough that thin padding hexes can follow a curved wall,
/// high enough that nothing inverts (optimization.md, pitfall 2).
const FIT_FLOOR: f64 = 0.2;

/// Moves wall vertices onto the target. First, with [`OptimizeOptions::carry_interior`]
/// (`None` counts as off here: the pipeline decides it), the whole mesh follows the wall
/// (`carry_wall_moves`). Then each wall vertex moves by the largest of 1, ½, ¼, … ¹⁄₁₆ of the
/// way left that keeps the hexes around it at a scaled Jacobian ≥ min(their old minimum, 0.2)
/// — so the projection never inverts a hex (padding layers are thin; optimization.md
/// pitfall 2).
pub fn fit_boundary(mesh: &mut HexMesh, target: &dyn Target, opts: &OptimizeOptions) -> FitStats {
    let adj = Adjacency::new(mesh, Judge::of(opts));
    let freedom = freedoms(mesh, Some(target), opts);
    let movable: Vec<bool> = freedom.iter().map(|f| *f == Freedom::Slide).collect();
    let mut stats = FitStats {
        wall_vertices: movable.iter().filter(|m| **m).count(),
        ..FitStats::default()
    };
    if opts.carry_interior == Some(true) {
        stats.carried = carry_wall_moves(mesh, &adj, target, &freedom, opts);
    }
    let classes = colour(mesh, &adj, &movable);
    for class in &classes {
        let updates: Vec<(u32, DVec3, bool)> = class
            .par_iter()
            .filter_map(|&v| {
                let x = mesh.positions[v as usize];
                let old = local_min_sj(mesh, &adj, v as usize, x);
                let to = target.closest_point(x);
                let mut after = Vec::new();
                approach(mesh, &adj, v as usize, to, &mut after, |least, _| {
                    least >= old.min(FIT_FLOOR)
                })
                .map(|(y, full)| (v, y, full))
            })
            .collect();
        for (v, y, full) in updates {
            mesh.positions[v as usize] = y;
            if full {
                stats.projected += 1;
            } else {
                stats.partial += 1;
            }
        }
    }
    stats.max_distance = (0..mesh.positions.len())
        .filter(|&v| movable[v])
        .map(|v| target.signed_distance(mesh.positions[v]).abs())
        .fold(0.0, f64::max);
    stats
}

/// The largest of 1, ½, ¼, … ¹⁄₁₆ of the way from vertex `v` to `to` that `accept` takes,
/// given the smallest and all of the qualities of the hexes around `v` there (left in
/// `after`), and whether it is the whole way.
fn approach(
    mesh: &HexMesh,
    adj: &Adjacency,
    v: usize,
    to: DVec3,
    after: &mut Vec<f64>,
    accept: impl Fn(f64, &[f64]) -> bool,
) -> Option<(DVec3, bool)> {
    let x = mesh.positions[v];
    let mut t = 1.0;
    while t >= 1.0 / 16.0 {
        let y = x + (to - x) * t;
        let least = qualities_at(mesh, adj, v, y, after);
        if accept(least, after) {
            return Some((y, t == 1.0));
        }
        t *= 0.5;
    }
    None
}

/// Wall vertices nearer to the target than this, in mean edges around them, are left to the
/// optimizer's sliding trials: moving every one of them costs quality for no distance
/// (15 surface runs, the shared models and two rigid motions of each, before the stretch
/// guard here: moving all of them, the summed minima fell 7.13 → 6.74; with this tolerance
/// they rose to 7.40, at summed Hausdorff distances of 38.6 and 36.7 % of the diagonals,
/// against 45.1 % without any gap closing).
const GAP_TOLERANCE: f64 = 0.3;

/// A hex may fall to this scaled Jacobian when [`close_gaps`] moves a vertex (or stay at
/// what it had): above the fit's 0.2, as the optimizer's later phases have less left to
/// repair.
pub(super) const GAP_FLOOR: f64 = 0.3;

/// Rounds of [`close_gaps`] in the optimizer, each followed by [`GAP_QUALITY_SWEEPS`] sweeps
/// of the quality phase, in which the interior makes room for the moved wall.
pub(super) const GAP_ROUNDS: usize = 3;
/// See [`GAP_ROUNDS`].
pub(super) const GAP_QUALITY_SWEEPS: usize = 3;

/// Moves each sliding vertex farther than [`GAP_TOLERANCE`] from the target towards its
/// closest point, by the largest of 1, ½, … ¹⁄₁₆ of the way that keeps the hexes around it at
/// a scaled Jacobian ≥ min(their old minimum, [`GAP_FLOOR`]), no valid hex inverted and none
/// stretched past `max_stretch` ([`OptimizeOptions::max_stretch`]); the live qualities `q`
/// follow. Returns the vertices moved.
pub(super) fn close_gaps(
    mesh: &mut HexMesh,
    adj: &Adjacency,
    q: &mut [f64],
    classes: &[Vec<u32>],
    freedom: &[Freedom],
    target: &dyn Target,
    max_stretch: f64,
) -> Vec<u32> {
    let mut moved = Vec::new();
    over_classes(
        mesh,
        q,
        classes,
        &mut (),
        |mesh, live, (), v| {
            if freedom[v] != Freedom::Slide {
                return None;
            }
            let x = mesh.positions[v];
            let to = target.closest_point(x);
            if (to - x).length() < GAP_TOLERANCE * mean_edge(mesh, adj, v) {
                return None;
            }
            let old = live_min(adj, v, live);
            let mut after = Vec::new();
            let (y, _) = approach(mesh, adj, v, to, &mut after, |least, after| {
                least >= old.min(GAP_FLOOR) && (old > 0.0 || keeps_valid(adj, v, live, after))
            })
            .filter(|&(y, _)| keeps_shape(mesh, adj, v, x, y, max_stretch))?;
            Some(Move {
                to: y,
                qualities: after,
            })
        },
        |mesh, q, (), v, step| {
            apply(mesh, adj, q, v, step);
            moved.push(v);
        },
    );
    moved
}

/// Jacobi sweeps of the carried field: enough to reach the centre of a padded, subdivided
/// section (a handful of edges from the wall) many times over.
const CARRY_SWEEPS: usize = 60;

/// Moves every vertex with the wall: each sliding vertex by its move onto the target, each
/// free vertex by the discrete harmonic extension of those moves (the average of its
/// neighbours' along the hexes' edges, by Jacobi sweeps), held vertices not at all. Where the
/// wall must move by more than its padding layer is thick — a section off-centre in the
/// surface, a saddle the tube bridges — moving the wall alone flattens or inverts the
/// padding hexes, and the vertex-by-vertex fit refuses; moved together, the layers keep
/// their shape. A hex the move would bring below min(its scaled Jacobian, 0.2) halves the
/// move of its vertices, again until none is left below (after four halvings a vertex stays
/// put, which gives the hex back its old shape once all its vertices do). Returns how many
/// vertices moved.
fn carry_wall_moves(
    mesh: &mut HexMesh,
    adj: &Adjacency,
    target: &dyn Target,
    freedom: &[Freedom],
    opts: &OptimizeOptions,
) -> usize {
    let n = mesh.positions.len();
    let mut moves = wall_moves(mesh, target, freedom, opts);
    if moves.iter().all(|d| *d == DVec3::ZERO) {
        return 0;
    }
    extend_harmonically(&mut moves, &EdgeNeighbours::new(mesh), freedom);
    let before = adj.qualities(mesh);
    let start = mesh.positions.clone();
    let mut scale = vec![1.0f64; n];
    // An inverted hex bounds nothing (any move keeps it above its own value): its vertices
    // are left to the untangler. Carried across a coarse mesh's inverted hexes, the wall of
    // a rotated fertility (extracted at another scale, in an experiment) went 46 % of the
    // diagonal off the surface.
    for (hex, &q) in mesh.hexes.iter().zip(&before) {
        // NaN (a degenerate hex) counts as inverted.
        let valid = q > 0.0;
        if !valid {
            for &v in hex {
                scale[v as usize] = 0.0;
            }
        }
    }
    for v in 0..n {
        mesh.positions[v] = start[v] + moves[v] * scale[v];
    }
    let mut after = adj.qualities(mesh);
    // Each round re-judges only the hexes around the vertices whose move it cut.
    let mut dirty = vec![false; mesh.hexes.len()];
    loop {
        let mut shrink = vec![false; n];
        for (h, hex) in mesh.hexes.iter().enumerate() {
            // NaN (a degenerate hex) counts as below.
            let kept = after[h] >= before[h].min(FIT_FLOOR);
            if !kept {
                for &v in hex {
                    shrink[v as usize] |= scale[v as usize] > 0.0;
                }
            }
        }
        let cut: Vec<usize> = (0..n).filter(|&v| shrink[v]).collect();
        if cut.is_empty() {
            break;
        }
        let mut changed = Vec::new();
        for &v in &cut {
            let s = &mut scale[v];
            *s = if *s > 1.0 / 16.0 { *s * 0.5 } else { 0.0 };
            mesh.positions[v] = start[v] + moves[v] * *s;
            for &(h, _) in adj.of(v) {
                if !std::mem::replace(&mut dirty[h as usize], true) {
                    changed.push(h);
                }
            }
        }
        let judged: Vec<f64> = changed
            .par_iter()
            .map(|&h| {
                let hex = &mesh.hexes[h as usize];
                adj.judge.quality(&hex.map(|v| mesh.positions[v as usize]))
            })
            .collect();
        for (&h, q) in changed.iter().zip(judged) {
            after[h as usize] = q;
            dirty[h as usize] = false;
        }
    }
    (0..n)
        .filter(|&v| scale[v] > 0.0 && moves[v] != DVec3::ZERO)
        .count()
}

/// Replaces the moves of the free vertices by the discrete harmonic extension of the others'
/// (each the average of its neighbours' along the hexes' edges), by Jacobi sweeps.
fn extend_harmonically(moves: &mut Vec<DVec3>, neighbours: &EdgeNeighbours, freedom: &[Freedom]) {
    let mut next = moves.clone();
    for _ in 0..CARRY_SWEEPS {
        next.par_iter_mut().enumerate().for_each(|(v, out)| {
            let around = neighbours.of(v);
            *out = if freedom[v] != Freedom::Free || around.is_empty() {
                moves[v]
            } else {
                around.iter().map(|&u| moves[u as usize]).sum::<DVec3>() / around.len() as f64
            };
        });
        std::mem::swap(moves, &mut next);
    }
}

/// How each vertex should move (zero for all but the sliding ones): onto the closest point of
/// the target — or, with [`OptimizeOptions::cover_target`] and a target that offers coverage
/// samples, onto the closest point to the area-weighted centroid of the samples nearer to
/// this wall vertex than to any other (its cell). Where the wall covers the surface, a cell
/// is the patch around the vertex's closest point and its centroid is near it. A bulge the
/// tube does not reach (santa's belly, two radii from the skeleton) has no wall vertex near
/// it: the closest-point map sends every wall vertex around it to the bulge's rim, while the
/// bulge's samples fall into the cells of the vertices below it and pull them out onto it.
fn wall_moves(
    mesh: &HexMesh,
    target: &dyn Target,
    freedom: &[Freedom],
    opts: &OptimizeOptions,
) -> Vec<DVec3> {
    let n = mesh.positions.len();
    let wall: Vec<u32> = (0..n as u32)
        .filter(|&v| freedom[v as usize] == Freedom::Slide)
        .collect();
    let samples = target.coverage_samples();
    let mut centroids: Vec<(DVec3, f64)> = Vec::new();
    if opts.cover_target && !samples.is_empty() && !wall.is_empty() {
        let points: Vec<DVec3> = wall.iter().map(|&v| mesh.positions[v as usize]).collect();
        let tree = KdTree::new(&points);
        let cells: Vec<Option<u32>> = samples
            .par_iter()
            .map(|&(s, _)| tree.nearest(s, u32::MAX).map(|(i, _)| i))
            .collect();
        centroids = vec![(DVec3::ZERO, 0.0); wall.len()];
        for (&(s, area), cell) in samples.iter().zip(&cells) {
            if let Some(i) = cell {
                let c = &mut centroids[*i as usize];
                c.0 += s * area;
                c.1 += area;
            }
        }
    }
    let wall_moves: Vec<DVec3> = wall
        .par_iter()
        .enumerate()
        .map(|(i, &v)| {
            let x = mesh.positions[v as usize];
            let from = match centroids.get(i) {
                Some(&(sum, area)) if area > 0.0 => sum / area,
                _ => x,
            };
            let d = target.closest_point(from) - x;
            if d.is_finite() { d } else { DVec3::ZERO }
        })
        .collect();
    let mut moves = vec![DVec3::ZERO; n];
    for (&v, d) in wall.iter().zip(wall_moves) {
        moves[v as usize] = d;
    }
    moves
}

/// The vertices joined to each vertex by an edge of a hex, in increasing order (flat, one
/// range per vertex).
struct EdgeNeighbours {
    offsets: Vec<usize>,
    entries: Vec<u32>,
}

impl EdgeNeighbours {
    fn new(mesh: &HexMesh) -> EdgeNeighbours {
        let mut lists = vec![Vec::new(); mesh.positions.len()];
        for hex in &mesh.hexes {
            for [a, b] in HEX_EDGES {
                let (a, b) = (hex[a], hex[b]);
                lists[a as usize].push(b);
                lists[b as usize].push(a);
            }
        }
        let mut offsets = Vec::with_capacity(lists.len() + 1);
        let mut entries = Vec::new();
        offsets.push(0);
        for mut list in lists {
            list.sort_unstable();
            list.dedup();
            entries.extend(list);
            offsets.push(entries.len());
        }
        EdgeNeighbours { offsets, entries }
    }

    fn of(&self, v: usize) -> &[u32] {
        &self.entries[self.offsets[v]..self.offsets[v + 1]]
    }
}
