//! `flowmc bench diffusion`: time to a clean diffusion-curve image. One
//! converged reference (plain WoS with independent numbers at
//! `reference_spp`, whose own noise is known from its in-pixel errors and is
//! taken out of every error below); plain WoS (independent numbers, the
//! paper's estimator) and Sobol' WoS at `spp`, with their time to an RMSE of
//! 1/255 extrapolated by 1/√spp; mean value caching with as many walks a
//! pixel (`[wos] cache`, extrapolated by 1/√rounds); the grid solver at
//! supersample 1 and 2.
//! Errors over all pixels and over pixels at least 2 px from every curve.
//! Figures are printed, never asserted.

use std::time::Instant;

use serde::Serialize;

use crate::gpu::{BackendRequest, Context, ContextOptions};
use crate::render::grid::GridSettings;
use crate::render::sampler::Sampler;
use crate::render::wos::{WosCache, WosPass, WosSettings};
use crate::render::wos_cache::WosCachePass;
use crate::streamlines::Streamlines;

/// One gray level of an 8-bit image: the error a clean image stays under.
pub const TARGET_RMSE: f64 = 1.0 / 255.0;

#[derive(Clone, Debug, Serialize)]
pub struct DiffusionBenchOptions {
    pub scene: std::path::PathBuf,
    pub size: Option<[u32; 2]>,
    /// Samples per pixel of the WoS rows.
    pub spp: u32,
    /// Samples per pixel of the reference.
    pub reference_spp: u32,
    /// An EXR that keeps the reference (mean, standard error) between runs:
    /// read where it exists at this size, else written.
    pub reference_file: Option<std::path::PathBuf>,
    /// The reference's walk-ending distance (fraction of the domain
    /// width); `None`: a tenth of the scene's `[wos] epsilon`. The walks end
    /// on the side of the curve they are closest to, which biases pixels
    /// beside curves: on the vortex street at 1024×512 the default 5e-4
    /// left 6e-3 RMS against the grid that 5e-5 did not.
    pub reference_epsilon: Option<f64>,
    /// Grid rows (supersample, levels); empty: (1, scene's), (2, scene's).
    pub grid: Vec<(u32, u32)>,
}

#[derive(Debug, Serialize)]
pub struct DiffusionRow {
    pub method: String,
    /// Render time (streamlines excluded).
    pub render_s: f64,
    /// RMSE against the reference, its noise taken out: all pixels, and
    /// pixels at least 2 px from a curve.
    pub rmse: f64,
    pub rmse_far: f64,
    /// Over pixels at least 2 px from a curve and 8 px from every faded
    /// end (where the tips of the closed parts move with h), and over the
    /// pixels within 8 px of a faded end.
    pub rmse_far_from_ends: f64,
    pub rmse_near_ends: f64,
    /// Streamlines plus the render time that reaches an RMSE of 1/255 (all
    /// pixels): measured for the grid, extrapolated by 1/√spp for WoS.
    pub time_to_target_s: f64,
}

#[derive(Debug, Serialize)]
pub struct DiffusionBench {
    pub options: DiffusionBenchOptions,
    pub size: [u32; 2],
    pub lines: usize,
    pub streamlines_s: f64,
    pub reference_s: f64,
    /// The reference's own RMS standard error.
    pub reference_noise: f64,
    /// The reference's walk-ending distance (fraction of the domain width).
    pub reference_epsilon: f64,
    pub far_pixels: usize,
    pub rows: Vec<DiffusionRow>,
    /// Plain WoS's time to target over each row's.
    pub speedup_over_plain_wos: Vec<(String, f64)>,
    pub device: String,
}

/// The distance in pixels that counts as beside a faded end.
const END_PX: f64 = 8.0;

/// Whether each pixel is at least `px` pixels from every curve point.
fn far_mask(lines: &Streamlines, size: [u32; 2], px: f64) -> Vec<bool> {
    mask_from(lines, size, px, false)
}

/// Whether each pixel is at least `px` pixels from every curve point,
/// and (`ends`) only from the points of the faded ends (fade below 1:
/// where the tips of the closed parts move with the height).
fn mask_from(lines: &Streamlines, size: [u32; 2], px: f64, ends: bool) -> Vec<bool> {
    let (w, h) = (size[0] as usize, size[1] as usize);
    let d = lines.domain;
    let (sx, sy) = (d.width() / w as f64, d.height() / h as f64);
    let r = px * sx.max(sy);
    let mut far = vec![true; w * h];
    for l in &lines.lines {
        for (s, f) in l.points.windows(2).zip(l.fade.windows(2)) {
            if ends && f[0] >= 1.0 && f[1] >= 1.0 {
                continue;
            }
            let (a, b) = (s[0], s[1]);
            let (lo, hi) = (a.min(b), a.max(b));
            let i0 = (((lo.x - r - d.xmin) / sx).floor().max(0.0)) as usize;
            let i1 = (((hi.x + r - d.xmin) / sx).ceil().max(0.0) as usize).min(w);
            let j0 = (((d.ymax - hi.y - r) / sy).floor().max(0.0)) as usize;
            let j1 = (((d.ymax - lo.y + r) / sy).ceil().max(0.0) as usize).min(h);
            let ab = b - a;
            let len2 = ab.length_squared();
            for j in j0..j1 {
                for i in i0..i1 {
                    let p = glam::DVec2::new(d.xmin + (i as f64 + 0.5) * sx, d.ymax - (j as f64 + 0.5) * sy);
                    let t = if len2 > 0.0 { ((p - a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
                    if (a + t * ab - p).length() < r {
                        far[j * w + i] = false;
                    }
                }
            }
        }
    }
    far
}

/// Mean, standard error and RMS standard error of a WoS render, and its time.
fn wos_image(
    ctx: &std::sync::Arc<Context>,
    lines: &Streamlines,
    size: [u32; 2],
    settings: &WosSettings,
    d_sep: f64,
    spp: u32,
    seed: u32,
) -> Result<(Vec<f64>, Vec<f64>, f64, f64), crate::Error> {
    let t = Instant::now();
    let (mean, se) = if settings.cache == WosCache::MeanValue {
        let mut pass = WosCachePass::new(ctx, lines, size, settings, d_sep, seed)?;
        super::render_means(ctx, &mut pass, size, spp)?
    } else {
        let mut pass = WosPass::new(ctx, lines, size, settings, d_sep, seed)?;
        super::render_means(ctx, &mut pass, size, spp)?
    };
    let s = t.elapsed().as_secs_f64();
    let noise = (se.iter().map(|e| e * e).sum::<f64>() / se.len() as f64).sqrt();
    Ok((mean, se, noise, s))
}

/// RMSE of `img` against `reference` (whose per-pixel standard errors
/// `se` are taken out) over all pixels and over the `far` ones.
fn errors(img: &[f64], reference: &[f64], se: &[f64], far: &[bool]) -> (f64, f64) {
    let all = vec![true; img.len()];
    (masked_error(img, reference, se, &all), masked_error(img, reference, se, far))
}

/// RMSE over the pixels of `mask`, the reference's noise there taken out.
fn masked_error(img: &[f64], reference: &[f64], se: &[f64], mask: &[bool]) -> f64 {
    let (mut sum, mut noise, mut n) = (0.0, 0.0, 0usize);
    for (((a, b), e), m) in img.iter().zip(reference).zip(se).zip(mask) {
        if *m {
            sum += (a - b) * (a - b);
            noise += e * e;
            n += 1;
        }
    }
    ((sum - noise) / n.max(1) as f64).max(0.0).sqrt()
}

pub fn run(base: &ContextOptions, o: &DiffusionBenchOptions) -> Result<DiffusionBench, crate::Error> {
    let t0 = Instant::now();
    let overrides =
        crate::scene::Overrides { method: Some(crate::scene::Method::Wos), size: o.size, ..Default::default() };
    let job = crate::scene::load_scene(&o.scene, &overrides).map_err(crate::Error::Input)?;
    let lines = crate::job::streamlines_for(&job)?;
    let streamlines_s = t0.elapsed().as_secs_f64();
    let size = crate::scene::resolve_size(job.size, &lines.domain);
    let d_sep = job.streamlines.d_sep_len(&lines.domain);
    let far = far_mask(&lines, size, 2.0);
    let far_from_ends = mask_from(&lines, size, END_PX, true);
    let quiet: Vec<bool> = far.iter().zip(&far_from_ends).map(|(a, b)| *a && *b).collect();
    let near_ends: Vec<bool> = far.iter().zip(&far_from_ends).map(|(a, b)| *a && !b).collect();
    let end_errors = |img: &[f64], reference: &[f64], se: &[f64]| {
        (masked_error(img, reference, se, &quiet), masked_error(img, reference, se, &near_ends))
    };
    let ctx = Context::new(&ContextOptions { backend: BackendRequest::Auto, ..base.clone() })?;
    let log = ctx.validation().clone();
    let out = (|| {
        let independent = WosSettings { sampler: Sampler::Independent, ..job.wos };
        let reference_settings =
            WosSettings { epsilon: o.reference_epsilon.unwrap_or(job.wos.epsilon / 10.0), ..independent };
        reference_settings.check().map_err(|e| crate::Error::Input(format!("--reference-epsilon: {e}")))?;
        let sobol = WosSettings { sampler: Sampler::Sobol, ..job.wos };
        let kept =
            o.reference_file.as_ref().filter(|p| p.exists()).map(|p| crate::output::read_image(p)).transpose()?;
        let (reference, reference_se, reference_s) = match kept {
            Some(r)
                if [r.width, r.height] == size
                    && r.channels == 3
                    && r.data.get(2) == Some(&(reference_settings.epsilon as f32)) =>
            {
                let mean: Vec<f64> = r.data.chunks(3).map(|c| c[0] as f64).collect();
                let se: Vec<f64> = r.data.chunks(3).map(|c| c[1] as f64).collect();
                (mean, se, 0.0)
            }
            Some(_) => {
                return Err(crate::Error::Input(format!(
                    "{}: not a {}x{} reference of this bench at epsilon {:e}",
                    o.reference_file.as_ref().map_or(String::new(), |p| p.display().to_string()),
                    size[0],
                    size[1],
                    reference_settings.epsilon
                )));
            }
            None => {
                let (mean, se, _, s) =
                    wos_image(&ctx, &lines, size, &reference_settings, d_sep, o.reference_spp, job.seed ^ 0x5eed)?;
                if let Some(p) = &o.reference_file {
                    // Channels: mean, standard error, and the epsilon it was made with.
                    let eps = reference_settings.epsilon as f32;
                    let data = mean.iter().zip(&se).flat_map(|(m, e)| [*m as f32, *e as f32, eps]).collect();
                    let raster = crate::raster::Raster { width: size[0], height: size[1], channels: 3, data };
                    crate::output::write_image(p, &raster, crate::output::Encoding::Display, Default::default())?;
                }
                (mean, se, s)
            }
        };
        // A row's errors against the reference (its time to target is the caller's).
        let row = |method: String, render_s: f64, img: &[f64]| {
            let (rmse, rmse_far) = errors(img, &reference, &reference_se, &far);
            let (rmse_far_from_ends, rmse_near_ends) = end_errors(img, &reference, &reference_se);
            DiffusionRow {
                method,
                render_s,
                rmse,
                rmse_far,
                rmse_far_from_ends,
                rmse_near_ends,
                time_to_target_s: f64::INFINITY,
            }
        };
        let mut rows = Vec::new();
        for (name, settings) in [("wos (independent)", &independent), ("wos (sobol)", &sobol)] {
            let (img, _, _, s) = wos_image(&ctx, &lines, size, settings, d_sep, o.spp, job.seed)?;
            let mut r = row(format!("{name}, {} spp", o.spp), s, &img);
            r.time_to_target_s = streamlines_s + s * (r.rmse / TARGET_RMSE).powi(2);
            rows.push(r);
        }
        // Mean value caching with as many walks a pixel: spp / strata rounds.
        let cached = WosSettings { cache: WosCache::MeanValue, ..job.wos };
        let rounds = (o.spp / cached.strata).max(1);
        let (img, _, _, s) = wos_image(&ctx, &lines, size, &cached, d_sep, rounds, job.seed)?;
        let mut r = row(
            format!("wos (mean value caching), {rounds} rounds of {} strata, reach {}", cached.strata, cached.reach),
            s,
            &img,
        );
        r.time_to_target_s = streamlines_s + s * (r.rmse / TARGET_RMSE).powi(2);
        rows.push(r);
        let grids = if o.grid.is_empty() { vec![(1, job.grid.levels), (2, job.grid.levels)] } else { o.grid.clone() };
        for (supersample, levels) in grids {
            let settings = GridSettings { supersample, levels, ..job.grid };
            settings.check().map_err(crate::Error::Input)?;
            let t = Instant::now();
            let (img, f) = crate::render::grid::solve(&ctx, &lines, size, &settings, &mut |_| {})?;
            let s = t.elapsed().as_secs_f64();
            let img: Vec<f64> = img.iter().map(|&v| v as f64).collect();
            let mut r = row(format!("grid, supersample {supersample}, {} levels", f.levels), s, &img);
            r.time_to_target_s = if r.rmse <= TARGET_RMSE { streamlines_s + s } else { f64::INFINITY };
            rows.push(r);
        }
        let noise = (reference_se.iter().map(|e| e * e).sum::<f64>() / reference_se.len() as f64).sqrt();
        Ok::<_, crate::Error>((reference_s, noise, reference_settings.epsilon, rows))
    })();
    let device = ctx.info().name.clone();
    drop(ctx);
    crate::job::check_validation(&log)?;
    let (reference_s, reference_noise, reference_epsilon, rows) = out?;
    let plain = rows[0].time_to_target_s;
    let speedup_over_plain_wos = rows.iter().skip(1).map(|r| (r.method.clone(), plain / r.time_to_target_s)).collect();
    Ok(DiffusionBench {
        options: o.clone(),
        size,
        lines: lines.lines.len(),
        streamlines_s,
        reference_s,
        reference_noise,
        reference_epsilon,
        far_pixels: far.iter().filter(|f| **f).count(),
        rows,
        speedup_over_plain_wos,
        device,
    })
}

impl DiffusionBench {
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "diffusion curves of {} ({} lines) at {}x{}; streamlines {:.2} s; reference: independent WoS at {} spp, epsilon {:.1e} ({:.1} s, noise {:.2e} RMS, taken out below); {} of {} pixels >= 2 px from a curve\n",
            self.options.scene.display(),
            self.lines,
            self.size[0],
            self.size[1],
            self.streamlines_s,
            self.options.reference_spp,
            self.reference_epsilon,
            self.reference_s,
            self.reference_noise,
            self.far_pixels,
            self.size[0] * self.size[1]
        );
        s += "method                                 render s   RMSE all   RMSE far  far, no ends  near ends   time to RMSE 1/255 (s)\n";
        for r in &self.rows {
            s += &format!(
                "{:<38} {:>8.2} {:>10.2e} {:>10.2e} {:>13.2e} {:>10.2e} {:>24.1}\n",
                r.method, r.render_s, r.rmse, r.rmse_far, r.rmse_far_from_ends, r.rmse_near_ends, r.time_to_target_s
            );
        }
        for (m, x) in &self.speedup_over_plain_wos {
            s += &format!("plain WoS's time to target / {m}'s: {x:.1}x\n");
        }
        s += &format!("device: {}\n", self.device);
        s
    }
}
