//! Accuracy against cost: the heat time step, explicit against implicit, on
//! the laser track (`track.toml` at the scale's box, its pack and absorb
//! artifacts). Forward Euler at several safety factors, backward Euler and
//! Crank–Nicolson at several multiples of the explicit limit, each against a
//! fine-step Crank–Nicolson reference; cost in time steps (deterministic),
//! with factorisations and contact updates in the table. Wall time: `pbfsim
//! bench --suite cost` (results/BENCH.md).
//!
//! Shape: compute, then table, then figure, then verdict.

use super::csv::Table;
use super::pareto::{self, Setting};
use super::svg::Plot;
use super::track_scene::{TrackGeometry, heat_inputs, pool, track_run};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path, verdict};
use crate::stages::heat::{HeatConfig, HeatParams};
use crate::thermal::{PhaseState, Scheme, ThermalSystem};

const NAME: &str = "cost_heat";
/// Explicit safety factors and implicit step factors (multiples of the explicit limit).
pub(crate) const EXPLICIT_SAFETY: [f64; 4] = [1.0, 0.5, 0.25, 0.125];
pub(crate) const IMPLICIT_FACTORS: [f64; 4] = [1.0, 10.0, 100.0, 1000.0];
/// Reference: forward Euler at a fixed step, this fraction of the smaller of
/// the initial explicit limit and the beam's step cap (so it resolves the
/// beam passage finer than every setting, which the cap limits alike).
pub(crate) const REFERENCE_FRACTION: f64 = 0.05;
/// Tolerance on the worst of the three relative errors.
const TOLERANCE: f64 = 0.01;

/// One setting of the heat integration.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Row {
    pub scheme: Scheme,
    pub factor: f64,
    pub steps: u64,
    pub factorisations: u64,
    pub contact_updates: u64,
    pub peak_error: f64,
    pub field_error: f64,
    pub volume_error: f64,
    pub depth_m: f64,
}

impl Row {
    fn error(&self) -> f64 {
        self.peak_error.max(self.field_error).max(self.volume_error)
    }
}

pub(crate) struct Data {
    pub particles: usize,
    pub links: usize,
    pub end_s: f64,
    /// The reference's fixed step [s], the beam's step cap [s] and the initial explicit limit [s].
    pub dt_ref_s: f64,
    pub cap_s: f64,
    pub limit_s: f64,
    pub reference: Row,
    pub rows: Vec<Row>,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("heat cost: {e}"))
}

pub(crate) fn scheme_name(s: Scheme) -> &'static str {
    match s {
        Scheme::Explicit => "explicit",
        Scheme::BackwardEuler => "backward Euler",
        Scheme::CrankNicolson => "Crank-Nicolson",
    }
}

/// The `[heat]` parameters of one setting: the scene's, one output frame at the end.
pub(crate) fn setting_params(base: &HeatParams, scheme: Scheme, factor: f64, end_s: f64) -> HeatParams {
    match scheme {
        Scheme::Explicit => HeatParams { integrator: scheme, explicit_safety: factor, output_interval_s: end_s, ..base.clone() },
        _ => HeatParams { integrator: scheme, implicit_step_factor: factor, output_interval_s: end_s, ..base.clone() },
    }
}

/// The heat time-step section.
pub(crate) struct CostHeat;

impl Section for CostHeat {
    const CHAPTER: &'static str = "## 7. Accuracy against cost\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let g = TrackGeometry::of(ctx.scale);
        let run = track_run(ctx, g.side_mm)?;
        let base = g.heat_params();
        let hi = heat_inputs(ctx, &run, &base)?;
        let end_s = hi.source.end_time_s() + base.dwell_time_s;
        let sys = ThermalSystem::build(hi.bed.clone(), hi.cfg.material.clone(), hi.cfg.network(hi.modulus)).map_err(err)?;
        let preheat = hi.cfg.preheat_k;
        let init = vec![PhaseState { temperature_k: preheat, melt_fraction: 0.0 }; sys.len()];
        let vol: Vec<f64> = sys.bed.radii_m.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).collect();
        let scan_y = 0.5 * g.side_mm * 1e-3;
        let go = |scheme: Scheme, factor: f64| -> Result<crate::thermal::RunSummary, Error> {
            let cfg = HeatConfig::new(&setting_params(&base, scheme, factor, end_s), &hi.material).map_err(err)?;
            crate::thermal::run(&sys, &hi.source, &init, &cfg.run_params(end_s), &mut |_| {}).map_err(err)
        };
        let probe = go(Scheme::Explicit, 1.0)?;
        let dt_ref = REFERENCE_FRACTION * probe.initial_stability_limit_s.min(hi.source.max_step_s);
        let ref_params = HeatParams { integrator: Scheme::Explicit, time_step_s: Some(dt_ref), output_interval_s: end_s, ..base.clone() };
        let ref_cfg = HeatConfig::new(&ref_params, &hi.material).map_err(err)?;
        let rs = crate::thermal::run(&sys, &hi.source, &init, &ref_cfg.run_params(end_s), &mut |_| {}).map_err(err)?;
        let peak = |s: &crate::thermal::RunSummary| s.peaks.iter().map(|p| p.max_temperature_k).fold(f64::NEG_INFINITY, f64::max);
        let volume = |s: &crate::thermal::RunSummary| s.final_states.iter().zip(&vol).map(|(x, v)| x.melt_fraction * v).sum::<f64>();
        let (rpeak, rvol) = (peak(&rs), volume(&rs));
        let t_ref: Vec<f64> = rs.final_states.iter().map(|s| s.temperature_k).collect();
        let rise = libm::sqrt(t_ref.iter().map(|t| (t - preheat) * (t - preheat)).sum::<f64>());
        let links = sys.links.len();
        let row = |scheme: Scheme, factor: f64, s: &crate::thermal::RunSummary| {
            let melt: Vec<f64> = s.final_states.iter().map(|x| x.melt_fraction).collect();
            Row {
                scheme,
                factor,
                steps: s.steps,
                factorisations: s.factorisations,
                contact_updates: s.steps * links as u64,
                peak_error: ((peak(s) - preheat) / (rpeak - preheat) - 1.0).abs(),
                field_error: libm::sqrt(s.final_states.iter().zip(&t_ref).map(|(a, b)| (a.temperature_k - b).powi(2)).sum::<f64>()) / rise,
                volume_error: if rvol > 0.0 { (volume(s) / rvol - 1.0).abs() } else { 0.0 },
                depth_m: pool(&sys.bed, &melt, 0.5, scan_y).depth_m,
            }
        };
        let reference = row(Scheme::Explicit, dt_ref, &rs);
        let mut rows = Vec::new();
        for &f in &EXPLICIT_SAFETY {
            rows.push(row(Scheme::Explicit, f, &go(Scheme::Explicit, f)?));
        }
        for scheme in [Scheme::BackwardEuler, Scheme::CrankNicolson] {
            for &f in &IMPLICIT_FACTORS {
                rows.push(row(scheme, f, &go(scheme, f)?));
            }
        }
        Ok(Data { particles: sys.len(), links, end_s, dt_ref_s: dt_ref, cap_s: hi.source.max_step_s, limit_s: probe.initial_stability_limit_s, reference, rows })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "scheme",
            "factor",
            "steps",
            "factorisations",
            "contact_updates",
            "peak_rise_rel_error",
            "final_field_rel_l2_error",
            "final_molten_volume_rel_error",
            "final_melt_depth_m",
        ]);
        for (k, r) in std::iter::once(&d.reference).chain(&d.rows).enumerate() {
            t.push(vec![
                if k == 0 { "reference_explicit_fixed_step_s".into() } else { scheme_name(r.scheme).into() },
                r.factor.into(),
                r.steps.into(),
                r.factorisations.into(),
                r.contact_updates.into(),
                r.peak_error.into(),
                r.field_error.into(),
                r.volume_error.into(),
                r.depth_m.into(),
            ]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let s = settings(d);
        vec![(
            NAME,
            pareto::plot(
                format!("Heat time step on the laser track ({} particles): error vs cost", d.particles),
                "cost: time steps [-]",
                "worst relative error (peak rise, final field, molten volume) [-]",
                &s,
                TOLERANCE,
            ),
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let s = settings(d);
        let best = pareto::cheapest_within(&s, TOLERANCE);
        let ok = v.consistency(
            "K1",
            "heat time step on the laser track: cheapest setting within 1 % (worst of peak rise, final field, molten volume) of a fixed fine-step reference",
            best.map_or("none".into(), |i| format!("{} ({} steps)", s[i].label, s[i].cost)),
            "exists",
            best.is_some(),
        );
        let def = d.rows.iter().find(|r| r.scheme == Scheme::Explicit && r.factor == HeatParams::default().explicit_safety);
        let def_err = def.map_or(f64::NAN, Row::error);
        let ok_d = v.consistency("K2", "heat: the default step (explicit, safety 0.5) within 1 % on the laser track", format!("{def_err:.2e}"), "≤ 1e-2", def_err <= TOLERANCE);
        let s_md = pareto::markdown(&s, TOLERANCE, "time steps");
        let worst_part = def.map_or("", |r| {
            if r.field_error >= r.peak_error.max(r.volume_error) {
                "the final temperature field (first-order error of the dwell)"
            } else if r.peak_error >= r.volume_error {
                "the peak rise (the beam passage)"
            } else {
                "the molten volume"
            }
        });
        let t = &mut v.text;
        t.push_str(&format!(
            "### 7a. Heat time step, explicit against implicit\n\n![heat cost]({})\n\n*Measures* the error and cost of the three \
             integrators on the laser track (§6a: {} particles, {} links, {:.2} ms simulated; one output frame at the end, so \
             output times do not cap the step). Reference: forward Euler at a fixed step of {:.3e} s, {REFERENCE_FRACTION} × the \
             smaller of the initial explicit limit ({:.3e} s) and the beam's step cap ({:.3e} s), {} steps. \
             Error: the worst of the relative errors of the peak temperature rise, of the final temperature field (L2, over the \
             reference's rise) and of the final molten volume Σ V_i f_i. Cost: time steps (deterministic); factorisations and \
             contact updates in `{}`. While the beam is on, every step is capped at a tenth of the beam radius over the speed, \
             whatever the scheme, so the peak is resolved alike by all; the schemes differ in the dwell. Wall time of the same \
             settings: `pbfsim bench --suite cost` (results/BENCH.md), not here, since it would make these bytes \
             irreproducible.\n\n{s_md}\nCheapest within 1 %: {} — **{}**. The default (explicit, safety 0.5): error {def_err:.2e} — \
             **{}**; its largest part is {worst_part}.\n",
            figure_path(NAME),
            d.particles,
            d.links,
            d.end_s * 1e3,
            d.dt_ref_s,
            d.limit_s,
            d.cap_s,
            d.reference.steps,
            table_path(NAME),
            best.map_or("none".into(), |i| format!("{} with {} steps", s[i].label, s[i].cost)),
            verdict(ok),
            verdict(ok_d),
        ));
        v
    }
}

fn settings(d: &Data) -> Vec<Setting> {
    let def = HeatParams::default();
    d.rows
        .iter()
        .map(|r| Setting {
            group: scheme_name(r.scheme).into(),
            label: match r.scheme {
                Scheme::Explicit => format!("explicit, safety {}", r.factor),
                s => format!("{}, {}× limit", scheme_name(s), r.factor),
            },
            cost: r.steps as f64,
            error: r.error(),
            default: r.scheme == def.integrator && r.factor == def.explicit_safety,
        })
        .collect()
}
