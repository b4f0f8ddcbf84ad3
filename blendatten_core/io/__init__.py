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
from .gltf import glb_bytes, read_gltf, write_glb
from .models import MODEL_SUFFIXES, load_model
from .npz import read_npz, write_npz
from .obj import read_obj_targets, write_obj, write_ply

__all__ = [
    "MODEL_SUFFIXES",
    "glb_bytes",
    "load_model",
    "read_frames_csv",
    "read_gltf",
    "read_json",
    "read_npz",
    "read_obj_targets",
    "read_selection",
    "read_weights",
    "write_atomic",
    "write_frames_csv",
    "write_glb",
    "write_json",
    "write_npz",
    "write_obj",
    "write_ply",
]
