//! Gmsh MSH 4.1 and 2.2 (`.msh`), ASCII: hexes (type 5) in physical volume `volume` (tag 1),
//! boundary quads (type 3) in one physical surface per boundary tag (`wall`, `cap_<i>`, tag =
//! [`BoundaryTag::id`](crate::hexmesh::BoundaryTag::id)), and the scaled Jacobian as
//! `$ElementData` (quads repeat the value of their hex).
//!
//! Element tags: hexes 1..=H in mesh order, then the quads group by group. Node tags are the
//! vertex indices + 1.

use std::io::{self, Write};

use super::boundary::{TagGroup, locate_boundary_faces, tag_groups};
use super::text::{write_float, write_uint};
use crate::bounds::bounding_box;
use crate::hexmesh::HexMesh;
use glam::DVec3;

const GMSH_QUAD: u64 = 3;
const GMSH_HEX: u64 = 5;
/// Physical tag and entity tag of the single volume (a dimension-3 tag, so it may equal the
/// wall's dimension-2 tag).
const VOLUME_TAG: u64 = 1;

/// MSH 4.1: `$MeshFormat`, `$PhysicalNames`, `$Entities`, `$Nodes`, `$Elements`,
/// `$ElementData`.
pub(super) fn write_v41<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
) -> io::Result<()> {
    let groups = tag_groups(mesh);
    w.write_all(b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n")?;
    write_physical_names(w, &groups)?;

    // One volume entity, one surface entity per tag (entity tag = physical tag); the bounding
    // boxes are the mesh's, which readers only use as hints.
    // The origin twice for an empty mesh.
    let (lo, hi) = bounding_box(&mesh.positions).unwrap_or((DVec3::ZERO, DVec3::ZERO));
    let write_box = |w: &mut W| -> io::Result<()> {
        for value in [lo.x, lo.y, lo.z, hi.x, hi.y, hi.z] {
            w.write_all(b" ")?;
            write_float(w, value)?;
        }
        Ok(())
    };
    w.write_all(b"$Entities\n")?;
    writeln!(w, "0 0 {} 1", groups.len())?;
    for group in &groups {
        let id = u64::from(group.tag.id());
        write_uint(w, id)?;
        write_box(w)?;
        // One physical tag; no bounding curves.
        writeln!(w, " 1 {id} 0")?;
    }
    write_uint(w, VOLUME_TAG)?;
    write_box(w)?;
    write!(w, " 1 {VOLUME_TAG} {}", groups.len())?;
    for group in &groups {
        write!(w, " {}", group.tag.id())?;
    }
    w.write_all(b"\n$EndEntities\n")?;

    // All nodes in one block on the volume entity.
    let node_count = mesh.positions.len() as u64;
    w.write_all(b"$Nodes\n")?;
    if node_count == 0 {
        w.write_all(b"0 0 0 0\n")?;
    } else {
        writeln!(w, "1 {node_count} 1 {node_count}")?;
        writeln!(w, "3 {VOLUME_TAG} 0 {node_count}")?;
        for tag in 1..=node_count {
            write_uint(w, tag)?;
            w.write_all(b"\n")?;
        }
        for p in &mesh.positions {
            write_point(w, p.to_array())?;
        }
    }
    w.write_all(b"$EndNodes\n")?;

    let hex_count = mesh.hexes.len() as u64;
    let element_count = hex_count + mesh.boundary_quads.len() as u64;
    // `tag_groups` lists only tags that have quads, so no block is empty.
    let block_count = u64::from(hex_count > 0) + groups.len() as u64;
    w.write_all(b"$Elements\n")?;
    let min_tag = u64::from(element_count > 0);
    writeln!(w, "{block_count} {element_count} {min_tag} {element_count}")?;
    if hex_count > 0 {
        writeln!(w, "3 {VOLUME_TAG} {GMSH_HEX} {hex_count}")?;
        for (h, hex) in mesh.hexes.iter().enumerate() {
            write_uint(w, h as u64 + 1)?;
            write_one_based(w, hex)?;
        }
    }
    let mut element_tag = hex_count;
    for group in &groups {
        writeln!(w, "2 {} {GMSH_QUAD} {}", group.tag.id(), group.quads.len())?;
        for &q in &group.quads {
            element_tag += 1;
            write_uint(w, element_tag)?;
            write_one_based(w, &mesh.boundary_quads[q as usize])?;
        }
    }
    w.write_all(b"$EndElements\n")?;

    write_element_data(w, mesh, scaled_jacobian, &groups)
}

/// MSH 2.2: `$MeshFormat`, `$PhysicalNames`, `$Nodes`, `$Elements`, `$ElementData`.
pub(super) fn write_v22<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
) -> io::Result<()> {
    let groups = tag_groups(mesh);
    w.write_all(b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n")?;
    write_physical_names(w, &groups)?;

    w.write_all(b"$Nodes\n")?;
    writeln!(w, "{}", mesh.positions.len())?;
    for (i, p) in mesh.positions.iter().enumerate() {
        write_uint(w, i as u64 + 1)?;
        w.write_all(b" ")?;
        write_point(w, p.to_array())?;
    }
    w.write_all(b"$EndNodes\n")?;

    // `elm-number elm-type 2 physical elementary node...`; the elementary entity tag is the
    // physical tag, as in the 4.1 file.
    w.write_all(b"$Elements\n")?;
    writeln!(w, "{}", mesh.hexes.len() + mesh.boundary_quads.len())?;
    for (h, hex) in mesh.hexes.iter().enumerate() {
        write_uint(w, h as u64 + 1)?;
        write!(w, " {GMSH_HEX} 2 {VOLUME_TAG} {VOLUME_TAG}")?;
        write_one_based(w, hex)?;
    }
    let mut element_tag = mesh.hexes.len() as u64;
    for group in &groups {
        let id = group.tag.id();
        for &q in &group.quads {
            element_tag += 1;
            write_uint(w, element_tag)?;
            write!(w, " {GMSH_QUAD} 2 {id} {id}")?;
            write_one_based(w, &mesh.boundary_quads[q as usize])?;
        }
    }
    w.write_all(b"$EndElements\n")?;

    write_element_data(w, mesh, scaled_jacobian, &groups)
}

/// `dim tag "name"`: the volume, then one surface per tag.
fn write_physical_names<W: Write>(w: &mut W, groups: &[TagGroup]) -> io::Result<()> {
    w.write_all(b"$PhysicalNames\n")?;
    writeln!(w, "{}", groups.len() + 1)?;
    writeln!(w, "3 {VOLUME_TAG} \"volume\"")?;
    for group in groups {
        writeln!(w, "2 {} \"{}\"", group.tag.id(), group.tag.name())?;
    }
    w.write_all(b"$EndPhysicalNames\n")
}

/// One scalar per element, at time 0, time step 0, in element-tag order.
///
/// Hexes carry their scaled Jacobian; each quad carries that of the hex it bounds (NaN for a
/// quad on no hex). Gmsh would accept hexes only, but meshio (and so FEniCS and others reading
/// through it) ignores the element tags and needs one value per element in file order.
fn write_element_data<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
    groups: &[TagGroup],
) -> io::Result<()> {
    let quad_faces = locate_boundary_faces(mesh).quad_faces;
    w.write_all(b"$ElementData\n1\n\"scaled_jacobian\"\n1\n0\n3\n0\n1\n")?;
    writeln!(w, "{}", mesh.hexes.len() + mesh.boundary_quads.len())?;
    let hex_values = scaled_jacobian.iter().copied();
    let quad_values =
        groups
            .iter()
            .flat_map(|group| &group.quads)
            .map(|&q| match quad_faces[q as usize] {
                Some((hex, _)) => scaled_jacobian[hex as usize],
                None => f64::NAN,
            });
    for (index, value) in hex_values.chain(quad_values).enumerate() {
        write_uint(w, index as u64 + 1)?;
        w.write_all(b" ")?;
        write_float(w, value)?;
        w.write_all(b"\n")?;
    }
    w.write_all(b"$EndElementData\n")
}

fn write_point<W: Write>(w: &mut W, [x, y, z]: [f64; 3]) -> io::Result<()> {
    write_float(w, x)?;
    w.write_all(b" ")?;
    write_float(w, y)?;
    w.write_all(b" ")?;
    write_float(w, z)?;
    w.write_all(b"\n")
}

/// ` n1 n2 ...\n` with 1-based node tags.
fn write_one_based<W: Write>(w: &mut W, vertices: &[u32]) -> io::Result<()> {
    for &v in vertices {
        w.write_all(b" ")?;
        write_uint(w, u64::from(v) + 1)?;
    }
    w.write_all(b"\n")
}
