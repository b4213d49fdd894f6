//! # tubehex
//!
//! Pure hexahedral meshes of tubular shapes from their curve skeleton, after Viville, Kraemer and
//! Bechmann, *Hexahedral Mesh Generation for Tubular Shapes using Skeletons and Connection
//! Surfaces* (GRAPP 2021).
//!
//! The pipeline is data flowing through stages, each a function from plain data to plain data:
//!
//! ```text
//! bytes ──skeleton::read──▶ Skeleton ──skeleton::resample──▶ Skeleton
//!       ──connection::build_connection_surfaces──▶ Vec<Junction>   (one per skeleton vertex)
//!       ──frames::compute_frames──▶ Vec<Frame>                      (joints and extremities)
//!       ──hexmesh::build_hex_mesh──▶ HexMesh ──quality::scaled_jacobians──▶ QualityReport
//!       ──io::write_mesh──▶ bytes
//! ```
//!
//! Dependencies run `pipeline → stages → core types`, never back; the mesher knows nothing of
//! HTTP or the command line.
#![warn(missing_docs)]
// Index loops mirror the formulas of the geometry code; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

pub mod allocator;
mod bounds;
pub mod connection;
mod csr;
mod eigen;
pub mod extract;
pub mod fit;
pub mod frames;
pub mod hexmesh;
pub mod io;
mod kdtree;
mod lanes;
pub mod limits;
pub mod optimize;
pub mod pipeline;
pub mod pose;
pub mod quality;
mod random;
pub mod refine;
pub mod service;
pub mod skeleton;
pub mod surface;
mod text;

pub use hexmesh::HexMesh;
pub use skeleton::Skeleton;
