//! Validation of the Monte Carlo ray tracer against analytic references and
//! limits. The single-sphere test traces 18 × 1.5e6 rays (see `SPHERE_RAYS`);
//! the others run in well under a second in release.

use pbfsim::optics::geometric::{q_abs_geometric, q_abs_geometric_polarised};
use pbfsim::raytrace::testbed::{random_sequential_addition, simple_cubic_bed, RsaBedParams};
use pbfsim::geometry::{Bed, PeriodicBox};
use pbfsim::raytrace::{trace_scan, trace_single_sphere, MediumOptics, OpticalBed, Substrate, TraceParams};

/// Rays per single-sphere case. The Monte Carlo standard error of `Q_abs` is
/// `σ = s/√N`, with a per-ray relative spread `s/Q` of at most 0.63 over the
/// cases below (largest for weak absorption at n = 2, where rays bounce many
/// times). With the criterion |z| ≤ 4 a relative bias `b` is detected with 95 %
/// probability when `b ≥ (4 + 1.645) σ/Q`; for `b = 0.3 %` that needs
/// `σ/Q ≤ 5.3e-4`, i.e. `N ≥ (0.63/5.3e-4)² ≈ 1.4e6`.
const SPHERE_RAYS: u64 = 1_500_000;
/// Relative bias the single-sphere test must resolve.
const SPHERE_TARGET_BIAS: f64 = 3e-3;

#[test]
fn single_sphere_q_abs_matches_geometric_quadratures() {
    // (n, αa) from weak to opaque absorption, n from 1.2 to 2.
    let mut k = 0;
    for n in [1.2, 1.5, 2.0] {
        for ar in [0.01, 0.1, 0.3, 1.0, 3.0, 20.0] {
            k += 1;
            let t = trace_single_sphere(n, ar, SPHERE_RAYS, 100 + k).unwrap();
            let q_depol = q_abs_geometric(n, ar, 1e-12);
            let q_exact = q_abs_geometric_polarised(n, ar, 1e-12);
            let z = (t.q_abs - q_depol) / t.q_abs_std_err;
            let z_exact = (t.q_abs - q_exact) / t.q_abs_std_err;
            let detectable = (4.0 + 1.645) * t.q_abs_std_err / q_depol;
            eprintln!(
                "n={n} αa={ar}: MC {:.6} ± {:.2e}; depolarised {q_depol:.6} (z = {z:+.2}); exact {q_exact:.6} (z = {z_exact:+.2}); \
                 depolarised/exact − 1 = {:+.3} %; detectable bias {:.3} %",
                t.q_abs,
                t.q_abs_std_err,
                100.0 * (q_depol / q_exact - 1.0),
                100.0 * detectable
            );
            // The test is sized to resolve a 0.3 % bias in every case.
            assert!(detectable <= SPHERE_TARGET_BIAS, "n={n} αa={ar}: only a bias ≥ {detectable} is resolved");
            // Consistency: the Monte Carlo reproduces the depolarised model it implements.
            assert!(z.abs() < 4.0, "n={n} αa={ar}: MC {} ± {} vs depolarised {q_depol}", t.q_abs, t.q_abs_std_err);
            // Validation against exact geometric optics (s and p apart): the
            // tracer's depolarised Fresnel model stays within a 1 % budget...
            assert!((t.q_abs / q_exact - 1.0).abs() < 0.01, "n={n} αa={ar}: MC {} vs exact {q_exact}", t.q_abs);
            // ...and where the two models differ by more than the target bias,
            // the test tells them apart (the MC is > 4σ from the exact value).
            if q_depol / q_exact - 1.0 > SPHERE_TARGET_BIAS {
                assert!(z_exact.abs() > 4.0, "n={n} αa={ar}: a {:.3} % model difference not resolved", 100.0 * (q_depol / q_exact - 1.0));
            }
            let ledger = t.q_abs + t.reflected + t.transmitted + t.capped + t.roulette_balance;
            assert!((ledger - 1.0).abs() < 1e-12, "ledger {ledger}");
            assert_eq!(t.capped, 0.0);
        }
    }
}

fn pa12_like_bed(height_m: f64, seed: u64) -> OpticalBed {
    random_sequential_addition(&RsaBedParams {
        box_x_m: 0.4e-3,
        box_y_m: 0.4e-3,
        height_m,
        radius_m: 27.5e-6,
        radius_spread: 0.2,
        target_solid_fraction: 0.33,
        max_attempts: 400_000,
        seed,
    })
}

fn optics(n: f64, alpha: f64) -> MediumOptics {
    MediumOptics { n, absorption_coeff_per_m: alpha, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 }
}

#[test]
fn non_absorbing_bed_absorbs_nothing_and_splits_into_r_and_t() {
    let bed = pa12_like_bed(0.25e-3, 1);
    let params = TraceParams {
        beam_radius_m: 0.1e-3,
        scan_start_m: [0.1e-3, 0.2e-3],
        scan_end_m: [0.3e-3, 0.2e-3],
        scan_spacing_m: Some(0.1e-3),
        rays_per_position: 20_000,
        scattering: false,
        substrate: Substrate::Absorbing,
        ..Default::default()
    };
    let t = trace_scan(&bed, &optics(1.53, 0.0), &params, &mut |_| {}).unwrap();
    assert_eq!(t.positions.len(), 3);
    assert!(t.absorption_map.is_empty());
    for s in &t.positions {
        assert_eq!(s.absorbed, 0.0);
        assert_eq!(s.roulette_balance, 0.0);
        assert_eq!(s.capped, 0.0);
        assert!((s.reflected + s.transmitted - 1.0).abs() < 1e-12, "{s:?}");
        assert!(s.reflected > 0.05 && s.transmitted > 0.05, "{s:?}");
    }
    assert!(t.depth_profile.iter().all(|b| b.absorbed_fraction == 0.0));
}

#[test]
fn opaque_limit_absorbs_one_minus_bed_reflectance_at_the_surface() {
    // αr = 1e4: every ray entering a particle is absorbed within r/1000 of the surface.
    let bed = pa12_like_bed(0.35e-3, 2);
    let n = 1.5;
    let alpha = 1e4 / 27.5e-6;
    let params = TraceParams {
        beam_radius_m: 1.6e-3, // uniform over the 0.4 mm box
        scan_start_m: [0.2e-3, 0.2e-3],
        scan_end_m: [0.2e-3, 0.2e-3],
        rays_per_position: 20_000,
        depth_bin_m: 5e-6,
        ..Default::default()
    };
    let t = trace_scan(&bed, &optics(n, alpha), &params, &mut |_| {}).unwrap();
    let s = t.positions[0];
    assert!(s.ledger_error().abs() < 1e-12);
    assert!(s.transmitted < 0.01, "{s:?}"); // thick enough to be opaque as a bed
    assert!((s.absorbed - (1.0 - s.reflected - s.transmitted - s.capped - s.roulette_balance)).abs() < 1e-12);
    // A bed of Fresnel spheres reflects more than one sphere (1 − Q_abs(∞) ≈ 0.09 for n = 1.5)
    // but multiple reflections trap light: 1 − R must exceed the single-sphere Q_abs.
    let q_inf = q_abs_geometric(n, 1e4, 1e-12);
    assert!(s.absorbed > q_inf && s.absorbed < 1.0, "A = {} vs Q(∞) = {q_inf}", s.absorbed);
    // Everything is absorbed at the first particle surfaces met: the profile is the
    // depth distribution of first hits, which ends within a few particle layers.
    let prof = t.depth_profile_of(0);
    let deep: f64 = prof.iter().skip((4.0 * 55e-6 / 5e-6) as usize).sum();
    assert!(deep < 0.05 * s.absorbed, "absorbed below four diameters: {deep}");
}

#[test]
fn opaque_monolayer_top_layer_takes_the_direct_hits() {
    // Simple cubic bilayer of touching spheres, normal incidence: a fraction π/4 of
    // the rays hits the top layer directly; the lower layer is shadowed and only
    // receives light reflected by the top layer.
    let r = 1.0;
    let bed = simple_cubic_bed(4, 4, 2, r, 2.0 * r);
    let n = 1.5;
    let params = TraceParams {
        beam_radius_m: 32.0,
        scan_start_m: [4.0, 4.0],
        scan_end_m: [4.0, 4.0],
        rays_per_position: 40_000,
        depth_bin_m: 0.05,
        ..Default::default()
    };
    let t = trace_scan(&bed, &optics(n, 1e5), &params, &mut |_| {}).unwrap();
    let s = t.positions[0];
    let top: f64 = t.map_of(0).iter().filter(|e| e.particle_id >= 16).map(|e| e.absorbed_fraction).sum();
    let bottom: f64 = t.map_of(0).iter().filter(|e| e.particle_id < 16).map(|e| e.absorbed_fraction).sum();
    let direct = std::f64::consts::FRAC_PI_4 * q_abs_geometric(n, 1e5, 1e-12);
    eprintln!("A {} top {top} bottom {bottom} direct {direct} R {} T {}", s.absorbed, s.reflected, s.transmitted);
    assert!((top + bottom - s.absorbed).abs() < 1e-14);
    // Direct hits alone give `direct`; reflections add at most the reflected part of them.
    let se = 3.0 * s.absorbed_std_err;
    assert!(top > direct - se && top < std::f64::consts::FRAC_PI_4 + se, "top {top}");
    assert!(bottom < 0.1 * top, "bottom {bottom}");
}

#[test]
fn substrate_models_split_the_empty_bed() {
    let bed = OpticalBed::union(Bed { periodic: PeriodicBox::new(1e-3, 1e-3), ..Default::default() });
    let base = TraceParams { rays_per_position: 5000, incidence_angle_rad: 0.3, ..Default::default() };
    for (sub, want_r) in [(Substrate::Absorbing, 0.0), (Substrate::Transparent, 0.0), (Substrate::Specular, 0.6)] {
        let p = TraceParams { substrate: sub, substrate_reflectance: 0.6, ..base.clone() };
        let t = trace_scan(&bed, &optics(1.5, 1e4), &p, &mut |_| {}).unwrap();
        let s = t.positions[0];
        assert!((s.reflected - want_r).abs() < 1e-12 && (s.transmitted - (1.0 - want_r)).abs() < 1e-12, "{sub:?} {s:?}");
        assert_eq!(s.absorbed, 0.0);
    }
}
