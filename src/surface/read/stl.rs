//! The STL format, ASCII or binary. STL repeats each vertex in every triangle; vertices at
//! exactly the same position are welded into one (so the surface gets its connectivity).
//!
//! ASCII:
//!
//! ```text
//! solid name
//!   facet normal 0 0 -1
//!     outer loop
//!       vertex 0 0 0
//!       vertex 0 1 0
//!       vertex 1 0 0
//!     endloop
//!   endfacet
//! endsolid name
//! ```
//!
//! Normals are ignored (the orientation comes from the vertex order); a loop may have more than
//! three vertices (it is then a polygon); several solids may follow each other.
//!
//! Binary: an 80-byte header, a little-endian `u32` triangle count, then 50 bytes per triangle
//! (normal, three vertices as 3 × `f32`, a 2-byte attribute). A file whose size is exactly
//! 84 + 50 × count is binary even if it starts with `solid` (some writers do that).

use super::{SurfaceError, Tokens, content_lines, shorten};
use crate::surface::validate::{Place, RawFace, RawSurface};
use std::collections::HashMap;

/// Whether the size of `bytes` is exactly that of a binary STL with the count at byte 80.
pub fn is_binary_size(bytes: &[u8]) -> bool {
    match bytes.get(80..84) {
        Some(&[a, b, c, d]) => {
            let n = u32::from_le_bytes([a, b, c, d]) as u64;
            bytes.len() as u64 == 84 + 50 * n
        }
        _ => false,
    }
}

/// Parses STL bytes (ASCII or binary) into a raw surface.
pub fn parse(bytes: &[u8]) -> Result<RawSurface, SurfaceError> {
    let head = bytes.trim_ascii_start();
    if !is_binary_size(bytes) && head.starts_with(b"solid") {
        parse_ascii(&super::decode(bytes))
    } else {
        parse_binary(bytes)
    }
}

/// Welds vertices by exact position (−0 and +0 are the same).
#[derive(Default)]
struct Welder(HashMap<[u64; 3], u32>);

impl Welder {
    fn index(&mut self, raw: &mut RawSurface, p: [f64; 3], place: Place) -> i64 {
        let key = p.map(|c| (c + 0.0).to_bits());
        let next = raw.positions.len() as u32;
        let i = *self.0.entry(key).or_insert_with(|| {
            raw.push_vertex(p, place);
            next
        });
        i as i64
    }
}

/// Parses binary STL.
pub fn parse_binary(bytes: &[u8]) -> Result<RawSurface, SurfaceError> {
    let Some(&[a, b, c, d]) = bytes.get(80..84) else {
        return Err(SurfaceError::Truncated {
            what: "the binary STL header and triangle count".into(),
            offset: 0,
            needed: 84,
            available: bytes.len(),
        });
    };
    let n = u32::from_le_bytes([a, b, c, d]) as usize;
    let body = &bytes[84..];
    if (n as u128) * 50 > body.len() as u128 {
        return Err(SurfaceError::Truncated {
            what: format!("{n} triangles"),
            offset: 84,
            needed: n as u128 * 50,
            available: body.len(),
        });
    }
    let mut raw = RawSurface::default();
    raw.faces.reserve(n);
    raw.corners.reserve(3 * n);
    let mut welder = Welder::default();
    for (t, record) in body.chunks_exact(50).take(n).enumerate() {
        let start = raw.corners.len();
        for k in 0..3 {
            let mut p = [0.0; 3];
            for (axis, c) in p.iter_mut().enumerate() {
                let o = 12 + 12 * k + 4 * axis;
                let mut word = [0u8; 4];
                word.copy_from_slice(&record[o..o + 4]);
                *c = f32::from_le_bytes(word) as f64;
            }
            let i = welder.index(&mut raw, p, Place::Index(t));
            raw.corners.push(i);
        }
        raw.faces.push(RawFace {
            start,
            len: 3,
            place: Place::Index(t),
        });
    }
    Ok(raw)
}

/// Parses ASCII STL.
pub fn parse_ascii(text: &str) -> Result<RawSurface, SurfaceError> {
    let mut raw = RawSurface::default();
    let mut welder = Welder::default();
    // The line of the current `outer loop` and where its corners start, while inside one.
    let mut open: Option<(usize, usize)> = None;
    let unexpected = |line: usize, body: &str, expected: &str| SurfaceError::UnexpectedLine {
        line,
        text: shorten(body),
        expected: expected.into(),
    };
    for (line, body) in content_lines(text) {
        let mut t = Tokens::new(line, body);
        let keyword = t.iter.next().unwrap_or("");
        match (keyword, open) {
            ("vertex", Some(_)) => {
                let p = super::coordinates(&mut t)?;
                let i = welder.index(&mut raw, p, Place::Line(line));
                raw.corners.push(i);
            }
            ("vertex", None) => {
                return Err(unexpected(
                    line,
                    body,
                    "a vertex inside 'outer loop' … 'endloop'",
                ));
            }
            ("outer", None) => open = Some((line, raw.corners.len())),
            ("endloop", Some((loop_line, start))) => {
                raw.faces.push(RawFace {
                    start,
                    len: raw.corners.len() - start,
                    place: Place::Line(loop_line),
                });
                open = None;
            }
            ("solid" | "endsolid" | "facet" | "endfacet", None) => {}
            (_, Some(_)) => return Err(unexpected(line, body, "'vertex' or 'endloop'")),
            _ => {
                return Err(unexpected(
                    line,
                    body,
                    "solid, facet, outer loop, endloop, endfacet or endsolid",
                ));
            }
        }
    }
    if let Some((line, _)) = open {
        return Err(SurfaceError::MissingValue {
            line,
            what: "the 'endloop' closing this loop".into(),
        });
    }
    Ok(raw)
}

/// Writes a binary STL of triangles (for tests and tools).
pub fn write_binary(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend((triangles.len() as u32).to_le_bytes());
    for t in triangles {
        out.extend([0u8; 12]);
        for &v in t {
            for c in positions[v as usize] {
                out.extend((c as f32).to_le_bytes());
            }
        }
        out.extend([0u8; 2]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_welds_shared_vertices() {
        let text = "solid t\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  \
                    vertex 0 1 0\n endloop\nendfacet\nfacet normal 0 0 1\n outer loop\n  \
                    vertex -0 0 0\n  vertex 0 1 0\n  vertex 0 0 1\n endloop\nendfacet\nendsolid t\n";
        let raw = parse(text.as_bytes()).unwrap();
        assert_eq!(raw.positions.len(), 4);
        assert_eq!(raw.corners, vec![0, 1, 2, 0, 2, 3]);
        assert_eq!(raw.faces[1].place, Place::Line(10));
    }

    #[test]
    fn binary_round_trip_and_truncation() {
        let pos = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let mut bytes = write_binary(&pos, &[[0, 2, 1], [0, 1, 3]]);
        // A binary file starting with "solid" is still binary by its size.
        bytes[..5].copy_from_slice(b"solid");
        let raw = parse(&bytes).unwrap();
        assert_eq!(raw.positions.len(), 4);
        assert_eq!(raw.corners, vec![0, 1, 2, 0, 2, 3]);
        let e = parse_binary(&bytes[..bytes.len() - 1]).unwrap_err();
        assert!(
            matches!(e, SurfaceError::Truncated { offset: 84, .. }),
            "{e}"
        );
        let mut huge = vec![0u8; 80];
        huge.extend(u32::MAX.to_le_bytes());
        assert!(matches!(parse(&huge), Err(SurfaceError::Truncated { .. })));
    }

    #[test]
    fn stray_vertex_names_its_line() {
        let e = parse(b"solid x\nvertex 0 0 0\n").unwrap_err();
        assert_eq!(e.line(), Some(2));
        let e = parse(b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n").unwrap_err();
        assert_eq!(e.line(), Some(3));
    }
}
