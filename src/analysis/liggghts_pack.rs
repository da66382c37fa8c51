//! LIGGGHTS-PUBLIC 3.8 input for a gravity deposition that matches a pbfsim
//! `pack` configuration, its runner (1 or more MPI ranks) and the solid
//! fraction of its final dump measured by pbfsim's own code: the `pack`
//! benchmark's peer (`pbfsim bench --suite pack`, issue 14 §1).
//!
//! The same work in both codes:
//! - the same particles at the same initial positions at rest: pbfsim's
//!   insertion (random sequential, without overlap, [`crate::dem::deposit`])
//!   written as a `read_data` file. LIGGGHTS' `fix insert/pack` would place
//!   other particles at other spots, at another time, with an initial speed:
//!   a different deposition, and its insertion steps run with few particles.
//!   Reading the same positions makes the two runs integrate the same
//!   physical problem from the same state;
//! - the same periodic box (`boundary p p f`), the floor z = 0 (`fix
//!   wall/gran … primitive type 1 zplane 0.0`), gravity, time step and step
//!   count (pbfsim's fixed-step mode, [`PackParams::fixed_step_count`]);
//! - Hertz normal with tangential history (`pair_style gran model hertz
//!   tangential history`), the same E (pbfsim's softened modulus), ν,
//!   friction and density, no cohesion, no rolling resistance; `limitForce
//!   on`, because pbfsim clips the repulsive normal force at zero;
//!   pbfsim's `tangential_cap = "spring_only"`, LIGGGHTS' Coulomb cap;
//! - the same damping: LIGGGHTS computes its damping constant from the
//!   restitution by c_n = 2√(5/6)|β|, β = ln e/√(ln²e + π²) (Antypov &
//!   Elliott 2011, EPL 94:50004), which gives a restitution only close to e;
//!   pbfsim fits c_n to e exactly ([`hertz_damping_constant`]). The script
//!   therefore gives LIGGGHTS the restitution e_L whose c_n is pbfsim's
//!   ([`liggghts_restitution_for_damping`]), so both integrate the same
//!   damping coefficient η = c_n √(m* S).
//!
//! Differences that remain (documented, not removable without editing the
//! kernel): pbfsim's tangential law adds a Mindlin–Deresiewicz twisting
//! torque about the normal ([`crate::dem::contact::MindlinTangential`]),
//! LIGGGHTS has none; pbfsim rotates a stored spring into the new contact
//! plane keeping its length, LIGGGHTS projects it; LIGGGHTS applies the
//! tangential torque at the contact-point arm r − δ/2, pbfsim at r. None of
//! these changes the work per contact by much; they change the trajectory.

use crate::dem::analysis::bulk_measures;
use crate::dem::contact::{TangentialCapConvention, hertz_damping_constant};
use crate::dem::material::rayleigh_time_step_s;
use crate::dem::system::ParticleState;
use crate::dem::vec3::Vec3;
use crate::dem::{DemError, GranularMaterial, PackParams};
use crate::geometry::{Bed, PeriodicBox};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::liggghts::LiggghtsError;

/// File names in a run directory.
pub const DATA_FILE: &str = "bed.data";
pub const SCRIPT_FILE: &str = "in.pack";
pub const DUMP_FILE: &str = "dump.pack";
pub const LOG_FILE: &str = "log.liggghts";
/// Peak resident set size of each rank, one line per rank (GNU time `%M`, KiB).
pub const RSS_FILE: &str = "rss.txt";

/// Everything a LIGGGHTS deposition input is written from.
#[derive(Clone, Debug, PartialEq)]
pub struct DepositionCase {
    pub box_x_m: f64,
    pub box_y_m: f64,
    /// Young's modulus the contacts are integrated with (pbfsim's softened one) [Pa].
    pub youngs_modulus_pa: f64,
    pub poisson_ratio: f64,
    /// The restitution given to LIGGGHTS ([`liggghts_restitution_for_damping`]).
    pub liggghts_restitution: f64,
    /// pbfsim's damping constant c_n, which that restitution reproduces.
    pub damping_constant: f64,
    pub sliding_friction: f64,
    pub density_kg_per_m3: f64,
    pub gravity_m_per_s2: f64,
    pub time_step_s: f64,
    pub steps: u64,
    /// Neighbour skin [m] (pbfsim's `skin_over_min_diameter` × smallest diameter).
    pub skin_m: f64,
}

/// The LIGGGHTS restitution e_L whose damping constant 2√(5/6)|β(e_L)| is
/// `damping_constant`: |β| = c_n / (2√(5/6)), ln e_L = −π|β|/√(1 − β²)
/// (inverting β = ln e/√(ln²e + π²)). `None` when c_n ≥ 2√(5/6) (no e_L).
pub fn liggghts_restitution_for_damping(damping_constant: f64) -> Option<f64> {
    let b = damping_constant / (2.0 * (5.0f64 / 6.0).sqrt());
    (b >= 0.0 && b < 1.0).then(|| libm::exp(-std::f64::consts::PI * b / (1.0 - b * b).sqrt()))
}

impl DepositionCase {
    /// The case of a pbfsim deposition whose initial particles are `init`:
    /// fixed-step mode, no cohesion, no rolling resistance, no gas drag,
    /// LIGGGHTS' spring-only Coulomb cap; anything else is refused, naming it.
    pub fn from_pack(params: &PackParams, material: &GranularMaterial, init: &[ParticleState]) -> Result<Self, LiggghtsError> {
        let no = |what: &str| Err(LiggghtsError::Unmatched(format!("pack: {what}")));
        if params.cohesion {
            return no("cohesion is on (the comparison runs without cohesion)");
        }
        if params.rolling_resistance {
            return no("rolling_resistance is on (the comparison runs without rolling resistance)");
        }
        if params.gas_drag {
            return no("gas_drag is on (LIGGGHTS has no gas drag without CFD coupling)");
        }
        if params.tangential_cap != TangentialCapConvention::SpringOnly {
            return no("tangential_cap must be \"spring_only\" (LIGGGHTS' tangential history cap)");
        }
        let Some(steps) = params.fixed_step_count else { return no("fixed_step_count is unset (LIGGGHTS runs a fixed number of steps)") };
        if init.is_empty() {
            return no("no particles");
        }
        let e = params.softened_youngs_modulus_pa.unwrap_or(material.youngs_modulus_pa);
        let r_min = init.iter().map(|p| p.radius_m).fold(f64::INFINITY, f64::min);
        // As `dem::deposit`: the step is a fraction of the smallest particle's Rayleigh step.
        let time_step_s = params.time_step_safety * rayleigh_time_step_s(r_min, material.density_kg_per_m3, e, material.poisson_ratio);
        let c_n = hertz_damping_constant(material.restitution);
        let Some(e_l) = liggghts_restitution_for_damping(c_n) else {
            return no(&format!("restitution {} needs a damping constant {c_n} that LIGGGHTS' form cannot give", material.restitution));
        };
        let (d_min, _) = params.size_distribution.diameter_bounds_m();
        Ok(Self {
            box_x_m: params.box_x_m,
            box_y_m: params.box_y_m,
            youngs_modulus_pa: e,
            poisson_ratio: material.poisson_ratio,
            liggghts_restitution: e_l,
            damping_constant: c_n,
            sliding_friction: material.sliding_friction,
            density_kg_per_m3: material.density_kg_per_m3,
            gravity_m_per_s2: params.gravity_m_per_s2,
            time_step_s,
            steps,
            skin_m: params.skin_over_min_diameter * d_min,
        })
    }
}

/// Round-trip float text (LIGGGHTS parses it with `atof`).
fn num(x: f64) -> String {
    format!("{x:?}")
}

/// The initial particles as a LIGGGHTS `read_data` file (`atom_style
/// granular`: id, type, diameter, density, x, y, z; atom id = particle id + 1),
/// box [0, L_x) × [0, L_y) × [0, z_top], z_top two largest diameters above
/// the highest particle top.
pub fn data_file(case: &DepositionCase, init: &[ParticleState]) -> String {
    let r_max = init.iter().map(|p| p.radius_m).fold(0.0, f64::max);
    let z_top = init.iter().map(|p| p.position_m[2] + p.radius_m).fold(0.0, f64::max) + 4.0 * r_max;
    let mut s = String::from("LIGGGHTS data file of a pbfsim deposition's initial particles (pack benchmark)\n\n");
    let _ = writeln!(s, "{} atoms\n1 atom types\n", init.len());
    let _ = writeln!(s, "0 {} xlo xhi", num(case.box_x_m));
    let _ = writeln!(s, "0 {} ylo yhi", num(case.box_y_m));
    let _ = writeln!(s, "0 {} zlo zhi\n\nAtoms\n", num(z_top));
    for p in init {
        let [x, y, z] = p.position_m;
        let _ = writeln!(s, "{} 1 {} {} {} {} {}", u64::from(p.id) + 1, num(2.0 * p.radius_m), num(case.density_kg_per_m3), num(x), num(y), num(z));
    }
    s
}

/// The LIGGGHTS input script of a case: reads `data`, integrates `steps`
/// steps and dumps the particles at the first and the last step, sorted by
/// id at full precision, into `dump`. `processors * * 1`: ranks split the
/// box laterally only (a split in z would leave the upper ranks idle once
/// the particles have fallen).
pub fn deposition_script(case: &DepositionCase, data: &str, dump: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Gravity deposition, written by pbfsim (src/analysis/liggghts_pack.rs) from a pack configuration.");
    let _ = writeln!(
        s,
        "# coefficientRestitution {} is the restitution whose LIGGGHTS damping constant equals pbfsim's c_n = {}.",
        num(case.liggghts_restitution),
        num(case.damping_constant)
    );
    for line in [
        "atom_style granular",
        "atom_modify map array",
        "boundary p p f",
        "newton off",
        "communicate single vel yes",
        "units si",
        "hard_particles yes",
        "soft_particles yes",
        "processors * * 1",
    ] {
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(s, "read_data {data}");
    let _ = writeln!(s, "neighbor {} bin\nneigh_modify delay 0", num(case.skin_m));
    let _ = writeln!(s, "fix m1 all property/global youngsModulus peratomtype {}", num(case.youngs_modulus_pa));
    let _ = writeln!(s, "fix m2 all property/global poissonsRatio peratomtype {}", num(case.poisson_ratio));
    let _ = writeln!(s, "fix m3 all property/global coefficientRestitution peratomtypepair 1 {}", num(case.liggghts_restitution));
    let _ = writeln!(s, "fix m4 all property/global coefficientFriction peratomtypepair 1 {}", num(case.sliding_friction));
    let _ = writeln!(s, "pair_style gran model hertz tangential history limitForce on\npair_coeff * *");
    let _ = writeln!(s, "timestep {}", num(case.time_step_s));
    let _ = writeln!(s, "fix floor all wall/gran model hertz tangential history primitive type 1 zplane 0.0 limitForce on");
    let _ = writeln!(s, "fix gravi all gravity {} vector 0.0 0.0 -1.0", num(case.gravity_m_per_s2));
    let _ = writeln!(s, "fix integr all nve/sphere");
    let _ = writeln!(s, "thermo_style custom step atoms ke\nthermo {}", (case.steps / 10).max(1));
    let _ = writeln!(s, "dump d all custom {} {dump} id type x y z radius", case.steps);
    let _ = writeln!(s, "dump_modify d sort id format \"%d %d %.17g %.17g %.17g %.17g\"");
    let _ = writeln!(s, "run {}", case.steps);
    s
}

/// What one LIGGGHTS run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct DepositionRun {
    /// Wall time of the whole `mpirun` (MPI start, read_data, run, dump) [s].
    pub wall_s: f64,
    /// LIGGGHTS' own "Loop time" of the `run` [s].
    pub loop_s: f64,
    /// Peak resident set size of each rank [bytes] (empty without GNU time).
    pub rank_peak_rss_bytes: Vec<u64>,
}

/// `name` on the PATH, if any.
pub fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

/// Why the LIGGGHTS column cannot be measured here, or `None` when it can.
pub fn missing() -> Option<String> {
    if super::liggghts::executable().is_none() {
        return Some("`liggghts` is not on the PATH (`apt-get install liggghts`)".into());
    }
    if on_path("mpirun").is_none() {
        return Some("`mpirun` is not on the PATH (`apt-get install openmpi-bin`)".into());
    }
    None
}

/// Writes the data file and the script into `dir` and runs them on `ranks`
/// MPI ranks (`mpirun -np ranks --allow-run-as-root --oversubscribe
/// --bind-to none`, one OpenMP thread per rank; unbound, as pbfsim's rayon
/// threads), each rank under GNU `time` for its peak RSS when
/// `/usr/bin/time` exists. The wall time is taken around `mpirun`.
pub fn run_deposition(dir: &Path, case: &DepositionCase, init: &[ParticleState], ranks: usize) -> Result<DepositionRun, LiggghtsError> {
    let io = |e: std::io::Error| LiggghtsError::Run { command: format!("writing into {}", dir.display()), message: e.to_string() };
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::write(dir.join(DATA_FILE), data_file(case, init)).map_err(io)?;
    std::fs::write(dir.join(SCRIPT_FILE), deposition_script(case, DATA_FILE, DUMP_FILE)).map_err(io)?;
    let _ = std::fs::remove_file(dir.join(RSS_FILE));
    let _ = std::fs::remove_file(dir.join(DUMP_FILE));
    let exe = super::liggghts::executable().ok_or_else(|| LiggghtsError::Run { command: "liggghts".into(), message: "not on the PATH".into() })?;
    let mpirun = on_path("mpirun").ok_or_else(|| LiggghtsError::Run { command: "mpirun".into(), message: "not on the PATH".into() })?;
    let time = Path::new("/usr/bin/time");
    let mut cmd = std::process::Command::new(&mpirun);
    cmd.args(["-np", &ranks.to_string(), "--allow-run-as-root", "--oversubscribe", "--bind-to", "none"]);
    if time.is_file() {
        cmd.arg(time).args(["-a", "-o", RSS_FILE, "-f", "%M"]);
    }
    cmd.arg(&exe).args(["-in", SCRIPT_FILE, "-log", LOG_FILE, "-echo", "log", "-screen", "none"]);
    cmd.current_dir(dir).env("OMP_NUM_THREADS", "1").env("OMPI_ALLOW_RUN_AS_ROOT", "1").env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    let command = format!("{:?}", cmd);
    let start = std::time::Instant::now();
    let out = cmd.output().map_err(|e| LiggghtsError::Run { command: command.clone(), message: e.to_string() })?;
    let wall_s = start.elapsed().as_secs_f64();
    let log = std::fs::read_to_string(dir.join(LOG_FILE)).unwrap_or_default();
    if !out.status.success() {
        let err: Vec<&str> = log.lines().filter(|l| l.starts_with("ERROR")).collect();
        return Err(LiggghtsError::Run {
            command,
            message: format!("exit {}: {} {}", out.status, err.join("; "), String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")),
        });
    }
    let loop_s = loop_time_s(&log).ok_or_else(|| LiggghtsError::Dump(format!("{}: no `Loop time of` line", dir.join(LOG_FILE).display())))?;
    let rss = std::fs::read_to_string(dir.join(RSS_FILE)).unwrap_or_default();
    let rank_peak_rss_bytes = rss.lines().filter_map(|l| l.trim().parse::<u64>().ok()).map(|kib| kib * 1024).collect();
    Ok(DepositionRun { wall_s, loop_s, rank_peak_rss_bytes })
}

/// The seconds of the last `Loop time of <s> on <n> procs for …` line of a log.
pub fn loop_time_s(log: &str) -> Option<f64> {
    log.lines().rev().find_map(|l| l.strip_prefix("Loop time of ")?.split_whitespace().next()?.parse().ok())
}

/// A bed's centres, radii and ids in a periodic box, x and y wrapped into it.
pub struct FinalBed {
    pub ids: Vec<u32>,
    pub centres_m: Vec<[f64; 3]>,
    pub radii_m: Vec<f64>,
}

/// The last snapshot of the run's dump, ids shifted back to pbfsim's
/// (LIGGGHTS id − 1).
pub fn final_bed(dir: &Path) -> Result<FinalBed, LiggghtsError> {
    let path = dir.join(DUMP_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| LiggghtsError::Dump(format!("{}: {e}", path.display())))?;
    let (bed, _) = crate::stages::import::parse_liggghts_dump(&text).map_err(|e| LiggghtsError::Dump(format!("{}: {e}", path.display())))?;
    Ok(FinalBed { ids: bed.ids.iter().map(|i| i.saturating_sub(1)).collect(), centres_m: bed.centres, radii_m: bed.radii })
}

/// Bulk solid fraction of a bed, the same measure for both codes: pbfsim's
/// [`bulk_measures`] (slab between `margin` above the floor and `margin`
/// below the mean surface, surface columns one mean diameter wide) with
/// `margin = margin_mean_diameters × mean_diameter_m`, x and y wrapped into
/// the box first.
pub fn bulk_solid_fraction(bed: &FinalBed, box_x_m: f64, box_y_m: f64, mean_diameter_m: f64, margin_mean_diameters: f64) -> Result<f64, DemError> {
    let periodic = PeriodicBox::new(box_x_m, box_y_m);
    let centres_m = bed.centres_m.iter().map(|c| periodic.wrap(Vec3::new(c[0], c[1], c[2]))).collect();
    let b = Bed { ids: bed.ids.clone(), centres_m, radii_m: bed.radii_m.clone(), periodic };
    Ok(bulk_measures(&b, &[], mean_diameter_m, margin_mean_diameters * mean_diameter_m)?.solid_fraction)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::liggghts_damping_constant;

    #[test]
    fn the_liggghts_restitution_reproduces_pbfsims_damping() {
        for e in [0.3, 0.5, 0.7, 0.9] {
            let c = hertz_damping_constant(e);
            let e_l = liggghts_restitution_for_damping(c).unwrap();
            assert!((liggghts_damping_constant(e_l) - c).abs() < 1e-12 * c.max(1.0), "e = {e}");
            // LIGGGHTS' form overshoots the restitution (contact.rs test), so
            // the same damping needs a lower nominal e in LIGGGHTS.
            assert!(e_l < e, "e = {e}: e_L = {e_l}");
        }
        assert_eq!(liggghts_restitution_for_damping(0.0), Some(1.0));
        assert!(liggghts_restitution_for_damping(2.0).is_none());
    }

    fn params() -> PackParams {
        PackParams { cohesion: false, rolling_resistance: false, tangential_cap: TangentialCapConvention::SpringOnly, fixed_step_count: Some(1000), ..Default::default() }
    }

    fn material() -> GranularMaterial {
        crate::dem::material::test_material()
    }

    fn init() -> Vec<ParticleState> {
        (0..3)
            .map(|i| ParticleState {
                id: i,
                radius_m: 20e-6 + 5e-6 * i as f64,
                position_m: [1e-4 * (i + 1) as f64, 2e-4, 1e-4],
                velocity_m_per_s: [0.0; 3],
                angular_velocity_rad_per_s: [0.0; 3],
            })
            .collect()
    }

    #[test]
    fn unmatched_configurations_are_refused_by_name() {
        for (p, needle) in [
            (PackParams { cohesion: true, ..params() }, "cohesion"),
            (PackParams { rolling_resistance: true, ..params() }, "rolling_resistance"),
            (PackParams { gas_drag: true, ..params() }, "gas_drag"),
            (PackParams { tangential_cap: TangentialCapConvention::SpringAndDashpot, ..params() }, "spring_only"),
            (PackParams { fixed_step_count: None, ..params() }, "fixed_step_count"),
        ] {
            let e = DepositionCase::from_pack(&p, &material(), &init()).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn script_and_data_carry_the_configuration() {
        let c = DepositionCase::from_pack(&params(), &material(), &init()).unwrap();
        // Time step: 0.25 × Rayleigh step of the smallest radius at the softened modulus.
        assert_eq!(c.time_step_s, 0.25 * rayleigh_time_step_s(20e-6, 1010.0, 2.0e6, 0.34));
        let s = deposition_script(&c, DATA_FILE, DUMP_FILE);
        for needle in [
            "pair_style gran model hertz tangential history limitForce on",
            "youngsModulus peratomtype 2000000.0",
            "poissonsRatio peratomtype 0.34",
            "coefficientFriction peratomtypepair 1 0.5",
            "zplane 0.0",
            "fix integr all nve/sphere",
            "gravity 9.81 vector 0.0 0.0 -1.0",
            "run 1000",
            &format!("timestep {:?}", c.time_step_s),
            &format!("neighbor {:?} bin", 0.4 * 25e-6),
        ] {
            assert!(s.contains(needle), "`{needle}` missing from:\n{s}");
        }
        assert!(!s.contains("cohesion") && !s.contains("rolling_friction"), "{s}");
        let d = data_file(&c, &init());
        assert!(d.contains("3 atoms") && d.contains("\n1 1 4e-5 1010.0 0.0001 0.0002 0.0001\n"), "{d}");
        assert!(d.lines().any(|l| l.starts_with("3 1 ")) && !d.lines().any(|l| l.starts_with("0 1 ")), "ids shifted by one: {d}");
    }

    #[test]
    fn loop_time_is_read_from_the_log() {
        let log = "Setting up run\nLoop time of 12.5 on 2 procs for 30000 steps with 5000 atoms, finish time x\n";
        assert_eq!(loop_time_s(log), Some(12.5));
        assert_eq!(loop_time_s("nothing"), None);
    }

    #[test]
    fn the_bulk_measure_matches_a_cubic_lattice() {
        // A simple cubic lattice of touching spheres (φ = π/6) 6 layers deep
        // in a 10 × 10 periodic box, surface at 6d; margins of one diameter
        // leave the slab [d, 5d], 4 whole lattice periods: φ = π/6 exactly.
        let d = 1e-5;
        let mut bed = FinalBed { ids: Vec::new(), centres_m: Vec::new(), radii_m: Vec::new() };
        for k in 0..6 {
            for j in 0..10 {
                for i in 0..10 {
                    bed.ids.push(bed.ids.len() as u32);
                    // x shifted by a whole box: wrapped back.
                    bed.centres_m.push([(i as f64 + 0.5) * d + if k == 0 { 10.0 * d } else { 0.0 }, (j as f64 + 0.5) * d, (k as f64 + 0.5) * d]);
                    bed.radii_m.push(0.5 * d);
                }
            }
        }
        let phi = bulk_solid_fraction(&bed, 10.0 * d, 10.0 * d, d, 1.0).unwrap();
        assert!((phi - std::f64::consts::PI / 6.0).abs() < 1e-12, "{phi}");
    }
}
