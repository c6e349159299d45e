"""Blender as a compositing client of a vkmarch EXR (run by tests/blender.rs).

    blender -b --factory-startup --python-exit-code 1 \
        --python tests/blender/read_exr.py -- \
        IN.exr OUT_DIR WIDTH HEIGHT NAME... [--pick HEX...]

Loads IN.exr as an image and builds a compositor tree: an Image node, one
Cryptomatte node (CompositorNodeCryptomatteV2, source: the image, layer
CryptoObject) per object NAME with its matte picked by name, and a File
Output node. The tree has no Render Layers node, so "rendering" runs the
compositor alone: no scene is rendered and no OpenGL is needed. (Blender
reports a multilayer image's size as 0 x 0 from Python, hence WIDTH and
HEIGHT, the render size, which must be the image's.)

It writes

- OUT_DIR/passes.json: Blender's version, the image's type, the Image node's
  outputs (the passes Blender sees, with their socket types), for each NAME
  the Cryptomatte entries (name, float id) its matte was built from, and for
  each HEX (a float32 id as 8 hex digits) the name Blender's picker finds
  for it in the file's manifest (what the eyedropper does: setting the
  node's `add` colour to the id; "not UTF-8: ..." where the name it
  finds is not UTF-8);
- OUT_DIR/result0001.exr: float32, Blender's multilayer naming, channels
  `matte<i>.V` (the i-th NAME's Matte output), `depth.V` (the Image node's
  Depth output), `normal.RGBA` (its N output) and `combined.RGBA` (its
  Combined output), as the File Output node writes them.
"""

import json
import os
import struct
import sys

import bpy


def float_of_hex(text):
    return struct.unpack("<f", struct.pack("<I", int(text, 16)))[0]


def main(argv):
    picks = []
    if "--pick" in argv:
        picks = argv[argv.index("--pick") + 1 :]
        argv = argv[: argv.index("--pick")]
    exr, out_dir, width, height, *names = argv

    image = bpy.data.images.load(os.path.abspath(exr))
    scene = bpy.context.scene
    scene.use_nodes = True
    tree = scene.node_tree
    for node in list(tree.nodes):
        tree.nodes.remove(node)

    source = tree.nodes.new("CompositorNodeImage")
    source.image = image
    report = {
        "blender": bpy.app.version_string,
        "type": image.type,
        "outputs": [{"name": o.name, "type": o.type} for o in source.outputs],
        "mattes": [],
        "picks": [],
    }

    # A render needs a Composite node, even when only the files matter.
    composite = tree.nodes.new("CompositorNodeComposite")
    tree.links.new(source.outputs["Combined"], composite.inputs["Image"])

    output = tree.nodes.new("CompositorNodeOutputFile")
    output.base_path = os.path.join(os.path.abspath(out_dir), "result")
    output.format.file_format = "OPEN_EXR_MULTILAYER"
    output.format.color_depth = "32"
    output.format.exr_codec = "ZIP"
    output.layer_slots.clear()

    def write(socket, slot):
        output.layer_slots.new(slot)
        tree.links.new(socket, output.inputs[slot])

    def cryptomatte():
        node = tree.nodes.new("CompositorNodeCryptomatteV2")
        node.source = "IMAGE"
        node.image = image
        node.layer_name = "CryptoObject"
        tree.links.new(source.outputs["Combined"], node.inputs["Image"])
        return node

    for index, name in enumerate(names):
        node = cryptomatte()
        node.matte_id = name
        entries = [{"name": e.name, "id": e.encoded_hash} for e in node.entries]
        report["mattes"].append({"name": name, "entries": entries})
        write(node.outputs["Matte"], f"matte{index}")

    for hex_id in picks:
        node = cryptomatte()
        node.add = (float_of_hex(hex_id), 0.0, 0.0)
        try:
            found = node.matte_id
        except UnicodeDecodeError as err:
            # The name Blender took from the manifest is not UTF-8.
            found = f"not UTF-8: {err}"
        report["picks"].append({"id": hex_id, "matte_id": found})
        tree.nodes.remove(node)

    write(source.outputs["Depth"], "depth")
    write(source.outputs["N"], "normal")
    write(source.outputs["Combined"], "combined")

    render = scene.render
    render.resolution_x, render.resolution_y = int(width), int(height)
    render.resolution_percentage = 100
    render.use_compositing = True
    bpy.ops.render.render(write_still=False)

    with open(os.path.join(out_dir, "passes.json"), "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1)


main(sys.argv[sys.argv.index("--") + 1 :])
