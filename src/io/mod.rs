//! Mesh writers: VTU (default), legacy VTK 4.2, Gmsh MSH 4.1 / 2.2, MEDIT `.mesh`, Abaqus `.inp`.
//!
//! Input: a [`HexMesh`](crate::hexmesh::HexMesh) and its per-hex scaled Jacobian. Output: bytes
//! in the chosen format. Coordinates are written with Rust's shortest round-trip formatting.
