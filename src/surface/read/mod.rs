//! Surface readers: bytes or a file in one of the supported formats → a validated
//! [`TriangleSurface`] plus [`SurfaceWarning`]s, or a [`SurfaceError`] that names the problem
//! and its place (line number for the text formats, face or vertex index for the binary ones).
//!
//! | format | extensions | variants | reader |
//! |---|---|---|---|
//! | [`SurfaceFormat::Off`] | `.off` | `OFF`/`COFF`/`NOFF`…, counts on line 1 or 2, `#` comments | [`off`] |
//! | [`SurfaceFormat::Obj`] | `.obj` | `v`/`f` (1-based or negative, `i/t/n`), the rest ignored | [`obj`] |
//! | [`SurfaceFormat::Stl`] | `.stl` | ASCII and binary; vertices welded by exact position | [`stl`] |
//! | [`SurfaceFormat::Ply`] | `.ply` | ASCII, binary little and big endian | [`ply`] |
//!
//! Each reader only parses into a [`RawSurface`] (polygons as in the file) and leaves
//! triangulation and the checks to [`validate`](super::validate()). Reading never panics,
//! whatever the bytes: text that is not UTF-8 is decoded lossily (a bad byte shows up as a bad
//! number on its line), and no buffer is sized from a count in the file unless the remaining
//! bytes can hold that many items.

pub mod obj;
pub mod off;
pub mod ply;
pub mod stl;

use super::TriangleSurface;
use super::validate::{Place, RawSurface, SurfaceWarning, validate};
use crate::text::shorten;
use std::borrow::Cow;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Options for reading a surface.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct SurfaceReadOptions {
    /// Accept surfaces with boundary edges (holes), with a [`SurfaceWarning::OpenBoundary`]
    /// instead of [`SurfaceError::OpenBoundary`]. Inside/outside (and so the fit target's sign)
    /// is then only meaningful away from the holes.
    ///
    /// Default value: `false`.
    pub allow_open: bool,
}

impl SurfaceReadOptions {
    /// The default options.
    pub const DEFAULT: SurfaceReadOptions = SurfaceReadOptions { allow_open: false };

    /// Sets [`SurfaceReadOptions::allow_open`].
    pub const fn with_allow_open(mut self, allow_open: bool) -> Self {
        self.allow_open = allow_open;
        self
    }
}

/// A supported surface file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SurfaceFormat {
    /// Object File Format (Geomview), text.
    Off,
    /// Wavefront OBJ, text.
    Obj,
    /// Stereolithography, ASCII or binary.
    Stl,
    /// Polygon File Format (Stanford), ASCII or binary.
    Ply,
}

impl SurfaceFormat {
    /// All formats.
    pub const ALL: [SurfaceFormat; 4] = [
        SurfaceFormat::Off,
        SurfaceFormat::Obj,
        SurfaceFormat::Stl,
        SurfaceFormat::Ply,
    ];

    /// The format of a file extension (case-insensitive): `off`, `obj`, `stl`, `ply`.
    pub fn from_extension(path: &Path) -> Option<SurfaceFormat> {
        path.extension()?.to_str()?.parse().ok()
    }

    /// Guesses the format from the content: PLY if it starts with `ply`, binary STL if its size
    /// is exactly 84 + 50 × the triangle count at byte 80, OFF if the first token ends with
    /// `OFF`, ASCII STL if it starts with `solid`, OBJ if some line starts with `v ` or `f `.
    pub fn sniff(bytes: &[u8]) -> Option<SurfaceFormat> {
        if bytes.starts_with(b"ply") {
            return Some(SurfaceFormat::Ply);
        }
        if stl::is_binary_size(bytes) {
            return Some(SurfaceFormat::Stl);
        }
        let head = decode(&bytes[..bytes.len().min(1 << 16)]);
        let first = head
            .lines()
            .map(strip_comment)
            .find_map(|l| l.split_whitespace().next());
        if first.is_some_and(|t| t.ends_with("OFF")) {
            return Some(SurfaceFormat::Off);
        }
        if head.trim_start().starts_with("solid") {
            return Some(SurfaceFormat::Stl);
        }
        let obj = head.lines().any(|l| {
            let l = l.trim_start();
            l.starts_with("v ") || l.starts_with("f ") || l.starts_with("v\t")
        });
        obj.then_some(SurfaceFormat::Obj)
    }

    /// The format of a file: by extension, else by content ([`SurfaceFormat::sniff`]).
    pub fn detect(path: &Path, bytes: &[u8]) -> Option<SurfaceFormat> {
        SurfaceFormat::from_extension(path).or_else(|| SurfaceFormat::sniff(bytes))
    }

    /// The usual name of the format (its extension), also accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            SurfaceFormat::Off => "off",
            SurfaceFormat::Obj => "obj",
            SurfaceFormat::Stl => "stl",
            SurfaceFormat::Ply => "ply",
        }
    }
}

impl fmt::Display for SurfaceFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The error of parsing an unknown format name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown surface format '{0}' (expected off, obj, stl or ply)")]
pub struct UnknownSurfaceFormat(pub String);

impl FromStr for SurfaceFormat {
    type Err = UnknownSurfaceFormat;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "off" => Ok(SurfaceFormat::Off),
            "obj" => Ok(SurfaceFormat::Obj),
            "stl" => Ok(SurfaceFormat::Stl),
            "ply" => Ok(SurfaceFormat::Ply),
            _ => Err(UnknownSurfaceFormat(s.to_string())),
        }
    }
}

/// An error while reading or validating a surface. Each variant carries its place in the input;
/// the message is one line, e.g. `line 14: z coordinate: 'abc' is not a number`, and
/// [`read_surface`] prefixes the file: `horse.off: line 14: …`. Vertex indices in messages are
/// 0-based (an OBJ `f 1 2 3` names vertices 0, 1, 2).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SurfaceError {
    /// The file could not be read.
    #[error("{}: {error}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// An error in a file; [`SurfaceError::inner`] gives the error itself.
    #[error("{}: {error}", .path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The error.
        error: Box<SurfaceError>,
    },
    /// Neither the extension nor the content tell the format.
    #[error("not a surface file (expected OFF, OBJ, STL or PLY)")]
    UnknownFormat,
    /// A token that should be a number is not one.
    #[error("line {line}: {what}: '{text}' is not {}", if *.integer { "an integer" } else { "a number" })]
    BadNumber {
        /// 1-based line.
        line: usize,
        /// What the token should be, like `y coordinate`.
        what: String,
        /// The token (shortened if long).
        text: String,
        /// Whether an integer was expected.
        integer: bool,
    },
    /// A line lacks a value.
    #[error("line {line}: missing {what}")]
    MissingValue {
        /// 1-based line.
        line: usize,
        /// What is missing, like `the z coordinate`.
        what: String,
    },
    /// A line that has no place in the format.
    #[error("line {line}: unexpected '{text}' ({expected})")]
    UnexpectedLine {
        /// 1-based line.
        line: usize,
        /// The line or token (shortened if long).
        text: String,
        /// What was expected there.
        expected: String,
    },
    /// A malformed or unsupported header (OFF, PLY).
    #[error("{}{message}", line_prefix(*.line))]
    Header {
        /// The 1-based header line, if known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A count announced in the file is not met.
    #[error("{}expected {expected} {what}, found {found}", line_prefix(*.line))]
    CountMismatch {
        /// The 1-based line announcing the count, if any.
        line: Option<usize>,
        /// What is counted, like `vertices (header)`.
        what: String,
        /// The announced count.
        expected: u64,
        /// The actual count.
        found: u64,
    },
    /// A binary file ends before the data its header announces.
    #[error("truncated: {what} needs {needed} bytes at byte {offset}, only {available} left")]
    Truncated {
        /// What was being read, like `face 12` or `3000000000 triangles`.
        what: String,
        /// Byte offset where it starts.
        offset: usize,
        /// Bytes it needs.
        needed: u128,
        /// Bytes left in the file.
        available: usize,
    },
    /// The surface has no vertex.
    #[error("the surface has no vertices")]
    NoVertices,
    /// The surface has no face (or none left after dropping degenerate ones).
    #[error("the surface has no faces{}", if *.dropped > 0 { format!(" left ({} degenerate dropped)", .dropped) } else { String::new() })]
    NoFaces {
        /// Degenerate faces that were dropped.
        dropped: usize,
    },
    /// More vertices than 32-bit indices can address.
    #[error("too many vertices ({count}; at most 4294967295)")]
    TooManyVertices {
        /// The number of vertices.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{}: coordinate {axis} is {}", .at.describe("vertex"), if .value.is_nan() { "NaN" } else { "infinite" })]
    NonFiniteCoordinate {
        /// The vertex.
        at: Place,
        /// 0, 1 or 2 for x, y, z.
        axis: usize,
        /// The value.
        value: f64,
    },
    /// A coordinate is too large for the geometry to cube
    /// ([`MAX_COORDINATE`](crate::surface::MAX_COORDINATE)).
    #[error("{}: coordinate {axis} is {value:e}, beyond ±1e100 (volumes would overflow)", .at.describe("vertex"))]
    CoordinateTooLarge {
        /// The vertex.
        at: Place,
        /// 0, 1 or 2 for x, y, z.
        axis: usize,
        /// The value.
        value: f64,
    },
    /// A face has fewer than 3 corners.
    #[error("{}: a face needs at least 3 vertices, this one has {corners}", .at.describe("face"))]
    FaceTooSmall {
        /// The face.
        at: Place,
        /// Its number of corners.
        corners: usize,
    },
    /// A face corner is not the index of a vertex.
    #[error("{}: vertex index {index} out of range (there are {vertex_count} vertices)", .at.describe("face"))]
    IndexOutOfRange {
        /// The face.
        at: Place,
        /// The 0-based index (after conversion from a 1-based or relative file index).
        index: i64,
        /// The number of vertices.
        vertex_count: usize,
    },
    /// An edge is shared by more than two triangles.
    #[error("{}: non-manifold edge between vertices {a} and {b}, shared by {triangles} triangles", .at.describe("face"))]
    NonManifoldEdge {
        /// One of the faces on the edge.
        at: Place,
        /// One end (0-based file vertex index).
        a: u32,
        /// The other end.
        b: u32,
        /// How many triangles share it.
        triangles: usize,
    },
    /// A connected part cannot be oriented consistently (like a Möbius strip).
    #[error("{}: the surface is not orientable around this face", .at.describe("face"))]
    NonOrientable {
        /// A face where the orientation conflicts.
        at: Place,
    },
    /// A closed part encloses no volume: it is flat, or folded onto itself.
    #[error(
        "{}: this face's closed part encloses no volume (flat or folded onto itself)",
        .at.describe("face")
    )]
    NoVolume {
        /// A face of that part.
        at: Place,
    },
    /// The surface has holes ([`SurfaceReadOptions::allow_open`] not set).
    #[error(
        "the surface is not closed: {loops} boundary loop(s); one has {loop_vertices} vertices, \
         including vertex {vertex} ({}); the target must bound a solid",
        .vertex_at.describe("vertex")
    )]
    OpenBoundary {
        /// Number of boundary loops.
        loops: usize,
        /// Number of vertices of the first loop.
        loop_vertices: usize,
        /// A vertex of that loop (0-based file index).
        vertex: u32,
        /// Where that vertex is.
        vertex_at: Place,
    },
}

impl SurfaceError {
    /// The error itself, without the [`SurfaceError::File`] wrappers that add the path.
    pub fn inner(&self) -> &SurfaceError {
        let mut e = self;
        while let SurfaceError::File { error, .. } = e {
            e = error;
        }
        e
    }

    /// The file the error is about, if known.
    pub fn path(&self) -> Option<&Path> {
        match self {
            SurfaceError::Io { path, .. } | SurfaceError::File { path, .. } => Some(path),
            _ => None,
        }
    }

    /// The 1-based line of the error, when it is about a line of a text file.
    pub fn line(&self) -> Option<usize> {
        use SurfaceError as E;
        let place = match self.inner() {
            E::BadNumber { line, .. }
            | E::MissingValue { line, .. }
            | E::UnexpectedLine { line, .. } => return Some(*line),
            E::Header { line, .. } | E::CountMismatch { line, .. } => return *line,
            E::NonFiniteCoordinate { at, .. }
            | E::CoordinateTooLarge { at, .. }
            | E::FaceTooSmall { at, .. }
            | E::IndexOutOfRange { at, .. }
            | E::NonManifoldEdge { at, .. }
            | E::NonOrientable { at } => at,
            E::OpenBoundary { vertex_at, .. } => vertex_at,
            _ => return None,
        };
        match place {
            Place::Line(n) => Some(*n),
            Place::Index(_) => None,
        }
    }

    /// Wraps the error with the file it comes from.
    pub fn with_path(self, path: &Path) -> SurfaceError {
        match self {
            e @ (SurfaceError::Io { .. } | SurfaceError::File { .. }) => e,
            e => SurfaceError::File {
                path: path.to_path_buf(),
                error: Box::new(e),
            },
        }
    }
}

fn line_prefix(line: Option<usize>) -> String {
    match line {
        Some(n) => format!("line {n}: "),
        None => String::new(),
    }
}

/// Parses a surface from bytes in the given format, then validates it.
pub fn parse_surface(
    bytes: &[u8],
    format: SurfaceFormat,
    opts: &SurfaceReadOptions,
) -> Result<(TriangleSurface, Vec<SurfaceWarning>), SurfaceError> {
    let raw = parse_raw(bytes, format)?;
    validate(raw, opts)
}

/// Parses a surface from bytes without validating it: polygons as in the file.
pub fn parse_raw(bytes: &[u8], format: SurfaceFormat) -> Result<RawSurface, SurfaceError> {
    match format {
        SurfaceFormat::Off => off::parse(&decode(bytes)),
        SurfaceFormat::Obj => obj::parse(&decode(bytes)),
        SurfaceFormat::Stl => stl::parse(bytes),
        SurfaceFormat::Ply => ply::parse(bytes),
    }
}

/// Reads a surface file, format chosen by extension, else by content. Errors carry the path.
pub fn read_surface(
    path: &Path,
    opts: &SurfaceReadOptions,
) -> Result<(TriangleSurface, Vec<SurfaceWarning>), SurfaceError> {
    read_surface_as(path, None, opts)
}

/// Reads a surface file in the given format (`None`: by extension, else by content).
pub fn read_surface_as(
    path: &Path,
    format: Option<SurfaceFormat>,
    opts: &SurfaceReadOptions,
) -> Result<(TriangleSurface, Vec<SurfaceWarning>), SurfaceError> {
    let bytes = std::fs::read(path).map_err(|error| SurfaceError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let format = format
        .or_else(|| SurfaceFormat::detect(path, &bytes))
        .ok_or_else(|| SurfaceError::UnknownFormat.with_path(path))?;
    parse_surface(&bytes, format, opts).map_err(|e| e.with_path(path))
}

// ---- helpers shared by the text readers ----

/// Decodes text lossily, without a leading byte-order mark.
fn decode(bytes: &[u8]) -> Cow<'_, str> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    String::from_utf8_lossy(bytes)
}

/// The part of a line before a `#` comment.
fn strip_comment(line: &str) -> &str {
    line.split('#').next().unwrap_or("")
}

/// The lines of a text, numbered from 1, comments (`#` to the end) removed and trimmed; blank
/// lines are skipped.
fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, strip_comment(l).trim()))
        .filter(|(_, l)| !l.is_empty())
}

/// The tokens of one line, with the line number, for the parse helpers.
struct Tokens<'a> {
    line: usize,
    iter: std::str::SplitWhitespace<'a>,
}

impl<'a> Tokens<'a> {
    fn new(line: usize, text: &'a str) -> Self {
        Tokens {
            line,
            iter: text.split_whitespace(),
        }
    }

    fn next_str(&mut self, what: &str) -> Result<&'a str, SurfaceError> {
        self.iter.next().ok_or_else(|| SurfaceError::MissingValue {
            line: self.line,
            what: what.to_string(),
        })
    }

    fn float(&mut self, what: &str) -> Result<f64, SurfaceError> {
        let tok = self.next_str(what)?;
        parse_float(self.line, tok, what)
    }

    fn int<T: FromStr>(&mut self, what: &str) -> Result<T, SurfaceError> {
        let tok = self.next_str(what)?;
        parse_int(self.line, tok, what)
    }
}

fn parse_float(line: usize, tok: &str, what: &str) -> Result<f64, SurfaceError> {
    tok.parse::<f64>().map_err(|_| SurfaceError::BadNumber {
        line,
        what: what.to_string(),
        text: shorten(tok),
        integer: false,
    })
}

fn parse_int<T: FromStr>(line: usize, tok: &str, what: &str) -> Result<T, SurfaceError> {
    tok.parse::<T>().map_err(|_| SurfaceError::BadNumber {
        line,
        what: what.to_string(),
        text: shorten(tok),
        integer: true,
    })
}

const AXES: [&str; 3] = ["x coordinate", "y coordinate", "z coordinate"];

/// Reads `x y z` from the tokens.
fn coordinates(tokens: &mut Tokens<'_>) -> Result<[f64; 3], SurfaceError> {
    let mut p = [0.0; 3];
    for (c, what) in p.iter_mut().zip(AXES) {
        *c = tokens.float(what)?;
    }
    Ok(p)
}
