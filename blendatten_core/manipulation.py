"""Direct manipulation with holds: drag points of the face, and the sliders follow.

The problem
-----------
Sliders are one way to pose; the other is to grab a point of the face and drag it, and let the
solver find the slider values (Lewis and Anjyo, "Direct Manipulation Blendshapes", IEEE CG&A
2010).  blendatten combines it with the held coordinates of attenuation.  Per mouse move, the
slider change ``x`` from the sliders when the drag began (``w0``) minimises::

    sum_d |E_d (D_d x - t_d)|^2  +  a * |L^1/2 S x|^2  +  p * sum_q |D_q x|^2  +  mu |x|^2

* ``D_d`` are the three rows of ``D`` of a dragged vertex, ``t_d`` where the cursor asks it to go
  (a displacement from where it was when the drag began) and ``E_d`` the directions that count:
  the view plane's two for a free drag (the depth is left to the rig: a screen cannot ask for
  it), all three for a drag along an axis or one typed on the command line;
* ``S``, ``L`` and ``a`` are the held selection, its soft weights and ``a`` as in attenuation (the
  term is there only while attenuation is engaged, or a selection is given on the command line):
  the held coordinates move as little as possible;
* ``D_q`` are the rows of pinned vertices, held with ``p = PIN_WEIGHT`` times a dragged
  coordinate's weight, so a pin moves about 1/p as much as it would unpinned;
* ``mu |x|^2`` keeps the sliders near where they were (Lewis and Anjyo's term).  ``mu`` is
  :data:`REGULARISATION` times the largest squared motion any one slider gives the dragged
  coordinates (``max_j |E D_d[:, j]|^2``).  Relative to the drag's own rows, it does not depend
  on the rig's scale (a rig in centimetres and the same rig in metres give the same weights) nor
  on how broad its targets are, and it costs the one slider that follows the cursor best a
  fraction ``REGULARISATION`` of its reach.  Without it, nearly dependent targets (the same
  motion in two targets, eye-look up and down) let the weights run off along combinations that
  move the dragged point hardly at all.

By default ``w0 + x`` stays in each slider's range (the same policy as attenuation), and locked
sliders do not move.  A motion the rig cannot make gives the nearest pose it can reach, never an
explosion of weights: the ranges bound ``x``, and without them the regulariser does
(``|x_j| <= |t| / (2 sqrt(mu))``).

Cost
----
The rows form a matrix ``A`` of ``R`` rows (two or three per dragged vertex, three per pin, one
per held coordinate), ``R`` a few dozen where ``D`` has ``3n`` rows.  Without bounds,
``x = A^T (A A^T + mu I)^-1 b``: the ``R x R`` factorisation is made once per drag (the rows do
not change while the cursor moves, only ``b``), so a move costs two triangular solves and
``A^T y``, O(R m).  Within the ranges the dual of the problem is an unconstrained, strongly
concave, piecewise quadratic function of ``y`` (R values), with ``x(y) = clip(A^T y / mu)``;
a semismooth Newton method with a line search maximises it, each step costing one ``R x R``
factorisation of ``mu I + A_F A_F^T`` over the sliders ``F`` inside their ranges, O(R^2 m).  It
starts from the previous move's ``y``, so a mouse move takes one or two steps; it ends exactly
(the optimality conditions hold to rounding) when a step keeps the set of sliders at their
bounds, and every step's ``x`` is feasible.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg

from .model import BlendshapeModel
from .selection import Selection
from .solver import default_alpha
from .tolerances import TOL

#: Pins hold with this many times the weight of a dragged coordinate.
PIN_WEIGHT = 1e4
#: The regulariser's strength relative to the drag's strongest slider (see the module text).
REGULARISATION = 1e-3
#: Newton steps before a bounded solve gives up (it returns its last, feasible, iterate).
MAX_STEPS = 100
AXES3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class DragTarget:
    """A dragged vertex: it should move by ``displacement`` ((3,), model units, from where it was
    when the drag began) along the orthonormal ``directions`` (default x, y and z; motion across
    them is left free)."""

    vertex: int
    displacement: tuple[float, float, float]
    directions: tuple[tuple[float, float, float], ...] = AXES3

    @classmethod
    def in_plane(cls, vertex: int, displacement, right, up) -> DragTarget:
        """A drag in the view plane spanned by the unit vectors ``right`` and ``up``."""
        plane = (tuple(map(float, right)), tuple(map(float, up)))
        return cls(int(vertex), tuple(map(float, displacement)), plane)

    @classmethod
    def along(cls, vertex: int, displacement) -> DragTarget:
        """A drag to exactly ``displacement``, in all three axes."""
        return cls(int(vertex), tuple(map(float, displacement)))


@dataclass(frozen=True)
class ManipulationSettings:
    """What drags are solved with besides their targets: pins, the held selection and its ``a``
    (None: the unselected-to-selected ratio, as in attenuation), slider ranges, locked sliders
    and the regulariser."""

    pins: tuple[int, ...] = ()
    held: Selection = field(default_factory=Selection)
    alpha: float | None = None
    bounds: bool = True
    locked: frozenset[int] = frozenset()
    regularisation: float = REGULARISATION

    def __post_init__(self):
        if self.alpha is not None and not (0.0 <= self.alpha < np.inf):
            raise ValueError(f"a must be finite and >= 0 for a drag, got {self.alpha}")
        if not (0.0 < self.regularisation < np.inf):
            raise ValueError(
                f"the regularisation must be finite and > 0, got {self.regularisation}"
            )


@dataclass(frozen=True)
class ManipulationResult:
    """One move's answer.  Lengths in model units."""

    weights: np.ndarray  # (m,) w0 + x
    change: np.ndarray  # (m,) x
    #: per dragged vertex: how far it stays from where it was asked to go (along its directions),
    #: and where it went ((3,), from where it was when the drag began)
    reach_errors: tuple[float, ...]
    reached: tuple[np.ndarray, ...]
    #: the largest motion of a pinned vertex; of a held vertex (its held axes)
    pin_motion: float
    held_motion: float
    #: the held motion the same drag causes without the hold (when asked for and something is
    #: held): the paper's "selected motion before", ``held_motion`` being "after"
    held_motion_unheld: float | None
    #: Newton steps (0: the unbounded answer was inside the ranges)
    iterations: int
    converged: bool = True

    @property
    def sliders_changed(self) -> int:
        """Sliders moved by more than 0.01."""
        return int((np.abs(self.change) > 0.01).sum())

    def as_dict(self, to_mm) -> dict:
        """The metrics (not the weights) as JSON outputs write them, lengths through ``to_mm``
        (a model's, into millimetres)."""

        def mm(length) -> float:
            return float(to_mm(length))

        unheld = self.held_motion_unheld
        return {
            "reach_errors_mm": [mm(error) for error in self.reach_errors],
            "reached_mm": [[mm(c) for c in moved] for moved in self.reached],
            "pin_motion_mm": mm(self.pin_motion),
            "held_motion_mm": mm(self.held_motion),
            "held_motion_unheld_mm": None if unheld is None else mm(unheld),
            "largest_slider_change": float(np.abs(self.change).max(initial=0.0)),
            "sliders_changed": self.sliders_changed,
            "newton_steps": self.iterations,
        }


class _Rows:
    """The stacked rows of one drag (which vertices, their directions, the pins, the held
    coordinates): all that stays the same while the cursor moves."""

    def __init__(self, model: BlendshapeModel, drags: Sequence[DragTarget], settings, alpha):
        m = model.n_targets
        #: (3, m) rows of each dragged vertex, for where it went
        self.vertex_rows = [model.selected_rows(3 * d.vertex + np.arange(3)) for d in drags]
        self.directions = [np.asarray(d.directions, dtype=np.float64) for d in drags]
        blocks = [e @ rows for e, rows in zip(self.directions, self.vertex_rows, strict=True)]
        drag_part = np.vstack(blocks) if blocks else np.zeros((0, m))
        self.pin_rows = [model.selected_rows(3 * v + np.arange(3)) for v in settings.pins]
        pin_part = np.sqrt(PIN_WEIGHT) * np.vstack(self.pin_rows) if self.pin_rows else None
        held = settings.held
        self.held_rows = model.selected_rows(held.coordinates)  # S, unweighted (metrics)
        self.held_slots = np.unique(held.coordinates // 3, return_inverse=True)[1]
        held_part = None
        if held and alpha > 0.0:
            held_part = np.sqrt(alpha * held.weights)[:, None] * self.held_rows
        parts = [p for p in (drag_part, pin_part, held_part) if p is not None]
        self.A = np.ascontiguousarray(np.vstack(parts))
        self.At = np.ascontiguousarray(self.A.T)  # (m, R): rows gathered per free slider
        self.n_drag_rows = len(drag_part)
        # mu relative to the drag's strongest slider (module text); where the drag's vertices
        # move with no slider, to the other rows, which it then barely affects.
        strongest = float((drag_part**2).sum(axis=0).max(initial=0.0))
        if strongest == 0.0:
            strongest = float((self.A**2).sum(axis=0).max(initial=0.0)) or 1.0
        self.mu = settings.regularisation * strongest
        self.factor = scipy.linalg.cho_factor(self._kernel(self.At), lower=True)

    def _kernel(self, columns: np.ndarray) -> np.ndarray:
        """``mu I + A_F A_F^T`` for the sliders whose columns (rows of ``At``) are given."""
        kernel = columns.T @ columns
        kernel[np.diag_indices_from(kernel)] += self.mu
        return kernel

    def right_hand_side(self, drags: Sequence[DragTarget]) -> np.ndarray:
        b = np.zeros(len(self.A))
        row = 0
        for directions, drag in zip(self.directions, drags, strict=True):
            b[row : row + len(directions)] = directions @ np.asarray(drag.displacement, float)
            row += len(directions)
        return b


class ManipulationSolver:
    """Per mouse move, the slider change that brings dragged vertices to their targets, holding
    pins and (with ``a > 0``) the held selection (module text).  Works from the model's sparse
    rows of ``D`` (its precomputation shared with attenuation), never from anything of size 3n.

    The rows of a drag are kept between calls while its vertices, directions and the settings
    stay the same, and the previous answer warm-starts the next.
    """

    def __init__(self, model: BlendshapeModel, settings: ManipulationSettings | None = None):
        self.model = model
        self.settings = ManipulationSettings()
        self._rows_key: tuple | None = None
        self._rows: _Rows | None = None
        self._dual: np.ndarray | None = None  # the last move's y (warm start)
        self._unheld: ManipulationSolver | None = None
        self.configure(settings or ManipulationSettings())

    def configure(self, settings: ManipulationSettings) -> None:
        """Use ``settings`` from the next solve (cheap when they did not change)."""
        n = self.model.n_vertices
        for vertex in settings.pins:
            if not 0 <= vertex < n:
                raise ValueError(f"pinned vertex {vertex} is out of range (0..{n - 1})")
        settings.held.check(n)
        for index in settings.locked:
            if not 0 <= index < self.model.n_targets:
                raise ValueError(f"locked slider {index} is out of range")
        if settings != self.settings:
            self.settings = settings
            self._rows_key = self._rows = self._dual = self._unheld = None

    @property
    def alpha(self) -> float:
        """The held term's ``a`` (0 when nothing is held)."""
        settings = self.settings
        if not settings.held:
            return 0.0
        if settings.alpha is not None:
            return settings.alpha
        return default_alpha(self.model, settings.held)

    def solve(
        self, w_start, drags: Sequence[DragTarget], *, compare: bool = False
    ) -> ManipulationResult:
        """The weights that bring each drag's vertex ``displacement`` away from where it was at
        ``w_start`` ((m,), the weights when the drag began).  ``compare``: also solve the drag
        without the hold, for ``held_motion_unheld``."""
        model = self.model
        w_start = model.check_weights(w_start, what="the weights a drag starts from")
        rows = self._rows_for(drags)
        b = rows.right_hand_side(drags)
        lower, upper = self._box(w_start)
        x, self._dual, iterations, converged = _solve(rows, b, lower, upper, self._dual)
        unheld = None
        if compare and self.settings.held:
            unheld = self._held_motion(rows, self._unheld_solver().solve(w_start, drags).change)
        return self._result(w_start, x, drags, rows, iterations, converged, unheld)

    def _rows_for(self, drags: Sequence[DragTarget]) -> _Rows:
        key = tuple((d.vertex, d.directions) for d in drags)
        if key != self._rows_key:
            n = self.model.n_vertices
            for drag in drags:
                if not 0 <= drag.vertex < n:
                    raise ValueError(f"dragged vertex {drag.vertex} is out of range (0..{n - 1})")
                directions = np.asarray(drag.directions, dtype=np.float64)
                if (
                    directions.ndim != 2
                    or directions.shape[1] != 3
                    or not 1 <= len(directions) <= 3
                ):
                    raise ValueError("a drag's directions must be one to three 3-vectors")
                if not np.allclose(directions @ directions.T, np.eye(len(directions)), atol=1e-9):
                    raise ValueError("a drag's directions must be orthonormal")
            self._rows = _Rows(self.model, drags, self.settings, self.alpha)
            self._rows_key, self._dual = key, None
        for drag in drags:
            if not np.all(np.isfinite(drag.displacement)) or len(drag.displacement) != 3:
                raise ValueError(f"the drag of vertex {drag.vertex} is not a finite 3-vector")
        return self._rows

    def _box(self, w_start) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on the change: the slider ranges (a start outside its range may stay where it
        is), or only the weight cap without them; locked sliders fixed."""
        if self.settings.bounds:
            low, high = self.model.ranges[:, 0], self.model.ranges[:, 1]
        else:
            low = np.full(self.model.n_targets, -TOL.max_weight)
            high = np.full(self.model.n_targets, TOL.max_weight)
        lower = np.minimum(low - w_start, 0.0)
        upper = np.maximum(high - w_start, 0.0)
        if self.settings.locked:
            locked = list(self.settings.locked)
            lower[locked] = upper[locked] = 0.0
        return lower, upper

    def _unheld_solver(self) -> ManipulationSolver:
        if self._unheld is None:
            self._unheld = ManipulationSolver(self.model, replace(self.settings, held=Selection()))
        return self._unheld

    @staticmethod
    def _held_motion(rows: _Rows, x: np.ndarray) -> float:
        """The largest motion of a held vertex, over its held axes."""
        if not len(rows.held_rows):
            return 0.0
        squared = np.bincount(rows.held_slots, weights=(rows.held_rows @ x) ** 2)
        return float(np.sqrt(squared.max()))

    def _result(self, w_start, x, drags, rows, iterations, converged, unheld):
        errors, reached = [], []
        for drag, vertex_rows, directions in zip(
            drags, rows.vertex_rows, rows.directions, strict=True
        ):
            moved = vertex_rows @ x
            gap = directions @ (moved - np.asarray(drag.displacement, dtype=np.float64))
            errors.append(float(np.linalg.norm(gap)))
            reached.append(moved)
        pins = [float(np.linalg.norm(pin @ x)) for pin in rows.pin_rows]
        weights = w_start + x
        if self.settings.bounds:  # w_start + (high - w_start) may round past high
            ranges = self.model.ranges
            weights = np.clip(
                weights, np.minimum(ranges[:, 0], w_start), np.maximum(ranges[:, 1], w_start)
            )
        return ManipulationResult(
            weights=weights,
            change=x,
            reach_errors=tuple(errors),
            reached=tuple(reached),
            pin_motion=max(pins, default=0.0),
            held_motion=self._held_motion(rows, x),
            held_motion_unheld=unheld,
            iterations=iterations,
            converged=converged,
        )


def _solve(rows: _Rows, b: np.ndarray, lower, upper, warm: np.ndarray | None):
    """``min |A x - b|^2 + mu |x|^2`` over ``lower <= x <= upper`` (``lower <= 0 <= upper``)
    through its dual (module text).  Returns ``(x, y, steps, converged)``."""
    At, mu = rows.At, rows.mu
    y = scipy.linalg.cho_solve(rows.factor, mu * b)  # the unbounded answer's dual
    v = At @ y / mu
    if np.all(v >= lower) and np.all(v <= upper):
        return v, y, 0, True
    if warm is not None:  # the previous move's, when it is better than the unbounded one
        y = max((y, warm), key=lambda candidate: _dual_value(rows, b, candidate, lower, upper))
    value = _dual_value(rows, b, y, lower, upper)
    for step in range(1, MAX_STEPS + 1):
        v = At @ y / mu
        x = np.clip(v, lower, upper)
        at_lower, at_upper = v <= lower, v >= upper
        free = ~(at_lower | at_upper)
        # The maximiser of the dual's quadratic piece for this set of bounded sliders:
        # (mu I + A_F A_F^T) y = mu (b - A_B x_B).
        bounded = np.flatnonzero(~free)
        rhs = mu * (b - At[bounded].T @ x[bounded])
        target = scipy.linalg.solve(rows._kernel(At[free]), rhs, assume_a="pos")
        v_target = At @ target / mu
        if np.array_equal(v_target <= lower, at_lower) and np.array_equal(
            v_target >= upper, at_upper
        ):
            return np.clip(v_target, lower, upper), target, step, True
        # A different piece: a damped step (the dual rises strictly; Armijo's rule).
        direction = target - y
        slope = float((b - y - rows.A @ x) @ direction)
        if slope <= 1e-15 * max(1.0, abs(value)):
            return x, y, step, True  # no ascent left (at the optimum, to rounding)
        t = 1.0
        while True:
            candidate = y + t * direction
            candidate_value = _dual_value(rows, b, candidate, lower, upper)
            if candidate_value >= value + 1e-4 * t * slope or t < 1e-12:
                break
            t *= 0.5
        y, value = candidate, candidate_value
    return np.clip(At @ y / mu, lower, upper), y, MAX_STEPS, False


def _dual_value(rows: _Rows, b, y, lower, upper) -> float:
    """The dual function: ``b.y - |y|^2/2 + min over the box of (mu |x|^2/2 - y.A x)``."""
    mu = rows.mu
    v = rows.At @ y / mu
    x = np.clip(v, lower, upper)
    return float(b @ y - 0.5 * (y @ y) + mu * (0.5 * (x @ x) - v @ x))
