//! The CGoGN graph formats `.cg` (no radius) and `.cgr` (a radius per vertex):
//!
//! ```text
//! # D:3 NV:3 NE:2
//! v 0 0 0 0.5
//! v 1 0 0 0.5
//! v 2 0 0 0.4
//! e 0 1
//! e 1 2
//! ```
//!
//! Grammar (lines trimmed, so leading tabs are fine; blank lines skipped):
//! - the first non-blank line is the header `# D:<d> NV:<nv> NE:<ne>`: `:` is read as a space and
//!   the tokens after `#` as `key value` pairs, so spacing varies (`NE: 256`); `NV` and `NE` are
//!   required, `D` and unknown keys are ignored (moebius.cg says `D:4` with 3 coordinates);
//! - later lines starting with `#` are comments;
//! - `v x y z [r]` vertex lines and `e a b` edge lines, in any order; exactly `NV` and `NE` of
//!   them.
//!
//! Radii: vertices without `r` get [`ReadOptions::default_radius`]; without one, a file with no
//! radius at all fails with "the file has no radius; pass --radius R …", and a file where only
//! some vertices give one (stickwoman.cg) fails naming the first vertex line without radius.
//! When the default fills in for some vertices only, a [`Warning::PartialRadius`] says so.
//!
//! Indices are 0-based in CGoGN's files but 1-based from Tagliasacchi's starlab writer: if the
//! smallest edge index is ≥ 1 and the largest equals `NV`, they are read as 1-based, otherwise as
//! 0-based.

use super::{
    ReadOptions, SkeletonError, Tokens, coordinates, numbered_lines, resolve_radii, shorten,
};
use crate::skeleton::validate::{RawEdge, RawSkeleton, RawVertex, Source, Warning};

const HEADER: &str = "the header '# D:<d> NV:<nv> NE:<ne>'";

/// Parses `.cg`/`.cgr` text into a raw skeleton.
pub fn parse(text: &str, opts: &ReadOptions) -> Result<(RawSkeleton, Vec<Warning>), SkeletonError> {
    let mut lines = numbered_lines(text).filter(|(_, l)| !l.is_empty());
    let Some((header_line, header)) = lines.next() else {
        return Err(SkeletonError::MissingValue {
            line: 1,
            what: HEADER.into(),
        });
    };
    let (nv, ne) = parse_header(header_line, header)?;

    let mut positions = Vec::new();
    let mut radii = Vec::new();
    let mut vertex_lines = Vec::new();
    let mut edges: Vec<([i64; 2], usize)> = Vec::new();
    for (line, text) in lines {
        if text.starts_with('#') {
            continue;
        }
        let mut t = Tokens::new(line, text);
        match t.iter.next() {
            Some("v") => {
                positions.push(coordinates(&mut t)?);
                radii.push(t.optional_float("the radius")?);
                t.end("a vertex line is 'v x y z [r]'")?;
                vertex_lines.push(line);
            }
            Some("e") => {
                let a: i64 = t.int("the first vertex index")?;
                let b: i64 = t.int("the second vertex index")?;
                t.end("an edge line is 'e a b'")?;
                edges.push(([a, b], line));
            }
            _ => {
                return Err(SkeletonError::UnexpectedLine {
                    line,
                    text: shorten(text),
                    expected: "expected 'v x y z [r]', 'e a b' or a '#' comment".into(),
                });
            }
        }
    }
    if positions.len() != nv {
        return Err(SkeletonError::CountMismatch {
            line: Some(header_line),
            what: "vertex lines (NV in the header)".into(),
            expected: nv,
            found: positions.len(),
        });
    }
    if edges.len() != ne {
        return Err(SkeletonError::CountMismatch {
            line: Some(header_line),
            what: "edge lines (NE in the header)".into(),
            expected: ne,
            found: edges.len(),
        });
    }

    let (radii, warnings) = resolve_radii(&radii, &vertex_lines, opts)?;
    let min = edges.iter().flat_map(|(e, _)| *e).min();
    let max = edges.iter().flat_map(|(e, _)| *e).max();
    let one_based =
        matches!((min, max), (Some(lo), Some(hi)) if lo >= 1 && usize::try_from(hi) == Ok(nv));
    let shift = i64::from(one_based);

    let vertices = positions
        .into_iter()
        .zip(radii)
        .zip(vertex_lines)
        .map(|((position, radius), line)| RawVertex {
            position,
            radius,
            source: Source::Line(line),
            radius_source: Source::Line(line),
        })
        .collect();
    let edges = edges
        .into_iter()
        .map(|([a, b], line)| RawEdge {
            ends: [a.saturating_sub(shift), b.saturating_sub(shift)],
            source: Source::Line(line),
        })
        .collect();
    Ok((RawSkeleton { vertices, edges }, warnings))
}

fn parse_header(line: usize, header: &str) -> Result<(usize, usize), SkeletonError> {
    let Some(rest) = header.strip_prefix('#') else {
        return Err(SkeletonError::UnexpectedLine {
            line,
            text: shorten(header),
            expected: format!("expected {HEADER}"),
        });
    };
    let rest = rest.replace(':', " ");
    let mut t = Tokens::new(line, &rest);
    let (mut nv, mut ne) = (None, None);
    while let Some(key) = t.iter.next() {
        let what = format!("the value of {key} in the header");
        match key.to_ascii_uppercase().as_str() {
            "NV" => nv = Some(t.int::<usize>(&what)?),
            "NE" => ne = Some(t.int::<usize>(&what)?),
            _ => {
                // D or an unknown key: skip its value, if any.
                t.iter.next();
            }
        }
    }
    match (nv, ne) {
        (Some(nv), Some(ne)) => Ok((nv, ne)),
        (None, _) => Err(SkeletonError::MissingValue {
            line,
            what: format!("NV:<nv> in {HEADER}"),
        }),
        (_, None) => Err(SkeletonError::MissingValue {
            line,
            what: format!("NE:<ne> in {HEADER}"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_based_indices_are_detected() {
        let text = "# D:3 NV:3 NE:2\nv 0 0 0 1\nv 1 0 0 1\nv 2 0 0 1\ne 1 2\ne 2 3\n";
        let (raw, _) = parse(text, &ReadOptions::default()).unwrap();
        let ends: Vec<_> = raw.edges.iter().map(|e| e.ends).collect();
        assert_eq!(ends, vec![[0, 1], [1, 2]]);
        let text = "# D:3 NV:3 NE:2\nv 0 0 0 1\nv 1 0 0 1\nv 2 0 0 1\ne 0 1\ne 1 2\n";
        let (raw, _) = parse(text, &ReadOptions::default()).unwrap();
        let ends: Vec<_> = raw.edges.iter().map(|e| e.ends).collect();
        assert_eq!(ends, vec![[0, 1], [1, 2]]);
    }

    #[test]
    fn header_spacing_varies() {
        assert_eq!(parse_header(1, "# D:3 NV:257 NE: 256").unwrap(), (257, 256));
        assert_eq!(parse_header(1, "#D:3 NV :5 NE:4").unwrap(), (5, 4));
        assert!(parse_header(1, "# D:3 NV:5").is_err());
        assert!(parse_header(1, "D:3 NV:5 NE:4").is_err());
    }
}
