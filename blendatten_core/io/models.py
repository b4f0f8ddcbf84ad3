"""Load a model from any supported file, chosen by its extension."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..errors import InputError
from ..model import BlendshapeModel
from .gltf import read_gltf
from .npz import read_npz
from .obj import read_obj_targets

MODEL_SUFFIXES = (".glb", ".gltf", ".npz", ".obj")


def load_model(
    path: str | Path,
    *,
    targets: str | Path | None = None,
    delta: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> BlendshapeModel:
    """Read a model: glTF/GLB morph targets, NPZ, or a neutral OBJ with its target files
    (``targets``: a folder or glob of OBJs or MakeHuman ``.target`` files; ``delta``: the OBJs
    hold deltas rather than whole posed faces).  ``progress(done, total)`` is called as parts
    load."""
    path = Path(path)
    suffix = path.suffix.lower()
    if path.is_dir():
        raise InputError(path, "is a directory, expected a model file")
    if suffix not in MODEL_SUFFIXES:
        known = ", ".join(MODEL_SUFFIXES)
        raise InputError(path, f"unknown model format {suffix or '(none)'!r}; expected {known}")
    if not path.exists():
        raise InputError(path, "no such file")
    if suffix != ".obj" and (targets is not None or delta):
        raise InputError(path, "--targets and --delta apply to OBJ models only")
    if suffix == ".obj":
        return read_obj_targets(path, targets, delta=delta, progress=progress)
    if suffix == ".npz":
        return read_npz(path)
    return read_gltf(path, progress=progress)
