//! The `sintering` effect of the heat stage at the level of the physics
//! (src/sinter/bed.rs driven by the thermal integrator, as the stage drives
//! it): necks of molten chains and triangles against Frenkel's early-time law
//! (validation) and against the doublet run of the library (consistency
//! check: the same neck code through another driver), hard cases (an
//! isolated molten particle, η = 1e12 and 1e2 Pa s, crystallisation in the
//! middle of growth), and the hook's neutrality when nothing sinters.

mod support;

use pbfsim::geometry::{Bed, PeriodicBox, Vec3};
use pbfsim::pipeline::Material;
use pbfsim::sinter::doublet::{DoubletViscosity, run_doublet};
use pbfsim::sinter::{BedSintering, ConstantViscosity, NeckRow, Pokluda, SinterParams, Sinterer, SurfaceTension};
use pbfsim::stages::heat::{HeatConfig, HeatParams};
use pbfsim::thermal::{
    Bottom, ContactConduction, ContactRadiusModel, ConductanceLaw, Frame, LaserSource, NetworkParams, PhaseState, RunParams, SurfaceLosses,
    StepHook, ThermalMaterial, ThermalSystem, run, run_with_hook,
};

const R: f64 = 25e-6;
const GAMMA: f64 = 0.035;
/// Centre spacing of touching neighbours: a small initial overlap (0.1 % of 2R).
const SPACING: f64 = 2.0 * R * (1.0 - 1e-3);

fn material() -> ThermalMaterial {
    let m = Material::load(std::path::Path::new(&format!("{}/data/materials/pa12.toml", env!("CARGO_MANIFEST_DIR")))).unwrap();
    HeatConfig::new(&HeatParams::default(), &m).unwrap().material
}

fn system(centres: &[[f64; 3]], bottom: Bottom) -> ThermalSystem {
    let n = centres.len();
    let centres_m = centres.iter().map(|&c| Vec3::from_array(c)).collect();
    let bed = Bed::wrapped((10..10 + n as u32).collect(), centres_m, vec![R; n], PeriodicBox::new(1e-2, 1e-2)).unwrap();
    let params = NetworkParams {
        contact: Some(ContactConduction { law: ConductanceLaw::BatchelorOBrien, radius: ContactRadiusModel::Lens }),
        gas: None,
        losses: SurfaceLosses { ambient_temperature_k: 443.15, convection_w_per_m2_k: None, emissivity: None },
        bottom,
        reference_temperature_k: 443.15,
        exposed_area_ray_spacing_m: R,
    };
    ThermalSystem::build(bed, material(), params).unwrap()
}

fn sinterer(eta: f64) -> Sinterer<Pokluda, ConstantViscosity> {
    let params = SinterParams { melt_fraction_threshold: 0.5, surface_tension: SurfaceTension::constant(GAMMA).unwrap() };
    Sinterer::new(Pokluda, ConstantViscosity { viscosity_pa_s: eta }, params)
}

fn run_params(end_time_s: f64, output_interval_s: f64) -> RunParams {
    support::explicit_run(end_time_s, output_interval_s)
}

struct Out {
    times_s: Vec<f64>,
    states: Vec<Vec<PhaseState>>,
    necks: Vec<NeckRow>,
    contacts: usize,
}

/// Runs a bed from `initial` with sintering at a constant η.
fn sinter_run(sys: &ThermalSystem, eta: f64, initial: &[PhaseState], end_s: f64, dt_out_s: f64) -> Out {
    let mut bs = BedSintering::new(sinterer(eta), sys);
    let (mut times_s, mut states) = (Vec::new(), Vec::new());
    run_with_hook(sys, &LaserSource::off(), initial, &run_params(end_s, dt_out_s), Some(&mut bs as &mut dyn StepHook), &mut |f: &Frame<'_>| {
        times_s.push(f.time_s);
        states.push(f.states.to_vec());
    })
    .unwrap();
    Out { times_s, states, contacts: bs.contacts.len(), necks: bs.rows }
}

fn molten(n: usize, t_k: f64) -> Vec<PhaseState> {
    vec![PhaseState { temperature_k: t_k, melt_fraction: 1.0 }; n]
}

fn frame_rows(necks: &[NeckRow], frame: u32) -> Vec<NeckRow> {
    necks.iter().copied().filter(|n| n.frame_index == frame).collect()
}

/// Every neck of an isothermal molten bed at constant η follows the doublet:
/// Frenkel's (x/a₀)² = γt/(η a₀) at early times (validation, 1 %), and the
/// library's doublet run at every frame (consistency check, 1e-9).
fn check_against_doublet(out: &Out, eta: f64, pairs: usize) {
    let doublet = run_doublet(&DoubletViscosity::Constant { viscosity_pa_s: eta, surface_tension_n_per_m: GAMMA }, R, &out.times_s).unwrap();
    for (k, (t, d)) in out.times_s.iter().zip(&doublet).enumerate().skip(1) {
        let rows = frame_rows(&out.necks, k as u32);
        assert_eq!(rows.len(), pairs, "frame {k}: {rows:?}");
        for r in &rows {
            assert!((r.neck_radius_m - d.neck_radius_m).abs() <= 1e-9 * d.neck_radius_m, "t = {t}: {} vs doublet {}", r.neck_radius_m, d.neck_radius_m);
            assert!((r.theta_rad - d.theta_rad).abs() <= 1e-9 * d.theta_rad);
        }
        let frenkel = (GAMMA * t / (eta * R)).sqrt();
        if frenkel < 0.05 {
            let x = rows[0].neck_radius_m / R;
            assert!((x - frenkel).abs() <= 0.01 * frenkel, "t = {t}: x/a0 = {x}, Frenkel {frenkel}");
        }
    }
}

#[test]
fn a_molten_chain_grows_its_necks_as_the_doublet_law_predicts() {
    let centres: Vec<[f64; 3]> = (0..4).map(|k| [1e-3 + k as f64 * SPACING, 1e-3, R]).collect();
    let sys = system(&centres, Bottom::Adiabatic);
    let eta = 1e4;
    let out = sinter_run(&sys, eta, &molten(4, 473.15), 1.0, 0.01);
    assert_eq!(out.contacts, 3);
    check_against_doublet(&out, eta, 3);
    // Sorted (frame, i, j), smaller id first.
    let keys: Vec<(u32, u32, u32)> = out.necks.iter().map(|n| (n.frame_index, n.particle_i, n.particle_j)).collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted);
    assert!(out.necks.iter().all(|n| n.particle_i < n.particle_j));
    // The neck outgrows the lens contact of the initial overlap: it now carries the conduction.
    let last = out.necks.last().unwrap();
    assert!(last.neck_radius_m > 5.0 * sys.links[1].contact_radius_m, "{last:?} vs lens {}", sys.links[1].contact_radius_m);
}

#[test]
fn three_mutually_touching_molten_particles_grow_three_equal_necks() {
    let h = SPACING * 3f64.sqrt() / 2.0;
    let centres = [[1e-3, 1e-3, R], [1e-3 + SPACING, 1e-3, R], [1e-3 + 0.5 * SPACING, 1e-3 + h, R]];
    let sys = system(&centres, Bottom::Adiabatic);
    let out = sinter_run(&sys, 1e4, &molten(3, 473.15), 0.5, 0.01);
    assert_eq!(out.contacts, 3);
    check_against_doublet(&out, 1e4, 3);
}

#[test]
fn a_molten_particle_with_no_neighbours_runs_and_grows_nothing() {
    let sys = system(&[[1e-3, 1e-3, 2.0 * R]], Bottom::Adiabatic);
    let out = sinter_run(&sys, 1e2, &molten(1, 473.15), 0.2, 0.05);
    assert_eq!(out.contacts, 0);
    assert!(out.necks.is_empty());
    assert_eq!(out.states.last().unwrap()[0].temperature_k, 473.15);
}

#[test]
fn a_solid_viscosity_of_1e12_grows_nothing() {
    let centres = [[1e-3, 1e-3, R], [1e-3 + SPACING, 1e-3, R]];
    let sys = system(&centres, Bottom::Adiabatic);
    let out = sinter_run(&sys, 1e12, &molten(2, 473.15), 1.0, 0.1);
    let last = out.necks.last().unwrap();
    // γ t/(η a₀) = 1.4e-9: x/a₀ ≈ 3.7e-5, far below the lens contact radius (0.045 a₀) of the overlap.
    assert!(last.theta_rad.is_finite() && last.neck_radius_m / R < 1e-4, "{last:?}");
    let a_lens = sys.links[0].contact_radius_m;
    assert!(last.neck_radius_m < a_lens);
}

#[test]
fn a_fluid_viscosity_of_1e2_reaches_coalescence_without_nan() {
    let centres = [[1e-3, 1e-3, R], [1e-3 + SPACING, 1e-3, R]];
    let sys = system(&centres, Bottom::Adiabatic);
    let out = sinter_run(&sys, 1e2, &molten(2, 473.15), 5.0, 0.5);
    for n in &out.necks {
        assert!(n.theta_rad.is_finite() && n.theta_rad <= std::f64::consts::FRAC_PI_2 && n.neck_radius_m.is_finite(), "{n:?}");
    }
    let last = out.necks.last().unwrap();
    let full = 2f64.powf(1.0 / 3.0);
    assert!((last.neck_radius_m / R - full).abs() < 0.02 * full, "x/a0 = {} at the end, full coalescence {full}", last.neck_radius_m / R);
    assert!(out.states.iter().flatten().all(|s| s.temperature_k.is_finite()));
}

#[test]
fn a_pair_that_crystallises_in_the_middle_of_growth_stops_growing() {
    // Two molten particles on a cold floor (380 K): they cool through
    // crystallisation (150 → 138 °C); below the melt-fraction threshold 0.5
    // the neck keeps its angle.
    let z = R * (1.0 - 1e-3);
    let centres = [[1e-3, 1e-3, z], [1e-3 + SPACING, 1e-3, z]];
    let sys = system(&centres, Bottom::Fixed { temperature_k: 380.0 });
    let out = sinter_run(&sys, 1e4, &molten(2, 460.0), 3.0, 0.002);
    let below = out.states.iter().position(|s| s.iter().any(|p| p.melt_fraction < 0.5)).expect("the pair never crystallised");
    let theta = |k: usize| frame_rows(&out.necks, k as u32).first().map_or(0.0, |n| n.theta_rad);
    assert!(below > 2 && theta(below - 1) > theta(1) && theta(1) > 0.0, "grew before: {} {}", theta(1), theta(below - 1));
    let frozen = theta(below);
    for k in below..out.times_s.len() {
        assert_eq!(theta(k), frozen, "frame {k} (t = {} s) grew after crystallisation", out.times_s[k]);
    }
    assert!(out.states.last().unwrap().iter().all(|p| p.melt_fraction == 0.0), "{:?}", out.states.last());
}

#[test]
fn sintering_that_never_starts_leaves_the_thermal_run_bit_identical() {
    // Solid particles heated below the melting range by a warm floor: the
    // hook runs every step but no neck grows, so every frame must equal the
    // run without the hook bit for bit. Molten, the necks change the
    // conduction and the frames differ (the check can fail).
    let z = R * (1.0 - 1e-3);
    let centres: Vec<[f64; 3]> = (0..3).map(|k| [1e-3 + k as f64 * SPACING, 1e-3, z]).collect();
    let sys = system(&centres, Bottom::Fixed { temperature_k: 448.15 });
    let init: Vec<PhaseState> = (0..3).map(|k| PhaseState { temperature_k: 430.0 + 5.0 * k as f64, melt_fraction: 0.0 }).collect();
    let plain = |init: &[PhaseState]| {
        let mut frames = Vec::new();
        run(&sys, &LaserSource::off(), init, &run_params(0.5, 0.05), &mut |f: &Frame<'_>| frames.push(f.states.to_vec())).unwrap();
        frames
    };
    let with = sinter_run(&sys, 1e2, &init, 0.5, 0.05);
    assert!(with.necks.is_empty());
    assert_eq!(plain(&init), with.states);

    let hot: Vec<PhaseState> = init.iter().map(|s| PhaseState { temperature_k: s.temperature_k + 40.0, melt_fraction: 1.0 }).collect();
    let with_hot = sinter_run(&sys, 1e2, &hot, 0.5, 0.05);
    assert!(!with_hot.necks.is_empty());
    assert_ne!(plain(&hot), with_hot.states);
}
