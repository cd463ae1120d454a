//! Fuzzes the batch manifest (jobs.toml): parsing, grid expansion, and each
//! job's overrides.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| flowmc::fuzzing::manifest(data));
