//! The `flowmc` command line: clap structs in, a validated job out, the
//! library does the work, and errors come out as one line
//! (`flowmc: error: ...`) with exit code 2 for bad input, 1 for device or
//! internal failures.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use flowmc::Error;
use flowmc::gpu::{BackendRequest, ContextOptions};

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

#[derive(Subcommand)]
enum Command {
    /// List Vulkan devices, their ray-query support and limits, and the device
    /// and backend `render` would use.
    Info {
        /// Print JSON instead of text.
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
    let cli = Cli::parse();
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
