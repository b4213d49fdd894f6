//! The PySkelton `.graph` format (A. J. Fuentes' `Graph.save_to_graph_file`):
//!
//! ```text
//! nodes
//! 0.0  0.0  0.0
//! 3.0  0.0  -4.0
//! edges
//! 0 1
//! radii
//! 0.2
//! 0.8
//! ```
//!
//! Grammar (lines trimmed; blank lines and lines starting with `#` ignored):
//! - a line that is exactly `nodes`, `edges` or `radii` starts that section; sections may come
//!   in any order and repeat (their lines are appended); `arcs` (PySkelton's circle arcs) is
//!   rejected as unsupported, and data before any section keyword is an error;
//! - in `nodes`: `x y z` (three numbers) per line, one node per line, numbered from 0;
//! - in `edges`: `i j` (two integers, 0-based node numbers) per line;
//! - in `radii`: one number per line, the radius of the node with the same number; if the
//!   section is present it must have exactly one radius per node.
//!
//! Without a `radii` section every node gets [`ReadOptions::default_radius`]; without one the
//! read fails with [`SkeletonError::MissingRadius`]. Places in messages are line numbers.

use super::{ReadOptions, SkeletonError, Tokens, coordinates, numbered_lines, shorten};
use crate::skeleton::validate::{RawEdge, RawSkeleton, RawVertex, Source, Warning};

#[derive(Clone, Copy, PartialEq, Eq)]
enum Section {
    Nodes,
    Edges,
    Radii,
}

/// Parses `.graph` text into a raw skeleton.
pub fn parse(text: &str, opts: &ReadOptions) -> Result<(RawSkeleton, Vec<Warning>), SkeletonError> {
    let mut section = None;
    let mut nodes: Vec<([f64; 3], usize)> = Vec::new();
    let mut edges: Vec<RawEdge> = Vec::new();
    let mut radii: Vec<(f64, usize)> = Vec::new();
    let mut radii_line = None;
    for (line, text) in numbered_lines(text) {
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        match text {
            "nodes" => section = Some(Section::Nodes),
            "edges" => section = Some(Section::Edges),
            "radii" => {
                section = Some(Section::Radii);
                radii_line.get_or_insert(line);
            }
            "arcs" => {
                return Err(SkeletonError::UnsupportedSection {
                    line,
                    section: text.to_string(),
                });
            }
            _ => {
                let mut t = Tokens::new(line, text);
                match section {
                    None => {
                        return Err(SkeletonError::UnexpectedLine {
                            line,
                            text: shorten(text),
                            expected: "expected a section keyword: nodes, edges or radii".into(),
                        });
                    }
                    Some(Section::Nodes) => {
                        let p = coordinates(&mut t)?;
                        t.end("a node line is 'x y z'")?;
                        nodes.push((p, line));
                    }
                    Some(Section::Edges) => {
                        let a: i64 = t.int("the first node number")?;
                        let b: i64 = t.int("the second node number")?;
                        t.end("an edge line is 'i j'")?;
                        edges.push(RawEdge {
                            ends: [a, b],
                            source: Source::Line(line),
                        });
                    }
                    Some(Section::Radii) => {
                        radii.push((t.float("the radius")?, line));
                        t.end("a radius line is one number")?;
                    }
                }
            }
        }
    }
    let radii = match (radii_line, opts.default_radius) {
        (Some(line), _) => {
            if radii.len() != nodes.len() {
                return Err(SkeletonError::CountMismatch {
                    line: Some(line),
                    what: "radii (one per node)".into(),
                    expected: nodes.len(),
                    found: radii.len(),
                });
            }
            radii
        }
        (None, Some(r)) => nodes.iter().map(|&(_, line)| (r, line)).collect(),
        (None, None) => return Err(SkeletonError::MissingRadius { line: None }),
    };
    let vertices = nodes
        .into_iter()
        .zip(radii)
        .map(|((position, line), (radius, radius_line))| RawVertex {
            position,
            radius,
            source: Source::Line(line),
            radius_source: Source::Line(radius_line),
        })
        .collect();
    Ok((RawSkeleton { vertices, edges }, Vec::new()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_in_any_order() {
        let text = "# a comment\nradii\n0.5\n0.25\n\nedges\n0 1\nnodes\n0 0 0\n\t1 0 0\n";
        let (raw, _) = parse(text, &ReadOptions::default()).unwrap();
        assert_eq!(raw.vertices.len(), 2);
        assert_eq!(raw.vertices[1].radius, 0.25);
        assert_eq!(raw.vertices[1].source, Source::Line(10));
        assert_eq!(raw.edges[0].ends, [0, 1]);
    }
}
