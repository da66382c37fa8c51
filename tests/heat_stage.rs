//! The heat stage in the pipeline (pack → optics → absorb → heat) through the
//! `pbfsim` binary: energy ledger, determinism across thread counts, cache
//! behaviour (a `[heat]` change reruns only heat; a switched-off effect's
//! parameters do not key), bad input, and a snapshot of the pair look-up.

mod support;

use std::path::Path;
use support::{material, write, SmallScene};

/// The 200-particle small scene with the short `[heat]`; `heat` adds keys.
fn scene(heat: &str, material_extra: &str) -> String {
    SmallScene { stages: &["heat"], material_extra, particle_count: 200, tail: &support::short_heat(heat) }.text()
}

fn pbfsim(args: &[&str], threads: Option<&str>) -> std::process::Output {
    support::pbfsim_threads(args, threads)
}

fn run(scene: &Path, store: &Path, threads: Option<&str>) -> Vec<serde_json::Value> {
    support::run_threads(scene, store, threads)
}

fn status_of(v: &[serde_json::Value], stage: &str) -> String {
    v.iter().find(|o| o["stage"] == stage).map(|o| o["status"].as_str().unwrap().to_string()).unwrap_or_default()
}

fn heat_outputs(v: &[serde_json::Value]) -> serde_json::Value {
    v.iter().find(|o| o["stage"] == "heat").unwrap()["outputs"].clone()
}

fn rows(store: &Path, hash: &str) -> Vec<serde_json::Value> {
    support::show_rows(store, hash)
}

#[test]
fn ledger_closes_threads_agree_and_only_heat_reruns() {
    let dir = tempfile::tempdir().unwrap();
    let s = write(dir.path(), "heat.toml", &scene("", ""));
    let (st1, st2) = (dir.path().join("s1"), dir.path().join("s2"));
    let a = run(&s, &st1, Some("1"));
    let b = run(&s, &st2, Some("2"));
    assert_eq!(heat_outputs(&a), heat_outputs(&b), "heat outputs differ between 1 and 2 threads");
    let outs = heat_outputs(&a);
    let ledger = rows(&st1, outs["energy_ledger"].as_str().unwrap());
    let last = ledger.last().unwrap();
    let laser = last["laser_input_j"].as_f64().unwrap();
    assert!(laser > 0.0);
    for r in &ledger {
        let imb = r["imbalance_j"].as_f64().unwrap();
        assert!(imb.abs() <= 1e-9 * laser, "imbalance {imb} J of {laser} J at t = {}", r["time_s"]);
    }
    // 0.1 mm at 1 m/s plus 0.05 s of dwell: frames at 0, 0.01, ..., 0.05, and the end.
    assert!(ledger.len() >= 6, "{}", ledger.len());
    let peaks = rows(&st1, outs["peak_temperature"].as_str().unwrap());
    assert_eq!(peaks.len(), 200);
    assert!(peaks.iter().all(|p| p["t_max_k"].as_f64().unwrap() >= 443.15 - 1e-9));

    // A [heat] change reruns heat only.
    let s2 = write(dir.path(), "heat.toml", &scene("laser_power_w = 6.0", ""));
    let c = run(&s2, &st1, None);
    for stage in ["pack", "optics", "absorb"] {
        assert_eq!(status_of(&c, stage), "hit", "{stage}");
    }
    assert_eq!(status_of(&c, "heat"), "ran");

    // With radiation off, the emissivity does not key: changing it is a hit.
    let off = "effects = [\"contact_conduction\", \"gas_conduction\", \"convection_loss\", \"phase_change\"]";
    let s3 = write(dir.path(), "heat.toml", &scene(off, ""));
    assert_eq!(status_of(&run(&s3, &st1, None), "heat"), "ran");
    let s4 = write(dir.path(), "heat.toml", &scene(off, "emissivity = 0.5"));
    assert_eq!(status_of(&run(&s4, &st1, None), "heat"), "hit");
    // Zero dwell: the run ends when the beam leaves.
    let s5 = write(dir.path(), "heat.toml", &scene("dwell_time_s = 0.0", "").replace("dwell_time_s = 0.05\n", ""));
    let z = run(&s5, &st1, None);
    let zl = rows(&st1, heat_outputs(&z)["energy_ledger"].as_str().unwrap());
    let end = zl.last().unwrap();
    assert!((end["time_s"].as_f64().unwrap() - 1e-4).abs() < 1e-12, "{end}");
    assert!(end["imbalance_j"].as_f64().unwrap().abs() <= 1e-9 * end["laser_input_j"].as_f64().unwrap());
}

fn refused(heat: &str, material_extra: &str, want: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let s = write(dir.path(), "bad.toml", &scene(heat, material_extra).replace("dwell_time_s = 0.05\n", if heat.contains("dwell") { "" } else { "dwell_time_s = 0.05\n" }));
    let out = pbfsim(&["run", s.to_str().unwrap(), "--store", dir.path().join("st").to_str().unwrap()], None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for w in want {
        assert!(err.contains(w), "`{w}` missing from: {err}");
    }
    assert!(!dir.path().join("st").join("objects").exists() || std::fs::read_dir(dir.path().join("st").join("objects")).unwrap().count() == 0, "no artifact");
}

#[test]
fn bad_input_is_refused_before_anything_runs() {
    refused("laser_power_w = -1.0", "", &["bad.toml", "laser_power_w", "-1", ">= 0"]);
    refused("scan_speed_m_per_s = -2.0", "", &["scan_speed_m_per_s", "> 0"]);
    refused("dwell_time_s = nan", "", &["dwell_time_s", "NaN"]);
    refused("preheat_c = 180.0", "", &["preheat_c", "453.15", "melting onset"]);
    refused("", "crystallisation_onset_c = 190.0", &["crystallisation", "melt"]);
}

#[test]
fn a_specific_heat_table_that_does_not_increase_in_t_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(material()).unwrap().replace(
        "[property.thermal_specific_heat_j_per_kg_k]\nvalue = 1185.0",
        "[property.thermal_specific_heat_j_per_kg_k]\ntemperature_c = [25.0, 150.0, 100.0]\nvalue = [1185.0, 1900.0, 2000.0]",
    );
    assert!(text.contains("[25.0, 150.0, 100.0]"));
    let m = write(dir.path(), "mat.toml", &text);
    let s = write(dir.path(), "bad.toml", &scene("", "").replace(&material(), m.to_str().unwrap()));
    let out = pbfsim(&["run", s.to_str().unwrap(), "--store", dir.path().join("st").to_str().unwrap()], None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for w in ["mat.toml", "property.thermal_specific_heat_j_per_kg_k.temperature_c", "strictly increasing", "373.15"] {
        assert!(err.contains(w), "`{w}` missing from: {err}");
    }
}

#[test]
fn a_scan_too_coarse_for_the_beam_is_refused_with_the_spacing_that_would_do() {
    let dir = tempfile::tempdir().unwrap();
    let s = write(dir.path(), "coarse.toml", &scene("", "").replace("rays_per_position = 2000", "rays_per_position = 200\nscan_spacing_um = 50.0"));
    let out = pbfsim(&["run", s.to_str().unwrap(), "--store", dir.path().join("st").to_str().unwrap()], None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("scan_spacing_um <= 30.000"), "{err}");
}

#[test]
fn pair_lookup_snapshot() {
    let out = pbfsim(
        &["heat", "pair", "--radius-um", "25", "--radius2-um", "30", "--contact-radius-um", "2", "--t1-k", "480", "--t2-k", "443.15", "--t-end-s", "0.4", "--dt-out-s", "0.1", "--integrator", "implicit", "--time-step-s", "0.001", "--material", &material()],
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text: String = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            format!("{:.6} {:.9} {:.9}\n", v["time_s"].as_f64().unwrap(), v["t1_k"].as_f64().unwrap(), v["t2_k"].as_f64().unwrap())
        })
        .collect();
    insta::assert_snapshot!("heat_pair_implicit", text);
}
