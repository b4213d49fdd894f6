//! The frames stage: an orthonormal frame (tangent, normal) at every joint and extremity, which
//! fixes the rotation of its section about the skeleton.
//!
//! Frames start at a branching point from the first ring vertex of the branch's quad, and are
//! carried along the branch by rotation-minimizing frames (double reflection, Wang et al.
//! 2008). When the branch ends at another branching point, the angle between the carried frame
//! and that end's quad — reduced modulo a quarter turn to [−π/4, π/4] — is spread along the
//! branch by arc length. A cycle of joints is closed the same way, against its own start.
//!
//! With a target surface, the frames are then turned towards the principal axes of its
//! cross-sections ([`sections`]), within what gentle twists and the branch's ends allow.
//!
//! Input: a skeleton, its branches, a connection per vertex, and optionally a
//! [`SectionAxis`] per vertex. Output: one [`Frame`] per vertex (meaningful for joints and
//! extremities; the rest are left at their default).

mod sections;
pub use sections::{alignment_twists, section_axes};

use crate::connection::Connection;
use crate::skeleton::{Branch, Incidence, Skeleton};
use glam::{DQuat, DVec3};
use rayon::prelude::*;
use std::borrow::Cow;

/// The frame of a section: `tangent` along the skeleton, `normal` orthogonal to it, pointing to
/// the section's first ring vertex.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Frame {
    /// Unit tangent, oriented along the branch traversal.
    pub tangent: DVec3,
    /// Unit normal, orthogonal to the tangent.
    pub normal: DVec3,
}

/// The long principal axis of a section of the target, and how strongly the frame there
/// should follow it (0: not at all, 1: fully).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SectionAxis {
    /// Unit direction orthogonal to the skeleton.
    pub axis: DVec3,
    /// In [0, 1].
    pub weight: f64,
}

/// Computes the frames of all joints and extremities; with `sections` (one per vertex),
/// turned towards their axes.
pub fn compute_frames(
    skeleton: &Skeleton,
    branches: &[Branch],
    connections: &[Connection],
    incident: &Incidence,
    sections: Option<&[SectionAxis]>,
) -> Vec<Frame> {
    let sections = sections.filter(|s| s.len() == skeleton.positions.len());
    // Degree-2 vertices can be connected by a cube (sharp bends): frames restart there.
    let per_branch: Vec<Vec<(u32, Frame)>> = branches
        .par_iter()
        // A star's few branches (the connection stage's local meshes) stay on one thread.
        .with_min_len(16)
        .flat_map_iter(|b| {
            split_at_junctions(b, connections)
                .into_iter()
                .map(|piece| branch_frames(skeleton, &piece, connections, incident, sections))
        })
        .collect();
    let mut frames = vec![Frame::default(); skeleton.positions.len()];
    for list in per_branch {
        for (v, f) in list {
            frames[v as usize] = f;
        }
    }
    frames
}

/// Splits a branch at its inner vertices whose connection is not a dihedron.
fn split_at_junctions<'a>(branch: &'a Branch, connections: &[Connection]) -> Vec<Cow<'a, Branch>> {
    let n = branch.edges.len();
    let inner = |i: usize| is_branching(&connections[branch.vertices[i] as usize]);
    let cuts: Vec<usize> = (1..n).filter(|&i| inner(i)).collect();
    if cuts.is_empty() && !(branch.closed && inner(0)) {
        return vec![Cow::Borrowed(branch)];
    }
    let (mut vertices, mut edges) = (branch.vertices.clone(), branch.edges.clone());
    let mut cuts = cuts;
    if branch.closed {
        // Start the cycle at a junction, so that it becomes an open path from it to itself.
        let start = if inner(0) { 0 } else { cuts[0] };
        vertices.pop();
        vertices.rotate_left(start);
        edges.rotate_left(start);
        vertices.push(vertices[0]);
        cuts = (1..n)
            .filter(|&i| is_branching(&connections[vertices[i] as usize]))
            .collect();
    }
    let mut out = Vec::new();
    let mut from = 0;
    for cut in cuts.into_iter().chain(std::iter::once(n)) {
        out.push(Cow::Owned(Branch {
            vertices: vertices[from..=cut].to_vec(),
            edges: edges[from..cut].to_vec(),
            closed: false,
        }));
        from = cut;
    }
    out
}

fn is_branching(c: &Connection) -> bool {
    !matches!(c, Connection::Cap | Connection::Dihedron)
}

/// The port reference of the branch leaving vertex `v` through edge `e`.
fn reference(connections: &[Connection], incident: &Incidence, v: u32, e: u32) -> Option<DVec3> {
    let slot = incident[v as usize].iter().position(|&x| x == e)?;
    connections[v as usize].port_reference(slot)
}

fn unit_or(v: DVec3, fallback: DVec3) -> DVec3 {
    let l = v.length();
    if l > 1e-300 && l.is_finite() {
        v / l
    } else {
        fallback
    }
}

/// Any unit vector orthogonal to unit `t`, preferring the projection of `hint`.
fn orthogonal(t: DVec3, hint: Option<DVec3>) -> DVec3 {
    if let Some(h) = hint {
        let p = h - t * t.dot(h);
        if p.length() > 1e-6 * h.length() {
            return p.normalize();
        }
    }
    t.any_orthonormal_vector()
}

fn branch_frames(
    skeleton: &Skeleton,
    branch: &Branch,
    connections: &[Connection],
    incident: &Incidence,
    sections: Option<&[SectionAxis]>,
) -> Vec<(u32, Frame)> {
    let first = branch.vertices[0];
    let last = branch.vertices[branch.vertices.len() - 1];
    // Start from a branching end, so that extremities need no correction.
    let reversed: (Vec<u32>, Vec<u32>);
    let (verts, edges): (&[u32], &[u32]) = if !branch.closed
        && !is_branching(&connections[first as usize])
        && is_branching(&connections[last as usize])
    {
        reversed = (
            branch.vertices.iter().rev().copied().collect(),
            branch.edges.iter().rev().copied().collect(),
        );
        (&reversed.0, &reversed.1)
    } else {
        (&branch.vertices, &branch.edges)
    };
    let pos: Vec<DVec3> = verts
        .iter()
        .map(|&v| skeleton.positions[v as usize])
        .collect();
    let n = pos.len() - 1; // number of edges
    let seg: Vec<DVec3> = (0..n)
        .map(|i| unit_or(pos[i + 1] - pos[i], DVec3::X))
        .collect();
    let mut tangents = Vec::with_capacity(n + 1);
    for i in 0..=n {
        let t = if branch.closed {
            let (a, b) = (seg[(i + n - 1) % n], seg[i % n]);
            unit_or(a + b, b)
        } else if i == 0 {
            seg[0]
        } else if i == n {
            seg[n - 1]
        } else {
            unit_or(seg[i - 1] + seg[i], seg[i])
        };
        tangents.push(t);
    }
    let start_branching = !branch.closed && is_branching(&connections[verts[0] as usize]);
    let end_branching = !branch.closed && is_branching(&connections[verts[n] as usize]);
    let hint = if start_branching {
        reference(connections, incident, verts[0], edges[0])
    } else {
        None
    };
    let mut normals = Vec::with_capacity(n + 1);
    normals.push(orthogonal(tangents[0], hint));
    for i in 0..n {
        normals.push(double_reflection(
            pos[i],
            pos[i + 1],
            tangents[i],
            tangents[i + 1],
            normals[i],
        ));
    }
    // Residual twist against the end's quad (or the cycle's start), modulo a quarter turn.
    let twist = if end_branching {
        reference(connections, incident, verts[n], edges[n - 1])
            .map(|r| quarter_residual(tangents[n], normals[n], r))
            .unwrap_or(0.0)
    } else if branch.closed {
        quarter_residual(tangents[0], normals[n], normals[0])
    } else {
        0.0
    };
    let mut arc = vec![0.0; n + 1];
    for i in 0..n {
        arc[i + 1] = arc[i] + (pos[i + 1] - pos[i]).length();
    }
    let total = arc[n].max(f64::MIN_POSITIVE);
    let spread: Vec<DVec3> = (0..=n)
        .map(|i| {
            let normal = DQuat::from_axis_angle(tangents[i], twist * arc[i] / total) * normals[i];
            orthogonal(tangents[i], Some(normal))
        })
        .collect();
    let turns = match sections {
        // A cycle without branching point has no fixed frame to start from; it keeps its own.
        Some(sections) if !branch.closed => {
            let along = Along {
                verts,
                tangents: &tangents,
                normals: &spread,
                arc: &arc,
            };
            let ends = (start_branching, end_branching);
            section_turns(skeleton, connections, sections, &along, ends)
        }
        _ => vec![0.0; n + 1],
    };
    let mut out = Vec::with_capacity(n + 1);
    for i in 0..=n {
        let v = verts[i];
        if is_branching(&connections[v as usize]) || (branch.closed && i == n) {
            continue;
        }
        // Unturned, the spread frame as it is (bit for bit: a skeleton job's frames, which
        // have no sections, are not re-rounded).
        let normal = if turns[i] == 0.0 {
            spread[i]
        } else {
            let turned = DQuat::from_axis_angle(tangents[i], turns[i]) * spread[i];
            orthogonal(tangents[i], Some(turned))
        };
        out.push((
            v,
            Frame {
                tangent: tangents[i],
                normal,
            },
        ));
    }
    out
}

/// A branch's vertices with their tangents, frames' normals and arc lengths.
struct Along<'a> {
    verts: &'a [u32],
    tangents: &'a [DVec3],
    normals: &'a [DVec3],
    arc: &'a [f64],
}

/// The extra turns about the tangents that bring a branch's frames (`along`) towards the axes
/// of its `sections` ([`alignment_twists`]); `ends` says which ends are branching points,
/// whose frames stay (modulo quarter turns at the far end). Branching points want no turn.
fn section_turns(
    skeleton: &Skeleton,
    connections: &[Connection],
    sections: &[SectionAxis],
    along: &Along,
    ends: (bool, bool),
) -> Vec<f64> {
    let Along {
        verts,
        tangents,
        normals,
        arc,
    } = *along;
    let n = verts.len() - 1;
    let axis = |i: usize| sections[verts[i] as usize];
    let misalignment: Vec<f64> = (0..=n)
        .map(|i| quarter_residual(tangents[i], normals[i], axis(i).axis))
        .map(|m| if m.is_finite() { m } else { 0.0 })
        .collect();
    let weight: Vec<f64> = (0..=n)
        .map(|i| {
            let branching = is_branching(&connections[verts[i] as usize]);
            if branching { 0.0 } else { axis(i).weight }
        })
        .collect();
    let stiffness: Vec<f64> = (0..n)
        .map(|e| {
            let r =
                0.5 * (skeleton.radii[verts[e] as usize] + skeleton.radii[verts[e + 1] as usize]);
            let h = (arc[e + 1] - arc[e]).max(1e-12 * r);
            r / h
        })
        .collect();
    alignment_twists(&misalignment, &weight, &stiffness, ends.0, ends.1)
}

/// One double-reflection step of the rotation-minimizing frame from (x0, t0, r0) to (x1, t1).
pub fn double_reflection(x0: DVec3, x1: DVec3, t0: DVec3, t1: DVec3, r0: DVec3) -> DVec3 {
    let v1 = x1 - x0;
    let c1 = v1.dot(v1);
    if c1 <= 0.0 {
        return orthogonal(t1, Some(r0));
    }
    let r_l = r0 - (2.0 / c1) * v1.dot(r0) * v1;
    let t_l = t0 - (2.0 / c1) * v1.dot(t0) * v1;
    let v2 = t1 - t_l;
    let c2 = v2.dot(v2);
    let r1 = if c2 <= 1e-300 {
        r_l
    } else {
        r_l - (2.0 / c2) * v2.dot(r_l) * v2
    };
    orthogonal(t1, Some(r1))
}

/// The signed angle about `t` that turns `from` to the nearest of the four quarter turns of
/// `to` (both projected orthogonally to `t`), in [−π/4, π/4].
pub fn quarter_residual(t: DVec3, from: DVec3, to: DVec3) -> f64 {
    let a = orthogonal(t, Some(from));
    let b = orthogonal(t, Some(to));
    let angle = t.dot(a.cross(b)).atan2(a.dot(b));
    let q = std::f64::consts::FRAC_PI_2;
    angle - q * (angle / q).round()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmf_on_a_straight_line_has_no_twist() {
        let r0 = DVec3::Y;
        let mut r = r0;
        for i in 0..50 {
            let x0 = DVec3::new(i as f64, 0.0, 0.0);
            r = double_reflection(x0, x0 + DVec3::X, DVec3::X, DVec3::X, r);
        }
        assert!((r - r0).length() < 1e-12);
    }

    #[test]
    fn rmf_on_a_helix_stays_orthonormal() {
        let p = |s: f64| DVec3::new(s.cos(), s.sin(), 0.3 * s);
        let tan = |s: f64| DVec3::new(-s.sin(), s.cos(), 0.3).normalize();
        let mut r = orthogonal(tan(0.0), Some(DVec3::Z));
        for i in 0..200 {
            let (s0, s1) = (i as f64 * 0.05, (i + 1) as f64 * 0.05);
            r = double_reflection(p(s0), p(s1), tan(s0), tan(s1), r);
            assert!((r.length() - 1.0).abs() < 1e-12);
            assert!(r.dot(tan(s1)).abs() < 1e-12);
        }
    }

    #[test]
    fn residual_is_within_a_quarter_turn() {
        for k in 0..64 {
            let a = k as f64 * 0.1;
            let to = DVec3::new(0.0, a.cos(), a.sin());
            let r = quarter_residual(DVec3::X, DVec3::Y, to);
            assert!(r.abs() <= std::f64::consts::FRAC_PI_4 + 1e-12);
            // Turning by r lands on a quarter turn of `to`.
            let turned = DQuat::from_axis_angle(DVec3::X, r) * DVec3::Y;
            let c = turned.dot(to).abs().max(turned.cross(to).length());
            assert!((c - 1.0).abs() < 1e-9);
        }
    }
}
