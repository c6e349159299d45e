#!/usr/bin/env bash
# The orbit sequence (examples/orbit.toml, 1280x720, beauty only) rendered
# with each --specialize choice in turn, ROUNDS times alternated: the median
# and summed GPU time per frame, the kernels compiled and their compile time
# (naga + pipeline creation), from --stats. Needs the release binary.
#
#   benches/specialize.sh [FRAMES] [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-24}
rounds=${2:-2}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for ((round = 0; round < rounds; round++)); do
    for choice in never auto always; do
        rm -f "$out"/*.json
        start=$(date +%s.%N)
        target/release/vkmarch --quiet render examples/orbit.toml --width 1280 --height 720 \
            --frames "0..$frames" --aov beauty -o "$out/f_####.exr" \
            --specialize "$choice" --stats "$out/f_####.json"
        wall=$(echo "$(date +%s.%N) - $start" | bc)
        python3 - "$choice" "$wall" "$out" <<'PY'
import glob, json, statistics, sys
choice, wall, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
stats = [json.load(open(f)) for f in sorted(glob.glob(f"{out}/f_*.json"))]
gpu = [s["gpu_ms"] for s in stats]
compiled = [s for s in stats if s["naga_ms"] is not None]
compile_ms = sum(s["naga_ms"] + s["pipeline_ms"] for s in compiled)
print(f"{choice:6s} {len(stats)} frames: GPU median {statistics.median(gpu):6.1f} ms, "
      f"sum {sum(gpu):7.1f} ms; {len(compiled)} kernels compiled in {compile_ms:6.1f} ms; "
      f"wall {wall:5.2f} s")
PY
    done
done
