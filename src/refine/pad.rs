//! Padding: one layer of hexes over the boundary, so that no hex keeps two faces on it.
//!
//! Input: a [`HexMesh`] and [`PadOptions`]. Output: the padded [`HexMesh`] and [`PadStats`].
//!
//! Every boundary quad of a padded tag (the wall; the caps too with
//! [`PadOptions::pad_caps`]) becomes one new hex between the quad, moved inwards, and a new
//! outer quad at the quad's original place. Each boundary vertex of a padded quad gets an outer
//! copy at its original position — one per fan of padded quads around it, so that a vertex where
//! two padded sheets only touch stays manifold — and the original vertex moves inwards by
//! `thickness` × the mean length of its incident edges, along the area-weighted inward normal
//! of its padded quads. A vertex that also lies on unpadded quads (the rim of an unpadded cap)
//! moves within their plane, so an unpadded cap stays flat.
//!
//! Where a padded quad borders an unpadded one (the rim of an unpadded cap), the new hex's side
//! face is boundary: it becomes a quad with the unpadded neighbour's tag, so the cap grows by
//! one ring of thin quads and stays closed. The boundary keeps its components and genus.
//!
//! Moves never make a hex worse than allowed: every hex around a moved vertex must keep a scaled
//! Jacobian ≥ 0.1 (once its layer is down to an eighth: > 0); one already below 0.1 at least
//! half its old value (any move lowers such a hex a little, so "≥ its old value" would stop the
//! layer exactly where it is needed most); one already inverted may lose at most 0.1 (the
//! untangler repairs it). Every new hex must be positive, except those on quads of hexes
//! inverted before padding and those at vertices where the boundary folds: no move can make
//! them valid, so they do not limit the moves. Where a hex
//! fails, the moves of its vertices are halved, again and again: down to an eighth
//! ([`COARSE_FRACTION`]) while it is merely below its bound, and on down to [`MIN_FRACTION`]
//! (times shortest / mean incident edge length, so that near-collapsed edges are respected too)
//! only while it would be inverted — a layer cut to 2^-10 is a sliver (edge ratios in the
//! thousands where the wall folds) that the optimizer cannot thicken, while a low valid hex it
//! can raise. Each vertex gets the largest fraction 2^-k that satisfies every affected hex.
//! [`PadStats`] counts the vertices so limited, the hexes left low at an eighth, and the hexes
//! that no fraction could satisfy.
//!
//! The direction of a move is the area-weighted inward normal, unless it makes more than about
//! 73° with the normal of one of the vertex's padded quad corners (a saddle or a crease at a
//! branching point): then no thin layer on that corner could be positive, and the direction that
//! maximizes the smallest angle cosine with those corner normals is used instead.

use super::subdivide::{padded_positions, referenced_vertex_count};
use crate::hexmesh::{BoundaryTag, HexMesh};
use crate::quality::scaled_jacobian;
use glam::DVec3;
use rayon::prelude::*;

/// Options of [`pad`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PadOptions {
    /// How far each boundary vertex moves inwards, relative to the mean length of its incident
    /// edges. Non-finite or non-positive values fall back to the default. Default value: 0.25.
    pub thickness: f64,
    /// Pad the caps too. When false, caps stay flat (for inlet and outlet conditions) and grow
    /// by the ring of the layer's side faces. Default value: false.
    pub pad_caps: bool,
    /// Lay the layer before the last subdivision level (on the coarse mesh at one level),
    /// which then splits it into two layers (the pipeline fits and optimizes the padded mesh
    /// first). Topologically
    /// a second layer at the cost of half the hexes again; the section's four valence-3 edges
    /// then touch 12 of its 48 hexes instead of 12 of 32, which caps a tube's mean higher
    /// (README, Status). Without subdivision, or with local refinement, the layer is laid
    /// after them as usual. Default value: `None`, which the pipeline makes true for surface
    /// jobs (where a run that misses the distance bound by little is made again with the
    /// layer after the subdivision: see `pipeline::mesh_surface`) and false for skeleton jobs
    /// (where it lowered two inputs below the floor of 0.5).
    pub before_subdivision: Option<bool>,
}

impl PadOptions {
    /// The defaults.
    pub const DEFAULT: PadOptions = PadOptions {
        thickness: 0.25,
        pad_caps: false,
        before_subdivision: None,
    };
}

impl Default for PadOptions {
    fn default() -> Self {
        PadOptions::DEFAULT
    }
}

/// What [`pad`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PadStats {
    /// Boundary quads padded, which is also the number of new hexes.
    pub padded_quads: usize,
    /// New (outer) vertices.
    pub new_vertices: usize,
    /// New boundary quads from the layer's side faces along unpadded quads (cap rims).
    pub side_quads: usize,
    /// Vertices moved inwards.
    pub moved_vertices: usize,
    /// Vertices moved along the max-min direction of their padded quad corners instead of the
    /// area-weighted normal, which made more than 73° with one of the corners.
    pub redirected_vertices: usize,
    /// Moved vertices whose move was cut below the full thickness to keep hexes valid.
    pub limited_vertices: usize,
    /// Smallest fraction of the full move applied to a moved vertex (1 when none is limited).
    pub min_fraction: f64,
    /// Boundary vertices with no inward direction (zero normal): not moved, their new hexes
    /// are flat. 0 on any sane mesh.
    pub unmoved_vertices: usize,
    /// Hexes still below their bound with every vertex at its smallest fraction, the bound
    /// being validity once the layer is down to an eighth (see the module docs). 0 on any
    /// sane mesh.
    pub unresolved_hexes: usize,
    /// Old hexes left valid but below their bound where every vertex's layer had reached an
    /// eighth (`COARSE_FRACTION`): a thinner layer would only leave slivers, and the
    /// optimizer raises such hexes.
    pub low_hexes: usize,
    /// Hexes around moved vertices that were inverted (scaled Jacobian ≤ 0) before padding: they
    /// may lose up to 0.1 of scaled Jacobian, and are left to the untangler.
    pub inverted_before: usize,
    /// Boundary vertices where the padded boundary folds: no direction makes a positive angle
    /// cosine with all their padded quad corners, so no thin layer there can be positive. Found
    /// next to inverted hexes; 0 on meshes without inverted hexes.
    pub folded_vertices: usize,
    /// New hexes that may be inverted whatever the moves, so they do not limit them: those on
    /// quads of hexes inverted before padding (a flat or folded quad gives a flat new hex) and
    /// those at folded vertices. 0 on meshes without inverted hexes.
    pub exempt_new_hexes: usize,
}

impl PadStats {
    /// Nothing padded.
    fn nothing() -> Self {
        PadStats {
            padded_quads: 0,
            new_vertices: 0,
            side_quads: 0,
            moved_vertices: 0,
            redirected_vertices: 0,
            limited_vertices: 0,
            min_fraction: 1.0,
            unmoved_vertices: 0,
            unresolved_hexes: 0,
            low_hexes: 0,
            inverted_before: 0,
            folded_vertices: 0,
            exempt_new_hexes: 0,
        }
    }
}

/// The smallest fraction of the full inward move that [`pad`] tries (2^-10), for a vertex
/// whose incident edges have about the same length; scaled by shortest / mean edge length.
pub const MIN_FRACTION: f64 = 1.0 / 1024.0;

/// Scaled-Jacobian floor for hexes around moved vertices (unless already below it).
const SJ_FLOOR: f64 = 0.1;

/// Share of its old scaled Jacobian a hex already below [`SJ_FLOOR`] keeps at least.
const KEEP: f64 = 0.5;

/// How much worse a hex inverted before padding may get.
const INVERTED_SLACK: f64 = 0.1;

/// The least scaled Jacobian a hex of old value `old` may have after the moves: the floor; for a
/// hex already below it, half its value (every move lowers such a hex a little, so
/// min(old, floor) would stop the layer exactly where it is most needed); for an inverted hex,
/// its value minus [`INVERTED_SLACK`]. Every bound is reached by small enough moves.
fn bound(old: f64) -> f64 {
    if old >= SJ_FLOOR {
        SJ_FLOOR
    } else if old > 0.0 {
        KEEP * old
    } else {
        old - INVERTED_SLACK
    }
}

/// Below this fraction of its layer a vertex's move is halved further only for a hex that would
/// otherwise be inverted (or, already inverted, lose more than [`INVERTED_SLACK`]), not merely
/// fall below [`bound`]: a layer cut to 2^-10 is a sliver the optimizer cannot thicken, while a
/// low but valid hex it can raise. Measured on nine thin trees, unmoved and under two rigid
/// motions (summed minima, 27 runs): a quarter 6.40 against 6.61; keeping 0.05 instead of
/// validity 5.91 against 5.97 (with the 18° splits of then).
pub const COARSE_FRACTION: f64 = 1.0 / 8.0;

/// How far the moves of a failing hex's vertices are halved.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cut {
    /// Down to [`COARSE_FRACTION`]: the hex is below its [`bound`] but not inverted.
    ToCoarse,
    /// Down to each vertex's floor: the hex would be inverted.
    ToFloor,
}

/// The area-weighted normal is kept when it makes at most acos(0.3) ≈ 73° with the normal of
/// every padded quad corner at the vertex; otherwise the max-min direction replaces it.
const GOOD_CORNER_COSINE: f64 = 0.3;

/// Adds one padding layer over the boundary quads of the padded tags (see the module docs).
///
/// The result has one new hex per padded quad, after the old ones (whose order is kept), and
/// one outer vertex per padded boundary vertex (per fan), after the old ones. Boundary quads:
/// the old list in order, padded quads replaced by their outer quads (same tag), then the side
/// quads. Tolerates broken meshes (ids beyond `positions` get NaN positions; missing tags count
/// as wall). A mesh whose new vertex ids would not fit in `u32` is returned unpadded, with a
/// warning.
pub fn pad(mesh: &HexMesh, opts: &PadOptions) -> (HexMesh, PadStats) {
    let thickness = if opts.thickness.is_finite() && opts.thickness > 0.0 {
        opts.thickness
    } else {
        PadOptions::DEFAULT.thickness
    };
    let nv = referenced_vertex_count(mesh);
    let orig = padded_positions(mesh, nv);
    let quads = &mesh.boundary_quads;
    let nq = quads.len();
    if nv + 4 * nq > u32::MAX as usize {
        tracing::warn!(nv, nq, "padding skipped: vertex ids would overflow u32");
        return (mesh.clone(), PadStats::nothing());
    }
    let tag = |i: usize| {
        mesh.boundary_tags
            .get(i)
            .copied()
            .unwrap_or(BoundaryTag::Wall)
    };
    let padded: Vec<bool> = (0..nq)
        .map(|i| match tag(i) {
            BoundaryTag::Wall => true,
            BoundaryTag::Cap(_) => opts.pad_caps,
        })
        .collect();

    // Each quad side (edge q[k] q[k+1]) and the other quads on that edge, found through the
    // quads at q[k]. Corner slots 4 q + k of padded quads are joined across edges with exactly
    // two quads, both padded: each class is one fan of padded quads around a vertex, and gets
    // one outer vertex. A padded side with an unpadded (or no, or several) neighbour becomes a
    // side face of the layer.
    let quad_adjacency = VertexCells::new(quads, nv);
    let links: Vec<Link> = (0..nq)
        .into_par_iter()
        .flat_map_iter(|qi| {
            let q = quads[qi];
            let adjacency = &quad_adjacency;
            let padded = &padded;
            (0..4).filter_map(move |k| {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                let mut others = adjacency
                    .of(a as usize)
                    .iter()
                    .map(|&qj| qj as usize)
                    .filter(|&qj| qj != qi)
                    .filter_map(|qj| side_of(&quads[qj], a, b).map(|kj| (qj, kj)));
                let first = others.next();
                let more = others.next().is_some();
                match first {
                    Some((qj, kj)) if !more && padded[qi] && padded[qj] => {
                        (qi < qj).then_some(Link::Join(qi, k, qj, kj))
                    }
                    _ if padded[qi] => {
                        // Tag of the unpadded neighbour with the smallest index, else own.
                        let neighbour = adjacency
                            .of(a as usize)
                            .iter()
                            .map(|&qj| qj as usize)
                            .filter(|&qj| qj != qi && !padded[qj])
                            .filter(|&qj| side_of(&quads[qj], a, b).is_some())
                            .min();
                        Some(Link::Side(qi, k, neighbour.map_or(tag(qi), tag)))
                    }
                    _ => None,
                }
            })
        })
        .collect();
    let mut uf = UnionFind::new(4 * nq);
    let mut sides: Vec<(usize, usize, BoundaryTag)> = Vec::new();
    for link in links {
        match link {
            Link::Join(q1, k1, q2, k2) => {
                for s1 in [k1, (k1 + 1) % 4] {
                    for s2 in [k2, (k2 + 1) % 4] {
                        if quads[q1][s1] == quads[q2][s2] {
                            uf.union(4 * q1 + s1, 4 * q2 + s2);
                        }
                    }
                }
            }
            Link::Side(q, k, t) => sides.push((q, k, t)),
        }
    }

    // Outer vertices, numbered by first appearance (quad order, then corner order).
    let mut class_of_root = vec![u32::MAX; 4 * nq];
    let mut outer = vec![u32::MAX; 4 * nq];
    let mut origin: Vec<u32> = Vec::new();
    for qi in (0..nq).filter(|&q| padded[q]) {
        for k in 0..4 {
            let r = uf.find(4 * qi + k);
            if class_of_root[r] == u32::MAX {
                class_of_root[r] = (nv + origin.len()) as u32;
                origin.push(quads[qi][k]);
            }
            outer[4 * qi + k] = class_of_root[r];
        }
    }
    let mut moved = vec![false; nv];
    for &v in &origin {
        moved[v as usize] = true;
    }

    // Inward directions: area-weighted inward normal of the padded quads, projected onto the
    // plane of the unpadded quads at the vertex if any.
    let mut n_padded = vec![DVec3::ZERO; nv];
    let mut n_other = vec![DVec3::ZERO; nv];
    for (qi, q) in quads.iter().enumerate() {
        let p = q.map(|v| orig[v as usize]);
        let area = 0.5 * (p[2] - p[0]).cross(p[3] - p[1]);
        if !area.is_finite() {
            continue;
        }
        let acc = if padded[qi] {
            &mut n_padded
        } else {
            &mut n_other
        };
        for &v in q {
            if moved[v as usize] {
                acc[v as usize] += area;
            }
        }
    }
    let adjacency = VertexCells::new(&mesh.hexes, nv);
    let project = |d: DVec3, v: usize| {
        let u = n_other[v].normalize_or_zero();
        d - d.dot(u) * u
    };
    // One move per vertex (a vertex with several fans appears several times in `origin`).
    let mut movers: Vec<u32> = origin.clone();
    movers.par_sort_unstable();
    movers.dedup();
    let moves: Vec<Move> = movers
        .par_iter()
        .map(|&v| {
            let v = v as usize;
            // Outward unit normals of the padded quads' corners at v, in the allowed plane.
            let mut corners: Vec<DVec3> = Vec::new();
            for &qi in quad_adjacency.of(v) {
                let q = quads[qi as usize];
                if !padded[qi as usize] {
                    continue;
                }
                for k in (0..4).filter(|&k| q[k] as usize == v) {
                    let o = orig[v];
                    let next = orig[q[(k + 1) % 4] as usize];
                    let prev = orig[q[(k + 3) % 4] as usize];
                    let c = project((next - o).cross(prev - o), v).normalize_or_zero();
                    if c != DVec3::ZERO && c.is_finite() {
                        corners.push(c);
                    }
                }
            }
            let score = |d: DVec3| {
                corners
                    .iter()
                    .map(|c| c.dot(d))
                    .fold(f64::INFINITY, f64::min)
            };
            let mut m = Move::default();
            let scale = n_padded[v].length();
            let mut out = project(n_padded[v], v);
            let area_usable = out.length() > 1e-6 * scale;
            if area_usable {
                out = out.normalize();
            }
            let area_score = if area_usable {
                score(out)
            } else {
                f64::NEG_INFINITY
            };
            if area_score < GOOD_CORNER_COSINE {
                let best = max_min_direction(&corners);
                m.folded = !corners.is_empty() && best.is_none() && area_score <= 0.0;
                match best {
                    Some(d) if score(d) > area_score => {
                        out = d;
                        m.redirected = area_usable;
                    }
                    _ if !area_usable => {
                        // No usable normal and no direction seeing every corner: away from
                        // the centres of the incident hexes.
                        let hexes = adjacency.of(v);
                        let c = hexes
                            .iter()
                            .map(|&h| hex_centre(&orig, &mesh.hexes[h as usize]))
                            .sum::<DVec3>()
                            / hexes.len().max(1) as f64;
                        out = project(orig[v] - c, v).normalize_or_zero();
                    }
                    _ => {}
                }
            }
            let (mean_edge, shortest_edge) =
                incident_edge_lengths(v, adjacency.of(v), &mesh.hexes, &orig);
            if out != DVec3::ZERO && out.is_finite() && mean_edge.is_finite() && mean_edge > 0.0 {
                m.delta = -thickness * mean_edge * out;
                // Halving stops once the move is below 2^-10 × thickness of the shortest edge.
                m.floor = MIN_FRACTION * (shortest_edge / mean_edge).clamp(0.0, 1.0);
            }
            m
        })
        .collect();
    let mut delta = vec![DVec3::ZERO; nv];
    let mut floor = vec![MIN_FRACTION; nv];
    let mut folded = vec![false; nv];
    let (mut unmoved, mut redirected) = (0, 0);
    for (&v, m) in movers.iter().zip(&moves) {
        let v = v as usize;
        delta[v] = m.delta;
        floor[v] = m.floor;
        folded[v] = m.folded;
        redirected += usize::from(m.redirected);
        unmoved += usize::from(m.delta == DVec3::ZERO);
    }

    // The new hexes: moved quad below, outer quad on top, so the outer face is the quad's
    // orientation, outwards.
    let nh = mesh.hexes.len();
    let pad_hexes: Vec<[u32; 8]> = (0..nq)
        .filter(|&q| padded[q])
        .map(|qi| {
            let q = quads[qi];
            let o = [0, 1, 2, 3].map(|k| outer[4 * qi + k]);
            [q[0], q[1], q[2], q[3], o[0], o[1], o[2], o[3]]
        })
        .collect();
    let all_hex = |h: usize| -> &[u32; 8] {
        if h < nh {
            &mesh.hexes[h]
        } else {
            &pad_hexes[h - nh]
        }
    };
    // Hexes around moved vertices: old and new ones, by vertex.
    let mut pad_adjacency = VertexCells::new(&pad_hexes, nv + origin.len());
    pad_adjacency.offset_ids(nh as u32);

    let mut work = orig.clone();
    work.extend(origin.iter().map(|&v| orig[v as usize]));
    let mut fraction = vec![0.0f64; nv];
    let mut affected: Vec<u32> = Vec::new();
    let mut stamp = vec![u32::MAX; nh + pad_hexes.len()];
    for &v in &origin {
        let v = v as usize;
        if delta[v] == DVec3::ZERO || fraction[v] != 0.0 {
            continue;
        }
        fraction[v] = 1.0;
        work[v] = orig[v] + delta[v];
        for &h in adjacency.of(v).iter().chain(pad_adjacency.of(v)) {
            if stamp[h as usize] != 0 {
                stamp[h as usize] = 0;
                affected.push(h);
            }
        }
    }
    // Every new hex is checked (also those of unmoved vertices).
    for h in nh..nh + pad_hexes.len() {
        if stamp[h] != 0 {
            stamp[h] = 0;
            affected.push(h as u32);
        }
    }
    let old_sj: Vec<f64> = {
        let mut old = vec![f64::NAN; nh];
        let values: Vec<(u32, f64)> = affected
            .par_iter()
            .filter(|&&h| (h as usize) < nh)
            .map(|&h| {
                let p = mesh.hexes[h as usize].map(|v| orig[v as usize]);
                (h, scaled_jacobian(&p))
            })
            .collect();
        for (h, s) in values {
            old[h as usize] = s;
        }
        old
    };
    // New hexes on quads of already inverted hexes, or at folded vertices, may be inverted
    // whatever the moves.
    let exempt: Vec<bool> = (0..nq)
        .filter(|&q| padded[q])
        .map(|qi| {
            let q = quads[qi];
            q.iter().any(|&v| folded[v as usize])
                || adjacency.of(q[0] as usize).iter().any(|&h| {
                    let hex = &mesh.hexes[h as usize];
                    q.iter().all(|v| hex.contains(v)) && old_sj[h as usize] <= 0.0
                })
        })
        .collect();
    // How far a hex halves its vertices' moves: not at all when it passes; down to
    // [`COARSE_FRACTION`] when it is merely below its bound; down to each vertex's floor when
    // it would be inverted.
    let cut = |work: &[DVec3], h: usize| -> Option<Cut> {
        let sj = scaled_jacobian(&all_hex(h).map(|v| work[v as usize]));
        if h < nh {
            if sj >= bound(old_sj[h]) {
                None
            } else if old_sj[h] > 0.0 && sj > 0.0 {
                Some(Cut::ToCoarse)
            } else {
                Some(Cut::ToFloor)
            }
        } else if exempt[h - nh] || sj > 0.0 {
            None
        } else {
            Some(Cut::ToFloor)
        }
    };

    // Halve the moves of the vertices of failing hexes until every hex passes or is stuck.
    let mut check = affected;
    let mut unresolved = 0;
    // Hexes found below their bound with every vertex at an eighth: each low one at the end
    // was so at its last check, after which none of its vertices moved.
    let mut stuck_low: Vec<u32> = Vec::new();
    let mut round = 1u32;
    let mut halved_in = vec![0u32; nv];
    while !check.is_empty() {
        let bad: Vec<(u32, Cut)> = check
            .par_iter()
            .filter_map(|&h| cut(&work, h as usize).map(|c| (h, c)))
            .collect();
        round += 1;
        let mut halved: Vec<usize> = Vec::new();
        for &(h, c) in &bad {
            let mut any = false;
            for &v in all_hex(h as usize) {
                let v = v as usize;
                if v >= nv || fraction[v] == 0.0 {
                    continue;
                }
                let least = match c {
                    Cut::ToCoarse => floor[v].max(COARSE_FRACTION),
                    Cut::ToFloor => floor[v],
                };
                if halved_in[v] == round {
                    any = true;
                } else if fraction[v] > least {
                    any = true;
                    halved_in[v] = round;
                    fraction[v] *= 0.5;
                    work[v] = orig[v] + fraction[v] * delta[v];
                    halved.push(v);
                }
            }
            if !any {
                match c {
                    Cut::ToFloor => unresolved += 1,
                    Cut::ToCoarse => stuck_low.push(h),
                }
            }
        }
        check = Vec::new();
        for v in halved {
            for &h in adjacency.of(v).iter().chain(pad_adjacency.of(v)) {
                if stamp[h as usize] != round {
                    stamp[h as usize] = round;
                    check.push(h);
                }
            }
        }
    }

    stuck_low.sort_unstable();
    stuck_low.dedup();
    let low_hexes = stuck_low
        .iter()
        .filter(|&&h| cut(&work, h as usize) == Some(Cut::ToCoarse))
        .count();
    let moved_vertices = origin
        .iter()
        .filter(|&&v| fraction[v as usize] > 0.0)
        .map(|&v| v as usize)
        .collect::<std::collections::BTreeSet<_>>();
    let limited = moved_vertices
        .iter()
        .filter(|&&v| fraction[v] < 1.0)
        .count();
    let min_fraction = moved_vertices
        .iter()
        .map(|&v| fraction[v])
        .fold(1.0, f64::min);

    // Assemble.
    let mut hexes = Vec::with_capacity(nh + pad_hexes.len());
    hexes.extend_from_slice(&mesh.hexes);
    hexes.extend_from_slice(&pad_hexes);
    let mut boundary_quads = Vec::with_capacity(nq + sides.len());
    let mut boundary_tags = Vec::with_capacity(nq + sides.len());
    for (qi, q) in quads.iter().enumerate() {
        boundary_quads.push(if padded[qi] {
            [0, 1, 2, 3].map(|k| outer[4 * qi + k])
        } else {
            *q
        });
        boundary_tags.push(tag(qi));
    }
    for &(qi, k, t) in &sides {
        let q = quads[qi];
        let k1 = (k + 1) % 4;
        boundary_quads.push([q[k], q[k1], outer[4 * qi + k1], outer[4 * qi + k]]);
        boundary_tags.push(t);
    }
    let stats = PadStats {
        padded_quads: pad_hexes.len(),
        new_vertices: origin.len(),
        side_quads: sides.len(),
        moved_vertices: moved_vertices.len(),
        limited_vertices: limited,
        min_fraction,
        unmoved_vertices: unmoved,
        redirected_vertices: redirected,
        unresolved_hexes: unresolved,
        low_hexes,
        inverted_before: old_sj.iter().filter(|&&s| s <= 0.0).count(),
        exempt_new_hexes: exempt.iter().filter(|&&f| f).count(),
        folded_vertices: folded.iter().filter(|&&f| f).count(),
    };
    let out = HexMesh {
        positions: work,
        hexes,
        boundary_quads,
        boundary_tags,
        caps: mesh.caps.clone(),
    };
    (out, stats)
}

/// The unit direction d maximizing min_k c_k · d over unit vectors `c`: the direction of the
/// point of their convex hull nearest the origin (Gilbert's algorithm). None if no direction
/// found has a positive dot with every vector (the hull holds the origin), or `c` is empty.
fn max_min_direction(c: &[DVec3]) -> Option<DVec3> {
    let mut x = *c.first()?;
    for _ in 0..500 {
        let (k, m) = c
            .iter()
            .enumerate()
            .map(|(k, ck)| (k, ck.dot(x)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let gap = x.length_squared() - m;
        if gap <= 1e-9 * x.length_squared() {
            break;
        }
        let d = c[k] - x;
        x += (gap / d.length_squared()).clamp(0.0, 1.0) * d;
    }
    let d = x.normalize_or_zero();
    let worst = c.iter().map(|ck| ck.dot(d)).fold(f64::INFINITY, f64::min);
    (worst > 0.0).then_some(d)
}

fn hex_centre(p: &[DVec3], h: &[u32; 8]) -> DVec3 {
    h.iter().map(|&v| p[v as usize]).sum::<DVec3>() * 0.125
}

/// The other ends of the 3 hex edges at each local node (VTK order).
const HEX_NEIGHBOURS: [[usize; 3]; 8] = [
    [1, 3, 4],
    [0, 2, 5],
    [1, 3, 6],
    [0, 2, 7],
    [0, 5, 7],
    [1, 4, 6],
    [2, 5, 7],
    [3, 4, 6],
];

/// Mean and shortest length of the distinct hex edges at vertex `v`, whose hexes are `at`
/// (NaN if none).
fn incident_edge_lengths(v: usize, at: &[u32], hexes: &[[u32; 8]], p: &[DVec3]) -> (f64, f64) {
    let mut others: Vec<u32> = Vec::with_capacity(3 * at.len());
    for &h in at {
        let hex = &hexes[h as usize];
        for (i, _) in hex.iter().enumerate().filter(|(_, w)| **w as usize == v) {
            others.extend(HEX_NEIGHBOURS[i].iter().map(|&j| hex[j]));
        }
    }
    others.sort_unstable();
    others.dedup();
    others.retain(|&w| w as usize != v);
    if others.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let lengths = others.iter().map(|&w| (p[w as usize] - p[v]).length());
    let (sum, shortest) = lengths.fold((0.0, f64::INFINITY), |(s, m), l| (s + l, m.min(l)));
    (sum / others.len() as f64, shortest)
}

/// The side k of quad `q` joining vertices a and b (either way round), if any.
fn side_of(q: &[u32; 4], a: u32, b: u32) -> Option<usize> {
    (0..4).find(|&k| {
        let e = (q[k], q[(k + 1) % 4]);
        e == (a, b) || e == (b, a)
    })
}

/// What a quad side is in the layer.
enum Link {
    /// Quad q1's side k1 and quad q2's side k2 are one edge of two padded quads (q1 < q2).
    Join(usize, usize, usize, usize),
    /// Quad q's side k is padded and borders no padded quad alone: a side face with this tag.
    Side(usize, usize, BoundaryTag),
}

/// The move of one boundary vertex.
#[derive(Default)]
struct Move {
    /// The full inward move (zero: cannot move).
    delta: DVec3,
    /// The smallest fraction of it that halving may reach.
    floor: f64,
    /// No direction sees all its padded quad corners.
    folded: bool,
    /// The max-min direction replaced the area-weighted normal.
    redirected: bool,
}

/// The cells (hexes or quads) at each vertex, by index (compressed rows).
struct VertexCells {
    start: Vec<usize>,
    hexes: Vec<u32>,
}

impl VertexCells {
    fn new<const N: usize>(hexes: &[[u32; N]], vertex_count: usize) -> Self {
        let mut start = vec![0usize; vertex_count + 1];
        for h in hexes {
            for &v in h {
                start[v as usize + 1] += 1;
            }
        }
        for v in 0..vertex_count {
            start[v + 1] += start[v];
        }
        let mut cursor = start.clone();
        let mut list = vec![0u32; start[vertex_count]];
        for (hi, h) in hexes.iter().enumerate() {
            for &v in h {
                let c = &mut cursor[v as usize];
                list[*c] = hi as u32;
                *c += 1;
            }
        }
        // A cell with a repeated vertex is listed once.
        let mut out = Vec::with_capacity(list.len());
        let mut new_start = vec![0usize; vertex_count + 1];
        for v in 0..vertex_count {
            let row = &list[start[v]..start[v + 1]];
            for (i, &h) in row.iter().enumerate() {
                if i == 0 || row[i - 1] != h {
                    out.push(h);
                }
            }
            new_start[v + 1] = out.len();
        }
        VertexCells {
            start: new_start,
            hexes: out,
        }
    }

    fn offset_ids(&mut self, by: u32) {
        for h in &mut self.hexes {
            *h += by;
        }
    }

    fn of(&self, v: usize) -> &[u32] {
        match (self.start.get(v), self.start.get(v + 1)) {
            (Some(&a), Some(&b)) => &self.hexes[a..b],
            _ => &[],
        }
    }
}

/// Union-find with path halving and union by index (deterministic).
struct UnionFind(Vec<usize>);

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind((0..n).collect())
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexmesh::check_topology;
    use crate::quality::scaled_jacobians;
    use crate::refine::testing::{block, enclosed_volume, faces_on, hex_volume};

    fn is_wall(t: BoundaryTag) -> bool {
        t == BoundaryTag::Wall
    }

    #[test]
    fn cube_block_gets_one_wall_layer_and_flat_caps() {
        let m = block(2, 0.0);
        assert_eq!(faces_on(&m, is_wall).iter().filter(|&&n| n >= 2).count(), 8);
        let (p, stats) = pad(&m, &PadOptions::DEFAULT);
        // 16 wall quads → 16 hexes; 24 wall vertices; 2 rims of 8 edges → 16 side quads.
        assert_eq!(p.hexes.len(), 8 + 16);
        assert_eq!(stats.padded_quads, 16);
        assert_eq!(stats.new_vertices, 24);
        assert_eq!(p.positions.len(), 27 + 24);
        assert_eq!(stats.side_quads, 16);
        assert_eq!(p.boundary_quads.len(), 16 + 8 + 16);
        assert_eq!((stats.limited_vertices, stats.unresolved_hexes), (0, 0));
        assert_eq!(stats.unmoved_vertices, 0);
        let t = check_topology(&p);
        assert!(t.is_valid(), "{t:?}");
        assert_eq!((t.boundary_components, t.boundary_genus), (1, 0));
        assert!(faces_on(&p, is_wall).iter().all(|&n| n <= 1));
        // Each cap: its 4 quads and 8 side quads, flat, a disk (χ = 1).
        for (cap, x) in [(0, 0.0), (1, 1.0)] {
            let quads: Vec<[u32; 4]> = p
                .boundary_quads
                .iter()
                .zip(&p.boundary_tags)
                .filter(|(_, t)| **t == BoundaryTag::Cap(cap))
                .map(|(q, _)| *q)
                .collect();
            assert_eq!(quads.len(), 12);
            let mut verts: Vec<u32> = quads.iter().flatten().copied().collect();
            verts.sort_unstable();
            verts.dedup();
            assert!(
                verts
                    .iter()
                    .all(|&v| (p.positions[v as usize].x - x).abs() < 1e-12)
            );
            let mut edges: Vec<(u32, u32)> = quads
                .iter()
                .flat_map(|q| {
                    (0..4).map(move |k| (q[k].min(q[(k + 1) % 4]), q[k].max(q[(k + 1) % 4])))
                })
                .collect();
            edges.sort_unstable();
            edges.dedup();
            let chi = verts.len() as i64 - edges.len() as i64 + quads.len() as i64;
            assert_eq!(chi, 1, "cap {cap}");
        }
        // The outer surface is where it was: same enclosed volume, every hex positive.
        assert!((enclosed_volume(&p) - 1.0).abs() < 1e-12);
        let sum: f64 = (0..p.hexes.len()).map(|h| hex_volume(&p, h)).sum();
        assert!((sum - 1.0).abs() < 1e-12);
        assert!((0..p.hexes.len()).all(|h| hex_volume(&p, h) > 0.0));
        assert!(scaled_jacobians(&p).iter().all(|&s| s > 0.0));
        // A corner vertex moved diagonally by 0.25 × its mean edge (0.5): inside by 0.125/√2
        // in y and z, still on its cap.
        let corner = p.positions[0];
        let d = 0.125 / 2f64.sqrt();
        assert!(
            (corner - DVec3::new(0.0, d, d)).length() < 1e-12,
            "{corner}"
        );
    }

    #[test]
    fn padded_caps_give_a_closed_layer() {
        let m = block(2, 0.3);
        let opts = PadOptions {
            pad_caps: true,
            ..PadOptions::DEFAULT
        };
        let (p, stats) = pad(&m, &opts);
        assert_eq!(p.hexes.len(), 8 + 24);
        assert_eq!(stats.new_vertices, 26);
        assert_eq!(stats.side_quads, 0);
        let t = check_topology(&p);
        assert!(t.is_valid(), "{t:?}");
        assert_eq!((t.boundary_components, t.boundary_genus), (1, 0));
        // No hex with two boundary faces at all, and caps are still tagged (4 quads each).
        assert!(faces_on(&p, |_| true).iter().all(|&n| n <= 1));
        for cap in 0..2 {
            let n = p
                .boundary_tags
                .iter()
                .filter(|t| **t == BoundaryTag::Cap(cap))
                .count();
            assert_eq!(n, 4);
        }
        assert!(scaled_jacobians(&p).iter().all(|&s| s > 0.0));
    }

    #[test]
    fn too_thick_layers_are_limited_not_inverted() {
        let m = block(1, 0.0);
        let opts = PadOptions {
            thickness: 3.0,
            pad_caps: true,
            ..PadOptions::DEFAULT
        };
        let (p, stats) = pad(&m, &opts);
        assert!(stats.limited_vertices > 0, "{stats:?}");
        assert!(stats.min_fraction < 1.0);
        assert_eq!(stats.unresolved_hexes, 0);
        let sj = scaled_jacobians(&p);
        assert!(sj[0] >= 0.1, "{sj:?}");
        assert!(sj.iter().all(|&s| s > 0.0), "{sj:?}");
        assert!(check_topology(&p).is_valid());
    }

    /// A block of 2 × 2 × 2 cubes of side ½ padded with a layer so thick that every wall
    /// vertex moves `d` = ½ × thickness × fraction towards the axis: each old hex's section
    /// is a quarter square whose outer corner closes in on the axis, positive up to d = ½.
    fn pad_thick(thickness: f64) -> (HexMesh, PadStats, Vec<f64>) {
        let m = block(2, 0.0);
        let opts = PadOptions {
            thickness,
            pad_caps: false,
            ..PadOptions::DEFAULT
        };
        let (p, stats) = pad(&m, &opts);
        let sj = scaled_jacobians(&p);
        (p, stats, sj)
    }

    #[test]
    fn layers_stop_at_an_eighth_unless_a_hex_would_invert() {
        // At an eighth d = 0.49: the old hexes are valid but below the bound of 0.1, and the
        // layer stays there instead of halving on to a sixteenth (a sliver).
        let (p, stats, sj) = pad_thick(0.49 * 16.0);
        assert_eq!(stats.min_fraction, COARSE_FRACTION, "{stats:?}");
        let least_old = sj[..8].iter().copied().fold(f64::INFINITY, f64::min);
        assert!(least_old > 0.0 && least_old < 0.1, "{sj:?}");
        let low = sj[..8].iter().filter(|&&s| s < 0.1).count();
        assert_eq!(stats.low_hexes, low);
        assert!(low > 0);
        assert!(sj.iter().all(|&s| s > 0.0), "{sj:?}");
        assert_eq!(stats.unresolved_hexes, 0);
        assert!(check_topology(&p).is_valid());
        // At an eighth d = 0.55, past the axis: the old hexes would invert, so the layer is
        // halved once more, to d = 0.275, where they are above the bound again.
        let (p, stats, sj) = pad_thick(0.55 * 16.0);
        assert_eq!(stats.min_fraction, COARSE_FRACTION / 2.0, "{stats:?}");
        assert!(sj[..8].iter().all(|&s| s >= 0.1), "{sj:?}");
        assert_eq!(stats.low_hexes, 0);
        assert!(sj.iter().all(|&s| s > 0.0), "{sj:?}");
        assert!(check_topology(&p).is_valid());
    }

    #[test]
    fn bad_thickness_falls_back_and_empty_mesh_is_empty() {
        let m = block(2, 0.0);
        let (a, _) = pad(&m, &PadOptions::DEFAULT);
        for thickness in [f64::NAN, -1.0, 0.0, f64::INFINITY] {
            let (b, _) = pad(
                &m,
                &PadOptions {
                    thickness,
                    pad_caps: false,
                    ..PadOptions::DEFAULT
                },
            );
            assert_eq!(a, b);
        }
        let (e, s) = pad(&HexMesh::default(), &PadOptions::DEFAULT);
        assert_eq!(e, HexMesh::default());
        assert_eq!((s.padded_quads, s.min_fraction), (0, 1.0));
    }

    #[test]
    fn a_pinched_vertex_gets_one_outer_copy_per_fan() {
        // Two unit cubes touching at one vertex (id 7 of the first = id 0 of the second).
        let mut m = block(1, 0.0);
        let second = block(1, 0.0);
        let shift = DVec3::ONE;
        let remap = |v: u32| if v == 0 { 7 } else { v + 7 };
        m.positions
            .extend(second.positions[1..].iter().map(|p| *p + shift));
        m.hexes.push(second.hexes[0].map(remap));
        m.boundary_quads
            .extend(second.boundary_quads.iter().map(|q| q.map(remap)));
        m.boundary_tags
            .extend(std::iter::repeat_n(BoundaryTag::Wall, 6));
        let opts = PadOptions {
            pad_caps: true,
            ..PadOptions::DEFAULT
        };
        let (p, stats) = pad(&m, &opts);
        assert_eq!(stats.new_vertices, 16);
        // The two normals cancel at the pinch: it cannot move, no direction sees both cubes'
        // corners (a fold), and the 6 new hexes there are exempt.
        assert_eq!(stats.unmoved_vertices, 1);
        assert_eq!(stats.folded_vertices, 1);
        assert_eq!(stats.exempt_new_hexes, 6);
        assert_eq!(stats.unresolved_hexes, 0);
        let t = check_topology(&p);
        assert!(t.is_valid(), "{t:?}");
        assert_eq!(t.boundary_components, 2);
    }
}
