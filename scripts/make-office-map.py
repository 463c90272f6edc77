#!/usr/bin/env python3
"""Writes configs/maps/office.{yaml,pgm}: a small office floor drawn for navfleet's tests and
examples (8 x 6 m at 5 cm; walls with doorways, pillars, a staircase-shaped wall whose many
corners exercise the ray walk, and an unmapped corner that counts as blocked).

Run from the repository root: python3 scripts/make-office-map.py
"""
import os

W, H, RES = 160, 120, 0.05
ORIGIN = (-4.0, -3.0)
FREE, OCC, UNKNOWN = 254, 0, 205
img = [[FREE] * W for _ in range(H)]  # img[row][col], row 0 at the top


def cell(x, y):
    """Column and row (from the top) of the cell holding world point (x, y)."""
    i = int((x - ORIGIN[0]) / RES)
    j = int((y - ORIGIN[1]) / RES)
    return i, H - 1 - j


def box(x0, y0, x1, y1, v=OCC):
    """Fills the cells whose lower-left corners lie in [x0, x1) x [y0, y1)."""
    i0, r1 = cell(x0, y0)
    i1, r0 = cell(x1 - 1e-9, y1 - 1e-9)
    for r in range(max(r0, 0), min(r1, H - 1) + 1):
        for i in range(max(i0, 0), min(i1, W - 1) + 1):
            img[r][i] = v


# Outer walls, 10 cm thick.
box(-4.0, -3.0, 4.0, -2.9)
box(-4.0, 2.9, 4.0, 3.0)
box(-4.0, -3.0, -3.9, 3.0)
box(3.9, -3.0, 4.0, 3.0)
# A wall at x = 1.5 with a 1 m doorway at y in [-0.5, 0.5].
box(1.5, -3.0, 1.6, -0.5)
box(1.5, 0.5, 1.6, 3.0)
# A wall at y = 1.5 on the left with a doorway at x in [-2.5, -1.7].
box(-4.0, 1.5, -2.5, 1.6)
box(-1.7, 1.5, -0.8, 1.6)
# Pillars, 30 cm square.
for (x, y) in [(-2.0, -1.5), (-0.5, -2.0), (0.6, 1.0), (2.7, 1.8), (2.6, -1.6)]:
    box(x - 0.15, y - 0.15, x + 0.15, y + 0.15)
# A staircase wall in the right room (steps of 10 cm).
for k in range(8):
    box(2.2 + 0.1 * k, -0.2 - 0.1 * k, 2.3 + 0.1 * k, -0.1 - 0.1 * k)
# An unmapped corner (unknown cells count as blocked).
box(-3.9, -2.9, -3.3, -2.3, UNKNOWN)

here = os.path.join("configs", "maps")
os.makedirs(here, exist_ok=True)
with open(os.path.join(here, "office.pgm"), "wb") as f:
    f.write(b"P5\n# navfleet office floor\n%d %d\n255\n" % (W, H))
    f.write(bytes(v for row in img for v in row))
with open(os.path.join(here, "office.yaml"), "w") as f:
    f.write(
        "image: office.pgm\n"
        f"resolution: {RES}\n"
        f"origin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
