//! The `flowmc` command line: clap structs in, a validated job out, the
//! library does the work, and errors come out as one line
//! (`flowmc: error: ...`) with exit code 2 for bad input, 1 for device or
//! internal failures.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use flowmc::Error;
use flowmc::gpu::{BackendRequest, ContextOptions};
use flowmc::scene::{Method, Overrides, RenderJob};

/// Monte Carlo 2D flow visualization (Tian & Günther): Walk-on-Spheres
/// diffusion curves and path-traced streamline strips, on Vulkan.
#[derive(Parser)]
#[command(name = "flowmc", version, about, propagate_version = true)]
struct Cli {
    #[command(flatten)]
    gpu: GpuArgs,
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Args)]
struct GpuArgs {
    /// Vulkan device: index, UUID or a substring of its name (see `flowmc info`).
    #[arg(long, global = true, value_name = "INDEX|UUID|NAME")]
    device: Option<String>,
    /// Geometry-query backend: auto (rq on GPUs with ray queries, bvh on CPU
    /// devices or without them), rq (ray queries), bvh (compute BVH).
    #[arg(long, global = true, value_enum, default_value_t = BackendRequest::Auto)]
    backend: BackendRequest,
    /// Enable the Vulkan validation layer; validation errors make the command fail.
    #[arg(long, global = true, env = "FLOWMC_VALIDATION", value_parser = clap::builder::FalseyValueParser::new())]
    validate: bool,
    /// Longest wait for one GPU submission, in seconds.
    #[arg(long, global = true, value_name = "SECONDS", default_value_t = 300.0)]
    timeout: f64,
}

#[derive(Args)]
struct JobArgs {
    /// A scene file (.toml) or a field file (.vtk, .vti, .am, .npy, .nrrd, .nhdr).
    input: PathBuf,
    /// Render method (default: the scene's, else lines).
    #[arg(long, value_enum)]
    method: Option<Method>,
    /// Image size in pixels, WIDTHxHEIGHT; a 0 keeps the domain's aspect ratio.
    #[arg(long, value_name = "WxH", value_parser = flowmc::scene::parse_size)]
    size: Option<[u32; 2]>,
    /// Samples per pixel (Monte Carlo methods; default 64). With --time or
    /// --target-error it is the most it may take; without it those rules
    /// alone stop the render (up to the safety limit of 2^20 spp).
    #[arg(long)]
    spp: Option<u32>,
    /// Stop after this many seconds of rendering (Monte Carlo methods).
    #[arg(long, value_name = "SECONDS")]
    time: Option<f64>,
    /// Stop when the mean per-pixel standard error of the mean falls below E.
    #[arg(long, value_name = "E")]
    target_error: Option<f64>,
    /// Seed of every random choice (line grays and heights, samples).
    #[arg(long)]
    seed: Option<u32>,
    /// Render these streamlines (a `flowmc streamlines` JSON file) instead of placing new ones.
    #[arg(long, value_name = "FILE")]
    lines: Option<PathBuf>,
    /// The field repeats along these axes, its domain one period
    /// (`[field] periodic`): x, y, xy, or none.
    #[arg(long, value_name = "AXES", value_parser = flowmc::scene::parse_periodic_axes)]
    periodic: Option<[bool; 2]>,
    /// Streamline separation, as a fraction of the domain width.
    #[arg(long, value_name = "FRACTION")]
    d_sep: Option<f64>,
    /// Line width in pixels (lines method).
    #[arg(long, value_name = "PX")]
    line_width: Option<f64>,
    /// How the lines method draws faded ends: fade (lighter) or taper
    /// (narrower; what vector output draws).
    #[arg(long, value_enum)]
    line_ends: Option<flowmc::render::lines::LineEnds>,
    /// The lines method's width follows this attribute (0.2 to 1 times
    /// --line-width, by |value| over its 99th percentile along the lines).
    #[arg(long, value_enum, value_name = "ATTRIBUTE")]
    line_width_by: Option<flowmc::render::color::ColorBy>,
    /// Arrowheads along the lines showing the flow's direction (lines method).
    #[arg(long)]
    arrows: bool,
    /// Arrowheads this many d_sep apart along a line (default 5).
    #[arg(long, value_name = "D_SEP")]
    arrow_spacing: Option<f64>,
    /// Contrast enhancement of the output: a 1–99 percentile stretch,
    /// histogram equalization or CLAHE.
    #[arg(long, value_enum)]
    contrast: Option<flowmc::render::post::Contrast>,
    /// A second attribute in colour, modulating the gray image: speed
    /// (viridis) or vorticity (red counter-clockwise, blue clockwise); the
    /// lines method colours its ink, along each line.
    #[arg(long, value_enum)]
    color: Option<flowmc::render::color::ColorBy>,
    /// The colormap of --color: viridis, magma, inferno, plasma, cividis,
    /// turbo, rdbu, piyg, brbg, coolwarm, gray; NAME_r reversed (default:
    /// viridis for speed, rdbu_r for vorticity).
    #[arg(long, value_name = "NAME", value_parser = clap::value_parser!(flowmc::render::color::Colormap))]
    colormap: Option<flowmc::render::color::Colormap>,
    /// The --color values at the colormap's ends (default: from the image,
    /// its 99th percentile); give one range to renders that must share a scale.
    #[arg(long, value_name = "MIN,MAX", value_parser = flowmc::render::color::parse_range, allow_hyphen_values = true)]
    color_range: Option<[f64; 2]>,
    /// A colour bar for --color: appended under the image, or written
    /// beside it as OUTPUT's stem + .colorbar.png.
    #[arg(long, value_enum, value_name = "WHERE")]
    colorbar: Option<flowmc::render::color::Colorbar>,
    /// Write 16-bit PNG.
    #[arg(long)]
    png16: bool,
    /// Write raw (linear) values to PNG, without sRGB encoding.
    #[arg(long)]
    linear: bool,
}

impl JobArgs {
    fn job(&self, output: Option<PathBuf>) -> Result<RenderJob, Error> {
        let o = Overrides {
            method: self.method,
            size: self.size,
            spp: self.spp,
            seed: self.seed,
            output,
            lines: self.lines.clone(),
            periodic: self.periodic,
            d_sep: self.d_sep,
            line_width: self.line_width,
            line_ends: self.line_ends,
            line_width_by: self.line_width_by,
            arrows: self.arrows.then_some(true),
            arrow_spacing: self.arrow_spacing,
            png_bits: self.png16.then_some(16),
            linear: self.linear,
            time_s: self.time,
            target_error: self.target_error,
            contrast: self.contrast,
            color: self.color,
            colormap: self.colormap,
            color_range: self.color_range,
            colorbar: self.colorbar,
        };
        let is_scene = self.input.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        let job = if is_scene {
            flowmc::scene::load_scene(&self.input, &o)
        } else {
            flowmc::scene::job_for_field_file(&self.input, &o).map_err(|m| format!("{}: {m}", self.input.display()))
        };
        job.map_err(Error::Input)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene or a field file to PNG or EXR.
    Render {
        #[command(flatten)]
        job: JobArgs,
        /// Output file (.png or .exr); default: next to the input, named after it and the method.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Print a JSON report instead of a line.
        #[arg(long)]
        json: bool,
        /// Write the run's figures (times, spp, errors, the method's counters) as JSON.
        #[arg(long, value_name = "FILE.json")]
        stats: Option<PathBuf>,
        /// No progress reports.
        #[arg(short, long)]
        quiet: bool,
        /// Progress on stderr: auto (a bar on a terminal, else JSON lines:
        /// `progress` events with spp, samples/s and ETA, then `done`), bar,
        /// json, none.
        #[arg(long, value_enum, value_name = "HOW")]
        progress: Option<flowmc::job::ProgressKind>,
        /// Write a checkpoint of a Monte Carlo render (OUTPUT.ckpt.json and
        /// its data) every SECONDS, and when it ends; 0: after every pass.
        #[arg(long, value_name = "SECONDS")]
        checkpoint: Option<f64>,
        /// Go on from OUTPUT's checkpoint (the same scene, seed and flowmc
        /// version), to --spp in all; without one, start from 0.
        #[arg(long)]
        resume: bool,
    },
    /// Render several methods of a scene side by side on one labelled sheet
    /// (the paper's Fig. 1), from one streamline set.
    Compare {
        /// A scene file (.toml).
        input: PathBuf,
        /// The sheet (.png or .exr).
        #[arg(short, long)]
        output: PathBuf,
        /// The methods, in order (pt renders its own, denser streamline set).
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = flowmc::compare::ALL)]
        methods: Vec<Method>,
        /// Each panel's size, WIDTHxHEIGHT (a 0 keeps the domain's aspect ratio).
        #[arg(long = "panel-size", visible_alias = "size", value_name = "WxH", value_parser = flowmc::scene::parse_size)]
        size: Option<[u32; 2]>,
        /// auto (the grid closest to a portrait page for the domain's
        /// shape), row, column, or ROWSxCOLUMNS.
        #[arg(long, default_value = "auto", value_parser = clap::value_parser!(flowmc::compare::Layout))]
        layout: flowmc::compare::Layout,
        /// Panel letters (a), (b), … before the labels.
        #[arg(long)]
        letters: bool,
        /// Samples per pixel of the Monte Carlo methods.
        #[arg(long)]
        spp: Option<u32>,
        #[arg(long)]
        seed: Option<u32>,
        /// A convergence sheet instead: each method (wos) at these sample
        /// counts, each panel with its RMSE against the last.
        #[arg(long, value_delimiter = ',', value_name = "SPP,SPP,...")]
        series: Option<Vec<u32>>,
        /// Contrast enhancement of every panel (the paper enhances its LIC).
        #[arg(long, value_enum)]
        contrast: Option<flowmc::render::post::Contrast>,
        /// A second attribute in colour on every panel, with a colour bar
        /// under the sheet.
        #[arg(long, value_enum)]
        color: Option<flowmc::render::color::ColorBy>,
        /// The colormap of --color (see render --colormap).
        #[arg(long, value_name = "NAME", value_parser = clap::value_parser!(flowmc::render::color::Colormap))]
        colormap: Option<flowmc::render::color::Colormap>,
        /// The --color values at the colormap's ends, shared by every panel
        /// (default: from each image).
        #[arg(long, value_name = "MIN,MAX", value_parser = flowmc::render::color::parse_range, allow_hyphen_values = true)]
        color_range: Option<[f64; 2]>,
        /// Print a JSON report instead of a line.
        #[arg(long)]
        json: bool,
    },
    /// Render the jobs of a manifest (jobs.toml), or one shard of them, on
    /// one Vulkan context; jobs whose output exists with the same parameters
    /// are skipped; a summary JSON lists every job.
    Batch {
        /// The manifest: [defaults] and [[job]] tables (docs/batch.md).
        manifest: PathBuf,
        /// Run jobs i with i mod N == I (0-based); default: from a Slurm job
        /// array (SLURM_ARRAY_TASK_ID, _MIN, _MAX or _COUNT), else all.
        #[arg(long, value_name = "I/N", value_parser = flowmc::batch::Shard::parse)]
        shard: Option<flowmc::batch::Shard>,
        /// Render even the jobs whose output exists with the same parameters
        /// (their checkpoints are discarded).
        #[arg(long)]
        force: bool,
        /// Checkpoint each Monte Carlo job every SECONDS (see render --checkpoint).
        #[arg(long, value_name = "SECONDS")]
        checkpoint: Option<f64>,
        /// Go on from each job's checkpoint where it has one.
        #[arg(long)]
        resume: bool,
        /// The summary JSON (default: MANIFEST's stem + .summary.json, or
        /// .shard-I-of-N.summary.json, next to it).
        #[arg(long, value_name = "FILE.json")]
        summary: Option<PathBuf>,
        /// Print the shard's jobs (JSON lines) and render nothing.
        #[arg(long)]
        list: bool,
        /// No progress reports.
        #[arg(short, long)]
        quiet: bool,
        /// Progress of each job on stderr (see render --progress).
        #[arg(long, value_enum, value_name = "HOW")]
        progress: Option<flowmc::job::ProgressKind>,
    },
    /// Place the streamlines of a scene or field file and write them as JSON.
    Streamlines {
        #[command(flatten)]
        job: JobArgs,
        /// Output JSON file.
        #[arg(short, long)]
        output: PathBuf,
        /// Also print the placement report: max and mean gap, crowded share,
        /// tile-density CV (see docs/scene.md).
        #[arg(long)]
        report: bool,
    },
    /// Write the path tracer's strip scene for Mitsuba 3 (DIR/scene.xml +
    /// DIR/strips.ply): `mitsuba -m scalar_rgb DIR/scene.xml` renders it.
    ExportMitsuba {
        #[command(flatten)]
        job: JobArgs,
        /// Output directory (created if missing).
        #[arg(short, long, value_name = "DIR")]
        output: PathBuf,
    },
    /// Benchmarks, printed as figures (never asserted).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// List Vulkan devices, their ray-query support and limits, and the device
    /// and backend `render` would use.
    Info {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// Time to a clean diffusion-curve image: plain and Sobol' WoS
    /// (extrapolated to an RMSE of 1/255) and the grid solver, against one
    /// converged WoS reference.
    Diffusion {
        /// The scene (default: scenes/default.toml).
        #[arg(long, value_name = "SCENE.toml")]
        scene: Option<PathBuf>,
        /// Image size (default: the scene's).
        #[arg(long, value_name = "WxH", value_parser = flowmc::scene::parse_size)]
        size: Option<[u32; 2]>,
        /// Samples per pixel of the WoS rows.
        #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=1_048_576))]
        spp: u32,
        /// Samples per pixel of the reference.
        #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u32).range(16..=1_048_576))]
        reference_spp: u32,
        /// Keep the reference in this EXR (mean, standard error): read where it exists, else written.
        #[arg(long, value_name = "FILE.exr")]
        reference_file: Option<PathBuf>,
        /// The reference's walks end this close to a curve (a fraction of the domain width; default:
        /// a tenth of the scene's [wos] epsilon, whose own bias the rows keep)
        #[arg(long, value_name = "E")]
        reference_epsilon: Option<f64>,
        /// Grid rows as SUPERSAMPLE:LEVELS, comma-separated (default: 1 and 2 with the scene's levels).
        #[arg(long, value_delimiter = ',', value_parser = parse_grid_row)]
        grid: Vec<(u32, u32)>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// What the sampler buys a Monte Carlo method (wos, pt) at equal spp:
    /// the error across replicas with Sobol' points and with independent
    /// numbers, and the render times.
    Sampler {
        /// The scene (default: scenes/default.toml).
        #[arg(long, value_name = "SCENE.toml")]
        scene: Option<PathBuf>,
        /// wos or pt.
        #[arg(long, value_enum, default_value = "wos")]
        method: flowmc::render::Method,
        /// Image size (default: the scene's).
        #[arg(long, value_name = "WxH", value_parser = flowmc::scene::parse_size)]
        size: Option<[u32; 2]>,
        /// Samples per pixel (default: the scene's).
        #[arg(long)]
        spp: Option<u32>,
        /// Renders per sampler.
        #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(2..=1000))]
        replicas: u32,
        /// The backend (default: as `flowmc render` chooses).
        #[arg(long = "only", value_enum)]
        only: Option<flowmc::gpu::Backend>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Walk-on-Spheres throughput per backend: walks/s, steps per walk,
    /// step-limit fraction, lane utilization, where the time goes.
    Wos {
        /// The scene (default: scenes/default.toml).
        #[arg(long, value_name = "SCENE.toml")]
        scene: Option<PathBuf>,
        /// Image size (default: the scene's).
        #[arg(long, value_name = "WxH", value_parser = flowmc::scene::parse_size)]
        size: Option<[u32; 2]>,
        /// Samples per pixel (default: the scene's).
        #[arg(long)]
        spp: Option<u32>,
        /// Every curve point closed (classic diffusion curves), as `[wos] transmissive = false`.
        #[arg(long)]
        opaque: bool,
        /// ε as a fraction of the domain width (default: the scene's).
        #[arg(long)]
        epsilon: Option<f64>,
        /// Only this backend (default: bvh, and rq where the device has ray queries).
        #[arg(long = "only", value_enum)]
        only: Option<flowmc::gpu::Backend>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Geometry-query throughput per backend: segment distance queries (WoS),
    /// closest-hit and shadow rays (path tracing), build times.
    Queries {
        /// Number of segments.
        #[arg(long, default_value_t = 100_000, value_parser = clap::value_parser!(u32).range(1..=20_000_000))]
        segments: u32,
        /// Query the streamlines of this scene (R = 2 d_sep) instead of a random soup.
        #[arg(long, value_name = "SCENE.toml")]
        scene: Option<PathBuf>,
        /// Strip segments of the synthetic strip scene (without --scene: wavy parallel lines).
        #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u32).range(1..=20_000_000))]
        strips: u32,
        /// Queries (and rays) per measurement.
        #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(1..=50_000_000))]
        queries: u32,
        /// Runs of each measurement; the fastest is reported.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
        repeat: u32,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Placement on meshes against a uniform grid of the same resolution:
    /// the scene's field on a uniform grid, on jittered quads and on
    /// jittered triangles; with --file, a mesh file loaded and placed too.
    Mesh {
        /// The scene (default: scenes/vortex_street.toml).
        #[arg(long, value_name = "SCENE.toml")]
        scene: Option<PathBuf>,
        /// Nodes along x (along y from the domain's aspect).
        #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(3..=8192))]
        nodes: u32,
        /// A mesh file (.vtu, .vts, .vtm, ...) to load and place with the scene's streamline settings.
        #[arg(long, value_name = "FILE")]
        file: Option<PathBuf>,
        /// Runs of each placement; the fastest is reported.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
        repeat: u32,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

impl GpuArgs {
    fn options(&self) -> Result<ContextOptions, Error> {
        if !(self.timeout.is_finite() && self.timeout > 0.0 && self.timeout <= 86_400.0) {
            return Err(Error::Input(format!("--timeout {}: must be a number of seconds in (0, 86400]", self.timeout)));
        }
        Ok(ContextOptions {
            validation: self.validate,
            device: self.device.clone(),
            backend: self.backend,
            submit_timeout: Duration::from_secs_f64(self.timeout),
        })
    }
}

/// `--checkpoint`/`--resume` are for Monte Carlo methods, with a sane interval.
fn check_checkpoint_flags(job: &RenderJob, checkpoint: Option<f64>, resume: bool) -> Result<(), Error> {
    if let Some(s) = checkpoint
        && !(s.is_finite() && (0.0..=1e6).contains(&s))
    {
        return Err(Error::Input(format!("--checkpoint {s}: must be a number of seconds in [0, 1e6]")));
    }
    if (checkpoint.is_some() || resume) && !job.method.is_monte_carlo() {
        let flag = if resume { "--resume" } else { "--checkpoint" };
        return Err(Error::Input(format!(
            "{}: {flag} is for the Monte Carlo methods (wos, pt); {} renders in one go",
            job.source.display(),
            job.method.name()
        )));
    }
    Ok(())
}

/// Exit code of a render stopped by Ctrl-C (128 + SIGINT), after it wrote
/// the image so far.
const EXIT_INTERRUPTED: u8 = 130;

fn run(cli: Cli) -> Result<ExitCode, Error> {
    let options = cli.gpu.options()?;
    match cli.command {
        Command::Render { job, output, json, stats, quiet, progress, checkpoint, resume } => {
            let job = job.job(output)?;
            check_checkpoint_flags(&job, checkpoint, resume)?;
            if !quiet && !job.method.is_monte_carlo() {
                let given = [
                    ("spp", job.spp.is_some()),
                    ("time", job.time_s.is_some()),
                    ("target error", job.target_error.is_some()),
                ];
                let given: Vec<&str> = given.iter().filter(|g| g.1).map(|g| g.0).collect();
                if !given.is_empty() {
                    eprintln!(
                        "flowmc: note: {} renders in one go; its {} does not apply (--method wos or pt samples)",
                        job.method.name(),
                        given.join(", ")
                    );
                }
            }
            if let Some(s) = &stats {
                flowmc::output::check_json_path(s)?;
            }
            let interrupt = Arc::new(AtomicBool::new(false));
            let flag = interrupt.clone();
            // A second Ctrl-C while the batch finishes ends the process at once.
            let _ = ctrlc::set_handler(move || {
                if flag.swap(true, Ordering::SeqCst) {
                    std::process::exit(EXIT_INTERRUPTED as i32);
                }
            });
            // --json prints the report on stdout; progress only where asked for.
            let progress = if json { progress.or(Some(flowmc::job::ProgressKind::None)) } else { progress };
            let render_options = flowmc::job::RenderOptions {
                gpu: options,
                stats,
                quiet,
                progress,
                interrupt: Some(interrupt),
                checkpoint_s: checkpoint,
                resume,
                ..Default::default()
            };
            let report = flowmc::job::render(&job, &render_options)?;
            if json {
                println!("{}", to_json(&report)?);
            } else {
                let spp = match (report.spp, report.spp_max, report.stopped_by) {
                    (Some(n), Some(m), Some(by)) => {
                        format!(", {n}–{m} spp (stopped by {} part-way through a pass)", by.name())
                    }
                    (Some(n), None, Some(by)) => format!(", {n} spp (stopped by {})", by.name()),
                    _ => String::new(),
                };
                println!(
                    "{}: {} {}x{}, {} lines{spp} (placement {:.2} s, render {:.2} s)",
                    report.output,
                    report.method.name(),
                    report.size[0],
                    report.size[1],
                    report.lines,
                    report.streamlines_s,
                    report.render_s
                );
            }
            if report.stopped_by == Some(flowmc::render::runner::StoppedBy::Interrupt) {
                eprintln!("flowmc: interrupted: wrote the image so far ({} spp)", report.spp.unwrap_or(0));
                return Ok(ExitCode::from(EXIT_INTERRUPTED));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Compare {
            input,
            output,
            methods,
            size,
            layout,
            letters,
            spp,
            seed,
            series,
            contrast,
            color,
            colormap,
            color_range,
            json,
        } => {
            let o = Overrides { size, spp, seed, contrast, color, colormap, color_range, ..Default::default() };
            let render_options = flowmc::job::RenderOptions { gpu: options, quiet: true, ..Default::default() };
            let sheet = flowmc::compare::SheetOptions { layout, letters };
            let series = series.as_deref();
            let report = flowmc::compare::compare(&input, &o, &methods, series, &render_options, &sheet, &output)?;
            if json {
                println!("{}", to_json(&report)?);
            } else {
                let labels: Vec<&str> = report.panels.iter().map(|p| p.label.as_str()).collect();
                println!("{}: {}x{}, {}", report.output, report.size[0], report.size[1], labels.join(", "));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Batch { manifest, shard, force, checkpoint, resume, summary, list, quiet, progress } => {
            if let Some(s) = checkpoint
                && !(s.is_finite() && (0.0..=1e6).contains(&s))
            {
                return Err(Error::Input(format!("--checkpoint {s}: must be a number of seconds in [0, 1e6]")));
            }
            if let Some(s) = &summary {
                flowmc::output::check_json_path(s)?;
            }
            let shard = match shard {
                Some(s) => Some(s),
                None => flowmc::batch::Shard::from_slurm(|k| std::env::var(k).ok()).map_err(Error::Input)?,
            };
            let m = flowmc::batch::load(&manifest)?;
            let which = shard.unwrap_or(flowmc::batch::Shard::ALL);
            if list {
                use std::io::Write;
                let mut out = std::io::stdout().lock();
                for j in m.jobs.iter().filter(|j| which.contains(j.index)) {
                    let line = serde_json::to_string(j).map_err(|e| Error::Internal(format!("JSON: {e}")))?;
                    // A closed pipe (`| head`) ends the listing, not in a panic.
                    if writeln!(out, "{line}").is_err() {
                        break;
                    }
                }
                return Ok(ExitCode::SUCCESS);
            }
            let interrupt = Arc::new(AtomicBool::new(false));
            let flag = interrupt.clone();
            let _ = ctrlc::set_handler(move || {
                if flag.swap(true, Ordering::SeqCst) {
                    std::process::exit(EXIT_INTERRUPTED as i32);
                }
            });
            let o = flowmc::batch::BatchOptions {
                shard,
                force,
                checkpoint_s: checkpoint,
                resume,
                summary,
                render: flowmc::job::RenderOptions { gpu: options, quiet, progress, ..Default::default() },
            };
            let (s, interrupted) = flowmc::batch::run(&m, &o, Some(interrupt), &mut |line| {
                use std::io::Write;
                let _ = writeln!(std::io::stdout(), "{line}");
            })?;
            println!(
                "{}: {} jobs in shard {}/{} of {}: {} done, {} skipped, {} failed, {} not run ({:.2} s)",
                m.path.display(),
                s.jobs_in_shard,
                s.shard.index,
                s.shard.count,
                s.jobs_total,
                s.done,
                s.skipped,
                s.failed,
                s.not_run,
                s.total_s
            );
            Ok(ExitCode::from(s.exit_code(interrupted) as u8))
        }
        Command::Streamlines { job, output, report } => {
            let job = job.job(None)?;
            let (n, t, r) = flowmc::job::write_streamlines_with(&job, &output, report)?;
            println!(
                "{}: {n} lines (field {:.3} s, topology {:.3} s, placement {:.3} s)",
                output.display(),
                t.field_s,
                t.topology_s,
                t.placement_s
            );
            if let Some(r) = r {
                print!("{}", r.to_text());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::ExportMitsuba { mut job, output } => {
            job.method = Some(job.method.unwrap_or(Method::Pt));
            let job = job.job(None)?;
            let r = flowmc::export::export_mitsuba(&job, &output)?;
            println!(
                "{}: {}x{}, {} spp, {} lines, {} triangles (+ {})",
                r.scene.display(),
                r.size[0],
                r.size[1],
                r.spp,
                r.lines,
                r.triangles,
                r.ply.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            what:
                BenchWhat::Diffusion { scene, size, spp, reference_spp, reference_file, reference_epsilon, grid, json },
        } => {
            let o = flowmc::bench::diffusion::DiffusionBenchOptions {
                scene: scene.unwrap_or_else(|| PathBuf::from("scenes/default.toml")),
                size,
                spp,
                reference_spp,
                reference_file,
                reference_epsilon,
                grid,
            };
            let report = flowmc::bench::diffusion::run(&options, &o)?;
            print_report(&report, json, |r| r.to_text())
        }
        Command::Bench { what: BenchWhat::Sampler { scene, method, size, spp, replicas, only, json } } => {
            let o = flowmc::bench::sampler::SamplerBenchOptions {
                scene: scene.unwrap_or_else(|| PathBuf::from("scenes/default.toml")),
                method,
                size,
                spp,
                replicas,
                backend: only,
            };
            let report = flowmc::bench::sampler::run(&options, &o)?;
            print_report(&report, json, |r| r.to_text())
        }
        Command::Bench { what: BenchWhat::Wos { scene, size, spp, opaque, epsilon, only, json } } => {
            let o = flowmc::bench::wos::WosBenchOptions {
                scene: scene.unwrap_or_else(|| PathBuf::from("scenes/default.toml")),
                size,
                spp,
                opaque,
                epsilon,
                only,
            };
            let report = flowmc::bench::wos::run(&options, &o)?;
            print_report(&report, json, |r| r.to_text())
        }
        Command::Bench { what: BenchWhat::Mesh { scene, nodes, file, repeat, json } } => {
            let o = flowmc::bench::mesh::MeshBenchOptions {
                scene: scene.unwrap_or_else(|| PathBuf::from("scenes/vortex_street.toml")),
                nodes: nodes as usize,
                repeat: repeat as usize,
                file,
            };
            let report = flowmc::bench::mesh::run(&o)?;
            print_report(&report, json, |r| r.to_text())
        }
        Command::Bench { what: BenchWhat::Queries { segments, scene, strips, queries, repeat, json } } => {
            let o = flowmc::bench::QueryBenchOptions {
                segments: segments as usize,
                scene,
                strips: strips as usize,
                queries: queries as usize,
                repeat: repeat as usize,
            };
            let report = flowmc::bench::queries(&options, &o)?;
            print_report(&report, json, |r| r.to_text())
        }
        Command::Info { json } => {
            let (report, instance) = flowmc::info::gather(&options)?;
            if json {
                let text = to_json(&report)?;
                println!("{text}");
            } else {
                print!("{}", report.to_text());
            }
            let log = instance.validation().clone();
            drop(instance);
            flowmc::job::check_validation(&log)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A message as one line: line breaks become spaces, other control
/// characters (from binary input quoted in a message) are escaped.
fn one_line(msg: &str) -> String {
    msg.chars()
        .flat_map(|c| match c {
            '\n' | '\r' => " ".chars().collect::<Vec<_>>(),
            c if c.is_control() || c == '\u{2028}' || c == '\u{2029}' => c.escape_default().collect(),
            c => vec![c],
        })
        .collect()
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e)
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp
                    | clap::error::ErrorKind::DisplayVersion
                    | clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) =>
        {
            e.exit()
        }
        Err(e) => {
            // One line, like every other error: clap's first line without its
            // prefix, with what it says before its usage (the missing
            // arguments, a "tip: a similar argument exists") joined on.
            let text = e.to_string();
            let mut lines = text.lines();
            let first = lines.next().unwrap_or("bad arguments").trim_start_matches("error: ").to_owned();
            let more: Vec<&str> = lines
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            let line = if more.is_empty() { first } else { format!("{} {}", first, more.join(", ")) };
            eprintln!("flowmc: error: {line} (see flowmc --help)");
            return ExitCode::from(2);
        }
    };
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level)).format_target(false).init();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            let msg = one_line(&e.to_string());
            eprintln!("flowmc: error: {msg}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// A report as pretty JSON (a failure is internal: exit 1).
fn to_json<T: serde::Serialize>(report: &T) -> Result<String, Error> {
    serde_json::to_string_pretty(report).map_err(|e| Error::Internal(format!("JSON: {e}")))
}

/// A bench's report on stdout: JSON, or its table.
fn print_report<T: serde::Serialize>(report: &T, json: bool, text: impl Fn(&T) -> String) -> Result<ExitCode, Error> {
    if json {
        println!("{}", to_json(report)?);
    } else {
        print!("{}", text(report));
    }
    Ok(ExitCode::SUCCESS)
}

/// `SUPERSAMPLE:LEVELS` of `bench diffusion --grid`.
fn parse_grid_row(s: &str) -> Result<(u32, u32), String> {
    let (a, b) = s.split_once(':').ok_or_else(|| format!("{s}: expected SUPERSAMPLE:LEVELS, e.g. 2:16"))?;
    let n = |t: &str| t.trim().parse::<u32>().map_err(|e| format!("{s}: {e}"));
    Ok((n(a)?, n(b)?))
}
