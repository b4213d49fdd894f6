//! The fit stage: the target boundary the mesh must follow, behind one interface
//! ([`Target`]: closest point and normal), and the projection of the mesh boundary onto it.
//!
//! Without a surface, the target is the tube implied by the skeleton ([`TubeTarget`]): the
//! smooth union of the round cones of its edges. With one, the target is the triangle surface
//! ([`SurfaceTarget`]); [`boundary_distance`] measures how far a mesh boundary is from it.

mod crease;
mod distance;
mod surface;
mod tube;

pub use crease::{CREASE_ANGLE_DEG, Creases};
pub(crate) use distance::bilinear;
pub use distance::{SurfaceDistance, boundary_distance, boundary_distance_to, boundary_trimesh};
pub use surface::{SurfaceProjection, SurfaceTarget};
pub use tube::TubeTarget;

use glam::DVec3;

/// A target boundary surface.
pub trait Target: Sync {
    /// The closest point of the surface to `p`, and the unit outward normal there.
    fn closest(&self, p: DVec3) -> (DVec3, DVec3);
    /// The closest point alone: what [`Target::closest`] gives, for targets whose normal
    /// costs a query of its own (the optimizer projects every trial point).
    fn closest_point(&self, p: DVec3) -> DVec3 {
        self.closest(p).0
    }
    /// The unit outward normal at (or near) a point of the surface.
    fn normal(&self, p: DVec3) -> DVec3 {
        self.closest(p).1
    }
    /// [`Target::closest_point`] for a caller that expects the surface within `hint` of `p`
    /// (a vertex on it, moved by `hint`): the same point, found sooner by a search that
    /// prunes at the hint, or by the full search when the hint was wrong.
    fn closest_point_near(&self, p: DVec3, _hint: f64) -> DVec3 {
        self.closest_point(p)
    }
    /// [`Target::normal`], with a hint as in [`Target::closest_point_near`].
    fn normal_near(&self, p: DVec3, _hint: f64) -> DVec3 {
        self.normal(p)
    }
    /// Points spread over the surface, each with the area it stands for: the fit pulls the
    /// wall towards the parts of the surface that no wall vertex is near (see
    /// `optimize::fit_boundary`). Empty (the default) when the target has none to offer.
    fn coverage_samples(&self) -> &[(DVec3, f64)] {
        &[]
    }
    /// The target's sharp creases, where it has any ([`Creases`]): the optimizer holds the
    /// sliding vertices that lie on one. `None` (the default) for a smooth target.
    fn creases(&self) -> Option<&Creases> {
        None
    }
    /// Signed distance to the surface (negative inside), where defined.
    fn signed_distance(&self, p: DVec3) -> f64 {
        let (q, n) = self.closest(p);
        (p - q).dot(n)
    }
}
