//! Mesh writers: VTU (default), legacy VTK 4.2, Gmsh MSH 4.1 / 2.2, MEDIT `.mesh`, Abaqus `.inp`.
//!
//! Input: a [`HexMesh`] and its per-hex scaled Jacobian. Output: bytes in the chosen format,
//! all ASCII. Hexes keep the VTK_HEXAHEDRON node order, which VTK type 12, Gmsh type 5, MEDIT
//! `Hexahedra` and Abaqus C3D8 share; only the index base differs (0 for VTK, 1 otherwise).
//! Coordinates and scaled Jacobians are written shortest round-trip, so they parse back
//! bit-exact. Every writer is linear in the mesh size.
//!
//! | Format | Boundary tags | Scaled Jacobian |
//! |---|---|---|
//! | VTU, VTK | per-hex `boundary_faces` bitmask (hexes only, no quads) | CellData |
//! | MSH 4.1, 2.2 | quads in physical groups `wall`, `cap_<i>` | `$ElementData` (quads: their hex's) |
//! | MEDIT | `Quadrilaterals` with ref = tag id | not stored |
//! | Abaqus INP | `*ELSET` + `*SURFACE` per tag, faces S1..S6 | not stored |

mod boundary;
mod inp;
mod medit;
mod msh;
mod text;
mod vtk;
mod vtu;

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::hexmesh::HexMesh;

/// A mesh file format that [`write_mesh`] can produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    /// VTK XML unstructured grid (`.vtu`), ASCII. The default.
    Vtu,
    /// Legacy VTK, version 4.2, ASCII (`.vtk`).
    Vtk,
    /// Gmsh MSH 4.1, ASCII (`.msh`).
    Msh41,
    /// Gmsh MSH 2.2, ASCII (`.msh`), for `gmshToFoam` and older tools.
    Msh22,
    /// MEDIT / INRIA `.mesh`, ASCII.
    Medit,
    /// Abaqus / CalculiX input deck (`.inp`).
    Inp,
}

impl MeshFormat {
    /// Every format, in the order of the enum.
    pub const ALL: [MeshFormat; 6] = [
        MeshFormat::Vtu,
        MeshFormat::Vtk,
        MeshFormat::Msh41,
        MeshFormat::Msh22,
        MeshFormat::Medit,
        MeshFormat::Inp,
    ];

    /// The format for a file name's extension (case-insensitive); `.msh` means MSH 4.1.
    pub fn from_extension(path: &Path) -> Option<MeshFormat> {
        let extension = path.extension()?.to_str()?.to_ascii_lowercase();
        match extension.as_str() {
            "vtu" => Some(MeshFormat::Vtu),
            "vtk" => Some(MeshFormat::Vtk),
            "msh" => Some(MeshFormat::Msh41),
            "mesh" => Some(MeshFormat::Medit),
            "inp" => Some(MeshFormat::Inp),
            _ => None,
        }
    }

    /// The format for a user-facing name (case-insensitive): `vtu`, `vtk`, `msh` (= `msh41`),
    /// `msh41`, `msh22`, `mesh` (or `medit`), `inp`.
    pub fn from_name(name: &str) -> Option<MeshFormat> {
        match name.to_ascii_lowercase().as_str() {
            "vtu" => Some(MeshFormat::Vtu),
            "vtk" => Some(MeshFormat::Vtk),
            "msh" | "msh41" => Some(MeshFormat::Msh41),
            "msh22" => Some(MeshFormat::Msh22),
            "mesh" | "medit" => Some(MeshFormat::Medit),
            "inp" => Some(MeshFormat::Inp),
            _ => None,
        }
    }

    /// The canonical name, accepted by [`MeshFormat::from_name`].
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Vtu => "vtu",
            MeshFormat::Vtk => "vtk",
            MeshFormat::Msh41 => "msh41",
            MeshFormat::Msh22 => "msh22",
            MeshFormat::Medit => "mesh",
            MeshFormat::Inp => "inp",
        }
    }

    /// The file extension, without the dot. Both MSH versions use `msh`.
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Vtu => "vtu",
            MeshFormat::Vtk => "vtk",
            MeshFormat::Msh41 | MeshFormat::Msh22 => "msh",
            MeshFormat::Medit => "mesh",
            MeshFormat::Inp => "inp",
        }
    }

    /// A media type for serving the file. None of these formats has a registered type:
    /// VTU is XML, the others are plain text.
    pub fn mime_type(self) -> &'static str {
        match self {
            MeshFormat::Vtu => "application/xml",
            MeshFormat::Vtk
            | MeshFormat::Msh41
            | MeshFormat::Msh22
            | MeshFormat::Medit
            | MeshFormat::Inp => "text/plain; charset=utf-8",
        }
    }
}

impl std::fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a mesh could not be written.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// Writing to the caller's stream failed.
    #[error("writing the mesh failed: {0}")]
    Write(#[from] std::io::Error),
    /// A file operation failed.
    #[error("{path}: {source}")]
    File {
        /// The file (or temporary file) concerned.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// `scaled_jacobian` does not have one value per hex.
    #[error("{values} scaled Jacobian values for {hexes} hexes")]
    QualityLengthMismatch {
        /// Length of the `scaled_jacobian` slice.
        values: usize,
        /// Number of hexes in the mesh.
        hexes: usize,
    },
    /// `boundary_tags` is not parallel to `boundary_quads`.
    #[error("{tags} boundary tags for {quads} boundary quads")]
    TagCountMismatch {
        /// Length of `boundary_tags`.
        tags: usize,
        /// Length of `boundary_quads`.
        quads: usize,
    },
    /// An element references a vertex that does not exist.
    #[error(
        "{element} {index} references vertex {vertex}, but the mesh has {vertex_count} vertices"
    )]
    VertexOutOfRange {
        /// `"hex"` or `"boundary quad"`.
        element: &'static str,
        /// Index of the element.
        index: usize,
        /// The offending vertex index.
        vertex: u32,
        /// Number of vertices in the mesh.
        vertex_count: usize,
    },
    /// A boundary quad is not a face of any hex, so it has no Abaqus element face (INP only).
    #[error("boundary quad {quad} is not a face of any hex")]
    UnmatchedBoundaryQuad {
        /// Index into `HexMesh::boundary_quads`.
        quad: usize,
    },
}

/// Writes `mesh` in `format` to `w`, buffered. `scaled_jacobian` has one value per hex.
///
/// The input is checked first ([`IoError::QualityLengthMismatch`],
/// [`IoError::TagCountMismatch`], [`IoError::VertexOutOfRange`]), so on those errors nothing
/// has been written.
pub fn write_mesh<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
    format: MeshFormat,
) -> Result<(), IoError> {
    let mut buffered = BufWriter::with_capacity(1 << 16, w);
    write_unbuffered(&mut buffered, mesh, scaled_jacobian, format)?;
    buffered.flush()?;
    Ok(())
}

/// The bytes of `mesh` written in `format`; see [`write_mesh`].
pub fn mesh_to_bytes(
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
    format: MeshFormat,
) -> Result<Vec<u8>, IoError> {
    let mut bytes = Vec::new();
    // A Vec is its own buffer: no BufWriter needed.
    write_unbuffered(&mut bytes, mesh, scaled_jacobian, format)?;
    Ok(bytes)
}

/// Writes `mesh` in `format` to `path` atomically: into a temporary file in the same directory,
/// synced, then renamed over `path`. On error the temporary file is removed and `path` is
/// untouched.
pub fn write_mesh_file(
    path: &Path,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
    format: MeshFormat,
) -> Result<(), IoError> {
    // Check before creating anything, so bad input leaves no trace on disk.
    boundary::validate(mesh, scaled_jacobian)?;
    let (temp_path, file) = create_temp_beside(path)?;
    let result = write_and_sync(file, &temp_path, mesh, scaled_jacobian, format).and_then(|()| {
        fs::rename(&temp_path, path).map_err(|source| IoError::File {
            path: path.to_path_buf(),
            source,
        })
    });
    if result.is_err() {
        // Best effort: the original error is the one worth reporting.
        let _ = fs::remove_file(&temp_path);
    }
    result
}

fn write_and_sync(
    file: File,
    temp_path: &Path,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
    format: MeshFormat,
) -> Result<(), IoError> {
    let file_error = |source| IoError::File {
        path: temp_path.to_path_buf(),
        source,
    };
    let mut buffered = BufWriter::with_capacity(1 << 16, file);
    write_unbuffered(&mut buffered, mesh, scaled_jacobian, format).map_err(|e| match e {
        IoError::Write(source) => file_error(source),
        other => other,
    })?;
    let file = buffered
        .into_inner()
        .map_err(|e| file_error(e.into_error()))?;
    file.sync_all().map_err(file_error)
}

/// Creates a new, uniquely named hidden file next to `path`.
fn create_temp_beside(path: &Path) -> Result<(PathBuf, File), IoError> {
    let mut attempt = 0u32;
    loop {
        let temp_path = temp_path_beside(path, attempt).ok_or_else(|| IoError::File {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path"),
        })?;
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp_path)
        {
            Ok(file) => return Ok((temp_path, file)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 1000 => {
                attempt += 1;
            }
            Err(source) => {
                return Err(IoError::File {
                    path: temp_path,
                    source,
                });
            }
        }
    }
}

/// `dir/.name.<pid>.<attempt>.tmp` for `dir/name`; in the same directory so that the rename
/// stays on one file system. `None` when `path` has no file name.
fn temp_path_beside(path: &Path, attempt: u32) -> Option<PathBuf> {
    let file_name = path.file_name()?;
    let mut temp_name = std::ffi::OsString::from(".");
    temp_name.push(file_name);
    temp_name.push(format!(".{}.{attempt}.tmp", std::process::id()));
    Some(match path.parent() {
        Some(parent) => parent.join(temp_name),
        None => PathBuf::from(temp_name),
    })
}

fn write_unbuffered<W: Write>(
    w: &mut W,
    mesh: &HexMesh,
    scaled_jacobian: &[f64],
    format: MeshFormat,
) -> Result<(), IoError> {
    boundary::validate(mesh, scaled_jacobian)?;
    match format {
        MeshFormat::Vtu => vtu::write(w, mesh, scaled_jacobian)?,
        MeshFormat::Vtk => vtk::write(w, mesh, scaled_jacobian)?,
        MeshFormat::Msh41 => msh::write_v41(w, mesh, scaled_jacobian)?,
        MeshFormat::Msh22 => msh::write_v22(w, mesh, scaled_jacobian)?,
        MeshFormat::Medit => medit::write(w, mesh)?,
        MeshFormat::Inp => inp::write(w, mesh)?,
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hexmesh::{BoundaryTag, HEX_FACES};
    use glam::DVec3;

    fn unit_cube() -> HexMesh {
        let positions = [
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ]
        .map(DVec3::from_array)
        .to_vec();
        let hex = [0, 1, 2, 3, 4, 5, 6, 7];
        let boundary_quads: Vec<[u32; 4]> = HEX_FACES
            .iter()
            .map(|face| face.map(|local| hex[local]))
            .collect();
        let mut boundary_tags = vec![BoundaryTag::Wall; 6];
        boundary_tags[0] = BoundaryTag::Cap(0);
        HexMesh {
            positions,
            hexes: vec![hex],
            boundary_quads,
            boundary_tags,
            caps: vec![0],
        }
    }

    fn dir_entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn format_from_extension() {
        let cases = [
            ("a/b/out.vtu", Some(MeshFormat::Vtu)),
            ("out.VTK", Some(MeshFormat::Vtk)),
            ("out.msh", Some(MeshFormat::Msh41)),
            ("x.y.mesh", Some(MeshFormat::Medit)),
            ("out.inp", Some(MeshFormat::Inp)),
            ("out.stl", None),
            ("vtu", None),
            ("out.", None),
            ("", None),
        ];
        for (path, expected) in cases {
            assert_eq!(
                MeshFormat::from_extension(Path::new(path)),
                expected,
                "{path}"
            );
        }
    }

    #[test]
    fn format_from_name() {
        let cases = [
            ("vtu", Some(MeshFormat::Vtu)),
            ("vtk", Some(MeshFormat::Vtk)),
            ("msh", Some(MeshFormat::Msh41)),
            ("MSH41", Some(MeshFormat::Msh41)),
            ("msh22", Some(MeshFormat::Msh22)),
            ("mesh", Some(MeshFormat::Medit)),
            ("medit", Some(MeshFormat::Medit)),
            ("inp", Some(MeshFormat::Inp)),
            ("msh2", None),
            (".vtu", None),
            ("", None),
        ];
        for (name, expected) in cases {
            assert_eq!(MeshFormat::from_name(name), expected, "{name:?}");
        }
    }

    #[test]
    fn names_and_extensions_are_consistent() {
        for format in MeshFormat::ALL {
            assert_eq!(MeshFormat::from_name(format.name()), Some(format));
            assert_eq!(format.to_string(), format.name());
            let path = format!("mesh.{}", format.extension());
            let by_extension = MeshFormat::from_extension(Path::new(&path));
            // `.msh` is ambiguous and means 4.1.
            let expected = if format == MeshFormat::Msh22 {
                MeshFormat::Msh41
            } else {
                format
            };
            assert_eq!(by_extension, Some(expected));
            assert!(!format.mime_type().is_empty());
        }
        let serialized = serde_json::to_string(&MeshFormat::Msh22).unwrap();
        assert_eq!(serialized, "\"msh22\"");
    }

    #[test]
    fn length_mismatch_is_an_error_in_every_format() {
        let mesh = unit_cube();
        for format in MeshFormat::ALL {
            for values in [&[][..], &[1.0, 1.0][..]] {
                let mut out = Vec::new();
                let result = write_mesh(&mut out, &mesh, values, format);
                assert!(
                    matches!(
                        result,
                        Err(IoError::QualityLengthMismatch { values: n, hexes: 1 }) if n == values.len()
                    ),
                    "{format}: {result:?}"
                );
                assert!(out.is_empty(), "{format}: wrote {} bytes", out.len());
            }
        }
    }

    #[test]
    fn write_mesh_equals_mesh_to_bytes() {
        let mesh = unit_cube();
        for format in MeshFormat::ALL {
            let mut out = Vec::new();
            write_mesh(&mut out, &mesh, &[1.0], format).unwrap();
            assert_eq!(
                out,
                mesh_to_bytes(&mesh, &[1.0], format).unwrap(),
                "{format}"
            );
            assert!(!out.is_empty());
        }
    }

    #[test]
    fn inp_rejects_a_quad_on_no_hex() {
        let mut mesh = unit_cube();
        mesh.boundary_quads.push([0, 1, 6, 7]);
        mesh.boundary_tags.push(BoundaryTag::Wall);
        let result = mesh_to_bytes(&mesh, &[1.0], MeshFormat::Inp);
        assert!(
            matches!(result, Err(IoError::UnmatchedBoundaryQuad { quad: 6 })),
            "{result:?}"
        );
    }

    #[test]
    fn file_is_written_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tube.vtu");
        let mesh = unit_cube();
        fs::write(&path, b"old content").unwrap();
        write_mesh_file(&path, &mesh, &[0.5], MeshFormat::Vtu).unwrap();
        assert_eq!(
            fs::read(&path).unwrap(),
            mesh_to_bytes(&mesh, &[0.5], MeshFormat::Vtu).unwrap()
        );
        assert_eq!(dir_entries(dir.path()), vec!["tube.vtu".to_string()]);
    }

    #[test]
    fn failed_file_write_leaves_old_file_and_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tube.inp");
        fs::write(&path, b"old content").unwrap();
        let mut mesh = unit_cube();
        let result = write_mesh_file(&path, &mesh, &[], MeshFormat::Inp);
        assert!(matches!(result, Err(IoError::QualityLengthMismatch { .. })));
        // An error found while writing (not by the up-front checks) also cleans up.
        mesh.boundary_quads.push([0, 1, 6, 7]);
        mesh.boundary_tags.push(BoundaryTag::Wall);
        let result = write_mesh_file(&path, &mesh, &[1.0], MeshFormat::Inp);
        assert!(matches!(result, Err(IoError::UnmatchedBoundaryQuad { .. })));
        assert_eq!(fs::read(&path).unwrap(), b"old content");
        assert_eq!(dir_entries(dir.path()), vec!["tube.inp".to_string()]);
    }

    #[test]
    fn missing_directory_reports_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no_such_dir").join("tube.msh");
        let result = write_mesh_file(&path, &unit_cube(), &[1.0], MeshFormat::Msh41);
        match result {
            Err(IoError::File {
                path: reported,
                source,
            }) => {
                assert_eq!(reported.parent(), path.parent());
                assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
                assert!(
                    format!(
                        "{}",
                        IoError::File {
                            path: reported,
                            source
                        }
                    )
                    .contains("no_such_dir")
                );
            }
            other => panic!("expected a file error, got {other:?}"),
        }
    }

    #[test]
    fn temp_file_sits_beside_the_target() {
        let pid = std::process::id();
        let nested = temp_path_beside(Path::new("out/dir/tube.vtk"), 3).unwrap();
        assert_eq!(
            nested,
            PathBuf::from(format!("out/dir/.tube.vtk.{pid}.3.tmp"))
        );
        // A bare name stays relative to the current directory, not the root.
        let bare = temp_path_beside(Path::new("tube.vtk"), 0).unwrap();
        assert_eq!(bare, PathBuf::from(format!(".tube.vtk.{pid}.0.tmp")));
        assert_eq!(temp_path_beside(Path::new("/"), 0), None);
        assert_eq!(temp_path_beside(Path::new("out/.."), 0), None);
    }

    #[test]
    fn existing_temp_name_is_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tube.mesh");
        fs::write(temp_path_beside(&path, 0).unwrap(), b"someone else's").unwrap();
        write_mesh_file(&path, &unit_cube(), &[1.0], MeshFormat::Medit).unwrap();
        assert_eq!(
            fs::read(temp_path_beside(&path, 0).unwrap()).unwrap(),
            b"someone else's"
        );
        assert_eq!(
            fs::read(&path).unwrap(),
            mesh_to_bytes(&unit_cube(), &[1.0], MeshFormat::Medit).unwrap()
        );
        assert_eq!(dir_entries(dir.path()).len(), 2);
    }
}
