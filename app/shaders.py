"""GLSL programs from the packaged shaders/ folder, read once."""

from __future__ import annotations

from functools import cache

from blendatten_core.resources import resource_dir, resource_path

#: Program name -> the shader stems it is built from (``<stem>.vert`` and ``<stem>.frag``).
PROGRAMS = ("mesh", "markers", "wire")


@cache
def shader_source(filename: str) -> str:
    return resource_path("shaders", filename).read_text(encoding="utf-8")


def shader_files() -> list[str]:
    return sorted(
        path.name for path in resource_dir("shaders").iterdir() if path.suffix in (".vert", ".frag")
    )


def build_program(ctx, name: str):
    """A moderngl program from ``<name>.vert`` and ``<name>.frag``."""
    return ctx.program(
        vertex_shader=shader_source(f"{name}.vert"),
        fragment_shader=shader_source(f"{name}.frag"),
    )
