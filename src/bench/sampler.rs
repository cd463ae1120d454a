//! `flowmc bench sampler`: what the sampler buys a Monte Carlo method at
//! equal spp. For each sampler (Owen-scrambled Sobol' points, independent
//! numbers) the same streamlines are rendered `replicas` times with
//! different pass seeds; the per-pixel variance across replicas, averaged
//! over the image, is the expected squared error of one render (both are
//! unbiased, and the replicas' scrambles are independent). Also each
//! render's own in-pixel error estimate (what `--target-error` and
//! `mean_std_error` see, which treats a pixel's samples as independent and
//! so does not see what stratification gains), and the render time, so
//! that the ratio of time to equal error is known. Figures are printed,
//! never asserted.

use std::time::Instant;

use serde::Serialize;

use crate::gpu::{Backend, BackendRequest, Context, ContextOptions};
use crate::render::method::{Method, MethodSettings, PassInputs, make_pass};
use crate::render::sampler::Sampler;

#[derive(Clone, Debug, Serialize)]
pub struct SamplerBenchOptions {
    pub scene: std::path::PathBuf,
    pub method: Method,
    pub size: Option<[u32; 2]>,
    pub spp: Option<u32>,
    pub replicas: u32,
    pub backend: Option<Backend>,
}

#[derive(Debug, Serialize)]
pub struct SamplerFigures {
    pub sampler: Sampler,
    /// Mean over pixels of the variance across replicas: the expected
    /// squared error of one render.
    pub mse: f64,
    /// Its square root.
    pub rmse: f64,
    /// Mean over renders of the in-pixel estimate, squared.
    pub in_pixel_mse: f64,
    /// Wall time of one render (the best of the replicas).
    pub render_s: f64,
}

#[derive(Debug, Serialize)]
pub struct SamplerBench {
    pub options: SamplerBenchOptions,
    pub size: [u32; 2],
    pub spp: u32,
    pub backend: Backend,
    pub device: String,
    pub results: Vec<SamplerFigures>,
    /// Independent's mse over Sobol's: the variance reduction at equal spp.
    pub variance_ratio: f64,
    /// The same over time: how much less time Sobol' needs for equal error.
    pub time_to_error_ratio: f64,
}

/// Renders the replicas for both samplers.
pub fn run(base: &ContextOptions, o: &SamplerBenchOptions) -> Result<SamplerBench, crate::Error> {
    if !o.method.is_monte_carlo() || !o.method.on_gpu() {
        return Err(crate::Error::Input(format!("bench sampler: {} is not a Monte Carlo method", o.method.name())));
    }
    if o.replicas < 2 {
        return Err(crate::Error::Input(format!("bench sampler: --replicas {}: must be at least 2", o.replicas)));
    }
    let overrides = crate::scene::Overrides { method: Some(o.method), size: o.size, spp: o.spp, ..Default::default() };
    let job = crate::scene::load_scene(&o.scene, &overrides).map_err(crate::Error::Input)?;
    let lines = crate::job::streamlines_for(&job)?;
    let size = crate::scene::resolve_size(job.size, &lines.domain);
    let spp = job.spp.unwrap_or(crate::scene::DEFAULT_SPP);
    let backend = o.backend.map_or(BackendRequest::Auto, |b| match b {
        Backend::Bvh => BackendRequest::Bvh,
        Backend::Rq => BackendRequest::Rq,
    });
    let ctx = Context::new(&ContextOptions { backend, ..base.clone() })?;
    let log = ctx.validation().clone();
    let results = (|| {
        const SAMPLERS: [Sampler; 2] = [Sampler::Sobol, Sampler::Independent];
        let n = (size[0] * size[1]) as usize;
        // Per sampler: Welford over replicas, per pixel; the in-pixel
        // estimate; the best time. The samplers alternate, replica by
        // replica, so that a change in the machine's speed hits both.
        let mut state: Vec<(Vec<f64>, Vec<f64>, f64, f64)> =
            SAMPLERS.iter().map(|_| (vec![0.0; n], vec![0.0; n], 0.0, f64::INFINITY)).collect();
        for r in 0..o.replicas {
            for (sampler, (mean, m2, in_pixel, best_s)) in SAMPLERS.iter().zip(&mut state) {
                let (mut wos, mut pt) = (job.wos, job.pt);
                (wos.sampler, pt.sampler) = (*sampler, *sampler);
                let input = PassInputs {
                    lines: &lines,
                    field: None,
                    size,
                    d_sep: job.streamlines.d_sep_len(&lines.domain),
                    seed: job.seed.wrapping_add(0x5eed_0000).wrapping_add(r),
                    settings: MethodSettings { wos: &wos, pt: &pt, lic: &job.lic },
                };
                let t = Instant::now();
                let mut pass = make_pass(&ctx, o.method, &input)?;
                let (means, errors) = super::render_means(&ctx, pass.as_mut(), size, spp)?;
                *best_s = f64::min(*best_s, t.elapsed().as_secs_f64());
                let mut se2 = 0.0;
                for (k, (&m, &e)) in means.iter().zip(&errors).enumerate() {
                    se2 += e * e;
                    let d = m - mean[k];
                    mean[k] += d / (r + 1) as f64;
                    m2[k] += d * (m - mean[k]);
                }
                *in_pixel += se2 / n as f64 / o.replicas as f64;
            }
        }
        Ok::<_, crate::Error>(
            SAMPLERS
                .iter()
                .zip(state)
                .map(|(&sampler, (_, m2, in_pixel_mse, render_s))| {
                    let mse = m2.iter().sum::<f64>() / (o.replicas - 1) as f64 / n as f64;
                    SamplerFigures { sampler, mse, rmse: mse.sqrt(), in_pixel_mse, render_s }
                })
                .collect::<Vec<_>>(),
        )
    })();
    let (backend, device) = (ctx.backend(), ctx.info().name.clone());
    drop(ctx);
    crate::job::check_validation(&log)?;
    let results = results?;
    let variance_ratio = results[1].mse / results[0].mse;
    let time_to_error_ratio = variance_ratio * results[1].render_s / results[0].render_s;
    Ok(SamplerBench { options: o.clone(), size, spp, backend, device, results, variance_ratio, time_to_error_ratio })
}

impl SamplerBench {
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "{} on {}: {}x{} x {} spp, {} replicas per sampler, {} backend\n",
            self.options.method.name(),
            self.options.scene.display(),
            self.size[0],
            self.size[1],
            self.spp,
            self.options.replicas,
            self.backend
        );
        s += "sampler      RMSE (across replicas)  MSE         in-pixel MSE  render s\n";
        for r in &self.results {
            s += &format!(
                "{:<12} {:>22.5} {:>11.3e} {:>13.3e} {:>9.2}\n",
                r.sampler.name(),
                r.rmse,
                r.mse,
                r.in_pixel_mse,
                r.render_s
            );
        }
        s += &format!(
            "independent / sobol: variance {:.3}x at equal spp, time to equal error {:.3}x; device: {}\n",
            self.variance_ratio, self.time_to_error_ratio, self.device
        );
        s
    }
}
