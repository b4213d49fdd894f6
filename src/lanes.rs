//! Four lanes of `f64` and of 3-vectors: plain per-lane arithmetic that the compiler turns
//! into packed instructions. Each lane performs the operations of the scalar code it mirrors
//! (the vector products in the order `glam` computes them), so a lane's result is that
//! code's, bit for bit.

use glam::DVec3;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Four lanes of `f64`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(align(32))]
pub(crate) struct F64x4(pub(crate) [f64; 4]);

impl F64x4 {
    pub(crate) fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        F64x4(std::array::from_fn(|i| f(self.0[i], other.0[i])))
    }
    pub(crate) fn each(self, f: impl Fn(f64) -> f64) -> Self {
        F64x4(self.0.map(f))
    }
    pub(crate) fn splat(x: f64) -> Self {
        F64x4([x; 4])
    }

    pub(crate) fn sqrt(self) -> Self {
        self.each(f64::sqrt)
    }
    pub(crate) fn abs(self) -> Self {
        self.each(f64::abs)
    }
    /// The smaller value (NaN lanes are masked out by the caller).
    pub(crate) fn min(self, other: Self) -> Self {
        self.zip(other, |a, b| if a < b { a } else { b })
    }
    pub(crate) fn max(self, other: Self) -> Self {
        self.zip(other, |a, b| if a > b { a } else { b })
    }
    /// `yes` in the lanes where `self > bound` holds (false for NaN), `no` elsewhere.
    pub(crate) fn select_gt(self, bound: Self, yes: Self, no: Self) -> Self {
        F64x4(std::array::from_fn(|i| {
            if self.0[i] > bound.0[i] {
                yes.0[i]
            } else {
                no.0[i]
            }
        }))
    }
    pub(crate) fn with_sign_of(self, sign: Self) -> Self {
        self.zip(sign, f64::copysign)
    }
}

impl Add for F64x4 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        self.zip(o, |a, b| a + b)
    }
}
impl Sub for F64x4 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        self.zip(o, |a, b| a - b)
    }
}
impl Mul for F64x4 {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        self.zip(o, |a, b| a * b)
    }
}
impl Div for F64x4 {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        self.zip(o, |a, b| a / b)
    }
}
impl Neg for F64x4 {
    type Output = Self;
    fn neg(self) -> Self {
        self.each(|a| -a)
    }
}

/// A 3-vector of lanes.
#[derive(Clone, Copy)]
pub(crate) struct Vec3 {
    pub(crate) x: F64x4,
    pub(crate) y: F64x4,
    pub(crate) z: F64x4,
}

impl Vec3 {
    #[inline]
    pub(crate) fn sub(self, o: Self) -> Self {
        Vec3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
    #[inline]
    pub(crate) fn add(self, o: Self) -> Self {
        Vec3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
    #[inline]
    pub(crate) fn scale(self, s: F64x4) -> Self {
        Vec3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
    /// Each component divided by the lanes of `s`.
    #[inline]
    pub(crate) fn div(self, s: F64x4) -> Self {
        Vec3 {
            x: self.x / s,
            y: self.y / s,
            z: self.z / s,
        }
    }
    #[inline]
    pub(crate) fn neg(self) -> Self {
        Vec3 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
    /// The vector of lane `i`.
    #[inline]
    pub(crate) fn lane(self, i: usize) -> DVec3 {
        DVec3::new(self.x.0[i], self.y.0[i], self.z.0[i])
    }
    #[inline]
    pub(crate) fn dot(self, o: Self) -> F64x4 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline]
    pub(crate) fn cross(self, o: Self) -> Self {
        Vec3 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
}

/// Four 3-vectors as one vector of lanes (inlined like the lane methods: called out of line,
/// it was not compiled for AVX2 with the mesh-wide pass, which then ran 60 % longer).
#[inline]
pub(crate) fn gather(p: [DVec3; 4]) -> Vec3 {
    Vec3 {
        x: F64x4(p.map(|p| p.x)),
        y: F64x4(p.map(|p| p.y)),
        z: F64x4(p.map(|p| p.z)),
    }
}
