//! Entry points of the fuzz targets (fuzz/, run by `cargo fuzz`; see
//! scripts/fuzz.sh): each takes arbitrary bytes as one kind of input file
//! and runs everything flowmc does with it on the CPU. They must never
//! panic and must end in bounded time; errors are the expected outcome.
//! Kept in the library so `cargo test` replays the malformed-input corpus
//! through them too (tests/it/corpus.rs).

use std::io::Write;
use std::path::PathBuf;

use crate::scene::Overrides;

/// The d_sep the targets place streamlines at (coarse: fast executions).
const FUZZ_D_SEP: f64 = 0.02;

/// A scratch file for this thread with extension `ext`, holding `data`.
fn scratch(data: &[u8], ext: &str) -> Option<PathBuf> {
    let dir = std::env::temp_dir().join(format!("flowmc-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    let name = format!("{:?}.{ext}", std::thread::current().id()).replace(['(', ')'], "");
    let path = dir.join(name);
    let mut f = std::fs::File::create(&path).ok()?;
    f.write_all(data).ok()?;
    Some(path)
}

fn overrides() -> Overrides {
    Overrides { d_sep: Some(FUZZ_D_SEP), ..Default::default() }
}

/// A grid file of format `ext` (`vtk`, `vti`, `am`, `npy`, `nrrd`):
/// loaded, checked, its topology found and its streamlines placed.
pub fn grid_file(data: &[u8], ext: &str) {
    let Some(path) = scratch(data, ext) else { return };
    if let Ok(job) = crate::scene::job_for_field_file(&path, &overrides()) {
        let _ = crate::job::streamlines_for(&job);
    }
}

/// A scene file: parsed and validated; an analytic or expression field's
/// streamlines placed (file fields point at nothing here).
pub fn scene(data: &[u8]) {
    let Some(path) = scratch(data, "toml") else { return };
    if let Ok(job) = crate::scene::load_scene(&path, &overrides())
        && !matches!(job.field, Some(crate::field::FieldSpec::File { .. }))
        && job.lines.is_none()
    {
        let _ = crate::job::streamlines_for(&job);
    }
}

/// A streamline file (lines.json).
pub fn lines_json(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let _ = crate::streamlines::json::from_json(std::path::Path::new("fuzz.json"), &text, 0.1, 0.02, 1);
}

/// A batch manifest: parsed, expanded, and its first jobs' keys checked.
pub fn manifest(data: &[u8]) {
    let Some(path) = scratch(data, "toml") else { return };
    if let Ok(m) = crate::batch::load(&path) {
        let base = path.parent().map(std::path::Path::to_path_buf).unwrap_or_default();
        for job in m.jobs.iter().take(64) {
            let _ = job.render_job(&base);
        }
    }
}
