//! Fuzzes the streamline interchange file (lines.json) reader.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| flowmc::fuzzing::lines_json(data));
