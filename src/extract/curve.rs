//! From the contracted mesh to a curve: collapse the shortest edge of a remaining triangle,
//! again and again, in the simplicial complex (no manifold restriction) until no triangle is
//! left. The edges left form the skeleton graph; thin tubes lose their meridians first, so
//! the cycles that survive are those of the shape's handles.

use glam::DVec3;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// A graph: positions and undirected edges (a < b, unique).
pub(crate) struct Graph {
    pub pos: Vec<DVec3>,
    pub edges: Vec<[u32; 2]>,
}

#[derive(PartialEq)]
struct Candidate(f64, u32, u32);
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0)
    }
}

pub(crate) fn collapse_to_curve(pos: &[DVec3], faces: &[[u32; 3]]) -> Graph {
    let n = pos.len();
    let mut pos = pos.to_vec();
    let mut weight = vec![1.0f64; n];
    let mut alive = vec![true; n];
    let mut tris: Vec<[u32; 3]> = faces.to_vec();
    let mut tri_alive = vec![true; tris.len()];
    let mut vt: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut heap = BinaryHeap::new();
    let link = |adj: &mut Vec<Vec<u32>>, a: u32, b: u32| {
        if a != b && !adj[a as usize].contains(&b) {
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    };
    for (f, t) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            vt[a as usize].push(f as u32);
            link(&mut adj, a, b);
            heap.push(Candidate(pos[a as usize].distance(pos[b as usize]), a, b));
        }
    }
    while let Some(Candidate(len, a, b)) = heap.pop() {
        let (au, bu) = (a as usize, b as usize);
        if !alive[au] || !alive[bu] || pos[au].distance(pos[bu]) != len {
            continue;
        }
        // Only edges of a remaining triangle collapse.
        if !vt[au].iter().any(|&f| tris[f as usize].contains(&b)) {
            continue;
        }
        // Merge a into b at the weighted centroid of what each stands for.
        let (wa, wb) = (weight[au], weight[bu]);
        pos[bu] = (pos[au] * wa + pos[bu] * wb) / (wa + wb);
        weight[bu] = wa + wb;
        alive[au] = false;
        for f in std::mem::take(&mut vt[au]) {
            let fu = f as usize;
            if !tri_alive[fu] {
                continue;
            }
            if tris[fu].contains(&b) {
                tri_alive[fu] = false;
                for w in tris[fu] {
                    if w != a {
                        vt[w as usize].retain(|&g| g != f);
                    }
                }
                continue;
            }
            for w in tris[fu].iter_mut() {
                if *w == a {
                    *w = b;
                }
            }
            // The same triangle may now exist twice: keep one.
            let mut key = tris[fu];
            key.sort_unstable();
            let duplicate = vt[bu].iter().any(|&g| {
                let mut k2 = tris[g as usize];
                k2.sort_unstable();
                tri_alive[g as usize] && k2 == key
            });
            if duplicate {
                tri_alive[fu] = false;
                for w in tris[fu] {
                    if w != b {
                        vt[w as usize].retain(|&g| g != f);
                    }
                }
            } else {
                vt[bu].push(f);
            }
        }
        for c in std::mem::take(&mut adj[au]) {
            adj[c as usize].retain(|&w| w != a);
            if c != b {
                link(&mut adj, c, b);
            }
        }
        for &f in &vt[bu] {
            for &w in &tris[f as usize] {
                if w != b {
                    heap.push(Candidate(pos[bu].distance(pos[w as usize]), b, w));
                }
            }
        }
    }
    let mut map = vec![u32::MAX; n];
    let mut out = Vec::new();
    for v in 0..n {
        if alive[v] && !adj[v].is_empty() {
            map[v] = out.len() as u32;
            out.push(pos[v]);
        }
    }
    let mut edges = Vec::new();
    for v in 0..n {
        for &w in &adj[v] {
            if (v as u32) < w && alive[v] && alive[w as usize] {
                edges.push([map[v], map[w as usize]]);
            }
        }
    }
    Graph { pos: out, edges }
}
