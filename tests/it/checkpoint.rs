//! Resumable renders (issue 11) as a user meets them: a render killed with
//! SIGKILL and resumed with `--resume` writes the same image, bit for bit,
//! as one that ran through; checkpoints from another scene, seed or flowmc
//! version, and damaged ones, are refused with one line and exit 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> PathBuf {
    std::env::var_os("FLOWMC_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_flowmc").into()).into()
}

fn flowmc(args: &[&str]) -> Output {
    Command::new(bin()).args(args).env("FLOWMC_VALIDATION", "1").env_remove("RUST_LOG").output().expect("run flowmc")
}

fn repo(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p).display().to_string()
}

fn assert_error(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("flowmc: error: ") && err.contains(needle), "wanted {needle:?}: {err}");
}

fn sidecar(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(format!("{}.ckpt.json", out.display())).expect("sidecar");
    serde_json::from_str(&text).expect("sidecar JSON")
}

/// Renders `args` into `dir/full.exr` straight through, then into
/// `dir/killed.exr` with checkpoints after every pass, SIGKILLs that one
/// once a checkpoint of a fifth of the target or more is on disk, resumes it, and
/// returns the spp it was killed at.
fn kill_and_resume(dir: &Path, args: &[&str], target_spp: u32) -> u32 {
    let full = dir.join("full.exr");
    let killed = dir.join("killed.exr");
    let spp = target_spp.to_string();
    let mut a: Vec<&str> = vec!["render"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["--spp", &spp, "-q"]);
    let o = flowmc(&[&a[..], &["-o", full.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut child = Command::new(bin())
        .args(&a)
        .args(["-o", killed.to_str().unwrap(), "--checkpoint", "0"])
        .env("FLOWMC_VALIDATION", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn flowmc");
    let side = PathBuf::from(format!("{}.ckpt.json", killed.display()));
    let t = Instant::now();
    let at = loop {
        assert!(child.try_wait().unwrap().is_none(), "the render finished before a checkpoint was seen");
        if let Some(done) = std::fs::read_to_string(&side)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["spp_done"].as_u64())
            && done >= (target_spp / 5) as u64
        {
            // SIGKILL: no handler runs, nothing is flushed.
            child.kill().unwrap();
            child.wait().unwrap();
            break done as u32;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no checkpoint within 120 s");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(!killed.exists(), "a killed render leaves no image");
    // The sidecar now may name a later checkpoint than the one seen: it is
    // whatever was committed last.
    let at = at.max(sidecar(&killed)["spp_done"].as_u64().unwrap() as u32);
    assert!(at < target_spp, "killed at {at} of {target_spp} spp: too late to test anything");

    let o = flowmc(&[&a[..], &["-o", killed.to_str().unwrap(), "--resume", "--json"]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["resumed_from_spp"].as_u64(), Some(at as u64));
    assert_eq!(report["spp"].as_u64(), Some(target_spp as u64));
    let (x, y) = (std::fs::read(&full).unwrap(), std::fs::read(&killed).unwrap());
    assert!(x == y, "the resumed image differs from the uninterrupted one");
    at
}

#[test]
fn wos_killed_and_resumed_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("scenes/default.toml");
    let at = kill_and_resume(dir.path(), &[&scene, "--method", "wos", "--size", "48x48"], 1500);
    eprintln!("wos: killed at {at} spp");

    // The same output path with another seed, scene or version is refused.
    let killed = dir.path().join("killed.exr");
    let k = killed.to_str().unwrap();
    let base = ["render", &scene, "--method", "wos", "--size", "48x48", "--spp", "1600", "-q", "-o", k, "--resume"];
    assert_error(&flowmc(&[&base[..], &["--seed", "9"]].concat()), "seed 1, this job's seed is 9");
    assert_error(&flowmc(&[&base[..], &["--d-sep", "0.03"]].concat()), "checkpoint of another scene");
    assert_error(
        &flowmc(&["render", &scene, "--method", "wos", "--size", "40x48", "-q", "-o", k, "--resume"]),
        "this job's is 40x48",
    );
    assert_error(&flowmc(&["render", &scene, "--method", "lines", "-o", k, "--resume"]), "--resume is for the Monte");

    let side_path = format!("{k}.ckpt.json");
    let good = std::fs::read_to_string(&side_path).unwrap();
    std::fs::write(&side_path, good.replace("\"flowmc_version\": \"", "\"flowmc_version\": \"0.0.0-")).unwrap();
    assert_error(&flowmc(&base), "checkpoint written by flowmc 0.0.0-");
    std::fs::write(&side_path, &good[..good.len() / 2]).unwrap();
    assert_error(&flowmc(&base), "corrupt checkpoint sidecar");
    std::fs::write(&side_path, &good).unwrap();
    let data = dir.path().join(sidecar(&killed)["data"].as_str().unwrap());
    let bytes = std::fs::read(&data).unwrap();
    let mut flipped = bytes.clone();
    flipped[100] ^= 0x40;
    std::fs::write(&data, &flipped).unwrap();
    assert_error(&flowmc(&base), "corrupt checkpoint: checksum mismatch");
    std::fs::write(&data, &bytes[..bytes.len() - 9]).unwrap();
    assert_error(&flowmc(&base), "corrupt checkpoint");
    std::fs::remove_file(&data).unwrap();
    assert_error(&flowmc(&base), "cannot read checkpoint data");
    // None of the refusals touched the finished image.
    assert!(std::fs::read(&killed).unwrap() == std::fs::read(dir.path().join("full.exr")).unwrap());
    assert_error(&flowmc(&["render", &scene, "--method", "wos", "--checkpoint=-1", "-o", k]), "--checkpoint -1");
}

#[test]
fn cached_wos_killed_and_resumed_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("tests/data/wos_cache.toml");
    let at = kill_and_resume(dir.path(), &[&scene], 400);
    eprintln!("cached wos: killed at {at} rounds");
}

#[test]
fn pt_killed_and_resumed_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("tests/data/pt_spiral.toml");
    let at = kill_and_resume(dir.path(), &[&scene, "--size", "40x40"], 600);
    eprintln!("pt: killed at {at} spp");
}

#[test]
fn resume_goes_on_to_more_samples_and_without_a_checkpoint_starts_fresh() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("scenes/default.toml");
    let out = |n: &str| dir.path().join(n).display().to_string();
    let (a, b) = (out("a.exr"), out("b.exr"));
    let args = ["render", &scene, "--method", "wos", "--size", "24x24", "-q"];
    // 64 spp with a checkpoint, then on to 160: the same as 160 at once.
    assert!(flowmc(&[&args[..], &["--spp", "64", "--checkpoint", "1000", "-o", &a]].concat()).status.success());
    assert_eq!(sidecar(Path::new(&a))["spp_done"], 64, "the end of a render is checkpointed");
    let o = flowmc(&[&args[..], &["--spp", "160", "--resume", "--json", "-o", &a]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((r["resumed_from_spp"].as_u64(), r["spp"].as_u64()), (Some(64), Some(160)));
    assert!(flowmc(&[&args[..], &["--spp", "160", "-o", &b]].concat()).status.success());
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());
    // --resume with nothing to resume renders from 0.
    let c = out("c.exr");
    let o = flowmc(&[&args[..], &["--spp", "160", "--resume", "--json", "-o", &c]].concat());
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(r["resumed_from_spp"].is_null());
    assert!(std::fs::read(&c).unwrap() == std::fs::read(&b).unwrap());
}
