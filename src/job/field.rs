//! A job's field: built from its [`FieldSpec`] once, with the job's
//! `[field] subtract`, and shared by placement, LIC, the placement report
//! and colouring (a Borromean slice or a large grid file took as long to
//! build as to place, once per use).

use std::path::Path;

use crate::Error;
use crate::field::{FieldSpec, VectorField};
use crate::scene::RenderJob;

/// The job's field (`spec`, then `[field] subtract`): bad input names the
/// scene file too (a data file's own errors already name that file, and a
/// field file given directly is the job's source).
pub fn build_field_of(job: &RenderJob, spec: &FieldSpec) -> Result<Box<dyn VectorField>, Error> {
    let field = crate::field::spec::build_periodic(spec, job.periodic).map_err(|e| {
        let m = e.to_string();
        if m.starts_with(&job.source.display().to_string()) {
            Error::Input(m)
        } else {
            Error::Input(format!("{}: {m}", job.source.display()))
        }
    })?;
    match job.subtract {
        None => Ok(field),
        Some(s) => Ok(Box::new(
            crate::field::Subtracted::new(field, s)
                .map_err(|m| Error::Input(format!("{}: [field] subtract: {m}", job.source.display())))?,
        )),
    }
}

/// Warns when a file field's divergence is large against its vorticity
/// (a solver's array read with its axes swapped), once its lines are placed
/// (so that an error about the same input stays the only line printed).
pub(crate) fn warn_if_transposed(job: &RenderJob, field: &dyn VectorField) {
    let Some(spec) = &job.field else { return };
    if let FieldSpec::File { path, transpose, .. } = spec
        && let Some(r) = crate::field::divergence_ratio(field)
        && r > crate::field::TRANSPOSED_RATIO
    {
        let hint = if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy")) {
            format!(
                "; if it is an incompressible flow, its array may be indexed the other way (set [field] layout = \"{}\")",
                if *transpose { "yx" } else { "xy" }
            )
        } else {
            String::new()
        };
        log::warn!("{}: the field's divergence is {r:.2} times its vorticity{hint}", path.display());
    }
}

/// A job's field, built on first use.
pub(crate) struct JobField<'a> {
    job: &'a RenderJob,
    field: std::cell::OnceCell<Box<dyn VectorField>>,
}

impl<'a> JobField<'a> {
    pub(crate) fn new(job: &'a RenderJob) -> JobField<'a> {
        JobField { job, field: std::cell::OnceCell::new() }
    }

    /// The job's field, built the first time; an error where it has none.
    pub(crate) fn get(&self) -> Result<&dyn VectorField, Error> {
        if let Some(f) = self.field.get() {
            return Ok(f.as_ref());
        }
        let spec = self.job.field.as_ref().ok_or_else(|| Error::Input("no field and no lines file".into()))?;
        let built = build_field_of(self.job, spec)?;
        Ok(self.field.get_or_init(|| built).as_ref())
    }
}

/// The file a job's field comes from (its data file, else the scene).
pub(crate) fn field_file(job: &RenderJob) -> &Path {
    job.field.as_ref().and_then(FieldSpec::file).unwrap_or(&job.source)
}
