//! The initial temperature of `heat`: `preheat` (default) ignores a
//! temperature column of the bed and gives the same bytes and cache key as a
//! bed without one; `bed` starts each particle from `particles.temperature_k`
//! (written by `import` from a CSV `temperature_k`/`temperature_c` column);
//! bad input is refused naming the key, the particle, the value and the range.

use pbfsim::pipeline::{Mode, Progress, Scene, Store, run_scene};
use std::path::Path;

/// A 30-particle CSV bed (a loose grid, some contacts), optionally with a
/// temperature column: 443.15 K plus a ramp in the particle index.
fn bed_csv(with_temperature: Option<f64>) -> String {
    let mut s = String::from(if with_temperature.is_some() { "particle_id,x_um,y_um,z_um,radius_um,temperature_k\n" } else { "particle_id,x_um,y_um,z_um,radius_um\n" });
    for k in 0..30u32 {
        let (i, j, l) = (k % 5, (k / 5) % 3, k / 15);
        let line = format!("{k},{},{},{},20.5", 20.0 + 40.0 * i as f64, 20.0 + 40.0 * j as f64, 20.0 + 40.0 * l as f64);
        match with_temperature {
            Some(top) => s.push_str(&format!("{line},{}\n", 443.15 + (top - 443.15) * k as f64 / 29.0)),
            None => s.push_str(&format!("{line}\n")),
        }
    }
    s
}

fn scene(dir: &Path, name: &str, csv: &str, heat_extra: &str) -> std::path::PathBuf {
    std::fs::write(dir.join(format!("{name}.csv")), csv).unwrap();
    let text = format!(
        "stages = [\"import\", \"heat\"]\n[material]\nfile = \"{}/data/materials/pa12.toml\"\n\
         [import]\nfile = \"{name}.csv\"\nbox_x_um = 200.0\nbox_y_um = 120.0\n\
         [absorb]\nbeam_radius_um = 60.0\nscan_start_um = [80.0, 60.0]\nscan_end_um = [110.0, 60.0]\nrays_per_position = 200\n\
         [heat]\nbeam_radius_um = 60.0\nlaser_power_w = 1.0\neffects = [\"contact_conduction\", \"phase_change\"]\nbottom = \"adiabatic\"\n\
         dwell_time_s = 0.002\noutput_interval_s = 0.001\n{heat_extra}",
        env!("CARGO_MANIFEST_DIR")
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// (heat cache key, thermal_frames hash) of a scene, or its error text.
fn run(path: &Path, store: &Store) -> Result<(String, String), String> {
    let registry = pbfsim::stages::registry();
    let scene = Scene::load(path, &registry).map_err(|e| e.to_string())?;
    let outcomes = run_scene(&scene, store, Mode::Run, &Progress::hidden()).map_err(|e| e.to_string())?;
    let heat = outcomes.iter().find(|o| o.stage == "heat").unwrap();
    Ok((heat.key.clone(), heat.outputs["thermal_frames"].clone()))
}

#[test]
fn preheat_default_ignores_the_column_and_bed_starts_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path().join("store"));
    let plain = run(&scene(dir.path(), "plain", &bed_csv(None), ""), &store).unwrap();
    let with_col = run(&scene(dir.path(), "with_col", &bed_csv(Some(448.15)), ""), &store).unwrap();
    let explicit = run(&scene(dir.path(), "explicit", &bed_csv(Some(448.15)), "initial_temperature = \"preheat\"\n"), &store).unwrap();
    // Default: a temperature column changes nothing downstream (the imported
    // `particles` differ, so the heat key differs, but its output bytes do not).
    assert_eq!(plain.1, with_col.1, "preheat must ignore particles.temperature_k");
    // The default value is not in the key: naming it reruns nothing.
    assert_eq!(with_col.0, explicit.0);

    let bed = run(&scene(dir.path(), "bed", &bed_csv(Some(448.15)), "initial_temperature = \"bed\"\n"), &store).unwrap();
    assert_ne!(bed.0, with_col.0, "`bed` enters the key");
    assert_ne!(bed.1, with_col.1);
    // Frame 0 of `bed` is the column.
    let frames = pbfsim::pipeline::parquet_io::decode(store.get_object(&bed.1).unwrap().into()).unwrap();
    let fi = pbfsim::pipeline::table::u32s(&frames, "thermal_frames", "frame_index").unwrap();
    let id = pbfsim::pipeline::table::u32s(&frames, "thermal_frames", "particle_id").unwrap();
    let t = pbfsim::pipeline::table::f64s(&frames, "thermal_frames", "temperature_k").unwrap();
    let mut seen = 0;
    for r in (0..fi.len()).filter(|&r| fi[r] == 0) {
        let want = 443.15 + 5.0 * id[r] as f64 / 29.0;
        assert!((t[r] - want).abs() < 1e-9, "particle {}: {} K, column {want} K", id[r], t[r]);
        seen += 1;
    }
    assert_eq!(seen, 30);
}

#[test]
fn bad_initial_temperatures_are_refused_naming_key_particle_value_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path().join("store"));
    // `bed` without a column.
    let e = run(&scene(dir.path(), "nocol", &bed_csv(None), "initial_temperature = \"bed\"\n"), &store).unwrap_err();
    assert!(e.contains("initial_temperature") && e.contains("temperature_k"), "{e}");
    // A particle at or above the melting onset with phase change on (ramp to 500 K).
    let e = run(&scene(dir.path(), "hot", &bed_csv(Some(500.0)), "initial_temperature = \"bed\"\n"), &store).unwrap_err();
    assert!(e.contains("particle") && e.contains("below the melting onset") && e.contains("K"), "{e}");
    // A value that is not one of the two.
    let e = run(&scene(dir.path(), "typo", &bed_csv(Some(448.15)), "initial_temperature = \"beds\"\n"), &store).unwrap_err();
    assert!(e.contains("initial_temperature") && e.contains("preheat") && e.contains("bed"), "{e}");
    // A non-positive temperature in the file: import refuses it, naming file, line, column and range.
    let csv = bed_csv(Some(448.15)).replacen("\n3,", "\n3,", 1).replace(",443.15\n", ",-1\n");
    let e = run(&scene(dir.path(), "neg", &csv, "initial_temperature = \"bed\"\n"), &store).unwrap_err();
    assert!(e.contains("neg.csv") && e.contains("line 2") && e.contains("temperature_k") && e.contains("(0, inf) K"), "{e}");
}
