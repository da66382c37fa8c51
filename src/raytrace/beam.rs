//! The Gaussian beam: scan positions and ray start points.
//!
//! A TEM₀₀ beam of `1/e²` intensity radius `w` has the transverse intensity
//! `I(ρ) ∝ exp(−2ρ²/w²)`, i.e. a normal distribution with `σ = w/2` along each
//! transverse axis (Siegman, *Lasers*, 1986, §17.1). The beam is collimated
//! (the bed depth is far below the Rayleigh length of a CO2 spot of ~0.1 mm),
//! so every ray has the axis direction. A ray is sampled on the transverse
//! plane through the point where the axis meets the top plane of the bed and
//! moved along the axis onto that plane; at oblique incidence the footprint is
//! thus stretched by `1/cosθ`, as it should.

use super::TraceParams;
use crate::geometry::Vec3;
use crate::rng::Rng;

/// Scan spacing used when [`TraceParams::scan_spacing_m`] is unset, as a
/// multiple of the beam radius `w` (see [`default_scan_spacing_m`]).
pub const DEFAULT_SCAN_SPACING_PER_BEAM_RADIUS: f64 = 0.25;

/// The scan spacing used when none is given: [`DEFAULT_SCAN_SPACING_PER_BEAM_RADIUS`]
/// times the beam radius `beam_radius_m`, in metres.
pub fn default_scan_spacing_m(beam_radius_m: f64) -> f64 {
    DEFAULT_SCAN_SPACING_PER_BEAM_RADIUS * beam_radius_m
}

/// The largest distance between successive positions of the scan of `p`, in metres:
/// `scan_spacing_m`, or [`default_scan_spacing_m`] when it is unset.
pub fn scan_spacing_m(p: &TraceParams) -> f64 {
    p.scan_spacing_m.unwrap_or_else(|| default_scan_spacing_m(p.beam_radius_m))
}

/// Number of positions of the scan: `⌈|end − start| / spacing⌉ + 1`, with the
/// spacing of [`scan_spacing_m`].
pub(crate) fn position_count(p: &TraceParams) -> usize {
    let dx = p.scan_end_m[0] - p.scan_start_m[0];
    let dy = p.scan_end_m[1] - p.scan_start_m[1];
    let len = (dx * dx + dy * dy).sqrt();
    let spacing = scan_spacing_m(p);
    if len.is_nan() || len <= 0.0 || spacing.is_nan() || spacing <= 0.0 {
        return 1;
    }
    let steps = (len / spacing).ceil();
    if steps.is_finite() && steps < 1e9 { steps as usize + 1 } else { usize::MAX }
}

/// Beam positions `(x, y)` [m], equally spaced from `scan_start_m` to
/// `scan_end_m` with a spacing of at most [`scan_spacing_m`].
pub fn scan_positions(p: &TraceParams) -> Vec<[f64; 2]> {
    let n = position_count(p);
    if n <= 1 {
        return vec![p.scan_start_m];
    }
    let last = (n - 1) as f64;
    (0..n)
        .map(|k| {
            let f = k as f64 / last;
            [
                p.scan_start_m[0] + f * (p.scan_end_m[0] - p.scan_start_m[0]),
                p.scan_start_m[1] + f * (p.scan_end_m[1] - p.scan_start_m[1]),
            ]
        })
        .collect()
}

/// Samples ray start points and the common direction of a collimated Gaussian beam.
#[derive(Clone, Copy, Debug)]
pub(crate) struct GaussianBeam {
    /// Unit propagation direction (downward, `d_z < 0`).
    pub dir: Vec3,
    e1: Vec3,
    e2: Vec3,
    sigma_m: f64,
    /// Height of the start plane [m].
    z_plane_m: f64,
}

impl GaussianBeam {
    pub fn new(p: &TraceParams, z_plane_m: f64) -> Self {
        let (st, ct) = (libm::sin(p.incidence_angle_rad), libm::cos(p.incidence_angle_rad));
        let (sp, cp) = (libm::sin(p.incidence_azimuth_rad), libm::cos(p.incidence_azimuth_rad));
        let dir = Vec3::new(st * cp, st * sp, -ct);
        // e2 is horizontal and perpendicular to the plane of incidence; e1 = e2 × dir.
        let e2 = Vec3::new(-sp, cp, 0.0);
        let e1 = e2.cross(dir);
        Self { dir, e1, e2, sigma_m: 0.5 * p.beam_radius_m, z_plane_m }
    }

    /// Start point on the top plane of a ray of the beam centred at `xy`.
    /// Draws two normal deviates from `rng`.
    #[inline]
    pub fn start(&self, xy: [f64; 2], rng: &mut Rng) -> Vec3 {
        let a = self.sigma_m * rng.normal();
        let b = self.sigma_m * rng.normal();
        let (e1, e2, dir) = (self.e1, self.e2, self.dir);
        let q = Vec3::new(xy[0] + a * e1.x + b * e2.x, xy[1] + a * e1.y + b * e2.y, self.z_plane_m + a * e1.z + b * e2.z);
        let t = (self.z_plane_m - q.z) / dir.z;
        Vec3::new(q.x + t * dir.x, q.y + t * dir.y, self.z_plane_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng;

    #[test]
    fn positions_cover_the_line_with_at_most_the_spacing() {
        let p = TraceParams {
            scan_start_m: [0.0, 0.0],
            scan_end_m: [1e-3, 0.0],
            beam_radius_m: 100e-6,
            ..Default::default()
        };
        let pos = scan_positions(&p);
        // The default spacing applies; 1 mm is a whole number of steps of it.
        let spacing = DEFAULT_SCAN_SPACING_PER_BEAM_RADIUS * 100e-6;
        assert_eq!(scan_spacing_m(&p), spacing);
        let steps = (1e-3 / spacing).round() as usize;
        assert_eq!(pos.len(), steps + 1);
        assert_eq!(pos[0], [0.0, 0.0]);
        assert!((pos[steps][0] - 1e-3).abs() < 1e-18);
        for w in pos.windows(2) {
            assert!(w[1][0] - w[0][0] <= spacing * (1.0 + 1e-12));
            assert!(w[1][0] - w[0][0] >= spacing * (1.0 - 1e-9));
        }
        // A spacing that does not divide the line: positions are closer than it.
        let q = TraceParams { scan_spacing_m: Some(0.3e-3), ..p };
        assert_eq!(scan_positions(&q).len(), 5); // ⌈1 / 0.3⌉ + 1
        let single = TraceParams::default();
        assert_eq!(scan_positions(&single).len(), 1);
    }

    #[test]
    fn gaussian_footprint_has_sigma_w_over_two_and_stretches_obliquely() {
        for theta in [0.0f64, 0.6] {
            let p = TraceParams { beam_radius_m: 2.0, incidence_angle_rad: theta, ..Default::default() };
            let beam = GaussianBeam::new(&p, 5.0);
            let n = 100_000;
            let (mut sx, mut sx2, mut sy2) = (0.0, 0.0, 0.0);
            for i in 0..n {
                let o = beam.start([1.0, -2.0], &mut rng::stream(3, "beam-test", 0, i));
                assert_eq!(o.z, 5.0);
                sx += o.x - 1.0;
                sx2 += (o.x - 1.0) * (o.x - 1.0);
                sy2 += (o.y + 2.0) * (o.y + 2.0);
            }
            let nf = n as f64;
            let var_x = sx2 / nf;
            let var_y = sy2 / nf;
            // σ = 1 transverse; along the plane of incidence stretched by 1/cosθ.
            let want_x = 1.0 / (libm::cos(theta) * libm::cos(theta));
            // Relative standard error of a variance estimate is sqrt(2/n) ≈ 0.0045.
            assert!((var_x / want_x - 1.0).abs() < 0.02, "θ={theta}: var_x {var_x}");
            assert!((var_y - 1.0).abs() < 0.02, "θ={theta}: var_y {var_y}");
            assert!((sx / nf).abs() < 5.0 * want_x.sqrt() / nf.sqrt());
            let d = beam.dir;
            assert!((d.norm2() - 1.0).abs() < 1e-15);
            assert!((d.z + libm::cos(theta)).abs() < 1e-15);
        }
    }
}
