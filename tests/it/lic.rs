//! LIC (lic.comp through the render runner) against its CPU reference
//! (src/reference/lic.rs) on the same inputs, and the properties a LIC
//! image must have: streaks along the flow, nothing undefined at the image
//! border or at critical points. Validation layer on.

use crate::common;

use common::Gpu;
use flowmc::field::{Analytic, Domain, Expr, VectorField};
use flowmc::gpu::BackendRequest;
use flowmc::render::accumulate::Accumulator;
use flowmc::render::lic::{Kernel, LicInput, LicPass, LicSettings, Noise};
use flowmc::render::runner::{RunOptions, StopRules, run};

fn gpu_lic(gpu: &Gpu, input: &LicInput, settings: &LicSettings) -> Vec<f64> {
    let ctx = gpu.ctx();
    let mut pass = LicPass::new(ctx, input, settings).unwrap();
    let acc = Accumulator::new(ctx, input.width, input.height).unwrap();
    // Row batches of a few rows each, as a big image would get.
    let mut o = RunOptions::new(StopRules { spp: 1, time_s: None, target_error: None });
    o.batch_target_s = 1e-6;
    run(ctx, &mut pass, &acc, &o).unwrap();
    acc.save().unwrap().iter().map(|s| (s[0] / s[3]) as f64).collect()
}

fn square() -> Domain {
    Domain::new(-1.0, -1.0, 1.0, 1.0)
}

/// Correlation of the image with itself shifted by (dx, dy) pixels, over
/// the pixels where both are inside a `margin` from the border.
fn correlation(
    img: &[f64],
    w: usize,
    h: usize,
    dx: i64,
    dy: i64,
    margin: usize,
    keep: impl Fn(usize, usize) -> bool,
) -> f64 {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for j in margin..h - margin {
        for i in margin..w - margin {
            let (i2, j2) = (i as i64 + dx, j as i64 + dy);
            if i2 < 0 || j2 < 0 || i2 >= w as i64 || j2 >= h as i64 || !keep(i, j) {
                continue;
            }
            a.push(img[j * w + i]);
            b.push(img[j2 as usize * w + i2 as usize]);
        }
    }
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov = a.iter().zip(&b).map(|(x, y)| (x - ma) * (y - mb)).sum::<f64>() / n;
    let va = a.iter().map(|x| (x - ma) * (x - ma)).sum::<f64>() / n;
    let vb = b.iter().map(|y| (y - mb) * (y - mb)).sum::<f64>() / n;
    cov / (va * vb).sqrt()
}

#[test]
fn gpu_lic_matches_the_cpu_reference() {
    let fields: Vec<(&str, Box<dyn VectorField>)> = vec![
        ("center_saddle", Box::new(Analytic::new("center_saddle", &Default::default(), None).unwrap())),
        ("source_sink", Box::new(Analytic::new("source_sink", &Default::default(), None).unwrap())),
    ];
    let gpu = Gpu::new(BackendRequest::Bvh);
    for (name, field) in &fields {
        let input = LicInput::new(field.as_ref(), [48, 40], 3);
        for settings in [
            LicSettings { length: 10, kernel: Kernel::Box, speed: false, ..Default::default() },
            LicSettings { length: 7, kernel: Kernel::Hann, speed: true, ..Default::default() },
            LicSettings { length: 9, kernel: Kernel::Ramp, speed: false, ..Default::default() },
        ] {
            let cpu = flowmc::reference::lic::render(&input, &settings);
            let got = gpu_lic(&gpu, &input, &settings);
            let diffs: Vec<f64> = got.iter().zip(&cpu).map(|(a, b)| (a - b).abs()).collect();
            let close = diffs.iter().filter(|d| **d < 1e-4).count();
            let worst = diffs.iter().cloned().fold(0.0, f64::max);
            // f32 against f64 streamlines part ways now and then near
            // critical points; nearly every pixel agrees closely, none wildly.
            assert!(close * 100 >= diffs.len() * 98, "{name} {settings:?}: {close} of {} within 1e-4", diffs.len());
            assert!(worst < 0.1, "{name} {settings:?}: worst difference {worst}");
            assert!(got.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)), "{name}: values in [0, 1]");
        }
        // The comparison notices a wrong kernel.
        let box_ = LicSettings { length: 10, kernel: Kernel::Box, speed: false, ..Default::default() };
        let hann = flowmc::reference::lic::render(&input, &LicSettings { kernel: Kernel::Hann, ..box_ });
        let got = gpu_lic(&gpu, &input, &box_);
        let close = got.iter().zip(&hann).filter(|(a, b)| (*a - *b).abs() < 1e-4).count();
        assert!(close * 100 < got.len() * 50, "{name}: a Hann reference matches a box image ({close} pixels)");
    }
}

#[test]
fn a_uniform_field_gives_streaks_along_it() {
    // 128²: a streak image has about one independent value per 2L + 1
    // pixels of a row, so the across-correlation's standard error is about
    // 1/sqrt(128 · 128 / 21) ≈ 0.036 (at 64² it was 0.07, and one seed's
    // noise gave −0.21 there): the bound 0.15 is 4 standard errors.
    let n = 128;
    let field = Expr::new("1", "0", square()).unwrap();
    let input = LicInput::new(&field, [n as u32, n as u32], 5);
    let gpu = Gpu::new(BackendRequest::Bvh);
    let img = gpu_lic(&gpu, &input, &LicSettings { length: 10, ..Default::default() });
    let along = correlation(&img, n, n, 3, 0, 12, |_, _| true);
    let across = correlation(&img, n, n, 0, 3, 12, |_, _| true);
    assert!(along > 0.6 && across.abs() < 0.15, "along {along:.3}, across {across:.3}");
    // The same check on the input noise finds no streaks: it can fail.
    let noise: Vec<f64> = input.noise.iter().map(|&n| n as f64).collect();
    assert!(correlation(&noise, n, n, 3, 0, 12, |_, _| true).abs() < 0.15);
}

#[test]
fn a_circular_field_gives_circular_streaks() {
    // u = -y, v = x: circles about the centre. Near (0.5, 0) in the domain
    // the flow is vertical, near (0, 0.5) horizontal.
    let field = Expr::new("-y", "x", square()).unwrap();
    let n = 96usize;
    let input = LicInput::new(&field, [n as u32, n as u32], 7);
    let gpu = Gpu::new(BackendRequest::Bvh);
    let img = gpu_lic(&gpu, &input, &LicSettings { length: 8, ..Default::default() });
    let at = |i: usize, j: usize| (-1.0 + (i as f64 + 0.5) * 2.0 / n as f64, 1.0 - (j as f64 + 0.5) * 2.0 / n as f64);
    // Right of the centre (|y| small, x ≈ 0.5): the flow is vertical in the image.
    let right = |i: usize, j: usize| {
        let (x, y) = at(i, j);
        (x - 0.5).abs() < 0.2 && y.abs() < 0.2
    };
    let vertical = correlation(&img, n, n, 0, 2, 4, right);
    let horizontal = correlation(&img, n, n, 2, 0, 4, right);
    assert!(vertical > horizontal + 0.3, "right of the centre: vertical {vertical:.3}, horizontal {horizontal:.3}");
    // Above the centre the flow is horizontal.
    let above = |i: usize, j: usize| {
        let (x, y) = at(i, j);
        x.abs() < 0.2 && (y - 0.5).abs() < 0.2
    };
    let vertical = correlation(&img, n, n, 0, 2, 4, above);
    let horizontal = correlation(&img, n, n, 2, 0, 4, above);
    assert!(horizontal > vertical + 0.3, "above the centre: vertical {vertical:.3}, horizontal {horizontal:.3}");
}

#[test]
fn borders_critical_points_and_undefined_regions_stay_finite() {
    // A field that vanishes on both axes (lines of critical points), one
    // undefined on half the domain (sqrt of a negative is NaN), and a
    // saddle at the centre.
    let gpu = Gpu::new(BackendRequest::Bvh);
    for (u, v) in [("x * y * y", "x * x * y"), ("sqrt(x)", "1"), ("x", "-y")] {
        let field = Expr::new(u, v, square()).unwrap();
        let input = LicInput::new(&field, [32, 32], 1);
        let speed_at = |p: usize| {
            let [a, b] = input.field[p];
            (a * a + b * b).sqrt()
        };
        // A pixel whose streamline cannot start (undefined, or below the
        // critical-point speed) is its own noise, exactly; with `speed` it is
        // black where undefined. Elsewhere the convolution changes it.
        let stopped: Vec<bool> =
            (0..input.field.len()).map(|p| speed_at(p).is_nan() || speed_at(p) < input.min_speed).collect();
        let moving: Vec<bool> = (0..input.field.len()).map(|p| speed_at(p) >= 10.0 * input.min_speed).collect();
        if u == "sqrt(x)" {
            let n = stopped.iter().filter(|s| **s).count();
            assert!(n >= 32 * 16, "sqrt(x) is undefined on half the image: {n} stopped pixels");
        }
        for speed in [false, true] {
            let img =
                gpu_lic(&gpu, &input, &LicSettings { length: 12, kernel: Kernel::Hann, speed, ..Default::default() });
            assert!(img.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)), "({u}, {v}) speed {speed}: {img:?}");
            for p in (0..img.len()).filter(|&p| stopped[p]) {
                let want = if !speed {
                    input.noise[p] as f64
                } else if speed_at(p).is_nan() {
                    0.0
                } else {
                    img[p]
                };
                assert!((img[p] - want).abs() < 1e-6, "({u}, {v}) speed {speed}: pixel {p} = {}, want {want}", img[p]);
            }
            if !speed {
                let n = moving.iter().filter(|m| **m).count();
                let changed =
                    (0..img.len()).filter(|&p| moving[p] && (img[p] - input.noise[p] as f64).abs() > 1e-4).count();
                assert!(n > 100 && changed * 10 >= n * 8, "({u}, {v}): {changed} of {n} moving pixels convolved");
            }
        }
    }
}

#[test]
fn oriented_lic_streaks_brighten_downstream_and_end_at_their_heads() {
    // One droplet in a uniform flow: the ramp smears it L pixels
    // downstream, rising to its head, nothing upstream; the flow reversed,
    // the streak mirrors. Sparse noise has the density asked for.
    let gpu = Gpu::new(BackendRequest::Bvh);
    let settings = LicSettings { length: 8, kernel: Kernel::Ramp, ..Default::default() };
    for (u, dir) in [("1", 1i64), ("-1", -1)] {
        let field = Expr::new(u, "0", square()).unwrap();
        let mut input = LicInput::new(&field, [32, 8], 1);
        input.noise = vec![0.0; 32 * 8];
        input.noise[4 * 32 + 16] = 1.0;
        let img = gpu_lic(&gpu, &input, &settings);
        let cpu = flowmc::reference::lic::render(&input, &settings);
        let row: Vec<f64> = (0..32).map(|x| img[4 * 32 + x]).collect();
        for (a, b) in img.iter().zip(&cpu) {
            assert!((a - b).abs() < 1e-4, "GPU and CPU ramp differ: {a} {b}");
        }
        let at = |d: i64| row[(16 + dir * d) as usize];
        for d in 0..8 {
            assert!(at(d + 1) > at(d), "u = {u}: rising downstream at {d}: {row:?}");
        }
        assert!(at(-1) < 1e-6 && at(10) < 1e-6, "u = {u}: nothing upstream or past the head: {row:?}");
    }
    // The box kernel is symmetric: no direction.
    let field = Expr::new("1", "0", square()).unwrap();
    let mut input = LicInput::new(&field, [32, 8], 1);
    input.noise = vec![0.0; 32 * 8];
    input.noise[4 * 32 + 16] = 1.0;
    let boxed = gpu_lic(&gpu, &input, &LicSettings { length: 8, ..Default::default() });
    assert!((boxed[4 * 32 + 12] - boxed[4 * 32 + 20]).abs() < 1e-6);
    let sparse = LicInput::new(&field, [64, 64], 2).with_noise(&LicSettings {
        noise: Noise::Sparse,
        density: 0.05,
        ..Default::default()
    });
    let ones = sparse.noise.iter().filter(|n| **n == 1.0).count() as f64 / 4096.0;
    assert!(sparse.noise.iter().all(|n| *n == 0.0 || *n == 1.0) && (0.035..0.065).contains(&ones), "{ones}");
}
