//! The Wavefront OBJ format, text; only geometry is read:
//!
//! ```text
//! mtllib cactus.mtl
//! v 0 0 0
//! v 1 0 0
//! v 0 1 0
//! g body
//! f 1 2 3
//! ```
//!
//! - `v x y z [w | r g b]`: a vertex (values after z ignored);
//! - `f c_1 c_2 c_3 …`: a face, each corner `i`, `i/t`, `i//n` or `i/t/n` where `i` is 1-based,
//!   or negative to count back from the last vertex so far (`-1` is the last);
//! - every other line (`vt`, `vn`, `g`, `o`, `s`, `usemtl`, `mtllib`, `l`, `p`, …) is ignored;
//!   `#` starts a comment.

use super::{SurfaceError, Tokens, content_lines, shorten};
use crate::surface::validate::{Place, RawFace, RawSurface};

/// Parses OBJ text into a raw surface.
pub fn parse(text: &str) -> Result<RawSurface, SurfaceError> {
    let mut raw = RawSurface::default();
    for (line, body) in content_lines(text) {
        let mut t = Tokens::new(line, body);
        match t.iter.next() {
            Some("v") => {
                let p = super::coordinates(&mut t)?;
                raw.push_vertex(p, Place::Line(line));
            }
            Some("f") => {
                let start = raw.corners.len();
                let so_far = raw.positions.len() as i64;
                for tok in t.iter.by_ref() {
                    let index_text = tok.split('/').next().unwrap_or("");
                    let i: i64 = super::parse_int(line, index_text, "a vertex index")?;
                    // 1-based, or relative from the end; 0 has no meaning and stays invalid.
                    let index = match i {
                        0 => {
                            return Err(SurfaceError::UnexpectedLine {
                                line,
                                text: shorten(tok),
                                expected: "OBJ vertex indices start at 1 (or count back from -1)"
                                    .into(),
                            });
                        }
                        i if i > 0 => i - 1,
                        i => so_far.saturating_add(i),
                    };
                    raw.corners.push(index);
                }
                raw.faces.push(RawFace {
                    start,
                    len: raw.corners.len() - start,
                    place: Place::Line(line),
                });
            }
            _ => {}
        }
    }
    Ok(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_with_slashes_negative_and_ignored_lines() {
        let text = "mtllib a.mtl\no x\nv 0 0 0\nv 1 0 0 1.0\nvn 0 0 1\nvt 0 0\ng a\nv 0 1 0\n\
                    usemtl m\nf 1/1/1 2//1 3/2\nf -3 -2 -1\ns off\n";
        let raw = parse(text).unwrap();
        assert_eq!(raw.positions.len(), 3);
        assert_eq!(raw.corners, vec![0, 1, 2, 0, 1, 2]);
        assert_eq!(raw.faces[1].place, Place::Line(11));
    }

    #[test]
    fn bad_corners_name_the_line() {
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 q\n").unwrap_err();
        assert_eq!(e.line(), Some(4));
        let e = parse("v 0 0 0\nf 0 1 2\n").unwrap_err();
        assert_eq!(e.line(), Some(2));
        let e = parse("v 0 0\n").unwrap_err();
        assert!(
            matches!(e, SurfaceError::MissingValue { line: 1, .. }),
            "{e}"
        );
    }
}
