"""Selections of coordinates (vertex x axis) that attenuation keeps in place.

A :class:`Selection` is an immutable value: every operation returns a new one, which makes undo in
the GUI a matter of keeping the old value.  Each axis of a vertex is selected on its own (the
paper's Fig. 4 selects only y), and each selected coordinate carries a weight in (0, 1] for soft
selections (1 = fully held).

JSON form, shared by the CLI and the GUI::

    {"selection": [{"vertex": 12, "axes": "xyz"}, {"vertex": 77, "axes": "y", "weight": 0.5}]}
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .model import AXES, BlendshapeModel


def _axis_indices(axes: str) -> np.ndarray:
    if not isinstance(axes, str) or not axes:
        raise ValueError(f"axes must be a non-empty string of x, y, z; got {axes!r}")
    lowered = axes.lower()
    if set(lowered) - set(AXES) or len(set(lowered)) != len(lowered):
        raise ValueError(f"axes must be distinct letters among x, y, z; got {axes!r}")
    return np.array(sorted(AXES.index(a) for a in lowered), dtype=np.int64)


def _vertex_array(vertices: Iterable[int] | int) -> np.ndarray:
    v = np.atleast_1d(np.asarray(vertices))
    if v.size == 0:
        return np.zeros(0, dtype=np.int64)
    if not np.issubdtype(v.dtype, np.integer):
        raise ValueError(f"vertex indices must be integers, got {v.dtype}")
    if v.min() < 0:
        raise ValueError(f"vertex index must be >= 0, got {int(v.min())}")
    return np.unique(v.astype(np.int64))


def _coordinates(vertices, axes: str) -> np.ndarray:
    v = _vertex_array(vertices)
    return (3 * v[:, None] + _axis_indices(axes)[None, :]).ravel()


def _check_weight(weight: float) -> float:
    weight = float(weight)
    if not (0.0 < weight <= 1.0):
        raise ValueError(f"selection weight must be in (0, 1], got {weight}")
    return weight


class Selection:
    """Selected coordinates (``3 * vertex + axis``) with weights in (0, 1]."""

    __slots__ = ("_coordinates", "_vertices", "_weights")

    def __init__(self, coordinates=(), weights=None):
        c = np.asarray(coordinates, dtype=np.int64).ravel()
        w = np.ones(c.size) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
        if w.shape != c.shape:
            raise ValueError("coordinates and weights differ in length")
        if c.size and c.min() < 0:
            raise ValueError(f"coordinate index must be >= 0, got {int(c.min())}")
        if w.size and not ((w > 0) & (w <= 1)).all():
            raise ValueError("selection weights must be in (0, 1]")
        order = np.argsort(c, kind="stable")
        c, w = c[order], w[order]
        if c.size > 1 and (np.diff(c) == 0).any():
            # The last weight given for a coordinate wins.
            last = np.append(np.diff(c) != 0, True)
            c, w = c[last], w[last]
        c.setflags(write=False)
        w.setflags(write=False)
        self._coordinates = c
        self._weights = w
        self._vertices: np.ndarray | None = None  # found when first asked (panels ask per frame)

    # -- construction ---------------------------------------------------------------------------

    @classmethod
    def from_vertices(cls, vertices, axes: str = "xyz", weight: float = 1.0) -> Selection:
        c = _coordinates(vertices, axes)
        return cls(c, np.full(c.size, _check_weight(weight)))

    # -- views ----------------------------------------------------------------------------------

    @property
    def coordinates(self) -> np.ndarray:
        """(k,) int64 sorted coordinate indices ``3 * vertex + axis``."""
        return self._coordinates

    @property
    def weights(self) -> np.ndarray:
        """(k,) float64 weights in (0, 1], aligned with :attr:`coordinates`."""
        return self._weights

    @property
    def vertices(self) -> np.ndarray:
        """Sorted unique vertices with at least one selected axis (read-only)."""
        if self._vertices is None:
            vertices = np.unique(self._coordinates // 3)
            vertices.setflags(write=False)
            self._vertices = vertices
        return self._vertices

    @property
    def is_soft(self) -> bool:
        return bool((self._weights < 1.0).any())

    def axes_of(self, vertex: int) -> str:
        """Selected axes of ``vertex`` as a string such as ``"xz"`` (empty if unselected)."""
        lo, hi = np.searchsorted(self._coordinates, [3 * vertex, 3 * vertex + 3])
        return "".join(AXES[c % 3] for c in self._coordinates[lo:hi])

    def axis_mask(self, n_vertices: int) -> np.ndarray:
        """(n_vertices, 3) bool: which axes of each vertex are selected."""
        self.check(n_vertices)
        mask = np.zeros(3 * n_vertices, dtype=bool)
        mask[self._coordinates] = True
        return mask.reshape(-1, 3)

    def __len__(self) -> int:
        return self._coordinates.size

    def __bool__(self) -> bool:
        return self._coordinates.size > 0

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Selection):
            return NotImplemented
        return np.array_equal(self._coordinates, other._coordinates) and np.array_equal(
            self._weights, other._weights
        )

    def __hash__(self) -> int:
        return hash((self._coordinates.tobytes(), self._weights.tobytes()))

    def __repr__(self) -> str:
        soft = ", soft" if self.is_soft else ""
        return f"Selection({len(self)} coordinates on {self.vertices.size} vertices{soft})"

    def check(self, n_vertices: int) -> None:
        """Raise ValueError when a selected vertex is outside a model of ``n_vertices``."""
        if self._coordinates.size and self._coordinates[-1] >= 3 * n_vertices:
            vertex = int(self._coordinates[-1] // 3)
            raise ValueError(
                f"selected vertex {vertex} is out of range: the model has {n_vertices} vertices"
            )

    # -- set operations -------------------------------------------------------------------------

    def union(self, other: Selection) -> Selection:
        """Coordinates in either; where both hold a coordinate, the larger weight."""
        c = np.concatenate([self._coordinates, other._coordinates])
        w = np.concatenate([self._weights, other._weights])
        order = np.lexsort((w, c))  # by coordinate, then weight: the last of each run is the max
        return Selection(c[order], w[order])

    def add(self, vertices, axes: str = "xyz", weight: float = 1.0) -> Selection:
        """Select ``axes`` of ``vertices``; a selected coordinate keeps the larger weight."""
        return self.union(Selection.from_vertices(vertices, axes, weight))

    def remove(self, vertices, axes: str = "xyz") -> Selection:
        keep = ~np.isin(self._coordinates, _coordinates(vertices, axes))
        return Selection(self._coordinates[keep], self._weights[keep])

    def toggle(self, vertices, axes: str = "xyz") -> Selection:
        """Unselect the given coordinates that are selected and select (weight 1) the others."""
        given = _coordinates(vertices, axes)
        present = np.isin(given, self._coordinates)
        return self.remove(vertices, axes).union(Selection(given[~present]))

    def with_weight(self, vertices, weight: float, axes: str = "xyz") -> Selection:
        """Set the weight of the given coordinates that are selected."""
        w = self._weights.copy()
        w[np.isin(self._coordinates, _coordinates(vertices, axes))] = _check_weight(weight)
        return Selection(self._coordinates, w)

    def clear(self) -> Selection:
        return Selection()

    def invert(self, n_vertices: int, axes: str = "xyz") -> Selection:
        """Within ``axes``: unselect what is selected and select (weight 1) everything else.

        Coordinates on other axes are left as they are.
        """
        self.check(n_vertices)
        return self.toggle(np.arange(n_vertices), axes)

    def mirror(
        self,
        model: BlendshapeModel,
        *,
        tolerance: float | None = None,
        extend: bool = True,
    ) -> tuple[Selection, np.ndarray]:
        """Mirror across the model's symmetry plane (see :meth:`BlendshapeModel.mirror_map`).

        Each selected coordinate maps to the same axis of the mirrored vertex, with its weight.
        With ``extend`` the mirror image is added to the selection, otherwise it replaces it.
        Returns the new selection and the selected vertices that have no mirror.
        """
        self.check(model.n_vertices)
        mirror = model.mirror_map(tolerance=tolerance)
        vertex, component = np.divmod(self._coordinates, 3)
        image = mirror[vertex]
        found = image >= 0
        mirrored = Selection(3 * image[found] + component[found], self._weights[found])
        unmatched = np.unique(vertex[~found])
        return (self.union(mirrored) if extend else mirrored), unmatched

    def grow(self, model: BlendshapeModel, steps: int = 1) -> Selection:
        """Add the mesh neighbours of selected vertices, with the axes and (largest) weight of the
        selected neighbours they touch."""
        self.check(model.n_vertices)
        adjacency = model.vertex_adjacency
        current = self
        for _ in range(steps):
            weight = _per_vertex_axis_weights(current, model.n_vertices)
            # Max over neighbours of each axis weight: sparse adjacency times dense columns does a
            # sum, so spread each axis by a boolean product and take the max over the selected
            # weight levels (few distinct values in practice).
            grown = np.zeros_like(weight)
            for level in np.unique(weight[weight > 0]):
                reached = (adjacency @ (weight >= level).astype(np.float64)) > 0
                grown[reached] = np.maximum(grown[reached], level)
            vertex, component = np.nonzero(grown)
            current = current.union(Selection(3 * vertex + component, grown[vertex, component]))
        return current

    def shrink(self, model: BlendshapeModel, steps: int = 1) -> Selection:
        """Remove the selected vertices that have an unselected mesh neighbour (the border)."""
        self.check(model.n_vertices)
        adjacency = model.vertex_adjacency
        current = self
        for _ in range(steps):
            selected = np.zeros(model.n_vertices)
            selected[current.vertices] = 1.0
            unselected_neighbours = adjacency @ (1.0 - selected)
            border = current.vertices[unselected_neighbours[current.vertices] > 0]
            current = current.remove(border, "xyz")
        return current

    # -- JSON -----------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """The selection-set JSON object; one entry per vertex and weight."""
        entries: list[dict[str, Any]] = []
        vertex, component = np.divmod(self._coordinates, 3)
        start = 0
        while start < vertex.size:
            stop = start
            while stop < vertex.size and vertex[stop] == vertex[start]:
                stop += 1
            weights = self._weights[start:stop]
            for weight in dict.fromkeys(weights.tolist()):
                axes = "".join(AXES[c] for c in component[start:stop][weights == weight])
                entry: dict[str, Any] = {"vertex": int(vertex[start]), "axes": axes}
                if weight != 1.0:
                    entry["weight"] = weight
                entries.append(entry)
            start = stop
        return {"selection": entries}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], n_vertices: int | None = None) -> Selection:
        """Parse the selection-set JSON object; ValueError names the offending entry."""
        if not isinstance(obj, Mapping) or "selection" not in obj:
            raise ValueError('expected an object with a "selection" list')
        entries = obj["selection"]
        if not isinstance(entries, list):
            raise ValueError('"selection" must be a list')
        coordinates: list[np.ndarray] = []
        weights: list[np.ndarray] = []
        for i, entry in enumerate(entries):
            where = f"selection entry {i}"
            if not isinstance(entry, Mapping) or "vertex" not in entry:
                raise ValueError(f'{where}: expected an object with "vertex"')
            unknown = set(entry) - {"vertex", "axes", "weight"}
            if unknown:
                raise ValueError(f"{where}: unknown key {sorted(unknown)[0]!r}")
            vertex = entry["vertex"]
            if isinstance(vertex, bool) or not isinstance(vertex, int) or vertex < 0:
                raise ValueError(f"{where}: vertex must be an integer >= 0, got {vertex!r}")
            if n_vertices is not None and vertex >= n_vertices:
                raise ValueError(
                    f"{where}: vertex {vertex} is out of range (the model has {n_vertices})"
                )
            weight = entry.get("weight", 1.0)
            if isinstance(weight, bool) or not isinstance(weight, (int, float)):
                raise ValueError(f"{where}: weight must be a number, got {weight!r}")
            try:
                c = _coordinates(vertex, entry.get("axes", "xyz"))
                weight = _check_weight(weight)
            except ValueError as error:
                raise ValueError(f"{where}: {error}") from None
            coordinates.append(c)
            weights.append(np.full(c.size, weight))
        if not coordinates:
            return cls()
        c, w = np.concatenate(coordinates), np.concatenate(weights)
        order = np.argsort(c, kind="stable")
        c, w = c[order], w[order]
        same = np.flatnonzero((np.diff(c) == 0) & (np.diff(w) != 0))
        if same.size:
            vertex, component = divmod(int(c[same[0]]), 3)
            raise ValueError(f"vertex {vertex} axis {AXES[component]} is listed with two weights")
        return cls(c, w)


def _per_vertex_axis_weights(selection: Selection, n_vertices: int) -> np.ndarray:
    weights = np.zeros(3 * n_vertices)
    weights[selection.coordinates] = selection.weights
    return weights.reshape(-1, 3)
