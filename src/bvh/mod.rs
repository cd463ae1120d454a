//! The host-built bounding volume hierarchy that the compute-BVH query variant
//! traverses (segments for the Walk-on-Spheres distance queries, triangles
//! for the path-traced strips), and the Morton order that puts primitives in
//! a spatially coherent order before any acceleration-structure build.
//!
//! The tree is built with binned SAH (Wald, "On fast construction of
//! SAH-based bounding volume hierarchies", 2007; pbrt-v4 §7.3): 16 bins on
//! the longest axis of the centroid bounds, cost = `TRAVERSAL_COST` +
//! Σ (count · area(child)) / area(node), measured in primitive tests (areas
//! are half surface areas, so a 2D tree with z = 0 uses plain areas). A node
//! that fits a leaf is still split where that is cheaper, so most leaves of
//! small, scattered primitives hold 1–2; `max_leaf` is a cap. It is
//! flattened depth-first into pbrt's layout (see [`BvhNode`]): an interior
//! node's first child is the next node, its `first` is the index of its
//! second child and its `count` is 0; a leaf has `count` > 0 and holds the
//! primitives `prim_index[first .. first + count]`.
//!
//! Why Morton order: lavapipe's BVH builder splits in input order, so
//! spatially random input makes every ray query O(N) (docs/architecture.md "Lavapipe and shaderc");
//! sorting by Morton code first is harmless on real GPUs. [`build`] itself
//! does not care about the input order.
//!
//! For the segment shader the tree is re-laid out (layout.rs,
//! [`segment_nodes`]): each
//! node holds both children's boxes, quantized to 16 bits and rounded
//! outwards, and capped queries start from an [`EntryGrid`] of up to four
//! subtrees per cell instead of the root. Both are written here: the
//! maintained BVH crates (bvh; obvhs, with PLOC BVH2 and an 8-wide
//! compressed BVH) build 3D trees for ray casting, with neither a 2D node
//! layout nor entry grids for nearest-point queries.
//!
//! Conventions the traversal (glsl and `reference::queries`) relies on:
//! - no primitives → no nodes at all: a traversal checks `nodes.len() == 0`;
//! - otherwise node 0 is the root and every primitive appears exactly once in
//!   `prim_index`;
//! - every leaf holds 1 ..= `max_leaf` primitives, also for degenerate input
//!   (identical centres are split by index, never left in one big leaf);
//! - a node's box encloses the boxes of all its primitives (hence of its
//!   children); it is the exact f32 union, never rounded inwards;
//! - the depth (edges from the root to the deepest leaf) is at most
//!   [`MAX_DEPTH`], so a traversal stack of `MAX_DEPTH` entries never
//!   overflows: from depth 32 on, splits are median splits, which halve the
//!   count, and 32 halvings reach one primitive from up to 2^32. (Random
//!   input gives depth 20 for 100k and 24 for 1M primitives.)
//!
//! The build is iterative (an explicit task stack), so 1M primitives need no
//! deep recursion; SAH partitions copy between two item buffers without
//! branches (about 0.5 s for 1M boxes in release on one loaded core). Input
//! with NaN or infinite coordinates builds without panicking (NaN
//! coordinates are ignored by the box unions).

use crate::shared::Segment;

mod layout;

pub use layout::*;

/// A flattened BVH node (pbrt's layout): an interior node's first child
/// follows it, `first` is its second child; a leaf (`count` > 0) holds
/// primitives `first .. first + count` of the scene's leaf-ordered
/// primitive array ([`Bvh::prim_index`] maps them to input indices). 2D
/// boxes have z = 0. The build's own form: the shaders read the quantized
/// nodes that [`segment_nodes`] and `render::pathtrace::strip_nodes` make.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BvhNode {
    pub lo_x: f32,
    pub lo_y: f32,
    pub lo_z: f32,
    pub first: u32,
    pub hi_x: f32,
    pub hi_y: f32,
    pub hi_z: f32,
    pub count: u32,
}

/// The leaf size the passes use.
pub const DEFAULT_MAX_LEAF: usize = 4;

/// The largest depth [`build`] produces, and so the traversal stack size.
pub const MAX_DEPTH: usize = 64;

/// Depth from which splits are median splits, bounding the depth (see the
/// module doc).
const SAH_DEPTH: usize = 32;

/// SAH bins on the longest centroid axis.
const BINS: usize = 16;

/// Cost of visiting a node relative to one primitive test. pbrt-v4 uses 1/2;
/// on lavapipe a node visit (three node loads) costs far more than a
/// segment test, and 4 (leaves of ~4 primitives) measured 1.27x the query
/// throughput of 1/2 (`flowmc bench queries`, 100k segments: 1.50 vs 1.18 Mq/s).
const TRAVERSAL_COST: f64 = 4.0;

/// A flattened tree and the primitive order its leaves refer to.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bvh {
    /// Depth-first, root first; empty when there are no primitives.
    pub nodes: Vec<BvhNode>,
    /// Leaf ranges index this; its entries are input primitive indices.
    pub prim_index: Vec<u32>,
}

impl Bvh {
    /// Whether the tree has no nodes (no primitives).
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Edges from the root to the deepest leaf (0 for a single leaf or an
    /// empty tree); never more than [`MAX_DEPTH`].
    pub fn depth(&self) -> usize {
        let mut depth = vec![0usize; self.nodes.len()];
        let mut max = 0;
        for (i, n) in self.nodes.iter().enumerate() {
            max = max.max(depth[i]);
            if n.count == 0 {
                depth[i + 1] = depth[i] + 1;
                depth[n.first as usize] = depth[i] + 1;
            }
        }
        max
    }

    #[cfg(test)]
    /// The tree's SAH cost relative to its root: Σ over interior nodes of
    /// `TRAVERSAL_COST · area(node)` plus Σ over leaves of
    /// `count · area(leaf)`, divided by area(root) (half surface areas; the
    /// sum of the extents where the root is flat in two axes). 0 when empty.
    pub(crate) fn sah_cost(&self) -> f64 {
        let Some(root) = self.nodes.first() else { return 0.0 };
        let use_area = Aabb::of_node(root).half_area() > 0.0;
        let metric = |n: &BvhNode| Aabb::of_node(n).metric(use_area);
        let total: f64 = self
            .nodes
            .iter()
            .map(|n| if n.count == 0 { TRAVERSAL_COST * metric(n) } else { n.count as f64 * metric(n) })
            .sum();
        total / metric(root)
    }
}

/// Boxes of segments (lo xyz, hi xyz), each grown by `inflate` in x and y
/// (a negative or NaN `inflate` counts as 0); z is 0.
pub fn segment_boxes(segs: &[Segment], inflate: f32) -> Vec<[f32; 6]> {
    let r = inflate.max(0.0);
    segs.iter()
        .map(|s| [s.ax.min(s.bx) - r, s.ay.min(s.by) - r, 0.0, s.ax.max(s.bx) + r, s.ay.max(s.by) + r, 0.0])
        .collect()
}

/// The permutation that sorts `centers` by Morton code within the box
/// `lo`–`hi`: a 32-bit 2D code (16 bits per axis) when all z are equal, else
/// a 30-bit 3D code (10 bits per axis). Coordinates are clamped to the box;
/// a flat axis or NaN quantizes to 0. Equal codes keep input order, so the
/// result is deterministic. Entry k is the input index of the k-th
/// primitive in the new order.
pub fn morton_order(centers: &[[f32; 3]], lo: [f32; 3], hi: [f32; 3]) -> Vec<u32> {
    let flat = centers.windows(2).all(|w| w[0][2] == w[1][2]);
    let bits = if flat { 16 } else { 10 };
    let top = ((1u32 << bits) - 1) as f64;
    let scale: [f64; 3] = std::array::from_fn(|k| {
        let e = hi[k] as f64 - lo[k] as f64;
        if e > 0.0 && e.is_finite() { top / e } else { 0.0 }
    });
    let quant = |c: &[f32; 3], k: usize| ((c[k] as f64 - lo[k] as f64) * scale[k]).clamp(0.0, top) as u32;
    let mut keys: Vec<u64> = centers
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let code = if flat {
                spread2(quant(c, 0)) | (spread2(quant(c, 1)) << 1)
            } else {
                spread3(quant(c, 0)) | (spread3(quant(c, 1)) << 1) | (spread3(quant(c, 2)) << 2)
            };
            ((code as u64) << 32) | i as u64
        })
        .collect();
    keys.sort_unstable();
    keys.into_iter().map(|k| k as u32).collect()
}

/// Spreads the low 16 bits of `x` to the even bits.
fn spread2(x: u32) -> u32 {
    let mut x = x & 0xffff;
    x = (x | (x << 8)) & 0x00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333;
    (x | (x << 1)) & 0x5555_5555
}

/// Spreads the low 10 bits of `x` to every third bit.
fn spread3(x: u32) -> u32 {
    let mut x = x & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// Builds a binned-SAH BVH over `boxes` (lo xyz, hi xyz) with leaves of at
/// most `max_leaf` primitives (0 counts as 1; [`DEFAULT_MAX_LEAF`] is the
/// usual choice). See the module doc for the layout and its guarantees.
/// Meant for fewer than 2^31 primitives (node indices are u32).
pub fn build(boxes: &[[f32; 6]], max_leaf: usize) -> Bvh {
    build_with(boxes, max_leaf, Split::Sah)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Split {
    Sah,
    /// Object median on the longest centroid axis everywhere (the baseline
    /// the tests compare SAH against).
    #[cfg_attr(not(test), allow(dead_code))]
    Median,
}

#[derive(Clone, Copy, Debug)]
struct Aabb {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Aabb {
    const EMPTY: Aabb = Aabb { lo: [f32::INFINITY; 3], hi: [f32::NEG_INFINITY; 3] };

    #[cfg(test)]
    fn of_node(n: &BvhNode) -> Aabb {
        Aabb { lo: [n.lo_x, n.lo_y, n.lo_z], hi: [n.hi_x, n.hi_y, n.hi_z] }
    }

    /// A NaN coordinate of `o` fails both comparisons and is skipped, so
    /// NaN never enters a box (and this compiles to plain minss/maxss).
    fn grow(&mut self, o: &Aabb) {
        for k in 0..3 {
            self.lo[k] = if o.lo[k] < self.lo[k] { o.lo[k] } else { self.lo[k] };
            self.hi[k] = if o.hi[k] > self.hi[k] { o.hi[k] } else { self.hi[k] };
        }
    }

    fn grow_point(&mut self, p: [f32; 3]) {
        self.grow(&Aabb { lo: p, hi: p });
    }

    fn extent(&self) -> [f64; 3] {
        std::array::from_fn(|k| (self.hi[k] as f64 - self.lo[k] as f64).max(0.0))
    }

    fn half_area(&self) -> f64 {
        let [x, y, z] = self.extent();
        x * y + y * z + z * x
    }

    /// The SAH measure: half surface area, or the extent sum for boxes flat
    /// in two axes (then every area is 0 and could not rank splits).
    fn metric(&self, use_area: bool) -> f64 {
        if use_area {
            self.half_area()
        } else {
            let [x, y, z] = self.extent();
            x + y + z
        }
    }

    /// (axis, extent) of the longest axis; the extent is -inf for an empty
    /// box and NaN-free.
    fn longest(&self) -> (usize, f32) {
        let mut best = (0, self.hi[0] - self.lo[0]);
        for k in 1..3 {
            let e = self.hi[k] - self.lo[k];
            if e > best.1 {
                best = (k, e);
            }
        }
        best
    }

    fn to_node(self, first: u32, count: u32) -> BvhNode {
        BvhNode {
            lo_x: self.lo[0],
            lo_y: self.lo[1],
            lo_z: self.lo[2],
            first,
            hi_x: self.hi[0],
            hi_y: self.hi[1],
            hi_z: self.hi[2],
            count,
        }
    }
}

/// A primitive during the build: its box and input index (28 bytes; the
/// centroid is recomputed where needed, which is cheaper than moving it).
#[derive(Clone, Copy)]
struct Item {
    b: Aabb,
    prim: u32,
}

impl Item {
    /// Centroid coordinate k (halves first, so huge boxes do not overflow).
    fn c(&self, k: usize) -> f32 {
        0.5 * self.b.lo[k] + 0.5 * self.b.hi[k]
    }

    fn centroid(&self) -> [f32; 3] {
        std::array::from_fn(|k| self.c(k))
    }
}

/// The box and centroid box of a range of items.
#[derive(Clone, Copy)]
struct Bounds {
    b: Aabb,
    c: Aabb,
}

impl Bounds {
    const EMPTY: Bounds = Bounds { b: Aabb::EMPTY, c: Aabb::EMPTY };

    fn of(items: &[Item]) -> Bounds {
        let mut r = Bounds::EMPTY;
        for it in items {
            r.b.grow(&it.b);
            r.c.grow_point(it.centroid());
        }
        r
    }

    fn grow(&mut self, o: &Bounds) {
        self.b.grow(&o.b);
        self.c.grow(&o.c);
    }
}

/// A node still to emit: its item range, which of the two item buffers holds
/// that range, depth, the node whose `first` must point at it (second
/// children only), and its bounds.
struct Task {
    start: usize,
    end: usize,
    buf: usize,
    depth: usize,
    parent: Option<usize>,
    bounds: Bounds,
}

/// How a node's items were split: `mid` is relative to the node's range;
/// `moved`: the children's items are in the other buffer.
struct Children {
    mid: usize,
    left: Bounds,
    right: Bounds,
    moved: bool,
}

fn build_with(boxes: &[[f32; 6]], max_leaf: usize, split: Split) -> Bvh {
    let max_leaf = max_leaf.max(1);
    if boxes.is_empty() {
        return Bvh::default();
    }
    let items: Vec<Item> = boxes
        .iter()
        .enumerate()
        .map(|(i, b)| Item { b: Aabb { lo: [b[0], b[1], b[2]], hi: [b[3], b[4], b[5]] }, prim: i as u32 })
        .collect();
    let n_all = items.len();
    let root = Task { start: 0, end: n_all, buf: 0, depth: 0, parent: None, bounds: Bounds::of(&items) };
    // SAH partitions copy from one buffer into the other (branch-free), so a
    // range lives in either; leaves copy their primitives out.
    let mut bufs = [items.clone(), items];
    let mut prim_index = vec![0u32; n_all];
    let mut nodes: Vec<BvhNode> = Vec::with_capacity(2 * n_all.div_ceil(max_leaf));
    // Popping the first child before the second emits depth-first preorder:
    // the first child lands right after its parent, as the layout needs.
    let mut tasks = vec![root];
    while let Some(t) = tasks.pop() {
        let idx = nodes.len();
        if let Some(p) = t.parent {
            nodes[p].first = idx as u32;
        }
        let [b0, b1] = &mut bufs;
        let (src, dst) = if t.buf == 0 { (b0, b1) } else { (b1, b0) };
        let (src, dst) = (&mut src[t.start..t.end], &mut dst[t.start..t.end]);
        let n = src.len();
        let children = if n <= 1 {
            None
        } else if split == Split::Median || t.depth >= SAH_DEPTH {
            (n > max_leaf).then(|| median_split(src, &t.bounds))
        } else {
            sah_split(src, dst, &t.bounds, max_leaf)
        };
        match children {
            None => {
                nodes.push(t.bounds.b.to_node(t.start as u32, n as u32));
                for (p, it) in prim_index[t.start..t.end].iter_mut().zip(src.iter()) {
                    *p = it.prim;
                }
            }
            Some(ch) => {
                nodes.push(t.bounds.b.to_node(0, 0));
                let mid = t.start + ch.mid;
                let (depth, buf) = (t.depth + 1, t.buf ^ ch.moved as usize);
                tasks.push(Task { start: mid, end: t.end, buf, depth, parent: Some(idx), bounds: ch.right });
                tasks.push(Task { start: t.start, end: mid, buf, depth, parent: None, bounds: ch.left });
            }
        }
    }
    Bvh { nodes, prim_index }
}

/// The bin of centroid coordinate `c` among `nb` bins, `scale` = nb / extent.
/// Used by both the binning and the partition pass, so the two agree bit for
/// bit. NaN lands in bin 0; the minimum in bin 0 and the maximum in the last
/// (also when `scale` overflows to inf), so every split between bins leaves
/// both sides non-empty.
fn bin_of(c: f32, cmin: f32, scale: f32, nb: usize) -> usize {
    (((c - cmin) * scale) as usize).min(nb - 1)
}

/// Binned SAH split of `src` (`BINS` bins, or one per item for small nodes)
/// into `dst`, or `None` for a leaf (only when the node fits a leaf and a
/// leaf is no costlier). Falls back to a median split (in place) where no
/// bin boundary separates the centroids (identical centres, infinite
/// extents) or the costs overflow.
fn sah_split(src: &mut [Item], dst: &mut [Item], bounds: &Bounds, max_leaf: usize) -> Option<Children> {
    let n = src.len();
    let (axis, extent) = bounds.c.longest();
    if !(extent > 0.0 && extent.is_finite()) {
        return (n > max_leaf).then(|| median_split(src, bounds));
    }
    let cmin = bounds.c.lo[axis];
    let nb = n.min(BINS);
    let scale = nb as f32 / extent;
    let mut bins = [(0usize, Bounds::EMPTY); BINS];
    for it in src.iter() {
        let bin = &mut bins[bin_of(it.c(axis), cmin, scale, nb)];
        bin.0 += 1;
        bin.1.b.grow(&it.b);
        bin.1.c.grow_point(it.centroid());
    }
    let use_area = bounds.b.half_area() > 0.0;
    // right[i]: count and measure of bins i+1.. (the right side of a split
    // after bin i).
    let mut right = [(0usize, 0.0f64); BINS - 1];
    let mut acc = (0usize, Aabb::EMPTY);
    for i in (0..nb - 1).rev() {
        acc.0 += bins[i + 1].0;
        acc.1.grow(&bins[i + 1].1.b);
        right[i] = (acc.0, acc.1.metric(use_area));
    }
    let mut best: Option<(usize, f64)> = None;
    let mut acc = (0usize, Aabb::EMPTY);
    for (i, &(nr, mr)) in right[..nb - 1].iter().enumerate() {
        acc.0 += bins[i].0;
        acc.1.grow(&bins[i].1.b);
        if acc.0 == 0 || nr == 0 {
            continue;
        }
        let cost = acc.0 as f64 * acc.1.metric(use_area) + nr as f64 * mr;
        if best.is_none_or(|(_, c)| cost < c) {
            best = Some((i, cost));
        }
    }
    let Some((split, cost)) = best.filter(|(_, c)| c.is_finite()) else {
        return (n > max_leaf).then(|| median_split(src, bounds));
    };
    let split_cost = TRAVERSAL_COST + cost / bounds.b.metric(use_area);
    if n <= max_leaf && n as f64 <= split_cost {
        return None;
    }
    // Bins 0..=split to the front of dst, the rest to its back (reversed):
    // one store per item at a selected index, no unpredictable branch.
    let (mut l, mut r) = (0, n);
    for it in src.iter() {
        let left = bin_of(it.c(axis), cmin, scale, nb) <= split;
        let k = if left { l } else { r - 1 };
        dst[k] = *it;
        l += left as usize;
        r -= !left as usize;
    }
    let (mut left, mut right) = (Bounds::EMPTY, Bounds::EMPTY);
    for (k, (_, b)) in bins[..nb].iter().enumerate() {
        if k <= split { left.grow(b) } else { right.grow(b) }
    }
    Some(Children { mid: l, left, right, moved: true })
}

/// Halves `items` in place: the object median on the longest centroid axis,
/// or split by index when all centroids coincide.
fn median_split(items: &mut [Item], bounds: &Bounds) -> Children {
    let mid = items.len() / 2;
    let (axis, extent) = bounds.c.longest();
    if extent > 0.0 {
        items.select_nth_unstable_by(mid, |a, b| a.c(axis).total_cmp(&b.c(axis)));
    }
    Children { mid, left: Bounds::of(&items[..mid]), right: Bounds::of(&items[mid..]), moved: false }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rnd(seed: u32, i: u32, k: u32) -> [f32; 4] {
        crate::rng::rand4(seed, i, k, 0)
    }

    /// Random boxes in the unit cube (2D when `flat`), sizes up to `size`.
    fn random_boxes(n: usize, seed: u32, size: f32, flat: bool) -> Vec<[f32; 6]> {
        (0..n as u32)
            .map(|i| {
                let (p, s) = (rnd(seed, i, 0), rnd(seed, i, 1));
                let z = if flat { [0.0; 2] } else { [p[2], p[2] + size * s[2]] };
                [p[0], p[1], z[0], p[0] + size * s[0], p[1] + size * s[1], z[1]]
            })
            .collect()
    }

    fn encloses(n: &BvhNode, b: &[f32; 6]) -> bool {
        // NaN coordinates are ignored by the build, so skip them here too.
        let ok = |lo: f32, v: f32| v.is_nan() || lo <= v;
        ok(n.lo_x, b[0])
            && ok(n.lo_y, b[1])
            && ok(n.lo_z, b[2])
            && ok(-n.hi_x, -b[3])
            && ok(-n.hi_y, -b[4])
            && ok(-n.hi_z, -b[5])
    }

    fn node_box(n: &BvhNode) -> [f32; 6] {
        [n.lo_x, n.lo_y, n.lo_z, n.hi_x, n.hi_y, n.hi_z]
    }

    /// Every structural guarantee of the module doc.
    fn check(bvh: &Bvh, boxes: &[[f32; 6]], max_leaf: usize) {
        if boxes.is_empty() {
            assert!(bvh.nodes.is_empty() && bvh.prim_index.is_empty());
            return;
        }
        assert_eq!(bvh.prim_index.len(), boxes.len());
        let mut seen = vec![0u32; boxes.len()];
        for &p in &bvh.prim_index {
            seen[p as usize] += 1;
        }
        assert!(seen.iter().all(|&s| s == 1), "every primitive exactly once");
        let mut covered = vec![false; boxes.len()];
        let mut reached = vec![false; bvh.nodes.len()];
        reached[0] = true;
        for (i, n) in bvh.nodes.iter().enumerate() {
            assert!(reached[i], "node {i} is no child");
            if n.count == 0 {
                let (a, b) = (i + 1, n.first as usize);
                assert!(b > a && b < bvh.nodes.len(), "node {i}: second child {b}");
                assert!(!reached[a] && !reached[b]);
                reached[a] = true;
                reached[b] = true;
                assert!(encloses(n, &node_box(&bvh.nodes[a])) && encloses(n, &node_box(&bvh.nodes[b])));
            } else {
                assert!(n.count as usize <= max_leaf.max(1), "leaf {i} holds {}", n.count);
                let r = n.first as usize..(n.first + n.count) as usize;
                for k in r {
                    assert!(!covered[k]);
                    covered[k] = true;
                    assert!(encloses(n, &boxes[bvh.prim_index[k] as usize]), "leaf {i} misses prim");
                }
            }
        }
        assert!(covered.iter().all(|&c| c), "leaf ranges tile prim_index");
        assert!(bvh.depth() <= MAX_DEPTH);
    }

    #[test]
    fn empty_input_has_no_nodes() {
        let bvh = build(&[], 4);
        assert!(bvh.is_empty() && bvh.prim_index.is_empty());
        assert_eq!((bvh.depth(), bvh.sah_cost()), (0, 0.0));
    }

    #[test]
    fn one_primitive_is_one_leaf() {
        let b = [[0.25, 0.5, 0.0, 0.75, 1.0, 0.0]];
        let bvh = build(&b, 4);
        assert_eq!(bvh.prim_index, vec![0]);
        assert_eq!(
            bvh.nodes,
            vec![BvhNode { lo_x: 0.25, lo_y: 0.5, hi_x: 0.75, hi_y: 1.0, first: 0, count: 1, ..Default::default() }]
        );
    }

    #[test]
    fn random_boxes_keep_every_invariant() {
        for (n, seed) in [(2, 1), (3, 2), (5, 3), (17, 4), (100, 5), (1000, 6), (20_000, 7)] {
            for flat in [true, false] {
                let boxes = random_boxes(n, seed, 0.05, flat);
                for max_leaf in [0, 1, 2, 4, 8] {
                    check(&build(&boxes, max_leaf), &boxes, max_leaf);
                }
            }
        }
    }

    #[test]
    fn degenerate_input_is_split_by_index() {
        // Identical boxes, identical points, and zero-area segments on a line.
        let same = vec![[0.5, 0.5, 0.0, 0.6, 0.6, 0.0]; 1000];
        let points = vec![[0.3f32, 0.3, 0.3, 0.3, 0.3, 0.3]; 1000];
        let line: Vec<[f32; 6]> =
            (0..1000).map(|i| [i as f32 * 1e-3, 0.5, 0.0, i as f32 * 1e-3 + 2e-3, 0.5, 0.0]).collect();
        let dots: Vec<[f32; 6]> = (0..1000).map(|i| [i as f32, 0.0, 0.0, i as f32, 0.0, 0.0]).collect();
        for boxes in [&same, &points, &line, &dots] {
            let bvh = build(boxes, 4);
            check(&bvh, boxes, 4);
            assert!(bvh.depth() <= 10, "depth {}", bvh.depth());
        }
    }

    #[test]
    fn non_finite_boxes_do_not_panic() {
        let mut boxes = random_boxes(200, 8, 0.1, true);
        boxes[3] = [f32::NAN; 6];
        boxes[7] = [f32::NEG_INFINITY, 0.0, 0.0, f32::INFINITY, 1.0, 0.0];
        boxes[9][4] = f32::NAN;
        check(&build(&boxes, 4), &boxes, 4);
        let all_nan = vec![[f32::NAN; 6]; 50];
        check(&build(&all_nan, 4), &all_nan, 4);
        let inf = vec![[f32::NEG_INFINITY, 0.0, 0.0, f32::INFINITY, 1.0, 0.0]; 50];
        check(&build(&inf, 4), &inf, 4);
    }

    #[test]
    fn skewed_input_stays_within_max_depth() {
        // Exponentially spaced boxes: SAH peels off a few at a time.
        let boxes: Vec<[f32; 6]> = (0..5000)
            .map(|i| {
                let x = 1.01f32.powi(i);
                [x, 0.0, 0.0, x * 1.001, 1.0, 0.0]
            })
            .collect();
        let bvh = build(&boxes, 1);
        check(&bvh, &boxes, 1);
        assert!(bvh.depth() <= MAX_DEPTH);
    }

    #[test]
    fn sah_is_no_worse_than_median_split() {
        for (flat, size) in [(true, 0.02), (true, 0.2), (false, 0.05)] {
            let mut boxes = random_boxes(20_000, 9, size, flat);
            // Clustered input, where SAH matters most.
            boxes.truncate(10_000);
            boxes.extend(random_boxes(10_000, 10, size * 0.1, flat).iter().map(|b| {
                let mut b = *b;
                for v in &mut b {
                    *v = 0.1 * *v + 0.45;
                }
                b
            }));
            let sah = build(&boxes, 4);
            let median = build_with(&boxes, 4, Split::Median);
            check(&median, &boxes, 4);
            let (s, m) = (sah.sah_cost(), median.sah_cost());
            assert!(s <= m, "flat {flat} size {size}: sah {s} vs median {m}");
        }
    }

    fn mean_step(centers: &[[f32; 3]], order: &[u32]) -> f64 {
        let d = |a: &[f32; 3], b: &[f32; 3]| (0..3).map(|k| (a[k] as f64 - b[k] as f64).powi(2)).sum::<f64>().sqrt();
        let steps = order.windows(2).map(|w| d(&centers[w[0] as usize], &centers[w[1] as usize]));
        steps.sum::<f64>() / (order.len() - 1) as f64
    }

    #[test]
    fn morton_order_is_a_coherent_permutation() {
        for flat in [true, false] {
            let centers: Vec<[f32; 3]> = (0..20_000)
                .map(|i| {
                    let r = rnd(11, i, 0);
                    [2.0 * r[0] - 1.0, 3.0 * r[1], if flat { 0.5 } else { r[2] }]
                })
                .collect();
            let order = morton_order(&centers, [-1.0, 0.0, 0.0], [1.0, 3.0, 1.0]);
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert!(sorted.iter().enumerate().all(|(i, &s)| s == i as u32), "a permutation");
            let identity: Vec<u32> = (0..centers.len() as u32).collect();
            let (m, r) = (mean_step(&centers, &order), mean_step(&centers, &identity));
            // Mean point spacing: (area or volume / n)^(1/dim).
            let spacing = if flat { (6.0f64 / 20_000.0).sqrt() } else { (6.0f64 / 20_000.0).cbrt() };
            assert!(m < 0.1 * r && m < 3.0 * spacing, "flat {flat}: morton step {m} vs random {r}, spacing {spacing}");
        }
    }

    #[test]
    fn morton_codes_follow_the_z_curve() {
        // 2D: a 2x2 grid in Z order, then a point beyond it, NaN first.
        let c = [[1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0]];
        assert_eq!(morton_order(&c, [0.0; 3], [1.0, 1.0, 0.0]), vec![1, 4, 3, 2, 0]);
        // 3D: x is the lowest bit, then y, then z.
        let c = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        assert_eq!(morton_order(&c, [0.0; 3], [1.0; 3]), vec![3, 2, 1, 0]);
        assert_eq!((spread2(0xffff), spread3(0x3ff)), (0x5555_5555, 0x0924_9249));
        assert!(morton_order(&[], [0.0; 3], [1.0; 3]).is_empty());
    }

    #[test]
    fn primitive_boxes() {
        let s = Segment { ax: 1.0, ay: 4.0, bx: -1.0, by: 2.0, ..Default::default() };
        assert_eq!(segment_boxes(&[s], 0.5), vec![[-1.5, 1.5, 0.0, 1.5, 4.5, 0.0]]);
        assert_eq!(segment_boxes(&[s], f32::NAN), vec![[-1.0, 2.0, 0.0, 1.0, 4.0, 0.0]]);
    }

    /// Build times in release: `cargo test --release --lib build_time -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn build_time() {
        for n in [100_000, 1_000_000] {
            for flat in [true, false] {
                let boxes = random_boxes(n, 12, 2.0 / (n as f32).sqrt(), flat);
                let t = std::time::Instant::now();
                let bvh = build(&boxes, DEFAULT_MAX_LEAF);
                let build_s = t.elapsed().as_secs_f64();
                let centers: Vec<[f32; 3]> =
                    boxes.iter().map(|b| [0.5 * (b[0] + b[3]), 0.5 * (b[1] + b[4]), 0.5 * (b[2] + b[5])]).collect();
                let t = std::time::Instant::now();
                let order = morton_order(&centers, [0.0; 3], [1.0; 3]);
                let morton_s = t.elapsed().as_secs_f64();
                println!(
                    "n {n} flat {flat}: build {build_s:.3} s, morton {morton_s:.3} s, nodes {}, depth {}, sah {:.2}",
                    bvh.nodes.len(),
                    bvh.depth(),
                    bvh.sah_cost()
                );
                assert_eq!(order.len(), n);
            }
        }
    }
}
