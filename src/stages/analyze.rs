//! The `analyze` stage: the quantities people report about a laser track,
//! from the heat run's artifacts.
//!
//! Inputs: `thermal_frames`, `peak_temperature`, `energy_ledger` (heat),
//! `particles` (pack or import), `absorption_map`, `absorb_summary` (absorb),
//! and `densification` when heat wrote it (the `mechanics` effect; an
//! optional input: absent, it is not part of the key), whose first and last
//! solid fraction and largest displacement go into the report.
//! Parameters: [`TrackParams`] (the `[analyze]` keys). Outputs `melt_pool`,
//! `track_profile`, `melt_history`, `heat_affected_zone` and
//! `analyze_summary`. The queries (polars lazy scans and joins over the
//! inputs' Parquet bytes) and the exact definitions of depth, width, length,
//! molten volume and the heat-affected zone are in [`crate::analysis::track`].

use super::slots::{
    ABSORB_SUMMARY, ABSORPTION_MAP, ANALYZE_SUMMARY, DENSIFICATION, ENERGY_LEDGER, HEAT_AFFECTED_ZONE, MELT_HISTORY, MELT_POOL, PARTICLES, PEAK_TEMPERATURE,
    THERMAL_FRAMES, TRACK_PROFILE,
};
use crate::analysis::track::{self, TrackInputs, TrackParams};
use crate::pipeline::error::{non_negative, positive};
use crate::pipeline::stage::params_from;
use crate::pipeline::table::from_rows;
use crate::pipeline::{ConfigError, ParamError, Report, SceneContext, Slot, Stage, StageError, StageIo};
use serde_json::Value;

/// Checks the `[analyze]` keys.
pub fn validate(p: &TrackParams) -> Result<(), ConfigError> {
    if !(p.melt_fraction_threshold >= 0.0 && p.melt_fraction_threshold < 1.0) {
        return Err(ParamError::new("melt_fraction_threshold", p.melt_fraction_threshold, "must lie in [0, 1)").into());
    }
    non_negative("haz_temperature_rise_k", p.haz_temperature_rise_k)?;
    positive("track_half_width_m", p.track_half_width_m)?;
    if !(1..=100_000).contains(&p.track_bins) {
        return Err(ParamError::new("track_bins", f64::from(p.track_bins), "must lie in [1, 100000]").into());
    }
    Ok(())
}

pub struct Analyze;

impl Stage for Analyze {
    const NAME: &'static str = "analyze";
    const VERSION: u32 = 1;
    type Config = TrackParams;

    fn inputs() -> &'static [Slot] {
        &[THERMAL_FRAMES, PEAK_TEMPERATURE, ENERGY_LEDGER, PARTICLES, ABSORPTION_MAP, ABSORB_SUMMARY, DENSIFICATION]
    }
    fn outputs() -> &'static [Slot] {
        &[MELT_POOL, TRACK_PROFILE, MELT_HISTORY, HEAT_AFFECTED_ZONE, ANALYZE_SUMMARY]
    }
    fn defaults() -> Value {
        serde_json::to_value(TrackParams::default()).unwrap_or(Value::Null)
    }
    fn configure(section: &Value, _: &SceneContext<'_>) -> Result<TrackParams, ConfigError> {
        let p: TrackParams = params_from(section)?;
        validate(&p)?;
        Ok(p)
    }
    fn run(cfg: &TrackParams, io: &mut StageIo<'_>) -> Result<Report, StageError> {
        let inputs = TrackInputs {
            thermal_frames: io.input_parquet(&THERMAL_FRAMES)?,
            peak_temperature: io.input_parquet(&PEAK_TEMPERATURE)?,
            energy_ledger: io.input_parquet(&ENERGY_LEDGER)?,
            particles: io.input_parquet(&PARTICLES)?,
            absorption_map: io.input_parquet(&ABSORPTION_MAP)?,
            absorb_summary: io.input_parquet(&ABSORB_SUMMARY)?,
        };
        let r = track::analyze(&inputs, cfg).map_err(|e| StageError::Physics { stage: Self::NAME.into(), message: e.to_string() })?;
        io.output(&MELT_POOL, from_rows(&MELT_POOL, &r.melt_pool)?)?;
        io.output(&TRACK_PROFILE, from_rows(&TRACK_PROFILE, &r.track_profile)?)?;
        io.output(&MELT_HISTORY, from_rows(&MELT_HISTORY, &r.melt_history)?)?;
        io.output(&HEAT_AFFECTED_ZONE, from_rows(&HEAT_AFFECTED_ZONE, &r.haz)?)?;
        io.output(&ANALYZE_SUMMARY, from_rows(&ANALYZE_SUMMARY, &[r.summary])?)?;
        let s = r.summary;
        let mut report = Report::new();
        report.insert("peak_temperature_k".into(), Value::from(s.peak_temperature_k));
        report.insert("max_melt_depth_m".into(), Value::from(s.max_melt_depth_m));
        report.insert("max_melt_width_m".into(), Value::from(s.max_melt_width_m));
        report.insert("max_melt_length_m".into(), Value::from(s.max_melt_length_m));
        report.insert("max_molten_volume_m3".into(), Value::from(s.max_molten_volume_m3));
        report.insert("particles_melted".into(), Value::from(s.particles_melted));
        report.insert("haz_particles".into(), Value::from(s.haz_particles));
        report.insert("ledger_imbalance_over_laser".into(), Value::from(s.ledger_imbalance_over_laser));
        // `densification` (optional: heat with `mechanics`) is read when present.
        if io.has_input(&DENSIFICATION) {
            let d = track::densification(&io.input_parquet(&DENSIFICATION)?).map_err(|e| StageError::Physics { stage: Self::NAME.into(), message: e.to_string() })?;
            if let Some(d) = d {
                report.insert("heated_particles".into(), Value::from(d.heated_particles));
                report.insert("solid_fraction_initial".into(), Value::from(d.solid_fraction_initial));
                report.insert("solid_fraction_final".into(), Value::from(d.solid_fraction_final));
                report.insert("mean_displacement_final_m".into(), Value::from(d.mean_displacement_final_m));
                report.insert("largest_displacement_m".into(), Value::from(d.max_displacement_m));
            }
        }
        Ok(report)
    }
}
