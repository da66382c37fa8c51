//! The one bed of spheres of pbfsim: ids, centres and radii in a box periodic
//! in x and y above the floor `z = 0`, validated in one place.

use serde::{Deserialize, Serialize};

use super::{PeriodicBox, Vec3, FLOOR_Z_M};

/// A bed that is not acceptable, naming the particle where there is one.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BedError {
    /// A box period is not a finite number > 0.
    #[error("box period `{key}` = {value} m is not a finite number > 0")]
    InvalidBox {
        /// `box_x_m` or `box_y_m`.
        key: &'static str,
        value: f64,
    },
    /// The per-particle arrays differ in length.
    #[error("ids ({ids}), centres ({centres}) and radii ({radii}) differ in length")]
    LengthMismatch { ids: usize, centres: usize, radii: usize },
    /// One particle is invalid.
    #[error("particle id {particle_id} (index {index}): {fault}")]
    Particle {
        /// Id of the offending particle.
        particle_id: u32,
        /// Its slot in the bed arrays.
        index: usize,
        /// What is wrong with it.
        fault: ParticleFault,
    },
}

/// What is wrong with one particle of a bed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParticleFault {
    #[error("centre {centre_m:?} m is not finite")]
    NonFiniteCentre { centre_m: [f64; 3] },
    #[error("radius {radius_m} m is not a finite number > 0")]
    BadRadius { radius_m: f64 },
    #[error("diameter {diameter_m} m is not below the smaller box period {period_m} m")]
    WiderThanBox { diameter_m: f64, period_m: f64 },
    #[error("centre {centre_m:?} m is outside the box [0, {box_x_m}) × [0, {box_y_m}) × [0, ∞) m")]
    OutsideBox { centre_m: [f64; 3], box_x_m: f64, box_y_m: f64 },
    #[error("particle id appears more than once")]
    DuplicateId,
}

/// A bed of spheres, periodic in x and y, above the floor at `z = 0`.
///
/// Invariants (checked by [`Bed::new`] and [`Bed::validate`]): the arrays have
/// one entry per particle; ids are unique; centres are finite, x and y in the
/// box, z at or above the floor; radii finite and > 0 with `2r` below the
/// smaller period (so a sphere never overlaps its own periodic image).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Bed {
    /// Particle ids (unique).
    pub ids: Vec<u32>,
    /// Sphere centres (m).
    pub centres_m: Vec<Vec3>,
    /// Sphere radii (m).
    pub radii_m: Vec<f64>,
    /// The lateral periods.
    pub periodic: PeriodicBox,
}

impl Bed {
    /// A validated bed.
    pub fn new(ids: Vec<u32>, centres_m: Vec<Vec3>, radii_m: Vec<f64>, periodic: PeriodicBox) -> Result<Self, BedError> {
        let bed = Self { ids, centres_m, radii_m, periodic };
        bed.validate()?;
        Ok(bed)
    }

    /// A validated bed from centres anywhere laterally, in the given order:
    /// finite x and y are wrapped into the box ([`PeriodicBox::wrap`], which
    /// keeps in-range coordinates bit for bit).
    pub fn wrapped(ids: Vec<u32>, mut centres_m: Vec<Vec3>, radii_m: Vec<f64>, periodic: PeriodicBox) -> Result<Self, BedError> {
        if periodic.is_valid() {
            for c in centres_m.iter_mut().filter(|c| c.is_finite()) {
                *c = periodic.wrap(*c);
            }
        }
        Self::new(ids, centres_m, radii_m, periodic)
    }

    /// A validated bed from centres anywhere laterally: x and y are wrapped
    /// into the box first, then the particles are sorted by id.
    pub fn wrapped_sorted(ids: Vec<u32>, centres_m: Vec<Vec3>, radii_m: Vec<f64>, periodic: PeriodicBox) -> Result<Self, BedError> {
        if ids.len() != centres_m.len() || ids.len() != radii_m.len() {
            return Err(BedError::LengthMismatch { ids: ids.len(), centres: centres_m.len(), radii: radii_m.len() });
        }
        if !periodic.is_valid() {
            Self { ids: vec![], centres_m: vec![], radii_m: vec![], periodic }.validate()?;
        }
        let mut order: Vec<usize> = (0..ids.len()).collect();
        order.sort_by_key(|&i| ids[i]);
        let bed = Self {
            ids: order.iter().map(|&i| ids[i]).collect(),
            centres_m: order.iter().map(|&i| if centres_m[i].is_finite() { periodic.wrap(centres_m[i]) } else { centres_m[i] }).collect(),
            radii_m: order.iter().map(|&i| radii_m[i]).collect(),
            periodic,
        };
        bed.validate()?;
        Ok(bed)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True for a bed without particles.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Height of the floor (m).
    pub const fn floor_z_m(&self) -> f64 {
        FLOOR_Z_M
    }

    /// Largest radius (m); 0 for an empty bed.
    pub fn max_radius_m(&self) -> f64 {
        self.radii_m.iter().copied().fold(0.0, f64::max)
    }

    /// Highest sphere top `z + r` (m); the floor for an empty bed.
    pub fn top_z_m(&self) -> f64 {
        self.centres_m.iter().zip(&self.radii_m).map(|(c, r)| c.z + r).fold(FLOOR_Z_M, f64::max)
    }

    /// Checks the invariants of [`Bed`]; the first fault found is reported
    /// (box, then lengths, then particles in slot order, then duplicate ids).
    pub fn validate(&self) -> Result<(), BedError> {
        let PeriodicBox { box_x_m, box_y_m } = self.periodic;
        for (key, value) in [("box_x_m", box_x_m), ("box_y_m", box_y_m)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(BedError::InvalidBox { key, value });
            }
        }
        let n = self.ids.len();
        if self.centres_m.len() != n || self.radii_m.len() != n {
            return Err(BedError::LengthMismatch { ids: n, centres: self.centres_m.len(), radii: self.radii_m.len() });
        }
        let fault = |index: usize, fault: ParticleFault| Err(BedError::Particle { particle_id: self.ids[index], index, fault });
        let period_m = self.periodic.min_period_m();
        for i in 0..n {
            let (c, r) = (self.centres_m[i], self.radii_m[i]);
            if !(r.is_finite() && r > 0.0) {
                return fault(i, ParticleFault::BadRadius { radius_m: r });
            }
            if 2.0 * r >= period_m {
                return fault(i, ParticleFault::WiderThanBox { diameter_m: 2.0 * r, period_m });
            }
            if !c.is_finite() {
                return fault(i, ParticleFault::NonFiniteCentre { centre_m: c.to_array() });
            }
            if !self.periodic.contains_lateral(c) || c.z < FLOOR_Z_M {
                return fault(i, ParticleFault::OutsideBox { centre_m: c.to_array(), box_x_m, box_y_m });
            }
        }
        let mut ids: Vec<(u32, usize)> = self.ids.iter().copied().zip(0..).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0].0 == w[1].0) {
            return fault(w[1].1, ParticleFault::DuplicateId);
        }
        Ok(())
    }

    /// Slot of each id, for looking up the particles of a [`super::ContactPairs`] entry:
    /// `IdSlots::slot(id)` by binary search over the ids sorted once.
    pub fn id_slots(&self) -> IdSlots {
        let mut v: Vec<(u32, u32)> = self.ids.iter().copied().zip(0u32..).collect();
        v.sort_unstable();
        IdSlots { sorted: v }
    }
}

/// Id → slot look-up of a bed (see [`Bed::id_slots`]).
#[derive(Clone, Debug)]
pub struct IdSlots {
    sorted: Vec<(u32, u32)>,
}

impl IdSlots {
    /// Slot of particle `id`, if the bed has it.
    pub fn slot(&self, id: u32) -> Option<usize> {
        self.sorted.binary_search_by_key(&id, |e| e.0).ok().map(|k| self.sorted[k].1 as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two() -> Bed {
        Bed {
            ids: vec![7, 3],
            centres_m: vec![Vec3::new(1e-4, 1e-4, 5e-5), Vec3::new(3e-4, 2e-4, 6e-5)],
            radii_m: vec![4e-5, 5e-5],
            periodic: PeriodicBox::new(6e-4, 5e-4),
        }
    }

    fn particle_fault(b: &Bed) -> (u32, ParticleFault) {
        match b.validate() {
            Err(BedError::Particle { particle_id, fault, .. }) => (particle_id, fault),
            other => panic!("expected a particle fault, got {other:?}"),
        }
    }

    #[test]
    fn valid_bed_and_id_lookup() {
        let b = two();
        b.validate().unwrap();
        let s = b.id_slots();
        assert_eq!((s.slot(7), s.slot(3), s.slot(4)), (Some(0), Some(1), None));
        assert_eq!(b.max_radius_m(), 5e-5);
        assert_eq!(b.top_z_m(), 6e-5 + 5e-5);
    }

    #[test]
    fn each_fault_names_the_particle() {
        let mut b = two();
        b.centres_m[1].x = f64::NAN;
        assert!(matches!(particle_fault(&b), (3, ParticleFault::NonFiniteCentre { .. })));
        let mut b = two();
        b.radii_m[0] = -1e-5;
        assert_eq!(particle_fault(&b), (7, ParticleFault::BadRadius { radius_m: -1e-5 }));
        let mut b = two();
        b.radii_m[0] = 2.6e-4;
        assert!(matches!(particle_fault(&b), (7, ParticleFault::WiderThanBox { .. })));
        let mut b = two();
        b.centres_m[1].y = 5e-4;
        assert!(matches!(particle_fault(&b), (3, ParticleFault::OutsideBox { .. })));
        let mut b = two();
        b.centres_m[0].z = -1e-6;
        assert!(matches!(particle_fault(&b), (7, ParticleFault::OutsideBox { .. })));
        let mut b = two();
        b.ids[1] = 7;
        assert_eq!(particle_fault(&b), (7, ParticleFault::DuplicateId));
        let mut b = two();
        b.radii_m.pop();
        assert_eq!(b.validate(), Err(BedError::LengthMismatch { ids: 2, centres: 2, radii: 1 }));
        let mut b = two();
        b.periodic.box_y_m = 0.0;
        assert_eq!(b.validate(), Err(BedError::InvalidBox { key: "box_y_m", value: 0.0 }));
        let msg = particle_fault(&{
            let mut b = two();
            b.radii_m[1] = f64::NAN;
            b
        });
        assert_eq!(msg.0, 3);
    }

    #[test]
    fn wrapped_wraps_and_keeps_the_order() {
        let b = Bed::wrapped(
            vec![9, 2],
            vec![Vec3::new(-1e-4, 7e-4, 1e-4), Vec3::new(1e-4, 1e-4, 1e-4)],
            vec![5e-5, 5e-5],
            PeriodicBox::new(6e-4, 6e-4),
        )
        .unwrap();
        assert_eq!(b.ids, vec![9, 2]);
        assert_eq!(b.centres_m[1], Vec3::new(1e-4, 1e-4, 1e-4));
        assert!((b.centres_m[0].x - 5e-4).abs() < 1e-15 && (b.centres_m[0].y - 1e-4).abs() < 1e-15);
        let bad = Bed::wrapped(vec![1], vec![Vec3::new(0.0, 0.0, 1e-4)], vec![5e-5], PeriodicBox::new(0.0, 6e-4));
        assert_eq!(bad, Err(BedError::InvalidBox { key: "box_x_m", value: 0.0 }));
    }

    #[test]
    fn wrapped_sorted_wraps_and_sorts() {
        let b = Bed::wrapped_sorted(
            vec![9, 2],
            vec![Vec3::new(-1e-4, 7e-4, 1e-4), Vec3::new(1e-4, 1e-4, 1e-4)],
            vec![5e-5, 5e-5],
            PeriodicBox::new(6e-4, 6e-4),
        )
        .unwrap();
        assert_eq!(b.ids, vec![2, 9]);
        assert!((b.centres_m[1].x - 5e-4).abs() < 1e-15 && (b.centres_m[1].y - 1e-4).abs() < 1e-15);
    }
}
