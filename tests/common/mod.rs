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
