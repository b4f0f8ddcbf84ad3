#!/usr/bin/env python3
"""Renderer benchmark: where a frame's time goes, offscreen on whatever EGL provides.

    python benchmarks/render.py [--size 800x800] [--frames 60] [--json]

For the embedded face and a 50k-vertex synthetic rig (a 224 x 224 grid, 52 targets), each frame
changes the weights and times, with the GL pipeline drained between steps (ctx.finish):

  blend     f0 + D w on the CPU (float32, sparse)
  normals   smooth vertex normals of the pose (area-weighted sums; the shader normalises)
  upload    the position and normal buffer writes
  draw      mesh and selection markers into a 4x multisampled framebuffer
  readback  resolve and read the pixels (offscreen renders and screenshots only)

Then a pose from scratch (every weight new, as an engaged slider drag makes them), blended with
its normals and uploaded, on the CPU (PoseBlender) and on the GPU (compute shaders,
app/gpu_pose.py), for the embedded face and rigs of 24,000 x 669 and 100,000 x 1000: "auto" is
where the posing tool blends on this machine.

Medians over the frames.  The GL renderer and version are printed: llvmpipe on machines with no
GPU, the vendor's driver where one is present.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from blendatten_app.camera import Camera  # noqa: E402
from blendatten_app.gpu_pose import pose_device  # noqa: E402
from blendatten_app.renderer import (  # noqa: E402
    OffscreenTarget,
    Renderer,
    RenderOptions,
    create_offscreen_context,
)
from solver import grid_quads, synthetic_rig  # noqa: E402

from blendatten_core import BlendshapeModel, Selection  # noqa: E402
from blendatten_core.resources import default_model  # noqa: E402


def grid_rig(n: int, m: int) -> BlendshapeModel:
    """The solver benchmark's synthetic rig, with the triangles of its grid."""
    rig = synthetic_rig(n, m)
    quads = grid_quads(n)
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return BlendshapeModel(rig.neutral, rig.deltas, rig.names, faces=faces)


def measure(ctx, name: str, model: BlendshapeModel, size, frames: int) -> dict:
    renderer = Renderer(ctx, model)
    renderer.set_selection(
        Selection.from_vertices(np.arange(0, model.n_vertices, max(1, model.n_vertices // 20)))
    )
    target = OffscreenTarget(ctx, size)
    low, high = model.neutral.min(axis=0), model.neutral.max(axis=0)
    camera = Camera.framing(low, high, view="three-quarter", aspect=size[0] / size[1])
    rng = np.random.default_rng(0)
    steps = {key: [] for key in ("blend", "normals", "upload", "draw", "readback", "total")}
    for frame in range(frames + 3):
        weights = rng.uniform(0, 1, model.n_targets) * (rng.random(model.n_targets) < 0.3)
        clock = [time.perf_counter()]
        positions = renderer.blender.blend(weights)
        clock.append(time.perf_counter())
        normals = renderer.blender.normals(positions)
        clock.append(time.perf_counter())
        renderer.update(positions, normals=normals)
        ctx.finish()
        clock.append(time.perf_counter())
        target.use()
        renderer.draw(camera, RenderOptions())
        ctx.finish()
        clock.append(time.perf_counter())
        target.read()
        clock.append(time.perf_counter())
        if frame >= 3:  # warm-up frames compile shaders and fault pages in
            for key, start, stop in zip(steps, clock, clock[1:], strict=False):
                steps[key].append(stop - start)
            steps["total"].append(clock[-1] - clock[0])
    target.release()
    renderer.release()
    medians = {key: 1000 * statistics.median(values) for key, values in steps.items()}
    return {"model": name, "vertices": model.n_vertices, "triangles": len(model.faces), **medians}


def pose_times(ctx, name: str, model: BlendshapeModel, frames: int) -> dict:
    """ms per pose from scratch, blended, with normals, uploaded and drawable, on each device."""
    row = {"model": name, "vertices": model.n_vertices, "targets": model.n_targets,
           "nonzeros": int(model.deltas.nnz)}  # fmt: skip
    for device in ("cpu", "gpu"):
        renderer = Renderer(ctx, model, pose_on=device)
        if renderer.pose_device != device:  # no compute shaders here
            row[f"{device}_pose"] = float("nan")
            renderer.release()
            continue
        rng = np.random.default_rng(0)
        times = []
        for frame in range(frames + 3):
            weights = rng.uniform(0, 1, model.n_targets)
            start = time.perf_counter()
            renderer.update_pose(weights)
            ctx.finish()
            if frame >= 3:
                times.append(1000 * (time.perf_counter() - start))
        row[f"{device}_pose"] = statistics.median(times)
        renderer.release()
    row["auto"] = pose_device(ctx, model, "auto")[0]
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="800x800")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    ctx = create_offscreen_context()
    info = (
        f"{ctx.info['GL_RENDERER']} (OpenGL {ctx.info['GL_VERSION']}), {os.cpu_count()} cores, "
        f"{size[0]}x{size[1]}, 4x MSAA"
    )
    rows = [
        measure(ctx, "embedded face", default_model(), size, args.frames),
        measure(ctx, "synthetic 50k", grid_rig(50_176, 52), size, args.frames),
    ]
    poses = [
        pose_times(ctx, "embedded face", default_model(), args.frames),
        pose_times(ctx, "synthetic 24k", grid_rig(24_000, 669), args.frames),
        pose_times(ctx, "synthetic 100k", grid_rig(100_000, 1000), args.frames),
    ]
    if args.json:
        print(json.dumps({"renderer": info, "rows": rows, "poses": poses}, indent=2))
        return 0
    print(f"# {info}; medians of {args.frames} frames, ms")
    print(
        f"{'model':<16}{'vertices':>9}{'blend':>8}{'normals':>9}{'upload':>8}{'draw':>8}{'readback':>10}{'total':>8}"
    )
    for row in rows:
        print(
            f"{row['model']:<16}{row['vertices']:>9}{row['blend']:>8.2f}{row['normals']:>9.2f}"
            f"{row['upload']:>8.2f}{row['draw']:>8.2f}{row['readback']:>10.2f}{row['total']:>8.2f}"
        )
    print(f"\n# a pose from scratch with its normals, uploaded; medians of {args.frames}, ms")
    print(f"{'model':<16}{'vertices':>9}{'targets':>8}{'cpu':>8}{'gpu':>8}{'auto':>6}")
    for row in poses:
        print(
            f"{row['model']:<16}{row['vertices']:>9}{row['targets']:>8}{row['cpu_pose']:>8.2f}"
            f"{row['gpu_pose']:>8.2f}{row['auto']:>6}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
