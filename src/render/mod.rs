//! The render passes (wos, pt, lic, lines) and the stages they share:
//! progressive accumulation and its resolve. GPU passes record through the safe API of
//! `gpu::command`; no `unsafe` here.

pub mod accumulate;
pub mod lines;
