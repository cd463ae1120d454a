//! Method `grid`: the transmissive diffusion curves of `wos` (paper section
//! 3.2, eq. 4–7) solved deterministically on a grid, the paper's own
//! future work. The integral over the walk height h (eq. 4) is a midpoint
//! sum over `levels` heights in [0, largest fade); at each height the
//! closed curve parts are double-sided Dirichlet boundaries of a Laplace
//! problem on a grid of `supersample`² nodes a pixel (sub-pixel centres),
//! with Neumann image borders; pixels are the box filter of their nodes.
//!
//! Discretization: the symmetric cut-cell scheme of Gibou, Fedkiw, Cheng &
//! Kang (JCP 176, 2002). A grid edge that crosses a closed curve piece at a
//! fraction θ of its length from a node couples that node to the gray of
//! *its own side* of the curve at the crossing with weight 1/θ (the
//! double-sided condition), and not to the node beyond; an edge without a
//! crossing is the plain 5-point coupling; an edge that would leave the
//! image is absent (zero flux: Neumann). The matrix is symmetric positive
//! definite wherever some curve is closed.
//!
//! Solver: conjugate gradients preconditioned by one V-cycle of aggregation
//! multigrid (2 × 2 aggregates, Galerkin coarse operators, which stay
//! 5-point and so take the cut cells' weights down the hierarchy without a
//! second look at the geometry; red-black Gauss–Seidel, forward before and
//! backward after the coarse correction, so the preconditioner is
//! symmetric). Each height starts from the last one's solution: between
//! neighbouring heights only the curve ends move.
//!
//! Written here rather than taken from a crate: the solver must take cut
//! cells and, later, run as compute shaders with the same structure; the
//! sparse-solver crates (e.g. `sprs`, `russell_sparse`) solve general
//! matrices without the grid structure that makes this one fast.

use serde::{Deserialize, Serialize};

use crate::streamlines::Streamlines;

/// The `[grid]` settings: the scene section itself.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridSettings {
    /// Heights of the midpoint sum over h (eq. 4).
    pub levels: u32,
    /// Grid nodes a pixel side (box-filtered into the pixel).
    pub supersample: u32,
    /// Stop a height's solve when the residual is this fraction of the
    /// right-hand side's (2-norms).
    pub tolerance: f64,
    /// As `[wos] transmissive`: false closes every curve point (one level).
    pub transmissive: bool,
}

impl Default for GridSettings {
    fn default() -> Self {
        GridSettings { levels: 16, supersample: 2, tolerance: 1e-5, transmissive: true }
    }
}

impl GridSettings {
    /// Checks ranges; names the key at fault.
    pub fn check(&self) -> Result<(), String> {
        if !(1..=1024).contains(&self.levels) {
            return Err(format!("[grid] levels = {}: must be in [1, 1024]", self.levels));
        }
        if !(1..=8).contains(&self.supersample) {
            return Err(format!("[grid] supersample = {}: must be in [1, 8]", self.supersample));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(format!("[grid] tolerance = {}: must be in (0, 1)", self.tolerance));
        }
        Ok(())
    }
}

/// The figures of a grid solve (the stats' per-method object).
#[derive(Clone, Debug, Default, Serialize)]
pub struct GridFigures {
    pub levels: u32,
    pub supersample: u32,
    /// Grid nodes (x, y).
    pub grid: [u32; 2],
    /// CG iterations summed over the levels, and the most one level took.
    pub iterations: u32,
    pub max_level_iterations: u32,
    /// The largest relative residual a level ended with.
    pub max_relative_residual: f64,
    /// Finding the curve crossings of the grid edges, all levels.
    pub cut_s: f64,
    /// Building the hierarchies and solving, all levels.
    pub solve_s: f64,
    pub transmissive: bool,
    /// The largest fade: heights are the midpoints of K slices of [0, it).
    pub max_fade: f64,
}

/// Smallest edge fraction a crossing counts with (Gibou et al.: the
/// weight 1/θ stays bounded).
const MIN_THETA: f64 = 1e-3;
/// Aggregation stops below this many nodes; the coarsest level is smoothed.
const COARSEST_NODES: usize = 64;
/// Sweeps on the coarsest level.
const COARSEST_SWEEPS: usize = 32;
/// The coarse correction is scaled by this (piecewise-constant aggregation
/// makes the coarse operator too stiff for smooth errors; an over-correction
/// is the usual remedy). Measured on the default scene.
const COARSE_SCALE: f32 = 1.6;
/// A level's CG stops here at the latest.
const MAX_ITERATIONS: u32 = 2000;

/// Node positions: node (i, j) at (x0 + i hx, y0 − j hy), row 0 at the top
/// like the image.
#[derive(Clone, Copy, Debug)]
struct Grid {
    nx: usize,
    ny: usize,
    hx: f64,
    hy: f64,
    x0: f64,
    y0: f64,
}

impl Grid {
    fn pos(&self, i: usize, j: usize) -> (f64, f64) {
        (self.x0 + i as f64 * self.hx, self.y0 - j as f64 * self.hy)
    }
}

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

    fn offer(&mut self, d: usize, n: usize, theta: f64, gray: f64, closed: f64) {
        if (theta as f32) < self.theta[d][n] {
            self.theta[d][n] = theta as f32;
            self.gray[d][n] = gray as f32;
            self.closed[d][n] = closed as f32;
        }
    }
}

/// A curve piece closed at the bottom of the current height slice: p → q,
/// its fades at p and q, its grays.
#[derive(Clone, Copy)]
struct Piece {
    p: (f64, f64),
    q: (f64, f64),
    fp: f64,
    fq: f64,
    left: f64,
    right: f64,
}

/// The closed part of segment a → b (fades fa, fb, linear between) at
/// height h: where f > h, as a parameter range; `None` where empty.
fn closed_range(fa: f64, fb: f64, h: f64) -> Option<(f64, f64)> {
    match (fa > h, fb > h) {
        (true, true) => Some((0.0, 1.0)),
        (false, false) => None,
        (true, false) => Some((0.0, (fa - h) / (fa - fb))),
        (false, true) => Some(((h - fa) / (fb - fa), 1.0)),
    }
}

/// Every edge crossing of `pieces`, nearest per node and direction; a
/// crossing whose fade is f is closed for the share clamp((f − lo) / (hi −
/// lo)) of the height slice [lo, hi) (`slice`; `None`: always closed).
fn find_cuts(g: &Grid, pieces: &[Piece], slice: Option<(f64, f64)>) -> Cuts {
    let share = |pc: &Piece, t: f64| {
        slice.map_or(1.0, |(lo, hi)| ((pc.fp + t * (pc.fq - pc.fp) - lo) / (hi - lo)).clamp(0.0, 1.0))
    };
    let mut cuts = Cuts::new(g.nx * g.ny);
    let side_gray = |pc: &Piece, x: f64, y: f64| {
        let (dx, dy) = (pc.q.0 - pc.p.0, pc.q.1 - pc.p.1);
        if dx * (y - pc.p.1) - dy * (x - pc.p.0) >= 0.0 { pc.left } else { pc.right }
    };
    for pc in pieces {
        let (p, q) = (pc.p, pc.q);
        // Edges along rows (between (i, j) and (i + 1, j)) at y = y_j.
        if p.1 != q.1 {
            let (ylo, yhi) = (p.1.min(q.1), p.1.max(q.1));
            let j0 = ((g.y0 - yhi) / g.hy).ceil().max(0.0) as usize;
            let j1 = ((g.y0 - ylo) / g.hy).floor().min(g.ny as f64 - 1.0);
            if j1 >= 0.0 {
                for j in j0..=j1 as usize {
                    let y = g.y0 - j as f64 * g.hy;
                    let t = (y - p.1) / (q.1 - p.1);
                    let x = p.0 + t * (q.0 - p.0);
                    let fi = (x - g.x0) / g.hx;
                    if fi < 0.0 || fi >= (g.nx - 1) as f64 {
                        continue;
                    }
                    let i = fi.floor() as usize;
                    let f = fi - i as f64;
                    let (a, b) = (j * g.nx + i, j * g.nx + i + 1);
                    let (xa, ya) = g.pos(i, j);
                    let (xb, yb) = g.pos(i + 1, j);
                    let c = share(pc, t);
                    cuts.offer(EAST, a, f, side_gray(pc, xa, ya), c);
                    cuts.offer(WEST, b, 1.0 - f, side_gray(pc, xb, yb), c);
                }
            }
        }
        // Edges along columns (between (i, j) and (i, j + 1)) at x = x_i.
        if p.0 != q.0 {
            let (xlo, xhi) = (p.0.min(q.0), p.0.max(q.0));
            let i0 = ((xlo - g.x0) / g.hx).ceil().max(0.0) as usize;
            let i1 = ((xhi - g.x0) / g.hx).floor().min(g.nx as f64 - 1.0);
            if i1 >= 0.0 {
                for i in i0..=i1 as usize {
                    let x = g.x0 + i as f64 * g.hx;
                    let t = (x - p.0) / (q.0 - p.0);
                    let y = p.1 + t * (q.1 - p.1);
                    let fj = (g.y0 - y) / g.hy;
                    if fj < 0.0 || fj >= (g.ny - 1) as f64 {
                        continue;
                    }
                    let j = fj.floor() as usize;
                    let f = fj - j as f64;
                    let (a, b) = (j * g.nx + i, (j + 1) * g.nx + i);
                    let (xa, ya) = g.pos(i, j);
                    let (xb, yb) = g.pos(i, j + 1);
                    let c = share(pc, t);
                    cuts.offer(SOUTH, a, f, side_gray(pc, xa, ya), c);
                    cuts.offer(NORTH, b, 1.0 - f, side_gray(pc, xb, yb), c);
                }
            }
        }
    }
    cuts
}

/// The area of the square [−hx/2, hx/2] × [−hy/2, hy/2] (centred on the
/// origin) beyond the line through `p` with direction `d`: on the side
/// that does not hold the centre. At most half the square.
fn far_area(p: (f64, f64), d: (f64, f64), hx: f64, hy: f64) -> f64 {
    // Signed distance along the normal n = (−d.y, d.x): the centre's side
    // is where n·(x − p) has the sign of n·(0 − p).
    let n = (-d.1, d.0);
    let c = -(n.0 * p.0 + n.1 * p.1);
    let centre_side = c.signum();
    if centre_side == 0.0 {
        return 0.5 * hx * hy;
    }
    // Clip the square's polygon to the far half-plane (Sutherland–Hodgman).
    let f = |x: (f64, f64)| -centre_side * (n.0 * x.0 + n.1 * x.1 + c);
    let sq = [(-0.5 * hx, -0.5 * hy), (0.5 * hx, -0.5 * hy), (0.5 * hx, 0.5 * hy), (-0.5 * hx, 0.5 * hy)];
    let mut poly: Vec<(f64, f64)> = Vec::with_capacity(6);
    for k in 0..4 {
        let (a, b) = (sq[k], sq[(k + 1) % 4]);
        let (fa, fb) = (f(a), f(b));
        if fa >= 0.0 {
            poly.push(a);
        }
        if (fa >= 0.0) != (fb >= 0.0) {
            let t = fa / (fa - fb);
            poly.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
        }
    }
    let mut area = 0.0;
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        area += a.0 * b.1 - a.1 * b.0;
    }
    (0.5 * area.abs()).min(0.5 * hx * hy)
}

/// The level's node values as pixel quadrature sees them: a node whose
/// sub-pixel cell a closed piece crosses takes, for the part of the cell
/// beyond the piece (the nearest piece's line, clipped to the cell), the
/// gray of that far side instead of its own value, weighted by the share
/// of the slice the piece is closed at. The box filter of plain node
/// values gives each cell wholly to its centre's side, which is the
/// dominant error of pixels that curves cross.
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
        let share = slice.map_or(1.0, |(lo, hi)| ((pc.fp + t * (pc.fq - pc.fp) - lo) / (hi - lo)).clamp(0.0, 1.0));
        out[n] = (u[n] as f64 + share * a * (far - u[n] as f64)) as f32;
    }
    out
}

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
        for j in 0..self.ny {
            for i in 0..self.nx {
                out[j * self.nx + i] = self.apply_at(u, i, j);
            }
        }
    }

    /// One Gauss–Seidel half sweep over the nodes of colour `colour`.
    fn sweep(&self, u: &mut [f32], b: &[f32], colour: usize) {
        for j in 0..self.ny {
            let start = (j + colour) & 1;
            for i in (start..self.nx).step_by(2) {
                let n = j * self.nx + i;
                if self.diag[n] <= 0.0 {
                    continue;
                }
                let r = b[n] - self.apply_at(u, i, j);
                u[n] += r / self.diag[n];
            }
        }
    }

    /// The Galerkin coarse operator of 2 × 2 piecewise-constant aggregation.
    fn coarsen(&self) -> Level {
        let (nxc, nyc) = (self.nx.div_ceil(2), self.ny.div_ceil(2));
        let mut c =
            Level { nx: nxc, ny: nyc, diag: vec![0.0; nxc * nyc], cx: vec![0.0; nxc * nyc], cy: vec![0.0; nxc * nyc] };
        for j in 0..self.ny {
            for i in 0..self.nx {
                let n = j * self.nx + i;
                let k = (j / 2) * nxc + i / 2;
                c.diag[k] += self.diag[n];
                if i + 1 < self.nx {
                    if i % 2 == 0 {
                        c.diag[k] -= 2.0 * self.cx[n];
                    } else {
                        c.cx[k] += self.cx[n];
                    }
                }
                if j + 1 < self.ny {
                    if j % 2 == 0 {
                        c.diag[k] -= 2.0 * self.cy[n];
                    } else {
                        c.cy[k] += self.cy[n];
                    }
                }
            }
        }
        c
    }
}

/// The multigrid hierarchy of one operator and its scratch vectors.
struct Hierarchy {
    levels: Vec<Level>,
    /// Per level: solution, right-hand side, residual.
    scratch: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
}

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

    /// z = M r: one V-cycle from zero.
    fn precondition(&mut self, r: &[f32], z: &mut [f32]) {
        self.scratch[0].1.copy_from_slice(r);
        vcycle(&self.levels, &mut self.scratch);
        z.copy_from_slice(&self.scratch[0].0);
    }
}

type Scratch = (Vec<f32>, Vec<f32>, Vec<f32>);

/// One V-cycle on `levels[0]` from zero: scratch[0].1 in, scratch[0].0 out.
fn vcycle(levels: &[Level], scratch: &mut [Scratch]) {
    let level = &levels[0];
    let (here, below) = scratch.split_at_mut(1);
    let (x, b, r) = &mut here[0];
    x.iter_mut().for_each(|v| *v = 0.0);
    if levels.len() == 1 {
        for _ in 0..COARSEST_SWEEPS {
            level.sweep(x, b, 0);
            level.sweep(x, b, 1);
        }
        for _ in 0..COARSEST_SWEEPS {
            level.sweep(x, b, 1);
            level.sweep(x, b, 0);
        }
        return;
    }
    level.sweep(x, b, 0);
    level.sweep(x, b, 1);
    level.apply(x, r);
    r.iter_mut().zip(b.iter()).for_each(|(r, b)| *r = b - *r);
    // Restrict: the sum over each aggregate.
    let nxc = levels[1].nx;
    let bc = &mut below[0].1;
    bc.iter_mut().for_each(|v| *v = 0.0);
    for j in 0..level.ny {
        for i in 0..level.nx {
            bc[(j / 2) * nxc + i / 2] += r[j * level.nx + i];
        }
    }
    vcycle(&levels[1..], below);
    let xc = &below[0].0;
    for j in 0..level.ny {
        for i in 0..level.nx {
            x[j * level.nx + i] += COARSE_SCALE * xc[(j / 2) * nxc + i / 2];
        }
    }
    level.sweep(x, b, 1);
    level.sweep(x, b, 0);
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
}

/// Solves A u = b by preconditioned CG from the given u; returns the
/// iterations and the final relative residual.
fn pcg(h: &mut Hierarchy, b: &[f32], u: &mut [f32], tolerance: f64) -> (u32, f64) {
    let n = b.len();
    let bnorm = dot(b, b).sqrt();
    if bnorm == 0.0 {
        u.iter_mut().for_each(|v| *v = 0.0);
        return (0, 0.0);
    }
    let mut r = vec![0.0f32; n];
    h.levels[0].apply(u, &mut r);
    r.iter_mut().zip(b).for_each(|(r, b)| *r = b - *r);
    let mut z = vec![0.0f32; n];
    h.precondition(&r, &mut z);
    let mut p = z.clone();
    let mut ap = vec![0.0f32; n];
    let mut rz = dot(&r, &z);
    let mut rel = dot(&r, &r).sqrt() / bnorm;
    let mut it = 0;
    while rel > tolerance && it < MAX_ITERATIONS {
        h.levels[0].apply(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = rz / pap;
        for k in 0..n {
            u[k] += (alpha * p[k] as f64) as f32;
            r[k] -= (alpha * ap[k] as f64) as f32;
        }
        it += 1;
        rel = dot(&r, &r).sqrt() / bnorm;
        if rel <= tolerance {
            break;
        }
        h.precondition(&r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for k in 0..n {
            p[k] = z[k] + (beta * p[k] as f64) as f32;
        }
    }
    (it, rel)
}

/// The operator and right-hand side of one height's cuts.
fn assemble(g: &Grid, cuts: &Cuts) -> (Level, Vec<f32>) {
    let n = g.nx * g.ny;
    let (wx, wy) = (1.0 / (g.hx * g.hx), 1.0 / (g.hy * g.hy));
    // Scale rows by hx·hy so the coefficients are O(1).
    let scale = g.hx * g.hy;
    let (wx, wy) = ((wx * scale) as f32, (wy * scale) as f32);
    let mut l = Level { nx: g.nx, ny: g.ny, diag: vec![0.0; n], cx: vec![0.0; n], cy: vec![0.0; n] };
    let mut b = vec![0.0f32; n];
    for j in 0..g.ny {
        for i in 0..g.nx {
            let k = j * g.nx + i;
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
                    l.diag[k] += c;
                    b[k] += c * cuts.gray[d][k];
                }
                let open = (1.0 - closed) * w;
                if open > 0.0 {
                    l.diag[k] += open;
                    match d {
                        EAST => l.cx[k] = open,
                        SOUTH => l.cy[k] = open,
                        _ => {}
                    }
                }
            }
        }
    }
    (l, b)
}

/// Solves the diffusion-curve image of `lines` at `size` pixels: gray per
/// pixel, row 0 at the top.
pub fn solve(lines: &Streamlines, size: [u32; 2], s: &GridSettings) -> Result<(Vec<f32>, GridFigures), crate::Error> {
    s.check().map_err(crate::Error::Input)?;
    let d = lines.domain;
    let ss = s.supersample as usize;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let g = Grid {
        nx: w * ss,
        ny: h * ss,
        hx: d.width() / (w * ss) as f64,
        hy: d.height() / (h * ss) as f64,
        x0: d.xmin + 0.5 * d.width() / (w * ss) as f64,
        y0: d.ymax - 0.5 * d.height() / (h * ss) as f64,
    };
    // Segments with their grays.
    let mut segs = Vec::new();
    for l in &lines.lines {
        for (p, f) in l.points.windows(2).zip(l.fade.windows(2)) {
            segs.push(((p[0].x, p[0].y), (p[1].x, p[1].y), f[0], f[1], l.g_left, l.g_right));
        }
    }
    let max_fade = segs.iter().map(|s| s.2.max(s.3)).fold(0.0f64, f64::max);
    let transmissive = s.transmissive;
    if segs.is_empty() || (transmissive && max_fade <= 0.0) {
        return Err(crate::Error::Input(
            "grid: no streamline is closed anywhere (no segments, or every fade is 0): nothing to diffuse".into(),
        ));
    }
    let levels = if transmissive { s.levels } else { 1 };
    let mut figures = GridFigures {
        levels,
        supersample: s.supersample,
        grid: [g.nx as u32, g.ny as u32],
        transmissive,
        max_fade,
        ..Default::default()
    };
    let mut u = vec![0.5f32; g.nx * g.ny];
    let mut sum = vec![0.0f64; g.nx * g.ny];
    for k in 0..levels {
        // Slice k of the heights: the pieces closed at its bottom, each
        // crossing weighted by the share of the slice it is closed at.
        let slice =
            transmissive.then(|| (k as f64 / levels as f64 * max_fade, (k + 1) as f64 / levels as f64 * max_fade));
        let bottom = slice.map_or(-1.0, |s| s.0);
        let t0 = std::time::Instant::now();
        let pieces: Vec<Piece> = segs
            .iter()
            .filter_map(|&(a, b, fa, fb, left, right)| {
                let (t0, t1) = closed_range(fa, fb, bottom)?;
                let at = |t: f64| (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
                let fade = |t: f64| fa + t * (fb - fa);
                Some(Piece { p: at(t0), q: at(t1), fp: fade(t0), fq: fade(t1), left, right })
            })
            .collect();
        let cuts = find_cuts(&g, &pieces, slice);
        figures.cut_s += t0.elapsed().as_secs_f64();
        let t1 = std::time::Instant::now();
        let (op, b) = assemble(&g, &cuts);
        let mut hier = Hierarchy::new(op);
        let (it, rel) = pcg(&mut hier, &b, &mut u, s.tolerance);
        figures.solve_s += t1.elapsed().as_secs_f64();
        figures.iterations += it;
        figures.max_level_iterations = figures.max_level_iterations.max(it);
        figures.max_relative_residual = figures.max_relative_residual.max(rel);
        let t2 = std::time::Instant::now();
        let cells = cell_values(&g, &pieces, slice, &u);
        figures.cut_s += t2.elapsed().as_secs_f64();
        for (s, v) in sum.iter_mut().zip(&cells) {
            *s += *v as f64;
        }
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
        Streamlines { domain: Domain::new(-1.0, -1.0, 1.0, 1.0), lines }
    }

    #[test]
    fn two_parallel_lines_give_a_linear_ramp_and_constants_outside() {
        // Vertical lines at x = ±0.5 (pointing up: left is −x): 0.2 left of
        // the first, 0.8 right of the second; between them the gray of the
        // first's right (0.3) ramps to the second's left (0.9).
        let l1 = line(&[(-0.5, -1.0), (-0.5, 1.0)], None, 0.2, 0.3);
        let l2 = line(&[(0.5, -1.0), (0.5, 1.0)], None, 0.9, 0.8);
        let size = [32, 8];
        let (img, f) = solve(&square(vec![l1, l2]), size, &GridSettings::default()).unwrap();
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
        let (img, _) = solve(&square(vec![line(&pts, None, 0.75, 0.25)]), [32, 32], &GridSettings::default()).unwrap();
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

    #[test]
    fn far_areas_of_a_unit_square() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        // A vertical line at x = 0.25: a quarter beyond it.
        assert!(close(far_area((0.25, 0.0), (0.0, 1.0), 1.0, 1.0), 0.25));
        assert!(close(far_area((-0.25, 3.0), (0.0, -1.0), 1.0, 1.0), 0.25));
        // A diagonal through the corner region: the triangle beyond x + y = 0.5.
        assert!(close(far_area((0.5, 0.0), (-1.0, 1.0), 1.0, 1.0), 0.125));
        // Outside the square: nothing; through the centre: half.
        assert!(close(far_area((0.7, 0.0), (0.0, 1.0), 1.0, 1.0), 0.0));
        assert!(close(far_area((0.0, 0.0), (1.0, 2.0), 1.0, 1.0), 0.5));
        // A rectangle.
        assert!(close(far_area((0.0, 0.5), (1.0, 0.0), 2.0, 2.0), 1.0));
    }

    #[test]
    fn closed_ranges_follow_the_fade() {
        assert_eq!(closed_range(1.0, 1.0, 0.5), Some((0.0, 1.0)));
        assert_eq!(closed_range(0.0, 0.2, 0.5), None);
        assert_eq!(closed_range(1.0, 0.0, 0.25), Some((0.0, 0.75)));
        assert_eq!(closed_range(0.0, 1.0, 0.25), Some((0.25, 1.0)));
    }

    #[test]
    fn bad_settings_name_their_key() {
        let s = GridSettings { levels: 0, ..GridSettings::default() };
        assert!(s.check().unwrap_err().contains("[grid] levels"));
        let s = GridSettings { supersample: 9, ..GridSettings::default() };
        assert!(s.check().unwrap_err().contains("[grid] supersample"));
    }
}
