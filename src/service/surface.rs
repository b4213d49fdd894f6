//! Uploaded surfaces: read with the library's readers ([`crate::surface`]) at acceptance, so
//! that a malformed surface gets a 422 with the reader's located message, and again by the
//! runner (from the stored file, in the format found at acceptance).
//!
//! The triangle limit is checked on the raw parse (polygons counted as fans), before the
//! validation builds its edge maps: a surface over the limit costs one linear pass over bytes
//! the body limit already bounds.

use crate::surface::{
    SurfaceError, SurfaceFormat, SurfaceReadOptions, SurfaceWarning, TriangleSurface, parse_raw,
    validate,
};
use std::path::Path;

/// Why an uploaded surface was refused.
#[derive(Debug)]
pub enum SurfaceRefusal {
    /// It does not read or validate.
    Invalid(SurfaceError),
    /// It has more triangles than the limit.
    TooLarge {
        /// Triangles (polygons as fans).
        triangles: u64,
        /// The limit.
        limit: u64,
    },
}

impl std::fmt::Display for SurfaceRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SurfaceRefusal::Invalid(e) => e.fmt(f),
            SurfaceRefusal::TooLarge { triangles, limit } => write!(
                f,
                "the surface has {triangles} triangles, more than the limit of {limit}"
            ),
        }
    }
}

/// A surface that read and validated.
#[derive(Debug)]
pub struct CheckedSurface {
    /// The format it was read in.
    pub format: SurfaceFormat,
    /// The validated surface.
    pub surface: TriangleSurface,
    /// What the validation repaired.
    pub warnings: Vec<SurfaceWarning>,
}

/// The format of an upload: `format` if given, else the file name's extension, else the
/// content.
pub fn surface_format(
    bytes: &[u8],
    filename: Option<&str>,
    format: Option<SurfaceFormat>,
) -> Result<SurfaceFormat, SurfaceError> {
    format
        .or_else(|| SurfaceFormat::detect(Path::new(filename.unwrap_or("")), bytes))
        .ok_or(SurfaceError::UnknownFormat)
}

/// Reads and validates a surface (closed, manifold, oriented), refusing it when it has more
/// than `limit` triangles.
pub fn read_upload(
    bytes: &[u8],
    format: SurfaceFormat,
    limit: u64,
) -> Result<CheckedSurface, SurfaceRefusal> {
    let raw = parse_raw(bytes, format).map_err(SurfaceRefusal::Invalid)?;
    let triangles: u64 = raw
        .faces
        .iter()
        .map(|f| (f.len as u64).saturating_sub(2))
        .sum();
    if triangles > limit {
        return Err(SurfaceRefusal::TooLarge { triangles, limit });
    }
    let (surface, warnings) =
        validate(raw, &SurfaceReadOptions::DEFAULT).map_err(SurfaceRefusal::Invalid)?;
    Ok(CheckedSurface {
        format,
        surface,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TETRA_OFF: &[u8] = b"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n\
        3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

    #[test]
    fn reads_detects_and_limits() {
        let f = surface_format(TETRA_OFF, None, None).unwrap();
        assert_eq!(f, SurfaceFormat::Off);
        assert_eq!(
            surface_format(TETRA_OFF, Some("t.obj"), None).unwrap(),
            SurfaceFormat::Obj
        );
        assert!(surface_format(b"hello", None, None).is_err());
        let ok = read_upload(TETRA_OFF, f, 4).unwrap();
        assert_eq!(ok.surface.triangles.len(), 4);
        assert!(matches!(
            read_upload(TETRA_OFF, f, 3),
            Err(SurfaceRefusal::TooLarge {
                triangles: 4,
                limit: 3
            })
        ));
        let bad = b"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 9\n3 0 3 2\n3 1 2 3\n";
        match read_upload(bad, f, 100) {
            Err(SurfaceRefusal::Invalid(e)) => {
                let text = e.to_string();
                assert!(text.contains("line 8") && text.contains("9"), "{text}");
            }
            other => panic!("{other:?}"),
        }
        // An open surface is refused: the mesher needs a solid.
        let open = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        assert!(matches!(
            read_upload(open, SurfaceFormat::Obj, 100),
            Err(SurfaceRefusal::Invalid(_))
        ));
    }
}
