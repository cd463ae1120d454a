//! Vector output of the lines method (`-o fig.svg`, `-o fig.pdf`, and
//! `flowmc streamlines -o lines.svg`): what papers and posters want, sharp
//! at any size and editable.
//!
//! Each streamline is one closed path: the outline of the line with its
//! width following the fade (the taper of `render/lines.rs`: full ink,
//! width w·f), filled with the nonzero rule. A path's opacity or stroke
//! width cannot vary along it in SVG or PDF, and cutting a line into
//! pieces of their own opacity (matplotlib's streamplot) leaves seams and
//! gaps at every joint; an outline has none, and its ink per unit length is
//! the faded raster's. A line coloured by an attribute (`--color`) is cut
//! into pieces of one colour (64 levels of the map), each overlapping the
//! next by a segment: the fills are opaque, so the overlap darkens nothing
//! and leaves no anti-aliasing seam. Outlines are simplified
//! (Douglas–Peucker, 0.05 px). Arrowheads are one path each, in their own
//! group.
//! Coordinates are the domain's (y up), so the files overlay other plots of
//! the same data: the SVG's viewBox is the domain (a y-flip in its group),
//! the PDF page is the image size in points with the domain mapped onto it
//! as the raster maps it onto pixels.
//!
//! SVG is written as text (the format is a few elements here; a writer crate
//! would add nothing); PDF with `pdf-writer` (typst's, maintained), its
//! content stream deflated with `flate2`.

use glam::DVec2;

use crate::raster::Raster;
use crate::render::color::LinePaint;
use crate::render::lines::{LineStyle, View, arrowheads_at, ink_line};
use crate::streamlines::Streamlines;

/// One filled shape in pixel coordinates, and whose it is.
pub struct Shape {
    pub points: Vec<DVec2>,
    /// The streamline's index in the set.
    pub line: usize,
    /// Its fill (display-encoded RGB).
    pub rgb: [f32; 3],
}

/// Levels of the colour attribute a coloured line is cut at: pieces of
/// one colour, 1/64 of the colormap apart.
const LEVELS: f32 = 64.0;

/// What a vector file holds: every line's outline and every arrowhead.
pub struct Drawing {
    pub view: View,
    pub lines: Vec<Shape>,
    pub arrows: Vec<Shape>,
}

/// How far (pixels) a simplified outline may leave the exact one: far
/// below what shows at print size, and it drops most of the vertices of a
/// line's straight stretches (the files shrink to a third or less).
const SIMPLIFY_PX: f64 = 0.05;

/// Douglas–Peucker: the vertices of the chain `pts` (its ends kept) without
/// those within `tol` of the chain through the kept ones.
pub fn simplify(pts: &[DVec2], tol: f64) -> Vec<DVec2> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0usize, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (p, q) = (pts[a], pts[b]);
        let e = q - p;
        let l2 = e.length_squared();
        let dist = |r: DVec2| {
            let t = if l2 > 0.0 { ((r - p).dot(e) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (p + e * t - r).length()
        };
        let far = (a + 1..b).map(|k| (k, dist(pts[k]))).max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((k, d)) = far
            && d > tol
        {
            keep[k] = true;
            stack.push((a, k));
            stack.push((k, b));
        }
    }
    pts.iter().zip(&keep).filter(|(_, k)| **k).map(|(p, _)| *p).collect()
}

/// The outline of a polyline with a half-width at each point: left side
/// forward, right side back, one closed polygon (offsets along the
/// vertex normals; the points are dense, so miters add nothing visible).
pub fn outline(points: &[DVec2], half: &[f64]) -> Vec<DVec2> {
    let n = points.len();
    let normal = |k: usize| {
        let (a, b) = (points[k.saturating_sub(1)], points[(k + 1).min(n - 1)]);
        let d = (b - a).normalize_or_zero();
        DVec2::new(-d.y, d.x)
    };
    let left = (0..n).map(|k| points[k] + normal(k) * half[k]);
    let right: Vec<DVec2> = (0..n).map(|k| points[k] - normal(k) * half[k]).collect();
    let mut out: Vec<DVec2> = left.collect();
    out.extend(right.into_iter().rev());
    // Consecutive equal points (a taper's end) are one.
    out.dedup_by(|a, b| (*a - *b).length_squared() < 1e-18);
    if out.len() > 1 && (out[0] - out[out.len() - 1]).length_squared() < 1e-18 {
        out.pop();
    }
    simplify(&out, SIMPLIFY_PX)
}

/// The drawing of `lines` at `width` × `height` pixels under `style` (its
/// fade drawn as a taper, see the module doc), black.
pub fn drawing(lines: &Streamlines, width: u32, height: u32, style: &LineStyle) -> Drawing {
    drawing_painted(lines, width, height, style, &LinePaint::default())
}

/// [`drawing`] with `paint`'s widths and colours. A line whose colour
/// varies is cut into pieces of one colour (64 levels a channel), each
/// overlapping the next by a segment: fills are opaque, so the overlap
/// hides the joint instead of darkening it.
pub fn drawing_painted(lines: &Streamlines, width: u32, height: u32, style: &LineStyle, paint: &LinePaint) -> Drawing {
    let view = View::new(lines.domain, width, height);
    let taper = LineStyle { ends: crate::render::lines::LineEnds::Taper, ..*style };
    let mut out = Drawing { view, lines: Vec::new(), arrows: Vec::new() };
    for (i, line) in lines.lines.iter().enumerate() {
        let widths = paint.width.as_ref().map(|w| w[i].as_slice());
        let values = paint.value.as_ref().map(|c| c[i].as_slice()).zip(paint.lut.as_ref());
        if let Some(ink) = ink_line(line, &view, &taper, widths) {
            match values {
                None => out.lines.push(Shape { points: outline(&ink.points, &ink.half_width), line: i, rgb: [0.0; 3] }),
                Some((c, lut)) => {
                    let level = |k: usize| if c[k].is_nan() { -1 } else { (c[k] * LEVELS as f64).round() as i32 };
                    let last = ink.points.len() - 1;
                    // Runs of segments whose first point has one level:
                    // segments a..b, drawn with one more as the overlap.
                    let mut a = 0;
                    while a < last {
                        let mut b = a + 1;
                        while b < last && level(b) == level(a) {
                            b += 1;
                        }
                        let end = (b + 1).min(last);
                        // The run's colour: the map at its mean value.
                        let run = &c[a..=b];
                        let rgb = lut.eval(run.iter().sum::<f64>() / run.len() as f64);
                        let pts = outline(&ink.points[a..=end], &ink.half_width[a..=end]);
                        if pts.len() >= 3 {
                            out.lines.push(Shape { points: pts, line: i, rgb });
                        }
                        a = b;
                    }
                }
            }
        }
        for (t, at) in arrowheads_at(line, &view, style) {
            let rgb = values.map_or([0.0; 3], |(c, lut)| lut.eval(c[at]));
            out.arrows.push(Shape { points: t.to_vec(), line: i, rgb });
        }
    }
    out
}

/// Back from pixels to the domain.
fn to_domain(view: &View, p: DVec2) -> DVec2 {
    let d = view.domain();
    let s = view.scale();
    let offset = DVec2::new((view.width as f64 - d.width() * s) / 2.0, (view.height as f64 - d.height() * s) / 2.0);
    DVec2::new(d.xmin + (p.x - offset.x) / s, d.ymax - (p.y - offset.y) / s)
}

/// Decimals that resolve a hundredth of a pixel in domain units.
fn decimals(view: &View) -> usize {
    (100.0 * view.scale()).log10().ceil().clamp(0.0, 12.0) as usize
}

/// An SVG path's `d` of a closed polygon, in domain coordinates.
fn path_data(view: &View, points: &[DVec2], dec: usize) -> String {
    let mut d = String::with_capacity(points.len() * 16);
    for (k, p) in points.iter().enumerate() {
        let q = to_domain(view, *p);
        let (x, y) = (format!("{:.dec$}", q.x), format!("{:.dec$}", q.y));
        d.push_str(if k == 0 { "M" } else { "L" });
        d.push_str(trim(&x));
        d.push(' ');
        d.push_str(trim(&y));
    }
    d.push('Z');
    d
}

/// "1.500" → "1.5", "2.000" → "2", "-0.000" → "0".
fn trim(s: &str) -> &str {
    let t = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { s };
    if t == "-0" { "0" } else { t }
}

/// The drawing as an SVG document.
pub fn svg(drawing: &Drawing, title: &str) -> String {
    let view = &drawing.view;
    let d = view.domain();
    let dec = decimals(view);
    let num = |v: f64| trim(&format!("{v:.dec$}")).to_string();
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(&format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{}\" height=\"{}\" viewBox=\"{} {} {} {}\">\n",
        view.width,
        view.height,
        num(d.xmin),
        num(-d.ymax),
        num(d.width()),
        num(d.height())
    ));
    s.push_str(&format!("<title>{}</title>\n", escape(title)));
    s.push_str(&format!(
        "<rect id=\"background\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#ffffff\"/>\n",
        num(d.xmin),
        num(-d.ymax),
        num(d.width()),
        num(d.height())
    ));
    s.push_str("<g transform=\"scale(1 -1)\" fill=\"#000000\" stroke=\"none\" fill-rule=\"nonzero\">\n");
    for (group, shapes) in [("streamlines", &drawing.lines), ("arrows", &drawing.arrows)] {
        if shapes.is_empty() {
            continue;
        }
        s.push_str(&format!("<g id=\"{group}\">\n"));
        for shape in shapes.iter() {
            let fill = if shape.rgb == [0.0; 3] {
                String::new()
            } else {
                let c = shape.rgb.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
                format!(" fill=\"#{:02x}{:02x}{:02x}\"", c[0], c[1], c[2])
            };
            s.push_str(&format!(
                "<path data-line=\"{}\"{fill} d=\"{}\"/>\n",
                shape.line,
                path_data(view, &shape.points, dec)
            ));
        }
        s.push_str("</g>\n");
    }
    s.push_str("</g>\n</svg>\n");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The drawing as a one-page PDF, the page the image size in points.
pub fn pdf(drawing: &Drawing, title: &str) -> Vec<u8> {
    use pdf_writer::{Content, Filter, Finish, Pdf, Rect, Ref, TextStr};
    let view = &drawing.view;
    let (w, h) = (view.width as f32, view.height as f32);
    let mut content = Content::new();
    content.set_fill_rgb(1.0, 1.0, 1.0);
    content.rect(0.0, 0.0, w, h);
    content.fill_nonzero();
    // Pixels are y-down, the page y-up.
    let mut fill = None;
    for shape in drawing.lines.iter().chain(&drawing.arrows) {
        if fill != Some(shape.rgb) {
            content.set_fill_rgb(shape.rgb[0], shape.rgb[1], shape.rgb[2]);
            fill = Some(shape.rgb);
        }
        for (k, p) in shape.points.iter().enumerate() {
            let (x, y) = (p.x as f32, h - p.y as f32);
            if k == 0 {
                content.move_to(x, y);
            } else {
                content.line_to(x, y);
            }
        }
        content.close_path();
        content.fill_nonzero();
    }
    let raw = content.finish();
    let data = {
        use std::io::Write;
        let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        // Writing to a Vec cannot fail.
        let _ = e.write_all(&raw);
        e.finish().unwrap_or_default()
    };
    let (catalog, tree, page, stream, info) = (Ref::new(1), Ref::new(2), Ref::new(3), Ref::new(4), Ref::new(5));
    let mut pdf = Pdf::new();
    pdf.catalog(catalog).pages(tree);
    pdf.pages(tree).kids([page]).count(1);
    let mut p = pdf.page(page);
    p.media_box(Rect::new(0.0, 0.0, w, h)).parent(tree).contents(stream);
    p.resources().finish();
    p.finish();
    pdf.stream(stream, &data).filter(Filter::FlateDecode);
    pdf.document_info(info).title(TextStr(title)).creator(TextStr("flowmc"));
    pdf.finish()
}

/// Vector formats by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VectorFormat {
    Svg,
    Pdf,
}

pub fn vector_format(path: &std::path::Path) -> Option<VectorFormat> {
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("svg") => Some(VectorFormat::Svg),
        Some("pdf") => Some(VectorFormat::Pdf),
        _ => None,
    }
}

/// Writes `lines` as a vector file (format from the extension), atomically.
pub fn write_vector(
    path: &std::path::Path,
    lines: &Streamlines,
    size: [u32; 2],
    style: &LineStyle,
    paint: &LinePaint,
) -> Result<Drawing, crate::output::OutputError> {
    let format = vector_format(path).ok_or_else(|| crate::output::OutputError::UnknownFormat {
        path: path.to_owned(),
        ext: path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default(),
    })?;
    let d = drawing_painted(lines, size[0], size[1], style, paint);
    let title = format!("flowmc: {} streamlines", d.lines.len());
    let bytes = match format {
        VectorFormat::Svg => svg(&d, &title).into_bytes(),
        VectorFormat::Pdf => pdf(&d, &title),
    };
    crate::output::write_atomic(path, |f| {
        use std::io::Write;
        f.write_all(&bytes).map_err(|e| (if format == VectorFormat::Svg { "SVG" } else { "PDF" }, e.to_string()))
    })?;
    Ok(d)
}

/// The drawing filled into a raster by coverage (4 × 4 samples a pixel,
/// nonzero rule): what the tests hold the vector files' rasterizations to.
pub fn rasterize(d: &Drawing) -> Raster {
    let (w, h) = (d.view.width, d.view.height);
    let mut ink = vec![0u32; (w * h) as usize];
    const S: u32 = 4;
    for shape in d.lines.iter().chain(&d.arrows) {
        let lo = shape.points.iter().fold(DVec2::splat(f64::INFINITY), |a, p| a.min(*p));
        let hi = shape.points.iter().fold(DVec2::splat(f64::NEG_INFINITY), |a, p| a.max(*p));
        let (x0, y0) = (lo.x.floor().max(0.0) as u32, lo.y.floor().max(0.0) as u32);
        let (x1, y1) = ((hi.x.ceil() as i64).min(w as i64 - 1), (hi.y.ceil() as i64).min(h as i64 - 1));
        if x1 < x0 as i64 || y1 < y0 as i64 {
            continue;
        }
        for y in y0..=y1 as u32 {
            for x in x0..=x1 as u32 {
                let mut covered = 0;
                for sy in 0..S {
                    for sx in 0..S {
                        let c = DVec2::new(
                            x as f64 + (sx as f64 + 0.5) / S as f64,
                            y as f64 + (sy as f64 + 0.5) / S as f64,
                        );
                        if winding(&shape.points, c) != 0 {
                            covered += 1;
                        }
                    }
                }
                let px = &mut ink[(y * w + x) as usize];
                *px = (*px).max(covered);
            }
        }
    }
    Raster { width: w, height: h, channels: 1, data: ink.iter().map(|&c| 1.0 - c as f32 / (S * S) as f32).collect() }
}

/// The winding number of a closed polygon around `c`.
fn winding(poly: &[DVec2], c: DVec2) -> i32 {
    let mut wn = 0;
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        let side = (b - a).perp_dot(c - a);
        if a.y <= c.y {
            if b.y > c.y && side > 0.0 {
                wn += 1;
            }
        } else if b.y <= c.y && side < 0.0 {
            wn -= 1;
        }
    }
    wn
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::Domain;
    use crate::render::lines::{LineEnds, render_lines};
    use crate::streamlines::{LineKind, Streamline};

    fn wavy() -> Streamlines {
        let line = |y0: f64, n: usize| {
            let points: Vec<DVec2> = (0..=n)
                .map(|k| k as f64 / n as f64)
                .map(|t| DVec2::new(0.1 + 1.8 * t, y0 + 0.1 * (6.0 * t).sin()))
                .collect();
            let fade = (0..=n)
                .map(|k| crate::streamlines::fading::fade((k.min(n - k) as f64 / (0.2 * n as f64)).min(1.0)))
                .collect();
            Streamline { points, fade, g_left: 0.0, g_right: 1.0, height: 0.0, kind: LineKind::Streamline }
        };
        Streamlines {
            domain: Domain::new(0.0, 0.0, 2.0, 1.0),
            lines: vec![line(0.3, 300), line(0.7, 200)],
            periodic: [false, false],
        }
    }

    #[test]
    fn simplification_stays_within_its_tolerance() {
        let pts: Vec<DVec2> =
            (0..=1000).map(|k| k as f64 / 10.0).map(|x| DVec2::new(x, (x / 7.0).sin() * 3.0)).collect();
        let s = simplify(&pts, 0.05);
        assert!(s.len() < pts.len() / 4, "{} of {} kept", s.len(), pts.len());
        assert_eq!((s[0], *s.last().unwrap()), (pts[0], pts[1000]));
        let to_chain = |r: DVec2| {
            s.windows(2)
                .map(|w| {
                    let e = w[1] - w[0];
                    let t = ((r - w[0]).dot(e) / e.length_squared()).clamp(0.0, 1.0);
                    (w[0] + e * t - r).length()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let worst = pts.iter().map(|p| to_chain(*p)).fold(0.0, f64::max);
        assert!(worst <= 0.05 + 1e-12, "{worst}");
    }

    #[test]
    fn outlines_enclose_the_line_at_its_width() {
        let pts = [DVec2::new(0.0, 0.0), DVec2::new(10.0, 0.0)];
        let o = outline(&pts, &[1.0, 1.0]);
        assert_eq!(o, [DVec2::new(0.0, 1.0), DVec2::new(10.0, 1.0), DVec2::new(10.0, -1.0), DVec2::new(0.0, -1.0)]);
        assert_eq!(winding(&o, DVec2::new(5.0, 0.5)).abs(), 1);
        assert_eq!(winding(&o, DVec2::new(5.0, 1.5)), 0);
        // A taper to 0 closes at a point, once.
        let o = outline(&[DVec2::ZERO, DVec2::new(5.0, 0.0), DVec2::new(10.0, 0.0)], &[0.0, 1.0, 0.0]);
        assert_eq!(o.len(), 4, "{o:?}");
    }

    #[test]
    fn the_drawing_fills_what_the_taper_raster_inks() {
        let lines = wavy();
        let style = LineStyle { width_px: 3.0, ends: LineEnds::Taper, arrows: true, arrow_spacing: 5.0, d_sep: 0.05 };
        let d = drawing(&lines, 256, 128, &style);
        assert_eq!(d.lines.len(), 2);
        assert!(!d.arrows.is_empty());
        let vector = rasterize(&d);
        let raster = render_lines(&lines, 256, 128, &style);
        let ink = |r: &Raster| r.data.iter().map(|v| 1.0 - *v as f64).sum::<f64>();
        let (a, b) = (ink(&vector), ink(&raster));
        assert!((a - b).abs() < 0.05 * b, "vector ink {a:.1}, raster ink {b:.1}");
        let mad = vector.data.iter().zip(&raster.data).map(|(x, y)| (x - y).abs() as f64).sum::<f64>() / b;
        assert!(mad < 0.25, "differences {mad:.3} of the ink");
    }

    #[test]
    fn svg_coordinates_are_the_domains() {
        let lines = wavy();
        let d = drawing(&lines, 256, 128, &LineStyle::plain(2.0));
        let text = svg(&d, "t & <x>");
        assert!(text.contains("viewBox=\"0 -1 2 1\""), "{}", &text[..300]);
        assert!(text.contains("<title>t &amp; &lt;x&gt;</title>"));
        let doc = roxmltree::Document::parse(&text).unwrap();
        let paths: Vec<_> = doc.descendants().filter(|n| n.has_tag_name("path")).collect();
        assert_eq!(paths.len(), 2);
        // The first point of the outline is the first point of the line
        // (its taper is 0 there), in domain units.
        let first = paths[0].attribute("d").unwrap();
        let xy: Vec<f64> = first[1..].split('L').next().unwrap().split(' ').map(|v| v.parse().unwrap()).collect();
        let p = lines.lines[0].points[0];
        assert!((xy[0] - p.x).abs() < 1e-3 && (xy[1] - p.y).abs() < 1e-3, "{xy:?} vs {p:?}");
        assert_eq!((trim("1.500"), trim("2.000"), trim("-0.000"), trim("10")), ("1.5", "2", "0", "10"));
    }

    #[test]
    fn pdf_has_one_page_of_the_image_size() {
        let d = drawing(&wavy(), 256, 128, &LineStyle::plain(2.0));
        let bytes = pdf(&d, "t");
        assert!(bytes.starts_with(b"%PDF-"));
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("/MediaBox [0 0 256 128]"), "media box");
        assert!(text.contains("/FlateDecode") && text.trim_end().ends_with("%%EOF"));
    }
}
