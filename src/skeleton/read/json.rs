//! The JSON skeleton format:
//!
//! ```json
//! {"vertices": [[0, 0, 0], [1, 0, 0], [2, 0.5, 0]],
//!  "radii": [1, 1, 0.8],
//!  "edges": [[0, 1], [1, 2]]}
//! ```
//!
//! - `vertices` (required): an array of `[x, y, z]` numbers.
//! - `edges` (required): an array of `[i, j]` integers, 0-based indices into `vertices`.
//! - `radii` (optional): one number per vertex. Without it, `radius` (optional, one number for
//!   every vertex) is used, else [`ReadOptions::default_radius`], else the read fails with
//!   [`SkeletonError::MissingRadius`].
//! - Other fields are ignored.
//!
//! Places in messages are array indices: `vertices[3]: coordinate 1 is infinite`,
//! `edges[2]: vertex index 7 out of range …`. Syntax and shape errors carry serde_json's line and
//! column and, when it can be found, the JSON path of the value being read (`vertices[3][1]`).
//! JSON has no NaN; a number too large for a double is reported as `number out of range` at its
//! path.

use super::{ReadOptions, SkeletonError, shorten};
use crate::skeleton::validate::{RawSkeleton, Warning};

#[derive(serde::Deserialize)]
struct JsonSkeleton {
    vertices: Vec<[f64; 3]>,
    #[serde(default)]
    radii: Option<Vec<f64>>,
    #[serde(default)]
    radius: Option<f64>,
    edges: Vec<[i64; 2]>,
}

/// Parses JSON bytes into a raw skeleton.
pub fn parse(
    bytes: &[u8],
    opts: &ReadOptions,
) -> Result<(RawSkeleton, Vec<Warning>), SkeletonError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let doc: JsonSkeleton = serde_json::from_slice(bytes).map_err(|e| json_error(bytes, &e))?;
    let n = doc.vertices.len();
    let radii: Vec<f64> = match (doc.radii, doc.radius, opts.default_radius) {
        (Some(radii), _, _) => {
            if radii.len() != n {
                return Err(SkeletonError::CountMismatch {
                    line: None,
                    what: "radii (one per vertex)".into(),
                    expected: n,
                    found: radii.len(),
                });
            }
            radii
        }
        (None, Some(r), _) => {
            if !(r.is_finite() && r > 0.0) {
                return Err(SkeletonError::BadDefaultRadius {
                    what: "\"radius\"".into(),
                    value: r,
                });
            }
            vec![r; n]
        }
        (None, None, Some(r)) => vec![r; n],
        (None, None, None) => return Err(SkeletonError::MissingRadius { line: None }),
    };
    Ok((
        RawSkeleton::indexed(doc.vertices.into_iter().zip(radii), doc.edges),
        Vec::new(),
    ))
}

fn json_error(bytes: &[u8], e: &serde_json::Error) -> SkeletonError {
    let (line, column) = (e.line(), e.column());
    let mut message = e.to_string();
    let suffix = format!(" at line {line} column {column}");
    if let Some(stripped) = message.strip_suffix(&suffix) {
        message = stripped.to_string();
    }
    SkeletonError::Json {
        path: json_path_at(bytes, byte_offset(bytes, line, column)),
        line,
        column,
        message,
    }
}

/// The byte offset just after serde_json's (line, column) position.
fn byte_offset(bytes: &[u8], line: usize, column: usize) -> usize {
    let mut start = 0usize;
    let mut seen = 1usize;
    if line > 1 {
        for (i, &b) in bytes.iter().enumerate() {
            if b == b'\n' {
                seen += 1;
                if seen == line {
                    start = i + 1;
                    break;
                }
            }
        }
    }
    start.saturating_add(column).min(bytes.len())
}

enum Frame {
    Object { key: Option<String>, in_value: bool },
    Array { index: usize },
}

/// The JSON path (`vertices[3][1]`) of the innermost value open at `offset`, found by scanning
/// the bytes before it. `None` at top level. Depth is capped for the message.
fn json_path_at(bytes: &[u8], offset: usize) -> Option<String> {
    let bytes = bytes.get(..offset).unwrap_or(bytes);
    let mut stack: Vec<Frame> = Vec::new();
    let mut i = 0;
    while let Some(&b) = bytes.get(i) {
        match b {
            b'"' => {
                let start = i + 1;
                i += 1;
                while let Some(&c) = bytes.get(i) {
                    match c {
                        b'\\' => i += 2,
                        b'"' => break,
                        _ => i += 1,
                    }
                }
                if let Some(Frame::Object { key, in_value }) = stack.last_mut()
                    && !*in_value
                {
                    let end = i.min(bytes.len());
                    let raw = bytes.get(start..end).unwrap_or_default();
                    *key = Some(shorten(&String::from_utf8_lossy(raw)));
                }
            }
            b'{' => stack.push(Frame::Object {
                key: None,
                in_value: false,
            }),
            b'[' => stack.push(Frame::Array { index: 0 }),
            b'}' | b']' => {
                stack.pop();
            }
            b':' => {
                if let Some(Frame::Object { in_value, .. }) = stack.last_mut() {
                    *in_value = true;
                }
            }
            b',' => match stack.last_mut() {
                Some(Frame::Array { index }) => *index = index.saturating_add(1),
                Some(Frame::Object { key, in_value }) => {
                    *key = None;
                    *in_value = false;
                }
                None => {}
            },
            _ => {}
        }
        i += 1;
    }
    if !matches!(stack.first(), Some(Frame::Object { .. })) {
        return None; // the document is not an object: no meaningful path
    }
    let mut path = String::new();
    for frame in stack.iter().take(6) {
        match frame {
            Frame::Object {
                key: Some(k),
                in_value: true,
            } => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
            }
            Frame::Object { .. } => break,
            Frame::Array { index } => path.push_str(&format!("[{index}]")),
        }
    }
    if path.is_empty() { None } else { Some(path) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path_of(s: &str) -> Option<String> {
        json_path_at(s.as_bytes(), s.len())
    }

    #[test]
    fn paths() {
        assert_eq!(
            path_of(r#"{"vertices": [[0,0,0], [1,"#).as_deref(),
            Some("vertices[1][1]")
        );
        assert_eq!(
            path_of(r#"{"a": "x,[", "edges": [[0,1]"#).as_deref(),
            Some("edges[0]")
        );
        assert_eq!(path_of(r#"{"a\"b": 1, "#), None);
        assert_eq!(path_of(r#"{"v": {"w": [1, 2"#).as_deref(), Some("v.w[1]"));
        assert_eq!(path_of(""), None);
        assert_eq!(path_of("[1, [2"), None);
    }

    #[test]
    fn out_of_range_number_names_its_place() {
        let s = "{\"vertices\": [[0,0,0],\n [1,2,1e999]], \"edges\": []}";
        let e = parse(s.as_bytes(), &ReadOptions::default()).unwrap_err();
        let SkeletonError::Json {
            path,
            line,
            message,
            ..
        } = &e
        else {
            panic!("{e:?}")
        };
        assert_eq!(path.as_deref(), Some("vertices[1][2]"));
        assert_eq!(*line, 2);
        assert_eq!(message, "number out of range");
        assert!(
            e.to_string().starts_with("vertices[1][2]: line 2, column"),
            "{e}"
        );
    }
}
