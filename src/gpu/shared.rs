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

/// Every shared struct, for tests/layout.rs.
pub const ALL: &[StructLayout] = &[ResolveParams::LAYOUT, RngTestParams::LAYOUT];
