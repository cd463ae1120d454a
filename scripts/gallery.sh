#!/usr/bin/env bash
# Regenerates the README's pictures under docs/img/ (release build first).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin flowmc
flowmc=target/release/flowmc
"$flowmc" render scenes/default.toml -q -o docs/img/default.grid.png
"$flowmc" render scenes/strips.toml -q -o docs/img/strips.pt.png
"$flowmc" compare scenes/default.toml -o docs/img/compare.png --size 256x256 --contrast histeq
"$flowmc" compare scenes/default.toml -o docs/img/series.png --methods wos,pt --series 1,4,16,64,256 --size 160x160
"$flowmc" render scenes/vortex_street.toml -q -o docs/img/vortex_street.lines.png --size 768x384
"$flowmc" render scenes/borro_slice.toml --method lines -q -o docs/img/borro_slice.lines.png --size 384x384
"$flowmc" render scenes/karman_cfd_co.toml -q -o docs/img/karman_cfd_co.lines.png --size 768x0
