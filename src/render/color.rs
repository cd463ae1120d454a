//! A second attribute in colour (the paper uses gray only and leaves colour
//! open): the gray image of any method is multiplied by a colormap of the
//! flow's speed or vorticity (∂v/∂x − ∂u/∂y), sampled at the pixel centres.
//!
//! The maps are matplotlib's usual perceptual ones (viridis, magma,
//! inferno, plasma, cividis, turbo), diverging ones (RdBu, PiYG, BrBG,
//! coolwarm) and a gray ramp; `_r` reverses any of them. They come from
//! `colorous` (d3-scale-chromatic's tables), except coolwarm, which no
//! maintained Rust colormap crate carries: it is computed here from its
//! definition (Moreland, "Diverging Color Maps for Scientific
//! Visualization", 2009: linear interpolation in the Msh space derived from
//! CIELAB, through an unsaturated white of M = 88), checked against the
//! published table. Speed defaults to viridis, vorticity to RdBu reversed
//! (counter-clockwise red, clockwise blue).
//!
//! The colormap's ends stand for a range: given (`--color-range`, so a
//! series of renders shares one scale), or the 99th percentile of the
//! attribute over the image (speed from 0, vorticity symmetric about 0), so a
//! few extreme pixels near a critical point do not wash the rest out.
//! Values outside a given range take the end colours.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::field::VectorField;
use crate::raster::Raster;

/// `--color`, `[render] color`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ColorBy {
    #[default]
    None,
    /// |v|, viridis.
    Speed,
    /// ∂v/∂x − ∂u/∂y, red (counter-clockwise) to blue (clockwise).
    Vorticity,
}

impl ColorBy {
    pub fn name(self) -> &'static str {
        match self {
            ColorBy::None => "none",
            ColorBy::Speed => "speed",
            ColorBy::Vorticity => "vorticity",
        }
    }
}

/// `--colorbar`: where a single render's colour bar goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Colorbar {
    /// No bar (the range is in the stats).
    #[default]
    None,
    /// A strip under the image, as wide as it.
    Append,
    /// Its own small figure beside the output: OUTPUT's stem + `.colorbar.png`.
    Separate,
}

/// A colormap (`--colormap`): one of [`Colormap::NAMES`], `_r` reversing it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Colormap {
    base: Base,
    reversed: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Base {
    Viridis,
    Magma,
    Inferno,
    Plasma,
    Cividis,
    Turbo,
    Rdbu,
    Piyg,
    Brbg,
    Coolwarm,
    Gray,
}

const BASES: [(&str, Base); 11] = [
    ("viridis", Base::Viridis),
    ("magma", Base::Magma),
    ("inferno", Base::Inferno),
    ("plasma", Base::Plasma),
    ("cividis", Base::Cividis),
    ("turbo", Base::Turbo),
    ("rdbu", Base::Rdbu),
    ("piyg", Base::Piyg),
    ("brbg", Base::Brbg),
    ("coolwarm", Base::Coolwarm),
    ("gray", Base::Gray),
];

impl Colormap {
    pub const VIRIDIS: Colormap = Colormap { base: Base::Viridis, reversed: false };
    /// Counter-clockwise (positive) red, clockwise blue.
    pub const RDBU_R: Colormap = Colormap { base: Base::Rdbu, reversed: true };
    pub const NAMES: &'static str = "viridis, magma, inferno, plasma, cividis, turbo, rdbu, piyg, brbg, coolwarm, gray (each also as NAME_r, reversed)";

    /// The map an attribute gets when none is named.
    pub fn default_for(by: ColorBy) -> Colormap {
        match by {
            ColorBy::Vorticity => Colormap::RDBU_R,
            _ => Colormap::VIRIDIS,
        }
    }

    pub fn name(self) -> String {
        let base = BASES.iter().find(|(_, b)| *b == self.base).map_or("?", |(n, _)| n);
        if self.reversed { format!("{base}_r") } else { base.to_string() }
    }

    /// Diverging maps have a light middle meant for a value of 0.
    pub fn is_diverging(self) -> bool {
        matches!(self.base, Base::Rdbu | Base::Piyg | Base::Brbg | Base::Coolwarm)
    }

    /// The colour (RGB in [0, 1], display-encoded) at t in [0, 1].
    pub fn eval(self, t: f64) -> [f32; 3] {
        let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
        let t = if self.reversed { 1.0 - t } else { t };
        let g = match self.base {
            Base::Viridis => colorous::VIRIDIS,
            Base::Magma => colorous::MAGMA,
            Base::Inferno => colorous::INFERNO,
            Base::Plasma => colorous::PLASMA,
            Base::Cividis => colorous::CIVIDIS,
            Base::Turbo => colorous::TURBO,
            Base::Rdbu => colorous::RED_BLUE,
            Base::Piyg => colorous::PINK_GREEN,
            Base::Brbg => colorous::BROWN_GREEN,
            Base::Coolwarm => return coolwarm(t),
            Base::Gray => return [t as f32; 3],
        };
        let c = g.eval_continuous(t);
        [c.r as f32 / 255.0, c.g as f32 / 255.0, c.b as f32 / 255.0]
    }
}

impl std::str::FromStr for Colormap {
    type Err = String;
    fn from_str(text: &str) -> Result<Colormap, String> {
        let lower = text.trim().to_ascii_lowercase();
        let (name, reversed) = match lower.strip_suffix("_r") {
            Some(n) => (n, true),
            None => (lower.as_str(), false),
        };
        BASES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, base)| Colormap { base, reversed })
            .ok_or_else(|| format!("unknown colormap '{text}' (expected one of {})", Colormap::NAMES))
    }
}

impl Serialize for Colormap {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

impl<'de> Deserialize<'de> for Colormap {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Colormap, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// Moreland's cool-warm map at t: Msh interpolation between his end
/// colours (59, 76, 192) and (180, 4, 38) through white at M = 88.
fn coolwarm(t: f64) -> [f32; 3] {
    let (m1, s1, h1) = srgb_to_msh([59.0 / 255.0, 76.0 / 255.0, 192.0 / 255.0]);
    let (m2, s2, h2) = srgb_to_msh([180.0 / 255.0, 4.0 / 255.0, 38.0 / 255.0]);
    let mid = m1.max(m2).max(88.0);
    // Both ends are saturated with hues over 60° apart: through white.
    let (a, b, u) =
        if t < 0.5 { ((m1, s1, h1), (mid, 0.0, 0.0), 2.0 * t) } else { ((mid, 0.0, 0.0), (m2, s2, h2), 2.0 * t - 1.0) };
    // The unsaturated end takes the hue of the saturated one, spun so the
    // path stays perceptually even.
    let spin = |(m, s, h): (f64, f64, f64), m_unsat: f64| {
        if m >= m_unsat {
            h
        } else {
            let spin = s * (m_unsat * m_unsat - m * m).sqrt() / (m * s.sin());
            if h > -std::f64::consts::FRAC_PI_3 { h + spin } else { h - spin }
        }
    };
    let (a, b) = if a.1 < 0.05 && b.1 > 0.05 {
        ((a.0, a.1, spin(b, a.0)), b)
    } else if b.1 < 0.05 && a.1 > 0.05 {
        (a, (b.0, b.1, spin(a, b.0)))
    } else {
        (a, b)
    };
    let lerp = |x: f64, y: f64| x + (y - x) * u;
    msh_to_srgb(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// D65 white in XYZ, as Moreland uses it.
const WHITE: [f64; 3] = [0.95047, 1.0, 1.08883];

fn lab_f(x: f64) -> f64 {
    if x > 0.008856 { x.cbrt() } else { 7.787 * x + 16.0 / 116.0 }
}

fn lab_f_inv(x: f64) -> f64 {
    if x > 0.20689 { x * x * x } else { (x - 16.0 / 116.0) / 7.787 }
}

fn srgb_to_msh(c: [f64; 3]) -> (f64, f64, f64) {
    let lin = c.map(|v| crate::output::srgb_decode(v as f32) as f64);
    let x = 0.4124 * lin[0] + 0.3576 * lin[1] + 0.1805 * lin[2];
    let y = 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2];
    let z = 0.0193 * lin[0] + 0.1192 * lin[1] + 0.9505 * lin[2];
    let (fx, fy, fz) = (lab_f(x / WHITE[0]), lab_f(y / WHITE[1]), lab_f(z / WHITE[2]));
    let (l, a, b) = (116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz));
    let m = (l * l + a * a + b * b).sqrt();
    (m, (l / m).acos(), b.atan2(a))
}

fn msh_to_srgb(m: f64, s: f64, h: f64) -> [f32; 3] {
    let (l, a, b) = (m * s.cos(), m * s.sin() * h.cos(), m * s.sin() * h.sin());
    let fy = (l + 16.0) / 116.0;
    let (x, y, z) =
        (WHITE[0] * lab_f_inv(fy + a / 500.0), WHITE[1] * lab_f_inv(fy), WHITE[2] * lab_f_inv(fy - b / 200.0));
    let lin = [
        3.2406 * x - 1.5372 * y - 0.4986 * z,
        -0.9689 * x + 1.8758 * y + 0.0415 * z,
        0.0557 * x - 0.2040 * y + 1.0570 * z,
    ];
    lin.map(|v| crate::output::srgb_encode(v.clamp(0.0, 1.0) as f32))
}

/// A colormap tabulated at 1024 points, linearly interpolated: an image's
/// pixels do not each pay for the map's spline (or coolwarm's Lab trip).
#[derive(Clone, Debug)]
pub struct Lut(Vec<[f32; 3]>);

impl Lut {
    const N: usize = 1024;

    pub fn new(map: Colormap) -> Lut {
        Lut((0..Self::N).map(|k| map.eval(k as f64 / (Self::N - 1) as f64)).collect())
    }

    /// The colour at t (NaN: black, an undefined attribute).
    pub fn eval(&self, t: f64) -> [f32; 3] {
        if t.is_nan() {
            return [0.0; 3];
        }
        let t = t.clamp(0.0, 1.0);
        let x = t * (Self::N - 1) as f64;
        let k = (x as usize).min(Self::N - 2);
        let f = (x - k as f64) as f32;
        let (a, b) = (self.0[k], self.0[k + 1]);
        [0, 1, 2].map(|c| a[c] + (b[c] - a[c]) * f)
    }
}

/// The colormap value (RGB in [0, 1]) at t in [0, 1] of the attribute's
/// default map.
pub fn colormap(by: ColorBy, t: f64) -> [f32; 3] {
    Colormap::default_for(by).eval(t)
}

/// How an image is coloured: the attribute, its map and the range the
/// map's ends stand for (`None`: from the image, see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColorSpec {
    pub by: ColorBy,
    pub map: Colormap,
    pub range: Option<[f64; 2]>,
}

impl ColorSpec {
    pub fn new(by: ColorBy, map: Option<Colormap>, range: Option<[f64; 2]>) -> ColorSpec {
        ColorSpec { by, map: map.unwrap_or(Colormap::default_for(by)), range }
    }
}

/// Parses `MIN,MAX` (`--color-range`): finite, MIN < MAX.
pub fn parse_range(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let nums: Option<Vec<f64>> = parts.iter().map(|p| p.parse::<f64>().ok()).collect();
    match nums.as_deref() {
        Some(&[lo, hi]) => check_range([lo, hi]).map_err(|m| format!("'{text}': {m}")),
        _ => Err(format!("'{text}': expected MIN,MAX, e.g. 0,2.5 or -1,1")),
    }
}

/// A range from a scene or manifest: `[MIN, MAX]` or `"MIN,MAX"`.
pub fn range_from_toml(v: &toml::Value) -> Result<[f64; 2], String> {
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    match v {
        toml::Value::String(text) => parse_range(text),
        toml::Value::Array(a) if a.len() == 2 => match (num(&a[0]), num(&a[1])) {
            (Some(lo), Some(hi)) => check_range([lo, hi]),
            _ => Err(format!("{v}: expected [MIN, MAX] numbers")),
        },
        _ => Err(format!("{v}: expected [MIN, MAX] or \"MIN,MAX\"")),
    }
}

/// A range's values are finite and increasing.
pub fn check_range(r: [f64; 2]) -> Result<[f64; 2], String> {
    if r.iter().all(|v| v.is_finite()) && r[0] < r[1] {
        Ok(r)
    } else {
        Err(format!("color range [{}, {}]: needs finite MIN < MAX", r[0], r[1]))
    }
}

/// The attribute at `p` (NaN where the field is undefined); vorticity by
/// central differences `h` wide (one-sided where a neighbour is outside or
/// undefined).
pub fn attribute_at(field: &dyn VectorField, p: DVec2, h: DVec2, by: ColorBy) -> f64 {
    let at = |p: DVec2| field.sample(p).filter(|v| v.is_finite());
    match by {
        ColorBy::Speed => at(p).map_or(f64::NAN, |v| v.length()),
        ColorBy::None => f64::NAN,
        ColorBy::Vorticity => {
            let (dx, dy) = (DVec2::new(0.5 * h.x, 0.0), DVec2::new(0.0, 0.5 * h.y));
            let diff = |a: DVec2, step: f64, pick: fn(DVec2) -> f64| match (at(p + a), at(p - a)) {
                (Some(x), Some(y)) => Some((pick(x) - pick(y)) / step),
                _ => at(p).and_then(|c| {
                    at(p + a).or(at(p - a).map(|y| 2.0 * c - y)).map(|x| (pick(x) - pick(c)) / (0.5 * step))
                }),
            };
            match (diff(dx, h.x, |v| v.y), diff(dy, h.y, |v| v.x)) {
                (Some(a), Some(b)) => a - b,
                _ => f64::NAN,
            }
        }
    }
}

/// The attribute at every pixel centre (row 0 at the top); NaN where the
/// field is undefined.
fn attribute(field: &dyn VectorField, w: u32, h: u32, by: ColorBy) -> Vec<f64> {
    let d = field.domain();
    let (px, py) = (d.width() / w as f64, d.height() / h as f64);
    (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            let p = DVec2::new(d.xmin + (i as f64 + 0.5) * px, d.ymax - (j as f64 + 0.5) * py);
            attribute_at(field, p, DVec2::new(px, py), by)
        })
        .collect()
}

/// The ink of the lines method coloured and sized by attributes along the
/// lines (`--color` on `lines`, `line_width_by`): per line, per point.
#[derive(Clone, Debug, Default)]
pub struct LinePaint {
    /// The colour attribute along each line, as the colormap's t in [0, 1]
    /// (NaN where undefined: black), and the colormap; `None`: black.
    pub value: Option<Vec<Vec<f64>>>,
    pub lut: Option<Lut>,
    /// The width's factor, in [0.2, 1]; `None`: 1.
    pub width: Option<Vec<Vec<f64>>>,
}

/// Paint for `lines`: colours from `color` (its range given, or from the
/// attribute over all line points: speed [0, s], vorticity [−s, s], s the
/// 99th percentile of |value|), widths w·(0.2 + 0.8·|a|/s) from `width_by`.
/// Returns the paint and the colour range used.
pub fn paint_lines(
    lines: &crate::streamlines::Streamlines,
    field: &dyn VectorField,
    color: Option<&ColorSpec>,
    width_by: ColorBy,
) -> (LinePaint, Option<[f64; 2]>) {
    let h = DVec2::splat(field.domain().width() / 1000.0);
    let values = |by: ColorBy| -> Vec<Vec<f64>> {
        lines.lines.iter().map(|l| l.points.iter().map(|p| attribute_at(field, *p, h, by)).collect()).collect()
    };
    let mut paint = LinePaint::default();
    let mut range = None;
    if let Some(spec) = color.filter(|c| c.by != ColorBy::None) {
        let v = values(spec.by);
        let r = spec.range.unwrap_or_else(|| {
            let s = scale(&v.concat());
            if spec.by == ColorBy::Vorticity { [-s, s] } else { [0.0, s] }
        });
        // NaN (undefined) stays NaN: black ink.
        let t = |a: &f64| ((a - r[0]) / (r[1] - r[0])).clamp(0.0, 1.0);
        paint.value = Some(v.iter().map(|l| l.iter().map(t).collect()).collect());
        paint.lut = Some(Lut::new(spec.map));
        range = Some(r);
    }
    if width_by != ColorBy::None {
        let v = values(width_by);
        let s = scale(&v.concat());
        paint.width = Some(
            v.iter()
                .map(|l| {
                    l.iter().map(|a| if a.is_finite() { 0.2 + 0.8 * (a.abs() / s).min(1.0) } else { 0.2 }).collect()
                })
                .collect(),
        );
    }
    (paint, range)
}

/// The range the colormap's ends stand for when none is given, over a
/// w × h image of `field`: speed [0, s], vorticity [−s, s].
pub fn default_range(field: &dyn VectorField, w: u32, h: u32, by: ColorBy) -> [f64; 2] {
    let s = scale(&attribute(field, w, h, by));
    if by == ColorBy::Vorticity { [-s, s] } else { [0.0, s] }
}

/// The 99th percentile of |values| (finite ones).
fn scale(values: &[f64]) -> f64 {
    let mut a: Vec<f64> = values.iter().filter(|v| v.is_finite()).map(|v| v.abs()).collect();
    if a.is_empty() {
        return 1.0;
    }
    a.sort_by(f64::total_cmp);
    let s = a[((a.len() - 1) as f64 * 0.99).round() as usize];
    if s > 0.0 { s } else { 1.0 }
}

#[cfg(test)]
/// The gray image `gray` (1 channel) times the default colormap of `by`;
/// `None` gives the gray unchanged. Pixels where the field is undefined
/// stay gray.
pub(crate) fn colorize(gray: &Raster, field: &dyn VectorField, by: ColorBy) -> Raster {
    colorize_with_range(gray, field, &ColorSpec::new(by, None, None)).0
}

/// The gray image times the colormap of `spec`, and the attribute values
/// the colormap's ends stand for (the given range; else speed [0, s],
/// vorticity [−s, s], s the 99th percentile of |value|).
pub fn colorize_with_range(gray: &Raster, field: &dyn VectorField, spec: &ColorSpec) -> (Raster, [f64; 2]) {
    if spec.by == ColorBy::None {
        return (gray.clone(), [0.0, 1.0]);
    }
    let values = attribute(field, gray.width, gray.height, spec.by);
    let range = spec.range.unwrap_or_else(|| {
        let s = scale(&values);
        if spec.by == ColorBy::Vorticity { [-s, s] } else { [0.0, s] }
    });
    let lut = Lut::new(spec.map);
    let g = crate::render::post::gray(gray);
    let mut data = Vec::with_capacity(g.len() * 3);
    for (v, a) in g.iter().zip(&values) {
        if !a.is_finite() {
            data.extend([*v; 3]);
            continue;
        }
        let t = (a - range[0]) / (range[1] - range[0]);
        data.extend(lut.eval(t).map(|c| c * v));
    }
    (Raster { width: gray.width, height: gray.height, channels: 3, data }, range)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{Domain, Expr};

    #[test]
    fn colormap_endpoints_match_the_published_tables() {
        // viridis: #440154 .. #fde725 (matplotlib); RdBu: #67001f .. #053061 (ColorBrewer).
        // colorous's spline through the RdBu scheme lands within one level
        // of ColorBrewer's end colours.
        let near = |c: [f32; 3], want: [u8; 3]| {
            let got = c.map(|v| (v * 255.0).round() as i32);
            assert!((0..3).all(|k| (got[k] - want[k] as i32).abs() <= 1), "{got:?} vs {want:?}");
        };
        near(colormap(ColorBy::Speed, 0.0), [0x44, 0x01, 0x54]);
        near(colormap(ColorBy::Speed, 1.0), [0xfd, 0xe7, 0x25]);
        // Vorticity: 0 (most clockwise) blue, 1 (most counter-clockwise) red.
        near(colormap(ColorBy::Vorticity, 0.0), [0x05, 0x30, 0x61]);
        near(colormap(ColorBy::Vorticity, 1.0), [0x67, 0x00, 0x1f]);
        let mid = colormap(ColorBy::Vorticity, 0.5);
        assert!(mid.iter().all(|&c| c > 0.9), "light at 0: {mid:?}");
    }

    fn near(c: [f32; 3], want: [u8; 3], tol: i32) -> bool {
        let got = c.map(|v| (v * 255.0).round() as i32);
        (0..3).all(|k| (got[k] - want[k] as i32).abs() <= tol)
    }

    #[test]
    fn coolwarm_follows_morelands_table() {
        // Moreland's published 257-entry table (and matplotlib's coolwarm,
        // which copies it): the ends, the white middle, the quarter points.
        let cw: Colormap = "coolwarm".parse().unwrap();
        for (t, want) in [
            (0.0, [59, 76, 192]),
            (0.25, [141, 176, 254]),
            (0.5, [221, 221, 221]),
            (0.75, [244, 154, 123]),
            (1.0, [180, 4, 38]),
        ] {
            assert!(near(cw.eval(t), want, 2), "coolwarm({t}) = {:?}, table {want:?}", cw.eval(t).map(|v| v * 255.0));
        }
    }

    #[test]
    fn colormaps_parse_reverse_and_tabulate() {
        for name in
            ["viridis", "magma", "inferno", "plasma", "cividis", "turbo", "rdbu", "piyg", "brbg", "coolwarm", "gray"]
        {
            let m: Colormap = name.parse().unwrap();
            assert_eq!(m.name(), name);
            let r: Colormap = format!("{}_R", name.to_uppercase()).parse().unwrap();
            assert_eq!(r.name(), format!("{name}_r"));
            assert_eq!(r.eval(0.2), m.eval(0.8), "{name}_r mirrors {name}");
            let lut = Lut::new(m);
            for t in [0.0, 0.013, 0.5, 0.77, 1.0] {
                let (a, b) = (lut.eval(t), m.eval(t));
                assert!((0..3).all(|c| (a[c] - b[c]).abs() < 1.0 / 255.0), "{name}({t}): table {a:?} vs {b:?}");
            }
        }
        // magma: #000004 .. #fcfdbf (matplotlib).
        let magma: Colormap = "magma".parse().unwrap();
        assert!(near(magma.eval(0.0), [0, 0, 4], 1) && near(magma.eval(1.0), [0xfc, 0xfd, 0xbf], 1));
        let e = "jet".parse::<Colormap>().unwrap_err();
        assert!(e.contains("'jet'") && e.contains("viridis"), "{e}");
        assert_eq!(parse_range("-1, 2.5"), Ok([-1.0, 2.5]));
        for bad in ["1,1", "2,1", "1", "a,b", "0,inf", "NaN,1", "1,2,3"] {
            assert!(parse_range(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_fixed_range_gives_equal_values_equal_colours_across_fields() {
        // Speed x + 1 over x in [-1, 1] and over [-1, 3]: equal x, equal
        // speed. Each image's own percentile scales them differently; one
        // given range colours them alike.
        let white = |w: u32| Raster { width: w, height: 4, channels: 1, data: vec![1.0; (w * 4) as usize] };
        let a = Expr::new("x + 1", "0", Domain::new(-1.0, -1.0, 1.0, 1.0)).unwrap();
        let b = Expr::new("x + 1", "0", Domain::new(-1.0, -1.0, 3.0, 1.0)).unwrap();
        let (ga, gb) = (white(16), white(32));
        let same = |spec: &ColorSpec| {
            let (ca, ra) = colorize_with_range(&ga, &a, spec);
            let (cb, rb) = colorize_with_range(&gb, &b, spec);
            let equal = (0..16).all(|i| (0..3).all(|c| ca.at(i, 2, c) == cb.at(i, 2, c)));
            (equal, ra, rb)
        };
        let (equal, ra, rb) = same(&ColorSpec::new(ColorBy::Speed, None, None));
        assert!(!equal && ra != rb, "own percentiles differ: {ra:?} {rb:?}");
        let (equal, ra, rb) = same(&ColorSpec::new(ColorBy::Speed, "magma".parse().ok(), Some([0.0, 4.0])));
        assert!(equal && ra == [0.0, 4.0] && rb == ra);
        // Beyond the range: the end colour.
        let spec = ColorSpec::new(ColorBy::Speed, None, Some([0.0, 1.0]));
        let (cb, _) = colorize_with_range(&gb, &b, &spec);
        let end = Colormap::VIRIDIS.eval(1.0);
        assert!((0..3u32).all(|c| (cb.at(31, 2, c) - end[c as usize]).abs() < 1e-6));
    }

    #[test]
    fn speed_and_vorticity_colour_where_they_should() {
        let d = Domain::new(-1.0, -1.0, 1.0, 1.0);
        let white = Raster { width: 16, height: 16, channels: 1, data: vec![1.0; 256] };
        // Speed grows with x: left pixels dark purple, right ones yellow.
        let f = Expr::new("x + 1", "0", d).unwrap();
        let c = colorize(&white, &f, ColorBy::Speed);
        assert_eq!(c.channels, 3);
        let px = |x: u32, y: u32| [c.at(x, y, 0), c.at(x, y, 1), c.at(x, y, 2)];
        assert!(px(0, 8)[2] > px(0, 8)[1], "left: blue over green {:?}", px(0, 8));
        assert!(px(15, 8)[0] > 0.8 && px(15, 8)[2] < 0.3, "right: yellow {:?}", px(15, 8));
        // Solid rotation u = -y, v = x: vorticity 2 everywhere, counter-clockwise: red.
        let f = Expr::new("-y", "x", d).unwrap();
        let c = colorize(&white, &f, ColorBy::Vorticity);
        assert!(c.at(5, 5, 0) > c.at(5, 5, 2), "red {:?}", [c.at(5, 5, 0), c.at(5, 5, 2)]);
        let f = Expr::new("y", "-x", d).unwrap();
        let c = colorize(&white, &f, ColorBy::Vorticity);
        assert!(c.at(5, 5, 2) > c.at(5, 5, 0), "clockwise: blue");
        // The gray modulates: black stays black.
        let black = Raster { data: vec![0.0; 256], ..white };
        assert!(colorize(&black, &f, ColorBy::Vorticity).data.iter().all(|v| *v == 0.0));
    }
}
