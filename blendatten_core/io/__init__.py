"""Reading and writing models, weights, selections and curves.

Every reader raises :class:`blendatten_core.errors.InputError` (file + problem) for bad input, and
every writer writes atomically (a temporary file beside the target, then a rename), so a failed
command never leaves a half-written file.
"""

from .files import (
    read_frames_csv,
    read_json,
    read_selection,
    read_weights,
    write_atomic,
    write_frames_csv,
    write_json,
)
from .models import MODEL_SUFFIXES, load_model
from .npz import read_npz, write_npz

__all__ = [
    "MODEL_SUFFIXES",
    "load_model",
    "read_frames_csv",
    "read_json",
    "read_npz",
    "read_selection",
    "read_weights",
    "write_atomic",
    "write_frames_csv",
    "write_json",
    "write_npz",
]
