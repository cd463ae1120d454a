//! Method 2: path-traced extruded strips (paper section 3.3, eq. 9–11) as a
//! [`Pass`](crate::render::runner::Pass) of the render runner. The
//! streamlines become a `StripMesh` in the rescaled frame
//! (geometry::strips); glsl/pt.comp traces paths through it with the ground
//! and the light analytic. The scene is exactly the one `export.rs` writes
//! for Mitsuba 3, which is this method's reference (scripts/compare_mitsuba.py,
//! tests/it/pt.rs). Its parts: the `[pt]` settings (settings.rs), the host
//! half of the materials (material.rs), the strips on the GPU (scene.rs), the GPU pass
//! (pass.rs).

mod material;
mod pass;
mod scene;
mod settings;

pub use material::{MaterialWords, albedo};
#[cfg(test)]
use material::{fresnel_dielectric, plastic_tables};
pub use pass::{PtFigures, PtPass, strip_mesh};
pub use scene::{StripAnswer, StripScene, query_strips, strip_nodes};
pub use settings::{LIGHT_SCALE, LIGHT_Z, LightSampling, LineMaterial, PtSettings, Sampler};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plastic_tables_match_mitsuba() {
        // Read off Mitsuba 3.9.1's roughplastic (GGX, α = 0.2, 1.49/1.000277).
        let (t, internal) = plastic_tables(&PtSettings::default());
        for (k, want) in [(0, 0.6545324), (1, 0.6641535), (16, 0.7974947), (32, 0.9026264), (63, 0.9585811)] {
            assert!((t[k] as f64 - want).abs() < 2e-5, "T[{k}] = {} (Mitsuba {want})", t[k]);
        }
        assert!((internal - 0.4799819).abs() < 2e-5, "internal reflectance {internal}");
    }

    #[test]
    fn strip_nodes_hold_every_prism_inside_its_quantized_box() {
        use crate::bvh::{DEFAULT_MAX_LEAF, LEAF_BIT, build};
        // 300 random boxes in a thin slab, as strips make.
        let mut x = 12345u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32
        };
        let boxes: Vec<[f32; 6]> = (0..300)
            .map(|_| {
                let (cx, cy, h) = (2.0 * next() - 1.0, 2.0 * next() - 1.0, 0.1 * next());
                [cx, cy, 0.0, cx + 0.01 * next(), cy + 0.01 * next(), h]
            })
            .collect();
        let bvh = build(&boxes, DEFAULT_MAX_LEAF);
        let (nodes, o, q) = strip_nodes(&bvh);
        let deq = |w: [u32; 3]| {
            let lo = [(w[0] & 0xffff) as f32, (w[0] >> 16) as f32, (w[2] & 0xffff) as f32];
            let hi = [(w[1] & 0xffff) as f32, (w[1] >> 16) as f32, (w[2] >> 16) as f32];
            let f = |v: [f32; 3]| [o[0] + v[0] * q[0], o[1] + v[1] * q[1], o[2] + v[2] * q[2]];
            (f(lo), f(hi))
        };
        let mut seen = vec![0; boxes.len()];
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let n = nodes[i as usize];
            let words = [n.boxes[0], n.boxes[1], n.boxes[2], n.boxes[3], n.rest[0], n.rest[1]];
            for (k, code) in [n.rest[2], n.rest[3]].into_iter().enumerate() {
                let (lo, hi) = deq([words[3 * k], words[3 * k + 1], words[3 * k + 2]]);
                if code & LEAF_BIT == 0 {
                    stack.push(code);
                    continue;
                }
                let (first, count) = (code & 0x0fff_ffff, (code >> 28) & 7);
                for &p in &bvh.prim_index[first as usize..(first + count) as usize] {
                    let b = boxes[p as usize];
                    seen[p as usize] += 1;
                    for a in 0..3 {
                        assert!(lo[a] <= b[a] && b[3 + a] <= hi[a], "prism {p} axis {a}: {b:?} not in {lo:?}..{hi:?}");
                    }
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "every prism in exactly one leaf");
    }

    #[test]
    fn fresnel_known_values() {
        // Normal incidence: ((η − 1)/(η + 1))²; total internal reflection past the critical angle.
        let (r, ct) = fresnel_dielectric(1.0, 1.5);
        assert!((r - 0.04).abs() < 1e-12 && (ct + 1.0).abs() < 1e-12);
        assert_eq!(fresnel_dielectric(0.3, 1.0 / 1.5).0, 1.0);
        assert!(fresnel_dielectric(0.01, 1.5).0 > 0.9);
    }

    #[test]
    fn bad_settings_name_the_key() {
        let bad = |f: fn(&mut PtSettings), key: &str| {
            let mut s = PtSettings::default();
            f(&mut s);
            let e = s.check().unwrap_err();
            assert!(e.contains(key), "{e}");
        };
        bad(|s| s.half_width = -1.0, "half_width");
        bad(|s| s.height = [0.0, 1.5], "height");
        bad(|s| s.height = [0.5, 0.2], "height");
        bad(|s| s.alpha = 0.0, "alpha");
        bad(|s| s.max_depth = 0, "max_depth");
        bad(|s| s.ground = f64::NAN, "ground");
        assert!(PtSettings::default().check().is_ok());
    }
}
