//! The `heat` stage: the laser heats the bed particle by particle.
//!
//! Inputs: the bed (`particles`, `domain`), the absorption map of the scan
//! (`absorption_map`) and its beam positions (`absorb_summary`). Parameters:
//! [`HeatParams`] (the `[heat]` keys) and the material's thermal data.
//! Outputs `thermal_frames`, `energy_ledger` and `peak_temperature`. The
//! physics is [`crate::thermal`].
//!
//! Effects (`effects = [...]`): `contact_conduction`, `gas_conduction`,
//! `radiation_loss`, `convection_loss`, `phase_change`, `sintering`,
//! `mechanics`. An
//! effect that is off is `None` in [`HeatConfig`], so neither it nor its
//! parameters (or the material values only it reads) reach the cache key.
//!
//! `sintering` (needs `phase_change`): each touching contact whose two
//! particles both reach `sintering_melt_fraction_threshold` grows a neck by
//! the Pokluda law ([`crate::sinter::bed`]), advanced after every thermal
//! step by operator splitting ([`crate::thermal::integrate`]); the neck
//! radius replaces the contact radius in the conductance when larger. η(T):
//! the material's Arrhenius law (`melt_viscosity_*` entries), or a constant
//! `sintering_viscosity_pa_s`; γ: the material's `surface_tension_n_per_m`.
//! The optional output `necks` is written only with the effect on.
//!
//! `mechanics` (needs `sintering`): the particles move as their necks grow,
//! by the quasi-static scheme of [`crate::sinter::mechanics`] (necks hold the
//! Pokluda doublet's centre distance, other contacts are rigid, unilateral
//! and frictional with the material's `sliding_friction`, gravity acts on a
//! moved particle without contact), updated at least every
//! `mechanics_interval_s`, whenever the necks' required centre approaches
//! have grown by `mechanics_approach_tolerance_m` (several times within one
//! thermal step if they grow faster), and at every output frame. It writes the optional outputs
//! `particle_positions` and `densification` (the sintered region's envelope
//! solid fraction, [`crate::sinter::region_solid_fraction`], and its mean and
//! largest displacement). The positions feed back into the conduction at
//! every mechanics update (contact radii and gas-gap conductances of the
//! network's links from the current centre distances,
//! [`crate::sinter::feedback`]), and a link whose molten particles come into
//! contact during the run starts a neck
//! ([`crate::sinter::SinteringMechanics::coupled`]).
//!
//! The contact radius comes from the bed's overlaps, corrected from the
//! modulus the overlaps were produced with (the `domain` column
//! `contact_youngs_modulus_pa`; a bed without it is taken at the real
//! modulus, i.e. uncorrected) to the material's real modulus.
//!
//! Initial temperature (`initial_temperature`): `preheat` (the default), the
//! preheat, uniform; or `bed`, each particle's `temperature_k` of the
//! `particles` artifact (written by `import` from a bed file with a
//! temperature column, e.g. a LIGGGHTS dump of `fix heat/gran`), so a bed can
//! be compared with another code or continued from an earlier run. `bed`
//! refuses a `particles` artifact without the column, and a temperature that
//! is not finite and positive or (with `phase_change`) not below the melting
//! onset, naming the particle.
//!
//! Checkpoints ([`crate::pipeline::checkpoint`]): a long run saves its whole
//! state right after an output frame (every `--checkpoint-interval-s` of wall
//! time, and on Ctrl-C, after which it stops), and a killed or interrupted
//! run continues from it bit-identically ([`checkpoint`] lists the state).
//! The frames are streamed to the `thermal_frames` artifact as they are
//! computed ([`FrameOutput::Stream`]), so the stage's memory does not grow
//! with the frame count (a checkpointing run keeps at most
//! [`FRAME_CHUNK_ROWS`] rows since its last chunk). The frame count is still
//! refused above [`MAX_OUTPUT_FRAMES`] at configuration, naming the size
//! the frames' rows would have (the artifact, and a reader such as
//! `analyze` that loads it whole).

mod checkpoint;

use super::slots::{ABSORB_SUMMARY, ABSORPTION_MAP, DENSIFICATION, DOMAIN, ENERGY_LEDGER, NECKS, PARTICLES, PARTICLE_POSITIONS, PEAK_TEMPERATURE, THERMAL_FRAMES};
use crate::geometry::{Bed, Vec3};
use crate::sinter::{
    ArrheniusViscosity, BedSintering, ConstantViscosity, FeedbackSummary, Mechanics, MechanicsParams, MechanicsSummary, NeckRow, Pokluda, SinterParams, Sinterer, SinteringMechanics,
    SinteringMechanicsState, SurfaceTension, ViscosityLaw, region_solid_fraction,
};
use crate::pipeline::checkpoint::Checkpointer;
use crate::pipeline::interrupt;
use std::borrow::Cow;
use std::sync::{Mutex, MutexGuard};
use std::ops::ControlFlow;
use crate::pipeline::error::{non_negative, positive};
use crate::pipeline::material::PropertyValue;
use crate::pipeline::stage::params_from;
use crate::pipeline::table::{Column, build, f64s, from_rows, u32s};
use crate::pipeline::stage::OutputStream;
use crate::pipeline::{ConfigError, Material, ParamError, Report, SceneContext, Slot, Stage, StageError, StageIo};
use crate::thermal::{
    self, Bottom, ConductanceLaw, ContactConduction, ContactRadiusModel, GasGap, LaserSource, NetworkParams, PhaseChange, PhaseState, RunParams,
    Scheme, SurfaceLosses, TempFunction, ThermalMaterial, ThermalSystem,
};
use arrow_array::RecordBatch;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Most output frames of a run (`thermal_frames` holds every frame of
/// every particle; the stage streams it, its readers load it whole).
pub const MAX_OUTPUT_FRAMES: u64 = 1_000_000;

/// Largest distance between successive beam positions, per beam radius,
/// that the linear interpolation of the absorption map between them is used for.
pub const MAX_SCAN_SPACING_PER_BEAM_RADIUS: f64 = 0.5;

/// A switchable effect.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    ContactConduction,
    GasConduction,
    RadiationLoss,
    ConvectionLoss,
    PhaseChange,
    Sintering,
    Mechanics,
}

/// The bottom boundary as a scene names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BottomKind {
    /// The layer below at a fixed temperature (`bottom_temperature_k`, the preheat by default).
    Fixed,
    Adiabatic,
}

/// Where the initial temperature field comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialTemperature {
    /// The preheat, uniform.
    #[default]
    Preheat,
    /// The `temperature_k` column of `particles`.
    Bed,
}

impl InitialTemperature {
    fn is_preheat(&self) -> bool {
        *self == InitialTemperature::Preheat
    }
}

/// How contact radii are taken from the overlaps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactRadiusKind {
    /// Hertz √(R*δ) corrected to the real modulus.
    HertzCorrected,
    /// The intersection circle of the two spheres (LIGGGHTS without `area_correction`).
    Lens,
}

/// The `[heat]` keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeatParams {
    /// Laser power P [W] (polymer SLS: 2–20 W; Materials 16(2) 753 (2023) and
    /// IJCMEM 12(1) (2024) use 2–5 W at 0.5–1 m/s).
    pub laser_power_w: f64,
    /// Scan speed [m/s] (0.5–5 m/s in polymer SLS).
    pub scan_speed_m_per_s: f64,
    /// 1/e² beam radius [m]; must be the `[absorb]` beam radius (the default is the same).
    pub beam_radius_m: f64,
    /// Bed temperature before the pass [K] (PA12: 165–172 °C; 170 °C in
    /// Materials 16(2) 753 (2023), Table 1).
    pub preheat_k: f64,
    /// Initial temperature field: `preheat` (uniform) or `bed` (the
    /// `temperature_k` column of `particles`).
    pub initial_temperature: InitialTemperature,
    /// Gas above the bed [K]; unset: the preheat.
    pub ambient_temperature_k: Option<f64>,
    /// Conductivity of the gas in the pores [W/(m K)] (N₂ near 170 °C; assumption).
    pub gas_conductivity_w_per_m_k: f64,
    /// Convection coefficient at the bed surface [W/(m² K)] (natural
    /// convection of a gas over a horizontal plate, order 10; assumption).
    pub convection_coefficient_w_per_m2_k: f64,
    pub bottom: BottomKind,
    /// Temperature of a fixed bottom [K]; unset: the preheat.
    pub bottom_temperature_k: Option<f64>,
    /// Time simulated after the beam leaves the bed [s].
    pub dwell_time_s: f64,
    /// Spacing of the output frames [s].
    pub output_interval_s: f64,
    pub integrator: Scheme,
    /// Fixed time step [s]; unset: automatic.
    pub time_step_s: Option<f64>,
    /// Explicit: step = safety × stability limit, in (0, 1].
    pub explicit_safety: f64,
    /// Implicit: automatic step = this × the explicit stability limit.
    pub implicit_step_factor: f64,
    pub effects: Vec<Effect>,
    pub contact_conductance: ConductanceLaw,
    pub contact_radius: ContactRadiusKind,
    /// Gas envelope thickness over the radius (Rong & Horio; Zhou, Yu & Zulli 2009 use 0.4); sets the gas cutoff distance.
    pub fluid_layer_ratio: f64,
    /// Smallest gas gap of the continuum model [m] (of the order of the N₂
    /// mean free path at 170 °C, ~0.1 µm; assumption).
    pub min_gas_gap_m: f64,
    /// Spacing of the vertical rays that find the exposed areas [m].
    pub exposed_area_ray_spacing_m: f64,
    /// A run longer than this many steps is refused.
    pub max_steps: u64,
    /// `sintering`: melt fraction both particles of a contact must reach for its neck to grow.
    pub sintering_melt_fraction_threshold: f64,
    /// `sintering`: a constant melt viscosity [Pa s]; unset: the material's Arrhenius law.
    pub sintering_viscosity_pa_s: Option<f64>,
    /// `mechanics`: longest process time between two updates of the positions [s].
    pub mechanics_interval_s: f64,
    /// `mechanics`: largest growth of a neck's required centre approach
    /// between two updates of the positions [m] (more updates while necks grow fast).
    pub mechanics_approach_tolerance_m: f64,
    /// `mechanics`: largest constraint correction of a converged sweep [m].
    pub mechanics_tolerance_m: f64,
    /// `mechanics`: most projection sweeps per update.
    pub mechanics_max_sweeps: u32,
    /// `mechanics`: gravitational acceleration [m/s²].
    pub mechanics_gravity_m_per_s2: f64,
    /// `mechanics`: viscosity of the gas a particle without contact falls through [Pa s].
    pub mechanics_gas_viscosity_pa_s: f64,
}

impl Default for HeatParams {
    fn default() -> Self {
        Self {
            laser_power_w: 5.0,
            scan_speed_m_per_s: 1.0,
            beam_radius_m: crate::raytrace::TraceParams::default().beam_radius_m,
            preheat_k: 443.15,
            initial_temperature: InitialTemperature::Preheat,
            ambient_temperature_k: None,
            gas_conductivity_w_per_m_k: 0.035,
            convection_coefficient_w_per_m2_k: 10.0,
            bottom: BottomKind::Fixed,
            bottom_temperature_k: None,
            dwell_time_s: 1.0,
            output_interval_s: 0.01,
            integrator: Scheme::Explicit,
            time_step_s: None,
            explicit_safety: 0.5,
            implicit_step_factor: 10.0,
            effects: vec![Effect::ContactConduction, Effect::GasConduction, Effect::RadiationLoss, Effect::ConvectionLoss, Effect::PhaseChange],
            contact_conductance: ConductanceLaw::BatchelorOBrien,
            contact_radius: ContactRadiusKind::HertzCorrected,
            fluid_layer_ratio: 0.4,
            min_gas_gap_m: 0.1e-6,
            exposed_area_ray_spacing_m: 2e-6,
            max_steps: 20_000_000,
            sintering_melt_fraction_threshold: SinterParams::default().melt_fraction_threshold,
            sintering_viscosity_pa_s: None,
            mechanics_interval_s: MechanicsParams::default().interval_s,
            mechanics_approach_tolerance_m: MechanicsParams::default().approach_tolerance_m,
            mechanics_tolerance_m: MechanicsParams::default().tolerance_m,
            mechanics_max_sweeps: MechanicsParams::default().max_sweeps,
            mechanics_gravity_m_per_s2: MechanicsParams::default().gravity_m_per_s2,
            mechanics_gas_viscosity_pa_s: MechanicsParams::default().gas_viscosity_pa_s,
        }
    }
}

/// Contact conduction as configured (the real modulus only for the Hertz correction).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ContactConfig {
    pub law: ConductanceLaw,
    pub radius: ContactRadiusKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub real_youngs_modulus_pa: Option<f64>,
}

/// Losses as configured; `None` when neither loss is on.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LossConfig {
    pub ambient_temperature_k: f64,
    pub exposed_area_ray_spacing_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub convection_coefficient_w_per_m2_k: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub emissivity: Option<f64>,
}

/// Stepping as configured: only the knob of the chosen scheme.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepConfig {
    pub integrator: Scheme,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_step_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub explicit_safety: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub implicit_step_factor: Option<f64>,
    pub max_steps: u64,
}

/// The melt viscosity of the `sintering` effect.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityConfig {
    /// η = η_ref exp((E_a/R_g)(1/T − 1/T_ref)) ([`ArrheniusViscosity`]).
    Arrhenius { reference_viscosity_pa_s: f64, reference_temperature_k: f64, activation_energy_j_per_mol: f64 },
    Constant { viscosity_pa_s: f64 },
}

/// The `sintering` effect as configured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SinterConfig {
    pub melt_fraction_threshold: f64,
    pub surface_tension_n_per_m: f64,
    pub viscosity: ViscosityConfig,
}

/// The validated configuration; its serialisation is the cache key.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HeatConfig {
    pub laser_power_w: f64,
    pub scan_speed_m_per_s: f64,
    pub beam_radius_m: f64,
    pub preheat_k: f64,
    /// Absent from the key when `preheat` (the default).
    #[serde(skip_serializing_if = "InitialTemperature::is_preheat")]
    pub initial_temperature: InitialTemperature,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bottom_temperature_k: Option<f64>,
    pub dwell_time_s: f64,
    pub output_interval_s: f64,
    pub step: StepConfig,
    pub material: ThermalMaterial,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact: Option<ContactConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gas: Option<GasGap>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub losses: Option<LossConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sintering: Option<SinterConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mechanics: Option<MechanicsParams>,
}

fn temp_function(m: &Material, key: &str) -> Result<TempFunction, ConfigError> {
    let f = match m.function(key).ok_or_else(|| ConfigError::MaterialKey { key: key.into() })? {
        PropertyValue::Constant(v) => TempFunction::Constant(v),
        PropertyValue::Table(t) => TempFunction::Table { temperature_k: t.temperature_k.clone(), values: t.values.clone() },
    };
    f.check_positive().map_err(|message| ConfigError::Invalid { key: format!("material {}: property.{key}", m.file.display()), message })?;
    Ok(f)
}

fn material_value(m: &Material, key: &str) -> Result<f64, ConfigError> {
    m.get(key).ok_or_else(|| ConfigError::MaterialKey { key: key.into() })
}

impl HeatConfig {
    /// Validates the parameters against each other and the material.
    pub fn new(p: &HeatParams, m: &Material) -> Result<Self, ConfigError> {
        let on = |e: Effect| p.effects.contains(&e);
        non_negative("laser_power_w", p.laser_power_w)?;
        positive("scan_speed_m_per_s", p.scan_speed_m_per_s)?;
        positive("beam_radius_m", p.beam_radius_m)?;
        positive("preheat_k", p.preheat_k)?;
        non_negative("dwell_time_s", p.dwell_time_s)?;
        positive("output_interval_s", p.output_interval_s)?;
        // Every frame of every particle goes into thermal_frames, which its
        // readers load whole: refuse a frame count too large to hold.
        let frames = (p.dwell_time_s / p.output_interval_s).floor() + 1.0;
        if frames > MAX_OUTPUT_FRAMES as f64 {
            let per_particle = frames * std::mem::size_of::<FrameRow>() as f64;
            return Err(ParamError::new(
                "output_interval_s",
                p.output_interval_s,
                format!(
                    "must give at most {MAX_OUTPUT_FRAMES} frames over dwell_time_s = {} s; it gives {frames:e}, whose thermal_frames rows alone would need {} per particle ({} for 1000 particles)",
                    p.dwell_time_s,
                    crate::pipeline::units::bytes_human(per_particle),
                    crate::pipeline::units::bytes_human(1000.0 * per_particle)
                ),
            )
            .into());
        }
        if !(p.explicit_safety > 0.0 && p.explicit_safety <= 1.0) {
            return Err(ParamError::new("explicit_safety", p.explicit_safety, "must lie in (0, 1]").into());
        }
        positive("implicit_step_factor", p.implicit_step_factor)?;
        if let Some(dt) = p.time_step_s {
            positive("time_step_s", dt)?;
        }
        let density = material_value(m, "density_kg_per_m3")?;
        positive("density_kg_per_m3", density).map_err(|e| e.within("material"))?;
        let phase = if on(Effect::PhaseChange) {
            let ph = PhaseChange {
                melt_onset_k: material_value(m, "melt_onset_k")?,
                melt_end_k: material_value(m, "melt_end_k")?,
                crystallisation_onset_k: material_value(m, "crystallisation_onset_k")?,
                crystallisation_end_k: material_value(m, "crystallisation_end_k")?,
                latent_heat_j_per_kg: material_value(m, "latent_heat_j_per_kg")?,
            };
            ph.check().map_err(|message| ConfigError::Invalid {
                key: format!("material {}: property.crystallisation_onset_k / melt_onset_k", m.file.display()),
                message,
            })?;
            Some(ph)
        } else {
            None
        };
        if let Some(t_m1) = m.get("melt_onset_k") {
            if p.preheat_k >= t_m1 {
                return Err(ParamError::new("preheat_k", p.preheat_k, format!("must lie below the melting onset {t_m1} K of the material")).into());
            }
        }
        let material = ThermalMaterial {
            density_kg_per_m3: density,
            specific_heat_j_per_kg_k: temp_function(m, "thermal_specific_heat_j_per_kg_k")?,
            conductivity_w_per_m_k: temp_function(m, "thermal_conductivity_solid_w_per_m_k")?,
            phase,
        };
        let contact = on(Effect::ContactConduction)
            .then(|| -> Result<ContactConfig, ConfigError> {
                let real = match p.contact_radius {
                    ContactRadiusKind::HertzCorrected => Some(material_value(m, "youngs_modulus_pa")?),
                    ContactRadiusKind::Lens => None,
                };
                Ok(ContactConfig { law: p.contact_conductance, radius: p.contact_radius, real_youngs_modulus_pa: real })
            })
            .transpose()?;
        let gas = if on(Effect::GasConduction) {
            positive("gas_conductivity_w_per_m_k", p.gas_conductivity_w_per_m_k)?;
            positive("min_gas_gap_m", p.min_gas_gap_m)?;
            if !(p.fluid_layer_ratio > 0.0 && p.fluid_layer_ratio <= 1.0) {
                return Err(ParamError::new("fluid_layer_ratio", p.fluid_layer_ratio, "must lie in (0, 1]").into());
            }
            Some(GasGap { gas_conductivity_w_per_m_k: p.gas_conductivity_w_per_m_k, fluid_layer_ratio: p.fluid_layer_ratio, min_gap_m: p.min_gas_gap_m })
        } else {
            None
        };
        let (conv, rad) = (on(Effect::ConvectionLoss), on(Effect::RadiationLoss));
        let losses = if conv || rad {
            let ambient = p.ambient_temperature_k.unwrap_or(p.preheat_k);
            positive("ambient_temperature_k", ambient)?;
            positive("exposed_area_ray_spacing_m", p.exposed_area_ray_spacing_m)?;
            let convection = if conv {
                non_negative("convection_coefficient_w_per_m2_k", p.convection_coefficient_w_per_m2_k)?;
                Some(p.convection_coefficient_w_per_m2_k)
            } else {
                None
            };
            let emissivity = if rad {
                let e = material_value(m, "emissivity")?;
                crate::pipeline::error::in_range("emissivity", e, 0.0, 1.0).map_err(|e| e.within("material"))?;
                Some(e)
            } else {
                None
            };
            Some(LossConfig { ambient_temperature_k: ambient, exposed_area_ray_spacing_m: p.exposed_area_ray_spacing_m, convection_coefficient_w_per_m2_k: convection, emissivity })
        } else {
            None
        };
        let sintering = if on(Effect::Sintering) {
            if material.phase.is_none() {
                return Err(ParamError::new("effects", "sintering", "needs the `phase_change` effect (the neck grows from the melt fraction)").into());
            }
            let thr = p.sintering_melt_fraction_threshold;
            if !(thr > 0.0 && thr <= 1.0) {
                return Err(ParamError::new("sintering_melt_fraction_threshold", thr, "must lie in (0, 1]").into());
            }
            let gamma = material_value(m, "surface_tension_n_per_m")?;
            positive("surface_tension_n_per_m", gamma).map_err(|e| e.within("material"))?;
            let viscosity = match p.sintering_viscosity_pa_s {
                Some(eta) => {
                    positive("sintering_viscosity_pa_s", eta)?;
                    ViscosityConfig::Constant { viscosity_pa_s: eta }
                }
                None => {
                    let (eta, t_ref, e_a) = (
                        material_value(m, "melt_viscosity_reference_pa_s")?,
                        material_value(m, "melt_viscosity_reference_temperature_k")?,
                        material_value(m, "melt_viscosity_activation_energy_j_per_mol")?,
                    );
                    positive("melt_viscosity_reference_pa_s", eta).map_err(|e| e.within("material"))?;
                    positive("melt_viscosity_reference_temperature_k", t_ref).map_err(|e| e.within("material"))?;
                    non_negative("melt_viscosity_activation_energy_j_per_mol", e_a).map_err(|e| e.within("material"))?;
                    ViscosityConfig::Arrhenius { reference_viscosity_pa_s: eta, reference_temperature_k: t_ref, activation_energy_j_per_mol: e_a }
                }
            };
            Some(SinterConfig { melt_fraction_threshold: thr, surface_tension_n_per_m: gamma, viscosity })
        } else {
            None
        };
        let mechanics = if on(Effect::Mechanics) {
            if sintering.is_none() {
                return Err(ParamError::new("effects", "mechanics", "needs the `sintering` effect (the positions follow the necks)").into());
            }
            positive("mechanics_interval_s", p.mechanics_interval_s)?;
            positive("mechanics_approach_tolerance_m", p.mechanics_approach_tolerance_m)?;
            positive("mechanics_tolerance_m", p.mechanics_tolerance_m)?;
            if p.mechanics_max_sweeps == 0 {
                return Err(ParamError::new("mechanics_max_sweeps", p.mechanics_max_sweeps, "must be at least 1").into());
            }
            non_negative("mechanics_gravity_m_per_s2", p.mechanics_gravity_m_per_s2)?;
            positive("mechanics_gas_viscosity_pa_s", p.mechanics_gas_viscosity_pa_s)?;
            let mu = material_value(m, "sliding_friction")?;
            non_negative("sliding_friction", mu).map_err(|e| e.within("material"))?;
            Some(MechanicsParams {
                gravity_m_per_s2: p.mechanics_gravity_m_per_s2,
                gas_viscosity_pa_s: p.mechanics_gas_viscosity_pa_s,
                density_kg_per_m3: density,
                sliding_friction: mu,
                interval_s: p.mechanics_interval_s,
                approach_tolerance_m: p.mechanics_approach_tolerance_m,
                tolerance_m: p.mechanics_tolerance_m,
                max_sweeps: p.mechanics_max_sweeps,
                ..MechanicsParams::default()
            })
        } else {
            None
        };
        let bottom_temperature_k = match p.bottom {
            BottomKind::Fixed => {
                let t = p.bottom_temperature_k.unwrap_or(p.preheat_k);
                positive("bottom_temperature_k", t)?;
                Some(t)
            }
            BottomKind::Adiabatic => None,
        };
        let explicit = p.integrator == Scheme::Explicit;
        let step = StepConfig {
            integrator: p.integrator,
            time_step_s: p.time_step_s,
            explicit_safety: (explicit && p.time_step_s.is_none()).then_some(p.explicit_safety),
            implicit_step_factor: (!explicit && p.time_step_s.is_none()).then_some(p.implicit_step_factor),
            max_steps: p.max_steps,
        };
        Ok(Self {
            laser_power_w: p.laser_power_w,
            scan_speed_m_per_s: p.scan_speed_m_per_s,
            beam_radius_m: p.beam_radius_m,
            preheat_k: p.preheat_k,
            initial_temperature: p.initial_temperature,
            bottom_temperature_k,
            dwell_time_s: p.dwell_time_s,
            output_interval_s: p.output_interval_s,
            step,
            material,
            contact,
            gas,
            losses,
            sintering,
            mechanics,
        })
    }

    /// The network parameters for a bed whose overlaps were produced at
    /// `overlap_modulus_pa` (`None`: at the real modulus).
    pub fn network(&self, overlap_modulus_pa: Option<f64>) -> NetworkParams {
        NetworkParams {
            contact: self.contact.as_ref().map(|c| ContactConduction {
                law: c.law,
                radius: match (c.radius, c.real_youngs_modulus_pa) {
                    (ContactRadiusKind::HertzCorrected, Some(real)) => {
                        ContactRadiusModel::HertzCorrected { simulation_modulus_pa: overlap_modulus_pa.unwrap_or(real), real_modulus_pa: real }
                    }
                    _ => ContactRadiusModel::Lens,
                },
            }),
            gas: self.gas,
            losses: match &self.losses {
                Some(l) => SurfaceLosses { ambient_temperature_k: l.ambient_temperature_k, convection_w_per_m2_k: l.convection_coefficient_w_per_m2_k, emissivity: l.emissivity },
                None => SurfaceLosses { ambient_temperature_k: self.preheat_k, convection_w_per_m2_k: None, emissivity: None },
            },
            bottom: match self.bottom_temperature_k {
                Some(t) => Bottom::Fixed { temperature_k: t },
                None => Bottom::Adiabatic,
            },
            reference_temperature_k: self.preheat_k,
            exposed_area_ray_spacing_m: self.losses.as_ref().map_or(1.0, |l| l.exposed_area_ray_spacing_m),
        }
    }

    /// The stepping of a run ending at `end_time_s`.
    pub fn run_params(&self, end_time_s: f64) -> RunParams {
        RunParams {
            scheme: self.step.integrator,
            end_time_s,
            output_interval_s: self.output_interval_s,
            safety: self.step.explicit_safety.unwrap_or(1.0),
            implicit_step_factor: self.step.implicit_step_factor.unwrap_or(1.0),
            time_step_s: self.step.time_step_s,
            reference_temperature_k: self.preheat_k,
            max_steps: self.step.max_steps,
        }
    }
}

/// The bed of a `particles` and a `domain` artifact (the shared, validated
/// [`Bed`] the thermal network is built on), and the modulus the overlaps
/// were produced with (the optional `contact_youngs_modulus_pa` column of
/// `domain`).
pub fn bed_from(particles: &RecordBatch, domain: &RecordBatch) -> Result<(Bed, Option<f64>), StageError> {
    let b = super::bed::bed_from("heat", particles, domain)?;
    let modulus = match domain.column_by_name("contact_youngs_modulus_pa") {
        Some(_) => f64s(domain, "domain", "contact_youngs_modulus_pa")?.first().copied(),
        None => None,
    };
    Ok((b, modulus))
}

/// The laser of a scan: beam positions from `absorb_summary`, the fractions
/// of `absorption_map`, refused when the positions are too far apart.
pub fn source_from(cfg: &HeatConfig, bed: &Bed, map: &RecordBatch, summary: &RecordBatch) -> Result<LaserSource, StageError> {
    let bad = |message: String| StageError::Physics { stage: "heat".into(), message };
    let pos_idx = u32s(summary, "absorb_summary", "position_index")?;
    let (xs, ys) = (f64s(summary, "absorb_summary", "x_m")?, f64s(summary, "absorb_summary", "y_m")?);
    let mut order: Vec<usize> = (0..pos_idx.len()).collect();
    order.sort_by_key(|&k| pos_idx[k]);
    if order.iter().enumerate().any(|(k, &o)| pos_idx[o] as usize != k) {
        return Err(bad("absorb_summary position indices are not 0, 1, 2, ...".into()));
    }
    let positions: Vec<[f64; 2]> = order.iter().map(|&k| [xs[k], ys[k]]).collect();
    let max_spacing = MAX_SCAN_SPACING_PER_BEAM_RADIUS * cfg.beam_radius_m;
    for (k, w) in positions.windows(2).enumerate() {
        let s = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        if s > max_spacing * (1.0 + 1e-12) {
            return Err(bad(format!(
                "beam positions {k} and {} are {:.3} µm apart, more than {MAX_SCAN_SPACING_PER_BEAM_RADIUS} beam radius ({:.3} µm) for the interpolation of the absorption map; set [absorb] scan_spacing_um <= {:.3}",
                k + 1,
                s * 1e6,
                max_spacing * 1e6,
                max_spacing * 1e6
            )));
        }
    }
    let index_of = |id: u32| bed.ids.binary_search(&id).ok();
    let (mp, mid, mf) = (u32s(map, "absorption_map", "position_index")?, u32s(map, "absorption_map", "particle_id")?, f64s(map, "absorption_map", "absorbed_fraction")?);
    let mut fractions: Vec<Vec<(u32, f64)>> = vec![Vec::new(); positions.len()];
    for r in 0..mp.len() {
        let k = mp[r] as usize;
        let i = index_of(mid[r]).ok_or_else(|| bad(format!("absorption_map names particle {} which the bed lacks", mid[r])))?;
        fractions.get_mut(k).ok_or_else(|| bad(format!("absorption_map names beam position {k}, absorb_summary has {}", positions.len())))?.push((i as u32, mf[r]));
    }
    for f in &mut fractions {
        f.sort_by_key(|e| e.0);
    }
    LaserSource::scan(cfg.laser_power_w, cfg.scan_speed_m_per_s, cfg.beam_radius_m, &positions, fractions).map_err(bad)
}

/// One row of `thermal_frames`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrameRow {
    pub frame_index: u32,
    pub time_s: f64,
    pub particle_id: u32,
    pub temperature_k: f64,
    pub melt_fraction: f64,
    pub enthalpy_j: f64,
}

/// One row of `energy_ledger`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LedgerRow {
    pub frame_index: u32,
    pub time_s: f64,
    pub laser_input_j: f64,
    pub sensible_stored_j: f64,
    pub latent_stored_j: f64,
    pub convection_loss_j: f64,
    pub radiation_loss_j: f64,
    pub bottom_flux_j: f64,
    pub imbalance_j: f64,
}

impl LedgerRow {
    /// The row of the ledger `l` at output frame `frame_index`, time `time_s`.
    pub fn of(frame_index: u32, time_s: f64, l: thermal::Ledger) -> Self {
        let thermal::Ledger { laser_input_j, sensible_stored_j, latent_stored_j, convection_loss_j, radiation_loss_j, bottom_flux_j, imbalance_j } = l;
        Self { frame_index, time_s, laser_input_j, sensible_stored_j, latent_stored_j, convection_loss_j, radiation_loss_j, bottom_flux_j, imbalance_j }
    }
}

/// One row of `necks`: the artifact row, converted from the sintering's
/// [`NeckRow`] (field by field, so a renamed physics field cannot rename a
/// column; a new one does not compile until it is placed here or left out).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NeckArtifactRow {
    pub frame_index: u32,
    pub particle_i: u32,
    pub particle_j: u32,
    pub neck_radius_m: f64,
    pub theta_rad: f64,
}

impl From<&NeckRow> for NeckArtifactRow {
    fn from(n: &NeckRow) -> Self {
        let NeckRow { frame_index, particle_i, particle_j, neck_radius_m, theta_rad } = *n;
        Self { frame_index, particle_i, particle_j, neck_radius_m, theta_rad }
    }
}

/// One row of `peak_temperature`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PeakRow {
    pub particle_id: u32,
    pub t_max_k: f64,
    pub time_of_max_s: f64,
    pub time_above_melt_onset_s: f64,
    pub final_melt_fraction: f64,
}

/// The `peak_temperature` batch, built column by column: one row per
/// particle, too many for [`from_rows`] (a JSON map per row, about 630 bytes
/// a particle, was the stage's largest allocation). The same values.
fn peak_batch(rows: &[PeakRow]) -> Result<RecordBatch, crate::pipeline::StoreError> {
    use Column as C;
    let cols = vec![
        C::of_u32(rows, |r| r.particle_id),
        C::of_f64(rows, |r| r.t_max_k),
        C::of_f64(rows, |r| r.time_of_max_s),
        C::of_f64(rows, |r| r.time_above_melt_onset_s),
        C::of_f64(rows, |r| r.final_melt_fraction),
    ];
    build(&PEAK_TEMPERATURE, cols)
}

/// The `necks` batch (one row per neck and frame), column by column as
/// [`peak_batch`], from the artifact rows ([`NeckArtifactRow`]).
fn neck_batch(necks: &[NeckRow]) -> Result<RecordBatch, crate::pipeline::StoreError> {
    use Column as C;
    let rows: Vec<NeckArtifactRow> = necks.iter().map(NeckArtifactRow::from).collect();
    let cols = vec![
        C::of_u32(&rows, |r| r.frame_index),
        C::of_u32(&rows, |r| r.particle_i),
        C::of_u32(&rows, |r| r.particle_j),
        C::of_f64(&rows, |r| r.neck_radius_m),
        C::of_f64(&rows, |r| r.theta_rad),
    ];
    build(&NECKS, cols)
}

/// The `particle_positions` batch (one row per particle and frame), column by
/// column as [`peak_batch`].
fn position_batch(rows: &[PositionRow]) -> Result<RecordBatch, crate::pipeline::StoreError> {
    use Column as C;
    let cols = vec![
        C::of_u32(rows, |r| r.frame_index),
        C::of_f64(rows, |r| r.time_s),
        C::of_u32(rows, |r| r.particle_id),
        C::of_f64(rows, |r| r.x_m),
        C::of_f64(rows, |r| r.y_m),
        C::of_f64(rows, |r| r.z_m),
        C::of_f64(rows, |r| r.displacement_m),
    ];
    build(&PARTICLE_POSITIONS, cols)
}

/// Everything a heat run produces, as rows.
pub struct HeatResult {
    /// `thermal_frames` rows ([`FrameOutput::Rows`]; empty when streamed).
    pub frames: Vec<FrameRow>,
    /// The stream the frames went to ([`FrameOutput::Stream`]), to be put.
    pub frames_stream: Option<OutputStream>,
    pub ledger: Vec<LedgerRow>,
    pub peaks: Vec<PeakRow>,
    pub summary: thermal::RunSummary,
    pub system_links: usize,
    pub system_contacts: usize,
    pub laser_energy_j: f64,
    /// `necks` rows (`None`: sintering off).
    pub necks: Option<Vec<NeckRow>>,
    /// Touching contacts the sintering watched.
    pub sintering_contacts: usize,
    /// `particle_positions` and `densification` (`None`: mechanics off).
    pub mechanics: Option<MechanicsResult>,
}

/// Voxels per mean radius of the heated particles in the solid-fraction
/// measure of `densification` ([`region_solid_fraction`]).
pub const DENSIFICATION_VOXELS_PER_RADIUS: f64 = 4.0;

/// One row of `particle_positions`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PositionRow {
    pub frame_index: u32,
    pub time_s: f64,
    pub particle_id: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub displacement_m: f64,
}

/// One row of `densification`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DensificationRow {
    pub frame_index: u32,
    pub time_s: f64,
    pub heated_particles: u32,
    pub solid_fraction: f64,
    pub mean_displacement_m: f64,
    pub max_displacement_m: f64,
}

/// The sintering (and mechanics) of a run, dispatched once on the viscosity law.
enum Sintering {
    Arrhenius(SinteringMechanics<Pokluda, ArrheniusViscosity>),
    Constant(SinteringMechanics<Pokluda, ConstantViscosity>),
}

/// The `mechanics` part of a run.
pub struct MechanicsResult {
    /// `particle_positions` rows.
    pub positions: Vec<PositionRow>,
    /// `densification` rows.
    pub densification: Vec<DensificationRow>,
    pub summary: MechanicsSummary,
    /// Counters of the conduction feedback.
    pub feedback: FeedbackSummary,
    /// Particles of the heated region.
    pub heated_particles: usize,
}

impl Sintering {
    fn new(c: &SinterConfig, mech: Option<&MechanicsParams>, sys: &ThermalSystem) -> Result<Self, thermal::ThermalError> {
        fn make<V: ViscosityLaw>(c: &SinterConfig, v: V, mech: Option<&MechanicsParams>, sys: &ThermalSystem) -> Result<SinteringMechanics<Pokluda, V>, thermal::ThermalError> {
            let params = SinterParams {
                melt_fraction_threshold: c.melt_fraction_threshold,
                surface_tension: SurfaceTension::Constant { surface_tension_n_per_m: c.surface_tension_n_per_m },
            };
            let bed = BedSintering::new(Sinterer::new(Pokluda, v, params), sys);
            let mechanics = match mech {
                Some(p) => Some(Mechanics::for_bed(p.clone(), &sys.bed, &bed.contacts)?),
                None => None,
            };
            Ok(SinteringMechanics::coupled(bed, mechanics, sys))
        }
        Ok(match c.viscosity {
            ViscosityConfig::Arrhenius { reference_viscosity_pa_s, reference_temperature_k, activation_energy_j_per_mol } => Self::Arrhenius(make(
                c,
                ArrheniusViscosity { reference_viscosity_pa_s, reference_temperature_k, activation_energy_j_per_mol },
                mech,
                sys,
            )?),
            ViscosityConfig::Constant { viscosity_pa_s } => Self::Constant(make(c, ConstantViscosity { viscosity_pa_s }, mech, sys)?),
        })
    }
    fn state(&self) -> SinteringMechanicsState {
        match self {
            Self::Arrhenius(b) => b.state(),
            Self::Constant(b) => b.state(),
        }
    }
    fn restore(&mut self, s: SinteringMechanicsState) -> Result<(), thermal::ThermalError> {
        match self {
            Self::Arrhenius(b) => b.restore(s),
            Self::Constant(b) => b.restore(s),
        }
    }
    fn hook(&mut self) -> &mut dyn thermal::StepHook {
        match self {
            Self::Arrhenius(b) => b,
            Self::Constant(b) => b,
        }
    }
    #[allow(clippy::type_complexity)]
    fn into_parts(self) -> (Vec<NeckRow>, usize, Option<(Vec<(u32, f64, Vec<Vec3>)>, Mechanics, FeedbackSummary)>) {
        fn parts<V: ViscosityLaw>(b: SinteringMechanics<Pokluda, V>) -> (Vec<NeckRow>, usize, Option<(Vec<(u32, f64, Vec<Vec3>)>, Mechanics, FeedbackSummary)>) {
            let n = b.sintering.contacts.len();
            let fb = b.feedback.map(|f| f.summary).unwrap_or_default();
            (b.sintering.rows, n, b.mechanics.map(|m| (b.frames, m, fb)))
        }
        match self {
            Self::Arrhenius(b) => parts(b),
            Self::Constant(b) => parts(b),
        }
    }
}

/// The initial temperatures the configuration asks for: `None` for the
/// preheat; for `bed`, the `temperature_k` column of `particles` (in its id
/// order, the bed's), each finite, positive and, with phase change, below
/// the melting onset.
pub fn initial_temperatures(cfg: &HeatConfig, particles: &RecordBatch) -> Result<Option<Vec<f64>>, StageError> {
    if cfg.initial_temperature.is_preheat() {
        return Ok(None);
    }
    let bad = |message: String| StageError::Physics { stage: "heat".into(), message };
    if particles.column_by_name("temperature_k").is_none() {
        return Err(bad(
            "initial_temperature = \"bed\" needs a `temperature_k` column in `particles`; this bed has none (import a bed file with a \
             temperature_k/temperature_c column or a LIGGGHTS dump with f_Temp, or set initial_temperature = \"preheat\")"
                .into(),
        ));
    }
    let t = f64s(particles, "particles", "temperature_k")?;
    let ids = u32s(particles, "particles", "particle_id")?;
    let upper = cfg.material.phase.as_ref().map(|p| p.melt_onset_k);
    for (&id, &tk) in ids.iter().zip(t) {
        let ok = tk.is_finite() && tk > 0.0 && upper.is_none_or(|u| tk < u);
        if !ok {
            let range = match upper {
                Some(u) => format!("(0, {u}) K, below the melting onset (phase_change is on)"),
                None => "(0, inf) K".into(),
            };
            return Err(bad(format!("initial_temperature = \"bed\": particles.temperature_k of particle {id} is {tk} K, outside {range}")));
        }
    }
    Ok(Some(t.to_vec()))
}

/// Rows of `particle_positions` and `densification` from the centres at every
/// frame. The heated region is the particles that sintered: those with a
/// grown neck (θ > 0) at the end of the run ([`Mechanics::sintered`]).
pub fn mechanics_rows(frames: &[(u32, f64, Vec<Vec3>)], m: &Mechanics) -> MechanicsResult {
    use rayon::prelude::*;
    let heated: Vec<bool> = m.sintered().to_vec();
    let heated_particles = heated.iter().filter(|&&h| h).count();
    let mean_r = m.radii_m.iter().zip(&heated).filter(|(_, h)| **h).map(|(r, _)| *r).sum::<f64>() / heated_particles.max(1) as f64;
    let voxel_m = mean_r / DENSIFICATION_VOXELS_PER_RADIUS;
    let mut positions = Vec::with_capacity(frames.len() * m.ids.len());
    for (frame_index, time_s, centres) in frames {
        for (i, c) in centres.iter().enumerate() {
            let w = m.periodic.wrap(*c);
            positions.push(PositionRow {
                frame_index: *frame_index,
                time_s: *time_s,
                particle_id: m.ids[i],
                x_m: w.x,
                y_m: w.y,
                z_m: w.z,
                displacement_m: (*c - m.reference_m[i]).norm(),
            });
        }
    }
    let densification = frames
        .par_iter()
        .map(|(frame_index, time_s, centres)| {
            let (mut sum, mut max) = (0.0, 0.0_f64);
            for (i, c) in centres.iter().enumerate().filter(|(i, _)| heated[*i]) {
                let d = (*c - m.reference_m[i]).norm();
                sum += d;
                max = max.max(d);
            }
            let solid_fraction = if heated_particles > 0 { region_solid_fraction(centres, &m.radii_m, m.periodic, &heated, voxel_m) } else { f64::NAN };
            DensificationRow {
                frame_index: *frame_index,
                time_s: *time_s,
                heated_particles: heated_particles as u32,
                solid_fraction,
                mean_displacement_m: if heated_particles > 0 { sum / heated_particles as f64 } else { 0.0 },
                max_displacement_m: max,
            }
        })
        .collect();
    MechanicsResult { positions, densification, summary: m.summary, feedback: FeedbackSummary::default(), heated_particles }
}

/// Runs the heat physics on a bed and a source (the stage without artifacts).
/// `initial_k`: per-particle initial temperatures (`None`: the preheat).
pub fn simulate(
    cfg: &HeatConfig,
    bed: Bed,
    overlap_modulus_pa: Option<f64>,
    initial_k: Option<&[f64]>,
    src: &LaserSource,
) -> Result<HeatResult, thermal::ThermalError> {
    simulate_or_stop(cfg, bed, overlap_modulus_pa, initial_k, src, None, FrameOutput::Rows)
        .map_err(|e| match e {
            Halt::Stopped(s) => thermal::ThermalError::Interrupted { time_s: s.time_s, steps: s.steps },
            Halt::Failed(e) => e,
            // Rows in memory: only building a frame's batch can fail.
            Halt::Output(e) => thermal::ThermalError::InvalidBed { message: e.to_string() },
        })
}

/// Rows of `thermal_frames` gathered before a checkpoint saves them as a
/// chunk, at most: a chunk is also cut when the rows since the last one
/// reach this many (the Parquet row-group size), so memory between two
/// checkpoints does not grow with the frame count either.
pub const FRAME_CHUNK_ROWS: usize = crate::pipeline::parquet_io::ROW_GROUP_ROWS;

/// Where [`simulate_or_stop`] puts the `thermal_frames` rows.
pub enum FrameOutput<'f> {
    /// As rows, in [`HeatResult::frames`] (what [`simulate`] does).
    Rows,
    /// Streamed frame by frame into an [`OutputStream`] the function opens
    /// (the stage: the frames are never all in memory); it is called again
    /// for a fresh stream when a checkpoint's frames fail to replay.
    Stream(&'f dyn Fn() -> Result<OutputStream, StageError>),
}

/// The output rows emitted so far: the frames gone to their output (rows
/// or a stream) and, when the run checkpoints, the hashes of the chunks the
/// checkpoints saved them in plus the rows since the last chunk; the ledger
/// rows (one per frame) whole.
struct Emitted {
    rows: Option<Vec<FrameRow>>,
    stream: Option<OutputStream>,
    /// `Some` when the run checkpoints: this frame's rows since the last chunk.
    pending: Option<Vec<RecordBatch>>,
    pending_rows: usize,
    /// Hashes of the `thermal_frames` chunks saved so far, in row order.
    chunks: Vec<String>,
    ledger: Vec<LedgerRow>,
    /// The first failure to write a frame (then the rest are dropped and
    /// the stage fails after the run).
    failed: Option<StageError>,
}

impl Emitted {
    fn new(output: &FrameOutput<'_>, checkpoints: bool) -> Result<Self, StageError> {
        let (rows, stream) = match output {
            FrameOutput::Rows => (Some(Vec::new()), None),
            FrameOutput::Stream(open) => (None, Some(open()?)),
        };
        Ok(Self { rows, stream, pending: checkpoints.then(Vec::new), pending_rows: 0, chunks: Vec::new(), ledger: Vec::new(), failed: None })
    }

    /// Adds the rows of one frame (a `thermal_frames` batch).
    fn push(&mut self, batch: RecordBatch) {
        self.output(&batch);
        if let Some(p) = &mut self.pending {
            self.pending_rows += batch.num_rows();
            p.push(batch);
        }
    }

    /// Writes rows to the output only (the frames of a checkpoint, already in its chunks).
    fn output(&mut self, batch: &RecordBatch) {
        if self.failed.is_some() {
            return;
        }
        if let Some(rows) = &mut self.rows {
            match frame_rows(batch) {
                Ok(r) => rows.extend(r),
                Err(e) => self.failed = Some(e),
            }
        }
        if let Some(s) = &mut self.stream {
            if let Err(e) = s.write(batch) {
                self.failed = Some(e);
            }
        }
    }

    /// Saves the rows since the last chunk as a chunk (if any).
    fn cut_chunk(&mut self, handle: &mut Checkpointer<'_>) -> Result<(), String> {
        let Some(p) = self.pending.as_mut().filter(|p| !p.is_empty()) else { return Ok(()) };
        let batch = arrow_select::concat::concat_batches(&(THERMAL_FRAMES.schema)(), p.iter()).map_err(|e| e.to_string())?;
        let hash = handle.put_chunk("thermal_frames", &batch).map_err(|e| e.to_string())?;
        self.chunks.push(hash);
        p.clear();
        self.pending_rows = 0;
        Ok(())
    }
}

/// The `thermal_frames` batch of one frame: every particle, in bed order.
fn frame_batch(index: u32, time_s: f64, ids: &[u32], states: &[PhaseState], enthalpy_j: &[f64]) -> Result<RecordBatch, StageError> {
    let n = ids.len();
    Ok(build(
        &THERMAL_FRAMES,
        vec![
            Column::U32(vec![index; n]),
            Column::F64(vec![time_s; n]),
            Column::U32(ids.to_vec()),
            Column::F64(states.iter().map(|s| s.temperature_k).collect()),
            Column::F64(states.iter().map(|s| s.melt_fraction).collect()),
            Column::F64(enthalpy_j.to_vec()),
        ],
    )?)
}

/// The rows of a `thermal_frames` batch.
fn frame_rows(b: &RecordBatch) -> Result<Vec<FrameRow>, StageError> {
    let t = "thermal_frames";
    let (fi, ft, fp, ftk, fm, fh) = (u32s(b, t, "frame_index")?, f64s(b, t, "time_s")?, u32s(b, t, "particle_id")?, f64s(b, t, "temperature_k")?, f64s(b, t, "melt_fraction")?, f64s(b, t, "enthalpy_j")?);
    Ok((0..fi.len())
        .map(|k| FrameRow { frame_index: fi[k], time_s: ft[k], particle_id: fp[k], temperature_k: ftk[k], melt_fraction: fm[k], enthalpy_j: fh[k] })
        .collect())
}

/// The value behind a mutex shared by the step loop's hook, its frame
/// callback and its checkpoint saver (one thread at a time: the step loop's;
/// a mutex only because that loop runs on a worker thread of the pool). A
/// poisoned lock (a panic elsewhere) still yields the value.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The sintering hook shared with the checkpoint saver (which reads its
/// state between steps).
struct SharedHook<'a>(&'a Mutex<Sintering>);

impl thermal::StepHook for SharedHook<'_> {
    fn after_step(&mut self, step: &thermal::StepView<'_>, links: &mut thermal::LinkValues<'_>) -> Result<(), thermal::ThermalError> {
        lock(self.0).hook().after_step(step, links)
    }
    fn on_frame(&mut self, frame_index: u32, time_s: f64) {
        lock(self.0).hook().on_frame(frame_index, time_s)
    }
}

/// Saves [`checkpoint::HeatState`]s through the stage's handle; after a save
/// asked for by Ctrl-C ([`interrupt`]) it stops the run.
struct Saver<'h, 'a, 'r> {
    handle: &'h mut Checkpointer<'a>,
    emitted: &'r Mutex<Emitted>,
    sintering: Option<&'r Mutex<Sintering>>,
    /// The step of the last state saved by this run.
    saved_step: Option<u64>,
}

impl thermal::RunCheckpoints for Saver<'_, '_, '_> {
    fn due(&mut self, steps: u64) -> bool {
        // Called after every frame: cut a chunk once enough rows are pending.
        let mut e = lock(self.emitted);
        if e.pending_rows >= FRAME_CHUNK_ROWS {
            if let Err(why) = e.cut_chunk(self.handle) {
                tracing::warn!("heat: thermal_frames chunk not saved: {why}");
            }
        }
        interrupt::requested() || self.handle.due(steps)
    }
    fn save(&mut self, state: &thermal::RunState) -> ControlFlow<()> {
        let mut e = lock(self.emitted);
        // The frames since the last chunk become one; earlier chunks are reused.
        let cut = e.cut_chunk(self.handle);
        let s = checkpoint::HeatState {
            thermal: Cow::Borrowed(state),
            frame_chunks: Cow::Borrowed(&e.chunks),
            ledger: Cow::Borrowed(&e.ledger),
            sintering: self.sintering.map(|h| lock(h).state()),
        };
        match cut.and_then(|()| checkpoint::encode(&s)) {
            Ok(c) => {
                let before = self.handle.saves().0;
                self.handle.save(&c);
                if self.handle.saves().0 > before {
                    self.saved_step = Some(state.steps);
                }
            }
            Err(why) => tracing::warn!("heat: checkpoint at step {} not saved: {why}", state.steps),
        }
        if interrupt::requested() { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
    }
}

/// Why [`simulate_or_stop`] returned without a result.
#[derive(Debug)]
pub enum Halt {
    /// Ctrl-C: stopped at a clean point.
    Stopped(Stopped),
    Failed(thermal::ThermalError),
    /// Writing the frames to their output failed.
    Output(StageError),
}

impl From<thermal::ThermalError> for Halt {
    fn from(e: thermal::ThermalError) -> Self {
        Halt::Failed(e)
    }
}

/// How a run interrupted by Ctrl-C ended: at which step, and whether its state was saved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stopped {
    pub steps: u64,
    pub time_s: f64,
    pub saved: bool,
}

/// [`simulate`] continuing from the checkpoint of `checkpoints` when it holds
/// one that fits, and saving checkpoints there when they are due (module doc
/// of [`checkpoint`]), with the frames going to `frames`. The result is
/// bit-identical to [`simulate`]'s. On Ctrl-C ([`interrupt`]) it saves at the
/// next frame and stops ([`Halt::Stopped`]).
pub fn simulate_or_stop(
    cfg: &HeatConfig,
    bed: Bed,
    overlap_modulus_pa: Option<f64>,
    initial_k: Option<&[f64]>,
    src: &LaserSource,
    mut checkpoints: Option<&mut Checkpointer<'_>>,
    frames: FrameOutput<'_>,
) -> Result<HeatResult, Halt> {
    let sys = ThermalSystem::build(bed, cfg.material.clone(), cfg.network(overlap_modulus_pa))?;
    let initial: Vec<PhaseState> = match initial_k {
        Some(t) if t.len() == sys.len() => t.iter().map(|&temperature_k| PhaseState { temperature_k, melt_fraction: 0.0 }).collect(),
        Some(t) => return Err(thermal::ThermalError::InvalidBed { message: format!("{} initial temperatures for {} particles", t.len(), sys.len()) }.into()),
        None => vec![PhaseState { temperature_k: cfg.preheat_k, melt_fraction: 0.0 }; sys.len()],
    };
    if let Some((i, s)) = initial.iter().enumerate().find(|(_, s)| !(s.temperature_k.is_finite() && s.temperature_k > 0.0)) {
        return Err(thermal::ThermalError::InvalidBed { message: format!("particle {} has initial temperature {} K", sys.bed.ids[i], s.temperature_k) }.into());
    }
    let rp = cfg.run_params(src.end_time_s() + cfg.dwell_time_s);
    let ids: &[u32] = &sys.bed.ids;
    let new_sintering = || cfg.sintering.as_ref().map(|c| Sintering::new(c, cfg.mechanics.as_ref(), &sys)).transpose();
    let mut sintering = new_sintering()?;
    let mut emitted = Emitted::new(&frames, checkpoints.is_some()).map_err(Halt::Output)?;
    let mut from = None;
    if let Some(h) = checkpoints.as_deref_mut() {
        if let Some(saved) = h.load() {
            let shape = checkpoint::Shape { particles: sys.len(), links: sys.links.len(), sintering: sintering.is_some(), mechanics: cfg.mechanics.is_some() };
            let restored = checkpoint::decode(&saved, shape).and_then(|s| {
                let checkpoint::HeatState { thermal, frame_chunks, ledger, sintering: hook_state } = s;
                if let (Some(b), Some(st)) = (sintering.as_mut(), hook_state) {
                    b.restore(st).map_err(|e| e.to_string())?;
                }
                // The saved frames go to the output again, a chunk at a time.
                let want = sys.len() * thermal.next_frame_index as usize;
                let mut rows = 0;
                for (k, hash) in frame_chunks.iter().enumerate() {
                    let batch = h.chunk(hash).map_err(|e| format!("thermal_frames chunk {k}: {e}"))?;
                    rows += batch.num_rows();
                    if rows > want {
                        break;
                    }
                    emitted.output(&batch);
                }
                if rows != want {
                    return Err(format!("{rows} thermal_frames rows saved for {} frames of {} particles", thermal.next_frame_index, sys.len()));
                }
                if let Some(e) = emitted.failed.take() {
                    return Err(format!("replaying the saved frames: {e}"));
                }
                emitted.chunks = frame_chunks.into_owned();
                emitted.ledger = ledger.into_owned();
                Ok(thermal.into_owned())
            });
            match restored {
                Ok(state) => {
                    tracing::info!("heat: resumed from the checkpoint at step {} (t = {} s)", state.steps, state.time_s);
                    from = Some(state);
                }
                Err(why) => {
                    h.reject(&why);
                    // A failed restore may leave the hook half replaced and
                    // the output half replayed: both start afresh.
                    sintering = new_sintering()?;
                    emitted = Emitted::new(&frames, true).map_err(Halt::Output)?;
                }
            }
        }
    }
    let emitted = Mutex::new(emitted);
    let sintering = sintering.map(Mutex::new);
    let mut hook = sintering.as_ref().map(SharedHook);
    let mut saver = checkpoints.map(|handle| Saver { handle, emitted: &emitted, sintering: sintering.as_ref(), saved_step: None });
    let resume = thermal::Resume { from, checkpoints: saver.as_mut().map(|s| s as &mut dyn thermal::RunCheckpoints) };
    let run = thermal::run_resumable(&sys, src, initial, &rp, hook.as_mut().map(|h| h as &mut dyn thermal::StepHook), resume, &mut |f| {
        let mut e = lock(&emitted);
        match frame_batch(f.index, f.time_s, ids, f.states, f.enthalpy_j) {
            Ok(b) => e.push(b),
            Err(err) => e.failed = e.failed.take().or(Some(err)),
        }
        e.ledger.push(LedgerRow::of(f.index, f.time_s, f.ledger));
    });
    let summary = match run {
        Ok(s) => s,
        Err(thermal::ThermalError::Interrupted { time_s, steps }) => {
            let saved = saver.as_ref().and_then(|s| s.saved_step) == Some(steps);
            return Err(Halt::Stopped(Stopped { steps, time_s, saved }));
        }
        Err(e) => return Err(e.into()),
    };
    drop(saver);
    let Emitted { rows, stream, ledger, failed, .. } = emitted.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(e) = failed {
        return Err(Halt::Output(e));
    }
    let frames = rows.unwrap_or_default();
    let sintering = sintering.map(|m| m.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner));
    let has_phase = cfg.material.phase.is_some();
    let peaks = summary
        .peaks
        .iter()
        .zip(&summary.final_states)
        .zip(ids)
        .map(|((pk, s), &id)| PeakRow {
            particle_id: id,
            t_max_k: pk.max_temperature_k,
            time_of_max_s: pk.time_of_max_s,
            time_above_melt_onset_s: if has_phase { pk.time_above_melt_onset_s } else { f64::NAN },
            final_melt_fraction: s.melt_fraction,
        })
        .collect();
    let (necks, sintering_contacts, mechanics) = match sintering.map(Sintering::into_parts) {
        Some((rows, n, mech)) => {
            (Some(rows), n, mech.map(|(frames, m, fb)| MechanicsResult { feedback: fb, ..mechanics_rows(&frames, &m) }))
        }
        None => (None, 0, None),
    };
    Ok(HeatResult {
        frames,
        frames_stream: stream,
        ledger,
        peaks,
        system_links: sys.links.len(),
        system_contacts: sys.contact_count(),
        laser_energy_j: src.total_energy_j(),
        summary,
        necks,
        sintering_contacts,
        mechanics,
    })
}

pub struct Heat;

impl Stage for Heat {
    const NAME: &'static str = "heat";
    /// 2: a scan of zero laser power no longer limits the step.
    /// 3: with `mechanics`, the conduction follows the positions and necks
    /// form at contacts made during the run; the h → T inversion stops on a
    /// converged Newton step instead of bisecting to 1e-13 relative
    /// (temperatures change by < 1e-9 K).
    /// 4: on the melting curve the apparent heat capacity of the implicit
    /// schemes includes the latent heat (it was left out: the melt-fraction
    /// slope tested φ_curve > φ_old, false on the curve itself).
    /// 5: with `mechanics`, the positions are also updated when the necks'
    /// required approaches have grown by `mechanics_approach_tolerance_m`
    /// (several updates within a thermal step, at the necks' angles of
    /// their times), and a neck formed during the run is dated back to the
    /// moment of contact with the contact distance as its rest distance
    /// (formation was quantised by the interval: 45 % neck-radius error on
    /// the laser track at the default interval).
    /// 6: with `mechanics`, a particle without contact falls only until it
    /// first touches (it fell a whole update into its partner and slid out
    /// sideways, a 1.2 µm position error on the laser track that no schedule
    /// removed), and a settling update converges on a forward-and-backward
    /// pair of sweeps (incompatible constraints kept single sweeps cycling
    /// at the cap).
    /// Also 6: `thermal_frames` is written in row groups of 8192 rows instead of
    /// 65536 (`parquet_io::SLOT_ROW_GROUP_ROWS`: the streaming writer holds
    /// one row group, 6.2 MB at 65536 rows); the same values, other bytes
    /// once a run has more than 8192 frame rows.
    const VERSION: u32 = 6;
    type Config = HeatConfig;

    fn inputs() -> &'static [Slot] {
        &[PARTICLES, DOMAIN, ABSORPTION_MAP, ABSORB_SUMMARY]
    }
    fn outputs() -> &'static [Slot] {
        &[THERMAL_FRAMES, ENERGY_LEDGER, PEAK_TEMPERATURE, NECKS, PARTICLE_POSITIONS, DENSIFICATION]
    }
    fn defaults() -> Value {
        serde_json::to_value(HeatParams::default()).unwrap_or(Value::Null)
    }
    fn configure(section: &Value, ctx: &SceneContext<'_>) -> Result<HeatConfig, ConfigError> {
        let p: HeatParams = params_from(section)?;
        HeatConfig::new(&p, ctx.material)
    }
    /// Effects that are off are `None` in the configuration and absent from
    /// its serialisation, so the configuration itself is the key.
    /// The whole key: every parameter shapes the trajectory (the end time
    /// fixes where the last frame lands), so a checkpoint only resumes the
    /// same run.
    fn trajectory_params(cfg: &HeatConfig) -> Option<Value> {
        serde_json::to_value(cfg).ok()
    }

    fn run(cfg: &HeatConfig, io: &mut StageIo<'_>) -> Result<Report, StageError> {
        let physics = |e: thermal::ThermalError| StageError::Physics { stage: Self::NAME.into(), message: e.to_string() };
        let (bed, modulus) = bed_from(io.input(&PARTICLES)?, io.input(&DOMAIN)?)?;
        if modulus.is_none() && cfg.contact.as_ref().is_some_and(|c| c.radius == ContactRadiusKind::HertzCorrected) {
            tracing::warn!("domain has no contact_youngs_modulus_pa column: contact radii taken at the real modulus (uncorrected)");
        }
        let src = source_from(cfg, &bed, io.input(&ABSORPTION_MAP)?, io.input(&ABSORB_SUMMARY)?)?;
        let initial = initial_temperatures(cfg, io.input(&PARTICLES)?)?;
        let store = io.store().cloned();
        let open = || OutputStream::open(store.as_ref(), &THERMAL_FRAMES);
        let r = match simulate_or_stop(cfg, bed, modulus, initial.as_deref(), &src, io.checkpoint(), FrameOutput::Stream(&open)) {
            Ok(r) => r,
            Err(Halt::Stopped(s)) => {
                let kept = if s.saved { "with its checkpoint saved: a rerun resumes from there" } else { "but its checkpoint could not be saved: a rerun starts over" };
                return Err(StageError::Interrupted { stage: Self::NAME.into(), message: format!("at step {} (t = {} s) {kept}", s.steps, s.time_s) });
            }
            Err(Halt::Failed(e)) => return Err(physics(e)),
            Err(Halt::Output(e)) => return Err(e),
        };
        let mut r = r;
        let stream = r.frames_stream.take().ok_or_else(|| StageError::Physics { stage: Self::NAME.into(), message: "the frames were not streamed".into() })?;
        io.put_stream(stream)?;
        io.output(&ENERGY_LEDGER, from_rows(&ENERGY_LEDGER, &r.ledger)?)?;
        io.output(&PEAK_TEMPERATURE, peak_batch(&r.peaks)?)?;
        if let Some(necks) = &r.necks {
            io.output(&NECKS, neck_batch(necks)?)?;
        }
        if let Some(m) = &r.mechanics {
            io.output(&PARTICLE_POSITIONS, position_batch(&m.positions)?)?;
            io.output(&DENSIFICATION, from_rows(&DENSIFICATION, &m.densification)?)?;
        }

        let last = r.ledger.last().copied();
        let peak = r.peaks.iter().map(|p| p.t_max_k).fold(f64::NAN, f64::max);
        let melted = r.summary.final_states.iter().filter(|s| s.melt_fraction > 0.0).count();
        let fully = r.summary.final_states.iter().filter(|s| s.melt_fraction >= 1.0).count();
        let mut report = Report::new();
        report.insert("peak_temperature_k".into(), Value::from(peak));
        report.insert("molten_particles".into(), Value::from(melted));
        report.insert("fully_molten_particles".into(), Value::from(fully));
        report.insert("particles".into(), Value::from(r.peaks.len()));
        report.insert("laser_energy_j".into(), Value::from(r.laser_energy_j));
        report.insert("ledger_imbalance_j".into(), Value::from(last.map_or(0.0, |l| l.imbalance_j)));
        report.insert(
            "ledger_imbalance_over_laser".into(),
            Value::from(last.map_or(0.0, |l| if l.laser_input_j > 0.0 { l.imbalance_j / l.laser_input_j } else { 0.0 })),
        );
        report.insert("steps".into(), Value::from(r.summary.steps));
        report.insert("factorisations".into(), Value::from(r.summary.factorisations));
        report.insert("smallest_step_s".into(), Value::from(r.summary.smallest_step_s));
        report.insert("largest_step_s".into(), Value::from(r.summary.largest_step_s));
        report.insert("stability_limit_s".into(), Value::from(r.summary.initial_stability_limit_s));
        report.insert("links".into(), Value::from(r.system_links));
        report.insert("contacts".into(), Value::from(r.system_contacts));
        report.insert("contact_modulus_from_domain".into(), Value::from(modulus.is_some()));
        if let Some(necks) = &r.necks {
            let last_frame = necks.last().map(|n| n.frame_index);
            let last: Vec<&NeckRow> = necks.iter().filter(|n| Some(n.frame_index) == last_frame).collect();
            report.insert("sintering_contacts".into(), Value::from(r.sintering_contacts));
            report.insert("necks_final".into(), Value::from(last.len()));
            report.insert("max_neck_radius_m".into(), Value::from(last.iter().map(|n| n.neck_radius_m).fold(0.0, f64::max)));
            report.insert("max_neck_theta_rad".into(), Value::from(last.iter().map(|n| n.theta_rad).fold(0.0, f64::max)));
        }
        if let Some(m) = &r.mechanics {
            let (first, last) = (m.densification.first(), m.densification.last());
            report.insert("heated_particles".into(), Value::from(m.heated_particles));
            report.insert("solid_fraction_initial".into(), Value::from(first.map_or(f64::NAN, |d| d.solid_fraction)));
            report.insert("solid_fraction_final".into(), Value::from(last.map_or(f64::NAN, |d| d.solid_fraction)));
            report.insert("mean_displacement_final_m".into(), Value::from(last.map_or(0.0, |d| d.mean_displacement_m)));
            let largest = m.positions.iter().map(|p| p.displacement_m).fold(0.0, f64::max);
            report.insert("largest_displacement_m".into(), Value::from(largest));
            report.insert("mechanics_updates".into(), Value::from(m.summary.steps));
            report.insert("mechanics_sweeps".into(), Value::from(m.summary.sweeps));
            report.insert("mechanics_unconverged_updates".into(), Value::from(m.summary.unconverged_steps));
            report.insert("mechanics_largest_residual_m".into(), Value::from(m.summary.largest_residual_m));
            report.insert("mechanics_largest_neck_error_m".into(), Value::from(m.summary.largest_neck_error_m));
            report.insert("necks_formed_during_run".into(), Value::from(m.summary.necks_formed));
            report.insert("conduction_feedback_updates".into(), Value::from(m.feedback.updates));
            report.insert("conduction_link_recomputations".into(), Value::from(m.feedback.link_recomputations));
        }
        Ok(report)
    }
}

/// The PA12 (or any) material of `pbfsim heat pair`: the scene's thermal
/// data with contact conduction only.
pub fn pair_material(material_file: &std::path::Path) -> Result<ThermalMaterial, crate::pipeline::Error> {
    let m = Material::load(material_file)?;
    let p = HeatParams { effects: vec![Effect::ContactConduction], ..HeatParams::default() };
    HeatConfig::new(&p, &m)
        .map(|c| c.material)
        .map_err(|e| crate::pipeline::Error::Usage(format!("{}: {e}", material_file.display())))
}
