//! The ray kernel (interfaces, absorption, scattering, roulette) and the scan
//! driver. The geometry (bed grid or a lone sphere) is a generic parameter.

use rayon::prelude::*;

use super::beam::{scan_positions, GaussianBeam};
use super::index::{GridIndex, SingleSphere};
use super::tally::{
    reduce_position, ChunkAccum, DepthBins, Moments, PositionContext, PositionPartial, ScanTally, SphereTally,
    TraceCounters,
};
use super::{MediumOptics, OpticalBed, Substrate, TraceError, TraceParams, CHUNK_RAYS, MAX_RAYS_PER_POSITION};
use crate::geometry::Vec3;

/// Ray chunks traced (in parallel) before their accumulators are added: at
/// most this many per-particle accumulators are alive at once.
pub const CHUNKS_PER_BATCH: u64 = 256;
use crate::optics::fresnel::reflectance;
use crate::optics::phase::{scatter_direction, HenyeyGreenstein, PhaseFunction};
use crate::rng::{Rng, StreamFamily};

/// RNG domain of the beam rays: ray `i` of position `p` uses `(seed, "absorb", p, i)`.
pub const RAY_DOMAIN: &str = "absorb";
/// RNG domain of [`trace_single_sphere`]: ray `i` uses `(seed, "absorb/sphere", 0, i)`.
pub const SPHERE_DOMAIN: &str = "absorb/sphere";


/// Work counters of a trace (for benchmarks; integers, so order-independent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Counters {
    /// Straight path segments traced (event to event).
    pub segments: u64,
    /// Ray–sphere intersection tests in the grid traversal.
    pub intersection_tests: u64,
}

/// An overlapping neighbour of a sphere: `offset_m = c_j − c_i` for the
/// periodic image of `j` that overlaps `i`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Neighbour {
    pub sphere: u32,
    pub offset_m: Vec3,
    pub radius_m: f64,
    /// Squared radius of the optical neck on the radical plane, about the
    /// axis through the centres; `INFINITY` for the union
    /// ([`OpticalBed::contact_radius_scale`]).
    pub neck_radius2_m2: f64,
}

/// First event of a ray travelling outside the particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum OutsideEvent {
    /// Enters sphere `sphere` (image centred at `center`) at distance `t`.
    Hit { t: f64, sphere: u32, center: Vec3 },
    /// Leaves the domain: upward (`up`, reflected) or downward to free space.
    Escape { up: bool },
    /// Reaches the substrate plane at distance `t`.
    Floor { t: f64 },
    /// Travelled through more grid cells than allowed without leaving the layer
    /// (a ray running parallel to the substrate).
    Lost,
}

/// The scene geometry seen by the kernel.
pub(crate) trait Geometry: Sync {
    fn radius(&self, sphere: u32) -> f64;
    /// Wraps `p` into the primary periodic cell; returns the shift added.
    fn wrap(&self, p: &mut Vec3) -> Vec3;
    /// Nearest event of a ray outside the particles from `o` along `d`,
    /// ignoring the image `exclude` (the sphere the ray has just left).
    fn next_outside(&self, o: Vec3, d: Vec3, exclude: Option<(u32, Vec3)>, ctr: &mut Counters) -> OutsideEvent;
    /// Spheres overlapping `sphere` (periodic images included).
    fn neighbours(&self, sphere: u32) -> &[Neighbour];
    /// Height of the substrate plane, if any.
    fn floor_z(&self) -> Option<f64>;
    /// The sphere whose power cell contains `p`, if `p` lies inside a particle.
    fn locate(&self, p: Vec3) -> Option<(u32, Vec3)>;
}

/// One straight path segment inside a particle, as seen by a [`Sink`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Segment {
    /// Ray weight at the segment start.
    pub w0: f64,
    /// Deposited weight `w0 (1 − e^{−αL})`.
    pub dep: f64,
    /// Height of the segment start [m].
    pub z0_m: f64,
    /// Height of the segment end [m].
    pub z1_m: f64,
    /// Optical depth `αL` of the segment.
    pub alpha_len: f64,
}

/// Receives the energy deposited on each path segment inside sphere `sphere`.
pub(crate) trait Sink {
    fn deposit(&mut self, sphere: u32, seg: Segment);
}

/// Start of a ray: origin, unit direction, and the sphere (with the centre of
/// its image) containing the origin, if any.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RayStart {
    pub origin: Vec3,
    pub dir: Vec3,
    pub inside: Option<(u32, Vec3)>,
}

/// Per-ray energy split (each term a fraction of the ray's initial weight 1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RayOutcome {
    /// Absorbed in particles.
    pub absorbed: f64,
    /// Left through the top.
    pub reflected: f64,
    /// Reached the substrate or left downward.
    pub transmitted: f64,
    /// Weight left when the event cap was reached (or a ray ran parallel to the substrate).
    pub capped: f64,
    /// Roulette destroyed minus created.
    pub roulette_balance: f64,
    /// Interaction events of the ray.
    pub events: u32,
    /// Weight that was refracted out of a particle (diagnostic; not a ledger term).
    pub exited_particle_weight: f64,
}

impl RayOutcome {
    fn is_finite(&self) -> bool {
        [self.absorbed, self.reflected, self.transmitted, self.capped, self.roulette_balance]
            .iter()
            .all(|v| v.is_finite())
    }
}

/// The physics of one ray, generic over the geometry and phase function.
pub(crate) struct Kernel<'g, G, P> {
    pub geom: &'g G,
    pub n: f64,
    pub alpha_per_m: f64,
    /// Scattering coefficient, 0 when scattering is off.
    pub sigma_s_per_m: f64,
    pub phase: P,
    pub substrate: Substrate,
    pub substrate_reflectance: f64,
    pub max_events: u32,
    pub roulette_threshold: f64,
}

#[derive(Clone, Copy)]
enum Medium {
    Outside { last: Option<(u32, Vec3)> },
    Inside { sphere: u32, center: Vec3 },
}

#[derive(Clone, Copy)]
enum InsideEvent {
    Exit,
    Switch(usize),
    Floor,
    Scatter,
}

impl<G: Geometry, P: PhaseFunction> Kernel<'_, G, P> {
    /// Traces one ray of weight 1 from `start`.
    pub fn trace<S: Sink>(&self, start: RayStart, rng: &mut Rng, sink: &mut S, ctr: &mut Counters) -> RayOutcome {
        let RayStart { origin: mut o, dir: mut d, inside } = start;
        let mut out = RayOutcome::default();
        let mut w = 1.0f64;
        let mut created = 0.0f64;
        let mut destroyed = 0.0f64;
        let mut medium = match inside {
            Some((sphere, center)) => Medium::Inside { sphere, center },
            None => Medium::Outside { last: None },
        };
        let scattering = self.sigma_s_per_m > 0.0;
        let mut tau = if scattering && inside.is_some() { -libm::log(rng.uniform_open0()) } else { f64::INFINITY };
        let floor = self.geom.floor_z();
        loop {
            if w == 0.0 {
                break;
            }
            if out.events >= self.max_events {
                out.capped += w;
                break;
            }
            match medium {
                Medium::Outside { mut last } => {
                    let shift = self.geom.wrap(&mut o);
                    if let Some((_, c)) = last.as_mut() {
                        *c = *c + shift;
                    }
                    ctr.segments += 1;
                    match self.geom.next_outside(o, d, last, ctr) {
                        OutsideEvent::Escape { up } => {
                            if up {
                                out.reflected += w;
                            } else {
                                out.transmitted += w;
                            }
                            break;
                        }
                        OutsideEvent::Lost => {
                            out.capped += w;
                            break;
                        }
                        OutsideEvent::Floor { t } => {
                            o = o.axpy(t, d);
                            if let Some(zf) = floor {
                                o.z = zf;
                            }
                            out.events += 1;
                            if !self.substrate_bounce(&mut d, &mut w, &mut out) {
                                break;
                            }
                            medium = Medium::Outside { last: None };
                        }
                        OutsideEvent::Hit { t, sphere, center } => {
                            o = o.axpy(t, d);
                            out.events += 1;
                            let nrm = (o - center).normalized_div();
                            let cos_i = (-d.dot(nrm)).clamp(0.0, 1.0);
                            let fr = reflectance(1.0, self.n, cos_i);
                            let refl = fr.unpolarized();
                            match fr.cos_t {
                                Some(cos_t) if rng.uniform() >= refl => {
                                    let eta = 1.0 / self.n;
                                    d = (eta * d).axpy(eta * cos_i - cos_t, nrm).normalized_div();
                                    medium = Medium::Inside { sphere, center };
                                    if scattering {
                                        tau = -libm::log(rng.uniform_open0());
                                    }
                                }
                                _ => {
                                    d = d.axpy(2.0 * cos_i, nrm).normalized_div();
                                    medium = Medium::Outside { last: Some((sphere, center)) };
                                }
                            }
                        }
                    }
                }
                Medium::Inside { sphere, center } => {
                    ctr.segments += 1;
                    let r = self.geom.radius(sphere);
                    let oc = o - center;
                    let b = oc.dot(d);
                    let cc = oc.dot(oc) - r * r;
                    let sq = (b * b - cc).max(0.0).sqrt();
                    // Far root of |o + t d − c| = r, in cancellation-free form.
                    let mut t_ev = if b <= 0.0 {
                        -b + sq
                    } else if cc < 0.0 {
                        -cc / (b + sq)
                    } else {
                        0.0
                    };
                    let mut kind = InsideEvent::Exit;
                    let nbs = self.geom.neighbours(sphere);
                    for (k, nb) in nbs.iter().enumerate() {
                        let toward = d.dot(nb.offset_m);
                        if toward > 0.0 {
                            // π_i − π_j is linear along the ray with slope 2 d·(c_j − c_i).
                            let oj = oc - nb.offset_m;
                            let pow_j = oj.dot(oj) - nb.radius_m * nb.radius_m;
                            let t = ((pow_j - cc) / (2.0 * toward)).max(0.0);
                            if t < t_ev {
                                t_ev = t;
                                kind = InsideEvent::Switch(k);
                            }
                        }
                    }
                    if let Some(zf) = floor {
                        if d.z < 0.0 {
                            let t = ((zf - o.z) / d.z).max(0.0);
                            if t < t_ev {
                                t_ev = t;
                                kind = InsideEvent::Floor;
                            }
                        }
                    }
                    if scattering {
                        let t = tau / self.sigma_s_per_m;
                        if t < t_ev {
                            t_ev = t;
                            kind = InsideEvent::Scatter;
                        }
                    }
                    // Beer–Lambert along the segment.
                    let z0 = o.z;
                    o = o.axpy(t_ev, d);
                    let alpha_len = self.alpha_per_m * t_ev;
                    let w1 = w * libm::exp(-alpha_len);
                    let dep = w - w1;
                    if dep > 0.0 {
                        sink.deposit(sphere, Segment { w0: w, dep, z0_m: z0, z1_m: o.z, alpha_len });
                        out.absorbed += dep;
                    }
                    w = w1;
                    if scattering {
                        tau -= self.sigma_s_per_m * t_ev;
                    }
                    out.events += 1;
                    match kind {
                        InsideEvent::Scatter => {
                            let mu = self.phase.sample_mu(rng);
                            let phi = 2.0 * std::f64::consts::PI * rng.uniform();
                            d = scatter_direction(d, mu, phi);
                            tau = -libm::log(rng.uniform_open0());
                        }
                        InsideEvent::Switch(k) => {
                            let nb = nbs[k];
                            if nb.neck_radius2_m2 == f64::INFINITY || gap_passes(self.n, o - center, nb, &mut d, rng) {
                                medium = Medium::Inside { sphere: nb.sphere, center: center + nb.offset_m };
                            }
                        }
                        InsideEvent::Floor => {
                            if let Some(zf) = floor {
                                o.z = zf;
                            }
                            if !self.substrate_bounce(&mut d, &mut w, &mut out) {
                                break;
                            }
                        }
                        InsideEvent::Exit => {
                            if let Some(k) = rim_owner(o - center, r, nbs) {
                                // The exit point lies inside an overlapping neighbour (at an
                                // overlap rim, through rounding): not a surface of the
                                // union, so no interface; go on in the owning power cell.
                                let nb = nbs[k];
                                medium = Medium::Inside { sphere: nb.sphere, center: center + nb.offset_m };
                            } else {
                                let nrm = (o - center).normalized_div();
                                let cos_i = d.dot(nrm).clamp(0.0, 1.0);
                                let fr = reflectance(self.n, 1.0, cos_i);
                                let refl = fr.unpolarized();
                                match fr.cos_t {
                                    Some(cos_t) if rng.uniform() >= refl => {
                                        let eta = self.n;
                                        d = (eta * d).axpy(-(eta * cos_i - cos_t), nrm).normalized_div();
                                        out.exited_particle_weight += w;
                                        medium = Medium::Outside { last: Some((sphere, center)) };
                                    }
                                    _ => d = d.axpy(-2.0 * cos_i, nrm).normalized_div(),
                                }
                            }
                        }
                    }
                }
            }
            // Russian roulette (Arvo & Kirk 1990): survive with p = w/threshold at weight threshold.
            if w < self.roulette_threshold && w > 0.0 {
                let p = w / self.roulette_threshold;
                if rng.uniform() < p {
                    created += self.roulette_threshold - w;
                    w = self.roulette_threshold;
                } else {
                    destroyed += w;
                    w = 0.0;
                }
            }
        }
        out.roulette_balance = destroyed - created;
        out
    }

    /// Substrate interaction at the plane; returns whether the ray goes on.
    fn substrate_bounce(&self, d: &mut Vec3, w: &mut f64, out: &mut RayOutcome) -> bool {
        match self.substrate {
            Substrate::Absorbing | Substrate::Transparent => {
                out.transmitted += *w;
                false
            }
            Substrate::Specular => {
                let kept = *w * self.substrate_reflectance;
                out.transmitted += *w - kept;
                *w = kept;
                d.z = d.z.abs();
                kept > 0.0
            }
        }
    }
}

/// The radical plane of a contact outside its optical neck: a zero-thickness
/// air gap between two parallel interfaces (normal u along the axis of the
/// centres). Returns whether the ray at `oc` (from the centre of its sphere)
/// goes through into the neighbour; otherwise `d` is reflected about the
/// plane. Inside the neck disc (`ρ² ≤ a²`, ρ the distance from the axis) it
/// passes without an interface. In the gap, with the depolarised Fresnel
/// reflectance R of one interface (n → 1 at cosθ = d·u), the incoherent
/// multiple reflections pass `Σ_k (1 − R)² R^{2k} = (1 − R)/(1 + R)`, the
/// direction unchanged (the two interfaces are parallel); beyond the critical
/// angle R = 1 and nothing passes. The plane stands for the two real caps,
/// whose normals deviate from u by at most a_geo/r (a few degrees); the gap is
/// thinner than the overlap (≪ λ at 10.6 µm), so this is the geometric-optics
/// limit, which ignores frustrated total reflection across the gap.
#[inline]
fn gap_passes(n: f64, oc: Vec3, nb: Neighbour, d: &mut Vec3, rng: &mut Rng) -> bool {
    let l2 = nb.offset_m.dot(nb.offset_m);
    let along = oc.dot(nb.offset_m);
    let rho2 = oc.dot(oc) - along * along / l2;
    if rho2 <= nb.neck_radius2_m2 {
        return true;
    }
    let u = nb.offset_m.normalized_div();
    let cos_i = d.dot(u).clamp(0.0, 1.0);
    let fr = reflectance(n, 1.0, cos_i);
    let r = fr.unpolarized();
    if fr.cos_t.is_some() && rng.uniform() < (1.0 - r) / (1.0 + r) {
        return true;
    }
    *d = d.axpy(-2.0 * cos_i, u).normalized_div();
    false
}

/// The overlapping neighbour whose power cell contains the exit point `c_i +
/// oc` of sphere `i` (radius `r`), if the point lies inside it: the neighbour
/// `j` of smallest power `π_j = |x − c_j|² − r_j²` among those with `π_j < 0`
/// and `π_j < π_i` (the power-diagram rule of the module documentation; the
/// first in neighbour order on ties). In exact arithmetic the walk never exits
/// sphere `i` inside a neighbour (the radical plane comes first); this catches
/// the rounding at overlap rims, which would otherwise let the ray skip the
/// neighbour's material.
#[inline]
fn rim_owner(oc: Vec3, r: f64, nbs: &[Neighbour]) -> Option<usize> {
    let mut best = (oc.dot(oc) - r * r).min(0.0);
    let mut owner = None;
    for (k, nb) in nbs.iter().enumerate() {
        let oj = oc - nb.offset_m;
        let pow_j = oj.dot(oj) - nb.radius_m * nb.radius_m;
        if pow_j < best {
            best = pow_j;
            owner = Some(k);
        }
    }
    owner
}

/// Per-particle deposits of one ray (see [`Tracer::trace_ray`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RayResult {
    /// The energy split of the ray.
    pub outcome: RayOutcome,
    /// `(particle_id, absorbed)` sorted by id.
    pub deposits: Vec<(u32, f64)>,
}

struct RaySink {
    deposits: Vec<(u32, f64)>,
}

impl Sink for RaySink {
    fn deposit(&mut self, sphere: u32, seg: Segment) {
        self.deposits.push((sphere, seg.dep));
    }
}

/// Progress of a scan, reported after each beam position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Beam positions finished.
    pub positions_done: usize,
    /// Beam positions in the scan.
    pub positions_total: usize,
}

/// Largest number of depth bins.
pub const MAX_DEPTH_BINS: usize = 100_000;

/// A bed prepared for tracing: validated inputs plus the spatial index.
pub struct Tracer<'a> {
    bed: &'a OpticalBed,
    params: TraceParams,
    optics: MediumOptics,
    index: GridIndex,
}

impl<'a> Tracer<'a> {
    /// Validates the inputs and builds the grid index of the bed.
    pub fn new(bed: &'a OpticalBed, optics: &MediumOptics, params: &TraceParams) -> Result<Self, TraceError> {
        bed.validate()?;
        optics.validate()?;
        params.validate()?;
        let index = GridIndex::build(bed);
        let bins = DepthBins::count_for(index.z_top_m(), index.z_bottom_m(), params.depth_bin_m);
        if bins > MAX_DEPTH_BINS {
            return Err(TraceError::InvalidParam {
                key: "depth_bin_m",
                value: params.depth_bin_m.to_string(),
                allowed: format!("a bin width giving at most MAX_DEPTH_BINS = {MAX_DEPTH_BINS} bins over the bed height")
                    .into(),
            });
        }
        Ok(Self { bed, params: params.clone(), optics: *optics, index })
    }

    /// Height of the top of the bed (highest sphere top, at least 0) [m].
    pub fn bed_top_z_m(&self) -> f64 {
        self.index.z_top_m()
    }

    fn kernel(&self) -> Kernel<'_, GridIndex, HenyeyGreenstein> {
        let o = &self.optics;
        Kernel {
            geom: &self.index,
            n: o.n,
            alpha_per_m: o.absorption_coeff_per_m,
            sigma_s_per_m: if self.params.scattering { o.scattering_coeff_per_m } else { 0.0 },
            phase: HenyeyGreenstein::new(o.asymmetry_g),
            substrate: self.params.substrate,
            substrate_reflectance: self.params.substrate_reflectance,
            max_events: self.params.max_events,
            roulette_threshold: self.params.roulette_weight_threshold,
        }
    }

    /// Traces one ray from an arbitrary point (inside a particle or not) along
    /// `dir` (normalised here), drawing from `(seed, "absorb/ray", 0,
    /// ray_index)`. For tests of hard cases.
    pub fn trace_ray(&self, origin_m: impl Into<Vec3>, dir: impl Into<Vec3>, ray_index: u64) -> Result<RayResult, TraceError> {
        let (origin_m, dir): (Vec3, Vec3) = (origin_m.into(), dir.into());
        let l2 = dir.dot(dir);
        if !(l2.is_finite() && l2 > 0.0) || !origin_m.is_finite() {
            return Err(TraceError::InvalidParam {
                key: "dir",
                value: format!("{origin_m:?} {dir:?}"),
                allowed: "finite origin and non-zero finite direction".into(),
            });
        }
        let d = dir.normalized_div();
        let mut o = origin_m;
        self.index.wrap(&mut o);
        let inside = self.index.locate(o);
        let mut rng = crate::rng::stream(self.params.seed, "absorb/ray", 0, ray_index);
        let mut sink = RaySink { deposits: Vec::new() };
        let mut ctr = Counters::default();
        let outcome = self.kernel().trace(RayStart { origin: o, dir: d, inside }, &mut rng, &mut sink, &mut ctr);
        if !outcome.is_finite() {
            return Err(TraceError::NonFinite { position_index: 0, ray_index, cause: format!("{outcome:?}") });
        }
        let mut deposits: Vec<(u32, f64)> = Vec::new();
        let mut raw = sink.deposits;
        let ids = &self.bed.bed.ids;
        raw.sort_by_key(|&(s, _)| ids[s as usize]);
        for (s, v) in raw {
            let id = ids[s as usize];
            match deposits.last_mut() {
                Some((last, acc)) if *last == id => *acc += v,
                _ => deposits.push((id, v)),
            }
        }
        Ok(RayResult { outcome, deposits })
    }

    /// Traces the whole scan. `progress` is called after each beam position.
    pub fn trace_scan(&self, progress: &mut dyn FnMut(Progress)) -> Result<ScanTally, TraceError> {
        let positions = scan_positions(&self.params);
        let z_top = self.index.z_top_m();
        let depth = DepthBins::new(z_top, self.index.z_bottom_m(), self.params.depth_bin_m);
        let beam = GaussianBeam::new(&self.params, z_top);
        let kernel = self.kernel();
        let rays = self.params.rays_per_position;
        let n_chunks = rays.div_ceil(CHUNK_RAYS);
        let mut tally = ScanTally::new(self.params.depth_bin_m, z_top);
        for (p, &xy) in positions.iter().enumerate() {
            let family = StreamFamily::new(self.params.seed, RAY_DOMAIN, p as u64);
            let mut partial = PositionPartial::new(self.bed.len(), depth.count());
            // Chunks in batches of CHUNKS_PER_BATCH, each batch's accumulators
            // added in chunk order: memory bounded whatever the ray count, the
            // sums in the order of a single batch.
            for batch in (0..n_chunks).step_by(CHUNKS_PER_BATCH as usize) {
                let chunks: Vec<Result<ChunkAccum, TraceError>> = (batch..(batch + CHUNKS_PER_BATCH).min(n_chunks))
                    .into_par_iter()
                    .map(|c| {
                        let mut acc = ChunkAccum::new(self.bed.len(), depth);
                        let mut ctr = Counters::default();
                        let lo = c * CHUNK_RAYS;
                        let hi = (lo + CHUNK_RAYS).min(rays);
                        for i in lo..hi {
                            let mut rng = family.stream(i);
                            let o = beam.start(xy, &mut rng);
                            let start = RayStart { origin: o, dir: beam.dir, inside: None };
                            let outcome = kernel.trace(start, &mut rng, &mut acc, &mut ctr);
                            if !outcome.is_finite() {
                                return Err(TraceError::NonFinite {
                                    position_index: p as u64,
                                    ray_index: i,
                                    cause: format!("{outcome:?}"),
                                });
                            }
                            acc.add_ray(&outcome);
                        }
                        acc.counters = ctr;
                        acc.finish_chunk();
                        Ok(acc)
                    })
                    .collect();
                for chunk in chunks {
                    partial.add_chunk(chunk?);
                }
            }
            let ctx = PositionContext { index: p as u32, xy_m: xy, rays, ids: &self.bed.bed.ids, bins: &depth };
            reduce_position(&mut tally, &ctx, partial);
            progress(Progress { positions_done: p + 1, positions_total: positions.len() });
        }
        Ok(tally)
    }
}

/// Traces the scan of `params` over `bed` (see the module documentation).
pub fn trace_scan(
    bed: &OpticalBed,
    optics: &MediumOptics,
    params: &TraceParams,
    progress: &mut dyn FnMut(Progress),
) -> Result<ScanTally, TraceError> {
    Tracer::new(bed, optics, params)?.trace_scan(progress)
}

/// Absorption efficiency of a lone unit sphere (index `n`, optical radius
/// `alpha_radius = αa`, no volume scattering) by Monte Carlo: `rays` rays
/// along `−z`, uniform over the projected disk, ray `i` drawing from `(seed,
/// "absorb/sphere", 0, i)`. `Q_abs` is the mean absorbed weight. Rays leaving
/// with `d_z > 0` count as reflected, the others as transmitted. Event cap and
/// roulette threshold are those of [`TraceParams::default`].
pub fn trace_single_sphere(n: f64, alpha_radius: f64, rays: u64, seed: u64) -> Result<SphereTally, TraceError> {
    let optics = MediumOptics { n, absorption_coeff_per_m: alpha_radius, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 };
    optics.validate()?;
    if !(1..=MAX_RAYS_PER_POSITION).contains(&rays) {
        return Err(TraceError::InvalidParam {
            key: "rays",
            value: rays.to_string(),
            allowed: format!("[1, {MAX_RAYS_PER_POSITION}]").into(),
        });
    }
    let defaults = TraceParams::default();
    let geom = SingleSphere;
    let kernel = Kernel {
        geom: &geom,
        n,
        alpha_per_m: alpha_radius,
        sigma_s_per_m: 0.0,
        phase: HenyeyGreenstein::new(0.0),
        substrate: Substrate::Transparent,
        substrate_reflectance: 0.0,
        max_events: defaults.max_events,
        roulette_threshold: defaults.roulette_weight_threshold,
    };
    let family = StreamFamily::new(seed, SPHERE_DOMAIN, 0);
    let n_chunks = rays.div_ceil(CHUNK_RAYS);
    let chunks: Vec<Result<(Moments, TraceCounters), TraceError>> = (0..n_chunks)
        .into_par_iter()
        .map(|c| {
            let mut m = Moments::default();
            let mut ctr = Counters::default();
            let mut sink = NullSink;
            let lo = c * CHUNK_RAYS;
            for i in lo..(lo + CHUNK_RAYS).min(rays) {
                let mut rng = family.stream(i);
                let rho = rng.uniform().sqrt();
                let phi = 2.0 * std::f64::consts::PI * rng.uniform();
                let o = Vec3::new(rho * libm::cos(phi), rho * libm::sin(phi), 2.0);
                let start = RayStart { origin: o, dir: Vec3::new(0.0, 0.0, -1.0), inside: None };
                let out = kernel.trace(start, &mut rng, &mut sink, &mut ctr);
                if !out.is_finite() {
                    return Err(TraceError::NonFinite { position_index: 0, ray_index: i, cause: format!("{out:?}") });
                }
                m.add(&out);
            }
            Ok((m, TraceCounters { rays: 0, segments: ctr.segments, intersection_tests: ctr.intersection_tests }))
        })
        .collect();
    let mut total = Moments::default();
    for c in chunks {
        total.merge(&c?.0);
    }
    Ok(SphereTally::from_moments(&total, rays))
}

struct NullSink;
impl Sink for NullSink {
    #[inline]
    fn deposit(&mut self, _: u32, _: Segment) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Bed, PeriodicBox};
    use crate::raytrace::testbed::simple_cubic_bed;

    fn v(a: [f64; 3]) -> Vec3 {
        Vec3::from_array(a)
    }

    #[test]
    fn opaque_particles_never_release_light_once_entered() {
        // αr = 1e6: whatever enters a particle is absorbed before it can leave.
        let bed = simple_cubic_bed(3, 3, 3, 1.0, 2.05);
        let optics = MediumOptics { n: 1.5, absorption_coeff_per_m: 1e6, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 };
        let params = TraceParams { depth_bin_m: 0.1, ..Default::default() };
        let tr = Tracer::new(&bed, &optics, &params).unwrap();
        let (mut exited, mut absorbed) = (0.0, 0.0);
        for k in 0..2000u64 {
            let x = 0.1 + 6.0 * (k as f64 * 0.618_033_988_75).fract();
            let y = 0.1 + 6.0 * (k as f64 * 0.414_213_562_37).fract();
            let r = tr.trace_ray(v([x, y, 7.0]), v([0.2, -0.1, -1.0]), k).unwrap();
            exited += r.outcome.exited_particle_weight;
            absorbed += r.outcome.absorbed;
        }
        assert!(absorbed > 100.0);
        assert!(exited < 1e-12 * absorbed, "exited {exited}");
        // Weakly absorbing particles do release light.
        let weak = MediumOptics { absorption_coeff_per_m: 0.1, ..optics };
        let tr = Tracer::new(&bed, &weak, &params).unwrap();
        let r = tr.trace_ray(v([3.075, 3.075, 7.0]), v([0.0, 0.0, -1.0]), 0).unwrap();
        assert!(r.outcome.exited_particle_weight > 0.5);
    }

    #[test]
    fn exit_point_inside_a_neighbour_is_absorbed_there_per_beer_lambert() {
        // Spheres i (centre x = 5) and j (x = 6.5) of radius 1 at z = 1, overlapping;
        // their radical plane is x = 5.75. The walk is started in the cell of i at
        // (5.8, 5, 1), a point of j's cell, moving down (parallel to the radical
        // plane, so no cell change is found): it exits sphere i at z = 0.4, a point
        // inside j (|q − c_j|² = 0.85) — the configuration rounding produces at
        // overlap rims, here with a macroscopic margin. Index-matched (n = 1), the
        // ray must cross j's material down to its surface at z = 1 − √0.51 with
        // Beer–Lambert, then reach the absorbing substrate.
        let bed = OpticalBed::union(
            Bed::new(vec![10, 20], vec![v([5.0, 5.0, 1.0]), v([6.5, 5.0, 1.0])], vec![1.0, 1.0], PeriodicBox::new(10.0, 10.0))
                .unwrap(),
        );
        let geom = GridIndex::build(&bed);
        let alpha = 0.9;
        let kernel = Kernel {
            geom: &geom,
            n: 1.0,
            alpha_per_m: alpha,
            sigma_s_per_m: 0.0,
            phase: HenyeyGreenstein::new(0.0),
            substrate: Substrate::Absorbing,
            substrate_reflectance: 0.0,
            max_events: 100,
            roulette_threshold: 0.0,
        };
        let mut sink = RaySink { deposits: Vec::new() };
        let mut ctr = Counters::default();
        let mut rng = crate::rng::stream(1, "absorb/test", 0, 0);
        let start = RayStart { origin: v([5.8, 5.0, 1.0]), dir: v([0.0, 0.0, -1.0]), inside: Some((0, v([5.0, 5.0, 1.0]))) };
        let out = kernel.trace(start, &mut rng, &mut sink, &mut ctr);
        let (l_i, l_j) = (0.6f64, 0.4 - (1.0 - 0.51f64.sqrt()));
        let a_i = 1.0 - libm::exp(-alpha * l_i);
        let a_j = libm::exp(-alpha * l_i) * (1.0 - libm::exp(-alpha * l_j));
        let left = libm::exp(-alpha * (l_i + l_j));
        assert_eq!(sink.deposits.len(), 2, "{:?}", sink.deposits);
        assert_eq!(sink.deposits[0].0, 0);
        assert!((sink.deposits[0].1 - a_i).abs() < 1e-14, "{:?}", sink.deposits);
        assert_eq!(sink.deposits[1].0, 1, "the ray skipped sphere j: {:?}", sink.deposits);
        assert!((sink.deposits[1].1 - a_j).abs() < 1e-14, "{:?} vs {a_j}", sink.deposits);
        assert!((out.absorbed - (a_i + a_j)).abs() < 1e-14);
        // No interface at the rim: the only exit from the material is j's surface.
        assert!((out.exited_particle_weight - left).abs() < 1e-14, "{out:?}");
        assert!((out.transmitted - left).abs() < 1e-14, "{out:?}");
        assert_eq!(out.reflected + out.capped + out.roulette_balance, 0.0, "{out:?}");
    }

    #[test]
    fn scattering_changes_the_path_but_keeps_the_ledger() {
        let bed = simple_cubic_bed(2, 2, 2, 1.0, 2.0);
        let params = TraceParams { depth_bin_m: 0.1, ..Default::default() };
        let clear = MediumOptics { n: 1.5, absorption_coeff_per_m: 0.05, scattering_coeff_per_m: 0.0, asymmetry_g: 0.0 };
        let cloudy = MediumOptics { scattering_coeff_per_m: 20.0, asymmetry_g: 0.3, ..clear };
        let a = Tracer::new(&bed, &clear, &params).unwrap();
        let b = Tracer::new(&bed, &cloudy, &params).unwrap();
        let off = Tracer::new(&bed, &cloudy, &TraceParams { scattering: false, ..params.clone() }).unwrap();
        let (mut ea, mut eb) = (0u64, 0u64);
        for k in 0..200 {
            let (o, down) = (v([1.3, 0.7, 5.0]), v([0.0, 0.0, -1.0]));
            let ra = a.trace_ray(o, down, k).unwrap();
            let rb = b.trace_ray(o, down, k).unwrap();
            let roff = off.trace_ray(o, down, k).unwrap();
            assert_eq!(ra, roff, "scattering off must ignore σ_s");
            ea += ra.outcome.events as u64;
            eb += rb.outcome.events as u64;
            let s = rb.outcome;
            assert!((s.absorbed + s.reflected + s.transmitted + s.capped + s.roulette_balance - 1.0).abs() < 1e-12);
        }
        // σ_s·2r = 40 scatterings per chord on average.
        assert!(eb > 10 * ea, "events {eb} vs {ea}");
    }

    #[test]
    fn elastic_contacts_transmit_freely_only_inside_the_real_hertz_disc() {
        // Two PA12-like grains (r = 27.5 µm) overlapping by the δ of a
        // softened (2 MPa) contact; the real modulus is 1.7 GPa. The bed the
        // absorb stage builds (scale (E_c/E)^{1/3}) must give the neck the
        // real Hertz radius at the contact's force, computed here
        // independently: F = (4/3) E*_c √R* δ^{3/2}, a = (3 F R*/(4 E*))^{1/3}.
        let (r, delta, nu): (f64, f64, f64) = (27.5e-6, 0.1e-6, 0.34);
        let (e_c, e) = (2.0e6, 1.7e9);
        let es = |e: f64| e / (2.0 * (1.0 - nu * nu));
        let r_eff = 0.5 * r;
        let f = 4.0 / 3.0 * es(e_c) * r_eff.sqrt() * delta.powf(1.5);
        let a_real = crate::dem::material::hertz_contact_radius_m(f, r_eff, es(e));
        let scale = crate::dem::material::real_contact_radius_from_overlap_m(1.0, 1.0, e_c, e);
        let bed = OpticalBed::new(
            Bed::new(vec![0, 1], vec![v([1e-4, 1e-4, 5e-5]), v([1e-4, 1e-4, 5e-5 + 2.0 * r - delta])], vec![r, r], PeriodicBox::new(2e-4, 2e-4))
                .unwrap(),
            Some(scale),
        );
        let g = GridIndex::build(&bed);
        let nb = g.neighbours(0)[0];
        assert!((nb.neck_radius2_m2.sqrt() / a_real - 1.0).abs() < 1e-9, "{} vs {a_real}", nb.neck_radius2_m2.sqrt());
        // ≈ 9.5 times narrower than the softened contact √(R* δ) (90 in area).
        let a_soft = (r_eff * delta).sqrt();
        assert!((a_soft / a_real - (e / e_c).powf(1.0 / 3.0)).abs() < 1e-6);
        // The union (no scale) keeps the whole intersection circle.
        let union = GridIndex::build(&OpticalBed { contact_radius_scale: None, ..bed.clone() });
        assert_eq!(union.neighbours(0)[0].neck_radius2_m2, f64::INFINITY);
        // Rays along the axis: inside the disc every ray passes without an
        // interface; just outside it the gap passes (1 − R)/(1 + R) with the
        // normal-incidence R = ((n − 1)/(n + 1))².
        let n: f64 = 1.53;
        let plane_z = 0.5 * (2.0 * r - delta);
        let mut rng = crate::rng::stream(1, "test", 0, 0);
        for (rho, expect) in [(0.99 * a_real, 1.0), (1.01 * a_real, { let r0 = ((n - 1.0) / (n + 1.0)).powi(2); (1.0 - r0) / (1.0 + r0) })] {
            let rays = 20_000;
            let mut passed = 0;
            for _ in 0..rays {
                let mut d = Vec3::Z;
                if gap_passes(n, v([rho, 0.0, plane_z]), nb, &mut d, &mut rng) {
                    assert_eq!(d, Vec3::Z);
                    passed += 1;
                } else {
                    assert!((d.z + 1.0).abs() < 1e-15, "reflected back: {d:?}");
                }
            }
            let frac = passed as f64 / rays as f64;
            let sigma = (expect * (1.0 - expect) / rays as f64).sqrt();
            assert!((frac - expect).abs() <= 4.0 * sigma + 1e-12, "ρ/a = {}: {frac} vs {expect}", rho / a_real);
        }
        // Beyond the critical angle nothing passes the gap.
        let c = 1.0 / n;
        let mut d = v([(1.0 - 0.9 * c * c).sqrt(), 0.0, 0.9f64.sqrt() * c]);
        assert!(!gap_passes(n, v([2.0 * a_real, 0.0, plane_z]), nb, &mut d, &mut rng) && d.z < 0.0);
    }
}
