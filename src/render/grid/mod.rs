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
//! image is absent (zero flux: Neumann). Heights are slices: a crossing
//! whose fade lies inside the level's slice [lo, hi) is closed for the
//! share (f − lo) / (hi − lo) of it. Node cells that a closed piece
//! crosses are anti-aliased: the part beyond the piece takes that side's
//! gray.
//!
//! Solver ([`gpu`], glsl/grid.comp): conjugate gradients preconditioned by
//! one V-cycle of aggregation multigrid (2 × 2 aggregates, Galerkin coarse
//! operators, which stay 5-point and so take the cut cells' weights down
//! the hierarchy without a second look at the geometry; red-black
//! Gauss–Seidel, forward before and backward after the coarse correction,
//! so the preconditioner is symmetric), all in compute shaders. Each
//! height starts from the last one's solution: between neighbouring
//! heights only the curve ends move. The edge crossings are found once on
//! the host for all heights (a crossing exists at the heights below its
//! fade). `crate::reference::grid` is the same discretization on the CPU,
//! with its own per-height cut finding, in f64 geometry.
//!
//! Written here rather than taken from a crate: the solver must take cut
//! cells and run as compute shaders; the sparse-solver crates (e.g.
//! `sprs`, `russell_sparse`) solve general matrices on the CPU without the
//! grid structure that makes this one fast.

pub mod cpu;
pub mod gpu;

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
    /// Where the solve runs.
    pub solver: GridSolver,
}

impl Default for GridSettings {
    fn default() -> Self {
        GridSettings { levels: 16, supersample: 2, tolerance: 1e-5, transmissive: true, solver: GridSolver::Auto }
    }
}

/// `[grid] solver`: compute shaders or the CPU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GridSolver {
    /// The CPU on CPU devices (lavapipe), else the GPU.
    #[default]
    Auto,
    Gpu,
    Cpu,
}

/// Solves the diffusion-curve image of `lines` at `size` pixels with the
/// solver `s.solver` picks on `ctx`'s device: gray per pixel, row 0 at the
/// top. `progress` hears the number of height levels done after each.
pub fn solve(
    ctx: &std::sync::Arc<crate::gpu::Context>,
    lines: &Streamlines,
    size: [u32; 2],
    s: &GridSettings,
    progress: &mut dyn FnMut(u32),
) -> Result<(Vec<f32>, GridFigures), crate::Error> {
    // The shaders read every array through buffer device addresses.
    let addresses = ctx.info().buffer_device_address;
    let on_gpu = match s.solver {
        GridSolver::Auto => !ctx.info().is_cpu() && addresses,
        GridSolver::Gpu if !addresses => {
            return Err(crate::Error::Input(format!(
                "[grid] solver = \"gpu\": {} has no buffer device addresses, which the grid shaders read \
                 their arrays through: use solver = \"cpu\" or \"auto\"",
                ctx.info().name
            )));
        }
        GridSolver::Gpu => true,
        GridSolver::Cpu => false,
    };
    let (img, mut figures) =
        if on_gpu { gpu::solve(ctx, lines, size, s, progress)? } else { cpu::solve(lines, size, s, progress)? };
    figures.solver = if on_gpu { GridSolver::Gpu } else { GridSolver::Cpu };
    Ok((img, figures))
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
    /// Finding the curve crossings of the grid edges (all levels) and the
    /// nodes beside curves, on the host.
    pub cut_s: f64,
    /// Solving all levels (on the GPU: from the first submission to the
    /// image read back).
    pub solve_s: f64,
    /// Multigrid levels of the hierarchy (1: the grid is the coarsest).
    pub multigrid_levels: u32,
    /// GPU submissions of the solve (0 on the CPU).
    pub submissions: u32,
    /// Where it ran: "gpu" or "cpu".
    pub solver: GridSolver,
    pub transmissive: bool,
    /// The largest fade: heights are the midpoints of K slices of [0, it).
    pub max_fade: f64,
}

/// Smallest edge fraction a crossing counts with (Gibou et al.: the
/// weight 1/θ stays bounded).
pub(crate) const MIN_THETA: f64 = 1e-3;
/// Aggregation stops at this many nodes or fewer; the coarsest level is
/// smoothed (on the GPU in one workgroup's shared memory).
pub(crate) const COARSEST_NODES: usize = 64;
/// Sweeps on the coarsest level.
pub(crate) const COARSEST_SWEEPS: usize = 32;
/// The coarse correction is scaled by this (piecewise-constant aggregation
/// makes the coarse operator too stiff for smooth errors; an over-correction
/// is the usual remedy). Measured on the default scene.
pub(crate) const COARSE_SCALE: f32 = 1.6;
/// A level's CG stops here at the latest.
pub(crate) const MAX_ITERATIONS: u32 = 2000;

/// Node positions: node (i, j) at (x0 + i hx, y0 − j hy), row 0 at the top
/// like the image.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Grid {
    pub nx: usize,
    pub ny: usize,
    pub hx: f64,
    pub hy: f64,
    pub x0: f64,
    pub y0: f64,
}

impl Grid {
    /// The grid of `supersample`² nodes a pixel of a `size` image of `lines`' domain.
    pub fn of(lines: &Streamlines, size: [u32; 2], supersample: u32) -> Grid {
        let d = lines.domain;
        let ss = supersample as usize;
        let (w, h) = (size[0] as usize, size[1] as usize);
        Grid {
            nx: w * ss,
            ny: h * ss,
            hx: d.width() / (w * ss) as f64,
            hy: d.height() / (h * ss) as f64,
            x0: d.xmin + 0.5 * d.width() / (w * ss) as f64,
            y0: d.ymax - 0.5 * d.height() / (h * ss) as f64,
        }
    }

    pub fn pos(&self, i: usize, j: usize) -> (f64, f64) {
        (self.x0 + i as f64 * self.hx, self.y0 - j as f64 * self.hy)
    }
}

/// A curve piece p → q, its fades at p and q (linear between), its grays.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Piece {
    pub p: (f64, f64),
    pub q: (f64, f64),
    pub fp: f64,
    pub fq: f64,
    pub left: f64,
    pub right: f64,
}

impl Piece {
    /// The fade at parameter t.
    pub fn fade(&self, t: f64) -> f64 {
        self.fp + t * (self.fq - self.fp)
    }

    /// The gray of the side of the piece's line that (x, y) is on.
    pub fn side_gray(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (self.q.0 - self.p.0, self.q.1 - self.p.1);
        if dx * (y - self.p.1) - dy * (x - self.p.0) >= 0.0 { self.left } else { self.right }
    }

    /// The part closed at height h (where the fade is above h), `None`
    /// where empty.
    pub fn closed_at(&self, h: f64) -> Option<Piece> {
        let (t0, t1) = closed_range(self.fp, self.fq, h)?;
        let at = |t: f64| (self.p.0 + t * (self.q.0 - self.p.0), self.p.1 + t * (self.q.1 - self.p.1));
        Some(Piece { p: at(t0), q: at(t1), fp: self.fade(t0), fq: self.fade(t1), ..*self })
    }
}

/// Every segment of `lines` as a piece, and the largest fade; an error
/// where nothing is ever closed.
pub(crate) fn segments(lines: &Streamlines, transmissive: bool) -> Result<(Vec<Piece>, f64), crate::Error> {
    let mut segs = Vec::new();
    for l in &lines.lines {
        for (p, f) in l.points.windows(2).zip(l.fade.windows(2)) {
            segs.push(Piece {
                p: (p[0].x, p[0].y),
                q: (p[1].x, p[1].y),
                fp: f[0],
                fq: f[1],
                left: l.g_left,
                right: l.g_right,
            });
        }
    }
    let max_fade = segs.iter().map(|s| s.fp.max(s.fq)).fold(0.0f64, f64::max);
    if segs.is_empty() || (transmissive && max_fade <= 0.0) {
        return Err(crate::Error::Input(
            "grid: no streamline is closed anywhere (no segments, or every fade is 0): nothing to diffuse".into(),
        ));
    }
    Ok((segs, max_fade))
}

/// What both solvers start from: the checked settings' grid, the
/// segments, the largest fade, the number of levels, and the figures so far.
pub(crate) struct Problem {
    pub grid: Grid,
    pub segs: Vec<Piece>,
    pub max_fade: f64,
    pub levels: u32,
    pub figures: GridFigures,
}

/// The number of height levels `s` solves (1 for opaque curves).
pub fn levels_of(s: &GridSettings) -> u32 {
    if s.transmissive { s.levels } else { 1 }
}

impl Problem {
    pub fn new(lines: &Streamlines, size: [u32; 2], s: &GridSettings) -> Result<Problem, crate::Error> {
        s.check().map_err(crate::Error::Input)?;
        if size[0] == 0 || size[1] == 0 {
            return Err(crate::Error::Input(format!("grid: image size {}x{} has no pixels", size[0], size[1])));
        }
        let grid = Grid::of(lines, size, s.supersample);
        let nodes = grid.nx as u64 * grid.ny as u64;
        if nodes >= (u32::MAX / 2) as u64 {
            return Err(crate::Error::Input(format!(
                "grid: {}x{} pixels at supersample {} is {nodes} nodes, more than the solver indexes",
                size[0], size[1], s.supersample
            )));
        }
        let (segs, max_fade) = segments(lines, s.transmissive)?;
        let levels = levels_of(s);
        let figures = GridFigures {
            levels,
            supersample: s.supersample,
            grid: [grid.nx as u32, grid.ny as u32],
            transmissive: s.transmissive,
            max_fade,
            ..Default::default()
        };
        Ok(Problem { grid, segs, max_fade, levels, figures })
    }
}

/// The height slice of level k of `levels` over [0, max_fade) (`None`:
/// opaque curves, one level where every point is closed).
pub(crate) fn slice(k: u32, levels: u32, max_fade: f64, transmissive: bool) -> Option<(f64, f64)> {
    transmissive.then(|| (k as f64 / levels as f64 * max_fade, (k + 1) as f64 / levels as f64 * max_fade))
}

/// The closed part of segment a → b (fades fa, fb, linear between) at
/// height h: where f > h, as a parameter range; `None` where empty.
pub(crate) fn closed_range(fa: f64, fb: f64, h: f64) -> Option<(f64, f64)> {
    match (fa > h, fb > h) {
        (true, true) => Some((0.0, 1.0)),
        (false, false) => None,
        (true, false) => Some((0.0, (fa - h) / (fa - fb))),
        (false, true) => Some(((h - fa) / (fb - fa), 1.0)),
    }
}

/// One crossing of a grid edge by a piece.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Crossing {
    /// 2n: the edge from node n to its east neighbour; 2n + 1: to its
    /// south neighbour (row j + 1).
    pub edge: usize,
    /// Fraction of the edge from node n.
    pub f: f64,
    /// The piece's parameter at the crossing.
    pub t: f64,
    /// The gray of the curve's side that node n is on, and of the other node's.
    pub gray_first: f64,
    pub gray_second: f64,
}

/// Calls `visit` with every crossing of a grid edge by `pc`.
pub(crate) fn for_each_crossing(g: &Grid, pc: &Piece, mut visit: impl FnMut(Crossing)) {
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
                let (xa, ya) = g.pos(i, j);
                let (xb, yb) = g.pos(i + 1, j);
                visit(Crossing {
                    edge: 2 * (j * g.nx + i),
                    f: fi - i as f64,
                    t,
                    gray_first: pc.side_gray(xa, ya),
                    gray_second: pc.side_gray(xb, yb),
                });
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
                let (xa, ya) = g.pos(i, j);
                let (xb, yb) = g.pos(i, j + 1);
                visit(Crossing {
                    edge: 2 * (j * g.nx + i) + 1,
                    f: fj - j as f64,
                    t,
                    gray_first: pc.side_gray(xa, ya),
                    gray_second: pc.side_gray(xb, yb),
                });
            }
        }
    }
}

/// The area of the square [−hx/2, hx/2] × [−hy/2, hy/2] (centred on the
/// origin) beyond the line through `p` with direction `d`: on the side
/// that does not hold the centre. At most half the square.
pub(crate) fn far_area(p: (f64, f64), d: (f64, f64), hx: f64, hy: f64) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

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
