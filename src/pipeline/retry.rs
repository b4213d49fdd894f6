//! Retries: a run whose mesh keeps an inverted hex, or a minimum below the floor, is made
//! again with other options (see [`MeshOptions::retries`]), and the best run is kept.
//!
//! Most retries change an option for the whole skeleton. The per-junction retry does not:
//! on a tree with tens of branching points one split threshold is right for some of them and
//! wrong for others (tree6.cgr: each of its three runs at the first density has its worst
//! hexes at other branching points), so each branching point is split as the run that meshed
//! its neighbourhood best split it.
//!
//! A run that still asks for one after them all is made again in canonical poses of its
//! input (the pose retries, [`retry_in_turns`]; for surfaces in `surface_job`).

use super::{
    Attempt, CancelOnly, Clock, DEFAULT_RETRY_BELOW, MAX_POSE_RETRIES, MeshOptions, MeshOutput,
    Observer, PipelineError, RETRY_BELOW_MAX_HEXES, SKELETON_POSE_RETRIES, SURFACE_DISTANCE_BOUND,
    StageTiming, mesh_skeleton_in, mesh_with_target, pads_before_subdivision,
};
use crate::connection;
use crate::fit::SurfaceTarget;
use crate::hexmesh::HexMesh;
use crate::kdtree::KdTree;
use crate::pose::Pose;
use crate::skeleton::{JunctionSplit, Skeleton, SplitOptions, split_junctions_at};
use glam::DVec3;
use rayon::prelude::*;

/// What a retry changes: in the first run's options, or for [`Retry::PaddingFirst`] in the
/// best run's (see [`MeshOptions::retries`]).
#[derive(Debug, Clone, Copy)]
enum Retry {
    /// Degree-3 branching points split from this angle (degrees) on, if wider than asked.
    WiderDegree3Split(f64),
    /// Degree-4 branching points split from this angle (degrees) on, if wider than asked.
    WiderDegree4Split(f64),
    /// Each branching point split as the run at the first density that meshed it best did
    /// (see [`JunctionMinima::choice`]); each such retry starts from the best of the runs at
    /// the first density so far.
    PerJunction,
    /// The resampling density times this factor.
    Sampling(f64),
    /// The best run so far, its padding laid before the subdivision, if it was not.
    PaddingFirst,
}

/// The retries, in order (see [`MeshOptions::retries`]).
const RETRIES: [Retry; 8] = [
    Retry::WiderDegree3Split(45.0),
    Retry::WiderDegree4Split(50.0),
    Retry::PerJunction,
    Retry::PerJunction,
    Retry::Sampling(0.8),
    Retry::Sampling(1.5),
    Retry::Sampling(0.65),
    Retry::PaddingFirst,
];

/// A hex belongs to its nearest branching point when its centroid lies within this many of
/// that point's radii: a split moves the mesh within about 8 radii of the point (sub-centres
/// up to 5 radii out, branches re-attached up to 3 radii beyond).
const JUNCTION_REACH: f64 = 8.0;

/// Options of one run: the pipeline's, and the branching points split with others
/// ((input vertex, options), sorted by vertex; see [`split_junctions_at`]).
#[derive(Debug, Clone)]
struct RunOptions {
    opts: MeshOptions,
    overrides: Vec<(u32, SplitOptions)>,
}

/// A run [`JunctionMinima`] keeps: its options per branching point, its splits, and its
/// minimum near each branching point.
struct RecordedRun {
    split: SplitOptions,
    overrides: Vec<(u32, SplitOptions)>,
    splits: Vec<JunctionSplit>,
    minima: Vec<f64>,
    min: f64,
}

impl RecordedRun {
    /// Its options at input vertex `v`.
    fn options_at(&self, v: u32) -> SplitOptions {
        self.overrides
            .binary_search_by_key(&v, |&(w, _)| w)
            .map_or(self.split, |i| self.overrides[i].1)
    }
}

/// The branching points of the input and, for each run at the first run's density and
/// padding, the smallest scaled Jacobian of the hexes near each.
struct JunctionMinima {
    vertices: Vec<u32>,
    positions: Vec<DVec3>,
    radii: Vec<f64>,
    tree: KdTree,
    runs: Vec<RecordedRun>,
}

impl JunctionMinima {
    fn new(input: &Skeleton) -> JunctionMinima {
        let vertices: Vec<u32> = (0..input.positions.len() as u32)
            .zip(input.degrees())
            .filter(|&(_, d)| d >= 3)
            .map(|(v, _)| v)
            .collect();
        let positions: Vec<DVec3> = vertices
            .iter()
            .map(|&v| input.positions[v as usize])
            .collect();
        let radii = vertices.iter().map(|&v| input.radii[v as usize]).collect();
        let tree = KdTree::new(&positions);
        JunctionMinima {
            vertices,
            positions,
            radii,
            tree,
            runs: Vec::new(),
        }
    }

    /// Records a run's minima near each branching point.
    fn record(&mut self, run: &RunOptions, out: &MeshOutput) {
        let minima = near_minima(&out.mesh, &out.scaled_jacobian, &self.tree, &self.radii);
        self.runs.push(RecordedRun {
            split: run.opts.junctions,
            overrides: run.overrides.clone(),
            splits: out.report.junction_splits.clone(),
            minima,
            min: out.report.quality.min,
        });
    }

    /// The options per branching point for the next per-junction run, as overrides of
    /// `split` (the first run's): those of the recorded run with the highest minimum (the
    /// base), but each branching point whose neighbourhood the base meshed below `below`
    /// takes the options of the run that meshed it best, and so do the branching points
    /// within twice [`JUNCTION_REACH`] (whose splits shape its neighbourhood too: tree6.cgr's
    /// degree-3 point 58 is best in the run that splits a degree-4 neighbour) unless that run
    /// meshed them below the floor and below the base, the poorest first. Empty when fewer
    /// than two runs were recorded.
    fn choice(&self, split: &SplitOptions, below: f64) -> Vec<(u32, SplitOptions)> {
        if self.runs.len() < 2 {
            return Vec::new();
        }
        // The earliest of equal minima.
        let base = (0..self.runs.len())
            .max_by(|&a, &b| {
                let (ra, rb) = (&self.runs[a], &self.runs[b]);
                ra.min.total_cmp(&rb.min).then(b.cmp(&a))
            })
            .unwrap_or(0);
        let of_base = &self.runs[base].minima;
        let mut poor: Vec<usize> = (0..self.vertices.len())
            .filter(|&k| of_base[k] < below)
            .collect();
        poor.sort_by(|&a, &b| of_base[a].total_cmp(&of_base[b]).then(a.cmp(&b)));
        // The run each branching point takes its options from, once chosen.
        let mut taken: Vec<Option<usize>> = vec![None; self.vertices.len()];
        for k in poor {
            let mut best = (of_base[k], base);
            for (r, run) in self.runs.iter().enumerate() {
                if run.minima[k] > best.0 {
                    best = (run.minima[k], r);
                }
            }
            if best.1 == base {
                continue;
            }
            let chosen = &self.runs[best.1].minima;
            for (v, taken) in taken.iter_mut().enumerate() {
                let reach = 2.0 * JUNCTION_REACH * self.radii[k].max(self.radii[v]);
                // A neighbour the chosen run meshed poorly keeps its options (tree2.cgr
                // moved: the 45° split that mends two points spoils a third beside them).
                let spoiled = v != k && chosen[v] < below.min(of_base[v]);
                let near = self.positions[k].distance(self.positions[v]) <= reach;
                if taken.is_none() && !spoiled && near {
                    *taken = Some(best.1);
                }
            }
        }
        self.vertices
            .iter()
            .zip(taken)
            .filter_map(|(&v, r)| {
                let options = self.runs[r.unwrap_or(base)].options_at(v);
                (options != *split).then_some((v, options))
            })
            .collect()
    }

    /// Whether a run with these splits was recorded.
    fn made(&self, splits: &[JunctionSplit]) -> bool {
        self.runs.iter().any(|r| r.splits == splits)
    }
}

/// The smallest scaled Jacobian of the hexes whose centroid lies within [`JUNCTION_REACH`]
/// radii of their nearest branching point, per branching point (1 where there is none);
/// `tree` holds the branching points, `radii` their radii.
fn near_minima(mesh: &HexMesh, scaled_jacobian: &[f64], tree: &KdTree, radii: &[f64]) -> Vec<f64> {
    let n = radii.len();
    (0..mesh.hexes.len())
        .into_par_iter()
        .zip(scaled_jacobian)
        .with_min_len(4096)
        .fold(
            || vec![1.0f64; n],
            |mut minima, (h, &q)| {
                let centroid = mesh.hex_points(h).iter().sum::<DVec3>() / 8.0;
                if let Some((j, d2)) = tree.nearest(centroid, u32::MAX) {
                    let reach = JUNCTION_REACH * radii[j as usize];
                    if d2 <= reach * reach {
                        let m = &mut minima[j as usize];
                        *m = m.min(q);
                    }
                }
                minima
            },
        )
        .reduce(
            || vec![1.0f64; n],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x = x.min(y);
                }
                a
            },
        )
}

/// [`mesh_with_target`], run again with other options while the mesh keeps inverted hexes
/// or a minimum below [`MeshOptions::retry_below`] (see [`MeshOptions::retries`]). Retries
/// report their time as one `retry` stage; the chosen run's report is returned, with the
/// first run's stage timings.
pub(super) fn mesh_with_retries(
    input: &Skeleton,
    surface: Option<&SurfaceTarget>,
    opts: &MeshOptions,
    clock: Clock<'_>,
) -> Result<MeshOutput, PipelineError> {
    let observer = clock.observer;
    let mut best = mesh_with_target(input, surface, opts, &[], clock)?;
    let attempt_of = |out: &MeshOutput, run: &RunOptions| {
        let o = &run.opts;
        Attempt {
            sampling: o.resampling.sampling,
            tight_angle_deg_degree_3: o.junctions.tight_angle_deg_degree_3,
            tight_angle_deg: o.junctions.tight_angle_deg,
            junction_overrides: run.overrides.len(),
            hex_count: out.report.hex_count,
            min_scaled_jacobian: out.report.quality.min,
            inverted_count: out.report.quality.inverted_count,
            self_overlap_faces: out.report.self_overlap_faces,
            subdivision_levels: o.subdivision_levels,
            padded_before_subdivision: pads_before_subdivision(o),
            hausdorff_relative: None,
            canonical_turn: None,
            chosen: false,
        }
    };
    let first = RunOptions {
        opts: opts.clone(),
        overrides: Vec::new(),
    };
    let mut attempts = vec![attempt_of(&best, &first)];
    let first_splits = best.report.junction_splits.clone();
    let mut chosen = 0;
    let mut best_run = first.clone();
    let mut timings = std::mem::take(&mut best.report.timings_ms);
    let retries = if opts.resample && opts.optimize {
        opts.retries.min(RETRIES.len())
    } else {
        0
    };
    // `None` here is a skeleton job (surface jobs set 0 before).
    let below = opts.retry_below.unwrap_or(DEFAULT_RETRY_BELOW);
    // A low minimum is retried on meshes of moderate size only: beyond, a run takes minutes
    // (the 10⁴-edge benchmark tree, 735 936 hexes: 0.364 → 0.440 for three more runs of
    // about two minutes each). Self-overlap does not ask for a retry (it is mostly the input's
    // own: tubes that cross), but among the runs made one without it is preferred.
    let retry_low = best.report.hex_count <= RETRY_BELOW_MAX_HEXES;
    let unhappy = |m: &MeshOutput| asks_for_retry(m, below, retry_low);
    if unhappy(&best) && retries > 0 {
        let mut clock = Clock::new(observer);
        clock.start("retry")?;
        let quiet = CancelOnly(observer);
        let fits = |dirs: &[DVec3]| connection::fits_template(dirs, &opts.connection);
        let mut minima = JunctionMinima::new(input);
        minima.record(&first, &best);
        // A retry that would change nothing is not made, and does not count.
        let mut made = 0;
        for retry in &RETRIES {
            if made == retries {
                break;
            }
            let mut run = match retry {
                Retry::PaddingFirst => best_run.clone(),
                _ => first.clone(),
            };
            let o = &mut run.opts;
            match *retry {
                Retry::WiderDegree3Split(angle) | Retry::WiderDegree4Split(angle) => {
                    let j = &mut o.junctions;
                    let threshold = match *retry {
                        Retry::WiderDegree3Split(_) => &mut j.tight_angle_deg_degree_3,
                        _ => &mut j.tight_angle_deg,
                    };
                    if *threshold <= 0.0 || *threshold >= angle {
                        continue;
                    }
                    *threshold = angle;
                    // The splits are cheap to find; the run is made only if they differ.
                    if split_junctions_at(input, &o.junctions, &[], &fits).1 == first_splits {
                        continue;
                    }
                }
                Retry::PerJunction => {
                    run.overrides = minima.choice(&o.junctions, below);
                    if run.overrides.is_empty() {
                        continue;
                    }
                    let splits = split_junctions_at(input, &o.junctions, &run.overrides, &fits).1;
                    if minima.made(&splits) {
                        continue;
                    }
                }
                Retry::Sampling(factor) => o.resampling.sampling *= factor,
                Retry::PaddingFirst => {
                    o.padding.before_subdivision = Some(true);
                    if pads_before_subdivision(&best_run.opts) || !pads_before_subdivision(o) {
                        continue;
                    }
                }
            }
            made += 1;
            let inner = Clock::new(&quiet);
            let out = mesh_with_target(input, surface, &run.opts, &run.overrides, inner)?;
            attempts.push(attempt_of(&out, &run));
            if matches!(
                retry,
                Retry::WiderDegree3Split(_) | Retry::WiderDegree4Split(_) | Retry::PerJunction
            ) {
                minima.record(&run, &out);
            }
            if better(&out, &best) {
                best = out;
                best_run = run;
                chosen = attempts.len() - 1;
            }
            if !unhappy(&best) {
                break;
            }
        }
        clock.stop();
        timings.extend(clock.timings);
    }
    attempts[chosen].chosen = true;
    best.report.timings_ms = timings;
    best.report.attempts = attempts;
    Ok(best)
}

/// Whether a run asks to be made again: an inverted hex, or a minimum below `below` (or NaN)
/// when `retry_low` (surface jobs' `below` is 0: only inverted hexes ask).
fn asks_for_retry(out: &MeshOutput, below: f64, retry_low: bool) -> bool {
    let q = &out.report.quality;
    q.inverted_count > 0 || (retry_low && (q.min.is_nan() || q.min < below))
}

/// Whether run `a` is kept over run `b`: fewer inverted hexes, then without self-overlap,
/// then within the distance bound ([`SURFACE_DISTANCE_BOUND`]; surface jobs' runs whose
/// distance is measured), then a higher minimum.
pub(super) fn better(a: &MeshOutput, b: &MeshOutput) -> bool {
    let faults = |m: &MeshOutput| {
        let r = &m.report;
        let far = r
            .surface_distance
            .is_some_and(|d| d.hausdorff_relative > SURFACE_DISTANCE_BOUND);
        (r.quality.inverted_count, r.self_overlap_faces > 0, far)
    };
    match faults(a).cmp(&faults(b)) {
        std::cmp::Ordering::Less => true,
        std::cmp::Ordering::Greater => false,
        std::cmp::Ordering::Equal => a.report.quality.min > b.report.quality.min,
    }
}

/// Appends a later run's `later` attempts to the earlier runs' `attempts`, the chosen one
/// staying chosen only on the side kept (`keep_later` or not).
fn join_attempts(attempts: &mut Vec<Attempt>, mut later: Vec<Attempt>, keep_later: bool) {
    let dropped = if keep_later {
        &mut *attempts
    } else {
        &mut later
    };
    for a in dropped.iter_mut() {
        a.chosen = false;
    }
    attempts.extend(later);
}

/// `first` or `second` (`keep_second`), with the attempts of both (the chosen one only on
/// the side kept) and `first`'s stage timings followed by `retry`'s (the second run's stage).
pub(super) fn keep_either(
    mut first: MeshOutput,
    mut second: MeshOutput,
    keep_second: bool,
    retry: Vec<StageTiming>,
) -> MeshOutput {
    let mut attempts = std::mem::take(&mut first.report.attempts);
    let later = std::mem::take(&mut second.report.attempts);
    join_attempts(&mut attempts, later, keep_second);
    let mut timings = std::mem::take(&mut first.report.timings_ms);
    timings.extend(retry);
    let mut kept = if keep_second { second } else { first };
    kept.report.attempts = attempts;
    kept.report.timings_ms = timings;
    kept
}

/// How many pose retries `opts` asks for: [`MeshOptions::pose_retries`], else `default` (that
/// of the job's kind), at most [`MAX_POSE_RETRIES`].
pub(super) fn pose_retries(opts: &MeshOptions, default: usize) -> usize {
    opts.pose_retries.unwrap_or(default).min(MAX_POSE_RETRIES)
}

/// The first turn of the canonical pose that the pose retries make: 1 when the first run
/// `best` was made in the canonical pose (`first_pose`, with [`MeshOptions::canonical_pose`]),
/// whose attempts are then marked turn 0; else 0.
pub(super) fn first_turn(
    best: &mut MeshOutput,
    first_pose: Option<&Pose>,
    opts: &MeshOptions,
) -> usize {
    if !(opts.canonical_pose && first_pose.is_some()) {
        return 0;
    }
    for a in &mut best.report.attempts {
        a.canonical_turn = Some(0);
    }
    1
}

/// The pose retries of a run `best` that asks for them: `run` made in the turns
/// `first_turn..` ([`first_turn`]) of the canonical pose ([`Pose::turned`]: `first_pose`
/// when the first run was made in it, else that of `points`; none made without one), at
/// most `retries`, each after the first only while the best run so far still asks
/// (`wants`), with a quiet observer that only cancels; the better run is kept ([`better`]),
/// the runs' attempts joined with their `canonical_turn`, their time the `pose_retry`
/// stage. Returns the run kept and whether it is a retry's.
#[allow(clippy::too_many_arguments)]
pub(super) fn retry_in_turns(
    mut best: MeshOutput,
    first_pose: Option<Pose>,
    points: &[DVec3],
    first_turn: usize,
    retries: usize,
    observer: &dyn Observer,
    wants: &dyn Fn(&MeshOutput) -> bool,
    run: &dyn Fn(&Pose, &dyn Observer) -> Result<MeshOutput, PipelineError>,
) -> Result<(MeshOutput, bool), PipelineError> {
    let canonical = match first_pose {
        Some(pose) if first_turn == 1 => Some(pose),
        _ => Pose::of_points(points),
    };
    let Some(canonical) = canonical else {
        return Ok((best, false));
    };
    let mut attempts = std::mem::take(&mut best.report.attempts);
    let mut timings = std::mem::take(&mut best.report.timings_ms);
    let mut clock = Clock::new(observer);
    let quiet = CancelOnly(observer);
    let mut retried = false;
    clock.start("pose_retry")?;
    for turn in (first_turn..).take(retries) {
        // The first run asked for it already.
        if turn > first_turn && !wants(&best) {
            break;
        }
        let mut other = run(&canonical.turned(turn), &quiet)?;
        let mut later = std::mem::take(&mut other.report.attempts);
        for a in &mut later {
            a.canonical_turn = Some(turn);
        }
        let keep_other = better(&other, &best);
        join_attempts(&mut attempts, later, keep_other);
        if keep_other {
            best = other;
            retried = true;
        }
    }
    clock.stop();
    timings.extend(clock.timings);
    best.report.attempts = attempts;
    best.report.timings_ms = timings;
    Ok((best, retried))
}

/// A skeleton job whose chosen run still asks for a retry after [`mesh_with_retries`] (an
/// inverted hex, or a minimum below [`MeshOptions::retry_below`] on a mesh of moderate size)
/// is made again, with its retries, in canonical poses of the skeleton
/// ([`MeshOptions::pose_retries`]; from the canonical pose itself unless the first run was
/// made in it, `first_pose` with [`MeshOptions::canonical_pose`]): each is another draw of the
/// optimizer's path, and the same draw for every rigid motion and scaling of the input
/// ([`retry_in_turns`]).
pub(super) fn retry_in_canonical_poses(
    input: &Skeleton,
    opts: &MeshOptions,
    observer: &dyn Observer,
    mut best: MeshOutput,
    first_pose: Option<Pose>,
) -> Result<MeshOutput, PipelineError> {
    let first_turn = first_turn(&mut best, first_pose.as_ref(), opts);
    let below = opts.retry_below.unwrap_or(DEFAULT_RETRY_BELOW);
    let retry_low = best.report.hex_count <= RETRY_BELOW_MAX_HEXES;
    let wants = |m: &MeshOutput| asks_for_retry(m, below, retry_low);
    let retries = pose_retries(opts, SKELETON_POSE_RETRIES);
    if !opts.optimize || retries == 0 || !wants(&best) {
        return Ok(best);
    }
    let (best, _) = retry_in_turns(
        best,
        first_pose,
        &input.positions,
        first_turn,
        retries,
        observer,
        &wants,
        &|pose, quiet| mesh_skeleton_in(input, opts, Clock::new(quiet), pose),
    )?;
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::HEX_CORNER_PARAMETRIC;

    /// Unit cubes centred at `centres`.
    fn cubes(centres: &[DVec3]) -> HexMesh {
        let mut mesh = HexMesh::default();
        for &c in centres {
            let base = mesh.positions.len() as u32;
            for [x, y, z] in HEX_CORNER_PARAMETRIC {
                let corner = DVec3::new(x as f64, y as f64, z as f64);
                mesh.positions.push(c + corner - DVec3::splat(0.5));
            }
            mesh.hexes.push(std::array::from_fn(|i| base + i as u32));
        }
        mesh
    }

    /// A run recorded with its options, overrides, minima near each point and minimum.
    type Run = (SplitOptions, Vec<(u32, SplitOptions)>, Vec<f64>, f64);

    /// Branching points 10, 11, … at `junctions`, radius 1, and these runs.
    fn minima_at(junctions: &[DVec3], runs: Vec<Run>) -> JunctionMinima {
        JunctionMinima {
            vertices: (10..10 + junctions.len() as u32).collect(),
            positions: junctions.to_vec(),
            radii: vec![1.0; junctions.len()],
            tree: KdTree::new(junctions),
            runs: runs
                .into_iter()
                .map(|(split, overrides, minima, min)| RecordedRun {
                    split,
                    overrides,
                    splits: Vec::new(),
                    minima,
                    min,
                })
                .collect(),
        }
    }

    const WIDER3: SplitOptions = SplitOptions {
        tight_angle_deg_degree_3: 45.0,
        ..SplitOptions::DEFAULT
    };
    const WIDER4: SplitOptions = SplitOptions {
        tight_angle_deg: 50.0,
        ..SplitOptions::DEFAULT
    };

    fn x(x: f64) -> DVec3 {
        DVec3::new(x, 0.0, 0.0)
    }

    #[test]
    fn a_hex_counts_for_its_nearest_branching_point_within_reach() {
        let junctions = [DVec3::ZERO, DVec3::new(100.0, 0.0, 0.0)];
        let mesh = cubes(&[
            DVec3::new(3.0, 0.0, 0.0),
            DVec3::new(5.0, 1.0, 0.0),
            DVec3::new(96.0, 0.0, 0.0),
            // Nearer the first point, but beyond 8 of its radii: no one's.
            DVec3::new(50.0, 0.0, 0.0),
        ]);
        let tree = KdTree::new(&junctions);
        let q = [0.4, 0.7, 0.6, 0.1];
        let minima = near_minima(&mesh, &q, &tree, &[1.0, 1.0]);
        assert_eq!(minima, vec![0.4, 0.6]);
        // A radius of 10 reaches it.
        let minima = near_minima(&mesh, &q, &tree, &[10.0, 1.0]);
        assert_eq!(minima, vec![0.1, 0.6]);
    }

    #[test]
    fn a_poor_branching_point_and_its_neighbours_take_the_best_runs_splits() {
        let default = SplitOptions::DEFAULT;
        let junctions = [x(0.0), x(10.0), x(100.0), x(200.0)];
        let runs = vec![
            (default, vec![], vec![0.3, 0.9, 0.9, 0.45], 0.3),
            (WIDER3, vec![], vec![0.7, 0.8, 0.95, 0.45], 0.2),
            (WIDER4, vec![], vec![0.6, 0.95, 0.2, 0.45], 0.2),
        ];
        let minima = minima_at(&junctions, runs.clone());
        // The first run has the highest minimum. Its first point is poor and best in the
        // second run: it and its neighbour 10 radii away take that run's options; the one 100
        // away, fine in the first run, keeps them, and so does the poor one no run improves.
        assert_eq!(
            minima.choice(&default, 0.5),
            vec![(10, WIDER3), (11, WIDER3)]
        );
        // Nothing is poor from 0.25 on.
        assert!(minima.choice(&default, 0.25).is_empty());
        // One run alone has nothing to choose from.
        let alone = minima_at(&junctions, runs[..1].to_vec());
        assert!(alone.choice(&default, 0.5).is_empty());
    }

    #[test]
    fn a_neighbour_the_chosen_run_spoils_keeps_its_options() {
        // The second run mends the first point but spoils its neighbour, 10 radii away:
        // the neighbour keeps the base's options.
        let default = SplitOptions::DEFAULT;
        let minima = minima_at(
            &[x(0.0), x(10.0)],
            vec![
                (default, vec![], vec![0.3, 0.9], 0.3),
                (WIDER3, vec![], vec![0.8, 0.25], 0.25),
            ],
        );
        assert_eq!(minima.choice(&default, 0.5), vec![(10, WIDER3)]);
        // Not spoilt when the base was as poor there.
        let minima = minima_at(
            &[x(0.0), x(10.0)],
            vec![
                (default, vec![], vec![0.3, 0.2], 0.2),
                (WIDER3, vec![], vec![0.8, 0.2], 0.1),
            ],
        );
        assert_eq!(
            minima.choice(&default, 0.5),
            vec![(10, WIDER3), (11, WIDER3)]
        );
    }

    #[test]
    fn the_poorest_point_chooses_first() {
        // Two poor neighbours that want different runs: the poorer one's choice holds for
        // both.
        let default = SplitOptions::DEFAULT;
        let minima = minima_at(
            &[x(0.0), x(10.0)],
            vec![
                (default, vec![], vec![0.4, 0.2], 0.2),
                (WIDER3, vec![], vec![0.8, 0.3], 0.1),
                (WIDER4, vec![], vec![0.5, 0.7], 0.1),
            ],
        );
        assert_eq!(
            minima.choice(&default, 0.5),
            vec![(10, WIDER4), (11, WIDER4)]
        );
    }

    #[test]
    fn a_second_choice_starts_from_the_best_run_so_far() {
        // The per-junction run (the last) mended the first point but left the second, 30
        // radii away, poor; the second choice keeps the first point's options and gives the
        // second those of the run best there.
        let default = SplitOptions::DEFAULT;
        let minima = minima_at(
            &[x(0.0), x(30.0)],
            vec![
                (default, vec![], vec![0.3, 0.9], 0.3),
                (WIDER3, vec![], vec![0.8, 0.3], 0.1),
                (WIDER4, vec![], vec![0.2, 0.95], 0.05),
                (default, vec![(10, WIDER3)], vec![0.8, 0.4], 0.4),
            ],
        );
        assert_eq!(
            minima.choice(&default, 0.5),
            vec![(10, WIDER3), (11, WIDER4)]
        );
    }
}
