//! The path tracer's strips on the GPU, one shape for both backends (as
//! gpu::queries' segment scene): on rq the strip triangles under a triangle
//! acceleration structure plus one unit normal a triangle; on bvh one
//! `StripPrism` a segment (its six triangles as two walls and a top) under
//! a BVH whose nodes hold both children's boxes in 16-bit quanta. pt.comp
//! traces it through queries.glsl's `trace_strips`; [`query_strips`] runs
//! the same function over a batch of rays for the tests (against the
//! brute-force triangle references in src/reference/queries.rs) and for
//! `flowmc bench queries`.

use std::sync::Arc;

use crate::geometry::strips::StripMesh;
use crate::gpu::accel::{Accel, Geometry};
use crate::gpu::queries::{device_buffer, run_batch};
use crate::gpu::shared::{RayQueryParams, StripNode, StripSceneHeader};
use crate::gpu::{Backend, Bind, Buffer, Context, GpuError, GpuResult, SubmitReport};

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

/// The strips on the GPU as queries.glsl's `trace_strips` reads them
/// (pt.comp, query_strips.comp).
pub struct StripScene {
    header: Buffer,
    _arrays: Vec<Buffer>,
    /// rq: the triangles' acceleration structure.
    accel: Option<Accel>,
    /// Primitives: triangles (rq) or segment prisms (bvh).
    pub count: usize,
    /// Build time: GPU ms (rq) or CPU ms (bvh).
    pub build_ms: Option<f64>,
}

impl StripScene {
    /// Uploads `mesh` and builds the backend's structure: on rq a triangle
    /// acceleration structure and one unit normal a triangle, on bvh one
    /// prism a segment under a quantized BVH.
    pub fn new(ctx: &Arc<Context>, mesh: &StripMesh) -> GpuResult<StripScene> {
        if let Some(i) = mesh.positions.iter().position(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(GpuError::Limit(format!("strip vertex {i} has a non-finite coordinate")));
        }
        let mut header = StripSceneHeader::default();
        let (arrays, accel, build_ms) = match ctx.backend() {
            Backend::Rq => {
                let soup = mesh.triangle_soup();
                let accel = Accel::build(ctx, "strips", Geometry::Triangles(&soup))?;
                let ms = accel.build_ms;
                let normals = device_buffer(ctx, "pt.normals", &mesh.unit_normals())?;
                header.prims = normals.shader_address()?;
                header.count = mesh.triangles.len() as u32;
                (vec![normals], Some(accel), ms)
            }
            Backend::Bvh => {
                let t = std::time::Instant::now();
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
                (vec![prims, nodes], None, Some(t.elapsed().as_secs_f64() * 1e3))
            }
        };
        let count = header.count as usize;
        let header = device_buffer(ctx, "pt.strips", &[header])?;
        Ok(StripScene { header, _arrays: arrays, accel, count, build_ms })
    }

    /// Bindings +0, +1 of queries.glsl's strip interface.
    pub fn binds(&self) -> [Bind<'_>; 2] {
        match &self.accel {
            Some(a) => [Bind::Buffer(&self.header), Bind::Accel(a.tlas())],
            None => [Bind::Buffer(&self.header), Bind::Buffer(&self.header)],
        }
    }
}

/// One answer of query_strips.comp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripAnswer {
    /// The hit's ray parameter; tmax where nothing was hit.
    pub t: f32,
    /// The face's unit normal (from its triangles' winding); `None`: no hit.
    pub normal: Option<[f32; 3]>,
}

/// Traces rays `(origin, tmin, direction, tmax)` through the strips as
/// pt.comp does: closest hits, or any-hit visibility with `shadow` (then
/// only `normal.is_some()` is meaningful).
pub fn query_strips(
    ctx: &Arc<Context>,
    scene: &StripScene,
    rays: &[[f32; 8]],
    shadow: bool,
) -> GpuResult<(Vec<StripAnswer>, SubmitReport)> {
    let params = RayQueryParams { count: rays.len() as u32, shadow: u32::from(shadow), _pad0: 0, _pad1: 0 };
    let timer = if shadow { "shadow rays" } else { "closest-hit rays" };
    let (raw, report) = run_batch(ctx, scene.binds(), "query_strips", timer, rays, rays.len(), &params)?;
    let answers = raw
        .iter()
        .map(|r| {
            let n = [r[1], r[2], r[3]];
            StripAnswer { t: r[0], normal: (n != [0.0; 3]).then_some(n) }
        })
        .collect();
    Ok((answers, report))
}
