"""The data the core ships: the embedded default face and its licence (assets/README.md).

In an installed wheel they live in ``blendatten_core/_resources/`` (pyproject.toml's
force-include, which leaves out the script that rebuilds the face); in a source checkout or an
editable install, in the repository's top-level ``assets/`` folder.
"""

from __future__ import annotations

from functools import cache, lru_cache
from pathlib import Path

DEFAULT_FACE = "default_face.glb"

_PACKAGE = Path(__file__).resolve().parent


@cache
def assets_dir() -> Path:
    """The folder that holds the embedded face."""
    for candidate in (_PACKAGE / "_resources", _PACKAGE.parent / "assets"):
        if (candidate / DEFAULT_FACE).is_file():
            return candidate
    raise FileNotFoundError(f"blendatten's {DEFAULT_FACE} is missing from this installation")


def default_face_path() -> Path:
    return assets_dir() / DEFAULT_FACE


@lru_cache(maxsize=1)
def default_model():
    """The embedded default face (see assets/README.md)."""
    from .io import load_model

    return load_model(default_face_path())
