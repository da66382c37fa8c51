//! Accuracy against cost: the size of the periodic box. The laser track
//! (`track.toml`, same areal density, beam and scan line) in boxes of
//! several sides against the largest; the headline numbers of `analyze`
//! (peak temperature rise, melt-pool depth and width, molten volume) and
//! the absorptance, with cost in particle steps of `pack` (the dominant
//! stage; deterministic). Each box is its own deposition, so the error
//! includes realisation noise as well as the periodic images of the beam.
//! Wall time: `pbfsim bench --suite cost`.
//!
//! Shape: compute, then table, then figure, then verdict.

use super::beds::read_packing;
use super::csv::Table;
use super::pareto::{self, Setting};
use super::scenes::scalar;
use super::svg::Plot;
use super::track_scene::{TrackGeometry, track_run};
use super::validate::{Ctx, Error, Scale, Section, Verdict, figure_path, table_path, verdict};

const NAME: &str = "cost_bed";
/// Worst relative error asked of a box against the largest.
const TOLERANCE: f64 = 0.10;

/// Box sides of the scale [mm]; the last is the reference.
pub(crate) fn sides_mm(scale: Scale) -> Vec<f64> {
    match scale {
        Scale::Full => vec![0.3, 0.45, 0.6, 0.9],
        Scale::Quick => vec![0.3, 0.375, 0.45],
        Scale::Tiny => vec![0.32, 0.4],
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Row {
    pub side_mm: f64,
    pub particles: u32,
    pub particle_steps: f64,
    pub peak_k: f64,
    pub depth_m: f64,
    pub width_m: f64,
    pub volume_m3: f64,
    pub absorptance: f64,
}

pub(crate) struct Data {
    pub preheat_k: f64,
    pub default_side_mm: f64,
    pub rows: Vec<Row>,
}

impl Data {
    fn reference(&self) -> &Row {
        &self.rows[self.rows.len() - 1]
    }
    fn errors(&self, r: &Row) -> [f64; 5] {
        let q = self.reference();
        let rel = |a: f64, b: f64| if b != 0.0 { (a / b - 1.0).abs() } else { a.abs() };
        [
            rel(r.peak_k - self.preheat_k, q.peak_k - self.preheat_k),
            rel(r.depth_m, q.depth_m),
            rel(r.width_m, q.width_m),
            rel(r.volume_m3, q.volume_m3),
            rel(r.absorptance, q.absorptance),
        ]
    }
    fn settings(&self) -> Vec<Setting> {
        let n = self.rows.len().saturating_sub(1);
        self.rows[..n]
            .iter()
            .map(|r| Setting {
                group: "periodic box".into(),
                label: format!("{} mm box ({} particles)", r.side_mm, r.particles),
                cost: r.particle_steps,
                error: self.errors(r).iter().copied().fold(0.0, f64::max),
                default: r.side_mm == self.default_side_mm,
            })
            .collect()
    }
}

/// The bed-size section.
pub(crate) struct CostBed;

impl Section for CostBed {
    const CHAPTER: &'static str = "## 7. Accuracy against cost\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let g = TrackGeometry::of(ctx.scale);
        let mut rows = Vec::new();
        for side in sides_mm(ctx.scale) {
            let run = track_run(ctx, side)?;
            let p = read_packing(ctx, &run, "")?;
            let s = ctx.runner.output(&run, "analyze", "analyze_summary")?;
            let f = |k: &str| scalar(&s, "analyze_summary", k);
            rows.push(Row {
                side_mm: side,
                particles: p.particles,
                particle_steps: p.steps as f64 * p.particles as f64,
                peak_k: f("peak_temperature_k")?,
                depth_m: f("max_melt_depth_m")?,
                width_m: f("max_melt_width_m")?,
                volume_m3: f("max_molten_volume_m3")?,
                absorptance: f("mean_absorptance")?,
            });
        }
        Ok(Data { preheat_k: g.heat_params().preheat_k, default_side_mm: g.side_mm, rows })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut t = Table::new(&[
            "box_side_mm",
            "particles",
            "pack_particle_steps",
            "peak_temperature_k",
            "max_melt_depth_m",
            "max_melt_width_m",
            "max_molten_volume_m3",
            "mean_absorptance",
            "worst_rel_error_vs_largest",
        ]);
        for r in &d.rows {
            t.push(vec![
                r.side_mm.into(),
                r.particles.into(),
                r.particle_steps.into(),
                r.peak_k.into(),
                r.depth_m.into(),
                r.width_m.into(),
                r.volume_m3.into(),
                r.absorptance.into(),
                d.errors(r).iter().copied().fold(0.0, f64::max).into(),
            ]);
        }
        vec![(NAME, t)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        vec![(
            NAME,
            pareto::plot(
                format!("Periodic box size on the laser track: error vs cost (reference {} mm)", d.reference().side_mm),
                "cost: pack particle steps [-]",
                "worst relative error (peak rise, depth, width, volume, absorptance) [-]",
                &d.settings(),
                TOLERANCE,
            ),
        )]
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let s = d.settings();
        let best = pareto::cheapest_within(&s, TOLERANCE);
        let def = s.iter().find(|x| x.default).map_or(f64::NAN, |x| x.error);
        let ok = v.consistency(
            "K5",
            "bed size: the default box against the largest, worst relative error of peak rise, melt depth, width, molten volume, absorptance",
            format!("{def:.3}"),
            "≤ 0.10",
            def <= TOLERANCE,
        );
        let t = &mut v.text;
        t.push_str(&format!(
            "### 7c. Bed size: the finite periodic box against a larger one\n\n![bed size]({})\n\n*Measures* the laser track \
             (§6a, same areal density, beam and line, each box its own deposition) in periodic boxes of side {:?} mm against \
             the largest. Error: the worst relative difference of the peak temperature rise, the largest melt depth, width \
             and molten volume, and the mean absorptance; cost: particle steps of `pack` (the dominant stage; deterministic). \
             A small box lets the beam's periodic images overlap and has few grains under the beam, so the error mixes the \
             boundary effect with realisation noise. Table: `{}`.\n\n| box [mm] | particles | peak T [K] | depth [µm] | width [µm] | \
             molten volume [m³] | absorptance | peak-rise / depth / width / volume / absorptance error |\n|---|---|---|---|---|---|---|---|\n",
            figure_path(NAME),
            d.rows.iter().map(|r| r.side_mm).collect::<Vec<_>>(),
            table_path(NAME)
        ));
        for r in &d.rows {
            let e = d.errors(r);
            t.push_str(&format!(
                "| {}{} | {} | {:.1} | {:.0} | {:.0} | {:.3e} | {:.4} | {:.3} / {:.3} / {:.3} / {:.3} / {:.4} |\n",
                r.side_mm,
                if r.side_mm == d.default_side_mm { " (default)" } else { "" },
                r.particles,
                r.peak_k,
                r.depth_m * 1e6,
                r.width_m * 1e6,
                r.volume_m3,
                r.absorptance,
                e[0],
                e[1],
                e[2],
                e[3],
                e[4]
            ));
        }
        t.push_str(&format!(
            "\n{}\nCheapest box within 10 %: {}. The default box: worst error {def:.3} — **{}**.\n",
            pareto::markdown(&s, TOLERANCE, "pack particle steps"),
            best.map_or("none (no smaller box is within 10 % of the largest)".into(), |i| s[i].label.clone()),
            verdict(ok)
        ));
        v
    }
}
