//! A measurement, not the validation section: the effective conductivity of
//! a pack-built PA12 bed in N₂ from the heat kernels, steady heat flux from
//! the top surface to the fixed floor, k = q / (dT/dz) fitted in the bed
//! interior. The measured powder is 0.092–0.118 W/(m K) between 30 and 170 °C
//! (Yuan et al., Rapid Prototyping J. 19 (2013) 437); without gas conduction
//! the bed must come out far below that.

use pbfsim::pipeline::{Mode, Progress, Scene, Store, run_scene};
use pbfsim::stages::heat::{Effect, HeatConfig, HeatParams, bed_from};
use pbfsim::thermal::{Keyframe, LaserSource, PhaseState, Scheme, ThermalSystem, losses::exposed_areas_m2};

fn bed() -> (pbfsim::geometry::Bed, Option<f64>, pbfsim::pipeline::Material) {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("bed.toml");
    let mat = format!("{}/data/materials/pa12.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::write(&scene, format!("stages = [\"pack\"]\n[material]\nfile = \"{mat}\"\n[pack]\nparticle_count = 1000\nbox_x_mm = 0.4\nbox_y_mm = 0.4\n")).unwrap();
    let reg = pbfsim::stages::registry();
    let s = Scene::load(&scene, &reg).unwrap();
    let store = Store::open(dir.path().join("store"));
    let out = run_scene(&s, &store, Mode::Run, &Progress::hidden()).unwrap();
    let load = |slot: &str| pbfsim::pipeline::parquet_io::decode(store.get_object(&out[0].outputs[slot]).unwrap().into()).unwrap();
    let (b, m) = bed_from(&load("particles"), &load("domain")).unwrap();
    (b, m, pbfsim::pipeline::Material::load(std::path::Path::new(&mat)).unwrap())
}

fn conductivity(gas: bool) -> f64 {
    let (bed, modulus, material) = bed();
    let mut p = HeatParams { integrator: Scheme::BackwardEuler, time_step_s: Some(0.1), ..HeatParams::default() };
    p.effects = if gas { vec![Effect::ContactConduction, Effect::GasConduction] } else { vec![Effect::ContactConduction] };
    let cfg = HeatConfig::new(&p, &material).unwrap();
    let area = exposed_areas_m2(&bed, 2e-6);
    let box_area = bed.periodic.area_m2();
    let q = 100.0; // W/m² into the top surface
    let fractions: Vec<(u32, f64)> = area.iter().enumerate().filter(|(_, a)| **a > 0.0).map(|(i, a)| (i as u32, a / box_area)).collect();
    let t_end = 80.0;
    let src = LaserSource {
        power_w: q * box_area,
        keyframes: vec![Keyframe { time_s: 0.0, fractions: fractions.clone() }, Keyframe { time_s: t_end, fractions }],
        max_step_s: f64::INFINITY,
    };
    let sys = ThermalSystem::build(bed, cfg.material.clone(), cfg.network(modulus)).unwrap();
    let init = vec![PhaseState { temperature_k: cfg.preheat_k, melt_fraction: 0.0 }; sys.len()];
    let s = pbfsim::thermal::run(&sys, &src, &init, &cfg.run_params(t_end), &mut |_| {}).unwrap();
    let zs: Vec<f64> = sys.bed.centres_m.iter().map(|c| c.z).collect();
    let top = zs.iter().copied().fold(0.0, f64::max);
    let (lo, hi) = (0.25 * top, 0.75 * top);
    let pts: Vec<(f64, f64)> = (0..zs.len()).filter(|&i| zs[i] > lo && zs[i] < hi).map(|i| (zs[i], s.final_states[i].temperature_k)).collect();
    let n = pts.len() as f64;
    let (mz, mt) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let slope = pts.iter().map(|p| (p.0 - mz) * (p.1 - mt)).sum::<f64>() / pts.iter().map(|p| (p.0 - mz).powi(2)).sum::<f64>();
    q / slope
}

#[test]
fn pa12_bed_in_nitrogen_conducts_like_the_measured_powder() {
    let with_gas = conductivity(true);
    let without = conductivity(false);
    eprintln!("bed conductivity: with gas {with_gas:.4} W/(m K), contacts only {without:.4} W/(m K)");
    assert!((0.05..0.2).contains(&with_gas), "with gas: {with_gas}");
    assert!(without < 0.5 * with_gas, "contacts only: {without}");
}
