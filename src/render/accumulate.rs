//! Progressive accumulation: every pass adds its samples into one float32
//! buffer per image, per pixel (sum of values in rgb, number of samples in
//! w), and a second one with the sum of squared sample values (the mean of
//! a sample's channels, squared), for the per-pixel error estimate that
//! `--target-error` and the stats report; `resolve.comp` turns the sums
//! into the mean image. Keeping sums and counts
//! (not means) makes a render resumable and shardable: sums of two runs with
//! disjoint sample ranges add up to the sum of one run over both.

use std::sync::Arc;

use ash::vk;

use crate::gpu::shared::{RESOLVE_FLAG_CLAMP, ResolveParams};
use crate::gpu::{
    Backend, Bind, BindingKind, Buffer, ComputePipeline, Context, GpuError, GpuResult, MemoryKind, SubmitReport,
    groups_1d,
};
use crate::raster::Raster;

/// Workgroup size of resolve.comp.
pub const RESOLVE_LOCAL: u32 = 64;
/// The largest image side flowmc accepts (a 16384² RGBA float sum is 4 GiB).
pub const MAX_SIDE_PX: u32 = 16384;

/// How to turn sums into an image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResolveOptions {
    pub scale: f32,
    pub clamp: bool,
}

impl Default for ResolveOptions {
    fn default() -> Self {
        ResolveOptions { scale: 1.0, clamp: false }
    }
}

/// The accumulation buffer of one image and the resolve pipeline.
pub struct Accumulator {
    width: u32,
    height: u32,
    sum: Buffer,
    sum2: Buffer,
    resolved: Buffer,
    pipeline: ComputePipeline,
}

impl Accumulator {
    /// A zeroed accumulator for a `width`×`height` image.
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> GpuResult<Accumulator> {
        Self::with_variant(ctx, width, height, ctx.backend())
    }

    /// The same with an explicit shader variant (tests run both).
    pub fn with_variant(ctx: &Arc<Context>, width: u32, height: u32, variant: Backend) -> GpuResult<Accumulator> {
        if width == 0 || height == 0 || width > MAX_SIDE_PX || height > MAX_SIDE_PX {
            return Err(GpuError::Limit(format!(
                "image size {width}x{height}: each side must be 1..={MAX_SIDE_PX} pixels"
            )));
        }
        let bytes = width as u64 * height as u64 * 16;
        let max = ctx.info().max_storage_buffer_range as u64;
        if bytes > max {
            let side = ((max / 16) as f64).sqrt().floor() as u64;
            return Err(GpuError::Limit(format!(
                "image size {width}x{height}: its accumulation buffer needs {} MiB, more than the {} MiB this device \
                 allows in one storage buffer (at most about {side}x{side} pixels here)",
                bytes >> 20,
                max >> 20
            )));
        }
        let sum = Buffer::new(ctx, "accum.sum", bytes, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        let sum2 = Buffer::new(ctx, "accum.sum2", bytes / 4, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        let resolved = Buffer::new(ctx, "accum.resolved", bytes, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        let pipeline = ComputePipeline::with_variant(
            ctx,
            "resolve",
            variant,
            &[BindingKind::StorageBuffer, BindingKind::StorageBuffer],
            std::mem::size_of::<ResolveParams>() as u32,
        )?;
        let acc = Accumulator { width, height, sum, sum2, resolved, pipeline };
        acc.sum.context().submit("accum.clear", |rec| {
            rec.zero_buffer(&acc.sum);
            rec.zero_buffer(&acc.sum2);
            Ok(())
        })?;
        Ok(acc)
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The sum buffer passes write into: `vec4` per pixel, row 0 at the top.
    pub fn sum(&self) -> &Buffer {
        &self.sum
    }

    /// The sums of squares passes write into: one `float` per pixel.
    pub fn sum2(&self) -> &Buffer {
        &self.sum2
    }

    /// The sums of squares, one per pixel.
    pub fn save_squares(&self) -> GpuResult<Vec<f32>> {
        self.sum2.read_as()
    }

    /// The mean over pixels of the standard error of each pixel's mean
    /// (pixels with fewer than two samples count as 0), from the sums.
    pub fn mean_std_error(&self) -> GpuResult<f64> {
        Ok(mean_std_error(&self.save()?, &self.save_squares()?))
    }

    /// Replaces the sums (resuming from a checkpoint).
    pub fn load(&mut self, sums: &[[f32; 4]]) -> GpuResult<()> {
        if sums.len() != self.width as usize * self.height as usize {
            return Err(GpuError::Internal(format!("{} sums for a {}x{} image", sums.len(), self.width, self.height)));
        }
        self.sum.write(bytemuck::cast_slice(sums))
    }

    /// Replaces the sums of squares (resuming from a checkpoint).
    pub fn load_squares(&mut self, sums2: &[f32]) -> GpuResult<()> {
        if sums2.len() != self.width as usize * self.height as usize {
            return Err(GpuError::Internal(format!(
                "{} squares for a {}x{} image",
                sums2.len(),
                self.width,
                self.height
            )));
        }
        self.sum2.write(bytemuck::cast_slice(sums2))
    }

    /// The sums (for a checkpoint, or to merge shards).
    pub fn save(&self) -> GpuResult<Vec<[f32; 4]>> {
        self.sum.read_as()
    }

    /// The mean image as RGBA (A = sample count), and the GPU timing.
    pub fn resolve(&self, options: ResolveOptions) -> GpuResult<(Raster, SubmitReport)> {
        let params = ResolveParams {
            width: self.width,
            height: self.height,
            scale: options.scale,
            flags: if options.clamp { RESOLVE_FLAG_CLAMP } else { 0 },
        };
        let n = self.width as u64 * self.height as u64;
        let report = self.sum.context().submit("resolve", |rec| {
            rec.time("resolve", |rec| {
                rec.dispatch(
                    &self.pipeline,
                    &[Bind::Buffer(&self.sum), Bind::Buffer(&self.resolved)],
                    bytemuck::bytes_of(&params),
                    groups_1d(n, RESOLVE_LOCAL),
                )
            })
        })?;
        let data: Vec<f32> = self.resolved.read_as()?;
        Ok((Raster { width: self.width, height: self.height, channels: 4, data }, report))
    }
}

/// Per pixel: the sample mean of the channels' mean, and the standard error
/// of that mean (0 with fewer than two samples), from sums and sums of
/// squares.
pub fn pixel_mean_and_error(sum: [f32; 4], sum2: f32) -> (f64, f64) {
    let n = sum[3] as f64;
    if n <= 0.0 {
        return (0.0, 0.0);
    }
    let m = (sum[0] as f64 + sum[1] as f64 + sum[2] as f64) / (3.0 * n);
    if n < 2.0 {
        return (m, 0.0);
    }
    let var = ((sum2 as f64 / n - m * m) * n / (n - 1.0)).max(0.0);
    (m, (var / n).sqrt())
}

/// The mean over pixels of [`pixel_mean_and_error`]'s standard error.
pub fn mean_std_error(sums: &[[f32; 4]], sums2: &[f32]) -> f64 {
    if sums.is_empty() {
        return 0.0;
    }
    sums.iter().zip(sums2).map(|(s, &q)| pixel_mean_and_error(*s, q).1).sum::<f64>() / sums.len() as f64
}

/// The CPU reference of resolve.comp.
pub fn resolve_cpu(sums: &[[f32; 4]], options: ResolveOptions) -> Vec<[f32; 4]> {
    sums.iter()
        .map(|s| {
            let mut m = if s[3] > 0.0 { [s[0] / s[3], s[1] / s[3], s[2] / s[3]] } else { [0.0; 3] };
            for v in &mut m {
                *v *= options.scale;
                if options.clamp {
                    *v = v.clamp(0.0, 1.0);
                }
            }
            [m[0], m[1], m[2], s[3]]
        })
        .collect()
}
