"""Box-constrained convex quadratic programs on small dense normal equations.

    minimise  1/2 x^T H x - q^T x    subject to  lower <= x <= upper

``H`` is symmetric positive *semi*-definite (duplicate or dependent blendshape targets make it
singular).  A primal active-set method: fix the variables held at a bound, take the exact Newton
step on the others (a pseudo-inverse step, so singular ``H`` is fine: for normal equations the
gradient always lies in the range of the free block), stop at the first bound on the way, and
release a bound whose multiplier has the wrong sign.  Warm-started from the previous bound state,
a slider drag usually needs one step per frame, and the factorisation of the free block is cached
by bound state so that step costs O(m^2).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .tolerances import TOL

AT_LOWER, FREE, AT_UPPER = -1, 0, 1


@dataclass
class BoxQPResult:
    x: np.ndarray
    #: per variable: -1 held at its lower bound, 0 free, +1 held at its upper bound
    state: np.ndarray
    iterations: int


class FreeBlockSolver:
    """Minimum-norm solves with ``H[free][:, free]``, factorised once per free mask (a small LRU).

    A Cholesky factorisation where the block is safely positive definite; an eigendecomposition
    (pseudo-inverse) where duplicate or dependent targets make it singular.
    """

    def __init__(self, H: np.ndarray, capacity: int = 32):
        self.H = H
        self._capacity = capacity
        self._cache: OrderedDict[bytes, Callable[[np.ndarray], np.ndarray]] = OrderedDict()

    def solve(self, free: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        key = np.packbits(free).tobytes()
        solve = self._cache.get(key)
        if solve is None:
            solve = self._cache[key] = self._factorise(self.H[np.ix_(free, free)])
            if len(self._cache) > self._capacity:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return solve(rhs)

    @staticmethod
    def _factorise(block: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        diagonal = np.diag(block)
        scale = float(diagonal.max()) if diagonal.size else 0.0
        if scale > 0.0 and diagonal.min() > 0.0:
            try:
                factor = scipy.linalg.cho_factor(block, lower=True, check_finite=False)
            except np.linalg.LinAlgError:
                factor = None
            # A tiny pivot relative to its row means (numerically) dependent columns: the
            # Cholesky solve would be garbage there, so use the pseudo-inverse instead.
            if factor is not None and (np.diag(factor[0]) ** 2 > TOL.rank_rtol * diagonal).all():
                return lambda rhs: scipy.linalg.cho_solve(factor, rhs, check_finite=False)
        eigenvalues, vectors = np.linalg.eigh(block)
        keep = eigenvalues > TOL.rank_rtol * scale  # nothing is kept for an all-zero block
        inverse = (vectors[:, keep] / eigenvalues[keep]) @ vectors[:, keep].T
        return lambda rhs: inverse @ rhs


def solve_box_qp(
    blocks: FreeBlockSolver,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    start: np.ndarray | None = None,
    state: np.ndarray | None = None,
    max_iterations: int | None = None,
) -> BoxQPResult:
    """Solve the box QP for ``H = blocks.H``; ``start``/``state`` warm-start it."""
    H = blocks.H
    size = q.size
    if np.any(lower > upper):
        raise ValueError("empty box: a lower bound exceeds its upper bound")
    if size == 0:
        return BoxQPResult(np.zeros(0), np.zeros(0, dtype=np.int8), 0)
    x = np.clip(np.zeros(size) if start is None else start, lower, upper)
    bound_state = np.zeros(size, dtype=np.int8) if state is None else state.astype(np.int8)
    # Variables sitting exactly on a bound start held there.
    bound_state[(bound_state == FREE) & (x <= lower)] = AT_LOWER
    bound_state[(bound_state == FREE) & (x >= upper)] = AT_UPPER
    x[bound_state == AT_LOWER] = lower[bound_state == AT_LOWER]
    x[bound_state == AT_UPPER] = upper[bound_state == AT_UPPER]

    scale = float(np.abs(q).max()) + float(np.abs(H).max()) * max(1.0, float(np.abs(x).max()))
    tolerance = TOL.kkt_rtol * scale
    limit = max_iterations if max_iterations is not None else 10 * size + 20

    for iteration in range(1, limit + 1):
        free = bound_state == FREE
        gradient = H @ x - q
        if free.any():
            step = -blocks.solve(free, gradient[free])
            x_free = x[free]
            # Ratio test: the longest step (<= 1) that stays inside the box.
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(
                    step > 0,
                    (upper[free] - x_free) / step,
                    np.where(step < 0, (lower[free] - x_free) / step, np.inf),
                )
            blocking = int(np.argmin(room))
            t = min(1.0, float(room[blocking]))
            x_free = x_free + t * step
            if t < 1.0:
                index = np.flatnonzero(free)[blocking]
                side = AT_UPPER if step[blocking] > 0 else AT_LOWER
                bound_state[index] = side
                x_free[blocking] = upper[index] if side == AT_UPPER else lower[index]
                x[free] = x_free
                continue
            x[free] = x_free
            gradient = H @ x - q
        # At the minimiser on the current face: release the bound that most wants to move inward.
        violation = np.where(
            bound_state == AT_LOWER, -gradient, np.where(bound_state == AT_UPPER, gradient, 0.0)
        )
        worst = int(np.argmax(violation))
        if violation[worst] <= tolerance:
            return BoxQPResult(x, bound_state, iteration)
        bound_state[worst] = FREE
    raise RuntimeError(f"box-constrained solve did not converge in {limit} iterations")
