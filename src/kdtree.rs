//! A static 3-d tree over points for nearest-neighbour queries (the extraction's shrinking
//! balls and distances, the fit's coverage of the target).

use glam::DVec3;

/// Points reordered into an implicit balanced tree: the median of each range (along one axis)
/// is its node, down to leaves of at most [`LEAF`] points that are scanned. (A shrinking ball's
/// centre is nearly equidistant from a whole ring of samples, so queries visit many leaves;
/// scanning small buckets beats descending to single points.)
pub(crate) struct KdTree {
    points: Vec<(DVec3, u32)>,
}

/// Most points of a leaf.
const LEAF: usize = 8;

impl KdTree {
    pub fn new(points: &[DVec3]) -> KdTree {
        let mut pts: Vec<(DVec3, u32)> = points
            .iter()
            .enumerate()
            .map(|(i, &p)| (p, i as u32))
            .collect();
        build(&mut pts, 0);
        KdTree { points: pts }
    }

    /// The nearest point to `q` other than `skip` (its index and squared distance), if any.
    pub fn nearest(&self, q: DVec3, skip: u32) -> Option<(u32, f64)> {
        let mut best = (u32::MAX, f64::INFINITY);
        search(&self.points, 0, q, skip, &mut best);
        (best.0 != u32::MAX).then_some(best)
    }
}

fn build(pts: &mut [(DVec3, u32)], depth: usize) {
    if pts.len() <= LEAF {
        return;
    }
    let axis = depth % 3;
    let mid = pts.len() / 2;
    pts.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
    let (lo, hi) = pts.split_at_mut(mid);
    build(lo, depth + 1);
    build(&mut hi[1..], depth + 1);
}

fn search(pts: &[(DVec3, u32)], depth: usize, q: DVec3, skip: u32, best: &mut (u32, f64)) {
    if pts.len() <= LEAF {
        for &(p, i) in pts {
            let d = p.distance_squared(q);
            if d < best.1 && i != skip {
                *best = (i, d);
            }
        }
        return;
    }
    // The median at `mid` is the node's own point: before it no coordinate is above its
    // own, after it none is below.
    let mid = pts.len() / 2;
    let (p, i) = pts[mid];
    let d = p.distance_squared(q);
    if d < best.1 && i != skip {
        *best = (i, d);
    }
    let axis = depth % 3;
    let delta = q[axis] - p[axis];
    let (near, far) = if delta < 0.0 {
        (&pts[..mid], &pts[mid + 1..])
    } else {
        (&pts[mid + 1..], &pts[..mid])
    };
    search(near, depth + 1, q, skip, best);
    if delta * delta < best.1 {
        search(far, depth + 1, q, skip, best);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_matches_brute_force() {
        let pts: Vec<DVec3> = (0..5000)
            .map(|i| {
                let f = i as f64;
                DVec3::new(
                    (f * 0.618_033_988_7).fract(),
                    (f * 0.414_213_562_3).fract(),
                    (f * 0.732_050_807_5).fract(),
                )
            })
            .collect();
        let tree = KdTree::new(&pts);
        for k in 0..200 {
            let q = DVec3::new(k as f64 * 0.021, 0.5, 1.0 - k as f64 * 0.017);
            let brute = (0..pts.len())
                .filter(|&i| i != 7)
                .min_by(|&a, &b| {
                    pts[a]
                        .distance_squared(q)
                        .total_cmp(&pts[b].distance_squared(q))
                })
                .unwrap();
            assert_eq!(tree.nearest(q, 7).unwrap().0 as usize, brute);
        }
    }
}
