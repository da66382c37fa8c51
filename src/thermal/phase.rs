//! Enthalpy state of a particle and the melt fraction with hysteresis.
//!
//! Specific enthalpy relative to the reference temperature T_ref:
//!
//! h(T, φ) = ∫_{T_ref}^{T} c_p(T') dT' + φ L
//!
//! (the enthalpy method: Voller & Prakash, *A fixed grid numerical modelling
//! methodology for convection-diffusion mushy region phase-change problems*,
//! Int. J. Heat Mass Transfer 30 (1987) 1709–1719, doi:10.1016/0017-9310(87)90317-6).
//! The melt fraction φ keeps the hysteresis of a semicrystalline polymer:
//! it can rise only along the melting curve φ_m(T) = (T − T_m1)/(T_m2 − T_m1)
//! on [T_m1, T_m2] (heating) and fall only along the crystallisation curve
//! φ_c(T) = (T − T_c1)/(T_c2 − T_c1) on [T_c1, T_c2] (cooling), with
//! T_c2 < T_m1:
//!
//! φ(T; φ_old) = min(max(φ_old, φ_m(T)), φ_c(T)).
//!
//! So a melt cooled to the 170 °C bed (above T_c2) stays molten, and a
//! crystallised particle reheated below T_m1 stays solid. h(T; φ_old) is
//! strictly increasing in T, so T(h) is unique and found by a safeguarded
//! Newton iteration.

use serde::Serialize;

use super::property::TempFunction;

/// Melting and crystallisation ranges and the latent heat (SI).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PhaseChange {
    /// T_m1: melting begins on heating [K].
    pub melt_onset_k: f64,
    /// T_m2: melting complete [K].
    pub melt_end_k: f64,
    /// T_c2: crystallisation begins on cooling [K].
    pub crystallisation_onset_k: f64,
    /// T_c1: crystallisation complete [K].
    pub crystallisation_end_k: f64,
    /// Latent heat of fusion L [J/kg].
    pub latent_heat_j_per_kg: f64,
}

impl PhaseChange {
    /// Checks T_c1 < T_c2 < T_m1 < T_m2 and L > 0.
    pub fn check(&self) -> Result<(), String> {
        let (c1, c2, m1, m2) = (self.crystallisation_end_k, self.crystallisation_onset_k, self.melt_onset_k, self.melt_end_k);
        if !(c1.is_finite() && m2.is_finite() && c1 > 0.0 && c1 < c2 && c2 < m1 && m1 < m2) {
            return Err(format!(
                "need crystallisation_end < crystallisation_onset < melt_onset < melt_end, got [{c1}, {c2}] K below [{m1}, {m2}] K"
            ));
        }
        if !(self.latent_heat_j_per_kg.is_finite() && self.latent_heat_j_per_kg > 0.0) {
            return Err(format!("latent heat {} J/kg must be > 0", self.latent_heat_j_per_kg));
        }
        Ok(())
    }

    /// φ_m(T), the melting curve.
    pub fn melt_curve(&self, t_k: f64) -> f64 {
        ramp(t_k, self.melt_onset_k, self.melt_end_k)
    }

    /// φ_c(T), the crystallisation curve.
    pub fn crystallisation_curve(&self, t_k: f64) -> f64 {
        ramp(t_k, self.crystallisation_end_k, self.crystallisation_onset_k)
    }

    /// φ(T; φ_old) = min(max(φ_old, φ_m(T)), φ_c(T)).
    pub fn melt_fraction(&self, t_k: f64, previous: f64) -> f64 {
        previous.max(self.melt_curve(t_k)).min(self.crystallisation_curve(t_k))
    }

    /// dφ/dT of [`Self::melt_fraction`] at `t_k` (the side of increasing T).
    /// On the melting curve itself (φ_old = φ_m(T), a particle that is
    /// melting) a rise in T raises φ, so the slope is that of the curve;
    /// hence `m >= previous`.
    fn slope(&self, t_k: f64, previous: f64) -> f64 {
        let m = self.melt_curve(t_k);
        let c = self.crystallisation_curve(t_k);
        if c < previous.max(m) && t_k >= self.crystallisation_end_k && t_k < self.crystallisation_onset_k {
            1.0 / (self.crystallisation_onset_k - self.crystallisation_end_k)
        } else if m >= previous && t_k >= self.melt_onset_k && t_k < self.melt_end_k {
            1.0 / (self.melt_end_k - self.melt_onset_k)
        } else {
            0.0
        }
    }
}

/// ((T − a)/(b − a)) clamped to [0, 1], for a < b. Outside (a, b) the value
/// is returned without the division: for T ≤ a the quotient is ≤ 0 (and
/// never −0.0, which the clamp would pass through: T − a < 0 is at least an
/// ulp of T and b − a is a few kelvin, so the quotient does not underflow),
/// hence exactly +0.0; for T ≥ b, T − a ≥ b − a after rounding, so the
/// quotient is ≥ 1 and clamps to 1.0. The same bits as the clamped quotient
/// everywhere (NaN included), with no division for a particle away from the
/// phase-change ranges, which is most of a bed at every step.
fn ramp(t_k: f64, a_k: f64, b_k: f64) -> f64 {
    if t_k <= a_k {
        0.0
    } else if t_k >= b_k {
        1.0
    } else {
        ((t_k - a_k) / (b_k - a_k)).clamp(0.0, 1.0)
    }
}

/// Enthalpy ↔ temperature of one material.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EnthalpyModel {
    pub specific_heat_j_per_kg_k: TempFunction,
    /// `None`: no phase change (φ stays at its initial value, no latent heat).
    pub phase: Option<PhaseChange>,
    /// T_ref, where the sensible enthalpy is zero [K].
    pub reference_temperature_k: f64,
}

/// Temperature and melt fraction of a particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseState {
    pub temperature_k: f64,
    pub melt_fraction: f64,
}

impl EnthalpyModel {
    /// ∫_{T_ref}^{T} c_p dT [J/kg].
    pub fn sensible_j_per_kg(&self, t_k: f64) -> f64 {
        self.specific_heat_j_per_kg_k.integral(self.reference_temperature_k, t_k)
    }

    /// L φ [J/kg] (zero without phase change).
    pub fn latent_j_per_kg(&self, melt_fraction: f64) -> f64 {
        self.phase.as_ref().map_or(0.0, |p| p.latent_heat_j_per_kg * melt_fraction)
    }

    /// h(T, φ) [J/kg].
    pub fn specific_enthalpy_j_per_kg(&self, s: PhaseState) -> f64 {
        self.sensible_j_per_kg(s.temperature_k) + self.latent_j_per_kg(s.melt_fraction)
    }

    /// The apparent specific heat dh/dT at `s` along the curve the melt
    /// fraction would follow [J/(kg K)].
    pub fn apparent_specific_heat(&self, s: PhaseState) -> f64 {
        let cp = self.specific_heat_j_per_kg_k.value(s.temperature_k);
        cp + self.phase.as_ref().map_or(0.0, |p| p.latent_heat_j_per_kg * p.slope(s.temperature_k, s.melt_fraction))
    }

    /// The state with specific enthalpy `h`, given the melt fraction before
    /// the step (`previous`) and a starting guess for T.
    ///
    /// Safeguarded Newton on g(T) = h(T; φ_old) − h, started at the previous
    /// temperature inside a bracket of width |g(T₀)|/c_p,min, with the slope
    /// of the curve φ follows from φ_old ([`PhaseChange::slope`]). It stops
    /// when the Newton step is below 10⁻¹³ T (also when it rounds to zero,
    /// which the bracket test alone would take for a step outside the
    /// bracket) or the bracket is that narrow. g is piecewise linear for a
    /// constant c_p (quadratic on each segment of a c_p table), so one step
    /// lands on the root when no kink lies between and a second confirms it.
    pub fn state_from_enthalpy(&self, h_j_per_kg: f64, previous: PhaseState) -> PhaseState {
        let phi_old = previous.melt_fraction;
        let phi = |t: f64| self.phase.as_ref().map_or(phi_old, |p| p.melt_fraction(t, phi_old));
        let g = |t: f64| self.sensible_j_per_kg(t) + self.latent_j_per_kg(phi(t)) - h_j_per_kg;
        // dg/dT on the side of increasing T, along the curve φ follows from φ_old.
        let slope = |t: f64| {
            self.specific_heat_j_per_kg_k.value(t) + self.phase.as_ref().map_or(0.0, |p| p.latent_heat_j_per_kg * p.slope(t, phi_old))
        };
        let cp_min = self.specific_heat_j_per_kg_k.min_value();
        // Bracket: g is increasing with slope ≥ cp_min, so |g(T0)|/cp_min bounds the distance.
        let t0 = previous.temperature_k;
        let mut gt = g(t0);
        if gt == 0.0 {
            return PhaseState { temperature_k: t0, melt_fraction: phi(t0) };
        }
        let reach = gt.abs() / cp_min * 1.0000001 + 1e-9;
        let (mut lo, mut hi) = if gt < 0.0 { (t0, t0 + reach) } else { ((t0 - reach).max(1e-6), t0) };
        let mut t = t0;
        for _ in 0..200 {
            if gt < 0.0 {
                lo = t;
            } else {
                hi = t;
            }
            let step = gt / slope(t);
            let tol = 1e-13 * t.abs();
            if step.abs() <= tol {
                t -= step;
                break;
            }
            let mut next = t - step;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            t = next;
            if hi - lo <= tol {
                break;
            }
            gt = g(t);
            if gt == 0.0 {
                break;
            }
        }
        PhaseState { temperature_k: t, melt_fraction: phi(t) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Consistency check: `ramp` has the bits of the clamped quotient it
    /// short-cuts, at and next to both ends (one ulp either side), inside,
    /// far outside, at ±∞ and NaN, for the PA12 ranges and a wide one.
    #[test]
    fn ramp_has_the_bits_of_the_clamped_quotient() {
        let clamped = |t: f64, a: f64, b: f64| ((t - a) / (b - a)).clamp(0.0, 1.0);
        for (a, b) in [(451.15, 457.15), (411.15, 423.15), (1e-3, 1e6)] {
            let mut ts = vec![f64::NEG_INFINITY, f64::INFINITY, f64::NAN, 0.0, -0.0, 1e300, -1e300, 0.5 * (a + b)];
            for e in [a, b] {
                ts.extend([e, e.next_up(), e.next_down(), e + 1e-9, e - 1e-9]);
            }
            ts.extend((0..1000).map(|k| a - 1.0 + (b - a + 2.0) * k as f64 / 999.0));
            for t in ts {
                let (got, want) = (ramp(t, a, b), clamped(t, a, b));
                assert!(got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()), "T = {t:e} on [{a}, {b}]: {got:e} vs {want:e}");
            }
        }
    }

    /// Consistency check against a finite difference of h(T, φ(T)): on the
    /// melting curve (a particle that is melting) the apparent specific heat
    /// includes the latent heat, L/(T_m2 − T_m1) beyond c_p; off it (φ_old
    /// above the curve) it is c_p alone.
    #[test]
    fn apparent_specific_heat_on_the_melting_curve_includes_the_latent_heat() {
        let m = pa12();
        let ph = m.phase.clone().unwrap();
        let t = 454.0;
        let on_curve = PhaseState { temperature_k: t, melt_fraction: ph.melt_curve(t) };
        let dt = 1e-4;
        let h = |s: PhaseState| m.specific_enthalpy_j_per_kg(s);
        let ahead = PhaseState { temperature_k: t + dt, melt_fraction: ph.melt_fraction(t + dt, on_curve.melt_fraction) };
        let fd = (h(ahead) - h(on_curve)) / dt;
        let c = m.apparent_specific_heat(on_curve);
        assert!((c - fd).abs() < 1e-6 * fd, "apparent {c} against the finite difference {fd}");
        let cp = m.specific_heat_j_per_kg_k.value(t);
        assert!((c - cp - ph.latent_heat_j_per_kg / (ph.melt_end_k - ph.melt_onset_k)).abs() < 1e-9 * c);
        let above = PhaseState { temperature_k: t, melt_fraction: 0.9 };
        assert_eq!(m.apparent_specific_heat(above), cp);
    }

    fn pa12() -> EnthalpyModel {
        EnthalpyModel {
            specific_heat_j_per_kg_k: TempFunction::Table { temperature_k: vec![300.0, 500.0], values: vec![1200.0, 2000.0] },
            phase: Some(PhaseChange {
                melt_onset_k: 451.15,
                melt_end_k: 457.15,
                crystallisation_onset_k: 423.15,
                crystallisation_end_k: 411.15,
                latent_heat_j_per_kg: 105e3,
            }),
            reference_temperature_k: 443.15,
        }
    }

    /// Consistency check: T(h(T, φ)) = T on heating, and the inverse
    /// reproduces the enthalpy to round-off.
    #[test]
    fn temperature_from_enthalpy_inverts_the_enthalpy() {
        let m = pa12();
        for &t in &[300.0, 443.15, 452.0, 456.0, 470.0] {
            let phi = m.phase.as_ref().unwrap().melt_curve(t);
            let h = m.specific_enthalpy_j_per_kg(PhaseState { temperature_k: t, melt_fraction: phi });
            let s = m.state_from_enthalpy(h, PhaseState { temperature_k: 443.15, melt_fraction: 0.0 });
            assert!((s.temperature_k - t).abs() < 1e-8, "{t}: {s:?}");
            assert!((s.melt_fraction - phi).abs() < 1e-9);
        }
    }

    /// Validation against the closed-form inverse: with a constant c_p and a
    /// solid particle heated from T_ref, h(T) is piecewise linear,
    /// h = c_p (T − T_ref) below T_m1, plus L (T − T_m1)/(T_m2 − T_m1) on the
    /// melting range and plus L above it; its inverse segment by segment is
    /// compared with the Newton inversion started from far and near guesses
    /// (including the round-off-sized last step that once sent it into 35
    /// bisections).
    #[test]
    fn inversion_matches_the_closed_form_inverse_for_constant_cp() {
        let (cp, l, m1, m2, t_ref) = (1185.0, 105e3, 451.15, 457.15, 443.15);
        let m = EnthalpyModel { specific_heat_j_per_kg_k: TempFunction::Constant(cp), reference_temperature_k: t_ref, ..pa12() };
        let exact = |h: f64| {
            let h1 = cp * (m1 - t_ref);
            let h2 = cp * (m2 - t_ref) + l;
            if h <= h1 {
                t_ref + h / cp
            } else if h <= h2 {
                m1 + (h - h1) / (cp + l / (m2 - m1))
            } else {
                m2 + (h - h2) / cp
            }
        };
        for k in 0..400 {
            let h = -2e4 + 600.0 * k as f64;
            for &t0 in &[t_ref, exact(h) + 0.3, exact(h) - 1e-3, 520.0] {
                let s = m.state_from_enthalpy(h, PhaseState { temperature_k: t0, melt_fraction: 0.0 });
                let want = exact(h);
                assert!((s.temperature_k - want).abs() <= 1e-11 * want, "h {h}, start {t0}: {} K, closed form {want} K", s.temperature_k);
            }
        }
        // The case found in the bench profile: the first step lands on the root
        // (to 1e-12 K; the bisections it used to fall into stopped 3e-11 K off).
        let s = m.state_from_enthalpy(4.665560371768259e3, PhaseState { temperature_k: 446.02448714887566, melt_fraction: 0.0 });
        assert!((s.temperature_k - (t_ref + 4.665560371768259e3 / cp)).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn melt_stays_molten_at_the_bed_temperature_and_crystallises_only_below_onset() {
        let p = pa12().phase.unwrap();
        assert_eq!(p.melt_fraction(443.15, 1.0), 1.0);
        assert_eq!(p.melt_fraction(443.15, 0.0), 0.0);
        assert_eq!(p.melt_fraction(417.15, 1.0), 0.5);
        // A half-crystallised particle reheated below T_m1 keeps its fraction.
        assert_eq!(p.melt_fraction(440.0, 0.5), 0.5);
        assert_eq!(p.melt_fraction(454.15, 0.2), 0.5);
    }
}
