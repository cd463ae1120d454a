//! The grid solver on the CPU: what `[grid] solver = "auto"` runs on CPU
//! devices (lavapipe), where it is faster than the compute shaders (see
//! `super`), and the solver the GPU's is tested against (tests/it/grid.rs).
//! Both start from the crossings found once for all heights
//! ([`Tables`]); the per-height cut finding from the pieces closed at the
//! slice's bottom (`find_cuts`, `cell_values`, f64 geometry) is kept as
//! the test oracle of the tables. Threads (rayon) share the rows of every
//! sweep, product and restriction; a half sweep writes its colour to a
//! scratch row and copies it in (no shared mutable rows); dot products sum
//! fixed chunks in order, so the image does not depend on the threads.

use super::{
    COARSE_SCALE, COARSEST_NODES, COARSEST_SWEEPS, Grid, GridFigures, GridSettings, MAX_ITERATIONS, MIN_THETA, Piece,
    Problem, far_area, slice,
};
use rayon::prelude::*;

use super::gpu::Tables;
use crate::streamlines::Streamlines;

/// Direction indices of the per-node crossing tables.
const EAST: usize = 0;
const WEST: usize = 1;
const NORTH: usize = 2; // row j − 1
const SOUTH: usize = 3; // row j + 1

/// The nearest crossing of each node's four edges: fraction of the edge,
/// gray, and the share of the level's height slice at which the crossing
/// point is closed.
struct Cuts {
    theta: [Vec<f32>; 4],
    gray: [Vec<f32>; 4],
    closed: [Vec<f32>; 4],
}

impl Cuts {
    fn new(n: usize) -> Cuts {
        Cuts {
            theta: std::array::from_fn(|_| vec![f32::INFINITY; n]),
            gray: std::array::from_fn(|_| vec![0.0; n]),
            closed: std::array::from_fn(|_| vec![0.0; n]),
        }
    }

    #[cfg(test)]
    fn offer(&mut self, d: usize, n: usize, theta: f64, gray: f64, closed: f64) {
        if (theta as f32) < self.theta[d][n] {
            self.theta[d][n] = theta as f32;
            self.gray[d][n] = gray as f32;
            self.closed[d][n] = closed as f32;
        }
    }
}

/// Every edge crossing of `pieces`, nearest per node and direction; a
/// crossing whose fade is f is closed for the share clamp((f − lo) / (hi −
/// lo)) of the height slice [lo, hi) (`slice`; `None`: always closed).
#[cfg(test)]
fn find_cuts(g: &Grid, pieces: &[Piece], slice: Option<(f64, f64)>) -> Cuts {
    use super::for_each_crossing;
    let mut cuts = Cuts::new(g.nx * g.ny);
    for pc in pieces {
        let share = |t: f64| slice.map_or(1.0, |(lo, hi)| ((pc.fade(t) - lo) / (hi - lo)).clamp(0.0, 1.0));
        for_each_crossing(g, pc, |c| {
            let n = c.edge / 2;
            let closed = share(c.t);
            if c.edge % 2 == 0 {
                cuts.offer(EAST, n, c.f, c.gray_first, closed);
                cuts.offer(WEST, n + 1, 1.0 - c.f, c.gray_second, closed);
            } else {
                cuts.offer(SOUTH, n, c.f, c.gray_first, closed);
                cuts.offer(NORTH, n + g.nx, 1.0 - c.f, c.gray_second, closed);
            }
        });
    }
    cuts
}

/// The same cuts from the crossings found once for all heights: per node
/// and direction the nearest crossing on the edge whose fade is above the
/// slice's bottom (what the GPU's assembly picks).
#[cfg(test)]
fn cuts_from_tables(g: &Grid, t: &Tables, slice: Option<(f64, f64)>) -> Cuts {
    let mut cuts = Cuts::new(g.nx * g.ny);
    fill_cuts(&mut cuts, g, t, slice);
    cuts
}

/// [`cuts_from_tables`] into `cuts` as the last height left them (only
/// the busy edges' entries are touched).
fn fill_cuts(cuts: &mut Cuts, g: &Grid, t: &Tables, slice: Option<(f64, f64)>) {
    let (lo, hi) = slice.map_or((-1.0f32, 0.0f32), |(a, b)| (a as f32, b as f32));
    let share = |f: f32| if slice.is_some() { ((f - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 1.0 };
    let open = |c: &&[f32; 4]| slice.is_none() || c[1] > lo;
    let ends = |e: usize| {
        let (a, b) = (e / 2, if e % 2 == 0 { e / 2 + 1 } else { e / 2 + g.nx });
        let (da, db) = if e % 2 == 0 { (EAST, WEST) } else { (SOUTH, NORTH) };
        (a, b, da, db)
    };
    for &e in &t.busy_edges {
        let (a, b, da, db) = ends(e as usize);
        cuts.theta[da][a] = f32::INFINITY;
        cuts.theta[db][b] = f32::INFINITY;
    }
    for &e in &t.busy_edges {
        let e = e as usize;
        let list = &t.crossings[t.edge_start[e] as usize..t.edge_start[e + 1] as usize];
        let (a, b, da, db) = ends(e);
        // Node a takes the nearest crossing from its end, node b from its.
        if let Some(c) = list.iter().find(open) {
            cuts.theta[da][a] = c[0];
            cuts.gray[da][a] = c[2];
            cuts.closed[da][a] = share(c[1]);
        }
        if let Some(c) = list.iter().rev().find(open) {
            cuts.theta[db][b] = 1.0 - c[0];
            cuts.gray[db][b] = c[3];
            cuts.closed[db][b] = share(c[1]);
        }
    }
}

/// The anti-aliasing of `cell_values` from the near-node candidates: per
/// node beside a closed piece, the change of its value (the far side's
/// gray weighted by the far area and the share), computed in parallel.
fn cell_corrections(g: &Grid, t: &Tables, segs: &[Piece], slice: Option<(f64, f64)>, u: &[f32]) -> Vec<(usize, f32)> {
    let bottom = slice.map_or(-1.0, |s| s.0);
    let (rx, ry) = (0.5 * g.hx, 0.5 * g.hy);
    (0..t.near_nodes.len())
        .into_par_iter()
        .with_min_len(256)
        .filter_map(|m| {
            let n = t.near_nodes[m] as usize;
            let (x, y) = g.pos(n % g.nx, n / g.nx);
            let mut best: Option<(f64, Piece, f64)> = None;
            for &k in &t.near_segments[t.near_start[m] as usize..t.near_start[m + 1] as usize] {
                let Some(pc) = segs[k as usize].closed_at(bottom) else { continue };
                let (dx, dy) = (pc.q.0 - pc.p.0, pc.q.1 - pc.p.1);
                let len2 = dx * dx + dy * dy;
                if len2 == 0.0 {
                    continue;
                }
                let tt = (((x - pc.p.0) * dx + (y - pc.p.1) * dy) / len2).clamp(0.0, 1.0);
                let (cx, cy) = (pc.p.0 + tt * dx - x, pc.p.1 + tt * dy - y);
                // The piece must reach into the cell.
                if cx.abs() > rx || cy.abs() > ry {
                    continue;
                }
                let d2 = cx * cx + cy * cy;
                if best.is_none_or(|b| d2 < b.0) {
                    best = Some((d2, pc, tt));
                }
            }
            let (_, pc, tt) = best?;
            let d = (pc.q.0 - pc.p.0, pc.q.1 - pc.p.1);
            let a = far_area((pc.p.0 - x, pc.p.1 - y), d, g.hx, g.hy) / (g.hx * g.hy);
            let centre_left = d.0 * (y - pc.p.1) - d.1 * (x - pc.p.0) >= 0.0;
            let far = if centre_left { pc.right } else { pc.left };
            let share = slice.map_or(1.0, |(lo, hi)| ((pc.fade(tt) - lo) / (hi - lo)).clamp(0.0, 1.0));
            Some((n, (share * a * (far - u[n] as f64)) as f32))
        })
        .collect()
}

/// The level's node values as pixel quadrature sees them: a node whose
/// sub-pixel cell a closed piece crosses takes, for the part of the cell
/// beyond the piece (the nearest piece's line, clipped to the cell), the
/// gray of that far side instead of its own value, weighted by the share
/// of the slice the piece is closed at. The box filter of plain node
/// values gives each cell wholly to its centre's side, which is the
/// dominant error of pixels that curves cross.
#[cfg(test)]
fn cell_values(g: &Grid, pieces: &[Piece], slice: Option<(f64, f64)>, u: &[f32]) -> Vec<f32> {
    let mut best = vec![(f64::INFINITY, usize::MAX, 0.0f64); g.nx * g.ny];
    let (rx, ry) = (0.5 * g.hx, 0.5 * g.hy);
    for (k, pc) in pieces.iter().enumerate() {
        let (p, q) = (pc.p, pc.q);
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let len2 = dx * dx + dy * dy;
        if len2 == 0.0 {
            continue;
        }
        let i0 = ((p.0.min(q.0) - rx - g.x0) / g.hx).ceil().max(0.0) as usize;
        let i1 = ((p.0.max(q.0) + rx - g.x0) / g.hx).floor().min(g.nx as f64 - 1.0);
        let j0 = ((g.y0 - p.1.max(q.1) - ry) / g.hy).ceil().max(0.0) as usize;
        let j1 = ((g.y0 - p.1.min(q.1) + ry) / g.hy).floor().min(g.ny as f64 - 1.0);
        if i1 < 0.0 || j1 < 0.0 {
            continue;
        }
        for j in j0..=j1 as usize {
            for i in i0..=i1 as usize {
                let (x, y) = g.pos(i, j);
                let t = (((x - p.0) * dx + (y - p.1) * dy) / len2).clamp(0.0, 1.0);
                let (cx, cy) = (p.0 + t * dx - x, p.1 + t * dy - y);
                // The piece must reach into the cell.
                if cx.abs() > rx || cy.abs() > ry {
                    continue;
                }
                let d2 = cx * cx + cy * cy;
                let n = j * g.nx + i;
                if d2 < best[n].0 {
                    best[n] = (d2, k, t);
                }
            }
        }
    }
    let mut out = u.to_vec();
    for (n, &(_, k, t)) in best.iter().enumerate() {
        if k == usize::MAX {
            continue;
        }
        let pc = &pieces[k];
        let (x, y) = g.pos(n % g.nx, n / g.nx);
        let d = (pc.q.0 - pc.p.0, pc.q.1 - pc.p.1);
        let a = far_area((pc.p.0 - x, pc.p.1 - y), d, g.hx, g.hy) / (g.hx * g.hy);
        // The far side is the one the centre is not on.
        let centre_left = d.0 * (y - pc.p.1) - d.1 * (x - pc.p.0) >= 0.0;
        let far = if centre_left { pc.right } else { pc.left };
        let share = slice.map_or(1.0, |(lo, hi)| ((pc.fade(t) - lo) / (hi - lo)).clamp(0.0, 1.0));
        out[n] = (u[n] as f64 + share * a * (far - u[n] as f64)) as f32;
    }
    out
}

/// Rows a parallel task takes at least (small levels run on one thread).
const MIN_ROWS: usize = 16;
/// Elements a dot product's fixed chunk holds (its sum order: same bits
/// on any number of threads).
const DOT_CHUNK: usize = 1 << 14;

/// A 5-point SPD operator on an nx × ny grid: A u = diag u − Σ couplings.
/// `cx[n]`: coupling of n to its east neighbour; `cy[n]`: to its south one.
struct Level {
    nx: usize,
    ny: usize,
    diag: Vec<f32>,
    cx: Vec<f32>,
    cy: Vec<f32>,
}

impl Level {
    /// (A u)[n].
    #[inline]
    fn apply_at(&self, u: &[f32], i: usize, j: usize) -> f32 {
        let n = j * self.nx + i;
        let mut s = self.diag[n] * u[n];
        if i + 1 < self.nx {
            s -= self.cx[n] * u[n + 1];
        }
        if i > 0 {
            s -= self.cx[n - 1] * u[n - 1];
        }
        if j + 1 < self.ny {
            s -= self.cy[n] * u[n + self.nx];
        }
        if j > 0 {
            s -= self.cy[n - self.nx] * u[n - self.nx];
        }
        s
    }

    fn apply(&self, u: &[f32], out: &mut [f32]) {
        out.par_chunks_mut(self.nx).with_min_len(MIN_ROWS).enumerate().for_each(|(j, row)| {
            for (i, o) in row.iter_mut().enumerate() {
                *o = self.apply_at(u, i, j);
            }
        });
    }

    /// The Gauss–Seidel value of node (i, j) from its neighbours (the other
    /// colour): (b + Σ couplings · u) / diag; a node without couplings keeps u.
    #[inline]
    fn relaxed(&self, u: &[f32], b: &[f32], i: usize, j: usize) -> f32 {
        let n = j * self.nx + i;
        let d = self.diag[n];
        if d <= 0.0 {
            return u[n];
        }
        let mut s = b[n];
        if i + 1 < self.nx {
            s += self.cx[n] * u[n + 1];
        }
        if i > 0 {
            s += self.cx[n - 1] * u[n - 1];
        }
        if j + 1 < self.ny {
            s += self.cy[n] * u[n + self.nx];
        }
        if j > 0 {
            s += self.cy[n - self.nx] * u[n - self.nx];
        }
        s / d
    }

    /// One Gauss–Seidel half sweep over the nodes of colour `colour`
    /// ((i + j) % 2): the new values from the old ones of the other colour
    /// into `tmp` row by row in parallel, then copied in.
    fn sweep(&self, u: &mut [f32], b: &[f32], colour: usize, tmp: &mut [f32]) {
        let nx = self.nx;
        {
            let u: &[f32] = u;
            tmp.par_chunks_mut(nx).with_min_len(MIN_ROWS).enumerate().for_each(|(j, row)| {
                for i in ((j + colour) & 1..nx).step_by(2) {
                    row[i] = self.relaxed(u, b, i, j);
                }
            });
        }
        u.par_chunks_mut(nx).zip(tmp.par_chunks(nx)).with_min_len(MIN_ROWS).enumerate().for_each(|(j, (row, t))| {
            for i in ((j + colour) & 1..nx).step_by(2) {
                row[i] = t[i];
            }
        });
    }

    /// The Galerkin coarse operator of 2 × 2 piecewise-constant aggregation.
    fn coarsen(&self) -> Level {
        let (nxc, nyc) = (self.nx.div_ceil(2), self.ny.div_ceil(2));
        let mut c =
            Level { nx: nxc, ny: nyc, diag: vec![0.0; nxc * nyc], cx: vec![0.0; nxc * nyc], cy: vec![0.0; nxc * nyc] };
        self.coarsen_into(&mut c);
        c
    }

    /// The same into `c` (of the coarse size), overwritten.
    fn coarsen_into(&self, c: &mut Level) {
        let nxc = c.nx;
        c.diag.fill(0.0);
        c.cx.fill(0.0);
        c.cy.fill(0.0);
        let rows = c.diag.par_chunks_mut(nxc).zip(c.cx.par_chunks_mut(nxc)).zip(c.cy.par_chunks_mut(nxc));
        rows.with_min_len(MIN_ROWS).enumerate().for_each(|(jc, ((d, cx), cy))| {
            for j in 2 * jc..(2 * jc + 2).min(self.ny) {
                for i in 0..self.nx {
                    let n = j * self.nx + i;
                    let k = i / 2;
                    d[k] += self.diag[n];
                    if i + 1 < self.nx {
                        if i % 2 == 0 {
                            d[k] -= 2.0 * self.cx[n];
                        } else {
                            cx[k] += self.cx[n];
                        }
                    }
                    if j + 1 < self.ny {
                        if j % 2 == 0 {
                            d[k] -= 2.0 * self.cy[n];
                        } else {
                            cy[k] += self.cy[n];
                        }
                    }
                }
            }
        });
    }
}

/// The multigrid hierarchy of one operator and its scratch vectors.
struct Hierarchy {
    levels: Vec<Level>,
    /// Per level: solution, right-hand side, sweep scratch.
    scratch: Vec<Scratch>,
}

type Scratch = (Vec<f32>, Vec<f32>, Vec<f32>);

impl Hierarchy {
    fn new(fine: Level) -> Hierarchy {
        let mut levels = vec![fine];
        while levels.last().is_some_and(|l| l.nx * l.ny > COARSEST_NODES && (l.nx > 1 || l.ny > 1)) {
            let c = levels.last().map(Level::coarsen).unwrap_or_else(|| unreachable!());
            levels.push(c);
        }
        let scratch =
            levels.iter().map(|l| (vec![0.0; l.nx * l.ny], vec![0.0; l.nx * l.ny], vec![0.0; l.nx * l.ny])).collect();
        Hierarchy { levels, scratch }
    }

    /// The coarse operators again, after the fine one changed in place.
    fn rebuild(&mut self) {
        for l in 1..self.levels.len() {
            let (fine, coarse) = self.levels.split_at_mut(l);
            fine[l - 1].coarsen_into(&mut coarse[0]);
        }
    }

    /// z = M r: one V-cycle from zero.
    fn precondition(&mut self, r: &[f32], z: &mut [f32]) {
        self.scratch[0].1.copy_from_slice(r);
        vcycle(&self.levels, &mut self.scratch);
        z.copy_from_slice(&self.scratch[0].0);
    }
}

/// One V-cycle on `levels[0]` from zero: scratch[0].1 in, scratch[0].0 out.
fn vcycle(levels: &[Level], scratch: &mut [Scratch]) {
    let level = &levels[0];
    let (here, below) = scratch.split_at_mut(1);
    let (x, b, tmp) = &mut here[0];
    x.iter_mut().for_each(|v| *v = 0.0);
    if levels.len() == 1 {
        for _ in 0..COARSEST_SWEEPS {
            level.sweep(x, b, 0, tmp);
            level.sweep(x, b, 1, tmp);
        }
        for _ in 0..COARSEST_SWEEPS {
            level.sweep(x, b, 1, tmp);
            level.sweep(x, b, 0, tmp);
        }
        return;
    }
    level.sweep(x, b, 0, tmp);
    level.sweep(x, b, 1, tmp);
    // Restrict: the residual summed over each aggregate.
    let nxc = levels[1].nx;
    {
        let (x, b): (&[f32], &[f32]) = (x, b);
        below[0].1.par_chunks_mut(nxc).with_min_len(MIN_ROWS).enumerate().for_each(|(jc, row)| {
            row.iter_mut().for_each(|v| *v = 0.0);
            for j in 2 * jc..(2 * jc + 2).min(level.ny) {
                for i in 0..level.nx {
                    row[i / 2] += b[j * level.nx + i] - level.apply_at(x, i, j);
                }
            }
        });
    }
    vcycle(&levels[1..], below);
    let xc = &below[0].0;
    x.par_chunks_mut(level.nx).with_min_len(MIN_ROWS).enumerate().for_each(|(j, row)| {
        for (i, v) in row.iter_mut().enumerate() {
            *v += COARSE_SCALE * xc[(j / 2) * nxc + i / 2];
        }
    });
    level.sweep(x, b, 1, tmp);
    level.sweep(x, b, 0, tmp);
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    let parts: Vec<f64> = a
        .par_chunks(DOT_CHUNK)
        .zip(b.par_chunks(DOT_CHUNK))
        .map(|(a, b)| a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// CG's vectors, kept across heights.
struct CgScratch {
    r: Vec<f32>,
    z: Vec<f32>,
    p: Vec<f32>,
    ap: Vec<f32>,
}

impl CgScratch {
    fn new(n: usize) -> CgScratch {
        CgScratch { r: vec![0.0; n], z: vec![0.0; n], p: vec![0.0; n], ap: vec![0.0; n] }
    }
}

/// Solves A u = b by preconditioned CG from the given u; returns the
/// iterations and the final relative residual.
fn pcg(h: &mut Hierarchy, b: &[f32], u: &mut [f32], tolerance: f64, cg: &mut CgScratch) -> (u32, f64) {
    let bnorm = dot(b, b).sqrt();
    if bnorm == 0.0 {
        u.iter_mut().for_each(|v| *v = 0.0);
        return (0, 0.0);
    }
    let CgScratch { r, z, p, ap } = cg;
    let (r, z, p, ap) = (&mut r[..], &mut z[..], &mut p[..], &mut ap[..]);
    h.levels[0].apply(u, r);
    r.par_iter_mut().zip(b).for_each(|(r, b)| *r = b - *r);
    h.precondition(r, z);
    p.copy_from_slice(z);
    let mut rz = dot(r, z);
    let mut rel = dot(r, r).sqrt() / bnorm;
    let mut it = 0;
    while rel > tolerance && it < MAX_ITERATIONS {
        h.levels[0].apply(p, ap);
        let pap = dot(p, ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = rz / pap;
        u.par_iter_mut().zip(r.par_iter_mut()).zip(p.par_iter().zip(&*ap)).for_each(|((u, r), (p, ap))| {
            *u += (alpha * *p as f64) as f32;
            *r -= (alpha * *ap as f64) as f32;
        });
        it += 1;
        rel = dot(r, r).sqrt() / bnorm;
        if rel <= tolerance {
            break;
        }
        h.precondition(r, z);
        let rz_new = dot(r, z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut().zip(&*z).for_each(|(p, z)| *p = z + (beta * *p as f64) as f32);
    }
    (it, rel)
}

/// The operator and right-hand side of one height's cuts.
fn assemble(g: &Grid, cuts: &Cuts) -> (Level, Vec<f32>) {
    let n = g.nx * g.ny;
    let mut l = Level { nx: g.nx, ny: g.ny, diag: vec![0.0; n], cx: vec![0.0; n], cy: vec![0.0; n] };
    let mut b = vec![0.0f32; n];
    assemble_into(g, cuts, &mut l, &mut b);
    (l, b)
}

/// The same into `l` and `b`, overwritten.
fn assemble_into(g: &Grid, cuts: &Cuts, l: &mut Level, b: &mut [f32]) {
    let (wx, wy) = (1.0 / (g.hx * g.hx), 1.0 / (g.hy * g.hy));
    // Scale rows by hx·hy so the coefficients are O(1).
    let scale = g.hx * g.hy;
    let (wx, wy) = ((wx * scale) as f32, (wy * scale) as f32);
    let rows = l.diag.par_chunks_mut(g.nx).zip(l.cx.par_chunks_mut(g.nx)).zip(l.cy.par_chunks_mut(g.nx));
    rows.zip(b.par_chunks_mut(g.nx)).with_min_len(MIN_ROWS).enumerate().for_each(|(j, (((diag, cx), cy), b))| {
        for i in 0..g.nx {
            let k = j * g.nx + i;
            (diag[i], cx[i], cy[i], b[i]) = (0.0, 0.0, 0.0, 0.0);
            let dirs = [(EAST, i + 1 < g.nx, wx), (WEST, i > 0, wx), (NORTH, j > 0, wy), (SOUTH, j + 1 < g.ny, wy)];
            for (d, inside, w) in dirs {
                if !inside {
                    continue;
                }
                let t = cuts.theta[d][k];
                // The share of the slice the edge is cut: a Dirichlet
                // coupling that much, the plain one the rest.
                let closed = if t.is_finite() { cuts.closed[d][k] } else { 0.0 };
                if closed > 0.0 {
                    let c = closed * w / t.max(MIN_THETA as f32);
                    diag[i] += c;
                    b[i] += c * cuts.gray[d][k];
                }
                let open = (1.0 - closed) * w;
                if open > 0.0 {
                    diag[i] += open;
                    match d {
                        EAST => cx[i] = open,
                        SOUTH => cy[i] = open,
                        _ => {}
                    }
                }
            }
        }
    });
}

/// Solves the diffusion-curve image of `lines` at `size` pixels: gray per
/// pixel, row 0 at the top; `progress` hears the levels done.
pub fn solve(
    lines: &Streamlines,
    size: [u32; 2],
    s: &GridSettings,
    progress: &mut dyn FnMut(u32),
) -> Result<(Vec<f32>, GridFigures), crate::Error> {
    let ss = s.supersample as usize;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let Problem { grid: g, segs, max_fade, levels, mut figures } = Problem::new(lines, size, s)?;
    let transmissive = s.transmissive;
    let t0 = std::time::Instant::now();
    let tables = Tables::new(&g, &segs);
    figures.cut_s += t0.elapsed().as_secs_f64();
    let n = g.nx * g.ny;
    let mut u = vec![0.5f32; n];
    let mut sum = vec![0.0f64; n];
    // Kept across heights: the cuts (only busy edges change), the
    // hierarchy's arrays, the right-hand side and CG's vectors.
    let mut cuts = Cuts::new(n);
    let mut b = vec![0.0f32; n];
    let mut hier: Option<Hierarchy> = None;
    let mut cg = CgScratch::new(n);
    for k in 0..levels {
        // Slice k of the heights: the crossings closed at its bottom, each
        // weighted by the share of the slice it is closed at.
        let slice = slice(k, levels, max_fade, transmissive);
        let t0 = std::time::Instant::now();
        fill_cuts(&mut cuts, &g, &tables, slice);
        figures.cut_s += t0.elapsed().as_secs_f64();
        let t1 = std::time::Instant::now();
        let h = match hier.as_mut() {
            Some(h) => {
                assemble_into(&g, &cuts, &mut h.levels[0], &mut b);
                h.rebuild();
                h
            }
            None => {
                let (op, rhs) = assemble(&g, &cuts);
                b = rhs;
                hier.insert(Hierarchy::new(op))
            }
        };
        figures.multigrid_levels = h.levels.len() as u32;
        let (it, rel) = pcg(h, &b, &mut u, s.tolerance, &mut cg);
        figures.solve_s += t1.elapsed().as_secs_f64();
        figures.iterations += it;
        figures.max_level_iterations = figures.max_level_iterations.max(it);
        figures.max_relative_residual = figures.max_relative_residual.max(rel);
        let t2 = std::time::Instant::now();
        let corrections = cell_corrections(&g, &tables, &segs, slice, &u);
        sum.par_iter_mut().zip(&u).for_each(|(s, v)| *s += *v as f64);
        for (n, c) in corrections {
            sum[n] += c as f64;
        }
        figures.cut_s += t2.elapsed().as_secs_f64();
        progress(k + 1);
    }
    // Box filter: the mean of each pixel's nodes, and of the levels.
    let mut img = vec![0.0f32; w * h];
    let norm = 1.0 / (levels as f64 * (ss * ss) as f64);
    for j in 0..g.ny {
        for i in 0..g.nx {
            img[(j / ss) * w + i / ss] += (sum[j * g.nx + i] * norm) as f32;
        }
    }
    Ok((img, figures))
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::field::Domain;
    use crate::streamlines::{LineKind, Streamline};

    fn line(points: &[(f64, f64)], fade: Option<Vec<f64>>, g_left: f64, g_right: f64) -> Streamline {
        Streamline {
            points: points.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
            fade: fade.unwrap_or(vec![1.0; points.len()]),
            g_left,
            g_right,
            height: 0.0,
            kind: LineKind::Streamline,
        }
    }

    fn square(lines: Vec<Streamline>) -> Streamlines {
        Streamlines { domain: Domain::new(-1.0, -1.0, 1.0, 1.0), lines, periodic: [false, false] }
    }

    #[test]
    fn two_parallel_lines_give_a_linear_ramp_and_constants_outside() {
        // Vertical lines at x = ±0.5 (pointing up: left is −x): 0.2 left of
        // the first, 0.8 right of the second; between them the gray of the
        // first's right (0.3) ramps to the second's left (0.9).
        let l1 = line(&[(-0.5, -1.0), (-0.5, 1.0)], None, 0.2, 0.3);
        let l2 = line(&[(0.5, -1.0), (0.5, 1.0)], None, 0.9, 0.8);
        let size = [32, 8];
        let (img, f) = solve(&square(vec![l1, l2]), size, &GridSettings::default(), &mut |_| {}).unwrap();
        assert!(f.max_relative_residual <= 1e-5, "{f:?}");
        for px in 0..32 {
            let x = -1.0 + (px as f64 + 0.5) / 16.0;
            let want = if x < -0.5 {
                0.2
            } else if x > 0.5 {
                0.8
            } else {
                0.3 + (x + 0.5) * 0.6
            };
            for py in 0..8 {
                let v = img[py * 32 + px] as f64;
                // Pixels straddling a line average both sides.
                if (x.abs() - 0.5).abs() > 1.0 / 16.0 {
                    assert!((v - want).abs() < 1e-3, "pixel ({px}, {py}) at x {x}: {v} want {want}");
                }
            }
        }
    }

    #[test]
    fn a_closed_circle_holds_its_inside_gray_and_the_outside_is_the_outside_gray() {
        let n = 128;
        let pts: Vec<(f64, f64)> = (0..=n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                (0.5 * a.cos(), 0.5 * a.sin())
            })
            .collect();
        // Counter-clockwise: the inside is on the left.
        let (img, _) =
            solve(&square(vec![line(&pts, None, 0.75, 0.25)]), [32, 32], &GridSettings::default(), &mut |_| {})
                .unwrap();
        for py in 0..32 {
            for px in 0..32 {
                let (x, y) = (-1.0 + (px as f64 + 0.5) / 16.0, 1.0 - (py as f64 + 0.5) / 16.0);
                let r = (x * x + y * y).sqrt();
                let v = img[py * 32 + px] as f64;
                if r < 0.5 - 0.1 {
                    assert!((v - 0.75).abs() < 1e-3, "inside ({px}, {py}): {v}");
                } else if r > 0.5 + 0.1 {
                    assert!((v - 0.25).abs() < 1e-3, "outside ({px}, {py}): {v}");
                }
            }
        }
    }

    /// Faded, crossing and touching lines: pieces start and end inside
    /// cells and several cross one edge.
    fn tangle() -> Streamlines {
        let mut lines = Vec::new();
        for k in 0..12 {
            let a = k as f64 * 0.5;
            let pts: Vec<(f64, f64)> = (0..=40)
                .map(|m| {
                    let t = m as f64 / 40.0 * 2.0 - 1.0;
                    (0.9 * t * a.cos() - 0.3 * (3.0 * t + a).sin() * a.sin(), 0.9 * t * a.sin() + 0.2 * (2.0 * t).cos())
                })
                .collect();
            let n = pts.len();
            let fade = (0..n).map(|m| (1.0 - (2.0 * m as f64 / (n - 1) as f64 - 1.0).abs()).powf(0.5)).collect();
            lines.push(line(&pts, Some(fade), 0.1 + 0.07 * k as f64, 0.9 - 0.05 * k as f64));
        }
        square(lines)
    }

    #[test]
    fn the_tables_give_the_cuts_and_cells_that_per_height_geometry_gives() {
        // The crossings found once for all heights (what the GPU and this
        // solver use) against the cuts and anti-aliasing found from the
        // pieces closed at each slice's bottom.
        let lines = tangle();
        let s = GridSettings { levels: 8, ..GridSettings::default() };
        let Problem { grid: g, segs, max_fade, levels, .. } = Problem::new(&lines, [40, 30], &s).unwrap();
        let tables = Tables::new(&g, &segs);
        let u: Vec<f32> = (0..g.nx * g.ny).map(|n| (n % 7) as f32 / 7.0).collect();
        let mut cut = 0;
        for k in 0..levels {
            let slice = slice(k, levels, max_fade, true);
            let pieces: Vec<Piece> = segs.iter().filter_map(|pc| pc.closed_at(slice.map_or(-1.0, |s| s.0))).collect();
            let (a, b) = (find_cuts(&g, &pieces, slice), cuts_from_tables(&g, &tables, slice));
            for d in 0..4 {
                for n in 0..g.nx * g.ny {
                    let (ta, tb) = (a.theta[d][n], b.theta[d][n]);
                    assert_eq!(ta.is_finite(), tb.is_finite(), "level {k} node {n} dir {d}");
                    if ta.is_finite() {
                        cut += 1;
                        assert!((ta - tb).abs() < 1e-5, "level {k} node {n} dir {d}: theta {ta} {tb}");
                        assert!((a.gray[d][n] - b.gray[d][n]).abs() < 1e-6);
                        assert!((a.closed[d][n] - b.closed[d][n]).abs() < 1e-4, "level {k} node {n} dir {d}");
                    }
                }
            }
            let want = cell_values(&g, &pieces, slice, &u);
            let mut got = u.clone();
            for (n, c) in cell_corrections(&g, &tables, &segs, slice, &u) {
                got[n] += c;
            }
            let changed = want.iter().zip(&u).filter(|(w, u)| w != u).count();
            assert!(changed > 100, "level {k}: only {changed} cells anti-aliased");
            for n in 0..want.len() {
                assert!((want[n] - got[n]).abs() < 1e-5, "level {k} node {n}: {} {}", want[n], got[n]);
            }
        }
        assert!(cut > 1000, "{cut} cuts");
    }
}
