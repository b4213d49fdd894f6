//! The PLY format (Stanford Polygon File Format): ASCII, binary little endian or binary big
//! endian.
//!
//! ```text
//! ply
//! format ascii 1.0
//! comment made by hand
//! element vertex 3
//! property float x
//! property float y
//! property float z
//! element face 1
//! property list uchar int vertex_indices
//! end_header
//! 0 0 0
//! 1 0 0
//! 0 1 0
//! 3 0 1 2
//! ```
//!
//! Read: the `vertex` element's scalar properties `x`, `y`, `z` (any numeric type) and the
//! `face` element's list property `vertex_indices` (or `vertex_index`), with any integer count
//! and index types. Every other property and element is skipped (but must be well formed, since
//! skipping binary data needs its size). An ASCII body is read as a stream of tokens, so the
//! line of each vertex or face is that of its first token.

use super::{SurfaceError, content_lines, shorten};
use crate::surface::validate::{Place, RawFace, RawSurface};

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar(Scalar, String),
    List(Scalar, Scalar, String),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
}

impl Element {
    /// Smallest size of one instance in a binary body (lists count their count only).
    fn min_size(&self) -> usize {
        self.properties
            .iter()
            .map(|p| match p {
                Property::Scalar(s, _) | Property::List(s, _, _) => s.size(),
            })
            .sum()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body: usize,
    /// Number of lines of the header (the body starts on the next line).
    lines: usize,
}

fn header_error(line: usize, message: impl Into<String>) -> SurfaceError {
    SurfaceError::Header {
        line: Some(line),
        message: message.into(),
    }
}

fn parse_header(bytes: &[u8]) -> Result<Header, SurfaceError> {
    // The header is ASCII and ends with the line `end_header`.
    let mut offset = 0;
    let mut line = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let rest = &bytes[offset..];
        let Some(len) = rest.iter().position(|&b| b == b'\n') else {
            return Err(SurfaceError::Header {
                line: None,
                message: "the PLY header does not end with 'end_header'".into(),
            });
        };
        line += 1;
        offset += len + 1;
        let text = String::from_utf8_lossy(&rest[..len]);
        let mut tokens = text.split_whitespace();
        let keyword = tokens.next().unwrap_or("");
        if line == 1 {
            if keyword != "ply" {
                return Err(header_error(line, "a PLY file starts with the line 'ply'"));
            }
            continue;
        }
        match keyword {
            "" | "comment" | "obj_info" => {}
            "format" => {
                encoding = Some(match tokens.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Little,
                    Some("binary_big_endian") => Encoding::Big,
                    other => {
                        return Err(header_error(
                            line,
                            format!("unknown PLY format '{}'", shorten(other.unwrap_or(""))),
                        ));
                    }
                });
            }
            "element" => {
                let (Some(name), Some(count)) = (tokens.next(), tokens.next()) else {
                    return Err(header_error(line, "expected 'element <name> <count>'"));
                };
                let count = count.parse::<u64>().map_err(|_| {
                    header_error(
                        line,
                        format!("element count '{}' is not an integer", shorten(count)),
                    )
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(header_error(line, "a property before any element"));
                };
                let words: Vec<&str> = tokens.collect();
                let ty = |name: &str| {
                    Scalar::parse(name).ok_or_else(|| {
                        header_error(line, format!("unknown property type '{}'", shorten(name)))
                    })
                };
                let property = match words.as_slice() {
                    ["list", count, item, name] => {
                        let count = ty(count)?;
                        if !count.is_integer() {
                            return Err(header_error(line, "a list count type must be an integer"));
                        }
                        Property::List(count, ty(item)?, name.to_string())
                    }
                    [t, name] => Property::Scalar(ty(t)?, name.to_string()),
                    _ => {
                        return Err(header_error(
                            line,
                            "expected 'property <type> <name>' or 'property list <count type> \
                             <item type> <name>'",
                        ));
                    }
                };
                element.properties.push(property);
            }
            "end_header" => break,
            other => {
                return Err(header_error(
                    line,
                    format!("unexpected '{}' in the PLY header", shorten(other)),
                ));
            }
        }
    }
    let encoding =
        encoding.ok_or_else(|| header_error(line, "the PLY header has no 'format' line"))?;
    Ok(Header {
        encoding,
        elements,
        body: offset,
        lines: line,
    })
}

/// What to do with each property of an element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Axis(usize),
    Corners,
    Skip,
}

fn roles(element: &Element) -> Vec<Role> {
    element
        .properties
        .iter()
        .map(|p| match (element.name.as_str(), p) {
            ("vertex", Property::Scalar(_, n)) if n == "x" => Role::Axis(0),
            ("vertex", Property::Scalar(_, n)) if n == "y" => Role::Axis(1),
            ("vertex", Property::Scalar(_, n)) if n == "z" => Role::Axis(2),
            ("face", Property::List(_, item, n))
                if item.is_integer() && (n == "vertex_indices" || n == "vertex_index") =>
            {
                Role::Corners
            }
            _ => Role::Skip,
        })
        .collect()
}

/// Parses PLY bytes into a raw surface.
pub fn parse(bytes: &[u8]) -> Result<RawSurface, SurfaceError> {
    let header = parse_header(bytes)?;
    let find = |name: &str| header.elements.iter().find(|e| e.name == name);
    let vertex = find("vertex").ok_or_else(|| header_error(header.lines, "no 'vertex' element"))?;
    let face = find("face").ok_or_else(|| header_error(header.lines, "no 'face' element"))?;
    for axis in 0..3 {
        if !roles(vertex).contains(&Role::Axis(axis)) {
            return Err(header_error(
                header.lines,
                format!(
                    "the vertex element has no scalar property '{}'",
                    ["x", "y", "z"][axis]
                ),
            ));
        }
    }
    if !roles(face).contains(&Role::Corners) {
        return Err(header_error(
            header.lines,
            "the face element has no integer list property 'vertex_indices' or 'vertex_index'",
        ));
    }
    let body = &bytes[header.body.min(bytes.len())..];
    match header.encoding {
        Encoding::Ascii => parse_ascii(&header, &super::decode(body)),
        Encoding::Little | Encoding::Big => parse_binary(&header, body),
    }
}

fn parse_ascii(header: &Header, text: &str) -> Result<RawSurface, SurfaceError> {
    let mut tokens = content_lines(text)
        .flat_map(|(line, l)| l.split_whitespace().map(move |t| (line + header.lines, t)));
    let last_line = header.lines + text.split('\n').count();
    let mut raw = RawSurface::default();
    for element in &header.elements {
        if element.properties.is_empty() {
            continue; // an instance without properties reads nothing
        }
        let roles = roles(element);
        let (is_vertex, is_face) = (element.name == "vertex", element.name == "face");
        for i in 0..element.count {
            let mut p = [0.0; 3];
            let mut place = None;
            let start = raw.corners.len();
            for (prop, role) in element.properties.iter().zip(&roles) {
                let mut next = |what: &str| {
                    tokens.next().ok_or_else(|| SurfaceError::CountMismatch {
                        line: Some(last_line),
                        what: format!("{} elements (the body ended in {what})", element.name),
                        expected: element.count,
                        found: i,
                    })
                };
                match prop {
                    Property::Scalar(ty, name) => {
                        let (line, tok) = next(name)?;
                        place.get_or_insert(Place::Line(line));
                        let v = scalar_text(line, tok, *ty, name)?;
                        if let Role::Axis(a) = role {
                            p[*a] = v;
                        }
                    }
                    Property::List(count_ty, item_ty, name) => {
                        let (line, tok) = next(name)?;
                        place.get_or_insert(Place::Line(line));
                        let k = scalar_text(line, tok, *count_ty, "a list count")?;
                        if k < 0.0 {
                            return Err(SurfaceError::BadNumber {
                                line,
                                what: format!("the count of list '{name}'"),
                                text: shorten(tok),
                                integer: true,
                            });
                        }
                        let k = k as u64;
                        for _ in 0..k {
                            let (line, tok) = next(name)?;
                            let v = scalar_text(line, tok, *item_ty, "a vertex index")?;
                            if *role == Role::Corners {
                                raw.corners.push(v as i64);
                            }
                        }
                    }
                }
            }
            let place = place.unwrap_or(Place::Index(i as usize));
            if is_vertex {
                raw.push_vertex(p, place);
            } else if is_face {
                raw.faces.push(RawFace {
                    start,
                    len: raw.corners.len() - start,
                    place,
                });
            }
        }
    }
    Ok(raw)
}

/// A value of a scalar type from ASCII; integer types must hold integers.
fn scalar_text(line: usize, tok: &str, ty: Scalar, what: &str) -> Result<f64, SurfaceError> {
    if ty.is_integer() {
        let v: i64 = super::parse_int(line, tok, what)?;
        Ok(v as f64)
    } else {
        super::parse_float(line, tok, what)
    }
}

/// A cursor over a binary body.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    big: bool,
}

impl Cursor<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let slice = self.bytes.get(self.at..self.at.checked_add(N)?)?;
        let mut word = [0u8; N];
        word.copy_from_slice(slice);
        self.at += N;
        if self.big {
            word.reverse();
        }
        Some(word)
    }

    /// The next value as f64, or `None` at the end of the data. Integers are exact.
    fn scalar(&mut self, ty: Scalar) -> Option<f64> {
        Some(match ty {
            Scalar::I8 => i8::from_le_bytes(self.take()?) as f64,
            Scalar::U8 => u8::from_le_bytes(self.take()?) as f64,
            Scalar::I16 => i16::from_le_bytes(self.take()?) as f64,
            Scalar::U16 => u16::from_le_bytes(self.take()?) as f64,
            Scalar::I32 => i32::from_le_bytes(self.take()?) as f64,
            Scalar::U32 => u32::from_le_bytes(self.take()?) as f64,
            Scalar::F32 => f32::from_le_bytes(self.take()?) as f64,
            Scalar::F64 => f64::from_le_bytes(self.take()?),
        })
    }
}

fn parse_binary(header: &Header, body: &[u8]) -> Result<RawSurface, SurfaceError> {
    let mut c = Cursor {
        bytes: body,
        at: 0,
        big: header.encoding == Encoding::Big,
    };
    let mut raw = RawSurface::default();
    for element in &header.elements {
        let min = element.min_size();
        if min == 0 {
            continue;
        }
        let available = body.len() - c.at;
        if element.count as u128 * min as u128 > available as u128 {
            return Err(SurfaceError::Truncated {
                what: format!("{} {} elements", element.count, element.name),
                offset: c.at,
                needed: element.count as u128 * min as u128,
                available,
            });
        }
        // The check above bounds the count by the file size.
        let count = element.count as usize;
        let roles = roles(element);
        let (is_vertex, is_face) = (element.name == "vertex", element.name == "face");
        if is_vertex {
            raw.positions.reserve(count);
            raw.vertex_places.reserve(count);
        } else if is_face {
            raw.faces.reserve(count);
        }
        for i in 0..count {
            let instance_at = c.at;
            let truncated = |c: &Cursor<'_>| SurfaceError::Truncated {
                what: format!("{} {i}", element.name),
                offset: instance_at,
                needed: (c.at - instance_at + min) as u128,
                available: body.len() - instance_at,
            };
            let mut p = [0.0; 3];
            let start = raw.corners.len();
            for (prop, role) in element.properties.iter().zip(&roles) {
                match prop {
                    Property::Scalar(ty, _) => {
                        let v = c.scalar(*ty).ok_or_else(|| truncated(&c))?;
                        if let Role::Axis(a) = role {
                            p[*a] = v;
                        }
                    }
                    Property::List(count_ty, item_ty, name) => {
                        let k = c.scalar(*count_ty).ok_or_else(|| truncated(&c))?;
                        if k < 0.0 {
                            return Err(SurfaceError::Header {
                                line: None,
                                message: format!(
                                    "{} {i}: negative count {k} for list '{name}'",
                                    element.name
                                ),
                            });
                        }
                        let needed = k as u128 * item_ty.size() as u128;
                        if needed > (body.len() - c.at) as u128 {
                            return Err(truncated(&c));
                        }
                        for _ in 0..k as usize {
                            let v = c.scalar(*item_ty).ok_or_else(|| truncated(&c))?;
                            if *role == Role::Corners {
                                raw.corners.push(v as i64);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                raw.push_vertex(p, Place::Index(i));
            } else if is_face {
                raw.faces.push(RawFace {
                    start,
                    len: raw.corners.len() - start,
                    place: Place::Index(i),
                });
            }
        }
    }
    Ok(raw)
}

/// Writes a PLY of triangles (for tests and tools): `double` coordinates and `uchar`/`int`
/// face lists, in the given encoding (`None`: ASCII, `Some(true)`: big endian, `Some(false)`:
/// little endian).
pub fn write(
    positions: &[[f64; 3]],
    faces: &[Vec<u32>],
    binary_big_endian: Option<bool>,
) -> Vec<u8> {
    let format = match binary_big_endian {
        None => "ascii",
        Some(true) => "binary_big_endian",
        Some(false) => "binary_little_endian",
    };
    let mut out = format!(
        "ply\nformat {format} 1.0\ncomment tubehex test\nelement vertex {}\nproperty double x\n\
         property double y\nproperty double z\nproperty uchar red\nelement face {}\n\
         property list uchar int vertex_indices\nelement extra 1\nproperty list uchar short \
         stuff\nproperty float w\nend_header\n",
        positions.len(),
        faces.len()
    )
    .into_bytes();
    match binary_big_endian {
        None => {
            for p in positions {
                out.extend(format!("{} {} {} 7\n", p[0], p[1], p[2]).bytes());
            }
            for f in faces {
                let list: Vec<String> = f.iter().map(|v| v.to_string()).collect();
                out.extend(format!("{} {}\n", f.len(), list.join(" ")).bytes());
            }
            out.extend(b"2 5 6 0.5\n");
        }
        Some(big) => {
            let put = |bytes: &mut Vec<u8>, le: &[u8]| {
                if big {
                    bytes.extend(le.iter().rev());
                } else {
                    bytes.extend(le);
                }
            };
            for p in positions {
                for c in p {
                    put(&mut out, &c.to_le_bytes());
                }
                out.push(7);
            }
            for f in faces {
                out.push(f.len() as u8);
                for &v in f {
                    put(&mut out, &(v as i32).to_le_bytes());
                }
            }
            out.push(2);
            put(&mut out, &5i16.to_le_bytes());
            put(&mut out, &6i16.to_le_bytes());
            put(&mut out, &0.5f32.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const POS: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, 0.5, 1.25],
    ];

    #[test]
    fn every_encoding_reads_the_same() {
        let faces = vec![vec![0, 2, 1], vec![0, 1, 3], vec![1, 2, 3], vec![0, 3, 2]];
        for enc in [None, Some(false), Some(true)] {
            let raw = parse(&write(&POS, &faces, enc)).unwrap();
            assert_eq!(raw.positions, POS.to_vec(), "{enc:?}");
            assert_eq!(
                raw.corners,
                vec![0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2],
                "{enc:?}"
            );
            assert_eq!(raw.faces.len(), 4);
        }
    }

    #[test]
    fn places_are_lines_or_indices() {
        let faces = vec![vec![0, 1, 2]];
        let raw = parse(&write(&POS[..3], &faces, None)).unwrap();
        assert_eq!(raw.faces[0].place, Place::Line(18));
        let raw = parse(&write(&POS[..3], &faces, Some(true))).unwrap();
        assert_eq!(raw.faces[0].place, Place::Index(0));
    }

    #[test]
    fn header_and_body_errors() {
        let e = parse(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n").unwrap_err();
        assert!(matches!(e, SurfaceError::Header { line: None, .. }), "{e}");
        let e = parse(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n")
            .unwrap_err();
        assert_eq!(e.line(), Some(4));
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                    property float z\nelement face 0\nproperty list uchar int vertex_indices\n\
                    end_header\n0 0 0\n1 q 0\n";
        let e = parse(text.as_bytes()).unwrap_err();
        assert_eq!(e.line(), Some(11));
        // A binary header claiming 10^12 vertices does not allocate: it is truncated.
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n\
                    property float x\nproperty float y\nproperty float z\nelement face 0\n\
                    property list uchar int vertex_indices\nend_header\n";
        let e = parse(text.as_bytes()).unwrap_err();
        assert!(matches!(e, SurfaceError::Truncated { .. }), "{e}");
    }
}
