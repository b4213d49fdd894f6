//! Validation: turns a [`RawSurface`], polygons as a reader found them, into a
//! [`TriangleSurface`] that is a closed (unless allowed open), edge-manifold, consistently and
//! outward oriented triangle mesh, or into an error that names the problem and where it is.
//!
//! Checks, in this order (the first failure is reported):
//!
//! 1. there is a vertex ([`SurfaceError::NoVertices`]) and a face ([`SurfaceError::NoFaces`]);
//! 2. every coordinate is finite ([`SurfaceError::NonFiniteCoordinate`]) and within
//!    ±[`MAX_COORDINATE`] ([`SurfaceError::CoordinateTooLarge`]);
//! 3. every face has ≥ 3 corners ([`SurfaceError::FaceTooSmall`]) indexing existing vertices
//!    ([`SurfaceError::IndexOutOfRange`]);
//! 4. no edge is shared by more than two triangles ([`SurfaceError::NonManifoldEdge`]);
//! 5. each connected part is orientable ([`SurfaceError::NonOrientable`]);
//! 6. no edge is on the boundary ([`SurfaceError::OpenBoundary`]), unless
//!    [`SurfaceReadOptions::allow_open`].
//!
//! Repairs, reported as [`SurfaceWarning`]s (one per kind, with a count and the first place):
//! polygons are triangulated (quads along their shorter diagonal, larger polygons as a fan);
//! triangles with a repeated vertex or zero area (≤ [`AREA_TOLERANCE`] × bbox diagonal²) are
//! dropped; a triangle repeating another's vertices is dropped; triangles whose orientation
//! disagrees with their neighbours are flipped (breadth-first from the first triangle of each
//! part), then every part with negative signed volume is flipped whole so that normals point
//! out; unreferenced vertices are dropped and the others renumbered in order. Several connected
//! parts are allowed (reported). A cavity (a part nested inside another) is also turned
//! outward, which is wrong for hollow solids: the surfaces of this crate bound plain solids.

use super::TriangleSurface;
use super::read::{SurfaceError, SurfaceReadOptions};

use crate::bounds::bbox_diagonal;
pub use crate::limits::MAX_COORDINATE;
use glam::DVec3;
use std::collections::{HashMap, HashSet, VecDeque};
use std::fmt;

/// Relative area under which a triangle counts as degenerate: twice its area ≤
/// `AREA_TOLERANCE` × (bounding-box diagonal)².
pub const AREA_TOLERANCE: f64 = 1e-14;

/// Where an item came from in the input, so that messages can point at it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Place {
    /// A 1-based line of a text file.
    Line(usize),
    /// A 0-based index among the items of its kind (faces or vertices of a binary file).
    Index(usize),
}

impl Place {
    /// Describes the place for a message: `line 14` for a line, `face 3` for an index.
    pub fn describe(self, kind: &str) -> String {
        match self {
            Place::Line(n) => format!("line {n}"),
            Place::Index(i) => format!("{kind} {i}"),
        }
    }
}

/// A face as read: its corners are `corners[start..start + len]` of the [`RawSurface`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawFace {
    /// First corner in [`RawSurface::corners`].
    pub start: usize,
    /// Number of corners.
    pub len: usize,
    /// Where the face is in the input.
    pub place: Place,
}

/// A surface as read from a file, before validation: vertices and polygons, indices 0-based
/// but not checked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawSurface {
    /// Vertex positions, possibly not finite.
    pub positions: Vec<[f64; 3]>,
    /// Where each vertex is in the input (parallel to `positions`).
    pub vertex_places: Vec<Place>,
    /// The corners of all faces, concatenated (0-based vertex indices, possibly out of range).
    pub corners: Vec<i64>,
    /// The faces, in file order.
    pub faces: Vec<RawFace>,
}

impl RawSurface {
    /// Appends a vertex.
    pub fn push_vertex(&mut self, position: [f64; 3], place: Place) {
        self.positions.push(position);
        self.vertex_places.push(place);
    }

    /// Appends a face with the given corners.
    pub fn push_face(&mut self, corners: impl IntoIterator<Item = i64>, place: Place) {
        let start = self.corners.len();
        self.corners.extend(corners);
        self.faces.push(RawFace {
            start,
            len: self.corners.len() - start,
            place,
        });
    }

    /// The corners of a face.
    pub fn face_corners(&self, face: &RawFace) -> &[i64] {
        self.corners
            .get(face.start..face.start.saturating_add(face.len))
            .unwrap_or(&[])
    }
}

/// Why a triangle was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Degeneracy {
    /// Two of its corners are the same vertex.
    RepeatedVertex,
    /// Its corners are collinear (or coincide).
    ZeroArea,
}

/// Something odd in the input that was repaired; the surface is still returned.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[non_exhaustive]
pub enum SurfaceWarning {
    /// Degenerate triangles were dropped.
    DegenerateFaces {
        /// Why.
        reason: Degeneracy,
        /// How many triangles.
        count: usize,
        /// The face of the first one.
        first: Place,
    },
    /// Triangles repeating the vertices of an earlier one were dropped.
    DuplicateFaces {
        /// How many.
        count: usize,
        /// The face of the first one.
        first: Place,
    },
    /// Triangles disagreeing in orientation with their neighbours were flipped.
    InconsistentOrientation {
        /// How many triangles were flipped.
        count: usize,
        /// The face of the first one.
        first: Place,
    },
    /// Whole connected parts were oriented inward (negative volume) and were flipped.
    InwardOrientation {
        /// How many parts.
        components: usize,
    },
    /// The surface has several connected parts (allowed).
    SeveralComponents {
        /// How many.
        count: usize,
    },
    /// The surface has holes (allowed by [`SurfaceReadOptions::allow_open`]).
    OpenBoundary {
        /// Number of boundary loops.
        loops: usize,
        /// Number of vertices of the first loop.
        loop_vertices: usize,
        /// A vertex of that loop (0-based file index).
        vertex: u32,
        /// Where that vertex is.
        vertex_at: Place,
    },
    /// Vertices used by no face were dropped, the others renumbered.
    UnreferencedVertices {
        /// How many.
        count: usize,
        /// Where the first one is.
        first: Place,
    },
}

impl fmt::Display for SurfaceWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use SurfaceWarning as W;
        match self {
            W::DegenerateFaces {
                reason,
                count,
                first,
            } => {
                let why = match reason {
                    Degeneracy::RepeatedVertex => "a repeated vertex",
                    Degeneracy::ZeroArea => "zero area",
                };
                write!(
                    f,
                    "{count} triangle(s) with {why} dropped, the first at {}",
                    first.describe("face")
                )
            }
            W::DuplicateFaces { count, first } => write!(
                f,
                "{count} duplicate triangle(s) dropped, the first at {}",
                first.describe("face")
            ),
            W::InconsistentOrientation { count, first } => write!(
                f,
                "{count} triangle(s) flipped to agree with their neighbours, the first at {}",
                first.describe("face")
            ),
            W::InwardOrientation { components } => write!(
                f,
                "{components} connected part(s) were oriented inward and were flipped"
            ),
            W::SeveralComponents { count } => {
                write!(f, "the surface has {count} connected parts")
            }
            W::OpenBoundary {
                loops,
                loop_vertices,
                vertex,
                vertex_at,
            } => write!(
                f,
                "the surface is open: {loops} boundary loop(s); one has {loop_vertices} \
                 vertices, including vertex {vertex} ({})",
                vertex_at.describe("vertex")
            ),
            W::UnreferencedVertices { count, first } => write!(
                f,
                "{count} vertex(es) used by no face dropped, the first at {}",
                first.describe("vertex")
            ),
        }
    }
}

/// Counts one kind of repair: how many, and the first place.
#[derive(Default)]
struct Tally(usize, Option<Place>);

impl Tally {
    fn add(&mut self, place: Place) {
        self.0 += 1;
        self.1.get_or_insert(place);
    }
}

/// Checks a raw surface and builds the [`TriangleSurface`] (see the module documentation for
/// the checks and repairs).
pub fn validate(
    raw: RawSurface,
    opts: &SurfaceReadOptions,
) -> Result<(TriangleSurface, Vec<SurfaceWarning>), SurfaceError> {
    if raw.positions.is_empty() {
        return Err(SurfaceError::NoVertices);
    }
    if raw.faces.is_empty() {
        return Err(SurfaceError::NoFaces { dropped: 0 });
    }
    let place_of_vertex =
        |v: usize| -> Place { raw.vertex_places.get(v).copied().unwrap_or(Place::Index(v)) };
    for (i, p) in raw.positions.iter().enumerate() {
        for (axis, &c) in p.iter().enumerate() {
            if !c.is_finite() {
                return Err(SurfaceError::NonFiniteCoordinate {
                    at: place_of_vertex(i),
                    axis,
                    value: c,
                });
            }
            if c.abs() > MAX_COORDINATE {
                return Err(SurfaceError::CoordinateTooLarge {
                    at: place_of_vertex(i),
                    axis,
                    value: c,
                });
            }
        }
    }
    let n = raw.positions.len();
    if u32::try_from(n).is_err() {
        return Err(SurfaceError::TooManyVertices { count: n });
    }
    // Positions scaled by their largest magnitude, so that area tests cannot overflow.
    let scale = raw
        .positions
        .iter()
        .flatten()
        .fold(0.0f64, |m, c| m.max(c.abs()));
    let inv = if scale > 0.0 { 1.0 / scale } else { 1.0 };
    let scaled: Vec<DVec3> = raw
        .positions
        .iter()
        .map(|p| DVec3::from_array(*p) * inv)
        .collect();
    let diagonal = bbox_diagonal(&scaled);
    let area_tolerance = AREA_TOLERANCE * diagonal * diagonal;
    let at = |v: u32| scaled.get(v as usize).copied().unwrap_or(DVec3::ZERO);

    // Triangulate, dropping degenerate and duplicate triangles. `origin[t]` is the raw face.
    let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(raw.faces.len());
    let mut origin: Vec<u32> = Vec::with_capacity(raw.faces.len());
    let (mut repeated, mut flat, mut duplicate) =
        (Tally::default(), Tally::default(), Tally::default());
    let mut seen: HashSet<[u32; 3]> = HashSet::with_capacity(raw.faces.len());
    let mut polygon: Vec<u32> = Vec::new();
    for (f, face) in raw.faces.iter().enumerate() {
        let corners = raw.face_corners(face);
        if corners.len() < 3 {
            return Err(SurfaceError::FaceTooSmall {
                at: face.place,
                corners: corners.len(),
            });
        }
        polygon.clear();
        for &index in corners {
            match usize::try_from(index) {
                Ok(u) if u < n => polygon.push(u as u32),
                _ => {
                    return Err(SurfaceError::IndexOutOfRange {
                        at: face.place,
                        index,
                        vertex_count: n,
                    });
                }
            }
        }
        let mut emit = |t: [u32; 3]| {
            let [a, b, c] = t;
            if a == b || b == c || a == c {
                repeated.add(face.place);
                return;
            }
            let (pa, pb, pc) = (at(a), at(b), at(c));
            if (pb - pa).cross(pc - pa).length() <= area_tolerance {
                flat.add(face.place);
                return;
            }
            let mut key = t;
            key.sort_unstable();
            if !seen.insert(key) {
                duplicate.add(face.place);
                return;
            }
            triangles.push(t);
            origin.push(f as u32);
        };
        match polygon.as_slice() {
            &[a, b, c] => emit([a, b, c]),
            &[a, b, c, d] => {
                // The shorter diagonal makes the better pair of triangles.
                if at(a).distance_squared(at(c)) <= at(b).distance_squared(at(d)) {
                    emit([a, b, c]);
                    emit([a, c, d]);
                } else {
                    emit([a, b, d]);
                    emit([b, c, d]);
                }
            }
            p => {
                for k in 1..p.len() - 1 {
                    emit([p[0], p[k], p[k + 1]]);
                }
            }
        }
    }
    let mut warnings = Vec::new();
    for (tally, reason) in [
        (&repeated, Degeneracy::RepeatedVertex),
        (&flat, Degeneracy::ZeroArea),
    ] {
        if let Tally(count, Some(first)) = *tally {
            warnings.push(SurfaceWarning::DegenerateFaces {
                reason,
                count,
                first,
            });
        }
    }
    if let Tally(count, Some(first)) = duplicate {
        warnings.push(SurfaceWarning::DuplicateFaces { count, first });
    }
    if triangles.is_empty() {
        return Err(SurfaceError::NoFaces {
            dropped: repeated.0 + flat.0 + duplicate.0,
        });
    }
    let face_place = |t: usize| -> Place {
        origin
            .get(t)
            .and_then(|&f| raw.faces.get(f as usize))
            .map_or(Place::Index(t), |f| f.place)
    };

    // Edges: half-edge h = 3t + k goes from corner k to corner k + 1 of triangle t.
    let twins = match half_edge_twins(&triangles) {
        Ok(t) => t,
        Err(NonManifold {
            half_edge,
            a,
            b,
            count,
        }) => {
            return Err(SurfaceError::NonManifoldEdge {
                at: face_place(half_edge / 3),
                a,
                b,
                triangles: count,
            });
        }
    };

    // Orientation: breadth-first per edge-connected part; flip[t] says whether t is reversed.
    let nt = triangles.len();
    let mut component = vec![u32::MAX; nt];
    let mut flip = vec![false; nt];
    let mut components = 0u32;
    let mut queue = VecDeque::new();
    for seed in 0..nt {
        if component[seed] != u32::MAX {
            continue;
        }
        component[seed] = components;
        queue.push_back(seed);
        while let Some(t) = queue.pop_front() {
            for k in 0..3 {
                let Some(twin) = twins[3 * t + k] else {
                    continue;
                };
                let u = twin as usize / 3;
                // The file's half-edges of a consistent pair run opposite ways.
                let same_way =
                    half_edge(&triangles, 3 * t + k) == half_edge(&triangles, twin as usize);
                let want = flip[t] ^ same_way;
                if component[u] == u32::MAX {
                    component[u] = components;
                    flip[u] = want;
                    queue.push_back(u);
                } else if flip[u] != want {
                    return Err(SurfaceError::NonOrientable { at: face_place(u) });
                }
            }
        }
        components += 1;
    }
    // Outward: a part of negative signed volume is flipped whole. Volumes are taken about a
    // vertex of the part, which keeps them accurate far from the origin.
    let nc = components as usize;
    let mut volume = vec![0.0f64; nc];
    let mut reference: Vec<Option<DVec3>> = vec![None; nc];
    for (t, tri) in triangles.iter().enumerate() {
        let c = component[t] as usize;
        let o = *reference[c].get_or_insert(at(tri[0]));
        let [a, b, cc] = tri.map(|v| at(v) - o);
        let v = a.dot(b.cross(cc));
        volume[c] += if flip[t] { -v } else { v };
    }
    let inward: Vec<bool> = volume.iter().map(|&v| v < 0.0).collect();
    let mut reoriented = Tally::default();
    let mut flipped_per_component = vec![0usize; nc];
    let mut size = vec![0usize; nc];
    for t in 0..nt {
        let c = component[t] as usize;
        flip[t] ^= inward[c];
        size[c] += 1;
        if flip[t] {
            flipped_per_component[c] += 1;
        }
    }
    // A part flipped whole was merely inward; a partial flip fixed an inconsistency.
    let mut inward_parts = 0;
    for c in 0..nc {
        if flipped_per_component[c] == size[c] {
            inward_parts += 1;
        }
    }
    for t in 0..nt {
        let c = component[t] as usize;
        if flip[t] && flipped_per_component[c] < size[c] {
            reoriented.add(face_place(t));
        }
        if flip[t] {
            triangles[t].swap(1, 2);
        }
    }
    if let Tally(count, Some(first)) = reoriented {
        warnings.push(SurfaceWarning::InconsistentOrientation { count, first });
    }
    if inward_parts > 0 {
        warnings.push(SurfaceWarning::InwardOrientation {
            components: inward_parts,
        });
    }
    if nc > 1 {
        warnings.push(SurfaceWarning::SeveralComponents { count: nc });
    }

    // Boundary loops (after flipping, a boundary half-edge's direction is final; twins are
    // unaffected by flips since they pair undirected edges).
    let open = boundary_loops(&triangles, &twins);
    if open.is_none() {
        // A closed part must enclose a solid: a flat one, or one folded onto itself, has no
        // inside to mesh (and no orientation to call outward).
        let mut lo = vec![DVec3::splat(f64::INFINITY); nc];
        let mut hi = vec![DVec3::splat(f64::NEG_INFINITY); nc];
        let mut first = vec![usize::MAX; nc];
        for (t, tri) in triangles.iter().enumerate() {
            let c = component[t] as usize;
            first[c] = first[c].min(t);
            for &v in tri {
                lo[c] = lo[c].min(at(v));
                hi[c] = hi[c].max(at(v));
            }
        }
        for c in 0..nc {
            let d = (hi[c] - lo[c]).length();
            if volume[c].abs() <= 1e-9 * d * d * d {
                return Err(SurfaceError::NoVolume {
                    at: face_place(first[c]),
                });
            }
        }
    }
    if let Some((loops, loop_vertices, vertex)) = open {
        let vertex_at = place_of_vertex(vertex as usize);
        if opts.allow_open {
            warnings.push(SurfaceWarning::OpenBoundary {
                loops,
                loop_vertices,
                vertex,
                vertex_at,
            });
        } else {
            return Err(SurfaceError::OpenBoundary {
                loops,
                loop_vertices,
                vertex,
                vertex_at,
            });
        }
    }

    // Drop unreferenced vertices, renumber in order.
    let mut new_index = vec![u32::MAX; n];
    for tri in &triangles {
        for &v in tri {
            new_index[v as usize] = 0;
        }
    }
    let mut unreferenced = Tally::default();
    let mut positions = Vec::with_capacity(n);
    for (v, slot) in new_index.iter_mut().enumerate() {
        if *slot == 0 {
            *slot = positions.len() as u32;
            positions.push(DVec3::from_array(raw.positions[v]));
        } else {
            unreferenced.add(place_of_vertex(v));
        }
    }
    if let Tally(count, Some(first)) = unreferenced {
        warnings.push(SurfaceWarning::UnreferencedVertices { count, first });
    }
    for tri in &mut triangles {
        *tri = tri.map(|v| new_index[v as usize]);
    }
    Ok((
        TriangleSurface {
            positions,
            triangles,
        },
        warnings,
    ))
}

/// The directed half-edge `h` (= 3t + k): from corner k to corner k + 1 of triangle t.
fn half_edge(triangles: &[[u32; 3]], h: usize) -> (u32, u32) {
    let t = &triangles[h / 3];
    (t[h % 3], t[(h % 3 + 1) % 3])
}

/// An edge shared by more than two triangles.
struct NonManifold {
    half_edge: usize,
    a: u32,
    b: u32,
    count: usize,
}

/// For each half-edge, the other half-edge of the same undirected edge, if any.
fn half_edge_twins(triangles: &[[u32; 3]]) -> Result<Vec<Option<u32>>, NonManifold> {
    // Sorting (edge key, half-edge) groups each edge's half-edges without a hash map.
    let mut keyed: Vec<(u64, u32)> = (0..triangles.len() * 3)
        .map(|h| {
            let (a, b) = half_edge(triangles, h);
            (((a.min(b) as u64) << 32) | a.max(b) as u64, h as u32)
        })
        .collect();
    keyed.sort_unstable();
    let mut twins = vec![None; keyed.len()];
    for group in keyed.chunk_by(|x, y| x.0 == y.0) {
        match group {
            [_] => {}
            [(_, h0), (_, h1)] => {
                twins[*h0 as usize] = Some(*h1);
                twins[*h1 as usize] = Some(*h0);
            }
            _ => {
                let (key, h) = group[0];
                return Err(NonManifold {
                    half_edge: h as usize,
                    a: (key >> 32) as u32,
                    b: key as u32,
                    count: group.len(),
                });
            }
        }
    }
    Ok(twins)
}

/// The boundary loops of oriented triangles: (number of loops, vertices of the first loop, a
/// vertex of it), or `None` when closed.
fn boundary_loops(triangles: &[[u32; 3]], twins: &[Option<u32>]) -> Option<(usize, usize, u32)> {
    let boundary: Vec<(u32, u32)> = (0..twins.len())
        .filter(|&h| twins[h].is_none())
        .map(|h| half_edge(triangles, h))
        .collect();
    if boundary.is_empty() {
        return None;
    }
    let mut from: HashMap<u32, Vec<usize>> = HashMap::new();
    for (i, &(a, _)) in boundary.iter().enumerate() {
        from.entry(a).or_default().push(i);
    }
    let mut used = vec![false; boundary.len()];
    let (mut loops, mut first) = (0, None);
    for start in 0..boundary.len() {
        if used[start] {
            continue;
        }
        loops += 1;
        let mut length = 0;
        let mut e = start;
        loop {
            used[e] = true;
            length += 1;
            let end = boundary[e].1;
            // Several outgoing boundary edges only at a pinched vertex: any unused one will do.
            let next = from
                .get(&end)
                .and_then(|list| list.iter().copied().find(|&i| !used[i]));
            match next {
                Some(i) => e = i,
                None => break,
            }
        }
        first.get_or_insert((length, boundary[start].0));
    }
    first.map(|(length, v)| (loops, length, v))
}

/// A topological summary of a triangle surface, computed independently of validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct SurfaceTopology {
    /// Edge-connected parts.
    pub components: usize,
    /// Edges with one triangle.
    pub boundary_edges: usize,
    /// Edges with more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges whose two triangles run along it the same way (inconsistent orientation).
    pub misoriented_edges: usize,
    /// V − E + F, over referenced vertices.
    pub euler_characteristic: i64,
}

/// The topological summary of a surface (no validity assumed beyond in-range indices).
pub fn topology(surface: &TriangleSurface) -> SurfaceTopology {
    let mut edges: HashMap<(u32, u32), Vec<(u32, bool)>> = HashMap::new();
    for (t, tri) in surface.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            edges
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((t as u32, a < b));
        }
    }
    let (labels, components) = component_labels(surface);
    let _ = labels;
    let mut s = SurfaceTopology {
        components,
        ..Default::default()
    };
    for list in edges.values() {
        match list.as_slice() {
            [_] => s.boundary_edges += 1,
            [(_, x), (_, y)] => s.misoriented_edges += usize::from(x == y),
            _ => s.non_manifold_edges += 1,
        }
    }
    let used: HashSet<u32> = surface.triangles.iter().flatten().copied().collect();
    s.euler_characteristic =
        used.len() as i64 - edges.len() as i64 + surface.triangles.len() as i64;
    s
}

/// Labels each triangle with its edge-connected part (0, 1, … in order of first triangle);
/// returns the labels and the number of parts.
pub fn component_labels(surface: &TriangleSurface) -> (Vec<u32>, usize) {
    let nt = surface.triangles.len();
    // Union-find over triangles joined through shared edges.
    let mut parent: Vec<u32> = (0..nt as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let up = parent[parent[x as usize] as usize];
            parent[x as usize] = up;
            x = up;
        }
        x
    }
    let mut first_on_edge: HashMap<(u32, u32), u32> = HashMap::with_capacity(nt * 3 / 2);
    for (t, tri) in surface.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let other = *first_on_edge
                .entry((a.min(b), a.max(b)))
                .or_insert(t as u32);
            let (ra, rb) = (root(&mut parent, t as u32), root(&mut parent, other));
            if ra != rb {
                parent[ra.max(rb) as usize] = ra.min(rb);
            }
        }
    }
    let mut label_of_root = HashMap::new();
    let mut labels = Vec::with_capacity(nt);
    for t in 0..nt as u32 {
        let r = root(&mut parent, t);
        let next = label_of_root.len() as u32;
        labels.push(*label_of_root.entry(r).or_insert(next));
    }
    (labels, label_of_root.len())
}

/// Splits a surface into its edge-connected parts, each with its own renumbered vertices (in
/// the order of the part's label, see [`component_labels`]).
pub fn components(surface: &TriangleSurface) -> Vec<TriangleSurface> {
    let (labels, count) = component_labels(surface);
    let mut parts = vec![TriangleSurface::default(); count];
    let mut maps: Vec<HashMap<u32, u32>> = vec![HashMap::new(); count];
    for (tri, &label) in surface.triangles.iter().zip(&labels) {
        let (part, map) = (&mut parts[label as usize], &mut maps[label as usize]);
        let t = tri.map(|v| {
            *map.entry(v).or_insert_with(|| {
                part.positions.push(surface.positions[v as usize]);
                part.positions.len() as u32 - 1
            })
        });
        part.triangles.push(t);
    }
    parts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A raw surface from positions and polygons, places = indices.
    pub(crate) fn raw(positions: &[[f64; 3]], faces: &[&[i64]]) -> RawSurface {
        let mut r = RawSurface::default();
        for (i, p) in positions.iter().enumerate() {
            r.push_vertex(*p, Place::Index(i));
        }
        for (i, f) in faces.iter().enumerate() {
            r.push_face(f.iter().copied(), Place::Index(i));
        }
        r
    }

    const TETRA: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    /// Outward faces of the tetrahedron.
    const TETRA_FACES: [&[i64]; 4] = [&[0, 2, 1], &[0, 1, 3], &[0, 3, 2], &[1, 2, 3]];

    fn signed_volume(s: &TriangleSurface) -> f64 {
        s.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| s.positions[v as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn a_tetrahedron_passes_unchanged() {
        let (s, w) = validate(raw(&TETRA, &TETRA_FACES), &SurfaceReadOptions::DEFAULT).unwrap();
        assert!(w.is_empty(), "{w:?}");
        assert_eq!(
            s.triangles,
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
        );
        assert!((signed_volume(&s) - 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn inward_and_inconsistent_orientations_are_fixed() {
        // All reversed: flipped whole.
        let rev: Vec<Vec<i64>> = TETRA_FACES
            .iter()
            .map(|f| f.iter().rev().copied().collect())
            .collect();
        let rev: Vec<&[i64]> = rev.iter().map(|f| f.as_slice()).collect();
        let (s, w) = validate(raw(&TETRA, &rev), &SurfaceReadOptions::DEFAULT).unwrap();
        assert_eq!(w, vec![SurfaceWarning::InwardOrientation { components: 1 }]);
        assert!(signed_volume(&s) > 0.0);
        // One reversed: that one flipped back.
        let one: [&[i64]; 4] = [&[0, 2, 1], &[0, 1, 3], &[0, 2, 3], &[1, 2, 3]];
        let (s, w) = validate(raw(&TETRA, &one), &SurfaceReadOptions::DEFAULT).unwrap();
        assert_eq!(
            w,
            vec![SurfaceWarning::InconsistentOrientation {
                count: 1,
                first: Place::Index(2)
            }]
        );
        assert_eq!(topology(&s).misoriented_edges, 0);
        assert!((signed_volume(&s) - 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn holes_are_errors_unless_allowed() {
        let open = &TETRA_FACES[..3];
        let e = validate(raw(&TETRA, open), &SurfaceReadOptions::DEFAULT).unwrap_err();
        match e {
            SurfaceError::OpenBoundary {
                loops: 1,
                loop_vertices: 3,
                vertex,
                vertex_at,
            } => {
                assert!([1, 2, 3].contains(&vertex));
                assert_eq!(vertex_at, Place::Index(vertex as usize));
            }
            e => panic!("{e}"),
        }
        let opts = SurfaceReadOptions::DEFAULT.with_allow_open(true);
        let (_, w) = validate(raw(&TETRA, open), &opts).unwrap();
        assert!(matches!(
            w.last(),
            Some(SurfaceWarning::OpenBoundary { loops: 1, .. })
        ));
    }

    #[test]
    fn non_manifold_edge_names_its_vertices() {
        // Two tetrahedra sharing the edge 0–1, plus a fin: three triangles on edge 0–1.
        let mut faces = TETRA_FACES.to_vec();
        faces.push(&[0, 1, 4]);
        let mut pos = TETRA.to_vec();
        pos.push([0.5, -1.0, 0.3]);
        let e = validate(raw(&pos, &faces), &SurfaceReadOptions::DEFAULT).unwrap_err();
        assert!(
            matches!(
                e,
                SurfaceError::NonManifoldEdge {
                    a: 0,
                    b: 1,
                    triangles: 3,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("vertices 0 and 1"), "{e}");
    }

    #[test]
    fn degenerate_duplicate_and_unreferenced_are_dropped() {
        let mut pos = TETRA.to_vec();
        pos.push([0.5, 0.0, 0.0]); // 4: on edge 0–1, used only by a flat triangle
        pos.push([9.0, 9.0, 9.0]); // 5: unused
        let mut faces = TETRA_FACES.to_vec();
        faces.push(&[0, 0, 1]); // repeated
        faces.push(&[0, 4, 1]); // zero area
        faces.push(&[2, 1, 0]); // duplicate of face 0
        let (s, w) = validate(raw(&pos, &faces), &SurfaceReadOptions::DEFAULT).unwrap();
        assert_eq!(s.triangles.len(), 4);
        assert_eq!(s.positions.len(), 4);
        assert_eq!(
            w,
            vec![
                SurfaceWarning::DegenerateFaces {
                    reason: Degeneracy::RepeatedVertex,
                    count: 1,
                    first: Place::Index(4)
                },
                SurfaceWarning::DegenerateFaces {
                    reason: Degeneracy::ZeroArea,
                    count: 1,
                    first: Place::Index(5)
                },
                SurfaceWarning::DuplicateFaces {
                    count: 1,
                    first: Place::Index(6)
                },
                SurfaceWarning::UnreferencedVertices {
                    count: 2,
                    first: Place::Index(4)
                },
            ]
        );
    }

    #[test]
    fn quads_split_along_the_shorter_diagonal() {
        // A kite: 0–2 is the short diagonal.
        let pos = [
            [0.0, 0.0, 0.0],
            [1.0, -3.0, 0.0],
            [2.0, 0.0, 0.0],
            [1.0, 3.0, 0.0],
        ];
        let opts = SurfaceReadOptions::DEFAULT.with_allow_open(true);
        let (s, _) = validate(raw(&pos, &[&[0, 1, 2, 3]]), &opts).unwrap();
        assert_eq!(s.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        let (s, _) = validate(raw(&pos, &[&[1, 2, 3, 0]]), &opts).unwrap();
        assert_eq!(s.triangles.len(), 2);
        for t in &s.triangles {
            // Every triangle uses the diagonal 0–2 (old indices 0 and 2 stay 0 and 2).
            assert!(t.contains(&0) && t.contains(&2), "{t:?}");
        }
    }

    #[test]
    fn components_are_counted_and_split() {
        let mut pos = TETRA.to_vec();
        pos.extend(TETRA.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
        let mut faces: Vec<Vec<i64>> = TETRA_FACES.iter().map(|f| f.to_vec()).collect();
        faces.extend(
            TETRA_FACES
                .iter()
                .map(|f| f.iter().map(|i| i + 4).collect()),
        );
        let faces: Vec<&[i64]> = faces.iter().map(|f| f.as_slice()).collect();
        let (s, w) = validate(raw(&pos, &faces), &SurfaceReadOptions::DEFAULT).unwrap();
        assert_eq!(w, vec![SurfaceWarning::SeveralComponents { count: 2 }]);
        let parts = components(&s);
        assert_eq!(parts.len(), 2);
        for p in &parts {
            assert_eq!((p.positions.len(), p.triangles.len()), (4, 4));
            assert!((signed_volume(p) - 1.0 / 6.0).abs() < 1e-12);
        }
        assert_eq!(parts[1].positions[0].x, 5.0);
    }

    #[test]
    fn errors_say_where() {
        let opts = SurfaceReadOptions::DEFAULT;
        let e = validate(raw(&TETRA, &[&[0, 1, 7]]), &opts).unwrap_err();
        assert!(
            matches!(
                e,
                SurfaceError::IndexOutOfRange {
                    at: Place::Index(0),
                    index: 7,
                    vertex_count: 4
                }
            ),
            "{e}"
        );
        let e = validate(raw(&TETRA, &[&[0, 1, 2], &[0, 1]]), &opts).unwrap_err();
        assert!(
            matches!(
                e,
                SurfaceError::FaceTooSmall {
                    at: Place::Index(1),
                    corners: 2
                }
            ),
            "{e}"
        );
        let mut pos = TETRA;
        pos[3][2] = -3e231;
        let e = validate(raw(&pos, &TETRA_FACES), &opts).unwrap_err();
        assert!(
            matches!(
                e,
                SurfaceError::CoordinateTooLarge {
                    at: Place::Index(3),
                    axis: 2,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("1e100"), "{e}");
        let mut pos = TETRA;
        pos[2][1] = f64::NAN;
        let e = validate(raw(&pos, &TETRA_FACES), &opts).unwrap_err();
        assert!(
            matches!(
                e,
                SurfaceError::NonFiniteCoordinate {
                    at: Place::Index(2),
                    axis: 1,
                    ..
                }
            ),
            "{e}"
        );
        let e = validate(raw(&TETRA, &[&[0, 0, 1]]), &opts).unwrap_err();
        assert!(matches!(e, SurfaceError::NoFaces { dropped: 1 }), "{e}");
    }

    #[test]
    fn a_moebius_strip_is_not_orientable() {
        // A triangulated strip of 6 quads closed with a half twist.
        let m = 6;
        let mut pos = Vec::new();
        for i in 0..m {
            let u = std::f64::consts::TAU * i as f64 / m as f64;
            for s in [-0.3, 0.3] {
                let (c, sn) = ((u / 2.0).cos(), (u / 2.0).sin());
                let r = 1.0 + s * c;
                pos.push([r * u.cos(), r * u.sin(), s * sn]);
            }
        }
        let mut faces: Vec<Vec<i64>> = Vec::new();
        for i in 0..m as i64 {
            let (a, b) = (2 * i, 2 * i + 1);
            let (c, d) = if i + 1 < m as i64 {
                (2 * i + 2, 2 * i + 3)
            } else {
                (1, 0) // the half twist swaps the sides
            };
            faces.push(vec![a, c, b]);
            faces.push(vec![b, c, d]);
        }
        let faces: Vec<&[i64]> = faces.iter().map(|f| f.as_slice()).collect();
        let opts = SurfaceReadOptions::DEFAULT.with_allow_open(true);
        let e = validate(raw(&pos, &faces), &opts).unwrap_err();
        assert!(matches!(e, SurfaceError::NonOrientable { .. }), "{e}");
    }

    #[test]
    fn a_closed_part_without_volume_is_an_error() {
        // A tetrahedron folded flat: its apex in the plane of its base.
        let pos = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.25, 0.25, 0.0],
        ];
        let faces: [&[i64]; 4] = [&[0, 2, 1], &[0, 1, 3], &[1, 2, 3], &[2, 0, 3]];
        let e = validate(raw(&pos, &faces), &SurfaceReadOptions::DEFAULT).unwrap_err();
        assert!(matches!(e, SurfaceError::NoVolume { .. }), "{e}");
        assert!(e.to_string().contains("encloses no volume"), "{e}");
        // The same tetrahedron with its apex lifted is fine.
        let mut lifted = pos;
        lifted[3][2] = 0.5;
        assert!(validate(raw(&lifted, &faces), &SurfaceReadOptions::DEFAULT).is_ok());
    }
}
