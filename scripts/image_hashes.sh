#!/usr/bin/env bash
# Prints a SHA-256 of every bundled scene rendered with every method (and
# both geometry backends for wos and pt), and of its placed streamlines, so
# that a refactoring can be shown to change no bit:
#
#   scripts/image_hashes.sh target/release/flowmc > before.txt
#   ... change the code, rebuild ...
#   scripts/image_hashes.sh target/release/flowmc > after.txt && diff before.txt after.txt
#
# Small images and few samples (the same seed on the same device gives the
# same bits whatever the size, so a small render shows what a large one
# would). EXR holds the raw float values, so no rounding hides a difference.
set -euo pipefail
cd "$(dirname "$0")/.."
flowmc=${1:-target/release/flowmc}
size=${FLOWMC_HASH_SIZE:-64x0}
spp=${FLOWMC_HASH_SPP:-4}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for scene in scenes/*.toml; do
  name=$(basename "$scene" .toml)
  if "$flowmc" streamlines "$scene" -o "$tmp/l.json" >/dev/null 2>&1; then
    echo "$name streamlines - $(sha256sum <"$tmp/l.json" | cut -c1-16)"
  else
    echo "$name streamlines - error"
  fi
  for run in lines:auto lic:auto wos:bvh wos:rq pt:bvh pt:rq; do
    method=${run%%:*}
    backend=${run##*:}
    out="$tmp/$name.$method.exr"
    if "$flowmc" render "$scene" --method "$method" --backend "$backend" --size "$size" --spp "$spp" \
      -q -o "$out" >/dev/null 2>"$tmp/err"; then
      echo "$name $method $backend $(sha256sum <"$out" | cut -c1-16)"
    else
      echo "$name $method $backend error: $(head -c 120 "$tmp/err" | tr '\n' ' ')"
    fi
  done
done
