//! Study: effective conductivity of a packed PA12 bed in N₂. The heat
//! kernels (contact conduction, with and without gas-gap conduction) on a
//! bed from `pack` (`stages/validate/heat_bed.toml`), steady state between a
//! top heated by a uniform flux and a floor held at a fixed temperature, at
//! several mean temperatures; against the measured powder k(T) of Yuan et al.
//! (`data/experiments/pa12_powder_conductivity.csv`) and the Zehner–Schlünder
//! correlation at the bed's own porosity.
//!
//! Shape: compute, then table, then figure, then verdict.

use super::csv::Table;
use super::scenes::SceneSpec;
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Scale, Section, Verdict, figure_path, table_path, verdict};
use crate::pipeline::Material;
use crate::stages::heat::{Effect, HeatConfig, HeatParams, bed_from};
use crate::thermal::effective::{nitrogen_conductivity_w_per_m_k, zehner_schlunder_k_eff};
use crate::thermal::losses::exposed_areas_m2;
use crate::geometry::Bed;
use crate::thermal::{Keyframe, LaserSource, PhaseState, Scheme, ThermalSystem};

const NAME: &str = "heat_bed_conductivity";
/// The measured powder conductivity (Yuan et al. 2013).
pub(crate) const MEASURED_CSV: &str = include_str!("../../data/experiments/pa12_powder_conductivity.csv");
/// Mean temperatures of the runs [°C].
const TEMPERATURES_C: [f64; 4] = [30.0, 70.0, 130.0, 170.0];
/// Heat flux into the top surface [W/m²]: small, so the bed temperature
/// stays within a few kelvin of its floor (k_s(T) nearly constant across it).
const FLUX_W_PER_M2: f64 = 20.0;
/// Backward-Euler steps to the steady state, and their length for a bed with
/// and without gas. The slowest mode of a slab held at the floor and heated
/// at the top decays with τ₁ = 4H²(ρc)_bed/(π²k): for H ≈ 0.87 mm,
/// (ρc)_bed ≈ 6e5 J/(m³ K), τ₁ ≈ 3 s with gas (k ≈ 0.08 W/(m K)) and ≈ 600 s
/// for contacts alone (k ≈ 3e-4). Backward Euler damps it by 1/(1 + Δt/τ₁)
/// per step, so the 50 steps of the second half leave < 1e-6 of it in both.
/// (50 s steps without gas, used before, left 3e-2: not a steady state.)
const STEPS: f64 = 100.0;
const STEP_WITH_GAS_S: f64 = 1.0;
const STEP_CONTACTS_ONLY_S: f64 = 500.0;
/// The fit of dT/dz uses particles with centres in this fraction of the bed height.
const FIT_SLAB: (f64, f64) = (0.25, 0.75);
/// Acceptance: model with gas against the measurement, and against Zehner–Schlünder.
const MEASURED_TOLERANCE: f64 = 0.20;
const ZS_TOLERANCE: f64 = 0.30;
/// Contacts alone must stay below this fraction of the measured conductivity.
const CONTACTS_ONLY_MAX_FRACTION: f64 = 0.10;
/// Steady state: largest change of any temperature over the second half of
/// the run, relative to the temperature drop across the bed.
const STEADY_TOLERANCE: f64 = 1e-4;

/// One run: a mean temperature, with or without gas.
#[derive(Clone, Debug)]
pub(crate) struct Run {
    pub target_c: f64,
    pub gas: bool,
    pub gas_conductivity_w_per_m_k: f64,
    /// Mean temperature of the fitted slab [K].
    pub mean_k: f64,
    pub k_w_per_m_k: f64,
    /// Drop across the fitted slab [K] and the largest change over the second half [K].
    pub slab_drop_k: f64,
    pub late_change_k: f64,
}

pub(crate) struct Data {
    pub particles: usize,
    pub height_m: f64,
    pub porosity: f64,
    pub measured: Vec<(f64, f64)>,
    pub runs: Vec<Run>,
    /// Solid conductivity at each target temperature [W/(m K)].
    pub k_solid: Vec<f64>,
}

/// Parses the measured (°C, W/(m K)) pairs.
pub(crate) fn measured() -> Result<Vec<(f64, f64)>, Error> {
    let mut out = Vec::new();
    for line in MEASURED_CSV.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).skip(1) {
        let mut it = line.split(',').map(|c| c.trim().parse::<f64>());
        match (it.next(), it.next()) {
            (Some(Ok(t)), Some(Ok(k))) => out.push((t, k)),
            _ => return Err(Error::Missing(format!("pa12_powder_conductivity.csv: bad row `{line}`"))),
        }
    }
    Ok(out)
}

/// Linear interpolation of the measurement at `t_c` [°C].
fn interp(m: &[(f64, f64)], t_c: f64) -> f64 {
    for w in m.windows(2) {
        if t_c <= w[1].0 {
            return w[0].1 + (t_c - w[0].0) / (w[1].0 - w[0].0) * (w[1].1 - w[0].1);
        }
    }
    m.last().map_or(f64::NAN, |p| p.1)
}

/// Volume of a sphere (centre height z, radius r) between the planes z = lo and z = hi.
fn slab_volume_m3(z: f64, r: f64, lo: f64, hi: f64) -> f64 {
    // ∫ π (r² − (s − z)²) ds over [max(lo, z−r), min(hi, z+r)].
    let (a, b) = ((lo - z).max(-r), (hi - z).min(r));
    if b <= a {
        return 0.0;
    }
    std::f64::consts::PI * (r * r * (b - a) - (b * b * b - a * a * a) / 3.0)
}

fn heat_err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("heat bed conductivity: {e}"))
}

/// Steady state of one run; the fitted conductivity.
fn run_one(bed: &Bed, modulus: Option<f64>, material: &Material, target_c: f64, gas: bool) -> Result<Run, Error> {
    let t_floor = target_c + 273.15;
    let k_f = nitrogen_conductivity_w_per_m_k(t_floor);
    let dt = if gas { STEP_WITH_GAS_S } else { STEP_CONTACTS_ONLY_S };
    let t_end = STEPS * dt;
    let mut p = HeatParams {
        integrator: Scheme::BackwardEuler,
        time_step_s: Some(dt),
        preheat_k: t_floor,
        gas_conductivity_w_per_m_k: k_f,
        output_interval_s: 0.5 * t_end,
        ..HeatParams::default()
    };
    p.effects = if gas { vec![Effect::ContactConduction, Effect::GasConduction] } else { vec![Effect::ContactConduction] };
    let cfg = HeatConfig::new(&p, material).map_err(heat_err)?;
    let box_area = bed.periodic.area_m2();
    let area = exposed_areas_m2(bed, p.exposed_area_ray_spacing_m);
    let fractions: Vec<(u32, f64)> = area.iter().enumerate().filter(|(_, a)| **a > 0.0).map(|(i, a)| (i as u32, a / box_area)).collect();
    let src = LaserSource {
        power_w: FLUX_W_PER_M2 * box_area,
        keyframes: vec![Keyframe { time_s: 0.0, fractions: fractions.clone() }, Keyframe { time_s: t_end, fractions }],
        max_step_s: f64::INFINITY,
    };
    let sys = ThermalSystem::build(bed.clone(), cfg.material.clone(), cfg.network(modulus)).map_err(heat_err)?;
    let init = vec![PhaseState { temperature_k: t_floor, melt_fraction: 0.0 }; sys.len()];
    let mut frames: Vec<Vec<f64>> = Vec::new();
    let s = crate::thermal::run(&sys, &src, &init, &cfg.run_params(t_end), &mut |f| {
        frames.push(f.states.iter().map(|s| s.temperature_k).collect())
    })
    .map_err(heat_err)?;
    let fin: Vec<f64> = s.final_states.iter().map(|s| s.temperature_k).collect();
    let half = frames.len().checked_sub(2).map(|k| &frames[k]).ok_or_else(|| heat_err("fewer than two frames"))?;
    let late_change_k = fin.iter().zip(half).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let zs: Vec<f64> = sys.bed.centres_m.iter().map(|c| c.z).collect();
    let top = zs.iter().copied().fold(0.0, f64::max);
    let (lo, hi) = (FIT_SLAB.0 * top, FIT_SLAB.1 * top);
    let pts: Vec<(f64, f64)> = (0..zs.len()).filter(|&i| zs[i] > lo && zs[i] < hi).map(|i| (zs[i], fin[i])).collect();
    let n = pts.len() as f64;
    let (mz, mt) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let slope = pts.iter().map(|p| (p.0 - mz) * (p.1 - mt)).sum::<f64>() / pts.iter().map(|p| (p.0 - mz).powi(2)).sum::<f64>();
    Ok(Run {
        target_c,
        gas,
        gas_conductivity_w_per_m_k: if gas { k_f } else { 0.0 },
        mean_k: mt,
        k_w_per_m_k: FLUX_W_PER_M2 / slope,
        slab_drop_k: slope * (hi - lo),
        late_change_k,
    })
}

/// The bed-conductivity section.
pub(crate) struct BedConductivity;

impl BedConductivity {
    fn scene(scale: Scale) -> SceneSpec {
        let (count, box_mm) = match scale {
            Scale::Full => (1000, 0.4),
            Scale::Quick => (500, 0.3),
            Scale::Tiny => (250, 0.3),
        };
        SceneSpec::new(format!("heat_bed_{count}"), "heat_bed.toml", format!("[pack]\nparticle_count = {count}\nbox_x_mm = {box_mm}\nbox_y_mm = {box_mm}\n"))
    }
}

impl Data {
    fn with_gas(&self) -> impl Iterator<Item = &Run> {
        self.runs.iter().filter(|r| r.gas)
    }
    fn contacts_only(&self) -> impl Iterator<Item = &Run> {
        self.runs.iter().filter(|r| !r.gas)
    }
    fn zs(&self, k: usize) -> f64 {
        zehner_schlunder_k_eff(self.porosity, self.k_solid[k], nitrogen_conductivity_w_per_m_k(TEMPERATURES_C[k] + 273.15))
    }
    /// Largest |model/measured − 1| with gas, and at which temperature.
    fn worst_measured(&self) -> (f64, f64) {
        self.with_gas().map(|r| (r.k_w_per_m_k / interp(&self.measured, r.mean_k - 273.15) - 1.0, r.target_c)).fold((0.0, f64::NAN), |a, b| if b.0.abs() > a.0.abs() { b } else { a })
    }
    fn worst_zs(&self) -> f64 {
        self.with_gas().enumerate().map(|(k, r)| r.k_w_per_m_k / self.zs(k) - 1.0).fold(0.0, |a: f64, b| if b.abs() > a.abs() { b } else { a })
    }
    fn contacts_fraction(&self) -> f64 {
        self.contacts_only().map(|r| r.k_w_per_m_k / interp(&self.measured, r.mean_k - 273.15)).fold(0.0, f64::max)
    }
    fn steady(&self) -> f64 {
        self.runs.iter().map(|r| r.late_change_k / r.slab_drop_k.abs()).fold(0.0, f64::max)
    }
}

impl Section for BedConductivity {
    const CHAPTER: &'static str = "## 4. Heat conduction (`heat`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let run = ctx.runner.run(Self::scene(ctx.scale))?;
        let (particles, domain) = (ctx.runner.output(&run, "pack", "particles")?, ctx.runner.output(&run, "pack", "domain")?);
        let (bed, modulus) = bed_from(&particles, &domain).map_err(heat_err)?;
        let mat_path = ctx.runner.scene_dir.join("../../data/materials/pa12.toml");
        let material = Material::load(&mat_path).map_err(crate::pipeline::Error::from)?;
        let mut runs = Vec::new();
        for &t in &TEMPERATURES_C {
            for gas in [true, false] {
                runs.push(run_one(&bed, modulus, &material, t, gas)?);
            }
        }
        let cfg = HeatConfig::new(&HeatParams::default(), &material).map_err(heat_err)?;
        let k_solid = TEMPERATURES_C.iter().map(|t| cfg.material.conductivity_w_per_m_k.value(t + 273.15)).collect();
        let top = bed.centres_m.iter().map(|c| c.z).fold(0.0, f64::max);
        let (lo, hi) = (FIT_SLAB.0 * top, FIT_SLAB.1 * top);
        let solid: f64 = bed.centres_m.iter().zip(&bed.radii_m).map(|(c, &r)| slab_volume_m3(c.z, r, lo, hi)).sum();
        let porosity = 1.0 - solid / (bed.periodic.area_m2() * (hi - lo));
        Ok(Data { particles: bed.len(), height_m: top, porosity, measured: measured()?, runs, k_solid })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&["series", "temperature_c", "gas_conductivity_w_per_m_k", "conductivity_w_per_m_k"]);
        for &(tc, k) in &d.measured {
            t.push(vec!["measured_yuan_2013".into(), tc.into(), "".into(), k.into()]);
        }
        for r in &d.runs {
            let name = if r.gas { "model_contact_and_gas" } else { "model_contact_only" };
            t.push(vec![name.into(), (r.mean_k - 273.15).into(), r.gas_conductivity_w_per_m_k.into(), r.k_w_per_m_k.into()]);
        }
        for (k, &tc) in TEMPERATURES_C.iter().enumerate() {
            t.push(vec!["zehner_schlunder".into(), tc.into(), nitrogen_conductivity_w_per_m_k(tc + 273.15).into(), d.zs(k).into()]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let pts = |gas: bool| d.runs.iter().filter(|r| r.gas == gas).map(|r| (r.mean_k - 273.15, r.k_w_per_m_k)).collect::<Vec<_>>();
        let zs = (0..TEMPERATURES_C.len()).map(|k| (TEMPERATURES_C[k], d.zs(k))).collect();
        vec![(
            NAME,
            Plot {
                title: format!("PA12 bed in N2: effective conductivity ({} particles, porosity {:.3})", d.particles, d.porosity),
                x_label: "mean bed temperature [°C]".into(),
                y_label: "effective conductivity k_eff [W/(m K)]".into(),
                series: vec![
                    Series::new("measured powder (Yuan et al. 2013)", d.measured.clone(), Style::LineMarkers),
                    Series::new("model: contacts + N2 gas gaps", pts(true), Style::Markers),
                    Series::new("model: contacts only", pts(false), Style::Markers),
                    Series::new("Zehner-Schlünder at the bed porosity", zs, Style::Dashed),
                ],
                x_range: Some((0.0, 200.0)),
                y_range: Some((0.0, 0.14)),
                ..Default::default()
            },
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let (worst, at) = d.worst_measured();
        let ok_m = v.validation(
            "H1",
            "bed conductivity with N2 gas gaps against the measured PA12 powder k(T) (Yuan et al. 2013), worst of 30/70/130/170 °C",
            format!("{:+.1} % at {at:.0} °C", 100.0 * worst),
            "within ±20 %",
            worst.abs() <= MEASURED_TOLERANCE,
        );
        let wz = d.worst_zs();
        let ok_z = v.validation(
            "H2",
            "bed conductivity with N2 gas gaps against Zehner–Schlünder at the bed's porosity, worst temperature",
            format!("{:+.1} %", 100.0 * wz),
            "within ±30 %",
            wz.abs() <= ZS_TOLERANCE,
        );
        let cf = d.contacts_fraction();
        let ok_c = v.validation(
            "H3",
            "contacts alone (no gas) against the measured powder: the gas must carry the bed",
            format!("≤ {:.2} % of measured", 100.0 * cf),
            "< 10 %",
            cf < CONTACTS_ONLY_MAX_FRACTION,
        );
        let st = d.steady();
        let ok_s = v.consistency(
            "H4",
            "bed conductivity runs reached steady state: largest change over the second half / drop across the slab",
            format!("{st:.1e}"),
            "≤ 1e-4",
            st <= STEADY_TOLERANCE,
        );
        let (fig, tab) = (figure_path(NAME), table_path(NAME));
        let s = &mut v.text;
        s.push_str(&format!(
            "### 4a. Effective conductivity of the PA12 bed\n\n![bed conductivity]({fig})\n\n*Measures* the effective \
             conductivity of a PA12 bed from `pack` ({} particles, height {:.0} µm, porosity ε = {:.3} of the fitted \
             slab) with the heat stage's kernels: a uniform flux of {FLUX_W_PER_M2} W/m² enters the exposed top surface, \
             the floor is held at the target temperature, no losses, no phase change; backward Euler to the steady state \
             ({STEPS} steps of {STEP_WITH_GAS_S} s with gas, {STEP_CONTACTS_ONLY_S} s without); k = q/(dT/dz) with dT/dz \
             fitted over the particles whose centres lie in {:.0}–{:.0} % of the bed height. Gas: N₂, k_f(T) from the \
             textbook table in `thermal::effective` (an assumption). References: the measured powder conductivity of \
             Yuan, Diller, Bourell & Beaman, Rapid Prototyping J. 19(6) (2013) 437–445, doi:10.1108/RPJ-11-2011-0118 \
             (`data/experiments/pa12_powder_conductivity.csv`), and Zehner & Schlünder, Chem. Ing. Tech. 42 (1970) \
             933–941, doi:10.1002/cite.330421408, at the slab's ε, k_s(T) of the material file and the same k_f(T). \
             Table: `{tab}`.\n\n\
             | T target [°C] | T mean [°C] | k_f [W/(m K)] | k_s [W/(m K)] | model, gas [W/(m K)] | model, contacts only | measured | Zehner–Schlünder | model/measured − 1 | late change / drop, gas / contacts only |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
            d.particles,
            d.height_m * 1e6,
            d.porosity,
            100.0 * FIT_SLAB.0,
            100.0 * FIT_SLAB.1
        ));
        let gas: Vec<&Run> = d.with_gas().collect();
        let dry: Vec<&Run> = d.contacts_only().collect();
        for (k, &tc) in TEMPERATURES_C.iter().enumerate() {
            let m = interp(&d.measured, gas[k].mean_k - 273.15);
            s.push_str(&format!(
                "| {tc:.0} | {:.2} | {:.4} | {:.4} | {:.4} | {:.5} | {m:.4} | {:.4} | {:+.1} % | {:.1e} / {:.1e} |\n",
                gas[k].mean_k - 273.15,
                gas[k].gas_conductivity_w_per_m_k,
                d.k_solid[k],
                gas[k].k_w_per_m_k,
                dry[k].k_w_per_m_k,
                d.zs(k),
                100.0 * (gas[k].k_w_per_m_k / m - 1.0),
                gas[k].late_change_k / gas[k].slab_drop_k.abs(),
                dry[k].late_change_k / dry[k].slab_drop_k.abs()
            ));
        }
        let trend_model = gas.last().map_or(f64::NAN, |r| r.k_w_per_m_k) / gas[0].k_w_per_m_k;
        let trend_meas = interp(&d.measured, 170.0) / interp(&d.measured, 30.0);
        s.push_str(&format!(
            "\nWith gas gaps the bed conducts {:+.1} % off the measurement at worst ({at:.0} °C) — **{}** (±20 %); \
             against Zehner–Schlünder {:+.1} % at worst — **{}** (±30 %). Contacts alone carry at most {:.2} % of the \
             measured conductivity — **{}**: in a polymer powder the gas, not the Hertzian contacts, carries the heat. \
             From 30 to 170 °C the model rises by a factor {trend_model:.3}, the measurement by {trend_meas:.3}: the \
             model's rise comes only from k_f(T) of N₂ (k_s of PA12 falls slightly), so a measured rise steeper than the \
             gas conductivity's points to what the model lacks — radiation across the pores, contacts that grow as the \
             powder softens, and the real (non-spherical, rough) grains; the model also rests on the assumed fluid \
             envelope f = 0.4 and smallest gap {:.1} µm of the gas law. Steady state: **{}**.\n",
            100.0 * worst,
            verdict(ok_m),
            100.0 * wz,
            verdict(ok_z),
            100.0 * cf,
            verdict(ok_c),
            HeatParams::default().min_gas_gap_m * 1e6,
            verdict(ok_s),
        ));
        v.assumptions.push(
            "Bed conductivity: N₂ conductivity k_f(T) linear in the Incropera et al. (Fundamentals of Heat and Mass \
             Transfer, 6th ed., 2007, Table A.4) values as recalled, not re-checked against a copy; the measured powder \
             values of Yuan et al. (2013) as transcribed in the HSS PA2200 material file (no copy of the paper found to check)."
                .into(),
        );
        v
    }
}
