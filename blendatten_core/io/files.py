"""The small text files shared by the CLI and the GUI: weights JSON, selection JSON, curve CSV."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..model import BlendshapeModel
from ..selection import Selection
from ..tolerances import TOL


def write_atomic(path: str | Path, write: Callable[[Any], None], *, binary: bool = False) -> None:
    """Write through ``write(file)`` into a temporary file beside ``path``, then rename it over
    ``path``: readers never see a partial file, and a failure leaves nothing behind."""
    path = Path(path)
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    except OSError as error:
        raise InputError(path, f"cannot write here: {error.strerror}") from None
    try:
        # mkstemp makes the file owner-only; give it the mode a plain open() would (or the one
        # of the file it replaces).
        os.chmod(temporary, _mode_for(path))
        mode = {"mode": "wb"} if binary else {"mode": "w", "encoding": "utf-8", "newline": ""}
        with os.fdopen(handle, **mode) as file:
            write(file)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _mode_for(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _strict_json(obj: Any) -> Any:
    """JSON has no infinity: non-finite numbers (alpha = inf) are written as strings ("inf")."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {key: _strict_json(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict_json(value) for value in obj]
    return obj


def write_json(path: str | Path, obj: Any) -> None:
    def dump(file):
        json.dump(_strict_json(obj), file, indent=2, allow_nan=False)
        file.write("\n")

    write_atomic(path, dump)


def read_file(path: str | Path, kind: str) -> bytes:
    """The bytes of a file, or an InputError naming it (``kind``: what it should be)."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except IsADirectoryError:
        raise InputError(path, f"is a directory, expected {kind}") from None
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None


def read_json(path: str | Path) -> Any:
    path = Path(path)
    try:
        text = read_file(path, "a JSON file").decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, "not UTF-8 text") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise InputError(path, f"malformed JSON: {error.msg} at line {error.lineno}") from None
    except RecursionError:
        raise InputError(path, "malformed JSON: nested too deeply") from None


def weights_from_json(obj: Any, model: BlendshapeModel, source: str | Path) -> np.ndarray:
    """(m,) weights from ``{"weights": {name: value}}``; missing names are 0."""
    if not isinstance(obj, dict) or not isinstance(obj.get("weights"), dict):
        raise InputError(source, 'expected an object {"weights": {"<target>": <number>, ...}}')
    for name, value in obj["weights"].items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(source, f"weight of {name!r} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise InputError(source, f"weight of {name!r} is not finite")
    try:
        return model.weight_vector(obj["weights"])
    except ValueError as error:
        raise InputError(source, str(error)) from None


def read_weights(path: str | Path, model: BlendshapeModel) -> np.ndarray:
    return weights_from_json(read_json(path), model, path)


def read_selection(path: str | Path, model: BlendshapeModel) -> Selection:
    try:
        return Selection.from_json(read_json(path), n_vertices=model.n_vertices)
    except InputError:
        raise
    except ValueError as error:
        raise InputError(path, str(error)) from None


def read_frames_csv(
    path: str | Path, model: BlendshapeModel
) -> tuple[list[str], list[str], np.ndarray]:
    """An animation curve: header ``frame,<name>,...``, one row per frame.

    Returns the frame labels, the column names (targets, in file order) and the (frames, m)
    weights, with targets that have no column at 0.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, f"cannot read: {error}") from None
    rows = [row for row in csv.reader(io.StringIO(text)) if row]
    if not rows:
        raise InputError(path, "empty CSV")
    header = [cell.strip() for cell in rows[0]]
    if not header or header[0].lower() != "frame":
        raise InputError(path, 'the first column of the header must be "frame"')
    columns = header[1:]
    if len(set(columns)) != len(columns):
        raise InputError(path, "a target appears twice in the header")
    try:
        indices = model.indices_of(columns)
    except ValueError as error:
        raise InputError(path, str(error)) from None
    body = rows[1:]
    if not body:
        raise InputError(path, "no frames after the header")
    frames = np.zeros((len(body), model.n_targets))
    labels = []
    for line, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise InputError(path, f"line {line}: {len(row)} fields, the header has {len(header)}")
        labels.append(row[0].strip())
        try:
            values = np.array([float(cell) for cell in row[1:]])
        except ValueError:
            raise InputError(path, f"line {line}: a weight is not a number") from None
        if not np.isfinite(values).all():
            raise InputError(path, f"line {line}: a weight is not finite")
        if values.size and np.abs(values).max() > TOL.max_weight:
            raise InputError(path, f"line {line}: a weight is beyond +-{TOL.max_weight:g}")
        frames[line - 2, indices] = values
    return labels, columns, frames


def write_frames_csv(
    path: str | Path, labels: list[str], columns: list[str], model: BlendshapeModel, frames
) -> None:
    index = model.indices_of(columns)

    def dump(file):
        writer = csv.writer(file, lineterminator="\n")
        writer.writerow(["frame", *columns])
        for label, row in zip(labels, np.asarray(frames)[:, index], strict=True):
            writer.writerow([label, *(repr(float(v)) for v in row)])

    write_atomic(path, dump)
