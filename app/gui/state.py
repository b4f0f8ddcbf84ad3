"""What the animator edits, as one immutable value, and the live solve that follows it.

:class:`PoseState` holds everything an undo step would restore (sliders, the reference pose of
an engaged attenuation, the selection, ``a``, the solver's options).  Every edit is a function
from one state to the next, so the window, scripts and tests change the document the same way,
and undo (keeping earlier states) needs no per-edit code.  :class:`Posing` keeps the solver in
step with the state and recomputes the applied weights only when something they depend on
changed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from blendatten_core import AttenuationSolver, BlendshapeModel, Selection
from blendatten_core.solver import SolveMetrics, SolveResult, SolverSettings, default_alpha

FREE_MODES = ("all", "used")


@dataclass(frozen=True)
class PoseState:
    sliders: np.ndarray  # (m,) what the animator set
    reference: np.ndarray | None = None  # applied weights when attenuation was engaged
    selection: Selection = field(default_factory=Selection)
    alpha: float | None = None  # None: the unselected/selected ratio, following the selection
    free_mode: str = "all"  # which sliders the correction may use: all, or those in use
    locked: frozenset[int] = frozenset()  # never corrected
    bounds: bool = True  # keep corrected weights inside the slider ranges (False: the paper's
    # formula as written)
    sparse: float = 0.0  # prefer corrections that change few sliders (the solver's L1 strength)
    new_axes: str = "xyz"  # axes that newly selected vertices get
    pins: tuple[int, ...] = ()  # vertices a drag keeps where they are (sorted)

    @property
    def engaged(self) -> bool:
        return self.reference is not None


def initial_state(model: BlendshapeModel) -> PoseState:
    sliders = np.clip(model.default_weights, model.ranges[:, 0], model.ranges[:, 1])
    return PoseState(sliders=sliders)


# -- edits: state -> state -------------------------------------------------------------------------


def set_slider(state: PoseState, model: BlendshapeModel, index: int, value: float) -> PoseState:
    low, high = model.ranges[index]
    sliders = state.sliders.copy()
    sliders[index] = min(max(float(value), low), high)
    return replace(state, sliders=sliders)


def reset_slider(state: PoseState, model: BlendshapeModel, index: int) -> PoseState:
    return set_slider(state, model, index, model.default_weights[index])


def engage(state: PoseState, applied: np.ndarray) -> PoseState:
    """Hold the selection from now on: later moves are measured from the applied pose."""
    if state.engaged:
        return state
    return replace(state, reference=np.array(applied, dtype=np.float64))


def release(state: PoseState, applied: np.ndarray, model: BlendshapeModel) -> PoseState:
    """Stop attenuating; the applied weights become the sliders, so the face does not jump.
    Within the slider ranges unless the animator chose the unbounded formula."""
    if not state.engaged:
        return state
    sliders = np.array(applied, dtype=np.float64)
    if state.bounds:
        sliders = np.clip(sliders, model.ranges[:, 0], model.ranges[:, 1])
    return replace(state, sliders=sliders, reference=None)


def set_pose(state: PoseState, weights: np.ndarray) -> PoseState:
    """The weights a drag found become the pose.  While attenuation is engaged they become the
    reference too, so that the face shows them as they are: the drag held the selection itself,
    and later slider moves are corrected from there."""
    sliders = np.array(weights, dtype=np.float64)
    if state.engaged:
        return replace(state, sliders=sliders, reference=sliders.copy())
    return replace(state, sliders=sliders)


def toggle_pin(state: PoseState, vertex: int) -> PoseState:
    return set_pins(state, set(state.pins) ^ {int(vertex)})


def set_pins(state: PoseState, pins) -> PoseState:
    return replace(state, pins=tuple(sorted(int(v) for v in set(pins))))


def mirror_pose(state: PoseState, model: BlendshapeModel, twins) -> PoseState:
    """Swap the values of left and right sliders (``twins[i]``: the index of slider i's other
    side, i itself for a central one, None when it has none); others keep theirs."""
    sliders = state.sliders.copy()
    for index, twin in enumerate(twins):
        if twin is not None:
            sliders[index] = state.sliders[twin]
    sliders = np.clip(sliders, model.ranges[:, 0], model.ranges[:, 1])
    return replace(state, sliders=sliders)


def set_selection(state: PoseState, selection: Selection) -> PoseState:
    return replace(state, selection=selection)


def set_alpha(state: PoseState, alpha: float | None) -> PoseState:
    return replace(state, alpha=None if alpha is None else max(float(alpha), 0.0))


def toggle_new_axis(state: PoseState, axis: str) -> PoseState:
    axes = set(state.new_axes) ^ {axis}
    if not axes:  # at least one axis stays on
        return state
    return replace(state, new_axes="".join(a for a in "xyz" if a in axes))


def set_vertex_axes(state: PoseState, vertex: int, axes: str, weight: float = 1.0) -> PoseState:
    """Edit which axes of one selected vertex are held (empty: unselect it)."""
    selection = state.selection.remove([vertex], "xyz")
    if axes:
        selection = selection.add([vertex], axes, weight)
    return replace(state, selection=selection)


def set_options(state: PoseState, **options) -> PoseState:
    unknown = set(options) - {"free_mode", "locked", "bounds", "sparse"}
    if unknown:
        raise ValueError(f"unknown solver options: {sorted(unknown)}")
    if options.get("free_mode", state.free_mode) not in FREE_MODES:
        raise ValueError(f"free_mode must be one of {FREE_MODES}")
    return replace(state, **options)


def toggle_lock(state: PoseState, index: int) -> PoseState:
    return replace(state, locked=state.locked ^ {index})


# -- the live solve -----------------------------------------------------------------------------


class Posing:
    """The model, the current state, and the applied weights that follow from it."""

    def __init__(self, model: BlendshapeModel, state: PoseState | None = None):
        self.model = model
        self.solver = AttenuationSolver(model)
        self.state = initial_state(model) if state is None else state
        self.solve_seconds = 0.0
        self._solved_for: PoseState | None = None
        self._applied = self.state.sliders
        self._result: SolveResult | None = None  # the last solve, while engaged

    def applied(self) -> np.ndarray:
        """The weights the face shows: the sliders, corrected while attenuation is engaged."""
        state = self.state
        if state is self._solved_for:
            return self._applied
        start = time.perf_counter()
        self._result = None
        if not state.engaged:
            self._applied = state.sliders
        else:
            self.solver.configure(self.solver_settings(state))
            self._result = self.solver.solve(state.sliders, state.reference)
            self._applied = self._result.weights
        self.solve_seconds = time.perf_counter() - start
        self._solved_for = state
        return self._applied

    def solver_settings(self, state: PoseState) -> SolverSettings:
        """What the solver solves with for ``state`` (engaged)."""
        # Ranges and the few-sliders term need a finite a (the GUI's slider never reaches inf; a
        # session file might): an infinite a holds the selection exactly without them.
        finite = state.alpha is None or bool(np.isfinite(state.alpha))
        free = np.ones(self.model.n_targets, dtype=bool)
        if state.free_mode == "used":
            free = (state.sliders != 0) | (state.reference != 0)
        if state.locked:
            free[list(state.locked)] = False
        return SolverSettings(
            state.selection,
            alpha=state.alpha,
            free="all" if free.all() else tuple(np.flatnonzero(free).tolist()),
            bounds=state.bounds and finite,
            sparse=state.sparse if finite else 0.0,
        )

    @property
    def result(self) -> SolveResult | None:
        """The solve behind :meth:`applied` while engaged, else None."""
        self.applied()
        return self._result

    @property
    def metrics(self) -> SolveMetrics | None:
        """The last solve's metrics while engaged and solved (computed on demand), else None."""
        result = self.result
        if result is None or not result.solved:
            return None
        return result.metrics

    @property
    def default_alpha(self) -> float:
        return default_alpha(self.model, self.state.selection)

    @property
    def alpha(self) -> float:
        return self.default_alpha if self.state.alpha is None else self.state.alpha


class History:
    """Undo and redo over whole states.  Frames of one continuous gesture (a slider drag, a brush
    stroke) share a ``merge`` name and make one step, until :meth:`end_gesture`.

    The paper's workflow is "undo the offending move, select the disturbed points, engage, redo
    the move".  So edits that leave the sliders alone (selecting, engaging, options) keep what
    can be redone, and a redo after them re-applies only the slider values it would restore.
    """

    def __init__(self, limit: int = 500):
        self._undo: list[PoseState] = []
        self._redo: list[PoseState] = []
        self._rebased = False  # edits since the last undo: redo applies slider values only
        self._gesture: str | None = None
        self._before_gesture: tuple[list[PoseState], bool] = ([], False)  # its redo stack
        self._limit = limit

    def record(
        self, previous: PoseState, merge: str | None = None, *, sliders_changed: bool = True
    ) -> None:
        """Note the state an edit replaces."""
        if merge is not None and merge == self._gesture:
            # The gesture's first frame already saved the state before it; if only a later
            # frame moves sliders, what could be redone is gone from then on.
            if sliders_changed and (self._redo or self._rebased):
                self._redo.clear()
                self._rebased = False
            return
        self._gesture = merge
        self._before_gesture = (list(self._redo), self._rebased)
        self._undo.append(previous)
        del self._undo[: -self._limit]
        if sliders_changed:
            self._redo.clear()
        elif self._redo:
            self._rebased = True

    def end_gesture(self) -> None:
        self._gesture = None

    def cancel_gesture(self, current: PoseState) -> PoseState:
        """Drop the gesture in progress: the state before it, and what could be undone and
        redone before it."""
        if self._gesture is None or not self._undo:
            return current
        self._gesture = None
        self._redo, self._rebased = self._before_gesture
        return self._undo.pop()

    def undo(self, current: PoseState) -> PoseState:
        if not self._undo:
            return current
        self._gesture = None
        if self._rebased:  # a plain undo after the workflow's edits: redo whole states again
            self._redo.clear()
            self._rebased = False
        self._redo.append(current)
        return self._undo.pop()

    def redo(self, current: PoseState) -> PoseState:
        if not self._redo:
            return current
        self._gesture = None
        self._undo.append(current)
        target = self._redo.pop()
        if self._rebased:
            return replace(current, sliders=target.sliders)
        return target

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)
