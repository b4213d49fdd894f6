//! A mutable manifold triangle mesh with the local operations the extraction needs: half-edge
//! and full-edge collapse under the link condition, edge flip, and decimation by shortest-edge
//! collapse.
//!
//! Input: a closed, consistently oriented triangle surface. Output: the same surface, coarser
//! or contracted, compacted back into plain arrays.

use glam::DVec3;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A triangle mesh whose faces and vertices can be removed in place.
pub(crate) struct Mesh {
    pub pos: Vec<DVec3>,
    pub faces: Vec<[u32; 3]>,
    pub face_alive: Vec<bool>,
    pub vert_alive: Vec<bool>,
    /// Alive faces around each vertex, unordered.
    pub vf: Vec<Vec<u32>>,
    pub alive_vertices: usize,
}

impl Mesh {
    pub fn new(pos: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Mesh {
        let mut vf = vec![Vec::new(); pos.len()];
        for (f, t) in faces.iter().enumerate() {
            for &v in t {
                vf[v as usize].push(f as u32);
            }
        }
        let vert_alive: Vec<bool> = vf.iter().map(|l| !l.is_empty()).collect();
        let alive_vertices = vert_alive.iter().filter(|&&a| a).count();
        Mesh {
            pos,
            face_alive: vec![true; faces.len()],
            faces,
            vert_alive,
            vf,
            alive_vertices,
        }
    }

    #[cfg(test)]
    pub fn alive_faces(&self) -> usize {
        self.face_alive.iter().filter(|&&a| a).count()
    }

    /// The vertices sharing a face with `v`, without duplicates.
    pub fn neighbours(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        for &f in &self.vf[v as usize] {
            for &w in &self.faces[f as usize] {
                if w != v && !out.contains(&w) {
                    out.push(w);
                }
            }
        }
    }

    /// The faces holding both `a` and `b`.
    pub fn edge_faces(&self, a: u32, b: u32) -> impl Iterator<Item = u32> + '_ {
        self.vf[a as usize]
            .iter()
            .copied()
            .filter(move |&f| self.faces[f as usize].contains(&b))
    }

    /// The two faces of edge (a, b), when it has exactly two.
    fn two_faces(&self, a: u32, b: u32) -> Option<(u32, u32)> {
        let mut ef = self.edge_faces(a, b);
        match (ef.next(), ef.next(), ef.next()) {
            (Some(f1), Some(f2), None) => Some((f1, f2)),
            _ => None,
        }
    }

    fn opposite(&self, f: u32, a: u32, b: u32) -> u32 {
        let t = self.faces[f as usize];
        t.into_iter().find(|&w| w != a && w != b).unwrap_or(a)
    }

    /// Whether collapsing edge (a, b) keeps the mesh a closed 2-manifold of the same
    /// topology: the edge has two faces and the common neighbours of a and b are exactly
    /// the two opposite vertices (the link condition).
    pub fn can_collapse(&self, a: u32, b: u32, scratch: &mut (Vec<u32>, Vec<u32>)) -> bool {
        if self.alive_vertices <= 4 {
            return false;
        }
        let Some((f1, f2)) = self.two_faces(a, b) else {
            return false;
        };
        let (c, d) = (self.opposite(f1, a, b), self.opposite(f2, a, b));
        if c == d {
            return false;
        }
        let (na, nb) = scratch;
        self.neighbours(a, na);
        self.neighbours(b, nb);
        na.iter()
            .filter(|w| nb.contains(w))
            .all(|&w| w == c || w == d)
    }

    /// Collapses `a` into `b`, moving `b` to `target`. The caller has checked
    /// [`Mesh::can_collapse`].
    pub fn collapse(&mut self, a: u32, b: u32, target: DVec3) {
        let faces_a = std::mem::take(&mut self.vf[a as usize]);
        for f in faces_a {
            let t = &mut self.faces[f as usize];
            if t.contains(&b) {
                self.face_alive[f as usize] = false;
                for w in *t {
                    if w != a {
                        self.vf[w as usize].retain(|&g| g != f);
                    }
                }
            } else {
                for w in t.iter_mut() {
                    if *w == a {
                        *w = b;
                    }
                }
                self.vf[b as usize].push(f);
            }
        }
        self.vert_alive[a as usize] = false;
        self.alive_vertices -= 1;
        self.pos[b as usize] = target;
    }

    /// Flips edge (a, b) when it has two faces and the opposite vertices are not yet joined.
    /// Returns whether it flipped.
    pub fn flip(&mut self, a: u32, b: u32) -> bool {
        let Some((f1, f2)) = self.two_faces(a, b) else {
            return false;
        };
        // Orient so that f1 runs a → b and f2 runs b → a.
        let runs = |f: u32, x: u32, y: u32| {
            let t = self.faces[f as usize];
            (0..3).any(|i| t[i] == x && t[(i + 1) % 3] == y)
        };
        let (f1, f2) = if runs(f1, a, b) { (f1, f2) } else { (f2, f1) };
        if !runs(f1, a, b) || !runs(f2, b, a) {
            return false;
        }
        let (c, d) = (self.opposite(f1, a, b), self.opposite(f2, a, b));
        if c == d
            || self.vf[c as usize]
                .iter()
                .any(|&f| self.faces[f as usize].contains(&d))
        {
            return false;
        }
        self.faces[f1 as usize] = [a, d, c];
        self.faces[f2 as usize] = [b, c, d];
        self.vf[a as usize].retain(|&f| f != f2);
        self.vf[b as usize].retain(|&f| f != f1);
        self.vf[c as usize].push(f2);
        self.vf[d as usize].push(f1);
        true
    }

    /// Alive, compacted copy: positions, faces and, for each new vertex, its old index.
    pub fn compact(&self) -> (Vec<DVec3>, Vec<[u32; 3]>, Vec<u32>) {
        let mut map = vec![u32::MAX; self.pos.len()];
        let mut old = Vec::with_capacity(self.alive_vertices);
        let mut pos = Vec::with_capacity(self.alive_vertices);
        for v in 0..self.pos.len() {
            if self.vert_alive[v] && !self.vf[v].is_empty() {
                map[v] = old.len() as u32;
                old.push(v as u32);
                pos.push(self.pos[v]);
            }
        }
        let faces = self
            .faces
            .iter()
            .zip(&self.face_alive)
            .filter(|(_, a)| **a)
            .map(|(t, _)| t.map(|v| map[v as usize]))
            .collect();
        (pos, faces, old)
    }

    pub fn face_normal(&self, t: [u32; 3]) -> DVec3 {
        let [a, b, c] = t.map(|v| self.pos[v as usize]);
        (b - a).cross(c - a)
    }

    /// Whether moving `a` onto `b`'s position keeps every surviving face around `a` turned
    /// roughly the same way and not degenerate.
    fn collapse_keeps_normals(&self, a: u32, b: u32) -> bool {
        let target = self.pos[b as usize];
        self.vf[a as usize].iter().all(|&f| {
            let t = self.faces[f as usize];
            if t.contains(&b) {
                return true;
            }
            let before = self.face_normal(t);
            let moved = t.map(|v| if v == a { b } else { v });
            let [p, q, r] = moved.map(|v| if v == b { target } else { self.pos[v as usize] });
            let after = (q - p).cross(r - p);
            let scale = (q - p).length_squared().max((r - p).length_squared());
            after.length() > 1e-3 * scale
                && before.dot(after) > 0.3 * before.length() * after.length()
        })
    }
}

#[derive(PartialEq)]
struct Candidate {
    len: f64,
    a: u32,
    b: u32,
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    // Reversed: the heap pops the shortest edge first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.len.total_cmp(&self.len)
    }
}

/// Decimates by half-edge collapses of the shortest edges until at most `target` vertices
/// remain or nothing more can collapse. Surviving vertices keep their original positions, so
/// per-vertex data of the input (normals, medial points) stays valid.
pub(crate) fn decimate(mesh: &mut Mesh, target: usize) {
    if mesh.alive_vertices <= target {
        return;
    }
    let mut heap = BinaryHeap::new();
    for t in mesh.faces.iter() {
        for i in 0..3 {
            let (a, b) = (t[i], t[(i + 1) % 3]);
            if a < b {
                let len = (mesh.pos[a as usize] - mesh.pos[b as usize]).length();
                heap.push(Candidate { len, a, b });
            }
        }
    }
    let mut scratch = (Vec::new(), Vec::new());
    let mut nbrs = Vec::new();
    while mesh.alive_vertices > target {
        let Some(Candidate { len, a, b }) = heap.pop() else {
            break;
        };
        if !mesh.vert_alive[a as usize] || !mesh.vert_alive[b as usize] {
            continue;
        }
        let now = (mesh.pos[a as usize] - mesh.pos[b as usize]).length();
        if now != len || mesh.edge_faces(a, b).next().is_none() {
            continue;
        }
        if !mesh.can_collapse(a, b, &mut scratch) {
            continue;
        }
        let (from, to) = if mesh.collapse_keeps_normals(a, b) {
            (a, b)
        } else if mesh.collapse_keeps_normals(b, a) {
            (b, a)
        } else {
            continue;
        };
        mesh.collapse(from, to, mesh.pos[to as usize]);
        mesh.neighbours(to, &mut nbrs);
        for &w in &nbrs {
            let len = (mesh.pos[w as usize] - mesh.pos[to as usize]).length();
            heap.push(Candidate {
                len,
                a: w.min(to),
                b: w.max(to),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::shapes::torus;

    fn euler(mesh: &Mesh) -> i64 {
        let (pos, faces, _) = mesh.compact();
        let mut edges = std::collections::HashSet::new();
        for t in &faces {
            for i in 0..3 {
                let (a, b) = (t[i], t[(i + 1) % 3]);
                edges.insert((a.min(b), a.max(b)));
            }
        }
        pos.len() as i64 - edges.len() as i64 + faces.len() as i64
    }

    #[test]
    fn decimation_keeps_the_topology() {
        let s = torus(1.0, 0.3, 64, 24);
        let mut mesh = Mesh::new(s.positions, s.triangles);
        decimate(&mut mesh, 200);
        assert!(mesh.alive_vertices <= 200, "{}", mesh.alive_vertices);
        assert_eq!(euler(&mesh), 0);
    }

    #[test]
    fn flip_keeps_the_topology() {
        let s = torus(1.0, 0.3, 16, 8);
        let mut mesh = Mesh::new(s.positions, s.triangles);
        let t = mesh.faces[0];
        assert!(mesh.flip(t[0], t[1]));
        assert_eq!(euler(&mesh), 0);
        assert_eq!(mesh.alive_faces(), 16 * 8 * 2);
    }
}
