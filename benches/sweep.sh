#!/usr/bin/env bash
# What one new value costs a session that sees many (watch, a batch sweep):
# with a specialised kernel, naga, the driver's pipeline creation, its
# deferred compile at the first dispatch (jit_ms) and the trace; with the
# generic kernel, compiled once, the trace alone. Each render is a fresh
# process with Mesa's shader cache off (a new value is a new kernel, which
# no cache holds), beauty and steps, specialised and generic alternated.
# Prints one Markdown row per scene and size, medians of RUNS. Needs the
# release binary (cargo build --release) and python3.
#
#   benches/sweep.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
vkmarch=target/release/vkmarch
runs=${1:-3}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for scene in examples/seed/displaced.toml examples/lit.toml examples/fifty-blend.toml; do
    for size in 480x270 960x540; do
        for ((run = 0; run < runs; run++)); do
            for specialize in always never; do
                MESA_SHADER_CACHE_DISABLE=true "$vkmarch" --quiet render "$scene" \
                    --width "${size%x*}" --height "${size#*x}" --aov beauty,steps \
                    --specialize "$specialize" -o "$out/s.exr" --stats "$out/s.json"
                python3 -c 'import json, sys; j = json.load(open(sys.argv[1])); print(sys.argv[2], sys.argv[3], sys.argv[4], j["naga_ms"], j["pipeline_ms"], j["jit_ms"], j["gpu_ms"])' \
                    "$out/s.json" "$scene" "$size" "$specialize" >>"$out/rows"
            done
        done
    done
done
python3 - "$out/rows" <<'EOF'
import collections, statistics, sys
rows = collections.defaultdict(list)
for line in open(sys.argv[1]):
    scene, size, specialize, *ms = line.split()
    rows[(scene, size, specialize)].append([float(v) for v in ms])
print("| scene | size | specialised: naga + driver + first dispatch ms | its trace ms | a new value, specialised ms | generic: compile once ms | a new value, generic (its trace) ms | generic / specialised |")
print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
for (scene, size, specialize) in rows:
    if specialize != "always":
        continue
    s = [statistics.median(c) for c in zip(*rows[(scene, size, "always")])]
    g = [statistics.median(c) for c in zip(*rows[(scene, size, "never")])]
    per_value = sum(s)
    print(f"| {scene} | {size} | {s[0]:.0f} + {s[1]:.0f} + {s[2]:.0f} | {s[3]:.0f} | {per_value:.0f} | {sum(g[:3]):.0f} | {g[3]:.0f} | {g[3] / per_value:.2f} |")
EOF
