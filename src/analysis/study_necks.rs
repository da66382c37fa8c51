//! Section 3f: what the real-modulus optical necks change. `pack` integrates
//! with a softened Young's modulus E_c, and `absorb` maps each contact's
//! overlap δ to the real-modulus Hertz disc a = √(R*δ)(E_c/E)^{1/3}
//! ([`crate::stages::absorb::bed_from`]; the Hertz contact radius at the
//! contact's force, K. L. Johnson, *Contact Mechanics*, Cambridge University
//! Press, 1985, eq. 4.22, doi:10.1017/CBO9781139171731). This section traces the same beds
//! a second time with the necks the overlaps would have if they were real,
//! a = √(R*δ), and reports how R, T, A, the depth profile and δ_eff move; on
//! the deep bed also with the tracer's behaviour before the mapping, the
//! union of the spheres (the whole overlap interior,
//! [`Bed::contact_radius_scale`] `= None`). A sensitivity result, not a
//! validation.
//!
//! The counterfactual is built from the stage's own functions, without a
//! scene key of its own: [`bed_from`] with the real modulus set to the bed's
//! contact modulus (scale 1), [`medium_from`] and [`trace_scan`] with the
//! scene's `[absorb]` parameters, at an independent ray seed so that the
//! differences can be measured in units of the combined standard error.

use super::beds::{DepthProfile, LEDGER_TOL, Ledger, bed_run_n, ledger, packing_scalar, pa12_bed, penetration_quantile, profile_quantile_depth};
use super::csv::Table;
use super::scenes::{Overrides, SceneRun};
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path};
use crate::pipeline;
use crate::raytrace::{OpticalBed as Bed, ScanTally, TraceParams, trace_scan};
use crate::stages::absorb::{bed_from, medium_from};

const RTA_NAME: &str = "necks_rta";
const DEPTH_NAME: &str = "necks_depth_profile";
/// Added to the scene's ray seed for the independent runs (any value ≠ 0 gives
/// independent streams `(seed, "absorb", position, ray)`).
const SEED_OFFSET: u64 = 1000;

/// The section.
pub(crate) struct Necks;

/// Contact statistics of a bed under one neck law.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct NeckStats {
    /// Overlapping pairs.
    contacts: usize,
    /// Mean neck radius over the contacts [m].
    mean_radius_m: f64,
    /// Σ (neck area on both grains) / Σ grain surface area.
    surface_fraction: f64,
}

/// One bed of the layer series under both neck laws.
pub(crate) struct Layer {
    scene: String,
    particles: u32,
    height_m: f64,
    /// (a) real-modulus necks: the `absorb` artifact of the scene.
    real: Ledger,
    /// (b) softened-overlap necks, independent seed.
    soft: Ledger,
}

/// The deep bed's profiles: (a) at the scene seed, (a) and (b) at the independent seed.
pub(crate) struct Deep {
    scene: String,
    real: DepthProfile,
    real_reseeded: DepthProfile,
    soft: DepthProfile,
    real_necks: NeckStats,
    soft_necks: NeckStats,
    /// Largest |direct − artifact| over A, R, T and the depth bins of (a) at the scene seed.
    reproduction_error: f64,
    /// Largest |Σ profile − A| and ledger closure over the direct runs.
    worst_closure: f64,
    /// Ledgers of (a), (b) and the union at the independent seed (the same rays: a paired comparison).
    paired_real: Ledger,
    paired_soft: Ledger,
    paired_union: Ledger,
    /// Profile of the union (every overlap interior: the tracer before the mapping), independent seed.
    union: DepthProfile,
    /// Laser wavelength of the bed's optics [m].
    wavelength_m: f64,
}

pub(crate) struct Data {
    rays: u64,
    layers: Vec<Layer>,
    deep: Deep,
    e_real_pa: f64,
    e_contact_pa: f64,
    seed: u64,
}

impl Data {
    /// Designed neck-area ratio (b)/(a): (E/E_c)^{2/3}.
    fn area_ratio(&self) -> f64 {
        libm::pow(self.e_real_pa / self.e_contact_pa, 2.0 / 3.0)
    }
}

/// The `[absorb]` parameters and the real modulus of the scene `run` ran.
fn scene_absorb(ctx: &Ctx<'_>, run: &SceneRun) -> Result<(TraceParams, f64), Error> {
    let path = ctx.runner.derived_dir.join(format!("{}.toml", run.spec.name));
    let scene = pipeline::Scene::load(&path, &crate::stages::registry()).map_err(pipeline::Error::from)?;
    let planned = scene
        .plan
        .iter()
        .find(|p| p.stage.name() == "absorb")
        .ok_or_else(|| Error::Missing(format!("scene `{}` has no absorb stage", run.spec.name)))?;
    let mut eff = planned.config.effective();
    let e_real = eff
        .as_object_mut()
        .and_then(|m| m.remove("youngs_modulus_pa"))
        .and_then(|v| v.as_f64())
        .ok_or_else(|| Error::Missing(format!("scene `{}`: absorb configuration lacks youngs_modulus_pa", run.spec.name)))?;
    let trace: TraceParams = serde_json::from_value(eff).map_err(|e| Error::Scene(format!("{}: absorb parameters: {e}", run.spec.name)))?;
    Ok((trace, e_real))
}

/// A direct trace of `run`'s bed with necks mapped to real modulus `e_real_pa`
/// (the bed's contact modulus gives the softened-overlap necks) at `seed`.
struct Direct {
    bed: Bed,
    tally: ScanTally,
}

fn direct(ctx: &Ctx<'_>, run: &SceneRun, trace: &TraceParams, e_real_pa: f64, seed: u64) -> Result<Direct, Error> {
    direct_with(ctx, run, trace, e_real_pa, seed, false)
}

/// [`direct`]; with `union`, every point of an overlap is interior (no neck disc).
fn direct_with(ctx: &Ctx<'_>, run: &SceneRun, trace: &TraceParams, e_real_pa: f64, seed: u64, union: bool) -> Result<Direct, Error> {
    let particles = ctx.runner.output(run, "pack", "particles")?;
    let domain = ctx.runner.output(run, "pack", "domain")?;
    let bulk = ctx.runner.output(run, "optics", "optics_bulk")?;
    let mut bed = bed_from(&particles, &domain, e_real_pa).map_err(pipeline::Error::from)?;
    if union {
        bed.contact_radius_scale = None;
    }
    let medium = medium_from(&bulk, trace.scattering).map_err(pipeline::Error::from)?;
    let params = TraceParams { seed, ..trace.clone() };
    let tally = trace_scan(&bed, &medium, &params, &mut |_| {})?;
    Ok(Direct { bed, tally })
}

impl Direct {
    fn ledger(&self) -> Result<Ledger, Error> {
        let p = self.tally.positions.first().ok_or_else(|| Error::Missing("direct trace has no position".into()))?;
        Ok(Ledger {
            a: p.absorbed,
            a_se: p.absorbed_std_err,
            r: p.reflected,
            r_se: p.reflected_std_err,
            t: p.transmitted,
            t_se: p.transmitted_std_err,
            closure: p.ledger_error(),
        })
    }

    fn profile(&self) -> DepthProfile {
        let bins = self.tally.depth_profile.iter().filter(|b| b.position_index == 0);
        let (mut top_m, mut bottom_m, mut fraction) = (Vec::new(), Vec::new(), Vec::new());
        for b in bins {
            top_m.push(b.depth_top_m);
            bottom_m.push(b.depth_bottom_m);
            fraction.push(b.absorbed_fraction);
        }
        DepthProfile { top_m, bottom_m, fraction }
    }

    /// |Σ profile − A| and |ledger closure|, the larger.
    fn closure(&self) -> Result<f64, Error> {
        let l = self.ledger()?;
        Ok((self.profile().fraction.iter().sum::<f64>() - l.a).abs().max(l.closure.abs()))
    }
}

/// Contact statistics of `bed` (the box's minimum image in the periodic x, y;
/// every pair once): neck radius a = s √(R* δ), s the bed's contact-radius scale.
fn neck_stats(optical: &Bed) -> NeckStats {
    let s = optical.contact_radius_scale.unwrap_or(1.0);
    let bed = &optical.bed;
    let n = bed.len();
    let (mut contacts, mut sum_a, mut neck_area, mut surface) = (0usize, 0.0, 0.0, 0.0);
    for i in 0..n {
        let (ci, ri) = (bed.centres_m[i], bed.radii_m[i]);
        surface += 4.0 * std::f64::consts::PI * ri * ri;
        for j in i + 1..n {
            let (cj, rj) = (bed.centres_m[j], bed.radii_m[j]);
            let dist = bed.periodic.separation(cj, ci).norm();
            let overlap = ri + rj - dist;
            if overlap > 0.0 {
                let a2 = s * s * ri * rj / (ri + rj) * overlap;
                contacts += 1;
                sum_a += libm::sqrt(a2);
                neck_area += 2.0 * std::f64::consts::PI * a2;
            }
        }
    }
    NeckStats { contacts, mean_radius_m: if contacts > 0 { sum_a / contacts as f64 } else { 0.0 }, surface_fraction: neck_area / surface }
}

/// Difference (b) − (a) in units of the combined standard error (0 when both are exact).
fn z(soft: f64, soft_se: f64, real: f64, real_se: f64) -> f64 {
    let se = soft_se.hypot(real_se);
    if se > 0.0 { (soft - real) / se } else { 0.0 }
}

/// δ_eff = z(1 − 1/e) and the decay length z(1 − e⁻²) − z(1 − e⁻¹) of a profile [m].
fn depths(p: &DepthProfile) -> (f64, f64) {
    let bin = p.bottom_m.first().zip(p.top_m.first()).map_or(0.0, |(b, t)| b - t);
    let eff = profile_quantile_depth(&p.fraction, bin, penetration_quantile());
    let two = profile_quantile_depth(&p.fraction, bin, 1.0 - libm::exp(-2.0));
    (eff, two - eff)
}

impl Section for Necks {
    const CHAPTER: &'static str = "## 3. Absorption (`absorb`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let counts = ctx.spec.bed_counts.clone();
        let rays = ctx.spec.uniform_rays;
        // The layer series of section 3b (memoized runs: no new pipeline work).
        let mut layers = Vec::new();
        let (mut e_real_pa, mut e_contact_pa, mut seed) = (f64::NAN, f64::NAN, 0);
        let mut deep_soft = None;
        for (k, &n) in counts.iter().enumerate() {
            let run = if k + 1 == counts.len() { pa12_bed(ctx)? } else { bed_run_n(ctx, &format!("pa12_bed_n{n}"), n, Overrides::new(), rays)? };
            let (trace, e_real) = scene_absorb(ctx, &run)?;
            let domain = ctx.runner.output(&run, "pack", "domain")?;
            let e_contact = super::scenes::scalar(&domain, "domain", "contact_youngs_modulus_pa")?;
            (e_real_pa, e_contact_pa, seed) = (e_real, e_contact, trace.seed);
            let soft = direct(ctx, &run, &trace, e_contact, trace.seed + SEED_OFFSET)?;
            layers.push(Layer {
                scene: run.spec.name.clone(),
                particles: n,
                height_m: packing_scalar(ctx, &run, "surface_height_m")?,
                real: ledger(ctx, &run, 0)?,
                soft: soft.ledger()?,
            });
            deep_soft = Some(soft);
        }
        if layers.is_empty() {
            return Err(Error::Missing("empty bed series".into()));
        }
        // The deep bed: its profile under both necks, the direct path
        // reproducing the artifact, and (a) at the independent seed.
        let bed = pa12_bed(ctx)?;
        let (trace, e_real) = scene_absorb(ctx, &bed)?;
        let real_same = direct(ctx, &bed, &trace, e_real, trace.seed)?;
        let real_reseeded = direct(ctx, &bed, &trace, e_real, trace.seed + SEED_OFFSET)?;
        // The last layer is the deep bed: its (b) run is the one traced above.
        let soft = deep_soft.ok_or_else(|| Error::Missing("empty bed series".into()))?;
        let artifact_l = ledger(ctx, &bed, 0)?;
        let artifact_p = super::beds::depth_profile(ctx, &bed)?;
        let (dl, dp) = (real_same.ledger()?, real_same.profile());
        let mut reproduction_error = [(dl.a - artifact_l.a).abs(), (dl.r - artifact_l.r).abs(), (dl.t - artifact_l.t).abs()].into_iter().fold(0.0f64, f64::max);
        if dp.fraction.len() != artifact_p.fraction.len() {
            reproduction_error = f64::INFINITY;
        } else {
            for (x, y) in dp.fraction.iter().zip(&artifact_p.fraction) {
                reproduction_error = reproduction_error.max((x - y).abs());
            }
        }
        let union = direct_with(ctx, &bed, &trace, e_real, trace.seed + SEED_OFFSET, true)?;
        let worst_closure = [real_same.closure()?, real_reseeded.closure()?, soft.closure()?, union.closure()?].into_iter().fold(0.0f64, f64::max);
        let deep = Deep {
            paired_real: real_reseeded.ledger()?,
            paired_soft: soft.ledger()?,
            paired_union: union.ledger()?,
            union: union.profile(),
            wavelength_m: super::beds::bulk(ctx, &bed, "wavelength_m")?,
            scene: bed.spec.name.clone(),
            real: artifact_p,
            real_reseeded: real_reseeded.profile(),
            soft: soft.profile(),
            real_necks: neck_stats(&real_same.bed),
            soft_necks: neck_stats(&soft.bed),
            reproduction_error,
            worst_closure,
        };
        Ok(Data { rays, layers, deep, e_real_pa, e_contact_pa, seed })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "scene",
            "particle_count",
            "mean_surface_height_m",
            "reflected_real_necks",
            "reflected_real_necks_std_err",
            "reflected_softened_necks",
            "reflected_softened_necks_std_err",
            "reflected_difference_z",
            "transmitted_real_necks",
            "transmitted_real_necks_std_err",
            "transmitted_softened_necks",
            "transmitted_softened_necks_std_err",
            "transmitted_difference_z",
            "absorbed_real_necks",
            "absorbed_real_necks_std_err",
            "absorbed_softened_necks",
            "absorbed_softened_necks_std_err",
            "absorbed_difference_z",
        ]);
        for l in &d.layers {
            let (a, b) = (&l.real, &l.soft);
            t.push(vec![
                l.scene.as_str().into(),
                l.particles.into(),
                l.height_m.into(),
                a.r.into(),
                a.r_se.into(),
                b.r.into(),
                b.r_se.into(),
                z(b.r, b.r_se, a.r, a.r_se).into(),
                a.t.into(),
                a.t_se.into(),
                b.t.into(),
                b.t_se.into(),
                z(b.t, b.t_se, a.t, a.t_se).into(),
                a.a.into(),
                a.a_se.into(),
                b.a.into(),
                b.a_se.into(),
                z(b.a, b.a_se, a.a, a.a_se).into(),
            ]);
        }
        let p = &d.deep;
        let mut dt = Table::new(&[
            "depth_top_m",
            "depth_bottom_m",
            "absorbed_real_necks",
            "absorbed_real_necks_reseeded",
            "absorbed_softened_necks_reseeded",
            "absorbed_union_reseeded",
        ]);
        let nb = p.real.fraction.len().min(p.soft.fraction.len()).min(p.real_reseeded.fraction.len()).min(p.union.fraction.len());
        for i in 0..nb {
            dt.push(vec![
                p.real.top_m[i].into(),
                p.real.bottom_m[i].into(),
                p.real.fraction[i].into(),
                p.real_reseeded.fraction[i].into(),
                p.soft.fraction[i].into(),
                p.union.fraction[i].into(),
            ]);
        }
        vec![(RTA_NAME, t), (DEPTH_NAME, dt)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let p = &d.deep;
        let dens = |q: &DepthProfile| -> Vec<(f64, f64)> {
            (0..q.fraction.len()).map(|i| (0.5 * (q.top_m[i] + q.bottom_m[i]) * 1e3, q.fraction[i] / ((q.bottom_m[i] - q.top_m[i]) * 1e3))).collect()
        };
        let s = d.seed;
        // Down to the depth above which 99.9 % of (a)'s absorbed power lies (the deep rest is empty).
        let bin = p.real.bottom_m.first().zip(p.real.top_m.first()).map_or(0.0, |(b, t)| b - t);
        let x_max_mm = profile_quantile_depth(&p.real.fraction, bin, 0.999) * 1e3;
        vec![(
            DEPTH_NAME,
            Plot {
                title: format!("Absorbed power against depth, PA12 bed ({}), real vs softened-overlap necks, {} rays", p.scene, d.rays),
                x_label: "depth below the top of the bed [mm]".into(),
                y_label: "absorbed power per depth [1/mm]".into(),
                series: vec![
                    Series::new(format!("(a) real-modulus necks a = √(R*δ)(E_c/E)^(1/3), seed {s}"), dens(&p.real), Style::Line),
                    Series::new(format!("(a) real-modulus necks, seed {}", s + SEED_OFFSET), dens(&p.real_reseeded), Style::Dashed),
                    Series::new(format!("(b) softened-overlap necks a = √(R*δ), seed {}", s + SEED_OFFSET), dens(&p.soft), Style::Line),
                    Series::new(format!("union (whole overlap interior, before the mapping), seed {}", s + SEED_OFFSET), dens(&p.union), Style::Dashed),
                ],
                x_range: (x_max_mm > 0.0).then_some((0.0, x_max_mm)),
                ..Default::default()
            },
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let p = &d.deep;
        v.consistency(
            "N1",
            &format!("direct trace of `{}` (stage functions, scene parameters) reproduces its absorb artifact: A, R, T and every depth bin", p.scene),
            format!("{:.1e}", p.reproduction_error),
            "= 0 (bit-identical)",
            p.reproduction_error == 0.0,
        );
        v.consistency("N2", "energy ledger and depth profile close for the direct runs of the deep bed (4 runs)", format!("{:.1e}", p.worst_closure), "≤ 1e-9", p.worst_closure <= LEDGER_TOL);
        let (fig, rta, dtab) = (figure_path(DEPTH_NAME), table_path(RTA_NAME), table_path(DEPTH_NAME));
        let (sa, sb) = (p.real_necks, p.soft_necks);
        let s = &mut v.text;
        s.push_str(&format!(
            "### 3f. What the real-modulus necks change\n\n![depth profile, both necks]({fig})\n\n*Compares* the beds of \
             sections 3b and 3c traced with (a) the optical necks `absorb` uses, discs of the real-modulus Hertz radius \
             a = √(R*δ)(E_c/E)^(1/3) at the DEM contact's force (E = {:.3e} Pa the material's modulus, E_c = {:.3e} Pa the \
             softened modulus `pack` integrates with), and (b) the necks the softened overlaps would have if they were \
             real, a = √(R*δ), {:.1} times wider and {:.0} times larger in area, (E/E_c)^(2/3). This is a sensitivity \
             result, a counterfactual, not a validation. (a) is the `absorb` artifact of each scene; (b) is traced \
             directly with the stage's own functions (`absorb::bed_from` with the real modulus set to the bed's contact \
             modulus, `medium_from`, `trace_scan`, the scene's `[absorb]` parameters) at an independent ray seed \
             ({} instead of {}), so the differences below are in units of the combined standard error \
             z = (b − a)/√(σ_a² + σ_b²). N1 shows that the direct path reproduces the stage bit for bit at the scene's \
             seed, so (a) and (b) differ only in the neck radius and the seed. Tables: `{rta}`, `{dtab}`.\n\n\
             | particles | H [mm] | R (a) | R (b) | z_R | T (a) | T (b) | z_T | A (a) | A (b) | z_A |\n\
             |---|---|---|---|---|---|---|---|---|---|---|\n",
            d.e_real_pa,
            d.e_contact_pa,
            libm::sqrt(d.area_ratio()),
            d.area_ratio(),
            d.seed + SEED_OFFSET,
            d.seed
        ));
        let mut worst: (f64, &str, u32) = (0.0, "A", 0);
        for l in &d.layers {
            let (a, b) = (&l.real, &l.soft);
            let zs = [("R", z(b.r, b.r_se, a.r, a.r_se)), ("T", z(b.t, b.t_se, a.t, a.t_se)), ("A", z(b.a, b.a_se, a.a, a.a_se))];
            for (q, zq) in zs {
                if zq.abs() > worst.0.abs() {
                    worst = (zq, q, l.particles);
                }
            }
            s.push_str(&format!(
                "| {} | {:.4} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:+.1} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:+.1} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:+.1} |\n",
                l.particles,
                l.height_m * 1e3,
                a.r,
                a.r_se,
                b.r,
                b.r_se,
                zs[0].1,
                a.t,
                a.t_se,
                b.t,
                b.t_se,
                zs[1].1,
                a.a,
                a.a_se,
                b.a,
                b.a_se,
                zs[2].1
            ));
        }
        let (ea, da) = depths(&p.real);
        let (ea2, da2) = depths(&p.real_reseeded);
        let (eb, db) = depths(&p.soft);
        let (eu, du) = depths(&p.union);
        s.push_str(&format!(
            "\n| deep bed `{}` | contacts | mean neck radius [µm] | neck area / grain surface | δ_eff = z(1−1/e) [µm] | decay z(1−e⁻²) − z(1−e⁻¹) [µm] |\n\
             |---|---|---|---|---|---|\n\
             | (a) real necks, seed {} | {} | {:.3} | {:.2e} | {:.2} | {:.2} |\n\
             | (a) real necks, seed {} | {} | {:.3} | {:.2e} | {:.2} | {:.2} |\n\
             | (b) softened-overlap necks, seed {} | {} | {:.3} | {:.2e} | {:.2} | {:.2} |\n\
             | union (whole overlap interior), seed {} | {} | – | – | {:.2} | {:.2} |\n\n",
            p.scene,
            d.seed,
            sa.contacts,
            sa.mean_radius_m * 1e6,
            sa.surface_fraction,
            ea * 1e6,
            da * 1e6,
            d.seed + SEED_OFFSET,
            sa.contacts,
            sa.mean_radius_m * 1e6,
            sa.surface_fraction,
            ea2 * 1e6,
            da2 * 1e6,
            d.seed + SEED_OFFSET,
            sb.contacts,
            sb.mean_radius_m * 1e6,
            sb.surface_fraction,
            eb * 1e6,
            db * 1e6,
            d.seed + SEED_OFFSET,
            sb.contacts,
            eu * 1e6,
            du * 1e6
        ));
        let n_sig = d.layers.iter().filter(|l| {
            let (a, b) = (&l.real, &l.soft);
            [z(b.r, b.r_se, a.r, a.r_se), z(b.t, b.t_se, a.t, a.t_se), z(b.a, b.a_se, a.a, a.a_se)].iter().any(|x| x.abs() > super::beds::Z_MAX)
        });
        let n_sig = n_sig.count();
        let deep_l = d.layers.last().map(|l| (l.real, l.soft));
        let (dr, ds) = deep_l.unwrap_or((nan_ledger(), nan_ledger()));
        let bound = |x: f64, xs: f64, y: f64, ys: f64| (y - x).abs() + super::beds::Z_MAX * xs.hypot(ys);
        let (pa, pb, pu) = (&p.paired_real, &p.paired_soft, &p.paired_union);
        s.push_str(&format!(
            "**What moved.** Shrinking the necks from the softened-overlap radius to the real-modulus radius \
             ({:.3} → {:.3} µm mean over the deep bed's {} contacts, neck area {:.2e} → {:.2e} of the grain surface) \
             changes R, T or A by more than 3σ in {n_sig} of {} layers; the largest difference is z = {:+.1} ({} of the \
             {}-particle layer). For the deep bed (the headline numbers of 3b and 3c), going from (b) to (a) A moves by \
             {:+.4} (z = {:+.1}; |ΔA| ≤ {:.4} at 3σ), R by {:+.4} (z = {:+.1}; |ΔR| ≤ {:.4}), T by {:+.1e}, and δ_eff \
             by {:+.2} µm ({:.2} → {:.2} µm; two seeds of (a) differ by {:.2} µm, the depth bins are {:.1} µm wide). \
             Traced with the same rays (seed {}, a paired comparison in which most of the noise cancels; its own standard error is not estimated), (b) → (a) moves A by \
             {:+.1e}, R by {:+.1e}, T by {:+.1e} and δ_eff by {:+.3} µm. Against the tracer before the mapping, \
             the union of the spheres (the whole overlap lens interior), the same rays give A {:+.1e}, R {:+.1e}, \
             T {:+.1e} and δ_eff {:+.3} µm (union → (a)). The optical necks cover so little of the grain \
             surface either way that light crossing from grain to grain without a Fresnel interface is a minor path; {} \
             Both neck radii are far below the laser wavelength, {:.1} µm, where the geometric-optics picture of a neck \
             as a transmitting disc is itself an approximation of the tracer's model; the result says that within that \
             model the neck law does not move the headline numbers.\n",
            sb.mean_radius_m * 1e6,
            sa.mean_radius_m * 1e6,
            sa.contacts,
            sb.surface_fraction,
            sa.surface_fraction,
            d.layers.len(),
            worst.0,
            worst.1,
            worst.2,
            dr.a - ds.a,
            z(dr.a, dr.a_se, ds.a, ds.a_se),
            bound(dr.a, dr.a_se, ds.a, ds.a_se),
            dr.r - ds.r,
            z(dr.r, dr.r_se, ds.r, ds.r_se),
            bound(dr.r, dr.r_se, ds.r, ds.r_se),
            dr.t - ds.t,
            (ea - eb) * 1e6,
            eb * 1e6,
            ea * 1e6,
            (ea - ea2).abs() * 1e6,
            p.real.bottom_m.first().zip(p.real.top_m.first()).map_or(f64::NAN, |(b, t)| (b - t) * 1e6),
            d.seed + SEED_OFFSET,
            pa.a - pb.a,
            pa.r - pb.r,
            pa.t - pb.t,
            (ea2 - eb) * 1e6,
            pa.a - pu.a,
            pa.r - pu.r,
            pa.t - pu.t,
            (ea2 - eu) * 1e6,
            if n_sig == 0 {
                "within the Monte Carlo noise of these runs the correction leaves R, T, A and the depth profile unchanged, and the 3σ bounds above are what it can at most have done."
            } else {
                "where a difference exceeds 3σ it is listed in the table with its sign (z > 0: the softened-overlap necks give more)."
            },
            p.wavelength_m * 1e6
        ));
        v
    }
}

/// A ledger of NaNs (never reached: the series is not empty).
fn nan_ledger() -> Ledger {
    Ledger { a: f64::NAN, a_se: f64::NAN, r: f64::NAN, r_se: f64::NAN, t: f64::NAN, t_se: f64::NAN, closure: f64::NAN }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neck_stats_of_a_periodic_pair() {
        // Two equal spheres touching across the periodic x boundary with
        // overlap δ: one contact, a² = s² R* δ, R* = r/2.
        let (r, delta, lx) = (20e-6, 1e-7, 100e-6);
        use crate::geometry::{PeriodicBox, Vec3};
        let centres = vec![Vec3::new(1e-6, 50e-6, r), Vec3::new(lx + 1e-6 - (2.0 * r - delta), 50e-6, r)];
        let bed = Bed::new(crate::geometry::Bed::new(vec![0, 1], centres, vec![r, r], PeriodicBox::new(lx, lx)).unwrap(), Some(0.5));
        let st = neck_stats(&bed);
        assert_eq!(st.contacts, 1);
        let a = 0.5 * (0.5 * r * delta).sqrt();
        assert!((st.mean_radius_m / a - 1.0).abs() < 1e-9, "{} {a}", st.mean_radius_m);
        let frac = 2.0 * std::f64::consts::PI * a * a / (2.0 * 4.0 * std::f64::consts::PI * r * r);
        assert!((st.surface_fraction / frac - 1.0).abs() < 1e-9);
    }

    #[test]
    fn z_is_zero_without_noise() {
        assert_eq!(z(0.3, 0.0, 0.3, 0.0), 0.0);
        assert!((z(1.0, 0.3, 0.0, 0.4) - 2.0).abs() < 1e-12);
    }
}
