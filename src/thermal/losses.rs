//! Surface losses of the exposed upper area of each particle:
//! q = A_exp [h (T − T_amb) + ε σ (T⁴ − T_amb⁴)] (Newton cooling and the
//! Stefan–Boltzmann law for a grey surface facing surroundings at T_amb;
//! F. P. Incropera, D. P. DeWitt, *Fundamentals of Heat and Mass Transfer*,
//! 6th ed., Wiley, 2007, eqs. 1.3a and 1.7).
//!
//! The exposed area is the particle's share of the bed's top view: vertical
//! rays on a square grid over the periodic box are cast down, and each ray's
//! cell area dx·dy goes to the first sphere it hits. This is a deterministic
//! equivalent of casting rays with the absorb tracer's geometry (it computes
//! the same first-hit of a downward ray directly against the spheres of a
//! column grid). The total is the box area when the bed covers the floor:
//! a flat, isothermal bed then loses ε σ (T⁴ − T_amb⁴) per unit box area, as
//! a grey plane would.

use crate::geometry::{Bed, Vec3};
use rayon::prelude::*;
use serde::Serialize;

/// Stefan–Boltzmann constant σ [W/(m² K⁴)] (CODATA 2018, exact in the 2019 SI).
pub const STEFAN_BOLTZMANN_W_PER_M2_K4: f64 = 5.670_374_419e-8;

/// Convection and radiation to the gas above the bed; an effect that is off is `None`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SurfaceLosses {
    pub ambient_temperature_k: f64,
    /// Convection coefficient h [W/(m² K)] (the `convection_loss` effect).
    pub convection_w_per_m2_k: Option<f64>,
    /// Emissivity ε (the `radiation_loss` effect).
    pub emissivity: Option<f64>,
}

/// Loss rates of one particle and their derivatives in T.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossRates {
    pub convection_w: f64,
    pub convection_w_per_k: f64,
    pub radiation_w: f64,
    pub radiation_w_per_k: f64,
}

impl SurfaceLosses {
    pub fn is_active(&self) -> bool {
        self.convection_w_per_m2_k.is_some() || self.emissivity.is_some()
    }

    /// Loss rates of a particle of exposed area `area_m2` at `t_k`.
    #[inline]
    pub fn rates(&self, area_m2: f64, t_k: f64) -> LossRates {
        let ta = self.ambient_temperature_k;
        let mut r = LossRates::default();
        if let Some(h) = self.convection_w_per_m2_k {
            r.convection_w = area_m2 * h * (t_k - ta);
            r.convection_w_per_k = area_m2 * h;
        }
        if let Some(eps) = self.emissivity {
            let c = area_m2 * eps * STEFAN_BOLTZMANN_W_PER_M2_K4;
            let (t2, a2) = (t_k * t_k, ta * ta);
            r.radiation_w = c * (t2 * t2 - a2 * a2);
            r.radiation_w_per_k = 4.0 * c * t2 * t_k;
        }
        r
    }
}

/// Rays per parallel task of [`exposed_areas_m2`] (fixed, never derived from
/// the thread count).
const RAY_CHUNK: usize = 4096;
/// Rays whose hits [`exposed_areas_m2`] holds at once (8 bytes each, 256 KiB).
const RAY_BLOCK: usize = 8 * RAY_CHUNK;

/// Exposed (top-view) area of each particle [m²], from downward rays spaced
/// at most `spacing_m` apart over the box: the ray at `(x, y)` hits sphere
/// `i` when its minimum-image lateral distance ρ to the centre is below `r_i`,
/// at height `z_i + √(r_i² − ρ²)`.
pub fn exposed_areas_m2(bed: &Bed, spacing_m: f64) -> Vec<f64> {
    let mut area = vec![0.0; bed.len()];
    if bed.is_empty() {
        return area;
    }
    let [lx, ly] = bed.periodic.lengths_m();
    let nx = ((lx / spacing_m).ceil() as usize).max(1);
    let ny = ((ly / spacing_m).ceil() as usize).max(1);
    let (dx, dy) = (lx / nx as f64, ly / ny as f64);
    // Column grid: each particle listed in every column its disc touches.
    let r_max = bed.max_radius_m();
    let (cx, cy) = (((lx / (2.0 * r_max)).floor() as usize).max(1), ((ly / (2.0 * r_max)).floor() as usize).max(1));
    let (cw, ch) = (lx / cx as f64, ly / cy as f64);
    let mut columns: Vec<Vec<usize>> = vec![Vec::new(); cx * cy];
    for (i, (&c, &r)) in bed.centres_m.iter().zip(&bed.radii_m).enumerate() {
        let w = bed.periodic.wrap(c);
        let (x0, x1) = (((w.x - r) / cw).floor() as i64, ((w.x + r) / cw).floor() as i64);
        let (y0, y1) = (((w.y - r) / ch).floor() as i64, ((w.y + r) / ch).floor() as i64);
        let mut seen = Vec::new();
        for a in x0..=x1 {
            for b in y0..=y1 {
                let cell = a.rem_euclid(cx as i64) as usize * cy + b.rem_euclid(cy as i64) as usize;
                if !seen.contains(&cell) {
                    seen.push(cell);
                    columns[cell].push(i);
                }
            }
        }
    }
    // The rays in parallel, a block at a time (each ray finds its sphere from
    // the bed alone), their areas added in ray order as before.
    let hit = |ray: usize| {
        let (a, b) = (ray / ny, ray % ny);
        let (x, y) = ((a as f64 + 0.5) * dx, (b as f64 + 0.5) * dy);
        let col = ((x / cw) as usize).min(cx - 1) * cy + ((y / ch) as usize).min(cy - 1);
        let mut best: Option<(f64, usize)> = None;
        for &i in &columns[col] {
            let (c, r) = (bed.centres_m[i], bed.radii_m[i]);
            // Only the lateral components of the minimum image are used.
            let e = bed.periodic.separation(Vec3::new(x, y, c.z), c);
            let rho2 = e.x * e.x + e.y * e.y;
            if rho2 < r * r {
                let top = c.z + (r * r - rho2).sqrt();
                if best.is_none_or(|(z, k)| top > z || (top == z && i < k)) {
                    best = Some((top, i));
                }
            }
        }
        best.map(|(_, i)| i as u32)
    };
    let rays = nx * ny;
    let mut hits = Vec::with_capacity(RAY_BLOCK.min(rays));
    for start in (0..rays).step_by(RAY_BLOCK) {
        (start..(start + RAY_BLOCK).min(rays)).into_par_iter().with_min_len(RAY_CHUNK).map(hit).collect_into_vec(&mut hits);
        for &i in hits.iter().flatten() {
            area[i as usize] += dx * dy;
        }
    }
    area
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PeriodicBox;

    /// Validation: a lone sphere's top view is its disc, π R².
    #[test]
    fn a_lone_sphere_exposes_its_disc_and_a_hidden_one_nothing() {
        let r = 20e-6;
        let bed = Bed::new(
            vec![0, 1, 2],
            vec![Vec3::new(50e-6, 50e-6, r), Vec3::new(50e-6, 50e-6, 3.0 * r), Vec3::new(150e-6, 150e-6, r)],
            vec![r; 3],
            PeriodicBox::new(200e-6, 200e-6),
        )
        .unwrap();
        let a = exposed_areas_m2(&bed, 0.2e-6);
        let disc = std::f64::consts::PI * r * r;
        assert_eq!(a[0], 0.0);
        assert!((a[1] / disc - 1.0).abs() < 2e-3, "{}", a[1] / disc);
        assert!((a[2] / disc - 1.0).abs() < 2e-3);
    }
}
