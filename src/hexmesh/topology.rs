//! Topology queries (placeholder).
/// The 6 faces of a hex, outward oriented, as local node indices.
pub const HEX_FACES: [[usize; 4]; 6] =
    [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]];
/// Topology report.
#[derive(Debug, Clone, Default)]
pub struct TopologyReport;
/// Boundary faces.
pub fn boundary_faces() {}
/// Checks topology.
pub fn check_topology() {}
