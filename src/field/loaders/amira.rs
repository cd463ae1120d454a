//! AmiraMesh files (`.am`) as published in the flow-data archives of Günther
//! et al.: a text header (`# AmiraMesh BINARY-LITTLE-ENDIAN 2.1`, or
//! `# AmiraMesh 3D BINARY 2.0` = big-endian, or `ASCII`), `define Lattice X Y
//! [T|Z]`, a `Parameters { ... }` block with `BoundingBox x0 x1 y0 y1 z0 z1`
//! (spanning the node positions) and `CoordType "uniform"`, field
//! declarations such as `Lattice { float[2] Data } @1` (or `= @1`), then the data
//! section: `@1` on its own line, followed by the samples, x fastest,
//! components interleaved (binary, or ASCII numbers; `@1(HxZip,n)` zlib blocks
//! too). With three lattice sizes, `float[2]` data has time as its third axis
//! (the archives' 2D unsteady flows: `nt` = the third size, the third
//! BoundingBox pair is then the time range and is not kept), while `float[3]`
//! data has z. The vector field is the first Lattice field of float or
//! double with 2 or 3 components; other data blocks are stepped over.
//! Hand-written: there is no maintained Rust crate for AmiraMesh, and its
//! header is small.

use std::path::Path;

use super::common::{self, Cursor, Endian, Packing, Scalar, ascii_values, show};
use crate::field::{FieldError, RawGrid};

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    Ascii,
    Binary(Endian),
}

/// A header token: a word, `{`, `}`, or a quoted string.
struct Tok {
    line: usize,
    text: String,
    quoted: bool,
}

/// A declared data block, e.g. `Lattice { float[2] Data } @1(HxZip,123)`.
struct Field {
    line: usize,
    location: String,
    ty: String,
    components: usize,
    name: String,
    id: usize,
    /// Compressed length of an HxZip block.
    zip: Option<usize>,
}

pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    let buf = common::read_file(path)?;
    let err = |m: String| FieldError::file(path, m);
    let mut cur = Cursor::new(&buf);
    let first = cur.line().unwrap_or_default();
    let w = common::words(first);
    let magic = w.len() >= 2 && w[0] == "#" && (w[1] == "AmiraMesh" || w[1] == "AvizoMesh");
    if !magic {
        return Err(err(format!("line 1: not an AmiraMesh file (expected '# AmiraMesh ...', got '{}')", show(first))));
    }
    let mode = if w.iter().any(|t| t.eq_ignore_ascii_case("BINARY-LITTLE-ENDIAN")) {
        Mode::Binary(Endian::Little)
    } else if w.iter().any(|t| t.eq_ignore_ascii_case("BINARY")) {
        Mode::Binary(Endian::Big)
    } else if w.iter().any(|t| t.eq_ignore_ascii_case("ASCII")) {
        Mode::Ascii
    } else {
        return Err(err(format!("line 1: expected BINARY-LITTLE-ENDIAN, BINARY or ASCII in '{}'", show(first))));
    };
    // The header runs to "# Data section follows" or the first "@N" line.
    let header_start = cur.pos;
    let header_line = cur.line;
    let header_end;
    loop {
        let at = cur.pos;
        let Some(l) = cur.line() else {
            return Err(err(format!("line {}: file ends before the data section (no '@1' line)", cur.line)));
        };
        let t = l.trim_ascii();
        if t.starts_with(b"# Data section follows") {
            header_end = at;
            break;
        }
        if t.first() == Some(&b'@') && t.get(1).is_some_and(u8::is_ascii_digit) {
            header_end = at;
            cur.pos = at;
            cur.line -= 1;
            break;
        }
    }
    let toks = tokenize(&buf[header_start..header_end], header_line);
    let header = parse_header(path, &toks)?;
    let Some(lattice) = header.lattice.clone() else {
        return Err(err("no 'define Lattice' line (only uniform lattices are supported)".into()));
    };
    if !(2..=3).contains(&lattice.len()) {
        return Err(err(format!("define Lattice has {} sizes: 2 or 3 needed", lattice.len())));
    }
    let field = header
        .fields
        .iter()
        .find(|f| f.location == "Lattice" && (2..=3).contains(&f.components) && scalar(&f.ty).is_some())
        .ok_or_else(|| err("no Lattice field of float[2], float[3], double[2] or double[3] data".into()))?;
    let (sx, sy, s3) = (lattice[0], lattice[1], lattice.get(2).copied().unwrap_or(1));
    let dims = if field.components == 2 { [sx, sy, 1, s3] } else { [sx, sy, s3, 1] };
    let b = header.bbox.ok_or_else(|| err("Parameters has no BoundingBox".into()))?;
    let (z0, z1) = match (lattice.len(), field.components, dims[2]) {
        (3, 2, _) => (0.0, 0.0), // the third pair is the time range
        (_, _, 1) => (b[4], b[4]),
        _ => (b[4], b[5]),
    };
    let bbox = [b[0], b[2], z0, b[1], b[3], z1];

    // Walk the data section block by block up to ours.
    let mut data = None;
    while data.is_none() {
        let Some((n, l)) = cur.content_line() else {
            return Err(err(format!("file ends before data block @{}", field.id)));
        };
        let t = l.trim_ascii();
        if t.starts_with(b"# Data section follows") {
            continue;
        }
        let id = t
            .strip_prefix(b"@")
            .and_then(|d| std::str::from_utf8(d).ok())
            .and_then(|d| d.parse::<usize>().ok())
            .ok_or_else(|| err(format!("line {n}: expected a data block marker like '@1', got '{}'", show(t))))?;
        let f = header
            .fields
            .iter()
            .find(|f| f.id == id)
            .ok_or_else(|| err(format!("line {n}: data block @{id} is not declared in the header")))?;
        let nodes = location_size(path, &header, f)?;
        let values = common::mul(path, nodes, f.components)?;
        let what = format!(" (@{id}, {} {})", f.location, f.name);
        let ours = f.id == field.id;
        if let Some(zlen) = f.zip {
            let block = common::take(path, &buf, cur.pos, zlen, &what)?;
            if ours {
                let sc = scalar(&f.ty).unwrap_or(Scalar::F32);
                let want = common::mul(path, values, sc.size())?;
                let raw = common::inflate(path, block, want, Packing::Zlib, &what)?;
                data = Some(common::decode(&raw, sc, endian(mode)));
            }
            cur.skip(zlen);
            continue;
        }
        match mode {
            Mode::Binary(e) => {
                let size = type_size(&f.ty).ok_or_else(|| {
                    err(format!("line {}: cannot step over data of type '{}'{what}", f.line, show(f.ty.as_bytes())))
                })?;
                let want = common::mul(path, values, size)?;
                let bytes = common::take(path, &buf, cur.pos, want, &what)?;
                if ours {
                    data = Some(common::decode(bytes, scalar(&f.ty).unwrap_or(Scalar::F32), e));
                }
                cur.skip(want);
            }
            Mode::Ascii => {
                let v = ascii_values(path, &mut cur, values, &what)?;
                if ours {
                    data = Some(v);
                }
                cur.finish_line();
            }
        }
    }
    let mut raw = RawGrid { dims, bbox, components: field.components, data: data.unwrap_or_default() };
    common::orient(path, &mut raw)?;
    raw.check(path)?;
    Ok(raw)
}

fn endian(mode: Mode) -> Endian {
    match mode {
        Mode::Binary(e) => e,
        Mode::Ascii => Endian::Little,
    }
}

struct Header {
    lattice: Option<Vec<usize>>,
    defines: Vec<(String, Vec<usize>)>,
    bbox: Option<[f64; 6]>,
    fields: Vec<Field>,
}

/// Nodes of a block's location (`define NAME sizes`).
fn location_size(path: &Path, h: &Header, f: &Field) -> Result<usize, FieldError> {
    let dims = h.defines.iter().find(|(n, _)| *n == f.location).map(|(_, d)| d).ok_or_else(|| {
        FieldError::file(
            path,
            format!("line {}: location '{}' has no define line", f.line, show(f.location.as_bytes())),
        )
    })?;
    common::product(path, dims)
}

fn scalar(ty: &str) -> Option<Scalar> {
    match ty {
        "float" => Some(Scalar::F32),
        "double" => Some(Scalar::F64),
        _ => None,
    }
}

fn type_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "byte" | "ubyte" | "char" => 1,
        "short" | "ushort" => 2,
        "int" | "uint" | "float" => 4,
        "double" | "int64" | "uint64" | "long" => 8,
        _ => return None,
    })
}

/// Splits header text into words, braces and quoted strings, dropping `#`
/// comments (outside quotes) and commas.
fn tokenize(text: &[u8], first_line: usize) -> Vec<Tok> {
    let text = String::from_utf8_lossy(text);
    let mut toks = Vec::new();
    let mut line = first_line;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\n' => line += 1,
            c if c.is_whitespace() || c == ',' => {}
            '#' => {
                while chars.peek().is_some_and(|&c| c != '\n') {
                    chars.next();
                }
            }
            '{' | '}' => toks.push(Tok { line, text: c.to_string(), quoted: false }),
            '"' => {
                let mut s = String::new();
                for c in chars.by_ref() {
                    if c == '"' {
                        break;
                    }
                    if c == '\n' {
                        line += 1;
                    }
                    s.push(c);
                }
                toks.push(Tok { line, text: s, quoted: true });
            }
            c => {
                // Commas separate words, except inside "@1(HxZip,1234)".
                let mut s = c.to_string();
                let mut parens = usize::from(c == '(');
                while let Some(&d) = chars.peek() {
                    if d.is_whitespace() || matches!(d, '{' | '}' | '"') || (d == ',' && parens == 0) {
                        break;
                    }
                    match d {
                        '(' => parens += 1,
                        ')' => parens = parens.saturating_sub(1),
                        _ => {}
                    }
                    s.push(d);
                    chars.next();
                }
                toks.push(Tok { line, text: s, quoted: false });
            }
        }
    }
    toks
}

fn parse_header(path: &Path, toks: &[Tok]) -> Result<Header, FieldError> {
    let err = |line: usize, m: String| FieldError::file(path, format!("line {line}: {m}"));
    let mut h = Header { lattice: None, defines: Vec::new(), bbox: None, fields: Vec::new() };
    let mut coord_type: Option<(usize, String)> = None;
    let mut i = 0;
    while i < toks.len() {
        let t = &toks[i];
        if t.quoted {
            i += 1;
            continue;
        }
        match t.text.as_str() {
            "define" => {
                let name = toks
                    .get(i + 1)
                    .filter(|n| n.line == t.line)
                    .ok_or_else(|| err(t.line, "define without a name".into()))?;
                let mut sizes = Vec::new();
                let mut j = i + 2;
                while let Some(s) = toks.get(j).filter(|s| s.line == t.line) {
                    let v = s.text.parse::<usize>().map_err(|_| {
                        err(t.line, format!("define {}: expected a size, got '{}'", name.text, show(s.text.as_bytes())))
                    })?;
                    sizes.push(v);
                    j += 1;
                }
                if sizes.is_empty() || sizes.contains(&0) {
                    return Err(err(t.line, format!("define {} needs sizes of at least 1", name.text)));
                }
                if name.text == "Lattice" {
                    h.lattice = Some(sizes.clone());
                }
                h.defines.push((name.text.clone(), sizes));
                i = j;
            }
            "Parameters" if toks.get(i + 1).is_some_and(|b| b.text == "{" && !b.quoted) => {
                let mut depth = 0usize;
                let mut j = i + 1;
                loop {
                    let Some(p) = toks.get(j) else {
                        return Err(err(t.line, "Parameters block is not closed".into()));
                    };
                    match (p.text.as_str(), p.quoted) {
                        ("{", false) => depth += 1,
                        ("}", false) => {
                            depth -= 1;
                            if depth == 0 {
                                break;
                            }
                        }
                        ("BoundingBox", false) if depth == 1 => {
                            let mut b = [0.0; 6];
                            for (k, v) in b.iter_mut().enumerate() {
                                let s = toks
                                    .get(j + 1 + k)
                                    .ok_or_else(|| err(p.line, "BoundingBox is cut short".into()))?;
                                *v = s.text.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                                    err(
                                        s.line,
                                        format!(
                                            "BoundingBox: expected 6 finite numbers, got '{}'",
                                            show(s.text.as_bytes())
                                        ),
                                    )
                                })?;
                            }
                            h.bbox = Some(b);
                            j += 6;
                        }
                        ("CoordType", false) if depth == 1 => {
                            if let Some(s) = toks.get(j + 1) {
                                coord_type = Some((s.line, s.text.clone()));
                                j += 1;
                            }
                        }
                        _ => {}
                    }
                    j += 1;
                }
                i = j + 1;
            }
            _ if toks.get(i + 1).is_some_and(|b| b.text == "{" && !b.quoted) => {
                // LOCATION { TYPE[N] NAME } @ID[(COMPRESSION,LEN)]
                let body: Vec<&Tok> = toks[i + 2..].iter().take_while(|x| x.text != "}").collect();
                let close = i + 2 + body.len();
                // Some writers (DREAM3D) put "=" before the marker.
                let at = if toks.get(close + 1).is_some_and(|m| m.text == "=") { close + 2 } else { close + 1 };
                let marker = toks.get(at).filter(|m| m.text.starts_with('@'));
                let (Some(marker), true) = (marker, toks.get(close).is_some()) else {
                    return Err(err(t.line, format!("expected '{} {{ type name }} @N'", show(t.text.as_bytes()))));
                };
                let decl: String = body.iter().map(|x| x.text.as_str()).collect::<Vec<_>>().join(" ");
                let decl = decl.replace(" [", "[");
                let parts: Vec<&str> = decl.split_whitespace().collect();
                let [ty, name] = parts[..] else {
                    return Err(err(
                        t.line,
                        format!("expected '{} {{ type name }}', got '{{ {} }}'", t.text, show(decl.as_bytes())),
                    ));
                };
                let (base, components) = match ty.split_once('[') {
                    Some((b, n)) => {
                        let n = n
                            .strip_suffix(']')
                            .and_then(|n| n.parse::<usize>().ok())
                            .ok_or_else(|| err(t.line, format!("bad type '{}'", show(ty.as_bytes()))))?;
                        (b, n)
                    }
                    None => (ty, 1),
                };
                let (id, zip) = parse_marker(&marker.text)
                    .ok_or_else(|| err(marker.line, format!("bad data marker '{}'", show(marker.text.as_bytes()))))?;
                if let Some(Err(method)) = &zip {
                    return Err(err(marker.line, format!("{method} compression is not supported (raw or HxZip)")));
                }
                h.fields.push(Field {
                    line: t.line,
                    location: t.text.clone(),
                    ty: base.to_string(),
                    components,
                    name: name.to_string(),
                    id,
                    zip: zip.and_then(Result::ok),
                });
                i = at + 1;
            }
            _ => i += 1,
        }
    }
    if let Some((line, ct)) = coord_type
        && ct != "uniform"
    {
        return Err(err(line, format!("CoordType \"{}\" is not supported (uniform needed)", show(ct.as_bytes()))));
    }
    Ok(h)
}

/// `@1` or `@1(HxZip,1234)`: the block id and, if compressed, the zip length
/// (or the name of an unsupported method).
#[allow(clippy::type_complexity)]
fn parse_marker(m: &str) -> Option<(usize, Option<Result<usize, String>>)> {
    let m = m.strip_prefix('@')?;
    let Some((id, rest)) = m.split_once('(') else {
        return Some((m.parse().ok()?, None));
    };
    let id = id.parse().ok()?;
    let rest = rest.strip_suffix(')')?;
    let (method, len) = rest.split_once(',').unwrap_or((rest, ""));
    if method != "HxZip" {
        return Some((id, Some(Err(method.to_string()))));
    }
    Some((id, Some(Ok(len.trim().parse().ok()?))))
}
