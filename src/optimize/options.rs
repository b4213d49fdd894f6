//! The optimizer's options ([`OptimizeOptions`], [`CornerMeasure`]) and what a run reports
//! ([`OptimizeStats`]).

/// Options of [`optimize`](super::optimize).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct OptimizeOptions {
    /// Maximum untangling sweeps. Default value: 100.
    pub untangle_sweeps: usize,
    /// Maximum sweeps of the quality phase (the mean ratio, before the polish and the
    /// finish). Default value: 5: on a mesh that is final the finish raises the mean anyway,
    /// and on the 54 shared and self-made skeletons 5 sweeps instead of up to 40 cut the
    /// optimizer's time by a quarter (dinopet.skel by a third) at the same floors; the
    /// pipeline's intermediate meshes, which subdivision and padding build on, take 40.
    pub quality_sweeps: usize,
    /// A step may lower a vertex's local minimum scaled Jacobian, but never below this.
    /// Default value: 0.7.
    pub keep_threshold: f64,
    /// Only vertices of hexes whose scaled Jacobian is below this move in the quality phase.
    /// Default value: 0.95.
    pub active_below: f64,
    /// Only vertices of hexes whose scaled Jacobian is below this move in the finish with the
    /// inverse scaled Jacobian (the last mesh's; a mean-ratio finish takes `active_below`).
    /// Default value: 0.98: the finish then also straightens the hexes between 0.95 and 0.98,
    /// which the mean counts as much as any (twenty-second session: the mean rose on 51 of the
    /// 55 skeleton inputs and on all 15 surface runs, by 0.002 on average, vessel.off 0.92994
    /// → 0.9322, for 7–18 % more time; the Hausdorff distances did not change).
    pub finish_active_below: f64,
    /// Let wall vertices slide on the target (when one is given). Default value: true.
    pub slide_boundary: bool,
    /// Let cap vertices slide on the target too, instead of keeping the caps flat (surface
    /// jobs: the mesh fills the surface's rounded ends). Default value: false.
    pub fit_caps: bool,
    /// Maximum max-min polish sweeps on the worst hexes. Default value: 20.
    pub polish_sweeps: usize,
    /// Maximum sweeps of the finish (the first round's). Default value: 20.
    pub finish_sweeps: usize,
    /// Judge each hex by the 8 children one 1 → 8 subdivision would make of it, and let the
    /// energy see them: a hex valid at its corners and centre can still fold inside, and
    /// then some children are inverted. For a mesh that will be subdivided. Default value:
    /// false.
    pub judge_children: bool,
    /// The corner measure of the last phase, which raises the mean scaled Jacobian without
    /// letting any hex fall below the minimum reached. Default value:
    /// `inverse_scaled_jacobian`.
    pub finish_measure: CornerMeasure,
    /// In the finish, hold the sliding vertices that lie on a crease of the target (their
    /// normal and a boundary neighbour's more than 40° apart). Default value: false; surface
    /// jobs turn it on (the pipeline sets it).
    pub hold_creases: bool,
    /// Sweeps of the second round's finish, after a second polish (0: no second round).
    /// Default value: 5.
    pub refinish_sweeps: usize,
    /// In the finish, start each vertex's backtracking at twice the step it last took (back
    /// to a quarter of its mean edge after a try that failed) instead of always at a quarter:
    /// most finish moves are short, and the long trials cost evaluations for nothing.
    /// Default value: true; the pipeline's intermediate meshes turn it off.
    pub remember_steps: bool,
    /// Before the wall vertices are projected one by one, move the whole mesh with them:
    /// the wall's moves onto the target, carried into the interior as a harmonic field
    /// (see `fit_boundary`). Default value: `None`, which the pipeline makes `true` for
    /// surface jobs and `false` for skeleton jobs: on the skeletons' own tubes it lowered the
    /// thin trees' minima (tree6.cgr 0.20 → 0.04, tree5_1.cgr 0.62 → 0.22) more than it
    /// raised the graphs'.
    pub carry_interior: Option<bool>,
    /// In that carried move, aim each wall vertex at the centroid of the target's samples
    /// nearest to it (brought onto the target) instead of its own closest point, so that the
    /// wall covers bulges the tube does not reach. Only targets with coverage samples
    /// (triangle surfaces) have any. Default value: true.
    pub cover_target: bool,
    /// In the polish and the finish (whose measures ignore edge lengths), refuse a move that
    /// leaves a hex around the vertex with an edge ratio (longest over shortest edge) above
    /// both this and its ratio before the move: they would otherwise shrink edges freely,
    /// down to hexes that are wedges in all but name (santa_edited.skel had a hex whose edges
    /// were 1 : 2 253 at a scaled Jacobian of 0.74, fertility.off one of 1 : 1 579). 0
    /// switches the guard off. Default value: 10.
    pub max_stretch: f64,
    /// After the quality phase, bring back towards the target the wall vertices left more
    /// than 0.3 of their mean edge off it, in three rounds of one move per vertex and three
    /// quality sweeps (see `close_gaps`). The fit's moves are all made before the interior
    /// has room for them, and where the wall must fill a crease between two tubes (horse.off
    /// between its front legs and its chest) or a bulge, it stays below the surface.
    /// Default value: `None`, which the pipeline makes `true` for surface jobs and `false`
    /// for skeleton jobs (on the skeletons' own tubes it changed nothing on the floors and
    /// lowered tree1.cgr's mean, 0.894 → 0.873).
    pub close_gaps: Option<bool>,
    /// After the finish, slide the wall vertices of the quads farthest from the target to
    /// bring them nearer, as long as their hexes stay above min(their old minimum, the mesh's
    /// minimum or 0.5) — a pattern search on the largest one-sided distance around each
    /// vertex, both ways (see `optimize::fidelity`). The finish's measure sees angles only and
    /// leaves quads long across a bulge. Default value: `None`, which the pipeline makes
    /// `true` for the last mesh of surface jobs and `false` otherwise (thirty-sixth session:
    /// santa.off 1.56 → 1.26 % of its diagonal, horse.off 1.49 → 1.20 %).
    pub fit_farthest: Option<bool>,
}

/// The corner measure an optimization phase minimizes (summed over hex corners, to a power).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CornerMeasure {
    /// The mean ratio (module documentation): skewed angles and unequal edge lengths both
    /// cost. It untangles and, first, shapes the hexes.
    MeanRatio,
    /// The inverse of the corner's scaled Jacobian: angles only, what the scaled Jacobian
    /// judges, so hexes as long as a tube section is wide cost nothing.
    InverseScaledJacobian,
}

impl OptimizeOptions {
    /// The defaults.
    pub const DEFAULT: OptimizeOptions = OptimizeOptions {
        untangle_sweeps: 100,
        quality_sweeps: 5,
        keep_threshold: 0.7,
        active_below: 0.95,
        finish_active_below: 0.98,
        slide_boundary: true,
        fit_caps: false,
        polish_sweeps: 20,
        finish_sweeps: 20,
        judge_children: false,
        finish_measure: CornerMeasure::InverseScaledJacobian,
        hold_creases: false,
        refinish_sweeps: 5,
        remember_steps: true,
        carry_interior: None,
        cover_target: true,
        max_stretch: 10.0,
        close_gaps: None,
        fit_farthest: None,
    };
}

impl Default for OptimizeOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What [`optimize`](super::optimize) did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptimizeStats {
    /// Untangling sweeps run.
    pub untangle_sweeps: usize,
    /// Quality sweeps run.
    pub quality_sweeps: usize,
    /// Max-min polish sweeps run.
    pub polish_sweeps: usize,
    /// Moves of wall vertices towards the target by `close_gaps`.
    pub gap_moves: usize,
    /// Moves of wall vertices by the fidelity polish ([`OptimizeOptions::fit_farthest`]).
    pub fidelity_moves: usize,
    /// Whether the mesh ended with no inverted hex.
    pub untangled: bool,
    /// Whether the quality phase stopped because it stopped improving.
    pub converged: bool,
    /// Minimum scaled Jacobian before and after.
    pub min_before: f64,
    /// Minimum scaled Jacobian after.
    pub min_after: f64,
    /// Number of colours of the parallel sweeps.
    pub colours: usize,
    /// Whether the caller asked to stop before the end.
    pub stopped: bool,
}
