#!/usr/bin/env python3
"""Renders the README's and the scene format's pictures into docs/images/.

Run from the repository root after `cargo build --release`:

    python3 docs/render-images.py

It calls the release binary (or `$VKMARCH_BINARY`) for every picture and
its PNG views; Pillow (Debian's `python3-pil`) only pastes the panels
together and writes their labels. The seed presets'
pictures (flat, normals, diffuse, displaced) are left alone: they are the
tutorial's, and the tests compare them with it. Pass picture names
(`displaced-steps`, `lit`, `gallery`, `orbit`...) to render only those.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image, ImageDraw

BINARY = Path(os.environ.get("VKMARCH_BINARY", "target/release/vkmarch"))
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


def gallery(scratch):
    for name in GALLERY:
        render(f"examples/{name}.toml", "-o", scratch / f"{name}.exr",
               "--png", IMAGES / "examples" / f"{name}.png",
               "--width", 240, "--height", 240)
    render("examples/axes.toml", "-o", scratch / "axes.exr", "--png", IMAGES / "axes.png")


def displaced_steps(scratch):
    """The displaced stage's step view over the tutorial's 0 .. 32, its legend under it."""
    render("examples/seed/displaced.toml", "-o", scratch / "displaced.exr",
           "--png-aov", "steps", "--heatmap-range", "0..32", "--png-legend")
    view = Image.open(scratch / "displaced.steps.png")
    legend = Image.open(scratch / "displaced.steps.legend.png")
    both = Image.new("RGB", (view.width, view.height + legend.height))
    both.paste(view, (0, 0))
    both.paste(legend, (0, view.height))
    both.save(IMAGES / "displaced-steps.png")


def lit(scratch):
    exr = scratch / "lit.exr"
    render("examples/lit.toml", "-o", exr, "--png", IMAGES / "lit.png",
           "--aov", "default,shadow,ao", "--png-aov", "shadow,ao,steps")
    panels = [("beauty", Image.open(IMAGES / "lit.png"))]
    # Views are the render's size; the steps' range is the frame's own (auto).
    for name, label in [("shadow", "shadow.Y"), ("ao", "ao.Y"), ("steps", "steps (turbo, auto range)")]:
        view = IMAGES / f"lit.{name}.png"
        panels.append((label, Image.open(view).convert("RGB")))
        view.unlink()
    half = [(label, image.resize((480, 270), Image.LANCZOS)) for label, image in panels]
    labelled(half, 2).save(IMAGES / "lit-aovs.png")

    render("examples/lit.toml", "-o", scratch / "sheet.exr", "--aov", "all",
           "--width", 240, "--height", 135,
           "--contact-sheet", IMAGES / "lit-contact-sheet.png")


def orbit(scratch):
    render("examples/orbit.toml", "--frames", "0..4", "--fps", 1,
           "--width", 240, "--height", 180,
           "-o", scratch / "strip_#.exr", "--png", scratch / "strip_#.png")
    frames = [Image.open(scratch / f"strip_{i}.png") for i in range(4)]
    strip = Image.new("RGB", (4 * 240 + 3 * 4, 180), "white")
    for i, frame in enumerate(frames):
        strip.paste(frame, (i * 244, 0))
    strip.save(IMAGES / "orbit-strip.png")


def deep(scratch):
    """The displaced stage's march profiles from its deep file: a grazing pixel, the middle row."""
    march = scratch / "displaced.deep.exr"
    render("examples/seed/displaced.toml", "-o", scratch / "displaced.exr", "--deep", march,
           "--width", 160, "--height", 120)
    for args, name in [(["--pixel", "92,53"], "march-pixel.png"), (["--row", "60"], "march-row.png")]:
        command = [str(BINARY), "inspect", march, *args, "--png", IMAGES / name]
        subprocess.run(list(map(str, command)), check=True, stdout=subprocess.DEVNULL)


def terrain(scratch):
    """The heightfield example at half its size."""
    render("examples/terrain.toml", "-o", scratch / "terrain.exr", "--png", IMAGES / "terrain.png",
           "--width", 480, "--height", 270)


def textured(scratch):
    """The textured-materials example at three quarters of its size."""
    render("examples/textured.toml", "-o", scratch / "textured.exr", "--png", IMAGES / "textured.png",
           "--width", 480, "--height", 300)


PICTURES = {"gallery": gallery, "terrain": terrain, "textured": textured, "displaced-steps": displaced_steps, "lit": lit, "orbit": orbit, "deep": deep}


def main():
    if not BINARY.exists():
        sys.exit(f"{BINARY} not found: run `cargo build --release` first")
    names = sys.argv[1:] or list(PICTURES)
    unknown = [n for n in names if n not in PICTURES]
    if unknown:
        sys.exit(f"unknown pictures {unknown}; the pictures are: {', '.join(PICTURES)}")
    with tempfile.TemporaryDirectory() as scratch:
        for name in names:
            PICTURES[name](Path(scratch))


if __name__ == "__main__":
    main()
