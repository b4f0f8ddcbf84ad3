"""The NPZ model form.

Arrays: ``neutral (n, 3)``, ``names (m,)`` (a string array), optional ``faces (f, 3)``,
``ranges (m, 2)``, ``default_weights (m,)`` and the mesh parts ``part_names (p,)`` with
``part_bounds (p, 4)`` (vertex start, stop, triangle start, stop).  The deltas are either dense,
``deltas (m, n, 3)``, or sparse, the CSC arrays ``delta_data``, ``delta_indices``,
``delta_indptr`` of the (3n, m) matrix (what :func:`write_npz` writes: real targets move a few
percent of the vertices).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..model import BlendshapeModel, MeshPart
from .files import write_atomic

_SPARSE = ("delta_data", "delta_indices", "delta_indptr")


def read_npz(path: str | Path) -> BlendshapeModel:
    path = Path(path)
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise InputError(path, f"not a readable NPZ archive ({error})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise InputError(path, "not an NPZ archive (a single .npy array)")
    with archive:
        try:
            arrays = {name: archive[name] for name in archive.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
            raise InputError(path, f"corrupt NPZ archive ({error})") from None
    for required in ("neutral", "names"):
        if required not in arrays:
            raise InputError(path, f"missing array {required!r}")
    names = arrays["names"]
    if names.dtype.kind not in "US" or names.ndim != 1:
        raise InputError(path, "'names' must be a 1-D string array")
    names = [str(name) for name in names.astype(str)]
    neutral = arrays["neutral"]
    if "deltas" in arrays:
        deltas = arrays["deltas"]
    elif all(key in arrays for key in _SPARSE):
        if neutral.ndim != 2:
            raise InputError(path, f"neutral must have shape (n, 3), got {neutral.shape}")
        try:
            deltas = sp.csc_matrix(
                tuple(arrays[key] for key in _SPARSE), shape=(3 * neutral.shape[0], len(names))
            )
        except (ValueError, TypeError) as error:
            raise InputError(path, f"inconsistent sparse deltas ({error})") from None
    else:
        raise InputError(path, "missing array 'deltas' (or the sparse delta_* arrays)")
    for key, array in arrays.items():
        if key not in ("names", "part_names") and array.dtype.kind not in "biuf":
            raise InputError(path, f"array {key!r} must be numeric, got {array.dtype}")
    parts = None
    if "part_names" in arrays and "part_bounds" in arrays:
        bounds = arrays["part_bounds"]
        if bounds.ndim != 2 or bounds.shape != (len(arrays["part_names"]), 4):
            raise InputError(path, "part_bounds must have shape (parts, 4)")
        parts = [
            MeshPart(str(name), *(int(v) for v in row))
            for name, row in zip(arrays["part_names"].astype(str), bounds, strict=True)
        ]
    try:
        return BlendshapeModel(
            neutral,
            deltas,
            names,
            faces=arrays.get("faces"),
            ranges=arrays.get("ranges"),
            default_weights=arrays.get("default_weights"),
            parts=parts,
        )
    except ValueError as error:
        raise InputError(path, str(error)) from None


def write_npz(path: str | Path, model: BlendshapeModel) -> None:
    """Write the sparse NPZ form atomically."""
    D = model.deltas
    arrays = {
        "neutral": model.neutral,
        "names": np.array(model.names),
        "ranges": model.ranges,
        "delta_data": D.data,
        "delta_indices": D.indices.astype(np.int64),
        "delta_indptr": D.indptr.astype(np.int64),
        "default_weights": model.default_weights,
        "part_names": np.array([part.name for part in model.parts]),
        "part_bounds": np.array(
            [[p.vertex_start, p.vertex_stop, p.face_start, p.face_stop] for p in model.parts]
        ),
    }
    if model.faces is not None:
        arrays["faces"] = model.faces
    write_atomic(path, lambda file: np.savez_compressed(file, **arrays), binary=True)
