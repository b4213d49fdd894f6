//! MEDIT / INRIA `.mesh`, ASCII, 1-based: `Vertices` (ref 0), `Quadrilaterals` (ref =
//! [`BoundaryTag::id`](crate::hexmesh::BoundaryTag::id)), `Hexahedra` (ref 1). The format
//! has no place for per-element values, so the scaled Jacobian is not stored.

use std::io::{self, Write};

use super::text::{write_float, write_uint};
use crate::hexmesh::HexMesh;

/// Reference of every hex: the mesh is one volume.
const HEX_REF: u64 = 1;

pub(super) fn write<W: Write>(w: &mut W, mesh: &HexMesh) -> io::Result<()> {
    // Version 2 means double precision coordinates.
    w.write_all(b"MeshVersionFormatted 2\n\nDimension 3\n\n")?;

    writeln!(w, "Vertices\n{}", mesh.positions.len())?;
    for p in &mesh.positions {
        for value in p.to_array() {
            write_float(w, value)?;
            w.write_all(b" ")?;
        }
        w.write_all(b"0\n")?;
    }

    writeln!(w, "\nQuadrilaterals\n{}", mesh.boundary_quads.len())?;
    for (quad, tag) in mesh.boundary_quads.iter().zip(&mesh.boundary_tags) {
        write_one_based(w, quad)?;
        write_uint(w, u64::from(tag.id()))?;
        w.write_all(b"\n")?;
    }

    writeln!(w, "\nHexahedra\n{}", mesh.hexes.len())?;
    for hex in &mesh.hexes {
        write_one_based(w, hex)?;
        write_uint(w, HEX_REF)?;
        w.write_all(b"\n")?;
    }

    w.write_all(b"\nEnd\n")
}

/// `n1 n2 ... ` with 1-based indices, each followed by a space.
fn write_one_based<W: Write>(w: &mut W, vertices: &[u32]) -> io::Result<()> {
    for &v in vertices {
        write_uint(w, u64::from(v) + 1)?;
        w.write_all(b" ")?;
    }
    Ok(())
}
