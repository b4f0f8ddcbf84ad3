#!/usr/bin/env python3
"""Posing-tool benchmark: frame times of the real UI (imgui + viewport) while dragging sliders,
with attenuation off and on, and the cost of picking, on an offscreen EGL context.

    python benchmarks/gui.py [--frames 60] [--size 1280x800]

Models: the embedded face, and a 26,719-vertex, 57-target synthetic rig (the size of an
ICT-FaceKit-style OBJ set).  Medians in ms; fps = 1000 / frame.  The frames include imgui's own
drawing and the 3D view at the window size, but not a swap to a screen.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from blendatten_app.gui import state as edits  # noqa: E402
from blendatten_app.gui.window import HeadlessHost  # noqa: E402
from blendatten_app.picking import pick  # noqa: E402
from render import grid_rig  # noqa: E402
from timing import timed  # noqa: E402

from blendatten_core import Selection  # noqa: E402
from blendatten_core.resources import default_model  # noqa: E402


def median_ms(function, repeat: int) -> float:
    return 1000 * timed(function, repeat)


def measure(name, model, size, frames):
    host = HeadlessHost(model, size=size)
    app = host.app
    for _ in range(3):
        host.frame()
    host.ctx.finish()

    def frame():
        host.frame()
        host.ctx.finish()

    idle = median_ms(frame, frames)
    slider = 0
    values = iter(np.tile(np.linspace(0, 1, 30), 100))

    def drag():
        app.edit(edits.set_slider, model, slider, next(values), merge="drag")
        frame()

    off = median_ms(drag, frames)
    centre = model.neutral[np.argsort(np.abs(model.neutral[:, 0]))[:6]]
    held = Selection.from_vertices(
        np.argsort(np.linalg.norm(model.neutral - centre.mean(axis=0), axis=1))[:6]
    )
    app.edit(edits.set_selection, held)
    app.action_toggle_attenuation()
    slider = model.n_targets // 2
    on = median_ms(drag, frames)
    solve = 1000 * app.posing.solve_seconds
    positions = app.scene.renderer.positions
    camera = app.camera
    pixels = camera.project(positions[held.vertices], *size)
    rays = [camera.ray(x, y, *size) for x, y in pixels]
    picking = median_ms(lambda: [pick(o, d, positions, model.faces) for o, d in rays[:1]], frames)
    depth = median_ms(lambda: app.scene.renderer.depth_image(camera, size), 10)
    host.close()
    return name, model.n_vertices, model.n_targets, idle, off, on, solve, picking, depth


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="1280x800")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    rows = [
        measure("embedded face", default_model(), size, args.frames),
        measure("synthetic 26k", grid_rig(26_719, 57), size, args.frames),
    ]
    from blendatten_app.renderer import create_offscreen_context

    ctx = create_offscreen_context()
    print(f"# {ctx.info['GL_RENDERER']}, {os.cpu_count()} cores, {size[0]}x{size[1]}; medians, ms")
    header = (
        "model",
        "vertices",
        "targets",
        "idle frame",
        "drag",
        "drag engaged",
        "solve",
        "pick",
        "box depth",
    )
    print(f"{header[0]:<15}" + "".join(f"{h:>13}" for h in header[1:]))
    for row in rows:
        name, n, m, *times = row
        print(f"{name:<15}{n:>13}{m:>13}" + "".join(f"{t:>13.2f}" for t in times))
    return 0


if __name__ == "__main__":
    sys.exit(main())
