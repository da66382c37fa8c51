//! Helpers shared by the integration tests: the `pbfsim` binary, the small
//! scene, JSON outcomes and `pbfsim verify`.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const BIN: &str = env!("CARGO_BIN_EXE_pbfsim");

pub fn material() -> String {
    format!("{}/data/materials/pa12.toml", env!("CARGO_MANIFEST_DIR"))
}

/// The stages a scene can name to run everything after the bed: every stage
/// of the registry except `import` (an alternative producer of the bed), in
/// graph order. A stage added to the registry joins the harnesses by itself.
pub fn pipeline_stages() -> Vec<&'static str> {
    pbfsim::stages::registry().iter().map(|s| s.name()).filter(|n| *n != "import").collect()
}

/// The small scene the pipeline tests share, piece by piece: a bed of
/// `particle_count` particles in a 0.3 mm square box and a 100 µm absorb scan
/// with few rays (about a second of work for 200 particles).
pub struct SmallScene<'a> {
    /// The stages the scene names.
    pub stages: &'a [&'a str],
    /// Lines added to `[material]` after its `file`.
    pub material_extra: &'a str,
    pub particle_count: usize,
    /// Sections after `[pack]` and `[absorb]` (`[heat]`, `[analyze]`, ...).
    pub tail: &'a str,
}

impl SmallScene<'_> {
    pub fn text(&self) -> String {
        let names: Vec<String> = self.stages.iter().map(|t| format!("\"{t}\"")).collect();
        format!(
            r#"stages = [{}]
[material]
file = "{}"
{}
[pack]
particle_count = {}
box_x_mm = 0.3
box_y_mm = 0.3
[absorb]
beam_radius_um = 60.0
scan_start_mm = [0.1, 0.15]
scan_end_mm = [0.2, 0.15]
rays_per_position = 2000
{}
"#,
            names.join(", "),
            material(),
            self.material_extra,
            self.particle_count,
            self.tail
        )
    }
}

/// The 200-particle small scene naming `targets`, nothing after `[absorb]`.
pub fn small_scene(targets: &[&str]) -> String {
    SmallScene { stages: targets, material_extra: "", particle_count: 200, tail: "" }.text()
}

/// Explicit integration at safety 0.5 from the preheat reference (443.15 K)
/// to `end_time_s`, frames every `output_interval_s`: the library-level heat
/// tests' run.
pub fn explicit_run(end_time_s: f64, output_interval_s: f64) -> pbfsim::thermal::RunParams {
    pbfsim::thermal::RunParams {
        scheme: pbfsim::thermal::Scheme::Explicit,
        end_time_s,
        output_interval_s,
        safety: 0.5,
        implicit_step_factor: 1.0,
        time_step_s: None,
        reference_temperature_k: 443.15,
        max_steps: 10_000_000,
    }
}

/// The heat stage's default `effects`, as a scene spells them (to append one).
pub const DEFAULT_HEAT_EFFECTS: &str = r#""contact_conduction", "gas_conduction", "radiation_loss", "convection_loss", "phase_change""#;

/// The `[heat]` section of the heat tests: the absorb beam, a 50 ms dwell,
/// frames every 10 ms, then `extra` keys.
pub fn short_heat(extra: &str) -> String {
    format!("[heat]\nbeam_radius_um = 60.0\ndwell_time_s = 0.05\noutput_interval_s = 0.01\n{extra}\n")
}

/// `pbfsim ARGS` with rayon and polars held to `threads` (their default when `None`).
pub fn pbfsim_threads(args: &[&str], threads: Option<&str>) -> Output {
    let mut c = Command::new(BIN);
    c.args(args);
    if let Some(t) = threads {
        c.env("RAYON_NUM_THREADS", t).env("POLARS_MAX_THREADS", t);
    }
    c.output().unwrap()
}

/// Runs the scene with `--json` at `threads`; panics with stderr on failure.
pub fn run_threads(scene: &Path, store: &Path, threads: Option<&str>) -> Vec<serde_json::Value> {
    let out = pbfsim_threads(&["run", scene.to_str().unwrap(), "--store", store.to_str().unwrap(), "--json"], threads);
    assert!(out.status.success(), "run failed: {}", String::from_utf8_lossy(&out.stderr));
    parse_outcomes(&out)
}

pub fn pbfsim(args: &[&str]) -> Output {
    Command::new(BIN).args(args).env("RAYON_NUM_THREADS", "1").output().unwrap()
}

pub fn run_args<'a>(scene: &'a Path, store: &'a Path) -> Vec<&'a str> {
    vec!["run", scene.to_str().unwrap(), "--store", store.to_str().unwrap(), "--json", "--quiet"]
}

/// Parses `pbfsim run --json` lines.
pub fn parse_outcomes(out: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// Runs the scene to completion; panics with stderr on failure.
pub fn run(scene: &Path, store: &Path) -> Vec<serde_json::Value> {
    let out = pbfsim(&run_args(scene, store));
    assert!(out.status.success(), "run failed: {}", String::from_utf8_lossy(&out.stderr));
    parse_outcomes(&out)
}

/// The rows of an artifact (`pbfsim show HASH --json`), one JSON object each.
pub fn show_rows(store: &Path, hash: &str) -> Vec<serde_json::Value> {
    let out = pbfsim_threads(&["show", hash, "--json", "--store", store.to_str().unwrap()], None);
    assert!(out.status.success(), "show failed: {}", String::from_utf8_lossy(&out.stderr));
    parse_outcomes(&out)
}

/// stage → (slot → hash).
pub fn outputs(v: &[serde_json::Value]) -> BTreeMap<String, BTreeMap<String, String>> {
    v.iter()
        .map(|o| {
            let slots = o["outputs"].as_object().unwrap().iter().map(|(s, h)| (s.clone(), h.as_str().unwrap().to_string())).collect();
            (o["stage"].as_str().unwrap().to_string(), slots)
        })
        .collect()
}

/// stage → status ("ran", "hit").
pub fn statuses(v: &[serde_json::Value]) -> BTreeMap<String, String> {
    v.iter().map(|o| (o["stage"].as_str().unwrap().to_string(), o["status"].as_str().unwrap().to_string())).collect()
}

/// `pbfsim verify --json`: (exit success, finding kinds that are errors).
pub fn verify(store: &Path, repair: bool) -> (bool, Vec<String>) {
    let mut args = vec!["verify", "--store", store.to_str().unwrap(), "--json"];
    if repair {
        args.push("--repair");
    }
    let out = pbfsim(&args);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("verify printed no report ({e}): {}", String::from_utf8_lossy(&out.stderr)));
    let kinds = report["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["kind"].as_str().unwrap().to_string())
        .filter(|k| k != "orphan" && k != "in_flight")
        .collect();
    (out.status.success(), kinds)
}

/// Copies a directory tree.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
