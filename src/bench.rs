//! Benchmark harness. Speed and memory are measured here, never in tests.
//!
//! `pbfsim bench` runs every case in a child process of its own (so the peak
//! resident memory, `VmHWM`, belongs to that case alone) with
//! `RAYON_NUM_THREADS` set, collects one JSON measurement per case, and writes
//! CSV tables plus `BENCH.md` with ratios against a baseline measured in the
//! same run. Wall-clock time is used here and only here.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One benchmark case: a suite, a label and its arguments.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Case {
    pub suite: String,
    pub label: String,
    pub threads: usize,
    pub args: BTreeMap<String, f64>,
}

/// What a case measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Measurement {
    pub case: Case,
    /// Units of work done (particle-steps, ray segments, evaluations...).
    pub work: f64,
    pub work_unit: String,
    pub seconds: f64,
    pub peak_rss_bytes: u64,
    /// Further counts the case reports (e.g. intersection tests per segment).
    #[serde(default)]
    pub extra: BTreeMap<String, f64>,
}

impl Measurement {
    pub fn rate(&self) -> f64 {
        self.work / self.seconds
    }
}

/// Peak resident set size of this process (`VmHWM` in /proc/self/status), in
/// bytes; 0 where unavailable.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|kb| kb.parse::<u64>().ok()))
        })
        .map_or(0, |kb| kb * 1024)
}

/// Times `f`, which returns the work it did, and adds the extras it reports.
/// Where the heap is counted ([`crate::heap`], in a benchmark child), also
/// `work_peak_heap_bytes`: the highest live heap while `f` ran, less the heap
/// live when it began (the inputs it was handed), exact to the byte.
pub fn time<F: FnOnce() -> (f64, BTreeMap<String, f64>)>(case: Case, work_unit: &str, f: F) -> Measurement {
    crate::heap::reset_peak();
    let heap_before = crate::heap::live_bytes();
    let start = std::time::Instant::now();
    let (work, mut extra) = f();
    let seconds = start.elapsed().as_secs_f64();
    if crate::heap::enabled() {
        extra.insert(WORK_PEAK_HEAP.into(), crate::heap::peak_bytes().saturating_sub(heap_before) as f64);
    }
    Measurement { case, work, work_unit: work_unit.into(), seconds, peak_rss_bytes: peak_rss_bytes(), extra }
}

/// The extra of [`time`]: peak heap of the work over the heap live before it [bytes].
const WORK_PEAK_HEAP: &str = "work_peak_heap_bytes";

/// CSV of a suite's measurements with each rate's ratio to `baseline`'s.
pub fn csv(rows: &[Measurement], baseline: &Measurement) -> String {
    let mut arg_keys: Vec<String> = rows.iter().flat_map(|m| m.case.args.keys().cloned()).collect();
    arg_keys.sort();
    arg_keys.dedup();
    let mut extra_keys: Vec<String> = rows.iter().flat_map(|m| m.extra.keys().cloned()).collect();
    extra_keys.sort();
    extra_keys.dedup();
    let mut out = String::from("label,threads");
    for k in &arg_keys {
        out.push_str(&format!(",{k}"));
    }
    let unit = baseline.work_unit.replace(' ', "_");
    out.push_str(&format!(",{unit},seconds,{unit}_per_s,ratio_to_baseline,peak_rss_mib"));
    for k in &extra_keys {
        out.push_str(&format!(",{k}"));
    }
    out.push('\n');
    for m in rows {
        out.push_str(&format!("{},{}", m.case.label, m.case.threads));
        for k in &arg_keys {
            out.push_str(&format!(",{}", m.case.args.get(k).map(|v| v.to_string()).unwrap_or_default()));
        }
        out.push_str(&format!(
            ",{},{:.4},{:.4e},{:.3},{:.1}",
            m.work,
            m.seconds,
            m.rate(),
            m.rate() / baseline.rate(),
            m.peak_rss_bytes as f64 / (1024.0 * 1024.0)
        ));
        for k in &extra_keys {
            out.push_str(&format!(",{}", m.extra.get(k).map(|v| format!("{v:.4}")).unwrap_or_default()));
        }
        out.push('\n');
    }
    out
}

use crate::pipeline::{Error, Material, Mode, Progress, Scene, Store, run_scene};
use std::path::{Path, PathBuf};

/// Where `pbfsim bench` reads and writes.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Output directory of the CSV tables (`results/bench`); BENCH.md goes to its parent.
    pub out: PathBuf,
    /// Artifact store for the benchmark beds.
    pub store: PathBuf,
    /// Smaller cases, for a smoke run.
    pub quick: bool,
    /// The pbfsim executable, re-invoked once per case.
    pub exe: PathBuf,
    /// Suites to run; empty: all.
    pub suites: Vec<String>,
}

fn usage(e: impl std::fmt::Display) -> Error {
    Error::Usage(e.to_string())
}

const PA12: &str = "data/materials/pa12.toml";
const ABSORB_BED_SCENE: &str = "stages/bench/absorb_bed.toml";
/// The 5k-particle bed of the absorb benchmark (the same areal density on a
/// quarter of the area).
const ABSORB_BED_5K_SCENE: &str = "stages/bench/absorb_bed_5k.toml";
/// Particle counts of the absorb benchmark's beds, the baseline (20k) first
/// (issue 14 §3 asks for 5k, 20k and 100k). The 100k bed is the 20k bed
/// repeated 5 × 1 times along x ([`tiled_bed`]): a 100k deposition would take
/// most of an hour on the shared 2 cores, and the repeated bed has the same
/// local structure, so what changes is only the size of the working set.
const ABSORB_BED_PARTICLES: [u32; 3] = [20_000, 5_000, 100_000];

/// Label of the absorb case on the bed of `particles` particles.
fn absorb_label(particles: u32) -> String {
    format!("trace_{}k_bed", particles / 1000)
}

fn case(suite: &str, label: &str, threads: usize, args: &[(&str, f64)]) -> Case {
    Case {
        suite: suite.into(),
        label: label.into(),
        threads,
        args: args.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    }
}

/// Every case of the run, baselines first within each suite.
pub fn cases(quick: bool) -> Vec<Case> {
    let mut out = Vec::new();
    // A whole deposition, insertion to settled bed, as LIGGGHTS' reference run.
    for &n in if quick { &[1000.0, 2000.0][..] } else { &[5000.0, 20000.0][..] } {
        for t in [1, 2] {
            out.push(case("pack", &format!("deposit_{}k", n / 1000.0), t, &[("particles", n)]));
        }
    }
    // The same deposition in pbfsim and LIGGGHTS (`stages/bench/pack_liggghts.toml`):
    // equal steps at 1 thread / 1 rank and 2 threads / 2 ranks, then pbfsim
    // to a settled bed. A quick run cuts the steps (φ is then not settled).
    let steps: &[(&str, f64)] = if quick { &[("steps", 2000.0)] } else { &[] };
    for t in [1, 2] {
        out.push(case("pack", LIG_PBFSIM, t, steps));
        out.push(case("pack", LIG_LIGGGHTS, t, steps));
    }
    if !quick {
        out.push(case("pack", LIG_PBFSIM_SETTLED, 2, &[]));
    }
    for &x in &crate::optics::mie::BENCH_SIZE_PARAMETERS {
        out.push(case("mie", &format!("x_{x}"), 1, &[("x", x), ("seconds", if quick { 0.05 } else { 0.3 })]));
    }
    let rays = if quick { 20_000.0 } else { 1_000_000.0 };
    for n in ABSORB_BED_PARTICLES {
        for t in [1, 2] {
            out.push(case("absorb", &absorb_label(n), t, &[("rays", rays), ("particles", n as f64)]));
        }
    }
    out.extend(heat_cases(quick));
    out.extend(cost_cases());
    out.extend(scaling_cases(quick));
    out.push(case("endtoend", "default_scene", 2, &[]));
    if !quick {
        out.push(case("endtoend", "cold_build", 2, &[]));
    }
    out
}

/// The heat suite: the default scene's heat stage (explicit) at 1 and 2
/// threads, its implicit (backward Euler) twin, the faer factorisation and
/// solve on the implicit matrix, and the memory cases. The baseline (first)
/// is the explicit stage at 1 thread.
pub fn heat_cases(quick: bool) -> Vec<Case> {
    let mut out = Vec::new();
    for t in [1, 2] {
        out.push(case("heat", "default_scene_explicit", t, &[("implicit", 0.0)]));
    }
    out.push(case("heat", "default_scene_implicit", 1, &[("implicit", 1.0)]));
    out.push(case("heat", "faer_factorise_solve", 1, &[("seconds", if quick { 0.2 } else { 1.0 })]));
    // Memory per particle: peak RSS of a child minus that of a baseline child
    // which loads the same inputs and stops before the work.
    out.push(case("heat", "memory_baseline_empty", 1, &[]));
    out.push(case("heat", "memory_baseline_inputs", 1, &[]));
    let n_mem = if quick { 2000.0 } else { 8000.0 };
    out.push(case("heat", "memory_pack", 1, &[("particles", n_mem), ("steps", 2000.0)]));
    out.push(case("heat", "memory_heat", 1, &[]));
    // The same on the bed repeated MEMORY_COPIES times (tiled_heat_inputs):
    // the slope between the two sizes is the cost per particle.
    out.push(case("heat", "memory_baseline_inputs_tiled", 1, &[("copies", MEMORY_COPIES)]));
    out.push(case("heat", "memory_heat_tiled", 1, &[("copies", MEMORY_COPIES)]));
    out
}

/// How many times the bed is repeated in the larger of the heat memory cases
/// (4: 6000 added particles over which a child's peak RSS, which scatters by
/// a few hundred kB from run to run, is divided).
const MEMORY_COPIES: f64 = 4.0;

/// Issue 14's memory target for the per-particle state of `pack` and `heat`,
/// beside the neighbour structure [bytes/particle].
const MEMORY_TARGET_BYTES_PER_PARTICLE: f64 = 300.0;

/// Runs one case in this process (the child side of `pbfsim bench`).
pub fn run_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    let arg = |k: &str| c.args.get(k).copied().ok_or_else(|| usage(format!("case {} lacks `{k}`", c.label)));
    match c.suite.as_str() {
        "pack" if c.label.starts_with("lig_") => run_liggghts_case(c, store),
        "pack" => {
            let material = crate::stages::pack::granular_material(&Material::load(Path::new(PA12))?).map_err(usage)?;
            let n = arg("particles")?;
            // Keep the default scene's areal density: 2000 particles on 0.6 × 0.6 mm².
            let side_m = 0.6e-3 * (n / 2000.0).sqrt();
            let params = crate::dem::PackParams {
                particle_count: n as u32,
                box_x_m: side_m,
                box_y_m: side_m,
                ..Default::default()
            };
            let mut failed = None;
            let m = time(c.clone(), "particle steps", || match crate::dem::deposit(&params, &material, &mut |_| {}) {
                Ok(r) => (
                    r.summary.step_count as f64 * r.summary.particle_count_inserted as f64,
                    [("steps".to_string(), r.summary.step_count as f64), ("bulk_solid_fraction".to_string(), r.summary.bulk_solid_fraction)]
                        .into_iter()
                        .collect(),
                ),
                Err(e) => {
                    failed = Some(e);
                    (f64::NAN, BTreeMap::new())
                }
            });
            match failed {
                Some(e) => Err(usage(e)),
                None => Ok(m),
            }
        }
        "mie" => {
            let x = arg("x")?;
            let seconds = arg("seconds")?;
            let mut ws = crate::optics::mie::MieWorkspace::default();
            let m = crate::optics::mie::BENCH_INDEX;
            ws.compute(m, x).map_err(usage)?;
            // Calibrate the repeats to about `seconds`, then time them.
            let probe = time(c.clone(), "evaluations", || {
                for _ in 0..20 {
                    let _ = std::hint::black_box(ws.compute(std::hint::black_box(m), std::hint::black_box(x)));
                }
                (20.0, BTreeMap::new())
            });
            let repeats = ((seconds / (probe.seconds / 20.0)) as usize).max(20);
            Ok(time(c.clone(), "evaluations", || {
                for _ in 0..repeats {
                    let _ = std::hint::black_box(ws.compute(std::hint::black_box(m), std::hint::black_box(x)));
                }
                (repeats as f64, BTreeMap::new())
            }))
        }
        "absorb" => {
            // Cases written before the bed size was an argument ran on the 20k bed.
            let particles = c.args.get("particles").map_or(20_000, |&n| n as u32);
            let (bed, optics) = absorb_bed(store, particles)?;
            let rays = arg("rays")? as u64;
            let mut failed = None;
            let mut m = time(c.clone(), "ray segments", || match bench_trace(&bed, &optics, rays, 1) {
                Ok(t) => (
                    t.counters.segments as f64,
                    [
                        ("rays_traced".to_string(), t.counters.rays as f64),
                        (
                            "intersection_tests_per_segment".to_string(),
                            t.counters.intersection_tests as f64 / t.counters.segments as f64,
                        ),
                        ("particles".to_string(), bed.len() as f64),
                        ("absorbed".to_string(), t.positions[0].absorbed),
                        ("absorbed_std_err".to_string(), t.positions[0].absorbed_std_err),
                        ("reflected".to_string(), t.positions[0].reflected),
                        ("reflected_std_err".to_string(), t.positions[0].reflected_std_err),
                        ("transmitted".to_string(), t.positions[0].transmitted),
                        ("transmitted_std_err".to_string(), t.positions[0].transmitted_std_err),
                        ("tally_digest".to_string(), tally_digest(&t)),
                    ]
                    .into_iter()
                    .collect(),
                ),
                Err(e) => {
                    failed = Some(e);
                    (f64::NAN, BTreeMap::new())
                }
            });
            if let Some(e) = failed {
                return Err(usage(e));
            }
            let rays_per_s = m.extra["rays_traced"] / m.seconds;
            m.extra.insert("rays_per_s".into(), rays_per_s);
            Ok(m)
        }
        "heat" => run_heat_case(c, store),
        "cost" => run_cost_case(c, store),
        "scaling" => run_scaling_case(c, store),
        "endtoend" => run_endtoend_case(c, store),
        other => Err(usage(format!("unknown benchmark suite `{other}`"))),
    }
}

/// The pack comparison with LIGGGHTS ([`crate::analysis::liggghts_pack`]).
const PACK_LIGGGHTS_SCENE: &str = "stages/bench/pack_liggghts.toml";
/// Its cases: pbfsim in fixed-step mode, LIGGGHTS on as many MPI ranks as
/// the case's threads, pbfsim to a settled bed.
const LIG_PBFSIM: &str = "lig_pbfsim_fixed_steps";
const LIG_LIGGGHTS: &str = "lig_liggghts_fixed_steps";
const LIG_PBFSIM_SETTLED: &str = "lig_pbfsim_to_settled";

/// The parameters and grains of [`PACK_LIGGGHTS_SCENE`], loaded and checked
/// as any scene (units converted), with the case's `steps` if it sets them.
fn liggghts_scene_pack(c: &Case) -> Result<(crate::dem::PackParams, crate::dem::GranularMaterial), Error> {
    let scene = Scene::load(Path::new(PACK_LIGGGHTS_SCENE), &crate::stages::registry())?;
    let pack = scene.plan.iter().find(|p| p.stage.name() == "pack").ok_or_else(|| usage(format!("{PACK_LIGGGHTS_SCENE} has no pack stage")))?;
    let effective = pack.config.effective();
    let mut params: crate::dem::PackParams = serde_json::from_value(effective.get("params").cloned().unwrap_or_default()).map_err(usage)?;
    if let Some(&steps) = c.args.get("steps") {
        params.fixed_step_count = Some(steps as u64);
    }
    let material = crate::stages::pack::granular_material(&scene.material).map_err(usage)?;
    Ok((params, material))
}

/// One case of the LIGGGHTS comparison, in the child. Work: particle-steps.
/// The bulk solid fraction of both codes' final beds is measured by the same
/// function ([`crate::analysis::liggghts_pack::bulk_solid_fraction`]).
fn run_liggghts_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    use crate::analysis::liggghts_pack as lp;
    let (mut params, material) = liggghts_scene_pack(c)?;
    if c.label == LIG_PBFSIM_SETTLED {
        params.fixed_step_count = None;
    }
    // The initial particles (pbfsim's insertion), untimed: LIGGGHTS reads
    // them, and the mean diameter sets the bulk margins of both.
    let t0 = std::time::Instant::now();
    let init = crate::dem::DepositionBench::new(&params, &material).map_err(usage)?.state_by_id();
    let setup_s = t0.elapsed().as_secs_f64();
    let n = init.len() as f64;
    let mean_d = init.iter().map(|p| 2.0 * p.radius_m).sum::<f64>() / n;
    let phi = |bed: &lp::FinalBed| lp::bulk_solid_fraction(bed, params.box_x_m, params.box_y_m, mean_d, params.bulk_margin_mean_diameters).map_err(usage);
    if c.label == LIG_LIGGGHTS {
        let case = lp::DepositionCase::from_pack(&params, &material, &init).map_err(usage)?;
        let dir = store.join(format!("liggghts_pack_{}", c.threads));
        let run = lp::run_deposition(&dir, &case, &init, c.threads).map_err(usage)?;
        let bed = lp::final_bed(&dir).map_err(usage)?;
        let mut extra = BTreeMap::new();
        extra.insert("steps".into(), case.steps as f64);
        extra.insert("loop_s".into(), run.loop_s);
        extra.insert("bulk_solid_fraction".into(), phi(&bed)?);
        extra.insert("particles_at_end".into(), bed.ids.len() as f64);
        extra.insert("ranks".into(), c.threads as f64);
        extra.insert("time_step_s".into(), case.time_step_s);
        extra.insert("liggghts_restitution".into(), case.liggghts_restitution);
        return Ok(Measurement {
            case: c.clone(),
            work: case.steps as f64 * n,
            work_unit: "particle steps".into(),
            seconds: run.wall_s,
            peak_rss_bytes: run.rank_peak_rss_bytes.iter().sum(),
            extra,
        });
    }
    let mut failed = None;
    let mut result = None;
    let mut m = time(c.clone(), "particle steps", || match crate::dem::deposit(&params, &material, &mut |_| {}) {
        Ok(r) => {
            let work = r.summary.step_count as f64 * n;
            result = Some(r);
            (work, BTreeMap::new())
        }
        Err(e) => {
            failed = Some(e);
            (f64::NAN, BTreeMap::new())
        }
    });
    if let Some(e) = failed {
        return Err(usage(e));
    }
    let r = result.ok_or_else(|| usage("no deposition result"))?;
    let bed = lp::FinalBed {
        ids: r.particles.iter().map(|p| p.id).collect(),
        centres_m: r.particles.iter().map(|p| p.position_m).collect(),
        radii_m: r.particles.iter().map(|p| p.radius_m).collect(),
    };
    let s = &r.summary;
    m.extra.insert("steps".into(), s.step_count as f64);
    m.extra.insert("bulk_solid_fraction".into(), phi(&bed)?);
    m.extra.insert("summary_bulk_solid_fraction".into(), s.bulk_solid_fraction);
    m.extra.insert("settled".into(), if s.settled { 1.0 } else { 0.0 });
    m.extra.insert("settle_time_s".into(), s.settle_time_s);
    m.extra.insert("final_max_speed_m_per_s".into(), s.final_max_speed_m_per_s);
    m.extra.insert("time_step_s".into(), s.time_step_s);
    m.extra.insert("setup_s".into(), setup_s);
    m.extra.insert("neighbour_rebuilds".into(), s.neighbour_rebuilds as f64);
    Ok(m)
}

/// The LIGGGHTS comparison's part of the pack section: the table, the
/// ratios against the targets of issue 14 §1, the solid fractions.
fn liggghts_summary(rows: &[Measurement], skipped: Option<&str>) -> String {
    let by = |label: &str, t: usize| rows.iter().find(|m| m.case.label == label && m.case.threads == t);
    let x = |m: &Measurement, k: &str| m.extra.get(k).copied().unwrap_or(f64::NAN);
    let mut md = format!(
        "\n### Against LIGGGHTS-PUBLIC 3.8\n\nThe same deposition (`{PACK_LIGGGHTS_SCENE}`, written for LIGGGHTS by `src/analysis/liggghts_pack.rs`), \
         the same step count. Wall time of the whole run (pbfsim: insertion, steps, measurement; LIGGGHTS: `mpirun` with MPI start, \
         `read_data`, the run and the dump) and LIGGGHTS' own loop time; peak RSS of the pbfsim child, of the LIGGGHTS ranks summed. \
         Bulk solid fraction of both final beds by the same pbfsim code.\n\n\
         | run | threads / ranks | steps | wall (s) | LIGGGHTS loop (s) | particle-steps/s (wall) | peak RSS (MiB) | bulk solid fraction |\n\
         |---|---|---|---|---|---|---|---|\n"
    );
    for m in rows {
        md.push_str(&format!(
            "| {} | {} | {:.0} | {:.2} | {} | {:.3e} | {:.1} | {:.4} |\n",
            m.case.label,
            m.case.threads,
            x(m, "steps"),
            m.seconds,
            m.extra.get("loop_s").map_or(String::new(), |v| format!("{v:.2}")),
            m.rate(),
            m.peak_rss_bytes as f64 / 1048576.0,
            x(m, "bulk_solid_fraction")
        ));
    }
    md.push('\n');
    if let Some(why) = skipped {
        md.push_str(&format!("LIGGGHTS column: not measured ({why}).\n\n"));
    }
    for t in [1, 2] {
        let (Some(p), Some(l)) = (by(LIG_PBFSIM, t), by(LIG_LIGGGHTS, t)) else { continue };
        let ratio = p.seconds / l.seconds;
        let (phi_p, phi_l) = (x(p, "bulk_solid_fraction"), x(l, "bulk_solid_fraction"));
        md.push_str(&format!(
            "- {t} thread(s) vs {t} rank(s): pbfsim {:.2} s, LIGGGHTS {:.2} s wall ({:.2} s loop): pbfsim / LIGGGHTS wall time {ratio:.2} \
             (target ≤ 0.5: {}), {:.2} against LIGGGHTS' loop time alone. Bulk solid fraction {phi_p:.4} vs {phi_l:.4}, |Δ| = {:.4} \
             (must be ≤ 0.02: {}). LIGGGHTS kept {:.0} of {:.0} particles.\n",
            p.seconds,
            l.seconds,
            x(l, "loop_s"),
            if ratio <= 0.5 { "met" } else { "missed" },
            p.seconds / x(l, "loop_s"),
            (phi_p - phi_l).abs(),
            if (phi_p - phi_l).abs() <= 0.02 { "agree" } else { "disagree" },
            x(l, "particles_at_end"),
            p.work / x(p, "steps"),
        ));
    }
    for t in [1, 2] {
        if let Some(p) = by(LIG_PBFSIM, t) {
            md.push_str(&format!(
                "- pbfsim at {t} thread(s), fixed steps: settled at the end: {} (largest speed {:.2e} m/s); insertion {:.2} s (untimed \
                 twin of the one inside the wall time); {:.0} neighbour-list builds.\n",
                if x(p, "settled") > 0.0 { "yes" } else { "no" },
                x(p, "final_max_speed_m_per_s"),
                x(p, "setup_s"),
                x(p, "neighbour_rebuilds")
            ));
        }
    }
    if let Some(s) = by(LIG_PBFSIM_SETTLED, 2) {
        md.push_str(&format!(
            "- pbfsim to a settled bed (settling test on, no step limit), 2 threads: {:.2} s wall, {:.0} steps, settled: {} at {:.4} s \
             simulated, bulk solid fraction {:.4}.\n",
            s.seconds,
            x(s, "steps"),
            if x(s, "settled") > 0.0 { "yes" } else { "no" },
            x(s, "settle_time_s"),
            x(s, "bulk_solid_fraction")
        ));
    }
    md.push_str(&format!("- Load average (1, 5, 15 min) when the pack suite finished: {}.\n", load_average()));
    md.push_str(PACK_LIGGGHTS_NOTES);
    md
}

/// Prose of the LIGGGHTS comparison (kept here because BENCH.md is generated).
const PACK_LIGGGHTS_NOTES: &str = "
How the two runs are made the same: `src/analysis/liggghts_pack.rs` (module doc). LIGGGHTS reads pbfsim's initial particles \
(`read_data`) instead of inserting its own with `fix insert/pack`: pbfsim inserts all particles at rest in a loose column \
before the first step, `fix insert/pack` inserts into a region over time at a given speed, so only the same positions make \
the two runs the same problem from the same state. Its restitution input is the value whose LIGGGHTS damping constant is \
pbfsim's exactly fitted one. Remaining model differences: pbfsim's twisting torque (LIGGGHTS has none), the spring rotation \
and the torque arm.

Why the target is missed (temporary timers around the passes of `dem::system::Simulation::step`, the 40 000-step \
comparison run, AMD EPYC family 26, session 16): at 1 thread 19.1 s = pair kernel 10.5 s + force gather and second \
half-kick 5.6 s + first half-kick and drift 1.7 s + neighbour-list rebuilds 1.3 s; at 2 threads 13.8 s = 6.9 + 4.3 + 1.6 + 0.9 s, \
so 2 threads speed the pair kernel up 1.5×, the gather 1.3× and the drift not at all (`perf`: 5 % of the 2-thread samples in \
`sched_yield`). The per-particle passes stream the whole particle state (about 0.8 MB at 5000 particles), which one core's \
2 MB L2 holds at 1 thread; at 2 threads rayon hands the 256-particle chunks to whichever thread is free, so the data moves \
between the cores' caches every pass. One contiguous run of chunks per thread (tried, reverted) was slower still \
(11.0–13.7 s against 9.4–10.6 s, three interleaved runs each): the dense lower half of the bed holds more contacts than \
the upper, so the two halves are unequal. Reaching 0.5× LIGGGHTS needs the pair kernel about twice as fast (it is \
54 % of the 1-thread samples) and passes that keep their particles on one core, neither done.

A settled bed in LIGGGHTS: it has no settling test of its own; a run would have to be cut into chunks (`run 200` in a \
`label`/`jump` loop) with a `compute ke` and a per-atom speed reduced by `compute reduce max`, checked each chunk by an \
`if` against the same thresholds as pbfsim's (largest speed and kinetic energy per weight, held for the hold time), or \
run far longer than needed and the settling judged afterwards from the thermo output.
";

const DEFAULT_SCENE: &str = "stages/example.toml";
const HEAT_IMPLICIT_SCENE: &str = "stages/bench/heat_implicit.toml";
/// The default scene without sintering and mechanics: the explicit
/// conduction kernel alone (the default scene's heat time also holds the
/// mechanics updates, which are not contact updates).
const HEAT_EXPLICIT_SCENE: &str = "stages/bench/heat_explicit.toml";

/// A scene of the heat benchmark, with its plan cut before `heat`.
struct HeatScene {
    scene: Scene,
    /// The `heat` stage of the plan.
    heat: crate::pipeline::scene::PlannedStage,
}

fn heat_scene(path: &str) -> Result<HeatScene, Error> {
    split_heat(Scene::load(Path::new(path), &crate::stages::registry())?, path)
}

/// The scene's plan up to `heat`, and `heat` itself.
fn split_heat(mut scene: Scene, path: &str) -> Result<HeatScene, Error> {
    let at = scene.plan.iter().position(|p| p.stage.name() == "heat").ok_or_else(|| usage(format!("{path} has no heat stage")))?;
    let mut rest = scene.plan.split_off(at);
    let heat = rest.remove(0);
    Ok(HeatScene { scene, heat })
}

/// Dwell of the short run whose difference from the full explicit bench
/// scene (1 s dwell) times the step loop alone [s].
const SHORT_DWELL_S: f64 = 0.25;
/// Runs of each of the two scenes whose difference gives the step loop's
/// rate, the fastest of each kept (besides the timed full run).
const LOOP_REPEATS: usize = 5;

/// [`heat_scene`] with one `[heat]` key set to `value`.
fn heat_scene_with(path: &str, key: &str, value: f64) -> Result<HeatScene, Error> {
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(path).map_err(usage)?).map_err(usage)?;
    match t.get_mut("heat") {
        Some(toml::Value::Table(h)) => {
            h.insert(key.into(), toml::Value::Float(value));
        }
        _ => return Err(usage(format!("{path} has no [heat] table"))),
    }
    split_heat(Scene::parse(&toml::to_string(&t).map_err(usage)?, Path::new(path), &crate::stages::registry())?, path)
}

/// The heat stage's inputs from the store (built on first use by the parent).
fn heat_inputs(hs: &HeatScene, store: &Path) -> Result<BTreeMap<&'static str, arrow_array::RecordBatch>, Error> {
    let store = Store::open(store);
    let outcomes = run_scene(&hs.scene, &store, Mode::Run, &Progress::new(false))?;
    let mut inputs = BTreeMap::new();
    for slot in hs.heat.stage.inputs() {
        let hash = outcomes
            .iter()
            .find_map(|o| o.outputs.get(slot.name).cloned())
            .ok_or_else(|| usage(format!("benchmark scene produced no `{}`", slot.name)))?;
        inputs.insert(slot.name, crate::pipeline::parquet_io::decode(store.get_object(&hash)?.into())?);
    }
    Ok(inputs)
}

/// The heat inputs with the bed repeated `copies` times side by side in y
/// (copy k at y + k·L_y with ids shifted by k·(max id + 1); the box k times
/// as wide), the absorption map unchanged, so only the original bed is
/// heated. A bed `copies` times larger for the memory cases: the difference
/// of two bed sizes is the cost per added particle, free of the fixed
/// buffers (frame writer, laser source, allocator arenas) that a single size
/// cannot tell from per-particle state.
fn tiled_heat_inputs(
    mut inputs: BTreeMap<&'static str, arrow_array::RecordBatch>,
    copies: usize,
) -> Result<BTreeMap<&'static str, arrow_array::RecordBatch>, Error> {
    use crate::pipeline::table::{Column, build, f64s, u32s};
    use crate::stages::slots::{DOMAIN, PARTICLES};
    if copies <= 1 {
        return Ok(inputs);
    }
    let (p, d) = match (inputs.get("particles"), inputs.get("domain")) {
        (Some(p), Some(d)) => (p, d),
        _ => return Err(usage("heat inputs without particles or domain")),
    };
    let (ids, x, y, z, r) = (u32s(p, "particles", "particle_id")?, f64s(p, "particles", "x_m")?, f64s(p, "particles", "y_m")?, f64s(p, "particles", "z_m")?, f64s(p, "particles", "radius_m")?);
    let (bx, by, e) = (f64s(d, "domain", "box_x_m")?[0], f64s(d, "domain", "box_y_m")?[0], f64s(d, "domain", "contact_youngs_modulus_pa")?[0]);
    let stride = ids.iter().copied().max().unwrap_or(0) + 1;
    let rep = |v: &[f64], shift: f64| (0..copies).flat_map(|k| v.iter().map(move |a| a + k as f64 * shift)).collect::<Vec<f64>>();
    let tiled_ids: Vec<u32> = (0..copies as u32).flat_map(|k| ids.iter().map(move |i| i + k * stride)).collect();
    let particles = build(&PARTICLES, vec![Column::U32(tiled_ids), Column::F64(rep(x, 0.0)), Column::F64(rep(y, by)), Column::F64(rep(z, 0.0)), Column::F64(rep(r, 0.0))])?;
    let domain = build(&DOMAIN, vec![Column::F64(vec![bx]), Column::F64(vec![by * copies as f64]), Column::F64(vec![e])])?;
    inputs.insert("particles", particles);
    inputs.insert("domain", domain);
    Ok(inputs)
}

/// The heat inputs of `hs`, tiled `copies` times when the case asks for it.
fn case_heat_inputs(c: &Case, hs: &HeatScene, store: &Path) -> Result<BTreeMap<&'static str, arrow_array::RecordBatch>, Error> {
    let copies = c.args.get("copies").copied().unwrap_or(1.0) as usize;
    tiled_heat_inputs(heat_inputs(hs, store)?, copies)
}

fn report_f64(r: &crate::pipeline::Report, k: &str) -> f64 {
    r.get(k).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN)
}

/// The heat suite's cases, in the child.
fn run_heat_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    match c.label.as_str() {
        "default_scene_explicit" | "default_scene_implicit" | "memory_heat" | "memory_heat_tiled" => {
            let implicit = c.args.get("implicit").copied().unwrap_or(0.0) > 0.0;
            let hs = heat_scene(if implicit { HEAT_IMPLICIT_SCENE } else { HEAT_EXPLICIT_SCENE })?;
            let inputs = case_heat_inputs(c, &hs, store)?;
            let particles = inputs.get("particles").map_or(0, |b| b.num_rows()) as f64;
            let progress = Progress::hidden();
            // As the runner does: outputs streamed into the store (the frames).
            let bench_store = Store::open(store);
            let mut io = crate::pipeline::StageIo::new("heat", &inputs, hs.heat.stage.outputs(), &progress).with_store(&bench_store);
            let mut failed = None;
            let mut report = None;
            let mut m = time(c.clone(), if implicit { "steps" } else { "contact updates" }, || match hs.heat.config.run(&mut io) {
                Ok(r) => {
                    let (steps, links) = (report_f64(&r, "steps"), report_f64(&r, "links"));
                    report = Some(r);
                    (if implicit { steps } else { steps * links }, BTreeMap::new())
                }
                Err(e) => {
                    failed = Some(e);
                    (f64::NAN, BTreeMap::new())
                }
            });
            if let Some(e) = failed {
                return Err(usage(e));
            }
            let r = report.unwrap_or_default();
            for k in ["steps", "links", "contacts", "factorisations"] {
                m.extra.insert(k.into(), report_f64(&r, k));
            }
            m.extra.insert("particles".into(), particles);
            m.extra.insert("stage_seconds".into(), m.seconds);
            if !implicit && c.label == "default_scene_explicit" {
                // The step loop's own rate: the same scene with a shorter
                // dwell, so the difference of the two runs is steps only
                // (each with its share of the streamed frames), without the
                // network's build, the gas-gap quadrature and the reading of
                // the inputs, which both runs share.
                let short = heat_scene_with(HEAT_EXPLICIT_SCENE, "dwell_time_s", SHORT_DWELL_S)?;
                // The step loop's rate is a difference of two run times, so
                // the noise of either enters it magnified: the child runs
                // the short and the full scene alternately, LOOP_REPEATS
                // times each after the full run above, and keeps the fastest
                // of each (a slow minute of the host then slows both alike).
                let timed = |hs: &HeatScene| -> Result<(f64, crate::pipeline::Report), Error> {
                    let mut io = crate::pipeline::StageIo::new("heat", &inputs, hs.heat.stage.outputs(), &progress).with_store(&bench_store);
                    let t0 = std::time::Instant::now();
                    let r = hs.heat.config.run(&mut io).map_err(usage)?;
                    Ok((t0.elapsed().as_secs_f64(), r))
                };
                let mut short_s = f64::INFINITY;
                let mut rs = Default::default();
                for _ in 0..LOOP_REPEATS {
                    let (s, r) = timed(&short)?;
                    (short_s, rs) = (short_s.min(s), r);
                    m.seconds = m.seconds.min(timed(&hs)?.0);
                }
                m.extra.insert("stage_seconds".into(), m.seconds);
                let short_work = report_f64(&rs, "steps") * report_f64(&rs, "links");
                m.extra.insert("short_dwell_s".into(), SHORT_DWELL_S);
                m.extra.insert("short_dwell_contact_updates".into(), short_work);
                m.extra.insert("short_dwell_seconds".into(), short_s);
                let dt = m.seconds - short_s;
                m.extra.insert("step_loop_contact_updates_per_s".into(), if dt > 0.0 { (m.work - short_work) / dt } else { f64::NAN });
            }
            // The network's own arrays: links and the two-sided adjacency, and
            // the step loop's packed link ends and per-link conductance,
            // contact radius and gas conductance (three f64 per link).
            let links = report_f64(&r, "links");
            let per_link = std::mem::size_of::<crate::thermal::system::Link>()
                + 2 * std::mem::size_of::<(u32, u32)>()
                + std::mem::size_of::<[u32; 2]>()
                + 3 * std::mem::size_of::<f64>();
            let neighbour_bytes = links * per_link as f64;
            m.extra.insert("neighbour_structure_bytes_per_particle".into(), neighbour_bytes / particles);
            // The Parquet writer of the streamed frames buffers one row group
            // of the slot's size (encoded PLAIN: 4 + 8 + 4 + 8 + 8 + 8 bytes a
            // row) whatever the frame count.
            let row_group_bytes = (crate::pipeline::parquet_io::row_group_rows("thermal_frames") * 40) as f64;
            m.extra.insert("frames_writer_buffer_bytes_per_particle".into(), row_group_bytes / particles);
            // The laser source's absorbed fractions: one (particle, fraction) per absorption_map row.
            let map_rows = inputs.get("absorption_map").map_or(0, |b| b.num_rows()) as f64;
            m.extra.insert("laser_source_bytes_per_particle".into(), map_rows * std::mem::size_of::<(u32, f64)>() as f64 / particles);
            Ok(m)
        }
        "faer_factorise_solve" => faer_case(c, store),
        "memory_baseline_empty" => {
            let material = Material::load(Path::new(PA12))?;
            Ok(time(c.clone(), "particles", || (std::hint::black_box(&material).file.as_os_str().len() as f64, BTreeMap::new())))
        }
        "memory_baseline_inputs" | "memory_baseline_inputs_tiled" => {
            let hs = heat_scene(DEFAULT_SCENE)?;
            let inputs = case_heat_inputs(c, &hs, store)?;
            let particles = inputs.get("particles").map_or(0, |b| b.num_rows()) as f64;
            let mut m = time(c.clone(), "particles", || (particles, BTreeMap::new()));
            m.extra.insert("particles".into(), particles);
            Ok(m)
        }
        "memory_pack" => {
            let material = crate::stages::pack::granular_material(&Material::load(Path::new(PA12))?).map_err(usage)?;
            let n = c.args.get("particles").copied().unwrap_or(2000.0);
            let side_m = 0.6e-3 * (n / 2000.0).sqrt();
            let params = crate::dem::PackParams {
                particle_count: n as u32,
                box_x_m: side_m,
                box_y_m: side_m,
                fixed_step_count: Some(c.args.get("steps").copied().unwrap_or(2000.0) as u64),
                ..Default::default()
            };
            let mut failed = None;
            // The integrator's own account at the settling check where it held most.
            let mut held = crate::dem::system::SystemMemory::default();
            let mut track = |p: crate::dem::Progress| {
                let total = |m: &crate::dem::system::SystemMemory| m.particle_state_bytes + m.neighbour_bytes + m.contact_history_bytes;
                if total(&p.memory) > total(&held) {
                    held = p.memory;
                }
            };
            let mut m = time(c.clone(), "particle steps", || match crate::dem::deposit(&params, &material, &mut track) {
                Ok(r) => (r.summary.step_count as f64 * n, BTreeMap::new()),
                Err(e) => {
                    failed = Some(e);
                    (f64::NAN, BTreeMap::new())
                }
            });
            if let Some(e) = failed {
                return Err(usage(e));
            }
            m.extra.insert("particles".into(), n);
            m.extra.insert("state_bytes_per_particle".into(), held.particle_state_bytes as f64 / n);
            m.extra.insert("neighbour_bytes_per_particle".into(), held.neighbour_bytes as f64 / n);
            m.extra.insert("contact_history_bytes_per_particle".into(), held.contact_history_bytes as f64 / n);
            m.extra.insert("listed_pairs_per_particle".into(), held.listed_pairs as f64 / n);
            Ok(m)
        }
        other => Err(usage(format!("unknown heat case `{other}`"))),
    }
}

/// Times faer's sparse Cholesky on the pattern of the implicit heat matrix of
/// the default scene's bed (the links of its network, lower triangle, one
/// column per smaller index, as `thermal::integrate`): symbolic analysis,
/// numeric factorisation and solve apart. The values are a unit-conductance
/// Laplacian plus the identity (SPD); a Cholesky factorisation without
/// pivoting does the same operations whatever the values.
fn faer_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    use faer::linalg::solvers::Solve;
    let hs = heat_scene(DEFAULT_SCENE)?;
    let inputs = heat_inputs(&hs, store)?;
    let (bed, modulus) = crate::stages::heat::bed_from(&inputs["particles"], &inputs["domain"]).map_err(usage)?;
    let material = Material::load(Path::new(PA12))?;
    let cfg = crate::stages::heat::HeatConfig::new(&crate::stages::heat::HeatParams::default(), &material).map_err(usage)?;
    let sys = crate::thermal::ThermalSystem::build(bed, cfg.material.clone(), cfg.network(modulus)).map_err(usage)?;
    let n = sys.len();
    let mut count = vec![1usize; n];
    for l in &sys.links {
        count[l.i.min(l.j) as usize] += 1;
    }
    let mut col_ptr = vec![0usize; n + 1];
    for k in 0..n {
        col_ptr[k + 1] = col_ptr[k] + count[k];
    }
    let (mut row_idx, mut values) = (vec![0usize; col_ptr[n]], vec![0.0f64; col_ptr[n]]);
    let mut fill = col_ptr.clone();
    let mut diag_pos = vec![0usize; n];
    for k in 0..n {
        row_idx[fill[k]] = k;
        diag_pos[k] = fill[k];
        values[fill[k]] = 1.0;
        fill[k] += 1;
    }
    for l in &sys.links {
        let (col, row) = (l.i.min(l.j) as usize, l.i.max(l.j) as usize);
        row_idx[fill[col]] = row;
        values[fill[col]] = -1.0;
        fill[col] += 1;
        values[diag_pos[col]] += 1.0;
        values[diag_pos[row]] += 1.0;
    }
    let nnz = row_idx.len();
    let seconds = c.args.get("seconds").copied().unwrap_or(1.0);
    let t0 = std::time::Instant::now();
    let symbolic = faer::sparse::SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    let llt_symbolic = faer::sparse::linalg::solvers::SymbolicLlt::try_new(symbolic.as_ref(), faer::Side::Lower).map_err(|e| usage(format!("{e:?}")))?;
    let symbolic_s = t0.elapsed().as_secs_f64();
    let (mut factor_s, mut solve_s, mut repeats) = (0.0, 0.0, 0u64);
    let mut rhs = vec![0.0; n];
    let start = std::time::Instant::now();
    while start.elapsed().as_secs_f64() < seconds || repeats < 3 {
        let t = std::time::Instant::now();
        let mat = faer::sparse::SparseColMatRef::new(symbolic.as_ref(), &values);
        let llt = faer::sparse::linalg::solvers::Llt::try_new_with_symbolic(llt_symbolic.clone(), mat, faer::Side::Lower)
            .map_err(|e| usage(format!("{e:?}")))?;
        factor_s += t.elapsed().as_secs_f64();
        rhs.iter_mut().enumerate().for_each(|(i, r)| *r = 1.0 + (i % 7) as f64);
        let t = std::time::Instant::now();
        llt.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut rhs, n, 1));
        solve_s += t.elapsed().as_secs_f64();
        std::hint::black_box(&rhs);
        repeats += 1;
    }
    let mut m = Measurement {
        case: c.clone(),
        work: repeats as f64,
        work_unit: "factorise+solve".into(),
        seconds: factor_s + solve_s,
        peak_rss_bytes: peak_rss_bytes(),
        extra: BTreeMap::new(),
    };
    m.extra.insert("particles".into(), n as f64);
    m.extra.insert("matrix_nnz_lower".into(), nnz as f64);
    m.extra.insert("symbolic_s".into(), symbolic_s);
    m.extra.insert("factorisation_s".into(), factor_s / repeats as f64);
    m.extra.insert("solve_s".into(), solve_s / repeats as f64);
    Ok(m)
}

/// Traces `rays` rays of a practically uniform beam over `bed` (one position
/// at the box centre, 1/e² radius four box lengths: the wrapped Gaussian is
/// uniform to ~1e-34) with otherwise default parameters and seed `seed`, in
/// the current rayon pool, and returns the work counters; the caller times it.
fn bench_trace(
    bed: &crate::raytrace::OpticalBed,
    optics: &crate::raytrace::MediumOptics,
    rays: u64,
    seed: u64,
) -> Result<crate::raytrace::ScanTally, crate::raytrace::TraceError> {
    use crate::raytrace::TraceParams;
    let [lx, ly] = bed.bed.periodic.lengths_m();
    let c = [0.5 * lx, 0.5 * ly];
    let params = TraceParams {
        beam_radius_m: 4.0 * lx.max(ly),
        scan_start_m: c,
        scan_end_m: c,
        scan_spacing_m: None,
        rays_per_position: rays,
        seed,
        ..Default::default()
    };
    crate::raytrace::trace_scan(bed, optics, &params, &mut |_| {})
}

/// A 48-bit digest of every number of a scan tally (ledgers, absorption map,
/// depth profile; blake3 of their bits, the first 6 bytes), exact as an f64:
/// two runs of a case give the same digest exactly when their tallies are
/// bit-identical, which is how an optimisation of the tracer is shown to
/// change no output bit on the benchmark beds.
fn tally_digest(t: &crate::raytrace::ScanTally) -> f64 {
    let mut h = blake3::Hasher::new();
    let mut put = |v: f64| {
        h.update(&v.to_bits().to_le_bytes());
    };
    for p in &t.positions {
        for v in [p.x_m, p.y_m, p.rays as f64, p.absorbed, p.absorbed_std_err, p.reflected, p.reflected_std_err] {
            put(v);
        }
        for v in [p.transmitted, p.transmitted_std_err, p.capped, p.capped_std_err, p.roulette_balance, p.roulette_balance_std_err] {
            put(v);
        }
    }
    for e in &t.absorption_map {
        put(e.position_index as f64);
        put(e.particle_id as f64);
        put(e.absorbed_fraction);
    }
    for b in &t.depth_profile {
        put(b.position_index as f64);
        put(b.bin_index as f64);
        put(b.absorbed_fraction);
    }
    let b = h.finalize();
    let mut x = [0u8; 8];
    x[..6].copy_from_slice(&b.as_bytes()[..6]);
    u64::from_le_bytes(x) as f64
}

/// `bed` repeated `nx × ny` times (box `nx Lx × ny Ly`; copy `(kx, ky)` of
/// particle `i` has id `id_i + (ky nx + kx)(max id + 1)`): a bed of the same
/// local structure and `nx ny` times the particles, periodic like the original.
fn tiled_bed(optical: &crate::raytrace::OpticalBed, nx: u32, ny: u32) -> Result<crate::raytrace::OpticalBed, Error> {
    let bed = &optical.bed;
    let [lx, ly] = bed.periodic.lengths_m();
    let stride = bed.ids.iter().max().map_or(0, |&m| m + 1);
    let (mut ids, mut centres, mut radii) = (Vec::new(), Vec::new(), Vec::new());
    for ky in 0..ny {
        for kx in 0..nx {
            let k = ky * nx + kx;
            for ((c, &r), &id) in bed.centres_m.iter().zip(&bed.radii_m).zip(&bed.ids) {
                centres.push(crate::geometry::Vec3::new(c.x + kx as f64 * lx, c.y + ky as f64 * ly, c.z));
                radii.push(r);
                ids.push(id + k * stride);
            }
        }
    }
    // Wrapped as the tracer's grid wrapped them (a copy can round onto the far boundary).
    let periodic = crate::geometry::PeriodicBox::new(nx as f64 * lx, ny as f64 * ly);
    let tiled = crate::geometry::Bed::wrapped(ids, centres, radii, periodic).map_err(|e| usage(format!("tiled absorb bed: {e}")))?;
    Ok(crate::raytrace::OpticalBed::new(tiled, optical.contact_radius_scale))
}

/// The bed of `particles` particles of the absorb benchmark (one of
/// [`ABSORB_BED_PARTICLES`]): the pack + optics stages of
/// `stages/bench/absorb_bed.toml` (20k) or `absorb_bed_5k.toml` (5k), from the
/// store (built on first use); 100k is the 20k bed tiled 5 × 1.
fn absorb_bed(store: &Path, particles: u32) -> Result<(crate::raytrace::OpticalBed, crate::raytrace::MediumOptics), Error> {
    let path = match particles {
        5_000 => ABSORB_BED_5K_SCENE,
        20_000 => ABSORB_BED_SCENE,
        100_000 => {
            let (bed, optics) = absorb_bed(store, 20_000)?;
            return Ok((tiled_bed(&bed, 5, 1)?, optics));
        }
        other => return Err(usage(format!("no absorb benchmark bed of {other} particles (5000, 20000 or 100000)"))),
    };
    let scene = Scene::load(Path::new(path), &crate::stages::registry())?;
    let store = Store::open(store);
    let outcomes = run_scene(&scene, &store, Mode::Run, &Progress::new(false))?;
    let hash = |slot: &str| {
        outcomes
            .iter()
            .find_map(|o| o.outputs.get(slot).cloned())
            .ok_or_else(|| usage(format!("benchmark scene produced no `{slot}`")))
    };
    let load = |slot: &str| -> Result<arrow_array::RecordBatch, Error> {
        Ok(crate::pipeline::parquet_io::decode(store.get_object(&hash(slot)?)?.into())?)
    };
    // The same conversion as the absorb stage, with volume scattering on.
    let e = scene.material.get("youngs_modulus_pa").ok_or_else(|| usage("benchmark material has no youngs_modulus_pa"))?;
    let bed = crate::stages::absorb::bed_from(&load("particles")?, &load("domain")?, e)?;
    let optics = crate::stages::absorb::medium_from(&load("optics_bulk")?, true)?;
    Ok((bed, optics))
}

/// What `tests/bench/mie_miepython.py` reported.
struct Miepython {
    /// `api` → case label (`x_10`) → evaluations/s.
    rates: BTreeMap<String, BTreeMap<String, f64>>,
    /// Case label → `[Q_ext, Q_sca, g]` of the JIT kernel `single_sphere`.
    values: BTreeMap<String, [f64; 3]>,
    /// "miepython 3.3.0, numba 0.68.1" (the script's first line).
    versions: String,
}

/// miepython's rates and values at size parameter `x`, from
/// `tests/bench/mie_miepython.py`, merged into `into`; nothing when miepython
/// or numba is missing. Called right after pbfsim's own children at that
/// `x`, so that on a shared machine both engines are timed under about the
/// same load.
fn miepython_rates(quick: bool, x: f64, into: &mut Option<Miepython>) {
    let Some(theirs) = miepython_run(quick, x) else { return };
    match into {
        None => *into = Some(theirs),
        Some(all) => {
            for (api, r) in theirs.rates {
                all.rates.entry(api).or_default().extend(r);
            }
            all.values.extend(theirs.values);
        }
    }
}

/// One run of `tests/bench/mie_miepython.py --x x`.
fn miepython_run(quick: bool, x: f64) -> Option<Miepython> {
    let out = std::process::Command::new("python3")
        .args(["tests/bench/mie_miepython.py", "--seconds", if quick { "0.05" } else { "0.3" }, "--x", &x.to_string()])
        .env("MIEPYTHON_USE_JIT", "1")
        .output()
        .ok()?;
    if !out.status.success() {
        tracing::warn!("miepython baseline not measured: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""));
        return None;
    }
    let mut theirs = Miepython { rates: BTreeMap::new(), values: BTreeMap::new(), versions: "versions unknown".into() };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        if let Some(v) = line.strip_prefix("# ") {
            theirs.versions = v.trim().to_string();
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
        if let (Some(api), Some(x), Some(r)) = (f.first(), num(1), num(4)) {
            let label = format!("x_{x}");
            if *api == "single_sphere" {
                if let (Some(q_ext), Some(q_sca), Some(g)) = (num(5), num(6), num(8)) {
                    theirs.values.insert(label.clone(), [q_ext, q_sca, g]);
                }
            }
            theirs.rates.entry(api.to_string()).or_default().insert(label, r);
        }
    }
    Some(theirs)
}

/// The processor's model name with its family and model numbers
/// (`/proc/cpuinfo`: a virtual machine may show only "AMD EPYC"), or "unknown".
fn cpu_model() -> String {
    let Ok(info) = std::fs::read_to_string("/proc/cpuinfo") else { return "unknown".into() };
    let field = |key: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
            .and_then(|l| l.split(':').nth(1))
            .map(|v| v.trim().to_string())
    };
    match (field("model name"), field("cpu family"), field("model")) {
        (Some(name), Some(family), Some(model)) => format!("{name} (family {family}, model {model})"),
        (Some(name), ..) => name,
        _ => "unknown".into(),
    }
}

/// The tracer's cost model from Cachegrind (valgrind's cache simulator, which
/// counts the same instructions and simulated misses on every run, unlike
/// wall-clock time): instructions, data references and first-level data
/// cache misses per ray segment. Two runs of the `absorb` case, `small` and
/// `large` rays, are differenced, so loading the bed and building the grid
/// cancel out. `None` when valgrind is missing or a run fails.
///
/// Cachegrind simulates the first-level caches of the host and the last
/// level; it does not simulate L2. "Bytes from beyond L1" is D1 misses × 64 B
/// lines. Nethercote & Seward, "Valgrind: a framework for heavyweight
/// dynamic binary instrumentation", PLDI 2007, doi:10.1145/1250734.1250746.
fn tracer_cost_model(opts: &BenchOptions, particles: u32, small: f64, large: f64) -> Option<TracerCost> {
    let run = |rays: f64| -> Option<(f64, [f64; 4])> {
        let c = case("absorb", &absorb_label(particles), 1, &[("rays", rays), ("particles", particles as f64)]);
        let json = serde_json::to_string(&c).ok()?;
        let out = std::process::Command::new("valgrind")
            .args(["--tool=cachegrind", "--cache-sim=yes", "--cachegrind-out-file=/dev/null"])
            .arg(&opts.exe)
            .args(["bench", "--case", &json, "--store"])
            .arg(&opts.store)
            .env("RAYON_NUM_THREADS", "1")
            .output()
            .ok()?;
        if !out.status.success() {
            tracing::warn!("cachegrind run failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""));
            return None;
        }
        let m: Measurement = serde_json::from_slice(&out.stdout).ok()?;
        let err = String::from_utf8_lossy(&out.stderr);
        // Summary lines: "==pid== I   refs:      871,168,019" and "D1  misses: 6,460,466 (...)".
        let count = |label: &str| -> Option<f64> {
            let line = err.lines().find(|l| l.split("== ").nth(1).is_some_and(|r| r.starts_with(label)))?;
            let v = line.split(':').nth(1)?.split_whitespace().next()?;
            v.replace(',', "").parse().ok()
        };
        let tests = m.extra.get("intersection_tests_per_segment").copied()? * m.work;
        Some((m.work, [count("I   refs")?, count("D   refs")?, count("D1  misses")?, tests]))
    };
    let (w0, a) = run(small)?;
    let (w1, b) = run(large)?;
    let segments = w1 - w0;
    (segments > 0.0).then(|| TracerCost {
        segments,
        instructions: (b[0] - a[0]) / segments,
        data_refs: (b[1] - a[1]) / segments,
        d1_misses: (b[2] - a[2]) / segments,
        tests: (b[3] - a[3]) / segments,
    })
}

/// Per-segment cost of the tracer from [`tracer_cost_model`].
struct TracerCost {
    /// Segments in the difference of the two runs.
    segments: f64,
    instructions: f64,
    data_refs: f64,
    d1_misses: f64,
    /// Ray–sphere intersection tests per segment.
    tests: f64,
}

/// Child runs per case, the fastest kept: short cases are noisy on a shared
/// virtual machine (the miepython script also keeps the best of 3).
fn repeats(suite: &str) -> usize {
    if suite == "pack" || suite == "scaling" || suite == "endtoend" { 1 } else { 3 }
}

/// The parent side: every case in a child process, then the tables.
pub fn run_all(opts: &BenchOptions) -> Result<String, Error> {
    std::fs::create_dir_all(&opts.out).map_err(usage)?;
    // Build the absorb bed and the heat inputs once, in this process, so
    // children only read them.
    let wanted = |suite: &str| opts.suites.is_empty() || opts.suites.iter().any(|s| s == suite);
    if wanted("absorb") {
        for n in ABSORB_BED_PARTICLES {
            absorb_bed(&opts.store, n)?;
        }
    }
    if wanted("heat") {
        for scene in [DEFAULT_SCENE, HEAT_EXPLICIT_SCENE, HEAT_IMPLICIT_SCENE] {
            heat_inputs(&heat_scene(scene)?, &opts.store)?;
        }
    }
    let mut results: BTreeMap<String, Vec<Measurement>> = BTreeMap::new();
    let mut liggghts_missing = crate::analysis::liggghts_pack::missing();
    let mut miepython = None;
    for c in cases(opts.quick).into_iter().filter(|c| wanted(&c.suite)) {
        if c.label == LIG_LIGGGHTS {
            if let Some(why) = &liggghts_missing {
                tracing::warn!("bench pack: LIGGGHTS column skipped: {why}");
                continue;
            }
        }
        let json = serde_json::to_string(&c).map_err(usage)?;
        let mut best: Option<Measurement> = None;
        let dem_case = c.args.contains_key("safety");
        for _ in 0..if dem_case { 1 } else { repeats(&c.suite) } {
            tracing::info!("bench {} {} at {} thread(s)", c.suite, c.label, c.threads);
            let out = std::process::Command::new(&opts.exe)
                .args(["bench", "--case", &json, "--store"])
                .arg(&opts.store)
                .env("RAYON_NUM_THREADS", c.threads.to_string())
                .output()
                .map_err(usage)?;
            if !out.status.success() && c.label == LIG_LIGGGHTS {
                // The peer failing is reported in the section, not fatal.
                let why = format!("the LIGGGHTS run failed: {}", String::from_utf8_lossy(&out.stderr).trim().lines().last().unwrap_or(""));
                tracing::warn!("bench pack: {why}");
                liggghts_missing = Some(why);
                break;
            }
            if !out.status.success() {
                return Err(usage(format!("bench case {} failed: {}", c.label, String::from_utf8_lossy(&out.stderr))));
            }
            let m: Measurement = serde_json::from_slice(&out.stdout).map_err(usage)?;
            if best.as_ref().is_none_or(|b| m.rate() > b.rate()) {
                best = Some(m);
            }
        }
        if let Some(m) = best {
            results.entry(c.suite.clone()).or_default().push(m);
        }
        if c.suite == "mie" {
            if let Some(&x) = c.args.get("x") {
                miepython_rates(opts.quick, x, &mut miepython);
            }
        }
        // A scaling case takes up to an hour: its section is rewritten
        // after every case, merged into the existing BENCH.md, so a run
        // that is cut off keeps the rows it measured.
        if c.suite == "scaling" {
            let scaling: BTreeMap<String, Vec<Measurement>> = results.iter().filter(|(s, _)| *s == "scaling").map(|(s, r)| (s.clone(), r.clone())).collect();
            let partial = Report { results: &scaling, liggghts_missing: liggghts_missing.as_deref(), miepython: miepython.as_ref() };
            write_report(opts, &partial, true)?;
        }
    }
    let done = Report { results: &results, liggghts_missing: liggghts_missing.as_deref(), miepython: miepython.as_ref() };
    write_report(opts, &done, false)
}

/// What the cases measured so far, for [`write_report`].
struct Report<'a> {
    results: &'a BTreeMap<String, Vec<Measurement>>,
    liggghts_missing: Option<&'a str>,
    miepython: Option<&'a Miepython>,
}

/// Writes the CSV tables and BENCH.md from the rows in `report`. A partial
/// suite selection, or an intermediate write (`merge`), replaces only the
/// sections of the suites in `report` in the existing file; a complete run
/// at its end writes the file afresh.
fn write_report(opts: &BenchOptions, report: &Report<'_>, merge: bool) -> Result<String, Error> {
    let (results, liggghts_missing, miepython) = (report.results, report.liggghts_missing, report.miepython);
    let mut md = String::from(
        "# Benchmarks\n\nGenerated by `make bench` (`pbfsim bench`). Every case runs in a child process of its own with\n\
         `RAYON_NUM_THREADS` set; rates are compared as ratios against a baseline measured in the same run.\n\
         Short cases (mie, absorb) keep the fastest of 3 child runs, whole depositions (pack) run once.\n\
         Machine: 2 cores; wall-clock times, so expect about ±10 % run-to-run noise.\n",
    );
    if opts.quick {
        md.push_str("\n**Quick run**: the cases are smaller than the full benchmark; numbers are indicative only.\n");
    }
    for (suite, rows) in results {
        if suite == "heat" {
            std::fs::write(opts.out.join("heat.csv"), heat_csv(rows)).map_err(usage)?;
            md.push_str("\n## heat\n\nTable: `results/bench/heat.csv` (each case in its own child process; the 2-thread ratio is against the same case at 1 thread).\n");
            md.push_str(&heat_summary(rows));
            md.push_str(&format!("- Load average (1, 5, 15 min) when the heat suite finished: {}.\n", load_average()));
            md.push_str(HEAT_OPTIMISATIONS);
            continue;
        }
        if suite == "cost" {
            md.push_str("\n## cost\n\nTable: `results/bench/cost.csv`.\n");
            md.push_str(&cost_summary(rows, opts.quick, &opts.out)?);
            continue;
        }
        if suite == "scaling" {
            md.push_str("\n## scaling\n\nTable: `results/bench/scaling.csv`.\n");
            md.push_str(&scaling_summary(rows, &opts.out)?);
            continue;
        }
        if suite == "endtoend" {
            write_endtoend_csv(rows, &opts.out)?;
            md.push_str("\n## endtoend\n\nTables: `results/bench/endtoend.csv`, `results/bench/endtoend_build_crates.csv`.\n");
            md.push_str(&endtoend_summary(rows));
            continue;
        }
        let baseline = &rows[0];
        std::fs::write(opts.out.join(format!("{suite}.csv")), csv(rows, baseline)).map_err(usage)?;
        // The LIGGGHTS comparison has its own table below.
        let (lig, rows): (Vec<Measurement>, Vec<Measurement>) = rows.iter().cloned().partition(|m| suite == "pack" && m.case.label.starts_with("lig_"));
        let rows = &rows;
        md.push_str(&format!(
            "\n## {suite}\n\nBaseline: `{}` at {} thread(s). Table: `results/bench/{suite}.csv`.\n\n| case | threads | {} per s | ratio to baseline | peak RSS (MiB) |\n|---|---|---|---|---|\n",
            baseline.case.label, baseline.case.threads, baseline.work_unit
        ));
        for m in rows {
            md.push_str(&format!(
                "| {} | {} | {:.3e} | {:.2} | {:.0} |\n",
                m.case.label,
                m.case.threads,
                m.rate(),
                m.rate() / baseline.rate(),
                m.peak_rss_bytes as f64 / 1048576.0
            ));
        }
        if suite == "absorb" {
            md.push_str(&absorb_summary(rows, opts));
        }
        if suite == "pack" && !lig.is_empty() {
            md.push_str(&liggghts_summary(&lig, liggghts_missing));
        }
        if suite == "mie" {
            md.push_str(&mie_comparison(rows, miepython, &opts.out)?);
            md.push_str(MIE_OPTIMISATIONS);
        }
    }
    let path = opts.out.parent().unwrap_or(Path::new(".")).join("BENCH.md");
    let md = if opts.suites.is_empty() && !merge {
        md
    } else {
        // A partial run replaces its suites' sections of the existing file.
        let mut old = std::fs::read_to_string(&path).unwrap_or_else(|_| md.split("\n## ").next().unwrap_or("").to_string());
        for suite in results.keys() {
            let head = format!("\n## {suite}\n");
            let section = md.find(&head).map(|a| {
                let end = md[a + 1..].find("\n## ").map_or(md.len(), |e| a + 1 + e);
                md[a..end].to_string()
            });
            let Some(section) = section else { continue };
            match old.find(&head) {
                Some(a) => {
                    let end = old[a + 1..].find("\n## ").map_or(old.len(), |e| a + 1 + e);
                    old.replace_range(a..end, &section);
                }
                None => old.push_str(&section),
            }
        }
        old
    };
    std::fs::write(&path, &md).map_err(usage)?;
    Ok(md)
}

/// The absorb suite's prose under its table: rays/s and tests per segment
/// of every case, the target of issue 14 §3 on the 20k bed, and the
/// Cachegrind cost model of each bed at 1 thread.
fn absorb_summary(rows: &[Measurement], opts: &BenchOptions) -> String {
    let mut md = String::new();
    for m in rows {
        md.push_str(&format!(
            "\n{} at {} thread(s): {:.3e} rays/s, {:.2} intersection tests per segment, {} particles.",
            m.case.label,
            m.case.threads,
            m.extra.get("rays_per_s").copied().unwrap_or(f64::NAN),
            m.extra.get("intersection_tests_per_segment").copied().unwrap_or(f64::NAN),
            m.extra.get("particles").copied().unwrap_or(f64::NAN)
        ));
    }
    md.push('\n');
    let rate = |label: &str, threads: usize| {
        rows.iter().find(|m| m.case.label == label && m.case.threads == threads).map(Measurement::rate)
    };
    let verdict = |r: f64, target: f64| if r >= target { "met" } else { "missed" };
    if let (Some(r1), Some(r2)) = (rate(&absorb_label(20_000), 1), rate(&absorb_label(20_000), 2)) {
        md.push_str(&format!(
            "\nTarget (issue 14 §3, 20k bed): ≥ 1e7 segments/s at 1 thread ({r1:.3e}: {}), ≥ 2e7 at 2 threads \
             ({r2:.3e}: {}). Load average (1, 5, 15 min) when the suite finished: {}.\n",
            verdict(r1, 1e7),
            verdict(r2, 2e7),
            load_average()
        ));
    }
    let (small, large) = if opts.quick { (200.0, 2000.0) } else { (2000.0, 20000.0) };
    md.push_str(&format!(
        "\nCost model (Cachegrind, 1 thread, {large} minus {small} rays on the same bed, so loading the bed and \
         building the grid cancel; the counts are the same on every run; Cachegrind simulates the first-level \
         caches and the last level, not L2; `perf stat` has no hardware counters on this virtual machine):\n\n\
         | bed | segments | instructions per segment | data references per segment | L1 data misses per segment \
         | bytes from beyond L1 per segment | intersection tests per segment |\n|---|---|---|---|---|---|---|\n"
    ));
    let mut any = false;
    for n in ABSORB_BED_PARTICLES {
        if !rows.iter().any(|m| m.case.label == absorb_label(n)) {
            continue;
        }
        if let Some(k) = tracer_cost_model(opts, n, small, large) {
            any = true;
            md.push_str(&format!(
                "| {} | {:.0} | {:.0} | {:.0} | {:.2} | {:.0} | {:.2} |\n",
                absorb_label(n),
                k.segments,
                k.instructions,
                k.data_refs,
                k.d1_misses,
                64.0 * k.d1_misses,
                k.tests
            ));
        }
    }
    if !any {
        md.push_str("| (not measured: valgrind is not installed or its run failed) | | | | | | |\n");
    }
    md.push_str(ABSORB_OPTIMISATIONS);
    md
}

/// `/proc/loadavg`'s first three fields (the machine is shared: timings
/// are read beside it), or "unknown".
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(", "))
        .unwrap_or_else(|| "unknown".into())
}

/// The log of the heat kernel's optimisations (issue 14 §4): what each was
/// predicted to do and what it did, measured when it was made (the command
/// and load say how). Kept here because this file is generated.
const HEAT_OPTIMISATIONS: &str = "
### Optimisations of the heat kernel

1. **h → T inversion** (`thermal::phase::EnthalpyModel::state_from_enthalpy`). Profile (`perf record -g`, 1 thread, `stages/bench/heat_explicit.toml`): 74 % of the heat stage in the inversion, 15.4 Newton iterations per call on average (53.1e6 iterations for 3.44e6 calls, counted with a temporary counter). Cause: once Newton had converged, its last step (round-off sized) rounded to zero, so the new point equalled the bracket end just set, failed the inside-the-bracket test and fell back to bisection, which then ran ~35 halvings to 1e-13 relative; in the melting range the slope was taken with φ(T) instead of φ_old and missed the latent heat (a 16× too small slope, again bisection). Fix: stop when the Newton step is below the tolerance (before the bracket test), slope from φ_old, the first residual reused. Predicted: 2 residual evaluations per call instead of ~16, the inversion from 74 % to ~15 % of the stage, the stage ~3×. Measured (old and new binaries interleaved, 3 runs each, load average 13): heat stage 3.9–6.3 s → 1.2–1.5 s at 1 thread, 2.8–4.6 s → 0.8–1.9 s at 2 threads; the inversion at 28 % of the remaining profile. Output bytes change (heat VERSION 3): largest |ΔT| 6.1e-10 K over every frame of the explicit bench scene, 7.4e-10 K on the implicit one (the old bisection stopped up to 1e-13 relative from the root; the Newton root is within round-off of the closed-form inverse, `thermal::phase` unit test).
2. **Parallel regions per step** (`thermal::integrate`). Five rayon regions per step on 2000 particles, split adaptively. Now four: the conductivities of the new temperatures are computed in the pass that inverts h; every parallel loop splits in fixed chunks (512 particles, 2048 links, independent of the thread count; each element depends on its own inputs only, so results are bit-identical at 1 and 2 threads, tests/heat_stage.rs). Predicted: a few per cent at 2 threads (fewer joins). Not separable from 1. under this load.
3. **Memory: frames streamed** (`StageIo::stream`, `parquet_io::StreamEncoder`, `store::ObjectWriter`). The stage held every frame as rows (`Vec<FrameRow>`, 48 bytes per particle and frame with padding) and then as columns (40 bytes) before the runner encoded them. Now each frame goes to the Parquet encoder as it is computed, into a temporary file of the store that becomes the artifact (same bytes, same hash; fingerprints unchanged). Predicted: −88 bytes per particle and frame (−9.0 kB/particle at 102 frames), plus the writer's buffered row group (65536 rows × 40 bytes = 2.5 MiB encoded, about twice that while it is compressed: +1.3 to +2.6 kB/particle at 2000 particles, fixed whatever the frame and particle counts), net −6.4 to −7.7 kB/particle. Measured (`pbfsim bench --case` children of the memory cases, old and new binaries on one warm store, load average 13–15): heat peak RSS 37.7 → 27.6 MiB; bytes/particle over the inputs baseline 8972 → 4964, i.e. −5.0 kB/particle (the baselines of the two binaries differ by 2.5 MiB, so ±1.3 kB/particle). What remains is the neighbour structure, the laser source's absorbed fractions and the writer's row group (listed apart in the summary line above) and the per-particle state; the 300 bytes/particle target is missed at 2000 particles by the writer's fixed buffer, which smaller row groups for `thermal_frames` would shrink at the price of new artifact bytes (a heat VERSION bump), not done.
4. **Memory: smaller row groups for the frames** (`parquet_io::row_group_rows`, heat VERSION 6). A heaptrack of the `memory_heat` child showed the streaming writer's open row group at 6.2 MB at its peak (page buffers grown by doubling plus the compressed pages), 3.1 kB/particle at 2000 particles. `thermal_frames` is now written in row groups of 8192 rows instead of 65536. Predicted: an eighth of that buffer, about −2.7 kB/particle. Measured (`memory_heat` and `memory_baseline_inputs` children, old ba889d9 and new binaries one after the other on one store): 2394 → 2081 bytes/particle over the inputs baseline, −313 bytes/particle, far less than predicted; heaptrack's peak overstated the writer's share of the RSS excess in that run. The values are unchanged; the bytes change only for runs of more than 8192 frame rows.
5. **Stability limit and peaks in parallel** (`thermal::integrate`). The minimum of m c_p / ΣH over particles (exact in any order) and the per-particle peaks and blow-up test (first failing particle by index, `position_first`) were serial loops over the particles every step; now they run in the same fixed 512-particle chunks as the other passes. The ledger's three sums stay serial, because a chunked sum would change their rounding. Predicted: a few per cent of the step loop at 2 threads. Not measured apart: no old binary was timed beside the new one in the same run, and today's host runs the same heat case 1.5× slower than on the day of the figures above. The bytes are unchanged (stage fingerprints).
6. **The step loop on a worker of the pool; three passes a step instead of six** (`thermal::integrate::run_resumable`, `StepEnd::pass`). Profile of 87f2227 (`perf record`, 2 threads, explicit bench scene): about 20 % of the samples in the kernel's scheduler (`sched_yield`, `__schedule`, futex wake-ups), 0.32 s of system time in a 1.4 s child. Every parallel pass was injected into rayon's pool from the main thread, which slept until the pass had finished, six times a step. Now the whole loop runs inside `rayon::scope`, on a worker, so each pass splits and joins inside the pool. The stability limit became a min-reduction of the coefficients' particle pass, and the enthalpy update, the h → T inversion, the conductivity, the peaks and the blow-up test became one pass (the lowest failing index is a min-reduction, so it names the same particle at any thread count). The frame callback, the hooks and the checkpoint saver must be `Send` for this; the heat stage's shared state is behind a `Mutex` instead of a `RefCell`. Predicted: most of the scheduler's share at 2 threads, a few per cent at 1. Measured (old 87f2227 and new binaries interleaved, 5 runs each, fastest run of each): step loop 2.24e7 → 2.57e7 contact updates/s at 1 thread, 3.26e7 → 4.25e7 at 2; system time of the child 0.32 → 0.05 s.
7. **Fewer divisions in the inversion; the network built in parallel** (`thermal::phase::ramp`, `ThermalSystem::build`, `losses::exposed_areas_m2`). The melting and crystallisation curves divided (T − a)/(b − a) and clamped it at every residual; outside (a, b) the clamped value is exactly 0 or 1 and is now returned without the division (unit test: same bits at and one ulp beside both ends, at ±∞ and NaN). Most of a bed is away from both ranges at every step. The gas-gap quadrature of every link and floor link and the exposed-area rays (each a function of the bed alone) now run in parallel, collected in their serial order. Predicted: a few per cent of the step loop, and the fixed cost of the stage (0.33 s at 2 threads, about a third of it) nearly halved at 2 threads. Measured (same procedure): the 0.25 s-dwell run, mostly that fixed cost, 0.328 → 0.226 s at 2 threads; the whole stage 0.665 → 0.596 s.
8. **Packed link ends** (`thermal::integrate::Runner::link_ends`). The link pass read each whole 32-byte `Link` for its two indices; it now reads them from a `Vec<[u32; 2]>`, 8 bytes a link (+38 bytes/particle at 4.8 links per particle). Predicted: the pass streams a quarter of the bytes for the indices; the gain is the share of memory traffic in the pass. Measured (same procedure, 6 runs): step loop 2.77e7 → 3.32e7 at 1 thread, 3.84e7 → 4.63e7 at 2. These two binaries carried temporary timers around the passes (the binaries of items 6 and 7 did not). Without the timers the same code runs the loop about 18 % slower, a code-generation effect (inlining or code placement) that was reproduced twice and not understood, and is not exploited: the committed code has no timers. Items 6–8 together, clean binaries (87f2227 against the final one, 8 interleaved runs): step loop 2.22e7 → 2.77e7 at 1 thread, 3.23e7 → 3.86e7 at 2; whole stage 1.08 → 0.91 s and 0.80 → 0.60 s. Artifacts unchanged: the default, explicit and implicit bench scenes hash-identical at 1 and 2 threads against 87f2227, and the stage fingerprints pass.
9. **Memory: no whole pair list for the network; per-particle tables built by columns** (`geometry::for_each_pair`, `thermal::system::near_pairs`, `stages::heat::peak_batch`). A heaptrack of the `memory_heat_tiled` child (8000 particles) put the heap's peak in the network's build: the shared `ContactPairs` list of every pair within the largest gas cutoff (40 bytes a pair, grown by doubling, 5.2 MiB) and its filtered copy (1.6 MiB). The network now takes the pairs from the same cell search (`for_each_pair`, which `ContactPairs::build` also uses) and keeps only (slot, slot, distance) of those within each pair's own cutoff. Behind it the next peak was the end of the stage: `peak_temperature` (and, with mechanics, `particle_positions` and `necks`) went through `table::from_rows`, a JSON map per row, 630 bytes per particle; they are now built column by column. Predicted: the heap's peak from the build's 6.8 MiB to the run's arrays. Measured (heaptrack peak heap, old and new binaries on one store): 9.15 → 7.46 MiB at 8000 particles, 3.09 → 3.09 MiB at 2000 (there the peak is elsewhere), so the heap's slope 1010 → 728 bytes per added particle. Artifacts unchanged (the three scenes hash-identical at 1 and 2 threads).
10. **Memory: the heap counted, and four per-particle arrays fewer** (`pbfsim::heap`, `thermal::integrate::Runner::run`). A child's peak RSS scattered by a few hundred kB, so two runs of the tiled slope gave 222 and 465 bytes/particle of state, and heaptrack's whole-process peak mixed the stage with the inputs it was handed. The binary's allocator is now a counting wrapper of the system allocator (on in benchmark children only), and each case reports the peak live heap of its work over the heap live when the work began: exact, and the same to the byte from run to run at 1 thread. Probes of the live heap through the stage (a temporary build) put the 8000-particle run's peak during the step loop, per added particle: bed 36 bytes, network 270 (links 153, two-sided adjacency 77, per-particle floor, exposed-area, mass and adjacency-start arrays 40), initial states 16, the runner's per-link arrays 153 (incl. the packed link ends, 38), its per-particle arrays 104, and about 45 bytes of the frame being encoded. Four per-particle arrays were redundant: the 32-byte loss rates per particle (recomputed, with the same function of the same area and temperature, in the serial ledger pass, for exposed particles only: the others contribute ±0, which leaves the ledger's sums bit for bit unchanged), the runner's copy of the initial states (`run_resumable` takes them by value, 16 bytes), the implicit scheme's scratch in explicit runs (8 bytes) and the stage's copy of the particle ids (4 bytes); the implicit scheme keeps one floor-and-loss conductance per particle instead of the rates. Predicted: −60 bytes/particle. Measured (`work_peak_heap_bytes` of the `memory_heat` and `memory_heat_tiled` children, the same counter built into the old code): heap slope 693 → 633 bytes per added particle (−60), the same to the byte in repeated runs. The packed link ends, 8 bytes a link, now count in the neighbour structure, which they are (they were part of the state before). Artifacts unchanged (the default, explicit and implicit scenes hash-identical at 1 and 2 threads).

Tried and not kept: packed temperatures for the neighbour gathers (no measurable change); each link's H computed at both of its ends in the particle pass instead of a separate link pass (one pass and one join fewer per step, but the loop ran 40 % slower at 1 thread); smaller parallel tasks (128 particles, 512 links; no change).
";

/// The log of the tracer's optimisations (issue 14 §3), as
/// [`HEAT_OPTIMISATIONS`].
const ABSORB_OPTIMISATIONS: &str = "
### Optimisations of the tracer

Profile (callgrind, 1 thread, 12 000 rays on a 20k random-sequential-addition bed of PA12 size, solid \
fraction 0.31, imported from CSV while the pack-built 20k bed was still being deposited; instructions per \
function, the walk kept out of line; bed loading and grid building left out): 51 % of the tracing instructions in the grid walk \
(`GridIndex::next_outside`, 516 per segment, about 1000 per call: 14 intersection tests of ~40 instructions, \
3.2 DDA steps of ~60, ~180 of set-up), 41 % in the ray kernel (409 per segment: Fresnel, normalisations, \
neighbour loops, tallies; inlined into the trace loop), 6 % in `libm::exp`, 2 % in the ChaCha8 refills. \
Of a test, the common path is 28 instructions (load, `o − c`, `b = (o − c)·d`, reject when b ≥ 0); \
76 % of the tested spheres lie ahead (b < 0) and need the second dot product; 9 % reach the square root.

1. **Reciprocal direction in the DDA set-up** (tried, reverted): 3 divisions instead of 9 per walk, the \
first cell from `p · (1/h)`. The DDA terms only choose which cells are visited; every returned number \
(floor distance, slab exit, hit distance and centre) was formed by the same operations as before, so \
outputs were bit-identical (a unit test compared 40 000 walks with the old walk bit for bit; stage \
fingerprints and the benchmark's tally digests on the 5k, 20k and 100k beds unchanged). Predicted: \
~15 instructions per segment. Measured (Cachegrind, a 20k random-sequential-addition bed of PA12 size, \
12 000 − 2000 rays): 1112 → 1099 instructions per segment (−1.3 %); wall time on the pack-built 20k bed \
(300 000 rays, 1 thread, three interleaved rounds, load average 2.7–2.8): 3.33, 2.97, 3.16e6 segments/s \
before, 3.05, 2.77, 3.05e6 after, i.e. ~5 % slower, so reverted.
2. **Sphere records in cell order** (tried, reverted): each cell entry carrying the centre of the sphere \
image reaching the cell (`centre + image · L`, the same rounding the walk used) and r², read \
sequentially in the primary tile instead of through the sphere index (a dependent random load per \
test). Bit-identical as 1. Predicted: most of the 9.3 L1 misses per segment are these loads. Measured \
(Cachegrind, with 1): random bed 1099 → 1076 instructions and 9.47 → 7.86 L1 misses per segment; \
pack-built beds 1131 → 1089 (5k), 1162 → 1119 (20k), 1306 → 1264 (100k) instructions (−3.7 %) and \
9.28 → 7.90, 9.89 → 8.23, 11.07 → 9.36 L1 misses (−15 to −17 %) per segment; last-level misses \
unchanged (0.022, 0.053, 0.112 per segment). Wall time (as in 1): 2.80, 2.78, 2.72e6 segments/s, \
~12 % slower than before: the duplicated records (32 bytes per entry, ~7 entries per sphere, ~4.5 MB \
on the 20k bed instead of 0.6 MB of sphere records) miss L2, which Cachegrind does not simulate. \
Reverted: the walk is the one of the table above.
3. **Cell size** (tried, not kept): 0.5, 0.7 and 1.4 mean diameters instead of 1 (results identical; the \
cell size only affects speed), with 1–2: 4.37, 4.70, 8.88 intersection tests per segment instead of \
6.08, but 1068, 1061, 1154 instructions and 8.25, 8.05, 8.22 L1 misses per segment instead of 1076 \
and 7.86: the saved tests are paid in DDA steps.

Why the target is missed: a segment costs ~1100 instructions, of which ~410 are the kernel's \
fixed sequence (two or three normalisations with a square root and three divisions each, the Fresnel \
square root and two divisions, `libm::exp` per inside segment, `libm::log` per refraction and scattering, \
ChaCha8 draws) that bit-identical results pin down, and ~500 the walk, whose test count (~14 per walk) \
a uniform grid does not reduce below ~4 without paying it back in steps. Reaching 1e7 segments/s per \
thread (~300 cycles per segment at 3 GHz) would need a 4-wide single-precision prefilter of the cell \
entries with an exact f64 re-test of the candidates, and a kernel with fewer divisions (multiplying by \
1/|v| changes the last bits: an absorb VERSION bump with the statistical comparison); neither was done.
";

/// The log of the Mie kernel's optimisations (issue 14 §2), as
/// [`HEAT_OPTIMISATIONS`].
const MIE_OPTIMISATIONS: &str = "
### Optimisations of the Mie kernel

0. **Profile** (session 9). `perf stat -e instructions` is not supported on this virtual machine, so instruction counts come \
from callgrind (two `pbfsim bench --case` children of different length differenced; independent of the load) and latencies \
from microbenchmarks. Old kernel: 10.0k, 12.1k, 17.5k, 42.6k, 111k, 339k instructions per evaluation at x = 10, 15, 30, 100, \
300, 1000. At x = 1000 it ran 1638 steps of the complex downward recurrence (1.54× the 1064 stored orders, from the fixed \
start max(N, |mx|) + 8|mx|^{1/3} + 16) and then the 1063 orders of coefficients in a second loop. One step of the recurrence \
(a chain: each step needs the previous one) costs 33 cycles with Smith's division, 24 with w̄·(1/|w|²), 20 with w̄/|w|² as two \
independent divisions; a real step 12.
1. **One loop for both ratio recurrences** (`optics::mie::ratios`, session 8). Profile (`perf record`, x = 1000): 98 % in \
`MieWorkspace::compute`, the hot instructions right after the divisions of the downward recurrences (a chain of \
dependent divisions each: latency-bound) and of the coefficients. The complex `uₖ(mx)` and real `uₖ(x)` chains \
ran in two loops; now one loop runs both where both are active, so the two latency chains overlap. Same \
operations, bit-identical (stage fingerprints unchanged, no optics VERSION bump). Predicted: the real chain's \
time hidden, ~10–25 %. Measured (old and new binaries interleaved, best of 3, load average 10): 1.25× at x = 10, \
1.03× at x = 100, 1.01× at x = 1000, i.e. within the noise at large x.
2. **w̄/|w|² instead of Smith's division, and the coefficients inside the downward loop** (levers a and b). The recurrence \
divides by w̄/|w|² (one |w|², two independent divisions, no branch); aₙ and bₙ share one reciprocal of |den_a|²·|den_b|², \
which also gives the Q_abs terms. Every |w|² is recorded (a min and a max per division) and checked after the loops: \
outside (2⁻⁵⁰⁰, 2⁵⁰⁰), or with a non-finite sum, the evaluation is redone with Smith's division (never on the validated \
domain, unit test). The coefficients are computed in the downward loop as uₙ₊₁(mx) appears (ψ, χ computed upward first), \
so their arithmetic can fill the chain's wait. Predicted: chain step 33 → 20 cycles, the coefficient loop hidden behind the \
chain, up to ~1.8× at x = 1000. Measured (a standalone copy of both kernels, old and new interleaved, best of 3, load \
average 2.4): 1.06, 1.07, 1.15, 1.20, 1.24, 1.30 at x = 10 … 1000. Not 1.8×: the fused loop turned out throughput-bound \
(~60 cycles and ~190 instructions per order), not latency-bound, so the chain is hidden behind the coefficients rather \
than the reverse.
3. **Fewer instructions per order.** With Pₐ = (n+1)(1/m² − 1)/x − uₙ₊₁/m and P_b = −m uₙ₊₁, aₙ = (Pₐψₙ + ψₙ₊₁)/(Pₐξₙ + ξₙ₊₁) \
(B&H eq. 4.88 with ξₙ₊₁ = (2n+1)ξₙ/x − ξₙ₋₁; numerator and denominator share Pₐψₙ): two complex products per order fewer. \
No call in the loops (a cold Smith call had made the compiler spill eight registers per order), float loop counters \
(usize → f64 costs ~8 instructions without AVX-512), one division for n(n+2)/(n+1) and (2n+1)/(n(n+1)), and aₙ, bₙ in the \
two lanes of one `Pair` so the compiler packs them into SSE2 instructions. Predicted: ~25 % fewer instructions per order. \
Measured (as 2., cumulative): 1.18, 1.20, 1.25, 1.34, 1.39, 1.43.
4. **Lentz's continued fraction for the start** (lever c). uₖ(mx) from the modified Lentz method, cut when a factor is \
within 2⁻⁵² of 1, at the latest where the former fixed start was (so never less accurate). Predicted from the term \
counts: where N + 2 > |mx| (x ≤ 30 here) 23–35 terms instead of 36–45 fixed steps, and the real ratio likewise; for \
|mx| > N the fraction started at N converges no earlier than the fixed start (489 terms against 576 at x = 1000, each \
term twice the arithmetic), so it starts at max(N + 2, ⌈|mx|⌉), where both fractions together need 59–120 terms against 59–108 fixed \
steps for the complex ratio alone, and the plain recurrence (fused with the upward ψ, χ recurrences) covers |mx| … N. Measured (as 2., cumulative): \
1.35, 1.37, 1.32, 1.36, 1.36, 1.39 — a gain at small x, none at large x, as predicted.
5. **Not done: stopping the series below round-off** (lever d). The orders are now visited from N downwards, so there is \
nothing to stop early; the only saving would be a smaller N. The orders between Wiscombe's x + 4.05x^{1/3} + 2 and \
N = x + 6x^{1/3} + 3 are not below round-off: they take the truncation error of Q_abs from 4e-9 to below 2e-12 (module \
doc of `optics::mie`), and miepython differs from pbfsim by up to 2.4e-10 on these cases for that reason. Cutting them \
would save at most 2x^{1/3} + 1 of N orders (20 % at x = 10, 2 % at x = 1000) at the cost of the documented accuracy.
Accuracy after 2.–4.: worst relative error against the double-double reference of tests/optics_mie.rs 5.8e-15 (was \
1.7e-12); largest relative change on the bench cases Q_ext 1.6e-14, Q_sca 3.1e-14, g 3.0e-15 (optics VERSION 3). \
Callgrind after 2.–4.: 8.6k, 10.4k, 15.1k, 34.6k, 85.3k, 255k instructions per evaluation (−14 % to −25 %): most of the \
gain is latency (fewer and shorter dependent divisions), not instructions. `pbfsim bench --suite mie` after 2.–4., \
miepython timed per x right after pbfsim's cases at that x (two runs, load average 3.7–5.5): 1.65 / 1.96 / 1.82 / \
1.79 / 1.81 / 1.84 and 2.03 / 1.95 / 1.83 / 1.67 / 1.94 / 1.86 × the JIT kernel at x = 10 … 1000 (target ≥ 1.5 met \
at every x; at load average 14, before the per-x timing, two runs had dipped to 1.36 at x = 100 and 1.48 at x = 1000).
";

/// The heat suite's table: the cases measure different work, so each row
/// names its unit, and the ratio is against the same case at 1 thread.
fn heat_csv(rows: &[Measurement]) -> String {
    let mut keys: Vec<String> = rows.iter().flat_map(|m| m.extra.keys().cloned()).collect();
    keys.sort();
    keys.dedup();
    let mut out = String::from("label,threads,work_unit,work,seconds,work_per_s,ratio_to_1_thread,peak_rss_mib");
    for k in &keys {
        out.push_str(&format!(",{k}"));
    }
    out.push('\n');
    for m in rows {
        let one = rows.iter().find(|b| b.case.label == m.case.label && b.case.threads == 1).map_or(f64::NAN, Measurement::rate);
        out.push_str(&format!(
            "{},{},{},{},{:.4},{:.4e},{:.3},{:.1}",
            m.case.label,
            m.case.threads,
            m.work_unit.replace(' ', "_"),
            m.work,
            m.seconds,
            m.rate(),
            m.rate() / one,
            m.peak_rss_bytes as f64 / 1048576.0
        ));
        for k in &keys {
            out.push_str(&format!(",{}", m.extra.get(k).map(|v| format!("{v:.4e}")).unwrap_or_default()));
        }
        out.push('\n');
    }
    out
}

/// The heat section's figures against the targets of issue 14.
fn heat_summary(rows: &[Measurement]) -> String {
    let by = |label: &str, threads: usize| rows.iter().find(|m| m.case.label == label && m.case.threads == threads);
    let x = |m: Option<&Measurement>, k: &str| m.and_then(|m| m.extra.get(k).copied()).unwrap_or(f64::NAN);
    // The heat targets are rates, not ratios to a peer in the same run: they
    // hold on the machine that measured them.
    let mut md = format!("\nCPU: {}.\n\n", cpu_model());
    for t in [1, 2] {
        if let Some(m) = by("default_scene_explicit", t) {
            md.push_str(&format!(
                "- Explicit, default scene without sintering and mechanics (`stages/bench/heat_explicit.toml`), {t} thread(s): heat stage {:.2} s, {:.0} steps × {:.0} links = {:.3e} contact updates/s over the whole stage; the step loop alone (the difference from the same scene with a {:.2} s dwell, {:.3} s and {:.4e} updates, which shares the network's build, the gas-gap quadrature and the reading of the inputs; each time the fastest of {} runs of its scene, the two scenes run alternately in one child) {:.3e} contact updates/s{}.\n",
                m.seconds,
                x(Some(m), "steps"),
                x(Some(m), "links"),
                m.rate(),
                x(Some(m), "short_dwell_s"),
                x(Some(m), "short_dwell_seconds"),
                x(Some(m), "short_dwell_contact_updates"),
                LOOP_REPEATS + 1,
                x(Some(m), "step_loop_contact_updates_per_s"),
                if t == 2 {
                    let (stage, lp) = (m.rate(), x(Some(m), "step_loop_contact_updates_per_s"));
                    let v = |r: f64| if r >= 5e7 { "met" } else { "missed" };
                    format!(" (target ≥ 5e7 on 2 threads: {} by the step loop, {} by the whole stage)", v(lp), v(stage))
                } else {
                    String::new()
                }
            ));
        }
    }
    if let Some(m) = by("default_scene_implicit", 1) {
        md.push_str(&format!(
            "- Implicit (backward Euler, `stages/bench/heat_implicit.toml`), 1 thread: heat stage {:.2} s, {:.0} steps, {:.1} steps/s ({:.0} factorisations).\n",
            m.seconds,
            x(Some(m), "steps"),
            m.rate(),
            x(Some(m), "factorisations")
        ));
    }
    if let Some(m) = by("faer_factorise_solve", 1) {
        md.push_str(&format!(
            "- faer sparse Cholesky on the implicit matrix's pattern ({:.0} unknowns, {:.0} lower non-zeros): symbolic {:.3e} s once, numeric factorisation {:.3e} s, solve {:.3e} s per step.\n",
            x(Some(m), "particles"),
            x(Some(m), "matrix_nnz_lower"),
            x(Some(m), "symbolic_s"),
            x(Some(m), "factorisation_s"),
            x(Some(m), "solve_s")
        ));
    }
    let base = by("memory_baseline_inputs", 1).map(|m| m.peak_rss_bytes as f64);
    let empty = by("memory_baseline_empty", 1).map(|m| m.peak_rss_bytes as f64);
    if let (Some(m), Some(b)) = (by("memory_pack", 1), empty) {
        let n = x(Some(m), "particles");
        md.push_str(&format!(
            "- Memory, pack ({n:.0} particles, fixed steps): peak RSS {:.1} MiB − empty child {:.1} MiB = {:.0} bytes/particle in all, and by the counted heap (`pbfsim::heap`) the run's peak {:.0} bytes/particle in all; the integrator's own account: per-particle state {:.0} bytes/particle (target ≤ {MEMORY_TARGET_BYTES_PER_PARTICLE}), neighbour structure {:.0} and contact history {:.0} bytes/particle ({:.2} listed pairs per particle).\n",
            m.peak_rss_bytes as f64 / 1048576.0,
            b / 1048576.0,
            (m.peak_rss_bytes as f64 - b) / n,
            x(Some(m), WORK_PEAK_HEAP) / n,
            x(Some(m), "state_bytes_per_particle"),
            x(Some(m), "neighbour_bytes_per_particle"),
            x(Some(m), "contact_history_bytes_per_particle"),
            x(Some(m), "listed_pairs_per_particle")
        ));
    }
    if let (Some(m), Some(b)) = (by("memory_heat", 1), base) {
        let n = x(Some(m), "particles");
        md.push_str(&format!(
            "- Memory, heat (`stages/bench/heat_explicit.toml`, {n:.0} particles, {:.0} steps): peak RSS {:.1} MiB − child holding the same inputs {:.1} MiB = {:.0} bytes/particle, of which the network's neighbour structure (links, adjacency and the step loop's per-link arrays) {:.0} bytes/particle, the laser source's absorbed fractions (one per absorption_map row) {:.0} bytes/particle and the Parquet writer's one buffered row group of the streamed thermal frames (at most {} rows, {:.1} MiB encoded, whatever the frame count; about twice that while a row group is compressed) {:.0} bytes/particle; the rest, {:.0} bytes/particle, is the per-particle state and allocator slack (target ≤ {MEMORY_TARGET_BYTES_PER_PARTICLE} + neighbour structure).\n",
            x(Some(m), "steps"),
            m.peak_rss_bytes as f64 / 1048576.0,
            b / 1048576.0,
            (m.peak_rss_bytes as f64 - b) / n,
            x(Some(m), "neighbour_structure_bytes_per_particle"),
            x(Some(m), "laser_source_bytes_per_particle"),
            crate::pipeline::parquet_io::row_group_rows("thermal_frames"),
            (crate::pipeline::parquet_io::row_group_rows("thermal_frames") * 40) as f64 / 1048576.0,
            x(Some(m), "frames_writer_buffer_bytes_per_particle"),
            (m.peak_rss_bytes as f64 - b) / n
                - x(Some(m), "neighbour_structure_bytes_per_particle")
                - x(Some(m), "laser_source_bytes_per_particle")
                - x(Some(m), "frames_writer_buffer_bytes_per_particle")
        ));
    }
    let rss = |label: &str| by(label, 1).map(|m| (m.peak_rss_bytes as f64, x(Some(m), "particles")));
    if let (Some((h1, n1)), Some((b1, _)), Some((h2, n2)), Some((b2, _)), Some(m2)) =
        (rss("memory_heat"), rss("memory_baseline_inputs"), rss("memory_heat_tiled"), rss("memory_baseline_inputs_tiled"), by("memory_heat_tiled", 1))
    {
        let slope = ((h2 - b2) - (h1 - b1)) / (n2 - n1);
        let neighbours = x(Some(m2), "neighbour_structure_bytes_per_particle");
        md.push_str(&format!(
            "- Memory, heat per particle by the RSS: the same bed repeated {MEMORY_COPIES} times side by side ({n2:.0} particles, heated on the original part only) takes {:.1} MiB − {:.1} MiB for its inputs; the slope between the two sizes, ((heat − inputs) at {n2:.0} − the same at {n1:.0}) / {:.0} particles, is {slope:.0} bytes per added particle, free of the fixed buffers above. Less the neighbour structure (links, two-sided adjacency, the step loop's packed link ends and its three per-link values, {:.2} links per particle, {neighbours:.0} bytes/particle) that is {:.0} bytes/particle of state. A child's peak RSS scatters by a few hundred kB from run to run (pages, allocator arenas), so this is the cross-check of the counted heap below, not the verdict.\n",
            h2 / 1048576.0,
            b2 / 1048576.0,
            n2 - n1,
            x(Some(m2), "links") / n2,
            slope - neighbours,
        ));
    }
    // The same slope by the counted heap (crate::heap): exact, and free of
    // the inputs, which were live before the work began.
    let heap = |label: &str| by(label, 1).map(|m| (x(Some(m), WORK_PEAK_HEAP), x(Some(m), "particles"), m));
    if let (Some((w1, n1, _)), Some((w2, n2, m2))) = (heap("memory_heat"), heap("memory_heat_tiled")) {
        let slope = (w2 - w1) / (n2 - n1);
        let neighbours = x(Some(m2), "neighbour_structure_bytes_per_particle");
        let state = slope - neighbours;
        md.push_str(&format!(
            "- Memory, heat per particle by the counted heap (every allocation of the child counted by a wrapper of the system allocator, `pbfsim::heap`): the stage's peak heap over its inputs is {:.2} MiB at {n1:.0} particles and {:.2} MiB at {n2:.0}, a slope of {slope:.0} bytes per added particle; less the neighbour structure ({neighbours:.0} bytes/particle) the **per-particle state is {state:.0} bytes/particle** (target ≤ {MEMORY_TARGET_BYTES_PER_PARTICLE} + neighbour structure: {}).\n",
            w1 / 1048576.0,
            w2 / 1048576.0,
            if state <= MEMORY_TARGET_BYTES_PER_PARTICLE { "met" } else { "missed" }
        ));
    }
    md
}

/// The Mie section's comparison with miepython: the ratios per size
/// parameter (target ≥ 1.5 against the JIT kernel, issue 14 §2), the machine
/// and versions they were measured with, and the largest relative difference
/// of `Q_ext`, `Q_sca`, `g` between the two engines on the same cases (our
/// values recomputed here; miepython's from its JIT kernel in the same run).
fn mie_comparison(rows: &[Measurement], theirs: Option<&Miepython>, out: &Path) -> Result<String, Error> {
    let Some(theirs) = theirs else {
        return Ok("\nmiepython baseline: not measured (install with `pip install miepython numba`).\n".into());
    };
    let mut csv = String::from(
        "x,pbfsim_evals_per_s,miepython_api_evals_per_s,miepython_jit_kernel_evals_per_s,ratio_to_api,ratio_to_jit_kernel,rel_diff_q_ext,rel_diff_q_sca,rel_diff_g\n",
    );
    let mut md = format!(
        "\nAgainst miepython with its numba JIT (`MIEPYTHON_USE_JIT=1`, warmed up, m conjugated to its n − iκ convention), same run, \
         each x timed right after pbfsim's cases at that x; \
         CPU: {}; {}; load average (1, 5, 15 min) after the comparison: {}.\n\n\
         | x | pbfsim / miepython `efficiencies_mx` | pbfsim / miepython JIT kernel `single_sphere` (target ≥ 1.5) | largest relative difference of Q_ext, Q_sca, g |\n|---|---|---|---|\n",
        cpu_model(),
        theirs.versions,
        load_average()
    );
    let mut worst: f64 = 0.0;
    let mut ws = crate::optics::mie::MieWorkspace::default();
    for m in rows {
        let api = theirs.rates.get("efficiencies_mx").and_then(|r| r.get(&m.case.label)).copied().unwrap_or(f64::NAN);
        let jit = theirs.rates.get("single_sphere").and_then(|r| r.get(&m.case.label)).copied().unwrap_or(f64::NAN);
        let x = m.case.args.get("x").copied().unwrap_or(f64::NAN);
        let ours = ws.compute(crate::optics::mie::BENCH_INDEX, x).map_err(usage)?;
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        let diff = theirs.values.get(&m.case.label).map_or([f64::NAN; 3], |t| [rel(ours.q_ext, t[0]), rel(ours.q_sca, t[1]), rel(ours.g, t[2])]);
        let largest = if diff.iter().any(|v| v.is_nan()) { f64::NAN } else { diff.iter().copied().fold(0.0, f64::max) };
        worst = worst.max(largest);
        let ratio = m.rate() / jit;
        csv.push_str(&format!("{x},{:.1},{api:.1},{jit:.1},{:.3},{ratio:.3},{:.2e},{:.2e},{:.2e}\n", m.rate(), m.rate() / api, diff[0], diff[1], diff[2]));
        md.push_str(&format!("| {x} | {:.2} | {ratio:.2} ({}) | {largest:.1e} |\n", m.rate() / api, if ratio >= 1.5 { "met" } else { "missed" }));
    }
    md.push_str(&format!(
        "\nLargest relative difference between the engines over these cases: {worst:.1e} (miepython sums Wiscombe's \
         x + 4.05x^{{1/3}} + 2 terms, pbfsim x + 6x^{{1/3}} + 3; see `optics::mie`).\n"
    ));
    std::fs::write(out.join("mie_vs_miepython.csv"), csv).map_err(usage)?;
    Ok(md)
}

// ---------------------------------------------------------------------------
// Accuracy against cost, in seconds (`--suite cost`), and stage scaling with
// particle count (`--suite scaling`). The errors of the settings are the
// validation study's (results/tables/cost_heat.csv, cost_dem.csv): they are
// deterministic and live there; only the seconds are measured here.

const TRACK_SCENE: &str = "stages/validate/track.toml";

/// The cost suite: every heat setting of the validation study's heat-cost
/// section on the laser track (`stages/validate/track.toml`, the full-scale
/// geometry), and every DEM setting of its DEM-cost section (the cohesive
/// default deposition at that section's size, 500 particles on 0.3 mm); the
/// same cases in a quick run (they are the study's settings).
pub fn cost_cases() -> Vec<Case> {
    use crate::analysis::study_cost_heat::{EXPLICIT_SAFETY, IMPLICIT_FACTORS};
    let mut out = Vec::new();
    for &f in &EXPLICIT_SAFETY {
        out.push(case("cost", &format!("heat_explicit_{f}"), 1, &[("scheme", 0.0), ("factor", f)]));
    }
    for (code, name) in [(1.0, "backward_euler"), (2.0, "crank_nicolson")] {
        for &f in &IMPLICIT_FACTORS {
            out.push(case("cost", &format!("heat_{name}_{f}"), 1, &[("scheme", code), ("factor", f)]));
        }
    }
    let d = crate::dem::PackParams::default();
    let (n, side) = (crate::analysis::study_cost_dem::SIZE.0 as f64, crate::analysis::study_cost_dem::SIZE.1 * 1e-3);
    let mut dem = |s: f64, v: f64| out.push(case("cost", &format!("dem_safety_{s}_settle_{v:e}"), 1, &[("safety", s), ("settle", v), ("particles", n), ("side_m", side)]));
    for &s in &crate::analysis::study_cost_dem::SAFETY {
        dem(s, d.settle_max_speed_m_per_s);
    }
    for &v in &crate::analysis::study_cost_dem::SETTLE_SPEED_M_PER_S {
        if v != d.settle_max_speed_m_per_s {
            dem(d.time_step_safety, v);
        }
    }
    out
}

/// One case of the cost suite, in the child.
fn run_cost_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    use crate::stages::heat::{HeatConfig, HeatParams};
    use crate::thermal::Scheme;
    if let Some(&safety) = c.args.get("safety") {
        let material = crate::stages::pack::granular_material(&Material::load(Path::new(PA12))?).map_err(usage)?;
        let side = c.args.get("side_m").copied().unwrap_or(0.6e-3);
        let params = crate::dem::PackParams {
            particle_count: c.args.get("particles").copied().unwrap_or(2000.0) as u32,
            box_x_m: side,
            box_y_m: side,
            time_step_safety: safety,
            settle_max_speed_m_per_s: c.args.get("settle").copied().unwrap_or(2e-3),
            ..Default::default()
        };
        let mut failed = None;
        let mut m = time(c.clone(), "particle steps", || match crate::dem::deposit(&params, &material, &mut |_| {}) {
            Ok(r) => (r.summary.step_count as f64 * r.summary.particle_count_inserted as f64, [("steps".to_string(), r.summary.step_count as f64)].into_iter().collect()),
            Err(e) => {
                failed = Some(e);
                (f64::NAN, BTreeMap::new())
            }
        });
        if let Some(e) = failed {
            return Err(usage(e));
        }
        m.extra.insert("particles".into(), params.particle_count as f64);
        return Ok(m);
    }
    let scheme = match c.args.get("scheme").copied().unwrap_or(0.0) as u32 {
        0 => Scheme::Explicit,
        1 => Scheme::BackwardEuler,
        _ => Scheme::CrankNicolson,
    };
    let factor = c.args.get("factor").copied().unwrap_or(1.0);
    let hs = heat_scene(TRACK_SCENE)?;
    let inputs = heat_inputs(&hs, store)?;
    let material = Material::load(Path::new(PA12))?;
    let base = crate::analysis::track_scene::TrackGeometry::of(crate::analysis::validate::Scale::Full).heat_params();
    let cfg0 = HeatConfig::new(&base, &material).map_err(usage)?;
    let (bed, modulus) = crate::stages::heat::bed_from(&inputs["particles"], &inputs["domain"]).map_err(usage)?;
    let src = crate::stages::heat::source_from(&cfg0, &bed, &inputs["absorption_map"], &inputs["absorb_summary"]).map_err(usage)?;
    let end_s = src.end_time_s() + base.dwell_time_s;
    let p: HeatParams = crate::analysis::study_cost_heat::setting_params(&base, scheme, factor, end_s);
    let cfg = HeatConfig::new(&p, &material).map_err(usage)?;
    let sys = crate::thermal::ThermalSystem::build(bed, cfg.material.clone(), cfg.network(modulus)).map_err(usage)?;
    let init = vec![crate::thermal::PhaseState { temperature_k: cfg.preheat_k, melt_fraction: 0.0 }; sys.len()];
    let mut failed = None;
    let mut m = time(c.clone(), "steps", || match crate::thermal::run(&sys, &src, &init, &cfg.run_params(end_s), &mut |_| {}) {
        Ok(s) => (s.steps as f64, [("factorisations".to_string(), s.factorisations as f64), ("links".to_string(), sys.links.len() as f64)].into_iter().collect()),
        Err(e) => {
            failed = Some(e);
            (f64::NAN, BTreeMap::new())
        }
    });
    if let Some(e) = failed {
        return Err(usage(e));
    }
    m.extra.insert("particles".into(), sys.len() as f64);
    Ok(m)
}

/// Reads `results/tables/<name>.csv` (the validation study's) as rows of named cells.
fn study_table(name: &str) -> Vec<BTreeMap<String, String>> {
    let Ok(text) = std::fs::read_to_string(format!("results/tables/{name}.csv")) else { return Vec::new() };
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(str::to_string)).collect()).collect()
}

/// The cost suite's section: the Pareto table with seconds, the errors
/// joined from the validation study's tables (full run only: the committed
/// tables are the full study's).
fn cost_summary(rows: &[Measurement], quick: bool, out: &Path) -> Result<String, Error> {
    let heat = study_table("cost_heat");
    let dem = study_table("cost_dem");
    let num = |s: Option<&String>| s.and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    let mut csv = String::from("label,work_unit,work,seconds,error_from_validation_study\n");
    let mut md = String::from(
        "\nThe settings of VALIDATION.md §7a (heat time step, explicit vs implicit, on the laser track `stages/validate/track.toml`) and §7b \
         (DEM time-step safety and settling speed), timed one per child process (fastest of 3 for heat, one run for DEM). Error: the \
         validation study's, against its reference (`results/tables/cost_heat.csv`: worst of peak rise, final field, molten volume; \
         `cost_dem.csv`: |φ − φ_ref|). Defaults: explicit safety 0.5; DEM safety 0.25, settling 2e-3 m/s. Seconds are why this is here \
         and not in VALIDATION.md: they differ run to run.\n\n| setting | work | seconds | error | on the seconds–error Pareto front |\n|---|---|---|---|---|\n",
    );
    let error_of = |m: &Measurement| -> f64 {
        if quick {
            return f64::NAN;
        }
        if let Some(&s) = m.case.args.get("safety") {
            let v = m.case.args.get("settle").copied().unwrap_or(f64::NAN);
            let reference = dem.iter().find(|r| r.get("role").map(String::as_str) == Some("reference"));
            let row = dem.iter().find(|r| r.get("role").map(String::as_str) == Some("setting") && num(r.get("time_step_safety")) == s && num(r.get("settle_max_speed_m_per_s")) == v);
            return (num(row.and_then(|r| r.get("bulk_solid_fraction"))) - num(reference.and_then(|r| r.get("bulk_solid_fraction")))).abs();
        }
        let names = ["explicit", "backward Euler", "Crank-Nicolson"];
        let scheme = names[m.case.args.get("scheme").copied().unwrap_or(0.0) as usize % 3];
        let f = m.case.args.get("factor").copied().unwrap_or(f64::NAN);
        heat.iter()
            .find(|r| r.get("scheme").map(String::as_str) == Some(scheme) && num(r.get("factor")) == f)
            .map_or(f64::NAN, |r| num(r.get("peak_rise_rel_error")).max(num(r.get("final_field_rel_l2_error"))).max(num(r.get("final_molten_volume_rel_error"))))
    };
    for family in ["heat_", "dem_"] {
        let fam: Vec<&Measurement> = rows.iter().filter(|m| m.case.label.starts_with(family)).collect();
        let settings: Vec<crate::analysis::pareto::Setting> = fam
            .iter()
            .map(|m| crate::analysis::pareto::Setting { group: family.into(), label: m.case.label.clone(), cost: m.seconds, error: error_of(m), default: false })
            .collect();
        let front = crate::analysis::pareto::front(&settings);
        for (k, m) in fam.iter().enumerate() {
            csv.push_str(&format!("{},{},{},{:.4},{:.4e}\n", m.case.label, m.work_unit.replace(' ', "_"), m.work, m.seconds, settings[k].error));
            md.push_str(&format!(
                "| {} | {:.4e} {} | {:.3} | {:.2e} | {} |\n",
                m.case.label,
                m.work,
                m.work_unit,
                m.seconds,
                settings[k].error,
                if settings[k].error.is_finite() && front.contains(&k) { "yes" } else { "" }
            ));
        }
    }
    std::fs::write(out.join("cost.csv"), csv).map_err(usage)?;
    Ok(md)
}

/// The scaling suite: the default scene (`stages/example.toml`, 20 000 rays
/// per position) at several particle counts, the box grown to keep the
/// areal density, every stage timed in one child.
pub fn scaling_cases(quick: bool) -> Vec<Case> {
    let counts: &[f64] = if quick { &[1000.0, 2000.0] } else { &[1000.0, 2000.0, 5000.0, 10000.0, 20000.0, 50000.0] };
    counts.iter().map(|&n| case("scaling", &format!("n_{n}"), 2, &[("particles", n)])).collect()
}

/// Runs the scaled default scene in a fresh store under `store`, one stage
/// more per pipeline call, so each call's time is that stage's (plus cache
/// hits of the ones before, which only read artifacts).
fn run_scaling_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    let n = c.args.get("particles").copied().unwrap_or(2000.0);
    let side_mm = 0.6 * (n / 2000.0).sqrt();
    let dir = store.join(format!("scaling_{n}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(usage)?;
    let material = std::fs::canonicalize(PA12).map_err(usage)?;
    let (c0, h) = (0.5 * side_mm, 0.15);
    let text = std::fs::read_to_string(DEFAULT_SCENE).map_err(usage)?;
    let mut t: toml::Table = toml::from_str(&text).map_err(usage)?;
    let set = |t: &mut toml::Table, sec: &str, k: &str, v: toml::Value| {
        if let Some(toml::Value::Table(s)) = t.get_mut(sec) {
            s.insert(k.into(), v);
        }
    };
    set(&mut t, "material", "file", toml::Value::String(material.to_string_lossy().into_owned()));
    set(&mut t, "pack", "particle_count", toml::Value::Integer(n as i64));
    set(&mut t, "pack", "box_x_mm", toml::Value::Float(side_mm));
    set(&mut t, "pack", "box_y_mm", toml::Value::Float(side_mm));
    set(&mut t, "absorb", "rays_per_position", toml::Value::Integer(20_000));
    set(&mut t, "absorb", "scan_start_mm", toml::Value::Array(vec![toml::Value::Float(c0 - h), toml::Value::Float(c0)]));
    set(&mut t, "absorb", "scan_end_mm", toml::Value::Array(vec![toml::Value::Float(c0 + h), toml::Value::Float(c0)]));
    let path = dir.join("scene.toml");
    std::fs::write(&path, toml::to_string(&t).map_err(usage)?).map_err(usage)?;
    let st = Store::open(&dir.join("store"));
    let full = Scene::load(&path, &crate::stages::registry())?;
    let names: Vec<&'static str> = full.plan.iter().map(|p| p.stage.name()).collect();
    let mut extra = BTreeMap::new();
    let start = std::time::Instant::now();
    for k in 1..=names.len() {
        let mut scene = Scene::load(&path, &crate::stages::registry())?;
        scene.plan.truncate(k);
        let (t0, cpu0) = (std::time::Instant::now(), process_cpu_seconds());
        let outcomes = run_scene(&scene, &st, Mode::Run, &Progress::hidden())?;
        extra.insert(format!("{}_s", names[k - 1]), t0.elapsed().as_secs_f64());
        extra.insert(format!("{}_cpu", names[k - 1]), process_cpu_seconds() - cpu0);
        // The deterministic work of the stage just run, to tell a cost per
        // step from a step count that grows with N.
        if let Some(o) = outcomes.iter().find(|o| o.stage == names[k - 1]) {
            for key in SCALING_WORK_KEYS.iter().filter_map(|(stage, key)| (*stage == o.stage).then_some(*key)) {
                if let Some(v) = o.report.get(key).and_then(serde_json::Value::as_f64) {
                    extra.insert(format!("work:{}_{key}", o.stage), v);
                }
            }
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    extra.insert("particles".into(), n);
    Ok(Measurement { case: c.clone(), work: n, work_unit: "particles".into(), seconds, peak_rss_bytes: peak_rss_bytes(), extra })
}

/// Issue 14 §5's target for `make run` cold on 2 cores, the build excluded [s].
const COLD_RUN_TARGET_S: f64 = 300.0;

/// The end-to-end suite (issue 14 §5), in the child.
/// - `default_scene`: the default scene as `make run` runs it
///   (`stages/example.toml`, every stage through the pipeline), cold in a
///   fresh store, then warm on the same store (every stage a cache hit).
/// - `cold_build`: `cargo build --release --locked --timings` of this
///   repository (the current directory) into a fresh target directory; the
///   compile time of each crate from cargo's timing report.
fn run_endtoend_case(c: &Case, store: &Path) -> Result<Measurement, Error> {
    let dir = store.join(format!("endtoend_{}", c.label));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(usage)?;
    let result = match c.label.as_str() {
        "default_scene" => endtoend_scene(c, &dir),
        "cold_build" => endtoend_build(c, &dir),
        other => Err(usage(format!("unknown endtoend case `{other}`"))),
    };
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn endtoend_scene(c: &Case, dir: &Path) -> Result<Measurement, Error> {
    let scene = Scene::load(Path::new(DEFAULT_SCENE), &crate::stages::registry())?;
    let st = Store::open(&dir.join("store"));
    let mut failed = None;
    let mut m = time(c.clone(), "scene runs", || match run_scene(&scene, &st, Mode::Run, &Progress::hidden()) {
        Ok(_) => (1.0, BTreeMap::new()),
        Err(e) => {
            failed = Some(e);
            (f64::NAN, BTreeMap::new())
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let t0 = std::time::Instant::now();
    let warm = run_scene(&scene, &st, Mode::Run, &Progress::hidden())?;
    m.extra.insert("warm_s".into(), t0.elapsed().as_secs_f64());
    m.extra.insert("warm_hits".into(), warm.iter().filter(|o| o.status == crate::pipeline::runner::Status::Hit).count() as f64);
    m.extra.insert("stages".into(), warm.len() as f64);
    Ok(m)
}

fn endtoend_build(c: &Case, dir: &Path) -> Result<Measurement, Error> {
    if !Path::new("Cargo.toml").is_file() {
        return Err(usage("the cold_build case runs in the repository root (no Cargo.toml in the current directory)"));
    }
    let target = dir.join("target");
    let mut status = None;
    let mut m = time(c.clone(), "builds", || {
        status = Some(
            std::process::Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
                .args(["build", "--release", "--locked", "--timings", "--quiet"])
                .env("CARGO_TARGET_DIR", &target)
                .status(),
        );
        (1.0, BTreeMap::new())
    });
    match status.unwrap_or_else(|| Err(std::io::Error::other("not run"))) {
        Ok(s) if s.success() => {}
        Ok(s) => return Err(usage(format!("cargo build failed ({s})"))),
        Err(e) => return Err(usage(format!("cargo could not be run: {e}"))),
    }
    // cargo's timing report holds `const UNIT_DATA = [...]`, one object per
    // compiled unit with its crate `name` and `duration` [s]; a crate's units
    // (build script, its run, the library) are summed.
    let html = std::fs::read_to_string(target.join("cargo-timings").join("cargo-timing.html")).unwrap_or_default();
    let units = html
        .split_once("const UNIT_DATA = ")
        .and_then(|(_, rest)| rest.split_once(";\n"))
        .and_then(|(json, _)| serde_json::from_str::<Vec<serde_json::Value>>(json).ok())
        .unwrap_or_default();
    let mut per_crate: BTreeMap<String, f64> = BTreeMap::new();
    for u in &units {
        if let (Some(name), Some(d)) = (u.get("name").and_then(|v| v.as_str()), u.get("duration").and_then(serde_json::Value::as_f64)) {
            *per_crate.entry(name.to_string()).or_default() += d;
        }
    }
    m.extra.insert("units".into(), units.len() as f64);
    for (name, d) in per_crate {
        m.extra.insert(format!("crate:{name}"), d);
    }
    Ok(m)
}

/// The crates of the cold build and their compile times [s], slowest first.
fn build_crates(m: &Measurement) -> Vec<(&str, f64)> {
    let mut crates: Vec<(&str, f64)> = m.extra.iter().filter_map(|(k, &v)| k.strip_prefix("crate:").map(|n| (n, v))).collect();
    crates.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(b.0)));
    crates
}

/// The end-to-end tables: one row per case (the two cases do different
/// work, so no ratio between them), and the cold build's crates.
fn write_endtoend_csv(rows: &[Measurement], out: &Path) -> Result<(), Error> {
    let mut csv = String::from("label,threads,seconds,warm_seconds,peak_rss_mib\n");
    for m in rows {
        let warm = m.extra.get("warm_s").map_or(String::new(), |w| format!("{w:.4}"));
        csv.push_str(&format!("{},{},{:.4},{warm},{:.1}\n", m.case.label, m.case.threads, m.seconds, m.peak_rss_bytes as f64 / 1048576.0));
    }
    std::fs::write(out.join("endtoend.csv"), csv).map_err(usage)?;
    if let Some(m) = rows.iter().find(|m| m.case.label == "cold_build") {
        let mut csv = String::from("crate,compile_seconds\n");
        for (name, d) in build_crates(m) {
            csv.push_str(&format!("{name},{d:.2}\n"));
        }
        std::fs::write(out.join("endtoend_build_crates.csv"), csv).map_err(usage)?;
    }
    Ok(())
}

/// The end-to-end section: the default scene cold and warm against the
/// target, and the cold build with its slowest crates.
fn endtoend_summary(rows: &[Measurement]) -> String {
    let by = |label: &str| rows.iter().find(|m| m.case.label == label);
    let mut md = format!("\nCPU: {}; 2 threads.\n\n", cpu_model());
    if let Some(m) = by("default_scene") {
        let x = |k: &str| m.extra.get(k).copied().unwrap_or(f64::NAN);
        md.push_str(&format!(
            "- The default scene (`stages/example.toml`, every stage, as `make run` runs it without the build): cold, in a fresh store, {:.1} s (target ≤ {COLD_RUN_TARGET_S:.0} s: {}); warm, again on the same store, {:.2} s ({:.0} of {:.0} stages cache hits). Per stage cold: the `scaling` section's 2000-particle row is the same scene with 20 000 rays per position.\n",
            m.seconds,
            if m.seconds <= COLD_RUN_TARGET_S { "met" } else { "missed" },
            x("warm_s"),
            x("warm_hits"),
            x("stages"),
        ));
    }
    if let Some(m) = by("cold_build") {
        let top: Vec<String> = build_crates(m)
            .iter().take(8).map(|(n, d)| format!("{n} {d:.0} s")).collect();
        md.push_str(&format!(
            "- Cold build (`cargo build --release --locked` into an empty target directory, the registry already downloaded): {:.0} s wall ({:.1} min); the crates that take longest to compile (cargo `--timings`, seconds of each crate's units, which overlap on the 2 cores): {}.\n",
            m.seconds,
            m.seconds / 60.0,
            if top.is_empty() { "not read (no timing report)".to_string() } else { top.join(", ") }
        ));
    }
    md
}

/// Report entries of each stage recorded beside its time in the scaling
/// suite: the step counts and step size that make up the work.
const SCALING_WORK_KEYS: &[(&str, &str)] = &[
    ("pack", "step_count"),
    ("pack", "time_step_s"),
    ("heat", "steps"),
    ("heat", "links"),
    ("heat", "mechanics_updates"),
    ("heat", "mechanics_sweeps"),
];

/// A Markdown table with one row per scaling case: its particle count,
/// then `cell(case, k)` under each of `heads`.
fn particle_table(heads: &[String], rows: &[Measurement], cell: impl Fn(&Measurement, usize) -> String) -> String {
    let mut md = String::from("| particles |");
    for h in heads {
        md.push_str(&format!(" {h} |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(heads.len()));
    md.push('\n');
    for m in rows {
        md.push_str(&format!("| {} |", m.work));
        for k in 0..heads.len() {
            md.push_str(&format!(" {} |", cell(m, k)));
        }
        md.push('\n');
    }
    md
}

/// Shortest stage time, at every particle count, for which the scaling
/// section fits an exponent: ten ticks of the CPU clock (USER_HZ = 100) [s].
const SCALING_RESOLVED_S: f64 = 0.1;

/// The scaling section: wall and CPU seconds per stage against particle
/// count, with the least-squares exponent of t ∝ N^b per stage.
fn scaling_summary(rows: &[Measurement], out: &Path) -> Result<String, Error> {
    let timed = |k: &&String| !k.starts_with("work:");
    let mut stages: Vec<String> = rows.iter().flat_map(|m| m.extra.keys().filter(timed).filter_map(|k| k.strip_suffix("_s").map(str::to_owned))).collect();
    stages.sort();
    stages.dedup();
    let mut work: Vec<String> = rows.iter().flat_map(|m| m.extra.keys().filter_map(|k| k.strip_prefix("work:").map(str::to_owned))).collect();
    work.sort();
    work.dedup();
    let mut csv = String::from("particles");
    for s in &stages {
        csv.push_str(&format!(",{s}_wall_s,{s}_cpu_s"));
    }
    for w in &work {
        csv.push_str(&format!(",{w}"));
    }
    csv.push('\n');
    for m in rows {
        csv.push_str(&format!("{}", m.work));
        for s in &stages {
            let (w, c) = (m.extra.get(&format!("{s}_s")), m.extra.get(&format!("{s}_cpu")));
            csv.push_str(&format!(",{:.4},{:.2}", w.copied().unwrap_or(f64::NAN), c.copied().unwrap_or(f64::NAN)));
        }
        for w in &work {
            csv.push_str(&format!(",{:e}", m.extra.get(&format!("work:{w}")).copied().unwrap_or(f64::NAN)));
        }
        csv.push('\n');
    }
    let counts: Vec<String> = rows.iter().map(|m| format!("{}", m.work)).collect();
    let mut md = format!(
        "\nThe default scene (`stages/example.toml`; 20 000 rays per position, the box grown with N to keep the areal density, the scan \
         line centred) at N = {} particles, 2 threads, all stages in one child process with a fresh store; each stage timed as one \
         more pipeline call (the ones before are cache hits). Wall seconds, and in brackets the process's CPU seconds (user + system \
         of all threads, from /proc/self/stat at USER_HZ = 100, the Linux ABI's fixed tick), which the load of other jobs disturbs \
         less than the wall time. Timings make bytes irreproducible, hence here and not in VALIDATION.md. Load average (1, 5, 15 \
         min) when the suite finished: {}.\n\n",
        counts.join(", "),
        load_average()
    );
    let heads: Vec<String> = stages.iter().map(|s| format!("{s} [s]")).collect();
    md.push_str(&particle_table(&heads, rows, |m, k| {
        let w = m.extra.get(&format!("{}_s", stages[k])).copied().unwrap_or(f64::NAN);
        match m.extra.get(&format!("{}_cpu", stages[k])) {
            Some(c) => format!("{w:.2} ({c:.2})"),
            None => format!("{w:.2}"),
        }
    }));
    for (label, suffix) in [("wall", "_s"), ("CPU", "_cpu")] {
        md.push_str(&format!("| fitted exponent b ({label} t ∝ N^b) |"));
        for s in &stages {
            let pts: Vec<(f64, f64)> = rows.iter().filter_map(|m| m.extra.get(&format!("{s}{suffix}")).map(|&t| (m.work, t))).collect();
            // CPU seconds come in ticks of 0.01 s: a stage that takes a few
            // ticks (or none) at any N has no measurable exponent.
            let resolved = pts.len() >= 2 && pts.iter().all(|p| p.1 >= SCALING_RESOLVED_S);
            md.push_str(&if resolved { format!(" {:.2} |", fit_exponent(&pts)) } else { " below resolution |".to_string() });
        }
        md.push('\n');
    }
    if !work.is_empty() {
        md.push_str("\nThe deterministic work behind these times (the stages' own reports):\n\n");
        md.push_str(&particle_table(&work, rows, |m, k| format!("{:.4e}", m.extra.get(&format!("work:{}", work[k])).copied().unwrap_or(f64::NAN))));
    }
    std::fs::write(out.join("scaling.csv"), csv).map_err(usage)?;
    Ok(md)
}

/// CPU seconds (user + system, all threads) this process has used, from
/// fields 14 and 15 of `/proc/self/stat` (proc(5)) in ticks of USER_HZ =
/// 100 per second, the value the Linux ABI fixes for this file; 0 where the
/// file cannot be read.
pub fn process_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // The command name (field 2) is in parentheses and may contain spaces.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3, so fields 14 and 15 are f[11] and f[12].
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

/// Least-squares slope of ln t against ln N.
pub fn fit_exponent(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = pts.iter().map(|&(x, y)| (libm::log(x), libm::log(y))).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = (0..lx.len()).map(|i| (lx[i] - mx) * (ly[i] - my)).sum();
    let sxx: f64 = lx.iter().map(|v| (v - mx) * (v - mx)).sum();
    sxy / sxx
}

#[cfg(test)]
mod cost_tests {
    use super::*;

    #[test]
    fn exponent_of_a_power_law() {
        let pts: Vec<(f64, f64)> = [1000.0, 2000.0, 5000.0].iter().map(|&n: &f64| (n, 3e-6 * n.powf(1.3))).collect();
        assert!((fit_exponent(&pts) - 1.3).abs() < 1e-12);
    }

    #[test]
    fn cost_cases_cover_the_study_settings() {
        let c = cost_cases();
        assert_eq!(c.iter().filter(|c| c.label.starts_with("heat_")).count(), 12);
        assert!(c.iter().any(|c| c.label == "dem_safety_0.25_settle_2e-3"));
        assert_eq!(scaling_cases(true).len(), 2);
    }

    /// Consistency check of the scaling section: a stage whose time grows as
    /// N² gets exponent 2.00, one of a few clock ticks "below resolution",
    /// and the work counts form their own table.
    #[test]
    fn scaling_section_fits_resolved_stages_only() {
        let row = |n: f64| {
            let extra: BTreeMap<String, f64> = [
                ("pack_s".to_string(), 1e-6 * n * n),
                ("pack_cpu".to_string(), 2e-6 * n * n),
                ("optics_s".to_string(), 0.01),
                ("optics_cpu".to_string(), 0.0),
                ("work:pack_step_count".to_string(), 10.0 * n),
            ]
            .into_iter()
            .collect();
            Measurement { case: case("scaling", &format!("n_{n}"), 2, &[]), work: n, work_unit: "particles".into(), seconds: 1.0, peak_rss_bytes: 0, extra }
        };
        let dir = std::env::temp_dir().join(format!("pbfsim_scaling_section_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let md = scaling_summary(&[row(1000.0), row(2000.0)], &dir).unwrap();
        let csv = std::fs::read_to_string(dir.join("scaling.csv")).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(md.contains("| fitted exponent b (wall t ∝ N^b) | below resolution | 2.00 |"), "{md}");
        assert!(md.contains("| fitted exponent b (CPU t ∝ N^b) | below resolution | 2.00 |"), "{md}");
        assert!(md.contains("| particles | pack_step_count |\n|---|---|\n| 1000 | 1.0000e4 |\n| 2000 | 2.0000e4 |"), "{md}");
        assert!(md.contains("| 2000 | 0.01 (0.00) | 4.00 (8.00) |"), "{md}");
        assert_eq!(csv.lines().next(), Some("particles,optics_wall_s,optics_cpu_s,pack_wall_s,pack_cpu_s,pack_step_count"));
    }

    #[test]
    fn process_cpu_time_grows_with_work() {
        // Consistency check of the /proc/self/stat parser: a busy loop of
        // this thread must show up as CPU time (5 ticks) well before 20 s
        // of wall time, however loaded the machine; a parser that read the
        // wrong fields (constant, or the start time) would not.
        let before = process_cpu_seconds();
        let start = std::time::Instant::now();
        let mut x = 1.0_f64;
        while process_cpu_seconds() - before < 0.05 && start.elapsed().as_secs_f64() < 20.0 {
            for _ in 0..10_000 {
                x = std::hint::black_box(libm::sin(x) + 1.0);
            }
        }
        let used = process_cpu_seconds() - before;
        assert!((0.05..10.0).contains(&used), "cpu seconds {used} after {:?}, x {x}", start.elapsed());
    }
}
