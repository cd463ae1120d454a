//! Runs a validated [`RenderJob`]: builds the field, places (or reads) the
//! streamlines, renders with the chosen method (its pass from the one
//! factory, `render::make_pass`) and writes the output. The job's field
//! (field.rs), the batch's cache (cache.rs) and the report (report.rs) are
//! its parts.

mod cache;
pub(crate) mod field;
mod report;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub use cache::RenderCache;
pub use field::build_field_of;
use field::{JobField, field_file};
pub use report::{RenderReport, StreamlineTimes};

use crate::Error;
use crate::gpu::{Context, ContextOptions, ValidationLog};
use crate::keys::JobKeys;
use crate::output::{Encoding, WriteOptions, write_image};
use crate::render::accumulate::{Accumulator, ResolveOptions};
use crate::render::color::{ColorSpec, Colorbar};
use crate::render::method::{MethodSettings, PassInputs};
use crate::render::runner::{Pass, Progress, RunOptions, StopRules};
use crate::scene::{RenderJob, resolve_size};
use crate::streamlines::{self, Streamlines};

/// The job's streamlines: read from its lines file, or placed in its field.
pub fn streamlines_for(job: &RenderJob) -> Result<Streamlines, Error> {
    streamlines_timed(job).map(|(s, _)| s)
}

/// [`streamlines_for`], timed.
pub(crate) fn streamlines_timed(job: &RenderJob) -> Result<(Streamlines, StreamlineTimes), Error> {
    streamlines_timed_in(job, &JobField::new(job))
}

/// [`streamlines_timed`], with the field from `field`.
fn streamlines_timed_in(job: &RenderJob, field: &JobField<'_>) -> Result<(Streamlines, StreamlineTimes), Error> {
    let t = Instant::now();
    if let Some(path) = &job.lines {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{}: cannot read: {e}", path.display())))?;
        let s = &job.streamlines;
        let lines =
            streamlines::json::from_json_in(path, &text, s.fade, s.d_sep, s.unit, job.seed).map_err(Error::Input)?;
        // `[field] periodic` over a lines file that does not say it.
        let lines = if crate::field::is_periodic(&job.periodic) && crate::field::not_periodic(&lines.periodic) {
            streamlines::periodic::pieces(&lines, job.periodic)
        } else {
            lines
        };
        if lines.lines.is_empty() && job.method.is_monte_carlo() {
            return Err(Error::Input(format!(
                "{}: no lines: {} needs at least one streamline",
                path.display(),
                job.method.name()
            )));
        }
        return Ok((lines, StreamlineTimes { field_s: 0.0, topology_s: 0.0, placement_s: t.elapsed().as_secs_f64() }));
    }
    let field = field.get()?;
    job.streamlines
        .check_work(&field.domain())
        .map_err(|m| Error::Input(format!("{}: {m}", field_file(job).display())))?;
    let d = field.domain();
    if let Some((k, p)) =
        job.streamlines.seeds.iter().enumerate().find(|(_, p)| !d.contains(glam::DVec2::new(p[0], p[1])))
    {
        return Err(Error::Input(format!(
            "{}: [streamlines] seeds[{k}] = [{}, {}]: outside the domain [{}, {}] x [{}, {}]",
            job.source.display(),
            p[0],
            p[1],
            d.xmin,
            d.xmax,
            d.ymin,
            d.ymax
        )));
    }
    let field_s = t.elapsed().as_secs_f64();
    let (lines, [topology_s, placement_s]) = streamlines::compute_timed(field, &job.streamlines);
    crate::job::field::warn_if_transposed(job, field);
    Ok((lines, StreamlineTimes { field_s, topology_s, placement_s }))
}

/// `--progress`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProgressKind {
    /// A bar on a terminal; JSON lines when stderr is not a terminal.
    Auto,
    Bar,
    Json,
    None,
}

/// The runner's progress for `job` under `options` (`--quiet` wins).
fn progress_of(job: &RenderJob, options: &RenderOptions) -> Progress {
    use std::io::IsTerminal;
    let kind = match options.progress.unwrap_or(ProgressKind::Auto) {
        _ if options.quiet => ProgressKind::None,
        ProgressKind::Auto if std::io::stderr().is_terminal() => ProgressKind::Bar,
        ProgressKind::Auto => ProgressKind::Json,
        k => k,
    };
    match kind {
        ProgressKind::Bar => Progress::Bar,
        ProgressKind::Json => Progress::Json { job: job.output.display().to_string() },
        _ => Progress::None,
    }
}

/// How a render runs, beyond the job itself: the device, the stats file,
/// progress output and interruption.
#[derive(Clone, Default)]
pub struct RenderOptions {
    pub gpu: ContextOptions,
    /// Write the run's figures here as JSON.
    pub stats: Option<PathBuf>,
    /// No progress reports (overrides `progress`).
    pub quiet: bool,
    /// How progress is reported; `None`: a bar on a terminal, else JSON lines.
    pub progress: Option<ProgressKind>,
    /// Set by a Ctrl-C handler: stop after the current batch.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Checkpoint Monte Carlo renders every this many seconds
    /// (`--checkpoint`; see `checkpoint.rs`).
    pub checkpoint_s: Option<f64>,
    /// Go on from the output's checkpoint where there is one (`--resume`).
    pub resume: bool,
    /// A context to render on (a batch keeps one for all its jobs); `None`:
    /// a new one per render.
    pub context: Option<Arc<Context>>,
    /// Streamlines and GPU scenes kept between renders (a batch).
    pub cache: Option<Arc<Mutex<RenderCache>>>,
    /// Recorded in the stats (a batch skips a job whose output has it).
    pub job_hash: Option<String>,
}

/// Fails with the validation layer's summary if it reported any error.
pub fn check_validation(log: &ValidationLog) -> Result<(), Error> {
    match log.summary() {
        Some(summary) => Err(Error::Validation(summary)),
        None => Ok(()),
    }
}

/// How far (a fraction of the domain's longer side) the lines method draws
/// lines across the borders of a periodic domain: a stroke's width and
/// its arrowheads spill over the seam.
const DRAWN_MARGIN: f64 = 0.05;

/// The lines the lines method draws: over a periodic domain, with their
/// copies across its borders.
fn drawn_lines(lines: &Streamlines) -> std::borrow::Cow<'_, Streamlines> {
    let d = lines.domain;
    streamlines::periodic::with_copies(lines, DRAWN_MARGIN * d.width().max(d.height()))
}

/// The lines method's paint for `job` (colour and width along the lines,
/// where it asks for them) and the colour range used.
fn line_paint(
    job: &RenderJob,
    lines: &Streamlines,
    field: &JobField<'_>,
) -> Result<(crate::render::color::LinePaint, Option<[f64; 2]>), Error> {
    use crate::render::color::ColorBy;
    if job.color == ColorBy::None && job.line_width_by == ColorBy::None {
        return Ok(Default::default());
    }
    let f = field.get().map_err(|_| Error::Input(format!("{}: --color needs a [field]", job.source.display())))?;
    let spec = ColorSpec::new(job.color, job.colormap, job.color_range);
    Ok(crate::render::color::paint_lines(lines, f, Some(&spec), job.line_width_by))
}

/// `render -o fig.svg|fig.pdf`: the lines method's drawing as vector art.
fn render_vector(job: &RenderJob, options: &RenderOptions, t0: Instant) -> Result<RenderReport, Error> {
    let out = job.output.display();
    if job.method != crate::render::Method::Lines {
        return Err(Error::Input(format!(
            "{out}: vector output draws the lines method; {} renders pixels (use .png or .exr)",
            job.method.name()
        )));
    }
    let refuse = |what: &str| Err(Error::Input(format!("{out}: {what} applies to pixels, not to vector output")));
    if job.contrast != crate::render::post::Contrast::None {
        return refuse("--contrast");
    }
    if job.colorbar == Colorbar::Append {
        return refuse("--colorbar append");
    }
    if options.checkpoint_s.is_some() || options.resume {
        return Err(Error::Input(format!("{out}: --checkpoint and --resume are for Monte Carlo methods")));
    }
    if let Some(stats) = &options.stats {
        crate::output::check_writable(stats)?;
    }
    let job_field = JobField::new(job);
    let mut report = RenderReport::for_job(job, options);
    let (lines, times) = streamlines_timed_in(job, &job_field)?;
    report.stages = times;
    report.streamlines_s = t0.elapsed().as_secs_f64();
    let size = resolve_size(job.size, &lines.domain);
    report.size = size;
    report.lines = lines.lines.len();
    let t1 = Instant::now();
    let bar_path = (job.colorbar == Colorbar::Separate).then(|| colorbar_path(&job.output));
    if let Some(p) = &bar_path {
        crate::output::check_writable(p)?;
    }
    let drawn = drawn_lines(&lines);
    let (paint, range) = line_paint(job, &drawn, &job_field)?;
    let d = crate::render::vector::write_vector(&job.output, &drawn, size, &job.line_style(&lines.domain), &paint)?;
    report.render_s = t1.elapsed().as_secs_f64();
    if let Some(range) = range {
        let map = ColorSpec::new(job.color, job.colormap, job.color_range).map;
        report.color = Some(job.color);
        report.colormap = Some(map.name());
        report.color_range = Some(range);
        if let Some(p) = &bar_path {
            let (strip, rect) = crate::figure::color_bar(job.color, map, range, size[0])?;
            write_image(p, &strip, Encoding::Display, WriteOptions::default())?;
            let file = Some(p.display().to_string());
            report.colorbar =
                Some(crate::figure::ColorBar { attribute: job.color, colormap: map.name(), range, rect, file });
        }
    }
    report.vector = Some(crate::job::report::VectorReport {
        paths: d.lines.len(),
        arrows: d.arrows.len(),
        bytes: std::fs::metadata(&job.output).map(|m| m.len()).unwrap_or(0),
    });
    if options.stats.is_some() {
        report.placement = Some(placement_report_in(job, &lines, &job_field)?);
    }
    report.total_s = t0.elapsed().as_secs_f64();
    if let Some(path) = &options.stats {
        write_stats(path, &report)?;
    }
    Ok(report)
}

/// Where `--colorbar separate` writes the bar: OUTPUT's stem + `.colorbar.png`.
pub fn colorbar_path(output: &Path) -> PathBuf {
    let stem = output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "image".into());
    output.with_file_name(format!("{stem}.colorbar.png"))
}

/// Seconds between checkpoints with `--resume` and no `--checkpoint`.
pub(crate) const DEFAULT_CHECKPOINT_S: f64 = 60.0;

/// Runs the job and writes its image (and, if asked, its stats).
pub fn render(job: &RenderJob, options: &RenderOptions) -> Result<RenderReport, Error> {
    let t0 = Instant::now();
    // An output that cannot be written fails now, not after the render.
    crate::output::check_writable(&job.output)?;
    if let Some(stats) = &options.stats {
        crate::output::check_writable(stats)?;
    }
    if crate::render::vector::vector_format(&job.output).is_some() {
        return render_vector(job, options, t0);
    }
    let bar_path = (job.colorbar == Colorbar::Separate).then(|| colorbar_path(&job.output));
    if let Some(p) = &bar_path {
        crate::output::check_writable(p)?;
    }
    let (mut raster, encoding, mut report) = render_raster(job, options, None)?;
    let mut separate_bar = None;
    if let (true, Some(range)) = (job.colorbar != Colorbar::None, report.color_range) {
        let map = ColorSpec::new(job.color, job.colormap, job.color_range).map;
        let (mut strip, mut rect) = crate::figure::color_bar(job.color, map, range, raster.width)?;
        if job.colorbar == Colorbar::Append {
            if encoding == Encoding::Radiometric {
                strip.data.iter_mut().for_each(|v| *v = crate::output::srgb_decode(*v));
            }
            rect[1] += raster.height;
            raster = crate::figure::stack(&raster, &strip);
        } else {
            separate_bar = Some(strip);
        }
        report.colorbar = Some(crate::figure::ColorBar {
            attribute: job.color,
            colormap: map.name(),
            range,
            rect,
            file: bar_path.as_ref().map(|p| p.display().to_string()),
        });
    }
    write_image(&job.output, &raster, encoding, WriteOptions { png_bits: job.png_bits, linear: job.linear })?;
    if let (Some(strip), Some(p)) = (&separate_bar, &bar_path) {
        write_image(p, strip, Encoding::Display, WriteOptions::default())?;
    }
    report.total_s = t0.elapsed().as_secs_f64();
    if let Some(path) = &options.stats {
        write_stats(path, &report)?;
    }
    Ok(report)
}

fn write_stats(path: &Path, report: &RenderReport) -> Result<(), Error> {
    crate::output::write_json(path, report)
}

/// Runs the job into an image (post-processed, not written): with `lines`,
/// those streamlines instead of the job's own (the compare sheet draws
/// every method from one set).
pub fn render_raster(
    job: &RenderJob,
    options: &RenderOptions,
    lines: Option<&Streamlines>,
) -> Result<(crate::raster::Raster, Encoding, RenderReport), Error> {
    let t0 = Instant::now();
    let job_field = JobField::new(job);
    // The data files are read for the keys once, where a key is needed.
    let keys = if options.cache.is_some() || options.checkpoint_s.is_some() || options.resume {
        Some(JobKeys::of(job)?)
    } else {
        None
    };
    let mut report = RenderReport::for_job(job, options);
    let owned: Arc<Streamlines>;
    let lines = match lines {
        Some(l) => l,
        None => {
            owned = job_streamlines(job, options, keys.as_ref(), &job_field, &mut report)?;
            &owned
        }
    };
    report.streamlines_s = t0.elapsed().as_secs_f64();
    let size = resolve_size(job.size, &lines.domain);
    report.size = size;
    report.lines = lines.lines.len();
    if job.method == crate::render::Method::Grid && crate::field::is_periodic(&lines.periodic) {
        return Err(Error::Input(format!(
            "{}: the grid method does not solve over a periodic domain yet (its solver has Neumann borders): \
             use wos",
            job.source.display()
        )));
    }
    let (mut raster, encoding) = if job.method == crate::render::Method::Grid {
        on_gpu(options, &mut report, |ctx, report| {
            let t1 = Instant::now();
            let levels = crate::render::grid::levels_of(&job.grid);
            let mut progress = crate::render::runner::StepProgress::new(&progress_of(job, options), "grid", levels);
            let (img, figures) = crate::render::grid::solve(ctx, lines, size, &job.grid, &mut |k| progress.step(k))
                .map_err(|e| in_source(job, e))?;
            progress.finish();
            report.render_s = t1.elapsed().as_secs_f64();
            report.gpu_s = Some(figures.solve_s);
            report.method_stats = Some(crate::render::MethodStats::Grid(figures));
            Ok((crate::raster::Raster { width: size[0], height: size[1], channels: 1, data: img }, Encoding::Display))
        })?
    } else if job.method.on_gpu() {
        on_gpu(options, &mut report, |ctx, report| {
            render_on_gpu(ctx, job, options, keys.as_ref(), lines, &job_field, size, report)
        })?
    } else {
        let t1 = Instant::now();
        let drawn = drawn_lines(lines);
        let (paint, range) = line_paint(job, &drawn, &job_field)?;
        let style = job.line_style(&lines.domain);
        let r = crate::render::lines::render_lines_painted(&drawn, size[0], size[1], &style, &paint);
        report.render_s = t1.elapsed().as_secs_f64();
        if let Some(range) = range {
            // The ink is coloured already: no gray times colormap below.
            report.color = Some(job.color);
            report.colormap = Some(ColorSpec::new(job.color, job.colormap, job.color_range).map.name());
            report.color_range = Some(range);
        }
        (r, Encoding::Display)
    };
    if options.stats.is_some() {
        report.placement = Some(placement_report_in(job, lines, &job_field)?);
    }
    let contrast = crate::render::post::enhance(&mut raster, job.contrast);
    if job.contrast != crate::render::post::Contrast::None || options.stats.is_some() {
        report.contrast = Some(contrast);
    }
    if job.color != crate::render::color::ColorBy::None && job.method != crate::render::Method::Lines {
        let field = job_field.get().map_err(|_| Error::Input("--color needs a [field]".into()))?;
        let spec = crate::render::color::ColorSpec::new(job.color, job.colormap, job.color_range);
        let (colored, range) = crate::render::color::colorize_with_range(&raster, field, &spec);
        raster = colored;
        report.color = Some(job.color);
        report.colormap = Some(spec.map.name());
        report.color_range = Some(range);
    }
    report.total_s = t0.elapsed().as_secs_f64();
    Ok((raster, encoding, report))
}

/// The job's streamlines: from the batch's cache where it has them (under
/// the job's lines key), else placed (and kept there).
fn job_streamlines(
    job: &RenderJob,
    options: &RenderOptions,
    keys: Option<&JobKeys>,
    field: &JobField<'_>,
    report: &mut RenderReport,
) -> Result<Arc<Streamlines>, Error> {
    let cache = options.cache.as_ref().zip(keys);
    if let Some((cache, keys)) = cache {
        let c = cache.lock().map_err(|_| Error::Internal("render cache poisoned".into()))?;
        if let Some(l) = c.lines(keys.lines()) {
            report.reused_streamlines = true;
            return Ok(l);
        }
    }
    let (l, times) = streamlines_timed_in(job, field)?;
    report.stages = times;
    let l = Arc::new(l);
    if let Some((cache, keys)) = cache
        && let Ok(mut c) = cache.lock()
    {
        c.keep_lines(keys.lines(), l.clone());
    }
    Ok(l)
}

/// Renders with the job's GPU pass (from the batch's cache where it has
/// one under the job's render key on this context, else from the factory).
#[allow(clippy::too_many_arguments)]
fn render_on_gpu(
    ctx: &Arc<Context>,
    job: &RenderJob,
    options: &RenderOptions,
    keys: Option<&JobKeys>,
    lines: &Streamlines,
    field: &JobField<'_>,
    size: [u32; 2],
    report: &mut RenderReport,
) -> Result<(crate::raster::Raster, Encoding), Error> {
    let t1 = Instant::now();
    // The context is part of the key: a pass's buffers live on one device.
    let key = keys.map(|k| k.render(size) ^ (Arc::as_ptr(ctx) as usize as u64).rotate_left(17));
    let cached = match (&options.cache, key) {
        (Some(c), Some(key)) => c.lock().ok().and_then(|mut c| c.take_pass(key)),
        _ => None,
    };
    report.reused_geometry = cached.is_some();
    let mut pass = match cached {
        Some(p) => p,
        None => {
            let field = if job.method.needs_field() {
                Some(field.get().map_err(|e| match job.field {
                    None => Error::Input(format!(
                        "{}: {} needs a [field] (a lines file has no vectors)",
                        job.source.display(),
                        job.method.name()
                    )),
                    Some(_) => e,
                })?)
            } else {
                None
            };
            let input = PassInputs {
                lines,
                field,
                size,
                d_sep: job.streamlines.d_sep_len(&lines.domain),
                seed: job.seed,
                settings: MethodSettings { wos: &job.wos, pt: &job.pt, lic: &job.lic },
            };
            crate::render::make_pass(ctx, job.method, &input).map_err(|e| in_source(job, e))?
        }
    };
    let mut acc = Accumulator::new(ctx, size[0], size[1])?;
    report.build_s = t1.elapsed().as_secs_f64();
    let out = run_pass(ctx, pass.as_mut(), &mut acc, job, keys, options, report)?;
    if let (Some(c), Some(key)) = (&options.cache, key)
        && let Ok(mut c) = c.lock()
    {
        c.keep_pass(key, pass);
    }
    Ok(out)
}

/// An input error about the job's geometry, prefixed with the scene file.
fn in_source(job: &RenderJob, e: Error) -> Error {
    match e {
        Error::Input(m) => Error::Input(format!("{}: {m}", job.source.display())),
        other => other,
    }
}

/// Runs `f` on a new context, with the device and backend in the report;
/// a validation error (leaks at device destruction included) fails it.
/// On the options' own context, the validation errors this render added
/// fail it (the context lives on, so leaks show when its owner drops it).
fn on_gpu<T>(
    options: &RenderOptions,
    report: &mut RenderReport,
    f: impl FnOnce(&Arc<Context>, &mut RenderReport) -> Result<T, Error>,
) -> Result<T, Error> {
    let shared = options.context.clone();
    let ctx = match &shared {
        Some(c) => c.clone(),
        None => Context::new(&options.gpu)?,
    };
    let log = ctx.validation().clone();
    let errors_before = log.errors();
    report.backend = Some(ctx.backend());
    report.device = Some(ctx.info().name.clone());
    report.driver = Some(driver_of(&ctx));
    let out = f(&ctx, report);
    drop(ctx);
    if shared.is_none() || log.errors() > errors_before {
        check_validation(&log)?;
    }
    out
}

/// The driver's name and version string.
fn driver_of(ctx: &Context) -> String {
    format!("{} {}", ctx.info().driver_name, ctx.info().driver_info).trim().to_owned()
}

/// Runs a GPU pass through the runner and resolves its image.
fn run_pass(
    ctx: &Arc<Context>,
    pass: &mut dyn Pass,
    acc: &mut Accumulator,
    job: &RenderJob,
    keys: Option<&JobKeys>,
    options: &RenderOptions,
    report: &mut RenderReport,
) -> Result<(crate::raster::Raster, Encoding), Error> {
    let stop = StopRules { spp: job.spp_limit(), time_s: job.time_s, target_error: job.target_error };
    let mut run_options = RunOptions {
        progress: progress_of(job, options),
        interrupt: options.interrupt.clone(),
        notes: !options.quiet,
        ..RunOptions::new(stop)
    };
    // A deterministic pass has nothing to checkpoint.
    let checkpointing = (options.checkpoint_s.is_some() || options.resume) && pass.max_spp() > 1;
    let mut checkpointer = None;
    if checkpointing {
        let keys = match keys {
            Some(k) => *k,
            None => JobKeys::of(job)?,
        };
        let identity = crate::checkpoint::Identity {
            scene_hash: keys.render([acc.width(), acc.height()]),
            scene: job.source.display().to_string(),
            method: job.method.name().to_owned(),
            seed: job.seed,
            size: [acc.width(), acc.height()],
            device: ctx.info().name.clone(),
            driver: driver_of(ctx),
            backend: ctx.backend().to_string(),
        };
        let c = crate::checkpoint::Checkpointer::new(&job.output, identity);
        if options.resume {
            if let Some((state, warning)) = c.load()? {
                if let Some(w) = warning {
                    log::warn!("{w}");
                }
                acc.load(&state.sums)?;
                acc.load_squares(&state.sums2)?;
                run_options.start_spp = state.spp;
                report.resumed_from_spp = Some(state.spp);
            } else {
                log::info!("{}: no checkpoint: starting from 0 spp", job.output.display());
            }
        }
        run_options.checkpoint_every_s = options.checkpoint_s.unwrap_or(DEFAULT_CHECKPOINT_S);
        report.checkpoint = Some(crate::checkpoint::sidecar_path(&job.output).display().to_string());
        checkpointer = Some(c);
    }
    let acc_ref: &Accumulator = acc;
    let mut hook = |spp: u32| -> Result<(), Error> {
        let c = checkpointer.as_mut().expect("hook only with a checkpointer");
        c.write(&crate::checkpoint::State { spp, sums: acc_ref.save()?, sums2: acc_ref.save_squares()? })
    };
    let run = crate::render::runner::run_with(
        ctx,
        pass,
        acc_ref,
        &run_options,
        if checkpointing { Some(&mut hook) } else { None },
    )?;
    let acc = acc_ref;
    report.gpu_memory_bytes = Some(ctx.memory_in_use());
    let (raster, _) = acc.resolve(ResolveOptions::default())?;
    report.spp = Some(run.spp);
    report.spp_max = (run.spp_max > run.spp).then_some(run.spp_max);
    report.stopped_by = Some(run.stopped_by);
    report.render_s = run.render_s;
    report.batches = Some(run.batches);
    report.samples_per_s = Some(run.samples_per_s);
    // From one sample a pixel the error is unknown, not 0.
    report.mean_std_error = (run.spp >= 2).then_some(run.mean_std_error);
    report.gpu_s = Some(run.gpu_s);
    report.method_stats = Some(pass.stats(&run));
    let raster = match pass.channels() {
        // Gray passes write the same value to r, g, b: keep it exactly.
        1 => crate::raster::Raster {
            width: raster.width,
            height: raster.height,
            channels: 1,
            data: raster.data.chunks_exact(4).map(|p| p[0]).collect(),
        },
        n => raster.with_channels(n),
    };
    Ok((raster, pass.encoding()))
}

/// The placement report of `lines` (the job's streamlines), measured
/// against the job's field where the lines come from one.
fn placement_report_in(
    job: &RenderJob,
    lines: &Streamlines,
    field: &JobField<'_>,
) -> Result<streamlines::report::PlacementReport, Error> {
    let field = match &job.field {
        Some(_) if job.lines.is_none() => Some(field.get()?),
        _ => None,
    };
    let d_sep = job.streamlines.d_sep_len(&lines.domain);
    Ok(streamlines::report::of_streamlines(lines, d_sep, field))
}

/// Writes the job's streamlines as an interchange file (atomically): JSON,
/// or VTK XML PolyData for ParaView (`.vtp`); with `report`, the placement
/// report too. Returns the line count and the time spent building the field
/// and placing the lines (not writing them).
pub fn write_streamlines_with(
    job: &RenderJob,
    out: &Path,
    report: bool,
) -> Result<(usize, StreamlineTimes, Option<streamlines::report::PlacementReport>), Error> {
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !matches!(ext.as_str(), "json" | "vtp" | "svg" | "pdf") {
        return Err(Error::Input(format!(
            "{}: unsupported streamline format {ext:?} (use .json, .vtp for ParaView, or .svg/.pdf for a drawing)",
            out.display()
        )));
    }
    let job_field = JobField::new(job);
    let (lines, times) = streamlines_timed_in(job, &job_field)?;
    let params = serde_json::json!({
        "d_sep": job.streamlines.d_sep,
        "d_sep_unit": job.streamlines.unit,
        "d_test": job.streamlines.d_test,
        "fade": job.streamlines.fade,
        "separatrices": job.streamlines.separatrices,
        "gap_fill": job.streamlines.gap_fill,
        "step": job.streamlines.step,
        "seeds": job.streamlines.seeds.len(),
        "seed": job.seed,
        "source": job.source.display().to_string(),
    });
    if matches!(ext.as_str(), "svg" | "pdf") {
        let size = resolve_size(job.size, &lines.domain);
        let drawn = drawn_lines(&lines);
        let (paint, _) = line_paint(job, &drawn, &job_field)?;
        crate::render::vector::write_vector(out, &drawn, size, &job.line_style(&lines.domain), &paint)?;
        let r = if report { Some(placement_report_in(job, &lines, &job_field)?) } else { None };
        return Ok((lines.lines.len(), times, r));
    }
    let (what, text) = match ext.as_str() {
        "vtp" => ("VTP", streamlines::vtp::to_vtp(&lines)),
        _ => ("JSON", streamlines::json::to_json(&lines, params)),
    };
    crate::output::write_atomic(out, |f| {
        use std::io::Write;
        f.write_all(text.as_bytes()).map_err(|e| (what, e.to_string()))
    })?;
    let r = if report { Some(placement_report_in(job, &lines, &job_field)?) } else { None };
    Ok((lines.lines.len(), times, r))
}
