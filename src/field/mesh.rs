//! Fields on meshes as CFD solvers write them: [`RawMesh`] is what the mesh
//! loaders return (points in 3D, linear polygons, one vector per point), and
//! [`Mesh`] is the 2D field flowmc samples, interpolated exactly on the mesh
//! as given: barycentric on triangles, bilinear on quadrilaterals (the
//! inverse of the quad's own bilinear map, so a quad of a structured grid
//! interpolates as the grid does), polygons of more corners fanned into
//! triangles from their first corner. Where no cell covers a point (holes,
//! the outside of a non-rectangular domain) the field is undefined.
//!
//! Point location is a flat bin grid over the bounding box, about one cell
//! per bin on average, each bin listing the cells whose boxes overlap it in
//! one compressed array: a query is one division and a short list of
//! exact tests. It is written here rather than taken from a crate because
//! the query sits in the innermost loop of every streamline step (four per
//! RK4 step), where an R-tree such as `rstar` walks a tree of boxes per
//! query and a bin grid costs one memory access before the tests
//! (measured in `mesh_placement_cost_against_grid`: see the closing note of
//! issue 21).

use glam::DVec2;

use super::{Domain, FieldError, VectorField, ZeroCandidate};

/// A loaded mesh before it is made 2D: `points` in 3D, `polygons` as
/// corner lists into `points` (`offsets[k]..offsets[k + 1]` in `corners`),
/// `vectors` per point with `components` (2 or 3) meaningful entries.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RawMesh {
    pub points: Vec<[f64; 3]>,
    pub corners: Vec<u32>,
    pub offsets: Vec<usize>,
    pub vectors: Vec<[f64; 3]>,
    pub components: usize,
    /// The vector array's name, for reports.
    pub array: String,
}

impl RawMesh {
    pub fn polygons(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Appends another mesh (a block of a multiblock file), renumbering its corners.
    pub fn append(&mut self, other: RawMesh) -> Result<(), String> {
        let base = u32::try_from(self.points.len()).map_err(|_| "more than 4e9 points".to_string())?;
        if other.points.len() as u64 + base as u64 > u32::MAX as u64 {
            return Err("more than 4e9 points".into());
        }
        if self.offsets.is_empty() {
            self.offsets.push(0);
        }
        let start = self.corners.len();
        self.corners.extend(other.corners.iter().map(|c| c + base));
        self.offsets.extend(other.offsets.iter().skip(1).map(|o| o + start));
        self.points.extend(other.points);
        self.vectors.extend(other.vectors);
        self.components = self.components.max(other.components);
        if self.array.is_empty() {
            self.array = other.array;
        }
        Ok(())
    }

    /// Averages per-cell vectors to the points (each point gets the plain
    /// mean of the cells that use it, as ParaView's "Cell Data to Point
    /// Data" does). Points no cell uses get zero; they are never sampled.
    pub fn cell_to_point(points: usize, corners: &[u32], offsets: &[usize], cell: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let mut sum = vec![[0.0f64; 3]; points];
        let mut n = vec![0u32; points];
        for (k, v) in cell.iter().enumerate() {
            for &c in &corners[offsets[k]..offsets[k + 1]] {
                let c = c as usize;
                for a in 0..3 {
                    sum[c][a] += v[a];
                }
                n[c] += 1;
            }
        }
        for (s, n) in sum.iter_mut().zip(&n) {
            if *n > 0 {
                for v in s.iter_mut() {
                    *v /= *n as f64;
                }
            }
        }
        sum
    }
}

/// A triangle: its first corner, the inverse of its edge matrix (for
/// barycentric coordinates) and its corners' indices.
#[derive(Clone, Copy, Debug)]
struct Tri {
    a: DVec2,
    inv: [f64; 4],
    /// The corners' vectors, kept inline: one record per test, no indirection.
    val: [DVec2; 3],
}

/// A convex quadrilateral, corners counter-clockwise.
#[derive(Clone, Copy, Debug)]
struct Quad {
    p: [DVec2; 4],
    val: [DVec2; 4],
}

/// A bin entry: the cell's box (rounded outwards to f32, a test that
/// touches only the bin's own list) and its id.
#[derive(Clone, Copy, Debug)]
struct Entry {
    lo: [f32; 2],
    hi: [f32; 2],
    id: u32,
}

/// The most bin entries a cell may have on average.
const MAX_ENTRIES_PER_CELL: u64 = 256;

/// Bin entries with this bit set are quads.
const QUAD_BIT: u32 = 1 << 31;

/// A 2D field on a mesh of triangles and quadrilaterals.
#[derive(Clone, Debug)]
pub struct Mesh {
    domain: Domain,
    /// Tells this mesh's entry in the per-thread last-cell hint from another's.
    id: u64,
    tris: Vec<Tri>,
    quads: Vec<Quad>,
    /// Bin grid: `nb` bins, bin (i, j) lists `cells[start[j * nb.0 + i]..start[.. + 1]]`.
    nb: [usize; 2],
    bin: DVec2,
    start: Vec<u32>,
    cells: Vec<Entry>,
    /// Cells dropped for having no area.
    pub degenerate: usize,
    /// Cells as read (triangles + quads after fanning polygons).
    pub cell_count: usize,
    /// The plane the mesh lay in, as read ("z = 0", ...), for reports.
    pub plane: String,
}

static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

thread_local! {
    /// The cell that answered this thread's last query, and its mesh:
    /// streamline steps and image rows ask about nearby points one after
    /// another, so the last cell usually holds the next point too.
    static HINT: std::cell::Cell<(u64, u32)> = const { std::cell::Cell::new((0, 0)) };
}

/// Bins per cell of the point location: 1, about 5 entries a bin on a
/// jittered lattice (4, bins of half a cell side with 3 to 4 entries, placed
/// 10 to 20 % slower: a query's cost is its cache misses, not its tests).
const BINS_PER_CELL: f64 = 1.0;

/// Relative tolerance of the inside tests (points on an edge belong to both cells).
const EPS: f64 = 1e-9;

/// `v` as f32, moved at least one ulp in the direction `sign` (box bounds
/// that still hold the f64 box).
fn outward(v: f64, sign: f32) -> f32 {
    let f = v as f32;
    f + sign * (f.abs() * f32::EPSILON + f32::MIN_POSITIVE)
}

fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl Mesh {
    /// Makes a loaded mesh 2D and builds its point location. The mesh must
    /// lie in a plane normal to x, y or z (3-component vectors keep their
    /// in-plane components; 2-component ones need the z plane); every value a
    /// cell uses must be finite and not all may be zero.
    pub fn new(path: &std::path::Path, raw: RawMesh) -> Result<Mesh, FieldError> {
        let err = |m: String| FieldError::file(path, m);
        let used = {
            let mut u = vec![false; raw.points.len()];
            for &c in &raw.corners {
                if let Some(x) = u.get_mut(c as usize) {
                    *x = true;
                } else {
                    return Err(err(format!("a cell uses point {c}, past the {} points", raw.points.len())));
                }
            }
            u
        };
        if raw.polygons() == 0 || !used.iter().any(|&u| u) {
            return Err(err("the mesh has no 2D cells (triangles, quads or polygons)".into()));
        }
        if raw.vectors.len() != raw.points.len() {
            return Err(err(format!("{} vectors for {} points", raw.vectors.len(), raw.points.len())));
        }
        // The plane: the axis along which every used point has the same coordinate.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for (p, _) in raw.points.iter().zip(&used).filter(|(_, u)| **u) {
            for a in 0..3 {
                if !p[a].is_finite() {
                    return Err(err(format!("point ({}, {}, {}) is not finite", p[0], p[1], p[2])));
                }
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let ext = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let flat = |a: usize| hi[a] - lo[a] <= 1e-9 * ext;
        let normal = if flat(2) {
            2
        } else if flat(0) {
            0
        } else if flat(1) {
            1
        } else {
            return Err(err(format!(
                "the mesh is not planar: its points span x {:.6}..{:.6}, y {:.6}..{:.6}, z {:.6}..{:.6} \
                 (flowmc reads 2D meshes: slice 3D data first, e.g. ParaView's Slice filter)",
                lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
            )));
        };
        if normal != 2 && raw.components < 3 {
            return Err(err(format!(
                "the mesh lies in the plane {} = {}, but its vectors have 2 components (3 needed off the z plane)",
                ["x", "y", "z"][normal],
                lo[normal]
            )));
        }
        let axes = match normal {
            2 => [0, 1],
            0 => [1, 2],
            _ => [0, 2],
        };
        let plane = format!("{} = {}", ["x", "y", "z"][normal], lo[normal]);
        let domain = Domain::new(lo[axes[0]], lo[axes[1]], hi[axes[0]], hi[axes[1]]);
        if !(domain.width() > 0.0 && domain.height() > 0.0) {
            return Err(err(format!(
                "the mesh has zero area: its points span {}..{} by {}..{} in its plane",
                domain.xmin, domain.xmax, domain.ymin, domain.ymax
            )));
        }
        domain.check().map_err(|m| err(format!("the mesh's extent: {m}")))?;
        let pts: Vec<DVec2> = raw.points.iter().map(|p| DVec2::new(p[axes[0]], p[axes[1]])).collect();
        let values: Vec<DVec2> = raw.vectors.iter().map(|v| DVec2::new(v[axes[0]], v[axes[1]])).collect();
        for (k, v) in values.iter().enumerate() {
            if used[k] && !v.is_finite() {
                let p = pts[k];
                return Err(err(format!("value ({}, {}) at point {k} ({}, {}) is not finite", v.x, v.y, p.x, p.y)));
            }
        }
        if values.iter().zip(&used).all(|(v, u)| !u || *v == DVec2::ZERO) {
            return Err(err("the field is zero everywhere".into()));
        }
        let scale = domain.width().max(domain.height());
        let mut tris = Vec::new();
        let mut quads = Vec::new();
        let mut degenerate = 0;
        let tri = |i: [u32; 3], tris: &mut Vec<(Tri, (DVec2, DVec2))>, degenerate: &mut usize| {
            let (a, b, c) = (pts[i[0] as usize], pts[i[1] as usize], pts[i[2] as usize]);
            let (e, f) = (b - a, c - a);
            let det = cross(e, f);
            if det.abs() <= 1e-14 * scale * scale {
                *degenerate += 1;
                return;
            }
            let val = i.map(|k| values[k as usize]);
            let bbox = (a.min(b).min(c), a.max(b).max(c));
            tris.push((Tri { a, inv: [f.y / det, -f.x / det, -e.y / det, e.x / det], val }, bbox));
        };
        for k in 0..raw.polygons() {
            let poly = &raw.corners[raw.offsets[k]..raw.offsets[k + 1]];
            match poly.len() {
                0..=2 => degenerate += 1,
                3 => tri([poly[0], poly[1], poly[2]], &mut tris, &mut degenerate),
                4 => {
                    let mut idx = [poly[0], poly[1], poly[2], poly[3]];
                    let mut p = idx.map(|i| pts[i as usize]);
                    let turns: Vec<f64> = (0..4).map(|i| cross(p[(i + 1) % 4] - p[i], p[(i + 2) % 4] - p[i])).collect();
                    let tol = 1e-12 * scale * scale;
                    if turns.iter().all(|&t| t > tol) || turns.iter().all(|&t| t < -tol) {
                        if turns[0] < 0.0 {
                            idx.swap(1, 3);
                            p.swap(1, 3);
                        }
                        quads.push(Quad { p, val: idx.map(|k| values[k as usize]) });
                    } else {
                        // Not strictly convex: split along the diagonal that lies inside.
                        let (d0, d1) = (turns[0] * turns[2], turns[1] * turns[3]);
                        if d1 >= d0 {
                            tri([idx[0], idx[1], idx[2]], &mut tris, &mut degenerate);
                            tri([idx[0], idx[2], idx[3]], &mut tris, &mut degenerate);
                        } else {
                            tri([idx[1], idx[2], idx[3]], &mut tris, &mut degenerate);
                            tri([idx[1], idx[3], idx[0]], &mut tris, &mut degenerate);
                        }
                    }
                }
                _ => {
                    for w in 1..poly.len() - 1 {
                        tri([poly[0], poly[w], poly[w + 1]], &mut tris, &mut degenerate);
                    }
                }
            }
        }
        let (tris, tri_box): (Vec<Tri>, Vec<(DVec2, DVec2)>) = tris.into_iter().unzip();
        let cell_count = tris.len() + quads.len();
        if cell_count == 0 {
            return Err(err(format!("all {degenerate} cells of the mesh have zero area")));
        }
        if cell_count >= QUAD_BIT as usize {
            return Err(err(format!("{cell_count} cells: at most 2^31 are supported")));
        }
        // Bins of about the mean cell area.
        let area = domain.width() * domain.height();
        let want = (BINS_PER_CELL * cell_count as f64).clamp(1.0, 16e6);
        let side = (area / want).sqrt();
        let nb = [
            ((domain.width() / side).ceil() as usize).clamp(1, 8192),
            ((domain.height() / side).ceil() as usize).clamp(1, 8192),
        ];
        let bin = DVec2::new(domain.width() / nb[0] as f64, domain.height() / nb[1] as f64);
        let range = |lo: DVec2, hi: DVec2| -> [usize; 4] {
            let f = |v: f64, o: f64, s: f64, n: usize| (((v - o) / s).floor().max(0.0) as usize).min(n - 1);
            [
                f(lo.x, domain.xmin, bin.x, nb[0]),
                f(lo.y, domain.ymin, bin.y, nb[1]),
                f(hi.x, domain.xmin, bin.x, nb[0]),
                f(hi.y, domain.ymin, bin.y, nb[1]),
            ]
        };
        // Cells in Morton order of their box centres, so that neighbours in
        // space are neighbours in memory (a query's cost is its cache misses).
        let morton = |lo: DVec2, hi: DVec2| {
            let c = (lo + hi) * 0.5 - domain.min();
            let q = |v: f64, s: f64| ((v / s).clamp(0.0, 1.0) * 65535.0) as u32;
            let spread = |mut x: u32| {
                x = (x | (x << 8)) & 0x00ff_00ff;
                x = (x | (x << 4)) & 0x0f0f_0f0f;
                x = (x | (x << 2)) & 0x3333_3333;
                (x | (x << 1)) & 0x5555_5555
            };
            spread(q(c.x, domain.width())) | (spread(q(c.y, domain.height())) << 1)
        };
        let mut order: Vec<(u32, usize)> = tri_box.iter().map(|b| morton(b.0, b.1)).zip(0..).collect();
        order.sort_unstable();
        let tris: Vec<Tri> = order.iter().map(|&(_, k)| tris[k]).collect();
        let tri_box: Vec<(DVec2, DVec2)> = order.iter().map(|&(_, k)| tri_box[k]).collect();
        let quad_box =
            |q: &Quad| (q.p[0].min(q.p[1]).min(q.p[2]).min(q.p[3]), q.p[0].max(q.p[1]).max(q.p[2]).max(q.p[3]));
        let mut order: Vec<(u32, usize)> = quads
            .iter()
            .map(|q| {
                let b = quad_box(q);
                morton(b.0, b.1)
            })
            .zip(0..)
            .collect();
        order.sort_unstable();
        let quads: Vec<Quad> = order.iter().map(|&(_, k)| quads[k]).collect();
        let pad = DVec2::splat(EPS * scale);
        let boxes: Vec<(u32, (DVec2, DVec2))> = tri_box
            .iter()
            .enumerate()
            .map(|(k, t)| (k as u32, (t.0 - pad, t.1 + pad)))
            .chain(quads.iter().enumerate().map(|(k, q)| {
                let (lo, hi) = quad_box(q);
                (k as u32 | QUAD_BIT, (lo - pad, hi + pad))
            }))
            .collect();
        // Entries: at most MAX_ENTRIES_PER_CELL a cell on average (a mesh of
        // cells that each cover much of the domain is refused, not indexed
        // in quadratic time and memory).
        let total: u64 = boxes
            .iter()
            .map(|(_, (lo, hi))| {
                let r = range(*lo, *hi);
                ((r[2] - r[0] + 1) * (r[3] - r[1] + 1)) as u64
            })
            .sum();
        if total > MAX_ENTRIES_PER_CELL * cell_count as u64 {
            return Err(err(format!(
                "the mesh's cells overlap too much to index: {total} bin entries for {cell_count} cells \
                 (cells much larger than the mean, or overlapping)"
            )));
        }
        let mut count = vec![0u32; nb[0] * nb[1] + 1];
        for (_, (lo, hi)) in &boxes {
            let r = range(*lo, *hi);
            for j in r[1]..=r[3] {
                for i in r[0]..=r[2] {
                    count[j * nb[0] + i + 1] += 1;
                }
            }
        }
        let mut run = 0u32;
        for c in count.iter_mut() {
            run += *c;
            *c = run;
        }
        let start = count;
        let mut fill = start.clone();
        let mut cells = vec![Entry { lo: [0.0; 2], hi: [0.0; 2], id: 0 }; total as usize];
        for (id, (lo, hi)) in &boxes {
            let r = range(*lo, *hi);
            let e = Entry {
                lo: [outward(lo.x, -1.0), outward(lo.y, -1.0)],
                hi: [outward(hi.x, 1.0), outward(hi.y, 1.0)],
                id: *id,
            };
            for j in r[1]..=r[3] {
                for i in r[0]..=r[2] {
                    let b = j * nb[0] + i;
                    cells[fill[b] as usize] = e;
                    fill[b] += 1;
                }
            }
        }
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Ok(Mesh { domain, id, tris, quads, nb, bin, start, cells, degenerate, cell_count, plane })
    }

    /// The value at `p` if triangle `t` holds it.
    fn in_tri(&self, t: &Tri, p: DVec2) -> Option<DVec2> {
        let d = p - t.a;
        let l1 = t.inv[0] * d.x + t.inv[1] * d.y;
        let l2 = t.inv[2] * d.x + t.inv[3] * d.y;
        let l0 = 1.0 - l1 - l2;
        if l0 < -EPS || l1 < -EPS || l2 < -EPS {
            return None;
        }
        Some(t.val[0] * l0 + t.val[1] * l1 + t.val[2] * l2)
    }

    /// The value at `p` if quad `q` holds it: the inverse of the bilinear map.
    fn in_quad(&self, q: &Quad, p: DVec2) -> Option<DVec2> {
        let [a, b, c, d] = q.p;
        let size = (c - a).length().max((d - b).length());
        for i in 0..4 {
            let (s, e) = (q.p[i], q.p[(i + 1) % 4]);
            if cross(e - s, p - s) < -EPS * size * (e - s).length() {
                return None;
            }
        }
        let (u, v) = inverse_bilinear(a, b, c, d, p);
        let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
        let w = q.val;
        Some(w[0] * ((1.0 - u) * (1.0 - v)) + w[1] * (u * (1.0 - v)) + w[2] * (u * v) + w[3] * ((1.0 - u) * v))
    }

    /// The value at `p` if cell `id` (a bin entry) holds it.
    fn in_cell(&self, id: u32, p: DVec2) -> Option<DVec2> {
        if id & QUAD_BIT != 0 {
            self.in_quad(&self.quads[(id & !QUAD_BIT) as usize], p)
        } else {
            self.in_tri(&self.tris[id as usize], p)
        }
    }

    /// Triangles and quadrilaterals, for reports.
    pub fn cells(&self) -> [usize; 2] {
        [self.tris.len(), self.quads.len()]
    }

    /// Mean bin entries per bin (the cells a query tests at most, on average).
    pub fn bin_load(&self) -> f64 {
        self.cells.len() as f64 / (self.nb[0] * self.nb[1]) as f64
    }
}

/// (u, v) with `a + (b − a)u + (d − a)v + (a − b + c − d)uv = p`: the root of
/// the quadratic in v nearest the unit square, then u from the larger
/// denominator, refined by two Newton steps.
fn inverse_bilinear(a: DVec2, b: DVec2, c: DVec2, d: DVec2, p: DVec2) -> (f64, f64) {
    let (e, f, g, h) = (b - a, d - a, a - b + c - d, p - a);
    let k2 = cross(g, f);
    let k1 = cross(e, f) + cross(h, g);
    let k0 = cross(h, e);
    let u_of = |v: f64| {
        let den = e + g * v;
        let num = h - f * v;
        if den.x.abs() > den.y.abs() { num.x / den.x } else { num.y / den.y }
    };
    let dist = |u: f64, v: f64| (u - u.clamp(0.0, 1.0)).abs() + (v - v.clamp(0.0, 1.0)).abs();
    let (mut u, mut v);
    if k2.abs() <= 1e-12 * k1.abs().max(f64::MIN_POSITIVE) {
        v = -k0 / k1;
        u = u_of(v);
    } else {
        let w = (k1 * k1 - 4.0 * k0 * k2).max(0.0).sqrt();
        let v1 = (-k1 - w) / (2.0 * k2);
        let v2 = (-k1 + w) / (2.0 * k2);
        let (u1, u2) = (u_of(v1), u_of(v2));
        (u, v) = if dist(u1, v1) <= dist(u2, v2) { (u1, v1) } else { (u2, v2) };
    }
    for _ in 0..2 {
        let r = a + e * u + f * v + g * (u * v) - p;
        let ju = e + g * v;
        let jv = f + g * u;
        let det = cross(ju, jv);
        if det.abs() < f64::MIN_POSITIVE || !det.is_finite() {
            break;
        }
        u -= cross(r, jv) / det;
        v -= cross(ju, r) / det;
    }
    (u, v)
}

impl VectorField for Mesh {
    fn domain(&self) -> Domain {
        self.domain
    }

    fn sample(&self, p: DVec2) -> Option<DVec2> {
        if !self.domain.contains(p) {
            return None;
        }
        let (mesh, last) = HINT.get();
        if mesh == self.id
            && let Some(v) = self.in_cell(last, p)
        {
            return Some(v);
        }
        let d = &self.domain;
        let i = (((p.x - d.xmin) / self.bin.x) as usize).min(self.nb[0] - 1);
        let j = (((p.y - d.ymin) / self.bin.y) as usize).min(self.nb[1] - 1);
        let b = j * self.nb[0] + i;
        let (x, y) = (p.x as f32, p.y as f32);
        for e in &self.cells[self.start[b] as usize..self.start[b + 1] as usize] {
            if x < e.lo[0] || x > e.hi[0] || y < e.lo[1] || y > e.hi[1] {
                continue;
            }
            if let Some(v) = self.in_cell(e.id, p) {
                HINT.set((self.id, e.id));
                return Some(v);
            }
        }
        None
    }

    /// Cell by cell: each bin's nodes are tested against the bin's own
    /// entries only, so every (node, cell) pair is tested at most once; the
    /// first cell that holds a node gives its value, as in `sample`.
    fn sample_lattice(&self, xs: &[f64], ys: &[f64]) -> Vec<Option<DVec2>> {
        let mut out = vec![None; xs.len() * ys.len()];
        let d = &self.domain;
        // Runs of nodes per bin column / row: (bin, first node, end).
        let runs = |a: &[f64], lo: f64, hi: f64, step: f64, n: usize| {
            let mut r: Vec<(usize, usize, usize)> = Vec::new();
            for (k, &v) in a.iter().enumerate() {
                if !(v >= lo && v <= hi) {
                    continue;
                }
                let b = (((v - lo) / step) as usize).min(n - 1);
                match r.last_mut() {
                    Some(last) if last.0 == b && last.2 == k => last.2 = k + 1,
                    _ => r.push((b, k, k + 1)),
                }
            }
            r
        };
        let cols = runs(xs, d.xmin, d.xmax, self.bin.x, self.nb[0]);
        let rows = runs(ys, d.ymin, d.ymax, self.bin.y, self.nb[1]);
        for &(bj, j0, j1) in &rows {
            for &(bi, i0, i1) in &cols {
                let b = bj * self.nb[0] + bi;
                for e in &self.cells[self.start[b] as usize..self.start[b + 1] as usize] {
                    let (lo, hi) = ((e.lo[0] as f64, e.lo[1] as f64), (e.hi[0] as f64, e.hi[1] as f64));
                    let i_lo = i0 + xs[i0..i1].partition_point(|&x| x < lo.0);
                    let i_hi = i0 + xs[i0..i1].partition_point(|&x| x <= hi.0);
                    let j_lo = j0 + ys[j0..j1].partition_point(|&y| y < lo.1);
                    let j_hi = j0 + ys[j0..j1].partition_point(|&y| y <= hi.1);
                    for j in j_lo..j_hi {
                        for i in i_lo..i_hi {
                            let o = &mut out[j * xs.len() + i];
                            if o.is_none() {
                                *o = self.in_cell(e.id, DVec2::new(xs[i], ys[j]));
                            }
                        }
                    }
                }
            }
        }
        out
    }

    /// Per cell: a triangle's linear zero when it lies inside (with a
    /// margin); a quad's from its two triangles, or its centre when its
    /// corner values change sign without either triangle holding a zero.
    fn zero_candidates(&self, offset: DVec2) -> Option<(Vec<ZeroCandidate>, f64)> {
        let mut out = Vec::new();
        let mut grad = 0.0f64;
        let signs = |w: &[DVec2]| {
            let strict = |f: fn(&DVec2) -> f64| w.iter().all(|v| f(v) > 0.0) || w.iter().all(|v| f(v) < 0.0);
            !(strict(|v| v.x) || strict(|v| v.y))
        };
        // The zero of the linear interpolant on corners c, values w (barycentric margin 1e-6).
        let linear = |c: [DVec2; 3], w: [DVec2; 3]| -> Option<DVec2> {
            let (a, b) = (w[1] - w[0], w[2] - w[0]);
            let det = cross(a, b);
            if det == 0.0 || !det.is_finite() {
                return None;
            }
            let l1 = cross(-w[0], b) / det;
            let l2 = cross(a, -w[0]) / det;
            let m = 1e-6;
            (l1 >= -m && l2 >= -m && l1 + l2 <= 1.0 + m).then(|| c[0] + (c[1] - c[0]) * l1 + (c[2] - c[0]) * l2)
        };
        let boxed = |c: &[DVec2], guess: DVec2| {
            let lo = c.iter().copied().reduce(DVec2::min).unwrap();
            let hi = c.iter().copied().reduce(DVec2::max).unwrap();
            ZeroCandidate { guess, origin: lo, size: hi - lo }
        };
        for t in &self.tris {
            let d = 1.0 / (t.inv[0] * t.inv[3] - t.inv[1] * t.inv[2]);
            let e = DVec2::new(t.inv[3], -t.inv[2]) * d;
            let f = DVec2::new(-t.inv[1], t.inv[0]) * d;
            let c = [t.a, t.a + e, t.a + f];
            let w = t.val.map(|v| v - offset);
            grad = grad.max((w[1] - w[0]).length() / e.length()).max((w[2] - w[0]).length() / f.length());
            if signs(&w)
                && let Some(g) = linear(c, w)
            {
                out.push(boxed(&c, g));
            }
        }
        for q in &self.quads {
            let w = q.val.map(|v| v - offset);
            for k in 0..4 {
                let l = (q.p[(k + 1) % 4] - q.p[k]).length();
                grad = grad.max((w[(k + 1) % 4] - w[k]).length() / l);
            }
            if !signs(&w) {
                continue;
            }
            let mut any = false;
            for (i, j, k) in [(0, 1, 2), (0, 2, 3)] {
                if let Some(g) = linear([q.p[i], q.p[j], q.p[k]], [w[i], w[j], w[k]]) {
                    out.push(boxed(&q.p, g));
                    any = true;
                }
            }
            if !any {
                out.push(boxed(&q.p, (q.p[0] + q.p[1] + q.p[2] + q.p[3]) * 0.25));
            }
        }
        Some((out, grad))
    }

    /// About as many search cells as the mesh has cells, shaped like the domain.
    fn topology_cells(&self) -> [usize; 2] {
        let n = (self.cell_count as f64).clamp(256.0, 4e6);
        let aspect = self.domain.width() / self.domain.height();
        let nx = (n * aspect).sqrt().round().clamp(16.0, 4096.0) as usize;
        let ny = (n / aspect).sqrt().round().clamp(16.0, 4096.0) as usize;
        [nx, ny]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn linear(p: [f64; 3]) -> [f64; 3] {
        [2.0 * p[0] - p[1] + 0.5, p[0] + 3.0 * p[1] - 1.0, 0.0]
    }

    /// A structured nx × ny lattice, jittered, as quads or split into triangles.
    fn lattice(nx: usize, ny: usize, quads: bool, jitter: f64) -> RawMesh {
        let mut m = RawMesh { components: 2, offsets: vec![0], ..Default::default() };
        for j in 0..ny {
            for i in 0..nx {
                let interior = i > 0 && j > 0 && i + 1 < nx && j + 1 < ny;
                let s = if interior { jitter * (((i * 7 + j * 13) % 5) as f64 - 2.0) / 4.0 } else { 0.0 };
                let p = [i as f64 / (nx - 1) as f64 * 3.0 + s * 0.3, j as f64 / (ny - 1) as f64 * 2.0 - s * 0.2, 0.0];
                m.points.push(p);
                m.vectors.push(linear(p));
            }
        }
        let id = |i: usize, j: usize| (j * nx + i) as u32;
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
                if quads {
                    m.corners.extend(q);
                    m.offsets.push(m.corners.len());
                } else {
                    for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                        m.corners.extend(t);
                        m.offsets.push(m.corners.len());
                    }
                }
            }
        }
        m
    }

    #[test]
    fn triangles_and_quads_reproduce_linear_fields() {
        for quads in [false, true] {
            let m = Mesh::new(Path::new("m.vtu"), lattice(9, 7, quads, 0.3)).unwrap();
            assert_eq!(m.domain(), Domain::new(0.0, 0.0, 3.0, 2.0));
            for k in 0..500 {
                let p = DVec2::new((k as f64 * 0.618034).fract() * 3.0, (k as f64 * 0.754877).fract() * 2.0);
                let v = m.sample(p).unwrap_or_else(|| panic!("{p} not found (quads {quads})"));
                let w = linear([p.x, p.y, 0.0]);
                // Both are exact on linear fields: a quad's bilinear map of its
                // corners' positions carries a linear field's corner values.
                assert!((v - DVec2::new(w[0], w[1])).length() < 1e-9, "{p}: {v} vs {w:?} (quads {quads})");
            }
            assert_eq!(m.sample(DVec2::new(3.01, 1.0)), None);
        }
    }

    #[test]
    fn quads_interpolate_bilinearly_and_hit_corners() {
        // One unit square with corner values: the bilinear value at (0.25, 0.75).
        let mut m = RawMesh { components: 2, offsets: vec![0, 4], corners: vec![0, 1, 2, 3], ..Default::default() };
        m.points = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        m.vectors = vec![[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [5.0, 1.0, 0.0], [3.0, 0.0, 0.0]];
        let mesh = Mesh::new(Path::new("q.vtu"), m.clone()).unwrap();
        let (u, v) = (0.25, 0.75);
        let want = 1.0 * (1.0 - u) * (1.0 - v) + 2.0 * u * (1.0 - v) + 5.0 * u * v + 3.0 * (1.0 - u) * v;
        assert!((mesh.sample(DVec2::new(u, v)).unwrap().x - want).abs() < 1e-12);
        assert_eq!(mesh.sample(DVec2::new(1.0, 1.0)).unwrap(), DVec2::new(5.0, 1.0));
        // Clockwise corners give the same field.
        m.corners = vec![0, 3, 2, 1];
        let cw = Mesh::new(Path::new("q.vtu"), m).unwrap();
        assert!((cw.sample(DVec2::new(u, v)).unwrap().x - want).abs() < 1e-12);
        // A trapezoid: the inverse map is exact on its own bilinear map.
        let (a, b, c, d) = (DVec2::ZERO, DVec2::new(2.0, 0.0), DVec2::new(1.5, 1.0), DVec2::new(0.2, 0.8));
        for (u, v) in [(0.1, 0.9), (0.5, 0.5), (0.99, 0.01), (0.0, 0.0)] {
            let p = a + (b - a) * u + (d - a) * v + (a - b + c - d) * (u * v);
            let (su, sv) = inverse_bilinear(a, b, c, d, p);
            assert!((su - u).abs() < 1e-12 && (sv - v).abs() < 1e-12, "({u}, {v}) -> ({su}, {sv})");
        }
    }

    #[test]
    fn holes_are_undefined_and_planes_are_found() {
        // A 5x5 lattice of quads without its middle cell.
        let mut m = lattice(6, 6, true, 0.0);
        let mid = 2 * 5 + 2;
        let (a, b) = (m.offsets[mid], m.offsets[mid + 1]);
        m.corners.drain(a..b);
        let n = b - a;
        m.offsets.remove(mid + 1);
        for o in m.offsets.iter_mut().skip(mid + 1) {
            *o -= n;
        }
        let mesh = Mesh::new(Path::new("h.vtu"), m.clone()).unwrap();
        assert_eq!(mesh.sample(DVec2::new(1.5, 1.0)), None);
        assert!(mesh.sample(DVec2::new(0.3, 0.3)).is_some());
        // The same mesh on the plane y = 4 (x, z in-plane) with 3 components.
        let mut xz = m.clone();
        for (p, v) in xz.points.iter_mut().zip(xz.vectors.iter_mut()) {
            *p = [p[0], 4.0, p[1]];
            *v = [v[0], 7.0, v[1]];
        }
        xz.components = 3;
        let mesh = Mesh::new(Path::new("h.vtu"), xz.clone()).unwrap();
        assert_eq!(mesh.plane, "y = 4");
        let w = linear([0.3, 0.3, 0.0]);
        assert!((mesh.sample(DVec2::new(0.3, 0.3)).unwrap() - DVec2::new(w[0], w[1])).length() < 1e-9);
        xz.components = 2;
        assert!(Mesh::new(Path::new("h.vtu"), xz.clone()).unwrap_err().to_string().contains("2 components"));
        xz.points[3][1] = 4.5;
        let e = Mesh::new(Path::new("h.vtu"), xz).unwrap_err().to_string();
        assert!(e.starts_with("h.vtu: the mesh is not planar"), "{e}");
    }

    #[test]
    fn bad_meshes_are_refused_with_the_file_named() {
        let p = Path::new("bad.vtu");
        let mut m = lattice(3, 3, false, 0.0);
        m.vectors.iter_mut().for_each(|v| *v = [0.0; 3]);
        assert!(Mesh::new(p, m).unwrap_err().to_string().contains("zero everywhere"));
        let mut m = lattice(3, 3, false, 0.0);
        m.vectors[4] = [f64::NAN, 0.0, 0.0];
        assert!(Mesh::new(p, m).unwrap_err().to_string().contains("not finite"));
        let mut m = lattice(3, 3, false, 0.0);
        m.corners[0] = 99;
        assert!(Mesh::new(p, m).unwrap_err().to_string().contains("point 99"));
        let m = RawMesh { offsets: vec![0], ..lattice(3, 3, false, 0.0) };
        assert!(Mesh::new(p, m).unwrap_err().to_string().contains("no 2D cells"));
        // All cells collinear.
        let m = RawMesh {
            points: vec![[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [3.0, 3.0, 0.0]],
            vectors: vec![[1.0, 0.0, 0.0]; 4],
            corners: vec![0, 1, 2, 1, 2, 3],
            offsets: vec![0, 3, 6],
            components: 2,
            array: String::new(),
        };
        assert!(Mesh::new(p, m).unwrap_err().to_string().contains("zero area"));
    }

    #[test]
    fn lattice_sampling_equals_point_sampling() {
        let mut m = lattice(13, 9, false, 0.35);
        // A hole, so that some nodes are outside every cell.
        m.offsets.truncate(60);
        let mesh = Mesh::new(Path::new("l.vtu"), m).unwrap();
        let xs: Vec<f64> = (0..57).map(|i| -0.1 + 3.2 * i as f64 / 56.0).collect();
        let ys: Vec<f64> = (0..41).map(|j| -0.05 + 2.1 * j as f64 / 40.0).collect();
        let grid = mesh.sample_lattice(&xs, &ys);
        let mut holes = 0;
        for (j, &y) in ys.iter().enumerate() {
            for (i, &x) in xs.iter().enumerate() {
                let (a, b) = (grid[j * xs.len() + i], mesh.sample(DVec2::new(x, y)));
                assert_eq!(a.is_some(), b.is_some(), "({x}, {y})");
                if let (Some(a), Some(b)) = (a, b) {
                    // A node on a shared edge may take either cell: the same value to rounding.
                    assert!((a - b).length() < 1e-9, "({x}, {y}): {a} vs {b}");
                }
                holes += a.is_none() as usize;
            }
        }
        assert!(holes > 100, "{holes}");
    }

    #[test]
    fn cell_data_averages_to_points() {
        let corners = [0u32, 1, 2, 1, 2, 3];
        let offsets = [0usize, 3, 6];
        let v = RawMesh::cell_to_point(5, &corners, &offsets, &[[1.0, 0.0, 0.0], [3.0, 2.0, 0.0]]);
        assert_eq!(v, vec![[1.0, 0.0, 0.0], [2.0, 1.0, 0.0], [2.0, 1.0, 0.0], [3.0, 2.0, 0.0], [0.0; 3]]);
    }

    #[test]
    fn multiblock_append_renumbers() {
        let mut a = lattice(3, 3, true, 0.0);
        let mut b = lattice(3, 3, true, 0.0);
        for p in b.points.iter_mut() {
            p[0] += 3.0;
        }
        let n = a.points.len() as u32;
        let cells = a.polygons() + b.polygons();
        a.append(b).unwrap();
        assert_eq!(a.polygons(), cells);
        assert_eq!(a.corners[a.offsets[4]], n);
        let m = Mesh::new(Path::new("m.vtm"), a).unwrap();
        assert_eq!(m.domain(), Domain::new(0.0, 0.0, 6.0, 2.0));
        assert!(m.sample(DVec2::new(4.5, 1.0)).is_some());
    }
}
