//! Two spheres joined by one contact of a given radius, contact conduction
//! only: the `pbfsim heat pair` look-up and the analytic check of the
//! kernels; and the simple cubic chain of the steady k_eff check.

use super::ThermalError;
use super::conductance::{ConductanceLaw, ContactRadiusModel};
use super::integrate::{RunParams, Scheme, run};
use super::losses::SurfaceLosses;
use super::phase::PhaseState;
use super::source::LaserSource;
use super::system::{Bottom, ContactConduction, Link, NetworkParams, Parts, ThermalMaterial, ThermalSystem};
use crate::geometry::{Bed, PeriodicBox, Vec3};

/// The pair and how to integrate it.
#[derive(Clone, Debug, PartialEq)]
pub struct PairParams {
    pub radius_1_m: f64,
    pub radius_2_m: f64,
    pub contact_radius_m: f64,
    pub t1_k: f64,
    pub t2_k: f64,
    pub end_time_s: f64,
    pub output_interval_s: f64,
    pub scheme: Scheme,
    pub time_step_s: Option<f64>,
    pub law: ConductanceLaw,
}

/// Temperatures at one output time.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PairSample {
    pub time_s: f64,
    pub t1_k: f64,
    pub t2_k: f64,
}

/// The network of the pair (no phase change, no losses, adiabatic).
pub fn pair_system(material: &ThermalMaterial, p: &PairParams) -> ThermalSystem {
    let (r1, r2) = (p.radius_1_m, p.radius_2_m);
    let bed = Bed {
        ids: vec![0, 1],
        centres_m: vec![Vec3::new(0.0, 0.0, r1), Vec3::new(r1 + r2, 0.0, r1)],
        radii_m: vec![r1, r2],
        periodic: PeriodicBox::new(100.0 * (r1 + r2), 100.0 * (r1 + r2)),
    };
    let params = NetworkParams {
        contact: Some(ContactConduction { law: p.law, radius: ContactRadiusModel::Lens }),
        gas: None,
        losses: SurfaceLosses { ambient_temperature_k: p.t1_k, convection_w_per_m2_k: None, emissivity: None },
        bottom: Bottom::Adiabatic,
        reference_temperature_k: p.t1_k,
        exposed_area_ray_spacing_m: r1.min(r2),
    };
    let links = vec![Link { i: 0, j: 1, id_i: 0, id_j: 1, contact_radius_m: p.contact_radius_m, gas_conductance_w_per_k: 0.0 }];
    let parts = Parts { links, floor_contact_radius_m: vec![0.0; 2], floor_gas_conductance_w_per_k: vec![0.0; 2], exposed_area_m2: vec![0.0; 2] };
    let mut material = material.clone();
    material.phase = None;
    ThermalSystem::from_parts(bed, material, params, parts)
}

/// Runs the pair; one sample per output time, t = 0 first.
pub fn run_pair(material: &ThermalMaterial, p: &PairParams) -> Result<Vec<PairSample>, ThermalError> {
    for (key, v) in [("radius_um", p.radius_1_m), ("radius2_um", p.radius_2_m), ("contact_radius_um", p.contact_radius_m), ("t1_k", p.t1_k), ("t2_k", p.t2_k), ("dt_out_s", p.output_interval_s)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(ThermalError::InvalidParam { key: key.into(), value: v.to_string(), allowed: "must be a finite number > 0".into() });
        }
    }
    if !(p.end_time_s.is_finite() && p.end_time_s >= 0.0) {
        return Err(ThermalError::InvalidParam { key: "t_end_s".into(), value: p.end_time_s.to_string(), allowed: "must be a finite number >= 0".into() });
    }
    if p.contact_radius_m > p.radius_1_m.min(p.radius_2_m) {
        return Err(ThermalError::InvalidParam {
            key: "contact_radius_um".into(),
            value: p.contact_radius_m.to_string(),
            allowed: format!("must not exceed the smaller radius {} m", p.radius_1_m.min(p.radius_2_m)),
        });
    }
    if let Some(dt) = p.time_step_s.filter(|dt| !(dt.is_finite() && *dt > 0.0)) {
        return Err(ThermalError::InvalidParam { key: "time_step_s".into(), value: dt.to_string(), allowed: "must be a finite number > 0".into() });
    }
    let sys = pair_system(material, p);
    let initial = [PhaseState { temperature_k: p.t1_k, melt_fraction: 0.0 }, PhaseState { temperature_k: p.t2_k, melt_fraction: 0.0 }];
    let rp = RunParams {
        scheme: p.scheme,
        end_time_s: p.end_time_s,
        output_interval_s: p.output_interval_s,
        safety: 0.5,
        implicit_step_factor: 10.0,
        time_step_s: p.time_step_s,
        reference_temperature_k: p.t1_k,
        max_steps: 100_000_000,
    };
    let mut out = Vec::new();
    run(&sys, &LaserSource::off(), &initial, &rp, &mut |f| {
        out.push(PairSample { time_s: f.time_s, t1_k: f.states[0].temperature_k, t2_k: f.states[1].temperature_k });
    })?;
    Ok(out)
}

/// The analytic pair with constant c_p and k (REFERENCE: two lumped bodies
/// through one conductance H): ΔT(t) = ΔT₀ exp(−H t (1/C₁ + 1/C₂)), with
/// C₁T₁ + C₂T₂ conserved.
pub fn analytic_pair(c1_j_per_k: f64, c2_j_per_k: f64, h_w_per_k: f64, t1_k: f64, t2_k: f64, time_s: f64) -> (f64, f64) {
    let mean = (c1_j_per_k * t1_k + c2_j_per_k * t2_k) / (c1_j_per_k + c2_j_per_k);
    let d = (t1_k - t2_k) * libm::exp(-h_w_per_k * time_s * (1.0 / c1_j_per_k + 1.0 / c2_j_per_k));
    (mean + d * c2_j_per_k / (c1_j_per_k + c2_j_per_k), mean - d * c1_j_per_k / (c1_j_per_k + c2_j_per_k))
}

/// A vertical simple cubic chain of `n` spheres of radius `r` on a floor held
/// at `t_floor_k`, every link (and the floor contact) of contact radius `a`
/// (Batchelor & O'Brien), no gas, no losses, no phase change: heated at the
/// top and cooled through the floor, its steady gradient gives
/// k_eff = H/(2R), H = 2 k_s a (G. K. Batchelor, R. W. O'Brien, *Thermal or
/// electrical conduction through a granular material*, Proc. R. Soc. Lond. A
/// 355 (1977) 313–333, doi:10.1098/rspa.1977.0100), since each cell of side
/// 2R carries the flux through one contact.
pub fn chain_system(material: &ThermalMaterial, n: usize, r: f64, a: f64, t_floor_k: f64) -> ThermalSystem {
    let bed = Bed {
        ids: (0..n as u32).collect(),
        centres_m: (0..n).map(|k| Vec3::new(0.0, 0.0, r + 2.0 * r * k as f64)).collect(),
        radii_m: vec![r; n],
        periodic: PeriodicBox::new(1.0, 1.0),
    };
    let links = (1..n)
        .map(|k| Link { i: k as u32 - 1, j: k as u32, id_i: k as u32 - 1, id_j: k as u32, contact_radius_m: a, gas_conductance_w_per_k: 0.0 })
        .collect();
    let mut floor = vec![0.0; n];
    if let Some(f) = floor.first_mut() {
        *f = a;
    }
    let params = NetworkParams {
        contact: Some(ContactConduction { law: ConductanceLaw::BatchelorOBrien, radius: ContactRadiusModel::Lens }),
        gas: None,
        losses: SurfaceLosses { ambient_temperature_k: t_floor_k, convection_w_per_m2_k: None, emissivity: None },
        bottom: Bottom::Fixed { temperature_k: t_floor_k },
        reference_temperature_k: t_floor_k,
        exposed_area_ray_spacing_m: r,
    };
    let parts = Parts { links, floor_contact_radius_m: floor, floor_gas_conductance_w_per_k: vec![0.0; n], exposed_area_m2: vec![0.0; n] };
    let mut material = material.clone();
    material.phase = None;
    ThermalSystem::from_parts(bed, material, params, parts)
}
