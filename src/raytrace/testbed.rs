//! Test beds for validation, figures and benchmarks (not a packing model: the
//! `pack` stage produces the real beds).
//!
//! - [`random_sequential_addition`]: non-overlapping spheres placed at random
//!   positions, each accepted if it overlaps no earlier sphere (Widom 1966,
//!   J. Chem. Phys. 44:3888). Saturates near a solid fraction of 0.38 for
//!   monodisperse spheres, below a real powder bed (≈0.46), but it is
//!   isotropic and has no lattice channels.
//! - [`simple_cubic_bed`]: a simple cubic lattice, for exact geometric cases.

use crate::geometry::{Bed, PeriodicBox, SphereInsertion, Vec3};
use serde::{Deserialize, Serialize};

use super::OpticalBed;
use crate::rng;

/// Parameters of a random-sequential-addition bed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RsaBedParams {
    /// Box period along `x` [m].
    pub box_x_m: f64,
    /// Box period along `y` [m].
    pub box_y_m: f64,
    /// Layer height [m]: spheres lie in `z ∈ [r, height − r]`.
    pub height_m: f64,
    /// Mean sphere radius [m].
    pub radius_m: f64,
    /// Relative half-width of the uniform radius distribution, `r ∈ r̄ (1 ± spread)`.
    pub radius_spread: f64,
    /// Solid fraction at which placement stops.
    pub target_solid_fraction: f64,
    /// Placement attempts before giving up short of the target.
    pub max_attempts: u64,
    /// Seed of the placement streams `(seed, "raytrace/testbed", 0, attempt)`.
    pub seed: u64,
}

/// Solid fraction `Σ (4/3)π r³ / (Lx Ly H)` of `bed` over a layer of height `height_m`.
pub fn solid_fraction(bed: &Bed, height_m: f64) -> f64 {
    let v: f64 = bed.radii_m.iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r).sum();
    v / (bed.periodic.box_x_m * bed.periodic.box_y_m * height_m)
}

/// A bed of non-overlapping spheres by random sequential addition: attempt
/// `k` draws the radius and the centre from its own stream and keeps the
/// sphere where it fits ([`SphereInsertion`], shared with the `pack`
/// insertion column), until the target solid fraction or `max_attempts`.
/// The bed has no overlaps, so it is returned as a union ([`OpticalBed::union`]).
///
/// # Panics
/// If the parameters give an invalid bed (a box period not > 0, or a
/// diameter not below it): these are test beds from fixed parameters.
pub fn random_sequential_addition(p: &RsaBedParams) -> OpticalBed {
    let r_max = p.radius_m * (1.0 + p.radius_spread);
    let mut spheres = SphereInsertion::new(PeriodicBox::new(p.box_x_m, p.box_y_m), 2.0 * r_max);
    let target_volume = p.target_solid_fraction * p.box_x_m * p.box_y_m * p.height_m;
    let mut volume = 0.0;
    for attempt in 0..p.max_attempts {
        if volume >= target_volume {
            break;
        }
        let mut g = rng::stream(p.seed, "raytrace/testbed", 0, attempt);
        let r = p.radius_m * (1.0 + p.radius_spread * (2.0 * g.uniform() - 1.0));
        if p.height_m < 2.0 * r {
            continue;
        }
        let c = Vec3::new(g.uniform() * p.box_x_m, g.uniform() * p.box_y_m, g.uniform_in(r, p.height_m - r));
        if spheres.try_place(c, r) {
            volume += 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        }
    }
    let (centres, radii_m) = spheres.into_spheres();
    let ids = (0..radii_m.len() as u32).collect();
    OpticalBed::union(Bed::wrapped(ids, centres, radii_m, PeriodicBox::new(p.box_x_m, p.box_y_m)).expect("valid test-bed parameters"))
}

/// A simple cubic lattice of `nx × ny × layers` spheres of radius `radius_m`
/// with centre spacing `spacing_m`, the lowest layer resting on `z = 0`; the box
/// is `nx·s × ny·s`. Ids are the indices.
///
/// # Panics
/// If the parameters give an invalid bed (see [`random_sequential_addition`]).
pub fn simple_cubic_bed(nx: usize, ny: usize, layers: usize, radius_m: f64, spacing_m: f64) -> OpticalBed {
    let mut bed = Bed { periodic: PeriodicBox::new(nx as f64 * spacing_m, ny as f64 * spacing_m), ..Default::default() };
    for k in 0..layers {
        for j in 0..ny {
            for i in 0..nx {
                bed.ids.push(bed.radii_m.len() as u32);
                bed.centres_m.push(Vec3::new(
                    (i as f64 + 0.5) * spacing_m,
                    (j as f64 + 0.5) * spacing_m,
                    radius_m + k as f64 * spacing_m,
                ));
                bed.radii_m.push(radius_m);
            }
        }
    }
    bed.validate().expect("valid test-bed parameters");
    OpticalBed::union(bed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rsa_spheres_do_not_overlap_and_reach_the_target() {
        let p = RsaBedParams {
            box_x_m: 1.0,
            box_y_m: 1.0,
            height_m: 0.6,
            radius_m: 0.05,
            radius_spread: 0.2,
            target_solid_fraction: 0.3,
            max_attempts: 200_000,
            seed: 4,
        };
        let optical = random_sequential_addition(&p);
        optical.validate().unwrap();
        let bed = &optical.bed;
        let phi = solid_fraction(bed, p.height_m);
        assert!((0.3..0.31).contains(&phi), "φ = {phi}");
        for i in 0..bed.len() {
            for j in 0..i {
                let d = bed.periodic.separation(bed.centres_m[i], bed.centres_m[j]);
                let rs = bed.radii_m[i] + bed.radii_m[j];
                assert!(d.norm2() >= rs * rs, "{i} {j}");
            }
            assert!(bed.centres_m[i].z >= bed.radii_m[i] && bed.centres_m[i].z <= p.height_m - bed.radii_m[i]);
        }
        assert_eq!(optical, random_sequential_addition(&p));
    }
}
