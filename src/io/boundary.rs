//! What the writers need to know about a mesh before writing it: input checks, boundary quads
//! grouped by tag, and which hex face each boundary quad is.

use std::collections::{BTreeMap, HashMap};

use super::IoError;
use crate::hexmesh::{BoundaryTag, HEX_FACES, HexMesh};

/// The boundary quads of one tag, in input order.
pub(super) struct TagGroup {
    /// The tag shared by the quads.
    pub tag: BoundaryTag,
    /// Indices into `HexMesh::boundary_quads`.
    pub quads: Vec<u32>,
}

/// Checks what every writer relies on: one SJ value per hex, one tag per boundary quad, and
/// vertex indices in range (an out-of-range index would silently produce a broken file).
pub(super) fn validate(mesh: &HexMesh, scaled_jacobian: &[f64]) -> Result<(), IoError> {
    if scaled_jacobian.len() != mesh.hexes.len() {
        return Err(IoError::QualityLengthMismatch {
            values: scaled_jacobian.len(),
            hexes: mesh.hexes.len(),
        });
    }
    if mesh.boundary_tags.len() != mesh.boundary_quads.len() {
        return Err(IoError::TagCountMismatch {
            tags: mesh.boundary_tags.len(),
            quads: mesh.boundary_quads.len(),
        });
    }
    let vertex_count = mesh.positions.len();
    let in_range = |v: u32| (v as usize) < vertex_count;
    if let Some((index, hex)) = mesh
        .hexes
        .iter()
        .enumerate()
        .find(|(_, hex)| !hex.iter().all(|&v| in_range(v)))
    {
        let vertex = hex
            .iter()
            .copied()
            .find(|&v| !in_range(v))
            .unwrap_or_default();
        return Err(IoError::VertexOutOfRange {
            element: "hex",
            index,
            vertex,
            vertex_count,
        });
    }
    if let Some((index, quad)) = mesh
        .boundary_quads
        .iter()
        .enumerate()
        .find(|(_, quad)| !quad.iter().all(|&v| in_range(v)))
    {
        let vertex = quad
            .iter()
            .copied()
            .find(|&v| !in_range(v))
            .unwrap_or_default();
        return Err(IoError::VertexOutOfRange {
            element: "boundary quad",
            index,
            vertex,
            vertex_count,
        });
    }
    Ok(())
}

/// The boundary quads grouped by tag, groups sorted by [`BoundaryTag::id`]. Only tags that
/// occur are listed. Requires [`validate`] to have passed (tags parallel to quads).
pub(super) fn tag_groups(mesh: &HexMesh) -> Vec<TagGroup> {
    let mut by_id: BTreeMap<u32, TagGroup> = BTreeMap::new();
    for (quad, &tag) in mesh.boundary_tags.iter().enumerate() {
        by_id
            .entry(tag.id())
            .or_insert_with(|| TagGroup {
                tag,
                quads: Vec::new(),
            })
            .quads
            .push(quad as u32);
    }
    by_id.into_values().collect()
}

/// Where the boundary quads sit in the hexes.
pub(super) struct BoundaryFaces {
    /// Per hex, bit `f` set when face `HEX_FACES[f]` is a boundary quad.
    pub hex_masks: Vec<u32>,
    /// Per boundary quad, the first hex (in hex order) having it as a face, and which face.
    pub quad_faces: Vec<Option<(u32, u8)>>,
}

fn sorted_key(mut vertices: [u32; 4]) -> [u32; 4] {
    vertices.sort_unstable();
    vertices
}

/// Matches boundary quads against hex faces by vertex set, in time linear in the mesh size.
///
/// Only the quads go into the hash map (the boundary is much smaller than the volume), and a
/// hex face is looked up only when its four vertices are all boundary vertices. Requires
/// [`validate`] to have passed.
pub(super) fn locate_boundary_faces(mesh: &HexMesh) -> BoundaryFaces {
    let mut on_boundary = vec![false; mesh.positions.len()];
    for quad in &mesh.boundary_quads {
        for &v in quad {
            on_boundary[v as usize] = true;
        }
    }
    // Duplicate quads share one key, so they get the same location.
    let mut location: HashMap<[u32; 4], Option<(u32, u8)>> =
        HashMap::with_capacity(mesh.boundary_quads.len());
    for quad in &mesh.boundary_quads {
        location.insert(sorted_key(*quad), None);
    }
    let mut hex_masks = vec![0u32; mesh.hexes.len()];
    for (h, (hex, mask)) in mesh.hexes.iter().zip(&mut hex_masks).enumerate() {
        for (f, face) in HEX_FACES.iter().enumerate() {
            let vertices = face.map(|local| hex[local]);
            if !vertices.iter().all(|&v| on_boundary[v as usize]) {
                continue;
            }
            if let Some(slot) = location.get_mut(&sorted_key(vertices)) {
                *mask |= 1 << f;
                slot.get_or_insert((h as u32, f as u8));
            }
        }
    }
    let quad_faces = mesh
        .boundary_quads
        .iter()
        .map(|quad| location.get(&sorted_key(*quad)).copied().flatten())
        .collect();
    BoundaryFaces {
        hex_masks,
        quad_faces,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two unit cubes side by side along x ([`crate::hexmesh::two_cubes`]), with their 10
    /// boundary quads.
    fn two_cubes() -> HexMesh {
        let mesh = crate::hexmesh::two_cubes();
        let mut boundary_quads = Vec::new();
        for (h, hex) in mesh.hexes.iter().enumerate() {
            for (f, face) in HEX_FACES.iter().enumerate() {
                let shared = (h == 0 && f == 3) || (h == 1 && f == 5);
                if !shared {
                    boundary_quads.push(face.map(|local| hex[local]));
                }
            }
        }
        let boundary_tags = vec![BoundaryTag::Wall; boundary_quads.len()];
        HexMesh {
            boundary_quads,
            boundary_tags,
            ..mesh
        }
    }

    #[test]
    fn hex_faces_are_the_documented_order() {
        assert_eq!(
            HEX_FACES,
            [
                [0, 3, 2, 1],
                [4, 5, 6, 7],
                [0, 1, 5, 4],
                [1, 2, 6, 5],
                [2, 3, 7, 6],
                [3, 0, 4, 7]
            ]
        );
    }

    #[test]
    fn masks_mark_all_but_the_shared_face() {
        let mesh = two_cubes();
        let faces = locate_boundary_faces(&mesh);
        assert_eq!(
            faces.hex_masks,
            vec![0b111111 & !(1 << 3), 0b111111 & !(1 << 5)]
        );
        assert!(faces.quad_faces.iter().all(Option::is_some));
        // Hex 0 contributes faces 0, 1, 2, 4, 5 (quads 0-4), hex 1 faces 0-4 (quads 5-9).
        assert_eq!(faces.quad_faces[0], Some((0, 0)));
        assert_eq!(faces.quad_faces[9], Some((1, 4)));
    }

    #[test]
    fn a_quad_on_no_hex_is_unlocated() {
        let mut mesh = two_cubes();
        // Vertices 0, 2, 8, 6 are all boundary vertices but form no hex face.
        mesh.boundary_quads.push([0, 2, 8, 6]);
        mesh.boundary_tags.push(BoundaryTag::Cap(0));
        let faces = locate_boundary_faces(&mesh);
        assert_eq!(faces.quad_faces.last(), Some(&None));
    }

    #[test]
    fn validate_rejects_bad_input() {
        let mesh = two_cubes();
        assert!(validate(&mesh, &[1.0, 1.0]).is_ok());
        assert!(matches!(
            validate(&mesh, &[1.0]),
            Err(IoError::QualityLengthMismatch {
                values: 1,
                hexes: 2
            })
        ));
        let mut bad = mesh.clone();
        bad.boundary_tags.pop();
        assert!(matches!(
            validate(&bad, &[1.0, 1.0]),
            Err(IoError::TagCountMismatch { tags: 9, quads: 10 })
        ));
        let mut bad = mesh.clone();
        bad.hexes[1][6] = 12;
        assert!(matches!(
            validate(&bad, &[1.0, 1.0]),
            Err(IoError::VertexOutOfRange {
                element: "hex",
                index: 1,
                vertex: 12,
                ..
            })
        ));
        let mut bad = mesh;
        bad.boundary_quads[3][0] = 99;
        assert!(matches!(
            validate(&bad, &[1.0, 1.0]),
            Err(IoError::VertexOutOfRange {
                element: "boundary quad",
                index: 3,
                vertex: 99,
                ..
            })
        ));
    }

    #[test]
    fn groups_sorted_by_id() {
        let mut mesh = two_cubes();
        mesh.boundary_tags[4] = BoundaryTag::Cap(1);
        mesh.boundary_tags[0] = BoundaryTag::Cap(0);
        let groups = tag_groups(&mesh);
        let summary: Vec<(BoundaryTag, usize)> =
            groups.iter().map(|g| (g.tag, g.quads.len())).collect();
        assert_eq!(
            summary,
            vec![
                (BoundaryTag::Wall, 8),
                (BoundaryTag::Cap(0), 1),
                (BoundaryTag::Cap(1), 1)
            ]
        );
        assert_eq!(groups[0].quads[0], 1);
    }
}
