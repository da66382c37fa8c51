//! Study: the error of the quasi-static mechanics of the `mechanics` effect
//! (src/sinter/mechanics.rs) on a small bed, and a molten chain against the
//! neck law's centre distances.
//!
//! The small bed: a cold 4 × 4 square layer on the floor, a molten 3 × 3 layer
//! in its pockets and a molten 2 × 2 layer in theirs (touching neighbours at
//! 0.1 % overlap, R = 25 µm), conducting through their contacts, sintering at
//! a constant η = 1e4 Pa s with gravity, for 0.5 s. The scheme at the default
//! interval (1e-3 s) and at 1e-2 s is compared with the same scheme at 1e-4 s
//! and a 1000× tighter tolerance (the reference); the error is the largest
//! distance between a particle's centre and its reference over all frames,
//! against the largest displacement. This is a **consistency** check (the
//! scheme against itself, refined). The chain check is a **validation**: the
//! chain length against (N − 1)(s₀ − Δ(θ)), θ from the neck law's analytic
//! time map at τ = γt/(a₀η).
//!
//! Shape: compute, then table, then figure, then verdict.

use super::csv::Table;
use super::svg::{Plot, Series, Style};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path};
use crate::geometry::{Bed, PeriodicBox, Vec3};
use crate::sinter::{BedSintering, ConstantViscosity, Mechanics, MechanicsParams, NeckLaw, Pokluda, SinterParams, Sinterer, SinteringMechanics, SurfaceTension};
use crate::thermal::{
    Bottom, ConductanceLaw, ContactConduction, ContactRadiusModel, LaserSource, NetworkParams, PhaseState, RunParams, Scheme, StepHook, SurfaceLosses,
    ThermalMaterial, ThermalSystem, run_with_hook,
};

const NAME: &str = "mechanics_error";
const R: f64 = 25e-6;
const GAMMA: f64 = 0.035;
const ETA: f64 = 1e4;
const SPACING: f64 = 2.0 * R * (1.0 - 1e-3);
const BOX: f64 = 1e-3;
const END_S: f64 = 0.5;
const FRAME_S: f64 = 0.02;
/// Intervals of the scheme under test and of the reference [s].
const INTERVALS_S: [f64; 2] = [1e-3, 1e-2];
const REFERENCE_INTERVAL_S: f64 = 1e-4;
/// Error of the default interval over the largest displacement.
const ERROR_TOLERANCE: f64 = 0.02;
/// Chain length against the neck law [m].
const CHAIN_TOLERANCE_M: f64 = 1e-8;

/// Centres per frame of one run, and the frame times.
struct Run {
    times_s: Vec<f64>,
    centres: Vec<Vec<Vec3>>,
    unconverged: u64,
    sweeps: u64,
    updates: u64,
}

pub(crate) struct Data {
    reference: Run,
    runs: Vec<(f64, Run)>,
    /// (interval, largest error per frame).
    errors: Vec<(f64, Vec<f64>)>,
    max_displacement_m: f64,
    chain_error_m: f64,
    chain_shrink_m: f64,
}

fn thermal_material() -> Result<ThermalMaterial, Error> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/materials/pa12.toml");
    let m = crate::pipeline::Material::load(&path).map_err(|e| Error::Missing(format!("{}: {e}", path.display())))?;
    crate::stages::heat::HeatConfig::new(&crate::stages::heat::HeatParams::default(), &m)
        .map(|c| c.material)
        .map_err(|e| Error::Missing(format!("{}: {e}", path.display())))
}

fn system(centres: &[[f64; 3]], material: &ThermalMaterial) -> Result<ThermalSystem, Error> {
    let n = centres.len();
    let centres_m = centres.iter().map(|&c| Vec3::from_array(c)).collect();
    let bed = Bed::wrapped((0..n as u32).collect(), centres_m, vec![R; n], PeriodicBox::new(BOX, BOX)).map_err(|e| Error::Scene(e.to_string()))?;
    let params = NetworkParams {
        contact: Some(ContactConduction { law: ConductanceLaw::BatchelorOBrien, radius: ContactRadiusModel::Lens }),
        gas: None,
        losses: SurfaceLosses { ambient_temperature_k: 443.15, convection_w_per_m2_k: None, emissivity: None },
        bottom: Bottom::Adiabatic,
        reference_temperature_k: 443.15,
        exposed_area_ray_spacing_m: R,
    };
    ThermalSystem::build(bed, material.clone(), params).map_err(|e| Error::Scene(e.to_string()))
}

/// The three-layer bed and its initial states (module doc).
fn small_bed() -> (Vec<[f64; 3]>, Vec<PhaseState>) {
    let h = SPACING / std::f64::consts::SQRT_2;
    let (mut c, mut s) = (Vec::new(), Vec::new());
    let x0 = 4e-4;
    for (layer, n, t, f) in [(0, 4, 443.15, 0.0), (1, 3, 470.0, 1.0), (2, 2, 470.0, 1.0)] {
        let off = x0 + layer as f64 * 0.5 * SPACING;
        for j in 0..n {
            for i in 0..n {
                c.push([off + i as f64 * SPACING, off + j as f64 * SPACING, R + layer as f64 * h]);
                s.push(PhaseState { temperature_k: t, melt_fraction: f });
            }
        }
    }
    (c, s)
}

fn run(centres: &[[f64; 3]], initial: &[PhaseState], end_s: f64, params: MechanicsParams, material: &ThermalMaterial) -> Result<Run, Error> {
    let sys = system(centres, material)?;
    let sp = SinterParams { melt_fraction_threshold: 0.5, surface_tension: SurfaceTension::Constant { surface_tension_n_per_m: GAMMA } };
    let bs = BedSintering::new(Sinterer::new(Pokluda, ConstantViscosity { viscosity_pa_s: ETA }, sp), &sys);
    let mech = Mechanics::for_bed(params, &sys.bed, &bs.contacts).map_err(|e| Error::Scene(e.to_string()))?;
    let mut hook = SinteringMechanics::coupled(bs, Some(mech), &sys);
    let rp = RunParams {
        scheme: Scheme::Explicit,
        end_time_s: end_s,
        output_interval_s: FRAME_S,
        safety: 0.5,
        implicit_step_factor: 1.0,
        time_step_s: None,
        reference_temperature_k: 443.15,
        max_steps: 10_000_000,
    };
    run_with_hook(&sys, &LaserSource::off(), initial, &rp, Some(&mut hook as &mut dyn StepHook), &mut |_| {}).map_err(|e| Error::Scene(e.to_string()))?;
    let summary = hook.mechanics.as_ref().map(|m| m.summary).unwrap_or_default();
    Ok(Run {
        times_s: hook.frames.iter().map(|f| f.1).collect(),
        centres: hook.frames.into_iter().map(|f| f.2).collect(),
        unconverged: summary.unconverged_steps,
        sweeps: summary.sweeps,
        updates: summary.steps,
    })
}

fn compute() -> Result<Data, Error> {
    let material = thermal_material()?;
    let (centres, initial) = small_bed();
    let base = MechanicsParams::default();
    let reference = run(
        &centres,
        &initial,
        END_S,
        MechanicsParams { interval_s: REFERENCE_INTERVAL_S, tolerance_m: base.tolerance_m * 1e-3, max_sweeps: 5000, ..base.clone() },
        &material,
    )?;
    let mut runs = Vec::new();
    let mut errors = Vec::new();
    for &dt in &INTERVALS_S {
        let r = run(&centres, &initial, END_S, MechanicsParams { interval_s: dt, ..base.clone() }, &material)?;
        let e: Vec<f64> = r
            .centres
            .iter()
            .zip(&reference.centres)
            .map(|(a, b)| a.iter().zip(b).map(|(p, q)| (*p - *q).norm()).fold(0.0, f64::max))
            .collect();
        errors.push((dt, e));
        runs.push((dt, r));
    }
    let c0 = &reference.centres[0];
    let max_displacement_m = reference.centres.iter().flat_map(|f| f.iter().zip(c0).map(|(p, q)| (*p - *q).norm())).fold(0.0, f64::max);
    // A molten chain of five against the neck law (validation).
    let n = 5;
    let chain: Vec<[f64; 3]> = (0..n).map(|k| [2e-4 + k as f64 * SPACING, 5e-4, R]).collect();
    let hot = vec![PhaseState { temperature_k: 470.0, melt_fraction: 1.0 }; n];
    let cr = run(&chain, &hot, 1.0, base, &material)?;
    let (mut chain_error_m, mut chain_shrink_m) = (0.0_f64, 0.0);
    for (t, c) in cr.times_s.iter().zip(&cr.centres) {
        let theta = Pokluda.angle_at_time(GAMMA * t / (R * ETA));
        let want = (n - 1) as f64 * (SPACING - R * (2.0 - Pokluda.centre_distance_ratio(theta)));
        let length = c[n - 1].x - c[0].x;
        chain_error_m = chain_error_m.max((length - want).abs());
        chain_shrink_m = (n - 1) as f64 * SPACING - length;
    }
    Ok(Data { reference, runs, errors, max_displacement_m, chain_error_m, chain_shrink_m })
}

fn table(d: &Data) -> Table {
    let mut t = Table::new(&["interval_s", "time_s", "max_error_m", "max_displacement_m"]);
    for (dt, e) in &d.errors {
        for (k, err) in e.iter().enumerate() {
            let c0 = &d.reference.centres[0];
            let disp = d.reference.centres[k].iter().zip(c0).map(|(p, q)| (*p - *q).norm()).fold(0.0, f64::max);
            t.push(vec![(*dt).into(), d.reference.times_s[k].into(), (*err).into(), disp.into()]);
        }
    }
    t
}

fn figure(d: &Data) -> Plot {
    let c0 = &d.reference.centres[0];
    let disp: Vec<(f64, f64)> = d
        .reference
        .times_s
        .iter()
        .zip(&d.reference.centres)
        .map(|(t, c)| (*t, c.iter().zip(c0).map(|(p, q)| (*p - *q).norm()).fold(0.0, f64::max) * 1e6))
        .collect();
    let mut series = vec![Series::new("largest displacement (reference)", disp, Style::Line)];
    for (dt, e) in &d.errors {
        series.push(Series::new(format!("largest error, interval {dt:.0e} s"), d.reference.times_s.iter().zip(e).map(|(t, x)| (*t, x * 1e6)).collect(), Style::Dashed));
    }
    Plot {
        title: "Quasi-static mechanics on a small sintering bed: error against the 1e-4 s reference".into(),
        x_label: "time t [s]".into(),
        y_label: "distance [µm]".into(),
        series,
        x_range: Some((0.0, END_S)),
        ..Default::default()
    }
}

/// The mechanics-error section of the study.
pub(crate) struct MechanicsError;

impl Section for MechanicsError {
    const CHAPTER: &'static str = "## 5. Sintering (`heat`, effect `sintering`)\n\n";
    type Data = Data;

    fn compute(_ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        compute()
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        vec![(NAME, table(d))]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        vec![(NAME, figure(d))]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let (tab, fig) = (table_path(NAME), figure_path(NAME));
        let err = |k: usize| d.errors[k].1.iter().copied().fold(0.0, f64::max);
        let (e_default, e_coarse) = (err(0), err(1));
        let rel = e_default / d.max_displacement_m;
        v.consistency(
            "M1",
            "mechanics at the default interval 1e-3 s against the same scheme at 1e-4 s and 1000× tighter tolerance, small bed",
            format!("largest error {e_default:.2e} m = {:.2e} of the largest displacement {:.2e} m", rel, d.max_displacement_m),
            "≤ 2 % of the largest displacement",
            rel <= ERROR_TOLERANCE,
        );
        v.consistency(
            "M2",
            "mechanics at 1e-2 s (coarse) against the reference",
            format!("largest error {e_coarse:.2e} m = {:.2e} of the largest displacement", e_coarse / d.max_displacement_m),
            "reported",
            true,
        );
        v.validation(
            "M3",
            "molten chain of 5 (η = 1e4 Pa s, 1 s): length against (N − 1)(s₀ − Δ(θ(γt/(a₀η)))) of the Pokluda geometry",
            format!("largest error {:.2e} m for a shrinkage of {:.3} µm", d.chain_error_m, d.chain_shrink_m * 1e6),
            "≤ 1e-8 m",
            d.chain_error_m <= CHAIN_TOLERANCE_M && d.chain_shrink_m > 1e-6,
        );
        let runs: Vec<String> =
            d.runs.iter().map(|(dt, r)| format!("{dt:.0e} s: {} updates, {} sweeps, {} unconverged", r.updates, r.sweeps, r.unconverged)).collect();
        v.text = format!(
            "### 5b. Mechanics over seconds: error of the quasi-static scheme\n\n\
             The `mechanics` effect moves the particles quasi-statically: each neck holds its centre distance at \
             d₀ − Δ(θ) of the Pokluda doublet, other contacts are rigid, unilateral and frictional (position-level \
             Coulomb), a particle without contact falls at the Stokes speed, all resolved by projected Gauss–Seidel \
             (`src/sinter/mechanics.rs`), coupled to the conduction as in the `heat` stage (`src/sinter/feedback.rs`). Small bed: a cold 4 × 4 layer on the floor under a molten 3 × 3 and a \
             molten 2 × 2 layer (R = 25 µm, η = 1e4 Pa s, γ = {GAMMA} N/m, 0.5 s). Reference: the same scheme at \
             1e-4 s and a 1000× tighter tolerance (a consistency check; a full inertial DEM at the 1e-7 s Rayleigh \
             step was not run).\n\n\
             | interval | largest error [m] | over the largest displacement |\n|---|---|---|\n\
             | 1e-3 s (default) | {e_default:.3e} | {:.3e} |\n| 1e-2 s | {e_coarse:.3e} | {:.3e} |\n\n\
             Runs: {}. Molten chain of five against the neck law: largest error {:.2e} m for a shrinkage of \
             {:.3} µm. Figure [{fig}]({fig}), table [{tab}]({tab}).\n",
            rel,
            e_coarse / d.max_displacement_m,
            runs.join("; "),
            d.chain_error_m,
            d.chain_shrink_m * 1e6,
        );
        v.assumptions.push(
            "Mechanics: quasi-static (the elastic relaxation, ~1e-7 s, is instantaneous on the neck time); contacts without a \
             neck are rigid (the Hertz overlap under a particle's weight at the real modulus is ~3e-11 m); a particle that does \
             not sinter cannot move while it touches the floor or another such particle, and one still at its initial position \
             is held there (without these two rules the default bed collapsed under the rigid projection: 1854 of 2000 \
             particles moved, up to 122 µm), so the far-field check of the default scene tests this assumption, not the \
             rearrangement of the surrounding powder, which is not modelled; pairwise necks up to the angle where their caps on a sphere would intersect; the \
             conduction follows the positions at every mechanics update (the links' contact radii and gas gaps), but the set of links, the \
             floor conductances and the exposed areas stay those of the initial bed; necks form during the run only at links of the network; \
             a neck formed during the run is dated back to the moment of contact (centre distance linear in time between two updates) \
             and its growth before the current thermal step is taken at the step's starting state; 'touching' and 'still at its initial \
             position' use a fixed gap of 1e-9 m (contact_tolerance_m, a model threshold apart from the solver's settling tolerance)."
                .into(),
        );
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The section's checks on their own (the harness `make validate` runs in
    /// full); prints the measured errors.
    #[test]
    fn mechanics_section_checks_pass() {
        let d = compute().unwrap();
        let v = MechanicsError::verdict(&d);
        eprintln!("{}", v.text);
        for c in &v.checks {
            eprintln!("{c:?}");
        }
        assert!(v.checks.iter().all(|c| c.pass), "{:?}", v.checks);
    }
}
