//! Tallies: per-chunk partial sums, their in-order reduction, and the scan
//! outputs (absorption map, per-position summary, depth profile).

use serde::{Deserialize, Serialize};

use super::tracer::{Counters, RayOutcome, Segment, Sink};

/// One entry of the sparse absorption map.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapEntry {
    /// Beam position index.
    pub position_index: u32,
    /// Particle id (from [`crate::geometry::Bed::ids`]).
    pub particle_id: u32,
    /// Fraction of the beam power at this position absorbed by the particle.
    pub absorbed_fraction: f64,
}

/// Energy ledger of one beam position, fractions of the beam power, each with
/// its Monte Carlo standard error (of the mean over rays; 0 for fewer than 2 rays).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PositionSummary {
    /// Beam position index.
    pub position_index: u32,
    /// Beam axis position `x` on the top plane [m].
    pub x_m: f64,
    /// Beam axis position `y` on the top plane [m].
    pub y_m: f64,
    /// Rays traced.
    pub rays: u64,
    /// Absorbed in particles; exactly the sum of this position's map entries (in map order).
    pub absorbed: f64,
    /// Standard error of `absorbed`.
    pub absorbed_std_err: f64,
    /// Left through the top.
    pub reflected: f64,
    /// Standard error of `reflected`.
    pub reflected_std_err: f64,
    /// Reached the substrate (see [`super::Substrate`]).
    pub transmitted: f64,
    /// Standard error of `transmitted`.
    pub transmitted_std_err: f64,
    /// Remaining weight of rays stopped by the event cap.
    pub capped: f64,
    /// Standard error of `capped`.
    pub capped_std_err: f64,
    /// Energy removed by Russian roulette, destroyed − created (can be negative).
    pub roulette_balance: f64,
    /// Standard error of `roulette_balance`.
    pub roulette_balance_std_err: f64,
}

impl PositionSummary {
    /// `absorbed + reflected + transmitted + capped + roulette_balance − 1`.
    pub fn ledger_error(&self) -> f64 {
        self.absorbed + self.reflected + self.transmitted + self.capped + self.roulette_balance - 1.0
    }
}

/// Absorbed fraction of the beam power in one depth bin of one position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepthBin {
    /// Beam position index.
    pub position_index: u32,
    /// Bin index, 0 at the top of the bed.
    pub bin_index: u32,
    /// Depth of the upper bin edge below the top of the bed [m].
    pub depth_top_m: f64,
    /// Depth of the lower bin edge [m].
    pub depth_bottom_m: f64,
    /// Absorbed fraction of the beam power in the bin.
    pub absorbed_fraction: f64,
}

/// Work counters of a trace.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TraceCounters {
    /// Rays traced.
    pub rays: u64,
    /// Straight path segments (event to event).
    pub segments: u64,
    /// Ray–sphere intersection tests in the grid traversal.
    pub intersection_tests: u64,
}

/// Output of a scan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanTally {
    /// One ledger per beam position, in position order.
    pub positions: Vec<PositionSummary>,
    /// Sparse absorption map sorted by (position_index, particle_id); zero entries omitted.
    pub absorption_map: Vec<MapEntry>,
    /// Absorbed-power depth profile, sorted by (position_index, bin_index), all bins.
    pub depth_profile: Vec<DepthBin>,
    /// Width of the depth bins [m].
    pub depth_bin_m: f64,
    /// Height of the top of the bed, the depth origin [m].
    pub bed_top_z_m: f64,
    /// Work counters.
    pub counters: TraceCounters,
}

impl ScanTally {
    pub(crate) fn new(depth_bin_m: f64, bed_top_z_m: f64) -> Self {
        Self {
            positions: Vec::new(),
            absorption_map: Vec::new(),
            depth_profile: Vec::new(),
            depth_bin_m,
            bed_top_z_m,
            counters: TraceCounters::default(),
        }
    }

    /// Depth profile of position `p` (absorbed fraction per bin).
    pub fn depth_profile_of(&self, p: u32) -> Vec<f64> {
        self.depth_profile.iter().filter(|b| b.position_index == p).map(|b| b.absorbed_fraction).collect()
    }

    /// Map entries of position `p`.
    pub fn map_of(&self, p: u32) -> &[MapEntry] {
        let lo = self.absorption_map.partition_point(|e| e.position_index < p);
        let hi = self.absorption_map.partition_point(|e| e.position_index <= p);
        &self.absorption_map[lo..hi]
    }
}

/// Result of [`super::trace_single_sphere`] (the JSON of `pbfsim absorb sphere`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SphereTally {
    /// Absorption efficiency: absorbed fraction of the rays hitting the projected disk.
    pub q_abs: f64,
    /// Monte Carlo standard error of `q_abs`.
    pub q_abs_std_err: f64,
    /// Fraction leaving with `d_z > 0`.
    pub reflected: f64,
    /// Fraction leaving with `d_z ≤ 0`.
    pub transmitted: f64,
    /// Fraction stopped by the event cap.
    pub capped: f64,
    /// Roulette balance (destroyed − created).
    pub roulette_balance: f64,
    /// Rays traced.
    pub rays: u64,
}

impl SphereTally {
    pub(crate) fn from_moments(m: &Moments, rays: u64) -> Self {
        let (q_abs, q_abs_std_err) = m.mean_se(0, rays);
        Self {
            q_abs,
            q_abs_std_err,
            reflected: m.mean_se(1, rays).0,
            transmitted: m.mean_se(2, rays).0,
            capped: m.mean_se(3, rays).0,
            roulette_balance: m.mean_se(4, rays).0,
            rays,
        }
    }
}

/// Sums and sums of squares of the five ledger terms over rays:
/// absorbed, reflected, transmitted, capped, roulette balance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Moments {
    sum: [f64; 5],
    sum2: [f64; 5],
}

impl Moments {
    #[inline]
    pub fn add(&mut self, o: &RayOutcome) {
        let v = [o.absorbed, o.reflected, o.transmitted, o.capped, o.roulette_balance];
        for (k, x) in v.iter().enumerate() {
            self.sum[k] += x;
            self.sum2[k] += x * x;
        }
    }

    pub fn merge(&mut self, o: &Moments) {
        for k in 0..5 {
            self.sum[k] += o.sum[k];
            self.sum2[k] += o.sum2[k];
        }
    }

    /// Mean over `n` rays and the standard error of the mean,
    /// `sqrt((Σx² − (Σx)²/n) / ((n − 1) n))`.
    pub fn mean_se(&self, k: usize, n: u64) -> (f64, f64) {
        let nf = n as f64;
        let mean = self.sum[k] / nf;
        if n < 2 {
            return (mean, 0.0);
        }
        let var = ((self.sum2[k] - self.sum[k] * mean) / (nf - 1.0)).max(0.0);
        (mean, (var / nf).sqrt())
    }
}

/// Depth bins below the top of the bed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DepthBins {
    z_top_m: f64,
    bin_m: f64,
    count: usize,
}

impl DepthBins {
    /// Bins of width `bin_m` from `z_top` down to `z_bottom` (at least one).
    pub fn new(z_top_m: f64, z_bottom_m: f64, bin_m: f64) -> Self {
        Self { z_top_m, bin_m, count: Self::count_for(z_top_m, z_bottom_m, bin_m) }
    }

    pub fn count_for(z_top_m: f64, z_bottom_m: f64, bin_m: f64) -> usize {
        let c = ((z_top_m - z_bottom_m) / bin_m).ceil();
        if c.is_finite() && c >= 1.0 { c.min(1e12) as usize } else { 1 }
    }

    pub fn count(&self) -> usize {
        self.count
    }

    #[inline]
    fn bin_of(&self, depth: f64) -> usize {
        // `⌊q⌋` for q > 0 is the truncating cast (no libm call); q ≤ 0 and NaN give bin 0.
        let q = depth / self.bin_m;
        if q > 0.0 { (q as usize).min(self.count - 1) } else { 0 }
    }
}

/// Partial sums of one chunk of rays.
pub(crate) struct ChunkAccum {
    dense: Vec<f64>,
    touched: Vec<u32>,
    /// Sparse per-particle sums of the chunk, sorted by particle index.
    pub sparse: Vec<(u32, f64)>,
    pub depth: Vec<f64>,
    bins: DepthBins,
    pub moments: Moments,
    pub counters: Counters,
    pub rays: u64,
}

impl ChunkAccum {
    pub fn new(particles: usize, bins: DepthBins) -> Self {
        Self {
            dense: vec![0.0; particles],
            touched: Vec::new(),
            sparse: Vec::new(),
            depth: vec![0.0; bins.count()],
            bins,
            moments: Moments::default(),
            counters: Counters::default(),
            rays: 0,
        }
    }

    #[inline]
    pub fn add_ray(&mut self, o: &RayOutcome) {
        self.moments.add(o);
        self.rays += 1;
    }

    /// Turns the dense scratch into the sorted sparse list and frees it.
    pub fn finish_chunk(&mut self) {
        // Deposits are positive, so the touched particles are exactly the
        // non-zero slots: scan them in index order when that is cheaper than
        // sorting the touched list (same list either way).
        if self.touched.len() * 16 >= self.dense.len() {
            self.sparse = (0u32..).zip(&self.dense).filter(|(_, v)| **v != 0.0).map(|(i, &v)| (i, v)).collect();
        } else {
            self.touched.sort_unstable();
            self.sparse = self.touched.iter().map(|&i| (i, self.dense[i as usize])).collect();
        }
        self.dense = Vec::new();
        self.touched = Vec::new();
    }
}

impl Sink for ChunkAccum {
    /// Adds `dep` to the particle, and splits it over the depth bins crossed by
    /// the segment exactly: with the segment parametrised by `s ∈ [0, 1]`, the
    /// part absorbed before `s` is `w0 (1 − e^{−αL s})`.
    #[inline]
    fn deposit(&mut self, sphere: u32, seg: Segment) {
        let Segment { w0, dep, z0_m: z0, z1_m: z1, alpha_len } = seg;
        let slot = &mut self.dense[sphere as usize];
        if *slot == 0.0 {
            self.touched.push(sphere);
        }
        *slot += dep;
        let b = self.bins;
        let (da, db) = (b.z_top_m - z0, b.z_top_m - z1);
        let (ka, kb) = (b.bin_of(da), b.bin_of(db));
        if ka == kb || !alpha_len.is_finite() {
            // (An infinite optical depth deposits everything at the segment start.)
            self.depth[ka] += dep;
            return;
        }
        // Bin edges crossed between ka and kb are equally spaced in s, so the
        // transmitted factors form a geometric sequence.
        let (step, first_edge) = if kb > ka { (1isize, (ka + 1) as f64) } else { (-1isize, ka as f64) };
        let ds = b.bin_m / (db - da).abs();
        let s_first = ((first_edge * b.bin_m - da) / (db - da)).clamp(0.0, 1.0);
        let mut e = libm::exp(-alpha_len * s_first);
        let ratio = libm::exp(-alpha_len * ds);
        let mut prev = 0.0;
        let mut k = ka as isize;
        while k != kb as isize {
            let cum = (w0 * (1.0 - e)).min(dep);
            self.depth[k as usize] += (cum - prev).max(0.0);
            prev = cum.max(prev);
            e *= ratio;
            k += step;
        }
        self.depth[kb] += (dep - prev).max(0.0);
    }
}

/// Sums of all chunks of one position, added in chunk order.
pub(crate) struct PositionPartial {
    dense: Vec<f64>,
    seen: Vec<bool>,
    touched: Vec<u32>,
    depth: Vec<f64>,
    moments: Moments,
    counters: Counters,
    rays: u64,
}

impl PositionPartial {
    pub fn new(particles: usize, bins: usize) -> Self {
        Self {
            dense: vec![0.0; particles],
            seen: vec![false; particles],
            touched: Vec::new(),
            depth: vec![0.0; bins],
            moments: Moments::default(),
            counters: Counters::default(),
            rays: 0,
        }
    }

    pub fn add_chunk(&mut self, c: ChunkAccum) {
        for &(i, v) in &c.sparse {
            let i = i as usize;
            if !self.seen[i] {
                self.seen[i] = true;
                self.touched.push(i as u32);
            }
            self.dense[i] += v;
        }
        for (a, b) in self.depth.iter_mut().zip(&c.depth) {
            *a += *b;
        }
        self.moments.merge(&c.moments);
        self.counters.segments += c.counters.segments;
        self.counters.intersection_tests += c.counters.intersection_tests;
        self.rays += c.rays;
    }
}

/// What [`reduce_position`] needs to know about one beam position.
pub(crate) struct PositionContext<'a> {
    /// Beam position index.
    pub index: u32,
    /// Beam axis position on the top plane [m].
    pub xy_m: [f64; 2],
    /// Rays traced at the position.
    pub rays: u64,
    /// Particle ids by bed index.
    pub ids: &'a [u32],
    /// The depth bins of the scan.
    pub bins: &'a DepthBins,
}

/// Appends the summary, map entries and depth bins of the position `ctx` to `tally`.
pub(crate) fn reduce_position(tally: &mut ScanTally, ctx: &PositionContext<'_>, mut part: PositionPartial) {
    let PositionContext { index: p, xy_m: xy, rays, ids, bins } = *ctx;
    let nf = rays as f64;
    part.touched.sort_unstable_by_key(|&i| ids[i as usize]);
    let mut absorbed = 0.0;
    for &i in &part.touched {
        let f = part.dense[i as usize] / nf;
        if f != 0.0 {
            tally.absorption_map.push(MapEntry { position_index: p, particle_id: ids[i as usize], absorbed_fraction: f });
            absorbed += f;
        }
    }
    let m = &part.moments;
    let (_, absorbed_std_err) = m.mean_se(0, rays);
    let (reflected, reflected_std_err) = m.mean_se(1, rays);
    let (transmitted, transmitted_std_err) = m.mean_se(2, rays);
    let (capped, capped_std_err) = m.mean_se(3, rays);
    let (roulette_balance, roulette_balance_std_err) = m.mean_se(4, rays);
    tally.positions.push(PositionSummary {
        position_index: p,
        x_m: xy[0],
        y_m: xy[1],
        rays,
        absorbed,
        absorbed_std_err,
        reflected,
        reflected_std_err,
        transmitted,
        transmitted_std_err,
        capped,
        capped_std_err,
        roulette_balance,
        roulette_balance_std_err,
    });
    for (k, v) in part.depth.iter().enumerate() {
        tally.depth_profile.push(DepthBin {
            position_index: p,
            bin_index: k as u32,
            depth_top_m: k as f64 * bins.bin_m,
            depth_bottom_m: (k + 1) as f64 * bins.bin_m,
            absorbed_fraction: v / nf,
        });
    }
    tally.counters.rays += part.rays;
    tally.counters.segments += part.counters.segments;
    tally.counters.intersection_tests += part.counters.intersection_tests;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_split_is_exact_beer_lambert() {
        // A vertical segment from depth 0.5 to 3.7 bins, αL = 2: bin shares equal
        // w0 (e^{−α s_a} − e^{−α s_b}) at the crossing points.
        let bins = DepthBins::new(10.0, 0.0, 1.0);
        let mut acc = ChunkAccum::new(1, bins);
        let (z0, z1) = (10.0 - 0.5, 10.0 - 3.7);
        let alpha_len = 2.0;
        let w0 = 0.8;
        let dep = w0 * (1.0 - libm::exp(-alpha_len));
        acc.deposit(0, Segment { w0, dep, z0_m: z0, z1_m: z1, alpha_len });
        let l = 3.2;
        let cum = |depth: f64| w0 * (1.0 - libm::exp(-alpha_len * (depth - 0.5) / l));
        let want = [cum(1.0), cum(2.0) - cum(1.0), cum(3.0) - cum(2.0), dep - cum(3.0)];
        for (k, w) in want.iter().enumerate() {
            assert!((acc.depth[k] - w).abs() < 1e-15, "bin {k}: {} vs {w}", acc.depth[k]);
        }
        assert!(acc.depth[4..].iter().all(|&v| v == 0.0));
        let total: f64 = acc.depth.iter().sum();
        assert!((total - dep).abs() < 1e-15);
        // Upward segments split the same way, mirrored.
        let mut up = ChunkAccum::new(1, bins);
        up.deposit(0, Segment { w0, dep, z0_m: z1, z1_m: z0, alpha_len });
        let cum_up = |depth: f64| w0 * (1.0 - libm::exp(-alpha_len * (3.7 - depth) / l));
        assert!((up.depth[3] - cum_up(3.0)).abs() < 1e-15);
        assert!((up.depth[0] - (dep - cum_up(1.0))).abs() < 1e-15);
    }

    #[test]
    fn standard_error_of_a_bernoulli_mean() {
        let mut m = Moments::default();
        let n = 1000;
        for i in 0..n {
            let o = RayOutcome { reflected: if i % 4 == 0 { 1.0 } else { 0.0 }, ..Default::default() };
            m.add(&o);
        }
        let (mean, se) = m.mean_se(1, n);
        assert_eq!(mean, 0.25);
        let want = (0.25f64 * 0.75 * n as f64 / (n as f64 - 1.0) / n as f64).sqrt();
        assert!((se - want).abs() < 1e-15);
    }
}
