//! What a batch keeps between its jobs: the last streamline sets and the
//! last GPU passes (their geometry, acceleration structure and pipeline),
//! each under the key of everything it was made from (keys.rs).

use std::sync::Arc;

use crate::render::runner::Pass;
use crate::streamlines::Streamlines;

/// How many streamline sets a [`RenderCache`] keeps.
const CACHED_LINE_SETS: usize = 4;

#[derive(Default)]
pub struct RenderCache {
    lines: Vec<(u64, Arc<Streamlines>)>,
    passes: Vec<(u64, Box<dyn Pass>)>,
}

impl RenderCache {
    /// Drops everything (GPU objects first: before their context goes).
    pub fn clear(&mut self) {
        self.passes.clear();
        self.lines.clear();
    }

    /// The streamline set under `key`.
    pub(crate) fn lines(&self, key: u64) -> Option<Arc<Streamlines>> {
        self.lines.iter().find(|(k, _)| *k == key).map(|(_, l)| l.clone())
    }

    /// Keeps `lines` under `key` (the oldest set goes).
    pub(crate) fn keep_lines(&mut self, key: u64, lines: Arc<Streamlines>) {
        self.lines.retain(|(k, _)| *k != key);
        self.lines.push((key, lines));
        if self.lines.len() > CACHED_LINE_SETS {
            self.lines.remove(0);
        }
    }

    /// Takes the pass under `key` out of the cache, its counters reset.
    pub(crate) fn take_pass(&mut self, key: u64) -> Option<Box<dyn Pass>> {
        let i = self.passes.iter().position(|(k, _)| *k == key)?;
        let (_, mut pass) = self.passes.remove(i);
        pass.reset_counters();
        Some(pass)
    }

    /// Keeps `pass` under `key`: the last pass of each method (a batch
    /// alternating methods keeps one of each).
    pub(crate) fn keep_pass(&mut self, key: u64, pass: Box<dyn Pass>) {
        self.passes.retain(|(k, p)| *k != key && p.name() != pass.name());
        self.passes.push((key, pass));
    }
}
