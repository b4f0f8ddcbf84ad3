"""The NPZ model form.

Arrays: ``neutral (n, 3)``, ``names (m,)`` (a string array), optional ``faces (f, 3)``,
``ranges (m, 2)``, ``default_weights (m,)`` and the mesh parts ``part_names (p,)`` with
``part_bounds (p, 4)`` (vertex start, stop, triangle start, stop), ``units ()`` (the length
unit, a string such as "cm") and ``up ()`` (the up axis, "y" or "z" ...); without them both are
guessed.  The deltas are either dense, ``deltas (m, n, 3)``, or sparse, the CSC arrays
``delta_data``, ``delta_indices``,
``delta_indptr`` of the (3n, m) matrix (what :func:`write_npz` writes: real targets move a few
percent of the vertices).  Optional ``delta_threshold ()`` and ``delta_threshold_source ()`` (a
string) keep the record of the noise threshold the model was read with
(:attr:`BlendshapeModel.delta_threshold`).
"""

from __future__ import annotations

import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..model import BlendshapeModel, MeshPart
from ..tolerances import LIMITS
from ..units import UNITS, UP_AXES
from .files import open_regular, write_atomic

_SPARSE = ("delta_data", "delta_indices", "delta_indptr")
#: The arrays read, with the dtype kinds each may have (b, i, u, f: numbers; U, S: strings).  Any
#: other member is ignored without being read.
_KINDS = {
    "neutral": "biuf",
    "names": "US",
    "faces": "iu",
    "ranges": "biuf",
    "default_weights": "biuf",
    "deltas": "biuf",
    "delta_data": "biuf",
    "delta_indices": "iu",
    "delta_indptr": "iu",
    "part_names": "US",
    "part_bounds": "iu",
    "units": "biufUS",
    "up": "US",
    "delta_threshold": "f",
    "delta_threshold_source": "US",
}
#: Deflate expands data at most about 1032 times: a member declaring more is forged.
_DEFLATE_RATIO = 1100
_CHUNK = 1 << 20  # bytes read from a member at a time


@dataclass(frozen=True)
class _Member:
    """One array of the archive, known from its zip entry and .npy header before it is read."""

    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    dtype: np.dtype
    fortran_order: bool

    @property
    def nbytes(self) -> int:
        return math.prod(self.shape) * self.dtype.itemsize


def read_npz(path: str | Path) -> BlendshapeModel:
    """Read the NPZ form.  Every member's zip entry and .npy header (shape, dtype) is checked
    against the file's bytes, the other arrays and :data:`LIMITS` before any array is read, and
    sparse deltas are checked (indices in range, pointers rising from 0 to their count) before
    scipy sees them: a hostile archive is an InputError, never a crash or a huge allocation."""
    path = Path(path)
    with open_regular(path, "an NPZ archive") as file:
        if file.read(6) == b"\x93NUMPY":
            raise InputError(path, "not an NPZ archive (a single .npy array)")
        file.seek(0)
        try:
            archive = zipfile.ZipFile(file)
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as error:
            raise InputError(path, f"not a readable NPZ archive ({error})") from None
        with archive:
            try:
                members = _members(path, archive)
                n, m = _check_shapes(path, members)
                arrays = {
                    key: _load(path, archive, member)
                    for key, member in members.items()
                    if key != "deltas"
                }
                if "deltas" in members:
                    deltas = _dense_deltas(path, archive, members["deltas"], n, m)
                else:
                    deltas = _sparse_deltas(path, arrays, n, m)
            except InputError:
                raise
            except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError) as error:
                raise InputError(path, f"corrupt NPZ archive ({error})") from None
            except NotImplementedError as error:  # a zip feature zipfile lacks
                raise InputError(path, f"unsupported NPZ archive ({error})") from None
    try:
        names = [str(name) for name in arrays["names"].astype(str)]
        parts = None
        if "part_names" in arrays and "part_bounds" in arrays:
            parts = [
                MeshPart(str(name), *(int(v) for v in row))
                for name, row in zip(
                    arrays["part_names"].astype(str), arrays["part_bounds"], strict=True
                )
            ]
    except UnicodeDecodeError:
        raise InputError(path, "a name is not ASCII text (in a bytes array)") from None
    neutral = arrays["neutral"]
    units, units_source = "m", ""  # no stored unit: load_model guesses it
    if "units" in arrays:
        stored = arrays["units"]
        if stored.dtype.kind not in "US" or stored.shape != () or str(stored) not in UNITS:
            raise InputError(path, f"'units' must be one of {', '.join(UNITS)}")
        units, units_source = str(stored), "stored in the NPZ file"
    up, up_source = "y", ""  # no stored axis: load_model guesses it
    if "up" in arrays:
        stored = arrays["up"]
        if stored.dtype.kind not in "US" or stored.shape != () or str(stored) not in UP_AXES:
            raise InputError(path, f"'up' must be one of {', '.join(UP_AXES)}")
        up, up_source = str(stored), "stored in the NPZ file"
    threshold, threshold_source = None, ""  # none stored: the model's default rule
    if "delta_threshold" in arrays:
        stored = arrays["delta_threshold"]
        if stored.shape != () or not 0.0 <= float(stored) < math.inf:
            raise InputError(path, "'delta_threshold' must be one number >= 0")
        threshold = float(stored)
        if "delta_threshold_source" in arrays and arrays["delta_threshold_source"].shape == ():
            threshold_source = str(arrays["delta_threshold_source"])
    try:
        return BlendshapeModel(
            neutral,
            deltas,
            names,
            faces=arrays.get("faces"),
            ranges=arrays.get("ranges"),
            default_weights=arrays.get("default_weights"),
            parts=parts,
            units=units,
            units_source=units_source,
            up=up,
            up_source=up_source,
            delta_threshold=threshold,
            delta_threshold_source=threshold_source,
        )
    except ValueError as error:
        raise InputError(path, str(error)) from None


def _members(path: Path, archive: zipfile.ZipFile) -> dict[str, _Member]:
    """The known arrays' headers; nothing of their data is read."""
    members: dict[str, _Member] = {}
    for info in archive.infolist():
        key = info.filename.removesuffix(".npy")
        if key == info.filename or key not in _KINDS:
            continue
        if key in members:
            raise InputError(path, f"array {key!r} appears twice in the archive")
        if info.flag_bits & 0x1:
            raise InputError(path, f"array {key!r} is encrypted")
        if info.compress_type == zipfile.ZIP_STORED:
            plausible = info.file_size == info.compress_size
        elif info.compress_type == zipfile.ZIP_DEFLATED:
            plausible = info.file_size <= _DEFLATE_RATIO * max(info.compress_size, 1)
        else:
            raise InputError(path, f"array {key!r} is compressed in a way NPZ files never are")
        if not plausible:
            raise InputError(
                path,
                f"array {key!r} claims {info.file_size} bytes from {info.compress_size} stored",
            )
        with archive.open(info) as stream:
            shape, fortran_order, dtype = _header(stream)
            header_size = stream.tell()
        member = _Member(info, shape, dtype, fortran_order)
        if dtype.hasobject:
            raise InputError(path, f"array {key!r} holds Python objects, which are never loaded")
        if dtype.kind not in _KINDS[key] or dtype.fields is not None or dtype.subdtype:
            kind = {"US": "string", "iu": "integer"}.get(_KINDS[key], "numeric")
            raise InputError(path, f"array {key!r} must be {kind}, got {dtype}")
        if dtype.kind in "US" and dtype.itemsize > 4 * LIMITS.max_name_length:
            raise InputError(
                path, f"array {key!r} holds strings over {LIMITS.max_name_length} characters"
            )
        if any(length < 0 for length in shape) or header_size + member.nbytes != info.file_size:
            raise InputError(
                path,
                f"array {key!r} declares shape {shape} of {dtype} ({member.nbytes} bytes) but "
                f"holds {info.file_size - header_size} bytes",
            )
        members[key] = member
    return members


def _header(stream) -> tuple[tuple[int, ...], bool, np.dtype]:
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(stream)
    raise ValueError(f"unsupported .npy format version {version}")


def _check_shapes(path: Path, members: dict[str, _Member]) -> tuple[int, int]:
    """Shapes against each other and :data:`LIMITS`, from the headers alone; returns (n, m)."""
    for required in ("neutral", "names"):
        if required not in members:
            raise InputError(path, f"missing array {required!r}")
    if "deltas" not in members and not all(key in members for key in _SPARSE):
        raise InputError(path, "missing array 'deltas' (or the sparse delta_* arrays)")
    shape = {key: member.shape for key, member in members.items()}
    if len(shape["neutral"]) != 2 or shape["neutral"][1] != 3:
        raise InputError(path, f"neutral must have shape (n, 3), got {shape['neutral']}")
    if len(shape["names"]) != 1:
        raise InputError(path, "'names' must be a 1-D string array")
    (n, _), (m,) = shape["neutral"], shape["names"]
    if n > LIMITS.max_vertices:
        raise InputError(path, f"{n} vertices, beyond the limit of {LIMITS.max_vertices}")
    if m == 0:
        raise InputError(path, "names is empty: the model has zero targets")
    if m > LIMITS.max_targets:
        raise InputError(path, f"{m} targets, beyond the limit of {LIMITS.max_targets}")
    expected = {"ranges": (m, 2), "default_weights": (m,), "deltas": (m, n, 3)}
    if "deltas" not in members:
        nonzeros = shape["delta_data"]
        if len(nonzeros) != 1:
            raise InputError(path, f"delta_data must be 1-D, got shape {nonzeros}")
        if nonzeros[0] > LIMITS.max_delta_nonzeros:
            raise InputError(
                path,
                f"{nonzeros[0]} non-zero deltas, beyond the limit of {LIMITS.max_delta_nonzeros}",
            )
        expected.update(delta_indices=nonzeros, delta_indptr=(m + 1,))
    elif m * n * 3 > LIMITS.max_delta_nonzeros:
        raise InputError(
            path,
            f"dense deltas of {m * n * 3} coordinates, beyond the limit of "
            f"{LIMITS.max_delta_nonzeros}; store them sparse (delta_data, ...)",
        )
    if "part_names" in members:
        if len(shape["part_names"]) != 1 or shape["part_names"][0] > n:
            raise InputError(path, f"part_names must have shape (p,) with p <= {n}")
        expected["part_bounds"] = (shape["part_names"][0], 4)
    for key, wanted in expected.items():
        if key in shape and shape[key] != wanted:
            raise InputError(path, f"{key} must have shape {wanted}, got {shape[key]}")
    faces = shape.get("faces")
    if faces is not None and math.prod(faces) and (len(faces) != 2 or faces[1] != 3):
        raise InputError(path, f"faces must have shape (f, 3), got {faces}")
    if faces is not None and faces[0] > LIMITS.max_triangles:
        raise InputError(path, f"{faces[0]} triangles, beyond the limit of {LIMITS.max_triangles}")
    return n, m


def _load(path: Path, archive: zipfile.ZipFile, member: _Member) -> np.ndarray:
    """The member's array, read in chunks into its own memory (no second copy of its bytes)."""
    array = np.empty(math.prod(member.shape), member.dtype)
    if array.nbytes:
        flat = array.view(np.uint8)
        with archive.open(member.info) as stream:
            _header(stream)
            done = 0
            while done < flat.size:
                data = stream.read(min(_CHUNK, flat.size - done))
                if not data:
                    raise InputError(path, f"array {member.info.filename!r} is truncated")
                flat[done : done + len(data)] = np.frombuffer(data, np.uint8)
                done += len(data)
            stream.read(1)  # reaches the end: zipfile checks the CRC there
    order = "F" if member.fortran_order else "C"
    return array.reshape(member.shape, order=order)


def _dense_deltas(
    path: Path, archive: zipfile.ZipFile, member: _Member, n: int, m: int
) -> sp.csc_matrix | np.ndarray:
    """(m, n, 3) deltas read one target at a time into a sparse (3n, m) matrix, so that memory
    holds one dense target, not all of them."""
    if member.fortran_order:  # targets are not contiguous: read the whole array
        return _load(path, archive, member)
    size = 3 * n * member.dtype.itemsize
    data, indices, indptr = [], [], [0]
    with archive.open(member.info) as stream:
        _header(stream)
        for _ in range(m):
            chunk = stream.read(size)
            if len(chunk) != size:
                raise InputError(path, "array 'deltas' is truncated")
            column = np.frombuffer(chunk, member.dtype).astype(np.float64)
            keep = np.flatnonzero(column)
            data.append(column[keep])
            indices.append(keep)
            indptr.append(indptr[-1] + keep.size)
        stream.read(1)  # reaches the end: zipfile checks the CRC there
    return sp.csc_matrix(
        (np.concatenate(data), np.concatenate(indices), np.array(indptr)), shape=(3 * n, m)
    )


def _sparse_deltas(path: Path, arrays: dict[str, np.ndarray], n: int, m: int) -> sp.csc_matrix:
    """The CSC arrays as a matrix, once checked: scipy trusts them and would read out of bounds."""
    data = arrays["delta_data"].astype(np.float64, copy=False)
    indices = arrays["delta_indices"]  # compared in its own dtype: no copy, no wrap-around
    indptr = arrays["delta_indptr"].astype(np.int64)  # huge uint64 wrap negative: caught
    if indptr[0] != 0 or indptr[-1] != data.size or (np.diff(indptr) < 0).any():
        raise InputError(
            path, f"delta_indptr must rise from 0 to the number of deltas ({data.size})"
        )
    if data.size and (indices.min() < 0 or indices.max() >= 3 * n):
        raise InputError(
            path,
            f"delta_indices must lie in 0..{3 * n - 1} (3 per vertex), "
            f"got {indices.min()}..{indices.max()}",
        )
    return sp.csc_matrix((data, indices, indptr), shape=(3 * n, m))


def write_npz(path: str | Path, model: BlendshapeModel) -> None:
    """Write the sparse NPZ form atomically."""
    arrays = npz_arrays(model)
    write_atomic(path, lambda file: np.savez_compressed(file, **arrays), binary=True)


def npz_arrays(model: BlendshapeModel) -> dict[str, np.ndarray]:
    """The arrays of the sparse NPZ form of ``model``."""
    D = model.deltas
    arrays = {
        "neutral": model.neutral,
        "names": np.array(model.names),
        "ranges": model.ranges,
        "delta_data": D.data,
        "delta_indices": D.indices.astype(np.int64),
        "delta_indptr": D.indptr.astype(np.int64),
        "default_weights": model.default_weights,
        "units": np.array(model.units),
        "up": np.array(model.up),
        "delta_threshold": np.array(model.delta_threshold),
        "delta_threshold_source": np.array(model.delta_threshold_source),
        "part_names": np.array([part.name for part in model.parts]),
        "part_bounds": np.array(
            [[p.vertex_start, p.vertex_stop, p.face_start, p.face_stop] for p in model.parts]
        ),
    }
    if model.faces is not None:
        arrays["faces"] = model.faces
    return arrays
