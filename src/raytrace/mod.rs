//! Monte Carlo ray tracing of a Gaussian laser beam through a packed bed of
//! semi-transparent spheres: the physics behind the `absorb` stage.
//!
//! # Model
//! - **Beam** ([`beam`]): a collimated Gaussian beam of `1/e²` intensity radius
//!   `w` (`σ = w/2` per transverse axis), incident at polar angle
//!   `incidence_angle_rad` and azimuth `incidence_azimuth_rad`, is sampled on
//!   its transverse plane and each ray is started on the horizontal plane at
//!   the top of the bed. The beam axis meets that plane at the scan position.
//! - **Bed** ([`OpticalBed`]): the shared [`crate::geometry::Bed`] (spheres,
//!   periodic in `x` and `y`, box `Lx × Ly`, above the floor `z = 0`, with its
//!   vector type [`crate::geometry::Vec3`] and the wrap of
//!   [`crate::geometry::PeriodicBox`]) and the optics of its contacts.
//!   Overlapping spheres form one body: the union, with no interface inside
//!   an overlap (sintered necks, [`OpticalBed::contact_radius_scale`] `=
//!   None`). For DEM contacts (`Some(s)`) only the real Hertz contact disc is
//!   interior; the rest of the radical plane inside the overlap is a
//!   zero-thickness air gap with two Fresnel interfaces (see
//!   [`OpticalBed::contact_radius_scale`]).
//! - **Interfaces**: smooth, real index `n`. At every crossing the ray is
//!   reflected with the unpolarised Fresnel reflectance `R = (R_s + R_p)/2`
//!   (Born & Wolf §1.5.2; `crate::optics::fresnel`), otherwise refracted by
//!   Snell's law; total internal reflection when `n sinθ > 1`. Choosing
//!   reflect/refract with probability `R` independently at each crossing is the
//!   *depolarising* model assumed by the geometric `Q_abs` quadrature
//!   (`crate::optics::geometric`), against which [`trace_single_sphere`] is
//!   validated.
//! - **Absorption**: continuous (Beer–Lambert along each path segment): a
//!   segment of length `L` inside a particle deposits `w (1 − e^{−αL})` and
//!   leaves weight `w e^{−αL}`.
//! - **Volume scattering** (when [`TraceParams::scattering`] is on and
//!   `σ_s > 0`): free paths `s = −ln ξ / σ_s`, new directions from the
//!   Henyey–Greenstein phase function (`crate::optics::phase`).
//!
//! # Overlap attribution (power diagram)
//! Inside the union, a point belongs to the sphere of smallest *power distance*
//! `π_i(x) = |x − c_i|² − r_i²` (Laguerre/power diagram; Aurenhammer 1987,
//! SIAM J. Comput. 16:78). The power cell of sphere `i` restricted to the union
//! lies inside sphere `i` (if `x` is in some sphere `j`, `π_i(x) ≤ π_j(x) < 0`),
//! and the boundary between the cells of two overlapping spheres is their
//! radical plane, which contains their intersection circle. The tracer walks
//! the union cell by cell: inside the cell of `i` the next event is the first
//! of (exit of sphere `i`, crossing of a radical plane into the cell of an
//! overlapping neighbour, scattering, substrate). An exit of sphere `i` is
//! then always a genuine surface of the union; an exit point that rounding at
//! an overlap rim places inside a neighbour is handed, without an interface,
//! to the neighbour whose power cell contains it. Energy absorbed on a segment is
//! attributed to the owner of that cell, so the attribution is deterministic,
//! every deposit goes to exactly one particle, and the per-particle map sums to
//! the absorbed total of the ledger.
//!
//! # Termination and the energy ledger
//! Per ray (weight 1): leaving upward through the top of the bed → `reflected`;
//! reaching the substrate → per [`Substrate`]; weight below
//! `roulette_weight_threshold` → Russian roulette (survive with probability
//! `w/threshold` at weight `threshold`, else killed); `max_events` reached →
//! the remaining weight is tallied as `capped`. The roulette balance is the net
//! energy *removed* by roulette, `destroyed − created`, so that per position
//! `absorbed + reflected + transmitted + capped + roulette_balance = 1` up to
//! rounding (≈1e-15).
//!
//! # Determinism
//! Ray `i` of beam position `p` draws only from `rng::stream(seed, "absorb", p,
//! i)`. Rays are tallied in fixed chunks of [`CHUNK_RAYS`] rays; chunk partial
//! sums are reduced in chunk order, so results are bit-identical for any rayon
//! thread count.

pub mod beam;
pub mod index;
pub mod tally;
pub mod testbed;
pub mod tracer;

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

use crate::geometry::{Bed, BedError};

pub use beam::{default_scan_spacing_m, scan_positions, scan_spacing_m, DEFAULT_SCAN_SPACING_PER_BEAM_RADIUS};
pub use tally::{DepthBin, MapEntry, PositionSummary, ScanTally, SphereTally, TraceCounters};
pub use tracer::{trace_scan, trace_single_sphere, Progress, RayOutcome, RayResult, Tracer};

/// Rays per tally chunk. Partial sums are formed over chunks of this many rays
/// and reduced in chunk order; changing it changes the rounding of the output
/// (bump the stage version).
pub const CHUNK_RAYS: u64 = 2048;

/// The bed as the tracer sees it: the shared [`Bed`] (whose particle ids
/// key the absorption map) and the optics of the contacts of its overlaps.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OpticalBed {
    /// The spheres, their ids and the periodic box.
    pub bed: Bed,
    /// Optical necks of overlapping spheres. `None`: the union, every point of
    /// an overlap is interior (sintered necks, synthetic beds). `Some(s)`: the
    /// overlaps are elastic contacts, and only the Hertz contact disc of
    /// radius `a = s √(R* δ)` (δ = r_i + r_j − d, R* = r_i r_j/(r_i + r_j))
    /// on the radical plane transmits without an interface; elsewhere the
    /// radical plane is a zero-thickness gap (see [`tracer`]). For a bed
    /// whose overlaps were produced at modulus E_c, with real modulus E,
    /// `s = (E_c/E)^{1/3}`: the real radius at the contact's (Hertz) force
    /// ([`crate::dem::material::real_contact_radius_from_overlap_m`]).
    #[serde(default)]
    pub contact_radius_scale: Option<f64>,
}

impl OpticalBed {
    /// `bed` with the given optical necks (see [`OpticalBed::contact_radius_scale`]).
    pub fn new(bed: Bed, contact_radius_scale: Option<f64>) -> Self {
        Self { bed, contact_radius_scale }
    }

    /// `bed` as one union body per cluster of overlapping spheres (no scale).
    pub fn union(bed: Bed) -> Self {
        Self::new(bed, None)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.bed.len()
    }

    /// True for a bed without particles.
    pub fn is_empty(&self) -> bool {
        self.bed.is_empty()
    }

    /// Checks the bed ([`Bed::validate`]: lengths, finite centres in the box
    /// above the floor, radii > 0 with `2r < min(Lx, Ly)` so that no sphere
    /// overlaps its own periodic image, unique ids), the grid's particle
    /// limit, and that the contact radius scale is finite and ≥ 0.
    pub fn validate(&self) -> Result<(), TraceError> {
        self.bed.validate()?;
        let n = self.bed.len();
        if n > index::MAX_SPHERES {
            return Err(TraceError::InvalidBed { cause: format!("{n} particles exceed the grid's limit of {}", index::MAX_SPHERES) });
        }
        if let Some(s) = self.contact_radius_scale {
            if !(s.is_finite() && s >= 0.0) {
                return Err(invalid("contact_radius_scale", s, "finite ≥ 0"));
            }
        }
        Ok(())
    }
}

/// Bulk optical properties of the particle material at the laser wavelength.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MediumOptics {
    /// Real refractive index of the particles (the surrounding gas has index 1).
    pub n: f64,
    /// Bulk absorption coefficient `α = 4πκ/λ` [1/m].
    pub absorption_coeff_per_m: f64,
    /// Volume scattering coefficient `σ_s` inside the particles [1/m].
    pub scattering_coeff_per_m: f64,
    /// Henyey–Greenstein asymmetry parameter `g ∈ (−1, 1)` of that scattering.
    pub asymmetry_g: f64,
}

/// What happens to a ray reaching the substrate plane `z = 0`.
///
/// In the absorb ledger [`Substrate::Absorbing`] and [`Substrate::Transparent`]
/// are the same model: the ray ends at the plane and its whole weight is
/// tallied as `transmitted`, so their traces are bit-identical. They differ
/// only for the downstream heat stage: with `Absorbing` the transmitted power
/// heats the substrate, with `Transparent` it leaves the domain. Key the trace
/// by [`Substrate::trace_key`], which maps both to one variant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Substrate {
    /// The substrate absorbs the ray: the ray ends, its weight is tallied as
    /// `transmitted`; for the heat stage that power heats the substrate.
    #[default]
    Absorbing,
    /// Mirror: a fraction `substrate_reflectance` is reflected specularly back
    /// up, the rest is tallied as `transmitted` (absorbed by the substrate).
    Specular,
    /// The ray leaves the domain downward: the ray ends, its weight is tallied
    /// as `transmitted` (the same trace as `Absorbing`); for the heat stage that
    /// power is lost.
    Transparent,
}

impl Substrate {
    /// The variant that determines the ray trace: `Transparent` maps to
    /// `Absorbing` (identical ray physics and ledger), the others to
    /// themselves. Two parameter sets whose substrates have the same
    /// `trace_key` (and equal other keys) give bit-identical scan tallies.
    pub fn trace_key(self) -> Substrate {
        match self {
            Substrate::Absorbing | Substrate::Transparent => Substrate::Absorbing,
            Substrate::Specular => Substrate::Specular,
        }
    }
}

/// Parameters of a scan (the `[absorb]` keys of a scene).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraceParams {
    /// `1/e²` intensity radius `w` of the Gaussian beam [m] (`σ = w/2` per axis).
    pub beam_radius_m: f64,
    /// Polar angle of the beam axis from the downward normal [rad], in `[0, π/2)`.
    pub incidence_angle_rad: f64,
    /// Azimuth of the beam's horizontal travel direction from `+x` [rad].
    pub incidence_azimuth_rad: f64,
    /// First beam position `(x, y)` [m] on the top plane of the bed.
    pub scan_start_m: [f64; 2],
    /// Last beam position `(x, y)` [m].
    pub scan_end_m: [f64; 2],
    /// Largest distance between successive positions [m]; `None` means
    /// [`beam::default_scan_spacing_m`] of the beam radius. Positions are
    /// equally spaced from start to end.
    pub scan_spacing_m: Option<f64>,
    /// Rays traced per beam position.
    pub rays_per_position: u64,
    /// Seed of the ray streams `(seed, "absorb", position, ray)`.
    pub seed: u64,
    /// Interaction events (interfaces, scatterings, substrate hits, cell
    /// changes inside a particle cluster) after which a ray is tallied `capped`.
    pub max_events: u32,
    /// Weight below which Russian roulette is played (0 disables it).
    pub roulette_weight_threshold: f64,
    /// Volume scattering inside particles on/off (the `scattering` effect).
    pub scattering: bool,
    /// Substrate model at `z = 0`.
    pub substrate: Substrate,
    /// Reflectance of the [`Substrate::Specular`] mirror, in `[0, 1]`.
    pub substrate_reflectance: f64,
    /// Width of the depth bins of the absorbed-power profile [m]; depth is
    /// measured down from the top of the bed.
    pub depth_bin_m: f64,
}

impl Default for TraceParams {
    fn default() -> Self {
        Self {
            beam_radius_m: 150e-6,
            incidence_angle_rad: 0.0,
            incidence_azimuth_rad: 0.0,
            scan_start_m: [0.0, 0.0],
            scan_end_m: [0.0, 0.0],
            scan_spacing_m: None,
            rays_per_position: 100_000,
            seed: 1,
            max_events: 10_000,
            roulette_weight_threshold: 1e-4,
            scattering: true,
            substrate: Substrate::Absorbing,
            substrate_reflectance: 1.0,
            depth_bin_m: 5e-6,
        }
    }
}

/// Errors of the ray tracer.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TraceError {
    /// A parameter is outside its allowed range.
    #[error("invalid parameter `{key}` = {value}: allowed {allowed}")]
    InvalidParam {
        /// Parameter key.
        key: &'static str,
        /// Offending value, formatted.
        value: String,
        /// Allowed range, in words.
        allowed: Cow<'static, str>,
    },
    /// The bed is too large for the tracer's grid.
    #[error("invalid bed: {cause}")]
    InvalidBed {
        /// What is wrong.
        cause: String,
    },
    /// The bed fails [`Bed::validate`] (the fault names the particle).
    #[error("invalid bed: {0}")]
    Bed(#[from] BedError),
    /// A ray produced a non-finite tally.
    #[error("non-finite ray result at beam position {position_index}, ray {ray_index}: {cause}")]
    NonFinite {
        /// Beam position index.
        position_index: u64,
        /// Ray index within the position.
        ray_index: u64,
        /// Which quantity blew up.
        cause: String,
    },
}

fn invalid(key: &'static str, value: impl std::fmt::Debug, allowed: impl Into<Cow<'static, str>>) -> TraceError {
    TraceError::InvalidParam { key, value: format!("{value:?}"), allowed: allowed.into() }
}

impl MediumOptics {
    /// Checks `n ≥ 1`, `α, σ_s ≥ 0` finite and `|g| < 1`.
    pub fn validate(&self) -> Result<(), TraceError> {
        if !(self.n.is_finite() && self.n >= 1.0) {
            return Err(invalid("n", self.n, "finite ≥ 1"));
        }
        if !(self.absorption_coeff_per_m.is_finite() && self.absorption_coeff_per_m >= 0.0) {
            return Err(invalid("absorption_coeff_per_m", self.absorption_coeff_per_m, "finite ≥ 0"));
        }
        if !(self.scattering_coeff_per_m.is_finite() && self.scattering_coeff_per_m >= 0.0) {
            return Err(invalid("scattering_coeff_per_m", self.scattering_coeff_per_m, "finite ≥ 0"));
        }
        if !(self.asymmetry_g.is_finite() && self.asymmetry_g.abs() < 1.0) {
            return Err(invalid("asymmetry_g", self.asymmetry_g, "(-1, 1)"));
        }
        Ok(())
    }
}

/// Largest number of beam positions of one scan.
pub const MAX_SCAN_POSITIONS: usize = 1_000_000;

/// Largest number of rays per beam position (and of [`trace_single_sphere`] rays).
pub const MAX_RAYS_PER_POSITION: u64 = 1_000_000_000_000;

impl TraceParams {
    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), TraceError> {
        if !(self.beam_radius_m.is_finite() && self.beam_radius_m > 0.0) {
            return Err(invalid("beam_radius_m", self.beam_radius_m, "finite > 0"));
        }
        if !(self.incidence_angle_rad.is_finite()
            && self.incidence_angle_rad >= 0.0
            && self.incidence_angle_rad < std::f64::consts::FRAC_PI_2)
        {
            return Err(invalid("incidence_angle_rad", self.incidence_angle_rad, "[0, π/2)"));
        }
        if !self.incidence_azimuth_rad.is_finite() {
            return Err(invalid("incidence_azimuth_rad", self.incidence_azimuth_rad, "finite"));
        }
        if self.scan_start_m.iter().any(|v| !v.is_finite()) {
            return Err(invalid("scan_start_m", self.scan_start_m, "finite"));
        }
        if self.scan_end_m.iter().any(|v| !v.is_finite()) {
            return Err(invalid("scan_end_m", self.scan_end_m, "finite"));
        }
        if let Some(s) = self.scan_spacing_m {
            if !(s.is_finite() && s > 0.0) {
                return Err(invalid("scan_spacing_m", s, "finite > 0"));
            }
        }
        if beam::position_count(self) > MAX_SCAN_POSITIONS {
            return Err(invalid(
                "scan_spacing_m",
                self.scan_spacing_m,
                format!("a spacing giving at most MAX_SCAN_POSITIONS = {MAX_SCAN_POSITIONS} positions"),
            ));
        }
        if !(1..=MAX_RAYS_PER_POSITION).contains(&self.rays_per_position) {
            return Err(invalid("rays_per_position", self.rays_per_position, format!("[1, {MAX_RAYS_PER_POSITION}]")));
        }
        if self.max_events == 0 {
            return Err(invalid("max_events", self.max_events, "≥ 1"));
        }
        if !(self.roulette_weight_threshold.is_finite()
            && (0.0..1.0).contains(&self.roulette_weight_threshold))
        {
            return Err(invalid("roulette_weight_threshold", self.roulette_weight_threshold, "[0, 1)"));
        }
        if !(self.substrate_reflectance.is_finite() && (0.0..=1.0).contains(&self.substrate_reflectance)) {
            return Err(invalid("substrate_reflectance", self.substrate_reflectance, "[0, 1]"));
        }
        if !(self.depth_bin_m.is_finite() && self.depth_bin_m > 0.0) {
            return Err(invalid("depth_bin_m", self.depth_bin_m, "finite > 0"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_round_trip_and_reject_unknown_keys() {
        let p = TraceParams::default();
        let s = toml::to_string(&p).unwrap();
        let back: TraceParams = toml::from_str(&s).unwrap();
        assert_eq!(p, back);
        let partial: TraceParams = toml::from_str("rays_per_position = 7\nsubstrate = \"specular\"").unwrap();
        assert_eq!(partial.rays_per_position, 7);
        assert_eq!(partial.substrate, Substrate::Specular);
        assert_eq!(partial.beam_radius_m, p.beam_radius_m);
        assert!(toml::from_str::<TraceParams>("rays = 7").is_err());
        p.validate().unwrap();
    }

    #[test]
    fn bad_values_are_named() {
        let p = TraceParams { beam_radius_m: -1.0, ..Default::default() };
        match p.validate() {
            Err(TraceError::InvalidParam { key, .. }) => assert_eq!(key, "beam_radius_m"),
            other => panic!("{other:?}"),
        }
        let p = TraceParams { incidence_angle_rad: 1.6, ..Default::default() };
        assert!(matches!(p.validate(), Err(TraceError::InvalidParam { key: "incidence_angle_rad", .. })));
        let p = TraceParams { scan_end_m: [1.0, 0.0], scan_spacing_m: Some(1e-9), ..Default::default() };
        let e = p.validate().unwrap_err();
        assert!(matches!(e, TraceError::InvalidParam { key: "scan_spacing_m", .. }));
        assert!(e.to_string().contains(&MAX_SCAN_POSITIONS.to_string()), "{e}");
        let o = MediumOptics { n: 1.5, absorption_coeff_per_m: f64::NAN, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 };
        assert!(matches!(o.validate(), Err(TraceError::InvalidParam { key: "absorption_coeff_per_m", .. })));
    }

    #[test]
    fn absorbing_and_transparent_substrates_trace_alike_and_share_a_trace_key() {
        let bed = testbed::simple_cubic_bed(2, 2, 1, 1.0, 2.2);
        let optics = MediumOptics { n: 1.5, absorption_coeff_per_m: 0.2, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 };
        let base = TraceParams {
            beam_radius_m: 2.0,
            scan_start_m: [2.2, 2.2],
            scan_end_m: [2.2, 2.2],
            rays_per_position: 3000,
            depth_bin_m: 0.1,
            substrate_reflectance: 0.8,
            ..Default::default()
        };
        let run = |substrate| trace_scan(&bed, &optics, &TraceParams { substrate, ..base.clone() }, &mut |_| {}).unwrap();
        let (a, t, s) = (run(Substrate::Absorbing), run(Substrate::Transparent), run(Substrate::Specular));
        assert_eq!(a, t);
        assert!(a.positions[0].transmitted > 0.1, "{:?}", a.positions[0]);
        assert!(s.positions[0].transmitted < a.positions[0].transmitted, "the mirror must change the trace");
        assert_eq!(Substrate::Transparent.trace_key(), Substrate::Absorbing.trace_key());
        assert_ne!(Substrate::Specular.trace_key(), Substrate::Absorbing.trace_key());
        assert_eq!(Substrate::Specular.trace_key(), Substrate::Specular);
    }

    #[test]
    fn bed_validation() {
        use crate::geometry::{ParticleFault, PeriodicBox, Vec3};
        let mut bed = OpticalBed::union(Bed {
            ids: vec![3, 3],
            centres_m: vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 1.0)],
            radii_m: vec![1.0, 1.0],
            periodic: PeriodicBox::new(10.0, 10.0),
        });
        assert!(matches!(
            bed.validate(),
            Err(TraceError::Bed(BedError::Particle { particle_id: 3, index: 1, fault: ParticleFault::DuplicateId }))
        ));
        bed.bed.ids[1] = 4;
        bed.validate().unwrap();
        bed.bed.radii_m[1] = 5.0;
        let e = bed.validate().unwrap_err();
        assert!(matches!(e, TraceError::Bed(BedError::Particle { particle_id: 4, index: 1, .. })), "{e:?}");
        assert!(e.to_string().contains("particle id 4 (index 1)"), "{e}");
        bed.bed.radii_m[1] = 1.0;
        bed.contact_radius_scale = Some(f64::NAN);
        assert!(matches!(bed.validate(), Err(TraceError::InvalidParam { key: "contact_radius_scale", .. })));
        bed.contact_radius_scale = None;
        bed.bed.radii_m.pop();
        assert!(matches!(bed.validate(), Err(TraceError::Bed(BedError::LengthMismatch { .. }))));
    }
}
