#!/usr/bin/env python3
"""Renders the README's and the scene format's pictures into docs/images/.

Run from the repository root after `cargo build --release`:

    python3 docs/render-images.py

It calls the release binary for every picture and OpenImageIO's `oiiotool`
for single-channel views of the EXR; Pillow (Debian's `python3-pil`) only
pastes the panels together and writes their labels. The seed presets'
pictures (flat, normals, diffuse, displaced and its steps) are left alone:
they are the tutorial's, and the tests compare them with it.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image, ImageDraw

BINARY = Path("target/release/vkmarch")
IMAGES = Path("docs/images")
GALLERY = [
    "csg-classic", "smooth-blob", "repetition", "twisted-column",
    "gyroid", "rock", "chamfered-cross", "vase",
    "chain", "bent-bar", "primitives", "fifty-blend",
]


def render(scene, *args):
    command = [str(BINARY), "--quiet", "render", scene, *map(str, args)]
    subprocess.run(command, check=True)


def labelled(panels, columns, label_height=18, gap=0):
    """Panels (label, image) in a grid, each label above its image."""
    width, height = panels[0][1].size
    rows = (len(panels) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * (width + gap) - gap, rows * (height + label_height)), "white")
    draw = ImageDraw.Draw(sheet)
    for index, (label, image) in enumerate(panels):
        x = (index % columns) * (width + gap)
        y = (index // columns) * (height + label_height)
        draw.text((x + 4, y + 3), label, fill="black")
        sheet.paste(image, (x, y + label_height))
    return sheet


def main():
    if not BINARY.exists():
        sys.exit(f"{BINARY} not found: run `cargo build --release` first")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for name in GALLERY:
            render(f"examples/{name}.toml", "-o", scratch / f"{name}.exr",
                   "--png", IMAGES / "examples" / f"{name}.png",
                   "--width", 240, "--height", 240)
        render("examples/axes.toml", "-o", scratch / "axes.exr", "--png", IMAGES / "axes.png")

        lit = scratch / "lit.exr"
        render("examples/lit.toml", "-o", lit, "--png", IMAGES / "lit.png",
               "--aov", "default,shadow,ao", "--png-aov", "steps")
        panels = [("beauty", Image.open(IMAGES / "lit.png"))]
        for channel in ["shadow.Y", "ao.Y"]:
            view = scratch / f"{channel}.png"
            subprocess.run(["oiiotool", str(lit), "--ch", channel, "-d", "uint8",
                            "-o", str(view)], check=True)
            panels.append((channel, Image.open(view).convert("RGB")))
        steps = Image.open(IMAGES / "lit.steps.png")
        panels.append(("steps (turbo)", steps.crop((0, 0, 960, 540))))
        half = [(label, image.resize((480, 270), Image.LANCZOS)) for label, image in panels]
        labelled(half, 2).save(IMAGES / "lit-aovs.png")
        (IMAGES / "lit.steps.png").unlink()

        render("examples/lit.toml", "-o", scratch / "sheet.exr", "--aov", "all",
               "--width", 240, "--height", 135,
               "--contact-sheet", IMAGES / "lit-contact-sheet.png")

        render("examples/orbit.toml", "--frames", "0..4", "--fps", 1,
               "--width", 240, "--height", 180,
               "-o", scratch / "strip_#.exr", "--png", scratch / "strip_#.png")
        frames = [Image.open(scratch / f"strip_{i}.png") for i in range(4)]
        strip = Image.new("RGB", (4 * 240 + 3 * 4, 180), "white")
        for i, frame in enumerate(frames):
            strip.paste(frame, (i * 244, 0))
        strip.save(IMAGES / "orbit-strip.png")


if __name__ == "__main__":
    main()
