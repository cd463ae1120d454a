//! Fuzzes the .vts mesh reader and everything after it on the CPU: the mesh
//! check and point location, topology and placement (d_sep 0.05), all under
//! libFuzzer's time limit (scripts/fuzz.sh), so unbounded work counts as a crash.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| flowmc::fuzzing::grid_file(data, "vts"));
