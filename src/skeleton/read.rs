//! Skeleton readers (placeholder; being written).
use super::Skeleton;
use std::path::Path;

/// Options for reading a skeleton.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Radius given to vertices whose file has none.
    pub default_radius: Option<f64>,
}

/// A supported skeleton file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkeletonFormat {
    /// JSON `{"vertices", "radii", "edges"}`.
    Json,
    /// Livesu 2012 `.skel`.
    Skel,
    /// CGoGN `.cg` / `.cgr`.
    Cg,
    /// PySkelton `.graph`.
    Graph,
}

/// An error while reading or validating a skeleton.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SkeletonError(pub String);

/// Parses a skeleton from bytes.
pub fn parse_skeleton(
    _bytes: &[u8],
    _format: SkeletonFormat,
    _opts: &ReadOptions,
) -> Result<(Skeleton, Vec<String>), SkeletonError> {
    Err(SkeletonError("not yet".into()))
}

/// Reads a skeleton file, format chosen by extension.
pub fn read_skeleton(
    _path: &Path,
    _opts: &ReadOptions,
) -> Result<(Skeleton, Vec<String>), SkeletonError> {
    Err(SkeletonError("not yet".into()))
}
