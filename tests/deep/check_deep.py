"""Reads a deep march file and the flat EXR beside it with OpenEXR's own
Python bindings (3.3 or later read deep parts) and prints, as JSON, what
tests/deep.rs asserts: per pixel, whether its A = 0 samples number its step
count (steps.Y with one sample per pixel, the samples' steps_mean.Y times
spp with more), whether Z ever falls, whether the hit's colour sample lies
at t.Y, and the ids of the surface samples.

The bindings (3.5) fail on any file holding a `deepImageState` attribute:
their header conversion has no case for that type ("unsupported attribute
type: deepImageState"). The script reads a copy whose attribute type is
renamed, which they read as an opaque attribute, and reports the state
byte it held.

usage: check_deep.py DEEP.exr FLAT.exr SPP COPY.exr
"""

import json
import sys

import numpy as np
import OpenEXR

deep_path, flat_path, spp, copy_path = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]

data = open(deep_path, "rb").read()
tag = b"deepImageState\x00deepImageState\x00"
at = data.find(tag)
state = None
if at >= 0:
    size_at = at + len(tag)
    state = data[size_at + 4]
    data = data[:at] + b"deepImageState\x00deepImageStatX\x00" + data[size_at:]
open(copy_path, "wb").write(data)

deep = OpenEXR.File(copy_path, separate_channels=True).parts[0]
flat = OpenEXR.File(flat_path, separate_channels=True).parts[0].channels
channels = deep.channels
alpha, z, zback = channels["A"].pixels, channels["Z"].pixels, channels["ZBack"].pixels
step, ids = channels["step.Y"].pixels, channels["id"].pixels
termination = flat["termination.Y"].pixels
t = flat["t.Y"].pixels
steps = flat["steps.Y"].pixels if spp == 1 else flat["steps_mean.Y"].pixels * spp

height, width = alpha.shape
empty = np.zeros(0, dtype=np.float32)


def samples(plane, y, x):
    """A pixel's samples; the bindings give a pixel with none as None."""
    value = plane[y, x]
    return empty if value is None else value


report = {
    "pixels": int(height * width),
    "samples": 0,
    "count_mismatch": 0,
    "z_falls": 0,
    "zback_differs": 0,
    "hits": 0,
    "hit_not_at_t": 0,
    "ids": [],
    "id_dtype": str(next(v.dtype for v in ids.flat if v is not None)),
    "state": state,
    "type": str(deep.header["type"]),
    "max_samples": int(deep.header["maxSamplesPerPixel"]),
}
found_ids = set()
most = 0
for y in range(height):
    for x in range(width):
        a, depth = samples(alpha, y, x), samples(z, y, x)
        pixel_ids, pixel_steps = samples(ids, y, x), samples(step, y, x)
        report["samples"] += len(a)
        most = max(most, len(a))
        if int((a == 0).sum()) != int(round(float(steps[y, x]))):
            report["count_mismatch"] += 1
        if np.any(np.diff(depth) < 0):
            report["z_falls"] += 1
        if np.any(samples(zback, y, x) != depth):
            report["zback_differs"] += 1
        colour = pixel_steps == -1
        found_ids.update(int(i) for i in pixel_ids[colour] if i != 0)
        if spp == 1 and termination[y, x] == 1:
            report["hits"] += 1
            surface = depth[colour & (pixel_ids != 0)]
            if len(surface) != 1 or surface[0] != t[y, x]:
                report["hit_not_at_t"] += 1
report["ids"] = sorted(found_ids)
report["most_samples"] = most
print(json.dumps(report))
