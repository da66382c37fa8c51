//! The laser-track scene of the study (`stages/validate/track.toml`) at each
//! scale and box side, and what is read back from its artifacts. Shared by
//! the laser-track section and the accuracy-against-cost sections (the
//! runner memoizes by overrides, so the default-box run is made once).

use super::scenes::{Overrides, SceneRun, SceneSpec};
use super::validate::{Ctx, Error, Scale};
use crate::pipeline::Material;
use crate::pipeline::table::{f64s, u32s};
use crate::stages::heat::{Effect, HeatConfig, HeatParams, bed_from, source_from};
use crate::geometry::Bed;
use crate::thermal::LaserSource;

/// The sizes of the track scene at one scale. The full scale is the default
/// scene's geometry (2000 particles on 0.6 × 0.6 mm², 150 µm beam, 5 W, a
/// 0.3 mm line); smaller scales shrink box, beam and scan together and keep
/// the areal particle density and the power per beam radius P/w.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TrackGeometry {
    /// Box side of the track [mm].
    pub side_mm: f64,
    /// Particles per mm² of bed.
    pub particles_per_mm2: f64,
    /// 1/e² beam radius [µm]; the scan line is two beam radii long, centred in the box.
    pub beam_radius_um: f64,
    /// Rays per beam position.
    pub rays: u64,
    /// Dwell after the scan [s] and spacing of the output frames [s].
    pub dwell_s: f64,
    pub output_interval_s: f64,
}

/// Laser power per beam radius [W/µm] (5 W at 150 µm, the default scene).
pub(crate) const POWER_PER_BEAM_RADIUS_W_PER_UM: f64 = 5.0 / 150.0;

impl TrackGeometry {
    pub fn of(scale: Scale) -> Self {
        match scale {
            Scale::Full => Self { side_mm: 0.6, particles_per_mm2: 2000.0 / 0.36, beam_radius_um: 150.0, rays: 100_000, dwell_s: 0.02, output_interval_s: 1e-4 },
            Scale::Quick => Self { side_mm: 0.3, particles_per_mm2: 2000.0 / 0.36, beam_radius_um: 75.0, rays: 20_000, dwell_s: 0.01, output_interval_s: 5e-5 },
            Scale::Tiny => Self { side_mm: 0.32, particles_per_mm2: 3200.0, beam_radius_um: 60.0, rays: 2_000, dwell_s: 0.004, output_interval_s: 5e-5 },
        }
    }

    pub fn power_w(&self) -> f64 {
        POWER_PER_BEAM_RADIUS_W_PER_UM * self.beam_radius_um
    }

    /// Particles of a box of side `side_mm` at this density.
    pub fn count(&self, side_mm: f64) -> u32 {
        (self.particles_per_mm2 * side_mm * side_mm).round() as u32
    }

    /// The overrides of the track in a box of side `side_mm` (the scan line
    /// centred in it).
    pub fn overrides(&self, side_mm: f64) -> Overrides {
        // Rounded to 1e-9 mm so the scene file reads as written (0.3 + 0.15 = 0.45, not 0.44999999999999996).
        let tidy = |x: f64| (x * 1e9).round() / 1e9;
        let (c, h) = (0.5 * side_mm, self.beam_radius_um * 1e-3);
        Overrides::new()
            .set("pack.particle_count", self.count(side_mm) as i64)
            .set("pack.box_x_mm", side_mm)
            .set("pack.box_y_mm", side_mm)
            .set("absorb.beam_radius_um", self.beam_radius_um)
            .set_list("absorb.scan_start_mm", &[tidy(c - h), tidy(c)])
            .set_list("absorb.scan_end_mm", &[tidy(c + h), tidy(c)])
            .set("absorb.rays_per_position", self.rays as i64)
            .set("heat.laser_power_w", self.power_w())
            .set("heat.beam_radius_um", self.beam_radius_um)
            .set("heat.dwell_time_s", self.dwell_s)
            .set("heat.output_interval_s", self.output_interval_s)
            .set("analyze.track_half_width_um", self.beam_radius_um)
    }

    /// The `[heat]` parameters the scene gives (everything else default).
    pub fn heat_params(&self) -> HeatParams {
        HeatParams {
            laser_power_w: self.power_w(),
            beam_radius_m: self.beam_radius_um * 1e-6,
            dwell_time_s: self.dwell_s,
            output_interval_s: self.output_interval_s,
            effects: TRACK_EFFECTS.to_vec(),
            ..HeatParams::default()
        }
    }
}

/// The `[heat]` effects of `track.toml`: every effect, sintering and mechanics included.
pub(crate) const TRACK_EFFECTS: [Effect; 7] =
    [Effect::ContactConduction, Effect::GasConduction, Effect::RadiationLoss, Effect::ConvectionLoss, Effect::PhaseChange, Effect::Sintering, Effect::Mechanics];

/// Runs the track scene in a box of side `side_mm`.
pub(crate) fn track_run(ctx: &mut Ctx<'_>, side_mm: f64) -> Result<SceneRun, Error> {
    let g = TrackGeometry::of(ctx.scale);
    let name = format!("track_{}um", (side_mm * 1e3).round() as u64);
    ctx.runner.run(SceneSpec::new(name, "track.toml", g.overrides(side_mm).text()))
}

/// The heat inputs of a track run rebuilt from its artifacts: the thermal
/// bed (the shared [`Bed`]), the overlap modulus, the configuration and the
/// laser source.
pub(crate) struct HeatInputs {
    pub bed: Bed,
    pub modulus: Option<f64>,
    pub material: Material,
    pub cfg: HeatConfig,
    pub source: LaserSource,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Scene(format!("track: {e}"))
}

/// The PA12 material file of the validation scenes.
pub(crate) fn pa12(ctx: &Ctx<'_>) -> Result<Material, Error> {
    Ok(Material::load(&ctx.runner.scene_dir.join("../../data/materials/pa12.toml")).map_err(crate::pipeline::Error::from)?)
}

/// The heat stage's inputs of `run` with the `[heat]` parameters `p`.
pub(crate) fn heat_inputs(ctx: &Ctx<'_>, run: &SceneRun, p: &HeatParams) -> Result<HeatInputs, Error> {
    let (particles, domain) = (ctx.runner.output(run, "pack", "particles")?, ctx.runner.output(run, "pack", "domain")?);
    let (map, summary) = (ctx.runner.output(run, "absorb", "absorption_map")?, ctx.runner.output(run, "absorb", "absorb_summary")?);
    let (bed, modulus) = bed_from(&particles, &domain).map_err(err)?;
    let material = pa12(ctx)?;
    let cfg = HeatConfig::new(p, &material).map_err(err)?;
    let source = source_from(&cfg, &bed, &map, &summary).map_err(err)?;
    Ok(HeatInputs { bed, modulus, material, cfg, source })
}

/// The melt pool of one state of the bed, by the definitions of
/// [`crate::analysis::track`] (molten: melt fraction above `threshold`;
/// depth from the highest point of the bed to the lowest molten point;
/// width across the scan line, which runs along x).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Pool {
    pub depth_m: f64,
    pub width_m: f64,
    pub molten: usize,
}

/// The melt pool of `melt` (one value per particle of `bed`).
pub(crate) fn pool(bed: &Bed, melt: &[f64], threshold: f64, scan_y_m: f64) -> Pool {
    let top = bed.centres_m.iter().zip(&bed.radii_m).map(|(c, r)| c.z + r).fold(f64::NEG_INFINITY, f64::max);
    let (mut z_lo, mut w_lo, mut w_hi, mut n) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, 0);
    for ((c, &r), &f) in bed.centres_m.iter().zip(&bed.radii_m).zip(melt) {
        if f > threshold {
            n += 1;
            z_lo = z_lo.min(c.z - r);
            let w = c.y - scan_y_m;
            w_lo = w_lo.min(w - r);
            w_hi = w_hi.max(w + r);
        }
    }
    if n == 0 { Pool::default() } else { Pool { depth_m: top - z_lo, width_m: w_hi - w_lo, molten: n } }
}

/// Rows of the `energy_ledger` of a heat run: (time, laser, sensible,
/// latent, convection, radiation, bottom flux, imbalance) [s, J…].
pub(crate) type LedgerRow = [f64; 8];

/// The `energy_ledger` of `run`, in frame order.
pub(crate) fn ledger_rows(ctx: &Ctx<'_>, run: &SceneRun) -> Result<Vec<LedgerRow>, Error> {
    let l = ctx.runner.output(run, "heat", "energy_ledger")?;
    let s = "energy_ledger";
    let cols = ["time_s", "laser_input_j", "sensible_stored_j", "latent_stored_j", "convection_loss_j", "radiation_loss_j", "bottom_flux_j", "imbalance_j"];
    let data: Vec<&[f64]> = cols.iter().map(|c| f64s(&l, s, c)).collect::<Result<_, _>>()?;
    let idx = u32s(&l, s, "frame_index")?;
    let mut order: Vec<usize> = (0..idx.len()).collect();
    order.sort_by_key(|&k| idx[k]);
    Ok(order.iter().map(|&k| std::array::from_fn(|c| data[c][k])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{PeriodicBox, Vec3};

    #[test]
    fn pool_spans_the_molten_particles() {
        // Centres as given (y = −50 µm is left unwrapped: `pool` reads the bed as it is).
        let bed = Bed {
            ids: vec![0, 1, 2],
            centres_m: vec![Vec3::new(0.0, 0.0, 100e-6), Vec3::new(0.0, 30e-6, 70e-6), Vec3::new(0.0, -50e-6, 20e-6)],
            radii_m: vec![10e-6; 3],
            periodic: PeriodicBox::new(1e-3, 1e-3),
        };
        let q = pool(&bed, &[1.0, 0.9, 0.2], 0.5, 0.0);
        assert_eq!(q.molten, 2);
        // top 110 µm, lowest molten bottom 60 µm; across −10 … 40 µm.
        assert!((q.depth_m - 50e-6).abs() < 1e-15 && (q.width_m - 50e-6).abs() < 1e-15, "{q:?}");
        assert_eq!(pool(&bed, &[0.0; 3], 0.5, 0.0), Pool::default());
    }

    #[test]
    fn geometry_keeps_density_and_power_per_radius() {
        let (f, q) = (TrackGeometry::of(Scale::Full), TrackGeometry::of(Scale::Quick));
        assert_eq!(f.count(0.6), 2000);
        assert_eq!(q.count(0.3), 500);
        assert!((f.power_w() - 5.0).abs() < 1e-12 && (q.power_w() / q.beam_radius_um - f.power_w() / f.beam_radius_um).abs() < 1e-15);
        let o = f.overrides(0.6).text();
        assert!(o.contains("scan_start_mm = [0.15, 0.3]") && o.contains("scan_end_mm = [0.45, 0.3]"), "{o}");
    }
}
