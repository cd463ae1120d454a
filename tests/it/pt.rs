//! The path tracer (pt.comp through the render runner, pt_bsdf.glsl through
//! bsdf_test.comp) against known answers, on both backends, with the
//! validation layer on: the ground under the light without strips is
//! 0.3/π · E(x) with E the closed-form irradiance of a rectangle; GGX
//! sampling agrees with its pdf (chi-square), its normalizations hold
//! (white furnace), the materials are reciprocal; rq and bvh agree within
//! noise; a seed gives the same bits whatever the batches. Each statistical
//! check also runs against a deliberately wrong answer and must fail there.
//! The comparison with Mitsuba 3 itself is tests/it/mitsuba.rs.

use crate::common;

use ash::vk;
use common::{Gpu, z_test_failures};
use flowmc::field::Domain;
use flowmc::geometry::strips::{Frame, StripMesh};
use flowmc::gpu::shared::BsdfTestParams;
use flowmc::gpu::{Backend, BackendRequest, Bind, BindingKind, Buffer, ComputePipeline, MemoryKind, groups_1d};
use flowmc::render::accumulate::{Accumulator, pixel_mean_and_error};
use flowmc::render::pathtrace::{LIGHT_SCALE, LightSampling, LineMaterial, MaterialWords, PtPass, PtSettings, Sampler};
use flowmc::render::runner::{RunOptions, StopRules, run};
use flowmc::streamlines::{LineKind, Streamline, Streamlines};
use glam::{DVec2, DVec3};

struct Image {
    mean: Vec<f64>,
    std_error: Vec<f64>,
    sums: Vec<[f32; 4]>,
}

fn render(gpu: &Gpu, pass: &mut PtPass, size: [u32; 2], spp: u32, options: impl FnOnce(&mut RunOptions)) -> Image {
    let ctx = gpu.ctx();
    let acc = Accumulator::new(ctx, size[0], size[1]).unwrap();
    let mut o = RunOptions::new(StopRules { spp, time_s: None, target_error: None });
    options(&mut o);
    let report = run(ctx, pass, &acc, &o).unwrap();
    assert_eq!(report.spp, spp);
    let sums = acc.save().unwrap();
    let sums2 = acc.save_squares().unwrap();
    let (mean, std_error) = sums.iter().zip(&sums2).map(|(s, q)| pixel_mean_and_error(*s, *q)).unzip();
    Image { mean, std_error, sums }
}

fn unit_frame() -> Frame {
    Frame::of(&Domain { xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0 })
}

/// E(x)/L on the ground at x below the rectangle [-lx, lx] × [-ly, ly] at
/// height 1 (Lambert's polygon formula: ½ Σ θ_i n·(v_i × v_{i+1})/|…|).
fn rectangle_irradiance(x: DVec2, lx: f64, ly: f64) -> f64 {
    let corners = [(-lx, -ly), (lx, -ly), (lx, ly), (-lx, ly)];
    let v: Vec<DVec3> = corners.iter().map(|&(cx, cy)| DVec3::new(cx - x.x, cy - x.y, 1.0).normalize()).collect();
    let mut sum = 0.0;
    for i in 0..4 {
        let (a, b) = (v[i], v[(i + 1) % 4]);
        let c = a.cross(b);
        sum += a.dot(b).clamp(-1.0, 1.0).acos() * c.z / c.length();
    }
    0.5 * sum.abs()
}

/// The pixel means of ρ/π · L · E/L over a `size` film on [-1,1]² (8×8
/// points a pixel).
fn ground_image(size: [u32; 2], light_scale: f64, settings: &PtSettings) -> Vec<f64> {
    let (lx, ly) = (light_scale, light_scale);
    let mut out = Vec::new();
    for j in 0..size[1] {
        for i in 0..size[0] {
            let mut e = 0.0;
            for a in 0..8 {
                for b in 0..8 {
                    let x = -1.0 + 2.0 * (i as f64 + (a as f64 + 0.5) / 8.0) / size[0] as f64;
                    let y = 1.0 - 2.0 * (j as f64 + (b as f64 + 0.5) / 8.0) / size[1] as f64;
                    e += rectangle_irradiance(DVec2::new(x, y), lx, ly);
                }
            }
            out.push(settings.ground / std::f64::consts::PI * settings.radiance * e / 64.0);
        }
    }
    out
}

#[test]
fn closed_form_irradiance_agrees_with_numerical_quadrature() {
    // The formula itself, against a midpoint sum of cos θ cos θ' / r² over the light.
    let x = DVec2::new(0.4, -0.7);
    let (lx, ly, n) = (1.3, 0.9, 800);
    let mut sum = 0.0;
    for a in 0..n {
        for b in 0..n {
            let p =
                DVec2::new(-lx + 2.0 * lx * (a as f64 + 0.5) / n as f64, -ly + 2.0 * ly * (b as f64 + 0.5) / n as f64);
            let r2 = (p - x).length_squared() + 1.0;
            sum += 1.0 / (r2 * r2);
        }
    }
    let numeric = sum * 4.0 * lx * ly / (n * n) as f64 / std::f64::consts::PI * std::f64::consts::PI;
    let closed = rectangle_irradiance(x, lx, ly);
    assert!((numeric - closed).abs() < 1e-5 * closed, "{numeric} vs {closed}");
}

#[test]
fn ground_without_strips_is_the_closed_form_irradiance() {
    let size = [32, 32];
    for backend in [BackendRequest::Bvh, BackendRequest::Rq] {
        for (area, independent) in [(false, false), (true, false), (false, true)] {
            let gpu = Gpu::new(backend);
            let settings = PtSettings {
                light_sampling: if area { LightSampling::Area } else { LightSampling::SolidAngle },
                sampler: if independent { Sampler::Independent } else { Sampler::Sobol },
                ..PtSettings::default()
            };
            let mut pass =
                PtPass::with_mesh(gpu.ctx(), &StripMesh::default(), unit_frame(), size, &settings, 5, 0).unwrap();
            let img = render(&gpu, &mut pass, size, 512, |_| {});
            let zero = vec![0.0; img.mean.len()];
            let exact = ground_image(size, LIGHT_SCALE, &settings);
            let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &exact, &zero);
            assert_eq!(fails, 0, "{backend:?} area={area} independent={independent}: worst z {worst:.2}");
            // Wrong answers: a light 20% wider, pixel by pixel; a light 5%
            // wider and a ground 1% brighter, in the image mean.
            let wrong = ground_image(size, 1.2 * LIGHT_SCALE, &settings);
            let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &wrong, &zero);
            assert!(fails > 20, "a 20% wider light went unnoticed ({fails} pixels, worst z {worst:.2})");
            let z = image_z(&img.mean, &img.std_error, &ground_image(size, 1.05 * LIGHT_SCALE, &settings));
            assert!(z.abs() > 6.0, "a 5% wider light went unnoticed (z = {z:.2})");
            // The whole image's mean, as one z-score: a bias of 1% shows.
            let z = image_z(&img.mean, &img.std_error, &exact);
            assert!(z.abs() < 4.0, "{backend:?} area={area}: image mean off by z = {z:.2}");
            let brighter = PtSettings { ground: 0.303, ..settings };
            let z = image_z(&img.mean, &img.std_error, &ground_image(size, LIGHT_SCALE, &brighter));
            assert!(z.abs() > 6.0, "a 1% brighter ground went unnoticed (z = {z:.2})");
        }
    }
}

#[test]
fn error_falls_with_spp_like_the_sampler_promises() {
    // The ground under the light against its closed form: RMSE over spp 16
    // .. 1024. Independent samples: slope −½ in log-log; Owen-scrambled
    // Sobol' pairs: faster. A sampler whose samples did not advance with
    // the sample index would give slope 0.
    let size = [16, 16];
    let exact = ground_image(size, LIGHT_SCALE, &PtSettings::default());
    let gpu = Gpu::new(BackendRequest::Bvh);
    let slope = |independent: bool| {
        let sampler = if independent { Sampler::Independent } else { Sampler::Sobol };
        let settings = PtSettings { sampler, ..PtSettings::default() };
        let spps = [16u32, 64, 256, 1024];
        let mut pts = Vec::new();
        for (k, &spp) in spps.iter().enumerate() {
            let mut pass =
                PtPass::with_mesh(gpu.ctx(), &StripMesh::default(), unit_frame(), size, &settings, 40 + k as u32, 0)
                    .unwrap();
            let img = render(&gpu, &mut pass, size, spp, |_| {});
            let mse = img.mean.iter().zip(&exact).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / exact.len() as f64;
            pts.push(((spp as f64).ln(), 0.5 * mse.ln()));
        }
        let n = pts.len() as f64;
        let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
        pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
    };
    let independent = slope(true);
    let sobol = slope(false);
    eprintln!("RMSE slopes: independent {independent:.3}, sobol {sobol:.3}");
    assert!((-0.62..=-0.38).contains(&independent), "independent sampler: slope {independent:.3}");
    assert!(sobol < -0.65, "Sobol' sampler: slope {sobol:.3}");
}

/// The z-score of the image mean against `exact` (pixels independent).
fn image_z(mean: &[f64], se: &[f64], exact: &[f64]) -> f64 {
    let d: f64 = mean.iter().zip(exact).map(|(a, b)| a - b).sum();
    let s: f64 = se.iter().map(|e| e * e).sum::<f64>().sqrt();
    d / s
}

// ---- BSDF: bsdf_test.comp ---------------------------------------------------------

struct Bsdf {
    params: BsdfTestParams,
    _table: Buffer,
}

fn bsdf(gpu: &Gpu, material: LineMaterial, alpha: f64) -> Bsdf {
    let w = MaterialWords::of(&PtSettings { material, alpha, ..PtSettings::default() });
    let buf =
        Buffer::from_slice(gpu.ctx(), "bsdf_test.table", &w.table, MemoryKind::Device, vk::BufferUsageFlags::empty())
            .unwrap();
    let params = BsdfTestParams {
        flags: w.kind,
        material: w.material,
        plastic: w.plastic,
        table: buf.shader_address().unwrap(),
        ..Default::default()
    };
    Bsdf { params, _table: buf }
}

/// One answer of bsdf_test.comp: (sampled wo, its pdf) and (weight,
/// f(wi,wo)·cos, pdf(wi, wo), f(wo,wi)·cos).
type BsdfAnswer = ([f32; 4], [f32; 4]);

/// Runs queries (wi, wo, u).
fn run_bsdf(gpu: &Gpu, b: &Bsdf, queries: &[([f32; 3], [f32; 3], [f32; 3])]) -> Vec<BsdfAnswer> {
    let mut input = Vec::with_capacity(3 * queries.len());
    for (wi, wo, u) in queries {
        for v in [wi, wo, u] {
            input.push([v[0], v[1], v[2], 0.0]);
        }
    }
    let ctx = gpu.ctx();
    let inp =
        Buffer::from_slice(ctx, "bsdf_test.in", &input, MemoryKind::Device, vk::BufferUsageFlags::empty()).unwrap();
    let n = queries.len() as u64;
    let out = Buffer::new(ctx, "bsdf_test.out", n * 32, MemoryKind::Device, vk::BufferUsageFlags::empty()).unwrap();
    let p =
        ComputePipeline::with_variant(ctx, "bsdf_test", Backend::Bvh, &[BindingKind::StorageBuffer; 2], 64).unwrap();
    let params = BsdfTestParams { count: n as u32, ..b.params };
    ctx.submit("bsdf_test", |rec| {
        rec.dispatch(&p, &[Bind::Buffer(&inp), Bind::Buffer(&out)], bytemuck::bytes_of(&params), groups_1d(n, 64))
    })
    .unwrap();
    let raw: Vec<[f32; 4]> = out.read_as().unwrap();
    raw.chunks_exact(2).map(|c| (c[0], c[1])).collect()
}

fn dir(cos_theta: f64, phi: f64) -> [f32; 3] {
    let s = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    [(s * phi.cos()) as f32, (s * phi.sin()) as f32, cos_theta as f32]
}

/// Low-discrepancy-free uniform numbers for the sampling tests (splitmix64).
fn uniforms(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut x = seed;
    let mut next = move || {
        x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..n).map(|_| [next(), next(), next()]).collect()
}

const COS_BINS: usize = 24;
const PHI_BINS: usize = 24;
const SUB: usize = 6;

/// Bins (cos θ uniform in [0, 1], φ uniform): the expected share of every
/// bin from the GPU pdf on SUB×SUB points a bin.
fn pdf_bins(gpu: &Gpu, b: &Bsdf, wi: [f32; 3]) -> Vec<f64> {
    let mut queries = Vec::new();
    for c in 0..COS_BINS * SUB {
        for p in 0..PHI_BINS * SUB {
            let cos = (c as f64 + 0.5) / (COS_BINS * SUB) as f64;
            let phi = std::f64::consts::TAU * (p as f64 + 0.5) / (PHI_BINS * SUB) as f64;
            queries.push((wi, dir(cos, phi), [0.5; 3]));
        }
    }
    let out = run_bsdf(gpu, b, &queries);
    // dω = d(cos θ) dφ.
    let cell = (1.0 / (COS_BINS * SUB) as f64) * (std::f64::consts::TAU / (PHI_BINS * SUB) as f64);
    let mut bins = vec![0.0; COS_BINS * PHI_BINS];
    for (k, (_, r)) in out.iter().enumerate() {
        let (c, p) = (k / (PHI_BINS * SUB), k % (PHI_BINS * SUB));
        bins[(c / SUB) * PHI_BINS + p / SUB] += r[2] as f64 * cell;
    }
    bins
}

fn sample_bins(gpu: &Gpu, b: &Bsdf, wi: [f32; 3], n: usize, seed: u64) -> (Vec<f64>, Vec<BsdfAnswer>) {
    let queries: Vec<_> = uniforms(n, seed).into_iter().map(|u| (wi, [0.0, 0.0, 1.0], u)).collect();
    let out = run_bsdf(gpu, b, &queries);
    let mut bins = vec![0.0; COS_BINS * PHI_BINS];
    for (s, _) in &out {
        if s[3] <= 0.0 {
            continue;
        }
        let c = ((s[2] as f64 * COS_BINS as f64) as usize).min(COS_BINS - 1);
        let phi = (s[1] as f64).atan2(s[0] as f64).rem_euclid(std::f64::consts::TAU);
        let p = ((phi / std::f64::consts::TAU * PHI_BINS as f64) as usize).min(PHI_BINS - 1);
        bins[c * PHI_BINS + p] += 1.0;
    }
    (bins, out)
}

#[test]
fn sampled_directions_follow_the_pdf() {
    let gpu = Gpu::new(BackendRequest::Bvh);
    let n = 400_000;
    for material in [LineMaterial::Plastic, LineMaterial::Conductor, LineMaterial::Diffuse] {
        let b = bsdf(&gpu, material, 0.2);
        for (k, cos_i) in [0.95, 0.6, 0.2].into_iter().enumerate() {
            let wi = dir(cos_i, 0.3);
            let expected = pdf_bins(&gpu, &b, wi);
            let (observed, _) = sample_bins(&gpu, &b, wi, n, 17 + k as u64);
            let p = common::chi_square_p(&observed, &expected, n as f64);
            assert!(p > 1e-4, "{material:?} cos θi {cos_i}: chi-square p = {p:.2e}");
        }
    }
    // The test sees a wrong pdf: sampling with α = 0.2 against α = 0.23's pdf.
    let sampled = bsdf(&gpu, LineMaterial::Conductor, 0.2);
    let wrong = bsdf(&gpu, LineMaterial::Conductor, 0.23);
    let wi = dir(0.6, 0.3);
    let (observed, _) = sample_bins(&gpu, &sampled, wi, n, 3);
    let p = common::chi_square_p(&observed, &pdf_bins(&gpu, &wrong, wi), n as f64);
    assert!(p < 1e-6, "a 15% wrong roughness passed the chi-square test (p = {p:.2e})");
}

#[test]
fn sample_weights_agree_with_eval_and_the_lobes_conserve_energy() {
    let gpu = Gpu::new(BackendRequest::Bvh);
    let n = 200_000;
    for material in [LineMaterial::Plastic, LineMaterial::Conductor, LineMaterial::Diffuse] {
        let b = bsdf(&gpu, material, 0.2);
        for cos_i in [0.9, 0.5, 0.15] {
            let wi = dir(cos_i, 1.1);
            // Albedo two ways: the mean sample weight, and ∫ f cos dω by quadrature of eval.
            let (_, samples) = sample_bins(&gpu, &b, wi, n, 99);
            let weights: Vec<f64> = samples.iter().map(|(_, r)| r[0] as f64).collect();
            let mean = weights.iter().sum::<f64>() / n as f64;
            let var = weights.iter().map(|w| (w - mean) * (w - mean)).sum::<f64>() / (n - 1) as f64;
            let se = (var / n as f64).sqrt();
            let mut queries = Vec::new();
            let m = 400;
            for c in 0..m {
                for p in 0..m {
                    let cos = (c as f64 + 0.5) / m as f64;
                    let phi = std::f64::consts::TAU * (p as f64 + 0.5) / m as f64;
                    queries.push((wi, dir(cos, phi), [0.5; 3]));
                }
            }
            let out = run_bsdf(&gpu, &b, &queries);
            let cell = std::f64::consts::TAU / (m * m) as f64;
            let albedo: f64 = out.iter().map(|(_, r)| r[1] as f64 * cell).sum();
            // Quadrature error of the peaked lobe ~1e-3 at 400².
            assert!(
                (mean - albedo).abs() < 5.0 * se + 2e-3,
                "{material:?} cos {cos_i}: mean weight {mean:.5} ± {se:.5}, ∫f cos {albedo:.5}"
            );
            // And the host's independent quadrature of the same lobe.
            let settings = PtSettings { material, ..PtSettings::default() };
            let host = flowmc::render::pathtrace::albedo(&settings, cos_i);
            assert!((albedo - host).abs() < 3e-3, "{material:?} cos {cos_i}: GPU ∫f cos {albedo:.5}, host {host:.5}");
            assert!(albedo <= 1.0 + 2e-3, "{material:?} cos {cos_i}: albedo {albedo} > 1");
            // Reciprocity: f(wi, wo) = f(wo, wi), with eval's cosines divided out.
            for (q, (_, r)) in queries.iter().zip(&out).step_by(997) {
                let (ci, co) = (q.0[2] as f64, q.1[2] as f64);
                let (f_io, f_oi) = (r[1] as f64 / co, r[3] as f64 / ci);
                assert!((f_io - f_oi).abs() <= 2e-4 * f_io.abs().max(1e-3), "{material:?}: f {f_io} vs {f_oi}");
            }
        }
    }
}

#[test]
fn ggx_normalizations_hold_white_furnace() {
    // Through the conductor's pdf (D G1(wi) / (4 cos θi) = D_wi(h) / (4 wi·h)):
    // at normal incidence D_wi(h) = D(h) cos θh, and ∫ pdf dωo over the wo
    // above the horizon is the share of GGX normals tilted less than 45°:
    // 1/(1 + α²) exactly (tan²θh = α² u/(1 − u), u uniform). Checks D's
    // normalization and the half-vector Jacobian. At other angles, ≤ 1.
    let gpu = Gpu::new(BackendRequest::Bvh);
    let m = 500;
    let mut normal_totals = Vec::new();
    for alpha in [0.2, 0.5] {
        let b = bsdf(&gpu, LineMaterial::Conductor, alpha);
        for cos_i in [1.0, 0.7] {
            let wi = dir(cos_i, 0.0);
            let mut queries = Vec::new();
            for c in 0..m {
                for p in 0..m {
                    // Denser towards cos θo = 1, where the lobe peaks: cos = 1 − v².
                    let v = (c as f64 + 0.5) / m as f64;
                    let phi = std::f64::consts::TAU * (p as f64 + 0.5) / m as f64;
                    queries.push((wi, dir(1.0 - v * v, phi), [0.5; 3]));
                }
            }
            let out = run_bsdf(&gpu, &b, &queries);
            let total: f64 = out
                .iter()
                .enumerate()
                .map(|(k, (_, r))| {
                    let v = ((k / m) as f64 + 0.5) / m as f64;
                    r[2] as f64 * 2.0 * v / m as f64 * std::f64::consts::TAU / m as f64
                })
                .sum();
            if cos_i == 1.0 {
                let want = 1.0 / (1.0 + alpha * alpha);
                assert!((total - want).abs() < 2e-3, "α {alpha}: ∫ pdf = {total}, want {want}");
                normal_totals.push((alpha, total));
            } else {
                assert!(total <= 1.0 + 2e-3 && total > 0.8, "α {alpha} cos θi {cos_i}: ∫ pdf = {total}");
            }
        }
    }
    // The check tells lobes apart: each roughness's measured integral fails
    // the other roughness's known answer (a lobe with the wrong α, as a
    // wrong normalization would give, is caught).
    for &(alpha, total) in &normal_totals {
        for &(other, _) in normal_totals.iter().filter(|(a, _)| *a != alpha) {
            let want = 1.0 / (1.0 + other * other);
            assert!((total - want).abs() >= 2e-3, "α {alpha}'s lobe passes α {other}'s check");
        }
    }
}

// ---- whole images -------------------------------------------------------------------

/// A few crossing and curved lines with fades, on [-1,1]² (strips of
/// heights 0.02–0.1).
fn test_lines() -> Streamlines {
    let mut lines = Vec::new();
    for k in 0..6 {
        let y = -0.75 + 0.3 * k as f64;
        let points: Vec<DVec2> = (0..=40)
            .map(|i| {
                let x = -0.9 + 1.8 * i as f64 / 40.0;
                DVec2::new(x, y + 0.1 * (3.0 * x + k as f64).sin())
            })
            .collect();
        let n = points.len();
        let fade = (0..n).map(|i| flowmc::streamlines::fading::fade(i.min(n - 1 - i) as f64 / 8.0)).collect();
        lines.push(Streamline {
            points,
            fade,
            g_left: 0.0,
            g_right: 1.0,
            height: 0.02 + 0.015 * k as f64,
            kind: LineKind::Streamline,
        });
    }
    Streamlines { domain: Domain { xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0 }, lines, periodic: [false, false] }
}

#[test]
fn rq_and_bvh_agree_within_noise_and_a_seed_gives_the_same_bits() {
    let size = [32, 32];
    let lines = test_lines();
    let settings = PtSettings::default();
    let d_sep = 0.15;
    let img = |backend, seed, split: bool| {
        let gpu = Gpu::new(backend);
        let mut pass = PtPass::new(gpu.ctx(), &lines, size, &settings, d_sep, seed).unwrap();
        render(&gpu, &mut pass, size, 128, |o| {
            if split {
                // Many small batches: a few spp, a few rows each.
                o.max_batch_spp = 3;
                o.batch_target_s = 1e-6;
            }
        })
    };
    let bvh = img(BackendRequest::Bvh, 3, false);
    let rq = img(BackendRequest::Rq, 4, false);
    let (fails, worst) = z_test_failures(&bvh.mean, &bvh.std_error, &rq.mean, &rq.std_error);
    assert_eq!(fails, 0, "rq vs bvh: worst z {worst:.2}");
    // The strips show: the image is not just the ground.
    let exact = ground_image(size, LIGHT_SCALE, &settings);
    let zero = vec![0.0; exact.len()];
    let (fails, _) = z_test_failures(&bvh.mean, &bvh.std_error, &exact, &zero);
    assert!(fails > 50, "the strips changed only {fails} pixels");
    // A wrong image is noticed: the same scene less one strip.
    let mut higher = lines.clone();
    higher.lines.remove(2);
    let gpu = Gpu::new(BackendRequest::Bvh);
    let mut pass = PtPass::new(gpu.ctx(), &higher, size, &settings, d_sep, 5).unwrap();
    let other = render(&gpu, &mut pass, size, 128, |_| {});
    drop(pass);
    drop(gpu);
    let (fails, _) = z_test_failures(&bvh.mean, &bvh.std_error, &other.mean, &other.std_error);
    assert!(fails > 10, "a missing strip went unnoticed ({fails} pixels)");
    // Same seed: the same bits, whatever the batches.
    let again = img(BackendRequest::Bvh, 3, true);
    assert!(bvh.sums == again.sums, "seed 3 twice (other batches) differs");
}
