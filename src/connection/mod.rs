//! The connection stage: for every skeleton vertex, how the chunks of its incident edges are
//! glued — a [`Connection`]. Each vertex is handled independently (and in parallel).
//!
//! Input: a skeleton vertex's branch directions. Output: the candidate connections, among
//! which the pipeline keeps one per vertex:
//! - degree 1: a cap (the single quad of a dihedron, the other one being boundary);
//! - degree 2: a dihedron (two quads sewn along their four edges);
//! - degree ≥ 3: the generic [`sphere_partition`], the [`orange_slice`] when the branches are
//!   nearly coplanar, the subdivided [`cube`](fit_cube) when they are orthogonal or aligned.

mod cube;
mod orange_slice;
mod sphere_partition;
mod surface;

pub use cube::{CubeFrame, fit_cube};
pub use orange_slice::{best_plane, orange_slice};
pub use sphere_partition::sphere_partition;
pub use surface::{ConnectionSurface, tangent_basis, winds_once_around};

use glam::DVec3;

/// Which construction a vertex got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConnectionKind {
    /// Degree 1: a boundary cap.
    Cap,
    /// Degree 2: a dihedron.
    Dihedron,
    /// The generic sphere partition.
    SpherePartition,
    /// The orange slice of a flat branching point.
    OrangeSlice,
    /// The subdivided cube of an orthogonal branching point.
    Cube,
}

impl ConnectionKind {
    /// Lower-case name, as in reports.
    pub fn name(self) -> &'static str {
        match self {
            ConnectionKind::Cap => "cap",
            ConnectionKind::Dihedron => "dihedron",
            ConnectionKind::SpherePartition => "sphere_partition",
            ConnectionKind::OrangeSlice => "orange_slice",
            ConnectionKind::Cube => "cube",
        }
    }
}

/// How the chunks of a vertex's incident edges meet there.
#[derive(Debug, Clone, PartialEq)]
pub enum Connection {
    /// Degree 1: the section closes the tube.
    Cap,
    /// Degree 2: the two chunks share the section.
    Dihedron,
    /// A quad partition of the sphere (sphere partition or orange slice).
    Surface {
        /// Sphere partition or orange slice.
        kind: ConnectionKind,
        /// The partition; quad i belongs to incident edge i (boxed: joints, the vast
        /// majority, keep the enum small).
        surface: Box<ConnectionSurface>,
    },
    /// A subdivided cube.
    Cube(Box<CubeFrame>),
}

impl Connection {
    /// The kind of this connection.
    pub fn kind(&self) -> ConnectionKind {
        match self {
            Connection::Cap => ConnectionKind::Cap,
            Connection::Dihedron => ConnectionKind::Dihedron,
            Connection::Surface { kind, .. } => *kind,
            Connection::Cube(_) => ConnectionKind::Cube,
        }
    }

    /// Entry points (branch directions) that fall outside their quad.
    pub fn entry_points_outside(&self) -> usize {
        match self {
            Connection::Surface { surface, .. } => surface.outside.len(),
            _ => 0,
        }
    }

    /// For a branching point, a unit direction (orthogonal to the branch, up to projection) to
    /// which the first ring vertex of `slot`'s port points: the frames along the branch start
    /// from it. `None` for caps and dihedra, whose frames come from the branch.
    pub fn port_reference(&self, slot: usize) -> Option<DVec3> {
        match self {
            Connection::Surface { surface, .. } => {
                let q = surface.quads.get(slot)?;
                Some(surface.vertices[q[0] as usize])
            }
            Connection::Cube(c) => {
                let f = c.faces.iter().position(|s| *s == Some(slot as u32))?;
                Some(c.axes[cube_face_axes(f).1])
            }
            _ => None,
        }
    }
}

/// For cube face `f` (+X, −X, +Y, −Y, +Z, −Z): its axis, and the two in-face axes (U, W) with
/// U × W along the outward normal.
pub fn cube_face_axes(f: usize) -> (usize, usize, usize) {
    let a = f / 2;
    let (u, w) = ((a + 1) % 3, (a + 2) % 3);
    if f.is_multiple_of(2) {
        (a, u, w)
    } else {
        (a, w, u)
    }
}

/// Options of the connection stage.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ConnectionOptions {
    /// A branching point is flat (orange slice) when every branch direction is within this
    /// distance of the least-squares plane (unit sphere). Default value: 0.15.
    pub flat_threshold: f64,
    /// The cube case applies when every branch is within this angle of a cube face normal, in
    /// degrees. Default value: 30.
    pub cube_angle_deg: f64,
    /// Build every applicable kind and keep the one whose local mesh has the best minimum
    /// scaled Jacobian; otherwise the paper's priority (cube, orange slice, sphere partition).
    /// Default value: true.
    pub choose_best: bool,
}

impl ConnectionOptions {
    /// The defaults.
    pub const DEFAULT: ConnectionOptions = ConnectionOptions {
        flat_threshold: 0.15,
        cube_angle_deg: 30.0,
        choose_best: true,
    };
}

impl Default for ConnectionOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Whether one of the two templates fits the branch directions `dirs` (unit vectors): the
/// subdivided cube (orthogonal or aligned branches) or the orange slice (flat ones).
pub fn fits_template(dirs: &[DVec3], opts: &ConnectionOptions) -> bool {
    fit_cube(dirs, opts.cube_angle_deg.to_radians()).is_some()
        || best_plane(dirs).1 <= opts.flat_threshold
}

/// The applicable connections for a vertex with branch directions `dirs` (unit vectors, in
/// incident-edge order), in the paper's priority order. Never empty for `dirs.len() >= 1`.
pub fn candidates(dirs: &[DVec3], opts: &ConnectionOptions) -> Vec<Connection> {
    match dirs.len() {
        0 => return Vec::new(),
        1 => return vec![Connection::Cap],
        2 => {
            // A sharp bend (near a right angle) may be better as an elbow of a cube.
            let mut out = vec![Connection::Dihedron];
            if dirs[0].dot(dirs[1]) > -0.5 {
                out.extend(
                    fit_cube(dirs, opts.cube_angle_deg.to_radians())
                        .map(|c| Connection::Cube(Box::new(c))),
                );
            }
            return out;
        }
        _ => {}
    }
    let mut out = Vec::new();
    if let Some(c) = fit_cube(dirs, opts.cube_angle_deg.to_radians()) {
        out.push(Connection::Cube(Box::new(c)));
    }
    let (normal, flatness) = best_plane(dirs);
    let orange = || {
        orange_slice(dirs, normal).map(|surface| Connection::Surface {
            kind: ConnectionKind::OrangeSlice,
            surface: Box::new(surface),
        })
    };
    if flatness <= opts.flat_threshold {
        out.extend(orange());
    }
    if let Some(surface) = sphere_partition(dirs) {
        out.push(Connection::Surface {
            kind: ConnectionKind::SpherePartition,
            surface: Box::new(surface),
        });
    }
    if out.is_empty() {
        // Always valid: slices around the normal of the best plane.
        out.extend(orange());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn surfaces(dirs: &[DVec3]) -> Vec<ConnectionSurface> {
        candidates(dirs, &ConnectionOptions::DEFAULT)
            .into_iter()
            .filter_map(|c| match c {
                Connection::Surface { surface, .. } => Some(*surface),
                _ => None,
            })
            .collect()
    }

    fn y_junction(tilt_deg: f64) -> Vec<DVec3> {
        // A parent and two children at ±40° in the y-z plane, the children tilted out of it.
        let child = |a: f64| {
            let (a, t) = (a.to_radians(), tilt_deg.to_radians());
            DVec3::new(t.sin(), a.sin() * t.cos(), a.cos() * t.cos())
        };
        vec![-DVec3::Z, child(40.0), child(-40.0)]
    }

    /// Three coplanar branches: the orange slice and the sphere partition are the same
    /// partition (numbered differently), so the connection stage scores it once.
    #[test]
    fn coplanar_degree_three_gives_one_partition_twice() {
        let s = surfaces(&y_junction(0.0));
        assert_eq!(s.len(), 2);
        assert_ne!(s[0].quads, s[1].quads, "numbered differently");
        assert!(s[0].same_partition(&s[1], 1e-12));
        assert!(s[1].same_partition(&s[0], 1e-12));
    }

    /// Out of plane, both kinds still apply but their poles differ.
    #[test]
    fn tilted_degree_three_gives_two_partitions() {
        let s = surfaces(&y_junction(6.0));
        assert_eq!(s.len(), 2);
        assert!(!s[0].same_partition(&s[1], 1e-12));
    }

    /// Where each quad's corner cycle starts does not matter; its direction does.
    #[test]
    fn same_partition_ignores_the_start_of_each_cycle() {
        let s = &surfaces(&y_junction(0.0))[0];
        let mut turned = s.clone();
        for (i, q) in turned.quads.iter_mut().enumerate() {
            q.rotate_left(i % 4);
        }
        assert!(s.same_partition(&turned, 1e-12));
        let mut mirrored = s.clone();
        mirrored.quads[0].reverse();
        assert!(!s.same_partition(&mirrored, 1e-12));
    }
}
