//! The path tracer as a [`Pass`] of the render runner: the strips on the
//! GPU (segment prisms under a quantized BVH on the bvh backend, triangles
//! under an acceleration structure on rq) and glsl/pt.comp's persistent
//! kernel over them.

use std::sync::Arc;

use serde::Serialize;

use super::material::MaterialWords;
use super::scene::StripScene;
use super::settings::{LIGHT_SCALE, LIGHT_Z, LightSampling, PtSettings, Sampler};
use crate::geometry::strips::{Frame, StripMesh};
use crate::gpu::queries::device_buffer;
use crate::gpu::shared::{PT_FLAG_AREA_SAMPLING, PT_FLAG_INDEPENDENT, PtCounters, PtParams};
use crate::gpu::{Buffer, Context, GpuResult, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::kernel::PersistentKernel;
use crate::render::method::MethodStats;
use crate::render::runner::{Batch, Pass, RunReport};
use crate::streamlines::{MAX_HEIGHT, Streamlines};

/// How far (a fraction of the domain's longer side) strips are copied
/// across the borders of a periodic domain: rays from the ground that far
/// beyond a border reach the tallest strips' height (0.05 of the side) at
/// elevations down to 18°, so shadows and occlusion cross the seam.
pub const PERIODIC_MARGIN: f64 = 0.15;

/// The strip scene of `lines` with `settings`: heights mapped onto the
/// `[pt] height` range, half-width in the rescaled frame; over a periodic
/// domain with the strips' copies across its borders.
pub fn strip_mesh(lines: &Streamlines, settings: &PtSettings, d_sep: f64) -> StripMesh {
    let frame = Frame::of(&lines.domain);
    let [lo, hi] = settings.height;
    let d = lines.domain;
    let margin = PERIODIC_MARGIN * d.width().max(d.height());
    let mut mapped = crate::streamlines::periodic::with_copies(lines, margin).into_owned();
    for l in &mut mapped.lines {
        l.height = lo + (hi - lo) * (l.height / MAX_HEIGHT).clamp(0.0, 1.0);
    }
    StripMesh::build(&mapped, settings.half_width * d_sep * frame.scale)
}

/// The figures of a path-tracing run (the stats' per-method object).
#[derive(Clone, Debug, Default, Serialize)]
pub struct PtFigures {
    pub paths: u64,
    /// Rays traced against the strips (closest hit and shadow).
    pub rays: u64,
    /// Surface interactions per path.
    pub mean_depth: f64,
    pub rays_per_s: f64,
    pub triangles: usize,
    pub lines: usize,
    pub material: &'static str,
    pub max_depth: u32,
    pub light_sampling: &'static str,
    pub sampler: &'static str,
}

pub struct PtPass {
    kernel: PersistentKernel<PtParams, PtCounters>,
    scene: StripScene,
    _table: Buffer,
    params: PtParams,
    paths: u64,
    rays: u64,
    vertices: u64,
    figures: PtFigures,
}

impl PtPass {
    /// Uploads the strips of `lines` for a `size` image; `d_sep` is in
    /// domain units.
    pub fn new(
        ctx: &Arc<Context>,
        lines: &Streamlines,
        size: [u32; 2],
        settings: &PtSettings,
        d_sep: f64,
        seed: u32,
    ) -> Result<PtPass, crate::Error> {
        let mesh = strip_mesh(lines, settings, d_sep);
        if mesh.triangles.is_empty() {
            return Err(crate::Error::Input(format!(
                "pt: no strips to render ({} streamlines, none with two points)",
                lines.lines.len()
            )));
        }
        PtPass::with_mesh(ctx, &mesh, Frame::of(&lines.domain), size, settings, seed, lines.lines.len())
    }

    /// As [`PtPass::new`] with the mesh given (tests: no strips at all).
    pub fn with_mesh(
        ctx: &Arc<Context>,
        mesh: &StripMesh,
        frame: Frame,
        size: [u32; 2],
        settings: &PtSettings,
        seed: u32,
        line_count: usize,
    ) -> Result<PtPass, crate::Error> {
        settings.check().map_err(crate::Error::Input)?;
        let scene = StripScene::new(ctx, mesh)?;
        let words = MaterialWords::of(settings);
        let table = device_buffer(ctx, "pt.table", &words.table)?;
        let kernel = PersistentKernel::new(ctx, "pt", size)?;
        let top = mesh.positions.iter().fold(0.0f32, |m, p| m.max(p[2]));
        let params = PtParams {
            width: size[0],
            height: size[1],
            seed,
            max_depth: settings.max_depth,
            rr_depth: settings.rr_depth,
            flags: words.kind
                | if settings.light_sampling == LightSampling::Area { PT_FLAG_AREA_SAMPLING } else { 0 }
                | if settings.sampler == Sampler::Independent { PT_FLAG_INDEPENDENT } else { 0 },
            film: [
                frame.half_extent.x as f32,
                frame.half_extent.y as f32,
                top * (1.0 + 1e-6) + 1e-6,
                settings.ground as f32,
            ],
            light: [
                (LIGHT_SCALE * frame.half_extent.x) as f32,
                (LIGHT_SCALE * frame.half_extent.y) as f32,
                LIGHT_Z as f32,
                settings.radiance as f32,
            ],
            material: words.material,
            plastic: words.plastic,
            table: table.shader_address()?,
            ..Default::default()
        };
        let figures = PtFigures {
            triangles: mesh.triangles.len(),
            lines: line_count,
            material: settings.material.name(),
            max_depth: settings.max_depth,
            light_sampling: if settings.light_sampling == LightSampling::Area { "area" } else { "solid angle" },
            sampler: settings.sampler.name(),
            ..Default::default()
        };
        Ok(PtPass { kernel, scene, _table: table, params, paths: 0, rays: 0, vertices: 0, figures })
    }

    /// The figures so far; `render_s` gives rays_per_s.
    pub fn figures(&self, render_s: f64) -> PtFigures {
        let mut f = self.figures.clone();
        f.paths = self.paths;
        f.rays = self.rays;
        if self.paths > 0 {
            f.mean_depth = self.vertices as f64 / self.paths as f64;
        }
        if render_s > 0.0 {
            f.rays_per_s = self.rays as f64 / render_s;
        }
        f
    }
}

impl Pass for PtPass {
    fn name(&self) -> &'static str {
        "pt"
    }

    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()> {
        let params = PtParams { row0: batch.row0, rows: batch.rows, s0: batch.s0, s1: batch.s1, ..self.params };
        self.kernel.record(rec, acc, batch, self.scene.binds(), &params)
    }

    fn after_batch(&mut self) -> GpuResult<()> {
        let c = self.kernel.counters()?;
        self.paths += c.paths as u64;
        self.rays += c.rays_lo as u64 | (c.rays_hi as u64) << 32;
        self.vertices += c.vertices_lo as u64 | (c.vertices_hi as u64) << 32;
        Ok(())
    }

    fn encoding(&self) -> Encoding {
        Encoding::Radiometric
    }

    fn channels(&self) -> u32 {
        1
    }

    fn reset_counters(&mut self) {
        (self.paths, self.rays, self.vertices) = (0, 0, 0);
    }

    fn stats(&self, run: &RunReport) -> MethodStats {
        MethodStats::Pt(self.figures(run.render_s))
    }
}
