#!/usr/bin/env bash
# What material maps cost per pixel: a floor filling a 1280x720 frame in the
# flat model with a plain colour, a planar-xz map (one sample per pixel) and
# a triplanar one (three), then examples/textured.toml (lit, soft shadows,
# AO, spp 2) as it is and with every albedo_map replaced by a plain colour
# and its specular maps removed;
# ROUNDS rounds, the variants alternated, GPU ms from --stats, medians.
# Needs the release binary.
#
#   benches/textures.sh [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-7}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cp examples/images/tiles.png "$out/"
floor() {
    cat <<TOML
version = 1
[render]
width = 1280
height = 720
[camera]
type = "look-at"
position = [0.0, 3.0, 3.0]
target = [0.0, 0.0, 0.0]
fov = 50.0
[shading]
model = "flat"
[materials.floor]
$1
[object]
type = "plane"
normal = [0.0, 1.0, 0.0]
offset = 0.0
material = "floor"
TOML
}
floor 'color = [0.6, 0.5, 0.4]' >"$out/plain.toml"
floor 'albedo_map = "tiles.png"
projection = "planar-xz"
scale = 0.5' >"$out/planar.toml"
floor 'albedo_map = "tiles.png"
scale = 0.5' >"$out/triplanar.toml"
cp examples/textured.toml "$out/lit-textured.toml"
mkdir -p "$out/images"
cp examples/images/*.png examples/images/sky.hdr "$out/images/"
python3 - "$out" <<'PY'
import re, sys
text = open(f"{sys.argv[1]}/lit-textured.toml").read()
# Every albedo map's line becomes a colour; specular maps and the maps'
# placement keys go.
text = re.sub(r'(?m)^albedo_map = "[^"]*"\n', 'color = [0.6, 0.5, 0.4]\n', text)
text = re.sub(r'(?m)^(projection|scale|sharpness|specular_map) = [^\n]*\n', '', text)
text = re.sub(r'(?m)^(color = [^\n]*\n)(color = [^\n]*\n)', r'\1', text)
open(f"{sys.argv[1]}/lit-plain.toml", "w").write(text)
PY
variants=(plain planar triplanar lit-plain lit-textured)
for ((round = 0; round < rounds; round++)); do
    for variant in "${variants[@]}"; do
        target/release/vkmarch --quiet render "$out/$variant.toml" --aov beauty \
            -o "$out/$variant.exr" --stats "$out/$variant.$round.json"
    done
done
python3 - "$out" "$rounds" "${variants[@]}" <<'PY'
import json, statistics, sys
out, rounds, variants = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
median = {}
for v in variants:
    gpu = [json.load(open(f"{out}/{v}.{r}.json"))["gpu_ms"] for r in range(rounds)]
    median[v] = statistics.median(gpu)
for v in variants:
    base = "lit-plain" if v.startswith("lit") else "plain"
    ms = median[v]
    print(f"{v:13s} GPU median {ms:7.1f} ms  {ms / median[base]:5.3f}x {base}  "
          f"{(ms - median[base]) * 1e6 / (1280 * 720 if base == 'plain' else 640 * 400 * 2):6.1f} ns/sample over it")
PY
