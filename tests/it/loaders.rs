//! Integration tests of the grid loaders (`flowmc::field::loaders::load`).
//! Every file is written by the test itself into a temp dir, by a small
//! writer per format that follows the format's specification and shares no
//! code with the parsers, from a known linear field (u = x + 2y, v = 3x - y,
//! w = x - y + 4z, shifted by the time step t: u + t, v - t) on a non-square
//! lattice with non-unit spacing and a non-zero origin. All coordinates are
//! dyadic, so dims, bbox and every value are asserted exactly. Then the
//! malformed files: truncated data, wrong header sizes, NaN values, headers
//! claiming huge sizes, unknown extensions, missing files and garbage, each
//! error starting with the path and naming the problem. Last, the sample
//! files of scripts/make_sample_data.py must all load to the same double gyre.

use std::io::Write;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use flowmc::field::RawGrid;
use flowmc::field::loaders::load;

// ---------------------------------------------------------------------------
// The analytic field and lattice.

/// A lattice: `dims = [nx, ny, nz, nt]`, first node, node spacing.
#[derive(Clone, Copy, Debug)]
struct Lat {
    dims: [usize; 4],
    origin: [f64; 3],
    spacing: [f64; 3],
}

const ORIGIN: [f64; 3] = [-1.5, 0.25, 2.0];
const SPACING: [f64; 3] = [0.5, 0.25, 0.125];

fn lat2() -> Lat {
    Lat { dims: [5, 4, 1, 1], origin: ORIGIN, spacing: SPACING }
}

fn lat3() -> Lat {
    Lat { dims: [5, 4, 3, 1], origin: ORIGIN, spacing: SPACING }
}

fn value(p: [f64; 3], t: usize, comps: usize) -> Vec<f64> {
    let [x, y, z] = p;
    let t = t as f64;
    let v = [x + 2.0 * y + t, 3.0 * x - y - t, x - y + 4.0 * z];
    v[..comps].to_vec()
}

impl Lat {
    fn pos(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        let o = self.origin;
        let s = self.spacing;
        [o[0] + s[0] * i as f64, o[1] + s[1] * j as f64, o[2] + s[2] * k as f64]
    }

    fn nodes(&self) -> usize {
        self.dims.iter().product()
    }

    /// All samples, x fastest, then y, z, t, components interleaved.
    fn values(&self, comps: usize) -> Vec<f64> {
        let [nx, ny, nz, nt] = self.dims;
        let mut out = Vec::new();
        for t in 0..nt {
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        out.extend(value(self.pos(i, j, k), t, comps));
                    }
                }
            }
        }
        out
    }

    fn bbox(&self) -> [f64; 6] {
        let [nx, ny, nz, _] = self.dims;
        let hi = self.pos(nx - 1, ny - 1, nz - 1);
        [self.origin[0], self.origin[1], self.origin[2], hi[0], hi[1], hi[2]]
    }

    /// The lattice of cell centres (axes of one node keep it).
    fn cells(&self) -> Lat {
        let mut c = *self;
        for a in 0..3 {
            if self.dims[a] > 1 {
                c.dims[a] -= 1;
                c.origin[a] += 0.5 * self.spacing[a];
            }
        }
        c
    }

    fn with_z(mut self, z: f64) -> Lat {
        self.origin[2] = z;
        self
    }
}

#[track_caller]
fn assert_grid(raw: &RawGrid, lat: &Lat, comps: usize) {
    assert_eq!(raw.dims, lat.dims, "dims");
    assert_eq!(raw.bbox, lat.bbox(), "bbox");
    assert_eq!(raw.components, comps, "components");
    let want: Vec<f32> = lat.values(comps).iter().map(|&v| v as f32).collect();
    assert_eq!(raw.data, want, "values");
}

#[track_caller]
fn load_ok(path: &Path) -> RawGrid {
    load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Loads a file that must fail; checks the message starts with the path and
/// contains `needle`.
#[track_caller]
fn load_err(path: &Path, needle: &str) -> String {
    let e = match load(path) {
        Ok(raw) => panic!("{} loaded ({:?}), expected an error with '{needle}'", path.display(), raw.dims),
        Err(e) => e.to_string(),
    };
    let prefix = format!("{}: ", path.display());
    assert!(e.starts_with(&prefix), "'{e}' does not start with '{prefix}'");
    assert!(e.contains(needle), "'{e}' does not contain '{needle}'");
    e
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Packed floats.
fn pack(values: &[f64], double: bool, big: bool) -> Vec<u8> {
    let mut out = Vec::new();
    for &v in values {
        match (double, big) {
            (false, false) => out.extend((v as f32).to_le_bytes()),
            (false, true) => out.extend((v as f32).to_be_bytes()),
            (true, false) => out.extend(v.to_le_bytes()),
            (true, true) => out.extend(v.to_be_bytes()),
        }
    }
    out
}

/// Numbers as text, six to a line.
fn text(values: &[f64]) -> String {
    let mut s = String::new();
    for (i, v) in values.iter().enumerate() {
        s += &format!("{v}{}", if i % 6 == 5 { "\n" } else { " " });
    }
    s + "\n"
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn replace(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    let (f, t) = (from.as_bytes(), to.as_bytes());
    let i = bytes.windows(f.len()).position(|w| w == f).unwrap_or_else(|| panic!("'{from}' not in the file"));
    [&bytes[..i], t, &bytes[i + f.len()..]].concat()
}

/// Sets the first value of a packed or textual data block to NaN.
fn nan_first(values: &mut [f64]) {
    values[2] = f64::NAN;
}

// ---------------------------------------------------------------------------
// VTK legacy writer (per "VTK File Formats", legacy: binary is big-endian).

#[derive(Clone, Copy, PartialEq)]
enum VtkKind {
    Vectors,
    Scalars2,
    Field2,
    CellVectors,
}

struct Vtk {
    binary: bool,
    double: bool,
    kind: VtkKind,
    lat: Lat,
    rectilinear: bool,
}

impl Vtk {
    fn new(lat: Lat) -> Vtk {
        Vtk { binary: false, double: false, kind: VtkKind::Vectors, lat, rectilinear: false }
    }

    fn block(&self, out: &mut Vec<u8>, values: &[f64]) {
        if self.binary {
            out.extend(pack(values, self.double, true));
            out.push(b'\n');
        } else {
            out.extend(text(values).bytes());
        }
    }

    fn write(&self, data: Option<Vec<f64>>) -> Vec<u8> {
        let l = self.lat;
        let [nx, ny, nz, _] = l.dims;
        let ty = if self.double { "double" } else { "float" };
        let mut out = Vec::new();
        let mode = if self.binary { "BINARY" } else { "ASCII" };
        out.extend(format!("# vtk DataFile Version 3.0\nflowmc loader test\n{mode}\n").bytes());
        if self.rectilinear {
            out.extend(format!("DATASET RECTILINEAR_GRID\nDIMENSIONS {nx} {ny} {nz}\n").bytes());
            for (a, key) in ["X", "Y", "Z"].iter().enumerate() {
                let c: Vec<f64> = (0..l.dims[a]).map(|i| l.origin[a] + l.spacing[a] * i as f64).collect();
                out.extend(format!("{key}_COORDINATES {} {ty}\n", c.len()).bytes());
                self.block(&mut out, &c);
            }
        } else {
            let [o, s] = [l.origin, l.spacing];
            out.extend(
                format!(
                    "DATASET STRUCTURED_POINTS\nDIMENSIONS {nx} {ny} {nz}\nSPACING {} {} {}\nORIGIN {} {} {}\n",
                    s[0], s[1], s[2], o[0], o[1], o[2]
                )
                .bytes(),
            );
        }
        let n = l.nodes();
        // A dataset FIELD and a scalar array first, to be stepped over.
        out.extend(format!("FIELD FieldData 1\nTIME 1 1 {ty}\n").bytes());
        self.block(&mut out, &[0.5]);
        if self.kind == VtkKind::CellVectors {
            let c = l.cells();
            out.extend(format!("CELL_DATA {}\nVECTORS velocity {ty}\n", c.nodes()).bytes());
            self.block(&mut out, &data.unwrap_or_else(|| c.values(3)));
            out.extend(format!("POINT_DATA {n}\nSCALARS pressure {ty} 1\nLOOKUP_TABLE default\n").bytes());
            self.block(&mut out, &vec![1.0; n]);
            return out;
        }
        out.extend(format!("POINT_DATA {n}\nSCALARS pressure {ty} 1\nLOOKUP_TABLE default\n").bytes());
        self.block(&mut out, &vec![1.0; n]);
        out.extend(b"LOOKUP_TABLE my_table 2\n");
        if self.binary {
            out.extend([0u8, 0, 0, 255, 255, 255, 255, 255, b'\n']);
        } else {
            out.extend(b"0 0 0 1\n1 1 1 1\n");
        }
        match self.kind {
            VtkKind::Vectors => {
                out.extend(format!("VECTORS velocity {ty}\n").bytes());
                self.block(&mut out, &data.unwrap_or_else(|| l.values(3)));
            }
            VtkKind::Scalars2 => {
                out.extend(format!("SCALARS velocity {ty} 2\nLOOKUP_TABLE default\n").bytes());
                self.block(&mut out, &data.unwrap_or_else(|| l.values(2)));
            }
            VtkKind::Field2 => {
                out.extend(format!("FIELD attributes 2\ndensity 1 {n} {ty}\n").bytes());
                self.block(&mut out, &vec![2.0; n]);
                out.extend(format!("velocity 2 {n} {ty}\n").bytes());
                self.block(&mut out, &data.unwrap_or_else(|| l.values(2)));
            }
            VtkKind::CellVectors => unreachable!(),
        }
        out.extend(format!("NORMALS n {ty}\n").bytes());
        self.block(&mut out, &vec![0.0; n * 3]);
        out
    }
}

#[test]
fn vtk_structured_points_ascii_and_binary_float_and_double() {
    let dir = tempfile::tempdir().unwrap();
    for binary in [false, true] {
        for double in [false, true] {
            for lat in [lat2(), lat3()] {
                let v = Vtk { binary, double, ..Vtk::new(lat) };
                let p = write(dir.path(), &format!("v{binary}{double}{}.vtk", lat.dims[2]), &v.write(None));
                assert_grid(&load_ok(&p), &lat, 3);
            }
        }
    }
}

#[test]
fn vtk_scalars_and_field_arrays_of_two_components() {
    let dir = tempfile::tempdir().unwrap();
    for binary in [false, true] {
        for kind in [VtkKind::Scalars2, VtkKind::Field2] {
            let v = Vtk { binary, kind, ..Vtk::new(lat2()) };
            let p = write(dir.path(), &format!("s{binary}{}.vtk", kind as u8), &v.write(None));
            assert_grid(&load_ok(&p), &lat2(), 2);
        }
    }
}

#[test]
fn vtk_cell_data_becomes_nodes_at_cell_centres() {
    let dir = tempfile::tempdir().unwrap();
    for binary in [false, true] {
        let v = Vtk { binary, kind: VtkKind::CellVectors, ..Vtk::new(lat3()) };
        let p = write(dir.path(), &format!("c{binary}.vtk"), &v.write(None));
        // Point data holds only a scalar, so the cell vectors are used.
        assert_grid(&load_ok(&p), &lat3().cells(), 3);
    }
}

#[test]
fn vtk_uniform_rectilinear_grid_loads_and_nonuniform_is_rectilinear() {
    let dir = tempfile::tempdir().unwrap();
    for binary in [false, true] {
        let v = Vtk { binary, rectilinear: true, ..Vtk::new(lat3()) };
        let p = write(dir.path(), &format!("r{binary}.vtk"), &v.write(None));
        assert_grid(&load_ok(&p), &lat3(), 3);
    }
    let v = Vtk { rectilinear: true, ..Vtk::new(lat2()) };
    let bytes =
        replace(&v.write(None), "X_COORDINATES 5 float\n-1.5 -1 -0.5", "X_COORDINATES 5 float\n-1.5 -1.25 -0.5");
    let p = write(dir.path(), "nonuniform.vtk", &bytes);
    load_err(&p, "the DATASET is not a uniform grid");
    match flowmc::field::loaders::load_any(&p, &Default::default()).unwrap() {
        flowmc::field::loaders::Loaded::Rect(r) => {
            assert_eq!(r.axes[0], vec![-1.5, -1.25, -0.5, 0.0, 0.5]);
            assert_eq!(r.grid.dims, [5, 4, 1, 1]);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn vtk_malformed_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = Vtk { binary: true, ..Vtk::new(lat2()) }.write(None);
    // Cut inside the VECTORS block (240 bytes and a newline).
    let normals = good.windows(7).position(|w| w == b"NORMALS").unwrap();
    let cut = write(d, "cut.vtk", &good[..normals - 50]);
    load_err(&cut, "truncated: expected 240 bytes of data (VECTORS 'velocity'), found 191");
    let ascii = Vtk::new(lat2()).write(None);
    let p = write(d, "pd.vtk", &replace(&ascii, "POINT_DATA 20", "POINT_DATA 21"));
    load_err(&p, "POINT_DATA 21 does not match DIMENSIONS 5 4 1 (20 points)");
    let p = write(d, "ds.vtk", &replace(&ascii, "STRUCTURED_POINTS", "UNSTRUCTURED_GRID"));
    load_err(&p, "unexpected 'DIMENSIONS 5 4 1' in the DATASET header");
    let p = write(d, "ds2.vtk", &replace(&ascii, "STRUCTURED_POINTS", "FIELD_DATA"));
    load_err(&p, "DATASET FIELD_DATA is not supported");
    let p = write(d, "word.vtk", &replace(&ascii, "VECTORS velocity float\n-1", "VECTORS velocity float\nabc"));
    load_err(&p, "expected a number, got 'abc'");
    let p = write(d, "int.vtk", &replace(&ascii, "VECTORS velocity float", "VECTORS velocity int"));
    load_err(&p, "VECTORS 'velocity' has type 'int': float or double needed");
    let mut vals = lat2().values(3);
    nan_first(&mut vals);
    for binary in [false, true] {
        let p = write(d, &format!("nan{binary}.vtk"), &Vtk { binary, ..Vtk::new(lat2()) }.write(Some(vals.clone())));
        load_err(&p, "value NaN at node (0, 0, ...) is not finite");
    }
    for binary in [false, true] {
        let big = Vtk { binary, ..Vtk::new(lat2()) }.write(None);
        let big = replace(&big, "DIMENSIONS 5 4 1", "DIMENSIONS 1000000 1000000 1");
        let big = replace(&big, "POINT_DATA 20", "POINT_DATA 1000000000000");
        let p = write(d, &format!("huge{binary}.vtk"), &big);
        load_err(&p, "truncated: expected");
    }
    let normals = ascii.windows(7).position(|w| w == b"NORMALS").unwrap();
    let p = write(d, "ascii_short.vtk", &ascii[..normals - 30]);
    load_err(&p, "values (VECTORS 'velocity')");
}

// ---------------------------------------------------------------------------
// VTK XML ImageData writer (per "VTK File Formats", XML: binary arrays carry a
// byte-count header, or a zlib block table, in header_type integers).

#[derive(Clone, Copy, PartialEq, Debug)]
enum VtiData {
    Ascii,
    Binary,
    AppendedRaw,
    AppendedBase64,
}

#[derive(Clone, Copy)]
struct Vti {
    data: VtiData,
    big: bool,
    u64: bool,
    zlib: bool,
    double: bool,
    comps: usize,
    named: bool,
    cell: bool,
    lat: Lat,
}

impl Vti {
    fn new(lat: Lat, data: VtiData) -> Vti {
        Vti { data, big: false, u64: false, zlib: false, double: false, comps: 2, named: true, cell: false, lat }
    }

    fn uint(&self, v: usize) -> Vec<u8> {
        match (self.u64, self.big) {
            (false, false) => (v as u32).to_le_bytes().to_vec(),
            (false, true) => (v as u32).to_be_bytes().to_vec(),
            (true, false) => (v as u64).to_le_bytes().to_vec(),
            (true, true) => (v as u64).to_be_bytes().to_vec(),
        }
    }

    /// (header, payload) of one array in binary form.
    fn packed(&self, values: &[f64]) -> (Vec<u8>, Vec<u8>) {
        let raw = pack(values, self.double, self.big);
        if !self.zlib {
            return (self.uint(raw.len()), raw);
        }
        // Small blocks, so there are several and the last is partial.
        let bs = 64;
        let blocks: Vec<&[u8]> = raw.chunks(bs).collect();
        let comp: Vec<Vec<u8>> = blocks.iter().map(|b| zlib(b)).collect();
        let last = raw.len() % bs;
        let mut head = self.uint(blocks.len());
        head.extend(self.uint(bs));
        head.extend(self.uint(last));
        for c in &comp {
            head.extend(self.uint(c.len()));
        }
        (head, comp.concat())
    }

    fn write(&self, vel: Option<Vec<f64>>) -> Vec<u8> {
        let l = self.lat;
        let (pts, vl) = if self.cell { (l.cells(), l.cells()) } else { (l, l) };
        let vel = vel.unwrap_or_else(|| vl.values(self.comps));
        let pressure = vec![1.0; pts.nodes()];
        let ty = if self.double { "Float64" } else { "Float32" };
        let [nx, ny, nz, _] = l.dims;
        // Shift the extent so it does not start at 0: Origin + Spacing * 2.
        let ext_shifted = format!("2 {} 2 {} 2 {}", nx + 1, ny + 1, nz + 1);
        let origin: Vec<f64> = (0..3).map(|a| l.origin[a] - 2.0 * l.spacing[a]).collect();
        let mut xml = String::new();
        xml += "<?xml version=\"1.0\"?>\n";
        xml += &format!(
            "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"{}\" header_type=\"{}\"{}>\n",
            if self.big { "BigEndian" } else { "LittleEndian" },
            if self.u64 { "UInt64" } else { "UInt32" },
            if self.zlib { " compressor=\"vtkZLibDataCompressor\"" } else { "" }
        );
        xml += &format!(
            "  <ImageData WholeExtent=\"{ext_shifted}\" Origin=\"{} {} {}\" Spacing=\"{} {} {}\">\n",
            origin[0], origin[1], origin[2], l.spacing[0], l.spacing[1], l.spacing[2]
        );
        xml += &format!("  <Piece Extent=\"{ext_shifted}\">\n");
        let section = if self.cell { "CellData" } else { "PointData" };
        if self.cell {
            xml += "    <PointData Scalars=\"p\">\n      <DataArray type=\"Float32\" Name=\"p\" format=\"ascii\">";
            xml += &text(&vec![0.0; l.nodes()]);
            xml += "</DataArray>\n    </PointData>\n";
        }
        xml += &format!("    <{section}{}>\n", if self.named { " Vectors=\"velocity\"" } else { "" });
        let mut appended: Vec<u8> = Vec::new();
        for (name, comps, values) in [("pressure", 1, &pressure), ("velocity", self.comps, &vel)] {
            let comps_attr = if comps > 1 { format!(" NumberOfComponents=\"{comps}\"") } else { String::new() };
            let head = format!("      <DataArray type=\"{ty}\" Name=\"{name}\"{comps_attr}");
            match self.data {
                VtiData::Ascii => {
                    xml += &format!("{head} format=\"ascii\">\n{}      </DataArray>\n", text(values));
                }
                VtiData::Binary => {
                    let (h, d) = self.packed(values);
                    // Header and data base64-encoded separately, as VTK writes them.
                    xml += &format!("{head} format=\"binary\">\n        {}{}\n      </DataArray>\n", b64(&h), b64(&d));
                }
                VtiData::AppendedRaw => {
                    xml += &format!("{head} format=\"appended\" offset=\"{}\"/>\n", appended.len());
                    let (h, d) = self.packed(values);
                    appended.extend(h);
                    appended.extend(d);
                }
                VtiData::AppendedBase64 => {
                    xml += &format!("{head} format=\"appended\" offset=\"{}\"/>\n", appended.len());
                    let (h, d) = self.packed(values);
                    appended.extend(b64(&h).bytes());
                    appended.extend(b64(&d).bytes());
                }
            }
        }
        xml += &format!("    </{section}>\n  </Piece>\n  </ImageData>\n");
        let mut out = xml.into_bytes();
        match self.data {
            VtiData::AppendedRaw | VtiData::AppendedBase64 => {
                let enc = if self.data == VtiData::AppendedRaw { "raw" } else { "base64" };
                out.extend(format!("  <AppendedData encoding=\"{enc}\">\n   _").bytes());
                out.extend(appended);
                out.extend(b"\n  </AppendedData>\n");
            }
            _ => {}
        }
        out.extend(b"</VTKFile>\n");
        out
    }
}

#[test]
fn vti_every_encoding_byte_order_header_type_and_compression() {
    let dir = tempfile::tempdir().unwrap();
    let mut n = 0;
    for data in [VtiData::Ascii, VtiData::Binary, VtiData::AppendedRaw, VtiData::AppendedBase64] {
        for big in [false, true] {
            for u64 in [false, true] {
                for zlib in [false, true] {
                    if data == VtiData::Ascii && (big || u64 || zlib) {
                        continue;
                    }
                    for double in [false, true] {
                        let v = Vti { big, u64, zlib, double, ..Vti::new(lat2(), data) };
                        n += 1;
                        let p = write(dir.path(), &format!("f{n}.vti"), &v.write(None));
                        let raw = load(&p).unwrap_or_else(|e| panic!("{data:?} big={big} u64={u64} zlib={zlib}: {e}"));
                        assert_grid(&raw, &lat2(), 2);
                    }
                }
            }
        }
    }
}

#[test]
fn vti_3d_three_components_unnamed_vectors_and_cell_data() {
    let dir = tempfile::tempdir().unwrap();
    for data in [VtiData::Ascii, VtiData::Binary, VtiData::AppendedRaw] {
        let v = Vti { comps: 3, named: false, ..Vti::new(lat3(), data) };
        let p = write(dir.path(), &format!("u{data:?}.vti"), &v.write(None));
        assert_grid(&load_ok(&p), &lat3(), 3);
        let v = Vti { cell: true, ..Vti::new(lat3(), data) };
        let p = write(dir.path(), &format!("c{data:?}.vti"), &v.write(None));
        assert_grid(&load_ok(&p), &lat3().cells(), 2);
    }
}

#[test]
fn vti_malformed_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let raw = Vti::new(lat2(), VtiData::AppendedRaw).write(None);
    // Cut the appended block short but keep the closing tags.
    let close = raw.windows(17).rposition(|w| w == b"\n  </AppendedData").unwrap();
    let cut = [&raw[..close - 50], &raw[close..]].concat();
    // 110 data bytes are left, and the 3 bytes of whitespace before the closing tag.
    load_err(&write(d, "cut.vti", &cut), "truncated: expected 160 bytes of data for DataArray 'velocity', found 113");
    load_err(&write(d, "open.vti", &raw[..raw.len() - 40]), "truncated: the <AppendedData> block is not closed");
    let p = write(d, "ncomp.vti", &replace(&raw, "NumberOfComponents=\"2\"", "NumberOfComponents=\"4\""));
    load_err(&p, "DataArray 'velocity': expected 2 or 3 components, got 4");
    let p = write(d, "extent.vti", &replace(&raw, "WholeExtent=\"2 6 2 5 2 2\"", "WholeExtent=\"2 7 2 5 2 2\""));
    load_err(&p, "Piece Extent");
    let p = write(d, "type.vti", &replace(&raw, "type=\"ImageData\"", "type=\"UnstructuredGrid\""));
    load_err(&p, "VTKFile type 'UnstructuredGrid' is not supported");
    let p = write(d, "vec.vti", &replace(&raw, "Vectors=\"velocity\"", "Vectors=\"wind\""));
    load_err(&p, "PointData Vectors=\"wind\" names no DataArray");
    let ascii = Vti::new(lat2(), VtiData::Ascii).write(None);
    let p = write(d, "xml.vti", &replace(&ascii, "</PointData>", "</Pointdata>"));
    load_err(&p, "XML: ");
    let p = write(d, "extra.vti", &replace(&ascii, "-1 -4.75", "-1 -4.75 7"));
    load_err(&p, "has more than the 40 values expected");
    let mut vals = lat2().values(2);
    nan_first(&mut vals);
    for data in [VtiData::Ascii, VtiData::Binary, VtiData::AppendedRaw] {
        let p = write(d, &format!("nan{data:?}.vti"), &Vti::new(lat2(), data).write(Some(vals.clone())));
        load_err(&p, "value NaN at node (1, 0, ...) is not finite");
    }
    // A huge extent: the byte-count header no longer matches.
    let huge = replace(&raw, "WholeExtent=\"2 6 2 5 2 2\"", "WholeExtent=\"0 999999 0 999999 0 0\"");
    let huge = replace(&huge, "Extent=\"2 6 2 5 2 2\"", "Extent=\"0 999999 0 999999 0 0\"");
    load_err(
        &write(d, "huge.vti", &huge),
        "header says 160 bytes of data for DataArray 'velocity', the grid needs 8000000000000",
    );
    // A zlib block table claiming huge blocks.
    let z = Vti { zlib: true, ..Vti::new(lat2(), VtiData::AppendedRaw) }.write(None);
    let i = appended_start(&z) + velocity_offset(&z);
    let mut bomb = z.clone();
    bomb[i..i + 4].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    load_err(&write(d, "bomb.vti", &bomb), "truncated: the header of 4294967280 compressed blocks");
    let mut bomb = z.clone();
    bomb[i + 4..i + 8].copy_from_slice(&0x7fff_fff0u32.to_le_bytes());
    load_err(&write(d, "bomb2.vti", &bomb), "compressed blocks hold");
    // 160 bytes in 64-byte blocks: 3 blocks, a 24-byte table, then the streams.
    let mut bad = z.clone();
    bad[i + 24] ^= 0xff;
    load_err(&write(d, "zbad.vti", &bad), "zlib data for DataArray 'velocity' is corrupt");
}

/// Where the raw appended bytes start (after the `_`).
fn appended_start(file: &[u8]) -> usize {
    let a = file.windows(13).position(|w| w == b"<AppendedData").unwrap();
    a + file[a..].iter().position(|&b| b == b'_').unwrap() + 1
}

/// The appended offset of the velocity array.
fn velocity_offset(file: &[u8]) -> usize {
    let s = String::from_utf8_lossy(&file[..appended_start(file)]).to_string();
    let v = &s[s.find("Name=\"velocity\"").unwrap()..];
    let o = &v[v.find("offset=\"").unwrap() + 8..];
    o[..o.find('"').unwrap()].parse().unwrap()
}

// ---------------------------------------------------------------------------
// AmiraMesh writer (the layout of the Günther et al. flow archives).

#[derive(Clone, Copy, PartialEq, Debug)]
enum AmMode {
    Ascii,
    Little,
    Big,
}

/// `lattice` sizes, `comps` components, the BoundingBox, the samples.
fn amira(mode: AmMode, lattice: &[usize], comps: usize, bbox: [f64; 6], values: &[f64], labels_first: bool) -> Vec<u8> {
    let magic = match mode {
        AmMode::Ascii => "# AmiraMesh 3D ASCII 2.0",
        AmMode::Little => "# AmiraMesh BINARY-LITTLE-ENDIAN 2.1",
        AmMode::Big => "# AmiraMesh 3D BINARY 2.0",
    };
    let sizes: Vec<String> = lattice.iter().map(|s| s.to_string()).collect();
    let b: Vec<String> = bbox.iter().map(|v| v.to_string()).collect();
    let mut h = format!("{magic}\n\n\ndefine Lattice {}\n\nParameters {{\n", sizes.join(" "));
    h += "    Units {\n        Coordinates \"m\"\n    }\n";
    h += &format!("    Content \"{} float[{comps}], uniform coordinates\",\n", sizes.join("x"));
    h += "    # Bounding Box\n";
    h += &format!("    BoundingBox {},\n    CoordType \"uniform\"\n}}\n\n", b.join(" "));
    let n: usize = lattice.iter().product();
    let (id, labels) = if labels_first { (2, "Lattice { byte Labels } = @1\n") } else { (1, "") };
    h += &format!("{labels}Lattice {{ float[{comps}] Data }} @{id}\n\n# Data section follows\n");
    let mut out = h.into_bytes();
    if labels_first {
        out.extend(b"@1\n");
        match mode {
            AmMode::Ascii => out.extend(text(&vec![7.0; n]).bytes()),
            _ => out.extend(vec![7u8; n]),
        }
        out.push(b'\n');
    }
    out.extend(format!("@{id}\n").bytes());
    match mode {
        AmMode::Ascii => out.extend(text(values).bytes()),
        AmMode::Little => out.extend(pack(values, false, false)),
        AmMode::Big => out.extend(pack(values, false, true)),
    }
    out.push(b'\n');
    out
}

fn am_bbox(l: &Lat, third: [f64; 2]) -> [f64; 6] {
    let b = l.bbox();
    [b[0], b[3], b[1], b[4], third[0], third[1]]
}

#[test]
fn amira_2d_3d_and_time_in_every_encoding() {
    let dir = tempfile::tempdir().unwrap();
    for mode in [AmMode::Ascii, AmMode::Little, AmMode::Big] {
        for labels in [false, true] {
            // 2D steady: two lattice sizes.
            let l = lat2();
            let b = am_bbox(&l, [ORIGIN[2], ORIGIN[2]]);
            let p =
                write(dir.path(), &format!("a{mode:?}{labels}.am"), &amira(mode, &[5, 4], 2, b, &l.values(2), labels));
            assert_grid(&load_ok(&p), &l, 2);
            // 3D: float[3] on three sizes, the third is z.
            let l = lat3();
            let b = am_bbox(&l, [l.bbox()[2], l.bbox()[5]]);
            let p = write(
                dir.path(),
                &format!("b{mode:?}{labels}.am"),
                &amira(mode, &[5, 4, 3], 3, b, &l.values(3), labels),
            );
            assert_grid(&load_ok(&p), &l, 3);
            // 2D unsteady: float[2] on three sizes, the third is time.
            let l = Lat { dims: [5, 4, 1, 3], ..lat2() }.with_z(0.0);
            let b = am_bbox(&l, [10.0, 12.0]);
            let p = write(
                dir.path(),
                &format!("c{mode:?}{labels}.am"),
                &amira(mode, &[5, 4, 3], 2, b, &l.values(2), labels),
            );
            assert_grid(&load_ok(&p), &l, 2);
        }
    }
}

#[test]
fn amira_hxzip_blocks_are_inflated() {
    let dir = tempfile::tempdir().unwrap();
    let l = lat2();
    let z = zlib(&pack(&l.values(2), false, false));
    let plain = amira(AmMode::Little, &[5, 4], 2, am_bbox(&l, [2.0, 2.0]), &[], false);
    let plain = replace(&plain, "Data } @1", &format!("Data }} @1(HxZip,{})", z.len()));
    let bytes = [&plain[..plain.len() - 1], &z, b"\n"].concat();
    assert_grid(&load_ok(&write(dir.path(), "z.am", &bytes)), &l, 2);
}

#[test]
fn amira_malformed_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let l = lat2();
    let b = am_bbox(&l, [2.0, 2.0]);
    let good = amira(AmMode::Little, &[5, 4], 2, b, &l.values(2), false);
    load_err(
        &write(d, "cut.am", &good[..good.len() - 11]),
        "truncated: expected 160 bytes of data (@1, Lattice Data), found 150",
    );
    let p = write(d, "size.am", &replace(&good, "define Lattice 5 4", "define Lattice 5 5"));
    load_err(&p, "truncated: expected 200 bytes of data");
    let p = write(d, "huge.am", &replace(&good, "define Lattice 5 4", "define Lattice 1000000 1000000"));
    load_err(&p, "truncated: expected 8000000000000 bytes of data");
    let p = write(
        d,
        "over.am",
        &replace(&good, "define Lattice 5 4", "define Lattice 100000000000 100000000000 100000000000"),
    );
    load_err(&p, "overflows");
    let p = write(d, "coord.am", &replace(&good, "CoordType \"uniform\"", "CoordType \"rectilinear\""));
    load_err(&p, "CoordType \"rectilinear\" is not supported");
    let p = write(d, "bbox.am", &replace(&good, "BoundingBox", "BoundingBoxes"));
    load_err(&p, "Parameters has no BoundingBox");
    let p = write(d, "type.am", &replace(&good, "{ float[2] Data }", "{ int[2] Data }"));
    load_err(&p, "no Lattice field of float[2]");
    let p = write(d, "rle.am", &replace(&good, "Data } @1", "Data } @1(HxByteRLE,100)"));
    load_err(&p, "HxByteRLE compression is not supported");
    let ascii = amira(AmMode::Ascii, &[5, 4], 2, b, &l.values(2), false);
    let p = write(d, "short.am", &ascii[..ascii.len() - 30]);
    load_err(&p, "of 40 values (@1, Lattice Data)");
    let mut vals = l.values(2);
    nan_first(&mut vals);
    for mode in [AmMode::Ascii, AmMode::Big] {
        let p = write(d, &format!("nan{mode:?}.am"), &amira(mode, &[5, 4], 2, b, &vals, false));
        load_err(&p, "value NaN at node (1, 0, ...) is not finite");
    }
    let p = write(d, "nodata.am", &good[..good.windows(5).position(|w| w == b"# Dat").unwrap()]);
    load_err(&p, "file ends before the data section");
}

// ---------------------------------------------------------------------------
// NumPy writer (per numpy.lib.format: magic, version 1.0, a dict header
// padded to 64 bytes, then the data in C or Fortran order).

#[derive(Clone, Copy, PartialEq, Debug)]
enum Axis {
    X,
    Y,
    Z,
    C,
}

/// An .npy file of `shape` whose axes are `roles`, the value at each index
/// taken from the lattice (unit spacing from 0, as npy files have no
/// coordinates).
fn npy(descr: &str, fortran: bool, shape: &[usize], roles: &[Axis], lat: &Lat, comps: usize) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|s| s.to_string()).collect();
    let mut out = npy_header(descr, fortran, &format!("({},)", dims.join(", ")));
    let values = lat.values(comps);
    let [nx, ny, _, _] = lat.dims;
    let total: usize = shape.iter().product();
    let (double, big) = (descr.ends_with('8'), descr.starts_with('>'));
    let mut storage = Vec::with_capacity(total);
    for flat in 0..total {
        // Multi-index of storage position `flat`.
        let mut idx = vec![0; shape.len()];
        let mut r = flat;
        let order: Vec<usize> = if fortran { (0..shape.len()).collect() } else { (0..shape.len()).rev().collect() };
        for &a in &order {
            idx[a] = r % shape[a];
            r /= shape[a];
        }
        let get = |want: Axis| roles.iter().position(|&q| q == want).map_or(0, |a| idx[a]);
        let (i, j, k, c) = (get(Axis::X), get(Axis::Y), get(Axis::Z), get(Axis::C));
        storage.push(values[((k * ny + j) * nx + i) * comps + c]);
    }
    out.extend(pack(&storage, double, big));
    out
}

/// Magic, version 1.0, and the header dict padded to 64 bytes.
fn npy_header(descr: &str, fortran: bool, shape: &str) -> Vec<u8> {
    let fortran = if fortran { "True" } else { "False" };
    let mut head = format!("{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {shape}, }}").into_bytes();
    while (10 + head.len() + 1) % 64 != 0 {
        head.push(b' ');
    }
    head.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((head.len() as u16).to_le_bytes());
    out.extend(head);
    out
}

fn npy_lat(dims: [usize; 4]) -> Lat {
    Lat { dims, origin: [0.0; 3], spacing: [1.0; 3] }
}

#[test]
fn npy_every_layout_dtype_byte_order_and_memory_order() {
    use Axis::*;
    let dir = tempfile::tempdir().unwrap();
    let mut n = 0;
    for descr in ["<f4", ">f4", "<f8", ">f8"] {
        for fortran in [false, true] {
            let l2 = npy_lat([5, 4, 1, 1]);
            let l3 = npy_lat([5, 4, 3, 1]);
            let cases: [(&[usize], &[Axis], Lat, usize); 5] = [
                (&[4, 5, 2], &[Y, X, C], l2, 2),
                (&[4, 5, 3], &[Y, X, C], l2, 3),
                (&[2, 4, 5], &[C, Y, X], l2, 2),
                (&[3, 4, 5], &[C, Y, X], l2, 3),
                (&[3, 4, 5, 3], &[Z, Y, X, C], l3, 3),
            ];
            for (shape, roles, lat, comps) in cases {
                n += 1;
                let p = write(dir.path(), &format!("a{n}.npy"), &npy(descr, fortran, shape, roles, &lat, comps));
                let raw = load(&p).unwrap_or_else(|e| panic!("{descr} fortran={fortran} {shape:?}: {e}"));
                assert_grid(&raw, &lat, comps);
            }
        }
    }
}

#[test]
fn npy_malformed_files_are_refused_with_the_reason() {
    use Axis::*;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let l = npy_lat([5, 4, 1, 1]);
    let good = npy("<f4", false, &[4, 5, 2], &[Y, X, C], &l, 2);
    load_err(&write(d, "cut.npy", &good[..good.len() - 7]), "truncated: expected 160 bytes of data, found 153");
    let p = write(d, "shape.npy", &replace(&good, "(4, 5, 2,)", "(4, 5, 4,)"));
    load_err(&p, "shape [4, 5, 4]: expected (H, W, 2|3)");
    let p = write(d, "dtype.npy", &replace(&good, "<f4", "<i4"));
    load_err(&p, "dtype '<i4': float32 or float64 needed");
    let data = &good[good.len() - 160..];
    let huge = [npy_header("<f4", false, "(1000000, 1000000, 2)"), data.to_vec()].concat();
    load_err(&write(d, "huge.npy", &huge), "truncated: expected 8000000000000 bytes of data, found 160");
    let over = [npy_header("<f4", false, "(100000000000, 100000000000, 2)"), data.to_vec()].concat();
    load_err(&write(d, "over.npy", &over), "overflows");
    let mut head = good.clone();
    head[8..10].copy_from_slice(&60000u16.to_le_bytes());
    load_err(&write(d, "head.npy", &head), "truncated: the header claims 60000 bytes");
    let deep =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {}4, 5, 2{}, }}", "(".repeat(50), ")".repeat(50));
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((deep.len() as u16).to_le_bytes());
    bytes.extend(deep.bytes());
    load_err(&write(d, "deep.npy", &bytes), "bad header: shape is not a tuple of sizes");
    let p = write(d, "bad.npy", &replace(&good, "'fortran_order'", "'fortran_ordr' "));
    load_err(&p, "bad header: unknown key 'fortran_ordr'");
    let p = write(d, "struct.npy", &replace(&good, "'<f4'", "[('a', '<f4')]"));
    load_err(&p, "structured dtypes are not supported");
    let mut nan = good.clone();
    let at = nan.len() - 160 + 8;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    load_err(&write(d, "nan.npy", &nan), "value NaN at node (1, 0, ...) is not finite");
}

// ---------------------------------------------------------------------------
// NRRD writer (per Teem's "Definition of NRRD File Format").

#[derive(Clone, Copy, PartialEq, Debug)]
enum Geometry {
    SpaceDirections,
    SpacingsNode,
    MinsMaxsCell,
}

#[derive(Clone, Copy)]
struct Nrrd {
    encoding: &'static str,
    big: bool,
    double: bool,
    geometry: Geometry,
    detached: bool,
    time: bool,
    lat: Lat,
    comps: usize,
}

impl Nrrd {
    fn new(lat: Lat) -> Nrrd {
        Nrrd {
            encoding: "raw",
            big: false,
            double: false,
            geometry: Geometry::SpaceDirections,
            detached: false,
            time: false,
            lat,
            comps: 2,
        }
    }

    /// (header file, data file) contents; the data file is empty when attached.
    fn write(&self, name: &str, vals: Option<Vec<f64>>) -> (Vec<u8>, Vec<u8>) {
        let l = self.lat;
        let [nx, ny, nz, nt] = l.dims;
        let (o, s) = (l.origin, l.spacing);
        let three = nz > 1 || nt > 1;
        let mut h = String::from("NRRD0004\n# flowmc loader test\n");
        h += &format!("type: {}\n", if self.double { "double" } else { "float" });
        h += &format!("dimension: {}\n", if three { 4 } else { 3 });
        if three {
            h += &format!("sizes: {} {nx} {ny} {}\n", self.comps, if self.time { nt } else { nz });
            h += &format!("kinds: {}-vector domain domain {}\n", self.comps, if self.time { "time" } else { "domain" });
        } else {
            h += &format!("sizes: {} {nx} {ny}\n", self.comps);
        }
        let sd = if three && !self.time { 3 } else { 2 };
        match self.geometry {
            Geometry::SpaceDirections => {
                h += &format!("space dimension: {sd}\n");
                if sd == 3 {
                    h += &format!("space directions: none ({},0,0) (0,{},0) (0, 0, {})\n", s[0], s[1], s[2]);
                    h += &format!("space origin: ({},{},{})\n", o[0], o[1], o[2]);
                } else {
                    let extra = if self.time { " none" } else { "" };
                    h += &format!("space directions: none ({},0) (0,{}){extra}\n", s[0], s[1]);
                    h += &format!("space origin: ({}, {})\n", o[0], o[1]);
                }
            }
            Geometry::SpacingsNode => {
                let n = if three { " 1" } else { "" };
                h += &format!(
                    "spacings: nan {} {}{}\n",
                    s[0],
                    s[1],
                    if three && !self.time { format!(" {}", s[2]) } else { n.into() }
                );
                h += &format!(
                    "axis mins: nan {} {}{}\n",
                    o[0],
                    o[1],
                    if three && !self.time { format!(" {}", o[2]) } else { n.into() }
                );
                h += &format!("centers: ??? node node{}\n", if three { " node" } else { "" });
            }
            Geometry::MinsMaxsCell => {
                // Cell centring: the mins/maxs are cell edges, half a spacing out.
                let b = l.bbox();
                let lo: Vec<f64> = (0..3).map(|a| b[a] - 0.5 * s[a]).collect();
                let hi: Vec<f64> = (0..3).map(|a| b[a + 3] + 0.5 * s[a]).collect();
                let (zl, zh) = if three && !self.time {
                    (format!(" {}", lo[2]), format!(" {}", hi[2]))
                } else if three {
                    (" 0".into(), " 1".into())
                } else {
                    (String::new(), String::new())
                };
                h += &format!("axis mins: nan {} {}{zl}\naxis maxs: nan {} {}{zh}\n", lo[0], lo[1], hi[0], hi[1]);
            }
        }
        h += "# a comment\nmy key:=my value: with colon\n";
        if self.encoding != "ascii" {
            h += &format!("endian: {}\n", if self.big { "big" } else { "little" });
        }
        h += &format!("encoding: {}\n", self.encoding);
        let values = vals.unwrap_or_else(|| l.values(self.comps));
        let data = match self.encoding {
            "raw" => pack(&values, self.double, self.big),
            "gzip" | "gz" => gzip(&pack(&values, self.double, self.big)),
            _ => text(&values).into_bytes(),
        };
        if self.detached {
            h += &format!("data file: {name}.raw\n");
            (h.into_bytes(), data)
        } else {
            h += "\n";
            let mut out = h.into_bytes();
            out.extend(data);
            (out, Vec::new())
        }
    }

    fn save(&self, dir: &Path, name: &str, vals: Option<Vec<f64>>) -> PathBuf {
        let (head, data) = self.write(name, vals);
        if self.detached {
            write(dir, &format!("{name}.raw"), &data);
            write(dir, &format!("{name}.nhdr"), &head)
        } else {
            write(dir, &format!("{name}.nrrd"), &head)
        }
    }
}

#[test]
fn nrrd_every_encoding_byte_order_geometry_attached_and_detached() {
    let dir = tempfile::tempdir().unwrap();
    let mut n = 0;
    for encoding in ["raw", "gzip", "gz", "ascii"] {
        for big in [false, true] {
            for double in [false, true] {
                for geometry in [Geometry::SpaceDirections, Geometry::SpacingsNode, Geometry::MinsMaxsCell] {
                    for detached in [false, true] {
                        n += 1;
                        let v = Nrrd { encoding, big, double, geometry, detached, ..Nrrd::new(lat2()) };
                        let p = v.save(dir.path(), &format!("n{n}"), None);
                        let raw = load(&p)
                            .unwrap_or_else(|e| panic!("{encoding} big={big} {geometry:?} detached={detached}: {e}"));
                        // 2D NRRD has no z coordinate: z is 0.
                        assert_grid(&raw, &lat2().with_z(0.0), 2);
                    }
                }
            }
        }
    }
}

#[test]
fn nrrd_3d_and_time_axes() {
    let dir = tempfile::tempdir().unwrap();
    for geometry in [Geometry::SpaceDirections, Geometry::SpacingsNode, Geometry::MinsMaxsCell] {
        for encoding in ["raw", "gzip", "ascii"] {
            let v = Nrrd { encoding, geometry, comps: 3, ..Nrrd::new(lat3()) };
            let p = v.save(dir.path(), &format!("z{geometry:?}{encoding}"), None);
            assert_grid(&load_ok(&p), &lat3(), 3);
            let lt = Lat { dims: [5, 4, 1, 3], ..lat2() }.with_z(0.0);
            let v = Nrrd { encoding, geometry, time: true, ..Nrrd::new(lt) };
            let p = v.save(dir.path(), &format!("t{geometry:?}{encoding}"), None);
            assert_grid(&load_ok(&p), &lt, 2);
        }
    }
}

#[test]
fn nrrd_malformed_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (good, _) = Nrrd::new(lat2()).write("x", None);
    load_err(&write(d, "cut.nrrd", &good[..good.len() - 9]), "truncated: expected 160 bytes of data, found 151");
    let (gz, _) = Nrrd { encoding: "gzip", ..Nrrd::new(lat2()) }.write("x", None);
    load_err(&write(d, "gzcut.nrrd", &gz[..gz.len() - 20]), "gzip data");
    let p = write(d, "comps.nrrd", &replace(&good, "sizes: 2 5 4", "sizes: 4 5 4"));
    load_err(&p, "expected 2 or 3 components on the first axis, got 4");
    let p = write(d, "count.nrrd", &replace(&good, "sizes: 2 5 4", "sizes: 2 5 4 1"));
    load_err(&p, "4 values for dimension 3");
    let p = write(d, "kind.nrrd", &replace(&good, "dimension: 3", "dimension: 3\nkinds: domain 2-vector domain"));
    load_err(&p, "the components must be the first axis");
    let p = write(d, "type.nrrd", &replace(&good, "type: float", "type: short"));
    load_err(&p, "type 'short': float or double needed");
    let p = write(d, "enc.nrrd", &replace(&good, "encoding: raw", "encoding: bzip2"));
    load_err(&p, "encoding 'bzip2' is not supported");
    let p = write(d, "rot.nrrd", &replace(&good, "(0.5,0)", "(0.5,0.1)"));
    load_err(&p, "space directions are not axis-aligned");
    let p = write(d, "noend.nrrd", &replace(&good, "endian: little\n", ""));
    load_err(&p, "no 'endian:' field");
    let p = write(d, "twice.nrrd", &replace(&good, "type: float", "type: float\ntype: double"));
    load_err(&p, "field 'type' given again (first on line 3)");
    let p = write(d, "huge.nrrd", &replace(&good, "sizes: 2 5 4", "sizes: 2 1000000 1000000"));
    load_err(&p, "truncated: expected 8000000000000 bytes of data");
    let p = write(d, "gzhuge.nrrd", &replace(&gz, "sizes: 2 5 4", "sizes: 2 1000000 1000000"));
    load_err(&p, "header claims 8000000000000 bytes of data, more than");
    let p = write(d, "over.nrrd", &replace(&good, "sizes: 2 5 4", "sizes: 2 100000000000 100000000000"));
    load_err(&p, "overflows");
    let (head, _) = Nrrd { detached: true, ..Nrrd::new(lat2()) }.write("gone", None);
    let p = write(d, "gone.nhdr", &head);
    load_err(&p, "data file '");
    let mut vals = lat2().values(2);
    nan_first(&mut vals);
    for encoding in ["raw", "gzip", "ascii"] {
        let p = Nrrd { encoding, ..Nrrd::new(lat2()) }.save(d, &format!("nan{encoding}"), Some(vals.clone()));
        load_err(&p, "value NaN at node (1, 0, ...) is not finite");
    }
}

// ---------------------------------------------------------------------------
// Files that are not what their name says.

#[test]
fn unknown_missing_and_garbage_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let p = write(d, "f.xyz", b"1 2 3");
    load_err(&p, "unknown format '.xyz' (supported: .vtk, .vti, .am, .npy, .nrrd, .nhdr)");
    load_err(&write(d, "noext", b"1 2 3"), "no file extension");
    for ext in ["vtk", "vti", "am", "npy", "nrrd", "nhdr"] {
        load_err(&d.join(format!("missing.{ext}")), "cannot read");
        let garbage: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8 | 0x80).collect();
        let e = load_err(&write(d, &format!("garbage.{ext}"), &garbage), "not a");
        assert!(e.len() < 400, "message too long: {e}");
        load_err(&write(d, &format!("empty.{ext}"), b""), "not a");
    }
    // Upper-case extensions are fine.
    let v = Vtk::new(lat2()).write(None);
    assert_grid(&load_ok(&write(d, "UPPER.VTK", &v)), &lat2(), 3);
}

// ---------------------------------------------------------------------------
// The sample files of scripts/make_sample_data.py.

#[test]
fn sample_double_gyre_files_agree_and_match_the_formula() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/data");
    let names = ["double_gyre.vtk", "double_gyre.vti", "double_gyre.am", "double_gyre.npy", "double_gyre.nrrd"];
    let grids: Vec<RawGrid> = names.iter().map(|n| load_ok(&data.join(n))).collect();
    let (nx, ny) = (128, 64);
    let gyre = |x: f64, y: f64| {
        let (pi, a) = (std::f64::consts::PI, 0.1);
        [-pi * a * (pi * x).sin() * (pi * y).cos(), pi * a * (pi * x).cos() * (pi * y).sin()]
    };
    for (g, name) in grids.iter().zip(names) {
        assert_eq!(g.dims, [nx, ny, 1, 1], "{name}");
        let want =
            if name.ends_with(".npy") { [0.0, 0.0, 0.0, 127.0, 63.0, 0.0] } else { [0.0, 0.0, 0.0, 2.0, 1.0, 0.0] };
        for (a, b) in g.bbox.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{name}: bbox {:?}", g.bbox);
        }
        for (i, j) in [(0, 0), (17, 5), (64, 32), (100, 60), (127, 63)] {
            let n = j * nx + i;
            let c = g.components;
            let uv = [g.data[n * c], g.data[n * c + 1]];
            let f = gyre(2.0 * i as f64 / 127.0, j as f64 / 63.0);
            for k in 0..2 {
                assert!((uv[k] as f64 - f[k]).abs() < 1e-6, "{name} node ({i}, {j}): {uv:?} vs {f:?}");
            }
            // Every file holds the same f32 values.
            let g0 = &grids[0];
            assert_eq!(uv, [g0.data[n * 3], g0.data[n * 3 + 1]], "{name} node ({i}, {j})");
        }
        if g.components == 3 {
            assert!(g.data.chunks(3).all(|v| v[2] == 0.0), "{name}: w must be 0");
        }
    }
    // All nodes agree, not only the probes.
    for (g, name) in grids.iter().zip(names).skip(1) {
        let c = g.components;
        for n in 0..nx * ny {
            assert_eq!(
                [g.data[n * c], g.data[n * c + 1]],
                [grids[0].data[n * 3], grids[0].data[n * 3 + 1]],
                "{name} node {n}"
            );
        }
    }
}

/// Random damage to valid files of every format (byte flips, cuts, huge or
/// negative numbers spliced into headers, repeated and dropped chunks) must
/// give an error naming the file, or a grid, never a panic.
#[test]
fn mutated_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut seeds: Vec<(String, Vec<u8>)> = Vec::new();
    seeds.push(("a.vtk".into(), Vtk::new(lat3()).write(None)));
    seeds.push(("b.vtk".into(), Vtk { binary: true, kind: VtkKind::Field2, ..Vtk::new(lat2()) }.write(None)));
    seeds.push(("c.vtk".into(), Vtk { binary: true, rectilinear: true, ..Vtk::new(lat3()) }.write(None)));
    for data in [VtiData::Ascii, VtiData::Binary, VtiData::AppendedRaw, VtiData::AppendedBase64] {
        seeds.push((
            format!("{data:?}.vti"),
            Vti { zlib: data != VtiData::Ascii, ..Vti::new(lat2(), data) }.write(None),
        ));
        seeds.push((format!("{data:?}u.vti"), Vti::new(lat3(), data).write(None)));
    }
    seeds
        .push(("a.am".into(), amira(AmMode::Ascii, &[5, 4], 2, am_bbox(&lat2(), [0.0, 0.0]), &lat2().values(2), true)));
    seeds.push((
        "b.am".into(),
        amira(
            AmMode::Little,
            &[5, 4, 3],
            2,
            am_bbox(&lat2(), [0.0, 0.0]),
            &Lat { dims: [5, 4, 1, 3], ..lat2() }.values(2),
            true,
        ),
    ));
    seeds.push((
        "a.npy".into(),
        npy("<f4", true, &[3, 4, 5, 3], &[Axis::Z, Axis::Y, Axis::X, Axis::C], &npy_lat([5, 4, 3, 1]), 3),
    ));
    for enc in ["raw", "gzip", "ascii"] {
        seeds.push((
            format!("{enc}.nrrd"),
            Nrrd { encoding: enc, geometry: Geometry::MinsMaxsCell, ..Nrrd::new(lat2()) }.write("x", None).0,
        ));
        seeds.push((format!("{enc}3.nrrd"), Nrrd { encoding: enc, comps: 3, ..Nrrd::new(lat3()) }.write("x", None).0));
    }
    let mut rng = 0x9E3779B97F4A7C15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let iters = 300;
    let mut panics = Vec::new();
    for (name, seed) in &seeds {
        for it in 0..iters {
            let mut b = seed.clone();
            let muts = 1 + next() % 4;
            for _ in 0..muts {
                if b.is_empty() {
                    break;
                }
                let at = (next() as usize) % b.len();
                match next() % 7 {
                    0 => b[at] = next() as u8,
                    1 => b.truncate(at),
                    2 => {
                        let big = ["9999999999", "4294967295", "18446744073709551615", "-1", "0", "1e308", "nan", "-7"]
                            [(next() % 8) as usize];
                        let end = (at + 1 + (next() as usize) % 4).min(b.len());
                        b.splice(at..end, big.bytes());
                    }
                    3 => {
                        let end = (at + (next() as usize) % 64).min(b.len());
                        let chunk = b[at..end].to_vec();
                        let to = (next() as usize) % b.len();
                        b.splice(to..to, chunk);
                    }
                    4 => {
                        let end = (at + (next() as usize) % 16).min(b.len());
                        b.drain(at..end);
                    }
                    5 => b[at] = b" \n\r\t0123456789.-+eE(),{}[]:=@_\"'<>/"[(next() % 34) as usize],
                    _ => b[at] ^= 1 << (next() % 8),
                }
            }
            let p = d.join(format!("f{it}_{name}"));
            std::fs::write(&p, &b).unwrap();
            match std::panic::catch_unwind(|| load(&p)) {
                Err(_) => {
                    // Keep the file for a regression test.
                    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("panic-{}-{name}", panics.len()));
                    std::fs::write(&out, &b).unwrap();
                    panics.push(out.display().to_string());
                }
                Ok(Ok(_)) => {}
                Ok(Err(e)) => {
                    let e = e.to_string();
                    assert!(e.starts_with(&p.display().to_string()), "{e}");
                    assert!(e.len() < 600, "long message: {e}");
                }
            }
            let _ = std::fs::remove_file(&p);
        }
    }
    assert!(panics.is_empty(), "loaders panicked on: {panics:?}");
}

// ---------------------------------------------------------------------------
// Arrays a solver indexed [ix, iy]: `[field] layout = "xy"`, and the warning
// sign (divergence / vorticity) when they are read the other way.

#[test]
fn npy_layout_xy_reads_solver_arrays_and_the_ratio_tells_a_transposed_read() {
    use flowmc::field::{FieldSpec, divergence_ratio};
    let dir = tempfile::tempdir().unwrap();
    // Two convection cells, ψ = sin(πx) sin(πy) on [0, 2] x [0, 1]
    // (u = -∂ψ/∂y, v = ∂ψ/∂x: divergence-free), stored as a[ix, iy, c]
    // (41 x 21 x 2), as a solver indexing [ix, iy] writes it.
    let (nx, ny) = (41usize, 21usize);
    let pi = std::f64::consts::PI;
    let mut bytes = npy_header("<f4", false, &format!("({nx}, {ny}, 2)"));
    for i in 0..nx {
        for j in 0..ny {
            let (x, y) = (2.0 * i as f64 / (nx - 1) as f64, j as f64 / (ny - 1) as f64);
            let u = -(pi * x).sin() * (pi * y).cos();
            let v = (pi * x).cos() * (pi * y).sin();
            bytes.extend((u as f32).to_le_bytes());
            bytes.extend((v as f32).to_le_bytes());
        }
    }
    let p = write(dir.path(), "solver.npy", &bytes);
    let spec = |transpose| FieldSpec::File {
        path: p.clone(),
        slice: None,
        time: 0,
        domain: Some(flowmc::field::Domain::new(0.0, 0.0, 2.0, 1.0)),
        vectors: None,
        transpose,
        level: 0,
    };
    let right = flowmc::field::spec::build(&spec(true)).unwrap();
    assert_eq!(right.resolution(), Some([nx, ny]));
    let q = glam::DVec2::new(0.5, 0.25);
    let v = right.sample(q).unwrap();
    let want = glam::DVec2::new(-(pi * 0.5).sin() * (pi * 0.25).cos(), (pi * 0.5).cos() * (pi * 0.25).sin());
    assert!((v - want).length() < 2e-2, "{v} vs {want}");
    let r = divergence_ratio(right.as_ref()).unwrap();
    assert!(r < 0.05, "divergence / vorticity as meant: {r}");
    // Read as [j, i] (the default) the same array gives a 21 x 41 field whose
    // shear reads as divergence.
    let wrong = flowmc::field::spec::build(&spec(false)).unwrap();
    assert_eq!(wrong.resolution(), Some([ny, nx]));
    let r = divergence_ratio(wrong.as_ref()).unwrap();
    assert!(r > flowmc::field::TRANSPOSED_RATIO, "divergence / vorticity read transposed: {r}");
    // The key: only "yx" or "xy", only for .npy.
    let scene = |body: &str| {
        let s = dir.path().join("s.toml");
        std::fs::write(&s, body).unwrap();
        flowmc::scene::load_scene(&s, &Default::default()).err().unwrap_or_default()
    };
    assert!(scene("[field]\nfile = \"solver.npy\"\nlayout = \"ij\"\n").contains("layout: expected \"yx\""));
    assert!(scene("[field]\nfile = \"f.vti\"\nlayout = \"xy\"\n").contains("layout: only for .npy files"));
    assert_eq!(scene("[field]\nfile = \"solver.npy\"\nlayout = \"xy\"\ndomain = [0, 0, 2, 1]\n"), "");
}
