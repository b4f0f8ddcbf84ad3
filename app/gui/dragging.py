"""The drag tool: grab a point of the face and drag it; the sliders follow.

Direct manipulation (:mod:`blendatten_core.manipulation`) in the posing tool.  A press on the
posed mesh grabs the vertex nearest the hit (:class:`Grab`); while the button is held, its handle
moves as the cursor does from the press: in the view plane through where the vertex was (the
depth is left to the rig, which a screen cannot ask for), or, after X, Y or Z, along that model
axis through it (by as much as the axis point nearest the cursor's ray moved; the same key again
frees it), as Blender's grab does.
Every mouse move solves from the weights at the press, so the pose depends on where the cursor
is, not on the path it took.  Pins always hold; the selection holds (with the document's ``a``)
while attenuation is engaged.

:class:`DragTool` keeps the solver (its rows stay factorised while a grab lasts) and the grab;
the app turns each move's weights into an edit (``state.set_pose``), one undo step per grab.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from blendatten_core import BlendshapeModel, Selection
from blendatten_core.manipulation import (
    PRIORS,
    DragTarget,
    ManipulationResult,
    ManipulationSettings,
    ManipulationSolver,
    mirrored_drags,
)

from ..camera import Camera
from . import state as edits
from .state import PoseState

AXES = "xyz"


@dataclass
class Grab:
    """One press-drag-release of the drag tool."""

    vertex: int
    start_point: np.ndarray  # (3,) where the vertex was at the press (model coordinates)
    start_weights: np.ndarray  # (m,) the applied weights at the press
    press_camera: Camera  # the view and the cursor at the press
    press_mouse: tuple[float, float]
    size: tuple[float, float]
    axis: int | None = None  # a model axis the handle is constrained to
    handle: np.ndarray | None = None  # where the cursor asks the vertex to go
    result: ManipulationResult | None = None  # the last move's solve
    drags: list[DragTarget] = field(default_factory=list)  # what it asked of the solver
    moved: bool = False  # whether the handle's present place has been solved for
    released: bool = False  # the button is up: the grab ends once its last place is solved
    #: the press's point on the plane (key None) or on each axis: fixed for the grab
    _press_points: dict = field(default_factory=dict)

    @property
    def reached(self) -> np.ndarray:
        """Where the vertex is now."""
        if self.result is None:
            return self.start_point
        return self.start_point + self.result.reached[0]

    @property
    def gap(self) -> float:
        """How far the vertex stays from the handle, along the directions that count."""
        return 0.0 if self.result is None else self.result.reach_errors[0]

    @cached_property
    def press_view(self) -> np.ndarray:
        """The press camera's rotation: its rows are the view plane's right and up, and its
        normal (towards the viewer)."""
        return self.press_camera.view_matrix()[:3, :3].copy()

    def target(self) -> DragTarget:
        displacement = self.handle - self.start_point
        if self.axis is not None:
            return DragTarget.along(self.vertex, displacement)
        return DragTarget.in_plane(
            self.vertex, displacement, self.press_view[0], self.press_view[1]
        )

    def handle_under(self, camera: Camera, mouse) -> np.ndarray | None:
        """Where the handle goes with the cursor at ``mouse``: the start point moved as the
        cursor's point on the plane (or the axis) moved since the press; None where the ray
        runs along the plane (or the axis)."""
        now = self._point(camera, mouse)
        if self.axis not in self._press_points:  # per constraint, once
            self._press_points[self.axis] = self._point(self.press_camera, self.press_mouse)
        then = self._press_points[self.axis]
        if now is None or then is None:
            return None
        return self.start_point + (now - then)

    def _point(self, camera: Camera, mouse) -> np.ndarray | None:
        """The point of the plane (or the axis) through the start point nearest the ray."""
        origin, direction = camera.ray(mouse[0], mouse[1], self.size[0], self.size[1])
        if self.axis is None:
            normal = self.press_view[2]
            facing = float(direction @ normal)
            if abs(facing) < 1e-9:
                return None
            return origin + float((self.start_point - origin) @ normal) / facing * direction
        # The axis point nearest the ray: minimise |start + s e - (origin + t d)| over s, t.
        axis = np.eye(3)[self.axis]
        across = float(axis @ direction)
        denominator = 1.0 - across**2
        if denominator < 1e-9:  # looking along the axis
            return None
        offset = self.start_point - origin
        s = (across * float(offset @ direction) - float(offset @ axis)) / denominator
        return self.start_point + s * axis


class DragTool:
    """The solver of the drag tool and the grab in progress (None between grabs)."""

    def __init__(self, model: BlendshapeModel):
        self.model = model
        self.solver = ManipulationSolver(model)
        self.grab: Grab | None = None
        self.solve_seconds = 0.0
        self._worker: threading.Thread | None = None
        self._failure: Exception | None = None  # the worker's, raised by the next solve
        self._found: tuple[Grab, float] | None = None  # find_alpha's answer
        self._searching = False  # find_alpha has not been answered yet
        #: called (in the worker) when a preparation ends: the window wakes to solve
        self.on_prepared = lambda: None
        #: The last grab and the sliders it set: its numbers are shown while the document
        #: still holds those sliders.
        self.last: tuple[np.ndarray, Grab] | None = None

    @staticmethod
    def settings(state: PoseState, dragged, prior: str = "local") -> ManipulationSettings:
        """What a grab of the ``dragged`` vertices solves with: the pins (not a dragged vertex,
        which would fight the cursor), the selection while engaged, the document's options
        (ranges, locks, few sliders) and the tool's prior (``PRIORS``' names)."""
        locality, used_cost = PRIORS[prior]
        return ManipulationSettings(
            pins=tuple(pin for pin in state.pins if pin not in dragged),
            held=state.selection if state.engaged else Selection(),
            alpha=state.alpha,
            bounds=state.bounds,
            locked=state.locked,
            sparse=state.sparse,
            locality=locality,
            used_cost=used_cost,
        )

    def drags(self, mirror: bool = False) -> list[DragTarget]:
        """What the grab asks of the solver: its vertex to the handle and, with ``mirror`` (the
        X-mirror habit), the vertex's mirror image by the mirrored displacement."""
        drags = [self.grab.target()]
        return mirrored_drags(self.model, drags)[0] if mirror else drags

    def begin(self, vertex: int, camera: Camera, mouse, size, applied: np.ndarray) -> Grab:
        """Grab ``vertex`` of the pose ``applied`` (what the face shows), the cursor at
        ``mouse`` in a view of ``size`` pixels."""
        model = self.model
        start = model.neutral[vertex] + model.selected_rows(3 * vertex + np.arange(3)) @ applied
        self.grab = Grab(
            vertex=int(vertex),
            start_point=start,
            start_weights=np.array(applied, dtype=np.float64),
            press_camera=camera,
            press_mouse=(float(mouse[0]), float(mouse[1])),
            size=(float(size[0]), float(size[1])),
            handle=start.copy(),
        )
        return self.grab

    def toggle_axis(self, axis: str) -> None:
        """Constrain the handle to a model axis; the same axis again frees it."""
        index = AXES.index(axis)
        grab = self.grab
        grab.axis = None if grab.axis == index else index
        grab.moved = False  # solve for the new constraint even if the cursor rests

    def follow(self, camera: Camera, mouse, state: PoseState, *, prior: str = "local",
               mirror: bool = False):  # fmt: skip
        """Move the handle with the cursor and solve (with the tool's ``prior`` and ``mirror``
        settings): the weights for the document, or None when there is nothing to show yet
        (the handle did not move, or the drag is being prepared: :attr:`preparing`)."""
        grab = self.grab
        handle = grab.handle_under(camera, mouse)
        if handle is None or (grab.moved and np.array_equal(handle, grab.handle)):
            return None
        if grab.result is None and np.array_equal(handle, grab.start_point):
            return None  # a press that has not moved yet asks for nothing
        grab.handle = handle
        return self.solve(state, prior=prior, mirror=mirror)

    def solve(self, state: PoseState, *, prior: str = "local", mirror: bool = False):
        """Solve for the handle where it is (once it moved): the weights, or None while the
        drag is being prepared.  A drag whose preparation is more than a frame's work (a new
        hold's ``S^T L S``, a big rig's factorisation) is prepared in a worker first: the
        window keeps drawing and taking input, and the handle's last place is solved once it
        is done."""
        grab = self.grab
        if self._failure is not None:
            failure, self._failure = self._failure, None
            raise failure
        grab.moved = False
        if self.preparing:
            return None
        start = time.perf_counter()
        drags = grab.drags = self.drags(mirror)
        self.solver.configure(self.settings(state, {drag.vertex for drag in drags}, prior))
        work = self.solver.preparation_work(grab.start_weights, drags)
        if work and work > edits.BACKGROUND_WORK:
            self._prepare(grab.start_weights, drags)
            return None
        grab.result = self.solver.solve(
            grab.start_weights, drags, compare=bool(state.engaged and state.selection)
        )
        grab.moved = True
        self.solve_seconds = time.perf_counter() - start
        return grab.result.weights

    @property
    def preparing(self) -> bool:
        """A drag is being prepared in the worker (the solver is its until it ends)."""
        return self._worker is not None and self._worker.is_alive()

    def _prepare(self, w_start: np.ndarray, drags: list[DragTarget]) -> None:
        self._in_worker(lambda: self.solver.prepare(w_start, drags))

    def find_alpha(self, grab: Grab, fraction: float) -> None:
        """In the worker: the ``a`` whose hold removes ``fraction`` of the held motion of the
        ``grab`` (a finished one, its pose shown), and the grab solved again with it; then
        :meth:`take_alpha` has them.  Dozens of solves, each its own factorisation: seconds on
        a big rig, which the window does not wait for."""

        def search() -> None:
            alpha = self.solver.alpha_removing(grab.start_weights, grab.drags, fraction)
            grab.result = self.solver.solve(grab.start_weights, grab.drags, compare=True)
            self._found = (grab, alpha)

        self._found, self._searching = None, True
        self._in_worker(search)

    def take_alpha(self) -> tuple[Grab, float] | None:
        """What :meth:`find_alpha` found, once (None: nothing, or still searching); its failure
        raised."""
        if not self._searching or self.preparing:
            return None
        self._searching = False
        if self._failure is not None:
            failure, self._failure = self._failure, None
            raise failure
        found, self._found = self._found, None
        return found

    def _in_worker(self, work) -> None:
        def run() -> None:
            try:
                work()
            except MemoryError:
                self._failure = ValueError("out of memory")
            except (ValueError, np.linalg.LinAlgError) as error:
                self._failure = error
            finally:
                self.on_prepared()

        self._worker = threading.Thread(target=run, name="drag solver", daemon=True)
        self._worker.start()

    def wait_until_prepared(self, timeout: float | None = None) -> bool:
        """Wait for the worker (tests, benchmarks); whether it is done."""
        if self._worker is not None:
            self._worker.join(timeout)
        return not self.preparing

    def finish(self, sliders: np.ndarray | None) -> None:
        """The grab is over; ``sliders`` are the document's sliders it left (None: it changed
        nothing)."""
        grab, self.grab = self.grab, None
        if grab is not None and grab.result is not None and sliders is not None:
            self.last = (sliders, grab)

    def last_grab(self, state: PoseState) -> Grab | None:
        """The grab in progress, else the last one while the document's sliders are the ones
        it set (its numbers still describe the pose)."""
        if self.grab is not None:
            return self.grab if self.grab.result is not None else None
        if self.last is not None and self.last[0] is state.sliders:
            return self.last[1]
        return None
