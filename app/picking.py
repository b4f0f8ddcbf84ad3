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
    # Row by row (not a matrix product, whose rounding depends on how many rows it has).
    v = np.einsum("ij,j->i", q, direction) / safe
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


#: Vertices per chunk of the picker's boxes: small enough that a ray crosses few triangles
#: of the boxes it crosses, large enough that refitting the boxes stays a few array passes.
CHUNK_VERTICES = 64


class Picker:
    """:func:`pick` on a fixed set of triangles of a posable mesh, testing only the triangles
    near the ray: the same answer as testing every triangle, a fraction of the time on large
    meshes.

    Vertices are grouped in chunks of neighbours (the cells of a k-d split of the rest pose) and
    each triangle goes to the chunk of its first corner.  A chunk's box bounds its
    triangles' corners.  A pose refits the boxes (once per positions array; the grouping
    stays); a pick tests the triangles of the boxes the ray crosses, and :meth:`ranges_in`
    gives the triangles whose boxes a view can see, as runs of :attr:`chunk_faces`, the faces
    in chunk order (for an index buffer)."""

    def __init__(self, faces: np.ndarray, rest: np.ndarray):
        self.faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self._boxes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if not len(self.faces):
            self.face_order, self.chunk_faces = np.zeros(0, np.int64), self.faces
            return
        used = np.unique(self.faces)
        chunk_of = np.zeros(len(rest), np.int64)
        chunk_of[used] = spatial_chunks(np.asarray(rest, np.float64)[used], CHUNK_VERTICES)
        home = chunk_of[self.faces[:, 0]]
        #: triangle indices (into :attr:`faces`) in chunk order
        self.face_order = np.argsort(home, kind="stable")
        self.chunk_faces = self.faces[self.face_order]
        #: the chunks with triangles, and where their triangles start and stop in chunk order
        self._chunks = np.unique(home)
        self._starts = np.searchsorted(home[self.face_order], self._chunks)
        self._stops = np.searchsorted(home[self.face_order], self._chunks, side="right")
        # The distinct corners of each chunk's triangles, grouped by chunk: what its box bounds.
        n = len(rest)
        corners = np.unique(np.concatenate([home * n + self.faces[:, k] for k in range(3)]))
        self._corners = corners % n
        self._corner_starts = np.searchsorted(corners // n, self._chunks)

    def boxes(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(low, high), (c, 3) float64 each: the boxes of the chunks with triangles at this
        pose, padded for rounding; refitted when the positions array is another one."""
        if self._boxes is None or self._boxes[0] is not positions:
            # Coordinates as rows: reducing along rows is twice as fast.
            points = np.asarray(positions).take(self._corners, axis=0).T.copy()
            # fmin and fmax pass over NaN corners (a NaN weight's vertices), whose triangles
            # nothing hits, so the other triangles of their chunks stay pickable.
            low = np.fmin.reduceat(points, self._corner_starts, axis=1).T.astype(np.float64)
            high = np.fmax.reduceat(points, self._corner_starts, axis=1).T.astype(np.float64)
            # Far below any triangle, far above the rounding of a hit point or a clip test.
            size = np.fmax.reduce(np.abs(np.concatenate([low, high]).ravel()), initial=1e-30)
            margin = 1e-9 * size if np.isfinite(size) else 0.0
            self._boxes = (positions, low - margin, high + margin)
        return self._boxes[1], self._boxes[2]

    def _triangles(self, chunks: np.ndarray) -> np.ndarray:
        """The triangles (indices into :attr:`faces`, ascending) of the chosen chunks."""
        if not chunks.size:
            return np.zeros(0, np.int64)
        starts, stops = self._starts[chunks], self._stops[chunks]
        counts = stops - starts
        offsets = np.repeat(starts - np.cumsum(counts) + counts, counts)
        return np.sort(self.face_order[offsets + np.arange(counts.sum())])

    def pick(self, origin, direction, positions) -> Hit | None:
        if not len(self.faces):
            return None
        origin = np.asarray(origin, dtype=np.float64)
        direction = np.asarray(direction, dtype=np.float64)
        low, high = self.boxes(positions)
        candidates = self._triangles(np.flatnonzero(ray_crosses_boxes(origin, direction,
                                                                      low, high)))  # fmt: skip
        if not candidates.size:
            return None
        hit = pick(origin, direction, positions, self.faces[candidates])
        if hit is None:
            return None
        return Hit(int(candidates[hit.triangle]), hit.distance, hit.point, hit.vertex)

    def ranges_in(self, clip_from_world: np.ndarray, positions) -> list[tuple[int, int]]:
        """(first, count) runs of :attr:`chunk_faces` holding every triangle that may be seen
        through ``clip_from_world`` (a (4, 4) projection times view) at this pose: those of the
        boxes not wholly outside one plane of the view's frustum."""
        if not len(self.faces):
            return []
        low, high = self.boxes(positions)
        # Boxes that are not finite (a pose of infinite weights) are drawn, not tested.
        finite = np.isfinite(low).all(axis=1) & np.isfinite(high).all(axis=1)
        low, high = np.where(finite[:, None], low, 0.0), np.where(finite[:, None], high, 0.0)
        centre, extent = 0.5 * (high + low), 0.5 * (high - low)
        matrix = np.asarray(clip_from_world, dtype=np.float64)

        def largest(row: np.ndarray) -> np.ndarray:
            # Of a linear function over each box: at the corner its gradient points to.
            return centre @ row[:3] + extent @ np.abs(row[:3]) + row[3]

        w = matrix[3]
        # A margin for the GPU's float32 rounding: a millionth of the largest |w| of a corner.
        w_range = np.concatenate([largest(w), -largest(-w)])
        w = w + np.array([0.0, 0.0, 0.0, 1e-6 * np.abs(w_range).max(initial=0.0)])
        outside = np.zeros(len(low), bool)
        for axis in range(3):
            # Every corner beyond the plane x = w (or x = -w): w - x (or w + x) below 0 at all
            # eight, so at the largest.
            outside |= (largest(w - matrix[axis]) < 0.0) | (largest(w + matrix[axis]) < 0.0)
        outside &= finite
        seen = np.flatnonzero(~outside)
        if not seen.size:
            return []
        # Runs of consecutive chunks make one range each.
        breaks = np.flatnonzero(np.diff(seen) > 1)
        firsts = seen[np.concatenate([[0], breaks + 1])]
        lasts = seen[np.concatenate([breaks, [len(seen) - 1]])]
        return [(int(self._starts[a]), int(self._stops[b] - self._starts[a]))
                for a, b in zip(firsts, lasts, strict=True)]  # fmt: skip


def spatial_chunks(points: np.ndarray, size: int) -> np.ndarray:
    """(k,) chunk of each point: the cells of a k-d split of the points (at the median of the
    longest side, until a cell holds ``size`` or fewer), numbered so that neighbouring cells
    tend to have neighbouring numbers (left before right)."""
    order = np.arange(len(points))
    chunks = np.zeros(len(points), np.int64)
    cells, pending = 0, [(0, len(points))]
    while pending:
        low, high = pending.pop()
        if high - low <= size:
            chunks[order[low:high]] = cells
            cells += 1
            continue
        cell = order[low:high]
        coordinates = points[cell]
        axis = int(np.argmax(np.ptp(coordinates, axis=0)))
        middle = (high - low) // 2
        order[low:high] = cell[np.argpartition(coordinates[:, axis], middle)]
        pending += [(low + middle, high), (low, low + middle)]  # the left half first
    return chunks


def ray_crosses_boxes(origin, direction, low, high) -> np.ndarray:
    """(c,) bool: the ray (t >= 0) crosses the box ``low[i]``..``high[i]`` (slab test)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (low - origin) / direction
        t2 = (high - origin) / direction
    near, far = np.fmin(t1, t2), np.fmax(t1, t2)
    parallel = direction == 0  # inside the slab for all t, or never
    if parallel.any():
        inside = (low[:, parallel] <= origin[parallel]) & (origin[parallel] <= high[:, parallel])
        near[:, parallel] = np.where(inside, -np.inf, np.inf)
        far[:, parallel] = np.where(inside, np.inf, -np.inf)
    return far.min(axis=1) >= np.maximum(near.max(axis=1), 0.0)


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
