//! The DEM integrator: particle state (one array per quantity), a Verlet
//! neighbour list over a cell grid periodic in x and y, contact forces in
//! parallel, and velocity-Verlet with rotation.
//!
//! Determinism: a pair's force is computed once (half list, `i < j`) into a
//! per-pair slot; each particle then sums its slots in a fixed order (the pairs
//! where it is `j`, by increasing `i`, then its own pairs by increasing `j`),
//! then the wall, then the external forces. No sum depends on how work is split among
//! threads, so results are bit-identical for any rayon thread count.
//!
//! The integrator is a core apart from any scenario: the contact laws
//! ([`ContactModel`]), the external body forces (`F`,
//! [`super::external::ExternalForce`]: gravity, gas drag) and the wall (`W`,
//! [`super::external::WallBoundary`]: the floor) are type parameters; the
//! `pack` deposition is gravity over the floor.

use rayon::prelude::*;

use super::DemError;
use super::contact::{CohesionLaw, ContactFrame, NormalLaw, RollingLaw, TangentialLaw, TangentialSpring, sphere_sphere_intersection_area_m2};
use super::external::{BodyParticle, ExternalForce, NoExternalForce, NoWall, WallBoundary, WallParticle};
use super::vec3::Vec3;
use crate::geometry::{AxisNeighbours, CellGrid, CellList, PeriodicBox, min_image_coord as min_image, wrap_coord as wrap};

/// Particles per work unit; fixes the pair-storage layout, not any result.
const CHUNK: usize = 256;

/// Cell budget of the neighbour grid, over all three axes: at most
/// `GRID_CELLS_PER_PARTICLE · n + GRID_CELLS_BASE` cells. A bed whose grid
/// needs more spans far more height than its solid volume can fill: some
/// particle has escaped.
const GRID_CELLS_PER_PARTICLE: usize = 64;
/// See [`GRID_CELLS_PER_PARTICLE`].
const GRID_CELLS_BASE: usize = 1_000_000;
/// The horizontal (x, y) cells may use at most this fraction of the cell
/// budget, so that a settling bed always fits in the rest (dimensionless).
const GRID_IN_PLANE_SHARE: usize = 16;

/// Largest number of horizontal grid cells for `particle_count` particles.
pub fn max_in_plane_grid_cells(particle_count: usize) -> usize {
    (GRID_CELLS_PER_PARTICLE * particle_count + GRID_CELLS_BASE) / GRID_IN_PLANE_SHARE
}

/// Checks that a `box_x_m × box_y_m` box cut into cells of `cell_m` (the
/// neighbour cut-off d_max + skin) fits the horizontal cell budget of
/// `particle_count` particles; the error names `{prefix}box_x_m/box_y_m`.
pub fn check_box_for_grid(prefix: &str, box_x_m: f64, box_y_m: f64, cell_m: f64, particle_count: usize) -> Result<(), DemError> {
    let limit = max_in_plane_grid_cells(particle_count);
    let cells = ((box_x_m / cell_m) as usize).max(1).saturating_mul(((box_y_m / cell_m) as usize).max(1));
    if cells <= limit {
        return Ok(());
    }
    Err(DemError::InvalidParameter {
        key: format!("{prefix}box_x_m/box_y_m"),
        value: format!("{box_x_m} x {box_y_m}"),
        allowed: format!(
            "floor(box_x_m / c) floor(box_y_m / c) <= {limit} cells of c = d_max + skin = {cell_m:e} m for {particle_count} particles \
             (a square box <= {:e} m): the bed would be too sparse",
            ((limit as f64).sqrt().floor() + 1.0) * cell_m
        ),
    })
}

/// The four contact laws of a simulation, monomorphised in the kernels.
#[derive(Clone, Copy, Debug)]
pub struct ContactModel<N, T, R, C> {
    pub normal: N,
    pub tangential: T,
    pub rolling: R,
    pub cohesion: C,
}

/// Initial state of one particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleInit {
    /// Radius (m).
    pub radius_m: f64,
    /// Centre position (m); x and y are wrapped into the periodic box.
    pub position_m: [f64; 3],
    /// Velocity (m/s).
    pub velocity_m_per_s: [f64; 3],
    /// Angular velocity (rad/s).
    pub angular_velocity_rad_per_s: [f64; 3],
}

/// State of one particle, as reported by [`Simulation::state_by_id`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleState {
    /// Identity (index in the initial particle list).
    pub id: u32,
    /// Radius (m).
    pub radius_m: f64,
    /// Centre (m).
    pub position_m: [f64; 3],
    /// Velocity (m/s).
    pub velocity_m_per_s: [f64; 3],
    /// Angular velocity (rad/s).
    pub angular_velocity_rad_per_s: [f64; 3],
}

/// Domain and numerics of a [`Simulation`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SystemConfig {
    /// Periodic box length along x (m).
    pub box_x_m: f64,
    /// Periodic box length along y (m).
    pub box_y_m: f64,
    /// Solid density of the grains (kg/m³).
    pub density_kg_per_m3: f64,
    /// Integration time step (s).
    pub time_step_s: f64,
    /// Verlet skin (m): pairs closer than r_i + r_j + skin are listed; the list
    /// is rebuilt once some particle has moved by half the skin.
    pub skin_m: f64,
    /// A particle faster than this (m/s) is reported as a blow-up.
    pub blowup_speed_m_per_s: f64,
    /// An overlap larger than this fraction of the smaller radius is reported
    /// as a blow-up (dimensionless).
    pub blowup_overlap_fraction: f64,
}

/// One contact of the current state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// First particle (slot, see [`Simulation::ids`]).
    pub i: u32,
    /// Partner particle (slot), or `None` for the wall.
    pub j: Option<u32>,
    /// Overlap δ > 0 (m).
    pub overlap_m: f64,
}

/// The complete state of a [`Simulation`] ([`Simulation::checkpoint`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SystemCheckpoint {
    /// Steps taken.
    pub step_count: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Neighbour-list builds so far.
    pub neighbour_rebuilds: u64,
    /// Every per-particle column, in slot (memory) order.
    pub particles: ParticleColumns,
    /// Positions at the last neighbour-list build (m), in slot order.
    pub reference_position_m: Vec<Vec3>,
    /// The spring histories of the listed pairs whose springs are not all
    /// +0.0, in list order.
    pub pairs: Vec<PairSpring>,
}

/// The spring history of one listed pair, by slot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairSpring {
    /// The owner i (the lower slot).
    pub owner_slot: u32,
    /// The partner j > i.
    pub partner_slot: u32,
    /// Tangential spring, oriented from the owner.
    pub spring: TangentialSpring,
    /// Rolling spring torque (N m), oriented from the owner.
    pub roll_n_m: Vec3,
}

/// Pair storage of the particles `first..end` (their pairs with larger partners).
#[derive(Default)]
struct PairChunk {
    first: usize,
    end: usize,
    /// Index of this chunk's first pair in [`NeighbourList::loads`].
    offset: usize,
    start: Vec<u32>,
    partner: Vec<u32>,
    spring: Vec<TangentialSpring>,
    /// Rolling spring torque of each pair (N m), oriented from the owner.
    roll_n_m: Vec<Vec3>,
    /// First blow-up found in this chunk during the last kernel.
    error: Option<(u32, String)>,
}

/// What the last kernel computed for one listed pair; one record, so that the
/// kernel stores and the per-particle sums read one place per pair.
#[derive(Clone, Copy, Debug, Default)]
struct PairLoad {
    /// Force on the owner i (N); −force on the partner.
    force_n: Vec3,
    /// Torque on the owner i (N m).
    torque_i_n_m: Vec3,
    /// Torque on the partner j (N m).
    torque_j_n_m: Vec3,
}


/// Spring histories of the contacts, keyed by the id pair `(lo << 32) | hi`
/// and oriented from the lower id; sorted by key (keys are unique). Carries
/// histories over a rebuild, which renumbers the particles. One array of
/// entries sorted in place, so a rebuild holds one copy of it.
#[derive(Default)]
struct HistoryStore {
    entries: Vec<HistoryEntry>,
}

/// One stored contact history: (id-pair key, tangential spring, rolling
/// spring torque (N m)), oriented from the lower id.
type HistoryEntry = (u64, TangentialSpring, Vec3);

/// Heap bytes held by a [`Simulation`] by part ([`Simulation::memory`]):
/// allocated capacities, not only the entries in use.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SystemMemory {
    /// Particles.
    pub particle_count: usize,
    /// Per-particle state: every column of [`ParticleColumns`]
    /// ([`ParticleColumns::BYTES_PER_PARTICLE`] each), the Verlet
    /// reference positions and the kick factors (bytes).
    pub particle_state_bytes: usize,
    /// Neighbour structure: the Verlet list (offsets, partners), the per-pair
    /// force and torque slots, the reverse pair index and the cell list (bytes).
    pub neighbour_bytes: usize,
    /// Contact history: the tangential and rolling springs of the listed
    /// pairs and the store that carries them over a rebuild (bytes).
    pub contact_history_bytes: usize,
    /// Listed pairs (Verlet list, half: i < j).
    pub listed_pairs: usize,
}

/// Scratch: neighbour lists, cell grid, reverse pair index. Never persisted.
#[derive(Default)]
struct NeighbourList {
    chunks: Vec<PairChunk>,
    /// The force and torques of every listed pair, chunk after chunk (chunk
    /// `c`'s pairs from `chunks[c].offset`).
    loads: Vec<PairLoad>,
    /// Pairs where a particle is the partner `j`: their indices in `loads`.
    rev_start: Vec<u32>,
    rev: Vec<u32>,
    /// Per slot, the kick factors `(½Δt / m, ½Δt / I)` (s/kg, s/(kg m²)):
    /// the same quotients the kicks would form every step, formed once per
    /// change of the masses or of the slot order.
    kick_factors: Vec<[f64; 2]>,
    reference_position: Vec<Vec3>,
    /// Cell grid of the last rebuild.
    grid: CellGrid,
    /// The particles binned in `grid` at the last rebuild; its entries are
    /// the spatial sort (old slots in cell order), and after the renumbering
    /// cell `c` holds the slots `start[c]..start[c + 1]`.
    cells: CellList,
    history: HistoryStore,
    rebuilds: u64,
}

/// Declares the per-particle columns of a [`Simulation`] and their joint
/// reordering: `permute` moves every declared column, so a new per-particle
/// quantity joins the spatial sort by its one line here.
macro_rules! particle_columns {
    ($( $(#[$m:meta])* $name:ident : $ty:ty ),* $(,)?) => {
        /// Per-particle state of a [`Simulation`], indexed by slot. Public
        /// as a [`SystemCheckpoint`] carries it whole.
        #[derive(Clone, Debug, Default, PartialEq)]
        pub struct ParticleColumns {
            $( $(#[$m])* pub $name: Vec<$ty>, )*
        }
        impl ParticleColumns {
            /// Bytes of one particle's entries in every column.
            pub const BYTES_PER_PARTICLE: usize = 0 $( + std::mem::size_of::<$ty>() )*;
            /// New slot `k` takes old slot `order[k]`, in every column.
            fn permute(&mut self, order: &[u32]) {
                $( permute_column(&mut self.$name, order); )*
            }
            /// Heap bytes of the columns (their capacities).
            fn heap_bytes(&self) -> usize {
                0 $( + self.$name.capacity() * std::mem::size_of::<$ty>() )*
            }
            /// Whether every column has `n` entries.
            fn all_of_len(&self, n: usize) -> bool {
                true $( && self.$name.len() == n )*
            }
        }
    };
}

particle_columns! {
    /// Centre (m), x and y wrapped into the box.
    position_m: Vec3,
    /// Velocity (m/s).
    velocity_m_per_s: Vec3,
    /// Angular velocity (rad/s).
    angular_velocity_rad_per_s: Vec3,
    /// Force of the last evaluation (N).
    force_n: Vec3,
    /// Torque of the last evaluation (N m).
    torque_n_m: Vec3,
    /// Radius (m).
    radius_m: f64,
    /// Mass (kg).
    mass_kg: f64,
    /// Moment of inertia (kg m²).
    inertia_kg_m2: f64,
    /// Tangential spring of the wall contact.
    wall_spring: TangentialSpring,
    /// Rolling spring torque of the wall contact (N m).
    wall_roll_n_m: Vec3,
    /// Identity of each slot; the slots are renumbered (spatially sorted) at
    /// every neighbour-list build.
    id: u32,
}

/// A DEM system of spheres periodic in x and y, with the contact laws of
/// `model`, the external body forces `F` ([`ExternalForce`], none by
/// default) and the wall `W` ([`WallBoundary`], none by default).
pub struct Simulation<N, T, R, C, F = NoExternalForce, W = NoWall> {
    model: ContactModel<N, T, R, C>,
    /// The external body forces on each particle (gravity, gas drag).
    external: F,
    /// The wall bounding the domain (the floor).
    wall: W,
    config: SystemConfig,
    /// Per-particle state, one column per quantity, reordered together.
    particles: ParticleColumns,
    time_s: f64,
    steps: u64,
    list: NeighbourList,
}


/// Read-only view of the state shared by the kernels.
struct Shared<'a> {
    position_m: &'a [Vec3],
    velocity_m_per_s: &'a [Vec3],
    angular_velocity_rad_per_s: &'a [Vec3],
    radius_m: &'a [f64],
    mass_kg: &'a [f64],
    /// Identity of each slot.
    id: &'a [u32],
    box_x_m: f64,
    box_y_m: f64,
    time_step_s: f64,
    blowup_overlap_fraction: f64,
}

impl<N: NormalLaw, T: TangentialLaw, R: RollingLaw, C: CohesionLaw> Simulation<N, T, R, C> {
    /// A system of `particles` (state at time 0) with contacts only: no
    /// external force, no wall; computes the initial forces.
    pub fn new(model: ContactModel<N, T, R, C>, config: SystemConfig, particles: &[ParticleInit]) -> Result<Self, DemError> {
        Self::with_components(model, NoExternalForce, NoWall, config, particles)
    }
}

impl<N: NormalLaw, T: TangentialLaw, R: RollingLaw, C: CohesionLaw, F: ExternalForce, W: WallBoundary> Simulation<N, T, R, C, F, W> {
    /// A system of `particles` (state at time 0) under the external forces
    /// `external` and bounded by `wall`; computes the initial forces.
    pub fn with_components(model: ContactModel<N, T, R, C>, external: F, wall: W, config: SystemConfig, particles: &[ParticleInit]) -> Result<Self, DemError> {
        let n = particles.len();
        if n == 0 || n > u32::MAX as usize / 2 {
            return Err(DemError::InvalidParameter { key: "particle_count".into(), value: n.to_string(), allowed: "in [1, 2^31)".into() });
        }
        let r_max = particles.iter().map(|p| p.radius_m).fold(0.0, f64::max);
        for (key, v, ok) in [
            ("box_x_m", config.box_x_m, config.box_x_m > 2.0 * (2.0 * r_max + config.skin_m)),
            ("box_y_m", config.box_y_m, config.box_y_m > 2.0 * (2.0 * r_max + config.skin_m)),
        ] {
            if !(v.is_finite() && ok) {
                return Err(DemError::InvalidParameter {
                    key: key.into(),
                    value: v.to_string(),
                    allowed: format!("> 2 (d_max + skin) = {:e} m", 2.0 * (2.0 * r_max + config.skin_m)),
                });
            }
        }
        check_box_for_grid("", config.box_x_m, config.box_y_m, 2.0 * r_max + config.skin_m, n)?;
        if !(config.time_step_s > 0.0 && config.skin_m > 0.0 && config.density_kg_per_m3 > 0.0) {
            return Err(DemError::InvalidParameter {
                key: "time_step_s/skin_m/density_kg_per_m3".into(),
                value: format!("{}/{}/{}", config.time_step_s, config.skin_m, config.density_kg_per_m3),
                allowed: "all > 0".into(),
            });
        }
        let mut position = Vec::with_capacity(n);
        for (i, p) in particles.iter().enumerate() {
            let x = Vec3::from_array(p.position_m);
            if !(p.radius_m > 0.0) || !x.is_finite() {
                return Err(DemError::InvalidParameter {
                    key: format!("particle[{i}]"),
                    value: format!("{p:?}"),
                    allowed: "radius > 0, finite position".into(),
                });
            }
            position.push(Vec3::new(wrap(x.x, config.box_x_m), wrap(x.y, config.box_y_m), x.z));
        }
        let radius: Vec<f64> = particles.iter().map(|p| p.radius_m).collect();
        let mass: Vec<f64> = radius.iter().map(|r| config.density_kg_per_m3 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r).collect();
        let inertia = mass.iter().zip(&radius).map(|(m, r)| 0.4 * m * r * r).collect();
        let mut sim = Self {
            model,
            external,
            wall,
            config,
            particles: ParticleColumns {
            position_m: position,
            velocity_m_per_s: particles.iter().map(|p| Vec3::from_array(p.velocity_m_per_s)).collect(),
            angular_velocity_rad_per_s: particles.iter().map(|p| Vec3::from_array(p.angular_velocity_rad_per_s)).collect(),
            force_n: vec![Vec3::ZERO; n],
            torque_n_m: vec![Vec3::ZERO; n],
            radius_m: radius,
            mass_kg: mass,
            inertia_kg_m2: inertia,
            wall_spring: vec![TangentialSpring::default(); n],
            wall_roll_n_m: vec![Vec3::ZERO; n],
            id: (0..n as u32).collect(),
            },
            time_s: 0.0,
            steps: 0,
            list: NeighbourList::default(),
        };
        sim.list.chunks = (0..n.div_ceil(CHUNK))
            .map(|c| PairChunk { first: c * CHUNK, end: ((c + 1) * CHUNK).min(n), ..Default::default() })
            .collect();
        sim.rebuild()?;
        sim.compute_forces_and_kick(false)?;
        Ok(sim)
    }

    /// A new system of `particles` (state at time 0) with this system's
    /// laws, components and configuration, as [`Simulation::with_components`]
    /// builds it (for example after a failed [`Simulation::restore`]).
    pub fn restart(self, particles: &[ParticleInit]) -> Result<Self, DemError> {
        Self::with_components(self.model, self.external, self.wall, self.config, particles)
    }

    /// Advances by one time step.
    pub fn step(&mut self) -> Result<(), DemError> {
        let dt = self.config.time_step_s;
        let (lx, ly) = (self.config.box_x_m, self.config.box_y_m);
        let reference = &self.list.reference_position;
        let kick_factors = &self.list.kick_factors;
        // Kick (½Δt) and drift (Δt); track the largest displacement since the last rebuild.
        let max_disp2 = (
            self.particles.position_m.par_chunks_mut(CHUNK),
            self.particles.velocity_m_per_s.par_chunks_mut(CHUNK),
            self.particles.angular_velocity_rad_per_s.par_chunks_mut(CHUNK),
            self.particles.force_n.par_chunks(CHUNK),
            self.particles.torque_n_m.par_chunks(CHUNK),
        )
            .into_par_iter()
            .enumerate()
            .map(|(c, (x, v, w, f, t))| {
                let base = c * CHUNK;
                let (reference, kick_factors) = (&reference[base..base + x.len()], &kick_factors[base..base + x.len()]);
                let mut m2 = 0.0f64;
                for k in 0..x.len() {
                    // (½Δt / m, ½Δt / I) of this step's half: the quotients of `half`.
                    let [km, ki] = kick_factors[k];
                    v[k] += f[k] * km;
                    w[k] += t[k] * ki;
                    let mut p = x[k] + v[k] * dt;
                    p.x = wrap(p.x, lx);
                    p.y = wrap(p.y, ly);
                    x[k] = p;
                    let mut d = p - reference[k];
                    d.x = min_image(d.x, lx);
                    d.y = min_image(d.y, ly);
                    // f64::max would drop a NaN: map it to +∞ explicitly.
                    let d2 = d.norm2();
                    m2 = if d2.is_nan() { f64::INFINITY } else { m2.max(d2) };
                }
                m2
            })
            .reduce(|| 0.0, f64::max);
        self.time_s = (self.steps + 1) as f64 * dt;
        let half_skin = 0.5 * self.config.skin_m;
        // A non-finite position gives an infinite displacement: the rebuild
        // reports the particle.
        if max_disp2 > half_skin * half_skin {
            self.rebuild()?;
        }
        self.compute_forces_and_kick(true)?;
        self.steps += 1;
        Ok(())
    }

    /// Advances by `steps` time steps. The loop runs on a rayon worker thread
    /// of the current pool, so that the per-step parallel regions are not
    /// injected from outside the pool (which costs a thread wake-up each).
    pub fn run(&mut self, steps: u64) -> Result<(), DemError> {
        rayon::scope(|_| {
            for _ in 0..steps {
                self.step()?;
            }
            Ok(())
        })
    }

    fn blowup(&self, particle: usize, cause: String) -> DemError {
        DemError::BlowUp { particle_id: self.particles.id.get(particle).copied().unwrap_or(particle as u32), time_s: self.time_s, cause }
    }

    /// Builds the cell grid of the current positions and bins the particles
    /// in it (`list.cells`); a particle far from the bed is a blow-up.
    fn bin(&mut self) -> Result<(), DemError> {
        let n = self.particles.position_m.len();
        if let Some(i) = self.particles.position_m.iter().position(|p| !p.is_finite()) {
            return Err(self.blowup(i, format!("non-finite position {:?}", self.particles.position_m[i])));
        }
        let r_max = self.particles.radius_m.iter().copied().fold(0.0, f64::max);
        let cut = 2.0 * r_max + self.config.skin_m;
        let (lx, ly) = (self.config.box_x_m, self.config.box_y_m);
        let z0 = self.particles.position_m.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let z1 = self.particles.position_m.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let grid = CellGrid::new(PeriodicBox::new(lx, ly), z0, z1, cut);
        let [nx, ny, nz] = grid.n;
        // The horizontal cells fit their share of the budget (checked in
        // `new`), so only a particle far away from the bed overflows it.
        if (nx * ny).saturating_mul(nz) > GRID_CELLS_PER_PARTICLE * n + GRID_CELLS_BASE {
            let i = self.particles.position_m.iter().position(|p| p.z == z1).unwrap_or(0);
            return Err(self.blowup(i, format!("escaped: z = {z1:e} m, the bed spans {:e} m = {nz} cells of {cut:e} m", z1 - z0)));
        }
        self.list.grid = grid;
        self.list.cells.rebuild(&grid, &self.particles.position_m);
        Ok(())
    }

    /// Rebuilds the cell grid and the Verlet list, carrying spring histories over.
    fn rebuild(&mut self) -> Result<(), DemError> {
        self.bin()?;
        // Save the histories of the current contacts under their id pairs.
        self.save_histories();
        // Spatial sort: renumber the slots in cell order (increasing old slot
        // within a cell), so that neighbours sit close in memory.
        {
            let list = &mut self.list;
            self.particles.permute(&list.cells.entries);
        }
        self.refresh_kick_factors();
        self.build_pairs()
    }

    /// Recomputes [`NeighbourList::kick_factors`] from the masses and moments
    /// of inertia of the current slots: `½Δt / m`, `½Δt / I`, with ½Δt
    /// formed as the step forms it.
    fn refresh_kick_factors(&mut self) {
        let half = 0.5 * self.config.time_step_s;
        let f = &mut self.list.kick_factors;
        f.clear();
        f.extend(self.particles.mass_kg.iter().zip(&self.particles.inertia_kg_m2).map(|(m, i)| [half / m, half / i]));
    }

    /// Lists the pairs of the binned particles (slots in cell order), their
    /// spring histories looked up by id pair, the reverse index, and takes
    /// the current positions as the reference of the skin test. More listed
    /// pairs than a `u32` counts are an error.
    fn build_pairs(&mut self) -> Result<(), DemError> {
        let n = self.particles.position_m.len();
        let (lx, ly) = (self.config.box_x_m, self.config.box_y_m);
        let grid = &self.list.grid;
        let start = &self.list.cells.start;
        let history = &self.list.history;
        let (position, radius, id) = (&self.particles.position_m, &self.particles.radius_m, &self.particles.id);
        let skin = self.config.skin_m;
        self.list.chunks.par_iter_mut().for_each(|ch| {
            ch.start.clear();
            ch.partner.clear();
            ch.spring.clear();
            ch.roll_n_m.clear();
            ch.start.push(0);
            for i in ch.first..ch.end {
                let p = position[i];
                let ri = radius[i];
                let begin = ch.partner.len();
                let [cx, cy, cz] = grid.coords(p);
                let xs = AxisNeighbours::periodic(cx, grid.n[0]);
                let ys = AxisNeighbours::periodic(cy, grid.n[1]);
                let z_lo = cz.saturating_sub(1);
                let z_hi = (cz + 1).min(grid.n[2] - 1);
                for zc in z_lo..=z_hi {
                    for &yc in ys.as_slice() {
                        for &xc in xs.as_slice() {
                            let c = (zc * grid.n[1] + yc) * grid.n[0] + xc;
                            // Slots are in cell order: only partners j > i.
                            for j in (start[c] as usize).max(i + 1)..start[c + 1] as usize {
                                let mut d = p - position[j];
                                d.x = min_image(d.x, lx);
                                d.y = min_image(d.y, ly);
                                let reach = ri + radius[j] + skin;
                                if d.norm2() < reach * reach {
                                    ch.partner.push(j as u32);
                                }
                            }
                        }
                    }
                }
                ch.partner[begin..].sort_unstable();
                ch.start.push(ch.partner.len() as u32);
            }
            // The per-pair arrays at their exact length (no growth slack:
            // they hold most of the memory).
            let m = ch.partner.len();
            ch.spring.reserve_exact(m);
            ch.roll_n_m.reserve_exact(m);
            // Carry the histories of continuing contacts over.
            for i in ch.first..ch.end {
                let li = i - ch.first;
                for k in ch.start[li] as usize..ch.start[li + 1] as usize {
                    let (spring, roll) = history.lookup(id[i], id[ch.partner[k] as usize]);
                    ch.spring.push(spring);
                    ch.roll_n_m.push(roll);
                }
            }
        });
        let list = &mut self.list;
        let mut total = 0usize;
        for ch in &mut list.chunks {
            ch.offset = total;
            total += ch.partner.len();
        }
        if total > u32::MAX as usize {
            return Err(DemError::InvalidParameter {
                key: "particle_count".into(),
                value: n.to_string(),
                allowed: format!("at most {} listed pairs (the neighbour list holds {total})", u32::MAX),
            });
        }
        list.loads.clear();
        list.loads.reserve_exact(total);
        list.loads.resize(total, PairLoad::default());
        // Reverse index: for each particle, the pairs where it is the partner,
        // in increasing order of the owner i.
        list.rev_start.clear();
        list.rev_start.resize(n + 1, 0);
        for ch in &list.chunks {
            for &j in &ch.partner {
                list.rev_start[j as usize + 1] += 1;
            }
        }
        for i in 0..n {
            list.rev_start[i + 1] += list.rev_start[i];
        }
        list.rev.clear();
        list.rev.reserve_exact(list.rev_start[n] as usize);
        list.rev.resize(list.rev_start[n] as usize, 0);
        let mut fill: Vec<u32> = list.rev_start[..n].to_vec();
        for ch in &list.chunks {
            for (k, &j) in ch.partner.iter().enumerate() {
                let j = j as usize;
                list.rev[fill[j] as usize] = (ch.offset + k) as u32;
                fill[j] += 1;
            }
        }
        list.reference_position.clear();
        list.reference_position.extend_from_slice(&self.particles.position_m);
        list.rebuilds += 1;
        Ok(())
    }

    /// Stores the non-zero spring histories of the listed pairs by id pair.
    fn save_histories(&mut self) {
        let entries = &mut self.list.history.entries;
        entries.clear();
        for ch in &self.list.chunks {
            for i in ch.first..ch.end {
                let li = i - ch.first;
                for s in ch.start.get(li).map_or(0, |&v| v as usize)..ch.start.get(li + 1).map_or(0, |&v| v as usize) {
                    if ch.spring[s] == TangentialSpring::default() && ch.roll_n_m[s] == Vec3::ZERO {
                        continue;
                    }
                    let (a, b) = (self.particles.id[i], self.particles.id[ch.partner[s] as usize]);
                    let (lo, hi, sign) = if a < b { (a, b, 1.0) } else { (b, a, -1.0) };
                    entries.push((((lo as u64) << 32) | hi as u64, ch.spring[s].oriented(sign), ch.roll_n_m[s] * sign));
                }
            }
        }
        // Keys are unique: the sorted order is a pure function of the pairs.
        entries.sort_unstable_by_key(|e| e.0);
    }

    /// Computes all forces at the current positions (velocities at the half
    /// step), then kicks velocities by ½Δt, or by 0 (`kick` false, the
    /// initial forces: v += F·0).
    fn compute_forces_and_kick(&mut self, kick: bool) -> Result<(), DemError> {
        let shared = Shared {
            position_m: &self.particles.position_m,
            velocity_m_per_s: &self.particles.velocity_m_per_s,
            angular_velocity_rad_per_s: &self.particles.angular_velocity_rad_per_s,
            radius_m: &self.particles.radius_m,
            mass_kg: &self.particles.mass_kg,
            id: &self.particles.id,
            box_x_m: self.config.box_x_m,
            box_y_m: self.config.box_y_m,
            time_step_s: self.config.time_step_s,
            blowup_overlap_fraction: self.config.blowup_overlap_fraction,
        };
        let model = &self.model;
        let (external, wall) = (&self.external, &self.wall);
        {
            // Each chunk's pairs' slice of `loads`.
            let list = &mut self.list;
            let mut rest: &mut [PairLoad] = &mut list.loads;
            let mut parts: Vec<&mut [PairLoad]> = Vec::with_capacity(list.chunks.len());
            for ch in &list.chunks {
                let (own, tail) = std::mem::take(&mut rest).split_at_mut(ch.partner.len());
                parts.push(own);
                rest = tail;
            }
            list.chunks.par_iter_mut().zip(parts).for_each(|(ch, loads)| pair_kernel(ch, loads, &shared, model));
        }
        if let Some((i, cause)) = self.list.chunks.iter().find_map(|c| c.error.clone()) {
            return Err(self.blowup(i as usize, cause));
        }
        let list = &self.list;
        let (position, radius, mass) = (&self.particles.position_m, &self.particles.radius_m, &self.particles.mass_kg);
        let cfg = &self.config;
        let first_error = (
            self.particles.velocity_m_per_s.par_chunks_mut(CHUNK),
            self.particles.angular_velocity_rad_per_s.par_chunks_mut(CHUNK),
            self.particles.force_n.par_chunks_mut(CHUNK),
            self.particles.torque_n_m.par_chunks_mut(CHUNK),
            self.particles.wall_spring.par_chunks_mut(CHUNK),
            self.particles.wall_roll_n_m.par_chunks_mut(CHUNK),
        )
            .into_par_iter()
            .enumerate()
            .map(|(c, (v, w, f, t, ws, wr))| {
                let own = &list.chunks[c];
                let own_loads = &list.loads[own.offset..own.offset + own.partner.len()];
                for k in 0..v.len() {
                    let i = c * CHUNK + k;
                    let mut fi = Vec3::ZERO;
                    let mut ti = Vec3::ZERO;
                    for &e in &list.rev[list.rev_start[i] as usize..list.rev_start[i + 1] as usize] {
                        let l = &list.loads[e as usize];
                        fi -= l.force_n;
                        ti += l.torque_j_n_m;
                    }
                    for l in &own_loads[own.start[k] as usize..own.start[k + 1] as usize] {
                        fi += l.force_n;
                        ti += l.torque_i_n_m;
                    }
                    let (p, r) = (position[i], radius[i]);
                    if W::ACTIVE {
                        let overlap = wall.overlap_m(p, r);
                        if overlap > 0.0 {
                            if overlap > cfg.blowup_overlap_fraction * r {
                                return Some((i, format!("overlap {:.3} of the radius with the floor", overlap / r)));
                            }
                            let particle = WallParticle {
                                position_m: p,
                                radius_m: r,
                                mass_kg: mass[i],
                                velocity_m_per_s: v[k],
                                angular_velocity_rad_per_s: w[k],
                                time_step_s: cfg.time_step_s,
                            };
                            let (fw, tw) = wall.contact(model, &particle, &mut ws[k], &mut wr[k]);
                            fi += fw;
                            ti += tw;
                        } else {
                            ws[k] = TangentialSpring::default();
                            wr[k] = Vec3::ZERO;
                        }
                    }
                    if F::ACTIVE {
                        // At the half-step velocity, as the contact dashpots.
                        external.add_force(&BodyParticle { position_m: p, velocity_m_per_s: v[k], radius_m: r, mass_kg: mass[i] }, &mut fi);
                    }
                    f[k] = fi;
                    t[k] = ti;
                    let [km, ki] = if kick { list.kick_factors[i] } else { [0.0, 0.0] };
                    v[k] += fi * km;
                    w[k] += ti * ki;
                    let s2 = v[k].norm2();
                    if !(s2 <= cfg.blowup_speed_m_per_s * cfg.blowup_speed_m_per_s) || !w[k].is_finite() {
                        return Some((i, format!("speed {:e} m/s above the blow-up limit (or non-finite), angular velocity {:?}", s2.sqrt(), w[k])));
                    }
                }
                None
            })
            .find_first(|e| e.is_some())
            .flatten();
        if let Some((i, cause)) = first_error {
            return Err(self.blowup(i, cause));
        }
        Ok(())
    }

    /// The complete integrator state, for a bit-identical resume
    /// ([`Simulation::restore`]): every particle column in the current memory
    /// (slot) order, the reference positions of the Verlet skin test (which
    /// fix the pair list and the rebuild schedule), the spring histories of
    /// the listed pairs, the step count, the time and the rebuild count. The
    /// neighbour list, cell grid and pair forces are scratch, rebuilt.
    pub fn checkpoint(&self) -> SystemCheckpoint {
        let mut pairs = Vec::new();
        for ch in &self.list.chunks {
            for i in ch.first..ch.end {
                let li = i - ch.first;
                for k in ch.start[li] as usize..ch.start[li + 1] as usize {
                    let (spring, roll) = (ch.spring[k], ch.roll_n_m[k]);
                    // Bit patterns, so a −0.0 is kept; a pair left out is +0.0.
                    let zero = [spring.slip_m.x, spring.slip_m.y, spring.slip_m.z, spring.twist_rad, roll.x, roll.y, roll.z]
                        .iter()
                        .all(|v| v.to_bits() == 0);
                    if !zero {
                        pairs.push(PairSpring { owner_slot: i as u32, partner_slot: ch.partner[k], spring, roll_n_m: roll });
                    }
                }
            }
        }
        SystemCheckpoint {
            step_count: self.steps,
            time_s: self.time_s,
            neighbour_rebuilds: self.list.rebuilds,
            particles: self.particles.clone(),
            reference_position_m: self.list.reference_position.clone(),
            pairs,
        }
    }

    /// Replaces the state by `c`, a [`Simulation::checkpoint`] of a system
    /// with the same particles, model and configuration; the next steps are
    /// then bit-identical to those of the system that was checkpointed. The
    /// pair list is rebuilt at the reference positions in the saved slot
    /// order, which is the cell order of those positions (the spatial sort of
    /// the last rebuild), so the pairs, their order and hence every sum come
    /// out as before. A checkpoint that does not fit this system is an error
    /// (and leaves the system unusable: build a new one).
    pub fn restore(&mut self, c: &SystemCheckpoint) -> Result<(), DemError> {
        let n = self.particles.id.len();
        let bad = |what: String| DemError::InvalidParameter { key: "checkpoint".into(), value: what, allowed: "the state of this system".into() };
        if !c.particles.all_of_len(n) || c.reference_position_m.len() != n {
            return Err(bad(format!("particle columns not all of length {n}")));
        }
        // Same particles: the radius of each id is this system's.
        let mut radius_by_id = vec![f64::NAN; n];
        for (&id, &r) in self.particles.id.iter().zip(&self.particles.radius_m) {
            radius_by_id[id as usize] = r;
        }
        let mut seen = vec![false; n];
        for (k, (&id, &r)) in c.particles.id.iter().zip(&c.particles.radius_m).enumerate() {
            let ok = (id as usize) < n && !std::mem::replace(&mut seen[id as usize], true);
            if !ok || r.to_bits() != radius_by_id[id as usize].to_bits() {
                return Err(bad(format!("slot {k}: id {id} radius {r:e} m does not match")));
            }
        }
        let finite = |v: &[Vec3]| v.iter().all(|p| p.is_finite());
        let cp = &c.particles;
        if !(finite(&cp.position_m) && finite(&cp.velocity_m_per_s) && finite(&cp.angular_velocity_rad_per_s) && finite(&c.reference_position_m)) {
            return Err(bad("non-finite state".into()));
        }
        self.particles = c.particles.clone();
        // The pair list of the reference positions, without renumbering.
        self.particles.position_m = c.reference_position_m.clone();
        self.bin()?;
        if self.list.cells.entries.iter().enumerate().any(|(k, &e)| e as usize != k) {
            return Err(bad("slot order is not the cell order of the reference positions".into()));
        }
        self.list.history = HistoryStore::default();
        self.refresh_kick_factors();
        self.build_pairs()?;
        self.particles.position_m = c.particles.position_m.clone();
        for p in &c.pairs {
            let (i, j) = (p.owner_slot as usize, p.partner_slot);
            let Some(ch) = self.list.chunks.get_mut(i / CHUNK).filter(|_| i < n) else {
                return Err(bad(format!("pair owner slot {i}")));
            };
            let li = i - ch.first;
            let range = ch.start[li] as usize..ch.start[li + 1] as usize;
            let Ok(k) = ch.partner[range.clone()].binary_search(&j) else {
                return Err(bad(format!("pair ({i}, {j}) is not in the neighbour list of the reference positions")));
            };
            ch.spring[range.start + k] = p.spring;
            ch.roll_n_m[range.start + k] = p.roll_n_m;
        }
        self.steps = c.step_count;
        self.time_s = c.time_s;
        self.list.rebuilds = c.neighbour_rebuilds;
        Ok(())
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.steps
    }
    /// Neighbour list builds so far (including the initial one).
    pub fn neighbour_rebuilds(&self) -> u64 {
        self.list.rebuilds
    }
    /// Heap bytes held now, by part ([`SystemMemory`]).
    pub fn memory(&self) -> SystemMemory {
        fn bytes<X>(v: &Vec<X>) -> usize {
            v.capacity() * std::mem::size_of::<X>()
        }
        let p = &self.particles;
        let l = &self.list;
        let mut m = SystemMemory {
            particle_count: p.id.len(),
            particle_state_bytes: p.heap_bytes() + bytes(&l.reference_position) + bytes(&l.kick_factors),
            neighbour_bytes: bytes(&l.chunks) + bytes(&l.loads) + bytes(&l.rev_start) + bytes(&l.rev) + bytes(&l.cells.start) + bytes(&l.cells.entries),
            contact_history_bytes: bytes(&l.history.entries),
            listed_pairs: 0,
        };
        for ch in &l.chunks {
            m.neighbour_bytes += bytes(&ch.start) + bytes(&ch.partner);
            m.contact_history_bytes += bytes(&ch.spring) + bytes(&ch.roll_n_m);
            m.listed_pairs += ch.partner.len();
        }
        m
    }

    /// Configuration.
    pub fn config(&self) -> &SystemConfig {
        &self.config
    }
    /// The particles by slot as a bed (ids, centres, radii and the box),
    /// freeing the rest of the system.
    pub fn into_bed(self) -> crate::geometry::Bed {
        let ParticleColumns { id, position_m, radius_m, .. } = self.particles;
        crate::geometry::Bed { ids: id, centres_m: position_m, radii_m: radius_m, periodic: PeriodicBox::new(self.config.box_x_m, self.config.box_y_m) }
    }

    /// Identity of each slot. Slots are renumbered (spatially sorted) at every
    /// neighbour-list build; all slice accessors below are in slot order.
    pub fn ids(&self) -> &[u32] {
        &self.particles.id
    }

    /// The state of every particle, sorted by id.
    pub fn state_by_id(&self) -> Vec<ParticleState> {
        let mut out: Vec<ParticleState> = (0..self.particles.id.len())
            .map(|k| ParticleState {
                id: self.particles.id[k],
                radius_m: self.particles.radius_m[k],
                position_m: self.particles.position_m[k].to_array(),
                velocity_m_per_s: self.particles.velocity_m_per_s[k].to_array(),
                angular_velocity_rad_per_s: self.particles.angular_velocity_rad_per_s[k].to_array(),
            })
            .collect();
        out.sort_unstable_by_key(|p| p.id);
        out
    }

    /// Particle centres (m), x and y in `[0, L)`.
    pub fn positions_m(&self) -> &[Vec3] {
        &self.particles.position_m
    }
    /// Velocities (m/s) at the current time.
    pub fn velocities_m_per_s(&self) -> &[Vec3] {
        &self.particles.velocity_m_per_s
    }
    /// Angular velocities (rad/s).
    pub fn angular_velocities_rad_per_s(&self) -> &[Vec3] {
        &self.particles.angular_velocity_rad_per_s
    }
    /// Radii (m).
    pub fn radii_m(&self) -> &[f64] {
        &self.particles.radius_m
    }
    /// Masses (kg).
    pub fn masses_kg(&self) -> &[f64] {
        &self.particles.mass_kg
    }

    /// Sets the mass of particle `id` (kg), for example after melting; its
    /// moment of inertia follows as that of a solid sphere, I = (2/5) m r².
    /// The next step integrates with the new mass.
    pub fn set_mass_kg(&mut self, id: u32, mass_kg: f64) -> Result<(), DemError> {
        let Some(k) = self.particles.id.iter().position(|&i| i == id) else {
            return Err(DemError::InvalidParameter { key: "particle_id".into(), value: id.to_string(), allowed: "an id of the system".into() });
        };
        if !(mass_kg.is_finite() && mass_kg > 0.0) {
            return Err(DemError::InvalidParameter { key: format!("particle[{id}].mass_kg"), value: mass_kg.to_string(), allowed: "finite > 0".into() });
        }
        let r = self.particles.radius_m[k];
        self.particles.mass_kg[k] = mass_kg;
        self.particles.inertia_kg_m2[k] = 0.4 * mass_kg * r * r;
        let half = 0.5 * self.config.time_step_s;
        self.list.kick_factors[k] = [half / mass_kg, half / self.particles.inertia_kg_m2[k]];
        Ok(())
    }

    /// The pairs of the current neighbour (Verlet) list, closer than
    /// r_i + r_j + skin at the last rebuild, by particle id `(lower, higher)`
    /// and sorted; apart from the spring storage, so another pair loop (for
    /// example conduction) can run over them.
    pub fn neighbour_pairs_by_id(&self) -> Vec<(u32, u32)> {
        let id = &self.particles.id;
        let mut v: Vec<(u32, u32)> = Vec::new();
        for ch in &self.list.chunks {
            for i in ch.first..ch.end {
                let li = i - ch.first;
                for &j in &ch.partner[ch.start[li] as usize..ch.start[li + 1] as usize] {
                    let (a, b) = (id[i], id[j as usize]);
                    v.push((a.min(b), a.max(b)));
                }
            }
        }
        v.sort_unstable();
        v
    }

    /// Translational plus rotational kinetic energy (J), summed in index order.
    pub fn kinetic_energy_j(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..self.particles.position_m.len() {
            e += 0.5 * (self.particles.mass_kg[i] * self.particles.velocity_m_per_s[i].norm2() + self.particles.inertia_kg_m2[i] * self.particles.angular_velocity_rad_per_s[i].norm2());
        }
        e
    }

    /// Potential energy in the external fields, Σ m g z under gravity (J),
    /// summed in index order.
    pub fn potential_energy_j(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..self.particles.position_m.len() {
            e += self.external.potential_energy_j(self.particles.position_m[i], self.particles.mass_kg[i]);
        }
        e
    }

    /// The contact laws.
    pub fn model(&self) -> &ContactModel<N, T, R, C> {
        &self.model
    }
    /// The external body forces.
    pub fn external_force(&self) -> &F {
        &self.external
    }
    /// The wall.
    pub fn wall(&self) -> &W {
        &self.wall
    }

    /// Largest particle speed (m/s).
    pub fn max_speed_m_per_s(&self) -> f64 {
        self.particles.velocity_m_per_s.iter().map(|v| v.norm2()).fold(0.0, f64::max).sqrt()
    }

    /// All contacts (pairs then wall), in index order.
    pub fn contacts(&self) -> Vec<Contact> {
        let (lx, ly) = (self.config.box_x_m, self.config.box_y_m);
        let mut out = Vec::new();
        for ch in &self.list.chunks {
            for i in ch.first..ch.end {
                let li = i - ch.first;
                for s in ch.start[li] as usize..ch.start[li + 1] as usize {
                    let j = ch.partner[s] as usize;
                    let mut d = self.particles.position_m[i] - self.particles.position_m[j];
                    d.x = min_image(d.x, lx);
                    d.y = min_image(d.y, ly);
                    let overlap = self.particles.radius_m[i] + self.particles.radius_m[j] - d.norm();
                    if overlap > 0.0 {
                        out.push(Contact { i: i as u32, j: Some(j as u32), overlap_m: overlap });
                    }
                }
            }
        }
        if W::ACTIVE {
            for i in 0..self.particles.position_m.len() {
                let overlap = self.wall.overlap_m(self.particles.position_m[i], self.particles.radius_m[i]);
                if overlap > 0.0 {
                    out.push(Contact { i: i as u32, j: None, overlap_m: overlap });
                }
            }
        }
        out
    }
}

/// Reorders `v` so that new slot k holds old slot `order[k]`.
fn permute_column<X: Copy>(v: &mut Vec<X>, order: &[u32]) {
    *v = order.iter().map(|&o| v[o as usize]).collect();
}

impl HistoryStore {
    /// The (spring, rolling spring) of the contact of ids `a`, `b` oriented
    /// from `a`, zero if none is stored.
    fn lookup(&self, a: u32, b: u32) -> (TangentialSpring, Vec3) {
        let (lo, hi, sign) = if a < b { (a, b, 1.0) } else { (b, a, -1.0) };
        match self.entries.binary_search_by_key(&(((lo as u64) << 32) | hi as u64), |e| e.0) {
            Ok(k) => (self.entries[k].1.oriented(sign), self.entries[k].2 * sign),
            Err(_) => (TangentialSpring::default(), Vec3::ZERO),
        }
    }
}

/// Forces of the listed pairs of one chunk into their slots of `loads`
/// (the chunk's pairs, in list order).
#[inline(never)]
fn pair_kernel<N: NormalLaw, T: TangentialLaw, R: RollingLaw, C: CohesionLaw>(ch: &mut PairChunk, loads: &mut [PairLoad], s: &Shared, m: &ContactModel<N, T, R, C>) {
    ch.error = None;
    // Equal lengths, so that one bounds check per partner covers every column.
    let np = s.position_m.len();
    assert!(s.velocity_m_per_s.len() == np && s.angular_velocity_rad_per_s.len() == np && s.radius_m.len() == np && s.mass_kg.len() == np);
    let npairs = ch.partner.len();
    assert!(loads.len() == npairs && ch.spring.len() == npairs && ch.roll_n_m.len() == npairs);
    for i in ch.first..ch.end {
        let li = i - ch.first;
        let (pi, vi, wi, ri, mi) = (s.position_m[i], s.velocity_m_per_s[i], s.angular_velocity_rad_per_s[i], s.radius_m[i], s.mass_kg[i]);
        let range = ch.start[li] as usize..ch.start[li + 1] as usize;
        let pairs = ch.partner[range.clone()].iter().zip(&mut loads[range.clone()]).zip(&mut ch.spring[range.clone()]).zip(&mut ch.roll_n_m[range]);
        for (((&j, load), spring), roll) in pairs {
            let j = j as usize;
            let rj = s.radius_m[j];
            let mut d = pi - s.position_m[j];
            d.x = min_image(d.x, s.box_x_m);
            d.y = min_image(d.y, s.box_y_m);
            let sr = ri + rj;
            let d2 = d.norm2();
            if d2 >= sr * sr {
                *load = PairLoad::default();
                *spring = TangentialSpring::default();
                if R::ACTIVE {
                    *roll = Vec3::ZERO;
                }
                continue;
            }
            let dist = d2.sqrt();
            let n = d * (1.0 / dist);
            let delta = sr - dist;
            if delta > s.blowup_overlap_fraction * ri.min(rj) && ch.error.is_none() {
                ch.error = Some((i as u32, format!("overlap {:.3} of the smaller radius with particle {}", delta / ri.min(rj), s.id[j])));
            }
            let mj = s.mass_kg[j];
            let r_eff = ri * rj / sr;
            let m_eff = mi * mj / (mi + mj);
            let (vj, wj) = (s.velocity_m_per_s[j], s.angular_velocity_rad_per_s[j]);
            let vrel = vi - vj;
            let approach = -vrel.dot(n);
            let resp = m.normal.response(delta, r_eff, m_eff);
            let f_rep = (resp.elastic_force_n + resp.damping_kg_per_s * approach).max(0.0);
            let mut f_net = f_rep;
            if C::ACTIVE {
                f_net -= m.cohesion.force_n(sphere_sphere_intersection_area_m2(ri, rj, dist));
            }
            let vc = vrel - (wi * ri + wj * rj).cross(n);
            let vt = vc - n * vc.dot(n);
            let frame = ContactFrame {
                normal: n,
                contact_radius_m: resp.contact_radius_m,
                effective_radius_m: r_eff,
                effective_mass_kg: m_eff,
                // The friction caps scale with the repulsive force; cohesion is
                // not subtracted (Thornton & Yin 1991; module doc of `crate::dem`).
                normal_force_n: f_rep,
                rolling_inertia_kg_m2: if R::ACTIVE {
                    let (ai, aj) = (1.4 * mi * ri * ri, 1.4 * mj * rj * rj);
                    ai * aj / (ai + aj)
                } else {
                    0.0
                },
                time_step_s: s.time_step_s,
            };
            let (ft, twist) = m.tangential.force(spring, vt, (wi - wj).dot(n), &frame);
            let c = n.cross(ft);
            let mut ti = c * (-ri) + twist;
            let mut tj = c * (-rj) - twist;
            if R::ACTIVE {
                let kt = m.tangential.stiffness_n_per_m(&frame);
                let mr = m.rolling.torque(roll, wi - wj, kt, &frame);
                ti += mr;
                tj -= mr;
            }
            *load = PairLoad { force_n: n * f_net + ft, torque_i_n_m: ti, torque_j_n_m: tj };
        }
    }
}
