"""Files that ship with the package: shaders/ and assets/ (the embedded default face).

In an installed wheel they live in ``blendatten_core/_resources/`` (pyproject.toml's
force-include); in a source checkout or an editable install, at the repository's top level.
"""

from __future__ import annotations

from functools import cache, lru_cache
from pathlib import Path

DEFAULT_FACE = "default_face.glb"

_PACKAGE = Path(__file__).resolve().parent


@cache
def resource_dir(kind: str) -> Path:
    """The folder of ``kind`` ("shaders" or "assets")."""
    for candidate in (_PACKAGE / "_resources" / kind, _PACKAGE.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"blendatten's {kind}/ folder is missing from this installation")


def resource_path(kind: str, name: str) -> Path:
    path = resource_dir(kind) / name
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing from this installation")
    return path


def default_face_path() -> Path:
    return resource_path("assets", DEFAULT_FACE)


@lru_cache(maxsize=1)
def default_model():
    """The embedded default face (see assets/README.md)."""
    from .io import load_model

    return load_model(default_face_path())
