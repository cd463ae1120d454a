//! Fuzzes scene TOML parsing and validation, then places the streamlines of
//! an analytic or expression field it names (d_sep 0.05).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| flowmc::fuzzing::scene(data));
