//! The `lines` baseline: evenly-spaced streamlines drawn as anti-aliased dark
//! lines on white, their ends faded (eq. 2), optionally with arrowheads
//! showing the flow's direction. On the CPU: it is a 2D rasterization of at
//! most a few hundred thousand short segments, done in tens of
//! milliseconds, and needs no device.
//!
//! Each pixel's coverage by a segment is the box-filtered capsule
//! `clamp(w/2 + 1/2 − d, 0, 1)` (d the distance from the pixel centre, w the
//! width, both in pixels), times the fade interpolated at the closest point.
//! Coverage combines by maximum, so joints and crossings of one line do not
//! darken twice. With `line_ends = "taper"` the fade narrows the line
//! instead (width w·f at full ink): the ink per unit length is the same,
//! and it is what vector output draws (`render/vector.rs`), since a path's
//! opacity cannot vary along it.
//!
//! Arrowheads (`--arrows`): filled triangles, `arrow_spacing` d_sep apart
//! along each line's arc length (centred on the line, one on a line too
//! short for two), 0.8 d_sep long (at least 4 line widths), 0.6 of that
//! wide, pointing along the line's point order, which is the flow's
//! direction; scaled by the fade where they sit, none where it is below ½.
//! Raster coverage is the box-filtered signed distance to the triangle.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::field::Domain;
use crate::raster::Raster;
use crate::render::color::LinePaint;
use crate::streamlines::{Streamline, Streamlines};

/// How a faded end is drawn (`[render] line_ends`, `--line-ends`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LineEnds {
    /// Lighter ink (coverage times f).
    #[default]
    Fade,
    /// A narrower line (width times f), full ink.
    Taper,
}

/// How the lines method draws (besides the set of lines).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LineStyle {
    pub width_px: f64,
    pub ends: LineEnds,
    /// Arrowheads every `arrow_spacing` d_sep along each line.
    pub arrows: bool,
    pub arrow_spacing: f64,
    /// The separation, in domain units (arrows scale with it).
    pub d_sep: f64,
}

impl LineStyle {
    /// Plain lines `width_px` wide, faded ends, no arrows.
    pub fn plain(width_px: f64) -> LineStyle {
        LineStyle { width_px, ends: LineEnds::Fade, arrows: false, arrow_spacing: DEFAULT_ARROW_SPACING, d_sep: 0.0 }
    }
}

/// Arrowheads this many d_sep apart along a line, unless a scene says otherwise.
pub const DEFAULT_ARROW_SPACING: f64 = 5.0;

/// How domain coordinates map to pixels: uniform scale, domain centred,
/// row 0 at the top (y_max).
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub width: u32,
    pub height: u32,
    scale: f64,
    offset: DVec2,
    domain: Domain,
}

impl View {
    pub fn new(domain: Domain, width: u32, height: u32) -> View {
        let scale = (width as f64 / domain.width()).min(height as f64 / domain.height());
        let offset =
            DVec2::new((width as f64 - domain.width() * scale) / 2.0, (height as f64 - domain.height() * scale) / 2.0);
        View { width, height, scale, offset, domain }
    }

    /// Pixels per domain unit.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    pub fn domain(&self) -> Domain {
        self.domain
    }

    /// Pixel coordinates (continuous; pixel (i, j) has its centre at i+½, j+½).
    pub fn to_px(&self, p: DVec2) -> DVec2 {
        DVec2::new(
            self.offset.x + (p.x - self.domain.xmin) * self.scale,
            self.offset.y + (self.domain.ymax - p.y) * self.scale,
        )
    }
}

/// A line in pixel coordinates: its points and the half-width of ink at
/// each (0 where the taper ends it), and the ink's strength at each (the
/// fade, or 1 with a taper).
pub struct InkLine {
    pub points: Vec<DVec2>,
    pub half_width: Vec<f64>,
    pub strength: Vec<f64>,
}

/// The line as drawn in `view` under `style`, its width times `width` at
/// each point where given; `None` where it has no ink.
pub fn ink_line(line: &Streamline, view: &View, style: &LineStyle, width: Option<&[f64]>) -> Option<InkLine> {
    if line.points.len() < 2 || line.fade.iter().all(|f| *f <= 0.0) {
        return None;
    }
    let points: Vec<DVec2> = line.points.iter().map(|p| view.to_px(*p)).collect();
    let half = style.width_px / 2.0;
    let (mut half_width, strength) = match style.ends {
        LineEnds::Fade => (vec![half; points.len()], line.fade.clone()),
        LineEnds::Taper => (line.fade.iter().map(|f| half * f.clamp(0.0, 1.0)).collect(), vec![1.0; points.len()]),
    };
    if let Some(w) = width {
        half_width.iter_mut().zip(w).for_each(|(h, f)| *h *= f);
    }
    Some(InkLine { points, half_width, strength })
}

/// The arrowheads of a line in pixel coordinates: tip, left and right base
/// corner (see the module doc).
pub fn arrowheads(line: &Streamline, view: &View, style: &LineStyle) -> Vec<[DVec2; 3]> {
    arrowheads_at(line, view, style).into_iter().map(|(t, _)| t).collect()
}

/// [`arrowheads`], each with the index of the line point nearest its centre.
pub fn arrowheads_at(line: &Streamline, view: &View, style: &LineStyle) -> Vec<([DVec2; 3], usize)> {
    if !style.arrows || line.points.len() < 2 {
        return Vec::new();
    }
    let pts: Vec<DVec2> = line.points.iter().map(|p| view.to_px(*p)).collect();
    let mut arc = vec![0.0; pts.len()];
    for k in 1..pts.len() {
        arc[k] = arc[k - 1] + (pts[k] - pts[k - 1]).length();
    }
    let total = arc[pts.len() - 1];
    let d_sep_px = style.d_sep * view.scale;
    let length = (0.8 * d_sep_px).max(4.0 * style.width_px);
    let spacing = (style.arrow_spacing * d_sep_px).max(2.0 * length);
    if total < 2.0 * length {
        return Vec::new();
    }
    // Point and fade at arc length s.
    let at = |s: f64| -> (DVec2, f64, usize) {
        let s = s.clamp(0.0, total);
        let k = arc.partition_point(|&a| a < s).clamp(1, pts.len() - 1);
        let seg = arc[k] - arc[k - 1];
        let t = if seg > 0.0 { (s - arc[k - 1]) / seg } else { 0.0 };
        (
            pts[k - 1].lerp(pts[k], t),
            line.fade[k - 1] + (line.fade[k] - line.fade[k - 1]) * t,
            if t < 0.5 { k - 1 } else { k },
        )
    };
    let n = (total / spacing).floor().max(1.0) as usize;
    let first = (total - (n - 1) as f64 * spacing) / 2.0;
    let mut out = Vec::new();
    for k in 0..n {
        let s = first + k as f64 * spacing;
        let (p, f, nearest) = at(s);
        if f < 0.5 {
            continue;
        }
        let l = length * f.min(1.0);
        let dir = at(s + l / 2.0).0 - at(s - l / 2.0).0;
        if dir.length_squared() <= 0.0 {
            continue;
        }
        let d = dir.normalize();
        let n = DVec2::new(-d.y, d.x);
        let (tip, base) = (p + d * (l / 2.0), p - d * (l / 2.0));
        out.push(([tip, base + n * (0.3 * l), base - n * (0.3 * l)], nearest));
    }
    out
}

/// The signed distance from `c` to the triangle (negative inside).
fn triangle_distance(t: &[DVec2; 3], c: DVec2) -> f64 {
    let mut d = f64::INFINITY;
    let mut inside = true;
    let orient = (t[1] - t[0]).perp_dot(t[2] - t[0]).signum();
    for k in 0..3 {
        let (a, b) = (t[k], t[(k + 1) % 3]);
        let e = b - a;
        let h = ((c - a).dot(e) / e.length_squared().max(1e-300)).clamp(0.0, 1.0);
        d = d.min((a + e * h - c).length());
        if e.perp_dot(c - a) * orient < 0.0 {
            inside = false;
        }
    }
    if inside { -d } else { d }
}

/// Renders `lines` into a gray raster (1 = white background, 0 = full ink).
pub fn render_lines(lines: &Streamlines, width: u32, height: u32, style: &LineStyle) -> Raster {
    render_lines_painted(lines, width, height, style, &LinePaint::default())
}

/// [`render_lines`] with the ink coloured and sized by `paint`: an RGB
/// raster where it has colours (each pixel the colour of the segment that
/// covers it most, over white).
pub fn render_lines_painted(
    lines: &Streamlines,
    width: u32,
    height: u32,
    style: &LineStyle,
    paint: &LinePaint,
) -> Raster {
    let view = View::new(lines.domain, width, height);
    let n = width as usize * height as usize;
    let mut ink = vec![0.0f32; n];
    let lut = paint.lut.as_ref().filter(|_| paint.value.is_some());
    let mut rgb = if lut.is_some() { vec![[0.0f32; 3]; n] } else { Vec::new() };
    // The nearest ink's distance per pixel: of two segments covering a
    // pixel fully, the colour is the nearer's (the one whose closest point
    // is the pixel's own place along the line, not an end cap's).
    let mut near = if lut.is_some() { vec![f64::INFINITY; n] } else { Vec::new() };
    let mut put = |x: i64, y: i64, v: f32, c: [f32; 3], dist: f64| {
        let k = y as usize * width as usize + x as usize;
        let nearer = near.get(k).is_some_and(|d| dist < *d);
        if v > ink[k] || (v == ink[k] && nearer) {
            ink[k] = v;
            if let Some(px) = rgb.get_mut(k) {
                *px = c;
                near[k] = dist;
            }
        }
    };
    let bounds = |lo: DVec2, hi: DVec2| {
        (
            lo.x.floor().max(0.0) as i64,
            lo.y.floor().max(0.0) as i64,
            (hi.x.ceil() as i64).min(width as i64 - 1),
            (hi.y.ceil() as i64).min(height as i64 - 1),
        )
    };
    for (i, line) in lines.lines.iter().enumerate() {
        let widths = paint.width.as_ref().map(|w| w[i].as_slice());
        let values = paint.value.as_ref().map(|c| c[i].as_slice());
        let Some(l) = ink_line(line, &view, style, widths) else { continue };
        // The attribute is interpolated along a segment, then mapped: equal
        // values, equal colours, however the points fall.
        let colour = |k: usize, t: f64| match (values, lut) {
            (Some(v), Some(lut)) => lut.eval(v[k] + (v[(k + 1).min(v.len() - 1)] - v[k]) * t),
            _ => [0.0; 3],
        };
        for k in 0..l.points.len() - 1 {
            let (a, b) = (l.points[k], l.points[k + 1]);
            let (fa, fb) = (l.strength[k], l.strength[k + 1]);
            let (ha, hb) = (l.half_width[k] + 0.5, l.half_width[k + 1] + 0.5);
            if fa <= 0.0 && fb <= 0.0 {
                continue;
            }
            let reach = DVec2::splat(ha.max(hb));
            let (x0, y0, x1, y1) = bounds(a.min(b) - reach, a.max(b) + reach);
            let d = b - a;
            let l2 = d.length_squared();
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let c = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let t = if l2 > 0.0 { ((c - a).dot(d) / l2).clamp(0.0, 1.0) } else { 0.0 };
                    let dist = (a + d * t - c).length();
                    let cover = (ha + (hb - ha) * t - dist).clamp(0.0, 1.0);
                    if cover <= 0.0 {
                        continue;
                    }
                    put(x, y, (cover * (fa + (fb - fa) * t)) as f32, colour(k, t), dist);
                }
            }
        }
        for (tri, at) in arrowheads_at(line, &view, style) {
            let c = colour(at, 0.0);
            let lo = tri[0].min(tri[1]).min(tri[2]) - DVec2::splat(1.0);
            let hi = tri[0].max(tri[1]).max(tri[2]) + DVec2::splat(1.0);
            let (x0, y0, x1, y1) = bounds(lo, hi);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let sd = triangle_distance(&tri, DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                    let cover = (0.5 - sd).clamp(0.0, 1.0);
                    if cover > 0.0 {
                        put(x, y, cover as f32, c, sd.max(0.0));
                    }
                }
            }
        }
    }
    if rgb.is_empty() {
        return Raster { width, height, channels: 1, data: ink.into_iter().map(|v| 1.0 - v).collect() };
    }
    let data = ink.iter().zip(&rgb).flat_map(|(v, c)| c.map(|c| 1.0 - v + v * c)).collect();
    Raster { width, height, channels: 3, data }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streamlines::LineKind;

    fn one(points: Vec<DVec2>, fade: Vec<f64>) -> Streamlines {
        Streamlines {
            domain: Domain::new(0.0, 0.0, 1.0, 1.0),
            periodic: [false, false],
            lines: vec![Streamline {
                points,
                fade,
                g_left: 0.0,
                g_right: 1.0,
                height: 0.0,
                kind: LineKind::Streamline,
            }],
        }
    }

    #[test]
    fn a_horizontal_line_covers_its_width() {
        // y = 0.5 is the boundary between rows 7 and 8 of 16; 3 px wide.
        let r = render_lines(
            &one(vec![DVec2::new(0.0, 0.5), DVec2::new(1.0, 0.5)], vec![1.0, 1.0]),
            16,
            16,
            &LineStyle::plain(3.0),
        );
        let col: Vec<f32> = (0..16).map(|y| r.at(8, y, 0)).collect();
        assert_eq!(col[7], 0.0);
        assert_eq!(col[8], 0.0);
        assert_eq!((col[6], col[9]), (0.5, 0.5), "half-covered pixels");
        assert_eq!(col[3], 1.0);
        let ink: f32 = col.iter().map(|v| 1.0 - v).sum();
        assert!((ink - 3.0).abs() < 1e-6, "box filter keeps the ink: {ink}");
    }

    #[test]
    fn fade_scales_the_ink_and_y_points_up() {
        let r = render_lines(
            &one(vec![DVec2::new(0.5, 0.0), DVec2::new(0.5, 1.0)], vec![0.0, 1.0]),
            32,
            32,
            &LineStyle::plain(2.0),
        );
        // Bottom (y = 0, row 31) faded out, top (row 0) full.
        assert!(r.at(16, 31, 0) > 0.9);
        assert!(r.at(16, 0, 0) < 0.1);
        assert!((r.at(16, 16, 0) - 0.5).abs() < 0.1);
    }

    #[test]
    fn view_centres_a_wide_domain() {
        let v = View::new(Domain::new(0.0, 0.0, 2.0, 1.0), 100, 100);
        assert_eq!(v.to_px(DVec2::new(0.0, 1.0)), DVec2::new(0.0, 25.0));
        assert_eq!(v.to_px(DVec2::new(2.0, 0.0)), DVec2::new(100.0, 75.0));
    }

    fn ink(r: &Raster) -> f64 {
        r.data.iter().map(|v| 1.0 - *v as f64).sum()
    }

    #[test]
    fn a_taper_keeps_the_fades_ink_and_narrows_the_ends() {
        // A line fading in over its left half: equal ink either way (width
        // times f against coverage times f), the taper darker and narrower.
        let n = 200;
        let points: Vec<DVec2> = (0..=n).map(|k| DVec2::new(k as f64 / n as f64, 0.5)).collect();
        let fade: Vec<f64> = (0..=n).map(|k| (2.0 * k as f64 / n as f64).min(1.0)).collect();
        let lines = one(points, fade);
        let faded = render_lines(&lines, 128, 128, &LineStyle::plain(4.0));
        let taper = render_lines(&lines, 128, 128, &LineStyle { ends: LineEnds::Taper, ..LineStyle::plain(4.0) });
        let (a, b) = (ink(&faded), ink(&taper));
        assert!((a - b).abs() < 0.03 * a, "ink: fade {a:.1}, taper {b:.1}");
        // At a quarter (f = 0.5): the fade is 4 px of half ink, the taper 2 px of full ink.
        let col = |r: &Raster| (0..128).map(|y| 1.0 - r.at(32, y, 0)).collect::<Vec<f32>>();
        let (cf, ct) = (col(&faded), col(&taper));
        let dark = |c: &[f32], v: f32| c.iter().filter(|x| **x >= v).count();
        assert_eq!(dark(&cf, 0.99), 0, "faded: no full ink at f = 0.5");
        assert!(dark(&ct, 0.99) >= 1 && dark(&ct, 0.01) <= 4, "taper: {ct:?}");
    }

    #[test]
    fn arrowheads_point_along_the_line_and_space_evenly() {
        // A line left to right across a unit domain, d_sep 0.05: arrows 5
        // d_sep = 0.25 apart, centred, pointing +x.
        let points: Vec<DVec2> = (0..=100).map(|k| DVec2::new(k as f64 / 100.0, 0.5)).collect();
        let lines = one(points.clone(), vec![1.0; 101]);
        let view = View::new(lines.domain, 200, 200);
        let style = LineStyle { arrows: true, d_sep: 0.05, ..LineStyle::plain(1.0) };
        let heads = arrowheads(&lines.lines[0], &view, &style);
        assert_eq!(heads.len(), 4);
        let centres: Vec<f64> = heads.iter().map(|t| (t[0].x + (t[1].x + t[2].x) / 2.0) / 2.0).collect();
        for (k, c) in centres.iter().enumerate() {
            assert!((c - (25.0 + 50.0 * k as f64)).abs() < 1e-9, "{centres:?}");
        }
        for t in &heads {
            assert!(t[0].x > t[1].x && (t[1].x - t[2].x).abs() < 1e-9, "tip ahead of the base: {t:?}");
            assert!(((t[0].x - t[1].x) - 8.0).abs() < 1e-9, "0.8 d_sep = 8 px long");
            assert!(((t[1].y - t[2].y).abs() - 4.8).abs() < 1e-9, "0.6 of that wide");
        }
        // Reversed point order: reversed arrows.
        let back = one(points.into_iter().rev().collect(), vec![1.0; 101]);
        assert!(arrowheads(&back.lines[0], &view, &style).iter().all(|t| t[0].x < t[1].x));
        // Drawn: the raster has more ink with arrows, all near the line.
        let plain = render_lines(&lines, 200, 200, &LineStyle::plain(1.0));
        let with = render_lines(&lines, 200, 200, &style);
        let extra = ink(&with) - ink(&plain);
        // Four triangles of 19.2 px², less the ~7.5 px² under the 1 px line each.
        assert!(extra > 4.0 * (19.2 - 8.0) && extra < 4.0 * 19.2, "arrow ink {extra}");
        assert!((0..200).all(|x| (0..90).all(|y| with.at(x, y, 0) == 1.0)), "nothing far from the line");
        // Where the fade is under 1/2: no arrow.
        let faint = one((0..=100).map(|k| DVec2::new(k as f64 / 100.0, 0.5)).collect(), vec![0.4; 101]);
        assert!(arrowheads(&faint.lines[0], &view, &style).is_empty());
    }

    #[test]
    fn triangle_distance_is_signed() {
        let t = [DVec2::new(0.0, 0.0), DVec2::new(4.0, 0.0), DVec2::new(0.0, 4.0)];
        assert!((triangle_distance(&t, DVec2::new(1.0, 1.0)) + 1.0).abs() < 1e-12);
        assert!((triangle_distance(&t, DVec2::new(-2.0, 1.0)) - 2.0).abs() < 1e-12);
        let r = [t[0], t[2], t[1]];
        assert_eq!(triangle_distance(&r, DVec2::new(1.0, 1.0)), triangle_distance(&t, DVec2::new(1.0, 1.0)));
    }

    #[test]
    fn paint_colours_the_ink_along_the_line_and_scales_its_width() {
        // Red at the left end to blue at the right, width falling to 0.2.
        let n = 100;
        let points: Vec<DVec2> = (0..=n).map(|k| DVec2::new(k as f64 / n as f64, 0.5)).collect();
        let lines = one(points, vec![1.0; n + 1]);
        let value: Vec<f64> = (0..=n).map(|k| k as f64 / n as f64).collect();
        let width: Vec<f64> = (0..=n).map(|k| 1.0 - 0.8 * k as f64 / n as f64).collect();
        let rdbu: crate::render::color::Colormap = "rdbu".parse().unwrap();
        let lut = crate::render::color::Lut::new(rdbu);
        let paint = LinePaint { value: Some(vec![value]), lut: Some(lut), width: Some(vec![width]) };
        let r = render_lines_painted(&lines, 64, 64, &LineStyle::plain(6.0), &paint);
        assert_eq!(r.channels, 3);
        let px = |x: u32, y: u32| [0, 1, 2].map(|c| r.at(x, y, c));
        assert_eq!(px(8, 8), [1.0; 3], "white away from the line");
        // The most inked pixel of a column (the thin end covers none whole).
        let darkest = |x: u32| (0..64).map(|y| px(x, y)).min_by(|a, b| a[1].total_cmp(&b[1])).unwrap();
        let (left, right) = (darkest(6), darkest(58));
        // RdBu: dark red at 0, dark blue at 1.
        assert!(left[0] > 0.4 && left[0] > 3.0 * left[2], "red at the left: {left:?}");
        assert!(right[2] > 0.3 && right[2] > 2.0 * right[0], "blue at the right: {right:?}");
        // Width: 6 px at the left, about 1.5 px at the right.
        let inked = |x: u32| (0..64).filter(|&y| px(x, y)[1] < 0.5).count();
        assert!(inked(4) >= 5 && inked(60) <= 3, "{} vs {}", inked(4), inked(60));
        // Unpainted: one gray channel, as before.
        assert_eq!(render_lines_painted(&lines, 64, 64, &LineStyle::plain(6.0), &LinePaint::default()).channels, 1);
    }
}
