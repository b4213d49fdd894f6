//! Branch decomposition: maximal paths whose inner vertices are all joints (degree 2).
//!
//! Input: a [`Skeleton`]. Output: its branches, each a vertex path with the edges between.
//! Components that are pure cycles (every vertex a joint) become one closed branch each.

use super::Skeleton;

/// A maximal path of the skeleton whose inner vertices all have degree 2.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Branch {
    /// Vertices along the branch; `vertices.len() == edges.len() + 1`. For a closed branch the
    /// last vertex equals the first.
    pub vertices: Vec<u32>,
    /// Edges along the branch, `edges[i]` joining `vertices[i]` and `vertices[i + 1]`.
    pub edges: Vec<u32>,
    /// True for a cycle made of joints only (no branching point, no extremity on it).
    pub closed: bool,
}

/// Splits a skeleton into branches. Every edge belongs to exactly one branch.
pub fn branches(skeleton: &Skeleton) -> Vec<Branch> {
    let degrees = skeleton.degrees();
    branches_between(
        skeleton,
        &degrees.iter().map(|&d| d != 2).collect::<Vec<_>>(),
    )
}

/// Splits a skeleton into paths between the vertices marked in `ends` (which must include
/// every vertex of degree ≠ 2); cycles without a marked vertex become closed branches.
pub fn branches_between(skeleton: &Skeleton, ends: &[bool]) -> Vec<Branch> {
    let incident = skeleton.incident_edges();
    let other = |e: u32, v: u32| {
        let [a, b] = skeleton.edges[e as usize];
        if a == v { b } else { a }
    };
    let mut used = vec![false; skeleton.edges.len()];
    let mut out = Vec::new();
    let walk = |start: u32, first: u32, used: &mut [bool]| -> Branch {
        let mut vertices = vec![start];
        let mut edges = vec![];
        let (mut v, mut e) = (start, first);
        loop {
            used[e as usize] = true;
            edges.push(e);
            let w = other(e, v);
            vertices.push(w);
            if w == start || ends[w as usize] {
                break;
            }
            let inc = &incident[w as usize];
            let next = if inc[0] == e { inc[1] } else { inc[0] };
            if used[next as usize] {
                break;
            }
            v = w;
            e = next;
        }
        Branch {
            vertices,
            edges,
            closed: false,
        }
    };
    for v in 0..skeleton.positions.len() as u32 {
        if !ends[v as usize] {
            continue;
        }
        for &e in &incident[v as usize] {
            if !used[e as usize] {
                out.push(walk(v, e, &mut used));
            }
        }
    }
    // What is left are cycles of joints.
    for e in 0..skeleton.edges.len() as u32 {
        if !used[e as usize] {
            let start = skeleton.edges[e as usize][0];
            let mut b = walk(start, e, &mut used);
            b.closed = true;
            out.push(b);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn skel(n: usize, edges: &[[u32; 2]]) -> Skeleton {
        Skeleton {
            positions: (0..n)
                .map(|i| DVec3::new(i as f64, (i * i) as f64, 0.0))
                .collect(),
            radii: vec![1.0; n],
            edges: edges.to_vec(),
        }
    }

    #[test]
    fn y_has_three_branches() {
        let s = skel(7, &[[0, 1], [1, 2], [0, 3], [3, 4], [0, 5], [5, 6]]);
        let b = branches(&s);
        assert_eq!(b.len(), 3);
        assert!(
            b.iter()
                .all(|b| b.vertices[0] == 0 && b.edges.len() == 2 && !b.closed)
        );
    }

    #[test]
    fn pure_cycle_is_one_closed_branch() {
        let s = skel(4, &[[0, 1], [1, 2], [2, 3], [3, 0]]);
        let b = branches(&s);
        assert_eq!(b.len(), 1);
        assert!(b[0].closed);
        assert_eq!(b[0].edges.len(), 4);
        assert_eq!(b[0].vertices.first(), b[0].vertices.last());
    }

    #[test]
    fn loop_at_branching_point() {
        // 0 has degree 3: a loop 0-1-2-0 and a tail 0-3.
        let s = skel(4, &[[0, 1], [1, 2], [2, 0], [0, 3]]);
        let b = branches(&s);
        assert_eq!(b.len(), 2);
        let total: usize = b.iter().map(|b| b.edges.len()).sum();
        assert_eq!(total, 4);
    }
}
