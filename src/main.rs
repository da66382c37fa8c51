//! The `pbfsim` command line: parse, call the library, print.

use clap::{Parser, Subcommand};
use pbfsim::pipeline::{self, Error, Mode, Progress, Scene, Store};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `println!` for the CLI's output that stops the process quietly, with the
/// shell's exit status for SIGPIPE (141), when the reader has closed stdout
/// (`pbfsim validate | head`); `println!` would panic there.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let written = writeln!(std::io::stdout().lock(), $($arg)*);
        exit_if_stdout_closed(written);
    }};
}

/// `print!` with the same handling of a closed stdout as [`out!`].
macro_rules! out_raw {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let written = write!(std::io::stdout().lock(), $($arg)*);
        exit_if_stdout_closed(written);
    }};
}

/// Ends the process when a write to stdout failed: 141 when the pipe was
/// closed by its reader, 1 for any other failure (a full disk behind a redirect).
fn exit_if_stdout_closed(written: std::io::Result<()>) {
    match written {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(141),
        Err(e) => {
            eprintln!("error: writing to stdout: {e}");
            std::process::exit(1)
        }
    }
}

const EXAMPLES: &str = "\
Examples:
  pbfsim run stages/example.toml            run the default scene, reusing cached stages
  pbfsim run stages/example.toml --json     one JSON object per stage on stdout
  pbfsim status stages/example.toml         what would rerun, and why
  pbfsim show pack                          the artifacts of the last pack run
  pbfsim show particles --json              every row of an artifact as JSON lines
  pbfsim defaults pack                      the effective default parameters of a stage
  pbfsim verify                             re-hash the store; --repair removes what cannot be trusted
  pbfsim gc                                 delete artifacts no run record references

Exit codes:
  0    success
  1    a run failed in its physics (blow-up, non-finite result; the message names particle, time, cause),
       or `pbfsim verify` found problems in the store
  2    bad input: scene file, parameter, material or command line (the message names file, key, value, allowed range)
  3    internal or environment error: artifact store I/O, Parquet, artifact schema, encoding output
  130  interrupted (Ctrl-C): the run stopped at a clean point; finished stages are kept, a stage that
       checkpoints (pack, heat) saved its state and a rerun resumes it";

#[derive(Parser)]
#[command(name = "pbfsim", version, about = "Deterministic particle-scale simulation of polymer powder bed fusion", after_help = EXAMPLES)]
struct Cli {
    /// Log level for diagnostics on stderr (error, warn, info, debug).
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct StoreArg {
    /// Artifact store directory.
    #[arg(long, default_value = "results/cache")]
    store: PathBuf,
}

#[derive(Subcommand)]
enum ExportCmd {
    /// ParaView: a `.vtp` per frame of a heat run and a `.pvd` time collection.
    #[command(after_help = "Examples:\n  pbfsim export vtk stages/example.toml --out results/vtk\n  pbfsim export vtk thermal_frames --out results/vtk\n  pbfsim export vtk 3f9a2c --out results/vtk")]
    Vtk {
        /// A scene file (its last heat run), `heat` or `thermal_frames` (the store's last heat run), or a thermal_frames hash (prefix).
        what: String,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        store: StoreArg,
    },
    /// PNG pictures of a heat run: top view and cut along the scan line, coloured by temperature and melt fraction.
    #[command(after_help = "Examples:\n  pbfsim export png stages/example.toml --out results/figures/bed\n  pbfsim export png heat --frame 3 --out results/figures/bed")]
    Png {
        /// A scene file (its last heat run), `heat` or `thermal_frames` (the store's last heat run), or a thermal_frames hash (prefix).
        what: String,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// One frame's temperature and melt fraction (default: peak temperature and largest melt fraction over the run).
        #[arg(long)]
        frame: Option<u32>,
        #[command(flatten)]
        store: StoreArg,
    },
}

#[derive(Subcommand)]
enum Command {
    /// Run the stages a scene needs, in graph order, skipping cache hits.
    #[command(after_help = "Example:\n  pbfsim run stages/example.toml --threads 2")]
    Run {
        scene: PathBuf,
        #[command(flatten)]
        store: StoreArg,
        /// Worker threads (results do not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// One JSON object per stage: {stage, key, status, reason, outputs}.
        #[arg(long)]
        json: bool,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
        /// Wall time between two checkpoints of a long stage (s); a killed
        /// run continues from the last one. Never part of a key or a result.
        #[arg(long, default_value_t = pipeline::checkpoint::DEFAULT_INTERVAL_S)]
        checkpoint_interval_s: f64,
    },
    /// Say which stages of a scene are fresh or stale, and why, without running.
    #[command(after_help = "Example:\n  pbfsim status stages/example.toml")]
    Status {
        scene: PathBuf,
        #[command(flatten)]
        store: StoreArg,
        #[arg(long)]
        json: bool,
        /// Also print each stage's effective parameters (SI, defaults filled in).
        #[arg(long)]
        params: bool,
    },
    /// Show an artifact (by hash or unique hash prefix), a slot, or a stage's outputs.
    #[command(after_help = "Examples:\n  pbfsim show pack\n  pbfsim show particles --json | head\n  pbfsim show 3f9a2c")]
    Show {
        what: String,
        #[command(flatten)]
        store: StoreArg,
        /// The scene whose last run to show (default: the store's latest run of the stage).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Every row as one JSON object per line.
        #[arg(long)]
        json: bool,
        /// Rows to print in the text view.
        #[arg(long, default_value_t = 10)]
        rows: usize,
    },
    /// Re-hash every artifact and record; report missing artifacts, bad
    /// records, orphans and temporary files left by a kill. Exit 1 if unsound.
    #[command(after_help = "Examples:\n  pbfsim verify\n  pbfsim verify --repair   # remove what cannot be trusted; the next run rebuilds it")]
    Verify {
        #[command(flatten)]
        store: StoreArg,
        /// Remove corrupt artifacts, bad records and heads, and dead temporary files.
        #[arg(long)]
        repair: bool,
        /// The report as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Delete artifacts that no run record references.
    Gc {
        #[command(flatten)]
        store: StoreArg,
    },
    /// Import a bed (CSV or LIGGGHTS dump) into the store as `particles` and `domain`.
    /// In a pipeline, name the `import` stage in a scene instead (see `pbfsim defaults import`).
    #[command(after_help = "Examples:\n  pbfsim import bed.csv --format csv --box-x-mm 1 --box-y-mm 1\n  pbfsim import post/dump.liggghts --format liggghts_dump --contact-youngs-modulus-gpa 0.002")]
    Import {
        file: PathBuf,
        /// csv or liggghts_dump.
        #[arg(long, default_value = "csv")]
        format: String,
        /// Periodic box along x, in mm (csv only).
        #[arg(long = "box-x-mm")]
        box_x_mm: Option<f64>,
        /// Periodic box along y, in mm (csv only).
        #[arg(long = "box-y-mm")]
        box_y_mm: Option<f64>,
        /// Metres per length unit of a dump.
        #[arg(long = "length-scale", default_value_t = 1.0)]
        length_scale: f64,
        /// Young's modulus (GPa) under which the bed's overlaps were produced,
        /// e.g. the softened modulus of the DEM run; required (a bare import has no material).
        #[arg(long = "contact-youngs-modulus-gpa")]
        contact_youngs_modulus_gpa: Option<f64>,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Quick optics look-ups, printed as JSON.
    #[command(subcommand)]
    Optics(OpticsCmd),
    /// Monte Carlo look-ups with the absorb stage's tracer, printed as JSON.
    #[command(subcommand)]
    Absorb(AbsorbCmd),
    /// Heat look-ups with the heat stage's kernels, printed as JSON lines.
    #[command(subcommand)]
    Heat(HeatCmd),
    /// Export a run for other tools.
    #[command(subcommand)]
    Export(ExportCmd),
    /// Viscous sintering look-ups with the heat stage's neck code, printed as JSON.
    #[command(subcommand)]
    Sinter(SinterCmd),
    /// Benchmarks: speed and memory tables under results/bench and results/BENCH.md.
    Bench {
        /// Output directory of the tables.
        #[arg(long, default_value = "results/bench")]
        out: PathBuf,
        #[command(flatten)]
        store: StoreArg,
        /// Smaller cases, for a smoke run.
        #[arg(long)]
        quick: bool,
        /// Run only these suites (pack, mie, absorb, heat, cost, scaling; repeatable); their
        /// sections of BENCH.md are replaced, the others kept.
        #[arg(long)]
        suite: Vec<String>,
        /// Internal: run one case (JSON) in this process and print its measurement.
        #[arg(long, hide = true)]
        case: Option<String>,
    },
    /// Print the artifact schemas as Markdown (the README's schema section).
    Schemas,
    /// Rebuild the tables, figures and VALIDATION.md of the validation study.
    #[command(after_help = "Examples:\n  pbfsim validate --out results\n  pbfsim validate --out results --quick\n  pbfsim validate --out /tmp/track --only track,cost_heat")]
    Validate {
        /// Output directory (figures/, tables/, VALIDATION.md).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        #[command(flatten)]
        store: StoreArg,
        /// Smaller particle counts and ray numbers (about 1-2 minutes).
        #[arg(long)]
        quick: bool,
        /// Run only these sections (comma-separated module names without
        /// `study_`, e.g. `track,cost_dem`); VALIDATION.md then covers them alone.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
    /// A parameter sweep: a grid (or zip) of scenes over a base scene, run
    /// locally over the shared store, or emitted as a Snakemake workflow.
    #[command(after_help = "Examples:\n  pbfsim sweep stages/sweeps/power_speed.toml --list\n  pbfsim sweep stages/sweeps/power_speed.toml --list --write results/sweeps/power_speed/points\n  pbfsim sweep stages/sweeps/power_speed.toml --jobs 2 --out results/sweeps/power_speed\n  pbfsim sweep stages/sweeps/power_speed.toml --emit snakemake --out results/sweeps/power_speed_smk\n  pbfsim sweep stages/sweeps/power_speed.toml --collect --out results/sweeps/power_speed\n  pbfsim sweep stages/sweeps/process_window.toml --jobs 2 --figure max_melt_width_m")]
    Sweep {
        sweep: PathBuf,
        #[command(flatten)]
        store: StoreArg,
        /// Points run at the same time (worker threads); results do not depend on it.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Print each point's overrides and run nothing.
        #[arg(long)]
        list: bool,
        /// With --list: write each point as a standalone scene file in this directory.
        #[arg(long)]
        write: Option<PathBuf>,
        /// Emit a workflow instead of running: `snakemake`.
        #[arg(long)]
        emit: Option<String>,
        /// Build sweep_results from the store without running (every point must be complete).
        #[arg(long)]
        collect: bool,
        /// Also draw the process-window figure of this metric (a sweep_results
        /// column, e.g. max_melt_depth_m; comma-separated or repeated), beside
        /// sweep_results; needs a grid of exactly 2 numeric axes.
        #[arg(long, value_delimiter = ',')]
        figure: Vec<String>,
        /// Output directory: sweep_results.csv/.parquet, or the emitted workflow
        /// (default: results/sweeps/<sweep name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Print a stage's default parameters as scene TOML (SI keys).
    #[command(after_help = "Example:\n  pbfsim defaults pack > stages/defaults/pack.toml")]
    Defaults { stage: String },
}

#[derive(Subcommand)]
enum OpticsCmd {
    /// Mie efficiencies of a homogeneous sphere: {q_ext, q_sca, q_abs, g}.
    #[command(after_help = "Example (Bohren & Huffman's sample sphere):\n  pbfsim optics mie --n 1.55 --k 0 --x 5.21286")]
    Mie {
        /// Real part of the refractive index.
        #[arg(long)]
        n: f64,
        /// Imaginary part κ ≥ 0 (pbfsim writes m = n + iκ for an absorbing medium).
        #[arg(long, default_value_t = 0.0)]
        k: f64,
        /// Size parameter x = 2πa/λ.
        #[arg(long)]
        x: f64,
    },
    /// Fresnel reflectances at one incidence angle, entering (air → n + iκ) and leaving.
    #[command(after_help = "Example:\n  pbfsim optics fresnel --n 1.5 --angle-deg 45")]
    Fresnel {
        #[arg(long)]
        n: f64,
        #[arg(long, default_value_t = 0.0)]
        k: f64,
        /// Angle of incidence in degrees, in [0, 90].
        #[arg(long = "angle-deg")]
        angle_deg: f64,
    },
}

#[derive(Subcommand)]
enum AbsorbCmd {
    /// Trace rays spread uniformly over the projected disk of one isolated
    /// sphere of unit radius (no scattering, unpolarised Fresnel at every
    /// interface): {q_abs, q_abs_std_err, reflected, transmitted, capped, roulette_balance, rays}.
    /// Its reference is the depolarised geometric-optics quadrature.
    #[command(after_help = "Example:\n  pbfsim absorb sphere --n 1.5 --alpha-radius 1 --rays 100000 --seed 1")]
    Sphere {
        /// Real refractive index of the sphere.
        #[arg(long)]
        n: f64,
        /// Optical radius αa (absorption coefficient times radius).
        #[arg(long = "alpha-radius")]
        alpha_radius: f64,
        #[arg(long, default_value_t = 100_000)]
        rays: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(Subcommand)]
enum HeatCmd {
    /// Two spheres joined by one contact (contact conduction only, no losses,
    /// no phase change): one {time_s, t1_k, t2_k} per output time.
    #[command(after_help = "Example:\n  pbfsim heat pair --radius-um 25 --radius2-um 25 --contact-radius-um 2 --t1-k 480 --t2-k 443.15 --t-end-s 0.5 --dt-out-s 0.1")]
    Pair {
        #[arg(long = "radius-um")]
        radius_um: f64,
        #[arg(long = "radius2-um")]
        radius2_um: f64,
        #[arg(long = "contact-radius-um")]
        contact_radius_um: f64,
        #[arg(long = "t1-k")]
        t1_k: f64,
        #[arg(long = "t2-k")]
        t2_k: f64,
        #[arg(long = "t-end-s")]
        t_end_s: f64,
        #[arg(long = "dt-out-s")]
        dt_out_s: f64,
        /// explicit, implicit (backward Euler) or crank-nicolson.
        #[arg(long, default_value = "explicit")]
        integrator: String,
        /// Fixed time step; automatic when absent.
        #[arg(long = "time-step-s")]
        time_step_s: Option<f64>,
        /// Material file (thermal data).
        #[arg(long, default_value = "data/materials/pa12.toml")]
        material: PathBuf,
    },
}

fn heat_cmd(cmd: HeatCmd) -> Result<(), Error> {
    use pbfsim::thermal::{Scheme, pair};
    match cmd {
        HeatCmd::Pair { radius_um, radius2_um, contact_radius_um, t1_k, t2_k, t_end_s, dt_out_s, integrator, time_step_s, material } => {
            let scheme = match integrator.as_str() {
                "explicit" => Scheme::Explicit,
                "implicit" | "backward-euler" => Scheme::BackwardEuler,
                "crank-nicolson" => Scheme::CrankNicolson,
                other => return Err(Error::Usage(format!("--integrator {other}: use explicit, implicit or crank-nicolson"))),
            };
            let p = pair::PairParams {
                radius_1_m: radius_um / 1e6,
                radius_2_m: radius2_um / 1e6,
                contact_radius_m: contact_radius_um / 1e6,
                t1_k,
                t2_k,
                end_time_s: t_end_s,
                output_interval_s: dt_out_s,
                scheme,
                time_step_s,
                law: pbfsim::thermal::ConductanceLaw::BatchelorOBrien,
            };
            let m = pbfsim::stages::heat::pair_material(&material)?;
            for s in pair::run_pair(&m, &p).map_err(|e| Error::Usage(e.to_string()))? {
                out!("{}", serde_json::to_string(&s).map_err(|e| Error::Usage(e.to_string()))?);
            }
        }
    }
    Ok(())
}

#[derive(Subcommand)]
enum SinterCmd {
    /// Neck growth of two equal spheres from a point contact (Pokluda et al. 1997):
    /// one JSON object per output time {time_s, neck_radius_m, x_over_r, theta_rad, volume_rel_error}.
    /// Without --viscosity-pa-s: the calibrated PA12 hot-stage model of
    /// data/materials/pa12_hot_stage_fit.toml; with it: that constant viscosity.
    #[command(after_help = "Examples:\n  pbfsim sinter doublet --radius-um 28.85 --t-end-s 15 --dt-out-s 0.5\n  pbfsim sinter doublet --radius-um 30 --viscosity-pa-s 2000 --t-end-s 10 --dt-out-s 1")]
    Doublet {
        /// Initial radius of each sphere, in µm.
        #[arg(long = "radius-um", allow_negative_numbers = true)]
        radius_um: f64,
        /// Constant melt viscosity, in Pa s.
        #[arg(long = "viscosity-pa-s", allow_negative_numbers = true)]
        viscosity_pa_s: Option<f64>,
        /// Surface tension, in N/m (default: the calibration's).
        #[arg(long = "surface-tension-n-per-m", allow_negative_numbers = true)]
        surface_tension_n_per_m: Option<f64>,
        /// End time, in s.
        #[arg(long = "t-end-s", allow_negative_numbers = true)]
        t_end_s: f64,
        /// Output interval, in s.
        #[arg(long = "dt-out-s", allow_negative_numbers = true)]
        dt_out_s: f64,
    },
    /// Recalibrate the hot-stage viscosity model on doublet set B and print the
    /// fitted values and the RMS of x/R on sets A and B (JSON).
    Fit,
}

fn sinter_cmd(cmd: SinterCmd) -> Result<(), Error> {
    use pbfsim::sinter::doublet;
    let usage = |e: pbfsim::sinter::SinterError| Error::Usage(e.to_string());
    match cmd {
        SinterCmd::Doublet { radius_um, viscosity_pa_s, surface_tension_n_per_m, t_end_s, dt_out_s } => {
            let req = doublet::DoubletRequest { radius_um, viscosity_pa_s, surface_tension_n_per_m, t_end_s, dt_out_s };
            for p in doublet::lookup(&req).map_err(usage)? {
                out!("{}", serde_json::to_string(&p).map_err(|e| Error::Usage(e.to_string()))?);
            }
        }
        SinterCmd::Fit => {
            let fit = doublet::fit_committed().map_err(usage)?;
            out!("{}", serde_json::to_string_pretty(&fit).map_err(|e| Error::Usage(e.to_string()))?);
        }
    }
    Ok(())
}

fn absorb_cmd(cmd: AbsorbCmd) -> Result<(), Error> {
    match cmd {
        AbsorbCmd::Sphere { n, alpha_radius, rays, seed } => {
            let t = pbfsim::raytrace::trace_single_sphere(n, alpha_radius, rays, seed).map_err(|e| Error::Usage(e.to_string()))?;
            out!("{}", serde_json::to_value(t).map_err(|e| Error::Internal(e.to_string()))?);
        }
    }
    Ok(())
}

fn optics_cmd(cmd: OpticsCmd) -> Result<(), Error> {
    use pbfsim::optics::{Complex, fresnel, mie};
    let bad = |e: pbfsim::optics::OpticsError| Error::Usage(e.to_string());
    let json = match cmd {
        OpticsCmd::Mie { n, k, x } => serde_json::to_value(mie::mie(Complex::new(n, k), x).map_err(bad)?),
        OpticsCmd::Fresnel { n, k, angle_deg } => {
            if !(0.0..=90.0).contains(&angle_deg) || !(n.is_finite() && n > 0.0) || !(k.is_finite() && k >= 0.0) {
                return Err(Error::Usage(format!(
                    "--angle-deg {angle_deg} must lie in [0, 90], --n {n} must be > 0 and --k {k} must be >= 0"
                )));
            }
            let m = Complex::new(n, k);
            let c = libm::cos(angle_deg.to_radians());
            let (i, o) = (fresnel::reflectance_complex_in(m, c), fresnel::reflectance_complex_out(m, c));
            Ok(serde_json::json!({
                "angle_deg": angle_deg,
                "r_s_in": i.r_s, "r_p_in": i.r_p, "r_in": i.unpolarized(),
                "r_s_out": o.r_s, "r_p_out": o.r_p, "r_out": o.unpolarized(),
                "critical_angle_deg": fresnel::critical_angle_rad(n, 1.0).map(f64::to_degrees),
            }))
        }
    };
    out!("{}", json.map_err(|e| Error::Internal(e.to_string()))?);
    Ok(())
}

/// The system allocator, counting live heap bytes for the memory
/// benchmarks ([`pbfsim::heap`]); off unless this process is a benchmark child.
#[global_allocator]
static ALLOCATOR: pbfsim::heap::Counting = pbfsim::heap::Counting;

fn main() -> ExitCode {
    // A benchmark child (`bench --case`) counts its heap from here on, before
    // anything it will free later is allocated.
    if std::env::args_os().any(|a| a == "--case") {
        pbfsim::heap::enable();
    }
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_new(&cli.log).unwrap_or_else(|_| "warn".into());
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).init();
    install_interrupt_handler();
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// Ctrl-C once: a stage that checkpoints (pack, heat) saves its state at its
/// next clean point and stops; another stage finishes and is stored; then
/// the run stops with exit code 130 saying what was kept (and that a rerun
/// resumes the checkpointed stage). Twice: stop at once, exit 130; nothing of
/// the unfinished stage is served later (no record is written before its
/// artifacts), and `pbfsim verify --repair` removes any temporary file.
fn install_interrupt_handler() {
    let result = ctrlc::set_handler(|| {
        if pipeline::interrupt::requested() {
            eprintln!("\ninterrupted again: stopping now; the unfinished stage is not stored");
            std::process::exit(pipeline::interrupt::EXIT_CODE);
        }
        pipeline::interrupt::request();
        eprintln!(
            "\ninterrupt: stopping at the next clean point (pack and heat save a checkpoint there; other stages finish and are kept). Ctrl-C again to stop now"
        );
    });
    if let Err(e) = result {
        tracing::warn!("cannot catch Ctrl-C: {e}");
    }
}

fn dispatch(cmd: Command) -> Result<(), Error> {
    let registry = pbfsim::stages::registry();
    match cmd {
        Command::Run { scene, store, threads, json, quiet, checkpoint_interval_s } => {
            if !(checkpoint_interval_s >= 0.0 && checkpoint_interval_s.is_finite()) {
                return Err(Error::Usage(format!("--checkpoint-interval-s {checkpoint_interval_s}: must be a finite number of seconds >= 0")));
            }
            if let Some(n) = threads {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n.max(1))
                    .build_global()
                    .map_err(|e| Error::Usage(format!("--threads {n}: {e}")))?;
            }
            let scene = Scene::load(&scene, &registry)?;
            let store = Store::open(store.store);
            let options = pipeline::RunOptions { checkpoint: pipeline::checkpoint::Cadence::every_seconds(checkpoint_interval_s) };
            let outcomes = pipeline::run_scene_with(&scene, &store, Mode::Run, &Progress::new(quiet || json), &options)?;
            print_outcomes(&outcomes, json);
            if !json {
                print_heat_summary(&outcomes);
                print_analyze_summary(&outcomes);
            }
        }
        Command::Status { scene, store, json, params } => {
            let scene = Scene::load(&scene, &registry)?;
            let outcomes = pipeline::run_scene(&scene, &Store::open(store.store), Mode::Status, &Progress::hidden())?;
            print_outcomes(&outcomes, json);
            if params {
                for p in &scene.plan {
                    let pretty = serde_json::to_string_pretty(&p.config.effective()).unwrap_or_default();
                    out!("[{}] effective parameters (SI):\n{pretty}", p.stage.name());
                }
            }
        }
        Command::Show { what, store, scene, json, rows } => show(&Store::open(store.store), &what, scene.as_deref(), json, rows, &registry)?,
        Command::Verify { store, repair, json } => {
            let store = Store::open(store.store);
            let report = pipeline::verify::verify(&store, repair)?;
            if json {
                out!("{}", serde_json::to_string(&report).map_err(|e| Error::Usage(e.to_string()))?);
            } else {
                for f in &report.findings {
                    out!("{} {f}", if f.is_error() { "BAD " } else { "note" });
                }
                for p in &report.removed {
                    out!("removed {}", p.display());
                }
                let errors = report.errors().count();
                let checkpoints = if report.checkpoints > 0 { format!(", {} checkpoint(s)", report.checkpoints) } else { String::new() };
                out!(
                    "verified {} artifact(s), {} record(s), {} head(s){checkpoints}: {}",
                    report.objects,
                    report.records,
                    report.heads,
                    if errors == 0 { "sound".to_string() } else { format!("{errors} problem(s)") }
                );
            }
            // After a repair, what it could not remove still counts.
            let remaining = if repair { pipeline::verify::verify(&store, false)? } else { report };
            if !remaining.is_clean() {
                return Err(Error::Unsound(remaining.errors().count()));
            }
        }
        Command::Gc { store } => {
            let removed = Store::open(store.store).gc()?;
            out!("removed {} unreferenced artifact(s)", removed.len());
        }
        Command::Import { file, format, box_x_mm, box_y_mm, length_scale, contact_youngs_modulus_gpa, store } => {
            let lengths = pbfsim::stages::import::CliBox { box_x_mm, box_y_mm, length_scale, contact_youngs_modulus_gpa };
            let (text, virtual_scene) = pbfsim::stages::import::cli_scene(&file, &format, &lengths);
            let scene = Scene::parse(&text, &virtual_scene, &registry)?;
            let outcomes = pipeline::run_scene(&scene, &Store::open(store.store), Mode::Run, &Progress::hidden())?;
            print_outcomes(&outcomes, true);
        }
        Command::Optics(cmd) => optics_cmd(cmd)?,
        Command::Absorb(cmd) => absorb_cmd(cmd)?,
        Command::Heat(cmd) => heat_cmd(cmd)?,
        Command::Export(ExportCmd::Vtk { what, out, store }) => {
            let store = Store::open(store.store);
            let vtk = |e: pbfsim::analysis::vtk::VtkError| Error::Usage(format!("export vtk: {e}"));
            let rec = pbfsim::analysis::vtk::heat_record(&store, &what).map_err(vtk)?;
            let e = pbfsim::analysis::vtk::export_record(&store, &rec, &out).map_err(vtk)?;
            out!("wrote {} frame(s) of {} particles; open {} in ParaView", e.frames.len(), e.points, e.collection.display());
        }
        Command::Sinter(cmd) => sinter_cmd(cmd)?,
        Command::Export(ExportCmd::Png { what, out, frame, store }) => {
            let store = Store::open(store.store);
            let rec = pbfsim::analysis::vtk::heat_record(&store, &what).map_err(|e| Error::Usage(format!("export png: {e}")))?;
            let files = pbfsim::analysis::render::export_record(&store, &rec, &out, frame).map_err(|e| Error::Usage(format!("export png: {e}")))?;
            for f in files {
                out!("wrote {}", f.display());
            }
        }
        Command::Bench { out, store, quick, suite, case } => match case {
            Some(json) => {
                let c: pbfsim::bench::Case = serde_json::from_str(&json).map_err(|e| Error::Usage(e.to_string()))?;
                let m = pbfsim::bench::run_case(&c, &store.store)?;
                out!("{}", serde_json::to_string(&m).map_err(|e| Error::Internal(e.to_string()))?);
            }
            None => {
                let exe = std::env::current_exe().map_err(|e| Error::Internal(e.to_string()))?;
                let opts = pbfsim::bench::BenchOptions { out, store: store.store, quick, exe, suites: suite };
                out_raw!("{}", pbfsim::bench::run_all(&opts)?);
            }
        },
        Command::Validate { out, store, quick, only } => {
            let scale = if quick { pbfsim::analysis::validate::Scale::Quick } else { pbfsim::analysis::validate::Scale::Full };
            let only = (!only.is_empty()).then_some(only);
            let summary = pbfsim::analysis::validate::run_only(&out, &Store::open(store.store), std::path::Path::new("stages/validate"), scale, only.as_deref())
                .map_err(|e| match e {
                    pbfsim::analysis::validate::Error::Pipeline(p) => p,
                    other => Error::Internal(format!("validate: {other}")),
                })?;
            let failed = summary.failed();
            out!(
                "validate ({}): {} files in {}, {} scenes ({} stage runs, {} cache hits), {}/{} checks pass",
                summary.scale.name(),
                summary.files.len(),
                out.display(),
                summary.scenes,
                summary.stages_ran,
                summary.stages_hit,
                summary.checks.len() - failed.len(),
                summary.checks.len()
            );
            for c in failed {
                out!("  FAIL {} {}: {} (tolerance {})", c.id, c.what, c.measured, c.tolerance);
            }
        }
        Command::Sweep { sweep, store, jobs, list, write, emit, collect, figure, out, quiet } => {
            let args = SweepArgs { store: store.store, jobs, list, write, emit, collect, figure, out, quiet };
            sweep_cmd(&sweep, args, &registry)?
        }
        Command::Schemas => out_raw!("{}", pbfsim::stages::schemas_markdown()),
        Command::Defaults { stage } => {
            let s = registry.iter().find(|s| s.name() == stage).ok_or_else(|| {
                Error::Usage(format!("unknown stage `{stage}`; known: {}", names(&registry)))
            })?;
            out_raw!("{}", pbfsim::stages::defaults_toml(*s));
        }
    }
    Ok(())
}

struct SweepArgs {
    store: PathBuf,
    jobs: usize,
    list: bool,
    write: Option<PathBuf>,
    emit: Option<String>,
    collect: bool,
    figure: Vec<String>,
    out: Option<PathBuf>,
    quiet: bool,
}

fn sweep_cmd(file: &Path, a: SweepArgs, registry: &[&'static dyn pipeline::DynStage]) -> Result<(), Error> {
    use pbfsim::pipeline::sweep;
    let s = sweep::Sweep::load(file, registry)?;
    // Figures asked for here are checked before anything runs.
    let mut figures = s.figures.clone();
    for m in &a.figure {
        s.check_figure(m).map_err(|e| Error::Usage(format!("sweep {}: --figure {m}: {e}", file.display())))?;
        if !figures.contains(m) {
            figures.push(m.clone());
        }
    }
    let stem = file.file_stem().map(|x| x.to_string_lossy().into_owned()).unwrap_or_else(|| "sweep".into());
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("results/sweeps").join(&stem));
    let store = Store::open(&a.store);
    if a.list {
        for p in &s.points {
            out!("point {}: {}", p.index, sweep::describe(&p.overrides));
        }
        if let Some(dir) = &a.write {
            let files = s.write_points(dir)?;
            out!("wrote {} point scene(s) to {}; run one with `pbfsim run {}`", files.len(), dir.display(), files[0].display());
        }
        return Ok(());
    }
    if let Some(engine) = &a.emit {
        if engine != "snakemake" {
            return Err(Error::Usage(format!("--emit {engine}: the only workflow engine is `snakemake`")));
        }
        let exe = std::env::current_exe().map_err(|e| Error::Internal(e.to_string()))?;
        let e = sweep::emit_snakemake(&s, &sweep::EmitOptions { out: &out, store: &a.store, exe: &exe, registry, extra_figures: &a.figure })?;
        out!(
            "wrote {} ({} point job(s), {} shared upstream job(s)) and {}; run: snakemake -s {} --cores 2",
            e.snakefile.display(),
            e.point_jobs,
            e.upstream_jobs,
            e.config.display(),
            e.snakefile.display()
        );
        return Ok(());
    }
    if !a.collect {
        let started = std::time::Instant::now();
        let bar = Progress::new(a.quiet).bar(s.points.len() as u64, "sweep");
        let done = |r: &sweep::PointRun| {
            let ran: Vec<&str> = r.outcomes.iter().filter(|o| o.status == pipeline::Status::Ran).map(|o| o.stage.as_str()).collect();
            let what = if ran.is_empty() { "all cached".to_string() } else { format!("ran {}", ran.join(", ")) };
            bar.println(format!("point {}: {} ({what})", r.index, sweep::describe(&s.points[r.index].overrides)));
            bar.inc(1);
        };
        let runs = sweep::run_local(&s, &store, a.jobs, &done)?;
        bar.finish_and_clear();
        let c = sweep::RunCounts::of(&runs);
        let total = c.ran + c.hit;
        out!(
            "sweep: {} point(s), {} stage run(s) of {} executed, {} served by the cache ({:.0}% saved), {:.1} s",
            runs.len(),
            c.ran,
            total,
            c.hit,
            if total == 0 { 0.0 } else { 100.0 * c.hit as f64 / total as f64 },
            started.elapsed().as_secs_f64()
        );
    }
    let batch = sweep::collect(&s, &store)?;
    let w = sweep::write_results(&s, &batch, &store, &out, &figures)?;
    out!("sweep_results: {} row(s), {} in the store; {} and {}", batch.num_rows(), w.hash, w.csv.display(), w.parquet.display());
    for f in &w.figures {
        out!("process-window figure: {}", f.display());
    }
    Ok(())
}

fn names(registry: &[&'static dyn pipeline::DynStage]) -> String {
    registry.iter().map(|s| s.name()).collect::<Vec<_>>().join(", ")
}

fn print_outcomes(outcomes: &[pipeline::Outcome], json: bool) {
    for o in outcomes {
        if json {
            out!("{}", serde_json::to_string(o).unwrap_or_default());
        } else {
            let status = match o.status {
                pipeline::Status::Hit => "hit",
                pipeline::Status::Ran => "ran",
                pipeline::Status::Fresh => "fresh",
                pipeline::Status::Stale => "stale",
            };
            out!("{}: {status}, {}", o.stage, o.reason);
        }
    }
}

/// A few lines on what the heat stage found, from its report.
fn print_heat_summary(outcomes: &[pipeline::Outcome]) {
    let Some(o) = outcomes.iter().find(|o| o.stage == "heat" && !o.report.is_empty()) else { return };
    let f = |k: &str| o.report.get(k).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN);
    let u = |k: &str| o.report.get(k).and_then(serde_json::Value::as_u64).unwrap_or(0);
    out!(
        "heat: peak temperature {:.1} K ({:.1} °C); {} of {} particles molten at the end ({} fully)",
        f("peak_temperature_k"),
        f("peak_temperature_k") - 273.15,
        u("molten_particles"),
        u("particles"),
        u("fully_molten_particles")
    );
    out!(
        "heat: laser energy {:.4e} J; ledger imbalance {:.3e} J ({:.2e} of the laser input); {} steps, {} links ({} contacts)",
        f("laser_energy_j"),
        f("ledger_imbalance_j"),
        f("ledger_imbalance_over_laser"),
        u("steps"),
        u("links"),
        u("contacts")
    );
    if o.report.contains_key("mechanics_updates") {
        println!(
            "heat: densification of the {} heated particles: solid fraction {:.4} -> {:.4}; mean displacement {:.3} µm, largest displacement {:.3} µm",
            u("heated_particles"),
            f("solid_fraction_initial"),
            f("solid_fraction_final"),
            f("mean_displacement_final_m") * 1e6,
            f("largest_displacement_m") * 1e6
        );
        println!(
            "heat: mechanics {} updates, {} sweeps ({} unconverged); largest residual {:.2e} m, largest neck-distance error {:.2e} m",
            u("mechanics_updates"),
            u("mechanics_sweeps"),
            u("mechanics_unconverged_updates"),
            f("mechanics_largest_residual_m"),
            f("mechanics_largest_neck_error_m")
        );
    }
}

/// The scene's headline numbers from the analyze stage's report, and where to look.
fn print_analyze_summary(outcomes: &[pipeline::Outcome]) {
    let Some(o) = outcomes.iter().find(|o| o.stage == "analyze" && !o.report.is_empty()) else { return };
    let f = |k: &str| o.report.get(k).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN);
    let u = |k: &str| o.report.get(k).and_then(serde_json::Value::as_u64).unwrap_or(0);
    out!(
        "analyze: peak {:.1} K ({:.1} °C); melt pool at most {:.1} µm deep, {:.1} µm wide, {:.1} µm long; molten volume at most {:.4e} m³",
        f("peak_temperature_k"),
        f("peak_temperature_k") - 273.15,
        f("max_melt_depth_m") * 1e6,
        f("max_melt_width_m") * 1e6,
        f("max_melt_length_m") * 1e6,
        f("max_molten_volume_m3")
    );
    out!(
        "analyze: {} particles melted, {} in the heat-affected zone; ledger imbalance {:.2e} of the laser input",
        u("particles_melted"),
        u("haz_particles"),
        f("ledger_imbalance_over_laser")
    );
    out!("analyze: more in `pbfsim show analyze_summary`, `pbfsim show melt_pool`, `pbfsim show track_profile`; ParaView: `pbfsim export vtk SCENE --out DIR`");
}

fn show(
    store: &Store,
    what: &str,
    scene: Option<&Path>,
    json: bool,
    rows: usize,
    registry: &[&'static dyn pipeline::DynStage],
) -> Result<(), Error> {
    let targets = pipeline::inspect::resolve(store, what, scene, registry)?;
    for (label, hash) in targets {
        let batch = pipeline::parquet_io::decode(store.get_object(&hash)?.into())?;
        if json {
            for r in 0..batch.num_rows() {
                out!("{}", serde_json::Value::Object(pipeline::table::row_json(&batch, r)));
            }
        } else {
            out!("== {label} ({hash})");
            out_raw!("{}", pipeline::table::render(&batch, rows));
        }
    }
    Ok(())
}
