"""Small vectorized mesh computations shared by the loaders, the writers and the renderer."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def face_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f, 3) area-weighted (unnormalised) triangle normals, counter-clockwise front faces."""
    faces = np.asarray(faces)
    positions = np.asarray(positions)
    # A gather per corner and the cross product by components, in place: three to four times
    # faster than a (f, 3, 3) gather and np.cross on a 100,000-vertex mesh.
    a = positions.take(faces[:, 0], axis=0)
    u = positions.take(faces[:, 1], axis=0)
    u -= a
    v = positions.take(faces[:, 2], axis=0)
    v -= a
    out = np.empty_like(u)
    for axis, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(u[:, i], v[:, j], out=out[:, axis])
        out[:, axis] -= u[:, j] * v[:, i]
    return out


def vertex_face_incidence(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """(n, f) float32 matrix with a 1 where a vertex is a corner of a triangle: summing the
    triangle normals at each vertex is one sparse product (reuse it for every pose)."""
    f = len(faces)
    rows = np.asarray(faces).ravel()
    columns = np.repeat(np.arange(f), 3)
    return sp.csr_matrix((np.ones(3 * f, np.float32), (rows, columns)), shape=(n, f))


def vertex_normals(
    positions: np.ndarray,
    faces: np.ndarray | None,
    *,
    incidence: sp.csr_matrix | None = None,
    fallback=(0.0, 1.0, 0.0),
):
    """(n, 3) unit smooth normals: the area-weighted sum of adjacent triangle normals.

    ``incidence`` (:func:`vertex_face_incidence`) saves rebuilding it for each pose.  Vertices
    with no triangle (or only degenerate ones) get ``fallback``.
    """
    positions = np.asarray(positions)
    n = positions.shape[0]
    normals = np.zeros((n, 3), dtype=positions.dtype)
    if faces is not None and len(faces):
        if incidence is None:
            incidence = vertex_face_incidence(faces, n)
        normals = incidence @ face_normals(positions, faces)
    return unit_normals(normals, positions.dtype, fallback)


def unit_normals(summed, dtype=np.float32, fallback=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(k, 3) unit vectors of summed triangle normals (``fallback`` where they cancel out)."""
    normals = np.array(summed, dtype=dtype)
    length = np.sqrt(np.einsum("ij,ij->i", normals, normals))  # np.linalg.norm is 4x slower
    tiny = np.finfo(normals.dtype).tiny ** 0.5
    bad = ~(length > tiny)  # a NaN length too
    # Divide all at once (masked indexing is five times slower), then mend the few bad ones.
    normals /= np.where(bad, 1.0, length)[:, None]
    normals[bad] = fallback
    return normals
