//! Junction splitting: a branching point of high degree becomes a small cluster of
//! lower-degree branching points.
//!
//! Input: a validated [`Skeleton`]. Output: a skeleton where every branching point with at
//! least [`SplitOptions::min_degree`] branches, and every tight one of degree 3 or 4 (two
//! branches closer than [`SplitOptions::tight_angle_deg_degree_3`] or
//! [`SplitOptions::tight_angle_deg`]), is replaced — when a valid split exists — by a *hub*
//! (the original vertex) joined by short internal edges to 2–6 *sub-centres*, each carrying a
//! group of neighbouring branches. A sub-centre that is still tight is split again in the
//! next pass (at most [`MAX_PASSES`]).
//!
//! Why: in the paper's construction all 4·d chunk hexes of a degree-d branching point share
//! its centre vertex, so their corners' solid angles average 4π/(4d) and the scaled Jacobian is
//! capped near 0.57 at d = 8 and 0.42 at d = 12 — no optimizer can beat that connectivity.
//! After the split the hub has degree k ≤ 6 and each sub-centre at most 7 (its group and the
//! internal edge), and tight branches that leave the same point end up at different points:
//! two branches 12° apart overlap for 9.5 radii, and moved to a sub-centre 5 radii out they
//! leave it 24° apart.
//!
//! The branches are grouped by a balanced spherical k-means of their directions (groups of
//! about 2, of about 3, or the closest two together and every other branch alone); the
//! sub-centre of a group sits `offset × r` from the hub along the group's mean direction,
//! and each branch is re-attached at its first vertex beyond `(offset + reach) × r` (the
//! vertices before it are dropped: they must lie inside the new tube, so every input vertex
//! stays inside the mesh). Several offsets, group sizes and reaches are tried; the one whose
//! junctions (hub and sub-centres) have the largest smallest angle between their branches is
//! kept. The shape changes within about `(offset + reach) × r` of the junction: the blob where
//! the branches meet becomes a cluster of smaller junctions.

use super::{Skeleton, branches};
use glam::DVec3;
use rayon::prelude::*;

/// Options of [`split_junctions`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitOptions {
    /// Branching points with at least this many branches are split; 0 switches splitting
    /// off. Default value: 5.
    pub min_degree: usize,
    /// Degree-4 branching points are split too when two of their branches are closer than
    /// this angle (degrees). Default value: 30.
    pub tight_angle_deg: f64,
    /// Degree-3 branching points are split (the two close branches moved out to a
    /// sub-centre of their own) when two of their branches are closer than this angle
    /// (degrees). Default value: 24: since the untangling keeps its vertices on a leash,
    /// 21° raised the thin trees (tree2.cgr 0.172 → 0.432, tree4.cgr 0.505 → 0.738; summed
    /// minima over the 55 skeleton inputs 35.48 → 36.24, over nine thin trees under two rigid
    /// motions 6.61 → 7.59) with no inverted hex; 20° gained less (35.75) and 24° left
    /// tree6.cgr an inverted hex then. Since the reader drops the terminal branches beside a
    /// neighbour, 24° (twentieth session): tree1.cgr's 20°–24° pairs split, its mean 0.892 →
    /// 0.907, and tree5.cgr's 22.4° pair, whose crotch had 29 boundary faces inside other
    /// hexes (none now; 0.186 → 0.317); tree3.cgr 0.562 → 0.607, but tree6.cgr 0.174 →
    /// 0.072; 27° lifted tree1.cgr to 0.400 and tree2.cgr to 0.547 but dropped tree3.cgr to
    /// 0.380.
    pub tight_angle_deg_degree_3: f64,
    /// Degree-4 branching points that no template fits (neither the cube nor the orange
    /// slice: the tetrahedral 4-way of inter4.cgr) are split into two of degree 3 when all
    /// their branches are at least this far apart (degrees; above 180: never). Such a point
    /// would get the sphere partition, whose 16 corners at the centre cap the scaled Jacobian
    /// near 0.85, against 0.94 for degree 3 (inter4.cgr's mean 0.875 → 0.924). Closer
    /// branches are left alone: on the thin trees (31°–65°) the sub-centres crowd the
    /// neighbouring tubes (tree2.cgr's minimum 0.22 → 0.009). Default value: 70.
    pub wide_angle_deg_degree_4: f64,
}

impl SplitOptions {
    /// The defaults.
    pub const DEFAULT: SplitOptions = SplitOptions {
        min_degree: 5,
        tight_angle_deg: 30.0,
        tight_angle_deg_degree_3: 24.0,
        wide_angle_deg_degree_4: 70.0,
    };

    /// No splitting.
    pub const OFF: SplitOptions = SplitOptions {
        min_degree: 0,
        tight_angle_deg: 0.0,
        tight_angle_deg_degree_3: 0.0,
        wide_angle_deg_degree_4: f64::INFINITY,
    };
}

impl Default for SplitOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// How one branching point was split.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JunctionSplit {
    /// The pass that split it: 0 for the input's branching points, 1 or 2 for a sub-centre
    /// still too tight after the pass before.
    pub pass: usize,
    /// The branching point, as a vertex index of the skeleton of its pass (the input for
    /// pass 0).
    pub vertex: u32,
    /// Its position.
    pub position: [f64; 3],
    /// Its number of branches.
    pub degree: usize,
    /// Number of branches of each sub-centre's group.
    pub group_sizes: Vec<usize>,
    /// Distance from the hub to the sub-centres, in units of the branching point's radius.
    pub offset: f64,
    /// Smallest angle (degrees) between two branches at the branching point before the split.
    pub min_angle_before_deg: f64,
    /// Smallest angle (degrees) between two branches at any junction of the cluster.
    pub min_angle_after_deg: f64,
}

/// Candidate hub → sub-centre offsets, in radii, largest first: a smaller offset must beat a
/// larger one's angle by [`ANGLE_MARGIN_DEG`] (a short internal edge squeezes its chunk).
const OFFSETS: [f64; 4] = [5.0, 4.0, 3.0, 2.5];
/// See [`OFFSETS`].
const ANGLE_MARGIN_DEG: f64 = 2.0;
/// The offset tried only when none of [`OFFSETS`] gives a valid split (short arms, dense
/// skeletons): the internal edge is then barely longer than the two spheres it joins.
const FALLBACK_OFFSET: f64 = 2.0;
/// An arm with no vertex far enough out to be re-attached at (see [`best_candidate`]).
const NO_ATTACH: usize = usize::MAX;
/// Candidate distances beyond the sub-centre where a branch is re-attached, in radii.
const REACHES: [f64; 2] = [1.5, 3.0];
/// A dropped vertex must lie within this fraction of the local radius from the new tube's
/// axis: 0.9 keeps it at least 0.1 r inside the wall (on the wall, star7 kept a vertex
/// 0.01 r inside its mesh, and the optimizer can move a wall by more).
const MAX_DROPPED_OFFSET: f64 = 0.9;
/// Splitting passes at most: a sub-centre can still be tight (a 12° pair is 24° apart seen
/// from its sub-centre) and is split again.
const MAX_PASSES: usize = 3;
/// Branching points above this degree are left to the sphere partition: the candidate search
/// grows with the square of the degree, and six sub-centres of more than 11 branches each
/// would need splitting again.
const MAX_SPLIT_DEGREE: usize = 64;
/// At most this many k-means starts (evenly spread over the branches).
const MAX_SEEDS: usize = 16;
/// Most sub-centres per hub (the hub's degree).
const MAX_GROUPS: usize = 6;

/// A branch leaving the junction: its vertices outward up to the next vertex that is not a
/// joint (degree ≠ 2), that one included, and the edges before each of them.
struct Arm {
    chain: Vec<u32>,
    edges: Vec<u32>,
}

/// One way of splitting a junction.
struct Candidate {
    offset: f64,
    /// Per arm, the index in its chain of the vertex it is re-attached at.
    attach: Vec<usize>,
    /// Per arm, its group.
    group: Vec<usize>,
    centres: Vec<DVec3>,
    /// Per group, whether it is a single branch left attached at the hub, with no
    /// sub-centre (its centre is then the branch's first vertex).
    direct: Vec<bool>,
    score: f64,
}

/// Splits every branching point of degree ≥ `opts.min_degree`, the tight ones of degree 3
/// and 4, and the wide degree-4 ones `fits_template` rejects (see the module documentation
/// and [`SplitOptions::wide_angle_deg_degree_4`]), in up to `MAX_PASSES` passes; returns the
/// new skeleton and what was split. `fits_template` tells from a branching point's unit
/// branch directions whether a connection template fits it: the pipeline asks the connection
/// stage's own test, with its thresholds. Vertices that stay keep their order, the
/// sub-centres come last.
pub fn split_junctions(
    skeleton: &Skeleton,
    opts: &SplitOptions,
    fits_template: &(dyn Fn(&[DVec3]) -> bool + Sync),
) -> (Skeleton, Vec<JunctionSplit>) {
    split_junctions_at(skeleton, opts, &[], fits_template)
}

/// [`split_junctions`] with other options at some branching points: `overrides` holds
/// (input vertex, its options), sorted by vertex; a sub-centre split off such a point in a
/// later pass keeps its options. The pipeline's per-junction retry uses it to split each
/// branching point as the run that meshed it best did. With splitting off in `opts`
/// (`min_degree` below 3) nothing is split, overrides or not.
pub fn split_junctions_at(
    skeleton: &Skeleton,
    opts: &SplitOptions,
    overrides: &[(u32, SplitOptions)],
    fits_template: &(dyn Fn(&[DVec3]) -> bool + Sync),
) -> (Skeleton, Vec<JunctionSplit>) {
    if opts.min_degree < 3 {
        return (skeleton.clone(), Vec::new());
    }
    let override_of = |origin: u32| {
        overrides
            .binary_search_by_key(&origin, |&(v, _)| v)
            .ok()
            .map(|i| &overrides[i].1)
    };
    let origin: Vec<u32> = (0..skeleton.positions.len() as u32).collect();
    let (mut out, mut origin, mut all) =
        split_pass(skeleton, &origin, opts, &override_of, fits_template, 0);
    for pass in 1..MAX_PASSES {
        let (next, next_origin, more) =
            split_pass(&out, &origin, opts, &override_of, fits_template, pass);
        if more.is_empty() {
            break;
        }
        out = next;
        origin = next_origin;
        all.extend(more);
    }
    (out, all)
}

/// One pass of [`split_junctions`].
/// `origin` gives each vertex's input vertex (a sub-centre's is its hub's), `override_of`
/// the options there if not `base`; the new skeleton's origins are returned with it.
fn split_pass<'o>(
    skeleton: &Skeleton,
    origin: &[u32],
    base: &SplitOptions,
    override_of: &(dyn Fn(u32) -> Option<&'o SplitOptions> + Sync),
    fits_template: &(dyn Fn(&[DVec3]) -> bool + Sync),
    pass: usize,
) -> (Skeleton, Vec<u32>, Vec<JunctionSplit>) {
    let incident = skeleton.incident_edges();
    let n = skeleton.positions.len();
    let other = |e: u32, v: u32| {
        let [a, b] = skeleton.edges[e as usize];
        if a == v { b } else { a }
    };
    // Candidates, and whether only an override makes them one.
    let mut candidates: Vec<(u32, bool)> = (0..n as u32)
        .into_par_iter()
        .with_min_len(4096)
        .filter_map(|v| {
            let d = incident[v as usize].len();
            if !(3..=MAX_SPLIT_DEGREE).contains(&d) {
                return None;
            }
            let x = skeleton.positions[v as usize];
            let dirs: Vec<DVec3> = incident[v as usize]
                .iter()
                .map(|&e| (skeleton.positions[other(e, v) as usize] - x).normalize_or_zero())
                .collect();
            let angle = min_angle_between(&dirs);
            let wanted = |opts: &SplitOptions| {
                d >= opts.min_degree
                    || match d {
                        3 => angle < opts.tight_angle_deg_degree_3,
                        4 => {
                            angle < opts.tight_angle_deg
                                || (angle >= opts.wide_angle_deg_degree_4 && !fits_template(&dirs))
                        }
                        _ => angle < opts.tight_angle_deg,
                    }
            };
            let own = override_of(origin[v as usize]);
            if !wanted(own.unwrap_or(base)) {
                return None;
            }
            Some((v, own.is_some() && !wanted(base)))
        })
        .collect();
    if candidates.is_empty() {
        // Most skeletons: no branch decomposition needed.
        return (skeleton.clone(), origin.to_vec(), Vec::new());
    }
    // Highest degree first. A split locks the branches it re-attaches, so of two neighbours
    // only the first is split in this pass, and a point left for the next pass can be locked
    // again: the points only an override makes candidates come after the others, which are
    // then split as without overrides (tree6.cgr's 14.7° point stayed whole behind its 28.6°
    // neighbour, split by an override).
    candidates.sort_by_key(|&(v, extra)| (extra, std::cmp::Reverse(incident[v as usize].len()), v));
    let order: Vec<u32> = candidates.into_iter().map(|(v, _)| v).collect();
    // The branches leaving each candidate, outward, in the order of its incident edges.
    let mut is_candidate = vec![false; n];
    for &v in &order {
        is_candidate[v as usize] = true;
    }
    let mut arms_of: Vec<Vec<Arm>> = (0..n).map(|_| Vec::new()).collect();
    for b in branches(skeleton).into_iter().filter(|b| !b.closed) {
        let (first, last) = (b.vertices[0], b.vertices[b.vertices.len() - 1]);
        if is_candidate[last as usize] {
            arms_of[last as usize].push(Arm {
                chain: b.vertices.iter().rev().skip(1).copied().collect(),
                edges: b.edges.iter().rev().copied().collect(),
            });
        }
        if is_candidate[first as usize] {
            arms_of[first as usize].push(Arm {
                chain: b.vertices[1..].to_vec(),
                edges: b.edges,
            });
        }
    }
    for &v in &order {
        let at = &incident[v as usize];
        arms_of[v as usize].sort_by_key(|a| at.iter().position(|&e| e == a.edges[0]));
    }
    // Vertices a split removed or depends on: no other split may touch them.
    let mut locked = vec![false; n];
    let mut dropped = vec![false; n];
    let mut splits = Vec::new();
    let mut new_edges: Vec<[u32; 2]> = Vec::new();
    let mut removed_edges = vec![false; skeleton.edges.len()];
    let mut new_positions: Vec<(DVec3, f64, u32)> = Vec::new();
    for c in order {
        if locked[c as usize] {
            continue;
        }
        let arms = &arms_of[c as usize];
        // A branch that comes back to c (a cycle) or runs into another split is left alone.
        if arms
            .iter()
            .any(|a| a.chain.iter().any(|&v| v == c || locked[v as usize]))
        {
            continue;
        }
        let before = min_angle_at(
            skeleton.positions[c as usize],
            arms.iter().map(|a| skeleton.positions[a.chain[0] as usize]),
        );
        let Some(best) = best_candidate(skeleton, c, arms) else {
            continue;
        };
        if best.score < before.min(60.0) {
            continue;
        }
        // Apply it.
        locked[c as usize] = true;
        for (i, (arm, &attach)) in arms.iter().zip(&best.attach).enumerate() {
            if best.direct[best.group[i]] {
                // Left as it is: only its first vertex must not move under it.
                locked[arm.chain[0] as usize] = true;
                continue;
            }
            for &v in &arm.chain[..attach] {
                dropped[v as usize] = true;
                locked[v as usize] = true;
            }
            locked[arm.chain[attach] as usize] = true;
            for &e in &arm.edges[..=attach] {
                removed_edges[e as usize] = true;
            }
        }
        let r = skeleton.radii[c as usize];
        let mut group_sizes = vec![0; best.centres.len()];
        for (j, &centre) in best.centres.iter().enumerate() {
            if best.direct[j] {
                group_sizes[j] = 1;
                continue;
            }
            let id = (n + new_positions.len()) as u32;
            new_positions.push((centre, r, origin[c as usize]));
            new_edges.push([c, id]);
            for (i, arm) in arms.iter().enumerate() {
                if best.group[i] == j {
                    new_edges.push([id, arm.chain[best.attach[i]]]);
                    group_sizes[j] += 1;
                }
            }
        }
        splits.push(JunctionSplit {
            pass,
            vertex: c,
            position: skeleton.positions[c as usize].to_array(),
            degree: arms.len(),
            group_sizes,
            offset: best.offset,
            min_angle_before_deg: before,
            min_angle_after_deg: best.score,
        });
    }
    if splits.is_empty() {
        return (skeleton.clone(), origin.to_vec(), splits);
    }
    // Renumber: kept vertices in order, then the sub-centres.
    let mut index = vec![u32::MAX; n + new_positions.len()];
    let mut out = Skeleton::default();
    let mut out_origin = Vec::with_capacity(n + new_positions.len());
    for v in 0..n {
        if !dropped[v] {
            index[v] = out.positions.len() as u32;
            out.positions.push(skeleton.positions[v]);
            out.radii.push(skeleton.radii[v]);
            out_origin.push(origin[v]);
        }
    }
    for (k, &(p, r, o)) in new_positions.iter().enumerate() {
        index[n + k] = out.positions.len() as u32;
        out.positions.push(p);
        out.radii.push(r);
        out_origin.push(o);
    }
    for (e, &[a, b]) in skeleton.edges.iter().enumerate() {
        if !removed_edges[e] && !dropped[a as usize] && !dropped[b as usize] {
            out.edges.push([index[a as usize], index[b as usize]]);
        }
    }
    for [a, b] in new_edges {
        out.edges.push([index[a as usize], index[b as usize]]);
    }
    (out, out_origin, splits)
}

/// The valid candidate with the largest smallest angle, if any. When no arm layout allows
/// one at a degree-3 junction (its third arm too short for a sub-centre of its own, e.g.
/// running into the sub-centre of a neighbour split before: tree1.cgr's 20° pairs), the
/// third branch may stay attached at the hub, which becomes a joint between it and the
/// pair's sub-centre. Not at degree 4: test16.cgr's wide 4-way split that way fell 0.747 →
/// 0.442.
fn best_candidate(skeleton: &Skeleton, c: u32, arms: &[Arm]) -> Option<Candidate> {
    best_candidate_among(skeleton, c, arms, &OFFSETS, false)
        .or_else(|| best_candidate_among(skeleton, c, arms, &[FALLBACK_OFFSET], false))
        .or_else(|| {
            (arms.len() == 3)
                .then(|| best_candidate_among(skeleton, c, arms, &OFFSETS, true))
                .flatten()
        })
}

/// [`best_candidate`] with the given offsets; with `direct_singletons`, a group of one branch
/// gets no sub-centre and its branch keeps its edge to the hub.
fn best_candidate_among(
    skeleton: &Skeleton,
    c: u32,
    arms: &[Arm],
    offsets: &[f64],
    direct_singletons: bool,
) -> Option<Candidate> {
    let centre = skeleton.positions[c as usize];
    let r = skeleton.radii[c as usize];
    let d = arms.len();
    let mut best: Option<Candidate> = None;
    for &offset in offsets {
        for &reach in &REACHES {
            // Where each arm is re-attached: its first vertex far enough out, or its end when
            // that is still clear of the sub-centre.
            let mut attach = Vec::with_capacity(d);
            for arm in arms {
                let far = arm.chain.iter().position(|&v| {
                    (skeleton.positions[v as usize] - centre).length() >= (offset + reach) * r
                });
                let last = arm.chain.len() - 1;
                let end_ok = (skeleton.positions[arm.chain[last] as usize] - centre).length()
                    >= (offset + 1.0) * r;
                match far {
                    Some(i) => attach.push(i),
                    None if end_ok => attach.push(last),
                    // Only usable if the arm ends up alone in its group.
                    None if direct_singletons => attach.push(NO_ATTACH),
                    None => break,
                }
            }
            if attach.len() < d {
                continue;
            }
            let ends: Vec<DVec3> = arms
                .iter()
                .zip(&attach)
                .map(|(a, &i)| {
                    skeleton.positions[a.chain[if i == NO_ATTACH { 0 } else { i }] as usize]
                })
                .collect();
            let dirs: Vec<DVec3> = ends.iter().map(|&p| (p - centre).normalize()).collect();
            // Groups of about 2 or 3 branches, or the closest two together and every other
            // branch alone (a sub-centre on its own branch changes nothing there).
            let mut counts: Vec<usize> = Vec::new();
            for k in [d.div_ceil(2), d.div_ceil(3), d - 1] {
                let k = k.clamp(2, MAX_GROUPS);
                if !counts.contains(&k) {
                    counts.push(k);
                }
            }
            for &k in &counts {
                let (group, means) = balanced_kmeans(&dirs, k);
                // A group without a branch would leave a stub.
                if (0..k).any(|j| !group.contains(&j)) {
                    continue;
                }
                let size = |j: usize| group.iter().filter(|&&g| g == j).count();
                let direct: Vec<bool> = (0..k).map(|j| direct_singletons && size(j) == 1).collect();
                if (0..d).any(|i| attach[i] == NO_ATTACH && !direct[group[i]]) {
                    continue;
                }
                // Nothing moves out: the plain split is the same one.
                if direct.iter().all(|&x| x) {
                    continue;
                }
                let first_vertex = |j: usize| {
                    let i = group.iter().position(|&g| g == j).unwrap_or(0);
                    skeleton.positions[arms[i].chain[0] as usize]
                };
                let centres: Vec<DVec3> = means
                    .iter()
                    .enumerate()
                    .map(|(j, &m)| {
                        if direct[j] {
                            first_vertex(j)
                        } else {
                            centre + offset * r * m
                        }
                    })
                    .collect();
                // A direct branch keeps its first vertex: nothing of it is dropped.
                let attach: Vec<usize> = (0..d)
                    .map(|i| if direct[group[i]] { 0 } else { attach[i] })
                    .collect();
                // Two branches of one group ending at the same vertex would be one edge twice.
                let mut pairs: Vec<(usize, u32)> = (0..d)
                    .filter(|&i| !direct[group[i]])
                    .map(|i| (group[i], arms[i].chain[attach[i]]))
                    .collect();
                pairs.sort_unstable();
                if pairs.windows(2).any(|w| w[0] == w[1]) {
                    continue;
                }
                if !dropped_inside(skeleton, c, arms, &attach, &group, &centres) {
                    continue;
                }
                let mut score = min_angle_at(centre, centres.iter().copied());
                for (j, &s) in centres.iter().enumerate().filter(|&(j, _)| !direct[j]) {
                    let branch_ends = std::iter::once(centre)
                        .chain((0..d).filter(|&i| group[i] == j).map(|i| ends[i]));
                    score = score.min(min_angle_at(s, branch_ends));
                }
                let margin = match &best {
                    Some(b) if b.offset > offset => ANGLE_MARGIN_DEG,
                    _ => 1e-9,
                };
                if best.as_ref().is_none_or(|b| score > b.score + margin) {
                    best = Some(Candidate {
                        offset,
                        attach,
                        group,
                        centres,
                        direct,
                        score,
                    });
                }
            }
        }
    }
    best
}

/// Whether every vertex an arm drops lies inside the new tube (the hub → sub-centre and
/// sub-centre → re-attachment segments, radii interpolated along them).
fn dropped_inside(
    skeleton: &Skeleton,
    c: u32,
    arms: &[Arm],
    attach: &[usize],
    group: &[usize],
    centres: &[DVec3],
) -> bool {
    let hub = skeleton.positions[c as usize];
    let r = skeleton.radii[c as usize];
    let mut segments: Vec<(DVec3, f64, DVec3, f64)> =
        centres.iter().map(|&s| (hub, r, s, r)).collect();
    for (i, arm) in arms.iter().enumerate() {
        let v = arm.chain[attach[i]] as usize;
        segments.push((
            centres[group[i]],
            r,
            skeleton.positions[v],
            skeleton.radii[v],
        ));
    }
    arms.iter().zip(attach).all(|(arm, &a)| {
        arm.chain[..a].iter().all(|&v| {
            let p = skeleton.positions[v as usize];
            segments.iter().any(|&(a, ra, b, rb)| {
                let ab = b - a;
                let t =
                    ((p - a).dot(ab) / ab.length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                let radius = ra + t * (rb - ra);
                (p - (a + t * ab)).length() <= MAX_DROPPED_OFFSET * radius
            })
        })
    })
}

/// Smallest angle (degrees) at `at` between the directions to `ends`; 180 with fewer than two.
fn min_angle_at(at: DVec3, ends: impl Iterator<Item = DVec3>) -> f64 {
    let dirs: Vec<DVec3> = ends.map(|p| (p - at).normalize_or_zero()).collect();
    min_angle_between(&dirs)
}

/// The smallest angle between two of the unit vectors `dirs`, in degrees (180 for fewer
/// than two).
fn min_angle_between(dirs: &[DVec3]) -> f64 {
    let mut best = 180.0f64;
    for i in 0..dirs.len() {
        for j in i + 1..dirs.len() {
            best = best.min(dirs[i].dot(dirs[j]).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    best
}

/// Groups unit vectors into `k` groups of at most ⌈n/k⌉ by a spherical k-means (greedy
/// capacity-respecting assignment), started from a farthest-point seeding at each vector; the
/// grouping with the largest total cosine to its group means wins. Returns each vector's group
/// and the group means (unit).
fn balanced_kmeans(dirs: &[DVec3], k: usize) -> (Vec<usize>, Vec<DVec3>) {
    let n = dirs.len();
    let cap = n.div_ceil(k);
    let mut best: Option<(f64, Vec<usize>, Vec<DVec3>)> = None;
    let seeds = n.min(MAX_SEEDS);
    for seed in (0..seeds).map(|s| s * n / seeds) {
        let mut means = vec![dirs[seed]];
        while means.len() < k {
            let far = (0..n)
                .min_by(|&a, &b| {
                    let fa = means
                        .iter()
                        .map(|m| m.dot(dirs[a]))
                        .fold(f64::MIN, f64::max);
                    let fb = means
                        .iter()
                        .map(|m| m.dot(dirs[b]))
                        .fold(f64::MIN, f64::max);
                    fa.total_cmp(&fb)
                })
                .unwrap_or(0);
            means.push(dirs[far]);
        }
        let mut group = vec![usize::MAX; n];
        for _ in 0..20 {
            let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(n * k);
            for (i, d) in dirs.iter().enumerate() {
                for (j, m) in means.iter().enumerate() {
                    pairs.push((d.dot(*m), i, j));
                }
            }
            pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
            let mut count = vec![0; k];
            group.fill(usize::MAX);
            for &(_, i, j) in &pairs {
                if group[i] == usize::MAX && count[j] < cap {
                    group[i] = j;
                    count[j] += 1;
                }
            }
            let mut next = vec![DVec3::ZERO; k];
            for (i, &g) in group.iter().enumerate() {
                next[g] += dirs[i];
            }
            let next: Vec<DVec3> = next
                .iter()
                .zip(&means)
                .map(|(s, old)| s.try_normalize().unwrap_or(*old))
                .collect();
            let moved = next
                .iter()
                .zip(&means)
                .any(|(a, b)| (*a - *b).length() > 1e-12);
            means = next;
            if !moved {
                break;
            }
        }
        let score: f64 = group
            .iter()
            .enumerate()
            .map(|(i, &g)| dirs[i].dot(means[g]))
            .sum();
        if best.as_ref().is_none_or(|b| score > b.0 + 1e-12) {
            best = Some((score, group, means));
        }
    }
    best.map(|(_, g, m)| (g, m)).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;

    /// A star: `dirs.len()` straight arms of `segments` unit edges from the origin, radius 1.
    /// Whether a template fits, by the connection stage's test with its default thresholds.
    fn fits_defaults(dirs: &[DVec3]) -> bool {
        crate::connection::fits_template(dirs, &crate::connection::ConnectionOptions::DEFAULT)
    }

    /// [`split_junctions`] as the default pipeline calls it.
    fn split(s: &Skeleton, opts: &SplitOptions) -> (Skeleton, Vec<JunctionSplit>) {
        split_junctions(s, opts, &fits_defaults)
    }

    fn star(dirs: &[DVec3], segments: usize) -> Skeleton {
        let mut s = Skeleton {
            positions: vec![DVec3::ZERO],
            radii: vec![1.0],
            edges: Vec::new(),
        };
        for d in dirs {
            let mut prev = 0u32;
            for k in 1..=segments {
                s.positions.push(d.normalize() * k as f64);
                s.radii.push(1.0);
                let id = s.positions.len() as u32 - 1;
                s.edges.push([prev, id]);
                prev = id;
            }
        }
        s
    }

    fn fibonacci(n: usize) -> Vec<DVec3> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - (2 * i + 1) as f64 / n as f64;
                let rho = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                DVec3::new(rho * phi.cos(), rho * phi.sin(), z)
            })
            .collect()
    }

    #[test]
    fn a_degree_12_star_becomes_a_cluster_of_low_degree_junctions() {
        let input = star(&fibonacci(12), 8);
        let (out, splits) = split(&input, &SplitOptions::DEFAULT);
        assert_eq!(splits.len(), 1);
        let s = &splits[0];
        assert_eq!((s.vertex, s.degree), (0, 12));
        assert_eq!(s.group_sizes.iter().sum::<usize>(), 12);
        assert!(s.min_angle_after_deg > s.min_angle_before_deg);
        // Still a tree with 12 leaves, now no vertex above degree 7.
        assert_eq!(out.cycle_count(), 0);
        assert_eq!(out.component_count(), 1);
        let deg = out.degrees();
        assert_eq!(deg.iter().filter(|&&d| d == 1).count(), 12);
        assert!(deg.iter().all(|&d| d <= 7), "{deg:?}");
        assert_eq!(deg[0] as usize, s.group_sizes.len());
        // Every dropped vertex lies inside the new tube.
        let kept: Vec<DVec3> = out.positions.clone();
        for p in &input.positions {
            let inside = out.edges.iter().any(|&[a, b]| {
                let (a, b) = (out.positions[a as usize], out.positions[b as usize]);
                let t = ((*p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
                (*p - (a + t * (b - a))).length() <= 1.0
            });
            assert!(inside || kept.contains(p), "{p} left outside");
        }
        // A valid skeleton: no coincident vertices on an edge, no duplicate edge.
        let mut edges: Vec<[u32; 2]> = out
            .edges
            .iter()
            .map(|&[a, b]| [a.min(b), a.max(b)])
            .collect();
        edges.sort_unstable();
        edges.dedup();
        assert_eq!(edges.len(), out.edges.len());
        assert!(out.edges.iter().all(|&[a, b]| {
            (out.positions[a as usize] - out.positions[b as usize]).length() > 0.5
        }));
    }

    #[test]
    fn low_degree_junctions_cycles_and_disabled_splitting_are_left_alone() {
        let plus = star(&[DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y], 8);
        assert!(split(&plus, &SplitOptions::DEFAULT).1.is_empty());
        // The same with two branches 30° apart is split, and those two are separated.
        let close = DVec3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
        let tight = star(&[DVec3::X, close, -DVec3::X, -DVec3::Y], 8);
        let (out, splits) = split(&tight, &SplitOptions::DEFAULT);
        assert_eq!(splits.len(), 1, "{splits:?}");
        assert!(splits[0].min_angle_after_deg > 30.0, "{splits:?}");
        assert_eq!(out.degrees().iter().filter(|&&d| d == 1).count(), 4);
        let twelve = star(&fibonacci(12), 8);
        assert_eq!(split(&twelve, &SplitOptions::OFF).0, twelve);
        // Beyond the degree the search is bounded for, nothing is split.
        let hundred = star(&fibonacci(100), 8);
        assert!(split(&hundred, &SplitOptions::DEFAULT).1.is_empty());
        // Arms too short for any offset: nothing to split.
        let short = star(&fibonacci(12), 2);
        assert!(split(&short, &SplitOptions::DEFAULT).1.is_empty());
    }

    /// A degree-4 point whose branches are all wide apart and that no template fits (the
    /// tetrahedral 4-way) becomes two 3-way points; a plus (the cube fits it), a wide point
    /// the caller's templates fit, and one with branches 50° apart are left alone.
    #[test]
    fn a_wide_degree_4_junction_no_template_fits_becomes_two_3_way_ones() {
        let tetrahedral = [
            DVec3::new(1.0, -1.0, -1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(-1.0, -1.0, 1.0),
            DVec3::new(-1.0, 1.0, -1.0),
        ];
        // One edge per arm, 8 radii long (inter4.cgr's shape): nothing to drop on re-attaching.
        let long_arms = |dirs: &[DVec3]| {
            let mut s = star(dirs, 1);
            for p in &mut s.positions {
                *p *= 8.0;
            }
            s
        };
        let tet = long_arms(&tetrahedral);
        let (out, splits) = split(&tet, &SplitOptions::DEFAULT);
        assert_eq!(splits.len(), 1, "{splits:?}");
        let mut groups = splits[0].group_sizes.clone();
        groups.sort();
        assert_eq!(groups, vec![2, 2]);
        let degrees = out.degrees();
        assert_eq!(
            degrees.iter().filter(|&&d| d == 3).count(),
            2,
            "{degrees:?}"
        );
        assert!(degrees.iter().all(|&d| d <= 3), "{degrees:?}");
        // Without the connection stage's test (every template "fits") or with the rule off,
        // nothing is split.
        assert!(
            split_junctions(&tet, &SplitOptions::DEFAULT, &|_| true)
                .1
                .is_empty()
        );
        let off = SplitOptions {
            wide_angle_deg_degree_4: f64::INFINITY,
            ..SplitOptions::DEFAULT
        };
        assert!(split(&tet, &off).1.is_empty());
        let plus = long_arms(&[DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y]);
        assert!(split(&plus, &SplitOptions::DEFAULT).1.is_empty());
        // Two branches 50° apart, out of any plane and off the cube's axes: not wide.
        let a = 50f64.to_radians();
        let near = [
            DVec3::new(1.0, 0.0, 0.2),
            DVec3::new(a.cos(), a.sin(), -0.2),
            DVec3::new(-1.0, 0.3, 0.6),
            DVec3::new(-0.2, -1.0, -0.7),
        ];
        let near = long_arms(&near);
        assert!(!fits_defaults(&arm_directions(&near)));
        assert!(split(&near, &SplitOptions::DEFAULT).1.is_empty());
        // The angle is what holds it: with a lower bound it is split.
        let lower = SplitOptions {
            wide_angle_deg_degree_4: 45.0,
            ..SplitOptions::DEFAULT
        };
        assert_eq!(split(&near, &lower).1.len(), 1);
    }

    /// The unit directions of a star's arms from its centre (vertex 0).
    fn arm_directions(s: &Skeleton) -> Vec<DVec3> {
        s.edges
            .iter()
            .filter(|e| e[0] == 0)
            .map(|e| s.positions[e[1] as usize].normalize())
            .collect()
    }

    #[test]
    fn a_very_tight_degree_3_junction_moves_its_pair_out() {
        // Two branches 12° apart (their tubes overlap for 9.5 radii) and a trunk.
        let half = 6f64.to_radians();
        let dirs = [
            DVec3::new(half.cos(), half.sin(), 0.0),
            DVec3::new(half.cos(), -half.sin(), 0.0),
            -DVec3::X,
        ];
        let (out, splits) = split(&star(&dirs, 20), &SplitOptions::DEFAULT);
        assert!(!splits.is_empty());
        assert_eq!((splits[0].pass, splits[0].degree), (0, 3));
        assert!(splits[0].min_angle_after_deg > 20.0, "{splits:?}");
        assert_eq!(out.degrees().iter().filter(|&&d| d == 1).count(), 3);
        // At 25° a degree-3 junction is left as it is (splitting lost quality there).
        let wide = 12.5f64.to_radians();
        let dirs = [
            DVec3::new(wide.cos(), wide.sin(), 0.0),
            DVec3::new(wide.cos(), -wide.sin(), 0.0),
            -DVec3::X,
        ];
        assert!(split(&star(&dirs, 20), &SplitOptions::DEFAULT).1.is_empty());
    }

    /// Two degree-3 junctions joined by a trunk of 20 unit edges: at the origin a pair
    /// `wide` degrees apart along +x, at (-20, 0, 0) a pair `tight` degrees apart along -x;
    /// the second junction has the higher index. Radius 1.
    fn two_junctions(wide: f64, tight: f64) -> (Skeleton, u32, u32) {
        let mut s = Skeleton {
            positions: vec![DVec3::ZERO],
            radii: vec![1.0],
            edges: Vec::new(),
        };
        let arm = |s: &mut Skeleton, from: u32, dir: DVec3, n: usize| {
            let start = s.positions[from as usize];
            let mut prev = from;
            for k in 1..=n {
                s.positions.push(start + dir * k as f64);
                s.radii.push(1.0);
                let id = s.positions.len() as u32 - 1;
                s.edges.push([prev, id]);
                prev = id;
            }
            prev
        };
        let far = arm(&mut s, 0, -DVec3::X, 20);
        for (at, axis, angle) in [(0, DVec3::X, wide), (far, -DVec3::X, tight)] {
            let half = (angle / 2.0).to_radians();
            for side in [1.0, -1.0] {
                let dir = DVec3::new(axis.x * half.cos(), side * half.sin(), 0.0);
                arm(&mut s, at, dir, 20);
            }
        }
        (s, 0, far)
    }

    /// Degree-3 points split from 45°, the pipeline's first retry.
    const WIDER_DEGREE_3: SplitOptions = SplitOptions {
        tight_angle_deg_degree_3: 45.0,
        ..SplitOptions::DEFAULT
    };

    #[test]
    fn overrides_split_only_their_own_branching_points() {
        let (s, wide, tight) = two_junctions(35.0, 20.0);
        let at = |splits: &[JunctionSplit], v: u32| {
            let p = s.positions[v as usize].to_array();
            splits.iter().filter(|j| j.position == p).count()
        };
        // By default (from 24°) only the 20° pair is split.
        let (_, splits) = split(&s, &SplitOptions::DEFAULT);
        assert_eq!(
            (at(&splits, tight), at(&splits, wide)),
            (1, 0),
            "{splits:?}"
        );
        // From 45° at the other point, both are; a sub-centre keeps its hub's options.
        let overrides = [(wide, WIDER_DEGREE_3)];
        let (_, splits) =
            split_junctions_at(&s, &SplitOptions::DEFAULT, &overrides, &fits_defaults);
        assert_eq!(
            (at(&splits, tight), at(&splits, wide)),
            (1, 1),
            "{splits:?}"
        );
        // Never at the 20° point, overridden: the other point's options stay the defaults.
        let never = SplitOptions {
            tight_angle_deg_degree_3: 10.0,
            ..SplitOptions::DEFAULT
        };
        let overrides = [(tight, never)];
        let (out, splits) =
            split_junctions_at(&s, &SplitOptions::DEFAULT, &overrides, &fits_defaults);
        assert!(splits.is_empty(), "{splits:?}");
        assert_eq!(out, s);
    }

    #[test]
    fn points_only_an_override_splits_come_last() {
        // A split locks the branches it re-attaches, so of the two neighbours only the first
        // is split in the first pass: by the index the 35° one, and so it is when every
        // point is split from 45°; the 20° one when only an override splits the other.
        let (s, wide, tight) = two_junctions(35.0, 20.0);
        assert!(wide < tight);
        let (_, splits) = split(&s, &WIDER_DEGREE_3);
        let first: Vec<_> = splits.iter().filter(|j| j.pass == 0).collect();
        assert_eq!(first.len(), 1, "{splits:?}");
        assert_eq!(first[0].position, s.positions[wide as usize].to_array());
        let (_, splits) = split_junctions_at(
            &s,
            &SplitOptions::DEFAULT,
            &[(wide, WIDER_DEGREE_3)],
            &fits_defaults,
        );
        let first: Vec<_> = splits.iter().filter(|j| j.pass == 0).collect();
        assert_eq!(first.len(), 1, "{splits:?}");
        assert_eq!(first[0].position, s.positions[tight as usize].to_array());
        assert!(
            splits
                .iter()
                .any(|j| j.pass == 1 && j.position == s.positions[wide as usize].to_array())
        );
    }

    #[test]
    fn a_tight_pair_beside_a_short_arm_moves_out_and_the_short_arm_stays() {
        // A pair 12° apart and a trunk of two unit edges: too short for a sub-centre of its
        // own at any offset, so the trunk stays attached at the hub.
        let half = 6f64.to_radians();
        let mut s = star(
            &[
                DVec3::new(half.cos(), half.sin(), 0.0),
                DVec3::new(half.cos(), -half.sin(), 0.0),
            ],
            20,
        );
        let trunk = [-DVec3::X, -2.0 * DVec3::X];
        let mut prev = 0u32;
        for p in trunk {
            s.positions.push(p);
            s.radii.push(1.0);
            s.edges.push([prev, s.positions.len() as u32 - 1]);
            prev = s.positions.len() as u32 - 1;
        }
        let (out, splits) = split(&s, &SplitOptions::DEFAULT);
        assert_eq!(splits.len(), 1, "{splits:?}");
        let mut sizes = splits[0].group_sizes.clone();
        sizes.sort_unstable();
        assert_eq!(sizes, vec![1, 2]);
        assert!(splits[0].min_angle_after_deg > 20.0, "{splits:?}");
        // The hub is now a joint between the trunk, whose edges stay, and the pair's
        // sub-centre (the last vertex), out along the pair.
        let at = |v: u32| out.positions[v as usize];
        let hub_neighbours: Vec<u32> = out
            .edges
            .iter()
            .filter_map(|&[a, b]| match (a, b) {
                (0, w) | (w, 0) => Some(w),
                _ => None,
            })
            .collect();
        assert_eq!(hub_neighbours.len(), 2, "{:?}", out.edges);
        let sub_centre = out.positions.len() as u32 - 1;
        assert!(hub_neighbours.contains(&sub_centre));
        assert!(at(sub_centre).x > 2.0, "{}", at(sub_centre));
        let trunk_first = *hub_neighbours.iter().find(|&&w| w != sub_centre).unwrap();
        assert_eq!(at(trunk_first), -DVec3::X);
        assert!(out.positions.contains(&(-2.0 * DVec3::X)));
        assert_eq!(out.degrees()[sub_centre as usize], 3);
        // Still a tree: no vertex joined twice.
        assert_eq!(out.edges.len(), out.positions.len() - 1);
    }

    #[test]
    fn every_sub_centre_carries_branches() {
        // No split leaves a stub: a sub-centre without branches would be a new extremity
        // (a balanced grouping can leave a group empty, e.g. 20 branches in 6 groups of at
        // most 4; such candidates are skipped).
        for n in 5..=40 {
            let input = star(&fibonacci(n), 12);
            let (out, splits) = split(&input, &SplitOptions::DEFAULT);
            let leaves = out.degrees().iter().filter(|&&d| d == 1).count();
            assert_eq!(leaves, n, "star{n}: {splits:?}");
            for s in &splits {
                assert!(s.group_sizes.iter().all(|&g| g > 0), "star{n}: {s:?}");
            }
        }
    }

    /// What a split must keep: a valid skeleton (finite, positive radii, edges between
    /// distinct vertices at distinct places, no duplicate), the same components, cycles and
    /// extremities.
    fn assert_still_valid(input: &Skeleton, out: &Skeleton) -> Result<(), TestCaseError> {
        let n = out.positions.len() as u32;
        prop_assert!(out.positions.iter().all(|p| p.is_finite()));
        prop_assert!(out.radii.iter().all(|&r| r.is_finite() && r > 0.0));
        let mut seen = std::collections::HashSet::new();
        for &[a, b] in &out.edges {
            prop_assert!(a < n && b < n && a != b);
            prop_assert!(seen.insert((a.min(b), a.max(b))), "duplicate edge {a}-{b}");
            let d = (out.positions[a as usize] - out.positions[b as usize]).length();
            prop_assert!(d > 1e-9, "edge {a}-{b} of length {d}");
        }
        prop_assert_eq!(out.component_count(), input.component_count());
        prop_assert_eq!(out.cycle_count(), input.cycle_count());
        let leaves = |s: &Skeleton| s.degrees().iter().filter(|&&d| d == 1).count();
        prop_assert_eq!(leaves(out), leaves(input));
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, .. ProptestConfig::default() })]
        /// Random stars (3–14 branches in any directions, close ones included, of 1–10
        /// segments of random length and radius), some with a cycle through two branch ends and
        /// a second high-degree point: the split skeleton stays valid.
        #[test]
        fn random_junctions_split_into_valid_skeletons(
            arms in prop::collection::vec(
                (prop::array::uniform3(-1.0f64..1.0), 1usize..10, 0.3f64..3.0, 0.2f64..2.0),
                3..14,
            ),
            cycle in any::<bool>(),
            second in 0usize..8,
        ) {
            let mut s = Skeleton { positions: vec![DVec3::ZERO], radii: vec![1.0], edges: vec![] };
            let mut ends = Vec::new();
            for (dir, segments, step, radius) in &arms {
                let d = DVec3::from_array(*dir);
                prop_assume!(d.length() > 0.1);
                let d = d.normalize();
                let mut prev = 0u32;
                for k in 1..=*segments {
                    s.positions.push(d * (*step * k as f64));
                    s.radii.push(*radius);
                    let id = s.positions.len() as u32 - 1;
                    s.edges.push([prev, id]);
                    prev = id;
                }
                ends.push(prev);
            }
            // Distinct positions (two branches along the same direction would overlap).
            for i in 0..s.positions.len() {
                for j in i + 1..s.positions.len() {
                    prop_assume!((s.positions[i] - s.positions[j]).length() > 1e-6);
                }
            }
            if cycle {
                s.edges.push([ends[0], ends[1]]);
            }
            // Another junction at the end of one branch: 6 short branches of its own.
            let hub = ends[second % ends.len()];
            let base = s.positions[hub as usize];
            for k in 0..6 {
                let a = k as f64;
                s.positions.push(base + DVec3::new(a.cos(), a.sin(), 0.3 * a - 0.7) * 2.0);
                s.radii.push(0.3);
                s.edges.push([hub, s.positions.len() as u32 - 1]);
            }
            let (out, splits) = split(&s, &SplitOptions::DEFAULT);
            assert_still_valid(&s, &out)?;
            for sp in &splits {
                prop_assert_eq!(sp.group_sizes.iter().sum::<usize>(), sp.degree);
            }
        }
    }

    #[test]
    fn balanced_groups_respect_their_capacity() {
        let dirs = fibonacci(11);
        let (group, means) = balanced_kmeans(&dirs, 4);
        assert_eq!(means.len(), 4);
        for j in 0..4 {
            let size = group.iter().filter(|&&g| g == j).count();
            assert!((1..=3).contains(&size), "group {j}: {size}");
        }
    }
}
