//! The integration tests, one binary, one module per area.

mod util;

/// End-to-end coarse meshing: topology, counts, quality.
mod pipeline;

/// Mesh writers: every format written and read back (vtkio or independent parsers).
mod formats;

/// Skeleton readers and validation: shared data, self-made data, bad inputs, fuzzing.
mod readers;

/// Surface readers and validation: every format self-made, bad inputs, shared surfaces, fuzzing.
mod surfaces;

/// Surface jobs on the shared surfaces: extraction, fit, distances.
mod surface_jobs;

/// The command line: exit codes, one-line errors, output files.
mod cli;

/// Refinement: subdivision and padding on hand-made blocks and coarse pipeline meshes.
mod refine;

/// The default pipeline: inversion-free, on the tube, quality floors where reached.
mod quality;

/// Resolution: aspect ratio along a tapering tube, branches refined locally.
mod adaptive;

/// The HTTP service: a real server on an ephemeral port driven by reqwest, oneshot router calls.
mod api;

/// Packaging: Dockerfile, Kubernetes manifests and compose file agree with the service.
mod deploy;
