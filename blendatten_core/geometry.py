"""Small vectorized mesh computations shared by the loaders, the writers and the renderer."""

from __future__ import annotations

import numpy as np


def face_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f, 3) area-weighted (unnormalised) triangle normals, counter-clockwise front faces."""
    a, b, c = (positions[faces[:, i]] for i in range(3))
    return np.cross(b - a, c - a)


def vertex_normals(positions: np.ndarray, faces: np.ndarray | None, *, fallback=(0.0, 1.0, 0.0)):
    """(n, 3) unit smooth normals: the area-weighted sum of adjacent triangle normals.

    Vertices with no triangle (or only degenerate ones) get ``fallback``.
    """
    positions = np.asarray(positions)
    n = positions.shape[0]
    normals = np.zeros((n, 3), dtype=positions.dtype)
    if faces is not None and len(faces):
        per_face = face_normals(positions, faces)
        corners = faces.ravel()
        for axis in range(3):
            weights = np.repeat(per_face[:, axis], 3)
            normals[:, axis] = np.bincount(corners, weights=weights, minlength=n)
    length = np.linalg.norm(normals, axis=1)
    tiny = np.finfo(positions.dtype).tiny ** 0.5
    good = length > tiny
    normals[good] /= length[good, None]
    normals[~good] = fallback
    return normals
