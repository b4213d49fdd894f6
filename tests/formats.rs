//! Mesh writers: every format written to bytes and read back, VTU and VTK by `vtkio`, MSH 4.1 /
//! 2.2, MEDIT and Abaqus INP by small whitespace-token parsers written here, independently of
//! the writers. Checked: counts, connectivity and node order, coordinates and scaled Jacobians
//! bit-exact, boundary tags.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use glam::DVec3;
use tubehex::hexmesh::{BoundaryTag, HexMesh};
use tubehex::io::{MeshFormat, mesh_to_bytes, write_mesh_file};
use vtkio::model::{Attribute, CellType, DataSet, IOBuffer, Piece, Vtk};

/// The hex faces, outward, in the order of the `boundary_faces` bitmask (the spec's table,
/// copied here rather than taken from the crate).
const FACES: [[usize; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

/// Abaqus C3D8 element faces S1..S6, 1-based local nodes, from the Abaqus manual.
const ABAQUS_FACES: [[usize; 4]; 6] = [
    [1, 2, 3, 4],
    [5, 8, 7, 6],
    [1, 5, 6, 2],
    [2, 6, 7, 3],
    [3, 7, 8, 4],
    [4, 8, 5, 1],
];

/// Coordinates that are awkward to print: inexact sums, tiny, huge, negative zero.
const AWKWARD: [f64; 8] = [
    0.1 + 0.2,
    1e-7,
    -1234.5678901234567,
    1e-300,
    -0.0,
    5e-324,
    1.7976931348623157e308,
    1e16,
];

/// An `nx × ny × nz` block of hexes in VTK order, with positions `grid · scale + offset`, its
/// boundary quads tagged `Cap(0)` on x = 0, `Cap(1)` on x = nx, `Wall` elsewhere.
fn block(nx: u32, ny: u32, nz: u32, scale: DVec3, offset: DVec3) -> HexMesh {
    let v = |x: u32, y: u32, z: u32| x + (nx + 1) * (y + (ny + 1) * z);
    let mut positions = Vec::new();
    for z in 0..=nz {
        for y in 0..=ny {
            for x in 0..=nx {
                positions.push(DVec3::new(x as f64, y as f64, z as f64) * scale + offset);
            }
        }
    }
    let mut hexes = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                hexes.push([
                    v(x, y, z),
                    v(x + 1, y, z),
                    v(x + 1, y + 1, z),
                    v(x, y + 1, z),
                    v(x, y, z + 1),
                    v(x + 1, y, z + 1),
                    v(x + 1, y + 1, z + 1),
                    v(x, y + 1, z + 1),
                ]);
            }
        }
    }
    // Boundary faces are the faces used by exactly one hex.
    let mut uses: HashMap<[u32; 4], usize> = HashMap::new();
    for hex in &hexes {
        for face in FACES {
            *uses.entry(sorted(face.map(|i| hex[i]))).or_default() += 1;
        }
    }
    let mut boundary_quads = Vec::new();
    let mut boundary_tags = Vec::new();
    for hex in &hexes {
        for face in FACES {
            let quad = face.map(|i| hex[i]);
            if uses[&sorted(quad)] == 1 {
                let xs = quad.map(|q| q % (nx + 1));
                boundary_tags.push(if xs == [0; 4] {
                    BoundaryTag::Cap(0)
                } else if xs == [nx; 4] {
                    BoundaryTag::Cap(1)
                } else {
                    BoundaryTag::Wall
                });
                boundary_quads.push(quad);
            }
        }
    }
    HexMesh {
        positions,
        hexes,
        boundary_quads,
        boundary_tags,
        caps: vec![0, 1],
    }
}

/// The 2×2×1 test block, with awkward coordinates everywhere.
fn test_mesh() -> HexMesh {
    let mut mesh = block(
        2,
        2,
        1,
        DVec3::new(1.5, 1.0, 1e-7),
        DVec3::new(0.1 + 0.2, -1234.5678901234567, 0.0),
    );
    for (i, &value) in AWKWARD.iter().enumerate() {
        mesh.positions[i][i % 3] = value;
        mesh.positions[17 - i][(i + 1) % 3] = -value;
    }
    mesh
}

/// One value per hex, some awkward.
fn test_sj(mesh: &HexMesh) -> Vec<f64> {
    (0..mesh.hexes.len())
        .map(|h| [1.0, 0.1 + 0.2, -0.0, 1e-300, -0.5][h % 5])
        .collect()
}

fn sorted(mut quad: [u32; 4]) -> [u32; 4] {
    quad.sort_unstable();
    quad
}

fn bits(values: &[f64]) -> Vec<u64> {
    values.iter().map(|v| v.to_bits()).collect()
}

fn position_bits(mesh: &HexMesh) -> Vec<u64> {
    bits(
        &mesh
            .positions
            .iter()
            .flat_map(|p| p.to_array())
            .collect::<Vec<_>>(),
    )
}

/// Expected quads per tag name, as oriented 0-based quads.
fn quads_by_tag(mesh: &HexMesh) -> BTreeMap<String, BTreeSet<[u32; 4]>> {
    let mut groups: BTreeMap<String, BTreeSet<[u32; 4]>> = BTreeMap::new();
    for (quad, tag) in mesh.boundary_quads.iter().zip(&mesh.boundary_tags) {
        groups.entry(tag.name()).or_default().insert(*quad);
    }
    groups
}

/// Expected `boundary_faces` bitmask per hex, computed by brute force over all quads.
fn expected_masks(mesh: &HexMesh) -> Vec<i64> {
    let boundary: BTreeSet<[u32; 4]> = mesh.boundary_quads.iter().map(|q| sorted(*q)).collect();
    mesh.hexes
        .iter()
        .map(|hex| {
            (0..6)
                .filter(|&f| boundary.contains(&sorted(FACES[f].map(|i| hex[i]))))
                .map(|f| 1 << f)
                .sum()
        })
        .collect()
}

fn text(mesh: &HexMesh, format: MeshFormat) -> String {
    let bytes = mesh_to_bytes(mesh, &test_sj(mesh), format).unwrap();
    String::from_utf8(bytes).unwrap()
}

// ---------------------------------------------------------------------------------------------
// VTU and VTK, read by vtkio

/// What vtkio found in an unstructured grid file.
struct VtkContent {
    points: Vec<f64>,
    /// Per cell, its vertex list.
    cells: Vec<Vec<u64>>,
    types: Vec<CellType>,
    cell_arrays: HashMap<String, IOBuffer>,
}

fn vtk_content(vtk: Vtk) -> VtkContent {
    let DataSet::UnstructuredGrid { mut pieces, .. } = vtk.data else {
        panic!("not an unstructured grid");
    };
    assert_eq!(pieces.len(), 1);
    let Piece::Inline(piece) = pieces.remove(0) else {
        panic!("piece not inline")
    };
    let points = match piece.points {
        IOBuffer::F64(points) => points,
        other => panic!("points are not Float64: {other:?}"),
    };
    let (connectivity, offsets) = piece.cells.cell_verts.into_xml();
    let mut start = 0;
    let cells = offsets
        .iter()
        .map(|&end| {
            let cell = connectivity[start as usize..end as usize].to_vec();
            start = end;
            cell
        })
        .collect();
    let cell_arrays = piece
        .data
        .cell
        .into_iter()
        .map(|attribute| match attribute {
            Attribute::DataArray(array) => (array.name, array.data),
            Attribute::Field { name, .. } => panic!("unexpected field {name}"),
        })
        .collect();
    VtkContent {
        points,
        cells,
        types: piece.cells.types,
        cell_arrays,
    }
}

fn check_vtk_content(mesh: &HexMesh, content: &VtkContent) {
    assert_eq!(content.points.len(), 3 * mesh.positions.len());
    assert_eq!(
        bits(&content.points),
        position_bits(mesh),
        "coordinates not bit-exact"
    );
    // Hexes only, in order, node order preserved.
    assert_eq!(content.types, vec![CellType::Hexahedron; mesh.hexes.len()]);
    let expected: Vec<Vec<u64>> = mesh
        .hexes
        .iter()
        .map(|h| h.iter().map(|&v| u64::from(v)).collect())
        .collect();
    assert_eq!(content.cells, expected);
    match &content.cell_arrays["scaled_jacobian"] {
        IOBuffer::F64(values) => assert_eq!(bits(values), bits(&test_sj(mesh))),
        other => panic!("scaled_jacobian is not Float64: {other:?}"),
    }
    let masks: Vec<i64> = match &content.cell_arrays["boundary_faces"] {
        IOBuffer::I32(values) => values.iter().map(|&m| i64::from(m)).collect(),
        other => panic!("boundary_faces is not Int32: {other:?}"),
    };
    assert_eq!(masks, expected_masks(mesh));
    assert_eq!(content.cell_arrays.len(), 2);
}

#[test]
fn vtu_reads_back_with_vtkio() {
    let mesh = test_mesh();
    let written = text(&mesh, MeshFormat::Vtu);
    assert!(written.contains("header_type=\"UInt64\""));
    assert!(written.contains("type=\"Int64\" Name=\"connectivity\""));
    assert!(written.contains("type=\"Int64\" Name=\"offsets\""));
    assert!(written.contains("type=\"UInt8\" Name=\"types\""));
    let vtk = Vtk::parse_xml(written.as_bytes()).unwrap();
    let content = vtk_content(vtk);
    check_vtk_content(&mesh, &content);
    // The 2×2×1 block: every hex has 4 boundary faces (bottom, top and two sides).
    let masks = expected_masks(&mesh);
    assert!(masks.iter().all(|m| m.count_ones() == 4), "{masks:?}");
}

#[test]
fn vtk_legacy_reads_back_with_vtkio() {
    let mesh = test_mesh();
    let written = text(&mesh, MeshFormat::Vtk);
    assert!(written.starts_with("# vtk DataFile Version 4.2\n"));
    assert!(written.contains(&format!(
        "\nCELLS {} {}\n",
        mesh.hexes.len(),
        9 * mesh.hexes.len()
    )));
    let vtk = Vtk::parse_legacy_be(written.as_bytes()).unwrap();
    check_vtk_content(&mesh, &vtk_content(vtk));
}

// ---------------------------------------------------------------------------------------------
// Gmsh MSH 4.1 and 2.2

/// `$Name` … `$EndName` sections, in file order, each as its whitespace tokens.
fn msh_sections(text: &str) -> Vec<(String, Vec<String>)> {
    let mut sections = Vec::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        let name = line
            .strip_prefix('$')
            .unwrap_or_else(|| panic!("stray line {line:?}"));
        let end = format!("$End{name}");
        let mut tokens = Vec::new();
        for body in lines.by_ref() {
            if body == end {
                break;
            }
            tokens.extend(body.split_whitespace().map(str::to_string));
        }
        sections.push((name.to_string(), tokens));
    }
    sections
}

/// A cursor over tokens.
struct Tokens<'a> {
    tokens: &'a [String],
    at: usize,
}

impl<'a> Tokens<'a> {
    fn new(tokens: &'a [String]) -> Self {
        Tokens { tokens, at: 0 }
    }
    fn word(&mut self) -> &'a str {
        let token = &self.tokens[self.at];
        self.at += 1;
        token
    }
    fn int(&mut self) -> u64 {
        self.word().parse().unwrap()
    }
    fn float(&mut self) -> f64 {
        self.word().parse().unwrap()
    }
    fn done(&self) -> bool {
        self.at == self.tokens.len()
    }
}

/// What a MSH file holds, version-independently.
#[derive(Default)]
struct MshContent {
    format: String,
    /// (dim, physical tag) → name.
    physical_names: HashMap<(u64, u64), String>,
    /// Node tag → coordinates.
    nodes: BTreeMap<u64, [f64; 3]>,
    /// (element tag, Gmsh type, physical tag, nodes), in file order.
    elements: Vec<(u64, u64, u64, Vec<u64>)>,
    /// (element tag, value) of `$ElementData "scaled_jacobian"`, in file order.
    scaled_jacobian: Vec<(u64, f64)>,
}

fn parse_physical_names(tokens: &[String], content: &mut MshContent) {
    let mut t = Tokens::new(tokens);
    for _ in 0..t.int() {
        let (dim, tag) = (t.int(), t.int());
        content
            .physical_names
            .insert((dim, tag), t.word().trim_matches('"').to_string());
    }
    assert!(t.done());
}

fn parse_element_data(tokens: &[String], content: &mut MshContent) {
    let mut t = Tokens::new(tokens);
    assert_eq!(t.int(), 1);
    assert_eq!(t.word(), "\"scaled_jacobian\"");
    assert_eq!(t.int(), 1);
    assert_eq!(t.float(), 0.0);
    assert_eq!(t.int(), 3);
    let (_step, components, count) = (t.int(), t.int(), t.int());
    assert_eq!(components, 1);
    for _ in 0..count {
        let tag = t.int();
        content.scaled_jacobian.push((tag, t.float()));
    }
    assert!(t.done());
}

fn parse_msh41(text: &str) -> MshContent {
    let mut content = MshContent::default();
    // Entity (dim, tag) → its physical tags.
    let mut entity_physicals: HashMap<(u64, u64), Vec<u64>> = HashMap::new();
    for (name, tokens) in msh_sections(text) {
        let mut t = Tokens::new(&tokens);
        match name.as_str() {
            "MeshFormat" => content.format = tokens.join(" "),
            "PhysicalNames" => parse_physical_names(&tokens, &mut content),
            "Entities" => {
                let counts = [t.int(), t.int(), t.int(), t.int()];
                assert_eq!(&counts[..2], &[0, 0], "no points or curves expected");
                for dim in [2, 3] {
                    for _ in 0..counts[dim as usize] {
                        let tag = t.int();
                        let bbox: Vec<f64> = (0..6).map(|_| t.float()).collect();
                        assert!(bbox[..3].iter().zip(&bbox[3..]).all(|(lo, hi)| lo <= hi));
                        let physicals = (0..t.int()).map(|_| t.int()).collect();
                        entity_physicals.insert((dim, tag), physicals);
                        let bounding = t.int();
                        for _ in 0..bounding {
                            t.word();
                        }
                    }
                }
            }
            "Nodes" => {
                let (blocks, total, min_tag, max_tag) = (t.int(), t.int(), t.int(), t.int());
                for _ in 0..blocks {
                    let (_dim, _entity, parametric, n) = (t.int(), t.int(), t.int(), t.int());
                    assert_eq!(parametric, 0);
                    let tags: Vec<u64> = (0..n).map(|_| t.int()).collect();
                    for tag in tags {
                        content.nodes.insert(tag, [t.float(), t.float(), t.float()]);
                    }
                }
                assert_eq!(content.nodes.len() as u64, total);
                if total > 0 {
                    assert_eq!(content.nodes.keys().next(), Some(&min_tag));
                    assert_eq!(content.nodes.keys().last(), Some(&max_tag));
                }
            }
            "Elements" => {
                let (blocks, total, min_tag, max_tag) = (t.int(), t.int(), t.int(), t.int());
                for _ in 0..blocks {
                    let (dim, entity, kind, n) = (t.int(), t.int(), t.int(), t.int());
                    let physicals = &entity_physicals[&(dim, entity)];
                    assert_eq!(physicals.len(), 1);
                    let node_count = match kind {
                        3 => 4,
                        5 => 8,
                        other => panic!("unexpected element type {other}"),
                    };
                    assert_eq!(dim, if kind == 5 { 3 } else { 2 });
                    for _ in 0..n {
                        let tag = t.int();
                        let nodes = (0..node_count).map(|_| t.int()).collect();
                        content.elements.push((tag, kind, physicals[0], nodes));
                    }
                }
                assert_eq!(content.elements.len() as u64, total);
                if total > 0 {
                    let tags: Vec<u64> = content.elements.iter().map(|e| e.0).collect();
                    assert_eq!(tags.iter().min(), Some(&min_tag));
                    assert_eq!(tags.iter().max(), Some(&max_tag));
                }
            }
            "ElementData" => parse_element_data(&tokens, &mut content),
            other => panic!("unexpected section {other}"),
        }
        if name == "Entities" || name == "Nodes" || name == "Elements" {
            assert!(t.done(), "trailing tokens in {name}");
        }
    }
    content
}

fn parse_msh22(text: &str) -> MshContent {
    let mut content = MshContent::default();
    for (name, tokens) in msh_sections(text) {
        let mut t = Tokens::new(&tokens);
        match name.as_str() {
            "MeshFormat" => content.format = tokens.join(" "),
            "PhysicalNames" => parse_physical_names(&tokens, &mut content),
            "Nodes" => {
                for _ in 0..t.int() {
                    let tag = t.int();
                    content.nodes.insert(tag, [t.float(), t.float(), t.float()]);
                }
                assert!(t.done());
            }
            "Elements" => {
                for _ in 0..t.int() {
                    let (tag, kind, tag_count) = (t.int(), t.int(), t.int());
                    assert_eq!(tag_count, 2);
                    let (physical, _elementary) = (t.int(), t.int());
                    let node_count = match kind {
                        3 => 4,
                        5 => 8,
                        other => panic!("unexpected element type {other}"),
                    };
                    let nodes = (0..node_count).map(|_| t.int()).collect();
                    content.elements.push((tag, kind, physical, nodes));
                }
                assert!(t.done());
            }
            "ElementData" => parse_element_data(&tokens, &mut content),
            other => panic!("unexpected section {other}"),
        }
    }
    content
}

fn check_msh_content(mesh: &HexMesh, content: &MshContent) {
    // Node tags 1..=n with the input coordinates.
    let tags: Vec<u64> = content.nodes.keys().copied().collect();
    assert_eq!(tags, (1..=mesh.positions.len() as u64).collect::<Vec<_>>());
    let coordinates: Vec<f64> = content.nodes.values().flatten().copied().collect();
    assert_eq!(
        bits(&coordinates),
        position_bits(mesh),
        "coordinates not bit-exact"
    );

    assert_eq!(
        content.physical_names.get(&(3, 1)).map(String::as_str),
        Some("volume")
    );
    let mut element_tags = BTreeSet::new();
    let mut hexes = Vec::new();
    let mut hex_tags = Vec::new();
    let mut quads: BTreeMap<String, BTreeSet<[u32; 4]>> = BTreeMap::new();
    let mut quad_count = 0;
    for (tag, kind, physical, nodes) in &content.elements {
        assert!(element_tags.insert(*tag), "element tag {tag} used twice");
        let zero_based: Vec<u32> = nodes
            .iter()
            .map(|&n| u32::try_from(n - 1).unwrap())
            .collect();
        if *kind == 5 {
            assert_eq!(*physical, 1);
            hexes.push(<[u32; 8]>::try_from(zero_based).unwrap());
            hex_tags.push(*tag);
        } else {
            let name = content.physical_names[&(2, *physical)].clone();
            quads
                .entry(name)
                .or_default()
                .insert(<[u32; 4]>::try_from(zero_based).unwrap());
            quad_count += 1;
        }
    }
    // Hexes in input order, node order preserved; quads keep their orientation and tag.
    assert_eq!(hexes, mesh.hexes);
    assert_eq!(quad_count, mesh.boundary_quads.len());
    assert_eq!(quads, quads_by_tag(mesh));
    // Tag ids are the documented ones.
    for tag in &mesh.boundary_tags {
        assert_eq!(
            content.physical_names[&(2, u64::from(tag.id()))],
            tag.name()
        );
    }
    assert_eq!(content.physical_names.len(), quads.len() + 1);

    // One value per element in file order (meshio ignores the tags): a hex's own scaled
    // Jacobian, for a quad that of the hex it bounds, found here by brute force.
    let sj = test_sj(mesh);
    let sj_tags: Vec<u64> = content.scaled_jacobian.iter().map(|e| e.0).collect();
    let element_tags: Vec<u64> = content.elements.iter().map(|e| e.0).collect();
    assert_eq!(sj_tags, element_tags);
    let expected: Vec<f64> = content
        .elements
        .iter()
        .map(|(tag, kind, _, nodes)| {
            if *kind == 5 {
                sj[hex_tags.iter().position(|t| t == tag).unwrap()]
            } else {
                let quad = sorted(
                    <[u64; 4]>::try_from(nodes.clone())
                        .unwrap()
                        .map(|n| n as u32 - 1),
                );
                let hex = mesh
                    .hexes
                    .iter()
                    .position(|hex| FACES.iter().any(|f| sorted(f.map(|i| hex[i])) == quad))
                    .unwrap();
                sj[hex]
            }
        })
        .collect();
    let values: Vec<f64> = content.scaled_jacobian.iter().map(|e| e.1).collect();
    assert_eq!(bits(&values), bits(&expected));
}

#[test]
fn msh41_reads_back() {
    let mesh = test_mesh();
    let content = parse_msh41(&text(&mesh, MeshFormat::Msh41));
    assert_eq!(content.format, "4.1 0 8");
    check_msh_content(&mesh, &content);
    let names: BTreeSet<&str> = content
        .physical_names
        .values()
        .map(String::as_str)
        .collect();
    assert_eq!(names, BTreeSet::from(["volume", "wall", "cap_0", "cap_1"]));
}

#[test]
fn msh22_reads_back() {
    let mesh = test_mesh();
    let content = parse_msh22(&text(&mesh, MeshFormat::Msh22));
    assert_eq!(content.format, "2.2 0 8");
    check_msh_content(&mesh, &content);
}

#[test]
fn msh_quads_per_tag() {
    let mesh = test_mesh();
    let expected = BTreeMap::from([("cap_0", 2), ("cap_1", 2), ("wall", 12)]);
    for format in [MeshFormat::Msh41, MeshFormat::Msh22] {
        let written = text(&mesh, format);
        let content = if format == MeshFormat::Msh41 {
            parse_msh41(&written)
        } else {
            parse_msh22(&written)
        };
        let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
        for (_, kind, physical, _) in &content.elements {
            if *kind == 3 {
                *counts
                    .entry(content.physical_names[&(2, *physical)].as_str())
                    .or_default() += 1;
            }
        }
        assert_eq!(counts, expected, "{format}");
    }
}

// ---------------------------------------------------------------------------------------------
// MEDIT

#[derive(Default)]
struct MeditContent {
    version: u64,
    dimension: u64,
    vertices: Vec<([f64; 3], u64)>,
    quads: Vec<([u64; 4], u64)>,
    hexes: Vec<([u64; 8], u64)>,
    ended: bool,
}

fn parse_medit(text: &str) -> MeditContent {
    let tokens: Vec<String> = text.split_whitespace().map(str::to_string).collect();
    let mut t = Tokens::new(&tokens);
    let mut content = MeditContent::default();
    while !t.done() {
        match t.word() {
            "MeshVersionFormatted" => content.version = t.int(),
            "Dimension" => content.dimension = t.int(),
            "Vertices" => {
                for _ in 0..t.int() {
                    content
                        .vertices
                        .push(([t.float(), t.float(), t.float()], t.int()));
                }
            }
            "Quadrilaterals" => {
                for _ in 0..t.int() {
                    content
                        .quads
                        .push(([t.int(), t.int(), t.int(), t.int()], t.int()));
                }
            }
            "Hexahedra" => {
                for _ in 0..t.int() {
                    let nodes = [(); 8].map(|()| t.int());
                    content.hexes.push((nodes, t.int()));
                }
            }
            "End" => {
                content.ended = true;
                assert!(t.done(), "tokens after End");
            }
            other => panic!("unexpected keyword {other}"),
        }
    }
    content
}

#[test]
fn medit_reads_back() {
    let mesh = test_mesh();
    let content = parse_medit(&text(&mesh, MeshFormat::Medit));
    assert_eq!(
        (content.version, content.dimension, content.ended),
        (2, 3, true)
    );
    let coordinates: Vec<f64> = content.vertices.iter().flat_map(|v| v.0).collect();
    assert_eq!(
        bits(&coordinates),
        position_bits(&mesh),
        "coordinates not bit-exact"
    );
    let hexes: Vec<[u32; 8]> = content
        .hexes
        .iter()
        .map(|(nodes, reference)| {
            assert_eq!(*reference, 1);
            nodes.map(|n| u32::try_from(n - 1).unwrap())
        })
        .collect();
    assert_eq!(hexes, mesh.hexes);
    // Quads in input order with ref = tag id.
    let quads: Vec<([u32; 4], u64)> = content
        .quads
        .iter()
        .map(|(n, r)| (n.map(|n| u32::try_from(n - 1).unwrap()), *r))
        .collect();
    let expected: Vec<([u32; 4], u64)> = mesh
        .boundary_quads
        .iter()
        .zip(&mesh.boundary_tags)
        .map(|(q, tag)| (*q, u64::from(tag.id())))
        .collect();
    assert_eq!(quads, expected);
    let mut per_ref: BTreeMap<u64, usize> = BTreeMap::new();
    for (_, reference) in &quads {
        *per_ref.entry(*reference).or_default() += 1;
    }
    assert_eq!(per_ref, BTreeMap::from([(1, 12), (2, 2), (3, 2)]));
}

// ---------------------------------------------------------------------------------------------
// Abaqus INP

/// A keyword line (`*NAME, KEY=VALUE, ...`) and the data lines after it, split on commas.
struct InpBlock {
    keyword: String,
    parameters: HashMap<String, String>,
    data: Vec<Vec<String>>,
}

fn parse_inp(text: &str) -> Vec<InpBlock> {
    let mut blocks: Vec<InpBlock> = Vec::new();
    for line in text.lines() {
        assert!(
            line.len() <= 256,
            "Abaqus line longer than 256 characters: {line}"
        );
        if line.starts_with("**") || line.trim().is_empty() {
            continue;
        }
        if let Some(keyword_line) = line.strip_prefix('*') {
            let mut parts = keyword_line.split(',').map(str::trim);
            let keyword = parts.next().unwrap().to_ascii_uppercase();
            let parameters = parts
                .map(|p| {
                    let (key, value) = p.split_once('=').unwrap_or((p, ""));
                    (key.trim().to_ascii_uppercase(), value.trim().to_string())
                })
                .collect();
            blocks.push(InpBlock {
                keyword,
                parameters,
                data: Vec::new(),
            });
        } else {
            let fields: Vec<String> = line
                .split(',')
                .map(|f| f.trim().to_string())
                .filter(|f| !f.is_empty())
                .collect();
            assert!(
                fields.len() <= 16,
                "more than 16 entries on a data line: {line}"
            );
            blocks
                .last_mut()
                .expect("data before any keyword")
                .data
                .push(fields);
        }
    }
    blocks
}

/// Checks an INP file against `mesh`; returns the number of quads per surface name.
fn check_inp(mesh: &HexMesh, text: &str) -> BTreeMap<String, usize> {
    let blocks = parse_inp(text);
    assert_eq!(blocks[0].keyword, "HEADING");

    let nodes: Vec<&InpBlock> = blocks.iter().filter(|b| b.keyword == "NODE").collect();
    assert_eq!(nodes.len(), 1);
    let mut coordinates = Vec::new();
    for (i, line) in nodes[0].data.iter().enumerate() {
        assert_eq!(line.len(), 4);
        assert_eq!(line[0].parse::<usize>().unwrap(), i + 1);
        coordinates.extend(line[1..].iter().map(|c| c.parse::<f64>().unwrap()));
    }
    assert_eq!(
        bits(&coordinates),
        position_bits(mesh),
        "coordinates not bit-exact"
    );

    let elements: Vec<&InpBlock> = blocks.iter().filter(|b| b.keyword == "ELEMENT").collect();
    assert_eq!(elements.len(), 1);
    assert_eq!(elements[0].parameters["TYPE"], "C3D8");
    assert_eq!(elements[0].parameters["ELSET"], "TUBE");
    let mut hexes = Vec::new();
    for (h, line) in elements[0].data.iter().enumerate() {
        assert_eq!(line.len(), 9);
        assert_eq!(line[0].parse::<usize>().unwrap(), h + 1);
        let nodes: Vec<u32> = line[1..]
            .iter()
            .map(|n| n.parse::<u32>().unwrap() - 1)
            .collect();
        hexes.push(<[u32; 8]>::try_from(nodes).unwrap());
    }
    assert_eq!(hexes, mesh.hexes);

    let mut elsets: HashMap<String, Vec<usize>> = HashMap::new();
    for block in blocks.iter().filter(|b| b.keyword == "ELSET") {
        let members = block
            .data
            .iter()
            .flatten()
            .map(|e| e.parse().unwrap())
            .collect();
        assert!(
            elsets
                .insert(block.parameters["ELSET"].clone(), members)
                .is_none()
        );
    }
    // Each surface's faces, rebuilt from the Abaqus face table, as sorted vertex sets.
    let mut surfaces: BTreeMap<String, BTreeSet<[u32; 4]>> = BTreeMap::new();
    let mut counts = BTreeMap::new();
    for block in blocks.iter().filter(|b| b.keyword == "SURFACE") {
        assert_eq!(block.parameters["TYPE"], "ELEMENT");
        let name = block.parameters["NAME"].clone();
        let mut count = 0;
        for line in &block.data {
            assert_eq!(line.len(), 2);
            let label: usize = line[1].strip_prefix('S').unwrap().parse().unwrap();
            for &element in &elsets[&line[0]] {
                let hex = mesh.hexes[element - 1];
                let face = ABAQUS_FACES[label - 1].map(|local| hex[local - 1]);
                assert!(
                    surfaces
                        .entry(name.clone())
                        .or_default()
                        .insert(sorted(face))
                );
                count += 1;
            }
        }
        counts.insert(name, count);
    }
    let expected: BTreeMap<String, BTreeSet<[u32; 4]>> = quads_by_tag(mesh)
        .into_iter()
        .map(|(name, quads)| (name, quads.into_iter().map(sorted).collect()))
        .collect();
    assert_eq!(surfaces, expected);
    counts
}

#[test]
fn inp_reads_back() {
    let mesh = test_mesh();
    let counts = check_inp(&mesh, &text(&mesh, MeshFormat::Inp));
    let expected = BTreeMap::from([
        ("cap_0".into(), 2),
        ("cap_1".into(), 2),
        ("wall".into(), 12),
    ]);
    assert_eq!(counts, expected);
}

#[test]
fn abaqus_faces_follow_the_bitmask_face_order() {
    // Face S(f+1) has the vertex set of FACES[f]: what the writer's face labels rely on.
    for (abaqus, vtk) in ABAQUS_FACES.iter().zip(FACES) {
        let abaqus: BTreeSet<usize> = abaqus.iter().map(|n| n - 1).collect();
        assert_eq!(abaqus, vtk.into_iter().collect());
    }
}

// ---------------------------------------------------------------------------------------------
// All formats

#[test]
fn larger_block_in_every_format() {
    // 6×5×4 = 120 hexes: elsets need several 16-entry lines, hexes have 1 to 3 boundary faces
    // (and none inside).
    let mesh = block(6, 5, 4, DVec3::splat(0.1), DVec3::new(-3.0, 1e-9, 7.25));
    let sj = test_sj(&mesh);
    assert_eq!(sj.len(), 120);

    let vtu = Vtk::parse_xml(text(&mesh, MeshFormat::Vtu).as_bytes()).unwrap();
    check_vtk_content(&mesh, &vtk_content(vtu));
    let vtk = Vtk::parse_legacy_be(text(&mesh, MeshFormat::Vtk).as_bytes()).unwrap();
    check_vtk_content(&mesh, &vtk_content(vtk));
    let masks = expected_masks(&mesh);
    assert!(masks.contains(&0));
    assert_eq!(masks.iter().map(|m| m.count_ones()).max(), Some(3));

    check_msh_content(&mesh, &parse_msh41(&text(&mesh, MeshFormat::Msh41)));
    check_msh_content(&mesh, &parse_msh22(&text(&mesh, MeshFormat::Msh22)));
    let medit = parse_medit(&text(&mesh, MeshFormat::Medit));
    assert_eq!(
        (medit.vertices.len(), medit.quads.len(), medit.hexes.len()),
        (210, 148, 120)
    );
    let counts = check_inp(&mesh, &text(&mesh, MeshFormat::Inp));
    let expected = BTreeMap::from([
        ("cap_0".into(), 20),
        ("cap_1".into(), 20),
        ("wall".into(), 108),
    ]);
    assert_eq!(counts, expected);
}

#[test]
fn empty_mesh_in_every_format() {
    let mesh = HexMesh::default();
    for format in MeshFormat::ALL {
        let written = text(&mesh, format);
        match format {
            // vtkio 0.6 panics on an ASCII DataArray without text, so check the text itself.
            MeshFormat::Vtu => {
                assert!(written.contains("<Piece NumberOfPoints=\"0\" NumberOfCells=\"0\">"));
                assert_eq!(written.matches("<DataArray ").count(), 6);
                assert_eq!(written.matches("</DataArray>").count(), 6);
                assert!(written.ends_with("</VTKFile>\n"));
            }
            MeshFormat::Vtk => check_vtk_content(
                &mesh,
                &vtk_content(Vtk::parse_legacy_be(written.as_bytes()).unwrap()),
            ),
            MeshFormat::Msh41 => check_msh_content(&mesh, &parse_msh41(&written)),
            MeshFormat::Msh22 => check_msh_content(&mesh, &parse_msh22(&written)),
            MeshFormat::Medit => {
                let content = parse_medit(&written);
                assert!(content.ended && content.vertices.is_empty() && content.hexes.is_empty());
            }
            MeshFormat::Inp => assert!(check_inp(&mesh, &written).is_empty()),
        }
    }
}

#[test]
fn file_round_trip_in_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = test_mesh();
    let sj = test_sj(&mesh);
    for format in MeshFormat::ALL {
        let path = dir
            .path()
            .join(format!("tube_{}.{}", format.name(), format.extension()));
        write_mesh_file(&path, &mesh, &sj, format).unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            mesh_to_bytes(&mesh, &sj, format).unwrap()
        );
    }
    let names: BTreeSet<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    let expected: BTreeSet<String> = [
        "tube_vtu.vtu",
        "tube_vtk.vtk",
        "tube_msh41.msh",
        "tube_msh22.msh",
        "tube_mesh.mesh",
        "tube_inp.inp",
    ]
    .map(String::from)
    .into();
    assert_eq!(names, expected, "a temporary file was left behind");
}

// ---------------------------------------------------------------------------------------------
// A real mesh from the pipeline, through VTU and VTK and back

#[test]
fn pipeline_mesh_reads_back_with_vtkio_and_same_quality() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/star7.json");
    let (skeleton, _) = tubehex::skeleton::read_skeleton(&path, &Default::default()).unwrap();
    let out = tubehex::pipeline::mesh_skeleton(
        &skeleton,
        &tubehex::pipeline::MeshOptions::DEFAULT,
        &tubehex::pipeline::Silent,
    )
    .unwrap();
    for format in [MeshFormat::Vtu, MeshFormat::Vtk] {
        let bytes = tubehex::io::mesh_to_bytes(&out.mesh, &out.scaled_jacobian, format).unwrap();
        let vtk = match format {
            MeshFormat::Vtu => Vtk::parse_xml(bytes.as_slice()).unwrap(),
            _ => Vtk::parse_legacy_be(bytes.as_slice()).unwrap(),
        };
        let content = vtk_content(vtk);
        assert_eq!(bits(&content.points), position_bits(&out.mesh));
        assert_eq!(content.cells.len(), out.mesh.hexes.len());
        // Recompute the quality from what the file says: the mesh-wide pass gives the report's
        // values bit for bit, the one-hex form the same to rounding.
        let read_back = tubehex::HexMesh {
            positions: (content.points.chunks_exact(3))
                .map(|c| glam::DVec3::new(c[0], c[1], c[2]))
                .collect(),
            hexes: (content.cells.iter())
                .map(|c| std::array::from_fn(|k| c[k] as u32))
                .collect(),
            ..Default::default()
        };
        let recomputed = tubehex::quality::scaled_jacobians(&read_back);
        assert_eq!(bits(&recomputed), bits(&out.scaled_jacobian));
        let mut min = f64::INFINITY;
        for (h, &expected) in recomputed.iter().enumerate() {
            let sj = tubehex::quality::scaled_jacobian(&read_back.hex_points(h));
            assert!((sj - expected).abs() < 1e-13, "hex {h}: {sj} vs {expected}");
            min = min.min(expected);
        }
        assert_eq!(min, out.report.quality.min);
        match &content.cell_arrays["scaled_jacobian"] {
            IOBuffer::F64(values) => assert_eq!(bits(values), bits(&out.scaled_jacobian)),
            other => panic!("scaled_jacobian is not Float64: {other:?}"),
        }
    }
}
