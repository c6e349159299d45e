#!/usr/bin/env python3
"""Writes the textured example's material maps, small sRGB PNGs made here
from numbers so that they can be made again: bricks.png (64x64, rows of
bricks in running bond, each its own shade, in grey mortar), tiles.png
(32x32, two stones in a checker with dark grout) and tiles-gloss.png, the
tiles' specular map (data, not colour: polished stones, matte grout).

    python3 examples/images/textures.py
"""

import struct
import zlib
from pathlib import Path

HERE = Path(__file__).parent


def png(path, width, height, pixel):
    """An 8-bit RGB PNG of pixel(x, y) -> (r, g, b)."""
    rows = b"".join(
        b"\0" + bytes(c for x in range(width) for c in pixel(x, y)) for y in range(height)
    )

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows, 9))
        + chunk(b"IEND", b"")
    )


def noise(x, y, seed):
    """A repeatable value in [0, 1) for integer (x, y)."""
    h = (x * 374761393 + y * 668265263 + seed * 2147483647) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    return (h ^ (h >> 16)) / 2**32


def bricks(x, y):
    row = y // 16
    shifted = x + (16 if row % 2 else 0)
    brick = (shifted % 64) // 32
    if y % 16 < 2 or shifted % 32 < 2:
        g = int(150 + 20 * noise(x, y, 1))
        return (g, g - 4, g - 10)
    shade = 0.75 + 0.35 * noise(brick, row, 2)
    grain = 0.9 + 0.2 * noise(x, y, 3)
    return tuple(min(255, int(c * shade * grain)) for c in (170, 78, 52))


def tiles(x, y):
    if x % 16 == 0 or y % 16 == 0:
        return (40, 38, 36)
    dark = (x // 16 + y // 16) % 2
    base = (92, 96, 104) if dark else (196, 188, 170)
    grain = 0.92 + 0.16 * noise(x, y, 4)
    return tuple(min(255, int(c * grain)) for c in base)


def tiles_gloss(x, y):
    if x % 16 == 0 or y % 16 == 0:
        return (12, 12, 12)
    g = int(200 + 40 * noise(x // 16, y // 16, 5) - 30 * noise(x, y, 6))
    return (g, g, g)


if __name__ == "__main__":
    png(HERE / "bricks.png", 64, 64, bricks)
    png(HERE / "tiles.png", 32, 32, tiles)
    png(HERE / "tiles-gloss.png", 32, 32, tiles_gloss)
