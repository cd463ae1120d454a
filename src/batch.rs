//! `flowmc batch jobs.toml` (issue 11): a manifest of render jobs, a
//! deterministic shard of them per process (`--shard I/N`, by default from
//! a Slurm job array's variables), one Vulkan context for all the jobs of a
//! process, streamlines and GPU scenes reused between jobs that share them,
//! jobs skipped whose output was already made with the same parameters, and
//! a summary JSON of every job.
//!
//! Scheduling is Slurm's (or whatever starts one process per GPU): flowmc
//! only splits the manifest, so nothing here queues, retries or talks to
//! other processes. Job `i` of the expanded manifest belongs to shard
//! `i mod N`: every job is in exactly one shard, whatever N is.
//!
//! The manifest:
//! ```toml
//! [defaults]                 # optional: keys every job gets unless it says otherwise
//! spp = 256
//! [[job]]
//! scene = "scenes/default.toml"        # relative to the manifest's folder
//! output = "out/default-{method}-{spp}.png"
//! grid = { method = ["wos", "pt"], spp = [64, 256] }   # optional: one job per combination
//! ```
//! Job keys: `scene`, `output`, `name`, `method`, `size`, `spp`, `seed`,
//! `d_sep`, `lines`, `line_width`, `line_ends`, `line_width_by`, `arrows`, `arrow_spacing`, `time`, `target_error`, `contrast`,
//! `color`, `colormap`, `color_range`, `colorbar`, `png16`, `linear`, `grid`. `{key}` in `output` is replaced by the
//! job's value (`{scene}` by the scene file's stem, `{index}` by the job's
//! number).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::Error;
use crate::render::post::Contrast;
use crate::scene::{Method, Overrides, RenderJob};

/// The keys a job (or `[defaults]`) may set, besides `scene`/`output`/`name`/`grid`.
const VALUE_KEYS: [&str; 20] = [
    "method",
    "size",
    "spp",
    "seed",
    "d_sep",
    "lines",
    "line_width",
    "line_ends",
    "line_width_by",
    "arrows",
    "arrow_spacing",
    "time",
    "target_error",
    "contrast",
    "color",
    "colormap",
    "color_range",
    "colorbar",
    "png16",
    "linear",
];
/// Keys a `grid` may vary.
const GRID_KEYS: [&str; 10] =
    ["method", "size", "spp", "seed", "d_sep", "time", "target_error", "contrast", "color", "colormap"];
/// The most jobs one manifest may expand to.
pub(crate) const MAX_JOBS: usize = 100_000;

/// One expanded job of the manifest: its settings, not yet checked against
/// its scene (a bad scene fails that job only, when its turn comes).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct JobEntry {
    /// Position in the expanded manifest (0-based).
    pub index: usize,
    pub name: String,
    pub scene: PathBuf,
    pub output: PathBuf,
    /// The job's keys after defaults and its grid point, as TOML values.
    pub values: BTreeMap<String, String>,
    #[serde(skip)]
    raw: BTreeMap<String, toml::Value>,
    /// A problem found while expanding (reported as this job's failure).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub problem: Option<String>,
}

/// A parsed manifest.
#[derive(Clone, Debug)]
pub struct Manifest {
    pub path: PathBuf,
    pub jobs: Vec<JobEntry>,
}

/// `--shard I/N`: this process runs jobs `i` with `i mod N == I`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    pub fn contains(&self, job: usize) -> bool {
        job % self.count == self.index
    }

    /// Parses `I/N` (0 ≤ I < N).
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {s:?}: expected I/N with 0 <= I < N (e.g. 0/4)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count || count > MAX_JOBS {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The shard a Slurm job array's task is: `SLURM_ARRAY_TASK_ID` with
    /// `_MIN` and `_MAX` (or `_COUNT`), and `_STEP` where the array has one
    /// (`--array=0-30:10`). `None` where the variables are not set.
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, String> {
        let Some(id) = var("SLURM_ARRAY_TASK_ID") else {
            return Ok(None);
        };
        let num = |name: &str| -> Result<Option<i64>, String> {
            var(name).map(|v| v.trim().parse::<i64>().map_err(|_| format!("{name}={v:?}: not a number"))).transpose()
        };
        let id = id.trim().parse::<i64>().map_err(|_| format!("SLURM_ARRAY_TASK_ID={id:?}: not a number"))?;
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let count = match (num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MAX")?) {
            (Some(c), _) => c,
            (None, Some(max)) => (max - min) / step + 1,
            (None, None) => {
                return Err(
                    "SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_MAX nor _COUNT: give --shard I/N".into()
                );
            }
        };
        let index = (id - min) / step;
        if (id - min) % step != 0 || index < 0 || count <= 0 || index >= count {
            return Err(format!(
                "Slurm array task {id} (min {min}, step {step}, {count} tasks) is not one of its array's tasks: give \
                 --shard I/N"
            ));
        }
        Ok(Some(Shard { index: index as usize, count: count as usize }))
    }
}

/// Reads and expands a manifest. Errors in its TOML or its layout stop the
/// whole batch; a bad job only marks that job.
pub fn load(path: &Path) -> Result<Manifest, Error> {
    let text =
        std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{}: cannot read: {e}", path.display())))?;
    let e = |m: String| Error::Input(format!("{}: {m}", path.display()));
    let doc: toml::Table = toml::from_str(&text).map_err(|err| {
        let line = err.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        let msg = err.message().replace('\n', " ");
        e(match line {
            Some(l) => format!("line {l}: {msg}"),
            None => msg,
        })
    })?;
    for k in doc.keys() {
        if k != "defaults" && k != "job" {
            return Err(e(format!("unknown key '{k}' (a manifest has [defaults] and [[job]] tables)")));
        }
    }
    let defaults = match doc.get("defaults") {
        None => toml::Table::new(),
        Some(toml::Value::Table(t)) => {
            for k in t.keys() {
                if !VALUE_KEYS.contains(&k.as_str()) && k != "scene" {
                    return Err(e(format!("[defaults]: unknown key '{k}' ({})", VALUE_KEYS.join(", "))));
                }
            }
            t.clone()
        }
        Some(_) => return Err(e("defaults: expected a table ([defaults])".into())),
    };
    let jobs = match doc.get("job") {
        Some(toml::Value::Array(a)) if !a.is_empty() => a,
        Some(toml::Value::Array(_)) | None => return Err(e("no jobs (add [[job]] tables)".into())),
        Some(_) => return Err(e("job: expected [[job]] tables".into())),
    };
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut out = Vec::new();
    for (j, job) in jobs.iter().enumerate() {
        let expanded = expand(&base, &defaults, job, j + 1);
        match expanded {
            Ok(list) => out.extend(list),
            Err(problem) => out.push(JobEntry {
                index: 0,
                name: job.get("name").and_then(|n| n.as_str()).map_or_else(|| format!("job {}", j + 1), str::to_owned),
                scene: job.get("scene").and_then(|n| n.as_str()).map(|s| base.join(s)).unwrap_or_default(),
                output: job.get("output").and_then(|n| n.as_str()).map(|s| base.join(s)).unwrap_or_default(),
                values: BTreeMap::new(),
                raw: BTreeMap::new(),
                problem: Some(format!("{}: [[job]] {}: {problem}", path.display(), j + 1)),
            }),
        }
        if out.len() > MAX_JOBS {
            return Err(e(format!("more than {MAX_JOBS} jobs")));
        }
    }
    let mut seen: BTreeMap<PathBuf, usize> = BTreeMap::new();
    for (i, job) in out.iter_mut().enumerate() {
        job.index = i;
        if job.problem.is_some() {
            continue;
        }
        if let Some(first) = seen.insert(job.output.clone(), i) {
            return Err(e(format!(
                "jobs {first} and {i} both write {} (a grid needs its keys in the output name, e.g. {{spp}})",
                job.output.display()
            )));
        }
    }
    Ok(Manifest { path: path.to_owned(), jobs: out })
}

/// One `[[job]]` table into its jobs (several with a grid).
fn expand(base: &Path, defaults: &toml::Table, job: &toml::Value, number: usize) -> Result<Vec<JobEntry>, String> {
    let t = job.as_table().ok_or("expected a table")?;
    for k in t.keys() {
        if !VALUE_KEYS.contains(&k.as_str()) && !matches!(k.as_str(), "scene" | "output" | "name" | "grid") {
            return Err(format!("unknown key '{k}' (scene, output, name, grid, {})", VALUE_KEYS.join(", ")));
        }
    }
    let mut values: BTreeMap<String, toml::Value> = defaults.clone().into_iter().collect();
    for (k, v) in t {
        if !matches!(k.as_str(), "output" | "name" | "grid") {
            values.insert(k.clone(), v.clone());
        }
    }
    let scene = values.remove("scene").ok_or("no scene (scene = \"path/to/scene.toml\" or a field file)")?;
    let scene = base.join(scene.as_str().ok_or("scene: expected a path string")?);
    let output = t.get("output").ok_or("no output (output = \"out/name.png\")")?;
    let output = output.as_str().ok_or("output: expected a path string")?.to_owned();
    let name = match t.get("name") {
        Some(n) => Some(n.as_str().ok_or("name: expected a string")?.to_owned()),
        None => None,
    };
    // The grid: (key, values) in key order; one job per combination.
    let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
    if let Some(g) = t.get("grid") {
        let g = g.as_table().ok_or("grid: expected a table of arrays, e.g. grid = { spp = [16, 64] }")?;
        for (k, v) in g {
            if !GRID_KEYS.contains(&k.as_str()) {
                return Err(format!("grid: '{k}' cannot vary ({})", GRID_KEYS.join(", ")));
            }
            let list = v.as_array().filter(|a| !a.is_empty()).ok_or(format!("grid.{k}: expected a non-empty array"))?;
            axes.push((k.clone(), list.clone()));
        }
    }
    let combos: usize =
        axes.iter().map(|(_, v)| v.len()).try_fold(1usize, |a, n| a.checked_mul(n)).unwrap_or(usize::MAX);
    if combos > MAX_JOBS {
        return Err(format!("grid of {combos} jobs (at most {MAX_JOBS})"));
    }
    let mut jobs = Vec::with_capacity(combos);
    for c in 0..combos {
        let mut v = values.clone();
        let mut rest = c;
        for (k, list) in axes.iter().rev() {
            v.insert(k.clone(), list[rest % list.len()].clone());
            rest /= list.len();
        }
        let stem = scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let out = fill(&output, &v, &stem, number, c)?;
        let shown: BTreeMap<String, String> = v.iter().map(|(k, x)| (k.clone(), show(x))).collect();
        let name = name.clone().map(|n| fill(&n, &v, &stem, number, c)).transpose()?.unwrap_or_else(|| out.clone());
        jobs.push(JobEntry {
            index: 0,
            name,
            scene: scene.clone(),
            output: base.join(out),
            values: shown,
            raw: v,
            problem: None,
        });
    }
    Ok(jobs)
}

/// A TOML value as it reads in a file name: strings bare, sizes `WxH`.
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Array(a) => a.iter().map(show).collect::<Vec<_>>().join("x"),
        other => other.to_string(),
    }
}

/// Replaces `{key}` placeholders of an output name.
fn fill(
    pattern: &str,
    v: &BTreeMap<String, toml::Value>,
    scene: &str,
    number: usize,
    combo: usize,
) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = pattern;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..].find('}').ok_or(format!("output {pattern:?}: '{{' without '}}'"))? + open;
        let key = &rest[open + 1..close];
        let value = match key {
            "scene" => scene.to_owned(),
            "index" => format!("{number}-{combo}"),
            k if VALUE_KEYS.contains(&k) => {
                v.get(k).map(show).ok_or(format!("output {pattern:?}: {{{k}}} is not set"))?
            }
            k => return Err(format!("output {pattern:?}: unknown placeholder {{{k}}}")),
        };
        out.push_str(&value);
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

impl JobEntry {
    /// The job as a checked [`RenderJob`] (its scene read and validated).
    pub fn render_job(&self, base: &Path) -> Result<RenderJob, Error> {
        if let Some(p) = &self.problem {
            return Err(Error::Input(p.clone()));
        }
        let o = self.overrides(base).map_err(|m| Error::Input(format!("{}: {m}", self.name)))?;
        let is_scene = self.scene.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        let job = if is_scene {
            crate::scene::load_scene(&self.scene, &o)
        } else {
            crate::scene::job_for_field_file(&self.scene, &o).map_err(|m| format!("{}: {m}", self.scene.display()))
        };
        job.map_err(Error::Input)
    }

    fn overrides(&self, base: &Path) -> Result<Overrides, String> {
        let v = &self.raw;
        let int = |k: &str, lo: i64, hi: i64| -> Result<Option<u32>, String> {
            match v.get(k) {
                None => Ok(None),
                Some(toml::Value::Integer(i)) if (lo..=hi).contains(i) => Ok(Some(*i as u32)),
                Some(x) => Err(format!("{k} = {x}: expected an integer in [{lo}, {hi}]")),
            }
        };
        let num = |k: &str| -> Result<Option<f64>, String> {
            match v.get(k) {
                None => Ok(None),
                Some(toml::Value::Integer(i)) => Ok(Some(*i as f64)),
                Some(toml::Value::Float(f)) if f.is_finite() => Ok(Some(*f)),
                Some(x) => Err(format!("{k} = {x}: expected a finite number")),
            }
        };
        let flag = |k: &str| -> Result<bool, String> {
            match v.get(k) {
                None => Ok(false),
                Some(toml::Value::Boolean(b)) => Ok(*b),
                Some(x) => Err(format!("{k} = {x}: expected true or false")),
            }
        };
        let text = |k: &str| -> Result<Option<&str>, String> {
            match v.get(k) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.as_str())),
                Some(x) => Err(format!("{k} = {x}: expected a string")),
            }
        };
        fn choice<T: clap::ValueEnum>(k: &str, s: Option<&str>) -> Result<Option<T>, String> {
            s.map(|s| {
                T::from_str(s, false).map_err(|_| {
                    let names: Vec<String> = T::value_variants()
                        .iter()
                        .filter_map(|x| x.to_possible_value().map(|p| p.get_name().to_owned()))
                        .collect();
                    format!("{k} = {s:?}: expected one of {}", names.join(", "))
                })
            })
            .transpose()
        }
        let size = match v.get("size") {
            None => None,
            Some(toml::Value::String(s)) => Some(crate::scene::parse_size(s).map_err(|m| format!("size: {m}"))?),
            Some(toml::Value::Array(a)) if a.len() == 2 => {
                let side = |x: &toml::Value| {
                    x.as_integer()
                        .filter(|i| (0..=crate::scene::MAX_SIDE_PX as i64).contains(i))
                        .map(|i| i as u32)
                        .ok_or(format!(
                            "size = {}: expected [width, height], each 0..={}",
                            show(&a[0]),
                            crate::scene::MAX_SIDE_PX
                        ))
                };
                Some([side(&a[0])?, side(&a[1])?])
            }
            Some(x) => return Err(format!("size = {x}: expected [width, height] or \"WxH\"")),
        };
        Ok(Overrides {
            method: choice::<Method>("method", text("method")?)?,
            size,
            spp: int("spp", 1, crate::scene::MAX_SPP as i64)?,
            seed: int("seed", 0, u32::MAX as i64)?,
            output: Some(self.output.clone()),
            lines: text("lines")?.map(|l| base.join(l)),
            periodic: None,
            d_sep: num("d_sep")?,
            line_width: num("line_width")?,
            line_ends: choice::<crate::render::lines::LineEnds>("line_ends", text("line_ends")?)?,
            line_width_by: choice::<crate::render::color::ColorBy>("line_width_by", text("line_width_by")?)?,
            arrows: v.contains_key("arrows").then(|| flag("arrows")).transpose()?,
            arrow_spacing: num("arrow_spacing")?,
            png_bits: flag("png16")?.then_some(16),
            linear: flag("linear")?,
            time_s: num("time")?,
            target_error: num("target_error")?,
            contrast: choice::<Contrast>("contrast", text("contrast")?)?,
            color: choice::<crate::render::color::ColorBy>("color", text("color")?)?,
            colormap: text("colormap")?.map(|t| t.parse().map_err(|m| format!("colormap = {m}"))).transpose()?,
            color_range: v
                .get("color_range")
                .map(|x| crate::render::color::range_from_toml(x).map_err(|m| format!("color_range = {m}")))
                .transpose()?,
            colorbar: choice::<crate::render::color::Colorbar>("colorbar", text("colorbar")?)?,
        })
    }
}

/// How a batch runs.
#[derive(Clone, Default)]
pub struct BatchOptions {
    pub shard: Option<Shard>,
    /// Render even where the output exists with the same parameters.
    pub force: bool,
    pub checkpoint_s: Option<f64>,
    pub resume: bool,
    pub render: crate::job::RenderOptions,
    /// Where the summary goes (default: next to the manifest).
    pub summary: Option<PathBuf>,
}

/// One job's line in the summary.
#[derive(Clone, Debug, serde::Serialize)]
pub struct JobResult {
    pub index: usize,
    pub name: String,
    pub scene: String,
    pub output: String,
    /// `done`, `skipped` (its output exists with the same parameters),
    /// `failed`, or `not_run` (the batch was interrupted first).
    pub status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The exit code the job alone would have had.
    pub exit_code: i32,
    pub method: Option<Method>,
    pub spp: Option<u32>,
    pub total_s: f64,
    pub render_s: Option<f64>,
    pub stats: Option<String>,
    /// Whether it reused the streamlines / GPU scene of an earlier job.
    pub reused_streamlines: bool,
    pub reused_geometry: bool,
}

/// The summary JSON.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub version: &'static str,
    pub manifest: String,
    pub shard: Shard,
    /// Jobs in the whole manifest, and in this shard.
    pub jobs_total: usize,
    pub jobs_in_shard: usize,
    pub done: usize,
    pub skipped: usize,
    pub failed: usize,
    pub not_run: usize,
    pub device: Option<String>,
    /// Vulkan contexts made (one, unless a device was lost).
    pub contexts: usize,
    pub total_s: f64,
    pub jobs: Vec<JobResult>,
}

impl Summary {
    /// 0 when every job of the shard is done or skipped; 2 when the
    /// failures are all bad input; 1 otherwise; 130 after Ctrl-C.
    pub fn exit_code(&self, interrupted: bool) -> i32 {
        if interrupted {
            return 130;
        }
        let codes: Vec<i32> = self.jobs.iter().filter(|j| j.status == "failed").map(|j| j.exit_code).collect();
        if codes.is_empty() {
            0
        } else if codes.iter().all(|&c| c == 2) {
            2
        } else {
            1
        }
    }
}

/// The summary's default path: `jobs.summary.json`, or
/// `jobs.shard-I-of-N.summary.json` for a shard.
pub(crate) fn default_summary_path(manifest: &Path, shard: Shard) -> PathBuf {
    let stem = manifest.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "batch".into());
    let name = if shard.count == 1 {
        format!("{stem}.summary.json")
    } else {
        format!("{stem}.shard-{}-of-{}.summary.json", shard.index, shard.count)
    };
    manifest.with_file_name(name)
}

/// A job's stats file: `OUTPUT.stats.json`.
pub(crate) fn stats_path(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_owned();
    s.push(".stats.json");
    PathBuf::from(s)
}

/// Whether `output` exists and its stats record this job's hash and a
/// finished render.
fn already_done(output: &Path, hash: &str) -> bool {
    if !output.is_file() {
        return false;
    }
    let Ok(text) = std::fs::read_to_string(stats_path(output)) else {
        return false;
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    v["job_hash"].as_str() == Some(hash) && v["stopped_by"].as_str() != Some("interrupt")
}

/// Runs the shard's jobs one after the other; progress and a line per job
/// go to `log`. The summary is rewritten after every job, so a killed batch
/// leaves one that says how far it got.
pub fn run(
    manifest: &Manifest,
    options: &BatchOptions,
    interrupt: Option<Arc<AtomicBool>>,
    log: &mut dyn FnMut(&str),
) -> Result<(Summary, bool), Error> {
    let t0 = Instant::now();
    let shard = options.shard.unwrap_or(Shard::ALL);
    let summary_path = options.summary.clone().unwrap_or_else(|| default_summary_path(&manifest.path, shard));
    crate::output::check_writable(&summary_path)?;
    let base = manifest.path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mine: Vec<&JobEntry> = manifest.jobs.iter().filter(|j| shard.contains(j.index)).collect();
    let mut summary = Summary {
        version: env!("CARGO_PKG_VERSION"),
        manifest: manifest.path.display().to_string(),
        shard,
        jobs_total: manifest.jobs.len(),
        jobs_in_shard: mine.len(),
        done: 0,
        skipped: 0,
        failed: 0,
        not_run: 0,
        device: None,
        contexts: 0,
        total_s: 0.0,
        jobs: Vec::new(),
    };
    let cache = Arc::new(std::sync::Mutex::new(crate::job::RenderCache::default()));
    let mut context: Option<Arc<crate::gpu::Context>> = None;
    let interrupted = || interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst));
    let mut stopped = false;
    for (n, entry) in mine.iter().enumerate() {
        let t = Instant::now();
        let mut result = JobResult {
            index: entry.index,
            name: entry.name.clone(),
            scene: entry.scene.display().to_string(),
            output: entry.output.display().to_string(),
            status: "not_run",
            error: None,
            exit_code: 0,
            method: None,
            spp: None,
            total_s: 0.0,
            render_s: None,
            stats: None,
            reused_streamlines: false,
            reused_geometry: false,
        };
        if stopped || interrupted() {
            stopped = true;
            summary.not_run += 1;
            summary.jobs.push(result);
            continue;
        }
        let outcome = (|| -> Result<&'static str, Error> {
            let job = entry.render_job(&base)?;
            result.method = Some(job.method);
            let hash = format!("{:016x}", crate::keys::JobKeys::of(&job)?.output());
            let stats = stats_path(&job.output);
            result.stats = Some(stats.display().to_string());
            if !options.force && already_done(&job.output, &hash) {
                return Ok("skipped");
            }
            if options.force {
                crate::checkpoint::Checkpointer::remove(&job.output);
            }
            if let Some(dir) = job.output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .map_err(|e| Error::Input(format!("{}: cannot create: {e}", dir.display())))?;
            }
            let mc = job.method.is_monte_carlo();
            if job.method.on_gpu() {
                if context.is_none() {
                    context = Some(crate::gpu::Context::new(&options.render.gpu)?);
                    summary.contexts += 1;
                }
                summary.device = context.as_ref().map(|c| c.info().name.clone());
            }
            let render_options = crate::job::RenderOptions {
                stats: Some(stats),
                checkpoint_s: if mc { options.checkpoint_s } else { None },
                resume: mc && options.resume,
                context: context.clone(),
                cache: Some(cache.clone()),
                interrupt: interrupt.clone(),
                job_hash: Some(hash),
                ..options.render.clone()
            };
            let report = crate::job::render(&job, &render_options)?;
            result.spp = report.spp;
            result.render_s = Some(report.render_s);
            result.reused_streamlines = report.reused_streamlines;
            result.reused_geometry = report.reused_geometry;
            if report.stopped_by == Some(crate::render::runner::StoppedBy::Interrupt) {
                stopped = true;
                return Ok("interrupted");
            }
            Ok("done")
        })();
        match outcome {
            Ok(status) => {
                result.status = if status == "interrupted" { "failed" } else { status };
                if status == "interrupted" {
                    result.error = Some("interrupted (the image so far was written)".into());
                    result.exit_code = 130;
                    summary.failed += 1;
                } else if status == "done" {
                    summary.done += 1;
                } else {
                    summary.skipped += 1;
                }
            }
            Err(e) => {
                result.status = "failed";
                result.error = Some(e.to_string().replace('\n', " "));
                result.exit_code = e.exit_code();
                summary.failed += 1;
                // A lost or hung device: the next job gets a new context.
                if let Error::Gpu(g) = &e
                    && g.is_device_lost()
                {
                    cache.lock().map(|mut c| c.clear()).ok();
                    context = None;
                    if let Some(m) = &mut result.error {
                        m.push_str(" (the device was lost: the next job gets a new Vulkan context)");
                    }
                }
            }
        }
        result.total_s = t.elapsed().as_secs_f64();
        let line = match &result.error {
            Some(err) => format!("[{}/{}] {}: {}: {err}", n + 1, mine.len(), result.name, result.status),
            None => format!("[{}/{}] {}: {} ({:.2} s)", n + 1, mine.len(), result.name, result.status, result.total_s),
        };
        log(&line);
        summary.jobs.push(result);
        summary.total_s = t0.elapsed().as_secs_f64();
        write_summary(&summary_path, &summary)?;
    }
    // GPU objects of the cache go before the context they were made on.
    cache.lock().map(|mut c| c.clear()).ok();
    if let Some(ctx) = context.take() {
        let log = ctx.validation().clone();
        drop(ctx);
        crate::job::check_validation(&log)?;
    }
    summary.total_s = t0.elapsed().as_secs_f64();
    write_summary(&summary_path, &summary)?;
    Ok((summary, stopped))
}

fn write_summary(path: &Path, summary: &Summary) -> Result<(), Error> {
    crate::output::write_json(path, summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(text: &str) -> Result<Manifest, Error> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("jobs.toml");
        std::fs::write(&p, text).unwrap();
        load(&p)
    }

    #[test]
    fn grids_expand_in_order_with_placeholders() {
        let m = manifest(
            r#"
            [defaults]
            spp = 8
            [[job]]
            scene = "a.toml"
            output = "out/{scene}-{method}-{spp}.png"
            grid = { method = ["wos", "pt"], spp = [16, 64, 256] }
            [[job]]
            scene = "b.toml"
            output = "b.png"
            "#,
        )
        .unwrap();
        let names: Vec<String> =
            m.jobs.iter().map(|j| j.output.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(
            names,
            ["a-wos-16.png", "a-wos-64.png", "a-wos-256.png", "a-pt-16.png", "a-pt-64.png", "a-pt-256.png", "b.png"]
        );
        assert_eq!(m.jobs[6].values["spp"], "8");
        assert!(m.jobs.iter().enumerate().all(|(i, j)| j.index == i));
    }

    #[test]
    fn a_series_shares_one_colour_scale_from_the_defaults() {
        let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/default.toml");
        let m = manifest(&format!(
            "[defaults]\ncolor = \"vorticity\"\ncolor_range = [-2, 2]\ncolorbar = \"separate\"\n\
             [[job]]\nscene = \"{scene}\"\noutput = \"f-{{colormap}}.png\"\ngrid = {{ colormap = [\"coolwarm\", \"magma_r\"] }}\n\
             [[job]]\nscene = \"{scene}\"\noutput = \"g.png\"\ncolor_range = \"0,1\"\ncolor = \"speed\"\n"
        ))
        .unwrap();
        let jobs: Vec<RenderJob> = m.jobs.iter().map(|j| j.render_job(Path::new("/")).unwrap()).collect();
        assert_eq!(jobs[0].color_range, Some([-2.0, 2.0]));
        assert_eq!(jobs[1].color_range, Some([-2.0, 2.0]));
        assert_eq!(jobs[0].colormap.map(|c| c.name()).as_deref(), Some("coolwarm"));
        assert_eq!(jobs[1].colormap.map(|c| c.name()).as_deref(), Some("magma_r"));
        assert_eq!(jobs[0].colorbar, crate::render::color::Colorbar::Separate);
        assert_eq!(jobs[2].color_range, Some([0.0, 1.0]));
        let m = manifest(&format!(
            "[[job]]\nscene = \"{scene}\"\noutput = \"x.png\"\ncolor = \"speed\"\ncolor_range = [1, 0]\n"
        ))
        .unwrap();
        let e = m.jobs[0].render_job(Path::new("/")).unwrap_err().to_string();
        assert!(e.contains("color_range") && e.contains("MIN < MAX"), "{e}");
    }

    #[test]
    fn layout_errors_stop_the_batch_and_job_errors_mark_the_job() {
        let e = manifest("[[job]]\nscene = \"a.toml\"\noutput = \"x.png\"\ngrid = { spp = [1, 2] }").unwrap_err();
        assert!(e.to_string().contains("both write"), "{e}");
        assert!(manifest("[jobs]\n").unwrap_err().to_string().contains("unknown key 'jobs'"));
        assert!(manifest("").unwrap_err().to_string().contains("no jobs"));
        assert!(manifest("[[job]\n").unwrap_err().to_string().contains("line 1"));
        let m =
            manifest("[[job]]\nscene = \"a.toml\"\noutpt = \"x.png\"\n[[job]]\nscene = \"a.toml\"\noutput = \"y.png\"")
                .unwrap();
        assert_eq!(m.jobs.len(), 2);
        assert!(m.jobs[0].problem.as_ref().unwrap().contains("unknown key 'outpt'"));
        assert!(m.jobs[1].problem.is_none());
        let m = manifest("[[job]]\nscene = \"a.toml\"\noutput = \"{nope}.png\"").unwrap();
        assert!(m.jobs[0].problem.as_ref().unwrap().contains("unknown placeholder {nope}"));
    }

    #[test]
    fn shards_partition_the_jobs() {
        for n in 1..9 {
            let mut count = vec![0; 23];
            for i in 0..n {
                let s = Shard::parse(&format!("{i}/{n}")).unwrap();
                for (j, c) in count.iter_mut().enumerate() {
                    *c += s.contains(j) as usize;
                }
            }
            assert!(count.iter().all(|&c| c == 1), "{n}: {count:?}");
        }
        for bad in ["", "1", "2/2", "-1/2", "0/0", "a/b"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn slurm_array_variables_give_the_shard() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        assert_eq!(Shard::from_slurm(env(&[])).unwrap(), None);
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
        ]))
        .unwrap();
        assert_eq!(s, Some(Shard { index: 4, count: 8 }));
        let s =
            Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4")])).unwrap().unwrap();
        assert_eq!(s, Shard { index: 3, count: 4 });
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "20"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "30"),
            ("SLURM_ARRAY_TASK_STEP", "10"),
        ]))
        .unwrap()
        .unwrap();
        assert_eq!(s, Shard { index: 2, count: 4 });
        assert!(Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "3")])).is_err());
        assert!(Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "4")])).is_err());
    }
}
