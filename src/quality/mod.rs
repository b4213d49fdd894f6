//! The quality stage: the per-hex scaled Jacobian, exactly as VTK's Verdict defines it, and the
//! summaries reported to users (min, mean, 1st percentile, a fixed-bin histogram, inversions);
//! and self-overlap, boundary quads whose outside lies inside another hex.
//!
//! Input: a [`HexMesh`]. Output: one value per hex, then a [`QualitySummary`].

mod jacobian;
mod overlap;
pub(crate) use jacobian::scaled_jacobians_exact_x4;
pub use overlap::{boundary_faces_inside_other_hexes, point_in_hex};

use crate::hexmesh::HexMesh;
use glam::DVec3;
use rayon::prelude::*;

/// Verdict's corner triads (VTK node order): corner c with its edges towards a, b, d, as
/// `[c, a, b, d]`. [`scaled_jacobian`] evaluates the same 8 triads from precomputed edges.
pub const CORNER_TRIADS: [[usize; 4]; 8] = [
    [0, 1, 3, 4],
    [1, 2, 0, 5],
    [2, 3, 1, 6],
    [3, 0, 2, 7],
    [4, 7, 5, 0],
    [5, 4, 6, 1],
    [6, 5, 7, 2],
    [7, 6, 4, 3],
];

/// Edges of one hex shorter than this fraction of its longest edge count as degenerate.
const DEGENERATE_EDGE_REL: f64 = 1e-12;

/// Scaled Jacobian of one hex (Verdict / VTK / HexaLab definition): the minimum over the 8
/// corners and the centre of det(â, b̂, ĉ), with Verdict's corner triads (node c, edges to
/// a, b, d): (0;1,3,4) (1;2,0,5) (2;3,1,6) (3;0,2,7) (4;7,5,0) (5;4,6,1) (6;5,7,2) (7;6,4,3).
/// 1 for a cube, negative when inverted. A hex with a (near) zero-length edge gets −1:
/// Verdict's "1e30" would call it perfect.
pub fn scaled_jacobian(p: &[DVec3; 8]) -> f64 {
    // The 12 edges, each normalized once: bottom ring, top ring, verticals.
    let raw = [
        p[1] - p[0],
        p[2] - p[1],
        p[3] - p[2],
        p[0] - p[3],
        p[5] - p[4],
        p[6] - p[5],
        p[7] - p[6],
        p[4] - p[7],
        p[4] - p[0],
        p[5] - p[1],
        p[6] - p[2],
        p[7] - p[3],
    ];
    let len2 = raw.map(|e| e.length_squared());
    let longest2 = len2.iter().copied().fold(0.0, f64::max);
    if longest2 == 0.0 || !longest2.is_finite() {
        return -1.0;
    }
    let tiny2 = longest2 * DEGENERATE_EDGE_REL * DEGENERATE_EDGE_REL;
    if len2.iter().any(|&l| l <= tiny2) {
        return -1.0;
    }
    let u: [DVec3; 12] = std::array::from_fn(|i| raw[i] / len2[i].sqrt());
    let det = |a: DVec3, b: DVec3, c: DVec3| a.dot(b.cross(c));
    let corners = [
        det(u[0], -u[3], u[8]),
        det(u[1], -u[0], u[9]),
        det(u[2], -u[1], u[10]),
        det(u[3], -u[2], u[11]),
        det(-u[7], u[4], -u[8]),
        det(-u[4], u[5], -u[9]),
        det(-u[5], u[6], -u[10]),
        det(-u[6], u[7], -u[11]),
    ];
    let mut best = corners.iter().copied().fold(f64::INFINITY, f64::min);
    let x = (p[1] + p[2] + p[5] + p[6]) - (p[0] + p[3] + p[4] + p[7]);
    let y = (p[2] + p[3] + p[6] + p[7]) - (p[0] + p[1] + p[4] + p[5]);
    let z = (p[4] + p[5] + p[6] + p[7]) - (p[0] + p[1] + p[2] + p[3]);
    let (lx, ly, lz) = (x.length_squared(), y.length_squared(), z.length_squared());
    if lx <= tiny2 || ly <= tiny2 || lz <= tiny2 {
        return -1.0;
    }
    best = best.min(det(x, y, z) / (lx * ly * lz).sqrt());
    best.clamp(-1.0, 1.0)
}

/// Hexes per parallel task of [`scaled_jacobians`].
const HEXES_PER_TASK: usize = 1024;

/// Scaled Jacobian of every hex of a mesh, in hex order (computed in parallel, four hexes at
/// a time in packed lanes: [`scaled_jacobian`]'s values to rounding, module `jacobian`).
pub fn scaled_jacobians(mesh: &HexMesh) -> Vec<f64> {
    let mut out = vec![0.0; mesh.hexes.len()];
    out.par_chunks_mut(HEXES_PER_TASK)
        .zip(mesh.hexes.par_chunks(HEXES_PER_TASK))
        .for_each(|(out, hexes)| scaled_jacobians_into(&mesh.positions, hexes, out));
    out
}

/// The smallest scaled Jacobian of a small mesh (∞ when empty), on the calling thread.
pub fn min_scaled_jacobian(mesh: &HexMesh) -> f64 {
    let mut values = vec![0.0; mesh.hexes.len()];
    scaled_jacobians_into(&mesh.positions, &mesh.hexes, &mut values);
    values.into_iter().fold(f64::INFINITY, f64::min)
}

/// The scaled Jacobians of `hexes` into `out` (as long), four at a time. Also compiled for
/// AVX2, chosen at run time where the processor has it: four lanes per instruction instead of
/// two, the same operations, so the same bits.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn scaled_jacobians_into(positions: &[DVec3], hexes: &[[u32; 8]], out: &mut [f64]) {
    let mut quads = hexes.chunks_exact(4);
    let mut outs = out.chunks_exact_mut(4);
    for (four, dst) in (&mut quads).zip(&mut outs) {
        dst.copy_from_slice(&jacobian::scaled_jacobians_x4(positions, four));
    }
    // The last few: the free lanes repeat the first hex.
    let rest = quads.remainder();
    if let Some(first) = rest.first() {
        let four: [[u32; 8]; 4] = std::array::from_fn(|i| *rest.get(i).unwrap_or(first));
        let values = jacobian::scaled_jacobians_x4(positions, &four);
        outs.into_remainder().copy_from_slice(&values[..rest.len()]);
    }
}

/// Verdict's hex edge ratio, the aspect ratio users check: the longest of the 12 edges over
/// the shortest. 1 for a cube, 4 for a 1 × 1 × 4 box; infinite when an edge has no length.
pub fn edge_ratio(p: &[DVec3; 8]) -> f64 {
    let (mut shortest, mut longest) = (f64::INFINITY, 0.0f64);
    for [a, b] in crate::hexmesh::HEX_EDGES {
        let l = p[a].distance_squared(p[b]);
        shortest = shortest.min(l);
        longest = longest.max(l);
    }
    if shortest > 0.0 {
        (longest / shortest).sqrt()
    } else {
        f64::INFINITY
    }
}

/// The largest [`edge_ratio`] of a mesh (1 when empty), in parallel.
pub fn max_edge_ratio(mesh: &HexMesh) -> f64 {
    mesh.hexes
        .par_iter()
        .with_min_len(HEXES_PER_TASK)
        .map(|h| edge_ratio(&h.map(|v| mesh.positions[v as usize])))
        .reduce(|| 1.0, f64::max)
}

/// Edges of the fixed histogram bins: 40 bins of width 0.05 over [−1, 1], so that dashboards
/// can stack the histograms of different jobs.
pub fn histogram_edges() -> Vec<f64> {
    // i / 20 − 1 computed as one division, so the edges are the decimals −1, −0.95, … exactly
    // as written (−1 + 0.05·i would give −0.6499999…).
    let half = (HISTOGRAM_BINS / 2) as f64;
    (0..=HISTOGRAM_BINS)
        .map(|i| (i as f64 - half) / half)
        .collect()
}

/// A histogram with fixed bin edges; `counts[i]` counts values in `[edges[i], edges[i+1])`,
/// the last bin being closed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Histogram {
    /// Bin edges (one more than bins).
    pub edges: Vec<f64>,
    /// Count per bin.
    pub counts: Vec<u64>,
}

/// Summary of the scaled Jacobian of a mesh.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QualitySummary {
    /// Number of hexes.
    pub hex_count: usize,
    /// Minimum scaled Jacobian.
    pub min: f64,
    /// Mean scaled Jacobian.
    pub mean: f64,
    /// 1st percentile (the value below which 1 % of the hexes lie).
    pub p01: f64,
    /// Number of hexes with a scaled Jacobian ≤ 0.
    pub inverted_count: usize,
    /// Fixed-bin histogram.
    pub histogram: Histogram,
}

/// Values per block of the parallel tallies: blocks are fixed, and combined in order, so
/// sums do not depend on the number of threads.
const TALLY_BLOCK: usize = 8192;

/// Minimum, sum, inverted count and histogram counts of a run of scaled Jacobians.
#[derive(Clone)]
struct Tally {
    min: f64,
    sum: f64,
    inverted: usize,
    counts: [u64; HISTOGRAM_BINS],
    /// NaN values (binned as −1 by [`histogram_bin`], which then does not follow their order).
    nan: usize,
}

/// The histogram bin of `q`: ⌊(q + 1) / 0.05⌋ clamped to the bins (NaN: the first). The cast
/// truncates, which is the floor wherever the clamp does not decide. Non-decreasing in `q`:
/// a value in a lower bin than another is smaller.
fn histogram_bin(q: f64) -> usize {
    (((q + 1.0) / 0.05) as isize).clamp(0, HISTOGRAM_BINS as isize - 1) as usize
}

/// Bins of the fixed histogram (width 0.05 over [−1, 1]).
const HISTOGRAM_BINS: usize = 40;

impl Tally {
    fn of(sj: &[f64]) -> Tally {
        let mut t = Tally {
            min: f64::INFINITY,
            sum: 0.0,
            inverted: 0,
            counts: [0; HISTOGRAM_BINS],
            nan: 0,
        };
        for &q in sj {
            t.min = t.min.min(q);
            t.sum += q;
            if q <= 0.0 {
                t.inverted += 1;
            }
            t.counts[histogram_bin(q)] += 1;
            t.nan += usize::from(q.is_nan());
        }
        t
    }

    fn of_all(sj: &[f64]) -> Tally {
        let blocks: Vec<Tally> = sj.par_chunks(TALLY_BLOCK).map(Tally::of).collect();
        let mut all = Tally::of(&[]);
        for b in blocks {
            all.min = all.min.min(b.min);
            all.sum += b.sum;
            all.inverted += b.inverted;
            all.nan += b.nan;
            for (c, n) in all.counts.iter_mut().zip(b.counts) {
                *c += n;
            }
        }
        all
    }
}

/// Minimum, mean and number of inverted (≤ 0) hexes of per-hex scaled Jacobians, with the
/// same arithmetic as [`summarize`]. An empty input gives infinity, NaN and 0.
pub fn min_mean_inverted(sj: &[f64]) -> (f64, f64, usize) {
    let t = Tally::of_all(sj);
    (t.min, t.sum / sj.len() as f64, t.inverted)
}

/// The `k`-th smallest of `values` (0-based, in [`f64::total_cmp`] order; `k` < their
/// count), given their tally: it is the `k − below`-th smallest of the values of the bin
/// where the counts reach `k`, so only those few are copied and selected.
fn kth_smallest(values: &[f64], k: usize, tally: &Tally) -> f64 {
    let select = |mut v: Vec<f64>, k: usize| *v.select_nth_unstable_by(k, f64::total_cmp).1;
    if tally.nan > 0 {
        return select(values.to_vec(), k);
    }
    let mut below = 0usize;
    for (bin, &count) in tally.counts.iter().enumerate() {
        let count = count as usize;
        if k < below + count {
            let in_bin: Vec<f64> = values
                .par_iter()
                .copied()
                .filter(|&q| histogram_bin(q) == bin)
                .collect();
            return select(in_bin, k - below);
        }
        below += count;
    }
    // Not reached: the counts sum to the number of values.
    select(values.to_vec(), k)
}

/// Summarizes per-hex scaled Jacobians. An empty input gives NaN statistics and zero counts.
pub fn summarize(sj: &[f64]) -> QualitySummary {
    let edges = histogram_edges();
    let tally = Tally::of_all(sj);
    let p01 = if sj.is_empty() {
        f64::NAN
    } else {
        kth_smallest(sj, ((sj.len() - 1) as f64 * 0.01).floor() as usize, &tally)
    };
    QualitySummary {
        hex_count: sj.len(),
        min: if sj.is_empty() { f64::NAN } else { tally.min },
        mean: if sj.is_empty() {
            f64::NAN
        } else {
            tally.sum / sj.len() as f64
        },
        p01,
        inverted_count: tally.inverted,
        histogram: Histogram {
            edges,
            counts: tally.counts.to_vec(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_cube() -> [DVec3; 8] {
        [
            DVec3::new(0., 0., 0.),
            DVec3::new(1., 0., 0.),
            DVec3::new(1., 1., 0.),
            DVec3::new(0., 1., 0.),
            DVec3::new(0., 0., 1.),
            DVec3::new(1., 0., 1.),
            DVec3::new(1., 1., 1.),
            DVec3::new(0., 1., 1.),
        ]
    }

    #[test]
    fn edge_ratio_is_longest_over_shortest_edge() {
        let c = unit_cube();
        assert!((edge_ratio(&c) - 1.0).abs() < 1e-15);
        let boxed = c.map(|p| p * DVec3::new(1.0, 2.0, 4.0));
        assert!((edge_ratio(&boxed) - 4.0).abs() < 1e-12);
        // One corner pulled out by 1 along x: its edge to node 7 doubles, the slanted ones
        // (√2) are not the longest.
        let mut pulled = c;
        pulled[6].x += 1.0;
        assert!((edge_ratio(&pulled) - 2.0).abs() < 1e-12);
        let mut flat = c;
        flat[4] = flat[0];
        assert_eq!(edge_ratio(&flat), f64::INFINITY);
    }

    #[test]
    fn cube_is_one_and_mirrored_cube_is_minus_one() {
        let c = unit_cube();
        assert!((scaled_jacobian(&c) - 1.0).abs() < 1e-15);
        let m = [c[4], c[5], c[6], c[7], c[0], c[1], c[2], c[3]];
        assert!((scaled_jacobian(&m) + 1.0).abs() < 1e-15);
    }

    #[test]
    fn sheared_hex_matches_hand_value() {
        // Shear the top face by 1 in x: the corner at node 0 has edges (1,0,0), (0,1,0),
        // (1,0,1)/√2, so det = 1/√2.
        let mut c = unit_cube();
        for p in &mut c[4..] {
            p.x += 1.0;
        }
        let sj = scaled_jacobian(&c);
        assert!((sj - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12, "{sj}");
    }

    /// The triad table of notes.md, evaluated naively, agrees with the fast version.
    #[test]
    fn matches_the_naive_verdict_definition() {
        let mut rng = crate::random::XorShift64::new(7u64);
        let mut rnd = || rng.centered();
        for _ in 0..2000 {
            let mut c = unit_cube();
            for p in &mut c {
                *p += 0.6 * DVec3::new(rnd(), rnd(), rnd());
            }
            let naive_triad = |a: DVec3, b: DVec3, d: DVec3| {
                a.dot(b.cross(d)) / (a.length() * b.length() * d.length())
            };
            let mut naive = f64::INFINITY;
            for t in &CORNER_TRIADS {
                naive = naive.min(naive_triad(
                    c[t[1]] - c[t[0]],
                    c[t[2]] - c[t[0]],
                    c[t[3]] - c[t[0]],
                ));
            }
            let x = (c[1] + c[2] + c[5] + c[6]) - (c[0] + c[3] + c[4] + c[7]);
            let y = (c[2] + c[3] + c[6] + c[7]) - (c[0] + c[1] + c[4] + c[5]);
            let z = (c[4] + c[5] + c[6] + c[7]) - (c[0] + c[1] + c[2] + c[3]);
            naive = naive.min(naive_triad(x, y, z));
            assert!((scaled_jacobian(&c) - naive).abs() < 1e-12);
        }
    }

    /// The value does not depend on the scale, far beyond the 10^±2 the pipeline is tested at
    /// (the centre term's product of three squared lengths is what limits the range).
    #[test]
    fn value_does_not_depend_on_scale() {
        let mut c = unit_cube();
        c[6] += DVec3::new(0.3, -0.2, 0.25);
        c[1] += DVec3::new(0.1, 0.15, 0.0);
        let at_unit = scaled_jacobian(&c);
        assert!(at_unit > 0.3 && at_unit < 0.99, "{at_unit}");
        for scale in [1e-40, 1e-10, 1e10, 1e40] {
            let sj = scaled_jacobian(&c.map(|p| p * scale));
            assert!(
                (sj - at_unit).abs() < 1e-12,
                "scale {scale}: {sj} vs {at_unit}"
            );
        }
    }

    /// The four-lane batch over a mesh gives the one-hex values to rounding, on random,
    /// inverted, degenerate, tiny and huge hexes (edges rescaled or not) and on a count that is not a multiple of 4; a
    /// non-finite hex gets −1.
    #[test]
    fn batched_values_equal_single_hex_values() {
        let mut rng = crate::random::XorShift64::new(11u64);
        let mut rnd = || rng.centered();
        let mut mesh = HexMesh::default();
        for h in 0..2051u32 {
            let mut c = unit_cube();
            for p in &mut c {
                *p += 1.2 * DVec3::new(rnd(), rnd(), rnd());
            }
            match h % 7 {
                3 => c[5] = c[1],
                5 => c[2].x = f64::NAN,
                4 => c = c.map(|p| p * 1e-31),
                6 => c = c.map(|p| p * 1e30),
                _ => {}
            }
            let first = mesh.positions.len() as u32;
            mesh.positions.extend(c);
            mesh.hexes.push(std::array::from_fn(|k| first + k as u32));
        }
        let batched = scaled_jacobians(&mesh);
        assert_eq!(batched.len(), mesh.hexes.len());
        let mut inverted = 0;
        for (h, &b) in batched.iter().enumerate() {
            let single = scaled_jacobian(&mesh.hex_points(h));
            if h % 7 == 5 {
                assert_eq!(b, -1.0, "hex {h}");
                continue;
            }
            assert!((b - single).abs() < 1e-13, "hex {h}: {b} vs {single}");
            assert!((-1.0..=1.0).contains(&b), "hex {h}: {b}");
            inverted += usize::from(b < 0.0);
            if h % 7 == 3 {
                assert_eq!(b, -1.0, "hex {h}");
            }
        }
        // The random hexes are a mix of valid and inverted ones.
        assert!(inverted > 300 && inverted < 1900, "{inverted}");
    }

    #[test]
    fn four_hex_values_are_the_one_hex_values_bit_for_bit() {
        let mut rng = crate::random::XorShift64::new(17);
        let mut hexes: Vec<[DVec3; 8]> = Vec::new();
        for i in 0..400 {
            let scale = 10f64.powi((i % 11) - 5);
            let noise = if i % 3 == 0 { 0.1 } else { 0.8 };
            let mut h = unit_cube().map(|c| {
                (c + DVec3::new(rng.centered(), rng.centered(), rng.centered()) * noise) * scale
            });
            match i % 19 {
                0 => h[5] = h[1],
                1 => h[3] = DVec3::splat(f64::NAN),
                2 => h = [DVec3::ZERO; 8],
                3 => h[7] = DVec3::splat(1e300),
                _ => {}
            }
            hexes.push(h);
        }
        for four in hexes.chunks_exact(4) {
            let batch: [[DVec3; 8]; 4] = std::array::from_fn(|l| four[l]);
            let lanes = scaled_jacobians_exact_x4(&batch);
            for (l, h) in four.iter().enumerate() {
                let one = scaled_jacobian(h);
                assert!(
                    lanes[l].to_bits() == one.to_bits() || (lanes[l].is_nan() && one.is_nan()),
                    "{h:?}: {} vs {one}",
                    lanes[l]
                );
            }
        }
    }

    #[test]
    fn degenerate_edge_is_minus_one() {
        let mut c = unit_cube();
        c[1] = c[0];
        assert_eq!(scaled_jacobian(&c), -1.0);
    }

    #[test]
    fn summary_statistics() {
        let sj = [1.0, 0.5, -0.2, 0.9];
        let s = summarize(&sj);
        assert_eq!(s.min, -0.2);
        assert!((s.mean - 0.55).abs() < 1e-12);
        assert_eq!(s.inverted_count, 1);
        assert_eq!(s.histogram.counts.iter().sum::<u64>(), 4);
        assert_eq!(s.histogram.counts[39], 1); // 1.0 goes into the last, closed bin
        assert_eq!(s.p01, -0.2);
    }

    /// The percentile through the histogram's bins is the plain selection's value, bit for
    /// bit: values spread over [−1, 1], piled in one bin, on bin edges, signed zeros, beyond
    /// the bins, infinite and NaN; and the bins are those of the floor.
    #[test]
    fn percentile_through_the_bins_is_the_plain_selection() {
        let mut rng = crate::random::XorShift64::new(5);
        let plain = |v: &[f64], k: usize| {
            let mut v = v.to_vec();
            *v.select_nth_unstable_by(k, f64::total_cmp).1
        };
        let cases: Vec<Vec<f64>> = vec![
            (0..20_000).map(|_| rng.centered()).collect(),
            (0..20_000).map(|_| 0.9 + 0.01 * rng.centered()).collect(),
            (0..=40)
                .map(|i| (i as f64 - 20.0) / 20.0)
                .cycle()
                .take(9_000)
                .collect(),
            vec![0.0, -0.0, -0.0, 0.0, 1e-300, -1e-300],
            vec![-3.0, 2.5, f64::NEG_INFINITY, f64::INFINITY, 0.3, -1.0, 1.0],
            vec![0.5, f64::NAN, -f64::NAN, 0.1, -0.9],
        ];
        for (c, values) in cases.iter().enumerate() {
            let tally = Tally::of_all(values);
            for k in [0, 1, values.len() / 100, values.len() / 2, values.len() - 1] {
                let ours = kth_smallest(values, k, &tally);
                let theirs = plain(values, k);
                assert_eq!(ours.to_bits(), theirs.to_bits(), "case {c}, k {k}");
            }
            for &q in values {
                let floor = (((q + 1.0) / 0.05).floor() as isize).clamp(0, 39) as usize;
                assert_eq!(histogram_bin(q), floor, "{q}");
            }
        }
    }

    /// Many values (several parallel blocks): the tally matches a plain sequential count,
    /// and its bits do not depend on the number of threads.
    #[test]
    fn blocked_summary_matches_sequential_and_ignores_thread_count() {
        let sj: Vec<f64> = (0..50_000)
            .map(|i| ((i as f64 * 0.618_033_988_7).fract() * 2.0 - 1.0) * 0.999)
            .collect();
        let in_pool = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map(|pool| pool.install(|| summarize(&sj)))
        };
        let (Ok(one), Ok(two)) = (in_pool(1), in_pool(2)) else {
            panic!("thread pools");
        };
        assert_eq!(one, two);
        assert_eq!(one.mean.to_bits(), two.mean.to_bits());
        let mean = sj.iter().sum::<f64>() / sj.len() as f64;
        assert!((one.mean - mean).abs() < 1e-12);
        assert_eq!(one.min, sj.iter().copied().fold(f64::INFINITY, f64::min));
        assert_eq!(one.inverted_count, sj.iter().filter(|&&q| q <= 0.0).count());
        assert_eq!(one.histogram.counts.iter().sum::<u64>(), sj.len() as u64);
        let (min, m, inverted) = min_mean_inverted(&sj);
        assert_eq!(
            (min, m.to_bits(), inverted),
            (one.min, one.mean.to_bits(), one.inverted_count)
        );
    }
}
