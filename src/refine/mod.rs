//! Refinement stages: global 1→8 subdivision, local 3-refinement, and one padding layer over
//! the boundary.
//!
//! Input: a conforming [`HexMesh`](crate::HexMesh) (typically the coarse mesh of
//! [`pipeline::mesh_skeleton`](crate::pipeline::mesh_skeleton)). Output: a new `HexMesh`, with
//! the same boundary topology (components, genus) and every boundary quad tagged.
//!
//! - [`subdivide`]: every hex into 8, `levels` times.
//! - [`pad`]: one layer of hexes over the boundary (wall, optionally caps), so that no hex has
//!   more than one face on the padded boundary; returns [`PadStats`].
//! - [`refine_locally`]: chosen hexes into 27, their face neighbours into conforming
//!   transitions of 16 ([`LocalRefineStats`]); [`trisect`]: every hex into 27.
//!
//! All are pure functions and deterministic; subdivision and padding run in parallel.

mod local;
mod numbering;
mod pad;
mod subdivide;

pub use local::{LocalRefineError, LocalRefineStats, refine_locally, trisect};
pub use pad::{MIN_FRACTION, PadOptions, PadStats, pad};
pub(crate) use subdivide::CORNER as HEX_CORNER_PARAMETRIC;
pub use subdivide::subdivide;

/// Hand-made meshes for the unit tests.
#[cfg(test)]
pub(crate) mod testing {
    use crate::hexmesh::{BoundaryTag, HEX_FACES, HexMesh};
    use glam::DVec3;

    /// An n × n × n block of unit-size/n hexes over [0, 1]³, each x-layer turned by
    /// `twist · x` radians about the x axis through the centre. Faces x = 0 and x = 1 are
    /// `Cap(0)` and `Cap(1)`, the rest is wall.
    pub(crate) fn block(n: u32, twist: f64) -> HexMesh {
        let id = |i: u32, j: u32, k: u32| i + (n + 1) * (j + (n + 1) * k);
        let mut positions = Vec::new();
        for k in 0..=n {
            for j in 0..=n {
                for i in 0..=n {
                    let x = i as f64 / n as f64;
                    let (y, z) = (j as f64 / n as f64 - 0.5, k as f64 / n as f64 - 0.5);
                    let (s, c) = (twist * x).sin_cos();
                    positions.push(DVec3::new(x, 0.5 + c * y - s * z, 0.5 + s * y + c * z));
                }
            }
        }
        let mut mesh = HexMesh {
            positions,
            caps: vec![0, 1],
            ..HexMesh::default()
        };
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let h = [
                        id(i, j, k),
                        id(i + 1, j, k),
                        id(i + 1, j + 1, k),
                        id(i, j + 1, k),
                        id(i, j, k + 1),
                        id(i + 1, j, k + 1),
                        id(i + 1, j + 1, k + 1),
                        id(i, j + 1, k + 1),
                    ];
                    // HEX_FACES: z-min, z-max, y-min, x-max, y-max, x-min.
                    let on = [k == 0, k + 1 == n, j == 0, i + 1 == n, j + 1 == n, i == 0];
                    let tags = [
                        BoundaryTag::Wall,
                        BoundaryTag::Wall,
                        BoundaryTag::Wall,
                        BoundaryTag::Cap(1),
                        BoundaryTag::Wall,
                        BoundaryTag::Cap(0),
                    ];
                    for f in 0..6 {
                        if on[f] {
                            mesh.boundary_quads.push(HEX_FACES[f].map(|c| h[c]));
                            mesh.boundary_tags.push(tags[f]);
                        }
                    }
                    mesh.hexes.push(h);
                }
            }
        }
        mesh
    }

    /// Volume enclosed by the boundary quads (each split into 4 triangles at its centroid).
    pub(crate) fn enclosed_volume(mesh: &HexMesh) -> f64 {
        quads_volume(&mesh.positions, &mesh.boundary_quads)
    }

    /// Volume of one hex, its faces split like [`enclosed_volume`]'s.
    pub(crate) fn hex_volume(mesh: &HexMesh, h: usize) -> f64 {
        let hex = mesh.hexes[h];
        let faces: Vec<[u32; 4]> = HEX_FACES.iter().map(|f| f.map(|i| hex[i])).collect();
        quads_volume(&mesh.positions, &faces)
    }

    /// For each hex, how many of its faces are boundary quads whose tag passes `filter`.
    pub(crate) fn faces_on(mesh: &HexMesh, filter: impl Fn(BoundaryTag) -> bool) -> Vec<usize> {
        let key = |q: [u32; 4]| {
            let mut k = q;
            k.sort_unstable();
            k
        };
        let on: std::collections::HashSet<[u32; 4]> = mesh
            .boundary_quads
            .iter()
            .zip(&mesh.boundary_tags)
            .filter(|(_, t)| filter(**t))
            .map(|(q, _)| key(*q))
            .collect();
        mesh.hexes
            .iter()
            .map(|h| {
                HEX_FACES
                    .iter()
                    .filter(|f| on.contains(&key(f.map(|i| h[i]))))
                    .count()
            })
            .collect()
    }

    fn quads_volume(p: &[DVec3], quads: &[[u32; 4]]) -> f64 {
        quads
            .iter()
            .map(|q| {
                let c = q.iter().map(|&v| p[v as usize]).sum::<DVec3>() * 0.25;
                (0..4)
                    .map(|k| {
                        let (a, b) = (p[q[k] as usize], p[q[(k + 1) % 4] as usize]);
                        c.dot(a.cross(b)) / 6.0
                    })
                    .sum::<f64>()
            })
            .sum()
    }
}
