//! Fuzzes the NetCDF reader (netcdf-reader: classic and NetCDF-4/HDF5) and
//! everything after it on the CPU: the velocity pair, coordinates, masks,
//! topology and placement (d_sep 0.05), under libFuzzer's time limit
//! (scripts/fuzz.sh), so unbounded work counts as a crash.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| flowmc::fuzzing::grid_file(data, "nc"));
