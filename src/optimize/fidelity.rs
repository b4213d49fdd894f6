//! The fidelity polish ([`OptimizeOptions::fit_farthest`](super::OptimizeOptions)): after the
//! finish, the wall vertices of the quads farthest from the target slide on it to bring
//! those quads nearer — a pattern search on the largest distance around each vertex, under
//! a quality floor.
//!
//! The finish judges hexes by their angles only, so it leaves the wall's vertices wherever
//! their hexes are best shaped; where a surface bulges over quads much longer than its radius
//! of curvature (santa.off's belly), their middles cut under it. A quad's distance here is
//! the larger of two one-sided ones: the farthest of its nine inner bilinear points
//! (u, v ∈ {¼, ½, ¾}) from the target, and the farthest of the target's coverage samples
//! whose nearest wall quad it is, from the quad (its four triangles round the bilinear
//! centre) — so that a move which brings the wall nearer does not leave the surface
//! uncovered beside it.

use super::{
    AXES, Adjacency, Freedom, Move, Settled, apply, keeps_shape, live_min, over_classes,
    pattern_search, qualities_at,
};
use crate::csr::csr;
use crate::fit::{Target, bilinear, boundary_trimesh};
use crate::hexmesh::HexMesh;
use glam::DVec3;
use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
use parry3d_f64::shape::{TriMesh, Triangle};
use rayon::prelude::*;

/// Rounds of the polish: each tries the vertices of the quads within [`FARTHEST_SHARE`] of the
/// farthest, and measures again the quads whose vertices moved; it stops early when none did.
const FIDELITY_ROUNDS: usize = 20;

/// The quads a round works on: those at least this share of the farthest quad's distance.
const FARTHEST_SHARE: f64 = 0.7;

/// A move may lower a hex around the vertex to this scaled Jacobian (or to the mesh's
/// minimum, when that is higher), never below: santa.off's farthest quads need their
/// vertices to give up some shape (thirty-sixth session, the wall's side alone: 0.7 kept it
/// at 1.55 % of its diagonal, 0.5 brought it to 1.45 %).
const FIDELITY_FLOOR: f64 = 0.5;

/// Trial steps in mean edge lengths, longest first; the first length at which some axis
/// direction (in the target's tangent plane) lowers the local distance wins.
const STEPS: [f64; 3] = [0.3, 0.1, 0.03];

/// The bilinear inner points of a quad that the wall side measures.
const UV: [f64; 3] = [0.25, 0.5, 0.75];

/// The wall quads (all four vertices sliding), which quads each vertex has, and the target's
/// samples each quad is the nearest wall quad of.
struct Wall {
    quads: Vec<[u32; 4]>,
    /// Per vertex, its entries in `quads` (CSR).
    offsets: Vec<u32>,
    entries: Vec<u32>,
    /// Per wall quad, the coverage samples it is nearest to (CSR).
    sample_offsets: Vec<u32>,
    samples: Vec<DVec3>,
}

impl Wall {
    /// The wall of `mesh`, or `None` when no boundary quad slides.
    fn new(mesh: &HexMesh, freedom: &[Freedom], target: &dyn Target) -> Option<Wall> {
        let slides = |q: &[u32; 4]| q.iter().all(|&v| freedom[v as usize] == Freedom::Slide);
        // The wall's index in `quads` of each boundary quad, if it is one.
        let mut wall_index = vec![u32::MAX; mesh.boundary_quads.len()];
        let mut quads = Vec::new();
        for (i, q) in mesh.boundary_quads.iter().enumerate() {
            if slides(q) {
                wall_index[i] = quads.len() as u32;
                quads.push(*q);
            }
        }
        if quads.is_empty() {
            return None;
        }
        let (offsets, entries) = csr(
            mesh.positions.len(),
            quads
                .iter()
                .enumerate()
                .flat_map(|(i, q)| q.iter().map(move |&v| (v as usize, i as u32))),
        );
        // The boundary as triangles, two per boundary quad in its order, in a BVH.
        let boundary = boundary_trimesh(mesh);
        let nearest: Vec<Option<(usize, DVec3)>> =
            match TriMesh::new(boundary.positions, boundary.triangles) {
                Ok(boundary) => target
                    .coverage_samples()
                    .par_iter()
                    .map(|&(p, _)| {
                        let (_, (triangle, _)) =
                            boundary.project_local_point_and_get_location(p, false);
                        let quad = triangle as usize / 2;
                        let w = *wall_index.get(quad)?;
                        (w != u32::MAX).then_some((w as usize, p))
                    })
                    .collect(),
                _ => Vec::new(),
            };
        let (sample_offsets, samples) = csr(quads.len(), nearest.into_iter().flatten());
        Some(Wall {
            quads,
            offsets,
            entries,
            sample_offsets,
            samples,
        })
    }

    fn of(&self, v: usize) -> &[u32] {
        &self.entries[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    fn samples_of(&self, quad: usize) -> &[DVec3] {
        &self.samples[self.sample_offsets[quad] as usize..self.sample_offsets[quad + 1] as usize]
    }

    /// The distance of wall quad `i` with its corners at `p` (see the module documentation),
    /// or some distance at least `bound` once it is known to reach that far.
    fn distance(&self, i: usize, p: &[DVec3; 4], target: &dyn Target, bound: f64) -> f64 {
        // The corners lie on the target (or near it), so every inner point has it within
        // the quad's longest side: the search is pruned there.
        let reach = (0..4)
            .map(|k| p[k].distance(p[(k + 1) % 4]))
            .fold(0.0, f64::max);
        let mut far = 0.0f64;
        for &u in &UV {
            for &v in &UV {
                let x = bilinear(p, u, v);
                far = far.max((target.closest_point_near(x, reach) - x).length());
            }
            if far >= bound {
                return far;
            }
        }
        let samples = self.samples_of(i);
        if !samples.is_empty() {
            let centre = bilinear(p, 0.5, 0.5);
            let fan: [Triangle; 4] =
                std::array::from_fn(|k| Triangle::new(p[k], p[(k + 1) % 4], centre));
            for &s in samples {
                let d = fan
                    .iter()
                    .map(|t| t.distance_to_local_point(s, true))
                    .fold(f64::INFINITY, f64::min);
                far = far.max(d);
                if far >= bound {
                    return far;
                }
            }
        }
        far
    }

    /// The largest distance of the quads around vertex `v` with it at `y`, or some distance
    /// at least `bound` once one reaches that far.
    fn around(&self, mesh: &HexMesh, v: usize, y: DVec3, target: &dyn Target, bound: f64) -> f64 {
        let mut far = 0.0f64;
        for &i in self.of(v) {
            let p = self.quads[i as usize].map(|w| {
                if w as usize == v {
                    y
                } else {
                    mesh.positions[w as usize]
                }
            });
            far = far.max(self.distance(i as usize, &p, target, bound));
            if far >= bound {
                break;
            }
        }
        far
    }
}

/// The polish (module documentation) on the sliding vertices of `freedom`, with the live
/// qualities `q` following every move. Returns the number of moves.
#[allow(clippy::too_many_arguments)]
pub(super) fn fit_farthest(
    mesh: &mut HexMesh,
    adj: &Adjacency,
    q: &mut [f64],
    classes: &[Vec<u32>],
    freedom: &[Freedom],
    target: &dyn Target,
    max_stretch: f64,
    stop: &(dyn Fn() -> bool + Sync),
) -> usize {
    let Some(wall) = Wall::new(mesh, freedom, target) else {
        return 0;
    };
    let floor = q
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .max(FIDELITY_FLOOR);
    let measure = |mesh: &HexMesh, i: usize| {
        let p = wall.quads[i].map(|v| mesh.positions[v as usize]);
        wall.distance(i, &p, target, f64::INFINITY)
    };
    let mut distances: Vec<f64> = (0..wall.quads.len())
        .into_par_iter()
        .map(|i| measure(mesh, i))
        .collect();
    // A vertex whose try failed is not tried again until a vertex of its hexes moves: its
    // trials would see the same quads and hexes.
    let mut settled = Settled::new(mesh.positions.len());
    let mut moves = 0;
    for round in 0..FIDELITY_ROUNDS {
        if stop() {
            break;
        }
        let farthest = distances.iter().copied().fold(0.0, f64::max);
        let from = FARTHEST_SHARE * farthest;
        let mut moved = Vec::new();
        over_classes(
            mesh,
            q,
            classes,
            &mut settled,
            |mesh, live, settled, v| {
                let candidate = freedom[v] == Freedom::Slide
                    && !settled.is_settled(v as u32)
                    && wall.of(v).iter().any(|&i| distances[i as usize] >= from);
                candidate.then(|| nearer(mesh, adj, live, &wall, v, target, floor, max_stretch))
            },
            |mesh, q, settled, v, to| match to {
                Some(to) => {
                    apply(mesh, adj, q, v, to);
                    moved.push(v);
                }
                None => settled.settle(v, false),
            },
        );
        tracing::trace!(round, farthest, moved = moved.len(), "fidelity round");
        if moved.is_empty() {
            break;
        }
        moves += moved.len();
        let mut touched = vec![false; wall.quads.len()];
        for &v in &moved {
            for &i in wall.of(v as usize) {
                touched[i as usize] = true;
            }
            settled.unsettle_around(mesh, adj, v);
        }
        let mesh_now: &HexMesh = mesh;
        distances
            .par_iter_mut()
            .zip(&touched)
            .enumerate()
            .filter(|(_, (_, t))| **t)
            .for_each(|(i, (d, _))| *d = measure(mesh_now, i));
    }
    moves
}

/// The best trial move of vertex `v` at the first step length that lowers the largest
/// distance of its quads, keeping its hexes at min(their vertex's old minimum, `floor`) and
/// within the stretch guard.
#[allow(clippy::too_many_arguments)]
fn nearer(
    mesh: &HexMesh,
    adj: &Adjacency,
    q: &[f64],
    wall: &Wall,
    v: usize,
    target: &dyn Target,
    floor: f64,
    max_stretch: f64,
) -> Option<Move> {
    let x = mesh.positions[v];
    let keep = live_min(adj, v, q).min(floor);
    let start = wall.around(mesh, v, x, target, f64::INFINITY);
    pattern_search(
        mesh,
        adj,
        v,
        Freedom::Slide,
        Some(target),
        &AXES,
        &STEPS,
        start,
        |y, best, after| {
            // The distance first: most trials do not come nearer, and it stops at `best`.
            let far = wall.around(mesh, v, y, target, best);
            (far < best
                && qualities_at(mesh, adj, v, y, after) >= keep
                && keeps_shape(mesh, adj, v, x, y, max_stretch))
            .then_some(far)
        },
    )
}
