//! `flowmc bench queries`: throughput of the geometry queries per backend —
//! nearest-closed-segment queries (capped at the capsule radius R, and
//! uncapped on bvh), closest-hit and shadow rays against the path tracer's
//! strips (queries.glsl's `trace_strips`, what pt.comp traces) — from GPU
//! timestamps, plus build times. Figures are printed, never asserted.
//!
//! The inputs are Morton-ordered (lavapipe's BVH builder does not sort,
//! docs/architecture.md "Lavapipe and shaderc"): N short segments uniformly in the unit square with
//! random fades and R = 2/sqrt(N), or with `--scene` the streamlines of a
//! scene (fades as placed) and R = 2 d_sep; queried at uniform points of the
//! domain (in Morton order, as walks of neighbouring pixels are) with random
//! walk heights. Strips: the strip scene pt renders of the same scene's
//! streamlines (its `[pt]` settings), or without `--scene` about N segments
//! of wavy parallel lines at random heights; hit by camera rays straight
//! down (the orthographic top view) and by shadow rays from where those
//! land (a strip or the ground) to points of pt's area light.

use serde::Serialize;

use crate::geometry::strips::{Frame, StripMesh};
use crate::gpu::queries::{SegmentScene, query_segments};
use crate::gpu::shared::Segment;
use crate::gpu::{Backend, BackendRequest, Context, ContextOptions, GpuResult};

pub mod diffusion;
pub mod mesh;

/// Runs `pass` to `spp` samples a pixel at `size`: each pixel's mean and
/// standard error (the benches that measure errors against a reference).
pub(crate) fn render_means(
    ctx: &std::sync::Arc<Context>,
    pass: &mut dyn crate::render::runner::Pass,
    size: [u32; 2],
    spp: u32,
) -> Result<(Vec<f64>, Vec<f64>), crate::Error> {
    use crate::render::runner::{RunOptions, StopRules};
    let acc = crate::render::accumulate::Accumulator::new(ctx, size[0], size[1])?;
    crate::render::runner::run(ctx, pass, &acc, &RunOptions::new(StopRules { spp, time_s: None, target_error: None }))?;
    let (sums, sums2) = (acc.save()?, acc.save_squares()?);
    Ok(sums.iter().zip(&sums2).map(|(a, b)| crate::render::accumulate::pixel_mean_and_error(*a, *b)).unzip())
}
pub mod sampler;
pub mod wos;
use crate::render::pathtrace::{LIGHT_SCALE, LIGHT_Z, PtSettings, StripScene, query_strips, strip_mesh};
use crate::rng::rand4;
use crate::streamlines::{LineKind, MAX_HEIGHT, Streamline, Streamlines};

#[derive(Clone, Debug, Serialize)]
pub struct QueryBenchOptions {
    /// Segments of the random soup (without `scene`).
    pub segments: usize,
    /// Query the streamlines of this scene instead of a soup.
    pub scene: Option<std::path::PathBuf>,
    /// Strip segments of the synthetic strip scene (without `scene`).
    pub strips: usize,
    pub queries: usize,
    /// Runs of each measurement; figures are the fastest run's.
    pub repeat: usize,
}

#[derive(Debug, Serialize)]
pub struct BackendFigures {
    pub backend: Backend,
    pub device: String,
    pub segment_build_ms: Option<f64>,
    /// Build time of the strip structure: GPU ms (rq, triangles) or CPU ms
    /// (bvh, prisms).
    pub strip_build_ms: Option<f64>,
    pub capsule_radius: f32,
    pub segment_capped_mqps: Option<f64>,
    pub segment_uncapped_mqps: Option<f64>,
    pub closest_hit_mrays: Option<f64>,
    pub shadow_mrays: Option<f64>,
    /// Fraction of capped queries that found a segment (sanity of R).
    pub capped_hit_fraction: f64,
    /// Fraction of camera rays that hit a strip.
    pub camera_hit_fraction: f64,
}

/// The segments queried and how.
#[derive(Debug, Serialize)]
pub struct SegmentWorkload {
    /// "soup" or the scene path.
    pub source: String,
    pub segments: usize,
    /// The capsule radius R: the cap of the capped queries.
    pub radius: f32,
    /// Where the queries are (xmin, ymin, xmax, ymax).
    pub domain: [f32; 4],
    #[serde(skip)]
    segs: Vec<Segment>,
}

/// The strips traced and how.
#[derive(Debug, Serialize)]
pub struct StripWorkload {
    /// "wavy lines" or the scene path.
    pub source: String,
    /// Strip segments (the bvh backend's prisms).
    pub segments: usize,
    /// Strip triangles (the rq backend's primitives).
    pub triangles: usize,
    #[serde(skip)]
    mesh: StripMesh,
    /// The light's half extents in the rescaled frame (pt's).
    #[serde(skip)]
    light: [f32; 2],
}

/// About `n` strip segments: parallel wavy lines across the unit square at
/// random heights, unfaded, strips as wide as pt's default makes them.
fn wavy_strips(n: usize) -> StripWorkload {
    let k = ((n as f64 / 4.0).sqrt().round() as usize).max(1);
    let m = (n / k).max(1) + 1;
    let d_sep = 1.0 / k as f64;
    let lines = (0..k)
        .map(|j| {
            let r = rand4(6, j as u32, 0, 0);
            let y0 = (j as f64 + 0.5) * d_sep;
            let points: Vec<_> = (0..m)
                .map(|i| {
                    let x = i as f64 / (m - 1).max(1) as f64;
                    let y = y0 + 0.3 * d_sep * (std::f64::consts::TAU * (3.0 * x + r[0] as f64)).sin();
                    glam::DVec2::new(x, y)
                })
                .collect();
            Streamline {
                fade: vec![1.0; points.len()],
                points,
                g_left: 0.5,
                g_right: 0.5,
                height: r[1] as f64 * MAX_HEIGHT,
                kind: LineKind::Streamline,
            }
        })
        .collect();
    let lines = Streamlines { domain: crate::field::Domain::new(0.0, 0.0, 1.0, 1.0), lines, periodic: [false, false] };
    strips_of(&lines, &PtSettings::default(), d_sep, "wavy lines".into())
}

fn strips_of(lines: &Streamlines, pt: &PtSettings, d_sep: f64, source: String) -> StripWorkload {
    let mesh = strip_mesh(lines, pt, d_sep);
    let h = Frame::of(&lines.domain).half_extent;
    StripWorkload {
        source,
        segments: mesh.segments.len(),
        triangles: mesh.triangles.len(),
        light: [(LIGHT_SCALE * h.x) as f32, (LIGHT_SCALE * h.y) as f32],
        mesh,
    }
}

/// The segment soup and the wavy strips, or the scene's streamlines as both.
pub fn workloads(o: &QueryBenchOptions) -> Result<(SegmentWorkload, StripWorkload), crate::Error> {
    let Some(path) = &o.scene else {
        let segs = SegmentWorkload {
            source: "soup".into(),
            segments: o.segments,
            radius: 2.0 / (o.segments as f32).sqrt().max(1.0),
            domain: [0.0, 0.0, 1.0, 1.0],
            segs: segment_soup(o.segments, 1),
        };
        return Ok((segs, wavy_strips(o.strips)));
    };
    let job = crate::scene::load_scene(path, &Default::default()).map_err(crate::Error::Input)?;
    let lines = crate::job::streamlines_for(&job)?;
    let segs = crate::geometry::segments::boundary(&lines);
    if segs.is_empty() {
        return Err(crate::Error::Input(format!("{}: the scene has no streamline segments", path.display())));
    }
    let d = lines.domain;
    let d_sep = job.streamlines.d_sep_len(&d);
    let strips = strips_of(&lines, &job.pt, d_sep, path.display().to_string());
    let segs = SegmentWorkload {
        source: path.display().to_string(),
        segments: segs.len(),
        radius: (2.0 * d_sep) as f32,
        domain: [d.xmin as f32, d.ymin as f32, d.xmax as f32, d.ymax as f32],
        segs,
    };
    Ok((segs, strips))
}

#[derive(Debug, Serialize)]
pub struct QueryBench {
    pub options: QueryBenchOptions,
    pub workload: SegmentWorkload,
    pub strips: StripWorkload,
    pub results: Vec<BackendFigures>,
    /// rq / bvh throughput for each figure both have.
    pub rq_over_bvh: Option<serde_json::Value>,
}

/// N random segments in Morton order.
pub(crate) fn segment_soup(n: usize, seed: u32) -> Vec<Segment> {
    let len = 0.5 / (n as f32).sqrt().max(1.0);
    let segs: Vec<Segment> = (0..n as u32)
        .map(|i| {
            let r = rand4(seed, i, 0, 0);
            let s = rand4(seed, i, 1, 0);
            let ang = s[0] * std::f32::consts::TAU;
            let (bx, by) = ((r[0] + len * ang.cos()).clamp(0.0, 1.0), (r[1] + len * ang.sin()).clamp(0.0, 1.0));
            Segment { ax: r[0], ay: r[1], bx, by, fade_a: r[2], fade_b: r[3], line: i, id: i }
        })
        .collect();
    let centers: Vec<[f32; 3]> = segs.iter().map(|s| [(s.ax + s.bx) / 2.0, (s.ay + s.by) / 2.0, 0.0]).collect();
    crate::bvh::morton_order(&centers, [0.0; 3], [1.0, 1.0, 0.0]).into_iter().map(|i| segs[i as usize]).collect()
}

/// Millions of items per second of a run's first timed span.
fn mq(count: usize, report: &crate::gpu::SubmitReport) -> Option<f64> {
    report.timings.first().filter(|t| t.gpu_ms > 0.0).map(|t| count as f64 / (t.gpu_ms * 1e-3) / 1e6)
}

/// Runs `f` `repeat` times: the first run's answers and the best
/// throughput of all runs (the least disturbed by other load).
fn best_of<A>(
    repeat: usize,
    count: usize,
    mut f: impl FnMut() -> GpuResult<(A, crate::gpu::SubmitReport)>,
) -> GpuResult<(A, Option<f64>)> {
    let (first, report) = f()?;
    let mut best = mq(count, &report);
    for _ in 1..repeat {
        let r = mq(count, &f()?.1);
        best = match (best, r) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
    }
    Ok((first, best))
}

/// Runs one backend's measurements; a validation error fails it.
fn run_backend(
    base: &ContextOptions,
    backend: BackendRequest,
    o: &QueryBenchOptions,
    w: &SegmentWorkload,
    strips: &StripWorkload,
) -> Result<BackendFigures, crate::Error> {
    let ctx = Context::new(&ContextOptions { backend, ..base.clone() })?;
    let log = ctx.validation().clone();
    let figures = measure_backend(ctx, o, w, strips);
    crate::job::check_validation(&log)?;
    Ok(figures?)
}

fn measure_backend(
    ctx: std::sync::Arc<Context>,
    o: &QueryBenchOptions,
    w: &SegmentWorkload,
    strips: &StripWorkload,
) -> GpuResult<BackendFigures> {
    let radius = w.radius;
    let scene = SegmentScene::new(&ctx, &w.segs, radius)?;
    // Queries in Morton order: neighbouring invocations ask about nearby
    // points, as walks started from neighbouring pixels do.
    let [x0, y0, x1, y1] = w.domain;
    let queries: Vec<[f32; 3]> = (0..o.queries as u32)
        .map(|i| {
            let r = rand4(2, i, 0, 0);
            [x0 + (x1 - x0) * r[0], y0 + (y1 - y0) * r[1], r[2]]
        })
        .collect();
    let centers: Vec<[f32; 3]> = queries.iter().map(|q| [q[0], q[1], 0.0]).collect();
    let queries: Vec<[f32; 3]> = crate::bvh::morton_order(&centers, [x0, y0, 0.0], [x1, y1, 0.0])
        .into_iter()
        .map(|i| queries[i as usize])
        .collect();
    let n = o.queries;
    let (answers, capped) = best_of(o.repeat, n, || query_segments(&ctx, &scene, &queries, radius, None))?;
    let hit_fraction = answers.iter().filter(|a| a.segment.is_some()).count() as f64 / answers.len().max(1) as f64;
    let uncapped = if ctx.backend() == Backend::Bvh {
        best_of(o.repeat, n, || query_segments(&ctx, &scene, &queries, 0.0, None))?.1
    } else {
        None
    };
    let strip_scene = StripScene::new(&ctx, &strips.mesh)?;
    // Camera rays straight down from the light's height over the frame, and
    // shadow rays from where they land towards points of the light, both in
    // Morton order of their start, as neighbouring pixels are.
    let [lx, ly] = strips.light;
    let (hx, hy) = (lx / LIGHT_SCALE as f32, ly / LIGHT_SCALE as f32);
    let top = LIGHT_Z as f32;
    let starts: Vec<[f32; 3]> = (0..o.queries as u32)
        .map(|i| {
            let a = rand4(4, i, 0, 0);
            [hx * (2.0 * a[0] - 1.0), hy * (2.0 * a[1] - 1.0), 0.0]
        })
        .collect();
    let order = crate::bvh::morton_order(&starts, [-hx, -hy, 0.0], [hx, hy, 0.0]);
    let rays: Vec<[f32; 8]> = order
        .iter()
        .map(|&i| {
            let a = starts[i as usize];
            [a[0], a[1], top, 0.0, 0.0, 0.0, -1.0, top]
        })
        .collect();
    let (hits, closest) = best_of(o.repeat, n, || query_strips(&ctx, &strip_scene, &rays, false))?;
    let camera_hit_fraction = hits.iter().filter(|h| h.normal.is_some()).count() as f64 / hits.len().max(1) as f64;
    let shadow_rays: Vec<[f32; 8]> = rays
        .iter()
        .zip(&hits)
        .enumerate()
        .map(|(n, (r, h))| {
            let z = top - h.t + 1e-4;
            let b = rand4(4, n as u32, 1, 0);
            let light = [lx * (2.0 * b[0] - 1.0), ly * (2.0 * b[1] - 1.0), top];
            let d = [light[0] - r[0], light[1] - r[1], light[2] - z];
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            [r[0], r[1], z, 0.0, d[0] / l, d[1] / l, d[2] / l, l]
        })
        .collect();
    let (_, shadow) = best_of(o.repeat, n, || query_strips(&ctx, &strip_scene, &shadow_rays, true))?;
    Ok(BackendFigures {
        backend: ctx.backend(),
        device: ctx.info().name.clone(),
        segment_build_ms: scene.build_ms,
        strip_build_ms: strip_scene.build_ms,
        capsule_radius: radius,
        segment_capped_mqps: capped,
        segment_uncapped_mqps: uncapped,
        closest_hit_mrays: closest,
        shadow_mrays: shadow,
        capped_hit_fraction: hit_fraction,
        camera_hit_fraction,
    })
}

/// Runs the query bench on bvh and, where the device has ray queries, rq.
pub fn queries(base: &ContextOptions, o: &QueryBenchOptions) -> Result<QueryBench, crate::Error> {
    let (workload, strips) = workloads(o)?;
    let mut results = vec![run_backend(base, BackendRequest::Bvh, o, &workload, &strips)?];
    match run_backend(base, BackendRequest::Rq, o, &workload, &strips) {
        Ok(r) => results.push(r),
        Err(crate::Error::Gpu(e)) if e.is_user_error() => log::warn!("rq backend skipped: {e}"),
        Err(e) => return Err(e),
    }
    let rq_over_bvh = (results.len() == 2).then(|| {
        let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
        serde_json::json!({
            "segment_capped": ratio(results[1].segment_capped_mqps, results[0].segment_capped_mqps),
            "closest_hit": ratio(results[1].closest_hit_mrays, results[0].closest_hit_mrays),
            "shadow": ratio(results[1].shadow_mrays, results[0].shadow_mrays),
        })
    });
    Ok(QueryBench { options: o.clone(), workload, strips, results, rq_over_bvh })
}

impl QueryBench {
    pub fn to_text(&self) -> String {
        let f = |v: Option<f64>| v.map_or("-".to_owned(), |x| format!("{x:.2}"));
        let mut s = format!(
            "geometry queries: {} segments ({}, R = {}); strips: {} segments, {} triangles ({}); {} queries each, best of {} runs (GPU timestamps)\n",
            self.workload.segments,
            self.workload.source,
            self.workload.radius,
            self.strips.segments,
            self.strips.triangles,
            self.strips.source,
            self.options.queries,
            self.options.repeat
        );
        s += "backend  seg build ms  strip build ms  seg capped Mq/s  seg uncapped Mq/s  closest Mrays/s  shadow Mrays/s  capped hits  camera hits\n";
        for r in &self.results {
            s += &format!(
                "{:<8} {:>12} {:>15} {:>16} {:>18} {:>16} {:>15} {:>12.3} {:>12.3}\n",
                r.backend.to_string(),
                f(r.segment_build_ms),
                f(r.strip_build_ms),
                f(r.segment_capped_mqps),
                f(r.segment_uncapped_mqps),
                f(r.closest_hit_mrays),
                f(r.shadow_mrays),
                r.capped_hit_fraction,
                r.camera_hit_fraction
            );
        }
        if let Some(r) = &self.rq_over_bvh {
            s += &format!("rq / bvh: {r}\n");
        }
        s += &format!("device: {}\n", self.results.first().map_or("", |r| r.device.as_str()));
        s
    }
}
