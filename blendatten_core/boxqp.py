"""Convex quadratic programs with slider ranges and an L1 term, warm-started frame after frame.

    minimise  1/2 x^T H x + g^T x + lam * sum_i |x_i|    subject to  lower <= x <= upper

``H`` is symmetric positive *semi*-definite (duplicate or dependent blendshape targets make it
singular), ``lam >= 0``, bounds may be infinite, and ``lower_i == upper_i`` fixes ``x_i``.

Variables and faces
-------------------
Each variable's feasible interval is cut at its *breakpoints*: its bounds and, where ``lam > 0``
and ``lower < 0 < upper``, the kink of ``|x|`` at 0.  A variable is either *held* at a
breakpoint (state ``LO``, ``ZERO`` or ``HI``) or *free* inside one segment between them (``NEG``
or ``POS``), where the L1 term is the linear term ``sigma x`` with slope ``sigma = -lam`` or
``+lam``.  For a state vector the face problem is an unconstrained quadratic in the free
variables::

    H[F, F] x_F = -(g + sigma)_F - H[F, W] b_W          (W: held variables, b: their values)

and the state is optimal (KKT) when every free ``x_i`` lies in its segment and every held
variable's gradient ``q = H x + g`` lies in its subdifferential interval (for ``LO``:
``q + slope to the right >= 0``; ``HI``: ``q + slope to the left <= 0``; ``ZERO``: ``|q| <= lam``).

Active sets
-----------
A primal-dual active-set iteration (held variables whose multiplier has the wrong sign are
released, free variables outside their segment are held at the breakpoint they crossed, all at
once) reaches the optimum from a good guess in a few face solves: the previous frame's state during
a drag, a few more after a jump.  Where the previous state is far off, the last few optimal states
whose factorisations are kept are tried first (a slider jumping between two values costs one
solve).  The iteration can cycle on hard problems; then a primal active-set method takes over from
the clipped iterate (one variable per step with a ratio test, monotone, finite).

Face solves (:class:`QuadraticFaces`)
-------------------------------------
A *base* Cholesky factorisation of ``H[F0, F0]`` is kept for the free set ``F0`` it was made for.
A later state differs from it by a few variables: base-held variables now free (their values
become unknowns whose gradient must vanish) and base-free variables now held (an unknown force
holds each at its value).  Each such variable costs one response column (two triangular solves
and one product with ``H[W0, F0]``, cached until the next base) and the unknowns solve a small
symmetric quasi-definite system (a Schur complement).  When more than a few variables differ, or
the base is ill-conditioned (Schur updates lose digits that a fresh, backward-stable Cholesky
keeps), the base is refactorised for the current free set.  A solve with an unchanged state is
two triangular solves and one matrix-vector product on blocks of ``H``, never ``H`` itself; and
where its data (``g``, the held values, the slopes) moved along the line through the last two
solves of that state (a slider dragged while the same variables stay held), it is a step along
the line of their solutions, O(m) (:class:`~blendatten_core.lines.LinearSteps`; not with a
ridge, see below).

Singular ``H`` and exactness
----------------------------
Where a free block is singular (a tiny Cholesky pivot, or an added variable whose column depends
on the free ones), the factorisations take a ridge ``eps = ridge_rtol * max diag(H)`` from then on,
so that they always exist, and proximal refinement removes its effect from the answer: the problem
is solved again with the ridge centred on the previous solution (``g - eps x_k``), which the cached
factorisation makes cheap, until the iterates stop moving.  The limit satisfies the optimality
conditions of the problem without the ridge; on singular problems it is a minimiser close to the
first (ridge, least-norm) one.  Without a ridge the first solve is the answer.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

from .lines import LinearSteps
from .tolerances import TOL

#: Variable states: held at the lower bound, at the kink 0, at the upper bound; free below or
#: above 0 (a variable without a kink inside its range is free in its single segment).
LO, ZERO, HI, NEG, POS = 0, 1, 2, 3, 4


@dataclass
class BoxQPResult:
    x: np.ndarray
    #: per variable: LO, ZERO, HI (held there) or NEG, POS (free); a warm start for the next solve
    state: np.ndarray
    #: face solves it took
    iterations: int


class Box:
    """Bounds and L1 weight of one problem, with what the active-set methods derive from them."""

    __slots__ = (
        "kink",
        "lam",
        "left_of_upper",
        "locked",
        "lower",
        "right_of_lower",
        "single",
        "upper",
    )

    def __init__(self, lower: np.ndarray, upper: np.ndarray, lam: float = 0.0):
        lower = np.asarray(lower, dtype=np.float64)
        upper = np.asarray(upper, dtype=np.float64)
        if np.any(lower > upper):
            raise ValueError("empty box: a lower bound exceeds its upper bound")
        if not lam >= 0.0 or not np.isfinite(lam):
            raise ValueError(f"the L1 weight must be finite and >= 0, got {lam}")
        self.lower, self.upper, self.lam = lower, upper, float(lam)
        self.locked = lower == upper
        if lam == 0.0:  # no kinks, one segment each, no slopes
            self.kink = np.zeros(lower.shape, dtype=bool)
            self.single = np.full(lower.shape, POS, dtype=np.int8)
            self.right_of_lower = self.left_of_upper = 0.0
            return
        self.kink = (lower < 0.0) & (upper > 0.0)
        # The free state of a variable without a kink inside its range.
        self.single = np.where(upper <= 0.0, NEG, POS).astype(np.int8)
        slope = np.where(self.single == NEG, -lam, lam)
        self.right_of_lower = np.where(self.kink, -lam, slope)
        self.left_of_upper = np.where(self.kink, lam, slope)

    @property
    def size(self) -> int:
        return self.lower.size

    def held_values(self, state: np.ndarray) -> np.ndarray:
        """Values of held variables (0 for free ones)."""
        return np.where(state == LO, self.lower, np.where(state == HI, self.upper, 0.0))

    def slopes(self, state: np.ndarray) -> np.ndarray:
        """L1 slopes of free variables (0 for held ones)."""
        lam = self.lam
        if lam == 0.0:
            return np.zeros(state.shape)
        return np.where(state == NEG, -lam, np.where(state == POS, lam, 0.0))

    def segments(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ends of each free variable's segment."""
        if self.lam == 0.0:
            return self.lower, self.upper
        low = np.where(self.kink & (state == POS), 0.0, self.lower)
        high = np.where(self.kink & (state == NEG), 0.0, self.upper)
        return low, high

    def sanitise(self, state: np.ndarray | None) -> np.ndarray:
        """A valid state for this box: a warm start from another box made valid, or (``None``)
        every variable held at the feasible point nearest 0."""
        if state is None:
            return self.nearest_zero()
        state = state.astype(np.int8, copy=True)
        kink = self.kink
        # Holds at points that are no breakpoints here: at 0 becomes the point nearest 0, at an
        # infinite bound free; free states follow the segments.
        zero = (state == ZERO) & ~kink
        if zero.any():
            state[zero] = self.nearest_zero()[zero]
        state[(state == LO) & np.isneginf(self.lower)] = NEG
        state[(state == HI) & np.isposinf(self.upper)] = POS
        free = state >= NEG
        if self.lam > 0.0:
            free &= ~kink
        state[free] = self.single[free]
        state[self.locked] = LO
        return state

    def nearest_zero(self) -> np.ndarray:
        """Every variable held at the feasible point nearest 0 where that is a breakpoint."""
        state = np.where(self.kink, ZERO, self.single).astype(np.int8)
        state[self.lower >= 0.0] = LO
        state[self.upper <= 0.0] = HI
        state[self.locked] = LO
        return state

    def from_point(self, x: np.ndarray) -> np.ndarray:
        """Guess from a point (an unconstrained solution): held where it leaves the range."""
        state = np.where(self.kink, np.where(x < 0.0, NEG, POS), self.single).astype(np.int8)
        state[x <= self.lower] = LO
        state[x >= self.upper] = HI
        state[self.locked] = LO
        return state


class _Base:
    """A factorised free block ``H[F0, F0] (+ eps I)`` and what is derived from it."""

    def __init__(self, faces: QuadraticFaces, key: bytes, free, F0, W0, factor, conditioned):
        self.faces, self.key = faces, key
        self.free, self.F0, self.W0 = free, F0, W0
        self.factor = factor
        self.well_conditioned = conditioned
        self.position = np.full(free.size, -1, dtype=np.int64)
        self.position[F0] = np.arange(F0.size)
        self.columns: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.stacks: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.extras_key: bytes | None = None
        self.extras: tuple | None = None
        # H[W0, F0] is gathered when the base is used a second time: a primal-dual iteration
        # that moves many variables uses its base once, and H @ x is cheaper than the gather.
        self._coupling: np.ndarray | None = None if F0.size else np.zeros((W0.size, 0))
        self.uses = 0

    @property
    def coupling(self) -> np.ndarray:
        if self._coupling is None:
            H, F0, W0 = self.faces.H, self.F0, self.W0
            index = (W0[:, None] * H.shape[0] + F0[None, :]).ravel()
            self._coupling = H.ravel().take(index).reshape(W0.size, F0.size)
        return self._coupling

    def inverse_times(self, r: np.ndarray) -> np.ndarray:
        """``(H[F0, F0] + eps I)^-1 r``."""
        y = blas.dtrsv(self.factor, r, lower=1)
        return blas.dtrsv(self.factor, y, lower=1, trans=1, overwrite_x=1)

    def column(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Response of ``(x, q)`` to variable ``j``'s input: its value if base-held; if base-free,
        a force on it (a unit linear term, which ``q`` leaves out)."""
        column = self.columns.get(j)
        if column is not None:
            return column
        faces, F0, W0 = self.faces, self.F0, self.W0
        dx, dq = np.zeros(faces.size), np.zeros(faces.size)
        if self.position[j] >= 0:
            e = np.zeros(F0.size)
            e[self.position[j]] = 1.0
            u = -self.inverse_times(e)
            dx[F0] = u
            dq[W0] = self.coupling @ u
            dq[j] = -1.0
        else:
            row = faces.H[j]
            if F0.size:
                u = -self.inverse_times(row[F0])
                dx[F0] = u
                dq[W0] = row[W0] + self.coupling @ u
            else:
                dq[W0] = row[W0]
            dx[j] = 1.0
            dq[j] += faces.eps
        if len(self.columns) >= 256:  # a long drag through many sets: keep memory bounded
            self.columns.clear()
        self.columns[j] = column = (dx, dq)
        return column

    def stack(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The columns of ``indices`` side by side (the last few sets kept)."""
        key = indices.tobytes()
        stacked = self.stacks.get(key)
        if stacked is None:
            columns = [self.column(int(j)) for j in indices]
            stacked = (
                np.column_stack([c[0] for c in columns]),
                np.column_stack([c[1] for c in columns]),
            )
            if len(self.stacks) >= 4:
                del self.stacks[next(iter(self.stacks))]
            self.stacks[key] = stacked
        return stacked


class QuadraticFaces:
    """Face solves for one ``H``: base Cholesky factorisations plus Schur complement updates.

    ``solve(state, g, box)`` returns the face minimiser ``x`` for the state and the gradient
    ``q = (H + eps I) x + g`` (exactly ``-sigma`` on free variables).
    """

    #: Refactorise when more variables than this differ from the base (or fewer, for small bases,
    #: where factorising costs less than the response columns).
    max_extras = 24
    #: Bases kept for reuse (a drag that returns, a slider jumping between two values), as long
    #: as their factors and couplings together hold at most this many times ``H``'s entries.
    kept_bases = 4
    kept_memory = 2.0
    #: Lines of face solutions kept (each about 10 m floats).
    kept_lines = 32

    def __init__(self, H: np.ndarray):
        self.H = np.ascontiguousarray(H, dtype=np.float64)
        size = self.H.shape[0]
        self.size = size
        diagonal = np.diag(self.H)
        self.largest_diagonal = float(diagonal.max()) if size else 0.0
        #: The ridge: 0 while every base factorises safely, then ``ridge_rtol * max diag(H)``
        #: for good (a one-way switch, so that one solve's refinement steps stay consistent).
        self.eps = 0.0
        self._ridge = TOL.ridge_rtol * (self.largest_diagonal if self.largest_diagonal else 1.0)
        self._bases: OrderedDict[bytes, _Base] = OrderedDict()
        self._base: _Base | None = None
        #: Recent optimal states, most recent last: first guesses after a jump.
        self.recent: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self.factorisations = 0
        #: Face solutions along a line of data, per state (the last :attr:`kept_lines`): a
        #: slider dragged back and forth meets the same states again, on the same lines.
        self._lines: OrderedDict[bytes, LinearSteps] = OrderedDict()

    def remember(self, state: np.ndarray) -> None:
        """Keep an optimal state, and the base it was solved with, for later jumps."""
        key = state.tobytes()
        self.recent[key] = state
        self.recent.move_to_end(key)
        if len(self.recent) > self.kept_bases:
            self.recent.popitem(last=False)
        if self._base is not None and self._base.key in self._bases:
            self._bases.move_to_end(self._base.key)

    def cheap(self, state: np.ndarray) -> bool:
        """Whether a solve for ``state`` needs no new factorisation."""
        free = state >= NEG
        return any(self._close(base, free) for base in self._bases.values())

    def _close(self, base: _Base, free: np.ndarray) -> bool:
        """Whether ``base`` serves the free set (by Schur updates where it differs)."""
        if not base.well_conditioned:
            return bool(np.array_equal(free, base.free))
        differ = int(np.count_nonzero(free != base.free))
        return differ <= min(self.max_extras, base.F0.size // 16 + 2)

    def _base_for(self, free: np.ndarray) -> _Base:
        """The current base if it serves ``free``, else a kept one that does, else a new one."""
        base = self._base
        if base is not None and self._close(base, free):
            return base
        for other in reversed(self._bases.values()):
            if other is not base and self._close(other, free):
                self._bases.move_to_end(other.key)
                self._base = other
                return other
        return self._rebase(free)

    def _use_ridge(self) -> None:
        self.eps = self._ridge if self.eps == 0.0 else self.eps * 1e3
        self._bases.clear()

    def _rebase(self, free: np.ndarray) -> _Base:
        key = np.packbits(free).tobytes()
        base = self._bases.get(key)
        if base is not None:
            self._bases.move_to_end(key)
            self._base = base
            return base
        H, size = self.H, self.size
        F0 = np.flatnonzero(free)
        W0 = np.flatnonzero(~free)
        factor, conditioned = None, True
        if F0.size:
            self.factorisations += 1
            block = H.ravel().take((F0[:, None] * size + F0[None, :]).ravel()).reshape(F0.size, -1)
            diagonal = block.diagonal().copy()
            block.flat[:: F0.size + 1] += self.eps
            # The block is symmetric: its transpose is the Fortran-ordered array LAPACK wants,
            # without a copy.
            factor, info = lapack.dpotrf(block.T, lower=1, clean=0, overwrite_a=1)
            # A tiny pivot relative to its row means (numerically) dependent columns: solves
            # would lose their digits there, so factorise with the ridge from now on.
            tiny = self.eps == 0.0 and np.any(factor.diagonal() ** 2 <= TOL.rank_rtol * diagonal)
            if info != 0 or tiny:
                if self.eps >= self._ridge * 1e6:
                    raise np.linalg.LinAlgError("the normal equations do not factorise")
                self._use_ridge()
                return self._rebase(free)
            # Schur updates against an ill-conditioned base would lose digits that a fresh
            # factorisation keeps (Cholesky is backward stable, the updates are not).
            conditioned = bool(
                np.all(factor.diagonal() ** 2 > TOL.schur_rtol * (diagonal + self.eps))
            )
        base = _Base(self, key, free.copy(), F0, W0, factor, conditioned)
        self._bases[key] = base
        budget = self.kept_memory * size * size
        while len(self._bases) > 1 and (
            len(self._bases) > self.kept_bases
            or sum(b.F0.size * size for b in self._bases.values()) > budget
        ):
            self._bases.popitem(last=False)
        self._base = base
        return base

    def _extras(self, base: _Base, added: np.ndarray, removed: np.ndarray):
        """Response columns and the factorised small system for the variables that differ from
        the base; None where an added variable depends on the free ones (without the ridge)."""
        key = added.tobytes() + b"|" + removed.tobytes()
        if key != base.extras_key:
            columns = [base.column(int(j)) for j in np.concatenate([added, removed])]
            dx = np.column_stack([c[0] for c in columns])
            dq = np.column_stack([c[1] for c in columns])
            system = np.vstack([dq[added], dx[removed]])
            if self.eps == 0.0 and added.size and not self._independent(system, added):
                return None
            lu, pivots, _ = lapack.dgetrf(system)  # nonsingular: quasi-definite
            base.extras = (dx, dq, (lu, pivots))
            base.extras_key = key
        return base.extras

    def _independent(self, system: np.ndarray, added: np.ndarray) -> bool:
        """Whether the added variables' columns stay independent of the free ones: the Schur
        complement of the added block, ``P + B N^-1 B^T`` for the quasi-definite system
        ``[[P, B], [B^T, -N]]``, factorises with no tiny pivot."""
        n = added.size
        schur = system[:n, :n].copy()
        if system.shape[0] > n:
            coupling = system[:n, n:]
            schur += coupling @ np.linalg.solve(-system[n:, n:], coupling.T)
        factor, info = lapack.dpotrf(0.5 * (schur + schur.T), lower=1, clean=0)
        diagonal = self.H.diagonal()[added]
        return info == 0 and bool(np.all(factor.diagonal() ** 2 > TOL.rank_rtol * diagonal))

    # -- solves -----------------------------------------------------------------------------

    def solve(self, state: np.ndarray, g: np.ndarray, box: Box) -> tuple[np.ndarray, np.ndarray]:
        """The face solution ``(x, q)`` for ``state``: linear in the problem's data for one
        state, so stepped along a line of data instead of solved where it can be (see the
        module text; at m = 1000 that saves two triangular solves over an 8 MB factor)."""
        b = box.held_values(state)
        sigma = box.slopes(state)
        if self.eps > 0.0:
            # With a ridge the face solution is (H + eps I)^-1 times the data: a part of a step
            # off the line as small as rounding, in the null space of H, would move x by
            # 1 / eps times it; and the refinement's centre moves the data off the line anyway.
            return self._face_solution(state, g, b, sigma)
        key = state.tobytes()
        line = self._lines.pop(key, None) or LinearSteps()
        self._lines[key] = line  # the most recent last
        while len(self._lines) > self.kept_lines:
            self._lines.popitem(last=False)
        x, q = line(np.concatenate([g, b, sigma]), lambda: self._face_solution(state, g, b, sigma))
        if self.eps > 0.0:  # the solve took up a ridge: another problem from now on
            self._lines.clear()
        return x, q

    def _face_solution(self, state, g, b, sigma) -> tuple[np.ndarray, np.ndarray]:
        held = state <= HI
        free = ~held
        base = self._base_for(free)
        added = np.flatnonzero(free & ~base.free)
        removed = np.flatnonzero(held & base.free)
        x, q = self._base_solution(base, g, sigma, np.where(base.free, 0.0, b))
        if added.size or removed.size:
            extras = self._extras(base, added, removed)
            if extras is None:  # dependent columns: factorise with the ridge from now on
                self._use_ridge()
                self._rebase(free)
                return self._face_solution(state, g, b, sigma)
            dx, dq, lu = extras
            rhs = np.concatenate([-(sigma[added] + q[added]), b[removed] - x[removed]])
            z = lapack.dgetrs(*lu, rhs)[0]
            x += dx @ z
            q += dq @ z
        return x, q

    def _base_solution(self, base: _Base, g, sigma, held_values) -> tuple[np.ndarray, np.ndarray]:
        """The face solution for the base's own state: free ``F0`` (slopes ``sigma``), held
        ``W0`` at ``held_values``."""
        F0, W0 = base.F0, base.W0
        base.uses += 1
        # Each variable's input (its linear term if free, its value if held) times its response
        # column: cheap where few inputs are non-zero and the columns are already cached (the
        # selection touches few targets, and a drag keeps the same ones).
        inputs = np.where(base.free, g + sigma, held_values)
        active = np.flatnonzero(inputs)
        # A column costs about one solve: build them once the base has served as many solves as
        # half of them would cost (a drag's base, not a primal-dual step's).
        if base.well_conditioned and (
            active.tobytes() in base.stacks
            or (
                base.uses >= max(3, active.size // 2)
                and active.size <= max(4, F0.size // 8, W0.size // 8)
            )
        ):
            if active.size == 0:
                return np.zeros(self.size), g.copy()
            dx, dq = base.stack(active)
            return dx @ inputs[active], g + dq @ inputs[active]
        loaded = np.flatnonzero(held_values)
        if loaded.size == 0:
            Hb = None
        elif loaded.size * 4 < self.size:
            Hb = held_values[loaded] @ self.H[loaded]
        else:
            Hb = self.H @ held_values
        x = held_values.copy()
        q = np.empty(self.size)
        if F0.size:
            r = g[F0] + sigma[F0]
            if Hb is not None:
                r += Hb[F0]
            xF = base.inverse_times(-r)
            x[F0] = xF
            q[F0] = -sigma[F0]
        if W0.size:
            qW = g[W0] + self.eps * held_values[W0]
            if Hb is not None:
                qW += Hb[W0]
            if F0.size and base.uses == 1:
                only_free = np.zeros(self.size)
                only_free[F0] = xF
                qW += (self.H @ only_free)[W0]
            elif F0.size:
                qW += base.coupling @ xF
            q[W0] = qW
        return x, q


def _outside(state, x, box: Box, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Free variables below and above their segment."""
    free = state >= NEG
    low, high = box.segments(state)
    return free & (x < low - tolerance), free & (x > high + tolerance)


def _multiplier_violations(state, q, box: Box) -> np.ndarray:
    """How far each held variable's gradient lies outside its interval (> 0: releasing it into
    the segment it points to lowers the objective); 0 for free and fixed variables."""
    violation = np.where(state == LO, -(q + box.right_of_lower), 0.0)
    np.maximum(violation, np.where(state == HI, q + box.left_of_upper, 0.0), out=violation)
    if box.lam > 0.0:
        np.maximum(violation, np.where(state == ZERO, np.abs(q) - box.lam, 0.0), out=violation)
    violation[box.locked] = 0.0
    return violation


def _hold_at_crossing(state, box: Box, below: np.ndarray, above: np.ndarray) -> None:
    """Hold free variables at the breakpoint they crossed (in place)."""
    state[below] = np.where(box.kink & (state == POS), ZERO, LO)[below]
    state[above] = np.where(box.kink & (state == NEG), ZERO, HI)[above]


def _release(state, box: Box, q, mask: np.ndarray) -> None:
    """Release held variables in ``mask`` into the segment their multiplier points to."""
    lower = mask & (state == LO)
    upper = mask & (state == HI)
    zero = mask & (state == ZERO)
    state[lower] = np.where(box.kink, NEG, box.single)[lower]
    state[upper] = np.where(box.kink, POS, box.single)[upper]
    state[zero] = np.where(q > 0.0, NEG, POS)[zero]


def _tolerances(g, box: Box, faces: QuadraticFaces, x) -> tuple[float, float]:
    size = max(1.0, float(np.abs(x).max(initial=0.0)))
    scale = float(np.abs(g).max(initial=0.0)) + box.lam + faces.largest_diagonal * size
    return TOL.kkt_rtol * size, TOL.kkt_rtol * scale


def _snap(x, state, box: Box) -> np.ndarray:
    """Held variables exactly at their values, free ones inside their segments."""
    low, high = box.segments(state)
    x = np.clip(x, low, high)
    held = state <= HI
    x[held] = box.held_values(state)[held]
    return x


def _active_set(faces, g, box: Box, state, max_pdas: int, limit: int):
    """Solve the (ridge) problem from a state: primal-dual active sets, then primal if needed."""
    iterations = 0
    seen: set[bytes] = set()
    for step in range(max_pdas):
        x, q = faces.solve(state, g, box)
        iterations += 1
        primal_tol, dual_tol = _tolerances(g, box, faces, x)
        below, above = _outside(state, x, box, primal_tol)
        release = _multiplier_violations(state, q, box) > dual_tol
        wrong = int(np.count_nonzero(below) + np.count_nonzero(above) + np.count_nonzero(release))
        if not wrong:
            return _snap(x, state, box), state, iterations
        if step == 0 and wrong > 8:
            # Far from the last answer (a jump): a recent answer may fit, and costs one solve
            # with a factorisation at hand.
            for candidate in reversed(faces.recent.values()):
                candidate = box.sanitise(candidate)
                if np.array_equal(candidate, state) or not faces.cheap(candidate):
                    continue
                xc, qc = faces.solve(candidate, g, box)
                iterations += 1
                primal_tol, dual_tol = _tolerances(g, box, faces, xc)
                below_c, above_c = _outside(candidate, xc, box, primal_tol)
                release_c = _multiplier_violations(candidate, qc, box) > dual_tol
                if not (below_c.any() or above_c.any() or release_c.any()):
                    return _snap(xc, candidate, box), candidate, iterations
        seen.add(state.tobytes())
        new = state.copy()
        _hold_at_crossing(new, box, below, above)
        _release(new, box, q, release)
        if new.tobytes() in seen:
            break
        state = new
    # Primal active set from the clipped iterate: monotone, one variable per step.
    x = np.clip(x, box.lower, box.upper)
    state = _state_of_point(x, box)
    x = _snap(x, state, box)
    for _ in range(limit):
        target, q = faces.solve(state, g, box)
        iterations += 1
        free = state >= NEG
        step = np.where(free, target - x, 0.0)
        low, high = box.segments(state)
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(
                step > 0, (high - x) / step, np.where(step < 0, (low - x) / step, np.inf)
            )
        blocking = int(np.argmin(room))
        t = float(room[blocking])
        if t < 1.0:
            x = x + max(t, 0.0) * step
            below = np.zeros_like(free)
            above = np.zeros_like(free)
            (above if step[blocking] > 0 else below)[blocking] = True
            _hold_at_crossing(state, box, below, above)
            x = _snap(x, state, box)
            continue
        x = _snap(target, state, box)
        _, dual_tol = _tolerances(g, box, faces, x)
        violation = _multiplier_violations(state, q, box)
        worst = int(np.argmax(violation))
        if violation[worst] <= dual_tol:
            return x, state, iterations
        mask = np.zeros_like(free)
        mask[worst] = True
        _release(state, box, q, mask)
    raise RuntimeError(f"box-constrained solve did not converge in {limit} iterations")


def _state_of_point(x, box: Box) -> np.ndarray:
    """Held where ``x`` sits on a breakpoint, else free in the segment containing it."""
    tol = TOL.kkt_rtol * max(1.0, float(np.abs(x).max(initial=0.0)))
    state = np.where(box.kink, np.where(x < 0.0, NEG, POS), box.single).astype(np.int8)
    state[box.kink & (np.abs(x) <= tol)] = ZERO
    state[x <= box.lower + tol] = LO
    state[x >= box.upper - tol] = HI
    state[box.locked] = LO
    return state


def solve_box_qp(
    faces: QuadraticFaces,
    g: np.ndarray,
    box: Box,
    *,
    state: np.ndarray | None = None,
    max_pdas: int = 40,
    max_refinements: int = 8,
) -> BoxQPResult:
    """Minimise ``1/2 x^T H x + g^T x + lam |x|_1`` over the box, ``H = faces.H``.

    ``state`` (a previous result's) warm-starts it; by default every variable starts held at the
    feasible point nearest 0.
    """
    size = box.size
    if size == 0:
        return BoxQPResult(np.zeros(0), np.zeros(0, dtype=np.int8), 0)
    state = box.sanitise(state)
    limit = 10 * size + 20
    iterations = 0
    centre: np.ndarray | None = None
    previous_step = np.inf
    for _ in range(max_refinements + 1):
        shifted = g if centre is None else g - faces.eps * centre
        x, state, used = _active_set(faces, shifted, box, state, max_pdas, limit)
        iterations += used
        faces.remember(state)
        if faces.eps == 0.0:
            break
        if centre is not None:
            step = float(np.abs(x - centre).max())
            size_x = max(1.0, float(np.abs(x).max()))
            rate = step / previous_step if previous_step > 0 else 0.0
            # The remaining distance to the limit is about step * rate / (1 - rate).
            if step <= 1e-15 * size_x or (rate < 0.5 and step * rate <= 1e-14 * size_x):
                break
            previous_step = step
        else:
            previous_step = float(np.abs(x).max())
        centre = x
    return BoxQPResult(x, state, iterations)
