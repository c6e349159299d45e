#!/usr/bin/env bash
# A Slurm job array rendering one animation: task I of N renders frames
# k of the range with k mod N == I (interleaved, so every task gets a
# similar mix of cheap and expensive frames). `--shard auto` reads
# SLURM_ARRAY_TASK_ID/_MIN/_COUNT/_STEP; `--skip-existing` makes a requeued
# or resubmitted task resume where it stopped instead of starting over.
#
#   sbatch --export=ALL,SCENE=examples/orbit.toml,OUT=/shared/orbit deploy/slurm/render-array.sbatch
#
#SBATCH --job-name=vkmarch
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --gpus-per-task=1
#SBATCH --time=02:00:00
#SBATCH --requeue
# SIGTERM 60 s before the time limit: vkmarch then finishes the tile in
# flight, removes its temporaries and exits 143; the frames already written
# are whole. `B:` sends it to the batch step, where vkmarch runs (exec, no
# srun): without it Slurm signals job steps only, and vkmarch would hear
# nothing until the limit itself. To stop a task by hand, likewise:
#   scancel --batch --signal=TERM JOBID_TASK
#SBATCH --signal=B:TERM@60
#SBATCH --output=vkmarch-%A_%a.log
set -euo pipefail

SCENE=${SCENE:-examples/orbit.toml}
OUT=${OUT:-renders}
FRAMES=${FRAMES:-0..240}

mkdir -p "$OUT"
# exec: the signal goes to vkmarch itself, not to this shell.
exec vkmarch render "$SCENE" \
  --frames "$FRAMES" \
  --shard auto \
  --skip-existing \
  -o "$OUT/frame_####.exr" \
  --png "$OUT/frame_####.png"
