//! Walk-on-Spheres (wos.comp through the render runner) against the CPU
//! reference (src/reference/wos.rs) and known answers, on both backends,
//! with the validation layer on. Statistical checks are per-pixel z-tests
//! with a Bonferroni correction; each is also run against a deliberately
//! wrong reference (sides swapped, a fixed walk height) and must fail there.

use crate::common;

use common::{Gpu, normal_quantile_upper, z_test_failures};
use flowmc::field::{Analytic, Domain};
use flowmc::gpu::BackendRequest;
use flowmc::reference::wos::{ReferenceImage, Variant};
use flowmc::render::accumulate::{Accumulator, pixel_mean_and_error};
use flowmc::render::runner::Pass;
use flowmc::render::runner::{RunOptions, StopRules, run};
use flowmc::render::sampler::Sampler;
use flowmc::render::wos::{WosCache, WosPass, WosSettings};
use flowmc::render::wos_cache::WosCachePass;
use flowmc::streamlines::{LineKind, Streamline, StreamlineParams, Streamlines};
use glam::DVec2;

/// A GPU image: per-pixel mean and standard error, and the raw sums.
pub(crate) struct Image {
    pub(crate) mean: Vec<f64>,
    pub(crate) std_error: Vec<f64>,
    pub(crate) sums: Vec<[f32; 4]>,
    pub(crate) sums2: Vec<f32>,
}

/// Both estimators: the paper's, and mean value caching with `spp / 16`
/// rounds of its 16 strata (as many walks a pixel).
pub(crate) fn estimators(settings: WosSettings, spp: u32) -> [(WosSettings, u32); 2] {
    let cached = WosSettings { cache: WosCache::MeanValue, ..settings };
    [(settings, spp), (cached, (spp / cached.strata).max(2))]
}

/// A GPU image of either estimator (`settings.cache`); for the cached one
/// `spp` counts rounds (of `settings.strata` walks a pixel each).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gpu_render(
    gpu: &Gpu,
    lines: &Streamlines,
    size: [u32; 2],
    settings: &WosSettings,
    d_sep: f64,
    spp: u32,
    seed: u32,
    options: impl FnOnce(&mut RunOptions),
) -> Image {
    let ctx = gpu.ctx();
    let mut pass: Box<dyn Pass> = match settings.cache {
        WosCache::None => Box::new(WosPass::new(ctx, lines, size, settings, d_sep, seed).expect("wos pass")),
        WosCache::MeanValue => {
            Box::new(WosCachePass::new(ctx, lines, size, settings, d_sep, seed).expect("wos cache pass"))
        }
    };
    let acc = Accumulator::new(ctx, size[0], size[1]).unwrap();
    let mut o = RunOptions::new(StopRules { spp, time_s: None, target_error: None });
    options(&mut o);
    let report = run(ctx, pass.as_mut(), &acc, &o).unwrap();
    assert_eq!(report.spp, spp);
    let sums = acc.save().unwrap();
    let sums2 = acc.save_squares().unwrap();
    let (mean, std_error) = sums.iter().zip(&sums2).map(|(s, q)| pixel_mean_and_error(*s, *q)).unzip();
    Image { mean, std_error, sums, sums2 }
}

fn line(points: &[(f64, f64)], fade: Option<&[f64]>, g_left: f64, g_right: f64) -> Streamline {
    Streamline {
        points: points.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
        fade: fade.map_or(vec![1.0; points.len()], <[f64]>::to_vec),
        g_left,
        g_right,
        height: 0.0,
        kind: LineKind::Streamline,
    }
}

fn square() -> Domain {
    Domain::new(-1.0, -1.0, 1.0, 1.0)
}

/// For scenes of a few lines far apart: balls as large as the image, so
/// walks in empty regions take few steps and none reaches the step limit.
fn sparse() -> WosSettings {
    WosSettings { radius: Some(1.0), ..WosSettings::default() }
}

/// A line from a to b in n pieces.
fn straight(a: (f64, f64), b: (f64, f64), n: usize) -> Vec<(f64, f64)> {
    (0..=n).map(|k| k as f64 / n as f64).map(|t| (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))).collect()
}

/// The streamlines of a spiral source and sink (not a textbook-clean
/// Hamiltonian field), sparse enough for the brute-force reference, faded
/// at their ends as placed.
pub(crate) fn spiral_lines() -> Streamlines {
    let field = Analytic::new("source_sink", &Default::default(), None).unwrap();
    let params = StreamlineParams { d_sep: 0.12, fade: 1.0, seed: 3, ..StreamlineParams::default() };
    let lines = flowmc::streamlines::compute(&field, &params);
    let segs = flowmc::geometry::segments::boundary(&lines);
    assert!((20..600).contains(&segs.len()), "{} segments", segs.len());
    assert!(segs.iter().any(|s| s.fade_a < 0.5 || s.fade_b < 0.5), "some ends are faded");
    lines
}

fn reference(lines: &Streamlines, size: [u32; 2], s: &WosSettings, d_sep: f64, spp: u32, v: Variant) -> ReferenceImage {
    flowmc::reference::wos::render(lines, size, s, d_sep, spp, 77, v)
}

#[test]
fn gpu_matches_the_cpu_reference_within_noise_and_wrong_variants_fail() {
    let lines = spiral_lines();
    let size = [16, 16];
    let d_sep = 0.12 * 2.0;
    let settings = WosSettings { epsilon: 1e-3, ..WosSettings::default() };
    let spp = 1024;
    let cpu = reference(&lines, size, &settings, d_sep, spp, Variant::Correct);
    let swapped = reference(&lines, size, &settings, d_sep, spp, Variant::SidesSwapped);
    let fixed = reference(&lines, size, &settings, d_sep, spp, Variant::FixedHeight(0.5));
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        let img = gpu_render(&gpu, &lines, size, &settings, d_sep, spp, 5, |_| {});
        let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &cpu.mean, &cpu.std_error);
        eprintln!("{req:?} vs reference: {fails} pixels beyond the threshold, worst z {worst:.2}");
        assert_eq!(fails, 0, "{req:?}: {fails} pixels differ from the reference (worst z {worst:.2})");
        let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &swapped.mean, &swapped.std_error);
        eprintln!("{req:?} vs sides swapped: {fails} pixels beyond the threshold, worst z {worst:.2}");
        assert!(fails >= 10, "{req:?}: the test misses swapped sides ({fails} pixels, worst z {worst:.2})");
        let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &fixed.mean, &fixed.std_error);
        eprintln!("{req:?} vs h = 0.5: {fails} pixels beyond the threshold, worst z {worst:.2}");
        assert!(fails >= 10, "{req:?}: the test misses a fixed height ({fails} pixels, worst z {worst:.2})");
    }
}

#[test]
fn full_height_line_gives_exact_halves() {
    // x = 0 from bottom to top: left (x < 0) is 1, right is 0; Neumann
    // borders elsewhere, so every walk ends on its own side of the line.
    let lines = Streamlines {
        domain: square(),
        lines: vec![line(&straight((0.0, -1.0), (0.0, 1.0), 40), None, 1.0, 0.0)],
        periodic: [false, false],
    };
    // Exact for the cached estimator too: a ball never crosses the line,
    // and its lent sums are Σ wK·V over Σ wK with one V.
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        for (settings, spp) in estimators(sparse(), 32) {
            let img = gpu_render(&gpu, &lines, [16, 16], &settings, 0.05, spp, 1, |_| {});
            for j in 0..16 {
                for i in 0..16 {
                    let want = if i < 8 { 1.0 } else { 0.0 };
                    assert_eq!(img.mean[j * 16 + i], want, "{req:?} {:?}: pixel ({i}, {j})", settings.cache);
                }
            }
        }
    }
}

#[test]
fn two_parallel_lines_give_a_linear_ramp_and_constants_outside() {
    // x = -0.5 (upwards: left is x < -0.5) with 0.3 outside, 0 inside;
    // x = 0.5 (upwards) with 1 inside (left), 0.7 outside (right).
    let lines = Streamlines {
        domain: square(),
        periodic: [false, false],
        lines: vec![
            line(&straight((-0.5, -1.0), (-0.5, 1.0), 40), None, 0.3, 0.0),
            line(&straight((0.5, -1.0), (0.5, 1.0), 40), None, 1.0, 0.7),
        ],
    };
    let gpu = Gpu::new(BackendRequest::Bvh);
    let n = 32;
    for (settings, spp) in estimators(sparse(), 256) {
        let img = gpu_render(&gpu, &lines, [n, 8], &settings, 0.05, spp, 2, |_| {});
        let mut worst: f64 = 0.0;
        for j in 0..8usize {
            for i in 0..n as usize {
                let x = -1.0 + (i as f64 + 0.5) * 2.0 / n as f64;
                let (m, se) = (img.mean[j * n as usize + i], img.std_error[j * n as usize + i]);
                let want = if x < -0.5 {
                    0.3
                } else if x > 0.5 {
                    0.7
                } else {
                    x + 0.5
                };
                if !(-0.5..=0.5).contains(&x) {
                    assert!((m - want).abs() < 1e-5, "{:?}: pixel ({i}, {j}) outside the lines: {m}", settings.cache);
                } else {
                    // The mean over the pixel of a linear function is its centre value.
                    let z = (m - want).abs() / se.max(1e-9);
                    worst = worst.max(z);
                    assert!(z < 5.0, "{:?}: pixel ({i}, {j}): {m} vs {want} (se {se})", settings.cache);
                }
            }
        }
        assert!(worst > 0.0, "{:?}: the ramp is noisy, not exact", settings.cache);
    }
}

#[test]
fn the_same_gray_everywhere_gives_that_constant() {
    let lines = spiral_lines();
    let lines = Streamlines {
        domain: lines.domain,
        periodic: [false, false],
        lines: lines.lines.into_iter().map(|l| Streamline { g_left: 0.37, g_right: 0.37, ..l }).collect(),
    };
    let gpu = Gpu::new(BackendRequest::Bvh);
    for (settings, spp) in estimators(WosSettings::default(), 16) {
        let img = gpu_render(&gpu, &lines, [16, 16], &settings, 0.24, spp, 3, |_| {});
        // The cached sums are fixed point (2^-20 a term).
        for (k, m) in img.mean.iter().enumerate() {
            assert!((m - 0.37).abs() < 1e-5, "{:?}: pixel {k}: {m}", settings.cache);
        }
    }
}

#[test]
fn a_closed_circle_holds_its_inside_gray_exactly() {
    // Counter-clockwise, so its left side is the inside.
    let n = 200;
    let pts: Vec<(f64, f64)> =
        (0..=n).map(|k| std::f64::consts::TAU * k as f64 / n as f64).map(|a| (0.6 * a.cos(), 0.6 * a.sin())).collect();
    let lines = Streamlines { domain: square(), lines: vec![line(&pts, None, 0.8, 0.2)], periodic: [false, false] };
    let gpu = Gpu::new(BackendRequest::Bvh);
    for (settings, spp) in estimators(sparse(), 32) {
        let img = gpu_render(&gpu, &lines, [24, 24], &settings, 0.05, spp, 4, |_| {});
        let px = 2.0 / 24.0;
        for j in 0..24 {
            for i in 0..24 {
                let (x, y) = (-1.0 + (i as f64 + 0.5) * px, 1.0 - (j as f64 + 0.5) * px);
                let r = (x * x + y * y).sqrt();
                let m = img.mean[j * 24 + i];
                // Exact up to the rounding of a float sum of equal values (and
                // of the cached estimator's fixed-point terms).
                if r < 0.6 - px {
                    assert!((m - 0.8).abs() < 1e-5, "{:?}: inside pixel ({i}, {j}): {m}", settings.cache);
                } else if r > 0.6 + px {
                    assert!((m - 0.2).abs() < 1e-5, "{:?}: outside pixel ({i}, {j}): {m}", settings.cache);
                }
            }
        }
    }
}

#[test]
fn a_line_fading_out_inside_the_image_lets_colour_through_smoothly() {
    // y = 0 from the left border to x = 0.4, fading to 0 over its last 0.6
    // (f = 3r² − 2r³); 1 above, 0 below.
    let pts = straight((-1.0, 0.0), (0.4, 0.0), 70);
    let fade: Vec<f64> = pts
        .iter()
        .map(|&(x, _)| {
            let r = ((0.4 - x) / 0.6).clamp(0.0, 1.0);
            3.0 * r * r - 2.0 * r * r * r
        })
        .collect();
    let lines =
        Streamlines { domain: square(), lines: vec![line(&pts, Some(&fade), 1.0, 0.0)], periodic: [false, false] };
    let gpu = Gpu::new(BackendRequest::Bvh);
    let n = 32usize;
    for (settings, spp) in estimators(sparse(), 512) {
        let img = gpu_render(&gpu, &lines, [n as u32, n as u32], &settings, 0.05, spp, 6, |_| {});
        let jump = |i: usize| img.mean[(n / 2 - 1) * n + i] - img.mean[(n / 2) * n + i];
        let jump_se = |i: usize| {
            let (a, b) = (img.std_error[(n / 2 - 1) * n + i], img.std_error[(n / 2) * n + i]);
            (a * a + b * b).sqrt()
        };
        // Where the line is closed everywhere the rows above and below differ
        // by nearly the full step; the jump shrinks as the fade opens the line,
        // and past its end there is none.
        let x = |i: usize| -1.0 + (i as f64 + 0.5) * 2.0 / n as f64;
        let (left, mid, right) = (2usize, (0..n).find(|&i| x(i) > 0.05).unwrap(), n - 3);
        assert!(jump(left) > 0.8, "closed part: jump {}", jump(left));
        assert!(jump(mid) < jump(left) - 0.1 && jump(mid) > 0.05, "fading part: jump {}", jump(mid));
        assert!(
            jump(right).abs() < 5.0 * jump_se(right) + 0.03,
            "past the end: jump {} (se {})",
            jump(right),
            jump_se(right)
        );
        // The jump never grows from left to right by more than noise: no step.
        for i in left..right {
            assert!(
                jump(i + 1) < jump(i) + 5.0 * (jump_se(i) + jump_se(i + 1)) + 0.01,
                "{:?}: column {i}: {} -> {}",
                settings.cache,
                jump(i),
                jump(i + 1)
            );
        }
    }
}

#[test]
fn error_falls_like_one_over_sqrt_spp_and_sobol_points_fall_at_least_as_fast() {
    let lines = spiral_lines();
    let size = [24, 24];
    let independent = WosSettings { epsilon: 1e-3, sampler: Sampler::Independent, ..WosSettings::default() };
    let sobol = WosSettings { sampler: Sampler::Sobol, ..independent };
    let gpu = Gpu::new(BackendRequest::Bvh);
    // The truth from independent walks, whose in-pixel error estimate is
    // honest (Sobol' points' is not: it treats stratified samples as
    // independent).
    let truth = gpu_render(&gpu, &lines, size, &independent, 0.24, 4096, 100, |_| {});
    let ref_var: f64 = truth.std_error.iter().map(|s| s * s).sum::<f64>() / truth.mean.len() as f64;
    let slope_of = |settings: &WosSettings| {
        let mut points = Vec::new();
        for (k, spp) in [16u32, 64, 256].into_iter().enumerate() {
            let img = gpu_render(&gpu, &lines, size, settings, 0.24, spp, 200 + k as u32, |_| {});
            let mse: f64 =
                img.mean.iter().zip(&truth.mean).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / img.mean.len() as f64;
            // The reference's own noise adds to the measured error: take it out.
            points.push(((spp as f64).ln(), (0.5 * (mse - ref_var).max(1e-30).ln())));
        }
        let n = points.len() as f64;
        let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
        let slope = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
            / points.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum::<f64>();
        (slope, points)
    };
    let (slope, points) = slope_of(&independent);
    eprintln!("independent: RMSE slope against spp {slope:.3} ({points:?})");
    assert!((slope + 0.5).abs() <= 0.1, "independent: RMSE slope against spp {slope:.3} (points {points:?})");
    let (sobol_slope, sobol_points) = slope_of(&sobol);
    eprintln!("sobol: RMSE slope against spp {sobol_slope:.3} ({sobol_points:?})");
    assert!(sobol_slope <= -0.45, "sobol: RMSE slope against spp {sobol_slope:.3} (points {sobol_points:?})");
    for (i, s) in points.iter().zip(&sobol_points) {
        assert!(
            s.1 < i.1,
            "sobol's RMSE at {:.0} spp is not below independent's: {points:?} {sobol_points:?}",
            i.0.exp()
        );
    }
}

#[test]
fn sobol_and_independent_walks_agree_within_noise_and_sobol_replicas_scatter_less() {
    let lines = spiral_lines();
    let size = [20, 20];
    let independent = WosSettings { epsilon: 1e-3, sampler: Sampler::Independent, ..WosSettings::default() };
    let sobol = WosSettings { sampler: Sampler::Sobol, ..independent };
    let gpu = Gpu::new(BackendRequest::Bvh);
    let a = gpu_render(&gpu, &lines, size, &independent, 0.24, 1024, 31, |_| {});
    let b = gpu_render(&gpu, &lines, size, &sobol, 0.24, 1024, 32, |_| {});
    let (fails, worst) = z_test_failures(&a.mean, &a.std_error, &b.mean, &b.std_error);
    eprintln!("sobol vs independent at 1024 spp: {fails} pixels beyond the threshold, worst z {worst:.2}");
    assert_eq!(fails, 0, "sobol and independent walks differ beyond noise (worst z {worst:.2})");
    // The error of one render, from the scatter of replicas (seeds).
    let scatter = |settings: &WosSettings| {
        let imgs: Vec<Image> =
            (0..8).map(|r| gpu_render(&gpu, &lines, size, settings, 0.24, 64, 400 + r, |_| {})).collect();
        let n = imgs[0].mean.len();
        (0..n)
            .map(|k| {
                let m = imgs.iter().map(|i| i.mean[k]).sum::<f64>() / 8.0;
                imgs.iter().map(|i| (i.mean[k] - m).powi(2)).sum::<f64>() / 7.0
            })
            .sum::<f64>()
            / n as f64
    };
    let (vi, vs) = (scatter(&independent), scatter(&sobol));
    eprintln!("variance of a 64-spp render: independent {vi:.3e}, sobol {vs:.3e} ({:.2}x)", vi / vs);
    assert!(vs * 1.25 < vi, "sobol's replicas scatter {vs:.3e}, independent's {vi:.3e}");
}

#[test]
fn batch_splits_and_reruns_give_the_same_bits() {
    let lines = spiral_lines();
    for sampler in [Sampler::Sobol, Sampler::Independent] {
        let settings = WosSettings { sampler, ..WosSettings::default() };
        let gpu = Gpu::new(BackendRequest::Bvh);
        let one = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 12, 9, |_| {});
        let again = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 12, 9, |_| {});
        // One sample per batch, and batches of a few rows.
        let split = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 12, 9, |o| {
            o.max_batch_spp = 1;
            o.batch_target_s = 1e-6;
        });
        let other_seed = gpu_render(&gpu, &lines, [24, 20], &settings, 0.24, 12, 10, |_| {});
        let bits = |i: &Image| {
            (
                i.sums.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(),
                i.sums2.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            )
        };
        assert_eq!(bits(&one), bits(&again), "{sampler:?}: same seed, same device");
        assert_eq!(bits(&one), bits(&split), "{sampler:?}: another batch split");
        assert_ne!(bits(&one), bits(&other_seed), "{sampler:?}: another seed");
    }
}

#[test]
fn rq_and_bvh_agree_within_noise_and_halving_epsilon_changes_nothing_beyond_noise() {
    let lines = spiral_lines();
    let size = [20, 20];
    let settings = WosSettings::default();
    let bvh = Gpu::new(BackendRequest::Bvh);
    let a = gpu_render(&bvh, &lines, size, &settings, 0.24, 256, 11, |_| {});
    let half = WosSettings { epsilon: settings.epsilon / 2.0, ..settings };
    let b = gpu_render(&bvh, &lines, size, &half, 0.24, 256, 12, |_| {});
    let (fails, worst) = z_test_failures(&a.mean, &a.std_error, &b.mean, &b.std_error);
    assert_eq!(fails, 0, "halving epsilon: {fails} pixels differ (worst z {worst:.2})");
    drop(bvh);
    let rq = Gpu::new(BackendRequest::Rq);
    let c = gpu_render(&rq, &lines, size, &settings, 0.24, 256, 13, |_| {});
    let (fails, worst) = z_test_failures(&a.mean, &a.std_error, &c.mean, &c.std_error);
    assert_eq!(fails, 0, "rq vs bvh: {fails} pixels differ (worst z {worst:.2})");
}

#[test]
fn opaque_curves_and_the_step_limit_are_counted() {
    let lines = spiral_lines();
    let gpu = Gpu::new(BackendRequest::Bvh);
    let ctx = gpu.ctx();
    // A step limit of 1 ends nearly every walk at the limit.
    let settings = WosSettings { max_steps: 1, transmissive: false, ..WosSettings::default() };
    let mut pass = WosPass::new(ctx, &lines, [8, 8], &settings, 0.24, 1).unwrap();
    let acc = Accumulator::new(ctx, 8, 8).unwrap();
    run(ctx, &mut pass, &acc, &RunOptions::new(StopRules { spp: 4, time_s: None, target_error: None })).unwrap();
    let f = pass.figures();
    assert_eq!(f.walks, 256);
    assert_eq!(f.mean_steps, 1.0);
    assert!(f.step_limit_fraction > 0.9, "{f:?}");
    assert!(f.lane_utilization.is_some_and(|u| u > 0.0 && u <= 1.0), "{f:?}");
}

#[test]
fn halving_the_default_epsilon_on_the_default_scene_stays_within_noise() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let job = flowmc::scene::load_scene(&root.join("scenes/default.toml"), &Default::default()).unwrap();
    let lines = flowmc::job::streamlines_for(&job).unwrap();
    let d_sep = job.streamlines.d_sep * lines.domain.width();
    let gpu = Gpu::new(BackendRequest::Bvh);
    let size = [96, 96];
    let a = gpu_render(&gpu, &lines, size, &job.wos, d_sep, 256, 21, |_| {});
    let half = WosSettings { epsilon: job.wos.epsilon / 2.0, ..job.wos };
    let b = gpu_render(&gpu, &lines, size, &half, d_sep, 256, 22, |_| {});
    let (fails, worst) = z_test_failures(&a.mean, &a.std_error, &b.mean, &b.std_error);
    let mean_z: f64 = a
        .mean
        .iter()
        .zip(&b.mean)
        .zip(a.std_error.iter().zip(&b.std_error))
        .map(|((x, y), (s, t))| (x - y) / (s * s + t * t).sqrt().max(1e-12))
        .sum::<f64>()
        / a.mean.len() as f64;
    eprintln!(
        "epsilon {} vs half: {fails} pixels beyond the threshold, worst z {worst:.2}, mean z {mean_z:.3}",
        job.wos.epsilon
    );
    assert_eq!(fails, 0, "halving epsilon: {fails} pixels differ (worst z {worst:.2})");
    // A systematic shift would show as a mean z away from 0 (sd 1/96 for
    // independent pixels; neighbours correlate, so allow 5x that).
    assert!(mean_z.abs() < 0.05, "halving epsilon shifts the image: mean z {mean_z:.3}");
    // With the same random numbers the walks are the same up to where they
    // end, so the difference is the bias of ε alone: far below the noise.
    let same = gpu_render(&gpu, &lines, size, &half, d_sep, 256, 21, |_| {});
    let n = a.mean.len() as f64;
    let changed = a.mean.iter().zip(&same.mean).map(|(x, y)| (x - y).abs()).sum::<f64>() / n;
    let bias = a.mean.iter().zip(&same.mean).map(|(x, y)| x - y).sum::<f64>() / n;
    let noise = a.std_error.iter().sum::<f64>() / n;
    eprintln!(
        "same seeds: mean difference {bias:.2e}, mean |difference| {changed:.2e}, mean standard error {noise:.2e}"
    );
    assert!(bias.abs() < 0.05 * noise, "epsilon bias {bias:.2e} is not far below the noise {noise:.2e}");
    assert!(changed < 0.25 * noise, "halving epsilon changes {changed:.2e} per pixel, noise {noise:.2e}");
}

/// The .npy of the finite-difference reference (float32, C order), read by
/// the crate's own .npy reader.
pub(crate) fn read_npy_f32(path: &std::path::Path) -> (Vec<usize>, Vec<f32>) {
    let a = flowmc::field::loaders::npy::read_array(path).unwrap_or_else(|e| panic!("{e}"));
    assert!(!a.fortran, "{}: C order expected", path.display());
    (a.shape, a.data)
}

/// Renders the reference's lines at 64² (each pixel against the mean of a
/// 4×4 block of the reference's pixel centres: for a harmonic function the
/// block mean and the pixel mean differ by O(h⁴)) with enough walks that no
/// pixel's variance is underestimated by all of its walks agreeing by
/// chance; z-tests the pixels more than 3 reference pixels (plus the
/// block's half-diagonal) from every curve, where the solver's cut cells and
/// our pixels differ. Returns (pixels, failures, worst z, mean z, rms z).
fn compare_with_fd_reference(settings: &WosSettings, tag: &str) -> (usize, usize, f64, f64, f64) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/look");
    let path = dir.join("wos_test_lines.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines = flowmc::streamlines::json::from_json(&path, &text, 0.1, 0.05, 1).unwrap();
    let (shape, fd) = read_npy_f32(&dir.join("wos_fd_reference_256.npy"));
    assert_eq!(shape, [256, 256]);
    let (n, b) = (64usize, 4usize);
    let gpu = Gpu::new(BackendRequest::Bvh);
    let img = gpu_render(&gpu, &lines, [n as u32, n as u32], settings, 0.1, 512, 31, |_| {});
    let block = |i: usize, j: usize| {
        let mut sum = 0.0;
        for y in 0..b {
            for x in 0..b {
                sum += fd[(j * b + y) * 256 + i * b + x] as f64;
            }
        }
        sum / (b * b) as f64
    };
    let segs = flowmc::geometry::segments::boundary(&lines);
    let px = 2.0 / n as f64;
    let margin = 3.0 * 2.0 / 256.0 + px * std::f64::consts::FRAC_1_SQRT_2;
    let (mut count, mut sum_z, mut sum_z2, mut worst, mut fails) = (0usize, 0.0, 0.0, 0.0f64, 0usize);
    let z_crit = normal_quantile_upper(1e-3 / (2.0 * (n * n) as f64));
    let mut diff = vec![0.5f32; n * n];
    for j in 0..n {
        for i in 0..n {
            let p = [-1.0 + (i as f64 + 0.5) * px, 1.0 - (j as f64 + 0.5) * px];
            let near =
                segs.iter().any(|s| flowmc::reference::segment_distance(s, p, -1.0).is_some_and(|(d, _)| d < margin));
            if near {
                continue;
            }
            let k = j * n + i;
            let want = block(i, j);
            diff[k] = 0.5 + 4.0 * (img.mean[k] - want) as f32;
            // The reference's own error (about 1e-3) adds to the noise.
            let se = (img.std_error[k].powi(2) + 1e-6).sqrt();
            let z = (img.mean[k] - want) / se;
            count += 1;
            sum_z += z;
            sum_z2 += z * z;
            worst = worst.max(z.abs());
            if z.abs() > z_crit {
                fails += 1;
            }
        }
    }
    let (mean_z, rms_z) = (sum_z / count as f64, (sum_z2 / count as f64).sqrt());
    eprintln!(
        "FD reference, {tag}: {count} pixels, {fails} beyond z {z_crit:.2}, worst z {worst:.2}, mean z {mean_z:.3}, rms z {rms_z:.3}"
    );
    if fails > 0 {
        // For a look: our image, and the difference (0.5 = none, ×4).
        use flowmc::output::{Encoding, WriteOptions, write_image};
        let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-output");
        std::fs::create_dir_all(&out).unwrap();
        let raster = |data: Vec<f32>| flowmc::raster::Raster { width: n as u32, height: n as u32, channels: 1, data };
        let actual = raster(img.mean.iter().map(|&v| v as f32).collect());
        let (a, d) = (format!("wos_fd_{tag}-actual.png"), format!("wos_fd_{tag}-diff.png"));
        write_image(&out.join(a), &actual, Encoding::Display, WriteOptions::default()).unwrap();
        write_image(&out.join(d), &raster(diff), Encoding::Display, WriteOptions::default()).unwrap();
    }
    (count, fails, worst, mean_z, rms_z)
}

#[test]
fn matches_the_independent_finite_difference_reference_away_from_the_curves() {
    // Independent numbers: their in-pixel errors are honest, so the z
    // scatter must be 1 (Sobol' points' overestimate it).
    let independent = WosSettings { sampler: Sampler::Independent, ..WosSettings::default() };
    let (count, fails, worst, mean_z, rms_z) = compare_with_fd_reference(&independent, "transmissive");
    assert!(count > 64 * 64 / 2, "{count} pixels compared");
    assert_eq!(fails, 0, "{fails} pixels differ from the finite-difference reference (worst z {worst:.2})");
    // No systematic shift, and the scatter is the Monte Carlo noise.
    assert!(mean_z.abs() < 0.1, "mean z {mean_z:.3}");
    assert!((rms_z - 1.0).abs() < 0.15, "rms z {rms_z:.3}");
    // The check notices a wrong estimator: curves closed everywhere (fades ignored).
    let opaque = WosSettings { transmissive: false, ..WosSettings::default() };
    let (_, fails, worst, _, _) = compare_with_fd_reference(&opaque, "opaque");
    assert!(fails >= 10, "ignoring the fades went unnoticed ({fails} pixels, worst z {worst:.2})");
}
