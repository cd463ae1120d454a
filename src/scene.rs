//! The scene file (TOML) and its validation into a [`RenderJob`]. Every key is
//! documented once, in docs/scene.md; unknown keys are errors, as are NaN,
//! out-of-range and absurd values, each named by file, line and key.
//!
//! `[field]` is read as a table by hand rather than by serde, since an
//! analytic field's parameters are keys of their own (`t = 0.25`) whose names
//! depend on the field: each is checked against that field's parameter list.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::field::{Domain, FieldSpec, SliceAxis, Subtract};
use crate::render::color::{ColorBy, Colorbar, Colormap};
use crate::render::lic::LicSettings;
use crate::render::lines::LineEnds;
use crate::render::pathtrace::PtSettings;
use crate::render::post::Contrast;
use crate::render::wos::WosSettings;
use crate::streamlines::StreamlineParams;

pub use crate::render::Method;
use crate::render::grid::GridSettings;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    lines: Option<String>,
    field: Option<toml::Table>,
    #[serde(default)]
    streamlines: StreamlinesSection,
    #[serde(default)]
    render: RenderSection,
    #[serde(default)]
    wos: WosSettings,
    #[serde(default)]
    lic: LicSettings,
    #[serde(default)]
    pt: PtSettings,
    #[serde(default)]
    grid: GridSettings,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct StreamlinesSection {
    d_sep: Option<f64>,
    /// d_sep in domain units.
    d_sep_length: Option<f64>,
    d_test: Option<f64>,
    fade: Option<f64>,
    separatrices: Option<bool>,
    gap_fill: Option<f64>,
    step: Option<f64>,
    /// `[[x, y], …]`, or a text file of `x y` (or `x, y`) lines.
    seeds: Option<toml::Value>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RenderSection {
    method: Option<Method>,
    /// `[width, height]` or `"WxH"` (as in batch manifests).
    size: Option<toml::Value>,
    spp: Option<i64>,
    seed: Option<i64>,
    output: Option<String>,
    line_width: Option<f64>,
    line_ends: Option<LineEnds>,
    line_width_by: Option<ColorBy>,
    arrows: Option<bool>,
    arrow_spacing: Option<f64>,
    png_bits: Option<i64>,
    linear: Option<bool>,
    time: Option<f64>,
    target_error: Option<f64>,
    contrast: Option<Contrast>,
    color: Option<ColorBy>,
    colormap: Option<Colormap>,
    /// `[min, max]` or `"min,max"`.
    color_range: Option<toml::Value>,
    colorbar: Option<Colorbar>,
}

/// Command-line overrides (the same meaning as the scene keys).
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    pub method: Option<Method>,
    pub size: Option<[u32; 2]>,
    pub spp: Option<u32>,
    pub seed: Option<u32>,
    pub output: Option<PathBuf>,
    pub lines: Option<PathBuf>,
    /// `--periodic`.
    pub periodic: Option<[bool; 2]>,
    pub d_sep: Option<f64>,
    pub line_width: Option<f64>,
    pub line_ends: Option<LineEnds>,
    pub line_width_by: Option<ColorBy>,
    pub arrows: Option<bool>,
    pub arrow_spacing: Option<f64>,
    pub png_bits: Option<u8>,
    pub linear: bool,
    pub time_s: Option<f64>,
    pub target_error: Option<f64>,
    pub contrast: Option<Contrast>,
    pub color: Option<ColorBy>,
    pub colormap: Option<Colormap>,
    pub color_range: Option<[f64; 2]>,
    pub colorbar: Option<Colorbar>,
}

/// A validated render: everything checked, paths resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderJob {
    /// The scene or field file the job came from.
    pub source: PathBuf,
    pub field: Option<FieldSpec>,
    /// A constant velocity removed from the field (`[field] subtract`).
    pub subtract: Option<Subtract>,
    /// Along which axes the field repeats, its domain one period (`[field] periodic`).
    pub periodic: [bool; 2],
    pub lines: Option<PathBuf>,
    pub streamlines: StreamlineParams,
    pub method: Method,
    /// Requested size; a 0 is filled from the domain's aspect ratio.
    pub size: [u32; 2],
    /// Samples per pixel where the scene, the command line or a manifest
    /// names them; `None`: see [`RenderJob::spp_limit`].
    pub spp: Option<u32>,
    pub seed: u32,
    pub output: PathBuf,
    pub line_width_px: f64,
    /// Faded ends as lighter or as narrower ink (lines method).
    pub line_ends: LineEnds,
    /// An attribute the lines method's width follows (none: constant).
    pub line_width_by: ColorBy,
    /// Arrowheads showing the flow's direction (lines method).
    pub arrows: bool,
    /// Their spacing along a line, in d_sep.
    pub arrow_spacing: f64,
    pub png_bits: u8,
    pub linear: bool,
    /// Stop after this many seconds of rendering (Monte Carlo methods).
    pub time_s: Option<f64>,
    /// Stop when the mean per-pixel standard error falls below this.
    pub target_error: Option<f64>,
    pub wos: WosSettings,
    pub lic: LicSettings,
    pub pt: PtSettings,
    pub grid: GridSettings,
    /// Contrast enhancement of the output.
    pub contrast: Contrast,
    /// A second attribute in colour.
    pub color: ColorBy,
    /// Its map (`None`: the attribute's default).
    pub colormap: Option<Colormap>,
    /// The values at the map's ends (`None`: from the image).
    pub color_range: Option<[f64; 2]>,
    pub colorbar: Colorbar,
}

impl Default for RenderJob {
    /// The defaults of every key a scene or the command line leaves out
    /// (docs/scene.md); `apply` fills in those that depend on the method.
    fn default() -> Self {
        RenderJob {
            source: PathBuf::new(),
            field: None,
            subtract: None,
            periodic: [false, false],
            lines: None,
            streamlines: StreamlineParams::default(),
            method: Method::Lines,
            size: [512, 0],
            spp: None,
            seed: 1,
            output: PathBuf::new(),
            line_width_px: 1.5,
            line_ends: LineEnds::Fade,
            line_width_by: ColorBy::None,
            arrows: false,
            arrow_spacing: crate::render::lines::DEFAULT_ARROW_SPACING,
            png_bits: 8,
            linear: false,
            time_s: None,
            target_error: None,
            wos: WosSettings::default(),
            lic: LicSettings::default(),
            pt: PtSettings::default(),
            grid: GridSettings::default(),
            contrast: Contrast::None,
            color: ColorBy::None,
            colormap: None,
            color_range: None,
            colorbar: Colorbar::None,
        }
    }
}

/// Samples per pixel where no one names a count and no other stop rule is set.
pub const DEFAULT_SPP: u32 = 64;

impl RenderJob {
    /// How the lines method draws this job's lines (in `domain`).
    pub fn line_style(&self, domain: &Domain) -> crate::render::lines::LineStyle {
        crate::render::lines::LineStyle {
            width_px: self.line_width_px,
            ends: self.line_ends,
            arrows: self.arrows,
            arrow_spacing: self.arrow_spacing,
            d_sep: self.streamlines.d_sep_len(domain),
        }
    }

    /// The sample count the render stops at (Monte Carlo methods): the one
    /// named (scene, command line, manifest), which caps `time` and
    /// `target_error` too (whichever comes first); else, with `time` or
    /// `target_error`, only the safety limit [`MAX_SPP`], so that the rule the
    /// user named decides; else [`DEFAULT_SPP`].
    pub fn spp_limit(&self) -> u32 {
        match self.spp {
            Some(n) => n,
            None if self.time_s.is_some() || self.target_error.is_some() => MAX_SPP,
            None => DEFAULT_SPP,
        }
    }
}

/// What the scene said about values whose defaults depend on the method.
#[derive(Clone, Copy, Debug, Default)]
struct MethodDefaults {
    d_sep: Option<f64>,
    d_sep_length: Option<f64>,
    fade: Option<f64>,
}

/// The largest image side accepted (the accumulator's limit).
pub use crate::render::accumulate::MAX_SIDE_PX;
/// The most samples per pixel accepted, and the safety limit of a render
/// stopped by time or target error alone. 2^20: the accumulator keeps
/// float32 sums, whose rounding grows with the count (a sum of 2^20 grays
/// has a unit in the last place of 1/16), so more samples would not make a
/// better image; and a mean standard error of a gray is at most
/// 0.5/sqrt(2^20) ≈ 4.9e-4 there, below any target error a picture needs
/// (an 8-bit gray level is 3.9e-3).
pub const MAX_SPP: u32 = 1 << 20;

/// One line: `file: line N: message` from a TOML error.
fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let start = span.start.min(text.len());
            let line = text[..start].matches('\n').count() + 1;
            // The line itself, so a type error says which key it is about.
            let this = text.lines().nth(line - 1).unwrap_or("").trim();
            let shown: String = this
                .chars()
                .take(60)
                .flat_map(|c| if c.is_control() { c.escape_default().collect::<Vec<_>>() } else { vec![c] })
                .collect();
            // Type and value errors do not name their key; the line does.
            if shown.is_empty() || !msg.starts_with("invalid") {
                format!("{}: line {line}: {msg}", path.display())
            } else {
                format!("{}: line {line} ({shown}): {msg}", path.display())
            }
        }
        None => format!("{}: {msg}", path.display()),
    }
}

fn as_f64(path: &Path, key: &str, v: &toml::Value) -> Result<f64, String> {
    let x = match v {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        other => return Err(format!("{}: [field] {key}: expected a number, got {}", path.display(), other.type_str())),
    };
    if !x.is_finite() {
        return Err(format!("{}: [field] {key} = {x}: must be finite", path.display()));
    }
    Ok(x)
}

fn parse_domain(path: &Path, v: &toml::Value) -> Result<Domain, String> {
    let arr = v
        .as_array()
        .filter(|a| a.len() == 4)
        .ok_or_else(|| format!("{}: [field] domain: expected [xmin, ymin, xmax, ymax]", path.display()))?;
    let mut d = [0.0; 4];
    for (i, x) in arr.iter().enumerate() {
        d[i] = as_f64(path, "domain", x)?;
    }
    let dom = Domain::new(d[0], d[1], d[2], d[3]);
    dom.check().map_err(|e| format!("{}: [field] {e}", path.display()))?;
    Ok(dom)
}

fn parse_field(path: &Path, base: &Path, t: &toml::Table) -> Result<FieldSpec, String> {
    let e = |m: String| format!("{}: [field] {m}", path.display());
    let sources: Vec<&str> = ["analytic", "file", "expr"].into_iter().filter(|k| t.contains_key(*k)).collect();
    if sources.len() != 1 {
        return Err(e(format!(
            "give exactly one of analytic, file, expr (found {})",
            if sources.is_empty() { "none".into() } else { sources.join(", ") }
        )));
    }
    let domain = t.get("domain").map(|v| parse_domain(path, v)).transpose()?;
    let mut rest: Vec<(&String, &toml::Value)> =
        t.iter().filter(|(k, _)| !matches!(k.as_str(), "analytic" | "file" | "expr" | "domain")).collect();
    match sources[0] {
        "analytic" => {
            let name = t["analytic"].as_str().ok_or_else(|| e("analytic: expected a field name string".into()))?;
            let is3d = crate::field::field3d::is_3d(name);
            let mut params = BTreeMap::new();
            let mut slice = None;
            for (k, v) in rest.drain(..) {
                match k.as_str() {
                    "slice" if is3d => slice = Some(parse_slice(path, v)?),
                    "slice" | "time" => {
                        return Err(e(format!(
                            "{k}: only for file fields{}",
                            if k == "slice" { " and the 3D analytic fields" } else { "" }
                        )));
                    }
                    _ => {
                        params.insert(k.clone(), as_f64(path, k, v)?);
                    }
                }
            }
            if is3d && domain.is_some() {
                return Err(e(format!("domain: not for the 3D field '{name}' (its box is fixed; choose a slice)")));
            }
            // Names are checked against the field's own list when it is built.
            Ok(FieldSpec::Analytic { name: name.to_owned(), params, domain, slice })
        }
        "expr" => {
            let arr = t["expr"]
                .as_array()
                .filter(|a| a.len() == 2)
                .ok_or_else(|| e("expr: expected [\"u(x, y)\", \"v(x, y)\"]".into()))?;
            let (Some(u), Some(v)) = (arr[0].as_str(), arr[1].as_str()) else {
                return Err(e("expr: both entries must be strings".into()));
            };
            if let Some((k, _)) = rest.first() {
                return Err(e(format!("unknown key '{k}' for an expr field")));
            }
            let domain = domain.ok_or_else(|| e("expr fields need domain = [xmin, ymin, xmax, ymax]".into()))?;
            Ok(FieldSpec::Expr { u: u.to_owned(), v: v.to_owned(), domain })
        }
        _ => {
            let file = t["file"].as_str().ok_or_else(|| e("file: expected a path string".into()))?;
            let mut slice = None;
            let mut time = 0usize;
            let mut vectors = None;
            let mut transpose = false;
            let mut level = 0usize;
            for (k, v) in rest {
                match k.as_str() {
                    "level" => {
                        level = v
                            .as_integer()
                            .filter(|i| *i >= 0)
                            .ok_or_else(|| e("level: expected a level (depth) index >= 0".into()))?
                            as usize;
                        let nc = Path::new(file)
                            .extension()
                            .is_some_and(|x| ["nc", "nc4", "cdf", "netcdf"].iter().any(|n| x.eq_ignore_ascii_case(n)));
                        if !nc {
                            return Err(e("level: only for NetCDF files (a depth or level dimension)".into()));
                        }
                    }
                    "layout" => {
                        transpose = match v.as_str() {
                            Some("yx") => false,
                            Some("xy") => true,
                            _ => {
                                return Err(e(
                                    "layout: expected \"yx\" (index [j, i], the default) or \"xy\" (index [i, j])"
                                        .into(),
                                ));
                            }
                        };
                        let npy = Path::new(file).extension().is_some_and(|x| x.eq_ignore_ascii_case("npy"));
                        if !npy {
                            return Err(e("layout: only for .npy files (the other formats carry their axes)".into()));
                        }
                    }
                    "slice" => slice = Some(parse_slice(path, v)?),
                    "vectors" => {
                        // A name, or two (NetCDF keeps u and v apart): ["U", "V"] or "U,V".
                        let names: Option<Vec<&str>> = match v {
                            toml::Value::String(s) => Some(vec![s.as_str()]),
                            toml::Value::Array(a) if a.len() == 2 => a.iter().map(|x| x.as_str()).collect(),
                            _ => None,
                        };
                        let names = names.filter(|n| n.iter().all(|s| !s.is_empty())).ok_or_else(|| {
                            e("vectors: expected the name of an array in the file, or two names [\"U\", \"V\"]".into())
                        })?;
                        vectors = Some(names.join(","));
                    }
                    "time" => {
                        time = v
                            .as_integer()
                            .filter(|i| *i >= 0)
                            .ok_or_else(|| e("time: expected a time step index >= 0".into()))?
                            as usize;
                    }
                    other => {
                        return Err(e(format!(
                            "unknown key '{other}' for a file field (file, domain, slice, time, vectors, layout, level)"
                        )));
                    }
                }
            }
            Ok(FieldSpec::File { path: base.join(file), slice, time, domain, vectors, transpose, level })
        }
    }
}

/// `slice = { axis = "x"|"y"|"z", at = 0..1 }`.
fn parse_slice(path: &Path, v: &toml::Value) -> Result<(SliceAxis, f64), String> {
    let e = |m: &str| format!("{}: [field] {m}", path.display());
    let s = v.as_table().ok_or_else(|| e("slice: expected { axis = \"x\"|\"y\"|\"z\", at = 0..1 }"))?;
    for key in s.keys() {
        if key != "axis" && key != "at" {
            return Err(e(&format!("slice: unknown key '{key}' (axis, at)")));
        }
    }
    let axis = match s.get("axis").and_then(|a| a.as_str()) {
        Some("x") => SliceAxis::X,
        Some("y") => SliceAxis::Y,
        Some("z") => SliceAxis::Z,
        _ => return Err(e("slice.axis: expected \"x\", \"y\" or \"z\"")),
    };
    let at = s.get("at").map(|a| as_f64(path, "slice.at", a)).transpose()?.unwrap_or(0.5);
    if !(0.0..=1.0).contains(&at) {
        return Err(e(&format!("slice.at = {at}: a fraction of the axis extent in [0, 1]")));
    }
    Ok((axis, at))
}

/// `--periodic x|y|xy|none`.
pub fn parse_periodic_axes(s: &str) -> Result<[bool; 2], String> {
    match s.to_ascii_lowercase().as_str() {
        "x" => Ok([true, false]),
        "y" => Ok([false, true]),
        "xy" | "yx" | "both" => Ok([true, true]),
        "none" => Ok([false, false]),
        _ => Err(format!("{s:?}: expected x, y, xy or none")),
    }
}

/// `[field] periodic = [bool, bool]` (or one bool for both axes).
fn parse_periodic(path: &Path, v: &toml::Value) -> Result<[bool; 2], String> {
    let e = || {
        format!(
            "{}: [field] periodic: expected [x, y] as two booleans (e.g. [true, false]) or one boolean",
            path.display()
        )
    };
    match v {
        toml::Value::Boolean(b) => Ok([*b, *b]),
        toml::Value::Array(a) if a.len() == 2 => match (&a[0], &a[1]) {
            (toml::Value::Boolean(x), toml::Value::Boolean(y)) => Ok([*x, *y]),
            _ => Err(e()),
        },
        _ => Err(e()),
    }
}

/// `[field] subtract = [u0, v0] | "mean"`.
fn parse_subtract(path: &Path, v: &toml::Value) -> Result<Subtract, String> {
    let e = || format!("{}: [field] subtract: expected [u0, v0] or \"mean\"", path.display());
    match v {
        toml::Value::String(s) if s == "mean" => Ok(Subtract::Mean),
        toml::Value::Array(a) if a.len() == 2 => {
            Ok(Subtract::Velocity([as_f64(path, "subtract", &a[0])?, as_f64(path, "subtract", &a[1])?]))
        }
        _ => Err(e()),
    }
}

fn check_count(path: &Path, key: &str, v: i64, lo: i64, hi: i64) -> Result<u32, String> {
    if v < lo || v > hi {
        return Err(format!("{}: {key} = {v}: must be in [{lo}, {hi}]", path.display()));
    }
    Ok(v as u32)
}

/// Reads and validates a scene file, then applies the overrides.
pub fn load_scene(path: &Path, overrides: &Overrides) -> Result<RenderJob, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let scene: SceneFile = toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut field_table = scene.field.clone();
    let subtract = match field_table.as_mut().and_then(|t| t.remove("subtract")) {
        Some(v) => Some(parse_subtract(path, &v)?),
        None => None,
    };
    let periodic = match field_table.as_mut().and_then(|t| t.remove("periodic")) {
        Some(v) => parse_periodic(path, &v)?,
        None => [false, false],
    };
    let field = field_table.as_ref().map(|t| parse_field(path, &base, t)).transpose()?;
    let lines = scene.lines.as_ref().map(|l| base.join(l));
    let r = &scene.render;
    let s = &scene.streamlines;
    let d = RenderJob::default();
    let mut job = RenderJob {
        source: path.to_owned(),
        field,
        subtract,
        periodic,
        lines,
        method: r.method.unwrap_or(d.method),
        line_width_px: r.line_width.unwrap_or(d.line_width_px),
        line_ends: r.line_ends.unwrap_or(d.line_ends),
        line_width_by: r.line_width_by.unwrap_or(d.line_width_by),
        arrows: r.arrows.unwrap_or(d.arrows),
        arrow_spacing: r.arrow_spacing.unwrap_or(d.arrow_spacing),
        linear: r.linear.unwrap_or(d.linear),
        time_s: r.time,
        target_error: r.target_error,
        wos: scene.wos,
        lic: scene.lic,
        pt: scene.pt,
        grid: scene.grid,
        contrast: r.contrast.unwrap_or(d.contrast),
        color: r.color.unwrap_or(d.color),
        colormap: r.colormap,
        color_range: r
            .color_range
            .as_ref()
            .map(|v| {
                crate::render::color::range_from_toml(v)
                    .map_err(|m| format!("{}: [render] color_range = {m}", path.display()))
            })
            .transpose()?,
        colorbar: r.colorbar.unwrap_or(d.colorbar),
        ..d
    };
    let sp = &mut job.streamlines;
    sp.d_test = s.d_test.unwrap_or(sp.d_test);
    sp.separatrices = s.separatrices.unwrap_or(sp.separatrices);
    sp.gap_fill = s.gap_fill.unwrap_or(sp.gap_fill);
    sp.step = s.step.unwrap_or(sp.step);
    if let Some(v) = &s.seeds {
        sp.seeds = parse_seeds(path, &base, v)?;
    }
    match &r.size {
        None => {}
        Some(toml::Value::String(text)) => {
            job.size = parse_size(text).map_err(|m| format!("{}: [render] size = {m}", path.display()))?;
        }
        Some(toml::Value::Array(a)) if a.len() == 2 && a.iter().all(toml::Value::is_integer) => {
            let side = |k: usize| a[k].as_integer().unwrap_or(-1);
            job.size = [
                check_count(path, "[render] size[0]", side(0), 0, MAX_SIDE_PX as i64)?,
                check_count(path, "[render] size[1]", side(1), 0, MAX_SIDE_PX as i64)?,
            ];
        }
        Some(v) => {
            return Err(format!(
                "{}: [render] size = {v}: expected [width, height] or \"WIDTHxHEIGHT\", e.g. [512, 256] or \"512x256\"",
                path.display()
            ));
        }
    }
    if let Some(v) = r.spp {
        job.spp = Some(check_count(path, "[render] spp", v, 1, MAX_SPP as i64)?);
    }
    if let Some(v) = r.seed {
        job.seed = check_count(path, "[render] seed", v, 0, u32::MAX as i64)?;
    }
    if let Some(v) = r.png_bits {
        job.png_bits = check_count(path, "[render] png_bits", v, 8, 16)? as u8;
    }
    if let Some(o) = &r.output {
        job.output = base.join(o);
    }
    if s.d_sep.is_some() && s.d_sep_length.is_some() {
        return Err(format!("{}: [streamlines] d_sep and d_sep_length: give one", path.display()));
    }
    let defaults = MethodDefaults { d_sep: s.d_sep, d_sep_length: s.d_sep_length, fade: s.fade };
    apply(job, overrides, defaults).map_err(|m| format!("{}: {m}", path.display()))
}

/// `[streamlines] seeds`: an array of `[x, y]`, or a text file (relative to
/// the scene) of one `x y` or `x, y` per line, `#` comments.
fn parse_seeds(path: &Path, base: &Path, v: &toml::Value) -> Result<Vec<[f64; 2]>, String> {
    let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    match v {
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(k, p)| match p.as_array().map(|q| q.iter().map(num).collect::<Option<Vec<f64>>>()) {
                Some(Some(q)) if q.len() == 2 => Ok([q[0], q[1]]),
                _ => Err(format!("{}: [streamlines] seeds[{k}] = {p}: expected [x, y]", path.display())),
            })
            .collect(),
        toml::Value::String(file) => {
            let f = base.join(file);
            // A regular file of sane size (not a device, not a fuzzer's /dev/zero).
            let meta = std::fs::metadata(&f).map_err(|e| format!("{}: cannot read: {e}", f.display()))?;
            if !meta.is_file() || meta.len() > 16 << 20 {
                return Err(format!("{}: cannot read: not a seed file (a text file of at most 16 MiB)", f.display()));
            }
            let text = std::fs::read_to_string(&f).map_err(|e| format!("{}: cannot read: {e}", f.display()))?;
            let mut seeds = Vec::new();
            for (n, line) in text.lines().enumerate() {
                let line = line.split('#').next().unwrap_or("").trim();
                if line.is_empty() {
                    continue;
                }
                let q: Vec<Option<f64>> = line
                    .split(|c: char| c == ',' || c.is_whitespace())
                    .filter(|t| !t.is_empty())
                    .map(|t| t.parse().ok())
                    .collect();
                match q.as_slice() {
                    [Some(x), Some(y)] => seeds.push([*x, *y]),
                    _ => {
                        return Err(format!("{}: line {}: expected 'x y' or 'x, y', got {line:?}", f.display(), n + 1));
                    }
                }
                if seeds.len() > crate::streamlines::MAX_SEEDS {
                    return Err(format!("{}: more than {} seeds", f.display(), crate::streamlines::MAX_SEEDS));
                }
            }
            Ok(seeds)
        }
        _ => Err(format!("{}: [streamlines] seeds = {v}: expected [[x, y], ...] or a file name", path.display())),
    }
}

/// A job for a field file given directly (`flowmc render data.vtk`): defaults
/// for everything else.
pub fn job_for_field_file(path: &Path, overrides: &Overrides) -> Result<RenderJob, String> {
    let job = RenderJob { source: path.to_owned(), field: Some(FieldSpec::of_file(path)), ..RenderJob::default() };
    apply(job, overrides, MethodDefaults::default())
}

/// Applies command-line overrides, the defaults that depend on the method
/// (known only now), and the final checks.
fn apply(mut job: RenderJob, o: &Overrides, scene: MethodDefaults) -> Result<RenderJob, String> {
    if let Some(m) = o.method {
        job.method = m;
    }
    if let Some(p) = o.periodic {
        job.periodic = p;
    }
    if let Some(s) = o.size {
        job.size = s;
    }
    if let Some(v) = o.spp {
        job.spp = Some(v);
    }
    if let Some(v) = o.seed {
        job.seed = v;
    }
    // --d-sep and d_sep are fractions of the width; d_sep_length a length;
    // the default a fraction of the shorter side (as many lines across a
    // channel's height as across a square's side).
    use crate::streamlines::Unit;
    (job.streamlines.d_sep, job.streamlines.unit) = match (o.d_sep.or(scene.d_sep), scene.d_sep_length) {
        (Some(f), _) => (f, Unit::Width),
        (None, Some(l)) => (l, Unit::Length),
        (None, None) => (job.method.default_d_sep(), Unit::ShortSide),
    };
    job.streamlines.fade = scene.fade.unwrap_or(5.0 * job.streamlines.d_sep);
    if o.time_s.is_some() {
        job.time_s = o.time_s;
    }
    if o.target_error.is_some() {
        job.target_error = o.target_error;
    }
    if let Some(c) = o.contrast {
        job.contrast = c;
    }
    if let Some(c) = o.color {
        job.color = c;
    }
    if o.colormap.is_some() {
        job.colormap = o.colormap;
    }
    if o.color_range.is_some() {
        job.color_range = o.color_range;
    }
    if let Some(c) = o.colorbar {
        job.colorbar = c;
    }
    if let Some(r) = job.color_range {
        crate::render::color::check_range(r)?;
    }
    if job.color == ColorBy::None
        && (job.colormap.is_some() || job.color_range.is_some() || job.colorbar != Colorbar::None)
    {
        return Err(
            "--colormap, --color-range and --colorbar colour an attribute: name one with --color speed|vorticity"
                .into(),
        );
    }
    if job.color != ColorBy::None && job.field.is_none() {
        return Err(format!("--color {}: needs a [field] (a lines file has no vectors)", job.color.name()));
    }
    if let Some(v) = o.line_width {
        job.line_width_px = v;
    }
    if let Some(v) = o.line_ends {
        job.line_ends = v;
    }
    if let Some(v) = o.line_width_by {
        job.line_width_by = v;
    }
    if job.line_width_by != ColorBy::None && job.field.is_none() {
        return Err(format!(
            "line_width_by {}: needs a [field] (a lines file has no vectors)",
            job.line_width_by.name()
        ));
    }
    if let Some(v) = o.arrows {
        if v && job.method != Method::Lines {
            return Err(format!(
                "--arrows: the lines method draws arrowheads; {} does not (render --method lines)",
                job.method.name()
            ));
        }
        job.arrows = v;
    }
    if let Some(v) = o.arrow_spacing {
        job.arrow_spacing = v;
    }
    if !(job.arrow_spacing.is_finite() && (1.0..=1000.0).contains(&job.arrow_spacing)) {
        return Err(format!("arrow_spacing = {}: must be in [1, 1000] d_sep", job.arrow_spacing));
    }
    if let Some(v) = o.png_bits {
        job.png_bits = v;
    }
    job.linear |= o.linear;
    if let Some(l) = &o.lines {
        job.lines = Some(l.clone());
    }
    job.streamlines.seed = job.seed;
    job.streamlines.check().map_err(|m| format!("[streamlines] {m}"))?;
    if job.size.iter().any(|&s| s > MAX_SIDE_PX) || job.size == [0, 0] {
        return Err(format!(
            "size {}x{}: each side must be at most {MAX_SIDE_PX} px, and not both 0",
            job.size[0], job.size[1]
        ));
    }
    if let Some(n) = job.spp
        && !(1..=MAX_SPP).contains(&n)
    {
        return Err(format!("spp = {n}: must be in [1, {MAX_SPP}]"));
    }
    if let Some(t) = job.time_s
        && !(t.is_finite() && t > 0.0 && t <= 30.0 * 86_400.0)
    {
        return Err(format!("time = {t}: must be a number of seconds in (0, 2592000]"));
    }
    if let Some(e) = job.target_error
        && !(e.is_finite() && e > 0.0 && e < 1.0)
    {
        return Err(format!("target_error = {e}: must be in (0, 1) (a standard error of the mean gray)"));
    }
    job.wos.check()?;
    job.lic.check()?;
    job.pt.check()?;
    job.grid.check()?;
    if !(job.line_width_px.is_finite() && job.line_width_px > 0.0 && job.line_width_px <= 64.0) {
        return Err(format!("line_width = {}: must be in (0, 64] pixels", job.line_width_px));
    }
    if !matches!(job.png_bits, 8 | 16) {
        return Err(format!("png_bits = {}: must be 8 or 16", job.png_bits));
    }
    if job.field.is_none() && job.lines.is_none() {
        return Err("the scene needs a [field] or lines = \"file.json\"".into());
    }
    if job.output.as_os_str().is_empty() {
        let stem = job.source.file_stem().and_then(|s| s.to_str()).unwrap_or("flowmc");
        let dir = job.source.parent().map(Path::to_path_buf).unwrap_or_default();
        job.output = dir.join(format!("{stem}.{}.png", job.method.name()));
    }
    if let Some(o) = &o.output {
        job.output = o.clone();
    }
    crate::output::format_of(&job.output).map_err(|e| e.to_string())?;
    Ok(job)
}

/// Parses `WxH` (either may be 0 to keep the domain's aspect ratio).
pub fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT, e.g. 512x512"))?;
    let p = |v: &str| v.trim().parse::<u32>().map_err(|_| format!("{s:?}: expected WIDTHxHEIGHT, e.g. 512x512"));
    let size = [p(w)?, p(h)?];
    if size.iter().any(|&v| v > MAX_SIDE_PX) || size == [0, 0] {
        return Err(format!("{s:?}: each side must be at most {MAX_SIDE_PX} px, and not both 0"));
    }
    Ok(size)
}

/// The pixel size for `domain`: a 0 side follows the aspect ratio.
pub fn resolve_size(size: [u32; 2], domain: &Domain) -> [u32; 2] {
    let aspect = domain.width() / domain.height();
    match size {
        [0, h] => [((h as f64 * aspect).round() as u32).clamp(1, MAX_SIDE_PX), h],
        [w, 0] => [w, ((w as f64 / aspect).round() as u32).clamp(1, MAX_SIDE_PX)],
        s => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(text: &str) -> Result<RenderJob, String> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, text).unwrap();
        load_scene(&p, &Overrides::default()).map_err(|e| e.replace(&dir.path().display().to_string(), "DIR"))
    }

    #[test]
    fn full_scene_parses() {
        let j = scene(
            r#"
[field]
analytic = "double_gyre"
t = 0.25
domain = [0.0, 0.0, 2.0, 1.0]
[streamlines]
d_sep = 0.03
d_test = 0.6
fade = 0.1
separatrices = false
[render]
method = "lines"
size = [256, 0]
spp = 16
seed = 9
output = "out.png"
"#,
        )
        .unwrap();
        assert_eq!(j.method, Method::Lines);
        assert_eq!(j.size, [256, 0]);
        assert_eq!((j.spp, j.seed), (Some(16), 9));
        let t = scene("[field]\nanalytic = \"four_centers\"\n[render]\nsize = \"512x256\"\n").unwrap();
        assert_eq!(t.size, [512, 256], "size as WxH, as in batch manifests");
        let c = scene(
            "[field]\nanalytic = \"four_centers\"\n[render]\ncolor = \"vorticity\"\ncolormap = \"coolwarm\"\n\
             color_range = [-3, 3.5]\ncolorbar = \"append\"\n",
        )
        .unwrap();
        assert_eq!(
            (c.colormap.unwrap().name(), c.color_range, c.colorbar),
            ("coolwarm".into(), Some([-3.0, 3.5]), Colorbar::Append)
        );
        let c = scene("[field]\nanalytic = \"four_centers\"\n[render]\ncolor = \"speed\"\ncolor_range = \"0, 2\"\n")
            .unwrap();
        assert_eq!(c.color_range, Some([0.0, 2.0]));
        assert_eq!(j.streamlines.d_sep, 0.03);
        assert!(!j.streamlines.separatrices);
        assert_eq!(j.output.file_name().unwrap(), "out.png");
        match j.field.unwrap() {
            FieldSpec::Analytic { name, params, domain, .. } => {
                assert_eq!(name, "double_gyre");
                assert_eq!(params["t"], 0.25);
                assert_eq!(domain, Some(Domain::new(0.0, 0.0, 2.0, 1.0)));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(resolve_size([256, 0], &Domain::new(0.0, 0.0, 2.0, 1.0)), [256, 128]);
    }

    #[test]
    fn bad_scenes_name_file_line_and_key() {
        for (text, needle) in [
            ("[render]\nmethod = \"lines\"\nsizes = [1, 2]\n", "DIR/s.toml: line 3: unknown field `sizes`"),
            ("[field]\nanalytic = \"x\"\n[render]\nspp = 0\n", "spp = 0"),
            ("[field]\nanalytic = \"x\"\n[render]\nsize = [100000, 4]\n", "size[0] = 100000"),
            (
                "[field]\nanalytic = \"x\"\n[render]\nsize = \"512by2\"\n",
                "[render] size = \"512by2\": expected WIDTHxHEIGHT",
            ),
            ("[field]\nanalytic = \"x\"\n[render]\nsize = 5\n", "[render] size = 5: expected [width, height] or"),
            ("[field]\nanalytic = \"x\"\n[render]\nsize = [1, 2, 3]\n", "expected [width, height]"),
            ("[field]\nanalytic = \"four_centers\"\nfile = \"a.vtk\"\n", "exactly one of analytic, file, expr"),
            ("[field]\nexpr = [\"x\", \"y\"]\n", "expr fields need domain"),
            ("[field]\nfile = \"a.vtk\"\nt = 1\n", "unknown key 't' for a file field"),
            ("[field]\nanalytic = \"four_centers\"\ndomain = [0, 0, 0, 1]\n", "xmin < xmax"),
            ("[field]\nanalytic = \"four_centers\"\n[streamlines]\nd_sep = nan\n", "d_sep = NaN"),
            ("[field]\nanalytic = \"four_centers\"\n[render]\noutput = \"a.jpg\"\n", "unsupported output format"),
            ("[render]\nmethod = \"lines\"\n", "needs a [field] or lines"),
            ("[render]\nmethod = \"splat\"\n", "unknown variant `splat`"),
            ("[field\n", "line 1"),
        ] {
            let e = scene(text).unwrap_err();
            assert!(e.contains(needle), "{needle:?} not in {e:?}");
            assert!(e.starts_with("DIR/s.toml: "), "{e}");
            assert!(!e.contains('\n'), "one line: {e}");
        }
    }

    #[test]
    fn method_defaults_follow_the_method_wherever_it_is_set() {
        let wos = scene("[field]\nanalytic = \"four_centers\"\n[render]\nmethod = \"wos\"\n").unwrap();
        assert_eq!((wos.streamlines.d_sep, wos.streamlines.fade), (0.025, 5.0 * 0.025));
        let lines = scene("[field]\nanalytic = \"four_centers\"\n").unwrap();
        assert_eq!((lines.streamlines.d_sep, lines.streamlines.fade), (0.02, 5.0 * 0.02));
        // --method on the command line decides too; a scene's own values win.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, "[field]\nanalytic = \"four_centers\"\n").unwrap();
        let o = Overrides { method: Some(Method::Wos), ..Default::default() };
        assert_eq!(load_scene(&p, &o).unwrap().streamlines.d_sep, 0.025);
        std::fs::write(&p, "[field]\nanalytic = \"four_centers\"\n[streamlines]\nd_sep = 0.03\nfade = 0.2\n").unwrap();
        let j = load_scene(&p, &o).unwrap();
        assert_eq!((j.streamlines.d_sep, j.streamlines.fade), (0.03, 0.2));
        // [wos] keys.
        let w = scene("[field]\nanalytic = \"four_centers\"\n[wos]\nepsilon = 0.001\nradius = 0.1\nmax_steps = 9\ntransmissive = false\n").unwrap();
        assert_eq!((w.wos.epsilon, w.wos.radius, w.wos.max_steps, w.wos.transmissive), (0.001, Some(0.1), 9, false));
        let c = scene("[field]\nanalytic = \"four_centers\"\n[wos]\ncache = \"mean-value\"\nstrata = 8\nreach = 0.4\n")
            .unwrap();
        assert_eq!((c.wos.cache, c.wos.strata, c.wos.reach), (crate::render::wos::WosCache::MeanValue, 8, 0.4));
        for (text, needle) in [
            ("[wos]\nepsilon = 0\n", "[wos] epsilon = 0"),
            ("[wos]\nradius = -1\n", "[wos] radius = -1"),
            ("[wos]\nmax_steps = 0\n", "[wos] max_steps = 0"),
            ("[wos]\nsteps = 3\n", "unknown field `steps`"),
            ("[render]\ntime = 0\n", "time = 0"),
            ("[render]\ntarget_error = 2\n", "target_error = 2"),
        ] {
            let e = scene(&format!("[field]\nanalytic = \"four_centers\"\n{text}")).unwrap_err();
            assert!(e.contains(needle), "{needle:?} not in {e:?}");
        }
    }

    #[test]
    fn method_sections_are_their_settings_with_one_check_each() {
        let j = scene(
            "[field]\nanalytic = \"four_centers\"\n[pt]\nlight_sampling = \"area\"\nsampler = \"independent\"\nmax_depth = 3\n[lic]\nlength = 7\nkernel = \"hann\"\n",
        )
        .unwrap();
        assert_eq!(j.pt.light_sampling, crate::render::pathtrace::LightSampling::Area);
        assert_eq!(j.pt.sampler, crate::render::pathtrace::Sampler::Independent);
        assert_eq!((j.pt.max_depth, j.pt.rr_depth), (3, PtSettings::default().rr_depth));
        assert_eq!((j.lic.length, j.lic.kernel), (7, crate::render::lic::Kernel::Hann));
        assert_eq!(j.wos, WosSettings::default());
        for (text, needle) in [
            ("[pt]\nmax_depth = 0\n", "[pt] max_depth = 0: must be in [1, 1024]"),
            ("[pt]\nmax_depth = -3\n", "(max_depth = -3)"),
            ("[pt]\nrr_depth = 2000\n", "[pt] rr_depth = 2000"),
            ("[pt]\nsampler = \"halton\"\n", "unknown variant `halton`"),
            ("[pt]\nlight = 1\n", "unknown field `light`"),
            ("[lic]\nlength = 0\n", "[lic] length = 0"),
            ("[lic]\nlen = 3\n", "unknown field `len`"),
            ("[wos]\nstrata = 0\n", "[wos] strata = 0: must be in [1, 1024]"),
            ("[wos]\nreach = 1.0\n", "[wos] reach = 1: must be in (0, 1)"),
            ("[wos]\ncache = \"harmonic\"\n", "unknown variant `harmonic`"),
        ] {
            let e = scene(&format!("[field]\nanalytic = \"four_centers\"\n{text}")).unwrap_err();
            assert!(e.contains(needle), "{needle:?} not in {e:?}");
            assert!(e.starts_with("DIR/s.toml: "), "{e}");
        }
    }

    #[test]
    fn a_named_stop_rule_is_not_capped_by_the_default_spp() {
        let base = "[field]\nanalytic = \"four_centers\"\n[render]\nmethod = \"wos\"\n";
        assert_eq!(scene(base).unwrap().spp_limit(), DEFAULT_SPP);
        for rule in ["time = 5", "target_error = 0.01"] {
            assert_eq!(scene(&format!("{base}{rule}\n")).unwrap().spp_limit(), MAX_SPP, "{rule}");
            // A named count still caps: whichever comes first.
            assert_eq!(scene(&format!("{base}{rule}\nspp = 8\n")).unwrap().spp_limit(), 8, "{rule} with spp");
        }
        assert_eq!(scene(&format!("{base}spp = 16\n")).unwrap().spp_limit(), 16);
    }

    #[test]
    fn overrides_win_and_sizes_parse() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, "[field]\nanalytic = \"four_centers\"\n[render]\nspp = 4\n").unwrap();
        let o = Overrides { spp: Some(8), size: Some([64, 32]), d_sep: Some(0.05), ..Default::default() };
        let j = load_scene(&p, &o).unwrap();
        assert_eq!((j.spp, j.size, j.streamlines.d_sep, j.streamlines.fade), (Some(8), [64, 32], 0.05, 0.25));
        assert_eq!(j.output, dir.path().join("s.lines.png"));
        assert_eq!(parse_size("640x480"), Ok([640, 480]));
        assert!(parse_size("640").is_err() && parse_size("0x0").is_err() && parse_size("99999x2").is_err());
    }
}
