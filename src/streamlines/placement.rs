//! Jobard–Lefer evenly-spaced streamline placement ("Creating evenly-spaced
//! streamlines of arbitrary density", 1997), the paper's section 3.1:
//! separatrices go in first; every accepted line proposes seeds at ±d_sep
//! along its normal; a seed is used if no line is within d_sep; a line is
//! traced (RK4, integrate.rs) both ways until it comes within d_test of
//! another line (or of itself, away from its own recent points), leaves the
//! domain, reaches a critical point or closes.
//!
//! Two additions keep the density even where the flow slowly converges or
//! diverges, both governed by `gap_fill` (T, a fraction of d_sep; 0 turns
//! them off and gives classic Jobard–Lefer):
//!
//! - **Cut-back ends.** With d_test = d_sep/2 a line that is blocked goes on
//!   until it is d_sep/2 from its neighbour. Where the flow converges
//!   slowly that is a long way: in a near-parallel flow whose lines spread
//!   by 1.8× over the domain, the lines ran at 0.5–0.8·d_sep over 80 % of
//!   their length. So a blocked end is cut back while the lines on its two
//!   sides (across it) are less than 2T apart: taking that stretch away
//!   leaves no gap wider than T. A line never loses its seed.
//! - **Gap filling at hole centres.** A final sweep probes the domain on a
//!   grid of spacing d_sep/4, and seeds a line at the deepest hole first
//!   (the probe farthest from every line, kept in a max-heap and re-measured
//!   as lines are added, then moved to the hole's deepest point by
//!   gradient ascent) wherever the nearest line is farther than T·d_sep.
//!   A line from a hole's centre is T or more from both neighbours (the old
//!   raster sweep seeded at the first probe past T, packing the new line at
//!   T·d_sep against one side). Where the deepest point of a hole lies on
//!   the border, the line through it can be too short: the seed then moves
//!   towards the nearest line until it is just over d_test from it. Lines
//!   ending at the border are kept down to d_sep/2 (a corner, a stretch
//!   along the border); others down to `min_length`.
//!
//! Everything is deterministic.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use glam::DVec2;

use super::index::{Segment, SegmentIndex};
use crate::field::VectorField;
use crate::integrate::{self, Stop, TraceParams};

/// Placement parameters in domain units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlacementParams {
    pub d_sep: f64,
    pub d_test: f64,
    /// RK4 step.
    pub step: f64,
    /// Lines shorter than this are dropped (separatrices never are).
    pub min_length: f64,
    /// Longest line (both directions together).
    pub max_length: f64,
    /// Holes whose nearest line is farther than `gap_fill · d_sep` get a seed
    /// in the final sweep; 0 turns the sweep off.
    pub gap_fill: f64,
    /// |v| below this counts as a critical point.
    pub min_speed: f64,
}

/// One placed line before fading and attributes.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedLine {
    pub points: Vec<DVec2>,
    pub separatrix: bool,
    pub closed: bool,
    /// Why each end stopped: [start (backward), end (forward)].
    pub stops: [Stop; 2],
    /// Its points were turned around after placement (a stable separatrix,
    /// traced from its saddle against the flow).
    pub reversed: bool,
}

/// A separatrix's first stretch (in d_sep) at its saddle, where its own
/// saddle's other separatrices do not stop it (they all start there); other
/// lines do (a heteroclinic connection arriving at the saddle is the same
/// curve as the branch leaving along it).
pub(crate) const SEPARATRIX_START: f64 = 2.0;

/// The shortest line kept that ends at the domain border (in d_sep).
const BORDER_MIN_LENGTH: f64 = 0.5;

/// The shortest line kept from a hole centre where no line of `min_length`
/// fits (in d_sep): a short line reads better there than the hole.
const FILL_MIN_LENGTH: f64 = 0.75;

/// A gap-filling seed moved off a border lies this many d_test from the
/// nearest line.
const FILL_OFFSET: f64 = 1.05;

/// Probes per d_sep of the gap-filling sweep's grid.
const FILL_PROBES_PER_D_SEP: f64 = 4.0;
/// How far (in d_sep) the gap fill looks for the nearest line: a hole
/// deeper than this counts as this deep, and its centre is its probe.
/// Unbounded, each probe of a large live region without lines searched the
/// whole region (a fuzzed .vti, 16 × 8 nodes over a 1:16 domain, placed in
/// 3.2 s, 39 s under the fuzzer's instrumentation).
const FILL_SEARCH: f64 = 8.0;

/// Over a periodic domain the index sees this far (in d_sep) across its
/// borders: beyond every query radius of the placement (the gap fill's
/// search and its hole-centre steps).
pub(crate) const INDEX_MARGIN: f64 = FILL_SEARCH + 2.0;

/// Whether own segment `seg` (within d_test of `q`, which lies at arclength
/// `s` along the same line) is a far part of the line rather than its
/// neighbour along the curve: more than `window` of arclength away, or
/// closer in space than a third of the arclength between them, which a
/// curve only is after turning back on itself (a tight winding around a
/// focus, shorter than the window).
fn far_along(q: DVec2, seg: &Segment, s: f64, window: f64) -> bool {
    let ds = (seg.s - s).abs();
    if ds > window {
        return true;
    }
    let d = super::index::point_segment_distance(q, seg.a, seg.b);
    // The segment's far end bounds the arclength from q to it.
    let seg_len = (seg.b - seg.a).length();
    ds > seg_len * 2.0 + 1e-12 && d < (ds - seg_len) / 3.0
}

/// Whether the point at offset `m` from a saddle lies on the branch through
/// offset `q`: within 30° of its direction.
fn same_branch(q: DVec2, m: DVec2) -> bool {
    let (lq, lm) = (q.length(), m.length());
    lq * lm <= 0.0 || q.dot(m) > 0.866 * lq * lm
}

struct Placer<'a> {
    field: &'a dyn VectorField,
    p: PlacementParams,
    index: SegmentIndex,
    lines: Vec<PlacedLine>,
}

impl Placer<'_> {
    fn seed_ok(&self, q: DVec2, clearance: f64) -> bool {
        self.live(q) && !self.index.any_within(q, clearance, |_| true)
    }

    /// Whether a line can pass through `q`: inside the domain, the field
    /// defined and faster than the critical speed there.
    fn live(&self, q: DVec2) -> bool {
        self.field.domain().opened(self.field.periodic()).contains(q)
            && integrate::direction(self.field, q, 1.0, self.p.min_speed).is_some()
    }

    /// Adds separatrix `sep` (traced from its saddle, `sep[0]`) under the
    /// placement rule: it ends where it comes within d_test of a line already
    /// placed (earlier separatrices included) or, beyond
    /// [`SEPARATRIX_START`]·d_sep from the saddle, of a far part of itself,
    /// so it no longer winds into a focus or onto a limit cycle hundreds of
    /// times. Its own saddle's separatrices are not in its way within that
    /// start (they all leave from there, and a homoclinic loop comes back
    /// there). It is never dropped for being short. Returns the kept points
    /// and why it ended.
    fn admit_separatrix(&mut self, line: u32, sep: &[DVec2]) -> (Vec<DVec2>, Stop) {
        let saddle = sep[0];
        let d_test = self.p.d_test;
        let start = SEPARATRIX_START * self.p.d_sep;
        let window = 3.0 * d_test;
        let mut kept = vec![sep[0]];
        let mut s = 0.0;
        for &q in &sep[1..] {
            let last = *kept.last().expect("non-empty");
            let len = (q - last).length();
            let s_next = s + len;
            let in_start = s_next <= start || (q - saddle).length() <= start;
            let lines = &self.lines;
            // Separatrices of the same saddle (placed before this one).
            let sibling =
                |l: u32| lines.get(l as usize).is_some_and(|p| p.separatrix && (p.points[0] - saddle).length() < 1e-12);
            let blocked = self.index.any_within(q, d_test, |seg| {
                if seg.line == line {
                    return !in_start && far_along(q, seg, s_next, window);
                }
                // The saddle's own branches meet there; a homoclinic loop
                // comes back there.
                if sibling(seg.line) && (seg.a - saddle).length() < start && (seg.b - saddle).length() < start {
                    return false;
                }
                // Within the start, another saddle's separatrix arriving
                // here blocks only the branch it arrives along (the same
                // curve), not the others (the double gyre's divide leaves
                // the saddle that a border separatrix reaches from the side).
                if !in_start {
                    return true;
                }
                !sibling(seg.line) && same_branch(q - saddle, (seg.a + seg.b) * 0.5 - saddle)
            });
            if blocked {
                return (kept, Stop::Blocked);
            }
            self.index.insert(Segment { a: last, b: q, line, s });
            kept.push(q);
            s = s_next;
        }
        (kept, Stop::MaxLength)
    }

    /// Traces one direction from `seed`, adding its segments to the index
    /// (with `line` as owner) as it goes, so the line avoids itself.
    fn trace_half(&mut self, line: u32, seed: DVec2, dir: f64, max_length: f64) -> (Vec<DVec2>, Stop) {
        let params =
            TraceParams { step: self.p.step, max_length, min_speed: self.p.min_speed, detect_loops: dir > 0.0 };
        let d_test = self.p.d_test;
        // Own segments within this arclength of the current point are its
        // neighbours along the curve, not an approach.
        let window = 3.0 * d_test;
        let mut last = seed;
        let mut s_cur = 0.0;
        let field = self.field;
        let index = &mut self.index;
        let (pts, stop) = integrate::trace(field, seed, dir, &params, |q| {
            let s_next = s_cur + (q - last).length();
            let signed = if dir > 0.0 { s_next } else { -s_next };
            let blocked = index.any_within(q, d_test, |seg| {
                if seg.line != line {
                    return true;
                }
                let mid = seg.s;
                // A loop returning to its own seed region is closed by
                // `trace`, not blocked.
                let near_seed = dir > 0.0 && mid.abs() < 2.0 * d_test && s_next > 4.0 * d_test;
                far_along(q, seg, signed, window) && !near_seed
            });
            if !blocked {
                let len = (q - last).length();
                let s_here = if dir > 0.0 { s_cur } else { -s_cur - len };
                index.insert(Segment { a: last, b: q, line, s: s_here });
                s_cur = s_next;
                last = q;
            }
            blocked
        });
        // A closed loop's final point (the seed itself) was added without the
        // stop test: add its segment too.
        if stop == Stop::Closed && pts.len() >= 2 {
            let n = pts.len();
            self.index.insert(Segment { a: pts[n - 2], b: pts[n - 1], line, s: s_cur });
        }
        (pts, stop)
    }

    /// Traces a full line from `seed`; with `trim`, cuts its ends back
    /// ([`Self::cut_back`], with `grow` no shorter than `min_length`); keeps
    /// it if at least `min_length` long.
    fn trace_line(&mut self, seed: DVec2, trim: Option<f64>, min_length: f64, grow: bool) -> Option<usize> {
        let id = self.lines.len() as u32;
        // A seed across a periodic border starts its line in the domain.
        let seed = self.field.domain().wrap(seed, self.field.periodic());
        let (fwd, fstop) = self.trace_half(id, seed, 1.0, self.p.max_length / 2.0);
        let (mut pts, bstop, at_seed) = if fstop == Stop::Closed {
            (fwd, Stop::Closed, 0)
        } else {
            let (bwd, bstop) = self.trace_half(id, seed, -1.0, self.p.max_length / 2.0);
            let at_seed = bwd.len() - 1;
            let mut pts: Vec<DVec2> = bwd.into_iter().rev().collect();
            pts.extend_from_slice(&fwd[1..]);
            (pts, bstop, at_seed)
        };
        if let Some(t) = trim.filter(|_| fstop != Stop::Closed) {
            let (first, last) = self.cut_back(id, &pts, at_seed, [bstop, fstop], t, grow.then_some(min_length));
            if first > 0 || last + 1 < pts.len() {
                pts = pts[first..=last].to_vec();
                self.index.pop_line(id);
                let mut s = 0.0;
                for w in pts.windows(2) {
                    self.index.insert(Segment { a: w[0], b: w[1], line: id, s });
                    s += (w[1] - w[0]).length();
                }
            }
        }
        pts.dedup();
        let length: f64 = pts.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        // A line that ends at the border continues outside the domain: it
        // may be shorter (across a corner, along the border).
        let min_length =
            if fstop == Stop::Border || bstop == Stop::Border { BORDER_MIN_LENGTH * self.p.d_sep } else { min_length };
        if pts.len() < 2 || length < min_length {
            self.index.pop_line(id);
            return None;
        }
        let closed = fstop == Stop::Closed;
        self.lines.push(PlacedLine { points: pts, separatrix: false, closed, stops: [bstop, fstop], reversed: false });
        Some(id as usize)
    }

    /// The range of `pts` (line `id`, seeded at `pts[at_seed]`, its ends
    /// stopped for `stops`) kept after cutting its blocked and border ends
    /// back while the lines on both sides of them are less than 2`t` apart:
    /// without that stretch no gap is wider than `t`. With `keep`, points are
    /// put back, alternately at each end, until the range is that long.
    fn cut_back(
        &self,
        id: u32,
        pts: &[DVec2],
        at_seed: usize,
        stops: [Stop; 2],
        t: f64,
        keep: Option<f64>,
    ) -> (usize, usize) {
        let close = |k: usize| {
            let q = pts[k];
            let tangent = pts[(k + 1).min(pts.len() - 1)] - pts[k.saturating_sub(1)];
            let side = |left: bool, r: f64| {
                self.index
                    .nearest_within(q, r, |seg| {
                        seg.line != id
                            && (tangent.perp_dot(super::index::closest_point(q, seg.a, seg.b) - q) > 0.0) == left
                    })
                    .unwrap_or(f64::INFINITY)
            };
            // The second side only within what the first leaves.
            let a = side(true, 2.0 * t);
            a < 2.0 * t && side(false, 2.0 * t - a) < 2.0 * t - a
        };
        let cut = |s: Stop| matches!(s, Stop::Blocked | Stop::Border);
        let (mut first, mut last) = (0, pts.len() - 1);
        if cut(stops[0]) {
            while first < at_seed && close(first) {
                first += 1;
            }
        }
        if cut(stops[1]) {
            while last > at_seed && close(last) {
                last -= 1;
            }
        }
        if let Some(min_length) = keep {
            let seg = |k: usize| (pts[k + 1] - pts[k]).length();
            let mut len: f64 = (first..last).map(seg).sum();
            while len < min_length && (first > 0 || last + 1 < pts.len()) {
                if first > 0 {
                    first -= 1;
                    len += seg(first);
                }
                if len < min_length && last + 1 < pts.len() {
                    len += seg(last);
                    last += 1;
                }
            }
        }
        (first, last)
    }

    /// Seeds along line `li` at ±d_sep on its normal, every d_sep/2 of arclength.
    fn seeds_of(&self, li: usize) -> Vec<DVec2> {
        let pts = &self.lines[li].points;
        let mut out = Vec::new();
        let spacing = self.p.d_sep * 0.5;
        let mut next_s = 0.0;
        let mut s = 0.0;
        for w in pts.windows(2) {
            let d = w[1] - w[0];
            let len = d.length();
            if !(len > 0.0 && len.is_finite()) {
                continue;
            }
            let n = d.perp() / len;
            while next_s <= s + len {
                let p = w[0] + d * ((next_s - s) / len);
                out.push(p + n * self.p.d_sep);
                out.push(p - n * self.p.d_sep);
                next_s += spacing;
            }
            s += len;
        }
        out
    }

    /// The final sweep: seeds at the centres of the holes wider than
    /// `gap_fill`·d_sep, the largest hole first (see the module doc).
    fn fill_gaps(&mut self, queue: &mut VecDeque<usize>) {
        let domain = self.field.domain();
        let threshold = self.p.gap_fill * self.p.d_sep;
        let h = self.p.d_sep / FILL_PROBES_PER_D_SEP;
        let nx = ((domain.width() / h).ceil() as usize).max(1);
        let ny = ((domain.height() / h).ceil() as usize).max(1);
        let (sx, sy) = (domain.width() / nx as f64, domain.height() / ny as f64);
        let probe = |k: usize| domain.min() + DVec2::new(((k % nx) as f64 + 0.5) * sx, ((k / nx) as f64 + 0.5) * sy);
        // A hole deeper than the threshold has a probe within half a probe
        // diagonal of its deepest point: probes that deep are candidates.
        let scan = threshold - 0.5 * std::f64::consts::SQRT_2 * h;
        // Max-heap of (distance to the nearest line, smallest index first).
        let mut heap = BinaryHeap::new();
        for k in 0..nx * ny {
            let q = probe(k);
            // Where no line can pass (the field vanishes or is undefined:
            // the background of flux tubes, an obstacle) there is no hole.
            if self.index.any_within(q, scan, |_| true) || !self.live(q) {
                continue;
            }
            let d = self.index.nearest_point_capped(q, self.fill_search()).map_or(self.fill_search(), |(d, _)| d);
            heap.push((d.to_bits(), Reverse(k)));
        }
        let mut dead = vec![false; nx * ny];
        while let Some((bits, Reverse(k))) = heap.pop() {
            if dead[k] {
                continue;
            }
            let q = probe(k);
            // Most probes popped after a fill are covered: the early-exit
            // test first.
            if self.index.any_within(q, scan, |_| true) {
                continue;
            }
            let d = self.index.nearest_point_capped(q, self.fill_search()).map_or(self.fill_search(), |(d, _)| d);
            // Lines placed since it was queued: queue it again at its
            // distance now unless it is still the largest.
            if d.to_bits() < bits && heap.peek().is_some_and(|&(top, _)| top > d.to_bits()) {
                heap.push((d.to_bits(), Reverse(k)));
                continue;
            }
            let (centre, depth) = self.hole_centre(q, h);
            let deep = depth > threshold;
            if deep && let Some(id) = self.fill_seed(centre, threshold) {
                queue.push_back(id);
                self.run_queue(queue);
            } else {
                // A shallow hole, or no line fits here (too short, or a
                // critical point): its probes next to this one and to its
                // centre would climb to the same point.
                let r = if deep { 1 } else { 2 };
                for p in [q, centre] {
                    let m = p - domain.min();
                    let (i, j) = ((m.x / sx).floor() as i64, (m.y / sy).floor() as i64);
                    for dj in -r..=r {
                        for di in -r..=r {
                            let (a, b) = (i + di, j + dj);
                            if a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny {
                                dead[b as usize * nx + a as usize] = true;
                            }
                        }
                    }
                }
            }
        }
    }

    /// The point near probe `q` (within a probe spacing `h`) farthest from
    /// every line where a line can pass, and its distance to them: steps
    /// straight away from the nearest line (the distance's gradient), halved
    /// whenever a step does not get farther or leaves the flow (a hole at
    /// the edge of a flux tube has its centre inside the tube, not in the
    /// still background, where no seed starts a line).
    fn hole_centre(&self, q: DVec2, h: f64) -> (DVec2, f64) {
        let Some((mut d_best, mut near)) = self.index.nearest_point_capped(q, self.fill_search()) else {
            return (q, self.fill_search());
        };
        let mut best = q;
        let mut step = 0.5 * h;
        for _ in 0..10 {
            let away = best - near;
            if away.length() <= 0.0 {
                break;
            }
            let c = best + away / away.length() * step;
            match self.index.nearest_point_within(c, d_best + 2.0 * step, |_| true) {
                Some((d, p)) if d > d_best && self.live(c) => (best, d_best, near) = (c, d, p),
                _ => step *= 0.5,
            }
        }
        (best, d_best)
    }

    /// A gap-filling line from hole centre `q` (its ends cut back, but not
    /// below `min_length`, or where the line is shorter, [`FILL_MIN_LENGTH`]); where even that is too short (a
    /// hole at the border, whose deepest point is on it), from the
    /// point between `q` and the nearest line just over d_test from that
    /// line, where a line across a corner or along the border is longest.
    fn fill_seed(&mut self, q: DVec2, threshold: f64) -> Option<usize> {
        if !self.seed_ok(q, threshold) {
            return None;
        }
        // Cut back no shorter than min_length, or else (a hole in a corner
        // of the flow, such as a saddle's sector, where every line is
        // blocked soon) no shorter than FILL_MIN_LENGTH.
        let min = self.p.min_length;
        if let Some(id) = self
            .trace_line(q, Some(threshold), min, true)
            .or_else(|| self.trace_line(q, Some(threshold), FILL_MIN_LENGTH * self.p.d_sep, true))
        {
            return Some(id);
        }
        let (d, p) = self.index.nearest_point_capped(q, self.fill_search())?;
        let off = FILL_OFFSET * self.p.d_test;
        if d < off + 0.25 * self.p.d_sep {
            return None;
        }
        let q2 = p + (q - p) * (off / d);
        if self.seed_ok(q2, 0.999 * off) { self.trace_line(q2, None, min, false) } else { None }
    }

    /// How far the gap fill looks for the nearest line ([`FILL_SEARCH`]).
    fn fill_search(&self) -> f64 {
        FILL_SEARCH * self.p.d_sep
    }

    /// How far from other lines blocked ends are cut back to: the gap-fill
    /// threshold (none when filling is off: classic Jobard–Lefer).
    fn trim(&self) -> Option<f64> {
        (self.p.gap_fill > 0.0).then_some(self.p.gap_fill * self.p.d_sep)
    }

    fn run_queue(&mut self, queue: &mut VecDeque<usize>) {
        while let Some(li) = queue.pop_front() {
            for seed in self.seeds_of(li) {
                if self.seed_ok(seed, self.p.d_sep * 0.999)
                    && let Some(new) = self.trace_line(seed, self.trim(), self.p.min_length, false)
                {
                    queue.push_back(new);
                }
            }
        }
    }
}

/// Places evenly-spaced streamlines in `field`; `separatrices` (already
/// traced curves, each from its saddle) go in first, cut where the placement
/// rule says (`admit_separatrix`).
pub fn place(field: &dyn VectorField, params: &PlacementParams, separatrices: &[Vec<DVec2>]) -> Vec<PlacedLine> {
    place_with_seeds(field, params, separatrices, &[])
}

/// [`place`], with the lines through the user's `seeds` placed after the
/// separatrices and before the fill, in order: a seed within d_test of a
/// line already placed is on that line and adds none; each seeded line
/// stops at d_test from the others, as any line does, and seeds the fill.
pub fn place_with_seeds(
    field: &dyn VectorField,
    params: &PlacementParams,
    separatrices: &[Vec<DVec2>],
    seeds: &[DVec2],
) -> Vec<PlacedLine> {
    let domain = field.domain();
    let index = SegmentIndex::periodic(domain, params.d_sep, field.periodic(), INDEX_MARGIN * params.d_sep);
    let mut placer = Placer { field, p: *params, index, lines: Vec::new() };
    let mut queue = VecDeque::new();
    for sep in separatrices {
        if sep.len() < 2 {
            continue;
        }
        let id = placer.lines.len() as u32;
        let (kept, stop) = placer.admit_separatrix(id, sep);
        placer.lines.push(PlacedLine {
            points: kept,
            separatrix: true,
            closed: false,
            stops: [Stop::CriticalPoint, stop],
            reversed: false,
        });
        queue.push_back(id as usize);
    }
    for &seed in seeds {
        let seed = domain.wrap(seed, field.periodic());
        if domain.contains(seed)
            && placer.seed_ok(seed, params.d_test)
            && let Some(new) = placer.trace_line(seed, None, 0.0, false)
        {
            queue.push_back(new);
        }
    }
    if placer.lines.is_empty() {
        // First seed: the domain centre, else the first usable point of a coarse grid.
        let c = (domain.min() + domain.max()) * 0.5;
        let mut candidates = vec![c];
        for j in 1..16 {
            for i in 1..16 {
                candidates.push(
                    domain.min() + DVec2::new(domain.width() * i as f64 / 16.0, domain.height() * j as f64 / 16.0),
                );
            }
        }
        for seed in candidates {
            if placer.seed_ok(seed, 0.0)
                && let Some(id) = placer.trace_line(seed, placer.trim(), params.min_length, false)
            {
                queue.push_back(id);
                break;
            }
        }
    }
    placer.run_queue(&mut queue);

    if params.gap_fill > 0.0 {
        placer.fill_gaps(&mut queue);
    }
    placer.lines
}

/// Evenness of a set of lines: the distance from each point of a probe grid
/// (spacing `spacing`, cell centres) to the nearest line, as (mean, std, max).
pub fn gap_stats(
    domain: &crate::field::Domain,
    lines: &[Vec<DVec2>],
    spacing: f64,
    skip: impl Fn(DVec2) -> bool,
) -> (f64, f64, f64) {
    gap_stats_in(domain, [false, false], lines, spacing, skip)
}

/// [`gap_stats`] over a domain that is one period along the `periodic`
/// axes: distances are taken across those borders.
pub fn gap_stats_in(
    domain: &crate::field::Domain,
    periodic: [bool; 2],
    lines: &[Vec<DVec2>],
    spacing: f64,
    skip: impl Fn(DVec2) -> bool,
) -> (f64, f64, f64) {
    let cell = spacing.max(domain.width() / 1024.0) * 4.0;
    let mut index = SegmentIndex::periodic(*domain, cell, periodic, 0.5 * domain.width().max(domain.height()));
    for (li, l) in lines.iter().enumerate() {
        for w in l.windows(2) {
            index.insert(Segment { a: w[0], b: w[1], line: li as u32, s: 0.0 });
        }
    }
    let nx = (domain.width() / spacing).floor() as usize;
    let ny = (domain.height() / spacing).floor() as usize;
    let (mut n, mut sum, mut sum2, mut max) = (0usize, 0.0, 0.0, 0.0f64);
    for j in 0..ny {
        for i in 0..nx {
            let q = domain.min() + DVec2::new((i as f64 + 0.5) * spacing, (j as f64 + 0.5) * spacing);
            if skip(q) {
                continue;
            }
            let d = index.nearest(q).unwrap_or(f64::INFINITY);
            n += 1;
            sum += d;
            sum2 += d * d;
            max = max.max(d);
        }
    }
    let mean = sum / n.max(1) as f64;
    (mean, (sum2 / n.max(1) as f64 - mean * mean).max(0.0).sqrt(), max)
}
