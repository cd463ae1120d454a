#!/bin/bash
# Render a flowmc manifest over a Slurm job array: each array task is one
# shard (flowmc reads SLURM_ARRAY_TASK_ID/_MIN/_MAX itself), on one GPU.
#
#   sbatch --array=0-7 examples/slurm/flowmc-array.sbatch jobs.toml
#
# Requeue-safe: jobs already rendered with the same parameters are skipped,
# and Monte Carlo jobs checkpoint every 5 minutes and resume where they were.
#SBATCH --job-name=flowmc
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=flowmc-%A_%a.log
set -euo pipefail
manifest=${1:?usage: sbatch --array=0-N flowmc-array.sbatch jobs.toml}
# Progress goes to the log as JSON lines (stderr is not a terminal).
exec flowmc batch "$manifest" --checkpoint 300 --resume
