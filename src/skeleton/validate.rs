//! Skeleton validation (placeholder; being written).
use super::Skeleton;

/// Where an item came from in the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A 1-based line of a text file.
    Line(usize),
    /// A 0-based index in a JSON array.
    Index(usize),
}

/// A skeleton as read, before validation.
#[derive(Debug, Clone, Default)]
pub struct RawSkeleton {
    /// Positions.
    pub positions: Vec<[f64; 3]>,
}

/// Validates a raw skeleton.
pub fn validate(_raw: RawSkeleton) -> Result<(Skeleton, Vec<String>), super::read::SkeletonError> {
    Err(super::read::SkeletonError("not yet".into()))
}
