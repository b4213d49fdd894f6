//! The integration tests, one binary.

mod util;

/// End-to-end coarse meshing: topology, counts, quality.
mod pipeline;
