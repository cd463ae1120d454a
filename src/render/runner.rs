//! The render runner: the one seam every GPU Monte Carlo method plugs into
//! (docs/architecture.md "The render runner"). A [`Pass`] prepares its own geometry
//! and acceleration structure when it is made, records one batch over a
//! sample range of some image rows, and says how its output is encoded; the
//! runner owns everything else: bounded batches, accumulation on the GPU,
//! stop rules, progress, interruption and the figures for the stats.
//!
//! Batches are sized from the measured throughput to last about
//! [`RunOptions::batch_target_s`] (0.25 s by default), so a fence never
//! waits long, a progress bar moves, and Ctrl-C stops soon. A sample range
//! is run over all rows (in as many row chunks as the throughput asks for)
//! before the stop rules are checked, so every pixel has the same number of
//! samples whenever a rule stops the render; only an interrupt can stop
//! between row chunks (the image so far is still written).

use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::gpu::{Context, GpuResult, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;

/// Samples per pixel a pass takes at least (once the throughput is known).
const MIN_PASS_SPP: u32 = 16;

/// One batch: samples `s0..s1` of rows `row0..row0 + rows`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Batch {
    pub row0: u32,
    pub rows: u32,
    pub s0: u32,
    pub s1: u32,
    /// Only part `p` of sample `s0` (`s1 = s0 + 1`), of a pass whose
    /// samples come in [`Pass::parts`]; `None`: whole samples.
    pub part: Option<u32>,
}

/// A render method on the GPU.
pub trait Pass: Send {
    /// The method's name (`wos`, `pt`, ...).
    fn name(&self) -> &'static str;
    /// Records `batch` into the accumulator's sums.
    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()>;
    /// Runs after each finished batch (e.g. reads the pass's counters).
    fn after_batch(&mut self) -> GpuResult<()> {
        Ok(())
    }
    /// How the resolved image is written (display values or radiance).
    fn encoding(&self) -> Encoding;
    /// Channels of the output: 1 (gray, the same value in r, g, b) or 3.
    fn channels(&self) -> u32 {
        3
    }
    /// The most samples per pixel that add anything: 1 for a deterministic
    /// method (lic, a grid solver), whatever the stop rules ask; the runner
    /// stops there, and such a pass is never checkpointed.
    fn max_spp(&self) -> u32 {
        u32::MAX
    }
    /// Whether a batch must cover every row (its samples reach across
    /// rows, as the cached WoS's balls do); its samples then need not
    /// number [`MIN_PASS_SPP`] a batch.
    fn whole_image(&self) -> bool {
        false
    }
    /// Parts a sample of a [`Pass::whole_image`] pass can be recorded in,
    /// one batch each, where one sample takes longer than a batch should
    /// (the cached WoS's height strata: one round at 2048² ran past the
    /// device timeout in one submission).
    fn parts(&self) -> u32 {
        1
    }
    /// Zeroes the pass's counters (a batch renders another job with it).
    fn reset_counters(&mut self) {}
    /// The method's own figures for the stats file, from the finished run.
    fn stats(&self, run: &RunReport) -> crate::render::method::MethodStats;
}

/// When to stop: whichever rule is met first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopRules {
    pub spp: u32,
    pub time_s: Option<f64>,
    /// The mean per-pixel standard error of the mean to reach.
    pub target_error: Option<f64>,
}

/// What stopped a render.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StoppedBy {
    Spp,
    Time,
    TargetError,
    Interrupt,
}

impl StoppedBy {
    /// The name the stats file uses.
    pub fn name(self) -> &'static str {
        match self {
            StoppedBy::Spp => "spp",
            StoppedBy::Time => "time",
            StoppedBy::TargetError => "target_error",
            StoppedBy::Interrupt => "interrupt",
        }
    }
}

/// Progress reports on stderr.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Progress {
    #[default]
    None,
    /// An indicatif bar (drawn on a terminal only).
    Bar,
    /// JSON lines, for logs (cluster jobs): a `progress` event after a pass
    /// at most once a second (and after the first), and a `done` event; each
    /// names `job`.
    Json { job: String },
}

/// Seconds between two JSON progress events at least.
const JSON_PROGRESS_INTERVAL_S: f64 = 1.0;

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub stop: StopRules,
    /// How progress is reported (on stderr).
    pub progress: Progress,
    /// Set (by a Ctrl-C handler) to stop after the current batch.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// The wall time one submission should take.
    pub batch_target_s: f64,
    /// Largest samples per pixel in one batch (tests use 1 to force splits).
    #[cfg(feature = "test-hooks")]
    pub max_batch_spp: u32,
    /// Samples every pixel of the accumulator already has (a resumed
    /// render): the run goes on from this sample index.
    pub start_spp: u32,
    /// Seconds between two checkpoints at least (with a checkpoint hook);
    /// one is also written when the run ends at a pass boundary.
    pub checkpoint_every_s: f64,
    /// Say on stderr (or as a JSON `note` event) when a stop rule cannot be
    /// honoured, e.g. a `--time` shorter than one sample of every pixel.
    pub notes: bool,
}

impl RunOptions {
    pub fn new(stop: StopRules) -> RunOptions {
        RunOptions {
            stop,
            progress: Progress::None,
            interrupt: None,
            batch_target_s: 0.25,
            #[cfg(feature = "test-hooks")]
            max_batch_spp: u32::MAX,
            start_spp: 0,
            checkpoint_every_s: 60.0,
            notes: false,
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunReport {
    /// Samples every pixel has.
    pub spp: u32,
    /// Samples the most-sampled pixels have: more than `spp` where a time
    /// limit stopped a pass part-way (its first rows have this many).
    pub spp_max: u32,
    pub stopped_by: StoppedBy,
    pub render_s: f64,
    pub batches: u32,
    /// Pixel samples per second over the run.
    pub samples_per_s: f64,
    pub mean_std_error: f64,
    /// GPU time of the pass's batches (timestamps; 0 where the queue has none).
    pub gpu_s: f64,
}

/// Workgroup size of the passes whose lanes take pixels from a batch-wide
/// counter (wos.comp, pt.comp).
pub const PERSISTENT_LOCAL: u32 = 64;
/// Pixels such a lane takes on average in a batch on a CPU device: more
/// balance the lanes' work better (lavapipe runs 8 lanes in lockstep; at 8
/// pixels a lane, 1.0 of WoS's lane slots do work, against 0.72 with one
/// fixed pixel a lane).
const CPU_PIXELS_PER_LANE: u64 = 8;
/// GPUs need many lanes in flight: at least this many where the batch has
/// that many pixels (about what an H100 holds resident; not yet measured).
const GPU_MIN_LANES: u64 = 1 << 18;
/// The most lanes one batch starts.
const MAX_LANES: u64 = 1 << 20;

/// The workgroups to dispatch for a batch of `pixels` of a pass whose lanes
/// take pixels from a counter (local size [`PERSISTENT_LOCAL`]).
pub fn persistent_groups(ctx: &Context, pixels: u64) -> [u32; 3] {
    let lanes = if ctx.info().is_cpu() {
        pixels / CPU_PIXELS_PER_LANE
    } else {
        (pixels / CPU_PIXELS_PER_LANE).max(pixels.min(GPU_MIN_LANES))
    };
    let lanes = lanes.clamp(PERSISTENT_LOCAL as u64, MAX_LANES);
    [lanes.div_ceil(PERSISTENT_LOCAL as u64) as u32, 1, 1]
}

/// Runs `pass` into `acc` until a stop rule is met.
pub fn run(ctx: &Arc<Context>, pass: &mut dyn Pass, acc: &Accumulator, options: &RunOptions) -> GpuResult<RunReport> {
    run_with(ctx, pass, acc, options, None).map_err(|e| match e {
        crate::Error::Gpu(g) => g,
        other => crate::gpu::GpuError::Internal(other.to_string()),
    })
}

/// A hook called with the samples every pixel has, at pass boundaries
/// (checkpoints).
pub type OnPass<'a> = &'a mut dyn FnMut(u32) -> Result<(), crate::Error>;

/// [`run`], calling `checkpoint` at a pass boundary every
/// [`RunOptions::checkpoint_every_s`] and when the run ends at one.
pub fn run_with(
    ctx: &Arc<Context>,
    pass: &mut dyn Pass,
    acc: &Accumulator,
    options: &RunOptions,
    mut checkpoint: Option<OnPass<'_>>,
) -> Result<RunReport, crate::Error> {
    let (width, height) = (acc.width(), acc.height());
    let pixels = width as f64 * height as f64;
    let stop = StopRules { spp: options.stop.spp.min(pass.max_spp().max(1)), ..options.stop };
    let start = Instant::now();
    let bar = progress_bar(options.progress == Progress::Bar, stop.spp);
    let mut last_event: Option<Instant> = None;
    // Pixel samples per second, measured; the first batch is small.
    let mut rate: Option<f64> = None;
    let mut spp = options.start_spp;
    let mut batches = 0u32;
    let mut samples = 0f64;
    let mut error: Option<f64> = None;
    if stop.target_error.is_some() && spp >= 2 {
        error = Some(acc.mean_std_error()?);
    }
    let mut last_checkpoint = Instant::now();
    // The samples the last checkpoint holds (none yet this run).
    let mut checkpointed = None;
    // Whether every pixel has `spp` samples (false after an interrupt
    // between row chunks).
    let mut uniform = true;
    // Samples of the rows a stopped pass got to (more than `spp`).
    let mut spp_max = 0;
    let mut noted = false;
    let mut gpu_ms = 0.0;
    let interrupted = || options.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst));
    let target = options.batch_target_s.max(1e-3);
    let stopped_by = 'passes: loop {
        if spp >= stop.spp {
            break StoppedBy::Spp;
        }
        let elapsed = start.elapsed().as_secs_f64();
        // Samples per pixel this pass: what fits one batch, no more than
        // the rules still need.
        // At least MIN_PASS_SPP samples a pixel per batch (fewer rows instead):
        // an invocation runs its samples back to back, so its lanes only
        // wait for each other once per batch.
        let min_spp = if pass.whole_image() { 1 } else { MIN_PASS_SPP };
        let mut k = match rate {
            Some(r) => ((r * target / pixels).floor() as u32).max(min_spp),
            None => 1,
        };
        k = k.min(stop.spp - spp);
        #[cfg(feature = "test-hooks")]
        {
            k = k.min(options.max_batch_spp.max(1));
        }
        // A pass after the first may stop part-way (rows of equal samples,
        // below), so a time limit is honoured to a batch; a whole-image
        // pass (its samples lend across rows) only whole.
        let partial_ok = !pass.whole_image() && spp >= 1;
        if let (Some(limit), Some(r)) = (stop.time_s, rate) {
            let left = limit - elapsed;
            let one = pixels / r;
            if left <= 0.0 || (!partial_ok && left < 0.5 * one) {
                break StoppedBy::Time;
            }
            k = k.min(((left / one).floor() as u32).max(1));
        }
        if let (Some(e), Some(now)) = (stop.target_error, error) {
            // The error falls like 1/sqrt(spp): ask for what that predicts.
            let needed = (spp as f64 * (now / e) * (now / e)).ceil() as u32;
            k = k.min(needed.saturating_sub(spp).max(1));
        }
        // A whole-image pass whose one sample outlasts a batch (or whose
        // speed is not known yet) runs that sample part by part.
        let parts = if pass.whole_image() { pass.parts().max(1) } else { 1 };
        if parts > 1 && rate.is_none_or(|r| pixels / r > target) {
            let t = Instant::now();
            for p in 0..parts {
                let batch = Batch { row0: 0, rows: height, s0: spp, s1: spp + 1, part: Some(p) };
                let submitted = ctx.submit(pass.name(), |rec| pass.record(rec, acc, batch))?;
                gpu_ms += submitted.timings.iter().map(|t| t.gpu_ms).sum::<f64>();
                pass.after_batch()?;
                batches += 1;
                if interrupted() && p + 1 < parts {
                    // The sample is not finished: the image keeps the samples before it.
                    break 'passes StoppedBy::Interrupt;
                }
            }
            rate = Some(pixels / t.elapsed().as_secs_f64().max(1e-6));
            samples += pixels;
            spp += 1;
            if spp == options.start_spp + 1 {
                note_slow_pass(options, pass.name(), stop.time_s, t.elapsed().as_secs_f64(), [width, height], "round");
            }
            if interrupted() {
                break 'passes StoppedBy::Interrupt;
            }
        } else {
            let (s0, s1) = (spp, spp + k);
            let mut row = 0u32;
            while row < height {
                let mut rows = match rate {
                    _ if pass.whole_image() => height,
                    Some(r) => ((r * target / (width as f64 * k as f64)).floor() as u32).clamp(1, height - row),
                    None => (16_384 / width).clamp(1, height - row),
                };
                if let (true, Some(limit), Some(r)) = (partial_ok, stop.time_s, rate) {
                    // The rows that fit the time left; none: stop here, the
                    // rows above with s1 samples, those below with s0.
                    let left = limit - start.elapsed().as_secs_f64();
                    let fit = (left * r / (width as f64 * k as f64)).floor();
                    if fit < 1.0 {
                        if row > 0 {
                            spp_max = s1;
                            uniform = false;
                        }
                        break 'passes StoppedBy::Time;
                    }
                    rows = rows.min(fit as u32);
                }
                let batch = Batch { row0: row, rows, s0, s1, part: None };
                let t = Instant::now();
                let submitted = ctx.submit(pass.name(), |rec| pass.record(rec, acc, batch))?;
                gpu_ms += submitted.timings.iter().map(|t| t.gpu_ms).sum::<f64>();
                pass.after_batch()?;
                let wall = t.elapsed().as_secs_f64().max(1e-6);
                let work = width as f64 * rows as f64 * k as f64;
                rate = Some(work / wall);
                samples += work;
                batches += 1;
                row += rows;
                if spp == options.start_spp && !noted {
                    // The first batch of the first pass: its rate says what the pass takes.
                    let one = pixels * k as f64 / (work / wall);
                    note_slow_pass(options, pass.name(), stop.time_s, one, [width, height], "sample");
                    noted = true;
                }
                if interrupted() {
                    // Stopped after a pass's last rows: a pass boundary still.
                    if row >= height {
                        spp = s1;
                        uniform = true;
                    } else {
                        uniform = false;
                    }
                    break 'passes StoppedBy::Interrupt;
                }
            }
            spp = s1;
        }
        if let Some(hook) = checkpoint.as_mut()
            && last_checkpoint.elapsed().as_secs_f64() >= options.checkpoint_every_s
        {
            hook(spp)?;
            checkpointed = Some(spp);
            last_checkpoint = Instant::now();
        }
        if let Some(b) = &bar {
            b.set_position(spp as u64);
            b.set_message(format!("{:.2} M samples/s", samples / start.elapsed().as_secs_f64().max(1e-9) / 1e6));
        }
        if let Progress::Json { job } = &options.progress
            && last_event.is_none_or(|t| t.elapsed().as_secs_f64() >= JSON_PROGRESS_INTERVAL_S)
        {
            let elapsed = start.elapsed().as_secs_f64();
            let per_s = samples / elapsed.max(1e-9);
            let mut eta = (stop.spp - spp.min(stop.spp)) as f64 * pixels / per_s.max(1e-9);
            if let Some(limit) = stop.time_s {
                eta = eta.min((limit - elapsed).max(0.0));
            }
            json_event(&serde_json::json!({
                "event": "progress", "job": job, "method": pass.name(), "spp": spp, "spp_target": stop.spp,
                "elapsed_s": elapsed, "samples_per_s": per_s, "eta_s": eta,
            }));
            last_event = Some(Instant::now());
        }
        if stop.time_s.is_some_and(|limit| start.elapsed().as_secs_f64() >= limit) && spp < stop.spp {
            break StoppedBy::Time;
        }
        if let Some(e) = stop.target_error
            && spp >= 2
        {
            let now = acc.mean_std_error()?;
            error = Some(now);
            if now <= e {
                break StoppedBy::TargetError;
            }
        }
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    // The end state, where it is a pass boundary: an interrupt between row
    // chunks leaves rows with different sample counts, so the last
    // checkpoint stays as it is then.
    if let Some(hook) = checkpoint.as_mut()
        && uniform
        && checkpointed != Some(spp)
    {
        hook(spp)?;
    }
    let render_s = start.elapsed().as_secs_f64();
    let mean_std_error = acc.mean_std_error()?;
    if let Progress::Json { job } = &options.progress {
        json_event(&serde_json::json!({
            "event": "done", "job": job, "method": pass.name(), "spp": spp, "spp_max": spp_max.max(spp),
            "stopped_by": stopped_by.name(),
            "render_s": render_s, "samples_per_s": samples / render_s.max(1e-9),
            "mean_std_error": (spp >= 2).then_some(mean_std_error),
        }));
    }
    Ok(RunReport {
        spp,
        spp_max: spp_max.max(spp),
        stopped_by,
        render_s,
        batches,
        samples_per_s: samples / render_s.max(1e-9),
        mean_std_error,
        gpu_s: gpu_ms * 1e-3,
    })
}

/// Says once, where `--time` is shorter than the first pass (one `what` of
/// every pixel, measured or estimated as `one_s`), that the render takes
/// that pass whole: an image needs every pixel sampled.
fn note_slow_pass(options: &RunOptions, method: &str, limit: Option<f64>, one_s: f64, size: [u32; 2], what: &str) {
    let Some(limit) = limit else { return };
    if !options.notes || one_s <= 1.1 * limit {
        return;
    }
    let text = format!(
        "--time {limit} s: one {what} of every pixel of {}x{} takes about {one_s:.1} s on this device ({method}); \
         the render stops after that first pass (a smaller --size, or --time of at least that)",
        size[0], size[1]
    );
    match &options.progress {
        Progress::Json { job } => json_event(&serde_json::json!({ "event": "note", "job": job, "message": text })),
        _ => eprintln!("flowmc: note: {text}"),
    }
}

/// Progress of a method that renders in one go but in steps (grid's
/// height levels): a bar over the steps on a terminal, or JSON lines (a
/// `progress` event at most once a second and a `done` event, as the
/// sampling runner writes them, with `level` and `levels` for `spp`).
pub struct StepProgress {
    bar: Option<indicatif::ProgressBar>,
    job: Option<String>,
    method: &'static str,
    steps: u32,
    start: Instant,
    last_event: Option<Instant>,
}

impl StepProgress {
    pub fn new(progress: &Progress, method: &'static str, steps: u32) -> StepProgress {
        let bar = (progress == &Progress::Bar && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new(steps as u64);
            let style = indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} levels (ETA {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
            bar.set_style(style);
            bar
        });
        let job = match progress {
            Progress::Json { job } => Some(job.clone()),
            _ => None,
        };
        StepProgress { bar, job, method, steps, start: Instant::now(), last_event: None }
    }

    /// `done` of the steps are done.
    pub fn step(&mut self, done: u32) {
        if let Some(b) = &self.bar {
            b.set_position(done as u64);
        }
        if let Some(job) = &self.job
            && done < self.steps
            && self.last_event.is_none_or(|t| t.elapsed().as_secs_f64() >= JSON_PROGRESS_INTERVAL_S)
        {
            let elapsed = self.start.elapsed().as_secs_f64();
            let eta = elapsed / done.max(1) as f64 * (self.steps - done) as f64;
            json_event(&serde_json::json!({
                "event": "progress", "job": job, "method": self.method, "level": done, "levels": self.steps,
                "elapsed_s": elapsed, "eta_s": eta,
            }));
            self.last_event = Some(Instant::now());
        }
    }

    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        if let Some(job) = &self.job {
            json_event(&serde_json::json!({
                "event": "done", "job": job, "method": self.method, "levels": self.steps,
                "render_s": self.start.elapsed().as_secs_f64(),
            }));
        }
    }
}

/// One JSON progress event, one line on stderr.
fn json_event(v: &serde_json::Value) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{v}");
}

/// An indicatif bar over samples per pixel, on a terminal only.
fn progress_bar(wanted: bool, spp: u32) -> Option<indicatif::ProgressBar> {
    if !wanted || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(spp as u64);
    let style = indicatif::ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} spp ({msg}, ETA {eta})",
    )
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style);
    Some(bar)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stop_reasons_serialize_as_the_stats_names() {
        let names: Vec<String> = [StoppedBy::Spp, StoppedBy::Time, StoppedBy::TargetError, StoppedBy::Interrupt]
            .iter()
            .map(|s| serde_json::to_string(s).unwrap())
            .collect();
        assert_eq!(names, ["\"spp\"", "\"time\"", "\"target_error\"", "\"interrupt\""]);
    }
}
