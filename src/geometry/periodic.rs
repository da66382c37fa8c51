//! The periodic box: lateral periods `Lx`, `Ly`; open above, bounded below by
//! the floor (substrate) at `z = 0`. It owns the one wrap and the one minimum
//! image of pbfsim.
//!
//! Convention (one for every stage):
//! - **wrap**: a coordinate already in `[0, L)` is returned unchanged (no
//!   arithmetic, so in-range values keep their bits); any other finite value
//!   becomes `x − L·⌊x/L⌋`, and a result that rounds to `L` (a tiny negative
//!   `x`) is set to `0`, so the result is always in `[0, L)`. The shift
//!   `−L·⌊x/L⌋` itself is [`period_shift`]; the ray tracer, which must move a
//!   remembered sphere image by the same whole periods as the ray, wraps with
//!   it uncorrected ([`PeriodicBox::wrap_with_shift`]; its grid traversal
//!   accepts a coordinate on the boundary).
//! - **minimum image** of a difference `d` of two wrapped coordinates
//!   (`|d| < L`): `d − L` if `d > L/2`, `d + L` if `d < −L/2`, else `d`;
//!   so the result is in `[−L/2, L/2]` and `d = ±L/2` is kept as it is.

use serde::{Deserialize, Serialize};

use super::Vec3;

/// Height of the floor (substrate) plane, m.
pub const FLOOR_Z_M: f64 = 0.0;

/// Lateral periods of a bed's box (m), periodic in x and y.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PeriodicBox {
    /// Period along x (m).
    pub box_x_m: f64,
    /// Period along y (m).
    pub box_y_m: f64,
}

/// The whole-period shift `−L·⌊x/L⌋` that carries `x` into the box: `0` for
/// `x` already in `[0, L)`. `x + shift` is the wrap of the module convention
/// before its boundary correction (it can round to `L`, or to just below 0);
/// a caller that must move other points by the same whole number of periods
/// (the ray tracer's excluded sphere image) uses the shift itself.
#[inline(always)]
pub fn period_shift(x: f64, l: f64) -> f64 {
    if x >= 0.0 && x < l { 0.0 } else { -(x / l).floor() * l }
}

/// Wraps one coordinate into `[0, l)` (see the module convention).
#[inline(always)]
pub fn wrap_coord(x: f64, l: f64) -> f64 {
    if x >= 0.0 && x < l {
        return x;
    }
    // x + (−⌊x/L⌋·L) is bit for bit x − L·⌊x/L⌋ (negation is exact).
    let mut w = x + period_shift(x, l);
    if w < 0.0 {
        // x just below a multiple of L whose quotient rounded up.
        w += l;
    }
    if w >= l { 0.0 } else { w }
}

/// Minimum image of one coordinate difference `d` (`|d| < l`) in period `l`.
#[inline(always)]
pub fn min_image_coord(d: f64, l: f64) -> f64 {
    if d > 0.5 * l {
        d - l
    } else if d < -0.5 * l {
        d + l
    } else {
        d
    }
}

impl PeriodicBox {
    #[inline(always)]
    pub const fn new(box_x_m: f64, box_y_m: f64) -> Self {
        Self { box_x_m, box_y_m }
    }

    /// The periods as an array `[Lx, Ly]`.
    #[inline(always)]
    pub const fn lengths_m(&self) -> [f64; 2] {
        [self.box_x_m, self.box_y_m]
    }

    /// Smaller of the two periods (m).
    #[inline(always)]
    pub fn min_period_m(&self) -> f64 {
        self.box_x_m.min(self.box_y_m)
    }

    /// Floor area `Lx · Ly` (m²).
    #[inline(always)]
    pub fn area_m2(&self) -> f64 {
        self.box_x_m * self.box_y_m
    }

    /// True when both periods are finite and positive.
    pub fn is_valid(&self) -> bool {
        self.box_x_m.is_finite() && self.box_x_m > 0.0 && self.box_y_m.is_finite() && self.box_y_m > 0.0
    }

    /// True when `x, y` lie in `[0, Lx) × [0, Ly)`.
    #[inline(always)]
    pub fn contains_lateral(&self, p: Vec3) -> bool {
        (0.0..self.box_x_m).contains(&p.x) && (0.0..self.box_y_m).contains(&p.y)
    }

    /// `p` with x and y wrapped into the box; z unchanged.
    #[inline(always)]
    pub fn wrap(&self, p: Vec3) -> Vec3 {
        Vec3::new(wrap_coord(p.x, self.box_x_m), wrap_coord(p.y, self.box_y_m), p.z)
    }

    /// Wraps `p` laterally by whole periods, without the boundary correction
    /// of [`PeriodicBox::wrap`], and returns the shift added (see
    /// [`period_shift`]): an in-range coordinate is left untouched (shift 0),
    /// any other gets `x + period_shift(x)`.
    #[inline(always)]
    pub fn wrap_with_shift(&self, p: &mut Vec3) -> Vec3 {
        let mut shift = Vec3::ZERO;
        if !(p.x >= 0.0 && p.x < self.box_x_m) {
            shift.x = period_shift(p.x, self.box_x_m);
            p.x += shift.x;
        }
        if !(p.y >= 0.0 && p.y < self.box_y_m) {
            shift.y = period_shift(p.y, self.box_y_m);
            p.y += shift.y;
        }
        shift
    }

    /// Minimum image of a separation `d = a − b` of two wrapped points.
    #[inline(always)]
    pub fn min_image(&self, d: Vec3) -> Vec3 {
        Vec3::new(min_image_coord(d.x, self.box_x_m), min_image_coord(d.y, self.box_y_m), d.z)
    }

    /// Minimum-image separation `a − b`.
    #[inline(always)]
    pub fn separation(&self, a: Vec3, b: Vec3) -> Vec3 {
        self.min_image(a - b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_puts_every_coordinate_in_the_box_and_keeps_in_range_bits() {
        let l = 6e-4;
        for x in [0.0, 1e-9, 5.999e-4, 3e-4] {
            assert_eq!(wrap_coord(x, l).to_bits(), x.to_bits());
        }
        assert_eq!(wrap_coord(l, l), 0.0);
        assert_eq!(wrap_coord(-1e-4, l), -1e-4 + l);
        assert_eq!(wrap_coord(7e-4, l), 7e-4 - l);
        assert!((wrap_coord(-5.0 * l - 1e-5, l) - (l - 1e-5)).abs() < 1e-15);
        // A tiny negative value whose x + L rounds to L lands on 0, not on L.
        assert_eq!(wrap_coord(-1e-30, l), 0.0);
        for k in 0..1000 {
            let x = (k as f64 - 500.0) * 1.37e-5;
            let w = wrap_coord(x, l);
            assert!((0.0..l).contains(&w), "{x} → {w}");
        }
    }

    #[test]
    fn wrap_with_shift_moves_by_whole_periods() {
        let b = PeriodicBox::new(6e-4, 5e-4);
        let mut p = Vec3::new(-1e-4, 1.2e-3, 3.0);
        let s = b.wrap_with_shift(&mut p);
        assert_eq!(s, Vec3::new(6e-4, -1e-3, 0.0));
        assert_eq!(p, Vec3::new(-1e-4 + 6e-4, 1.2e-3 - 1e-3, 3.0));
        // Away from the boundary rounding it agrees with the corrected wrap.
        assert_eq!(p, b.wrap(Vec3::new(-1e-4, 1.2e-3, 3.0)));
        let mut q = Vec3::new(1e-4, 2e-4, -1.0);
        assert_eq!(b.wrap_with_shift(&mut q), Vec3::ZERO);
        assert_eq!(q, Vec3::new(1e-4, 2e-4, -1.0));
    }

    #[test]
    fn minimum_image_across_the_boundary() {
        let b = PeriodicBox::new(1.0, 2.0);
        // Two points 0.1 apart across x = 0 and 0.2 apart across y = 0.
        let (p, q) = (Vec3::new(0.05, 1.9, 0.3), Vec3::new(0.95, 0.1, 0.1));
        let d = b.separation(p, q);
        assert!((d.x - 0.1).abs() < 1e-12 && (d.y + 0.2).abs() < 1e-12 && (d.z - 0.2).abs() < 1e-12, "{d:?}");
        // Antisymmetric, and never longer than half a period.
        let e = b.separation(q, p);
        assert!((d + e).norm() < 1e-12);
        assert_eq!(min_image_coord(0.5, 1.0), 0.5);
        assert_eq!(min_image_coord(-0.5, 1.0), -0.5);
        assert_eq!(min_image_coord(0.7, 1.0), 0.7 - 1.0);
    }
}
