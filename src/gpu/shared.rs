//! Host copies of every struct the shaders share with the host (their one
//! GLSL home is glsl/common.glsl). `#[repr(C)]` + bytemuck, explicit `_pad`
//! fields, const size checks; tests/layout.rs checks each member's name and
//! offset, and the size, against the compiled SPIR-V.

/// A shared struct's layout as the host sees it, for the SPIR-V check.
pub struct StructLayout {
    pub glsl_name: &'static str,
    pub size: usize,
    /// (member name, byte offset), in declaration order.
    pub members: &'static [(&'static str, usize)],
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
                members: &[$((stringify!($field), std::mem::offset_of!($name, $field))),*],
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
    /// is to the left of a -> b.
    pub struct Segment {
        pub ax: f32,
        pub ay: f32,
        pub bx: f32,
        pub by: f32,
        pub fade_a: f32,
        pub fade_b: f32,
        pub line: u32,
        pub _pad0: u32,
    }
    size = 32;
}

gpu_struct! {
    /// A flattened BVH node (pbrt's layout): an interior node's first child
    /// follows it, `first` is its second child; a leaf (`count` > 0) holds
    /// primitives `prim_index[first .. first + count]`. 2D boxes have z = 0.
    pub struct BvhNode {
        pub lo_x: f32,
        pub lo_y: f32,
        pub lo_z: f32,
        pub first: u32,
        pub hi_x: f32,
        pub hi_y: f32,
        pub hi_z: f32,
        pub count: u32,
    }
    size = 32;
}

gpu_struct! {
    /// A node of the segment BVH as the shader reads it: both children's 2D
    /// boxes (lo x, lo y, hi x, hi y) in the parent, so one load decides both.
    /// Child k: `count_k > 0`: a leaf of primitives `prim_index[child_k ..
    /// child_k + count_k]`; `count_k == 0`: the node `child_k`, or no child at
    /// all when `child_k == u32::MAX`.
    pub struct SegmentNode {
        pub box0: [f32; 4],
        pub box1: [f32; 4],
        pub child0: u32,
        pub child1: u32,
        pub count0: u32,
        pub count1: u32,
    }
    size = 48;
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
    /// query_triangles.comp: a batch of rays.
    pub struct TriangleQueryParams {
        pub count: u32,
        pub shadow: u32,
        pub _pad0: u32,
        pub _pad1: u32,
    }
    size = 16;
}

/// Every shared struct, for tests/layout.rs.
pub const ALL: &[StructLayout] = &[
    ResolveParams::LAYOUT,
    RngTestParams::LAYOUT,
    Segment::LAYOUT,
    BvhNode::LAYOUT,
    SegmentNode::LAYOUT,
    SegmentQueryParams::LAYOUT,
    TriangleQueryParams::LAYOUT,
];
