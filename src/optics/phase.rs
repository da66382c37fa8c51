//! Phase functions for volume scattering inside particles.
//!
//! A phase function `p(μ)` over the cosine `μ` of the scattering angle is
//! normalised over the sphere, `2π ∫₋₁¹ p(μ) dμ = 1`, and its mean cosine is the
//! asymmetry parameter `g = 2π ∫₋₁¹ μ p(μ) dμ`.

use crate::geometry::Vec3;
use crate::rng::Rng;

/// One scattering phase function: its density and an exact sampler.
pub trait PhaseFunction: Send + Sync {
    /// Density per steradian at scattering-angle cosine `mu`.
    fn density_per_sr(&self, mu: f64) -> f64;
    /// Draws a scattering-angle cosine from the density.
    fn sample_mu(&self, rng: &mut Rng) -> f64;
    /// Mean cosine of the scattering angle.
    fn asymmetry(&self) -> f64;
}

/// Henyey & Greenstein (1941), ApJ 93:70:
/// `p(μ) = (1 − g²) / (4π (1 + g² − 2gμ)^{3/2})`.
///
/// Sampled by inversion (e.g. Witt 1977; pbrt-v4 `SampleHenyeyGreenstein`):
/// `μ = (1 + g² − ((1 − g²)/(1 − g + 2gξ))²)/(2g)`, and `μ = 2ξ − 1` for `g = 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HenyeyGreenstein {
    g: f64,
}

impl HenyeyGreenstein {
    /// `g` must lie in `(−1, 1)`; it is clamped to `±(1 − 1e-9)` to keep the
    /// density finite.
    pub fn new(g: f64) -> Self {
        Self { g: g.clamp(-1.0 + 1e-9, 1.0 - 1e-9) }
    }

    /// Inverse CDF of the density at `xi ∈ [0, 1)`.
    #[inline]
    pub fn mu_from_uniform(&self, xi: f64) -> f64 {
        let g = self.g;
        if g.abs() < 1e-6 {
            return 2.0 * xi - 1.0;
        }
        let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi);
        ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
    }
}

impl PhaseFunction for HenyeyGreenstein {
    fn density_per_sr(&self, mu: f64) -> f64 {
        let g = self.g;
        let d = 1.0 + g * g - 2.0 * g * mu;
        (1.0 - g * g) / (4.0 * std::f64::consts::PI * d * libm::sqrt(d))
    }

    #[inline]
    fn sample_mu(&self, rng: &mut Rng) -> f64 {
        self.mu_from_uniform(rng.uniform())
    }

    fn asymmetry(&self) -> f64 {
        self.g
    }
}

/// Turns direction `d` (unit) by the scattering-angle cosine `mu` and azimuth
/// `phi` about itself, returning a unit vector.
pub fn scatter_direction(d: Vec3, mu: f64, phi: f64) -> Vec3 {
    let sin_t = libm::sqrt((1.0 - mu * mu).max(0.0));
    let (sp, cp) = (libm::sin(phi), libm::cos(phi));
    // Orthonormal basis (u, v, d) by Duff et al. (2017), "Building an
    // orthonormal basis, revisited", JCGT 6(1).
    let sign = if d.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (sign + d.z);
    let b = d.x * d.y * a;
    let u = Vec3::new(1.0 + sign * d.x * d.x * a, sign * b, -sign * d.x);
    let v = Vec3::new(b, sign + d.y * d.y * a, -d.y);
    // Per component sin θ (cos φ u + sin φ v) + μ d, then divided by its length.
    let out = sin_t * (cp * u + sp * v) + mu * d;
    let norm = libm::sqrt(out.x * out.x + out.y * out.y + out.z * out.z);
    out / norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng;

    /// Composite Simpson over μ ∈ [lo, hi] of `2π f(μ)`.
    fn integrate_to(f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
        let n = 200_000;
        let h = (hi - lo) / n as f64;
        let mut s = f(lo) + f(hi);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            s += w * f(lo + i as f64 * h);
        }
        2.0 * std::f64::consts::PI * s * h / 3.0
    }

    fn integrate(f: impl Fn(f64) -> f64) -> f64 {
        integrate_to(f, -1.0, 1.0)
    }

    #[test]
    fn normalised_and_mean_cosine_is_g() {
        for g in [-0.7, -0.2, 0.0, 0.3, 0.8, 0.95] {
            let p = HenyeyGreenstein::new(g);
            let norm = integrate(|mu| p.density_per_sr(mu));
            let mean = integrate(|mu| mu * p.density_per_sr(mu));
            assert!((norm - 1.0).abs() < 1e-8, "g={g}: norm {norm}");
            assert!((mean - g).abs() < 1e-8, "g={g}: mean cosine {mean}");
        }
    }

    #[test]
    fn sampler_is_the_inverse_cdf() {
        // CDF(μ(ξ)) = ξ, with the CDF integrated from the density.
        for g in [-0.5, 0.0, 0.6, 0.9] {
            let p = HenyeyGreenstein::new(g);
            for xi in [0.05, 0.3, 0.5, 0.77, 0.99] {
                let mu = p.mu_from_uniform(xi);
                let cdf = integrate_to(|m| p.density_per_sr(m), -1.0, mu);
                assert!((cdf - xi).abs() < 1e-9, "g={g} xi={xi} cdf={cdf}");
            }
        }
    }

    #[test]
    fn sampled_mean_cosine_is_g() {
        let p = HenyeyGreenstein::new(0.7);
        let mut r = rng::stream(1, "phase-test", 0, 0);
        let n = 400_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let mu = p.sample_mu(&mut r);
            s += mu;
            s2 += mu * mu;
        }
        let mean = s / n as f64;
        let se = ((s2 / n as f64 - mean * mean) / n as f64).sqrt();
        assert!((mean - 0.7).abs() < 4.0 * se, "mean {mean} ± {se}");
    }

    #[test]
    fn scatter_direction_has_requested_angle() {
        let d = Vec3::new(0.3, -0.5, 0.81).normalized_div();
        for (mu, phi) in [(0.9, 0.1), (-0.4, 2.0), (0.0, 5.0), (1.0, 1.0), (-1.0, 0.0)] {
            let o = scatter_direction(d, mu, phi);
            let dot = o.dot(d);
            assert!((dot - mu).abs() < 1e-12, "mu={mu}: {dot}");
            assert!((o.norm() - 1.0).abs() < 1e-15);
        }
        // Straight down, the degenerate branch of the basis.
        let o = scatter_direction(Vec3::new(0.0, 0.0, -1.0), 0.5, 0.3);
        assert!((-o.z - 0.5).abs() < 1e-12);
    }
}
