//! Numbering of the unique edges and faces of a hex mesh, in linear time and without hashing.
//!
//! Input: the hexes (8 vertex ids each, VTK order) and the vertex count. Output: an
//! [`EdgeIndex`] and a [`FaceIndex`], which give every undirected edge and every face (shared
//! by one or two hexes) one dense id, tell each hex the ids of its 12 edges and 6 faces, and
//! answer "which id has edge (a, b) / face (a, b, c, d)".
//!
//! Every hex edge (face) occurrence is filed in the bucket of its smallest vertex, with the
//! remaining vertex ids as key and its slot (12 h + local edge, 6 h + local face) as payload.
//! Each bucket is sorted; equal keys are one edge (face). Ids run through the buckets in vertex
//! order, so they depend only on the mesh, never on the thread count.

use crate::hexmesh::{HEX_EDGES, HEX_FACES};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// Vertices per parallel block.
const BLOCK: usize = 2048;

/// Occurrences filed under their smallest vertex, sorted per bucket, with dense ids.
struct Buckets<K> {
    /// Start of each vertex's bucket in `entries` (length: vertices + 1).
    start: Vec<usize>,
    /// Id of the first key of each vertex's bucket (length: vertices + 1).
    base: Vec<usize>,
    /// (key, slot) of every occurrence, sorted within each bucket.
    entries: Vec<(K, u32)>,
    /// The id of every slot.
    slot_ids: Vec<u32>,
}

impl<K: Copy + Ord + Default + Send + Sync> Buckets<K> {
    /// Files `count` occurrences; `items()` yields (smallest vertex, key) in slot order.
    fn new<I: Iterator<Item = (u32, K)>>(
        vertex_count: usize,
        count: usize,
        items: impl Fn() -> I,
    ) -> Self {
        let mut start = vec![0usize; vertex_count + 1];
        for (v, _) in items() {
            start[v as usize + 1] += 1;
        }
        for v in 0..vertex_count {
            start[v + 1] += start[v];
        }
        let mut cursor = start.clone();
        let mut entries = vec![(K::default(), 0u32); count];
        for (slot, (v, k)) in items().enumerate() {
            let c = &mut cursor[v as usize];
            entries[*c] = (k, slot as u32);
            *c += 1;
        }
        drop(cursor);
        // Sort each bucket and count its distinct keys, in parallel over blocks of vertices.
        let blocks = split_blocks(&mut entries, &start);
        let lens: Vec<Vec<u32>> = blocks
            .into_par_iter()
            .map(|(v0, slice)| {
                let v1 = (v0 + BLOCK).min(vertex_count);
                let offset = start[v0];
                (v0..v1)
                    .map(|v| {
                        let b = &mut slice[start[v] - offset..start[v + 1] - offset];
                        b.sort_unstable();
                        distinct(b)
                    })
                    .collect()
            })
            .collect();
        let mut base = Vec::with_capacity(vertex_count + 1);
        base.push(0usize);
        for n in lens.iter().flatten() {
            base.push(base[base.len() - 1] + *n as usize);
        }
        // Ids of every slot, in parallel over blocks: each slot is written by one block.
        let ids: Vec<AtomicU32> = (0..count).map(|_| AtomicU32::new(0)).collect();
        (0..vertex_count.div_ceil(BLOCK))
            .into_par_iter()
            .for_each(|b| {
                for v in b * BLOCK..((b + 1) * BLOCK).min(vertex_count) {
                    let mut id = base[v] as u32;
                    let bucket = &entries[start[v]..start[v + 1]];
                    for (i, (k, slot)) in bucket.iter().enumerate() {
                        if i > 0 && bucket[i - 1].0 != *k {
                            id += 1;
                        }
                        ids[*slot as usize].store(id, Ordering::Relaxed);
                    }
                }
            });
        let slot_ids = ids.into_iter().map(AtomicU32::into_inner).collect();
        Buckets {
            start,
            base,
            entries,
            slot_ids,
        }
    }

    /// Number of distinct keys.
    fn count(&self) -> usize {
        self.base.last().copied().unwrap_or(0)
    }

    /// Id of key `k` in vertex `v`'s bucket.
    fn find(&self, v: u32, k: K) -> Option<u32> {
        let v = v as usize;
        let (a, b) = (*self.start.get(v)?, *self.start.get(v + 1)?);
        let bucket = &self.entries[a..b];
        let mut id = self.base[v];
        for (i, (key, _)) in bucket.iter().enumerate() {
            if i > 0 && bucket[i - 1].0 != *key {
                id += 1;
            }
            if *key == k {
                return Some(id as u32);
            }
        }
        None
    }

    /// `out[id] = f(smallest vertex, key)` for every distinct key, in parallel.
    /// `out` must hold [`count`](Self::count) values.
    fn fill<T: Send>(&self, out: &mut [T], f: impl Fn(u32, K) -> T + Sync) {
        let vertex_count = self.start.len() - 1;
        let blocks = split_blocks(out, &self.base);
        blocks.into_par_iter().for_each(|(v0, slice)| {
            let mut i = 0;
            for v in v0..(v0 + BLOCK).min(vertex_count) {
                let bucket = &self.entries[self.start[v]..self.start[v + 1]];
                for (j, (k, _)) in bucket.iter().enumerate() {
                    if j == 0 || bucket[j - 1].0 != *k {
                        slice[i] = f(v as u32, *k);
                        i += 1;
                    }
                }
            }
        });
    }
}

/// Number of distinct keys in a sorted bucket.
fn distinct<K: PartialEq>(b: &[(K, u32)]) -> u32 {
    let mut n = 0;
    for i in 0..b.len() {
        if i == 0 || b[i - 1].0 != b[i].0 {
            n += 1;
        }
    }
    n
}

/// `data` split at `offsets[v0]` for v0 = 0, BLOCK, 2 BLOCK, …: (v0, that block's slice).
fn split_blocks<'a, T>(data: &'a mut [T], offsets: &[usize]) -> Vec<(usize, &'a mut [T])> {
    let vertex_count = offsets.len().saturating_sub(1);
    let mut blocks = Vec::with_capacity(vertex_count.div_ceil(BLOCK));
    let mut rest = data;
    let mut v0 = 0;
    while v0 < vertex_count {
        let v1 = (v0 + BLOCK).min(vertex_count);
        let (head, tail) = rest.split_at_mut(offsets[v1] - offsets[v0]);
        blocks.push((v0, head));
        rest = tail;
        v0 = v1;
    }
    blocks
}

/// Dense ids of the undirected edges of a hex mesh.
pub(crate) struct EdgeIndex(Buckets<u32>);

impl EdgeIndex {
    /// Numbers the edges of `hexes`, whose vertex ids must be below `vertex_count`.
    pub(crate) fn new(hexes: &[[u32; 8]], vertex_count: usize) -> Self {
        EdgeIndex(Buckets::new(vertex_count, hexes.len() * 12, || {
            hexes
                .iter()
                .flat_map(|h| HEX_EDGES.map(|[i, j]| (h[i].min(h[j]), h[i].max(h[j]))))
        }))
    }

    /// Number of distinct edges.
    pub(crate) fn count(&self) -> usize {
        self.0.count()
    }

    /// Ids of the 12 edges of hex `h` (in [`HEX_EDGES`] order).
    pub(crate) fn of_hex(&self, h: usize) -> &[u32] {
        &self.0.slot_ids[12 * h..12 * h + 12]
    }

    /// Id of edge (a, b), either direction, if it is an edge of the hexes.
    pub(crate) fn find(&self, a: u32, b: u32) -> Option<u32> {
        self.0.find(a.min(b), a.max(b))
    }

    /// `out[id] = f(a, b)` for every edge (a ≤ b), in parallel; `out` holds `count()` values.
    pub(crate) fn fill<T: Send>(&self, out: &mut [T], f: impl Fn(u32, u32) -> T + Sync) {
        self.0.fill(out, f)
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
        FaceIndex(Buckets::new(vertex_count, hexes.len() * 6, || {
            hexes
                .iter()
                .flat_map(|h| HEX_FACES.map(|f| face_key(f.map(|i| h[i]))))
        }))
    }

    /// Number of distinct faces.
    pub(crate) fn count(&self) -> usize {
        self.0.count()
    }

    /// Ids of the 6 faces of hex `h` (in [`HEX_FACES`] order).
    pub(crate) fn of_hex(&self, h: usize) -> &[u32] {
        &self.0.slot_ids[6 * h..6 * h + 6]
    }

    /// Id of the face with these 4 vertices (any order), if it is a face of the hexes.
    pub(crate) fn find(&self, q: [u32; 4]) -> Option<u32> {
        let (a, k) = face_key(q);
        self.0.find(a, k)
    }

    /// `out[id] = f(sorted vertices)` for every face, in parallel; `out` holds `count()` values.
    pub(crate) fn fill<T: Send>(&self, out: &mut [T], f: impl Fn([u32; 4]) -> T + Sync) {
        self.0.fill(out, |a, k| f([a, k[0], k[1], k[2]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two unit cubes sharing the face x = 1 ([`crate::hexmesh::two_cubes`]).
    fn two_cubes() -> Vec<[u32; 8]> {
        crate::hexmesh::two_cubes().hexes
    }

    #[test]
    fn shared_edges_and_faces_get_one_id() {
        let hexes = two_cubes();
        let e = EdgeIndex::new(&hexes, 12);
        let f = FaceIndex::new(&hexes, 12);
        // 2 cubes sharing a face: 12 + 12 − 4 edges, 6 + 6 − 1 faces.
        assert_eq!(e.count(), 20);
        assert_eq!(f.count(), 11);
        // Every hex edge and face is found, with the id recorded for the hex; ids are dense.
        let mut seen_e = vec![false; e.count()];
        let mut seen_f = vec![false; f.count()];
        for (hi, h) in hexes.iter().enumerate() {
            for (k, [i, j]) in HEX_EDGES.into_iter().enumerate() {
                let id = e.find(h[i], h[j]);
                assert_eq!(id, e.find(h[j], h[i]));
                assert_eq!(id, Some(e.of_hex(hi)[k]));
                seen_e[e.of_hex(hi)[k] as usize] = true;
            }
            for (k, q) in HEX_FACES.iter().enumerate() {
                let q = q.map(|i| h[i]);
                let id = f.find(q);
                assert_eq!(id, f.find([q[2], q[0], q[3], q[1]]));
                assert_eq!(id, Some(f.of_hex(hi)[k]));
                seen_f[f.of_hex(hi)[k] as usize] = true;
            }
        }
        assert!(seen_e.iter().all(|s| *s) && seen_f.iter().all(|s| *s));
        // The shared face x = 1 is one id for both hexes.
        assert_eq!(f.of_hex(0)[3], f.of_hex(1)[5]);
        // Absent edges and faces are not found; out-of-range vertices neither.
        assert_eq!(e.find(0, 2), None);
        assert_eq!(e.find(0, 99), None);
        assert_eq!(f.find([0, 1, 2, 3]), None);
        // Values in id order match find.
        let mut pairs = vec![[0u32; 2]; e.count()];
        e.fill(&mut pairs, |a, b| [a, b]);
        for (id, [a, b]) in pairs.into_iter().enumerate() {
            assert!(a <= b);
            assert_eq!(e.find(a, b), Some(id as u32));
        }
        let mut quads = vec![[0u32; 4]; f.count()];
        f.fill(&mut quads, |q| q);
        for (id, q) in quads.into_iter().enumerate() {
            assert_eq!(f.find(q), Some(id as u32));
        }
    }
}
