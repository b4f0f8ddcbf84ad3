#!/usr/bin/env python3
"""Model loading benchmark: a large OBJ target set, the same rig as GLB and NPZ, the default face.

    python benchmarks/io.py [--vertices 26719] [--targets 57] [--repeat 3]

The OBJ set is written the way ICT-FaceKit-style exports are: a neutral plus one whole-face OBJ
per expression, each with ``v``, ``vt``, ``vn`` and quad ``f v/vt/vn`` lines (about 230 MB of
text at the default size).  Medians of ``--repeat`` loads.  The OBJ set's first load parses the
files (and writes the cache entry; the cache is emptied before each), its cached load reads the
entry; the cache is a folder of the run, never the user's.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from timing import timed

from blendatten_core.io import load_model, write_glb, write_npz
from blendatten_core.resources import default_face_path


def write_obj_set(folder: Path, n: int, m: int, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] / side
    neutral = np.column_stack([grid, 0.1 * np.sin(4 * grid[:, 0])])
    quads = []
    for y in range(side - 1):
        for x in range(side - 1):
            a = y * side + x
            if a + side + 1 < n:
                quads.append((a, a + 1, a + side + 1, a + side))
    quads = np.array(quads) + 1
    face_lines = "".join(
        f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c} {d}/{d}/{d}\n" for a, b, c, d in quads
    )
    uv_lines = "".join(f"vt {u:.6f} {v:.6f}\n" for u, v in grid)
    normal_lines = "vn 0.000000 0.000000 1.000000\n" * n

    def write(path: Path, positions: np.ndarray):
        vertex_lines = "".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in positions)
        path.write_text(
            "# exported\n" + vertex_lines + uv_lines + normal_lines + "g face\n" + face_lines
        )

    write(folder / "neutral.obj", neutral)
    targets = folder / "targets"
    targets.mkdir()
    for k in range(m):
        centre = rng.uniform(0.1, 0.9, size=2)
        bump = np.exp(-np.sum((grid - centre) ** 2, axis=1) / 0.005)
        shape = neutral + bump[:, None] * rng.normal(size=3) * 0.02
        write(targets / f"expression_{k:02d}.obj", shape)
    return folder / "neutral.obj"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=26_719)
    parser.add_argument("--targets", type=int, default=57)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        cache = folder / "cache"
        os.environ["BLENDATTEN_CACHE_DIR"] = str(cache)
        neutral = write_obj_set(folder, args.vertices, args.targets)
        text_bytes = sum(p.stat().st_size for p in folder.rglob("*.obj"))
        # Dated a minute back, as a set exported earlier is: files changed within the last
        # seconds are not cached (their times could still miss a change).
        stamp = time.time() - 60
        for path in folder.rglob("*.obj"):
            os.utime(path, (stamp, stamp))

        def first_load():
            shutil.rmtree(cache, ignore_errors=True)
            return load_model(neutral)

        model = first_load()
        entry_bytes = sum(p.stat().st_size for p in cache.glob("*.npz"))
        write_glb(folder / "rig.glb", model)
        write_npz(folder / "rig.npz", model)
        rows = [
            (f"OBJ set ({args.targets + 1} files)", text_bytes, first_load),
            ("OBJ set, cached", entry_bytes, lambda: load_model(neutral)),
            (
                "the same rig as GLB",
                (folder / "rig.glb").stat().st_size,
                lambda: load_model(folder / "rig.glb"),
            ),
            (
                "the same rig as NPZ",
                (folder / "rig.npz").stat().st_size,
                lambda: load_model(folder / "rig.npz"),
            ),
            (
                "the default face (GLB)",
                default_face_path().stat().st_size,
                lambda: load_model(default_face_path()),
            ),
        ]
        print(f"# {args.vertices} vertices, {args.targets} targets; medians of {args.repeat} loads")
        print(f"{'model':<28}{'size MB':>10}{'load s':>10}{'MB/s':>10}")
        for label, size, load in rows:
            seconds = timed(load, args.repeat)
            print(f"{label:<28}{size / 1e6:>10.1f}{seconds:>10.3f}{size / 1e6 / seconds:>10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
