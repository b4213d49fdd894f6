//! Branches grown into the protrusions the contraction flattened away: a thin, flat limb (a
//! horse's ear) contracts into a sheet that the collapse folds into its parent's curve, so
//! the skeleton has no branch there and the mesh never reaches it.
//!
//! Such a limb keeps its shrinking-ball medial points: they lie outside every tube of the
//! skeleton by many times their own (small) radius. Where the shape there is narrower than it
//! is long (the rim of a flat or wide section is not), a branch is grown towards the farthest
//! of them from the nearest node whose path to it (straight, or bent through one medial
//! point) stays inside the surface; it stops half-way out, and the extension marches on.

use super::extend::ring;
use super::{Work, depth};
use crate::extract::query::SurfaceQuery;
use glam::DVec3;
use rayon::prelude::*;

/// A medial point counts as uncovered when it lies outside every tube by more than this ×
/// the diagonal of the surface's bounding box…
const GAP_MIN: f64 = 0.01;

/// … and by more than this × its own radius (the distance to the surface): the medial
/// points of a wide or flattened section lie off a round tube too, but within a few of
/// their radii of it, and the fit spreads the wall over them.
const GAP_PER_RADIUS: f64 = 3.0;

/// Most branches grown.
const MAX_BRANCHES: usize = 8;

/// Most clusters looked at.
const MAX_TRIES: usize = 32;

/// A protrusion is a limb when its section, half-way out, is narrower than this × its
/// length out of the tubes: the rim of a wide or flat section (a slab's edge, a bulging
/// torso) reaches as far, but its section there spreads along the slab.
pub(super) const WIDTH_PER_LENGTH: f64 = 1.0;

/// Nearest nodes tried as the root of a branch.
const ROOT_CANDIDATES: usize = 6;

/// Grows a branch towards each cluster of uncovered medial points ([`GAP_MIN`],
/// [`GAP_PER_RADIUS`]), the farthest first, from the nearest node that sees it from inside
/// ([`root_for`]), if the shape there is a limb ([`WIDTH_PER_LENGTH`]). The branch stops
/// half-way out of the tubes: the extension then marches along the limb to its tip. Returns
/// the branches grown.
pub(super) fn grow(g: &mut Work, query: &SurfaceQuery, medial: &[DVec3], diag: f64) -> usize {
    let uncovered = |g: &Work, m: DVec3, inside: f64| {
        let gap = gap_to_tubes(g, m);
        (gap > GAP_MIN * diag && gap > GAP_PER_RADIUS * inside).then_some(gap)
    };
    // Each: the point, how far outside the tubes, its depth inside the surface (every point
    // against every edge: in parallel).
    let mut left: Vec<(DVec3, f64, f64)> = medial
        .par_iter()
        .filter_map(|&m| {
            let inside = depth(query, m).0;
            (inside > 0.0)
                .then(|| uncovered(g, m, inside))
                .flatten()
                .map(|gap| (m, gap, inside))
        })
        .collect();
    let mut grown = 0;
    for _ in 0..MAX_TRIES {
        if grown == MAX_BRANCHES {
            break;
        }
        let Some(&(tip, gap, _)) = left.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
            break;
        };
        // The path's last leg starts at the bend, or at the root.
        let limb = root_for(g, query, medial, tip)
            .map(|(root, bend)| (root, bend, bend.unwrap_or(g.pos[root as usize])))
            .filter(|&(_, _, from)| {
                width_across(query, from, tip, half_out(from, tip, gap)) < WIDTH_PER_LENGTH * gap
            });
        let Some((root, bend, from)) = limb else {
            // Not a limb, or no node sees it from inside: its neighbours are left too.
            left.retain(|u| u.0.distance(tip) > gap);
            continue;
        };
        let out = tip - (tip - from).normalize_or_zero() * half_out(from, tip, gap);
        add_branch(g, query, root, bend, out);
        grown += 1;
        // The extension covers the limb's far half: its points are done with.
        left.retain(|&(m, _, inside)| m.distance(tip) > gap && uncovered(g, m, inside).is_some());
    }
    grown
}

/// How far `p` lies outside every tube of the curve (negative inside one).
fn gap_to_tubes(g: &Work, p: DVec3) -> f64 {
    g.other_tubes(p, &[])
        .map(|(d, r)| d - r)
        .fold(f64::INFINITY, f64::min)
}

/// The root of a branch to `tip` and the bend of its path, if any: among the
/// [`ROOT_CANDIDATES`] nodes nearest to `tip` (by distance less radius), the first whose
/// straight path to it lies inside the surface; failing that (a bent limb), the shortest
/// path through one medial point (at most [`BEND_PATHS`] tried per node, none longer than
/// [`BEND_DETOUR`] × the straight one).
fn root_for(
    g: &Work,
    query: &SurfaceQuery,
    medial: &[DVec3],
    tip: DVec3,
) -> Option<(u32, Option<DVec3>)> {
    let mut nodes: Vec<(f64, u32)> = g
        .alive_vertices()
        .filter(|&v| g.deg(v) > 0)
        .map(|v| (g.pos[v as usize].distance(tip) - g.radius[v as usize], v))
        .collect();
    nodes.sort_by(|a, b| a.0.total_cmp(&b.0));
    nodes.truncate(ROOT_CANDIDATES);
    if let Some(&(_, v)) = nodes
        .iter()
        .find(|&&(_, v)| path_inside(query, g.pos[v as usize], tip))
    {
        return Some((v, None));
    }
    nodes.iter().find_map(|&(_, v)| {
        let from = g.pos[v as usize];
        let straight = from.distance(tip);
        let mut bends: Vec<(f64, DVec3)> = medial
            .iter()
            .map(|&m| (from.distance(m) + m.distance(tip), m))
            .filter(|&(length, _)| length <= BEND_DETOUR * straight)
            .collect();
        bends.sort_by(|a, b| a.0.total_cmp(&b.0));
        bends
            .into_iter()
            .take(BEND_PATHS)
            .find(|&(_, m)| path_inside(query, m, tip) && path_inside(query, from, m))
            .map(|(_, m)| (v, Some(m)))
    })
}

/// Most bent paths [`root_for`] tries per node.
const BEND_PATHS: usize = 48;

/// A bent path is at most this × the straight one.
const BEND_DETOUR: f64 = 1.5;

/// Samples that test a path for lying inside.
const PATH_SAMPLES: usize = 128;

/// Whether the segment from `a` to `b` lies inside the surface at [`PATH_SAMPLES`] points.
fn path_inside(query: &SurfaceQuery, a: DVec3, b: DVec3) -> bool {
    (0..=PATH_SAMPLES).all(|i| depth(query, a.lerp(b, i as f64 / PATH_SAMPLES as f64)).0 > 0.0)
}

/// Adds the branch from `root` through `bend` (if any) to `tip`: joints about the root's
/// radius apart, each with the distance to the surface as its radius.
fn add_branch(g: &mut Work, query: &SurfaceQuery, root: u32, bend: Option<DVec3>, tip: DVec3) {
    let spacing = g.radius[root as usize].max(f64::MIN_POSITIVE);
    let mut last = root;
    for to in bend.into_iter().chain([tip]) {
        let from = g.pos[last as usize];
        let n = ((from.distance(to) / spacing).ceil() as usize).clamp(1, 64);
        for i in 1..=n {
            let p = from.lerp(to, i as f64 / n as f64);
            // No radius below half of its neighbour's, as for the curve's nodes.
            let r = query.distance(p).max(0.5 * g.radius[last as usize]);
            last = g.add(last, p, r);
        }
    }
}

/// The largest distance to the surface across the path from `root` to `tip` (eight rays),
/// at `back` from the tip (infinite where a ray meets nothing): the section's half-width
/// there.
pub(super) fn width_across(query: &SurfaceQuery, root: DVec3, tip: DVec3, back: f64) -> f64 {
    let Some(dir) = (tip - root).try_normalize() else {
        return f64::INFINITY;
    };
    let at = tip - dir * back;
    ring(dir)
        .map(|across| query.ray_hit(at, across).unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
}

/// Half of `gap`, the length of a protrusion from `from` out to `tip`, but at most half-way
/// from `from`: where its section is judged and its branch stops.
fn half_out(from: DVec3, tip: DVec3, gap: f64) -> f64 {
    0.5 * gap.min(tip.distance(from))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::shapes::segment;
    use crate::fit::SurfaceTarget;
    use crate::surface::TriangleSurface;

    /// The polygon `outline` (counter-clockwise in the xy plane, its fan from the first corner
    /// a triangulation) extruded from z = −`half` to `half`: a closed, outward surface.
    fn extruded(outline: &[[f64; 2]], half: f64) -> TriangleSurface {
        let n = outline.len() as u32;
        let mut positions = Vec::new();
        for z in [-half, half] {
            positions.extend(outline.iter().map(|&[x, y]| DVec3::new(x, y, z)));
        }
        let mut triangles = Vec::new();
        for i in 1..n - 1 {
            triangles.push([0, i + 1, i]);
            triangles.push([n, n + i, n + i + 1]);
        }
        for i in 0..n {
            let j = (i + 1) % n;
            triangles.push([i, j, n + j]);
            triangles.push([i, n + j, n + i]);
        }
        TriangleSurface {
            positions,
            triangles,
        }
    }

    /// A bar 4 long, 1 tall and 0.2 thick along x, with a fin `width` wide standing on its
    /// middle up to y = 2; the bar's axis as a curve of radius 0.5 (its tube holds the bar);
    /// the fin's mid-line as medial points.
    fn bar_with_fin(width: f64) -> (TriangleSurface, Work, Vec<DVec3>) {
        let (l, r) = (2.0 - 0.5 * width, 2.0 + 0.5 * width);
        let outline = [
            [0.0, -0.5],
            [4.0, -0.5],
            [4.0, 0.5],
            [r, 0.5],
            [r, 2.0],
            [l, 2.0],
            [l, 0.5],
            [0.0, 0.5],
        ];
        let surface = extruded(&outline, 0.1);
        let axis = segment(DVec3::new(0.2, 0.0, 0.0), DVec3::new(3.8, 0.0, 0.0), 36);
        let n = axis.len();
        let g = Work {
            radius: vec![0.5; n],
            adj: (0..n as u32)
                .map(|v| {
                    [v.checked_sub(1), (v + 1 < n as u32).then_some(v + 1)]
                        .into_iter()
                        .flatten()
                        .collect()
                })
                .collect(),
            alive: vec![true; n],
            pos: axis,
        };
        let medial = (0..28)
            .map(|i| DVec3::new(2.0, 0.6 + 0.05 * i as f64, 0.0))
            .collect();
        (surface, g, medial)
    }

    #[test]
    fn a_thin_limb_gets_a_branch_half_way_out() {
        let (surface, mut g, medial) = bar_with_fin(0.5);
        let target = SurfaceTarget::new(&surface).unwrap();
        let query = SurfaceQuery::new(&surface.positions, &target);
        let nodes = g.pos.len();
        assert_eq!(grow(&mut g, &query, &medial, surface.bbox_diagonal()), 1);
        // The branch leaves the axis at the fin and stops half-way out of the tube: the
        // farthest medial point is 1.45 outside, so at y = 1.95 − 0.725.
        let grown: Vec<DVec3> = g.pos[nodes..].to_vec();
        assert!(!grown.is_empty());
        let end = grown.iter().map(|p| p.y).fold(0.0, f64::max);
        assert!((end - 1.225).abs() < 1e-9, "{end}");
        for p in &grown {
            assert!((p.x - 2.0).abs() < 1e-9 && p.z.abs() < 1e-9, "{p}");
        }
        let root = g.adj[nodes][0];
        assert!((root as usize) < nodes && (g.pos[root as usize].x - 2.0).abs() < 1e-9);
        assert_eq!(g.deg(root), 3);
        // Radii: the distance to the surface, never below half of the one before.
        for v in nodes..g.pos.len() {
            let before = g.adj[v].iter().map(|&w| w as usize).min().unwrap();
            let r = g.radius[v];
            assert!(r >= 0.5 * g.radius[before] - 1e-12);
            assert!(r == query.distance(g.pos[v]) || r == 0.5 * g.radius[before]);
        }
    }

    #[test]
    fn a_wide_flat_rim_is_no_limb() {
        // As far out, but wider than long: the rim of a flat section (a slab's edge).
        let (surface, mut g, medial) = bar_with_fin(3.6);
        let target = SurfaceTarget::new(&surface).unwrap();
        let query = SurfaceQuery::new(&surface.positions, &target);
        let nodes = g.pos.len();
        // The medial points are outside the tubes and in view of the axis.
        let tip = medial[medial.len() - 1];
        assert!(gap_to_tubes(&g, tip) > 1.4);
        assert!(root_for(&g, &query, &medial, tip).is_some());
        assert_eq!(grow(&mut g, &query, &medial, surface.bbox_diagonal()), 0);
        assert_eq!(g.pos.len(), nodes);
    }

    /// `g` with a branch from its node at x = 2 straight up to y = `tip`; returns its leaf.
    fn with_spur(g: &mut Work, tip: f64) -> u32 {
        let junction = g
            .alive_vertices()
            .find(|&v| (g.pos[v as usize].x - 2.0).abs() < 1e-9)
            .unwrap();
        let mut last = junction;
        for y in [0.5, 1.0, tip] {
            last = g.add(last, DVec3::new(2.0, y, 0.0), 0.1);
        }
        last
    }

    #[test]
    fn a_spur_into_a_wide_rim_is_pruned_and_a_limb_kept() {
        // The parent module's rim pruning: 1.5 up, three quarters of the way out the wide
        // fin spreads 1.8 to either side, the narrow one 0.25.
        for (width, pruned) in [(3.6, true), (0.5, false)] {
            let (surface, mut g, _) = bar_with_fin(width);
            let target = SurfaceTarget::new(&surface).unwrap();
            let query = SurfaceQuery::new(&surface.positions, &target);
            let leaf = with_spur(&mut g, 1.5);
            let removed = super::super::prune_rims(&mut g, &query);
            assert_eq!(removed, usize::from(pruned), "fin {width}");
            assert_eq!(g.alive[leaf as usize], !pruned, "fin {width}");
            // The bar's own ends stay: the junction lost its spur, or kept all three.
            let leaves = g.alive_vertices().filter(|&v| g.deg(v) == 1).count();
            assert_eq!(leaves, 2 + usize::from(!pruned), "fin {width}");
        }
    }

    #[test]
    fn covered_medial_points_grow_nothing() {
        // Medial points on the bar's axis lie inside its tube.
        let (surface, mut g, _) = bar_with_fin(0.5);
        let target = SurfaceTarget::new(&surface).unwrap();
        let query = SurfaceQuery::new(&surface.positions, &target);
        let medial: Vec<DVec3> = g.pos.clone();
        assert_eq!(grow(&mut g, &query, &medial, surface.bbox_diagonal()), 0);
    }
}
