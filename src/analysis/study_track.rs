//! Study: one laser track across a PA12 bed, end to end (`pack` → `optics`
//! → `absorb` → `heat` → `analyze`, scene `stages/validate/track.toml`, the
//! default scene's bed and beam with a short dwell and fine frames).
//! Temperature snapshots (top view and cut, PNG), melt-pool depth and width
//! against time, the peak temperature along the track against the adiabatic
//! estimate, and the energy ledger against time, each with its verdict.
//!
//! The adiabatic estimate: at a Péclet number Pe = v w / α ≫ 1 heat moves
//! much less than a beam radius while the beam passes, so each particle's
//! peak is close to the state it reaches holding all the energy it absorbed,
//! h(T_peak) = h(T₀) + E_i / m_i, with E_i = ∫ P A_i(t) dt from the
//! absorption map and h the material's enthalpy (sensible + latent). This is
//! the Rosenthal moving-source solution's high-Pe limit (no lateral
//! conduction) for a volumetric source; D. Rosenthal, "The theory of moving
//! sources of heat and its application to metal treatments", Trans. ASME 68
//! (1946) 849–866. It shares the absorption map and the enthalpy with the
//! model and tests the time integration, conduction and losses; it is not an
//! independent test of the absorption.
//!
//! Shape: compute, then tables, figures and images, then verdict.

use super::csv::Table;
use super::render::{Field, cut_view, top_view};
use super::svg::{Plot, Series, Style};
use super::track_scene::{LedgerRow, TrackGeometry, heat_inputs, ledger_rows, track_run};
use super::validate::{Ctx, Error, Section, Verdict, figure_path, image_path, table_path, verdict};
use crate::pipeline::table::{f64s, u32s};
use crate::thermal::{EnthalpyModel, PhaseState, TempFunction};

const MELT: &str = "track_melt_pool";
const PEAK: &str = "track_peak_temperature";
const LEDGER: &str = "track_energy_ledger";
const SNAP: &str = "track_snapshots";
/// Ledger closure asked of every frame (relative to the laser input so far).
const LEDGER_TOL: f64 = 1e-9;
/// Peak temperature rise of the model against the adiabatic estimate.
const PEAK_TOL: f64 = 0.10;
/// Fraction of the absorbed energy that defines the optical depth of the
/// heated zone.
const ENERGY_QUANTILE: f64 = 0.99;
/// Melt fraction above which a particle counts as molten (the analyze default).
const MOLTEN: f64 = 0.5;

/// One snapshot: frame, time, per-particle temperature and melt fraction (bed order).
#[derive(Clone, Debug)]
pub(crate) struct Snapshot {
    pub frame: u32,
    pub time_s: f64,
    pub temperature_k: Vec<f64>,
    pub melt_fraction: Vec<f64>,
}

/// One row of `melt_pool` (analyze).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PoolRow {
    pub time_s: f64,
    pub molten: u32,
    pub depth_m: f64,
    pub width_m: f64,
    pub length_m: f64,
    pub volume_m3: f64,
}

/// One bin along the track: model (analyze) and adiabatic estimate.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bin {
    pub lo_m: f64,
    pub hi_m: f64,
    pub particles: u32,
    pub model_max_k: f64,
    pub model_mean_k: f64,
    pub adiabatic_max_k: f64,
}

pub(crate) struct Data {
    pub particles: usize,
    pub side_m: f64,
    pub beam_m: f64,
    pub power_w: f64,
    pub speed: f64,
    pub scan_m: f64,
    pub scan_end_s: f64,
    pub end_s: f64,
    pub preheat_k: f64,
    pub melt_onset_k: f64,
    pub melt_end_k: f64,
    pub pool: Vec<PoolRow>,
    pub ledger: Vec<LedgerRow>,
    pub bins: Vec<Bin>,
    pub source_energy_j: f64,
    pub model_peak_k: f64,
    pub adiabatic_peak_k: f64,
    /// Péclet number v w / α with the solid's largest diffusivity.
    pub peclet: f64,
    pub diffusion_length_m: f64,
    /// That diffusivity [m²/s].
    pub alpha: f64,
    pub max_radius_m: f64,
    /// Depth below the bed top above which ENERGY_QUANTILE of the absorbed energy lies (particle bottoms) [m].
    pub optical_depth_m: f64,
    /// Largest (lower bound on energy in partly molten particles) / laser input over the frames.
    pub melt_energy_ratio: f64,
    pub snapshots: Vec<Snapshot>,
    /// PNG images (name, bytes).
    pub images: Vec<(String, Vec<u8>)>,
    /// Particles cut by the plane y = y₀: (id, x, z, radius), bed order.
    pub cut: Vec<(u32, f64, f64, f64, usize)>,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("laser track: {e}"))
}

/// Largest value of a property function.
fn max_value(f: &TempFunction) -> f64 {
    match f {
        TempFunction::Constant(v) => *v,
        TempFunction::Table { values, .. } => values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

impl Data {
    fn width_bound_m(&self) -> f64 {
        2.0 * (self.beam_m + self.diffusion_length_m + self.max_radius_m)
    }
    fn length_bound_m(&self) -> f64 {
        self.scan_m + self.width_bound_m()
    }
    fn depth_bound_m(&self) -> f64 {
        self.optical_depth_m + self.diffusion_length_m + 2.0 * self.max_radius_m
    }
    fn max_of(&self, f: fn(&PoolRow) -> f64) -> f64 {
        self.pool.iter().map(f).fold(0.0, f64::max)
    }
    fn worst_closure(&self) -> f64 {
        self.ledger.iter().filter(|r| r[1] > 0.0).map(|r| (r[7] / r[1]).abs()).fold(0.0, f64::max)
    }
    fn peak_error(&self) -> f64 {
        (self.model_peak_k - self.preheat_k) / (self.adiabatic_peak_k - self.preheat_k) - 1.0
    }
    fn input_error(&self) -> f64 {
        self.ledger.last().map_or(f64::NAN, |r| r[1] / self.source_energy_j - 1.0)
    }
}

/// The laser-track section.
pub(crate) struct Track;

impl Section for Track {
    const CHAPTER: &'static str = "## 6. Laser track (`pack` → `optics` → `absorb` → `heat` → `analyze`)\n\n";
    type Data = Data;

    fn compute(ctx: &mut Ctx<'_>) -> Result<Data, Error> {
        let g = TrackGeometry::of(ctx.scale);
        let run = track_run(ctx, g.side_mm)?;
        let hp = g.heat_params();
        let hi = heat_inputs(ctx, &run, &hp)?;
        let (bed, cfg, src) = (&hi.bed, &hi.cfg, &hi.source);
        let n = bed.len();
        let ids = &bed.ids;
        let index_of = |id: u32| ids.binary_search(&id).map_err(|_| err(format!("particle {id} not in the bed")));

        // Analyze outputs.
        let mp = ctx.runner.output(&run, "analyze", "melt_pool")?;
        let s = "melt_pool";
        let pool_rows = {
            let (t, m, d, w, l, v) = (
                f64s(&mp, s, "time_s")?,
                u32s(&mp, s, "molten_particles")?,
                f64s(&mp, s, "depth_m")?,
                f64s(&mp, s, "width_m")?,
                f64s(&mp, s, "length_m")?,
                f64s(&mp, s, "molten_volume_m3")?,
            );
            (0..t.len()).map(|k| PoolRow { time_s: t[k], molten: m[k], depth_m: d[k], width_m: w[k], length_m: l[k], volume_m3: v[k] }).collect::<Vec<_>>()
        };
        let tp = ctx.runner.output(&run, "analyze", "track_profile")?;
        let s = "track_profile";
        let (lo, hi_b, cnt, tmax, tmean) = (
            f64s(&tp, s, "along_track_lo_m")?.to_vec(),
            f64s(&tp, s, "along_track_hi_m")?.to_vec(),
            u32s(&tp, s, "particles")?.to_vec(),
            f64s(&tp, s, "peak_temperature_max_k")?.to_vec(),
            f64s(&tp, s, "peak_temperature_mean_k")?.to_vec(),
        );

        // The adiabatic estimate per particle.
        let model = EnthalpyModel { specific_heat_j_per_kg_k: cfg.material.specific_heat_j_per_kg_k.clone(), phase: cfg.material.phase.clone(), reference_temperature_k: cfg.preheat_k };
        let mut energy = vec![0.0; n];
        let source_energy_j = src.deposit(0.0, src.end_time_s(), &mut energy);
        let rho = cfg.material.density_kg_per_m3;
        let mass: Vec<f64> = bed.radii_m.iter().map(|r| rho * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).collect();
        let start = PhaseState { temperature_k: cfg.preheat_k, melt_fraction: 0.0 };
        let adiabatic: Vec<f64> = (0..n).map(|i| model.state_from_enthalpy(energy[i] / mass[i], start).temperature_k).collect();
        let summary = ctx.runner.output(&run, "absorb", "absorb_summary")?;
        let (xs, ys) = (f64s(&summary, "absorb_summary", "x_m")?, f64s(&summary, "absorb_summary", "y_m")?);
        let (x0, y0) = (xs.iter().copied().fold(f64::INFINITY, f64::min), ys[0]);
        let scan_m = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max) - x0;
        let half = g.beam_radius_um * 1e-6;
        let bins: Vec<Bin> = (0..lo.len())
            .map(|k| {
                let inside = bed.centres_m.iter().enumerate().filter(|(_, c)| {
                    let (s, w) = (c.x - x0, c.y - y0);
                    w.abs() <= half && s >= lo[k] && (s < hi_b[k] || (k + 1 == lo.len() && s <= hi_b[k]))
                });
                let adiabatic_max_k = inside.map(|(i, _)| adiabatic[i]).fold(f64::NAN, f64::max);
                Bin { lo_m: lo[k], hi_m: hi_b[k], particles: cnt[k], model_max_k: tmax[k], model_mean_k: tmean[k], adiabatic_max_k }
            })
            .collect();

        // Frames: snapshots at mid-scan, end of scan and end of run.
        let fr = ctx.runner.output(&run, "heat", "thermal_frames")?;
        let s = "thermal_frames";
        let (fi, ft, fp, temp, melt) = (u32s(&fr, s, "frame_index")?, f64s(&fr, s, "time_s")?, u32s(&fr, s, "particle_id")?, f64s(&fr, s, "temperature_k")?, f64s(&fr, s, "melt_fraction")?);
        let frames = fi.iter().copied().max().map_or(0, |m| m as usize + 1);
        let mut times = vec![f64::NAN; frames];
        let mut melt_by_frame = vec![vec![0.0; n]; frames];
        for r in 0..fi.len() {
            times[fi[r] as usize] = ft[r];
            melt_by_frame[fi[r] as usize][index_of(fp[r])?] = melt[r];
        }
        let scan_end_s = src.end_time_s();
        let nearest = |t: f64| (0..frames).min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs())).unwrap_or(0);
        let mut picks = vec![nearest(0.5 * scan_end_s), nearest(scan_end_s), frames.saturating_sub(1)];
        picks.dedup();
        let mut snapshots: Vec<Snapshot> =
            picks.iter().map(|&f| Snapshot { frame: f as u32, time_s: times[f], temperature_k: vec![f64::NAN; n], melt_fraction: melt_by_frame[f].clone() }).collect();
        for r in 0..fi.len() {
            if let Some(sn) = snapshots.iter_mut().find(|sn| sn.frame == fi[r]) {
                sn.temperature_k[index_of(fp[r])?] = temp[r];
            }
        }

        // Energy bound on the melt: a particle with melt fraction f holds at least m [h_s(T_onset) + L f].
        let phase = cfg.material.phase.clone().ok_or_else(|| err("the track needs phase_change"))?;
        let h_onset = model.sensible_j_per_kg(phase.melt_onset_k);
        let ledger = ledger_rows(ctx, &run)?;
        let mut melt_energy_ratio: f64 = 0.0;
        for (f, row) in melt_by_frame.iter().enumerate() {
            let need: f64 = (0..n).filter(|&i| row[i] > 0.0).map(|i| mass[i] * (h_onset + phase.latent_heat_j_per_kg * row[i])).sum();
            let input = ledger.get(f).map_or(f64::NAN, |l| l[1]);
            if need > 0.0 {
                melt_energy_ratio = melt_energy_ratio.max(need / input);
            }
        }

        // Optical depth of the heated zone: particle bottoms, sorted by depth, until ENERGY_QUANTILE of the energy.
        let top = bed.centres_m.iter().zip(&bed.radii_m).map(|(c, r)| c.z + r).fold(f64::NEG_INFINITY, f64::max);
        let mut by_depth: Vec<(f64, f64)> = bed.centres_m.iter().zip(&bed.radii_m).zip(&energy).map(|((c, r), &e)| (top - (c.z - r), e)).collect();
        by_depth.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut cum, mut optical_depth_m) = (0.0, 0.0);
        for (d, e) in &by_depth {
            cum += e;
            optical_depth_m = *d;
            if cum >= ENERGY_QUANTILE * source_energy_j {
                break;
            }
        }
        let m = &cfg.material;
        let alpha = max_value(&m.conductivity_w_per_m_k) / (m.density_kg_per_m3 * m.specific_heat_j_per_kg_k.min_value());
        let end_s = times.last().copied().unwrap_or(0.0);
        let diffusion_length_m = 2.0 * libm::sqrt(alpha * end_s);
        let peak = ctx.runner.output(&run, "heat", "peak_temperature")?;
        let model_peak_k = f64s(&peak, "peak_temperature", "t_max_k")?.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let adiabatic_peak_k = adiabatic.iter().copied().fold(f64::NEG_INFINITY, f64::max);

        // Pictures: top view and cut through the scan line at each snapshot.
        let domain = ctx.runner.output(&run, "pack", "domain")?;
        let particles = ctx.runner.output(&run, "pack", "particles")?;
        let e_contact = crate::stages::bed::scalar("validate", &domain, "domain", "contact_youngs_modulus_pa").map_err(err)?;
        let rbed = crate::stages::absorb::bed_from(&particles, &domain, e_contact).map_err(err)?;
        if rbed.bed.ids != *ids {
            return Err(err("render bed and thermal bed list different particles"));
        }
        // The bar spans the preheat to the end of melting (hotter particles take the top colour).
        let range = [cfg.preheat_k, phase.melt_end_k];
        let mut images = Vec::new();
        for (k, sn) in snapshots.iter().enumerate() {
            let f = Field { values: &sn.temperature_k, range, label: "T [K]" };
            let when = format!("t = {:.2} ms", sn.time_s * 1e3);
            let png = |img: super::render::Image| super::png::encode_rgb8(img.width as u32, img.height as u32, &img.rgb).ok_or_else(|| err("image size"));
            images.push((format!("track_top_{k}"), png(top_view(&rbed, &f, &format!("top view, T at {when}")).map_err(err)?)?));
            images.push((format!("track_cut_{k}"), png(cut_view(&rbed, &f, y0, &format!("cut y = {:.0} um, T at {when}", y0 * 1e6)).map_err(err)?)?));
        }
        let cut: Vec<(u32, f64, f64, f64, usize)> = (0..n)
            .filter(|&i| (bed.centres_m[i].y - y0).abs() <= bed.radii_m[i])
            .map(|i| (bed.ids[i], bed.centres_m[i].x, bed.centres_m[i].z, bed.radii_m[i], i))
            .collect();
        let max_radius_m = bed.max_radius_m();
        Ok(Data {
            particles: n,
            side_m: g.side_mm * 1e-3,
            beam_m: half,
            power_w: g.power_w(),
            speed: cfg.scan_speed_m_per_s,
            scan_m,
            scan_end_s,
            end_s,
            preheat_k: cfg.preheat_k,
            melt_onset_k: phase.melt_onset_k,
            melt_end_k: phase.melt_end_k,
            pool: pool_rows,
            ledger,
            bins,
            source_energy_j,
            model_peak_k,
            adiabatic_peak_k,
            peclet: cfg.scan_speed_m_per_s * half / alpha,
            diffusion_length_m,
            alpha,
            max_radius_m,
            optical_depth_m,
            melt_energy_ratio,
            snapshots,
            images,
            cut,
        })
    }

    fn tables(d: &Data) -> Vec<(&'static str, Table)> {
        let mut mp = Table::new(&["time_s", "molten_particles", "depth_m", "width_m", "length_m", "molten_volume_m3"]);
        for r in &d.pool {
            mp.push(vec![r.time_s.into(), r.molten.into(), r.depth_m.into(), r.width_m.into(), r.length_m.into(), r.volume_m3.into()]);
        }
        let mut pk = Table::new(&["along_track_lo_m", "along_track_hi_m", "particles", "model_peak_max_k", "model_peak_mean_k", "adiabatic_peak_max_k"]);
        for b in &d.bins {
            pk.push(vec![b.lo_m.into(), b.hi_m.into(), b.particles.into(), b.model_max_k.into(), b.model_mean_k.into(), b.adiabatic_max_k.into()]);
        }
        let mut lg = Table::new(&[
            "time_s",
            "laser_input_j",
            "sensible_stored_j",
            "latent_stored_j",
            "convection_loss_j",
            "radiation_loss_j",
            "bottom_flux_j",
            "imbalance_j",
        ]);
        for r in &d.ledger {
            lg.push(r.iter().map(|&v| v.into()).collect());
        }
        let mut header = vec!["particle_id".to_string(), "x_m".into(), "z_m".into(), "radius_m".into()];
        for (k, _) in d.snapshots.iter().enumerate() {
            header.push(format!("temperature_{k}_k"));
            header.push(format!("melt_fraction_{k}"));
        }
        let refs: Vec<&str> = header.iter().map(String::as_str).collect();
        let mut sn = Table::new(&refs);
        for &(id, x, z, r, i) in &d.cut {
            let mut row = vec![id.into(), x.into(), z.into(), r.into()];
            for s in &d.snapshots {
                row.push(s.temperature_k[i].into());
                row.push(s.melt_fraction[i].into());
            }
            sn.push(row);
        }
        vec![(MELT, mp), (PEAK, pk), (LEDGER, lg), (SNAP, sn)]
    }

    fn figures(d: &Data) -> Vec<(&'static str, Plot)> {
        let ms = |t: f64| t * 1e3;
        let um = 1e6;
        let series = |f: fn(&PoolRow) -> f64| d.pool.iter().map(|r| (ms(r.time_s), f(r) * um)).collect::<Vec<_>>();
        let t_end = ms(d.end_s);
        let melt = Plot {
            title: format!("Laser track ({} particles, {} W, {} m/s): melt-pool size against time", d.particles, d.power_w, d.speed),
            x_label: "time [ms]".into(),
            y_label: "melt-pool extent [µm]".into(),
            series: vec![
                Series::new("depth", series(|r| r.depth_m), Style::Line),
                Series::new("width (across the track)", series(|r| r.width_m), Style::Line),
                Series::new("length (along the track)", series(|r| r.length_m), Style::Line),
                Series::new("bound on the width: 2(w + 2√(αt_end) + r_max)", vec![(0.0, d.width_bound_m() * um), (t_end, d.width_bound_m() * um)], Style::Dashed),
                Series::new("bound on the depth: z_99% + 2√(αt_end) + 2r_max", vec![(0.0, d.depth_bound_m() * um), (t_end, d.depth_bound_m() * um)], Style::Dashed),
            ],
            x_range: Some((0.0, t_end)),
            ..Default::default()
        };
        let mid = |b: &Bin| 0.5 * (b.lo_m + b.hi_m) * 1e3;
        let ok = |v: f64| v.is_finite();
        let (lo, hi) = (d.bins.first().map_or(0.0, |b| b.lo_m * 1e3), d.bins.last().map_or(1.0, |b| b.hi_m * 1e3));
        let peak = Plot {
            title: "Peak temperature along the track: model against the adiabatic (Pe >> 1) estimate".into(),
            x_label: "distance along the scan line from its start [mm]".into(),
            y_label: "peak temperature [K]".into(),
            series: vec![
                Series::new("model, hottest particle of the bin", d.bins.iter().filter(|b| ok(b.model_max_k)).map(|b| (mid(b), b.model_max_k)).collect(), Style::LineMarkers),
                Series::new("model, bin mean", d.bins.iter().filter(|b| ok(b.model_mean_k)).map(|b| (mid(b), b.model_mean_k)).collect(), Style::Line),
                Series::new(
                    "adiabatic estimate, hottest particle of the bin",
                    d.bins.iter().filter(|b| ok(b.adiabatic_max_k)).map(|b| (mid(b), b.adiabatic_max_k)).collect(),
                    Style::Dashed,
                ),
                Series::new("melting onset", vec![(lo, d.melt_onset_k), (hi, d.melt_onset_k)], Style::Dashed),
                Series::new("end of melting", vec![(lo, d.melt_end_k), (hi, d.melt_end_k)], Style::Dashed),
            ],
            x_range: Some((lo, hi)),
            ..Default::default()
        };
        let uj = 1e6;
        let col = |c: usize, sign: f64| d.ledger.iter().map(|r| (ms(r[0]), sign * r[c] * uj)).collect::<Vec<_>>();
        let sum = d.ledger.iter().map(|r| (ms(r[0]), (r[2] + r[3] + r[4] + r[5] - r[6]) * uj)).collect();
        let ledger = Plot {
            title: "Energy ledger of the track: laser in = stored + losses + into the floor".into(),
            x_label: "time [ms]".into(),
            y_label: "cumulative energy [µJ]".into(),
            series: vec![
                Series::new("laser input (absorbed)", col(1, 1.0), Style::Line),
                Series::new("sensible heat stored", col(2, 1.0), Style::Line),
                Series::new("latent heat stored", col(3, 1.0), Style::Line),
                Series::new("convection loss", col(4, 1.0), Style::Line),
                Series::new("radiation loss", col(5, 1.0), Style::Line),
                Series::new("into the floor", col(6, -1.0), Style::Line),
                Series::new("stored + losses + floor", sum, Style::Dashed),
            ],
            x_range: Some((0.0, t_end)),
            ..Default::default()
        };
        vec![(MELT, melt), (PEAK, peak), (LEDGER, ledger)]
    }

    fn images(d: &Data) -> Vec<(String, Vec<u8>)> {
        d.images.clone()
    }

    fn verdict(d: &Data) -> Verdict {
        let mut v = Verdict::default();
        let closure = d.worst_closure();
        let ok_l = v.consistency(
            "T1",
            "laser track: energy ledger closes in every frame, |stored + losses − laser − floor| / laser input",
            format!("{closure:.1e}"),
            "≤ 1e-9",
            closure <= LEDGER_TOL,
        );
        let ie = d.input_error();
        let ok_i = v.consistency(
            "T2",
            "laser track: laser input of the ledger against P ∫ΣA_i dt of the absorption map",
            format!("{ie:+.1e}"),
            "|·| ≤ 1e-12",
            ie.abs() <= 1e-12,
        );
        let (w, l, dp) = (d.max_of(|r| r.width_m), d.max_of(|r| r.length_m), d.max_of(|r| r.depth_m));
        let ok_z = v.consistency(
            "T3",
            "laser track: the melt pool stays within the heated zone (beam radius or optical depth + diffusion length 2√(α t) + particle size), worst ratio of width, length, depth to its bound",
            format!("{:.2}", (w / d.width_bound_m()).max(l / d.length_bound_m()).max(dp / d.depth_bound_m())),
            "≤ 1",
            w <= d.width_bound_m() && l <= d.length_bound_m() && dp <= d.depth_bound_m(),
        );
        let ok_e = v.consistency(
            "T4",
            "laser track: energy needed for the melt (m [h(T_onset) + L f] over partly molten particles) against the laser input, worst frame",
            format!("{:.3}", d.melt_energy_ratio),
            "≤ 1",
            d.melt_energy_ratio <= 1.0,
        );
        let pe = d.peak_error();
        let ok_p = v.validation(
            "T5",
            "laser track: peak temperature rise over the preheat against the adiabatic high-Péclet estimate h(T) = h(T₀) + E_i/m_i",
            format!("{:+.1} % (Pe = {:.0})", 100.0 * pe, d.peclet),
            "within ±10 %",
            pe.abs() <= PEAK_TOL,
        );
        let (f_melt, f_peak, f_ledger) = (figure_path(MELT), figure_path(PEAK), figure_path(LEDGER));
        let s = &mut v.text;
        s.push_str(&format!(
            "### 6a. One laser track across a PA12 bed\n\n*Runs* the whole pipeline on scene `track.toml`: {} particles \
             deposited in a {:.2} × {:.2} mm² periodic box, a beam of 1/e² radius {:.0} µm and {} W moving at {} m/s along \
             a {:.2} mm line through the box centre (the default scene's bed and beam at the full scale; smaller scales \
             shrink box, beam and line together at the same areal density and P/w), `[heat]` with every effect on \
             (sintering and mechanics included), preheat {:.2} K, a dwell of {:.0} ms after the beam leaves the bed at {:.2} ms, and the `analyze` stage. \
             Tables: `{}`, `{}`, `{}`, `{}`.\n\n",
            d.particles,
            d.side_m * 1e3,
            d.side_m * 1e3,
            d.beam_m * 1e6,
            d.power_w,
            d.speed,
            d.scan_m * 1e3,
            d.preheat_k,
            (d.end_s - d.scan_end_s) * 1e3,
            d.scan_end_s * 1e3,
            table_path(MELT),
            table_path(PEAK),
            table_path(LEDGER),
            table_path(SNAP)
        ));
        s.push_str("Temperature snapshots (the colour bar spans the preheat to the end of the melting range, in K; hotter particles take its top colour): top view, and the cut y = y₀ through the scan line.\n\n| time | top view | cut through the scan line |\n|---|---|---|\n");
        for (k, sn) in d.snapshots.iter().enumerate() {
            s.push_str(&format!(
                "| {:.2} ms | ![top]({}) | ![cut]({}) |\n",
                sn.time_s * 1e3,
                image_path(&format!("track_top_{k}")),
                image_path(&format!("track_cut_{k}"))
            ));
        }
        s.push_str(&format!(
            "\n![melt pool]({f_melt})\n\nThe melt pool (particles with melt fraction > {MOLTEN}) reaches {:.0} µm deep, {:.0} µm wide \
             and {:.0} µm long. Physics requires it to stay where energy can reach in the time simulated: within the beam \
             (radius w) or the optical depth z₉₉ = {:.0} µm (above which {:.0} % of the absorbed energy is deposited), plus the \
             diffusion length 2√(α t) = {:.0} µm at the solid's largest diffusivity α = {:.2e} m²/s over {:.1} ms, plus the \
             largest particle: worst ratio to its bound **{}**. The energy the melt holds at the least (each partly molten \
             particle heated to the melting onset plus L f) is at most {:.1} % of the laser input — **{}**. When the beam \
             leaves, {} particles are molten, {} at the end of the dwell: the preheat {:.0} K lies above the \
             crystallisation onset, so nothing solidifies, and conduction melts little more. The pool is deep for its \
             width because the beam enters the powder (the optical depth z₉₉ above): grains well below the surface absorb enough to melt.\n\n",
            dp * 1e6,
            w * 1e6,
            l * 1e6,
            d.optical_depth_m * 1e6,
            100.0 * ENERGY_QUANTILE,
            d.diffusion_length_m * 1e6,
            d.alpha,
            d.end_s * 1e3,
            verdict(ok_z),
            100.0 * d.melt_energy_ratio,
            verdict(ok_e),
            d.pool.iter().filter(|r| r.time_s <= d.scan_end_s * (1.0 + 1e-9)).last().map_or(0, |r| r.molten),
            d.pool.last().map_or(0, |r| r.molten),
            d.preheat_k
        ));
        s.push_str(&format!(
            "![peak temperature]({f_peak})\n\nPeak temperature along the track (particles within one beam radius of the \
             scan line, binned along it): model against the adiabatic estimate (each particle keeps all the energy it \
             absorbed, h(T_peak) = h(T₀) + E_i/m_i with the material's sensible and latent enthalpy). The Péclet number \
             v w/α = {:.0} ≫ 1 justifies it while the beam passes (Rosenthal's moving source at high Pe conducts \
             nothing sideways); conduction to cooler neighbours and the surface losses can only lower the model's peak. \
             Hottest particle: model {:.1} K, adiabatic {:.1} K, rise {:+.1} % — **{}** (±10 %).\n\n",
            d.peclet,
            d.model_peak_k,
            d.adiabatic_peak_k,
            100.0 * pe,
            verdict(ok_p)
        ));
        let last = d.ledger.last().copied().unwrap_or([f64::NAN; 8]);
        s.push_str(&format!(
            "![energy ledger]({f_ledger})\n\nEnergy ledger (cumulative, from the heat stage's `energy_ledger`): at {:.1} ms \
             the laser has put in {:.1} µJ, of which {:.1} µJ is stored as sensible and {:.1} µJ as latent heat, {:.2} µJ \
             left by convection, {:.2} µJ by radiation and {:.2} µJ into the floor. The ledger closes to {closure:.1e} of the \
             input in every frame — **{}**; its laser input equals the absorption map's P∫ΣA_i dt to {ie:+.1e} — **{}**. \
             The necks, the densification and the displacements of the same run are in §6b.\n",
            last[0] * 1e3,
            last[1] * 1e6,
            last[2] * 1e6,
            last[3] * 1e6,
            last[4] * 1e6,
            last[5] * 1e6,
            -last[6] * 1e6,
            verdict(ok_l),
            verdict(ok_i),
        ));
        v.assumptions.push(
            "Laser track: the heated-zone bound uses the solid PA12's largest conductivity over its smallest specific heat \
             as the diffusivity (the powder bed conducts less), and 99 % of the absorbed energy for the optical depth."
                .into(),
        );
        v
    }
}
