//! A second attribute in colour (the paper uses gray only and leaves colour
//! open): the gray image of any method is multiplied by a perceptual
//! colormap of the flow's speed (viridis) or vorticity (a diverging red–blue
//! map centred at 0: counter-clockwise red, clockwise blue), sampled at the
//! pixel centres. Colormaps come from `colorous` (d3-scale-chromatic's
//! tables). Both attributes are scaled by their 99th percentile over the
//! image (speed from 0, vorticity symmetrically), so a few extreme pixels
//! near a critical point do not wash the rest out.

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

/// The colormap value (RGB in [0, 1]) at t in [0, 1].
pub fn colormap(by: ColorBy, t: f64) -> [f32; 3] {
    let c = match by {
        ColorBy::Vorticity => colorous::RED_BLUE.eval_continuous(1.0 - t.clamp(0.0, 1.0)),
        _ => colorous::VIRIDIS.eval_continuous(t.clamp(0.0, 1.0)),
    };
    [c.r as f32 / 255.0, c.g as f32 / 255.0, c.b as f32 / 255.0]
}

/// The attribute at every pixel centre (row 0 at the top); NaN where the
/// field is undefined.
fn attribute(field: &dyn VectorField, w: u32, h: u32, by: ColorBy) -> Vec<f64> {
    let d = field.domain();
    let (px, py) = (d.width() / w as f64, d.height() / h as f64);
    let at = |p: DVec2| field.sample(p).filter(|v| v.is_finite());
    (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            let p = DVec2::new(d.xmin + (i as f64 + 0.5) * px, d.ymax - (j as f64 + 0.5) * py);
            match by {
                ColorBy::Speed => at(p).map_or(f64::NAN, |v| v.length()),
                _ => {
                    // Central differences a pixel wide (one-sided where a
                    // neighbour is outside or undefined).
                    let (dx, dy) = (DVec2::new(0.5 * px, 0.0), DVec2::new(0.0, 0.5 * py));
                    let diff = |a: DVec2, b: DVec2, step: f64, pick: fn(DVec2) -> f64| match (at(p + a), at(p - a)) {
                        (Some(x), Some(y)) => Some((pick(x) - pick(y)) / step),
                        _ => at(p).and_then(|c| at(p + b).map(|x| (pick(x) - pick(c)) / (0.5 * step))),
                    };
                    let dvdx = diff(dx, dx, px, |v| v.y);
                    let dudy = diff(dy, dy, py, |v| v.x);
                    match (dvdx, dudy) {
                        (Some(a), Some(b)) => a - b,
                        _ => f64::NAN,
                    }
                }
            }
        })
        .collect()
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
/// The gray image `gray` (1 channel) times the colormap of `by`; `None`
/// gives the gray unchanged. Pixels where the field is undefined stay gray.
pub(crate) fn colorize(gray: &Raster, field: &dyn VectorField, by: ColorBy) -> Raster {
    colorize_with_range(gray, field, by).0
}

/// As [`colorize`], and the attribute values the colormap's ends stand for
/// (speed: [0, s]; vorticity: [−s, s]; s the 99th percentile of |value|).
pub fn colorize_with_range(gray: &Raster, field: &dyn VectorField, by: ColorBy) -> (Raster, [f64; 2]) {
    if by == ColorBy::None {
        return (gray.clone(), [0.0, 1.0]);
    }
    let values = attribute(field, gray.width, gray.height, by);
    let s = scale(&values);
    let range = if by == ColorBy::Vorticity { [-s, s] } else { [0.0, s] };
    let g = crate::render::post::gray(gray);
    let mut data = Vec::with_capacity(g.len() * 3);
    for (v, a) in g.iter().zip(&values) {
        if !a.is_finite() {
            data.extend([*v; 3]);
            continue;
        }
        let t = match by {
            ColorBy::Vorticity => 0.5 + 0.5 * a / s,
            _ => a / s,
        };
        data.extend(colormap(by, t).map(|c| c * v));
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
