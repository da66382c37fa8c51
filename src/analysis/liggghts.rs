//! LIGGGHTS-PUBLIC 3.8 input for a frozen-bed heat-conduction run that
//! matches a pbfsim `heat` configuration, and the reader of its dumps.
//!
//! The comparison (validation study, heat chapter; `tests/heat_liggghts.rs`):
//! the same bed (written as a LIGGGHTS `read_data` file), the same density,
//! heat capacity and solid conductivity, contact conduction only, no motion
//! (no `fix nve/sphere`: positions never change), no losses and no wall heat
//! exchange (the adiabatic bottom of pbfsim), an initial field with a hot
//! lower slab set by `set region … property/atom Temp`. LIGGGHTS steps the
//! temperatures by forward Euler (`fix transportequation/scalar` of
//! `fix heat/gran`), as pbfsim's explicit scheme does.
//!
//! LIGGGHTS `fix heat/gran/conduction` (C. Kloss, C. Goniva, A. Hager, S.
//! Amberger, S. Pirker, *Models, algorithms and validation for opensource
//! DEM and CFD–DEM*, Progress in Computational Fluid Dynamics 12(2/3) (2012)
//! 140–152, doi:10.1504/PCFD.2012.047457; the LIGGGHTS-PUBLIC 3.8 manual,
//! `fix heat/gran/conduction`): H = 4 k_i k_j/(k_i + k_j) √A, A the area of
//! the circle where the two spheres' surfaces intersect (`contact_area
//! overlap`, the default). With `area_correction yes` the overlap is first
//! scaled by (E*_sim/E*_orig)^{2/3} and the same intersection circle is taken
//! of the corrected overlap. pbfsim's `contact_conductance = "liggghts"` with
//! `contact_radius = "lens"` is the first form exactly; its
//! `hertz_corrected` radius is the Hertz a = √(R* δ_real), whose square is
//! half the intersection circle's a² ≈ 2 R* δ of two equal spheres, so the
//! corrected forms of the two codes differ by √2 in the conductance
//! ([`area_correction_ratio`]).

use crate::geometry::Bed;
use crate::stages::heat::{ContactRadiusKind, HeatConfig};
use crate::thermal::{ConductanceLaw, TempFunction};
use std::fmt::Write as _;

/// Errors of the LIGGGHTS side.
#[derive(Debug, thiserror::Error)]
pub enum LiggghtsError {
    /// The pbfsim configuration has something LIGGGHTS' conduction fix cannot match.
    #[error("the heat configuration cannot be run in LIGGGHTS: {0}")]
    Unmatched(String),
    #[error("LIGGGHTS dump: {0}")]
    Dump(String),
    #[error("running `{command}`: {message}")]
    Run { command: String, message: String },
}

/// The initial field and the run length of a conduction comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConductionRun {
    /// Temperature of every particle at the start [K].
    pub base_temperature_k: f64,
    /// Temperature of the particles whose centre lies below `hot_below_z_m` [K].
    pub hot_temperature_k: f64,
    /// Upper end of the hot slab (centre height) [m].
    pub hot_below_z_m: f64,
}

/// Everything a LIGGGHTS conduction input is written from: the material and
/// conduction options of a pbfsim [`HeatConfig`], the bed's contact moduli
/// (the pair style needs them; they enter the conduction only through
/// `area_correction`), and the run.
#[derive(Clone, Debug, PartialEq)]
pub struct ConductionCase {
    pub density_kg_per_m3: f64,
    pub specific_heat_j_per_kg_k: f64,
    pub conductivity_w_per_m_k: f64,
    /// `area_correction yes` (pbfsim `hertz_corrected`) or `no` (pbfsim `lens`).
    pub area_correction: bool,
    /// Modulus the bed's overlaps were produced with (LIGGGHTS `youngsModulus`) [Pa].
    pub contact_youngs_modulus_pa: f64,
    /// The material's real modulus (LIGGGHTS `youngsModulusOriginal`) [Pa].
    pub real_youngs_modulus_pa: f64,
    pub poisson_ratio: f64,
    pub time_step_s: f64,
    /// Steps: the configuration's dwell over its step.
    pub steps: u64,
    /// A snapshot every this many steps: its output interval over its step.
    pub dump_every: u64,
    pub run: ConductionRun,
}

fn constant(f: &TempFunction, what: &str) -> Result<f64, LiggghtsError> {
    match f {
        TempFunction::Constant(v) => Ok(*v),
        TempFunction::Table { .. } => Err(LiggghtsError::Unmatched(format!(
            "{what} is a table in T; LIGGGHTS' fix heat/gran takes a constant (override it in the scene's [material])"
        ))),
    }
}

impl ConductionCase {
    /// The case of a heat configuration: contact conduction only, the
    /// LIGGGHTS conductance form, no gas, no losses, adiabatic bottom, no
    /// phase change, constant cp and k, a fixed explicit step; anything else
    /// is refused, naming it.
    pub fn from_heat(
        cfg: &HeatConfig,
        contact_youngs_modulus_pa: f64,
        real_youngs_modulus_pa: f64,
        poisson_ratio: f64,
        run: ConductionRun,
    ) -> Result<Self, LiggghtsError> {
        let no = |what: &str| Err(LiggghtsError::Unmatched(what.into()));
        let Some(contact) = &cfg.contact else { return no("contact_conduction is off") };
        if contact.law != ConductanceLaw::Liggghts {
            return no("contact_conductance must be \"liggghts\" (the form of fix heat/gran/conduction)");
        }
        if cfg.gas.is_some() {
            return no("gas_conduction is on (LIGGGHTS has no gas-gap conduction)");
        }
        if cfg.losses.is_some() {
            return no("a surface loss is on");
        }
        if cfg.material.phase.is_some() {
            return no("phase_change is on");
        }
        if cfg.sintering.is_some() {
            return no("sintering is on");
        }
        if cfg.bottom_temperature_k.is_some() {
            return no("the bottom is fixed; LIGGGHTS runs it adiabatic (no wall heat transfer)");
        }
        if cfg.laser_power_w != 0.0 {
            return no("the laser is on (laser_power_w must be 0)");
        }
        if cfg.step.integrator != crate::thermal::Scheme::Explicit {
            return no("the integrator is not explicit (LIGGGHTS steps by forward Euler)");
        }
        let Some(time_step_s) = cfg.step.time_step_s else { return no("time_step_s is unset (the automatic step is not LIGGGHTS' fixed step)") };
        let whole = |x: f64, what: &str| -> Result<u64, LiggghtsError> {
            let n = (x / time_step_s).round();
            if n >= 1.0 && ((x / time_step_s) - n).abs() <= 1e-9 * n {
                Ok(n as u64)
            } else {
                Err(LiggghtsError::Unmatched(format!("{what} {x} s is not a whole number of steps of {time_step_s} s")))
            }
        };
        let steps = whole(cfg.dwell_time_s, "dwell_time_s")?;
        let dump_every = whole(cfg.output_interval_s, "output_interval_s")?;
        Ok(Self {
            density_kg_per_m3: cfg.material.density_kg_per_m3,
            specific_heat_j_per_kg_k: constant(&cfg.material.specific_heat_j_per_kg_k, "thermal_specific_heat_j_per_kg_k")?,
            conductivity_w_per_m_k: constant(&cfg.material.conductivity_w_per_m_k, "thermal_conductivity_solid_w_per_m_k")?,
            area_correction: contact.radius == ContactRadiusKind::HertzCorrected,
            contact_youngs_modulus_pa,
            real_youngs_modulus_pa,
            poisson_ratio,
            time_step_s,
            steps,
            dump_every,
            run,
        })
    }
}

/// Round-trip float text (Rust's shortest representation that reads back
/// to the same f64; LIGGGHTS parses it with `atof`).
fn num(x: f64) -> String {
    format!("{x:?}")
}

/// The bed as a LIGGGHTS `read_data` file (`atom_style granular`: id, type,
/// diameter, density, x, y, z), box [0, L_x) × [0, L_y) × [0, z_top] with
/// z_top above the highest particle by one diameter of the largest. LIGGGHTS
/// atom ids start at 1: atom id = particle id + 1 (the dump, and a bed
/// imported from it, carry the shifted ids).
pub fn data_file(bed: &Bed, density_kg_per_m3: f64) -> String {
    let r_max = bed.radii_m.iter().copied().fold(0.0, f64::max);
    let z_top = bed.centres_m.iter().zip(&bed.radii_m).map(|(c, r)| c.z + r).fold(0.0, f64::max) + 2.0 * r_max;
    let mut s = String::from("LIGGGHTS data file of a pbfsim bed (frozen-bed heat conduction comparison)\n\n");
    let _ = writeln!(s, "{} atoms\n1 atom types\n", bed.len());
    let _ = writeln!(s, "0 {} xlo xhi", num(bed.periodic.box_x_m));
    let _ = writeln!(s, "0 {} ylo yhi", num(bed.periodic.box_y_m));
    let _ = writeln!(s, "0 {} zlo zhi\n\nAtoms\n", num(z_top));
    for i in 0..bed.len() {
        let c = bed.centres_m[i];
        let _ = writeln!(s, "{} 1 {} {} {} {} {}", u64::from(bed.ids[i]) + 1, num(2.0 * bed.radii_m[i]), num(density_kg_per_m3), num(c.x), num(c.y), num(c.z));
    }
    s
}

/// The LIGGGHTS input script of a case, reading `data` and writing the
/// per-atom temperatures to `dump` every `dump_every` steps (step 0
/// included) at full precision.
pub fn conduction_script(case: &ConductionCase, data: &str, dump: &str) -> String {
    let r = &case.run;
    let area = if case.area_correction { "yes" } else { "no" };
    let mut s = String::new();
    let _ = writeln!(s, "# Frozen-bed contact conduction, written by pbfsim (src/analysis/liggghts.rs) from a heat configuration.");
    let _ = writeln!(s, "# No integration fix: the particles never move. Losses and wall heat transfer: none.");
    for line in ["atom_style granular", "atom_modify map array", "boundary p p f", "newton off", "communicate single vel yes", "units si", "hard_particles yes", "soft_particles yes"] {
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(s, "read_data {data}");
    // Any skin finds the contacts of a frozen bed (they are overlaps).
    let _ = writeln!(s, "neighbor 1e-6 bin\nneigh_modify delay 0");
    let _ = writeln!(s, "fix m1 all property/global youngsModulus peratomtype {}", num(case.contact_youngs_modulus_pa));
    if case.area_correction {
        let _ = writeln!(s, "fix m1o all property/global youngsModulusOriginal peratomtype {}", num(case.real_youngs_modulus_pa));
    }
    let _ = writeln!(s, "fix m2 all property/global poissonsRatio peratomtype {}", num(case.poisson_ratio));
    let _ = writeln!(s, "fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5");
    let _ = writeln!(s, "fix m4 all property/global coefficientFriction peratomtypepair 1 0.5");
    let _ = writeln!(s, "fix tc all property/global thermalConductivity peratomtype {}", num(case.conductivity_w_per_m_k));
    let _ = writeln!(s, "fix cap all property/global thermalCapacity peratomtype {}", num(case.specific_heat_j_per_kg_k));
    let _ = writeln!(s, "pair_style gran model hertz tangential no_history\npair_coeff * *");
    let _ = writeln!(s, "timestep {}", num(case.time_step_s));
    let _ = writeln!(s, "fix heat all heat/gran/conduction initial_temperature {} area_correction {area}", num(r.base_temperature_k));
    let _ = writeln!(s, "run 0");
    let _ = writeln!(s, "region hot block INF INF INF INF INF {} units box", num(r.hot_below_z_m));
    let _ = writeln!(s, "set region hot property/atom Temp {}", num(r.hot_temperature_k));
    let _ = writeln!(s, "dump d all custom {} {dump} id type x y z radius f_Temp", case.dump_every);
    let _ = writeln!(s, "dump_modify d sort id format \"%d %d %.17g %.17g %.17g %.17g %.17g\"");
    let _ = writeln!(s, "thermo {}", case.dump_every);
    let _ = writeln!(s, "run {}", case.steps);
    s
}

/// One snapshot of a temperature dump: step, ids (sorted) and temperatures.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub step: u64,
    pub ids: Vec<u32>,
    pub temperatures_k: Vec<f64>,
}

/// Every snapshot of a LIGGGHTS `dump custom` with `id` and `f_Temp` columns.
pub fn parse_dump_series(text: &str) -> Result<Vec<Snapshot>, LiggghtsError> {
    let bad = |m: String| LiggghtsError::Dump(m);
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if !lines[i].starts_with("ITEM: TIMESTEP") {
            i += 1;
            continue;
        }
        let step = lines.get(i + 1).and_then(|l| l.trim().parse::<u64>().ok()).ok_or_else(|| bad(format!("line {}: no step", i + 2)))?;
        let n = lines.get(i + 3).and_then(|l| l.trim().parse::<usize>().ok()).ok_or_else(|| bad(format!("line {}: no atom count", i + 4)))?;
        let a = (i..lines.len()).find(|&k| lines[k].starts_with("ITEM: ATOMS")).ok_or_else(|| bad("no ITEM: ATOMS".into()))?;
        let names: Vec<&str> = lines[a].split_whitespace().skip(2).collect();
        let id = names.iter().position(|n| *n == "id").ok_or_else(|| bad(format!("line {}: no id column", a + 1)))?;
        let t = names
            .iter()
            .position(|n| crate::stages::import::DUMP_TEMPERATURE_COLUMNS.contains(n))
            .ok_or_else(|| bad(format!("line {}: no f_Temp column", a + 1)))?;
        let mut rows = Vec::with_capacity(n);
        for k in 0..n {
            let l = lines.get(a + 1 + k).ok_or_else(|| bad(format!("snapshot of step {step} is truncated")))?;
            let f: Vec<&str> = l.split_whitespace().collect();
            let (Some(idv), Some(tv)) = (f.get(id).and_then(|v| v.parse::<u32>().ok()), f.get(t).and_then(|v| v.parse::<f64>().ok())) else {
                return Err(bad(format!("line {}: unreadable id or temperature", a + 2 + k)));
            };
            rows.push((idv, tv));
        }
        rows.sort_by_key(|r| r.0);
        out.push(Snapshot { step, ids: rows.iter().map(|r| r.0).collect(), temperatures_k: rows.iter().map(|r| r.1).collect() });
        i = a + 1 + n;
    }
    if out.is_empty() {
        return Err(bad("no snapshot".into()));
    }
    Ok(out)
}

/// The text of the first snapshot of a dump (a dump of one snapshot, which
/// `import` reads as a bed with temperatures).
pub fn first_snapshot(text: &str) -> &str {
    let second = text.match_indices("ITEM: TIMESTEP").nth(1).map_or(text.len(), |(k, _)| k);
    &text[..second]
}

/// The snapshots as CSV `time_s,particle_id,temperature_k` (time = step × dt).
pub fn series_csv(series: &[Snapshot], time_step_s: f64) -> String {
    let mut s = String::from("time_s,particle_id,temperature_k\n");
    for snap in series {
        for (id, t) in snap.ids.iter().zip(&snap.temperatures_k) {
            let _ = writeln!(s, "{},{id},{}", num(snap.step as f64 * time_step_s), num(*t));
        }
    }
    s
}

/// Reads [`series_csv`] back: (time, ids, temperatures) per time, in order.
pub fn parse_series_csv(text: &str) -> Result<Vec<(f64, Vec<u32>, Vec<f64>)>, LiggghtsError> {
    let bad = |m: String| LiggghtsError::Dump(m);
    let mut out: Vec<(f64, Vec<u32>, Vec<f64>)> = Vec::new();
    for (k, line) in text.lines().enumerate().skip(1).filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#')) {
        let f: Vec<&str> = line.split(',').collect();
        let (Some(t), Some(id), Some(tk)) =
            (f.first().and_then(|v| v.parse::<f64>().ok()), f.get(1).and_then(|v| v.parse::<u32>().ok()), f.get(2).and_then(|v| v.parse::<f64>().ok()))
        else {
            return Err(bad(format!("line {}: not time_s,particle_id,temperature_k", k + 1)));
        };
        match out.last_mut() {
            Some(last) if last.0 == t => {
                last.1.push(id);
                last.2.push(tk);
            }
            _ => out.push((t, vec![id], vec![tk])),
        }
    }
    Ok(out)
}

/// The `liggghts` executable on the PATH, if any.
pub fn executable() -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("liggghts")).find(|p| p.is_file())
}

/// Runs `liggghts -in <script>` in `dir` (1 rank, no MPI launcher), with its
/// log in `dir/log.liggghts`.
pub fn run(exe: &std::path::Path, dir: &std::path::Path, script: &str) -> Result<(), LiggghtsError> {
    let command = format!("{} -in {script} -log log.liggghts", exe.display());
    let out = std::process::Command::new(exe)
        .args(["-in", script, "-log", "log.liggghts", "-echo", "log"])
        .current_dir(dir)
        .output()
        .map_err(|e| LiggghtsError::Run { command: command.clone(), message: e.to_string() })?;
    if !out.status.success() {
        let log = std::fs::read_to_string(dir.join("log.liggghts")).unwrap_or_default();
        let err: Vec<&str> = log.lines().filter(|l| l.starts_with("ERROR")).collect();
        return Err(LiggghtsError::Run { command, message: format!("exit {}: {}", out.status, err.join("; ")) });
    }
    Ok(())
}

/// Ratio of LIGGGHTS' corrected conductance (intersection circle of the
/// corrected overlap) to pbfsim's `hertz_corrected` one (Hertz a² = R* δ) for
/// two spheres of radii r_i, r_j with real overlap δ: √(a²_lens / a²_Hertz),
/// → √2 as δ → 0 for equal spheres (a²_lens ≈ 2 R* δ).
pub fn area_correction_ratio(r_i: f64, r_j: f64, real_overlap_m: f64) -> f64 {
    let d = r_i + r_j - real_overlap_m;
    let lens = crate::thermal::conductance::lens_radius_m(r_i, r_j, d);
    let hertz = libm::sqrt(r_i * r_j / (r_i + r_j) * real_overlap_m);
    lens / hertz
}

/// File names of a stored reference (in its directory).
pub const DATA_FILE: &str = "bed.data";
pub const SCRIPT_FILE: &str = "in.conduction";
pub const DUMP_FILE: &str = "dump.temperature";
/// The step-0 snapshot of the dump: the bed with LIGGGHTS' initial temperatures.
pub const INITIAL_DUMP_FILE: &str = "bed_t0.dump";
/// Every snapshot's temperatures as `time_s,particle_id,temperature_k`.
pub const SERIES_FILE: &str = "temperatures.csv";

/// The `[heat]` table of a scene file whose keys are written in SI, as
/// [`HeatParams`](crate::stages::heat::HeatParams).
pub fn scene_heat_params(scene_file: &std::path::Path) -> Result<crate::stages::heat::HeatParams, LiggghtsError> {
    let bad = |m: String| LiggghtsError::Unmatched(format!("{}: {m}", scene_file.display()));
    let text = std::fs::read_to_string(scene_file).map_err(|e| bad(e.to_string()))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let heat = table.get("heat").cloned().unwrap_or(toml::Value::Table(toml::Table::new()));
    let json = serde_json::to_value(heat).map_err(|e| bad(e.to_string()))?;
    crate::pipeline::stage::params_from(&json).map_err(|e| bad(format!("[heat] (SI keys only): {e}")))
}

/// Everything one LIGGGHTS conduction run needs besides the executable.
pub struct ReferenceInput<'a> {
    pub bed: &'a Bed,
    pub case: ConductionCase,
}

/// Writes the data file and the script into `dir`, runs LIGGGHTS there, and
/// reads its dump: the snapshots (step 0 first).
pub fn run_reference(exe: &std::path::Path, dir: &std::path::Path, input: &ReferenceInput<'_>) -> Result<Vec<Snapshot>, LiggghtsError> {
    let io = |e: std::io::Error| LiggghtsError::Run { command: format!("writing into {}", dir.display()), message: e.to_string() };
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::write(dir.join(DATA_FILE), data_file(input.bed, input.case.density_kg_per_m3)).map_err(io)?;
    std::fs::write(dir.join(SCRIPT_FILE), conduction_script(&input.case, DATA_FILE, DUMP_FILE)).map_err(io)?;
    rerun(exe, dir)
}

/// Runs the stored script of `dir` (with its data file) again and reads the dump.
pub fn rerun(exe: &std::path::Path, dir: &std::path::Path) -> Result<Vec<Snapshot>, LiggghtsError> {
    run(exe, dir, SCRIPT_FILE)?;
    let dump = std::fs::read_to_string(dir.join(DUMP_FILE))
        .map_err(|e| LiggghtsError::Dump(format!("{}: {e}", dir.join(DUMP_FILE).display())))?;
    parse_dump_series(&dump)
}

/// The validation scene of the comparison (in `stages/validate/`), and the
/// reference directory relative to that scene directory.
pub const SCENE_FILE: &str = "liggghts_conduction.toml";
pub const REFERENCE_DIR: &str = "../../data/reference/liggghts_conduction";
/// The initial hot slab: this much above the preheat [K] ...
pub const HOT_EXCESS_K: f64 = 30.0;

/// The pbfsim side: the base scene with LIGGGHTS' step-0 dump imported as
/// the bed (its temperatures as the initial field), run to `heat`.
pub fn pbfsim_scene() -> super::scenes::SceneSpec {
    super::scenes::SceneSpec::new(
        "liggghts_conduction_pbfsim",
        SCENE_FILE,
        format!(
            "stages = [\"import\", \"heat\"]\n[import]\nfile = \"{REFERENCE_DIR}/{INITIAL_DUMP_FILE}\"\nformat = \"liggghts_dump\"\n[heat]\ninitial_temperature = \"bed\"\n"
        ),
    )
}

/// What [`generate_reference`] made.
#[derive(Clone, Debug)]
pub struct Generated {
    pub particles: usize,
    pub case: ConductionCase,
    pub snapshots: usize,
}

/// Makes the stored reference: packs the base scene's bed (`scene_dir/`
/// [`SCENE_FILE`], its stages as they stand: `pack`), writes the LIGGGHTS
/// data file and script from the scene's material and `[heat]` keys (hot
/// slab: particles whose centre lies below the median centre height, at the
/// preheat + [`HOT_EXCESS_K`]), runs LIGGGHTS in `out_dir`, and keeps the
/// step-0 snapshot and the temperature series there (the full dump is removed).
pub fn generate_reference(exe: &std::path::Path, scene_dir: &std::path::Path, out_dir: &std::path::Path, store: &crate::pipeline::Store) -> Result<Generated, LiggghtsError> {
    let fail = |m: String| LiggghtsError::Unmatched(m);
    let scene_file = scene_dir.join(SCENE_FILE);
    let registry = crate::stages::registry();
    let scene = crate::pipeline::Scene::load(&scene_file, &registry).map_err(|e| fail(e.to_string()))?;
    let outcomes = crate::pipeline::run_scene(&scene, store, crate::pipeline::Mode::Run, &crate::pipeline::Progress::hidden()).map_err(|e| fail(e.to_string()))?;
    let pack = outcomes.iter().find(|o| o.stage == "pack").ok_or_else(|| fail("the base scene does not run `pack`".into()))?;
    let artifact = |slot: &str| -> Result<arrow_array::RecordBatch, LiggghtsError> {
        let hash = pack.outputs.get(slot).ok_or_else(|| fail(format!("pack wrote no `{slot}`")))?;
        let bytes = store.get_object(hash).map_err(|e| fail(e.to_string()))?;
        crate::pipeline::parquet_io::decode(bytes.into()).map_err(|e| fail(e.to_string()))
    };
    let (particles, domain) = (artifact("particles")?, artifact("domain")?);
    let bed = crate::stages::bed::bed_from("liggghts", &particles, &domain).map_err(|e| fail(e.to_string()))?;
    let contact_e = crate::stages::bed::scalar("liggghts", &domain, "domain", "contact_youngs_modulus_pa").map_err(|e| fail(e.to_string()))?;
    let params = scene_heat_params(&scene_file)?;
    let cfg = HeatConfig::new(&params, &scene.material).map_err(|e| fail(e.to_string()))?;
    let m = |k: &str| scene.material.get(k).ok_or_else(|| fail(format!("material lacks {k}")));
    let mut z: Vec<f64> = bed.centres_m.iter().map(|c| c.z).collect();
    z.sort_by(f64::total_cmp);
    let run = ConductionRun { base_temperature_k: cfg.preheat_k, hot_temperature_k: cfg.preheat_k + HOT_EXCESS_K, hot_below_z_m: z[z.len() / 2] };
    let case = ConductionCase::from_heat(&cfg, contact_e, m("youngs_modulus_pa")?, m("poisson_ratio")?, run)?;
    let snaps = run_reference(exe, out_dir, &ReferenceInput { bed: &bed, case: case.clone() })?;
    let io = |e: std::io::Error| LiggghtsError::Run { command: format!("writing into {}", out_dir.display()), message: e.to_string() };
    let dump = std::fs::read_to_string(out_dir.join(DUMP_FILE)).map_err(io)?;
    std::fs::write(out_dir.join(INITIAL_DUMP_FILE), first_snapshot(&dump)).map_err(io)?;
    std::fs::write(out_dir.join(SERIES_FILE), series_csv(&snaps, case.time_step_s)).map_err(io)?;
    std::fs::remove_file(out_dir.join(DUMP_FILE)).map_err(io)?;
    Ok(Generated { particles: bed.len(), case, snapshots: snaps.len() })
}

/// Per-time agreement of two temperature histories on the same particles.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeRow {
    pub time_s: f64,
    /// RMS over particles of |T_pbfsim − T_liggghts|, over the initial span.
    pub rms_over_span: f64,
    /// Largest |T_pbfsim − T_liggghts| over the initial span.
    pub max_over_span: f64,
    /// Mean temperature of the initially hot particles, each code [K].
    pub hot_mean_pbfsim_k: f64,
    pub hot_mean_liggghts_k: f64,
    /// Mean temperature of the initially cold particles, each code [K].
    pub cold_mean_pbfsim_k: f64,
    pub cold_mean_liggghts_k: f64,
}

/// The comparison of a pbfsim history with a LIGGGHTS one.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub particles: usize,
    pub hot_particles: usize,
    /// Initial max − min temperature [K].
    pub span_k: f64,
    pub rows: Vec<TimeRow>,
}

/// Compares two histories, each (time, ids sorted, temperatures) per output
/// time; times are matched to 1e-9 relative, ids must agree.
pub fn compare(pbfsim: &[(f64, Vec<u32>, Vec<f64>)], liggghts: &[(f64, Vec<u32>, Vec<f64>)]) -> Result<Comparison, LiggghtsError> {
    let bad = |m: String| LiggghtsError::Dump(m);
    let first = liggghts.first().ok_or_else(|| bad("empty LIGGGHTS history".into()))?;
    let t0 = &first.2;
    let (lo, hi) = t0.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| (a.min(t), b.max(t)));
    let span = hi - lo;
    if !(span > 0.0) {
        return Err(bad("the initial field is uniform".into()));
    }
    let hot: Vec<bool> = t0.iter().map(|&t| t > 0.5 * (lo + hi)).collect();
    let n_hot = hot.iter().filter(|&&h| h).count();
    let mean = |v: &[f64], want: bool| {
        let (s, c) = v.iter().zip(&hot).filter(|(_, h)| **h == want).fold((0.0, 0usize), |(s, c), (t, _)| (s + t, c + 1));
        s / c.max(1) as f64
    };
    let mut rows = Vec::new();
    for (t, ids, tl) in liggghts {
        let p = pbfsim
            .iter()
            .find(|(tp, _, _)| (tp - t).abs() <= 1e-9 * t.abs().max(1e-12))
            .ok_or_else(|| bad(format!("pbfsim has no frame at t = {t} s")))?;
        if &p.1 != ids || ids != &first.1 {
            return Err(bad(format!("particle ids differ at t = {t} s")));
        }
        let d: Vec<f64> = p.2.iter().zip(tl).map(|(a, b)| (a - b).abs()).collect();
        rows.push(TimeRow {
            time_s: *t,
            rms_over_span: libm::sqrt(d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64) / span,
            max_over_span: d.iter().copied().fold(0.0, f64::max) / span,
            hot_mean_pbfsim_k: mean(&p.2, true),
            hot_mean_liggghts_k: mean(tl, true),
            cold_mean_pbfsim_k: mean(&p.2, false),
            cold_mean_liggghts_k: mean(tl, false),
        });
    }
    Ok(Comparison { particles: first.1.len(), hot_particles: n_hot, span_k: span, rows })
}

/// A `thermal_frames` artifact as (time, ids sorted, temperatures) per frame.
pub fn frames_history(frames: &arrow_array::RecordBatch) -> Result<Vec<(f64, Vec<u32>, Vec<f64>)>, crate::pipeline::StoreError> {
    use crate::pipeline::table::{f64s, u32s};
    let (fi, t, id, tk) = (
        u32s(frames, "thermal_frames", "frame_index")?,
        f64s(frames, "thermal_frames", "time_s")?,
        u32s(frames, "thermal_frames", "particle_id")?,
        f64s(frames, "thermal_frames", "temperature_k")?,
    );
    let mut out: Vec<(u32, f64, Vec<(u32, f64)>)> = Vec::new();
    for r in 0..fi.len() {
        match out.last_mut() {
            Some(last) if last.0 == fi[r] => last.2.push((id[r], tk[r])),
            _ => out.push((fi[r], t[r], vec![(id[r], tk[r])])),
        }
    }
    Ok(out
        .into_iter()
        .map(|(_, t, mut rows)| {
            rows.sort_by_key(|r| r.0);
            (t, rows.iter().map(|r| r.0).collect(), rows.iter().map(|r| r.1).collect())
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dump_series_round_trips_through_the_csv() {
        let dump = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n0 1\nITEM: ATOMS id type x y z radius f_Temp \n\
                    2 1 0 0 0 0.1 450.5 \n1 1 0 0 0 0.1 443.15 \nITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n0 1\n\
                    ITEM: ATOMS id type x y z radius f_Temp \n1 1 0 0 0 0.1 444.0 \n2 1 0 0 0 0.1 449.65 \n";
        let s = parse_dump_series(dump).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].ids, vec![1, 2]);
        assert_eq!(s[0].temperatures_k, vec![443.15, 450.5]);
        assert_eq!(s[1].step, 10);
        let back = parse_series_csv(&series_csv(&s, 1e-3)).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].0, 10.0 * 1e-3);
        assert_eq!(back[1].2, vec![444.0, 449.65]);
        assert!(first_snapshot(dump).ends_with("443.15 \n"));
        assert!(parse_dump_series("nothing").is_err());
    }

    fn config(edit: impl FnOnce(&mut crate::stages::heat::HeatParams), constant_k: bool) -> Result<HeatConfig, crate::pipeline::ConfigError> {
        use crate::stages::heat::{BottomKind, Effect, HeatParams};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/materials/pa12.toml");
        let mut m = crate::pipeline::Material::load(&path).unwrap();
        if constant_k {
            m.set_override("thermal_conductivity_solid_w_per_m_k", 0.238, std::path::Path::new("test"));
        }
        let mut p = HeatParams {
            laser_power_w: 0.0,
            effects: vec![Effect::ContactConduction],
            contact_conductance: ConductanceLaw::Liggghts,
            contact_radius: ContactRadiusKind::Lens,
            bottom: BottomKind::Adiabatic,
            time_step_s: Some(1e-4),
            dwell_time_s: 0.5,
            output_interval_s: 0.05,
            ..HeatParams::default()
        };
        edit(&mut p);
        HeatConfig::new(&p, &m)
    }

    #[test]
    fn the_case_follows_the_heat_configuration_and_refuses_what_liggghts_cannot_match() {
        let run = ConductionRun { base_temperature_k: 443.15, hot_temperature_k: 473.15, hot_below_z_m: 1e-4 };
        let case = |c: HeatConfig| ConductionCase::from_heat(&c, 2e6, 1.7e9, 0.34, run);
        let ok = case(config(|_| {}, true).unwrap()).unwrap();
        assert_eq!((ok.steps, ok.dump_every, ok.area_correction), (5000, 500, false));
        assert_eq!(ok.conductivity_w_per_m_k, 0.238);
        let script = conduction_script(&ok, "bed.data", "dump.t");
        for line in ["timestep 0.0001\n", "run 5000\n", "area_correction no\n", "thermalCapacity peratomtype 1185.0\n", "set region hot property/atom Temp 473.15\n"] {
            assert!(script.contains(line), "{line}");
        }
        assert!(!script.contains("youngsModulusOriginal"));
        let corrected = case(config(|p| p.contact_radius = ContactRadiusKind::HertzCorrected, true).unwrap()).unwrap();
        assert!(conduction_script(&corrected, "b", "d").contains("youngsModulusOriginal peratomtype 1700000000.0"));
        use crate::stages::heat::Effect;
        let refused: [(Box<dyn FnOnce(&mut crate::stages::heat::HeatParams)>, &str); 5] = [
            (Box::new(|p| p.effects.push(Effect::GasConduction)), "gas"),
            (Box::new(|p| p.contact_conductance = ConductanceLaw::BatchelorOBrien), "contact_conductance"),
            (Box::new(|p| p.integrator = crate::thermal::Scheme::BackwardEuler), "explicit"),
            (Box::new(|p| p.dwell_time_s = 0.50005), "whole number"),
            (Box::new(|p| p.laser_power_w = 1.0), "laser"),
        ];
        for (edit, word) in refused {
            let e = case(config(edit, true).unwrap()).unwrap_err().to_string();
            assert!(e.contains(word), "{word}: {e}");
        }
        let e = case(config(|_| {}, false).unwrap()).unwrap_err().to_string();
        assert!(e.contains("thermal_conductivity_solid_w_per_m_k") && e.contains("table"), "{e}");
    }

    #[test]
    fn corrected_areas_differ_by_root_two_for_small_overlaps() {
        let r = area_correction_ratio(20e-6, 20e-6, 1e-9);
        assert!((r - std::f64::consts::SQRT_2).abs() < 1e-4, "{r}");
    }
}
