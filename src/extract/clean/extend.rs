//! Extension of the extremities to the surface: a march along the tube the contraction left
//! short, then a last straight step to a flat end or a rounded tip's centre.

use super::{Work, climb, depth};
use crate::extract::query::SurfaceQuery;
use glam::DVec3;

impl Work {
    /// For each edge none of whose ends is `own` (indexed by node; nodes past its end are
    /// not): the distance from `p` to it and its radius there (interpolated along it: the
    /// extraction's edges can be many radii long, so the nodes' balls alone leave gaps).
    pub(super) fn other_tubes<'a>(
        &'a self,
        p: DVec3,
        own: &'a [bool],
    ) -> impl Iterator<Item = (f64, f64)> + 'a {
        let foreign = move |v: u32| !own.get(v as usize).copied().unwrap_or(false);
        self.alive_vertices()
            .filter(move |&a| foreign(a))
            .flat_map(move |a| {
                // Each edge once, from its smaller end.
                self.adj[a as usize]
                    .iter()
                    .filter(move |&&b| b > a && foreign(b))
                    .map(move |&b| {
                        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
                        let ab = pb - pa;
                        let t = ((p - pa).dot(ab) / ab.length_squared().max(f64::MIN_POSITIVE))
                            .clamp(0.0, 1.0);
                        let r = self.radius[a as usize] * (1.0 - t) + self.radius[b as usize] * t;
                        (p.distance(pa + ab * t), r)
                    })
            })
    }

    /// Whether the ball of radius `ball` around `p` meets the tube of an edge none of whose
    /// ends is `own`.
    fn ball_meets_others(&self, p: DVec3, ball: f64, own: &[bool]) -> bool {
        self.other_tubes(p, own).any(|(d, r)| d < r + ball)
    }

    /// The smallest distance from `p` to an edge none of whose ends is `own`, in units of
    /// that edge's radius: below 1, `p` lies inside its tube.
    fn depth_in_others(&self, p: DVec3, own: &[bool]) -> f64 {
        self.other_tubes(p, own)
            .map(|(d, r)| d / r)
            .fold(f64::INFINITY, f64::min)
    }
}

/// Radius (× the extremity's) of the ring of rays that tells a flat end from a rounded one.
const PROBE_RING: f64 = 0.7;

/// How far inside a flat end (× the radius) an extremity extended to it stays.
const END_MARGIN: f64 = 0.05;

/// A ray across [`extend`]'s march longer than this × the node's depth leaves its tube.
const MARCH_SECTION: f64 = 3.0;

/// A surface point within this × another branch's radius of its curve is on that branch's
/// wall: a march stops where its section reaches one.
const MARCH_SHARE: f64 = 1.25;

/// Most nodes [`extend`] marches into a tube beyond an extremity.
const MARCH_STEPS: usize = 64;

/// [`extend`] marches on while the tube ahead is longer than this × the radius.
const MARCH_AHEAD: f64 = 2.0;

/// [`extend`] stops marching where its direction would turn by more than this (cosine: 60°).
const MARCH_TURN_COS: f64 = 0.5;

/// `dir` if the ray from `p` along it meets the surface no nearer than `free`, else the
/// direction within 40° of `dir` whose ray is the longest, if that one is free that far.
fn free_direction(query: &SurfaceQuery, p: DVec3, dir: DVec3, free: f64) -> Option<DVec3> {
    let length = |d: DVec3| query.ray_hit(p, d).unwrap_or(0.0);
    if length(dir) >= free {
        return Some(dir);
    }
    let (best, longest) = [20.0_f64, 40.0]
        .iter()
        .flat_map(|&tilt| {
            let (s, c) = tilt.to_radians().sin_cos();
            ring(dir).map(move |across| dir * c + across * s)
        })
        .map(|d| (d, length(d)))
        .fold((dir, 0.0), |b, c| if c.1 > b.1 { c } else { b });
    (longest >= free).then_some(best)
}

/// Extends each extremity up to the surface: first along its tube, then straight to the end.
/// Returns how many extremities moved.
///
/// The contraction leaves the curve of a thin limb short of the limb's end (vessel's tips
/// 4–17 radii beyond the curve's extremity), often off-centre and pointing into the wall.
/// So the extremity first moves to the ridge of its section, then marches one ball radius
/// at a time into the tube ahead of it, each new node recentred in its normal plane, while
/// the tube ahead is longer than [`MARCH_AHEAD`] radii. It stops where the march would turn
/// sharply or back, leave the surface, reach another branch's tube, or where the section
/// round the new node is no tube of its own (a ray across longer than [`MARCH_SECTION`]
/// depths, after the first step, or the surface there on another branch's wall). An
/// extremity that does not march keeps its place.
pub(super) fn extend(g: &mut Work, query: &SurfaceQuery, from: u32) -> usize {
    let leaves: Vec<u32> = g
        .alive_vertices()
        .filter(|&v| v >= from && g.deg(v) == 1)
        .collect();
    let mut added = 0;
    for l in leaves {
        let r = g.radius[l as usize];
        // Direction over about one radius of curve, so that node noise does not steer it.
        let (mut prev, mut cur) = (l, g.adj[l as usize][0]);
        let mut back;
        loop {
            back = g.pos[cur as usize];
            if g.pos[l as usize].distance(back) >= r || g.deg(cur) != 2 {
                break;
            }
            let Some(next) = g.adj[cur as usize].iter().copied().find(|&w| w != prev) else {
                break;
            };
            (prev, cur) = (cur, next);
        }
        let Some((end, dir)) = march(g, query, l, back) else {
            continue;
        };
        let end = reach_end(g, query, end, dir);
        if end != l {
            added += 1;
        }
    }
    added
}

/// Marches from extremity `l`, whose curve comes from `back`, into the tube ahead (see
/// [`extend`]). Returns the last node and the direction there; `None` if the curve has no
/// direction at `l`.
fn march(g: &mut Work, query: &SurfaceQuery, l: u32, back: DVec3) -> Option<(u32, DVec3)> {
    let leaf = g.pos[l as usize];
    let leaf_dir = (leaf - back).try_normalize()?;
    // The extremity's own limb, up to its junction, and the nodes the march adds: a mask, as
    // every step tests each edge of the curve against it.
    let mut own = vec![false; g.pos.len()];
    for v in g.walk(l, g.adj[l as usize][0]).0 {
        own[v as usize] = true;
    }
    // The march starts from the ridge; an extremity that does not march stays where it is
    // (on a flat end the ridge is ill-defined).
    let mut r = g.radius[l as usize];
    let centred = climb(query, leaf, leaf_dir, r, r);
    g.pos[l as usize] = centred;
    let (mut end, mut dir) = (l, (centred - back).normalize_or(leaf_dir));
    let first_dir = dir;
    for _ in 0..MARCH_STEPS {
        let p = g.pos[end as usize];
        // Steps follow the ball the node is the centre of: the node's radius may be floored
        // by its neighbour's, and a tube narrows towards a tip.
        let ball = depth(query, p).0.min(r);
        if ball <= 0.0 {
            break;
        }
        // Where the tube bends, the wall ahead is near: the march turns towards the longest
        // free ray within a cone.
        let Some(ahead) = free_direction(query, p, dir, MARCH_AHEAD * ball) else {
            break;
        };
        let q = climb(query, p + ahead * ball, ahead, ball, ball);
        let (depth_q, _) = depth(query, q);
        let Some(next_dir) = (q - p).try_normalize() else {
            break;
        };
        let foreign_ball = g.ball_meets_others(q, depth_q, &own);
        // The first step may leave a bulb (vessel's tips): its section is not judged wide.
        let own_tube = own_tube(g, query, q, next_dir, depth_q, &own, end == l);
        // No U-turn: the march would run back along its own limb.
        let turned_back = next_dir.dot(first_dir) < 0.0;
        if depth_q <= 0.0
            || next_dir.dot(dir) < MARCH_TURN_COS
            || foreign_ball
            || turned_back
            || !own_tube
        {
            break;
        }
        end = g.add(end, q, depth_q.max(0.5 * r));
        own.resize(g.pos.len(), false);
        own[end as usize] = true;
        (dir, r) = (next_dir, g.radius[end as usize]);
    }
    if end == l {
        g.pos[l as usize] = leaf;
        dir = leaf_dir;
    }
    Some((end, dir))
}

/// Whether the section through `q` across `dir` is a tube of the march's own: it lies within
/// [`MARCH_SECTION`] × `depth` of `q` (on a slab like fertility's base the rays along the
/// slab run far, and a march there crosses the other limbs' tubes; `wide_allowed` skips
/// this), and none of it is another branch's wall (else two tubes would both be fitted onto
/// it).
fn own_tube(
    g: &Work,
    query: &SurfaceQuery,
    q: DVec3,
    dir: DVec3,
    depth: f64,
    own: &[bool],
    wide_allowed: bool,
) -> bool {
    let (mut wide, mut shared) = (0, false);
    for across in ring(dir) {
        match query.ray_hit(q, across) {
            Some(t) if t <= MARCH_SECTION * depth => {
                shared |= g.depth_in_others(q + across * t, own) < MARCH_SHARE;
            }
            _ => wide += 1,
        }
    }
    !shared && (wide_allowed || wide == 0)
}

/// Eight unit directions across `dir`, 45° apart.
pub(super) fn ring(dir: DVec3) -> impl Iterator<Item = DVec3> {
    let (u, w) = dir.any_orthonormal_pair();
    (0..8).map(move |k| {
        let a = k as f64 * std::f64::consts::FRAC_PI_4;
        u * a.cos() + w * a.sin()
    })
}

/// Extends the curve from `end` straight along `dir` to the surface: to a flat end, or to
/// the centre of a rounded tip. Returns the new extremity (`end` if none was added).
fn reach_end(g: &mut Work, query: &SurfaceQuery, end: u32, dir: DVec3) -> u32 {
    let (p, r) = (g.pos[end as usize], g.radius[end as usize]);
    let Some(t) = query.ray_hit(p, dir) else {
        return end;
    };
    // The mesh's cap is a disc of the extremity's radius across the end. Its rim cannot follow
    // the surface down to a flat end (a base: the rim already touches the wall), so there the
    // new extremity goes to the end itself; a rounded tip the cap follows (fit_caps), so there
    // it stays at the tip's centre, one radius short. How flat the end is: rays parallel to
    // the axis from a ring of 0.7 radius meet a flat end as far out as the axis ray, a
    // hemisphere (1 − √(1 − 0.7²))·r ≈ 0.29 r nearer, wherever along the axis they start.
    let ring_hit = ring(dir)
        .map(|across| {
            query
                .ray_hit(p + across * (PROBE_RING * r), dir)
                .unwrap_or(0.0)
        })
        .fold(f64::INFINITY, f64::min);
    let hemisphere = (1.0 - PROBE_RING * PROBE_RING).sqrt();
    let shortfall = (t - ring_hit) / ((1.0 - hemisphere) * r);
    let flatness = (1.0 - shortfall).clamp(0.0, 1.0);
    let reach = (t - r + flatness * r).min(t - END_MARGIN * r);
    if reach < 0.25 * r {
        return end;
    }
    // Its radius is copied: the measured one shrinks towards the tip.
    g.add(end, p + dir * reach, r)
}
