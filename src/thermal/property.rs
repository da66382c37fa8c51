//! A material property as a function of temperature: a constant, or a table
//! interpolated linearly between its points and held at its end values
//! outside them.

use serde::Serialize;

/// A property against temperature, in SI.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum TempFunction {
    Constant(f64),
    /// Points `(T [K], value)`, T strictly increasing, at least two.
    Table { temperature_k: Vec<f64>, values: Vec<f64> },
}

impl TempFunction {
    /// The value at `t_k`: linear between the two neighbouring points, the
    /// end value outside the table.
    #[inline]
    pub fn value(&self, t_k: f64) -> f64 {
        match self {
            TempFunction::Constant(v) => *v,
            TempFunction::Table { temperature_k: ts, values: vs } => {
                let n = ts.len();
                if t_k <= ts[0] {
                    return vs[0];
                }
                if t_k >= ts[n - 1] {
                    return vs[n - 1];
                }
                let k = ts.partition_point(|&x| x <= t_k) - 1;
                let w = (t_k - ts[k]) / (ts[k + 1] - ts[k]);
                vs[k] + w * (vs[k + 1] - vs[k])
            }
        }
    }

    /// ∫_{a}^{b} f(T) dT, exact for the piecewise-linear function (trapezoids
    /// between the table points that lie inside [a, b]).
    #[inline]
    pub fn integral(&self, a_k: f64, b_k: f64) -> f64 {
        match self {
            TempFunction::Constant(v) => v * (b_k - a_k),
            TempFunction::Table { temperature_k: ts, .. } => {
                if b_k < a_k {
                    return -self.integral(b_k, a_k);
                }
                let mut sum = 0.0;
                let mut lo = a_k;
                for &t in ts.iter().filter(|&&t| t > a_k && t < b_k) {
                    sum += 0.5 * (self.value(lo) + self.value(t)) * (t - lo);
                    lo = t;
                }
                sum + 0.5 * (self.value(lo) + self.value(b_k)) * (b_k - lo)
            }
        }
    }

    /// The smallest value the function takes.
    #[inline]
    pub fn min_value(&self) -> f64 {
        match self {
            TempFunction::Constant(v) => *v,
            TempFunction::Table { values, .. } => values.iter().copied().fold(f64::INFINITY, f64::min),
        }
    }

    /// Checks that the temperatures increase strictly and every value is
    /// finite and > 0; the message names the first offending entry.
    pub fn check_positive(&self) -> Result<(), String> {
        match self {
            TempFunction::Constant(v) if v.is_finite() && *v > 0.0 => Ok(()),
            TempFunction::Constant(v) => Err(format!("{v} must be a finite number > 0")),
            TempFunction::Table { temperature_k: ts, values: vs } => {
                if ts.len() < 2 || ts.len() != vs.len() {
                    return Err(format!("a table needs >= 2 points and one value per temperature ({} / {})", ts.len(), vs.len()));
                }
                if let Some(i) = (1..ts.len()).find(|&i| !(ts[i] > ts[i - 1])) {
                    return Err(format!("temperatures {ts:?} K must be strictly increasing (entry {i}: {} K after {} K)", ts[i], ts[i - 1]));
                }
                if let Some(v) = vs.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                    return Err(format!("value {v} in {vs:?} must be a finite number > 0"));
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_interpolates_holds_ends_and_integrates_exactly() {
        let f = TempFunction::Table { temperature_k: vec![300.0, 400.0, 500.0], values: vec![1.0, 2.0, 4.0] };
        assert_eq!(f.value(250.0), 1.0);
        assert_eq!(f.value(350.0), 1.5);
        assert_eq!(f.value(450.0), 3.0);
        assert_eq!(f.value(600.0), 4.0);
        // ∫_250^600 = 50·1 + 100·1.5 + 100·3 + 100·4 = 900 (independent sum by hand).
        assert!((f.integral(250.0, 600.0) - 900.0).abs() < 1e-12);
        assert!((f.integral(600.0, 250.0) + 900.0).abs() < 1e-12);
        let bad = TempFunction::Table { temperature_k: vec![300.0, 300.0], values: vec![1.0, 2.0] };
        assert!(bad.check_positive().unwrap_err().contains("strictly increasing"));
    }
}
