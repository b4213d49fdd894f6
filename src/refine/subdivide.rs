//! Global 1→8 subdivision of a hex mesh.
//!
//! Input: a [`HexMesh`] and a number of levels. Output: a [`HexMesh`] with 8^levels times the
//! hexes and 4^levels times the boundary quads (tags kept, orientation kept).
//!
//! One level adds a vertex per edge (its midpoint), per face (the average of its 4 corners) and
//! per hex (the average of its 8 corners): these are the images of the parametric midpoints under
//! each hex's trilinear map, so every child is the image of one octant of the unit cube and keeps
//! the parent's orientation. Edges and faces are numbered by [`EdgeIndex`] and [`FaceIndex`]
//! (linear time, no hashing), so the new vertices are ordered `old | edges | faces | hexes` and
//! the result does not depend on the number of threads.

use super::numbering::{EdgeIndex, FaceIndex};
use crate::hexmesh::{HEX_EDGES, HEX_FACES, HexMesh};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// Parametric coordinates of the 8 hex nodes (VTK order) in the unit cube.
pub(crate) const CORNER: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [1, 1, 0],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [1, 1, 1],
    [0, 1, 1],
];

/// What a node of the 3 × 3 × 3 grid of a subdivided hex is in its parent.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Node {
    /// Parent corner (local node index).
    Corner(usize),
    /// Midpoint of a parent edge (index into [`HEX_EDGES`]).
    Edge(usize),
    /// Centre of a parent face (index into [`HEX_FACES`]).
    Face(usize),
    /// Centre of the parent.
    Centre,
}

/// The subdivision template of one hex: child `k` (the one at parent corner `k`) has its 8
/// nodes, in VTK order, at these indices into the hex's local ids laid out as
/// `8 corners | 12 edges | 6 faces | centre`.
struct HexTemplate {
    child_slots: [[usize; 8]; 8],
}

impl Node {
    /// Index in the `8 corners | 12 edges | 6 faces | centre` layout.
    fn slot(self) -> usize {
        match self {
            Node::Corner(c) => c,
            Node::Edge(e) => 8 + e,
            Node::Face(f) => 20 + f,
            Node::Centre => 26,
        }
    }
}

fn grid(p: [usize; 3]) -> usize {
    p[0] + 3 * p[1] + 9 * p[2]
}

fn corner_index(c: [usize; 3]) -> usize {
    CORNER.iter().position(|x| *x == c).unwrap_or(0)
}

/// The 3 × 3 × 3 grid of a subdivided hex: what each node (index `x + 3 y + 9 z`) is in the
/// parent, and the 8 children's nodes as grid indices (child `k` at parent corner `k`).
fn grid_template() -> ([Node; 27], [[usize; 8]; 8]) {
    let mut nodes = [Node::Centre; 27];
    for z in 0..3 {
        for y in 0..3 {
            for x in 0..3 {
                let g = [x, y, z];
                let mids: Vec<usize> = (0..3).filter(|&a| g[a] == 1).collect();
                // The parent corners whose span is this node: each mid coordinate 0 or 1,
                // the others g / 2.
                let corners: Vec<usize> = (0..1usize << mids.len())
                    .map(|bits| {
                        let mut c = g.map(|v| v / 2);
                        for (i, &a) in mids.iter().enumerate() {
                            c[a] = (bits >> i) & 1;
                        }
                        corner_index(c)
                    })
                    .collect();
                let same = |set: &[usize]| {
                    set.len() == corners.len() && set.iter().all(|c| corners.contains(c))
                };
                nodes[grid(g)] = match mids.len() {
                    0 => Node::Corner(corners[0]),
                    1 => Node::Edge(HEX_EDGES.iter().position(|e| same(e)).unwrap_or(0)),
                    2 => Node::Face(HEX_FACES.iter().position(|f| same(f)).unwrap_or(0)),
                    _ => Node::Centre,
                };
            }
        }
    }
    let children = std::array::from_fn(|k| {
        std::array::from_fn(|j| grid(std::array::from_fn(|a| CORNER[k][a] + CORNER[j][a])))
    });
    (nodes, children)
}

impl HexTemplate {
    fn new() -> Self {
        let (nodes, children) = grid_template();
        HexTemplate {
            child_slots: children.map(|c| c.map(|g| nodes[g].slot())),
        }
    }
}

/// The quad template: 3 × 3 grid nodes `s + 3 t` (s along q0 → q1, t along q0 → q3) and the
/// 4 children (child `k` at corner `k`), each in the parent's orientation.
const QUAD_CHILDREN: [[usize; 4]; 4] = [[0, 1, 4, 3], [1, 2, 5, 4], [4, 5, 8, 7], [3, 4, 7, 6]];

/// Subdivides every hex into 8, `levels` times (0 returns a copy).
///
/// Hex counts multiply by 8 and boundary quads by 4 per level; each level adds one vertex per
/// edge, face and hex (V' = V + E + F + H). Children are in VTK order and positively oriented
/// when the parent's trilinear map is; boundary quads keep their tag and outward orientation.
///
/// The mesh need not be valid: a vertex id beyond `positions` gets a NaN position, and a
/// boundary quad that is no hex face is still split (its own new vertices). Subdivision stops
/// early, with a warning, at the first level whose vertex ids would not fit in `u32`.
pub fn subdivide(mesh: &HexMesh, levels: u32) -> HexMesh {
    let mut current: Option<HexMesh> = None;
    for level in 0..levels {
        let src = current.as_ref().unwrap_or(mesh);
        match subdivide_once(src) {
            Some(next) => current = Some(next),
            None => {
                tracing::warn!(
                    level,
                    hexes = src.hexes.len(),
                    "subdivision stopped: vertex ids would overflow u32"
                );
                break;
            }
        }
    }
    current.unwrap_or_else(|| mesh.clone())
}

/// Number of vertices the mesh refers to: its positions, or more if a hex or quad refers beyond.
pub(crate) fn referenced_vertex_count(mesh: &HexMesh) -> usize {
    let hex_max = mesh
        .hexes
        .par_iter()
        .map(|h| h.iter().copied().max().unwrap_or(0))
        .max();
    let quad_max = mesh
        .boundary_quads
        .par_iter()
        .map(|q| q.iter().copied().max().unwrap_or(0))
        .max();
    let top = hex_max.max(quad_max).map_or(0, |m| m as usize + 1);
    mesh.positions.len().max(top)
}

/// The positions extended with NaN up to `count`.
pub(crate) fn padded_positions(mesh: &HexMesh, count: usize) -> Vec<DVec3> {
    let mut p = Vec::with_capacity(count);
    p.extend_from_slice(&mesh.positions);
    p.resize(count, DVec3::NAN);
    p
}

/// One level of subdivision, or None if the vertex ids would overflow.
fn subdivide_once(mesh: &HexMesh) -> Option<HexMesh> {
    let nv = referenced_vertex_count(mesh);
    let nh = mesh.hexes.len();
    // Slots 12 h + e must fit in u32.
    if 12 * nh > u32::MAX as usize {
        return None;
    }
    let (edges, faces) = rayon::join(
        || EdgeIndex::new(&mesh.hexes, nv),
        || FaceIndex::new(&mesh.hexes, nv),
    );
    let (ne, nf) = (edges.count(), faces.count());
    let edge0 = nv;
    let face0 = edge0 + ne;
    let hex0 = face0 + nf;
    let total = hex0 + nh;
    // Headroom for boundary quads that are not hex faces (5 new vertices each at most).
    if total + 5 * mesh.boundary_quads.len() > u32::MAX as usize {
        return None;
    }

    // Positions: old | edge midpoints | face centres | hex centres, filled in place.
    let mut positions = Vec::with_capacity(total + mesh.boundary_quads.len());
    positions.extend_from_slice(&mesh.positions);
    positions.resize(nv, DVec3::NAN);
    positions.resize(total, DVec3::ZERO);
    {
        let (p, new) = positions.split_at_mut(nv);
        let p = &*p;
        let (edge_points, rest) = new.split_at_mut(ne);
        let (face_points, hex_points) = rest.split_at_mut(nf);
        rayon::join(
            || edges.fill(edge_points, |a, b| (p[a as usize] + p[b as usize]) * 0.5),
            || {
                rayon::join(
                    || {
                        faces.fill(face_points, |q| {
                            q.iter().map(|&v| p[v as usize]).sum::<DVec3>() * 0.25
                        })
                    },
                    || {
                        hex_points
                            .par_iter_mut()
                            .zip(mesh.hexes.par_iter())
                            .for_each(|(c, h)| {
                                *c = h.iter().map(|&v| p[v as usize]).sum::<DVec3>() * 0.125
                            })
                    },
                )
            },
        );
    }

    // Children: 8 per hex, child k of hex h at 8 h + k.
    let template = HexTemplate::new();
    let mut hexes = vec![[0u32; 8]; 8 * nh];
    hexes
        .par_chunks_mut(8)
        .zip(mesh.hexes.par_iter())
        .enumerate()
        .for_each(|(hi, (out, h))| {
            let mut ids = [0u32; 27];
            ids[..8].copy_from_slice(h);
            for (id, e) in ids[8..20].iter_mut().zip(edges.of_hex(hi)) {
                *id = edge0 as u32 + e;
            }
            for (id, f) in ids[20..26].iter_mut().zip(faces.of_hex(hi)) {
                *id = face0 as u32 + f;
            }
            ids[26] = (hex0 + hi) as u32;
            for (child, slots) in out.iter_mut().zip(&template.child_slots) {
                *child = slots.map(|g| ids[g]);
            }
        });

    // Boundary quads: 4 per quad, child k of quad i at 4 i + k.
    let grid_of = |q: &[u32; 4]| -> Option<[u32; 9]> {
        let e = |i: usize, j: usize| edges.find(q[i], q[j]).map(|id| edge0 as u32 + id);
        Some([
            q[0],
            e(0, 1)?,
            q[1],
            e(3, 0)?,
            face0 as u32 + faces.find(*q)?,
            e(1, 2)?,
            q[3],
            e(2, 3)?,
            q[2],
        ])
    };
    let mut boundary_quads = vec![[0u32; 4]; 4 * mesh.boundary_quads.len()];
    let missing: Vec<usize> = boundary_quads
        .par_chunks_mut(4)
        .zip(mesh.boundary_quads.par_iter())
        .enumerate()
        .filter_map(|(qi, (out, q))| match grid_of(q) {
            Some(g) => {
                for (o, c) in out.iter_mut().zip(&QUAD_CHILDREN) {
                    *o = c.map(|i| g[i]);
                }
                None
            }
            None => Some(qi),
        })
        .collect();
    // Quads that are no hex face get their own new vertices, shared among them.
    let mut extra_edges: HashMap<(u32, u32), u32> = HashMap::new();
    let mut extra_faces: HashMap<[u32; 4], u32> = HashMap::new();
    for qi in missing {
        let q = &mesh.boundary_quads[qi];
        let mut e = |i: usize, j: usize| {
            let (a, b) = (q[i].min(q[j]), q[i].max(q[j]));
            if let Some(id) = edges.find(a, b) {
                return edge0 as u32 + id;
            }
            *extra_edges.entry((a, b)).or_insert_with(|| {
                positions.push((positions[a as usize] + positions[b as usize]) * 0.5);
                positions.len() as u32 - 1
            })
        };
        let (e01, e30, e12, e23) = (e(0, 1), e(3, 0), e(1, 2), e(2, 3));
        let mut key = *q;
        key.sort_unstable();
        let f = *extra_faces.entry(key).or_insert_with(|| {
            let c = q.iter().map(|&v| positions[v as usize]).sum::<DVec3>() * 0.25;
            positions.push(c);
            positions.len() as u32 - 1
        });
        let g = [q[0], e01, q[1], e30, f, e12, q[3], e23, q[2]];
        for (o, c) in boundary_quads[4 * qi..4 * qi + 4]
            .iter_mut()
            .zip(&QUAD_CHILDREN)
        {
            *o = c.map(|i| g[i]);
        }
    }
    let mut boundary_tags = Vec::with_capacity(4 * mesh.boundary_tags.len());
    for t in &mesh.boundary_tags {
        boundary_tags.extend_from_slice(&[*t; 4]);
    }
    Some(HexMesh {
        positions,
        hexes,
        boundary_quads,
        boundary_tags,
        caps: mesh.caps.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexmesh::{BoundaryTag, check_topology};
    use crate::quality::scaled_jacobian;

    fn unit_cube() -> HexMesh {
        let positions = CORNER
            .iter()
            .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64))
            .collect();
        let hexes = vec![[0, 1, 2, 3, 4, 5, 6, 7]];
        let boundary_quads = HEX_FACES.iter().map(|f| f.map(|i| i as u32)).collect();
        let mut boundary_tags = vec![BoundaryTag::Wall; 6];
        boundary_tags[0] = BoundaryTag::Cap(0);
        HexMesh {
            positions,
            hexes,
            boundary_quads,
            boundary_tags,
            caps: vec![7],
        }
    }

    #[test]
    fn template_is_the_octants_of_the_unit_cube() {
        let (nodes, children) = grid_template();
        // Grid nodes are classified by how many coordinates are mid (1).
        let kinds = nodes.iter().fold([0; 4], |mut n, k| {
            n[match k {
                Node::Corner(_) => 0,
                Node::Edge(_) => 1,
                Node::Face(_) => 2,
                Node::Centre => 3,
            }] += 1;
            n
        });
        assert_eq!(kinds, [8, 12, 6, 1]);
        // Each edge and face appears once.
        for e in 0..12 {
            assert_eq!(nodes.iter().filter(|n| **n == Node::Edge(e)).count(), 1);
        }
        for f in 0..6 {
            assert_eq!(nodes.iter().filter(|n| **n == Node::Face(f)).count(), 1);
        }
        // Children are unit-half cubes with SJ 1, child k holding parent corner k at node k.
        for (k, c) in children.iter().enumerate() {
            assert_eq!(nodes[c[k]], Node::Corner(k));
            let p = c.map(|g| DVec3::new((g % 3) as f64, (g / 3 % 3) as f64, (g / 9) as f64));
            assert!((scaled_jacobian(&p) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn one_cube_becomes_eight() {
        let m = subdivide(&unit_cube(), 1);
        assert_eq!(m.hexes.len(), 8);
        assert_eq!(m.positions.len(), 27);
        assert_eq!(m.boundary_quads.len(), 24);
        assert_eq!(
            m.boundary_tags
                .iter()
                .filter(|t| **t == BoundaryTag::Cap(0))
                .count(),
            4
        );
        let t = check_topology(&m);
        assert!(t.is_valid(), "{t:?}");
        assert_eq!((t.boundary_components, t.boundary_genus), (1, 0));
        for h in 0..8 {
            assert!((scaled_jacobian(&m.hex_points(h)) - 1.0).abs() < 1e-12);
        }
        // Level 0 is a copy; level 2 has 64 hexes and 125 vertices.
        assert_eq!(subdivide(&unit_cube(), 0), unit_cube());
        let m2 = subdivide(&unit_cube(), 2);
        assert_eq!((m2.hexes.len(), m2.positions.len()), (64, 125));
        assert!(check_topology(&m2).is_valid());
    }

    #[test]
    fn blocks_keep_volume_topology_and_orientation() {
        use crate::quality::scaled_jacobians;
        use crate::refine::testing::{block, enclosed_volume, hex_volume};
        let cube = block(2, 0.0);
        for levels in 1..=2 {
            let m = subdivide(&cube, levels);
            assert!((enclosed_volume(&m) - 1.0).abs() < 1e-12);
            let sum: f64 = (0..m.hexes.len()).map(|h| hex_volume(&m, h)).sum();
            assert!((sum - 1.0).abs() < 1e-12);
            assert!(
                scaled_jacobians(&m)
                    .iter()
                    .all(|&s| (s - 1.0).abs() < 1e-12)
            );
        }
        // A twisted block: children stay positive, topology valid.
        let twisted = block(2, 1.0);
        assert!(scaled_jacobians(&twisted).iter().all(|&s| s > 0.0));
        let m = subdivide(&twisted, 2);
        assert_eq!(m.hexes.len(), 8 * 64);
        assert!(check_topology(&m).is_valid());
        assert!(scaled_jacobians(&m).iter().all(|&s| s > 0.0));
        assert!((0..m.hexes.len()).all(|h| hex_volume(&m, h) > 0.0));
    }

    #[test]
    fn broken_meshes_do_not_panic() {
        // A hex referring past the positions, and a boundary quad that is no hex face.
        let mut m = unit_cube();
        m.positions.truncate(6);
        m.boundary_quads.push([0, 2, 5, 7]);
        m.boundary_tags.push(BoundaryTag::Wall);
        let s = subdivide(&m, 1);
        assert_eq!(s.hexes.len(), 8);
        assert_eq!(s.boundary_quads.len(), 28);
        assert_eq!(s.boundary_tags.len(), 28);
        assert!(s.positions[6].is_nan() && s.positions[7].is_nan());
        // The stray quad got 4 edge points and a centre of its own: 27 + 5.
        assert_eq!(s.positions.len(), 32);
        // Empty mesh.
        assert_eq!(subdivide(&HexMesh::default(), 3), HexMesh::default());
    }
}
