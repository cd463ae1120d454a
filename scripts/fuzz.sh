#!/usr/bin/env bash
# scripts/fuzz.sh [SECONDS] [TARGET...] — runs flowmc's cargo-fuzz targets
# (fuzz/fuzz_targets/: the five grid loaders and the mesh readers (.vtu,
# .vts, .vtr, .vtp, .vtm; legacy meshes through grid_vtk), NetCDF, with topology and placement,
# scene TOML, lines.json, the batch manifest), each for SECONDS (default 15;
# CI runs this), with libFuzzer's 10 s time limit per input, so unbounded work
# counts as a crash like a panic does. Longer on demand: scripts/fuzz.sh 3600.
#
# Seeds: the bundled samples (scenes/, scenes/data/) and the malformed-input
# corpus (tests/corpus/), copied into fuzz/corpus/TARGET/ (not committed);
# crashes land in fuzz/artifacts/TARGET/. Prints executions per target and
# exits 1 if any target crashed or timed out. Needs cargo-fuzz
# (`cargo install cargo-fuzz`); builds with `-s none` on the stable toolchain.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-15}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(grid_vtk grid_vti grid_am grid_npy grid_nrrd mesh_vtu mesh_vts mesh_vtr mesh_vtp mesh_vtm grid_nc scene lines_json manifest)
command -v cargo-fuzz >/dev/null 2>&1 || { echo "fuzz.sh: cargo-fuzz is not installed (cargo install cargo-fuzz)" >&2; exit 2; }

seed() { # target, file patterns...
  local dir=fuzz/corpus/$1; shift
  mkdir -p "$dir"
  local f
  for f in "$@"; do [ -f "$f" ] && cp -f "$f" "$dir/"; done
  return 0
}
shopt -s nullglob
seed grid_vtk scenes/data/*.vtk tests/corpus/*.vtk tests/data/mesh/*.vtk
seed grid_vti scenes/data/*.vti tests/corpus/*.vti tests/data/hang/*.vti
seed grid_am scenes/data/*.am tests/corpus/*.am tests/data/hang/*.am
seed grid_npy scenes/data/*.npy tests/corpus/*.npy
seed grid_nrrd scenes/data/*.nrrd tests/corpus/*.nrrd tests/corpus/*.nhdr
seed mesh_vtu tests/data/mesh/*.vtu tests/corpus/mesh_*.vtu
seed mesh_vts tests/data/mesh/*.vts
seed mesh_vtr tests/data/mesh/*.vtr tests/corpus/mesh_*.vtr
seed mesh_vtp tests/data/mesh/*.vtp
seed mesh_vtm tests/data/mesh/*.vtm tests/corpus/mesh_*.vtm
seed grid_nc tests/data/netcdf/*.nc tests/corpus/nc_*.nc
seed scene scenes/*.toml tests/corpus/scene_*.toml tests/data/*.toml
seed lines_json tests/corpus/lines_*.json tests/data/look/*.json
seed manifest tests/corpus/manifest_*.toml examples/jobs.toml

(cd fuzz && cargo fuzz build -s none)
status=0
for t in "${targets[@]}"; do
  log=fuzz/$t.log
  set +e
  (cd fuzz && cargo fuzz run -s none "$t" "corpus/$t" -- \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -max_len=262144 -print_final_stats=1) >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  if [ $rc -ne 0 ]; then
    status=1
    what=$(grep -m1 -E 'ERROR: libFuzzer|panicked|deadly signal|timeout' "$log" || echo "exit $rc")
    echo "fuzz: $t: CRASH after $execs executions: $what (see $log, fuzz/artifacts/$t/)"
  else
    echo "fuzz: $t: $execs executions in ${seconds} s, no crash"
  fi
done
exit $status
