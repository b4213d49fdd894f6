//! Uploaded surfaces: recognised (OBJ, OFF, STL ASCII or binary) and their triangles counted,
//! so that the triangle limit is enforced before a job is accepted. The mesher does not fit
//! to surfaces yet, so a surface is stored with the job and otherwise unused.

/// A recognised surface file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SurfaceCount {
    /// `obj`, `off` or `stl`.
    pub format: &'static str,
    /// Triangles (a polygon of n corners counts n − 2).
    pub triangles: u64,
}

fn fan(corners: u64) -> u64 {
    corners.saturating_sub(2)
}

/// Counts the triangles of a surface file; the name's extension, if any, picks the format,
/// else the content does. Stops counting once past `limit` (the result is then `limit + 1`).
pub fn count_triangles(
    bytes: &[u8],
    filename: Option<&str>,
    limit: u64,
) -> Result<SurfaceCount, String> {
    let ext = filename
        .and_then(|n| n.rsplit_once('.'))
        .map(|(_, e)| e.to_ascii_lowercase());
    let binary_stl = bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        bytes.len() as u64 == 84 + 50 * n
    };
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    let head = text.trim_start();
    let format = match ext.as_deref() {
        Some("obj") => "obj",
        Some("off") => "off",
        Some("stl") => "stl",
        Some(other) if filename.is_some() && !other.is_empty() && other.len() <= 5 => {
            return Err(format!(
                "surface: unknown format '.{other}' (expected .obj, .off or .stl)"
            ));
        }
        _ if binary_stl => "stl",
        _ if head.starts_with("OFF") => "off",
        _ if head.starts_with("solid") => "stl",
        _ if text
            .lines()
            .any(|l| l.starts_with("v ") || l.starts_with("f ")) =>
        {
            "obj"
        }
        _ => return Err("surface: not an OBJ, OFF or STL file".into()),
    };
    let triangles = match format {
        "stl" if binary_stl => {
            u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64
        }
        "stl" => {
            let text = String::from_utf8_lossy(bytes);
            text.lines()
                .filter(|l| l.trim_start().starts_with("facet"))
                .count() as u64
        }
        "obj" => {
            let text = String::from_utf8_lossy(bytes);
            let mut n = 0u64;
            for l in text.lines() {
                if let Some(rest) = l.strip_prefix("f ") {
                    n += fan(rest.split_whitespace().count() as u64);
                    if n > limit {
                        break;
                    }
                }
            }
            n
        }
        _ => count_off(bytes, limit)?,
    };
    if triangles == 0 {
        return Err(format!("surface: the {format} file has no faces"));
    }
    Ok(SurfaceCount { format, triangles })
}

fn count_off(bytes: &[u8], limit: u64) -> Result<u64, String> {
    let text = String::from_utf8_lossy(bytes);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let (_, first) = lines.next().ok_or("surface: empty OFF file")?;
    let rest = first
        .strip_prefix("OFF")
        .ok_or("surface: OFF file without the OFF header")?;
    let counts_line = if rest.trim().is_empty() {
        lines.next().ok_or("surface: OFF file without counts")?
    } else {
        (1, rest.trim())
    };
    let counts: Vec<u64> = counts_line
        .1
        .split_whitespace()
        .map(|t| t.parse::<u64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("surface: line {}: bad OFF counts", counts_line.0))?;
    let (&nv, &nf) = match counts.as_slice() {
        [nv, nf, ..] => (nv, nf),
        _ => {
            return Err(format!(
                "surface: line {}: expected vertex and face counts",
                counts_line.0
            ));
        }
    };
    let mut lines = lines.skip(nv as usize);
    let mut n = 0u64;
    for _ in 0..nf {
        let (line, l) = lines
            .next()
            .ok_or("surface: OFF file has fewer faces than announced")?;
        let k: u64 = l
            .split_whitespace()
            .next()
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| format!("surface: line {line}: bad face"))?;
        n += fan(k);
        if n > limit {
            break;
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_each_format() {
        let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 1 2 4 3\n";
        assert_eq!(
            count_triangles(obj, Some("a.obj"), 100).unwrap().triangles,
            3
        );
        let off = b"OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n4 0 1 3 2\n";
        assert_eq!(
            count_triangles(off, None, 100).unwrap(),
            SurfaceCount {
                format: "off",
                triangles: 3
            }
        );
        let stl = b"solid x\nfacet normal 0 0 1\nouter loop\nendloop\nendfacet\nendsolid x\n";
        assert_eq!(count_triangles(stl, None, 100).unwrap().triangles, 1);
        let mut bin = vec![0u8; 80];
        bin.extend(2u32.to_le_bytes());
        bin.extend(vec![0u8; 100]);
        assert_eq!(
            count_triangles(&bin, Some("m.stl"), 100).unwrap().triangles,
            2
        );
        assert!(count_triangles(b"hello", None, 100).is_err());
        assert!(count_triangles(obj, Some("a.ply"), 100).is_err());
    }
}
