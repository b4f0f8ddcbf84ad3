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
sliders.  Respecting slider ranges (``bounds``) turns it into a box-constrained QP on the m x m
normal equations (:mod:`blendatten_core.boxqp`).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .boxqp import FreeBlockSolver, solve_box_qp
from .model import BlendshapeModel
from .selection import Selection
from .tolerances import TOL

FREE_ALL = "all"
FREE_USED = "used"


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

    @property
    def selected_motion_removed(self) -> float:
        """Fraction of the selected motion that attenuation removed (0 when there was none)."""
        if self.selected_motion_before == 0.0:
            return 0.0
        return 1.0 - self.selected_motion_after / self.selected_motion_before

    def as_dict(self) -> dict[str, float]:
        return {
            "selected_motion_before": self.selected_motion_before,
            "selected_motion_after": self.selected_motion_after,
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
    """

    def __init__(
        self,
        model: BlendshapeModel,
        selection: Selection | None = None,
        *,
        alpha: float | None = None,
        free: str | Sequence[str | int] = FREE_ALL,
        bounds: bool = False,
    ):
        self._model = model
        self._explicit_alpha: float | None = None
        self._whitenings: OrderedDict[bytes | None, _Whitening] = OrderedDict()
        self._free_spec: str | np.ndarray = FREE_ALL
        self._bounds = False
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # dw1, dw2 of the last solve
        self._box_states: dict[bytes | None, np.ndarray] = {}
        self.status = ""
        self.set_selection(Selection() if selection is None else selection)
        self.free = free
        self.bounds = bounds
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
        self._selected_gram: np.ndarray | None = None  # Q = S^T L S, only for bounds
        self._box: dict[tuple[bytes | None, float], _BoxProblem] = {}
        self._box_states.clear()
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
            if value == np.inf and self._bounds:
                raise ValueError("alpha = inf is defined only without bounds")
        self._explicit_alpha = value
        self._factors.clear()
        self._box.clear()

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
            raise ValueError("alpha = inf is defined only without bounds")
        self._bounds = bool(value)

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
        return SolveMetrics(
            selected_motion_before=float(np.linalg.norm(S @ dw1)),
            selected_motion_after=float(np.linalg.norm(S @ dw2)),
            unselected_deviation=unselected_norm(deviation) / requested if requested > 0 else 0.0,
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
        if self._bounds:
            return self._box_corrections(dw1, w_ref, free, key)
        modes = self._modes.get(key)
        if modes is None:
            modes = self._modes[key] = self._build_modes(free, key)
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

    def _box_problem(self, free: np.ndarray | None, key: bytes | None) -> _BoxProblem:
        alpha = self.alpha
        if not np.isfinite(alpha):
            raise ValueError("alpha = inf is defined only without bounds")
        problem = self._box.get((key, alpha))
        if problem is None:
            if self._selected_gram is None:
                self._selected_gram = self._rows.T @ (self._selection.weights[:, None] * self._rows)
            mask = np.ones(self._model.n_targets, dtype=bool) if free is None else free
            problem = _BoxProblem.of(self._model.gram, self._selected_gram, alpha, mask)
            self._box[(key, alpha)] = problem
        return problem

    def _box_corrections(self, dw1: np.ndarray, w_ref: np.ndarray, free, key) -> np.ndarray:
        problem = self._box_problem(free, key)
        mask, ranges = problem.free, self._model.ranges
        lower = ranges[mask, 0] - w_ref[mask]
        upper = ranges[mask, 1] - w_ref[mask]
        out = np.zeros_like(dw1)
        state = self._box_states.get(key)
        for i, move in enumerate(dw1):
            result = solve_box_qp(
                problem.blocks,
                problem.linear_term(move),
                lower,
                upper,
                start=np.clip(move[mask], lower, upper),
                state=state,
            )
            out[i, mask] = result.x - move[mask]
            state = result.state
        self._box_states[key] = state
        return out


@dataclass(frozen=True)
class _BoxProblem:
    """The objective as a QP over the free sliders: ``1/2 x^T H x - q^T x`` (scaled by 1/2),
    ``H = A[F, F]`` with ``A = P + a Q``, ``q = (P dw1)[F] - A[F, locked] dw1[locked]``."""

    free: np.ndarray
    unselected_gram: np.ndarray  # P
    coupling: np.ndarray  # A[F, locked]
    blocks: FreeBlockSolver

    @classmethod
    def of(cls, G: np.ndarray, Q: np.ndarray, alpha: float, free: np.ndarray) -> _BoxProblem:
        P = G - Q
        A = P + alpha * Q
        locked = ~free
        return cls(
            free=free,
            unselected_gram=P,
            coupling=A[np.ix_(free, locked)],
            blocks=FreeBlockSolver(A[np.ix_(free, free)]),
        )

    def linear_term(self, move: np.ndarray) -> np.ndarray:
        return (self.unselected_gram @ move)[self.free] - self.coupling @ move[~self.free]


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
