//! `flowmc bench queries`: throughput of the geometry queries per backend —
//! nearest-closed-segment queries (capped at the capsule radius R, and
//! uncapped on bvh), closest-hit and shadow rays against triangles — from GPU
//! timestamps, plus build times. Figures are printed, never asserted.
//!
//! The inputs are Morton-ordered (lavapipe's BVH builder does not sort,
//! docs/architecture.md "Lavapipe and shaderc"): N short segments uniformly in the unit square with
//! random fades and R = 2/sqrt(N), or with `--scene` the streamlines of a
//! scene (fades as placed) and R = 2 d_sep; queried at uniform points of the
//! domain (in Morton order, as walks of neighbouring pixels are) with random
//! walk heights. Triangles: a height-field mesh of N triangles (the path
//! tracer's view of strips on a ground plane) hit by camera rays straight
//! down and shadow rays from just above it to a light.

use serde::Serialize;

use crate::gpu::queries::{SegmentScene, TriangleScene, query_segments, query_triangles};
use crate::gpu::shared::Segment;
use crate::gpu::{Backend, BackendRequest, Context, ContextOptions, GpuResult};

pub mod wos;
use crate::rng::rand4;

#[derive(Clone, Debug, Serialize)]
pub struct QueryBenchOptions {
    /// Segments of the random soup (without `scene`).
    pub segments: usize,
    /// Query the streamlines of this scene instead of a soup.
    pub scene: Option<std::path::PathBuf>,
    pub triangles: usize,
    pub queries: usize,
    /// Runs of each measurement; figures are the fastest run's.
    pub repeat: usize,
}

#[derive(Debug, Serialize)]
pub struct BackendFigures {
    pub backend: Backend,
    pub device: String,
    pub segment_build_ms: Option<f64>,
    /// Build time of the triangle structure: GPU ms (rq) or CPU ms (bvh).
    pub triangle_build_ms: Option<f64>,
    pub capsule_radius: f32,
    pub segment_capped_mqps: Option<f64>,
    pub segment_uncapped_mqps: Option<f64>,
    pub closest_hit_mrays: Option<f64>,
    pub shadow_mrays: Option<f64>,
    /// Fraction of capped queries that found a segment (sanity of R).
    pub capped_hit_fraction: f64,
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

impl SegmentWorkload {
    /// The soup, or the scene's streamlines.
    pub fn new(o: &QueryBenchOptions) -> Result<SegmentWorkload, crate::Error> {
        let Some(path) = &o.scene else {
            return Ok(SegmentWorkload {
                source: "soup".into(),
                segments: o.segments,
                radius: 2.0 / (o.segments as f32).sqrt().max(1.0),
                domain: [0.0, 0.0, 1.0, 1.0],
                segs: segment_soup(o.segments, 1),
            });
        };
        let job = crate::scene::load_scene(path, &Default::default()).map_err(crate::Error::Input)?;
        let lines = crate::job::streamlines_for(&job)?;
        let segs = crate::geometry::segments::boundary(&lines);
        if segs.is_empty() {
            return Err(crate::Error::Input(format!("{}: the scene has no streamline segments", path.display())));
        }
        let d = lines.domain;
        Ok(SegmentWorkload {
            source: path.display().to_string(),
            segments: segs.len(),
            radius: (2.0 * job.streamlines.d_sep * d.width()) as f32,
            domain: [d.xmin as f32, d.ymin as f32, d.xmax as f32, d.ymax as f32],
            segs,
        })
    }
}

#[derive(Debug, Serialize)]
pub struct QueryBench {
    pub options: QueryBenchOptions,
    pub workload: SegmentWorkload,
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

/// About `n` triangles of a height field over the unit square (z within
/// ±0.05, like the strip scene's relief), row by row, so already coherent.
pub(crate) fn terrain(n: usize) -> Vec<[f32; 4]> {
    let k = ((n as f64 / 2.0).sqrt().ceil() as usize).max(1);
    let z = |i: usize, j: usize| {
        let (x, y) = (i as f32 / k as f32, j as f32 / k as f32);
        let r = rand4(5, (j * (k + 1) + i) as u32, 0, 2);
        0.03 * (13.0 * x).sin() * (11.0 * y).cos() + 0.02 * (r[0] - 0.5)
    };
    let p = |i: usize, j: usize| [i as f32 / k as f32, j as f32 / k as f32, z(i, j), 1.0];
    let mut v = Vec::with_capacity(6 * k * k);
    for j in 0..k {
        for i in 0..k {
            v.extend([p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
        }
    }
    v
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
) -> Result<BackendFigures, crate::Error> {
    let ctx = Context::new(&ContextOptions { backend, ..base.clone() })?;
    let log = ctx.validation().clone();
    let figures = measure_backend(ctx, o, w);
    crate::job::check_validation(&log)?;
    Ok(figures?)
}

fn measure_backend(
    ctx: std::sync::Arc<Context>,
    o: &QueryBenchOptions,
    w: &SegmentWorkload,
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
    let verts = terrain(o.triangles);
    let tris = TriangleScene::new(&ctx, &verts)?;
    // Camera rays straight down from above (the orthographic top view) and
    // shadow rays from the surface towards an area light above, both in
    // Morton order of their start, as neighbouring pixels are.
    let starts: Vec<[f32; 3]> = (0..o.queries as u32)
        .map(|i| {
            let a = rand4(4, i, 0, 0);
            [a[0], a[1], 0.0]
        })
        .collect();
    let order = crate::bvh::morton_order(&starts, [0.0; 3], [1.0, 1.0, 0.0]);
    let rays: Vec<[f32; 8]> = order
        .iter()
        .map(|&i| {
            let a = starts[i as usize];
            [a[0], a[1], 1.0, 0.0, 0.0, 0.0, -1.0, 10.0]
        })
        .collect();
    let (hits, closest) = best_of(o.repeat, n, || query_triangles(&ctx, &tris, &rays, false))?;
    // Shadow rays start where the camera rays hit (just above the surface).
    let shadow_rays: Vec<[f32; 8]> = rays
        .iter()
        .zip(&hits)
        .enumerate()
        .map(|(n, (r, h))| {
            let z = 1.0 - if h.prim.is_some() { h.t } else { 1.0 } + 1e-3;
            let b = rand4(4, n as u32, 1, 0);
            let light = [-0.15 + 1.3 * b[0], -0.15 + 1.3 * b[1], 1.0];
            let d = [light[0] - r[0], light[1] - r[1], light[2] - z];
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            [r[0], r[1], z, 1e-4, d[0] / l, d[1] / l, d[2] / l, l]
        })
        .collect();
    let (_, shadow) = best_of(o.repeat, n, || query_triangles(&ctx, &tris, &shadow_rays, true))?;
    Ok(BackendFigures {
        backend: ctx.backend(),
        device: ctx.info().name.clone(),
        segment_build_ms: scene.build_ms,
        triangle_build_ms: tris.build_ms,
        capsule_radius: radius,
        segment_capped_mqps: capped,
        segment_uncapped_mqps: uncapped,
        closest_hit_mrays: closest,
        shadow_mrays: shadow,
        capped_hit_fraction: hit_fraction,
    })
}

/// Runs the query bench on bvh and, where the device has ray queries, rq.
pub fn queries(base: &ContextOptions, o: &QueryBenchOptions) -> Result<QueryBench, crate::Error> {
    let workload = SegmentWorkload::new(o)?;
    let mut results = vec![run_backend(base, BackendRequest::Bvh, o, &workload)?];
    match run_backend(base, BackendRequest::Rq, o, &workload) {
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
    Ok(QueryBench { options: o.clone(), workload, results, rq_over_bvh })
}

impl QueryBench {
    pub fn to_text(&self) -> String {
        let f = |v: Option<f64>| v.map_or("-".to_owned(), |x| format!("{x:.2}"));
        let mut s = format!(
            "geometry queries: {} segments ({}, R = {}), {} triangles, {} queries each, best of {} runs (GPU timestamps)\n",
            self.workload.segments,
            self.workload.source,
            self.workload.radius,
            self.options.triangles,
            self.options.queries,
            self.options.repeat
        );
        s += "backend  seg build ms  tri build ms  seg capped Mq/s  seg uncapped Mq/s  closest Mrays/s  shadow Mrays/s  capped hits\n";
        for r in &self.results {
            s += &format!(
                "{:<8} {:>12} {:>13} {:>16} {:>18} {:>16} {:>15} {:>11.3}\n",
                r.backend.to_string(),
                f(r.segment_build_ms),
                f(r.triangle_build_ms),
                f(r.segment_capped_mqps),
                f(r.segment_uncapped_mqps),
                f(r.closest_hit_mrays),
                f(r.shadow_mrays),
                r.capped_hit_fraction
            );
        }
        if let Some(r) = &self.rq_over_bvh {
            s += &format!("rq / bvh: {r}\n");
        }
        s += &format!("device: {}\n", self.results.first().map_or("", |r| r.device.as_str()));
        s
    }
}
