//! Study: the heat kernels against analytic solutions of a different
//! method. Two PA12 spheres through one contact (the exponential
//! equilibration of two lumped bodies), with every integrator; and the
//! simple cubic chain between a heated top and a fixed floor, whose steady
//! k_eff is H/(2R). Both run the library's own networks
//! (`thermal::pair::run_pair`, `thermal::pair::chain_system`), the same
//! code as `tests/heat_physics.rs`.
//!
//! Shape: compute, then table, then verdict (no figure: one number per case).

use super::csv::Table;
use super::svg::Plot;
use super::validate::{Ctx, Error, Section, Verdict, table_path, verdict};
use crate::pipeline::Material;
use crate::stages::heat::{HeatConfig, HeatParams};
use crate::thermal::pair::{PairParams, analytic_pair, chain_system, run_pair};
use crate::thermal::{ConductanceLaw, Keyframe, LaserSource, PhaseState, RunParams, Scheme, TempFunction, ThermalMaterial, run};

const NAME: &str = "heat_analytic";
/// The pair: radii, contact radius [m], initial temperatures [K].
const PAIR: (f64, f64, f64, f64, f64) = (25e-6, 30e-6, 2e-6, 480.0, 443.15);
/// Chain: particles, radius, contact radius [m].
const CHAIN: (usize, f64, f64) = (10, 25e-6, 2e-6);
const TOLERANCE: f64 = 1e-6;

pub(crate) struct Data {
    /// (scheme, step [s], largest |T − T_exact| / ΔT₀ over the outputs).
    pub pair: Vec<(Scheme, f64, f64)>,
    pub conductivity_w_per_m_k: f64,
    pub chain_k_eff: f64,
    pub chain_exact: f64,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("heat analytic: {e}"))
}

fn scheme_name(s: Scheme) -> &'static str {
    match s {
        Scheme::Explicit => "explicit",
        Scheme::BackwardEuler => "backward Euler",
        Scheme::CrankNicolson => "Crank–Nicolson",
    }
}

/// The analytic-checks section.
pub(crate) struct Analytic;

impl Section for Analytic {
    const CHAPTER: &'static str = "## 4. Heat conduction (`heat`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let material = Material::load(&ctx.runner.scene_dir.join("../../data/materials/pa12.toml")).map_err(crate::pipeline::Error::from)?;
        let cfg = HeatConfig::new(&HeatParams::default(), &material).map_err(err)?;
        let t0 = cfg.preheat_k;
        // Constant properties at the preheat: the analytic solutions assume them.
        let (cp, k) = (cfg.material.specific_heat_j_per_kg_k.value(t0), cfg.material.conductivity_w_per_m_k.value(t0));
        let m = ThermalMaterial {
            density_kg_per_m3: cfg.material.density_kg_per_m3,
            specific_heat_j_per_kg_k: TempFunction::Constant(cp),
            conductivity_w_per_m_k: TempFunction::Constant(k),
            phase: None,
        };
        let cap = |r: f64| m.density_kg_per_m3 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * cp;
        let (r1, r2, a, t1, t2) = PAIR;
        let (c1, c2, h) = (cap(r1), cap(r2), 2.0 * k * a);
        let lambda = h * (1.0 / c1 + 1.0 / c2);
        let t_end = 0.25 / lambda;
        let mut pair = Vec::new();
        for (scheme, dt) in [(Scheme::Explicit, 4e-6 / lambda), (Scheme::BackwardEuler, 4e-6 / lambda), (Scheme::CrankNicolson, 1e-3 / lambda)] {
            let p = PairParams {
                radius_1_m: r1,
                radius_2_m: r2,
                contact_radius_m: a,
                t1_k: t1,
                t2_k: t2,
                end_time_s: t_end,
                output_interval_s: t_end / 5.0,
                scheme,
                time_step_s: Some(dt),
                law: ConductanceLaw::BatchelorOBrien,
            };
            let out = run_pair(&m, &p).map_err(err)?;
            let worst = out
                .iter()
                .map(|s| {
                    let (e1, e2) = analytic_pair(c1, c2, h, t1, t2, s.time_s);
                    ((s.t1_k - e1).abs().max((s.t2_k - e2).abs())) / (t1 - t2)
                })
                .fold(0.0, f64::max);
            pair.push((scheme, dt, worst));
        }
        let (n, r, a) = CHAIN;
        let sys = chain_system(&m, n, r, a, t0);
        let h = 2.0 * k * a;
        let q = 1e-5;
        let tau = cap(r) / h * (n * n) as f64;
        let t_end = 30.0 * tau;
        let frac = vec![(n as u32 - 1, 1.0)];
        let src = LaserSource {
            power_w: q,
            keyframes: vec![Keyframe { time_s: 0.0, fractions: frac.clone() }, Keyframe { time_s: t_end, fractions: frac }],
            max_step_s: f64::INFINITY,
        };
        let init = vec![PhaseState { temperature_k: t0, melt_fraction: 0.0 }; n];
        let rp = RunParams {
            scheme: Scheme::BackwardEuler,
            end_time_s: t_end,
            output_interval_s: t_end,
            safety: 0.5,
            implicit_step_factor: 10.0,
            time_step_s: Some(tau / 50.0),
            reference_temperature_k: t0,
            max_steps: 1_000_000,
        };
        let s = run(&sys, &src, &init, &rp, &mut |_| {}).map_err(err)?;
        let gradient = (s.final_states[n - 1].temperature_k - s.final_states[0].temperature_k) / ((n - 1) as f64 * 2.0 * r);
        Ok(Data { pair, conductivity_w_per_m_k: k, chain_k_eff: q / (2.0 * r).powi(2) / gradient, chain_exact: h / (2.0 * r) })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&["case", "scheme", "time_step_s", "value", "reference", "relative_error"]);
        for &(s, dt, e) in &d.pair {
            t.push(vec!["two_spheres_max_error_over_initial_difference".into(), scheme_name(s).into(), dt.into(), e.into(), 0.0.into(), e.into()]);
        }
        t.push(vec![
            "cubic_chain_k_eff_w_per_m_k".into(),
            "backward Euler".into(),
            "".into(),
            d.chain_k_eff.into(),
            d.chain_exact.into(),
            (d.chain_k_eff / d.chain_exact - 1.0).abs().into(),
        ]);
        vec![(NAME, t)]
    }

    fn figures(_: &Data) -> Vec<(&'static str, Plot)> {
        Vec::new()
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let worst = d.pair.iter().map(|p| p.2).fold(0.0, f64::max);
        let ok_pair = v.validation(
            "H8",
            "two PA12 spheres through one contact against the analytic exponential, explicit / backward Euler / Crank–Nicolson (worst)",
            format!("{worst:.1e} of ΔT₀"),
            "≤ 1e-6",
            worst <= TOLERANCE,
        );
        let e = (d.chain_k_eff / d.chain_exact - 1.0).abs();
        let ok_chain = v.validation(
            "H9",
            "simple cubic chain, steady k_eff against H/(2R) (Batchelor & O'Brien contact)",
            format!("{e:.1e}"),
            "≤ 1e-6",
            e <= TOLERANCE,
        );
        let tab = table_path(NAME);
        let (r1, r2, a, t1, t2) = PAIR;
        let (n, r, ac) = CHAIN;
        let s = &mut v.text;
        s.push_str(&format!(
            "### 4c. Analytic checks\n\n*Compares* the heat kernels with two analytic solutions (PA12 constants at the \
             preheat, k_s = {:.4} W/(m K); table `{tab}`). Two spheres of {} and {} µm through one contact of radius {} µm, \
             starting at {t1} and {t2} K, equilibrate as ΔT₀ exp(−H t (1/C₁ + 1/C₂)) with H = 2 k_s a: the worst \
             deviation over the outputs, as a fraction of ΔT₀, is\n\n| scheme | step [s] | worst error / ΔT₀ |\n|---|---|---|\n",
            d.conductivity_w_per_m_k,
            r1 * 1e6,
            r2 * 1e6,
            a * 1e6
        ));
        for &(sch, dt, e) in &d.pair {
            s.push_str(&format!("| {} | {dt:.3e} | {e:.2e} |\n", scheme_name(sch)));
        }
        s.push_str(&format!(
            "\n— **{}**. A vertical simple cubic chain of {n} spheres of {} µm, contacts of {} µm, heated at the top and held \
             at the floor, reaches k_eff = {:.6e} W/(m K) against H/(2R) = {:.6e} (relative {e:.1e}) — **{}**.\n",
            verdict(ok_pair),
            r * 1e6,
            ac * 1e6,
            d.chain_k_eff,
            d.chain_exact,
            verdict(ok_chain)
        ));
        v
    }
}
