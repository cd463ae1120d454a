//! The `flowmc` command line: clap structs in, a validated job out, the
//! library does the work, and errors come out as one line
//! (`flowmc: error: ...`) with exit code 2 for bad input, 1 for device or
//! internal failures.

use std::path::PathBuf;
use std::process::ExitCode;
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
    /// Samples per pixel (Monte Carlo methods).
    #[arg(long)]
    spp: Option<u32>,
    /// Seed of every random choice (line grays and heights, samples).
    #[arg(long)]
    seed: Option<u32>,
    /// Render these streamlines (a `flowmc streamlines` JSON file) instead of placing new ones.
    #[arg(long, value_name = "FILE")]
    lines: Option<PathBuf>,
    /// Streamline separation, as a fraction of the domain width.
    #[arg(long, value_name = "FRACTION")]
    d_sep: Option<f64>,
    /// Line width in pixels (lines method).
    #[arg(long, value_name = "PX")]
    line_width: Option<f64>,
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
            d_sep: self.d_sep,
            line_width: self.line_width,
            png_bits: self.png16.then_some(16),
            linear: self.linear,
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
    },
    /// Place the streamlines of a scene or field file and write them as JSON.
    Streamlines {
        #[command(flatten)]
        job: JobArgs,
        /// Output JSON file.
        #[arg(short, long)]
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
    /// Geometry-query throughput per backend: segment distance queries (WoS),
    /// closest-hit and shadow rays (path tracing), build times.
    Queries {
        /// Number of segments.
        #[arg(long, default_value_t = 100_000, value_parser = clap::value_parser!(u32).range(1..=20_000_000))]
        segments: u32,
        /// Query the streamlines of this scene (R = 2 d_sep) instead of a random soup.
        #[arg(long, value_name = "SCENE.toml")]
        scene: Option<PathBuf>,
        /// Number of triangles.
        #[arg(long, default_value_t = 300_000, value_parser = clap::value_parser!(u32).range(1..=20_000_000))]
        triangles: u32,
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

fn run(cli: Cli) -> Result<(), Error> {
    let options = cli.gpu.options()?;
    match cli.command {
        Command::Render { job, output, json } => {
            let job = job.job(output)?;
            let report = flowmc::job::render(&job)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report).map_err(|e| Error::Input(format!("JSON: {e}")))?);
            } else {
                println!(
                    "{}: {} {}x{}, {} lines (placement {:.2} s, render {:.2} s)",
                    report.output,
                    report.method.name(),
                    report.size[0],
                    report.size[1],
                    report.lines,
                    report.streamlines_s,
                    report.render_s
                );
            }
            Ok(())
        }
        Command::Streamlines { job, output } => {
            let job = job.job(None)?;
            let (n, t) = flowmc::job::write_streamlines(&job, &output)?;
            println!("{}: {n} lines (field {:.3} s, placement {:.3} s)", output.display(), t.field_s, t.placement_s);
            Ok(())
        }
        Command::Bench { what: BenchWhat::Queries { segments, scene, triangles, queries, repeat, json } } => {
            let o = flowmc::bench::QueryBenchOptions {
                segments: segments as usize,
                scene,
                triangles: triangles as usize,
                queries: queries as usize,
                repeat: repeat as usize,
            };
            let report = flowmc::bench::queries(&options, &o)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report).map_err(|e| Error::Input(format!("JSON: {e}")))?);
            } else {
                print!("{}", report.to_text());
            }
            Ok(())
        }
        Command::Info { json } => {
            let (report, instance) = flowmc::info::gather(&options)?;
            if json {
                let text = serde_json::to_string_pretty(&report).map_err(|e| Error::Input(format!("JSON: {e}")))?;
                println!("{text}");
            } else {
                print!("{}", report.to_text());
            }
            let log = instance.validation().clone();
            drop(instance);
            if let Some(summary) = log.summary() {
                return Err(Error::Validation(summary));
            }
            Ok(())
        }
    }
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
            // One line, like every other error: clap's first line without its prefix.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad arguments").trim_start_matches("error: ");
            eprintln!("flowmc: error: {first} (see flowmc --help)");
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
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = e.to_string().replace('\n', " ");
            eprintln!("flowmc: error: {msg}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
