//! VTK legacy files (`.vtk`), read by hand after the "VTK File Formats"
//! document (legacy part): `DATASET STRUCTURED_POINTS` (DIMENSIONS, ORIGIN,
//! SPACING or ASPECT_RATIO), `RECTILINEAR_GRID` (a uniform grid when its
//! coordinates are evenly spaced, else a rectilinear one), and the meshes
//! `STRUCTURED_GRID` (POINTS), `UNSTRUCTURED_GRID` (POINTS, CELLS,
//! CELL_TYPES) and `POLYDATA` (POINTS, POLYGONS, TRIANGLE_STRIPS; VERTICES
//! and LINES are stepped over), with CELLS in both the classic form (a count
//! before each cell's points) and the OFFSETS/CONNECTIVITY form of format
//! 5.1; `ASCII` or `BINARY` (big-endian, as the legacy format prescribes).
//! The vector field is the array `[field] vectors` names, else, in order of
//! preference: the first point-data `VECTORS`, else the first point-data
//! `SCALARS` or `FIELD` array of 2 or 3 float/double components; cell data
//! is used only when there is no point data of that kind, as samples at the
//! cell centres on grids (the bounding box shrunk by half a cell), averaged
//! to the points on meshes. Every other attribute (lookup tables, tensors,
//! colour scalars, METADATA blocks) is stepped over. Hand-written because the
//! only crate, vtkio, has been a release candidate (0.7.0-rc) for years, and
//! it parses whole files into its own model when we need one array with
//! precise, located errors.

use std::path::Path;

use super::cells::{self, Cells};
use super::common::{self, Cursor, Endian, Scalar, ascii_values, count, number, show, starts_with_word, words};
use super::uniform_bbox;
use super::{Loaded, Options};
use crate::field::grid::RawRect;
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
    /// The array's own name.
    name: String,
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
    /// RECTILINEAR_GRID coordinates.
    coords: [Option<Vec<f64>>; 3],
    /// POINTS of a mesh (STRUCTURED_GRID, UNSTRUCTURED_GRID, POLYDATA).
    points: Option<(usize, Vec<f64>)>,
    /// Cells of a mesh: (VTK cell type or None for CELLS, the cells).
    cells: Vec<(Option<u8>, CellList)>,
    types: Option<Vec<u64>>,
}

/// A CELLS / POLYGONS / ... section, decoded: per-cell end offsets and connectivity.
struct CellList {
    ends: Vec<usize>,
    conn: Vec<u32>,
}

/// The legacy dataset types.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Dataset {
    Points,
    Rectilinear,
    Structured,
    Unstructured,
    Poly,
}

/// Loads a legacy file of any dataset type.
pub(super) fn load_any(path: &Path, opts: &Options) -> Result<Loaded, FieldError> {
    let buf = common::read_file(path)?;
    Reader { path, cur: Cursor::new(&buf), binary: false }.read(opts)
}

/// Loads a legacy file that holds a uniform grid.
pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    match load_any(path, &Options::default())? {
        Loaded::Grid(g) => Ok(g),
        _ => Err(FieldError::file(
            path,
            "the DATASET is not a uniform grid (STRUCTURED_POINTS or a uniform RECTILINEAR_GRID needed)",
        )),
    }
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

    fn read(mut self, opts: &Options) -> Result<Loaded, FieldError> {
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
        let dataset = match w[1].to_ascii_uppercase().as_str() {
            "STRUCTURED_POINTS" => Dataset::Points,
            "RECTILINEAR_GRID" => Dataset::Rectilinear,
            "STRUCTURED_GRID" => Dataset::Structured,
            "UNSTRUCTURED_GRID" => Dataset::Unstructured,
            "POLYDATA" => Dataset::Poly,
            other => {
                return Err(self.err(format!(
                    "line {n}: DATASET {} is not supported (STRUCTURED_POINTS, RECTILINEAR_GRID, STRUCTURED_GRID, \
                     UNSTRUCTURED_GRID or POLYDATA)",
                    show(other.as_bytes())
                )));
            }
        };
        let rectilinear = dataset == Dataset::Rectilinear;
        let mut geo = Geometry {
            dims: None,
            origin: [0.0; 3],
            spacing: [1.0; 3],
            coords: [None, None, None],
            points: None,
            cells: Vec::new(),
            types: None,
        };
        let mut candidates = Vec::new();
        // None before the first POINT_DATA / CELL_DATA.
        let mut section: Option<(bool, usize)> = None;
        while let Some((n, l)) = self.cur.content_line() {
            let w = words(l);
            let key = w[0].to_ascii_uppercase();
            match (key.as_str(), section) {
                ("POINT_DATA" | "CELL_DATA", _) => {
                    let cell = key == "CELL_DATA";
                    let want = self.counts(&geo, dataset, cell, n, &key)?;
                    let got = self.arg_count(&w, 1, n, "the number of values")?;
                    if got != want {
                        let what = if cell { "cells" } else { "points" };
                        let of = match geo.dims {
                            Some([nx, ny, nz])
                                if matches!(dataset, Dataset::Points | Dataset::Rectilinear | Dataset::Structured) =>
                            {
                                format!("DIMENSIONS {nx} {ny} {nz}")
                            }
                            _ => "the geometry".to_string(),
                        };
                        return Err(self.err(format!("line {n}: {key} {got} does not match {of} ({want} {what})")));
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
                                name: a[0].clone(),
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
                ("DIMENSIONS", None) if dataset != Dataset::Unstructured && dataset != Dataset::Poly => {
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
                ("ORIGIN" | "SPACING" | "ASPECT_RATIO", None) if dataset == Dataset::Points => {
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
                    if let Some((i, x)) = c.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                        return Err(self.err(format!("line {n}: {key} value {x} at index {i} is not finite")));
                    }
                    geo.coords[a] = Some(c);
                }
                ("POINTS", None) if matches!(dataset, Dataset::Structured | Dataset::Unstructured | Dataset::Poly) => {
                    if w.len() != 3 {
                        return Err(self.err(format!("line {n}: expected 'POINTS n type', got '{}'", show(l))));
                    }
                    let np = self.arg_count(&w, 1, n, "a point count")?;
                    let block = self.block(common::mul(self.path, np, 3)?, &w[2], n, " (POINTS)")?;
                    geo.points = Some((np, self.decode_f64(block, &w[2], n, "POINTS")?));
                }
                ("CELLS" | "POLYGONS" | "TRIANGLE_STRIPS" | "VERTICES" | "LINES", None)
                    if (key == "CELLS") == (dataset == Dataset::Unstructured)
                        && matches!(dataset, Dataset::Unstructured | Dataset::Poly) =>
                {
                    let list = self.cell_list(&w, n, l, &key)?;
                    let ty = match key.as_str() {
                        "CELLS" => None,
                        "POLYGONS" => Some(7),
                        "TRIANGLE_STRIPS" => Some(6),
                        "VERTICES" => Some(2),
                        _ => Some(4),
                    };
                    geo.cells.push((ty, list));
                }
                ("CELL_TYPES", None) if dataset == Dataset::Unstructured => {
                    let nc = self.arg_count(&w, 1, n, "a cell count")?;
                    let block = self.block(nc, "int", n, " (CELL_TYPES)")?;
                    geo.types = Some(self.decode_ints(block, "int", n, "CELL_TYPES", 256)?);
                }
                _ => {
                    let Some((cell, points)) = section else {
                        return Err(self.err(format!("line {n}: unexpected '{}' in the DATASET header", show(l))));
                    };
                    self.attribute(&key, &w, n, l, cell, points, &mut candidates)?;
                }
            }
        }
        if section.is_none() {
            return Err(self.err("no POINT_DATA: the file holds no field".into()));
        }
        let best = match &opts.vectors {
            Some(name) => candidates.iter().filter(|c| c.name == *name).min_by_key(|c| c.cell).ok_or_else(|| {
                let names: Vec<String> = candidates.iter().map(|c| format!("'{}'", c.name)).collect();
                self.err(format!(
                    "no array named '{name}' (arrays of 2 or 3 components: {})",
                    if names.is_empty() { "none".to_string() } else { names.join(", ") }
                ))
            })?,
            // VECTORS first, then the others; point data before cell data.
            None => {
                candidates.iter().enumerate().min_by_key(|(i, c)| (c.cell, c.kind, *i)).map(|(_, c)| c).ok_or_else(
                    || self.err("no vector data: no VECTORS, nor a SCALARS or FIELD array of 2 or 3 components".into()),
                )?
            }
        };
        let data = self.decode(best.block, &best.ty, best.line, &best.label)?;
        match dataset {
            Dataset::Points | Dataset::Rectilinear => self.grid(geo, best, data),
            Dataset::Structured | Dataset::Unstructured | Dataset::Poly => self.mesh(geo, dataset, best, data, opts),
        }
    }

    /// The points (or cells) a POINT_DATA (CELL_DATA) section must cover.
    fn counts(&self, geo: &Geometry, dataset: Dataset, cell: bool, n: usize, key: &str) -> Result<usize, FieldError> {
        match dataset {
            Dataset::Points | Dataset::Rectilinear | Dataset::Structured => {
                let [nx, ny, nz] = geo.dims.ok_or_else(|| self.err(format!("line {n}: {key} before DIMENSIONS")))?;
                if dataset == Dataset::Rectilinear && geo.coords.iter().any(Option::is_none) {
                    return Err(self.err(format!("line {n}: {key} before X_, Y_ and Z_COORDINATES")));
                }
                if dataset == Dataset::Structured && geo.points.is_none() {
                    return Err(self.err(format!("line {n}: {key} before POINTS")));
                }
                if cell {
                    common::product(
                        self.path,
                        &[nx.saturating_sub(1).max(1), ny.saturating_sub(1).max(1), nz.saturating_sub(1).max(1)],
                    )
                } else {
                    common::product(self.path, &[nx, ny, nz])
                }
            }
            Dataset::Unstructured | Dataset::Poly => {
                let (np, _) = geo.points.as_ref().ok_or_else(|| self.err(format!("line {n}: {key} before POINTS")))?;
                Ok(if cell { geo.cells.iter().map(|(_, c)| c.ends.len()).sum() } else { *np })
            }
        }
    }

    /// A CELLS-like section: `KEY n size` then either n lists `k i1 .. ik`
    /// (the classic form), or OFFSETS and CONNECTIVITY arrays (format 5.1).
    fn cell_list(&mut self, w: &[String], n: usize, l: &[u8], key: &str) -> Result<CellList, FieldError> {
        if w.len() != 3 {
            return Err(self.err(format!("line {n}: expected '{key} n size', got '{}'", show(l))));
        }
        let a = self.arg_count(w, 1, n, "a cell count")?;
        let size = self.arg_count(w, 2, n, "a size")?;
        if self.cur.peek_content_line().is_some_and(|l| starts_with_word(l, "OFFSETS")) {
            let mut arr = |name: &str, count: usize| -> Result<Vec<u64>, FieldError> {
                let (m, l) = self.cur.content_line().ok_or_else(|| self.err(format!("file ends before {name}")))?;
                let w = words(l);
                if w.len() != 2 || !w[0].eq_ignore_ascii_case(name) {
                    return Err(self.err(format!("line {m}: expected '{name} type', got '{}'", show(l))));
                }
                let block = self.block(count, &w[1], m, &format!(" ({key} {name})"))?;
                self.decode_ints(block, &w[1], m, name, u32::MAX as u64)
            };
            let offsets = arr("OFFSETS", a)?;
            let conn = arr("CONNECTIVITY", size)?;
            if offsets.first().is_some_and(|&o| o != 0) || offsets.windows(2).any(|p| p[1] < p[0]) {
                return Err(self.err(format!("line {n}: {key} OFFSETS do not start at 0 and increase")));
            }
            if offsets.last().is_some_and(|&o| o as usize != conn.len()) {
                return Err(self.err(format!(
                    "line {n}: {key} OFFSETS end at {:?}, CONNECTIVITY has {}",
                    offsets.last(),
                    conn.len()
                )));
            }
            return Ok(CellList {
                ends: offsets.iter().skip(1).map(|&o| o as usize).collect(),
                conn: conn.into_iter().map(|c| c as u32).collect(),
            });
        }
        let block = self.block(size, "int", n, &format!(" ({key})"))?;
        let v = self.decode_ints(block, "int", n, key, u32::MAX as u64)?;
        let mut ends = Vec::with_capacity(a.min(v.len()));
        let mut conn = Vec::with_capacity(v.len());
        let mut at = 0usize;
        for k in 0..a {
            let m =
                *v.get(at).ok_or_else(|| self.err(format!("line {n}: {key} ends after {k} of {a} cells")))? as usize;
            let pts =
                v.get(at + 1..at + 1 + m).ok_or_else(|| self.err(format!("line {n}: {key} cell {k} is cut short")))?;
            conn.extend(pts.iter().map(|&p| p as u32));
            ends.push(conn.len());
            at += 1 + m;
        }
        if at != v.len() {
            return Err(self.err(format!("line {n}: {key} size {size} does not match its {a} cells ({at} values)")));
        }
        Ok(CellList { ends, conn })
    }

    /// Non-negative integers below `max` of a block.
    fn decode_ints(&self, b: Block, ty: &str, n: usize, label: &str, max: u64) -> Result<Vec<u64>, FieldError> {
        let t = ty.to_ascii_lowercase();
        let values: Vec<f64> = if self.binary {
            let size = type_size(&t)
                .ok_or_else(|| self.err(format!("line {n}: {label} has type '{}'", show(ty.as_bytes()))))?;
            let bytes = common::take(self.path, self.cur.buf, b.pos, b.values * size, "")?;
            let signed = !t.starts_with("unsigned") && t != "vtktypeuint64";
            bytes
                .chunks_exact(size)
                .map(|c| {
                    let mut v: u64 = 0;
                    for &x in c {
                        v = (v << 8) | x as u64;
                    }
                    if signed && size < 8 && (v >> (8 * size - 1)) & 1 == 1 {
                        -1.0
                    } else if signed && size == 8 {
                        v as i64 as f64
                    } else {
                        v as f64
                    }
                })
                .collect()
        } else {
            let mut c = Cursor { buf: self.cur.buf, pos: b.pos, line: b.line };
            common::ascii_values_f64(self.path, &mut c, b.values, &format!(" ({label})"))?
        };
        common::indices(self.path, values, max, &format!("line {n}: {label}"))
    }

    /// STRUCTURED_POINTS and RECTILINEAR_GRID.
    fn grid(&self, geo: Geometry, best: &Candidate, data: Vec<f32>) -> Result<Loaded, FieldError> {
        let dims = geo.dims.ok_or_else(|| self.err("no DIMENSIONS line".into()))?;
        let (mut origin, mut spacing) = (geo.origin, geo.spacing);
        let mut axes: [Vec<f64>; 3] = Default::default();
        let mut stretched = false;
        for a in 0..3 {
            if let Some(c) = &geo.coords[a] {
                match uniform(c) {
                    Some((o, s)) => (origin[a], spacing[a]) = (o, s),
                    None => stretched = true,
                }
                axes[a] = c.clone();
            }
        }
        let mut nodes = dims;
        if best.cell {
            for a in 0..3 {
                if dims[a] > 1 {
                    nodes[a] = dims[a] - 1;
                    origin[a] += 0.5 * spacing[a];
                    if !axes[a].is_empty() {
                        axes[a] = axes[a].windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
                    }
                }
            }
        }
        let mut raw = RawGrid {
            dims: [nodes[0], nodes[1], nodes[2], 1],
            bbox: uniform_bbox(nodes, origin, spacing),
            components: best.components,
            data,
        };
        if !stretched {
            common::orient(self.path, &mut raw)?;
            raw.check(self.path)?;
            return Ok(Loaded::Grid(raw));
        }
        for (a, c) in axes.iter().enumerate() {
            if c.windows(2).any(|w| w[1] <= w[0]) && c.windows(2).any(|w| w[1] >= w[0]) {
                return Err(self.err(format!("{}_COORDINATES are not monotonic", ["X", "Y", "Z"][a])));
            }
        }
        raw.bbox = [
            axes[0][0],
            axes[1][0],
            axes[2][0],
            *axes[0].last().unwrap(),
            *axes[1].last().unwrap(),
            *axes[2].last().unwrap(),
        ];
        common::orient(self.path, &mut raw)?;
        for c in axes.iter_mut() {
            if c.len() > 1 && c[0] > c[c.len() - 1] {
                c.reverse();
            }
        }
        raw.check(self.path)?;
        Ok(Loaded::Rect(RawRect { grid: raw, axes }))
    }

    /// STRUCTURED_GRID, UNSTRUCTURED_GRID and POLYDATA.
    fn mesh(
        &self,
        geo: Geometry,
        dataset: Dataset,
        best: &Candidate,
        data: Vec<f32>,
        opts: &Options,
    ) -> Result<Loaded, FieldError> {
        let (np, coords) = geo.points.ok_or_else(|| self.err("no POINTS".into()))?;
        let points: Vec<[f64; 3]> = coords.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
        let c = best.components;
        let vecs: Vec<[f64; 3]> =
            data.chunks_exact(c).map(|t| [t[0] as f64, t[1] as f64, if c == 3 { t[2] as f64 } else { 0.0 }]).collect();
        if dataset == Dataset::Structured {
            let dims = geo.dims.ok_or_else(|| self.err("no DIMENSIONS line".into()))?;
            if common::product(self.path, &dims)? != np {
                return Err(self.err(format!("POINTS {np} does not match DIMENSIONS {dims:?}")));
            }
            let slice = super::vtkxml::plane(dims, opts.slice);
            let slice = if dims.iter().all(|&d| d > 1) {
                Some(slice.ok_or_else(|| self.err(format!("3D grid {dims:?}: give slice = {{ axis, at }}")))?)
            } else {
                None
            };
            let (used, polys) = cells::lattice(dims, slice).map_err(|m| self.err(m))?;
            let pts = used.iter().map(|&i| points[i]).collect();
            if best.cell {
                let per = super::vtkxml::cell_layer(dims, slice, &vecs);
                return Ok(Loaded::Mesh(cells::mesh(pts, polys, per, true, c, &best.name)));
            }
            let vals = used.iter().map(|&i| vecs[i]).collect();
            return Ok(Loaded::Mesh(cells::mesh(pts, polys, vals, false, c, &best.name)));
        }
        // Cells of all sections, in file order (cell data runs over them so).
        let mut types: Vec<u8> = Vec::new();
        let mut conn: Vec<u32> = Vec::new();
        let mut ends: Vec<usize> = Vec::new();
        for (ty, list) in &geo.cells {
            let base = conn.len();
            conn.extend(&list.conn);
            ends.extend(list.ends.iter().map(|e| e + base));
            match ty {
                Some(t) => types.extend(std::iter::repeat_n(*t, list.ends.len())),
                None => {
                    let t = geo.types.as_ref().ok_or_else(|| self.err("CELLS without CELL_TYPES".into()))?;
                    if t.len() != list.ends.len() {
                        return Err(self.err(format!(
                            "CELL_TYPES has {} entries for {} CELLS",
                            t.len(),
                            list.ends.len()
                        )));
                    }
                    types.extend(t.iter().map(|&t| t as u8));
                }
            }
        }
        let polys = cells::polygons(&Cells { types: &types, connectivity: &conn, ends: &ends, faces: None }, &points)
            .map_err(|m| self.err(m))?;
        Ok(Loaded::Mesh(cells::mesh(points, polys, vecs, best.cell, c, &best.name)))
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
                name: w[1].clone(),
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
fn uniform(c: &[f64]) -> Option<(f64, f64)> {
    let first = c.first().copied().unwrap_or(0.0);
    if c.len() < 2 {
        return Some((first, 1.0));
    }
    let last = c[c.len() - 1];
    let step = (last - first) / (c.len() - 1) as f64;
    let tol = 1e-5 * (last - first).abs() + 2e-7 * first.abs().max(last.abs());
    let even = step != 0.0 && c.iter().enumerate().all(|(i, &x)| (x - (first + step * i as f64)).abs() <= tol);
    even.then_some((first, step))
}
