#!/usr/bin/env python3
"""Posing-tool benchmark: frame times of the real UI (imgui + viewport) while dragging sliders,
and while dragging a point of the face with the drag tool (mouse events through imgui, the
sliders following), with attenuation off and on, and the cost of picking, on an offscreen EGL
context.  "idle" is a frame with nothing changed (the 3D view kept and copied, as while the mouse
moves over the panels), "redrawn" the same frame with its view drawn again.  Slider drags
alternate with grabs in rounds; each drag frame is followed by a redrawn idle frame at the pose
it made (the "(idle)" columns: what the drag adds is the difference); "eng. rest" is an engaged
drag from the rest pose with no grabs in between.  The CPU side of a frame
split (solve, scene update, UI build); opening (to the first
frame, then engaging to the first corrected frame) and peak memory beside the size of the
sparse deltas, each rig in a process of its own; then playback of a clip in real time
(Timeline open, a selection held and engaged, the edit layer keyed): the frames drawn per
second and how many of the clip's frames were shown or dropped.  "material" is the redrawn
frame of the rig dressed in materials (a checker texture over the face, lit; tests/rigs.py's
``dressed``) in the material shading, against the same frame in clay ("mat./clay", one
alternating run); the "textured 24k" row measures everything on that dressed rig.

    python benchmarks/gui.py [--frames 60] [--size 1280x800] [--seconds 4]
                             [--rigs embedded,ict,metahuman,film,textured] [--json]

Models: the embedded face; synthetic grid rigs of 26,719 x 57 (an ICT-FaceKit-style OBJ set),
24,000 x 669 (a MetaHuman head: 2.9M non-zeros), 100,000 x 1000 (a film rig: 18M), and the
24k rig textured.  Medians
in ms; fps = 1000 / frame.  The frames include imgui's own
drawing and the 3D view at the window size, but not a swap to a screen.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))  # the synthetic rigs' looks

from blendatten_app.gui import state as edits  # noqa: E402
from blendatten_app.gui.window import HeadlessHost  # noqa: E402
from render import grid_rig  # noqa: E402
from rigs import dressed  # noqa: E402
from timing import timed  # noqa: E402

from blendatten_core import Selection  # noqa: E402
from blendatten_core.resources import default_model  # noqa: E402


def median_ms(function, repeat: int) -> float:
    return 1000 * timed(function, repeat)


def held_vertices(model, count: int = 6) -> np.ndarray:
    """The vertices held while engaged: the ``count`` moved vertices nearest the middle of the
    region the targets move (so that the correction has something to do)."""
    moved = np.flatnonzero(model.moved_vertex_mask)
    middle = model.neutral[moved].mean(axis=0)
    return moved[np.argsort(np.linalg.norm(model.neutral[moved] - middle, axis=1))[:count]]


class Split:
    """The CPU side of each frame, split: the solve, the scene update (blend, normals, upload)
    and the UI build (panels and input), ms, a list per part."""

    def __init__(self, app):
        self.parts = {"solve": [], "scene": [], "ui": []}
        self.app = app
        self._ui = 0.0
        build_ui = app.build_ui

        def timed_build(*modules):  # (imgui, implot)
            start = time.perf_counter()
            build_ui(*modules)
            self._ui = 1000 * (time.perf_counter() - start)

        app.build_ui = timed_build

    def reset(self) -> None:
        for times in self.parts.values():
            times.clear()

    def after_frame(self) -> None:
        """Keep the frame just drawn (those drawn otherwise, the grabs', are not kept)."""
        app = self.app
        self.parts["ui"].append(self._ui)
        self.parts["solve"].append(1000 * app.posing.solve_seconds)
        self.parts["scene"].append(1000 * app.scene.blend_seconds)
        # They keep the last solve's and blend's times (the status bar shows them): a frame
        # that does neither counts 0.
        app.posing.solve_seconds = app.scene.blend_seconds = 0.0

    def medians(self, prefix: str) -> dict:
        return {f"{prefix}_{part}_ms": statistics.median(times) for part, times in
                self.parts.items() if times}  # fmt: skip


def measure(name, model, size, frames):
    """One rig's row (a dict): frame times idle, dragging a slider and a point, unengaged and
    engaged, with the CPU split of a slider-drag frame; picking; opening and memory."""
    start = time.perf_counter()
    host = HeadlessHost(model, size=size)
    app = host.app
    host.frame()
    host.ctx.finish()
    opened = time.perf_counter() - start
    app.posing.wait_until_ready()  # a big rig's Gram matrix, in the background meanwhile
    ready = time.perf_counter() - start
    split = Split(app)
    for _ in range(2):
        host.frame()
    host.ctx.finish()

    def quiet_frame():  # not kept in the split
        host.frame()
        host.ctx.finish()

    def frame():
        quiet_frame()
        split.after_frame()

    def redrawn_frame():
        """A frame with nothing changed, its view drawn again rather than the kept one copied:
        what a drag frame is compared with (the cost of drawing the pose it makes is not the
        drag's)."""
        app.scene.forget_view()
        quiet_frame()

    split.reset()
    idle = median_ms(frame, frames)  # the view kept: hovering, scrolling the panels
    idle_split = split.medians("idle")
    idle_redrawn = median_ms(redrawn_frame, frames)
    slider = 0
    # Back and forth over the slider's range, a 60th of it a frame: a brisk drag (a second
    # from end to end at 60 fps; 5 pixels a frame on a 300-pixel slider).
    values = itertools.cycle([*np.linspace(0, 1, 61), *np.linspace(1, 0, 61)[1:-1]])

    def drag():
        app.edit(edits.set_slider, model, slider, next(values), merge="drag")
        frame()

    # Slider drags and grabs alternate in rounds, so that the machine's drift between them (a
    # software renderer on two cores is noisy) falls on both alike; medians over all rounds.
    split.reset()
    off, off_idle, grab_off, grab_solve_off = compare_rounds(host, drag, redrawn_frame, frames)
    drag_split = split.medians("drag")
    held = Selection.from_vertices(held_vertices(model))
    app.edit(edits.set_selection, held)
    start = time.perf_counter()
    app.action_toggle_attenuation()
    frame()  # the first engaged frame: the selection's modes (in the worker on a big rig)
    app.posing.wait_until_ready()
    frame()
    engaged = time.perf_counter() - start
    # The slider that moves the held points most: the interference the correction removes.
    slider = int(np.argmax(np.abs(model.selected_rows(held.coordinates)).sum(axis=0)))
    split.reset()
    on, on_idle, grab_on, grab_solve_on = compare_rounds(host, drag, redrawn_frame, frames)
    engaged_split = split.medians("drag_engaged")
    positions = app.scene.renderer.positions
    camera = app.camera
    pixels = camera.project(positions[held.vertices], *size)
    rays = [camera.ray(x, y, *size) for x, y in pixels]
    picker = app.scene.renderer.picker
    picking = median_ms(lambda: [picker.pick(o, d, positions) for o, d in rays[:1]], frames)
    # A box of a sixth of the window's width, as box selections go.
    box = ((size[0] * 5 // 12, size[1] * 5 // 12), (size[0] * 7 // 12, size[1] * 7 // 12))
    renderer = app.scene.renderer
    depth = median_ms(lambda: renderer.depth_image(camera, size, box), frames)
    part = camera.part(size, *box)
    ranges = renderer.picker.ranges_in(part.projection_matrix() @ part.view_matrix(), positions)
    drawn = sum(count for _, count in ranges) / max(renderer.pick_face_count, 1)
    # An engaged drag from the rest pose with nothing in between (no grabs): the sliders that
    # the correction holds at their limits seldom change, so the moves follow kept directions.
    app.action_toggle_attenuation()  # let go, back to rest, engage there
    app.edit(lambda state: edits.replace(state, sliders=edits.initial_state(model).sliders))
    app.action_toggle_attenuation()
    quiet_frame()
    split.reset()
    rest, rest_idle = (
        statistics.median(times) for times in alternating(drag, redrawn_frame, frames)
    )
    rest_split = split.medians("drag_engaged_rest")
    host.close()
    shading = shading_cost(model, size, frames)
    deltas = model.deltas
    return {
        "model": name, "vertices": model.n_vertices, "targets": model.n_targets,
        "nonzeros": int(deltas.nnz), "idle_ms": idle, "idle_redrawn_ms": idle_redrawn,
        "drag_ms": off, "drag_engaged_ms": on,
        "drag_idle_ms": off_idle, "drag_engaged_idle_ms": on_idle,
        "drag_engaged_rest_ms": rest, "drag_engaged_rest_idle_ms": rest_idle,
        "grab_ms": grab_off, "grab_engaged_ms": grab_on,
        "grab_solve_ms": max(grab_solve_off, grab_solve_on), "pick_ms": picking,
        "box_depth_ms": depth, "box_triangles_drawn": drawn,
        "open_to_first_frame_s": opened, "open_to_ready_s": ready,
        "engage_s": engaged, "pose_device": renderer.pose_device,
        "deltas_mb": (deltas.data.nbytes + deltas.indices.nbytes + deltas.indptr.nbytes) / 2**20,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        **idle_split, **drag_split, **engaged_split, **rest_split, **shading,
    }  # fmt: skip


def shading_cost(model, size, frames: int) -> dict:
    """The redrawn frame of ``model`` dressed in materials, in the material shading and in
    clay, alternating (medians, ms) and their ratio."""
    host = HeadlessHost(dressed(model), size=size)
    app = host.app
    app.posing.wait_until_ready()
    times = {"material": [], "clay": []}
    for number in range(2 * frames + 4):
        shading = ("material", "clay")[number % 2]
        app.set_view(shading=shading)
        app.scene.forget_view()
        start = time.perf_counter()
        host.frame()
        host.ctx.finish()
        if number >= 4:  # (the first decode the texture)
            times[shading].append(1000 * (time.perf_counter() - start))
    host.close()
    material, clay = (statistics.median(times[key]) for key in ("material", "clay"))
    return {"redrawn_material_ms": material, "redrawn_clay_ms": clay,
            "material_ratio": material / clay}  # fmt: skip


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
    app.edit(edits.set_selection, Selection.from_vertices(held_vertices(model)))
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


def compare_rounds(host, slider_frame, frame, frames: int) -> tuple[float, float, float, float]:
    """(slider-drag frame, idle frame at the drag's poses, grab frame, grab solve) medians in
    ms over alternating rounds.  An idle frame follows each drag frame: the rasteriser's cost
    depends on the pose, so what a drag frame adds is measured against the same pose drawn
    with nothing changed."""
    sliders, idles, grabs, solves = [], [], [], []
    for _ in range(ROUNDS):
        drags, still = alternating(slider_frame, frame, frames // ROUNDS)
        sliders += drags
        idles += still
        times, solve = grab_frames(host, frame, frames // ROUNDS)
        grabs += times
        solves.append(solve)
    return tuple(statistics.median(times) for times in (sliders, idles, grabs, solves))


def alternating(slider_frame, frame, count: int) -> tuple[list[float], list[float]]:
    """(drag frame times, idle frame times) of ``count`` drag frames, each followed by an idle
    one at the pose it made."""
    drags, idles = [], []
    for _ in range(count):
        drags += frame_times(slider_frame, 1)
        idles += frame_times(frame, 1)
    return drags, idles


def frame_times(function, repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(1000 * (time.perf_counter() - start))
    return times


def grab_frames(host, frame, frames: int) -> tuple[list[float], float]:
    """Frames of the drag tool: press on the face near the middle of the free view and move the
    cursor around a small circle; (frame times, the last drag solve) in ms."""
    app = host.app
    app.set_view(tool="drag")
    positions = app.scene.renderer.positions.astype(np.float64)
    moved = np.flatnonzero(np.abs(app.posing.model.deltas).sum(axis=1).A1.reshape(-1, 3).sum(1))
    pixels = app.camera.project(positions[moved], *app.size)
    centre = np.mean(app.free_rect(), axis=0)  # the middle of the view the panels leave
    x, y = np.round(pixels[np.argmin(np.linalg.norm(pixels - centre, axis=1))])
    cursor = itertools.cycle(
        [(x + 12 * math.cos(a), y - 12 * math.sin(a)) for a in np.linspace(0, 2 * np.pi, 24)]
    )
    host.frame(lambda io: io.add_mouse_pos_event(x, y))
    host.frame(lambda io: io.add_mouse_pos_event(x, y))
    host.frame(lambda io: io.add_mouse_button_event(0, True))
    assert app.drag_tool.grab is not None, f"the press at {(x, y)} missed the face"
    first = next(cursor)
    host.frame(lambda io: io.add_mouse_pos_event(*first))  # the drag's preparation: a big
    app.drag_tool.wait_until_prepared()  # rig's in the worker, not in the frames timed
    host.frame()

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


RIGS = {
    "embedded": ("embedded face", default_model),
    "ict": ("synthetic 26k", lambda: grid_rig(26_719, 57)),
    "metahuman": ("synthetic 24k", lambda: grid_rig(24_000, 669)),
    "film": ("synthetic 100k", lambda: grid_rig(100_000, 1000)),
    "textured": ("textured 24k", lambda: dressed(grid_rig(24_000, 669))),
}
COLUMNS = (
    ("vertices", "vertices", "d"),
    ("targets", "targets", "d"),
    ("idle_ms", "idle", ".2f"),
    ("idle_redrawn_ms", "redrawn", ".2f"),
    ("redrawn_material_ms", "material", ".2f"),
    ("material_ratio", "mat./clay", ".2f"),
    ("drag_ms", "drag", ".2f"),
    ("drag_idle_ms", "(idle)", ".2f"),
    ("drag_engaged_ms", "drag eng.", ".2f"),
    ("drag_engaged_idle_ms", "(idle)", ".2f"),
    ("drag_engaged_rest_ms", "eng. rest", ".2f"),
    ("drag_engaged_rest_idle_ms", "(idle)", ".2f"),
    ("grab_ms", "grab", ".2f"),
    ("grab_engaged_ms", "grab eng.", ".2f"),
    ("pick_ms", "pick", ".2f"),
    ("box_depth_ms", "box depth", ".2f"),
)
SPLIT = (
    ("idle_ui_ms", "idle ui"),
    ("drag_ui_ms", "drag ui"),
    ("drag_scene_ms", "drag scene"),
    ("drag_solve_ms", "drag solve"),
    ("drag_engaged_scene_ms", "eng. scene"),
    ("drag_engaged_solve_ms", "eng. solve"),
    ("drag_engaged_rest_scene_ms", "rest scene"),
    ("drag_engaged_rest_solve_ms", "rest solve"),
)
OPENING = (
    ("open_to_first_frame_s", "1st frame s"),
    ("open_to_ready_s", "ready s"),
    ("engage_s", "engage s"),
    ("deltas_mb", "deltas MB"),
    ("peak_rss_mb", "peak RSS MB"),
    ("pose_device", "pose on", "s"),
)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="1280x800")
    parser.add_argument("--seconds", type=float, default=4.0, help="of playback per model")
    parser.add_argument("--rigs", default=",".join(RIGS), help=f"among {', '.join(RIGS)}")
    parser.add_argument("--json", action="store_true", help="print the rows as a JSON list")
    parser.add_argument("--row", help=argparse.SUPPRESS)  # one rig, in a process of its own
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    if args.row:
        name, build = RIGS[args.row]
        print(json.dumps(measure(name, build(), size, args.frames)))
        return 0
    rows = []
    for key in args.rigs.split(","):  # a process each: its peak memory is its own
        command = [sys.executable, __file__, "--row", key, "--frames", str(args.frames),
                   "--size", args.size]  # fmt: skip
        output = subprocess.run(command, check=True, capture_output=True, text=True).stdout
        rows.append(json.loads(output.strip().splitlines()[-1]))
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    from blendatten_app.renderer import create_offscreen_context

    ctx = create_offscreen_context()
    print(f"# {ctx.info['GL_RENDERER']}, {os.cpu_count()} cores, {size[0]}x{size[1]}; medians, ms")
    for columns in (COLUMNS, SPLIT, OPENING):
        labels = [column[1] for column in columns]
        print(f"{'model':<16}" + "".join(f"{label:>12}" for label in labels))
        for row in rows:
            cells = []
            for column in columns:
                form = column[2] if len(column) > 2 else ".2f"
                cells.append(f"{row.get(column[0], float('nan')):>12{form}}")
            print(f"{row['model']:<16}" + "".join(cells))
        print()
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
