//! Geometry-query scenes on the GPU, one shape for both backends: the
//! primitives plus, for `rq`, an acceleration structure, or for `bvh`, a
//! CPU-built BVH (crate::bvh). Shaders include glsl/queries.glsl and
//! take the two bindings of [`SegmentScene::binds`] (the path tracer's strip
//! scene, render::pathtrace::scene, has the same shape).
//!
//! Shaders reach the arrays through device addresses kept in a small header
//! buffer, not through storage-buffer bindings. On lavapipe (Mesa 25.0) a
//! storage-buffer load at a per-invocation offset is a loop over the 8 lanes
//! with a bounds check per component, while a buffer-reference load is one
//! masked gather: `flowmc bench queries` measured, on this 2-core machine with
//! one lavapipe thread, 1.23–1.48 Mq/s capped segment queries through
//! bindings against 2.09–2.41 through addresses (same nodes). On GPUs both are
//! plain loads. The bvh backend also stores primitives in leaf order (no
//! index indirection) and quantizes segment-node boxes to 16 bits (six words
//! a node instead of twelve): 2.50–2.66 Mq/s on the same measure.
//!
//! Also the batch query kernel runner (query_segments.comp here,
//! query_strips.comp in render::pathtrace::scene) that the tests check against
//! src/reference/ and `flowmc bench queries` times.

use std::sync::Arc;

use ash::vk;

use super::accel::{Accel, Geometry};
use super::buffer::{Buffer, MemoryKind};
use super::command::{Bind, SubmitReport, groups_1d};
use super::context::Context;
use super::device::Backend;
use super::error::{GpuError, GpuResult};
use super::pipeline::{BindingKind, ComputePipeline};
use super::shared::{LineGray, Segment, SegmentQueryParams, SegmentSceneHeader};

/// Leaf size of the compute BVH.
const MAX_LEAF: usize = 4;
/// The longest mean cell list the bvh backend uses instead of the entry
/// subtrees. Measured with `flowmc bench wos` / `bench queries` on lavapipe:
/// mean 11.8 (the default scene, entry radius d_sep/2) made walks 1.24x
/// faster; 27.7 (a 100k soup, R = 2/sqrt(N)) made capped queries 0.8x as
/// fast, 132 (the default scene, entry radius 2 d_sep) 0.33x.
const MAX_MEAN_CELL_LIST: usize = 16;

/// What backs a scene: its header (binding +0) and the arrays it points to,
/// plus for `rq` the acceleration structure (binding +1).
struct Backing {
    header: Buffer,
    /// Kept alive for the addresses in `header`.
    _arrays: Vec<Buffer>,
    accel: Option<Accel>,
}

impl Backing {
    fn binds(&self) -> [Bind<'_>; 2] {
        match &self.accel {
            Some(a) => [Bind::Buffer(&self.header), Bind::Accel(a.tlas())],
            None => [Bind::Buffer(&self.header), Bind::Buffer(&self.header)],
        }
    }
}

/// A device-local copy of `data`; an empty array gets one zeroed element, so
/// that it still has an address (the header's counts say it is empty).
pub fn device_buffer<T: bytemuck::Pod>(ctx: &Arc<Context>, name: &str, data: &[T]) -> GpuResult<Buffer> {
    let zero = [T::zeroed()];
    let data = if data.is_empty() { &zero[..] } else { data };
    Buffer::from_slice(ctx, name, data, MemoryKind::Device, vk::BufferUsageFlags::empty())
}

/// The two binding kinds a query scene takes under `backend` (+0 header,
/// +1 TLAS or the header again).
pub fn scene_binding_kinds(backend: Backend) -> [BindingKind; 2] {
    match backend {
        Backend::Rq => [BindingKind::StorageBuffer, BindingKind::AccelerationStructure],
        Backend::Bvh => [BindingKind::StorageBuffer; 2],
    }
}

/// Segments for distance queries.
pub struct SegmentScene {
    backing: Backing,
    /// The capsule radius R the rq structure was built with (rq queries cap
    /// at most there); the bvh backend accepts any cap, or none.
    pub radius: f32,
    /// The largest fade of any segment end (the header's `max_fade`).
    pub max_fade: f32,
    pub count: usize,
    /// Build time: GPU ms (rq) or CPU ms (bvh).
    pub build_ms: Option<f64>,
    /// bvh: queries within the entry radius test their cell's segment list
    /// (short lists), not the entry subtrees (long ones).
    pub cell_lists: bool,
}

/// Checks segments for NaN/infinite values and count: an error naming the first.
pub fn check_segments(segments: &[Segment]) -> GpuResult<()> {
    if segments.len() >= crate::bvh::MAX_LEAF_PRIMS {
        return Err(GpuError::Limit(format!(
            "{} segments: a scene holds fewer than {}",
            segments.len(),
            crate::bvh::MAX_LEAF_PRIMS
        )));
    }
    for (i, s) in segments.iter().enumerate() {
        let v = [s.ax, s.ay, s.bx, s.by, s.fade_a, s.fade_b];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(GpuError::Limit(format!("segment {i} has a non-finite coordinate or fade: {v:?}")));
        }
    }
    Ok(())
}

impl SegmentScene {
    /// Uploads `segments` and builds the backend's structure; `radius` is
    /// the capsule radius R (> 0), kept in the scene header: the rq
    /// structure is built for it and the bvh's entry grid answers it.
    /// Queries report a segment by its index here. rq keeps the order given
    /// (put segments in Morton order for lavapipe's builder); bvh stores
    /// them in leaf order.
    pub fn new(ctx: &Arc<Context>, segments: &[Segment], radius: f32) -> GpuResult<SegmentScene> {
        Self::with_grays(ctx, segments, &[], radius, radius)
    }

    /// The same with the grays of every streamline, indexed by
    /// [`Segment::line`] (diffusion curves; each line index must have one),
    /// and the bvh's entry grid built for caps up to `entry_radius` (≤ R):
    /// queries with larger caps try that radius first. Walks over
    /// evenly-spaced streamlines are nearly always within d_sep/2 of a line,
    /// and an entry radius of R/4 = d_sep/2 (finer cells, smaller subtrees)
    /// was measured 1.3x faster than R on the default scene (`flowmc bench
    /// wos`).
    pub fn with_grays(
        ctx: &Arc<Context>,
        segments: &[Segment],
        grays: &[LineGray],
        radius: f32,
        entry_radius: f32,
    ) -> GpuResult<SegmentScene> {
        check_segments(segments)?;
        if !(radius.is_finite() && radius > 0.0) {
            return Err(GpuError::Limit(format!("capsule radius {radius}: must be > 0")));
        }
        if !grays.is_empty()
            && let Some((i, s)) = segments.iter().enumerate().find(|(_, s)| s.line as usize >= grays.len())
        {
            return Err(GpuError::Internal(format!(
                "segment {i} belongs to line {} but only {} lines have grays",
                s.line,
                grays.len()
            )));
        }
        let with_id = |i: usize| Segment { id: i as u32, ..segments[i] };
        let max_fade = segments.iter().map(|s| s.fade_a.max(s.fade_b)).fold(0.0f32, f32::max);
        let mut header = SegmentSceneHeader {
            segment_count: segments.len() as u32,
            line_count: grays.len() as u32,
            radius,
            max_fade,
            ..Default::default()
        };
        let gray_buffer = device_buffer(ctx, "segments.grays", grays)?;
        header.lines = gray_buffer.shader_address()?;
        let mut cell_lists = false;
        let (arrays, accel, build_ms) = match ctx.backend() {
            Backend::Rq => {
                let capsules: Vec<[f32; 6]> = crate::bvh::segment_boxes(segments, radius)
                    .into_iter()
                    .map(|b| [b[0], b[1], -radius, b[3], b[4], radius])
                    .collect();
                let accel = Accel::build(ctx, "segments", Geometry::Aabbs(&capsules))?;
                let ms = accel.build_ms;
                let segs = device_buffer(ctx, "segments", &(0..segments.len()).map(with_id).collect::<Vec<_>>())?;
                header.segments = segs.shader_address()?;
                (vec![segs, gray_buffer], Some(accel), ms)
            }
            Backend::Bvh => {
                let t = std::time::Instant::now();
                let bvh = crate::bvh::build(&crate::bvh::segment_boxes(segments, 0.0), MAX_LEAF);
                let (nodes, frame) = crate::bvh::segment_nodes(&bvh);
                let grid = crate::bvh::entry_grid(&bvh, entry_radius.min(radius));
                let leaf_order: Vec<Segment> = bvh.prim_index.iter().map(|&i| with_id(i as usize)).collect();
                let segs = device_buffer(ctx, "segments", &leaf_order)?;
                let node_count = nodes.len() as u32;
                let nodes = device_buffer(ctx, "segments.bvh_nodes", &nodes)?;
                header.segments = segs.shader_address()?;
                header.nodes = nodes.shader_address()?;
                header.node_count = node_count;
                header.frame = frame;
                // Short cell lists beat the entry subtrees (no traversal at all);
                // long ones lose to them.
                let (offsets, items) =
                    grid.as_ref().map_or((vec![], vec![]), |g| crate::bvh::cell_lists(&leaf_order, g));
                cell_lists = !items.is_empty() && items.len() <= MAX_MEAN_CELL_LIST * offsets.len();
                let ms = t.elapsed().as_secs_f64() * 1e3;
                let slots = grid.as_ref().filter(|_| !cell_lists).map_or(&[][..], |g| &g.slots[..]);
                let entries = device_buffer(ctx, "segments.entry_grid", slots)?;
                header.entries = entries.shader_address()?;
                let (offsets, items) = if cell_lists { (offsets, items) } else { (vec![], vec![]) };
                let offsets = device_buffer(ctx, "segments.cell_offsets", &offsets)?;
                let items = device_buffer(ctx, "segments.cell_items", &items)?;
                if cell_lists {
                    header.cell_offsets = offsets.shader_address()?;
                    header.cell_items = items.shader_address()?;
                }
                if let Some(g) = &grid {
                    header.grid = [g.origin[0], g.origin[1], 1.0 / g.cell[0], 1.0 / g.cell[1]];
                    header.grid_dims = g.dims;
                    header.entry_radius = g.radius;
                }
                (vec![segs, nodes, entries, offsets, items, gray_buffer], None, Some(ms))
            }
        };
        let header = device_buffer(ctx, "segments.header", &[header])?;
        Ok(SegmentScene {
            backing: Backing { header, _arrays: arrays, accel },
            radius,
            max_fade,
            count: segments.len(),
            build_ms,
            cell_lists,
        })
    }

    /// Bindings +0, +1 of queries.glsl's segment interface.
    pub fn binds(&self) -> [Bind<'_>; 2] {
        self.backing.binds()
    }
}

/// One answer of query_segments.comp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentAnswer {
    pub distance: f32,
    /// `None`: nothing closer than the cap.
    pub segment: Option<u32>,
    pub left: bool,
    /// The segment's [`Segment::line`] (`None` with `segment`).
    pub line: Option<u32>,
}

/// Runs one batch kernel over `inputs`: the scene's two bindings, then the
/// input and a vec4 per item of output; returns the raw outputs.
pub(crate) fn run_batch<I: bytemuck::Pod, P: bytemuck::Pod>(
    ctx: &Arc<Context>,
    scene: [Bind<'_>; 2],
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
        &[k[0], k[1], BindingKind::StorageBuffer, BindingKind::StorageBuffer],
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
                &[b[0], b[1], Bind::Buffer(&input), Bind::Buffer(&out)],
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
    if ctx.backend() == Backend::Rq && !(cap > 0.0 && cap <= scene.radius) {
        return Err(GpuError::Internal(format!(
            "rq segment queries are capped at most at the build radius {} (got {cap})",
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
            let (seg, line) = (r[1].to_bits(), r[3].to_bits());
            SegmentAnswer {
                distance: r[0],
                segment: (seg != u32::MAX).then_some(seg),
                left: r[2] > 0.5,
                line: (line != u32::MAX).then_some(line),
            }
        })
        .collect();
    Ok((answers, report))
}
