//! Branch decomposition (placeholder).
/// A branch.
#[derive(Debug, Clone)]
pub struct Branch;
/// Branches of a skeleton.
pub fn branches(_s: &super::Skeleton) -> Vec<Branch> {
    Vec::new()
}
