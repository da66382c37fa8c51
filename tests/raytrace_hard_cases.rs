//! Hard cases of the ray tracer: each must stay finite and conserve energy.

use pbfsim::raytrace::testbed::{random_sequential_addition, simple_cubic_bed, RsaBedParams};
use pbfsim::geometry::{Bed, PeriodicBox, Vec3};
use pbfsim::raytrace::{trace_scan, MediumOptics, OpticalBed, RayResult, Substrate, TraceParams, Tracer};

fn optics(n: f64, alpha: f64) -> MediumOptics {
    MediumOptics { n, absorption_coeff_per_m: alpha, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 }
}

/// Defaults with depth bins suited to beds of unit-radius spheres.
fn unit() -> TraceParams {
    TraceParams { depth_bin_m: 0.1, ..TraceParams::default() }
}

fn check_ledger(r: &RayResult) {
    let o = r.outcome;
    let sum = o.absorbed + o.reflected + o.transmitted + o.capped + o.roulette_balance;
    assert!((sum - 1.0).abs() < 1e-12, "ledger {sum}: {o:?}");
    let dep: f64 = r.deposits.iter().map(|d| d.1).sum();
    assert!((dep - o.absorbed).abs() < 1e-12, "deposits {dep} vs absorbed {}", o.absorbed);
    assert!([o.absorbed, o.reflected, o.transmitted, o.capped].iter().all(|v| v.is_finite() && *v >= 0.0));
}

/// Two spheres of radius 1 stacked along z, centre distance `gap` (< 2: overlapping).
fn pair(gap: f64) -> OpticalBed {
    let centres = vec![Vec3::new(5.0, 5.0, 1.0), Vec3::new(5.0, 5.0, 1.0 + gap)];
    OpticalBed::union(Bed::new(vec![10, 20], centres, vec![1.0, 1.0], PeriodicBox::new(10.0, 10.0)).unwrap())
}

#[test]
fn grazing_rays_tangent_to_a_sphere() {
    let bed = pair(3.0);
    let p = unit();
    let tr = Tracer::new(&bed, &optics(1.5, 0.3), &p).unwrap();
    // Vertical rays exactly tangent to both spheres, and one ulp inside/outside.
    for x in [6.0, 6.0f64.next_down(), 6.0f64.next_up(), 4.0, 4.0f64.next_up()] {
        for k in 0..50 {
            let r = tr.trace_ray([x, 5.0, 9.0], [0.0, 0.0, -1.0], k).unwrap();
            check_ledger(&r);
        }
    }
    // Oblique tangent ray.
    let s = 1.0 / 2f64.sqrt();
    let r = tr.trace_ray([5.0 + s, 5.0 - s, 8.0], [s, s, 0.0001], 1).unwrap();
    check_ledger(&r);
}

#[test]
fn rays_through_a_contact_point() {
    // Touching spheres: contact at (5, 5, 2). Down the axis through the contact,
    // and horizontally through lateral contacts of a touching lattice.
    let bed = pair(2.0);
    let p = TraceParams { max_events: 100_000, ..unit() };
    let tr = Tracer::new(&bed, &optics(1.5, 50.0), &p).unwrap();
    for k in 0..200 {
        let r = tr.trace_ray([5.0, 5.0, 9.0], [0.0, 0.0, -1.0], k).unwrap();
        check_ledger(&r);
        // Oblique line through the contact point.
        let r = tr.trace_ray([5.0 - 3.0, 5.0, 2.0 + 4.0], [3.0, 0.0, -4.0], k).unwrap();
        check_ledger(&r);
    }
    let lattice = simple_cubic_bed(3, 3, 2, 1.0, 2.0);
    let tr = Tracer::new(&lattice, &optics(1.5, 0.5), &p).unwrap();
    for k in 0..100 {
        // Along x through the row of contacts at y = 1, z = 1: passes every contact point.
        let r = tr.trace_ray([0.0, 1.0, 1.0], [1.0, 0.0, 1e-3], k).unwrap();
        check_ledger(&r);
        let r = tr.trace_ray([2.0, 2.0, 5.0], [0.0, 0.0, -1.0], k).unwrap(); // four-sphere contact line
        check_ledger(&r);
    }
}

#[test]
fn total_internal_reflection_loops_are_capped_or_rouletted() {
    // A ray started inside a sphere, tangent to a circle of radius 0.95 (internal
    // angle asin(0.95) > critical angle asin(1/1.5)), is trapped (whispering gallery).
    let bed = pair(3.0);
    let o = [5.0, 5.0 + 0.95, 1.0];
    let d = [1.0, 0.0, 0.0];
    let trapped = TraceParams { max_events: 5000, roulette_weight_threshold: 1e-4, ..unit() };
    // κ = 0: nothing decays, only the cap stops it.
    let tr = Tracer::new(&bed, &optics(1.5, 0.0), &trapped).unwrap();
    let r = tr.trace_ray(o, d, 0).unwrap();
    check_ledger(&r);
    assert_eq!(r.outcome.capped, 1.0);
    assert_eq!(r.outcome.events, 5000);
    // κ > 0: the weight decays and roulette ends the loop; absorbed + roulette = 1.
    let tr = Tracer::new(&bed, &optics(1.5, 0.5), &trapped).unwrap();
    let r = tr.trace_ray(o, d, 0).unwrap();
    check_ledger(&r);
    assert_eq!(r.outcome.capped, 0.0);
    assert!(r.outcome.absorbed > 0.99, "{:?}", r.outcome);
    assert_eq!(r.deposits.len(), 1);
    assert_eq!(r.deposits[0].0, 10);
}

#[test]
fn kappa_zero_without_scattering_relies_on_the_cap() {
    let bed = random_sequential_addition(&RsaBedParams {
        box_x_m: 0.3e-3,
        box_y_m: 0.3e-3,
        height_m: 0.2e-3,
        radius_m: 25e-6,
        radius_spread: 0.3,
        target_solid_fraction: 0.3,
        max_attempts: 100_000,
        seed: 9,
    });
    let p = TraceParams {
        beam_radius_m: 0.1e-3,
        scan_start_m: [0.15e-3, 0.15e-3],
        scan_end_m: [0.15e-3, 0.15e-3],
        rays_per_position: 4000,
        max_events: 4,
        scattering: false,
        substrate: Substrate::Specular,
        ..TraceParams::default()
    };
    let t = trace_scan(&bed, &optics(1.5, 0.0), &p, &mut |_| {}).unwrap();
    let s = t.positions[0];
    assert!(s.capped > 0.1, "{s:?}");
    assert_eq!(s.absorbed, 0.0);
    assert!((s.reflected + s.transmitted + s.capped - 1.0).abs() < 1e-12);
    assert!(s.capped_std_err > 0.0);
}

#[test]
fn huge_absorption_coefficient() {
    let bed = simple_cubic_bed(3, 3, 2, 1.0, 2.1);
    for alpha in [1e8, 1e300, f64::MAX] {
        let tr = Tracer::new(&bed, &optics(1.5, alpha), &unit()).unwrap();
        for k in 0..100 {
            let r = tr.trace_ray([1.3, 0.9, 8.0], [0.1, 0.05, -1.0], k).unwrap();
            check_ledger(&r);
            assert_eq!(r.outcome.roulette_balance, 0.0);
        }
        let p = TraceParams { beam_radius_m: 2.0, scan_start_m: [3.1, 3.1], scan_end_m: [3.1, 3.1], rays_per_position: 3000, ..unit() };
        let t = trace_scan(&bed, &optics(1.5, alpha), &p, &mut |_| {}).unwrap();
        let s = t.positions[0];
        assert!(s.ledger_error().abs() < 1e-12);
        let depth: f64 = t.depth_profile_of(0).iter().sum();
        assert!((depth - s.absorbed).abs() < 1e-12, "depth profile {depth} vs {}", s.absorbed);
    }
}

#[test]
fn ray_starting_inside_overlapping_spheres_sees_no_inner_interface() {
    // Index-matched (n = 1): no interface at all, so the split is exact Beer–Lambert.
    // Spheres at z = 1 and z = 2.5 (overlap 0.5); their radical plane is z = 1.75.
    // Start at z = 1.6 (in both spheres, in the power cell of the lower one) going up.
    let bed = pair(1.5);
    let alpha = 0.7;
    let tr = Tracer::new(&bed, &optics(1.0, alpha), &unit()).unwrap();
    let r = tr.trace_ray([5.0, 5.0, 1.6], [0.0, 0.0, 1.0], 0).unwrap();
    check_ledger(&r);
    let a_low = 1.0 - (-alpha * 0.15f64).exp();
    let a_up = (-alpha * 0.15f64).exp() * (1.0 - (-alpha * 1.75f64).exp());
    assert_eq!(r.deposits.len(), 2);
    assert_eq!(r.deposits[0].0, 10);
    assert!((r.deposits[0].1 - a_low).abs() < 1e-14, "{:?}", r.deposits);
    assert!((r.deposits[1].1 - a_up).abs() < 1e-14, "{:?}", r.deposits);
    assert!((r.outcome.reflected - (-alpha * 1.9f64).exp()).abs() < 1e-14);

    // n = 1.5, κ = 0, rays down the axis through the union: only the two outer
    // surfaces reflect, R_total = 2R/(1 + R) with R = 0.04 (an extra interface pair
    // inside the overlap would give ≈ 0.143).
    let tr = Tracer::new(&bed, &optics(1.5, 0.0), &unit()).unwrap();
    let rays = 20_000;
    let mut refl = 0.0;
    for k in 0..rays {
        let r = tr.trace_ray([5.0, 5.0, 9.0], [0.0, 0.0, -1.0], k).unwrap();
        check_ledger(&r);
        refl += r.outcome.reflected;
    }
    let rf: f64 = 0.04;
    let want = 2.0 * rf / (1.0 + rf);
    let got = refl / rays as f64;
    let se = (want * (1.0 - want) / rays as f64).sqrt();
    assert!((got - want).abs() < 4.0 * se, "R_total {got} vs {want} ± {se}");

    // Start points in the overlap with scattering and absorption: finite, conserving.
    let sc = MediumOptics { n: 1.5, absorption_coeff_per_m: 0.2, scattering_coeff_per_m: 3.0, asymmetry_g: 0.6 };
    let tr = Tracer::new(&bed, &sc, &unit()).unwrap();
    for k in 0..300 {
        let dir = [((k * 7) % 11) as f64 - 5.0, ((k * 3) % 7) as f64 - 3.0, ((k * 5) % 9) as f64 - 4.0 + 0.5];
        let r = tr.trace_ray([5.0, 5.0, 1.75], dir, k).unwrap();
        check_ledger(&r);
    }
}

#[test]
fn beam_partly_outside_the_domain_and_empty_bed() {
    let bed = simple_cubic_bed(4, 4, 2, 1.0, 2.2);
    let p = TraceParams {
        beam_radius_m: 3.0,
        scan_start_m: [-2.0, -30.0],
        scan_end_m: [9.7, 4.0],
        scan_spacing_m: Some(5.0),
        rays_per_position: 3000,
        ..unit()
    };
    let t = trace_scan(&bed, &optics(1.5, 0.8), &p, &mut |_| {}).unwrap();
    for s in &t.positions {
        assert!(s.ledger_error().abs() < 1e-12, "{s:?}");
        assert!(s.absorbed > 0.1);
    }
    let empty = OpticalBed::union(Bed { periodic: PeriodicBox::new(1.0, 1.0), ..Default::default() });
    let t = trace_scan(&empty, &optics(1.5, 0.8), &p, &mut |_| {}).unwrap();
    for s in &t.positions {
        assert_eq!(s.transmitted, 1.0);
    }
    assert!(t.absorption_map.is_empty());
}

#[test]
fn periodic_images_wrap_sphere_across_the_boundary() {
    // A sphere centred on the x = 0 boundary is hit from both sides of the box.
    let bed = OpticalBed::union(Bed::new(vec![7], vec![Vec3::new(0.0, 2.0, 1.0)], vec![1.0], PeriodicBox::new(4.0, 4.0)).unwrap());
    let tr = Tracer::new(&bed, &optics(1.5, 1e6), &unit()).unwrap();
    for x in [0.5, 3.5, -0.5, 4.5] {
        let r = tr.trace_ray([x, 2.0, 5.0], [0.0, 0.0, -1.0], 3).unwrap();
        check_ledger(&r);
        assert!(r.outcome.absorbed > 0.0 || r.outcome.reflected > 0.0);
        assert_eq!(r.outcome.transmitted, 0.0, "x = {x}: {:?}", r.outcome);
    }
    let r = tr.trace_ray([1.5, 2.0, 5.0], [0.0, 0.0, -1.0], 3).unwrap();
    assert_eq!(r.outcome.transmitted, 1.0);
}
