"""The blendshape model: a neutral face plus a sparse matrix of target deltas.

Conventions (also in docs/method.md):

* ``n`` vertices, ``m`` targets.  Positions are float64 ``(n, 3)``.
* ``D`` is the ``(3n, m)`` delta matrix whose rows are ``x0, y0, z0, x1, y1, ...``: coordinate
  ``c = 3 * vertex + axis`` (axis 0, 1, 2 for x, y, z) is row ``c``; target ``k`` is column ``k``.
  A posed face is ``f = f0 + D w``.
* ``D`` is kept sparse in CSC form (one column per target, what products with ``w`` and the Gram
  matrix want) and, lazily, in CSR form (row slices for selections).
"""

from __future__ import annotations

import copy
import difflib
import threading
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .threads import usable_cores
from .tolerances import LIMITS, TOL
from .units import USER_SET, check_units, check_up, from_mm, size_warning, to_mm

AXES = "xyz"
#: Threads that compute the Gram matrix (each a block of its columns at a time).
GRAM_THREADS = 4


def csr_rows(matrix: sp.csr_matrix, low: int, high: int) -> sp.csr_matrix:
    """Rows ``low:high`` of a CSR matrix as a matrix whose value and index arrays are views of
    its own (scipy's slicing copies them, and so does building a matrix from views that hold
    less than half of their arrays: hundreds of MB on a film rig)."""
    start, stop = matrix.indptr[low], matrix.indptr[high]
    rows = sp.csr_matrix((high - low, matrix.shape[1]), dtype=matrix.dtype)
    rows.data, rows.indices = matrix.data[start:stop], matrix.indices[start:stop]
    rows.indptr = matrix.indptr[low : high + 1] - start
    return rows


@dataclass(frozen=True)
class MeshPart:
    """A named run of vertices and triangles, such as one mesh (head, eyes, teeth) of a file.

    Parts tile the model in order: vertices ``vertex_start:vertex_stop`` and triangles
    ``face_start:face_stop``, whose indices stay inside the part's vertices.
    """

    name: str
    vertex_start: int
    vertex_stop: int
    face_start: int
    face_stop: int

    @property
    def vertex_count(self) -> int:
        return self.vertex_stop - self.vertex_start


class BlendshapeModel:
    """A delta blendshape model ``f = f0 + D w``.

    Parameters
    ----------
    neutral : (n, 3) float
        The neutral face ``f0``.
    deltas : (m, n, 3) float array, or scipy.sparse matrix of shape (3n, m)
        Target deltas ``d_k = b_k - f0``; sparse rows are ``x0, y0, z0, x1, ...``.
    names : sequence of m str
        Target (slider) names, unique and non-empty.
    faces : (f, 3) int, optional
        Triangles, 0-based into ``neutral``.
    ranges : (m, 2) float, or mapping name -> (low, high), optional
        Slider ranges; default 0..1 for every target, negative values allowed.
    normals : (n, 3) float, optional
        The neutral face's vertex normals, where the file has them.
    normal_deltas : like ``deltas``, optional
        Normal morph targets (glTF NORMAL targets); without them normals are recomputed per pose.
    default_weights : (m,) float, optional
        Weights the file poses the model at (glTF ``mesh.weights``); default all zero.
    parts : sequence of MeshPart, optional
        The meshes the model was combined from; default one part named "mesh".
    units : str, optional
        The length unit of positions and deltas (a key of :data:`blendatten_core.units.UNITS`);
        default metres.
    units_source : str, optional
        How the unit was determined, for ``info`` and the GUI ("glTF: metres by the
        specification", "guessed from ...", "--units").
    up, up_source : str, optional
        The model's up axis ("y", "z", "-y", "-z"; default y, glTF's convention) and how it was
        determined.
    delta_threshold : float, optional
        The |delta| (model units) at and below which the reader treated delta coordinates as
        noise, zero; default ``TOL.active_rtol`` of the largest |delta|.  A record for ``info``:
        the deltas given are kept as they are.
    delta_threshold_source : str, optional
        Why that threshold ("the OBJs print 4 decimals ...").
    appearance : blendatten_core.appearance.Appearance, optional
        The materials the file gives (None: it gives none; the rig is drawn as clay).
    """

    def __init__(
        self,
        neutral,
        deltas,
        names: Sequence[str],
        *,
        faces=None,
        ranges=None,
        normals=None,
        normal_deltas=None,
        default_weights=None,
        parts: Sequence[MeshPart] | None = None,
        units: str = "m",
        units_source: str = "",
        up: str = "y",
        up_source: str = "",
        delta_threshold: float | None = None,
        delta_threshold_source: str = "",
        origin=None,
        appearance=None,
    ):
        neutral = np.array(neutral, dtype=np.float64)
        if neutral.ndim != 2 or neutral.shape[1] != 3:
            raise ValueError(f"neutral must have shape (n, 3), got {neutral.shape}")
        if neutral.shape[0] == 0:
            raise ValueError("neutral has no vertices")
        if not np.isfinite(neutral).all():
            raise ValueError("neutral contains NaN or Inf")
        _check_magnitude(neutral.ravel(), "neutral coordinates")
        n = neutral.shape[0]

        names = tuple(names)
        m = len(names)
        if m == 0:
            raise ValueError("the model has zero targets")
        for name in names:
            if not isinstance(name, str) or not name.strip():
                raise ValueError(f"target names must be non-empty strings, got {name!r}")
        if len(set(names)) != m:
            dupes = sorted({name for name in names if names.count(name) > 1})
            raise ValueError(f"duplicate target names: {', '.join(dupes)}")

        matrix = _delta_matrix(deltas, n, m)
        if not np.isfinite(matrix.data).all():
            bad = np.unique(matrix.indices[~np.isfinite(matrix.data)] // 3)
            raise ValueError(f"deltas contain NaN or Inf (vertex {int(bad[0])})")
        _check_magnitude(matrix.data, "deltas", matrix.indices)

        self._neutral = neutral
        self._neutral.setflags(write=False)
        self._deltas = matrix
        self._names = names
        self._index = {name: i for i, name in enumerate(names)}
        self._faces = None if faces is None else _check_faces(faces, n)
        self._ranges = _check_ranges(ranges, names)
        self._normals = None
        if normals is not None:
            self._normals = np.array(normals, dtype=np.float64)
            if self._normals.shape != (n, 3) or not np.isfinite(self._normals).all():
                raise ValueError(f"normals must be finite with shape ({n}, 3)")
        self._normal_deltas = None
        if normal_deltas is not None:
            self._normal_deltas = _delta_matrix(normal_deltas, n, m)
            if not np.isfinite(self._normal_deltas.data).all():
                raise ValueError("normal deltas contain NaN or Inf")
            _check_magnitude(self._normal_deltas.data, "normal deltas")
        self._default_weights = np.zeros(m)
        if default_weights is not None:
            self._default_weights = self.check_weights(default_weights, what="default weights")
        face_count = 0 if self._faces is None else len(self._faces)
        self._parts = _check_parts(parts, n, face_count, self._faces)
        self._units = check_units(units)
        self._units_source = units_source
        self._up = check_up(up)
        self._up_source = up_source
        self._origin = origin
        if delta_threshold is not None and not 0.0 <= float(delta_threshold) < np.inf:
            raise ValueError(f"delta_threshold must be finite and >= 0, got {delta_threshold}")
        self._delta_threshold = None if delta_threshold is None else float(delta_threshold)
        self._delta_threshold_source = delta_threshold_source
        if appearance is not None:
            appearance.check(n, face_count)
        self._appearance = appearance

    @classmethod
    def from_whole_face(cls, neutral, shapes, names, **kwargs) -> BlendshapeModel:
        """Build from whole-face targets ``b_k`` (each a complete posed face, ``(m, n, 3)``)."""
        neutral = np.asarray(neutral, dtype=np.float64)
        shapes = np.asarray(shapes, dtype=np.float64)
        if shapes.ndim != 3 or shapes.shape[1:] != neutral.shape:
            raise ValueError(
                f"whole-face targets must have shape (m, {neutral.shape[0]}, 3), got {shapes.shape}"
            )
        return cls(neutral, shapes - neutral[None], names, **kwargs)

    # -- basic properties -----------------------------------------------------------------------

    @property
    def neutral(self) -> np.ndarray:
        """(n, 3) float64, read-only."""
        return self._neutral

    @property
    def deltas(self) -> sp.csc_matrix:
        """(3n, m) sparse delta matrix ``D`` (CSC).  Do not modify."""
        return self._deltas

    @cached_property
    def delta_rows(self) -> sp.csr_matrix:
        """``D`` in CSR form, for row (coordinate) slices."""
        return self._deltas.tocsr()

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    @property
    def faces(self) -> np.ndarray | None:
        """(f, 3) int64 triangles, or None."""
        return self._faces

    @property
    def ranges(self) -> np.ndarray:
        """(m, 2) float64 slider ranges (low, high)."""
        return self._ranges

    @property
    def normals(self) -> np.ndarray | None:
        """(n, 3) float64 neutral normals from the file, or None."""
        return self._normals

    @property
    def normal_deltas(self) -> sp.csc_matrix | None:
        """(3n, m) sparse normal morph targets, or None (normals are then recomputed)."""
        return self._normal_deltas

    @property
    def default_weights(self) -> np.ndarray:
        """(m,) float64 weights the file poses the model at (zeros when it says nothing)."""
        return self._default_weights

    @property
    def parts(self) -> tuple[MeshPart, ...]:
        return self._parts

    @property
    def appearance(self):
        """The materials the file gives (an :class:`~blendatten_core.appearance.Appearance`),
        or None: drawn as clay."""
        return self._appearance

    def with_appearance(self, appearance) -> BlendshapeModel:
        """The same model with another look (None: clay).  Shares every array and cached
        quantity; ValueError when the look does not fit the model."""
        if appearance is not None:
            appearance.check(self.n_vertices, 0 if self._faces is None else len(self._faces))
        other = copy.copy(self)
        other._appearance = appearance
        return other

    @property
    def units(self) -> str:
        """The length unit of positions and deltas: "m", "dm", "cm", "mm" or "in"."""
        return self._units

    @property
    def units_source(self) -> str:
        """How :attr:`units` was determined (empty when the model was built in code)."""
        return self._units_source

    def with_units(self, units: str, source: str) -> BlendshapeModel:
        """The same model in another length unit (positions are not rescaled: the unit says what
        the numbers already mean).  Shares every array and cached quantity."""
        other = copy.copy(self)
        other._units = check_units(units)
        other._units_source = source
        return other

    @property
    def up(self) -> str:
        """The model's up axis: "y", "z", "-y" or "-z"."""
        return self._up

    @property
    def up_source(self) -> str:
        """How :attr:`up` was determined (empty when the model was built in code)."""
        return self._up_source

    @property
    def origin(self):
        """The document the model was read from, for writers that keep what blendatten does
        not edit (:class:`blendatten_core.io.gltf.GltfOrigin` for glTF), or None."""
        return self._origin

    def with_up(self, up: str, source: str) -> BlendshapeModel:
        """The same model with another up axis (positions are not rotated: the axis says how to
        look at them).  Shares every array and cached quantity."""
        other = copy.copy(self)
        other._up = check_up(up)
        other._up_source = source
        return other

    @property
    def delta_threshold(self) -> float:
        """|delta| (model units) at and below which the reader treated deltas as zero."""
        if self._delta_threshold is None:
            return TOL.active_rtol * self.max_abs_delta
        return self._delta_threshold

    @property
    def delta_threshold_source(self) -> str:
        """Why :attr:`delta_threshold` is what it is."""
        if self._delta_threshold is None:
            return f"{TOL.active_rtol:g} of the largest delta (float noise)"
        return self._delta_threshold_source or "given when the model was built"

    def size_warning(self, how: str = "give --units {}") -> str:
        """One line when the region the targets move cannot be a face in the model's unit and
        another unit would make it one, unless the user chose the unit ("" otherwise)."""
        if self._units_source == USER_SET:
            return ""
        return size_warning(self.moved_span, self._units, how)

    def to_mm(self, length):
        """A length (or array of lengths) in model units, in millimetres."""
        return to_mm(length, self._units)

    def from_mm(self, millimetres):
        """Millimetres in model units."""
        return from_mm(millimetres, self._units)

    @property
    def n_vertices(self) -> int:
        return self._neutral.shape[0]

    @property
    def n_targets(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        return (
            f"BlendshapeModel({self.n_vertices} vertices, {self.n_targets} targets, "
            f"{self._deltas.nnz} non-zero delta coordinates)"
        )

    # -- derived quantities, computed once ------------------------------------------------------

    @property
    def gram(self) -> np.ndarray:
        """(m, m) float64 ``G = D^T D``, from the sparse form, computed once."""
        gram = self.__dict__.get("_gram")
        return gram if gram is not None else self.compute_gram()

    def compute_gram(self, progress=None, threads: int | None = None) -> np.ndarray:
        """:attr:`gram`, computed now if it was not, a block of columns at a time on ``threads``
        threads (default: one a usable core; at most :data:`GRAM_THREADS`, since each holds a
        block's copy of ``D``), telling ``progress(fraction)`` as blocks finish, from those
        threads one at a time (seconds on a 1000-target film rig; the sparse products release
        the GIL, so a thread can do it while a window stays responsive)."""
        gram = self.__dict__.get("_gram")
        if gram is not None:
            return gram
        D = self._deltas
        m = D.shape[1]
        rows = D.T.tocsr()  # D^T, a target a row
        G = np.zeros((m, m))
        step = max(1, m // 20)
        blocks = [(start, min(start + step, m)) for start in range(0, m, step)]
        # Only the upper triangle: the block of columns start:stop against the targets before
        # stop (half the work), then mirrored, so G is exactly symmetric.
        total, done, lock = sum(stop for _, stop in blocks), [0], threading.Lock()

        def upper_block(block: tuple[int, int]) -> None:
            start, stop = block
            G[:stop, start:stop] = (csr_rows(rows, 0, stop) @ D[:, start:stop]).toarray()
            if progress is not None:
                with lock:
                    done[0] += stop
                    progress(done[0] / total)

        threads = usable_cores() if threads is None else threads
        threads = max(1, min(threads, GRAM_THREADS, len(blocks)))
        pool = ThreadPoolExecutor(threads, thread_name_prefix="gram")
        try:
            list(pool.map(upper_block, blocks[::-1]))  # the largest first: the threads even out
        finally:  # on an error (memory, a progress that raised) the blocks not yet begun go
            pool.shutdown(cancel_futures=True)
        lower = np.tril_indices(m, -1)
        G[lower] = G.T[lower]
        self.__dict__["_gram"] = G
        return G

    @cached_property
    def max_abs_delta(self) -> float:
        data = self._deltas.data
        return float(np.abs(data).max()) if data.size else 0.0

    @cached_property
    def active_coordinates(self) -> np.ndarray:
        """(3n,) bool: coordinates that some target moves by more than ``TOL.active_rtol`` of the
        model's largest |delta| (docs/method.md: static geometry must not
        inflate the default ``a``)."""
        active = np.zeros(3 * self.n_vertices, dtype=bool)
        if self.max_abs_delta == 0.0:
            return active
        D = self._deltas
        big = np.abs(D.data) > TOL.active_rtol * self.max_abs_delta
        active[D.indices[big]] = True
        return active

    @cached_property
    def active_coordinate_count(self) -> int:
        """How many coordinates are active (kept: the default ``a`` asks every frame)."""
        return int(np.count_nonzero(self.active_coordinates))

    @cached_property
    def moved_vertex_mask(self) -> np.ndarray:
        """(n,) bool: vertices some target moves (an active coordinate on any axis)."""
        return self.active_coordinates.reshape(-1, 3).any(axis=1)

    @cached_property
    def moved_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) corners of the neutral box around the vertices the targets move: the
        face, on a full-body avatar.  The whole model's box when no target moves anything."""
        points = self._neutral[self.moved_vertex_mask]
        if not len(points):
            points = self._neutral
        return points.min(axis=0), points.max(axis=0)

    @property
    def moved_span(self) -> float:
        """Largest extent of :attr:`moved_bounds`, in model units."""
        low, high = self.moved_bounds
        return float((high - low).max())

    @cached_property
    def moved_vertices(self) -> np.ndarray:
        """(m,) int: how many vertices each target moves (any axis, above the active threshold)."""
        D = self._deltas
        counts = np.zeros(self.n_targets, dtype=np.int64)
        threshold = TOL.active_rtol * self.max_abs_delta
        for k in range(self.n_targets):
            rows = D.indices[D.indptr[k] : D.indptr[k + 1]]
            values = D.data[D.indptr[k] : D.indptr[k + 1]]
            counts[k] = np.unique(rows[np.abs(values) > threshold] // 3).size
        return counts

    @cached_property
    def vertex_adjacency(self) -> sp.csr_matrix:
        """(n, n) boolean CSR adjacency of vertices sharing a triangle edge."""
        if self._faces is None:
            raise ValueError("the model has no faces, so vertex adjacency is undefined")
        f = self._faces
        i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
        j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
        n = self.n_vertices
        adjacency = sp.csr_matrix((np.ones(i.size, dtype=bool), (i, j)), shape=(n, n))
        adjacency.sum_duplicates()
        return adjacency

    @cached_property
    def vertex_motion(self) -> sp.csc_matrix:
        """(n, m) CSC: how far each target moves each vertex (the length of its delta)."""
        n = self.n_vertices
        coordinates = np.arange(3 * n)
        gather = sp.csr_matrix((np.ones(3 * n), (coordinates // 3, coordinates)), shape=(n, 3 * n))
        motion = (gather @ self._deltas.multiply(self._deltas)).tocsc()
        motion.data = np.sqrt(motion.data)
        return motion

    @cached_property
    def symmetry_plane(self) -> tuple[np.ndarray, float]:
        """``(normal, offset)``: the plane ``normal . p = offset`` the face is symmetric across,
        ``normal`` pointing to the face's left.

        First guessed from the rig's left/right target pairs (``eyeBlink_L`` and ``eyeBlink_R``):
        the centres of a pair's motions lie mirrored across the plane.  A rig without such pairs
        is taken as symmetric across x, through the centre of the face (:attr:`moved_bounds`).
        Then fitted to the neutral: each vertex and the vertex nearest its reflection are a
        mirrored pair, and the plane is the one halfway between them (twice: sculpted targets
        are rarely as symmetric as the mesh)."""
        from scipy.spatial import cKDTree

        normal, offset = self._symmetry_from_names()
        points = self._neutral
        span = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        tree = cKDTree(points)
        for _ in range(2):
            distance, nearest = tree.query(_reflected(points, normal, offset), k=1)
            matched = distance <= 1e-2 * span
            between = points[matched] - points[nearest[matched]]
            between *= np.where(between @ normal < 0.0, -1.0, 1.0)[:, None]
            direction = between.sum(axis=0)
            if not np.linalg.norm(direction) > 0.0:
                break
            normal = direction / np.linalg.norm(direction)
            midpoints = 0.5 * (points[matched] + points[nearest[matched]])
            offset = float(np.mean(midpoints @ normal))
        return normal, offset

    def _symmetry_from_names(self) -> tuple[np.ndarray, float]:
        from .names import NameIndex

        squared = self.vertex_motion.multiply(self.vertex_motion).tocsc()
        totals = np.asarray(squared.sum(axis=0)).ravel()
        directions, midpoints = [], []
        for left, right in NameIndex(self._names).side_pairs():
            if totals[left] == 0.0 or totals[right] == 0.0:
                continue
            centres = [squared[:, k].T @ self._neutral / totals[k] for k in (left, right)]
            between = (centres[0] - centres[1]).ravel()
            if np.linalg.norm(between) > 1e-6 * max(self.moved_span, 1e-300):
                directions.append(between / np.linalg.norm(between))
                midpoints.append(0.5 * (centres[0] + centres[1]).ravel())
        if not directions:
            low, high = self.moved_bounds
            return np.array([1.0, 0.0, 0.0]), float(0.5 * (low[0] + high[0]))
        normal = np.mean(directions, axis=0)
        normal /= np.linalg.norm(normal)
        return normal, float(np.mean(np.asarray(midpoints) @ normal))

    def mirrored_points(self, points: np.ndarray) -> np.ndarray:
        """``points`` ((k, 3)) reflected across :attr:`symmetry_plane`."""
        return _reflected(np.asarray(points, dtype=np.float64), *self.symmetry_plane)

    def mirrored_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Directions or displacements ((k, 3)) reflected across :attr:`symmetry_plane`."""
        return _reflected(np.asarray(vectors, dtype=np.float64), self.symmetry_plane[0], 0.0)

    def mirror_map(self, *, tolerance: float | None = None) -> np.ndarray:
        """(n,) int: for each vertex, its mirror image across :attr:`symmetry_plane`, or -1.

        A vertex's mirror is the nearest vertex to its reflection, accepted when closer than
        ``tolerance`` (default 1e-4 of the bounding-box diagonal; that map is kept, read-only).
        """
        from scipy.spatial import cKDTree

        kept = self.__dict__.get("_mirror_map")
        if tolerance is None and kept is not None:
            return kept
        points = self._neutral
        if tolerance is None:
            chosen = 1e-4 * float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        else:
            chosen = tolerance
        distance, nearest = cKDTree(points).query(self.mirrored_points(points), k=1)
        mirror = np.where(distance <= chosen, nearest, -1).astype(np.int64)
        if tolerance is None:
            mirror.flags.writeable = False
            self.__dict__["_mirror_map"] = mirror
        return mirror

    # -- evaluation -----------------------------------------------------------------------------

    def blend(self, weights) -> np.ndarray:
        """Posed positions ``f0 + D w`` as (n, 3) float64."""
        w = self.check_weights(weights)
        return self._neutral + (self._deltas @ w).reshape(-1, 3)

    def check_weights(self, weights, *, what: str = "weights") -> np.ndarray:
        """``weights`` as a float64 (m,) array, or a ValueError naming the problem."""
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.n_targets,):
            raise ValueError(f"{what} must have shape ({self.n_targets},), got {w.shape}")
        return check_weight_values(w, what)

    def selected_rows(self, coordinates: np.ndarray) -> np.ndarray:
        """Dense (k, m) rows of ``D`` for the given coordinate indices (the paper's ``S``)."""
        coordinates = np.asarray(coordinates, dtype=np.int64)
        if coordinates.size == 0:
            return np.zeros((0, self.n_targets))
        return self.delta_rows[coordinates].toarray()

    def dense_deltas(self) -> np.ndarray:
        """(m, n, 3) float64 deltas; for small models and tests only."""
        return self._deltas.toarray().T.reshape(self.n_targets, self.n_vertices, 3)

    # -- names ----------------------------------------------------------------------------------

    def target_index(self, name: str) -> int:
        """The index of target ``name``: its exact name, else the one target that reads the same
        in another naming convention (``eyeBlinkLeft`` finds ``eyeBlink_L``; see
        :mod:`blendatten_core.names`), so poses and curves carry between rigs."""
        index = self._index.get(name)
        if index is None:
            index = self.name_index.find_unique(name)
        if index is None:
            raise ValueError(_unknown_name_message(name, self._names))
        return index

    @cached_property
    def name_index(self):
        """The targets by normalised name (:class:`blendatten_core.names.NameIndex`)."""
        from .names import NameIndex

        return NameIndex(self._names)

    def weight_vector(self, mapping: Mapping[str, float]) -> np.ndarray:
        """(m,) float64 weights from ``{name: value}``; missing names are 0."""
        w = np.zeros(self.n_targets)
        for name, value in mapping.items():
            w[self.target_index(name)] = value
        return self.check_weights(w)

    def weight_mapping(self, weights) -> dict[str, float]:
        """``{name: value}`` for every target."""
        w = self.check_weights(weights)
        return {name: float(value) for name, value in zip(self._names, w, strict=True)}

    def indices_of(self, names: Iterable[str]) -> np.ndarray:
        return np.array([self.target_index(name) for name in names], dtype=np.int64)


def check_weight_values(values, what: str = "weights") -> np.ndarray:
    """``values`` (any shape) as float64, or a ValueError when one is NaN or infinite or beyond
    +-``TOL.max_weight``: the one check every weight input goes through."""
    w = np.asarray(values, dtype=np.float64)
    if w.size and np.abs(w).max() > TOL.max_weight:  # also inf (1e400 parses as inf)
        largest = np.abs(w).max()
        raise ValueError(f"{what} must lie within +-{TOL.max_weight:g}, got {largest:g}")
    if not np.isfinite(w).all():
        raise ValueError(f"{what} contain NaN or Inf")
    return w


def _unknown_name_message(name: str, names: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"unknown target name {name!r}{hint}"


def _delta_matrix(deltas, n: int, m: int) -> sp.csc_matrix:
    if sp.issparse(deltas):
        if deltas.shape != (3 * n, m):
            raise ValueError(
                f"sparse deltas must have shape (3n, m) = ({3 * n}, {m}), got {deltas.shape}"
            )
        matrix = sp.csc_matrix(deltas, dtype=np.float64, copy=True)
    else:
        dense = np.asarray(deltas, dtype=np.float64)
        if dense.shape != (m, n, 3):
            raise ValueError(f"deltas must have shape (m, n, 3) = ({m}, {n}, 3), got {dense.shape}")
        matrix = sp.csc_matrix(dense.reshape(m, 3 * n).T)
    matrix.sum_duplicates()
    matrix.eliminate_zeros()
    matrix.sort_indices()
    return matrix


def _check_magnitude(values: np.ndarray, what: str, rows: np.ndarray | None = None) -> None:
    """Refuse magnitudes beyond ``LIMITS.max_coordinate``, so that every blend within the weight
    limit stays finite in float32 (the GPU, the written files)."""
    if not values.size:
        return
    largest = int(np.argmax(np.abs(values)))
    if abs(values[largest]) > LIMITS.max_coordinate:
        where = "" if rows is None else f" (vertex {int(rows[largest]) // 3})"
        raise ValueError(
            f"{what} reach {abs(values[largest]):.3g}{where}, beyond the limit of "
            f"+-{LIMITS.max_coordinate:.3g}"
        )


def _check_faces(faces, n: int) -> np.ndarray:
    f = np.asarray(faces)
    if f.size == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (f, 3), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be integers, got {f.dtype}")
    if f.min() < 0 or f.max() >= n:
        raise ValueError(
            f"face vertex index out of range 0..{n - 1}: {int(f.min())}..{int(f.max())}"
        )
    return f.astype(np.int64)


def _check_parts(parts, n: int, face_count: int, faces) -> tuple[MeshPart, ...]:
    if parts is None:
        return (MeshPart("mesh", 0, n, 0, face_count),)
    parts = tuple(parts)
    vertex, face = 0, 0
    for part in parts:
        if (part.vertex_start, part.face_start) != (vertex, face) or (
            part.vertex_stop < part.vertex_start or part.face_stop < part.face_start
        ):
            raise ValueError(f"mesh part {part.name!r} does not follow the previous one")
        vertex, face = part.vertex_stop, part.face_stop
        if faces is not None and part.face_stop > part.face_start:
            own = faces[part.face_start : part.face_stop]
            if own.min() < part.vertex_start or own.max() >= part.vertex_stop:
                raise ValueError(f"mesh part {part.name!r} has triangles outside its vertices")
    if (vertex, face) != (n, face_count):
        raise ValueError("mesh parts do not cover every vertex and triangle")
    return parts


def _check_ranges(ranges, names: Sequence[str]) -> np.ndarray:
    m = len(names)
    out = np.tile([0.0, 1.0], (m, 1))
    if ranges is None:
        return out
    if isinstance(ranges, Mapping):
        index = {name: i for i, name in enumerate(names)}
        for name, bounds in ranges.items():
            if name not in index:
                raise ValueError(f"ranges: {_unknown_name_message(name, names)}")
            out[index[name]] = bounds
    else:
        given = np.asarray(ranges, dtype=np.float64)
        if given.shape != (m, 2):
            raise ValueError(f"ranges must have shape ({m}, 2), got {given.shape}")
        out[:] = given
    if not np.isfinite(out).all():
        raise ValueError("ranges contain NaN or Inf")
    bad = np.flatnonzero(out[:, 0] >= out[:, 1])
    if bad.size:
        raise ValueError(f"range of {names[bad[0]]!r} is empty: {out[bad[0]].tolist()}")
    return out


def _reflected(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """``points`` ((..., 3)) mirrored across the plane ``normal . p = offset``."""
    return points - 2.0 * (points @ normal - offset)[..., None] * normal
