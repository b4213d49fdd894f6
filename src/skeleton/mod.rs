//! The skeleton stage: the 1-D input model (positions, a radius per vertex, edges), its readers,
//! validation, branch decomposition and resampling.
//!
//! Input: bytes or a file in one of the supported formats. Output: a validated [`Skeleton`].

mod branches;
pub mod read;
mod resample;
mod split;
mod validate;

pub use branches::{Branch, branches, branches_between};
pub use read::{
    ReadOptions, SkeletonError, SkeletonFormat, parse_skeleton, read_skeleton, read_skeleton_as,
};
pub use resample::{ResampleOptions, resample, resampled_vertex_estimate};
pub use split::{JunctionSplit, SplitOptions, split_junctions, split_junctions_at};
pub use validate::{
    COINCIDENT_TOLERANCE, RawEdge, RawSkeleton, RawVertex, Source, Warning, repair, validate,
};

use glam::DVec3;

/// A curve skeleton: vertex positions with a radius each, joined by undirected edges.
///
/// Invariants after [`validate`]: every coordinate and radius is finite, every radius is > 0,
/// edges index existing vertices, no self-loop, no duplicate edge, no isolated vertex, and the
/// two ends of every edge are at distinct positions.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Skeleton {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Radius of the tube at each vertex.
    pub radii: Vec<f64>,
    /// Undirected edges, as pairs of vertex indices.
    pub edges: Vec<[u32; 2]>,
}

impl Skeleton {
    /// The skeleton in the JSON input format (`vertices`, `radii`, `edges`), which the JSON
    /// reader reads back exactly.
    pub fn to_json(&self) -> String {
        #[derive(serde::Serialize)]
        struct Document<'a> {
            vertices: Vec<[f64; 3]>,
            radii: &'a [f64],
            edges: &'a [[u32; 2]],
        }
        let doc = Document {
            vertices: self.positions.iter().map(|p| p.to_array()).collect(),
            radii: &self.radii,
            edges: &self.edges,
        };
        // Plain numbers and arrays: serializing them cannot fail.
        serde_json::to_string(&doc).unwrap_or_default()
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// For each vertex, its incident edges (indices into `edges`), in edge order.
    pub fn incident_edges(&self) -> Incidence {
        let ends = self
            .edges
            .iter()
            .enumerate()
            .flat_map(|(e, &[a, b])| [(a as usize, e as u32), (b as usize, e as u32)]);
        let (offsets, edges) = crate::csr::csr(self.positions.len(), ends);
        Incidence { offsets, edges }
    }

    /// Degree of each vertex.
    pub fn degrees(&self) -> Vec<u32> {
        let mut deg = vec![0u32; self.positions.len()];
        for &[a, b] in &self.edges {
            deg[a as usize] += 1;
            deg[b as usize] += 1;
        }
        deg
    }

    /// Number of connected components (isolated vertices count as components).
    pub fn component_count(&self) -> usize {
        let mut parent: Vec<u32> = (0..self.positions.len() as u32).collect();
        fn find(p: &mut [u32], mut x: u32) -> u32 {
            while p[x as usize] != x {
                p[x as usize] = p[p[x as usize] as usize];
                x = p[x as usize];
            }
            x
        }
        let mut count = self.positions.len();
        for &[a, b] in &self.edges {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra as usize] = rb;
                count -= 1;
            }
        }
        count
    }

    /// Number of independent cycles (first Betti number): E − V + C.
    pub fn cycle_count(&self) -> usize {
        self.edges.len() + self.component_count() - self.positions.len()
    }

    /// Length of the diagonal of the axis-aligned bounding box of the positions.
    pub fn bbox_diagonal(&self) -> f64 {
        crate::bounds::bbox_diagonal(&self.positions)
    }
}

/// The edges incident to each vertex, in one flat array (compressed rows): `incidence[v]` is
/// the slice of vertex v's edges, in edge order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Incidence {
    offsets: Vec<u32>,
    edges: Vec<u32>,
}

impl Incidence {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Whether there is no vertex.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The edge lists of all vertices, in vertex order.
    pub fn iter(&self) -> impl Iterator<Item = &[u32]> {
        (0..self.len()).map(move |v| &self[v])
    }
}

impl std::ops::Index<usize> for Incidence {
    type Output = [u32];
    fn index(&self, v: usize) -> &[u32] {
        &self.edges[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}
