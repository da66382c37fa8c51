//! Accuracy against cost: the mechanics interval and the sintering step on
//! the laser track (`track.toml` at the scale's box, its pack and absorb
//! artifacts, sintering and mechanics on). The heat stage's physics
//! ([`crate::stages::heat::simulate`]) is run with one output frame at the
//! end (so output times force no extra mechanics update) at several
//! mechanics intervals and approach tolerances (the update schedule of
//! [`crate::sinter::mechanics`], at the default heat step), several explicit
//! safety factors (the default schedule; the necks advance after every
//! thermal step, so the thermal step is the sintering step) and several
//! settling tolerances, each against a high-accuracy reference: a 100× finer
//! interval than the default, a 10× finer approach tolerance, a 1000×
//! tighter settling tolerance and a quarter of the default safety. The neck
//! error is also split into the contacts of the initial bed and the pairs
//! that met during the run, to show which part dominates.
//!
//! Error: the worst of (a) the largest distance of a particle's final centre
//! from the reference's over the reference's largest displacement, (b) the
//! largest difference of a final neck radius from the reference's over the
//! reference's largest neck radius, and (c) the relative error of the
//! sintered region's envelope solid-fraction change. Cost (deterministic):
//! mechanics updates for the schedule, thermal steps (each advancing every
//! neck) for the sintering step; sweeps in the table. Wall time: not here
//! (it would make the bytes irreproducible).
//!
//! Shape: compute, then table, then figures, then verdict.

use super::csv::Table;
use super::pareto::{self, Setting};
use super::svg::Plot;
use super::track_scene::{TrackGeometry, heat_inputs, track_run};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, table_path, verdict};
use crate::geometry::{Bed, Vec3};
use crate::sinter::MechanicsParams;
use crate::stages::heat::{HeatConfig, HeatParams, HeatResult};
use std::collections::BTreeMap;

const INTERVAL: &str = "cost_mechanics_interval";
const STEP: &str = "cost_sintering_step";
const SETTLING_NAME: &str = "cost_mechanics_settling";
/// Mechanics intervals [s], approach tolerances [m] and explicit safety factors of the settings.
pub(crate) const INTERVALS_S: [f64; 5] = [1e-4, 3e-4, 1e-3, 3e-3, 1e-2];
pub(crate) const APPROACH_M: [f64; 4] = [1e-6, 3e-7, 1e-7, 3e-8];
pub(crate) const SAFETY: [f64; 4] = [1.0, 0.5, 0.25, 0.125];
/// Settling tolerances [m] and sweep caps of the settings (the default first).
pub(crate) const SETTLING: [(f64, u32); 4] = [(1e-9, 200), (1e-10, 1000), (1e-11, 5000), (1e-12, 5000)];
/// Reference: the default interval over `REFERENCE_FINER`, the approach tolerance over
/// `REFERENCE_FINER_APPROACH`, the settling tolerance over `REFERENCE_TIGHTER`, safety × `REFERENCE_SAFETY`.
const REFERENCE_FINER: f64 = 100.0;
const REFERENCE_FINER_APPROACH: f64 = 10.0;
const REFERENCE_TIGHTER: f64 = 1000.0;
const REFERENCE_SAFETY: f64 = 0.25;
/// Worst relative error asked (the tolerance of check M1 on the mechanics of §5b).
const TOLERANCE: f64 = 0.02;

/// What a run leaves at its last frame.
struct Outcome {
    centres: Vec<Vec3>,
    /// Neck radius by (particle_i, particle_j).
    necks: BTreeMap<(u32, u32), f64>,
    densification: f64,
    max_displacement_m: f64,
    updates: u64,
    sweeps: u64,
    unconverged: u64,
    steps: u64,
    /// Necks formed at contacts made during the run.
    necks_formed: u64,
}

/// One setting against the reference.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Row {
    /// "interval", "approach", "safety" or "settling".
    pub family: &'static str,
    pub interval_s: f64,
    pub approach_tolerance_m: f64,
    pub safety: f64,
    pub tolerance_m: f64,
    pub max_sweeps: u32,
    pub updates: u64,
    pub sweeps: u64,
    pub unconverged: u64,
    pub steps: u64,
    pub position_error: f64,
    pub neck_error: f64,
    pub densification_error: f64,
    /// The neck error split: over the contacts of the initial bed, and over
    /// the pairs that came into contact during the run (in either run).
    pub neck_error_initial: f64,
    pub neck_error_formed: f64,
    pub necks_formed: u64,
}

/// One setting of the scheme.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Set {
    interval_s: f64,
    approach_m: f64,
    safety: f64,
    tolerance_m: f64,
    max_sweeps: u32,
}

impl Row {
    fn set(&self) -> Set {
        Set { interval_s: self.interval_s, approach_m: self.approach_tolerance_m, safety: self.safety, tolerance_m: self.tolerance_m, max_sweeps: self.max_sweeps }
    }

    fn error(&self) -> f64 {
        self.position_error.max(self.neck_error).max(self.densification_error)
    }
}

pub(crate) struct Data {
    pub particles: usize,
    pub end_s: f64,
    pub reference: Row,
    pub reference_densification: f64,
    pub reference_max_displacement_m: f64,
    pub rows: Vec<Row>,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("mechanics cost: {e}"))
}

fn outcome(r: HeatResult) -> Result<Outcome, Error> {
    let m = r.mechanics.ok_or_else(|| err("the run has no mechanics"))?;
    let last = m.positions.iter().map(|p| p.frame_index).max().ok_or_else(|| err("no positions"))?;
    let centres = m.positions.iter().filter(|p| p.frame_index == last).map(|p| Vec3::new(p.x_m, p.y_m, p.z_m)).collect();
    let max_displacement_m = m.positions.iter().filter(|p| p.frame_index == last).map(|p| p.displacement_m).fold(0.0, f64::max);
    let necks_rows = r.necks.ok_or_else(|| err("the run has no necks"))?;
    let nl = necks_rows.iter().map(|n| n.frame_index).max();
    let necks = necks_rows.iter().filter(|n| Some(n.frame_index) == nl).map(|n| ((n.particle_i, n.particle_j), n.neck_radius_m)).collect();
    let (first, fin) = (m.densification.first().ok_or_else(|| err("no densification"))?, m.densification.last().ok_or_else(|| err("no densification"))?);
    Ok(Outcome {
        centres,
        necks,
        densification: fin.solid_fraction - first.solid_fraction,
        max_displacement_m,
        updates: m.summary.steps,
        sweeps: m.summary.sweeps,
        unconverged: m.summary.unconverged_steps,
        steps: r.summary.steps,
        necks_formed: m.summary.necks_formed,
    })
}

/// Is the pair a contact of the initial bed (centre distance, minimum image
/// in x and y, below R_i + R_j: the rule of [`crate::sinter::touching_contacts`])?
fn initial_contact(bed: &Bed, (a, b): (u32, u32)) -> bool {
    let find = |id: u32| bed.ids.binary_search(&id).ok();
    match (find(a), find(b)) {
        (Some(p), Some(q)) => bed.periodic.separation(bed.centres_m[q], bed.centres_m[p]).norm() < bed.radii_m[p] + bed.radii_m[q],
        _ => false,
    }
}

/// The mechanics-interval and sintering-step section.
pub(crate) struct CostMech;

impl Section for CostMech {
    const CHAPTER: &'static str = <super::study_cost_heat::CostHeat as Section>::CHAPTER;
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let g = TrackGeometry::of(ctx.scale);
        let run = track_run(ctx, g.side_mm)?;
        let base = g.heat_params();
        let hi = heat_inputs(ctx, &run, &base)?;
        let end_s = hi.source.end_time_s() + base.dwell_time_s;
        let periodic = hi.bed.periodic;
        let go = |Set { interval_s, approach_m, safety, tolerance_m, max_sweeps }: Set| -> Result<Outcome, Error> {
            let p = HeatParams {
                explicit_safety: safety,
                output_interval_s: end_s,
                mechanics_interval_s: interval_s,
                mechanics_approach_tolerance_m: approach_m,
                mechanics_tolerance_m: tolerance_m,
                mechanics_max_sweeps: max_sweeps,
                ..base.clone()
            };
            let cfg = HeatConfig::new(&p, &hi.material).map_err(err)?;
            outcome(crate::stages::heat::simulate(&cfg, hi.bed.clone(), hi.modulus, None, &hi.source).map_err(err)?)
        };
        let def = Set {
            interval_s: base.mechanics_interval_s,
            approach_m: base.mechanics_approach_tolerance_m,
            safety: base.explicit_safety,
            tolerance_m: base.mechanics_tolerance_m,
            max_sweeps: base.mechanics_max_sweeps,
        };
        let ref_set = Set {
            interval_s: def.interval_s / REFERENCE_FINER,
            approach_m: def.approach_m / REFERENCE_FINER_APPROACH,
            safety: def.safety * REFERENCE_SAFETY,
            tolerance_m: def.tolerance_m / REFERENCE_TIGHTER,
            max_sweeps: 25 * def.max_sweeps,
        };
        let reference = go(ref_set)?;
        let row = |family: &'static str, set: Set, o: &Outcome| {
            let Set { interval_s, approach_m, safety, tolerance_m, max_sweeps } = set;
            let position_error = o.centres.iter().zip(&reference.centres).map(|(a, b)| periodic.separation(*a, *b).norm()).fold(0.0, f64::max) / reference.max_displacement_m;
            let largest = reference.necks.values().copied().fold(0.0, f64::max);
            let keys: std::collections::BTreeSet<&(u32, u32)> = o.necks.keys().chain(reference.necks.keys()).collect();
            let diff = |k: &(u32, u32)| (o.necks.get(k).copied().unwrap_or(0.0) - reference.necks.get(k).copied().unwrap_or(0.0)).abs() / largest;
            let (mut neck_error_initial, mut neck_error_formed) = (0.0_f64, 0.0_f64);
            for k in &keys {
                if initial_contact(&hi.bed, **k) {
                    neck_error_initial = neck_error_initial.max(diff(k));
                } else {
                    neck_error_formed = neck_error_formed.max(diff(k));
                }
            }
            let neck_error = neck_error_initial.max(neck_error_formed);
            let sep = |k: usize| periodic.separation(o.centres[k], reference.centres[k]).norm();
            if let Some(k) = (0..o.centres.len()).max_by(|&a, &b| sep(a).total_cmp(&sep(b))) {
                let p0 = hi.bed.centres_m[k];
                tracing::debug!(
                    "cost_mech {family} {interval_s:e} s, approach {approach_m:e} m, safety {safety}, tolerance {tolerance_m:e} m: worst particle {} (initial z {:.2} µm) off by {:.3} µm; displaced {:.3} µm here, {:.3} µm in the reference",
                    hi.bed.ids[k],
                    p0.z * 1e6,
                    sep(k) * 1e6,
                    periodic.separation(o.centres[k], p0).norm() * 1e6,
                    periodic.separation(reference.centres[k], p0).norm() * 1e6
                );
            }
            if let Some(k) = keys.iter().max_by(|a, b| diff(a).total_cmp(&diff(b))) {
                tracing::debug!(
                    "cost_mech {family} {interval_s:e} s, approach {approach_m:e} m, safety {safety}, tolerance {tolerance_m:e} m: worst neck {k:?} ({}) {:?} m against {:?} m in the reference",
                    if initial_contact(&hi.bed, **k) { "initial contact" } else { "formed during the run" },
                    o.necks.get(*k),
                    reference.necks.get(*k)
                );
            }
            Row {
                family,
                interval_s,
                approach_tolerance_m: approach_m,
                safety,
                tolerance_m,
                max_sweeps,
                updates: o.updates,
                sweeps: o.sweeps,
                unconverged: o.unconverged,
                steps: o.steps,
                position_error,
                neck_error,
                densification_error: (o.densification / reference.densification - 1.0).abs(),
                neck_error_initial,
                neck_error_formed,
                necks_formed: o.necks_formed,
            }
        };
        let mut settings: Vec<(&'static str, Set)> = INTERVALS_S.iter().map(|&interval_s| ("interval", Set { interval_s, ..def })).collect();
        settings.extend(APPROACH_M.iter().map(|&approach_m| ("approach", Set { approach_m, ..def })));
        settings.extend(SAFETY.iter().map(|&safety| ("safety", Set { safety, ..def })));
        settings.extend(SETTLING.iter().map(|&(tolerance_m, max_sweeps)| ("settling", Set { tolerance_m, max_sweeps, ..def })));
        let mut rows: Vec<Row> = Vec::new();
        for (family, set) in settings {
            // The default setting is one run, shown in every family.
            let same = rows.iter().find(|r| r.set() == set).copied();
            rows.push(match same {
                Some(r) => Row { family, ..r },
                None => row(family, set, &go(set)?),
            });
        }
        let reference_row = Row {
            family: "reference",
            interval_s: ref_set.interval_s,
            approach_tolerance_m: ref_set.approach_m,
            safety: ref_set.safety,
            tolerance_m: ref_set.tolerance_m,
            max_sweeps: ref_set.max_sweeps,
            updates: reference.updates,
            sweeps: reference.sweeps,
            unconverged: reference.unconverged,
            steps: reference.steps,
            position_error: 0.0,
            neck_error: 0.0,
            densification_error: 0.0,
            neck_error_initial: 0.0,
            neck_error_formed: 0.0,
            necks_formed: reference.necks_formed,
        };
        Ok(Data {
            particles: hi.bed.len(),
            end_s,
            reference: reference_row,
            reference_densification: reference.densification,
            reference_max_displacement_m: reference.max_displacement_m,
            rows,
        })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "family",
            "mechanics_interval_s",
            "mechanics_approach_tolerance_m",
            "explicit_safety",
            "mechanics_tolerance_m",
            "mechanics_max_sweeps",
            "mechanics_updates",
            "mechanics_sweeps",
            "unconverged_updates",
            "thermal_steps",
            "position_rel_error",
            "neck_radius_rel_error",
            "densification_rel_error",
            "neck_radius_rel_error_initial_contacts",
            "neck_radius_rel_error_formed_contacts",
            "necks_formed",
        ]);
        for r in std::iter::once(&d.reference).chain(&d.rows) {
            t.push(vec![
                r.family.into(),
                r.interval_s.into(),
                r.approach_tolerance_m.into(),
                r.safety.into(),
                r.tolerance_m.into(),
                r.max_sweeps.into(),
                r.updates.into(),
                r.sweeps.into(),
                r.unconverged.into(),
                r.steps.into(),
                r.position_error.into(),
                r.neck_error.into(),
                r.densification_error.into(),
                r.neck_error_initial.into(),
                r.neck_error_formed.into(),
                r.necks_formed.into(),
            ]);
        }
        vec![(INTERVAL, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let worst = "worst relative error (positions, neck radii, densification) [-]";
        vec![
            (
                SETTLING_NAME,
                pareto::plot(format!("Mechanics settling tolerance on the laser track ({} particles): error vs cost", d.particles), "cost: mechanics sweeps [-]", worst, &settings(d, "settling"), TOLERANCE),
            ),
            (
                INTERVAL,
                pareto::plot(
                    format!("Mechanics update schedule on the laser track ({} particles): error vs cost", d.particles),
                    "cost: mechanics updates [-]",
                    worst,
                    &schedule_settings(d),
                    TOLERANCE,
                ),
            ),
            (
                STEP,
                pareto::plot(format!("Sintering (thermal) step on the laser track ({} particles): error vs cost", d.particles), "cost: thermal steps, each advancing every neck [-]", worst, &settings(d, "safety"), TOLERANCE),
            ),
        ]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let (si, ss) = (schedule_settings(d), settings(d, "safety"));
        let (bi, bs) = (pareto::cheapest_within(&si, TOLERANCE), pareto::cheapest_within(&ss, TOLERANCE));
        let name = |s: &[Setting], b: Option<usize>, unit: &str| b.map_or("none".to_string(), |i| format!("{} ({} {unit})", s[i].label, s[i].cost));
        let ok_i = v.consistency(
            "K6",
            "mechanics update schedule (interval, approach tolerance) on the laser track: cheapest setting within 2 % (worst of positions, neck radii, densification) of a fine-schedule, tight-tolerance reference",
            name(&si, bi, "updates"),
            "exists",
            bi.is_some(),
        );
        let (mp, hp) = (MechanicsParams::default(), HeatParams::default());
        let def = d.rows.iter().find(|r| {
            r.family == "interval" && r.interval_s == mp.interval_s && r.approach_tolerance_m == mp.approach_tolerance_m && r.safety == hp.explicit_safety && r.tolerance_m == mp.tolerance_m
        });
        let de = def.map_or(f64::NAN, Row::error);
        let default_name = format!("interval {:e} s, approach tolerance {:e} m, explicit safety {}, settling tolerance {:e} m", mp.interval_s, mp.approach_tolerance_m, hp.explicit_safety, mp.tolerance_m);
        let ok_d = v.consistency("K7", &format!("mechanics and sintering: the default ({default_name}) within 2 % on the laser track"), format!("{de:.2e}"), "≤ 2e-2", de <= TOLERANCE);
        let ok_s = v.consistency(
            "K8",
            "sintering step on the laser track: cheapest explicit safety within 2 % of the reference",
            name(&ss, bs, "thermal steps"),
            "exists",
            bs.is_some(),
        );
        let st = settings(d, "settling");
        let (mi, ms, mt) = (pareto::markdown(&si, TOLERANCE, "mechanics updates"), pareto::markdown(&ss, TOLERANCE, "thermal steps"), pareto::markdown(&st, TOLERANCE, "mechanics sweeps"));
        // Which part of the error dominates, per family: the positions, the
        // necks of the initial contacts, the necks formed during the run, the densification.
        let parts = |r: &Row| {
            let p = [("positions", r.position_error), ("initial-contact necks", r.neck_error_initial), ("necks formed during the run", r.neck_error_formed), ("densification", r.densification_error)];
            let (name, _) = p.iter().copied().fold(("", -1.0), |a, b| if b.1 > a.1 { b } else { a });
            name
        };
        let profile = |f: &str| {
            d.rows
                .iter()
                .filter(|r| r.family == f)
                .map(|r| {
                    let label = match f {
                        "interval" => format!("{:e} s", r.interval_s),
                        "approach" => format!("{:e} m", r.approach_tolerance_m),
                        "safety" => format!("{}", r.safety),
                        _ => format!("{:e} m", r.tolerance_m),
                    };
                    format!(
                        "| {label} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} |\n",
                        r.position_error,
                        r.neck_error_initial,
                        r.neck_error_formed,
                        r.densification_error,
                        r.necks_formed,
                        parts(r)
                    )
                })
                .collect::<String>()
        };
        let split = format!(
            "Parts of the error (positions; neck radii of the initial contacts; of the necks formed during the run, {} in the \
             reference; densification):\n\n| setting | positions | initial necks | formed necks | densification | necks formed | largest |\n|---|---|---|---|---|---|---|\n{}{}{}{}",
            d.reference.necks_formed,
            profile("interval"),
            profile("approach"),
            profile("safety"),
            profile("settling")
        );
        let part = def.map_or("", parts);
        let r = &d.reference;
        v.text.push_str(&format!(
            "### 7d. Mechanics schedule, settling tolerance and sintering step\n\n![mechanics schedule]({})\n\n![sintering step]({})\n\n![settling tolerance]({})\n\n*Measures* the error \
             and cost of the `mechanics` update schedule (the longest interval between updates and the approach tolerance, the \
             growth of a neck's required centre approach that triggers an update) and of the sintering step on the laser track (§6a: \
             {} particles, {:.2} ms, sintering and mechanics on; one output frame at the end, so output times force no extra update). \
             The necks advance after every thermal step, so the sintering step is the thermal step, set here by the explicit safety \
             factor. Reference: interval {:.0e} s ({REFERENCE_FINER}× finer than the default), approach tolerance {:.0e} m \
             ({REFERENCE_FINER_APPROACH}× finer), settling tolerance {REFERENCE_TIGHTER}× tighter, safety {} — {} updates, {} sweeps, \
             {} thermal steps, {} necks formed during the run; its largest displacement {:.2} µm, its envelope solid-fraction change \
             {:+.4}. Error: the worst of the largest centre distance from the reference over its largest displacement, the largest \
             neck-radius difference over its largest neck (a neck present in one run only counts with its whole radius), and the \
             relative error of the densification. Table: `{}`. Tolerance 2 %, that of check M1 (§5b).\n\n\
             Update schedule (default heat step):\n\n{mi}\nCheapest within 2 %: {} — **{}**.\n\nSintering step (default schedule):\n\n{ms}\n\
             Cheapest within 2 %: {} — **{}**.\n\nSettling tolerance and sweep cap (default schedule and step):\n\n{mt}\n{split}\n\
             The default ({default_name}): error {de:.2e} — **{}**; its largest part is {part}. A neck's radius grows as √t at \
             first, so a neck that forms in one run and not in the other, or late, weighs with its whole young radius: the \
             neck part measures whether the same pairs meet. Wall time is not in this study (it would make the bytes irreproducible).\n",
            figure_path(INTERVAL),
            figure_path(STEP),
            figure_path(SETTLING_NAME),
            d.particles,
            d.end_s * 1e3,
            r.interval_s,
            r.approach_tolerance_m,
            r.safety,
            r.updates,
            r.sweeps,
            r.steps,
            r.necks_formed,
            d.reference_max_displacement_m * 1e6,
            d.reference_densification,
            table_path(INTERVAL),
            name(&si, bi, "updates"),
            verdict(ok_i),
            name(&ss, bs, "thermal steps"),
            verdict(ok_s),
            verdict(ok_d),
        ));
        v
    }
}

/// The interval and the approach-tolerance settings together (both cost mechanics updates).
fn schedule_settings(d: &Data) -> Vec<Setting> {
    let mut s = settings(d, "interval");
    s.extend(settings(d, "approach"));
    s
}

fn settings(d: &Data, family: &str) -> Vec<Setting> {
    let m = MechanicsParams::default();
    let h = HeatParams::default();
    d.rows
        .iter()
        .filter(|r| r.family == family)
        .map(|r| Setting {
            group: match family {
                "interval" => "mechanics interval".into(),
                "approach" => "approach tolerance".into(),
                "safety" => "explicit safety".into(),
                _ => "settling tolerance".into(),
            },
            label: match family {
                "interval" => format!("interval {:e} s", r.interval_s),
                "approach" => format!("approach tolerance {:e} m", r.approach_tolerance_m),
                "safety" => format!("safety {}", r.safety),
                _ => format!("tolerance {:e} m, at most {} sweeps", r.tolerance_m, r.max_sweeps),
            },
            cost: match family {
                "interval" | "approach" => r.updates as f64,
                "safety" => r.steps as f64,
                _ => r.sweeps as f64,
            },
            error: r.error(),
            default: r.interval_s == m.interval_s && r.approach_tolerance_m == m.approach_tolerance_m && r.safety == h.explicit_safety && r.tolerance_m == m.tolerance_m && r.max_sweeps == m.max_sweeps,
        })
        .collect()
}
