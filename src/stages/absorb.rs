//! The `absorb` stage: Monte Carlo ray tracing of the laser through the bed.
//!
//! Inputs: the bed (`particles`, `domain`) and the bulk optics (`optics_bulk`:
//! n, α, σ_s, g). Parameters: [`TraceParams`] (beam, scan path, rays, seed,
//! roulette, event cap, effects `scattering` and `substrate`). Outputs the
//! sparse `absorption_map`, the per-position ledger `absorb_summary` and the
//! `absorption_depth_profile`.
//!
//! Effects: with `scattering = false` the bed's σ_s and g are not used. They
//! still reach the key through the `optics_bulk` hash (one artifact), so a
//! change of the optics stage's scattering model reruns `absorb` even when
//! its scattering is off; switch scattering off in `optics` to avoid that.

use super::slots::{ABSORB_SUMMARY, ABSORPTION_DEPTH_PROFILE, ABSORPTION_MAP, DOMAIN, OPTICS_BULK, PARTICLES};
use arrow_array::RecordBatch;
use crate::pipeline::stage::params_from;
use crate::pipeline::table::{Column, build, f64s, from_rows};
use crate::pipeline::{ConfigError, ParamError, Report, SceneContext, Slot, Stage, StageError, StageIo};
use crate::raytrace::{DepthBin, MediumOptics, OpticalBed, PositionSummary, Substrate, TraceError, TraceParams, trace_scan};
use serde::Serialize;
use serde_json::Value;

fn trace_error(e: TraceError) -> ConfigError {
    match e {
        TraceError::InvalidParam { key, value, allowed } => {
            ParamError::new(key, value, format!("must be {allowed}")).into()
        }
        other => ConfigError::Invalid { key: String::new(), message: other.to_string() },
    }
}

fn scalar(batch: &arrow_array::RecordBatch, slot: &str, col: &str) -> Result<f64, StageError> {
    f64s(batch, slot, col)?.first().copied().ok_or_else(|| StageError::Physics {
        stage: "absorb".into(),
        message: format!("artifact `{slot}` has no rows"),
    })
}

/// The tracer's bed from a `particles` and a `domain` artifact, for a
/// material of real Young's modulus `youngs_modulus_pa`.
///
/// The overlaps of the bed are those of the modulus E_c of the domain's
/// `contact_youngs_modulus_pa` (pack: its softened modulus, whose overlaps are
/// (E/E_c)^{2/3} ≈ 90 times too deep at 2 MPa against 1.7 GPa). They are
/// mapped to the real contacts: at the contact's Hertz force
/// F = (4/3) E*_c √R* δ^{3/2} the real contact radius is
/// a = (3 F R*/(4 E*))^{1/3} = √(R* δ) (E_c/E)^{1/3}
/// ([`crate::dem::material::real_contact_radius_from_overlap_m`]; Johnson
/// 1985, *Contact Mechanics*, eq. 4.22), and only that disc transmits without
/// an interface ([`OpticalBed::contact_radius_scale`]). The sphere positions
/// are kept: moving them apart would shift every other contact of the grains.
/// The bed itself is the shared one ([`crate::stages::bed::bed_from`]).
pub fn bed_from(particles: &RecordBatch, domain: &RecordBatch, youngs_modulus_pa: f64) -> Result<OpticalBed, StageError> {
    let e_contact = scalar(domain, "domain", "contact_youngs_modulus_pa")?;
    // Same Poisson ratio for both: E*_c/E* = E_c/E; a at unit √(R* δ).
    let scale = crate::dem::material::real_contact_radius_from_overlap_m(1.0, 1.0, e_contact, youngs_modulus_pa);
    let bed = super::bed::bed_from("absorb", particles, domain)?;
    Ok(OpticalBed::new(bed, Some(scale)))
}

/// The tracer's medium from an `optics_bulk` artifact; without the
/// scattering effect, σ_s and g are zero.
pub fn medium_from(optics_bulk: &RecordBatch, scattering: bool) -> Result<MediumOptics, StageError> {
    let ob = optics_bulk;
    Ok(MediumOptics {
        n: scalar(ob, "optics_bulk", "n")?,
        absorption_coeff_per_m: scalar(ob, "optics_bulk", "absorption_coeff_per_m")?,
        scattering_coeff_per_m: if scattering { scalar(ob, "optics_bulk", "scattering_coeff_per_m")? } else { 0.0 },
        asymmetry_g: if scattering { scalar(ob, "optics_bulk", "asymmetry_g")? } else { 0.0 },
    })
}

/// The validated configuration: the trace parameters and the real Young's
/// modulus of the material, to which the bed's contacts are mapped.
#[derive(Clone, Debug, Serialize)]
pub struct AbsorbConfig {
    #[serde(flatten)]
    pub trace: TraceParams,
    pub youngs_modulus_pa: f64,
}

/// The cache key of a scan: only what can change the output enters. The scan
/// enters as the list of beam positions it produces (so an explicit spacing
/// equal to the default, or any spacing of a one-point scan, keys the same);
/// the azimuth only at oblique incidence; the substrate reflectance only for a
/// specular substrate; absorbing and transparent substrates key the same
/// (they differ only for the heat stage).
#[derive(Serialize)]
pub struct AbsorbKey {
    beam_radius_m: f64,
    incidence_angle_rad: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    incidence_azimuth_rad: Option<f64>,
    scan_positions_m: Vec<[f64; 2]>,
    rays_per_position: u64,
    seed: u64,
    max_events: u32,
    roulette_weight_threshold: f64,
    scattering: bool,
    substrate: Substrate,
    #[serde(skip_serializing_if = "Option::is_none")]
    substrate_reflectance: Option<f64>,
    depth_bin_m: f64,
    youngs_modulus_pa: f64,
}

impl AbsorbConfig {
    pub fn key(&self) -> AbsorbKey {
        // Exhaustive: a new parameter must be placed in the key here.
        let TraceParams {
            beam_radius_m,
            incidence_angle_rad,
            incidence_azimuth_rad,
            scan_start_m: _,
            scan_end_m: _,
            scan_spacing_m: _,
            rays_per_position,
            seed,
            max_events,
            roulette_weight_threshold,
            scattering,
            substrate,
            substrate_reflectance,
            depth_bin_m,
        } = self.trace;
        AbsorbKey {
            beam_radius_m,
            incidence_angle_rad,
            incidence_azimuth_rad: (incidence_angle_rad != 0.0).then_some(incidence_azimuth_rad),
            scan_positions_m: crate::raytrace::scan_positions(&self.trace),
            rays_per_position,
            seed,
            max_events,
            roulette_weight_threshold,
            scattering,
            substrate: substrate.trace_key(),
            substrate_reflectance: (substrate == Substrate::Specular).then_some(substrate_reflectance),
            depth_bin_m,
            youngs_modulus_pa: self.youngs_modulus_pa,
        }
    }
}

/// One row of `absorb_summary`: the ledger of one beam position. The schema's
/// own struct, converted from the tracer's [`PositionSummary`], so a renamed
/// tracer field cannot change the artifact.
#[derive(Serialize)]
pub struct AbsorbSummaryRow {
    pub position_index: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub rays: u64,
    pub absorbed: f64,
    pub absorbed_std_err: f64,
    pub reflected: f64,
    pub reflected_std_err: f64,
    pub transmitted: f64,
    pub transmitted_std_err: f64,
    pub capped: f64,
    pub capped_std_err: f64,
    pub roulette_balance: f64,
    pub roulette_balance_std_err: f64,
}

impl From<&PositionSummary> for AbsorbSummaryRow {
    fn from(p: &PositionSummary) -> Self {
        Self {
            position_index: p.position_index,
            x_m: p.x_m,
            y_m: p.y_m,
            rays: p.rays,
            absorbed: p.absorbed,
            absorbed_std_err: p.absorbed_std_err,
            reflected: p.reflected,
            reflected_std_err: p.reflected_std_err,
            transmitted: p.transmitted,
            transmitted_std_err: p.transmitted_std_err,
            capped: p.capped,
            capped_std_err: p.capped_std_err,
            roulette_balance: p.roulette_balance,
            roulette_balance_std_err: p.roulette_balance_std_err,
        }
    }
}

/// One row of `absorption_depth_profile`, converted from a [`DepthBin`].
#[derive(Serialize)]
pub struct DepthProfileRow {
    pub position_index: u32,
    pub bin_index: u32,
    pub depth_top_m: f64,
    pub depth_bottom_m: f64,
    pub absorbed_fraction: f64,
}

impl From<&DepthBin> for DepthProfileRow {
    fn from(b: &DepthBin) -> Self {
        Self {
            position_index: b.position_index,
            bin_index: b.bin_index,
            depth_top_m: b.depth_top_m,
            depth_bottom_m: b.depth_bottom_m,
            absorbed_fraction: b.absorbed_fraction,
        }
    }
}

/// Refuses a laser path that leaves the bed: the scan's start and end (and
/// so every beam position between them) must lie in the box [0, L_x] × [0, L_y]
/// of the bed the scan is traced on (a position outside would wrap around
/// the periodic box onto another part of the bed).
/// Checked at run time against the `domain` input (the backstop of
/// [`Absorb`]'s scene-time check, [`scan_outside_box`]).
pub fn scan_inside_bed(p: &crate::raytrace::TraceParams, box_x_m: f64, box_y_m: f64) -> Result<(), StageError> {
    match scan_outside_box(p, [box_x_m, box_y_m], "the box of its `domain`") {
        Some(mut source) => {
            source.value.push_str(" m");
            Err(StageError::Param { stage: "absorb".into(), source })
        }
        None => Ok(())
    }
}

/// The scan end outside the box `[L_x, L_y]` (m), if any, as the parameter
/// error naming it (key, value in m without the unit, allowed range);
/// `whose` says where the box comes from.
pub fn scan_outside_box(p: &crate::raytrace::TraceParams, box_m: [f64; 2], whose: &str) -> Option<ParamError> {
    let [box_x_m, box_y_m] = box_m;
    [("scan_start_m", p.scan_start_m), ("scan_end_m", p.scan_end_m)].into_iter().find_map(|(key, xy)| {
        let inside = (0.0..=box_x_m).contains(&xy[0]) && (0.0..=box_y_m).contains(&xy[1]);
        (!inside).then(|| {
            ParamError::new(key, format!("[{}, {}]", xy[0], xy[1]), format!("must lie inside the bed: x in [0, {box_x_m}] m, y in [0, {box_y_m}] m ({whose})"))
        })
    })
}

pub struct Absorb;

impl Stage for Absorb {
    const NAME: &'static str = "absorb";
    const VERSION: u32 = 2;
    type Config = AbsorbConfig;

    fn inputs() -> &'static [Slot] {
        &[PARTICLES, DOMAIN, OPTICS_BULK]
    }
    fn outputs() -> &'static [Slot] {
        &[ABSORPTION_MAP, ABSORB_SUMMARY, ABSORPTION_DEPTH_PROFILE]
    }
    fn defaults() -> Value {
        serde_json::to_value(TraceParams::default()).unwrap_or(Value::Null)
    }
    fn configure(section: &Value, ctx: &SceneContext<'_>) -> Result<AbsorbConfig, ConfigError> {
        let p: TraceParams = params_from(section)?;
        p.validate().map_err(trace_error)?;
        let youngs_modulus_pa = ctx.material.get("youngs_modulus_pa").ok_or_else(|| ConfigError::MaterialKey { key: "youngs_modulus_pa".into() })?;
        crate::pipeline::error::positive("material.youngs_modulus_pa", youngs_modulus_pa)?;
        Ok(AbsorbConfig { trace: p, youngs_modulus_pa })
    }
    /// The typed key [`AbsorbKey`], not the configuration: the absorb key
    /// normalises the scan and the substrate, which the effective parameters
    /// show as written.
    fn key_params(cfg: &AbsorbConfig) -> Value {
        serde_json::to_value(cfg.key()).unwrap_or(Value::Null)
    }
    /// A scan leaving the bed is refused when the scene loads, before pack
    /// and optics run, if the plan's bed stage fixes the box.
    fn check_bed_box(cfg: &AbsorbConfig, box_m: [f64; 2]) -> Result<(), ConfigError> {
        scan_outside_box(&cfg.trace, box_m, "the box of the scene's bed").map_or(Ok(()), |e| Err(e.into()))
    }

    fn run(cfg: &AbsorbConfig, io: &mut StageIo<'_>) -> Result<Report, StageError> {
        let physics = |e: TraceError| StageError::Physics { stage: Self::NAME.into(), message: e.to_string() };
        let bed = bed_from(io.input(&PARTICLES)?, io.input(&DOMAIN)?, cfg.youngs_modulus_pa)?;
        let cfg = &cfg.trace;
        scan_inside_bed(cfg, bed.bed.periodic.box_x_m, bed.bed.periodic.box_y_m)?;
        let optics = medium_from(io.input(&OPTICS_BULK)?, cfg.scattering)?;
        let total = crate::raytrace::scan_positions(cfg).len() as u64;
        let bar = io.progress.bar(total, "absorb");
        bar.set_message("beam positions");
        let tally = trace_scan(&bed, &optics, cfg, &mut |pr| bar.set_position(pr.positions_done as u64)).map_err(physics)?;
        bar.finish_and_clear();

        let m = &tally.absorption_map;
        io.output(
            &ABSORPTION_MAP,
            build(
                &ABSORPTION_MAP,
                vec![
                    Column::U32(m.iter().map(|e| e.position_index).collect()),
                    Column::U32(m.iter().map(|e| e.particle_id).collect()),
                    Column::F64(m.iter().map(|e| e.absorbed_fraction).collect()),
                ],
            )?,
        )?;
        let s = &tally.positions;
        let summary: Vec<AbsorbSummaryRow> = s.iter().map(AbsorbSummaryRow::from).collect();
        io.output(&ABSORB_SUMMARY, from_rows(&ABSORB_SUMMARY, &summary)?)?;
        let depth: Vec<DepthProfileRow> = tally.depth_profile.iter().map(DepthProfileRow::from).collect();
        io.output(&ABSORPTION_DEPTH_PROFILE, from_rows(&ABSORPTION_DEPTH_PROFILE, &depth)?)?;

        let mean = |f: fn(&PositionSummary) -> f64| s.iter().map(f).sum::<f64>() / s.len().max(1) as f64;
        let worst_ledger = s.iter().map(|r| r.ledger_error().abs()).fold(0.0, f64::max);
        let mut report = Report::new();
        report.insert("positions".into(), Value::from(s.len()));
        report.insert("mean_absorbed".into(), Value::from(mean(|r| r.absorbed)));
        report.insert("mean_reflected".into(), Value::from(mean(|r| r.reflected)));
        report.insert("mean_transmitted".into(), Value::from(mean(|r| r.transmitted)));
        report.insert("worst_ledger_error".into(), Value::from(worst_ledger));
        report.insert("segments".into(), Value::from(tally.counters.segments));
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bed_from_maps_contacts_to_the_real_modulus() {
        // A softened (2 MPa) pack bed of PA12 (1.7 GPa): contact radii
        // (E_c/E)^{1/3} of the simulated √(R* δ); an imported bed whose
        // overlaps are real keeps the Hertz radius (scale 1).
        let p = build(
            &PARTICLES,
            vec![
                Column::U32(vec![0, 1]),
                Column::F64(vec![1e-4, 1e-4]),
                Column::F64(vec![1e-4, 1e-4]),
                Column::F64(vec![3e-5, 8.49e-5]),
                Column::F64(vec![2.75e-5, 2.75e-5]),
            ],
        )
        .unwrap();
        let domain = |e: f64| build(&DOMAIN, vec![Column::F64(vec![2e-4]), Column::F64(vec![2e-4]), Column::F64(vec![e])]).unwrap();
        let soft = bed_from(&p, &domain(2.0e6), 1.7e9).unwrap();
        let s = soft.contact_radius_scale.unwrap();
        assert!((s - libm::cbrt(2.0e6 / 1.7e9)).abs() < 1e-15, "{s}");
        assert!((1.0 / s - 9.47).abs() < 0.01, "{}", 1.0 / s);
        assert_eq!(bed_from(&p, &domain(1.7e9), 1.7e9).unwrap().contact_radius_scale, Some(1.0));
    }
}
