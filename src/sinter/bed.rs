//! Sintering of the contacts of a heated bed: the `sintering` effect of the
//! `heat` stage, as a [`StepHook`] of the thermal integrator.
//!
//! The contacts are the links of the thermal network whose spheres touch
//! (centre distance, minimum image in x and y, below R_i + R_j) when the
//! network is built. After each thermal step [t, t+Δt] (operator splitting,
//! see [`crate::thermal::integrate`]) every contact whose two particles both
//! reach the melt-fraction threshold during the step advances its neck with
//! [`Sinterer`] (the neck law exactly in θ, η(T) and γ(T) at the mean of the
//! two temperatures, both linear in time over the step), and its solid
//! contact radius becomes max(contact radius of the bed, neck radius): the
//! conductance law then gives H = 2 k_s a_neck (Batchelor & O'Brien) once
//! the neck is the larger. A contact whose partner has not melted, or has
//! re-crystallised below the threshold, keeps its neck but does not grow.
//!
//! **Assumption (pairwise necks).** Each contact is a doublet of its own: a
//! particle with several molten neighbours grows every neck independently,
//! and the volume the necks share is not accounted for (Pokluda et al. treat
//! one pair). The centre approach of each neck is reported, not applied:
//! positions are fixed (no `mechanics`). With `mechanics`, pairs that come
//! into contact during the run are appended to the contacts
//! ([`super::mechanics::SinteringMechanics`]).

use super::contact::{NeckMap, PairStep, PairThermal, Sinterer, pair_key};
use super::neck::NeckLaw;
use super::viscosity::ViscosityLaw;
use crate::thermal::{LinkValues, PhaseState, StepHook, StepView, ThermalError, ThermalSystem};

/// One touching pair of the network.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BedContact {
    /// Index of the link in [`ThermalSystem::links`].
    pub link: usize,
    /// Particle indices in the bed.
    pub i: usize,
    pub j: usize,
    pub id_i: u32,
    pub id_j: u32,
    pub radius_i_m: f64,
    pub radius_j_m: f64,
    /// The solid contact radius of the bed (0 when contact conduction is off) [m].
    pub bed_contact_radius_m: f64,
}

/// The neck of one contact at one output frame (the heat stage writes it as
/// a row of its `necks` artifact, `crate::stages::heat::NeckArtifactRow`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeckRow {
    pub frame_index: u32,
    pub particle_i: u32,
    pub particle_j: u32,
    pub neck_radius_m: f64,
    pub theta_rad: f64,
}

/// The touching pairs of a network, sorted by their particle ids.
pub fn touching_contacts(sys: &ThermalSystem) -> Vec<BedContact> {
    let bed = &sys.bed;
    let mut out: Vec<BedContact> = sys
        .links
        .iter()
        .enumerate()
        .filter_map(|(k, l)| {
            let (i, j) = (l.i as usize, l.j as usize);
            let (ri, rj) = (bed.radii_m[i], bed.radii_m[j]);
            // The box's minimum image (for |Δ| < 3L/2, as the wrapped centres give,
            // the same numbers as Δ − L·round(Δ/L)).
            let d = bed.periodic.separation(bed.centres_m[j], bed.centres_m[i]).norm();
            (d < ri + rj).then_some(BedContact {
                link: k,
                i,
                j,
                id_i: l.id_i,
                id_j: l.id_j,
                radius_i_m: ri,
                radius_j_m: rj,
                bed_contact_radius_m: l.contact_radius_m,
            })
        })
        .collect();
    out.sort_by_key(|c| pair_key(c.id_i, c.id_j));
    out
}

/// The necks of a bed as the thermal run advances them.
pub struct BedSintering<L: NeckLaw, V: ViscosityLaw> {
    pub sinterer: Sinterer<L, V>,
    pub contacts: Vec<BedContact>,
    pub necks: NeckMap,
    /// Rows of every frame so far, by (frame, particle_i, particle_j).
    pub rows: Vec<NeckRow>,
}

impl<L: NeckLaw, V: ViscosityLaw> BedSintering<L, V> {
    pub fn new(sinterer: Sinterer<L, V>, sys: &ThermalSystem) -> Self {
        Self { sinterer, contacts: touching_contacts(sys), necks: NeckMap::default(), rows: Vec::new() }
    }

    /// Neck radius of a contact [m] (0 without a neck).
    pub fn neck_radius_m(&self, c: &BedContact) -> f64 {
        self.necks.get(c.id_i, c.id_j).map_or(0.0, |s| self.sinterer.geometry(s, c.radius_i_m, c.radius_j_m, 0.0).neck_radius_m)
    }

    /// Centre approach 2a₀ − d of a contact's neck [m] (0 without a neck).
    pub fn centre_approach_m(&self, c: &BedContact) -> f64 {
        self.necks.get(c.id_i, c.id_j).map_or(0.0, |s| self.sinterer.geometry(s, c.radius_i_m, c.radius_j_m, 0.0).centre_approach_m)
    }
}

/// What of a [`BedSintering`] a resumed heat run needs: the necks, the
/// `necks` rows emitted so far and the contacts (those of the initial network
/// and those formed during the run, with their current bed contact radii).
/// The sinterer (configuration) is rebuilt.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BedSinteringState {
    pub necks: NeckMap,
    pub rows: Vec<NeckRow>,
    pub contacts: Vec<BedContact>,
}

impl<L: NeckLaw, V: ViscosityLaw> BedSintering<L, V> {
    /// The state to save ([`BedSinteringState`]).
    pub fn state(&self) -> BedSinteringState {
        // Exhaustive: a new field must be saved here or named as rebuilt.
        let Self { sinterer: _, contacts, necks, rows } = self;
        BedSinteringState { necks: necks.clone(), rows: rows.clone(), contacts: contacts.clone() }
    }

    /// Continues from a saved state.
    pub fn restore(&mut self, state: BedSinteringState) {
        let BedSinteringState { necks, rows, contacts } = state;
        self.necks = necks;
        self.rows = rows;
        self.contacts = contacts;
    }
}

fn thermal(a: &PhaseState, b: &PhaseState) -> PairThermal {
    PairThermal {
        temperature_i_k: a.temperature_k,
        temperature_j_k: b.temperature_k,
        melt_fraction_i: a.melt_fraction.clamp(0.0, 1.0),
        melt_fraction_j: b.melt_fraction.clamp(0.0, 1.0),
    }
}

impl<L: NeckLaw, V: ViscosityLaw> StepHook for BedSintering<L, V> {
    fn after_step(&mut self, step: &StepView<'_>, links: &mut LinkValues<'_>) -> Result<(), ThermalError> {
        let contact_radius_m = &mut *links.contact_radius_m;
        let thr = self.sinterer.params.melt_fraction_threshold;
        let (s, e) = (step.start, step.end);
        for c in &self.contacts {
            // Linear in time over the step: below the threshold at both ends means below it throughout.
            let reaches = |k: usize| s[k].melt_fraction.max(e[k].melt_fraction) >= thr;
            if !(reaches(c.i) && reaches(c.j)) {
                continue;
            }
            let pair = PairStep {
                radius_i_m: c.radius_i_m,
                radius_j_m: c.radius_j_m,
                start: thermal(&s[c.i], &s[c.j]),
                end: thermal(&e[c.i], &e[c.j]),
                dt_s: step.dt_s,
            };
            let u = self.necks.advance(&self.sinterer, c.id_i, c.id_j, &pair).map_err(|err| ThermalError::BlowUp {
                particle_id: Some(c.id_i),
                time_s: step.time_s,
                cause: format!("sintering of the neck with particle {}: {err}", c.id_j),
            })?;
            if !(u.theta_rad.is_finite() && u.neck_radius_m.is_finite()) {
                return Err(ThermalError::BlowUp {
                    particle_id: Some(c.id_i),
                    time_s: step.time_s,
                    cause: format!("neck with particle {} has θ = {} rad, radius {} m", c.id_j, u.theta_rad, u.neck_radius_m),
                });
            }
            contact_radius_m[c.link] = c.bed_contact_radius_m.max(u.neck_radius_m);
        }
        Ok(())
    }

    fn on_frame(&mut self, frame_index: u32, _time_s: f64) {
        let first = self.rows.len();
        for c in &self.contacts {
            if let Some(n) = self.necks.get(c.id_i, c.id_j).filter(|n| n.theta_rad > 0.0) {
                let (particle_i, particle_j) = pair_key(c.id_i, c.id_j);
                self.rows.push(NeckRow {
                    frame_index,
                    particle_i,
                    particle_j,
                    neck_radius_m: self.sinterer.geometry(n, c.radius_i_m, c.radius_j_m, 0.0).neck_radius_m,
                    theta_rad: n.theta_rad,
                });
            }
        }
        // Contacts made during the run are appended to `contacts`; the rows
        // of a frame are sorted by particle pair all the same.
        self.rows[first..].sort_by_key(|r| (r.particle_i, r.particle_j));
    }
}
