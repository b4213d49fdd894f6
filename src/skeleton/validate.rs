//! Validation: turns a [`RawSkeleton`], as a reader found it in a file, into a [`Skeleton`] that
//! satisfies the invariants the rest of the pipeline relies on, or into an error that names the
//! problem and where in the input it is.
//!
//! Checks, in this order (the first failure is reported):
//!
//! 1. there is at least one vertex ([`SkeletonError::NoVertices`]);
//! 2. every coordinate is finite ([`SkeletonError::NonFiniteCoordinate`]) and within
//!    ±[`MAX_COORDINATE`] ([`SkeletonError::CoordinateTooLarge`]); every radius is finite,
//!    positive ([`SkeletonError::BadRadius`]) and at most [`MAX_COORDINATE`]
//!    ([`SkeletonError::RadiusTooLarge`]);
//! 3. every edge end indexes an existing vertex ([`SkeletonError::EdgeOutOfRange`]) and no edge
//!    joins a vertex to itself ([`SkeletonError::SelfLoop`]);
//! 4. there is at least one edge ([`SkeletonError::NoEdges`]);
//! 5. the two ends of every edge are at distinct positions: their distance must exceed
//!    [`COINCIDENT_TOLERANCE`] × the bounding-box diagonal ([`SkeletonError::CoincidentVertices`]).
//!
//! Repairs, reported as [`Warning`]s: a duplicate edge (either orientation) is merged into the
//! first; a vertex without edges is dropped and the remaining vertices are renumbered in order;
//! an edge along a shorter one is rerouted; two long edges of a vertex whose tubes overlap
//! along their whole length are merged into one; a terminal branch buried in its branching
//! point's ball or in the tubes of the other branches there is dropped.
//! Disconnected skeletons are allowed.

use super::Skeleton;
use super::read::SkeletonError;
use crate::bounds::bbox_diagonal;
use crate::limits::MAX_COORDINATE;
use glam::DVec3;
use std::collections::HashMap;
use std::fmt;

/// Relative tolerance under which the two ends of an edge count as coincident: a distance
/// ≤ `COINCIDENT_TOLERANCE` × bounding-box diagonal is rejected.
pub const COINCIDENT_TOLERANCE: f64 = 1e-12;

/// Where an item came from in the input, so that messages can point at it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// A 1-based line of a text file.
    Line(usize),
    /// A 0-based index in a JSON array (`vertices`, `radii` or `edges`, depending on the item).
    Index(usize),
}

impl Source {
    /// Describes the place for a message: `line 14` for a line, `array[3]` for an index.
    pub fn describe(self, array: &str) -> String {
        match self {
            Source::Line(n) => format!("line {n}"),
            Source::Index(i) => format!("{array}[{i}]"),
        }
    }
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Source::Line(n) => write!(f, "line {n}"),
            Source::Index(i) => write!(f, "index {i}"),
        }
    }
}

/// A vertex as read: position, radius and where it was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawVertex {
    /// Coordinates, possibly not finite (validation checks).
    pub position: [f64; 3],
    /// Radius, possibly ≤ 0 or not finite (validation checks).
    pub radius: f64,
    /// Where the vertex is in the input.
    pub source: Source,
    /// Where its radius is: the vertex line for `.skel` and `.cg`, the radius line for `.graph`,
    /// the same index of `radii` for JSON.
    pub radius_source: Source,
}

/// An edge as read: two 0-based vertex indices (into [`RawSkeleton::vertices`]) and where it was
/// found. The indices may be out of range or equal (validation checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawEdge {
    /// The two vertex indices.
    pub ends: [i64; 2],
    /// Where the edge is in the input.
    pub source: Source,
}

/// A skeleton as read from a file, before validation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawSkeleton {
    /// Vertices, in file order.
    pub vertices: Vec<RawVertex>,
    /// Edges, in file order.
    pub edges: Vec<RawEdge>,
}

impl RawSkeleton {
    /// A skeleton given as arrays (JSON's, or one built in code): every vertex, radius and
    /// edge is found at its index.
    pub fn indexed(
        vertices: impl IntoIterator<Item = ([f64; 3], f64)>,
        edges: impl IntoIterator<Item = [i64; 2]>,
    ) -> RawSkeleton {
        RawSkeleton {
            vertices: (vertices.into_iter().enumerate())
                .map(|(i, (position, radius))| RawVertex {
                    position,
                    radius,
                    source: Source::Index(i),
                    radius_source: Source::Index(i),
                })
                .collect(),
            edges: (edges.into_iter().enumerate())
                .map(|(i, ends)| RawEdge {
                    ends,
                    source: Source::Index(i),
                })
                .collect(),
        }
    }
}

/// Something odd in the input that was repaired; the skeleton is still returned.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Warning {
    /// An edge repeats an earlier one (in either orientation); it was merged into the first.
    DuplicateEdge {
        /// Where the repeated edge is.
        at: Source,
        /// Where the first occurrence is.
        first: Source,
    },
    /// A vertex has no edge; it was dropped and the other vertices renumbered.
    IsolatedVertex {
        /// Where the vertex is.
        at: Source,
    },
    /// An edge leaves a vertex in the direction of a shorter edge of that vertex (their tubes
    /// would coincide); it was rerouted to start from the shorter edge's far end.
    OverlappingEdge {
        /// Where the rerouted edge is.
        at: Source,
        /// Where the vertex it now starts from is.
        through: Source,
    },
    /// Two edges leave a vertex so close together that their tubes overlap along their whole
    /// length (their far ends nearer than the sum of their radii, both at least
    /// [`MERGE_MIN_LENGTH_RADII`] radii long): two tubes that never part cannot be meshed as
    /// two without folding. Their far ends were merged into one vertex, half-way between them,
    /// with the larger radius, and the two edges into one.
    MergedEdges {
        /// Where the vertex merged away is.
        at: Source,
        /// Where the vertex it was merged into is.
        into: Source,
    },
    /// A terminal branch ends inside the ball of the branching point it leaves (its tube adds
    /// nothing outside that ball, and its cap could not be meshed); it was dropped.
    BuriedBranch {
        /// Where its extremity is.
        at: Source,
        /// Where the branching point is.
        junction: Source,
    },
    /// A terminal branch lies inside the tubes of the other branches at the branching point
    /// it leaves (its axis within its radius of their round cones: it adds at most twice
    /// its radius outside them, and two tubes that never part cannot be meshed as two
    /// without folding); it was dropped.
    EnclosedBranch {
        /// Where its extremity is.
        at: Source,
        /// Where the branching point is.
        junction: Source,
    },
    /// Only some vertices of the file give a radius; the others got the default radius.
    PartialRadius {
        /// Number of vertices that give a radius.
        with_radius: usize,
        /// Number of vertices.
        vertices: usize,
        /// The default radius given to the others.
        default: f64,
    },
}

impl Warning {
    /// Whether the repair dropped a terminal branch ([`Warning::BuriedBranch`] or
    /// [`Warning::EnclosedBranch`]).
    pub fn drops_a_branch(&self) -> bool {
        matches!(
            self,
            Warning::BuriedBranch { .. } | Warning::EnclosedBranch { .. }
        )
    }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::DuplicateEdge { at, first } => write!(
                f,
                "{}: duplicate of the edge at {}, merged",
                at.describe("edges"),
                first.describe("edges")
            ),
            Warning::IsolatedVertex { at } => write!(
                f,
                "{}: isolated vertex (no edge), dropped",
                at.describe("vertices")
            ),
            Warning::OverlappingEdge { at, through } => write!(
                f,
                "{}: overlaps a shorter edge of the same vertex, rerouted through the vertex at {}",
                at.describe("edges"),
                through.describe("vertices")
            ),
            Warning::MergedEdges { at, into } => write!(
                f,
                "{}: its tube and that of the vertex at {} overlap along the whole length of \
                 their edges from a common vertex, merged into one (half-way between them)",
                at.describe("vertices"),
                into.describe("vertices")
            ),
            Warning::BuriedBranch { at, junction } => write!(
                f,
                "{}: extremity inside the ball of the branching point at {}, its branch dropped",
                at.describe("vertices"),
                junction.describe("vertices")
            ),
            Warning::EnclosedBranch { at, junction } => write!(
                f,
                "{}: extremity of a branch inside the tube of another branch of the branching \
                 point at {}, its branch dropped",
                at.describe("vertices"),
                junction.describe("vertices")
            ),
            Warning::PartialRadius {
                with_radius,
                vertices,
                default,
            } => write!(
                f,
                "only {with_radius} of {vertices} vertices give a radius; \
                 the others get the default radius {default}"
            ),
        }
    }
}

/// Checks a raw skeleton and builds the [`Skeleton`] (see the module documentation for the
/// checks and repairs). Vertices keep their file order, minus the dropped isolated ones; edges
/// keep their file order, minus merged duplicates.
pub fn validate(raw: RawSkeleton) -> Result<(Skeleton, Vec<Warning>), SkeletonError> {
    let RawSkeleton {
        mut vertices,
        edges,
    } = raw;
    if vertices.is_empty() {
        return Err(SkeletonError::NoVertices);
    }
    for v in &vertices {
        for (axis, &c) in v.position.iter().enumerate() {
            if !c.is_finite() {
                return Err(SkeletonError::NonFiniteCoordinate {
                    at: v.source,
                    axis,
                    value: c,
                });
            }
            if c.abs() > MAX_COORDINATE {
                return Err(SkeletonError::CoordinateTooLarge {
                    at: v.source,
                    axis,
                    value: c,
                });
            }
        }
        if !(v.radius.is_finite() && v.radius > 0.0) {
            return Err(SkeletonError::BadRadius {
                at: v.radius_source,
                value: v.radius,
            });
        }
        if v.radius > MAX_COORDINATE {
            return Err(SkeletonError::RadiusTooLarge {
                at: v.radius_source,
                value: v.radius,
            });
        }
    }
    let n = vertices.len();
    if u32::try_from(n).is_err() {
        return Err(SkeletonError::TooManyVertices { count: n });
    }

    // Resolve edge ends.
    let mut resolved: Vec<([usize; 2], Source)> = Vec::with_capacity(edges.len());
    for e in &edges {
        let mut ends = [0usize; 2];
        for (slot, &index) in ends.iter_mut().zip(e.ends.iter()) {
            *slot = match usize::try_from(index) {
                Ok(u) if u < n => u,
                _ => {
                    return Err(SkeletonError::EdgeOutOfRange {
                        at: e.source,
                        index,
                        vertex_count: n,
                    });
                }
            };
        }
        let [a, b] = ends;
        if a == b {
            return Err(SkeletonError::SelfLoop {
                at: e.source,
                vertex: source_of(&vertices, a),
            });
        }
        resolved.push((ends, e.source));
    }
    if resolved.is_empty() {
        return Err(SkeletonError::NoEdges);
    }

    // Merge duplicates.
    let mut warnings = Vec::new();
    let mut seen: HashMap<(usize, usize), Source> = HashMap::with_capacity(resolved.len());
    let mut kept: Vec<([usize; 2], Source)> = Vec::with_capacity(resolved.len());
    for (ends, source) in resolved {
        let key = (ends[0].min(ends[1]), ends[0].max(ends[1]));
        if let Some(&first) = seen.get(&key) {
            warnings.push(Warning::DuplicateEdge { at: source, first });
        } else {
            seen.insert(key, source);
            kept.push((ends, source));
        }
    }

    // Coincident ends, with a tolerance relative to the bounding box. Positions are scaled by
    // their largest magnitude first so that huge (finite) coordinates cannot overflow.
    let scale = vertices
        .iter()
        .flat_map(|v| v.position)
        .fold(0.0f64, |m, c| m.max(c.abs()));
    let inv = if scale > 0.0 { 1.0 / scale } else { 1.0 };
    let mut scaled: Vec<DVec3> = vertices
        .iter()
        .map(|v| DVec3::from_array(v.position) * inv)
        .collect();
    let tolerance = COINCIDENT_TOLERANCE * bbox_diagonal(&scaled);
    for &([a, b], source) in &kept {
        let (Some(pa), Some(pb)) = (scaled.get(a), scaled.get(b)) else {
            continue; // unreachable: ends were checked against n
        };
        let distance = pa.distance(*pb);
        if distance <= tolerance {
            return Err(SkeletonError::CoincidentVertices {
                at: source,
                a: source_of(&vertices, a),
                b: source_of(&vertices, b),
                distance: distance / inv,
            });
        }
    }

    reroute_overlapping(&scaled, tolerance, &vertices, &mut kept, &mut warnings);
    let mut buried = drop_buried_branches(&scaled, inv, &vertices, &mut kept, &mut warnings);
    let merged = merge_parallel_edges(
        &mut scaled,
        inv,
        tolerance,
        &mut vertices,
        &mut kept,
        &mut warnings,
    );
    buried.extend(merged);

    // Drop isolated vertices and renumber.
    let mut used = vec![false; n];
    for &([a, b], _) in &kept {
        for i in [a, b] {
            if let Some(u) = used.get_mut(i) {
                *u = true;
            }
        }
    }
    let mut new_index = vec![u32::MAX; n];
    let mut skeleton = Skeleton::default();
    let mut next = 0u32;
    for ((v, &u), slot) in vertices.iter().zip(&used).zip(new_index.iter_mut()) {
        if u {
            *slot = next;
            next += 1; // n ≤ u32::MAX, checked above
            skeleton.positions.push(DVec3::from_array(v.position));
            skeleton.radii.push(v.radius);
        } else if !buried.contains(&v.source) {
            warnings.push(Warning::IsolatedVertex { at: v.source });
        }
    }
    for &([a, b], _) in &kept {
        if let (Some(&na), Some(&nb)) = (new_index.get(a), new_index.get(b)) {
            skeleton.edges.push([na, nb]);
        }
    }
    Ok((skeleton, warnings))
}

/// The repairs [`validate`] makes, applied to a skeleton built in code (an extracted one):
/// edges along shorter ones rerouted, branches buried in a junction's ball or beside a
/// neighbour's tube dropped, long edges whose tubes never part merged, vertices renumbered. `None` when it is not valid input (the
/// caller keeps it as it is); the warnings' sources are vertex and edge indices.
pub fn repair(skeleton: &Skeleton) -> Option<(Skeleton, Vec<Warning>)> {
    let raw = RawSkeleton::indexed(
        (skeleton.positions.iter().zip(&skeleton.radii)).map(|(p, &r)| (p.to_array(), r)),
        (skeleton.edges.iter()).map(|&[a, b]| [i64::from(a), i64::from(b)]),
    );
    validate(raw).ok()
}

/// Two edges of a vertex closer than this angle (radians) count as overlapping.
const OVERLAP_ANGLE: f64 = 1e-2;

/// Reroutes every edge (v, b) that leaves v along a shorter edge (v, a): it becomes (a, b), or
/// is dropped when (a, b) already exists. Each reroute shortens the total edge length, so this
/// ends.
fn reroute_overlapping(
    scaled: &[DVec3],
    tolerance: f64,
    vertices: &[RawVertex],
    kept: &mut Vec<([usize; 2], Source)>,
    warnings: &mut Vec<Warning>,
) {
    let cos_limit = OVERLAP_ANGLE.cos();
    loop {
        // Indexed by vertex, so that the first overlap found does not depend on hashing.
        let incident = incidence(scaled.len(), kept);
        let mut change = None;
        'search: for (v, edges) in incident.iter().enumerate() {
            for (x, &i) in edges.iter().enumerate() {
                for &j in &edges[x + 1..] {
                    let (a, b) = (other_end(kept[i].0, v), other_end(kept[j].0, v));
                    let (da, db) = (scaled[a] - scaled[v], scaled[b] - scaled[v]);
                    let (la, lb) = (da.length(), db.length());
                    if da.dot(db) >= cos_limit * la * lb {
                        // Reroute the longer one through the end of the shorter.
                        change = Some(if la <= lb { (j, a, b) } else { (i, b, a) });
                        break 'search;
                    }
                }
            }
        }
        let Some((edge, via, far)) = change else {
            return;
        };
        let source = kept[edge].1;
        warnings.push(Warning::OverlappingEdge {
            at: source,
            through: source_of(vertices, via),
        });
        if scaled[via].distance(scaled[far]) <= tolerance {
            // The two ends coincide: `far` is the same point as `via`, so it becomes `via`.
            kept.remove(edge);
            replace_vertex(kept, far, via);
            continue;
        }
        let exists = kept
            .iter()
            .any(|&([p, q], _)| (p == via && q == far) || (p == far && q == via));
        if exists {
            kept.remove(edge);
        } else {
            kept[edge].0 = [via, far];
        }
    }
}

/// Two edges of a vertex are merged only when both are at least this many radii long: over
/// such a length no junction split parts two tubes that overlap (tree0.cgr and tree6.cgr have
/// pairs 6°–7° apart over 12.5 radii, whose meshes fell to 0.200 and 0.072), while shorter
/// close pairs are the junction split's to part (tight.json's, 25° apart over one radius:
/// merged, its mesh fell 0.714 → 0.355).
pub const MERGE_MIN_LENGTH_RADII: f64 = 8.0;

/// Merges the far ends of every two edges (v, a), (v, b) whose tubes overlap along their
/// whole length ([`Warning::MergedEdges`]): a and b nearer than the sum of their radii, both
/// edges at least [`MERGE_MIN_LENGTH_RADII`] times the larger radius long. The vertex with
/// fewer edges (the later one on a tie) moves into the other, which goes half-way between
/// them and takes the larger radius; the first such pair in vertex order goes first, again
/// while some are left. A merge whose point would coincide with a neighbour is not made.
/// Each merge removes a vertex, so this ends. Returns the sources of the vertices merged away.
fn merge_parallel_edges(
    scaled: &mut [DVec3],
    inv: f64,
    tolerance: f64,
    vertices: &mut [RawVertex],
    kept: &mut Vec<([usize; 2], Source)>,
    warnings: &mut Vec<Warning>,
) -> Vec<Source> {
    let mut refused = std::collections::HashSet::new();
    let mut merged = Vec::new();
    loop {
        let incident = incidence(scaled.len(), kept);
        let radius = |x: usize| vertices[x].radius * inv;
        let mut found = None;
        'search: for (v, edges) in incident.iter().enumerate() {
            for (x, &i) in edges.iter().enumerate() {
                for &j in &edges[x + 1..] {
                    let (a, b) = (other_end(kept[i].0, v), other_end(kept[j].0, v));
                    let (ra, rb) = (radius(a), radius(b));
                    let shorter = scaled[v]
                        .distance(scaled[a])
                        .min(scaled[v].distance(scaled[b]));
                    if scaled[a].distance(scaled[b]) < ra + rb
                        && shorter >= MERGE_MIN_LENGTH_RADII * ra.max(rb)
                        && !refused.contains(&(a.min(b), a.max(b)))
                    {
                        found = Some((a, b));
                        break 'search;
                    }
                }
            }
        }
        let Some((a, b)) = found else {
            return merged;
        };
        let (keep, gone) = if incident[b].len() > incident[a].len()
            || (incident[b].len() == incident[a].len() && b < a)
        {
            (b, a)
        } else {
            (a, b)
        };
        let middle = 0.5 * (scaled[keep] + scaled[gone]);
        // The merged point must not fall on another neighbour of either vertex.
        let on_a_neighbour = (incident[keep].iter().chain(&incident[gone]))
            .flat_map(|&e| kept[e].0)
            .filter(|&n| n != keep && n != gone)
            .any(|n| scaled[n].distance(middle) <= tolerance);
        if on_a_neighbour {
            refused.insert((a.min(b), a.max(b)));
            continue;
        }
        warnings.push(Warning::MergedEdges {
            at: source_of(vertices, gone),
            into: source_of(vertices, keep),
        });
        merged.push(source_of(vertices, gone));
        scaled[keep] = middle;
        let (pk, pg) = (vertices[keep].position, vertices[gone].position);
        vertices[keep].position = std::array::from_fn(|k| 0.5 * pk[k] + 0.5 * pg[k]);
        vertices[keep].radius = vertices[keep].radius.max(vertices[gone].radius);
        replace_vertex(kept, gone, keep);
    }
}

/// Drops every terminal branch whose extremity lies inside the ball of the branching point
/// it leaves (distance < that point's radius), or whose axis lies inside the tubes of the
/// other branches there ([`burial`]), the lowest-numbered extremity first, again while some
/// do; returns the sources of the vertices so dropped. `scaled` positions are the input's
/// times `inv`.
///
/// A drop changes nothing for other extremities unless its branching point falls to degree
/// 2 (it removes tubes, so a branch kept stays kept): then the extremities of the two
/// branches left there walk further, and are looked at again. So each extremity is looked at once plus once per such change, where searching
/// all extremities again after every drop was quadratic: `tubehex mesh --coarse` on a chain
/// of 20 000 branching points each with a buried stub took 23 s, now 3.5 s.
fn drop_buried_branches(
    scaled: &[DVec3],
    inv: f64,
    vertices: &[RawVertex],
    kept: &mut Vec<([usize; 2], Source)>,
    warnings: &mut Vec<Warning>,
) -> Vec<Source> {
    let mut incident = incidence(scaled.len(), kept);
    let other = |e: usize, v: usize| other_end(kept[e].0, v);
    // From `v` along `e`, the path's edges up to the first vertex of degree ≠ 2 (or back at
    // `v`), and that vertex.
    let walk = |incident: &[Vec<usize>], v: usize, e: usize| -> (Vec<usize>, usize) {
        let (mut at, mut e) = (v, e);
        let mut edges = vec![e];
        loop {
            let w = other(e, at);
            if w == v || incident[w].len() != 2 {
                return (edges, w);
            }
            e = if incident[w][0] == e {
                incident[w][1]
            } else {
                incident[w][0]
            };
            at = w;
            edges.push(e);
        }
    };
    let mut alive = vec![true; kept.len()];
    let mut dropped = Vec::new();
    let mut to_check: std::collections::BTreeSet<usize> = (0..scaled.len())
        .filter(|&v| incident[v].len() == 1)
        .collect();
    while let Some(leaf) = to_check.pop_first() {
        let Some(&first) = incident[leaf].first() else {
            continue;
        };
        let (mut edges, junction) = walk(&incident, leaf, first);
        let Some(burial) = burial(
            scaled, inv, vertices, kept, &incident, leaf, junction, &edges,
        ) else {
            continue; // another extremity (an isolated chain), or a branch that sticks out
        };
        let (at, junction_at) = (source_of(vertices, leaf), source_of(vertices, junction));
        warnings.push(match burial {
            Burial::InBall => Warning::BuriedBranch {
                at,
                junction: junction_at,
            },
            Burial::InTubes => Warning::EnclosedBranch {
                at,
                junction: junction_at,
            },
        });
        // The branch's inner vertices and the leaf lose all their edges.
        edges.sort_unstable();
        for &e in edges.iter().rev() {
            let [a, b] = kept[e].0;
            for x in [a, b] {
                if x != junction {
                    dropped.push(source_of(vertices, x));
                }
                incident[x].retain(|&f| f != e);
            }
            alive[e] = false;
        }
        if incident[junction].len() == 2 {
            for &e in &incident[junction].clone() {
                let (_, end) = walk(&incident, junction, e);
                if incident[end].len() == 1 {
                    to_check.insert(end);
                }
            }
        }
    }
    let mut alive = alive.into_iter();
    kept.retain(|_| alive.next().unwrap_or(true));
    dropped
}

/// Why a terminal branch adds nothing that can be meshed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Burial {
    /// Its extremity is inside its branching point's ball.
    InBall,
    /// Its axis is inside the tubes of the other branches there.
    InTubes,
}

/// At most this many edges around a branching point are looked at for [`Burial::InTubes`]
/// (so that a star of thousands of leaves stays linear); beyond, a branch is kept.
const MAX_ENCLOSING_EDGES: usize = 1024;
/// At most this many samples per edge of a terminal branch's axis.
const MAX_AXIS_SAMPLES: usize = 64;
/// How far a terminal branch's axis may stand out of the other tubes and still count as
/// inside them ([`Burial::InTubes`]), in units of its own radius: 1, so that its tube
/// overlaps its neighbour's along its whole length. The two never part, so the crotch
/// between them that the mesh's topology has has no room. Measured on a Y whose third
/// branch runs beside another (radius 0.5, lengths 2 to 10, 2°–37° apart): 10 of 46 such
/// inputs kept inverted hexes through the retries when no branch beside a neighbour was
/// dropped, 2 at a slack of 0 (axes ending 0.52 and 0.65 from the neighbour's), none at 0.5
/// (the dropped ones' meshes: 0.757); those between 0.5 and 1 were meshed at 0.24–0.45.
/// On the thin trees 0.5 dropped four leaves of tree6.cgr, whose boundary faces inside
/// other hexes went (277 before any drop, 232 at a slack of 0; its minimum 0.151, 0.145 →
/// 0.174), and two of big_tree0.cgr (0.316 → 0.752); 1 dropped
/// one more on tree0.cgr and tree2.cgr and two on tree1.cgr, and with degree-3 splits from
/// 24° ([`SplitOptions`](super::SplitOptions)) that kept tree0.cgr's leaf from overlapping
/// its neighbour (7 faces at 0.5).
const ENCLOSURE_SLACK: f64 = 1.0;

/// Whether the terminal branch `edges` (walked from the extremity `leaf` to `junction`) is
/// buried, and how. [`Burial::InTubes`] samples its axis, from the extremity, at most half its
/// smaller radius apart, and asks every sample to lie in the junction's ball or in the round
/// cone (the radius interpolated along the edge, as the fitting's tube), grown by
/// [`ENCLOSURE_SLACK`] times the sample's radius except where the junction itself is nearest,
/// of an edge reached from the junction within twice the branch's length plus four radii of
/// path.
#[allow(clippy::too_many_arguments)]
fn burial(
    scaled: &[DVec3],
    inv: f64,
    vertices: &[RawVertex],
    kept: &[([usize; 2], Source)],
    incident: &[Vec<usize>],
    leaf: usize,
    junction: usize,
    edges: &[usize],
) -> Option<Burial> {
    if incident[junction].len() < 3 {
        return None;
    }
    let radius = |v: usize| vertices.get(v).map_or(0.0, |x| x.radius) * inv;
    let centre = scaled[junction];
    let in_ball = |p: DVec3| p.distance(centre) < radius(junction);
    if in_ball(scaled[leaf]) {
        return Some(Burial::InBall);
    }
    // The axis, from the extremity: (start, end) of each edge.
    let mut axis = Vec::with_capacity(edges.len());
    let (mut at, mut length, mut widest) = (leaf, 0.0, radius(junction));
    for &e in edges {
        let [a, b] = kept[e].0;
        let next = if a == at { b } else { a };
        axis.push((at, next));
        length += scaled[at].distance(scaled[next]);
        widest = f64::max(widest, radius(at));
        at = next;
    }
    // The edges near the junction, breadth first along the graph, without the branch's own.
    let reach = 2.0 * length + 4.0 * widest;
    let mut near: Vec<usize> = Vec::new();
    // The branch's own edges count as seen: they are never among the enclosing ones.
    let mut seen_edge: std::collections::HashSet<usize> = edges.iter().copied().collect();
    let mut seen_vertex = std::collections::HashSet::from([junction]);
    let mut queue = std::collections::VecDeque::from([(junction, 0.0)]);
    'search: while let Some((v, path)) = queue.pop_front() {
        for &e in &incident[v] {
            if !seen_edge.insert(e) {
                continue;
            }
            if near.len() == MAX_ENCLOSING_EDGES {
                break 'search;
            }
            near.push(e);
            let [a, b] = kept[e].0;
            let w = if a == v { b } else { a };
            let path = path + scaled[v].distance(scaled[w]);
            if path <= reach && seen_vertex.insert(w) {
                queue.push_back((w, path));
            }
        }
    }
    let in_cone = |p: DVec3, extra: f64, e: usize| {
        let [a, b] = kept[e].0;
        let (pa, pb) = (scaled[a], scaled[b]);
        let ab = pb - pa;
        let t = ((p - pa).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
        // Nearest to the junction itself, the cone is its ball: no slack there, or a stubby
        // branch ending just outside the ball would count as beside a neighbour.
        let at_junction = (t == 0.0 && a == junction) || (t == 1.0 && b == junction);
        let extra = if at_junction { 0.0 } else { extra };
        p.distance(pa + ab * t) < radius(a) + (radius(b) - radius(a)) * t + extra
    };
    for &(a, b) in &axis {
        let (pa, pb) = (scaled[a], scaled[b]);
        let step = 0.5 * radius(a).min(radius(b));
        let samples = ((pa.distance(pb) / step).ceil() as usize).clamp(1, MAX_AXIS_SAMPLES);
        for k in 0..samples {
            let t = k as f64 / samples as f64;
            let p = pa.lerp(pb, t);
            let extra = ENCLOSURE_SLACK * (radius(a) + (radius(b) - radius(a)) * t);
            if !(in_ball(p) || near.iter().any(|&e| in_cone(p, extra, e))) {
                return None;
            }
        }
    }
    Some(Burial::InTubes)
}

/// For each vertex, the indices of the `kept` edges at it, in edge order.
/// The end of an edge that is not `v`.
fn other_end([a, b]: [usize; 2], v: usize) -> usize {
    if a == v { b } else { a }
}

/// Vertex `gone` becomes `into` in every kept edge; edges that then join a vertex to itself
/// or repeat an earlier one are dropped.
fn replace_vertex(kept: &mut Vec<([usize; 2], Source)>, gone: usize, into: usize) {
    for (ends, _) in kept.iter_mut() {
        for end in ends.iter_mut() {
            if *end == gone {
                *end = into;
            }
        }
    }
    let mut seen = std::collections::HashSet::new();
    kept.retain(|&([p, q], _)| p != q && seen.insert((p.min(q), p.max(q))));
}

fn incidence(n: usize, kept: &[([usize; 2], Source)]) -> Vec<Vec<usize>> {
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, &([a, b], _)) in kept.iter().enumerate() {
        incident[a].push(i);
        incident[b].push(i);
    }
    incident
}

fn source_of(vertices: &[RawVertex], i: usize) -> Source {
    vertices.get(i).map_or(Source::Index(i), |v| v.source)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(i: usize, p: [f64; 3]) -> RawVertex {
        RawVertex {
            position: p,
            radius: 1.0,
            source: Source::Index(i),
            radius_source: Source::Index(i),
        }
    }
    fn e(i: usize, a: i64, b: i64) -> RawEdge {
        RawEdge {
            ends: [a, b],
            source: Source::Index(i),
        }
    }

    #[test]
    fn renumbers_after_dropping_isolated_vertices() {
        let raw = RawSkeleton {
            vertices: vec![
                v(0, [0.0; 3]),
                v(1, [5.0, 0.0, 0.0]),
                v(2, [1.0, 0.0, 0.0]),
                v(3, [2.0, 0.0, 0.0]),
            ],
            edges: vec![e(0, 0, 2), e(1, 3, 2), e(2, 2, 0)],
        };
        let (s, w) = validate(raw).unwrap();
        assert_eq!(s.edges, vec![[0, 1], [2, 1]]);
        assert_eq!(s.positions.len(), 3);
        assert_eq!(s.positions[2], DVec3::new(2.0, 0.0, 0.0));
        assert_eq!(
            w,
            vec![
                Warning::DuplicateEdge {
                    at: Source::Index(2),
                    first: Source::Index(0)
                },
                Warning::IsolatedVertex {
                    at: Source::Index(1)
                }
            ]
        );
    }

    /// The definition [`drop_buried_branches`] implements, searched the slow way: find the
    /// lowest-numbered buried extremity from scratch, drop its branch, start again.
    fn drop_buried_by_search(
        scaled: &[DVec3],
        vertices: &[RawVertex],
        kept: &mut Vec<([usize; 2], Source)>,
    ) -> Vec<(usize, usize, Burial)> {
        let mut drops = Vec::new();
        loop {
            let incident = incidence(scaled.len(), kept);
            let other = |e: usize, v: usize| other_end(kept[e].0, v);
            let mut found = None;
            'leaves: for leaf in (0..scaled.len()).filter(|&v| incident[v].len() == 1) {
                let (mut v, mut e) = (leaf, incident[leaf][0]);
                let mut edges = vec![e];
                loop {
                    let w = other(e, v);
                    match incident[w].len() {
                        2 => {
                            e = *incident[w].iter().find(|&&f| f != e).unwrap();
                            v = w;
                            edges.push(e);
                        }
                        d if d >= 3 => {
                            if let Some(how) =
                                burial(scaled, 1.0, vertices, kept, &incident, leaf, w, &edges)
                            {
                                found = Some((leaf, w, edges, how));
                                break 'leaves;
                            }
                            break;
                        }
                        _ => break,
                    }
                }
            }
            let Some((leaf, junction, mut edges, how)) = found else {
                return drops;
            };
            drops.push((leaf, junction, how));
            edges.sort_unstable();
            for &e in edges.iter().rev() {
                kept.remove(e);
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 300, .. Default::default() })]
        /// Random trees (with an extra edge making a cycle now and then) whose vertices get
        /// random radii, so that short branches end inside their junction's ball or not —
        /// stubs on stubs too: the linear pass drops the same branches, in the same order,
        /// as the search from scratch after every drop.
        #[test]
        fn buried_branches_match_the_search_from_scratch(
            parents in proptest::collection::vec((0usize..1000, 0.2f64..3.0, proptest::array::uniform3(-1.0f64..1.0)), 1..60),
            radii in proptest::collection::vec(0.1f64..4.0, 61),
            extra in proptest::option::of((0usize..1000, 0usize..1000)),
        ) {
            let mut pos = vec![DVec3::ZERO];
            let mut kept = Vec::new();
            for (i, &(p, len, d)) in parents.iter().enumerate() {
                let parent = p % pos.len();
                let d = DVec3::from_array(d).normalize_or(DVec3::X);
                pos.push(pos[parent] + d * len);
                kept.push(([parent, i + 1], Source::Index(i)));
            }
            if let Some((a, b)) = extra {
                let (a, b) = (a % pos.len(), b % pos.len());
                if a != b && !kept.iter().any(|&([p, q], _)| [p.min(q), p.max(q)] == [a.min(b), a.max(b)]) {
                    kept.push(([a, b], Source::Index(kept.len())));
                }
            }
            let vertices: Vec<RawVertex> = (0..pos.len())
                .map(|i| RawVertex { radius: radii[i], ..v(i, pos[i].to_array()) })
                .collect();
            let mut fast = kept.clone();
            let mut warnings = Vec::new();
            drop_buried_branches(&pos, 1.0, &vertices, &mut fast, &mut warnings);
            let mut slow = kept.clone();
            let drops = drop_buried_by_search(&pos, &vertices, &mut slow);
            proptest::prop_assert_eq!(&fast, &slow);
            let expected: Vec<Warning> = drops
                .iter()
                .map(|&(leaf, junction, how)| {
                    let (at, junction) = (Source::Index(leaf), Source::Index(junction));
                    match how {
                        Burial::InBall => Warning::BuriedBranch { at, junction },
                        Burial::InTubes => Warning::EnclosedBranch { at, junction },
                    }
                })
                .collect();
            proptest::prop_assert_eq!(warnings, expected);
        }
    }

    /// Vertex 0 (radius 1) with a trunk down, and two branches of `length` leaving it
    /// `angle_deg` apart, each going on beyond (so that neither is a terminal branch the
    /// burial rules would drop).
    fn close_pair(length: f64, angle_deg: f64) -> RawSkeleton {
        let (s, c) = (angle_deg.to_radians() / 2.0).sin_cos();
        let (a, b) = (
            [length * c, length * s, 0.0],
            [length * c, -length * s, 0.0],
        );
        RawSkeleton {
            vertices: vec![
                v(0, [0.0; 3]),
                v(1, [-20.0, 0.0, 0.0]),
                v(2, a),
                v(3, b),
                v(4, [a[0], a[1] + 20.0, 0.0]),
                v(5, [b[0], b[1] - 20.0, 0.0]),
            ],
            edges: vec![e(0, 0, 1), e(1, 0, 2), e(2, 0, 3), e(3, 2, 4), e(4, 3, 5)],
        }
    }

    #[test]
    fn long_edges_whose_tubes_never_part_are_merged() {
        // 12.5 radii long and 7° apart, as in tree6.cgr: the far ends are 1.53 apart, within
        // the sum of the radii (2).
        let (sk, warnings) = validate(close_pair(12.5, 7.0)).unwrap();
        assert_eq!(
            warnings,
            vec![Warning::MergedEdges {
                at: Source::Index(3),
                into: Source::Index(2)
            }]
        );
        assert!(warnings[0].to_string().starts_with("vertices[3]: "));
        // One vertex and one edge fewer; the merged vertex lies half-way, on the x axis, and
        // carries both continuations.
        assert_eq!(sk.positions.len(), 5);
        assert_eq!(sk.edges.len(), 4);
        let merged = sk.positions[2];
        assert!((merged - DVec3::new(12.5 * 3.5f64.to_radians().cos(), 0.0, 0.0)).length() < 1e-9);
        let degree = sk.edges.iter().filter(|e| e.contains(&2)).count();
        assert_eq!(degree, 3);
    }

    #[test]
    fn close_pairs_that_part_or_are_short_are_kept() {
        // Far ends beyond the sum of the radii (25° apart over 12.5 radii: 5.4), or edges
        // shorter than MERGE_MIN_LENGTH_RADII (7° apart over 4 radii), or a dense straight
        // chain, whose neighbours of a vertex lie on opposite sides: nothing merged.
        for raw in [close_pair(12.5, 25.0), close_pair(4.0, 7.0)] {
            let (sk, warnings) = validate(raw).unwrap();
            assert!(warnings.is_empty(), "{warnings:?}");
            assert_eq!(sk.positions.len(), 6);
        }
        let chain = RawSkeleton {
            vertices: (0..10).map(|i| v(i, [0.3 * i as f64, 0.0, 0.0])).collect(),
            edges: (0..9).map(|i| e(i as usize, i, i + 1)).collect(),
        };
        let (sk, warnings) = validate(chain).unwrap();
        assert!(
            warnings.is_empty() && sk.positions.len() == 10,
            "{warnings:?}"
        );
        // A pair that would merge onto a neighbour of one of its vertices stays apart.
        let mut blocked = close_pair(12.5, 7.0);
        let middle = [12.5 * 3.5f64.to_radians().cos(), 0.0, 0.0];
        // (It goes on, so that the stub is not buried in vertex 2's ball.)
        blocked.vertices.push(v(6, middle));
        blocked.vertices.push(v(7, [middle[0], 0.0, 20.0]));
        blocked.edges.push(e(5, 2, 6));
        blocked.edges.push(e(6, 6, 7));
        let (sk, warnings) = validate(blocked).unwrap();
        assert!(
            warnings.is_empty() && sk.positions.len() == 8,
            "{warnings:?}"
        );
    }

    #[test]
    fn a_branch_ending_inside_its_junction_ball_is_dropped() {
        // Vertex 0 (radius 1) has two long branches and a stub ending 0.5 away: the stub's
        // tube lies inside 0's ball. A stub ending 1.5 away is kept.
        for (stub, dropped) in [(0.5, true), (1.5, false)] {
            let raw = RawSkeleton {
                vertices: vec![
                    v(0, [0.0; 3]),
                    v(1, [10.0, 0.0, 0.0]),
                    v(2, [-10.0, 0.0, 0.0]),
                    v(3, [0.0, stub * 0.5, 0.0]),
                    v(4, [0.0, stub, 0.0]),
                ],
                edges: vec![e(0, 0, 1), e(1, 0, 2), e(2, 0, 3), e(3, 3, 4)],
            };
            let (sk, warnings) = validate(raw).unwrap();
            if dropped {
                assert_eq!(sk.positions.len(), 3);
                assert_eq!(sk.edges, vec![[0, 1], [0, 2]]);
                assert_eq!(
                    warnings,
                    vec![Warning::BuriedBranch {
                        at: Source::Index(4),
                        junction: Source::Index(0)
                    }]
                );
                assert!(warnings[0].to_string().contains("vertices[4]"));
            } else {
                assert_eq!(sk.edges.len(), 4);
                assert!(warnings.is_empty(), "{warnings:?}");
            }
        }
    }

    /// Vertex 0 (radius 1) with a trunk down and a branch along x, and a leaf from 0
    /// through `leaf`'s points.
    fn y_with_leaf(leaf: &[[f64; 3]]) -> RawSkeleton {
        let mut vertices = vec![
            v(0, [0.0; 3]),
            v(1, [0.0, -10.0, 0.0]),
            v(2, [20.0, 0.0, 0.0]),
        ];
        let mut edges = vec![e(0, 0, 1), e(1, 0, 2)];
        for (k, &p) in leaf.iter().enumerate() {
            let i = vertices.len();
            vertices.push(v(i, p));
            let from = if k == 0 { 0 } else { i as i64 - 1 };
            edges.push(e(edges.len(), from, i as i64));
        }
        RawSkeleton { vertices, edges }
    }

    #[test]
    fn a_branch_inside_a_neighbours_tube_is_dropped() {
        // A leaf of length 8 along x too, at an angle: at 3° its end is 0.42 from the
        // branch's axis (inside its tube), at 12° 1.66 (outside, by less than its radius),
        // at 16° 2.21 (by more).
        for (degrees, dropped) in [(3.0f64, true), (12.0, true), (16.0, false)] {
            let a = degrees.to_radians();
            let (sk, warnings) =
                validate(y_with_leaf(&[[8.0 * a.cos(), 8.0 * a.sin(), 0.0]])).unwrap();
            if dropped {
                assert_eq!(sk.edges, vec![[0, 1], [0, 2]]);
                assert_eq!(
                    warnings,
                    vec![Warning::EnclosedBranch {
                        at: Source::Index(3),
                        junction: Source::Index(0)
                    }]
                );
                let text = warnings[0].to_string();
                assert!(
                    text.contains("vertices[3]") && text.contains("tube"),
                    "{text}"
                );
            } else {
                assert_eq!(sk.edges.len(), 3);
                assert!(warnings.is_empty(), "{warnings:?}");
            }
        }
        // Kept: a stubby leaf ending just outside the junction's ball, away from the other
        // branches (the slack is for tubes side by side), and a leaf that runs out of the
        // tube and back into it (its middle sticks out).
        for leaf in [&[[-1.2, 0.0, 0.0]][..], &[[4.0, 3.0, 0.0], [8.0, 0.5, 0.0]]] {
            let (sk, warnings) = validate(y_with_leaf(leaf)).unwrap();
            assert_eq!(sk.edges.len(), 2 + leaf.len(), "{leaf:?}");
            assert!(warnings.is_empty(), "{warnings:?}");
        }
    }

    #[test]
    fn repair_drops_what_the_reader_drops_from_a_skeleton_built_in_code() {
        // The Y of `y_with_leaf` with a leaf 0.3 from the branch along x, built as is.
        let built = Skeleton {
            positions: vec![
                DVec3::ZERO,
                DVec3::new(0.0, -10.0, 0.0),
                DVec3::new(20.0, 0.0, 0.0),
                DVec3::new(8.0, 0.3, 0.0),
            ],
            radii: vec![1.0; 4],
            edges: vec![[0, 1], [0, 2], [0, 3]],
        };
        let (repaired, warnings) = repair(&built).unwrap();
        assert_eq!(repaired.edges, vec![[0, 1], [0, 2]]);
        assert_eq!(
            warnings,
            vec![Warning::EnclosedBranch {
                at: Source::Index(3),
                junction: Source::Index(0)
            }]
        );
        // Not valid input (the ends of an edge coincide): nothing to repair from.
        let mut bad = built;
        bad.positions[3] = bad.positions[0];
        assert!(repair(&bad).is_none());
    }

    #[test]
    fn overlapping_edges_are_rerouted_through_the_nearer_vertex() {
        // 0 → 1 and 0 → 2 leave vertex 0 in the same direction; 0 → 3 is elsewhere.
        let raw = RawSkeleton {
            vertices: vec![
                v(1, [0.0, 0.0, 0.0]),
                v(2, [1.0, 0.0, 0.0]),
                v(3, [3.0, 0.0, 0.0]),
                v(4, [0.0, 1.0, 0.0]),
            ],
            edges: vec![e(5, 0, 2), e(6, 0, 1), e(7, 0, 3)],
        };
        let (sk, warnings) = validate(raw).unwrap();
        assert_eq!(sk.edges, vec![[1, 2], [0, 1], [0, 3]]);
        assert_eq!(
            warnings,
            vec![Warning::OverlappingEdge {
                at: Source::Index(5),
                through: Source::Index(2)
            }]
        );
        // A branch that already goes on from the nearer vertex: the long edge is dropped.
        let raw = RawSkeleton {
            vertices: vec![
                v(1, [0.0, 0.0, 0.0]),
                v(2, [1.0, 0.0, 0.0]),
                v(3, [3.0, 0.0, 0.0]),
            ],
            edges: vec![e(4, 0, 1), e(5, 1, 2), e(6, 0, 2)],
        };
        let (sk, warnings) = validate(raw).unwrap();
        assert_eq!(sk.edges, vec![[0, 1], [1, 2]]);
        assert_eq!(warnings.len(), 1);
        // Two equal edges in the same direction: their far ends are one point, merged.
        let raw = RawSkeleton {
            vertices: vec![
                v(1, [0.0, 0.0, 0.0]),
                v(2, [1.0, 0.0, 0.0]),
                v(3, [1.0, 0.0, 0.0]),
                v(4, [2.0, 1.0, 0.0]),
                v(5, [-1.0, 0.0, 0.0]),
            ],
            edges: vec![e(6, 0, 1), e(7, 0, 2), e(8, 2, 3), e(9, 0, 4)],
        };
        let (sk, warnings) = validate(raw).unwrap();
        assert_eq!(sk.positions.len(), 4, "{sk:?}");
        assert_eq!(sk.edges, vec![[0, 1], [1, 2], [0, 3]]);
        assert!(matches!(warnings[0], Warning::OverlappingEdge { .. }));
    }

    #[test]
    fn coincidence_is_relative_to_the_bounding_box() {
        // 1e-9 apart in a box of size ~1: fine. 1e-13 apart: coincident.
        for (gap, ok) in [(1e-9, true), (1e-13, false)] {
            let raw = RawSkeleton {
                vertices: vec![v(0, [0.0; 3]), v(1, [gap, 0.0, 0.0]), v(2, [1.0, 0.0, 0.0])],
                edges: vec![e(0, 0, 1), e(1, 1, 2)],
            };
            assert_eq!(validate(raw).is_ok(), ok, "gap {gap}");
        }
        // Tiny models are fine when the ratio is fine.
        let raw = RawSkeleton {
            vertices: vec![v(0, [0.0; 3]), v(1, [1e-200, 0.0, 0.0])],
            edges: vec![e(0, 0, 1)],
        };
        assert!(validate(raw).is_ok());
        // Coordinates at the bound do not overflow into a false "coincident"; beyond it they
        // are refused.
        let raw = RawSkeleton {
            vertices: vec![v(0, [-1e100, 0.0, 0.0]), v(1, [1e100, 0.0, 0.0])],
            edges: vec![e(0, 0, 1)],
        };
        assert!(validate(raw).is_ok());
        let raw = RawSkeleton {
            vertices: vec![v(0, [-1e308, 0.0, 0.0]), v(1, [1e308, 0.0, 0.0])],
            edges: vec![e(0, 0, 1)],
        };
        assert!(matches!(
            validate(raw),
            Err(SkeletonError::CoordinateTooLarge { axis: 0, .. })
        ));
    }
}
