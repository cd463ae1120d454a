//! GPU tests on whatever device the context picks (lavapipe in CI), all with
//! the validation layer on: context and backend choice, buffers, the
//! accumulation/resolve kernel and the RNG against their CPU versions on both
//! shader variants, timestamps, and error paths that must not fault.

use crate::common;

use ash::vk;
use common::Gpu;
use flowmc::gpu::shared::RngTestParams;
use flowmc::gpu::{
    Backend, BackendRequest, Bind, BindingKind, Buffer, ComputePipeline, GpuError, MemoryKind, groups_1d,
};
use flowmc::render::accumulate::{Accumulator, ResolveOptions, resolve_cpu};

fn random_sums(n: usize, seed: u32) -> Vec<[f32; 4]> {
    (0..n as u32)
        .map(|i| {
            let r = flowmc::rng::rand4(seed, i, 0, 0);
            // Every 7th pixel has no samples yet.
            let count = if i % 7 == 0 { 0.0 } else { (1.0 + 100.0 * r[3]).floor() };
            [r[0] * count * 2.0, r[1] * count, (r[2] - 0.5) * count, count]
        })
        .collect()
}

fn assert_close(gpu: &[f32], cpu: &[[f32; 4]], what: &str) {
    assert_eq!(gpu.len(), cpu.len() * 4, "{what}: length");
    for (i, (g, c)) in gpu.chunks_exact(4).zip(cpu).enumerate() {
        for k in 0..4 {
            // Vulkan allows 2.5 ULP for division.
            let tol = 4.0 * f32::EPSILON * c[k].abs().max(1e-30);
            assert!((g[k] - c[k]).abs() <= tol, "{what}: pixel {i} channel {k}: gpu {} cpu {}", g[k], c[k]);
        }
    }
}

#[test]
fn validation_layer_is_really_active() {
    let mut gpu = Gpu::new(BackendRequest::Auto);
    assert!(gpu.ctx().validation_enabled());
    gpu.ctx().provoke_validation_error();
    assert_eq!(gpu.log().errors(), 1, "{:?}", gpu.log().messages());
    assert!(gpu.log().messages()[0].contains("VUID-VkBufferCreateInfo-usage"), "{:?}", gpu.log().messages());
    gpu.expected_errors = 1;
}

#[test]
fn forced_backends_pick_their_shader_variants() {
    for (req, backend) in [(BackendRequest::Bvh, Backend::Bvh), (BackendRequest::Rq, Backend::Rq)] {
        let gpu = Gpu::new(req);
        assert_eq!(gpu.ctx().backend(), backend);
        let p = ComputePipeline::new(gpu.ctx(), "resolve", &[BindingKind::StorageBuffer; 2], 16).unwrap();
        assert_eq!(p.name(), format!("resolve.{backend}"));
    }
}

#[test]
fn auto_backend_follows_the_device_type() {
    let gpu = Gpu::new(BackendRequest::Auto);
    let info = gpu.ctx().info();
    let want = if info.is_cpu() || !info.missing_for_rq.is_empty() { Backend::Bvh } else { Backend::Rq };
    assert_eq!(gpu.ctx().backend(), want, "{}", gpu.ctx().choice().backend_reason);
}

#[test]
fn resolve_matches_cpu_on_both_variants() {
    let gpu = Gpu::new(BackendRequest::Rq);
    let (w, h) = (37, 23);
    let sums = random_sums(w * h, 5);
    for variant in [Backend::Rq, Backend::Bvh] {
        for options in [ResolveOptions::default(), ResolveOptions { scale: 0.7, clamp: true }] {
            let mut acc = Accumulator::with_variant(gpu.ctx(), w as u32, h as u32, variant).unwrap();
            acc.load(&sums).unwrap();
            let t = std::time::Instant::now();
            let (img, report) = acc.resolve(options).unwrap();
            let wall_s = t.elapsed().as_secs_f64();
            assert_eq!((img.width, img.height, img.channels), (w as u32, h as u32, 4));
            assert_close(&img.data, &resolve_cpu(&sums, options), &format!("{variant} {options:?}"));
            assert!(img.data.iter().all(|v| v.is_finite()), "no NaN for pixels without samples");
            assert_eq!(acc.save().unwrap(), sums, "resolve leaves the sums alone");
            if gpu.ctx().info().timestamp_period_ns.is_some() {
                assert_eq!(report.timings.len(), 1);
                assert_eq!(report.timings[0].label, "resolve");
                // GPU time within the submission's own wall time (not just "a few seconds").
                let t = report.timings[0].gpu_ms;
                assert!(t > 0.0 && t <= 1e3 * wall_s + 1.0, "{t} ms GPU in {wall_s} s wall: {:?}", report.timings);
            }
        }
    }
}

#[test]
fn resolve_covers_images_beyond_65535_workgroups() {
    // 2100² pixels = 68 907 groups of 64: the dispatch folds into y.
    let gpu = Gpu::new(BackendRequest::Bvh);
    let (w, h) = (2100u32, 2100u32);
    assert!(groups_1d(w as u64 * h as u64, 64)[1] > 1);
    let sums: Vec<[f32; 4]> = (0..w * h).map(|i| [i as f32, 1.0, 2.0, 2.0]).collect();
    let mut acc = Accumulator::new(gpu.ctx(), w, h).unwrap();
    acc.load(&sums).unwrap();
    let (img, _) = acc.resolve(ResolveOptions::default()).unwrap();
    for (i, p) in img.data.chunks_exact(4).enumerate() {
        assert_eq!(p, [i as f32 / 2.0, 0.5, 1.0, 2.0], "pixel {i}");
    }
}

#[test]
fn fresh_accumulator_is_zero_and_absurd_sizes_are_refused() {
    let gpu = Gpu::new(BackendRequest::Bvh);
    let acc = Accumulator::new(gpu.ctx(), 5, 3).unwrap();
    assert!(acc.save().unwrap().iter().all(|p| *p == [0.0; 4]));
    let (img, _) = acc.resolve(ResolveOptions::default()).unwrap();
    assert!(img.data.iter().all(|v| *v == 0.0));
    for (w, h) in [(0, 10), (10, 0), (20_000, 10)] {
        let e = Accumulator::new(gpu.ctx(), w, h).err().expect("refused");
        assert!(matches!(e, GpuError::Limit(_)) && e.is_user_error(), "{e}");
    }
    let e = Accumulator::new(gpu.ctx(), 16384, 16384).err().expect("over the storage buffer range on lavapipe");
    assert!(e.is_user_error() && e.to_string().contains("16384x16384"), "{e}");
    if gpu.ctx().info().is_cpu() {
        // lavapipe allows 128 MiB a storage buffer: the message says how large an image fits.
        assert!(e.to_string().contains("at most about 2896x2896"), "{e}");
    }
}

#[test]
fn rng_matches_cpu_bit_for_bit_on_both_variants() {
    let gpu = Gpu::new(BackendRequest::Rq);
    let params = RngTestParams { seed: 0xdead_beef, pixel_count: 97, samples: 5, dims: 7 };
    let n = (params.pixel_count * params.samples * params.dims) as u64;
    let mut want = Vec::with_capacity(n as usize);
    for p in 0..params.pixel_count {
        for s in 0..params.samples {
            for d in 0..params.dims {
                want.push(flowmc::rng::rand_u32x4(params.seed, p, s, d / 4)[(d % 4) as usize]);
            }
        }
    }
    for variant in [Backend::Rq, Backend::Bvh] {
        let pipeline =
            ComputePipeline::with_variant(gpu.ctx(), "rng_test", variant, &[BindingKind::StorageBuffer], 16).unwrap();
        let out = Buffer::new(gpu.ctx(), "rng.out", n * 4, MemoryKind::Device, vk::BufferUsageFlags::empty()).unwrap();
        gpu.ctx()
            .submit("rng_test", |rec| {
                rec.dispatch(&pipeline, &[Bind::Buffer(&out)], bytemuck::bytes_of(&params), groups_1d(n, 64))
            })
            .unwrap();
        assert_eq!(out.read_as::<u32>().unwrap(), want, "{variant}");
    }
}

#[test]
fn buffers_round_trip_in_every_memory_kind() {
    let gpu = Gpu::new(BackendRequest::Bvh);
    let data: Vec<u32> = (0..10_000u32).map(|i| i.wrapping_mul(2_654_435_761)).collect();
    for kind in [MemoryKind::Device, MemoryKind::Upload, MemoryKind::Readback] {
        let b = Buffer::from_slice(gpu.ctx(), "round_trip", &data, kind, vk::BufferUsageFlags::empty()).unwrap();
        assert_eq!(b.len(), 40_000);
        assert_eq!(b.read_as::<u32>().unwrap(), data, "{kind:?}");
    }
    let mut empty = Buffer::new(gpu.ctx(), "empty", 0, MemoryKind::Device, vk::BufferUsageFlags::empty()).unwrap();
    assert!(empty.is_empty() && empty.read().unwrap().is_empty());
    empty.write(&[]).unwrap();
    assert!(empty.write(&[1, 2, 3]).is_err(), "writing past the end is an error");
}

#[test]
fn misuse_is_an_error_not_a_fault() {
    let gpu = Gpu::new(BackendRequest::Bvh);
    let p = ComputePipeline::new(gpu.ctx(), "resolve", &[BindingKind::StorageBuffer; 2], 16).unwrap();
    let b = Buffer::new(gpu.ctx(), "b", 64, MemoryKind::Device, vk::BufferUsageFlags::empty()).unwrap();
    let push = [0u8; 16];
    let r = gpu.ctx().submit("bad bindings", |rec| rec.dispatch(&p, &[Bind::Buffer(&b)], &push, [1, 1, 1]));
    assert!(r.unwrap_err().to_string().contains("takes 2 bindings"));
    let r = gpu
        .ctx()
        .submit("bad push", |rec| rec.dispatch(&p, &[Bind::Buffer(&b), Bind::Buffer(&b)], &push[..8], [1, 1, 1]));
    assert!(r.unwrap_err().to_string().contains("push constants"));
    let r = gpu.ctx().submit("too many groups", |rec| {
        rec.dispatch(&p, &[Bind::Buffer(&b), Bind::Buffer(&b)], &push, [u32::MAX, 1, 1])
    });
    assert!(matches!(r, Err(GpuError::Limit(_))));
    assert!(ComputePipeline::new(gpu.ctx(), "no_such_shader", &[], 0).is_err());
    let huge = gpu.ctx().info().max_storage_buffer_range as u64 + 1;
    assert!(matches!(
        Buffer::new(gpu.ctx(), "huge", huge, MemoryKind::Device, vk::BufferUsageFlags::empty()),
        Err(GpuError::Limit(_))
    ));
}

#[test]
fn leaked_objects_are_reported_at_device_destruction() {
    // The same check every GPU test runs when its context is dropped: here an
    // object is leaked on purpose and the layer must say so.
    let options = flowmc::gpu::ContextOptions { validation: true, ..Default::default() };
    let ctx = flowmc::gpu::Context::new(&options).unwrap();
    let log = ctx.validation().clone();
    ctx.leak_buffer_for_test();
    assert_eq!(log.errors(), 0);
    drop(ctx);
    assert!(log.errors() >= 1, "no leak report: {:?}", log.messages());
    assert!(log.messages().iter().any(|m| m.contains("VkBuffer")), "{:?}", log.messages());
}
