//! VTK XML files, after the "VTK File Formats" document (XML part): what
//! every dataset type shares (the `<VTKFile>` settings, `<DataArray>`s in
//! all three encodings, the choice of the vector array) and the readers of
//! the mesh types: `RectilinearGrid` (`.vtr`), `StructuredGrid` (`.vts`),
//! `UnstructuredGrid` (`.vtu`), `PolyData` (`.vtp`) and the multiblock index
//! `vtkMultiBlockDataSet` (`.vtm`, as OpenFOAM's foamToVTK and ParaView
//! write it). `ImageData` (`.vti`) is in vti.rs.
//!
//! Encodings: `ascii`, inline `binary` (base64, with its UInt32/UInt64
//! byte-count header, whether header and data were encoded together or
//! apart), and `appended` (raw or base64), in either byte order,
//! uncompressed or with `vtkZLibDataCompressor` blocks; any numeric type.
//! The XML is parsed with `roxmltree` (a small, maintained, safe DOM parser;
//! we need random access to a few elements, not streaming) after cutting out
//! the raw appended block, which is not XML; base64 is the `base64` crate's,
//! zlib is `flate2`'s. Hand-written rather than taken from `vtkio`, whose
//! last stable release is from 2021 and which has an open report of failing
//! on files meshio writes; the readers here are tested on files written by
//! meshio and by VTK's own writers (tests/data/mesh/).
//!
//! Meshes: several `<Piece>`s are joined; cell data is averaged to the
//! points (see [`RawMesh::cell_to_point`]); point data is preferred when
//! both have the chosen array. Structured pieces become quads; a single
//! rectilinear piece stays a rectilinear grid (exact, and faster to sample).

use std::borrow::Cow;
use std::path::Path;

use base64::Engine as _;
use roxmltree::Node;

use super::cells::{self, Cells};
use super::common::{self, Cursor, Endian, Packing, ascii_values_f64, show};
use super::{Loaded, Options};
use crate::field::{FieldError, RawGrid, RawMesh, SliceAxis, grid::RawRect};

/// File-wide settings from `<VTKFile>`.
pub(super) struct Settings {
    endian: Endian,
    header: usize,
    compressed: bool,
}

/// A parsed VTK XML file.
pub(super) struct Xml<'a, 'i> {
    pub path: &'a Path,
    pub doc: &'a roxmltree::Document<'i>,
    settings: Settings,
    appended: Option<&'a [u8]>,
}

/// Numeric types of `<DataArray type=...>`: size and whether float.
fn scalar_type(t: &str) -> Option<(usize, u8)> {
    Some(match t {
        "Int8" => (1, b'i'),
        "UInt8" => (1, b'u'),
        "Int16" => (2, b'i'),
        "UInt16" => (2, b'u'),
        "Int32" => (4, b'i'),
        "UInt32" => (4, b'u'),
        "Int64" => (8, b'i'),
        "UInt64" => (8, b'u'),
        "Float32" => (4, b'f'),
        "Float64" => (8, b'f'),
        _ => return None,
    })
}

/// Decodes packed numbers of `size` bytes and kind (`i`, `u`, `f`) to f64.
fn decode_any(bytes: &[u8], size: usize, kind: u8, endian: Endian) -> Vec<f64> {
    bytes
        .chunks_exact(size)
        .map(|c| {
            let mut b = [0u8; 8];
            match endian {
                Endian::Little => b[..size].copy_from_slice(c),
                Endian::Big => {
                    for (k, &x) in c.iter().rev().enumerate() {
                        b[k] = x;
                    }
                }
            }
            let raw = u64::from_le_bytes(b);
            match (kind, size) {
                (b'f', 4) => f32::from_bits(raw as u32) as f64,
                (b'f', _) => f64::from_bits(raw),
                (b'u', _) => raw as f64,
                (_, s) => {
                    let shift = 64 - 8 * s as u32;
                    (((raw << shift) as i64) >> shift) as f64
                }
            }
        })
        .collect()
}

/// Reads `path` and runs `f` on its parsed XML.
pub(super) fn with_doc<T>(path: &Path, f: impl FnOnce(&Xml) -> Result<T, FieldError>) -> Result<T, FieldError> {
    let buf = common::read_file(path)?;
    let err = |m: String| FieldError::file(path, m);
    if find(&buf, b"<VTKFile").is_none() {
        return Err(err("not a VTK XML file (no <VTKFile> element)".into()));
    }
    let (xml, appended) = split_appended(path, &buf)?;
    let text = std::str::from_utf8(&xml)
        .map_err(|e| err(format!("not a VTK XML file: not UTF-8 text at byte {}", e.valid_up_to())))?;
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("XML: {e}")))?;
    let root = doc.root_element();
    if !root.has_tag_name("VTKFile") {
        return Err(err(format!("root element is <{}>, expected <VTKFile>", root.tag_name().name())));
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
    let x = Xml { path, doc: &doc, settings: Settings { endian, header, compressed }, appended };
    f(&x)
}

impl<'a, 'i> Xml<'a, 'i> {
    pub fn err(&self, m: String) -> FieldError {
        FieldError::file(self.path, m)
    }

    pub fn line(&self, n: Node) -> u32 {
        self.doc.text_pos_at(n.range().start).row
    }

    pub fn root(&self) -> Node<'a, 'i> {
        self.doc.root_element()
    }

    /// The dataset type (`<VTKFile type=...>`).
    pub fn kind(&self) -> Result<&'a str, FieldError> {
        self.root().attribute("type").ok_or_else(|| self.err("<VTKFile> has no type attribute".into()))
    }

    /// The element `<name>` under `<VTKFile>`.
    pub fn dataset(&self, name: &str) -> Result<Node<'a, 'i>, FieldError> {
        self.root().children().find(|n| n.has_tag_name(name)).ok_or_else(|| self.err(format!("no <{name}> element")))
    }

    /// `NumberOfComponents` of an array (1 when absent).
    pub fn components(&self, array: Node) -> Result<usize, FieldError> {
        let c = array.attribute("NumberOfComponents").unwrap_or("1");
        c.trim().parse::<usize>().ok().filter(|&n| n >= 1).ok_or_else(|| {
            self.err(format!(
                "line {}: DataArray '{}' has NumberOfComponents=\"{}\"",
                self.line(array),
                array.attribute("Name").unwrap_or(""),
                show(c.as_bytes())
            ))
        })
    }

    /// An array's values as f64, `want` of them when the count is known
    /// (else as many as the data holds).
    pub fn values(&self, array: Node, want: Option<usize>) -> Result<Vec<f64>, FieldError> {
        let name = array.attribute("Name").unwrap_or("");
        let label = format!("line {}: DataArray '{name}'", self.line(array));
        let ty = array.attribute("type").unwrap_or("(none)");
        let (size, kind) = scalar_type(ty)
            .ok_or_else(|| self.err(format!("{label} has type '{}', not a numeric type", show(ty.as_bytes()))))?;
        let bytes = want.map(|w| common::mul(self.path, w, size)).transpose()?;
        let what = format!(" for DataArray '{name}'");
        let s = &self.settings;
        let decoded = match array.attribute("format") {
            Some("ascii") => {
                let text = array.text().unwrap_or("");
                let start = array.first_child().map_or(self.line(array), |n| self.line(n));
                let mut cur = Cursor { buf: text.as_bytes(), pos: 0, line: start as usize };
                let n = match want {
                    Some(n) => n,
                    None => text.split_ascii_whitespace().count(),
                };
                let v = ascii_values_f64(self.path, &mut cur, n, &what)?;
                if let Some((l, _)) = cur.token() {
                    return Err(self.err(format!("line {l}: DataArray '{name}' has more than the {n} values expected")));
                }
                return Ok(v);
            }
            Some("binary") => {
                let packed = base64_concat(array.text().unwrap_or("").as_bytes())
                    .map_err(|e| self.err(format!("{label}: invalid base64: {e}")))?;
                unpack(self.path, &packed, bytes, s, &what)?.into_owned()
            }
            Some("appended") => {
                let app = self
                    .appended
                    .ok_or_else(|| self.err(format!("{label} is appended, but there is no <AppendedData>")))?;
                let offset =
                    offset_of(array).ok_or_else(|| self.err(format!("{label} is appended but has no valid offset")))?;
                let block = self
                    .doc
                    .descendants()
                    .find(|n| n.has_tag_name("AppendedData"))
                    .ok_or_else(|| self.err("<AppendedData> is missing".into()))?;
                let cut = |end: usize| {
                    app.get(offset..end).ok_or_else(|| {
                        self.err(format!(
                            "truncated: {label} starts at offset {offset}, past the {} appended bytes",
                            app.len()
                        ))
                    })
                };
                match block.attribute("encoding").unwrap_or("raw") {
                    "raw" => unpack(self.path, cut(app.len())?, bytes, s, &what)?.into_owned(),
                    "base64" => {
                        // This array's text runs to the next array's offset.
                        let end = self
                            .doc
                            .descendants()
                            .filter(|n| n.has_tag_name("DataArray") && n.attribute("format") == Some("appended"))
                            .filter_map(offset_of)
                            .filter(|&o| o > offset)
                            .min()
                            .unwrap_or(app.len())
                            .min(app.len());
                        let packed =
                            base64_concat(cut(end)?).map_err(|e| self.err(format!("{label}: invalid base64: {e}")))?;
                        unpack(self.path, &packed, bytes, s, &what)?.into_owned()
                    }
                    o => return Err(self.err(format!("AppendedData encoding '{o}': raw or base64 needed"))),
                }
            }
            f => {
                return Err(self.err(format!(
                    "{label} has format '{}': ascii, binary or appended needed",
                    show(f.unwrap_or("(none)").as_bytes())
                )));
            }
        };
        if decoded.len() % size != 0 {
            return Err(self.err(format!("{label}: {} bytes is not a whole number of {ty} values", decoded.len())));
        }
        Ok(decode_any(&decoded, size, kind, s.endian))
    }

    /// An array of `tuples` × NumberOfComponents values, checked.
    pub fn tuples(&self, array: Node, tuples: usize) -> Result<(usize, Vec<f64>), FieldError> {
        let c = self.components(array)?;
        let v = self.values(array, Some(common::mul(self.path, tuples, c)?))?;
        Ok((c, v))
    }

    /// Non-negative integers (connectivity, offsets, types), each below `max`.
    pub fn indices(&self, array: Node, want: Option<usize>, max: u64) -> Result<Vec<u64>, FieldError> {
        let name = array.attribute("Name").unwrap_or("");
        let label = format!("line {}: DataArray '{name}'", self.line(array));
        common::indices(self.path, self.values(array, want)?, max, &label)
    }

    /// The point coordinates of a piece (`<Points>`, 3 components).
    pub fn points(&self, piece: Node, n: usize) -> Result<Vec<[f64; 3]>, FieldError> {
        let at = self.line(piece);
        let pts = piece
            .children()
            .find(|c| c.has_tag_name("Points"))
            .and_then(|p| p.children().find(|c| c.has_tag_name("DataArray")))
            .ok_or_else(|| self.err(format!("line {at}: Piece has no <Points> array")))?;
        let (c, v) = self.tuples(pts, n)?;
        if c != 3 {
            return Err(self.err(format!("line {}: Points have {c} components, 3 needed", self.line(pts))));
        }
        Ok(v.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
    }
}

/// All arrays of a piece's PointData and CellData, as (section, node).
fn arrays<'a, 'i>(piece: Node<'a, 'i>) -> Vec<(bool, Node<'a, 'i>)> {
    let mut out = Vec::new();
    for (name, cell) in [("PointData", false), ("CellData", true)] {
        for sec in piece.children().filter(|n| n.has_tag_name(name)) {
            out.extend(sec.children().filter(|n| n.has_tag_name("DataArray")).map(|a| (cell, a)));
        }
    }
    out
}

/// The vector array of a piece: the one `[field] vectors` names, else the
/// one its PointData (then CellData) declares with `Vectors="..."`, else
/// the only array of 2 or 3 components (point data before cell data when
/// both hold one of that name). Returns the array and whether it is cell data.
pub(super) fn pick<'a, 'i>(
    x: &Xml<'a, 'i>,
    piece: Node<'a, 'i>,
    opts: &Options,
) -> Result<(Node<'a, 'i>, bool), FieldError> {
    let all = arrays(piece);
    let name = |a: &Node| a.attribute("Name").unwrap_or("").to_string();
    let listing = || {
        let mut names: Vec<String> = all
            .iter()
            .map(|(c, a)| {
                let n = x.components(*a).unwrap_or(1);
                format!("'{}' ({} {n})", name(a), if *c { "cell" } else { "point" })
            })
            .collect();
        names.dedup();
        if names.is_empty() { "none".to_string() } else { names.join(", ") }
    };
    if let Some(want) = &opts.vectors {
        return all
            .iter()
            .find(|(_, a)| name(a) == *want)
            .map(|(c, a)| (*a, *c))
            .ok_or_else(|| x.err(format!("no array named '{want}' (arrays: {})", listing())));
    }
    for (sec_name, cell) in [("PointData", false), ("CellData", true)] {
        for sec in piece.children().filter(|n| n.has_tag_name(sec_name)) {
            if let Some(v) = sec.attribute("Vectors").filter(|v| !v.is_empty()) {
                return all.iter().find(|(c, a)| *c == cell && name(a) == v).map(|(c, a)| (*a, *c)).ok_or_else(|| {
                    x.err(format!("line {}: {sec_name} Vectors=\"{v}\" names no DataArray", x.line(sec)))
                });
            }
        }
    }
    let vecs: Vec<&(bool, Node)> = all.iter().filter(|(_, a)| matches!(x.components(*a), Ok(2 | 3))).collect();
    let mut names: Vec<String> = vecs.iter().map(|(_, a)| name(a)).collect();
    names.sort();
    names.dedup();
    match names.len() {
        0 => Err(x.err(format!(
            "no vector data: no DataArray of 2 or 3 components in PointData or CellData (arrays: {})",
            listing()
        ))),
        1 => Ok(vecs.iter().find(|(c, _)| !c).or(vecs.first()).map(|(c, a)| (*a, *c)).unwrap()),
        _ => Err(x.err(format!(
            "several vector arrays ({}): choose one with [field] vectors = \"NAME\"",
            names.iter().map(|n| format!("'{n}'")).collect::<Vec<_>>().join(", ")
        ))),
    }
}

/// A piece's vector array: cell data?, components, name, vectors padded to 3.
type Vectors = (bool, usize, String, Vec<[f64; 3]>);

/// The chosen vector array of a piece with `points` points and `cells` cells:
/// (cell data?, components, vectors padded to 3).
fn vectors(x: &Xml, piece: Node, opts: &Options, points: usize, cells: usize) -> Result<Vectors, FieldError> {
    let (array, cell) = pick(x, piece, opts)?;
    let name = array.attribute("Name").unwrap_or("").to_string();
    let (c, v) = x.tuples(array, if cell { cells } else { points })?;
    if !(2..=3).contains(&c) {
        return Err(x.err(format!("line {}: DataArray '{name}' has {c} components, 2 or 3 needed", x.line(array))));
    }
    let v = v.chunks_exact(c).map(|t| [t[0], t[1], if c == 3 { t[2] } else { 0.0 }]).collect();
    Ok((cell, c, name, v))
}

/// A count attribute of a piece.
fn count(x: &Xml, piece: Node, key: &str) -> Result<usize, FieldError> {
    let v = piece.attribute(key).unwrap_or("0");
    v.trim()
        .parse::<usize>()
        .map_err(|_| x.err(format!("line {}: Piece {key}=\"{}\" is not a count", x.line(piece), show(v.as_bytes()))))
}

/// An `Extent="i0 i1 j0 j1 k0 k1"` attribute as node counts per axis.
fn extent(x: &Xml, n: Node, key: &str) -> Result<[usize; 3], FieldError> {
    let at = x.line(n);
    let e = n.attribute(key).ok_or_else(|| x.err(format!("line {at}: <{}> has no {key}", n.tag_name().name())))?;
    let v = common::numbers(e)
        .filter(|v| v.len() == 6)
        .ok_or_else(|| x.err(format!("line {at}: {key}=\"{}\": expected 6 integers", show(e.as_bytes()))))?;
    let mut d = [0usize; 3];
    for a in 0..3 {
        let (lo, hi) = (v[2 * a], v[2 * a + 1]);
        if lo.fract() != 0.0 || hi.fract() != 0.0 || hi < lo || hi - lo >= 1e12 {
            return Err(x.err(format!("line {at}: {key} {v:?} is not a valid index range")));
        }
        d[a] = (hi - lo) as usize + 1;
    }
    Ok(d)
}

/// The lattice plane a `slice` picks in a structured piece of `dims` nodes.
pub(super) fn plane(dims: [usize; 3], slice: Option<(SliceAxis, f64)>) -> Option<(usize, usize)> {
    slice.map(|(axis, at)| {
        let a = match axis {
            SliceAxis::X => 0,
            SliceAxis::Y => 1,
            SliceAxis::Z => 2,
        };
        (a, ((at.clamp(0.0, 1.0) * (dims[a] - 1) as f64).round() as usize).min(dims[a] - 1))
    })
}

/// Cells of a lattice with `dims` nodes.
fn lattice_cells(dims: [usize; 3]) -> usize {
    dims.iter().map(|&d| d.saturating_sub(1).max(1)).product()
}

/// A structured piece (points given) as a quad mesh in its plane.
fn structured_mesh(
    x: &Xml,
    dims: [usize; 3],
    points: Vec<[f64; 3]>,
    piece: Node,
    opts: &Options,
) -> Result<RawMesh, FieldError> {
    let n = common::product(x.path, &dims)?;
    let (cell, c, name, v) = vectors(x, piece, opts, n, lattice_cells(dims))?;
    let slice = if dims.iter().all(|&d| d > 1) {
        Some(plane(dims, opts.slice).ok_or_else(|| x.err(format!("3D grid {dims:?}: give slice = {{ axis, at }}")))?)
    } else {
        None
    };
    let (used, polys) = cells::lattice(dims, slice).map_err(|m| x.err(m))?;
    let pts: Vec<[f64; 3]> = used.iter().map(|&i| points[i]).collect();
    if cell {
        return Ok(cells::mesh(pts, polys, cell_layer(dims, slice, &v), true, c, &name));
    }
    let vals: Vec<[f64; 3]> = used.iter().map(|&i| v[i]).collect();
    Ok(cells::mesh(pts, polys, vals, false, c, &name))
}

/// The cell values of a lattice's plane `slice` (its lower side on the
/// sliced axis; the only layer of a 2D lattice), x fastest.
pub(super) fn cell_layer(dims: [usize; 3], slice: Option<(usize, usize)>, v: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let cd = dims.map(|d| d.saturating_sub(1).max(1));
    let (axis, at) = slice.unwrap_or((dims.iter().rposition(|&d| d == 1).unwrap_or(2), 0));
    let at = at.min(cd[axis] - 1);
    (0..cd[2])
        .flat_map(|k| (0..cd[1]).flat_map(move |j| (0..cd[0]).map(move |i| [i, j, k])))
        .filter(|ijk| ijk[axis] == at)
        .map(|ijk| v[ijk[0] + cd[0] * (ijk[1] + cd[1] * ijk[2])])
        .collect()
}

/// The `<Piece>`s of a dataset element, at least one.
fn pieces<'a, 'i>(x: &Xml<'a, 'i>, ds: Node<'a, 'i>) -> Result<Vec<Node<'a, 'i>>, FieldError> {
    let p: Vec<Node> = ds.children().filter(|n| n.has_tag_name("Piece")).collect();
    if p.is_empty() {
        return Err(x.err(format!("line {}: <{}> has no <Piece>", x.line(ds), ds.tag_name().name())));
    }
    Ok(p)
}

/// Joins meshes of several pieces.
fn join(x: &Xml, parts: Vec<RawMesh>) -> Result<RawMesh, FieldError> {
    let mut all = RawMesh::default();
    for m in parts {
        all.append(m).map_err(|e| x.err(e))?;
    }
    Ok(all)
}

/// Reads a VTK XML file of any dataset type.
pub(super) fn load(path: &Path, opts: &Options) -> Result<Loaded, FieldError> {
    with_doc(path, |x| {
        let kind = x.kind()?;
        match kind {
            "ImageData" => super::vti::image(x, opts).map(Loaded::Grid),
            "RectilinearGrid" => rectilinear(x, opts),
            "StructuredGrid" => {
                let ds = x.dataset("StructuredGrid")?;
                let parts = pieces(x, ds)?
                    .into_iter()
                    .map(|p| {
                        let dims = extent(x, p, "Extent")?;
                        let n = common::product(path, &dims)?;
                        let pts = x.points(p, n)?;
                        structured_mesh(x, dims, pts, p, opts)
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Loaded::Mesh(join(x, parts)?))
            }
            "UnstructuredGrid" | "PolyData" => {
                let ds = x.dataset(kind)?;
                let parts = pieces(x, ds)?
                    .into_iter()
                    .map(|p| if kind == "PolyData" { poly_piece(x, p, opts) } else { unstructured_piece(x, p, opts) })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Loaded::Mesh(join(x, parts)?))
            }
            "vtkMultiBlockDataSet" => multiblock(x, opts, 0),
            t => Err(x.err(format!(
                "VTKFile type '{}' is not supported (ImageData, RectilinearGrid, StructuredGrid, UnstructuredGrid, \
                 PolyData, vtkMultiBlockDataSet)",
                show(t.as_bytes())
            ))),
        }
    })
}

/// A `<Cells>`/`<Polys>` section's named array.
fn section_array<'a, 'i>(x: &Xml<'a, 'i>, sec: Node<'a, 'i>, name: &str) -> Result<Node<'a, 'i>, FieldError> {
    sec.children()
        .find(|n| n.has_tag_name("DataArray") && n.attribute("Name") == Some(name))
        .ok_or_else(|| x.err(format!("line {}: <{}> has no '{name}' array", x.line(sec), sec.tag_name().name())))
}

fn unstructured_piece(x: &Xml, piece: Node, opts: &Options) -> Result<RawMesh, FieldError> {
    let np = count(x, piece, "NumberOfPoints")?;
    let nc = count(x, piece, "NumberOfCells")?;
    let points = x.points(piece, np)?;
    let sec = piece
        .children()
        .find(|n| n.has_tag_name("Cells"))
        .ok_or_else(|| x.err(format!("line {}: Piece has no <Cells>", x.line(piece))))?;
    let conn: Vec<u32> =
        x.indices(section_array(x, sec, "connectivity")?, None, np as u64)?.into_iter().map(|v| v as u32).collect();
    let ends: Vec<usize> = x
        .indices(section_array(x, sec, "offsets")?, Some(nc), conn.len() as u64 + 1)?
        .into_iter()
        .map(|v| v as usize)
        .collect();
    let types: Vec<u8> =
        x.indices(section_array(x, sec, "types")?, Some(nc), 256)?.into_iter().map(|v| v as u8).collect();
    let faces = match (
        sec.children().find(|n| n.attribute("Name") == Some("faces")),
        sec.children().find(|n| n.attribute("Name") == Some("faceoffsets")),
    ) {
        (Some(f), Some(o)) => {
            let f: Vec<u32> = x.indices(f, None, u32::MAX as u64)?.into_iter().map(|v| v as u32).collect();
            let o: Vec<i64> = x.values(o, Some(nc))?.into_iter().map(|v| v as i64).collect();
            Some((f, o))
        }
        _ => None,
    };
    let polys = cells::polygons(
        &Cells {
            types: &types,
            connectivity: &conn,
            ends: &ends,
            faces: faces.as_ref().map(|(f, o)| (f.as_slice(), o.as_slice())),
        },
        &points,
    )
    .map_err(|m| x.err(m))?;
    let (cell, c, name, v) = vectors(x, piece, opts, np, nc)?;
    Ok(cells::mesh(points, polys, v, cell, c, &name))
}

fn poly_piece(x: &Xml, piece: Node, opts: &Options) -> Result<RawMesh, FieldError> {
    let np = count(x, piece, "NumberOfPoints")?;
    let points = x.points(piece, np)?;
    // Cell data runs over Verts, Lines, Polys, Strips in that order.
    let mut types = Vec::new();
    let mut conn = Vec::new();
    let mut ends = Vec::new();
    for (sec_name, ty, key) in [
        ("Verts", 2u8, "NumberOfVerts"),
        ("Lines", 4, "NumberOfLines"),
        ("Polys", 7, "NumberOfPolys"),
        ("Strips", 6, "NumberOfStrips"),
    ] {
        let n = count(x, piece, key)?;
        if n == 0 {
            continue;
        }
        let sec = piece
            .children()
            .find(|c| c.has_tag_name(sec_name))
            .ok_or_else(|| x.err(format!("line {}: Piece has {key}=\"{n}\" but no <{sec_name}>", x.line(piece))))?;
        let c = x.indices(section_array(x, sec, "connectivity")?, None, np as u64)?;
        let base = conn.len();
        let e = x.indices(section_array(x, sec, "offsets")?, Some(n), c.len() as u64 + 1)?;
        conn.extend(c.into_iter().map(|v| v as u32));
        ends.extend(e.into_iter().map(|v| v as usize + base));
        types.extend(std::iter::repeat_n(ty, n));
    }
    let nc = types.len();
    let polys = cells::polygons(&Cells { types: &types, connectivity: &conn, ends: &ends, faces: None }, &points)
        .map_err(|m| x.err(m))?;
    let (cell, c, name, v) = vectors(x, piece, opts, np, nc)?;
    Ok(cells::mesh(points, polys, v, cell, c, &name))
}

fn rectilinear(x: &Xml, opts: &Options) -> Result<Loaded, FieldError> {
    let ds = x.dataset("RectilinearGrid")?;
    let mut parts = Vec::new();
    let ps = pieces(x, ds)?;
    let single = ps.len() == 1;
    for p in ps {
        let dims = extent(x, p, "Extent")?;
        let coords = p
            .children()
            .find(|n| n.has_tag_name("Coordinates"))
            .ok_or_else(|| x.err(format!("line {}: Piece has no <Coordinates>", x.line(p))))?;
        let arrs: Vec<Node> = coords.children().filter(|n| n.has_tag_name("DataArray")).collect();
        if arrs.len() != 3 {
            return Err(x.err(format!("line {}: <Coordinates> has {} arrays, 3 needed", x.line(coords), arrs.len())));
        }
        let mut axes: [Vec<f64>; 3] = Default::default();
        for a in 0..3 {
            axes[a] = x.values(arrs[a], Some(dims[a]))?;
            if let Some(v) = axes[a].iter().find(|v| !v.is_finite()) {
                return Err(x.err(format!("{} coordinate {v} is not finite", ["x", "y", "z"][a])));
            }
        }
        let n = common::product(x.path, &dims)?;
        if single {
            let (cell, c, name, v) = vectors(x, p, opts, n, lattice_cells(dims))?;
            let mut nodes = dims;
            if cell {
                // Samples at the cell centres, as for ImageData.
                for a in 0..3 {
                    if dims[a] > 1 {
                        axes[a] = axes[a].windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
                        nodes[a] = dims[a] - 1;
                    }
                }
            }
            let data: Vec<f32> = v.iter().flat_map(|t| t[..c].iter().map(|&v| v as f32)).collect();
            let bbox = [
                axes[0][0],
                axes[1][0],
                axes[2][0],
                *axes[0].last().unwrap(),
                *axes[1].last().unwrap(),
                *axes[2].last().unwrap(),
            ];
            let grid = RawGrid { dims: [nodes[0], nodes[1], nodes[2], 1], bbox, components: c, data };
            let _ = name;
            return Ok(Loaded::Rect(RawRect { grid, axes }));
        }
        let pts: Vec<[f64; 3]> = (0..n)
            .map(|k| [axes[0][k % dims[0]], axes[1][(k / dims[0]) % dims[1]], axes[2][k / (dims[0] * dims[1])]])
            .collect();
        parts.push(structured_mesh(x, dims, pts, p, opts)?);
    }
    Ok(Loaded::Mesh(join(x, parts)?))
}

/// The datasets of a `.vtm` index (files relative to it), joined into one
/// mesh: volume blocks only (`.vtp` blocks are boundary patches beside the
/// volume in foamToVTK's output), unless there are none.
fn multiblock(x: &Xml, opts: &Options, depth: usize) -> Result<Loaded, FieldError> {
    if depth > 8 {
        return Err(x.err("multiblock files nest more than 8 deep".into()));
    }
    let ds = x.dataset("vtkMultiBlockDataSet")?;
    let dir = x.path.parent().unwrap_or(Path::new(""));
    let files: Vec<(std::path::PathBuf, String)> = ds
        .descendants()
        .filter(|n| n.has_tag_name("DataSet"))
        .filter_map(|n| {
            n.attribute("file")
                .filter(|f| !f.is_empty())
                .map(|f| (dir.join(f), n.attribute("name").unwrap_or("").to_string()))
        })
        .collect();
    if files.is_empty() {
        return Err(x.err("the multiblock file names no datasets (no <DataSet file=...>)".into()));
    }
    let is_surface = |p: &Path| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("vtp"));
    let volume = files.iter().any(|(p, _)| !is_surface(p));
    let mut all = RawMesh::default();
    for (file, _name) in files.iter().filter(|(p, _)| !volume || !is_surface(p)) {
        // A block is a regular file: an index naming /dev/zero or a FIFO
        // must not read forever.
        if std::fs::metadata(file).is_ok_and(|m| !m.is_file()) {
            return Err(FieldError::file(file, "not a regular file (a multiblock block must be a file)"));
        }
        let block = if file.extension().is_some_and(|e| e.eq_ignore_ascii_case("vtm")) {
            with_doc(file, |y| multiblock(y, opts, depth + 1))?
        } else {
            super::load_any(file, opts)?
        };
        let m = super::as_mesh(file, block, opts)?;
        all.append(m).map_err(|e| x.err(e))?;
    }
    Ok(Loaded::Mesh(all))
}

fn offset_of(n: Node) -> Option<usize> {
    n.attribute("offset")?.trim().parse().ok()
}

/// The XML of a file and its raw appended bytes.
type Split<'a> = (Cow<'a, [u8]>, Option<&'a [u8]>);

/// Splits the file into its XML (with the appended block's content removed)
/// and the bytes after the appended block's `_` marker.
fn split_appended<'a>(path: &Path, buf: &'a [u8]) -> Result<Split<'a>, FieldError> {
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
    Ok((Cow::Owned(xml), Some(&buf[mark + 1..close])))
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

/// The data bytes of an array from its binary form (`want` of them when
/// known): byte-count header and data, or a zlib block header and
/// compressed blocks.
fn unpack<'a>(
    path: &Path,
    bytes: &'a [u8],
    want: Option<usize>,
    s: &Settings,
    what: &str,
) -> Result<Cow<'a, [u8]>, FieldError> {
    let err = |m: String| FieldError::file(path, m);
    let hs = s.header;
    let short = || err(format!("truncated: the {hs}-byte block header{what} is cut short"));
    if !s.compressed {
        let n = uint(bytes, 0, hs, s.endian).ok_or_else(short)?;
        if let Some(w) = want
            && n != w
        {
            return Err(err(format!("header says {n} bytes of data{what}, the grid needs {w}")));
        }
        return Ok(Cow::Borrowed(common::take(path, bytes, hs, n, what)?));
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
    if let Some(w) = want
        && total != w
    {
        return Err(err(format!("compressed blocks hold {total} bytes of data{what}, the grid needs {w}")));
    }
    let mut out = Vec::with_capacity(total.min(bytes.len().saturating_mul(1032)));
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
