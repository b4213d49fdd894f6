//! Legacy VTK 4.2 (`.vtk`), ASCII unstructured grid: hexes only (type 12), with the per-hex
//! `scaled_jacobian` and `boundary_faces` bitmask as CELL_DATA scalars.
//!
//! Version 4.2 with `CELLS n size` is what every VTK-based reader accepts (5.1 switched to
//! OFFSETS / CONNECTIVITY).

use std::io::{self, Write};

use super::boundary::locate_boundary_faces;
use super::text::{write_float, write_uint};
use crate::hexmesh::HexMesh;

pub(super) fn write<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
) -> io::Result<()> {
    let boundary = locate_boundary_faces(mesh);
    let hex_count = mesh.hexes.len();
    w.write_all(
        b"# vtk DataFile Version 4.2\ntubehex hexahedral mesh\nASCII\nDATASET UNSTRUCTURED_GRID\n",
    )?;

    writeln!(w, "POINTS {} double", mesh.positions.len())?;
    for p in &mesh.positions {
        write_float(w, p.x)?;
        w.write_all(b" ")?;
        write_float(w, p.y)?;
        w.write_all(b" ")?;
        write_float(w, p.z)?;
        w.write_all(b"\n")?;
    }

    // Each cell line is its node count then the nodes: 9 numbers per hex.
    writeln!(w, "CELLS {hex_count} {}", 9 * hex_count as u64)?;
    for hex in &mesh.hexes {
        w.write_all(b"8")?;
        for &v in hex {
            w.write_all(b" ")?;
            write_uint(w, u64::from(v))?;
        }
        w.write_all(b"\n")?;
    }

    // VTK_HEXAHEDRON; never VTK_VOXEL (11), whose node order differs.
    writeln!(w, "CELL_TYPES {hex_count}")?;
    for _ in &mesh.hexes {
        w.write_all(b"12\n")?;
    }

    writeln!(w, "CELL_DATA {hex_count}")?;
    w.write_all(b"SCALARS scaled_jacobian double 1\nLOOKUP_TABLE default\n")?;
    for &value in scaled_jacobian {
        write_float(w, value)?;
        w.write_all(b"\n")?;
    }
    // Bit f set: face HEX_FACES[f] of the hex is a boundary quad.
    w.write_all(b"SCALARS boundary_faces int 1\nLOOKUP_TABLE default\n")?;
    for &mask in &boundary.hex_masks {
        write_uint(w, u64::from(mask))?;
        w.write_all(b"\n")?;
    }
    Ok(())
}
