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
