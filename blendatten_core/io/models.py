"""Load a model from any supported file, chosen by its extension."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..model import BlendshapeModel
from .npz import read_npz

MODEL_SUFFIXES = {".npz": read_npz}


def load_model(path: str | Path) -> BlendshapeModel:
    path = Path(path)
    reader = MODEL_SUFFIXES.get(path.suffix.lower())
    if reader is None:
        known = ", ".join(sorted(MODEL_SUFFIXES))
        raise InputError(
            path, f"unknown model format {path.suffix or '(none)'!r}; expected {known}"
        )
    if path.is_dir():
        raise InputError(path, "is a directory, expected a model file")
    if not path.exists():
        raise InputError(path, "no such file")
    return reader(path)
