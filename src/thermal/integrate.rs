//! Time integration of the network, on the enthalpy of each particle.
//!
//! Every scheme advances the enthalpies H_i by the energy that crosses each
//! boundary during the step, computed from one set of temperatures, so the
//! pair exchanges cancel and the ledger
//! ΔΣH = laser − convection − radiation + bottom
//! closes to round-off whatever the step. T and the melt fraction then
//! follow from H ([`super::phase`]).
//!
//! - **Explicit** (forward Euler): the fluxes at T^n; the automatic step is
//!   `safety · min(stability limit, source limit)`, the stability limit
//!   min_i m_i c_p,i / Σ_j H_ij (Gershgorin: the eigenvalues of C⁻¹K lie in
//!   [0, 2 max_i Σ_j H_ij / C_i], so Δt ≤ that limit keeps forward Euler
//!   stable; the radiation and convection conductances count in Σ H).
//! - **Implicit** θ-scheme (θ = 1 backward Euler, θ = 1/2 Crank–Nicolson) on
//!   the linearised system (C/Δt + θ K) ΔT = F(T^n) + Q/Δt, with C the
//!   apparent heat capacity (latent heat included on the melting curve), K
//!   the conductance Laplacian plus the floor and the linearised losses
//!   (radiation by its tangent 4εσA T³), F the net heat rate at T^n. The
//!   energy of the step is then Δt (F(T^n) − θ K ΔT) + Q, split boundary by
//!   boundary for the ledger; the nonlinear terms (phase change, radiation)
//!   enter through H, so the ledger closes exactly while T(H) may differ from
//!   T^n + ΔT by O(Δt) (the linearised-enthalpy approach). The SPD matrix is
//!   factorised by faer's sparse Cholesky LLᵀ: the symbolic factorisation
//!   once per contact graph, a numeric refactorisation per step.
//!
//! A [`StepHook`] (the `sintering` effect) is advanced by operator
//! splitting (Lie): each step first advances the enthalpies over [t, t+Δt]
//! with the contact radii of the start of the step, then hands the hook the
//! states at t and t+Δt; the hook may change contact radii (necks) and gas
//! conductances (moved particles), which the next step's conductances use. The splitting error is first order in
//! Δt, and Δt is the thermal step (at most the explicit stability limit or a
//! multiple of it), far below the neck-growth time a₀η/γ of the melt. Without
//! a hook the per-link radii and gas conductances are copies of the links' and every result is
//! bit-identical to a run without this mechanism.
//!
//! Checkpoints ([`run_resumable`]): right after an output frame the run may
//! save its [`RunState`] (the enthalpies *and* the phase states bit-exact,
//! t, the frame index, the counters, the peaks, the ledger and the per-link
//! contact radii) and later continue from it; a hook saves and restores its
//! own state beside it. Every step is a function of that state and t only,
//! so the continued run is bit-identical to an uninterrupted one.

use super::ThermalError;
use super::conductance::{BatchelorOBrien, Conductance, ConductanceLaw, ContactGeometry, LiggghtsArea};
use super::phase::{EnthalpyModel, PhaseState};
use super::source::LaserSource;
use super::system::{Bottom, ThermalSystem};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The time-integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    Explicit,
    BackwardEuler,
    CrankNicolson,
}

impl Scheme {
    fn theta(self) -> f64 {
        match self {
            Scheme::Explicit => 0.0,
            Scheme::BackwardEuler => 1.0,
            Scheme::CrankNicolson => 0.5,
        }
    }
}

/// How a run is stepped.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunParams {
    pub scheme: Scheme,
    /// End of the run [s] (t = 0 is the start).
    pub end_time_s: f64,
    /// Spacing of the output frames [s]; the last frame is at the end time.
    pub output_interval_s: f64,
    /// Explicit: the step is `safety ×` the stability limit.
    pub safety: f64,
    /// Implicit: the automatic step is this multiple of the explicit limit.
    pub implicit_step_factor: f64,
    /// A fixed step instead of the automatic one (still capped by the source
    /// limit and the output times) [s].
    pub time_step_s: Option<f64>,
    /// T_ref of the enthalpies [K].
    pub reference_temperature_k: f64,
    /// Refuse to run longer than this many steps.
    pub max_steps: u64,
}

/// Cumulative energies since t = 0 [J].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Ledger {
    pub laser_input_j: f64,
    pub sensible_stored_j: f64,
    pub latent_stored_j: f64,
    pub convection_loss_j: f64,
    pub radiation_loss_j: f64,
    /// Heat from the floor into the bed (negative: into the floor).
    pub bottom_flux_j: f64,
    /// stored − (laser − convection − radiation + bottom).
    pub imbalance_j: f64,
}

/// One output time.
pub struct Frame<'a> {
    pub index: u32,
    pub time_s: f64,
    pub states: &'a [PhaseState],
    /// H_i relative to T_ref [J].
    pub enthalpy_j: &'a [f64],
    pub ledger: Ledger,
}

/// Per-particle extremes over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Peak {
    pub max_temperature_k: f64,
    pub time_of_max_s: f64,
    /// Time spent at or above the melting onset [s].
    pub time_above_melt_onset_s: f64,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    pub steps: u64,
    pub factorisations: u64,
    pub smallest_step_s: f64,
    pub largest_step_s: f64,
    /// The explicit stability limit at t = 0 [s].
    pub initial_stability_limit_s: f64,
    pub peaks: Vec<Peak>,
    pub ledger: Ledger,
    pub final_states: Vec<PhaseState>,
}

/// One thermal step as a [`StepHook`] sees it.
pub struct StepView<'a> {
    /// Start of the step [s].
    pub time_s: f64,
    pub dt_s: f64,
    /// States at the start and at the end of the step.
    pub start: &'a [PhaseState],
    pub end: &'a [PhaseState],
    /// An output frame follows this step (its end is an output time).
    pub output_follows: bool,
}

/// The per-link values a [`StepHook`] may change, indexed like
/// [`ThermalSystem::links`]; they start as the links' own.
pub struct LinkValues<'a> {
    /// Solid contact radius [m].
    pub contact_radius_m: &'a mut [f64],
    /// Conductance of the gas path [W/K].
    pub gas_conductance_w_per_k: &'a mut [f64],
}

/// A process advanced beside the heat conduction by operator splitting (module doc).
pub trait StepHook: Send {
    /// After the thermal step `step`; may change the per-link solid contact
    /// radii and gas conductances the next step uses.
    fn after_step(&mut self, step: &StepView<'_>, links: &mut LinkValues<'_>) -> Result<(), ThermalError>;
    /// At output frame `frame_index` (t = 0 and every output time).
    fn on_frame(&mut self, frame_index: u32, time_s: f64);
}

/// The integrator's state right after an output frame: everything a run
/// needs to continue from there bit-identically ([`Resume`]). Recomputed, not
/// saved: the initial sensible and latent totals (from the initial states)
/// and the laser source (a function of t). Scratch, never saved: the
/// coefficients, the factorisation, the flux and source vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct RunState {
    /// t at the frame [s].
    pub time_s: f64,
    /// Index of the next output frame.
    pub next_frame_index: u32,
    /// T and melt fraction per particle (the inversion H → T reads them).
    pub states: Vec<PhaseState>,
    /// H_i relative to T_ref [J].
    pub enthalpy_j: Vec<f64>,
    pub peaks: Vec<Peak>,
    pub ledger: Ledger,
    pub steps: u64,
    pub factorisations: u64,
    pub smallest_step_s: f64,
    pub largest_step_s: f64,
    pub initial_stability_limit_s: f64,
    /// Solid contact radius per link (a hook's necks) [m].
    pub contact_radius_m: Vec<f64>,
    /// Gas-path conductance per link (a hook's conduction feedback) [W/K].
    pub gas_w_per_k: Vec<f64>,
}

/// Where a run saves its states ([`RunState`]); the `heat` stage's store.
pub trait RunCheckpoints: Send {
    /// Whether to save at the frame just emitted, `steps` steps into the run.
    fn due(&mut self, steps: u64) -> bool;
    /// Saves `state`; `Break` stops the run there ([`ThermalError::Interrupted`]).
    fn save(&mut self, state: &RunState) -> std::ops::ControlFlow<()>;
}

/// What a run continues from and saves to (both optional).
#[derive(Default)]
pub struct Resume<'a> {
    /// A saved state to continue from (instead of t = 0: its frames were
    /// emitted by the run that saved it, so `on_frame` is not called for them).
    pub from: Option<RunState>,
    pub checkpoints: Option<&'a mut dyn RunCheckpoints>,
}

/// Runs `sys` heated by `src` from `initial`, calling `on_frame` at t = 0
/// and at every output time.
pub fn run(
    sys: &ThermalSystem,
    src: &LaserSource,
    initial: &[PhaseState],
    p: &RunParams,
    on_frame: &mut (dyn FnMut(&Frame<'_>) + Send),
) -> Result<RunSummary, ThermalError> {
    run_with_hook(sys, src, initial, p, None, on_frame)
}

/// [`run`] with a [`StepHook`] advanced after every step.
pub fn run_with_hook(
    sys: &ThermalSystem,
    src: &LaserSource,
    initial: &[PhaseState],
    p: &RunParams,
    hook: Option<&mut dyn StepHook>,
    on_frame: &mut (dyn FnMut(&Frame<'_>) + Send),
) -> Result<RunSummary, ThermalError> {
    run_resumable(sys, src, initial.to_vec(), p, hook, Resume::default(), on_frame)
}

/// [`run_with_hook`] continuing from a saved state and saving states after
/// frames ([`Resume`]). Whatever the saves and wherever it resumed, the result
/// is bit-identical to an uninterrupted run's. The initial states are taken
/// by value: the run advances them in place (and returns them as
/// [`RunSummary::final_states`]) instead of holding a copy beside the
/// caller's.
pub fn run_resumable(
    sys: &ThermalSystem,
    src: &LaserSource,
    initial: Vec<PhaseState>,
    p: &RunParams,
    hook: Option<&mut dyn StepHook>,
    resume: Resume<'_>,
    on_frame: &mut (dyn FnMut(&Frame<'_>) + Send),
) -> Result<RunSummary, ThermalError> {
    // The step loop runs on a worker thread of rayon's pool (`scope` runs
    // its body in place when called from a worker, and otherwise hands it
    // to one and waits): the parallel passes of each step then start and
    // join on a worker instead of being injected from outside the pool and
    // waited for across threads several times a step. The results do not
    // depend on where the loop runs.
    rayon::scope(|_| match sys.params.contact.map(|c| c.law) {
        Some(ConductanceLaw::Liggghts) => Runner::new(sys, src, p, LiggghtsArea)?.run(initial, hook, resume, on_frame),
        _ => Runner::new(sys, src, p, BatchelorOBrien)?.run(initial, hook, resume, on_frame),
    })
}

/// Particles per parallel task: a fixed size (never derived from the thread
/// count), large enough that a task outweighs rayon's scheduling; every
/// parallel loop here writes each element from its own inputs only, and its
/// only reductions are exact in any order (the minimum of the stability
/// limits, the lowest failing index), so the results do not depend on the
/// split either way.
const PARTICLE_CHUNK: usize = 512;
/// Links per parallel task (as [`PARTICLE_CHUNK`]).
const LINK_CHUNK: usize = 2048;

/// What the closing pass of a step reads: the enthalpy model, the
/// conductivity law, the masses and the step's times (the arrays it writes
/// are [`Particles`]).
struct StepEnd<'s> {
    model: &'s EnthalpyModel,
    conductivity_fn: &'s super::property::TempFunction,
    mass_kg: &'s [f64],
    melt_onset_k: Option<f64>,
    /// t at the end of the step [s].
    time_s: f64,
    dt_s: f64,
}

/// The per-particle arrays the closing pass of a step writes.
struct Particles<'p> {
    enthalpy_j: &'p mut [f64],
    states: &'p mut [PhaseState],
    peaks: &'p mut [Peak],
    /// The coefficients' conductivity at the new states.
    conductivity: &'p mut [f64],
}

impl StepEnd<'_> {
    /// The closing pass of a step, one parallel pass over the particles:
    /// `advance` updates each H_i from its own inputs, then T and φ follow
    /// from H_i, the conductivity at the new T (for the next step's
    /// coefficients) and the particle's peaks. Returns the lowest index whose
    /// temperature is not a finite positive number (the minimum of the
    /// indices, whatever the split), for the run to stop there.
    fn pass(&self, p: Particles<'_>, advance: impl Fn(usize, &mut f64) + Sync) -> Option<usize> {
        let Self { model, conductivity_fn: kf, mass_kg: mass, melt_onset_k, time_s: t, dt_s: dt } = *self;
        let Particles { enthalpy_j: h, states: st, peaks, conductivity } = p;
        h.par_iter_mut()
            .zip(st.par_iter_mut())
            .zip(conductivity.par_iter_mut())
            .zip(peaks.par_iter_mut())
            .enumerate()
            .with_min_len(PARTICLE_CHUNK)
            .filter_map(|(i, (((hi, s), k), pk))| {
                advance(i, hi);
                *s = model.state_from_enthalpy(*hi / mass[i], *s);
                *k = kf.value(s.temperature_k);
                let tk = s.temperature_k;
                if tk > pk.max_temperature_k {
                    pk.max_temperature_k = tk;
                    pk.time_of_max_s = t;
                }
                if melt_onset_k.is_some_and(|m| tk >= m) {
                    pk.time_above_melt_onset_s += dt;
                }
                (!(tk.is_finite() && tk > 0.0)).then_some(i)
            })
            .min()
    }
}

/// Per-step coefficients (scratch).
struct Coefficients {
    conductivity: Vec<f64>,
    link_w_per_k: Vec<f64>,
    floor_w_per_k: Vec<f64>,
    /// Σ of every conductance at a particle, losses linearised [W/K].
    total_w_per_k: Vec<f64>,
    /// Net heat rate F_i at T^n [W].
    flux_w: Vec<f64>,
}

/// The faer factorisation: pattern and symbolic analysis built once.
struct Implicit {
    symbolic: faer::sparse::SymbolicSparseColMat<usize>,
    llt_symbolic: faer::sparse::linalg::solvers::SymbolicLlt<usize>,
    diag_pos: Vec<usize>,
    link_pos: Vec<usize>,
    values: Vec<f64>,
}

impl Implicit {
    fn new(sys: &ThermalSystem) -> Result<Self, ThermalError> {
        let n = sys.len();
        let mut count = vec![1usize; n];
        for l in &sys.links {
            count[l.i.min(l.j) as usize] += 1;
        }
        let mut col_ptr = vec![0usize; n + 1];
        for c in 0..n {
            col_ptr[c + 1] = col_ptr[c] + count[c];
        }
        let mut row_idx = vec![0usize; col_ptr[n]];
        let mut fill = col_ptr.clone();
        let mut diag_pos = vec![0usize; n];
        for c in 0..n {
            row_idx[fill[c]] = c;
            diag_pos[c] = fill[c];
            fill[c] += 1;
        }
        // Links are sorted by (i, j) with i < j: rows ascend within a column.
        let mut link_pos = vec![0usize; sys.links.len()];
        for (k, l) in sys.links.iter().enumerate() {
            let (c, r) = (l.i.min(l.j) as usize, l.i.max(l.j) as usize);
            row_idx[fill[c]] = r;
            link_pos[k] = fill[c];
            fill[c] += 1;
        }
        let nnz = row_idx.len();
        let symbolic = faer::sparse::SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let llt_symbolic = faer::sparse::linalg::solvers::SymbolicLlt::try_new(symbolic.as_ref(), faer::Side::Lower)
            .map_err(|e| ThermalError::Solver { message: format!("symbolic Cholesky: {e:?}") })?;
        Ok(Self { symbolic, llt_symbolic, diag_pos, link_pos, values: vec![0.0; nnz] })
    }

    /// Factorises the current values and solves for `rhs` in place.
    fn solve(&self, rhs: &mut [f64]) -> Result<(), ThermalError> {
        use faer::linalg::solvers::Solve;
        let mat = faer::sparse::SparseColMatRef::new(self.symbolic.as_ref(), &self.values);
        let llt = faer::sparse::linalg::solvers::Llt::try_new_with_symbolic(self.llt_symbolic.clone(), mat, faer::Side::Lower)
            .map_err(|e| ThermalError::Solver { message: format!("numeric Cholesky: {e:?}") })?;
        let n = rhs.len();
        llt.solve_in_place(faer::MatMut::from_column_major_slice_mut(rhs, n, 1));
        Ok(())
    }
}

struct Runner<'a, C: Conductance> {
    sys: &'a ThermalSystem,
    src: &'a LaserSource,
    p: &'a RunParams,
    law: C,
    model: EnthalpyModel,
    bottom_k: Option<f64>,
    k: Coefficients,
    implicit: Option<Implicit>,
    /// Solid contact radius per link: the links' own, or a hook's necks [m].
    contact_radius_m: Vec<f64>,
    /// Gas-path conductance per link: the links' own, or a hook's [W/K].
    gas_w_per_k: Vec<f64>,
    /// The two particles of each link, packed (8 bytes a link instead of
    /// the 32 of a [`super::system::Link`]), for the per-step link pass.
    link_ends: Vec<[u32; 2]>,
}

impl<'a, C: Conductance> Runner<'a, C> {
    fn new(sys: &'a ThermalSystem, src: &'a LaserSource, p: &'a RunParams, law: C) -> Result<Self, ThermalError> {
        let n = sys.len();
        let implicit = if p.scheme != Scheme::Explicit && n > 0 { Some(Implicit::new(sys)?) } else { None };
        let bottom_k = match sys.params.bottom {
            Bottom::Fixed { temperature_k } => Some(temperature_k),
            Bottom::Adiabatic => None,
        };
        Ok(Self {
            sys,
            src,
            p,
            law,
            model: sys.enthalpy_model(p.reference_temperature_k),
            bottom_k,
            k: Coefficients {
                conductivity: vec![0.0; n],
                link_w_per_k: vec![0.0; sys.links.len()],
                floor_w_per_k: vec![0.0; n],
                total_w_per_k: vec![0.0; n],
                flux_w: vec![0.0; n],
            },
            implicit,
            contact_radius_m: sys.links.iter().map(|l| l.contact_radius_m).collect(),
            link_ends: sys.links.iter().map(|l| [l.i, l.j]).collect(),
            gas_w_per_k: sys.links.iter().map(|l| l.gas_conductance_w_per_k).collect(),
        })
    }

    /// Conductances, losses and net heat rates at the temperatures of `st`
    /// (the conductivities of `st` are already in `self.k.conductivity`:
    /// the closing pass of the step ([`StepEnd::pass`]) computes them with
    /// `st`), and the explicit stability limit min_i m_i c_p(T_i) / Σ_j H_ij
    /// (infinite without any conductance) in the same pass over the
    /// particles. The limit is a parallel reduction whose result does not
    /// depend on its order: the minimum of floats is exact, and `f64::min`
    /// skips NaN wherever it stands.
    fn coefficients(&mut self, st: &[PhaseState]) -> f64 {
        let sys = self.sys;
        let kf = &sys.material.conductivity_w_per_m_k;
        let cp = &sys.material.specific_heat_j_per_kg_k;
        let radii = &sys.bed.radii_m;
        let cond = &self.k.conductivity;
        let law = &self.law;
        let links = self.k.link_w_per_k.par_iter_mut().zip(&self.link_ends).zip(&self.contact_radius_m).zip(&self.gas_w_per_k).with_min_len(LINK_CHUNK);
        links.for_each(|(((h, &[i, j]), &a), &gas)| {
            let (i, j) = (i as usize, j as usize);
            let solid = if a > 0.0 {
                let g = ContactGeometry { radius_i_m: radii[i], radius_j_m: radii[j], contact_radius_m: a };
                law.conductance_w_per_k(&g, cond[i], cond[j])
            } else {
                0.0
            };
            *h = solid + gas;
        });
        let k_floor = self.bottom_k.map(|t| kf.value(t));
        let losses = &sys.params.losses;
        let links = &self.k.link_w_per_k;
        let bottom = self.bottom_k;
        let mass = &sys.mass_kg;
        let out = self.k.floor_w_per_k.par_iter_mut().zip(self.k.total_w_per_k.par_iter_mut()).zip(self.k.flux_w.par_iter_mut());
        out.enumerate()
            .with_min_len(PARTICLE_CHUNK)
            .map(|(i, ((floor, total), flux))| {
                let t_i = st[i].temperature_k;
                *floor = match k_floor {
                    Some(kb) if sys.floor_contact_radius_m[i] > 0.0 => {
                        let g = ContactGeometry { radius_i_m: radii[i], radius_j_m: f64::INFINITY, contact_radius_m: sys.floor_contact_radius_m[i] };
                        law.conductance_w_per_k(&g, cond[i], kb)
                    }
                    _ => 0.0,
                } + sys.floor_gas_conductance_w_per_k[i];
                let loss = losses.rates(sys.exposed_area_m2[i], t_i);
                let mut g_sum = *floor + loss.convection_w_per_k + loss.radiation_w_per_k;
                let mut f = bottom.map_or(0.0, |tb| *floor * (tb - t_i)) - loss.convection_w - loss.radiation_w;
                for &(l, j) in &sys.adjacency[sys.adjacency_start[i]..sys.adjacency_start[i + 1]] {
                    let h = links[l as usize];
                    g_sum += h;
                    f += h * (st[j as usize].temperature_k - t_i);
                }
                *total = g_sum;
                *flux = f;
                if g_sum > 0.0 { mass[i] * cp.value(t_i) / g_sum } else { f64::INFINITY }
            })
            .reduce(|| f64::INFINITY, f64::min)
    }

    fn run(
        mut self,
        initial: Vec<PhaseState>,
        mut hook: Option<&mut dyn StepHook>,
        resume: Resume<'_>,
        on_frame: &mut (dyn FnMut(&Frame<'_>) + Send),
    ) -> Result<RunSummary, ThermalError> {
        let Resume { from, mut checkpoints } = resume;
        let sys = self.sys;
        let p = self.p;
        let n = sys.len();
        if initial.len() != n {
            return Err(ThermalError::InvalidBed { message: format!("{} initial states for {n} particles", initial.len()) });
        }
        let mass = &sys.mass_kg;
        let mut st = initial;
        let model = self.model.clone();
        let mut h: Vec<f64> = (0..n).map(|i| mass[i] * model.specific_enthalpy_j_per_kg(st[i])).collect();
        let kf = &sys.material.conductivity_w_per_m_k;
        self.k.conductivity.iter_mut().zip(&st).for_each(|(k, s)| *k = kf.value(s.temperature_k));
        let stored = |st: &[PhaseState]| {
            let s: f64 = (0..n).map(|i| mass[i] * model.sensible_j_per_kg(st[i].temperature_k)).sum();
            let l: f64 = (0..n).map(|i| mass[i] * model.latent_j_per_kg(st[i].melt_fraction)).sum();
            (s, l)
        };
        let (s0, l0) = stored(&st);
        let melt_onset = model.phase.as_ref().map(|ph| ph.melt_onset_k);
        let mut peaks: Vec<Peak> = st.iter().map(|s| Peak { max_temperature_k: s.temperature_k, time_of_max_s: 0.0, time_above_melt_onset_s: 0.0 }).collect();
        let mut ledger = Ledger::default();
        let mut summary = RunSummary { smallest_step_s: f64::INFINITY, ..Default::default() };
        let mut frame_index = 1u32;
        let mut t = 0.0;
        match from {
            None => {
                on_frame(&Frame { index: 0, time_s: 0.0, states: &st, enthalpy_j: &h, ledger });
                if let Some(hk) = hook.as_deref_mut() {
                    hk.on_frame(0, 0.0);
                }
            }
            Some(r) => {
                // Exhaustive: a new field of the state must be restored here.
                let RunState {
                    time_s,
                    next_frame_index,
                    states,
                    enthalpy_j,
                    peaks: saved_peaks,
                    ledger: saved_ledger,
                    steps,
                    factorisations,
                    smallest_step_s,
                    largest_step_s,
                    initial_stability_limit_s,
                    contact_radius_m,
                    gas_w_per_k,
                } = r;
                if states.len() != n
                    || enthalpy_j.len() != n
                    || saved_peaks.len() != n
                    || contact_radius_m.len() != self.contact_radius_m.len()
                    || gas_w_per_k.len() != self.gas_w_per_k.len()
                {
                    return Err(ThermalError::InvalidBed {
                        message: format!(
                            "saved state of {} particles and {} links for a system of {n} and {}",
                            states.len(),
                            contact_radius_m.len(),
                            self.contact_radius_m.len()
                        ),
                    });
                }
                (t, frame_index, st, h, peaks, ledger) = (time_s, next_frame_index, states, enthalpy_j, saved_peaks, saved_ledger);
                summary = RunSummary { steps, factorisations, smallest_step_s, largest_step_s, initial_stability_limit_s, ..Default::default() };
                self.contact_radius_m = contact_radius_m;
                self.gas_w_per_k = gas_w_per_k;
                // The conductivities of the restored states, as `update_states` left them.
                self.k.conductivity.iter_mut().zip(&st).for_each(|(k, s)| *k = kf.value(s.temperature_k));
            }
        }
        let mut start = if hook.is_some() { st.clone() } else { Vec::new() };
        let next_output = |k: u32| (k as f64 * p.output_interval_s).min(p.end_time_s);
        let mut q = vec![0.0; n];
        // The implicit scheme's scratch: the solved temperature change and
        // each particle's floor and loss conductance.
        let implicit_len = if p.scheme == Scheme::Explicit { 0 } else { n };
        let (mut dtemp, mut sink_w_per_k) = (vec![0.0; implicit_len], vec![0.0; implicit_len]);
        let theta = p.scheme.theta();
        while t < p.end_time_s {
            let limit = self.coefficients(&st);
            if summary.steps == 0 {
                summary.initial_stability_limit_s = limit;
            }
            let automatic = match p.scheme {
                Scheme::Explicit => p.safety * limit,
                _ => p.implicit_step_factor * limit,
            };
            let mut dt = p.time_step_s.unwrap_or(automatic);
            if p.scheme == Scheme::Explicit && dt > limit {
                return Err(ThermalError::StepTooLarge { time_s: t, step_s: dt, limit_s: limit });
            }
            dt = dt.min(self.src.step_limit_s(t));
            let out_t = next_output(frame_index);
            // Land exactly on the output time when the step reaches it (or
            // would stop short of it by round-off only).
            let hit = t + dt * (1.0 + 1e-9) >= out_t;
            if hit {
                dt = out_t - t;
            }
            if !(dt > 0.0) {
                return Err(ThermalError::BlowUp { particle_id: None, time_s: t, cause: format!("the step fell to {dt} s") });
            }
            if hook.is_some() {
                start.copy_from_slice(&st);
            }
            q.iter_mut().for_each(|x| *x = 0.0);
            ledger.laser_input_j += self.src.deposit(t, t + dt, &mut q);
            let bottom = self.bottom_k;
            let t_start = t;
            t = if hit { out_t } else { t + dt };
            let end = StepEnd { model: &model, conductivity_fn: kf, mass_kg: mass, melt_onset_k: melt_onset, time_s: t, dt_s: dt };
            let Coefficients { conductivity, link_w_per_k, floor_w_per_k, total_w_per_k, flux_w } = &mut self.k;
            let (link_w_per_k, floor_w_per_k, total_w_per_k, flux_w, q) = (&*link_w_per_k, &*floor_w_per_k, &*total_w_per_k, &*flux_w, &q);
            // The loss rates at T^n, as the coefficients computed them (the
            // same function of the same area and temperature), recomputed
            // here instead of kept per particle. A particle without exposed
            // area has rates of ±0, whose terms leave the ledger's sums (which
            // start at +0) bit for bit unchanged, so it is skipped.
            let (losses, area) = (&sys.params.losses, &sys.exposed_area_m2);
            let blown = if p.scheme == Scheme::Explicit {
                for i in 0..n {
                    let t_i = st[i].temperature_k;
                    ledger.bottom_flux_j += bottom.map_or(0.0, |tb| dt * floor_w_per_k[i] * (tb - t_i));
                    if area[i] > 0.0 {
                        let r = losses.rates(area[i], t_i);
                        ledger.convection_loss_j += dt * r.convection_w;
                        ledger.radiation_loss_j += dt * r.radiation_w;
                    }
                }
                end.pass(Particles { enthalpy_j: &mut h, states: &mut st, peaks: &mut peaks, conductivity }, |i, hi| *hi += dt * flux_w[i] + q[i])
            } else {
                let imp = self.implicit.as_mut().ok_or_else(|| ThermalError::Solver { message: "no factorisation".into() })?;
                for i in 0..n {
                    let c = mass[i] * model.apparent_specific_heat(st[i]);
                    imp.values[imp.diag_pos[i]] = c / dt + theta * total_w_per_k[i];
                    dtemp[i] = flux_w[i] + q[i] / dt;
                }
                for (l, &pos) in imp.link_pos.iter().enumerate() {
                    imp.values[pos] = -theta * link_w_per_k[l];
                }
                imp.solve(&mut dtemp)?;
                summary.factorisations += 1;
                for i in 0..n {
                    let t_i = st[i].temperature_k;
                    let d = theta * dtemp[i];
                    ledger.bottom_flux_j += bottom.map_or(0.0, |tb| dt * floor_w_per_k[i] * (tb - t_i - d));
                    // Floor plus linearised losses, the diagonal of the
                    // correction below (the floor alone when the losses are
                    // ±0: adding +0 to a conductance ≥ +0 keeps its bits).
                    sink_w_per_k[i] = floor_w_per_k[i];
                    if area[i] > 0.0 {
                        let r = losses.rates(area[i], t_i);
                        ledger.convection_loss_j += dt * (r.convection_w + r.convection_w_per_k * d);
                        ledger.radiation_loss_j += dt * (r.radiation_w + r.radiation_w_per_k * d);
                        sink_w_per_k[i] = floor_w_per_k[i] + r.convection_w_per_k + r.radiation_w_per_k;
                    }
                }
                let (dtemp, sink_w_per_k) = (&dtemp, &sink_w_per_k);
                end.pass(Particles { enthalpy_j: &mut h, states: &mut st, peaks: &mut peaks, conductivity }, |i, hi| {
                    let mut kd = sink_w_per_k[i] * dtemp[i];
                    for &(l, j) in &sys.adjacency[sys.adjacency_start[i]..sys.adjacency_start[i + 1]] {
                        kd += link_w_per_k[l as usize] * (dtemp[i] - dtemp[j as usize]);
                    }
                    *hi += dt * (flux_w[i] - theta * kd) + q[i];
                })
            };
            summary.steps += 1;
            summary.smallest_step_s = summary.smallest_step_s.min(dt);
            summary.largest_step_s = summary.largest_step_s.max(dt);
            // The first particle (lowest index) whose temperature is not a
            // finite positive number stops the run, whatever the thread count.
            if let Some(i) = blown {
                return Err(ThermalError::BlowUp {
                    particle_id: Some(sys.bed.ids[i]),
                    time_s: t,
                    cause: format!("temperature {} K after a step of {dt} s (enthalpy {} J)", st[i].temperature_k, h[i]),
                });
            }
            if let Some(hk) = hook.as_deref_mut() {
                let mut links = LinkValues { contact_radius_m: &mut self.contact_radius_m, gas_conductance_w_per_k: &mut self.gas_w_per_k };
                hk.after_step(&StepView { time_s: t_start, dt_s: dt, start: &start, end: &st, output_follows: hit }, &mut links)?;
            }
            if summary.steps >= p.max_steps && t < p.end_time_s {
                return Err(ThermalError::TooManySteps { steps: summary.steps, time_s: t, step_s: dt });
            }
            if hit {
                let (s, l) = stored(&st);
                ledger.sensible_stored_j = s - s0;
                ledger.latent_stored_j = l - l0;
                ledger.imbalance_j = ledger.sensible_stored_j + ledger.latent_stored_j
                    - (ledger.laser_input_j - ledger.convection_loss_j - ledger.radiation_loss_j + ledger.bottom_flux_j);
                on_frame(&Frame { index: frame_index, time_s: t, states: &st, enthalpy_j: &h, ledger });
                if let Some(hk) = hook.as_deref_mut() {
                    hk.on_frame(frame_index, t);
                }
                frame_index += 1;
                if let Some(c) = checkpoints.as_deref_mut().filter(|_| t < p.end_time_s) {
                    if c.due(summary.steps) {
                        let state = RunState {
                            time_s: t,
                            next_frame_index: frame_index,
                            states: st.clone(),
                            enthalpy_j: h.clone(),
                            peaks: peaks.clone(),
                            ledger,
                            steps: summary.steps,
                            factorisations: summary.factorisations,
                            smallest_step_s: summary.smallest_step_s,
                            largest_step_s: summary.largest_step_s,
                            initial_stability_limit_s: summary.initial_stability_limit_s,
                            contact_radius_m: self.contact_radius_m.clone(),
                            gas_w_per_k: self.gas_w_per_k.clone(),
                        };
                        if c.save(&state).is_break() {
                            return Err(ThermalError::Interrupted { time_s: t, steps: summary.steps });
                        }
                    }
                }
            }
        }
        if summary.steps == 0 {
            summary.smallest_step_s = 0.0;
            summary.initial_stability_limit_s = self.coefficients(&st);
        }
        summary.peaks = peaks;
        summary.ledger = ledger;
        summary.final_states = st;
        Ok(summary)
    }
}
