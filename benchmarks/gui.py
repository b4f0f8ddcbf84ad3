#!/usr/bin/env python3
"""Posing-tool benchmark: frame times of the real UI (imgui + viewport) while dragging sliders,
and while dragging a point of the face with the drag tool (mouse events through imgui, the
sliders following), with attenuation off and on, and the cost of picking, on an offscreen EGL
context; then playback of a clip in real time (Timeline open, a selection held and engaged,
the edit layer keyed): the frames drawn per second and how many of the clip's frames were shown
or dropped.

    python benchmarks/gui.py [--frames 60] [--size 1280x800] [--seconds 4]

Models: the embedded face, and a 26,719-vertex, 57-target synthetic rig (the size of an
ICT-FaceKit-style OBJ set).  Medians in ms; fps = 1000 / frame.  The frames include imgui's own
drawing and the 3D view at the window size, but not a swap to a screen.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import statistics
import sys
import time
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
    values = itertools.cycle(np.linspace(0, 1, 30))

    def drag():
        app.edit(edits.set_slider, model, slider, next(values), merge="drag")
        frame()

    # Slider drags and grabs alternate in rounds, so that the machine's drift between them (a
    # software renderer on two cores is noisy) falls on both alike; medians over all rounds.
    off, grab_off, grab_solve_off = compare_rounds(host, drag, frame, frames)
    centre = model.neutral[np.argsort(np.abs(model.neutral[:, 0]))[:6]]
    held = Selection.from_vertices(
        np.argsort(np.linalg.norm(model.neutral - centre.mean(axis=0), axis=1))[:6]
    )
    app.edit(edits.set_selection, held)
    app.action_toggle_attenuation()
    slider = model.n_targets // 2
    on, grab_on, grab_solve_on = compare_rounds(host, drag, frame, frames)
    solve = 1000 * app.posing.solve_seconds
    positions = app.scene.renderer.positions
    camera = app.camera
    pixels = camera.project(positions[held.vertices], *size)
    rays = [camera.ray(x, y, *size) for x, y in pixels]
    picking = median_ms(lambda: [pick(o, d, positions, model.faces) for o, d in rays[:1]], frames)
    depth = median_ms(lambda: app.scene.renderer.depth_image(camera, size), 10)
    host.close()
    return (
        name, model.n_vertices, model.n_targets, idle, off, on, solve,
        grab_off, grab_on, max(grab_solve_off, grab_solve_on), picking, depth,
    )  # fmt: skip


def playback(name, model, size, seconds: float, rate: float = 30.0):
    """Play a 10 s clip (every slider moving, as in a capture) for ``seconds`` of wall time,
    engaged, with the curves shown; (name, drawn fps, clip frames shown, frames due, frame ms)."""
    from animation import clip_weights

    from blendatten_core.timeline import Animation

    host = HeadlessHost(model, size=size)
    app = host.app
    host.frame()
    clip = Animation("bench", clip_weights(int(10 * rate), model.n_targets) * 0.5, rate)
    app.open_clip(clip)
    centre = model.neutral[np.argsort(np.abs(model.neutral[:, 0]))[:6]]
    held = np.argsort(np.linalg.norm(model.neutral - centre.mean(axis=0), axis=1))[:6]
    app.edit(edits.set_selection, Selection.from_vertices(held))
    app.action_toggle_attenuation()
    app.set_view(chosen_sliders=(0, 1))
    app.edit(edits.set_slider, model, 0, 0.7)  # a key on the edit layer
    for _ in range(3):
        host.frame()
    host.ctx.finish()
    app.action_play()
    times, start = [], time.perf_counter()
    while time.perf_counter() - start < seconds:
        before = time.perf_counter()
        host.frame()
        host.ctx.finish()
        times.append(1000 * (time.perf_counter() - before))
    wall = time.perf_counter() - start
    shown = app.transport.frames_shown
    host.close()
    return name, len(times) / wall, shown, int(wall * rate), statistics.median(times)


ROUNDS = 4


def compare_rounds(host, slider_frame, frame, frames: int) -> tuple[float, float, float]:
    """(slider-drag frame, grab frame, grab solve) medians in ms over alternating rounds."""
    sliders, grabs, solves = [], [], []
    for _ in range(ROUNDS):
        sliders += frame_times(slider_frame, frames // ROUNDS)
        times, solve = grab_frames(host, frame, frames // ROUNDS)
        grabs += times
        solves.append(solve)
    return statistics.median(sliders), statistics.median(grabs), statistics.median(solves)


def frame_times(function, repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(1000 * (time.perf_counter() - start))
    return times


def grab_frames(host, frame, frames: int) -> tuple[list[float], float]:
    """Frames of the drag tool: press on the face near the middle of the view and move the
    cursor around a small circle; (frame times, the last drag solve) in ms."""
    app = host.app
    app.set_view(tool="drag")
    positions = app.scene.renderer.positions.astype(np.float64)
    moved = np.flatnonzero(np.abs(app.posing.model.deltas).sum(axis=1).A1.reshape(-1, 3).sum(1))
    pixels = app.camera.project(positions[moved], *app.size)
    centre = np.asarray(app.size) / 2
    x, y = np.round(pixels[np.argmin(np.linalg.norm(pixels - centre, axis=1))])
    cursor = itertools.cycle(
        [(x + 12 * math.cos(a), y - 12 * math.sin(a)) for a in np.linspace(0, 2 * np.pi, 24)]
    )
    host.frame(lambda io: io.add_mouse_pos_event(x, y))
    host.frame(lambda io: io.add_mouse_pos_event(x, y))
    host.frame(lambda io: io.add_mouse_button_event(0, True))
    assert app.drag_tool.grab is not None, "the press missed the face"

    def move():
        to = next(cursor)
        host.frame(lambda io: io.add_mouse_pos_event(*to))
        host.ctx.finish()

    times = frame_times(move, frames)
    solve = 1000 * app.drag_tool.solve_seconds
    host.frame(lambda io: io.add_mouse_button_event(0, False))
    app.set_view(tool="select")
    frame()
    return times, solve


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="1280x800")
    parser.add_argument("--seconds", type=float, default=4.0, help="of playback per model")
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
        "grab",
        "grab engaged",
        "grab solve",
        "pick",
        "box depth",
    )
    print(f"{header[0]:<15}" + "".join(f"{h:>13}" for h in header[1:]))
    for row in rows:
        name, n, m, *times = row
        print(f"{name:<15}{n:>13}{m:>13}" + "".join(f"{t:>13.2f}" for t in times))
    plays = [
        playback("embedded face", default_model(), size, args.seconds),
        playback("synthetic 26k", grid_rig(26_719, 57), size, args.seconds),
    ]
    print(f"# playback of a 30 fps clip, engaged, Timeline curves shown, {args.seconds:g} s each")
    header = ("model", "drawn fps", "clip frames", "frames due", "frame ms")
    print(f"{header[0]:<15}" + "".join(f"{h:>13}" for h in header[1:]))
    for name, fps, shown, due, frame_ms in plays:
        print(f"{name:<15}{fps:>13.1f}{shown:>13}{due:>13}{frame_ms:>13.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
