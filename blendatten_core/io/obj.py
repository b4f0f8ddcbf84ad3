"""Wavefront OBJ: target sets (a neutral plus one OBJ per target), MakeHuman ``.target`` files,
and the posed mesh.

Parsing is vectorized (regular expressions over the whole file, then numpy), so a set of 57
targets of 26,719 vertices (about 140 MB of text) loads in seconds.  Vertex order is the file's;
``vt``, ``vn``, groups, materials and the like are accepted and ignored; quads and n-gons are
split into triangle fans for display.
"""

from __future__ import annotations

import glob as globbing
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..model import BlendshapeModel
from ..tolerances import LIMITS, TOL
from .files import read_file, write_atomic

_VERTEX = re.compile(rb"^[ \t]*v[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.M)
_VERTEX_LINE = re.compile(rb"^[ \t]*v[ \t]", re.M)  # every v line, well formed or not
_FACE = re.compile(rb"^[ \t]*f[ \t]+([^\r\n#]*)", re.M)

Progress = Callable[[int, int], None]


def _read_bytes(path: Path) -> bytes:
    return read_file(path, "an OBJ file")


def obj_vertices(path: Path, data: bytes | None = None) -> np.ndarray:
    """(n, 3) float64 ``v`` positions in file order."""
    data = _read_bytes(path) if data is None else data
    found = _VERTEX.findall(data)
    if not found:
        raise InputError(path, "no vertices (v lines): not an OBJ mesh")
    lines = len(_VERTEX_LINE.findall(data))
    if lines != len(found):  # a short v line would shift every later index
        raise InputError(path, f"{lines - len(found)} v lines have fewer than 3 coordinates")
    try:
        vertices = np.array(found, dtype=np.float64)
    except ValueError:
        raise InputError(path, "a vertex coordinate is not a number") from None
    if not np.isfinite(vertices).all():
        raise InputError(path, "a vertex coordinate is NaN or Inf")
    return vertices


def obj_faces(path: Path, data: bytes, n: int) -> np.ndarray:
    """(f, 3) int64 triangles (n-gons as fans), 0-based; negative OBJ indices resolved."""
    matches = list(_FACE.finditer(data))
    polygons = [match.group(1).split() for match in matches]
    if not polygons:
        return np.zeros((0, 3), dtype=np.int64)
    # Negative indices count back from the last vertex read before the face, not the file's.
    vertex_offsets = np.array([m.start() for m in _VERTEX.finditer(data)], dtype=np.int64)
    before = np.searchsorted(vertex_offsets, np.array([m.start() for m in matches]))
    counts = np.array([len(corners) for corners in polygons])
    if counts.min() < 3:
        number = int(np.argmax(counts < 3)) + 1
        raise InputError(path, f"face {number} has fewer than 3 vertices")
    tokens = [corner.split(b"/", 1)[0] for corners in polygons for corner in corners]
    try:
        corners = np.array(tokens).astype(np.int64)
    except (ValueError, OverflowError):
        raise InputError(
            path, "a face vertex index is not an integer (or is far too large)"
        ) from None
    corners = np.where(corners < 0, corners + np.repeat(before, counts), corners - 1)
    if corners.min() < 0 or corners.max() >= n:
        bad = int(
            np.searchsorted(np.cumsum(counts), np.argmax((corners < 0) | (corners >= n)), "right")
        )
        raise InputError(path, f"face {bad + 1} uses a vertex outside 1..{n}")
    # Fan triangulation, vectorized: polygon p with c corners gives (s, s+i, s+i+1), i = 1..c-2.
    starts = np.cumsum(counts) - counts
    fans = counts - 2
    polygon = np.repeat(np.arange(len(counts)), fans)
    step = np.arange(fans.sum()) - np.repeat(np.cumsum(fans) - fans, fans) + 1
    first = starts[polygon]
    return np.column_stack([corners[first], corners[first + step], corners[first + step + 1]])


def read_obj_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    path = Path(path)
    data = _read_bytes(path)
    vertices = obj_vertices(path, data)
    return vertices, obj_faces(path, data, len(vertices))


def target_files(model_path: Path, targets: str | Path | None) -> list[Path]:
    """The target files for a neutral OBJ: ``targets`` as a folder or a glob, else a
    ``targets/`` folder beside the neutral.  OBJ files, or MakeHuman ``.target`` files."""
    try:
        return _target_files(model_path, targets)
    except (OSError, RuntimeError) as error:  # an unlistable folder, a symlink loop
        where = getattr(error, "filename", None) or targets or model_path.parent / "targets"
        reason = getattr(error, "strerror", None) or str(error)
        raise InputError(where, f"cannot list the target files: {reason}") from None


def _target_files(model_path: Path, targets: str | Path | None) -> list[Path]:
    if targets is None:
        folder = model_path.parent / "targets"
        if not folder.is_dir():
            raise InputError(
                model_path,
                "no targets: give --targets DIR|GLOB or put the target OBJs in a targets/ folder "
                "beside it",
            )
        targets = folder
    spec = Path(targets)
    if spec.is_dir():
        files = [p for p in spec.iterdir() if p.suffix.lower() in (".obj", ".target")]
        where = spec
    else:
        files = [Path(p) for p in globbing.glob(str(targets))]
        files = [p for p in files if p.suffix.lower() in (".obj", ".target") and p.is_file()]
        where = targets
    files = sorted(p for p in files if p.resolve() != model_path.resolve())
    if not files:
        raise InputError(where, "no target files (.obj or MakeHuman .target) there")
    kinds = {p.suffix.lower() for p in files}
    if len(kinds) > 1:
        raise InputError(where, "mixes .obj and .target files; give one kind")
    if len(files) > LIMITS.max_targets:
        limit = LIMITS.max_targets
        raise InputError(where, f"{len(files)} target files, beyond the limit of {limit}")
    return files


def read_makehuman_target(path: Path, n: int) -> np.ndarray:
    """(n, 3) deltas from ``vertex dx dy dz`` lines (0-based vertices of the base mesh)."""
    text = _read_bytes(path)
    rows = [
        line.split()
        for line in text.splitlines()
        if line.strip() and not line.lstrip().startswith(b"#")
    ]
    try:
        data = np.array(rows, dtype=np.float64)
    except ValueError:
        raise InputError(path, "expected lines 'vertex dx dy dz'") from None
    if data.ndim != 2 or data.shape[1] != 4:
        raise InputError(path, "expected lines 'vertex dx dy dz'")
    vertex = data[:, 0]
    if (
        (vertex != np.round(vertex)).any()
        or vertex.min(initial=0) < 0
        or vertex.max(initial=0) >= n
    ):
        raise InputError(path, f"a vertex index is outside the base mesh's 0..{n - 1}")
    if not np.isfinite(data).all():
        raise InputError(path, "a delta is NaN or Inf")
    deltas = np.zeros((n, 3))
    deltas[vertex.astype(np.int64)] = data[:, 1:]
    return deltas


def read_obj_targets(
    path: str | Path,
    targets: str | Path | None = None,
    *,
    delta: bool = False,
    progress: Progress | None = None,
) -> BlendshapeModel:
    """A neutral OBJ plus its targets: whole-face OBJs (same vertex count and order), delta OBJs
    (``delta=True``), or MakeHuman ``.target`` files.  Each target is named by its file stem."""
    path = Path(path)
    neutral, faces = read_obj_mesh(path)
    files = target_files(path, targets)
    n = len(neutral)
    makehuman = files[0].suffix.lower() == ".target"
    columns = []
    for number, file in enumerate(files):
        if progress:
            progress(number, len(files))
        if makehuman:
            d = read_makehuman_target(file, n)
        else:
            shape = obj_vertices(file)
            if len(shape) != n:
                raise InputError(
                    file, f"has {len(shape)} vertices, the neutral {path.name} has {n}"
                )
            d = shape if delta else shape - neutral
        columns.append(d.reshape(-1))
    if progress:
        progress(len(files), len(files))
    names = [file.stem for file in files]
    if len(set(names)) != len(names):
        raise InputError(files[0].parent, "two target files share a name")
    return BlendshapeModel(neutral, _drop_noise(columns, 3 * n), names, faces=faces)


def _drop_noise(columns: list[np.ndarray], rows: int) -> sp.csc_matrix:
    """Sparse (rows, m) deltas without float noise below ``TOL.active_rtol`` of the largest
    |delta| (whole-face targets minus the neutral leave rounding everywhere)."""
    largest = max((float(np.abs(c).max(initial=0.0)) for c in columns), default=0.0)
    threshold = TOL.active_rtol * largest
    data, indices, indptr = [], [], [0]
    for column in columns:
        keep = np.flatnonzero(np.abs(column) > threshold)
        data.append(column[keep])
        indices.append(keep)
        indptr.append(indptr[-1] + keep.size)
    return sp.csc_matrix(
        (np.concatenate(data), np.concatenate(indices), np.array(indptr)),
        shape=(rows, len(columns)),
    )


def write_obj(path: str | Path, positions: np.ndarray, faces: np.ndarray | None) -> None:
    """A mesh as OBJ text (positions with float32 precision, 1-based triangles)."""

    def dump(file):
        file.write("# written by blendatten\n")
        np.savetxt(file, np.asarray(positions, dtype=np.float32), fmt="v %.9g %.9g %.9g")
        if faces is not None and len(faces):
            np.savetxt(file, np.asarray(faces) + 1, fmt="f %d %d %d")

    write_atomic(path, dump)


def write_ply(path: str | Path, positions: np.ndarray, faces: np.ndarray | None) -> None:
    """A mesh as binary little-endian PLY (float32 positions, int32 triangles)."""
    positions = np.asarray(positions, dtype="<f4")
    faces = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by blendatten\n"
        f"element vertex {len(positions)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    records = np.zeros(len(faces), dtype=[("count", "u1"), ("corners", "<i4", (3,))])
    records["count"] = 3
    records["corners"] = faces
    data = header + positions.tobytes() + records.tobytes()
    write_atomic(path, lambda file: file.write(data), binary=True)
