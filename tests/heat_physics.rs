//! The heat kernels against analytic references: two spheres through one
//! contact, a simple cubic chain (steady k_eff and the discrete Fourier
//! series of its transient), an isolated particle in the beam with radiation
//! only, a heating–cooling cycle with hysteresis, and hard cases.

use pbfsim::geometry::{Bed, PeriodicBox, Vec3};
use pbfsim::thermal::pair::{PairParams, analytic_pair, chain_system, pair_system, run_pair};
use pbfsim::thermal::{
    Bottom, ConductanceLaw, Keyframe, LaserSource, NetworkParams, Parts, PhaseChange,
    PhaseState, RunParams, Scheme, SurfaceLosses, TempFunction, ThermalMaterial, ThermalSystem, run,
};

const RHO: f64 = 1010.0;
const CP: f64 = 1185.0;
const K: f64 = 0.231;

fn material(phase: Option<PhaseChange>) -> ThermalMaterial {
    ThermalMaterial {
        density_kg_per_m3: RHO,
        specific_heat_j_per_kg_k: TempFunction::Constant(CP),
        conductivity_w_per_m_k: TempFunction::Constant(K),
        phase,
    }
}

fn pa12_phase() -> PhaseChange {
    PhaseChange { melt_onset_k: 451.15, melt_end_k: 457.15, crystallisation_onset_k: 423.15, crystallisation_end_k: 411.15, latent_heat_j_per_kg: 105e3 }
}

fn capacity(r: f64) -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * CP
}

fn pair(scheme: Scheme, dt: Option<f64>, t_end: f64, dt_out: f64) -> PairParams {
    PairParams {
        radius_1_m: 25e-6,
        radius_2_m: 30e-6,
        contact_radius_m: 2e-6,
        t1_k: 480.0,
        t2_k: 443.15,
        end_time_s: t_end,
        output_interval_s: dt_out,
        scheme,
        time_step_s: dt,
        law: ConductanceLaw::BatchelorOBrien,
    }
}

fn pair_rate() -> (f64, f64, f64) {
    let (c1, c2, h) = (capacity(25e-6), capacity(30e-6), 2.0 * K * 2e-6);
    (c1, c2, h * (1.0 / c1 + 1.0 / c2))
}

/// Validation: both schemes against ΔT₀ exp(−H t (1/C₁ + 1/C₂)), to 1e-6 of ΔT₀.
#[test]
fn two_spheres_follow_the_analytic_exponential_with_both_integrators() {
    let (c1, c2, lambda) = pair_rate();
    let h = 2.0 * K * 2e-6;
    let t_end = 0.25 / lambda;
    for (scheme, dt) in [(Scheme::Explicit, 4e-6 / lambda), (Scheme::BackwardEuler, 4e-6 / lambda), (Scheme::CrankNicolson, 1e-3 / lambda)] {
        let out = run_pair(&material(None), &pair(scheme, Some(dt), t_end, t_end / 5.0)).unwrap();
        assert_eq!(out.len(), 6);
        for s in &out {
            let (a1, a2) = analytic_pair(c1, c2, h, 480.0, 443.15, s.time_s);
            let (e1, e2) = ((s.t1_k - a1).abs() / 36.85, (s.t2_k - a2).abs() / 36.85);
            assert!(e1 < 1e-6 && e2 < 1e-6, "{scheme:?} t = {}: {e1:e} {e2:e}", s.time_s);
        }
    }
}

/// Validation: backward Euler at 100× the explicit stability limit is the
/// exact discrete decay ΔT_n = ΔT₀ / (1 + λΔt)ⁿ: monotone, no overshoot.
#[test]
fn implicit_is_stable_at_a_hundred_times_the_explicit_limit() {
    let (c1, c2, lambda) = pair_rate();
    let h = 2.0 * K * 2e-6;
    let limit = (c1 / h).min(c2 / h);
    let dt = 100.0 * limit;
    let out = run_pair(&material(None), &pair(Scheme::BackwardEuler, Some(dt), 20.0 * dt, dt)).unwrap();
    for (n, s) in out.iter().enumerate() {
        let want = 36.85 / (1.0 + lambda * dt).powi(n as i32);
        let got = s.t1_k - s.t2_k;
        // No overshoot beyond the round-off of T(H) (1e-13 relative).
        assert!(got > -1e-9 * 36.85 && (got - want).abs() < 1e-9 * 36.85, "step {n}: {got} vs {want}");
    }
    // The explicit scheme refuses that step instead of blowing up.
    let e = run_pair(&material(None), &pair(Scheme::Explicit, Some(dt), 20.0 * dt, dt)).unwrap_err();
    assert!(e.to_string().contains("stability limit"), "{e}");
}

/// The library's simple cubic chain with this file's constant material.
fn chain(n: usize, r: f64, a: f64, t_floor: f64) -> ThermalSystem {
    chain_system(&material(None), n, r, a, t_floor)
}

fn params(scheme: Scheme, t_end: f64, dt_out: f64, dt: Option<f64>, t_ref: f64) -> RunParams {
    RunParams {
        scheme,
        end_time_s: t_end,
        output_interval_s: dt_out,
        safety: 0.5,
        implicit_step_factor: 10.0,
        time_step_s: dt,
        reference_temperature_k: t_ref,
        max_steps: 50_000_000,
    }
}

/// A beam held still on particle `i` absorbing `fraction`, from 0 to `t_end`.
fn still_beam(power: f64, i: u32, fraction: f64, t_end: f64) -> LaserSource {
    LaserSource {
        power_w: power,
        keyframes: vec![Keyframe { time_s: 0.0, fractions: vec![(i, fraction)] }, Keyframe { time_s: t_end, fractions: vec![(i, fraction)] }],
        max_step_s: f64::INFINITY,
    }
}

/// Validation: heated at the top, cooled through the floor, the chain's
/// steady gradient gives k_eff = H/(2R) (REFERENCE §4: simple cubic chain).
#[test]
fn simple_cubic_chain_has_steady_k_eff_h_over_2r() {
    let (n, r, a) = (10, 25e-6, 2e-6);
    let sys = chain(n, r, a, 443.15);
    let h = 2.0 * K * a;
    let q = 1e-5;
    let tau = capacity(r) / h * (n * n) as f64;
    let t_end = 30.0 * tau;
    let src = still_beam(q, n as u32 - 1, 1.0, t_end);
    let init = vec![PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }; n];
    let s = run(&sys, &src, &init, &params(Scheme::BackwardEuler, t_end, t_end, Some(tau / 50.0), 443.15), &mut |_| {}).unwrap();
    let t = |k: usize| s.final_states[k].temperature_k;
    let gradient = (t(n - 1) - t(0)) / ((n - 1) as f64 * 2.0 * r);
    let k_eff = q / (2.0 * r).powi(2) / gradient;
    assert!((k_eff / (h / (2.0 * r)) - 1.0).abs() < 1e-6, "k_eff {k_eff} vs {}", h / (2.0 * r));
    // The ledger of a 30 τ run with a floor sink closes to round-off.
    assert!(s.ledger.imbalance_j.abs() < 1e-9 * s.ledger.laser_input_j, "{:?}", s.ledger);
}

/// Validation: the chain released from a uniform excess over the floor
/// follows the discrete Fourier series T_k = Σ_m c_m sin(kθ_m) e^{−λ_m t},
/// θ_m = (2m−1)π/(2N+1), λ_m = (2H/C)(1 − cos θ_m) (fixed floor node 0,
/// insulated top).
#[test]
fn chain_transient_follows_the_discrete_fourier_series() {
    let (n, r, a) = (8, 25e-6, 2e-6);
    let sys = chain(n, r, a, 443.15);
    let (h, c) = (2.0 * K * a, capacity(r));
    let init = vec![PhaseState { temperature_k: 463.15, melt_fraction: 0.0 }; n];
    let tau = c / h;
    let t_end = 5.0 * tau;
    let mut frames = Vec::new();
    run(&sys, &LaserSource::off(), &init, &params(Scheme::CrankNicolson, t_end, tau, Some(tau / 2000.0), 443.15), &mut |f| {
        frames.push((f.time_s, f.states.iter().map(|s| s.temperature_k - 443.15).collect::<Vec<_>>()))
    })
    .unwrap();
    let modes: Vec<(f64, f64)> = (1..=n)
        .map(|m| {
            let th = (2 * m - 1) as f64 * std::f64::consts::PI / (2 * n + 1) as f64;
            let num: f64 = (1..=n).map(|k| 20.0 * (k as f64 * th).sin()).sum();
            let den: f64 = (1..=n).map(|k| (k as f64 * th).sin().powi(2)).sum();
            (th, num / den)
        })
        .collect();
    for (t, temps) in &frames {
        for k in 1..=n {
            let want: f64 = modes.iter().map(|&(th, cm)| cm * (k as f64 * th).sin() * (-(2.0 * h / c) * (1.0 - th.cos()) * t).exp()).sum();
            assert!((temps[k - 1] - want).abs() < 1e-6 * 20.0, "t = {t}, k = {k}: {} vs {want}", temps[k - 1]);
        }
    }
}

fn lone_particle(r: f64, phase: Option<PhaseChange>, emissivity: f64, ambient: f64) -> ThermalSystem {
    let bed = Bed::new(vec![7], vec![Vec3::new(50e-6, 50e-6, 2.0 * r)], vec![r], PeriodicBox::new(200e-6, 200e-6)).unwrap();
    let params = NetworkParams {
        contact: None,
        gas: None,
        losses: SurfaceLosses { ambient_temperature_k: ambient, convection_w_per_m2_k: None, emissivity: Some(emissivity) },
        bottom: Bottom::Adiabatic,
        reference_temperature_k: 443.15,
        exposed_area_ray_spacing_m: 0.25e-6,
    };
    ThermalSystem::build(bed, material(phase), params).unwrap()
}

/// Validation: radiation only, the particle settles at
/// T⁴ = T_amb⁴ + P f / (ε σ A).
#[test]
fn isolated_particle_with_radiation_reaches_the_radiative_equilibrium() {
    let r = 27.5e-6;
    let sys = lone_particle(r, None, 0.92, 300.0);
    let area = sys.exposed_area_m2[0];
    assert!((area / (std::f64::consts::PI * r * r) - 1.0).abs() < 1e-3);
    let (p, f) = (7e-5, 0.1);
    let want = (300f64.powi(4) + p * f / (0.92 * pbfsim::thermal::losses::STEFAN_BOLTZMANN_W_PER_M2_K4 * area)).powf(0.25);
    let g = 4.0 * 0.92 * pbfsim::thermal::losses::STEFAN_BOLTZMANN_W_PER_M2_K4 * area * want.powi(3);
    let tau = capacity(r) / g;
    let t_end = 60.0 * tau;
    let init = [PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }];
    for scheme in [Scheme::Explicit, Scheme::BackwardEuler] {
        let s = run(&sys, &still_beam(p, 0, f, t_end), &init, &params(scheme, t_end, t_end, None, 443.15), &mut |_| {}).unwrap();
        let t = s.final_states[0].temperature_k;
        assert!((t / want - 1.0).abs() < 1e-6, "{scheme:?}: {t} vs {want}");
        assert!(s.ledger.imbalance_j.abs() < 1e-9 * s.ledger.laser_input_j, "{:?}", s.ledger);
    }
}

/// Validation of the hysteresis: heated through the melting range the
/// particle melts; cooled by radiation it stays molten above T_c2 and
/// crystallises only between T_c2 and T_c1, on cooling.
#[test]
fn heating_cooling_cycle_melts_on_heating_and_crystallises_only_on_cooling() {
    let r = 27.5e-6;
    let ph = pa12_phase();
    let sys = lone_particle(r, Some(ph.clone()), 0.92, 300.0);
    let t_heat = 0.02;
    let src = still_beam(5e-3, 0, 0.2, t_heat);
    let init = [PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }];
    let mut frames = Vec::new();
    let s = run(&sys, &src, &init, &params(Scheme::Explicit, 12.0, 1e-3, None, 443.15), &mut |f| frames.push((f.time_s, f.states[0]))).unwrap();
    let peak = s.peaks[0].max_temperature_k;
    assert!(peak > ph.melt_end_k, "peak {peak}");
    let mut prev = frames[0].1;
    let mut saw_molten_at_bed_temperature = false;
    for &(t, st) in &frames[1..] {
        if st.melt_fraction > prev.melt_fraction + 1e-12 {
            assert!(t <= t_heat + 1e-3 && st.temperature_k >= ph.melt_onset_k, "melting at t = {t}, T = {}", st.temperature_k);
        }
        if st.melt_fraction < prev.melt_fraction - 1e-12 {
            assert!(t > t_heat && st.temperature_k <= ph.crystallisation_onset_k, "crystallising at t = {t}, T = {}", st.temperature_k);
        }
        if t > t_heat && (st.temperature_k - 443.15).abs() < 5.0 {
            saw_molten_at_bed_temperature |= st.melt_fraction == 1.0;
        }
        prev = st;
    }
    assert!(saw_molten_at_bed_temperature, "the melt must stay molten at the bed temperature");
    let last = frames.last().unwrap().1;
    assert!(last.temperature_k < ph.crystallisation_end_k && last.melt_fraction == 0.0, "{last:?}");
    assert!(s.ledger.imbalance_j.abs() < 1e-9 * s.ledger.laser_input_j, "{:?}", s.ledger);
}

/// Consistency check: explicit and backward Euler on the same chain agree
/// within 3 % of the temperature rise at t = 20 τ, at automatic steps of
/// 0.5× (explicit) and 2× (implicit) the stability limit. Both are first
/// order in Δt with errors of opposite sign; at 10× the limit the implicit
/// one is off by about 6 % here (measured: 2.7 K of 47 K).
#[test]
fn explicit_and_implicit_agree_within_the_documented_tolerance() {
    let (n, r, a) = (6, 25e-6, 2e-6);
    let sys = chain(n, r, a, 443.15);
    let tau = capacity(r) / (2.0 * K * a);
    let t_end = 20.0 * tau;
    let src = still_beam(1e-5, n as u32 - 1, 1.0, t_end);
    let init = vec![PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }; n];
    let e = run(&sys, &src, &init, &params(Scheme::Explicit, t_end, t_end, None, 443.15), &mut |_| {}).unwrap();
    let mut implicit = params(Scheme::BackwardEuler, t_end, t_end, None, 443.15);
    implicit.implicit_step_factor = 2.0;
    let i = run(&sys, &src, &init, &implicit, &mut |_| {}).unwrap();
    let rise = e.final_states[n - 1].temperature_k - 443.15;
    for k in 0..n {
        let d = (e.final_states[k].temperature_k - i.final_states[k].temperature_k).abs();
        assert!(d < 3e-2 * rise, "particle {k}: {d} of {rise}");
    }
    assert!(i.steps * 3 < e.steps, "implicit {} steps, explicit {}", i.steps, e.steps);
}

/// Hard cases: huge conductance (explicit picks a small step, implicit
/// survives a large one), a particle with no contacts, ×100 power, a melting
/// onset exactly at a step boundary.
#[test]
fn hard_cases_stay_finite_bounded_and_closed() {
    // Huge conductance: a contact as wide as the particle, of a solid 1e5× more conductive.
    let mut stiff = material(None);
    stiff.conductivity_w_per_m_k = TempFunction::Constant(K * 1e5);
    let mut p = pair(Scheme::Explicit, None, 1e-3, 1e-4);
    p.contact_radius_m = 25e-6;
    let e = run_pair(&stiff, &p).unwrap();
    p.scheme = Scheme::BackwardEuler;
    p.time_step_s = Some(1e-4);
    let i = run_pair(&stiff, &p).unwrap();
    for s in e.iter().chain(&i) {
        assert!(s.t1_k.is_finite() && s.t2_k.is_finite() && s.t1_k <= 480.0 + 1e-9 && s.t2_k >= 443.15 - 1e-9, "{s:?}");
    }
    // A particle with no contacts next to a pair: it keeps its temperature.
    let sys = pair_system(&material(None), &pair(Scheme::Explicit, None, 1.0, 1.0));
    let mut bed = sys.bed.clone();
    bed.ids.push(9);
    bed.centres_m.push(Vec3::new(0.0, 1e-3, 1e-3));
    bed.radii_m.push(20e-6);
    let mut parts = Parts { links: sys.links.clone(), floor_contact_radius_m: vec![0.0; 3], floor_gas_conductance_w_per_k: vec![0.0; 3], exposed_area_m2: vec![0.0; 3] };
    parts.exposed_area_m2[2] = 0.0;
    let lone = ThermalSystem::from_parts(bed, material(None), sys.params.clone(), parts);
    let init = [PhaseState { temperature_k: 480.0, melt_fraction: 0.0 }, PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }, PhaseState { temperature_k: 450.0, melt_fraction: 0.0 }];
    let s = run(&lone, &LaserSource::off(), &init, &params(Scheme::BackwardEuler, 1.0, 0.5, None, 443.15), &mut |_| {}).unwrap();
    assert!((s.final_states[2].temperature_k - 450.0).abs() < 1e-9, "{:?}", s.final_states[2]);
    // ×100 the power of the heating-cooling cycle on a lone particle with phase change and radiation: finite, closed.
    let lp = lone_particle(27.5e-6, Some(pa12_phase()), 0.92, 443.15);
    let init = [PhaseState { temperature_k: 443.15, melt_fraction: 0.0 }];
    for scheme in [Scheme::Explicit, Scheme::BackwardEuler] {
        let s = run(&lp, &still_beam(0.5, 0, 0.2, 2e-2), &init, &params(scheme, 5e-2, 1e-3, None, 443.15), &mut |_| {}).unwrap();
        let t = s.final_states[0].temperature_k;
        assert!(t.is_finite() && t > 443.15 && s.final_states[0].melt_fraction == 1.0, "{scheme:?}: {t}");
        assert!(s.ledger.imbalance_j.abs() < 1e-9 * s.ledger.laser_input_j, "{scheme:?}: {:?}", s.ledger);
    }
    // Melting onset exactly at a step boundary: a fixed step whose end lands on T_m1.
    let ph = pa12_phase();
    let c = capacity(27.5e-6);
    let lp = ThermalSystem::build(
        Bed::new(vec![0], vec![Vec3::new(0.0, 0.0, 1e-4)], vec![27.5e-6], PeriodicBox::new(1e-3, 1e-3)).unwrap(),
        material(Some(ph.clone())),
        NetworkParams {
            contact: None,
            gas: None,
            losses: SurfaceLosses { ambient_temperature_k: 443.15, convection_w_per_m2_k: None, emissivity: None },
            bottom: Bottom::Adiabatic,
            reference_temperature_k: 443.15,
            exposed_area_ray_spacing_m: 1e-6,
        },
    )
    .unwrap();
    let power = 1e-4;
    let dt = c * (ph.melt_onset_k - 443.15) / power / 4.0;
    let mut at_onset = Vec::new();
    let s = run(&lp, &still_beam(power, 0, 1.0, 8.0 * dt), &init, &params(Scheme::Explicit, 8.0 * dt, dt, Some(dt), 443.15), &mut |f| {
        at_onset.push((f.states[0].temperature_k, f.states[0].melt_fraction))
    })
    .unwrap();
    assert!((at_onset[4].0 - ph.melt_onset_k).abs() < 1e-9 && at_onset[4].1 < 1e-9, "{:?}", at_onset[4]);
    assert!(at_onset[8].1 > 0.0 && at_onset[8].1 <= 1.0, "{:?}", at_onset[8]);
    assert!(s.ledger.imbalance_j.abs() < 1e-9 * s.ledger.laser_input_j);
    // A beam path that misses the bed (no absorbed fractions) on a bed of one particle.
    let miss = LaserSource {
        power_w: 5.0,
        keyframes: vec![Keyframe { time_s: 0.0, fractions: vec![] }, Keyframe { time_s: 1e-3, fractions: vec![] }],
        max_step_s: 1e-5,
    };
    let one = lone_particle(27.5e-6, Some(pa12_phase()), 0.92, 443.15);
    let s = run(&one, &miss, &init, &params(Scheme::BackwardEuler, 2e-3, 1e-3, None, 443.15), &mut |_| {}).unwrap();
    assert_eq!(s.ledger.laser_input_j, 0.0);
    assert!((s.final_states[0].temperature_k - 443.15).abs() < 1e-9 && s.ledger.imbalance_j.abs() < 1e-18, "{:?}", s.ledger);
}
