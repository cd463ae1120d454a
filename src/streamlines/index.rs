//! A uniform bucket grid over the domain holding streamline segments, for the
//! fixed-radius distance queries of evenly-spaced placement ("is any line
//! closer than d_test / d_sep to this point?").
//!
//! Written by hand rather than using a kd-tree crate (kiddo was the
//! candidate): every query has the same radius scale (d_sep), so buckets of
//! that size answer each in O(1) cells; segments are stored (not points), so
//! distances are exact rather than off by up to half an RK4 step; segments of
//! a rejected line are dropped without rebuilding; and kiddo's float trees
//! fail when more items than a bucket share one coordinate, which straight
//! streamlines (all points at one y) produce.
//!
//! Over a periodic domain ([`SegmentIndex::periodic`]) distances are taken
//! across the periodic borders: each segment is filed moved by whole
//! periods into the domain, with copies a period away wherever they come
//! within the index's margin of the domain; a query point is moved into the
//! domain the same way, and what a query hands back (the segments its
//! filter sees, the nearest point) is moved back into the caller's frame.
//! Queries must then keep their radius within the margin.

use glam::DVec2;

use crate::field::Domain;

/// One stored segment: endpoints, owning line, and the arclength of `a`
/// along that line (for the self-distance test of the line being traced).
#[derive(Clone, Copy, Debug)]
pub struct Segment {
    pub a: DVec2,
    pub b: DVec2,
    pub line: u32,
    pub s: f64,
}

/// `s` moved by `shift` back into a caller's frame (from the domain's).
#[inline]
fn moved(s: &Segment, shift: DVec2) -> std::borrow::Cow<'_, Segment> {
    if shift == DVec2::ZERO {
        std::borrow::Cow::Borrowed(s)
    } else {
        std::borrow::Cow::Owned(Segment { a: s.a - shift, b: s.b - shift, ..*s })
    }
}

/// The point of segment `a`–`b` nearest `p`.
pub fn closest_point(p: DVec2, a: DVec2, b: DVec2) -> DVec2 {
    let d = b - a;
    let l2 = d.length_squared();
    let t = if l2 > 0.0 { ((p - a).dot(d) / l2).clamp(0.0, 1.0) } else { 0.0 };
    a + d * t
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    (closest_point(p, a, b) - p).length()
}

pub struct SegmentIndex {
    origin: DVec2,
    /// The domain and its periods (0 along an axis that is not periodic).
    domain: Domain,
    periodic: [bool; 2],
    periods: DVec2,
    /// Copies of segments are filed within this distance outside the domain.
    margin: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
    segments: Vec<Segment>,
}

impl SegmentIndex {
    /// An empty index over `domain` with buckets of about `cell` (at most
    /// 2048² buckets).
    pub fn new(domain: Domain, cell: f64) -> SegmentIndex {
        let cell = cell.max(domain.width().max(domain.height()) / 2048.0);
        let nx = ((domain.width() / cell).ceil() as usize).max(1);
        let ny = ((domain.height() / cell).ceil() as usize).max(1);
        SegmentIndex {
            origin: domain.min(),
            domain,
            periodic: [false, false],
            periods: DVec2::ZERO,
            margin: 0.0,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
            segments: Vec::new(),
        }
    }

    /// [`Self::new`] over a domain that is one period along the `periodic`
    /// axes: queries of radius up to `margin` see across those borders.
    pub fn periodic(domain: Domain, cell: f64, periodic: [bool; 2], margin: f64) -> SegmentIndex {
        let mut index = SegmentIndex::new(domain, cell);
        if crate::field::is_periodic(&periodic) {
            index.periodic = periodic;
            index.periods = domain.periods(periodic);
            index.margin = margin;
        }
        index
    }

    fn is_periodic(&self) -> bool {
        self.periods != DVec2::ZERO
    }

    /// `p` in the domain's frame, and what was added to move it there.
    #[inline]
    fn frame(&self, p: DVec2) -> (DVec2, DVec2) {
        if !self.is_periodic() {
            return (p, DVec2::ZERO);
        }
        let q = self.domain.wrap(p, self.periodic);
        (q, q - p)
    }

    fn cell_of(&self, p: DVec2) -> (isize, isize) {
        let q = (p - self.origin) / self.cell;
        // Truncation, not floor: the two differ only below 0, which `clamp`
        // maps to cell 0 either way (and floor is a libm call here).
        (q.x as isize, q.y as isize)
    }

    fn clamp(&self, (i, j): (isize, isize)) -> (usize, usize) {
        (i.clamp(0, self.nx as isize - 1) as usize, j.clamp(0, self.ny as isize - 1) as usize)
    }

    /// The bucket ranges (columns, rows) a segment is filed under.
    fn buckets(&self, seg: &Segment) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (i0, j0) = self.clamp(self.cell_of(seg.a.min(seg.b)));
        let (i1, j1) = self.clamp(self.cell_of(seg.a.max(seg.b)));
        (i0..i1 + 1, j0..j1 + 1)
    }

    /// Adds a segment (and, over a periodic domain, its copies a period
    /// away that come within the margin); returns its id.
    pub fn insert(&mut self, seg: Segment) -> u32 {
        if !self.is_periodic() {
            return self.file(seg);
        }
        let (_, shift) = self.frame(seg.a);
        let at = |seg: &Segment, d: DVec2| Segment { a: seg.a + d, b: seg.b + d, ..*seg };
        let seg = at(&seg, shift);
        let id = self.file(seg);
        let (lo, hi) = (self.domain.min() - self.margin, self.domain.max() + self.margin);
        let reach = |p: f64, len: f64| if p > 0.0 { ((self.margin + len) / p).ceil() as i64 + 1 } else { 0 };
        let extent = (seg.b - seg.a).abs();
        let (kx, ky) = (reach(self.periods.x, extent.x), reach(self.periods.y, extent.y));
        for j in -ky..=ky {
            for i in -kx..=kx {
                if i == 0 && j == 0 {
                    continue;
                }
                let copy = at(&seg, DVec2::new(i as f64 * self.periods.x, j as f64 * self.periods.y));
                if copy.a.max(copy.b).cmpge(lo).all() && copy.a.min(copy.b).cmple(hi).all() {
                    self.file(copy);
                }
            }
        }
        id
    }

    /// Files one segment in its buckets; returns its id.
    fn file(&mut self, seg: Segment) -> u32 {
        let id = self.segments.len() as u32;
        let (cols, rows) = self.buckets(&seg);
        for j in rows {
            for i in cols.clone() {
                self.cells[j * self.nx + i].push(id);
            }
        }
        self.segments.push(seg);
        id
    }

    /// Drops the segments of `line` inserted last (a rejected line, or one
    /// re-inserted after a cut): the run of `line`'s segments at the end.
    /// Ids rise within a bucket, so each is its buckets' last entry: taking
    /// them out is exact and costs only their own buckets (marking them dead
    /// had every query skip them, and a scan over all segments per rejected
    /// line).
    pub fn pop_line(&mut self, line: u32) {
        while let Some(seg) = self.segments.last().filter(|s| s.line == line).copied() {
            let id = (self.segments.len() - 1) as u32;
            let (cols, rows) = self.buckets(&seg);
            for j in rows {
                for i in cols.clone() {
                    let bucket = &mut self.cells[j * self.nx + i];
                    debug_assert_eq!(bucket.last(), Some(&id));
                    bucket.pop();
                }
            }
            self.segments.pop();
        }
    }

    /// The smallest distance from `p` to a live segment accepted by `keep`,
    /// if one is closer than `r`.
    pub fn nearest_within(&self, p: DVec2, r: f64, keep: impl FnMut(&Segment) -> bool) -> Option<f64> {
        self.nearest_point_within(p, r, keep).map(|(d, _)| d)
    }

    /// [`Self::nearest_within`], with the nearest point itself.
    pub fn nearest_point_within(
        &self,
        p: DVec2,
        r: f64,
        mut keep: impl FnMut(&Segment) -> bool,
    ) -> Option<(f64, DVec2)> {
        let (p, shift) = self.frame(p);
        let (i0, j0) = self.clamp(self.cell_of(p - DVec2::splat(r)));
        let (i1, j1) = self.clamp(self.cell_of(p + DVec2::splat(r)));
        let mut best = r;
        let mut found = None;
        for j in j0..=j1 {
            for i in i0..=i1 {
                for &id in &self.cells[j * self.nx + i] {
                    let s = &self.segments[id as usize];
                    let d = point_segment_distance(p, s.a, s.b);
                    if d < best && keep(&moved(s, shift)) {
                        best = d;
                        found = Some(s);
                    }
                }
            }
        }
        found.map(|s| (best, closest_point(p, s.a, s.b) - shift))
    }

    /// Whether any live segment accepted by `keep` is closer than `r` to `p`
    /// (stops at the first one: the placement's hot test). Its bucket loop
    /// repeats `nearest_within`'s on purpose: a shared iterator (flat_map
    /// over buckets) measured 27% more instructions for a whole placement.
    pub fn any_within(&self, p: DVec2, r: f64, mut keep: impl FnMut(&Segment) -> bool) -> bool {
        let (p, shift) = self.frame(p);
        let (i0, j0) = self.clamp(self.cell_of(p - DVec2::splat(r)));
        let (i1, j1) = self.clamp(self.cell_of(p + DVec2::splat(r)));
        let r2 = r * r;
        for j in j0..=j1 {
            for i in i0..=i1 {
                for &id in &self.cells[j * self.nx + i] {
                    let s = &self.segments[id as usize];
                    let d = s.b - s.a;
                    let l2 = d.length_squared();
                    let t = if l2 > 0.0 { ((p - s.a).dot(d) / l2).clamp(0.0, 1.0) } else { 0.0 };
                    if (s.a + d * t - p).length_squared() < r2 && keep(&moved(s, shift)) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Distance from `p` to the nearest live segment, searching outwards ring
    /// by ring (unbounded; `None` if the index is empty).
    pub fn nearest(&self, p: DVec2) -> Option<f64> {
        self.nearest_point(p).map(|(d, _)| d)
    }

    /// [`Self::nearest`], with the nearest point itself.
    /// The nearest live segment point closer than `cap` to `p` (outwards
    /// ring by ring; `None` if there is none that close): bounded work
    /// however far the lines are.
    pub fn nearest_point_capped(&self, p: DVec2, cap: f64) -> Option<(f64, DVec2)> {
        let mut r = self.cell.min(cap);
        loop {
            if let Some(found) = self.nearest_point_within(p, r, |_| true) {
                return Some(found);
            }
            if r >= cap {
                return None;
            }
            r = (r * 2.0).min(cap);
        }
    }

    pub fn nearest_point(&self, p: DVec2) -> Option<(f64, DVec2)> {
        let mut r = self.cell;
        let max = self.cell * (self.nx.max(self.ny) as f64 + 2.0) * 1.5;
        while r <= max * 2.0 {
            if let Some(found) = self.nearest_point_within(p, r, |_| true) {
                return Some(found);
            }
            r *= 2.0;
        }
        None
    }

    pub fn len(&self) -> usize {
        self.segments.len()
    }

    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force_on_random_segments() {
        let dom = Domain::new(-1.0, -2.0, 3.0, 1.0);
        let mut idx = SegmentIndex::new(dom, 0.05);
        let mut segs = Vec::new();
        let rnd = |i: u32, k: u32| crate::rng::rand4(9, i, k, 0);
        for i in 0..3000u32 {
            let r = rnd(i, 0);
            let a = DVec2::new(-1.0 + 4.0 * r[0] as f64, -2.0 + 3.0 * r[1] as f64);
            let b = a + DVec2::new(r[2] as f64 - 0.5, r[3] as f64 - 0.5) * 0.02;
            let seg = Segment { a, b, line: i % 50, s: 0.0 };
            if seg.line != 7 {
                idx.insert(seg);
                segs.push(seg);
            }
        }
        // Straight lines with identical coordinates too (what breaks kd-trees).
        for k in 0..400 {
            let a = DVec2::new(-1.0 + k as f64 * 0.01, 0.25);
            let seg = Segment { a, b: a + DVec2::X * 0.01, line: 99, s: k as f64 * 0.01 };
            idx.insert(seg);
            segs.push(seg);
        }
        // A rejected line: inserted last, then taken out again (popping
        // another line takes nothing: its segments are not at the end).
        let mut len = idx.len();
        for i in 0..200u32 {
            let r = rnd(i, 2);
            let a = DVec2::new(-1.0 + 4.0 * r[0] as f64, -2.0 + 3.0 * r[1] as f64);
            let b = a + DVec2::new(r[2] as f64 - 0.5, r[3] as f64 - 0.5) * 0.3;
            idx.insert(Segment { a, b, line: 7, s: 0.0 });
        }
        idx.pop_line(8);
        assert_eq!(idx.len(), len + 200, "only a trailing run is taken");
        idx.pop_line(7);
        assert_eq!(idx.len(), len);
        // The index still takes segments after it.
        let late = Segment { a: DVec2::new(0.5, -0.5), b: DVec2::new(0.6, -0.5), line: 60, s: 0.0 };
        idx.insert(late);
        segs.push(late);
        len += 1;
        assert_eq!(idx.len(), len);
        for q in 0..2000u32 {
            let r = rnd(q, 1);
            let p = DVec2::new(-1.2 + 4.4 * r[0] as f64, -2.2 + 3.4 * r[1] as f64);
            let radius = 0.01 + 0.1 * r[2] as f64;
            let brute = segs
                .iter()
                .filter(|s| s.line != 7 && s.line != 3)
                .map(|s| point_segment_distance(p, s.a, s.b))
                .fold(f64::INFINITY, f64::min);
            let got = idx.nearest_within(p, radius, |s| s.line != 3);
            assert_eq!(idx.any_within(p, radius, |s| s.line != 3), got.is_some(), "{p}");
            match got {
                Some(d) => assert!((d - brute).abs() < 1e-12, "{p}: {d} vs {brute}"),
                None => assert!(brute >= radius, "{p}: missed {brute} < {radius}"),
            }
            let all = segs
                .iter()
                .filter(|s| s.line != 7)
                .map(|s| point_segment_distance(p, s.a, s.b))
                .fold(f64::INFINITY, f64::min);
            assert!((idx.nearest(p).unwrap() - all).abs() < 1e-12);
        }
    }

    #[test]
    fn periodic_queries_see_across_the_borders() {
        // Periodic along x only: distances are to the nearest copy a period over.
        let dom = Domain::new(0.0, 0.0, 2.0, 1.0);
        let mut idx = SegmentIndex::periodic(dom, 0.05, [true, false], 0.3);
        let rnd = |i: u32, k: u32| crate::rng::rand4(11, i, k, 0);
        let mut segs = Vec::new();
        for i in 0..500u32 {
            let r = rnd(i, 0);
            // Unwrapped: anywhere in three periods.
            let a = DVec2::new(-2.0 + 6.0 * r[0] as f64, r[1] as f64);
            let b = a + DVec2::new(r[2] as f64 - 0.5, r[3] as f64 - 0.5) * 0.05;
            let seg = Segment { a, b, line: i, s: 0.0 };
            idx.insert(seg);
            segs.push(seg);
        }
        for q in 0..1000u32 {
            let r = rnd(q, 1);
            let p = DVec2::new(-2.0 + 6.0 * r[0] as f64, r[1] as f64);
            let radius = 0.01 + 0.29 * r[2] as f64;
            let brute = segs
                .iter()
                .flat_map(|s| (-4..=4).map(move |k| point_segment_distance(p + DVec2::X * (2.0 * k as f64), s.a, s.b)))
                .fold(f64::INFINITY, f64::min);
            let got = idx.nearest_point_within(p, radius, |_| true);
            assert_eq!(idx.any_within(p, radius, |_| true), got.is_some(), "{p}");
            match got {
                Some((d, near)) => {
                    assert!((d - brute).abs() < 1e-12, "{p}: {d} vs {brute}");
                    // The point comes back in the caller's frame.
                    assert!(((near - p).length() - d).abs() < 1e-9, "{p}: {near}");
                }
                None => assert!(brute >= radius, "{p}: missed {brute} < {radius}"),
            }
        }
    }

    #[test]
    fn segment_distance() {
        let (a, b) = (DVec2::ZERO, DVec2::new(2.0, 0.0));
        assert_eq!(point_segment_distance(DVec2::new(1.0, 1.0), a, b), 1.0);
        assert_eq!(point_segment_distance(DVec2::new(3.0, 0.0), a, b), 1.0);
        assert_eq!(point_segment_distance(DVec2::new(-3.0, 4.0), a, b), 5.0);
        assert_eq!(point_segment_distance(DVec2::new(1.0, 1.0), a, a), 2f64.sqrt());
    }
}
