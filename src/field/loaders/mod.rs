//! Grid file loaders: [`load`] picks the format by the file's extension and
//! returns a checked [`RawGrid`](super::RawGrid) (node-centred, x fastest,
//! components interleaved). One module per format, so each parser can follow
//! its own specification closely: VTK legacy (`.vtk`), VTK XML ImageData
//! (`.vti`), AmiraMesh (`.am`, the format of the public flow-data archives of
//! Günther et al.), NumPy (`.npy`) and NRRD (`.nrrd`, `.nhdr`). Every loader
//! ends with `RawGrid::check`, and every error names the file and the
//! problem; no input makes a loader panic or allocate more than the file
//! could hold (see `common`).

mod amira;
mod common;
pub mod npy;
mod nrrd;
mod vti;
mod vtk;

use std::path::Path;

use super::{FieldError, RawGrid};

/// The extensions [`load`] understands, as listed in errors.
pub(crate) const SUPPORTED: &str = ".vtk, .vti, .am, .npy, .nrrd, .nhdr";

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
