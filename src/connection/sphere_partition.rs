//! The generic connection surface: a quad partition of the sphere for any number of branches.
//!
//! Following Viville et al. (section 3.2): the convex hull of the entry points (their spherical
//! Delaunay triangulation) is remeshed until every entry point has degree 4 — first deleting
//! edges between two vertices of degree > 4, then between a vertex of degree > 4 and one of
//! degree 4, each time the edge whose deletion creates the smallest angle; then the remaining
//! odd-degree defects are paired along alternating paths (add an edge, delete the next one,
//! …), which is the paper's path rule for degree-3 pairs generalized to any defect. Edges may be
//! doubled: a doubled edge bounds a two-sided face. The dual of that 4-regular graph is the
//! quad partition; its vertices sit at the spherical barycentres of the primal faces.
//!
//! Input: n ≥ 3 unit directions. Output: a [`ConnectionSurface`] or `None` when no valid
//! partition was found (the caller then falls back to an orange slice).

use super::surface::{ConnectionSurface, tangent_basis};
use crate::random::XorShift64;
use glam::DVec3;
use rustc_hash::FxHashMap as HashMap;
use std::collections::VecDeque;

/// Builds the generic sphere partition for the unit directions `dirs` (n ≥ 3).
pub fn sphere_partition(dirs: &[DVec3]) -> Option<ConnectionSurface> {
    if dirs.len() < 3 {
        return None;
    }
    // The remeshing is a greedy heuristic: when its first result leaves an entry point
    // outside its quad, other deletion orders and hull perturbations often do not. Keep the
    // best: fewest entry points outside, then the largest smallest margin.
    // The best so far, with its count of entry points outside and its smallest margin
    // (computed once, not at every comparison).
    let mut best: Option<(ConnectionSurface, usize, f64)> = None;
    for seed in 0..8u64 {
        let Some(faces) = convex_hull(dirs, seed) else {
            continue;
        };
        for order in [
            DeletionOrder::LargerAngle,
            DeletionOrder::SumOfAngles,
            DeletionOrder::SmallerAngle,
        ] {
            let Some(mut graph) = Graph::from_triangles(dirs, &faces) else {
                continue;
            };
            graph.order = order;
            graph.variant = seed as usize;
            if !graph.make_four_regular() {
                continue;
            }
            if let Some(mut surface) = graph.dual(dirs, &faces) {
                // Relaxing is the costly part; a partition whose entry points are already
                // well inside every edge (sin of the angle ≥ 0.3) does not need it.
                let mut margin = surface.min_margin();
                if !surface.outside.is_empty() || margin < 0.3 {
                    surface.relax(200);
                    margin = surface.min_margin();
                }
                // Fewest entry points outside, then the largest smallest margin.
                let outside = surface.outside.len();
                let better = best
                    .as_ref()
                    .is_none_or(|&(_, bo, bm)| outside < bo || (outside == bo && margin > bm));
                if better {
                    best = Some((surface, outside, margin));
                }
                if let Some((_, 0, bm)) = best
                    && bm > 0.0
                {
                    return best.map(|(b, ..)| b);
                }
            }
        }
    }
    best.map(|(b, ..)| b)
}

/// The buffers of [`Graph::connected`], reused across its many calls.
#[derive(Default)]
struct Search {
    seen: Vec<bool>,
    stack: Vec<usize>,
}

/// How the deletion stages rank an edge by the sectors its deletion creates at its two ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DeletionOrder {
    /// By the larger of the two created angles (the paper's criterion, read strictly).
    LargerAngle,
    /// By their sum.
    SumOfAngles,
    /// By the smaller one.
    SmallerAngle,
}

/// Convex hull of points on the unit sphere by brute force (n is small), after a tiny
/// deterministic perturbation so that cospherical-coplanar sets (cube corners, flat
/// configurations) get a consistent triangulation. Faces are counter-clockwise seen from
/// outside. Returns `None` when the result is not a closed triangulated sphere.
fn convex_hull(dirs: &[DVec3], seed: u64) -> Option<Vec<[u32; 3]>> {
    let n = dirs.len();
    let mut rng =
        XorShift64::new(0x9E37_79B9_7F4A_7C15u64 ^ seed.wrapping_mul(0xD1B5_4A32_D192_ED03));
    let mut rand = || rng.centered();
    let q: Vec<DVec3> = dirs
        .iter()
        .map(|d| (*d + 1e-6 * DVec3::new(rand(), rand(), rand())).normalize())
        .collect();
    let mut faces = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let normal = (q[j] - q[i]).cross(q[k] - q[i]);
                let (mut above, mut below) = (false, false);
                for (m, qm) in q.iter().enumerate() {
                    if m == i || m == j || m == k {
                        continue;
                    }
                    let s = normal.dot(*qm - q[i]);
                    if s > 0.0 {
                        above = true;
                    } else {
                        below = true;
                    }
                    if above && below {
                        break;
                    }
                }
                let (i, j, k) = (i as u32, j as u32, k as u32);
                if !above {
                    faces.push([i, j, k]);
                }
                if !below {
                    faces.push([i, k, j]);
                }
            }
        }
    }
    (faces.len() == 2 * n - 4).then_some(faces)
}

/// The primal graph on the entry points: hull edges with a multiplicity (0, 1 or 2) and, at
/// each vertex, its hull neighbours in counter-clockwise order.
struct Graph {
    /// Hull edges (a < b).
    edges: Vec<[u32; 2]>,
    /// Multiplicity of each hull edge in the current graph.
    mult: Vec<u8>,
    /// At each vertex: (neighbour, edge id, tangent-plane angle), counter-clockwise.
    rotation: Vec<Vec<(u32, u32, f64)>>,
    /// Ranking of the deletion stages.
    order: DeletionOrder,
    /// Which of the equally short alternating walks to try first (varied between attempts,
    /// since a walk can make two faces share two edges, which the dual cannot have).
    variant: usize,
}

impl Graph {
    fn from_triangles(dirs: &[DVec3], faces: &[[u32; 3]]) -> Option<Graph> {
        let n = dirs.len();
        // succ[i][j] = k: around i, k follows j counter-clockwise.
        let mut succ: Vec<HashMap<u32, u32>> = vec![HashMap::default(); n];
        for f in faces {
            for r in 0..3 {
                let (i, j, k) = (f[r], f[(r + 1) % 3], f[(r + 2) % 3]);
                if succ[i as usize].insert(j, k).is_some() {
                    return None;
                }
            }
        }
        let mut edge_id: HashMap<(u32, u32), u32> =
            HashMap::with_capacity_and_hasher(3 * faces.len() / 2, Default::default());
        let mut edges = Vec::new();
        let mut rotation = Vec::with_capacity(n);
        for i in 0..n {
            let s = &succ[i];
            let &start = s.keys().min()?;
            let (e1, e2) = tangent_basis(dirs[i]);
            let mut order = Vec::new();
            let mut j = start;
            loop {
                let key = (j.min(i as u32), j.max(i as u32));
                let id = *edge_id.entry(key).or_insert_with(|| {
                    edges.push([key.0, key.1]);
                    edges.len() as u32 - 1
                });
                let d = dirs[j as usize];
                order.push((j, id, d.dot(e2).atan2(d.dot(e1))));
                j = *s.get(&j)?;
                if j == start {
                    break;
                }
                if order.len() > n {
                    return None;
                }
            }
            if order.len() != s.len() {
                return None;
            }
            rotation.push(order);
        }
        let mult = vec![1; edges.len()];
        Some(Graph {
            edges,
            mult,
            rotation,
            order: DeletionOrder::LargerAngle,
            variant: 0,
        })
    }

    fn degree(&self, v: usize) -> i32 {
        self.rotation[v]
            .iter()
            .map(|&(_, e, _)| self.mult[e as usize] as i32)
            .sum()
    }

    /// The angle of the sector that deleting edge `e` creates at vertex `v`.
    fn created_angle(&self, v: usize, e: u32) -> f64 {
        let rot = &self.rotation[v];
        let Some(pos) = rot.iter().position(|&(_, id, _)| id == e) else {
            return f64::INFINITY;
        };
        let len = rot.len();
        let live = |k: usize| self.mult[rot[k % len].1 as usize] > 0 && rot[k % len].1 != e;
        let next = (1..len).map(|s| pos + s).find(|&k| live(k));
        let prev = (1..len).map(|s| pos + len - s).find(|&k| live(k));
        match (prev, next) {
            (Some(p), Some(q)) => {
                let a = rot[q % len].2 - rot[p % len].2;
                a.rem_euclid(std::f64::consts::TAU)
            }
            _ => f64::INFINITY,
        }
    }

    /// Whether the graph with multiplicities `mult` is connected and its support (edges with
    /// multiplicity > 0) has no bridge: across a bridge, even a doubled one, the same face
    /// lies on both sides, and the dual would join two quads by two edges between the same
    /// pair of vertices.
    fn acceptable(&self, mult: &[u8]) -> bool {
        let mut search = Search::default();
        if !self.connected(mult, &mut search) {
            return false;
        }
        let mut trial = mult.iter().map(|&m| m.min(1)).collect::<Vec<u8>>();
        for e in 0..trial.len() {
            if trial[e] == 1 {
                trial[e] = 0;
                let ok = self.connected(&trial, &mut search);
                trial[e] = 1;
                if !ok {
                    return false;
                }
            }
        }
        true
    }

    /// Whether every vertex is reached from vertex 0 over edges with multiplicity > 0 (a
    /// depth-first search in `search`'s reused buffers).
    fn connected(&self, mult: &[u8], search: &mut Search) -> bool {
        let n = self.rotation.len();
        let Search { seen, stack } = search;
        seen.clear();
        seen.resize(n, false);
        stack.clear();
        stack.push(0);
        seen[0] = true;
        let mut count = 1;
        while let Some(v) = stack.pop() {
            for &(w, e, _) in &self.rotation[v] {
                if mult[e as usize] > 0 && !seen[w as usize] {
                    seen[w as usize] = true;
                    count += 1;
                    stack.push(w as usize);
                }
            }
        }
        count == n
    }

    /// Deletes, one at a time, the edge with the smallest created angle among those whose
    /// ends satisfy `eligible(deg_a, deg_b)`.
    fn delete_stage(&mut self, eligible: impl Fn(i32, i32) -> bool) {
        loop {
            let mut best: Option<(f64, usize)> = None;
            for (e, &[a, b]) in self.edges.iter().enumerate() {
                if self.mult[e] != 1 {
                    continue;
                }
                let (da, db) = (self.degree(a as usize), self.degree(b as usize));
                if !eligible(da, db) {
                    continue;
                }
                let (ca, cb) = (
                    self.created_angle(a as usize, e as u32),
                    self.created_angle(b as usize, e as u32),
                );
                let cost = match self.order {
                    DeletionOrder::LargerAngle => ca.max(cb),
                    DeletionOrder::SumOfAngles => ca + cb,
                    DeletionOrder::SmallerAngle => ca.min(cb),
                };
                if best.is_none_or(|(c, _)| cost < c) {
                    let mut trial = self.mult.clone();
                    trial[e] = 0;
                    if self.acceptable(&trial) {
                        best = Some((cost, e));
                    }
                }
            }
            match best {
                Some((_, e)) => self.mult[e] = 0,
                None => return,
            }
        }
    }

    /// Remeshes until every vertex has degree 4. Returns false when that failed.
    fn make_four_regular(&mut self) -> bool {
        self.delete_stage(|a, b| a > 4 && b > 4);
        self.delete_stage(|a, b| (a > 4 && b == 4) || (a == 4 && b > 4));
        let n = self.rotation.len();
        for _ in 0..8 * n {
            let degrees: Vec<i32> = (0..n).map(|v| self.degree(v)).collect();
            if degrees.iter().all(|&d| d == 4) {
                return true;
            }
            // Deficits first (the paper's degree-3 vertices), then excesses.
            let mut starts: Vec<usize> = (0..n).filter(|&v| degrees[v] < 4).collect();
            starts.extend((0..n).filter(|&v| degrees[v] > 4));
            let shift = self.variant % starts.len().max(1);
            starts.rotate_left(shift);
            if !starts.iter().any(|&u| self.fix_along_path(u, &degrees)) {
                return false;
            }
        }
        false
    }

    /// Breadth-first search for an alternating walk from defect `u` to another defect that it
    /// cancels, over states (vertex, next operation). Applies the first valid one.
    fn fix_along_path(&mut self, u: usize, degrees: &[i32]) -> bool {
        const ADD: usize = 0;
        const DEL: usize = 1;
        let n = self.rotation.len();
        let first = if degrees[u] < 4 { ADD } else { DEL };
        let idx = |v: usize, op: usize| 2 * v + op;
        let mut parent: Vec<Option<(usize, u32)>> = vec![None; 2 * n];
        let mut seen = vec![false; 2 * n];
        let mut queue = VecDeque::from([(u, first)]);
        seen[idx(u, first)] = true;
        let mut ends = Vec::new();
        while let Some((x, op)) = queue.pop_front() {
            for &(y, e, _) in &self.rotation[x] {
                let m = self.mult[e as usize];
                let allowed = if op == ADD { m < 2 } else { m >= 1 };
                if !allowed {
                    continue;
                }
                let next = 1 - op;
                let s = idx(y as usize, next);
                if seen[s] {
                    continue;
                }
                seen[s] = true;
                parent[s] = Some((idx(x, op), e));
                queue.push_back((y as usize, next));
                let y = y as usize;
                // Arriving by an addition gives y one more edge, by a deletion one fewer.
                let (need_low, need_high) = if y == u {
                    (degrees[u] <= 2, degrees[u] >= 6)
                } else {
                    (degrees[y] < 4, degrees[y] > 4)
                };
                let cancels = if op == ADD { need_low } else { need_high };
                if cancels {
                    ends.push(s);
                }
            }
        }
        let shift = if ends.is_empty() {
            0
        } else {
            self.variant % ends.len()
        };
        ends.rotate_left(shift);
        for end in ends.into_iter().take(256) {
            let mut trial: Vec<i32> = self.mult.iter().map(|&m| m as i32).collect();
            let mut s = end;
            while let Some((p, e)) = parent[s] {
                // The operation on edge e was the one pending at state p.
                if p % 2 == ADD {
                    trial[e as usize] += 1;
                } else {
                    trial[e as usize] -= 1;
                }
                s = p;
            }
            if trial.iter().any(|&m| !(0..=2).contains(&m)) {
                continue;
            }
            let trial: Vec<u8> = trial.iter().map(|&m| m as u8).collect();
            if self.acceptable(&trial) {
                self.mult = trial;
                return true;
            }
        }
        false
    }

    /// The dual of the 4-regular graph: one quad per entry point.
    ///
    /// A face of the graph is either a two-sided face between the copies of a doubled edge —
    /// its dual vertex goes to the edge's midpoint, on the Voronoi edge of its two points — or
    /// a union of hull triangles glued across deleted edges, whose dual vertex is the mean of
    /// their circumcentres: the Voronoi vertices that the deletions merged. So with no
    /// deletion the partition is the Voronoi diagram itself, whose cells are convex and hold
    /// their entry point.
    fn dual(&self, dirs: &[DVec3], triangles: &[[u32; 3]]) -> Option<ConnectionSurface> {
        let n = self.rotation.len();
        // Darts around each vertex, counter-clockwise; parallel copies of an edge are listed in
        // copy order at its lower end and in reverse order at its upper end, so that the
        // two-sided face between them is consistent at both ends.
        let mut darts: Vec<Vec<(u32, u32, u8)>> = vec![Vec::new(); n]; // (to, edge, copy)
        for (v, rot) in self.rotation.iter().enumerate() {
            for &(w, e, _) in rot {
                let m = self.mult[e as usize];
                let copies: Vec<u8> = if (v as u32) < w {
                    (0..m).collect()
                } else {
                    (0..m).rev().collect()
                };
                for c in copies {
                    darts[v].push((w, e, c));
                }
            }
        }
        let mut offset = vec![0usize; n + 1];
        for v in 0..n {
            offset[v + 1] = offset[v] + darts[v].len();
        }
        let total = offset[n];
        // The dart of (vertex, edge, copy), indexed by edge, copy (< 2) and which end of the
        // edge the vertex is.
        let slot = |v: u32, e: u32, c: u8| {
            let end = usize::from(self.edges[e as usize][1] == v);
            (4 * e as usize + 2 * usize::from(c)) + end
        };
        let mut position = vec![usize::MAX; 4 * self.edges.len()];
        for v in 0..n {
            for (k, &(_, e, c)) in darts[v].iter().enumerate() {
                position[slot(v as u32, e, c)] = offset[v] + k;
            }
        }
        let origin = |d: usize| offset.partition_point(|&o| o <= d) - 1;
        let twin = |d: usize| -> Option<usize> {
            let v = origin(d);
            let (w, e, c) = darts[v][d - offset[v]];
            let t = position[slot(w, e, c)];
            (t != usize::MAX).then_some(t)
        };
        let prev_around = |d: usize| {
            let v = origin(d);
            let len = darts[v].len();
            offset[v] + (d - offset[v] + len - 1) % len
        };
        let mut face_of = vec![usize::MAX; total];
        let mut face_vertices: Vec<Vec<usize>> = Vec::new();
        for d0 in 0..total {
            if face_of[d0] != usize::MAX {
                continue;
            }
            let f = face_vertices.len();
            let mut verts = Vec::new();
            let mut d = d0;
            loop {
                face_of[d] = f;
                verts.push(origin(d));
                d = prev_around(twin(d)?);
                if d == d0 {
                    break;
                }
                if face_of[d] != usize::MAX || verts.len() > total {
                    return None;
                }
            }
            face_vertices.push(verts);
        }
        if face_vertices.len() != n + 2 {
            return None;
        }
        // Hull triangles merged across deleted edges.
        let mut tri_of: HashMap<(u32, u32), usize> =
            HashMap::with_capacity_and_hasher(3 * triangles.len(), Default::default());
        for (t, f) in triangles.iter().enumerate() {
            for k in 0..3 {
                tri_of.insert((f[k], f[(k + 1) % 3]), t);
            }
        }
        let mut parent: Vec<usize> = (0..triangles.len()).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for (e, &[a, b]) in self.edges.iter().enumerate() {
            if self.mult[e] == 0 {
                let (t, u) = (*tri_of.get(&(a, b))?, *tri_of.get(&(b, a))?);
                let (rt, ru) = (find(&mut parent, t), find(&mut parent, u));
                parent[rt] = ru;
            }
        }
        let mut region_sum = vec![DVec3::ZERO; triangles.len()];
        for (t, f) in triangles.iter().enumerate() {
            let [a, b, c] = f.map(|i| dirs[i as usize]);
            let r = find(&mut parent, t);
            region_sum[r] += (b - a).cross(c - a).normalize_or_zero();
        }
        let mut face_dart = vec![usize::MAX; face_vertices.len()];
        for d in 0..total {
            if face_dart[face_of[d]] == usize::MAX {
                face_dart[face_of[d]] = d;
            }
        }
        let mut positions = vec![DVec3::ZERO; face_vertices.len()];
        for (f, vs) in face_vertices.iter().enumerate() {
            if vs.len() > 2 {
                let d = face_dart[f];
                let v = origin(d);
                let (w, _, _) = darts[v][d - offset[v]];
                let t = *tri_of.get(&(v as u32, w))?;
                let p = region_sum[find(&mut parent, t)];
                positions[f] = if p.length() > 1e-9 {
                    p.normalize()
                } else {
                    dirs[vs[0]]
                };
            }
        }
        // A two-sided face sits on the bisector of its edge's ends, between the faces on
        // either side of it (the Voronoi edge of the two entry points).
        for (f, vs) in face_vertices.iter().enumerate() {
            if vs.len() != 2 {
                continue;
            }
            let (p, q) = (dirs[vs[0]], dirs[vs[1]]);
            let d = face_dart[f];
            let (a, b) = (face_of[twin(d)?], face_of[twin(prev_around(twin(d)?))?]);
            let u = (p - q).normalize_or_zero();
            let between = positions[a] + positions[b];
            let on_bisector = between - u * u.dot(between);
            positions[f] = if on_bisector.length() > 1e-6 {
                on_bisector.normalize()
            } else {
                // Opposite neighbours (degree 3): the half of the bisector nearer p and q
                // than any other entry point.
                let g = (p + q).normalize_or_zero();
                let nearer = dirs.iter().all(|r| r.dot(g) <= p.dot(g) + 1e-12);
                if nearer { g } else { -g }
            };
        }
        let mut quads = Vec::with_capacity(n);
        for v in 0..n {
            if darts[v].len() != 4 {
                return None;
            }
            let f = |k: usize| face_of[offset[v] + k] as u32;
            quads.push([f(0), f(1), f(2), f(3)]);
        }
        ConnectionSurface::from_quads(positions, quads, dirs.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fibonacci(n: usize) -> Vec<DVec3> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let t = golden * i as f64;
                DVec3::new(r * t.cos(), r * t.sin(), z)
            })
            .collect()
    }

    #[test]
    fn fibonacci_points_all_degrees() {
        for n in 3..=32 {
            let s = sphere_partition(&fibonacci(n)).unwrap_or_else(|| panic!("degree {n}"));
            assert_eq!(s.quads.len(), n);
            assert_eq!(s.vertices.len(), n + 2);
            assert_eq!(s.edge_points.len(), 2 * n);
        }
    }
}

#[cfg(test)]
mod property_tests {
    use super::*;
    use proptest::prelude::*;

    fn unit(v: [f64; 3]) -> Option<DVec3> {
        let d = DVec3::from_array(v);
        (d.length() > 0.1).then(|| d.normalize())
    }

    /// Random directions at least `min_angle` apart (branches of a real skeleton are separate).
    fn spread(points: Vec<[f64; 3]>, min_angle: f64) -> Vec<DVec3> {
        let mut out: Vec<DVec3> = Vec::new();
        for p in points.into_iter().filter_map(unit) {
            if out
                .iter()
                .all(|q| q.dot(p).clamp(-1.0, 1.0).acos() > min_angle)
            {
                out.push(p);
            }
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]
        #[test]
        fn random_directions_give_a_valid_partition(
            pts in prop::collection::vec(prop::array::uniform3(-1.0f64..1.0), 3..48),
            n in 3usize..=32,
        ) {
            let dirs: Vec<DVec3> = spread(pts, 0.25).into_iter().take(n).collect();
            prop_assume!(dirs.len() >= 3);
            // The generic partition may give up on rare configurations (see
            // `entry_points_outside_are_rare`); the connection stage then falls back to an
            // orange slice, so some valid surface always exists.
            let surfaces: Vec<ConnectionSurface> = sphere_partition(&dirs)
                .into_iter()
                .chain(crate::connection::candidates(&dirs, &Default::default()).into_iter().filter_map(
                    |c| match c {
                        crate::connection::Connection::Surface { surface, .. } => Some(*surface),
                        _ => None,
                    },
                ))
                .collect();
            prop_assert!(!surfaces.is_empty());
            for s in surfaces {
                // from_quads checked: closed, oriented, every edge in two quads.
                prop_assert_eq!(s.quads.len(), dirs.len());
                prop_assert_eq!(s.vertices.len(), dirs.len() + 2);
                prop_assert_eq!(s.edge_points.len(), 2 * dirs.len());
                let mut corners: Vec<u32> = s.quads.iter().flatten().copied().collect();
                corners.sort_unstable();
                corners.dedup();
                prop_assert_eq!(corners.len(), dirs.len() + 2);
            }
        }
    }

    /// The rate of entry points left outside their quad on 3000 seeded random sets of degree
    /// 3..32 (directions at least 0.25 rad apart). Measured: 2 sets out of 2997 have one and
    /// none fails; the target is zero, so this guards the rate from getting worse.
    #[test]
    fn entry_points_outside_are_rare() {
        let mut rng = crate::random::XorShift64::new(12345u64);
        let mut rnd = || 2.0 * rng.centered();
        let (mut sets, mut with_outside) = (0, 0);
        for _ in 0..3000 {
            let n = 3 + (rnd().abs() * 30.0) as usize;
            let mut dirs: Vec<DVec3> = Vec::new();
            while dirs.len() < n.min(32) {
                let d = DVec3::new(rnd(), rnd(), rnd());
                if d.length() < 0.1 || d.length() > 1.0 {
                    continue;
                }
                let d = d.normalize();
                if dirs.iter().all(|q| q.dot(d).acos() > 0.25) {
                    dirs.push(d);
                }
                if dirs.len() < n && rnd() > 0.999 {
                    break;
                }
            }
            if dirs.len() < 3 {
                continue;
            }
            sets += 1;
            let s = sphere_partition(&dirs).expect("a partition for every set");
            assert_eq!(s.quads.len(), dirs.len());
            if !s.outside.is_empty() {
                with_outside += 1;
            }
        }
        assert!(sets > 2900);
        assert!(
            with_outside <= 2,
            "{with_outside} of {sets} sets have an entry point outside"
        );
    }
}
