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
# Figures (issue 23): the four methods of a wide field in the auto layout,
# a colour series on one scale with its bar, lines with arrows as SVG and PNG.
"$flowmc" compare scenes/karman_cfd_co.toml -o docs/img/karman_compare.png --panel-size 512x0 --letters --spp 64
"$flowmc" batch examples/colour_series/series.toml --force -q --summary "${TMPDIR:-/tmp}/flowmc-series.summary.json"
cp examples/colour_series/out/gyre_t0.png examples/colour_series/out/gyre_t2_5.png \
  examples/colour_series/out/gyre_t7_5.png examples/colour_series/out/gyre_t0.colorbar.png docs/img/
# A finite-element mesh as read (issue 21): scikit-fem's flow past a cylinder.
"$flowmc" compare scenes/cylinder_fem.toml -o docs/img/cylinder_fem_compare.png --panel-size 1100x0 --letters --spp 64
lines=(--method lines --arrows --color speed --colormap viridis --line-width-by speed --line-width 2.5 --size 384x384 -q)
"$flowmc" render scenes/spiral_foci.toml "${lines[@]}" -o docs/img/spiral_foci.arrows.svg
"$flowmc" render scenes/spiral_foci.toml "${lines[@]}" --line-ends taper -o docs/img/spiral_foci.arrows.png
# A periodic turbulence snapshot (pyqg; issue 21): the sheet, and wos and pt tiled 2 x 2 (no seam).
"$flowmc" compare scenes/turbulence.toml -o docs/img/turbulence_compare.png --panel-size 320x0 --letters --spp 64
"$flowmc" render scenes/turbulence.toml --method wos --spp 64 --size 160x160 -o /tmp/turbulence_wos.png
"$flowmc" render scenes/turbulence.toml --method pt --spp 64 --size 160x160 -o /tmp/turbulence_pt.png
"$flowmc" render scenes/turbulence.toml --method lic --size 160x160 -o /tmp/turbulence_lic.png
python3 scripts/tile.py docs/img/turbulence_tiled.png 2 2 /tmp/turbulence_wos.png /tmp/turbulence_pt.png /tmp/turbulence_lic.png
