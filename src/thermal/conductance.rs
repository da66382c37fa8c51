//! Contact conductance between two touching spheres, and the contact radius
//! it is computed from.
//!
//! Part 2 (sintering) replaces the contact radius of a link by the neck
//! radius; nothing else here changes.

use serde::{Deserialize, Serialize};

/// What a conductance law sees of one contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactGeometry {
    pub radius_i_m: f64,
    pub radius_j_m: f64,
    /// Radius of the circular contact (or neck) [m].
    pub contact_radius_m: f64,
}

/// Solid conductance of a contact [W/K]: Q_ij = H (T_j − T_i).
pub trait Conductance: Send + Sync {
    fn conductance_w_per_k(&self, g: &ContactGeometry, k_i_w_per_m_k: f64, k_j_w_per_m_k: f64) -> f64;
}

/// Harmonic mean 2 k_i k_j / (k_i + k_j) (zero when either is zero).
#[inline]
pub fn harmonic_mean(k_i: f64, k_j: f64) -> f64 {
    if k_i <= 0.0 || k_j <= 0.0 { 0.0 } else { 2.0 * k_i * k_j / (k_i + k_j) }
}

/// Batchelor & O'Brien: H = 2 k_s a, k_s the harmonic mean of k_i and k_j
/// (G. K. Batchelor, R. W. O'Brien, *Thermal or electrical conduction
/// through a granular material*, Proc. R. Soc. Lond. A 355 (1977) 313–333,
/// doi:10.1098/rspa.1977.0100): the conductance of a small circular contact
/// between two half-spaces.
#[derive(Clone, Copy, Debug, Default)]
pub struct BatchelorOBrien;

impl Conductance for BatchelorOBrien {
    #[inline]
    fn conductance_w_per_k(&self, g: &ContactGeometry, k_i: f64, k_j: f64) -> f64 {
        2.0 * harmonic_mean(k_i, k_j) * g.contact_radius_m
    }
}

/// The form of LIGGGHTS `fix heat/gran/conduction` (LIGGGHTS-PUBLIC 3.8,
/// CFDEMproject, src/fix_heat_gran_conduction.cpp): H = 4 k_i k_j/(k_i + k_j)
/// · √A with A = π a² the contact area, i.e. H = 2 k_s √π a, larger than
/// Batchelor & O'Brien by √π. Offered so that one bed can be run in both codes.
#[derive(Clone, Copy, Debug, Default)]
pub struct LiggghtsArea;

impl Conductance for LiggghtsArea {
    #[inline]
    fn conductance_w_per_k(&self, g: &ContactGeometry, k_i: f64, k_j: f64) -> f64 {
        let area = std::f64::consts::PI * g.contact_radius_m * g.contact_radius_m;
        if k_i <= 0.0 || k_j <= 0.0 { 0.0 } else { 4.0 * k_i * k_j / (k_i + k_j) * area.sqrt() }
    }
}

/// The conductance law of a scene (dispatched once, at the config boundary).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConductanceLaw {
    #[default]
    BatchelorOBrien,
    Liggghts,
}

/// How a contact radius is obtained from the overlap of a packed bed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum ContactRadiusModel {
    /// Hertz a = √(R* δ) of the simulated overlap, corrected to the real
    /// modulus at equal force: a_real = a_soft (E*_sim/E*_real)^{1/3}
    /// ([`crate::dem::material::real_contact_radius_from_overlap_m`]). This is
    /// the correction LIGGGHTS `area_correction yes` applies to the overlap,
    /// (E*_sim/E*_real)^{2/3} (the inverse of the Hertz stress–strain
    /// exponent 3/2), but LIGGGHTS then takes the intersection circle of the
    /// corrected overlap ([`ContactRadiusModel::Lens`]), a² ≈ 2 R* δ for equal
    /// spheres, where this takes the Hertz a² = R* δ: the LIGGGHTS-corrected
    /// radius is √2 times this one for small overlaps
    /// ([`crate::analysis::liggghts::area_correction_ratio`]).
    HertzCorrected { simulation_modulus_pa: f64, real_modulus_pa: f64 },
    /// The radius of the circle where the two spheres' surfaces intersect
    /// (LIGGGHTS `area_correction no`): a² = −(d−r_i−r_j)(d+r_i−r_j)(d−r_i+r_j)(d+r_i+r_j)/(4d²).
    Lens,
}

impl ContactRadiusModel {
    /// The contact radius of two spheres whose centres are `d` apart (zero
    /// without overlap).
    pub fn contact_radius_m(&self, r_i: f64, r_j: f64, d: f64) -> f64 {
        let overlap = r_i + r_j - d;
        if overlap <= 0.0 {
            return 0.0;
        }
        match *self {
            ContactRadiusModel::HertzCorrected { simulation_modulus_pa, real_modulus_pa } => {
                let r_eff = r_i * r_j / (r_i + r_j);
                crate::dem::material::real_contact_radius_from_overlap_m(overlap, r_eff, simulation_modulus_pa, real_modulus_pa)
            }
            ContactRadiusModel::Lens => lens_radius_m(r_i, r_j, d),
        }
    }

    /// The contact radius of a sphere pressed into the floor by `overlap`
    /// (R* = R of a sphere on a plane).
    pub fn floor_contact_radius_m(&self, r: f64, overlap: f64) -> f64 {
        if overlap <= 0.0 {
            return 0.0;
        }
        match *self {
            ContactRadiusModel::HertzCorrected { simulation_modulus_pa, real_modulus_pa } => {
                crate::dem::material::real_contact_radius_from_overlap_m(overlap, r, simulation_modulus_pa, real_modulus_pa)
            }
            ContactRadiusModel::Lens => (overlap * (2.0 * r - overlap)).max(0.0).sqrt(),
        }
    }
}

/// Radius of the intersection circle of two spheres at centre distance `d`.
pub fn lens_radius_m(r_i: f64, r_j: f64, d: f64) -> f64 {
    if d >= r_i + r_j || d <= (r_i - r_j).abs() {
        return if d <= (r_i - r_j).abs() { r_i.min(r_j) } else { 0.0 };
    }
    let p = -(d - r_i - r_j) * (d + r_i - r_j) * (d - r_i + r_j) * (d + r_i + r_j);
    (p / (4.0 * d * d)).max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn liggghts_form_is_root_pi_times_batchelor_obrien() {
        let g = ContactGeometry { radius_i_m: 20e-6, radius_j_m: 30e-6, contact_radius_m: 2e-6 };
        let bo = BatchelorOBrien.conductance_w_per_k(&g, 0.2, 0.3);
        let lg = LiggghtsArea.conductance_w_per_k(&g, 0.2, 0.3);
        assert!((bo - 2.0 * 0.24 * 2e-6).abs() < 1e-18, "{bo}");
        assert!((lg / bo - std::f64::consts::PI.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn lens_radius_of_equal_spheres_and_the_corrected_hertz_radius() {
        // Equal spheres: a² = R² − (d/2)².
        let (r, d) = (10e-6, 19e-6);
        assert!((lens_radius_m(r, r, d) - (r * r - d * d / 4.0).sqrt()).abs() < 1e-18);
        let same = ContactRadiusModel::HertzCorrected { simulation_modulus_pa: 1e9, real_modulus_pa: 1e9 };
        let soft = ContactRadiusModel::HertzCorrected { simulation_modulus_pa: 1e6, real_modulus_pa: 1e9 };
        let a = same.contact_radius_m(r, r, d);
        assert!((a - (0.5 * r * 1e-6_f64).sqrt()).abs() < 1e-15);
        assert!((soft.contact_radius_m(r, r, d) / a - 0.1).abs() < 1e-12, "1000× softer: a × 1000^(-1/3)");
    }
}
