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
