//! VTK XML unstructured grid (`.vtu`), ASCII: hexes only (type 12), with the per-hex
//! `scaled_jacobian` and `boundary_faces` bitmask as CellData.

use std::io::{self, Write};

use super::boundary::locate_boundary_faces;
use super::text::{write_float, write_uint};
use crate::hexmesh::HexMesh;

/// VTK_HEXAHEDRON; never VTK_VOXEL (11), whose node order differs.
const VTK_HEXAHEDRON: u64 = 12;

/// Data values go one element per line, unindented: indentation would be a third of the file.
pub(super) fn write<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
) -> io::Result<()> {
    let boundary = locate_boundary_faces(mesh);
    w.write_all(
        b"<?xml version=\"1.0\"?>\n\
          <VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" \
          header_type=\"UInt64\">\n  <UnstructuredGrid>\n",
    )?;
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        mesh.positions.len(),
        mesh.hexes.len()
    )?;

    w.write_all(b"      <Points>\n")?;
    open_array(w, "Float64", "Points", 3)?;
    for p in &mesh.positions {
        write_float(w, p.x)?;
        w.write_all(b" ")?;
        write_float(w, p.y)?;
        w.write_all(b" ")?;
        write_float(w, p.z)?;
        w.write_all(b"\n")?;
    }
    close_array(w)?;
    w.write_all(b"      </Points>\n")?;

    w.write_all(b"      <Cells>\n")?;
    open_array(w, "Int64", "connectivity", 1)?;
    for hex in &mesh.hexes {
        for (i, &v) in hex.iter().enumerate() {
            if i > 0 {
                w.write_all(b" ")?;
            }
            write_uint(w, u64::from(v))?;
        }
        w.write_all(b"\n")?;
    }
    close_array(w)?;
    open_array(w, "Int64", "offsets", 1)?;
    for end in (1..=mesh.hexes.len() as u64).map(|h| 8 * h) {
        write_uint(w, end)?;
        w.write_all(b"\n")?;
    }
    close_array(w)?;
    open_array(w, "UInt8", "types", 1)?;
    for _ in &mesh.hexes {
        write_uint(w, VTK_HEXAHEDRON)?;
        w.write_all(b"\n")?;
    }
    close_array(w)?;
    w.write_all(b"      </Cells>\n")?;

    w.write_all(b"      <CellData Scalars=\"scaled_jacobian\">\n")?;
    open_array(w, "Float64", "scaled_jacobian", 1)?;
    for &value in scaled_jacobian {
        write_float(w, value)?;
        w.write_all(b"\n")?;
    }
    close_array(w)?;
    // Bit f set: face HEX_FACES[f] of the hex is a boundary quad.
    open_array(w, "Int32", "boundary_faces", 1)?;
    for &mask in &boundary.hex_masks {
        write_uint(w, u64::from(mask))?;
        w.write_all(b"\n")?;
    }
    close_array(w)?;
    w.write_all(b"      </CellData>\n")?;

    w.write_all(b"    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n")
}

fn open_array<W: Write>(w: &mut W, data_type: &str, name: &str, components: u32) -> io::Result<()> {
    writeln!(
        w,
        "        <DataArray type=\"{data_type}\" Name=\"{name}\" NumberOfComponents=\"{components}\" \
         format=\"ascii\">"
    )
}

fn close_array<W: Write>(w: &mut W) -> io::Result<()> {
    w.write_all(b"        </DataArray>\n")
}
