//! Section 3d: the effective penetration depth of the PA12 powder bed against
//! the bulk 1/α, an index-matched control and a continuum slab of φα.

use super::beds::{Ledger, bed_run, bulk, depth_profile, interior_solid_fraction, ledger, log_spaced, min_max, packing_scalar, pa12_bed, penetration_quantile, profile_quantile_depth, slab_quantile};
use super::csv::Table;
use super::scenes::{Overrides, SceneRun};
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path};

const NAME: &str = "penetration_depth";

/// The section.
pub(crate) struct Penetration;

/// One α of the penetration study.
pub(crate) struct Point {
    alpha: f64,
    bed_depth_m: f64,
    /// z(1 − 1/e) below the highest particle top.
    eff_m: f64,
    /// z(1 − e⁻²) − z(1 − e⁻¹): origin-free decay length.
    decay_m: f64,
    /// The same two for the index-matched control (n = 1).
    eff_n1_m: f64,
    decay_n1_m: f64,
    /// The same two for a continuum slab of φα as deep as the bed.
    slab_eff_m: f64,
    slab_decay_m: f64,
    l: Ledger,
}

pub(crate) struct Data {
    /// Refractive index of the PA12 runs.
    n: f64,
    phi: f64,
    mean_radius_m: f64,
    rows: Vec<Point>,
}

/// (z(1 − 1/e), decay length, depth of the deepest bin) of the profile of `run`.
fn quantiles(ctx: &Ctx<'_>, run: &SceneRun) -> Result<(f64, f64, f64), Error> {
    let p = depth_profile(ctx, run)?;
    let bin = p.bottom_m[0] - p.top_m[0];
    let (z1, z2) = (profile_quantile_depth(&p.fraction, bin, penetration_quantile()), profile_quantile_depth(&p.fraction, bin, 1.0 - libm::exp(-2.0)));
    Ok((z1, z2 - z1, p.bottom_m.last().copied().unwrap_or(0.0)))
}

impl Section for Penetration {
    const CHAPTER: &'static str = "## 3. Absorption (`absorb`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let rays = ctx.spec.uniform_rays;
        let bed = pa12_bed(ctx)?;
        let phi = interior_solid_fraction(ctx, &bed)?;
        let (q1, q2) = (penetration_quantile(), 1.0 - libm::exp(-2.0));
        let mut rows = Vec::new();
        for (i, &a) in log_spaced(1e3, 1e5, ctx.spec.alpha_points).iter().enumerate() {
            let mat = Overrides::new().set("material.absorption_coeff_per_mm", a * 1e-3);
            let run = bed_run(ctx, &format!("_alpha{i}"), mat.clone(), rays)?;
            let matched = bed_run(ctx, &format!("_alpha{i}_n1"), mat.set("material.refractive_index_n", 1.0), rays)?;
            let alpha = bulk(ctx, &run, "absorption_coeff_per_m")?;
            let (eff, decay, depth) = quantiles(ctx, &run)?;
            let (eff_n1, decay_n1, _) = quantiles(ctx, &matched)?;
            let beta = phi * alpha;
            let se = slab_quantile(beta, depth, q1);
            rows.push(Point {
                alpha,
                bed_depth_m: depth,
                eff_m: eff,
                decay_m: decay,
                eff_n1_m: eff_n1,
                decay_n1_m: decay_n1,
                slab_eff_m: se,
                slab_decay_m: slab_quantile(beta, depth, q2) - se,
                l: ledger(ctx, &run, 0)?,
            });
        }
        let mean_radius_m = 0.5 * packing_scalar(ctx, &bed, "mean_diameter_m")?;
        let n = bulk(ctx, &bed, "n")?;
        Ok(Data { n, phi, mean_radius_m, rows })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "absorption_coeff_per_m",
            "bulk_depth_m",
            "continuum_depth_m",
            "bed_depth_m",
            "effective_depth_m",
            "decay_length_m",
            "effective_depth_index_matched_m",
            "decay_length_index_matched_m",
            "continuum_slab_effective_depth_m",
            "continuum_slab_decay_length_m",
            "absorbed",
            "reflected",
            "transmitted",
        ]);
        for r in &d.rows {
            t.push(vec![
                r.alpha.into(),
                (1.0 / r.alpha).into(),
                (1.0 / (d.phi * r.alpha)).into(),
                r.bed_depth_m.into(),
                r.eff_m.into(),
                r.decay_m.into(),
                r.eff_n1_m.into(),
                r.decay_n1_m.into(),
                r.slab_eff_m.into(),
                r.slab_decay_m.into(),
                r.l.a.into(),
                r.l.r.into(),
                r.l.t.into(),
            ]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let um = |v: f64| v * 1e6;
        let line = |f: &dyn Fn(&Point) -> f64| -> Vec<(f64, f64)> { d.rows.iter().map(|r| (um(1.0 / r.alpha), um(f(r)))).collect() };
        vec![(
            NAME,
            Plot {
                title: "Effective penetration depth of the PA12 powder bed".into(),
                x_label: "bulk penetration depth 1/α [µm]".into(),
                y_label: "depth [µm]".into(),
                log_x: true,
                log_y: true,
                series: vec![
                    Series::new("powder δ_eff = z(1−1/e), n = 1.5", line(&|r| r.eff_m), Style::LineMarkers),
                    Series::new("powder decay length z(1−e⁻²) − z(1−e⁻¹)", line(&|r| r.decay_m), Style::LineMarkers),
                    Series::new("index-matched grains (n = 1): δ_eff", line(&|r| r.eff_n1_m), Style::LineMarkers),
                    Series::new("bulk 1/α", line(&|r| 1.0 / r.alpha), Style::Line),
                    Series::new(format!("continuum slab φα (φ = {:.3}), bed depth: δ_eff", d.phi), line(&|r| r.slab_eff_m), Style::Dashed),
                ],
                ..Default::default()
            },
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let (fig, tab) = (figure_path(NAME), table_path(NAME));
        let rows = &d.rows;
        let um = |v: f64| v * 1e6;
        let s = &mut v.text;
        s.push_str(&format!(
            "### 3d. Effective penetration depth\n\n![penetration depth]({fig})\n\n*Defines* the effective penetration \
             depth of the powder as δ_eff = z(1 − 1/e), the depth below the highest particle top above which a fraction \
             1 − 1/e of the absorbed power is absorbed (for a semi-infinite Beer–Lambert medium starting at z = 0 this is \
             its 1/α), and, because the ragged top of a powder makes any depth origin arbitrary, also the origin-free \
             decay length z(1 − e⁻²) − z(1 − e⁻¹) (also 1/α for Beer–Lambert, wherever it starts). Both are measured on \
             the PA12 bed (no volume scattering) for α from 1/(1 mm) to 1/(10 µm) (`material.absorption_coeff_per_mm` \
             overridden), for the PA12 index and for index-matched grains (n = 1: the same geometry without refraction \
             or reflection), and compared with the bulk 1/α and with a continuum slab of absorption φα as deep as the \
             bed (same quantiles, so the truncation by the finite bed is compared like with like). Table: `{tab}`.\n\n\
             | 1/α [µm] | δ_eff [µm] | δ_eff·α | decay [µm] | decay·α | δ_eff, n = 1 [µm] | slab δ_eff [µm] | slab decay [µm] | A | T |\n\
             |---|---|---|---|---|---|---|---|---|---|\n"
        ));
        for r in rows {
            s.push_str(&format!(
                "| {:.1} | {:.1} | {:.3} | {:.1} | {:.3} | {:.1} | {:.1} | {:.1} | {:.4} | {:.2e} |\n",
                um(1.0 / r.alpha),
                um(r.eff_m),
                r.eff_m * r.alpha,
                um(r.decay_m),
                r.decay_m * r.alpha,
                um(r.eff_n1_m),
                um(r.slab_eff_m),
                um(r.slab_decay_m),
                r.l.a,
                r.l.t
            ));
        }
        let n = rows.len();
        let below_bulk = rows.iter().filter(|r| r.eff_m < 1.0 / r.alpha).count();
        let below_slab = rows.iter().filter(|r| r.eff_m < r.slab_eff_m).count();
        let below_matched = rows.iter().filter(|r| r.eff_m < r.eff_n1_m).count();
        let decay_below = rows.iter().filter(|r| r.decay_m < 1.0 / r.alpha).count();
        let (ra, rb) = min_max(rows.iter().map(|r| r.eff_m * r.alpha));
        let (da, db) = min_max(rows.iter().map(|r| r.decay_m * r.alpha));
        s.push_str(&format!(
            "\n**Finding (conditional).** Everything in this paragraph holds within geometric optics (the tracer's model: \
             no diffraction, no interference between touching grains whose gaps are far below λ), for the assumed \
             n = {:.2} and the swept α (both assumptions of the material file), and for the contact geometry the tracer \
             receives from `pack` (the optical necks between touching grains, which light crosses without a Fresnel \
             interface, are discs of the real-modulus Hertz radius at the DEM's contact force, a = √(R*δ)(E_soft/E)^{{1/3}}; \
             the bed itself is the drag-free deposition of section 3c, denser than the in-machine powder). δ_eff is below the bulk 1/α at {below_bulk} of {n} absorption coefficients (δ_eff·α = \
             {ra:.3}…{rb:.3}), below the continuum slab of φα at {below_slab} of {n}, and below the index-matched control \
             at {below_matched} of {n}; the decay length is below 1/α at {decay_below} of {n} (decay·α = {da:.3}…{db:.3}). \
             Osmanlic, Wudy, Laumer, Schmidt, Drummer & Körner (\"Modeling of laser beam absorption in a polymer \
             powder bed\", Polymers 10, 784 (2018), doi:10.3390/polym10070784) report, with a ray tracer of the same \
             kind, that the powder value can be smaller than 1/α. Dilution alone \
             (a continuum of φα) would make it *larger*, 1/(φα) = {:.2}/α; the index-matched grains isolate that \
             geometric effect (porosity and the ragged top), so the difference between the PA12 and the n = 1 rows is \
             what refraction and reflection at the grain surfaces do. Each grain acts as a strongly deflecting lens \
             (geometric scattering by refraction, plus Fresnel reflection at every interface), so within a few grain \
             layers the collimated beam becomes a diffuse field whose oblique rays travel a longer path per unit depth \
             and deposit their power higher; with n = 1 the rays go straight and the profile follows the diluted \
             continuum. Where 1/α is comparable to or below the grain radius ({:.0} µm mean), δ_eff \
             measured from the highest particle top is set by the depth of the topmost grains rather than by α, which \
             is why δ_eff·α grows with α there while the decay length is less affected.\n\n",
            d.n,
            1.0 / d.phi,
            d.mean_radius_m * 1e6
        ));
        v.assumptions.push(
            "Effective penetration depth: the definitions (1 − 1/e quantile below the highest particle top; quantile-difference \
             decay length) are this study's choice; the literature value it is compared with is qualitative; the finding is \
         conditional on geometric optics, the assumed n and α and the DEM contact geometry."
                .into(),
        );
        v
    }
}
