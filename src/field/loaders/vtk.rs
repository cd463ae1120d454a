//! VTK legacy files (`.vtk`), read by hand after the "VTK File Formats"
//! document (legacy part): `DATASET STRUCTURED_POINTS` (DIMENSIONS, ORIGIN,
//! SPACING or ASPECT_RATIO) and `DATASET RECTILINEAR_GRID` when its
//! coordinates are uniform; `ASCII` or `BINARY` (big-endian, as the legacy
//! format prescribes). The vector field is, in order of preference: the first
//! point-data `VECTORS`, else the first point-data `SCALARS` or `FIELD` array
//! of 2 or 3 float/double components; cell data is used only when there is
//! no point data of that kind, as samples at the cell centres (the bounding
//! box shrunk by half a cell). Every other attribute (lookup tables, tensors,
//! colour scalars, METADATA blocks) is stepped over. Hand-written because the
//! only crate, vtkio, has been a release candidate (0.7.0-rc) for years, and
//! it parses whole files into its own model when we need one array with
//! precise, located errors.

use std::path::Path;

use super::common::{self, Cursor, Endian, Scalar, ascii_values, count, number, show, starts_with_word, words};
use super::uniform_bbox;
use crate::field::{FieldError, RawGrid};

/// Where an array's data sits in the file, to be decoded once chosen.
#[derive(Clone, Copy)]
struct Block {
    pos: usize,
    line: usize,
    values: usize,
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Vectors,
    Other,
}

struct Candidate {
    cell: bool,
    kind: Kind,
    label: String,
    components: usize,
    ty: String,
    line: usize,
    block: Block,
}

/// The geometry: nodes, first node, spacing.
struct Geometry {
    dims: Option<[usize; 3]>,
    origin: [f64; 3],
    spacing: [f64; 3],
    /// RECTILINEAR_GRID coordinates, checked uniform, as (first, step).
    coords: [Option<(f64, f64)>; 3],
}

/// Loads a legacy file of any dataset type.
pub(super) fn load_any(path: &Path, opts: &super::Options) -> Result<super::Loaded, FieldError> {
    if opts.vectors.is_some() {
        return Err(FieldError::file(path, "[field] vectors: not yet read from legacy .vtk files"));
    }
    load(path).map(super::Loaded::Grid)
}

pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    let buf = common::read_file(path)?;
    Reader { path, cur: Cursor::new(&buf), binary: false }.read()
}

struct Reader<'a, 'p> {
    path: &'p Path,
    cur: Cursor<'a>,
    binary: bool,
}

impl Reader<'_, '_> {
    fn err(&self, m: String) -> FieldError {
        FieldError::file(self.path, m)
    }

    fn read(mut self) -> Result<RawGrid, FieldError> {
        let first = self.cur.line().unwrap_or_default();
        if first.len() < 14 || !first[..14].eq_ignore_ascii_case(b"# vtk DataFile") {
            return Err(self.err(format!(
                "line 1: not a VTK legacy file (expected '# vtk DataFile Version ...', got '{}')",
                show(first)
            )));
        }
        if self.cur.line().is_none() {
            return Err(self.err("line 2: file ends before the title line".into()));
        }
        let (n, mode) = self.cur.content_line().ok_or_else(|| self.err("file ends before ASCII or BINARY".into()))?;
        let mode = String::from_utf8_lossy(mode).trim().to_ascii_uppercase();
        self.binary = match mode.as_str() {
            "ASCII" => false,
            "BINARY" => true,
            _ => return Err(self.err(format!("line {n}: expected ASCII or BINARY, got '{}'", show(mode.as_bytes())))),
        };
        let (n, ds) = self.cur.content_line().ok_or_else(|| self.err("file ends before DATASET".into()))?;
        let w = words(ds);
        if w.len() != 2 || !w[0].eq_ignore_ascii_case("DATASET") {
            return Err(self.err(format!("line {n}: expected 'DATASET STRUCTURED_POINTS', got '{}'", show(ds))));
        }
        let rectilinear = match w[1].to_ascii_uppercase().as_str() {
            "STRUCTURED_POINTS" => false,
            "RECTILINEAR_GRID" => true,
            other => {
                return Err(self.err(format!(
                    "line {n}: DATASET {} is not supported (STRUCTURED_POINTS or a uniform RECTILINEAR_GRID needed)",
                    show(other.as_bytes())
                )));
            }
        };
        let mut geo = Geometry { dims: None, origin: [0.0; 3], spacing: [1.0; 3], coords: [None; 3] };
        let mut candidates = Vec::new();
        // None before the first POINT_DATA / CELL_DATA.
        let mut section: Option<(bool, usize)> = None;
        while let Some((n, l)) = self.cur.content_line() {
            let w = words(l);
            let key = w[0].to_ascii_uppercase();
            match (key.as_str(), section) {
                ("POINT_DATA" | "CELL_DATA", _) => {
                    let cell = key == "CELL_DATA";
                    let [nx, ny, nz] =
                        geo.dims.ok_or_else(|| self.err(format!("line {n}: {key} before DIMENSIONS")))?;
                    if rectilinear && geo.coords.iter().any(Option::is_none) {
                        return Err(self.err(format!("line {n}: {key} before X_, Y_ and Z_COORDINATES")));
                    }
                    let want = if cell {
                        common::product(
                            self.path,
                            &[nx.saturating_sub(1).max(1), ny.saturating_sub(1).max(1), nz.saturating_sub(1).max(1)],
                        )?
                    } else {
                        common::product(self.path, &[nx, ny, nz])?
                    };
                    let got = self.arg_count(&w, 1, n, "the number of values")?;
                    if got != want {
                        let what = if cell { "cells" } else { "points" };
                        return Err(self.err(format!(
                            "line {n}: {key} {got} does not match DIMENSIONS {nx} {ny} {nz} ({want} {what})"
                        )));
                    }
                    section = Some((cell, want));
                }
                ("METADATA", _) => self.skip_metadata(),
                ("FIELD", _) => {
                    let arrays = self.arg_count(&w, 2, n, "the number of arrays")?;
                    for _ in 0..arrays {
                        let Some((n, l)) = self.cur.content_line() else {
                            return Err(self.err(format!("line {}: file ends inside FIELD '{}'", self.cur.line, w[1])));
                        };
                        let a = words(l);
                        if a.len() == 1 && a[0].eq_ignore_ascii_case("NULL_ARRAY") {
                            continue;
                        }
                        if a.len() < 4 {
                            return Err(self.err(format!(
                                "line {n}: expected 'name components tuples type' in FIELD '{}', got '{}'",
                                w[1],
                                show(l)
                            )));
                        }
                        let comps = self.arg_count(&a, 1, n, "the number of components")?;
                        let tuples = self.arg_count(&a, 2, n, "the number of tuples")?;
                        let values = common::mul(self.path, comps, tuples)?;
                        let block = self.block(values, &a[3], n, &format!(" (FIELD array '{}')", a[0]))?;
                        if let Some((cell, points)) = section
                            && tuples == points
                            && (2..=3).contains(&comps)
                        {
                            candidates.push(Candidate {
                                cell,
                                kind: Kind::Other,
                                label: format!("FIELD array '{}'", a[0]),
                                components: comps,
                                ty: a[3].to_ascii_lowercase(),
                                line: n,
                                block,
                            });
                        }
                        self.skip_metadata_if_next();
                    }
                }
                ("DIMENSIONS", None) => {
                    if w.len() != 4 {
                        return Err(self.err(format!("line {n}: expected 'DIMENSIONS nx ny nz', got '{}'", show(l))));
                    }
                    let mut d = [0; 3];
                    for (a, v) in d.iter_mut().enumerate() {
                        *v = self.arg_count(&w, a + 1, n, "a node count")?;
                        if *v == 0 {
                            return Err(self.err(format!("line {n}: DIMENSIONS must be at least 1, got '{}'", show(l))));
                        }
                    }
                    geo.dims = Some(d);
                }
                ("ORIGIN" | "SPACING" | "ASPECT_RATIO", None) if !rectilinear => {
                    let v = self.three(&w, n, l)?;
                    if key == "ORIGIN" {
                        geo.origin = v;
                    } else {
                        geo.spacing = v;
                    }
                }
                ("X_COORDINATES" | "Y_COORDINATES" | "Z_COORDINATES", None) if rectilinear => {
                    let a = (key.as_bytes()[0] - b'X') as usize;
                    let dims = geo.dims.ok_or_else(|| self.err(format!("line {n}: {key} before DIMENSIONS")))?;
                    if w.len() != 3 {
                        return Err(self.err(format!("line {n}: expected '{key} n type', got '{}'", show(l))));
                    }
                    let len = self.arg_count(&w, 1, n, "a coordinate count")?;
                    if len != dims[a] {
                        return Err(self.err(format!("line {n}: {key} has {len} values, DIMENSIONS says {}", dims[a])));
                    }
                    let block = self.block(len, &w[2], n, &format!(" ({key})"))?;
                    let c = self.decode_f64(block, &w[2], n, &key)?;
                    geo.coords[a] = Some(uniform(self.path, &key, &c)?);
                }
                _ => {
                    let Some((cell, points)) = section else {
                        return Err(self.err(format!("line {n}: unexpected '{}' in the DATASET header", show(l))));
                    };
                    self.attribute(&key, &w, n, l, cell, points, &mut candidates)?;
                }
            }
        }
        let dims = geo.dims.ok_or_else(|| self.err("no DIMENSIONS line".into()))?;
        if section.is_none() {
            return Err(self.err("no POINT_DATA: the file holds no field".into()));
        }
        // VECTORS first, then the others; point data before cell data.
        let best = candidates.iter().enumerate().min_by_key(|(i, c)| (c.cell, c.kind, *i)).map(|(_, c)| c).ok_or_else(
            || self.err("no vector data: no VECTORS, nor a SCALARS or FIELD array of 2 or 3 components".into()),
        )?;
        let data = self.decode(best.block, &best.ty, best.line, &best.label)?;
        let (mut origin, mut spacing) = (geo.origin, geo.spacing);
        if rectilinear {
            for a in 0..3 {
                if let Some((o, s)) = geo.coords[a] {
                    origin[a] = o;
                    spacing[a] = s;
                }
            }
        }
        let mut nodes = dims;
        if best.cell {
            for a in 0..3 {
                if dims[a] > 1 {
                    nodes[a] = dims[a] - 1;
                    origin[a] += 0.5 * spacing[a];
                }
            }
        }
        let mut raw = RawGrid {
            dims: [nodes[0], nodes[1], nodes[2], 1],
            bbox: uniform_bbox(nodes, origin, spacing),
            components: best.components,
            data,
        };
        common::orient(self.path, &mut raw)?;
        raw.check(self.path)?;
        Ok(raw)
    }

    /// One attribute of a POINT_DATA / CELL_DATA section.
    #[allow(clippy::too_many_arguments)]
    fn attribute(
        &mut self,
        key: &str,
        w: &[String],
        n: usize,
        l: &[u8],
        cell: bool,
        points: usize,
        candidates: &mut Vec<Candidate>,
    ) -> Result<(), FieldError> {
        let need = |k: usize, form: &str| -> Result<(), FieldError> {
            if w.len() < k {
                return Err(self.err(format!("line {n}: expected '{form}', got '{}'", show(l))));
            }
            Ok(())
        };
        let push = |c: &mut Vec<Candidate>, kind, comps, ty: &str, block| {
            c.push(Candidate {
                cell,
                kind,
                label: format!("{key} '{}'", w[1]),
                components: comps,
                ty: ty.to_ascii_lowercase(),
                line: n,
                block,
            })
        };
        match key {
            "SCALARS" => {
                need(3, "SCALARS name type [components]")?;
                let comps = if w.len() > 3 { self.arg_count(w, 3, n, "the number of components")? } else { 1 };
                if self.cur.peek_content_line().is_some_and(|l| starts_with_word(l, "LOOKUP_TABLE")) {
                    let _ = self.cur.content_line();
                }
                let block =
                    self.block(common::mul(self.path, points, comps)?, &w[2], n, &format!(" ({key} '{}')", w[1]))?;
                if (2..=3).contains(&comps) {
                    push(candidates, Kind::Other, comps, &w[2], block);
                }
            }
            "VECTORS" | "NORMALS" => {
                need(3, &format!("{key} name type"))?;
                let block =
                    self.block(common::mul(self.path, points, 3)?, &w[2], n, &format!(" ({key} '{}')", w[1]))?;
                if key == "VECTORS" {
                    push(candidates, Kind::Vectors, 3, &w[2], block);
                }
            }
            "TENSORS" | "TENSORS6" => {
                need(3, &format!("{key} name type"))?;
                let per = if key == "TENSORS" { 9 } else { 6 };
                self.block(common::mul(self.path, points, per)?, &w[2], n, "")?;
            }
            "TEXTURE_COORDINATES" => {
                need(4, "TEXTURE_COORDINATES name dim type")?;
                let dim = self.arg_count(w, 2, n, "the dimension")?;
                self.block(common::mul(self.path, points, dim)?, &w[3], n, "")?;
            }
            "COLOR_SCALARS" => {
                need(3, "COLOR_SCALARS name components")?;
                let comps = self.arg_count(w, 2, n, "the number of components")?;
                let ty = if self.binary { "unsigned_char" } else { "float" };
                self.block(common::mul(self.path, points, comps)?, ty, n, "")?;
            }
            "LOOKUP_TABLE" => {
                need(3, "LOOKUP_TABLE name size")?;
                let size = self.arg_count(w, 2, n, "the table size")?;
                let ty = if self.binary { "unsigned_char" } else { "float" };
                self.block(common::mul(self.path, size, 4)?, ty, n, "")?;
            }
            _ => return Err(self.err(format!("line {n}: unknown keyword '{}'", show(key.as_bytes())))),
        }
        self.skip_metadata_if_next();
        Ok(())
    }

    /// Steps over an array of `values` samples of type `ty` that starts after
    /// the current line, returning where it is.
    fn block(&mut self, values: usize, ty: &str, n: usize, what: &str) -> Result<Block, FieldError> {
        let block = Block { pos: self.cur.pos, line: self.cur.line, values };
        if self.binary {
            let size = type_size(ty).ok_or_else(|| {
                self.err(format!("line {n}: cannot read binary data of type '{}'{what}", show(ty.as_bytes())))
            })?;
            let bytes = common::mul(self.path, values, size)?;
            common::take(self.path, self.cur.buf, self.cur.pos, bytes, what)?;
            self.cur.skip(bytes);
        } else {
            if values > self.cur.remaining() / 2 + 1 {
                return Err(self.err(format!(
                    "truncated: expected {values} ASCII values{what}, but only {} bytes follow",
                    self.cur.remaining()
                )));
            }
            for k in 0..values {
                if self.cur.token().is_none() {
                    return Err(
                        self.err(format!("line {}: file ends after {k} of {values} values{what}", self.cur.line))
                    );
                }
            }
            self.cur.finish_line();
        }
        Ok(block)
    }

    /// Decodes a block found by [`Reader::block`] as floats.
    fn decode(&self, b: Block, ty: &str, n: usize, label: &str) -> Result<Vec<f32>, FieldError> {
        let scalar = self.scalar(ty, n, label)?;
        if self.binary {
            let bytes = common::take(self.path, self.cur.buf, b.pos, b.values * scalar.size(), "")?;
            Ok(common::decode(bytes, scalar, Endian::Big))
        } else {
            let mut c = Cursor { buf: self.cur.buf, pos: b.pos, line: b.line };
            ascii_values(self.path, &mut c, b.values, &format!(" ({label})"))
        }
    }

    /// [`Reader::decode`] keeping doubles, for coordinates.
    fn decode_f64(&self, b: Block, ty: &str, n: usize, label: &str) -> Result<Vec<f64>, FieldError> {
        let scalar = self.scalar(ty, n, label)?;
        if self.binary {
            let bytes = common::take(self.path, self.cur.buf, b.pos, b.values * scalar.size(), "")?;
            Ok(common::decode_f64(bytes, scalar, Endian::Big))
        } else {
            let mut c = Cursor { buf: self.cur.buf, pos: b.pos, line: b.line };
            common::ascii_values_f64(self.path, &mut c, b.values, &format!(" ({label})"))
        }
    }

    fn scalar(&self, ty: &str, n: usize, label: &str) -> Result<Scalar, FieldError> {
        match ty.to_ascii_lowercase().as_str() {
            "float" => Ok(Scalar::F32),
            "double" => Ok(Scalar::F64),
            other => {
                Err(self
                    .err(format!("line {n}: {label} has type '{}': float or double needed", show(other.as_bytes()))))
            }
        }
    }

    fn arg_count(&self, w: &[String], i: usize, n: usize, what: &str) -> Result<usize, FieldError> {
        let tok = w.get(i).ok_or_else(|| self.err(format!("line {n}: '{}' lacks {what}", w.join(" "))))?;
        count(self.path, n, tok.as_bytes(), what)
    }

    fn three(&self, w: &[String], n: usize, l: &[u8]) -> Result<[f64; 3], FieldError> {
        if w.len() != 4 {
            return Err(self.err(format!("line {n}: expected '{} x y z', got '{}'", w[0], show(l))));
        }
        let mut v = [0.0; 3];
        for (a, x) in v.iter_mut().enumerate() {
            *x = number(self.path, n, w[a + 1].as_bytes())?;
            if !x.is_finite() {
                return Err(self.err(format!("line {n}: {} {} is not finite", w[0], w[a + 1])));
            }
        }
        Ok(v)
    }

    /// METADATA blocks (VTK 5.1) run to the next blank line.
    fn skip_metadata(&mut self) {
        while let Some(l) = self.cur.line() {
            if l.iter().all(u8::is_ascii_whitespace) {
                break;
            }
        }
    }

    fn skip_metadata_if_next(&mut self) {
        if self.cur.peek_content_line().is_some_and(|l| starts_with_word(l, "METADATA")) {
            let _ = self.cur.content_line();
            self.skip_metadata();
        }
    }
}

/// Bytes per sample of a legacy VTK type name.
fn type_size(ty: &str) -> Option<usize> {
    Some(match ty.to_ascii_lowercase().as_str() {
        "unsigned_char" | "char" => 1,
        "unsigned_short" | "short" => 2,
        "unsigned_int" | "int" | "vtkidtype" | "float" => 4,
        "unsigned_long" | "long" | "vtktypeint64" | "vtktypeuint64" | "double" => 8,
        _ => return None,
    })
}

/// (first, step) of rectilinear coordinates, if they are evenly spaced
/// (within 1e-5 of the extent, plus the rounding of float coordinates).
fn uniform(path: &Path, key: &str, c: &[f64]) -> Result<(f64, f64), FieldError> {
    let first = c.first().copied().unwrap_or(0.0);
    if c.len() < 2 {
        return Ok((first, 1.0));
    }
    let last = c[c.len() - 1];
    let step = (last - first) / (c.len() - 1) as f64;
    let tol = 1e-5 * (last - first).abs() + 2e-7 * first.abs().max(last.abs());
    for (i, &x) in c.iter().enumerate() {
        if !x.is_finite() || (x - (first + step * i as f64)).abs() > tol || step == 0.0 {
            return Err(FieldError::file(
                path,
                format!(
                    "{key} are not uniform (value {x:?} at index {i}, {:?} expected): only uniform RECTILINEAR_GRID is supported",
                    first + step * i as f64
                ),
            ));
        }
    }
    Ok((first, step))
}
