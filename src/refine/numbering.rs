//! Numbering of the unique edges and faces of a hex mesh, in linear time and without hashing.
//!
//! Input: the hexes (8 vertex ids each, VTK order) and the vertex count. Output: an
//! [`EdgeIndex`] and a [`FaceIndex`], which give every undirected edge and every face (shared
//! by one or two hexes) one dense id, and answer "which id has edge (a, b) / face (a, b, c, d)".
//!
//! Every edge and face is filed in the bucket of its smallest vertex; a bucket holds the sorted,
//! deduplicated remaining vertex ids. Ids run through the buckets in vertex order, so they depend
//! only on the mesh, never on the thread count.

use crate::hexmesh::HEX_FACES;
use rayon::prelude::*;

/// The 12 edges of a hex as local node pairs (VTK order).
pub(crate) const HEX_EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [1, 2],
    [2, 3],
    [3, 0],
    [4, 5],
    [5, 6],
    [6, 7],
    [7, 4],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

/// Vertices per parallel block when buckets are deduplicated.
const BLOCK: usize = 4096;

/// Buckets of keys filed under their smallest vertex, deduplicated, with dense ids.
struct Buckets<K> {
    /// Start of each vertex's bucket in `keys` (length: vertices + 1).
    start: Vec<usize>,
    /// Number of distinct keys at the front of each bucket.
    len: Vec<u32>,
    /// Id of the first key of each vertex's bucket (length: vertices + 1).
    base: Vec<usize>,
    /// The keys; each bucket's distinct keys first, sorted, then leftovers.
    keys: Vec<K>,
}

impl<K: Copy + Ord + Default + Send + Sync> Buckets<K> {
    /// Files `items` (smallest vertex, key) and deduplicates each bucket.
    fn new(vertex_count: usize, count: usize, items: impl Fn(&mut dyn FnMut(u32, K))) -> Self {
        let mut start = vec![0usize; vertex_count + 1];
        items(&mut |v, _| start[v as usize + 1] += 1);
        for v in 0..vertex_count {
            start[v + 1] += start[v];
        }
        debug_assert_eq!(start[vertex_count], count);
        let mut cursor = start.clone();
        let mut keys = vec![K::default(); count];
        items(&mut |v, k| {
            let c = &mut cursor[v as usize];
            keys[*c] = k;
            *c += 1;
        });
        // Sort and deduplicate every bucket, in parallel over blocks of vertices.
        let mut blocks: Vec<(usize, &mut [K])> = Vec::new();
        let mut rest: &mut [K] = &mut keys;
        let mut v0 = 0;
        while v0 < vertex_count {
            let v1 = (v0 + BLOCK).min(vertex_count);
            let (head, tail) = rest.split_at_mut(start[v1] - start[v0]);
            blocks.push((v0, head));
            rest = tail;
            v0 = v1;
        }
        let lens: Vec<Vec<u32>> = blocks
            .into_par_iter()
            .map(|(v0, slice)| {
                let v1 = (v0 + BLOCK).min(vertex_count);
                let offset = start[v0];
                (v0..v1)
                    .map(|v| {
                        let b = &mut slice[start[v] - offset..start[v + 1] - offset];
                        b.sort_unstable();
                        let mut n = 0;
                        for i in 0..b.len() {
                            if n == 0 || b[i] != b[n - 1] {
                                b[n] = b[i];
                                n += 1;
                            }
                        }
                        n as u32
                    })
                    .collect()
            })
            .collect();
        let len: Vec<u32> = lens.into_iter().flatten().collect();
        let mut base = vec![0usize; vertex_count + 1];
        for v in 0..vertex_count {
            base[v + 1] = base[v] + len[v] as usize;
        }
        Buckets {
            start,
            len,
            base,
            keys,
        }
    }

    /// Number of distinct keys.
    fn count(&self) -> usize {
        self.base.last().copied().unwrap_or(0)
    }

    /// The distinct keys of vertex `v`'s bucket.
    fn bucket(&self, v: usize) -> &[K] {
        &self.keys[self.start[v]..self.start[v] + self.len[v] as usize]
    }

    /// Id of key `k` in vertex `v`'s bucket.
    fn find(&self, v: u32, k: K) -> Option<u32> {
        let v = v as usize;
        if v >= self.len.len() {
            return None;
        }
        let b = self.bucket(v);
        let i = if b.len() <= 16 {
            b.iter().position(|x| *x == k)?
        } else {
            b.binary_search(&k).ok()?
        };
        Some((self.base[v] + i) as u32)
    }

    /// For every distinct key in id order, `f(smallest vertex, key)`, computed in parallel.
    fn map<T: Send>(&self, f: impl Fn(u32, K) -> T + Sync) -> Vec<T> {
        let vertex_count = self.len.len();
        let blocks: Vec<Vec<T>> = (0..vertex_count.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let v1 = ((b + 1) * BLOCK).min(vertex_count);
                (b * BLOCK..v1)
                    .flat_map(|v| self.bucket(v).iter().map(move |k| (v, *k)))
                    .map(|(v, k)| f(v as u32, k))
                    .collect()
            })
            .collect();
        blocks.into_iter().flatten().collect()
    }
}

/// Dense ids of the undirected edges of a hex mesh.
pub(crate) struct EdgeIndex(Buckets<u32>);

impl EdgeIndex {
    /// Numbers the edges of `hexes`, whose vertex ids must be below `vertex_count`.
    pub(crate) fn new(hexes: &[[u32; 8]], vertex_count: usize) -> Self {
        EdgeIndex(Buckets::new(vertex_count, hexes.len() * 12, |emit| {
            for h in hexes {
                for [i, j] in HEX_EDGES {
                    let (a, b) = (h[i].min(h[j]), h[i].max(h[j]));
                    emit(a, b);
                }
            }
        }))
    }

    /// Number of distinct edges.
    pub(crate) fn count(&self) -> usize {
        self.0.count()
    }

    /// Id of edge (a, b), either direction, if it is an edge of the hexes.
    pub(crate) fn find(&self, a: u32, b: u32) -> Option<u32> {
        self.0.find(a.min(b), a.max(b))
    }

    /// `f(a, b)` for every edge (a ≤ b) in id order, computed in parallel.
    pub(crate) fn map<T: Send>(&self, f: impl Fn(u32, u32) -> T + Sync) -> Vec<T> {
        self.0.map(f)
    }
}

/// Dense ids of the quad faces of a hex mesh (a face shared by two hexes has one id).
pub(crate) struct FaceIndex(Buckets<[u32; 3]>);

/// A face's vertices sorted: the smallest, and the other three.
fn face_key(q: [u32; 4]) -> (u32, [u32; 3]) {
    let mut k = q;
    k.sort_unstable();
    (k[0], [k[1], k[2], k[3]])
}

impl FaceIndex {
    /// Numbers the faces of `hexes`, whose vertex ids must be below `vertex_count`.
    pub(crate) fn new(hexes: &[[u32; 8]], vertex_count: usize) -> Self {
        FaceIndex(Buckets::new(vertex_count, hexes.len() * 6, |emit| {
            for h in hexes {
                for f in &HEX_FACES {
                    let (a, k) = face_key(f.map(|i| h[i]));
                    emit(a, k);
                }
            }
        }))
    }

    /// Number of distinct faces.
    pub(crate) fn count(&self) -> usize {
        self.0.count()
    }

    /// Id of the face with these 4 vertices (any order), if it is a face of the hexes.
    pub(crate) fn find(&self, q: [u32; 4]) -> Option<u32> {
        let (a, k) = face_key(q);
        self.0.find(a, k)
    }

    /// `f(sorted vertices)` for every face in id order, computed in parallel.
    pub(crate) fn map<T: Send>(&self, f: impl Fn([u32; 4]) -> T + Sync) -> Vec<T> {
        self.0.map(|a, k| f([a, k[0], k[1], k[2]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two unit cubes sharing the face x = 1.
    fn two_cubes() -> Vec<[u32; 8]> {
        // Vertices: x in 0..3, y in 0..2, z in 0..2; id = x + 3 (y + 2 z).
        let id = |x: u32, y: u32, z: u32| x + 3 * (y + 2 * z);
        (0..2)
            .map(|x| {
                [
                    id(x, 0, 0),
                    id(x + 1, 0, 0),
                    id(x + 1, 1, 0),
                    id(x, 1, 0),
                    id(x, 0, 1),
                    id(x + 1, 0, 1),
                    id(x + 1, 1, 1),
                    id(x, 1, 1),
                ]
            })
            .collect()
    }

    #[test]
    fn shared_edges_and_faces_get_one_id() {
        let hexes = two_cubes();
        let e = EdgeIndex::new(&hexes, 12);
        let f = FaceIndex::new(&hexes, 12);
        // 2 cubes sharing a face: 12 + 12 − 4 edges, 6 + 6 − 1 faces.
        assert_eq!(e.count(), 20);
        assert_eq!(f.count(), 11);
        // Every hex edge and face is found, ids are dense and each id is hit.
        let mut seen_e = vec![false; e.count()];
        let mut seen_f = vec![false; f.count()];
        for h in &hexes {
            for [i, j] in HEX_EDGES {
                let id = e.find(h[i], h[j]);
                assert_eq!(id, e.find(h[j], h[i]));
                seen_e[id.unwrap() as usize] = true;
            }
            for q in &HEX_FACES {
                let q = q.map(|i| h[i]);
                let id = f.find(q).unwrap();
                assert_eq!(Some(id), f.find([q[2], q[0], q[3], q[1]]));
                seen_f[id as usize] = true;
            }
        }
        assert!(seen_e.iter().all(|s| *s) && seen_f.iter().all(|s| *s));
        // The shared face x = 1 is one id for both hexes.
        assert_eq!(f.find([1, 4, 7, 10]), f.find([10, 7, 4, 1]));
        // Absent edges and faces are not found; out-of-range vertices neither.
        assert_eq!(e.find(0, 2), None);
        assert_eq!(e.find(0, 99), None);
        assert_eq!(f.find([0, 1, 2, 3]), None);
        // Edge list in id order matches find.
        for (id, [a, b]) in e.map(|a, b| [a, b]).into_iter().enumerate() {
            assert!(a <= b);
            assert_eq!(e.find(a, b), Some(id as u32));
        }
        for (id, q) in f.map(|q| q).into_iter().enumerate() {
            assert_eq!(f.find(q), Some(id as u32));
        }
    }
}
