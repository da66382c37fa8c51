//! Section 2: optics. Mie against geometric-optics absorption efficiency over
//! size parameter for the material's constants, with the PA12 size classes of
//! the `particle_optics` artifact; the Fresnel curves of the `fresnel`
//! artifact; and the sensitivity of the Mie/geometric ratio to the unsourced α.

use super::beds::{bulk, log_spaced, min_max, pa12_bed};
use super::csv::Table;
use super::curves::{QAbsCurveRow, SensitivityRow, absorption_sensitivity, q_abs_curve};
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path};
use crate::optics::geometric::{q_abs_geometric, q_abs_geometric_polarised};
use crate::optics::size_classes::GEOMETRIC_TOLERANCE;
use crate::pipeline::table::f64s;

/// Tolerance of the geometric limit: Mie `Q_abs` at `x = 200` within 5 % of the
/// geometric value (edge and diffraction corrections scale as `x^{−2/3}` ≈ 3 %).
const GEOMETRIC_LIMIT_TOL: f64 = 0.05;

const CLASSES: &str = "size_classes";
const CURVE: &str = "qabs_curve";
const FIG_Q: &str = "qabs_mie_geometric";
const FIG_RATIO: &str = "qabs_ratio";
const FRESNEL: &str = "fresnel";
const SWEEP: &str = "alpha_sensitivity";
const FRESNEL_COLUMNS: [&str; 6] = ["r_s_in", "r_p_in", "r_in", "r_s_out", "r_p_out", "r_out"];

/// The section.
pub(crate) struct Optics;

/// One size class of the bed's `particle_optics` artifact.
pub(crate) struct Class {
    radius_m: f64,
    x: f64,
    fraction: f64,
    q_mie: f64,
    q_geo: f64,
    ratio: f64,
    /// A fresh (depolarised) geometric quadrature at the class radius.
    q_geo_recomputed: f64,
    /// Exact geometric optics (s and p apart) at the class radius.
    q_geo_pol: f64,
}

impl Class {
    /// Mie over exact geometric optics.
    fn ratio_pol(&self) -> f64 {
        self.q_mie / self.q_geo_pol
    }
}

pub(crate) struct Data {
    scene: String,
    n: f64,
    kappa: f64,
    alpha: f64,
    lambda: f64,
    theta_c: f64,
    classes: Vec<Class>,
    curve: Vec<QAbsCurveRow>,
    /// Fresnel angles and the six columns of [`FRESNEL_COLUMNS`].
    angles: Vec<f64>,
    fresnel: Vec<Vec<f64>>,
    sweep: Vec<SensitivityRow>,
}

/// Leading-order loss `1 − R` of unpolarised light inside a weakly absorbing
/// medium `m = n + iκ` totally reflected at its boundary with vacuum, at the
/// internal angle `θ` beyond the critical angle (`n sinθ > 1`).
///
/// From the Fresnel coefficients in wavevector form (Born, M. & Wolf, E.,
/// *Principles of Optics*, 7th ed., Cambridge University Press, 1999, §1.5.2
/// and §1.5.4, doi:10.1017/CBO9781139644181), with the tangential wavenumber
/// `n sinθ`, the evanescent vacuum wave `k_z,v = i b`, `b = √(n²sin²θ − 1)`,
/// and `k_z,m = √(n²cos²θ − κ² + 2inκ) ≈ n cosθ + iκ/cosθ` to first order in
/// `κ`: `r = (q − ib)/(q + ib)` with `q = k_z,m` (s) or `q = k_z,m/m²` (p), so
/// `1 − |r|² = 4 b Im q / (Re q² + (Im q + b)²) ≈ 4 b Im q / (Re q² + b²)`:
/// `1 − R_s ≈ 4κb / ((n² − 1) cosθ)`,
/// `1 − R_p ≈ 4κb (1/cosθ − 2cosθ) / (cos²θ + n⁴sin²θ − n²)`,
/// and the unpolarised loss is their mean. The neglected terms are of relative
/// order `κ/(n cos²θ)`. A hand derivation, independent of the complex
/// arithmetic of `optics::fresnel::reflectance_complex_out`.
pub(crate) fn tir_loss_first_order(n: f64, kappa: f64, theta_rad: f64) -> (f64, f64) {
    let (s, c) = (libm::sin(theta_rad), libm::cos(theta_rad));
    let b = libm::sqrt((n * n * s * s - 1.0).max(0.0));
    let loss_s = 4.0 * kappa * b / ((n * n - 1.0) * c);
    let loss_p = 4.0 * kappa * b * (1.0 / c - 2.0 * c) / (c * c + n.powi(4) * s * s - n * n);
    (loss_s, loss_p)
}

/// Expansion parameter of [`tir_loss_first_order`]: `κ/(n cos²θ)`.
fn tir_expansion_parameter(n: f64, kappa: f64, theta_rad: f64) -> f64 {
    let c = libm::cos(theta_rad);
    kappa / (n * c * c)
}

/// Largest expansion parameter at which O2 compares.
const TIR_EPS_MAX: f64 = 0.1;

/// O2 tolerance on |relative error of 1 − R| in units of ε. The first
/// neglected term of the s loss is −2δb/(n² − 1) with δ = κ/cosθ = ε n cosθ,
/// and max over θ of 2n cosθ b/(n² − 1) is 1, so it is at most ε; the p term,
/// 2|Im q| b/(Re q² + b²), is smaller at n = 1.5; the second-order remainder
/// (≈ δ²/(n² − 1) ≤ 2ε² at n = 1.5, estimated, not bounded) is below 0.2 ε at ε ≤ 0.1.
const TIR_TOL_OVER_EPS: f64 = 1.2;

/// O2: the artifact's unpolarised `1 − R_out` beyond the critical angle
/// against [`tir_loss_first_order`].
struct TirComparison {
    compared: usize,
    skipped: usize,
    /// Worst |relative deviation| / ε over the compared angles.
    worst_over_eps: f64,
    loss_min: f64,
    loss_max: f64,
    /// The compared angle nearest 50° [deg] and 1 − R there.
    near_50_deg: f64,
    loss_near_50: f64,
    /// Largest R_p − 1 of the artifact over the compared angles, 0 if none.
    rp_excess: f64,
}

fn tir_comparison(n: f64, kappa: f64, theta_c: f64, angles: &[f64], r_out: &[f64], r_p_out: &[f64]) -> TirComparison {
    let mut t = TirComparison {
        compared: 0,
        skipped: 0,
        worst_over_eps: 0.0,
        loss_min: f64::INFINITY,
        loss_max: 0.0,
        near_50_deg: f64::NAN,
        loss_near_50: f64::NAN,
        rp_excess: 0.0,
    };
    let mut best_50 = f64::INFINITY;
    for (i, &th) in angles.iter().enumerate() {
        if th <= theta_c + 1e-9 {
            continue;
        }
        let eps = tir_expansion_parameter(n, kappa, th);
        if !(eps <= TIR_EPS_MAX) {
            t.skipped += 1;
            continue;
        }
        let (ls, lp) = tir_loss_first_order(n, kappa, th);
        let first = 0.5 * (ls + lp);
        let loss = 1.0 - r_out[i];
        let dev = ((loss - first) / first).abs() / eps;
        t.worst_over_eps = t.worst_over_eps.max(if dev.is_nan() { f64::INFINITY } else { dev });
        t.loss_min = t.loss_min.min(loss);
        t.loss_max = t.loss_max.max(loss);
        t.rp_excess = t.rp_excess.max(r_p_out[i] - 1.0);
        t.compared += 1;
        let d50 = (th.to_degrees() - 50.0).abs();
        if d50 < best_50 {
            best_50 = d50;
            t.near_50_deg = th.to_degrees();
            t.loss_near_50 = loss;
        }
    }
    t
}

impl Section for Optics {
    const CHAPTER: &'static str = "## 2. Optics (`optics`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let bed = pa12_bed(ctx)?;
        let b = |k: &str| bulk(ctx, &bed, k);
        let (n, kappa, alpha, lambda, theta_c) =
            (b("n")?, b("kappa")?, b("absorption_coeff_per_m")?, b("wavelength_m")?, b("critical_angle_rad")?);
        let po = ctx.runner.output(&bed, "optics", "particle_optics")?;
        let col = |k: &str| f64s(&po, "particle_optics", k).map(<[f64]>::to_vec);
        let (radius, x, frac, q_mie, q_geo, ratio) =
            (col("radius_m")?, col("size_parameter")?, col("number_fraction")?, col("q_abs")?, col("q_abs_geometric")?, col("q_abs_ratio")?);
        let classes = (0..radius.len())
            .map(|i| Class {
                radius_m: radius[i],
                x: x[i],
                fraction: frac[i],
                q_mie: q_mie[i],
                q_geo: q_geo[i],
                ratio: ratio[i],
                q_geo_recomputed: q_abs_geometric(n, alpha * radius[i], GEOMETRIC_TOLERANCE),
                q_geo_pol: q_abs_geometric_polarised(n, alpha * radius[i], GEOMETRIC_TOLERANCE),
            })
            .collect();
        let curve = q_abs_curve(n, alpha, lambda, &log_spaced(1.0, 200.0, ctx.spec.curve_points))?;
        let fr = ctx.runner.output(&bed, "optics", "fresnel")?;
        let angles = f64s(&fr, "fresnel", "angle_rad")?.to_vec();
        let fresnel = FRESNEL_COLUMNS.iter().map(|k| f64s(&fr, "fresnel", k).map(<[f64]>::to_vec)).collect::<Result<_, _>>()?;
        let sweep = absorption_sensitivity(n, lambda, &radius, ctx.spec.sweep_points)?;
        if curve.is_empty() {
            return Err(Error::Missing("empty Q_abs curve".into()));
        }
        Ok(Data { scene: bed.spec.name.clone(), n, kappa, alpha, lambda, theta_c, classes, curve, angles, fresnel, sweep })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut cls = Table::new(&[
            "radius_m",
            "size_parameter",
            "number_fraction",
            "q_abs_mie",
            "q_abs_geometric",
            "ratio",
            "q_abs_geometric_recomputed",
            "q_abs_geometric_polarised",
            "ratio_polarised",
        ]);
        for c in &d.classes {
            cls.push(vec![
                c.radius_m.into(),
                c.x.into(),
                c.fraction.into(),
                c.q_mie.into(),
                c.q_geo.into(),
                c.ratio.into(),
                c.q_geo_recomputed.into(),
                c.q_geo_pol.into(),
                c.ratio_pol().into(),
            ]);
        }
        let mut curve = Table::new(&["size_parameter", "radius_m", "q_abs_mie", "q_abs_geometric", "q_abs_geometric_polarised", "ratio_polarised"]);
        for r in &d.curve {
            curve.push(vec![r.size_parameter.into(), r.radius_m.into(), r.q_abs_mie.into(), r.q_abs_geometric.into(), r.q_abs_geometric_polarised.into(), r.ratio.into()]);
        }
        let mut ft = Table::new(&["angle_deg", "r_s_in", "r_p_in", "r_in", "r_s_out", "r_p_out", "r_out"]);
        for i in 0..d.angles.len() {
            let mut row = vec![d.angles[i].to_degrees().into()];
            row.extend(d.fresnel.iter().map(|c| c[i].into()));
            ft.push(row);
        }
        let mut st = Table::new(&["absorption_coeff_per_m", "penetration_depth_m", "kappa", "radius_m", "size_parameter", "q_abs_mie", "q_abs_geometric", "q_abs_geometric_polarised", "ratio_polarised"]);
        for r in &d.sweep {
            st.push(vec![
                r.absorption_coeff_per_m.into(),
                r.penetration_depth_m.into(),
                r.kappa.into(),
                r.radius_m.into(),
                r.size_parameter.into(),
                r.q_abs_mie.into(),
                r.q_abs_geometric.into(),
                r.q_abs_geometric_polarised.into(),
                r.ratio.into(),
            ]);
        }
        vec![(CLASSES, cls), (CURVE, curve), (FRESNEL, ft), (SWEEP, st)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let (n, kappa, alpha) = (d.n, d.kappa, d.alpha);
        let rows = &d.curve;
        let fig_q = Plot {
            title: format!("Q_abs of a PA12 sphere, m = {n} + {kappa:.3e}i (α = {:.0} /mm)", alpha * 1e-3),
            x_label: "size parameter x = 2πa/λ".into(),
            y_label: "absorption efficiency Q_abs".into(),
            log_x: true,
            series: vec![
                Series::new("Mie", rows.iter().map(|r| (r.size_parameter, r.q_abs_mie)).collect(), Style::Line),
                Series::new("geometric optics (exact: s and p apart)", rows.iter().map(|r| (r.size_parameter, r.q_abs_geometric_polarised)).collect(), Style::Dashed),
                Series::new("PA12 size classes (particle_optics, Mie)", d.classes.iter().map(|c| (c.x, c.q_mie)).collect(), Style::Markers),
            ],
            x_range: Some((1.0, 200.0)),
            ..Default::default()
        };
        let fig_r = Plot {
            title: "Isolated sphere: Mie / exact geometric-optics Q_abs".into(),
            x_label: "size parameter x = 2πa/λ".into(),
            y_label: "Q_abs(Mie) / Q_abs(geometric, s and p)".into(),
            log_x: true,
            series: vec![
                Series::new("ratio", rows.iter().map(|r| (r.size_parameter, r.ratio)).collect(), Style::Line),
                Series::new("PA12 size classes", d.classes.iter().map(|c| (c.x, c.ratio_pol())).collect(), Style::Markers),
                Series::new("1", vec![(1.0, 1.0), (200.0, 1.0)], Style::Dashed),
            ],
            x_range: Some((1.0, 200.0)),
            ..Default::default()
        };
        let labels = ["R_s air→PA12", "R_p air→PA12", "R air→PA12 (unpolarised)", "R_s PA12→air", "R_p PA12→air", "R PA12→air (unpolarised)"];
        let styles = [Style::Dashed, Style::Dashed, Style::Line, Style::Dashed, Style::Dashed, Style::Line];
        let ang = &d.angles;
        let fig_f = Plot {
            title: format!("Fresnel reflectance, n = {n}, κ = {kappa:.3e} (critical angle {:.2}°)", d.theta_c.to_degrees()),
            x_label: "angle of incidence [deg]".into(),
            y_label: "reflectance".into(),
            series: (0..6).map(|k| Series::new(labels[k], (0..ang.len()).map(|i| (ang[i].to_degrees(), d.fresnel[k][i])).collect(), styles[k])).collect(),
            x_range: Some((0.0, 90.0)),
            y_range: Some((0.0, 1.05)),
            ..Default::default()
        };
        let k = d.classes.len();
        let pick: Vec<usize> = if k >= 3 { vec![0, k / 2, k - 1] } else { (0..k).collect() };
        let mut series: Vec<Series> = pick
            .iter()
            .map(|&c| {
                Series::new(
                    format!("a = {:.1} µm (x = {:.1})", d.classes[c].radius_m * 1e6, d.classes[c].x),
                    d.sweep.iter().skip(c).step_by(k).map(|r| (r.penetration_depth_m * 1e6, r.ratio)).collect(),
                    Style::LineMarkers,
                )
            })
            .collect();
        let (lo, hi) = min_max(d.sweep.iter().map(|r| r.ratio));
        series.push(Series::new(format!("material 1/α = {:.0} µm (assumption)", 1e6 / alpha), vec![(1e6 / alpha, lo), (1e6 / alpha, hi)], Style::Dashed));
        let fig_s = Plot {
            title: "Sensitivity of Mie/geometric Q_abs (isolated sphere) to the bulk α".into(),
            x_label: "bulk penetration depth 1/α [µm]".into(),
            y_label: "Q_abs(Mie) / Q_abs(geometric, s and p)".into(),
            log_x: true,
            series,
            ..Default::default()
        };
        vec![(FIG_Q, fig_q), (FIG_RATIO, fig_r), (FRESNEL, fig_f), (SWEEP, fig_s)]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let (n, kappa, alpha, lambda) = (d.n, d.kappa, d.alpha, d.lambda);
        let cols = &d.fresnel;
        let ang = &d.angles;
        let r0 = ((n - 1.0) * (n - 1.0) + kappa * kappa) / ((n + 1.0) * (n + 1.0) + kappa * kappa);
        let d0 = (cols[2][0] - r0).abs().max((cols[0][0] - cols[1][0]).abs());
        v.consistency("O1", "Fresnel artifact at normal incidence: R = ((n−1)²+κ²)/((n+1)²+κ²), R_s = R_p", format!("{d0:.1e}"), "≤ 1e-12", d0 <= 1e-12);
        let tir = tir_comparison(n, kappa, d.theta_c, ang, &cols[5], &cols[4]);
        v.validation(
            "O2",
            "beyond the critical angle: 1 − R(PA12→air) of the `fresnel` artifact (complex index) against the first-order \
             expansion in κ, 4κb/cosθ · [1/(n²−1) + (1/cosθ − 2cosθ)/(cos²θ + n⁴sin²θ − n²)]/2, b = √(n²sin²θ − 1)",
            format!(
                "worst |Δ(1−R)|/(1−R)₁ / ε = {:.2} over {} angles (1 − R = {:.2e} … {:.2e})",
                tir.worst_over_eps, tir.compared, tir.loss_min, tir.loss_max
            ),
            "|Δ(1−R)|/(1−R)₁ ≤ 1.2 ε, ε = κ/(n cos²θ) (first neglected order ≤ ε, + second order), at every angle with ε ≤ 0.1",
            tir.compared > 0 && tir.worst_over_eps <= TIR_TOL_OVER_EPS,
        );
        let last = d.curve[d.curve.len() - 1];
        v.validation(
            "O3",
            "geometric limit: Mie Q_abs against exact (s, p) geometric optics at x = 200",
            format!("{:.4}", last.ratio),
            "|ratio − 1| ≤ 0.05",
            (last.ratio - 1.0).abs() <= GEOMETRIC_LIMIT_TOL,
        );
        let worst_consistency = d.classes.iter().map(|c| ((c.q_geo_recomputed - c.q_geo) / c.q_geo_recomputed).abs()).fold(0.0f64, f64::max);
        v.consistency(
            "O4",
            "particle_optics artifact: its geometric Q_abs equals a fresh call of the same quadrature at each class radius",
            format!("{worst_consistency:.1e} (relative)"),
            "≤ 1e-12",
            worst_consistency <= 1e-12,
        );

        // Absorbed power of a class ∝ its number × r² × Q: the ratio of the
        // bed's total absorbed powers is the mean ratio weighted by f r² Q_geo.
        let w = |c: &Class| c.fraction * c.radius_m * c.radius_m;
        let power_ratio = d.classes.iter().map(|c| w(c) * c.q_mie).sum::<f64>() / d.classes.iter().map(|c| w(c) * c.q_geo_pol).sum::<f64>();
        let (rmin, rmax) = min_max(d.classes.iter().map(Class::ratio_pol));
        let depol = d.classes.iter().map(|c| (c.q_geo - c.q_geo_pol) / c.q_geo_pol).fold(0.0f64, |a, v| a.max(v.abs()));
        let (fig_q, fig_r, fig_f, fig_s) = (figure_path(FIG_Q), figure_path(FIG_RATIO), figure_path(FRESNEL), figure_path(SWEEP));
        let (t_cls, t_curve, t_fr, t_sw) = (table_path(CLASSES), table_path(CURVE), table_path(FRESNEL), table_path(SWEEP));
        let s = &mut v.text;
        s.push_str(&format!(
            "Material constants (from the `optics_bulk` artifact of scene `{}`): n = {n} (assumption), α = {:.4e} 1/m \
             (1/α = {:.1} µm, assumption), λ = {:.2} µm, κ = αλ/(4π) = {kappa:.4e}.\n\n",
            d.scene,
            alpha,
            1e6 / alpha,
            lambda * 1e6
        ));
        s.push_str(&format!(
            "![Q_abs]({fig_q})\n\n![ratio]({fig_r})\n\n*Compares* the Mie absorption efficiency of an isolated sphere \
             (Wiscombe downward recurrence, `optics::mie`) with the exact geometric-optics value (`optics::geometric`, s \
             and p polarisations summed separately, as a sphere never mixes them) at the same n and α over x = 1…200 \
             (`{t_curve}`); the markers are the {} size classes of the PA12 bed from its `particle_optics` artifact \
             (`{t_cls}`). The artifact's geometric column is the depolarised quadrature (one unpolarised R at every \
             crossing, the model the tracer implements); it differs from the exact value by at most {:.2} % at these \
             classes.\n\n",
            d.classes.len(),
            depol * 100.0
        ));
        s.push_str(
            "| class radius [µm] | x | number fraction | Q_abs Mie | Q_abs geometric (s, p) | Q_abs geometric (depolarised) | Mie/geometric (s, p) |\n|---|---|---|---|---|---|---|\n",
        );
        for c in &d.classes {
            s.push_str(&format!(
                "| {:.2} | {:.2} | {:.3} | {:.4} | {:.4} | {:.4} | {:.4} |\n",
                c.radius_m * 1e6,
                c.x,
                c.fraction,
                c.q_mie,
                c.q_geo_pol,
                c.q_geo,
                c.ratio_pol()
            ));
        }
        let verb = |r: f64| if r >= 1.0 { format!("{:.1} % more", (r - 1.0) * 100.0) } else { format!("{:.1} % less", (1.0 - r) * 100.0) };
        s.push_str(&format!(
            "\nFor isolated spheres of the PA12 size classes the Mie Q_abs is between {} and {} than the exact \
             geometric-optics one; weighted by absorbed power (number × r² × Q), the Mie/geometric ratio of the \
             classes' total absorption is {:.4}. At x = 200 the ratio is {:.4}. This is a statement about isolated \
             spheres only. In the bed, grains of x ≈ {:.0}–{:.0} touch, with gaps far below λ, so they scatter \
             dependently: isolated-sphere Mie does not apply to them as such, and the ratio is not shown to be a \
             correction the tracer could apply. What it does show is the size of the error geometric optics, and so \
             the tracer, makes for one isolated grain of this size at the assumed n and α.\n\n",
            verb(rmin),
            verb(rmax),
            power_ratio,
            last.ratio,
            d.classes.first().map_or(f64::NAN, |c| c.x),
            d.classes.last().map_or(f64::NAN, |c| c.x)
        ));
        s.push_str(&format!(
            "![Fresnel]({fig_f})\n\n*Shows* the Fresnel reflectances of the `fresnel` artifact (`{t_fr}`), entering and \
             leaving the particle, s, p and unpolarised; critical angle {:.2}°. Normal incidence R = {:.5}.\n\n",
            d.theta_c.to_degrees(),
            cols[2][0]
        ));
        s.push_str(&format!(
            "Beyond the critical angle the reflection from inside is total only for κ = 0: with κ = {kappa:.4e} the \
             `fresnel` artifact (complex index, evanescent wave in air) gives 1 − R between {:.2e} and {:.2e} at the {} \
             angles where the expansion holds ({:.4} at {:.0}°). O2 compares it with the first-order expansion of the \
             complex Fresnel coefficients in κ, derived by hand (a different method from the artifact's complex \
             arithmetic; the formula is in the summary and in `tir_loss_first_order`); the neglected terms are of \
             relative order ε = κ/(n cos²θ), the expansion parameter of √(n²cos²θ − κ² + 2inκ), and the first \
             neglected term is at most ε in relative size (for s: 2δb/(n² − 1) with δ = κ/cosθ, whose maximum over θ \
             is ε; p is smaller), so the tolerance at each angle is 1.2 ε, the 0.2 ε for the second-order remainder \
             (estimated, not bounded); the worst deviation is {:.2} ε, and a reflectance set to 1 would deviate by \
             1/ε ≥ 10 ε. The {} angles nearer grazing incidence (ε > 0.1) are \
             not compared: the expansion does not hold there. Largest R_p − 1 of the artifact over the compared angles: \
             {:.1e} (R_p may exceed 1 just beyond the critical angle, where 1 − R_p changes sign with \
             1/cosθ − 2cosθ); an inhomogeneous incident wave in an absorbing medium allows this (the \
             incident and reflected Poynting fluxes interfere), and the unpolarised R stays below 1. The tracer \
             uses the real-index Fresnel law (`optics::fresnel::reflectance`, R = 1 beyond the critical angle): the \
             complex-index loss of its totally reflected rays is not modelled.\n\n",
            tir.loss_min,
            tir.loss_max,
            tir.compared,
            tir.loss_near_50,
            tir.near_50_deg,
            tir.worst_over_eps,
            tir.skipped,
            tir.rp_excess
        ));
        let k = d.classes.len();
        let at = |a_target: f64, c: usize| {
            d.sweep
                .iter()
                .skip(c)
                .step_by(k)
                .min_by(|p, q| (p.absorption_coeff_per_m / a_target).ln().abs().total_cmp(&(q.absorption_coeff_per_m / a_target).ln().abs()))
                .map(|r| r.ratio)
                .unwrap_or(f64::NAN)
        };
        let (lo, hi) = min_max(d.sweep.iter().map(|r| r.ratio));
        let mid = k / 2;
        s.push_str(&format!(
            "![alpha sensitivity]({fig_s})\n\n*Sweeps* α from 1/(1 mm) to 1/(10 µm) (α is an assumption of the material \
             file) at the size-class radii (`{t_sw}`). For the median class (a = {:.1} µm) the isolated-sphere \
             Mie/geometric ratio is {:.4} at 1/α = 1 mm and {:.4} at 1/α = 10 µm; over the whole sweep and all classes \
             it spans {:.4}–{:.4}.\n",
            d.classes[mid].radius_m * 1e6,
            at(1e3, mid),
            at(1e5, mid),
            lo,
            hi
        ));
        v.assumptions.push(format!(
            "Optics: n = {n} and α = {alpha:.4e} 1/m of `data/materials/pa12.toml` are `assumption`s (no sourced PA12 values \
             at 10.6 µm); the α sweep shows the sensitivity."
        ));
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::complex::Complex;
    use crate::optics::fresnel::{critical_angle_rad, reflectance_complex_out};

    /// The hand expansion against the complex Fresnel coefficients: its
    /// relative error is of order ε = κ/(n cos²θ), so it falls tenfold with κ
    /// (a wrong first-order coefficient would leave an error that does not).
    #[test]
    fn first_order_tir_loss_matches_complex_fresnel_to_order_epsilon() {
        for n in [1.3, 1.5, 2.0] {
            let tc = critical_angle_rad(n, 1.0).unwrap();
            for frac in [0.05, 0.3, 0.6] {
                let th = tc + frac * (1.2 - tc);
                // s and p apart (the unpolarised first-order loss changes
                // sign near the critical angle for n ≳ 1.9); p is skipped
                // where its first-order loss passes through zero.
                let c = libm::cos(th);
                let p_ok = (1.0 / c - 2.0 * c).abs() > 0.1;
                let rel = |kappa: f64| {
                    let (ls, lp) = tir_loss_first_order(n, kappa, th);
                    let o = reflectance_complex_out(Complex::new(n, kappa), c);
                    let es = ((1.0 - o.r_s - ls) / ls).abs();
                    let ep = if p_ok { ((1.0 - o.r_p - lp) / lp).abs() } else { 0.0 };
                    es.max(ep)
                };
                let eps = tir_expansion_parameter(n, 1e-3, th);
                let (r1, r2) = (rel(1e-3), rel(1e-4));
                assert!(r1 <= TIR_TOL_OVER_EPS * eps, "n {n} θ {th}: {r1} > 1.2 ε, ε = {eps}");
                assert!(r2 < 0.2 * r1 + 1e-9, "n {n} θ {th}: error {r1} → {r2} does not fall with κ");
            }
        }
    }

    /// O2 fails on a reflectance set to 1 (the old check's premise).
    #[test]
    fn tir_comparison_rejects_total_reflection() {
        let (n, kappa) = (1.5, 8e-3);
        let tc = critical_angle_rad(n, 1.0).unwrap();
        let angles: Vec<f64> = (0..=90).map(|d| (d as f64).to_radians()).collect();
        let ones = vec![1.0; angles.len()];
        assert!(tir_comparison(n, kappa, tc, &angles, &ones, &ones).worst_over_eps > TIR_TOL_OVER_EPS);
        let m = Complex::new(n, kappa);
        let (r, rp): (Vec<f64>, Vec<f64>) = angles
            .iter()
            .map(|&a| {
                let o = reflectance_complex_out(m, libm::cos(a));
                (o.unpolarized(), o.r_p)
            })
            .unzip();
        let t = tir_comparison(n, kappa, tc, &angles, &r, &rp);
        assert!(t.compared > 20 && t.skipped > 0 && t.worst_over_eps <= TIR_TOL_OVER_EPS, "{} {} {}", t.compared, t.skipped, t.worst_over_eps);
    }
}
