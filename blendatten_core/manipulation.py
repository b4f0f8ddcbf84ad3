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
  the held coordinates move as little as possible (``a`` beyond :data:`ALPHA_LIMIT`, infinity
  included, holds as that one does);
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

The drag prior
--------------
Three rows of a dragged vertex leave most of the sliders' space free, and the regulariser
chooses within it.  Lewis and Anjyo's ``mu |x|^2`` prices every slider alike, so a mouth corner
dragged up takes a little of every target that moves the corner at all: the jaw, both mouth
shifts, the funnel.  The default prior prices each slider's change by who owns the dragged
region, ``mu sum_j c_j x_j^2``:

* ``c_j = (max_k l_k / l_j)^(2 locality)`` with the slider's locality ``l_j = near / (near +
  far)``: ``near`` its largest motion of a dragged vertex, ``far`` its largest motion farther
  than 2 cm from all of them (:func:`slider_locality`).  The smile, dragged at its corner, is
  near 1; a mouth shift, which moves the other corner as far, 1/2; the jaw, which moves the
  chin more than the lips, less.  A slider that does not move the region costs at most
  ``1 / LOCALITY_FLOOR^2`` times the owner: holds and pins may still need it.
* sliders already in use (away from 0 when the drag began) cost :data:`USED_COST` of the others:
  an animator refining a pose expects its sliders to move before new ones join.

The exponent and the discount were chosen by ``benchmarks/drag_priors.py`` (docs/performance.md):
on the embedded face and two synthetic rigs the median share of the change carried by targets
whose largest motion lies within 2 cm of the drag rises from 0.75-0.85 to 0.94-0.97, for a
median 0.02 mm of reach; a larger exponent gains little more and loses more reach.
``locality = 0`` and ``used_cost = 1`` (the ``plain`` prior) give Lewis and Anjyo's term.

By default ``w0 + x`` stays in each slider's range (the same policy as attenuation), and locked
sliders do not move.  A motion the rig cannot make gives the nearest pose it can reach, never an
explosion of weights: the ranges bound ``x``, and without them the regulariser does
(``|x_j| <= |t| / (2 sqrt(mu))``).

Cost
----
The rows form a matrix ``A`` of ``R`` rows (two or three per dragged vertex, three per pin, one
per held coordinate), ``R`` a few dozen where ``D`` has ``3n`` rows.  A hold of more coordinates
than there are sliders is not stacked: it enters as ``a Q`` with ``Q = S^T L S`` (m x m, made once
per selection, as attenuation makes it), and the drag is solved in the sliders instead,
``(A^T A + a Q + mu I) x = A^T b`` (the same answer), factorised once per drag, its faces by
:func:`~blendatten_core.boxqp.solve_box_qp` on kept factorisations: a move then costs O(m^2),
whatever the hold's size.  What follows describes the rows' form.  Without bounds,
``x = A^T (A A^T + mu I)^-1 b``: the ``R x R`` factorisation is made once per drag (the rows do
not change while the cursor moves, only ``b``), so a move costs two triangular solves and
``A^T y``, O(R m).  Within the ranges the same identity solves the problem on a face (the
sliders ``B`` at their bounds, the others ``F`` free):
``x_F = A_F^T (mu I + A_F A_F^T)^-1 (b - A_B x_B)``, one ``R x R`` solve, O(R^2 m).  A
primal-dual active-set method moves every slider that leaves its range or pulls away from its
bound at once; started from the previous move's sets it takes one or two face solves per move.
Where it does not settle within a few steps (rows of very different weights: a large ``a``, pins),
the monotone primal active-set method finishes from the previous move's answer.  Either ends
where the optimality conditions hold, to rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from .boxqp import Box, QuadraticFaces, solve_box_qp
from .metrics import LOCAL_RADIUS_MM, SLIDER_CHANGE, within_radius
from .model import BlendshapeModel
from .selection import Selection
from .solver import default_alpha, search_alpha, selected_gram
from .tolerances import TOL

#: Pins hold with this many times the weight of a dragged coordinate.
PIN_WEIGHT = 1e4
#: A larger ``a`` (infinity included) holds the selection as this one does: the held rows would
#: outweigh the regulariser by more than the factorisations can resolve, and the held motion is
#: already about 1/ALPHA_LIMIT of the unheld one.
ALPHA_LIMIT = 1e8
#: A smaller ``a`` holds nothing a float64 solve can see (the held rows would weigh 1e-9 of the
#: regulariser's): the term is left out, as for ``a = 0``.
ALPHA_FLOOR = 1e-12
#: The regulariser's strength relative to the drag's strongest slider (see the module text).
REGULARISATION = 1e-3
#: The drag prior (module text): a slider costs ``(best locality / its locality)^(2 LOCALITY)``
#: times ``mu``, a locality being the share of its motion at the dragged vertices against its
#: largest motion farther than LOCAL_RADIUS_MM from them; localities below LOCALITY_FLOOR
#: count as it (a slider that does not move the dragged region costs at most 1/FLOOR^2 more).
LOCALITY = 1.0
LOCALITY_FLOOR = 0.05
#: Sliders already in use (away from 0 when the drag began) cost this share of the others.
USED_COST = 0.5
#: ``--prior`` names: (locality, used cost).
PRIORS = {"local": (LOCALITY, USED_COST), "plain": (0.0, 1.0)}
#: Primal-dual active-set steps before the monotone method takes over.
PRIMAL_DUAL_STEPS = 6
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
    #: prefer changing few sliders: an L1 term ``lam |x|_1``, ``lam`` this fraction of the
    #: drag's steepest slope at ``x = 0`` (``max |A^T b|``), as attenuation's ``sparse``
    sparse: float = 0.0
    #: the drag prior (module text): the locality exponent (0: every slider costs the same, as
    #: in Lewis and Anjyo) and the cost of a slider in use relative to one at rest (1: the same)
    locality: float = LOCALITY
    used_cost: float = USED_COST

    def __post_init__(self):
        if self.alpha is not None and not self.alpha >= 0.0:  # also NaN
            raise ValueError(f"a must be >= 0, got {self.alpha}")
        if not 0.0 <= self.sparse < np.inf:
            raise ValueError(f"the few-sliders strength must be finite and >= 0, got {self.sparse}")
        if not 0.0 <= self.locality < np.inf:
            raise ValueError(f"the locality exponent must be finite and >= 0, got {self.locality}")
        if not 0.0 < self.used_cost <= 1.0:
            raise ValueError(f"the cost of a slider in use must be in (0, 1], got {self.used_cost}")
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
    #: the largest motion of a pinned vertex
    pin_motion: float
    #: face solves (0: the answer without bounds was inside the ranges)
    iterations: int
    converged: bool = True
    #: the hold, and the change of the same drag without it (when asked for): what the held
    #: motions are measured from, when first read (O(k m): the solve itself never pays it)
    held: _HeldTerm | None = field(default=None, repr=False, compare=False)
    change_unheld: np.ndarray | None = field(default=None, repr=False, compare=False)

    @cached_property
    def held_motion(self) -> float:
        """The largest motion of a held vertex (along its held axes)."""
        return 0.0 if self.held is None else self.held.largest_motion(self.change)

    @cached_property
    def held_motion_unheld(self) -> float | None:
        """The held motion the same drag causes without the hold (when asked for and something
        is held): the paper's "selected motion before", ``held_motion`` being "after"."""
        if self.held is None or self.change_unheld is None:
            return None
        return self.held.largest_motion(self.change_unheld)

    @property
    def sliders_changed(self) -> int:
        """Sliders moved by more than :data:`~blendatten_core.metrics.SLIDER_CHANGE`."""
        return int((np.abs(self.change) > SLIDER_CHANGE).sum())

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
            "face_solves": self.iterations,
            "converged": self.converged,
        }


class _HeldTerm:
    """A held selection as the drag's problem uses it, made once per selection (whatever the
    drag, ``a`` or pins): its rows ``S`` of ``D`` and ``Q = S^T L S``, each when first needed."""

    def __init__(self, model: BlendshapeModel, selection: Selection):
        self.model, self.selection = model, selection
        #: how many coordinates are held
        self.count = len(selection.coordinates)

    @cached_property
    def rows(self) -> np.ndarray:
        """(k, m) ``S``, unweighted."""
        return self.model.selected_rows(self.selection.coordinates)

    @cached_property
    def slots(self) -> np.ndarray:
        """(k,) each held coordinate's vertex, numbered among the held vertices."""
        return np.unique(self.selection.coordinates // 3, return_inverse=True)[1]

    @cached_property
    def gram(self) -> np.ndarray:
        """(m, m) ``Q = S^T L S``, from the sparse rows."""
        return selected_gram(self.model, self.selection).toarray()

    def largest_motion(self, x: np.ndarray) -> float:
        """The largest motion of a held vertex over its held axes, for the slider change ``x``."""
        if not self.count:
            return 0.0
        squared = np.bincount(self.slots, weights=(self.rows @ x) ** 2)
        return float(np.sqrt(squared.max()))


class _Rows:
    """The rows of one drag (which vertices, their directions, the pins) and the hold: all that
    stays the same while the cursor moves, factorised once.

    A hold of few coordinates joins the rows (the ``R x R`` form of the module text).  A hold of
    more coordinates than there are sliders enters as ``a Q`` (m x m, made once per selection),
    and the drag is solved in the sliders: ``(A^T A + a Q + mu I) x = A^T b``, the same answer,
    at a cost that does not grow with the hold."""

    def __init__(self, model: BlendshapeModel, drags: Sequence[DragTarget], settings, alpha,
                 held: _HeldTerm | None, costs: np.ndarray | None):  # fmt: skip
        m = model.n_targets
        #: (3, m) rows of each dragged vertex, for where it went
        self.vertex_rows = [model.selected_rows(3 * d.vertex + np.arange(3)) for d in drags]
        self.directions = [np.asarray(d.directions, dtype=np.float64) for d in drags]
        blocks = [e @ rows for e, rows in zip(self.directions, self.vertex_rows, strict=True)]
        drag_part = np.vstack(blocks) if blocks else np.zeros((0, m))
        self.pin_rows = [model.selected_rows(3 * v + np.arange(3)) for v in settings.pins]
        pin_part = np.sqrt(PIN_WEIGHT) * np.vstack(self.pin_rows) if self.pin_rows else None
        holding = held is not None and alpha >= ALPHA_FLOOR
        weight = min(alpha, ALPHA_LIMIT)
        parts = [p for p in (drag_part, pin_part) if p is not None]
        #: the slider form (module text): the hold has more coordinates than there are sliders,
        #: or few sliders are preferred (an L1 term, which the box QP of the sliders takes)
        self.in_sliders = (holding and held.count + sum(map(len, parts)) > m) or (
            settings.sparse > 0.0
        )
        if holding and not self.in_sliders:
            parts.append(np.sqrt(weight * held.selection.weights)[:, None] * held.rows)
        self.A = np.ascontiguousarray(np.vstack(parts))
        self.At = np.ascontiguousarray(self.A.T)  # (m, R): rows gathered per free slider
        self.n_drag_rows = len(drag_part)
        # mu relative to the drag's strongest slider (module text); where the drag's vertices
        # move with no slider, to the other rows, which it then barely affects.
        strongest = float((drag_part**2).sum(axis=0).max(initial=0.0))
        if strongest == 0.0:
            columns = (self.A**2).sum(axis=0)  # |A e_j|^2, the held rows' through Q's diagonal
            if holding and self.in_sliders:
                columns = columns + weight * np.diag(held.gram)
            strongest = float(columns.max(initial=0.0)) or 1.0
        self.mu = settings.regularisation * strongest
        #: the rows' form solves for ``y = x / scale``, each column of ``A`` times its slider's
        #: scale ``1 / sqrt(cost)``, so that ``mu |y|^2`` is the prior's ``mu sum cost x^2``
        self.scale = None
        if costs is not None and not self.in_sliders:
            self.scale = 1.0 / np.sqrt(costs)
            self.A = np.ascontiguousarray(self.A * self.scale)
            self.At = np.ascontiguousarray(self.A.T)
        if self.in_sliders:
            H = self.At @ self.A
            if holding:
                H += weight * held.gram
            H.flat[:: m + 1] += self.mu if costs is None else self.mu * costs
            self.H = H
            self.factor = scipy.linalg.cho_factor(H, lower=True)
            self.faces = QuadraticFaces(H)
        else:
            self.factor = scipy.linalg.cho_factor(self._kernel(self.At), lower=True)

    def minimise(self, b: np.ndarray, lower, upper, warm, sparse: float):
        """The move's answer within the box: ``(x, state for the next move, face solves,
        converged)``, in the sliders whatever the form."""
        if self.in_sliders:
            return _solve_in_sliders(self, b, lower, upper, warm, sparse)
        if self.scale is None:
            return _solve(self, b, lower, upper, warm)
        y, warm, iterations, converged = _solve(
            self, b, lower / self.scale, upper / self.scale, warm
        )
        return y * self.scale, warm, iterations, converged

    def unbounded(self, b: np.ndarray) -> np.ndarray:
        """The answer without bounds, ``A^T (mu I + A A^T)^-1 b = (A^T A + a Q + mu I)^-1 A^T b``,
        with a step of iterative refinement: the system's condition number reaches 1e10 with
        pins and a large ``a``, and one more solve against the residual recovers the digits the
        factorisation lost."""
        if self.in_sliders:
            rhs = self.At @ b
            x = self._cho_solve(rhs)
            return x + self._cho_solve(rhs - self.H @ x)
        return self.At @ self.solve(b)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``(mu I + A A^T)^-1 b`` (the rows' form), refined as :meth:`unbounded`."""
        z = self._cho_solve(b)
        residual = b - self.mu * z - self.A @ (self.At @ z)
        return z + self._cho_solve(residual)

    def _cho_solve(self, b: np.ndarray) -> np.ndarray:
        # LAPACK's triangular solves without scipy's checks, which cost more at these sizes.
        x, info = lapack.dpotrs(self.factor[0], b, lower=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"the drag's system cannot be solved (info {info})")
        return x

    def cost(self, x: np.ndarray, b: np.ndarray) -> float:
        """The objective ``|A x - b|^2 + mu |x|^2`` (the rows' form)."""
        return float(np.sum((self.A @ x - b) ** 2) + self.mu * (x @ x))

    def _kernel(self, columns: np.ndarray) -> np.ndarray:
        """``mu I + A_F A_F^T`` for the sliders whose columns (rows of ``At``) are given."""
        kernel = columns.T @ columns
        kernel.flat[:: len(kernel) + 1] += self.mu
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
        self._warm: tuple | None = None  # the last move's answer and active set
        self._unheld: ManipulationSolver | None = None
        self._held: _HeldTerm | None = None  # the hold's rows and Q, kept while it is the same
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
            if self._held is not None and not _same_selection(settings.held, self._held.selection):
                self._held = None
            self.settings = settings
            self._rows_key = self._rows = self._warm = self._unheld = None

    @property
    def alpha(self) -> float:
        """The held term's ``a`` (0 when nothing is held)."""
        settings = self.settings
        if not settings.held:
            return 0.0
        if settings.alpha is not None:
            return settings.alpha
        return default_alpha(self.model, settings.held)

    def preparation_work(self, w_start, drags: Sequence[DragTarget]) -> float:
        """Roughly how many floating-point operations the next solve of ``drags`` does before
        its move (0 when they are ready): a new hold's ``Q``, the rig's per-vertex motions, the
        drag prior's localities, the drag's rows and their factorisation.  A window moves work
        above a frame's to :meth:`prepare` in a worker."""
        w_start = np.asarray(w_start, dtype=np.float64)
        key = (tuple((d.vertex, d.directions) for d in drags), _in_use(w_start).tobytes())
        if key == self._rows_key:
            return 0.0
        model, settings = self.model, self.settings
        m = model.n_targets
        rows = 3 * (len(drags) + len(settings.pins))
        work = float(rows * rows * m + m)
        if settings.locality > 0.0 or settings.used_cost != 1.0:
            motion_ready = "vertex_motion" in model.__dict__
            work += (1.0 if motion_ready else 4.0) * model.deltas.nnz
        held = settings.held
        if held and self.alpha >= ALPHA_FLOOR:
            k = len(held.coordinates)
            if k + rows > m or settings.sparse > 0.0:  # the slider form (module text)
                gram_ready = self._held is not None and "gram" in self._held.__dict__
                work += m**3 / 3.0 + rows * m * m + (0.0 if gram_ready else float(k) * m * m)
            else:
                work += float(rows + k) ** 2 * m + float(rows + k) ** 3 / 3.0
        elif settings.sparse > 0.0:
            work += m**3 / 3.0 + rows * m * m
        return work

    def prepare(self, w_start, drags: Sequence[DragTarget]) -> None:
        """Do the work of :meth:`preparation_work` now, so that the next :meth:`solve` of these
        drags from ``w_start`` costs a move's.  A worker thread may call it: nothing else may
        use the solver until it returns."""
        w_start = self.model.check_weights(w_start, what="the weights a drag starts from")
        self._rows_for(drags, w_start)

    def alpha_removing(self, w_start, drags: Sequence[DragTarget], fraction: float) -> float:
        """The ``a`` whose hold removes ``fraction`` (0..1) of the held motion this drag causes
        without it (:attr:`ManipulationResult.held_motion_unheld`), by
        :func:`~blendatten_core.solver.search_alpha`: one solve in the sliders per step, the
        hold's ``Q`` made once.  The solver is left configured with it (unchanged when the drag
        moves no held point)."""
        if not self.settings.held:
            raise ValueError("a share of the held motion needs a held selection")
        held = self._held_term()
        unheld = held.largest_motion(self._unheld_solver().solve(w_start, drags).change)
        if unheld == 0.0:
            return self.alpha

        def removed(alpha: float) -> float:
            self.configure(replace(self.settings, alpha=alpha))
            return 1.0 - held.largest_motion(self.solve(w_start, drags).change) / unheld

        alpha = search_alpha(removed, default_alpha(self.model, self.settings.held), fraction)
        self.configure(replace(self.settings, alpha=alpha))
        return alpha

    def solve(
        self, w_start, drags: Sequence[DragTarget], *, compare: bool = False
    ) -> ManipulationResult:
        """The weights that bring each drag's vertex ``displacement`` away from where it was at
        ``w_start`` ((m,), the weights when the drag began).  ``compare``: also solve the drag
        without the hold, for ``held_motion_unheld``."""
        model = self.model
        w_start = model.check_weights(w_start, what="the weights a drag starts from")
        rows = self._rows_for(drags, w_start)
        b = rows.right_hand_side(drags)
        lower, upper = self._box(w_start)
        x, self._warm, iterations, converged = rows.minimise(
            b, lower, upper, self._warm, self.settings.sparse
        )
        unheld = None
        if compare and self.settings.held:
            unheld = self._unheld_solver().solve(w_start, drags).change
        return self._result(w_start, x, drags, rows, iterations, converged, unheld)

    def _held_term(self) -> _HeldTerm | None:
        if not self.settings.held:
            return None
        if self._held is None:
            self._held = _HeldTerm(self.model, self.settings.held)
        return self._held

    def _rows_for(self, drags: Sequence[DragTarget], w_start: np.ndarray) -> _Rows:
        key = (tuple((d.vertex, d.directions) for d in drags), _in_use(w_start).tobytes())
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
            costs = drag_costs(self.model, [d.vertex for d in drags], w_start, self.settings)
            self._rows = _Rows(
                self.model, drags, self.settings, self.alpha, self._held_term(), costs
            )
            self._rows_key, self._warm = key, None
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
            iterations=iterations,
            converged=converged,
            held=self._held_term(),
            change_unheld=unheld,
        )


def drag_costs(model: BlendshapeModel, vertices: Sequence[int], w_start: np.ndarray,
               settings: ManipulationSettings) -> np.ndarray | None:  # fmt: skip
    """(m,) what a change of each slider costs in the drag's regulariser (module text), the
    cheapest 1 before sliders in use are discounted; None where the prior is plain."""
    m = model.n_targets
    costs = np.ones(m)
    if settings.locality > 0.0 and len(vertices):
        locality = slider_locality(model, vertices)
        costs = (locality.max() / locality) ** (2.0 * settings.locality)
    if settings.used_cost != 1.0:
        costs[_in_use(w_start)] *= settings.used_cost
    return None if np.all(costs == 1.0) else costs


def slider_locality(model: BlendshapeModel, vertices: Sequence[int]) -> np.ndarray:
    """(m,) each slider's locality to the dragged ``vertices``: its largest motion of one of
    them over that plus its largest motion farther than
    :data:`~blendatten_core.metrics.LOCAL_RADIUS_MM` from all of them, at least
    :data:`LOCALITY_FLOOR`.  1 for a target that moves only the dragged region, 1/2 for one
    that moves a far point as much (a mouth shift, dragged at a corner), less for one that
    moves the region a little and another far (a jaw, dragged at the lips)."""
    motion = model.vertex_motion
    vertices = np.asarray(vertices, dtype=np.int64)
    near = motion[vertices].toarray().max(axis=0)
    beyond = ~within_radius(model, vertices, LOCAL_RADIUS_MM)
    values = np.where(beyond[motion.indices], motion.data, 0.0)
    far = np.zeros(model.n_targets)
    filled = np.diff(motion.indptr) > 0
    if values.size:
        far[filled] = np.maximum.reduceat(values, motion.indptr[:-1][filled])
    total = near + far
    with np.errstate(invalid="ignore", divide="ignore"):
        locality = np.where(total > 0.0, near / total, 0.0)
    return np.maximum(locality, LOCALITY_FLOOR)


def _in_use(w_start: np.ndarray) -> np.ndarray:
    """(m,) bool: the sliders away from 0 when the drag began."""
    return np.abs(w_start) > SLIDER_CHANGE


def mirrored_drags(model: BlendshapeModel, drags: Sequence[DragTarget]):
    """``drags`` and, for each, its vertex's mirror image (:meth:`BlendshapeModel.mirror_map`)
    dragged by the mirrored displacement along the mirrored directions: a symmetric pull, as
    X-mirror editing does.  A vertex on the plane, or one whose image is dragged already, adds
    nothing.  Returns the drags and the dragged vertices that have no mirror image."""
    mirror = model.mirror_map()
    dragged = {drag.vertex for drag in drags}
    out, unmatched = list(drags), []
    for drag in drags:
        image = int(mirror[drag.vertex])
        if image < 0:
            unmatched.append(drag.vertex)
            continue
        if image in dragged:
            continue
        dragged.add(image)
        displacement = model.mirrored_vectors(np.asarray(drag.displacement, dtype=np.float64))
        directions = model.mirrored_vectors(np.asarray(drag.directions, dtype=np.float64))
        out.append(DragTarget(image, tuple(map(float, displacement)),
                              tuple(tuple(map(float, row)) for row in directions)))  # fmt: skip
    return out, unmatched


def _same_selection(a: Selection, b: Selection) -> bool:
    return a is b or (
        np.array_equal(a.coordinates, b.coordinates) and np.array_equal(a.weights, b.weights)
    )


#: A slider's place in the active-set methods: held at its lower bound, free, at its upper.
LOWER, FREE, UPPER = -1, 0, 1


def _solve_in_sliders(rows: _Rows, b: np.ndarray, lower, upper, warm, sparse: float):
    """:func:`_solve` in the slider form (a large hold, few sliders):
    ``min 1/2 x^T H x - (A^T b)^T x + lam |x|_1`` over the box, ``lam = sparse max |A^T b|``
    over the sliders that may move, by :func:`~blendatten_core.boxqp.solve_box_qp` on the drag's
    kept factorisations, warm-started from the previous move's state."""
    if sparse == 0.0:
        x = rows.unbounded(b)
        if np.all(x >= lower) and np.all(x <= upper):
            return x, warm, 0, True
    slopes = rows.At @ b
    lam = sparse * float(np.abs(slopes[lower < upper]).max(initial=0.0))
    result = solve_box_qp(
        rows.faces, -slopes, Box(lower, upper, lam), state=None if warm is None else warm[1]
    )
    x = np.clip(result.x, lower, upper)
    return x, (x, result.state), max(result.iterations, 1), True


def _solve(rows: _Rows, b: np.ndarray, lower, upper, warm):
    """``min |A x - b|^2 + mu |x|^2`` over ``lower <= x <= upper`` (``lower <= 0 <= upper``),
    warm-started from the previous move's answer and active set ``warm`` (None: none yet).
    Returns ``(x, (x, state) for the next move, face solves, converged)``."""
    x = rows.unbounded(b)
    if np.all(x >= lower) and np.all(x <= upper):
        return x, warm, 0, True
    fixed = lower == upper
    if warm is None:  # where the answer without bounds leaves the box
        start = np.zeros_like(x)
        state = np.where(x < lower, LOWER, np.where(x > upper, UPPER, FREE)).astype(np.int8)
    else:
        start, state = warm[0], warm[1].copy()
    state[fixed] = LOWER
    tolerance = _tolerance(rows, b)
    seen: set[bytes] = set()
    solves = 0
    # Primal-dual active sets: every violated bound and wrong-signed multiplier changes at
    # once; from the last move's sets one or two face solves usually end it.
    for _ in range(PRIMAL_DUAL_STEPS):
        x, gradient = _face(rows, b, state, lower, upper)
        solves += 1
        free = state == FREE
        below, above = free & (x < lower), free & (x > upper)
        release = _wrong_sign(state, gradient, fixed, tolerance)
        if not (below.any() or above.any() or release.any()):
            x = np.clip(x, lower, upper)
            return x, (x, state), solves, True
        seen.add(state.tobytes())
        state = state.copy()
        state[below], state[above], state[release] = LOWER, UPPER, FREE
        if state.tobytes() in seen:
            break
    # Rows of very different weights (a large a, pins) can keep it from settling: the
    # monotone method ends it, from the better of two feasible points (the last move's answer,
    # this one's last iterate clipped to the box).
    start = min((start, np.clip(x, lower, upper)), key=lambda point: rows.cost(point, b))
    return _primal_active_set(rows, b, lower, upper, start, solves)


def _face(rows: _Rows, b, state, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """The minimiser with the bounded sliders at their bounds, and the objective's gradient
    there: ``x_F = A_F^T z`` with ``(mu I + A_F A_F^T) z = b - A_B x_B``, gradient
    ``mu (x - A^T z)`` (zero on the free sliders)."""
    At, mu = rows.At, rows.mu
    free = state == FREE
    x = np.where(state == LOWER, lower, np.where(state == UPPER, upper, 0.0))
    bounded = np.flatnonzero(~free & (x != 0.0))
    rhs = b - At[bounded].T @ x[bounded]
    columns = At[free]
    # The kernel is positive definite (mu > 0): LAPACK's Cholesky solve, without the checks of
    # scipy.linalg.solve, which cost more than the solve at these sizes.
    _, z, info = lapack.dposv(rows._kernel(columns), rhs, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"the drag's face system does not factorise (info {info})")
    x[free] = columns @ z
    gradient = mu * (x - At @ z)
    gradient[free] = 0.0
    return x, gradient


def _wrong_sign(state, gradient, fixed, tolerance) -> np.ndarray:
    """Bounded sliders that would lower the objective by moving into their range."""
    wrong = ((state == LOWER) & (gradient < -tolerance)) | (
        (state == UPPER) & (gradient > tolerance)
    )
    return wrong & ~fixed


def _tolerance(rows: _Rows, b) -> float:
    """Multipliers below this are zero: rounding, relative to the gradient's own scale."""
    scale = float(np.abs(rows.At @ b).max(initial=0.0)) + rows.mu
    return 1e-12 * scale


def _primal_active_set(rows: _Rows, b, lower, upper, x, solves: int):
    """The monotone primal active-set method from the feasible ``x``: each face solve holds the
    first bound in the way, or frees the sliders whose multipliers have the wrong sign; the
    objective falls at each step.  Returns as :func:`_solve`."""
    fixed = lower == upper
    state = np.where(x <= lower, LOWER, np.where(x >= upper, UPPER, FREE)).astype(np.int8)
    state[fixed] = LOWER
    tolerance = _tolerance(rows, b)
    for _ in range(10 * len(x) + 50):
        target, gradient = _face(rows, b, state, lower, upper)
        solves += 1
        free = state == FREE
        step = np.where(free, target - x, 0.0)
        with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
            room = np.where(
                step > 0, (upper - x) / step, np.where(step < 0, (lower - x) / step, np.inf)
            )
        blocking = int(np.argmin(room))
        if room[blocking] < 1.0:  # a bound blocks the way to the face's minimiser: hold it
            x = np.clip(x + max(float(room[blocking]), 0.0) * step, lower, upper)
            state[blocking] = UPPER if step[blocking] > 0 else LOWER
            x[blocking] = upper[blocking] if step[blocking] > 0 else lower[blocking]
            continue
        x = np.clip(target, lower, upper)
        wrong = _wrong_sign(state, gradient, fixed, tolerance)
        if not wrong.any():
            return x, (x, state), solves, True
        # Release them all: the next face's minimiser is lower still, and the ratio test
        # keeps every step inside the box, so the objective still falls at each step.
        state[wrong] = FREE
    return x, (x, state), solves, False
