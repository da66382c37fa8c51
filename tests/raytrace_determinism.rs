//! The scan tally is a pure function of its inputs: bit-identical for any rayon
//! thread count, with the energy ledger closed at every position.

use pbfsim::raytrace::testbed::{random_sequential_addition, RsaBedParams};
use pbfsim::raytrace::{trace_scan, MediumOptics, OpticalBed, ScanTally, Substrate, TraceParams};

fn sintered_bed() -> OpticalBed {
    // RSA spheres, then every radius grown by 8 %: DEM-like overlaps (union bodies).
    let mut bed = random_sequential_addition(&RsaBedParams {
        box_x_m: 0.3e-3,
        box_y_m: 0.3e-3,
        height_m: 0.2e-3,
        radius_m: 27.5e-6,
        radius_spread: 0.2,
        target_solid_fraction: 0.32,
        max_attempts: 200_000,
        seed: 5,
    });
    bed.bed.radii_m.iter_mut().for_each(|r| *r *= 1.08);
    let overlaps = (0..bed.len())
        .flat_map(|i| (0..i).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            let (a, b) = (bed.bed.centres_m[i], bed.bed.centres_m[j]);
            let d2: f64 = (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum();
            d2 < (bed.bed.radii_m[i] + bed.bed.radii_m[j]).powi(2)
        })
        .count();
    assert!(overlaps > 10, "only {overlaps} overlaps");
    bed
}

fn scan(threads: usize, bed: &OpticalBed, params: &TraceParams) -> ScanTally {
    let optics = MediumOptics { n: 1.53, absorption_coeff_per_m: 2e4, scattering_coeff_per_m: 3e4, asymmetry_g: 0.7 };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| trace_scan(bed, &optics, params, &mut |_| {}).unwrap())
}

#[test]
fn bit_identical_for_one_and_two_threads_and_ledger_closes() {
    let bed = sintered_bed();
    let params = TraceParams {
        beam_radius_m: 80e-6,
        scan_start_m: [-0.05e-3, 0.1e-3],
        scan_end_m: [0.25e-3, 0.15e-3],
        scan_spacing_m: Some(0.1e-3),
        rays_per_position: 5000, // several chunks, the last one partial
        substrate: Substrate::Specular,
        substrate_reflectance: 0.7,
        roulette_weight_threshold: 0.05,
        ..Default::default()
    };
    let a = scan(1, &bed, &params);
    let b = scan(2, &bed, &params);
    let ja = serde_json::to_string(&a).unwrap();
    let jb = serde_json::to_string(&b).unwrap();
    assert!(ja == jb, "results differ between 1 and 2 threads");
    assert_eq!(a.positions.len(), 5); // ⌈0.304 mm / 0.1 mm⌉ + 1
    for s in &a.positions {
        assert!(s.ledger_error().abs() < 1e-12, "{s:?}");
        assert!(s.roulette_balance != 0.0, "roulette should be exercised: {s:?}");
        let map: f64 = a.map_of(s.position_index).iter().map(|e| e.absorbed_fraction).sum();
        assert_eq!(map, s.absorbed, "map must sum exactly to the ledger's absorbed");
        let depth: f64 = a.depth_profile_of(s.position_index).iter().sum();
        assert!((depth - s.absorbed).abs() < 1e-12);
    }
    // Sorted, sparse map.
    for w in a.absorption_map.windows(2) {
        assert!((w[0].position_index, w[0].particle_id) < (w[1].position_index, w[1].particle_id));
    }
    assert!(a.absorption_map.iter().all(|e| e.absorbed_fraction > 0.0));
    // A different seed gives different numbers (the seed is really used).
    let c = scan(2, &bed, &TraceParams { seed: 2, ..params });
    assert_ne!(serde_json::to_string(&c).unwrap(), ja);
}
