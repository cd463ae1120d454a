//! The BVH re-laid out for the segment shader: each node holds both
//! children's boxes quantized to 16 bits of a frame and rounded outwards
//! ([`segment_nodes`], [`quantize`]), leaf codes, and the entry grid from
//! which capped queries start ([`EntryGrid`]). CPU-only: the GPU reads the
//! result through `gpu::queries`.

use super::Bvh;
use super::BvhNode;
use crate::shared::Segment;

/// Child codes of a [`SegmentNode`](crate::shared::SegmentNode): bit 31
/// clear, the index of a node; set, a leaf of `count` (bits 28..30)
/// segments from `first` (bits 0..27) of the leaf-ordered array.
pub const LEAF_BIT: u32 = 1 << 31;
/// Segment scenes hold fewer primitives than this (28 bits of `first`).
pub const MAX_LEAF_PRIMS: usize = 1 << 28;

/// The child code of a leaf; `count` ≤ 7, `first` < [`MAX_LEAF_PRIMS`].
pub(crate) fn leaf_code(first: u32, count: u32) -> u32 {
    assert!(count <= 7 && (first as usize) < MAX_LEAF_PRIMS, "leaf ({first}, {count}) does not fit a child code");
    LEAF_BIT | (count << 28) | first
}

/// The 16-bit quantization frame of a segment BVH over the 2D box `lo..hi`:
/// (origin x, origin y, quantum x, quantum y). A quantum is at least 8 f32
/// ulps of the coordinates, so the shader's `origin + q · quantum` is within
/// 0.2 quanta of the exact value, and the 2-quanta outward rounding of
/// [`quantize`] keeps every dequantized box around its exact one.
pub fn segment_frame(lo: [f32; 2], hi: [f32; 2]) -> [f32; 4] {
    let mut f = [0.0f32; 4];
    for k in 0..2 {
        let (l, h) = (lo[k] as f64, hi[k] as f64);
        let m = l.abs().max(h.abs());
        let ulp = m * f64::from(f32::EPSILON);
        let q = ((h - l) / 65000.0).max(8.0 * ulp).max(1e-30);
        // Round the quantum up and the origin down, so the range still fits.
        let qf = next_up(q as f32, q);
        f[2 + k] = qf;
        f[k] = next_down((l - 2.0 * qf as f64) as f32, l - 2.0 * qf as f64);
    }
    f
}

fn next_up(x: f32, target: f64) -> f32 {
    if (x as f64) >= target { x } else { f32::from_bits(x.to_bits() + 1) }
}

fn next_down(x: f32, target: f64) -> f32 {
    if (x as f64) <= target {
        x
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() - 1)
    } else if x == 0.0 {
        -f32::from_bits(1)
    } else {
        f32::from_bits(x.to_bits() + 1)
    }
}

/// A 2D box (lo x, lo y, hi x, hi y) in quanta of `frame`, rounded outwards
/// by 2 quanta, packed as `SegmentNode::boxes` holds one child.
pub fn quantize(b: [f32; 4], frame: [f32; 4]) -> [u32; 2] {
    let q = |v: f32, k: usize, up: bool| -> u32 {
        let t = (v as f64 - frame[k] as f64) / frame[2 + k] as f64;
        let t = if up { t.ceil() + 2.0 } else { t.floor() - 2.0 };
        debug_assert!((0.0..=65535.0).contains(&t) || !up && t < 0.0, "box {b:?} outside frame {frame:?}");
        t.clamp(0.0, 65535.0) as u32
    };
    [q(b[0], 0, false) | q(b[1], 1, false) << 16, q(b[2], 0, true) | q(b[3], 1, true) << 16]
}

/// The box an empty child gets: lo above hi, so no point is inside it.
const EMPTY_BOX: [u32; 2] = [0xffff_ffff, 0];

/// The segment shader's layout of `bvh` and its quantization frame: one node
/// per interior node (or one for a tree that is a single leaf), each holding
/// both children's quantized 2D boxes, so the traversal loads one node of
/// six words per step. Node 0 is the root; an empty tree gives no nodes.
/// Leaves index the leaf-ordered array (`bvh.prim_index` order).
pub fn segment_nodes(bvh: &Bvh) -> (Vec<crate::shared::SegmentNode>, [f32; 4]) {
    use crate::shared::SegmentNode;
    if bvh.nodes.is_empty() {
        return (Vec::new(), [0.0, 0.0, 1.0, 1.0]);
    }
    let root = &bvh.nodes[0];
    let frame = segment_frame([root.lo_x, root.lo_y], [root.hi_x, root.hi_y]);
    let boxed = |n: &BvhNode| quantize([n.lo_x, n.lo_y, n.hi_x, n.hi_y], frame);
    let codes = child_codes(bvh);
    let count = bvh.nodes.iter().filter(|n| n.count == 0).count();
    let child = |c: usize| -> ([u32; 2], u32) { (boxed(&bvh.nodes[c]), codes[c]) };
    let node = |(b0, c0): ([u32; 2], u32), (b1, c1): ([u32; 2], u32)| SegmentNode {
        boxes: [b0[0], b0[1], b1[0], b1[1]],
        children: [c0, c1],
        _pad0: 0,
        _pad1: 0,
    };
    if root.count > 0 {
        // A single leaf: a root whose second child is an empty leaf.
        return (vec![node(child(0), (EMPTY_BOX, LEAF_BIT))], frame);
    }
    let mut out = Vec::with_capacity(count);
    for (i, n) in bvh.nodes.iter().enumerate() {
        if n.count == 0 {
            out.push(node(child(i + 1), child(n.first as usize)));
        }
    }
    (out, frame)
}

/// The child code of every node of `bvh` in the [`segment_nodes`] layout:
/// a leaf's [`leaf_code`], or an interior node's index among interior nodes.
pub fn child_codes(bvh: &Bvh) -> Vec<u32> {
    let mut interior = 0u32;
    bvh.nodes
        .iter()
        .map(|n| {
            if n.count > 0 {
                leaf_code(n.first, n.count)
            } else {
                interior += 1;
                interior - 1
            }
        })
        .collect()
}

/// Entry points of capped segment queries: a grid over the segments' box
/// grown by `radius`, each cell naming up to [`ENTRIES`] subtrees that
/// together hold every segment that comes within `radius` of the cell, each
/// as the [`segment_nodes`] slot that holds its box and code: `node << 1 |
/// child`, or [`NO_ENTRY`]. A query capped at ≤ `radius`
/// starts there instead of at the root, skipping the top of the tree
/// (about half of the steps for 100k segments, `flowmc bench queries`), and
/// a point outside the grid has nothing within `radius` at all.
#[derive(Clone, Debug, PartialEq)]
pub struct EntryGrid {
    /// Lower corner of cell (0, 0).
    pub origin: [f32; 2],
    /// Cell size in x and y.
    pub cell: [f32; 2],
    pub dims: [u32; 2],
    /// Row-major (x fastest) slots.
    pub slots: Vec<[u32; ENTRIES]>,
    /// The largest cap the entries are valid for.
    pub radius: f32,
}

/// Subtrees per [`EntryGrid`] cell: a region cut by one split in x and one
/// in y needs four.
pub(crate) const ENTRIES: usize = 4;

/// An unused [`EntryGrid`] slot.
pub(crate) const NO_ENTRY: u32 = u32::MAX;

/// The [`segment_nodes`] slot (`node << 1 | child`) of every node of `bvh`:
/// which wide node holds its box and code. The root has none (it is never
/// an entry) unless it is a leaf, which the single wide node holds as child 0.
fn parent_slots(bvh: &Bvh) -> Vec<u32> {
    let mut slots = vec![NO_ENTRY; bvh.nodes.len()];
    if bvh.nodes.first().is_some_and(|r| r.count > 0) {
        slots[0] = 0;
    }
    let mut w = 0u32;
    for (i, n) in bvh.nodes.iter().enumerate() {
        if n.count == 0 {
            slots[i + 1] = w << 1;
            slots[n.first as usize] = w << 1 | 1;
            w += 1;
        }
    }
    slots
}

/// Most cells an [`EntryGrid`] gets (64 MiB of codes).
const MAX_ENTRY_CELLS: usize = 1 << 22;

/// The [`EntryGrid`] of `bvh` (a segment BVH, see [`segment_nodes`]) for caps
/// up to `radius`: cells of about `radius / 2`, at most [`MAX_ENTRY_CELLS`]
/// and about two per segment. None for an empty tree.
pub fn entry_grid(bvh: &Bvh, radius: f32) -> Option<EntryGrid> {
    let root = bvh.nodes.first()?;
    let parent = parent_slots(bvh);
    let lo = [root.lo_x - radius, root.lo_y - radius];
    let ext = [root.hi_x - root.lo_x + 2.0 * radius, root.hi_y - root.lo_y + 2.0 * radius];
    let max_cells = MAX_ENTRY_CELLS.min(2 * bvh.prim_index.len()).max(1) as f64;
    let mut cell = f64::from(radius) / 2.0;
    let count = |c: f64| (ext[0] as f64 / c).ceil().max(1.0) * (ext[1] as f64 / c).ceil().max(1.0);
    if count(cell) > max_cells {
        cell = (ext[0] as f64 * ext[1] as f64 / max_cells).sqrt().max(cell);
        while count(cell) > max_cells {
            cell *= 1.05;
        }
    }
    let dims = [(ext[0] as f64 / cell).ceil().max(1.0) as u32, (ext[1] as f64 / cell).ceil().max(1.0) as u32];
    // A cell's region: the cell grown by the radius, plus slack for the
    // shader's rounding of which cell a point falls in.
    let grow = f64::from(radius) * 1.001 + 0.01 * cell;
    let intersects = |n: &BvhNode, r: [f64; 4]| {
        (n.lo_x as f64) <= r[2] && (n.hi_x as f64) >= r[0] && (n.lo_y as f64) <= r[3] && (n.hi_y as f64) >= r[1]
    };
    // Primitives under each node.
    let mut size = vec![0usize; bvh.nodes.len()];
    for k in (0..bvh.nodes.len()).rev() {
        let n = &bvh.nodes[k];
        size[k] = if n.count > 0 { n.count as usize } else { size[k + 1] + size[n.first as usize] };
    }
    // Cells come in blocks of BLOCK x BLOCK; each cell's search starts at
    // the deepest node that holds everything its block's region needs
    // (where there is one), not at the root: 4x faster for 100k segments.
    const BLOCK: u32 = 8;
    let deepest = |r: [f64; 4]| -> Option<usize> {
        if !intersects(root, r) {
            return None;
        }
        let mut node = 0usize;
        while bvh.nodes[node].count == 0 {
            let n = &bvh.nodes[node];
            match (intersects(&bvh.nodes[node + 1], r), intersects(&bvh.nodes[n.first as usize], r)) {
                (true, false) => node += 1,
                (false, true) => node = n.first as usize,
                (false, false) => return None,
                (true, true) => break,
            }
        }
        Some(node)
    };
    let mut out = vec![[NO_ENTRY; ENTRIES]; dims[0] as usize * dims[1] as usize];
    let region = |i0: u32, j0: u32, i1: u32, j1: u32| {
        let x0 = lo[0] as f64 + i0 as f64 * cell;
        let y0 = lo[1] as f64 + j0 as f64 * cell;
        let x1 = lo[0] as f64 + i1 as f64 * cell;
        let y1 = lo[1] as f64 + j1 as f64 * cell;
        [x0 - grow, y0 - grow, x1 + grow, y1 + grow]
    };
    // Rows of blocks are independent: split them over the cores.
    let row_len = (BLOCK * dims[0]) as usize;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(8);
    let rows_per = (dims[1].div_ceil(BLOCK) as usize).div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        for (t, chunk) in out.chunks_mut(rows_per * row_len).enumerate() {
            let (deepest, region, intersects, size, parent) = (&deepest, &region, &intersects, &size, &parent);
            scope.spawn(move || {
                let first_row = (t * rows_per) as u32;
                for bj in first_row..first_row + (chunk.len().div_ceil(row_len)) as u32 {
                    for bi in 0..dims[0].div_ceil(BLOCK) {
                        let (i0, j0) = (bi * BLOCK, bj * BLOCK);
                        let (i1, j1) = ((i0 + BLOCK).min(dims[0]), (j0 + BLOCK).min(dims[1]));
                        let Some(start) = deepest(region(i0, j0, i1, j1)) else { continue };
                        for (j, i) in (j0..j1).flat_map(|j| (i0..i1).map(move |i| (j, i))) {
                            let entry = &mut chunk[((j - first_row * BLOCK) * dims[0] + i) as usize];
                            *entry = cut_entry(bvh, start, region(i, j, i + 1, j + 1), intersects, size, parent);
                        }
                    }
                }
            });
        }
    });
    Some(EntryGrid { origin: lo, cell: [cell as f32, cell as f32], dims, slots: out, radius })
}

/// Per cell of `grid`: the positions in `segs` of every segment whose box,
/// grown by the grid's radius (and the same slack as the entry slots), meets
/// the cell. Returns (offsets: cells + 1, items).
pub fn cell_lists(segs: &[Segment], grid: &EntryGrid) -> (Vec<u32>, Vec<u32>) {
    let cells = grid.dims[0] as usize * grid.dims[1] as usize;
    let cell = grid.cell[0] as f64;
    let grow = f64::from(grid.radius) * 1.001 + 0.01 * cell;
    let range = |s: &Segment| {
        let (x0, x1) = ((s.ax.min(s.bx)) as f64 - grow, (s.ax.max(s.bx)) as f64 + grow);
        let (y0, y1) = ((s.ay.min(s.by)) as f64 - grow, (s.ay.max(s.by)) as f64 + grow);
        let to = |v: f64, o: f32, n: u32| ((v - o as f64) / cell).floor().clamp(0.0, n as f64 - 1.0) as u32;
        let o = grid.origin;
        (to(x0, o[0], grid.dims[0]), to(x1, o[0], grid.dims[0]), to(y0, o[1], grid.dims[1]), to(y1, o[1], grid.dims[1]))
    };
    let mut counts = vec![0u32; cells + 1];
    for s in segs {
        let (i0, i1, j0, j1) = range(s);
        for j in j0..=j1 {
            for i in i0..=i1 {
                counts[(j * grid.dims[0] + i) as usize + 1] += 1;
            }
        }
    }
    for k in 1..=cells {
        counts[k] += counts[k - 1];
    }
    let mut fill = counts.clone();
    let mut items = vec![0u32; counts[cells] as usize];
    for (n, s) in segs.iter().enumerate() {
        let (i0, i1, j0, j1) = range(s);
        for j in j0..=j1 {
            for i in i0..=i1 {
                let c = (j * grid.dims[0] + i) as usize;
                items[fill[c] as usize] = n as u32;
                fill[c] += 1;
            }
        }
    }
    (counts, items)
}

/// An [`EntryGrid`] cell's entry for region `r`, searched from `start`.
fn cut_entry(
    bvh: &Bvh,
    start: usize,
    r: [f64; 4],
    intersects: &impl Fn(&BvhNode, [f64; 4]) -> bool,
    size: &[usize],
    parent: &[u32],
) -> [u32; ENTRIES] {
    // A cut of the tree: up to ENTRIES subtrees holding together
    // every primitive whose box meets the region. Replace a node by
    // its children that meet it, largest subtree first, while the
    // cut stays small enough.
    let mut cut = [start; ENTRIES];
    let mut len = usize::from(intersects(&bvh.nodes[start], r));
    loop {
        // (position in the cut, its children that meet the region)
        let mut best: Option<(usize, [usize; 2], usize)> = None;
        for (k, &c) in cut[..len].iter().enumerate() {
            let n = &bvh.nodes[c];
            if n.count > 0 || best.is_some_and(|(b, _, _)| size[cut[b]] >= size[c]) {
                continue;
            }
            let mut kids = [0usize; 2];
            let mut m = 0;
            for child in [c + 1, n.first as usize] {
                if intersects(&bvh.nodes[child], r) {
                    kids[m] = child;
                    m += 1;
                }
            }
            if len - 1 + m <= ENTRIES {
                best = Some((k, kids, m));
            }
        }
        let Some((k, kids, m)) = best else { break };
        cut[k] = cut[len - 1];
        len -= 1;
        for &kid in &kids[..m] {
            cut[len] = kid;
            len += 1;
        }
    }
    let mut entry = [NO_ENTRY; ENTRIES];
    for (e, &c) in entry.iter_mut().zip(&cut[..len]) {
        *e = parent[c];
    }
    entry
}

#[cfg(test)]
mod segment_node_tests {
    use super::*;
    use crate::bvh::{DEFAULT_MAX_LEAF, build};

    fn dequantize(q: [u32; 2], f: [f32; 4]) -> [f32; 4] {
        // The shader's arithmetic, in f32.
        let c = |v: u32, k: usize| f[k] + (v & 0xffff) as f32 * f[2 + k];
        [c(q[0], 0), c(q[0] >> 16, 1), c(q[1], 0), c(q[1] >> 16, 1)]
    }

    #[test]
    fn segment_nodes_reach_every_primitive_once_inside_their_boxes() {
        // Unit-square soups, and one far from the origin with a tiny extent
        // (where f32 ulps, not the extent, set the quantum).
        for (n, offset, scale) in [
            (0usize, 0.0, 1.0),
            (1, 0.0, 1.0),
            (3, 0.0, 1.0),
            (4, 0.0, 1.0),
            (5, 0.0, 1.0),
            (100, 0.0, 1.0),
            (2000, 0.0, 1.0),
            (500, 3.0e4, 1e-2),
        ] {
            let boxes: Vec<[f32; 6]> = (0..n)
                .map(|i| {
                    let r = crate::rng::rand4(1, i as u32, 0, 0);
                    let (x, y) = (offset + r[0] * scale, -offset + r[1] * scale);
                    [x, y, 0.0, x + 0.01 * scale, y + 0.01 * scale, 0.0]
                })
                .collect();
            let bvh = build(&boxes, DEFAULT_MAX_LEAF);
            let (nodes, frame) = segment_nodes(&bvh);
            assert_eq!(nodes.is_empty(), n == 0);
            let mut seen = vec![0u32; n];
            let mut stack = if nodes.is_empty() { vec![] } else { vec![0u32] };
            while let Some(w) = stack.pop() {
                let node = nodes[w as usize];
                for (q, c) in [
                    ([node.boxes[0], node.boxes[1]], node.children[0]),
                    ([node.boxes[2], node.boxes[3]], node.children[1]),
                ] {
                    let b = dequantize(q, frame);
                    if c & LEAF_BIT != 0 {
                        let (first, count) = (c & (MAX_LEAF_PRIMS as u32 - 1), (c >> 28) & 7);
                        for &p in &bvh.prim_index[first as usize..(first + count) as usize] {
                            seen[p as usize] += 1;
                            let pb = boxes[p as usize];
                            assert!(
                                pb[0] > b[0] && pb[1] > b[1] && pb[3] < b[2] && pb[4] < b[3],
                                "quantized box {b:?} encloses prim {pb:?} strictly"
                            );
                        }
                    } else {
                        stack.push(c);
                    }
                }
            }
            assert!(seen.iter().all(|&s| s == 1), "n = {n}");
        }
    }

    #[test]
    fn quantized_boxes_are_tight() {
        // 2 quanta of rounding each way, a quantum 1/65000 of the extent.
        let f = segment_frame([0.0, 0.0], [1.0, 2.0]);
        let b = dequantize(quantize([0.25, 0.5, 0.5, 1.0], f), f);
        assert!((b[0] - 0.25).abs() < 4.0 / 65000.0 && (b[3] - 1.0).abs() < 8.0 / 65000.0, "{b:?}");
        // Degenerate extents still give a positive quantum.
        let f = segment_frame([0.5, 0.5], [0.5, 0.5]);
        assert!(f[2] > 0.0 && f[3] > 0.0);
        let b = dequantize(quantize([0.5, 0.5, 0.5, 0.5], f), f);
        assert!(b[0] < 0.5 && b[2] > 0.5, "{b:?}");
    }

    /// Every primitive within `radius` of a point is in the subtree of the
    /// point's entry (tested the way the shader finds the cell).
    #[test]
    fn entry_grid_subtrees_hold_everything_within_the_radius() {
        for (n, radius) in [(1usize, 0.05f32), (7, 0.05), (3000, 0.02), (3000, 0.3)] {
            let boxes: Vec<[f32; 6]> = (0..n)
                .map(|i| {
                    let r = crate::rng::rand4(5, i as u32, 0, 0);
                    [r[0], r[1], 0.0, r[0] + 0.01 * r[2], r[1] + 0.01 * r[3], 0.0]
                })
                .collect();
            let bvh = build(&boxes, DEFAULT_MAX_LEAF);
            let g = entry_grid(&bvh, radius).unwrap();
            assert!(g.slots.len() <= (2 * n).max(1) || g.cell[0] >= radius / 2.0);
            // Leaf-order positions under a slot.
            let parent = parent_slots(&bvh);
            let under = |slot: u32| -> Vec<u32> {
                if slot == NO_ENTRY {
                    return vec![];
                }
                let start = parent.iter().position(|&c| c == slot).unwrap();
                let mut out = vec![];
                let mut stack = vec![start];
                while let Some(k) = stack.pop() {
                    let nd = &bvh.nodes[k];
                    if nd.count > 0 {
                        out.extend(&bvh.prim_index[nd.first as usize..(nd.first + nd.count) as usize]);
                    } else {
                        stack.extend([k + 1, nd.first as usize]);
                    }
                }
                out
            };
            let (mut inside, mut deep, mut held) = (0, 0, 0);
            for q in 0..2000u32 {
                let r = crate::rng::rand4(6, q, 0, 0);
                let p = [-0.4 + 1.8 * r[0], -0.4 + 1.8 * r[1]];
                let near: Vec<u32> = (0..n as u32)
                    .filter(|&i| {
                        let b = boxes[i as usize];
                        let dx = (b[0] - p[0]).max(p[0] - b[3]).max(0.0);
                        let dy = (b[1] - p[1]).max(p[1] - b[4]).max(0.0);
                        (dx * dx + dy * dy).sqrt() <= radius
                    })
                    .collect();
                let c = [((p[0] - g.origin[0]) / g.cell[0]).floor(), ((p[1] - g.origin[1]) / g.cell[1]).floor()];
                if c[0] < 0.0 || c[1] < 0.0 || c[0] >= g.dims[0] as f32 || c[1] >= g.dims[1] as f32 {
                    assert!(near.is_empty(), "point {p:?} outside the grid has {} near", near.len());
                    continue;
                }
                let entry = g.slots[c[1] as usize * g.dims[0] as usize + c[0] as usize];
                let sub: Vec<u32> = entry.iter().flat_map(|&c| under(c)).collect();
                inside += 1;
                deep += usize::from(entry[0] != 0 || entry[1] != NO_ENTRY);
                held += sub.len();
                for i in near {
                    assert!(sub.contains(&i), "n {n}: prim {i} near {p:?} is not under entry {entry:x?}");
                }
            }
            // The grid is worth having: entries hold a small part of the tree.
            if n >= 3000 && radius < 0.1 {
                assert!(deep * 10 >= inside * 9, "only {deep} of {inside} entries below the root");
                assert!(held < inside * n / 100, "entries hold {} primitives on average", held / inside);
            }
            eprintln!(
                "n {n} r {radius}: {inside} inside, {deep} below the root, {} prims held on average",
                held / inside.max(1)
            );
        }
    }
}
