//! The local refinement's choice of hexes: which branches its rules pick, and which of their
//! hexes to split so that the transitions have room (the split itself is
//! [`refine_locally`]).

use super::{MeshOptions, PipelineError};
use crate::hexmesh::HexMesh;
use crate::refine::{LocalRefineStats, refine_locally};
use crate::skeleton::{Branch, Skeleton, branches};
use glam::DVec3;

/// Which branches the local refinement splits 3 × 3 × 3 (the union of both rules). A branch
/// keeps three layers of hexes whole next to each junction (one and a half skeleton edges at
/// one subdivision level), the last of which become the transitions to the rest of the mesh:
/// a branch shorter than that is not refined. At an extremity the refinement reaches the
/// cap.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalRefinementOptions {
    /// Branches of the input skeleton (for a surface, of the extracted one) to refine:
    /// maximal paths between vertices of degree ≠ 2, numbered as [`branches`] walks them
    /// (from each such vertex in vertex order, along its edges in order; then the cycles).
    /// Default value: none.
    pub branches: Vec<u32>,
    /// Refine every branch whose hexes would be wider than this: its mean radius over
    /// 2^`subdivision_levels` (a section of radius r has 4 hexes about r wide before
    /// subdivision). 0 switches the rule off. Default value: 0.
    pub max_hex_size: f64,
}

impl LocalRefinementOptions {
    /// No local refinement.
    pub const NONE: LocalRefinementOptions = LocalRefinementOptions {
        branches: Vec::new(),
        max_hex_size: 0.0,
    };

    /// Whether any rule is on.
    pub fn any(&self) -> bool {
        !self.branches.is_empty() || self.max_hex_size > 0.0
    }
}

impl Default for LocalRefinementOptions {
    fn default() -> Self {
        Self::NONE
    }
}

/// What the local refinement did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocalRefinementReport {
    /// Branches of the resampled skeleton chosen for refinement (one too short to leave
    /// room for its transitions keeps its hexes whole).
    pub branches: usize,
    /// Hexes split, transitions made, hexes after.
    #[serde(flatten)]
    pub stats: LocalRefineStats,
}

/// The local refinement stage: the chosen branches' hexes split, or None when no hex is to
/// be (no branch chosen, or none long enough).
pub(super) fn refine_branches(
    mesh: &HexMesh,
    input: &Skeleton,
    skeleton: &Skeleton,
    branch_list: &[Branch],
    opts: &MeshOptions,
) -> Result<Option<(HexMesh, LocalRefinementReport)>, PipelineError> {
    let chosen = chosen_branches(input, skeleton, branch_list, opts)?;
    let selected = branch_interiors(mesh, skeleton, branch_list, &chosen, opts);
    if !selected.iter().any(|&s| s) {
        return Ok(None);
    }
    let (refined, stats) = refine_locally(mesh, &selected)?;
    let report = LocalRefinementReport {
        branches: chosen.iter().filter(|&&c| c).count(),
        stats,
    };
    Ok(Some((refined, report)))
}

/// The branches of `input` and which of them `indices` names, or the first index that names
/// none. The service checks a job's options with it before queueing the job.
pub fn named_branches(
    input: &Skeleton,
    indices: &[u32],
) -> Result<(Vec<Branch>, Vec<bool>), PipelineError> {
    let list = branches(input);
    let mut wanted = vec![false; list.len()];
    for &index in indices {
        match wanted.get_mut(index as usize) {
            Some(w) => *w = true,
            None => {
                return Err(PipelineError::NoSuchBranch {
                    index,
                    count: list.len(),
                });
            }
        }
    }
    Ok((list, wanted))
}

/// Which branches of the resampled skeleton `local_refinement` picks: those wider than its
/// `max_hex_size`, and those lying on the input branches it names. A resampled branch lies on
/// the input branch nearest to the midpoint of its middle edge (resampling and junction
/// splitting keep branches on their input paths).
fn chosen_branches(
    input: &Skeleton,
    skeleton: &Skeleton,
    branch_list: &[Branch],
    opts: &MeshOptions,
) -> Result<Vec<bool>, PipelineError> {
    let rules = &opts.local_refinement;
    let scale = 2f64.powi(opts.subdivision_levels.min(30) as i32);
    let mut chosen: Vec<bool> = branch_list
        .iter()
        .map(|b| {
            let mean_radius = b
                .vertices
                .iter()
                .map(|&v| skeleton.radii[v as usize])
                .sum::<f64>()
                / b.vertices.len().max(1) as f64;
            rules.max_hex_size > 0.0 && mean_radius / scale > rules.max_hex_size
        })
        .collect();
    if rules.branches.is_empty() {
        return Ok(chosen);
    }
    let (input_branches, wanted) = named_branches(input, &rules.branches)?;
    // Every input edge, with its branch.
    let segments: Vec<(DVec3, DVec3, usize)> = input_branches
        .iter()
        .enumerate()
        .flat_map(|(bi, b)| {
            b.edges.iter().map(move |&e| {
                let [u, v] = input.edges[e as usize];
                (input.positions[u as usize], input.positions[v as usize], bi)
            })
        })
        .collect();
    for (c, b) in chosen.iter_mut().zip(branch_list) {
        let Some(&e) = b.edges.get(b.edges.len() / 2) else {
            continue;
        };
        let [u, v] = skeleton.edges[e as usize];
        let mid = (skeleton.positions[u as usize] + skeleton.positions[v as usize]) * 0.5;
        let nearest = segments
            .iter()
            .map(|&(a, z, bi)| (segment_distance(mid, a, z), bi))
            .min_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((_, bi)) = nearest {
            *c |= wanted[bi];
        }
    }
    Ok(chosen)
}

/// Distance from `p` to the segment [a, z].
fn segment_distance(p: DVec3, a: DVec3, z: DVec3) -> f64 {
    let d = z - a;
    let t = if d.length_squared() > 0.0 {
        ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).length()
}

/// Layers of whole hexes between a junction's own hexes and the transitions of a refined
/// branch, besides the layer that touches them. Transitions right at the junction left the
/// junction's hexes and theirs to share the strain (refined Y, star7, grid3x3, jack, tree:
/// minima 0.46–0.59); one layer away 0.60–0.66, two layers away 0.64–0.68, at the same means.
const JUNCTION_CLEARANCE: usize = 2;

/// The hexes to split for the chosen branches: the children (after subdivision) of their
/// edges' chunks, less those within [`JUNCTION_CLEARANCE`] + 1 layers of a hex of another
/// branch (chosen or not) or of a cube junction. Those stay whole, and the last of them
/// become the transitions; two chosen branches that meet at a junction share only whole
/// hexes there.
fn branch_interiors(
    mesh: &HexMesh,
    skeleton: &Skeleton,
    branch_list: &[Branch],
    chosen: &[bool],
    opts: &MeshOptions,
) -> Vec<bool> {
    const NONE: u32 = u32::MAX;
    let mut edge_branch = vec![NONE; skeleton.edges.len()];
    for (bi, b) in branch_list.iter().enumerate() {
        for &e in &b.edges {
            edge_branch[e as usize] = bi as u32;
        }
    }
    // Child k of hex h is hex 8 h + k at every level; the coarse mesh starts with 4 chunk
    // hexes per edge, then the cube junctions' hexes.
    let per_coarse = 8usize.saturating_pow(opts.subdivision_levels).max(1);
    let chunk_hexes = 4 * skeleton.edges.len();
    let owner: Vec<u32> = (0..mesh.hexes.len())
        .map(|h| {
            let coarse = h / per_coarse;
            if coarse < chunk_hexes {
                edge_branch[coarse / 4]
            } else {
                NONE
            }
        })
        .collect();
    // Vertices where hexes of two owners meet, then those of the next layers.
    let mut first = vec![None; mesh.positions.len()];
    let mut shared = vec![false; mesh.positions.len()];
    for (hex, &o) in mesh.hexes.iter().zip(&owner) {
        for &v in hex {
            match first[v as usize] {
                None => first[v as usize] = Some(o),
                Some(f) if f != o => shared[v as usize] = true,
                Some(_) => {}
            }
        }
    }
    for _ in 0..JUNCTION_CLEARANCE {
        let grown = shared.clone();
        for hex in &mesh.hexes {
            if hex.iter().any(|&v| grown[v as usize]) {
                for &v in hex {
                    shared[v as usize] = true;
                }
            }
        }
    }
    mesh.hexes
        .iter()
        .zip(&owner)
        .map(|(hex, &o)| {
            o != NONE && chosen[o as usize] && !hex.iter().any(|&v| shared[v as usize])
        })
        .collect()
}
