//! A bed as a thermal network: particles with their heat capacity, links
//! (contacts and gas gaps) keyed by particle ids, floor links, exposed areas.
//! The bed is the shared [`geometry::Bed`](crate::geometry::Bed) of every
//! stage (ids, centres, radii, periodic box), validated by [`Bed::validate`].

use super::ThermalError;
use super::conductance::{ConductanceLaw, ContactRadiusModel};
use super::gas::GasGap;
use super::losses::SurfaceLosses;
use super::phase::{EnthalpyModel, PhaseChange};
use super::property::TempFunction;
use crate::geometry::{Bed, for_each_pair};
use rayon::prelude::*;
use serde::Serialize;

/// Thermal constants of the grains (SI).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThermalMaterial {
    pub density_kg_per_m3: f64,
    pub specific_heat_j_per_kg_k: TempFunction,
    pub conductivity_w_per_m_k: TempFunction,
    /// `None`: the `phase_change` effect is off.
    pub phase: Option<PhaseChange>,
}

/// Solid contact conduction (the `contact_conduction` effect).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ContactConduction {
    pub law: ConductanceLaw,
    pub radius: ContactRadiusModel,
}

/// The bottom boundary.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Bottom {
    Adiabatic,
    /// The floor (the layer below) held at a temperature [K]; it exchanges
    /// heat with the particles touching it or within the gas cutoff.
    Fixed { temperature_k: f64 },
}

/// What the network is built with; an effect that is off is `None`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NetworkParams {
    pub contact: Option<ContactConduction>,
    pub gas: Option<GasGap>,
    pub losses: SurfaceLosses,
    pub bottom: Bottom,
    /// Temperature at which the gas-path solid resistance is evaluated [K].
    pub reference_temperature_k: f64,
    /// Spacing of the vertical rays that find each particle's exposed area [m].
    pub exposed_area_ray_spacing_m: f64,
}

/// A link between two particles (by index in the bed and by id).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    pub i: u32,
    pub j: u32,
    pub id_i: u32,
    pub id_j: u32,
    /// Radius of the solid contact; part 2 replaces it by the neck radius [m].
    pub contact_radius_m: f64,
    /// Conductance of the gas path [W/K].
    pub gas_conductance_w_per_k: f64,
}

/// Links and per-particle boundary data of a network.
#[derive(Clone, Debug, Default)]
pub struct Parts {
    pub links: Vec<Link>,
    pub floor_contact_radius_m: Vec<f64>,
    pub floor_gas_conductance_w_per_k: Vec<f64>,
    pub exposed_area_m2: Vec<f64>,
}

/// The bed as a thermal network; particle `i` of the network is slot `i`
/// of `bed`.
#[derive(Clone, Debug)]
pub struct ThermalSystem {
    /// The spheres: ids, centres, radii and the periodic box.
    pub bed: Bed,
    pub material: ThermalMaterial,
    pub params: NetworkParams,
    pub mass_kg: Vec<f64>,
    pub links: Vec<Link>,
    /// Solid contact radius with the floor, per particle (0: none) [m].
    pub floor_contact_radius_m: Vec<f64>,
    /// Gas-path conductance to the floor, per particle [W/K].
    pub floor_gas_conductance_w_per_k: Vec<f64>,
    /// Area exposed to the gas above the bed, per particle [m²].
    pub exposed_area_m2: Vec<f64>,
    /// Adjacency: for particle i, `adjacency[adjacency_start[i]..adjacency_start[i+1]]`
    /// lists (link index, other particle), by increasing link index.
    pub adjacency_start: Vec<usize>,
    pub adjacency: Vec<(u32, u32)>,
}

impl ThermalSystem {
    /// Builds the network of a bed: masses, links within the contact or gas
    /// cutoff (minimum image across the periodic sides), floor links, and
    /// exposed areas. The bed must satisfy the invariants of [`Bed`]
    /// (checked here: [`Bed::validate`]).
    pub fn build(bed: Bed, material: ThermalMaterial, params: NetworkParams) -> Result<Self, ThermalError> {
        bed.validate().map_err(|e| ThermalError::InvalidBed { message: e.to_string() })?;
        let n = bed.len();
        let k_ref = material.conductivity_w_per_m_k.value(params.reference_temperature_k);
        let cutoff = |ri: f64, rj: f64| match &params.gas {
            Some(g) => g.cutoff_distance_m(ri, rj),
            None => ri + rj,
        };
        // Each pair's link (its gas-gap quadrature is the cost) from the pair
        // alone, in parallel; `collect` keeps the pairs' order.
        let near = near_pairs(&bed, cutoff)?;
        let links: Vec<Link> = near
            .par_iter()
            .with_min_len(PAIR_CHUNK)
            .filter_map(|&(i, j, d)| {
                let (ri, rj) = (bed.radii_m[i], bed.radii_m[j]);
                let contact_radius_m = params.contact.map_or(0.0, |c| c.radius.contact_radius_m(ri, rj, d));
                let gas_conductance_w_per_k = params.gas.map_or(0.0, |g| g.pair_conductance_w_per_k(ri, rj, d, k_ref, k_ref));
                (contact_radius_m > 0.0 || gas_conductance_w_per_k > 0.0)
                    .then(|| Link { i: i as u32, j: j as u32, id_i: bed.ids[i], id_j: bed.ids[j], contact_radius_m, gas_conductance_w_per_k })
            })
            .collect();
        let (mut floor_contact_radius_m, mut floor_gas_conductance_w_per_k) = (vec![0.0; n], vec![0.0; n]);
        if let Bottom::Fixed { .. } = params.bottom {
            let (centres, radii) = (&bed.centres_m, &bed.radii_m);
            floor_contact_radius_m.par_iter_mut().zip(floor_gas_conductance_w_per_k.par_iter_mut()).enumerate().with_min_len(PAIR_CHUNK).for_each(
                |(i, (a, g))| {
                    let (z, r) = (centres[i].z, radii[i]);
                    *a = params.contact.map_or(0.0, |c| c.radius.floor_contact_radius_m(r, r - z));
                    *g = params.gas.map_or(0.0, |gas| gas.floor_conductance_w_per_k(r, z, k_ref));
                },
            );
        }
        let exposed_area_m2 = if params.losses.is_active() {
            super::losses::exposed_areas_m2(&bed, params.exposed_area_ray_spacing_m)
        } else {
            vec![0.0; n]
        };
        let parts = Parts { links, floor_contact_radius_m, floor_gas_conductance_w_per_k, exposed_area_m2 };
        Ok(Self::from_parts(bed, material, params, parts))
    }

    /// A network from given links and boundary data (the links sorted by
    /// (i, j), i < j), e.g. one contact of a prescribed radius. The bed is
    /// taken as it is (not validated). Masses m = ρ · 4/3 · π r³.
    pub fn from_parts(bed: Bed, material: ThermalMaterial, params: NetworkParams, parts: Parts) -> Self {
        let n = bed.len();
        let mass_kg: Vec<f64> =
            bed.radii_m.iter().map(|r| material.density_kg_per_m3 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).collect();
        let Parts { links, floor_contact_radius_m, floor_gas_conductance_w_per_k, exposed_area_m2 } = parts;
        let mut count = vec![0usize; n + 1];
        for l in &links {
            count[l.i as usize + 1] += 1;
            count[l.j as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let adjacency_start = count.clone();
        let mut fill = count;
        let mut adjacency = vec![(0u32, 0u32); 2 * links.len()];
        for (k, l) in links.iter().enumerate() {
            adjacency[fill[l.i as usize]] = (k as u32, l.j);
            fill[l.i as usize] += 1;
            adjacency[fill[l.j as usize]] = (k as u32, l.i);
            fill[l.j as usize] += 1;
        }
        Self {
            bed,
            material,
            params,
            mass_kg,
            links,
            floor_contact_radius_m,
            floor_gas_conductance_w_per_k,
            exposed_area_m2,
            adjacency_start,
            adjacency,
        }
    }

    pub fn len(&self) -> usize {
        self.bed.len()
    }

    pub fn is_empty(&self) -> bool {
        self.bed.is_empty()
    }

    /// The enthalpy model of the material, with T_ref.
    pub fn enthalpy_model(&self, reference_temperature_k: f64) -> EnthalpyModel {
        EnthalpyModel {
            specific_heat_j_per_kg_k: self.material.specific_heat_j_per_kg_k.clone(),
            phase: self.material.phase.clone(),
            reference_temperature_k,
        }
    }

    /// Number of links with a solid contact.
    pub fn contact_count(&self) -> usize {
        self.links.iter().filter(|l| l.contact_radius_m > 0.0).count()
    }
}

/// Pairs (or particles) per parallel task of the network's build (fixed,
/// never derived from the thread count).
const PAIR_CHUNK: usize = 256;

/// Pairs (i, j, d) of bed slots, i < j, whose centre distance d (minimum
/// image across the periodic sides) is below `cutoff(r_i, r_j)`, sorted by
/// (i, j): the shared pair search [`for_each_pair`] of the (valid) bed, with
/// the largest surface gap any pair can have under the cutoff, keeping only
/// the pairs within each pair's own cutoff (not the whole list of
/// [`ContactPairs`](crate::geometry::ContactPairs), 40 bytes a pair, which
/// was the largest allocation of the heat stage).
fn near_pairs(bed: &Bed, cutoff: impl Fn(f64, f64) -> f64) -> Result<Vec<(usize, usize, f64)>, ThermalError> {
    if bed.is_empty() {
        return Ok(Vec::new());
    }
    let r_max = bed.max_radius_m();
    // A margin of 1e-9 r_max keeps pairs at the cutoff against the rounding of the gap.
    let gap_cutoff = (cutoff(r_max, r_max) - 2.0 * r_max).max(0.0) + 1e-9 * r_max;
    let mut out = Vec::new();
    for_each_pair(bed, gap_cutoff, |a, b, separation, _gap| {
        let d = separation.norm();
        if d < cutoff(bed.radii_m[a], bed.radii_m[b]) {
            out.push((a.min(b), a.max(b), d));
        }
    })
    .map_err(|e| ThermalError::InvalidBed { message: e.to_string() })?;
    out.sort_by(|x, y| (x.0, x.1).cmp(&(y.0, y.1)));
    Ok(out)
}
