//! Evenly-spaced placement on fields with known topology: separation (no two
//! lines closer than d_test away from their ends), coverage (no gap above
//! d_sep away from critical points), determinism, and the interchange file.

use flowmc::field::{Analytic, Domain, VectorField};
use flowmc::streamlines::index::point_segment_distance;
use flowmc::streamlines::placement::gap_stats;
use flowmc::streamlines::{StreamlineParams, Streamlines, compute};
use glam::DVec2;

fn field(name: &str) -> Analytic {
    Analytic::new(name, &Default::default(), None).unwrap()
}

/// Known critical points of the built-in fields (for excluding their surroundings).
fn critical(name: &str) -> Vec<DVec2> {
    match name {
        "center_saddle" => vec![DVec2::new(-0.3, 0.0), DVec2::new(0.3, 0.0)],
        "four_centers" => {
            let mut v = Vec::new();
            for i in -2..=2 {
                for j in -2..=2 {
                    v.push(DVec2::new(i as f64 * 0.5, j as f64 * 0.5));
                }
            }
            v
        }
        "double_gyre" => vec![DVec2::new(0.5, 0.5), DVec2::new(1.5, 0.5), DVec2::new(1.0, 0.0), DVec2::new(1.0, 1.0)],
        _ => vec![],
    }
}

/// The smallest distance between points of two different lines, ignoring
/// points within `end_margin` (arclength) of a line's end and within
/// `cp_margin` of a critical point.
fn min_separation(s: &Streamlines, end_margin: f64, cp: &[DVec2], cp_margin: f64) -> f64 {
    let mut best = f64::INFINITY;
    let inner: Vec<Vec<DVec2>> = s
        .lines
        .iter()
        .map(|l| {
            let total = l.length();
            let mut acc = 0.0;
            let mut out = Vec::new();
            for (i, p) in l.points.iter().enumerate() {
                if i > 0 {
                    acc += (*p - l.points[i - 1]).length();
                }
                let closed = l.points.first() == l.points.last();
                if (closed || (acc > end_margin && total - acc > end_margin))
                    && cp.iter().all(|c| (*c - *p).length() > cp_margin)
                {
                    out.push(*p);
                }
            }
            out
        })
        .collect();
    for (i, a) in inner.iter().enumerate() {
        for (j, l) in s.lines.iter().enumerate() {
            if i == j {
                continue;
            }
            for p in a {
                for w in l.points.windows(2) {
                    best = best.min(point_segment_distance(*p, w[0], w[1]));
                }
            }
        }
    }
    best
}

#[test]
fn placement_is_even_on_fields_with_known_topology() {
    for name in ["center_saddle", "four_centers", "double_gyre"] {
        let f = field(name);
        let params = StreamlineParams { d_sep: 0.04, ..StreamlineParams::default() };
        let s = compute(&f, &params);
        let d = f.domain();
        let d_sep = params.d_sep * d.width();
        let d_test = params.d_test * d_sep;
        let cps = critical(name);
        let sep = min_separation(&s, d_sep, &cps, d_sep);
        assert!(sep >= 0.95 * d_test, "{name}: lines {sep:.4} apart, d_test {d_test:.4}");
        let lines: Vec<Vec<DVec2>> = s.lines.iter().map(|l| l.points.clone()).collect();
        let (mean, std, max) =
            gap_stats(&d, &lines, d_sep / 8.0, |q| cps.iter().any(|c| (*c - q).length() < 1.5 * d_sep));
        println!(
            "{name}: {} lines, gap mean {:.3} std {:.3} max {:.3} (x d_sep), separation {:.3} (x d_sep)",
            s.lines.len(),
            mean / d_sep,
            std / d_sep,
            max / d_sep,
            sep / d_sep
        );
        assert!(max <= 0.8 * d_sep, "{name}: gap {max:.4} > 0.8 d_sep ({d_sep:.4})");
    }
}

#[test]
fn placement_is_deterministic() {
    let f = field("double_gyre");
    let p = StreamlineParams { d_sep: 0.05, ..StreamlineParams::default() };
    assert_eq!(compute(&f, &p), compute(&f, &p));
}

#[test]
fn ends_fade_except_on_the_border_and_attributes_are_in_range() {
    let f = field("four_centers");
    let s = compute(&f, &StreamlineParams { d_sep: 0.05, ..StreamlineParams::default() });
    let d: Domain = f.domain();
    for l in &s.lines {
        assert_eq!(l.fade.len(), l.points.len());
        assert!(l.fade.iter().all(|v| (0.0..=1.0).contains(v)));
        for (k, p) in [(0, l.points[0]), (l.points.len() - 1, *l.points.last().unwrap())] {
            if d.distance_to_border(p) < 1e-9 {
                assert_eq!(l.fade[k], 1.0, "border ends are not faded");
            } else if l.points.first() != l.points.last()
                && !s
                    .lines
                    .iter()
                    .filter(|o| !std::ptr::eq(*o, l))
                    .any(|o| (o.points[0] - p).length() < 1e-9 || (*o.points.last().unwrap() - p).length() < 1e-9)
            {
                assert_eq!(l.fade[k], 0.0, "inner ends fade to 0 unless another line continues them");
            }
        }
        assert!((0.0..=1.0).contains(&l.g_left) && (0.0..=1.0).contains(&l.g_right));
        assert!((0.0..=0.1).contains(&l.height));
    }
}
