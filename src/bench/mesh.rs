//! `flowmc bench mesh`: what a mesh costs placement against a uniform grid
//! of the same resolution. The scene's field is sampled at N × M nodes over
//! its domain (N given, M from the domain's aspect) three ways: at the nodes
//! of a uniform grid (bilinear [`Grid`]), and at the nodes of the same
//! lattice jittered by up to ±0.35 of a cell (fixed seed), as quads and as
//! triangles with a random diagonal per quad ([`Mesh`]). Each is placed
//! with the scene's `[streamlines]` settings (topology and placement, best
//! of `repeat`), and its raw point queries are timed on 10^6 points. With
//! `file`, that mesh file is also loaded (read + index) and placed. Figures
//! are printed, never asserted.

use std::time::Instant;

use glam::DVec2;
use serde::Serialize;

use crate::field::{Domain, Grid, Mesh, RawMesh, VectorField};
use crate::rng::rand4;

#[derive(Clone, Debug, Serialize)]
pub struct MeshBenchOptions {
    pub scene: std::path::PathBuf,
    /// Nodes along x.
    pub nodes: usize,
    pub repeat: usize,
    /// A mesh file to load and place too (the scene's streamline settings).
    pub file: Option<std::path::PathBuf>,
}

#[derive(Debug, Serialize)]
pub struct MeshRow {
    pub kind: String,
    pub nodes: usize,
    pub cells: usize,
    /// Reading the file (file rows only).
    pub read_s: Option<f64>,
    /// Building the field: the grid, or the mesh's point location.
    pub build_s: f64,
    pub topology_s: f64,
    pub placement_s: f64,
    pub lines: usize,
    /// Total streamline length, in domain widths.
    pub length: f64,
    /// Point queries per second (millions), uniform points of the domain.
    pub query_mps: f64,
    /// Mean bin entries per bin (meshes).
    pub bin_load: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct MeshBench {
    pub options: MeshBenchOptions,
    pub domain: Domain,
    pub rows: Vec<MeshRow>,
}

impl MeshBench {
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "placement on meshes against a uniform grid: {} ({} nodes along x), best of {}\n",
            self.options.scene.display(),
            self.options.nodes,
            self.options.repeat
        );
        s += &format!(
            "{:<22} {:>9} {:>9} {:>8} {:>8} {:>9} {:>10} {:>6} {:>8} {:>9} {:>7}\n",
            "field", "nodes", "cells", "read s", "build s", "topo s", "place s", "lines", "length", "Mq/s", "x grid"
        );
        let base = self.rows.first().map(|r| r.topology_s + r.placement_s).unwrap_or(1.0);
        for r in &self.rows {
            s += &format!(
                "{:<22} {:>9} {:>9} {:>8} {:>8.3} {:>9.3} {:>10.3} {:>6} {:>8.1} {:>9.2} {:>7.2}\n",
                r.kind,
                r.nodes,
                r.cells,
                r.read_s.map_or("-".to_string(), |t| format!("{t:.3}")),
                r.build_s,
                r.topology_s,
                r.placement_s,
                r.lines,
                r.length,
                r.query_mps,
                (r.topology_s + r.placement_s) / base
            );
        }
        s += "x grid: (topology + placement) over the uniform grid's\n";
        s
    }
}

/// What a row measures besides the placement.
struct Built<'a> {
    kind: String,
    field: &'a dyn VectorField,
    nodes: usize,
    cells: usize,
    read_s: Option<f64>,
    build_s: f64,
    bin_load: Option<f64>,
}

impl<'a> Built<'a> {
    fn new(
        kind: &str,
        field: &'a dyn VectorField,
        nodes: usize,
        cells: usize,
        read_s: Option<f64>,
        build_s: f64,
        bin_load: Option<f64>,
    ) -> Built<'a> {
        Built { kind: kind.to_string(), field, nodes, cells, read_s, build_s, bin_load }
    }
}

/// Topology + placement, best of `repeat`, and the query rate.
fn measure(b: Built, params: &crate::streamlines::StreamlineParams, repeat: usize) -> MeshRow {
    let mut best = (f64::INFINITY, f64::INFINITY, 0, 0.0);
    for _ in 0..repeat.max(1) {
        let (lines, [topo, place]) = crate::streamlines::compute_timed(b.field, params);
        if topo + place < best.0 + best.1 {
            let w = lines.domain.width();
            best = (topo, place, lines.lines.len(), lines.lines.iter().map(|l| l.length()).sum::<f64>() / w);
        }
    }
    let d = b.field.domain();
    let n: u32 = std::env::var("FLOWMC_BENCH_QUERIES").ok().and_then(|v| v.parse().ok()).unwrap_or(1_000_000);
    let t = Instant::now();
    let mut found = 0usize;
    for k in 0..n {
        let r = rand4(0x6d65_7368, k, 0, 0);
        let p = d.min() + DVec2::new(d.width() * r[0] as f64, d.height() * r[1] as f64);
        found += b.field.sample(p).is_some() as usize;
    }
    let query_mps = n as f64 / t.elapsed().as_secs_f64() / 1e6;
    log::debug!("{}: {found} of {n} queries inside", b.kind);
    MeshRow {
        kind: b.kind,
        nodes: b.nodes,
        cells: b.cells,
        read_s: b.read_s,
        build_s: b.build_s,
        topology_s: best.0,
        placement_s: best.1,
        lines: best.2,
        length: best.3,
        query_mps,
        bin_load: b.bin_load,
    }
}

/// The lattice jittered (interior nodes), as quads or triangles, with the field's values.
fn jittered(field: &dyn VectorField, d: Domain, nx: usize, ny: usize, triangles: bool) -> RawMesh {
    let (hx, hy) = (d.width() / (nx - 1) as f64, d.height() / (ny - 1) as f64);
    let mut m = RawMesh { components: 2, offsets: vec![0], ..Default::default() };
    for j in 0..ny {
        for i in 0..nx {
            let r = rand4(0x6a69_7474, (j * nx + i) as u32, 0, 0);
            let interior = i > 0 && j > 0 && i + 1 < nx && j + 1 < ny;
            let s = if interior { 0.7 } else { 0.0 };
            let p = DVec2::new(
                d.xmin + hx * (i as f64 + s * (r[0] as f64 - 0.5)),
                d.ymin + hy * (j as f64 + s * (r[1] as f64 - 0.5)),
            );
            let v = field.sample(p).unwrap_or(DVec2::ZERO);
            m.points.push([p.x, p.y, 0.0]);
            m.vectors.push([v.x, v.y, 0.0]);
        }
    }
    let id = |i: usize, j: usize| (j * nx + i) as u32;
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            if triangles {
                let flip = rand4(0x6469_6167, (j * nx + i) as u32, 0, 0)[2] < 0.5;
                let t = if flip {
                    [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                } else {
                    [[q[0], q[1], q[3]], [q[1], q[2], q[3]]]
                };
                for t in t {
                    m.corners.extend(t);
                    m.offsets.push(m.corners.len());
                }
            } else {
                m.corners.extend(q);
                m.offsets.push(m.corners.len());
            }
        }
    }
    m
}

pub fn run(o: &MeshBenchOptions) -> Result<MeshBench, crate::Error> {
    let job = crate::scene::load_scene(&o.scene, &Default::default()).map_err(crate::Error::Input)?;
    let spec = job
        .field
        .clone()
        .ok_or_else(|| crate::Error::Input(format!("{}: the scene has no field", o.scene.display())))?;
    let field = crate::job::field::build_field_of(&job, &spec)?;
    let d = field.domain();
    let nx = o.nodes.max(3);
    let ny = ((nx - 1) as f64 * d.height() / d.width()).round().max(2.0) as usize + 1;
    let params = &job.streamlines;
    let mut rows = Vec::new();
    // The uniform grid.
    let t = Instant::now();
    let nodes: Vec<DVec2> = (0..nx * ny)
        .map(|k| {
            let p = d.min()
                + DVec2::new(
                    d.width() * (k % nx) as f64 / (nx - 1) as f64,
                    d.height() * (k / nx) as f64 / (ny - 1) as f64,
                );
            field.sample(p).unwrap_or(DVec2::ZERO)
        })
        .collect();
    let grid = Grid::new(nx, ny, d, nodes).map_err(crate::Error::Input)?;
    let build_s = t.elapsed().as_secs_f64();
    let nodes = nx * ny;
    rows.push(measure(
        Built::new("uniform grid", &grid, nodes, (nx - 1) * (ny - 1), None, build_s, None),
        params,
        o.repeat,
    ));
    let path = std::path::Path::new("bench-mesh");
    for (kind, tris) in [("jittered quads", false), ("jittered triangles", true)] {
        let raw = jittered(field.as_ref(), d, nx, ny, tris);
        let t = Instant::now();
        let mesh = Mesh::new(path, raw).map_err(|e| crate::Error::Input(e.to_string()))?;
        let build_s = t.elapsed().as_secs_f64();
        rows.push(measure(
            Built::new(kind, &mesh, nodes, mesh.cell_count, None, build_s, Some(mesh.bin_load())),
            params,
            o.repeat,
        ));
    }
    if let Some(file) = &o.file {
        let t = Instant::now();
        let loaded = crate::field::loaders::load_any(file, &Default::default())
            .map_err(|e| crate::Error::Input(e.to_string()))?;
        let read_s = t.elapsed().as_secs_f64();
        let crate::field::loaders::Loaded::Mesh(raw) = loaded else {
            return Err(crate::Error::Input(format!("{}: not a mesh file", file.display())));
        };
        let n = raw.points.len();
        let t = Instant::now();
        let mesh = Mesh::new(file, raw).map_err(|e| crate::Error::Input(e.to_string()))?;
        let build_s = t.elapsed().as_secs_f64();
        let name = file.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        let row = measure(
            Built::new(&name, &mesh, n, mesh.cell_count, Some(read_s), build_s, Some(mesh.bin_load())),
            params,
            o.repeat,
        );
        rows.push(row);
    }
    Ok(MeshBench { options: o.clone(), domain: d, rows })
}
