//! Pictures of the bed: spheres coloured by a per-particle field
//! (temperature, melt fraction), seen from the top and as a vertical cut
//! through the scan line, written as PNG with a colour bar that carries the
//! field's unit.
//!
//! The geometry is the ray tracer's ([`crate::raytrace::index::GridIndex`]):
//! the top view casts one vertical ray per pixel and shades the first sphere
//! it enters by the Lambert factor 0.35 + 0.65 n_z of its surface normal; the
//! cut colours each pixel of the plane y = y₀ by the particle that contains
//! it (the tracer's power-cell `locate`, so overlaps are split by the radical
//! plane). Periodic images are drawn as the tracer sees them.
//!
//! Colour map: the diverging cool-to-warm map of K. Moreland, "Diverging
//! Color Maps for Scientific Visualization", *Advances in Visual Computing*
//! (ISVC 2009), LNCS 5876, 92–103, doi:10.1007/978-3-642-10520-3_9, with its
//! end points (59, 76, 192) and (180, 4, 38) and midpoint (221, 221, 221),
//! interpolated linearly in sRGB between them (an approximation of the
//! paper's interpolation in Msh space).

use crate::geometry::Vec3;
use crate::raytrace::OpticalBed as Bed;
use crate::raytrace::index::GridIndex;
use crate::raytrace::tracer::{Counters, Geometry, OutsideEvent};
use std::path::Path;

/// What can go wrong rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{0}")]
    Input(String),
    #[error("{path}: {message}")]
    Write { path: String, message: String },
}

/// An RGB image.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Image {
    fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Self { width, height, rgb: fill.iter().copied().cycle().take(width * height * 3).collect() }
    }
    fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let k = 3 * (y * self.width + x);
            self.rgb[k..k + 3].copy_from_slice(&c);
        }
    }
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let k = 3 * (y * self.width + x);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }

    /// Writes the image as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let err = |message: String| RenderError::Write { path: path.display().to_string(), message };
        let bytes = super::png::encode_rgb8(self.width as u32, self.height as u32, &self.rgb)
            .ok_or_else(|| err(format!("image {} × {} does not match its pixel data", self.width, self.height)))?;
        crate::pipeline::store::write_atomic(path, &bytes).map_err(|e| err(e.to_string()))
    }
}

/// A per-particle field to colour by: values in bed order, the range the
/// colour bar spans, and its label with the unit (e.g. "peak T [K]").
pub struct Field<'a> {
    pub values: &'a [f64],
    pub range: [f64; 2],
    pub label: &'a str,
}

const BACKGROUND: [u8; 3] = [255, 255, 255];
const FLOOR: [u8; 3] = [200, 200, 200];
const INK: [u8; 3] = [0, 0, 0];

/// The cool-to-warm colour of `t` in [0, 1] (clamped; NaN → grey).
pub fn colour(t: f64) -> [u8; 3] {
    if t.is_nan() {
        return [128, 128, 128];
    }
    const A: [f64; 3] = [59.0, 76.0, 192.0];
    const M: [f64; 3] = [221.0, 221.0, 221.0];
    const B: [f64; 3] = [180.0, 4.0, 38.0];
    let t = t.clamp(0.0, 1.0);
    let (p, q, s) = if t < 0.5 { (A, M, 2.0 * t) } else { (M, B, 2.0 * t - 1.0) };
    [0, 1, 2].map(|k| (p[k] + (q[k] - p[k]) * s).round() as u8)
}

fn normalised(f: &Field<'_>, v: f64) -> f64 {
    let span = f.range[1] - f.range[0];
    if span > 0.0 { (v - f.range[0]) / span } else { 0.5 }
}

fn shade(c: [u8; 3], k: f64) -> [u8; 3] {
    c.map(|v| (f64::from(v) * k).round().clamp(0.0, 255.0) as u8)
}

/// Pixels of the longer side of a panel.
pub const PANEL_PIXELS: usize = 480;
const BAR_MARGIN: usize = 200;
const TITLE_MARGIN: usize = 30;

fn check(bed: &Bed, f: &Field<'_>) -> Result<GridIndex, RenderError> {
    bed.validate().map_err(|e| RenderError::Input(e.to_string()))?;
    if f.values.len() != bed.len() {
        return Err(RenderError::Input(format!("{} values for {} particles", f.values.len(), bed.len())));
    }
    Ok(GridIndex::build(bed))
}

/// The bed from above: one vertical ray per pixel over the periodic box.
pub fn top_view(bed: &Bed, f: &Field<'_>, title: &str) -> Result<Image, RenderError> {
    let index = check(bed, f)?;
    let [lx, ly] = bed.bed.periodic.lengths_m();
    let px = lx.max(ly) / PANEL_PIXELS as f64;
    let (w, h) = ((lx / px).round() as usize, (ly / px).round() as usize);
    let mut img = Image::new(w + BAR_MARGIN, h + TITLE_MARGIN, BACKGROUND);
    let z0 = index.z_top_m() + 1e-6;
    let mut ctr = Counters::default();
    for j in 0..h {
        for i in 0..w {
            // Image rows run from +y (top) to −y.
            let o = Vec3::new((i as f64 + 0.5) * px, ly - (j as f64 + 0.5) * px, z0);
            let c = match index.next_outside(o, Vec3::new(0.0, 0.0, -1.0), None, &mut ctr) {
                OutsideEvent::Hit { t, sphere, center } => {
                    let r = index.radius(sphere);
                    let nz = ((z0 - t - center.z) / r).clamp(0.0, 1.0);
                    shade(colour(normalised(f, f.values[sphere as usize])), 0.35 + 0.65 * nz)
                }
                _ => FLOOR,
            };
            img.set(i, j + TITLE_MARGIN, c);
        }
    }
    text(&mut img, 4, 8, title, 2);
    colour_bar(&mut img, w + 20, TITLE_MARGIN, h, f);
    Ok(img)
}

/// The vertical section y = `y_m` (x across the box, z from the floor to the
/// top of the bed).
pub fn cut_view(bed: &Bed, f: &Field<'_>, y_m: f64, title: &str) -> Result<Image, RenderError> {
    let index = check(bed, f)?;
    let (lx, zt) = (bed.bed.periodic.box_x_m, index.z_top_m());
    let px = lx.max(zt) / PANEL_PIXELS as f64;
    let (w, h) = ((lx / px).round() as usize, (zt / px).round().max(1.0) as usize);
    let mut img = Image::new(w + BAR_MARGIN, h + TITLE_MARGIN + 4, BACKGROUND);
    for j in 0..h {
        for i in 0..w {
            let mut p = Vec3::new((i as f64 + 0.5) * px, y_m, zt - (j as f64 + 0.5) * px);
            index.wrap(&mut p);
            let c = match index.locate(p) {
                Some((s, _)) => colour(normalised(f, f.values[s as usize])),
                None => BACKGROUND,
            };
            img.set(i, j + TITLE_MARGIN, c);
        }
    }
    for i in 0..w {
        for k in 0..4 {
            img.set(i, h + TITLE_MARGIN + k, FLOOR);
        }
    }
    text(&mut img, 4, 8, title, 2);
    colour_bar(&mut img, w + 20, TITLE_MARGIN, h.max(120), f);
    Ok(img)
}

/// A map of cell values over the box seen from above: `values` has `nx × ny`
/// cells, row-major with row 0 at the smallest y (cell (i, j) spans
/// x ∈ [i, i+1) lx/nx, y ∈ [j, j+1) ly/ny), each filled with the colour of
/// its value (NaN grey), with a colour bar of `f.label` (`f.values` unused:
/// the cells are the values). Rows of the image run from +y (top) to −y, as
/// in [`top_view`].
pub fn cell_map(values: &[f64], nx: usize, ny: usize, box_m: [f64; 2], f: &Field<'_>, title: &str) -> Result<Image, RenderError> {
    if nx == 0 || ny == 0 || values.len() != nx * ny {
        return Err(RenderError::Input(format!("{} cell values for a {nx} × {ny} map", values.len())));
    }
    if !(box_m[0] > 0.0 && box_m[1] > 0.0) {
        return Err(RenderError::Input(format!("box {:?} m is not positive", box_m)));
    }
    let px = box_m[0].max(box_m[1]) / PANEL_PIXELS as f64;
    let (w, h) = ((box_m[0] / px).round() as usize, (box_m[1] / px).round() as usize);
    let mut img = Image::new(w + BAR_MARGIN, h + TITLE_MARGIN, BACKGROUND);
    for j in 0..h {
        let cy = ((((h - 1 - j) as f64 + 0.5) / h as f64) * ny as f64) as usize;
        for i in 0..w {
            let cx = (((i as f64 + 0.5) / w as f64) * nx as f64) as usize;
            let v = values[cy.min(ny - 1) * nx + cx.min(nx - 1)];
            img.set(i, j + TITLE_MARGIN, colour(normalised(f, v)));
        }
    }
    text(&mut img, 4, 8, title, 2);
    colour_bar(&mut img, w + 20, TITLE_MARGIN, h, f);
    Ok(img)
}

/// A vertical bar from `range[0]` (bottom) to `range[1]` (top) with the
/// two end values and the midpoint, and the label above.
fn colour_bar(img: &mut Image, x0: usize, y0: usize, h: usize, f: &Field<'_>) {
    // The label takes rows y0+2 … y0+12; the bar starts below the top value's text.
    const TOP: usize = 20;
    let h = h.min(img.height.saturating_sub(y0 + 12)).max(26);
    let bar = h.saturating_sub(TOP + 6);
    for j in 0..bar {
        let c = colour(1.0 - j as f64 / (bar.max(2) - 1) as f64);
        for i in 0..16 {
            img.set(x0 + i, y0 + TOP + j, c);
        }
    }
    text(img, x0, y0 + 2, f.label, 2);
    let span = (f.range[1] - f.range[0]).abs();
    let label = |v: f64| {
        if span >= 10.0 {
            format!("{v:.0}")
        } else if span >= 0.1 || v == 0.0 {
            format!("{v:.2}")
        } else {
            format!("{v:.1e}")
        }
    };
    let mid = 0.5 * (f.range[0] + f.range[1]);
    for (v, j) in [(f.range[1], 0), (mid, bar / 2), (f.range[0], bar.saturating_sub(1))] {
        for i in 16..20 {
            img.set(x0 + i, y0 + TOP + j, INK);
        }
        text(img, x0 + 24, (y0 + TOP + j).saturating_sub(5).max(y0 + 14), &label(v), 2);
    }
}

/// 3×5 glyphs, one row per byte (bits 2..0 left to right).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 2, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        ',' => [0, 0, 0, 2, 4],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '=' => [0, 7, 0, 7, 0],
        ':' => [0, 2, 0, 2, 0],
        '/' => [1, 1, 2, 4, 4],
        '(' => [2, 4, 4, 4, 2],
        ')' => [2, 1, 1, 1, 2],
        '[' => [6, 4, 4, 4, 6],
        ']' => [3, 1, 1, 1, 3],
        'a' | 'A' => [2, 5, 7, 5, 5],
        'b' | 'B' => [6, 5, 6, 5, 6],
        'c' | 'C' => [7, 4, 4, 4, 7],
        'd' | 'D' => [6, 5, 5, 5, 6],
        'e' | 'E' => [7, 4, 6, 4, 7],
        'f' | 'F' => [7, 4, 6, 4, 4],
        'g' | 'G' => [7, 4, 5, 5, 7],
        'h' | 'H' => [5, 5, 7, 5, 5],
        'i' | 'I' => [7, 2, 2, 2, 7],
        'j' | 'J' => [1, 1, 1, 5, 7],
        'k' | 'K' => [5, 5, 6, 5, 5],
        'l' | 'L' => [4, 4, 4, 4, 7],
        'm' | 'M' => [5, 7, 7, 5, 5],
        'n' | 'N' => [6, 5, 5, 5, 5],
        'o' | 'O' => [7, 5, 5, 5, 7],
        'p' | 'P' => [7, 5, 7, 4, 4],
        'q' | 'Q' => [7, 5, 5, 7, 1],
        'r' | 'R' => [6, 5, 6, 5, 5],
        's' | 'S' => [7, 4, 7, 1, 7],
        't' | 'T' => [7, 2, 2, 2, 2],
        'u' | 'U' => [5, 5, 5, 5, 7],
        'v' | 'V' => [5, 5, 5, 5, 2],
        'w' | 'W' => [5, 5, 7, 7, 5],
        'x' | 'X' => [5, 5, 2, 5, 5],
        'y' | 'Y' => [5, 5, 2, 2, 2],
        'z' | 'Z' => [7, 1, 2, 4, 7],
        'µ' => [5, 5, 5, 7, 4],
        _ => [0; 5],
    }
}

/// Draws `s` at (x, y) with `scale` pixels per glyph dot.
fn text(img: &mut Image, x: usize, y: usize, s: &str, scale: usize) {
    for (k, c) in s.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            img.set(x + (4 * k + col) * scale + dx, y + row * scale + dy, INK);
                        }
                    }
                }
            }
        }
    }
}

/// Renders a heat run (a record of the store): the top view and the cut
/// through the first beam position's y, coloured by temperature and by melt
/// fraction. Without `frame`: the peak temperature of each particle and its
/// largest melt fraction over the run; with it, that frame's values (the
/// temperature bar still spans the whole run). Returns the files written.
pub fn export_record(
    store: &crate::pipeline::Store,
    rec: &crate::pipeline::store::RunRecord,
    out: &Path,
    frame: Option<u32>,
) -> Result<Vec<std::path::PathBuf>, RenderError> {
    use crate::pipeline::table::{f64s, u32s};
    let bad = |e: String| RenderError::Input(e);
    let load = |slot: &str, map: &std::collections::BTreeMap<String, String>| -> Result<arrow_array::RecordBatch, RenderError> {
        let hash = map.get(slot).ok_or_else(|| bad(format!("heat run {} lacks `{slot}`", rec.key)))?;
        let bytes = store.get_object(hash).map_err(|e| bad(e.to_string()))?;
        crate::pipeline::parquet_io::decode(bytes.into()).map_err(|e| bad(e.to_string()))
    };
    let (particles, domain, summary) = (load("particles", &rec.inputs)?, load("domain", &rec.inputs)?, load("absorb_summary", &rec.inputs)?);
    let (frames, peaks) = (load("thermal_frames", &rec.outputs)?, load("peak_temperature", &rec.outputs)?);
    // Pictures show the spheres as packed: the overlaps at the modulus they
    // were produced under (no real-neck rescaling, which only the optics needs).
    let e_contact = crate::stages::bed::scalar("export", &domain, "domain", "contact_youngs_modulus_pa").map_err(|e| bad(e.to_string()))?;
    let bed = crate::stages::absorb::bed_from(&particles, &domain, e_contact).map_err(|e| bad(e.to_string()))?;
    let mut by_id: Vec<(u32, usize)> = bed.bed.ids.iter().copied().zip(0..).collect();
    by_id.sort_unstable();
    let index_of = |id: u32| by_id.binary_search_by_key(&id, |e| e.0).ok().map(|k| by_id[k].1);
    let e = |e: crate::pipeline::StoreError| bad(e.to_string());

    let (pid, tmax) = (u32s(&peaks, "peak_temperature", "particle_id").map_err(e)?, f64s(&peaks, "peak_temperature", "t_max_k").map_err(e)?);
    let (fi, fp) = (u32s(&frames, "thermal_frames", "frame_index").map_err(e)?, u32s(&frames, "thermal_frames", "particle_id").map_err(e)?);
    let (ft, fm) = (f64s(&frames, "thermal_frames", "temperature_k").map_err(e)?, f64s(&frames, "thermal_frames", "melt_fraction").map_err(e)?);
    let n = bed.len();
    let (mut temp, mut melt) = (vec![f64::NAN; n], vec![f64::NAN; n]);
    let mut t_lo = f64::INFINITY;
    for r in 0..fi.len() {
        t_lo = t_lo.min(ft[r]);
        let i = index_of(fp[r]).ok_or_else(|| bad(format!("thermal_frames names particle {}, which the bed lacks", fp[r])))?;
        match frame {
            Some(f) if fi[r] == f => {
                temp[i] = ft[r];
                melt[i] = fm[r];
            }
            Some(_) => {}
            None => melt[i] = if melt[i].is_nan() { fm[r] } else { melt[i].max(fm[r]) },
        }
    }
    let mut t_hi = f64::NEG_INFINITY;
    for (k, &id) in pid.iter().enumerate() {
        t_hi = t_hi.max(tmax[k]);
        if frame.is_none() {
            if let Some(i) = index_of(id) {
                temp[i] = tmax[k];
            }
        }
    }
    if let Some(f) = frame {
        if !fi.contains(&f) {
            let last = fi.iter().max().copied().unwrap_or(0);
            return Err(bad(format!("--frame {f}: the run has frames 0 to {last}")));
        }
    }
    let y0 = f64s(&summary, "absorb_summary", "y_m").map_err(e)?.first().copied().unwrap_or(0.5 * bed.bed.periodic.box_y_m);
    let (tag, tl, ml, when) = match frame {
        Some(f) => (format!("_{f:05}"), "T [K]", "melt fraction [-]", format!("frame {f}")),
        None => (String::new(), "peak T [K]", "max melt fraction [-]", "over the run".to_string()),
    };
    let tf = Field { values: &temp, range: [t_lo, t_hi], label: tl };
    let mf = Field { values: &melt, range: [0.0, 1.0], label: ml };
    std::fs::create_dir_all(out).map_err(|e| RenderError::Write { path: out.display().to_string(), message: e.to_string() })?;
    let cut_at = format!("cut y = {:.0} um", y0 * 1e6);
    let images = [
        (format!("top_temperature{tag}.png"), top_view(&bed, &tf, &format!("top view, {tl} {when}"))?),
        (format!("cut_temperature{tag}.png"), cut_view(&bed, &tf, y0, &format!("{cut_at}, {tl} {when}"))?),
        (format!("top_melt_fraction{tag}.png"), top_view(&bed, &mf, &format!("top view, {ml} {when}"))?),
        (format!("cut_melt_fraction{tag}.png"), cut_view(&bed, &mf, y0, &format!("{cut_at}, {ml} {when}"))?),
    ];
    let mut written = Vec::new();
    for (name, img) in images {
        let path = out.join(name);
        img.write_png(&path)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_sphere() -> Bed {
        let bed = crate::geometry::Bed::new(vec![1], vec![Vec3::new(50e-6, 50e-6, 20e-6)], vec![20e-6], crate::geometry::PeriodicBox::new(100e-6, 100e-6));
        Bed::union(bed.unwrap())
    }

    #[test]
    fn cell_map_puts_row_zero_at_the_bottom() {
        let f = Field { values: &[], range: [0.0, 1.0], label: "x [-]" };
        let img = cell_map(&[0.0, 1.0], 1, 2, [100e-6, 100e-6], &f, "t").unwrap();
        // Top half of the panel: row 1 (value 1, warm); bottom half: row 0 (cool).
        assert_eq!(img.get(10, TITLE_MARGIN + 5), colour(1.0));
        assert_eq!(img.get(10, TITLE_MARGIN + PANEL_PIXELS - 5), colour(0.0));
        assert!(cell_map(&[0.0], 1, 2, [1e-4, 1e-4], &f, "t").is_err());
    }

    #[test]
    fn colour_map_ends_and_middle() {
        assert_eq!(colour(0.0), [59, 76, 192]);
        assert_eq!(colour(0.5), [221, 221, 221]);
        assert_eq!(colour(1.0), [180, 4, 38]);
        assert_eq!(colour(2.0), colour(1.0));
    }

    #[test]
    fn top_view_shows_the_sphere_where_it_is_and_the_floor_elsewhere() {
        let bed = one_sphere();
        let f = Field { values: &[1.0], range: [0.0, 1.0], label: "T [K]" };
        let img = top_view(&bed, &f, "top").unwrap();
        // The panel is 480 × 480 below the title; the sphere's centre is at pixel (240, 240 + 30).
        let centre = img.get(240, 240 + TITLE_MARGIN);
        assert_eq!(centre, colour(1.0), "the top of the sphere faces up: full brightness");
        assert_eq!(img.get(5, TITLE_MARGIN + 5), FLOOR);
        // Half a radius from the centre the normal tilts: darker, same hue.
        let side = img.get(240 + 48, 240 + TITLE_MARGIN);
        assert!(side[0] < centre[0] && side[0] > 0, "{side:?}");
    }

    #[test]
    fn cut_through_the_centre_shows_a_disc() {
        let bed = one_sphere();
        let f = Field { values: &[0.0], range: [0.0, 1.0], label: "f [-]" };
        let img = cut_view(&bed, &f, 50e-6, "cut").unwrap();
        // 100 µm box at 480 px: 4.8 px per µm; the bed top is at z = 40 µm.
        let (cx, cz) = (240, TITLE_MARGIN + (20.0 * 4.8) as usize);
        assert_eq!(img.get(cx, cz), colour(0.0));
        assert_eq!(img.get(cx + 110, cz), BACKGROUND, "23 µm from the centre, outside the 20 µm sphere");
    }
}
