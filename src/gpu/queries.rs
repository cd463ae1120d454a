//! Geometry-query scenes on the GPU, one shape for both backends: the
//! primitives plus, for `rq`, an acceleration structure, or for `bvh`, a
//! CPU-built flattened BVH (bvh.rs). Shaders include glsl/queries.glsl and
//! take the three bindings of [`SegmentScene::binds`] / [`TriangleScene::binds`].
//!
//! Also the batch query kernels (query_segments.comp, query_triangles.comp)
//! that the tests check against src/reference/ and `flowmc bench queries` times.

use std::sync::Arc;

use ash::vk;

use super::accel::{Accel, Geometry};
use super::buffer::{Buffer, MemoryKind};
use super::command::{Bind, SubmitReport, groups_1d};
use super::context::Context;
use super::device::Backend;
use super::error::{GpuError, GpuResult};
use super::pipeline::{BindingKind, ComputePipeline};
use super::shared::{Segment, SegmentQueryParams, TriangleQueryParams};

/// Leaf size of the compute BVH.
const MAX_LEAF: usize = 4;

enum Backing {
    Rq { accel: Accel, unused: Buffer },
    Bvh { nodes: Buffer, prims: Buffer },
}

impl Backing {
    /// `segments`: the bvh backend stores the segment shader's wide nodes
    /// (bvh::segment_nodes) instead of plain BVH nodes.
    fn new(
        ctx: &Arc<Context>,
        name: &str,
        boxes: &[[f32; 6]],
        geometry: Geometry<'_>,
        segments: bool,
    ) -> GpuResult<(Backing, Option<f64>)> {
        Ok(match ctx.backend() {
            Backend::Rq => {
                let accel = Accel::build(ctx, name, geometry)?;
                let ms = accel.build_ms;
                let unused =
                    Buffer::new(ctx, &format!("{name}.unused"), 16, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
                (Backing::Rq { accel, unused }, ms)
            }
            Backend::Bvh => {
                let t = std::time::Instant::now();
                let bvh = super::bvh::build(boxes, MAX_LEAF);
                let ms = t.elapsed().as_secs_f64() * 1e3;
                let node_name = format!("{name}.bvh_nodes");
                let nodes = if segments {
                    let wide = super::bvh::segment_nodes(&bvh);
                    Buffer::from_slice(ctx, &node_name, &wide, MemoryKind::Device, vk::BufferUsageFlags::empty())?
                } else {
                    Buffer::from_slice(ctx, &node_name, &bvh.nodes, MemoryKind::Device, vk::BufferUsageFlags::empty())?
                };
                let prims = Buffer::from_slice(
                    ctx,
                    &format!("{name}.bvh_prims"),
                    &bvh.prim_index,
                    MemoryKind::Device,
                    vk::BufferUsageFlags::empty(),
                )?;
                (Backing::Bvh { nodes, prims }, Some(ms))
            }
        })
    }

    fn binds<'a>(&'a self, prims: &'a Buffer) -> [Bind<'a>; 3] {
        match self {
            Backing::Rq { accel, unused } => [Bind::Buffer(prims), Bind::Accel(accel.tlas()), Bind::Buffer(unused)],
            Backing::Bvh { nodes, prims: index } => [Bind::Buffer(prims), Bind::Buffer(nodes), Bind::Buffer(index)],
        }
    }
}

/// The three binding kinds a query scene takes under `backend`.
pub fn scene_binding_kinds(backend: Backend) -> [BindingKind; 3] {
    match backend {
        Backend::Rq => [BindingKind::StorageBuffer, BindingKind::AccelerationStructure, BindingKind::StorageBuffer],
        Backend::Bvh => [BindingKind::StorageBuffer; 3],
    }
}

/// Segments for distance queries.
pub struct SegmentScene {
    segments: Buffer,
    backing: Backing,
    /// The capsule radius R the rq structure was built with (queries must
    /// use cap = R there); the bvh backend accepts any cap, or none.
    pub radius: f32,
    pub count: usize,
    /// Build time: GPU ms (rq) or CPU ms (bvh).
    pub build_ms: Option<f64>,
}

/// Checks segments for NaN/infinite values: an error naming the first.
pub fn check_segments(segments: &[Segment]) -> GpuResult<()> {
    for (i, s) in segments.iter().enumerate() {
        let v = [s.ax, s.ay, s.bx, s.by, s.fade_a, s.fade_b];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(GpuError::Limit(format!("segment {i} has a non-finite coordinate or fade: {v:?}")));
        }
    }
    Ok(())
}

impl SegmentScene {
    /// Uploads `segments` (in the order given: put them in Morton order for
    /// lavapipe's builder) and builds the backend's structure; `radius` is
    /// the capsule radius R of the rq backend (> 0).
    pub fn new(ctx: &Arc<Context>, segments: &[Segment], radius: f32) -> GpuResult<SegmentScene> {
        check_segments(segments)?;
        if !(radius.is_finite() && radius > 0.0) {
            return Err(GpuError::Limit(format!("capsule radius {radius}: must be > 0")));
        }
        let boxes = super::bvh::segment_boxes(segments, 0.0);
        let capsules: Vec<[f32; 6]> = if ctx.backend() == Backend::Rq {
            super::bvh::segment_boxes(segments, radius)
                .into_iter()
                .map(|b| [b[0], b[1], -radius, b[3], b[4], radius])
                .collect()
        } else {
            Vec::new()
        };
        let (backing, build_ms) = Backing::new(ctx, "segments", &boxes, Geometry::Aabbs(&capsules), true)?;
        let seg_buf = Buffer::from_slice(ctx, "segments", segments, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        Ok(SegmentScene { segments: seg_buf, backing, radius, count: segments.len(), build_ms })
    }

    /// Bindings +0..+2 of queries.glsl's segment interface.
    pub fn binds(&self) -> [Bind<'_>; 3] {
        self.backing.binds(&self.segments)
    }
}

/// A triangle mesh for ray queries.
pub struct TriangleScene {
    vertices: Buffer,
    backing: Backing,
    pub count: usize,
    pub build_ms: Option<f64>,
}

impl TriangleScene {
    /// `vertices`: 3 per triangle, xyz used.
    pub fn new(ctx: &Arc<Context>, vertices: &[[f32; 4]]) -> GpuResult<TriangleScene> {
        if vertices.len() % 3 != 0 {
            return Err(GpuError::Limit(format!("{} vertices is not a whole number of triangles", vertices.len())));
        }
        if let Some(i) = vertices.iter().position(|v| v[..3].iter().any(|x| !x.is_finite())) {
            return Err(GpuError::Limit(format!("vertex {i} has a non-finite coordinate")));
        }
        let boxes = super::bvh::triangle_boxes(vertices);
        let (backing, build_ms) = Backing::new(ctx, "triangles", &boxes, Geometry::Triangles(vertices), false)?;
        let vbuf =
            Buffer::from_slice(ctx, "triangles.vertices", vertices, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        Ok(TriangleScene { vertices: vbuf, backing, count: vertices.len() / 3, build_ms })
    }

    pub fn binds(&self) -> [Bind<'_>; 3] {
        self.backing.binds(&self.vertices)
    }
}

/// One answer of query_segments.comp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentAnswer {
    pub distance: f32,
    /// `None`: nothing closer than the cap.
    pub segment: Option<u32>,
    pub left: bool,
}

/// One answer of query_triangles.comp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleAnswer {
    pub t: f32,
    pub prim: Option<u32>,
    pub bary: [f32; 2],
}

/// Runs one batch kernel over `inputs`: the scene's three bindings, then the
/// input and a vec4 per item of output; returns the raw outputs.
fn run_batch<I: bytemuck::Pod, P: bytemuck::Pod>(
    ctx: &Arc<Context>,
    scene: [Bind<'_>; 3],
    shader: &str,
    timer: &str,
    inputs: &[I],
    items: usize,
    params: &P,
) -> GpuResult<(Vec<[f32; 4]>, SubmitReport)> {
    let k = scene_binding_kinds(ctx.backend());
    let pipeline = ComputePipeline::new(
        ctx,
        shader,
        &[k[0], k[1], k[2], BindingKind::StorageBuffer, BindingKind::StorageBuffer],
        std::mem::size_of::<P>() as u32,
    )?;
    let input =
        Buffer::from_slice(ctx, &format!("{shader}.input"), inputs, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
    let out = Buffer::new(
        ctx,
        &format!("{shader}.output"),
        items as u64 * 16,
        MemoryKind::Device,
        vk::BufferUsageFlags::empty(),
    )?;
    let b = scene;
    let report = ctx.submit(shader, |rec| {
        rec.time(timer, |rec| {
            rec.dispatch(
                &pipeline,
                &[b[0], b[1], b[2], Bind::Buffer(&input), Bind::Buffer(&out)],
                bytemuck::bytes_of(params),
                groups_1d(items as u64, 64),
            )
        })
    })?;
    Ok((out.read_as()?, report))
}

/// Runs nearest-closed-segment queries `(x, y, h)`; `cap` 0 = uncapped (bvh
/// only); `mirrored` adds Neumann image borders over `domain`.
pub fn query_segments(
    ctx: &Arc<Context>,
    scene: &SegmentScene,
    queries: &[[f32; 3]],
    cap: f32,
    mirrored: Option<[f32; 4]>,
) -> GpuResult<(Vec<SegmentAnswer>, SubmitReport)> {
    if ctx.backend() == Backend::Rq && cap != scene.radius {
        return Err(GpuError::Internal(format!(
            "rq segment queries are capped at the build radius {} (got {cap})",
            scene.radius
        )));
    }
    let q: Vec<[f32; 4]> = queries.iter().map(|q| [q[0], q[1], q[2], 0.0]).collect();
    let params = SegmentQueryParams {
        count: q.len() as u32,
        cap,
        mirrored: u32::from(mirrored.is_some()),
        _pad0: 0,
        domain: mirrored.unwrap_or([0.0; 4]),
    };
    let (raw, report) = run_batch(ctx, scene.binds(), "query_segments", "segment queries", &q, q.len(), &params)?;
    let answers = raw
        .iter()
        .map(|r| {
            let seg = r[1].to_bits();
            SegmentAnswer { distance: r[0], segment: (seg != u32::MAX).then_some(seg), left: r[2] > 0.5 }
        })
        .collect();
    Ok((answers, report))
}

/// Runs rays `(origin, tmin, direction, tmax)`: closest hits, or any-hit
/// visibility with `shadow` (then only `prim.is_some()` is meaningful).
pub fn query_triangles(
    ctx: &Arc<Context>,
    scene: &TriangleScene,
    rays: &[[f32; 8]],
    shadow: bool,
) -> GpuResult<(Vec<TriangleAnswer>, SubmitReport)> {
    let params = TriangleQueryParams { count: rays.len() as u32, shadow: u32::from(shadow), _pad0: 0, _pad1: 0 };
    let timer = if shadow { "shadow rays" } else { "closest-hit rays" };
    let (raw, report) = run_batch(ctx, scene.binds(), "query_triangles", timer, rays, rays.len(), &params)?;
    Ok((
        raw.iter()
            .map(|r| {
                let p = r[1].to_bits();
                TriangleAnswer { t: r[0], prim: (p != u32::MAX).then_some(p), bary: [r[2], r[3]] }
            })
            .collect(),
        report,
    ))
}
