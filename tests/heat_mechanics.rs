//! The `mechanics` effect of the heat stage (src/sinter/mechanics.rs driven
//! by the thermal integrator, as the stage drives it, and the stage through
//! the `pbfsim` binary).
//!
//! Validation: a molten chain shrinks to the sum of the Pokluda centre
//! distances at the analytic neck angle θ(τ = γt/(a₀η)) (the neck law's
//! time map, independent of the mechanics); a doublet's centres and neck
//! radius give back the volume of the two initial spheres (the cap formula,
//! independent of the mechanics). Hard cases: three mutually touching molten
//! particles, an isolated molten particle, crystallisation in the middle of
//! growth, η = 1e12 and 1e2 Pa s. Stage: off → no new artifacts and its keys
//! do not key; on with the laser off → nothing moves beyond the settling
//! tolerance; far particles stay put in a heated scene; threads 1 vs 2
//! bit-identical.

use pbfsim::geometry::{Bed, PeriodicBox, Vec3};
use pbfsim::pipeline::Material;
use pbfsim::sinter::{
    BedSintering, ConstantViscosity, Mechanics, MechanicsParams, NeckLaw, Pokluda, SinterParams, Sinterer, SinteringMechanics, SurfaceTension, doublet_volume_m3,
};
use pbfsim::stages::heat::{HeatConfig, HeatParams};
use pbfsim::thermal::{
    Bottom, ConductanceLaw, ContactConduction, ContactRadiusModel, Frame, GasGap, LaserSource, LinkValues, NetworkParams, PhaseState, RunParams,
    StepHook, StepView, SurfaceLosses, ThermalMaterial, ThermalSystem, run_with_hook,
};
mod support;

use std::path::Path;

const R: f64 = 25e-6;
const GAMMA: f64 = 0.035;
/// Centre spacing of touching neighbours: a small initial overlap (0.1 % of 2R).
const SPACING: f64 = 2.0 * R * (1.0 - 1e-3);
const BOX: f64 = 1e-2;

fn material() -> ThermalMaterial {
    let m = Material::load(Path::new(&format!("{}/data/materials/pa12.toml", env!("CARGO_MANIFEST_DIR")))).unwrap();
    HeatConfig::new(&HeatParams::default(), &m).unwrap().material
}

fn system(centres: &[[f64; 3]], bottom: Bottom) -> ThermalSystem {
    let bed = Bed::wrapped((10..10 + centres.len() as u32).collect(), centres.iter().map(|&c| Vec3::from_array(c)).collect(), vec![R; centres.len()], PeriodicBox::new(BOX, BOX)).unwrap();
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

fn run_params(end_time_s: f64, output_interval_s: f64) -> RunParams {
    support::explicit_run(end_time_s, output_interval_s)
}

struct Out {
    times_s: Vec<f64>,
    states: Vec<Vec<PhaseState>>,
    /// Centres per frame.
    centres: Vec<Vec<Vec3>>,
    /// θ of each neck contact (in contact order) per frame.
    theta: Vec<Vec<f64>>,
    mech: Mechanics,
}

/// Runs a bed from `initial` with sintering at a constant η and mechanics.
fn mech_run(sys: &ThermalSystem, eta: f64, initial: &[PhaseState], end_s: f64, dt_out_s: f64, params: MechanicsParams) -> Result<Out, String> {
    let sp = SinterParams { melt_fraction_threshold: 0.5, surface_tension: SurfaceTension::constant(GAMMA).unwrap() };
    let bs = BedSintering::new(Sinterer::new(Pokluda, ConstantViscosity { viscosity_pa_s: eta }, sp), sys);
    let mech = Mechanics::for_bed(params, &sys.bed, &bs.contacts).map_err(|e| e.to_string())?;
    let mut hook = SinteringMechanics::coupled(bs, Some(mech), sys);
    let (mut times_s, mut states) = (Vec::new(), Vec::new());
    let mut theta = Vec::new();
    run_with_hook(sys, &LaserSource::off(), initial, &run_params(end_s, dt_out_s), Some(&mut hook as &mut dyn StepHook), &mut |f: &Frame<'_>| {
        times_s.push(f.time_s);
        states.push(f.states.to_vec());
    })
    .map_err(|e| e.to_string())?;
    // θ per frame from the necks rows (contact order = id-pair order).
    let contacts = hook.sintering.contacts.clone();
    for k in 0..times_s.len() {
        theta.push(
            contacts
                .iter()
                .map(|c| {
                    hook.sintering.rows.iter().find(|r| r.frame_index == k as u32 && r.particle_i == c.id_i.min(c.id_j) && r.particle_j == c.id_i.max(c.id_j)).map_or(0.0, |r| r.theta_rad)
                })
                .collect(),
        );
    }
    let centres = hook.frames.iter().map(|f| f.2.clone()).collect();
    Ok(Out { times_s, states, centres, theta, mech: hook.mechanics.unwrap() })
}

fn molten(n: usize, t_k: f64) -> Vec<PhaseState> {
    vec![PhaseState { temperature_k: t_k, melt_fraction: 1.0 }; n]
}

/// Centre distance of the Pokluda doublet at θ over a₀ (the neck law's own geometry).
fn pokluda_distance_m(theta: f64) -> f64 {
    R * Pokluda.centre_distance_ratio(theta)
}

/// Validation: an isothermal molten chain at constant η shrinks to the sum
/// of its necks' centre distances, with θ from the neck law's analytic time
/// map at τ = γt/(a₀η) (not from the run): L(t) = (N − 1)(s₀ − (2a₀ − d(θ(t)))),
/// s₀ the initial spacing, within 10 nm (the projection tolerance is 1 nm
/// per constraint); the shrinkage itself is micrometres.
#[test]
fn a_molten_chain_shrinks_as_its_necks_predict() {
    let n = 5;
    let eta = 1e4;
    let centres: Vec<[f64; 3]> = (0..n).map(|k| [1e-3 + k as f64 * SPACING, 1e-3, R]).collect();
    let sys = system(&centres, Bottom::Adiabatic);
    let out = mech_run(&sys, eta, &molten(n, 470.0), 1.0, 0.05, MechanicsParams::default()).unwrap();
    let mut shrink_end = 0.0;
    for (k, t) in out.times_s.iter().enumerate() {
        let theta = Pokluda.angle_at_time(GAMMA * t / (R * eta));
        let expected = (n - 1) as f64 * (SPACING - (2.0 * R - pokluda_distance_m(theta)));
        let c = &out.centres[k];
        let length = c[n - 1].x - c[0].x;
        assert!((length - expected).abs() < 1e-8, "t = {t}: chain {length} m, necks predict {expected} m");
        // Symmetric: the middle particle stays where it was.
        assert!((c[n / 2].x - centres[n / 2][0]).abs() < 1e-9, "middle moved to {}", c[n / 2].x);
        shrink_end = (n - 1) as f64 * SPACING - length;
    }
    assert!(shrink_end > 5e-6, "the chain shrank only {shrink_end} m");
}

/// Validation: the doublet's centre distance d from the mechanics and its
/// neck radius x from the neck law give back a sphere radius
/// a = √((d/2)² + x²) and cos θ = d/(2a) whose two-cap volume equals the two
/// initial spheres' to 1e-6 (Pokluda's volume conservation, checked through
/// the independent cap formula), while θ reaches 1 rad.
#[test]
fn a_doublet_approaches_by_the_volume_conserving_geometry() {
    let eta = 1e3;
    // Barely touching (so d₀ ≈ 2a₀).
    let s0 = 2.0 * R * (1.0 - 1e-9);
    let sys = system(&[[1e-3, 1e-3, R], [1e-3 + s0, 1e-3, R]], Bottom::Adiabatic);
    let out = mech_run(&sys, eta, &molten(2, 470.0), 1.0, 0.1, MechanicsParams::default()).unwrap();
    let v0 = 2.0 * (4.0 / 3.0) * std::f64::consts::PI * R.powi(3);
    let mut last_theta = 0.0;
    for k in 1..out.times_s.len() {
        let theta = out.theta[k][0];
        let x = R * Pokluda.neck_ratio(theta);
        let d = (out.centres[k][1] - out.centres[k][0]).norm();
        let a = ((0.5 * d).powi(2) + x * x).sqrt();
        let v = doublet_volume_m3(a, libm::acos(0.5 * d / a));
        assert!((v / v0 - 1.0).abs() < 1e-6, "t = {}: volume error {}", out.times_s[k], v / v0 - 1.0);
        last_theta = theta;
    }
    assert!(last_theta > 1.0, "θ only reached {last_theta}");
}

/// Hard case: three mutually touching molten particles (an equilateral
/// triangle) shrink as one: the three distances stay equal to d₀ − Δ(θ).
#[test]
fn three_mutually_touching_molten_particles_shrink_together() {
    let h = SPACING * 3f64.sqrt() / 2.0;
    let c = [[1e-3, 1e-3, R], [1e-3 + SPACING, 1e-3, R], [1e-3 + 0.5 * SPACING, 1e-3 + h, R]];
    let sys = system(&c, Bottom::Adiabatic);
    let out = mech_run(&sys, 1e4, &molten(3, 470.0), 1.0, 0.1, MechanicsParams::default()).unwrap();
    let p = out.centres.last().unwrap();
    let t = *out.times_s.last().unwrap();
    let theta = Pokluda.angle_at_time(GAMMA * t / (R * 1e4));
    let want = SPACING - (2.0 * R - pokluda_distance_m(theta));
    for (a, b) in [(0, 1), (1, 2), (0, 2)] {
        let d = (p[b] - p[a]).norm();
        assert!((d - want).abs() < 1e-8, "{a}-{b}: {d} vs {want}");
    }
    assert!(SPACING - want > 1e-6);
    assert_eq!(out.mech.summary.unconverged_steps, 0);
}

/// Hard case: a molten particle without neighbours above the floor: nothing
/// pulls it, and the initial bed is taken as settled, so it stays where it
/// is (no neck, no NaN, no motion).
#[test]
fn a_molten_particle_with_no_neighbours_stays_and_stays_finite() {
    let sys = system(&[[1e-3, 1e-3, 4.0 * R]], Bottom::Adiabatic);
    let out = mech_run(&sys, 1e3, &molten(1, 470.0), 0.2, 0.01, MechanicsParams::default()).unwrap();
    assert!(out.centres.iter().all(|c| c[0] == Vec3::new(1e-3, 1e-3, 4.0 * R)), "{:?}", out.centres.last());
    assert!(out.states.iter().flatten().all(|s| s.temperature_k.is_finite()));
    assert_eq!(out.mech.summary.unconverged_steps, 0);
}

/// Hard case: a pair that crystallises in the middle of neck growth stops
/// approaching: once below the threshold its centre distance is frozen.
#[test]
fn a_pair_that_crystallises_mid_growth_stops_approaching() {
    let z = R * (1.0 - 1e-3);
    let c = [[1e-3, 1e-3, z], [1e-3 + SPACING, 1e-3, z]];
    let sys = system(&c, Bottom::Fixed { temperature_k: 380.0 });
    let out = mech_run(&sys, 1e4, &molten(2, 460.0), 3.0, 0.01, MechanicsParams::default()).unwrap();
    let below = out.states.iter().position(|s| s.iter().any(|p| p.melt_fraction < 0.5)).expect("the pair never crystallised");
    let d = |k: usize| (out.centres[k][1] - out.centres[k][0]).norm();
    assert!(below > 2 && d(below - 1) < d(1) && d(1) < SPACING, "approached before: {} {} {}", SPACING, d(1), d(below - 1));
    for k in below..out.times_s.len() {
        assert!((d(k) - d(below)).abs() < 1e-12, "frame {k} (t = {} s) moved after crystallisation: {} vs {}", out.times_s[k], d(k), d(below));
    }
}

/// Hard case: η = 1e12 Pa s (solid) moves nothing beyond 1e-12 m; η = 1e2
/// Pa s drives the doublet to full coalescence (d → 0) without a NaN.
#[test]
fn viscosities_of_1e12_and_1e2_are_handled() {
    let c = [[1e-3, 1e-3, R], [1e-3 + SPACING, 1e-3, R]];
    let sys = system(&c, Bottom::Adiabatic);
    let solid = mech_run(&sys, 1e12, &molten(2, 470.0), 0.5, 0.1, MechanicsParams::default()).unwrap();
    let moved = solid.mech.displacement_m().into_iter().fold(0.0, f64::max);
    assert!(moved < 1e-12, "{moved}");
    let fluid = mech_run(&sys, 1e2, &molten(2, 470.0), 5.0, 0.5, MechanicsParams::default()).unwrap();
    let p = fluid.centres.last().unwrap();
    let d = (p[1] - p[0]).norm();
    assert!(p.iter().all(|c| c.is_finite()), "{p:?}");
    assert!(d < 0.05 * R, "centre distance {d} m after 5 s at 1e2 Pa s");
}

// ---------------------------------------------------------------- stage level

use support::DEFAULT_HEAT_EFFECTS as DEFAULT_EFFECTS;

/// The 200-particle small scene with 100 ms of heating after the scan.
fn scene(heat: &str) -> String {
    let tail = format!("[heat]\nbeam_radius_um = 60.0\ndwell_time_s = 0.1\noutput_interval_s = 0.02\n{heat}\n");
    support::SmallScene { stages: &["heat"], material_extra: "", particle_count: 200, tail: &tail }.text()
}

fn run(dir: &Path, heat: &str, store: &Path, threads: Option<&str>) -> Vec<serde_json::Value> {
    let s = support::write(dir, "scene.toml", &scene(heat));
    support::run_threads(&s, store, threads)
}

fn stage<'a>(v: &'a [serde_json::Value], name: &str) -> &'a serde_json::Value {
    v.iter().find(|o| o["stage"] == name).unwrap()
}

fn rows(store: &Path, hash: &str) -> Vec<serde_json::Value> {
    support::show_rows(store, hash)
}

fn mech_effects(extra: &str) -> String {
    format!("effects = [{DEFAULT_EFFECTS}, \"sintering\", \"mechanics\"]\n{extra}")
}

/// Off: the mechanics keys do not key and no new artifact appears. With
/// the laser off (nothing melts): the thermal outputs are bit-identical to
/// the run without mechanics, and no particle moves by more than the
/// settling tolerance, the projection tolerance `mechanics_tolerance_m`
/// (1e-9 m): the settled bed is an equilibrium of the scheme.
#[test]
fn off_costs_nothing_and_the_laser_off_bed_stays_put() {
    let dir = tempfile::tempdir().unwrap();
    let st = dir.path().join("st");
    let sint = format!("effects = [{DEFAULT_EFFECTS}, \"sintering\"]\nlaser_power_w = 0.0");
    let off = run(dir.path(), &sint, &st, None);
    assert!(stage(&off, "heat")["outputs"].get("particle_positions").is_none());
    let again = run(dir.path(), &format!("{sint}\nmechanics_interval_s = 0.5\nmechanics_max_sweeps = 3"), &st, None);
    assert_eq!(stage(&again, "heat")["status"], "hit");

    let on = run(dir.path(), &mech_effects("laser_power_w = 0.0"), &st, None);
    let (a, b) = (stage(&off, "heat"), stage(&on, "heat"));
    assert_eq!(b["status"], "ran");
    for slot in ["thermal_frames", "energy_ledger", "peak_temperature", "necks"] {
        assert_eq!(a["outputs"][slot], b["outputs"][slot], "{slot}");
    }
    let pos = rows(&st, b["outputs"]["particle_positions"].as_str().unwrap());
    assert_eq!(pos.len() % 200, 0);
    let moved = pos.iter().map(|r| r["displacement_m"].as_f64().unwrap()).fold(0.0, f64::max);
    assert!(moved <= 1e-9, "largest displacement {moved} m with the laser off");
    let dens = rows(&st, b["outputs"]["densification"].as_str().unwrap());
    assert!(dens.iter().all(|r| r["heated_particles"] == 0), "{:?}", dens.first());
}

/// In a heated scene the track sinters and moves, the particles far from it
/// (centre more than 100 µm, four radii of the d50, from every particle that reached the
/// melting onset) move by less than the settling tolerance 1e-9 m; the
/// heated region densifies; threads 1 and 2 give bit-identical artifacts.
#[test]
fn a_heated_scene_densifies_far_particles_stay_and_threads_agree() {
    let dir = tempfile::tempdir().unwrap();
    let (s1, s2) = (dir.path().join("s1"), dir.path().join("s2"));
    let one = run(dir.path(), &mech_effects(""), &s1, Some("1"));
    let two = run(dir.path(), &mech_effects(""), &s2, Some("2"));
    let (h1, h2) = (stage(&one, "heat"), stage(&two, "heat"));
    for slot in ["thermal_frames", "necks", "particle_positions", "densification"] {
        assert!(h1["outputs"][slot].is_string(), "{slot}");
        assert_eq!(h1["outputs"][slot], h2["outputs"][slot], "{slot}");
    }
    let peaks = rows(&s1, h1["outputs"]["peak_temperature"].as_str().unwrap());
    let pos = rows(&s1, h1["outputs"]["particle_positions"].as_str().unwrap());
    let dens = rows(&s1, h1["outputs"]["densification"].as_str().unwrap());
    let onset = 451.15; // melt_onset_c = 178 in data/materials/pa12.toml
    let frame0: Vec<&serde_json::Value> = pos.iter().filter(|r| r["frame_index"] == 0).collect();
    let last_frame = pos.last().unwrap()["frame_index"].clone();
    let last: Vec<&serde_json::Value> = pos.iter().filter(|r| r["frame_index"] == last_frame).collect();
    let xyz = |r: &serde_json::Value| [r["x_m"].as_f64().unwrap(), r["y_m"].as_f64().unwrap(), r["z_m"].as_f64().unwrap()];
    let necks = rows(&s1, h1["outputs"]["necks"].as_str().unwrap());
    let sintered: std::collections::BTreeSet<u64> = necks.iter().flat_map(|n| [n["particle_i"].as_u64().unwrap(), n["particle_j"].as_u64().unwrap()]).collect();
    let heated: Vec<[f64; 3]> = frame0.iter().filter(|r| sintered.contains(&r["particle_id"].as_u64().unwrap())).map(|r| xyz(r)).collect();
    assert!(heated.len() >= 5, "only {} particles sintered", heated.len());
    assert!(peaks.iter().filter(|p| p["t_max_k"].as_f64().unwrap() >= onset).count() >= heated.len());
    let l = 0.3e-3;
    let image = |d: f64| d - l * (d / l).round();
    let mut far = 0;
    let mut far_moved = 0.0_f64;
    for (r0, r1) in frame0.iter().zip(&last) {
        let p = xyz(r0);
        let near = heated.iter().any(|h| {
            let (dx, dy, dz) = (image(p[0] - h[0]), image(p[1] - h[1]), p[2] - h[2]);
            (dx * dx + dy * dy + dz * dz).sqrt() < 100e-6
        });
        if !near {
            far += 1;
            let d = r1["displacement_m"].as_f64().unwrap();
            far_moved = far_moved.max(d);
        }
    }
    assert!(far > 20, "only {far} far particles");
    assert!(far_moved <= 1e-9, "a far particle moved {far_moved} m ({far} far particles)");
    let moved = last.iter().map(|r| r["displacement_m"].as_f64().unwrap()).fold(0.0, f64::max);
    assert!(moved > 1e-7, "the track did not move: {moved} m");
    let (phi0, phi1) = (dens[0]["solid_fraction"].as_f64().unwrap(), dens.last().unwrap()["solid_fraction"].as_f64().unwrap());
    assert!(phi1 > phi0, "solid fraction {phi0} → {phi1}");
}

#[test]
fn mechanics_without_sintering_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let s = support::write(dir.path(), "bad.toml", &scene(&format!("effects = [{DEFAULT_EFFECTS}, \"mechanics\"]")));
    let out = support::pbfsim_threads(&["run", s.to_str().unwrap(), "--store", dir.path().join("st").to_str().unwrap()], None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("mechanics") && err.contains("sintering"), "{err}");
}

// ------------------------------------------------ coupling (issue 10, part 2)

/// A network with gas-gap conduction (so non-touching neighbours have links).
fn system_with_gas(centres: &[[f64; 3]]) -> ThermalSystem {
    let bed = Bed::wrapped((10..10 + centres.len() as u32).collect(), centres.iter().map(|&c| Vec3::from_array(c)).collect(), vec![R; centres.len()], PeriodicBox::new(BOX, BOX)).unwrap();
    let params = NetworkParams {
        contact: Some(ContactConduction { law: ConductanceLaw::BatchelorOBrien, radius: ContactRadiusModel::Lens }),
        gas: Some(GAS),
        losses: SurfaceLosses { ambient_temperature_k: 443.15, convection_w_per_m2_k: None, emissivity: None },
        bottom: Bottom::Adiabatic,
        reference_temperature_k: 443.15,
        exposed_area_ray_spacing_m: R,
    };
    ThermalSystem::build(bed, material(), params).unwrap()
}

const GAS: GasGap = GasGap { gas_conductivity_w_per_m_k: 0.035, fluid_layer_ratio: 0.4, min_gap_m: 0.1e-6 };

/// A bent molten chain A–B–C (necks A–B and B–C, angle α at B) whose ends
/// start 0.5 µm apart: as the necks shrink |AB| and |BC|, |AC| shrinks in
/// proportion and A and C come into contact during the run.
fn bent_chain() -> Vec<[f64; 3]> {
    let gap0 = 0.5e-6;
    let half = (2.0 * R + gap0) / (2.0 * SPACING);
    let alpha = 2.0 * half.asin();
    let b = [1e-3, 1e-3, 3.0 * R];
    let a = [b[0] + SPACING * (0.5 * alpha).sin(), b[1] + SPACING * (0.5 * alpha).cos(), b[2]];
    let c = [b[0] - SPACING * (0.5 * alpha).sin(), b[1] + SPACING * (0.5 * alpha).cos(), b[2]];
    vec![a, b, c]
}

/// Records the link values the thermal steps use, after every step.
struct Recording<'a, H: StepHook> {
    inner: &'a mut H,
    /// Per step: (end time, mechanics updates so far, contact radii, gas conductances).
    log: Vec<(f64, u64, Vec<f64>, Vec<f64>)>,
    updates: Box<dyn Fn(&H) -> u64 + Send + 'a>,
}

impl<H: StepHook> StepHook for Recording<'_, H> {
    fn after_step(&mut self, step: &StepView<'_>, links: &mut LinkValues<'_>) -> Result<(), pbfsim::thermal::ThermalError> {
        self.inner.after_step(step, links)?;
        let u = (self.updates)(self.inner);
        self.log.push((step.time_s + step.dt_s, u, links.contact_radius_m.to_vec(), links.gas_conductance_w_per_k.to_vec()));
        Ok(())
    }
    fn on_frame(&mut self, frame_index: u32, time_s: f64) {
        self.inner.on_frame(frame_index, time_s);
    }
}

type Coupled = SinteringMechanics<Pokluda, ConstantViscosity>;

fn coupled(sys: &ThermalSystem, eta: f64, params: MechanicsParams) -> Coupled {
    let sp = SinterParams { melt_fraction_threshold: 0.5, surface_tension: SurfaceTension::constant(GAMMA).unwrap() };
    let bs = BedSintering::new(Sinterer::new(Pokluda, ConstantViscosity { viscosity_pa_s: eta }, sp), sys);
    let mech = Mechanics::for_bed(params, &sys.bed, &bs.contacts).unwrap();
    SinteringMechanics::coupled(bs, Some(mech), sys)
}

fn link_of(sys: &ThermalSystem, i: u32, j: u32) -> usize {
    sys.links.iter().position(|l| (l.i, l.j) == (i.min(j), i.max(j))).expect("no link")
}

/// Necks forming during the run: the ends of a bent molten chain meet and
/// start a neck of their own (one neck formed, in the `necks` rows from then
/// on, sorted by pair in every frame), and from then on their distance
/// stays within the tolerance of d_f − Δ(θ) ≤ 2R, below the touching
/// distance.
#[test]
fn the_ends_of_a_bent_molten_chain_meet_and_form_a_neck() {
    let sys = system_with_gas(&bent_chain());
    assert_eq!(sys.links.len(), 3, "A–C must be a gas link");
    let mut hook = coupled(&sys, 1e4, MechanicsParams { gravity_m_per_s2: 0.0, ..MechanicsParams::default() });
    assert_eq!(hook.sintering.contacts.len(), 2);
    let mut frames = 0;
    run_with_hook(&sys, &LaserSource::off(), &molten(3, 470.0), &run_params(0.6, 0.02), Some(&mut hook as &mut dyn StepHook), &mut |_| frames += 1).unwrap();
    let m = hook.mechanics.as_ref().unwrap();
    assert_eq!(m.summary.necks_formed, 1);
    assert_eq!(hook.sintering.contacts.len(), 3);
    let (a, c) = (10, 12);
    let rows: Vec<_> = hook.sintering.rows.iter().filter(|r| (r.particle_i, r.particle_j) == (a, c)).collect();
    let first = rows.first().expect("no A–C neck row").frame_index;
    assert!(first > 1 && rows.len() as u32 == frames - first, "A–C rows from frame {first}: {} of {frames}", rows.len());
    assert!(rows.last().unwrap().theta_rad > 0.0);
    for f in 0..frames {
        let keys: Vec<(u32, u32)> = hook.sintering.rows.iter().filter(|r| r.frame_index == f).map(|r| (r.particle_i, r.particle_j)).collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]), "frame {f}: {keys:?}");
    }
    let d_ac: Vec<f64> = hook.frames.iter().map(|f| (f.2[2] - f.2[0]).norm()).collect();
    assert!(d_ac[0] > 2.0 * R + 0.4e-6);
    for (k, d) in d_ac.iter().enumerate().skip(first as usize) {
        assert!(*d <= 2.0 * R + 1e-9, "frame {k}: |AC| = {d}");
    }
    assert!(d_ac.last().unwrap() < &d_ac[first as usize]);
    assert_eq!(m.summary.unconverged_steps, 0);
}

/// Displacements feed back into conduction, at the stated cadence: the
/// link values change only at mechanics updates (every `interval_s` and at
/// every frame), and after each update the gas conductance of A–C equals
/// the gas-gap law at the current centre distance, evaluated here with the
/// law's own function on the distance of the recorded positions (a
/// consistency check of the coupling: the law is the network's); it grows
/// as the ends approach. Once A–C has a neck, its contact radius follows the
/// neck (x = a sin θ) instead of the lens of the overlap.
#[test]
fn conduction_follows_the_positions_at_every_mechanics_update() {
    let sys = system_with_gas(&bent_chain());
    let k_ac = link_of(&sys, 0, 2);
    let g0 = sys.links[k_ac].gas_conductance_w_per_k;
    let mut inner = coupled(&sys, 1e4, MechanicsParams { gravity_m_per_s2: 0.0, interval_s: 0.005, ..MechanicsParams::default() });
    let log = {
        let mut rec = Recording { inner: &mut inner, log: Vec::new(), updates: Box::new(|h: &Coupled| h.mechanics.as_ref().map_or(0, |m| m.summary.steps)) };
        run_with_hook(&sys, &LaserSource::off(), &molten(3, 470.0), &RunParams { time_step_s: Some(1e-3), ..run_params(0.6, 0.1) }, Some(&mut rec as &mut dyn StepHook), &mut |_| {}).unwrap();
        rec.log
    };
    let (mut changes, mut due) = (0, 0);
    for w in log.windows(2) {
        let (before, after) = (&w[0], &w[1]);
        due += usize::from(after.1 != before.1);
        if after.1 == before.1 {
            assert_eq!(after.3, before.3, "gas conductances changed at t = {} s without a mechanics update", after.0);
        } else if after.3[k_ac] != before.3[k_ac] {
            changes += 1;
        }
    }
    // Thermal steps of 1 ms, 0.6 s at 0.005 s: 120 updates due, one every
    // fifth step (frames fall on update times); the A–C gap closes throughout.
    assert!((119..=121).contains(&due), "{due} updates due");
    assert!(changes >= 100, "A–C gas conductance changed at only {changes} updates");
    let m = inner.mechanics.as_ref().unwrap();
    let d = (m.position_m[2] - m.position_m[0]).norm();
    let last = log.last().unwrap();
    let want = GAS.pair_conductance_w_per_k(R, R, d, sys.material.conductivity_w_per_m_k.value(443.15), sys.material.conductivity_w_per_m_k.value(443.15));
    assert_eq!(last.3[k_ac], want);
    assert!(want > g0, "gas conductance {want} W/K not above the initial {g0} W/K");
    assert_eq!(m.summary.necks_formed, 1);
    let ac = inner.sintering.contacts.last().unwrap();
    let neck = inner.sintering.neck_radius_m(ac);
    assert!(neck > 0.0 && last.2[k_ac] == neck.max(ac.bed_contact_radius_m), "{} vs {neck}", last.2[k_ac]);
}

/// Hard case: a molten particle that comes into contact with a solid one
/// forms no neck (both must be molten); with the mechanics on and nothing
/// molten, no link value is ever recomputed.
#[test]
fn a_contact_with_a_solid_particle_forms_no_neck() {
    let sys = system_with_gas(&bent_chain());
    let mut hook = coupled(&sys, 1e4, MechanicsParams { gravity_m_per_s2: 0.0, ..MechanicsParams::default() });
    let mut states = molten(3, 470.0);
    // C solid: B–C does not grow, so only A–B shrinks and A swings past C without a neck to it.
    states[2] = PhaseState { temperature_k: 443.15, melt_fraction: 0.0 };
    run_with_hook(&sys, &LaserSource::off(), &states, &run_params(0.6, 0.05), Some(&mut hook as &mut dyn StepHook), &mut |_| {}).unwrap();
    assert_eq!(hook.mechanics.as_ref().unwrap().summary.necks_formed, 0);
    assert!(hook.sintering.rows.iter().all(|r| r.particle_j != 12 || r.particle_i == 11 && r.theta_rad == 0.0));

    let mut cold = coupled(&sys, 1e4, MechanicsParams::default());
    let solid = vec![PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }; 3];
    run_with_hook(&sys, &LaserSource::off(), &solid, &run_params(0.1, 0.05), Some(&mut cold as &mut dyn StepHook), &mut |_| {}).unwrap();
    let fb = cold.feedback.as_ref().unwrap().summary;
    assert!(fb.updates > 0 && fb.link_recomputations == 0, "{fb:?}");
}
