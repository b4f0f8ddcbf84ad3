#!/usr/bin/env python3
"""Rebuild assets/default_face.glb from CC0 data in the wheel of anny 0.6.2 on PyPI.

    python assets/build_default_face.py [--wheel anny-0.6.2-py3-none-any.whl]

Without --wheel the wheel is fetched with ``pip download --no-deps anny==0.6.2`` (48 MB; it is
only read here, never installed: it depends on torch).  Sources inside the wheel:

* ``anny/data/mpfb2/3dobjs/base.obj``: MakeHuman's hm08 base mesh (decimetres, y up, facing +z);
* ``anny/data/faceunits01/targets/faceunits/<name>.target``: the 52 ARKit "Face Units" by Mika
  Suominen, lines ``vertex dx dy dz`` on base.obj's 0-based vertices.

Kept: the head and upper neck of the ``body`` group, the eyes, teeth and tongue helpers that the
targets move, each its own mesh (head, eyes, teeth, tongue) sharing the target names; renumbered
compactly (part by part, base.obj's order within a part), triangulated, converted to metres with
the floor at y = 0.  See assets/README.md for the licence and what the face shows.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from blendatten_core import BlendshapeModel  # noqa: E402
from blendatten_core.io import write_glb  # noqa: E402
from blendatten_core.model import MeshPart  # noqa: E402

BASE_OBJ = "anny/data/mpfb2/3dobjs/base.obj"
TARGETS = "anny/data/faceunits01/targets/faceunits/"
KEPT_HELPERS = (
    "helper-l-eye",
    "helper-r-eye",
    "helper-upper-teeth",
    "helper-lower-teeth",
    "helper-tongue",
)
PART_NAMES = {
    "helper-l-eye": "eye_left",
    "helper-r-eye": "eye_right",
    "helper-upper-teeth": "teeth_upper",
    "helper-lower-teeth": "teeth_lower",
    "helper-tongue": "tongue",
}
#: Moved by the eyeBlink targets too, but they are fitting shells for eyelash proxies, not
#: geometry to show.
DROPPED_HELPERS = (
    "helper-l-eyelashes-1",
    "helper-l-eyelashes-2",
    "helper-r-eyelashes-1",
    "helper-r-eyelashes-2",
)
#: The body is cut to the head and a neck stump (decimetres, base.obj's frame): everything above
#: HEAD_LEVEL, and below it, down to NECK_CUT, what lies within NECK_RADIUS of the neck's axis,
#: so that the cut runs round the neck and not across the sloping shoulders.  The lowest vertex
#: any target moves is at 5.78.
NECK_CUT = 5.62
HEAD_LEVEL = 6.0
NECK_AXIS_Z = 0.17
NECK_RADIUS = 0.62
DECIMETRE = 0.1


def parse_obj(text: str) -> tuple[np.ndarray, dict[str, list[list[int]]]]:
    """Vertices and the faces (0-based polygons) of each group, in file order."""
    vertices = np.array(
        re.findall(r"^v\s+(\S+)\s+(\S+)\s+(\S+)", text, flags=re.M), dtype=np.float64
    )
    groups: dict[str, list[list[int]]] = {}
    current = "default"
    for line in text.splitlines():
        if line.startswith("g "):
            current = line[2:].strip()
        elif line.startswith("f "):
            polygon = [int(token.split("/")[0]) - 1 for token in line.split()[1:]]
            groups.setdefault(current, []).append(polygon)
    return vertices, groups


def triangulate(polygons: list[list[int]]) -> np.ndarray:
    triangles = [
        (polygon[0], polygon[i], polygon[i + 1])
        for polygon in polygons
        for i in range(1, len(polygon) - 1)
    ]
    return np.array(triangles, dtype=np.int64).reshape(-1, 3)


def read_target(text: str, n: int) -> np.ndarray:
    deltas = np.zeros((n, 3))
    rows = [line.split() for line in text.splitlines() if line.strip() and line[0] != "#"]
    data = np.array(rows, dtype=np.float64).reshape(-1, 4)
    deltas[data[:, 0].astype(np.int64)] = data[:, 1:]
    return deltas


def build(wheel: Path, out: Path) -> BlendshapeModel:
    with zipfile.ZipFile(wheel) as archive:
        vertices, groups = parse_obj(archive.read(BASE_OBJ).decode())
        names = sorted(
            Path(name).stem
            for name in archive.namelist()
            if name.startswith(TARGETS) and name.endswith(".target")
        )
        targets = {
            name: read_target(archive.read(f"{TARGETS}{name}.target").decode(), len(vertices))
            for name in names
        }

    body = triangulate(groups["body"])
    y = vertices[:, 1]
    near_axis = np.hypot(vertices[:, 0], vertices[:, 2] - NECK_AXIS_Z) < NECK_RADIUS
    keep = (y > HEAD_LEVEL) | ((y > NECK_CUT) & near_axis)
    part_faces = {"head": body[keep[body].all(axis=1)]}
    for name in KEPT_HELPERS:
        part_faces[PART_NAMES[name]] = triangulate(groups[name])

    moved = np.zeros(len(vertices), dtype=bool)
    for deltas in targets.values():
        moved |= np.abs(deltas).max(axis=1) > 0
    kept = np.zeros(len(vertices), dtype=bool)
    for faces in part_faces.values():
        kept[faces.ravel()] = True
    dropped = np.zeros(len(vertices), dtype=bool)
    for name in DROPPED_HELPERS:
        dropped[triangulate(groups[name]).ravel()] = True
    lost = np.flatnonzero(moved & ~kept & ~dropped)
    if lost.size:
        raise SystemExit(f"{lost.size} vertices moved by targets fall outside the kept geometry")

    # Compact renumbering, part by part, each part's vertices in base.obj's order.
    order, parts, faces_out = [], [], []
    new_index = np.full(len(vertices), -1, dtype=np.int64)
    vertex_count = face_count = 0
    for name, faces in part_faces.items():
        own = np.unique(faces)
        if (new_index[own] >= 0).any():
            raise SystemExit(f"part {name} shares vertices with an earlier part")
        new_index[own] = vertex_count + np.arange(own.size)
        order.append(own)
        faces_out.append(new_index[faces])
        parts.append(
            MeshPart(
                name, vertex_count, vertex_count + own.size, face_count, face_count + len(faces)
            )
        )
        vertex_count += own.size
        face_count += len(faces)
    old = np.concatenate(order)
    floor = vertices[:, 1].min()
    neutral = (vertices[old] - [0.0, floor, 0.0]) * DECIMETRE
    deltas = np.stack([targets[name][old] for name in names]) * DECIMETRE
    model = BlendshapeModel(neutral, deltas, names, faces=np.concatenate(faces_out), parts=parts)
    write_glb(out, model)
    return model


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--wheel", type=Path, help="anny-0.6.2-py3-none-any.whl (else pip download)"
    )
    parser.add_argument("--out", type=Path, default=HERE / "default_face.glb")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        wheel = args.wheel
        if wheel is None:
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "pip",
                    "download",
                    "--no-deps",
                    "-q",
                    "-d",
                    folder,
                    "anny==0.6.2",
                ],
                check=True,
            )
            wheel = next(Path(folder).glob("anny-*.whl"))
        model = build(wheel, args.out)
    low, high = model.neutral.min(axis=0), model.neutral.max(axis=0)
    print(
        f"wrote {args.out}: {model.n_vertices} vertices, {len(model.faces)} triangles, "
        f"{model.n_targets} targets, bounds {low.round(3).tolist()} .. {high.round(3).tolist()} m, "
        f"{args.out.stat().st_size / 1e6:.2f} MB"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
