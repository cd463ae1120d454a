//! The counter-based random numbers every pass uses: a hash of (seed, pixel,
//! sample index, dimension block), never state carried between batches, so a
//! render split into batches, resumed or sharded is the same bit for bit
//! (docs/architecture.md "Determinism and resumption"). The hash is pcg4d (Jarzynski &
//! Olano, "Hash Functions for GPU Rendering", JCGT 2020). This is the exact
//! mirror of glsl/common.glsl; tests/it/gpu.rs checks the two word for word.
//!
//! The host uses this hash, not `rand`, wherever a number must be a pure
//! function of its indices: a line's grays and height depend on the seed and
//! the line's index only (not on how many numbers were drawn before), and
//! the bench's random scenes and queries are the same on every run. Numbers
//! nobody needs to reproduce come from `rand` (the CPU reference estimators
//! in `reference::wos` draw from `StdRng`, independent of the GPU's stream).

/// pcg4d: four 32-bit words in, four well-mixed words out.
pub(crate) fn pcg4d(v: [u32; 4]) -> [u32; 4] {
    let mut v = v.map(|x| x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223));
    mix(&mut v);
    for x in &mut v {
        *x ^= *x >> 16;
    }
    mix(&mut v);
    v
}

fn mix(v: &mut [u32; 4]) {
    v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
    v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
    v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
    v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
}

/// Four independent words for dimensions `4*block .. 4*block+3` of sample
/// `sample` at `pixel` under `seed`.
pub fn rand_u32x4(seed: u32, pixel: u32, sample: u32, block: u32) -> [u32; 4] {
    let h = pcg4d([pixel, sample, block, seed]);
    pcg4d([h[0] ^ seed, h[1] ^ block, h[2] ^ 0x9e37_79b9, h[3] ^ 0x85eb_ca6b])
}

/// A word to a uniform float in [0, 1) with 24 random bits.
pub(crate) fn u32_to_unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Four uniform floats in [0, 1).
pub fn rand4(seed: u32, pixel: u32, sample: u32, block: u32) -> [f32; 4] {
    rand_u32x4(seed, pixel, sample, block).map(u32_to_unit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_floats_stay_in_range() {
        assert_eq!(u32_to_unit(0), 0.0);
        assert!(u32_to_unit(u32::MAX) < 1.0);
    }

    #[test]
    fn streams_look_uniform_and_independent() {
        // Mean and variance of U[0,1) and the correlation of neighbouring
        // pixels, samples, dimensions and seeds over 2^16 draws each.
        let n = 1 << 16;
        let draw = |f: &dyn Fn(u32) -> (f32, f32)| {
            let (mut sx, mut sy, mut sxx, mut sxy) = (0.0f64, 0.0, 0.0, 0.0);
            for i in 0..n {
                let (x, y) = f(i);
                let (x, y) = (x as f64, y as f64);
                sx += x;
                sy += y;
                sxx += x * x;
                sxy += x * y;
            }
            let nf = n as f64;
            let mean = sx / nf;
            let var = sxx / nf - mean * mean;
            let cov = sxy / nf - mean * (sy / nf);
            (mean, var, cov / var)
        };
        type Pair<'a> = &'a dyn Fn(u32) -> (f32, f32);
        let cases: [(&str, Pair); 4] = [
            ("pixel", &|i| (rand4(1, i, 0, 0)[0], rand4(1, i + 1, 0, 0)[0])),
            ("sample", &|i| (rand4(1, 7, i, 0)[0], rand4(1, 7, i + 1, 0)[0])),
            ("dimension", &|i| (rand4(1, i, 3, 0)[0], rand4(1, i, 3, 0)[1])),
            ("seed", &|i| (rand4(i, 5, 3, 0)[0], rand4(i + 1, 5, 3, 0)[0])),
        ];
        for (what, f) in cases {
            let (mean, var, corr) = draw(f);
            // 5 sigma bounds: sd(mean) = 0.0011, sd(corr) = 0.0039.
            assert!((mean - 0.5).abs() < 0.006, "{what}: mean {mean}");
            assert!((var - 1.0 / 12.0).abs() < 0.003, "{what}: var {var}");
            assert!(corr.abs() < 0.02, "{what}: correlation {corr}");
        }
    }

    #[test]
    fn known_words() {
        // Pinned so an accidental change of the hash (which changes every image) fails.
        let a = rand_u32x4(1, 2, 3, 4);
        let b = rand_u32x4(1, 2, 3, 5);
        assert_ne!(a, b);
        assert_eq!(a, KNOWN);
    }
    const KNOWN: [u32; 4] = [1_365_403_463, 1_919_640_498, 2_856_965_488, 4_277_988_426];
}
