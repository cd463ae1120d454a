//! flowmc: Monte Carlo 2D flow visualization (Tian & Günther, "Monte Carlo
//! Methods for 2D Flow Visualization"): diffusion-curve images by
//! Walk-on-Spheres, path-traced streamline strips, and the LIC and
//! evenly-spaced-lines baselines, on the GPU through Vulkan.
//!
//! The pipeline (DESIGN.md): scene -> field -> topology -> streamlines ->
//! geometry -> gpu -> pass -> accumulate -> post -> output. Everything before
//! `gpu` is plain Rust on plain data; only `gpu` and `render` touch Vulkan.

pub mod batch;
pub mod bench;
pub mod checkpoint;
pub mod compare;
pub mod error;
pub mod export;
pub mod field;
pub mod fuzzing;
pub mod geometry;
pub mod gpu;
pub mod info;
pub mod integrate;
pub mod job;
pub mod output;
pub mod raster;
pub mod reference;
pub mod render;
pub mod rng;
pub mod scene;
pub mod streamlines;
pub mod topology;

pub use error::Error;
