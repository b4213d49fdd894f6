//! The `.skel` format of Livesu et al. 2012:
//!
//! ```text
//! ID Cx Cy Cz RADIUS #NEIGHBORS NEIGHBORS_LIST
//! 3
//! 0 0.0 0.0 0.0 0.1 1 1
//! 1 1.0 0.0 0.0 0.1 2 0 2
//! 2 2.0 0.0 0.0 0.1 1 1
//! ```
//!
//! Grammar (whitespace-separated tokens; lines trimmed, blank lines skipped after line 1):
//! - line 1: a header, ignored whatever it says;
//! - the next non-blank line: the vertex count `N` (one integer);
//! - `N` vertex lines `id x y z r k n_1 … n_k`: an integer id, four numbers, the neighbor count
//!   `k` and `k` neighbor ids. Nothing else may follow on the line, and only blank lines may
//!   follow the `N` vertex lines.
//!
//! Vertices are mapped by `id` (ids need not be contiguous: `santa_edited.skel` skips one);
//! a repeated id is an error. Adjacency is normally listed at both ends: an edge is the unordered
//! pair, whether listed at one end or both; a neighbor listed twice by the same vertex is a
//! duplicate edge (merged with a warning by validation). A neighbor id that no vertex has is an
//! error naming the listing line. Vertex and edge places are the lines of the listing vertices.

use super::{SkeletonError, Tokens, coordinates, numbered_lines};
use crate::skeleton::validate::{RawEdge, RawSkeleton, RawVertex, Source};
use std::collections::HashMap;

/// Parses `.skel` text into a raw skeleton.
pub fn parse(text: &str) -> Result<RawSkeleton, SkeletonError> {
    let mut lines = numbered_lines(text).skip(1).filter(|(_, l)| !l.is_empty());
    let last_line = text.split('\n').count();
    let Some((count_line, count_text)) = lines.next() else {
        return Err(SkeletonError::MissingValue {
            line: last_line.max(2),
            what: "the vertex count (line 2)".into(),
        });
    };
    let mut tokens = Tokens::new(count_line, count_text);
    let count: usize = tokens.int("the vertex count")?;
    tokens.end("the vertex count alone")?;

    let mut raw = RawSkeleton::default();
    // Neighbor ids listed by each vertex, resolved once every id is known.
    let mut neighbors: Vec<(usize, Vec<i64>)> = Vec::new();
    let mut index_of: HashMap<i64, (usize, usize)> = HashMap::new();
    while raw.vertices.len() < count {
        let Some((line, text)) = lines.next() else {
            return Err(SkeletonError::CountMismatch {
                line: Some(count_line),
                what: "vertex lines".into(),
                expected: count,
                found: raw.vertices.len(),
            });
        };
        let mut t = Tokens::new(line, text);
        let id: i64 = t.int("the vertex id")?;
        let position = coordinates(&mut t)?;
        let radius = t.float("the radius")?;
        let k: usize = t.int("the neighbor count")?;
        let mut list = Vec::new();
        for j in 0..k {
            match t.iter.next() {
                Some(tok) => list.push(t.parse_int::<i64>(tok, "a neighbor id")?),
                None => {
                    return Err(SkeletonError::MissingValue {
                        line,
                        what: format!("neighbor ids: {k} announced, {j} listed"),
                    });
                }
            }
        }
        t.end(&format!("{k} neighbor ids announced"))?;
        let index = raw.vertices.len();
        if let Some(&(_, first_line)) = index_of.get(&id) {
            return Err(SkeletonError::DuplicateId {
                line,
                id,
                first_line,
            });
        }
        index_of.insert(id, (index, line));
        raw.vertices.push(RawVertex {
            position,
            radius,
            source: Source::Line(line),
            radius_source: Source::Line(line),
        });
        neighbors.push((line, list));
    }
    if let Some((line, text)) = lines.next() {
        return Err(SkeletonError::UnexpectedLine {
            line,
            text: super::shorten(text),
            expected: format!("only the {count} vertices announced on line {count_line}"),
        });
    }

    // listed[(lo, hi)] = (listed by lo, listed by hi)
    let mut listed: HashMap<(usize, usize), (bool, bool)> = HashMap::new();
    for (a, (line, list)) in neighbors.iter().enumerate() {
        let line = *line;
        for &id in list {
            let Some(&(b, _)) = index_of.get(&id) else {
                return Err(SkeletonError::UnknownNeighbor { line, id });
            };
            let key = (a.min(b), a.max(b));
            let entry = listed.entry(key).or_insert((false, false));
            let (mine, other) = if a <= b {
                (&mut entry.0, entry.1)
            } else {
                (&mut entry.1, entry.0)
            };
            // Emit on the first listing by either end, and again on a repeated listing by the
            // same end (a genuine duplicate that validation reports).
            let emit = *mine || !other;
            *mine = true;
            if emit {
                raw.edges.push(RawEdge {
                    ends: [a as i64, b as i64],
                    source: Source::Line(line),
                });
            }
        }
    }
    Ok(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_listed_at_one_or_both_ends() {
        let text = "header\n3\n0 0 0 0 1 1 1\n1 1 0 0 1 2 0 2\n2 2 0 0 1 0\n";
        let raw = parse(text).unwrap();
        let ends: Vec<_> = raw.edges.iter().map(|e| e.ends).collect();
        assert_eq!(ends, vec![[0, 1], [1, 2]]);
        assert_eq!(raw.edges[1].source, Source::Line(4));
    }

    #[test]
    fn repeated_listing_by_one_end_is_kept_for_validation() {
        let text = "h\n2\n0 0 0 0 1 2 1 1\n1 1 0 0 1 1 0\n";
        let raw = parse(text).unwrap();
        assert_eq!(raw.edges.len(), 2);
    }
}
