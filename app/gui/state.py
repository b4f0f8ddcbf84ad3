"""What the animator edits, as one immutable value, and the live solve that follows it.

:class:`PoseState` holds everything an undo step would restore (sliders, the reference pose of
an engaged attenuation, the selection, ``a``, the solver's options).  Every edit is a function
from one state to the next, so the window, scripts and tests change the document the same way,
and undo (keeping earlier states) needs no per-edit code.  :class:`Posing` keeps the solver in
step with the state and recomputes the applied weights only when something they depend on
changed.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from blendatten_core import AttenuationSolver, BlendshapeModel, Selection
from blendatten_core.io.clips import own_file_sliders
from blendatten_core.solver import (
    FREE_ALL,
    SolveMetrics,
    SolveResult,
    SolverSettings,
    SolveStatus,
    default_alpha,
)
from blendatten_core.threads import usable_cores
from blendatten_core.timeline import Animation, ClipSolve, EditLayer

FREE_MODES = ("all", "used")
#: Rigs with at least this many non-zero deltas prepare their solvers in the background (the
#: 24,000 x 669 MetaHuman-size rig has 2.9 million; its Gram matrix takes about a second here).
BACKGROUND_NONZEROS = 2_000_000
#: A solve whose first step is more floating-point work than this (about a frame's: a new
#: selection's S^T L S and modes, a drag's preparation) runs in a worker, the window live.
BACKGROUND_WORK = 1e7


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
    #: A clip being edited (blendatten_core.timeline): the sliders then show its layers at the
    #: playhead (Posing.current), and slider moves key its edit layer.
    animation: Animation | None = None

    def __post_init__(self):
        # The document's arrays are its own and read-only: caches compare states by identity,
        # so an array changed in place would be neither solved nor drawn.  Edits copy them.
        for name in ("sliders", "reference"):
            value = getattr(self, name)
            if value is None:
                continue
            frozen = (
                isinstance(value, np.ndarray)
                and value.dtype == np.float64
                and value.base is None
                and not value.flags.writeable
            )
            if not frozen:  # a copy, never the caller's array (a solver may still write it)
                value = np.array(value, dtype=np.float64)
                value.flags.writeable = False
                object.__setattr__(self, name, value)

    @property
    def engaged(self) -> bool:
        return self.reference is not None


def initial_state(model: BlendshapeModel) -> PoseState:
    sliders = np.clip(model.default_weights, model.ranges[:, 0], model.ranges[:, 1])
    return PoseState(sliders=sliders)


# -- edits: state -> state -------------------------------------------------------------------------


def set_slider(state: PoseState, model: BlendshapeModel, index: int, value: float) -> PoseState:
    low, high = model.ranges[index]
    if not np.isfinite(value):  # a typed "nan" or "inf": the slider keeps its value
        return state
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


# -- edits of the animation ---------------------------------------------------------------------


def set_animation(state: PoseState, animation: Animation | None) -> PoseState:
    """Edit ``animation`` from now on (None: back to a single pose)."""
    return replace(state, animation=animation)


def close_animation(state: PoseState, shown: np.ndarray, base: np.ndarray) -> PoseState:
    """Back to a single pose: the sliders the playhead showed (``shown``) stay and, engaged,
    the base there stays the reference (so the face shows the same correction)."""
    reference = np.array(base, float) if state.engaged else None
    return replace(state, animation=None, sliders=np.array(shown, float), reference=reference)


def key_sliders(state: PoseState, sliders, frame: int, interpolation: str) -> PoseState:
    """Keys of ``sliders`` at ``frame`` holding what they ask for there now."""
    animation = state.animation
    sliders = [int(s) for s in sliders]
    values = animation.requested[frame, sliders]
    return set_animation(state, animation.keyed(sliders, frame, values, interpolation))


def delete_keys(state: PoseState, sliders, frame: int) -> PoseState:
    animation = state.animation
    edit = animation.edit.without_keys(sliders, frame)
    if edit.key_count == animation.edit.key_count:
        return state
    return set_animation(state, animation.with_edit(edit))


def bake_correction(state: PoseState, applied: np.ndarray) -> PoseState:
    """Release over a clip: the sliders the correction changed get the applied weights keyed at
    every frame (so the face does not jump); the others keep their keys."""
    animation = state.animation
    changed = np.flatnonzero(np.any(applied != animation.requested, axis=0))
    baked = EditLayer.from_offsets(applied - animation.base)
    tracks = {s: t for s, t in animation.edit.tracks.items() if s not in set(changed.tolist())}
    tracks.update({s: t for s, t in baked.tracks.items() if s in set(changed.tolist())})
    return replace(state, animation=animation.with_edit(EditLayer(tracks)), reference=None)


# -- the live solve -----------------------------------------------------------------------------


class Posing:
    """The model, the current state, and the applied weights that follow from it.

    With an animation, ``frame`` is the playhead: :attr:`current` is the state as that frame
    shows it, and the applied weights come from :class:`~blendatten_core.timeline.ClipSolve`,
    which solves each frame once until its inputs change.
    """

    def __init__(self, model: BlendshapeModel, state: PoseState | None = None, *, background=None):
        """``background``: prepare the solvers in a thread (None: when the rig is big enough for
        it to take a while, :data:`BACKGROUND_NONZEROS`); until then the face shows the sliders
        as they are, unattenuated."""
        self.model = model
        self.solver = AttenuationSolver(model)
        self.clip = ClipSolve(AttenuationSolver(model))
        self.progress: float | None = None  # preparing in the background: how far (0..1)
        self._preparing: threading.Thread | None = None
        self._selecting: threading.Thread | None = None  # a new selection's first solve
        if background is None:
            background = model.deltas.nnz >= BACKGROUND_NONZEROS
        if background:
            self.progress = 0.0
            self._preparing = threading.Thread(target=self._prepare, daemon=True)
            self._preparing.start()
        self.state = initial_state(model) if state is None else state
        self.frame = 0  # the playhead, where the state has an animation
        self.solve_seconds = 0.0
        self._solved_for: tuple | None = None  # (state, frame) of the applied weights
        self._metrics: tuple | None = None  # (state, frame, metrics) over a clip
        self._applied = self.state.sliders
        #: The settings the applied weights were solved with (None: not corrected)
        self.policy: SolverSettings | None = None
        self._result: SolveResult | None = None  # the last solve, while engaged (single pose)
        self._current: tuple | None = None  # (state, frame, the state it shows, the base row)
        self._clip_settings: tuple | None = None  # (what they follow from, SolverSettings)

    def _prepare(self) -> None:
        """The worker: the Gram matrix and the solvers' first factorisations (the sparse
        products and LAPACK release the GIL: the window keeps drawing)."""

        def advance(fraction: float) -> None:
            self.progress = 0.9 * fraction  # the eigendecompositions take the rest

        try:
            # A core left to the window (and its software rasteriser), which stays responsive.
            self.solver.prepare(advance, threads=max(1, usable_cores() - 1))
            self.clip.solver.prepare()
        except (MemoryError, ValueError, np.linalg.LinAlgError) as error:
            self.failure = f"preparing the rig for attenuation failed: {error}"
        finally:
            self.progress = None
            if self.on_ready is not None:
                self.on_ready()

    failure = ""  # why the background preparation failed (shown once), if it did

    on_ready = None  # called (in the worker) when the preparation ends: the window wakes

    @property
    def ready(self) -> bool:
        """The solvers can solve at once (a big rig's preparation, and a new selection's, has
        finished)."""
        return self.progress is None and not self.selection_preparing

    @property
    def selection_preparing(self) -> bool:
        """A new selection's products and modes are being made in the worker (a big hold on a
        big rig: more than a frame's work); the face shows the sliders until it ends."""
        return self._selecting is not None and self._selecting.is_alive()

    def wait_until_ready(self, timeout: float | None = None) -> bool:
        for worker in (self._preparing, self._selecting):
            if worker is not None:
                worker.join(timeout)
        return self.ready

    def _selection_work(self, settings: SolverSettings) -> float:
        """Roughly the floating-point work a solve with ``settings`` does first when their
        selection is new to the solver (its ``S^T L S`` and modes): 0 when it is not."""
        held = self.solver.settings.selection if self.solver.settings is not None else None
        if held is settings.selection or held == settings.selection:
            return 0.0
        m, k = self.model.n_targets, len(settings.selection.coordinates)
        return float(k) * m * m + float(m) ** 3

    def _prepare_selection(self, settings: SolverSettings, sliders, reference) -> None:
        """The new selection's first solve in the worker (what it leaves, the solver keeps):
        the next frame's solve with it costs a frame's."""

        def work() -> None:
            try:
                self.solver.configure(settings)
                self.solver.solve(sliders, reference)
            except (MemoryError, ValueError, np.linalg.LinAlgError) as error:
                self.failure = f"preparing the selection for attenuation failed: {error}"
            finally:
                if self.on_ready is not None:
                    self.on_ready()

        self._selecting = threading.Thread(target=work, name="selection", daemon=True)
        self._selecting.start()

    @property
    def current(self) -> PoseState:
        """The state as the playhead shows it: with an animation, the sliders its layers ask
        for at the frame and, engaged, its base there as the reference; else the state."""
        state = self.state
        animation = state.animation
        if animation is None:
            return state
        frame = animation.clamp(self.frame)
        if self._current is None or self._current[0] is not state or self._current[1] != frame:
            base = animation.base[frame]
            reference = base if state.engaged else None
            current = replace(state, sliders=animation.requested[frame], reference=reference)
            self._current = (state, frame, current, base)
        return self._current[2]

    @property
    def heat_reference(self) -> np.ndarray | None:
        """What the heat map measures motion from: the base at the playhead over a clip, the
        reference while engaged, else None (the neutral face)."""
        if self.state.animation is not None:
            self.current  # noqa: B018 (keeps the frame's rows, one object per frame)
            return self._current[3]
        return self.state.reference

    def applied(self) -> np.ndarray:
        """The weights the face shows: the sliders, corrected while attenuation is engaged."""
        state = self.state
        frame = self.frame if state.animation is not None else 0
        solved = self._solved_for
        if solved is not None and solved[0] is state and solved[1] == frame:
            return self._applied
        start = time.perf_counter()
        self._result = None
        current = self.current
        ready = self.ready  # read once: the worker may finish meanwhile
        if not state.engaged or not ready:  # preparing: unattenuated until it is done
            self._applied, self.policy = current.sliders, None
            if not ready:
                return self._applied  # solved again once ready
        elif state.animation is not None:
            self.policy = self.clip_settings(state)
            self.clip.update(state.animation, self.policy)
            self._applied = self.clip.applied(state.animation.clamp(self.frame))
        else:
            settings = self.solver_settings(state)
            work = self._selection_work(settings)
            if work and work > BACKGROUND_WORK:
                self._prepare_selection(settings, state.sliders, state.reference)
                self._applied, self.policy = current.sliders, None
                return self._applied  # solved again once it is done
            self.policy = self.solver.configure(settings)
            self._result = self.solver.solve(state.sliders, state.reference)
            self._applied = self._result.weights
        self.solve_seconds = time.perf_counter() - start
        self._solved_for = (state, frame)
        return self._applied

    def solver_settings(self, state: PoseState) -> SolverSettings:
        """What the solver solves with for ``state`` (engaged)."""
        # Ranges and the few-sliders term need a finite a (the GUI's slider never reaches inf; a
        # session file might): an infinite a holds the selection exactly without them.
        finite = state.alpha is None or bool(np.isfinite(state.alpha))
        free = np.ones(self.model.n_targets, dtype=bool)
        if state.free_mode == "used":
            if state.animation is not None:  # one rule for the whole clip
                animation = state.animation
                free = np.any(animation.requested != 0, axis=0) | np.any(
                    animation.base != 0, axis=0
                )
            else:
                free = (state.sliders != 0) | (state.reference != 0)
        if state.animation is not None:  # a capture holds only its columns' sliders
            held = own_file_sliders(state.animation.frames, self.model)
            if held is not None:
                free &= held
        if state.locked:
            free[list(state.locked)] = False
        return SolverSettings(
            state.selection,
            alpha=state.alpha,
            free=FREE_ALL if free.all() else tuple(np.flatnonzero(free).tolist()),
            bounds=state.bounds and finite,
            sparse=state.sparse if finite else 0.0,
        )

    def clip_settings(self, state: PoseState) -> SolverSettings:
        """:meth:`solver_settings` for a clip, the same value while what they follow from is
        the same (the clip solve keeps its frames while they are)."""
        follows = (
            state.selection, state.alpha, state.free_mode, state.locked, state.bounds,
            state.sparse, state.animation if state.free_mode == "used" else None,
            getattr(state.animation, "frames", None),  # the clip's file: what it can hold
        )  # fmt: skip
        if self._clip_settings is None or not all(
            a is b or (not isinstance(a, (Selection, Animation)) and a == b)
            for a, b in zip(follows, self._clip_settings[0], strict=True)
        ):
            settings = self.solver_settings(state)
            if self._clip_settings is not None and settings == self._clip_settings[1]:
                settings = self._clip_settings[1]  # the same value: the solved frames stay
            self._clip_settings = (follows, settings)
        return self._clip_settings[1]

    def clip_settings_now(self) -> SolverSettings:
        return self.clip_settings(self.state)

    @property
    def clip_file_sliders(self) -> np.ndarray | None:
        """(m,) the sliders the open clip's own file can hold (a capture's), or None."""
        animation = self.state.animation
        return None if animation is None else own_file_sliders(animation.frames, self.model)

    def clip_applied(self) -> np.ndarray:
        """(frames, m) the applied weights of every frame of the clip, engaged (as asked while
        the solvers are being prepared)."""
        if not self.ready:
            return self.state.animation.requested
        self.clip.update(self.state.animation, self.clip_settings(self.state))
        return self.clip.applied_all()

    @property
    def attenuating(self) -> bool:
        """Engaged, and the solvers ready (a big rig's preparation done)."""
        return self.state.engaged and self.ready

    @property
    def status(self) -> SolveStatus | None:
        """Why the last solve left the sliders as they are (None: not attenuating)."""
        if not self.attenuating:
            return None
        self.applied()
        if self.state.animation is not None:
            return self.clip.status
        return self._result.status

    @property
    def result(self) -> SolveResult | None:
        """The solve behind :meth:`applied` while engaged on a single pose, else None."""
        self.applied()
        return self._result

    @property
    def metrics(self) -> SolveMetrics | None:
        """The last solve's metrics while engaged and solved (computed on demand), else None."""
        if self.status is not SolveStatus.SOLVED:
            return None
        animation = self.state.animation
        if animation is not None:  # kept per frame: the panel asks every frame
            key = (self.state, animation.clamp(self.frame))
            if (
                self._metrics is None
                or self._metrics[0] is not key[0]
                or self._metrics[1] != key[1]
            ):
                self._metrics = (*key, self.clip.metrics(key[1]))
            return self._metrics[2]
        return self._result.metrics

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
        if self._rebased:  # the slider values, and over a clip its keys
            return replace(current, sliders=target.sliders, animation=target.animation)
        return target

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)
