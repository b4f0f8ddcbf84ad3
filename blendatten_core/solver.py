"""Selected motion attenuation (Lewis, Mooser, Deng, Neumann, I3D 2005), exact and fast.

General remarks
---------------
The animator's slider move since attenuation was engaged is ``dw1 = w_slider - w_ref``.  The
applied move ``dw2`` minimises (PAPER.md, decisions 1 and 5)::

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

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .boxqp import Box, QuadraticFaces, solve_box_qp
from .model import BlendshapeModel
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
class SolveMetrics:
    """How much the last solve held the selection and how much it bent the rest of the move."""

    #: ``|S dw1|``: how far the requested move would take the selected coordinates.
    selected_motion_before: float
    #: ``|S dw2|``: how far the applied move takes them.
    selected_motion_after: float
    #: ``|Sbar (dw2 - dw1)| / |Sbar dw1|``: deviation from the requested move elsewhere
    #: (0 when the request does not move the unselected coordinates).
    unselected_deviation: float
    #: ``|L^1/2 S dw1|`` and ``|L^1/2 S dw2|``: the selected motion weighted as the solver
    #: weighs it (equal to the above for a hard selection; for a soft one, what is minimised).
    weighted_selected_motion_before: float = 0.0
    weighted_selected_motion_after: float = 0.0

    @property
    def selected_motion_removed(self) -> float:
        """Fraction of the (weighted) selected motion that attenuation removed (0 when there
        was none)."""
        if self.weighted_selected_motion_before == 0.0:
            return 0.0
        return 1.0 - self.weighted_selected_motion_after / self.weighted_selected_motion_before

    def as_dict(self) -> dict[str, float]:
        return {
            "selected_motion_before": self.selected_motion_before,
            "selected_motion_after": self.selected_motion_after,
            "weighted_selected_motion_before": self.weighted_selected_motion_before,
            "weighted_selected_motion_after": self.weighted_selected_motion_after,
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


class AttenuationSolver:
    """Corrects slider moves so that selected coordinates move as little as possible.

    Parameters
    ----------
    model : BlendshapeModel
    selection : Selection, optional
    alpha : float, optional
        The trade-off ``a`` in [0, inf]; default: the ratio of unselected to selected active
        coordinates, recomputed whenever the selection changes.
    free : "all", "used" or sequence of names / indices
        Which sliders may be corrected: all (the paper), only those in use (non-zero in the
        sliders or the reference), or a list.  Others are locked: applied = slider value.
    bounds : bool
        Keep the applied weights inside the model's slider ranges.
    sparse : float
        Prefer corrections that move few sliders: the strength ``s`` in [0, 1] of an L1 term on
        the correction (0: none, the least-squares answer).  The term's weight is ``s`` times the
        steepest initial slope of the objective over the correctable sliders (``s max_i |g_i|``,
        ``g = a Q dw1``), so it scales with the rig's units and with the size of the requested
        move exactly as the rest of the objective does: the same ``s`` behaves alike on a metre
        and a centimetre rig, for small and large moves.  A slider is corrected only while that
        pays at least ``s`` times as much as the most useful slider would; at ``s >= 1`` nothing
        is.  :data:`FEW_SLIDERS` is the toggle's setting.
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
        self._explicit_alpha: float | None = None
        self._whitenings: OrderedDict[bytes | None, _Whitening] = OrderedDict()
        self._free_spec: str | np.ndarray = FREE_ALL
        self._bounds = False
        self._sparse = 0.0
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # dw1, dw2 of the last solve
        self._qp_state: np.ndarray | None = None  # the last constrained solve's active set
        self._spare_gram: np.ndarray | None = None  # memory for the next H
        self.status = ""
        self.set_selection(Selection() if selection is None else selection)
        self.free = free
        self.bounds = bounds
        self.sparse = sparse
        if alpha is not None:
            self.alpha = alpha

    # -- configuration --------------------------------------------------------------------------

    @property
    def model(self) -> BlendshapeModel:
        return self._model

    @property
    def selection(self) -> Selection:
        return self._selection

    def set_selection(self, selection: Selection) -> None:
        """Select the coordinates to hold.  Costs O(k m r); ``a`` returns to its default unless
        it was set explicitly."""
        model = self._model
        selection.check(model.n_vertices)
        coordinates = selection.coordinates
        self._selection = selection
        self._rows = model.selected_rows(coordinates)  # S, (k, m)
        self._root_weights = np.sqrt(selection.weights)
        self._weighted_rows = self._root_weights[:, None] * self._rows  # L^1/2 S
        active = model.active_coordinates
        self._selected_mass = float(selection.weights[active[coordinates]].sum())
        self._unselected_mass = float(active.sum()) - self._selected_mass
        self._modes: dict[bytes | None, _Modes] = {}
        self._factors: dict[bytes | None, np.ndarray] = {}
        self._selected_gram: sp.csr_matrix | None = None  # Q = S^T L S, for constrained solves
        old_box = getattr(self, "_box", None)
        if old_box:  # their m x m memory serves the next selection's H (no fresh page faults)
            self._spare_gram = next(iter(old_box.values())).H
        self._box: OrderedDict[float, QuadraticFaces] = OrderedDict()
        self._qp_cold = True  # the next constrained solve guesses its active set afresh
        self._qp_modal = True  # the last constrained answer was the unconstrained one
        self._last = None

    @property
    def default_alpha(self) -> float:
        """Unselected active coordinates over selected ones (soft weights counted as fractions);
        1 when every active coordinate is selected (any ``a > 0`` then gives the same result)."""
        if self._selected_mass == 0.0:
            return 1.0
        if self._unselected_mass <= 0.0:
            return 1.0
        return self._unselected_mass / self._selected_mass

    @property
    def alpha(self) -> float:
        return self.default_alpha if self._explicit_alpha is None else self._explicit_alpha

    @alpha.setter
    def alpha(self, value: float | None) -> None:
        """Set ``a`` explicitly (kept across selection changes), or ``None`` for the default."""
        if value is not None:
            value = float(value)
            if not (value >= 0.0):  # also rejects NaN
                raise ValueError(f"alpha must be >= 0 (inf allowed), got {value}")
            if value == np.inf and self._constrained:
                raise ValueError(_INF_WITH_CONSTRAINTS)
        self._explicit_alpha = value
        self._factors.clear()

    @property
    def alpha_is_default(self) -> bool:
        return self._explicit_alpha is None

    @property
    def free(self) -> str | tuple[str, ...]:
        if isinstance(self._free_spec, str):
            return self._free_spec
        return tuple(self._model.names[i] for i in np.flatnonzero(self._free_spec))

    @free.setter
    def free(self, spec: str | Sequence[str | int]) -> None:
        if isinstance(spec, str):
            if spec not in (FREE_ALL, FREE_USED):
                raise ValueError(f'free must be "all", "used" or a list of sliders, got {spec!r}')
            self._free_spec = spec
            return
        mask = np.zeros(self._model.n_targets, dtype=bool)
        for item in spec:
            if isinstance(item, str):
                mask[self._model.target_index(item)] = True
            else:
                if not 0 <= int(item) < self._model.n_targets:
                    raise ValueError(f"slider index {item} out of range")
                mask[int(item)] = True
        self._free_spec = mask

    @property
    def bounds(self) -> bool:
        return self._bounds

    @bounds.setter
    def bounds(self, value: bool) -> None:
        if value and self._explicit_alpha == np.inf:
            raise ValueError(_INF_WITH_CONSTRAINTS)
        self._bounds = bool(value)

    @property
    def sparse(self) -> float:
        """Strength of the preference for corrections that move few sliders (see the class)."""
        return self._sparse

    @sparse.setter
    def sparse(self, value: float) -> None:
        value = float(value)
        if not 0.0 <= value < np.inf:  # also rejects NaN
            raise ValueError(f"sparse must be a finite number >= 0, got {value}")
        if value > 0.0 and self._explicit_alpha == np.inf:
            raise ValueError(_INF_WITH_CONSTRAINTS)
        self._sparse = value

    @property
    def _constrained(self) -> bool:
        return self._bounds or self._sparse > 0.0

    # -- solving --------------------------------------------------------------------------------

    def solve(self, w_slider, w_ref=None) -> np.ndarray:
        """Applied weights ``w_ref + dw2`` for the slider values ``w_slider`` ((m,) each)."""
        model = self._model
        w_slider = model.check_weights(w_slider, what="slider weights")
        w_ref = (
            np.zeros_like(w_slider)
            if w_ref is None
            else model.check_weights(w_ref, what="reference weights")
        )
        dw1 = w_slider - w_ref
        free = self._free_mask(w_slider[None], w_ref)
        applied = self._applied(w_slider[None], self._corrections(dw1[None], w_ref, free), free)[0]
        self._last = (dw1, applied - w_ref)
        return applied

    def solve_many(self, w_slider, w_ref=None) -> np.ndarray:
        """``solve`` for each row of ``w_slider`` ((frames, m)), one selection and reference.

        With ``free="used"`` the sliders in use anywhere in the curve (or the reference) are free,
        so an animation curve is corrected by one continuous rule.
        """
        model = self._model
        frames = np.asarray(w_slider, dtype=np.float64)
        if frames.ndim != 2 or frames.shape[1] != model.n_targets:
            raise ValueError(
                f"frames must have shape (frames, {model.n_targets}), got {frames.shape}"
            )
        if not np.isfinite(frames).all():
            raise ValueError("frames contain NaN or Inf")
        if frames.size and np.abs(frames).max() > TOL.max_weight:
            raise ValueError(f"frame weights must lie within +-{TOL.max_weight:g}")
        w_ref = (
            np.zeros(model.n_targets)
            if w_ref is None
            else model.check_weights(w_ref, what="reference weights")
        )
        free = self._free_mask(frames, w_ref)
        self._last = None
        return self._applied(frames, self._corrections(frames - w_ref, w_ref, free), free)

    @property
    def metrics(self) -> SolveMetrics:
        """Metrics of the last :meth:`solve`, computed when asked (O(k m + m^2))."""
        if self._last is None:
            raise RuntimeError("no solve yet")
        dw1, dw2 = self._last
        return self.metrics_of(dw1, dw2)

    def metrics_of(self, dw1: np.ndarray, dw2: np.ndarray) -> SolveMetrics:
        G = self._model.gram
        S, L = self._rows, self._selection.weights
        deviation = dw2 - dw1

        def unselected_norm(x: np.ndarray) -> float:
            # x^T P x = x^T G x - x^T S^T L S x; rounding can leave a tiny negative.
            return float(np.sqrt(max(x @ G @ x - (L * (S @ x) ** 2).sum(), 0.0)))

        requested = unselected_norm(dw1)
        root = np.sqrt(L)
        return SolveMetrics(
            selected_motion_before=float(np.linalg.norm(S @ dw1)),
            selected_motion_after=float(np.linalg.norm(S @ dw2)),
            unselected_deviation=unselected_norm(deviation) / requested if requested > 0 else 0.0,
            weighted_selected_motion_before=float(np.linalg.norm(root * (S @ dw1))),
            weighted_selected_motion_after=float(np.linalg.norm(root * (S @ dw2))),
        )

    # -- internals ------------------------------------------------------------------------------

    def _free_mask(self, frames: np.ndarray, w_ref: np.ndarray) -> np.ndarray | None:
        """Boolean mask of correctable sliders, or None for all of them."""
        if isinstance(self._free_spec, np.ndarray):
            return self._free_spec
        if self._free_spec == FREE_ALL:
            return None
        return (frames != 0).any(axis=0) | (w_ref != 0)

    def _applied(self, frames: np.ndarray, corrections: np.ndarray, free) -> np.ndarray:
        # Adding the correction to the sliders (not dw2 to w_ref) keeps locked and uncorrected
        # sliders bit-identical to what the animator set.
        applied = frames + corrections
        if self._bounds and not self.status:
            mask = slice(None) if free is None else free
            ranges = self._model.ranges[mask]
            applied[:, mask] = np.clip(applied[:, mask], ranges[:, 0], ranges[:, 1])
        return applied

    def _corrections(
        self, dw1: np.ndarray, w_ref: np.ndarray, free: np.ndarray | None
    ) -> np.ndarray:
        """Rows of ``dw2 - dw1`` for rows of ``dw1`` (zero for locked sliders)."""
        unchanged = None
        if not self._selection:
            unchanged = "nothing selected"
        elif self._selected_mass == 0.0:
            unchanged = "the selection holds no coordinate that any target moves"
        elif free is not None and not free.any():
            unchanged = "no slider may be corrected"
        if unchanged:
            self.status = f"{unchanged}: weights unchanged"
            return np.zeros_like(dw1)
        self.status = ""
        key = None if free is None else np.packbits(free).tobytes()
        if self._constrained:
            return self._box_corrections(dw1, w_ref, free, key)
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
        free_rows = self._weighted_rows if free is None else self._weighted_rows[:, free]
        return _Modes.of(whitening, free_rows, self._weighted_rows)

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
                # Q = S^T L S from the sparse rows, O(k t^2) for t targets per coordinate; it is
                # as sparse as the targets that touch the selection.
                rows = self._model.delta_rows[self._selection.coordinates]
                weighted = sp.diags(self._selection.weights) @ rows
                gram = (rows.T @ weighted).tocsr()
                self._selected_gram = (0.5 * (gram + gram.T)).tocsr()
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

    def _box_corrections(self, dw1: np.ndarray, w_ref: np.ndarray, free, key) -> np.ndarray:
        """Rows of ``dw2 - dw1`` from the constrained problem, each frame warm-started from the
        previous one's active set."""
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
        modal = self._sparse == 0.0 and (key is None or key in self._modes or int(mask.sum()) <= 64)
        few_modes = modal and self._modes_of(free, key).mu.size <= 64
        out = np.zeros_like(dw1)
        state = self._qp_state
        for i, move in enumerate(dw1):
            if self._bounds:
                sliders = w_ref + move
                lower, upper = low - sliders, high - sliders
            else:
                lower = np.full(model.n_targets, -np.inf)
                upper = np.full(model.n_targets, np.inf)
            lower[locked] = upper[locked] = 0.0
            g = alpha * (Q @ move)
            lam = self._sparse * float(np.abs(g[mask]).max(initial=0.0))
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
