//! Spatial index of a periodic bed: a uniform grid traversed by 3D-DDA
//! (Amanatides & Woo 1987, "A fast voxel traversal algorithm for ray
//! tracing", Eurographics '87), plus the overlap neighbour lists.
//!
//! The grid tiles the primary box `[0, Lx) × [0, Ly)` laterally and the slab
//! `[z_bottom, z_top]` vertically. A sphere is registered in every cell its
//! bounding box overlaps *and* that it actually touches (sphere–box test), with
//! the centre of the periodic image that reaches that cell; so a sphere
//! crossing a lateral boundary appears in the cells on both sides. The
//! traversal runs over unwrapped cell indices; the tile offset
//! `⌊i/n⌋·L` is added to the stored centres, so rays cross lateral boundaries
//! seamlessly. The cell size only affects speed, never which hit is found.

use super::tracer::{Counters, Geometry, Neighbour, OutsideEvent};
use super::OpticalBed;
use crate::geometry::{PeriodicBox, Vec3};

/// Target cell edge as a multiple of the mean sphere diameter.
const CELL_PER_DIAMETER: f64 = 1.0;
/// Largest number of cells crossed by one outside segment before the ray is
/// declared lost (a ray running parallel to the substrate in a gap).
const MAX_CELL_STEPS: u32 = 1 << 20;

/// Bits of a packed cell entry holding the image code.
const IMG_BITS: u32 = 4;
/// Largest number of spheres a grid can index (the rest of a 32-bit entry).
pub(crate) const MAX_SPHERES: usize = 1 << (32 - IMG_BITS);

/// A cell entry packed in 4 bytes: `sphere << IMG_BITS | code`; the image `(ix, iy) ∈ {−1, 0, 1}²` of the sphere reaching the cell (in box
/// periods from the primary copy) has code `3 (ix + 1) + (iy + 1)`. A sphere
/// narrower than half the box only ever reaches adjacent images.
#[inline]
fn pack(sphere: u32, img: [i32; 2]) -> u32 {
    debug_assert!((sphere as usize) < MAX_SPHERES && img.iter().all(|v| (-1..=1).contains(v)));
    sphere << IMG_BITS | (3 * (img[0] + 1) + (img[1] + 1)) as u32
}

#[inline]
fn entry_sphere(e: u32) -> u32 {
    e >> IMG_BITS
}

#[inline]
fn entry_code(e: u32) -> usize {
    (e & ((1 << IMG_BITS) - 1)) as usize
}

#[inline]
fn entry_image(e: u32) -> [i32; 2] {
    let code = entry_code(e) as i32;
    [code / 3 - 1, code % 3 - 1]
}

/// Lateral offsets `image · L + tile shift` of the nine image codes, for one
/// tile of the unwrapped traversal (the same rounding as forming `image · L +
/// shift` per entry; with a zero shift they are exactly `image · L`).
#[inline]
fn tile_offsets(box_m: [f64; 2], shift: [f64; 2]) -> [[f64; 2]; 9] {
    let mut t = [[0.0; 2]; 9];
    for (code, o) in t.iter_mut().enumerate() {
        let img = [code as i32 / 3 - 1, code as i32 % 3 - 1];
        *o = [img[0] as f64 * box_m[0] + shift[0], img[1] as f64 * box_m[1] + shift[1]];
    }
    t
}

/// Centre and squared radius of one sphere, as the traversal reads them
/// (kept apart from the 4-byte cell entries so the working set stays in cache).
#[derive(Clone, Copy, Debug)]
struct SphereRecord {
    centre_m: Vec3,
    radius2_m2: f64,
}

/// Uniform grid over a periodic bed.
#[derive(Clone, Debug)]
pub(crate) struct GridIndex {
    periodic: PeriodicBox,
    box_m: [f64; 2],
    n: [i64; 3],
    cell_m: [f64; 3],
    z_lo: f64,
    z_hi: f64,
    cell_start: Vec<u32>,
    /// Packed cell entries (see [`pack`]).
    entries: Vec<u32>,
    /// Centre and squared radius of each sphere.
    spheres: Vec<SphereRecord>,
    /// `image · L` of the nine image codes (the offsets of the primary tile).
    img_off: [[f64; 2]; 9],
    /// Radii by bed index.
    radii: Vec<f64>,
    nb_start: Vec<u32>,
    nbs: Vec<Neighbour>,
}

impl GridIndex {
    /// Builds the grid of a validated bed (whose centres are in the box:
    /// [`crate::geometry::Bed::validate`]).
    pub fn build(optical: &OpticalBed) -> Self {
        let bed = &optical.bed;
        let periodic = bed.periodic;
        let [lx, ly] = periodic.lengths_m();
        let centers: &[Vec3] = &bed.centres_m;
        let radii = bed.radii_m.clone();
        let count = radii.len();
        let (mut z_lo, mut z_hi) = (0.0f64, 0.0f64);
        for (c, &r) in centers.iter().zip(&radii) {
            z_lo = z_lo.min(c.z - r);
            z_hi = z_hi.max(c.z + r);
        }
        let mean_d = if count > 0 { 2.0 * radii.iter().sum::<f64>() / count as f64 } else { lx.min(ly) };
        let mut h = CELL_PER_DIAMETER * mean_d;
        // Keep the grid size proportionate to the particle count.
        let cap = (8 * count).max(4096) as f64;
        let cells_for = |h: f64| (lx / h).max(1.0) * (ly / h).max(1.0) * ((z_hi - z_lo) / h).max(1.0);
        if cells_for(h) > cap {
            h *= libm::cbrt(cells_for(h) / cap);
        }
        let nx = ((lx / h).floor() as i64).max(1);
        let ny = ((ly / h).floor() as i64).max(1);
        let nz = if z_hi > z_lo { (((z_hi - z_lo) / h).ceil() as i64).max(1) } else { 1 };
        let cell_m = [lx / nx as f64, ly / ny as f64, if z_hi > z_lo { (z_hi - z_lo) / nz as f64 } else { 1.0 }];
        let n = [nx, ny, nz];
        let mut grid = Self {
            periodic,
            box_m: [lx, ly],
            n,
            cell_m,
            z_lo,
            z_hi,
            cell_start: vec![0; (nx * ny * nz + 1) as usize],
            entries: Vec::new(),
            spheres: centers.iter().zip(&radii).map(|(&c, r)| SphereRecord { centre_m: c, radius2_m2: r * r }).collect(),
            img_off: tile_offsets([lx, ly], [0.0, 0.0]),
            radii,
            nb_start: vec![0; count + 1],
            nbs: Vec::new(),
        };
        // Count, then fill, over spheres in index order: deterministic layout.
        let mut per_cell: Vec<u32> = vec![0; (nx * ny * nz) as usize];
        for (i, c) in centers.iter().enumerate() {
            grid.for_cells_touching(*c, grid.radii[i], |cell, _| per_cell[cell] += 1);
        }
        let mut acc = 0u32;
        for (k, cnt) in per_cell.iter_mut().enumerate() {
            grid.cell_start[k] = acc;
            acc += *cnt;
            *cnt = 0;
        }
        *grid.cell_start.last_mut().unwrap() = acc;
        grid.entries = vec![0; acc as usize];
        for (i, c) in centers.iter().enumerate() {
            let r = grid.radii[i];
            let mut cells: Vec<(usize, [i32; 2])> = Vec::new();
            grid.for_cells_touching(*c, r, |cell, img| cells.push((cell, img)));
            for (cell, img) in cells {
                let k = grid.cell_start[cell] + per_cell[cell];
                per_cell[cell] += 1;
                grid.entries[k as usize] = pack(i as u32, img);
            }
        }
        grid.build_neighbours(centers, optical.contact_radius_scale);
        grid
    }

    /// Calls `f(cell, image)` for every cell touched by the sphere `(c, r)`,
    /// with the image index of the sphere copy that reaches the cell.
    fn for_cells_touching(&self, c: Vec3, r: f64, mut f: impl FnMut(usize, [i32; 2])) {
        let [nx, ny, nz] = self.n;
        let [hx, hy, hz] = self.cell_m;
        let x0 = ((c.x - r) / hx).floor() as i64;
        let x1 = ((c.x + r) / hx).floor() as i64;
        let y0 = ((c.y - r) / hy).floor() as i64;
        let y1 = ((c.y + r) / hy).floor() as i64;
        let z0 = (((c.z - r - self.z_lo) / hz).floor() as i64).clamp(0, nz - 1);
        let z1 = (((c.z + r - self.z_lo) / hz).floor() as i64).clamp(0, nz - 1);
        for iz in z0..=z1 {
            let bz = axis_gap(c.z, self.z_lo + iz as f64 * hz, hz);
            for iy in y0..=y1 {
                let by = axis_gap(c.y, iy as f64 * hy, hy);
                for ix in x0..=x1 {
                    let bx = axis_gap(c.x, ix as f64 * hx, hx);
                    if bx * bx + by * by + bz * bz > r * r {
                        continue;
                    }
                    let (kx, ky) = (ix.div_euclid(nx), iy.div_euclid(ny));
                    let cell = ((iz * ny + iy.rem_euclid(ny)) * nx + ix.rem_euclid(nx)) as usize;
                    f(cell, [-kx as i32, -ky as i32]);
                }
            }
        }
    }

    fn build_neighbours(&mut self, centers: &[Vec3], contact_radius_scale: Option<f64>) {
        let [lx, ly] = self.box_m;
        let mut all: Vec<Neighbour> = Vec::new();
        for (i, ci) in centers.iter().enumerate() {
            let ri = self.radii[i];
            let mut found: Vec<(u32, [i32; 2])> = Vec::new();
            let mut cells: Vec<(usize, [i32; 2])> = Vec::new();
            self.for_cells_touching(*ci, ri, |cell, img| cells.push((cell, img)));
            for (cell, img_i) in cells {
                // Cell `cell` is reached by image `img_i` of i; shift everything back by it.
                for &e in &self.entries[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize] {
                    let (j, img_e) = (entry_sphere(e), entry_image(e));
                    let img = [img_e[0] - img_i[0], img_e[1] - img_i[1]];
                    if j as usize == i && img == [0, 0] {
                        continue;
                    }
                    let off = image_offset(centers[j as usize], *ci, img, lx, ly);
                    let rs = ri + self.radii[j as usize];
                    if off.dot(off) < rs * rs {
                        found.push((j, img));
                    }
                }
            }
            found.sort_unstable();
            found.dedup();
            for (j, img) in found {
                let offset_m = image_offset(centers[j as usize], *ci, img, lx, ly);
                let rj = self.radii[j as usize];
                let neck_radius2_m2 = match contact_radius_scale {
                    None => f64::INFINITY,
                    Some(scale) => {
                        // Hertz: a² = R* δ at the simulated modulus, times s² at the real one.
                        let overlap = (ri + rj - offset_m.norm()).max(0.0);
                        scale * scale * ri * rj / (ri + rj) * overlap
                    }
                };
                all.push(Neighbour { sphere: j, offset_m, radius_m: rj, neck_radius2_m2 });
            }
            self.nb_start[i + 1] = all.len() as u32;
        }
        self.nbs = all;
    }

    /// Height of the top of the bed (at least the substrate, 0) [m].
    pub fn z_top_m(&self) -> f64 {
        self.z_hi
    }

    /// Lowest point of any particle (at most 0) [m].
    pub fn z_bottom_m(&self) -> f64 {
        self.z_lo
    }

    /// Number of overlapping pairs (each counted once).
    #[cfg(test)]
    pub fn overlap_pairs(&self) -> usize {
        self.nbs.len() / 2
    }

    /// Centre (with the tile shift) and squared radius of the sphere of an entry.
    #[inline]
    fn entry_sphere(&self, e: u32, shift: [f64; 2]) -> (Vec3, f64) {
        let s = self.spheres[entry_sphere(e) as usize];
        let img = entry_image(e);
        (
            Vec3::new(
                s.centre_m.x + (img[0] as f64 * self.box_m[0] + shift[0]),
                s.centre_m.y + (img[1] as f64 * self.box_m[1] + shift[1]),
                s.centre_m.z,
            ),
            s.radius2_m2,
        )
    }

    #[inline]
    fn cell_entries(&self, ix: i64, iy: i64, iz: i64) -> (&[u32], [f64; 2]) {
        let [nx, ny, _] = self.n;
        let cell = ((iz * ny + iy.rem_euclid(ny)) * nx + ix.rem_euclid(nx)) as usize;
        let shift = [ix.div_euclid(nx) as f64 * self.box_m[0], iy.div_euclid(ny) as f64 * self.box_m[1]];
        (&self.entries[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize], shift)
    }
}

/// `⌊v⌋` for finite `v` of moderate size, without a libm call (baseline
/// x86-64 has no rounding instruction).
#[inline]
fn fast_floor(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v { t - 1 } else { t }
}

/// `(i mod n, ⌊i/n⌋)`, with a fast path for `0 ≤ i < n`.
#[inline]
fn split_index(i: i64, n: i64) -> (i64, i64) {
    if (0..n).contains(&i) { (i, 0) } else { (i.rem_euclid(n), i.div_euclid(n)) }
}

/// `c_j + image·L − c_i`: the offset from centre `ci` to the periodic image
/// `img` of centre `cj` (each lateral component as `(c_j + k L) − c_i`).
#[inline]
fn image_offset(cj: Vec3, ci: Vec3, img: [i32; 2], lx: f64, ly: f64) -> Vec3 {
    Vec3::new(cj.x + img[0] as f64 * lx - ci.x, cj.y + img[1] as f64 * ly - ci.y, cj.z - ci.z)
}

/// Distance from `v` to the interval `[lo, lo + h]` (0 inside).
#[inline]
fn axis_gap(v: f64, lo: f64, h: f64) -> f64 {
    if v < lo {
        lo - v
    } else if v > lo + h {
        v - lo - h
    } else {
        0.0
    }
}

/// Entering distance of a ray outside the particles into a sphere, or `None`.
/// A ray whose origin lies (numerically) inside a sphere other than the one it
/// left and moves inward enters at `t = 0`. Uses the cancellation-free root
/// `t₁ = c / (−b + √(b² − c))`.
#[inline]
fn entry_distance(o: Vec3, d: Vec3, c: Vec3, r2: f64) -> Option<f64> {
    let oc = o - c;
    let b = oc.dot(d);
    // Moving away from the centre: no entry whether outside or inside (the
    // common case, decided before the second dot product).
    if b >= 0.0 {
        return None;
    }
    let cc = oc.dot(oc) - r2;
    if cc > 0.0 {
        let disc = b * b - cc;
        if disc <= 0.0 {
            return None;
        }
        Some(cc / (-b + disc.sqrt()))
    } else {
        Some(0.0)
    }
}

impl Geometry for GridIndex {
    #[inline]
    fn radius(&self, sphere: u32) -> f64 {
        self.radii[sphere as usize]
    }

    #[inline]
    fn wrap(&self, p: &mut Vec3) -> Vec3 {
        self.periodic.wrap_with_shift(p)
    }

    fn next_outside(&self, o: Vec3, d: Vec3, exclude: Option<(u32, Vec3)>, ctr: &mut Counters) -> OutsideEvent {
        let floor_t = if d.z < 0.0 { ((0.0 - o.z) / d.z).max(0.0) } else { f64::INFINITY };
        let leave = |d: Vec3| {
            if d.z > 0.0 {
                OutsideEvent::Escape { up: true }
            } else if d.z < 0.0 {
                OutsideEvent::Floor { t: floor_t }
            } else {
                OutsideEvent::Lost
            }
        };
        if self.entries.is_empty() {
            return leave(d);
        }
        // Clip to the slab [z_lo, z_hi].
        let (t0, t1) = if d.z != 0.0 {
            let ta = (self.z_lo - o.z) / d.z;
            let tb = (self.z_hi - o.z) / d.z;
            (ta.min(tb).max(0.0), ta.max(tb))
        } else if o.z >= self.z_lo && o.z <= self.z_hi {
            (0.0, f64::INFINITY)
        } else {
            return OutsideEvent::Lost;
        };
        if t1 < t0 {
            return leave(d);
        }
        let t_limit = t1.min(floor_t);
        let p = Vec3::new(o.x + t0 * d.x, o.y + t0 * d.y, o.z + t0 * d.z);
        let [nx, ny, nz] = self.n;
        let [hx, hy, hz] = self.cell_m;
        let [lx, ly] = self.box_m;
        let ix = fast_floor(p.x / hx);
        let iy = fast_floor(p.y / hy);
        let mut iz = fast_floor((p.z - self.z_lo) / hz).clamp(0, nz - 1);
        let setup = |di: f64, pi: f64, lo: f64, h: f64| -> (i64, f64, f64) {
            if di > 0.0 {
                (1, t0 + (lo + h - pi) / di, h / di)
            } else if di < 0.0 {
                (-1, t0 + (lo - pi) / di, -h / di)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, mut tx, dtx) = setup(d.x, p.x, ix as f64 * hx, hx);
        let (sy, mut ty, dty) = setup(d.y, p.y, iy as f64 * hy, hy);
        let (sz, mut tz, dtz) = setup(d.z, p.z, self.z_lo + iz as f64 * hz, hz);
        // Wrapped cell indices and tile numbers, updated incrementally.
        let (mut wx, mut kx) = split_index(ix, nx);
        let (mut wy, mut ky) = split_index(iy, ny);
        // Offsets of the current tile: those of the primary tile unless the
        // traversal has crossed a lateral boundary.
        let mut tile_off: [[f64; 2]; 9];
        let mut offs: &[[f64; 2]; 9] = &self.img_off;
        if kx != 0 || ky != 0 {
            tile_off = tile_offsets([lx, ly], [kx as f64 * lx, ky as f64 * ly]);
            offs = &tile_off;
        }
        let tol2 = {
            let q = 0.25 * lx.min(ly);
            q * q
        };
        // `best` starts at the segment limit: a candidate must beat both.
        let mut best = t_limit;
        let mut hit: Option<(u32, Vec3)> = None;
        let mut steps = 0u32;
        let mut tests = 0u64;
        loop {
            let t_exit = tx.min(ty).min(tz);
            let cell = ((iz * ny + wy) * nx + wx) as usize;
            let entries = &self.entries[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
            tests += entries.len() as u64;
            for &e in entries {
                let sphere = entry_sphere(e);
                let s = &self.spheres[sphere as usize];
                let off = offs[entry_code(e)];
                let c = Vec3::new(s.centre_m.x + off[0], s.centre_m.y + off[1], s.centre_m.z);
                if let Some(t) = entry_distance(o, d, c, s.radius2_m2) {
                    if t < best {
                        if let Some((ex, exc)) = exclude {
                            if ex == sphere {
                                let dc = c - exc;
                                if dc.dot(dc) < tol2 {
                                    continue;
                                }
                            }
                        }
                        best = t;
                        hit = Some((sphere, c));
                    }
                }
            }
            if best <= t_exit {
                break;
            }
            if tx <= ty && tx <= tz {
                tx += dtx;
                wx += sx;
                if wx == nx || wx < 0 {
                    wx -= sx * nx;
                    kx += sx;
                    tile_off = tile_offsets([lx, ly], [kx as f64 * lx, ky as f64 * ly]);
                    offs = &tile_off;
                }
            } else if ty <= tz {
                ty += dty;
                wy += sy;
                if wy == ny || wy < 0 {
                    wy -= sy * ny;
                    ky += sy;
                    tile_off = tile_offsets([lx, ly], [kx as f64 * lx, ky as f64 * ly]);
                    offs = &tile_off;
                }
            } else {
                iz += sz;
                tz += dtz;
                if iz < 0 || iz >= nz {
                    break;
                }
            }
            steps += 1;
            if steps > MAX_CELL_STEPS {
                ctr.intersection_tests += tests;
                return OutsideEvent::Lost;
            }
        }
        ctr.intersection_tests += tests;
        match hit {
            Some((sphere, center)) => OutsideEvent::Hit { t: best, sphere, center },
            None => leave(d),
        }
    }

    #[inline]
    fn neighbours(&self, sphere: u32) -> &[Neighbour] {
        let i = sphere as usize;
        &self.nbs[self.nb_start[i] as usize..self.nb_start[i + 1] as usize]
    }

    fn floor_z(&self) -> Option<f64> {
        Some(0.0)
    }

    fn locate(&self, p: Vec3) -> Option<(u32, Vec3)> {
        if self.entries.is_empty() || p.z < self.z_lo || p.z > self.z_hi {
            return None;
        }
        let [_, _, nz] = self.n;
        let ix = (p.x / self.cell_m[0]).floor() as i64;
        let iy = (p.y / self.cell_m[1]).floor() as i64;
        let iz = (((p.z - self.z_lo) / self.cell_m[2]).floor() as i64).clamp(0, nz - 1);
        let (entries, shift) = self.cell_entries(ix, iy, iz);
        let mut best: Option<(f64, u32, Vec3)> = None;
        for &e in entries {
            let (c, r2) = self.entry_sphere(e, shift);
            let v = p - c;
            let pow = v.dot(v) - r2;
            let j = entry_sphere(e);
            let better = match best {
                None => true,
                Some((bp, bs, _)) => pow < bp || (pow == bp && j < bs),
            };
            if better {
                best = Some((pow, j, c));
            }
        }
        match best {
            Some((pow, s, c)) if pow < 0.0 => Some((s, c)),
            _ => None,
        }
    }
}

/// A lone sphere of unit radius at the origin in free space (no substrate, no
/// periodicity), for the single-sphere validation.
pub(crate) struct SingleSphere;

impl Geometry for SingleSphere {
    fn radius(&self, _: u32) -> f64 {
        1.0
    }

    fn wrap(&self, _: &mut Vec3) -> Vec3 {
        Vec3::ZERO
    }

    fn next_outside(&self, o: Vec3, d: Vec3, exclude: Option<(u32, Vec3)>, ctr: &mut Counters) -> OutsideEvent {
        if exclude.is_none() {
            ctr.intersection_tests += 1;
            if let Some(t) = entry_distance(o, d, Vec3::ZERO, 1.0) {
                return OutsideEvent::Hit { t, sphere: 0, center: Vec3::ZERO };
            }
        }
        // A ray leaving a convex body never meets it again.
        OutsideEvent::Escape { up: d.z > 0.0 }
    }

    fn neighbours(&self, _: u32) -> &[Neighbour] {
        &[]
    }

    fn floor_z(&self) -> Option<f64> {
        None
    }

    fn locate(&self, p: Vec3) -> Option<(u32, Vec3)> {
        (p.dot(p) < 1.0).then_some((0, Vec3::ZERO))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Bed;

    fn v(a: [f64; 3]) -> Vec3 {
        Vec3::from_array(a)
    }

    fn bed(centres: &[[f64; 3]], radii: &[f64], box_m: f64) -> OpticalBed {
        let ids = (0..radii.len() as u32).collect();
        OpticalBed::union(Bed::new(ids, centres.iter().map(|&c| v(c)).collect(), radii.to_vec(), PeriodicBox::new(box_m, box_m)).unwrap())
    }

    #[test]
    fn neighbours_are_symmetric_and_include_periodic_images() {
        // Sphere 0 sits across the x = 0 boundary and overlaps sphere 1 only through
        // its periodic image; spheres 1 and 2 overlap directly; 3 touches 2 exactly.
        let bed = bed(&[[0.2, 2.0, 1.0], [3.1, 2.0, 1.0], [3.1, 2.0, 2.5], [3.1, 2.0, 4.5]], &[0.6, 0.6, 1.0, 1.0], 4.0);
        let g = GridIndex::build(&bed);
        let nb = |i: u32| g.neighbours(i).iter().map(|n| (n.sphere, n.offset_m)).collect::<Vec<_>>();
        assert_eq!(nb(0).len(), 1);
        assert_eq!(nb(0)[0].0, 1);
        assert!((nb(0)[0].1.x - (3.1 - 4.0 - 0.2)).abs() < 1e-12);
        assert_eq!(nb(1).iter().map(|n| n.0).collect::<Vec<_>>(), vec![0, 2]);
        assert!((nb(1)[0].1.x - 1.1).abs() < 1e-12);
        assert_eq!(nb(2).iter().map(|n| n.0).collect::<Vec<_>>(), vec![1]); // touching ≠ overlapping
        assert!(nb(3).is_empty());
        assert_eq!(g.overlap_pairs(), 2);
    }

    #[test]
    fn locate_picks_the_power_cell_and_dda_finds_the_nearest_sphere() {
        let bed = bed(&[[1.0, 1.0, 1.0], [2.2, 1.0, 1.0], [5.0, 5.0, 1.0]], &[1.0, 0.5, 1.0], 8.0);
        let g = GridIndex::build(&bed);
        // Radical plane of 0 and 1 on the line y = z = 1: (x−1)² − 1 = (x−2.2)² − 0.25.
        let plane_x = (2.2f64 * 2.2 - 0.25 - 1.0 + 1.0) / (2.0 * 1.2);
        assert_eq!(g.locate(v([plane_x - 1e-9, 1.0, 1.0])).unwrap().0, 0);
        assert_eq!(g.locate(v([plane_x + 1e-9, 1.0, 1.0])).unwrap().0, 1);
        assert_eq!(g.locate(v([4.0, 1.0, 1.0])), None);
        // A ray along +x from x = 6.5 crosses the boundary and enters the image of
        // sphere 0 centred at x = 9 (surface at x = 8).
        let mut c = Counters::default();
        match g.next_outside(v([6.5, 1.0, 1.0]), v([1.0, 0.0, 0.0]), None, &mut c) {
            OutsideEvent::Hit { t, sphere, center } => {
                assert_eq!(sphere, 0);
                assert!((t - 1.5).abs() < 1e-12, "t = {t}");
                assert!((center.x - 9.0).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        // Straight down between spheres: the substrate.
        match g.next_outside(v([4.0, 1.0, 2.0]), v([0.0, 0.0, -1.0]), None, &mut c) {
            OutsideEvent::Floor { t } => assert!((t - 2.0).abs() < 1e-15),
            other => panic!("{other:?}"),
        }
        assert!(c.intersection_tests > 0);
    }
}
