//! Field file loaders: [`load_any`] picks the format by the file's extension
//! and returns what the file holds: a checked [`RawGrid`](super::RawGrid)
//! (uniform, node-centred, x fastest, components interleaved), a
//! rectilinear grid ([`RawRect`]) or a mesh ([`RawMesh`]); [`load`] is the
//! uniform grids alone. One module per format, so each parser can follow
//! its own specification closely: VTK legacy (`.vtk`), VTK XML ImageData
//! (`.vti`), AmiraMesh (`.am`, the format of the public flow-data archives of
//! Günther et al.), NumPy (`.npy`) and NRRD (`.nrrd`, `.nhdr`). Every loader
//! ends with `RawGrid::check`, and every error names the file and the
//! problem; no input makes a loader panic or allocate more than the file
//! could hold (see `common`).

mod amira;
mod cells;
mod common;
mod netcdf;
pub mod npy;
mod nrrd;
mod vti;
mod vtk;
mod vtkxml;

use std::path::Path;

use glam::DVec2;

use super::grid::RawRect;
use super::{FieldError, RawGrid, RawMesh, SliceAxis};

/// The extensions [`load`] understands, as listed in errors.
pub(crate) const SUPPORTED: &str = ".vtk, .vti, .am, .npy, .nrrd, .nhdr";

/// The extensions [`load_any`] understands.
pub(crate) const SUPPORTED_ANY: &str = ".vtk, .vti, .vtr, .vts, .vtu, .vtp, .vtm, .nc, .am, .npy, .nrrd, .nhdr";

/// What a `[field] file` table asks of the loader besides the path.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Options {
    /// `[field] vectors`: the array to read, by name.
    pub vectors: Option<String>,
    /// `[field] slice`, for 3D structured data read as a mesh.
    pub slice: Option<(SliceAxis, f64)>,
    /// `[field] time`.
    pub time: usize,
    /// `[field] level`: NetCDF, the index along the leading dimensions that
    /// are not time (depth, level).
    pub level: usize,
}

/// What a field file holds.
#[derive(Clone, Debug)]
pub enum Loaded {
    Grid(RawGrid),
    Rect(RawRect),
    Mesh(RawMesh),
}

/// Loads any field file, the format chosen by its extension.
pub fn load_any(path: &Path, opts: &Options) -> Result<Loaded, FieldError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("vti" | "vtr" | "vts" | "vtu" | "vtp" | "vtm") => one_step(path, opts, vtkxml::load(path, opts)?),
        Some("nc" | "nc4" | "cdf" | "netcdf") => netcdf::load(path, opts),
        Some("vtk" | "am" | "npy" | "nrrd" | "nhdr") if opts.vectors.is_some() && ext.as_deref() != Some("vtk") => Err(
            FieldError::file(path, "[field] vectors: this format holds one unnamed array (vectors is for VTK files)"),
        ),
        Some("vtk") => one_step(path, opts, vtk::load_any(path, opts)?),
        Some(_) | None => load(path).map(Loaded::Grid).map_err(|e| match e {
            FieldError::File { path, message } => {
                FieldError::File { path, message: message.replace(SUPPORTED, SUPPORTED_ANY) }
            }
            e => e,
        }),
    }
}

/// A 2D rectilinear grid of (u, v) at nodes (xs[i], ys[j]), x fastest; a
/// decreasing axis is turned around (nodes reordered), a non-monotonic one
/// refused.
pub(super) fn grid_rect(path: &Path, xs: Vec<f64>, ys: Vec<f64>, u: &[f64], v: &[f64]) -> Result<RawRect, FieldError> {
    let data: Vec<f32> = u.iter().zip(v).flat_map(|(&a, &b)| [a as f32, b as f32]).collect();
    let (nx, ny) = (xs.len(), ys.len());
    if u.len() != nx * ny || v.len() != nx * ny {
        return Err(FieldError::file(path, format!("{} and {} values for a {nx} x {ny} grid", u.len(), v.len())));
    }
    for (name, a) in [("x", &xs), ("y", &ys)] {
        if a.len() < 2 {
            return Err(FieldError::file(path, format!("{} nodes along {name}: at least 2 needed", a.len())));
        }
        if let Some(x) = a.iter().find(|x| !x.is_finite()) {
            return Err(FieldError::file(path, format!("{name} coordinate {x} is not finite")));
        }
        if a.windows(2).any(|w| w[1] <= w[0]) && a.windows(2).any(|w| w[1] >= w[0]) {
            return Err(FieldError::file(path, format!("{name} coordinates are not monotonic")));
        }
    }
    let bbox = [xs[0], ys[0], 0.0, xs[nx - 1], ys[ny - 1], 0.0];
    let mut grid = RawGrid { dims: [nx, ny, 1, 1], bbox, components: 2, data };
    common::orient(path, &mut grid)?;
    let mut axes = [xs, ys, vec![0.0]];
    for a in axes.iter_mut() {
        if a.len() > 1 && a[0] > a[a.len() - 1] {
            a.reverse();
        }
    }
    grid.check(path)?;
    Ok(RawRect { grid, axes })
}

/// A VTK mesh or rectilinear grid holds one time step (a series is several
/// files): `[field] time` beyond 0 is an error (uniform grids check their own).
fn one_step(path: &Path, opts: &Options, l: Loaded) -> Result<Loaded, FieldError> {
    match l {
        Loaded::Mesh(_) | Loaded::Rect(_) if opts.time > 0 => Err(FieldError::file(
            path,
            format!("time step {} out of range: a VTK mesh file holds one time step", opts.time),
        )),
        l => Ok(l),
    }
}

/// Makes a loaded block a mesh (multiblock files join their blocks so): a
/// grid's 2D slice as quads.
pub(super) fn as_mesh(path: &Path, block: Loaded, opts: &Options) -> Result<RawMesh, FieldError> {
    let (xs, ys, nodes): (Vec<f64>, Vec<f64>, Vec<DVec2>) = match block {
        Loaded::Mesh(m) => return Ok(m),
        Loaded::Grid(g) => {
            let g = g.slice(path, opts.slice, opts.time)?;
            let d = super::VectorField::domain(&g);
            let [nx, ny] = super::VectorField::resolution(&g).expect("grids have a resolution");
            let xs = (0..nx).map(|i| d.xmin + d.width() * i as f64 / (nx - 1) as f64).collect();
            let ys = (0..ny).map(|j| d.ymin + d.height() * j as f64 / (ny - 1) as f64).collect();
            (xs, ys, g.nodes().to_vec())
        }
        Loaded::Rect(r) => r.slice(path, opts.slice, opts.time)?,
    };
    let (nx, ny) = (xs.len(), ys.len());
    let (_, polys) = cells::lattice([nx, ny, 1], None).map_err(|m| FieldError::file(path, m))?;
    let points = ys.iter().flat_map(|&y| xs.iter().map(move |&x| [x, y, 0.0])).collect();
    let vectors = nodes.iter().map(|v| [v.x, v.y, 0.0]).collect();
    Ok(cells::mesh(points, polys, vectors, false, 2, ""))
}

/// Loads a grid file, the format chosen by its extension (case-insensitive).
pub fn load(path: &Path) -> Result<RawGrid, FieldError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("vtk") => vtk::load(path),
        Some("vti") => vti::load(path),
        Some("am") => amira::load(path),
        Some("npy") => npy::load(path),
        Some("nrrd") | Some("nhdr") => nrrd::load(path),
        Some(other) => Err(FieldError::file(path, format!("unknown format '.{other}' (supported: {SUPPORTED})"))),
        None => Err(FieldError::file(path, format!("no file extension to tell the format (supported: {SUPPORTED})"))),
    }
}

/// The bounding box of a lattice with `dims` nodes, first node at `origin`
/// and node spacing `spacing` (axes with one node have zero extent).
fn uniform_bbox(dims: [usize; 3], origin: [f64; 3], spacing: [f64; 3]) -> [f64; 6] {
    let mut b = [0.0; 6];
    for a in 0..3 {
        b[a] = origin[a];
        b[a + 3] = origin[a] + spacing[a] * dims[a].saturating_sub(1) as f64;
    }
    b
}
