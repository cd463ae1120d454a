//! Host copies of every struct the shaders share with the host (their one
//! GLSL home is glsl/common.glsl). `#[repr(C)]` + bytemuck, explicit `_pad`
//! fields, const size checks; tests/it/layout.rs checks each member's name,
//! offset and type, the size, and the stride of every runtime array of it,
//! against the compiled SPIR-V, and that common.glsl declares no shared
//! struct this file lacks.

/// A shared struct's layout as the host sees it, for the SPIR-V check.
pub struct StructLayout {
    pub glsl_name: &'static str,
    pub size: usize,
    /// (member name, byte offset, GLSL type), in declaration order.
    pub members: &'static [(&'static str, usize, &'static str)],
}

/// The GLSL type a host field stands for (host arrays of 2–4 are vectors).
pub trait GlslType {
    const GLSL: &'static str;
}

macro_rules! glsl_type {
    ($($t:ty => $g:literal),* $(,)?) => { $(impl GlslType for $t { const GLSL: &'static str = $g; })* };
}

glsl_type! {
    u32 => "uint", f32 => "float", [u32; 2] => "uvec2", [u32; 4] => "uvec4", [f32; 2] => "vec2", [f32; 4] => "vec4",
}

/// Declares a shared struct and its [`StructLayout`].
macro_rules! gpu_struct {
    ($(#[$m:meta])* pub struct $name:ident { $($(#[$fm:meta])* pub $field:ident : $ty:ty),* $(,)? } size = $size:expr;) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name { $($(#[$fm])* pub $field: $ty),* }
        const _: () = assert!(std::mem::size_of::<$name>() == $size);
        impl $name {
            pub const LAYOUT: StructLayout = StructLayout {
                glsl_name: stringify!($name),
                size: std::mem::size_of::<$name>(),
                members: &[$((stringify!($field), std::mem::offset_of!($name, $field), <$ty as GlslType>::GLSL)),*],
            };
        }
    };
}

gpu_struct! {
    /// resolve.comp: accumulated (sum.rgb, count) -> mean * scale.
    pub struct ResolveParams {
        pub width: u32,
        pub height: u32,
        pub scale: f32,
        pub flags: u32,
    }
    size = 16;
}

/// `ResolveParams::flags`: clamp the result to [0, 1].
pub const RESOLVE_FLAG_CLAMP: u32 = 1;

gpu_struct! {
    /// rng_test.comp: raw RNG words for (pixel, sample, dim).
    pub struct RngTestParams {
        pub seed: u32,
        pub pixel_count: u32,
        pub samples: u32,
        pub dims: u32,
    }
    size = 16;
}

gpu_struct! {
    /// One streamline segment for WoS distance queries (queries.glsl): the
    /// fade f at both ends (linear in between; the segment exists at walk
    /// height h where f > h), and the streamline it belongs to. Its left side
    /// is to the left of a -> b. `id` is what queries report: the
    /// [`SegmentScene`](crate::gpu::queries::SegmentScene) sets it to the input
    /// index (the bvh backend stores segments in leaf order), so any value
    /// given is ignored.
    pub struct Segment {
        pub ax: f32,
        pub ay: f32,
        pub bx: f32,
        pub by: f32,
        pub fade_a: f32,
        pub fade_b: f32,
        pub line: u32,
        pub id: u32,
    }
    size = 32;
}

gpu_struct! {
    /// A node of the segment BVH as the shader reads it (bvh::segment_nodes):
    /// both children's 2D boxes in the parent, so one load decides both,
    /// quantized to 16 bits in the scene's frame ([`SegmentSceneHeader::frame`])
    /// and rounded outwards. `boxes`: child 0 as (lo.x | lo.y << 16, hi.x |
    /// hi.y << 16), then child 1. `children`: see [`LEAF_BIT`](crate::bvh::LEAF_BIT).
    pub struct SegmentNode {
        pub boxes: [u32; 4],
        pub children: [u32; 2],
        pub _pad0: u32,
        pub _pad1: u32,
    }
    size = 32;
}

gpu_struct! {
    /// The one storage buffer queries.glsl reads a segment scene through:
    /// device addresses of its arrays (loads through them are gathers on
    /// lavapipe, not per-lane loops; measured in the src/gpu/queries.rs module doc), the capsule radius R
    /// that bounds every WoS ball (so no shader can use another), the
    /// largest fade, and the bvh frame.
    pub struct SegmentSceneHeader {
        /// `Segment[]`: input order (rq) or leaf order (bvh).
        pub segments: [u32; 2],
        /// `SegmentNode[]` (bvh; 0 on rq).
        pub nodes: [u32; 2],
        /// `uvec4[]`: the [`EntryGrid`](crate::bvh::EntryGrid) slots (bvh).
        pub entries: [u32; 2],
        /// `LineGray[]`, indexed by [`Segment::line`] (may be empty).
        pub lines: [u32; 2],
        pub segment_count: u32,
        pub node_count: u32,
        pub line_count: u32,
        /// The capsule radius R.
        pub radius: f32,
        /// bvh: box coordinate q of a node means `frame.xy + q * frame.zw`.
        pub frame: [f32; 4],
        /// Entry grid: origin x, y, 1 / cell size x, y.
        pub grid: [f32; 4],
        pub grid_dims: [u32; 2],
        /// Caps up to this start at the entry grid (0: no grid).
        pub entry_radius: f32,
        /// The largest fade of any segment end.
        pub max_fade: f32,
        /// `uint[cells + 1]` (bvh): where each entry-grid cell's list starts.
        pub cell_offsets: [u32; 2],
        /// `uint[]`: leaf-order positions of the segments within
        /// `entry_radius` of each cell.
        pub cell_items: [u32; 2],
    }
    size = 112;
}

gpu_struct! {
    /// The grays on the two sides of one streamline (diffusion curves,
    /// eq. 6): `left` where cross(b − a, x − a) > 0.
    pub struct LineGray {
        pub left: f32,
        pub right: f32,
    }
    size = 8;
}

gpu_struct! {
    /// query_segments.comp: a batch of segment queries.
    pub struct SegmentQueryParams {
        pub count: u32,
        pub cap: f32,
        pub mirrored: u32,
        pub _pad0: u32,
        pub domain: [f32; 4],
    }
    size = 32;
}

gpu_struct! {
    /// wos.comp: one batch, samples `s0..s1` of rows `row0..row0 + rows`.
    pub struct WosParams {
        pub width: u32,
        pub height: u32,
        pub row0: u32,
        pub rows: u32,
        pub s0: u32,
        pub s1: u32,
        pub seed: u32,
        pub max_steps: u32,
        /// Domain units.
        pub epsilon: f32,
        /// Walk heights are U[0, h_max).
        pub h_max: f32,
        /// [`WOS_FLAG_OPAQUE`], [`WOS_FLAG_INDEPENDENT`].
        pub flags: u32,
        /// A step lands this much inside its ball (domain units).
        pub shrink: f32,
        pub domain: [f32; 4],
    }
    size = 64;
}

/// `WosParams::flags`: every curve point closed (`[wos] transmissive = false`).
pub const WOS_FLAG_OPAQUE: u32 = 1;
/// `WosParams::flags`: independent numbers instead of Owen-scrambled Sobol' points.
pub const WOS_FLAG_INDEPENDENT: u32 = 2;
/// `WosParams::flags`: the domain is periodic along x (walks wrap there).
pub const WOS_FLAG_WRAP_X: u32 = 4;
/// `WosParams::flags`: the domain is periodic along y.
pub const WOS_FLAG_WRAP_Y: u32 = 8;

gpu_struct! {
    /// wos_cache.comp: one dispatch of one stratum pass.
    pub struct WosCacheParams {
        pub width: u32,
        pub height: u32,
        pub seed: u32,
        pub max_steps: u32,
        /// Domain units.
        pub epsilon: f32,
        /// This pass's walk height; -1: every curve point closed.
        pub h: f32,
        pub shrink: f32,
        /// A ball lends to points within `reach` times its radius.
        pub reach: f32,
        /// round × strata + stratum: the random stream.
        pub pass_index: u32,
        /// [`WOS_CACHE_WALK`] or [`WOS_CACHE_RESOLVE`].
        pub mode: u32,
        pub strata: u32,
        /// 1: this pass ends its round.
        pub last: u32,
        pub domain: [f32; 4],
        /// Every pixel's point: its corner plus this, in pixels.
        pub jitter: [f32; 2],
        /// [`WOS_FLAG_WRAP_X`], [`WOS_FLAG_WRAP_Y`]: periodic axes.
        pub flags: u32,
        pub _pad1: u32,
    }
    size = 80;
}

/// `WosCacheParams::mode`: the walks and their lending.
pub const WOS_CACHE_WALK: u32 = 0;
/// `WosCacheParams::mode`: each pixel's ratio into its round.
pub const WOS_CACHE_RESOLVE: u32 = 1;

gpu_struct! {
    /// wos.comp's counters over a batch (64-bit ones as lo, hi words).
    pub struct WosCounters {
        pub walks: u32,
        pub steps_lo: u32,
        pub steps_hi: u32,
        pub limited: u32,
        pub slots_lo: u32,
        pub slots_hi: u32,
        /// The work counter lanes take pixels from.
        pub next_item: u32,
        pub _pad0: u32,
    }
    size = 32;
}

gpu_struct! {
    /// One segment of a strip as the bvh backend's strip queries see it: the
    /// vertical extrusion (0 ≤ z ≤ height) of the quad a_j a_{j+1} b_{j+1} b_j
    /// whose triangles are `geometry::strips`' (bit k of `faces`: triangle k
    /// of the segment kept).
    pub struct StripPrism {
        pub a: [f32; 4],
        pub b: [f32; 4],
        pub height: f32,
        pub faces: u32,
        pub id: u32,
        pub _pad0: u32,
    }
    size = 48;
}

/// `StripPrism::faces`: the wall at s − n f w (triangles 0, 1), the top's
/// two triangles, the wall at s + n f w (triangles 4, 5).
pub const STRIP_WALL_A: u32 = 3;
pub const STRIP_TOP_0: u32 = 4;
pub const STRIP_TOP_1: u32 = 8;
pub const STRIP_WALL_B: u32 = 48;

gpu_struct! {
    /// The strips for pt.comp: rq, the triangles' unit normals (`vec4[]`;
    /// the TLAS is bound next); bvh, `StripPrism[]` in leaf order and the
    /// `BvhNode[]` over them.
    pub struct StripSceneHeader {
        pub prims: [u32; 2],
        pub nodes: [u32; 2],
        pub count: u32,
        pub node_count: u32,
        pub _pad0: u32,
        pub _pad1: u32,
        /// bvh: the nodes' quantization frame, origin xyz (w unused).
        pub origin: [f32; 4],
        /// bvh: one quantum in x, y, z (w unused).
        pub quantum: [f32; 4],
    }
    size = 64;
}

gpu_struct! {
    /// A node of the strips' BVH (`render::pathtrace::strip_nodes`): both
    /// children's 3D boxes in 16-bit quanta, rounded outwards; child k's box
    /// is words 3k .. 3k + 2 of (`boxes`, `rest[0..2]`) as (lo.x | lo.y << 16,
    /// hi.x | hi.y << 16, lo.z | hi.z << 16); `rest[2..4]` are the children's
    /// codes ([`LEAF_BIT`](crate::bvh::LEAF_BIT)).
    pub struct StripNode {
        pub boxes: [u32; 4],
        pub rest: [u32; 4],
    }
    size = 32;
}

gpu_struct! {
    /// pt.comp: one batch, samples `s0..s1` of rows `row0..row0 + rows`, in
    /// the rescaled frame of `geometry::strips`.
    pub struct PtParams {
        pub width: u32,
        pub height: u32,
        pub row0: u32,
        pub rows: u32,
        pub s0: u32,
        pub s1: u32,
        pub seed: u32,
        /// Mitsuba's `max_depth` (2: direct light only).
        pub max_depth: u32,
        pub rr_depth: u32,
        /// `PT_MATERIAL_*` | `PT_FLAG_*`.
        pub flags: u32,
        pub _pad0: u32,
        pub _pad1: u32,
        /// Half width, half height, slab top, ground reflectance.
        pub film: [f32; 4],
        /// Half width, half height, z, radiance.
        pub light: [f32; 4],
        /// alpha, eta, diffuse reflectance, specular reflectance.
        pub material: [f32; 4],
        /// Specular sampling weight, internal reflectance, 1/eta², table size.
        pub plastic: [f32; 4],
        /// `float[]` external transmittance over cos θ.
        pub table: [u32; 2],
        pub _pad2: [u32; 2],
    }
    size = 128;
}

/// `PtParams::flags`: the line material.
pub const PT_MATERIAL_PLASTIC: u32 = 0;
pub const PT_MATERIAL_CONDUCTOR: u32 = 1;
pub const PT_MATERIAL_DIFFUSE: u32 = 2;
/// `PtParams::flags`: light samples uniform by area, as Mitsuba's.
pub const PT_FLAG_AREA_SAMPLING: u32 = 4;
/// `PtParams::flags`: independent random numbers (else Owen-scrambled Sobol').
pub const PT_FLAG_INDEPENDENT: u32 = 8;

gpu_struct! {
    /// pt.comp's counters over a batch (64-bit ones as lo, hi words).
    pub struct PtCounters {
        pub paths: u32,
        pub rays_lo: u32,
        pub rays_hi: u32,
        pub vertices_lo: u32,
        pub vertices_hi: u32,
        pub _pad0: u32,
        pub _pad1: u32,
        /// The work counter lanes take pixels from.
        pub next_item: u32,
    }
    size = 32;
}

gpu_struct! {
    /// bsdf_test.comp: one BSDF query per record.
    pub struct BsdfTestParams {
        pub count: u32,
        pub flags: u32,
        pub _pad0: u32,
        pub _pad1: u32,
        pub material: [f32; 4],
        pub plastic: [f32; 4],
        pub table: [u32; 2],
        pub _pad2: [u32; 2],
    }
    size = 64;
}

gpu_struct! {
    /// lic.comp: line integral convolution of rows `row0..row0 + rows`.
    pub struct LicParams {
        pub width: u32,
        pub height: u32,
        pub row0: u32,
        pub rows: u32,
        /// Kernel half-length L (2L + 1 samples one pixel apart).
        pub half_length: u32,
        /// [`LIC_FLAG_HANN`] | [`LIC_FLAG_SPEED`] | [`LIC_FLAG_RAMP`].
        pub flags: u32,
        pub min_speed: f32,
        pub max_speed: f32,
        /// Device addresses of the field (`vec2[]`) and the noise (`float[]`).
        pub field: [u32; 2],
        pub noise: [u32; 2],
    }
    size = 48;
}

/// `LicParams::flags`: Hann kernel (else box).
pub const LIC_FLAG_HANN: u32 = 1;
/// `LicParams::flags`: modulate by the velocity magnitude.
pub const LIC_FLAG_SPEED: u32 = 2;
/// `LicParams::flags`: the oriented ramp kernel (upstream samples only).
pub const LIC_FLAG_RAMP: u32 = 4;
/// `LicParams::flags`: the image is periodic along x (lookups wrap there).
pub const LIC_FLAG_WRAP_X: u32 = 8;
/// `LicParams::flags`: the image is periodic along y.
pub const LIC_FLAG_WRAP_Y: u32 = 16;

gpu_struct! {
    /// query_strips.comp: a batch of rays.
    pub struct RayQueryParams {
        pub count: u32,
        pub shadow: u32,
        pub _pad0: u32,
        pub _pad1: u32,
    }
    size = 16;
}

gpu_struct! {
    /// grid.comp and grid_reduce.comp: one op of the grid solver
    /// (src/render/grid/); the roles of `v0..v3` by op are in glsl/common.glsl.
    pub struct GridParams {
        /// `GRID_OP_*`.
        pub op: u32,
        pub flags: u32,
        pub nx: u32,
        pub ny: u32,
        pub nxc: u32,
        pub nyc: u32,
        /// The height slice [lo, hi) of the level being solved.
        pub lo: f32,
        pub hi: f32,
        pub scale: f32,
        pub _pad0: u32,
        pub _pad1: u32,
        pub _pad2: u32,
        pub diag: [u32; 2],
        pub cx: [u32; 2],
        pub cy: [u32; 2],
        pub v0: [u32; 2],
        pub v1: [u32; 2],
        pub v2: [u32; 2],
        pub v3: [u32; 2],
        pub scalars: [u32; 2],
        pub state: [u32; 2],
    }
    size = 120;
}

gpu_struct! {
    /// What the once-a-level ops of the grid solver read (see glsl/common.glsl).
    pub struct GridState {
        pub nx: u32,
        pub ny: u32,
        pub width: u32,
        pub height: u32,
        pub supersample: u32,
        pub partials: u32,
        pub max_iterations: u32,
        pub transmissive: u32,
        pub wx: f32,
        pub wy: f32,
        pub aspect: f32,
        pub tolerance: f32,
        pub min_theta: f32,
        pub pixel_norm: f32,
        pub _pad0: u32,
        pub _pad1: u32,
        pub partial: [u32; 2],
        pub edge_start: [u32; 2],
        pub crossings: [u32; 2],
        pub segments: [u32; 2],
        pub near_nodes: [u32; 2],
        pub near_start: [u32; 2],
        pub near_segments: [u32; 2],
        pub _pad2: [u32; 2],
    }
    size = 128;
}

gpu_struct! {
    /// CG's scalars of the level grid.comp is solving.
    pub struct GridScalars {
        pub bb: f32,
        pub rz: f32,
        pub pap: f32,
        pub alpha: f32,
        pub beta: f32,
        pub rr: f32,
        pub rel: f32,
        /// 1: converged, stalled or out of iterations.
        pub done: u32,
        pub iterations: u32,
        pub _pad0: u32,
        pub _pad1: u32,
        pub _pad2: u32,
    }
    size = 48;
}

pub const GRID_OP_ASSEMBLE: u32 = 0;
pub const GRID_OP_COARSEN: u32 = 1;
pub const GRID_OP_SWEEP: u32 = 2;
pub const GRID_OP_RESTRICT: u32 = 3;
pub const GRID_OP_COARSEST: u32 = 4;
pub const GRID_OP_DOT: u32 = 5;
pub const GRID_OP_FINISH: u32 = 6;
pub const GRID_OP_RESIDUAL: u32 = 7;
pub const GRID_OP_APPLY: u32 = 8;
pub const GRID_OP_UPDATE_UR: u32 = 9;
pub const GRID_OP_UPDATE_P: u32 = 10;
pub const GRID_OP_ACCUMULATE: u32 = 11;
pub const GRID_OP_CELLS: u32 = 12;
pub const GRID_OP_PIXELS: u32 = 13;
pub const GRID_SWEEP_BLACK: u32 = 1;
pub const GRID_SWEEP_ZERO: u32 = 2;
pub const GRID_SWEEP_FRESH: u32 = 4;
pub const GRID_SWEEP_PROLONG: u32 = 8;
pub const GRID_ALWAYS: u32 = 16;
pub const GRID_FINISH_BB: u32 = 0;
pub const GRID_FINISH_REL: u32 = 1;
pub const GRID_FINISH_REL0: u32 = 2;
pub const GRID_FINISH_RZ: u32 = 3;
pub const GRID_FINISH_ALPHA: u32 = 4;
pub const GRID_FINISH_BETA: u32 = 5;
pub const GRID_FINISH_MASK: u32 = 15;
pub const GRID_UPDATE_P_INIT: u32 = 1;

/// The grid constants by their GLSL names, for tests/it/layout.rs.
pub const GRID_CONSTANTS: &[(&str, u32)] = &[
    ("GRID_OP_ASSEMBLE", GRID_OP_ASSEMBLE),
    ("GRID_OP_COARSEN", GRID_OP_COARSEN),
    ("GRID_OP_SWEEP", GRID_OP_SWEEP),
    ("GRID_OP_RESTRICT", GRID_OP_RESTRICT),
    ("GRID_OP_COARSEST", GRID_OP_COARSEST),
    ("GRID_OP_DOT", GRID_OP_DOT),
    ("GRID_OP_FINISH", GRID_OP_FINISH),
    ("GRID_OP_RESIDUAL", GRID_OP_RESIDUAL),
    ("GRID_OP_APPLY", GRID_OP_APPLY),
    ("GRID_OP_UPDATE_UR", GRID_OP_UPDATE_UR),
    ("GRID_OP_UPDATE_P", GRID_OP_UPDATE_P),
    ("GRID_OP_ACCUMULATE", GRID_OP_ACCUMULATE),
    ("GRID_OP_CELLS", GRID_OP_CELLS),
    ("GRID_OP_PIXELS", GRID_OP_PIXELS),
    ("GRID_SWEEP_BLACK", GRID_SWEEP_BLACK),
    ("GRID_SWEEP_ZERO", GRID_SWEEP_ZERO),
    ("GRID_SWEEP_FRESH", GRID_SWEEP_FRESH),
    ("GRID_SWEEP_PROLONG", GRID_SWEEP_PROLONG),
    ("GRID_ALWAYS", GRID_ALWAYS),
    ("GRID_FINISH_BB", GRID_FINISH_BB),
    ("GRID_FINISH_REL", GRID_FINISH_REL),
    ("GRID_FINISH_REL0", GRID_FINISH_REL0),
    ("GRID_FINISH_RZ", GRID_FINISH_RZ),
    ("GRID_FINISH_ALPHA", GRID_FINISH_ALPHA),
    ("GRID_FINISH_BETA", GRID_FINISH_BETA),
    ("GRID_FINISH_MASK", GRID_FINISH_MASK),
    ("GRID_UPDATE_P_INIT", GRID_UPDATE_P_INIT),
];

/// Every shared struct, for tests/it/layout.rs.
pub const ALL: &[StructLayout] = &[
    ResolveParams::LAYOUT,
    RngTestParams::LAYOUT,
    Segment::LAYOUT,
    SegmentNode::LAYOUT,
    SegmentSceneHeader::LAYOUT,
    LineGray::LAYOUT,
    WosParams::LAYOUT,
    WosCounters::LAYOUT,
    WosCacheParams::LAYOUT,
    LicParams::LAYOUT,
    StripPrism::LAYOUT,
    StripSceneHeader::LAYOUT,
    StripNode::LAYOUT,
    PtParams::LAYOUT,
    PtCounters::LAYOUT,
    BsdfTestParams::LAYOUT,
    SegmentQueryParams::LAYOUT,
    RayQueryParams::LAYOUT,
    GridParams::LAYOUT,
    GridState::LAYOUT,
    GridScalars::LAYOUT,
];
