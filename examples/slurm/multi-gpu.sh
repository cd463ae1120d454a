#!/bin/bash
# Render a flowmc manifest on one machine with several GPUs: one process per
# GPU, each a shard of the jobs, each on its own device.
#
#   examples/slurm/multi-gpu.sh jobs.toml        # all GPUs `flowmc info` lists
#   GPUS="0 2" examples/slurm/multi-gpu.sh jobs.toml
#
# Exits non-zero when any shard had a failing job; the shards' summaries are
# jobs.shard-I-of-N.summary.json next to the manifest.
set -euo pipefail
manifest=${1:?usage: multi-gpu.sh jobs.toml}
if [ -z "${GPUS:-}" ]; then
  # Device indices of the GPUs (not CPU drivers such as lavapipe).
  GPUS=$(flowmc info --json | python3 -c '
import json, sys
d = json.load(sys.stdin)["devices"]
print(" ".join(str(i) for i, x in enumerate(d) if x["device_type"] != "cpu"))')
fi
read -r -a gpus <<<"$GPUS"
n=${#gpus[@]}
[ "$n" -gt 0 ] || { echo "multi-gpu.sh: no GPU found (set GPUS)" >&2; exit 1; }
pids=()
for i in "${!gpus[@]}"; do
  flowmc --device "${gpus[$i]}" batch "$manifest" --shard "$i/$n" --checkpoint 300 --resume \
    >"flowmc-shard-$i.log" 2>&1 &
  pids+=($!)
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=1; done
exit $status
