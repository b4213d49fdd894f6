//! The hex mesh: its data type, the construction of chunks glued through connection surfaces,
//! and topology queries (faces, boundary, validation).

mod build;
mod topology;

pub use build::{BuildStats, build_hex_mesh};
pub use topology::{HEX_EDGES, HEX_FACES, TopologyReport, boundary_faces, check_topology};

use glam::DVec3;

/// Tag of a boundary quad: the lateral wall, or the cap of one skeleton extremity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum BoundaryTag {
    /// The lateral surface of the tubes.
    Wall,
    /// The cap at a skeleton extremity; the value is the index into [`HexMesh::caps`].
    Cap(u32),
}

impl BoundaryTag {
    /// A positive integer id for file formats: 1 for the wall, 2 + i for cap i.
    pub fn id(self) -> u32 {
        match self {
            BoundaryTag::Wall => 1,
            BoundaryTag::Cap(i) => 2 + i,
        }
    }

    /// A name for file formats: `wall` or `cap_<i>`.
    pub fn name(self) -> String {
        match self {
            BoundaryTag::Wall => "wall".to_string(),
            BoundaryTag::Cap(i) => format!("cap_{i}"),
        }
    }
}

/// A pure hexahedral mesh with tagged boundary quads.
///
/// Hexes use the VTK_HEXAHEDRON node order: nodes 0–3 one face, 4–7 the opposite one, node
/// i + 4 joined to node i, (0, 1, 2, 3) counter-clockwise seen from the (4, 5, 6, 7) side.
/// Boundary quads are oriented with their normal pointing out of the mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HexMesh {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Hexahedra, 8 vertex indices each, VTK order.
    pub hexes: Vec<[u32; 8]>,
    /// Boundary quads, outward oriented.
    pub boundary_quads: Vec<[u32; 4]>,
    /// Tag of each boundary quad (parallel to `boundary_quads`).
    pub boundary_tags: Vec<BoundaryTag>,
    /// For each cap tag `Cap(i)`, the skeleton vertex (extremity) it closes.
    pub caps: Vec<u32>,
}

impl HexMesh {
    /// Number of hexes.
    pub fn hex_count(&self) -> usize {
        self.hexes.len()
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// The 8 corner positions of hex `h`.
    pub fn hex_points(&self, h: usize) -> [DVec3; 8] {
        self.hexes[h].map(|v| self.positions[v as usize])
    }
}

/// Two unit cubes side by side along x, sharing the face x = 1 (face 3 of the first hex,
/// face 5 of the second): vertex `x + 3 (y + 2 z)` at (x, y, z), no boundary quads. A test
/// fixture.
#[cfg(test)]
pub(crate) fn two_cubes() -> HexMesh {
    let mut positions = Vec::new();
    for z in 0..2 {
        for y in 0..2 {
            for x in 0..3 {
                positions.push(glam::DVec3::new(x as f64, y as f64, z as f64));
            }
        }
    }
    let id = |x: u32, y: u32, z: u32| x + 3 * (y + 2 * z);
    let hex = |x: u32| {
        [
            id(x, 0, 0),
            id(x + 1, 0, 0),
            id(x + 1, 1, 0),
            id(x, 1, 0),
            id(x, 0, 1),
            id(x + 1, 0, 1),
            id(x + 1, 1, 1),
            id(x, 1, 1),
        ]
    };
    HexMesh {
        positions,
        hexes: vec![hex(0), hex(1)],
        ..HexMesh::default()
    }
}
