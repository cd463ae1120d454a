//! What turns an image into a figure: text (panel labels, letters, tick
//! labels) drawn with `ab_glyph` and the bundled DejaVu Sans (assets/fonts,
//! with its licence), and the colour bar of a colourized render, appended
//! under the image or written as its own small figure. Sizes follow the
//! image width, so a bar under a 2048-px render is as legible in print as
//! one under a 256-px render.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use serde::Serialize;

use crate::Error;
use crate::raster::Raster;
use crate::render::color::{ColorBy, Colormap, Lut};

const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
pub const BACKGROUND: f32 = 1.0;

fn font() -> Result<FontRef<'static>, Error> {
    FontRef::try_from_slice(FONT).map_err(|e| Error::Input(format!("bundled font: {e}")))
}

/// The advance width of `text` at `px` pixels per em.
pub fn text_width(text: &str, px: f32) -> Result<f32, Error> {
    let font = font()?;
    let s = font.as_scaled(PxScale::from(px));
    Ok(text.chars().map(|c| s.h_advance(s.glyph_id(c))).sum())
}

/// Where a line of text sits relative to its anchor x.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    Left,
    Centre,
    Right,
}

/// Draws `text` in black at `px` pixels per em (smaller where it would be
/// wider than `max_width`), its baseline at `y`, anchored at `x` by `align`.
pub fn draw_text(
    image: &mut Raster,
    text: &str,
    x: f32,
    y: f32,
    px: f32,
    max_width: f32,
    align: Align,
) -> Result<(), Error> {
    let font = font()?;
    let natural = text_width(text, px)?;
    let px = if natural > max_width { (px * max_width / natural).max(6.0) } else { px };
    let width = text_width(text, px)?;
    let scaled = font.as_scaled(PxScale::from(px));
    let mut caret = match align {
        Align::Left => x,
        Align::Centre => x - width / 2.0,
        Align::Right => x - width,
    };
    for ch in text.chars() {
        let glyph = scaled.scaled_glyph(ch);
        let advance = scaled.h_advance(glyph.id);
        let glyph = ab_glyph::Glyph { position: point(caret, y), ..glyph };
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let (px, py) = (b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64);
                if px >= 0 && py >= 0 && (px as u32) < image.width && (py as u32) < image.height {
                    let k = ((py as u32 * image.width + px as u32) * image.channels) as usize;
                    for c in 0..image.channels.min(3) as usize {
                        image.data[k + c] = (image.data[k + c] * (1.0 - coverage)).max(0.0);
                    }
                }
            });
        }
        caret += advance;
    }
    Ok(())
}

/// The text size of labels on a figure `width` pixels wide.
pub fn label_px(width: u32) -> f32 {
    (width as f32 / 36.0).clamp(11.0, 40.0)
}

/// A colour bar as drawn: the values at its ends and its pixels in the
/// figure it was drawn on (x, y, width, height).
#[derive(Clone, Debug, Serialize)]
pub struct ColorBar {
    pub attribute: ColorBy,
    pub colormap: String,
    pub range: [f64; 2],
    pub rect: [u32; 4],
    /// A separate bar's file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

/// A tick label: 3 significant digits, no trailing zeros.
fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-3..5).contains(&mag) {
        return format!("{v:.2e}");
    }
    let decimals = (2 - mag).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

/// A white strip `width` wide with the colormap from range[0] (left) to
/// range[1] (right), ticks and labels at the ends (and at 0 where a
/// diverging map's range holds it), the attribute named in the middle.
/// Returns the strip and the bar's rectangle in it.
pub fn color_bar(by: ColorBy, map: Colormap, range: [f64; 2], width: u32) -> Result<(Raster, [u32; 4]), Error> {
    let px = label_px(width);
    let margin = (px * 0.8).round() as u32;
    let bar_h = (px * 1.1).round() as u32;
    let tick_h = (px * 0.35).round().max(2.0) as u32;
    let height = margin + bar_h + tick_h + (px * 1.4).round() as u32 + margin / 2;
    let bw = width.saturating_sub(2 * margin).max(1);
    let mut strip = Raster { width, height, channels: 3, data: vec![BACKGROUND; (width * height * 3) as usize] };
    let rect = [margin.min(width - 1), margin, bw.min(width), bar_h];
    let lut = Lut::new(map);
    for i in 0..rect[2] {
        let c = lut.eval((i as f64 + 0.5) / rect[2] as f64);
        for j in 0..bar_h {
            let k = (((rect[1] + j) * width + rect[0] + i) * 3) as usize;
            strip.data[k..k + 3].copy_from_slice(&c);
        }
    }
    let mut ticks = vec![(range[0], Align::Left), (range[1], Align::Right)];
    if map.is_diverging() && range[0] < 0.0 && range[1] > 0.0 {
        ticks.push((0.0, Align::Centre));
    }
    let baseline = (rect[1] + bar_h + tick_h) as f32 + px * 1.05;
    for &(v, align) in &ticks {
        let t = (v - range[0]) / (range[1] - range[0]);
        let x = (rect[0] as f64 + t * (rect[2] - 1) as f64).round() as u32;
        for j in 0..tick_h {
            let k = (((rect[1] + bar_h + j) * width + x) * 3) as usize;
            strip.data[k..k + 3].fill(0.0);
        }
        draw_text(&mut strip, &tick(v), x as f32, baseline, px, rect[2] as f32 / 3.0, align)?;
    }
    let name = match by {
        ColorBy::Vorticity => "vorticity",
        ColorBy::Speed => "speed",
        ColorBy::None => "",
    };
    // The name sits between the end labels, left of a 0 tick's place.
    let centre = if ticks.len() == 3 { rect[0] as f32 + rect[2] as f32 * 0.25 } else { width as f32 / 2.0 };
    draw_text(&mut strip, name, centre, baseline, px, rect[2] as f32 / 4.0, Align::Centre)?;
    Ok((strip, rect))
}

/// `top` over `bottom` (3 channels, the wider's width, white where one is
/// narrower).
pub fn stack(top: &Raster, bottom: &Raster) -> Raster {
    let width = top.width.max(bottom.width);
    let height = top.height + bottom.height;
    let mut out = Raster { width, height, channels: 3, data: vec![BACKGROUND; (width * height * 3) as usize] };
    for (img, y0) in [(top.with_channels(3), 0), (bottom.with_channels(3), top.height)] {
        for j in 0..img.height {
            let src = (j * img.width * 3) as usize;
            let dst = ((y0 + j) * width * 3) as usize;
            out.data[dst..dst + (img.width * 3) as usize]
                .copy_from_slice(&img.data[src..src + (img.width * 3) as usize]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bar_ends_are_the_colormaps_ends() {
        for (by, map, range) in [
            (ColorBy::Speed, Colormap::VIRIDIS, [0.0, 2.5]),
            (ColorBy::Vorticity, Colormap::RDBU_R, [-3.0, 3.0]),
            (ColorBy::Speed, "magma_r".parse().unwrap(), [1.0, 4.0]),
        ] {
            for width in [128, 512, 2048] {
                let (strip, [x, y, w, h]) = color_bar(by, map, range, width).unwrap();
                assert!(x + w <= width && y + h < strip.height, "{width}: bar inside the strip");
                assert!(w as f64 > 0.8 * width as f64, "{width}: bar spans the strip: {w}");
                let px = |i: u32| [0, 1, 2].map(|c| strip.at(i, y + h / 2, c));
                let close = |a: [f32; 3], b: [f32; 3], tol: f32| (0..3).all(|c| (a[c] - b[c]).abs() <= tol);
                // The end pixels sample the map half a pixel in.
                let tol = 2.0 / w as f32 + 2e-3;
                assert!(close(px(x), map.eval(0.0), tol), "{width}: left end {:?} vs {:?}", px(x), map.eval(0.0));
                assert!(close(px(x + w - 1), map.eval(1.0), tol), "{width}: right end");
                assert!(close(px(x + w / 2), map.eval(0.5), 0.02), "{width}: middle");
                assert!(px(x - 1) == [1.0; 3] && px(x + w) == [1.0; 3], "{width}: white beside the bar");
                // Labels drew ink below the bar.
                let ink = (y + h..strip.height)
                    .flat_map(|j| (0..width).map(move |i| (i, j)))
                    .filter(|&(i, j)| strip.at(i, j, 0) < 0.5)
                    .count();
                assert!(ink > 20, "{width}: tick labels drawn ({ink} dark pixels)");
            }
        }
    }

    #[test]
    fn ticks_read_well() {
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(-3.0), "-3");
        assert_eq!(tick(0.012345), "0.0123");
        assert_eq!(tick(1234.6), "1235");
        assert_eq!(tick(1.5e7), "1.50e7");
    }

    #[test]
    fn stack_keeps_both_images() {
        let a = Raster { width: 4, height: 2, channels: 1, data: vec![0.25; 8] };
        let b = Raster { width: 6, height: 1, channels: 3, data: vec![0.5; 18] };
        let s = stack(&a, &b);
        assert_eq!((s.width, s.height), (6, 3));
        assert_eq!(s.at(3, 1, 2), 0.25);
        assert_eq!(s.at(4, 1, 0), 1.0);
        assert_eq!(s.at(5, 2, 1), 0.5);
    }
}
