//! Chunks and gluing (placeholder).
/// Build statistics.
#[derive(Debug, Clone, Default)]
pub struct BuildStats;
/// Builds.
pub fn build_hex_mesh() {}
