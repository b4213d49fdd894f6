//! The integration tests, one binary.

mod util;

/// End-to-end coarse meshing: topology, counts, quality.
mod pipeline;

/// Mesh writers: every format written and read back (vtkio or independent parsers).
mod formats;
