//! The malformed-input corpus (tests/corpus/, written by
//! scripts/make_corpus.py): truncated, garbled and oversized files of every
//! format, NaN, Inf and all-zero fields, absurd sizes, unknown and mistyped
//! keys in every scene section, bad streamline files, a manifest with bad
//! jobs among good ones. Each must give exit 2 and one line
//! `flowmc: error: ...` naming the file and the problem, never a panic, and
//! leave no output behind (a manifest's good jobs still render).

use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(serde::Deserialize)]
struct Cases {
    case: Vec<Case>,
}

#[derive(serde::Deserialize)]
struct Case {
    file: String,
    names: String,
    expect: String,
    args: Option<Vec<String>>,
    kind: Option<String>,
}

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus")
}

fn run(args: &[String], cwd: &Path) -> std::process::Output {
    let bin = std::env::var_os("FLOWMC_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_flowmc").into());
    Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .env("FLOWMC_VALIDATION", "1")
        .env_remove("RUST_LOG")
        .output()
        .expect("run flowmc")
}

/// What is wrong with one case's run (None: all is as it must be).
fn check(c: &Case) -> Option<String> {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out.png");
    if c.kind.as_deref() == Some("batch") {
        return check_batch(c, tmp.path());
    }
    let default = ["render", "{file}", "--method", "lines", "--size", "32x16", "-o", "{out}"];
    // A checkpoint case: its file is a sidecar, put next to the output.
    let checkpoint = c.kind.as_deref() == Some("checkpoint");
    let side = tmp.path().join("out.png.ckpt.json");
    if checkpoint {
        std::fs::copy(corpus().join(&c.file), &side).unwrap();
    }
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/default.toml");
    let args: Vec<String> = c
        .args
        .clone()
        .unwrap_or_else(|| default.iter().map(|s| s.to_string()).collect())
        .iter()
        .map(|a| {
            a.replace("{file}", &c.file)
                .replace("{out}", out.to_str().unwrap())
                .replace("{scene}", scene.to_str().unwrap())
        })
        .collect();
    let o = run(&args, &corpus());
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let mut problems = Vec::new();
    if o.status.code() != Some(2) {
        problems.push(format!("exit {:?}", o.status.code()));
    }
    if err.lines().count() != 1 || !err.starts_with("flowmc: error: ") {
        problems.push("not one `flowmc: error:` line".into());
    }
    if err.contains("panicked") {
        problems.push("panicked".into());
    }
    if !err.contains(&c.names) {
        problems.push(format!("does not name {}", c.names));
    }
    if !err.contains(&c.expect) {
        problems.push(format!("does not say {:?}", c.expect));
    }
    let left: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !(checkpoint && *p == side))
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    if !left.is_empty() {
        problems.push(format!("left {left:?}"));
    }
    (!problems.is_empty()).then(|| format!("{}: {}; stderr: {}", c.file, problems.join(", "), err.trim_end()))
}

fn check_batch(c: &Case, tmp: &Path) -> Option<String> {
    let text = std::fs::read_to_string(corpus().join(&c.file)).unwrap();
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let text = text.replace("{OUT}", tmp.to_str().unwrap()).replace("../../scenes", scenes.to_str().unwrap());
    let manifest = tmp.join(&c.file);
    std::fs::write(&manifest, text).unwrap();
    let summary = tmp.join("summary.json");
    let o = run(
        &[
            "batch".into(),
            manifest.display().to_string(),
            "-q".into(),
            "--summary".into(),
            summary.display().to_string(),
        ],
        tmp,
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    let mut problems = Vec::new();
    if o.status.code() != Some(2) {
        problems.push(format!("exit {:?}", o.status.code()));
    }
    if !tmp.join("good.png").exists() {
        problems.push("the good job did not render".into());
    }
    for bad in ["bad.png", "typo.png"] {
        if tmp.join(bad).exists() {
            problems.push(format!("{bad} written"));
        }
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap_or_default()).unwrap_or_default();
    if (s["done"].as_u64(), s["failed"].as_u64()) != (Some(1), Some(2)) {
        problems.push(format!("summary done/failed {:?}/{:?}", s["done"], s["failed"]));
    }
    if !stdout.contains("no_such_scene.toml: cannot read") || !stdout.contains("unknown key 'mehtod'") {
        problems.push(format!("the log does not name both bad jobs: {stdout}"));
    }
    (!problems.is_empty()).then(|| format!("{}: {}", c.file, problems.join(", ")))
}

#[test]
fn every_malformed_input_is_one_line_exit_2_and_leaves_nothing() {
    let text = std::fs::read_to_string(corpus().join("cases.toml")).expect("tests/corpus/cases.toml");
    let cases: Cases = toml::from_str(&text).expect("cases.toml");
    assert!(cases.case.len() >= 40, "{} cases", cases.case.len());
    for c in &cases.case {
        assert!(corpus().join(&c.file).exists() || c.file.starts_with("no_such_"), "{} is missing", c.file);
    }
    // Two at a time (the machine has two cores).
    let failures: Vec<String> = std::thread::scope(|s| {
        let (a, b) = cases.case.split_at(cases.case.len() / 2);
        let h: Vec<_> = [a, b].map(|half| s.spawn(move || half.iter().filter_map(check).collect::<Vec<_>>())).into();
        h.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert!(failures.is_empty(), "{} of {} cases fail:\n{}", failures.len(), cases.case.len(), failures.join("\n"));
}

/// The fuzz targets' entry points (fuzz/) on every corpus file, the
/// bundled samples, the mesh and NetCDF test files, and the inputs that
/// once hung or crashed them (tests/data/hang):
/// no panic (a panic fails this test), and an end.
#[test]
fn fuzz_entry_points_take_the_corpus() {
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus()).unwrap().map(|e| e.unwrap().path()).collect();
    files.extend(std::fs::read_dir(samples.join("data")).unwrap().map(|e| e.unwrap().path()));
    files.extend(std::fs::read_dir(&samples).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_file()));
    let hang = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hang");
    files.extend(std::fs::read_dir(hang).unwrap().map(|e| e.unwrap().path()));
    for data in ["tests/data/mesh", "tests/data/netcdf"] {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(data);
        files.extend(std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_file()));
    }
    for f in files {
        let data = std::fs::read(&f).unwrap();
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        match f.extension().and_then(|e| e.to_str()).unwrap_or("") {
            ext @ ("vtk" | "vti" | "am" | "npy" | "nrrd" | "vtu" | "vts" | "vtr" | "vtp" | "vtm" | "nc") => {
                flowmc::fuzzing::grid_file(&data, ext)
            }
            "json" => flowmc::fuzzing::lines_json(&data),
            "toml" if name.starts_with("manifest") => flowmc::fuzzing::manifest(&data),
            "toml" => {
                flowmc::fuzzing::scene(&data);
                flowmc::fuzzing::manifest(&data);
            }
            _ => {}
        }
    }
}

/// `flowmc streamlines FILE --d-sep 0.02` ends (within a minute, where it
/// takes milliseconds) and places more than 10 lines.
fn places_lines_in_bounded_time(file: &Path) {
    let out = tempfile::tempdir().unwrap();
    let json = out.path().join("l.json");
    let bin = std::env::var_os("FLOWMC_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_flowmc").into());
    let mut child = Command::new(bin)
        .args(["streamlines", file.to_str().unwrap(), "--d-sep", "0.02", "-o", json.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Not a timing assertion: it takes milliseconds; a minute means it hangs.
    let t = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed().as_secs() > 60 {
            child.kill().unwrap();
            panic!("flowmc streamlines still running after 60 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(child.wait().unwrap().success());
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(v["lines"].as_array().unwrap().len() > 10);
}

/// A fuzzed .vti (16 × 8 nodes over a 1:16 domain) whose gap fill searched
/// a large live region without lines from every probe: 3.2 s to place
/// (39 s under the fuzzer) before the search was capped at 8 d_sep.
#[test]
fn a_large_region_without_lines_is_gap_filled_in_bounded_time() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hang/empty_region.vti");
    places_lines_in_bounded_time(&file);
}

/// A mutant of the bundled .am sample with one node at -1e37: before traces
/// ended where a step turns back within itself, one trace ran for ever here
/// (the fuzz target grid_am reports it as a timeout on that variant).
#[test]
fn a_grid_with_a_huge_value_places_its_lines_in_bounded_time() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hang/huge_value.am");
    places_lines_in_bounded_time(&file);
}

/// The README's figures about the corpus and the fuzzing are read off the
/// files that decide them, so they cannot drift apart.
#[test]
fn the_readme_states_the_corpus_size_and_the_fuzz_limit_as_they_are() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let text = std::fs::read_to_string(corpus().join("cases.toml")).expect("tests/corpus/cases.toml");
    let cases = text.lines().filter(|l| l.trim() == "[[case]]").count();
    let want = format!("`tests/corpus/` holds {cases} malformed-input cases");
    assert!(readme.contains(&want), "README.md should say {want:?}");
    let fuzz = std::fs::read_to_string(root.join("scripts/fuzz.sh")).expect("scripts/fuzz.sh");
    let limit: String =
        fuzz.split("-timeout=").nth(1).expect("fuzz.sh: -timeout=").chars().take_while(char::is_ascii_digit).collect();
    let want = format!("with a {limit} s limit per input");
    assert!(readme.contains(&want), "README.md should say {want:?} (scripts/fuzz.sh: -timeout={limit})");
}
