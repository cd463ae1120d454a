//! `flowmc compare SCENE -o sheet.png`: the paper's Fig. 1 as a sheet — the
//! methods side by side from one streamline set (the scene's, at the
//! diffusion-curve density unless the scene sets d_sep), each panel
//! labelled with its method and render time; with `--series 1,4,16,64`, a
//! convergence sheet of the Monte Carlo methods, each panel labelled with
//! its RMSE against the row's last. Labels are drawn with
//! `ab_glyph` and the bundled DejaVu Sans (assets/fonts, with its licence).
//! A method this build lacks is a clear error, not a blank panel.

use std::path::Path;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use serde::Serialize;

use crate::Error;
use crate::job::{RenderOptions, render_raster};
use crate::output::{Encoding, WriteOptions, write_image};
use crate::raster::Raster;
use crate::render::color::{ColorBy, colormap};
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
    /// The sample count of a `--series` panel.
    pub spp: Option<u32>,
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
    /// With `--color`: the attribute and the values at the colour bar's
    /// ends (the widest of the panels'; all share one field and size).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color_bar: Option<ColorBar>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct ColorBar {
    pub attribute: ColorBy,
    pub range: [f64; 2],
    /// The bar's pixels on the sheet: x, y, width, height.
    pub rect: [u32; 4],
}

/// The colour bar strip under the panels: the bar, then its labels.
const BAR: u32 = 14;
const BAR_STRIP: u32 = BAR + LABEL + GAP;

/// Draws `text` in black with its left end at `x` and its baseline at `y`,
/// smaller than [`TEXT_PX`] where it would be wider than `max_width`.
fn draw_text(sheet: &mut Raster, text: &str, x: f32, y: f32, max_width: f32) -> Result<(), Error> {
    let font = FontRef::try_from_slice(FONT).map_err(|e| Error::Input(format!("bundled font: {e}")))?;
    let width = {
        let s = font.as_scaled(PxScale::from(TEXT_PX));
        text.chars().map(|c| s.h_advance(s.glyph_id(c))).sum::<f32>()
    };
    let px = if width > max_width { (TEXT_PX * max_width / width).max(6.0) } else { TEXT_PX };
    let scaled = font.as_scaled(PxScale::from(px));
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

/// One rendered panel before it is placed.
struct Rendered {
    method: Method,
    spp: Option<u32>,
    image: Raster,
    label: String,
    render_s: f64,
    color_range: Option<[f64; 2]>,
}

/// Renders `methods` of the scene at `scene` side by side into `out`; with
/// `series`, one row per (Monte Carlo) method and one column per spp count,
/// each labelled with its RMSE against the row's last (highest) count.
pub fn compare(
    scene: &Path,
    overrides: &Overrides,
    methods: &[Method],
    series: Option<&[u32]>,
    options: &RenderOptions,
    out: &Path,
) -> Result<CompareReport, Error> {
    crate::output::check_writable(out)?;
    if methods.is_empty() {
        return Err(Error::Input("compare: --methods names no method".into()));
    }
    if let Some(s) = series {
        if let Some(m) = methods.iter().find(|m| !matches!(m, Method::Wos | Method::Pt)) {
            return Err(Error::Input(format!(
                "compare --series: '{}' is not a Monte Carlo method (use --methods wos)",
                m.name()
            )));
        }
        if s.is_empty() || s.iter().any(|&n| n == 0 || n > crate::scene::MAX_SPP) || s.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(Error::Input(format!(
                "compare --series {s:?}: increasing sample counts in [1, {}]",
                crate::scene::MAX_SPP
            )));
        }
    }
    // One streamline set for lines, lic and wos: the scene's at the
    // diffusion-curve density. pt has its own denser set (docs/architecture.md: strips
    // want more lines), d_sep scaled by the methods' default ratio.
    let base = Overrides { method: Some(Method::Wos), ..overrides.clone() };
    let job = crate::scene::load_scene(scene, &base).map_err(Error::Input)?;
    let lines = crate::job::streamlines_for(&job)?;
    let pt = if methods.contains(&Method::Pt) {
        let ratio = Method::Pt.default_d_sep() / Method::Wos.default_d_sep();
        let o = Overrides { method: Some(Method::Pt), d_sep: Some(job.streamlines.d_sep * ratio), ..overrides.clone() };
        let pt_job = crate::scene::load_scene(scene, &o).map_err(Error::Input)?;
        let pt_lines = crate::job::streamlines_for(&pt_job)?;
        Some((pt_job, pt_lines))
    } else {
        None
    };
    let [w, h] = crate::scene::resolve_size(job.size, &lines.domain);
    let render = |m: Method, spp: Option<u32>| -> Result<Rendered, Error> {
        let (base_job, set) = match (&pt, m) {
            (Some((j, l)), Method::Pt) => (j, l),
            _ => (&job, &lines),
        };
        let mjob = crate::scene::RenderJob { method: m, spp: spp.or(job.spp), ..base_job.clone() };
        let (img, encoding, report) = render_raster(&mjob, options, Some(set))?;
        let mut image = img.with_channels(3);
        if encoding == Encoding::Radiometric {
            image.data.iter_mut().for_each(|v| *v = crate::output::srgb_encode(*v));
        }
        image.data.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
        let color_range = report.color_range;
        let label = match m {
            Method::Pt => format!("pt, {} lines — {:.2} s", set.lines.len(), report.render_s),
            _ => format!("{} — {:.2} s", m.name(), report.render_s),
        };
        Ok(Rendered { method: m, spp, image, label, render_s: report.render_s, color_range })
    };
    let rows: Vec<Vec<Rendered>> = match series {
        None => vec![methods.iter().map(|&m| render(m, None)).collect::<Result<_, _>>()?],
        Some(s) => methods
            .iter()
            .map(|&m| {
                let mut row: Vec<Rendered> = s.iter().map(|&n| render(m, Some(n))).collect::<Result<_, _>>()?;
                let last = row.last().map(|r| r.image.data.clone()).unwrap_or_default();
                for r in &mut row {
                    let mse = r.image.data.iter().zip(&last).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>()
                        / last.len().max(1) as f64;
                    r.label = format!("{} spp — RMSE {:.4}", r.spp.unwrap_or(0), mse.sqrt());
                }
                Ok(row)
            })
            .collect::<Result<_, Error>>()?,
    };
    let (cols, nrows) = (rows[0].len() as u32, rows.len() as u32);
    let color = (overrides.color.unwrap_or(job.color) != ColorBy::None)
        .then(|| rows.iter().flatten().find_map(|r| r.color_range))
        .flatten();
    let (sw, panels_h) = (GAP + cols * (w + GAP), GAP + nrows * (h + LABEL + GAP));
    let sh = panels_h + if color.is_some() { BAR_STRIP } else { 0 };
    let mut sheet = Raster { width: sw, height: sh, channels: 3, data: vec![BACKGROUND; (sw * sh * 3) as usize] };
    let mut panels = Vec::new();
    for (r, row) in rows.into_iter().enumerate() {
        for (k, p) in row.into_iter().enumerate() {
            let (x0, y0) = (GAP + k as u32 * (w + GAP), GAP + r as u32 * (h + LABEL + GAP));
            for j in 0..h {
                let src = (j * w * 3) as usize;
                let dst = (((y0 + j) * sw + x0) * 3) as usize;
                sheet.data[dst..dst + (w * 3) as usize].copy_from_slice(&p.image.data[src..src + (w * 3) as usize]);
            }
            draw_text(&mut sheet, &p.label, x0 as f32, (y0 + h + LABEL - 8) as f32, w as f32)?;
            panels.push(Panel { method: p.method, spp: p.spp, label: p.label, x: x0, y: y0, render_s: p.render_s });
        }
    }
    let color_bar = match color {
        Some(range) => {
            let by = overrides.color.unwrap_or(job.color);
            let rect = [GAP, panels_h, sw - 2 * GAP, BAR];
            draw_color_bar(&mut sheet, by, range, rect)?;
            Some(ColorBar { attribute: by, range, rect })
        }
        None => None,
    };
    write_image(out, &sheet, Encoding::Display, WriteOptions::default())?;
    Ok(CompareReport {
        output: out.display().to_string(),
        size: [sheet.width, sheet.height],
        panel_size: [w, h],
        lines: lines.lines.len(),
        panels,
        color_bar,
    })
}

/// The colormap of `by` left (range[0]) to right (range[1]) over `rect`
/// (x, y, width, height), labelled under it.
fn draw_color_bar(sheet: &mut Raster, by: ColorBy, range: [f64; 2], rect: [u32; 4]) -> Result<(), Error> {
    let [x0, y0, bw, bh] = rect;
    for i in 0..bw {
        let c = colormap(by, (i as f64 + 0.5) / bw as f64);
        for j in 0..bh {
            let k = (((y0 + j) * sheet.width + x0 + i) * sheet.channels) as usize;
            sheet.data[k..k + 3].copy_from_slice(&c);
        }
    }
    let what = match by {
        ColorBy::Vorticity => "vorticity (counter-clockwise red)",
        _ => "speed",
    };
    let text = format!("{what}: {:.3} (left) to {:.3} (right), the 99th percentile of |value|", range[0], range[1]);
    draw_text(sheet, &text, x0 as f32, (y0 + bh + LABEL - 8) as f32, bw as f32)
}
