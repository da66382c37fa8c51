//! Accuracy against cost: the DEM time-step safety and the settling
//! criterion of `pack` (the cohesive deposition `pack_cohesive.toml` with
//! [`SIZE`]'s 500 particles on a 0.3 mm box at the full and quick scales:
//! the reference has 4× the steps and a long settle, which at 2000 particles
//! would cost most of the study's budget; the tiny scale uses its packing size). Bulk solid fraction φ and mean
//! coordination number Z of each setting against a reference with a smaller
//! step and a stricter settling speed; cost in particle steps (steps ×
//! particles, deterministic). The seed-to-seed spread of φ and Z at the
//! default setting is the noise floor: a deposition is chaotic, so any
//! change of the step gives another realisation of the same bed. Wall time:
//! `pbfsim bench --suite cost`.
//!
//! Shape: compute, then table, then figures, then verdict.

use super::beds::read_packing;
use super::csv::Table;
use super::pareto::{self, Setting};
use super::scenes::{Overrides, SceneSpec};
use super::svg::Plot;
use super::validate::{Ctx, Error, Scale, Section, Verdict, figure_path, table_path, verdict};
use crate::dem::PackParams;

const NAME: &str = "cost_dem";
const PHI: &str = "cost_dem_solid_fraction";
const COORD: &str = "cost_dem_coordination";
/// Time-step safety factors (fractions of the Rayleigh step) at the default settling.
pub(crate) const SAFETY: [f64; 3] = [0.5, 0.25, 0.125];
/// Settling speeds [m/s] at the default safety.
pub(crate) const SETTLE_SPEED_M_PER_S: [f64; 4] = [8e-3, 4e-3, 2e-3, 1e-3];
/// The reference: safety and settling speed.
pub(crate) const REFERENCE: (f64, f64) = (0.0625, 5e-4);
/// Extra seeds at the default setting (the noise floor).
const SEEDS: [u64; 2] = [2, 3];
/// Particles and box side [mm] of the deposition (full and quick scales).
pub(crate) const SIZE: (u32, f64) = (500, 0.3);
/// Tolerances: |Δφ| and |ΔZ|.
const PHI_TOL: f64 = 0.01;
const COORD_TOL: f64 = 0.1;

#[derive(Clone, Debug)]
pub(crate) struct Row {
    pub safety: f64,
    pub settle_m_per_s: f64,
    pub seed: u64,
    pub particles: u32,
    pub steps: u64,
    pub settle_s: f64,
    pub phi: f64,
    pub coordination: f64,
}

impl Row {
    fn cost(&self) -> f64 {
        self.steps as f64 * self.particles as f64
    }
    fn label(&self) -> String {
        format!("safety {}, settle {:e} m/s", self.safety, self.settle_m_per_s)
    }
}

pub(crate) struct Data {
    pub reference: Row,
    pub rows: Vec<Row>,
    pub seeds: Vec<Row>,
}

fn spread(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    libm::sqrt(v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0).max(1.0))
}

impl Data {
    fn is_default(r: &Row) -> bool {
        let d = PackParams::default();
        r.safety == d.time_step_safety && r.settle_m_per_s == d.settle_max_speed_m_per_s && r.seed == d.seed
    }
    fn settings(&self, phi: bool) -> Vec<Setting> {
        self.rows
            .iter()
            .map(|r| Setting {
                group: if r.settle_m_per_s == PackParams::default().settle_max_speed_m_per_s && r.safety != PackParams::default().time_step_safety {
                    "time-step safety".into()
                } else {
                    "settling speed".into()
                },
                label: r.label(),
                cost: r.cost(),
                error: if phi { (r.phi - self.reference.phi).abs() } else { (r.coordination - self.reference.coordination).abs() },
                default: Self::is_default(r),
            })
            .collect()
    }
    fn default_row(&self) -> Option<&Row> {
        self.rows.iter().find(|r| Self::is_default(r))
    }
    /// Seed-to-seed standard deviation of φ and Z at the default (seed 1 and the extra seeds).
    fn noise(&self) -> (f64, f64) {
        let all: Vec<&Row> = self.default_row().into_iter().chain(&self.seeds).collect();
        (spread(&all.iter().map(|r| r.phi).collect::<Vec<_>>()), spread(&all.iter().map(|r| r.coordination).collect::<Vec<_>>()))
    }
}

/// The DEM cost section.
pub(crate) struct CostDem;

fn run_one(ctx: &mut Ctx<'_>, safety: f64, settle: f64, seed: u64) -> Result<Row, Error> {
    let (n, side) = if ctx.scale == Scale::Tiny { (ctx.spec.pack_count, ctx.spec.pack_box_mm) } else { SIZE };
    let o = Overrides::new()
        .set("pack.particle_count", n as i64)
        .set("pack.box_x_mm", side)
        .set("pack.box_y_mm", side)
        .set("pack.seed", seed as i64)
        .set("pack.time_step_safety", safety)
        .set("pack.settle_max_speed_m_per_s", settle);
    let name = format!("dem_cost_{n}_s{safety}_v{settle:e}_seed{seed}");
    let run = ctx.runner.run(SceneSpec::new(name, "pack_cohesive.toml", o.text()))?;
    let p = read_packing(ctx, &run, "")?;
    Ok(Row { safety, settle_m_per_s: settle, seed, particles: p.particles, steps: p.steps, settle_s: p.settle_s, phi: p.phi, coordination: p.coordination })
}

impl Section for CostDem {
    const CHAPTER: &'static str = "## 7. Accuracy against cost\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let d = PackParams::default();
        let reference = run_one(ctx, REFERENCE.0, REFERENCE.1, d.seed)?;
        let mut rows = Vec::new();
        for &s in &SAFETY {
            rows.push(run_one(ctx, s, d.settle_max_speed_m_per_s, d.seed)?);
        }
        for &v in &SETTLE_SPEED_M_PER_S {
            if v != d.settle_max_speed_m_per_s {
                rows.push(run_one(ctx, d.time_step_safety, v, d.seed)?);
            }
        }
        let mut seeds = Vec::new();
        for &seed in &SEEDS {
            seeds.push(run_one(ctx, d.time_step_safety, d.settle_max_speed_m_per_s, seed)?);
        }
        Ok(Data { reference, rows, seeds })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&["role", "time_step_safety", "settle_max_speed_m_per_s", "seed", "particles", "steps", "particle_steps", "settle_time_s", "bulk_solid_fraction", "mean_coordination_number"]);
        let roles = std::iter::once(("reference", &d.reference)).chain(d.rows.iter().map(|r| ("setting", r))).chain(d.seeds.iter().map(|r| ("seed", r)));
        for (role, r) in roles {
            t.push(vec![
                role.into(),
                r.safety.into(),
                r.settle_m_per_s.into(),
                r.seed.into(),
                r.particles.into(),
                r.steps.into(),
                r.cost().into(),
                r.settle_s.into(),
                r.phi.into(),
                r.coordination.into(),
            ]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let n = d.reference.particles;
        vec![
            (
                PHI,
                pareto::plot(format!("DEM step and settling ({n} particles): solid fraction error vs cost"), "cost: particle steps [-]", "|φ − φ_ref| [-]", &d.settings(true), PHI_TOL),
            ),
            (
                COORD,
                pareto::plot(format!("DEM step and settling ({n} particles): coordination error vs cost"), "cost: particle steps [-]", "|Z − Z_ref| [-]", &d.settings(false), COORD_TOL),
            ),
        ]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let (sp, sz) = (d.settings(true), d.settings(false));
        let (bp, bz) = (pareto::cheapest_within(&sp, PHI_TOL), pareto::cheapest_within(&sz, COORD_TOL));
        let (np, nz) = d.noise();
        let def = d.default_row();
        let (dp, dz) = def.map_or((f64::NAN, f64::NAN), |r| ((r.phi - d.reference.phi).abs(), (r.coordination - d.reference.coordination).abs()));
        let ok_p = v.consistency("K3", "DEM: the default step and settling give φ within 0.01 of the fine reference", format!("{dp:.4}"), "≤ 0.01", dp <= PHI_TOL);
        let ok_z = v.consistency("K4", "DEM: the default step and settling give Z within 0.1 of the fine reference", format!("{dz:.3}"), "≤ 0.1", dz <= COORD_TOL);
        let same: Vec<String> = d
            .rows
            .iter()
            .filter(|r| def.is_some_and(|x| r.settle_m_per_s != x.settle_m_per_s && r.safety == x.safety && r.steps == x.steps))
            .map(|r| format!("{:e}", r.settle_m_per_s))
            .collect();
        let binding = if same.is_empty() {
            String::new()
        } else {
            format!(
                " Settling speeds {} m/s stop the run at the same step as the default: there the speed criterion is not the one that binds (the kinetic energy per weight and the hold time end the run).",
                same.join(", ")
            )
        };
        let name = |b: Option<usize>, s: &[Setting]| b.map_or("none".to_string(), |i| format!("{} ({:.3e} particle steps)", s[i].label, s[i].cost));
        let t = &mut v.text;
        t.push_str(&format!(
            "### 7b. DEM time-step safety and settling criterion\n\n![phi]({})\n\n![coordination]({})\n\n*Measures* the bulk solid \
             fraction φ and the mean coordination number Z of the cohesive deposition (`pack_cohesive.toml`, {} particles) \
             at time-step safety factors {:?} (fraction of the Rayleigh step) and settling speeds {:?} m/s, against a \
             reference at safety {} and settling speed {:e} m/s (φ_ref = {:.4}, Z_ref = {:.3}). Cost: particle steps \
             (deterministic). A deposition is chaotic: a change of step gives another realisation, so errors below the \
             seed-to-seed spread at the default (seeds 1, {:?}: σ_φ = {np:.4}, σ_Z = {nz:.3}) are noise, not discretisation. \
             Table: `{}`.\n\nSolid fraction (tolerance 0.01):\n\n{}\nCoordination number (tolerance 0.1):\n\n{}\n\
             Cheapest within |Δφ| ≤ 0.01: {}; within |ΔZ| ≤ 0.1: {}. The default: φ {dp:.4} — **{}**, Z {dz:.3} — **{}**.{binding}\n",
            figure_path(PHI),
            figure_path(COORD),
            d.reference.particles,
            SAFETY,
            SETTLE_SPEED_M_PER_S,
            REFERENCE.0,
            REFERENCE.1,
            d.reference.phi,
            d.reference.coordination,
            SEEDS,
            table_path(NAME),
            pareto::markdown(&sp, PHI_TOL, "particle steps"),
            pareto::markdown(&sz, COORD_TOL, "particle steps"),
            name(bp, &sp),
            name(bz, &sz),
            verdict(ok_p),
            verdict(ok_z),
        ));
        v
    }
}
