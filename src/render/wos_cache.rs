//! Method 1 with reuse across pixels: mean value caching for transmissive
//! diffusion curves (`[wos] cache = "mean-value"`), a [`Pass`] of the
//! render runner. Every walk's balls lend its value to the pixels inside
//! them through the disk's Poisson kernel; heights are stratified per
//! round, one height per stratum for all pixels, so a ball only lends at
//! the height it is free at. The estimator, and why it has this shape, is
//! documented with its CPU reference, `reference::wos_cache`; the shader is
//! `glsl/wos_cache.comp`. Written here: no crate implements WoS caching
//! (Zombie, the C++ library of Sawhney et al., has boundary value caching
//! for its own geometry types only).
//!
//! A sample of this pass is a round: K stratum passes over the whole image
//! (a ball lends across rows), so a batch is always every row, and its
//! standard error comes from the scatter of the rounds.

use std::sync::Arc;

use ash::vk;

use crate::gpu::queries::{SegmentScene, scene_binding_kinds};
use crate::gpu::shared::{WOS_CACHE_RESOLVE, WOS_CACHE_WALK, WosCacheParams, WosCounters};
use crate::gpu::{
    Bind, BindingKind, Buffer, ComputePipeline, Context, GpuError, GpuResult, MemoryKind, Recorder, groups_1d,
};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::method::MethodStats;
use crate::render::runner::{Batch, Pass, RunReport, persistent_groups};
use crate::render::wos::{WosCache, WosFigures, WosSettings, boundary_scene, step_shrink};
use crate::streamlines::Streamlines;

/// wos_cache.comp's workgroup size.
pub const CACHE_LOCAL: u32 = 64;

pub struct WosCachePass {
    pipeline: ComputePipeline,
    scene: SegmentScene,
    cache: Buffer,
    round: Buffer,
    counters: Buffer,
    params: WosCacheParams,
    h_max: f32,
    transmissive: bool,
    size: [u32; 2],
    steps: u64,
    limited: u64,
    walks: u64,
    lends: u64,
    figures: WosFigures,
}

impl WosCachePass {
    /// Uploads the boundary of `lines` for a `size` image; `d_sep` is in
    /// domain units (the default R is twice it).
    pub fn new(
        ctx: &Arc<Context>,
        lines: &Streamlines,
        size: [u32; 2],
        settings: &WosSettings,
        d_sep: f64,
        seed: u32,
    ) -> Result<WosCachePass, crate::Error> {
        let (scene, segments, radius) = boundary_scene(ctx, lines, settings, d_sep)?;
        let k = scene_binding_kinds(ctx.backend());
        let sb = BindingKind::StorageBuffer;
        let pipeline = ComputePipeline::new(
            ctx,
            "wos_cache",
            &[k[0], k[1], sb, sb, sb, sb, sb],
            std::mem::size_of::<WosCacheParams>() as u32,
        )?;
        let pixels = size[0] as u64 * size[1] as u64;
        let storage = vk::BufferUsageFlags::empty();
        let cache = Buffer::new(ctx, "wos_cache.sums", 16 * pixels, MemoryKind::Device, storage)?;
        let round = Buffer::new(ctx, "wos_cache.round", 4 * pixels, MemoryKind::Device, storage)?;
        let counters = Buffer::new(
            ctx,
            "wos_cache.counters",
            std::mem::size_of::<WosCounters>() as u64,
            MemoryKind::Device,
            storage,
        )?;
        let d = lines.domain;
        let epsilon = settings.epsilon * d.width();
        let params = WosCacheParams {
            width: size[0],
            height: size[1],
            seed,
            max_steps: settings.max_steps,
            epsilon: epsilon as f32,
            shrink: step_shrink(&d, epsilon) as f32,
            reach: settings.reach as f32,
            strata: settings.strata,
            domain: [d.xmin as f32, d.ymin as f32, d.xmax as f32, d.ymax as f32],
            flags: crate::render::wos::wrap_flags(lines),
            ..Default::default()
        };
        let figures = WosFigures {
            epsilon,
            radius_cap: radius as f64,
            max_steps: settings.max_steps,
            transmissive: settings.transmissive,
            sampler: "independent",
            cache: WosCache::MeanValue.name(),
            strata: Some(settings.strata),
            reach: Some(settings.reach),
            segments,
            lines: lines.lines.len(),
            max_fade: scene.max_fade,
            ..Default::default()
        };
        let h_max = scene.max_fade;
        Ok(WosCachePass {
            pipeline,
            scene,
            cache,
            round,
            counters,
            params,
            h_max,
            transmissive: settings.transmissive,
            size,
            steps: 0,
            limited: 0,
            walks: 0,
            lends: 0,
            figures,
        })
    }

    /// The walk height of stratum `k` of round `s`: (k + ξ) / K · max_fade,
    /// ξ from the host copy of the shaders' hash (pixel u32::MAX); −1
    /// where every curve point is closed.
    pub fn height(&self, s: u32, k: u32) -> f32 {
        if !self.transmissive {
            return -1.0;
        }
        let xi = crate::rng::rand4(self.params.seed, u32::MAX, s, k)[0];
        let h = (k as f32 + xi) / self.params.strata as f32 * self.h_max;
        h.min(self.h_max * (1.0 - f32::EPSILON))
    }

    /// Every pixel's point in pass `n` (round × strata + stratum), in
    /// pixels from its corner: the R2 sequence (Roberts 2018: the additive
    /// recurrence of the plastic number, low discrepancy in 2D for any run
    /// of consecutive passes) from a random start. A pixel's points then
    /// cover it evenly, so the pixels a curve crosses get their box filter
    /// with far less noise than from independent points (all pixels share
    /// the point: the lending needs no random number per pixel).
    pub fn jitter(&self, n: u32) -> [f32; 2] {
        const G: f64 = 1.324_717_957_244_746;
        let [ox, oy, ..] = crate::rng::rand4(self.params.seed, u32::MAX - 1, 0, 0);
        let t = n as f64;
        [((ox as f64 + t / G).fract()) as f32, ((oy as f64 + t / (G * G)).fract()) as f32]
    }

    /// The figures so far.
    pub fn figures(&self) -> WosFigures {
        let mut f = self.figures.clone();
        f.walks = self.walks;
        if self.walks > 0 {
            f.mean_steps = self.steps as f64 / self.walks as f64;
            f.step_limit_fraction = self.limited as f64 / self.walks as f64;
            f.lends_per_walk = Some(self.lends as f64 / self.walks as f64);
        }
        f
    }
}

impl Pass for WosCachePass {
    fn name(&self) -> &'static str {
        "wos_cache"
    }

    fn whole_image(&self) -> bool {
        true
    }

    fn parts(&self) -> u32 {
        self.params.strata
    }

    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()> {
        if [acc.width(), acc.height()] != self.size {
            return Err(GpuError::Internal("wos_cache: accumulator size differs from the pass's".into()));
        }
        if batch.row0 != 0 || batch.rows != self.size[1] {
            return Err(GpuError::Internal("wos_cache: a batch must cover every row".into()));
        }
        if batch.part.is_some_and(|p| p >= self.params.strata || batch.s1 != batch.s0 + 1) {
            return Err(GpuError::Internal("wos_cache: a part names one stratum of one round".into()));
        }
        let pixels = self.size[0] as u64 * self.size[1] as u64;
        let groups = groups_1d(pixels, CACHE_LOCAL);
        let lanes = persistent_groups(rec.ctx, pixels);
        rec.zero_buffer(&self.counters);
        // A round's sums start at zero; its later parts add to them.
        if batch.part.unwrap_or(0) == 0 {
            rec.zero_buffer(&self.cache);
            rec.zero_buffer(&self.round);
        }
        let [b0, b1] = self.scene.binds();
        let binds = [
            b0,
            b1,
            Bind::Buffer(acc.sum()),
            Bind::Buffer(acc.sum2()),
            Bind::Buffer(&self.cache),
            Bind::Buffer(&self.round),
            Bind::Buffer(&self.counters),
        ];
        let strata = self.params.strata;
        let ks = batch.part.map_or(0..strata, |p| p..p + 1);
        rec.time("wos_cache", |rec| {
            for s in batch.s0..batch.s1 {
                for k in ks.clone() {
                    let walk = WosCacheParams {
                        h: self.height(s, k),
                        jitter: self.jitter(s.wrapping_mul(strata).wrapping_add(k)),
                        pass_index: s.wrapping_mul(strata).wrapping_add(k),
                        mode: WOS_CACHE_WALK,
                        last: (k + 1 == strata) as u32,
                        ..self.params
                    };
                    rec.dispatch(&self.pipeline, &binds, bytemuck::bytes_of(&walk), lanes)?;
                    let resolve = WosCacheParams { mode: WOS_CACHE_RESOLVE, ..walk };
                    rec.dispatch(&self.pipeline, &binds, bytemuck::bytes_of(&resolve), groups)?;
                }
            }
            Ok(())
        })
    }

    fn after_batch(&mut self) -> GpuResult<()> {
        let c = self.counters.read_as::<WosCounters>()?.first().copied().unwrap_or_default();
        self.walks += c.walks as u64;
        self.steps += c.steps_lo as u64 | (c.steps_hi as u64) << 32;
        self.limited += c.limited as u64;
        self.lends += c.slots_lo as u64 | (c.slots_hi as u64) << 32;
        Ok(())
    }

    fn encoding(&self) -> Encoding {
        Encoding::Display
    }

    fn channels(&self) -> u32 {
        1
    }

    fn reset_counters(&mut self) {
        (self.walks, self.steps, self.limited, self.lends) = (0, 0, 0, 0);
    }

    fn stats(&self, _run: &RunReport) -> MethodStats {
        MethodStats::Wos(self.figures())
    }
}
