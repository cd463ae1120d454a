//! The grid solver in compute shaders (glsl/grid.comp, one op a dispatch).
//!
//! The host finds, once for all heights, every crossing of a grid edge by
//! a curve segment (sorted along each edge, with its fade: a crossing
//! exists at the heights below it) and the segments near each node's
//! cell (the candidates of the anti-aliasing); everything per height runs
//! on the GPU: assembly, the multigrid hierarchy, CG, the anti-aliased sum.
//!
//! CG's scalars stay on the GPU; the host records a level's setup and as
//! many iterations as the last level took (plus one), reads the scalars
//! back, and records two more at a time until the level is done. Every
//! iteration op returns at once after convergence, so a spare iteration
//! costs its dispatches only. Reductions run in a fixed order: the same
//! input on the same device gives the same bits.

use std::sync::Arc;
use std::time::Instant;

use ash::vk;

use super::{
    COARSE_SCALE, COARSEST_NODES, Grid, GridFigures, GridSettings, MAX_ITERATIONS, MIN_THETA, Piece, Problem,
    for_each_crossing, slice,
};
use crate::gpu::shared::*;
use crate::gpu::{Buffer, ComputePipeline, Context, GpuError, GpuResult, MemoryKind, Recorder, groups_1d};
use crate::streamlines::Streamlines;

/// Iterations recorded for the first level (the later ones record what
/// the level before took, plus one).
const FIRST_CHUNK: u32 = 8;
/// Iterations a follow-up submission records.
const MORE_CHUNK: u32 = 2;

/// The host-built tables of one grid: edge crossings, segments in node
/// units, and the near-node candidates.
pub(crate) struct Tables {
    /// Per edge (2n: east of node n, 2n + 1: south), the start of its
    /// crossings; 2 nodes + 1 entries.
    pub edge_start: Vec<u32>,
    /// The edges with crossings, ascending.
    pub busy_edges: Vec<u32>,
    /// (fraction from the edge's first node, fade, gray of its side, gray beyond).
    pub crossings: Vec<[f32; 4]>,
    /// Two per segment: (p, q) in node units, (fade p, fade q, left, right).
    pub segments: Vec<[f32; 4]>,
    pub near_nodes: Vec<u32>,
    pub near_start: Vec<u32>,
    pub near_segments: Vec<u32>,
}

impl Tables {
    pub fn new(g: &Grid, segs: &[Piece]) -> Tables {
        let n = g.nx * g.ny;
        // Crossings, by edge and then by fraction (stable: ties keep the
        // segments' order, as the reference offers them).
        let mut found: Vec<(u32, [f32; 4])> = Vec::new();
        for pc in segs {
            for_each_crossing(g, pc, |c| {
                found.push((
                    c.edge as u32,
                    [c.f as f32, pc.fade(c.t) as f32, c.gray_first as f32, c.gray_second as f32],
                ));
            });
        }
        found.sort_by(|a, b| a.0.cmp(&b.0).then(a.1[0].total_cmp(&b.1[0])));
        let mut edge_start = vec![0u32; 2 * n + 1];
        for (e, _) in &found {
            edge_start[*e as usize + 1] += 1;
        }
        for e in 0..2 * n {
            edge_start[e + 1] += edge_start[e];
        }
        let mut busy_edges: Vec<u32> = found.iter().map(|(e, _)| *e).collect();
        busy_edges.dedup();
        let crossings = found.into_iter().map(|(_, c)| c).collect();
        // Segments in node units: node (i, j) at (i, j), j down.
        let node = |p: (f64, f64)| [((p.0 - g.x0) / g.hx) as f32, ((g.y0 - p.1) / g.hy) as f32];
        let mut segments = Vec::with_capacity(2 * segs.len());
        for pc in segs {
            let (p, q) = (node(pc.p), node(pc.q));
            segments.push([p[0], p[1], q[0], q[1]]);
            segments.push([pc.fp as f32, pc.fq as f32, pc.left as f32, pc.right as f32]);
        }
        // Candidates: segments within half a cell diagonal of the node (a
        // superset of the pieces that reach into its cell at any height).
        let r2 = 0.25 * (g.hx * g.hx + g.hy * g.hy) * (1.0 + 1e-6);
        let (rx, ry) = ((r2.sqrt() / g.hx).ceil() as i64, (r2.sqrt() / g.hy).ceil() as i64);
        let mut pairs: Vec<u64> = Vec::new();
        for (k, pc) in segs.iter().enumerate() {
            let (p, q) = (node(pc.p), node(pc.q));
            let i0 = (p[0].min(q[0]).floor() as i64 - rx).max(0);
            let i1 = (p[0].max(q[0]).ceil() as i64 + rx).min(g.nx as i64 - 1);
            let j0 = (p[1].min(q[1]).floor() as i64 - ry).max(0);
            let j1 = (p[1].max(q[1]).ceil() as i64 + ry).min(g.ny as i64 - 1);
            let (dx, dy) = (pc.q.0 - pc.p.0, pc.q.1 - pc.p.1);
            let len2 = dx * dx + dy * dy;
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let (x, y) = g.pos(i as usize, j as usize);
                    let t =
                        if len2 > 0.0 { (((x - pc.p.0) * dx + (y - pc.p.1) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
                    let (cx, cy) = (pc.p.0 + t * dx - x, pc.p.1 + t * dy - y);
                    if cx * cx + cy * cy <= r2 {
                        pairs.push(((j as u64 * g.nx as u64 + i as u64) << 32) | k as u64);
                    }
                }
            }
        }
        pairs.sort_unstable();
        let (mut near_nodes, mut near_start, mut near_segments) = (Vec::new(), Vec::new(), Vec::new());
        for (idx, key) in pairs.iter().enumerate() {
            let node = (key >> 32) as u32;
            if near_nodes.last() != Some(&node) {
                near_nodes.push(node);
                near_start.push(idx as u32);
            }
            near_segments.push(*key as u32);
        }
        near_start.push(pairs.len() as u32);
        Tables { edge_start, busy_edges, crossings, segments, near_nodes, near_start, near_segments }
    }
}

/// Sizes of the multigrid levels, finest first (as the reference builds them).
fn hierarchy_sizes(nx: usize, ny: usize) -> Vec<(usize, usize)> {
    let mut sizes = vec![(nx, ny)];
    while let Some(&(x, y)) = sizes.last() {
        if x * y <= COARSEST_NODES || (x == 1 && y == 1) {
            break;
        }
        sizes.push((x.div_ceil(2), y.div_ceil(2)));
    }
    sizes
}

/// One multigrid level: its operator, x and b (level 0's x is CG's z,
/// its b CG's r).
struct Level {
    nx: u32,
    ny: u32,
    diag: Buffer,
    cx: Buffer,
    cy: Buffer,
    x: Buffer,
    b: Buffer,
}

/// A buffer's address, as the push constants hold it.
/// `b`'s address as the shaders hold it. The one way it can fail, a
/// device without buffer device addresses, is refused before a solve
/// starts (`grid::solve`; and by [`solve`] itself): 0 is never pushed.
fn at(b: &Buffer) -> [u32; 2] {
    b.shader_address().unwrap_or_default()
}

/// Everything a solve records with.
struct Solver {
    /// grid.comp (element-wise ops) and grid_reduce.comp (with barriers).
    pipeline: ComputePipeline,
    reduce_pipeline: ComputePipeline,
    levels: Vec<Level>,
    u: Buffer,
    p: Buffer,
    ap: Buffer,
    rhs: Buffer,
    sum: Buffer,
    pixels: Buffer,
    scalars: Buffer,
    readback: Buffer,
    /// Workgroups (x, y) of the reductions.
    reduce_groups: [u32; 2],
    width: u32,
    height: u32,
    near: u32,
    /// Push constants every op starts from (the addresses of the state
    /// and scalars, and the height slice being recorded).
    base: std::cell::Cell<GridParams>,
}

impl Solver {
    /// Records `p` (over the base) as one dispatch of `groups`.
    fn run(&self, rec: &mut Recorder<'_>, p: GridParams, groups: [u32; 3]) -> GpuResult<()> {
        let with_barriers = matches!(
            p.op,
            GRID_OP_DOT | GRID_OP_RESIDUAL | GRID_OP_APPLY | GRID_OP_UPDATE_UR | GRID_OP_FINISH | GRID_OP_COARSEST
        );
        let pipeline = if with_barriers { &self.reduce_pipeline } else { &self.pipeline };
        rec.dispatch(pipeline, &[], bytemuck::bytes_of(&p), groups)
    }

    /// The params of an op on level `l` (its sizes and operator; the next
    /// coarser level's sizes).
    fn on(&self, op: u32, l: usize, flags: u32) -> GridParams {
        let lv = &self.levels[l];
        let (nxc, nyc) = self.levels.get(l + 1).map_or((0, 0), |c| (c.nx, c.ny));
        GridParams {
            op,
            flags,
            nx: lv.nx,
            ny: lv.ny,
            nxc,
            nyc,
            diag: at(&lv.diag),
            cx: at(&lv.cx),
            cy: at(&lv.cy),
            ..self.base.get()
        }
    }

    /// An element-wise op over w × h lanes.
    fn grid2(&self, rec: &mut Recorder<'_>, p: GridParams, w: u32, h: u32) -> GpuResult<()> {
        self.run(rec, p, [w.div_ceil(32), h.div_ceil(8), 1])
    }

    /// A reduction over the fine nodes, then its FINISH.
    fn reduce(&self, rec: &mut Recorder<'_>, p: GridParams, finish: u32) -> GpuResult<()> {
        self.run(rec, p, [self.reduce_groups[0], self.reduce_groups[1], 1])?;
        let always = p.flags & GRID_ALWAYS;
        let partials = self.reduce_groups[0] * self.reduce_groups[1];
        self.run(
            rec,
            GridParams { op: GRID_OP_FINISH, flags: finish | always, nx: partials, ..self.base.get() },
            [1, 1, 1],
        )
    }

    fn sweep(&self, rec: &mut Recorder<'_>, l: usize, flags: u32) -> GpuResult<()> {
        let lv = &self.levels[l];
        let xc = self.levels.get(l + 1).map_or([0; 2], |c| at(&c.x));
        let p = GridParams {
            v0: at(&lv.x),
            v1: at(&lv.b),
            v2: xc,
            scale: COARSE_SCALE,
            ..self.on(GRID_OP_SWEEP, l, flags)
        };
        self.grid2(rec, p, lv.nx.div_ceil(2), lv.ny)
    }

    /// z = M r: one V-cycle from zero on level `l`.
    fn vcycle(&self, rec: &mut Recorder<'_>, l: usize) -> GpuResult<()> {
        let lv = &self.levels[l];
        if l + 1 == self.levels.len() {
            let p = GridParams { v0: at(&lv.x), v1: at(&lv.b), ..self.on(GRID_OP_COARSEST, l, 0) };
            return self.run(rec, p, [1, 1, 1]);
        }
        self.sweep(rec, l, GRID_SWEEP_ZERO | GRID_SWEEP_FRESH)?;
        self.sweep(rec, l, GRID_SWEEP_BLACK | GRID_SWEEP_FRESH)?;
        let c = &self.levels[l + 1];
        let p = GridParams { v0: at(&lv.x), v1: at(&lv.b), v2: at(&c.b), ..self.on(GRID_OP_RESTRICT, l, 0) };
        self.grid2(rec, p, c.nx, c.ny)?;
        self.vcycle(rec, l + 1)?;
        self.sweep(rec, l, GRID_SWEEP_BLACK | GRID_SWEEP_PROLONG)?;
        self.sweep(rec, l, 0)
    }

    /// z = M r, rz = r·z, p = z (+ beta p).
    fn direction(&self, rec: &mut Recorder<'_>, finish: u32, update: u32) -> GpuResult<()> {
        let l0 = &self.levels[0];
        self.vcycle(rec, 0)?;
        self.reduce(rec, GridParams { v0: at(&l0.b), v1: at(&l0.x), ..self.on(GRID_OP_DOT, 0, 0) }, finish)?;
        let p = GridParams { v0: at(&self.p), v1: at(&l0.x), ..self.on(GRID_OP_UPDATE_P, 0, update) };
        self.grid2(rec, p, l0.nx, l0.ny)
    }

    fn iteration(&self, rec: &mut Recorder<'_>) -> GpuResult<()> {
        let r = at(&self.levels[0].b);
        let p = GridParams { v0: at(&self.p), v1: at(&self.ap), ..self.on(GRID_OP_APPLY, 0, 0) };
        self.reduce(rec, p, GRID_FINISH_ALPHA)?;
        let p = GridParams {
            v0: at(&self.u),
            v1: at(&self.p),
            v2: r,
            v3: at(&self.ap),
            ..self.on(GRID_OP_UPDATE_UR, 0, 0)
        };
        self.reduce(rec, p, GRID_FINISH_REL)?;
        self.direction(rec, GRID_FINISH_BETA, 0)
    }

    /// The level's operator, hierarchy and CG start, for the base's slice.
    fn setup(&self, rec: &mut Recorder<'_>) -> GpuResult<()> {
        let l0 = &self.levels[0];
        let p = GridParams { v0: at(&self.rhs), ..self.on(GRID_OP_ASSEMBLE, 0, GRID_ALWAYS) };
        self.grid2(rec, p, l0.nx, l0.ny)?;
        for l in 0..self.levels.len() - 1 {
            let c = &self.levels[l + 1];
            let p = GridParams {
                v0: at(&c.diag),
                v1: at(&c.cx),
                v2: at(&c.cy),
                ..self.on(GRID_OP_COARSEN, l, GRID_ALWAYS)
            };
            self.grid2(rec, p, c.nx, c.ny)?;
        }
        let rhs = at(&self.rhs);
        self.reduce(rec, GridParams { v0: rhs, v1: rhs, ..self.on(GRID_OP_DOT, 0, GRID_ALWAYS) }, GRID_FINISH_BB)?;
        let p = GridParams { v0: at(&self.u), v1: rhs, v2: at(&l0.b), ..self.on(GRID_OP_RESIDUAL, 0, 0) };
        self.reduce(rec, p, GRID_FINISH_REL0)?;
        self.direction(rec, GRID_FINISH_RZ, GRID_UPDATE_P_INIT)
    }

    /// The solved level's share of the image: its node values, anti-aliased
    /// beside the curves, added to the sum.
    fn accumulate(&self, rec: &mut Recorder<'_>) -> GpuResult<()> {
        let l0 = &self.levels[0];
        let p = GridParams { v0: at(&self.u), v1: at(&self.sum), ..self.on(GRID_OP_ACCUMULATE, 0, GRID_ALWAYS) };
        self.grid2(rec, p, l0.nx, l0.ny)?;
        let p = GridParams { op: GRID_OP_CELLS, nx: self.near, ..p };
        self.run(rec, p, groups_1d(self.near as u64, 256))
    }

    fn image(&self, rec: &mut Recorder<'_>) -> GpuResult<()> {
        let p = GridParams {
            op: GRID_OP_PIXELS,
            flags: GRID_ALWAYS,
            nx: self.width,
            ny: self.height,
            v0: at(&self.sum),
            v1: at(&self.pixels),
            ..self.base.get()
        };
        self.grid2(rec, p, self.width, self.height)
    }

    fn read_scalars(&self) -> GpuResult<GridScalars> {
        let v: Vec<GridScalars> = self.readback.read_as()?;
        v.first().copied().ok_or_else(|| GpuError::Internal("grid: no scalars read back".into()))
    }
}

fn device_buffer<T: bytemuck::Pod>(ctx: &Arc<Context>, name: &str, data: &[T]) -> GpuResult<Buffer> {
    Buffer::from_slice(ctx, name, data, MemoryKind::Device, vk::BufferUsageFlags::empty())
}

fn scratch(ctx: &Arc<Context>, name: &str, floats: usize) -> GpuResult<Buffer> {
    Buffer::new(ctx, name, 4 * floats as u64, MemoryKind::Device, vk::BufferUsageFlags::empty())
}

/// Solves the diffusion-curve image of `lines` at `size` pixels in compute
/// shaders on `ctx`: gray per pixel, row 0 at the top.
pub fn solve(
    ctx: &Arc<Context>,
    lines: &Streamlines,
    size: [u32; 2],
    s: &GridSettings,
    progress: &mut dyn FnMut(u32),
) -> Result<(Vec<f32>, GridFigures), crate::Error> {
    if !ctx.info().buffer_device_address {
        return Err(crate::Error::Gpu(GpuError::Internal(format!(
            "grid shaders: {} has no buffer device addresses",
            ctx.info().name
        ))));
    }
    let Problem { grid: g, segs, max_fade, levels, mut figures } = Problem::new(lines, size, s)?;
    let t0 = Instant::now();
    let tables = Tables::new(&g, &segs);
    figures.cut_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let img = run(ctx, &g, size, s, levels, max_fade, &tables, &mut figures, progress)?;
    figures.solve_s = t1.elapsed().as_secs_f64();
    Ok((img, figures))
}

#[allow(clippy::too_many_arguments)]
fn run(
    ctx: &Arc<Context>,
    g: &Grid,
    size: [u32; 2],
    s: &GridSettings,
    levels: u32,
    max_fade: f64,
    tables: &Tables,
    figures: &mut GridFigures,
    progress: &mut dyn FnMut(u32),
) -> GpuResult<Vec<f32>> {
    let n = g.nx * g.ny;
    let sizes = hierarchy_sizes(g.nx, g.ny);
    figures.multigrid_levels = sizes.len() as u32;
    let mut levels_gpu = Vec::new();
    for (l, &(nx, ny)) in sizes.iter().enumerate() {
        let m = nx * ny;
        levels_gpu.push(Level {
            nx: nx as u32,
            ny: ny as u32,
            diag: scratch(ctx, &format!("grid.l{l}.diag"), m)?,
            cx: scratch(ctx, &format!("grid.l{l}.cx"), m)?,
            cy: scratch(ctx, &format!("grid.l{l}.cy"), m)?,
            x: scratch(ctx, &format!("grid.l{l}.x"), m)?,
            b: scratch(ctx, &format!("grid.l{l}.b"), m)?,
        });
    }
    let reduce_groups = [(g.nx as u32).div_ceil(32).min(8), (g.ny as u32).div_ceil(8).min(64)];
    let partials = reduce_groups[0] * reduce_groups[1];
    let partial = scratch(ctx, "grid.partial", partials as usize)?;
    let edge_start = device_buffer(ctx, "grid.edge_start", &tables.edge_start)?;
    let crossings = device_buffer(ctx, "grid.crossings", &tables.crossings)?;
    let segments = device_buffer(ctx, "grid.segments", &tables.segments)?;
    let near_nodes = device_buffer(ctx, "grid.near_nodes", &tables.near_nodes)?;
    let near_start = device_buffer(ctx, "grid.near_start", &tables.near_start)?;
    let near_segments = device_buffer(ctx, "grid.near_segments", &tables.near_segments)?;
    let scale = g.hx * g.hy;
    let state = GridState {
        nx: g.nx as u32,
        ny: g.ny as u32,
        width: size[0],
        height: size[1],
        supersample: s.supersample,
        partials,
        max_iterations: MAX_ITERATIONS,
        transmissive: s.transmissive as u32,
        wx: (scale / (g.hx * g.hx)) as f32,
        wy: (scale / (g.hy * g.hy)) as f32,
        aspect: (g.hy / g.hx) as f32,
        tolerance: s.tolerance as f32,
        min_theta: MIN_THETA as f32,
        pixel_norm: (1.0 / (levels as f64 * (s.supersample * s.supersample) as f64)) as f32,
        partial: partial.shader_address()?,
        edge_start: edge_start.shader_address()?,
        crossings: crossings.shader_address()?,
        segments: segments.shader_address()?,
        near_nodes: near_nodes.shader_address()?,
        near_start: near_start.shader_address()?,
        near_segments: near_segments.shader_address()?,
        ..Default::default()
    };
    let state_buffer = device_buffer(ctx, "grid.state", &[state])?;
    let scalars = device_buffer(ctx, "grid.scalars", &[GridScalars::default()])?;
    let push = std::mem::size_of::<GridParams>() as u32;
    let solver = Solver {
        pipeline: ComputePipeline::new(ctx, "grid", &[], push)?,
        reduce_pipeline: ComputePipeline::new(ctx, "grid_reduce", &[], push)?,
        levels: levels_gpu,
        u: device_buffer(ctx, "grid.u", &vec![0.5f32; n])?,
        p: scratch(ctx, "grid.p", n)?,
        ap: scratch(ctx, "grid.ap", n)?,
        rhs: scratch(ctx, "grid.rhs", n)?,
        sum: scratch(ctx, "grid.sum", n)?,
        pixels: scratch(ctx, "grid.pixels", size[0] as usize * size[1] as usize)?,
        base: std::cell::Cell::new(GridParams {
            scalars: scalars.shader_address()?,
            state: state_buffer.shader_address()?,
            ..Default::default()
        }),
        scalars,
        readback: Buffer::new(
            ctx,
            "grid.scalars.readback",
            std::mem::size_of::<GridScalars>() as u64,
            MemoryKind::Readback,
            vk::BufferUsageFlags::empty(),
        )?,
        reduce_groups,
        width: size[0],
        height: size[1],
        near: tables.near_nodes.len() as u32,
    };
    // Kept alive for the addresses in the state.
    let _tables = (partial, edge_start, crossings, segments, near_nodes, near_start, near_segments, state_buffer);
    let transmissive = s.transmissive;
    let mut chunk = FIRST_CHUNK;
    let mut previous = (0.0f32, 0.0f32);
    for k in 0..levels {
        let here = slice(k, levels, max_fade, transmissive).map_or((-1.0, 0.0), |(a, b)| (a as f32, b as f32));
        let mut first = true;
        loop {
            let sv = &solver;
            let with = |slice: (f32, f32)| {
                sv.base.set(GridParams { lo: slice.0, hi: slice.1, ..sv.base.get() });
                sv
            };
            ctx.submit(&format!("grid level {k}"), |rec| {
                if first {
                    if k == 0 {
                        rec.zero_buffer(&sv.sum);
                    } else {
                        // The last level's values, before this one moves them.
                        with(previous).accumulate(rec)?;
                    }
                    with(here).setup(rec)?;
                }
                for _ in 0..if first { chunk } else { MORE_CHUNK } {
                    sv.iteration(rec)?;
                }
                rec.copy_buffer(&sv.scalars, &sv.readback, std::mem::size_of::<GridScalars>() as u64);
                Ok(())
            })?;
            figures.submissions += 1;
            first = false;
            let sc = solver.read_scalars()?;
            if sc.done != 0 || sc.iterations >= MAX_ITERATIONS {
                figures.iterations += sc.iterations;
                figures.max_level_iterations = figures.max_level_iterations.max(sc.iterations);
                figures.max_relative_residual = figures.max_relative_residual.max(sc.rel as f64);
                chunk = sc.iterations + 1;
                break;
            }
        }
        previous = here;
        progress(k + 1);
    }
    let sv = &solver;
    sv.base.set(GridParams { lo: previous.0, hi: previous.1, ..sv.base.get() });
    ctx.submit("grid image", |rec| {
        sv.accumulate(rec)?;
        sv.image(rec)
    })?;
    figures.submissions += 1;
    solver.pixels.read_as()
}
