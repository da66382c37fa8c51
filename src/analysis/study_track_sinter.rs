//! Study: what the laser track does to the bed with `sintering` and
//! `mechanics` on (scene `stages/validate/track.toml`, the run of §6a): the
//! neck map, the densification map and the displacement field, each with its
//! table and verdict.
//!
//! * **Necks.** The necks of the last frame (`necks`), each as x/a₀ (neck
//!   radius over the pair radius a₀ = 2R_iR_j/(R_i+R_j) the neck law uses),
//!   against the distance of the pair's midpoint from the scan segment, with
//!   the bound of the same pair: the Pokluda neck angle reached in the whole
//!   run at the viscosity of the hotter particle's peak temperature,
//!   θ ≤ θ(τ_b), τ_b = γ t_end / (a₀ η(max(T_peak,i, T_peak,j))) (η(T)
//!   decreases with T and a neck grows at most for the whole run; Pokluda,
//!   Bellehumeur & Vlachopoulos, "Modification of Frenkel's model for
//!   sintering", *AIChE J.* 43 (1997) 3253–3256, doi:10.1002/aic.690431213).
//!   The bound uses the model's own neck law and viscosity: a consistency
//!   check of the integration against its isothermal limit, not a validation
//!   of the law.
//! * **Densification.** The bed is cut into columns along (x) and across (y)
//!   the track; each column's particles (by their initial centre) are a
//!   region whose solid fraction is the heat stage's envelope measure
//!   ([`crate::sinter::region_solid_fraction`]: sphere volume over the volume
//!   within 2R of the centres, voxels of a quarter mean radius), at the first
//!   and the last frame. The same particles in both frames, so the solid
//!   volume is conserved and only the envelope changes. With it, the
//!   envelope solid fraction of the whole sintered region from `densification`.
//!   Physics requires the heated region to densify (its solid fraction rises).
//! * **Displacement.** Each particle's displacement at the last frame
//!   (`particle_positions`) against its distance from the scan segment.
//!   Physics requires the far field not to move. Far field: particles whose
//!   centre lies more than two largest diameters (4 r_max, periodic) from the
//!   centre of every particle that sintered — motion may reach the sintered
//!   particles and the cold ones resting on them, and must stop there.
//!   Tolerance: the mechanics' settling criterion — an update stops when no
//!   particle moves by more than `mechanics_tolerance_m` in a sweep, so each
//!   update may leave up to that much unresolved, and the whole run at most
//!   N_updates × `mechanics_tolerance_m`.
//!
//! Shape: compute, then tables, figures and images, then verdict.

use super::csv::Table;
use super::render::{Field, cell_map, cut_view, top_view};
use super::svg::{Plot, Series, Style};
use super::track_scene::{TrackGeometry, heat_inputs, track_run};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, image_path, table_path, verdict};
use crate::pipeline::table::{f64s, u32s};
use crate::geometry::{Vec3, min_image_coord, wrap_coord};
use crate::sinter::{ArrheniusViscosity, ConstantViscosity, NeckLaw, Pokluda, ViscosityLaw, pair_radius_m, region_solid_fraction};
use crate::stages::heat::{DENSIFICATION_VOXELS_PER_RADIUS, ViscosityConfig};

const NECKS: &str = "track_necks";
const DENS: &str = "track_densification";
const DISP: &str = "track_displacement";
/// Width of a column of the densification grid (the box side is cut into
/// the nearest whole number of columns, at least 4) [m]: two mean diameters.
const COLUMN_M: f64 = 50e-6;
/// Slack on the neck bound (rounding of θ at full coalescence, where model and bound meet).
const NECK_SLACK: f64 = 1e-9;
/// Far field: farther than this many largest radii from every sintered particle.
const FAR_RADII: f64 = 4.0;
/// Bins of the displacement profile over the half box.
const PROFILE_BINS: usize = 15;

/// One neck of the last frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Neck {
    pub particle_i: u32,
    pub particle_j: u32,
    pub neck_radius_m: f64,
    pub pair_radius_m: f64,
    pub distance_m: f64,
    /// x/a₀ of the bound (module doc).
    pub bound: f64,
}

impl Neck {
    fn ratio(&self) -> f64 {
        self.neck_radius_m / self.pair_radius_m
    }
}

/// One column of the densification grid.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cell {
    pub x_lo_m: f64,
    pub x_hi_m: f64,
    pub y_lo_m: f64,
    pub y_hi_m: f64,
    pub distance_m: f64,
    pub particles: u32,
    pub heated_particles: u32,
    /// Every particle of the column lies in the far field.
    pub far: bool,
    pub solid_initial: f64,
    pub solid_final: f64,
}

impl Cell {
    fn change(&self) -> f64 {
        self.solid_final - self.solid_initial
    }
}

/// One particle at the last frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Moved {
    pub id: u32,
    pub distance_m: f64,
    pub displacement_m: f64,
    pub heated: bool,
    pub far: bool,
}

pub(crate) struct Data {
    pub particles: usize,
    pub end_s: f64,
    pub side_m: f64,
    pub beam_m: f64,
    pub scan_m: f64,
    pub necks: Vec<Neck>,
    pub columns: usize,
    pub cells: Vec<Cell>,
    pub moved: Vec<Moved>,
    /// `densification` first and last frame: heated particles, envelope solid fraction.
    pub heated_particles: u32,
    pub envelope_initial: f64,
    pub envelope_final: f64,
    /// Far-field distance from the sintered particles [m].
    pub far_m: f64,
    pub updates: u64,
    pub tolerance_m: f64,
    pub unconverged: u64,
    pub images: Vec<(String, Vec<u8>)>,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("laser track (sintering): {e}"))
}

/// Distance in plan of `p` from the segment x ∈ [x0, x1], y = y0, in a periodic box.
fn segment_distance(p: [f64; 2], x0: f64, x1: f64, y0: f64, box_m: [f64; 2]) -> f64 {
    let image = min_image_coord;
    let (cx, hx) = (0.5 * (x0 + x1), 0.5 * (x1 - x0));
    let ex = (image(p[0] - cx, box_m[0]).abs() - hx).max(0.0);
    let ey = image(p[1] - y0, box_m[1]);
    libm::sqrt(ex * ex + ey * ey)
}

impl Data {
    fn far(&self) -> impl Iterator<Item = &Moved> {
        self.moved.iter().filter(|m| m.far)
    }
    fn far_max_m(&self) -> f64 {
        self.far().map(|m| m.displacement_m).fold(0.0, f64::max)
    }
    fn far_tolerance_m(&self) -> f64 {
        self.updates as f64 * self.tolerance_m
    }
    /// Mean solid-fraction change of the cells holding heated particles, and of the far-field cells.
    fn heated_change(&self) -> f64 {
        let c: Vec<f64> = self.cells.iter().filter(|c| c.heated_particles > 0 && c.change().is_finite()).map(Cell::change).collect();
        if c.is_empty() { f64::NAN } else { c.iter().sum::<f64>() / c.len() as f64 }
    }
    fn far_cell_change(&self) -> f64 {
        self.cells.iter().filter(|c| c.far && c.change().is_finite()).map(|c| c.change().abs()).fold(0.0, f64::max)
    }
    fn worst_neck_bound(&self) -> f64 {
        self.necks.iter().map(|n| n.ratio() / n.bound).fold(0.0, f64::max)
    }
}

/// The sintering maps of the laser track.
pub(crate) struct TrackSinter;

impl Section for TrackSinter {
    const CHAPTER: &'static str = <super::study_track::Track as Section>::CHAPTER;
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let g = TrackGeometry::of(ctx.scale);
        let run = track_run(ctx, g.side_mm)?;
        let hp = g.heat_params();
        let hi = heat_inputs(ctx, &run, &hp)?;
        let (bed, cfg) = (&hi.bed, &hi.cfg);
        let (sc, mech) = (cfg.sintering.as_ref().ok_or_else(|| err("the track scene has no sintering"))?, cfg.mechanics.as_ref().ok_or_else(|| err("the track scene has no mechanics"))?);
        let n = bed.len();
        let ids = &bed.ids;
        let index_of = |id: u32| ids.binary_search(&id).map_err(|_| err(format!("particle {id} not in the bed")));
        let (periodic, box_m) = (bed.periodic, bed.periodic.lengths_m());

        // Scan segment.
        let summary = ctx.runner.output(&run, "absorb", "absorb_summary")?;
        let (xs, ys) = (f64s(&summary, "absorb_summary", "x_m")?, f64s(&summary, "absorb_summary", "y_m")?);
        let x0 = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let x1 = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let y0 = ys[0];
        let dist = |p: [f64; 3]| segment_distance([p[0], p[1]], x0, x1, y0, box_m);

        // Positions at the last frame.
        let pos = ctx.runner.output(&run, "heat", "particle_positions")?;
        let s = "particle_positions";
        let (pf, pid, px, py, pz, pd) = (u32s(&pos, s, "frame_index")?, u32s(&pos, s, "particle_id")?, f64s(&pos, s, "x_m")?, f64s(&pos, s, "y_m")?, f64s(&pos, s, "z_m")?, f64s(&pos, s, "displacement_m")?);
        let last = pf.iter().copied().max().ok_or_else(|| err("particle_positions is empty"))?;
        let initial: Vec<[f64; 3]> = bed.centres_m.iter().map(|c| c.to_array()).collect();
        let mut fin = vec![[f64::NAN; 3]; n];
        let mut disp = vec![f64::NAN; n];
        for r in 0..pf.len() {
            if pf[r] == last {
                let i = index_of(pid[r])?;
                fin[i] = [px[r], py[r], pz[r]];
                disp[i] = pd[r];
            }
        }
        if let Some(i) = disp.iter().position(|d| d.is_nan()) {
            return Err(err(format!("particle {} has no position in the last frame", ids[i])));
        }
        let end_s = f64s(&pos, s, "time_s")?.iter().copied().fold(0.0, f64::max);

        // Necks of the last frame, and their bounds.
        let nk = ctx.runner.output(&run, "heat", "necks")?;
        let s = "necks";
        let (nf, ni, nj, nr) = (u32s(&nk, s, "frame_index")?, u32s(&nk, s, "particle_i")?, u32s(&nk, s, "particle_j")?, f64s(&nk, s, "neck_radius_m")?);
        let neck_last = nf.iter().copied().max();
        let peak = ctx.runner.output(&run, "heat", "peak_temperature")?;
        let (kid, kt) = (u32s(&peak, "peak_temperature", "particle_id")?, f64s(&peak, "peak_temperature", "t_max_k")?);
        let mut t_peak = vec![f64::NAN; n];
        for (k, &id) in kid.iter().enumerate() {
            t_peak[index_of(id)?] = kt[k];
        }
        let eta = |t: f64| match sc.viscosity {
            ViscosityConfig::Arrhenius { reference_viscosity_pa_s, reference_temperature_k, activation_energy_j_per_mol } => {
                ArrheniusViscosity { reference_viscosity_pa_s, reference_temperature_k, activation_energy_j_per_mol }.viscosity_pa_s(t)
            }
            ViscosityConfig::Constant { viscosity_pa_s } => ConstantViscosity { viscosity_pa_s }.viscosity_pa_s(t),
        };
        let mut necks = Vec::new();
        let mut largest = vec![0.0_f64; n];
        let mut heated = vec![false; n];
        for r in 0..nf.len() {
            if Some(nf[r]) != neck_last {
                continue;
            }
            let (i, j) = (index_of(ni[r])?, index_of(nj[r])?);
            let a0 = pair_radius_m(bed.radii_m[i], bed.radii_m[j]);
            let tau = sc.surface_tension_n_per_m * end_s / (a0 * eta(t_peak[i].max(t_peak[j])));
            let bound = Pokluda.neck_ratio(Pokluda.angle_at_time(tau));
            // Midpoint in plan of the pair, c_i + ½ (c_j − c_i) (minimum image).
            let ci = bed.centres_m[i];
            let sep = periodic.separation(bed.centres_m[j], ci);
            let mid = [ci.x + 0.5 * sep.x, ci.y + 0.5 * sep.y, 0.0];
            let neck = Neck { particle_i: ni[r], particle_j: nj[r], neck_radius_m: nr[r], pair_radius_m: a0, distance_m: dist(mid), bound };
            for k in [i, j] {
                largest[k] = largest[k].max(neck.ratio());
                heated[k] = true;
            }
            necks.push(neck);
        }

        // Densification: the heat stage's envelope measure, and the column grid.
        let dn = ctx.runner.output(&run, "heat", "densification")?;
        let s = "densification";
        let (df, dh, dphi) = (u32s(&dn, s, "frame_index")?, u32s(&dn, s, "heated_particles")?, f64s(&dn, s, "solid_fraction")?);
        let first_k = (0..df.len()).min_by_key(|&k| df[k]).ok_or_else(|| err("densification is empty"))?;
        let last_k = (0..df.len()).max_by_key(|&k| df[k]).unwrap_or(first_k);
        let domain = ctx.runner.output(&run, "pack", "domain")?;
        let particles = ctx.runner.output(&run, "pack", "particles")?;
        let e_contact = crate::stages::bed::scalar("validate", &domain, "domain", "contact_youngs_modulus_pa").map_err(err)?;
        let rbed = crate::stages::absorb::bed_from(&particles, &domain, e_contact).map_err(err)?;
        if rbed.bed.ids != *ids {
            return Err(err("render bed and thermal bed list different particles"));
        }
        let fbed = {
            let b = &rbed.bed;
            let moved = crate::geometry::Bed::wrapped(b.ids.clone(), fin.iter().map(|&c| Vec3::from_array(c)).collect(), b.radii_m.clone(), b.periodic).map_err(err)?;
            crate::raytrace::OpticalBed::new(moved, rbed.contact_radius_scale)
        };
        let beam_m = g.beam_radius_um * 1e-6;

        // Far field: more than FAR_RADII largest radii from every sintered particle.
        let v3 = |p: [f64; 3]| Vec3::new(p[0], p[1], p[2]);
        let r_max = bed.max_radius_m();
        let far_m = FAR_RADII * r_max;
        let sintered: Vec<Vec3> = (0..n).filter(|&i| heated[i]).map(|i| v3(initial[i])).collect();
        let far: Vec<bool> = (0..n).map(|i| sintered.iter().all(|&c| periodic.separation(v3(initial[i]), c).norm() > far_m)).collect();

        // Columns: each column's particles (initial centre) as a region, envelope solid fraction at the first and last frame.
        let columns = ((box_m[0] / COLUMN_M).round() as usize).max(4);
        let (cw, ch) = (box_m[0] / columns as f64, box_m[1] / columns as f64);
        let column_of = |p: [f64; 3]| {
            let cx = ((wrap_coord(p[0], box_m[0]) / cw) as usize).min(columns - 1);
            let cy = ((wrap_coord(p[1], box_m[1]) / ch) as usize).min(columns - 1);
            cy * columns + cx
        };
        let col: Vec<usize> = initial.iter().map(|&p| column_of(p)).collect();
        let radii = &bed.radii_m;
        let mean_r = radii.iter().sum::<f64>() / n.max(1) as f64;
        let voxel_m = mean_r / DENSIFICATION_VOXELS_PER_RADIUS;
        let (c0, c1): (Vec<Vec3>, Vec<Vec3>) = (initial.iter().map(|&p| v3(p)).collect(), fin.iter().map(|&p| v3(p)).collect());
        let cells: Vec<Cell> = {
            use rayon::prelude::*;
            (0..columns * columns)
                .into_par_iter()
                .map(|k| {
                    let (i, j) = (k % columns, k / columns);
                    let (xl, yl) = (i as f64 * cw, j as f64 * ch);
                    let members: Vec<bool> = col.iter().map(|&c| c == k).collect();
                    let count = |f: &dyn Fn(usize) -> bool| (0..n).filter(|&q| members[q] && f(q)).count() as u32;
                    let particles = count(&|_| true);
                    Cell {
                        x_lo_m: xl,
                        x_hi_m: xl + cw,
                        y_lo_m: yl,
                        y_hi_m: yl + ch,
                        distance_m: dist([xl + 0.5 * cw, yl + 0.5 * ch, 0.0]),
                        particles,
                        heated_particles: count(&|q| heated[q]),
                        far: particles > 0 && count(&|q| !far[q]) == 0,
                        solid_initial: region_solid_fraction(&c0, radii, periodic, &members, voxel_m),
                        solid_final: region_solid_fraction(&c1, radii, periodic, &members, voxel_m),
                    }
                })
                .collect()
        };
        let moved: Vec<Moved> = (0..n).map(|i| Moved { id: ids[i], distance_m: dist(initial[i]), displacement_m: disp[i], heated: heated[i], far: far[i] }).collect();

        // The heat run's mechanics counters (its report).
        let report = ctx.runner.report(&run, "heat")?;
        let num = |k: &str| report.get(k).and_then(serde_json::Value::as_u64).ok_or_else(|| err(format!("heat report lacks `{k}`")));
        let (updates, unconverged) = (num("mechanics_updates")?, num("mechanics_unconverged_updates")?);

        // Pictures at the last frame.
        let um: Vec<f64> = disp.iter().map(|d| d * 1e6).collect();
        let dmax = um.iter().copied().fold(0.0, f64::max);
        let dfield = Field { values: &um, range: [0.0, if dmax > 0.0 { dmax } else { 1.0 }], label: "displacement [µm]" };
        let xmax = largest.iter().copied().fold(0.0, f64::max);
        let nfield = Field { values: &largest, range: [0.0, if xmax > 0.0 { xmax } else { 1.0 }], label: "largest neck x/a0 [-]" };
        let change: Vec<f64> = cells.iter().map(Cell::change).collect();
        let cmax = change.iter().copied().filter(|v| v.is_finite()).map(f64::abs).fold(0.0, f64::max);
        let cfield = Field { values: &[], range: [-cmax.max(1e-6), cmax.max(1e-6)], label: "solid frac. change [-]" };
        let png = |img: crate::analysis::render::Image| super::png::encode_rgb8(img.width as u32, img.height as u32, &img.rgb).ok_or_else(|| err("PNG encoding"));
        let at = format!("at {:.1} ms", end_s * 1e3);
        let cut = format!("cut y = {:.0} um", y0 * 1e6);
        let images = vec![
            ("track_necks_top".to_string(), png(top_view(&fbed, &nfield, &format!("top view, largest neck x/a0 {at}")).map_err(err)?)?),
            ("track_necks_cut".to_string(), png(cut_view(&fbed, &nfield, y0, &format!("{cut}, largest neck x/a0 {at}")).map_err(err)?)?),
            ("track_displacement_top".to_string(), png(top_view(&fbed, &dfield, &format!("top view, displacement {at}")).map_err(err)?)?),
            ("track_displacement_cut".to_string(), png(cut_view(&fbed, &dfield, y0, &format!("{cut}, displacement {at}")).map_err(err)?)?),
            ("track_densification_map".to_string(), png(cell_map(&change, columns, columns, box_m, &cfield, &format!("column solid fraction change, 0 to {:.1} ms", end_s * 1e3)).map_err(err)?)?),
        ];
        Ok(Data {
            particles: n,
            end_s,
            side_m: box_m[0],
            beam_m,
            scan_m: x1 - x0,
            necks,
            columns,
            cells,
            moved,
            heated_particles: dh[last_k],
            envelope_initial: dphi[first_k],
            envelope_final: dphi[last_k],
            far_m,
            updates,
            tolerance_m: mech.tolerance_m,
            unconverged,
            images,
        })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut nt = Table::new(&["particle_i", "particle_j", "neck_radius_m", "pair_radius_m", "neck_over_pair_radius", "bound_neck_over_pair_radius", "distance_from_scan_m"]);
        for k in &d.necks {
            nt.push(vec![k.particle_i.into(), k.particle_j.into(), k.neck_radius_m.into(), k.pair_radius_m.into(), k.ratio().into(), k.bound.into(), k.distance_m.into()]);
        }
        let mut dt = Table::new(&[
            "x_lo_m",
            "x_hi_m",
            "y_lo_m",
            "y_hi_m",
            "distance_from_scan_m",
            "particles",
            "sintered_particles",
            "far_field",
            "solid_fraction_initial",
            "solid_fraction_final",
            "solid_fraction_change",
        ]);
        for c in &d.cells {
            dt.push(vec![
                c.x_lo_m.into(),
                c.x_hi_m.into(),
                c.y_lo_m.into(),
                c.y_hi_m.into(),
                c.distance_m.into(),
                c.particles.into(),
                c.heated_particles.into(),
                u32::from(c.far).into(),
                c.solid_initial.into(),
                c.solid_final.into(),
                c.change().into(),
            ]);
        }
        let mut pt = Table::new(&["particle_id", "distance_from_scan_m", "displacement_m", "sintered", "far_field"]);
        for m in &d.moved {
            pt.push(vec![m.id.into(), m.distance_m.into(), m.displacement_m.into(), u32::from(m.heated).into(), u32::from(m.far).into()]);
        }
        vec![(NECKS, nt), (DENS, dt), (DISP, pt)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let um = 1e6;
        let dmax = d.moved.iter().map(|m| m.distance_m).fold(0.0, f64::max) * um;
        let vline = |x: f64, lo: f64, hi: f64| vec![(x, lo), (x, hi)];
        let xr_max = d.necks.iter().map(|n| n.ratio().max(n.bound)).fold(0.0, f64::max).max(1e-3);
        let necks = Plot {
            title: format!("Laser track: necks at {:.1} ms against the distance from the scan line", d.end_s * 1e3),
            x_label: "distance of the pair from the scan segment [µm]".into(),
            y_label: "neck radius / pair radius x/a0 [-]".into(),
            series: vec![
                Series::new("model, each neck", d.necks.iter().map(|n| (n.distance_m * um, n.ratio())).collect(), Style::Markers),
                Series::new("bound: Pokluda neck over the whole run at the pair's peak-T viscosity", d.necks.iter().map(|n| (n.distance_m * um, n.bound)).collect(), Style::Markers),
                Series::new("beam radius", vline(d.beam_m * um, 0.0, xr_max), Style::Dashed),
            ],
            x_range: Some((0.0, dmax)),
            // Room above the data for the legend.
            y_range: Some((0.0, 1.6 * xr_max)),
            ..Default::default()
        };
        // Densification against the distance from the track: columns with sintered particles, the far field, the rest.
        let pts = |f: &dyn Fn(&Cell) -> bool| d.cells.iter().filter(|c| f(c) && c.change().is_finite()).map(|c| (c.distance_m * um, c.change())).collect::<Vec<_>>();
        let dens = Plot {
            title: "Laser track: change of each column's envelope solid fraction".into(),
            x_label: "distance of the column centre from the scan segment [µm]".into(),
            y_label: "solid fraction change, last minus first frame [-]".into(),
            series: vec![
                Series::new("columns holding sintered particles", pts(&|c| c.heated_particles > 0), Style::Markers),
                Series::new("far-field columns (must not change)", pts(&|c| c.far), Style::Markers),
                Series::new("other columns", pts(&|c| c.heated_particles == 0 && !c.far), Style::Markers),
                Series::new("beam radius", vline(d.beam_m * um, pts(&|_| true).iter().map(|p| p.1).fold(0.0, f64::min), pts(&|_| true).iter().map(|p| p.1).fold(0.0, f64::max)), Style::Dashed),
                Series::new("no change", vec![(0.0, 0.0), (dmax, 0.0)], Style::Dashed),
            ],
            x_range: Some((0.0, dmax)),
            ..Default::default()
        };
        // Displacement profile: every particle, the largest per bin, the far field and its tolerance.
        let bin = (dmax / PROFILE_BINS as f64).max(1e-9);
        let mut worst = vec![0.0_f64; PROFILE_BINS];
        for m in &d.moved {
            let k = ((m.distance_m * um / bin) as usize).min(PROFILE_BINS - 1);
            worst[k] = worst[k].max(m.displacement_m * um);
        }
        let top = d.moved.iter().map(|m| m.displacement_m).fold(0.0, f64::max) * um;
        let disp = Plot {
            title: format!("Laser track: displacement at {:.1} ms against the distance from the scan line", d.end_s * 1e3),
            x_label: "distance of the particle from the scan segment [µm]".into(),
            y_label: "displacement [µm]".into(),
            series: vec![
                Series::new("particles that sintered", d.moved.iter().filter(|m| m.heated).map(|m| (m.distance_m * um, m.displacement_m * um)).collect(), Style::Markers),
                Series::new("near the sintered ones, not sintered", d.moved.iter().filter(|m| !m.heated && !m.far).map(|m| (m.distance_m * um, m.displacement_m * um)).collect(), Style::Markers),
                Series::new("far field (> 4 r_max from every sintered particle)", d.moved.iter().filter(|m| m.far).map(|m| (m.distance_m * um, m.displacement_m * um)).collect(), Style::Markers),
                Series::new("largest per distance bin", worst.iter().enumerate().map(|(k, &w)| ((k as f64 + 0.5) * bin, w)).collect(), Style::Line),
                Series::new("beam radius", vline(d.beam_m * um, 0.0, top.max(1e-3)), Style::Dashed),
                Series::new("far-field tolerance N_updates × mechanics_tolerance_m", vec![(0.0, d.far_tolerance_m() * um), (dmax, d.far_tolerance_m() * um)], Style::Dashed),
            ],
            x_range: Some((0.0, dmax)),
            y_range: Some((-0.03 * top.max(1e-3), 1.7 * top.max(1e-3))),
            ..Default::default()
        };
        vec![(NECKS, necks), (DENS, dens), (DISP, disp)]
    }

    fn images(d: &Data) -> Vec<(String, Vec<u8>)> {
        d.images.clone()
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let worst = d.worst_neck_bound();
        let ok_n = v.consistency(
            "T6",
            "laser track: every neck of the last frame below its pair's bound (Pokluda neck grown over the whole run at the viscosity of the pair's peak temperature), worst x/a0 over the bound",
            format!("{worst:.3} ({} necks)", d.necks.len()),
            "≤ 1",
            !d.necks.is_empty() && worst <= 1.0 + NECK_SLACK,
        );
        let (de, dc, far_c) = (d.envelope_final - d.envelope_initial, d.heated_change(), d.far_cell_change());
        let ok_d = v.consistency(
            "T7",
            "laser track: the track densifies — envelope solid fraction of the sintered region (heat `densification`) and the mean change of the envelope solid fraction of the columns holding sintered particles both rise",
            format!("{de:+.4} / {dc:+.4}"),
            "both > 0",
            de > 0.0 && dc > 0.0,
        );
        let (far_max, far_tol) = (d.far_max_m(), d.far_tolerance_m());
        let far_n = d.far().count();
        let ok_f = v.consistency(
            "T8",
            "laser track: the far field (particles farther than 4 r_max from every sintered particle) does not move, its largest displacement against N_updates × mechanics_tolerance_m",
            format!("{far_max:.2e} m ({far_n} particles)"),
            &format!("≤ {far_tol:.2e} m"),
            far_n > 0 && far_max <= far_tol,
        );
        let near_max = d.moved.iter().map(|m| m.displacement_m).fold(0.0, f64::max);
        let heated_n = d.moved.iter().filter(|m| m.heated).count();
        let mean_heated = d.moved.iter().filter(|m| m.heated).map(|m| m.displacement_m).sum::<f64>() / heated_n.max(1) as f64;
        let heated_cells = d.cells.iter().filter(|c| c.heated_particles > 0).count();
        let s = &mut v.text;
        s.push_str(&format!(
            "### 6b. Necks, densification and displacement of the track\n\n*Maps* what the `sintering` and `mechanics` effects do \
             to the bed of §6a ({} particles, the same run) by its last frame at {:.1} ms: the necks, the solid fraction of columns of the \
             bed and the displacement of every particle; distances are measured in plan from the {:.2} mm scan segment (periodic). \
             Tables: `{}`, `{}`, `{}`. The pictures show the bed at its last frame's positions.\n\n| | top view | cut through the scan line |\n|---|---|---|\n| largest neck x/a₀ of each particle | ![necks top]({}) | ![necks cut]({}) |\n| displacement | ![displacement top]({}) | ![displacement cut]({}) |\n\n",
            d.particles,
            d.end_s * 1e3,
            d.scan_m * 1e3,
            table_path(NECKS),
            table_path(DENS),
            table_path(DISP),
            image_path("track_necks_top"),
            image_path("track_necks_cut"),
            image_path("track_displacement_top"),
            image_path("track_displacement_cut"),
        ));
        let xr_max = d.necks.iter().map(Neck::ratio).fold(0.0, f64::max);
        s.push_str(&format!(
            "![necks]({})\n\n**Necks.** {} contacts carry a neck at the end, the largest x/a₀ = {xr_max:.3} (a₀ = 2R_iR_j/(R_i+R_j), the \
             neck law's pair radius), all within {:.0} µm of the scan segment (beam radius {:.0} µm). The reference drawn beside \
             each neck is its bound: the Pokluda neck after the whole run at the viscosity of the pair's hotter peak temperature \
             (a neck grows only while both particles are molten, and η falls with T). Worst neck over its bound **{worst:.3}** — \
             **{}**. The bound shares the model's neck law and viscosity, so this checks the time integration of the necks, not \
             the law (§5 compares the law with measured doublets).\n\n",
            figure_path(NECKS),
            d.necks.len(),
            d.necks.iter().map(|n| n.distance_m).fold(0.0, f64::max) * 1e6,
            d.beam_m * 1e6,
            verdict(ok_n),
        ));
        s.push_str(&format!(
            "![densification map]({})\n\n![densification]({})\n\n**Densification.** The bed is cut into {} × {} columns \
             of {:.0} × {:.0} µm² (the map above: the change of each, on a colour scale symmetric about 0); each column's particles \
             (by their initial centre) form a region whose solid fraction is the heat stage's envelope measure (sphere volume over \
             the volume within 2R of their centres, on voxels of a quarter mean radius), at the first and the last frame. The particles \
             are the same in both frames, so only the envelope changes: it shrinks as sintering draws centres together. The \
             {heated_cells} columns holding sintered particles change by {dc:+.4} on average; the largest change of a far-field column \
             is {far_c:.1e}. The heat stage's envelope measure of all {} sintered particles goes from {:.4} to {:.4} ({de:+.4}). \
             Physics requires the heated region to densify: both rise — **{}**. The envelope's absolute value counts its outer shell \
             and is below the bulk; only its change is meaningful.\n\n",
            image_path("track_densification_map"),
            figure_path(DENS),
            d.columns,
            d.columns,
            d.side_m / d.columns as f64 * 1e6,
            d.side_m / d.columns as f64 * 1e6,
            d.heated_particles,
            d.envelope_initial,
            d.envelope_final,
            verdict(ok_d),
        ));
        s.push_str(&format!(
            "![displacement]({})\n\n**Displacement.** The {heated_n} particles that sintered moved {:.2} µm on average, the largest \
             particle {:.2} µm. Far field: the {far_n} particles whose centre lies farther than {:.0} µm (two largest diameters) from \
             the centre of every particle that sintered: motion may reach the sintered particles and the cold ones resting on them, \
             and must stop there. Tolerance (derived from the scheme, not from this run): an update of the mechanics stops when no particle moves by more \
             than mechanics_tolerance_m = {:.0e} m in a sweep, so each of the run's {} updates may leave that much unresolved: \
             {far_tol:.2e} m in all ({} updates stopped at the sweep cap; their residual is in the heat report). Largest far-field \
             displacement {far_max:.2e} m — **{}**. This largely tests the assumption of §5b that the cold skeleton (particles that do \
             not sinter and touch the floor or each other) is immobile: the surrounding powder's rearrangement is not modelled.\n",
            figure_path(DISP),
            mean_heated * 1e6,
            near_max * 1e6,
            d.far_m * 1e6,
            d.tolerance_m,
            d.updates,
            d.unconverged,
            verdict(ok_f),
        ));
        v.assumptions.push(
            "Laser track, sintering maps: the far field starts at the heated-zone bound of §6a plus one particle diameter; its \
             tolerance is the mechanics' settling criterion summed over the run's updates. The neck bound uses the whole run as \
             the growth time."
                .into(),
        );
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_from_the_segment_wraps_and_clamps() {
        let b = [1e-3, 1e-3];
        // On the segment, beside it, beyond its end, and across the periodic edge.
        assert_eq!(segment_distance([0.5e-3, 0.5e-3], 0.25e-3, 0.75e-3, 0.5e-3, b), 0.0);
        assert!((segment_distance([0.5e-3, 0.6e-3], 0.25e-3, 0.75e-3, 0.5e-3, b) - 0.1e-3).abs() < 1e-15);
        assert!((segment_distance([0.85e-3, 0.5e-3], 0.25e-3, 0.75e-3, 0.5e-3, b) - 0.1e-3).abs() < 1e-15);
        assert!((segment_distance([0.5e-3, 0.95e-3], 0.25e-3, 0.75e-3, 0.05e-3, b) - 0.1e-3).abs() < 1e-15);
    }
}
