//! The `flowmc` binary as a user runs it: output, messages and exit codes.

use std::path::Path;
use std::process::{Command, Output};

fn flowmc(args: &[&str], env: &[(&str, &str)]) -> Output {
    // FLOWMC_BIN: the binary elsewhere than where cargo built it (ci/gpu-check).
    let bin = std::env::var_os("FLOWMC_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_flowmc").into());
    let mut c = Command::new(bin);
    c.args(args).env("FLOWMC_VALIDATION", "1").env_remove("RUST_LOG");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run flowmc")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The one-line error contract: exit `code`, a single stderr line starting
/// `flowmc: error: ` that contains `needle`, nothing on stdout.
fn assert_error(o: &Output, code: i32, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("flowmc: error: ") && err.contains(needle), "{err}");
    assert!(o.stdout.is_empty());
}

fn info_json(extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["info", "--json"];
    args.extend_from_slice(extra);
    let o = flowmc(&args, &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    assert!(!stderr(&o).contains("error"), "validation stayed quiet: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("info --json is JSON")
}

#[test]
fn info_json_reports_lavapipe_with_ray_queries() {
    let v = info_json(&[]);
    assert_eq!(v["validation"], true);
    let devices = v["devices"].as_array().expect("devices");
    assert!(!devices.is_empty());
    for d in devices {
        for key in [
            "name",
            "device_type",
            "driver_name",
            "driver_info",
            "api_version",
            "uuid",
            "subgroup_size",
            "memory_heaps",
            "max_compute_workgroup_size",
        ] {
            assert!(!d[key].is_null(), "{key} in {d}");
        }
    }
    let lavapipe = devices.iter().find(|d| d["driver_id"] == "MESA_LLVMPIPE");
    if std::env::var_os("FLOWMC_TEST_ANY_DEVICE").is_none() {
        let lp = lavapipe.expect("lavapipe is installed (ci/setup)");
        assert!(lp["name"].as_str().unwrap().starts_with("llvmpipe"));
        assert_eq!(lp["device_type"], "cpu");
        assert_eq!(lp["ray_query"], true, "Mesa >= 24.1 lavapipe from bookworm-backports");
        assert_eq!(lp["acceleration_structure"], true);
        assert_eq!(lp["buffer_device_address"], true);
    }
    let chosen = &v["chosen"];
    assert!(chosen["backend"] == "rq" || chosen["backend"] == "bvh");
    assert!(!chosen["backend_reason"].as_str().unwrap().is_empty());
    if devices.len() == 1 && lavapipe.is_some() {
        assert_eq!(chosen["backend"], "bvh", "auto picks bvh on CPU devices");
    }
    assert!(v["shaders"].as_array().unwrap().iter().any(|s| s == "resolve"));
}

#[test]
fn forced_backends_are_reported() {
    let v = info_json(&["--backend", "bvh"]);
    assert_eq!(v["chosen"]["backend"], "bvh");
    assert_eq!(v["chosen"]["backend_reason"], "requested with --backend bvh");
    let v = info_json(&["--backend", "rq"]);
    assert_eq!(v["chosen"]["backend"], "rq");
}

#[test]
fn info_text_names_the_choice() {
    let o = flowmc(&["info"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("render would use: device "), "{out}");
    assert!(out.contains("backend: "), "{out}");
    assert!(out.contains("ray query"), "{out}");
}

#[test]
fn device_selection_errors_are_one_line_exit_2() {
    assert_error(&flowmc(&["info", "--device", "no-such-gpu"], &[]), 2, "--device \"no-such-gpu\": matches no device");
    assert_error(&flowmc(&["info", "--device", "99"], &[]), 2, "no device with index 99");
    let v = info_json(&["--device", "0"]);
    assert_eq!(v["chosen"]["device_index"], 0);
}

#[test]
fn missing_loader_and_missing_driver_say_what_to_install() {
    let o = flowmc(&["info"], &[("FLOWMC_VULKAN_LIBRARY", "/nonexistent/libvulkan.so.1")]);
    assert_error(&o, 1, "no Vulkan loader found");
    assert!(stderr(&o).contains("ci/setup"));
    let o = flowmc(
        &["info"],
        &[("VK_ICD_FILENAMES", "/nonexistent/icd.json"), ("VK_DRIVER_FILES", "/nonexistent/icd.json")],
    );
    assert_error(&o, 1, "no Vulkan device found");
    assert!(stderr(&o).contains("ci/setup"));
}

#[test]
fn bad_flags_exit_2() {
    assert_error(&flowmc(&["info", "--timeout", "0"], &[]), 2, "--timeout");
    let o = flowmc(&["info", "--backend", "cuda"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("invalid value 'cuda'"));
}

fn workdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

fn scene_path() -> String {
    format!("{}/scenes/default.toml", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn grid_method_renders_the_diffusion_curves_deterministically_with_its_figures() {
    let dir = workdir();
    let (out, stats) = (dir.path().join("g.png"), dir.path().join("g.json"));
    let args = |o: &str| {
        vec![
            "render".to_owned(),
            scene_path(),
            "--method".into(),
            "grid".into(),
            "--size".into(),
            "48x48".into(),
            "-o".into(),
            o.to_owned(),
            "--stats".into(),
            stats.to_str().unwrap().to_owned(),
        ]
    };
    let run = |o: &str| {
        let a = args(o);
        flowmc(&a.iter().map(String::as_str).collect::<Vec<_>>(), &[])
    };
    let o = run(out.to_str().unwrap());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let g = &v["grid"];
    assert_eq!((g["levels"].as_u64(), g["supersample"].as_u64()), (Some(16), Some(2)), "{v}");
    assert_eq!(g["grid"], serde_json::json!([96, 96]));
    assert!(g["max_relative_residual"].as_f64().unwrap() <= 1e-5, "{g}");
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!((img.width, img.height), (48, 48));
    // Grays of the lines' sides, not one constant.
    let (lo, hi) = img.data.iter().fold((1.0f32, 0.0f32), |(a, b), v| (a.min(*v), b.max(*v)));
    assert!(lo < 0.2 && hi > 0.8, "range {lo}..{hi}");
    let again = dir.path().join("g2.png");
    assert!(run(again.to_str().unwrap()).status.success());
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap(), "same scene, same bits");
    // A bad [grid] key names itself.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[field]\nanalytic = \"four_centers\"\n[render]\nmethod = \"grid\"\n[grid]\nlevels = 0\n")
        .unwrap();
    assert_error(&flowmc(&["render", bad.to_str().unwrap()], &[]), 2, "[grid] levels = 0");
    // The default scene renders with grid; JSON progress over its levels,
    // a `done` event, the solver in the stats, and a note for sampling flags.
    let out3 = dir.path().join("g3.png");
    let o = flowmc(
        &[
            "render",
            &scene_path(),
            "--size",
            "32x32",
            "--spp",
            "8",
            "--progress",
            "json",
            "-o",
            out3.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("grid renders in one go; its spp does not apply"), "{err}");
    let events: Vec<serde_json::Value> =
        err.lines().filter(|l| l.starts_with('{')).map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(events.iter().any(|e| e["event"] == "progress" && e["levels"] == 16 && e["method"] == "grid"), "{err}");
    assert!(events.last().is_some_and(|e| e["event"] == "done" && e["levels"] == 16), "{err}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(v["method"], "grid", "{v}");
    assert!(v["grid"]["solver"] == "cpu" || v["grid"]["solver"] == "gpu", "{v}");
}

#[test]
fn render_default_scene_writes_a_png() {
    let dir = workdir();
    let out = dir.path().join("d.png");
    let o = flowmc(
        &[
            "render",
            &scene_path(),
            "--method",
            "lines",
            "--size",
            "96x96",
            "--d-sep",
            "0.05",
            "-o",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!((img.width, img.height, img.channels), (96, 96, 1));
    let dark = img.data.iter().filter(|v| **v < 0.5).count();
    assert!(dark > 96 * 96 / 20 && dark < 96 * 96 / 2, "{dark} dark pixels");
    let msg = String::from_utf8(o.stdout).unwrap();
    assert!(msg.contains("lines 96x96") && msg.contains("lines (placement"), "{msg}");
}

#[test]
fn streamlines_json_renders_back_to_the_same_image() {
    let dir = workdir();
    let json = dir.path().join("l.json");
    let o = flowmc(&["streamlines", &scene_path(), "--d-sep", "0.05", "-o", json.to_str().unwrap()], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["domain"], serde_json::json!([-1.0, -1.0, 1.0, 1.0]));
    let line = &v["lines"][0];
    for key in ["points", "fade", "g_left", "g_right", "height", "kind"] {
        assert!(!line[key].is_null(), "{key}");
    }
    assert_eq!(v["params"]["d_sep"], 0.05);
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    let lines = ["--method", "lines", "--size", "64x64"];
    let o =
        flowmc(&[&["render", &scene_path(), "--d-sep", "0.05", "-o", a.to_str().unwrap()][..], &lines].concat(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = flowmc(
        &[&["render", &scene_path(), "--lines", json.to_str().unwrap(), "-o", b.to_str().unwrap()][..], &lines]
            .concat(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn bad_render_input_is_one_line_exit_2_and_writes_nothing() {
    let dir = workdir();
    let d = dir.path();
    std::fs::write(d.join("badkey.toml"), "[field]\nanalytic = \"four_centers\"\n[render]\nspp = 4\ncolour = 1\n")
        .unwrap();
    std::fs::write(d.join("nan.toml"), "[field]\nanalytic = \"four_centers\"\n[streamlines]\nd_sep = nan\n").unwrap();
    std::fs::write(d.join("zero.toml"), "[field]\nexpr = [\"0\", \"0\"]\ndomain = [0, 0, 1, 1]\n").unwrap();
    std::fs::write(d.join("param.toml"), "[field]\nanalytic = \"double_gyre\"\nomega2 = 1\n").unwrap();
    std::fs::write(d.join("lines.json"), "{\"domain\": [0, 0, 1, 1], \"lines\": [{\"points\": [[0, 0]]}]}").unwrap();
    std::fs::write(d.join("empty.json"), "{\"domain\": [-1, -1, 1, 1], \"lines\": []}").unwrap();
    std::fs::write(d.join("outside.json"), "{\"domain\": [-1, -1, 1, 1], \"lines\": [{\"points\": [[5, 5], [6, 6]]}]}")
        .unwrap();
    for m in ["pt", "wos"] {
        let text = format!("lines = \"empty.json\"\n[render]\nmethod = \"{m}\"\nsize = [16, 16]\n");
        std::fs::write(d.join(format!("empty_{m}.toml")), text).unwrap();
    }
    for (name, key) in [
        ("ptwidth", "half_width = -1"),
        ("ptheight", "height = [0, 1.5]"),
        ("ptalpha", "alpha = 0"),
        ("ptdepth", "max_depth = 0"),
    ] {
        let text = format!("[field]\nanalytic = \"four_centers\"\n[render]\nmethod = \"pt\"\n[pt]\n{key}\n");
        std::fs::write(d.join(format!("{name}.toml")), text).unwrap();
    }
    let out = d.join("out.png");
    let o = out.to_str().unwrap();
    let s = |name: &str| d.join(name).to_str().unwrap().to_owned();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["render".into(), s("missing.toml"), "-o".into(), o.into()], "missing.toml: cannot read"),
        (vec!["render".into(), s("badkey.toml"), "-o".into(), o.into()], "badkey.toml: line 5: unknown field `colour`"),
        (vec!["render".into(), s("nan.toml"), "-o".into(), o.into()], "d_sep = NaN"),
        (vec!["render".into(), s("zero.toml"), "-o".into(), o.into()], "zero or undefined everywhere"),
        (vec!["render".into(), s("param.toml"), "-o".into(), o.into()], "unknown key 'omega2'"),
        (vec!["render".into(), scene_path(), "--size".into(), "99999x10".into(), "-o".into(), o.into()], "--size"),
        (vec!["render".into(), scene_path(), "--spp".into(), "0".into(), "-o".into(), o.into()], "spp = 0"),
        (
            vec!["render".into(), scene_path(), "--lines".into(), s("lines.json"), "-o".into(), o.into()],
            "lines.json: lines[0]: 1 points",
        ),
        (vec!["render".into(), scene_path(), "-o".into(), s("no/such/dir/x.png")], "cannot write: its folder"),
        (vec!["render".into(), scene_path(), "-o".into(), s("x.jpg")], "unsupported output format"),
        (
            vec!["render".into(), s("empty_pt.toml"), "-o".into(), o.into()],
            "empty.json: no lines: pt needs at least one",
        ),
        (
            vec!["render".into(), s("empty_wos.toml"), "-o".into(), o.into()],
            "empty.json: no lines: wos needs at least one",
        ),
        (
            vec!["render".into(), scene_path(), "--lines".into(), s("outside.json"), "-o".into(), o.into()],
            "outside.json: every line lies outside the domain",
        ),
        (vec!["render".into(), s("ptwidth.toml"), "-o".into(), o.into()], "[pt] half_width = -1"),
        (vec!["render".into(), s("ptheight.toml"), "-o".into(), o.into()], "[pt] height = [0, 1.5]"),
        (vec!["render".into(), s("ptalpha.toml"), "-o".into(), o.into()], "[pt] alpha = 0"),
        (vec!["render".into(), s("ptdepth.toml"), "-o".into(), o.into()], "[pt] max_depth = 0"),
        (vec!["render".into(), s("field.xyz"), "-o".into(), o.into()], "field.xyz"),
    ];
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let r = flowmc(&args, &[]);
        assert_error(&r, 2, needle);
        assert!(!out.exists(), "{args:?} left an output file");
    }
    let names: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 13, "no temporary files left: {names:?}");
}

#[test]
fn bench_queries_prints_figures_for_each_backend() {
    let o = flowmc(&["bench", "queries", "--segments", "500", "--strips", "500", "--queries", "2000", "--json"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let results = v["results"].as_array().unwrap();
    assert!(!results.is_empty());
    assert_eq!(results[0]["backend"], "bvh");
    for r in results {
        assert!(r["capped_hit_fraction"].as_f64().unwrap() > 0.0);
        if !r["segment_capped_mqps"].is_null() {
            assert!(r["segment_capped_mqps"].as_f64().unwrap() > 0.0);
        }
    }
    assert_error(&flowmc(&["bench", "queries", "--segments", "0"], &[]), 2, "--segments");
}

#[test]
fn bench_sampler_reports_both_samplers_and_refuses_what_it_cannot_measure() {
    let scene = scene_path();
    let args = ["bench", "sampler", "--scene", &scene, "--size", "24x24", "--spp", "8", "--replicas", "3", "--json"];
    let o = flowmc(&args, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let r = v["results"].as_array().unwrap();
    assert_eq!((r[0]["sampler"].as_str(), r[1]["sampler"].as_str()), (Some("sobol"), Some("independent")));
    for x in r {
        assert!(x["mse"].as_f64().unwrap() > 0.0 && x["in_pixel_mse"].as_f64().unwrap() > 0.0, "{x}");
    }
    assert!(v["variance_ratio"].as_f64().unwrap() > 0.0);
    assert_error(&flowmc(&["bench", "sampler", "--method", "lic"], &[]), 2, "not a Monte Carlo method");
    assert_error(&flowmc(&["bench", "sampler", "--replicas", "1"], &[]), 2, "--replicas");
}

#[test]
fn bench_diffusion_reports_wos_and_the_grid_against_one_reference() {
    let scene = scene_path();
    let args =
        ["bench", "diffusion", "--scene", &scene, "--size", "32x32", "--spp", "8", "--reference-spp", "64", "--json"];
    let o = flowmc(&args, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    assert_eq!(names.len(), 5, "{names:?}");
    assert!(
        names[0].starts_with("wos (independent)")
            && names[2].starts_with("wos (mean value caching)")
            && names[4].starts_with("grid, supersample 2"),
        "{names:?}"
    );
    // The grid is no farther from the reference than 8-spp WoS.
    let rmse = |k: usize| rows[k]["rmse"].as_f64().unwrap();
    assert!(rmse(4) < rmse(0), "{rows:?}");
}

#[test]
fn bench_queries_over_a_scenes_streamlines() {
    let scene = scene_path();
    let o = flowmc(
        &["bench", "queries", "--scene", &scene, "--strips", "100", "--queries", "2000", "--repeat", "1", "--json"],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let w = &v["workload"];
    assert_eq!(w["source"], scene.as_str());
    assert!(w["segments"].as_u64().unwrap() > 1000, "{w}");
    // R = 2 d_sep over dense streamlines: nearly every query finds one.
    assert!(v["results"][0]["capped_hit_fraction"].as_f64().unwrap() > 0.9);
    let missing = flowmc(&["bench", "queries", "--scene", "no/such.toml"], &[]);
    assert_error(&missing, 2, "no/such.toml");
}

fn wos_args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let size = if extra.contains(&"--size") { &[][..] } else { &["--size", "48x48"][..] };
    let mut v = vec!["render", "--method", "wos", "-o", out];
    v.extend_from_slice(size);
    v.extend_from_slice(extra);
    v
}

#[test]
fn render_wos_writes_the_image_and_its_stats() {
    let dir = workdir();
    let out = dir.path().join("w.png");
    let stats = dir.path().join("w.json");
    let (o_str, s_str) = (out.to_str().unwrap(), stats.to_str().unwrap());
    let scene = scene_path();
    let mut args = wos_args(o_str, &["--spp", "8", "--stats", s_str, "--seed", "3"]);
    args.insert(1, &scene);
    let o = flowmc(&args, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Without a terminal, progress comes as JSON lines: progress events, then done.
    let events: Vec<serde_json::Value> = stderr(&o)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a JSON line ({e}): {l}")))
        .collect();
    let (last, rest) = events.split_last().expect("progress events on stderr");
    assert_eq!(
        (last["event"].as_str(), last["spp"].as_u64(), last["stopped_by"].as_str()),
        (Some("done"), Some(8), Some("spp"))
    );
    assert_eq!(last["job"], out.to_str().unwrap());
    assert!(!rest.is_empty() && rest.iter().all(|e| e["event"] == "progress" && e["spp_target"] == 8));
    assert!(rest.iter().all(|e| e["samples_per_s"].as_f64().unwrap() > 0.0 && e["eta_s"].as_f64().unwrap() >= 0.0));
    // -q: nothing at all.
    let mut quiet = args.clone();
    quiet.push("-q");
    let q = flowmc(&quiet, &[]);
    assert!(q.status.success() && q.stderr.is_empty(), "{}", stderr(&q));
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!((img.width, img.height, img.channels), (48, 48, 1));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(v["version"], env!("CARGO_PKG_VERSION"));
    assert!(v["driver"].as_str().is_some_and(|d| !d.is_empty()), "{}", v["driver"]);
    // Per-stage times, GPU memory and the placement report.
    assert!(v["stages"]["topology_s"].is_number() && v["stages"]["field_s"].is_number(), "{}", v["stages"]);
    assert!(v["gpu_memory_bytes"][0].as_u64().is_some_and(|b| b > 48 * 48 * 16), "{}", v["gpu_memory_bytes"]);
    let crowded = v["placement"]["crowded_share"].as_f64().unwrap();
    assert!((0.0..0.005).contains(&crowded), "{}", v["placement"]);
    for key in [
        "method",
        "backend",
        "device",
        "size",
        "spp",
        "seed",
        "stopped_by",
        "streamlines_s",
        "build_s",
        "render_s",
        "total_s",
        "samples_per_s",
        "mean_std_error",
    ] {
        assert!(!v[key].is_null(), "stats lack {key}: {v}");
    }
    for key in ["walks", "mean_steps", "step_limit_fraction", "epsilon", "radius_cap"] {
        assert!(!v["wos"][key].is_null(), "stats lack wos.{key}: {v}");
    }
    assert_eq!((v["method"].as_str(), v["spp"].as_u64(), v["seed"].as_u64()), (Some("wos"), Some(8), Some(3)));
    assert_eq!(v["stopped_by"], "spp");
    assert_eq!(v["size"], serde_json::json!([48, 48]));
    assert_eq!(v["wos"]["walks"].as_u64(), Some(48 * 48 * 8));
    // One sample a pixel: the error is unknown, and the stats say so.
    let one = dir.path().join("w1.json");
    let one_png = dir.path().join("w1.png");
    let mut args1 = wos_args(one_png.to_str().unwrap(), &["--spp", "1", "--stats", one.to_str().unwrap()]);
    args1.insert(1, &scene);
    assert!(flowmc(&args1, &[]).status.success());
    let v1: serde_json::Value = serde_json::from_slice(&std::fs::read(&one).unwrap()).unwrap();
    assert!(v1["mean_std_error"].is_null() && v1["spp"] == 1, "{v1}");
    // The same seed again: the same bytes.
    let again = dir.path().join("w2.png");
    let mut args = wos_args(again.to_str().unwrap(), &["--spp", "8", "--seed", "3"]);
    args.insert(1, &scene);
    assert!(flowmc(&args, &[]).status.success());
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
}

#[test]
fn wos_stop_rules_say_which_one_stopped_the_render() {
    let dir = workdir();
    let scene = scene_path();
    for (extra, want) in [
        (vec!["--spp", "100000", "--time", "1"], "time"),
        (vec!["--spp", "100000", "--target-error", "0.05"], "target_error"),
    ] {
        let out = dir.path().join("s.png");
        let stats = dir.path().join("s.json");
        let mut args = wos_args(out.to_str().unwrap(), &extra);
        args.insert(1, &scene);
        args.extend(["--stats", stats.to_str().unwrap()]);
        let o = flowmc(&args, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        assert_eq!(v["stopped_by"], want, "{v}");
        let spp = v["spp"].as_u64().unwrap();
        assert!((1..100000).contains(&spp), "{v}");
        if want == "target_error" {
            assert!(v["mean_std_error"].as_f64().unwrap() <= 0.05, "{v}");
        } else {
            assert!(v["render_s"].as_f64().unwrap() < 3.0, "{v}");
        }
    }
}

/// The cached estimator through the command line: its stats name it, the
/// stop rules count rounds, and the standard error comes from their scatter.
#[test]
fn cached_wos_stops_on_time_and_on_target_error_and_reports_its_lending() {
    let dir = workdir();
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/wos_cache.toml");
    let scene = scene.to_str().unwrap();
    for (extra, want) in
        [(vec!["--spp", "100000", "--time", "1"], "time"), (vec!["--target-error", "0.02"], "target_error")]
    {
        let v = wos_stats_of(scene, dir.path(), &extra);
        assert_eq!(v["stopped_by"], want, "{v}");
        let w = &v["wos"];
        assert_eq!((w["cache"].as_str(), w["strata"].as_u64()), (Some("mean-value"), Some(4)), "{v}");
        // At 16² a ball is mostly smaller than a pixel: few lends, but some.
        assert!(w["lends_per_walk"].as_f64().unwrap() > 0.0, "{v}");
        // The cached pass counts no lane slots: no utilization (was a false 0.0).
        assert!(w.get("lane_utilization").is_none(), "{v}");
        let spp = v["spp"].as_u64().unwrap();
        assert_eq!(w["walks"].as_u64(), Some(spp * 4 * 16 * 16), "{v}");
        if want == "target_error" {
            let e = v["mean_std_error"].as_f64().unwrap();
            assert!(e > 0.0 && e <= 0.02 && spp >= 2, "{v}");
        }
    }
}

/// Renders the default scene as wos at 16² with `extra` and returns its stats.
fn wos_stats(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    wos_stats_of(&scene_path(), dir, extra)
}

/// [`wos_stats`] of another scene.
fn wos_stats_of(scene: &str, dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let out = dir.join("r.png");
    let stats = dir.join("r.json");
    let mut args = vec!["render", scene, "--method", "wos", "--size", "16x16", "-q"];
    args.extend(["-o", out.to_str().unwrap(), "--stats", stats.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let o = flowmc(&args, &[]);
    assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
    serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap()
}

#[test]
fn a_named_stop_rule_is_not_capped_by_the_default_spp() {
    let dir = workdir();
    // At 64 spp (the default) the default scene's mean standard error at 16²
    // is far above 0.006; the target alone goes on until it is met.
    let plain = wos_stats(dir.path(), &[]);
    assert_eq!((plain["spp"].as_u64(), plain["stopped_by"].as_str()), (Some(64), Some("spp")), "{plain}");
    let at_64 = plain["mean_std_error"].as_f64().unwrap();
    assert!(at_64 > 0.006, "64 spp already reach the target: {at_64}");
    let v = wos_stats(dir.path(), &["--target-error", "0.006"]);
    assert_eq!(v["stopped_by"], "target_error", "{v}");
    assert!(v["mean_std_error"].as_f64().unwrap() <= 0.006, "{v}");
    assert!(v["spp"].as_u64().unwrap() > 64, "{v}");
    // Time alone runs for the time (to within a pass), well past 64 spp.
    let v = wos_stats(dir.path(), &["--time", "2"]);
    assert_eq!(v["stopped_by"], "time", "{v}");
    let t = v["render_s"].as_f64().unwrap();
    assert!((1.5..6.0).contains(&t), "--time 2 rendered {t} s: {v}");
    assert!(v["spp"].as_u64().unwrap() > 64, "{v}");
    // Resumed without a spp, a target-error render goes on until the target.
    let first = wos_stats(dir.path(), &["--spp", "16", "--checkpoint", "0"]);
    assert_eq!(first["spp"].as_u64(), Some(16), "{first}");
    let v = wos_stats(dir.path(), &["--resume", "--target-error", "0.006"]);
    assert_eq!(v["resumed_from_spp"].as_u64(), Some(16), "{v}");
    assert_eq!(v["stopped_by"], "target_error", "{v}");
    assert!(v["spp"].as_u64().unwrap() > 64 && v["mean_std_error"].as_f64().unwrap() <= 0.006, "{v}");
    // An explicit spp still caps both, on the command line and in a scene.
    for extra in [&["--spp", "8", "--target-error", "0.001"][..], &["--spp", "8", "--time", "60"]] {
        let v = wos_stats(dir.path(), extra);
        assert_eq!((v["spp"].as_u64(), v["stopped_by"].as_str()), (Some(8), Some("spp")), "{extra:?}: {v}");
    }
    let scene = dir.path().join("capped.toml");
    let text = std::fs::read_to_string(scene_path()).unwrap().replace("[render]", "[render]\nspp = 8");
    assert!(text.contains("spp = 8"), "the default scene has a [render] table");
    std::fs::write(&scene, text).unwrap();
    let v = wos_stats_of(scene.to_str().unwrap(), dir.path(), &["--target-error", "0.001"]);
    assert_eq!((v["spp"].as_u64(), v["stopped_by"].as_str()), (Some(8), Some("spp")), "scene spp: {v}");
}

#[test]
fn ctrl_c_writes_the_image_so_far_and_exits_130() {
    let dir = workdir();
    let out = dir.path().join("i.png");
    let scene = scene_path();
    let mut args = wos_args(out.to_str().unwrap(), &["--spp", "1000000", "--size", "64x64"]);
    args.insert(1, &scene);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_flowmc"))
        .args(&args)
        .env("FLOWMC_VALIDATION", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(3));
    // The shell's builtin kill: a minimal machine may have no kill binary.
    let kill = std::process::Command::new("sh").args(["-c", &format!("kill -INT {}", child.id())]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!(img.width, 64);
}

#[test]
fn bad_wos_input_is_one_line_exit_2_and_writes_nothing() {
    let dir = workdir();
    let d = dir.path();
    let out = d.join("out.png");
    let o = out.to_str().unwrap();
    let scene = scene_path();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_owned()
    };
    let base = "[field]\nanalytic = \"center_saddle\"\n[render]\nmethod = \"wos\"\n";
    let eps = write("eps.toml", &format!("{base}[wos]\nepsilon = 0\n"));
    let steps = write("steps.toml", &format!("{base}[wos]\nmax_steps = 0\n"));
    let key = write("key.toml", &format!("{base}[wos]\nepsilonn = 0.1\n"));
    let gray = write("gray.json", r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0],[1,1]],"g_left":1.5}]}"#);
    let nan = write("nan.json", r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0],[1,1]],"g_right":"x"}]}"#);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["render", &scene, "--spp", "0", "-o", o], "spp = 0"),
        (vec!["render", &scene, "--time=-1", "-o", o], "time = -1"),
        (vec!["render", &scene, "--target-error", "0", "-o", o], "target_error = 0"),
        (vec!["render", &eps, "-o", o], "[wos] epsilon = 0"),
        (vec!["render", &steps, "-o", o], "[wos] max_steps = 0"),
        (vec!["render", &key, "-o", o], "unknown field `epsilonn`"),
        (vec!["render", &scene, "--lines", &gray, "-o", o], "g_left = 1.5"),
        (vec!["render", &scene, "--lines", &nan, "-o", o], "nan.json"),
        (vec!["render", &scene, "-o", "x.tiff"], "unsupported output format"),
        (vec!["render", &scene, "--stats", "s.txt", "-o", o], "must be named *.json"),
    ];
    for (args, needle) in cases {
        let r = flowmc(&args, &[]);
        assert_error(&r, 2, needle);
        assert!(!out.exists(), "{args:?} left an output file");
    }
}

#[test]
fn render_lic_and_its_bad_input() {
    let dir = workdir();
    let out = dir.path().join("l.png");
    let stats = dir.path().join("l.json");
    let scene = scene_path();
    let o = flowmc(
        &[
            "render",
            &scene,
            "--method",
            "lic",
            "--size",
            "64x48",
            "-o",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!((img.width, img.height, img.channels), (64, 48, 1));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!((v["method"].as_str(), v["spp"].as_u64()), (Some("lic"), Some(1)));
    assert_eq!(v["lic"]["taps"].as_u64(), Some(41));
    assert!(v["gpu_s"].as_f64().is_some(), "{v}");
    assert_eq!(v["contrast"]["method"], "none");
    // Equalized LIC has far more contrast than plain LIC.
    let o = flowmc(
        &[
            "render",
            &scene,
            "--method",
            "lic",
            "--size",
            "64x48",
            "--contrast",
            "histeq",
            "-o",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    let (before, after) = (v["contrast"]["rms_before"].as_f64().unwrap(), v["contrast"]["rms_after"].as_f64().unwrap());
    assert!(after > 3.0 * before, "{v}");
    // Colour: an RGB image.
    let o = flowmc(
        &["render", &scene, "--method", "lic", "--size", "32x32", "--color", "speed", "-o", out.to_str().unwrap()],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(flowmc::output::read_image(&out).unwrap().channels, 3);
    let d = dir.path();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_owned()
    };
    let base = "[field]\nanalytic = \"center_saddle\"\n[render]\nmethod = \"lic\"\n";
    let zero = write("zero.toml", &format!("{base}[lic]\nlength = 0\n"));
    let kernel = write("kernel.toml", &format!("{base}[lic]\nkernel = \"tent\"\n"));
    let json = dir.path().join("lines.json");
    assert!(flowmc(&["streamlines", &scene, "-o", json.to_str().unwrap()], &[]).status.success());
    let lines_only =
        write("lines.toml", &format!("lines = {:?}\n[render]\nmethod = \"lic\"\n", json.to_str().unwrap()));
    let bad = d.join("bad.png");
    let b = bad.to_str().unwrap();
    for (args, needle) in [
        (vec!["render", &zero, "-o", b], "[lic] length = 0"),
        (vec!["render", &kernel, "-o", b], "unknown variant `tent`"),
        (vec!["render", &lines_only, "-o", b], "lic needs a [field]"),
        (vec!["render", &scene, "--contrast", "foo", "-o", b], "--contrast"),
        (vec!["render", &scene, "--color", "foo", "-o", b], "--color"),
        (vec!["render", &lines_only, "--method", "wos", "--color", "speed", "-o", b], "--color speed: needs a [field]"),
    ] {
        assert_error(&flowmc(&args, &[]), 2, needle);
        assert!(!bad.exists(), "{args:?} left an output file");
    }
}

#[test]
fn streamlines_as_vtp_hold_what_the_json_holds() {
    let dir = workdir();
    let (json, vtp) = (dir.path().join("l.json"), dir.path().join("l.vtp"));
    let scene = scene_path();
    for out in [&json, &vtp] {
        let o = flowmc(&["streamlines", &scene, "--d-sep", "0.05", "-o", out.to_str().unwrap()], &[]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let text = std::fs::read_to_string(&vtp).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("well-formed VTP");
    let array = |parent: &str, name: &str| -> Vec<f64> {
        let a = doc
            .descendants()
            .find(|n| {
                n.has_tag_name("DataArray")
                    && n.attribute("Name") == Some(name)
                    && n.parent().is_some_and(|p| p.has_tag_name(parent))
            })
            .unwrap_or_else(|| panic!("{parent}/{name}"));
        a.text().unwrap().split_whitespace().map(|v| v.parse().unwrap()).collect()
    };
    let lines = j["lines"].as_array().unwrap();
    let points = array("Points", "Points");
    let offsets = array("Lines", "offsets");
    let fade = array("PointData", "fade");
    assert_eq!(offsets.len(), lines.len());
    let mut k = 0;
    for (i, l) in lines.iter().enumerate() {
        let pts = l["points"].as_array().unwrap();
        assert_eq!(offsets[i] as usize, k + pts.len(), "line {i}");
        for (p, f) in pts.iter().zip(l["fade"].as_array().unwrap()) {
            assert_eq!(
                [points[3 * k], points[3 * k + 1], points[3 * k + 2]],
                [p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), 0.0]
            );
            assert_eq!(fade[k], f.as_f64().unwrap());
            k += 1;
        }
        for key in ["g_left", "g_right", "height"] {
            assert_eq!(array("CellData", key)[i], l[key].as_f64().unwrap(), "line {i} {key}");
        }
        let kind = if l["kind"] == "separatrix" { 1.0 } else { 0.0 };
        assert_eq!(array("CellData", "kind")[i], kind, "line {i} kind");
    }
    assert_eq!(array("FieldData", "domain"), [-1.0, -1.0, 1.0, 1.0]);
    let bad = dir.path().join("l.csv");
    assert_error(
        &flowmc(&["streamlines", &scene, "-o", bad.to_str().unwrap()], &[]),
        2,
        "unsupported streamline format",
    );
    assert!(!bad.exists());
}

#[test]
fn compare_writes_a_labelled_sheet_and_refuses_missing_methods() {
    let dir = workdir();
    let out = dir.path().join("sheet.png");
    let scene = scene_path();
    let o = flowmc(
        &[
            "compare",
            &scene,
            "-o",
            out.to_str().unwrap(),
            "--methods",
            "lines,lic,wos",
            "--size",
            "64x64",
            "--spp",
            "4",
            "--json",
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let panels = v["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 3);
    for (p, m) in panels.iter().zip(["lines", "lic", "wos"]) {
        assert_eq!(p["method"], m);
        assert!(p["label"].as_str().unwrap().starts_with(&format!("{m} — ")), "{p}");
    }
    // Three square panels: auto picks 2 x 2 (closest to a page), gaps and
    // label strips from the panel width.
    let sp = flowmc::compare::Spacing::for_panel(64);
    assert_eq!(v["grid"], serde_json::json!([2, 2]));
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!([img.width, img.height], sp.sheet([64, 64], 2, 2));
    assert_eq!(v["size"], serde_json::json!([img.width, img.height]));
    // Each label strip has ink (dark text on white), the gaps none.
    for (k, p) in panels.iter().enumerate() {
        let [x0, y0] = sp.corner([64, 64], k as u32 / 2, k as u32 % 2);
        assert_eq!((p["x"].as_u64().unwrap() as u32, p["y"].as_u64().unwrap() as u32), (x0, y0));
        let ink = (x0..x0 + 64)
            .flat_map(|x| (y0 + 64..y0 + 64 + sp.label_h).map(move |y| (x, y)))
            .filter(|&(x, y)| img.at(x, y, 0) < 0.5)
            .count();
        assert!(ink > 20, "panel {k}: {ink} dark label pixels");
    }
    assert!((0..img.height).all(|y| img.at(0, y, 0) == 1.0), "the left gap is blank");
    // The full sheet: the four methods, pt from its own denser set, named on its label.
    let full = dir.path().join("full.png");
    let o = flowmc(&["compare", &scene, "-o", full.to_str().unwrap(), "--size", "48x48", "--spp", "2", "--json"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let panels = v["panels"].as_array().unwrap();
    let methods: Vec<&str> = panels.iter().map(|p| p["method"].as_str().unwrap()).collect();
    assert_eq!(methods, ["lines", "lic", "wos", "pt"]);
    let label = panels[3]["label"].as_str().unwrap();
    let n: usize = label.strip_prefix("pt, ").and_then(|l| l.split(' ').next()).and_then(|n| n.parse().ok()).unwrap();
    assert!(n > v["lines"].as_u64().unwrap() as usize, "pt's set ({label}) is not denser than {}", v["lines"]);
    let sp48 = flowmc::compare::Spacing::for_panel(48);
    assert_eq!(flowmc::output::read_image(&full).unwrap().width, sp48.sheet([48, 48], 2, 2)[0]);
    // --color: every panel coloured, and a colour bar under them from
    // viridis(0) at the left to viridis(1) at the right, with its range.
    let colored = dir.path().join("color.png");
    let args = ["compare", &scene, "-o", colored.to_str().unwrap(), "--methods", "lines,wos", "--size", "48x48"];
    let o = flowmc(&[&args[..], &["--spp", "2", "--color", "speed", "--json"]].concat(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let bar = &v["color_bar"];
    assert_eq!(bar["attribute"], "speed");
    assert_eq!(bar["range"][0], 0.0);
    assert!(bar["range"][1].as_f64().unwrap() > 0.0, "{bar}");
    let img = flowmc::output::read_image(&colored).unwrap();
    assert_eq!(v["grid"], serde_json::json!([2, 1]), "two square panels: a column");
    assert!(img.height > sp48.sheet([48, 48], 2, 1)[1], "the bar strip under the panels");
    let r = |k: usize| bar["rect"][k].as_u64().unwrap() as u32;
    let (x0, y, bw) = (r(0), r(1) + r(3) / 2, r(2));
    let near = |x: u32, want: [f32; 3]| (0..3u32).all(|c| (img.at(x, y, c) - want[c as usize]).abs() < 0.03);
    assert!(near(x0, [68.0 / 255.0, 1.0 / 255.0, 84.0 / 255.0]), "bar start is not viridis(0)");
    assert!(near(x0 + bw - 1, [253.0 / 255.0, 231.0 / 255.0, 37.0 / 255.0]), "bar end is not viridis(1)");
    // The panels are coloured: many pixels far from gray.
    let colourful = (sp48.gap..sp48.gap + 48)
        .flat_map(|x| (sp48.gap..sp48.gap + 96).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let c = [img.at(x, y, 0), img.at(x, y, 1), img.at(x, y, 2)];
            c.iter().cloned().fold(0.0f32, f32::max) - c.iter().cloned().fold(1.0f32, f32::min) > 0.15
        })
        .count();
    assert!(colourful > 200, "only {colourful} coloured pixels in the panels");
}

#[test]
fn errors_name_the_scene_file_and_the_missing_arguments() {
    // Regressions: an unknown analytic field did not name the scene file,
    // and a missing argument was cut to "were not provided:".
    let dir = workdir();
    let scene = dir.path().join("af.toml");
    std::fs::write(&scene, "[field]\nanalytic = \"foo\"\n").unwrap();
    let s = scene.to_str().unwrap();
    let out = dir.path().join("o.png");
    let o = flowmc(&["render", s, "-o", out.to_str().unwrap()], &[]);
    assert_error(&o, 2, &format!("{s}: [field] analytic = \"foo\": unknown field"));
    assert_error(&flowmc(&["render"], &[]), 2, "were not provided: <INPUT>");
    assert_error(&flowmc(&["compare", s], &[]), 2, "were not provided: --output <OUTPUT>");
    // A near miss of a flag names the flag meant, on the same line.
    assert_error(&flowmc(&["render", s, "--dsep", "0.03"], &[]), 2, "similar argument exists: '--d-sep'");
    assert_error(&flowmc(&["render", s, "--colour"], &[]), 2, "similar argument exists: '--color'");
    assert!(!out.exists());
}

#[test]
fn compare_series_is_a_convergence_sheet() {
    let dir = workdir();
    let out = dir.path().join("series.png");
    let scene = scene_path();
    let o = flowmc(
        &[
            "compare",
            &scene,
            "-o",
            out.to_str().unwrap(),
            "--methods",
            "wos",
            "--series",
            "1,4,16",
            "--size",
            "48x48",
            "--json",
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let panels = v["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 3);
    let rmse: Vec<f64> =
        panels.iter().map(|p| p["label"].as_str().unwrap().rsplit("RMSE ").next().unwrap().parse().unwrap()).collect();
    // The error against the last falls with spp, and the last is 0.
    assert!(rmse[0] > rmse[1] && rmse[1] > rmse[2] && rmse[2] == 0.0, "{rmse:?}");
    assert_eq!(panels.iter().map(|p| p["spp"].as_u64().unwrap()).collect::<Vec<_>>(), [1, 4, 16]);
    // One method's counts, square panels: auto flows them like a plain sheet.
    let img = flowmc::output::read_image(&out).unwrap();
    let sp = flowmc::compare::Spacing::for_panel(48);
    let [rows, cols] = [v["grid"][0].as_u64().unwrap() as u32, v["grid"][1].as_u64().unwrap() as u32];
    assert_eq!([img.width, img.height], sp.sheet([48, 48], rows, cols));
    // --layout row --letters: one row, lettered labels.
    let row = dir.path().join("row.png");
    let args = ["compare", &scene, "-o", row.to_str().unwrap(), "--methods", "wos", "--series", "1,4,16"];
    let o = flowmc(&[&args[..], &["--panel-size", "48x48", "--layout", "row", "--letters", "--json"]].concat(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["grid"], serde_json::json!([1, 3]));
    let labels: Vec<&str> = v["panels"].as_array().unwrap().iter().map(|p| p["label"].as_str().unwrap()).collect();
    assert!(labels[0].starts_with("(a) 1 spp") && labels[2].starts_with("(c) 16 spp"), "{labels:?}");
    assert_eq!(flowmc::output::read_image(&row).unwrap().width, sp.sheet([48, 48], 1, 3)[0]);
    let bad = dir.path().join("bad.png");
    let b = bad.to_str().unwrap();
    assert_error(
        &flowmc(&["compare", &scene, "-o", b, "--methods", "lic", "--series", "1,4"], &[]),
        2,
        "not a Monte Carlo method",
    );
    assert_error(
        &flowmc(&["compare", &scene, "-o", b, "--methods", "wos", "--series", "4,1"], &[]),
        2,
        "increasing sample counts",
    );
    assert_error(
        &flowmc(&["compare", &scene, "-o", b, "--methods", "wos", "--series", "1,4,16", "--layout", "1x2"], &[]),
        2,
        "--layout 1x2 holds 2 panels, the sheet has 3",
    );
    assert_error(&flowmc(&["compare", &scene, "-o", b, "--layout", "3by2"], &[]), 2, "expected auto, row, column");
    assert!(!bad.exists());
}

#[test]
fn a_wide_field_gets_a_column_sheet() {
    // A 5 : 1 channel (the issue's 2088 x 189 single row): auto stacks the
    // panels into a column a page can hold.
    let dir = workdir();
    let scene = dir.path().join("channel.toml");
    std::fs::write(
        &scene,
        "[field]\nexpr = [\"1 - y*y\", \"0.3*sin(3*x)\"]\ndomain = [0.0, -1.0, 10.0, 1.0]\n\
         [streamlines]\nd_sep = 0.02\n[render]\nsize = [200, 0]\n",
    )
    .unwrap();
    let out = dir.path().join("sheet.png");
    let args = ["compare", scene.to_str().unwrap(), "-o", out.to_str().unwrap(), "--methods", "lines,lic,wos"];
    let o = flowmc(&[&args[..], &["--spp", "2", "--letters", "--json"]].concat(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["grid"], serde_json::json!([3, 1]));
    assert_eq!(v["panel_size"], serde_json::json!([200, 40]));
    let img = flowmc::output::read_image(&out).unwrap();
    assert_eq!([img.width, img.height], flowmc::compare::Spacing::for_panel(200).sheet([200, 40], 3, 1));
    assert!((img.width as f64 / img.height as f64) < 1.5, "{}x{}", img.width, img.height);
    let ys: Vec<u64> = v["panels"].as_array().unwrap().iter().map(|p| p["y"].as_u64().unwrap()).collect();
    assert!(ys[0] < ys[1] && ys[1] < ys[2], "{ys:?}");
    assert!(v["panels"][1]["label"].as_str().unwrap().starts_with("(b) lic"));
}

#[test]
fn a_colour_range_is_shared_and_a_colour_bar_is_drawn() {
    // Speed x + 1 on [-1, 1] and on [-1, 3]: with one --color-range the
    // pixels at equal x (equal speed) get equal colours in both images.
    let dir = workdir();
    let scene = |name: &str, xmax: f64| {
        let p = dir.path().join(name);
        std::fs::write(
            &p,
            format!(
                "[field]\nexpr = [\"x + 1\", \"0\"]\ndomain = [-1.0, -1.0, {xmax}, 1.0]\n[render]\nmethod = \"lines\"\n"
            ),
        )
        .unwrap();
        p
    };
    let (a, b) = (scene("a.toml", 1.0), scene("b.toml", 3.0));
    let render = |s: &Path, size: &str, extra: &[&str]| {
        let out = s.with_extension("png");
        let stats = s.with_extension("json");
        let args = ["render", s.to_str().unwrap(), "-o", out.to_str().unwrap(), "--size", size, "--color", "speed"];
        let st = [
            "--stats",
            stats.to_str().unwrap(),
            "--quiet",
            "--d-sep",
            "0.2",
            "--line-width",
            "3",
            "--line-ends",
            "taper",
        ];
        let o = flowmc(&[&args[..], &st[..], extra].concat(), &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        (flowmc::output::read_image(&out).unwrap(), v)
    };
    let range = ["--color-range", "0,4", "--colormap", "magma"];
    let (ia, va) = render(&a, "32x32", &range);
    let (ib, vb) = render(&b, "64x32", &range);
    assert_eq!(va["color_range"], serde_json::json!([0.0, 4.0]));
    assert_eq!(va["colormap"], "magma");
    assert_eq!(vb["color_range"], va["color_range"]);
    // The lines method colours its ink: the lines run across the whole
    // domain (u = x + 1 > 0), so every ink pixel of a column has that
    // column's speed; 3 px wide, each column's most inked pixel is fully
    // covered, its colour the colormap's exactly.
    let rgb = |img: &flowmc::raster::Raster, x: u32, y: u32| [0, 1, 2].map(|k| img.at(x, y, k));
    let lum = |c: [f32; 3]| c[0] + c[1] + c[2];
    let inked = |img: &flowmc::raster::Raster, x: u32| {
        (0..32).map(|j| rgb(img, x, j)).min_by(|a, b| lum(*a).total_cmp(&lum(*b))).unwrap()
    };
    let worst = (1..31)
        .map(|x| (0..3).map(|k| (inked(&ia, x)[k] - inked(&ib, x)[k]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(worst < 1.5 / 255.0, "equal speeds, ink colours differ by {worst}");
    assert!((0..32).all(|x| lum(rgb(&ia, x, 0)) == 3.0 || lum(rgb(&ia, x, 1)) == 3.0), "white between the lines");
    // Each image's own range: the same speeds differ.
    let (ia, _) = render(&a, "32x32", &[]);
    let (ib, _) = render(&b, "64x32", &[]);
    let differ = (1..31).filter(|&x| (0..3).any(|k| (inked(&ia, x)[k] - inked(&ib, x)[k]).abs() > 0.05)).count();
    assert!(differ > 16, "own percentiles should differ ({differ} columns)");
    // --colorbar append: the image grows by the strip, whose ends are magma's.
    let (img, v) = render(&a, "128x128", &[&range[..], &["--colorbar", "append"]].concat());
    let bar = &v["colorbar"];
    assert_eq!(bar["range"], serde_json::json!([0.0, 4.0]));
    assert!(img.height > 128 && img.width == 128, "{}x{}", img.width, img.height);
    let r = |k: usize| bar["rect"][k].as_u64().unwrap() as u32;
    let y = r(1) + r(3) / 2;
    let near =
        |x: u32, want: [u8; 3]| (0..3u32).all(|c| (img.at(x, y, c) - want[c as usize] as f32 / 255.0).abs() < 0.03);
    assert!(near(r(0), [0, 0, 4]) && near(r(0) + r(2) - 1, [0xfc, 0xfd, 0xbf]), "magma's ends");
    // --colorbar separate: the image keeps its size, the bar is its own file.
    let (img, v) = render(&a, "128x128", &[&range[..], &["--colorbar", "separate"]].concat());
    assert_eq!((img.width, img.height), (128, 128));
    let file = v["colorbar"]["file"].as_str().unwrap();
    assert!(file.ends_with("a.colorbar.png"), "{file}");
    assert_eq!(flowmc::output::read_image(Path::new(file)).unwrap().width, 128);
    // Bad values: one line, nothing written.
    let out = dir.path().join("bad.png");
    let o = flowmc(
        &["render", a.to_str().unwrap(), "-o", out.to_str().unwrap(), "--color", "speed", "--color-range", "2,1"],
        &[],
    );
    assert_error(&o, 2, "needs finite MIN < MAX");
    let o = flowmc(&["render", a.to_str().unwrap(), "-o", out.to_str().unwrap(), "--colormap", "jet"], &[]);
    assert_error(&o, 2, "unknown colormap 'jet'");
    let o = flowmc(&["render", a.to_str().unwrap(), "-o", out.to_str().unwrap(), "--colorbar", "append"], &[]);
    assert_error(&o, 2, "name one with --color speed|vorticity");
    assert!(!out.exists());
}

#[test]
fn time_is_honoured_within_a_tenth_at_2048_squared() {
    // A pass over 4M pixels takes seconds on lavapipe: the render stops
    // part-way through one (rows of equal samples), so --time 10 lands
    // within 1 s of 10 s; where even one sample of every pixel takes
    // longer (a slow machine), a note says so at the start and the render
    // stops after that first pass.
    let dir = workdir();
    let (out, stats) = (dir.path().join("t.png"), dir.path().join("t.json"));
    let args = ["render", &scene_path(), "--method", "wos", "--size", "2048x2048", "--time", "10"];
    let o = flowmc(
        &[&args[..], &["-o", out.to_str().unwrap(), "--stats", stats.to_str().unwrap(), "--progress", "json"]].concat(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(v["stopped_by"], "time");
    let render_s = v["render_s"].as_f64().unwrap();
    let events: Vec<serde_json::Value> = stderr(&o).lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let note = events.iter().find(|e| e["event"] == "note");
    match note {
        None => {
            assert!((render_s - 10.0).abs() <= 1.0, "--time 10 rendered {render_s:.2} s");
            assert!(v["spp"].as_u64().unwrap() >= 1);
            if let Some(m) = v["spp_max"].as_u64() {
                assert_eq!(m, v["spp"].as_u64().unwrap() + 1, "rows ahead by one pass: {v}");
            }
        }
        Some(n) => {
            let text = n["message"].as_str().unwrap();
            assert!(text.contains("one sample of every pixel of 2048x2048 takes about"), "{text}");
            assert_eq!(v["spp"], 1, "{v}");
            // The note came before the render ended, from the first batch.
            let first_progress = events.iter().position(|e| e["event"] == "progress");
            let at = events.iter().position(|e| e["event"] == "note");
            assert!(first_progress.is_none_or(|p| at.unwrap() < p), "the note comes first");
        }
    }
    // --time 0.5: shorter than a pass here; where a pass fits (a GPU), no note.
    let more = ["--time", "0.5", "-o", out.to_str().unwrap(), "--progress", "none", "--stats", stats.to_str().unwrap()];
    let o = flowmc(&[&args[..6], &more].concat(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    let noted = stderr(&o).contains("flowmc: note: --time 0.5 s: one sample of every pixel");
    assert_eq!(noted, v["render_s"].as_f64().unwrap() > 0.6, "{} {v}", stderr(&o));
}
