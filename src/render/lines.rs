//! The `lines` baseline: evenly-spaced streamlines drawn as anti-aliased dark
//! lines on white, their ends faded (eq. 2). On the CPU: it is a 2D
//! rasterization of at most a few hundred thousand short segments, done in
//! tens of milliseconds, and needs no device.
//!
//! Each pixel's coverage by a segment is the box-filtered capsule
//! `clamp(w/2 + 1/2 − d, 0, 1)` (d the distance from the pixel centre, w the
//! width, both in pixels), times the fade interpolated at the closest point.
//! Coverage combines by maximum, so joints and crossings of one line do not
//! darken twice.

use glam::DVec2;

use crate::field::Domain;
use crate::raster::Raster;
use crate::streamlines::Streamlines;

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

    /// Pixel coordinates (continuous; pixel (i, j) has its centre at i+½, j+½).
    pub fn to_px(&self, p: DVec2) -> DVec2 {
        DVec2::new(
            self.offset.x + (p.x - self.domain.xmin) * self.scale,
            self.offset.y + (self.domain.ymax - p.y) * self.scale,
        )
    }
}

/// Renders `lines` into a gray raster (1 = white background, 0 = full ink).
pub fn render_lines(lines: &Streamlines, width: u32, height: u32, line_width_px: f64) -> Raster {
    let view = View::new(lines.domain, width, height);
    let mut ink = vec![0.0f32; width as usize * height as usize];
    let half = line_width_px / 2.0 + 0.5;
    for line in &lines.lines {
        for (k, w) in line.points.windows(2).enumerate() {
            let (a, b) = (view.to_px(w[0]), view.to_px(w[1]));
            let (fa, fb) = (line.fade[k], line.fade[k + 1]);
            if fa <= 0.0 && fb <= 0.0 {
                continue;
            }
            let lo = a.min(b) - DVec2::splat(half);
            let hi = a.max(b) + DVec2::splat(half);
            let x0 = lo.x.floor().max(0.0) as i64;
            let y0 = lo.y.floor().max(0.0) as i64;
            let x1 = (hi.x.ceil() as i64).min(width as i64 - 1);
            let y1 = (hi.y.ceil() as i64).min(height as i64 - 1);
            let d = b - a;
            let l2 = d.length_squared();
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let c = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    let t = if l2 > 0.0 { ((c - a).dot(d) / l2).clamp(0.0, 1.0) } else { 0.0 };
                    let dist = (a + d * t - c).length();
                    let cover = (half - dist).clamp(0.0, 1.0);
                    if cover <= 0.0 {
                        continue;
                    }
                    let f = fa + (fb - fa) * t;
                    let v = (cover * f) as f32;
                    let px = &mut ink[y as usize * width as usize + x as usize];
                    if v > *px {
                        *px = v;
                    }
                }
            }
        }
    }
    Raster { width, height, channels: 1, data: ink.into_iter().map(|v| 1.0 - v).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streamlines::{LineKind, Streamline};

    fn one(points: Vec<DVec2>, fade: Vec<f64>) -> Streamlines {
        Streamlines {
            domain: Domain::new(0.0, 0.0, 1.0, 1.0),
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
        let r = render_lines(&one(vec![DVec2::new(0.0, 0.5), DVec2::new(1.0, 0.5)], vec![1.0, 1.0]), 16, 16, 3.0);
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
        let r = render_lines(&one(vec![DVec2::new(0.5, 0.0), DVec2::new(0.5, 1.0)], vec![0.0, 1.0]), 32, 32, 2.0);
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
}
