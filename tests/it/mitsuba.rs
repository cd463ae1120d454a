//! `--method pt` against Mitsuba 3 on the same strips (the small
//! comparison): scripts/compare_mitsuba.py exports tests/data/pt_spiral.toml
//! (a spiral source and sink), renders it with Mitsuba at 64 and 1024 spp
//! and with flowmc at 64 spp, 128²; flowmc's mean must be within 1% of the
//! reference's and its RMSE within 1.25× Mitsuba's own at equal spp. The same
//! comparison must fail for a deliberately wrong scene (pt_spiral_wrong.toml,
//! direct light only: max_depth 2 where the export has 8).
//!
//! Needs the Mitsuba environment ci/setup makes (/opt/flowmc-mitsuba, or
//! FLOWMC_MITSUBA_PYTHON): without it the test says so and passes, unless
//! FLOWMC_REQUIRE_MITSUBA is set (.ci/run sets it), where it fails.

use std::path::PathBuf;
use std::process::Command;

fn mitsuba_python() -> Result<PathBuf, String> {
    let py = std::env::var_os("FLOWMC_MITSUBA_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/opt/flowmc-mitsuba/bin/python"));
    let ok = Command::new(&py).args(["-c", "import mitsuba, numpy"]).output();
    match ok {
        Ok(o) if o.status.success() => Ok(py),
        Ok(o) => {
            Err(format!("{} cannot import mitsuba and numpy: {}", py.display(), String::from_utf8_lossy(&o.stderr)))
        }
        Err(e) => Err(format!("{}: {e}", py.display())),
    }
}

#[test]
fn pt_matches_mitsuba_on_the_same_strips() {
    let py = match mitsuba_python() {
        Ok(p) => p,
        Err(why) => {
            assert!(std::env::var_os("FLOWMC_REQUIRE_MITSUBA").is_none(), "FLOWMC_REQUIRE_MITSUBA is set, but {why}");
            eprintln!("skipped: no Mitsuba 3 environment ({why}); bash ci/setup makes one");
            return;
        }
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let work = tempfile::tempdir().unwrap();
    let out = Command::new(&py)
        .arg(root.join("scripts/compare_mitsuba.py"))
        .arg(root.join("tests/data/pt_spiral.toml"))
        .args(["--size", "128x128", "--spp", "64", "--ref-spp", "1024", "--no-equal-error", "--json"])
        .arg("--check-scene")
        .arg(root.join("tests/data/pt_spiral_wrong.toml"))
        .arg("--flowmc")
        .arg(env!("CARGO_BIN_EXE_flowmc"))
        .arg("--workdir")
        .arg(work.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "compare_mitsuba.py failed: {}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("no {k} in {r}"));
    eprintln!(
        "Mitsuba {}: mean {:.5}, flowmc {:+.3}%, Mitsuba {:+.3}%; RMSE flowmc {:.5}, Mitsuba {:.5}; wrong scene {:+.3}%",
        r["variant"],
        f("mean_reference"),
        100.0 * f("mean_diff_flowmc"),
        100.0 * f("mean_diff_mitsuba"),
        f("rmse_flowmc"),
        f("rmse_mitsuba"),
        100.0 * r["check"]["mean_diff"].as_f64().unwrap()
    );
    assert!(
        f("mean_diff_flowmc").abs() < 0.01,
        "flowmc's mean is {:+.3}% off Mitsuba's",
        100.0 * f("mean_diff_flowmc")
    );
    assert!(
        f("rmse_flowmc") <= 1.25 * f("rmse_mitsuba"),
        "flowmc's RMSE {} vs Mitsuba's {}",
        f("rmse_flowmc"),
        f("rmse_mitsuba")
    );
    // Mitsuba against its own reference: the comparison itself is sound.
    assert!(f("mean_diff_mitsuba").abs() < 0.005);
    // The wrong scene fails the same check.
    let wrong = r["check"]["mean_diff"].as_f64().unwrap();
    assert!(wrong.abs() >= 0.01, "direct light only passed the Mitsuba comparison ({:+.3}%)", 100.0 * wrong);
}
