//! Resampling (placeholder).
/// Resampling options.
#[derive(Debug, Clone)]
pub struct ResampleOptions;
/// Resamples.
pub fn resample(s: &super::Skeleton, _o: &ResampleOptions) -> super::Skeleton {
    s.clone()
}
