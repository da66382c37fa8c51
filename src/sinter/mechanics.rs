//! Granular mechanics of a sintering bed over seconds: the `mechanics`
//! effect of the `heat` stage.
//!
//! **Why not inertial DEM.** The Rayleigh step of real PA12 (E ≈ 1.7 GPa,
//! R ≈ 25 µm) is about 1e-7 s, and necks grow for seconds: 1e7 steps of the
//! whole bed. But the two time scales are far apart: an elastic or frictional
//! disturbance of a 25 µm particle relaxes in ~1e-7 s (and a free particle
//! falls one radius in the gas in ~0.5 ms), while a neck changes its centre
//! distance on the viscous time a₀η/γ ≈ 1e-3–1e2 s (η = 1e2–1e12 Pa s,
//! γ = 0.035 N/m). Between two mechanics updates the granular assembly is
//! therefore in mechanical equilibrium for the current necks, and the
//! scheme below computes that equilibrium (quasi-static mechanics) instead of
//! the elastic transient.
//!
//! **The scheme** (mechanics updates on the schedule below):
//! 1. *Necks as distance constraints.* A contact whose neck has grown
//!    (θ > 0) holds its centre distance at `d* = d₀ − Δ(θ)`, where d₀ is its
//!    distance in the initial bed and Δ(θ) = 2a₀ − d(θ) = a₀ (2 − 2 (a/a₀)
//!    cos θ) the centre approach of the Pokluda doublet of the same neck
//!    angle, with the volume-conserving sphere radius
//!    a(θ) = a₀ (4/((1+cos θ)²(2−cos θ)))^{1/3} (O. Pokluda, C. T. Bellehumeur
//!    & J. Vlachopoulos, "Modification of Frenkel's model for sintering",
//!    *AIChE J.* 43 (1997) 3253–3256, doi:10.1002/aic.690431213) — the same
//!    [`NeckLaw`](super::NeckLaw) geometry that grows the neck, so a free
//!    doublet approaches exactly as the neck law says. The neck law is itself
//!    the quasi-static viscous result (Frenkel's balance of the surface energy
//!    released against the viscous dissipation), so imposing its distance is
//!    the overdamped limit of a viscous pair force such as MercuryDPM's
//!    3πηa(R/d)v_n plus surface tension (T. Weinhart et al., "Fast, flexible
//!    particle simulations — An introduction to MercuryDPM", *Comput. Phys.
//!    Commun.* 249 (2020) 107129, doi:10.1016/j.cpc.2019.107129, whose sinter
//!    laws likewise drive the contact overlap from the neck law).
//! 2. *Other contacts: rigid, frictional, unilateral.* A pair without a neck
//!    keeps `d ≥ d_min`, with d_min = R_i + R_j minus the overlap it had in the
//!    initial bed (the bed was settled with it, so the bed at rest is an
//!    equilibrium of the scheme). This is the rigid limit of the Hertz law
//!    F = (4/3) E* √R* δ^{3/2} (e.g. S. Luding, "Cohesive, frictional powders:
//!    contact models for tension", *Granular Matter* 10 (2008) 235–246,
//!    doi:10.1007/s10035-008-0099-x): at the real modulus the Hertz overlap
//!    under the weight of a 25 µm particle is about 3e-11 m
//!    ([`hertz_overlap_under_weight_m`], computed with the pack's
//!    [`HertzNormal`]), five orders below the micrometre displacements of
//!    sintering.
//!    Sliding is resisted by position-level Coulomb friction: the tangential
//!    relative displacement of the step is cancelled up to μ times the normal
//!    correction (M. Macklin, M. Müller, N. Chentanez & T.-Y. Kim, "Unified
//!    particle physics for real-time applications", *ACM Trans. Graph.* 33(4)
//!    (2014) 153, doi:10.1145/2601097.2601152, §6.1). The floor (z = 0, as in
//!    `pack`) is such a contact of infinite mass.
//! 3. *Gravity.* The surface-tension forces of the necks (~2πγx ≈ 1e-6 N)
//!    exceed the weight of a particle (~6e-10 N) a thousandfold (Bond number
//!    ρgR²/γ ≈ 2e-4), and the settled bed carries its weight through its
//!    cohesive, frictional contacts. **Assumption:** the settled bed is the
//!    pack's equilibrium (with its cohesion and rolling resistance), so a
//!    particle still at its initial position is held as it was, and a
//!    particle that keeps a contact (a neck, a touching pair within the
//!    tolerance, or the floor) is held by it; a particle that has moved and
//!    has no contact left falls at the Stokes speed in the gas,
//!    v = 2ρgR²/(9μ_g) (G. G. Stokes, "On the effect of the internal friction of
//!    fluids on the motion of pendulums", *Trans. Camb. Philos. Soc.* 9 (1851)
//!    8–106), by at most `max_fall_over_radius` radii per update, and stops
//!    where its surface first touches the floor or another particle (the
//!    exact drop to first contact straight down, tested against every
//!    particle), so where it lands does not depend on how the fall is divided
//!    into updates.
//! 4. *Resolution.* The constraints are projected one after the other
//!    (projected Gauss–Seidel: necks, then pairs, then the floor, each in a
//!    fixed order; sweeps alternate forward and backward), a correction split
//!    between the two particles in inverse proportion to their masses
//!    (**assumption:** a particle that does not sinter is part of the cold
//!    cohesive skeleton and immobile while it touches the floor or another
//!    non-sintering particle; it moves once it rests on sintering particles
//!    only)
//!    (M. Müller, B. Heidelberger, M. Hennix & J. Ratcliff, "Position based
//!    dynamics", *J. Vis. Commun. Image Represent.* 18 (2007) 109–118,
//!    doi:10.1016/j.jvcir.2007.01.005), until no particle moves by more than
//!    `tolerance_m` over a sweep or over a forward-and-backward pair of
//!    sweeps (constraints that cannot all hold at once leave the alternating
//!    sweeps on a cycle of period two, whose pairs converge while each sweep
//!    keeps moving by the cycle's amplitude), or `max_sweeps` is reached (the
//!    residual and the largest neck-distance error are reported). After the first sweep
//!    only the constraints of particles that moved are visited. Everything is sequential and in a fixed order: the result does
//!    not depend on the number of threads.
//!
//! **Schedule.** An update is due at the end of a thermal step when the
//! process time since the last one reaches `interval_s`, or when the
//! required centre approaches of the necks have grown by
//! `approach_tolerance_m` since then (bounded by the sum over the thermal
//! steps of each step's largest growth of one neck), or when an output frame
//! follows. A due step is divided into n equal parts, n = max(⌈time since the
//! last update / interval⌉, ⌈growth / approach tolerance⌉) ≥ 1, with an
//! update at the end of each: the positions then follow the necks to within
//! the approach tolerance however long the thermal step, and a slowly
//! sintering bed costs one update per interval. At an update inside a thermal
//! step the necks' angles are those of that time, advanced exactly in θ from
//! the step's start by the Δτ of the part of the step (temperatures and
//! melt fractions linear in time over the step, as the necks'
//! own step). Why an approach tolerance: before, the positions were updated
//! only every `interval_s` (and at most once per thermal step), so the time at
//! which two molten particles met, and with it the start of their neck, was
//! quantised by the interval; a neck's radius grows as √t at first
//! (x² = a₀γt/η), so a neck started δt late misses a₀√(γδt/(a₀η)), and on the
//! laser track of `pbfsim validate` (§7d) that left a 45 % neck-radius error
//! at the default 1e-3 s and 10 % at 1e-4 s against a 1e-5 s reference. The
//! approach grows as a₀θ² ≈ γt/η, linearly in time, so a length tolerance on
//! it places the updates where the bed moves, and the meeting time of two
//! particles is resolved to the time their distance takes to change by about
//! that tolerance.
//!
//! **Errors of the scheme.** (a) The lag of the positions behind the necks,
//! at most one update (an interval or an approach tolerance; the targets are
//! exact at each update);
//! (b) the residual of the projection; (c) the rigid-contact limit (~3e-11 m).
//! The `mechanics` section of `pbfsim validate` measures (a) and (b) against the
//! same scheme at a 10× smaller interval and tighter tolerance, and the
//! chain test checks the equilibrium against the neck law's distances.
//!
//! **Limit of the pairwise geometry.** A neck of half-angle θ cuts a cap of
//! half-angle θ from each sphere; two necks of one particle whose directions
//! make an angle α keep disjoint caps while θ ≤ α/2. The mechanics therefore
//! applies each neck's approach at min(θ, θ_cap), θ_cap = half the smallest
//! angle between two neck directions of either particle in the initial bed
//! ([`Mechanics::angle_caps_rad`]): π/2 (no cap) for a doublet or a straight
//! chain, π/6 for three mutually touching spheres. Beyond the cap a cluster
//! is a coalescing melt that the pairwise law does not describe.
//!
//! **Coupling** ([`SinteringMechanics::coupled`], the `heat` stage's): after
//! every update a pair of the thermal network that was not a contact and now
//! touches (centre distance within `contact_tolerance_m` of R_i + R_j) with both
//! particles molten (melt fractions linear in time over the thermal step)
//! starts a neck ([`Mechanics::add_neck_at`]), dated back to the moment of
//! contact: the time at which the centre distance, taken linear in time
//! between the two updates, reached R_i + R_j. Its rest distance is
//! R_i + R_j (the distance at the previous update if that was already
//! closer), not the distance at the update (two molten particles without a
//! neck are no contact constraint, so they overlap by the distance they
//! closed since touching), and its angle grows from the contact time (the
//! part before the current thermal step at the step's starting state, an
//! approximation of the order of the update spacing). After the last update
//! of a thermal step the conductances follow the new positions
//! ([`super::feedback`]).
//!
//! **Assumptions.** The necks are pairwise (see [`super::bed`]); a pair
//! without a neck whose particles both sinter elsewhere is not a contact
//! constraint (two melts that meet merge) until it touches and forms its own
//! neck (with the coupling); a pair without a link in the thermal network
//! (farther than the gas cutoff at t = 0, or any non-touching pair with gas
//! conduction off) never forms a neck; the floor conductances and exposed
//! areas stay those of the initial bed.

use super::bed::{BedContact, BedSintering};
use super::contact::{PairStep, PairThermal, pair_key};
use super::feedback::ConductionFeedback;
use super::neck::NeckLaw;
use super::viscosity::ViscosityLaw;
use crate::thermal::{LinkValues, StepHook, StepView, ThermalSystem};
use crate::dem::contact::{HertzNormal, NormalLaw};
use crate::geometry::{Bed, ContactPairs, PeriodicBox, Vec3};
use crate::thermal::ThermalError;
use std::collections::BTreeMap;

/// Parameters of the mechanics (plain data; defaults in `Default`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MechanicsParams {
    /// Gravitational acceleration [m/s²].
    pub gravity_m_per_s2: f64,
    /// Viscosity of the gas the particles fall through [Pa s].
    pub gas_viscosity_pa_s: f64,
    /// Solid density of the particles [kg/m³].
    pub density_kg_per_m3: f64,
    /// Coulomb friction coefficient of the contacts without a neck.
    pub sliding_friction: f64,
    /// Longest process time between two mechanics updates [s].
    pub interval_s: f64,
    /// Largest growth of a neck's required centre approach between two
    /// mechanics updates [m] (the adaptive part of the schedule, module doc).
    pub approach_tolerance_m: f64,
    /// Largest constraint correction of a converged sweep [m].
    pub tolerance_m: f64,
    /// Gap within which two surfaces (or a surface and the floor) count as
    /// touching, and displacement within which a particle counts as still at
    /// its initial position [m] (a model threshold, kept apart from the
    /// solver's `tolerance_m` so that tightening the solver does not change
    /// which particles are held or which pairs meet; assumption).
    pub contact_tolerance_m: f64,
    /// Most projection sweeps per update.
    pub max_sweeps: u32,
    /// Gap cutoff of the candidate pair list over the largest radius.
    pub pair_skin_over_radius: f64,
    /// Largest fall of a particle without contact per update, over its radius.
    pub max_fall_over_radius: f64,
}

impl Default for MechanicsParams {
    fn default() -> Self {
        Self {
            gravity_m_per_s2: 9.81,
            // N₂ near 170 °C (Sutherland's law gives ≈ 2.4e-5 Pa s); assumption.
            gas_viscosity_pa_s: 2.4e-5,
            density_kg_per_m3: 1010.0,
            sliding_friction: 0.5,
            interval_s: 1e-3,
            approach_tolerance_m: DEFAULT_APPROACH_TOLERANCE_M,
            tolerance_m: 1e-9,
            contact_tolerance_m: 1e-9,
            max_sweeps: 200,
            pair_skin_over_radius: 0.5,
            max_fall_over_radius: 0.1,
        }
    }
}

/// Default of [`MechanicsParams::approach_tolerance_m`] [m] (chosen from the
/// cost study of `pbfsim validate`, section cost_mech).
pub const DEFAULT_APPROACH_TOLERANCE_M: f64 = 1e-7;

/// Most mechanics updates one thermal step is divided into.
pub const MAX_UPDATES_PER_STEP: f64 = 1e6;

/// Share of a constraint correction a particle takes: its weight over the
/// sum of the two (the inverse mass of position-based dynamics).
pub trait Mobility: Send + Sync {
    fn weight(&self, radius_m: f64) -> f64;
}

/// Inverse mass at a uniform density, w = 1/R³ (the density cancels in the shares).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InverseMass;

impl Mobility for InverseMass {
    fn weight(&self, radius_m: f64) -> f64 {
        1.0 / (radius_m * radius_m * radius_m)
    }
}

/// Speed of a particle without contact under gravity.
pub trait FreeFall: Send + Sync {
    fn speed_m_per_s(&self, radius_m: f64, density_kg_per_m3: f64, gravity_m_per_s2: f64) -> f64;
}

/// Stokes' terminal speed v = 2ρgR²/(9μ_g) in a gas of viscosity μ_g (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StokesFall {
    pub gas_viscosity_pa_s: f64,
}

impl FreeFall for StokesFall {
    fn speed_m_per_s(&self, radius_m: f64, density_kg_per_m3: f64, gravity_m_per_s2: f64) -> f64 {
        2.0 * density_kg_per_m3 * gravity_m_per_s2 * radius_m * radius_m / (9.0 * self.gas_viscosity_pa_s)
    }
}

/// Position-level friction of a contact: the part of the tangential relative
/// displacement `tangential_m` of a step that is cancelled, given the normal
/// correction `normal_correction_m` (≥ 0) the contact applied.
pub trait ContactFriction: Send + Sync {
    fn cancelled(&self, normal_correction_m: f64, tangential_m: Vec3) -> Vec3;
}

/// Coulomb at position level (Macklin et al. 2014, §6.1): all of it while
/// |u_t| ≤ μ δn (sticking), else μ δn along u_t (sliding).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionCoulomb {
    pub sliding_friction: f64,
}

impl ContactFriction for PositionCoulomb {
    fn cancelled(&self, normal_correction_m: f64, tangential_m: Vec3) -> Vec3 {
        let budget = self.sliding_friction * normal_correction_m;
        let u = tangential_m.norm();
        if u <= budget { tangential_m } else if u > 0.0 { tangential_m * (budget / u) } else { Vec3::ZERO }
    }
}

/// Hertz overlap [m] of two equal spheres of radius `radius_m` pressed by the
/// weight of one of them, at Young's modulus `youngs_modulus_pa` and Poisson
/// ratio `poisson_ratio`: δ with F_n(δ) = m g, found by bisection on the
/// pack's [`HertzNormal`] (E* = E/(2(1−ν²)), R* = R/2).
pub fn hertz_overlap_under_weight_m(radius_m: f64, density_kg_per_m3: f64, gravity_m_per_s2: f64, youngs_modulus_pa: f64, poisson_ratio: f64) -> f64 {
    let weight = density_kg_per_m3 * (4.0 / 3.0) * std::f64::consts::PI * radius_m.powi(3) * gravity_m_per_s2;
    let law = HertzNormal::new(youngs_modulus_pa / (2.0 * (1.0 - poisson_ratio * poisson_ratio)), 1.0);
    let mass = density_kg_per_m3 * (4.0 / 3.0) * std::f64::consts::PI * radius_m.powi(3);
    let (mut lo, mut hi) = (0.0, radius_m);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if law.response(mid, 0.5 * radius_m, 0.5 * mass).elastic_force_n >= weight {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A neck contact of the mechanics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeckLink {
    pub i: usize,
    pub j: usize,
    pub rest_m: f64,
    /// Unit vector from i to j when the neck formed.
    pub dir: Vec3,
}

/// A candidate pair without a neck: `d ≥ min_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PairLink {
    i: usize,
    j: usize,
    min_m: f64,
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct MechanicsSummary {
    pub steps: u64,
    pub sweeps: u64,
    /// Updates that stopped at `max_sweeps` with the residual above the tolerance.
    pub unconverged_steps: u64,
    /// Largest net move of a particle over the last sweep, or over the last
    /// forward-and-backward pair of sweeps when that is smaller, of any update [m].
    pub largest_residual_m: f64,
    /// Largest |d − d*| of a neck after any update [m].
    pub largest_neck_error_m: f64,
    pub pair_rebuilds: u64,
    /// Necks formed at contacts made during the run ([`Mechanics::add_neck`]).
    pub necks_formed: u64,
}

/// The positions of a bed moved by its necks (module doc). Particles are
/// indexed like the thermal bed (ids ascending).
pub struct Mechanics<M: Mobility = InverseMass, F: FreeFall = StokesFall, C: ContactFriction = PositionCoulomb> {
    pub params: MechanicsParams,
    pub mobility: M,
    pub fall: F,
    pub friction: C,
    pub ids: Vec<u32>,
    pub radii_m: Vec<f64>,
    /// Centres of the initial bed [m].
    pub reference_m: Vec<Vec3>,
    /// Current centres [m], laterally unwrapped (reference + displacement).
    pub position_m: Vec<Vec3>,
    pub periodic: PeriodicBox,
    pub summary: MechanicsSummary,
    weight: Vec<f64>,
    /// Weights of the current update (0: immobile, see the module doc).
    weight_now: Vec<f64>,
    step_start: Vec<Vec3>,
    floor_min_z: Vec<f64>,
    necks: Vec<NeckLink>,
    /// Largest neck angle the mechanics applies per neck (module doc) [rad].
    angle_cap_rad: Vec<f64>,
    /// Particles with a grown neck at the current update.
    sintered: Vec<bool>,
    pairs: Vec<PairLink>,
    rest_overlap: BTreeMap<(u32, u32), f64>,
    built_from: Vec<Vec3>,
    pending_s: f64,
    /// Growth of the largest required neck approach since the last update
    /// (a bound: the sum over the thermal steps of each step's largest) [m].
    pending_approach_m: f64,
}

fn bed_error(message: String) -> ThermalError {
    ThermalError::InvalidBed { message }
}

impl Mechanics<InverseMass, StokesFall, PositionCoulomb> {
    /// The default laws for `params`.
    pub fn with_params(params: MechanicsParams, ids: Vec<u32>, centres_m: Vec<Vec3>, radii_m: Vec<f64>, periodic: PeriodicBox, necks: &[BedContact]) -> Result<Self, ThermalError> {
        let fall = StokesFall { gas_viscosity_pa_s: params.gas_viscosity_pa_s };
        let friction = PositionCoulomb { sliding_friction: params.sliding_friction };
        Self::new(params, InverseMass, fall, friction, ids, centres_m, radii_m, periodic, necks)
    }

    /// The default laws for `params` on the bed of a thermal network (its
    /// particles and its periodic box) whose neck contacts are `necks`.
    pub fn for_bed(params: MechanicsParams, bed: &Bed, necks: &[BedContact]) -> Result<Self, ThermalError> {
        Self::with_params(params, bed.ids.clone(), bed.centres_m.clone(), bed.radii_m.clone(), bed.periodic, necks)
    }
}

impl<M: Mobility, F: FreeFall, C: ContactFriction> Mechanics<M, F, C> {
    /// The mechanics of a bed (ids ascending, centres in the box) whose neck
    /// contacts are `necks` (indices into the bed).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        params: MechanicsParams,
        mobility: M,
        fall: F,
        friction: C,
        ids: Vec<u32>,
        centres_m: Vec<Vec3>,
        radii_m: Vec<f64>,
        periodic: PeriodicBox,
        necks: &[BedContact],
    ) -> Result<Self, ThermalError> {
        if ids.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bed_error("mechanics: particle ids are not strictly ascending".into()));
        }
        let n = ids.len();
        let weight: Vec<f64> = radii_m.iter().map(|&r| mobility.weight(r)).collect();
        let floor_min_z = centres_m.iter().zip(&radii_m).map(|(c, &r)| c.z.min(r)).collect();
        let neck_links: Vec<NeckLink> = necks
            .iter()
            .map(|c| {
                let sep = periodic.separation(centres_m[c.j], centres_m[c.i]);
                NeckLink { i: c.i, j: c.j, rest_m: sep.norm(), dir: sep.normalized() }
            })
            .collect();
        // Half the smallest angle between two neck directions of a particle.
        let mut dirs: Vec<Vec<Vec3>> = vec![Vec::new(); n];
        for l in &neck_links {
            dirs[l.i].push(l.dir);
            dirs[l.j].push(-l.dir);
        }
        let half_min_angle: Vec<f64> = dirs
            .iter()
            .map(|d| {
                let mut a = std::f64::consts::PI;
                for p in 0..d.len() {
                    for q in p + 1..d.len() {
                        a = a.min(libm::acos(d[p].dot(d[q]).clamp(-1.0, 1.0)));
                    }
                }
                0.5 * a
            })
            .collect();
        let angle_cap_rad = neck_links.iter().map(|l| half_min_angle[l.i].min(half_min_angle[l.j])).collect();
        let mut m = Self {
            params,
            mobility,
            fall,
            friction,
            ids,
            radii_m,
            reference_m: centres_m.clone(),
            position_m: centres_m.clone(),
            periodic,
            summary: MechanicsSummary::default(),
            weight_now: weight.clone(),
            weight,
            step_start: vec![Vec3::ZERO; n],
            floor_min_z,
            necks: neck_links,
            angle_cap_rad,
            sintered: vec![false; n],
            pairs: Vec::new(),
            rest_overlap: BTreeMap::new(),
            built_from: centres_m,
            pending_s: 0.0,
            pending_approach_m: 0.0,
        };
        m.build_pairs(true)?;
        m.summary.pair_rebuilds = 0;
        Ok(m)
    }

    fn slot(&self, id: u32) -> Option<usize> {
        self.ids.binary_search(&id).ok()
    }

    /// The candidate pairs (gap ≤ skin) of the current positions; on the
    /// first build, the initial overlaps are recorded as rest overlaps.
    fn build_pairs(&mut self, first: bool) -> Result<(), ThermalError> {
        let wrapped: Vec<Vec3> = self.position_m.iter().map(|&p| self.periodic.wrap(p)).collect();
        let bed = Bed::new(self.ids.clone(), wrapped, self.radii_m.clone(), self.periodic).map_err(|e| bed_error(format!("mechanics: {e}")))?;
        let skin = self.params.pair_skin_over_radius * bed.max_radius_m();
        let list = ContactPairs::build(&bed, skin).map_err(|e| bed_error(format!("mechanics pair list: {e}")))?;
        let neck_keys: std::collections::BTreeSet<(usize, usize)> = self.necks.iter().map(|n| (n.i.min(n.j), n.i.max(n.j))).collect();
        let mut pairs = Vec::with_capacity(list.len());
        for p in &list.pairs {
            let (Some(i), Some(j)) = (self.slot(p.id_a), self.slot(p.id_b)) else { continue };
            if neck_keys.contains(&(i.min(j), i.max(j))) {
                continue;
            }
            if first && p.gap_m < 0.0 {
                self.rest_overlap.insert((p.id_a, p.id_b), -p.gap_m);
            }
            let rest = self.rest_overlap.get(&(p.id_a, p.id_b)).copied().unwrap_or(0.0);
            pairs.push(PairLink { i, j, min_m: self.radii_m[i] + self.radii_m[j] - rest });
        }
        self.pairs = pairs;
        self.built_from.copy_from_slice(&self.position_m);
        self.summary.pair_rebuilds += 1;
        Ok(())
    }

    /// The updates due within a thermal step of `dt_s` over which the
    /// largest required neck approach grew by `approach_m` (module doc,
    /// *schedule*): `None`, or `(n, before_s)`: n ≥ 1 updates at the ends of
    /// n equal parts of the step; `before_s` is the process time from the
    /// last update to the start of the step. Due when the process time since the last update
    /// reaches `interval_s`, or the approach growth since then reaches
    /// `approach_tolerance_m`, or `force` (an output frame follows); n is the
    /// larger of ⌈time/interval⌉ and ⌈growth/tolerance⌉ (at least 1).
    pub fn schedule(&mut self, dt_s: f64, approach_m: f64, force: bool) -> Option<(u64, f64)> {
        let before = self.pending_s;
        self.pending_s += dt_s;
        self.pending_approach_m += approach_m.max(0.0);
        let p = &self.params;
        let parts = |x: f64, unit: f64| if x >= unit * (1.0 - 1e-12) { (x / unit * (1.0 - 1e-12)).ceil() } else { 0.0 };
        let n = parts(self.pending_s, p.interval_s).max(parts(self.pending_approach_m, p.approach_tolerance_m));
        let n = if force { n.max(1.0) } else { n };
        if n < 1.0 {
            return None;
        }
        let n = n.min(MAX_UPDATES_PER_STEP) as u64;
        self.pending_s = 0.0;
        self.pending_approach_m = 0.0;
        Some((n, before))
    }

    /// Number of neck contacts (the length of the approaches [`Mechanics::step`] takes).
    pub fn neck_count(&self) -> usize {
        self.necks.len()
    }

    /// A neck between particles `i` and `j` (bed indices) that came into
    /// contact during the run: from now on it holds their centre distance at
    /// d_f − Δ(θ), d_f their distance at formation, and their pair is no
    /// longer a rigid contact. Its angle cap is half the smallest angle
    /// between its direction and the other necks of i and j at formation; the
    /// caps of the older necks are kept (lowering them would push grown
    /// necks apart). Returns the index of the new neck, which the neck
    /// approaches of [`Mechanics::step`] must follow.
    pub fn add_neck(&mut self, i: usize, j: usize) -> usize {
        let d = self.distance_m(i, j);
        self.add_neck_at(i, j, d)
    }

    /// [`Mechanics::add_neck`] with the rest distance `rest_m` the neck's
    /// approach is taken from (the contact distance R_i + R_j of a neck
    /// formed between two updates, module doc).
    pub fn add_neck_at(&mut self, i: usize, j: usize, rest_m: f64) -> usize {
        let sep = self.periodic.separation(self.position_m[j], self.position_m[i]);
        let dir = sep.normalized();
        let mut angle = std::f64::consts::PI;
        for l in &self.necks {
            for (p, u) in [(i, dir), (j, -dir)] {
                let other = if l.i == p { Some(l.dir) } else if l.j == p { Some(-l.dir) } else { None };
                if let Some(v) = other {
                    angle = angle.min(libm::acos(u.dot(v).clamp(-1.0, 1.0)));
                }
            }
        }
        self.necks.push(NeckLink { i, j, rest_m, dir });
        self.angle_cap_rad.push(0.5 * angle);
        self.pairs.retain(|p| !((p.i == i && p.j == j) || (p.i == j && p.j == i)));
        self.summary.necks_formed += 1;
        self.necks.len() - 1
    }

    /// Is the pair (i, j) in contact at the current positions: centre
    /// distance within the tolerance of R_i + R_j?
    pub fn touching(&self, i: usize, j: usize) -> bool {
        self.distance_m(i, j) <= self.radii_m[i] + self.radii_m[j] + self.params.contact_tolerance_m
    }

    /// Centre distance of (i, j) at the current positions [m].
    pub fn distance_m(&self, i: usize, j: usize) -> f64 {
        self.periodic.separation(self.position_m[j], self.position_m[i]).norm()
    }

    /// Centre distance of (i, j) before the last update (at the one before it) [m].
    pub fn previous_distance_m(&self, i: usize, j: usize) -> f64 {
        self.periodic.separation(self.step_start[j], self.step_start[i]).norm()
    }

    /// Particles with a grown neck at the last update.
    pub fn sintered(&self) -> &[bool] {
        &self.sintered
    }

    /// The largest neck angle the mechanics applies to each neck contact:
    /// half the smallest angle, in the initial bed, between two neck
    /// directions of either particle (π/2 for a doublet or a straight chain).
    /// Up to it the caps that the necks cut from a sphere do not intersect,
    /// so the pairwise doublet geometry holds; beyond it the neck keeps
    /// growing (conduction) but the centres approach no further.
    pub fn angle_caps_rad(&self) -> &[f64] {
        &self.angle_cap_rad
    }

    /// Is particle `i` held (a neck, a touching pair, or the floor) at the current positions?
    fn supported(&self, approach_m: &[Option<f64>]) -> Vec<bool> {
        let tol = self.params.contact_tolerance_m;
        // The settled bed is the pack's equilibrium (cohesion, friction and
        // rolling resistance included): a particle that has not moved from it
        // is held as it was.
        let mut held: Vec<bool> = (0..self.ids.len())
            .map(|i| self.position_m[i].z <= self.floor_min_z[i] + tol || (self.position_m[i] - self.reference_m[i]).norm() <= tol)
            .collect();
        for (k, n) in self.necks.iter().enumerate() {
            let d = self.periodic.separation(self.position_m[n.j], self.position_m[n.i]).norm();
            if approach_m[k].is_some() || d <= n.rest_m + tol {
                held[n.i] = true;
                held[n.j] = true;
            }
        }
        for p in &self.pairs {
            let d = self.periodic.separation(self.position_m[p.j], self.position_m[p.i]).norm();
            if d <= p.min_m + tol {
                held[p.i] = true;
                held[p.j] = true;
            }
        }
        held
    }

    /// How far particle `i` falls straight down, at most `want_m`, before
    /// its surface touches the floor or another particle (module doc, item
    /// 3): the smallest h ≥ 0 with |s − h ẑ| = m over the particles j below
    /// it, s = x_i − x_j (minimum image) and m the distance the pair's
    /// constraint keeps (an ungrown neck's rest distance, else R_i + R_j less
    /// the pair's overlap in the initial bed): h = s_z − √(m² − s_x² − s_y²)
    /// where s_x² + s_y² < m². Every particle is tested (falling particles
    /// are few), not only the candidate pairs, so no fall passes a partner
    /// whatever its length. The fall stops at first contact, so where a
    /// particle lands does not depend on how its fall was divided into
    /// updates (before, it fell the whole step into its partner and the
    /// projection pushed it out along the contact normal, a sideways slide
    /// whose length grew with the step).
    fn drop_to_contact_m(&self, i: usize, want_m: f64) -> f64 {
        let mut h = want_m.min(self.position_m[i].z - self.floor_min_z[i]).max(0.0);
        let xi = self.position_m[i];
        for j in 0..self.ids.len() {
            if j == i || h <= 0.0 {
                continue;
            }
            let s = self.periodic.separation(xi, self.position_m[j]);
            if s.z <= 0.0 {
                continue;
            }
            let sum = self.radii_m[i] + self.radii_m[j];
            let lateral = s.x * s.x + s.y * s.y;
            // A quick bound before the neck and overlap look-ups: m ≤ R_i + R_j.
            if lateral >= sum * sum || s.z - h > sum {
                continue;
            }
            let m = self.contact_distance_m(i, j);
            if lateral >= m * m {
                continue;
            }
            let hit = s.z - (m * m - lateral).sqrt();
            h = h.min(hit.max(0.0));
        }
        h
    }

    /// The centre distance the constraint of (i, j) keeps when they touch:
    /// the rest distance of their neck (ungrown) or R_i + R_j less their
    /// overlap in the initial bed.
    fn contact_distance_m(&self, i: usize, j: usize) -> f64 {
        if let Some(l) = self.necks.iter().find(|l| (l.i == i && l.j == j) || (l.i == j && l.j == i)) {
            return l.rest_m;
        }
        let (a, b) = (self.ids[i].min(self.ids[j]), self.ids[i].max(self.ids[j]));
        let rest = self.rest_overlap.get(&(a, b)).or_else(|| self.rest_overlap.get(&(b, a))).copied().unwrap_or(0.0);
        self.radii_m[i] + self.radii_m[j] - rest
    }

    /// Projects `d_ij` to `target` (bilateral) or to at least `target`
    /// (unilateral, with friction); returns |correction|.
    fn project(&mut self, i: usize, j: usize, target: f64, bilateral: bool, time_s: f64) -> Result<f64, ThermalError> {
        let sep = self.periodic.separation(self.position_m[j], self.position_m[i]);
        let d = sep.norm();
        if !bilateral && d >= target {
            return Ok(0.0);
        }
        if d == target {
            // Includes two centres that coincide at full coalescence (d* = 0).
            return Ok(0.0);
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(ThermalError::BlowUp {
                particle_id: Some(self.ids[i]),
                time_s,
                cause: format!("mechanics: centre distance {d} m to particle {} (coincident or non-finite centres)", self.ids[j]),
            });
        }
        let n = sep / d;
        let c = d - target;
        let (wi, wj) = (self.weight_now[i], self.weight_now[j]);
        if !(wi + wj > 0.0) {
            return Ok(0.0);
        }
        let (si, sj) = (wi / (wi + wj), wj / (wi + wj));
        self.position_m[i] += n * (si * c);
        self.position_m[j] -= n * (sj * c);
        if !bilateral {
            let u = (self.position_m[i] - self.step_start[i]) - (self.position_m[j] - self.step_start[j]);
            let ut = u - n * u.dot(n);
            let cancel = self.friction.cancelled(-c, ut);
            self.position_m[i] -= cancel * si;
            self.position_m[j] += cancel * sj;
        }
        Ok(c.abs())
    }

    fn project_floor(&mut self, i: usize) -> f64 {
        let c = self.floor_min_z[i] - self.position_m[i].z;
        if c <= 0.0 {
            return 0.0;
        }
        self.position_m[i].z += c;
        let mut u = self.position_m[i] - self.step_start[i];
        u.z = 0.0;
        let cancel = self.friction.cancelled(c, u);
        self.position_m[i] -= cancel;
        c
    }

    /// The mechanics over `dt_s` of process time ending at `time_s`: one
    /// update, or `⌈dt_s/interval_s⌉` equal ones when a thermal step is longer
    /// than the interval (the necks' approaches are those at `time_s`).
    pub fn step(&mut self, time_s: f64, dt_s: f64, approach_m: &[Option<f64>]) -> Result<(), ThermalError> {
        let parts = (dt_s / self.params.interval_s).ceil().clamp(1.0, 1e6) as u64;
        let h = dt_s / parts as f64;
        for k in 0..parts {
            self.update(time_s - (parts - 1 - k) as f64 * h, h, approach_m)?;
        }
        Ok(())
    }

    /// One mechanics update ending at `time_s` after `dt_s` of process time
    /// since the last (the necks' approaches are those at `time_s`).
    pub fn update(&mut self, time_s: f64, dt_s: f64, approach_m: &[Option<f64>]) -> Result<(), ThermalError> {
        if approach_m.len() != self.necks.len() {
            return Err(bed_error(format!("mechanics: {} neck approaches for {} necks", approach_m.len(), self.necks.len())));
        }
        self.step_start.copy_from_slice(&self.position_m);
        for (k, l) in self.necks.iter().enumerate() {
            if approach_m[k].is_some() {
                self.sintered[l.i] = true;
                self.sintered[l.j] = true;
            }
        }
        let p = &self.params;
        let g = p.gravity_m_per_s2;
        if g > 0.0 {
            let held = self.supported(approach_m);
            // In ascending order, each against the positions so far (a
            // particle that landed is an obstacle to the ones after it).
            for i in 0..self.ids.len() {
                if !held[i] {
                    let r = self.radii_m[i];
                    let v = self.fall.speed_m_per_s(r, p.density_kg_per_m3, g);
                    let want = (v * dt_s).min(p.max_fall_over_radius * r);
                    let drop = self.drop_to_contact_m(i, want);
                    // On the floor exactly when the floor stops the fall.
                    let floor = self.floor_min_z[i];
                    if drop >= self.position_m[i].z - floor { self.position_m[i].z = floor } else { self.position_m[i].z -= drop }
                    tracing::trace!(
                        "mechanics {time_s:.9e} s: particle {} has no contact and falls {drop:e} m of {want:e} m, {:e} m from its initial position",
                        self.ids[i],
                        (self.step_start[i] - self.reference_m[i]).norm()
                    );
                }
            }
        }
        // The constraints of this update: necks (bilateral once grown), then pairs.
        let mut cons: Vec<(usize, usize, f64, bool)> = Vec::with_capacity(self.necks.len() + self.pairs.len());
        for (k, l) in self.necks.iter().enumerate() {
            cons.push(match approach_m[k] {
                // Full coalescence brings the centres together (d* ≥ 0).
                Some(a) => (l.i, l.j, (l.rest_m - a).max(0.0), true),
                None => (l.i, l.j, l.rest_m, false),
            });
        }
        // Mobility: a sintering particle moves; a particle that does not
        // sinter is part of the cold skeleton, immobile while it touches the
        // floor or another particle that does not sinter, and moves (with the
        // sintering particles it rests on) once it touches neither.
        let tol_a = self.params.contact_tolerance_m;
        let mut anchored: Vec<bool> = (0..self.ids.len()).map(|i| self.position_m[i].z <= self.floor_min_z[i] + tol_a).collect();
        let anchor = |i: usize, j: usize, min_m: f64, anchored: &mut Vec<bool>| {
            if !self.sintered[i] && !self.sintered[j] && self.periodic.separation(self.position_m[j], self.position_m[i]).norm() <= min_m + tol_a {
                anchored[i] = true;
                anchored[j] = true;
            }
        };
        for (k, l) in self.necks.iter().enumerate() {
            if approach_m[k].is_none() {
                anchor(l.i, l.j, l.rest_m, &mut anchored);
            }
        }
        for l in &self.pairs {
            anchor(l.i, l.j, l.min_m, &mut anchored);
        }
        for i in 0..self.ids.len() {
            self.weight_now[i] = if self.sintered[i] || !anchored[i] { self.weight[i] } else { 0.0 };
        }
        // Two sintering (molten) particles that meet without a neck of the
        // initial bed merge: no contact constraint between them (assumption).
        cons.extend(self.pairs.iter().filter(|l| !(self.sintered[l.i] && self.sintered[l.j])).map(|l| (l.i, l.j, l.min_m, false)));
        // Constraints of each particle (CSR), for the active sets of the sweeps.
        let n = self.ids.len();
        let mut start = vec![0usize; n + 1];
        for &(i, j, _, _) in &cons {
            start[i + 1] += 1;
            start[j + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut of = vec![0usize; start[n]];
        for (k, &(i, j, _, _)) in cons.iter().enumerate() {
            of[fill[i]] = k;
            fill[i] += 1;
            of[fill[j]] = k;
            fill[j] += 1;
        }
        // Sweep 1 visits every constraint; each later sweep only those of the
        // particles that the sweep before moved by more than the tolerance
        // (net over the sweep), in ascending constraint order, alternately
        // forward and backward. The net move of a sweep, not its single
        // corrections, decides convergence (below).
        let tol = self.params.tolerance_m;
        let mut active: Vec<usize> = (0..cons.len()).collect();
        let mut floors: Vec<usize> = (0..n).collect();
        let mut stamp = vec![u32::MAX; n];
        let mut before = vec![Vec3::ZERO; n];
        let mut touched: Vec<usize> = Vec::new();
        let mut residual = 0.0;
        let max_sweeps = self.params.max_sweeps.max(1);
        let mut sweeps = 0;
        // Convergence: the forward and the backward sweep of a pair are the
        // two halves of a symmetric Gauss–Seidel iteration. Constraints that
        // cannot all hold at once (pairwise necks of a closed ring, a neck
        // against a rigid contact, the friction of a contact) leave
        // Gauss–Seidel with alternating sweeps on a cycle of period two: the
        // backward sweep undoes what the forward one did, the net move of
        // one sweep stays at the cycle's amplitude for ever (on the laser
        // track of `pbfsim validate` a constant 1e-12 m over thousands of
        // sweeps, the move over two sweeps exactly zero) and the net move of
        // one sweep can never fall below a tolerance smaller than that
        // amplitude. An update has converged when the net move of every
        // particle over the last sweep, or over the last forward-and-backward
        // pair of sweeps (the fixed point of the symmetric iteration), is
        // within the tolerance.
        let mut pair_stamp = vec![u32::MAX; n];
        let mut pair_before = vec![Vec3::ZERO; n];
        let mut pair_touched: Vec<usize> = Vec::new();
        // The net move of the last sweep (a cycle's amplitude once the pairs have converged).
        let mut cycle = 0.0_f64;
        for sweep in 0..max_sweeps {
            let forward = sweep % 2 == 0;
            let pair = sweep / 2;
            if forward {
                pair_touched.clear();
            }
            touched.clear();
            let m = active.len();
            let mut mark = |p: usize, pos: Vec3, touched: &mut Vec<usize>, before: &mut Vec<Vec3>| {
                if stamp[p] != sweep {
                    stamp[p] = sweep;
                    before[p] = pos;
                    touched.push(p);
                }
                if pair_stamp[p] != pair {
                    pair_stamp[p] = pair;
                    pair_before[p] = pos;
                    pair_touched.push(p);
                }
            };
            for q in 0..m {
                let k = active[if forward { q } else { m - 1 - q }];
                let (i, j, target, bilateral) = cons[k];
                for p in [i, j] {
                    mark(p, self.position_m[p], &mut touched, &mut before);
                }
                self.project(i, j, target, bilateral, time_s)?;
            }
            for &i in &floors {
                mark(i, self.position_m[i], &mut touched, &mut before);
                self.project_floor(i);
            }
            sweeps += 1;
            let mut worst: f64 = 0.0;
            touched.sort_unstable();
            active.clear();
            floors.clear();
            for &p in &touched {
                let moved = (self.position_m[p] - before[p]).norm();
                worst = worst.max(moved);
                if moved > tol {
                    active.extend_from_slice(&of[start[p]..start[p + 1]]);
                    floors.push(p);
                }
            }
            residual = worst;
            if !forward {
                let over_pair = pair_touched.iter().map(|&p| (self.position_m[p] - pair_before[p]).norm()).fold(0.0, f64::max);
                cycle = worst;
                residual = worst.min(over_pair);
            }
            if residual <= tol {
                break;
            }
            active.sort_unstable();
            active.dedup();
        }
        if residual > tol {
            tracing::trace!("mechanics at {time_s:e} s: {sweeps} sweeps without convergence, residual {residual:e} m, net move of the last sweep {cycle:e} m, {} constraints", cons.len());
        }
        self.summary.steps += 1;
        self.summary.sweeps += sweeps as u64;
        if residual > self.params.tolerance_m {
            self.summary.unconverged_steps += 1;
        }
        self.summary.largest_residual_m = self.summary.largest_residual_m.max(residual);
        for (k, l) in self.necks.iter().enumerate() {
            if let Some(a) = approach_m[k] {
                let d = self.periodic.separation(self.position_m[l.j], self.position_m[l.i]).norm();
                self.summary.largest_neck_error_m = self.summary.largest_neck_error_m.max((d - (l.rest_m - a).max(0.0)).abs());
            }
        }
        if let Some(i) = self.position_m.iter().position(|x| !x.is_finite()) {
            return Err(ThermalError::BlowUp {
                particle_id: Some(self.ids[i]),
                time_s,
                cause: format!("mechanics: position {:?} m is not finite after an update of {dt_s} s", self.position_m[i].to_array()),
            });
        }
        let moved = self.position_m.iter().zip(&self.built_from).map(|(a, b)| (*a - *b).norm()).fold(0.0, f64::max);
        let skin = self.params.pair_skin_over_radius * self.radii_m.iter().copied().fold(0.0, f64::max);
        if moved > 0.5 * skin {
            self.build_pairs(false)?;
        }
        Ok(())
    }

    /// Displacement of every particle from the initial bed [m].
    pub fn displacement_m(&self) -> Vec<f64> {
        self.position_m.iter().zip(&self.reference_m).map(|(a, b)| (*a - *b).norm()).collect()
    }

    /// The slot of a particle id.
    pub fn index_of(&self, id: u32) -> Option<usize> {
        self.slot(id)
    }
}

/// What of a [`Mechanics`] a resumed heat run needs (the rest is rebuilt
/// from the initial bed, or scratch; see [`Mechanics::state`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MechanicsState {
    /// Current centres, laterally unwrapped [m].
    pub position_m: Vec<Vec3>,
    pub summary: MechanicsSummary,
    /// Particles with a grown neck so far.
    pub sintered: Vec<bool>,
    /// The centres the candidate pairs were last built from [m] (they fix the
    /// pair list and the rebuild schedule).
    pub built_from_m: Vec<Vec3>,
    /// Process time since the last update [s].
    pub pending_s: f64,
    /// Growth of the largest neck approach since the last update [m].
    pub pending_approach_m: f64,
    /// The neck contacts, those of the initial bed then those formed during
    /// the run ([`Mechanics::add_neck`]), with their angle caps.
    pub necks: Vec<NeckLink>,
    pub angle_cap_rad: Vec<f64>,
}

impl<M: Mobility, F: FreeFall, C: ContactFriction> Mechanics<M, F, C> {
    /// The state to save ([`MechanicsState`]).
    pub fn state(&self) -> MechanicsState {
        // Exhaustive: a new field must be saved here or named as rebuilt/scratch.
        let Self {
            params: _,
            mobility: _,
            fall: _,
            friction: _,
            ids: _,
            radii_m: _,
            reference_m: _,
            position_m,
            periodic: _,
            summary,
            weight: _,
            // Scratch: set at every update before it is read.
            weight_now: _,
            step_start: _,
            floor_min_z: _,
            necks,
            angle_cap_rad,
            sintered,
            // Rebuilt from `built_from` (the rest overlaps are those of the initial bed).
            pairs: _,
            rest_overlap: _,
            built_from,
            pending_s,
            pending_approach_m,
        } = self;
        MechanicsState {
            position_m: position_m.clone(),
            summary: *summary,
            sintered: sintered.clone(),
            built_from_m: built_from.clone(),
            pending_s: *pending_s,
            pending_approach_m: *pending_approach_m,
            necks: necks.clone(),
            angle_cap_rad: angle_cap_rad.clone(),
        }
    }

    /// Continues from a saved state of the same bed.
    pub fn restore(&mut self, state: MechanicsState) -> Result<(), ThermalError> {
        let MechanicsState { position_m, summary, sintered, built_from_m, pending_s, pending_approach_m, necks, angle_cap_rad } = state;
        let n = self.ids.len();
        if position_m.len() != n || sintered.len() != n || built_from_m.len() != n {
            return Err(bed_error(format!("mechanics: saved state of {} particles for a bed of {n}", position_m.len())));
        }
        if necks.len() != angle_cap_rad.len() || necks.iter().any(|l| l.i >= n || l.j >= n) || necks.len() < self.necks.len() {
            return Err(bed_error(format!("mechanics: saved necks ({}) do not fit a bed of {n} particles with {} initial necks", necks.len(), self.necks.len())));
        }
        // The necks (those formed during the run too) before the pair list,
        // which leaves them out, as `add_neck` did.
        self.necks = necks;
        self.angle_cap_rad = angle_cap_rad;
        // The pair list as it was built, from the centres it was built from.
        self.position_m = built_from_m;
        self.build_pairs(false)?;
        self.position_m = position_m;
        self.summary = summary;
        self.sintered = sintered;
        self.pending_s = pending_s;
        self.pending_approach_m = pending_approach_m;
        Ok(())
    }
}

/// Solid fraction of a region H of a bed: the volume of its spheres over
/// the volume of its envelope, Σ_{i∈H} (4/3)πR_i³ / V_env, where the envelope
/// is the set of points within 2R_i of the centre of some particle i of H
/// (the union of the spheres grown to twice their radius, which closes the
/// pores between touching particles), cut at the floor z = 0. V_env is
/// measured by counting the centres of cubic voxels of edge `voxel_m`, on a
/// grid fixed in space, inside the bounding box of the envelope (the region
/// unwrapped around its first particle; it must be narrower than the box
/// period less 4 R_max, or the envelope would meet its periodic image). As the
/// region's centres draw together the envelope shrinks and the fraction
/// rises; its absolute value counts the envelope's outer shell (thickness
/// ~R), so it is below the bulk solid fraction of the powder. `in_region[i]`
/// selects H; NaN for an empty region.
pub fn region_solid_fraction(centres_m: &[Vec3], radii_m: &[f64], periodic: PeriodicBox, in_region: &[bool], voxel_m: f64) -> f64 {
    let members: Vec<usize> = (0..centres_m.len()).filter(|&i| in_region[i]).collect();
    let Some(&first) = members.first() else { return f64::NAN };
    // The region unwrapped around its first member.
    let origin = periodic.wrap(centres_m[first]);
    let unwrapped: Vec<Vec3> = members.iter().map(|&i| origin + periodic.separation(periodic.wrap(centres_m[i]), origin)).collect();
    let (mut lo, mut hi) = (Vec3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY), Vec3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY));
    for (c, &i) in unwrapped.iter().zip(&members) {
        let m = 2.0 * radii_m[i];
        lo = Vec3::new(lo.x.min(c.x - m), lo.y.min(c.y - m), lo.z.min(c.z - m));
        hi = Vec3::new(hi.x.max(c.x + m), hi.y.max(c.y + m), hi.z.max(c.z + m));
    }
    lo.z = lo.z.max(0.0);
    let count = |a: f64, b: f64| (((b - a) / voxel_m).ceil() as usize).max(1);
    let (nx, ny, nz) = (count(lo.x, hi.x), count(lo.y, hi.y), count(lo.z, hi.z));
    // Each grown sphere marks the voxels whose centres it contains.
    let mut inside = vec![false; nx * ny * nz];
    let index = |v: f64, o: f64, n: usize| (((v - o) / voxel_m).floor().max(0.0) as usize).min(n - 1);
    for (c, &i) in unwrapped.iter().zip(&members) {
        let rho = 2.0 * radii_m[i];
        let (x0, x1) = (index(c.x - rho, lo.x, nx), index(c.x + rho, lo.x, nx));
        let (y0, y1) = (index(c.y - rho, lo.y, ny), index(c.y + rho, lo.y, ny));
        let (z0, z1) = (index(c.z - rho, lo.z, nz), index(c.z + rho, lo.z, nz));
        for iz in z0..=z1 {
            let dz = lo.z + (iz as f64 + 0.5) * voxel_m - c.z;
            for iy in y0..=y1 {
                let dy = lo.y + (iy as f64 + 0.5) * voxel_m - c.y;
                for ix in x0..=x1 {
                    let dx = lo.x + (ix as f64 + 0.5) * voxel_m - c.x;
                    if dx * dx + dy * dy + dz * dz <= rho * rho {
                        inside[(iz * ny + iy) * nx + ix] = true;
                    }
                }
            }
        }
    }
    let voxels = inside.iter().filter(|&&b| b).count();
    let solid: f64 = members.iter().map(|&i| (4.0 / 3.0) * std::f64::consts::PI * radii_m[i].powi(3)).sum();
    solid / (voxels as f64 * voxel_m * voxel_m * voxel_m)
}

/// The thermal state of the pair (i, j) at the fraction `s` of a step
/// (linear in time; the step's own states at s = 0 and 1).
fn pair_thermal_at(step: &StepView<'_>, i: usize, j: usize, s: f64) -> PairThermal {
    let at = |k: usize| {
        let (a, b) = (&step.start[k], &step.end[k]);
        let lerp = |p: f64, q: f64| if s <= 0.0 { p } else if s >= 1.0 { q } else { p + (q - p) * s };
        (lerp(a.temperature_k, b.temperature_k), lerp(a.melt_fraction, b.melt_fraction).clamp(0.0, 1.0))
    };
    let ((ti, fi), (tj, fj)) = (at(i), at(j));
    PairThermal { temperature_i_k: ti, temperature_j_k: tj, melt_fraction_i: fi, melt_fraction_j: fj }
}

/// The `sintering` effect with optional `mechanics`: the necks advance after
/// every thermal step, then (when an update is due) the positions follow
/// them; with the coupling on ([`SinteringMechanics::coupled`]), the update
/// then feeds the positions back into the conduction
/// ([`super::feedback`]) and starts a neck at every link of the network whose
/// two particles are molten (melt fraction at or above the threshold at the
/// end of the step) and touch ([`Mechanics::touching`]) but were not a
/// contact (touching at t = 0 or formed since).
pub struct SinteringMechanics<L: NeckLaw, V: ViscosityLaw> {
    pub sintering: BedSintering<L, V>,
    pub mechanics: Option<Mechanics>,
    /// Centres at every output frame (only with mechanics): (frame, time, centres).
    pub frames: Vec<(u32, f64, Vec<Vec3>)>,
    /// The conduction that follows the positions (`None`: positions are outputs only).
    pub feedback: Option<ConductionFeedback>,
    /// Per link of the network: is it a neck contact of [`BedSintering::contacts`]?
    /// (Derived from the contacts; the candidates of new necks are the other links, scanned at every update.)
    is_contact: Vec<bool>,
}

impl<L: NeckLaw, V: ViscosityLaw> SinteringMechanics<L, V> {
    /// Sintering with optional mechanics whose positions are outputs only
    /// (the conduction keeps the initial network, necks only at the initial contacts).
    pub fn new(sintering: BedSintering<L, V>, mechanics: Option<Mechanics>) -> Self {
        Self { sintering, mechanics, frames: Vec::new(), feedback: None, is_contact: Vec::new() }
    }

    /// Sintering and mechanics coupled both ways on the network `sys`: the
    /// conduction follows the positions and necks form at contacts made
    /// during the run (type doc). Without mechanics it is [`SinteringMechanics::new`].
    pub fn coupled(sintering: BedSintering<L, V>, mechanics: Option<Mechanics>, sys: &ThermalSystem) -> Self {
        let mut out = Self::new(sintering, mechanics);
        if out.mechanics.is_some() {
            out.is_contact = vec![false; sys.links.len()];
            for c in &out.sintering.contacts {
                out.is_contact[c.link] = true;
            }
            out.feedback = Some(ConductionFeedback::new(sys));
        }
        out
    }

    /// After the last mechanics update of a step: the conductances follow
    /// the positions (type doc).
    fn conduct(&mut self, links: &mut LinkValues<'_>) {
        let (Some(m), Some(fb)) = (self.mechanics.as_ref(), self.feedback.as_mut()) else { return };
        // The necks own the contact radius of their link once grown.
        let mut owned = vec![false; self.is_contact.len()];
        for c in &self.sintering.contacts {
            owned[c.link] = self.sintering.necks.get(c.id_i, c.id_j).is_some_and(|n| n.theta_rad > 0.0);
        }
        fb.apply(m, &owned, links);
        for c in self.sintering.contacts.iter_mut().filter(|c| !owned[c.link]) {
            c.bed_contact_radius_m = links.contact_radius_m[c.link];
        }
    }

    /// θ of every neck contact now (0 without a neck).
    fn angles_rad(&self) -> Vec<f64> {
        self.sintering.contacts.iter().map(|c| self.sintering.necks.get(c.id_i, c.id_j).map_or(0.0, |n| n.theta_rad)).collect()
    }

    /// Centre approach of contact `k` at angle `theta_rad`, capped at its
    /// angle cap (`None`: no neck yet).
    fn approach_of(&self, k: usize, theta_rad: f64, caps_rad: &[f64]) -> Option<f64> {
        let c = &self.sintering.contacts[k];
        (theta_rad > 0.0).then(|| {
            let capped = super::NeckState { theta_rad: theta_rad.min(caps_rad[k]) };
            self.sintering.sinterer.geometry(&capped, c.radius_i_m, c.radius_j_m, 0.0).centre_approach_m
        })
    }

    /// Δτ of the pair (i, j) over the fractions [s0, s1] of the thermal step
    /// (temperatures and melt fractions linear in time over it, as in
    /// [`super::Sinterer::dimensionless_increment`]).
    fn increment(&self, step: &StepView<'_>, c: &BedContact, s0: f64, s1: f64) -> Result<f64, ThermalError> {
        let pair = PairStep {
            radius_i_m: c.radius_i_m,
            radius_j_m: c.radius_j_m,
            start: pair_thermal_at(step, c.i, c.j, s0),
            end: pair_thermal_at(step, c.i, c.j, s1),
            dt_s: (s1 - s0).max(0.0) * step.dt_s,
        };
        self.sintering.sinterer.dimensionless_increment(&pair).map_err(|err| ThermalError::BlowUp {
            particle_id: Some(c.id_i),
            time_s: step.time_s,
            cause: format!("sintering of the neck with particle {}: {err}", c.id_j),
        })
    }

    /// The mechanics updates of one thermal step (module doc, *schedule*):
    /// `n` updates at the ends of n equal parts of the step, the last
    /// `before_s` + dt/n after the previous update. At each, the necks'
    /// approaches are those of their angles at that time (advanced exactly
    /// from the step's start, or from their formation within the step, over
    /// the thermal state linear in time), and (coupled) the links whose two
    /// particles are molten and now touch start a neck, dated back to the
    /// moment of contact.
    fn updates(&mut self, step: &StepView<'_>, links: &mut LinkValues<'_>, theta_start: &[f64], n: u64, before_s: f64) -> Result<(), ThermalError> {
        let (t0, dt) = (step.time_s, step.dt_s);
        let mut theta_end = self.angles_rad();
        // Where the in-step angle of each contact is advanced from: (θ, fraction of the step).
        let mut origin: Vec<(f64, f64)> = theta_start.iter().map(|&t| (t, 0.0)).collect();
        let mut prev_t = t0 - before_s;
        for j in 1..=n {
            let last = j == n;
            let s = j as f64 / n as f64;
            let tj = if last { t0 + dt } else { t0 + s * dt };
            let caps = self.mechanics.as_ref().map(|m| m.angle_caps_rad().to_vec()).unwrap_or_default();
            let mut approach = Vec::with_capacity(origin.len());
            for k in 0..origin.len() {
                let (theta_from, s_from) = origin[k];
                let theta = if last || theta_end[k] == theta_from || s_from >= s {
                    if last { theta_end[k] } else { theta_from }
                } else {
                    let dtau = self.increment(step, &self.sintering.contacts[k], s_from, s)?;
                    self.sintering.sinterer.law.advance(theta_from, dtau).min(theta_end[k])
                };
                approach.push(self.approach_of(k, theta, &caps));
            }
            let elapsed = if j == 1 { before_s + dt / n as f64 } else { dt / n as f64 };
            if let Some(m) = self.mechanics.as_mut() {
                m.update(tj, elapsed, &approach)?;
            }
            if self.feedback.is_some() {
                self.form_necks(step, links, (prev_t, tj, s, last), &mut origin, &mut theta_end)?;
            }
            prev_t = tj;
        }
        Ok(())
    }

    /// New necks at the update at fraction `s` (time `tj`, the previous
    /// update at `prev_t`) of the step: every link of the network that is
    /// not a contact, whose two particles are at or above the melt-fraction
    /// threshold (linear in time over the step) and touch
    /// ([`Mechanics::touching`]). The contact time t_c is where the centre
    /// distance, linear between the two updates, reaches R_i + R_j (the
    /// previous update if it was already there); the neck's rest distance is
    /// min(R_i + R_j, distance at the previous update), and its angle grows
    /// from θ = 0 at t_c: Δτ over [t_c, tj] (the part before the step at the
    /// step's starting state) and on to the end of the step.
    fn form_necks(
        &mut self,
        step: &StepView<'_>,
        links: &mut LinkValues<'_>,
        (prev_t, tj, s, last): (f64, f64, f64, bool),
        origin: &mut Vec<(f64, f64)>,
        theta_end: &mut Vec<f64>,
    ) -> Result<(), ThermalError> {
        let thr = self.sintering.sinterer.params.melt_fraction_threshold;
        let (t0, dt) = (step.time_s, step.dt_s);
        let molten = |i: usize| {
            let (a, b) = (step.start[i].melt_fraction, step.end[i].melt_fraction);
            (if last { b } else { a + (b - a) * s }) >= thr
        };
        let candidates: Vec<(usize, usize, usize)> = match self.feedback.as_ref() {
            Some(fb) => fb.links.iter().filter(|l| !self.is_contact[l.link]).map(|l| (l.link, l.i, l.j)).collect(),
            None => return Ok(()),
        };
        for (link, i, j) in candidates {
            let Some(m) = self.mechanics.as_ref() else { return Ok(()) };
            if !(molten(i) && molten(j) && m.touching(i, j)) {
                continue;
            }
            let sigma = m.radii_m[i] + m.radii_m[j];
            let (d_prev, d_now) = (m.previous_distance_m(i, j), m.distance_m(i, j));
            let t_c = if d_prev > sigma {
                if d_now < d_prev { prev_t + (tj - prev_t) * ((d_prev - sigma) / (d_prev - d_now)).min(1.0) } else { tj }
            } else {
                prev_t
            };
            let c = BedContact {
                link,
                i,
                j,
                id_i: m.ids[i],
                id_j: m.ids[j],
                radius_i_m: m.radii_m[i],
                radius_j_m: m.radii_m[j],
                bed_contact_radius_m: links.contact_radius_m[link],
            };
            // Δτ from the contact time to now: within the step exactly, before it at the step's start.
            let s_c = ((t_c - t0) / dt).clamp(0.0, s);
            let mut dtau = self.increment(step, &c, s_c, s)?;
            if t_c < t0 {
                let pair = PairStep { radius_i_m: c.radius_i_m, radius_j_m: c.radius_j_m, start: pair_thermal_at(step, i, j, 0.0), end: pair_thermal_at(step, i, j, 0.0), dt_s: t0 - t_c };
                dtau += self.sintering.sinterer.dimensionless_increment(&pair).map_err(|err| ThermalError::BlowUp {
                    particle_id: Some(c.id_i),
                    time_s: step.time_s,
                    cause: format!("sintering of the neck with particle {}: {err}", c.id_j),
                })?;
            }
            let law = &self.sintering.sinterer.law;
            let theta_c = law.advance(0.0, dtau);
            let theta_1 = if last { theta_c } else { law.advance(theta_c, self.increment(step, &c, s, 1.0)?) };
            tracing::trace!("mechanics {tj:.9e} s: neck formed between particles {} and {} (contact at {t_c:.9e} s)", c.id_i, c.id_j);
            if let Some(m) = self.mechanics.as_mut() {
                m.add_neck_at(i, j, sigma.min(d_prev));
            }
            self.sintering.necks.necks.insert(pair_key(c.id_i, c.id_j), super::NeckState { theta_rad: theta_1 });
            if theta_1 > 0.0 {
                let x = self.sintering.sinterer.geometry(&super::NeckState { theta_rad: theta_1 }, c.radius_i_m, c.radius_j_m, 0.0).neck_radius_m;
                links.contact_radius_m[link] = c.bed_contact_radius_m.max(x);
            }
            self.is_contact[link] = true;
            self.sintering.contacts.push(c);
            origin.push((theta_c, s));
            theta_end.push(theta_1);
        }
        Ok(())
    }

    /// The centre approach of every neck contact at its angle, capped at
    /// `caps_rad` ([`Mechanics::angle_caps_rad`]) (`None`: θ = 0).
    pub fn approaches_m(sintering: &BedSintering<L, V>, caps_rad: &[f64]) -> Vec<Option<f64>> {
        sintering
            .contacts
            .iter()
            .zip(caps_rad)
            .map(|(c, &cap)| {
                sintering.necks.get(c.id_i, c.id_j).filter(|n| n.theta_rad > 0.0).map(|n| {
                    let capped = super::NeckState { theta_rad: n.theta_rad.min(cap) };
                    sintering.sinterer.geometry(&capped, c.radius_i_m, c.radius_j_m, 0.0).centre_approach_m
                })
            })
            .collect()
    }
}

/// What of a [`SinteringMechanics`] a resumed heat run needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SinteringMechanicsState {
    pub sintering: super::bed::BedSinteringState,
    pub mechanics: Option<MechanicsState>,
    /// Centres at every output frame so far (only with mechanics).
    pub frames: Vec<(u32, f64, Vec<Vec3>)>,
    /// The conduction feedback (only when coupled).
    pub feedback: Option<super::feedback::FeedbackState>,
}

impl<L: NeckLaw, V: ViscosityLaw> SinteringMechanics<L, V> {
    /// The state to save.
    pub fn state(&self) -> SinteringMechanicsState {
        // Exhaustive; `is_contact` is rebuilt from the saved contacts.
        let Self { sintering, mechanics, frames, feedback, is_contact: _ } = self;
        SinteringMechanicsState {
            sintering: sintering.state(),
            mechanics: mechanics.as_ref().map(Mechanics::state),
            frames: frames.clone(),
            feedback: feedback.as_ref().map(ConductionFeedback::state),
        }
    }

    /// Continues from a saved state (with mechanics and the feedback exactly when this run has them).
    pub fn restore(&mut self, state: SinteringMechanicsState) -> Result<(), ThermalError> {
        let SinteringMechanicsState { sintering, mechanics, frames, feedback } = state;
        match (self.mechanics.as_mut(), mechanics) {
            (Some(m), Some(s)) => m.restore(s)?,
            (None, None) => {}
            _ => return Err(bed_error("saved state with and without mechanics".into())),
        }
        match (self.feedback.as_mut(), feedback) {
            (Some(f), Some(s)) => f.restore(s).map_err(bed_error)?,
            (None, None) => {}
            _ => return Err(bed_error("saved state with and without the conduction feedback".into())),
        }
        if !self.is_contact.is_empty() && sintering.contacts.iter().any(|c| c.link >= self.is_contact.len()) {
            return Err(bed_error("saved neck contacts name links the network does not have".into()));
        }
        self.sintering.restore(sintering);
        if !self.is_contact.is_empty() {
            self.is_contact.iter_mut().for_each(|b| *b = false);
            for c in &self.sintering.contacts {
                self.is_contact[c.link] = true;
            }
        }
        self.frames = frames;
        Ok(())
    }
}

impl<L: NeckLaw, V: ViscosityLaw> StepHook for SinteringMechanics<L, V> {
    fn after_step(&mut self, step: &StepView<'_>, links: &mut LinkValues<'_>) -> Result<(), ThermalError> {
        if self.mechanics.is_none() {
            return self.sintering.after_step(step, links);
        }
        let theta_start = self.angles_rad();
        self.sintering.after_step(step, links)?;
        let theta_end = self.angles_rad();
        let caps = self.mechanics.as_ref().map(|m| m.angle_caps_rad().to_vec()).unwrap_or_default();
        let growth = (0..theta_start.len())
            .filter(|&k| theta_end[k] != theta_start[k])
            .map(|k| self.approach_of(k, theta_end[k], &caps).unwrap_or(0.0) - self.approach_of(k, theta_start[k], &caps).unwrap_or(0.0))
            .fold(0.0, f64::max);
        let due = self.mechanics.as_mut().and_then(|m| m.schedule(step.dt_s, growth, step.output_follows));
        if let Some((n, before_s)) = due {
            self.updates(step, links, &theta_start, n, before_s)?;
            self.conduct(links);
        }
        Ok(())
    }

    fn on_frame(&mut self, frame_index: u32, time_s: f64) {
        self.sintering.on_frame(frame_index, time_s);
        if let Some(m) = &self.mechanics {
            self.frames.push((frame_index, time_s, m.position_m.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(i: usize, j: usize) -> BedContact {
        BedContact { link: 0, i, j, id_i: i as u32, id_j: j as u32, radius_i_m: 25e-6, radius_j_m: 25e-6, bed_contact_radius_m: 0.0 }
    }

    fn mech(centres: &[[f64; 3]], necks: &[BedContact], params: MechanicsParams) -> Mechanics {
        let n = centres.len();
        Mechanics::with_params(
            params,
            (0..n as u32).collect(),
            centres.iter().map(|&c| Vec3::from_array(c)).collect(),
            vec![25e-6; n],
            PeriodicBox::new(1e-3, 1e-3),
            necks,
        )
        .unwrap()
    }

    /// Validation of the rigid-contact limit against the closed-form Hertz
    /// overlap δ = (3F/(4E*√R*))^{2/3}: at the real PA12 modulus (1.7 GPa,
    /// ν = 0.34) the weight of a 25 µm particle presses a contact by a few
    /// hundredths of a nanometre.
    #[test]
    fn hertz_overlap_under_weight_is_below_a_tenth_of_a_nanometre() {
        let (r, rho, g, e, nu) = (25e-6, 1010.0, 9.81, 1.7e9, 0.34);
        let d = hertz_overlap_under_weight_m(r, rho, g, e, nu);
        let f = rho * (4.0 / 3.0) * std::f64::consts::PI * r.powi(3) * g;
        let e_star = e / (2.0 * (1.0 - nu * nu));
        let closed = (3.0 * f / (4.0 * e_star * (0.5 * r).sqrt())).powf(2.0 / 3.0);
        assert!((d - closed).abs() < 1e-9 * closed, "{d} vs {closed}");
        assert!(d > 1e-11 && d < 1e-10, "{d}");
    }

    /// Validation: Stokes' terminal speed of a 25 µm PA12 sphere in N₂,
    /// 2ρgR²/(9μ) = 2·1010·9.81·(25e-6)²/(9·2.4e-5) ≈ 0.0573 m/s (by hand).
    #[test]
    fn stokes_speed_by_hand() {
        let v = StokesFall { gas_viscosity_pa_s: 2.4e-5 }.speed_m_per_s(25e-6, 1010.0, 9.81);
        assert!((v - 0.057_340).abs() < 1e-5, "{v}");
    }

    #[test]
    fn position_coulomb_sticks_then_slides() {
        let f = PositionCoulomb { sliding_friction: 0.5 };
        let u = Vec3::new(1e-9, 0.0, 0.0);
        assert_eq!(f.cancelled(4e-9, u), u);
        let c = f.cancelled(1e-9, u);
        assert!((c.x - 0.5e-9).abs() < 1e-24 && c.y == 0.0);
        assert_eq!(f.cancelled(0.0, Vec3::ZERO), Vec3::ZERO);
    }

    /// A doublet held at the neck's target moves symmetrically and lands on
    /// d₀ − Δ exactly (to round-off), its centre of mass fixed.
    #[test]
    fn doublet_reaches_its_target_and_keeps_its_centre_of_mass() {
        let p = MechanicsParams { gravity_m_per_s2: 0.0, ..MechanicsParams::default() };
        let mut m = mech(&[[4e-4, 5e-4, 1e-4], [4.5e-4, 5e-4, 1e-4]], &[contact(0, 1)], p);
        m.step(0.1, 0.1, &[Some(3e-6)]).unwrap();
        let d = (m.position_m[1] - m.position_m[0]).norm();
        assert!((d - (5e-5 - 3e-6)).abs() < 1e-15, "{d}");
        let com = (m.position_m[0] + m.position_m[1]) * 0.5;
        assert!((com.x - 4.25e-4).abs() < 1e-18 && com.y == 5e-4 && com.z == 1e-4);
        assert_eq!(m.summary.unconverged_steps, 0);
    }

    /// An undisturbed particle is held (the settled bed is an equilibrium);
    /// once moved and without contacts it falls by the capped Stokes drift
    /// until it rests on the floor at z = R.
    #[test]
    fn a_free_particle_falls_to_the_floor_and_stops() {
        let mut m = mech(&[[5e-4, 5e-4, 2e-4]], &[], MechanicsParams::default());
        m.step(0.0, 1e-3, &[]).unwrap();
        assert_eq!(m.position_m[0].z, 2e-4);
        m.position_m[0].z -= 1e-8;
        let mut steps = 0;
        while m.position_m[0].z > 25e-6 && steps < 1000 {
            m.step(steps as f64 * 1e-3, 1e-3, &[]).unwrap();
            steps += 1;
        }
        assert_eq!(m.position_m[0].z, 25e-6);
        // 175 µm at 2.5 µm (0.1 R) per update: 70 updates.
        assert_eq!(steps, 70);
        let z = m.position_m[0].z;
        m.step(1.0, 1e-3, &[]).unwrap();
        assert_eq!(m.position_m[0].z, z);
    }

    /// A particle knocked off its rest falls onto a partner resting on the
    /// floor and lands where the two first touch: partner at lateral offset
    /// 30 µm, centre distance at contact 2R = 50 µm, so the faller's centre
    /// stops 40 µm above the partner's (a 3-4-5 triangle), z = 25 + 40 =
    /// 65 µm, and its x does not change — whatever the update spacing (0.1 R
    /// per update at 1e-3 s, 0.57 µm at 1e-5 s). It fails if the fall
    /// overshoots into the partner and the projection pushes it out sideways.
    #[test]
    fn a_falling_particle_lands_where_it_first_touches_whatever_the_update() {
        for dt in [1e-3, 1e-5] {
            let mut m = mech(&[[4e-4, 5e-4, 85e-6], [4.3e-4, 5e-4, 25e-6]], &[], MechanicsParams::default());
            m.position_m[0].z -= 1e-8;
            let mut steps = 0;
            while steps < 100_000 {
                let z = m.position_m[0].z;
                m.step(steps as f64 * dt, dt, &[]).unwrap();
                steps += 1;
                if m.position_m[0].z == z {
                    break;
                }
            }
            let p = m.position_m[0];
            assert!((p.z - 65e-6).abs() < 1e-14, "dt {dt}: landed at z = {:e}", p.z);
            assert!(p.x == 4e-4 && p.y == 5e-4, "dt {dt}: slid to {:?}", p.to_array());
            assert_eq!(m.position_m[1], Vec3::new(4.3e-4, 5e-4, 25e-6));
        }
    }

    /// A closed ring of incompatible necks: three collinear particles 2R
    /// apart whose neighbouring necks each ask an approach of e/2 = 2 µm
    /// while the neck of the outer pair keeps its 4R. Gauss–Seidel with
    /// alternating sweeps ends on a cycle of period two; by hand, at the end
    /// of a backward sweep (its last projection is neck 0-1) with the misfit
    /// V of neck 1-2, the forward sweep gives u₀₁ = V/4 + e/2, v₁₂ = e/2 − V/4
    /// and the backward one v₁₂ = V/16 + 3e/8, so V = 2e/5 = 1.6 µm: d₀₁ = 48 µm,
    /// d₁₂ = 49.6 µm, and each single sweep moves a particle by 1.6 µm for
    /// ever. The update must converge there (on the pair of sweeps) at a
    /// 1e-12 m tolerance; it fails if convergence is again asked of a single
    /// sweep.
    #[test]
    fn an_incompatible_ring_converges_to_the_fixed_point_of_the_sweep_pair() {
        let p = MechanicsParams { gravity_m_per_s2: 0.0, tolerance_m: 1e-12, max_sweeps: 1000, ..MechanicsParams::default() };
        let mut m = mech(&[[4e-4, 5e-4, 1e-4], [4.5e-4, 5e-4, 1e-4], [5e-4, 5e-4, 1e-4]], &[contact(0, 1), contact(1, 2), contact(0, 2)], p);
        m.update(1e-3, 1e-3, &[Some(2e-6), Some(2e-6), Some(0.0)]).unwrap();
        assert_eq!(m.summary.unconverged_steps, 0, "{:?}", m.summary);
        assert!(m.summary.sweeps < 100, "{:?}", m.summary);
        let (d01, d12) = (m.distance_m(0, 1), m.distance_m(1, 2));
        assert!((d01 - 48e-6).abs() < 1e-11, "{d01:e}");
        assert!((d12 - 49.6e-6).abs() < 1e-11, "{d12:e}");
        assert!(m.summary.largest_residual_m <= 1e-12);
    }

    /// The schedule by hand: interval 1e-3 s, approach tolerance 1e-7 m. A
    /// 4e-4 s step growing the approach by 5e-8 m is not due; the next, growing
    /// it by 3.1e-7 m (3.6e-7 m since the last update), is split into
    /// ⌈3.6⌉ = 4 updates, 4e-4 s after the last update at its start; a step of
    /// 2.5e-3 s without growth gives ⌈2.5⌉ = 3; an output frame forces one.
    #[test]
    fn the_schedule_splits_a_step_by_time_and_by_approach_growth() {
        let p = MechanicsParams { interval_s: 1e-3, approach_tolerance_m: 1e-7, ..MechanicsParams::default() };
        let mut m = mech(&[[5e-4, 5e-4, 2e-4]], &[], p);
        assert_eq!(m.schedule(4e-4, 5e-8, false), None);
        assert_eq!(m.schedule(4e-4, 3.1e-7, false), Some((4, 4e-4)));
        assert_eq!(m.schedule(2.5e-3, 0.0, false), Some((3, 0.0)));
        assert_eq!(m.schedule(1e-5, 0.0, false), None);
        assert_eq!(m.schedule(1e-5, 0.0, true), Some((1, 1e-5)));
    }

    /// A NaN position stops the update naming the particle, the time and the cause.
    #[test]
    fn a_non_finite_position_is_a_blow_up_naming_particle_and_time() {
        let p = MechanicsParams { gravity_m_per_s2: 0.0, ..MechanicsParams::default() };
        let mut m = mech(&[[4e-4, 5e-4, 1e-4], [4.5e-4, 5e-4, 1e-4]], &[contact(0, 1)], p);
        m.position_m[1].x = f64::NAN;
        let e = m.step(0.25, 1e-3, &[Some(1e-6)]).unwrap_err().to_string();
        assert!(e.contains("0.25") && e.contains("particle 0") && e.contains("mechanics"), "{e}");
    }

    /// Validation against closed forms: one sphere has the fraction
    /// R³/(2R)³ = 1/8; two at centre distance d, whose envelopes (radius
    /// ρ = 2R) overlap in a lens of volume π(4ρ + d)(2ρ − d)²/12, have
    /// 2·(4/3)πR³ / (2·(4/3)πρ³ − lens); voxels of R/8, within 1 %.
    #[test]
    fn envelope_solid_fraction_matches_closed_forms() {
        let r = 25e-6;
        let pb = PeriodicBox::new(2e-3, 2e-3);
        let one = region_solid_fraction(&[Vec3::new(1e-3, 1e-3, 1e-3)], &[r], pb, &[true], r / 8.0);
        assert!((one - 0.125).abs() < 0.01 * 0.125, "{one}");
        let (rho, d) = (2.0 * r, 1.8 * r);
        let two = region_solid_fraction(&[Vec3::new(1e-3, 1e-3, 1e-3), Vec3::new(1e-3 + d, 1e-3, 1e-3)], &[r, r], pb, &[true, true], r / 8.0);
        let sphere = |x: f64| (4.0 / 3.0) * std::f64::consts::PI * x.powi(3);
        let lens = std::f64::consts::PI * (4.0 * rho + d) * (2.0 * rho - d).powi(2) / 12.0;
        let want = 2.0 * sphere(r) / (2.0 * sphere(rho) - lens);
        assert!((two - want).abs() < 0.01 * want, "{two} vs {want}");
        // Closer centres: a denser region.
        let closer = region_solid_fraction(&[Vec3::new(1e-3, 1e-3, 1e-3), Vec3::new(1e-3 + 1.2 * r, 1e-3, 1e-3)], &[r, r], pb, &[true, true], r / 8.0);
        assert!(closer > two);
        // A particle outside the region does not count.
        let three = region_solid_fraction(&[Vec3::new(1e-3, 1e-3, 1e-3), Vec3::new(1e-3 + d, 1e-3, 1e-3)], &[r, r], pb, &[true, false], r / 8.0);
        assert!((three - one).abs() < 1e-12);
    }
}
