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
//! The noise texture is white noise from the counter hash (rng.rs) of
//! (seed, pixel) in a block of its own ([`noise_value`]): a pure function
//! that this crate owns, so a seed means the same picture in every version
//! (`rand`'s `StdRng`, used before, promises no stable stream).
//!
//! Direction (`kernel = "ramp"`, `noise = "sparse"`): oriented LIC
//! (Wegenkittl, Gröller & Purgathofer 1997). The kernel takes upstream
//! samples only, weighted (k + 1)/(L + 1) at k pixels upstream, over sparse
//! droplets (a pixel is 1 with probability `density`, else 0): each droplet
//! smears into a streak L pixels downstream of it that brightens toward its
//! head and ends there, so the streaks point the way the flow goes. On
//! white noise the ramp only blurs; the droplets are what shows it.

use std::sync::Arc;

use ash::vk;
use serde::{Deserialize, Serialize};

use crate::field::VectorField;
use crate::gpu::shared::{LIC_FLAG_HANN, LIC_FLAG_RAMP, LIC_FLAG_SPEED, LIC_FLAG_WRAP_X, LIC_FLAG_WRAP_Y, LicParams};
use crate::gpu::{Bind, BindingKind, Buffer, ComputePipeline, Context, GpuError, GpuResult, MemoryKind, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::method::MethodStats;
use crate::render::runner::{Batch, Pass, RunReport};

/// The LIC kernel over its 2L + 1 samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    Box,
    Hann,
    /// Oriented LIC: upstream samples only, rising toward the pixel's
    /// farthest (see the module doc).
    Ramp,
}

/// The LIC input texture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Noise {
    /// Uniform white noise in [0, 1) per pixel.
    #[default]
    White,
    /// Droplets: 1 with probability `density`, else 0 (oriented LIC).
    Sparse,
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
    pub noise: Noise,
    /// The share of droplet pixels of sparse noise.
    pub density: f64,
}

impl Default for LicSettings {
    fn default() -> Self {
        LicSettings { length: 20, kernel: Kernel::Box, speed: false, noise: Noise::White, density: 0.03 }
    }
}

impl LicSettings {
    pub fn check(&self) -> Result<(), String> {
        if !(1..=1000).contains(&self.length) {
            return Err(format!("[lic] length = {}: must be in [1, 1000] pixels", self.length));
        }
        if !(self.density.is_finite() && self.density > 0.0 && self.density <= 0.5) {
            return Err(format!("[lic] density = {}: must be in (0, 0.5]", self.density));
        }
        Ok(())
    }
}

/// lic.comp's workgroup size (`local_size_x`, `local_size_y`; tests/it/layout.rs
/// reads it from the SPIR-V).
pub const LIC_GROUP: [u32; 2] = [8, 8];

/// The counter hash's dimension block of LIC's noise ("LICN"): no pass
/// draws from it, so the noise is independent of every other stream.
const NOISE_BLOCK: u32 = 0x4c49_434e;

/// The noise of pixel `pixel` (row-major index) under `seed`, in [0, 1).
pub(crate) fn noise_value(seed: u32, pixel: u32) -> f32 {
    crate::rng::rand4(seed, pixel, 0, NOISE_BLOCK)[0]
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
    /// The field's periodic axes: streamlines and lookups wrap there.
    pub periodic: [bool; 2],
}

impl LicInput {
    /// Samples `field` at the pixel centres of a `size` image and draws the
    /// noise from `seed`.
    pub fn new(field: &dyn VectorField, size: [u32; 2], seed: u32) -> LicInput {
        let d = field.domain();
        let (w, h) = (size[0] as usize, size[1] as usize);
        let (sx, sy) = (w as f64 / d.width(), h as f64 / d.height());
        let mut out = Vec::with_capacity(w * h);
        let xs: Vec<f64> = (0..w).map(|i| d.xmin + (i as f64 + 0.5) / sx).collect();
        // Pixel rows run down from ymax; the lattice's rows run up.
        let ys: Vec<f64> = (0..h).rev().map(|j| d.ymax - (j as f64 + 0.5) / sy).collect();
        let lattice = field.sample_lattice(&xs, &ys);
        for j in 0..h {
            for v in &lattice[(h - 1 - j) * w..(h - j) * w] {
                match v.filter(|v| v.is_finite()) {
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
        let noise = (0..(w * h) as u32).map(|p| noise_value(seed, p)).collect();
        LicInput {
            width: size[0],
            height: size[1],
            field: out,
            noise,
            min_speed,
            max_speed: max_pixel_speed.max(f32::MIN_POSITIVE),
            periodic: field.periodic(),
        }
    }

    /// The input with `settings`' noise: white as drawn, or its droplets.
    pub fn with_noise(mut self, settings: &LicSettings) -> LicInput {
        if settings.noise == Noise::Sparse {
            let p = settings.density as f32;
            self.noise.iter_mut().for_each(|n| *n = if *n < p { 1.0 } else { 0.0 });
        }
        self
    }

    fn params(&self, settings: &LicSettings) -> LicParams {
        let mut flags = 0;
        match settings.kernel {
            Kernel::Hann => flags |= LIC_FLAG_HANN,
            Kernel::Ramp => flags |= LIC_FLAG_RAMP,
            Kernel::Box => {}
        }
        if settings.speed {
            flags |= LIC_FLAG_SPEED;
        }
        if self.periodic[0] {
            flags |= LIC_FLAG_WRAP_X;
        }
        if self.periodic[1] {
            flags |= LIC_FLAG_WRAP_Y;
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

/// The figures of a LIC render (the stats' per-method object).
#[derive(Clone, Debug, Serialize)]
pub struct LicFigures {
    pub length: u32,
    pub kernel: Kernel,
    pub speed: bool,
    /// Samples of the convolution: 2 length + 1.
    pub taps: u32,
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
        let params = LicParams { row0: batch.row0, rows: batch.rows, ..self.params };
        rec.time("lic", |rec| {
            rec.dispatch(
                &self.pipeline,
                &[Bind::Buffer(acc.sum()), Bind::Buffer(acc.sum2())],
                bytemuck::bytes_of(&params),
                [self.params.width.div_ceil(LIC_GROUP[0]), batch.rows.div_ceil(LIC_GROUP[1]), 1],
            )
        })
    }

    fn encoding(&self) -> Encoding {
        Encoding::Display
    }

    fn channels(&self) -> u32 {
        1
    }

    /// Deterministic: one sample a pixel is the image.
    fn max_spp(&self) -> u32 {
        1
    }

    fn stats(&self, _run: &RunReport) -> MethodStats {
        let s = self.settings;
        MethodStats::Lic(LicFigures { length: s.length, kernel: s.kernel, speed: s.speed, taps: 2 * s.length + 1 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_a_pinned_pure_function_of_seed_and_pixel() {
        // Pinned: a change of generator (or of its block) changes every LIC
        // image made so far, and fails here first.
        let first: Vec<f32> = (0..4).map(|p| noise_value(1, p)).collect();
        assert_eq!(first, PINNED, "LIC noise for seed 1 changed: {first:?}");
        assert_ne!(noise_value(2, 0), noise_value(1, 0));
        // White noise: uniform mean and variance, neighbours uncorrelated.
        let n = 1 << 16;
        let v: Vec<f64> = (0..n).map(|p| noise_value(7, p) as f64).collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        let cov = v.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n - 1) as f64;
        // Standard errors at n = 65536: mean 0.0011, variance 0.0003.
        assert!((mean - 0.5).abs() < 0.006, "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.0015, "variance {var}");
        assert!((cov / var).abs() < 0.02, "lag-1 correlation {}", cov / var);
    }

    const PINNED: [f32; 4] = [0.13909036, 0.0972538, 0.78167045, 0.6935262];
}
