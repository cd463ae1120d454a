//! Brute-force reference queries in f64, and BVH traversals that must agree
//! with them exactly (see the module doc of `reference`).
//!
//! Segments fade linearly between their ends: a segment exists at walk height
//! h where f(t) = fade_a + (fade_b − fade_a)·t > h, t ∈ [0, 1]. Distance
//! queries measure to the closure of that part. Every query breaks ties by
//! the lowest primitive index, so brute force and traversal order agree bit
//! for bit: a candidate replaces the best only if it is strictly closer, or
//! equally close with a lower index, and nodes are pruned only when strictly
//! farther than the best.
//!
//! Ray/triangle intersection is the watertight test of Woop, Benthin & Wald,
//! "Watertight Ray/Triangle Intersection" (JCGT 2(1), 2013), in f64 (so the
//! paper's double-precision fallback for zero edge functions is moot). No
//! back-face culling; hits count for tmin ≤ t ≤ tmax, as Vulkan's ray
//! queries do.

use crate::bvh::{Bvh, BvhNode, MAX_DEPTH};
use crate::gpu::shared::Segment;

/// The parameter interval [t0, t1] ⊂ [0, 1] of `seg` that exists at walk
/// height `h` (the closure of {t : f(t) > h}), or `None` where nothing does.
/// Constant fade: all or nothing. NaN or infinite fades or `h` give `None`.
pub fn closed_part(seg: &Segment, h: f32) -> Option<(f64, f64)> {
    let (fa, fb, h) = (seg.fade_a as f64, seg.fade_b as f64, h as f64);
    if !(fa.is_finite() && fb.is_finite() && h.is_finite()) {
        return None;
    }
    if fa == fb {
        return (fa > h).then_some((0.0, 1.0));
    }
    // f(t*) = h; f rises or falls through it.
    let ts = (h - fa) / (fb - fa);
    if fb > fa { (ts < 1.0).then(|| (ts.max(0.0), 1.0)) } else { (ts > 0.0).then(|| (0.0, ts.min(1.0))) }
}

/// Distance from `p` to the closed part of `seg` at height `h`, and whether
/// `p` is on the left of a → b (cross(b − a, p − a) > 0); `None` where
/// nothing is closed. A zero-length segment is the point a (never "left").
pub fn segment_distance(seg: &Segment, p: [f64; 2], h: f32) -> Option<(f64, bool)> {
    let (t0, t1) = closed_part(seg, h)?;
    let (ax, ay) = (seg.ax as f64, seg.ay as f64);
    let (dx, dy) = (seg.bx as f64 - ax, seg.by as f64 - ay);
    let (px, py) = (p[0] - ax, p[1] - ay);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 { ((px * dx + py * dy) / l2).clamp(t0, t1) } else { t0 };
    // a + d·t stays inside the segment's box (d is exact for f32 ends), so a
    // node box distance never exceeds this: pruning is exact.
    let (ex, ey) = (p[0] - (ax + dx * t), p[1] - (ay + dy * t));
    Some(((ex * ex + ey * ey).sqrt(), dx * py - dy * px > 0.0))
}

/// The nearest closed segment point: its distance, the segment's index, and
/// the side of the query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NearestHit {
    pub distance: f64,
    pub segment: u32,
    /// The query point lies left of a → b (cross((b − a), (p − a)) > 0).
    pub left: bool,
}

/// The best candidate so far; starts at the cap, which must be beaten
/// strictly.
struct Best {
    d: f64,
    hit: Option<NearestHit>,
    /// Segments tested, for the tests' check that traversal prunes.
    tested: usize,
}

impl Best {
    fn new(cap: Option<f64>) -> Best {
        Best { d: cap.unwrap_or(f64::INFINITY), hit: None, tested: 0 }
    }

    fn offer(&mut self, segs: &[Segment], i: u32, p: [f64; 2], h: f32) {
        self.tested += 1;
        let Some((d, left)) = segment_distance(&segs[i as usize], p, h) else { return };
        let better = match self.hit {
            None => d < self.d,
            Some(b) => d < b.distance || (d == b.distance && i < b.segment),
        };
        if better {
            self.d = d;
            self.hit = Some(NearestHit { distance: d, segment: i, left });
        }
    }
}

/// The nearest point on the closed part (at height `h`) of any segment, by
/// brute force. With `cap = Some(R)` only points closer than R count
/// (`None` when nothing is). Ties: the lowest segment index.
pub fn nearest_segment(segs: &[Segment], p: [f64; 2], h: f32, cap: Option<f64>) -> Option<NearestHit> {
    let mut best = Best::new(cap);
    for i in 0..segs.len() as u32 {
        best.offer(segs, i, p, h);
    }
    best.hit
}

/// `p` and its mirror images across the borders of `domain` (xmin, ymin,
/// xmax, ymax): x ∈ {p.x, 2·xmin − p.x, 2·xmax − p.x} crossed with the same
/// for y, x-major, `p` itself first; the four with both coordinates
/// reflected are the corner images.
pub fn mirror_images(p: [f64; 2], domain: [f64; 4]) -> [[f64; 2]; 9] {
    let xs = [p[0], 2.0 * domain[0] - p[0], 2.0 * domain[2] - p[0]];
    let ys = [p[1], 2.0 * domain[1] - p[1], 2.0 * domain[3] - p[1]];
    std::array::from_fn(|k| [xs[k / 3], ys[k % 3]])
}

/// Distance to the boundary mirrored across the four image borders (Neumann
/// borders for Walk-on-Spheres): the minimum of [`nearest_segment`] over `p`
/// and its 8 [`mirror_images`]. Reflecting `p` is the same as reflecting the
/// boundary, since a reflection is an isometry: dist(p', S) = dist(p, S').
/// The hit names the original segment and the side as seen from the
/// reflected point (the mirrored segment runs the other way, so its side
/// seen from `p` is the opposite for a single reflection). Ties: lowest
/// segment index, then the first image in `mirror_images` order.
///
/// Only one layer of images is included, which is exact for `p` within one
/// domain width/height outside the domain. For `p` inside the domain and
/// segments inside it, no image is closer than `p` itself, so this equals
/// [`nearest_segment`] there; the images matter for points that a walk step
/// carried across a border.
pub fn nearest_segment_mirrored(
    segs: &[Segment],
    p: [f64; 2],
    h: f32,
    cap: Option<f64>,
    domain: [f64; 4],
) -> Option<NearestHit> {
    let mut best = Best::new(cap);
    for q in mirror_images(p, domain) {
        for i in 0..segs.len() as u32 {
            best.offer(segs, i, q, h);
        }
    }
    best.hit
}

/// Whether a subtree at box distance (or entry t) `d` may hold a candidate
/// that beats `bound`: only strictly farther ones are pruned, since equal
/// ones may win the lowest-index tie; NaN is never pruned.
fn may_hold(d: f64, bound: f64) -> bool {
    d.partial_cmp(&bound) != Some(std::cmp::Ordering::Greater)
}

/// Distance from `p` to a node's box (x, y only), 0 inside.
fn box_distance(n: &BvhNode, p: [f64; 2]) -> f64 {
    let dx = (n.lo_x as f64 - p[0]).max(p[0] - n.hi_x as f64).max(0.0);
    let dy = (n.lo_y as f64 - p[1]).max(p[1] - n.hi_y as f64).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// The compute shader's nearest-segment traversal: a fixed stack of
/// (node, box distance), the nearer child first, subtrees pruned when their
/// box is strictly farther than the best so far (which starts at the cap).
fn traverse_nearest(bvh: &Bvh, segs: &[Segment], p: [f64; 2], h: f32, best: &mut Best) {
    if bvh.nodes.is_empty() || box_distance(&bvh.nodes[0], p) > best.d {
        return;
    }
    let mut stack = [(0u32, 0.0f64); MAX_DEPTH];
    let mut sp = 0;
    let mut node = 0usize;
    loop {
        let n = &bvh.nodes[node];
        let mut next = None;
        if n.count > 0 {
            for &i in &bvh.prim_index[n.first as usize..(n.first + n.count) as usize] {
                best.offer(segs, i, p, h);
            }
        } else {
            let (a, b) = (node + 1, n.first as usize);
            let (da, db) = (box_distance(&bvh.nodes[a], p), box_distance(&bvh.nodes[b], p));
            let ((near, dn), (far, df)) = if db < da { ((b, db), (a, da)) } else { ((a, da), (b, db)) };
            if may_hold(df, best.d) {
                stack[sp] = (far as u32, df);
                sp += 1;
            }
            if may_hold(dn, best.d) {
                next = Some(near);
            }
        }
        // Pop, skipping subtrees that the best found meanwhile rules out.
        while next.is_none() {
            if sp == 0 {
                return;
            }
            sp -= 1;
            let (n, d) = stack[sp];
            if may_hold(d, best.d) {
                next = Some(n as usize);
            }
        }
        node = next.unwrap_or_default();
    }
}

/// [`nearest_segment`] through `bvh` (built over [`crate::bvh::segment_boxes`]
/// of `segs`, any `inflate` ≥ 0). Same answer, bit for bit.
pub fn bvh_nearest_segment(bvh: &Bvh, segs: &[Segment], p: [f64; 2], h: f32, cap: Option<f64>) -> Option<NearestHit> {
    let mut best = Best::new(cap);
    traverse_nearest(bvh, segs, p, h, &mut best);
    best.hit
}

/// [`nearest_segment_mirrored`] through `bvh`: one traversal per image, each
/// pruned by the best of the earlier ones. Same answer, bit for bit.
pub fn bvh_nearest_segment_mirrored(
    bvh: &Bvh,
    segs: &[Segment],
    p: [f64; 2],
    h: f32,
    cap: Option<f64>,
    domain: [f64; 4],
) -> Option<NearestHit> {
    let mut best = Best::new(cap);
    for q in mirror_images(p, domain) {
        traverse_nearest(bvh, segs, q, h, &mut best);
    }
    best.hit
}

/// A ray/triangle hit: ray parameter `t`, triangle index, and barycentrics
/// `u`, `v` of the triangle's second and third vertex (Vulkan's
/// convention: the point is (1 − u − v)·v0 + u·v1 + v·v2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f64,
    pub prim: u32,
    pub u: f64,
    pub v: f64,
}

/// The watertight ray/triangle test (Woop et al. 2013, fig. 4), without
/// culling and without a t range: `(t, u, v)` of the hit, or `None`.
pub fn intersect_triangle(tri: [[f64; 3]; 3], org: [f64; 3], dir: [f64; 3]) -> Option<(f64, f64, f64)> {
    // The dominant axis becomes z; swapping x and y keeps the winding.
    let mut kz = 0;
    for k in 1..3 {
        if dir[k].abs() > dir[kz].abs() {
            kz = k;
        }
    }
    let mut kx = (kz + 1) % 3;
    let mut ky = (kx + 1) % 3;
    if dir[kz] < 0.0 {
        std::mem::swap(&mut kx, &mut ky);
    }
    // Shear so the ray is the +z axis through the origin.
    let (sx, sy, sz) = (dir[kx] / dir[kz], dir[ky] / dir[kz], 1.0 / dir[kz]);
    let rel: [[f64; 3]; 3] = tri.map(|v| std::array::from_fn(|k| v[k] - org[k]));
    let sheared = rel.map(|a| [a[kx] - sx * a[kz], a[ky] - sy * a[kz]]);
    let [[ax, ay], [bx, by], [cx, cy]] = sheared;
    // Scaled barycentrics: the 2D edge functions.
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let t = (u * sz * rel[0][kz] + v * sz * rel[1][kz] + w * sz * rel[2][kz]) / det;
    // NaN (a zero or NaN direction) fails every later range test.
    Some((t, v / det, w / det))
}

fn triangle(verts: &[[f32; 4]], i: u32) -> [[f64; 3]; 3] {
    let i = 3 * i as usize;
    std::array::from_fn(|k| {
        let v = verts[i + k];
        [v[0] as f64, v[1] as f64, v[2] as f64]
    })
}

/// The triangle's hit within [tmin, tmax], if any.
fn hit_in_range(verts: &[[f32; 4]], i: u32, org: [f64; 3], dir: [f64; 3], tmin: f64, tmax: f64) -> Option<TriHit> {
    let (t, u, v) = intersect_triangle(triangle(verts, i), org, dir)?;
    (t >= tmin && t <= tmax).then_some(TriHit { t, prim: i, u, v })
}

fn closer(a: &TriHit, b: Option<&TriHit>) -> bool {
    b.is_none_or(|b| a.t < b.t || (a.t == b.t && a.prim < b.prim))
}

/// The closest hit with tmin ≤ t ≤ tmax among triangles `verts[3i .. 3i + 3]`
/// (xyz; w ignored; a trailing incomplete triangle ignored), by brute force.
/// Ties: the lowest triangle index.
pub fn closest_hit(verts: &[[f32; 4]], origin: [f64; 3], dir: [f64; 3], tmin: f64, tmax: f64) -> Option<TriHit> {
    let mut best: Option<TriHit> = None;
    for i in 0..(verts.len() / 3) as u32 {
        if let Some(h) = hit_in_range(verts, i, origin, dir, tmin, tmax).filter(|h| closer(h, best.as_ref())) {
            best = Some(h);
        }
    }
    best
}

/// Whether any triangle is hit with tmin ≤ t ≤ tmax (shadow rays).
pub fn any_hit(verts: &[[f32; 4]], origin: [f64; 3], dir: [f64; 3], tmin: f64, tmax: f64) -> bool {
    (0..(verts.len() / 3) as u32).any(|i| hit_in_range(verts, i, origin, dir, tmin, tmax).is_some())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{self, DEFAULT_MAX_LEAF};

    fn rnd(seed: u32, i: u32, k: u32) -> [f32; 4] {
        crate::rng::rand4(seed, i, k, 0)
    }

    fn seg(a: [f32; 2], b: [f32; 2], fade: [f32; 2]) -> Segment {
        Segment { ax: a[0], ay: a[1], bx: b[0], by: b[1], fade_a: fade[0], fade_b: fade[1], ..Default::default() }
    }

    /// Equal up to the f32 rounding of the inputs.
    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn closed_part_follows_the_fade() {
        let s = |fa, fb| seg([0.0; 2], [1.0, 0.0], [fa, fb]);
        assert_eq!(closed_part(&s(0.0, 1.0), 0.25), Some((0.25, 1.0)));
        assert_eq!(closed_part(&s(1.0, 0.0), 0.25), Some((0.0, 0.75)));
        assert_eq!(closed_part(&s(0.5, 1.0), 0.0), Some((0.0, 1.0)));
        assert_eq!(closed_part(&s(0.5, 1.0), 0.5), Some((0.0, 1.0)));
        assert_eq!(closed_part(&s(0.0, 0.5), 0.5), None, "f > h is strict");
        assert_eq!(closed_part(&s(0.2, 0.4), 0.9), None);
        assert_eq!(closed_part(&s(0.5, 0.5), 0.4), Some((0.0, 1.0)));
        assert_eq!(closed_part(&s(0.5, 0.5), 0.5), None);
        assert_eq!(closed_part(&s(f32::NAN, 1.0), 0.0), None);
        assert_eq!(closed_part(&s(0.0, 1.0), f32::NAN), None);
    }

    #[test]
    fn nearest_known_answers() {
        let segs = [
            seg([0.0, 0.0], [1.0, 0.0], [1.0, 1.0]),
            seg([0.0, 2.0], [1.0, 2.0], [0.0, 1.0]),
            seg([3.0, 3.0], [3.0, 3.0], [1.0, 1.0]),
        ];
        // Above segment 0 (left of a -> b), below it (right).
        let h = nearest_segment(&segs, [0.5, 0.75], 0.0, None).unwrap();
        assert_eq!(h, NearestHit { distance: 0.75, segment: 0, left: true });
        let h = nearest_segment(&segs, [0.5, -0.5], 0.0, None).unwrap();
        assert_eq!(h, NearestHit { distance: 0.5, segment: 0, left: false });
        // At h = 0.5 segment 1 exists for x > 0.5 only: from (0, 1.9) its
        // nearest point is (0.5, 2), closer than segment 0.
        let h = nearest_segment(&segs, [0.0, 1.9], 0.5, None).unwrap();
        assert_eq!((h.segment, h.left), (1, false));
        assert!(close(h.distance, (0.25f64 + 0.01).sqrt()));
        // Beyond the end: distance to the end point.
        let h = nearest_segment(&segs, [2.0, 0.0], 0.0, None).unwrap();
        assert_eq!((h.distance, h.segment), (1.0, 0));
        // The zero-length segment is a point.
        let h = nearest_segment(&segs, [3.0, 4.0], 0.0, None).unwrap();
        assert_eq!(h, NearestHit { distance: 1.0, segment: 2, left: false });
        // Caps: strictly closer than R, else None.
        assert_eq!(nearest_segment(&segs, [0.5, 0.75], 0.0, Some(0.75)), None);
        assert!(nearest_segment(&segs, [0.5, 0.75], 0.0, Some(0.76)).is_some());
        assert_eq!(nearest_segment(&segs, [0.5, 0.0], 0.0, Some(0.0)), None);
        // On the segment, and nothing existing.
        assert_eq!(nearest_segment(&segs, [0.5, 0.0], 0.0, None).unwrap().distance, 0.0);
        assert_eq!(nearest_segment(&segs, [0.5, 0.0], 1.0, None), None);
        assert_eq!(nearest_segment(&[], [0.5, 0.0], 0.0, None), None);
    }

    #[test]
    fn ties_pick_the_lowest_index() {
        let s = seg([0.0, 0.0], [1.0, 0.0], [1.0, 1.0]);
        let r = seg([1.0, 0.0], [0.0, 0.0], [1.0, 1.0]);
        let segs = [seg([5.0, 5.0], [6.0, 5.0], [1.0, 1.0]), r, s, s];
        let h = nearest_segment(&segs, [0.5, 1.0], 0.0, None).unwrap();
        assert_eq!(h, NearestHit { distance: 1.0, segment: 1, left: false });
        // Also through a tree whose leaves split the duplicates.
        let bvh = bvh::build(&bvh::segment_boxes(&segs, 0.0), 1);
        assert_eq!(bvh_nearest_segment(&bvh, &segs, [0.5, 1.0], 0.0, None), Some(h));
    }

    #[test]
    fn mirrored_known_answers() {
        let dom = [0.0, 0.0, 1.0, 1.0];
        let up = seg([0.9, 0.2], [0.9, 0.8], [1.0, 1.0]);
        // Beyond the right border: the reflection (0.8, 0.5) is nearer, and
        // sees the segment from its left.
        let p = [1.2, 0.5];
        let plain = nearest_segment(&[up], p, 0.0, None).unwrap();
        assert!(close(plain.distance, 0.3) && !plain.left);
        let m = nearest_segment_mirrored(&[up], p, 0.0, None, dom).unwrap();
        assert!(close(m.distance, 0.1) && m.left && m.segment == 0);
        // Past a corner, the corner image wins.
        let dot = seg([0.1, 0.1], [0.1, 0.1], [1.0, 1.0]);
        let m = nearest_segment_mirrored(&[dot], [-0.1, -0.1], 0.0, None, dom).unwrap();
        assert!(close(m.distance, 0.0));
        // Inside the domain nothing changes.
        let q = [0.5, 0.3];
        assert_eq!(nearest_segment_mirrored(&[up, dot], q, 0.0, None, dom), nearest_segment(&[up, dot], q, 0.0, None));
        // The cap applies to the images too.
        assert_eq!(nearest_segment_mirrored(&[up], p, 0.0, Some(0.09), dom), None);
        assert!(nearest_segment_mirrored(&[up], p, 0.0, Some(0.11), dom).is_some());
        assert_eq!(mirror_images([0.25, 0.5], dom)[5], [-0.25, 1.5]);
    }

    #[test]
    fn mirroring_the_point_is_mirroring_the_boundary() {
        let dom = [-1.0, 0.0, 2.0, 1.5];
        let segs = soup(300, 21, dom);
        // The boundary and its 8 mirror images (orientation reversed once
        // per reflection, so the side flips then).
        let mut mirrored = Vec::new();
        for k in 0..9 {
            let fx = |x: f32| [x, (2.0 * dom[0] - x as f64) as f32, (2.0 * dom[2] - x as f64) as f32][k / 3];
            let fy = |y: f32| [y, (2.0 * dom[1] - y as f64) as f32, (2.0 * dom[3] - y as f64) as f32][k % 3];
            mirrored.extend(segs.iter().map(|s| Segment {
                ax: fx(s.ax),
                ay: fy(s.ay),
                bx: fx(s.bx),
                by: fy(s.by),
                ..*s
            }));
        }
        for i in 0..400 {
            let r = rnd(22, i, 0);
            let p = [-2.0 + 5.0 * r[0] as f64, -0.7 + 2.9 * r[1] as f64];
            let h = r[2] * 0.8;
            let a = nearest_segment_mirrored(&segs, p, h, None, dom).unwrap();
            let b = nearest_segment(&mirrored, p, h, None).unwrap();
            assert!((a.distance - b.distance).abs() < 1e-6, "{p:?}: {a:?} vs {b:?}");
        }
    }

    /// A segment soup in `dom`: short random segments with random fades, and
    /// every 10 with a special one: zero-length, collinear on y = mid,
    /// duplicates, vertical on x = quarter, long ones, constant fades.
    fn soup(n: usize, seed: u32, dom: [f64; 4]) -> Vec<Segment> {
        let (w, hgt) = ((dom[2] - dom[0]) as f32, (dom[3] - dom[1]) as f32);
        let (x0, y0) = (dom[0] as f32, dom[1] as f32);
        let mut segs: Vec<Segment> = Vec::with_capacity(n);
        for i in 0..n as u32 {
            let (r, s) = (rnd(seed, i, 0), rnd(seed, i, 1));
            let a = [x0 + w * r[0], y0 + hgt * r[1]];
            let step = 0.05 * w;
            let mut g = match i % 10 {
                0 => seg(a, a, [0.0; 2]),
                1 => seg([a[0], y0 + 0.5 * hgt], [a[0] + step * s[0], y0 + 0.5 * hgt], [0.0; 2]),
                2 if i > 10 => segs[(i as usize * 7) % segs.len()],
                3 => seg([x0 + 0.25 * w, a[1]], [x0 + 0.25 * w, a[1] - step * s[1]], [0.0; 2]),
                4 => seg(a, [x0 + w * s[2], y0 + hgt * s[3]], [0.0; 2]),
                _ => seg(a, [a[0] + step * (s[0] - 0.5), a[1] + step * (s[1] - 0.5)], [0.0; 2]),
            };
            if i % 10 != 2 || i <= 10 {
                g.fade_a = r[2];
                g.fade_b = if i % 7 == 0 { r[2] } else { r[3] };
                g.line = i / 50;
            }
            segs.push(g);
        }
        segs
    }

    /// Query points: random ones in and around `dom`, segment ends, points on
    /// segments and on the collinear and vertical lines.
    fn queries(segs: &[Segment], n: u32, seed: u32, dom: [f64; 4]) -> Vec<[f64; 2]> {
        let (w, h) = (dom[2] - dom[0], dom[3] - dom[1]);
        (0..n)
            .map(|i| {
                let r = rnd(seed, i, 0).map(|x| x as f64);
                let s = segs.get(i as usize * 13 % segs.len().max(1)).copied().unwrap_or_default();
                match i % 6 {
                    0 => [s.ax as f64, s.ay as f64],
                    1 => [s.ax as f64 + r[0] * (s.bx - s.ax) as f64, s.ay as f64 + r[0] * (s.by - s.ay) as f64],
                    2 => [dom[0] + w * r[0], dom[1] + 0.5 * h],
                    3 => [dom[0] + 0.25 * w, dom[1] + h * r[1]],
                    _ => [dom[0] - 0.2 * w + 1.4 * w * r[0], dom[1] - 0.2 * h + 1.4 * h * r[1]],
                }
            })
            .collect()
    }

    fn cap_of(i: u32, seed: u32) -> Option<f64> {
        let r = rnd(seed, i, 5);
        match i % 4 {
            0 => None,
            1 => Some(0.0),
            _ => Some(0.1 * r[0] as f64),
        }
    }

    #[test]
    fn bvh_nearest_matches_brute_force() {
        let dom = [0.0, 0.0, 1.0, 1.0];
        for (n, seed, inflate, max_leaf) in [(1000, 1, 0.0, 4), (5000, 2, 0.01, 1), (20_000, 3, 0.0, 8)] {
            let segs = soup(n, seed, dom);
            let bvh = bvh::build(&bvh::segment_boxes(&segs, inflate), max_leaf);
            let (mut found, mut tested) = (0, 0);
            for (i, p) in queries(&segs, 600, seed + 100, dom).into_iter().enumerate() {
                let i = i as u32;
                let h = [0.0, 0.3, 0.7, rnd(seed, i, 6)[0]][i as usize % 4];
                let cap = cap_of(i, seed);
                let brute = nearest_segment(&segs, p, h, cap);
                let mut best = Best::new(cap);
                traverse_nearest(&bvh, &segs, p, h, &mut best);
                assert_eq!(best.hit, brute, "n {n} query {i} at {p:?} h {h}");
                assert_eq!(bvh_nearest_segment(&bvh, &segs, p, h, cap), brute);
                found += brute.is_some() as u32;
                tested += best.tested;
                // Above every fade nothing exists.
                assert_eq!(bvh_nearest_segment(&bvh, &segs, p, 1.0, None), None);
            }
            assert!(found > 200, "enough queries hit: {found}");
            // The traversal prunes: far fewer tests than brute force.
            let mean = tested as f64 / 600.0;
            assert!(mean < 0.05 * n as f64, "n {n}: {mean} segment tests per query");
        }
    }

    #[test]
    fn bvh_nearest_edge_cases() {
        let empty = bvh::build(&[], 4);
        assert!(empty.nodes.is_empty());
        assert_eq!(bvh_nearest_segment(&empty, &[], [0.5, 0.5], 0.0, None), None);
        assert_eq!(bvh_nearest_segment_mirrored(&empty, &[], [0.5, 0.5], 0.0, None, [0.0, 0.0, 1.0, 1.0]), None);
        // Only zero-length segments, many at one point; collinear overlaps.
        let dots: Vec<Segment> = (0..500)
            .map(|i| {
                let x = if i % 3 == 0 { 0.5 } else { (i % 17) as f32 * 0.05 };
                seg([x, 0.5], [x, 0.5], [1.0, 1.0])
            })
            .collect();
        let line: Vec<Segment> =
            (0..500).map(|i| seg([i as f32 * 0.002, 0.5], [i as f32 * 0.002 + 0.01, 0.5], [1.0, 0.0])).collect();
        for segs in [&dots, &line] {
            let bvh = bvh::build(&bvh::segment_boxes(segs, 0.0), 4);
            for i in 0..300 {
                let r = rnd(31, i, 0);
                let p = [r[0] as f64 * 1.2 - 0.1, if i % 2 == 0 { 0.5 } else { r[1] as f64 }];
                let h = r[2] * 0.9;
                assert_eq!(bvh_nearest_segment(&bvh, segs, p, h, None), nearest_segment(segs, p, h, None));
            }
            assert_eq!(bvh_nearest_segment(&bvh, segs, [0.5, 0.5], 1.0, None), None);
        }
        let h = bvh_nearest_segment(&bvh::build(&bvh::segment_boxes(&dots, 0.0), 4), &dots, [0.5, 0.5], 0.0, None);
        assert_eq!(h, Some(NearestHit { distance: 0.0, segment: 0, left: false }));
    }

    #[test]
    fn bvh_mirrored_matches_brute_force() {
        let dom = [0.0, 0.0, 2.0, 1.0];
        let segs = soup(3000, 41, dom);
        let bvh = bvh::build(&bvh::segment_boxes(&segs, 0.0), DEFAULT_MAX_LEAF);
        for (i, p) in queries(&segs, 300, 42, dom).into_iter().enumerate() {
            let i = i as u32;
            let h = rnd(43, i, 0)[0] * 0.9;
            let cap = cap_of(i, 43);
            let brute = nearest_segment_mirrored(&segs, p, h, cap, dom);
            assert_eq!(bvh_nearest_segment_mirrored(&bvh, &segs, p, h, cap, dom), brute, "query {i} at {p:?}");
        }
    }

    fn v4(p: [f32; 3]) -> [f32; 4] {
        [p[0], p[1], p[2], 1.0]
    }

    #[test]
    fn triangle_known_answers() {
        let t = [v4([0.0, 0.0, 0.0]), v4([1.0, 0.0, 0.0]), v4([0.0, 1.0, 0.0])];
        let h = closest_hit(&t, [0.25, 0.5, 1.0], [0.0, 0.0, -1.0], 0.0, f64::INFINITY).unwrap();
        assert_eq!(h, TriHit { t: 1.0, prim: 0, u: 0.25, v: 0.5 });
        // From below, reversed winding, a longer direction.
        let r = [t[0], t[2], t[1]];
        let h = closest_hit(&r, [0.25, 0.5, -1.0], [0.0, 0.0, 2.0], 0.0, f64::INFINITY).unwrap();
        assert_eq!(h, TriHit { t: 0.5, prim: 0, u: 0.5, v: 0.25 });
        // The range is inclusive at both ends.
        assert!(closest_hit(&t, [0.25, 0.5, 1.0], [0.0, 0.0, -1.0], 1.0, 1.0).is_some());
        assert!(closest_hit(&t, [0.25, 0.5, 1.0], [0.0, 0.0, -1.0], 0.0, 0.999).is_none());
        assert!(!any_hit(&t, [0.25, 0.5, 1.0], [0.0, 0.0, -1.0], 1.001, 5.0));
        // Misses, a parallel ray, a zero direction, a degenerate triangle.
        assert!(closest_hit(&t, [0.75, 0.5, 1.0], [0.0, 0.0, -1.0], 0.0, 9.0).is_none());
        assert!(closest_hit(&t, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.0, 9.0).is_none());
        assert!(closest_hit(&t, [0.25, 0.5, 1.0], [0.0; 3], 0.0, 9.0).is_none());
        let flat = [v4([0.0; 3]), v4([1.0, 1.0, 0.0]), v4([2.0, 2.0, 0.0])];
        assert!(closest_hit(&flat, [1.0, 1.0, 1.0], [0.0, 0.0, -1.0], 0.0, 9.0).is_none());
        // Two triangles on one plane: the lower index wins the tie.
        let two: Vec<[f32; 4]> = t.iter().chain(r.iter()).copied().collect();
        assert_eq!(closest_hit(&two, [0.25, 0.5, 1.0], [0.0, 0.0, -1.0], 0.0, 9.0).unwrap().prim, 0);
        assert_eq!(closest_hit(&[], [0.0; 3], [0.0, 0.0, 1.0], 0.0, 9.0), None);
    }

    #[test]
    fn watertight_across_shared_edges() {
        // A closed octahedron: every ray from inside hits, also those aimed
        // exactly at its vertices and along its edges.
        let c = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]];
        let (top, bottom) = ([0.0f32, 0.0, 1.0], [0.0f32, 0.0, -1.0]);
        let mut verts = Vec::new();
        for k in 0..4 {
            verts.extend([v4(c[k]), v4(c[(k + 1) % 4]), v4(top)]);
            verts.extend([v4(c[(k + 1) % 4]), v4(c[k]), v4(bottom)]);
        }
        let org = [0.1, -0.05, 0.02];
        let mut targets: Vec<[f64; 3]> = Vec::new();
        for v in verts.chunks(3) {
            for k in 0..3 {
                let (a, b) = (v[k], v[(k + 1) % 3]);
                for s in 0..=16 {
                    let s = s as f64 / 16.0;
                    targets.push(std::array::from_fn(|j| a[j] as f64 + s * (b[j] as f64 - a[j] as f64)));
                }
            }
        }
        for q in targets {
            let dir = [q[0] - org[0], q[1] - org[1], q[2] - org[2]];
            let h = closest_hit(&verts, org, dir, 0.0, f64::INFINITY);
            assert!(h.is_some_and(|h| (h.t - 1.0).abs() < 1e-9), "ray to {q:?}: {h:?}");
        }
    }
}
