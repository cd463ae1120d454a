//! Mean-value-cached WoS (glsl/wos_cache.comp, `[wos] cache =
//! "mean-value"`) against its CPU reference (src/reference/wos_cache.rs)
//! and the plain estimator, on both backends, with the validation layer on.
//! Per-pixel z-tests with a Bonferroni correction; each is also run against
//! deliberately wrong references (no Poisson kernel; one cache for walks of
//! every height) and must fail there. The known answers of tests/it/wos.rs
//! run on both estimators there.

use crate::common::{Gpu, z_test_failures};
use crate::wos::{Image, gpu_render, spiral_lines};
use flowmc::gpu::BackendRequest;
use flowmc::reference::wos::{ReferenceImage, Variant};
use flowmc::reference::wos_cache::{self, CacheParams};
use flowmc::render::sampler::Sampler;
use flowmc::render::wos::{WosCache, WosSettings};

fn cached(settings: WosSettings) -> WosSettings {
    WosSettings { cache: WosCache::MeanValue, ..settings }
}

fn params(s: &WosSettings) -> CacheParams {
    CacheParams { strata: s.strata, reach: s.reach }
}

#[test]
fn gpu_matches_the_cpu_reference_within_noise_and_wrong_variants_fail() {
    let lines = spiral_lines();
    // 32² pixels: the lines about 4 px apart, so balls lend to several.
    let size = [32, 32];
    let d_sep = 0.24;
    let settings = cached(WosSettings { epsilon: 1e-3, ..WosSettings::default() });
    let rounds = 32;
    let cpu = |v| wos_cache::render(&lines, size, &settings, &params(&settings), d_sep, rounds, 77, v);
    let (right, no_kernel, shared) = (
        cpu(wos_cache::Variant::Correct),
        cpu(wos_cache::Variant::NoKernel),
        cpu(wos_cache::Variant::SharedAcrossHeights),
    );
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        let img = gpu_render(&gpu, &lines, size, &settings, d_sep, rounds, 5, |_| {});
        let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &right.mean, &right.std_error);
        eprintln!("{req:?} vs reference: {fails} pixels beyond the threshold, worst z {worst:.2}");
        assert_eq!(fails, 0, "{req:?}: {fails} pixels differ from the reference (worst z {worst:.2})");
        for (name, wrong) in [("no kernel", &no_kernel), ("one cache for all heights", &shared)] {
            let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &wrong.mean, &wrong.std_error);
            eprintln!("{req:?} vs {name}: {fails} pixels beyond the threshold, worst z {worst:.2}");
            assert!(fails >= 10, "{req:?}: the test misses {name} ({fails} pixels, worst z {worst:.2})");
        }
    }
}

/// The cached estimator is a ratio (consistent, biased by O(1/lenders)):
/// at 4096 walks a pixel its image still agrees with plain WoS's at 8192
/// within their noise, pixel by pixel, and its mean shift over the image is
/// far below the noise of a 64-walk render (what a user runs).
#[test]
fn converges_to_plain_wos_and_its_bias_is_far_below_a_users_noise() {
    let lines = spiral_lines();
    let size = [20, 20];
    let plain = WosSettings { epsilon: 1e-3, sampler: Sampler::Independent, ..WosSettings::default() };
    let gpu = Gpu::new(BackendRequest::Bvh);
    let truth = gpu_render(&gpu, &lines, size, &plain, 0.24, 8192, 41, |_| {});
    let settings = cached(plain);
    let many = gpu_render(&gpu, &lines, size, &settings, 0.24, 4096 / settings.strata, 42, |_| {});
    let (fails, worst) = z_test_failures(&many.mean, &many.std_error, &truth.mean, &truth.std_error);
    eprintln!("cached (4096 walks) vs plain (8192): {fails} pixels beyond the threshold, worst z {worst:.2}");
    assert_eq!(fails, 0, "{fails} pixels differ from plain WoS (worst z {worst:.2})");
    let n = many.mean.len() as f64;
    let shift = many.mean.iter().zip(&truth.mean).map(|(a, b)| a - b).sum::<f64>() / n;
    let few = gpu_render(&gpu, &lines, size, &settings, 0.24, 64 / settings.strata, 43, |_| {});
    let noise = (few.std_error.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    eprintln!("mean shift {shift:.2e}; RMS noise of a 64-walk cached render {noise:.2e}");
    assert!(shift.abs() < 0.1 * noise, "mean shift {shift:.2e} against a 64-walk render's noise {noise:.2e}");
}

/// At equal walks a pixel, the cached image scatters far less than plain
/// WoS's (replicas: the error of one render), here on faded spiral lines
/// about 6 px apart (measured: 12.6× less).
#[test]
fn lending_lowers_the_variance_at_equal_walks() {
    let lines = spiral_lines();
    let size = [48, 48];
    let plain = WosSettings { epsilon: 1e-3, sampler: Sampler::Independent, ..WosSettings::default() };
    let settings = cached(plain);
    let gpu = Gpu::new(BackendRequest::Bvh);
    let scatter = |s: &WosSettings, spp: u32| {
        let imgs: Vec<Image> = (0..6).map(|r| gpu_render(&gpu, &lines, size, s, 0.24, spp, 600 + r, |_| {})).collect();
        let n = imgs[0].mean.len();
        (0..n)
            .map(|k| {
                let m = imgs.iter().map(|i| i.mean[k]).sum::<f64>() / 6.0;
                imgs.iter().map(|i| (i.mean[k] - m).powi(2)).sum::<f64>() / 5.0
            })
            .sum::<f64>()
            / n as f64
    };
    let (vp, vc) = (scatter(&plain, 64), scatter(&settings, 64 / settings.strata));
    eprintln!("variance of a 64-walk render: plain {vp:.3e}, cached {vc:.3e} ({:.1}x)", vp / vc);
    assert!(vc * 6.0 < vp, "cached {vc:.3e} against plain {vp:.3e}");
}

#[test]
fn batch_splits_and_reruns_give_the_same_bits() {
    let lines = spiral_lines();
    let settings = cached(WosSettings { strata: 4, ..WosSettings::default() });
    let gpu = Gpu::new(BackendRequest::Bvh);
    let one = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 4, 9, |_| {});
    let again = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 4, 9, |_| {});
    let split = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 4, 9, |o| {
        o.max_batch_spp = 1;
        o.batch_target_s = 1e-6;
    });
    let other_seed = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 4, 10, |_| {});
    let bits = |i: &Image| {
        (
            i.sums.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(),
            i.sums2.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        )
    };
    assert_eq!(bits(&one), bits(&again), "same seed, same device");
    assert_eq!(bits(&one), bits(&split), "another batch split");
    assert_ne!(bits(&one), bits(&other_seed), "another seed");
}

fn rms_error(a: &ReferenceImage, r: &ReferenceImage) -> f64 {
    let n = a.mean.len() as f64;
    let e2: f64 = a.mean.iter().zip(&r.mean).zip(&r.std_error).map(|((x, y), s)| (x - y).powi(2) - s * s).sum();
    (e2 / n).max(0.0).sqrt()
}

fn mean_var(a: &ReferenceImage) -> f64 {
    a.std_error.iter().map(|s| s * s).sum::<f64>() / a.std_error.len() as f64
}

/// The measurement behind the defaults (strata, reach; reference module
/// doc): `cargo test --test it experiment_gain -- --ignored --nocapture`.
#[test]
#[ignore]
fn experiment_gain() {
    let lines = spiral_lines();
    let size = [64, 64];
    let d_sep = 0.24;
    let settings = WosSettings { epsilon: 1e-3, ..WosSettings::default() };
    let t = std::time::Instant::now();
    let reference = flowmc::reference::wos::render(&lines, size, &settings, d_sep, 512, 1, Variant::Correct);
    eprintln!("reference {:.1} s", t.elapsed().as_secs_f64());
    let plain = flowmc::reference::wos::render(&lines, size, &settings, d_sep, 64, 2, Variant::Correct);
    eprintln!(
        "plain 64: rmse {:.4} var {:.3e} steps/walk {:.2}",
        rms_error(&plain, &reference),
        mean_var(&plain),
        plain.steps as f64 / plain.walks as f64
    );
    for (k, rounds) in [(16u32, 4u32), (4, 16), (1, 64)] {
        for reach in [0.35, 0.5, 0.7, 0.85] {
            let cache = CacheParams { strata: k, reach };
            let t = std::time::Instant::now();
            let c = wos_cache::render(&lines, size, &settings, &cache, d_sep, rounds, 3, wos_cache::Variant::Correct);
            eprintln!(
                "cached K {k} rounds {rounds} reach {reach}: rmse {:.4} var {:.3e} ({:.1} s) steps/walk {:.2}",
                rms_error(&c, &reference),
                mean_var(&c),
                t.elapsed().as_secs_f64(),
                c.steps as f64 / c.walks as f64
            );
        }
    }
}
