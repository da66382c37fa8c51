//! The one neighbour-pair list of pbfsim: every pair of particles of a
//! [`Bed`] whose surface gap `h = |c_b − c_a| − r_a − r_b` (minimum image) is
//! at most a cutoff. Pairs are named by particle *ids*, so they survive any
//! reordering of the bed; `h < 0` is an overlap (a contact), `0 ≤ h ≤ cutoff`
//! a near neighbour (for example for gas-gap conduction).

use super::{Bed, CellGrid, CellList, Vec3};

/// One pair of a [`ContactPairs`] list.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactPair {
    /// The smaller id of the two.
    pub id_a: u32,
    /// The larger id.
    pub id_b: u32,
    /// Minimum-image separation `c_b − c_a` (m).
    pub separation_m: Vec3,
    /// Surface gap `|c_b − c_a| − r_a − r_b` (m); negative for an overlap.
    pub gap_m: f64,
}

impl ContactPair {
    /// True for touching or overlapping spheres (`h ≤ 0`).
    pub fn is_contact(&self) -> bool {
        self.gap_m <= 0.0
    }

    /// Overlap `δ = −h` (m), zero for a gap.
    pub fn overlap_m(&self) -> f64 {
        (-self.gap_m).max(0.0)
    }
}

/// Why a pair list could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PairsError {
    #[error("gap cutoff {gap_cutoff_m} m is not a finite number >= 0")]
    BadCutoff { gap_cutoff_m: f64 },
    /// `2 r_max + cutoff` reaches half a period: a pair could meet through
    /// two periodic images, which one list by id pair cannot express.
    #[error("reach 2 r_max + cutoff = {reach_m} m is not below half the smaller box period {half_period_m} m")]
    ReachTooLong { reach_m: f64, half_period_m: f64 },
}

/// Visits every pair of `bed` with a surface gap of at most `gap_cutoff_m`
/// once, found on a [`CellGrid`] of cells `2 r_max + cutoff`: `visit(a, b,
/// separation, gap)` with `a`, `b` the slots of the smaller and the larger id,
/// `separation` the minimum image `c_b − c_a` and `gap` = |separation| − r_a
/// − r_b. The order of the visits is that of the cell search, not sorted.
/// [`ContactPairs::build`] keeps every pair; a caller that needs fewer
/// (the thermal network keeps (slot, slot, distance) of the pairs within
/// its own cutoff) can keep only those instead of the whole list.
pub fn for_each_pair(bed: &Bed, gap_cutoff_m: f64, mut visit: impl FnMut(usize, usize, Vec3, f64)) -> Result<(), PairsError> {
    if !(gap_cutoff_m.is_finite() && gap_cutoff_m >= 0.0) {
        return Err(PairsError::BadCutoff { gap_cutoff_m });
    }
    if bed.is_empty() {
        return Ok(());
    }
    let reach = 2.0 * bed.max_radius_m() + gap_cutoff_m;
    let half_period_m = 0.5 * bed.periodic.min_period_m();
    if !(reach < half_period_m) {
        return Err(PairsError::ReachTooLong { reach_m: reach, half_period_m });
    }
    let z0 = bed.centres_m.iter().map(|c| c.z).fold(f64::INFINITY, f64::min);
    let z1 = bed.centres_m.iter().map(|c| c.z).fold(f64::NEG_INFINITY, f64::max);
    let grid = CellGrid::new(bed.periodic, z0, z1, reach);
    let cells = CellList::build(&grid, &bed.centres_m);
    for (i, &ci) in bed.centres_m.iter().enumerate() {
        grid.for_each_neighbour(grid.coords(ci), |c| {
            for &j in cells.cell(c) {
                let j = j as usize;
                if j == i || bed.ids[j] < bed.ids[i] {
                    continue;
                }
                let d = bed.periodic.separation(bed.centres_m[j], ci);
                let gap = d.norm() - bed.radii_m[i] - bed.radii_m[j];
                if gap <= gap_cutoff_m {
                    visit(i, j, d, gap);
                }
            }
        });
    }
    Ok(())
}

/// Pairs sorted by `(id_a, id_b)` (see the module documentation).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactPairs {
    /// The cutoff the list was built with (m).
    pub gap_cutoff_m: f64,
    pub pairs: Vec<ContactPair>,
}

impl ContactPairs {
    /// All pairs of `bed` with a gap of at most `gap_cutoff_m`, found on a
    /// [`CellGrid`] of cells `2 r_max + cutoff`. `bed` must be valid.
    pub fn build(bed: &Bed, gap_cutoff_m: f64) -> Result<Self, PairsError> {
        let mut pairs = vec![];
        for_each_pair(bed, gap_cutoff_m, |a, b, separation_m, gap_m| {
            pairs.push(ContactPair { id_a: bed.ids[a], id_b: bed.ids[b], separation_m, gap_m });
        })?;
        pairs.sort_unstable_by_key(|p| (p.id_a, p.id_b));
        Ok(Self { gap_cutoff_m, pairs })
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The touching or overlapping pairs.
    pub fn contacts(&self) -> impl Iterator<Item = &ContactPair> {
        self.pairs.iter().filter(|p| p.is_contact())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PeriodicBox;

    /// A random bed (overlaps allowed), ids shuffled so they differ from slots.
    fn random_bed(n: usize, seed: u64) -> Bed {
        let periodic = PeriodicBox::new(1.0e-3, 0.8e-3);
        let mut ids = vec![];
        let (mut c, mut r) = (vec![], vec![]);
        for k in 0..n {
            let mut g = crate::rng::stream(seed, "geometry/test", 0, k as u64);
            ids.push(((k as u64 * 7919) % n as u64) as u32);
            c.push(Vec3::new(g.uniform() * 1.0e-3, g.uniform() * 0.8e-3, g.uniform() * 0.4e-3));
            r.push(g.uniform_in(2.0e-5, 5.0e-5));
        }
        Bed::new(ids, c, r, periodic).unwrap()
    }

    fn brute_force(bed: &Bed, cutoff: f64) -> Vec<(u32, u32, u64)> {
        let (l, n) = (bed.periodic, bed.len());
        let mut v = vec![];
        for i in 0..n {
            for j in 0..n {
                if bed.ids[i] >= bed.ids[j] {
                    continue;
                }
                // Independent minimum image: nearest of the nine images.
                let mut best = f64::INFINITY;
                for sx in [-1.0, 0.0, 1.0] {
                    for sy in [-1.0, 0.0, 1.0] {
                        let d = bed.centres_m[j] - bed.centres_m[i] + Vec3::new(sx * l.box_x_m, sy * l.box_y_m, 0.0);
                        best = best.min(d.norm());
                    }
                }
                let gap = best - bed.radii_m[i] - bed.radii_m[j];
                if gap <= cutoff {
                    v.push((bed.ids[i], bed.ids[j], gap.to_bits()));
                }
            }
        }
        v.sort_unstable();
        v
    }

    #[test]
    fn pairs_equal_a_brute_force_search_across_the_periodic_boundary() {
        for (seed, cutoff) in [(1, 0.0), (2, 2.0e-5), (3, 1.0e-4)] {
            let bed = random_bed(600, seed);
            let pairs = ContactPairs::build(&bed, cutoff).unwrap();
            let want = brute_force(&bed, cutoff);
            let got: Vec<(u32, u32, u64)> = pairs.pairs.iter().map(|p| (p.id_a, p.id_b, p.gap_m.to_bits())).collect();
            // Gaps agree to rounding (the image sum differs from min_image by one rounding).
            assert_eq!(got.len(), want.len(), "seed {seed}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!((g.0, g.1), (w.0, w.1));
                assert!((f64::from_bits(g.2) - f64::from_bits(w.2)).abs() < 1e-15);
            }
            // Some pairs do cross the boundary, so the test exercises it.
            assert!(pairs.pairs.iter().any(|p| p.separation_m.x.abs() > 0.0 && {
                let s = bed.id_slots();
                let (a, b) = (s.slot(p.id_a).unwrap(), s.slot(p.id_b).unwrap());
                (bed.centres_m[b].x - bed.centres_m[a].x).abs() > 0.5e-3
            }));
            assert!(pairs.contacts().all(|p| p.overlap_m() >= 0.0 && p.gap_m <= 0.0));
        }
    }

    #[test]
    fn two_spheres_touching_through_the_corner() {
        let bed = Bed::new(
            vec![5, 1],
            vec![Vec3::new(1.0e-6, 1.0e-6, 5e-5), Vec3::new(1.0e-3 - 1.0e-6, 0.8e-3 - 1.0e-6, 5e-5)],
            vec![5e-5, 5e-5],
            PeriodicBox::new(1.0e-3, 0.8e-3),
        )
        .unwrap();
        let p = ContactPairs::build(&bed, 0.0).unwrap();
        assert_eq!(p.len(), 1);
        let q = p.pairs[0];
        assert_eq!((q.id_a, q.id_b), (1, 5));
        assert!((q.separation_m.x - 2e-6).abs() < 1e-15 && (q.separation_m.y - 2e-6).abs() < 1e-15);
        assert!((q.gap_m - (8f64.sqrt() * 1e-6 - 1e-4)).abs() < 1e-15);
        assert!(matches!(ContactPairs::build(&bed, 1.0e-3), Err(PairsError::ReachTooLong { .. })));
        assert!(matches!(ContactPairs::build(&bed, f64::NAN), Err(PairsError::BadCutoff { .. })));
    }
}
