//! The grid solver (method `grid`, src/render/grid/) against the
//! independent finite-difference reference in tests/data/look and against
//! high-spp Walk-on-Spheres of the same lines; convergence under
//! refinement of the grid and of the levels over h (all on the CPU
//! solver); the compute-shader solver against the CPU one, on both
//! backends' devices, with validation.

use flowmc::gpu::BackendRequest;
use flowmc::render::grid::{GridFigures, GridSettings, GridSolver};

use crate::common::Gpu;
use flowmc::streamlines::Streamlines;

/// The CPU solver, without progress.
fn solve(lines: &Streamlines, size: [u32; 2], s: &GridSettings) -> Result<(Vec<f32>, GridFigures), flowmc::Error> {
    flowmc::render::grid::cpu::solve(lines, size, s, &mut |_| {})
}

/// The solver `s.solver` picks on the context's device.
fn solve_on(
    ctx: &std::sync::Arc<flowmc::gpu::Context>,
    lines: &Streamlines,
    size: [u32; 2],
    s: &GridSettings,
) -> Result<(Vec<f32>, GridFigures), flowmc::Error> {
    flowmc::render::grid::solve(ctx, lines, size, s, &mut |_| {})
}

fn look_lines() -> Streamlines {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/look");
    let path = dir.join("wos_test_lines.json");
    let text = std::fs::read_to_string(&path).unwrap();
    flowmc::streamlines::json::from_json(&path, &text, 0.1, 0.05, 1).unwrap()
}

/// The FD reference (256², pixel centres) block-averaged to n² pixels.
fn fd_reference(n: usize) -> Vec<f64> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/look");
    let a = flowmc::field::loaders::npy::read_array(&dir.join("wos_fd_reference_256.npy")).unwrap();
    assert_eq!(a.shape, [256, 256]);
    let b = 256 / n;
    (0..n * n)
        .map(|k| {
            let (i, j) = (k % n, k / n);
            let mut s = 0.0;
            for y in 0..b {
                for x in 0..b {
                    s += a.data[(j * b + y) * 256 + i * b + x] as f64;
                }
            }
            s / (b * b) as f64
        })
        .collect()
}

/// Whether pixel k of an n² image of [-1,1]² is at least `px` pixels from
/// every curve point.
fn far_mask(lines: &Streamlines, n: usize, px: f64) -> Vec<bool> {
    let segs = flowmc::geometry::segments::boundary(lines);
    let size = 2.0 / n as f64;
    (0..n * n)
        .map(|k| {
            let p = [-1.0 + ((k % n) as f64 + 0.5) * size, 1.0 - ((k / n) as f64 + 0.5) * size];
            !segs.iter().any(|s| flowmc::reference::segment_distance(s, p, -1.0).is_some_and(|(d, _)| d < px * size))
        })
        .collect()
}

/// RMSE over all pixels and over the masked ones.
fn rmse(a: &[f32], b: &[f64], mask: &[bool]) -> (f64, f64) {
    let (mut all, mut far, mut nf) = (0.0, 0.0, 0usize);
    for ((x, y), m) in a.iter().zip(b).zip(mask) {
        let e = (*x as f64 - y).powi(2);
        all += e;
        if *m {
            far += e;
            nf += 1;
        }
    }
    ((all / a.len() as f64).sqrt(), (far / nf.max(1) as f64).sqrt())
}

fn swapped(lines: &Streamlines) -> Streamlines {
    let mut l = lines.clone();
    for x in &mut l.lines {
        std::mem::swap(&mut x.g_left, &mut x.g_right);
    }
    l
}

#[test]
fn matches_the_independent_finite_difference_reference_and_wrong_inputs_do_not() {
    let lines = look_lines();
    let n = 64;
    let fd = fd_reference(n);
    let mask = far_mask(&lines, n, 2.0);
    // Supersampled 4x, the grid's nodes are the reference's pixel centres.
    let s = GridSettings { supersample: 4, levels: 32, ..GridSettings::default() };
    let (img, f) = solve(&lines, [n as u32, n as u32], &s).unwrap();
    let (all, far) = rmse(&img, &fd, &mask);
    // The reference samples pixel centres (its pixels on curves are one
    // side's gray); the grid box-filters them: compare away from curves.
    eprintln!("grid vs FD reference: RMSE {all:.2e} (all pixels), {far:.2e} (>= 2 px from a curve); {f:?}");
    assert!(far < 1e-3, "RMSE {far:.2e} away from the curves");
    assert!(f.max_relative_residual <= s.tolerance, "{f:?}");
    // The same check notices curves closed everywhere and swapped sides.
    let opaque = GridSettings { transmissive: false, ..s };
    let (all, far) = rmse(&solve(&lines, [n as u32, n as u32], &opaque).unwrap().0, &fd, &mask);
    eprintln!("opaque: RMSE {all:.2e}, {far:.2e}");
    assert!(far > 1e-2, "ignoring the fades went unnoticed: {far:.2e}");
    let (all, far) = rmse(&solve(&swapped(&lines), [n as u32, n as u32], &s).unwrap().0, &fd, &mask);
    eprintln!("sides swapped: RMSE {all:.2e}, {far:.2e}");
    assert!(far > 1e-2, "swapped sides went unnoticed: {far:.2e}");
}

#[test]
fn converges_under_refinement_of_the_grid_and_of_the_levels() {
    let lines = look_lines();
    let n = 32u32;
    let finest =
        solve(&lines, [n, n], &GridSettings { supersample: 8, levels: 64, ..GridSettings::default() }).unwrap().0;
    let everywhere = vec![true; (n * n) as usize];
    let error = |supersample, levels| {
        let img = solve(&lines, [n, n], &GridSettings { supersample, levels, ..GridSettings::default() }).unwrap().0;
        rmse(&img, &finest.iter().map(|&v| v as f64).collect::<Vec<_>>(), &everywhere).0
    };
    let grid: Vec<f64> = [1, 2, 4].into_iter().map(|s| error(s, 64)).collect();
    let levels: Vec<f64> = [2, 4, 8, 16].into_iter().map(|k| error(8, k)).collect();
    eprintln!("RMSE against 8x / 64 levels: supersample 1, 2, 4: {grid:?}; levels 2, 4, 8, 16: {levels:?}");
    for w in grid.windows(2).chain(levels.windows(2)) {
        assert!(w[1] < 0.75 * w[0], "no convergence: {grid:?} {levels:?}");
    }
}

/// Plain WoS of `lines` (independent numbers, so the in-pixel errors are
/// honest): mean and standard error per pixel.
fn wos_reference(lines: &Streamlines, n: u32, spp: u32) -> (Vec<f64>, Vec<f64>) {
    use flowmc::render::accumulate::{Accumulator, pixel_mean_and_error};
    use flowmc::render::runner::{RunOptions, StopRules, run};
    use flowmc::render::sampler::Sampler;
    use flowmc::render::wos::{WosPass, WosSettings};
    let gpu = crate::common::Gpu::new(flowmc::gpu::BackendRequest::Bvh);
    let ctx = gpu.ctx();
    let settings = WosSettings { sampler: Sampler::Independent, ..WosSettings::default() };
    let mut pass = WosPass::new(ctx, lines, [n, n], &settings, 0.1, 5).unwrap();
    let acc = Accumulator::new(ctx, n, n).unwrap();
    run(ctx, &mut pass, &acc, &RunOptions::new(StopRules { spp, time_s: None, target_error: None })).unwrap();
    let (sums, sums2) = (acc.save().unwrap(), acc.save_squares().unwrap());
    sums.iter().zip(&sums2).map(|(s, q)| pixel_mean_and_error(*s, *q)).unzip()
}

#[test]
fn agrees_with_plain_walk_on_spheres_within_noise() {
    let lines = look_lines();
    let n = 32u32;
    let (wos, se) = wos_reference(&lines, n, 1024);
    let z_crit = crate::common::normal_quantile_upper(1e-3 / (2.0 * (n * n) as f64));
    let fails = |img: &[f32]| {
        let (mut fails, mut worst) = (0, 0.0f64);
        for (k, ((g, w), s)) in img.iter().zip(&wos).zip(&se).enumerate() {
            // The grid's own discretization error (3e-4 RMSE against the
            // FD reference) is allowed for: 1e-3 beside WoS's noise.
            let z = (*g as f64 - w).abs() / (s * s + 1e-6).sqrt();
            worst = worst.max(z);
            fails += usize::from(z > z_crit);
            if z > z_crit {
                eprintln!("pixel {k}: grid {g} wos {w} se {s}");
            }
        }
        (fails, worst)
    };
    let s = GridSettings { supersample: 8, levels: 32, ..GridSettings::default() };
    let (f, worst) = fails(&solve(&lines, [n, n], &s).unwrap().0);
    eprintln!("grid vs WoS at 1024 spp: {f} pixels beyond z {z_crit:.2}, worst z {worst:.2}");
    assert_eq!(f, 0, "grid and WoS differ beyond noise (worst z {worst:.2})");
    // The check notices wrong answers: one level at h = 0.5 is not the mean over h.
    let (f, worst) = fails(&solve(&lines, [n, n], &GridSettings { levels: 1, ..s }).unwrap().0);
    eprintln!("one level: {f} pixels beyond z {z_crit:.2}, worst z {worst:.2}");
    assert!(f >= 5, "a single level went unnoticed ({f} pixels, worst z {worst:.2})");
}

/// The figures of the grid's error against 8192-spp plain WoS (minutes on
/// lavapipe): `cargo test --test it -- grid::error_table --ignored --nocapture`.
#[test]
#[ignore]
fn error_table_against_high_spp_wos() {
    let lines = look_lines();
    let n = 64;
    let (wos, se) = wos_reference(&lines, n as u32, 8192);
    let noise = se.iter().map(|s| s * s).sum::<f64>() / se.len() as f64;
    eprintln!("wos 8192 spp: noise rms {:.5}", noise.sqrt());
    let mask = far_mask(&lines, n, 2.0);
    let fd: Vec<f32> = fd_reference(n).iter().map(|&v| v as f32).collect();
    let less_noise = |x: f64| (x * x - noise).max(0.0).sqrt();
    let (a, b) = rmse(&fd, &wos, &mask);
    eprintln!("FD reference: all {:.2e}, far {:.2e} (noise removed)", less_noise(a), less_noise(b));
    for (ss, levels) in [(1, 16), (2, 16), (2, 32), (4, 16), (4, 32), (8, 16), (8, 64)] {
        let s = GridSettings { supersample: ss, levels, ..GridSettings::default() };
        let (img, _) = solve(&lines, [n as u32, n as u32], &s).unwrap();
        let (a, b) = rmse(&img, &wos, &mask);
        eprintln!(
            "supersample {ss}, {levels} levels: all {:.2e}, far {:.2e} (noise removed)",
            less_noise(a),
            less_noise(b)
        );
    }
}

/// A small placed scene (streamlines of a scene file, at a test size).
fn scene_lines(name: &str) -> Streamlines {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name);
    let job = flowmc::scene::load_scene(&path, &Default::default()).unwrap();
    flowmc::job::streamlines_for(&job).unwrap()
}

/// Largest and RMS difference.
fn differences(a: &[f32], b: &[f32]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let mut worst = 0.0f64;
    let mut sq = 0.0;
    for (x, y) in a.iter().zip(b) {
        let d = (*x as f64 - *y as f64).abs();
        worst = worst.max(d);
        sq += d * d;
    }
    (worst, (sq / a.len() as f64).sqrt())
}

#[test]
fn the_compute_shaders_solve_what_the_cpu_solves() {
    let gpu = Gpu::new(BackendRequest::Auto);
    let on_gpu = GridSettings { solver: GridSolver::Gpu, ..GridSettings::default() };
    let cases: Vec<(&str, Streamlines, [u32; 2], GridSettings)> = vec![
        ("look lines, 64², supersample 2", look_lines(), [64, 64], on_gpu),
        (
            "look lines, 48x40, supersample 3, 8 levels",
            look_lines(),
            [48, 40],
            GridSettings { supersample: 3, levels: 8, ..on_gpu },
        ),
        ("look lines, opaque", look_lines(), [64, 64], GridSettings { transmissive: false, ..on_gpu }),
        ("spiral foci, 96x64", scene_lines("spiral_foci.toml"), [96, 64], on_gpu),
        ("vortex street, 96x48", scene_lines("vortex_street.toml"), [96, 48], on_gpu),
        // Tiny: the fine grid is the coarsest level.
        ("look lines, 6x5, supersample 1", look_lines(), [6, 5], GridSettings { supersample: 1, ..on_gpu }),
    ];
    for (name, lines, size, s) in &cases {
        let (cpu, fc) = solve(lines, *size, s).unwrap();
        let (img, fg) = solve_on(gpu.ctx(), lines, *size, s).unwrap();
        assert_eq!(fg.solver, GridSolver::Gpu);
        let (worst, rms) = differences(&img, &cpu);
        eprintln!(
            "{name}: max {worst:.2e}, rms {rms:.2e}; iterations gpu {} cpu {}, levels {}",
            fg.iterations, fc.iterations, fg.multigrid_levels
        );
        assert!(fg.max_relative_residual <= s.tolerance * 1.5, "{name}: {fg:?}");
        // Both stop at a relative residual of 1e-5, in f32: they agree to
        // well under a gray level.
        assert!(worst < 2e-3 && rms < 2e-4, "{name}: GPU and CPU differ: max {worst:.2e}, rms {rms:.2e}");
        // Same input, same device: the same bits.
        let again = solve_on(gpu.ctx(), lines, *size, s).unwrap().0;
        assert!(img.iter().zip(&again).all(|(a, b)| a.to_bits() == b.to_bits()), "{name}: not deterministic");
    }
    // The comparison notices a wrong solve: half the levels is not the image.
    let (cpu, _) = solve(&look_lines(), [64, 64], &on_gpu).unwrap();
    let wrong = GridSettings { levels: 2, ..on_gpu };
    let (img, _) = solve_on(gpu.ctx(), &look_lines(), [64, 64], &wrong).unwrap();
    let (worst, rms) = differences(&img, &cpu);
    eprintln!("2 levels against 16: max {worst:.2e}, rms {rms:.2e}");
    assert!(worst >= 2e-3, "two levels went unnoticed");
}

#[test]
fn auto_picks_the_cpu_on_cpu_devices() {
    let gpu = Gpu::new(BackendRequest::Auto);
    let (_, f) = solve_on(gpu.ctx(), &look_lines(), [16, 16], &GridSettings::default()).unwrap();
    let want = if gpu.ctx().info().is_cpu() { GridSolver::Cpu } else { GridSolver::Gpu };
    assert_eq!(f.solver, want);
}
