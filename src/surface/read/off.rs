//! The OFF format (Geomview's Object File Format), text:
//!
//! ```text
//! OFF
//! # a comment
//! 4 4 6
//! 0 0 0
//! 1 0 0
//! 0 1 0
//! 0 0 1
//! 3 0 2 1
//! 3 0 1 3
//! 3 0 3 2
//! 3 1 2 3
//! ```
//!
//! Grammar (line based; `#` starts a comment, blank lines are skipped):
//! - a header token ending in `OFF` (`OFF`, `COFF`, `NOFF`, `STOFF`…), optionally followed on
//!   the same line by the counts; the header may be missing altogether;
//! - the counts `nv nf [ne]` (`ne` is ignored);
//! - `nv` vertex lines `x y z [extra…]` (extra values, like colours or normals, are ignored);
//! - `nf` face lines `k i_1 … i_k [extra…]` (0-based indices; extra values, colours, ignored).
//!
//! Binary OFF (`OFF BINARY`) and 4-D `4OFF`/`nOFF` are not supported.

use super::{SurfaceError, Tokens, content_lines, shorten};
use crate::surface::validate::{Place, RawSurface};

/// Parses OFF text into a raw surface.
pub fn parse(text: &str) -> Result<RawSurface, SurfaceError> {
    let mut lines = content_lines(text);
    let last_line = text.split('\n').count();
    let missing = |what: &str| SurfaceError::MissingValue {
        line: last_line,
        what: what.to_string(),
    };
    let (mut line, mut body) = lines.next().ok_or_else(|| missing("the OFF header"))?;
    let first = body.split_whitespace().next().unwrap_or("");
    if first.ends_with("OFF") {
        if first.contains('4') || first.starts_with('n') {
            return Err(SurfaceError::Header {
                line: Some(line),
                message: format!("'{}': only 3-D OFF is supported", shorten(first)),
            });
        }
        let rest = body[first.len()..].trim();
        if rest.starts_with("BINARY") {
            return Err(SurfaceError::Header {
                line: Some(line),
                message: "binary OFF is not supported".into(),
            });
        }
        if rest.is_empty() {
            (line, body) = lines.next().ok_or_else(|| missing("the OFF counts"))?;
        } else {
            body = rest;
        }
    }
    let count_line = line;
    let mut t = Tokens::new(line, body);
    let nv: u64 = t.int("the vertex count")?;
    let nf: u64 = t.int("the face count")?;

    let mut raw = RawSurface::default();
    // Counts are not trusted for allocation: the lines run out first.
    for found in 0..nv {
        let (line, body) = lines.next().ok_or(SurfaceError::CountMismatch {
            line: Some(count_line),
            what: "vertex lines".into(),
            expected: nv,
            found,
        })?;
        let mut t = Tokens::new(line, body);
        let p = super::coordinates(&mut t)?;
        raw.push_vertex(p, Place::Line(line));
    }
    for found in 0..nf {
        let (line, body) = lines.next().ok_or(SurfaceError::CountMismatch {
            line: Some(count_line),
            what: "face lines".into(),
            expected: nf,
            found,
        })?;
        let mut t = Tokens::new(line, body);
        let k: u64 = t.int("the corner count")?;
        let start = raw.corners.len();
        for j in 0..k {
            let tok = t.iter.next().ok_or_else(|| SurfaceError::MissingValue {
                line,
                what: format!("vertex indices: {k} announced, {j} given"),
            })?;
            raw.corners
                .push(super::parse_int(line, tok, "a vertex index")?);
        }
        let len = raw.corners.len() - start;
        raw.faces.push(crate::surface::validate::RawFace {
            start,
            len,
            place: Place::Line(line),
        });
    }
    if let Some((line, body)) = lines.next() {
        return Err(SurfaceError::UnexpectedLine {
            line,
            text: shorten(body),
            expected: format!(
                "only the {nv} vertices and {nf} faces announced on line {count_line}"
            ),
        });
    }
    Ok(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_on_the_header_line_comments_and_colours() {
        let text =
            "OFF 3 1 0 # counts here\n# c\n0 0 0\n\n1 0 0 0.5 0.5 0.5\n0 1 0\n3 0 1 2 255 0 0\n";
        let raw = parse(text).unwrap();
        assert_eq!(raw.positions.len(), 3);
        assert_eq!(raw.positions[1], [1.0, 0.0, 0.0]);
        assert_eq!(raw.corners, vec![0, 1, 2]);
        assert_eq!(raw.faces[0].place, Place::Line(7));
        assert_eq!(raw.vertex_places[1], Place::Line(5));
    }

    #[test]
    fn missing_header_is_accepted() {
        let raw = parse("3 1\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").unwrap();
        assert_eq!(raw.faces.len(), 1);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n").unwrap_err();
        assert_eq!(e.line(), Some(4));
        assert!(e.to_string().contains("y coordinate"), "{e}");
        let e = parse("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n").unwrap_err();
        assert_eq!(e.line(), Some(6));
        let e = parse("OFF\n1000000000000 1 0\n0 0 0\n").unwrap_err();
        assert!(
            matches!(
                e,
                SurfaceError::CountMismatch {
                    line: Some(2),
                    found: 1,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n").unwrap_err();
        assert_eq!(e.line(), Some(7));
    }
}
