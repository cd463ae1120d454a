//! The path tracer as a [`Pass`] of the render runner: the strips on the
//! GPU (segment prisms under a quantized BVH on the bvh backend, triangles
//! under an acceleration structure on rq) and glsl/pt.comp's persistent
//! kernel over them.

use std::sync::Arc;

use serde::Serialize;

use super::material::MaterialWords;
use super::settings::{LIGHT_SCALE, LIGHT_Z, LightSampling, PtSettings, Sampler};
use crate::geometry::strips::{Frame, StripMesh};
use crate::gpu::queries::{TriangleScene, device_buffer};
use crate::gpu::shared::{
    PT_FLAG_AREA_SAMPLING, PT_FLAG_INDEPENDENT, PtCounters, PtParams, StripNode, StripSceneHeader,
};
use crate::gpu::{Backend, Bind, Buffer, Context, GpuResult, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::kernel::PersistentKernel;
use crate::render::method::MethodStats;
use crate::render::runner::{Batch, Pass, RunReport};
use crate::streamlines::{MAX_HEIGHT, Streamlines};

/// The strip scene of `lines` with `settings`: heights mapped onto the
/// `[pt] height` range, half-width in the rescaled frame.
pub fn strip_mesh(lines: &Streamlines, settings: &PtSettings, d_sep: f64) -> StripMesh {
    let frame = Frame::of(&lines.domain);
    let [lo, hi] = settings.height;
    let mut mapped = lines.clone();
    for l in &mut mapped.lines {
        l.height = lo + (hi - lo) * (l.height / MAX_HEIGHT).clamp(0.0, 1.0);
    }
    StripMesh::build(&mapped, settings.half_width * d_sep * frame.scale)
}

/// The figures of a path-tracing run (the stats' per-method object).
#[derive(Clone, Debug, Default, Serialize)]
pub struct PtFigures {
    pub paths: u64,
    /// Rays traced against the strips (closest hit and shadow).
    pub rays: u64,
    /// Surface interactions per path.
    pub mean_depth: f64,
    pub rays_per_s: f64,
    pub triangles: usize,
    pub lines: usize,
    pub material: &'static str,
    pub max_depth: u32,
    pub light_sampling: &'static str,
    pub sampler: &'static str,
}

/// The strips' BVH as pt.comp's bvh traversal reads it (gpu::shared::
/// StripNode): one node per interior node (or one for a tree that is a
/// single leaf, its second child empty), both children's boxes in 16-bit
/// quanta of the root box, rounded outwards by two quanta (bvh::quantize).
/// Returns the nodes and the frame's origin and quantum.
pub fn strip_nodes(bvh: &crate::bvh::Bvh) -> (Vec<StripNode>, [f32; 4], [f32; 4]) {
    use crate::bvh::{LEAF_BIT, child_codes, quantize, segment_frame};
    let Some(root) = bvh.nodes.first() else {
        return (Vec::new(), [0.0; 4], [1.0, 1.0, 1.0, 0.0]);
    };
    // segment_frame works per axis: x and y, then z twice.
    let fxy = segment_frame([root.lo_x, root.lo_y], [root.hi_x, root.hi_y]);
    let fz = segment_frame([root.lo_z, root.lo_z], [root.hi_z, root.hi_z]);
    let boxed = |c: usize| -> [u32; 3] {
        let n = &bvh.nodes[c];
        let xy = quantize([n.lo_x, n.lo_y, n.hi_x, n.hi_y], fxy);
        let z = quantize([n.lo_z, n.lo_z, n.hi_z, n.hi_z], fz);
        [xy[0], xy[1], (z[0] & 0xffff) | (z[1] & 0xffff) << 16]
    };
    let codes = child_codes(bvh);
    let node = |b0: [u32; 3], c0: u32, b1: [u32; 3], c1: u32| StripNode {
        boxes: [b0[0], b0[1], b0[2], b1[0]],
        rest: [b1[1], b1[2], c0, c1],
    };
    let frame = ([fxy[0], fxy[1], fz[0], 0.0], [fxy[2], fxy[3], fz[2], 0.0]);
    if root.count > 0 {
        return (vec![node(boxed(0), codes[0], [0xffff, 0, 0xffff], LEAF_BIT)], frame.0, frame.1);
    }
    let nodes = bvh
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.count == 0)
        .map(|(i, n)| node(boxed(i + 1), codes[i + 1], boxed(n.first as usize), codes[n.first as usize]))
        .collect();
    (nodes, frame.0, frame.1)
}

/// The strips on the GPU as pt.comp's strip queries read them.
struct StripScene {
    header: Buffer,
    _arrays: Vec<Buffer>,
    /// rq: the triangles' acceleration structure.
    triangles: Option<TriangleScene>,
}

impl StripScene {
    fn new(ctx: &Arc<Context>, mesh: &StripMesh) -> GpuResult<StripScene> {
        let mut header = StripSceneHeader::default();
        let (arrays, triangles) = match ctx.backend() {
            Backend::Rq => {
                let scene = TriangleScene::new(ctx, &mesh.triangle_soup())?;
                let normals = device_buffer(ctx, "pt.normals", &mesh.unit_normals())?;
                header.prims = normals.shader_address()?;
                header.count = mesh.triangles.len() as u32;
                (vec![normals], Some(scene))
            }
            Backend::Bvh => {
                let prisms = mesh.prisms();
                let boxes: Vec<[f32; 6]> = prisms
                    .iter()
                    .map(|p| {
                        let xs = [p.a[0], p.a[2], p.b[0], p.b[2]];
                        let ys = [p.a[1], p.a[3], p.b[1], p.b[3]];
                        let lo = |v: [f32; 4]| v.iter().copied().fold(f32::INFINITY, f32::min);
                        let hi = |v: [f32; 4]| v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                        [lo(xs), lo(ys), 0.0, hi(xs), hi(ys), p.height]
                    })
                    .collect();
                let bvh = crate::bvh::build(&boxes, crate::bvh::DEFAULT_MAX_LEAF);
                let leaf_order: Vec<_> = bvh.prim_index.iter().map(|&i| prisms[i as usize]).collect();
                let prims = device_buffer(ctx, "pt.prisms", &leaf_order)?;
                let (nodes, origin, quantum) = strip_nodes(&bvh);
                header.node_count = nodes.len() as u32;
                let nodes = device_buffer(ctx, "pt.bvh_nodes", &nodes)?;
                header.prims = prims.shader_address()?;
                header.nodes = nodes.shader_address()?;
                header.count = prisms.len() as u32;
                header.origin = origin;
                header.quantum = quantum;
                (vec![prims, nodes], None)
            }
        };
        let header = device_buffer(ctx, "pt.strips", &[header])?;
        Ok(StripScene { header, _arrays: arrays, triangles })
    }

    fn binds(&self) -> [Bind<'_>; 2] {
        match &self.triangles {
            Some(t) => [Bind::Buffer(&self.header), t.binds()[1]],
            None => [Bind::Buffer(&self.header), Bind::Buffer(&self.header)],
        }
    }
}

pub struct PtPass {
    kernel: PersistentKernel<PtParams, PtCounters>,
    scene: StripScene,
    _table: Buffer,
    params: PtParams,
    paths: u64,
    rays: u64,
    vertices: u64,
    figures: PtFigures,
}

impl PtPass {
    /// Uploads the strips of `lines` for a `size` image; `d_sep` is in
    /// domain units.
    pub fn new(
        ctx: &Arc<Context>,
        lines: &Streamlines,
        size: [u32; 2],
        settings: &PtSettings,
        d_sep: f64,
        seed: u32,
    ) -> Result<PtPass, crate::Error> {
        let mesh = strip_mesh(lines, settings, d_sep);
        if mesh.triangles.is_empty() {
            return Err(crate::Error::Input(format!(
                "pt: no strips to render ({} streamlines, none with two points)",
                lines.lines.len()
            )));
        }
        PtPass::with_mesh(ctx, &mesh, Frame::of(&lines.domain), size, settings, seed, lines.lines.len())
    }

    /// As [`PtPass::new`] with the mesh given (tests: no strips at all).
    pub fn with_mesh(
        ctx: &Arc<Context>,
        mesh: &StripMesh,
        frame: Frame,
        size: [u32; 2],
        settings: &PtSettings,
        seed: u32,
        line_count: usize,
    ) -> Result<PtPass, crate::Error> {
        settings.check().map_err(crate::Error::Input)?;
        let scene = StripScene::new(ctx, mesh)?;
        let words = MaterialWords::of(settings);
        let table = device_buffer(ctx, "pt.table", &words.table)?;
        let kernel = PersistentKernel::new(ctx, "pt", size)?;
        let top = mesh.positions.iter().fold(0.0f32, |m, p| m.max(p[2]));
        let params = PtParams {
            width: size[0],
            height: size[1],
            seed,
            max_depth: settings.max_depth,
            rr_depth: settings.rr_depth,
            flags: words.kind
                | if settings.light_sampling == LightSampling::Area { PT_FLAG_AREA_SAMPLING } else { 0 }
                | if settings.sampler == Sampler::Independent { PT_FLAG_INDEPENDENT } else { 0 },
            film: [
                frame.half_extent.x as f32,
                frame.half_extent.y as f32,
                top * (1.0 + 1e-6) + 1e-6,
                settings.ground as f32,
            ],
            light: [
                (LIGHT_SCALE * frame.half_extent.x) as f32,
                (LIGHT_SCALE * frame.half_extent.y) as f32,
                LIGHT_Z as f32,
                settings.radiance as f32,
            ],
            material: words.material,
            plastic: words.plastic,
            table: table.shader_address()?,
            ..Default::default()
        };
        let figures = PtFigures {
            triangles: mesh.triangles.len(),
            lines: line_count,
            material: settings.material.name(),
            max_depth: settings.max_depth,
            light_sampling: if settings.light_sampling == LightSampling::Area { "area" } else { "solid angle" },
            sampler: if settings.sampler == Sampler::Independent { "independent" } else { "sobol" },
            ..Default::default()
        };
        Ok(PtPass { kernel, scene, _table: table, params, paths: 0, rays: 0, vertices: 0, figures })
    }

    /// The figures so far; `render_s` gives rays_per_s.
    pub fn figures(&self, render_s: f64) -> PtFigures {
        let mut f = self.figures.clone();
        f.paths = self.paths;
        f.rays = self.rays;
        if self.paths > 0 {
            f.mean_depth = self.vertices as f64 / self.paths as f64;
        }
        if render_s > 0.0 {
            f.rays_per_s = self.rays as f64 / render_s;
        }
        f
    }
}

impl Pass for PtPass {
    fn name(&self) -> &'static str {
        "pt"
    }

    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()> {
        let params = PtParams { row0: batch.row0, rows: batch.rows, s0: batch.s0, s1: batch.s1, ..self.params };
        self.kernel.record(rec, acc, batch, self.scene.binds(), &params)
    }

    fn after_batch(&mut self) -> GpuResult<()> {
        let c = self.kernel.counters()?;
        self.paths += c.paths as u64;
        self.rays += c.rays_lo as u64 | (c.rays_hi as u64) << 32;
        self.vertices += c.vertices_lo as u64 | (c.vertices_hi as u64) << 32;
        Ok(())
    }

    fn encoding(&self) -> Encoding {
        Encoding::Radiometric
    }

    fn channels(&self) -> u32 {
        1
    }

    fn reset_counters(&mut self) {
        (self.paths, self.rays, self.vertices) = (0, 0, 0);
    }

    fn stats(&self, run: &RunReport) -> MethodStats {
        MethodStats::Pt(self.figures(run.render_s))
    }
}
