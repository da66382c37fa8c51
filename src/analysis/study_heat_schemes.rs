//! Study: explicit vs implicit time integration of the heat kernels. A
//! short line scan across a small PA12 bed (`stages/validate/heat_line.toml`,
//! all heat effects of the default `[heat]`, a short dwell), stepped by
//! forward Euler, backward Euler and Crank–Nicolson at several steps, each
//! against a fine-step Crank–Nicolson reference: error of the peak
//! temperature and of the final temperature field, and cost on a
//! deterministic axis (steps, factorisations, contact updates). Wall time is
//! not reproducible and is measured by `make bench`, not here.
//!
//! Shape: compute, then table, then figure, then verdict.

use super::csv::Table;
use super::scenes::SceneSpec;
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Scale, Section, Verdict, figure_path, table_path, verdict};
use crate::pipeline::Material;
use crate::stages::heat::{HeatConfig, HeatParams, bed_from, source_from};
use crate::thermal::{PhaseState, Scheme, ThermalSystem};

const NAME: &str = "heat_schemes";
/// Time simulated after the beam leaves the bed [s].
const DWELL_S: f64 = 0.2;
/// Explicit: safety factors of the automatic step.
const EXPLICIT_SAFETY: [f64; 3] = [1.0, 0.5, 0.25];
/// Implicit: steps as multiples of the explicit stability limit (still
/// capped by the source limit while the beam is on).
const IMPLICIT_FACTORS: [f64; 4] = [1.0, 10.0, 100.0, 1000.0];
/// The reference: Crank–Nicolson at this fraction of the explicit limit.
const REFERENCE_FACTOR: f64 = 0.05;
/// Accuracy asked of a setting: peak-rise and field errors (relative).
const TOLERANCE: f64 = 0.01;

/// One integration setting and what it cost and missed.
#[derive(Clone, Debug)]
pub(crate) struct Row {
    pub scheme: Scheme,
    /// Explicit: the safety factor; implicit: the step factor.
    pub factor: f64,
    pub steps: u64,
    pub factorisations: u64,
    pub contact_updates: u64,
    pub largest_step_s: f64,
    pub peak_k: f64,
    /// |ΔT_peak − ΔT_peak,ref| / ΔT_peak,ref (ΔT over the preheat).
    pub peak_error: f64,
    /// ‖T − T_ref‖₂ / ‖T_ref − T_preheat‖₂ at the end of the run.
    pub field_error: f64,
    pub imbalance_over_input: f64,
}

pub(crate) struct Data {
    pub particles: usize,
    pub links: usize,
    pub end_s: f64,
    pub limit_s: f64,
    pub reference: Row,
    pub rows: Vec<Row>,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("heat schemes: {e}"))
}

fn name(s: Scheme) -> &'static str {
    match s {
        Scheme::Explicit => "explicit",
        Scheme::BackwardEuler => "backward_euler",
        Scheme::CrankNicolson => "crank_nicolson",
    }
}

impl Row {
    fn within(&self) -> bool {
        self.peak_error <= TOLERANCE && self.field_error <= TOLERANCE
    }
    fn label(&self) -> String {
        match self.scheme {
            Scheme::Explicit => format!("explicit, safety {}", self.factor),
            s => format!("{}, {}× limit", name(s).replace('_', " "), self.factor),
        }
    }
}

/// The explicit vs implicit section.
pub(crate) struct Schemes;

impl Schemes {
    fn scene(scale: Scale) -> SceneSpec {
        let (count, box_mm, rays) = match scale {
            Scale::Full => (1000, 0.4, 20_000),
            Scale::Quick => (500, 0.3, 5_000),
            Scale::Tiny => (250, 0.3, 1_000),
        };
        let (y, x0, x1) = (0.5 * box_mm, 0.25 * box_mm, 0.75 * box_mm);
        SceneSpec::new(
            format!("heat_line_{count}"),
            "heat_line.toml",
            format!(
                "[pack]\nparticle_count = {count}\nbox_x_mm = {box_mm}\nbox_y_mm = {box_mm}\n[absorb]\nrays_per_position = {rays}\nscan_start_mm = [{x0}, {y}]\nscan_end_mm = [{x1}, {y}]\n"
            ),
        )
    }
}

impl Section for Schemes {
    const CHAPTER: &'static str = "## 4. Heat conduction (`heat`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let run = ctx.runner.run(Self::scene(ctx.scale))?;
        let out = |slot: &str| ctx.runner.output(&run, if slot == "particles" || slot == "domain" { "pack" } else { "absorb" }, slot);
        let (particles, domain, map, summary) = (out("particles")?, out("domain")?, out("absorption_map")?, out("absorb_summary")?);
        let (bed, modulus) = bed_from(&particles, &domain).map_err(err)?;
        let material = Material::load(&ctx.runner.scene_dir.join("../../data/materials/pa12.toml")).map_err(crate::pipeline::Error::from)?;
        let base = HeatParams { dwell_time_s: DWELL_S, ..HeatParams::default() };
        let cfg0 = HeatConfig::new(&base, &material).map_err(err)?;
        let src = source_from(&cfg0, &bed, &map, &summary).map_err(err)?;
        let sys = ThermalSystem::build(bed, cfg0.material.clone(), cfg0.network(modulus)).map_err(err)?;
        let end_s = src.end_time_s() + DWELL_S;
        let preheat = cfg0.preheat_k;
        let init = vec![PhaseState { temperature_k: preheat, melt_fraction: 0.0 }; sys.len()];
        let go = |scheme: Scheme, factor: f64| -> Result<(crate::thermal::RunSummary, f64), Error> {
            let p = match scheme {
                Scheme::Explicit => HeatParams { integrator: scheme, explicit_safety: factor, output_interval_s: end_s, ..base.clone() },
                _ => HeatParams { integrator: scheme, implicit_step_factor: factor, output_interval_s: end_s, ..base.clone() },
            };
            let cfg = HeatConfig::new(&p, &material).map_err(err)?;
            let s = crate::thermal::run(&sys, &src, &init, &cfg.run_params(end_s), &mut |_| {}).map_err(err)?;
            let peak = s.peaks.iter().map(|p| p.max_temperature_k).fold(f64::NEG_INFINITY, f64::max);
            Ok((s, peak))
        };
        let (rs, rpeak) = go(Scheme::CrankNicolson, REFERENCE_FACTOR)?;
        let t_ref: Vec<f64> = rs.final_states.iter().map(|s| s.temperature_k).collect();
        let rise = libm::sqrt(t_ref.iter().map(|t| (t - preheat) * (t - preheat)).sum::<f64>());
        let links = sys.links.len();
        let row = |scheme: Scheme, factor: f64, s: &crate::thermal::RunSummary, peak: f64| Row {
            scheme,
            factor,
            steps: s.steps,
            factorisations: s.factorisations,
            contact_updates: s.steps * links as u64,
            largest_step_s: s.largest_step_s,
            peak_k: peak,
            peak_error: ((peak - preheat) / (rpeak - preheat) - 1.0).abs(),
            field_error: libm::sqrt(s.final_states.iter().zip(&t_ref).map(|(a, b)| (a.temperature_k - b) * (a.temperature_k - b)).sum::<f64>()) / rise,
            imbalance_over_input: (s.ledger.imbalance_j / s.ledger.laser_input_j).abs(),
        };
        let reference = row(Scheme::CrankNicolson, REFERENCE_FACTOR, &rs, rpeak);
        let mut rows = Vec::new();
        for &f in &EXPLICIT_SAFETY {
            let (s, pk) = go(Scheme::Explicit, f)?;
            rows.push(row(Scheme::Explicit, f, &s, pk));
        }
        for scheme in [Scheme::BackwardEuler, Scheme::CrankNicolson] {
            for &f in &IMPLICIT_FACTORS {
                let (s, pk) = go(scheme, f)?;
                rows.push(row(scheme, f, &s, pk));
            }
        }
        Ok(Data { particles: sys.len(), links, end_s, limit_s: rs.initial_stability_limit_s, reference, rows })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "scheme",
            "factor",
            "steps",
            "factorisations",
            "contact_updates",
            "largest_step_s",
            "peak_temperature_k",
            "peak_rise_rel_error",
            "final_field_rel_l2_error",
            "ledger_imbalance_over_input",
        ]);
        for r in std::iter::once(&d.reference).chain(&d.rows) {
            t.push(vec![
                name(r.scheme).into(),
                r.factor.into(),
                r.steps.into(),
                r.factorisations.into(),
                r.contact_updates.into(),
                r.largest_step_s.into(),
                r.peak_k.into(),
                r.peak_error.into(),
                r.field_error.into(),
                r.imbalance_over_input.into(),
            ]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let floor = 1e-8;
        let pts = |s: Scheme| d.rows.iter().filter(|r| r.scheme == s).map(|r| (r.steps as f64, r.field_error.max(floor))).collect::<Vec<_>>();
        let lo = d.rows.iter().map(|r| r.steps as f64).fold(f64::INFINITY, f64::min);
        let hi = d.rows.iter().map(|r| r.steps as f64).fold(0.0, f64::max);
        vec![(
            NAME,
            Plot {
                title: format!("Heat integrators on a line scan ({} particles): error vs cost", d.particles),
                x_label: "cost: time steps [-]".into(),
                y_label: "final temperature field, relative L2 error vs reference [-]".into(),
                log_x: true,
                log_y: true,
                series: vec![
                    Series::new("explicit (safety 1, 0.5, 0.25)", pts(Scheme::Explicit), Style::LineMarkers),
                    Series::new("backward Euler (1, 10, 100, 1000 × limit)", pts(Scheme::BackwardEuler), Style::LineMarkers),
                    Series::new("Crank-Nicolson (1, 10, 100, 1000 × limit)", pts(Scheme::CrankNicolson), Style::LineMarkers),
                    Series::new("tolerance 1 %", vec![(lo, TOLERANCE), (hi, TOLERANCE)], Style::Dashed),
                ],
                ..Default::default()
            },
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let fine = d.rows.iter().filter(|r| r.scheme == Scheme::Explicit).last();
        let fine_err = fine.map_or(f64::NAN, |r| r.peak_error.max(r.field_error));
        let ok_agree = v.consistency(
            "H5",
            "explicit (safety 0.25) against the fine-step Crank–Nicolson reference on the line scan: worst of peak-rise and field error",
            format!("{:.2e}", fine_err),
            "≤ 1e-2",
            fine_err <= TOLERANCE,
        );
        let cheapest = d.rows.iter().filter(|r| r.within()).min_by_key(|r| (r.steps, r.factorisations));
        let ok_cheap = v.consistency(
            "H6",
            "a setting reaches 1 % on peak rise and final field; the one with the fewest steps",
            cheapest.map_or("none".into(), |r| format!("{} ({} steps)", r.label(), r.steps)),
            "exists",
            cheapest.is_some(),
        );
        let imb = std::iter::once(&d.reference).chain(&d.rows).map(|r| r.imbalance_over_input).fold(0.0, f64::max);
        let ok_ledger = v.consistency("H7", "energy ledger of every setting of the scheme study", format!("{imb:.1e} of the laser input"), "≤ 1e-9", imb <= 1e-9);
        let (fig, tab) = (figure_path(NAME), table_path(NAME));
        let s = &mut v.text;
        s.push_str(&format!(
            "### 4b. Explicit vs implicit integration\n\n![schemes]({fig})\n\n*Measures* the error and the cost of the \
             three integrators on a short line scan (scene `heat_line.toml`: {} particles, {} links; the default `[heat]` \
             with every effect on, a dwell of {} ms; {:.1} ms in all; not the full default scene, whose 1 s dwell makes the \
             fine reference too slow for the study). Reference: Crank–Nicolson at {REFERENCE_FACTOR} × the explicit \
             stability limit ({:.3e} s). Errors: of the peak temperature rise over the preheat, and the relative L2 of \
             the final temperature field (difference over the reference's rise). Cost on a deterministic axis: steps, \
             sparse factorisations, contact updates (steps × links); every step is also capped by the beam (a tenth of \
             its radius per step) and the output times, so implicit steps stay short while the beam is on. Wall time is \
             not reproducible and is not in this file: `make bench` times the explicit contact updates and the implicit \
             factorisation and solve. Table: `{tab}`.\n\n\
             | setting | steps | factorisations | contact updates | largest step [s] | peak T [K] | peak-rise error | field error |\n\
             |---|---|---|---|---|---|---|---|\n",
            d.particles,
            d.links,
            DWELL_S * 1e3,
            d.end_s * 1e3,
            d.limit_s
        ));
        for r in std::iter::once(&d.reference).chain(&d.rows) {
            s.push_str(&format!(
                "| {}{} | {} | {} | {} | {:.3e} | {:.3} | {:.2e} | {:.2e} |\n",
                r.label(),
                if std::ptr::eq(r, &d.reference) { " (reference)" } else { "" },
                r.steps,
                r.factorisations,
                r.contact_updates,
                r.largest_step_s,
                r.peak_k,
                r.peak_error,
                r.field_error
            ));
        }
        s.push_str(&format!(
            "\nExplicit at safety 0.25 agrees with the reference to {fine_err:.2e} — **{}**. Cheapest setting within 1 % on both \
             errors: {} — **{}**. Ledger of every run closes to {imb:.1e} of the laser input — **{}**. An implicit step \
             costs a numeric factorisation on top of the contact update, so fewer steps is cheaper only when the step \
             ratio outweighs that; `make bench` gives the per-step times.\n",
            verdict(ok_agree),
            cheapest.map_or("none".into(), |r| format!("{} with {} steps and {} factorisations", r.label(), r.steps, r.factorisations)),
            verdict(ok_cheap),
            verdict(ok_ledger),
        ));
        v
    }
}
