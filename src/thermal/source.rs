//! The laser as a heat source: Q_i(t) = P · A_i(s(t)), with A_i the fraction
//! of the beam power particle i absorbs at beam position s (the absorb
//! stage's map), linear in time between neighbouring positions, which the
//! beam passes at the scan speed.
//!
//! The energy of a step is the exact integral of that piecewise-linear power
//! over the step, so the energy delivered over a pass is
//! P Σ_k (t_{k+1} − t_k)(A_k + A_{k+1})/2, independent of the step.

/// The absorbed fractions at one beam position, reached at `time_s`.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyframe {
    pub time_s: f64,
    /// (particle index, absorbed fraction), sorted by index.
    pub fractions: Vec<(u32, f64)>,
}

/// A moving (or still) beam.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserSource {
    pub power_w: f64,
    /// At least two keyframes, times strictly increasing; no power outside.
    pub keyframes: Vec<Keyframe>,
    /// Largest step while the beam is on [s] (a tenth of the beam radius
    /// over the speed for a moving beam).
    pub max_step_s: f64,
}

impl LaserSource {
    /// No laser.
    pub fn off() -> Self {
        Self { power_w: 0.0, keyframes: Vec::new(), max_step_s: f64::INFINITY }
    }

    /// A beam moving at `speed_m_per_s` through positions spaced along its
    /// path (first position at t = 0). Positions must be at most
    /// `max_spacing_m` apart.
    pub fn scan(power_w: f64, speed_m_per_s: f64, beam_radius_m: f64, positions_m: &[[f64; 2]], fractions: Vec<Vec<(u32, f64)>>) -> Result<Self, String> {
        if positions_m.len() < 2 {
            return Err(format!("the scan has {} beam position(s); the heat stage needs a line of at least 2", positions_m.len()));
        }
        let mut t = 0.0;
        let mut keyframes = Vec::with_capacity(positions_m.len());
        for (k, f) in fractions.into_iter().enumerate() {
            if k > 0 {
                let (a, b) = (positions_m[k - 1], positions_m[k]);
                let step = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                if !(step > 0.0) {
                    return Err(format!("beam positions {} and {k} coincide", k - 1));
                }
                t += step / speed_m_per_s;
            }
            keyframes.push(Keyframe { time_s: t, fractions: f });
        }
        Ok(Self { power_w, keyframes, max_step_s: 0.1 * beam_radius_m / speed_m_per_s })
    }

    /// When the beam leaves the bed [s] (0 without keyframes).
    pub fn end_time_s(&self) -> f64 {
        self.keyframes.last().map_or(0.0, |k| k.time_s)
    }

    /// The largest step allowed at time `t` (infinite once the beam is off,
    /// and throughout for a beam of zero power: there is nothing to resolve).
    pub fn step_limit_s(&self, t_s: f64) -> f64 {
        if self.power_w > 0.0 && t_s < self.end_time_s() { self.max_step_s } else { f64::INFINITY }
    }

    /// Total energy the pass delivers to the particles [J].
    pub fn total_energy_j(&self) -> f64 {
        let sum = |k: &Keyframe| k.fractions.iter().map(|f| f.1).sum::<f64>();
        self.keyframes.windows(2).map(|w| 0.5 * (w[1].time_s - w[0].time_s) * (sum(&w[0]) + sum(&w[1]))).sum::<f64>() * self.power_w
    }

    /// Adds the energy each particle receives over [t0, t1] to `energy_j`
    /// (exact for the piecewise-linear power); returns the total.
    pub fn deposit(&self, t0: f64, t1: f64, energy_j: &mut [f64]) -> f64 {
        let mut total = 0.0;
        for w in self.keyframes.windows(2) {
            let (ka, kb) = (&w[0], &w[1]);
            let (a, b) = (t0.max(ka.time_s), t1.min(kb.time_s));
            if b <= a {
                continue;
            }
            let span = kb.time_s - ka.time_s;
            let mid = (0.5 * (a + b) - ka.time_s) / span;
            let len = b - a;
            for &(i, f) in &ka.fractions {
                let e = self.power_w * f * (1.0 - mid) * len;
                energy_j[i as usize] += e;
                total += e;
            }
            for &(i, f) in &kb.fractions {
                let e = self.power_w * f * mid * len;
                energy_j[i as usize] += e;
                total += e;
            }
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_beam_of_zero_power_does_not_limit_the_step() {
        let pos = [[0.0, 0.0], [1e-5, 0.0]];
        let on = LaserSource::scan(1.0, 1.0, 1e-4, &pos, vec![Vec::new(); 2]).unwrap();
        let off = LaserSource::scan(0.0, 1.0, 1e-4, &pos, vec![Vec::new(); 2]).unwrap();
        assert_eq!(on.step_limit_s(0.0), 1e-5);
        assert_eq!(off.step_limit_s(0.0), f64::INFINITY);
        assert_eq!(on.step_limit_s(1.0), f64::INFINITY);
    }

    /// Validation: any split of the pass into steps delivers P × ∫A dt,
    /// the trapezoid sum over the positions (computed here by hand).
    #[test]
    fn stepwise_deposits_add_up_to_the_pass_energy() {
        let fr = vec![vec![(0, 0.5)], vec![(0, 0.3), (1, 0.2)], vec![(1, 0.6)]];
        let s = LaserSource::scan(5.0, 1.0, 150e-6, &[[0.0, 0.0], [1e-4, 0.0], [2e-4, 0.0]], fr).unwrap();
        // 5 W × (1e-4 s × (0.5 + 0.5)/2 + 1e-4 s × (0.5 + 0.6)/2) = 5 × 1.05e-4 J.
        let want = 5.0 * 1.05e-4;
        assert!((s.total_energy_j() - want).abs() < 1e-18);
        let mut e = vec![0.0; 2];
        let mut t = -1e-5;
        let mut sum = 0.0;
        while t < 3e-4 {
            sum += s.deposit(t, t + 7.3e-6, &mut e);
            t += 7.3e-6;
        }
        assert!((sum / want - 1.0).abs() < 1e-12, "{sum}");
        assert!(((e[0] + e[1]) / want - 1.0).abs() < 1e-12);
    }
}
