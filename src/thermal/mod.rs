//! Heat transfer in a particle bed: the physics of the `heat` stage. It never
//! sees an artifact.
//!
//! One small piece per law: [`property`] (constants and tables in T),
//! [`phase`] (enthalpy and melt fraction with hysteresis), [`conductance`]
//! (contact conductance laws and the contact radius), [`gas`] (gas-gap
//! conduction), [`losses`] (convection and radiation of the exposed area),
//! [`source`] (the moving laser), [`system`] (the shared
//! [`crate::geometry::Bed`] as a network, links keyed by particle ids),
//! [`integrate`] (explicit and implicit schemes with the energy ledger); near
//! pairs come from the shared [`crate::geometry::ContactPairs`].

pub mod conductance;
pub mod effective;
pub mod gas;
pub mod integrate;
pub mod losses;
pub mod pair;
pub mod phase;
pub mod property;
pub mod source;
pub mod system;

pub use conductance::{BatchelorOBrien, Conductance, ConductanceLaw, ContactGeometry, ContactRadiusModel, LiggghtsArea};
pub use gas::GasGap;
pub use integrate::{Frame, Ledger, LinkValues, Peak, Resume, RunCheckpoints, RunParams, RunState, RunSummary, Scheme, StepHook, StepView, run, run_resumable, run_with_hook};
pub use losses::SurfaceLosses;
pub use phase::{EnthalpyModel, PhaseChange, PhaseState};
pub use property::TempFunction;
pub use source::{Keyframe, LaserSource};
pub use system::{Bottom, ContactConduction, Link, NetworkParams, Parts, ThermalMaterial, ThermalSystem};

/// Errors of the heat physics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ThermalError {
    #[error("invalid bed: {message}")]
    InvalidBed { message: String },
    #[error("key `{key}` = {value}: {allowed}")]
    InvalidParam { key: String, value: String, allowed: String },
    #[error("run stopped at t = {time_s} s{}: {cause}", particle_id.map(|p| format!(", particle {p}")).unwrap_or_default())]
    BlowUp { particle_id: Option<u32>, time_s: f64, cause: String },
    #[error("at t = {time_s} s the explicit step {step_s} s exceeds the stability limit {limit_s} s; use a smaller time_step_s or the implicit integrator")]
    StepTooLarge { time_s: f64, step_s: f64, limit_s: f64 },
    #[error("stopped after {steps} steps at t = {time_s} s (last step {step_s} s); raise max_steps or use the implicit integrator")]
    TooManySteps { steps: u64, time_s: f64, step_s: f64 },
    #[error("sparse solver: {message}")]
    Solver { message: String },
    /// Stopped at a clean point on request (Ctrl-C), its state saved.
    #[error("interrupted at t = {time_s} s after {steps} steps (state saved)")]
    Interrupted { time_s: f64, steps: u64 },
}
