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
/// The most RK4 steps (`StreamlineParams::work_estimate`) a target's
/// placement may ask for: 4× a square domain's at [`FUZZ_D_SEP`]. On a tall
/// domain d_sep grows to fit: the work grows with the domain's aspect ratio
/// (a fuzzed 2 × 211 domain placed 6,853 lines in 2.3 s, 11 s under the
/// fuzzer's instrumentation), and the placement cost per line is what the
/// targets test, not how many lines there are. Users get the larger bound
/// of `check_work`.
const FUZZ_MAX_STEPS: f64 = 4.0 * 5.0 / (FUZZ_D_SEP * FUZZ_D_SEP);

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

/// A field file of format `ext` (`vtk`, `vti`, `am`, `npy`, `nrrd`, and the
/// meshes `vtu`, `vts`, `vtr`, `vtp`, `vtm`):
/// loaded, checked, its topology found and its streamlines placed.
pub fn grid_file(data: &[u8], ext: &str) {
    let Some(path) = scratch(data, ext) else { return };
    if let Ok(mut job) = crate::scene::job_for_field_file(&path, &overrides()) {
        let domain = match crate::job::field::JobField::new(&job).get() {
            Ok(f) => f.domain(),
            Err(_) => return,
        };
        if bound_work(&mut job.streamlines, &domain) {
            let _ = crate::job::streamlines_for(&job);
        }
    }
}

/// Widens d_sep until the placement asks for at most [`FUZZ_MAX_STEPS`],
/// up to the largest d_sep a scene may give ([`MAX_D_SEP`]); false where
/// even that asks for more (the placement is then not run: a fuzzed
/// 2 × 1e9 domain at a d_sep of 224 widths, past what a user can ask for,
/// traced for over 10 s).
fn bound_work(params: &mut crate::streamlines::StreamlineParams, domain: &crate::field::Domain) -> bool {
    let n = params.work_estimate(domain);
    if n.is_finite() && n > FUZZ_MAX_STEPS {
        params.d_sep = (params.d_sep * (n / FUZZ_MAX_STEPS).sqrt()).min(MAX_D_SEP);
    }
    params.work_estimate(domain) <= FUZZ_MAX_STEPS * (1.0 + 1e-9)
}

/// The largest `[streamlines] d_sep` a scene may give.
const MAX_D_SEP: f64 = 0.5;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::Domain;
    use crate::streamlines::StreamlineParams;

    /// The fuzzed 2 × 211 domain of tests/data/hang/slow_fuzz.vti gets a
    /// d_sep whose work fits the bound; a square domain keeps the targets'
    /// d_sep; a 2 × 1e9 one is not placed.
    #[test]
    fn a_tall_domain_gets_a_wider_d_sep_and_a_square_one_keeps_its_own() {
        let mut p = StreamlineParams { d_sep: FUZZ_D_SEP, ..Default::default() };
        let square = Domain::new(0.0, 0.0, 1.0, 1.0);
        assert!(bound_work(&mut p, &square));
        assert_eq!(p.d_sep, FUZZ_D_SEP);
        let tall = Domain::new(0.0, 0.0, 2.0, 211.0);
        assert!(p.work_estimate(&tall) > 20.0 * FUZZ_MAX_STEPS);
        assert!(bound_work(&mut p, &tall));
        let n = p.work_estimate(&tall);
        assert!(n <= FUZZ_MAX_STEPS * (1.0 + 1e-9) && n > 0.99 * FUZZ_MAX_STEPS, "{n}");
        // tests/data/hang/tall_domain.am: past any d_sep a scene may give.
        let mut q = StreamlineParams { d_sep: FUZZ_D_SEP, ..Default::default() };
        assert!(!bound_work(&mut q, &Domain::new(0.0, 0.0, 2.0, 1e9)));
        assert_eq!(q.d_sep, MAX_D_SEP);
    }
}
