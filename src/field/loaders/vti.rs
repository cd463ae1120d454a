//! VTK XML ImageData files (`.vti`), after the "VTK File Formats" document
//! (XML part): `<ImageData WholeExtent Origin Spacing [Direction]>` with one
//! `<Piece>`, and a `<DataArray type="Float32|Float64">` of 2 or 3 components
//! in `<PointData>` (the array named by its `Vectors` attribute, else the
//! first one with 2 or 3 components; `<CellData>` only when PointData has
//! none, as samples at the cell centres). All three encodings are read:
//! `ascii`, inline `binary` (base64, with its UInt32/UInt64 byte-count
//! header, whether header and data were encoded together or apart), and
//! `appended` (raw or base64), in either byte order, uncompressed or with
//! `vtkZLibDataCompressor` blocks. The XML is parsed with `roxmltree` (a small,
//! maintained, safe DOM parser; we need random access to a few elements, not
//! streaming) after cutting out the raw appended block, which is not XML;
//! base64 is the `base64` crate's, zlib is `flate2`'s.

use std::borrow::Cow;
use std::path::Path;

use base64::Engine as _;
use roxmltree::Node;

use super::common::{self, Cursor, Endian, Packing, Scalar, ascii_values, show};
use super::uniform_bbox;
use crate::field::{FieldError, RawGrid};

/// The `<AppendedData>` block, cut out of the XML.
struct Appended<'a> {
    bytes: &'a [u8],
}

/// File-wide settings from `<VTKFile>`.
struct Settings {
    endian: Endian,
    header: usize,
    compressed: bool,
}

pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    let buf = common::read_file(path)?;
    let err = |m: String| FieldError::file(path, m);
    if find(&buf, b"<VTKFile").is_none() {
        return Err(err("not a VTK XML file (no <VTKFile> element)".into()));
    }
    let (xml, appended) = split_appended(path, &buf)?;
    let text = std::str::from_utf8(&xml)
        .map_err(|e| err(format!("not a VTK XML file: not UTF-8 text at byte {}", e.valid_up_to())))?;
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("XML: {e}")))?;
    let line = |n: Node| doc.text_pos_at(n.range().start).row;
    let root = doc.root_element();
    if !root.has_tag_name("VTKFile") {
        return Err(err(format!("root element is <{}>, expected <VTKFile>", root.tag_name().name())));
    }
    match root.attribute("type") {
        Some("ImageData") => {}
        Some(t) => return Err(err(format!("VTKFile type '{t}' is not supported (ImageData needed)"))),
        None => return Err(err("<VTKFile> has no type attribute (ImageData needed)".into())),
    }
    let endian = match root.attribute("byte_order").unwrap_or("LittleEndian") {
        "LittleEndian" => Endian::Little,
        "BigEndian" => Endian::Big,
        o => return Err(err(format!("byte_order '{o}': LittleEndian or BigEndian needed"))),
    };
    let header = match root.attribute("header_type").unwrap_or("UInt32") {
        "UInt32" => 4,
        "UInt64" => 8,
        o => return Err(err(format!("header_type '{o}': UInt32 or UInt64 needed"))),
    };
    let compressed = match root.attribute("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(o) => return Err(err(format!("compressor '{o}' is not supported (only vtkZLibDataCompressor)"))),
    };
    let settings = Settings { endian, header, compressed };
    let image =
        root.children().find(|n| n.has_tag_name("ImageData")).ok_or_else(|| err("no <ImageData> element".into()))?;
    let at = line(image);
    let attr = |name: &str, len: usize| -> Result<Option<Vec<f64>>, FieldError> {
        let Some(v) = image.attribute(name) else { return Ok(None) };
        match common::numbers(v) {
            Some(x) if x.len() == len && x.iter().all(|x| x.is_finite()) => Ok(Some(x)),
            _ => Err(err(format!(
                "line {at}: ImageData {name}=\"{}\": expected {len} finite numbers",
                show(v.as_bytes())
            ))),
        }
    };
    let extent = attr("WholeExtent", 6)?.ok_or_else(|| err(format!("line {at}: ImageData has no WholeExtent")))?;
    let origin = attr("Origin", 3)?.unwrap_or(vec![0.0; 3]);
    let mut spacing = attr("Spacing", 3)?.unwrap_or(vec![1.0; 3]);
    if let Some(d) = attr("Direction", 9)? {
        // Axis flips are fine (orient() reorders the nodes); rotations are not.
        for (a, s) in spacing.iter_mut().enumerate() {
            for b in 0..3 {
                let v = d[b * 3 + a];
                if (a == b && v.abs() != 1.0) || (a != b && v != 0.0) {
                    return Err(err(format!(
                        "line {at}: ImageData Direction is not axis-aligned (rotated images are not supported)"
                    )));
                }
            }
            *s *= d[a * 4];
        }
    }
    let mut dims = [0usize; 3];
    for a in 0..3 {
        let (lo, hi) = (extent[2 * a], extent[2 * a + 1]);
        if lo.fract() != 0.0 || hi.fract() != 0.0 || hi < lo || hi - lo >= usize::MAX as f64 / 2.0 {
            return Err(err(format!("line {at}: WholeExtent {extent:?} is not a valid index range")));
        }
        dims[a] = (hi - lo) as usize + 1;
    }
    let pieces: Vec<Node> = image.children().filter(|n| n.has_tag_name("Piece")).collect();
    let piece = match pieces.as_slice() {
        [p] => *p,
        [] => return Err(err(format!("line {at}: ImageData has no <Piece>"))),
        _ => {
            return Err(err(format!(
                "line {at}: ImageData has {} pieces (only single-piece files are supported)",
                pieces.len()
            )));
        }
    };
    if let Some(e) = piece.attribute("Extent")
        && common::numbers(e).as_deref() != Some(&extent[..])
    {
        return Err(err(format!(
            "line {}: Piece Extent \"{}\" differs from WholeExtent (partial pieces are not supported)",
            line(piece),
            show(e.as_bytes())
        )));
    }
    let section = |name: &str| piece.children().find(|n| n.has_tag_name(name));
    let mut chosen = None;
    for (name, cell) in [("PointData", false), ("CellData", true)] {
        let Some(sec) = section(name) else { continue };
        if let Some(array) = pick(path, sec, name, line(sec))? {
            chosen = Some((array, cell));
            break;
        }
    }
    let (array, cell) = chosen
        .ok_or_else(|| err("no vector data: no DataArray of 2 or 3 components in PointData or CellData".into()))?;
    let mut nodes = dims;
    let mut first: Vec<f64> = (0..3).map(|a| origin[a] + spacing[a] * extent[2 * a]).collect();
    if cell {
        for a in 0..3 {
            if dims[a] > 1 {
                nodes[a] = dims[a] - 1;
                first[a] += 0.5 * spacing[a];
            }
        }
    }
    let count = common::product(path, &nodes)?;
    let name = array.attribute("Name").unwrap_or("");
    let label = format!("line {}: DataArray '{name}'", line(array));
    let components = components(path, array, &label)?;
    let scalar = match array.attribute("type") {
        Some("Float32") => Scalar::F32,
        Some("Float64") => Scalar::F64,
        t => {
            return Err(err(format!("{label} has type '{}': Float32 or Float64 needed", t.unwrap_or("(none)"))));
        }
    };
    let values = common::mul(path, count, components)?;
    let bytes = common::mul(path, values, scalar.size())?;
    let what = format!(" for DataArray '{name}'");
    let data = match array.attribute("format") {
        Some("ascii") => {
            let text = array.text().unwrap_or("");
            let start = array.first_child().map_or(line(array), line);
            let mut cur = Cursor { buf: text.as_bytes(), pos: 0, line: start as usize };
            let v = ascii_values(path, &mut cur, values, &what)?;
            if let Some((l, _)) = cur.token() {
                return Err(err(format!("line {l}: DataArray '{name}' has more than the {values} values expected")));
            }
            v
        }
        Some("binary") => {
            let packed = base64_concat(array.text().unwrap_or("").as_bytes())
                .map_err(|e| err(format!("{label}: invalid base64: {e}")))?;
            let raw = unpack(path, &packed, bytes, &settings, &what)?;
            common::decode(&raw, scalar, settings.endian)
        }
        Some("appended") => {
            let app =
                appended.as_ref().ok_or_else(|| err(format!("{label} is appended, but there is no <AppendedData>")))?;
            let offset = offset_of(array).ok_or_else(|| err(format!("{label} is appended but has no valid offset")))?;
            let block = appended_node(&doc).ok_or_else(|| err("<AppendedData> is missing".into()))?;
            let raw = match block.attribute("encoding").unwrap_or("raw") {
                "raw" => {
                    let from = app.bytes.get(offset..).ok_or_else(|| {
                        err(format!(
                            "truncated: {label} starts at offset {offset}, past the {} appended bytes",
                            app.bytes.len()
                        ))
                    })?;
                    unpack(path, from, bytes, &settings, &what)?.into_owned()
                }
                "base64" => {
                    // This array's text runs to the next array's offset.
                    let end = doc
                        .descendants()
                        .filter(|n| n.has_tag_name("DataArray") && n.attribute("format") == Some("appended"))
                        .filter_map(offset_of)
                        .filter(|&o| o > offset)
                        .min()
                        .unwrap_or(app.bytes.len())
                        .min(app.bytes.len());
                    let text = app.bytes.get(offset..end).ok_or_else(|| {
                        err(format!(
                            "truncated: {label} starts at offset {offset}, past the {} appended bytes",
                            app.bytes.len()
                        ))
                    })?;
                    let packed = base64_concat(text).map_err(|e| err(format!("{label}: invalid base64: {e}")))?;
                    unpack(path, &packed, bytes, &settings, &what)?.into_owned()
                }
                o => return Err(err(format!("AppendedData encoding '{o}': raw or base64 needed"))),
            };
            common::decode(&raw, scalar, settings.endian)
        }
        f => {
            return Err(err(format!(
                "{label} has format '{}': ascii, binary or appended needed",
                f.unwrap_or("(none)")
            )));
        }
    };
    let spacing3 = [spacing[0], spacing[1], spacing[2]];
    let mut raw = RawGrid {
        dims: [nodes[0], nodes[1], nodes[2], 1],
        bbox: uniform_bbox(nodes, [first[0], first[1], first[2]], spacing3),
        components,
        data,
    };
    common::orient(path, &mut raw)?;
    raw.check(path)?;
    Ok(raw)
}

/// The vector array of a PointData / CellData section, if it has one.
fn pick<'a, 'i>(path: &Path, sec: Node<'a, 'i>, name: &str, at: u32) -> Result<Option<Node<'a, 'i>>, FieldError> {
    let arrays = || sec.children().filter(|n| n.has_tag_name("DataArray"));
    if let Some(v) = sec.attribute("Vectors") {
        return match arrays().find(|a| a.attribute("Name") == Some(v)) {
            Some(a) => Ok(Some(a)),
            None => Err(FieldError::file(path, format!("line {at}: {name} Vectors=\"{v}\" names no DataArray"))),
        };
    }
    Ok(arrays().find(|a| matches!(a.attribute("NumberOfComponents").map(str::trim), Some("2" | "3"))))
}

fn components(path: &Path, array: Node, label: &str) -> Result<usize, FieldError> {
    let c = array.attribute("NumberOfComponents").unwrap_or("1");
    match c.trim().parse::<usize>() {
        Ok(n @ 2..=3) => Ok(n),
        _ => Err(FieldError::file(path, format!("{label}: expected 2 or 3 components, got {}", show(c.as_bytes())))),
    }
}

fn offset_of(n: Node) -> Option<usize> {
    n.attribute("offset")?.trim().parse().ok()
}

fn appended_node<'a, 'i>(doc: &'a roxmltree::Document<'i>) -> Option<Node<'a, 'i>> {
    doc.descendants().find(|n| n.has_tag_name("AppendedData"))
}

/// Splits the file into its XML (with the appended block's content removed)
/// and the bytes after the appended block's `_` marker.
fn split_appended<'a>(path: &Path, buf: &'a [u8]) -> Result<(Cow<'a, [u8]>, Option<Appended<'a>>), FieldError> {
    let err = |m: &str| FieldError::file(path, m.to_string());
    let Some(open) = find(buf, b"<AppendedData") else {
        return Ok((Cow::Borrowed(buf), None));
    };
    let tag_end = buf[open..]
        .iter()
        .position(|&b| b == b'>')
        .map(|i| open + i)
        .ok_or_else(|| err("<AppendedData> tag is not closed"))?;
    let mut mark = tag_end + 1;
    while buf.get(mark).is_some_and(u8::is_ascii_whitespace) {
        mark += 1;
    }
    if buf.get(mark) != Some(&b'_') {
        return Err(err("<AppendedData> content does not start with the '_' marker"));
    }
    let close = rfind(buf, b"</AppendedData>")
        .filter(|&c| c > mark)
        .ok_or_else(|| err("truncated: the <AppendedData> block is not closed"))?;
    let mut xml = buf[..=tag_end].to_vec();
    xml.extend_from_slice(&buf[close..]);
    Ok((Cow::Owned(xml), Some(Appended { bytes: &buf[mark + 1..close] })))
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn rfind(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).rposition(|w| w == needle)
}

/// Decodes base64 that may be several padded pieces in a row (VTK encodes
/// the byte-count header and the data separately), ignoring whitespace.
fn base64_concat(text: &[u8]) -> Result<Vec<u8>, String> {
    let clean: Vec<u8> = text.iter().copied().filter(|b| !b.is_ascii_whitespace()).collect();
    let engine = base64::engine::general_purpose::STANDARD;
    let mut out = Vec::with_capacity(clean.len() / 4 * 3 + 3);
    let mut start = 0;
    let mut i = 0;
    while i < clean.len() {
        if clean[i] == b'=' {
            while clean.get(i) == Some(&b'=') {
                i += 1;
            }
            engine.decode_vec(&clean[start..i], &mut out).map_err(|e| e.to_string())?;
            start = i;
        } else {
            i += 1;
        }
    }
    if start < clean.len() {
        engine.decode_vec(&clean[start..], &mut out).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Reads an unsigned header integer of `size` bytes at `at`.
fn uint(bytes: &[u8], at: usize, size: usize, endian: Endian) -> Option<usize> {
    let b = bytes.get(at..at.checked_add(size)?)?;
    let mut v: u64 = 0;
    for k in 0..size {
        let byte = match endian {
            Endian::Little => b[size - 1 - k],
            Endian::Big => b[k],
        };
        v = (v << 8) | byte as u64;
    }
    usize::try_from(v).ok()
}

/// The `want` data bytes of an array from its binary form: byte-count header
/// and data, or a zlib block header and compressed blocks.
fn unpack<'a>(
    path: &Path,
    bytes: &'a [u8],
    want: usize,
    s: &Settings,
    what: &str,
) -> Result<Cow<'a, [u8]>, FieldError> {
    let err = |m: String| FieldError::file(path, m);
    let hs = s.header;
    let short = || err(format!("truncated: the {hs}-byte block header{what} is cut short"));
    if !s.compressed {
        let n = uint(bytes, 0, hs, s.endian).ok_or_else(short)?;
        if n != want {
            return Err(err(format!("header says {n} bytes of data{what}, the grid needs {want}")));
        }
        return Ok(Cow::Borrowed(common::take(path, bytes, hs, want, what)?));
    }
    let blocks = uint(bytes, 0, hs, s.endian).ok_or_else(short)?;
    let head = common::mul(path, blocks.saturating_add(3), hs)?;
    if head > bytes.len() {
        return Err(err(format!(
            "truncated: the header of {blocks} compressed blocks{what} needs {head} bytes, found {}",
            bytes.len()
        )));
    }
    let size = uint(bytes, hs, hs, s.endian).ok_or_else(short)?;
    let last = uint(bytes, 2 * hs, hs, s.endian).ok_or_else(short)?;
    let total = match blocks {
        0 => 0,
        b => (b - 1)
            .checked_mul(size)
            .and_then(|t| t.checked_add(if last == 0 { size } else { last }))
            .unwrap_or(usize::MAX),
    };
    if total != want {
        return Err(err(format!("compressed blocks hold {total} bytes of data{what}, the grid needs {want}")));
    }
    let mut out = Vec::with_capacity(want.min(bytes.len().saturating_mul(1032)));
    let mut at = head;
    for b in 0..blocks {
        let c = uint(bytes, (3 + b) * hs, hs, s.endian).ok_or_else(short)?;
        let block = common::take(path, bytes, at, c, &format!(" in compressed block {b}{what}"))?;
        let n = if b + 1 == blocks && last != 0 { last } else { size };
        out.extend(common::inflate(path, block, n, Packing::Zlib, what)?);
        at += c;
    }
    Ok(Cow::Owned(out))
}
