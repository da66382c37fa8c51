//! The one 3-vector of pbfsim: plain `Copy` data, no SIMD tricks, so every
//! operation is a fixed sequence of IEEE operations (bit-reproducible).

use std::ops::{Add, AddAssign, Div, Index, Mul, MulAssign, Neg, Sub, SubAssign};

use serde::{Deserialize, Serialize};

/// Cartesian 3-vector; the unit is carried by the variable name.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vec3 {
    pub const ZERO: Vec3 = Vec3 { x: 0.0, y: 0.0, z: 0.0 };
    /// Unit vector along +z (the outward normal of the floor).
    pub const Z: Vec3 = Vec3 { x: 0.0, y: 0.0, z: 1.0 };

    #[inline(always)]
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
    #[inline(always)]
    pub const fn from_array(a: [f64; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }
    #[inline(always)]
    pub const fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    /// `x·o.x + y·o.y + z·o.z`, summed left to right.
    #[inline(always)]
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        Self::new(self.y * o.z - self.z * o.y, self.z * o.x - self.x * o.z, self.x * o.y - self.y * o.x)
    }
    #[inline(always)]
    pub fn norm2(self) -> f64 {
        self.dot(self)
    }
    #[inline(always)]
    pub fn norm(self) -> f64 {
        self.norm2().sqrt()
    }
    /// `self · (1/|self|)`: one reciprocal, then three multiplications (one
    /// rounding per component more than [`Vec3::normalized_div`]; the form of
    /// the sintering mechanics).
    #[inline(always)]
    pub fn normalized(self) -> Self {
        self * (1.0 / self.norm())
    }
    /// `self / |self|`, each component divided by the length (correctly
    /// rounded per component; the form of the ray tracer's kernels, whose
    /// outputs depend on these exact bits).
    #[inline(always)]
    pub fn normalized_div(self) -> Self {
        self / self.norm()
    }
    /// `a·x + self` (the ray-marching update `p + t d`), componentwise `a * x + y`.
    #[inline(always)]
    pub fn axpy(self, a: f64, x: Self) -> Self {
        Self::new(a * x.x + self.x, a * x.y + self.y, a * x.z + self.z)
    }
    #[inline(always)]
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl From<[f64; 3]> for Vec3 {
    #[inline(always)]
    fn from(a: [f64; 3]) -> Self {
        Self::from_array(a)
    }
}
impl From<Vec3> for [f64; 3] {
    #[inline(always)]
    fn from(v: Vec3) -> Self {
        v.to_array()
    }
}
impl Index<usize> for Vec3 {
    type Output = f64;
    #[inline(always)]
    fn index(&self, k: usize) -> &f64 {
        match k {
            0 => &self.x,
            1 => &self.y,
            2 => &self.z,
            _ => panic!("Vec3 index {k} out of range 0..3"),
        }
    }
}
impl Add for Vec3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl Sub for Vec3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl Neg for Vec3 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}
impl Mul<f64> for Vec3 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: f64) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}
impl Mul<Vec3> for f64 {
    type Output = Vec3;
    #[inline(always)]
    fn mul(self, v: Vec3) -> Vec3 {
        Vec3::new(self * v.x, self * v.y, self * v.z)
    }
}
impl Div<f64> for Vec3 {
    type Output = Self;
    #[inline(always)]
    fn div(self, s: f64) -> Self {
        Self::new(self.x / s, self.y / s, self.z / s)
    }
}
impl AddAssign for Vec3 {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl SubAssign for Vec3 {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
impl MulAssign<f64> for Vec3 {
    #[inline(always)]
    fn mul_assign(&mut self, s: f64) {
        *self = *self * s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_follow_their_definitions() {
        let (a, b) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(-2.0, 0.5, 4.0));
        assert_eq!(a.dot(b), -2.0 + 1.0 + 12.0);
        // a × b is perpendicular to both and |a × b|² = |a|²|b|² − (a·b)² (Lagrange).
        let c = a.cross(b);
        assert_eq!(c.dot(a), 0.0);
        assert_eq!(c.dot(b), 0.0);
        assert_eq!(c.norm2(), a.norm2() * b.norm2() - a.dot(b) * a.dot(b));
        assert_eq!(Vec3::new(3.0, 4.0, 0.0).norm(), 5.0);
        assert_eq!(Vec3::new(0.0, 0.0, 2.0).normalized(), Vec3::Z);
        // The dividing form is the componentwise division by the length.
        let v = Vec3::new(0.3, -0.5, 0.81);
        let l = (0.3f64 * 0.3 + 0.5 * 0.5 + 0.81 * 0.81).sqrt();
        assert_eq!(v.normalized_div().to_array(), [0.3 / l, -0.5 / l, 0.81 / l]);
        assert_eq!(a.axpy(2.0, b), Vec3::new(-3.0, 3.0, 11.0));
        assert_eq!((a[0], a[1], a[2]), (1.0, 2.0, 3.0));
        assert_eq!(Vec3::from([1.0, 2.0, 3.0]), a);
        assert!(!Vec3::new(f64::NAN, 0.0, 0.0).is_finite());
    }
}
