//! Chunks and gluing: four hexes per skeleton edge, joined through the ports that each
//! vertex's connection exposes.
//!
//! Every vertex contributes its own mesh vertices — the skeleton vertex, then the vertices of
//! its connection (ring vertices of its section for joints and extremities; surface vertices
//! and edge points on the sphere of radius r for branching points; the 27 lattice points of a
//! cube) — and, for each incident edge, a *port*: a centre and a ring of 8 vertices,
//! counter-clockwise seen from that edge, whose quadrants (centre, ring[2i], ring[2i+1],
//! ring[2i+2]) face the edge's chunk. A chunk joins the ports at its two ends with the quarter
//! turn that best aligns them, so all sharing happens through ports: the mesh is conforming by
//! construction, without merging or searching duplicate vertices.
//!
//! Input: a skeleton, a connection and a frame per vertex. Output: a [`HexMesh`].

use super::{BoundaryTag, HexMesh};
use crate::connection::{Connection, cube_face_axes};
use crate::frames::Frame;
use crate::skeleton::{Incidence, Skeleton};
use glam::DVec3;
use rayon::prelude::*;

/// Counts of what [`build_hex_mesh`] made.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct BuildStats {
    /// Hexes of the edge chunks (4 per edge).
    pub chunk_hexes: usize,
    /// Hexes of cube branching points (8 each).
    pub cube_hexes: usize,
}

/// A port: where a chunk attaches, as mesh vertex ids.
#[derive(Debug, Clone, Copy, Default)]
struct Port {
    center: u32,
    ring: [u32; 8],
}

/// The rare extras a group of vertices contributes: cube hexes and boundary quads.
#[derive(Default)]
struct Block {
    hexes: Vec<[u32; 8]>,
    walls: Vec<[u32; 4]>,
    caps: Vec<[u32; 4]>,
}

/// Where a group of vertices writes its positions and ports: its ranges of the global arrays.
struct Sink<'a> {
    positions: &'a mut [DVec3],
    ports: &'a mut [Port],
    np: usize,
    nq: usize,
}

impl Sink<'_> {
    fn position(&mut self, p: DVec3) {
        self.positions[self.np] = p;
        self.np += 1;
    }
    fn port(&mut self, p: Port) {
        self.ports[self.nq] = p;
        self.nq += 1;
    }
}

/// The stage's inputs, as one bundle.
struct Input<'a> {
    skeleton: &'a Skeleton,
    connections: &'a [Connection],
    frames: &'a [Frame],
    incident: &'a Incidence,
}

/// Number of mesh vertices a vertex with this connection contributes.
fn block_size(c: &Connection) -> usize {
    match c {
        Connection::Cap | Connection::Dihedron => 9,
        Connection::Surface { surface, .. } => {
            1 + surface.vertices.len() + surface.edge_points.len()
        }
        Connection::Cube(_) => 27,
    }
}

const RING_ANGLES: usize = 8;

/// cos and sin of the 8 ring angles k·45°.
const RING_COS_SIN: [(f64, f64); RING_ANGLES] = {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    [
        (1.0, 0.0),
        (h, h),
        (0.0, 1.0),
        (-h, h),
        (-1.0, 0.0),
        (-h, -h),
        (0.0, -1.0),
        (h, -h),
    ]
};

/// Vertices per work group of the parallel passes: large enough to amortize allocations.
const GROUP: usize = 2048;

/// Fewest items per task of the element-wise parallel passes: the local meshes the
/// connection stage builds to score its candidates have a few dozen hexes, and splitting
/// those across threads costs more than building them.
const PAR_MIN: usize = 4096;

/// Builds the coarse hex mesh.
///
/// `incident[v]` lists the edges of vertex v in the order its connection's quads follow
/// (as given by [`Skeleton::incident_edges`]).
pub fn build_hex_mesh(
    skeleton: &Skeleton,
    connections: &[Connection],
    frames: &[Frame],
    incident: &Incidence,
) -> (HexMesh, BuildStats) {
    let nv = skeleton.positions.len();
    let mut offsets = Vec::with_capacity(nv + 1);
    offsets.push(0u32);
    for c in connections {
        let last = *offsets.last().unwrap_or(&0);
        offsets.push(last + block_size(c) as u32);
    }
    // Ports in the order of (vertex, slot); their offsets follow the incidence lists.
    let mut port_offsets = Vec::with_capacity(nv + 1);
    port_offsets.push(0usize);
    for inc in incident.iter() {
        port_offsets.push(port_offsets[port_offsets.len() - 1] + inc.len());
    }
    // Each group of vertices fills its own disjoint ranges of the position and port arrays,
    // in parallel and in place; only the rare extras (cube hexes, caps) are collected. The
    // arrays are sized in parallel too: first-touching tens of megabytes on one core costs as
    // much as the filling.
    let mut positions = Vec::with_capacity(offsets[nv] as usize);
    positions
        .par_extend(rayon::iter::repeat_n(DVec3::ZERO, offsets[nv] as usize).with_min_len(PAR_MIN));
    let mut ports = Vec::with_capacity(port_offsets[nv]);
    ports
        .par_extend(rayon::iter::repeat_n(Port::default(), port_offsets[nv]).with_min_len(PAR_MIN));
    let ngroups = nv.div_ceil(GROUP);
    let mut position_slices = Vec::with_capacity(ngroups);
    let mut port_slices = Vec::with_capacity(ngroups);
    {
        let (mut rest_p, mut rest_q) = (positions.as_mut_slice(), ports.as_mut_slice());
        for g in 0..ngroups {
            let (lo, hi) = (g * GROUP, ((g + 1) * GROUP).min(nv));
            let (head, tail) = rest_p.split_at_mut((offsets[hi] - offsets[lo]) as usize);
            position_slices.push(head);
            rest_p = tail;
            let (head, tail) = rest_q.split_at_mut(port_offsets[hi] - port_offsets[lo]);
            port_slices.push(head);
            rest_q = tail;
        }
    }
    let input = Input {
        skeleton,
        connections,
        frames,
        incident,
    };
    let groups: Vec<Block> = position_slices
        .into_par_iter()
        .zip(port_slices)
        .enumerate()
        .map(|(g, (pos, prt))| {
            let mut block = Block::default();
            let mut sink = Sink {
                positions: pos,
                ports: prt,
                np: 0,
                nq: 0,
            };
            for v in g * GROUP..((g + 1) * GROUP).min(nv) {
                vertex_block(&input, v, offsets[v], &mut sink, &mut block);
            }
            block
        })
        .collect();
    let mut mesh = HexMesh {
        positions,
        ..HexMesh::default()
    };
    let mut extra_hexes = Vec::new();
    for g in groups {
        extra_hexes.extend_from_slice(&g.hexes);
        mesh.boundary_quads.extend_from_slice(&g.walls);
        mesh.boundary_tags
            .extend(std::iter::repeat_n(BoundaryTag::Wall, g.walls.len()));
        for cap in g.caps.chunks(4) {
            let tag = BoundaryTag::Cap(mesh.caps.len() as u32);
            mesh.caps.push(u32::MAX); // filled below
            mesh.boundary_quads.extend_from_slice(cap);
            mesh.boundary_tags
                .extend(std::iter::repeat_n(tag, cap.len()));
        }
    }
    // Caps were pushed in vertex order: name their skeleton vertices.
    let extremities = connections
        .iter()
        .enumerate()
        .filter(|(_, c)| matches!(c, Connection::Cap));
    for (cap, (v, _)) in mesh.caps.iter_mut().zip(extremities) {
        *cap = v as u32;
    }
    // The ports at both ends of edge e: its slot at a vertex is its place in the vertex's
    // incidence list (a few entries).
    let ne = skeleton.edges.len();
    let port_at = |v: u32, e: usize| {
        let inc = &incident[v as usize];
        let slot = inc.iter().position(|&x| x as usize == e).unwrap_or(0);
        ports[port_offsets[v as usize] + slot]
    };
    let edge_ports = |e: usize| {
        let [a, b] = skeleton.edges[e];
        (port_at(a, e), port_at(b, e))
    };
    let positions = &mesh.positions;
    let turns: Vec<u8> = (0..ne)
        .into_par_iter()
        .with_min_len(PAR_MIN)
        .map(|e| {
            let (a, b) = edge_ports(e);
            chunk_turn(positions, a, b) as u8
        })
        .collect();
    // Chunk hexes, walls and tags are written in parallel straight into the arrays the mesh
    // keeps (no temporary buffers copied afterwards).
    let mut hexes = Vec::with_capacity(4 * ne + extra_hexes.len());
    hexes.par_extend((0..4 * ne).into_par_iter().with_min_len(PAR_MIN).map(|i| {
        let (a, b) = edge_ports(i / 4);
        chunk_hex(a, b, usize::from(turns[i / 4]), i % 4)
    }));
    mesh.boundary_quads.reserve(8 * ne);
    mesh.boundary_quads
        .par_extend((0..8 * ne).into_par_iter().with_min_len(PAR_MIN).map(|j| {
            let h = hexes[j / 2];
            if j % 2 == 0 {
                [h[1], h[2], h[6], h[5]]
            } else {
                [h[2], h[3], h[7], h[6]]
            }
        }));
    mesh.boundary_tags
        .par_extend(rayon::iter::repeat_n(BoundaryTag::Wall, 8 * ne).with_min_len(PAR_MIN));
    let stats = BuildStats {
        chunk_hexes: hexes.len(),
        cube_hexes: extra_hexes.len(),
    };
    hexes.extend_from_slice(&extra_hexes);
    mesh.hexes = hexes;
    (mesh, stats)
}

/// The quarter turn (0..4) of the chunk joining ports `a` and `b`: the one that best aligns
/// their rings round the axis between their centres.
fn chunk_turn(positions: &[DVec3], a: Port, b: Port) -> usize {
    let p = |v: u32| positions[v as usize];
    let axis = p(b.center) - p(a.center);
    let dir = |c: u32, r: u32| {
        let d = p(r) - p(c);
        (d - axis * (axis.dot(d) / axis.length_squared().max(f64::MIN_POSITIVE)))
            .normalize_or_zero()
    };
    let da: [DVec3; 4] = std::array::from_fn(|k| dir(a.center, a.ring[2 * k]));
    let db: [DVec3; 4] = std::array::from_fn(|k| dir(b.center, b.ring[2 * k]));
    // a.ring[k] meets b.ring[s - k]: b's ring runs the other way round the shared axis.
    let mut best = (f64::NEG_INFINITY, 0usize);
    for s in 0..4 {
        let score: f64 = (0..4).map(|k| da[k].dot(db[(s + 4 - k) % 4])).sum();
        if score > best.0 {
            best = (score, s);
        }
    }
    best.1
}

/// Hex `i` (0..4) of the chunk joining ports `a` and `b` with quarter turn `turn`; its wall
/// quads are (1, 2, 6, 5) and (2, 3, 7, 6).
fn chunk_hex(a: Port, b: Port, turn: usize, i: usize) -> [u32; 8] {
    let s = 2 * turn;
    let rb = |k: usize| b.ring[(s + 16 - k) % RING_ANGLES];
    let k = 2 * i;
    [
        a.center,
        a.ring[k],
        a.ring[k + 1],
        a.ring[(k + 2) % 8],
        b.center,
        rb(k),
        rb(k + 1),
        rb(k + 2),
    ]
}

/// Connection-surface vertices move out to the crease of the tubes only when it lies beyond
/// this many radii: between two branches at an angle θ it lies at r / sin(θ/2), so branches
/// closer than about 84° get it, and right-angled or wider junctions keep the sphere.
const CREASE_THRESHOLD: f64 = 1.5;

/// How far from a branching point of radius `r` its connection-surface vertex in unit
/// direction `d` goes: r, or — between branches whose tubes overlap — out to where the ray
/// leaves the tubes (radius r round each arm), so that the wall between two tight branches
/// starts at their crease instead of deep inside both tubes. `arms`: each incident edge's
/// unit direction and length; the crease stays short of the first joint.
fn crease_distance(d: DVec3, r: f64, arms: &[(DVec3, f64)]) -> f64 {
    let threshold = CREASE_THRESHOLD;
    let mut rho = r;
    for &(a, len) in arms {
        let c = d.dot(a);
        if c <= 0.0 {
            continue;
        }
        let sin = (1.0 - c * c).max(0.0).sqrt();
        // Exit from the half-cylinder round the arm, its axial part within 0.8 of the edge.
        let exit = if sin > 1e-9 { r / sin } else { f64::INFINITY };
        let exit = exit.min(0.8 * len / c);
        rho = rho.max(exit);
    }
    if rho > threshold * r { rho } else { r }
}

/// Appends vertex `v`'s positions, ports, own hexes and boundary quads to `out`, with global
/// ids starting at `base`.
fn vertex_block(input: &Input, v: usize, base: u32, sink: &mut Sink, out: &mut Block) {
    let Input {
        skeleton,
        connections,
        frames,
        incident,
    } = *input;
    let x = skeleton.positions[v];
    let r = skeleton.radii[v];
    let neighbour = |e: u32| {
        let [a, b] = skeleton.edges[e as usize];
        skeleton.positions[if a as usize == v { b } else { a } as usize]
    };
    match &connections[v] {
        Connection::Cap | Connection::Dihedron => {
            let f = frames[v];
            let w = f.tangent.cross(f.normal);
            sink.position(x);
            for (c, s) in RING_COS_SIN {
                sink.position(x + r * (c * f.normal + s * w));
            }
            let forward: [u32; 8] = std::array::from_fn(|k| base + 1 + k as u32);
            let backward: [u32; 8] = std::array::from_fn(|k| forward[(8 - k) % 8]);
            let inc = &incident[v];
            // The slot whose neighbour lies furthest along the tangent gets the forward ring
            // (the last of equals).
            let (mut fwd, mut fwd_along) = (0, f64::NEG_INFINITY);
            for (slot, &e) in inc.iter().enumerate() {
                let along = (neighbour(e) - x).dot(f.tangent);
                if slot == 0 || along.total_cmp(&fwd_along).is_ge() {
                    (fwd, fwd_along) = (slot, along);
                }
            }
            for (slot, _) in inc.iter().enumerate() {
                let ahead = slot == fwd && (inc.len() == 2 || fwd_along >= 0.0);
                let ring = if ahead { forward } else { backward };
                sink.port(Port { center: base, ring });
                if inc.len() == 1 {
                    // The cap closes the tube: its quadrants, outward (away from the edge).
                    for i in 0..4 {
                        let k = 2 * i;
                        out.caps
                            .push([base, ring[(k + 2) % 8], ring[k + 1], ring[k]]);
                    }
                }
            }
        }
        Connection::Surface { surface, .. } => {
            let nsv = surface.vertices.len() as u32;
            sink.position(x);
            let arms: Vec<(DVec3, f64)> = incident[v]
                .iter()
                .map(|&e| {
                    let d = neighbour(e) - x;
                    (d.normalize_or_zero(), d.length())
                })
                .collect();
            for d in surface.vertices.iter().chain(&surface.edge_points) {
                sink.position(x + crease_distance(*d, r, &arms) * *d);
            }
            for (q, qe) in surface.quads.iter().zip(&surface.quad_edges) {
                let mut ring = [0u32; 8];
                for k in 0..4 {
                    ring[2 * k] = base + 1 + q[k];
                    ring[2 * k + 1] = base + 1 + nsv + qe[k];
                }
                sink.port(Port { center: base, ring });
            }
        }
        Connection::Cube(cube) => {
            // Lattice point (i, j, k) in {−1, 0, 1}³; corners pushed out towards the sphere.
            let id = |l: [i32; 3]| base + ((l[0] + 1) + 3 * (l[1] + 1) + 9 * (l[2] + 1)) as u32;
            for k in -1i32..=1 {
                for j in -1i32..=1 {
                    for i in -1i32..=1 {
                        let d = cube.axes[0] * i as f64
                            + cube.axes[1] * j as f64
                            + cube.axes[2] * k as f64;
                        let scale = [0.0, 1.0, 1.05, 1.15][(i.abs() + j.abs() + k.abs()) as usize];
                        sink.position(x + r * scale * d.normalize_or_zero());
                    }
                }
            }
            for k0 in -1..=0 {
                for j0 in -1..=0 {
                    for i0 in -1..=0 {
                        let c = |di: i32, dj: i32, dk: i32| id([i0 + di, j0 + dj, k0 + dk]);
                        out.hexes.push([
                            c(0, 0, 0),
                            c(1, 0, 0),
                            c(1, 1, 0),
                            c(0, 1, 0),
                            c(0, 0, 1),
                            c(1, 0, 1),
                            c(1, 1, 1),
                            c(0, 1, 1),
                        ]);
                    }
                }
            }
            let mut face_ports = [Port::default(); 6];
            for (f, port) in face_ports.iter_mut().enumerate() {
                let (a, u, w) = cube_face_axes(f);
                let sign = if f.is_multiple_of(2) { 1 } else { -1 };
                let at = |cu: i32, cw: i32| {
                    let mut l = [0i32; 3];
                    l[a] = sign;
                    l[u] = cu;
                    l[w] = cw;
                    id(l)
                };
                const RING: [(i32, i32); 8] = [
                    (1, 0),
                    (1, 1),
                    (0, 1),
                    (-1, 1),
                    (-1, 0),
                    (-1, -1),
                    (0, -1),
                    (1, -1),
                ];
                *port = Port {
                    center: at(0, 0),
                    ring: RING.map(|(cu, cw)| at(cu, cw)),
                };
                if cube.faces[f].is_none() {
                    for i in 0..4 {
                        let k = 2 * i;
                        let ring = port.ring;
                        out.walls
                            .push([port.center, ring[k], ring[k + 1], ring[(k + 2) % 8]]);
                    }
                }
            }
            for slot in 0..incident[v].len() {
                let f = cube
                    .faces
                    .iter()
                    .position(|s| *s == Some(slot as u32))
                    .unwrap_or(0);
                sink.port(face_ports[f]);
            }
        }
    }
}
