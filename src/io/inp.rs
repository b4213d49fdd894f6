//! Abaqus / CalculiX input deck (`.inp`), 1-based: `*NODE`, `*ELEMENT, TYPE=C3D8, ELSET=TUBE`,
//! and per boundary tag an element-based `*SURFACE` named after the tag, built from one
//! `*ELSET` per element face label (`<tag>_S1` .. `<tag>_S6`). The scaled Jacobian is not
//! stored.

use std::io::Write;

use super::IoError;
use super::boundary::{locate_boundary_faces, tag_groups};
use super::text::{write_float, write_uint};
use crate::hexmesh::HexMesh;

/// Abaqus limits data lines to 16 entries.
const ENTRIES_PER_LINE: usize = 16;

// Face `HEX_FACES[f]` is Abaqus face S(f + 1): S1 = (1,2,3,4), S2 = (5,8,7,6), S3 = (1,5,6,2),
// S4 = (2,6,7,3), S5 = (3,7,8,4), S6 = (4,8,5,1) have the vertex sets of HEX_FACES in order.
// The tests check this against the Abaqus table.

pub(super) fn write<W: Write>(w: &mut W, mesh: &HexMesh) -> Result<(), IoError> {
    // Locate every quad before writing, so a bad mesh fails with nothing written.
    let located = locate_boundary_faces(mesh);
    let mut quad_faces = Vec::with_capacity(located.quad_faces.len());
    for (quad, face) in located.quad_faces.iter().enumerate() {
        quad_faces.push(face.ok_or(IoError::UnmatchedBoundaryQuad { quad })?);
    }

    writeln!(
        w,
        "*HEADING\ntubehex hexahedral mesh: {} nodes, {} C3D8 elements",
        mesh.positions.len(),
        mesh.hexes.len()
    )?;

    w.write_all(b"*NODE\n")?;
    for (i, p) in mesh.positions.iter().enumerate() {
        write_uint(w, i as u64 + 1)?;
        for value in p.to_array() {
            w.write_all(b", ")?;
            write_float(w, value)?;
        }
        w.write_all(b"\n")?;
    }

    w.write_all(b"*ELEMENT, TYPE=C3D8, ELSET=TUBE\n")?;
    for (h, hex) in mesh.hexes.iter().enumerate() {
        write_uint(w, h as u64 + 1)?;
        for &v in hex {
            w.write_all(b", ")?;
            write_uint(w, u64::from(v) + 1)?;
        }
        w.write_all(b"\n")?;
    }

    for group in tag_groups(mesh) {
        let name = group.tag.name();
        // Element numbers (1-based) per face label.
        let mut by_face: [Vec<u64>; 6] = Default::default();
        for &q in &group.quads {
            let (hex, face) = quad_faces[q as usize];
            by_face[usize::from(face)].push(u64::from(hex) + 1);
        }
        for (f, elements) in by_face.iter_mut().enumerate() {
            if elements.is_empty() {
                continue;
            }
            // Duplicate quads would list an element twice.
            elements.sort_unstable();
            elements.dedup();
            writeln!(w, "*ELSET, ELSET={name}_S{}", f + 1)?;
            for line in elements.chunks(ENTRIES_PER_LINE) {
                for (i, &element) in line.iter().enumerate() {
                    if i > 0 {
                        w.write_all(b", ")?;
                    }
                    write_uint(w, element)?;
                }
                w.write_all(b"\n")?;
            }
        }
        writeln!(w, "*SURFACE, TYPE=ELEMENT, NAME={name}")?;
        for (f, elements) in by_face.iter().enumerate() {
            if !elements.is_empty() {
                writeln!(w, "{name}_S{0}, S{0}", f + 1)?;
            }
        }
    }
    Ok(())
}
