//! Runs a validated [`RenderJob`]: builds the field, places (or reads) the
//! streamlines, renders with the chosen method and writes the output.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::Error;
use crate::field::{FieldSpec, VectorField};
use crate::gpu::{Backend, Context, ContextOptions, ValidationLog};
use crate::output::{Encoding, WriteOptions, write_image};
use crate::render::accumulate::{Accumulator, ResolveOptions};
use crate::render::lic::{LicInput, LicPass};
use crate::render::pathtrace::PtPass;
use crate::render::runner::{Pass, Progress, RunOptions, StopRules, StoppedBy};
use crate::render::wos::WosPass;
use crate::scene::{Method, RenderJob, resolve_size};
use crate::streamlines::{self, Streamlines};

/// The job's field (`spec`, then `[field] subtract`): bad input names the
/// scene file too (a data file's own errors already name that file, and a
/// field file given directly is the job's source).
pub fn build_field_of(job: &RenderJob, spec: &FieldSpec) -> Result<Box<dyn VectorField>, Error> {
    let field = crate::field::spec::build(spec).map_err(|e| {
        let m = e.to_string();
        if m.starts_with(&job.source.display().to_string()) {
            Error::Input(m)
        } else {
            Error::Input(format!("{}: {m}", job.source.display()))
        }
    })?;
    match job.subtract {
        None => Ok(field),
        Some(s) => Ok(Box::new(
            crate::field::Subtracted::new(field, s)
                .map_err(|m| Error::Input(format!("{}: [field] subtract: {m}", job.source.display())))?,
        )),
    }
}

/// A job's field, built on first use and then shared by placement, LIC, the
/// placement report and colouring (a Borromean slice or a large grid file
/// took as long to build as to place, once per use).
struct JobField<'a> {
    job: &'a RenderJob,
    field: std::cell::OnceCell<Box<dyn VectorField>>,
}

impl<'a> JobField<'a> {
    fn new(job: &'a RenderJob) -> JobField<'a> {
        JobField { job, field: std::cell::OnceCell::new() }
    }

    /// The field of `spec` (the job's own), built the first time.
    fn get(&self, spec: &FieldSpec) -> Result<&dyn VectorField, Error> {
        if let Some(f) = self.field.get() {
            return Ok(f.as_ref());
        }
        let built = build_field_of(self.job, spec)?;
        Ok(self.field.get_or_init(|| built).as_ref())
    }
}

/// The job's streamlines: read from its lines file, or placed in its field.
pub fn streamlines_for(job: &RenderJob) -> Result<Streamlines, Error> {
    streamlines_timed(job).map(|(s, _)| s)
}

/// Seconds spent on the two steps of [`streamlines_for`].
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StreamlineTimes {
    /// Building the field (loading and checking a grid file).
    pub field_s: f64,
    /// Critical points and separatrices.
    pub topology_s: f64,
    /// Placement and fading (or reading a lines file).
    pub placement_s: f64,
}

/// [`streamlines_for`], timed.
pub fn streamlines_timed(job: &RenderJob) -> Result<(Streamlines, StreamlineTimes), Error> {
    streamlines_timed_in(job, &JobField::new(job))
}

/// [`streamlines_timed`], with the field from `field`.
fn streamlines_timed_in(job: &RenderJob, field: &JobField<'_>) -> Result<(Streamlines, StreamlineTimes), Error> {
    let t = Instant::now();
    if let Some(path) = &job.lines {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{}: cannot read: {e}", path.display())))?;
        let lines = streamlines::json::from_json(path, &text, job.streamlines.fade, job.streamlines.d_sep, job.seed)
            .map_err(Error::Input)?;
        if lines.lines.is_empty() && job.method.is_monte_carlo() {
            return Err(Error::Input(format!(
                "{}: no lines: {} needs at least one streamline",
                path.display(),
                job.method.name()
            )));
        }
        return Ok((lines, StreamlineTimes { field_s: 0.0, topology_s: 0.0, placement_s: t.elapsed().as_secs_f64() }));
    }
    let spec = job.field.as_ref().ok_or_else(|| Error::Input("no field and no lines file".into()))?;
    let field = field.get(spec)?;
    job.streamlines
        .check_work(&field.domain())
        .map_err(|m| Error::Input(format!("{}: {m}", field_file(job).display())))?;
    let field_s = t.elapsed().as_secs_f64();
    let (lines, [topology_s, placement_s]) = streamlines::compute_timed(field, &job.streamlines);
    Ok((lines, StreamlineTimes { field_s, topology_s, placement_s }))
}

/// The file a job's field comes from (its data file, else the scene).
fn field_file(job: &RenderJob) -> &Path {
    match &job.field {
        Some(FieldSpec::File { path, .. }) => path,
        _ => &job.source,
    }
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

/// How many streamline sets a [`RenderCache`] keeps.
const CACHED_LINE_SETS: usize = 4;

/// What a batch keeps between its jobs: the last streamline sets, and the
/// last WoS and PT passes (their geometry, acceleration structure and
/// pipelines), each under the hash of everything it was made from.
#[derive(Default)]
pub struct RenderCache {
    lines: Vec<(u64, Arc<Streamlines>)>,
    wos: Option<(u64, WosPass)>,
    pt: Option<(u64, PtPass)>,
}

impl RenderCache {
    /// Drops everything (GPU objects first: before their context goes).
    pub fn clear(&mut self) {
        self.wos = None;
        self.pt = None;
        self.lines.clear();
    }
}

/// The cache's pass under `key` (counters reset), else a new one; and
/// whether it was reused.
fn take_pass<P>(
    options: &RenderOptions,
    slot: impl FnOnce(&mut RenderCache) -> &mut Option<(u64, P)>,
    key: u64,
    reset: impl FnOnce(&mut P),
    make: impl FnOnce() -> Result<P, Error>,
) -> Result<(P, bool), Error> {
    let cached = options.cache.as_ref().and_then(|c| {
        let mut c = c.lock().ok()?;
        slot(&mut c).take_if(|(k, _)| *k == key).map(|(_, p)| p)
    });
    match cached {
        Some(mut p) => {
            reset(&mut p);
            Ok((p, true))
        }
        None => Ok((make()?, false)),
    }
}

/// Keeps `pass` in the cache (a batch) for the next job with its key.
fn keep_pass<P>(
    options: &RenderOptions,
    slot: impl FnOnce(&mut RenderCache) -> &mut Option<(u64, P)>,
    key: u64,
    pass: P,
) {
    if let Some(c) = &options.cache
        && let Ok(mut c) = c.lock()
    {
        *slot(&mut c) = Some((key, pass));
    }
}

/// The hash of what a job's streamlines are made from.
fn lines_key(job: &RenderJob) -> Result<u64, Error> {
    let mut h = crate::checkpoint::Fnv::default();
    h.update(
        format!("{:?}|{:?}|{:?}|{:?}|{}", job.field, job.subtract, job.lines, job.streamlines, job.seed).as_bytes(),
    );
    crate::checkpoint::hash_inputs(job, &mut h)?;
    Ok(h.finish())
}

/// The hash of what a job's GPU pass is made from (on context `ctx`).
fn pass_key(lines: u64, job: &RenderJob, size: [u32; 2], ctx: &Arc<Context>) -> u64 {
    let mut h = crate::checkpoint::Fnv::default();
    let settings = match job.method {
        Method::Pt => format!("{:?}", job.pt),
        _ => format!("{:?}", job.wos),
    };
    let text = format!("{lines}|{:?}|{settings}|{size:?}|{}|{:p}", job.method, job.seed, Arc::as_ptr(ctx));
    h.update(text.as_bytes());
    h.finish()
}

/// What a render did: the `--stats` file and the `--json` report.
#[derive(Debug, serde::Serialize)]
pub struct RenderReport {
    /// flowmc's version (a checkpoint or a comparison names what made it).
    pub version: &'static str,
    pub output: String,
    pub method: Method,
    /// The geometry-query backend (GPU methods).
    pub backend: Option<Backend>,
    pub device: Option<String>,
    /// The Vulkan driver: name and version string (GPU methods).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub driver: Option<String>,
    pub size: [u32; 2],
    pub lines: usize,
    /// Samples per pixel done (Monte Carlo methods).
    pub spp: Option<u32>,
    pub seed: u32,
    pub stopped_by: Option<StoppedBy>,
    /// Field, topology and placement together (0 where a batch reused them).
    pub streamlines_s: f64,
    /// Its stages: building the field (loading a grid), critical points and
    /// separatrices, placement and fading.
    pub stages: StreamlineTimes,
    /// Uploading geometry and building its acceleration structure.
    pub build_s: f64,
    pub render_s: f64,
    pub total_s: f64,
    pub batches: Option<u32>,
    pub samples_per_s: Option<f64>,
    pub mean_std_error: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wos: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lic: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pt: Option<serde_json::Value>,
    /// GPU time of the pass's batches (timestamps).
    pub gpu_s: Option<f64>,
    /// Device memory in use during the render (allocated, and the memory
    /// blocks reserved for it), read when the passes ended.
    pub gpu_memory_bytes: Option<[u64; 2]>,
    /// The samples per pixel a resumed render started from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed_from_spp: Option<u32>,
    /// The placement report of the streamlines (with `--stats`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placement: Option<streamlines::report::PlacementReport>,
    /// The batch's hash of the job (see `checkpoint::output_hash`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_hash: Option<String>,
    /// A batch took the streamlines / the GPU scene from an earlier job.
    pub reused_streamlines: bool,
    pub reused_geometry: bool,
    /// The checkpoint sidecar this render wrote.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<String>,
    /// The contrast enhancement and the RMS contrast before and after.
    pub contrast: Option<crate::render::post::ContrastReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color: Option<crate::render::color::ColorBy>,
    /// The attribute values at the colormap's ends.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color_range: Option<[f64; 2]>,
}

/// Fails with the validation layer's summary if it reported any error.
pub fn check_validation(log: &ValidationLog) -> Result<(), Error> {
    match log.summary() {
        Some(summary) => Err(Error::Validation(summary)),
        None => Ok(()),
    }
}

/// Seconds between checkpoints with `--resume` and no `--checkpoint`.
pub const DEFAULT_CHECKPOINT_S: f64 = 60.0;

/// Runs the job and writes its image (and, if asked, its stats).
pub fn render(job: &RenderJob, options: &RenderOptions) -> Result<RenderReport, Error> {
    let t0 = Instant::now();
    // An output that cannot be written fails now, not after the render.
    crate::output::check_writable(&job.output)?;
    if let Some(stats) = &options.stats {
        crate::output::check_writable(stats)?;
    }
    let (raster, encoding, mut report) = render_raster(job, options, None)?;
    write_image(&job.output, &raster, encoding, WriteOptions { png_bits: job.png_bits, linear: job.linear })?;
    report.total_s = t0.elapsed().as_secs_f64();
    if let Some(path) = &options.stats {
        let text = serde_json::to_string_pretty(&report).map_err(|e| Error::Input(format!("JSON: {e}")))?;
        crate::output::write_atomic(path, |f| {
            use std::io::Write;
            f.write_all(text.as_bytes()).and_then(|_| f.write_all(b"\n")).map_err(|e| ("JSON", e.to_string()))
        })?;
    }
    Ok(report)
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
    let owned: Arc<Streamlines>;
    let mut reused_streamlines = false;
    let mut stages = StreamlineTimes::default();
    let mut key = 0;
    let lines = match lines {
        Some(l) => l,
        None => {
            let cached = match &options.cache {
                Some(cache) => {
                    key = lines_key(job)?;
                    let c = cache.lock().map_err(|_| Error::Input("render cache poisoned".into()))?;
                    c.lines.iter().find(|(k, _)| *k == key).map(|(_, l)| l.clone())
                }
                None => None,
            };
            owned = match cached {
                Some(l) => {
                    reused_streamlines = true;
                    l
                }
                None => {
                    let (l, times) = streamlines_timed_in(job, &job_field)?;
                    stages = times;
                    let l = Arc::new(l);
                    if let Some(cache) = &options.cache
                        && let Ok(mut c) = cache.lock()
                    {
                        c.lines.retain(|(k, _)| *k != key);
                        c.lines.push((key, l.clone()));
                        if c.lines.len() > CACHED_LINE_SETS {
                            c.lines.remove(0);
                        }
                    }
                    l
                }
            };
            &owned
        }
    };
    let lines_key = key;
    let streamlines_s = t0.elapsed().as_secs_f64();
    let size = resolve_size(job.size, &lines.domain);
    let mut report = RenderReport {
        version: env!("CARGO_PKG_VERSION"),
        output: job.output.display().to_string(),
        method: job.method,
        backend: None,
        device: None,
        driver: None,
        size,
        lines: lines.lines.len(),
        spp: None,
        seed: job.seed,
        stopped_by: None,
        streamlines_s,
        stages,
        build_s: 0.0,
        render_s: 0.0,
        total_s: 0.0,
        batches: None,
        samples_per_s: None,
        mean_std_error: None,
        wos: None,
        lic: None,
        pt: None,
        gpu_s: None,
        resumed_from_spp: None,
        gpu_memory_bytes: None,
        placement: None,
        job_hash: options.job_hash.clone(),
        reused_streamlines: false,
        reused_geometry: false,
        checkpoint: None,
        contrast: None,
        color: None,
        color_range: None,
    };
    let (raster, encoding) = match job.method {
        Method::Lines => {
            let t1 = Instant::now();
            let r = crate::render::lines::render_lines(lines, size[0], size[1], job.line_width_px);
            report.render_s = t1.elapsed().as_secs_f64();
            (r, Encoding::Display)
        }
        Method::Wos => on_gpu(options, &mut report, |ctx, report| {
            let t1 = Instant::now();
            let d_sep = job.streamlines.d_sep * lines.domain.width();
            let key = pass_key(lines_key, job, size, ctx);
            let (mut pass, reused) = take_pass(
                options,
                |c| &mut c.wos,
                key,
                WosPass::reset_counters,
                || WosPass::new(ctx, lines, size, &job.wos, d_sep, job.seed).map_err(|e| in_source(job, e)),
            )?;
            report.reused_geometry = reused;
            let mut acc = Accumulator::new(ctx, size[0], size[1])?;
            report.build_s = t1.elapsed().as_secs_f64();
            let out = run_pass(ctx, &mut pass, &mut acc, job, options, report)?;
            report.wos = Some(pass.stats());
            keep_pass(options, |c| &mut c.wos, key, pass);
            Ok(out)
        })?,
        Method::Lic => {
            let spec = job.field.as_ref().ok_or_else(|| {
                Error::Input(format!("{}: lic needs a [field] (a lines file has no vectors)", job.source.display()))
            })?;
            let field = job_field.get(spec)?;
            on_gpu(options, &mut report, |ctx, report| {
                let t1 = Instant::now();
                let input = LicInput::new(field, size, job.seed);
                let mut pass = LicPass::new(ctx, &input, &job.lic)?;
                let mut acc = Accumulator::new(ctx, size[0], size[1])?;
                report.build_s = t1.elapsed().as_secs_f64();
                // Deterministic: one sample a pixel whatever spp says; nothing
                // to checkpoint.
                let one = RenderJob { spp: 1, time_s: None, target_error: None, ..job.clone() };
                let plain = RenderOptions { checkpoint_s: None, resume: false, ..options.clone() };
                let out = run_pass(ctx, &mut pass, &mut acc, &one, &plain, report)?;
                report.lic = Some(pass.stats());
                Ok(out)
            })?
        }
        Method::Pt => on_gpu(options, &mut report, |ctx, report| {
            let t1 = Instant::now();
            let d_sep = job.streamlines.d_sep * lines.domain.width();
            let key = pass_key(lines_key, job, size, ctx);
            let (mut pass, reused) = take_pass(
                options,
                |c| &mut c.pt,
                key,
                PtPass::reset_counters,
                || PtPass::new(ctx, lines, size, &job.pt, d_sep, job.seed).map_err(|e| in_source(job, e)),
            )?;
            report.reused_geometry = reused;
            let mut acc = Accumulator::new(ctx, size[0], size[1])?;
            report.build_s = t1.elapsed().as_secs_f64();
            let out = run_pass(ctx, &mut pass, &mut acc, job, options, report)?;
            report.pt = Some(serde_json::to_value(pass.figures(report.render_s)).unwrap_or_default());
            keep_pass(options, |c| &mut c.pt, key, pass);
            Ok(out)
        })?,
    };
    report.reused_streamlines = reused_streamlines;
    if options.stats.is_some() {
        report.placement = Some(placement_report_in(job, lines, &job_field)?);
    }
    let mut raster = raster;
    let contrast = crate::render::post::enhance(&mut raster, job.contrast);
    if job.contrast != crate::render::post::Contrast::None || options.stats.is_some() {
        report.contrast = Some(contrast);
    }
    if job.color != crate::render::color::ColorBy::None {
        let spec = job.field.as_ref().ok_or_else(|| Error::Input("--color needs a [field]".into()))?;
        let field = job_field.get(spec)?;
        let (colored, range) = crate::render::color::colorize_with_range(&raster, field, job.color);
        raster = colored;
        report.color = Some(job.color);
        report.color_range = Some(range);
    }
    report.total_s = t0.elapsed().as_secs_f64();
    Ok((raster, encoding, report))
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
    options: &RenderOptions,
    report: &mut RenderReport,
) -> Result<(crate::raster::Raster, Encoding), Error> {
    let stop = StopRules { spp: job.spp, time_s: job.time_s, target_error: job.target_error };
    let mut run_options = RunOptions {
        progress: progress_of(job, options),
        interrupt: options.interrupt.clone(),
        ..RunOptions::new(stop)
    };
    let checkpointing = options.checkpoint_s.is_some() || options.resume;
    let mut checkpointer = None;
    if checkpointing {
        let identity = crate::checkpoint::Identity {
            scene_hash: crate::checkpoint::render_hash(job, [acc.width(), acc.height()])?,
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
    report.stopped_by = Some(run.stopped_by);
    report.render_s = run.render_s;
    report.batches = Some(run.batches);
    report.samples_per_s = Some(run.samples_per_s);
    report.mean_std_error = Some(run.mean_std_error);
    report.gpu_s = Some(run.gpu_s);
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
pub fn placement_report(job: &RenderJob, lines: &Streamlines) -> Result<streamlines::report::PlacementReport, Error> {
    placement_report_in(job, lines, &JobField::new(job))
}

fn placement_report_in(
    job: &RenderJob,
    lines: &Streamlines,
    field: &JobField<'_>,
) -> Result<streamlines::report::PlacementReport, Error> {
    let field = match &job.field {
        Some(spec) if job.lines.is_none() => Some(field.get(spec)?),
        _ => None,
    };
    let d_sep = job.streamlines.d_sep * lines.domain.width();
    Ok(streamlines::report::of_streamlines(lines, d_sep, field))
}

/// Writes the job's streamlines as an interchange file (atomically): JSON,
/// or VTK XML PolyData for ParaView (`.vtp`).
/// Returns the line count and the time spent building the field and placing
/// the lines (not writing them).
pub fn write_streamlines(job: &RenderJob, out: &Path) -> Result<(usize, StreamlineTimes), Error> {
    write_streamlines_with(job, out, false).map(|(n, t, _)| (n, t))
}

/// [`write_streamlines`], and with `report` the placement report.
pub fn write_streamlines_with(
    job: &RenderJob,
    out: &Path,
    report: bool,
) -> Result<(usize, StreamlineTimes, Option<streamlines::report::PlacementReport>), Error> {
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !matches!(ext.as_str(), "json" | "vtp") {
        return Err(Error::Input(format!(
            "{}: unsupported streamline format {ext:?} (use .json, or .vtp for ParaView)",
            out.display()
        )));
    }
    let job_field = JobField::new(job);
    let (lines, times) = streamlines_timed_in(job, &job_field)?;
    let params = serde_json::json!({
        "d_sep": job.streamlines.d_sep,
        "d_test": job.streamlines.d_test,
        "fade": job.streamlines.fade,
        "separatrices": job.streamlines.separatrices,
        "gap_fill": job.streamlines.gap_fill,
        "seed": job.seed,
        "source": job.source.display().to_string(),
    });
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
