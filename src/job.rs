//! Runs a validated [`RenderJob`]: builds the field, places (or reads) the
//! streamlines, renders with the chosen method and writes the output.

use std::path::Path;
use std::time::Instant;

use crate::Error;
use crate::field::{Analytic, Expr, Grid, VectorField, loaders};
use crate::output::{Encoding, WriteOptions, write_image};
use crate::scene::{FieldSpec, Method, RenderJob, resolve_size};
use crate::streamlines::{self, Streamlines};

/// Builds the field a scene describes.
pub fn build_field(spec: &FieldSpec) -> Result<Box<dyn VectorField>, Error> {
    let input = |e: crate::field::FieldError| Error::Input(e.to_string());
    Ok(match spec {
        FieldSpec::Analytic { name, params, domain } => Box::new(Analytic::new(name, params, *domain).map_err(input)?),
        FieldSpec::Expr { u, v, domain } => Box::new(Expr::new(u, v, *domain).map_err(input)?),
        FieldSpec::File { path, slice, time, domain } => {
            let raw = loaders::load(path).map_err(input)?;
            let grid = raw.slice(path, *slice, *time).map_err(input)?;
            match domain {
                Some(d) => {
                    let [nx, ny] = grid.resolution().expect("grids have a resolution");
                    Box::new(
                        Grid::new(nx, ny, *d, grid.nodes().to_vec())
                            .map_err(|m| Error::Input(format!("{}: {m}", path.display())))?,
                    )
                }
                None => Box::new(grid),
            }
        }
    })
}

/// The job's streamlines: read from its lines file, or placed in its field.
pub fn streamlines_for(job: &RenderJob) -> Result<Streamlines, Error> {
    streamlines_timed(job).map(|(s, _)| s)
}

/// Seconds spent on the two steps of [`streamlines_for`].
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StreamlineTimes {
    /// Building the field (loading and checking a grid file).
    pub field_s: f64,
    /// Topology, placement, fading (or reading a lines file).
    pub placement_s: f64,
}

/// [`streamlines_for`], timed.
pub fn streamlines_timed(job: &RenderJob) -> Result<(Streamlines, StreamlineTimes), Error> {
    let t = Instant::now();
    if let Some(path) = &job.lines {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{}: cannot read: {e}", path.display())))?;
        let lines = streamlines::json::from_json(path, &text, job.streamlines.fade, job.streamlines.d_sep, job.seed)
            .map_err(Error::Input)?;
        return Ok((lines, StreamlineTimes { field_s: 0.0, placement_s: t.elapsed().as_secs_f64() }));
    }
    let spec = job.field.as_ref().ok_or_else(|| Error::Input("no field and no lines file".into()))?;
    let field = build_field(spec)?;
    let field_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let lines = streamlines::compute(field.as_ref(), &job.streamlines);
    Ok((lines, StreamlineTimes { field_s, placement_s: t.elapsed().as_secs_f64() }))
}

/// What a render did, for the user and for `--json` reports.
#[derive(Debug, serde::Serialize)]
pub struct RenderReport {
    pub output: String,
    pub method: Method,
    pub size: [u32; 2],
    pub lines: usize,
    pub streamlines_s: f64,
    pub render_s: f64,
}

/// Runs the job and writes its image.
pub fn render(job: &RenderJob) -> Result<RenderReport, Error> {
    let t0 = Instant::now();
    let lines = streamlines_for(job)?;
    let streamlines_s = t0.elapsed().as_secs_f64();
    let size = resolve_size(job.size, &lines.domain);
    let t1 = Instant::now();
    let (raster, encoding) = match job.method {
        Method::Lines => {
            (crate::render::lines::render_lines(&lines, size[0], size[1], job.line_width_px), Encoding::Display)
        }
        other => {
            return Err(Error::Input(format!(
                "method '{}' is not available in this build yet (available: lines)",
                other.name()
            )));
        }
    };
    let render_s = t1.elapsed().as_secs_f64();
    write_image(&job.output, &raster, encoding, WriteOptions { png_bits: job.png_bits, linear: job.linear })?;
    Ok(RenderReport {
        output: job.output.display().to_string(),
        method: job.method,
        size,
        lines: lines.lines.len(),
        streamlines_s,
        render_s,
    })
}

/// Writes the job's streamlines as an interchange file (atomically).
/// Returns the line count and the time spent building the field and placing
/// the lines (not writing them).
pub fn write_streamlines(job: &RenderJob, out: &Path) -> Result<(usize, StreamlineTimes), Error> {
    let (lines, times) = streamlines_timed(job)?;
    let params = serde_json::json!({
        "d_sep": job.streamlines.d_sep,
        "d_test": job.streamlines.d_test,
        "fade": job.streamlines.fade,
        "separatrices": job.streamlines.separatrices,
        "gap_fill": job.streamlines.gap_fill,
        "seed": job.seed,
        "source": job.source.display().to_string(),
    });
    let text = streamlines::json::to_json(&lines, params);
    crate::output::write_atomic(out, |f| {
        use std::io::Write;
        f.write_all(text.as_bytes()).map_err(|e| ("JSON", e.to_string()))
    })?;
    Ok((lines.lines.len(), times))
}
