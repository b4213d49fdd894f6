//! Resampling: edge lengths follow the local radius.
//!
//! Input: a validated [`Skeleton`]. Output: a new skeleton with the same branching points,
//! extremities and sharp bends (same order, first in the vertex list) and new joints between
//! them, spaced
//! so that each edge is about `sampling × radius` long. Too dense branches are decimated by the
//! same rule, since joints are placed anew along the original polyline. Radii are interpolated.

use super::{Skeleton, branches_between};
use glam::DVec3;
use std::collections::HashMap;

/// Options of [`resample`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ResampleOptions {
    /// Target edge length in units of the local radius. Default value: 1.0.
    pub sampling: f64,
    /// Minimum distance from a branching point to its first joint, in units of the branching
    /// point's radius: nearer joints are dropped, so that the chunk leaving a branching point
    /// starts outside its connection sphere. Default value: 1.25.
    pub clearance: f64,
    /// Joints where the skeleton turns by more than this angle (degrees) are kept, with the
    /// same clearance as branching points: such a bend is meshed as an elbow. Default value:
    /// 60.
    pub sharp_bend_deg: f64,
}

impl ResampleOptions {
    /// The defaults.
    pub const DEFAULT: ResampleOptions = ResampleOptions {
        sampling: 1.0,
        clearance: 1.25,
        sharp_bend_deg: 60.0,
    };
}

impl Default for ResampleOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Resamples every branch of `skeleton` (see the module documentation).
pub fn resample(skeleton: &Skeleton, opts: &ResampleOptions) -> Skeleton {
    let degrees = skeleton.degrees();
    let incident = skeleton.incident_edges();
    let cos_sharp = (180.0f64 - opts.sharp_bend_deg).to_radians().cos();
    // Kept vertices: branch ends, and joints at a sharp bend.
    let kept: Vec<bool> = (0..skeleton.positions.len())
        .map(|v| {
            degrees[v] != 2 || {
                let x = skeleton.positions[v];
                let [d0, d1] = [0, 1].map(|k| {
                    let [a, b] = skeleton.edges[incident[v][k] as usize];
                    let w = if a as usize == v { b } else { a };
                    (skeleton.positions[w as usize] - x).normalize_or_zero()
                });
                d0.dot(d1) > cos_sharp
            }
        })
        .collect();
    let branch_list = branches_between(skeleton, &kept);
    // Keep the branch ends, renumbered in their original order.
    let mut new_index = vec![u32::MAX; skeleton.positions.len()];
    let mut out = Skeleton::default();
    for (v, &keep) in kept.iter().enumerate() {
        if keep {
            new_index[v] = out.positions.len() as u32;
            out.positions.push(skeleton.positions[v]);
            out.radii.push(skeleton.radii[v]);
        }
    }
    // Branches sharing both ends need two edges at least, or they would become one edge twice.
    let mut end_pairs: HashMap<(u32, u32), usize> = HashMap::new();
    for b in &branch_list {
        let (a, z) = (b.vertices[0], b.vertices[b.vertices.len() - 1]);
        *end_pairs.entry((a.min(z), a.max(z))).or_default() += 1;
    }
    let sampling = effective_sampling(opts);
    let reach = junction_reach(skeleton, &branch_list, &kept, &degrees);
    for (bi, b) in branch_list.iter().enumerate() {
        let pts: Vec<DVec3> = b
            .vertices
            .iter()
            .map(|&v| skeleton.positions[v as usize])
            .collect();
        let rad: Vec<f64> = b
            .vertices
            .iter()
            .map(|&v| skeleton.radii[v as usize])
            .collect();
        let (a, z) = (b.vertices[0], b.vertices[b.vertices.len() - 1]);
        let min_edges = if b.closed || a == z {
            3
        } else if end_pairs[&(a.min(z), a.max(z))] > 1 {
            2
        } else {
            1
        };
        let joints = place_joints(&pts, &rad, sampling, min_edges);
        // Drop joints too close to a branching end (only when that keeps enough edges).
        let branching = |v: u32| !b.closed && degrees[v as usize] != 1 && kept[v as usize];
        let mut joints = joints;
        let keep_min = min_edges.saturating_sub(1);
        if branching(a) {
            let limit = (opts.clearance * rad[0]).max(reach[bi][0]);
            while joints.len() > keep_min && (joints[0].0 - pts[0]).length() < limit {
                joints.remove(0);
            }
        }
        if branching(z) {
            let limit = (opts.clearance * rad[rad.len() - 1]).max(reach[bi][1]);
            let end = pts[pts.len() - 1];
            while joints.len() > keep_min
                && joints.last().is_some_and(|j| (j.0 - end).length() < limit)
            {
                joints.pop();
            }
        }
        let start = if b.closed {
            // A pure cycle has no kept vertex: its first joint plays that role.
            new_index[a as usize] = out.positions.len() as u32;
            out.positions.push(pts[0]);
            out.radii.push(rad[0]);
            new_index[a as usize]
        } else {
            new_index[a as usize]
        };
        let mut prev = start;
        for (p, r) in joints {
            let id = out.positions.len() as u32;
            out.positions.push(p);
            out.radii.push(r);
            out.edges.push([prev, id]);
            prev = id;
        }
        out.edges.push([prev, new_index[z as usize]]);
    }
    out
}

/// For each branch end at a branching point, the distance along the branch at which its tube
/// leaves the tubes of the other branches there (0 at other ends). Two tubes of radii rᵢ, rⱼ
/// whose axes leave a point at an angle θ overlap up to an axial distance of about
/// (rᵢ + rⱼ) / (2 tan(θ/2)): 1 r at a right angle, 4.5 r at 25°. A chunk starting before that
/// would cut into its neighbour's, so the first joint must lie beyond it.
fn junction_reach(
    skeleton: &Skeleton,
    branch_list: &[super::Branch],
    kept: &[bool],
    degrees: &[u32],
) -> Vec<[f64; 2]> {
    // Direction of each branch end: towards the polyline point about two radii away, so that
    // the first, possibly tiny, edge of a dense skeleton does not decide it.
    let mut ends: HashMap<u32, Vec<Reach>> = HashMap::new();
    for (bi, b) in branch_list.iter().enumerate() {
        if b.closed {
            continue;
        }
        for end in 0..2 {
            let seq: Vec<u32> = if end == 0 {
                b.vertices.clone()
            } else {
                b.vertices.iter().rev().copied().collect()
            };
            let v = seq[0];
            if degrees[v as usize] < 3 || !kept[v as usize] {
                continue;
            }
            let x = skeleton.positions[v as usize];
            let r = skeleton.radii[v as usize];
            let (mut far, mut far_r) = (x, r);
            for &w in &seq[1..] {
                if (far - x).length() >= 2.0 * r {
                    break;
                }
                (far, far_r) = (skeleton.positions[w as usize], skeleton.radii[w as usize]);
            }
            let end = Reach {
                branch: bi,
                end,
                direction: (far - x).normalize_or_zero(),
                radius: far_r.min(r),
            };
            ends.entry(v).or_default().push(end);
        }
    }
    let mut reach = vec![[0.0; 2]; branch_list.len()];
    for list in ends.values() {
        for a in list {
            let mut worst: f64 = 0.0;
            for b in list {
                if (a.branch, a.end) == (b.branch, b.end) {
                    continue;
                }
                let half = 0.5 * a.direction.dot(b.direction).clamp(-1.0, 1.0).acos();
                let r = 0.5 * (a.radius + b.radius);
                // Nearly parallel branches would push the joint away without bound.
                let t = if half > 1e-3 {
                    r / half.tan()
                } else {
                    f64::INFINITY
                };
                worst = worst.max(t.min(20.0 * r));
            }
            reach[a.branch][a.end] = 1.1 * worst;
        }
    }
    reach
}

/// A branch end at a branching point, as [`junction_reach`] sees it.
struct Reach {
    branch: usize,
    end: usize,
    /// Unit direction of the branch leaving the branching point.
    direction: DVec3,
    /// Radius of the branch near the branching point.
    radius: f64,
}

/// Joints (position, radius) strictly inside the polyline, evenly spaced in ∫ ds / (s·r).
/// The sampling [`resample`] uses: the option, or 1 when it is not a positive number.
fn effective_sampling(opts: &ResampleOptions) -> f64 {
    if opts.sampling.is_finite() && opts.sampling > 0.0 {
        opts.sampling
    } else {
        1.0
    }
}

/// Upper estimate of the vertex count [`resample`] gives with these options: each edge cut
/// into pieces of `sampling` times its smaller end radius. Plain arithmetic, so it can be
/// checked against a limit before anything is allocated (an edge 1e200 radii long would ask
/// for that many joints).
pub fn resampled_vertex_estimate(skeleton: &Skeleton, opts: &ResampleOptions) -> f64 {
    let sampling = effective_sampling(opts);
    let mut n = skeleton.positions.len() as f64;
    for &[a, b] in &skeleton.edges {
        let (a, b) = (a as usize, b as usize);
        let len = skeleton.positions[a].distance(skeleton.positions[b]);
        let r = skeleton.radii[a].min(skeleton.radii[b]);
        n += (len / (sampling * r)).ceil();
    }
    n
}

fn place_joints(pts: &[DVec3], rad: &[f64], sampling: f64, min_edges: usize) -> Vec<(DVec3, f64)> {
    // Cumulative measure at each polyline vertex; r is linear along each segment.
    let mut measure = vec![0.0; pts.len()];
    for i in 1..pts.len() {
        let len = (pts[i] - pts[i - 1]).length();
        let (r0, r1) = (rad[i - 1], rad[i]);
        let m = if (r1 - r0).abs() <= 1e-9 * r0.max(r1) {
            len / r0
        } else {
            len * (r1 / r0).ln() / (r1 - r0)
        };
        measure[i] = measure[i - 1] + m / sampling;
    }
    let total = measure[pts.len() - 1];
    let n = (total.round() as usize).max(min_edges).max(1);
    let mut out = Vec::with_capacity(n.saturating_sub(1));
    let mut seg = 1;
    for k in 1..n {
        let target = total * k as f64 / n as f64;
        while seg < pts.len() - 1 && measure[seg] < target {
            seg += 1;
        }
        let (m0, m1) = (measure[seg - 1], measure[seg]);
        let t = if m1 > m0 {
            ((target - m0) / (m1 - m0)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let (r0, r1) = (rad[seg - 1], rad[seg]);
        // Invert the measure within the segment: with r linear, m(t) is logarithmic in r.
        let t = if (r1 - r0).abs() <= 1e-9 * r0.max(r1) {
            t
        } else {
            let r = r0 * (r1 / r0).powf(t);
            (r - r0) / (r1 - r0)
        };
        out.push((pts[seg - 1].lerp(pts[seg], t), r0 + (r1 - r0) * t));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, len: f64, r: f64) -> Skeleton {
        Skeleton {
            positions: (0..=n)
                .map(|i| DVec3::new(len * i as f64 / n as f64, 0.0, 0.0))
                .collect(),
            radii: vec![r; n + 1],
            edges: (0..n as u32).map(|i| [i, i + 1]).collect(),
        }
    }

    #[test]
    fn dense_line_is_decimated() {
        let s = resample(&line(200, 10.0, 1.0), &ResampleOptions::DEFAULT);
        assert_eq!(s.edges.len(), 10);
        for &[a, b] in &s.edges {
            let l = (s.positions[a as usize] - s.positions[b as usize]).length();
            assert!((l - 1.0).abs() < 1e-9, "{l}");
        }
    }

    #[test]
    fn sparse_line_is_refined_with_sampling() {
        let s = resample(
            &line(1, 10.0, 1.0),
            &ResampleOptions {
                sampling: 0.5,
                ..ResampleOptions::DEFAULT
            },
        );
        assert_eq!(s.edges.len(), 20);
    }

    #[test]
    fn radius_varying_spacing_follows_radius() {
        let mut s = line(1, 10.0, 1.0);
        s.radii = vec![0.5, 2.0];
        let r = resample(&s, &ResampleOptions::DEFAULT);
        // Edge length over mean radius stays about the same everywhere.
        for &[a, b] in &r.edges {
            let l = (r.positions[a as usize] - r.positions[b as usize]).length();
            let rr = 0.5 * (r.radii[a as usize] + r.radii[b as usize]);
            assert!((l / rr - 1.0).abs() < 0.25, "{}", l / rr);
        }
    }

    #[test]
    fn cycle_keeps_at_least_three_edges() {
        // A smooth 12-gon (30° turns, no sharp bend) whose length is only ~1.3 radii.
        let n = 12;
        let s = Skeleton {
            positions: (0..n)
                .map(|i| {
                    let a = i as f64 * std::f64::consts::TAU / n as f64;
                    DVec3::new(a.cos(), a.sin(), 0.0)
                })
                .collect(),
            radii: vec![5.0; n],
            edges: (0..n as u32).map(|i| [i, (i + 1) % n as u32]).collect(),
        };
        let r = resample(&s, &ResampleOptions::DEFAULT);
        assert_eq!(r.edges.len(), 3);
        assert_eq!(r.cycle_count(), 1);
    }

    #[test]
    fn first_joints_of_tight_branches_lie_beyond_their_overlap() {
        // Two branches 25° apart and one opposite, radius 1, length 20.
        let half = 12.5f64.to_radians();
        let dirs = [
            DVec3::new(half.cos(), half.sin(), 0.0),
            DVec3::new(half.cos(), -half.sin(), 0.0),
            DVec3::new(-1.0, 0.0, 0.0),
        ];
        let mut sk = Skeleton::default();
        sk.positions.push(DVec3::ZERO);
        sk.radii.push(1.0);
        for d in dirs {
            sk.positions.push(d * 20.0);
            sk.radii.push(1.0);
            sk.edges.push([0, sk.positions.len() as u32 - 1]);
        }
        let out = resample(&sk, &ResampleOptions::DEFAULT);
        let first = |d: DVec3| {
            out.positions
                .iter()
                .skip(1)
                .filter(|p| p.normalize().dot(d) > 0.999)
                .map(|p| p.length())
                .fold(f64::INFINITY, f64::min)
        };
        // Tubes 25° apart overlap up to 1 / tan(12.5°) ≈ 4.51 radii along each.
        let overlap = 1.0 / half.tan();
        for d in &dirs[..2] {
            let t = first(*d);
            assert!(t >= overlap, "{t} < {overlap}");
            assert!(t < overlap + 2.0, "{t}");
        }
        // The opposite branch only needs the usual clearance.
        let t = first(dirs[2]);
        assert!((1.25..2.5).contains(&t), "{t}");
    }

    #[test]
    fn sharp_bends_are_kept_with_clearance() {
        // An L: 10 along x, then 10 along y, one radius = 1, sampled every 0.5.
        let mut positions: Vec<DVec3> = (0..=20)
            .map(|i| DVec3::new(10.0 - 0.5 * i as f64, 0.0, 0.0))
            .collect();
        positions.extend((1..=20).map(|i| DVec3::new(0.0, 0.5 * i as f64, 0.0)));
        let n = positions.len();
        let s = Skeleton {
            positions,
            radii: vec![1.0; n],
            edges: (0..n as u32 - 1).map(|i| [i, i + 1]).collect(),
        };
        let r = resample(&s, &ResampleOptions::DEFAULT);
        let corner = r
            .positions
            .iter()
            .position(|p| p.length() < 1e-12)
            .expect("corner kept");
        for &[a, b] in &r.edges {
            if a as usize == corner || b as usize == corner {
                let l = (r.positions[a as usize] - r.positions[b as usize]).length();
                assert!(l >= 1.25 - 1e-9, "{l}");
            }
        }
    }
}
