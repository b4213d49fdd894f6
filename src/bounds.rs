//! Axis-aligned bounding boxes of point sets.

use glam::DVec3;

/// The componentwise smallest and largest of `points`, or None when there are none.
pub(crate) fn bounding_box(points: &[DVec3]) -> Option<(DVec3, DVec3)> {
    let (&first, rest) = points.split_first()?;
    Some(
        rest.iter()
            .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
    )
}

/// The length of the diagonal of `points`' bounding box (0 when there are none).
pub(crate) fn bbox_diagonal(points: &[DVec3]) -> f64 {
    bounding_box(points).map_or(0.0, |(lo, hi)| (hi - lo).length())
}
