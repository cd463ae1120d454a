//! Shared test helpers: every GPU test runs with the validation layer, and a
//! validation error (including objects leaked at device destruction) fails it.
#![allow(dead_code)]

use std::sync::Arc;

use flowmc::gpu::{BackendRequest, Context, ContextOptions, ValidationLog};

/// A validated context; checks the validation log when dropped.
pub struct Gpu {
    ctx: Option<Arc<Context>>,
    log: Arc<ValidationLog>,
    /// Errors this test provokes on purpose.
    pub expected_errors: u64,
}

impl Gpu {
    pub fn new(backend: BackendRequest) -> Gpu {
        let options = ContextOptions { validation: true, backend, ..ContextOptions::default() };
        let ctx = Context::new(&options).unwrap_or_else(|e| panic!("creating a validated Vulkan context: {e}"));
        let log = ctx.validation().clone();
        Gpu { ctx: Some(ctx), log, expected_errors: 0 }
    }

    pub fn ctx(&self) -> &Arc<Context> {
        self.ctx.as_ref().expect("live")
    }

    pub fn log(&self) -> &Arc<ValidationLog> {
        &self.log
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        let ctx = self.ctx.take().expect("live");
        assert_eq!(Arc::strong_count(&ctx), 1, "GPU objects outlive the test's context");
        drop(ctx);
        if !std::thread::panicking() {
            assert_eq!(
                self.log.errors(),
                self.expected_errors,
                "Vulkan validation errors:\n{}",
                self.log.messages().join("\n")
            );
        }
    }
}

/// How many pixels differ beyond the Bonferroni-corrected two-sided
/// threshold (family-wise α = 1e-3); pixels without noise on both sides
/// must agree to 1e-5.
pub fn z_test_failures(a_mean: &[f64], a_se: &[f64], b_mean: &[f64], b_se: &[f64]) -> (usize, f64) {
    let n = a_mean.len();
    // Two-sided p = 1e-3 / n; z from the normal tail (n ≤ 4096: z ≤ 5.6).
    let z_crit = normal_quantile_upper(1e-3 / (2.0 * n as f64));
    let mut failures = 0;
    let mut worst: f64 = 0.0;
    for k in 0..n {
        let d = a_mean[k] - b_mean[k];
        let s = (a_se[k] * a_se[k] + b_se[k] * b_se[k]).sqrt();
        let z = if s > 0.0 {
            d.abs() / s
        } else if d.abs() < 1e-5 {
            0.0
        } else {
            f64::INFINITY
        };
        worst = worst.max(z);
        if z > z_crit {
            failures += 1;
        }
    }
    (failures, worst)
}

/// The upper-tail quantile of the standard normal (bisection on erfc).
pub fn normal_quantile_upper(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if 0.5 * erfc(mid / std::f64::consts::SQRT_2) > p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// erfc (Numerical Recipes' Chebyshev fit, relative error < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Pearson's chi-square of `observed` against `n · expected` (bins with an
/// expectation under 5 pooled), as the upper-tail p-value (Wilson–Hilferty):
/// the one chi-square harness of every sampling test (Mitsuba's shared
/// chi2 test is the model).
pub fn chi_square_p(observed: &[f64], expected: &[f64], n: f64) -> f64 {
    let mut chi2 = 0.0;
    let mut dof = 0usize;
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (&o, &e) in observed.iter().zip(expected) {
        let e = e * n;
        if e < 5.0 {
            pool_o += o;
            pool_e += e;
            continue;
        }
        chi2 += (o - e) * (o - e) / e;
        dof += 1;
    }
    if pool_e >= 5.0 {
        chi2 += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        dof += 1;
    } else if pool_o > 5.0 + 5.0 * pool_e {
        return 0.0; // samples where the pdf says there are none
    }
    let k = (dof - 1) as f64;
    let z = ((chi2 / k).powf(1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// Writes `body` as a scene in `dir`, renders it with the flowmc binary to a
/// PNG beside it (the command must succeed) and returns the image's path.
pub fn render_scene_file(dir: &std::path::Path, body: &str) -> std::path::PathBuf {
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, body).unwrap();
    let out = dir.join("scene.png");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_flowmc"))
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    out
}
