//! Study: neck growth of PA12 doublets. The calibrated hot-stage model
//! (data/materials/pa12_hot_stage_fit.toml) and the best constant viscosity,
//! both through the `heat` stage's per-contact neck code, against the
//! measured x/R of sets A and B (data/experiments/).
//!
//! Shape: compute, then table, then figure, then verdict.

use super::csv::Table;
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path};

const NAME: &str = "neck_growth";
use crate::sinter::doublet::{self, DoubletPoint, DoubletViscosity, HotStageFit, Measured};

/// Tolerance of the reproduced RMS against the committed calibration.
const RMS_TOLERANCE: f64 = 1e-3;
/// Final x/R against the full-coalescence limit 2^{1/3}.
const FINAL_TOLERANCE: f64 = 0.02;
/// S4: the out-of-sample RMS on set A against the in-sample RMS on set B. A
/// calibration that transfers to another doublet of the same powder should
/// predict it about as well as it fits its own data; a factor 2 is a
/// conventional allowance for doublet-to-doublet scatter, not a physical bound.
const OUT_OF_SAMPLE_FACTOR: f64 = 2.0;
/// Model curve: output interval (s) and end (s).
const CURVE_DT_S: f64 = 0.1;
const CURVE_END_S: f64 = 15.0;

pub(crate) struct Curves {
    fit: HotStageFit,
    sets: [Measured; 2],
    /// Hot-stage model on A and B, and the constant viscosity on B.
    model: [Vec<DoubletPoint>; 2],
    constant_b: Vec<DoubletPoint>,
    rms: [f64; 2],
    rms_constant_b: f64,
}

fn compute() -> Result<Curves, crate::sinter::SinterError> {
    let fit = HotStageFit::committed()?;
    let sets = [Measured::set_a()?, Measured::set_b()?];
    let hot = DoubletViscosity::HotStage(fit.model);
    let constant = DoubletViscosity::Constant {
        viscosity_pa_s: fit.constant_viscosity_pa_s,
        surface_tension_n_per_m: fit.model.surface_tension_n_per_m,
    };
    let times = doublet::output_times(CURVE_END_S, CURVE_DT_S)?;
    Ok(Curves {
        model: [doublet::run_doublet(&hot, sets[0].radius_m, &times)?, doublet::run_doublet(&hot, sets[1].radius_m, &times)?],
        constant_b: doublet::run_doublet(&constant, sets[1].radius_m, &times)?,
        rms: [doublet::rms_x_over_r(&hot, &sets[0])?, doublet::rms_x_over_r(&hot, &sets[1])?],
        rms_constant_b: doublet::rms_x_over_r(&constant, &sets[1])?,
        fit,
        sets,
    })
}

fn table(c: &Curves) -> Table {
    let mut t = Table::new(&["series", "radius_m", "time_s", "x_over_r"]);
    let names = ["set_a", "set_b"];
    for (k, set) in c.sets.iter().enumerate() {
        for &(time, x) in &set.points {
            t.push(vec![format!("measured_{}", names[k]).into(), set.radius_m.into(), time.into(), x.into()]);
        }
    }
    for (k, curve) in c.model.iter().enumerate() {
        for p in curve {
            t.push(vec![format!("hot_stage_model_{}", names[k]).into(), c.sets[k].radius_m.into(), p.time_s.into(), p.x_over_r.into()]);
        }
    }
    for p in &c.constant_b {
        t.push(vec!["constant_viscosity_set_b".into(), c.sets[1].radius_m.into(), p.time_s.into(), p.x_over_r.into()]);
    }
    t
}

fn figure(c: &Curves) -> Plot {
    let xy = |v: &[DoubletPoint]| v.iter().map(|p| (p.time_s, p.x_over_r)).collect::<Vec<_>>();
    let limit = doublet::full_coalescence_x_over_r();
    Plot {
        title: "PA12 doublet neck growth: Pokluda law, hot-stage viscosity calibrated on set B".into(),
        x_label: "time t [s]".into(),
        y_label: "neck radius / particle radius x/R [-]".into(),
        series: vec![
            Series::new(format!("set A measured (R = {:.2} µm)", c.sets[0].radius_m * 1e6), c.sets[0].points.clone(), Style::Markers),
            Series::new(format!("set B measured (R = {:.2} µm)", c.sets[1].radius_m * 1e6), c.sets[1].points.clone(), Style::Markers),
            Series::new(format!("model, set A (RMS {:.3})", c.rms[0]), xy(&c.model[0]), Style::Line),
            Series::new(format!("model, set B (RMS {:.3})", c.rms[1]), xy(&c.model[1]), Style::Line),
            Series::new(
                format!("constant η = {:.0} Pa s, set B (RMS {:.3})", c.fit.constant_viscosity_pa_s, c.rms_constant_b),
                xy(&c.constant_b),
                Style::Dashed,
            ),
            Series::new("full coalescence 2^(1/3)", vec![(0.0, limit), (CURVE_END_S, limit)], Style::Dashed),
        ],
        x_range: Some((0.0, CURVE_END_S)),
        y_range: Some((0.0, 1.4)),
        ..Default::default()
    }
}

/// The neck-growth section of the study.
pub(crate) struct Sinter;

impl Section for Sinter {
    const CHAPTER: &'static str = "## 5. Sintering (`heat`, effect `sintering`)\n\n";
    type Data = Curves;

    fn compute(_ctx: &mut Ctx<'_>) -> Result<Curves, Error> {
        Ok(compute()?)
    }

    fn tables(c: &Curves) -> Vec<(&'static str, Table)> {
        vec![(NAME, table(c))]
    }

    fn figures(c: &Curves) -> Vec<(&'static str, Plot)> {
        vec![(NAME, figure(c))]
    }

    fn verdict(c: &Curves) -> Verdict {
        let mut v = Verdict::default();
        let (tab, fig) = (table_path(NAME), figure_path(NAME));
        let m = &c.fit.model;
        let limit = doublet::full_coalescence_x_over_r();
        let final_b = c.model[1].last().map_or(f64::NAN, |p| p.x_over_r);
        let final_dev = (final_b / limit - 1.0).abs();
        let d_a = (c.rms[0] - c.fit.rms_x_over_r_set_a).abs();
        let d_b = (c.rms[1] - c.fit.rms_x_over_r_set_b).abs();
        v.consistency(
            "S1",
            "hot-stage fit reproduces its committed RMS of x/R on sets A and B",
            format!("ΔRMS A {d_a:.1e}, B {d_b:.1e}"),
            "≤ 1e-3",
            d_a <= RMS_TOLERANCE && d_b <= RMS_TOLERANCE,
        );
        // S2 and S3 are properties of the law and of the fit on its own data.
        v.consistency(
            "S2",
            "model x/R at 15 s against full coalescence 2^(1/3) (the volume-conserving limit the Pokluda law is built to reach)",
            format!("{final_b:.4} ({:.2} %)", 100.0 * final_dev),
            "≤ 2 %",
            final_dev <= FINAL_TOLERANCE,
        );
        v.consistency(
            "S3",
            "hot-stage model (3 fitted parameters) fits its calibration set B better than the best constant viscosity (1 parameter), in sample",
            format!("RMS {:.4} vs {:.4}", c.rms[1], c.rms_constant_b),
            "model < constant",
            c.rms[1] < c.rms_constant_b,
        );
        let s4 = v.validation(
            "S4",
            "RMS of x/R on measured set A (not used for calibration) against the in-sample RMS on set B",
            format!("{:.4} = {:.1} × RMS B ({:.4})", c.rms[0], c.rms[0] / c.rms[1], c.rms[1]),
            "≤ 2 × RMS B (conventional allowance for doublet-to-doublet scatter)",
            c.rms[0] <= OUT_OF_SAMPLE_FACTOR * c.rms[1],
        );
        v.text = format!(
            "### 5a. Neck growth of PA12 doublets\n\n\
             Two equal spheres sinter by the Pokluda et al. (1997) law through the per-contact neck code of the heat \
             stage (`src/sinter`), with the contact temperature relaxing toward the stage temperature, \
             T(t) = T_s − (T_s − T₀) exp(−t/t_h), and Arrhenius viscosity. Calibrated on set B \
             (`data/materials/pa12_hot_stage_fit.toml`, `pbfsim sinter fit`): η_s = {:.1} Pa s at T_s = {:.2} K \
             (assumed), t_h = {:.3} s (at its bound of a third of the record), E_a = {:.1} kJ/mol (effective, for \
             T₀ = {:.2} K), γ = {} N/m.\n\n\
             | quantity | value |\n|---|---|\n\
             | RMS x/R, set A (validation) | {:.4} |\n| RMS x/R, set B (calibration) | {:.4} |\n\
             | best constant η on set B | {:.0} Pa s, RMS {:.4} |\n| model x/R at 15 s (set B radius) | {:.4} |\n\n\
             Out of sample the model calibrated on set B predicts set A with RMS {:.3}, {:.1} times its in-sample \
             error on B — **{}** (S4, ≤ 2×): set A grows more slowly and ends lower (x/R ≈ 1.08 at 10 s against 1.30 \
             for B). The stage temperature of neither doublet is recorded, and the PA12 melt viscosity depends \
             strongly on temperature and on powder ageing, so the two doublets probably sintered at different \
             effective viscosities; one η(T) with the same assumed stage temperature cannot predict both, and the \
             model is calibrated, not validated, for neck growth. S2 (the coalescence limit) and S3 (a better fit \
             with more parameters on the calibration data) are consistency checks. Figure [{fig}]({fig}), \
             table [{tab}]({tab}).\n",
            m.stage_viscosity_pa_s,
            m.stage_temperature_k,
            m.heating_time_constant_s,
            m.activation_energy_j_per_mol * 1e-3,
            m.initial_temperature_k,
            m.surface_tension_n_per_m,
            c.rms[0],
            c.rms[1],
            c.fit.constant_viscosity_pa_s,
            c.rms_constant_b,
            final_b,
            c.rms[0],
            c.rms[0] / c.rms[1],
            super::validate::verdict(s4),
        );
        v.assumptions.push(
            "Neck growth: the hot-stage temperature of the PA12 doublets is not recorded; T_s = 200 °C is assumed and \
             absorbed by the fitted effective activation energy; the neck starts as a point contact at the first \
             recorded time t = 0."
                .into(),
        );
        v
    }
}
