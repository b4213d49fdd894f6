//! Bounds on input magnitudes that every reader enforces.

/// The largest coordinate (or radius) magnitude an input may have: volumes and the scaled
/// Jacobian cube lengths, which overflows past about 5.6e102 (a mutated PLY with coordinates of
/// 3e231 gave a tetrahedron whose volume was NaN).
pub const MAX_COORDINATE: f64 = 1e100;
