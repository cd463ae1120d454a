//! NRRD files, after the Teem "Definition of NRRD File Format": `.nrrd` with
//! the data attached after the blank line that ends the header, and `.nhdr`
//! detached headers whose `data file:` names the data relative to the header.
//! `type: float|double`, `dimension: 3|4`, `sizes: C X Y [Z]` with the vector
//! components on the first (fastest) axis (its kind `vector`, `2-vector`,
//! `3-vector` ..., or, without kinds, a first size of 2 or 3; a fourth axis of
//! kind `time` is time rather than z); `encoding: raw|gzip|gz|ascii|text`,
//! `endian: little|big`, `line skip` and `byte skip`. Node positions come
//! from `space directions` (axis-aligned only) and `space origin`, else from
//! `spacings` / `axis mins` / `axis maxs` with `centers` (Teem's default
//! centering, cell, when an axis min is given without one: the min is then
//! the lower edge of the first cell and the first node sits half a spacing
//! above it), else unit spacing from 0. Hand-written: there is no maintained
//! Rust NRRD crate, and the header is a short list of `field: value` lines;
//! gzip is `flate2`'s.

use std::path::{Path, PathBuf};

use super::common::{self, Cursor, Endian, Packing, Scalar, ascii_values, show};
use super::uniform_bbox;
use crate::field::{FieldError, RawGrid};

/// One `field: value` line, with the field name lower-cased and its spaces
/// removed ("space directions" -> "spacedirections").
struct Line {
    line: usize,
    key: String,
    value: String,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Raw,
    Gzip,
    Ascii,
}

pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    let buf = common::read_file(path)?;
    let err = |m: String| FieldError::file(path, m);
    let mut cur = Cursor::new(&buf);
    let magic = cur.line().unwrap_or_default();
    if !(magic.len() == 8 && magic.starts_with(b"NRRD000") && magic[7].is_ascii_digit()) {
        return Err(err(format!("line 1: not a NRRD file (expected a magic like 'NRRD0004', got '{}')", show(magic))));
    }
    let mut fields: Vec<Line> = Vec::new();
    let mut ended = false;
    loop {
        let n = cur.line;
        let Some(l) = cur.line() else { break };
        if l.iter().all(u8::is_ascii_whitespace) {
            ended = true;
            break;
        }
        if l.first() == Some(&b'#') {
            continue;
        }
        let text = String::from_utf8_lossy(l);
        let kv = text.find(":=");
        match text.find(": ") {
            Some(i) if kv.is_none_or(|k| k > i) => {
                let key: String = text[..i].chars().filter(|c| *c != ' ').collect::<String>().to_ascii_lowercase();
                if let Some(prev) = fields.iter().find(|f| f.key == key) {
                    return Err(err(format!(
                        "line {n}: field '{}' given again (first on line {})",
                        &text[..i],
                        prev.line
                    )));
                }
                fields.push(Line { line: n, key, value: text[i + 2..].trim().to_string() });
            }
            _ if kv.is_some() => {} // key:=value metadata
            _ => return Err(err(format!("line {n}: expected 'field: value', got '{}'", show(l)))),
        }
    }
    let get = |k: &str| fields.iter().find(|f| f.key == k);
    let need = |k: &str, name: &str| get(k).ok_or_else(|| err(format!("no '{name}:' field")));
    let words = |f: &Line| f.value.split_whitespace().map(str::to_string).collect::<Vec<_>>();

    let t = need("type", "type")?;
    let scalar = match t.value.as_str() {
        "float" => Scalar::F32,
        "double" => Scalar::F64,
        o => return Err(err(format!("line {}: type '{}': float or double needed", t.line, show(o.as_bytes())))),
    };
    let d = need("dimension", "dimension")?;
    let dim = match d.value.parse::<usize>() {
        Ok(v @ 3..=4) => v,
        _ => {
            return Err(err(format!(
                "line {}: dimension {}: 3 (components, x, y) or 4 (components, x, y, z) needed",
                d.line,
                show(d.value.as_bytes())
            )));
        }
    };
    let per_axis = |f: &Line| -> Result<Vec<String>, FieldError> {
        let w = words(f);
        if w.len() != dim {
            return Err(err(format!("line {}: {} values for dimension {dim}", f.line, w.len())));
        }
        Ok(w)
    };
    let s = need("sizes", "sizes")?;
    let sizes = per_axis(s)?
        .iter()
        .map(|w| w.parse::<usize>().ok().filter(|&v| v > 0))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| {
            err(format!("line {}: sizes '{}': expected whole numbers of at least 1", s.line, show(s.value.as_bytes())))
        })?;
    let kinds = match get("kinds") {
        Some(k) => Some((k.line, per_axis(k)?)),
        None => None,
    };
    let vectorish = |k: &str| k.contains("vector") || k.contains("normal") || k == "point";
    let mut time = false;
    if let Some((line, k)) = &kinds {
        if let Some(i) = k.iter().skip(1).position(|k| vectorish(k)) {
            return Err(err(format!(
                "line {line}: axis {} is the vector axis (kind '{}'): the components must be the first axis",
                i + 1,
                k[i + 1]
            )));
        }
        if !(vectorish(&k[0]) || k[0] == "none" || k[0] == "???") {
            return Err(err(format!(
                "line {line}: the first axis has kind '{}': it must hold the vector components",
                k[0]
            )));
        }
        time = dim == 4 && k[3] == "time";
    }
    let components = sizes[0];
    if !(2..=3).contains(&components) {
        return Err(err(format!("line {}: expected 2 or 3 components on the first axis, got {components}", s.line)));
    }
    let encoding = match get("encoding").map(|e| (e.line, e.value.as_str())) {
        Some((_, "raw")) => Encoding::Raw,
        Some((_, "gzip" | "gz")) => Encoding::Gzip,
        Some((_, "ascii" | "text" | "txt")) => Encoding::Ascii,
        Some((line, o)) => {
            return Err(err(format!(
                "line {line}: encoding '{}' is not supported (raw, gzip or ascii)",
                show(o.as_bytes())
            )));
        }
        None => return Err(err("no 'encoding:' field".into())),
    };
    let endian = match get("endian").map(|e| (e.line, e.value.as_str())) {
        Some((_, "little")) => Endian::Little,
        Some((_, "big")) => Endian::Big,
        Some((line, o)) => {
            return Err(err(format!("line {line}: endian '{}': little or big needed", show(o.as_bytes()))));
        }
        None if encoding == Encoding::Ascii => Endian::Little,
        None => return Err(err("no 'endian:' field (needed for raw and gzip data)".into())),
    };

    // Geometry of the domain axes (1.. of the array axes).
    let domain = &sizes[1..];
    let mut origin = [0.0; 3];
    let mut spacing = [1.0; 3];
    if let Some(sd) = get("spacedirections") {
        let dirs = vectors(&sd.value).ok_or_else(|| {
            err(format!(
                "line {}: space directions '{}': expected 'none' or '(a,b,...)' per axis",
                sd.line,
                show(sd.value.as_bytes())
            ))
        })?;
        if dirs.len() != dim {
            return Err(err(format!(
                "line {}: space directions has {} entries for dimension {dim}",
                sd.line,
                dirs.len()
            )));
        }
        if dirs[0].is_some() {
            return Err(err(format!("line {}: space directions of the component axis must be 'none'", sd.line)));
        }
        for (a, dir) in dirs[1..].iter().enumerate() {
            if time && a == 2 {
                continue;
            }
            let v = dir
                .as_ref()
                .ok_or_else(|| err(format!("line {}: space direction of axis {} is 'none'", sd.line, a + 1)))?;
            let axis_aligned = v.len() > a && v.iter().enumerate().all(|(j, x)| (j == a) != (*x == 0.0));
            if v.len() > 3 || !axis_aligned || v.iter().any(|x| !x.is_finite()) {
                return Err(err(format!(
                    "line {}: space directions are not axis-aligned (axis {} is {v:?}): only unrotated grids are supported",
                    sd.line,
                    a + 1
                )));
            }
            spacing[a] = v[a];
        }
        if let Some(so) = get("spaceorigin") {
            let o = vectors(&so.value)
                .and_then(|v| v.into_iter().next().flatten())
                .filter(|o| o.len() <= 3 && o.iter().all(|x| x.is_finite()));
            let o = o.ok_or_else(|| {
                err(format!("line {}: space origin '{}': expected '(x,y[,z])'", so.line, show(so.value.as_bytes())))
            })?;
            origin[..o.len()].copy_from_slice(&o);
        }
    } else {
        let list = |k: &str| -> Result<Option<(usize, Vec<f64>)>, FieldError> {
            let Some(f) = get(k) else { return Ok(None) };
            let v = per_axis(f)?
                .iter()
                .map(|w| if w.eq_ignore_ascii_case("nan") { Some(f64::NAN) } else { w.parse::<f64>().ok() })
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| {
                    err(format!("line {}: expected numbers (or nan), got '{}'", f.line, show(f.value.as_bytes())))
                })?;
            Ok(Some((f.line, v)))
        };
        let spacings = list("spacings")?;
        let mins = list("axismins")?;
        let maxs = list("axismaxs")?;
        let centers = match get("centers").or(get("centerings")) {
            Some(f) => Some(per_axis(f)?),
            None => None,
        };
        for (a, &n) in domain.iter().enumerate() {
            if time && a == 2 {
                continue;
            }
            let k = a + 1;
            let pick = |l: &Option<(usize, Vec<f64>)>| l.as_ref().map(|(_, v)| v[k]).filter(|v| v.is_finite());
            let cell = centers.as_ref().is_none_or(|c| c[k] != "node");
            let (s, min, max) = (pick(&spacings), pick(&mins), pick(&maxs));
            let cells = if cell { n as f64 } else { n.saturating_sub(1).max(1) as f64 };
            let s = match (s, min, max) {
                (Some(s), _, _) => s,
                (None, Some(lo), Some(hi)) => (hi - lo) / cells,
                _ => 1.0,
            };
            spacing[a] = s;
            origin[a] = match min {
                Some(lo) if cell => lo + 0.5 * s,
                Some(lo) => lo,
                None => 0.0,
            };
        }
    }
    let (nx, ny) = (domain[0], domain[1]);
    let (nz, nt) = match (dim, time) {
        (4, true) => (1, domain[2]),
        (4, false) => (domain[2], 1),
        _ => (1, 1),
    };

    // The data: attached after the blank line, or in `data file:`.
    let values = common::product(path, &sizes)?;
    let bytes = common::mul(path, values, scalar.size())?;
    let detached;
    let (data_buf, mut data_cur, label): (&[u8], Cursor, String) = match get("datafile") {
        Some(f) => {
            let name = f.value.as_str();
            if name.starts_with("LIST") || name.contains('%') || name.split_whitespace().count() > 1 {
                return Err(err(format!(
                    "line {}: multi-file data ('data file: {}') is not supported",
                    f.line,
                    show(name.as_bytes())
                )));
            }
            let file = Path::new(name);
            let full: PathBuf =
                if file.is_absolute() { file.to_path_buf() } else { path.parent().unwrap_or(Path::new("")).join(file) };
            detached = std::fs::read(&full)
                .map_err(|e| err(format!("line {}: data file '{}': cannot read: {e}", f.line, full.display())))?;
            (&detached, Cursor::new(&detached), format!(" in data file '{}'", full.display()))
        }
        None if ended => (&buf, Cursor { buf: &buf, pos: cur.pos, line: cur.line }, String::new()),
        None => return Err(err("no data: the header is not ended by a blank line and has no 'data file:'".into())),
    };
    if let Some(f) = get("lineskip") {
        let n = f.value.parse::<usize>().map_err(|_| {
            err(format!("line {}: line skip '{}': expected a whole number", f.line, show(f.value.as_bytes())))
        })?;
        for k in 0..n {
            if data_cur.line().is_none() {
                return Err(err(format!("line {}: line skip {n}: the data ends after {k} lines{label}", f.line)));
            }
        }
    }
    let byte_skip = match get("byteskip") {
        Some(f) => match f.value.parse::<i64>() {
            Ok(-1) if encoding == Encoding::Raw => {
                // The data is the last `bytes` bytes of the file.
                let start = data_buf.len().checked_sub(bytes).ok_or_else(|| {
                    err(format!("truncated: expected {bytes} bytes of data{label}, found {}", data_buf.len()))
                })?;
                data_cur.pos = start;
                0
            }
            Ok(v) if v >= 0 => usize::try_from(v).unwrap_or(usize::MAX),
            _ => {
                return Err(err(format!(
                    "line {}: byte skip '{}' is not supported here",
                    f.line,
                    show(f.value.as_bytes())
                )));
            }
        },
        None => 0,
    };
    let data = match encoding {
        Encoding::Raw => {
            let start = data_cur.pos.saturating_add(byte_skip);
            common::decode(common::take(path, data_buf, start, bytes, &label)?, scalar, endian)
        }
        Encoding::Gzip => {
            let z = data_buf.get(data_cur.pos..).unwrap_or_default();
            let want = bytes.checked_add(byte_skip).ok_or_else(|| err("byte skip overflows".into()))?;
            let raw = common::inflate(path, z, want, Packing::Gzip, &label)?;
            common::decode(&raw[byte_skip..], scalar, endian)
        }
        Encoding::Ascii => {
            data_cur.skip(byte_skip);
            ascii_values(path, &mut data_cur, values, &label)?
        }
    };
    let mut raw =
        RawGrid { dims: [nx, ny, nz, nt], bbox: uniform_bbox([nx, ny, nz], origin, spacing), components, data };
    common::orient(path, &mut raw)?;
    raw.check(path)?;
    Ok(raw)
}

/// Parses "none (1,0,0) (0, 2.5, 0)" into per-axis optional vectors.
fn vectors(text: &str) -> Option<Vec<Option<Vec<f64>>>> {
    let mut out = Vec::new();
    let mut rest = text.trim();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("none") {
            out.push(None);
            rest = r.trim_start();
        } else if let Some(r) = rest.strip_prefix('(') {
            let close = r.find(')')?;
            let v = r[..close].split(',').map(|x| x.trim().parse::<f64>().ok()).collect::<Option<Vec<_>>>()?;
            out.push(Some(v));
            rest = r[close + 1..].trim_start();
        } else {
            return None;
        }
    }
    Some(out)
}
