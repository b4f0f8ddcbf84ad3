"""A Blender mesh object's shape keys as a :class:`~blendatten_core.BlendshapeModel`.

Blender evaluates relative shape keys as ``basis + sum_k value_k (key_k - relative_k)``, each
difference times the key's vertex group where it names one; muted keys add nothing.  So the
model's neutral is the reference key (the basis), target ``k`` is ``key_k - relative_k``
(masked), and its slider range is the key's ``slider_min .. slider_max``.  Coordinates are the
object's local ones (Blender's units: metres unless the scene says otherwise).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from blendatten_core import BlendshapeModel


class RigError(ValueError):
    """A mesh object that cannot be posed: a one-line reason, naming the object."""


def key_names(obj) -> list[str]:
    """The names of the object's shape keys that are targets (every key but the basis)."""
    keys = _keys(obj)
    basis = keys.reference_key
    return [block.name for block in keys.key_blocks if block != basis]


def model_of(obj) -> BlendshapeModel:
    """The object's shape keys as a model (RigError when it has none to pose)."""
    keys = _keys(obj)
    mesh = obj.data
    n = len(mesh.vertices)
    basis = keys.reference_key
    blocks = [block for block in keys.key_blocks if block != basis]
    neutral = _coordinates(basis, n)
    cache = {basis.name: neutral}
    columns, ranges = [], []
    for block in blocks:
        relative = block.relative_key
        if relative.name not in cache:
            cache[relative.name] = _coordinates(relative, n)
        delta = _coordinates(block, n) - cache[relative.name]
        if block.mute:
            delta[:] = 0.0
        elif block.vertex_group:
            delta *= _group_weights(obj, block.vertex_group, n)[:, None]
        columns.append(sp.csc_matrix(delta.reshape(-1, 1)))
        ranges.append((block.slider_min, block.slider_max))
    deltas = sp.hstack(columns, format="csc") if columns else None
    mesh.calc_loop_triangles()
    faces = np.empty(3 * len(mesh.loop_triangles), dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", faces)
    return BlendshapeModel(neutral, deltas, [block.name for block in blocks],
                           faces=faces.reshape(-1, 3), ranges=np.array(ranges),
                           units="m", units_source="Blender's local coordinates")  # fmt: skip


def _keys(obj):
    if obj is None or obj.type != "MESH":
        raise RigError(f"{getattr(obj, 'name', obj)!s}: not a mesh object")
    keys = obj.data.shape_keys
    if keys is None or len(keys.key_blocks) < 2:
        raise RigError(f"{obj.name}: the mesh has no shape keys to pose")
    if not keys.use_relative:
        raise RigError(f"{obj.name}: its shape keys are absolute (not relative); blendatten "
                       "poses relative keys")  # fmt: skip
    return keys


def _coordinates(block, n: int) -> np.ndarray:
    buffer = np.empty(3 * n, dtype=np.float32)
    block.data.foreach_get("co", buffer)
    return buffer.astype(np.float64).reshape(n, 3)


def _group_weights(obj, name: str, n: int) -> np.ndarray:
    group = obj.vertex_groups.get(name)
    weights = np.zeros(n)
    if group is None:
        return np.ones(n)  # Blender ignores a key's vertex group that does not exist
    index = group.index
    for vertex in obj.data.vertices:
        for element in vertex.groups:
            if element.group == index:
                weights[vertex.index] = element.weight
    return weights
