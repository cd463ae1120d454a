//! `flowmc bench wos`: Walk-on-Spheres throughput per backend on a scene's
//! streamlines, through the same runner and pass as `flowmc render`:
//! walks/s, steps per walk, the step-limit fraction, lane utilization (how
//! much of each subgroup's time its lanes spend walking rather than waiting),
//! and where the time goes. The split between distance queries and the rest
//! is an estimate: the same scene's capped queries are timed on their own
//! (at uniform points in Morton order, capped at R, through the same scene
//! and entry grid) and multiplied by the steps taken.
//! Figures are printed, never asserted.

use std::time::Instant;

use serde::Serialize;

use crate::gpu::queries::query_segments;
use crate::gpu::{Backend, BackendRequest, Context, ContextOptions};
use crate::render::accumulate::Accumulator;
use crate::render::runner::{RunOptions, StopRules};
use crate::render::wos::{WosFigures, WosPass};
use crate::rng::rand4;

#[derive(Clone, Debug, Serialize)]
pub struct WosBenchOptions {
    pub scene: std::path::PathBuf,
    pub size: Option<[u32; 2]>,
    pub spp: Option<u32>,
    /// `[wos] transmissive = false`.
    pub opaque: bool,
    pub epsilon: Option<f64>,
    pub only: Option<Backend>,
}

#[derive(Debug, Serialize)]
pub struct WosBackendFigures {
    pub backend: Backend,
    pub device: String,
    /// Building the query structure and uploading the scene.
    pub build_s: f64,
    /// Wall time of the render loop.
    pub render_s: f64,
    /// GPU time of the WoS dispatches.
    pub gpu_s: f64,
    pub walks_per_s: f64,
    pub steps_per_s: f64,
    /// Capped distance queries per second on their own, same scene.
    pub query_mqps: Option<f64>,
    /// Estimated share of GPU time spent in distance queries.
    pub query_share: Option<f64>,
    pub mean_std_error: f64,
    pub wos: WosFigures,
}

#[derive(Debug, Serialize)]
pub struct WosBench {
    pub options: WosBenchOptions,
    pub size: [u32; 2],
    pub spp: u32,
    pub lines: usize,
    pub streamlines_s: f64,
    pub results: Vec<WosBackendFigures>,
    /// Wall time of the whole command so far (streamlines, every backend).
    pub total_s: f64,
}

fn run_backend(
    base: &ContextOptions,
    backend: BackendRequest,
    job: &crate::scene::RenderJob,
    lines: &crate::streamlines::Streamlines,
    size: [u32; 2],
) -> Result<WosBackendFigures, crate::Error> {
    let ctx = Context::new(&ContextOptions { backend, ..base.clone() })?;
    let log = ctx.validation().clone();
    let out = (|| {
        let t = Instant::now();
        let d_sep = job.streamlines.d_sep_len(&lines.domain);
        let mut pass = WosPass::new(&ctx, lines, size, &job.wos, d_sep, job.seed)?;
        let acc = Accumulator::new(&ctx, size[0], size[1])?;
        let build_s = t.elapsed().as_secs_f64();
        let stop = StopRules { spp: job.spp.unwrap_or(crate::scene::DEFAULT_SPP), time_s: None, target_error: None };
        let run = crate::render::runner::run(&ctx, &mut pass, &acc, &RunOptions::new(stop))?;
        let wos = pass.figures();
        // The same scene's capped queries on their own.
        let scene = pass.scene();
        let d = lines.domain;
        let n = 1u32 << 20;
        let queries: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let r = rand4(3, i, 0, 0);
                let h = if job.wos.transmissive { r[2] * scene.max_fade } else { -1.0 };
                [(d.xmin + r[0] as f64 * d.width()) as f32, (d.ymin + r[1] as f64 * d.height()) as f32, h]
            })
            .collect();
        // In Morton order, as the walks of neighbouring pixels are.
        let centers: Vec<[f32; 3]> = queries.iter().map(|q| [q[0], q[1], 0.0]).collect();
        let (lo, hi) = ([d.xmin as f32, d.ymin as f32, 0.0], [d.xmax as f32, d.ymax as f32, 0.0]);
        let queries: Vec<[f32; 3]> =
            crate::bvh::morton_order(&centers, lo, hi).into_iter().map(|k| queries[k as usize]).collect();
        let (_, report) = query_segments(&ctx, scene, &queries, scene.radius, None)?;
        let query_mqps = report.timings.first().filter(|t| t.gpu_ms > 0.0).map(|t| n as f64 / (t.gpu_ms * 1e-3) / 1e6);
        let steps = wos.mean_steps * wos.walks as f64;
        let time = if run.gpu_s > 0.0 { run.gpu_s } else { run.render_s };
        let query_share = query_mqps.map(|q| (steps / (q * 1e6) / time).min(1.0));
        Ok::<_, crate::Error>(WosBackendFigures {
            backend: ctx.backend(),
            device: ctx.info().name.clone(),
            build_s,
            render_s: run.render_s,
            gpu_s: run.gpu_s,
            walks_per_s: wos.walks as f64 / run.render_s,
            steps_per_s: steps / run.render_s,
            query_mqps,
            query_share,
            mean_std_error: run.mean_std_error,
            wos,
        })
    })();
    drop(ctx);
    crate::job::check_validation(&log)?;
    out
}

/// Runs the bench on bvh and, where the device has ray queries, rq.
pub fn run(base: &ContextOptions, o: &WosBenchOptions) -> Result<WosBench, crate::Error> {
    let t0 = Instant::now();
    let overrides = crate::scene::Overrides {
        method: Some(crate::scene::Method::Wos),
        size: o.size,
        spp: o.spp,
        ..Default::default()
    };
    let mut job = crate::scene::load_scene(&o.scene, &overrides).map_err(crate::Error::Input)?;
    if o.opaque {
        job.wos.transmissive = false;
    }
    if let Some(e) = o.epsilon {
        job.wos.epsilon = e;
        job.wos.check().map_err(crate::Error::Input)?;
    }
    let lines = crate::job::streamlines_for(&job)?;
    let streamlines_s = t0.elapsed().as_secs_f64();
    let size = crate::scene::resolve_size(job.size, &lines.domain);
    let wanted: Vec<(BackendRequest, Backend)> =
        [(BackendRequest::Bvh, Backend::Bvh), (BackendRequest::Rq, Backend::Rq)]
            .into_iter()
            .filter(|(_, b)| o.only.is_none_or(|x| x == *b))
            .collect();
    let mut results = Vec::new();
    for (req, backend) in wanted {
        match run_backend(base, req, &job, &lines, size) {
            Ok(r) => results.push(r),
            Err(crate::Error::Gpu(e)) if e.is_user_error() && o.only.is_none() => {
                log::warn!("{backend} backend skipped: {e}")
            }
            Err(e) => return Err(e),
        }
    }
    Ok(WosBench {
        options: o.clone(),
        size,
        spp: job.spp.unwrap_or(crate::scene::DEFAULT_SPP),
        lines: lines.lines.len(),
        streamlines_s,
        results,
        total_s: t0.elapsed().as_secs_f64(),
    })
}

impl WosBench {
    pub fn to_text(&self) -> String {
        let f = |v: Option<f64>, d: usize| v.map_or("-".to_owned(), |x| format!("{x:.d$}"));
        let mut s = format!(
            "wos: {} ({} lines), {}x{} x {} spp, {}, streamlines {:.2} s\n",
            self.options.scene.display(),
            self.lines,
            self.size[0],
            self.size[1],
            self.spp,
            if self.options.opaque { "opaque (transmissive = false)" } else { "transmissive" },
            self.streamlines_s
        );
        s += "backend  build s  render s   GPU s  Mwalks/s  steps/walk  limited  lanes busy  Msteps/s  query Mq/s  query share\n";
        for r in &self.results {
            s += &format!(
                "{:<8} {:>7.2} {:>9.2} {:>7.2} {:>9.3} {:>11.2} {:>8.5} {:>11} {:>9.2} {:>11} {:>12}\n",
                r.backend.to_string(),
                r.build_s,
                r.render_s,
                r.gpu_s,
                r.walks_per_s / 1e6,
                r.wos.mean_steps,
                r.wos.step_limit_fraction,
                f(r.wos.lane_utilization, 3),
                r.steps_per_s / 1e6,
                f(r.query_mqps, 2),
                f(r.query_share, 2),
            );
        }
        s += &format!(
            "epsilon {:.3e} (domain units), R {:.4}, step limit {}; device: {}; whole command {:.2} s\n",
            self.results.first().map_or(0.0, |r| r.wos.epsilon),
            self.results.first().map_or(0.0, |r| r.wos.radius_cap),
            self.results.first().map_or(0, |r| r.wos.max_steps),
            self.results.first().map_or("", |r| r.device.as_str()),
            self.total_s
        );
        s
    }
}
