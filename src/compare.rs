//! `flowmc compare SCENE -o sheet.png`: the paper's Fig. 1 as a sheet — the
//! methods side by side from one streamline set (the scene's, at the
//! diffusion-curve density unless the scene sets d_sep), each panel
//! labelled with its method and render time. Labels are drawn with
//! `ab_glyph` and the bundled DejaVu Sans (assets/fonts, with its licence).
//! A method this build lacks is a clear error, not a blank panel.

use std::path::Path;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use serde::Serialize;

use crate::Error;
use crate::job::{RenderOptions, render_raster};
use crate::output::{Encoding, WriteOptions, write_image};
use crate::raster::Raster;
use crate::scene::{Method, Overrides};

const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// Gap around and between panels, and the label strip under each, in pixels.
const GAP: u32 = 8;
const LABEL: u32 = 28;
const TEXT_PX: f32 = 18.0;
const BACKGROUND: f32 = 1.0;

/// The methods of a full sheet, in the paper's order.
pub const ALL: [Method; 4] = [Method::Lines, Method::Lic, Method::Wos, Method::Pt];

/// One panel of a sheet.
#[derive(Debug, Serialize)]
pub struct Panel {
    pub method: Method,
    pub label: String,
    /// Top-left corner of the image in the sheet.
    pub x: u32,
    pub y: u32,
    pub render_s: f64,
}

#[derive(Debug, Serialize)]
pub struct CompareReport {
    pub output: String,
    pub size: [u32; 2],
    /// Each panel's image size.
    pub panel_size: [u32; 2],
    pub lines: usize,
    pub panels: Vec<Panel>,
}

/// Draws `text` in black with its left end at `x` and its baseline at `y`.
fn draw_text(sheet: &mut Raster, text: &str, x: f32, y: f32) -> Result<(), Error> {
    let font = FontRef::try_from_slice(FONT).map_err(|e| Error::Input(format!("bundled font: {e}")))?;
    let scaled = font.as_scaled(PxScale::from(TEXT_PX));
    let mut caret = x;
    for ch in text.chars() {
        let glyph = scaled.scaled_glyph(ch);
        let advance = scaled.h_advance(glyph.id);
        let glyph = ab_glyph::Glyph { position: point(caret, y), ..glyph };
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let (px, py) = (b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64);
                if px >= 0 && py >= 0 && (px as u32) < sheet.width && (py as u32) < sheet.height {
                    let k = ((py as u32 * sheet.width + px as u32) * sheet.channels) as usize;
                    for c in 0..sheet.channels.min(3) as usize {
                        sheet.data[k + c] = (sheet.data[k + c] * (1.0 - coverage)).max(0.0);
                    }
                }
            });
        }
        caret += advance;
    }
    Ok(())
}

/// Renders `methods` of the scene at `scene` side by side into `out`.
pub fn compare(
    scene: &Path,
    overrides: &Overrides,
    methods: &[Method],
    options: &RenderOptions,
    out: &Path,
) -> Result<CompareReport, Error> {
    crate::output::format_of(out)?;
    if let Some(m) = methods.iter().find(|m| matches!(m, Method::Pt)) {
        return Err(Error::Input(format!(
            "compare: method '{}' is not available in this build yet (use --methods lines,lic,wos)",
            m.name()
        )));
    }
    if methods.is_empty() {
        return Err(Error::Input("compare: --methods names no method".into()));
    }
    // One streamline set for all: the scene's at the diffusion-curve density.
    let base = Overrides { method: Some(Method::Wos), ..overrides.clone() };
    let job = crate::scene::load_scene(scene, &base).map_err(Error::Input)?;
    let lines = crate::job::streamlines_for(&job)?;
    let [w, h] = crate::scene::resolve_size(job.size, &lines.domain);
    let n = methods.len() as u32;
    let mut sheet = Raster {
        width: GAP + n * (w + GAP),
        height: GAP + h + LABEL + GAP,
        channels: 3,
        data: vec![BACKGROUND; ((GAP + n * (w + GAP)) * (GAP + h + LABEL + GAP) * 3) as usize],
    };
    let mut panels = Vec::new();
    for (k, &m) in methods.iter().enumerate() {
        let mjob = crate::scene::RenderJob { method: m, ..job.clone() };
        let (img, encoding, report) = render_raster(&mjob, options, Some(&lines))?;
        let img = img.with_channels(3);
        let (x0, y0) = (GAP + k as u32 * (w + GAP), GAP);
        for j in 0..h {
            for i in 0..w {
                for c in 0..3 {
                    let v = img.at(i, j, c);
                    let v = if encoding == Encoding::Radiometric { crate::output::srgb_encode(v) } else { v };
                    sheet.data[(((y0 + j) * sheet.width + x0 + i) * 3 + c) as usize] = v.clamp(0.0, 1.0);
                }
            }
        }
        let label = format!("{} — {:.2} s", m.name(), report.render_s);
        draw_text(&mut sheet, &label, x0 as f32, (y0 + h + LABEL - 8) as f32)?;
        panels.push(Panel { method: m, label, x: x0, y: y0, render_s: report.render_s });
    }
    write_image(out, &sheet, Encoding::Display, WriteOptions::default())?;
    Ok(CompareReport {
        output: out.display().to_string(),
        size: [sheet.width, sheet.height],
        panel_size: [w, h],
        lines: lines.lines.len(),
        panels,
    })
}
