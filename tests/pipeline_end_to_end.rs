//! The real pipeline (pack → optics → absorb) through the `pbfsim` binary:
//! determinism across thread counts, cache behaviour, snapshots of small
//! artifacts, and bad input.

use std::path::{Path, PathBuf};
use std::process::Output;

mod support;

use support::material;

/// The 200-particle small scene, stopping at absorb: about a second of work.
fn small_scene() -> String {
    support::small_scene(&["absorb"])
}

struct Dir {
    dir: tempfile::TempDir,
}

impl Dir {
    fn new() -> Self {
        Self { dir: tempfile::tempdir().unwrap() }
    }
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    fn store(&self) -> PathBuf {
        self.path("store")
    }
}

fn pbfsim(args: &[&str], threads: Option<&str>) -> Output {
    support::pbfsim_threads(args, threads)
}

fn run(scene: &Path, store: &Path, threads: Option<&str>) -> Vec<serde_json::Value> {
    support::run_threads(scene, store, threads)
}

fn statuses(v: &[serde_json::Value]) -> Vec<String> {
    v.iter().map(|o| format!("{}: {}, {}", o["stage"].as_str().unwrap(), o["status"].as_str().unwrap(), o["reason"].as_str().unwrap())).collect()
}

fn outputs(v: &[serde_json::Value]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for o in v {
        for (slot, hash) in o["outputs"].as_object().unwrap() {
            out.push((slot.clone(), hash.as_str().unwrap().to_string()));
        }
    }
    out
}

#[test]
fn artifacts_are_identical_at_one_and_two_threads_and_across_runs() {
    let d = Dir::new();
    let scene = d.write("small.toml", &small_scene());
    let one = run(&scene, &d.path("s1"), Some("1"));
    let two = run(&scene, &d.path("s2"), Some("2"));
    let again = run(&scene, &d.path("s3"), Some("2"));
    assert_eq!(outputs(&one), outputs(&two));
    assert_eq!(outputs(&two), outputs(&again));
    assert_eq!(outputs(&one).len(), 10, "{:?}", outputs(&one));
    // A different seed gives a different bed.
    let other = d.write("other.toml", &small_scene().replace("particle_count = 200", "particle_count = 200\nseed = 7"));
    let o = run(&other, &d.path("s4"), Some("2"));
    let particles = |v: &[serde_json::Value]| outputs(v).into_iter().find(|(s, _)| s == "particles").unwrap();
    assert_ne!(particles(&o), particles(&one));
}

#[test]
fn cache_hits_reasons_and_corruption() {
    let d = Dir::new();
    let scene = d.write("small.toml", &small_scene());
    let first = run(&scene, &d.store(), None);
    assert_eq!(statuses(&first), ["pack: ran, first run", "optics: ran, first run", "absorb: ran, first run"]);
    // Unchanged: nothing executes.
    assert_eq!(statuses(&run(&scene, &d.store(), None)), ["pack: hit, unchanged", "optics: hit, unchanged", "absorb: hit, unchanged"]);
    // Whitespace, comments, key order and units change nothing.
    let reformatted = small_scene()
        .replace("box_x_mm = 0.3\n", "# a comment\nbox_x_um   =   300.0   # same length\n")
        .replace("[absorb]\n", "\n\n[absorb]\n");
    d.write("small.toml", &reformatted);
    assert_eq!(statuses(&run(&scene, &d.store(), None)), ["pack: hit, unchanged", "optics: hit, unchanged", "absorb: hit, unchanged"]);
    // A pack parameter reruns pack and what depends on its bytes.
    d.write("small.toml", &small_scene().replace("particle_count = 200", "particle_count = 200\nseed = 3"));
    let changed = run(&scene, &d.store(), None);
    assert_eq!(statuses(&changed)[0], "pack: ran, parameter pack.params.seed changed");
    assert_eq!(statuses(&changed)[2], "absorb: ran, input particles changed");
    // An absorb parameter reruns absorb only.
    d.write("small.toml", &small_scene().replace("rays_per_position = 2000", "rays_per_position = 3000"));
    let only_absorb = run(&scene, &d.store(), None);
    assert_eq!(
        statuses(&only_absorb),
        [
            "pack: hit, cached by an earlier run",
            "optics: hit, cached by an earlier run",
            // Against the scene's previous absorb run, which had the seed-3 bed.
            "absorb: ran, parameter absorb.rays_per_position changed; input particles changed"
        ]
    );
    // Spelling out the default spacing (w/4 = 15 µm) or an azimuth at normal
    // incidence changes no beam position, hence no key.
    d.write(
        "small.toml",
        &small_scene()
            .replace("rays_per_position = 2000", "rays_per_position = 3000\nscan_spacing_um = 15.0\nincidence_azimuth_deg = 30.0"),
    );
    assert_eq!(statuses(&run(&scene, &d.store(), None))[2], "absorb: hit, unchanged");
    d.write("small.toml", &small_scene().replace("rays_per_position = 2000", "rays_per_position = 3000"));
    // Corrupt the particles artifact: detected, rebuilt to the same bytes.
    let particles = outputs(&only_absorb).into_iter().find(|(s, _)| s == "particles").unwrap().1;
    let path = d.store().join("objects").join(format!("{particles}.parquet"));
    let mut bytes = std::fs::read(&path).unwrap();
    let k = bytes.len() / 3;
    bytes[k] ^= 0x55;
    std::fs::write(&path, bytes).unwrap();
    let repaired = run(&scene, &d.store(), None);
    assert_eq!(statuses(&repaired)[0], "pack: ran, artifact particles corrupt (hash mismatch)");
    assert_eq!(statuses(&repaired)[1], "optics: hit, unchanged");
    assert_eq!(outputs(&repaired), outputs(&only_absorb));
}

#[test]
fn switched_off_effect_parameters_do_not_enter_the_key() {
    let d = Dir::new();
    let base = small_scene().replace("particle_count = 200", "particle_count = 200\ncohesion = false");
    let scene = d.write("s.toml", &base);
    run(&scene, &d.store(), None);
    // The cohesion constant of the material no longer matters.
    let with_override = base.replace("[material]\n", "[material]\ncohesion_energy_density_j_per_m3 = 12345.0\n");
    d.write("s.toml", &with_override);
    assert_eq!(statuses(&run(&scene, &d.store(), None))[0], "pack: hit, unchanged");
    // Turned on, it does.
    d.write("s.toml", &with_override.replace("cohesion = false", "cohesion = true"));
    let on = run(&scene, &d.store(), None);
    assert!(statuses(&on)[0].starts_with("pack: ran, parameters "), "{:?}", statuses(&on));
}

#[test]
fn status_says_what_would_rerun() {
    let d = Dir::new();
    let scene = d.write("small.toml", &small_scene());
    let s = d.store();
    let out = pbfsim(&["status", scene.to_str().unwrap(), "--store", s.to_str().unwrap()], None);
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text, "pack: stale, first run\noptics: stale, an upstream stage would rerun first\nabsorb: stale, an upstream stage would rerun first\n");
    assert!(!s.exists());
    run(&scene, &s, None);
    let out = pbfsim(&["status", scene.to_str().unwrap(), "--store", s.to_str().unwrap()], None);
    assert_eq!(String::from_utf8(out.stdout).unwrap(), "pack: fresh, unchanged\noptics: fresh, unchanged\nabsorb: fresh, unchanged\n");
}

fn show_json(store: &Path, what: &str) -> Vec<serde_json::Value> {
    let out = pbfsim(&["show", what, "--store", store.to_str().unwrap(), "--json"], None);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn snapshots_of_small_artifacts() {
    let d = Dir::new();
    let scene = d.write("small.toml", &small_scene());
    run(&scene, &d.store(), None);
    insta::assert_snapshot!("packing_summary_200", pretty(&show_json(&d.store(), "packing_summary")));
    insta::assert_snapshot!("optics_bulk", pretty(&show_json(&d.store(), "optics_bulk")));
    insta::assert_snapshot!("particle_optics_200", pretty(&show_json(&d.store(), "particle_optics")));
    insta::assert_snapshot!("absorb_summary_200", pretty(&show_json(&d.store(), "absorb_summary")));
    let map = show_json(&d.store(), "absorption_map");
    // Pin the map: its size, its total per position, and its first rows.
    let total: f64 = map.iter().filter(|r| r["position_index"] == 0).map(|r| r["absorbed_fraction"].as_f64().unwrap()).sum();
    insta::assert_snapshot!("absorption_map_200_head", pretty(&(map.len(), total, &map[..8.min(map.len())])));
}

fn pretty<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap()
}

fn bad(scene_text: &str) -> (i32, String, bool) {
    let d = Dir::new();
    let scene = d.write("bad.toml", scene_text);
    let s = d.store();
    let out = pbfsim(&["run", scene.to_str().unwrap(), "--store", s.to_str().unwrap()], None);
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stderr).unwrap(), s.exists())
}

// The scene bad-input catalogue lives in tests/bad_input.rs.

#[test]
fn imported_beds_replace_pack() {
    let d = Dir::new();
    // A simple cubic 4 × 4 × 2 lattice of touching 25 µm spheres.
    let mut csv = String::from("# test bed\nparticle_id,x_um,y_um,z_um,radius_um\n");
    let mut id = 0;
    for k in 0..2 {
        for j in 0..4 {
            for i in 0..4 {
                csv.push_str(&format!("{id},{},{},{},25\n", 25 + 50 * i, 25 + 50 * j, 25 + 50 * k));
                id += 1;
            }
        }
    }
    d.write("bed.csv", &csv);
    let scene = format!(
        "stages = [\"import\", \"absorb\"]\n[material]\nfile = \"{}\"\n[import]\nfile = \"bed.csv\"\nbox_x_um = 200.0\nbox_y_um = 200.0\n[absorb]\nbeam_radius_um = 40.0\nscan_start_um = [100.0, 100.0]\nscan_end_um = [100.0, 100.0]\nrays_per_position = 2000\n",
        material()
    );
    let s = d.write("imp.toml", &scene);
    let first = run(&s, &d.store(), None);
    assert_eq!(statuses(&first), ["import: ran, first run", "optics: ran, first run", "absorb: ran, first run"]);
    let parts = show_json(&d.store(), "particles");
    assert_eq!(parts.len(), 32);
    assert_eq!(parts[5]["x_m"].as_f64().unwrap(), 75e-6);
    // No `contact_youngs_modulus_pa`: the overlaps are taken as real.
    let pa12 = pbfsim::pipeline::Material::load(std::path::Path::new(&material())).unwrap();
    assert_eq!(show_json(&d.store(), "domain")[0]["contact_youngs_modulus_pa"].as_f64(), pa12.get("youngs_modulus_pa"));
    // Moving the file (same bytes) changes no key; editing it reruns the chain.
    std::fs::create_dir(d.path("sub")).unwrap();
    std::fs::write(d.path("sub/moved.csv"), &csv).unwrap();
    d.write("imp.toml", &scene.replace("file = \"bed.csv\"", "file = \"sub/moved.csv\""));
    assert_eq!(statuses(&run(&s, &d.store(), None))[0], "import: hit, unchanged");
    std::fs::write(d.path("sub/moved.csv"), csv.replace("0,25,25,25,25", "0,25,25,25,24")).unwrap();
    let edited = run(&s, &d.store(), None);
    assert_eq!(statuses(&edited)[0], "import: ran, parameter import.content_blake3 changed");
    assert_eq!(statuses(&edited)[2], "absorb: ran, input particles changed");
    // Naming both producers of `particles` is refused.
    let both = d.write("both.toml", &scene.replace("[\"import\", \"absorb\"]", "[\"pack\", \"import\", \"absorb\"]"));
    let out = pbfsim(&["run", both.to_str().unwrap(), "--store", d.store().to_str().unwrap()], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("both produce `particles`"));
}

#[test]
fn liggghts_dumps_are_imported_with_their_box() {
    let d = Dir::new();
    d.write(
        "dump.liggghts",
        "ITEM: TIMESTEP\n250000\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp fm\n0 0.0005\n0 0.0005\n-0.0001 0.001\n\
         ITEM: ATOMS id type x y z vx vy vz radius\n3 1 0.0001 0.0001 -0.00007 0 0 0 0.00003\n1 1 0.00016 0.0001 -0.00007 0 0 0 0.00003\n2 1 0.00049 0.0004 -0.00007 0 0 0 0.000025\n",
    );
    let out = pbfsim(
        &["import", d.path("dump.liggghts").to_str().unwrap(), "--format", "liggghts_dump", "--contact-youngs-modulus-gpa", "0.002", "--store", d.store().to_str().unwrap()],
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let parts = show_json(&d.store(), "particles");
    assert_eq!(parts.iter().map(|p| p["particle_id"].as_u64().unwrap()).collect::<Vec<_>>(), [1, 2, 3]);
    // The floor is the dump's lower z bound.
    assert!((parts[0]["z_m"].as_f64().unwrap() - 3e-5).abs() < 1e-18);
    let dom = show_json(&d.store(), "domain");
    assert_eq!(dom[0]["box_x_m"].as_f64().unwrap(), 0.0005);
    assert_eq!(dom[0]["contact_youngs_modulus_pa"].as_f64().unwrap(), 2e6);
}

#[test]
fn optics_cli_matches_published_cases_and_bad_optics_input_is_refused() {
    // Bohren & Huffman (1983) Appendix A: m = 1.55, a = 0.525 µm, λ = 0.6328 µm:
    // Q_sca = Q_ext = 3.10543.
    let x = format!("{}", 2.0 * std::f64::consts::PI * 0.525 / 0.6328);
    let out = pbfsim(&["optics", "mie", "--n", "1.55", "--k", "0", "--x", &x], None);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["q_ext"].as_f64().unwrap() - 3.10543).abs() < 5e-6, "{v}");
    assert_eq!(v["q_abs"].as_f64().unwrap(), 0.0);
    // Normal incidence on n = 1.5: R = 0.04 both ways.
    let out = pbfsim(&["optics", "fresnel", "--n", "1.5", "--angle-deg", "0"], None);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["r_in"].as_f64().unwrap() - 0.04).abs() < 1e-15 && (v["r_out"].as_f64().unwrap() - 0.04).abs() < 1e-15);
    let out = pbfsim(&["optics", "mie", "--n", "1.5", "--k=-0.1", "--x", "3"], None);
    assert_eq!(out.status.code(), Some(2));

    let optics = |section: &str, mat: &str| {
        format!("stages = [\"optics\"]\n[material]\nfile = \"{}\"\n{mat}\n[optics]\n{section}\n", material())
    };
    for (text, needles) in [
        (optics("wavelength_um = -10.6", ""), vec!["optics.wavelength_um", "-10.6"]),
        (optics("wavelength_um = 0.0", ""), vec!["optics.wavelength_um"]),
        (optics("", "refractive_index_n = -1.5"), vec!["material.refractive_index_n", "-1.5"]),
        (optics("", "absorption_coeff_per_m = -5.0"), vec!["absorption"]),
        (
            optics("[optics.scattering.scatterers]\nradius_um = 0.2\nrelative_index = 1.4\nvolume_fraction = 0.9", ""),
            vec!["volume_fraction", "0.9", "[0, 0.74]"],
        ),
        (optics("wavelength_m = inf", ""), vec!["optics.wavelength_m", "finite"]),
        (optics("wavelength_um = 1.064", ""), vec!["optics.wavelength_um", "wavelength of the material's optical constants"]),
    ] {
        let (code, stderr, store) = bad(&text);
        assert_eq!(code, 2, "{text}: {stderr}");
        for n in needles {
            assert!(stderr.contains(n), "`{n}` missing from: {stderr}");
        }
        assert!(!store);
    }
}

#[test]
fn fresnel_artifact_snapshot() {
    let d = Dir::new();
    let scene = d.write("small.toml", &small_scene());
    run(&scene, &d.store(), None);
    let rows = show_json(&d.store(), "fresnel");
    assert_eq!(rows.len(), 91);
    // Every 10th angle pins the table without a 91-row snapshot.
    let every_tenth: Vec<_> = rows.iter().step_by(10).collect();
    insta::assert_snapshot!("fresnel_every_tenth", pretty(&every_tenth));
}
