//! The placement report (issue 12): how even a streamline set is, in the
//! figures `flowmc streamlines --report`, the render stats, the tests and
//! scripts/bench_placement.py share.
//!
//! - **gap**: the distance from the cell centres of a probe grid (spacing
//!   d_sep / 8) to the nearest line, over d_sep: its maximum and mean
//!   (perfectly even parallel lines give a mean of 0.25 and a max of 0.5).
//!   Probes within 1.5·d_sep of a critical point are left out: lines end
//!   there by design.
//! - **crowded share**: the share of line length closer than 0.4·d_sep to
//!   another line, or to a part of the same line more than 3·d_sep away along
//!   it, leaving out the last d_sep at each line end (where lines meet as
//!   they should). Measured on the lines resampled at d_sep / 10.
//! - **tile CV**: the coefficient of variation of line length per tile over
//!   16 × 16 tiles of the domain (0 for perfectly even density), leaving
//!   out tiles where the field is still at every gap probe.

use glam::DVec2;

use super::index::{Segment, SegmentIndex};
use crate::field::Domain;

/// Tiles per side for the density coefficient of variation.
pub(crate) const TILES: usize = 16;
/// Closer than this (in d_sep) counts as crowded.
pub(crate) const CROWDED: f64 = 0.4;

/// The figures of one streamline set.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PlacementReport {
    pub lines: usize,
    pub separatrices: usize,
    /// Total line length over d_sep.
    pub length_d_sep: f64,
    /// The separatrices' share of the line length.
    pub separatrix_share: f64,
    /// Largest and mean probe distance to the nearest line, over d_sep.
    pub max_gap: f64,
    pub mean_gap: f64,
    /// Where the largest gap is (domain coordinates).
    pub max_gap_at: [f64; 2],
    /// Share of line length closer than 0.4·d_sep to another line or a far
    /// part of itself.
    pub crowded_share: f64,
    /// The same share over the separatrices' length alone.
    pub separatrix_crowded_share: f64,
    /// Coefficient of variation of line length per tile (16 × 16 tiles,
    /// those where the field is still everywhere left out).
    pub tile_cv: f64,
    /// The distance from line points (away from line ends) to the nearest
    /// other line, over d_sep (capped at 2): its 5th percentile and median.
    /// Evenly spaced lines give 1 for both; lines packed at d_test, 0.5.
    pub spacing_p5: f64,
    pub spacing_median: f64,
    /// Mean |divergence| over mean |vorticity| of the field (absent for lines
    /// read from a file): near 0 for incompressible flows; above 0.5
    /// (`field::TRANSPOSED_RATIO`) the report asks whether a solver's array
    /// was read with its axes swapped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub divergence_ratio: Option<f64>,
}

/// One line for the report: its points, whether it is closed, whether it
/// is a separatrix.
pub struct Line<'a> {
    pub points: &'a [DVec2],
    pub closed: bool,
    pub separatrix: bool,
}

/// Points of `pts` every `spacing` of arclength, with their arclength.
fn resample(pts: &[DVec2], spacing: f64) -> Vec<(DVec2, f64)> {
    let mut out = Vec::new();
    let mut s = 0.0;
    let mut next = 0.0;
    for w in pts.windows(2) {
        let d = w[1] - w[0];
        let len = d.length();
        if len <= 0.0 {
            continue;
        }
        while next <= s + len {
            out.push((w[0] + d * ((next - s) / len), next));
            next += spacing;
        }
        s += len;
    }
    out
}

fn length(pts: &[DVec2]) -> f64 {
    pts.windows(2).map(|w| (w[1] - w[0]).length()).sum()
}

/// The distances (over d_sep, capped at 2, sorted) from points of each line
/// every d_sep / 2 where `keep` holds, leaving out the last d_sep at the ends
/// of open lines, to the nearest other line in `index`.
fn spacing_samples(index: &SegmentIndex, lines: &[Line<'_>], d_sep: f64, keep: &dyn Fn(DVec2) -> bool) -> Vec<f64> {
    let mut spacing = Vec::new();
    for (li, l) in lines.iter().enumerate() {
        let len = length(l.points);
        for (q, s) in resample(l.points, 0.5 * d_sep) {
            if (!l.closed && (s < d_sep || s > len - d_sep)) || !keep(q) {
                continue;
            }
            let d = index.nearest_within(q, 2.0 * d_sep, |seg| seg.line != li as u32).unwrap_or(2.0 * d_sep);
            spacing.push(d / d_sep);
        }
    }
    spacing.sort_by(f64::total_cmp);
    spacing
}

/// [`PlacementReport::spacing_median`]'s samples over the points of a placed
/// set where `keep` holds (a region), sorted.
pub fn spacings(lines: &super::Streamlines, d_sep: f64, keep: &dyn Fn(DVec2) -> bool) -> Vec<f64> {
    let refs = line_refs(lines);
    spacing_samples(&index_of(&lines.domain, [false, false], &refs, d_sep), &refs, d_sep, keep)
}

/// The segments of `lines`, each with its arclength from the line's start
/// (over a domain periodic along `periodic`, seen across those borders).
fn index_of(domain: &Domain, periodic: [bool; 2], lines: &[Line<'_>], d_sep: f64) -> SegmentIndex {
    let mut index = SegmentIndex::periodic(*domain, d_sep, periodic, 4.0 * d_sep);
    for (li, l) in lines.iter().enumerate() {
        let mut s = 0.0;
        for w in l.points.windows(2) {
            index.insert(Segment { a: w[0], b: w[1], line: li as u32, s });
            s += (w[1] - w[0]).length();
        }
    }
    index
}

/// The report of `lines` over `domain` at separation `d_sep` (domain units),
/// leaving probes near `critical` points, and those `still` says no line
/// can reach (the field vanishes there), out of the gap figures.
pub fn report(
    domain: &Domain,
    lines: &[Line<'_>],
    d_sep: f64,
    critical: &[DVec2],
    still: &dyn Fn(DVec2) -> bool,
) -> PlacementReport {
    report_in(domain, [false, false], lines, d_sep, critical, still)
}

/// [`report`] over a domain that is one period along the `periodic` axes
/// (`lines` unwrapped, as placed: distances across those borders).
pub fn report_in(
    domain: &Domain,
    periodic: [bool; 2],
    lines: &[Line<'_>],
    d_sep: f64,
    critical: &[DVec2],
    still: &dyn Fn(DVec2) -> bool,
) -> PlacementReport {
    let mut r = PlacementReport { lines: lines.len(), ..Default::default() };
    if lines.is_empty() || d_sep.is_nan() || d_sep <= 0.0 {
        return r;
    }
    r.separatrices = lines.iter().filter(|l| l.separatrix).count();
    let index = index_of(domain, periodic, lines, d_sep);
    // (A fold from +0: an empty f64 sum is −0.)
    let total = lines.iter().fold(0.0, |a, l| a + length(l.points));
    let sep_total = lines.iter().filter(|l| l.separatrix).fold(0.0, |a, l| a + length(l.points));
    r.length_d_sep = total / d_sep;
    r.separatrix_share = if total > 0.0 { sep_total / total } else { 0.0 };

    // Crowding, on samples every d_sep / 10.
    let step = d_sep / 10.0;
    let (mut crowded, mut counted, mut sep_crowded, mut sep_counted) = (0.0, 0.0, 0.0, 0.0);
    for (li, l) in lines.iter().enumerate() {
        let len = length(l.points);
        for (q, s) in resample(l.points, step) {
            if !l.closed && (s < d_sep || s > len - d_sep) {
                continue;
            }
            let near = index.any_within(q, CROWDED * d_sep, |seg| {
                if seg.line != li as u32 {
                    return true;
                }
                // The arclength of the segment's point nearest q.
                let d = seg.b - seg.a;
                let l2 = d.length_squared();
                let t = if l2 > 0.0 { ((q - seg.a).dot(d) / l2).clamp(0.0, 1.0) } else { 0.0 };
                let mut ds = (seg.s + t * l2.sqrt() - s).abs();
                if l.closed {
                    ds = ds.min(len - ds);
                }
                ds > 3.0 * d_sep
            });
            counted += step;
            if near {
                crowded += step;
            }
            if l.separatrix {
                sep_counted += step;
                if near {
                    sep_crowded += step;
                }
            }
        }
    }
    r.crowded_share = if counted > 0.0 { crowded / counted } else { 0.0 };

    let spacing = spacing_samples(&index, lines, d_sep, &|_| true);
    if !spacing.is_empty() {
        r.spacing_p5 = spacing[spacing.len() / 20];
        r.spacing_median = spacing[spacing.len() / 2];
    }
    r.separatrix_crowded_share = if sep_counted > 0.0 { sep_crowded / sep_counted } else { 0.0 };

    // Gaps on a probe grid of spacing d_sep / 8.
    let spacing = d_sep / 8.0;
    let nx = ((domain.width() / spacing).floor() as usize).clamp(1, 4096);
    let ny = ((domain.height() / spacing).floor() as usize).clamp(1, 4096);
    let (sx, sy) = (domain.width() / nx as f64, domain.height() / ny as f64);
    let (mut n, mut sum, mut max) = (0usize, 0.0, 0.0f64);
    let tile_of = |q: DVec2| {
        let m = domain.wrap(q, periodic) - domain.min();
        let i = ((m.x / domain.width() * TILES as f64).max(0.0) as usize).min(TILES - 1);
        let j = ((m.y / domain.height() * TILES as f64).max(0.0) as usize).min(TILES - 1);
        j * TILES + i
    };
    // Distance over the domain: across periodic borders, to the nearest copy.
    let periods = domain.periods(periodic);
    let apart = |a: DVec2, b: DVec2| {
        let d = (a - b).abs();
        let across = |v: f64, p: f64| if p > 0.0 { v.min((p - v).abs()) } else { v };
        DVec2::new(across(d.x, periods.x), across(d.y, periods.y)).length()
    };
    // Tiles with a probe where a line can pass.
    let mut flowing = vec![false; TILES * TILES];
    for j in 0..ny {
        for i in 0..nx {
            let q = domain.min() + DVec2::new((i as f64 + 0.5) * sx, (j as f64 + 0.5) * sy);
            if still(q) {
                continue;
            }
            flowing[tile_of(q)] = true;
            if critical.iter().any(|c| apart(*c, q) < 1.5 * d_sep) {
                continue;
            }
            // Across periodic borders the index sees as far as its margin.
            let d = if crate::field::not_periodic(&periodic) {
                index.nearest(q).unwrap_or(f64::INFINITY)
            } else {
                index.nearest_point_capped(q, 4.0 * d_sep).map_or(4.0 * d_sep, |(d, _)| d)
            } / d_sep;
            n += 1;
            sum += d;
            if d > max {
                max = d;
                r.max_gap_at = [q.x, q.y];
            }
        }
    }
    r.mean_gap = sum / n.max(1) as f64;
    r.max_gap = max;

    // Density per tile: line length, from the samples every d_sep / 10,
    // over the tiles where the field flows (a tile of still background,
    // such as around flux tubes, holds no line in any placement).
    let mut tiles = vec![0.0; TILES * TILES];
    for l in lines {
        for (q, _) in resample(l.points, step) {
            tiles[tile_of(q)] += step;
        }
    }
    let tiles: Vec<f64> = tiles.into_iter().zip(&flowing).filter(|(_, f)| **f).map(|(t, _)| t).collect();
    let mean = tiles.iter().sum::<f64>() / tiles.len().max(1) as f64;
    let var = tiles.iter().map(|t| (t - mean) * (t - mean)).sum::<f64>() / tiles.len().max(1) as f64;
    r.tile_cv = if mean > 0.0 { var.sqrt() / mean } else { 0.0 };
    r
}

/// The report of a set placed in `field` (its lines' kinds and closure from
/// the set): the gap figures leave out probes within 1.5·d_sep of the
/// field's critical points and those where it is slower than the
/// placement's critical speed or undefined (inside an obstacle, outside a
/// grid's data). Without a field (lines read from a file) every probe counts.
pub fn of_streamlines(
    lines: &super::Streamlines,
    d_sep: f64,
    field: Option<&dyn crate::field::VectorField>,
) -> PlacementReport {
    let critical: Vec<DVec2> =
        field.map_or_else(Vec::new, |f| crate::topology::critical_points(f).iter().map(|c| c.pos).collect());
    let min_speed = field.map_or(0.0, super::min_speed);
    let still =
        |q: DVec2| field.is_some_and(|f| f.sample(q).is_none_or(|v| v.length().is_nan() || v.length() < min_speed));
    // Pieces cut at periodic borders are measured as the lines they are.
    let joined;
    let lines = if crate::field::is_periodic(&lines.periodic) {
        joined = super::periodic::rejoin(lines);
        &joined
    } else {
        lines
    };
    let refs = line_refs(lines);
    let mut r = report_in(&lines.domain, lines.periodic, &refs, d_sep, &critical, &still);
    r.divergence_ratio = field.and_then(crate::field::divergence_ratio);
    r
}

/// The report's view of a placed set's lines: kinds and closure from the set.
fn line_refs(lines: &super::Streamlines) -> Vec<Line<'_>> {
    lines
        .lines
        .iter()
        .map(|l| Line {
            points: &l.points,
            closed: l.points.len() > 2 && l.points.first() == l.points.last(),
            separatrix: l.kind == super::LineKind::Separatrix,
        })
        .collect()
}

impl PlacementReport {
    /// The report as the lines `flowmc streamlines --report` prints.
    pub fn to_text(&self) -> String {
        format!(
            "placement: {} lines ({} separatrices, {:.1} % of the length {:.0} d_sep)\n  gap (in d_sep): max {:.3} at \
             ({:.4}, {:.4}), mean {:.3}\n  crowded share (< {CROWDED} d_sep): {:.2} % (separatrices {:.2} %)\n  tile density CV \
             ({TILES}x{TILES}): {:.3}\n  spacing to the next line (in d_sep): 5th percentile {:.3}, median {:.3}\n",
            self.lines,
            self.separatrices,
            100.0 * self.separatrix_share,
            self.length_d_sep,
            self.max_gap,
            self.max_gap_at[0],
            self.max_gap_at[1],
            self.mean_gap,
            100.0 * self.crowded_share,
            100.0 * self.separatrix_crowded_share,
            self.tile_cv,
            self.spacing_p5,
            self.spacing_median
        ) + &match self.divergence_ratio {
            Some(r) if r > crate::field::TRANSPOSED_RATIO => format!(
                "  divergence / vorticity: {r:.3} (if this is an incompressible flow, its axes may be swapped: \
                 [field] layout = \"xy\" for arrays indexed [ix, iy])\n"
            ),
            Some(r) => format!("  divergence / vorticity: {r:.3}\n"),
            None => String::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_lines_are_even_and_a_doubled_line_is_crowded() {
        let d = Domain::new(0.0, 0.0, 1.0, 1.0);
        let d_sep = 0.025;
        // Horizontal lines at y = 0.0125, 0.0375, ..., 0.9875.
        let row = |y: f64| vec![DVec2::new(0.0, y), DVec2::new(1.0, y)];
        let rows: Vec<Vec<DVec2>> = (0..40).map(|k| row(0.0125 + d_sep * k as f64)).collect();
        let lines: Vec<Line<'_>> = rows.iter().map(|p| Line { points: p, closed: false, separatrix: false }).collect();
        let r = report(&d, &lines, d_sep, &[], &|_| false);
        assert!((r.mean_gap - 0.25).abs() < 0.01, "{r:?}");
        // The probe nearest the midline between two lines is d_sep / 16 off it.
        assert!((r.max_gap - 0.4375).abs() < 0.01, "{r:?}");
        assert_eq!(r.crowded_share, 0.0);
        // 2.5 lines per tile row: tiles hold 2 or 3 lines' length.
        assert!(r.tile_cv > 0.1 && r.tile_cv < 0.25, "{r:?}");
        assert!((r.spacing_p5 - 1.0).abs() < 1e-9 && (r.spacing_median - 1.0).abs() < 1e-9, "{r:?}");
        // A line 0.005 above the first one: both count as crowded.
        let mut more = rows.clone();
        more.push(row(0.0175));
        let lines: Vec<Line<'_>> = more.iter().map(|p| Line { points: p, closed: false, separatrix: false }).collect();
        let r = report(&d, &lines, d_sep, &[], &|_| false);
        let want = 2.0 / 41.0;
        assert!((r.crowded_share - want).abs() < 0.005, "{} vs {want}", r.crowded_share);
    }

    #[test]
    fn tiles_of_still_field_are_left_out_of_the_density_cv() {
        // Even lines on the left half; the right half is still background.
        let d = Domain::new(0.0, 0.0, 1.0, 1.0);
        let d_sep = 1.0 / 32.0;
        let rows: Vec<Vec<DVec2>> = (0..32)
            .map(|k| vec![DVec2::new(0.0, (k as f64 + 0.5) * d_sep), DVec2::new(0.5, (k as f64 + 0.5) * d_sep)])
            .collect();
        let lines: Vec<Line<'_>> = rows.iter().map(|p| Line { points: p, closed: false, separatrix: false }).collect();
        // Two lines per tile row: every tile of the left half holds the same length.
        let r = report(&d, &lines, d_sep, &[], &|q| q.x > 0.5);
        assert!(r.tile_cv < 0.05, "{r:?}");
        assert!(r.max_gap < 0.5, "{r:?}");
        // Counted as empty, the still half makes the CV 1.
        let r = report(&d, &lines, d_sep, &[], &|_| false);
        assert!((r.tile_cv - 1.0).abs() < 0.05, "{r:?}");
        assert!(r.max_gap > 5.0, "{r:?}");
    }

    #[test]
    fn a_line_winding_onto_itself_is_crowded() {
        // A spiral of 20 turns with radii 0.1 .. 0.3: turns 0.01 apart.
        let pts: Vec<DVec2> = (0..4000)
            .map(|i| {
                let t = i as f64 / 4000.0;
                let a = t * 20.0 * std::f64::consts::TAU;
                DVec2::splat(0.5) + DVec2::new(a.cos(), a.sin()) * (0.1 + 0.2 * t)
            })
            .collect();
        let d = Domain::new(0.0, 0.0, 1.0, 1.0);
        let r = report(&d, &[Line { points: &pts, closed: false, separatrix: true }], 0.1, &[], &|_| false);
        assert!(r.crowded_share > 0.9 && r.separatrix_crowded_share > 0.9, "{r:?}");
        assert_eq!(r.separatrix_share, 1.0);
    }
}
