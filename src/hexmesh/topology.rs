//! Topology queries on a [`HexMesh`]: faces, the boundary, and the invariants of a valid mesh
//! (every interior face shared by exactly two hexes, a closed 2-manifold boundary, its genus).

use super::HexMesh;
use std::collections::HashMap;

/// The 12 edges of a hex as local node pairs (VTK order).
pub const HEX_EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [1, 2],
    [2, 3],
    [3, 0],
    [4, 5],
    [5, 6],
    [6, 7],
    [7, 4],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

/// The 6 faces of a hex, outward oriented, as local node indices (VTK order).
pub const HEX_FACES: [[usize; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

fn face_key(q: [u32; 4]) -> [u32; 4] {
    let mut k = q;
    k.sort_unstable();
    k
}

/// Every distinct hex face (keyed by its sorted vertices): how many hexes use it, and its
/// vertices as the first of them orients it (outward).
fn face_counts(mesh: &HexMesh) -> HashMap<[u32; 4], (u32, [u32; 4])> {
    let mut count: HashMap<[u32; 4], (u32, [u32; 4])> =
        HashMap::with_capacity(mesh.hexes.len() * 4);
    for h in &mesh.hexes {
        for f in &HEX_FACES {
            let q = f.map(|i| h[i]);
            count
                .entry(face_key(q))
                .and_modify(|e| e.0 += 1)
                .or_insert((1, q));
        }
    }
    count
}

/// Faces used by exactly one hex, outward oriented, found from the hexes alone, in the order
/// of their hexes and of each hex's faces ([`HEX_FACES`]): the same mesh gives the same list
/// (a hash map's own order changes with every map).
pub fn boundary_faces(mesh: &HexMesh) -> Vec<[u32; 4]> {
    let counts = face_counts(mesh);
    mesh.hexes
        .iter()
        .flat_map(|h| HEX_FACES.iter().map(move |f| f.map(|i| h[i])))
        .filter(|&q| counts.get(&face_key(q)).is_some_and(|e| e.0 == 1))
        .collect()
}

/// What [`check_topology`] found.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct TopologyReport {
    /// Faces shared by two hexes.
    pub interior_faces: usize,
    /// Faces of one hex only.
    pub boundary_faces: usize,
    /// Faces shared by more than two hexes (must be 0).
    pub overshared_faces: usize,
    /// Hexes with a repeated vertex (must be 0).
    pub degenerate_hexes: usize,
    /// Boundary edges not shared by exactly two boundary faces (must be 0).
    pub non_manifold_boundary_edges: usize,
    /// Boundary edges whose two faces run them the same way (must be 0: boundary orientable
    /// and consistently oriented).
    pub misoriented_boundary_edges: usize,
    /// Connected components of the boundary surface.
    pub boundary_components: usize,
    /// Euler characteristic V − E + F of the boundary surface.
    pub boundary_euler: i64,
    /// Total genus of the boundary: (2 · components − χ) / 2.
    pub boundary_genus: i64,
    /// Mesh vertices used by no hex (must be 0).
    pub unused_vertices: usize,
    /// Stored boundary quads that are not boundary faces of the hexes, or missing ones.
    pub boundary_list_mismatches: usize,
}

impl TopologyReport {
    /// Whether every invariant holds.
    pub fn is_valid(&self) -> bool {
        self.overshared_faces == 0
            && self.degenerate_hexes == 0
            && self.non_manifold_boundary_edges == 0
            && self.misoriented_boundary_edges == 0
            && self.unused_vertices == 0
            && self.boundary_list_mismatches == 0
    }
}

/// Checks the topological invariants of a mesh (see [`TopologyReport`]).
pub fn check_topology(mesh: &HexMesh) -> TopologyReport {
    let mut report = TopologyReport::default();
    let mut used = vec![false; mesh.positions.len()];
    for h in &mesh.hexes {
        let mut s = *h;
        s.sort_unstable();
        if s.windows(2).any(|w| w[0] == w[1]) {
            report.degenerate_hexes += 1;
        }
        for &v in h {
            if let Some(u) = used.get_mut(v as usize) {
                *u = true;
            }
        }
    }
    let count = face_counts(mesh);
    report.unused_vertices = used.iter().filter(|u| !**u).count();
    let mut boundary = Vec::new();
    for (n, q) in count.values() {
        match n {
            1 => boundary.push(*q),
            2 => report.interior_faces += 1,
            _ => report.overshared_faces += 1,
        }
    }
    report.boundary_faces = boundary.len();
    // The stored, tagged boundary list must be exactly the boundary, same orientation.
    let mut stored: HashMap<[u32; 4], [u32; 4]> = mesh
        .boundary_quads
        .iter()
        .map(|q| (face_key(*q), *q))
        .collect();
    for q in &boundary {
        match stored.remove(&face_key(*q)) {
            Some(s) if same_cycle(s, *q) => {}
            _ => report.boundary_list_mismatches += 1,
        }
    }
    report.boundary_list_mismatches += stored.len();
    // Boundary edges: each undirected edge in two faces, once in each direction.
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::new(); // (forward, backward)
    let mut bverts: HashMap<u32, u32> = HashMap::new();
    for q in &boundary {
        for k in 0..4 {
            let (a, b) = (q[k], q[(k + 1) % 4]);
            let e = edges.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                e.0 += 1
            } else {
                e.1 += 1
            }
            let next = bverts.len() as u32;
            bverts.entry(a).or_insert(next);
        }
    }
    for &(f, b) in edges.values() {
        if f + b != 2 {
            report.non_manifold_boundary_edges += 1;
        } else if f != 1 {
            report.misoriented_boundary_edges += 1;
        }
    }
    // Components by union-find over boundary vertices.
    let mut parent: Vec<u32> = (0..bverts.len() as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut components = bverts.len();
    for &(a, b) in edges.keys() {
        let (ra, rb) = (find(&mut parent, bverts[&a]), find(&mut parent, bverts[&b]));
        if ra != rb {
            parent[ra as usize] = rb;
            components -= 1;
        }
    }
    report.boundary_components = components;
    report.boundary_euler = bverts.len() as i64 - edges.len() as i64 + boundary.len() as i64;
    report.boundary_genus = (2 * components as i64 - report.boundary_euler) / 2;
    report
}

fn same_cycle(a: [u32; 4], b: [u32; 4]) -> bool {
    (0..4).any(|s| (0..4).all(|k| a[k] == b[(k + s) % 4]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexmesh::two_cubes;

    #[test]
    fn boundary_faces_come_in_the_hexes_order_every_time() {
        let mesh = two_cubes();
        let faces = boundary_faces(&mesh);
        assert_eq!(faces.len(), 10);
        // Each call builds a new hash map (with new random keys): the list stays the same.
        for _ in 0..8 {
            assert_eq!(boundary_faces(&mesh), faces);
        }
        // The first hex's faces but the shared one (x = 1, its face 3), then the second's but
        // its face 5 (x = 1 again).
        let expected: Vec<[u32; 4]> = [(0, [0, 1, 2, 4, 5]), (1, [0, 1, 2, 3, 4])]
            .iter()
            .flat_map(|&(h, fs)| fs.map(|f| HEX_FACES[f].map(|i| mesh.hexes[h][i])))
            .collect();
        assert_eq!(faces, expected);
    }
}
