//! RK4 tracing of one streamline of the *normalized* field (paper eq. 1), so
//! the parameter is arclength and a step of `h` advances `h` along the line.
//! Used by topology (separatrices) and placement (every streamline).
//!
//! A trace stops at the domain border (the last segment clipped exactly onto
//! the border, so the line ends there and is not faded), near critical points
//! (|v| below `min_speed`), when a closed orbit returns to its seed (closed
//! exactly by repeating the seed point: no gap, no seam), at `max_length`, or
//! when the caller's `stop` test says so (placement: too close to another line).
//!
//! Along a periodic axis ([`VectorField::periodic`]) there is no border:
//! the trace goes on across it, its points unwrapped (continuous, so
//! outside the domain by whole periods; the field wraps them), and a
//! closed orbit is one that returns to its seed up to whole periods.
//!
//! Work is bounded whatever the field: a step of the normalized field moves
//! at most `step`; one that moves less than [`STALL_FRACTION`] of it turns
//! back within the step (a sink, a discontinuity, a cell of huge values in a
//! grid next to tiny ones) and ends the trace as a critical point, so
//! arclength grows by at least that much a step and a trace takes at most
//! `max_length / (STALL_FRACTION · step)` steps, which is also checked.

use glam::DVec2;

use crate::field::{Domain, VectorField};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceParams {
    /// RK4 step (arclength).
    pub step: f64,
    /// Longest line in one direction.
    pub max_length: f64,
    /// Stop where |v| falls below this (critical points).
    pub min_speed: f64,
    /// Detect closed orbits (the trace returns within `step` of its seed).
    pub detect_loops: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// Reached the domain border (the last point lies on it).
    Border,
    /// The field (nearly) vanished or is undefined.
    CriticalPoint,
    /// Returned to the seed: the last point equals the first.
    Closed,
    MaxLength,
    /// The caller's test stopped it (the rejected point is not included).
    Blocked,
}

/// A step that advances less than this fraction of `step` ends the trace.
pub(crate) const STALL_FRACTION: f64 = 0.05;

/// A point outside the domain by less than this fraction of its larger side
/// is put back onto the border: a line running along a border that is a
/// streamline (the double gyre's y = 1, where v = πA cos(πx) sin(π) is
/// 1e-17, not 0) drifts out by rounding alone, most near a saddle, where the
/// field along the border is tiny too (2e-11 of the step at 2e-6 from one).
pub(crate) const BORDER_SNAP: f64 = 1e-9;

/// `q` clamped onto the border of `d` when it lies outside by at most `tol`
/// on each axis; otherwise `q` itself.
fn snap(d: &Domain, q: DVec2, tol: f64) -> DVec2 {
    let c = DVec2::new(q.x.clamp(d.xmin, d.xmax), q.y.clamp(d.ymin, d.ymax));
    if (c - q).abs().max_element() <= tol { c } else { q }
}

/// The unit field direction at `p` (times `dir` = ±1), or `None` where the
/// field is undefined or slower than `min_speed`.
pub fn direction(field: &dyn VectorField, p: DVec2, dir: f64, min_speed: f64) -> Option<DVec2> {
    let v = field.sample(p)?;
    let len = v.length();
    (len.is_finite() && len >= min_speed && len > 0.0).then(|| v * (dir / len))
}

#[cfg(test)]
/// One classic RK4 step of length `h` of the normalized field.
pub(crate) fn rk4_step(field: &dyn VectorField, p: DVec2, h: f64, dir: f64, min_speed: f64) -> Option<DVec2> {
    let d = field.domain();
    rk4_step_in(field, &d, BORDER_SNAP * d.width().max(d.height()), p, h, dir, min_speed)
}

/// [`rk4_step`] with the stages and the result within `tol` outside the
/// domain `d` put onto its border ([`BORDER_SNAP`]).
fn rk4_step_in(
    field: &dyn VectorField,
    d: &Domain,
    tol: f64,
    p: DVec2,
    h: f64,
    dir: f64,
    min_speed: f64,
) -> Option<DVec2> {
    let k1 = direction(field, p, dir, min_speed)?;
    let k2 = direction(field, snap(d, p + k1 * (h / 2.0), tol), dir, min_speed)?;
    let k3 = direction(field, snap(d, p + k2 * (h / 2.0), tol), dir, min_speed)?;
    let k4 = direction(field, snap(d, p + k3 * h, tol), dir, min_speed)?;
    Some(snap(d, p + (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (h / 6.0), tol))
}

/// Where the segment from `a` (inside) towards `b` first crosses the border of `d`.
pub(crate) fn clip_to_border(d: &Domain, a: DVec2, b: DVec2) -> DVec2 {
    let mut t: f64 = 1.0;
    let delta = b - a;
    for (pa, pd, lo, hi) in [(a.x, delta.x, d.xmin, d.xmax), (a.y, delta.y, d.ymin, d.ymax)] {
        if pa + pd * t > hi && pd > 0.0 {
            t = t.min((hi - pa) / pd);
        }
        if pa + pd * t < lo && pd < 0.0 {
            t = t.min((lo - pa) / pd);
        }
    }
    let p = a + delta * t.clamp(0.0, 1.0);
    DVec2::new(p.x.clamp(d.xmin, d.xmax), p.y.clamp(d.ymin, d.ymax))
}

/// The whole periods nearest `offset` along the axes with a period (> 0).
pub(crate) fn nearest_copy(offset: DVec2, periods: DVec2) -> DVec2 {
    let k = |o: f64, p: f64| if p > 0.0 { (o / p).round() * p } else { 0.0 };
    DVec2::new(k(offset.x, periods.x), k(offset.y, periods.y))
}

/// Traces from `seed` in direction `dir` (+1 forward, -1 backward). `stop(p)`
/// is asked before each new point is accepted. Returns the points (the seed
/// first) and why the trace ended.
pub fn trace(
    field: &dyn VectorField,
    seed: DVec2,
    dir: f64,
    params: &TraceParams,
    mut stop: impl FnMut(DVec2) -> bool,
) -> (Vec<DVec2>, Stop) {
    let period = field.domain();
    let periodic = field.periodic();
    let tol = BORDER_SNAP * period.width().max(period.height());
    let periods = period.periods(periodic);
    // What a line may not leave: the domain, open along periodic axes.
    let domain = period.opened(periodic);
    let mut pts = vec![seed];
    let mut length = 0.0;
    let h = params.step;
    let mut p = seed;
    let max_steps = (params.max_length / (STALL_FRACTION * h)).ceil().min(1e9) as u64 + 4;
    let mut steps = 0u64;
    loop {
        if length >= params.max_length || steps >= max_steps {
            return (pts, Stop::MaxLength);
        }
        steps += 1;
        let next = match rk4_step_in(field, &domain, tol, p, h, dir, params.min_speed) {
            Some(q) if domain.contains(q) => q,
            Some(q) => {
                // Left the domain: end exactly on the border.
                let b = clip_to_border(&domain, p, q);
                if (b - p).length() > 1e-12 * period.width() && !stop(b) {
                    pts.push(b);
                }
                return (pts, Stop::Border);
            }
            None => {
                // Undefined or slow on the way: either the border (grids) or a critical point.
                let k = direction(field, p, dir, params.min_speed);
                if let Some(k) = k {
                    let probe = p + k * h;
                    if !domain.contains(probe) {
                        let b = clip_to_border(&domain, p, probe);
                        if (b - p).length() > 1e-12 * period.width() && !stop(b) {
                            pts.push(b);
                        }
                        return (pts, Stop::Border);
                    }
                }
                return (pts, Stop::CriticalPoint);
            }
        };
        if params.detect_loops && length > 4.0 * h {
            // Back at the seed when it lies on this step (within half a step):
            // end at the seed itself, so the loop closes with no gap or seam
            // (along periodic axes, at the seed's copy nearest `p`).
            let seed = seed + nearest_copy(p - seed, periods);
            let d = next - p;
            let t = (seed - p).dot(d) / d.length_squared();
            if (0.0..=1.0).contains(&t) && (p + d * t - seed).length() < 0.5 * h {
                pts.push(seed);
                return (pts, Stop::Closed);
            }
        }
        let advance = (next - p).length();
        if advance.is_nan() || advance < STALL_FRACTION * h {
            // Turned back within the step (or NaN): nothing further to trace.
            return (pts, Stop::CriticalPoint);
        }
        if stop(next) {
            return (pts, Stop::Blocked);
        }
        length += advance;
        pts.push(next);
        p = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::Domain;

    /// Rigid rotation v = (-y, x): circles around the origin.
    struct Rotation;
    impl VectorField for Rotation {
        fn domain(&self) -> Domain {
            Domain::new(-1.0, -1.0, 1.0, 1.0)
        }
        fn sample(&self, p: DVec2) -> Option<DVec2> {
            self.domain().contains(p).then(|| DVec2::new(-p.y, p.x))
        }
    }

    /// Uniform flow to +x.
    struct Uniform;
    impl VectorField for Uniform {
        fn domain(&self) -> Domain {
            Domain::new(0.0, 0.0, 1.0, 1.0)
        }
        fn sample(&self, p: DVec2) -> Option<DVec2> {
            self.domain().contains(p).then_some(DVec2::new(2.0, 0.0))
        }
    }

    #[test]
    fn rk4_is_fourth_order_on_a_circle() {
        // Error after a quarter turn of radius 0.5, for halving steps: ratio ~16.
        let exact = DVec2::new(0.0, 0.5);
        let err = |n: usize| {
            let h = std::f64::consts::FRAC_PI_2 * 0.5 / n as f64;
            let mut p = DVec2::new(0.5, 0.0);
            for _ in 0..n {
                p = rk4_step(&Rotation, p, h, 1.0, 0.0).unwrap();
            }
            (p - exact).length()
        };
        let (e1, e2, e3) = (err(8), err(16), err(32));
        let (r1, r2) = (e1 / e2, e2 / e3);
        assert!(r1 > 14.0 && r1 < 18.5 && r2 > 14.0 && r2 < 18.5, "ratios {r1} {r2} (errors {e1:e} {e2:e} {e3:e})");
    }

    #[test]
    fn closed_orbits_close_exactly() {
        let params = TraceParams { step: 0.01, max_length: 100.0, min_speed: 1e-9, detect_loops: true };
        let seed = DVec2::new(0.4, 0.0);
        let (pts, stop) = trace(&Rotation, seed, 1.0, &params, |_| false);
        assert_eq!(stop, Stop::Closed);
        assert_eq!(*pts.last().unwrap(), seed);
        let len: f64 = pts.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        assert!((len - 2.0 * std::f64::consts::PI * 0.4).abs() < 0.011, "{len}");
        // No step is longer than h or much shorter (no seam).
        let last = (pts[pts.len() - 1] - pts[pts.len() - 2]).length();
        assert!(last <= 0.0101 && last > 1e-4, "{last}");
    }

    #[test]
    fn traces_end_exactly_on_the_border() {
        let params = TraceParams { step: 0.03, max_length: 10.0, min_speed: 1e-9, detect_loops: false };
        let (pts, stop) = trace(&Uniform, DVec2::new(0.5, 0.5), 1.0, &params, |_| false);
        assert_eq!(stop, Stop::Border);
        assert_eq!(*pts.last().unwrap(), DVec2::new(1.0, 0.5));
        let (pts, stop) = trace(&Uniform, DVec2::new(0.5, 0.5), -1.0, &params, |_| false);
        assert_eq!(stop, Stop::Border);
        assert_eq!(*pts.last().unwrap(), DVec2::new(0.0, 0.5));
    }

    /// A uniform diagonal flow, repeating over the unit square.
    struct Diagonal;
    impl VectorField for Diagonal {
        fn domain(&self) -> Domain {
            Domain::new(0.0, 0.0, 1.0, 1.0)
        }
        fn sample(&self, p: DVec2) -> Option<DVec2> {
            Some(DVec2::new(1.0, 0.5) * (1.0 + 0.1 * (std::f64::consts::TAU * p.x).sin()))
        }
        fn periodic(&self) -> [bool; 2] {
            [true, true]
        }
    }

    #[test]
    fn periodic_traces_cross_the_border_and_close_a_period_away() {
        let params = TraceParams { step: 0.01, max_length: 100.0, min_speed: 1e-9, detect_loops: true };
        let seed = DVec2::new(0.3, 0.6);
        let (pts, stop) = trace(&Diagonal, seed, 1.0, &params, |_| false);
        // Slope 1/2: back at the seed after two periods along x, one along y.
        assert_eq!(stop, Stop::Closed);
        assert_eq!(*pts.last().unwrap(), seed + DVec2::new(2.0, 1.0));
        assert!(pts.windows(2).all(|w| (w[1] - w[0]).length() <= 0.0101), "no jumps at the seam");
        // Not periodic along y: it ends on the top border instead.
        struct Half;
        impl VectorField for Half {
            fn domain(&self) -> Domain {
                Domain::new(0.0, 0.0, 1.0, 1.0)
            }
            fn sample(&self, p: DVec2) -> Option<DVec2> {
                (0.0..=1.0).contains(&p.y).then_some(DVec2::new(1.0, 0.5))
            }
            fn periodic(&self) -> [bool; 2] {
                [true, false]
            }
        }
        let (pts, stop) = trace(&Half, seed, 1.0, &params, |_| false);
        assert_eq!(stop, Stop::Border);
        let end = *pts.last().unwrap();
        assert!((end.y - 1.0).abs() < 1e-12 && (end.x - 1.1).abs() < 1e-9, "{end}");
    }

    /// A sink with a jump: v points to +x left of x = 0.5 and to -x right
    /// of it, so RK4 steps across x = 0.5 come back (as next to a grid cell
    /// of huge values).
    struct Jump;
    impl VectorField for Jump {
        fn domain(&self) -> Domain {
            Domain::new(0.0, 0.0, 1.0, 1.0)
        }
        fn sample(&self, p: DVec2) -> Option<DVec2> {
            self.domain().contains(p).then(|| DVec2::new(if p.x < 0.5 { 1.0 } else { -1e30 }, 1e-9))
        }
    }

    #[test]
    fn a_trace_that_turns_back_within_its_step_ends() {
        let params = TraceParams { step: 0.01, max_length: 1e6, min_speed: 1e-12, detect_loops: false };
        let (pts, stop) = trace(&Jump, DVec2::new(0.1, 0.5), 1.0, &params, |_| false);
        assert_eq!(stop, Stop::CriticalPoint);
        assert!(pts.len() < 60 && pts.last().unwrap().x > 0.48, "{} points, last {:?}", pts.len(), pts.last());
    }

    #[test]
    fn traces_stop_at_critical_points_and_when_blocked() {
        let params = TraceParams { step: 0.01, max_length: 10.0, min_speed: 0.05, detect_loops: false };
        // Towards the centre of a sink-free rotation there is no stop, but a
        // seed at the centre has |v| = 0.
        let (pts, stop) = trace(&Rotation, DVec2::ZERO, 1.0, &params, |_| false);
        assert_eq!((pts.len(), stop), (1, Stop::CriticalPoint));
        let (pts, stop) = trace(&Uniform, DVec2::new(0.1, 0.5), 1.0, &params, |p| p.x > 0.5);
        assert_eq!(stop, Stop::Blocked);
        assert!(pts.last().unwrap().x <= 0.5);
    }
}
