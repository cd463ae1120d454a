//! The `flowmc` binary as a user runs it: output, messages and exit codes.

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
    assert!(out.contains("render would use: device 0") || out.contains("render would use: device"), "{out}");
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
