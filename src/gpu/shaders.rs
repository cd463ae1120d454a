//! The SPIR-V that build.rs compiled from `glsl/*.comp`, one blob per entry
//! point and backend variant, embedded in the binary.

use super::device::Backend;

/// Which geometry-query backend a blob was compiled for.
pub type Variant = Backend;

/// One compiled entry point.
pub struct ShaderBlob {
    pub name: &'static str,
    pub variant: Variant,
    /// Optimized SPIR-V, what pipelines use.
    pub spirv: &'static [u8],
    /// Unoptimized SPIR-V with every debug name (struct layout tests).
    pub debug_spirv: &'static [u8],
}

impl ShaderBlob {
    /// The SPIR-V as 32-bit words (include_bytes! gives no alignment guarantee).
    pub fn words(&self) -> Vec<u32> {
        to_words(self.spirv)
    }
    pub fn debug_words(&self) -> Vec<u32> {
        to_words(self.debug_spirv)
    }
}

fn to_words(bytes: &[u8]) -> Vec<u32> {
    bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));

/// The blob for entry point `name` in `variant`.
pub fn find(name: &str, variant: Variant) -> Option<&'static ShaderBlob> {
    SHADERS.iter().find(|s| s.name == name && s.variant == variant)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_entry_point_has_both_variants_of_valid_spirv() {
        assert!(!SHADERS.is_empty());
        for s in SHADERS {
            for v in [Backend::Rq, Backend::Bvh] {
                let b = find(s.name, v).unwrap_or_else(|| panic!("{} lacks {v}", s.name));
                assert_eq!(b.words()[0], 0x0723_0203, "{}: SPIR-V magic", s.name);
                // SPIR-V 1.5 (version word 0x00010500): ray queries need 1.4+.
                assert!(b.words()[1] >= 0x0001_0400, "{}: SPIR-V version {:#x}", s.name, b.words()[1]);
            }
        }
    }
}
