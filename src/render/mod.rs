//! The render passes (wos, pt, lic, lines), the runner every GPU pass plugs
//! into (runner.rs), and the stages they share:
//! progressive accumulation and its resolve. GPU passes record through the safe API of
//! `gpu::command`; no `unsafe` here.

pub mod accumulate;
pub mod color;
pub mod grid;
pub mod kernel;
pub mod lic;
pub mod lines;
pub mod method;
pub mod pathtrace;
pub mod post;
pub mod runner;
pub mod sampler;
pub mod vector;
pub mod wos;
pub mod wos_cache;

pub use method::{Method, MethodStats, make_pass};
