//! Contrast enhancement, the post-process the paper applies to all four
//! methods (it shows the effect is negligible on wos and pt, and that LIC
//! needs it): a percentile linear stretch, histogram equalization, and
//! CLAHE (contrast-limited adaptive histogram equalization, Zuiderveld,
//! Graphics Gems IV, 1994).
//!
//! Written here rather than taken from a crate: `imageproc`'s equalization
//! works on 8-bit images only and it has no CLAHE; flowmc's images are f32
//! (EXR keeps them raw), so the mappings are computed on 4096 bins of [0, 1]
//! and applied with linear interpolation inside a bin. Colour images are
//! mapped through their gray (the channel mean) and every channel is scaled
//! by the same ratio, so hues stay.

use serde::{Deserialize, Serialize};

use crate::raster::Raster;

/// `--contrast`, `[render] contrast`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Contrast {
    #[default]
    None,
    /// The 1st and 99th percentiles to 0 and 1, linearly.
    Stretch,
    /// Histogram equalization: values to their rank (the CDF).
    Histeq,
    /// CLAHE: equalization per tile (8 × 8 tiles), each tile's histogram
    /// clipped at 3× the uniform height, mappings blended bilinearly.
    Clahe,
}

impl Contrast {
    pub fn name(self) -> &'static str {
        match self {
            Contrast::None => "none",
            Contrast::Stretch => "stretch",
            Contrast::Histeq => "histeq",
            Contrast::Clahe => "clahe",
        }
    }
}

/// What a contrast enhancement did, for the stats.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ContrastReport {
    pub method: Contrast,
    /// RMS contrast (standard deviation of the gray values) before and after.
    pub rms_before: f64,
    pub rms_after: f64,
}

const BINS: usize = 4096;
/// CLAHE tiles per side and clip limit (times the uniform bin height).
const CLAHE_TILES: usize = 8;
const CLAHE_CLIP: f64 = 3.0;
const CLAHE_BINS: usize = 256;

/// The gray value of each pixel (the channel mean of colour images).
pub fn gray(r: &Raster) -> Vec<f32> {
    let c = r.channels as usize;
    match c {
        1 => r.data.clone(),
        _ => r.data.chunks_exact(c).map(|p| p[..c.min(3)].iter().sum::<f32>() / c.min(3) as f32).collect(),
    }
}

/// RMS contrast: the standard deviation of the gray values.
pub(crate) fn rms_contrast(values: &[f32]) -> f64 {
    let n = values.len().max(1) as f64;
    let m = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    (values.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / n).sqrt()
}

/// A value's position among [0, 1] bins.
fn bin_of(v: f32, bins: usize) -> (usize, f64) {
    let x = (v.clamp(0.0, 1.0) as f64) * bins as f64;
    let b = (x.floor() as usize).min(bins - 1);
    (b, x - b as f64)
}

/// The equalizing map of a histogram: the CDF at each bin edge.
fn cdf(hist: &[f64]) -> Vec<f64> {
    let total: f64 = hist.iter().sum::<f64>().max(1e-300);
    let mut edges = Vec::with_capacity(hist.len() + 1);
    let mut acc = 0.0;
    edges.push(0.0);
    for h in hist {
        acc += h;
        edges.push(acc / total);
    }
    edges
}

fn lookup(edges: &[f64], v: f32) -> f64 {
    let (b, t) = bin_of(v, edges.len() - 1);
    edges[b] + (edges[b + 1] - edges[b]) * t
}

/// The mapped gray values.
fn map_gray(g: &[f32], width: usize, height: usize, c: Contrast) -> Vec<f32> {
    match c {
        Contrast::None => g.to_vec(),
        Contrast::Stretch => {
            let mut s: Vec<f32> = g.iter().copied().filter(|v| v.is_finite()).collect();
            s.sort_by(f32::total_cmp);
            if s.is_empty() {
                return g.to_vec();
            }
            let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize];
            let (lo, hi) = (at(0.01), at(0.99));
            if hi <= lo {
                return g.to_vec();
            }
            g.iter().map(|&v| ((v - lo) / (hi - lo)).clamp(0.0, 1.0)).collect()
        }
        Contrast::Histeq => {
            let mut hist = vec![0.0; BINS];
            for &v in g {
                hist[bin_of(v, BINS).0] += 1.0;
            }
            let edges = cdf(&hist);
            g.iter().map(|&v| lookup(&edges, v) as f32).collect()
        }
        Contrast::Clahe => clahe(g, width, height),
    }
}

/// CLAHE: a clipped, equalizing map per tile; each pixel blends the maps of
/// the four tiles whose centres surround it.
fn clahe(g: &[f32], width: usize, height: usize) -> Vec<f32> {
    let tx = CLAHE_TILES.min(width).max(1);
    let ty = CLAHE_TILES.min(height).max(1);
    let tile_of = |i: usize, n: usize, t: usize| (i * t / n).min(t - 1);
    let mut hists = vec![vec![0.0f64; CLAHE_BINS]; tx * ty];
    for j in 0..height {
        for i in 0..width {
            let t = tile_of(j, height, ty) * tx + tile_of(i, width, tx);
            hists[t][bin_of(g[j * width + i], CLAHE_BINS).0] += 1.0;
        }
    }
    let maps: Vec<Vec<f64>> = hists
        .into_iter()
        .map(|mut h| {
            // Clip at CLAHE_CLIP times the uniform height and spread the
            // excess evenly (one pass, as Zuiderveld's reference does).
            let total: f64 = h.iter().sum();
            let limit = CLAHE_CLIP * total / CLAHE_BINS as f64;
            let excess: f64 = h.iter().map(|&c| (c - limit).max(0.0)).sum();
            for c in h.iter_mut() {
                *c = c.min(limit) + excess / CLAHE_BINS as f64;
            }
            cdf(&h)
        })
        .collect();
    // Tile centres in pixel coordinates.
    let centre = |k: usize, n: usize, t: usize| (k as f64 + 0.5) * n as f64 / t as f64 - 0.5;
    let around = |x: f64, n: usize, t: usize| {
        let f = (x + 0.5) * t as f64 / n as f64 - 0.5;
        let k0 = f.floor().clamp(0.0, (t - 1) as f64) as usize;
        let k1 = (k0 + 1).min(t - 1);
        let w = if k1 == k0 {
            0.0
        } else {
            ((x - centre(k0, n, t)) / (centre(k1, n, t) - centre(k0, n, t))).clamp(0.0, 1.0)
        };
        (k0, k1, w)
    };
    let mut out = vec![0.0f32; g.len()];
    for j in 0..height {
        let (y0, y1, wy) = around(j as f64, height, ty);
        for i in 0..width {
            let (x0, x1, wx) = around(i as f64, width, tx);
            let v = g[j * width + i];
            let m = |tj: usize, ti: usize| lookup(&maps[tj * tx + ti], v);
            let top = m(y0, x0) * (1.0 - wx) + m(y0, x1) * wx;
            let bottom = m(y1, x0) * (1.0 - wx) + m(y1, x1) * wx;
            out[j * width + i] = (top * (1.0 - wy) + bottom * wy).clamp(0.0, 1.0) as f32;
        }
    }
    out
}

/// Applies `c` to `r` in place; returns the RMS contrast before and after.
pub fn enhance(r: &mut Raster, c: Contrast) -> ContrastReport {
    let g = gray(r);
    let before = rms_contrast(&g);
    if c == Contrast::None {
        return ContrastReport { method: c, rms_before: before, rms_after: before };
    }
    let mapped = map_gray(&g, r.width as usize, r.height as usize, c);
    let ch = r.channels as usize;
    if ch == 1 {
        r.data.copy_from_slice(&mapped);
    } else {
        for (k, p) in r.data.chunks_exact_mut(ch).enumerate() {
            let ratio = if g[k] > 0.0 { mapped[k] / g[k] } else { 0.0 };
            for v in &mut p[..ch.min(3)] {
                *v = if g[k] > 0.0 { *v * ratio } else { mapped[k] };
            }
        }
    }
    let after = rms_contrast(&gray(r));
    ContrastReport { method: c, rms_before: before, rms_after: after }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raster(w: u32, h: u32, f: impl Fn(u32, u32) -> f32) -> Raster {
        let data = (0..h).flat_map(|j| (0..w).map(move |i| (i, j))).map(|(i, j)| f(i, j)).collect();
        Raster { width: w, height: h, channels: 1, data }
    }

    /// A low-contrast, skewed test image: values in [0.4, 0.55], mostly low.
    fn dull() -> Raster {
        raster(64, 48, |i, j| {
            let r = crate::rng::rand4(5, j * 64 + i, 0, 0)[0];
            0.4 + 0.15 * r * r
        })
    }

    #[test]
    fn histogram_equalization_gives_a_flat_histogram() {
        let mut r = dull();
        let rep = enhance(&mut r, Contrast::Histeq);
        let mut hist = [0usize; 10];
        for &v in &r.data {
            hist[((v * 10.0) as usize).min(9)] += 1;
        }
        let n = r.data.len() as f64 / 10.0;
        for (k, &c) in hist.iter().enumerate() {
            assert!((c as f64 - n).abs() < 0.05 * n + 2.0, "decile {k}: {c} of {n}");
        }
        // The same check on the input fails: it is not flat.
        let g = dull();
        assert!(g.data.iter().filter(|v| **v < 0.5).count() as f64 > 0.5 * g.data.len() as f64);
        assert!(rep.rms_after > 5.0 * rep.rms_before, "{rep:?}");
    }

    #[test]
    fn stretch_maps_the_percentiles_to_0_and_1() {
        let mut r = raster(100, 10, |i, _| 0.3 + 0.2 * i as f32 / 99.0);
        enhance(&mut r, Contrast::Stretch);
        let lo = r.data.iter().filter(|v| **v == 0.0).count();
        let hi = r.data.iter().filter(|v| **v == 1.0).count();
        assert!((10..=30).contains(&lo) && (10..=30).contains(&hi), "{lo} at 0, {hi} at 1");
        // Monotone along a row.
        assert!(r.data[..100].windows(2).all(|w| w[1] >= w[0]));
    }

    #[test]
    fn clahe_stays_in_range_and_raises_local_contrast() {
        // Two halves with different levels, each with faint texture.
        let mut r = raster(64, 64, |i, j| {
            let base = if i < 32 { 0.2 } else { 0.7 };
            base + 0.02 * ((i + j) % 2) as f32
        });
        let before = r.clone();
        let rep = enhance(&mut r, Contrast::Clahe);
        assert!(r.data.iter().all(|v| (0.0..=1.0).contains(v)), "values in [0, 1]");
        // Local contrast: the checkerboard's amplitude inside a half.
        let local = |x: &Raster| (x.at(10, 10, 0) - x.at(11, 10, 0)).abs();
        assert!(local(&r) > 1.3 * local(&before), "{} vs {}", local(&r), local(&before));
        assert!(rep.rms_after.is_finite());
    }

    #[test]
    fn none_changes_nothing_and_colour_keeps_its_hue() {
        let mut r = dull();
        let before = r.clone();
        enhance(&mut r, Contrast::None);
        assert_eq!(r, before);
        let mut c = Raster { width: 2, height: 1, channels: 3, data: vec![0.2, 0.4, 0.6, 0.1, 0.1, 0.1] };
        enhance(&mut c, Contrast::Stretch);
        // The first pixel keeps its channel ratios.
        assert!((c.data[1] / c.data[0] - 2.0).abs() < 1e-5 && (c.data[2] / c.data[0] - 3.0).abs() < 1e-5, "{c:?}");
    }
}
