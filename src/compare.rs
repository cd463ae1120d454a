//! `flowmc compare SCENE -o sheet.png`: the paper's Fig. 1 as a sheet — the
//! methods side by side from one streamline set (the scene's, at the
//! diffusion-curve density unless the scene sets d_sep), each panel
//! labelled with its method and render time; with `--series 1,4,16,64`, a
//! convergence sheet of the Monte Carlo methods, each panel labelled with
//! its RMSE against the row's last. A method this build lacks is a clear
//! error, not a blank panel.
//!
//! Layout (`--layout`): one row, one column, R×C, or `auto`, which picks
//! the grid whose sheet is closest to a portrait page (1 : √2) — a 5.4 : 1
//! channel gets a column, a square domain 2 × 2. Gaps and labels scale with
//! the panel width (the text is `figure::label_px`), and `--letters` puts
//! (a), (b), … before the labels for a caption to cite.

use std::path::Path;

use serde::Serialize;

use crate::Error;
use crate::figure::{Align, ColorBar, draw_text, label_px};
use crate::job::{RenderOptions, render_raster};
use crate::output::{Encoding, WriteOptions, write_image};
use crate::raster::Raster;
use crate::render::color::{ColorBy, ColorSpec};
use crate::scene::{Method, Overrides};

const BACKGROUND: f32 = crate::figure::BACKGROUND;
/// The page shape `auto` aims for: width / height of A4 and Letter, portrait.
const PAGE_ASPECT: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// The methods of a full sheet, in the paper's order.
pub const ALL: [Method; 4] = [Method::Lines, Method::Lic, Method::Wos, Method::Pt];

/// `--layout`: how panels are arranged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Layout {
    /// The grid closest to a page's proportions.
    #[default]
    Auto,
    Row,
    Column,
    /// ROWS x COLUMNS, panels in reading order.
    Grid {
        rows: u32,
        cols: u32,
    },
}

impl std::str::FromStr for Layout {
    type Err = String;
    fn from_str(text: &str) -> Result<Layout, String> {
        let t = text.trim().to_ascii_lowercase();
        let grid = || -> Option<Layout> {
            let (r, c) = t.split_once('x')?;
            let (rows, cols) = (r.trim().parse::<u32>().ok()?, c.trim().parse::<u32>().ok()?);
            ((1..=64).contains(&rows) && (1..=64).contains(&cols)).then_some(Layout::Grid { rows, cols })
        };
        match t.as_str() {
            "auto" => Ok(Layout::Auto),
            "row" => Ok(Layout::Row),
            "column" | "col" => Ok(Layout::Column),
            _ => grid()
                .ok_or_else(|| format!("'{text}': expected auto, row, column or ROWSxCOLUMNS (each 1..=64), e.g. 2x2")),
        }
    }
}

/// How a sheet looks besides its panels.
#[derive(Clone, Debug, Default)]
pub struct SheetOptions {
    pub layout: Layout,
    /// (a), (b), … before each label.
    pub letters: bool,
}

/// Gap around and between panels, the label strip under each, the text size:
/// all from the panel width.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spacing {
    pub gap: u32,
    pub label_h: u32,
    pub text_px: f32,
}

impl Spacing {
    pub fn for_panel(width: u32) -> Spacing {
        let text_px = label_px(width);
        Spacing { gap: (text_px * 0.5).round().max(4.0) as u32, label_h: (text_px * 1.6).round() as u32, text_px }
    }

    /// The sheet's size for a rows × cols grid of w × h panels (no colour bar).
    pub fn sheet(&self, [w, h]: [u32; 2], rows: u32, cols: u32) -> [u32; 2] {
        [self.gap + cols * (w + self.gap), self.gap + rows * (h + self.label_h + self.gap)]
    }

    /// The top-left corner of the image of the panel at (row, col).
    pub fn corner(&self, [w, h]: [u32; 2], row: u32, col: u32) -> [u32; 2] {
        [self.gap + col * (w + self.gap), self.gap + row * (h + self.label_h + self.gap)]
    }
}

/// Each panel's (row, column) in a sheet of `groups` × `per_group` panels
/// (a plain sheet is one group; a series one group per method), in panel
/// order, and the grid's rows and columns.
pub fn arrange(
    layout: Layout,
    groups: u32,
    per_group: u32,
    panel: [u32; 2],
) -> Result<(Vec<[u32; 2]>, [u32; 2]), String> {
    let n = groups * per_group;
    let flow = |cols: u32| -> (Vec<[u32; 2]>, [u32; 2]) {
        ((0..n).map(|i| [i / cols, i % cols]).collect(), [n.div_ceil(cols), cols])
    };
    let spacing = Spacing::for_panel(panel[0]);
    let miss = |[rows, cols]: [u32; 2]| {
        let [sw, sh] = spacing.sheet(panel, rows, cols);
        ((sw as f64 / sh as f64) / PAGE_ASPECT).ln().abs()
    };
    Ok(match layout {
        Layout::Row => flow(n),
        Layout::Column => flow(1),
        Layout::Grid { rows, cols } => {
            if rows * cols < n {
                return Err(format!("--layout {rows}x{cols} holds {} panels, the sheet has {n}", rows * cols));
            }
            flow(cols)
        }
        Layout::Auto if groups > 1 => {
            // A series keeps a method to a row (or to a column) whole.
            let by_rows: Vec<[u32; 2]> = (0..n).map(|i| [i / per_group, i % per_group]).collect();
            let by_cols: Vec<[u32; 2]> = (0..n).map(|i| [i % per_group, i / per_group]).collect();
            if miss([per_group, groups]) < miss([groups, per_group]) {
                (by_cols, [per_group, groups])
            } else {
                (by_rows, [groups, per_group])
            }
        }
        Layout::Auto => {
            let best = (1..=n).min_by(|&a, &b| miss([n.div_ceil(a), a]).total_cmp(&miss([n.div_ceil(b), b])));
            flow(best.unwrap_or(n))
        }
    })
}

/// One panel of a sheet.
#[derive(Debug, Serialize)]
pub struct Panel {
    pub method: Method,
    /// The sample count of a `--series` panel.
    pub spp: Option<u32>,
    pub label: String,
    /// Its row and column in the grid.
    pub row: u32,
    pub col: u32,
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
    /// Rows and columns.
    pub grid: [u32; 2],
    pub lines: usize,
    pub panels: Vec<Panel>,
    /// With `--color`: the attribute and the values at the colour bar's
    /// ends (the given range, else the widest of the panels').
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color_bar: Option<ColorBar>,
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
    sheet_options: &SheetOptions,
    out: &Path,
) -> Result<CompareReport, Error> {
    crate::output::check_writable(out)?;
    if crate::render::vector::vector_format(out).is_some() {
        return Err(Error::Input(format!("{}: a sheet is an image of pixels: use .png or .exr", out.display())));
    }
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
    let mut job = crate::scene::load_scene(scene, &base).map_err(Error::Input)?;
    let lines = crate::job::streamlines_for(&job)?;
    let pt = if methods.contains(&Method::Pt) {
        let ratio = Method::Pt.default_d_sep() / Method::Wos.default_d_sep();
        let o = Overrides { method: Some(Method::Pt), ..overrides.clone() };
        let mut pt_job = crate::scene::load_scene(scene, &o).map_err(Error::Input)?;
        // The scene's d_sep in its own unit (and its fade, unless given), scaled.
        let fade_default = pt_job.streamlines.fade == 5.0 * pt_job.streamlines.d_sep;
        pt_job.streamlines.d_sep = job.streamlines.d_sep * ratio;
        pt_job.streamlines.unit = job.streamlines.unit;
        if fade_default {
            pt_job.streamlines.fade = 5.0 * pt_job.streamlines.d_sep;
        }
        let pt_lines = crate::job::streamlines_for(&pt_job)?;
        Some((pt_job, pt_lines))
    } else {
        None
    };
    let [w, h] = crate::scene::resolve_size(job.size, &lines.domain);
    // One colour scale for every panel (the lines panel colours its ink,
    // whose own range would come from the lines' points): the image's.
    if job.color != ColorBy::None && job.color_range.is_none() {
        let spec = job.field.as_ref().ok_or_else(|| Error::Input("--color needs a [field]".into()))?;
        let field = crate::job::build_field_of(&job, spec)?;
        job.color_range = Some(crate::render::color::default_range(field.as_ref(), w, h, job.color));
    }
    let render = |m: Method, spp: Option<u32>| -> Result<Rendered, Error> {
        let (base_job, set) = match (&pt, m) {
            (Some((j, l)), Method::Pt) => (j, l),
            _ => (&job, &lines),
        };
        let mjob = crate::scene::RenderJob {
            method: m,
            spp: spp.or(job.spp),
            color_range: job.color_range,
            ..base_job.clone()
        };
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
    let (groups, per_group) = (rows.len() as u32, rows[0].len() as u32);
    let (cells, [nrows, ncols]) = arrange(sheet_options.layout, groups, per_group, [w, h]).map_err(Error::Input)?;
    let spacing = Spacing::for_panel(w);
    let by = overrides.color.unwrap_or(job.color);
    let spec = ColorSpec::new(by, job.colormap, job.color_range);
    let color = (by != ColorBy::None)
        .then(|| {
            let ranges = rows.iter().flatten().filter_map(|r| r.color_range);
            ranges.reduce(|a, b| [a[0].min(b[0]), a[1].max(b[1])])
        })
        .flatten();
    let [sw, panels_h] = spacing.sheet([w, h], nrows, ncols);
    let bar = match color {
        Some(range) => Some(crate::figure::color_bar(by, spec.map, range, sw)?),
        None => None,
    };
    let sh = panels_h + bar.as_ref().map_or(0, |(b, _)| b.height);
    let mut sheet = Raster { width: sw, height: sh, channels: 3, data: vec![BACKGROUND; (sw * sh * 3) as usize] };
    let mut panels = Vec::new();
    for (i, p) in rows.into_iter().flatten().enumerate() {
        let [row, col] = cells[i];
        let [x0, y0] = spacing.corner([w, h], row, col);
        for j in 0..h {
            let src = (j * w * 3) as usize;
            let dst = (((y0 + j) * sw + x0) * 3) as usize;
            sheet.data[dst..dst + (w * 3) as usize].copy_from_slice(&p.image.data[src..src + (w * 3) as usize]);
        }
        let label = if sheet_options.letters { format!("({}) {}", letter(i), p.label) } else { p.label };
        let baseline = (y0 + h) as f32 + spacing.label_h as f32 * 0.75;
        draw_text(&mut sheet, &label, x0 as f32, baseline, spacing.text_px, w as f32, Align::Left)?;
        panels.push(Panel { method: p.method, spp: p.spp, label, row, col, x: x0, y: y0, render_s: p.render_s });
    }
    let color_bar = match (bar, color) {
        (Some((strip, mut rect)), Some(range)) => {
            for j in 0..strip.height {
                let dst = ((panels_h + j) * sw * 3) as usize;
                sheet.data[dst..dst + (sw * 3) as usize]
                    .copy_from_slice(&strip.data[(j * sw * 3) as usize..((j + 1) * sw * 3) as usize]);
            }
            rect[1] += panels_h;
            Some(ColorBar { attribute: by, colormap: spec.map.name(), range, rect, file: None })
        }
        _ => None,
    };
    write_image(out, &sheet, Encoding::Display, WriteOptions::default())?;
    Ok(CompareReport {
        output: out.display().to_string(),
        size: [sheet.width, sheet.height],
        panel_size: [w, h],
        grid: [nrows, ncols],
        lines: lines.lines.len(),
        panels,
        color_bar,
    })
}

/// Panel letters: a … z, then aa, ab, …
fn letter(i: usize) -> String {
    if i < 26 { ((b'a' + i as u8) as char).to_string() } else { format!("{}{}", letter(i / 26 - 1), letter(i % 26)) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_parse() {
        assert_eq!("auto".parse::<Layout>(), Ok(Layout::Auto));
        assert_eq!("Column".parse::<Layout>(), Ok(Layout::Column));
        assert_eq!("2x3".parse::<Layout>(), Ok(Layout::Grid { rows: 2, cols: 3 }));
        for bad in ["0x2", "2x", "x", "grid", "65x1", "2x2x2"] {
            assert!(bad.parse::<Layout>().is_err(), "{bad}");
        }
    }

    #[test]
    fn auto_layout_follows_the_domains_shape() {
        // Four square panels: 2 x 2. Four 5.4 : 1 panels (the channel): a column.
        let (_, grid) = arrange(Layout::Auto, 1, 4, [256, 256]).unwrap();
        assert_eq!(grid, [2, 2]);
        let (cells, grid) = arrange(Layout::Auto, 1, 4, [540, 100]).unwrap();
        assert_eq!(grid, [4, 1]);
        assert_eq!(cells, [[0, 0], [1, 0], [2, 0], [3, 0]]);
        // Tall panels: a row.
        assert_eq!(arrange(Layout::Auto, 1, 4, [100, 600]).unwrap().1, [1, 4]);
        // Whatever it picks is the closest to the page among all grids.
        for panel in [[256, 256], [540, 100], [300, 200], [100, 600]] {
            for n in 1..=9 {
                let (_, [r, c]) = arrange(Layout::Auto, 1, n, panel).unwrap();
                let s = Spacing::for_panel(panel[0]);
                let miss = |r: u32, c: u32| {
                    let [w, h] = s.sheet(panel, r, c);
                    ((w as f64 / h as f64) / PAGE_ASPECT).ln().abs()
                };
                assert!((1..=n).all(|k| miss(r, c) <= miss(n.div_ceil(k), k) + 1e-12), "{panel:?} x {n}: {r}x{c}");
                assert!(r * c >= n && (r - 1) * c < n, "no empty row");
            }
        }
        // A series (2 methods x 5 counts) of wide panels stacks its counts down.
        let (cells, grid) = arrange(Layout::Auto, 2, 5, [540, 100]).unwrap();
        assert_eq!(grid, [5, 2]);
        assert_eq!(cells[1], [1, 0], "the second count of the first method under its first");
        // Square panels, 2 methods x 3 counts: 3 x 2 is closer to a page than 2 x 3.
        assert_eq!(arrange(Layout::Auto, 2, 3, [100, 100]).unwrap().1, [3, 2]);
    }

    #[test]
    fn explicit_layouts_place_in_reading_order() {
        let (cells, grid) = arrange(Layout::Grid { rows: 2, cols: 3 }, 1, 5, [64, 64]).unwrap();
        assert_eq!(grid, [2, 3]);
        assert_eq!(cells, [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1]]);
        assert_eq!(arrange(Layout::Row, 2, 3, [64, 64]).unwrap().1, [1, 6]);
        assert_eq!(arrange(Layout::Column, 1, 3, [64, 64]).unwrap().1, [3, 1]);
        let e = arrange(Layout::Grid { rows: 1, cols: 2 }, 1, 4, [64, 64]).unwrap_err();
        assert!(e.contains("holds 2 panels") && e.contains("has 4"), "{e}");
        // Spacing: corners step by panel + gap (+ label strip down).
        let s = Spacing::for_panel(64);
        assert_eq!(s.corner([64, 48], 1, 2), [s.gap + 2 * (64 + s.gap), s.gap + 48 + s.label_h + s.gap]);
        assert!(Spacing::for_panel(1024).label_h > 2 * s.label_h, "labels grow with the panel");
    }

    #[test]
    fn letters_run_past_z() {
        assert_eq!((letter(0), letter(25), letter(26), letter(27)), ("a".into(), "z".into(), "aa".into(), "ab".into()));
    }
}
