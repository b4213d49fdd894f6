//! Self-overlap: boundary quads whose outside lies inside another hex, the sign of tubes that
//! interpenetrate (what hexcheck reports as "boundary faces inside the volume").

use crate::bounds::bounding_box;
use crate::hexmesh::{HEX_FACES, HexMesh};
use glam::{DMat3, DVec3, I64Vec3};
use rayon::prelude::*;
use std::collections::HashMap;

/// How many boundary quads of `mesh` have their outside inside another hex: the point just
/// out of the quad's centre (10⁻³ × the square root of its area, along its outward normal)
/// lies in a hex that shares no vertex with the quad (split into tetrahedra,
/// [`point_in_hex`]). 0 for a mesh whose tubes keep apart.
pub fn boundary_faces_inside_other_hexes(mesh: &HexMesh) -> usize {
    // Each hex goes into the grid of its size (cells of the power of two at or above its
    // box's largest extent), where it spans at most 2 × 2 × 2 cells; a query looks into
    // each size's grid. One grid for all would make a large hex fill many small cells.
    let mut grid: HashMap<(i32, I64Vec3), Vec<u32>> = HashMap::new();
    let mut levels: Vec<i32> = Vec::new();
    let key = |p: DVec3, level: i32| (p / 2f64.powi(level)).floor().as_i64vec3();
    for h in 0..mesh.hexes.len() {
        let Some((lo, hi)) = bounding_box(&mesh.hex_points(h)) else {
            continue;
        };
        let extent = (hi - lo).max_element();
        if !(extent.is_finite() && extent > 0.0) {
            continue;
        }
        let level = extent.log2().ceil().clamp(-1000.0, 1000.0) as i32;
        if !levels.contains(&level) {
            levels.push(level);
        }
        let (a, b) = (key(lo, level), key(hi, level));
        for i in a.x..=b.x {
            for j in a.y..=b.y {
                for k in a.z..=b.z {
                    grid.entry((level, I64Vec3::new(i, j, k)))
                        .or_default()
                        .push(h as u32);
                }
            }
        }
    }
    mesh.boundary_quads
        .par_iter()
        .filter(|q| {
            let p = q.map(|v| mesh.positions[v as usize]);
            let centre = (p[0] + p[1] + p[2] + p[3]) / 4.0;
            let cross = (p[2] - p[0]).cross(p[3] - p[1]);
            let out = centre + cross.normalize_or_zero() * (1e-3 * (0.5 * cross.length()).sqrt());
            let inside = |&h: &u32| {
                let h = h as usize;
                !q.iter().any(|v| mesh.hexes[h].contains(v))
                    && point_in_hex(&mesh.hex_points(h), out)
            };
            levels.iter().any(|&level| {
                grid.get(&(level, key(out, level)))
                    .is_some_and(|hexes| hexes.iter().any(inside))
            })
        })
        .count()
}

/// Whether `p` lies inside the hex with corners `x` (VTK order), the hex split into 24
/// tetrahedra through its centre and face centres: unlike the inversion of the trilinear map,
/// this cannot converge to a spurious parameter inside a distorted hex.
pub fn point_in_hex(x: &[DVec3; 8], p: DVec3) -> bool {
    let Some((lo, hi)) = bounding_box(x) else {
        return false;
    };
    if p.cmplt(lo).any() || p.cmpgt(hi).any() {
        return false;
    }
    let centre = x.iter().sum::<DVec3>() / 8.0;
    HEX_FACES.iter().any(|f| {
        let face = f.iter().map(|&k| x[k]).sum::<DVec3>() / 4.0;
        (0..4).any(|k| {
            let m = DMat3::from_cols(face - centre, x[f[k]] - centre, x[f[(k + 1) % 4]] - centre);
            if m.determinant().abs() < 1e-300 {
                return false;
            }
            let l = m.inverse() * (p - centre);
            l.min_element() > 0.0 && l.element_sum() < 1.0
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexmesh::{BoundaryTag, boundary_faces};

    /// Two cubes of sides `a` and `b`, with their lowest corners at the origin and `at`.
    fn two_cubes(a: f64, b: f64, at: DVec3) -> HexMesh {
        let unit = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(0.0, 1.0, 1.0),
        ];
        let mut mesh = HexMesh {
            positions: unit
                .map(|c| c * a)
                .iter()
                .chain(&unit.map(|c| at + c * b))
                .copied()
                .collect(),
            hexes: vec![[0, 1, 2, 3, 4, 5, 6, 7], [8, 9, 10, 11, 12, 13, 14, 15]],
            ..HexMesh::default()
        };
        mesh.boundary_quads = boundary_faces(&mesh);
        mesh.boundary_tags = vec![BoundaryTag::Wall; mesh.boundary_quads.len()];
        mesh
    }

    #[test]
    fn interpenetrating_cubes_are_seen() {
        assert_eq!(
            boundary_faces_inside_other_hexes(&two_cubes(1.0, 1.0, DVec3::new(2.0, 0.0, 0.0))),
            0
        );
        // Shifted by (0.4, 0.3, 0.2), each cube has three faces whose centres lie inside the
        // other.
        let through = two_cubes(1.0, 1.0, DVec3::new(0.4, 0.3, 0.2));
        assert_eq!(boundary_faces_inside_other_hexes(&through), 6);
    }

    #[test]
    fn hexes_of_very_different_sizes_are_found() {
        // A cube of 0.01 inside one of 100: its six faces are inside, the big one's are not.
        let nested = two_cubes(100.0, 0.01, DVec3::new(37.0, 52.5, 80.0));
        assert_eq!(boundary_faces_inside_other_hexes(&nested), 6);
        // The small one outside, by a tenth of its size.
        let apart = two_cubes(100.0, 0.01, DVec3::new(100.001, 52.5, 80.0));
        assert_eq!(boundary_faces_inside_other_hexes(&apart), 0);
        assert_eq!(boundary_faces_inside_other_hexes(&HexMesh::default()), 0);
    }
}
