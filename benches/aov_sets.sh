#!/usr/bin/env bash
# What an AOV set costs a batch frame: the EXR's bytes and the render's
# wall time end to end (trace, readback, deflate, write), for examples/lit.toml
# and examples/fifty-blend.toml at 960x540, each set alternated with the
# others in every round. Prints one Markdown row per scene and set, medians
# of ROUNDS. Needs the release binary (cargo build --release) and python3.
# SCENES (space-separated) replaces the two scenes.
#
#   [SCENES="examples/lit.toml"] benches/aov_sets.sh [ROUNDS] [SET ...]
set -euo pipefail
cd "$(dirname "$0")/.."
vkmarch=target/release/vkmarch
rounds=${1:-5}
shift || true
sets=("$@")
if [ "${#sets[@]}" -eq 0 ]; then
    sets=(all default beauty,steps,depth,normal,object,termination,cryptomatte)
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for scene in ${SCENES:-examples/lit.toml examples/fifty-blend.toml}; do
    # One render first, so every set meets a compiled kernel in Mesa's cache.
    "$vkmarch" --quiet render "$scene" --width 960 --height 540 -o "$out/warm.exr"
    for ((round = 0; round < rounds; round++)); do
        for set in "${sets[@]}"; do
            "$vkmarch" --quiet render "$scene" --width 960 --height 540 --aov "$set" \
                -o "$out/f.exr" --stats "$out/f.json"
            python3 -c 'import json, os, sys; j = json.load(open(sys.argv[1])); print(sys.argv[3], sys.argv[4], os.path.getsize(sys.argv[2]), j["total_ms"], j["gpu_ms"], j["encode_ms"], len(j["outputs"]))' \
                "$out/f.json" "$out/f.exr" "$scene" "$set" >>"$out/rows"
        done
    done
done
python3 - "$out/rows" <<'EOF'
import collections, statistics, sys
rows = collections.defaultdict(list)
for line in open(sys.argv[1]):
    scene, aovs, size, total, gpu, encode, _ = line.split()
    rows[(scene, aovs)].append((int(size), float(total), float(gpu), float(encode)))
print("| scene | --aov | EXR MB | end to end ms | GPU ms | encode ms |")
print("| --- | --- | ---: | ---: | ---: | ---: |")
for (scene, aovs), runs in rows.items():
    size, total, gpu, encode = (statistics.median(c) for c in zip(*runs))
    print(f"| {scene} | {aovs} | {size / 1e6:.2f} | {total:.0f} | {gpu:.0f} | {encode:.0f} |")
EOF
