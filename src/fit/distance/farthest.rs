//! The largest distance over a set of surface pieces (a mesh's boundary quads or a surface's
//! triangles), refined from their first samples: a distance to a fixed shape is 1-Lipschitz,
//! so a piece is no farther anywhere than its samples' largest distance plus its covering
//! radius. The pieces whose bound exceeds the largest distance found are split in four and
//! sampled again, the highest bounds first, until every bound is within a tolerance of the
//! largest distance or the evaluation budget is spent.
//!
//! Why: a mesh's boundary quads on a thick tube are many times longer than the surface's
//! triangles, and a few samples per quad miss where a quad's middle cuts across a bulge
//! (horse.off's torso: 1.40 % of the diagonal from the first samples, 1.75 % by a judge
//! sampling 10⁵ random points).

use glam::DVec3;
use rayon::prelude::*;

/// A triangle or a bilinear quad (`corners[3]` unused for a triangle), with the distances at
/// its corners and at its centre.
#[derive(Debug, Clone, Copy)]
pub(super) struct Piece {
    corners: [DVec3; 4],
    triangle: bool,
    corner_distances: [f64; 4],
    centre_distance: f64,
}

/// The pieces whose bound exceeds the largest distance found by less than this fraction of
/// it (or [`ABSOLUTE_TOLERANCE`] of the diagonal) are not split.
const RELATIVE_TOLERANCE: f64 = 0.005;
/// See [`RELATIVE_TOLERANCE`]; a fraction of the surface's bounding-box diagonal.
pub(super) const ABSOLUTE_TOLERANCE: f64 = 1e-4;
/// The evaluations a caller allows one search beyond as many as its first samples.
pub(super) const EXTRA_EVALUATIONS: usize = 100_000;
/// Pieces split per round (in parallel).
const BATCH: usize = 512;
/// Splits of one piece at most: its sides 2⁻¹² of the first.
const MAX_DEPTH: u8 = 12;

impl Piece {
    /// A bilinear quad with corners `a, b, c, d` (in order around it).
    pub(super) fn quad(corners: [DVec3; 4], corner_distances: [f64; 4], centre: f64) -> Piece {
        Piece {
            corners,
            triangle: false,
            corner_distances,
            centre_distance: centre,
        }
    }

    /// A triangle.
    pub(super) fn triangle(corners: [DVec3; 3], distances: [f64; 3], centre: f64) -> Piece {
        Piece {
            corners: [corners[0], corners[1], corners[2], corners[2]],
            triangle: true,
            corner_distances: [distances[0], distances[1], distances[2], distances[2]],
            centre_distance: centre,
        }
    }

    fn sides(&self) -> usize {
        if self.triangle { 3 } else { 4 }
    }

    /// Its centre: the centroid, or the bilinear patch's (½, ½).
    fn centre(corners: &[DVec3; 4], triangle: bool) -> DVec3 {
        if triangle {
            (corners[0] + corners[1] + corners[2]) / 3.0
        } else {
            (corners[0] + corners[1] + corners[2] + corners[3]) * 0.25
        }
    }

    /// The largest distance sampled on it, and where (the first such sample: centre, then
    /// corners in order).
    fn farthest_sample(&self) -> (f64, DVec3) {
        let mut best = (
            self.centre_distance,
            Piece::centre(&self.corners, self.triangle),
        );
        for i in 0..self.sides() {
            if self.corner_distances[i] > best.0 {
                best = (self.corner_distances[i], self.corners[i]);
            }
        }
        best
    }

    /// No point of the piece is farther than this. Every point of a triangle is within half
    /// its longest side of a corner or its centroid; every point of a bilinear patch within
    /// half a parameter unit of a corner or its centre, and the patch stretches a parameter
    /// unit to at most √2 times its longest side.
    fn bound(&self) -> f64 {
        let n = self.sides();
        let longest = (0..n)
            .map(|i| self.corners[i].distance(self.corners[(i + 1) % n]))
            .fold(0.0, f64::max);
        let radius = if self.triangle {
            0.5 * longest
        } else {
            std::f64::consts::FRAC_1_SQRT_2 * longest
        };
        self.farthest_sample().0 + radius
    }

    /// Its four halves, sampled with `distance` (7 evaluations for a triangle, 8 for a quad).
    fn split(&self, distance: &(impl Fn(DVec3) -> f64 + Sync)) -> [Piece; 4] {
        let c = &self.corners;
        let d = &self.corner_distances;
        let mid = |i: usize, j: usize| (c[i] + c[j]) * 0.5;
        let child = |corners: [DVec3; 4], distances: [f64; 4]| Piece {
            corners,
            triangle: self.triangle,
            corner_distances: distances,
            centre_distance: distance(Piece::centre(&corners, self.triangle)),
        };
        if self.triangle {
            let (ab, bc, ca) = (mid(0, 1), mid(1, 2), mid(2, 0));
            let (dab, dbc, dca) = (distance(ab), distance(bc), distance(ca));
            [
                child([c[0], ab, ca, ca], [d[0], dab, dca, dca]),
                child([ab, c[1], bc, bc], [dab, d[1], dbc, dbc]),
                child([ca, bc, c[2], c[2]], [dca, dbc, d[2], d[2]]),
                child([bc, ca, ab, ab], [dbc, dca, dab, dab]),
            ]
        } else {
            let (ab, bc, cd, da) = (mid(0, 1), mid(1, 2), mid(2, 3), mid(3, 0));
            let m = Piece::centre(c, false);
            let dm = self.centre_distance;
            let [dab, dbc, dcd, dda] = [ab, bc, cd, da].map(distance);
            [
                child([c[0], ab, m, da], [d[0], dab, dm, dda]),
                child([ab, c[1], bc, m], [dab, d[1], dbc, dm]),
                child([m, bc, c[2], cd], [dm, dbc, d[2], dcd]),
                child([da, m, cd, c[3]], [dda, dm, dcd, d[3]]),
            ]
        }
    }
}

/// The largest of `first` (the first samples' largest distance, and where; the pieces' own
/// samples among them) and the distances sampled on `pieces` as they are split (see the module
/// documentation), and where, with at most `budget` evaluations of `distance` and `absolute`
/// the least gap worth a split. The same pieces give the same result whatever the thread
/// count: the pieces split in each round are the highest-bounded, in a fixed order, and a
/// later sample replaces the farthest only when strictly farther.
pub(super) fn farthest(
    pieces: Vec<Piece>,
    first: (f64, DVec3),
    absolute: f64,
    budget: usize,
    distance: impl Fn(DVec3) -> f64 + Sync,
) -> (f64, DVec3) {
    let mut best = first;
    let mut open: Vec<(f64, u8, Piece)> = pieces.into_iter().map(|p| (p.bound(), 0, p)).collect();
    let mut spent = 0;
    loop {
        let threshold = best.0 + (RELATIVE_TOLERANCE * best.0).max(absolute);
        open.retain(|&(bound, depth, _)| bound > threshold && depth < MAX_DEPTH);
        if open.is_empty() || spent >= budget {
            return best;
        }
        // A stable sort on a total order: the same pieces in the same order every time.
        open.sort_by(|x, y| y.0.total_cmp(&x.0));
        let take = open.len().min(BATCH);
        let batch: Vec<(f64, u8, Piece)> = open.drain(..take).collect();
        let children: Vec<(u8, [Piece; 4])> = batch
            .par_iter()
            .map(|(_, depth, piece)| (depth + 1, piece.split(&distance)))
            .collect();
        for (depth, four) in children {
            spent += if four[0].triangle { 7 } else { 8 };
            for piece in four {
                let sample = piece.farthest_sample();
                if sample.0 > best.0 {
                    best = sample;
                }
                open.push((piece.bound(), depth, piece));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quad's and a triangle's bounds hold: no point of them is farther than the bound, for
    /// the distance to a point off their planes.
    #[test]
    fn bounds_cover_every_point_of_a_piece() {
        let target = DVec3::new(0.3, 2.0, 0.7);
        let distance = |p: DVec3| p.distance(target);
        let (a, b, c, d) = (
            DVec3::ZERO,
            DVec3::new(3.0, 0.0, 0.2),
            DVec3::new(2.5, 2.0, -0.4),
            DVec3::new(-0.5, 1.5, 0.0),
        );
        let quad = Piece::quad(
            [a, b, c, d],
            [a, b, c, d].map(distance),
            distance(Piece::centre(&[a, b, c, d], false)),
        );
        let tri = Piece::triangle(
            [a, b, c],
            [a, b, c].map(distance),
            distance((a + b + c) / 3.0),
        );
        for i in 0..=20 {
            for j in 0..=20 {
                let (u, v) = (i as f64 / 20.0, j as f64 / 20.0);
                let on_quad = a * ((1.0 - u) * (1.0 - v))
                    + b * (u * (1.0 - v))
                    + c * (u * v)
                    + d * ((1.0 - u) * v);
                assert!(distance(on_quad) <= quad.bound() + 1e-12);
                if i + j <= 20 {
                    let on_tri = a * (1.0 - u - v) + b * u + c * v;
                    assert!(distance(on_tri) <= tri.bound() + 1e-12);
                }
            }
        }
    }

    /// The farthest point of a long quad from a bent plane over it is found to the tolerance,
    /// where the corners and centre alone miss it.
    #[test]
    fn splitting_finds_what_the_first_samples_miss() {
        // A 10 × 1 strip in z = 0; the distance to the plane z = 1 bent: farthest at x = 3.3.
        let distance = |p: DVec3| 1.0 + (-(p.x - 3.3).powi(2)).exp() - p.z;
        let corners = [
            DVec3::ZERO,
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::new(10.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ];
        let quad = Piece::quad(
            corners,
            corners.map(distance),
            distance(Piece::centre(&corners, false)),
        );
        let first = quad.farthest_sample();
        assert!(first.0 < 1.1, "{first:?}");
        let (found, at) = farthest(vec![quad], first, 1e-6, 100_000, distance);
        assert!(
            found > 2.0 * (1.0 - RELATIVE_TOLERANCE) && found <= 2.0,
            "{found}"
        );
        assert_eq!(distance(at), found);
        assert!((at.x - 3.3).abs() < 0.1 && at.z == 0.0, "{at}");
        // A spent budget stops the search where it is.
        let (early, _) = farthest(vec![quad], first, 1e-6, 8, distance);
        assert!(early < found, "{early} {found}");
    }
}
