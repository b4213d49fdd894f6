//! Cleaning of the raw curve, in this order: merging of tiny edges, pruning of short spurious
//! branches, merging of junctions closer than their radius, light smoothing, recentring on
//! the medial axis, radii from the original surface, pruning of the stubs left in crotches,
//! extension of the extremities to the surface ([`extend`]), and branches grown into the
//! limbs the contraction flattened away ([`protrude`]), extended in turn.
//!
//! Input: the [`Graph`] left by the collapse. Output: a [`Skeleton`] meeting its invariants.

mod extend;
mod protrude;

use super::curve::Graph;
use super::query::SurfaceQuery;
use super::{CleanCounts, ExtractOptions};
use crate::skeleton::Skeleton;
use glam::DVec3;
use rayon::prelude::*;

struct Work {
    pos: Vec<DVec3>,
    radius: Vec<f64>,
    adj: Vec<Vec<u32>>,
    alive: Vec<bool>,
}

impl Work {
    fn deg(&self, v: u32) -> usize {
        self.adj[v as usize].len()
    }
    fn unlink(&mut self, a: u32, b: u32) {
        self.adj[a as usize].retain(|&w| w != b);
        self.adj[b as usize].retain(|&w| w != a);
    }
    fn link(&mut self, a: u32, b: u32) {
        if a != b && !self.adj[a as usize].contains(&b) {
            self.adj[a as usize].push(b);
            self.adj[b as usize].push(a);
        }
    }
    fn remove(&mut self, v: u32) {
        for w in std::mem::take(&mut self.adj[v as usize]) {
            self.adj[w as usize].retain(|&x| x != v);
        }
        self.alive[v as usize] = false;
    }
    /// Merges `k` into `j`, which moves to `at`.
    fn merge(&mut self, k: u32, j: u32, at: DVec3) {
        for w in std::mem::take(&mut self.adj[k as usize]) {
            self.adj[w as usize].retain(|&x| x != k);
            self.link(j, w);
        }
        self.alive[k as usize] = false;
        self.pos[j as usize] = at;
        self.radius[j as usize] = self.radius[j as usize].max(self.radius[k as usize]);
    }
    /// Walks from `start` through `first` along degree-2 vertices; returns the path (start
    /// included) and its length. Stops at a vertex of another degree or back at `start`.
    fn walk(&self, start: u32, first: u32) -> (Vec<u32>, f64) {
        let mut path = vec![start];
        let (mut prev, mut cur) = (start, first);
        let mut len = 0.0;
        loop {
            len += self.pos[prev as usize].distance(self.pos[cur as usize]);
            path.push(cur);
            if cur == start || self.deg(cur) != 2 || path.len() > self.pos.len() {
                return (path, len);
            }
            let next = self.adj[cur as usize]
                .iter()
                .copied()
                .find(|&w| w != prev)
                .unwrap_or(prev);
            (prev, cur) = (cur, next);
        }
    }
    /// Adds a node at `at` with radius `radius`, linked to `to`; returns it.
    fn add(&mut self, to: u32, at: DVec3, radius: f64) -> u32 {
        let v = self.pos.len() as u32;
        self.pos.push(at);
        self.radius.push(radius);
        self.adj.push(Vec::new());
        self.alive.push(true);
        self.link(to, v);
        v
    }
    fn alive_vertices(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.pos.len() as u32).filter(|&v| self.alive[v as usize])
    }
}

pub(crate) fn clean(
    graph: Graph,
    query: &SurfaceQuery,
    medial: &[DVec3],
    diag: f64,
    opts: &ExtractOptions,
    counts: &mut CleanCounts,
) -> Skeleton {
    let n = graph.pos.len();
    let mut adj = vec![Vec::new(); n];
    for &[a, b] in &graph.edges {
        adj[a as usize].push(b);
        adj[b as usize].push(a);
    }
    let r_min = 1e-4 * diag;
    let radius = graph
        .pos
        .iter()
        .map(|&p| query.distance(p).max(r_min))
        .collect();
    let mut g = Work {
        pos: graph.pos,
        radius,
        adj,
        alive: vec![true; n],
    };
    merge_tiny_edges(&mut g, opts.merge_ratio * 0.1, counts);
    counts.pruned_branches += prune(&mut g, opts.prune_ratio);
    counts.merged_junctions += merge_junctions(&mut g, opts.merge_ratio);
    counts.pruned_branches += prune(&mut g, opts.prune_ratio);
    smooth(&mut g, opts.smoothing_iterations);
    if opts.recenter {
        recenter(&mut g, query);
    }
    for v in 0..n {
        if g.alive[v] {
            g.radius[v] = query.distance(g.pos[v]).max(r_min);
        }
    }
    counts.pruned_branches += prune_crotch_stubs(&mut g, query);
    // A node that ended up on (or just outside) the surface measures a radius near zero, and
    // the resampling, which spaces joints by the radius, would then cut its branch into
    // hundreds of tiny sections: no radius falls below half of a neighbour's.
    for _ in 0..3 {
        for v in 0..g.pos.len() {
            if !g.alive[v] {
                continue;
            }
            let neighbour_max = g.adj[v]
                .iter()
                .map(|&w| g.radius[w as usize])
                .fold(0.0, f64::max);
            g.radius[v] = g.radius[v].max(0.5 * neighbour_max);
        }
    }
    if opts.extend_extremities {
        counts.extended_extremities += extend::extend(&mut g, query, 0);
    }
    if opts.prune_rims {
        counts.pruned_rims += prune_rims(&mut g, query);
    }
    let first_grown = g.pos.len() as u32;
    let grown = if opts.grow_protrusions {
        protrude::grow(&mut g, query, medial, diag)
    } else {
        0
    };
    counts.grown_branches += grown;
    if opts.extend_extremities && grown > 0 {
        counts.extended_extremities += extend::extend(&mut g, query, first_grown);
    }
    merge_tiny_edges(&mut g, 1e-3, counts);
    let mut map = vec![u32::MAX; g.pos.len()];
    let mut sk = Skeleton::default();
    for v in g.alive_vertices().collect::<Vec<_>>() {
        if g.deg(v) > 0 {
            map[v as usize] = sk.positions.len() as u32;
            sk.positions.push(g.pos[v as usize]);
            sk.radii.push(g.radius[v as usize]);
        }
    }
    for v in 0..g.pos.len() {
        for &w in &g.adj[v] {
            if (v as u32) < w && map[v] != u32::MAX {
                sk.edges.push([map[v], map[w as usize]]);
            }
        }
    }
    sk
}

/// Contracts edges shorter than `ratio` × the smaller end radius.
fn merge_tiny_edges(g: &mut Work, ratio: f64, counts: &mut CleanCounts) {
    for v in 0..g.pos.len() as u32 {
        loop {
            if !g.alive[v as usize] {
                break;
            }
            let close = g.adj[v as usize].iter().copied().find(|&w| {
                let limit = ratio * g.radius[v as usize].min(g.radius[w as usize]);
                g.pos[v as usize].distance(g.pos[w as usize]) <= limit
            });
            let Some(w) = close else { break };
            let at = g.pos[v as usize].lerp(g.pos[w as usize], 0.5);
            g.unlink(v, w);
            g.merge(w, v, at);
            counts.merged_nodes += 1;
        }
    }
}

/// Removes terminal branches shorter than `ratio` × the radius at their junction.
fn prune(g: &mut Work, ratio: f64) -> usize {
    prune_terminal(g, |g, _, j, len| len < ratio * g.radius[j as usize])
}

/// Removes the terminal branches that `spurious(g, leaf, junction, length)` picks, at most
/// one per junction and round (the shortest), so a junction never loses all its real limbs.
/// Returns how many.
fn prune_terminal(g: &mut Work, spurious: impl Fn(&Work, u32, u32, f64) -> bool) -> usize {
    let mut removed = 0;
    loop {
        let mut best: Vec<Option<(f64, Vec<u32>)>> = vec![None; g.pos.len()];
        for l in g.alive_vertices().collect::<Vec<_>>() {
            if g.deg(l) != 1 {
                continue;
            }
            let (path, len) = g.walk(l, g.adj[l as usize][0]);
            let j = *path.last().unwrap_or(&l);
            if g.deg(j) < 3 || !spurious(g, l, j, len) {
                continue;
            }
            let slot = &mut best[j as usize];
            if slot.as_ref().is_none_or(|(b, _)| len < *b) {
                *slot = Some((len, path));
            }
        }
        let mut any = false;
        for (_, path) in best.into_iter().flatten() {
            for &v in &path[..path.len() - 1] {
                g.remove(v);
            }
            removed += 1;
            any = true;
        }
        if !any {
            return removed;
        }
    }
}

/// Removes the terminal branches that end on the surface within [`STUB_REACH`] radii of their
/// junction (straight distance: recentring zigzags a stub's joints), at most one per
/// junction. The contraction leaves such a stub in the crotch
/// between two limbs (vessel, rotated: a one-edge branch from a junction of radius 0.023
/// ending on the surface 0.028 away); its cap is crushed against the surface (scaled
/// Jacobian 0.22). A real limb's extremity lies inside, a fraction of its radius deep.
fn prune_crotch_stubs(g: &mut Work, query: &SurfaceQuery) -> usize {
    let mut taken = vec![false; g.pos.len()];
    let mut removed = 0;
    for l in g.alive_vertices().collect::<Vec<_>>() {
        if g.deg(l) != 1 {
            continue;
        }
        let path = g.walk(l, g.adj[l as usize][0]).0;
        let j = *path.last().unwrap_or(&l);
        let r_j = g.radius[j as usize];
        let reach = g.pos[l as usize].distance(g.pos[j as usize]);
        let depth = -query.closest(g.pos[l as usize]).1;
        if g.deg(j) < 3
            || taken[j as usize]
            || reach >= STUB_REACH * r_j
            || depth >= STUB_DEPTH * r_j
        {
            continue;
        }
        for &v in &path[..path.len() - 1] {
            g.remove(v);
        }
        taken[j as usize] = true;
        removed += 1;
    }
    removed
}

/// Removes the terminal branches whose section three quarters of the way from the junction
/// to the tip is wider than that distance ([`protrude::width_across`] against
/// [`protrude::WIDTH_PER_LENGTH`]; a section a ray leaves unmeasured is kept): the spurs the
/// contraction of a flat part leaves towards its rim, where the section still spreads along
/// the rim, while a limb narrows towards its tip. Only branches whose three-quarter point
/// lies outside their junction's ball are judged: nearer, the section is the junction's body
/// (horse's head, under two rigid motions, has stubs 1.26 radii out whose sections there are
/// 1.5 times wider than they are long; pruned, those runs fell 0.627 → 0.430 and 0.557 →
/// 0.248). Measured once the extremities reach the surface: before, a stub into a thin side
/// vessel is as short as its junction's radius. On the five shared surfaces unmoved and
/// under two rigid motions, the 19 branches pruned are all spurs of fertility's slab (1.0–3.7
/// times wider than long); the other models' branches judged are at most 0.36.
fn prune_rims(g: &mut Work, query: &SurfaceQuery) -> usize {
    prune_terminal(g, |g, l, j, _| {
        let (root, tip) = (g.pos[j as usize], g.pos[l as usize]);
        let reach = root.distance(tip);
        let width = protrude::width_across(query, root, tip, 0.25 * reach);
        // Three quarters of the way out lies outside the junction's own ball: the section
        // measured there is the branch's, not the junction's body.
        0.75 * reach >= g.radius[j as usize]
            && width.is_finite()
            && width >= protrude::WIDTH_PER_LENGTH * reach
    })
}

/// A stub's extremity lies nearer to its junction than this × the junction's radius.
const STUB_REACH: f64 = 2.0;

/// A stub's extremity lies less deep than this × its junction's radius.
const STUB_DEPTH: f64 = 0.1;

/// Merges junctions joined by a branch shorter than `ratio` × the larger radius, and drops
/// loops shorter than that (spurious small cycles). Returns the number of merges.
fn merge_junctions(g: &mut Work, ratio: f64) -> usize {
    let mut merged = 0;
    'outer: loop {
        for j in g.alive_vertices().collect::<Vec<_>>() {
            if g.deg(j) < 3 {
                continue;
            }
            for first in g.adj[j as usize].clone() {
                let (path, len) = g.walk(j, first);
                let k = *path.last().unwrap_or(&j);
                if g.deg(k) < 3 && k != j {
                    continue;
                }
                let limit = ratio * g.radius[j as usize].max(g.radius[k as usize]);
                if len >= limit {
                    continue;
                }
                for &v in &path[1..path.len() - 1] {
                    g.remove(v);
                }
                if k != j {
                    g.unlink(j, k);
                    let at = g.pos[j as usize].lerp(g.pos[k as usize], 0.5);
                    g.merge(k, j, at);
                }
                merged += 1;
                continue 'outer;
            }
        }
        return merged;
    }
}

/// Laplacian smoothing of degree-2 vertices, half a step per iteration.
fn smooth(g: &mut Work, iterations: u32) {
    for _ in 0..iterations {
        let next: Vec<DVec3> = (0..g.pos.len())
            .map(|v| {
                if !g.alive[v] || g.adj[v].len() != 2 {
                    return g.pos[v];
                }
                let mid = (g.pos[g.adj[v][0] as usize] + g.pos[g.adj[v][1] as usize]) * 0.5;
                g.pos[v].lerp(mid, 0.5)
            })
            .collect();
        g.pos = next;
    }
}

/// Moves every joint (degree-2 node) up the distance field within its normal plane, to the
/// ridge of the distance to the surface — the medial axis of its section —, and every
/// junction up the distance field freely, within 0.3 of its shortest edge. The contraction
/// and the smoothing cut the corners of bent limbs (the cactus's elbows): such a node sits
/// near the inner side of the bend, and its radius, the distance to the surface, is then a
/// fraction of the limb's. Steps go away from the closest surface point (towards it when
/// the node is outside), each kept only if the node ends deeper inside.
fn recenter(g: &mut Work, query: &SurfaceQuery) {
    let moved: Vec<DVec3> = (0..g.pos.len())
        .into_par_iter()
        .map(|v| {
            let p0 = g.pos[v];
            let adj = &g.adj[v];
            if !g.alive[v] || adj.len() < 2 {
                return p0;
            }
            // A joint moves across its curve (in the plane normal to the tangent), freely
            // along it; a junction moves anywhere, towards its largest ball, but within a
            // fraction of its shortest edge, so that it crosses none of its branches and two
            // junctions sharing an edge cannot meet.
            let (tangent, leash) = match adj[..] {
                [a, b] => (
                    (g.pos[b as usize] - g.pos[a as usize]).normalize_or_zero(),
                    f64::INFINITY,
                ),
                _ => (
                    DVec3::ZERO,
                    LEASH
                        * adj
                            .iter()
                            .map(|&w| g.pos[w as usize].distance(p0))
                            .fold(f64::INFINITY, f64::min),
                ),
            };
            climb(query, p0, tangent, leash, g.radius[v])
        })
        .collect();
    g.pos = moved;
}

/// Depth below the surface (negative outside) and the direction it grows in: away from the
/// closest surface point inside, towards it outside.
fn depth(query: &SurfaceQuery, p: DVec3) -> (f64, DVec3) {
    let (c, signed) = query.closest(p);
    let away = (p - c).normalize_or_zero();
    (-signed, if signed <= 0.0 { away } else { -away })
}

/// Climbs the distance to the surface from `p0`, across `tangent` (zero: in every
/// direction), within `leash` of `p0`; `radius` sets the first step.
fn climb(query: &SurfaceQuery, p0: DVec3, tangent: DVec3, leash: f64, radius: f64) -> DVec3 {
    let (start, mut up) = depth(query, p0);
    let (mut best, mut p) = (start, p0);
    // Steps grow while they succeed (the centre of a bent limb can be many times the node's
    // own depth away) and halve when they fail.
    let mut step = 0.5 * radius;
    for _ in 0..RECENTER_STEPS {
        let dir = (up - tangent * tangent.dot(up)).normalize_or_zero();
        if dir == DVec3::ZERO || step < 1e-3 * best.abs().max(radius) {
            break;
        }
        let q = p + dir * step;
        let (d, u) = depth(query, q);
        // The node stays near the ball it moves to, which keeps it in its own limb: no
        // farther than twice the new depth plus its old distance to the surface (a node
        // outside first crosses that).
        let reach = (2.0 * d.max(0.0) + start.abs()).min(leash);
        if d > best && q.distance(p0) <= reach {
            (best, up, p) = (d, u, q);
            step *= 1.5;
        } else {
            step *= 0.5;
        }
    }
    p
}

/// How far a junction may move in [`recenter`], × its shortest edge.
const LEASH: f64 = 0.3;

/// Trial steps of [`recenter`] per node.
const RECENTER_STEPS: usize = 32;
