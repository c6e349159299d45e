#!/usr/bin/env bash
# 240 frames of examples/orbit.toml at 1280x720 (EXR with the default AOVs
# and the beauty PNG per frame) rendered by one process, then by one process
# per frame, back to back on the same machine. Prints both wall times and
# their ratio. Needs the release binary (cargo build --release).
#
#   benches/sequence.sh [FRAMES]
set -euo pipefail
cd "$(dirname "$0")/.."
vkmarch=target/release/vkmarch
frames=${1:-240}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
size=(--width 1280 --height 720)
start=$(date +%s.%N)
"$vkmarch" --quiet render examples/orbit.toml "${size[@]}" --frames "0..$frames" \
    -o "$out/one_####.exr" --png "$out/one_####.png"
one=$(echo "$(date +%s.%N) - $start" | bc)
start=$(date +%s.%N)
for ((f = 0; f < frames; f++)); do
    "$vkmarch" --quiet render examples/orbit.toml "${size[@]}" --frames "$f" \
        -o "$out/each_####.exr" --png "$out/each_####.png"
done
each=$(echo "$(date +%s.%N) - $start" | bc)
echo "$frames frames at 1280x720: one process ${one} s, one process per frame ${each} s, ratio $(echo "scale=2; $each / $one" | bc)"
