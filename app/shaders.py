"""GLSL programs of the renderer, read once.

In an installed wheel the shaders ship inside this package (``glsl/``, pyproject.toml's
force-include); in a source checkout or an editable install they are the repository's top-level
``shaders/`` folder.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

#: Program name -> the shader stems it is built from (``<stem>.vert`` and ``<stem>.frag``).
PROGRAMS = ("mesh", "markers", "wire", "depth")
#: Compute shaders (``<name>.comp``, OpenGL 4.3): the pose blended on the GPU (gpu_pose.py).
COMPUTE_SHADERS = ("blend", "face_normals", "vertex_normals", "gather_markers", "heat")

_PACKAGE = Path(__file__).resolve().parent


@cache
def shaders_dir() -> Path:
    for candidate in (_PACKAGE / "glsl", _PACKAGE.parent / "shaders"):
        if (candidate / "mesh.vert").is_file():
            return candidate
    raise FileNotFoundError("blendatten's shaders are missing from this installation")


@cache
def shader_source(filename: str) -> str:
    path = shaders_dir() / filename
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing from this installation")
    return path.read_text(encoding="utf-8")


def shader_files() -> list[str]:
    folder = shaders_dir()
    stages = (".vert", ".frag", ".comp")
    return sorted(path.name for path in folder.iterdir() if path.suffix in stages)


def build_program(ctx, name: str):
    """A moderngl program from ``<name>.vert`` and ``<name>.frag``."""
    return ctx.program(
        vertex_shader=shader_source(f"{name}.vert"),
        fragment_shader=shader_source(f"{name}.frag"),
    )


def build_compute_shader(ctx, name: str):
    """A moderngl compute shader from ``<name>.comp``."""
    return ctx.compute_shader(shader_source(f"{name}.comp"))
