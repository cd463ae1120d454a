//! Lines over a periodic domain (field/periodic.rs). Placement traces
//! them unwrapped (continuous, leaving the domain by whole periods); here
//! they are cut where they cross a periodic border into [`pieces`], each
//! inside the domain, which is what the interchange files, the reports and
//! every renderer get. A piece ends exactly on the border and the next
//! begins exactly on the opposite one with the same fade, grays and
//! height, so nothing marks the seam.
//!
//! Renderers see across the seam through [`with_copies`]: each piece's
//! parts within a margin outside the domain, copied a period away, so a
//! walk next to a border finds the line just across it, a strip casts its
//! shadow over the border and a stroke's width spills over it.

use std::borrow::Cow;

use glam::DVec2;

use super::{Streamline, Streamlines};
use crate::field::Domain;

/// `lines` (unwrapped over a domain periodic along `periodic`) cut at the
/// periodic borders into pieces inside the domain.
pub fn pieces(lines: &Streamlines, periodic: [bool; 2]) -> Streamlines {
    let d = lines.domain;
    let mut out = Vec::with_capacity(lines.lines.len());
    for l in &lines.lines {
        cut(&d, periodic, l, &mut out);
    }
    Streamlines { domain: d, lines: out, periodic }
}

/// Appends the pieces of `l` to `out`.
fn cut(d: &Domain, periodic: [bool; 2], l: &Streamline, out: &mut Vec<Streamline>) {
    if l.points.is_empty() {
        return;
    }
    let (lo, hi) = (d.min(), d.max());
    let periods = d.periods(periodic);
    let piece = |points: Vec<DVec2>, fade: Vec<f64>| Streamline { points, fade, ..l.clone() };
    let mut shift = d.wrap(l.points[0], periodic) - l.points[0];
    let mut pts = vec![l.points[0] + shift];
    let mut fades = vec![l.fade[0]];
    for k in 1..l.points.len() {
        let (mut a, mut fa) = (*pts.last().expect("a piece has its first point"), fades[fades.len() - 1]);
        let (b0, fb) = (l.points[k], l.fade[k]);
        // Each crossing moves the rest of the segment a period over.
        for _ in 0..8 {
            let b = b0 + shift;
            // The first periodic border the segment a → b leaves through.
            let mut first: Option<(f64, usize, bool)> = None;
            for axis in 0..2 {
                if !periodic[axis] {
                    continue;
                }
                let (pa, pb) = (a[axis], b[axis]);
                let hit = if pb > hi[axis] {
                    Some(((hi[axis] - pa) / (pb - pa), true))
                } else if pb < lo[axis] {
                    Some(((lo[axis] - pa) / (pb - pa), false))
                } else {
                    None
                };
                if let Some((t, up)) = hit
                    && first.is_none_or(|(t0, _, _)| t < t0)
                {
                    first = Some((t.clamp(0.0, 1.0), axis, up));
                }
            }
            let Some((t, axis, up)) = first else {
                pts.push(b);
                fades.push(fb);
                break;
            };
            let mut c = a + (b - a) * t;
            c[axis] = if up { hi[axis] } else { lo[axis] };
            let fc = fa + (fb - fa) * t;
            pts.push(c);
            fades.push(fc);
            push_piece(out, piece, &mut pts, &mut fades);
            let step = if up { -periods[axis] } else { periods[axis] };
            shift[axis] += step;
            c[axis] = if up { lo[axis] } else { hi[axis] };
            (a, fa) = (c, fc);
            pts.push(a);
            fades.push(fa);
        }
    }
    push_piece(out, piece, &mut pts, &mut fades);
}

/// Moves the piece gathered in `pts`, `fades` to `out` (without repeated
/// points; a single point is dropped).
fn push_piece(
    out: &mut Vec<Streamline>,
    piece: impl Fn(Vec<DVec2>, Vec<f64>) -> Streamline,
    pts: &mut Vec<DVec2>,
    fades: &mut Vec<f64>,
) {
    let (mut p, mut f) = (Vec::with_capacity(pts.len()), Vec::with_capacity(pts.len()));
    for (q, v) in pts.drain(..).zip(fades.drain(..)) {
        if p.last() != Some(&q) {
            p.push(q);
            f.push(v);
        }
    }
    if p.len() >= 2 {
        out.push(piece(p, f));
    }
}

/// The pieces of `lines` joined back into the lines they were cut from
/// (unwrapped again): a piece that ends on a periodic border and the next
/// one, starting a period over with the same grays, height and kind, are
/// one line. What the placement report measures (a line is not crowded by
/// its own continuation across the seam).
pub fn rejoin(lines: &Streamlines) -> Streamlines {
    let d = lines.domain;
    let periods = d.periods(lines.periodic);
    let tol = 1e-9 * d.width().max(d.height());
    let mut out: Vec<Streamline> = Vec::with_capacity(lines.lines.len());
    let mut prev_piece: Option<usize> = None;
    for l in &lines.lines {
        let continues = prev_piece.is_some_and(|_| {
            let last = out.last().expect("a previous line");
            let end = *last.points.last().expect("points");
            let start = l.points[0];
            let off = crate::integrate::nearest_copy(end - start, periods);
            same_line(last, l) && off != DVec2::ZERO && (start + off - end).abs().max_element() <= tol
        });
        if continues {
            let last = out.last_mut().expect("a previous line");
            let end = *last.points.last().expect("points");
            let off = crate::integrate::nearest_copy(end - l.points[0], periods);
            last.points.extend(l.points[1..].iter().map(|p| *p + off));
            last.fade.extend_from_slice(&l.fade[1..]);
        } else {
            out.push(l.clone());
        }
        prev_piece = Some(out.len() - 1);
    }
    Streamlines { domain: d, lines: out, periodic: lines.periodic }
}

fn same_line(a: &Streamline, b: &Streamline) -> bool {
    a.g_left == b.g_left && a.g_right == b.g_right && a.height == b.height && a.kind == b.kind
}

/// `lines` and, over a periodic domain, the parts of each piece within
/// `margin` of a periodic border copied a period away across it (indexed
/// after the originals; each copy keeps its piece's fades, grays and
/// height). Unchanged where nothing is periodic.
pub fn with_copies(lines: &Streamlines, margin: f64) -> Cow<'_, Streamlines> {
    let periodic = lines.periodic;
    if crate::field::not_periodic(&periodic) {
        return Cow::Borrowed(lines);
    }
    let d = lines.domain;
    let periods = d.periods(periodic);
    let margin = margin.min(periods.max_element());
    let (lo, hi) = (d.min() - margin, d.max() + margin);
    let mut all = lines.lines.clone();
    let shifts: Vec<DVec2> = (-1..=1)
        .flat_map(|j| (-1..=1).map(move |i| DVec2::new(i as f64, j as f64)))
        .filter(|s| *s != DVec2::ZERO && (s.x == 0.0 || periodic[0]) && (s.y == 0.0 || periodic[1]))
        .map(|s| s * periods)
        .collect();
    for l in &lines.lines {
        for &s in &shifts {
            // Runs of segments that reach into the margin.
            let mut run: Option<(Vec<DVec2>, Vec<f64>)> = None;
            for k in 0..l.points.len().saturating_sub(1) {
                let (a, b) = (l.points[k] + s, l.points[k + 1] + s);
                let near = a.max(b).cmpge(lo).all() && a.min(b).cmple(hi).all();
                match (&mut run, near) {
                    (Some((p, f)), true) => {
                        p.push(b);
                        f.push(l.fade[k + 1]);
                    }
                    (None, true) => run = Some((vec![a, b], vec![l.fade[k], l.fade[k + 1]])),
                    (Some(_), false) => {
                        let (points, fade) = run.take().expect("a run");
                        all.push(Streamline { points, fade, ..l.clone() });
                    }
                    (None, false) => {}
                }
            }
            if let Some((points, fade)) = run {
                all.push(Streamline { points, fade, ..l.clone() });
            }
        }
    }
    Cow::Owned(Streamlines { domain: d, lines: all, periodic })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streamlines::LineKind;

    fn line(points: Vec<DVec2>) -> Streamline {
        let n = points.len();
        Streamline {
            fade: (0..n).map(|k| k as f64 / (n - 1) as f64).collect(),
            points,
            g_left: 0.25,
            g_right: 0.75,
            height: 0.05,
            kind: LineKind::Streamline,
        }
    }

    #[test]
    fn pieces_end_and_start_on_opposite_borders() {
        let d = Domain::new(0.0, 0.0, 1.0, 1.0);
        // A diagonal over two periods along x, one along y, and a point on a corner crossing.
        let pts: Vec<DVec2> = (0..=40).map(|k| DVec2::new(0.3 + 0.05 * k as f64, 0.6 + 0.025 * k as f64)).collect();
        let lines = Streamlines { domain: d, lines: vec![line(pts.clone())], periodic: [true, true] };
        let p = pieces(&lines, [true, true]);
        assert!(p.lines.len() >= 4, "{} pieces", p.lines.len());
        let total: f64 = p.lines.iter().map(|l| l.length()).sum();
        let whole: f64 = pts.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        assert!((total - whole).abs() < 1e-9, "{total} vs {whole}");
        for w in p.lines.windows(2) {
            let (end, start) = (*w[0].points.last().unwrap(), w[1].points[0]);
            // The next piece starts where the last ended, a period over.
            let jump = start - end;
            assert!(
                jump.abs().cmple(DVec2::splat(1e-12)).all()
                    || ((jump.x.abs() - 1.0).abs() < 1e-12 || (jump.y.abs() - 1.0).abs() < 1e-12),
                "{end} -> {start}"
            );
            assert!((w[0].fade.last().unwrap() - w[1].fade[0]).abs() < 1e-12);
        }
        for l in &p.lines {
            assert!(l.points.iter().all(|q| d.contains(*q)), "{:?}", l.points);
            assert_eq!((l.g_left, l.g_right, l.height), (0.25, 0.75, 0.05));
        }
        // Cutting pieces again changes nothing; joined, they are the line again.
        assert_eq!(pieces(&p, [true, true]), p);
        let back = rejoin(&p);
        assert_eq!(back.lines.len(), 1);
        let shift = pts[0] - back.lines[0].points[0];
        assert!(back.lines[0].points.iter().zip(&pts).all(|(a, b)| (*a + shift - *b).length() < 1e-12));
    }

    #[test]
    fn copies_reach_over_the_border_only_within_the_margin() {
        let d = Domain::new(0.0, 0.0, 2.0, 1.0);
        let pts: Vec<DVec2> = (0..=20).map(|k| DVec2::new(0.1 * k as f64, 0.5)).collect();
        let lines = Streamlines { domain: d, lines: vec![line(pts)], periodic: [true, false] };
        let c = with_copies(&lines, 0.25);
        // One copy a period to the left (reaching x in [-0.25, 0]) and one to the right.
        assert_eq!(c.lines.len(), 3);
        for l in &c.lines[1..] {
            let xs: Vec<f64> = l.points.iter().map(|p| p.x).collect();
            let (min, max) =
                (xs.iter().cloned().fold(f64::INFINITY, f64::min), xs.iter().cloned().fold(-1e9, f64::max));
            assert!(max <= 0.0 + 1e-12 || min >= 2.0 - 1e-12, "{xs:?}");
            assert!(max - min <= 0.25 + 0.1 + 1e-12, "{xs:?}");
        }
        let plain = Streamlines { periodic: [false, false], ..lines.clone() };
        assert!(matches!(with_copies(&plain, 0.25), Cow::Borrowed(_)));
    }
}
