//! Validation against another code: heat conduction through a frozen PA12
//! bed in pbfsim (`import` of LIGGGHTS' step-0 dump → `heat`, contact
//! conduction only, the LIGGGHTS conductance form, lens contact radius,
//! explicit at LIGGGHTS' step) and in LIGGGHTS-PUBLIC 3.8 (`fix
//! heat/gran/conduction`, `area_correction no`), on the same bed, step and
//! properties (`stages/validate/liggghts_conduction.toml`,
//! `src/analysis/liggghts.rs`).
//!
//! With `liggghts` on the PATH the stored script is rerun and its output is
//! compared both with the stored series (LIGGGHTS reproduces it) and with
//! pbfsim; without it pbfsim is compared with the stored series
//! (`data/reference/liggghts_conduction/`). The test says which path ran.
//! `PBFSIM_UPDATE_LIGGGHTS_REFERENCE=1` regenerates the stored reference
//! (needs LIGGGHTS).

use pbfsim::analysis::liggghts::{self, REFERENCE_DIR, SCRIPT_FILE, SERIES_FILE};
use pbfsim::analysis::scenes::Runner;
use pbfsim::pipeline::Store;
use std::path::{Path, PathBuf};

/// pbfsim and LIGGGHTS must agree per particle to this fraction of the
/// initial temperature span at every output time. Both step the same
/// forward-Euler update with the same conductances; what is left is
/// round-off (the two codes sum the fluxes of a particle in different
/// orders). A missing contact, a √π in the conductance or a step off by one
/// would give 1e-3 or more.
const TOLERANCE: f64 = 1e-9;

fn scene_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("stages/validate")
}

fn reference_dir() -> PathBuf {
    scene_dir().join(REFERENCE_DIR)
}

#[test]
fn heat_conduction_agrees_with_liggghts_particle_by_particle() {
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(tmp.path().join("store"));
    let exe = liggghts::executable();
    if std::env::var_os("PBFSIM_UPDATE_LIGGGHTS_REFERENCE").is_some() {
        let exe = exe.as_deref().expect("PBFSIM_UPDATE_LIGGGHTS_REFERENCE needs `liggghts` on the PATH");
        let g = liggghts::generate_reference(exe, &scene_dir(), &reference_dir(), &store).unwrap();
        eprintln!("regenerated the LIGGGHTS reference: {} particles, {} snapshots, {:?}", g.particles, g.snapshots, g.case);
    }
    let stored = liggghts::parse_series_csv(&std::fs::read_to_string(reference_dir().join(SERIES_FILE)).unwrap()).unwrap();
    assert!(stored.len() >= 5, "the stored series has {} snapshots", stored.len());

    // The stored script was written from this scene's [heat] keys: its step,
    // run length and conduction options are those of the scene.
    let script = std::fs::read_to_string(reference_dir().join(SCRIPT_FILE)).unwrap();
    let params = liggghts::scene_heat_params(&scene_dir().join(liggghts::SCENE_FILE)).unwrap();
    let dt = params.time_step_s.unwrap();
    for line in [
        format!("timestep {dt:?}"),
        format!("run {}", (params.dwell_time_s / dt).round() as u64),
        "area_correction no".to_string(),
        "fix tc all property/global thermalConductivity peratomtype 0.238".to_string(),
    ] {
        assert!(script.contains(&line), "stored script lacks `{line}`: regenerate the reference");
    }

    let reference = match &exe {
        Some(exe) => {
            let run_dir = tmp.path().join("liggghts");
            std::fs::create_dir_all(&run_dir).unwrap();
            for f in [liggghts::DATA_FILE, SCRIPT_FILE] {
                std::fs::copy(reference_dir().join(f), run_dir.join(f)).unwrap();
            }
            let fresh = liggghts::rerun(exe, &run_dir).unwrap();
            let fresh: Vec<(f64, Vec<u32>, Vec<f64>)> =
                fresh.into_iter().map(|s| (s.step as f64 * dt, s.ids, s.temperatures_k)).collect();
            let again = liggghts::compare(&fresh, &stored).unwrap();
            let worst = again.rows.iter().map(|r| r.max_over_span).fold(0.0, f64::max);
            // Bit-identical on the machine that made it (1 rank); 1e-10 leaves
            // room for another build of LIGGGHTS (FMA contraction).
            assert!(worst <= 1e-10, "LIGGGHTS rerun differs from the stored series by {worst} of the span");
            eprintln!("path: LIGGGHTS {} rerun (matches the stored series to {worst:.1e} of the span)", exe.display());
            fresh
        }
        None => {
            eprintln!("path: stored LIGGGHTS series ({}; `liggghts` is not installed)", reference_dir().join(SERIES_FILE).display());
            stored
        }
    };

    let mut runner = Runner::new(&store, &scene_dir());
    let run = runner.run(liggghts::pbfsim_scene()).unwrap();
    let frames = runner.output(&run, "heat", "thermal_frames").unwrap();
    let ours = liggghts::frames_history(&frames).unwrap();
    let c = liggghts::compare(&ours, &reference).unwrap();
    assert!(c.hot_particles > 0 && c.hot_particles < c.particles);
    assert_eq!(c.rows.len(), reference.len());
    let last = c.rows.last().unwrap();
    // The field has moved: the comparison is not of two unchanged fields.
    assert!(last.hot_mean_liggghts_k < reference[0].2.iter().copied().fold(0.0, f64::max) - 0.1 * c.span_k, "{last:?}");
    for r in &c.rows {
        eprintln!(
            "t = {:.3} s: rms {:.2e}, max {:.2e} of {} K; hot slab mean {:.6} / {:.6} K (pbfsim / LIGGGHTS)",
            r.time_s, r.rms_over_span, r.max_over_span, c.span_k, r.hot_mean_pbfsim_k, r.hot_mean_liggghts_k
        );
        assert!(r.max_over_span <= TOLERANCE, "t = {} s: max difference {} of the span > {TOLERANCE}", r.time_s, r.max_over_span);
    }
}
