//! flowmc's integration tests, as one test binary: each module was a
//! binary of its own, and linking the whole library 16 times was most of a
//! clean test build on two cores. GPU tests run with the validation layer on
//! (common.rs), and a validation error fails them.

mod common;

mod batch;
mod checkpoint;
mod cli;
mod corpus;
mod golden;
mod gpu;
mod grid;
mod layout;
mod lic;
mod loaders;
mod mesh;
mod mitsuba;
mod netcdf;
mod periodic;
mod placement;
mod pt;
mod queries;
mod scenes;
mod streamlines;
mod vector;
mod wos;
mod wos_cache;
