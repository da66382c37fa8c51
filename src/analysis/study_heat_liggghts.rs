//! Study: heat conduction through a frozen bed against LIGGGHTS-PUBLIC 3.8
//! (another code). The pbfsim side runs the pipeline (`import` of LIGGGHTS'
//! step-0 dump with its temperatures → `heat`, contact conduction only with
//! the LIGGGHTS conductance form and the lens contact radius, explicit at
//! LIGGGHTS' step); the LIGGGHTS side is the stored series of
//! `data/reference/liggghts_conduction/` (made by `fix heat/gran/conduction`,
//! `area_correction no`, from the same scene's parameters; its README gives
//! the version, script and command), so the study needs no LIGGGHTS.
//!
//! Shape: compute, then table, then figure, then verdict.

use super::csv::Table;
use super::liggghts::{self, Comparison, REFERENCE_DIR, SERIES_FILE};
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path, verdict};

const NAME: &str = "heat_liggghts";
/// Per-particle agreement asked for, as a fraction of the initial span: the
/// two codes step the same forward-Euler update with the same conductances,
/// so what is left is round-off; a missing contact or a √π in the
/// conductance would give 1e-3 or more.
const TOLERANCE: f64 = 1e-9;

pub(crate) struct Data {
    pub comparison: Comparison,
    pub contacts: f64,
    pub time_step_s: f64,
    /// LIGGGHTS' `area_correction yes` over pbfsim's `hertz_corrected`
    /// conductance, two spheres of the bed's mean radius at a real overlap
    /// of 1e-4 of it.
    pub correction_ratio: f64,
    pub mean_radius_m: f64,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("heat vs LIGGGHTS: {e}"))
}

/// The LIGGGHTS comparison section.
pub(crate) struct AgainstLiggghts;

impl Section for AgainstLiggghts {
    const CHAPTER: &'static str = "## 4. Heat conduction (`heat`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let dir = ctx.runner.scene_dir.join(REFERENCE_DIR);
        let path = dir.join(SERIES_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| Error::Io { path: path.clone(), source })?;
        let reference = liggghts::parse_series_csv(&text).map_err(err)?;
        let run = ctx.runner.run(liggghts::pbfsim_scene())?;
        let frames = ctx.runner.output(&run, "heat", "thermal_frames")?;
        let ours = liggghts::frames_history(&frames)?;
        let comparison = liggghts::compare(&ours, &reference).map_err(err)?;
        let contacts = run.report_f64("heat", "contacts")?;
        let particles = ctx.runner.output(&run, "import", "particles")?;
        let radii = crate::pipeline::table::f64s(&particles, "particles", "radius_m")?;
        let mean_radius_m = radii.iter().sum::<f64>() / radii.len().max(1) as f64;
        let params = liggghts::scene_heat_params(&ctx.runner.scene_dir.join(liggghts::SCENE_FILE)).map_err(err)?;
        Ok(Data {
            comparison,
            contacts,
            time_step_s: params.time_step_s.unwrap_or(f64::NAN),
            correction_ratio: liggghts::area_correction_ratio(mean_radius_m, mean_radius_m, 1e-4 * mean_radius_m),
            mean_radius_m,
        })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "time_s",
            "rms_difference_over_span",
            "max_difference_over_span",
            "hot_mean_pbfsim_k",
            "hot_mean_liggghts_k",
            "cold_mean_pbfsim_k",
            "cold_mean_liggghts_k",
        ]);
        for r in &d.comparison.rows {
            t.push(vec![
                r.time_s.into(),
                r.rms_over_span.into(),
                r.max_over_span.into(),
                r.hot_mean_pbfsim_k.into(),
                r.hot_mean_liggghts_k.into(),
                r.cold_mean_pbfsim_k.into(),
                r.cold_mean_liggghts_k.into(),
            ]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let rows = &d.comparison.rows;
        let pts = |f: &dyn Fn(&liggghts::TimeRow) -> f64| rows.iter().map(|r| (r.time_s, f(r))).collect::<Vec<_>>();
        vec![(
            NAME,
            Plot {
                title: format!("Frozen-bed conduction, pbfsim vs LIGGGHTS 3.8 ({} particles)", d.comparison.particles),
                x_label: "time [s]".into(),
                y_label: "mean temperature of the slab [K]".into(),
                series: vec![
                    Series::new("hot lower slab, LIGGGHTS", pts(&|r| r.hot_mean_liggghts_k), Style::Markers),
                    Series::new("hot lower slab, pbfsim", pts(&|r| r.hot_mean_pbfsim_k), Style::Line),
                    Series::new("cold upper part, LIGGGHTS", pts(&|r| r.cold_mean_liggghts_k), Style::Markers),
                    Series::new("cold upper part, pbfsim", pts(&|r| r.cold_mean_pbfsim_k), Style::Line),
                ],
                ..Default::default()
            },
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let c = &d.comparison;
        let worst = c.rows.iter().map(|r| r.max_over_span).fold(0.0, f64::max);
        let worst_rms = c.rows.iter().map(|r| r.rms_over_span).fold(0.0, f64::max);
        let ok = v.validation(
            "HL1",
            "frozen-bed contact conduction against LIGGGHTS 3.8 (fix heat/gran/conduction): largest per-particle temperature difference over all output times, over the initial span",
            format!("{worst:.2e} (RMS ≤ {worst_rms:.2e})"),
            "≤ 1e-9",
            worst <= TOLERANCE,
        );
        let last = c.rows.last();
        let moved = last.map_or(0.0, |r| (c.rows[0].hot_mean_liggghts_k - r.hot_mean_liggghts_k) / c.span_k);
        let ok_moved = v.consistency(
            "HL2",
            "the LIGGGHTS comparison is not of a field at rest: fall of the hot slab's mean temperature over the run, over the span",
            format!("{moved:.3}"),
            "≥ 0.1",
            moved >= 0.1,
        );
        let (fig, tab) = (figure_path(NAME), table_path(NAME));
        let s = &mut v.text;
        s.push_str(&format!(
            "### 4d. Against LIGGGHTS (another code)\n\n![pbfsim vs LIGGGHTS]({fig})\n\n*Compares* pbfsim's `heat` with \
             LIGGGHTS-PUBLIC 3.8 (`fix heat/gran/conduction`) on one frozen bed: {} PA12 particles packed by `pack` \
             (scene `liggghts_conduction.toml`), {} contacts, the particles below the median centre height at the preheat \
             + {} K, the rest at the preheat (span {} K). Both: density, constant cp and k_s (0.238 W/(m K), the 170 °C \
             value), contact conduction only with H = 4 k_i k_j/(k_i + k_j) √A and A the intersection circle of the two \
             spheres (pbfsim `contact_conductance = \"liggghts\"`, `contact_radius = \"lens\"`; LIGGGHTS `area_correction \
             no`), no gas, no losses, adiabatic floor, forward Euler at the same step ({} s). The pbfsim side is the \
             pipeline: `import` of LIGGGHTS' step-0 dump, whose per-atom `f_Temp` becomes `particles.temperature_k`, then \
             `heat` with `initial_temperature = \"bed\"`. The LIGGGHTS side is the stored series \
             (`data/reference/liggghts_conduction/`, with the exact script, the command and the version in its README); \
             `tests/heat_liggghts.rs` reruns LIGGGHTS when it is installed. Table: `{tab}`.\n\n\
             | t [s] | RMS ΔT / span | max ΔT / span | hot slab mean, pbfsim / LIGGGHTS [K] | cold part mean, pbfsim / LIGGGHTS [K] |\n\
             |---|---|---|---|---|\n",
            c.particles,
            d.contacts,
            liggghts::HOT_EXCESS_K,
            c.span_k,
            d.time_step_s
        ));
        for r in &c.rows {
            s.push_str(&format!(
                "| {:.3} | {:.2e} | {:.2e} | {:.6} / {:.6} | {:.6} / {:.6} |\n",
                r.time_s, r.rms_over_span, r.max_over_span, r.hot_mean_pbfsim_k, r.hot_mean_liggghts_k, r.cold_mean_pbfsim_k, r.cold_mean_liggghts_k
            ));
        }
        s.push_str(&format!(
            "\nLargest per-particle difference {worst:.2e} of the span — **{}**; the field moved (the hot slab's mean fell by \
             {moved:.3} of the span) — **{}**. The residual is round-off: the codes sum a particle's contact fluxes in \
             different orders. Not compared here: LIGGGHTS' `area_correction yes` takes the same intersection circle of \
             the overlap rescaled by (E*_sim/E*_orig)^(2/3), while pbfsim's `hertz_corrected` radius is the Hertz \
             a = √(R* δ_real); for equal spheres the intersection circle has a² ≈ 2 R* δ, so the LIGGGHTS-corrected \
             conductance is {:.4}× pbfsim's (spheres of the bed's mean radius {:.1} µm, real overlap 1e-4 of it; → √2 \
             for small overlaps). A bed run with the corrected options in both codes would differ by that factor in \
             every contact conductance.\n",
            verdict(ok),
            verdict(ok_moved),
            d.correction_ratio,
            d.mean_radius_m * 1e6
        ));
        v
    }
}
