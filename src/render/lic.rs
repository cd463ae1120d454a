//! Line integral convolution (Cabral & Leedom 1993), the baseline the
//! paper compares against, as a [`Pass`] of the render runner
//! (glsl/lic.comp; the CPU reference is `reference::lic`). One sample per
//! pixel: LIC is deterministic, so the runner runs one pass over the rows.
//!
//! The field reaches the GPU sampled at the image's pixel centres, in pixel
//! units, for every kind of field (analytic, expression and grid): one code
//! path, and a streamline advances at most a pixel between lookups, so
//! pixel spacing resolves all the image can show; a grid coarser than the
//! image is interpolated by its own bilinear sampler on the host first.
//! Where the field is undefined the sample is NaN and streamlines stop.
//!
//! The noise texture is white noise from `rand`'s `StdRng` under the seed:
//! the GPU only reads it, so it need not come from the counter hash.

use std::sync::Arc;

use ash::vk;
use glam::DVec2;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::field::VectorField;
use crate::gpu::shared::{LIC_FLAG_HANN, LIC_FLAG_SPEED, LicParams};
use crate::gpu::{Bind, BindingKind, Buffer, ComputePipeline, Context, GpuError, GpuResult, MemoryKind, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::runner::{Batch, Pass};

/// The LIC kernel over its 2L + 1 samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    Box,
    Hann,
}

/// The `[lic]` settings: the scene section itself, with its defaults and
/// one range check ([`LicSettings::check`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LicSettings {
    /// Kernel half-length L in pixels (2L + 1 samples one pixel apart).
    pub length: u32,
    pub kernel: Kernel,
    /// Scale each pixel by its speed over the largest speed in the image.
    pub speed: bool,
}

impl Default for LicSettings {
    fn default() -> Self {
        LicSettings { length: 20, kernel: Kernel::Box, speed: false }
    }
}

impl LicSettings {
    pub fn check(&self) -> Result<(), String> {
        if !(1..=1000).contains(&self.length) {
            return Err(format!("[lic] length = {}: must be in [1, 1000] pixels", self.length));
        }
        Ok(())
    }
}

/// The inputs of lic.comp, also what the CPU reference reads.
#[derive(Clone, Debug)]
pub struct LicInput {
    pub width: u32,
    pub height: u32,
    /// Per pixel centre (row 0 at the top), the field in pixel units with y
    /// down; NaN where undefined.
    pub field: Vec<[f32; 2]>,
    pub noise: Vec<f32>,
    pub min_speed: f32,
    pub max_speed: f32,
}

impl LicInput {
    /// Samples `field` at the pixel centres of a `size` image and draws the
    /// noise from `seed`.
    pub fn new(field: &dyn VectorField, size: [u32; 2], seed: u32) -> LicInput {
        let d = field.domain();
        let (w, h) = (size[0] as usize, size[1] as usize);
        let (sx, sy) = (w as f64 / d.width(), h as f64 / d.height());
        let mut out = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                let p = DVec2::new(d.xmin + (i as f64 + 0.5) / sx, d.ymax - (j as f64 + 0.5) / sy);
                match field.sample(p).filter(|v| v.is_finite()) {
                    Some(v) => out.push([(v.x * sx) as f32, (-v.y * sy) as f32]),
                    None => out.push([f32::NAN; 2]),
                }
            }
        }
        // Critical points: 1e-4 of the median speed in pixel units.
        let mut speeds: Vec<f32> =
            out.iter().map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt()).filter(|s| s.is_finite()).collect();
        speeds.sort_by(f32::total_cmp);
        let min_speed = speeds.get(speeds.len() / 2).map_or(f32::MIN_POSITIVE, |m| (m * 1e-4).max(f32::MIN_POSITIVE));
        let max_pixel_speed = speeds.last().copied().unwrap_or(0.0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed as u64 ^ 0x4c49_435f_4e4f_4953);
        let noise = (0..w * h).map(|_| rng.random::<f32>()).collect();
        LicInput {
            width: size[0],
            height: size[1],
            field: out,
            noise,
            min_speed,
            max_speed: max_pixel_speed.max(f32::MIN_POSITIVE),
        }
    }

    fn params(&self, settings: &LicSettings) -> LicParams {
        let mut flags = 0;
        if settings.kernel == Kernel::Hann {
            flags |= LIC_FLAG_HANN;
        }
        if settings.speed {
            flags |= LIC_FLAG_SPEED;
        }
        LicParams {
            width: self.width,
            height: self.height,
            row0: 0,
            rows: self.height,
            half_length: settings.length,
            flags,
            min_speed: self.min_speed,
            max_speed: self.max_speed,
            field: [0; 2],
            noise: [0; 2],
        }
    }
}

pub struct LicPass {
    pipeline: ComputePipeline,
    /// Kept alive for the addresses in `params`.
    _field: Buffer,
    _noise: Buffer,
    params: LicParams,
    settings: LicSettings,
}

impl LicPass {
    pub fn new(ctx: &Arc<Context>, input: &LicInput, settings: &LicSettings) -> GpuResult<LicPass> {
        let field =
            Buffer::from_slice(ctx, "lic.field", &input.field, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        let noise =
            Buffer::from_slice(ctx, "lic.noise", &input.noise, MemoryKind::Device, vk::BufferUsageFlags::empty())?;
        let pipeline = ComputePipeline::new(
            ctx,
            "lic",
            &[BindingKind::StorageBuffer; 2],
            std::mem::size_of::<LicParams>() as u32,
        )?;
        let params =
            LicParams { field: field.shader_address()?, noise: noise.shader_address()?, ..input.params(settings) };
        Ok(LicPass { pipeline, _field: field, _noise: noise, params, settings: *settings })
    }
}

impl Pass for LicPass {
    fn name(&self) -> &'static str {
        "lic"
    }

    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()> {
        if (acc.width(), acc.height()) != (self.params.width, self.params.height) {
            return Err(GpuError::Internal("lic: accumulator size differs from the pass's".into()));
        }
        // Deterministic: one sample a pixel; later sample ranges add nothing.
        if batch.s0 > 0 {
            return Ok(());
        }
        let params = LicParams { row0: batch.row0, rows: batch.rows, ..self.params };
        rec.time("lic", |rec| {
            rec.dispatch(
                &self.pipeline,
                &[Bind::Buffer(acc.sum()), Bind::Buffer(acc.sum2())],
                bytemuck::bytes_of(&params),
                [self.params.width.div_ceil(8), batch.rows.div_ceil(8), 1],
            )
        })
    }

    fn encoding(&self) -> Encoding {
        Encoding::Display
    }

    fn channels(&self) -> u32 {
        1
    }

    fn stats(&self) -> serde_json::Value {
        serde_json::json!({
            "length": self.settings.length,
            "kernel": self.settings.kernel,
            "speed": self.settings.speed,
            "taps": 2 * self.settings.length + 1,
        })
    }
}
