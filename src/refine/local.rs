//! Local refinement: chosen hexes split 3 × 3 × 3, joined to the rest by conforming
//! transitions.
//!
//! Input: a conforming [`HexMesh`] and a selection of its hexes. Output: a `HexMesh` in which
//! every selected hex is split into 27 and every unselected hex that shares a face with the
//! selection is replaced by a *transition* of 16 hexes, whose face on the selection is split
//! 3 × 3 and whose opposite face stays whole; the other hexes are kept as they are. New
//! points are images of rational parametric points under each parent's trilinear map.
//!
//! 3-refinement, not 2: a face whose sides are split 2 + 1 + 1 + 1 has an odd number of
//! edges and no quad mesh, while 3 + 1 + 1 + 1 has one (Schneiders' observation).
//!
//! The transition coarsens in two layers: the lower merges the three columns of the fine
//! face along one lateral axis (X), the upper merges the remaining three rows along the other
//! (Y). Its faces across X and across Y therefore carry different patterns, so two
//! transitions that share a lateral face must both see it across X or both across Y: each
//! layer of transitions chooses its X axes by a two-colouring over their shared faces.
//!
//! Conditions, checked ([`LocalRefineError`]): an unselected hex shares at most one face with
//! the selection and no selected edge off that face; a transition's lateral faces lie on the
//! boundary or on other transitions whose fine faces touch them along the same edge; its
//! side edges belong to no unchanged hex. Whole sections of a tube, one section short of
//! every junction, meet them.

use crate::hexmesh::{BoundaryTag, HEX_EDGES, HEX_FACES, HexMesh};
use glam::DVec3;
use std::collections::{HashMap, HashSet};

use super::HEX_CORNER_PARAMETRIC as CORNER;

/// Parametric coordinates are integers over this denominator: thirds and the transition's
/// quarter heights are all multiples of 1/12.
const DEN: u8 = 12;

/// A child hex as the parametric points of its 8 nodes (VTK order), each coordinate in
/// 0..=DEN.
type Child = [[u8; 3]; 8];

/// What [`refine_locally`] made.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LocalRefineStats {
    /// Hexes split 3 × 3 × 3.
    pub refined_hexes: usize,
    /// Hexes replaced by a transition.
    pub transition_hexes: usize,
    /// Hexes of the result.
    pub hexes_after: usize,
}

/// Why a selection cannot be refined conformingly.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LocalRefineError {
    /// The selection's length differs from the hex count.
    #[error("the selection has {selection} entries for {hexes} hexes")]
    SelectionLength {
        /// Entries in the selection.
        selection: usize,
        /// Hexes in the mesh.
        hexes: usize,
    },
    /// A hex refers to a vertex that does not exist.
    #[error("hex {hex} refers to vertex {vertex}, beyond the {count} positions")]
    VertexOutOfRange {
        /// The hex.
        hex: usize,
        /// The vertex id.
        vertex: u32,
        /// The number of positions.
        count: usize,
    },
    /// An unselected hex touches the selection on more than one face.
    #[error("hex {hex} shares {faces} faces with the refined hexes; a transition takes one")]
    SeveralFaces {
        /// The hex.
        hex: usize,
        /// Its faces on the selection.
        faces: usize,
    },
    /// An unselected hex has a refined (split) edge off its face on the selection.
    #[error("hex {hex} has an edge of the refined hexes that is not on a face it shares with them")]
    SplitEdge {
        /// The hex.
        hex: usize,
    },
    /// A transition's lateral face or side edge is shared with a hex that cannot take it.
    #[error("transition hex {hex} shares a side with hex {other}, which is no matching transition")]
    Side {
        /// The transition.
        hex: usize,
        /// The hex beside it.
        other: usize,
    },
    /// The transitions of one layer cannot agree on their axes.
    #[error("the transitions next to hex {hex} cannot be oriented consistently")]
    Orientation {
        /// A transition of the layer.
        hex: usize,
    },
}

/// The axis (0, 1, 2 for the parametric u, v, w) and side (0 or 1) of hex face `f`.
fn face_axis(f: usize) -> (usize, u8) {
    let nodes = HEX_FACES[f];
    for a in 0..3 {
        let side = CORNER[nodes[0]][a];
        if nodes.iter().all(|&n| CORNER[n][a] == side) {
            return (a, side as u8);
        }
    }
    (0, 0)
}

/// The two parametric axes along face `f`, in increasing order.
fn lateral_axes(f: usize) -> [usize; 2] {
    let z = face_axis(f).0;
    let mut l = [0; 2];
    for (slot, a) in l.iter_mut().zip((0..3).filter(|&a| a != z)) {
        *slot = a;
    }
    l
}

/// The 27 children of a 3 × 3 × 3 split.
fn refined_template() -> Vec<Child> {
    let third = DEN / 3;
    let mut out = Vec::with_capacity(27);
    for k in 0..3u8 {
        for j in 0..3u8 {
            for i in 0..3u8 {
                out.push(std::array::from_fn(|n| {
                    let c = CORNER[n];
                    [
                        (i + c[0] as u8) * third,
                        (j + c[1] as u8) * third,
                        (k + c[2] as u8) * third,
                    ]
                }));
            }
        }
    }
    out
}

/// The 2-D pattern that turns three edges into one: a quad [0, w] × [z0, z1] whose bottom is
/// split in thirds, as four quads (counter-clockwise in the (s, z) plane) over the points
/// bottom b0..b3, middle m1, m2 (above b1, b2, halfway up) and top corners t0, t1.
fn three_to_one(w: u8, z0: u8, z1: u8) -> [[[u8; 2]; 4]; 4] {
    let (t, zm) = (w / 3, z0 + (z1 - z0) / 2);
    let b = [[0, z0], [t, z0], [2 * t, z0], [w, z0]];
    let (m1, m2) = ([t, zm], [2 * t, zm]);
    let (t0, t1) = ([0, z1], [w, z1]);
    [
        [b[0], b[1], m1, t0],
        [b[1], b[2], m2, m1],
        [b[2], b[3], t1, m2],
        [m1, m2, t1, t0],
    ]
}

/// The transition in its own frame (X, Y, Z), the fine face at Z = 0 split 3 × 3, the
/// coarse face at Z = DEN whole: the lower half merges columns along X (the 2-D pattern in
/// the X–Z plane, extruded over the three Y thirds), the upper half merges rows along Y (in
/// the Y–Z plane, extruded over all of X). 16 hexes.
fn transition_template() -> Vec<Child> {
    let (third, half) = (DEN / 3, DEN / 2);
    let mut out = Vec::with_capacity(16);
    // A 2-D quad [p0, p1, p2, p3] (p0 → p1 along the first axis, p3 above p0) extruded
    // along the third coordinate from `a` to `b`; `put` places (s, z, e) in X, Y, Z.
    let extrude = |q: [[u8; 2]; 4], a: u8, b: u8, put: &dyn Fn(u8, u8, u8) -> [u8; 3]| {
        let [p0, p1, p2, p3] = q;
        [
            put(p0[0], p0[1], a),
            put(p1[0], p1[1], a),
            put(p1[0], p1[1], b),
            put(p0[0], p0[1], b),
            put(p3[0], p3[1], a),
            put(p2[0], p2[1], a),
            put(p2[0], p2[1], b),
            put(p3[0], p3[1], b),
        ]
    };
    for j in 0..3u8 {
        for q in three_to_one(DEN, 0, half) {
            out.push(extrude(q, j * third, (j + 1) * third, &|s, z, e| [s, e, z]));
        }
    }
    for q in three_to_one(DEN, half, DEN) {
        out.push(extrude(q, 0, DEN, &|s, z, e| [e, s, z]));
    }
    out
}

/// Signed volume (times a positive constant) of a child in parametric space, from its
/// corner 0 triad; children are parallelepiped-like enough for its sign to be the hex's.
fn orientation(c: &Child) -> i32 {
    let p = |n: usize| c[n].map(i32::from);
    let (o, a, b, d) = (p(0), p(1), p(3), p(4));
    let e = |x: [i32; 3]| [x[0] - o[0], x[1] - o[1], x[2] - o[2]];
    let (a, b, d) = (e(a), e(b), e(d));
    let cross = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    cross[0] * d[0] + cross[1] * d[1] + cross[2] * d[2]
}

/// The child with its orientation restored (a mirror of the frame reverses it).
fn oriented(c: Child) -> Child {
    if orientation(&c) >= 0 {
        c
    } else {
        [c[0], c[3], c[2], c[1], c[4], c[7], c[6], c[5]]
    }
}

/// The transition placed in a hex whose fine face is `face` and whose X axis is the first
/// (`second_x` false) or the second lateral axis: 12 variants in all.
fn transition_variant(template: &[Child], face: usize, second_x: bool) -> Vec<Child> {
    let (z_axis, side) = face_axis(face);
    let lateral = lateral_axes(face);
    let (x_axis, y_axis) = if second_x {
        (lateral[1], lateral[0])
    } else {
        (lateral[0], lateral[1])
    };
    template
        .iter()
        .map(|c| {
            oriented(c.map(|[x, y, z]| {
                let mut p = [0u8; 3];
                p[x_axis] = x;
                p[y_axis] = y;
                p[z_axis] = if side == 0 { z } else { DEN - z };
                p
            }))
        })
        .collect()
}

/// Trilinear weights (over DEN³) of a parametric point on the 8 corners.
fn weights(p: [u8; 3]) -> [u32; 8] {
    std::array::from_fn(|n| {
        (0..3)
            .map(|a| {
                let t = u32::from(p[a]);
                if CORNER[n][a] == 1 {
                    t
                } else {
                    u32::from(DEN) - t
                }
            })
            .product()
    })
}

/// Key of a point on a face or an edge: (vertex, weight) pairs sorted by vertex, padded.
type SharedKey = [(u32, u32); 4];

/// Creates and numbers the new vertices: points on faces and edges once, by their key;
/// interior points per hex.
struct Points {
    positions: Vec<DVec3>,
    shared: HashMap<SharedKey, u32>,
}

impl Points {
    /// The vertex at parametric point `p` of hex `h`; `interior` holds the hex's own points.
    fn at(&mut self, h: &[u32; 8], p: [u8; 3], interior: &mut Vec<([u8; 3], u32)>) -> u32 {
        let w = weights(p);
        let full = u32::from(DEN).pow(3);
        if let Some(n) = w.iter().position(|&x| x == full) {
            return h[n];
        }
        if w.iter().all(|&x| x > 0) {
            if let Some(&(_, id)) = interior.iter().find(|(q, _)| *q == p) {
                return id;
            }
            let id = self.add((0..8).map(|n| (h[n], w[n])));
            interior.push((p, id));
            return id;
        }
        let mut key = [(u32::MAX, 0u32); 4];
        let mut k = 0;
        for n in 0..8 {
            if w[n] > 0 && k < 4 {
                key[k] = (h[n], w[n]);
                k += 1;
            }
        }
        key[..k].sort_unstable();
        if let Some(&id) = self.shared.get(&key) {
            return id;
        }
        let id = self.add(key[..k].iter().copied());
        self.shared.insert(key, id);
        id
    }

    /// A new vertex at the weighted sum (weights over DEN³) of existing ones.
    fn add(&mut self, pairs: impl Iterator<Item = (u32, u32)>) -> u32 {
        let full = f64::from(u32::from(DEN).pow(3));
        let x = pairs.fold(DVec3::ZERO, |s, (v, x)| {
            s + self.positions[v as usize] * (f64::from(x) / full)
        });
        self.positions.push(x);
        (self.positions.len() - 1) as u32
    }
}

fn sorted4(q: [u32; 4]) -> [u32; 4] {
    let mut k = q;
    k.sort_unstable();
    k
}

fn sorted2(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// What becomes of each hex.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Kept,
    Refined,
    /// A transition whose fine face is this local face.
    Transition(u8),
}

/// The roles of the hexes and each transition's X-axis choice, or why the selection fails.
fn plan(mesh: &HexMesh, selected: &[bool]) -> Result<(Vec<Role>, Vec<bool>), LocalRefineError> {
    let nh = mesh.hexes.len();
    // Faces of the hexes near the selection: only those touching a selected vertex can be
    // transitions or share a split edge.
    let mut near_selected = vec![false; mesh.positions.len()];
    for (h, hex) in mesh.hexes.iter().enumerate() {
        if selected[h] {
            for &v in hex {
                near_selected[v as usize] = true;
            }
        }
    }
    let near: Vec<usize> = (0..nh)
        .filter(|&h| mesh.hexes[h].iter().any(|&v| near_selected[v as usize]))
        .collect();
    let mut faces: HashMap<[u32; 4], Vec<(u32, u8)>> = HashMap::with_capacity(near.len() * 6);
    for &h in &near {
        for (f, nodes) in HEX_FACES.iter().enumerate() {
            let key = sorted4(nodes.map(|n| mesh.hexes[h][n]));
            faces.entry(key).or_default().push((h as u32, f as u8));
        }
    }
    let other = |h: usize, f: usize| -> Option<(usize, usize)> {
        let key = sorted4(HEX_FACES[f].map(|n| mesh.hexes[h][n]));
        faces.get(&key).and_then(|list| {
            list.iter()
                .find(|(g, _)| *g as usize != h)
                .map(|&(g, e)| (g as usize, e as usize))
        })
    };
    let mut roles: Vec<Role> = selected
        .iter()
        .map(|&s| if s { Role::Refined } else { Role::Kept })
        .collect();
    for &h in &near {
        if selected[h] {
            continue;
        }
        let on: Vec<usize> = (0..6)
            .filter(|&f| other(h, f).is_some_and(|(g, _)| selected[g]))
            .collect();
        match on.len() {
            0 => {}
            1 => roles[h] = Role::Transition(on[0] as u8),
            n => return Err(LocalRefineError::SeveralFaces { hex: h, faces: n }),
        }
    }
    // Split edges: every edge of a selected hex, and the side edges of the transitions.
    let mut split_edges: HashSet<(u32, u32)> = HashSet::new();
    for &h in &near {
        if selected[h] {
            for [a, b] in HEX_EDGES {
                split_edges.insert(sorted2(mesh.hexes[h][a], mesh.hexes[h][b]));
            }
        }
    }
    let fine_face = |h: usize, f: usize| HEX_FACES[f].map(|n| mesh.hexes[h][n]);
    // Each transition's side edges, with the transition (for the error).
    let mut side_edges: HashMap<(u32, u32), usize> = HashMap::new();
    for &h in &near {
        let Role::Transition(f) = roles[h] else {
            continue;
        };
        let fine = fine_face(h, f as usize);
        for [a, b] in HEX_EDGES {
            let (va, vb) = (mesh.hexes[h][a], mesh.hexes[h][b]);
            let (ina, inb) = (fine.contains(&va), fine.contains(&vb));
            if split_edges.contains(&sorted2(va, vb)) && !(ina && inb) {
                return Err(LocalRefineError::SplitEdge { hex: h });
            }
            if ina != inb {
                side_edges.entry(sorted2(va, vb)).or_insert(h);
            }
        }
    }
    for &h in &near {
        if roles[h] != Role::Kept {
            continue;
        }
        for [a, b] in HEX_EDGES {
            let e = sorted2(mesh.hexes[h][a], mesh.hexes[h][b]);
            if split_edges.contains(&e) {
                return Err(LocalRefineError::SplitEdge { hex: h });
            }
            if let Some(&t) = side_edges.get(&e) {
                return Err(LocalRefineError::Side { hex: t, other: h });
            }
        }
    }
    // Lateral faces: on the boundary or on a transition with the same fine edge; the X axes
    // two-coloured over them.
    let mut second_x = vec![false; nh];
    let mut seen = vec![false; nh];
    // Whether face `g` of transition `h` (fine face `f`, choice `s`) is crossed by its X axis.
    let across_x = |f: usize, s: bool, g: usize| {
        let l = lateral_axes(f);
        face_axis(g).0 == if s { l[1] } else { l[0] }
    };
    for &start in &near {
        if !matches!(roles[start], Role::Transition(_)) || seen[start] {
            continue;
        }
        seen[start] = true;
        let mut stack = vec![start];
        while let Some(h) = stack.pop() {
            let Role::Transition(f) = roles[h] else {
                continue;
            };
            let f = f as usize;
            let fine = fine_face(h, f);
            let (z_axis, _) = face_axis(f);
            for g in 0..6 {
                if face_axis(g).0 == z_axis {
                    continue;
                }
                let Some((t, tg)) = other(h, g) else {
                    continue;
                };
                let Role::Transition(tf) = roles[t] else {
                    return Err(LocalRefineError::Side { hex: h, other: t });
                };
                let tf = tf as usize;
                // The same edge of the shared face must be fine for both.
                let shared = HEX_FACES[g].map(|n| mesh.hexes[h][n]);
                let t_fine = fine_face(t, tf);
                let mine: Vec<u32> = shared
                    .iter()
                    .copied()
                    .filter(|v| fine.contains(v))
                    .collect();
                let theirs: Vec<u32> = shared
                    .iter()
                    .copied()
                    .filter(|v| t_fine.contains(v))
                    .collect();
                if mine.len() != 2 || mine != theirs {
                    return Err(LocalRefineError::Side { hex: h, other: t });
                }
                let want = across_x(f, second_x[h], g);
                // t's first lateral axis as X unless that disagrees.
                let choice = across_x(tf, false, tg) != want;
                if seen[t] {
                    if second_x[t] != choice {
                        return Err(LocalRefineError::Orientation { hex: h });
                    }
                } else {
                    seen[t] = true;
                    second_x[t] = choice;
                    stack.push(t);
                }
            }
        }
    }
    Ok((roles, second_x))
}

/// Every hex split 3 × 3 × 3, the global 1 → 27 subdivision (a selection of the whole mesh
/// needs no transitions, so only a vertex id beyond the positions is refused): a step of
/// resolution between one 1 → 8 subdivision and two.
pub fn trisect(mesh: &HexMesh) -> Result<HexMesh, LocalRefineError> {
    refine_locally(mesh, &vec![true; mesh.hexes.len()]).map(|(refined, _)| refined)
}

/// Splits the selected hexes 3 × 3 × 3 and replaces their face neighbours by transitions (see
/// the module documentation). Boundary quads of changed hexes are split with them and keep
/// their tags; the result's new vertices follow the old ones, in the order the hexes are
/// visited, so it depends only on the input.
pub fn refine_locally(
    mesh: &HexMesh,
    selected: &[bool],
) -> Result<(HexMesh, LocalRefineStats), LocalRefineError> {
    if selected.len() != mesh.hexes.len() {
        return Err(LocalRefineError::SelectionLength {
            selection: selected.len(),
            hexes: mesh.hexes.len(),
        });
    }
    for (h, hex) in mesh.hexes.iter().enumerate() {
        if let Some(&v) = hex.iter().find(|&&v| v as usize >= mesh.positions.len()) {
            return Err(LocalRefineError::VertexOutOfRange {
                hex: h,
                vertex: v,
                count: mesh.positions.len(),
            });
        }
    }
    let (roles, second_x) = plan(mesh, selected)?;
    let refined = refined_template();
    let base = transition_template();
    let variants: Vec<[Vec<Child>; 2]> = (0..6)
        .map(|f| {
            [
                transition_variant(&base, f, false),
                transition_variant(&base, f, true),
            ]
        })
        .collect();
    // Boundary quads of changed hexes, by their vertices.
    let boundary: HashMap<[u32; 4], usize> = mesh
        .boundary_quads
        .iter()
        .enumerate()
        .map(|(i, q)| (sorted4(*q), i))
        .collect();
    let mut replaced: Vec<Option<Vec<[u32; 4]>>> = vec![None; mesh.boundary_quads.len()];
    let mut points = Points {
        positions: mesh.positions.clone(),
        shared: HashMap::new(),
    };
    let mut hexes = Vec::with_capacity(mesh.hexes.len());
    let mut stats = LocalRefineStats::default();
    let mut interior = Vec::new();
    for (h, hex) in mesh.hexes.iter().enumerate() {
        let children: &[Child] = match roles[h] {
            Role::Kept => {
                hexes.push(*hex);
                continue;
            }
            Role::Refined => {
                stats.refined_hexes += 1;
                &refined
            }
            Role::Transition(f) => {
                stats.transition_hexes += 1;
                &variants[f as usize][usize::from(second_x[h])]
            }
        };
        interior.clear();
        let first = hexes.len();
        for c in children {
            let ids = c.map(|p| points.at(hex, p, &mut interior));
            hexes.push(ids);
        }
        // The children's faces on the parent's boundary faces replace those quads.
        for (f, nodes) in HEX_FACES.iter().enumerate() {
            let Some(&q) = boundary.get(&sorted4(nodes.map(|n| hex[n]))) else {
                continue;
            };
            let (axis, side) = face_axis(f);
            let on = side * DEN;
            let mut quads = Vec::new();
            for (c, ids) in children.iter().zip(&hexes[first..]) {
                for cf in HEX_FACES {
                    if cf.iter().all(|&n| c[n][axis] == on) {
                        quads.push(cf.map(|n| ids[n]));
                    }
                }
            }
            replaced[q] = Some(quads);
        }
    }
    let mut boundary_quads = Vec::with_capacity(mesh.boundary_quads.len());
    let mut boundary_tags: Vec<BoundaryTag> = Vec::with_capacity(mesh.boundary_quads.len());
    for (i, (q, tag)) in mesh
        .boundary_quads
        .iter()
        .zip(&mesh.boundary_tags)
        .enumerate()
    {
        match &replaced[i] {
            Some(quads) => {
                boundary_quads.extend_from_slice(quads);
                boundary_tags.extend(std::iter::repeat_n(*tag, quads.len()));
            }
            None => {
                boundary_quads.push(*q);
                boundary_tags.push(*tag);
            }
        }
    }
    stats.hexes_after = hexes.len();
    Ok((
        HexMesh {
            positions: points.positions,
            hexes,
            boundary_quads,
            boundary_tags,
            caps: mesh.caps.clone(),
        },
        stats,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexmesh::check_topology;
    use crate::quality::scaled_jacobians;
    use crate::refine::testing::block;

    fn select(mesh: &HexMesh, pick: impl Fn(DVec3) -> bool) -> Vec<bool> {
        (0..mesh.hexes.len())
            .map(|h| pick(mesh.hex_points(h).iter().sum::<DVec3>() / 8.0))
            .collect()
    }

    /// Area of a planar quad of `mesh`.
    fn quad_area(mesh: &HexMesh, q: &[u32; 4]) -> f64 {
        let p = q.map(|v| mesh.positions[v as usize]);
        0.5 * (p[2] - p[0]).cross(p[3] - p[1]).length()
    }

    /// Volume of a hex with planar faces, from its outward faces (divergence theorem).
    fn planar_volume(p: &[DVec3; 8]) -> f64 {
        HEX_FACES
            .iter()
            .map(|f| {
                let q = f.map(|i| p[i]);
                q[0].dot(q[1].cross(q[2])) + q[0].dot(q[2].cross(q[3]))
            })
            .sum::<f64>()
            / 6.0
    }

    #[test]
    fn templates_fill_the_cube_with_positive_hexes() {
        let unit = HexMesh {
            positions: CORNER
                .iter()
                .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64))
                .collect(),
            hexes: vec![[0, 1, 2, 3, 4, 5, 6, 7]],
            ..HexMesh::default()
        };
        let base = transition_template();
        let mut sets = vec![refined_template()];
        for f in 0..6 {
            for s in [false, true] {
                sets.push(transition_variant(&base, f, s));
            }
        }
        for children in sets {
            let mut points = Points {
                positions: unit.positions.clone(),
                shared: HashMap::new(),
            };
            let mut interior = Vec::new();
            let hexes: Vec<[u32; 8]> = children
                .iter()
                .map(|c| c.map(|p| points.at(&unit.hexes[0], p, &mut interior)))
                .collect();
            let m = HexMesh {
                positions: points.positions,
                hexes,
                ..HexMesh::default()
            };
            let q = scaled_jacobians(&m);
            assert!(q.iter().all(|&s| s > 0.2), "{q:?}");
            let volume: f64 = (0..m.hexes.len())
                .map(|h| planar_volume(&m.hex_points(h)))
                .sum();
            assert!((volume - 1.0).abs() < 1e-9, "volume {volume}");
            // Conforming inside: its boundary is the unit cube's surface, 6 faces' worth.
            let boundary = crate::hexmesh::boundary_faces(&m);
            let area: f64 = boundary.iter().map(|q| quad_area(&m, q)).sum();
            assert!((area - 6.0).abs() < 1e-9, "boundary area {area}");
        }
    }

    #[test]
    fn a_refined_slab_of_a_block_stays_conforming() {
        // Twisted, the block's wall is curved and its split quads' area changes; valid anyway.
        let twisted = block(5, 0.3);
        let selected = select(&twisted, |c| (0.4..0.6).contains(&c.x));
        let (out, _) = refine_locally(&twisted, &selected).expect("refinable");
        assert!(check_topology(&out).is_valid());
        assert!(scaled_jacobians(&out).iter().all(|&s| s > 0.0));
        let mesh = block(5, 0.0);
        // The middle slab x in (0.4, 0.6), through the whole section: its neighbours on both
        // sides become transitions.
        let selected = select(&mesh, |c| (0.4..0.6).contains(&c.x));
        let (out, stats) = refine_locally(&mesh, &selected).expect("refinable");
        assert_eq!(stats.refined_hexes, 25);
        assert_eq!(stats.transition_hexes, 50);
        assert_eq!(out.hexes.len(), 125 - 75 + 25 * 27 + 50 * 16);
        let topo = check_topology(&out);
        assert!(topo.is_valid(), "{topo:?}");
        assert!(scaled_jacobians(&out).iter().all(|&s| s > 0.0));
        // The boundary is the block's, its tags kept: caps at x = 0 and 1 untouched, wall split.
        let area = |tag: BoundaryTag| -> f64 {
            out.boundary_quads
                .iter()
                .zip(&out.boundary_tags)
                .filter(|(_, t)| **t == tag)
                .map(|(q, _)| quad_area(&out, q))
                .sum()
        };
        assert!((area(BoundaryTag::Cap(0)) - 1.0).abs() < 1e-9);
        assert!((area(BoundaryTag::Cap(1)) - 1.0).abs() < 1e-9);
        let wall_before: f64 = mesh
            .boundary_quads
            .iter()
            .zip(&mesh.boundary_tags)
            .filter(|(_, t)| **t == BoundaryTag::Wall)
            .map(|(q, _)| quad_area(&mesh, q))
            .sum();
        assert!((area(BoundaryTag::Wall) - wall_before).abs() < 1e-9);
    }

    #[test]
    fn trisection_splits_every_hex_and_quad_and_keeps_the_shape() {
        let mesh = block(3, 0.4);
        let out = trisect(&mesh).expect("a whole mesh is always refinable");
        assert_eq!(out.hexes.len(), 27 * 27);
        assert_eq!(out.boundary_quads.len(), 9 * mesh.boundary_quads.len());
        // A 9 × 9 × 9 grid of hexes has 10³ vertices: none duplicated, none missing.
        assert_eq!(out.positions.len(), 1000);
        let topo = check_topology(&out);
        assert!(topo.is_valid(), "{topo:?}");
        assert!(scaled_jacobians(&out).iter().all(|&s| s > 0.0));
        // The tags follow their quads: 9 × 9 on each cap, and the same volume inside.
        for cap in [0, 1] {
            let on = |m: &HexMesh| {
                m.boundary_tags
                    .iter()
                    .filter(|t| **t == BoundaryTag::Cap(cap))
                    .count()
            };
            assert_eq!(on(&out), 9 * on(&mesh));
        }
        let volume = |m: &HexMesh| crate::refine::testing::enclosed_volume(m);
        assert!((volume(&out) - volume(&mesh)).abs() < 1e-3 * volume(&mesh));
        // An out-of-range vertex is refused, not split.
        let mut bad = mesh.clone();
        bad.hexes[0][0] = 999;
        assert!(matches!(
            trisect(&bad),
            Err(LocalRefineError::VertexOutOfRange { hex: 0, .. })
        ));
    }

    #[test]
    fn a_refined_end_needs_no_transition_at_its_cap() {
        let mesh = block(4, 0.0);
        let selected = select(&mesh, |c| c.x < 0.5);
        let (out, stats) = refine_locally(&mesh, &selected).expect("refinable");
        assert_eq!((stats.refined_hexes, stats.transition_hexes), (32, 16));
        assert!(check_topology(&out).is_valid());
        let cap0 = out
            .boundary_tags
            .iter()
            .filter(|t| **t == BoundaryTag::Cap(0))
            .count();
        assert_eq!(cap0, 16 * 9);
    }

    #[test]
    fn selections_that_cannot_be_joined_are_refused() {
        let mesh = block(3, 0.0);
        // One hex inside the block: its face neighbours would be transitions, but the hexes
        // diagonal to it share its split edges, or a transition's side edge, without a face.
        let corner = select(&mesh, |c| (c - DVec3::splat(0.5)).length() < 0.1);
        let got = refine_locally(&mesh, &corner);
        assert!(
            matches!(
                got,
                Err(LocalRefineError::SplitEdge { .. } | LocalRefineError::Side { .. })
            ),
            "{:?}",
            got.map(|r| r.1)
        );
        // An L of two hexes: the hex in the crook shares a face with both.
        let l = select(&mesh, |c| {
            c.z < 0.34 && ((c.x < 0.34 && c.y < 0.67) || (c.y < 0.34 && c.x < 0.67))
        });
        assert!(matches!(
            refine_locally(&mesh, &l),
            Err(LocalRefineError::SeveralFaces { faces: 2, .. })
        ));
        assert!(matches!(
            refine_locally(&mesh, &[true]),
            Err(LocalRefineError::SelectionLength { .. })
        ));
    }
}
