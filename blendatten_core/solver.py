"""Selected motion attenuation (Lewis, Mooser, Deng, Neumann, I3D 2005), exact and fast.

Interface
---------
:class:`SolverSettings` is the whole configuration (selection, ``a``, which sliders may be
corrected, slider ranges, few sliders), one frozen value checked as a whole.
:meth:`AttenuationSolver.configure` applies one (or changes to the current one) in one step and
rebuilds only what changed, so no option depends on the order the others were set in.
:meth:`AttenuationSolver.solve` returns a :class:`SolveResult`: the applied ``weights``, a
:class:`SolveStatus` (``SOLVED``, or why the sliders pass through unchanged, with a ``message``
for display) and the :class:`SolveMetrics`, computed on first access; ``solve_many`` returns a
:class:`CurveResult` (weights and status).

General remarks
---------------
The animator's slider move since attenuation was engaged is ``dw1 = w_slider - w_ref``.  The
applied move ``dw2`` minimises (docs/method.md: the incremental form, soft selections)::

    a * dw2^T Q dw2  +  (dw2 - dw1)^T P (dw2 - dw1),     Q = S^T L S,  P = G - Q,  G = D^T D

``S`` holds the rows of ``D`` of the selected coordinates and ``L`` their weights (all 1 for a hard
selection, when ``P = Sbar^T Sbar`` as in the paper; a coordinate of weight ``l`` counts ``l`` in
the selected term and ``1 - l`` in the unselected one).  The applied weights are ``w_ref + dw2``.

The paper's formula ``dw2 = (P + a Q)^-1 P dw1`` touches all 3n rows; this module never does per
frame.  With ``G = V diag(lam) V^T`` (once per model) and the whitening ``B = V lam^-1/2`` (so that
``D B`` has orthonormal columns ``U``), the selection only sees ``R = L^1/2 S B``, and with the
eigen-pairs ``(mu_j, w_j)`` of ``R^T R`` (each ``mu_j`` in [0, 1]: the share of mode ``j``'s
motion that falls on the selection) the minimiser is::

    dw2 = dw1 - sum_j  f_a(mu_j) * (B w_j) * (t_j . dw1),      f_a(mu) = a mu / (1 + (a - 1) mu)

where ``t_j . dw1`` is mode ``j``'s coefficient of the requested motion.  ``f_a`` runs from 0 at
``a = 0`` (no attenuation, ``w = w_slider``) to 1 at ``a = inf`` (the selection does not move);
it is evaluated as ``mu / (mu + (1 - mu) / a)``, exact at both ends.  Only modes with ``mu > 0``
exist, so there are at most ``min(k, rank)`` of them; they come from the ``k x k`` matrix
``R R^T`` when the selection is small and from the ``r x r`` matrix ``R^T R`` otherwise.

Costs: ``G`` and its eigendecomposition once per model (O(nnz * m) + O(m^3)); a selection change
O(k m r) plus an eigendecomposition of the smaller of k x k and r x r; an ``a`` change O(p); a
frame O(p m) with ``p <= min(k, m)`` modes.  Where ``D`` has dependent columns the minimiser is not
unique; this one changes the sliders least (its correction lies in the row space of ``D``).

Restricting which sliders may be corrected (``free``) solves the same problem over a subset of
columns: the same construction on ``G[F, F]``, while the requested motion still includes the locked
sliders.

Slider ranges and few sliders
-----------------------------
In terms of the correction ``c = dw2 - dw1`` the objective is, halved and up to a constant::

    1/2 c^T H c + g^T c,        H = P + a Q = G + (a - 1) Q,        g = a Q dw1

so the formula above is ``c* = -H^+ g`` and the objective is ``1/2 (c - c*)^T H (c - c*)``: the
answer within the slider ranges (``bounds``) is the ``H``-metric projection of ``c*`` onto the box
``lo - w_slider <= c <= hi - w_slider`` (``c = 0`` on locked sliders: a box of width 0, so locks
need no factorisation of their own).  Preferring few sliders (``sparse = s``) adds
``lam * sum_i |c_i|`` with ``lam = s * max_i |g_i|`` over the correctable sliders:

* ``g`` is the gradient at ``c = 0``: ``g_i`` is how fast correcting slider ``i`` would start
  removing selected motion.  ``lam`` relative to its largest entry scales exactly as the rest of
  the objective does: other units multiply ``H``, ``g`` and ``lam`` by one factor, a move ``t``
  times as large multiplies ``g`` and ``lam`` by ``t`` and (while no range binds) the answer by
  ``t``.  So ``s`` is a fraction: at the optimum a slider sits at no correction unless correcting
  it pays at least ``lam``, and ``s >= 1`` leaves every slider as it is.
* The objective stays convex, so the answer is a continuous function of the slider values: it
  does not jitter while dragging, where a greedy choice of sliders would switch between frames.
  Its free set is small, which makes its factorisations cheap.

Per frame: ``g`` from ``Q`` kept sparse (formed once per selection from the selection's rows of
``D``), then ``c*`` from the modes in O(p m): where it lies in the box (and ``s = 0``) it is the
answer, the paper's formula bit for bit.  Otherwise the QP of :mod:`blendatten_core.boxqp` on
``H`` (``G`` plus the sparse ``Q``, O(m^2) once per selection and ``a``), warm-started from the
previous frame's active set.  During a drag that set rarely changes (while no bound of non-zero
value binds, the answer is proportional to the move), so a frame is one solve on the face with its
cached factorisation, O(|F| m), and a check of the optimality conditions; a change of a few
variables costs a Schur complement update, a change of many a new factorisation of the free block.
After a selection change the first guess of the active set is where ``c*`` leaves the box.
``solve_many`` carries the active set from frame to frame the same way.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .boxqp import Box, QuadraticFaces, solve_box_qp
from .lines import LinearSteps
from .metrics import largest_held_motion, largest_vertex_motion
from .model import BlendshapeModel, check_weight_values
from .selection import Selection
from .tolerances import TOL

FREE_ALL = "all"
FREE_USED = "used"

#: The strength of the "prefer few sliders" toggle (the GUI's and the CLI's), as ``sparse``.
FEW_SLIDERS = 0.05

_INF_WITH_CONSTRAINTS = (
    "alpha = inf is defined only without bounds and without the few-sliders preference; "
    "to hold the selection exactly, turn bounds off (bounds=False) and set sparse=0"
)


@dataclass(frozen=True)
class SolverSettings:
    """Everything an :class:`AttenuationSolver` solves with, as one value checked as a whole.

    A change is a new value (:meth:`AttenuationSolver.configure` with the whole settings or with
    the fields that change), so no option depends on the order the others were set in: ``a =
    inf`` with slider ranges is refused as a pair, whichever of the two changed, and turning
    ranges off while raising ``a`` to inf is one step.  What can be checked without the model
    is checked on construction (each problem a one-line ValueError); what needs the model (slider
    names and indices, the selection's vertices) by :meth:`resolve`, which ``configure`` calls
    before it changes anything.

    Fields
    ------
    selection : Selection
        The coordinates to hold (empty: nothing is corrected).
    alpha : float or None
        The trade-off ``a`` in [0, inf]; None: the default ratio of unselected to selected active
        coordinates (:func:`default_alpha`), which follows the selection.  inf holds the selection
        exactly and is defined only without ``bounds`` and ``sparse``.
    free : "all", "used" or sequence of names / indices
        Which sliders may be corrected: all (the paper), only those in use (non-zero in the
        sliders or the reference, decided per solve), or a list (kept as a tuple).  Others are
        locked: applied = slider value.
    bounds : bool
        Keep the applied weights inside the model's slider ranges.
    sparse : float
        Prefer corrections that move few sliders: the strength ``s >= 0`` of an L1 term on the
        correction (0: none, the least-squares answer).  The term's weight is ``s`` times the
        steepest initial slope of the objective over the correctable sliders (``s max_i |g_i|``,
        ``g = a Q dw1``), so it scales with the rig's units and with the size of the requested
        move exactly as the rest of the objective does: the same ``s`` behaves alike on a metre
        and a centimetre rig, for small and large moves.  A slider is corrected only while that
        pays at least ``s`` times as much as the most useful slider would, so the useful range
        is [0, 1]; larger values are accepted and, like 1, correct nothing.
        :data:`FEW_SLIDERS` is the toggle's setting.
    """

    selection: Selection = field(default_factory=Selection)
    alpha: float | None = None
    free: str | tuple[str | int, ...] = FREE_ALL
    bounds: bool = False
    sparse: float = 0.0
    # A new option is a field here, checked in __post_init__ (alone) and resolve (against the
    # model), and rebuilt by AttenuationSolver.configure only when it changes.

    def __post_init__(self) -> None:
        normal = {
            "selection": Selection() if self.selection is None else self.selection,
            "alpha": None if self.alpha is None else float(self.alpha),
            "free": self.free if isinstance(self.free, str) else _slider_list(self.free),
            "bounds": bool(self.bounds),
            "sparse": float(self.sparse),
        }
        for name, value in normal.items():
            object.__setattr__(self, name, value)
        alpha, sparse = self.alpha, self.sparse
        if alpha is not None and not alpha >= 0.0:  # also rejects NaN
            raise ValueError(f"alpha must be >= 0 (inf allowed), got {alpha}")
        if not 0.0 <= sparse < np.inf:  # also rejects NaN
            raise ValueError(f"sparse must be a finite number >= 0, got {sparse}")
        if alpha == np.inf and (self.bounds or sparse > 0.0):
            raise ValueError(_INF_WITH_CONSTRAINTS)
        if isinstance(self.free, str) and self.free not in (FREE_ALL, FREE_USED):
            raise ValueError(f'free must be "all", "used" or a list of sliders, got {self.free!r}')

    def resolve(self, model: BlendshapeModel) -> str | np.ndarray:
        """Check these settings against ``model`` (ValueError naming the problem) and return the
        correctable sliders: ``"all"``, ``"used"`` or an (m,) mask."""
        self.selection.check(model.n_vertices)
        if isinstance(self.free, str):
            return self.free
        mask = np.zeros(model.n_targets, dtype=bool)
        for item in self.free:
            if isinstance(item, str):
                mask[model.target_index(item)] = True
            elif 0 <= item < model.n_targets:
                mask[item] = True
            else:
                raise ValueError(f"slider index {item} out of range")
        return mask


def _slider_list(spec: Sequence[str | int]) -> tuple[str | int, ...]:
    return tuple(item if isinstance(item, str) else int(item) for item in spec)


def default_alpha(model: BlendshapeModel, selection: Selection) -> float:
    """The default ``a``: unselected active coordinates over selected ones (soft weights counted
    as fractions); 1 when nothing or every active coordinate is selected (any ``a > 0`` then
    gives the same result)."""
    selection.check(model.n_vertices)
    return _ratio(*_masses(model, selection))


def selected_gram(model: BlendshapeModel, selection: Selection) -> sp.csr_matrix:
    """``Q = S^T L S``, (m, m) symmetric: the held coordinates' rows of ``D`` weighted by their
    soft weights, all that a hold adds to a problem in the sliders.  From the sparse rows,
    O(k t^2) for t targets per coordinate; as sparse as the targets that touch the selection."""
    rows = model.delta_rows[selection.coordinates]
    weighted = sp.diags(selection.weights) @ rows
    gram = (rows.T @ weighted).tocsr()
    return (0.5 * (gram + gram.T)).tocsr()


def _masses(model: BlendshapeModel, selection: Selection) -> tuple[float, float]:
    """The selected and unselected active coordinates, soft weights counted as fractions."""
    active = model.active_coordinates
    selected = float(selection.weights[active[selection.coordinates]].sum())
    return selected, model.active_coordinate_count - selected


def _ratio(selected: float, unselected: float) -> float:
    if selected == 0.0 or unselected <= 0.0:
        return 1.0
    return unselected / selected


class SolveStatus(Enum):
    """What a solve did.  Anything but ``SOLVED`` leaves the sliders as the animator set them,
    and says why in :attr:`message`."""

    SOLVED = "solved"
    NOTHING_SELECTED = "nothing selected"
    SELECTION_UNMOVED = "selection unmoved"  # no target moves a selected coordinate
    NOTHING_FREE = "nothing free"  # every slider locked, or none in use with free="used"

    @property
    def message(self) -> str:
        """One line for display."""
        return _STATUS_MESSAGES[self]


_STATUS_MESSAGES = {
    SolveStatus.SOLVED: "attenuated",
    SolveStatus.NOTHING_SELECTED: "nothing selected: weights unchanged",
    SolveStatus.SELECTION_UNMOVED: (
        "the selection holds no coordinate that any target moves: weights unchanged"
    ),
    SolveStatus.NOTHING_FREE: "no slider may be corrected: weights unchanged",
}


@dataclass(frozen=True)
class SolveMetrics:
    """How much a solve held the selection and how much it bent the rest of the move.

    "Selected motion" is what a person reads (PAPER.md, decision 7): the largest motion of a
    selected vertex along its held axes, model units.  The root sums of squares over the
    selected coordinates, plain and weighted as the solver weighs them, keep names of their own.
    """

    #: How far the requested move would take the furthest selected vertex (its held axes).
    selected_motion_before: float
    #: How far the applied move takes the furthest selected vertex.
    selected_motion_after: float
    #: ``|Sbar (dw2 - dw1)| / |Sbar dw1|``: deviation from the requested move elsewhere
    #: (0 when the request does not move the unselected coordinates).
    unselected_deviation: float
    #: ``|S dw1|`` and ``|S dw2|``: over all the selected coordinates.
    selected_rss_before: float
    selected_rss_after: float
    #: ``|L^1/2 S dw1|`` and ``|L^1/2 S dw2|``: as the solver weighs them (equal to the above
    #: for a hard selection; for a soft one, what is minimised).
    weighted_selected_rss_before: float
    weighted_selected_rss_after: float

    @property
    def selected_motion_removed(self) -> float:
        """The fraction of the selected motion (the furthest vertex's) that the correction
        removed (0 when there was none; negative if it moved the furthest vertex more)."""
        if self.selected_motion_before == 0.0:
            return 0.0
        return 1.0 - self.selected_motion_after / self.selected_motion_before

    @property
    def weighted_rss_removed(self) -> float:
        """The fraction of the weighted root sum of squares removed: of what the solve
        minimises (0 when there was none)."""
        if self.weighted_selected_rss_before == 0.0:
            return 0.0
        return 1.0 - self.weighted_selected_rss_after / self.weighted_selected_rss_before

    def as_dict(self) -> dict[str, float]:
        return {
            "selected_motion_before": self.selected_motion_before,
            "selected_motion_after": self.selected_motion_after,
            "selected_rss_before": self.selected_rss_before,
            "selected_rss_after": self.selected_rss_after,
            "weighted_selected_rss_before": self.weighted_selected_rss_before,
            "weighted_selected_rss_after": self.weighted_selected_rss_after,
            "unselected_deviation": self.unselected_deviation,
        }


def attenuation_factor(mu: np.ndarray, alpha: float) -> np.ndarray:
    """``f_a(mu) = a mu / (1 + (a - 1) mu)`` for ``mu`` in [0, 1], stable for ``a`` in [0, inf]."""
    if alpha == 0.0:
        return np.zeros_like(mu)
    mu = np.clip(mu, 0.0, 1.0)
    return mu / (mu + (1.0 - mu) / alpha)


@dataclass(frozen=True)
class _Whitening:
    """For a set of columns F: ``B`` (|F| x r) with ``B^T G[F, F] B = I``."""

    basis: np.ndarray

    @classmethod
    def of(cls, gram: np.ndarray) -> _Whitening:
        eigenvalues, vectors = np.linalg.eigh(gram)
        largest = float(eigenvalues[-1]) if eigenvalues.size else 0.0
        keep = eigenvalues > TOL.rank_rtol * largest if largest > 0 else np.zeros(0, dtype=bool)
        if not keep.any():
            return cls(np.zeros((gram.shape[0], 0)))
        return cls(vectors[:, keep] / np.sqrt(eigenvalues[keep]))


@dataclass(frozen=True)
class _Modes:
    """Attenuation modes: correction ``= -columns @ (f_a(mu) * (rows @ dw1))``."""

    columns: np.ndarray  # (|F|, p): B w_j
    rows: np.ndarray  # (p, m):  t_j
    mu: np.ndarray  # (p,)

    @classmethod
    def of(cls, whitening: _Whitening, free_rows: np.ndarray, weighted_rows: np.ndarray) -> _Modes:
        """``free_rows``: ``L^1/2 S[:, F]``; ``weighted_rows``: ``L^1/2 S`` (every column)."""
        R = free_rows @ whitening.basis  # (k, r)
        k, r = R.shape
        if k <= r:
            kappa, Z = np.linalg.eigh(R @ R.T)
            keep = kappa > TOL.mode_tol
            Z, kappa = Z[:, keep], kappa[keep]
            root = np.sqrt(kappa)
            columns = whitening.basis @ (R.T @ Z) / root
            rows = (Z.T @ weighted_rows) / root[:, None]
            return cls(columns, rows, np.minimum(kappa, 1.0))
        mu, W = np.linalg.eigh(R.T @ R)
        keep = mu > TOL.mode_tol
        W, mu = W[:, keep], mu[keep]
        columns = whitening.basis @ W
        rows = ((R @ W).T @ weighted_rows) / mu[:, None]
        return cls(columns, rows, np.minimum(mu, 1.0))


#: A move of at most one in this many sliders takes its block of ``G`` for its metrics.
FEW_SLIDERS_MOVED = 8


class _GramTimes:
    """``G x`` for the moves whose metrics are asked, frame after frame: the requested moves of
    a slider drag lie on a line, and so do its corrections while the same sliders stay at their
    limits, so their metrics cost O(m) a frame (:class:`LinearSteps`) instead of a pass over the
    m^2 entries of ``G`` (8 MB at m = 1000).  One for each kind of move: each keeps one line."""

    def __init__(self, model: BlendshapeModel):
        self._model = model  # its Gram matrix when first needed (it may be on its way)
        self._line = LinearSteps()
        self._lock = threading.Lock()  # results may ask for their metrics from any thread

    def __call__(self, x: np.ndarray) -> np.ndarray:
        with self._lock:
            return self._line(x, lambda: (self._model.gram @ x,))[0]


@dataclass(frozen=True, eq=False)
class _Held:
    """The selection and what follows from it and the model alone: its rows of ``D`` and how many
    active coordinates it holds.  Built once per selection and never changed (but for the cache
    of Gram products its metrics use, which changes no answer), so results can keep it."""

    model: BlendshapeModel
    selection: Selection
    rows: np.ndarray  # S, (k, m)
    weighted_rows: np.ndarray  # L^1/2 S
    selected_mass: float
    default_alpha: float
    #: G times the requested moves and the corrections whose metrics are asked, frame after
    #: frame (caches)
    requested_gram_times: _GramTimes
    correction_gram_times: _GramTimes

    @classmethod
    def of(cls, model: BlendshapeModel, selection: Selection) -> _Held:
        """O(k m) from the sparse rows."""
        rows = model.selected_rows(selection.coordinates)
        selected, unselected = _masses(model, selection)
        weighted = np.sqrt(selection.weights)[:, None] * rows
        return cls(
            model, selection, rows, weighted, selected, _ratio(selected, unselected),
            _GramTimes(model), _GramTimes(model),
        )  # fmt: skip

    def metrics(self, dw1: np.ndarray, dw2: np.ndarray) -> SolveMetrics:
        """Metrics of the requested move ``dw1`` and the applied ``dw2`` (O(k m + m^2); O(k m)
        for a drag's frames along a line of corrections)."""
        G = self.model.gram
        S, L = self.rows, self.selection.weights
        deviation = dw2 - dw1

        def unselected_norm(x: np.ndarray, gram_times) -> float:
            # x^T P x = x^T G x - x^T S^T L S x; rounding can leave a tiny negative.  A move of
            # a few sliders (a drag from the reference) needs only their block of G, a fraction
            # of what a new line's two products cost.
            used = np.flatnonzero(x)
            if used.size <= len(x) // FEW_SLIDERS_MOVED:
                x_used = x[used]
                x_G_x = x_used @ G[np.ix_(used, used)] @ x_used
                S_x = S[:, used] @ x_used
            else:
                x_G_x, S_x = x @ gram_times(x), S @ x
            return float(np.sqrt(max(x_G_x - (L * S_x**2).sum(), 0.0)))

        requested = unselected_norm(dw1, self.requested_gram_times)
        deviates = (
            unselected_norm(deviation, self.correction_gram_times) / requested
            if requested > 0
            else 0.0
        )
        root, coordinates = np.sqrt(L), self.selection.coordinates
        before, after = S @ dw1, S @ dw2
        return SolveMetrics(
            selected_motion_before=float(largest_vertex_motion(coordinates, before)),
            selected_motion_after=float(largest_vertex_motion(coordinates, after)),
            unselected_deviation=deviates,
            selected_rss_before=float(np.linalg.norm(before)),
            selected_rss_after=float(np.linalg.norm(after)),
            weighted_selected_rss_before=float(np.linalg.norm(root * before)),
            weighted_selected_rss_after=float(np.linalg.norm(root * after)),
        )


@dataclass(frozen=True, eq=False)
class _Outcome:
    """What every solve returns: the applied weights and the status."""

    weights: np.ndarray
    status: SolveStatus

    @property
    def solved(self) -> bool:
        """False when the sliders passed through unchanged (:attr:`message` says why)."""
        return self.status is SolveStatus.SOLVED

    @property
    def message(self) -> str:
        return self.status.message


@dataclass(frozen=True, eq=False)
class SolveResult(_Outcome):
    """What :meth:`AttenuationSolver.solve` returns: ``weights``, the applied (m,) weights;
    ``status``; and ``metrics``, computed on first access from the moves and the selection of
    this solve (configuring the solver afterwards does not change them)."""

    _held: _Held = field(repr=False)
    _requested: np.ndarray = field(repr=False)  # dw1
    _applied: np.ndarray = field(repr=False)  # dw2

    @cached_property
    def metrics(self) -> SolveMetrics:
        """O(k m + m^2), once."""
        return self._held.metrics(self._requested, self._applied)


@dataclass(frozen=True, eq=False)
class CurveResult(_Outcome):
    """What :meth:`AttenuationSolver.solve_many` returns: ``weights``, the applied (frames, m)
    weights, and ``status``.  No metrics: keeping every frame's requested and applied moves for
    them would double a long curve's memory, and nothing reads them; solve a frame alone for
    its metrics."""


class AttenuationSolver:
    """Corrects slider moves so that selected coordinates move as little as possible.

    ``AttenuationSolver(model, selection, alpha=..., free=..., bounds=..., sparse=...)`` starts
    with those :class:`SolverSettings`; :meth:`configure` changes them, all at once and
    rebuilding only what changed, and the properties read them.  :meth:`solve` returns a
    :class:`SolveResult`.
    """

    def __init__(
        self,
        model: BlendshapeModel,
        selection: Selection | None = None,
        *,
        alpha: float | None = None,
        free: str | Sequence[str | int] = FREE_ALL,
        bounds: bool = False,
        sparse: float = 0.0,
    ):
        self._model = model
        self._whitenings: OrderedDict[bytes | None, _Whitening] = OrderedDict()
        self._box: OrderedDict[float, QuadraticFaces] = OrderedDict()
        self._qp_state: np.ndarray | None = None  # the last constrained solve's active set
        self._spare_gram: np.ndarray | None = None  # memory for the next H
        self._settings: SolverSettings | None = None
        self.configure(SolverSettings(selection, alpha, free, bounds, sparse))

    # -- configuration --------------------------------------------------------------------------

    def configure(self, settings: SolverSettings | None = None, /, **changes) -> SolverSettings:
        """Solve with ``settings`` from now on, or with the current settings and ``changes``
        (fields of :class:`SolverSettings` by name; with ``settings``, changes to those).
        Returns the settings in force.

        The whole configuration is checked before anything changes: a refused one (ValueError)
        leaves the solver as it was.  Only what changed is rebuilt: a new selection its rows of
        ``D`` (O(k m); modes and factorisations follow at the next solve) and a new active-set
        guess, a new ``a`` the modes' factors.  The caches for free sliders and the constrained
        problem are kept per value, so changing ``free``, ``bounds`` or ``sparse`` rebuilds
        nothing.
        """
        new = self._settings if settings is None else settings
        if changes:
            new = replace(new, **changes)
        free = new.resolve(self._model)
        old = self._settings
        if old is None or (new.selection is not old.selection and new.selection != old.selection):
            self._hold(new.selection)
        elif new.alpha != old.alpha:
            self._factors.clear()
        self._settings, self._free_spec = new, free
        return new

    def _hold(self, selection: Selection) -> None:
        self._held = _Held.of(self._model, selection)
        self._modes: dict[bytes | None, _Modes] = {}
        self._factors: dict[bytes | None, np.ndarray] = {}
        self._selected_gram: sp.csr_matrix | None = None  # Q = S^T L S, for constrained solves
        if self._box:  # their m x m memory serves the next selection's H (no fresh page faults)
            self._spare_gram = next(iter(self._box.values())).H
        self._box = OrderedDict()
        self._qp_cold = True  # the next constrained solve guesses its active set afresh
        self._qp_modal = True  # the last constrained answer was the unconstrained one

    @property
    def model(self) -> BlendshapeModel:
        return self._model

    @property
    def settings(self) -> SolverSettings:
        return self._settings

    @property
    def selection(self) -> Selection:
        return self._settings.selection

    @property
    def default_alpha(self) -> float:
        """:func:`default_alpha` of the selection."""
        return self._held.default_alpha

    @property
    def alpha(self) -> float:
        """The ``a`` in force: the settings', else the default."""
        explicit = self._settings.alpha
        return self.default_alpha if explicit is None else explicit

    @property
    def alpha_is_default(self) -> bool:
        return self._settings.alpha is None

    @property
    def free(self) -> str | tuple[str, ...]:
        """``"all"``, ``"used"`` or the names of the correctable sliders."""
        if isinstance(self._free_spec, str):
            return self._free_spec
        return tuple(self._model.names[i] for i in np.flatnonzero(self._free_spec))

    @property
    def bounds(self) -> bool:
        return self._settings.bounds

    @property
    def sparse(self) -> float:
        """Strength of the preference for corrections that move few sliders."""
        return self._settings.sparse

    @property
    def _constrained(self) -> bool:
        return self.bounds or self.sparse > 0.0

    # -- solving --------------------------------------------------------------------------------

    def solve(self, w_slider, w_ref=None) -> SolveResult:
        """The applied weights ``w_ref + dw2`` for the slider values ``w_slider`` ((m,) each),
        with the status and the metrics."""
        model = self._model
        w_slider = model.check_weights(w_slider, what="slider weights")
        w_ref = (
            np.zeros_like(w_slider)
            if w_ref is None
            else model.check_weights(w_ref, what="reference weights")
        )
        dw1 = w_slider - w_ref
        free = self._free_mask(w_slider[None], w_ref)
        applied, status = self._solve_frames(w_slider[None], dw1[None], free)
        return SolveResult(applied[0], status, self._held, dw1, applied[0] - w_ref)

    def solve_many(self, w_slider, w_ref=None) -> CurveResult:
        """``solve`` for each row of ``w_slider`` ((frames, m)), one selection; ``w_ref`` one
        reference ((m,)) or one per frame ((frames, m): a base layer that the slider curve
        edits, the held coordinates following the base).

        With ``free="used"`` the sliders in use anywhere in the curve (or the reference) are free,
        so an animation curve is corrected by one continuous rule.
        """
        model = self._model
        frames = np.asarray(w_slider, dtype=np.float64)
        if frames.ndim != 2 or frames.shape[1] != model.n_targets:
            raise ValueError(
                f"frames must have shape (frames, {model.n_targets}), got {frames.shape}"
            )
        check_weight_values(frames, "frame weights")
        if w_ref is None:
            w_ref = np.zeros(model.n_targets)
        elif np.ndim(w_ref) == 2:
            w_ref = np.asarray(w_ref, dtype=np.float64)
            if w_ref.shape != frames.shape:
                raise ValueError(
                    f"a reference per frame must have shape {frames.shape}, got {w_ref.shape}"
                )
            check_weight_values(w_ref, "reference weights")
        else:
            w_ref = model.check_weights(w_ref, what="reference weights")
        free = self._free_mask(frames, w_ref)
        return CurveResult(*self._solve_frames(frames, frames - w_ref, free))

    def prepare(self, progress=None, threads: int | None = None) -> None:
        """Compute now what the first solve with every slider free would: the Gram matrix
        (``progress(fraction)`` as it goes, on ``threads`` threads: see
        :meth:`BlendshapeModel.compute_gram`) and its eigendecomposition.  Seconds on a film
        rig; a thread may run it while nothing else uses this solver."""
        self._model.compute_gram(progress, threads)
        self._whitening(None, None)

    def metrics(self, dw1: np.ndarray, dw2: np.ndarray) -> SolveMetrics:
        """The metrics of a requested move ``dw1`` and an applied ``dw2`` ((m,) each) with the
        selection configured now (what :attr:`SolveResult.metrics` computes for a solve)."""
        return self._held.metrics(np.asarray(dw1, float), np.asarray(dw2, float))

    def held_motion(self, moves: np.ndarray) -> np.ndarray:
        """(frames,) how far the furthest selected vertex moves along its held axes, for rows
        of moves ``dw`` ((frames, m)): a clip's held motion frame by frame, O(frames k m)."""
        held = self._held
        return largest_held_motion(self._model, held.selection, moves, rows=held.rows)

    def free_mask(self, frames: np.ndarray, w_ref: np.ndarray) -> np.ndarray:
        """(m,) the sliders a solve of these frames ((frames, m) or (m,)) over ``w_ref`` may
        correct."""
        mask = self._free_mask(np.atleast_2d(frames), w_ref)
        return np.ones(self._model.n_targets, dtype=bool) if mask is None else mask.copy()

    # -- internals ------------------------------------------------------------------------------

    def _free_mask(self, frames: np.ndarray, w_ref: np.ndarray) -> np.ndarray | None:
        """Boolean mask of correctable sliders, or None for all of them."""
        if isinstance(self._free_spec, np.ndarray):
            return self._free_spec
        if self._free_spec == FREE_ALL:
            return None
        return (frames != 0).any(axis=0) | (np.atleast_2d(w_ref) != 0).any(axis=0)

    def _status(self, free: np.ndarray | None) -> SolveStatus:
        if not self._held.selection:
            return SolveStatus.NOTHING_SELECTED
        if self._held.selected_mass == 0.0:
            return SolveStatus.SELECTION_UNMOVED
        if free is not None and not free.any():
            return SolveStatus.NOTHING_FREE
        return SolveStatus.SOLVED

    def _solve_frames(
        self, frames: np.ndarray, dw1: np.ndarray, free: np.ndarray | None
    ) -> tuple[np.ndarray, SolveStatus]:
        """Rows of applied weights for rows of slider values ``frames`` (moves ``dw1``)."""
        status = self._status(free)
        solved = status is SolveStatus.SOLVED
        corrections = self._corrections(dw1, frames, free) if solved else np.zeros_like(dw1)
        # Adding the correction to the sliders (not dw2 to w_ref) keeps locked and uncorrected
        # sliders bit-identical to what the animator set.
        applied = frames + corrections
        if self.bounds and solved:
            mask = slice(None) if free is None else free
            ranges = self._model.ranges[mask]
            applied[:, mask] = np.clip(applied[:, mask], ranges[:, 0], ranges[:, 1])
        return applied, status

    def _corrections(
        self, dw1: np.ndarray, frames: np.ndarray, free: np.ndarray | None
    ) -> np.ndarray:
        """Rows of ``dw2 - dw1`` for rows of ``dw1`` (the slider values ``frames``; zero for
        locked sliders)."""
        key = None if free is None else np.packbits(free).tobytes()
        if self._constrained:
            return self._box_corrections(dw1, frames, free, key)
        return self._modal_corrections(dw1, free, key)

    def _modes_of(self, free, key) -> _Modes:
        modes = self._modes.get(key)
        if modes is None:
            modes = self._modes[key] = self._build_modes(free, key)
        return modes

    def _modal_corrections(self, dw1: np.ndarray, free, key) -> np.ndarray:
        modes = self._modes_of(free, key)
        factors = self._factors.get(key)
        if factors is None:
            factors = self._factors[key] = attenuation_factor(modes.mu, self.alpha)
        correction = -(modes.rows @ dw1.T * factors[:, None]).T @ modes.columns.T
        if free is None:
            return correction
        out = np.zeros_like(dw1)
        out[:, free] = correction
        return out

    def _whitening(self, free: np.ndarray | None, key: bytes | None) -> _Whitening:
        whitening = self._whitenings.get(key)
        if whitening is None:
            G = self._model.gram
            whitening = _Whitening.of(G if free is None else G[np.ix_(free, free)])
            self._whitenings[key] = whitening
            if len(self._whitenings) > 16:  # the full set's entry is used most and stays recent
                self._whitenings.popitem(last=False)
        self._whitenings.move_to_end(key)
        return whitening

    def _build_modes(self, free: np.ndarray | None, key: bytes | None) -> _Modes:
        whitening = self._whitening(free, key)
        weighted_rows = self._held.weighted_rows
        free_rows = weighted_rows if free is None else weighted_rows[:, free]
        return _Modes.of(whitening, free_rows, weighted_rows)

    def _box_faces(self) -> QuadraticFaces:
        """The constrained problem's normal equations ``H = G + (a - 1) Q`` for this selection
        and ``a``, with their factorisations (a small cache: an ``a`` drag makes a new one per
        value)."""
        alpha = self.alpha
        if not np.isfinite(alpha):
            raise ValueError(_INF_WITH_CONSTRAINTS)
        faces = self._box.get(alpha)
        if faces is None:
            if self._selected_gram is None:
                self._selected_gram = selected_gram(self._model, self._held.selection)
            G = self._model.gram
            H = self._spare_gram if self._spare_gram is not None else np.empty_like(G)
            self._spare_gram = None
            np.copyto(H, G)
            Q = self._selected_gram.tocoo()
            H[Q.row, Q.col] += (alpha - 1.0) * Q.data
            faces = QuadraticFaces(H)
            self._box[alpha] = faces
            if len(self._box) > 2:
                self._spare_gram = self._box.popitem(last=False)[1].H
        self._box.move_to_end(alpha)
        return faces

    def _box_corrections(self, dw1: np.ndarray, frames: np.ndarray, free, key) -> np.ndarray:
        """Rows of ``dw2 - dw1`` from the constrained problem (the slider values ``frames``),
        each frame warm-started from the previous one's active set."""
        model = self._model
        faces = self._box_faces()
        alpha = self.alpha
        mask = np.ones(model.n_targets, dtype=bool) if free is None else free
        locked = ~mask
        low, high = model.ranges[:, 0], model.ranges[:, 1]
        Q = self._selected_gram
        # The unconstrained answer from the modes: the answer itself when it stays in range, the
        # first guess of the active set otherwise.  Only where the modes are cheap to have, and
        # with many modes only where it may be the answer or a guess is wanted.
        bounds, sparse = self.bounds, self.sparse
        modal = sparse == 0.0 and (key is None or key in self._modes or int(mask.sum()) <= 64)
        few_modes = modal and self._modes_of(free, key).mu.size <= 64
        out = np.zeros_like(dw1)
        state = self._qp_state
        for i, move in enumerate(dw1):
            if bounds:
                lower, upper = low - frames[i], high - frames[i]
            else:
                lower = np.full(model.n_targets, -np.inf)
                upper = np.full(model.n_targets, np.inf)
            lower[locked] = upper[locked] = 0.0
            if not move.any() and np.all(lower <= 0.0) and np.all(upper >= 0.0):
                continue  # no move, no correction: zero is feasible and the minimum (g = 0)
            g = alpha * (Q @ move)
            lam = sparse * float(np.abs(g[mask]).max(initial=0.0))
            box = Box(lower, upper, lam)
            if modal and (few_modes or self._qp_modal or state is None or self._qp_cold):
                guess = self._modal_corrections(move[None], free, key)[0]
                self._qp_modal = bool(np.all(guess >= lower) and np.all(guess <= upper))
                if self._qp_modal:
                    out[i] = guess
                    continue
                if state is None or self._qp_cold:
                    # After a selection change the last active set belongs to other points:
                    # where the unconstrained answer leaves the range is a better guess.
                    state = box.from_point(guess)
            result = solve_box_qp(faces, g, box, state=state)
            out[i] = result.x
            state = result.state
            self._qp_cold = False
        self._qp_state = state
        return out


#: The share of the selected motion the posing tool's one-click ``a`` removes ("a for 90%").
HOLD_SHARE = 0.9
#: The range of ``a`` :func:`alpha_removing` searches, as factors of the default ``a``.
ALPHA_SEARCH = (1e-6, 1e8)


def alpha_removing(solver: AttenuationSolver, w_slider, w_ref, fraction: float) -> float:
    """The ``a`` whose correction of this move removes ``fraction`` (0..1) of the selected
    motion (the largest motion of a held vertex, as :class:`SolveMetrics` measures it), by
    :func:`search_alpha`, each step one solve with the solver's modes and factorisations.  The
    solver is left configured with the ``a`` returned."""

    def removed(alpha: float) -> float:
        solver.configure(alpha=alpha)
        return solver.solve(w_slider, w_ref).metrics.selected_motion_removed

    alpha = search_alpha(removed, solver.default_alpha, fraction)
    solver.configure(alpha=alpha)
    return alpha


def search_alpha(removed: Callable[[float], float], default: float, fraction: float) -> float:
    """The smallest ``a`` for which ``removed(a)`` (the share of the selected motion a
    correction with that ``a`` removes, rising with ``a``) reaches ``fraction``: a bisection on
    ``log a`` over :data:`ALPHA_SEARCH` times ``default``, to nine digits.  Where no ``a`` there
    removes that much (slider ranges in the way), the largest."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"the share of the selected motion to remove must be in (0, 1), got "
                         f"{fraction}")  # fmt: skip

    def enough(log_alpha: float) -> bool:
        return removed(float(np.exp(log_alpha))) >= fraction

    low, high = (float(np.log(default * factor)) for factor in ALPHA_SEARCH)
    if not enough(high):
        return float(np.exp(high))
    if enough(low):
        return float(np.exp(low))
    while high - low > 1e-9:  # a to nine digits
        middle = 0.5 * (low + high)
        if enough(middle):
            high = middle
        else:
            low = middle
    return float(np.exp(high))


def literal_solve(
    model: BlendshapeModel,
    selection: Selection,
    alpha: float,
    w_slider,
    w_ref=None,
) -> np.ndarray:
    """The paper's formula taken literally: form ``P`` and ``Q`` from the 3n rows, then solve.

    ``w = w_ref + (P + a Q)^+ P dw1``.  Slow (it touches every row of ``D``); the reference for
    tests and the benchmark.
    """
    if not np.isfinite(alpha):
        raise ValueError("the literal formula needs a finite alpha")
    w_slider = model.check_weights(w_slider)
    w_ref = np.zeros_like(w_slider) if w_ref is None else model.check_weights(w_ref)
    dw1 = w_slider - w_ref
    selection.check(model.n_vertices)
    selected_weight = np.zeros(3 * model.n_vertices)
    selected_weight[selection.coordinates] = selection.weights
    D = model.deltas
    P = (D.T @ sp.diags(1.0 - selected_weight) @ D).toarray()
    Q = (D.T @ sp.diags(selected_weight) @ D).toarray()
    dw2 = np.linalg.lstsq(P + alpha * Q, P @ dw1, rcond=None)[0]
    return w_ref + dw2
