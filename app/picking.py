"""Picking on the posed mesh: view rays against triangles, box and brush selections (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Hit:
    triangle: int
    distance: float  # along the ray
    point: np.ndarray  # (3,) world position of the hit
    vertex: int  # the triangle's corner nearest the hit point


def ray_triangle_distances(origin, direction, positions, faces) -> np.ndarray:
    """(f,) distance along the ray to each triangle (Moeller-Trumbore, two-sided); inf: missed."""
    corners = np.take(np.asarray(positions, np.float64), faces, axis=0)
    a = corners[:, 0]
    edge1, edge2 = corners[:, 1] - a, corners[:, 2] - a
    p = np.cross(direction, edge2)
    det = np.einsum("ij,ij->i", edge1, p)
    # Edge-on to the ray (or degenerate), each triangle judged by its own size: the answer
    # does not depend on which other triangles are tested.
    size = np.sqrt(np.einsum("ij,ij->i", edge1, edge1) * np.einsum("ij,ij->i", edge2, edge2))
    ok = np.abs(det) > 1e-14 * size * float(np.linalg.norm(direction)) + 1e-300
    safe = np.where(ok, det, 1.0)
    t_vec = origin - a
    u = np.einsum("ij,ij->i", t_vec, p) / safe
    q = np.cross(t_vec, edge1)
    v = (q @ direction) / safe
    t = np.einsum("ij,ij->i", edge2, q) / safe
    inside = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(inside, t, np.inf)


def pick(origin, direction, positions, faces) -> Hit | None:
    """The first triangle the ray hits and its corner nearest the hit point, or None."""
    if faces is None or not len(faces):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        distances = ray_triangle_distances(
            np.asarray(origin, float), np.asarray(direction, float), positions, faces
        )
    triangle = int(np.argmin(distances))
    if not np.isfinite(distances[triangle]):
        return None
    point = np.asarray(origin, float) + distances[triangle] * np.asarray(direction, float)
    corners = faces[triangle]
    nearest = corners[int(np.argmin(np.linalg.norm(positions[corners] - point, axis=1)))]
    return Hit(triangle, float(distances[triangle]), point, int(nearest))


class Picker:
    """:func:`pick` on a fixed set of triangles of a posable mesh, testing only the triangles
    near the ray: a triangle the ray hits has its corners within its longest edge of the hit
    point, so the corners within the pose's longest edge of the ray, and their triangles, are
    all that can be hit: the same answer as testing every triangle, several times faster on
    large meshes (the longest edge is measured once per pose: while the positions array stays
    the same)."""

    def __init__(self, faces: np.ndarray, rest: np.ndarray):
        self.faces = np.asarray(faces)
        self._incidence = None
        self._ends = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        if len(self.faces):
            from blendatten_core.geometry import vertex_face_incidence

            self._incidence = vertex_face_incidence(self.faces, len(rest))
            pairs = np.sort(np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]],
                                            self.faces[:, [2, 0]]]), axis=1)  # fmt: skip
            keys = np.unique(pairs[:, 0].astype(np.int64) * len(rest) + pairs[:, 1])
            self._ends = (keys // len(rest), keys % len(rest))  # each edge once
        self._longest: tuple[np.ndarray, float] | None = None  # (positions, longest edge)

    def _reach(self, positions: np.ndarray) -> float:
        if self._longest is None or self._longest[0] is not positions:
            points = np.asarray(positions)
            edges = points.take(self._ends[0], axis=0)
            edges -= points.take(self._ends[1], axis=0)
            longest = float(np.sqrt(np.einsum("ij,ij->i", edges, edges).max()))
            # In the positions' own precision: a margin for its rounding.
            self._longest = (positions, longest * (1.0 + 1e-5))
        return self._longest[1]

    def pick(self, origin, direction, positions) -> Hit | None:
        if self._incidence is None:
            return None
        origin = np.asarray(origin, dtype=np.float64)
        direction = np.asarray(direction, dtype=np.float64)
        relative = np.asarray(positions, np.float64) - origin
        along = relative @ (direction / np.linalg.norm(direction))
        off = np.einsum("ij,ij->i", relative, relative) - along * along  # squared, to the ray
        # A margin for the rounding of both (float64: far below any triangle's size).
        reach = self._reach(positions) * (1.0 + 1e-9) + 1e-12 * float(along.max(initial=0.0))
        near = np.flatnonzero(off <= reach * reach)
        if not near.size:
            return None
        mask = np.zeros(len(self.faces), dtype=bool)
        mask[self._incidence[near].indices] = True
        candidates = np.flatnonzero(mask)
        hit = pick(origin, direction, positions, self.faces[candidates])
        if hit is None:
            return None
        return Hit(int(candidates[hit.triangle]), hit.distance, hit.point, hit.vertex)


def visible_vertices(
    pixels: np.ndarray, depths: np.ndarray, depth_image: np.ndarray, *, tolerance: float
) -> np.ndarray:
    """(k,) bool: vertices at ``pixels`` (x, y, top-down) whose window depth is within
    ``tolerance`` of the rendered depth there, i.e. not hidden behind other geometry."""
    height, width = depth_image.shape
    x = np.clip(np.round(pixels[:, 0]).astype(int), 0, width - 1)
    y = np.clip(np.round(pixels[:, 1]).astype(int), 0, height - 1)
    # The surface's own depth varies across a pixel: compare with the nearest of a 3x3 patch.
    nearest = np.full(len(pixels), np.inf)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            nearest = np.minimum(
                nearest, depth_image[np.clip(y + dy, 0, height - 1), np.clip(x + dx, 0, width - 1)]
            )
    return depths <= nearest + tolerance


def in_rectangle(pixels: np.ndarray, corner_a, corner_b) -> np.ndarray:
    low = np.minimum(corner_a, corner_b)
    high = np.maximum(corner_a, corner_b)
    return ((pixels >= low) & (pixels <= high)).all(axis=1)


def brush_weights(
    positions: np.ndarray, centre: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices within ``radius`` of ``centre`` and their soft weights (1 at the centre, a smooth
    falloff to 0 at the rim), as (vertices, weights)."""
    distance = np.linalg.norm(positions - centre, axis=1)
    inside = np.flatnonzero(distance < radius)
    s = distance[inside] / radius
    weights = 1.0 - s * s * (3.0 - 2.0 * s)  # smoothstep falloff
    keep = weights > 1e-3
    return inside[keep], weights[keep]
