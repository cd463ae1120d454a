//! Fading at streamline ends (paper eq. 2): f(t) = 3r² − 2r³ with
//! r = min(1, t/F, (τ − t)/F) for arclength t on a line of length τ.
//!
//! Rules beyond the paper's formula:
//! - an end lying on the domain border is not faded (its term is dropped);
//! - a closed orbit is not faded at all;
//! - an end that meets the end of another line (separatrices meeting at their
//!   saddle) is not faded: the lines continue each other there;
//! - where line ends cluster (at sinks, sources and saddles, where many lines
//!   stop because they converge), the fade distance of each clustered end is
//!   reduced to `max(F / 4, d_sep)`, so those regions keep visible lines
//!   instead of a fog of faded ends. An end counts as clustered when at least
//!   `CLUSTER_ENDS` other line ends lie within `2·d_sep` of it.

use glam::DVec2;

use crate::field::Domain;

/// Other ends within 2·d_sep that make an end "clustered".
pub(crate) const CLUSTER_ENDS: usize = 3;

/// The smoothstep fade of eq. (2) for r in [0, 1].
pub fn fade(r: f64) -> f64 {
    let r = r.clamp(0.0, 1.0);
    3.0 * r * r - 2.0 * r * r * r
}

/// Whether `p` lies on the border of `d` (within a tiny tolerance).
pub fn on_border(d: &Domain, p: DVec2) -> bool {
    d.distance_to_border(p) <= 1e-9 * d.width().max(d.height())
}

/// [`on_border`] of `borders` (a domain opened along periodic axes) at the
/// tolerance of `domain`.
fn on_border_of(borders: &Domain, domain: &Domain, p: DVec2) -> bool {
    borders.distance_to_border(p) <= 1e-9 * domain.width().max(domain.height())
}

/// Per-point fade values of a polyline. `fade_len = [start, end]`; `None`
/// means that end is not faded.
pub fn fade_values(points: &[DVec2], fade_len: [Option<f64>; 2]) -> Vec<f64> {
    let mut s = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            acc += (*p - points[i - 1]).length();
        }
        s.push(acc);
    }
    let total = acc;
    s.iter()
        .map(|&t| {
            let mut r: f64 = 1.0;
            if let Some(f) = fade_len[0] {
                r = r.min(t / f);
            }
            if let Some(f) = fade_len[1] {
                r = r.min((total - t) / f);
            }
            fade(r)
        })
        .collect()
}

/// Fade lengths for each end of each line: `None` on the border or for closed
/// lines, reduced where ends cluster.
pub fn end_fade_lengths(
    domain: &Domain,
    lines: &[(&[DVec2], bool)],
    fade_len: f64,
    d_sep: f64,
) -> Vec<[Option<f64>; 2]> {
    end_fade_lengths_in(domain, [false, false], lines, fade_len, d_sep)
}

/// [`end_fade_lengths`] over a domain that is one period along the
/// `periodic` axes: lines (unwrapped) cross those borders, so an end there
/// is an end like any other, and ends are compared moved into the domain.
pub fn end_fade_lengths_in(
    domain: &Domain,
    periodic: [bool; 2],
    lines: &[(&[DVec2], bool)],
    fade_len: f64,
    d_sep: f64,
) -> Vec<[Option<f64>; 2]> {
    let ends: Vec<DVec2> =
        lines.iter().flat_map(|(p, _)| [p[0], p[p.len() - 1]]).map(|e| domain.wrap(e, periodic)).collect();
    let borders = domain.opened(periodic);
    let radius = 2.0 * d_sep;
    // Bucket the ends so counting neighbours is linear.
    let mut grid = std::collections::HashMap::<(i64, i64), Vec<usize>>::new();
    let key = |p: DVec2| ((p.x / radius).floor() as i64, (p.y / radius).floor() as i64);
    for (i, e) in ends.iter().enumerate() {
        grid.entry(key(*e)).or_default().push(i);
    }
    let clustered = |i: usize| {
        let (kx, ky) = key(ends[i]);
        let mut n = 0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some(v) = grid.get(&(kx + dx, ky + dy)) {
                    n += v
                        .iter()
                        .filter(|&&j| j != i && j / 2 != i / 2 && (ends[j] - ends[i]).length() < radius)
                        .count();
                }
            }
        }
        n >= CLUSTER_ENDS
    };
    let joined = |i: usize| {
        let (kx, ky) = key(ends[i]);
        let eps = 1e-9 * domain.width().max(domain.height());
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                grid.get(&(kx + dx, ky + dy))
                    .is_some_and(|v| v.iter().any(|&j| j / 2 != i / 2 && (ends[j] - ends[i]).length() <= eps))
            })
        })
    };
    let reduced = (fade_len / 4.0).max(d_sep).min(fade_len);
    lines
        .iter()
        .enumerate()
        .map(|(li, (_, closed))| {
            if *closed {
                return [None, None];
            }
            let one = |k: usize, p: DVec2| {
                if on_border_of(&borders, domain, p) || joined(2 * li + k) {
                    None
                } else if clustered(2 * li + k) {
                    Some(reduced)
                } else {
                    Some(fade_len)
                }
            };
            [one(0, ends[2 * li]), one(1, ends[2 * li + 1])]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fade_function_values() {
        assert_eq!(fade(0.0), 0.0);
        assert_eq!(fade(1.0), 1.0);
        assert_eq!(fade(0.5), 0.5);
        assert!((fade(0.25) - (3.0 / 16.0 - 2.0 / 64.0)).abs() < 1e-15);
        assert_eq!(fade(2.0), 1.0);
        // Smooth at both ends: zero slope.
        assert!((fade(1e-4) - 0.0).abs() < 1e-7 && (fade(1.0 - 1e-4) - 1.0).abs() < 1e-7);
    }

    #[test]
    fn ends_fade_over_f_except_on_the_border() {
        let pts: Vec<DVec2> = (0..=100).map(|i| DVec2::new(i as f64 * 0.01, 0.5)).collect();
        let f = fade_values(&pts, [Some(0.2), Some(0.2)]);
        assert_eq!(f[0], 0.0);
        assert_eq!(f[100], 0.0);
        assert!((f[10] - 0.5).abs() < 1e-9, "{}", f[10]);
        assert_eq!(f[50], 1.0);
        let g = fade_values(&pts, [None, Some(0.2)]);
        assert_eq!(g[0], 1.0);
        assert_eq!(g[100], 0.0);
        let d = Domain::new(0.0, 0.0, 1.0, 1.0);
        let lens = end_fade_lengths(&d, &[(&pts, false)], 0.2, 0.02);
        assert_eq!(lens[0], [None, None], "both ends lie on x = 0 and x = 1");
        let inner: Vec<DVec2> = pts[10..90].to_vec();
        let shifted: Vec<DVec2> = inner.iter().map(|p| *p + DVec2::new(0.0, 0.25)).collect();
        assert_eq!(
            end_fade_lengths(&d, &[(&inner, false), (&shifted, true)], 0.2, 0.02),
            [[Some(0.2), Some(0.2)], [None, None]]
        );
    }

    #[test]
    fn clustered_ends_fade_less() {
        let d = Domain::new(-1.0, -1.0, 1.0, 1.0);
        // Eight lines ending near the origin (a sink), one far away.
        let mut lines: Vec<Vec<DVec2>> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 8.0;
                let dir = DVec2::new(a.cos(), a.sin());
                vec![dir * 0.8, dir * 0.02]
            })
            .collect();
        lines.push(vec![DVec2::new(0.5, 0.9), DVec2::new(0.6, 0.9)]);
        // Two lines meeting end to end (separatrices at their saddle).
        lines.push(vec![DVec2::new(-0.5, 0.5), DVec2::new(-0.4, 0.5)]);
        lines.push(vec![DVec2::new(-0.4, 0.5), DVec2::new(-0.4, 0.7)]);
        let refs: Vec<(&[DVec2], bool)> = lines.iter().map(|l| (l.as_slice(), false)).collect();
        let lens = end_fade_lengths(&d, &refs, 0.2, 0.02);
        for l in &lens[..8] {
            assert_eq!(*l, [Some(0.2), Some(0.05)]);
        }
        assert_eq!(lens[8], [Some(0.2), Some(0.2)]);
        assert_eq!(lens[9], [Some(0.2), None]);
        assert_eq!(lens[10], [None, Some(0.2)]);
    }
}
