//! `flowmc batch` as a cluster user runs it: a manifest with a grid and a
//! bad job among good ones, re-runs that skip what is done, `--force`,
//! shards whose union is every job exactly once (from `--shard` and from
//! Slurm's job-array variables), and outputs bit-identical to `flowmc render`.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

fn flowmc(args: &[&str], env: &[(&str, &str)]) -> Output {
    let bin = std::env::var_os("FLOWMC_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_flowmc").into());
    let mut c = Command::new(bin);
    c.args(args).env("FLOWMC_VALIDATION", "1").env_remove("RUST_LOG");
    for k in ["SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_MIN", "SLURM_ARRAY_TASK_MAX", "SLURM_ARRAY_TASK_COUNT"] {
        c.env_remove(k);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run flowmc")
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn repo(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p).display().to_string()
}

fn manifest(dir: &Path, wos_spp: &str) -> std::path::PathBuf {
    let text = format!(
        r#"
[defaults]
size = [32, 32]
spp = 8

[[job]]
scene = "{default}"
output = "out/default-{{method}}-{{spp}}.png"
grid = {{ method = ["wos"], spp = {wos_spp} }}

[[job]]
scene = "{default}"
output = "out/pt.exr"
method = "pt"

[[job]]
name = "missing scene"
scene = "no/such/scene.toml"
output = "out/missing.png"

[[job]]
scene = "{default}"
output = "out/typo.png"
methd = "wos"

[[job]]
scene = "{default}"
output = "out/bad-spp.png"
method = "wos"
spp = 0

[[job]]
scene = "{default}"
output = "out/lines.png"
method = "lines"
"#,
        default = repo("scenes/default.toml")
    );
    let p = dir.join("jobs.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn summary(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("summary")).expect("summary JSON")
}

fn statuses(s: &serde_json::Value) -> BTreeMap<String, String> {
    s["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            (
                j["output"].as_str().unwrap().rsplit('/').next().unwrap().to_owned(),
                j["status"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

#[test]
fn a_batch_renders_the_good_jobs_reports_the_bad_and_skips_what_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), "[8, 24]");
    let m = m.to_str().unwrap();
    let o = flowmc(&["batch", m, "-q"], &[]);
    assert_eq!(o.status.code(), Some(2), "bad input in some jobs: exit 2; {}", err(&o));
    let s = summary(&dir.path().join("jobs.summary.json"));
    let st = statuses(&s);
    let want = [
        ("default-wos-8.png", "done"),
        ("default-wos-24.png", "done"),
        ("pt.exr", "done"),
        ("missing.png", "failed"),
        ("typo.png", "failed"),
        ("bad-spp.png", "failed"),
        ("lines.png", "done"),
    ];
    assert_eq!(st, want.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect());
    assert_eq!((s["done"].as_u64(), s["failed"].as_u64()), (Some(4), Some(3)));
    assert_eq!(s["contexts"], 1, "one Vulkan context for all jobs");
    let jobs = s["jobs"].as_array().unwrap();
    let by = |name: &str| jobs.iter().find(|j| j["output"].as_str().unwrap().ends_with(name)).unwrap();
    assert!(by("missing.png")["error"].as_str().unwrap().contains("no/such/scene.toml: cannot read"));
    assert!(by("typo.png")["error"].as_str().unwrap().contains("unknown key 'methd'"));
    assert!(by("bad-spp.png")["error"].as_str().unwrap().contains("spp = 0"));
    assert_eq!(by("missing.png")["exit_code"], 2);
    // The second WoS job shares streamlines and GPU scene with the first.
    assert_eq!(by("default-wos-24.png")["reused_geometry"], true);
    assert_eq!(by("default-wos-24.png")["reused_streamlines"], true);
    for bad in ["missing.png", "typo.png", "bad-spp.png"] {
        assert!(!dir.path().join("out").join(bad).exists(), "{bad}: no output");
    }
    // A reused pass renders the same bits as a render of its own.
    let alone = dir.path().join("alone.png");
    let scene = repo("scenes/default.toml");
    let args = ["render", &scene, "--method", "wos", "--size", "32x32", "--spp", "24", "-q", "-o"];
    let r = flowmc(&[&args[..], &[alone.to_str().unwrap()]].concat(), &[]);
    assert!(r.status.success(), "{}", err(&r));
    assert!(std::fs::read(&alone).unwrap() == std::fs::read(dir.path().join("out/default-wos-24.png")).unwrap());
    // Every job's stats carry its hash.
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/pt.exr.stats.json")).unwrap()).unwrap();
    assert!(stats["job_hash"].as_str().is_some_and(|h| h.len() == 16));

    // Again: everything good is skipped.
    let o = flowmc(&["batch", m, "-q"], &[]);
    assert_eq!(o.status.code(), Some(2));
    let st = statuses(&summary(&dir.path().join("jobs.summary.json")));
    assert_eq!(st["default-wos-8.png"], "skipped");
    assert_eq!(st["pt.exr"], "skipped");
    assert_eq!(st["lines.png"], "skipped");
    // A changed job is rendered again, the others are not.
    manifest(dir.path(), "[8, 32]");
    let o = flowmc(&["batch", m, "-q"], &[]);
    assert_eq!(o.status.code(), Some(2));
    let st = statuses(&summary(&dir.path().join("jobs.summary.json")));
    assert_eq!((st["default-wos-8.png"].as_str(), st["default-wos-32.png"].as_str()), ("skipped", "done"));
    // --force renders them all.
    let o = flowmc(&["batch", m, "-q", "--force"], &[]);
    let s = summary(&dir.path().join("jobs.summary.json"));
    assert_eq!((s["done"].as_u64(), s["skipped"].as_u64()), (Some(4), Some(0)), "{}", err(&o));
}

#[test]
fn shards_cover_every_job_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), "[1, 2, 3, 4, 5, 6, 7, 8, 9]");
    let m = m.to_str().unwrap();
    let list = |args: &[&str], env: &[(&str, &str)]| -> Vec<u64> {
        let o = flowmc(&[&["batch", m, "--list"][..], args].concat(), env);
        assert!(o.status.success(), "{}", err(&o));
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["index"].as_u64().unwrap())
            .collect()
    };
    let all = list(&[], &[]);
    assert_eq!(all, (0..all.len() as u64).collect::<Vec<_>>());
    assert_eq!(all.len(), 9 + 5);
    for n in 1..=5 {
        let mut union: Vec<u64> = (0..n).flat_map(|i| list(&["--shard", &format!("{i}/{n}")], &[])).collect();
        union.sort();
        assert_eq!(union, all, "{n} shards");
    }
    // A Slurm array 1-3 (three tasks): task ids pick the shards.
    let mut union: Vec<u64> = ["1", "2", "3"]
        .iter()
        .flat_map(|id| {
            list(&[], &[("SLURM_ARRAY_TASK_ID", id), ("SLURM_ARRAY_TASK_MIN", "1"), ("SLURM_ARRAY_TASK_MAX", "3")])
        })
        .collect();
    union.sort();
    assert_eq!(union, all);
    assert_eq!(
        list(&[], &[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "4")]),
        list(&["--shard", "2/4"], &[])
    );
    // --shard wins over the environment.
    assert_eq!(
        list(&["--shard", "0/2"], &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "2")]),
        list(&["--shard", "0/2"], &[])
    );

    // Two shards rendered for real: each writes its own summary, and
    // together they did every job once.
    let mut seen = Vec::new();
    for i in 0..2 {
        flowmc(&["batch", m, "-q", "--shard", &format!("{i}/2")], &[]);
        let s = summary(&dir.path().join(format!("jobs.shard-{i}-of-2.summary.json")));
        assert_eq!(s["jobs_total"], 14);
        seen.extend(s["jobs"].as_array().unwrap().iter().map(|j| j["index"].as_u64().unwrap()));
    }
    seen.sort();
    assert_eq!(seen, all);

    let o = flowmc(&["batch", m, "--shard", "2/2"], &[]);
    assert!(err(&o).contains("--shard \"2/2\"") && o.status.code() == Some(2), "{}", err(&o));
    let o = flowmc(&["batch", m, "--list"], &[("SLURM_ARRAY_TASK_ID", "5")]);
    assert!(err(&o).starts_with("flowmc: error: SLURM_ARRAY_TASK_ID is set"), "{}", err(&o));
}

#[test]
fn a_broken_manifest_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.toml");
    for (text, needle) in [
        ("[[job]\n", "m.toml: line 1"),
        ("", "no jobs"),
        ("[job]\nscene = 1\n", "expected [[job]] tables"),
        ("[defaults]\nspd = 3\n[[job]]\nscene = \"a\"\noutput = \"b.png\"\n", "[defaults]: unknown key 'spd'"),
        ("[[job]]\nscene = \"a\"\noutput = \"b.png\"\ngrid = { spp = [1, 2] }\n", "both write"),
    ] {
        std::fs::write(&p, text).unwrap();
        let o = flowmc(&["batch", p.to_str().unwrap()], &[]);
        let e = err(&o);
        assert_eq!(o.status.code(), Some(2), "{text}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(e.starts_with("flowmc: error: ") && e.contains(needle), "{needle}: {e}");
    }
    let o = flowmc(&["batch", dir.path().join("none.toml").to_str().unwrap()], &[]);
    assert!(err(&o).contains("none.toml: cannot read") && o.status.code() == Some(2));
}

#[test]
fn a_lost_device_fails_its_job_and_the_next_job_gets_a_new_context() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("scenes/default.toml");
    let text = format!(
        "[defaults]\nsize = [24, 24]\nspp = 4\nscene = \"{scene}\"\n\n[[job]]\noutput = \"pt.png\"\nmethod = \"pt\"\n\n\
         [[job]]\noutput = \"lost.png\"\nmethod = \"wos\"\n\n[[job]]\noutput = \"after.png\"\nmethod = \"wos\"\nseed = 2\n"
    );
    let m = dir.path().join("jobs.toml");
    std::fs::write(&m, text).unwrap();
    // The first WoS submission of the process fails as if the device were lost.
    let o = flowmc(&["batch", m.to_str().unwrap(), "-q"], &[("FLOWMC_FAULT", "device_lost:wos:1")]);
    assert_eq!(o.status.code(), Some(1), "a device failure: exit 1; {}", err(&o));
    let s = summary(&dir.path().join("jobs.summary.json"));
    let st = statuses(&s);
    assert_eq!((st["pt.png"].as_str(), st["lost.png"].as_str(), st["after.png"].as_str()), ("done", "failed", "done"));
    assert_eq!(s["contexts"], 2, "a new context after the loss");
    let lost = &s["jobs"][1];
    assert_eq!(lost["exit_code"], 1);
    assert!(lost["error"].as_str().unwrap().contains("device has been lost"), "{lost}");
    assert!(!dir.path().join("lost.png").exists());
    assert!(dir.path().join("after.png").exists());

    // A single render: one line, exit 1, no image.
    let out = dir.path().join("one.png");
    let o = flowmc(
        &["render", &scene, "--method", "wos", "--size", "16x16", "--spp", "2", "-q", "-o", out.to_str().unwrap()],
        &[("FLOWMC_FAULT", "device_lost:wos:1")],
    );
    assert_eq!(o.status.code(), Some(1));
    let e = err(&o);
    assert!(e.starts_with("flowmc: error: ") && e.lines().count() == 1 && e.contains("device has been lost"), "{e}");
    assert!(!out.exists());
}

#[test]
fn a_manifest_target_error_without_spp_goes_on_to_the_target() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("scenes/default.toml");
    let text = format!(
        "[defaults]\nsize = [16, 16]\nscene = \"{scene}\"\nmethod = \"wos\"\n\n\
         [[job]]\noutput = \"target.png\"\ntarget_error = 0.006\n\n\
         [[job]]\noutput = \"capped.png\"\ntarget_error = 0.006\nspp = 8\n"
    );
    let m = dir.path().join("jobs.toml");
    std::fs::write(&m, text).unwrap();
    let o = flowmc(&["batch", m.to_str().unwrap(), "-q"], &[]);
    assert!(o.status.success(), "{}", err(&o));
    let s = summary(&dir.path().join("jobs.summary.json"));
    let spp = |i: usize| s["jobs"][i]["spp"].as_u64().unwrap();
    assert!(spp(0) > 64, "a target error alone stopped at {} spp: {}", spp(0), s["jobs"][0]);
    assert_eq!(spp(1), 8, "an explicit spp caps the target: {}", s["jobs"][1]);
}

#[test]
fn the_colour_series_example_shares_one_scale_and_draws_its_bar() {
    // examples/colour_series: three double-gyre frames, one vorticity scale.
    let dir = tempfile::tempdir().unwrap();
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/colour_series");
    for f in ["series.toml", "gyre_t0.toml", "gyre_t2_5.toml", "gyre_t7_5.toml"] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    let m = dir.path().join("series.toml");
    let o = flowmc(&["batch", m.to_str().unwrap(), "-q"], &[]);
    assert!(o.status.success(), "{}", err(&o));
    let out = dir.path().join("out");
    let mut own = Vec::new();
    for frame in ["gyre_t0", "gyre_t2_5", "gyre_t7_5"] {
        let stats: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join(format!("{frame}.png.stats.json"))).unwrap()).unwrap();
        assert_eq!(stats["color_range"], serde_json::json!([-2.7, 2.7]), "{frame}");
        assert_eq!(stats["colormap"], "coolwarm");
        let img = flowmc::output::read_image(&out.join(format!("{frame}.png"))).unwrap();
        assert_eq!((img.width, img.height, img.channels), (384, 192, 3));
        own.push(stats);
    }
    let bar = flowmc::output::read_image(&out.join("gyre_t0.colorbar.png")).unwrap();
    assert_eq!(bar.width, 384);
    assert_eq!(own[0]["colorbar"]["range"], serde_json::json!([-2.7, 2.7]));
    assert!(own[1].get("colorbar").is_none(), "one bar for the series");
}
