//! The optimizer's corner energies one corner at a time: the reference the packed four-corner
//! forms in the parent module are tested against bit for bit (tests only; the optimizer runs
//! those forms).

use super::CornerMeasure;
use super::energy::{Energy, small_power};
use glam::DVec3;

/// Energy of one corner and its gradient with respect to the corner's 4 nodes (c, a, b, d):
/// the reference of [`corner_energies_x4`], which the optimizer runs.
pub(super) fn corner_energy(p: [DVec3; 4], energy: Energy) -> (f64, [DVec3; 4]) {
    match energy.measure {
        CornerMeasure::MeanRatio => mean_ratio_energy(p, energy.eps_rel, energy.power),
        CornerMeasure::InverseScaledJacobian => inverse_sj_energy(p, energy.eps_rel, energy.power),
    }
}

/// The mean-ratio corner energy (module documentation) and its gradient.
fn mean_ratio_energy(p: [DVec3; 4], eps_rel: f64, power: i32) -> (f64, [DVec3; 4]) {
    let Some(CornerTerms {
        edges: [e1, e2, e3],
        j,
        sq,
        s15,
        c,
        eps,
        root,
        chi,
    }) = corner_terms(p, eps_rel)
    else {
        return (f64::INFINITY, [DVec3::ZERO; 4]);
    };
    let dchi = 0.5 * (1.0 + j / root);
    let f = c * s15 / chi;
    // ∂f/∂e_i = c [3 √s e_i / χ − s^{3/2}/χ² (∂χ/∂J ∂J/∂e_i + ∂χ/∂ε ∂ε/∂e_i)], with
    // ∂ε/∂e_i = 3 ε_rel c √s e_i.
    let dchi_deps = if root > 0.0 { 0.5 * eps / root } else { 0.0 };
    let gj = [e2.cross(e3), e3.cross(e1), e1.cross(e2)];
    let ge = [e1, e2, e3];
    let mut g = [DVec3::ZERO; 4];
    for i in 0..3 {
        let dchi_de = gj[i] * dchi + ge[i] * (dchi_deps * 3.0 * eps_rel * c * sq);
        g[i + 1] = c * (3.0 * sq * ge[i] / chi - s15 / (chi * chi) * dchi_de);
    }
    powered(f, g, power)
}

/// The energy f^power and its gradient, from f and the gradient of f at nodes 1–3 (node 0's
/// is minus their sum: moving all four together changes nothing).
fn powered(f: f64, mut g: [DVec3; 4], power: i32) -> (f64, [DVec3; 4]) {
    g[0] = -(g[1] + g[2] + g[3]);
    let fp = small_power(f, power);
    let scale = power as f64 * small_power(f, power - 1);
    (fp, g.map(|x| x * scale))
}

/// The quantities of a corner's inverse scaled Jacobian that its value and its gradient
/// share.
struct InverseTerms {
    edges: [DVec3; 3],
    /// The squared edge lengths.
    l2: [f64; 3],
    /// |e₁||e₂||e₃|, from one root.
    lp: f64,
    j: f64,
    eps: f64,
    /// √(j² + ε²).
    root: f64,
    chi: f64,
}

/// The shared terms, or None when χ is not positive and finite or an edge is degenerate
/// (infinite energy).
fn inverse_terms(p: [DVec3; 4], eps_rel: f64) -> Option<InverseTerms> {
    let edges = [p[1] - p[0], p[2] - p[0], p[3] - p[0]];
    let l2 = edges.map(|x| x.length_squared());
    let lp = (l2[0] * l2[1] * l2[2]).sqrt();
    let j = edges[0].dot(edges[1].cross(edges[2]));
    let eps = eps_rel * lp;
    let root = (j * j + eps * eps).sqrt();
    let chi = 0.5 * (j + root);
    (chi > 0.0 && chi.is_finite() && lp > 0.0).then_some(InverseTerms {
        edges,
        l2,
        lp,
        j,
        eps,
        root,
        chi,
    })
}

/// The inverse of the corner's scaled Jacobian, regularized — f = |e₁||e₂||e₃| / χ(J, ε),
/// ε = ε_rel |e₁||e₂||e₃| — to the `power`, and its gradient. Blind to edge lengths, as the
/// scaled Jacobian is.
fn inverse_sj_energy(p: [DVec3; 4], eps_rel: f64, power: i32) -> (f64, [DVec3; 4]) {
    let Some(InverseTerms {
        edges: e,
        l2,
        lp,
        j,
        eps,
        root,
        chi,
    }) = inverse_terms(p, eps_rel)
    else {
        return (f64::INFINITY, [DVec3::ZERO; 4]);
    };
    let f = lp / chi;
    let dchi = 0.5 * (1.0 + j / root);
    let dchi_deps = if root > 0.0 { 0.5 * eps / root } else { 0.0 };
    let gj = [e[1].cross(e[2]), e[2].cross(e[0]), e[0].cross(e[1])];
    let mut g = [DVec3::ZERO; 4];
    for i in 0..3 {
        let dl = e[i] * (lp / l2[i]);
        let dchi_de = gj[i] * dchi + dl * (dchi_deps * eps_rel);
        g[i + 1] = dl / chi - dchi_de * (lp / (chi * chi));
    }
    powered(f, g, power)
}

/// The quantities of a corner's energy that its value and its gradient share.
struct CornerTerms {
    edges: [DVec3; 3],
    /// The corner's determinant.
    j: f64,
    /// √s and s^{3/2}, s the sum of the squared edge lengths.
    sq: f64,
    s15: f64,
    /// 1 / (3√3): s^{3/2}·c is the determinant of a cube corner with the same edges.
    c: f64,
    eps: f64,
    /// √(j² + ε²).
    root: f64,
    /// The regularized determinant χ = (j + √(j² + ε²)) / 2.
    chi: f64,
}

/// The shared terms of a corner, or None when χ is not positive and finite (infinite energy).
fn corner_terms(p: [DVec3; 4], eps_rel: f64) -> Option<CornerTerms> {
    let (e1, e2, e3) = (p[1] - p[0], p[2] - p[0], p[3] - p[0]);
    let s = e1.length_squared() + e2.length_squared() + e3.length_squared();
    let j = e1.dot(e2.cross(e3));
    let sq = s.sqrt();
    let s15 = s * sq;
    let c = 1.0 / (3.0 * 3f64.sqrt());
    // ε scales like a volume: (s/3)^{3/2}.
    let eps = eps_rel * s15 * c;
    let root = (j * j + eps * eps).sqrt();
    let chi = 0.5 * (j + root);
    (chi > 0.0 && chi.is_finite()).then_some(CornerTerms {
        edges: [e1, e2, e3],
        j,
        sq,
        s15,
        c,
        eps,
        root,
        chi,
    })
}

/// The value of [`corner_energy`] alone, from the same terms (so that a line search comparing
/// it with [`corner_energy`]'s value decides the same way), without the gradient: the
/// reference of [`corner_values_x4`].
pub(super) fn corner_value(p: [DVec3; 4], energy: Energy) -> f64 {
    match energy.measure {
        CornerMeasure::MeanRatio => match corner_terms(p, energy.eps_rel) {
            Some(t) => small_power(t.c * t.s15 / t.chi, energy.power),
            None => f64::INFINITY,
        },
        CornerMeasure::InverseScaledJacobian => match inverse_terms(p, energy.eps_rel) {
            Some(t) => small_power(t.lp / t.chi, energy.power),
            None => f64::INFINITY,
        },
    }
}
