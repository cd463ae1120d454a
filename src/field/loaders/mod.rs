//! Grid file loaders (VTK, AmiraMesh, NumPy, NRRD): being written.

use std::path::Path;

use super::{FieldError, RawGrid};

/// Loads a grid file, the format chosen by its extension.
pub fn load(path: &Path) -> Result<RawGrid, FieldError> {
    Err(FieldError::file(path, "grid file loaders are not built yet"))
}
