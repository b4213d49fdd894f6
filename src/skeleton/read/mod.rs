//! Skeleton readers: bytes or a file in one of the supported formats → a validated [`Skeleton`]
//! plus [`Warning`]s, or a [`SkeletonError`] that names the problem and its place (line number
//! for the text formats, array index or line/column for JSON).
//!
//! | format | extension | radius | reader |
//! |---|---|---|---|
//! | [`SkeletonFormat::Json`] | `.json` | `radii` array, `radius` number or default | [`json`] |
//! | [`SkeletonFormat::Skel`] | `.skel` | per vertex, always | [`skel`] |
//! | [`SkeletonFormat::Cg`] | `.cg`, `.cgr` | optional per vertex, else default | [`cg`] |
//! | [`SkeletonFormat::Graph`] | `.graph` | optional `radii` section, else default | [`graph`] |
//!
//! Each reader only parses into a [`RawSkeleton`] and leaves the checks to [`validate`]. Reading
//! never panics, whatever the bytes: text that is not UTF-8 is decoded lossily (so a bad byte
//! shows up as a bad number on its line), and no buffer is sized from a count in the file.

pub mod cg;
pub mod graph;
pub mod json;
pub mod skel;

use super::Skeleton;
use super::validate::{RawSkeleton, Source, Warning, validate};
use crate::text::shorten;
use std::borrow::Cow;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Options for reading a skeleton.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReadOptions {
    /// Radius given to vertices whose file gives none (`.cg` without radius, `.graph` without
    /// `radii`, JSON without `radii`/`radius`). Must be finite and > 0 when given.
    pub default_radius: Option<f64>,
}

/// A supported skeleton file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SkeletonFormat {
    /// JSON `{"vertices": [[x,y,z],…], "radii": [r,…], "edges": [[i,j],…]}`.
    Json,
    /// Livesu 2012 `.skel`.
    Skel,
    /// CGoGN `.cg` / `.cgr`.
    Cg,
    /// PySkelton `.graph`.
    Graph,
}

impl SkeletonFormat {
    /// All formats.
    pub const ALL: [SkeletonFormat; 4] = [
        SkeletonFormat::Json,
        SkeletonFormat::Skel,
        SkeletonFormat::Cg,
        SkeletonFormat::Graph,
    ];

    /// The format of a file extension (case-insensitive): `json`, `skel`, `cg`/`cgr`, `graph`.
    pub fn from_extension(path: &Path) -> Option<SkeletonFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "json" => Some(SkeletonFormat::Json),
            "skel" => Some(SkeletonFormat::Skel),
            "cg" | "cgr" => Some(SkeletonFormat::Cg),
            "graph" => Some(SkeletonFormat::Graph),
            _ => None,
        }
    }

    /// Guesses the format from the content: JSON if the first non-blank character is `{`, CGoGN
    /// if the first non-blank line starts with `# D`, PySkelton if some line is `nodes`, else
    /// `.skel`.
    pub fn sniff(bytes: &[u8]) -> SkeletonFormat {
        let text = decode(bytes);
        let body = text.trim_start();
        if body.starts_with('{') {
            SkeletonFormat::Json
        } else if body.starts_with("# D") || body.starts_with("#D") {
            SkeletonFormat::Cg
        } else if text.lines().any(|l| l.trim() == "nodes") {
            SkeletonFormat::Graph
        } else {
            SkeletonFormat::Skel
        }
    }

    /// The format of a file: by extension, else by content ([`SkeletonFormat::sniff`]).
    pub fn detect(path: &Path, bytes: &[u8]) -> SkeletonFormat {
        SkeletonFormat::from_extension(path).unwrap_or_else(|| SkeletonFormat::sniff(bytes))
    }

    /// The usual name of the format, also accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            SkeletonFormat::Json => "json",
            SkeletonFormat::Skel => "skel",
            SkeletonFormat::Cg => "cg",
            SkeletonFormat::Graph => "graph",
        }
    }
}

impl fmt::Display for SkeletonFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The error of parsing an unknown format name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown skeleton format '{0}' (expected json, skel, cg, cgr or graph)")]
pub struct UnknownFormat(pub String);

impl FromStr for SkeletonFormat {
    type Err = UnknownFormat;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "json" => Ok(SkeletonFormat::Json),
            "skel" => Ok(SkeletonFormat::Skel),
            "cg" | "cgr" => Ok(SkeletonFormat::Cg),
            "graph" => Ok(SkeletonFormat::Graph),
            _ => Err(UnknownFormat(s.to_string())),
        }
    }
}

/// An error while reading or validating a skeleton. Each variant carries its place in the
/// input; the message is one line, e.g. `line 14: radius -0.5 must be > 0`, and
/// [`read_skeleton`] prefixes the file: `cactus.skel: line 14: …`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SkeletonError {
    /// The file could not be read.
    #[error("{}: {error}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// An error in a file; [`SkeletonError::inner`] gives the error itself.
    #[error("{}: {error}", .path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The error.
        error: Box<SkeletonError>,
    },
    /// The JSON is malformed or does not have the expected shape (serde_json's message).
    #[error("{}line {line}, column {column}: {message}", json_path_prefix(.path))]
    Json {
        /// JSON path of the innermost value being read, like `vertices[3][1]`, when known.
        path: Option<String>,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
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
    /// A line has more values than its kind allows.
    #[error("line {line}: unexpected extra value '{text}' ({expected})")]
    ExtraValues {
        /// 1-based line.
        line: usize,
        /// The first extra token (shortened if long).
        text: String,
        /// What the line should contain.
        expected: String,
    },
    /// A line that has no place in the format.
    #[error("line {line}: unexpected line '{text}' ({expected})")]
    UnexpectedLine {
        /// 1-based line.
        line: usize,
        /// The line (shortened if long).
        text: String,
        /// What was expected there.
        expected: String,
    },
    /// A count announced in the file (or implied, like one radius per vertex) is not met.
    #[error("{}expected {expected} {what}, found {found}", line_prefix(*.line))]
    CountMismatch {
        /// The 1-based line announcing the count, if any.
        line: Option<usize>,
        /// What is counted, like `vertices (NV in the header)`.
        what: String,
        /// The announced count.
        expected: usize,
        /// The actual count.
        found: usize,
    },
    /// The file gives no radius (or not for every vertex) and no default radius was given.
    #[error("{}", missing_radius_message(*.line))]
    MissingRadius {
        /// `None` if no vertex has a radius; else the line of the first vertex without one.
        line: Option<usize>,
    },
    /// A radius given as one number (JSON `radius`, or the default radius) is ≤ 0 or not finite.
    #[error("{what} {value} must be > 0 and finite")]
    BadDefaultRadius {
        /// Which radius: `"radius"` (JSON field) or `default radius`.
        what: String,
        /// The value.
        value: f64,
    },
    /// Two `.skel` vertices have the same id.
    #[error("line {line}: vertex id {id} already used on line {first_line}")]
    DuplicateId {
        /// 1-based line of the second vertex.
        line: usize,
        /// The id.
        id: i64,
        /// 1-based line of the first vertex.
        first_line: usize,
    },
    /// A `.skel` vertex lists a neighbor id that no vertex has.
    #[error("line {line}: neighbor id {id} is not the id of any vertex")]
    UnknownNeighbor {
        /// 1-based line of the listing vertex.
        line: usize,
        /// The unknown id.
        id: i64,
    },
    /// A `.graph` section that is not supported.
    #[error("line {line}: section '{section}' is not supported (only nodes, edges and radii)")]
    UnsupportedSection {
        /// 1-based line of the section keyword.
        line: usize,
        /// The section keyword.
        section: String,
    },
    /// The skeleton has no vertex.
    #[error("the skeleton has no vertices")]
    NoVertices,
    /// The skeleton has no edge.
    #[error("the skeleton has no edges")]
    NoEdges,
    /// More vertices than 32-bit indices can address.
    #[error("too many vertices ({count}; at most 4294967295)")]
    TooManyVertices {
        /// The number of vertices.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{}: coordinate {axis} is {}", .at.describe("vertices"), non_finite_word(*.value))]
    NonFiniteCoordinate {
        /// The vertex.
        at: Source,
        /// 0, 1 or 2 for x, y, z.
        axis: usize,
        /// The value.
        value: f64,
    },
    /// A coordinate is too large for the geometry to cube
    /// ([`MAX_COORDINATE`](crate::limits::MAX_COORDINATE)).
    #[error("{}: coordinate {axis} is {value:e}, beyond ±1e100 (volumes would overflow)", .at.describe("vertices"))]
    CoordinateTooLarge {
        /// The vertex.
        at: Source,
        /// 0, 1 or 2 for x, y, z.
        axis: usize,
        /// The value.
        value: f64,
    },
    /// A radius is ≤ 0 or not finite.
    #[error("{}: radius {value} must be > 0", .at.describe("radii"))]
    BadRadius {
        /// The vertex.
        at: Source,
        /// The value.
        value: f64,
    },
    /// A radius is too large for the geometry to cube
    /// ([`MAX_COORDINATE`](crate::limits::MAX_COORDINATE)).
    #[error("{}: radius {value:e} is beyond 1e100 (volumes would overflow)", .at.describe("radii"))]
    RadiusTooLarge {
        /// The vertex.
        at: Source,
        /// The value.
        value: f64,
    },
    /// An edge end is not the index of a vertex.
    #[error("{}: vertex index {index} out of range (there are {vertex_count} vertices)", .at.describe("edges"))]
    EdgeOutOfRange {
        /// The edge.
        at: Source,
        /// The 0-based index (after conversion from a 1-based file).
        index: i64,
        /// The number of vertices.
        vertex_count: usize,
    },
    /// An edge joins a vertex to itself.
    #[error("{}: edge joins the vertex at {} to itself", .at.describe("edges"), .vertex.describe("vertices"))]
    SelfLoop {
        /// The edge.
        at: Source,
        /// The vertex.
        vertex: Source,
    },
    /// An edge joins two vertices at the same position.
    #[error(
        "{}: edge joins coincident vertices at {} and {} (distance {distance})",
        .at.describe("edges"), .a.describe("vertices"), .b.describe("vertices")
    )]
    CoincidentVertices {
        /// The edge.
        at: Source,
        /// One end.
        a: Source,
        /// The other end.
        b: Source,
        /// Their distance.
        distance: f64,
    },
}

impl SkeletonError {
    /// The error itself, without the [`SkeletonError::File`] wrappers that add the path.
    pub fn inner(&self) -> &SkeletonError {
        let mut e = self;
        while let SkeletonError::File { error, .. } = e {
            e = error;
        }
        e
    }

    /// The file the error is about, if known.
    pub fn path(&self) -> Option<&Path> {
        match self {
            SkeletonError::Io { path, .. } | SkeletonError::File { path, .. } => Some(path),
            _ => None,
        }
    }

    /// The 1-based line of the error, when it is about a line of a text file (or JSON).
    pub fn line(&self) -> Option<usize> {
        use SkeletonError as E;
        match self.inner() {
            E::Json { line, .. }
            | E::BadNumber { line, .. }
            | E::MissingValue { line, .. }
            | E::ExtraValues { line, .. }
            | E::UnexpectedLine { line, .. }
            | E::DuplicateId { line, .. }
            | E::UnknownNeighbor { line, .. }
            | E::UnsupportedSection { line, .. } => Some(*line),
            E::CountMismatch { line, .. } | E::MissingRadius { line } => *line,
            E::NonFiniteCoordinate { at, .. }
            | E::CoordinateTooLarge { at, .. }
            | E::BadRadius { at, .. }
            | E::RadiusTooLarge { at, .. }
            | E::EdgeOutOfRange { at, .. }
            | E::SelfLoop { at, .. }
            | E::CoincidentVertices { at, .. } => match at {
                Source::Line(n) => Some(*n),
                Source::Index(_) => None,
            },
            _ => None,
        }
    }

    /// Wraps the error with the file it comes from.
    pub fn with_path(self, path: &Path) -> SkeletonError {
        match self {
            e @ (SkeletonError::Io { .. } | SkeletonError::File { .. }) => e,
            e => SkeletonError::File {
                path: path.to_path_buf(),
                error: Box::new(e),
            },
        }
    }
}

fn json_path_prefix(path: &Option<String>) -> String {
    match path {
        Some(p) => format!("{p}: "),
        None => String::new(),
    }
}

fn line_prefix(line: Option<usize>) -> String {
    match line {
        Some(n) => format!("line {n}: "),
        None => String::new(),
    }
}

fn non_finite_word(v: f64) -> &'static str {
    if v.is_nan() { "NaN" } else { "infinite" }
}

fn missing_radius_message(line: Option<usize>) -> String {
    match line {
        None => "the file has no radius; pass --radius R to give every vertex the radius R".into(),
        Some(n) => format!(
            "line {n}: vertex has no radius (only some vertices give one); \
             pass --radius R to give the others the radius R"
        ),
    }
}

/// Parses a skeleton from bytes in the given format, then validates it.
pub fn parse_skeleton(
    bytes: &[u8],
    format: SkeletonFormat,
    opts: &ReadOptions,
) -> Result<(Skeleton, Vec<Warning>), SkeletonError> {
    if let Some(r) = opts.default_radius
        && !(r.is_finite() && r > 0.0)
    {
        return Err(SkeletonError::BadDefaultRadius {
            what: "default radius".into(),
            value: r,
        });
    }
    let (raw, mut warnings) = parse_raw(bytes, format, opts)?;
    let (skeleton, more) = validate(raw)?;
    warnings.extend(more);
    Ok((skeleton, warnings))
}

/// Parses a skeleton from bytes without validating it (radii are resolved, so the options
/// matter). Returns the reader's own warnings.
pub fn parse_raw(
    bytes: &[u8],
    format: SkeletonFormat,
    opts: &ReadOptions,
) -> Result<(RawSkeleton, Vec<Warning>), SkeletonError> {
    match format {
        SkeletonFormat::Json => json::parse(bytes, opts),
        SkeletonFormat::Skel => skel::parse(&decode(bytes)).map(|raw| (raw, Vec::new())),
        SkeletonFormat::Cg => cg::parse(&decode(bytes), opts),
        SkeletonFormat::Graph => graph::parse(&decode(bytes), opts),
    }
}

/// Reads a skeleton file, format chosen by extension, else by content. Errors carry the path.
pub fn read_skeleton(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Skeleton, Vec<Warning>), SkeletonError> {
    read_skeleton_as(path, None, opts)
}

/// Reads a skeleton file in the given format (`None`: by extension, else by content).
pub fn read_skeleton_as(
    path: &Path,
    format: Option<SkeletonFormat>,
    opts: &ReadOptions,
) -> Result<(Skeleton, Vec<Warning>), SkeletonError> {
    let bytes = std::fs::read(path).map_err(|error| SkeletonError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let format = format.unwrap_or_else(|| SkeletonFormat::detect(path, &bytes));
    parse_skeleton(&bytes, format, opts).map_err(|e| e.with_path(path))
}

// ---- helpers shared by the text readers ----

/// Decodes text lossily, without a leading byte-order mark.
fn decode(bytes: &[u8]) -> Cow<'_, str> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    String::from_utf8_lossy(bytes)
}

/// The lines of a text, numbered from 1, trimmed (leading tabs, trailing spaces and `\r`).
fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n').enumerate().map(|(i, l)| (i + 1, l.trim()))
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

    fn next_str(&mut self, what: &str) -> Result<&'a str, SkeletonError> {
        self.iter.next().ok_or_else(|| SkeletonError::MissingValue {
            line: self.line,
            what: what.to_string(),
        })
    }

    fn float(&mut self, what: &str) -> Result<f64, SkeletonError> {
        let tok = self.next_str(what)?;
        self.parse_float(tok, what)
    }

    fn parse_float(&self, tok: &str, what: &str) -> Result<f64, SkeletonError> {
        tok.parse::<f64>().map_err(|_| SkeletonError::BadNumber {
            line: self.line,
            what: what.to_string(),
            text: shorten(tok),
            integer: false,
        })
    }

    fn optional_float(&mut self, what: &str) -> Result<Option<f64>, SkeletonError> {
        match self.iter.next() {
            None => Ok(None),
            Some(tok) => self.parse_float(tok, what).map(Some),
        }
    }

    fn int<T: FromStr>(&mut self, what: &str) -> Result<T, SkeletonError> {
        let tok = self.next_str(what)?;
        self.parse_int(tok, what)
    }

    fn parse_int<T: FromStr>(&self, tok: &str, what: &str) -> Result<T, SkeletonError> {
        tok.parse::<T>().map_err(|_| SkeletonError::BadNumber {
            line: self.line,
            what: what.to_string(),
            text: shorten(tok),
            integer: true,
        })
    }

    fn end(&mut self, expected: &str) -> Result<(), SkeletonError> {
        match self.iter.next() {
            None => Ok(()),
            Some(tok) => Err(SkeletonError::ExtraValues {
                line: self.line,
                text: shorten(tok),
                expected: expected.to_string(),
            }),
        }
    }
}

const AXES: [&str; 3] = ["x coordinate", "y coordinate", "z coordinate"];

/// Reads `x y z` from the tokens.
fn coordinates(tokens: &mut Tokens<'_>) -> Result<[f64; 3], SkeletonError> {
    let mut p = [0.0; 3];
    for (c, what) in p.iter_mut().zip(AXES) {
        *c = tokens.float(what)?;
    }
    Ok(p)
}

/// Resolves per-vertex optional radii with the default radius; `lines` are the vertex lines.
fn resolve_radii(
    radii: &[Option<f64>],
    lines: &[usize],
    opts: &ReadOptions,
) -> Result<(Vec<f64>, Vec<Warning>), SkeletonError> {
    let with_radius = radii.iter().filter(|r| r.is_some()).count();
    if with_radius == radii.len() {
        return Ok((radii.iter().flatten().copied().collect(), Vec::new()));
    }
    let Some(default) = opts.default_radius else {
        let line = if with_radius == 0 {
            None
        } else {
            radii
                .iter()
                .zip(lines)
                .find(|(r, _)| r.is_none())
                .map(|(_, &l)| l)
        };
        return Err(SkeletonError::MissingRadius { line });
    };
    let mut warnings = Vec::new();
    if with_radius > 0 {
        warnings.push(Warning::PartialRadius {
            with_radius,
            vertices: radii.len(),
            default,
        });
    }
    Ok((
        radii.iter().map(|r| r.unwrap_or(default)).collect(),
        warnings,
    ))
}
