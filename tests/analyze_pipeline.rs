//! The analyze stage in the real pipeline (pack → optics → absorb → heat →
//! analyze) through the `pbfsim` binary: identical bytes at 1 and 2 rayon and
//! polars threads, a `[heat]` change reruns exactly heat and analyze and the
//! run output says so, a snapshot of a small `analyze_summary`, and the
//! ParaView export of the run.

use std::path::Path;
use std::process::Output;
use support::write;

mod support;

/// The small scene with 150 particles and 20 ms of heating after the scan.
fn small_scene() -> String {
    let tail = "[heat]\nbeam_radius_um = 60.0\nlaser_power_w = 5.0\ndwell_time_s = 0.02\noutput_interval_s = 0.002\n\
                [analyze]\ntrack_half_width_um = 60.0\ntrack_bins = 10\n";
    support::SmallScene { stages: &["analyze"], material_extra: "", particle_count: 150, tail }.text()
}

fn pbfsim(args: &[&str], threads: Option<&str>) -> Output {
    support::pbfsim_threads(args, threads)
}

fn ok(out: Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn run_json(scene: &Path, store: &Path, threads: Option<&str>) -> Vec<serde_json::Value> {
    ok(pbfsim(&["run", scene.to_str().unwrap(), "--store", store.to_str().unwrap(), "--json"], threads))
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn outputs(v: &[serde_json::Value]) -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for o in v {
        for (slot, hash) in o["outputs"].as_object().unwrap() {
            out.push((o["stage"].as_str().unwrap().to_string(), slot.clone(), hash.as_str().unwrap().to_string()));
        }
    }
    out
}

#[test]
fn identical_bytes_at_one_and_two_threads_and_a_summary_snapshot() {
    let d = tempfile::tempdir().unwrap();
    let scene = write(d.path(), "small.toml", &small_scene());
    let one = run_json(&scene, &d.path().join("s1"), Some("1"));
    let two = run_json(&scene, &d.path().join("s2"), Some("2"));
    let (o1, o2) = (outputs(&one), outputs(&two));
    assert_eq!(o1, o2);
    let analyze: Vec<&str> = o1.iter().filter(|o| o.0 == "analyze").map(|o| o.1.as_str()).collect();
    assert_eq!(analyze, ["analyze_summary", "heat_affected_zone", "melt_history", "melt_pool", "track_profile"]);

    let store = d.path().join("s1");
    let summary = ok(pbfsim(&["show", "analyze_summary", "--store", store.to_str().unwrap(), "--json"], None));
    let row: serde_json::Value = serde_json::from_str(summary.trim()).unwrap();
    // The numbers a reader checks first: a ledger that closes and a bed that heated.
    assert!(row["ledger_imbalance_over_laser"].as_f64().unwrap().abs() < 1e-6, "{row}");
    assert!(row["peak_temperature_k"].as_f64().unwrap() > 443.15, "{row}");
    insta::assert_snapshot!("analyze_summary_150", serde_json::to_string_pretty(&row).unwrap());
}

#[test]
fn a_heat_parameter_reruns_only_heat_and_analyze() {
    let d = tempfile::tempdir().unwrap();
    let store = d.path().join("store");
    let scene = write(d.path(), "small.toml", &small_scene());
    let args = ["run", scene.to_str().unwrap(), "--store", store.to_str().unwrap(), "--quiet"];
    let first = ok(pbfsim(&args, None));
    assert!(first.contains("analyze: ran, first run"), "{first}");
    assert!(first.contains("more in `pbfsim show analyze_summary`"), "{first}");
    write(d.path(), "small.toml", &small_scene().replace("laser_power_w = 5.0", "laser_power_w = 4.0"));
    let second = ok(pbfsim(&args, None));
    let status: Vec<&str> = second.lines().filter(|l| l.contains(": hit,") || l.contains(": ran,")).collect();
    assert_eq!(
        status,
        [
            "pack: hit, unchanged",
            "optics: hit, unchanged",
            "absorb: hit, unchanged",
            "heat: ran, parameter heat.laser_power_w changed",
            "analyze: ran, input energy_ledger changed; input peak_temperature changed; input thermal_frames changed",
        ],
        "{second}"
    );
}

#[test]
fn paraview_export_of_a_run() {
    let d = tempfile::tempdir().unwrap();
    let store = d.path().join("store");
    let scene = write(d.path(), "small.toml", &small_scene());
    ok(pbfsim(&["run", scene.to_str().unwrap(), "--store", store.to_str().unwrap(), "--quiet"], None));
    let out = d.path().join("vtk");
    let said = ok(pbfsim(&["export", "vtk", scene.to_str().unwrap(), "--store", store.to_str().unwrap(), "--out", out.to_str().unwrap()], None));
    assert!(said.contains("particles"), "{said}");
    let pvd = std::fs::read_to_string(out.join("thermal_frames.pvd")).unwrap();
    let frames = pvd.matches("<DataSet ").count();
    // 20 ms dwell plus the 1.7 ms scan at 2 ms spacing: frames at 0, 2, ..., 20 ms and the end.
    assert!(frames >= 11, "{pvd}");
    let first = std::fs::read_to_string(out.join("thermal_frames_00000.vtp")).unwrap();
    assert!(first.contains("NumberOfPoints=\""), "{first}");
    // A name that is not a heat run is refused with a message.
    let bad = pbfsim(&["export", "vtk", "nonsense", "--store", store.to_str().unwrap(), "--out", out.to_str().unwrap()], None);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("nonsense"));
}
