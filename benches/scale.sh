#!/usr/bin/env bash
# Cost per megapixel and peak memory as images grow: the diffuse seed preset
# with every default AOV from 1 to 268 Mpix, then 1074 Mpix with beauty and
# steps. Prints a Markdown table; peak memory is GNU time's "Maximum resident
# set size". Needs the release binary (cargo build --release) and about
# 3 GB of free disk in the output folder for the 16384x16384 EXR.
#
#   benches/scale.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
vkmarch=target/release/vkmarch
out=${1:-$(mktemp -d)}
mkdir -p "$out"
echo "| size | Mpix | AOVs | wall s | GPU s | ms per Mpix | peak RSS MB | EXR MB |"
echo "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |"
run() {
    local side=$1 aovs=$2
    /usr/bin/time -v -o "$out/time.txt" "$vkmarch" render examples/seed/diffuse.toml \
        --width "$side" --height "$side" --aov "$aovs" --quiet \
        --stats "$out/stats.json" -o "$out/scale.exr"
    python3 - "$side" "$aovs" "$out" <<'PY'
import json, os, re, sys
side, aovs, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
stats = json.load(open(f"{out}/stats.json"))
time = open(f"{out}/time.txt").read()
rss_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", time).group(1))
mpix = side * side / 1e6
wall = stats["total_ms"] / 1e3
gpu = (stats["gpu_ms"] or 0) / 1e3
size = os.path.getsize(f"{out}/scale.exr") / 1e6
print(f"| {side}x{side} | {mpix:.1f} | {aovs} | {wall:.1f} | {gpu:.1f} | {stats['total_ms'] / mpix:.0f} | {rss_kb / 1024:.0f} | {size:.0f} |")
PY
    rm -f "$out/scale.exr"
}
for side in 1024 2048 4096 8192 16384; do
    run "$side" default
done
run 32768 beauty,steps
