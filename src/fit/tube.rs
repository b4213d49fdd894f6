//! The tube implied by a skeleton: the smooth union of the round cones of its edges.
//!
//! Each edge (a, b) with radii (r_a, r_b) contributes φ_e(p) = |p − q(t)| − r(t), where q(t)
//! is the closest point of the segment and r(t) the interpolated radius; the tube is
//! φ = smin_k over branches of (min over the branch's edges of φ_e) ≤ 0: within a branch the
//! cones meet smoothly already, across branches a polynomial smooth minimum, of blend width k
//! a fraction of the local radius, fillets the junction so that no crease pins the boundary
//! hexes there. Queries only look at the edges of a uniform grid cell.

use super::Target;
use crate::skeleton::Skeleton;
use glam::DVec3;
use rustc_hash::FxHashMap;

/// Branches a query tracks separately (see [`TubeTarget::phi_gradient`]).
const BRANCH_SLOTS: usize = 16;

/// The tube of a skeleton, as an implicit surface.
#[derive(Debug, Clone)]
pub struct TubeTarget {
    a: Vec<DVec3>,
    b: Vec<DVec3>,
    ra: Vec<f64>,
    rb: Vec<f64>,
    /// Branch of each edge.
    branch: Vec<u32>,
    /// Blend width of the smooth union, relative to the radius.
    blend: f64,
    /// Midpoint of each edge, and its reach: half its length plus its larger radius, so that
    /// φ_e(p) ≥ |p − mid| − reach (the bound that lets queries skip far edges).
    mid: Vec<DVec3>,
    reach: Vec<f64>,
    cell: f64,
    origin: DVec3,
    /// Fx-hashed: queries look cells up millions of times.
    grid: FxHashMap<(i64, i64, i64), Cell>,
}

/// The edges listed in one grid cell.
#[derive(Debug, Clone, Default)]
struct Cell {
    edges: Vec<u32>,
    /// Largest blend width of its edges.
    blend_max: f64,
    /// Largest reach of its edges.
    reach_max: f64,
    /// Largest radius of its edges ([`TubeTarget::scale`]).
    radius_max: f64,
    /// Whether its edges come from more branches than a query's fixed buffer holds.
    crowded: bool,
}

impl TubeTarget {
    /// The tube of `skeleton`, with smooth-union blend `blend × radius` (e.g. 0.15).
    pub fn new(skeleton: &Skeleton, blend: f64) -> TubeTarget {
        let n = skeleton.edges.len();
        let (mut a, mut b, mut ra, mut rb) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        let mut reaches = Vec::with_capacity(n);
        for &[i, j] in &skeleton.edges {
            let (pi, pj) = (
                skeleton.positions[i as usize],
                skeleton.positions[j as usize],
            );
            a.push(pi);
            b.push(pj);
            ra.push(skeleton.radii[i as usize]);
            rb.push(skeleton.radii[j as usize]);
            let r = skeleton.radii[i as usize].max(skeleton.radii[j as usize]);
            reaches.push((pi - pj).length() + 2.0 * r * (2.0 + blend));
        }
        // Cells about the size of a typical edge's reach (the median: radii can vary 50×);
        // each edge is listed in every cell its expanded box touches, so a query needs only
        // its own cell.
        let mut sorted = reaches.clone();
        sorted.sort_by(f64::total_cmp);
        let cell = sorted
            .get(sorted.len() / 2)
            .copied()
            .unwrap_or(1.0)
            .max(f64::MIN_POSITIVE);
        let origin = skeleton
            .positions
            .iter()
            .fold(DVec3::splat(f64::INFINITY), |m, p| m.min(*p));
        let mut branch = vec![0u32; n];
        for (i, br) in crate::skeleton::branches(skeleton).iter().enumerate() {
            for &e in &br.edges {
                branch[e as usize] = i as u32;
            }
        }
        let mid = (0..n).map(|e| 0.5 * (a[e] + b[e])).collect();
        let reach = (0..n)
            .map(|e| 0.5 * (b[e] - a[e]).length() + ra[e].max(rb[e]))
            .collect();
        let mut t = TubeTarget {
            a,
            b,
            ra,
            rb,
            branch,
            blend,
            mid,
            reach,
            cell,
            origin,
            grid: FxHashMap::default(),
        };
        for e in 0..n {
            let reach = t.ra[e].max(t.rb[e]) * (2.0 + blend);
            let lo = t.a[e].min(t.b[e]) - DVec3::splat(reach);
            let hi = t.a[e].max(t.b[e]) + DVec3::splat(reach);
            let (l, h) = (t.key(lo), t.key(hi));
            for x in l.0..=h.0 {
                for y in l.1..=h.1 {
                    for z in l.2..=h.2 {
                        t.grid.entry((x, y, z)).or_default().edges.push(e as u32);
                    }
                }
            }
        }
        for cell in t.grid.values_mut() {
            let mut branches: Vec<u32> = cell.edges.iter().map(|&e| t.branch[e as usize]).collect();
            branches.sort_unstable();
            branches.dedup();
            cell.crowded = branches.len() > BRANCH_SLOTS;
            for &e in &cell.edges {
                let e = e as usize;
                cell.blend_max = cell.blend_max.max(t.blend * 0.5 * (t.ra[e] + t.rb[e]));
                cell.reach_max = cell.reach_max.max(t.reach[e]);
                cell.radius_max = cell.radius_max.max(t.ra[e].max(t.rb[e]));
            }
        }
        t
    }

    fn key(&self, p: DVec3) -> (i64, i64, i64) {
        let q = ((p - self.origin) / self.cell).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    }

    /// φ_e and its gradient.
    #[inline]
    fn edge_distance(&self, e: usize, p: DVec3) -> (f64, DVec3) {
        let (a, b) = (self.a[e], self.b[e]);
        let ab = b - a;
        let l2 = ab.length_squared().max(f64::MIN_POSITIVE);
        let raw = (p - a).dot(ab) / l2;
        let t = raw.clamp(0.0, 1.0);
        let dr = self.rb[e] - self.ra[e];
        let r = self.ra[e] + dr * t;
        let d = p - (a + ab * t);
        let len = d.length();
        let radial = if len > 0.0 { d / len } else { DVec3::ZERO };
        // Inside the segment's span, the radius also changes with p along the axis.
        let along = if raw > 0.0 && raw < 1.0 {
            ab * (dr / l2)
        } else {
            DVec3::ZERO
        };
        (len - r, radial - along)
    }

    /// The implicit function φ (≈ signed distance, negative inside) and its gradient.
    pub fn phi_gradient(&self, p: DVec3) -> (f64, DVec3) {
        let Some(cell) = self.grid.get(&self.key(p)) else {
            return (f64::INFINITY, DVec3::ZERO);
        };
        // Only the edges that can change the result are measured: a branch whose nearest cone
        // is at least one blend width beyond the nearest of all adds nothing to the smooth
        // union (its weight h is 0), and φ_e ≥ |p − mid_e| − reach_e bounds a cone's distance
        // from below. The nearest distance met so far bounds the nearest of all from above;
        // the margin covers rounding, so the value is the one over all the cell's edges. A
        // crowded cell takes every edge: which branches fill the buffer depends on all of them.
        let crowded = cell.crowded;
        let margin = cell.blend_max + 1e-7 * cell.reach_max;
        // The cone of the nearest midpoint bounds the nearest distance from the start.
        let seed = if crowded {
            f64::INFINITY
        } else {
            let mut best = (f64::INFINITY, usize::MAX);
            for &e in &cell.edges {
                let d2 = (p - self.mid[e as usize]).length_squared();
                if d2 < best.0 {
                    best = (d2, e as usize);
                }
            }
            if best.1 == usize::MAX {
                f64::INFINITY
            } else {
                self.edge_distance(best.1, p).0
            }
        };
        self.phi_gradient_of(p, cell.edges.iter().copied(), |e, nearest_so_far| {
            if crowded {
                return true;
            }
            let r = nearest_so_far.min(seed) + margin + self.reach[e];
            !(r <= 0.0 || (p - self.mid[e]).length_squared() >= r * r)
        })
    }

    /// The smooth union over the `edges` of one cell (in order) that `wanted(e, nearest)`
    /// keeps, `nearest` the smallest edge distance so far.
    fn phi_gradient_of(
        &self,
        p: DVec3,
        edges: impl Iterator<Item = u32>,
        wanted: impl Fn(usize, f64) -> bool,
    ) -> (f64, DVec3) {
        // (branch, distance, gradient, blend) of the nearest cone of each branch in the cell.
        // A fixed buffer: cells rarely see more than a few branches; beyond it the extra ones
        // join the plain minimum of the last entry.
        let mut per_branch = [(u32::MAX, f64::INFINITY, DVec3::ZERO, 0.0f64); BRANCH_SLOTS];
        let mut count = 0;
        let mut nearest = f64::INFINITY;
        for e in edges {
            let e = e as usize;
            if !wanted(e, nearest) {
                continue;
            }
            let (de, ge) = self.edge_distance(e, p);
            nearest = nearest.min(de);
            let k = self.blend * 0.5 * (self.ra[e] + self.rb[e]);
            let b = self.branch[e];
            let slot = match per_branch[..count].iter().position(|x| x.0 == b) {
                Some(i) => i,
                None if count < per_branch.len() => {
                    count += 1;
                    count - 1
                }
                None => count - 1,
            };
            if de < per_branch[slot].1 {
                per_branch[slot] = (b, de, ge, k);
            }
        }
        let list = &mut per_branch[..count];
        list.sort_by(|x, y| x.1.total_cmp(&y.1));
        let mut acc: Option<(f64, DVec3)> = None;
        for &(_, de, ge, k) in list.iter() {
            acc = Some(match acc {
                None => (de, ge),
                Some((d, g)) => smooth_min(d, g, de, ge, k),
            });
        }
        acc.unwrap_or((f64::INFINITY, DVec3::ZERO))
    }

    /// The implicit function φ (≈ signed distance, negative inside).
    pub fn phi(&self, p: DVec3) -> f64 {
        self.phi_gradient(p).0
    }

    /// The local radius scale near `p` (largest radius of the edges of its cell).
    fn scale(&self, p: DVec3) -> f64 {
        self.grid
            .get(&self.key(p))
            .map_or(1.0, |cell| cell.radius_max)
            .max(f64::MIN_POSITIVE)
    }
}

/// Polynomial smooth minimum of (a, ∇a) and (b, ∇b) with blend width k, and its gradient.
fn smooth_min(a: f64, ga: DVec3, b: f64, gb: DVec3, k: f64) -> (f64, DVec3) {
    let h = if k > 0.0 {
        (k - (a - b).abs()).max(0.0) / k
    } else {
        0.0
    };
    // d smin/d(min) = 1 − h/2, d smin/d(other) = h/2.
    let (m, gm, go) = if a <= b { (a, ga, gb) } else { (b, gb, ga) };
    (m - h * h * k * 0.25, gm * (1.0 - 0.5 * h) + go * (0.5 * h))
}

impl Target for TubeTarget {
    fn closest(&self, p: DVec3) -> (DVec3, DVec3) {
        let x = self.closest_point(p);
        (x, self.phi_gradient(x).1.normalize_or_zero())
    }

    fn closest_point(&self, p: DVec3) -> DVec3 {
        let scale = self.scale(p);
        let mut x = p;
        // Newton steps along the gradient: φ is close to a distance, so 2–4 suffice.
        for _ in 0..8 {
            let (f, g) = self.phi_gradient(x);
            let g2 = g.length_squared();
            if !f.is_finite() || g2 < 1e-24 {
                break;
            }
            let step = g * (f / g2);
            x -= step;
            if step.length() < 1e-12 * scale {
                break;
            }
        }
        x
    }

    fn signed_distance(&self, p: DVec3) -> f64 {
        self.phi(p)
    }

    fn normal(&self, p: DVec3) -> DVec3 {
        self.phi_gradient(p).1.normalize_or_zero()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences_at_a_junction() {
        // A Y with radius varying along one arm.
        let s = Skeleton {
            positions: vec![
                DVec3::ZERO,
                DVec3::new(5.0, 0.0, 0.0),
                DVec3::new(-2.5, 4.3, 0.0),
                DVec3::new(-2.5, -4.3, 0.0),
            ],
            radii: vec![1.0, 0.5, 1.0, 1.0],
            edges: vec![[0, 1], [0, 2], [0, 3]],
        };
        let t = TubeTarget::new(&s, 0.15);
        for p in [
            DVec3::new(2.0, 0.9, 0.2),
            DVec3::new(0.5, 1.1, -0.3),
            DVec3::new(-0.2, 0.3, 1.0),
        ] {
            let (_, g) = t.phi_gradient(p);
            let h = 1e-6;
            let fd = DVec3::new(
                t.phi(p + DVec3::X * h) - t.phi(p - DVec3::X * h),
                t.phi(p + DVec3::Y * h) - t.phi(p - DVec3::Y * h),
                t.phi(p + DVec3::Z * h) - t.phi(p - DVec3::Z * h),
            ) / (2.0 * h);
            assert!((g - fd).length() < 1e-5, "{g:?} vs {fd:?}");
        }
    }

    #[test]
    fn skipping_far_edges_leaves_the_value_unchanged() {
        // A star of 7 branches of varying radius: cells with many edges of several branches.
        let mut s = Skeleton::default();
        s.positions.push(DVec3::ZERO);
        s.radii.push(1.0);
        for b in 0..7 {
            let a = b as f64 * 0.9;
            let dir = DVec3::new(a.cos(), a.sin(), 0.3 * (b as f64 - 3.0)).normalize();
            for i in 1..=12 {
                s.positions.push(dir * i as f64 * 0.8);
                s.radii.push(1.0 - 0.06 * i as f64 + 0.05 * b as f64);
                let prev = if i == 1 {
                    0
                } else {
                    s.positions.len() as u32 - 2
                };
                s.edges.push([prev, s.positions.len() as u32 - 1]);
            }
        }
        let t = TubeTarget::new(&s, 0.15);
        let mut rng = crate::random::XorShift64::new(7);
        let mut skipped = 0;
        for _ in 0..4000 {
            let p = DVec3::new(rng.centered(), rng.centered(), rng.centered()) * 24.0;
            let Some(cell) = t.grid.get(&t.key(p)) else {
                continue;
            };
            let all = t.phi_gradient_of(p, cell.edges.iter().copied(), |_, _| true);
            let pruned = t.phi_gradient(p);
            assert!(all == pruned, "{p:?}: {all:?} vs {pruned:?}");
            let reach = cell.blend_max + 1e-7 * cell.reach_max;
            skipped += cell
                .edges
                .iter()
                .filter(|&&e| {
                    (p - t.mid[e as usize]).length() - t.reach[e as usize] > all.0 + reach
                })
                .count();
        }
        // The test means something only if edges were skipped.
        assert!(skipped > 1000, "{skipped}");
    }

    #[test]
    fn straight_tube_projects_onto_its_cylinder() {
        let s = Skeleton {
            positions: (0..=10).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect(),
            radii: vec![2.0; 11],
            edges: (0..10).map(|i| [i, i + 1]).collect(),
        };
        let t = TubeTarget::new(&s, 0.15);
        for p in [DVec3::new(5.0, 0.5, 0.3), DVec3::new(3.3, -4.0, 1.0)] {
            let (q, n) = t.closest(p);
            assert_eq!(t.closest_point(p), q);
            let radial = DVec3::new(0.0, p.y, p.z).normalize();
            assert!(
                (q - DVec3::new(p.x, 0.0, 0.0) - 2.0 * radial).length() < 1e-3,
                "{q:?}"
            );
            assert!((n - radial).length() < 1e-3);
            assert!(t.phi(q).abs() < 1e-8);
        }
        assert!(t.phi(DVec3::new(5.0, 0.0, 0.0)) < -1.9);
    }
}
