"""The posing tool itself, independent of how its window is made (see window.py).

A frame (:meth:`PosingApp.step`, called by the host between imgui's new frame and its render):
solve the document (the panels show the result), build the panels and handle the keyboard and the
viewport's mouse where imgui does not want them (edits replace the document), solve again for the
edits, and upload what changed to the scene; the host then draws the scene, imgui on top, and
swaps.  The app owns the document (:class:`~blendatten_app.gui.state.Posing` and the undo
history), the view settings (:class:`~blendatten_app.gui.view.ViewSettings`), the camera and the
actions; files live in :mod:`blendatten_app.gui.files`, the GL objects in
:mod:`blendatten_app.gui.scene`, the panels in :mod:`blendatten_app.gui.panels`.
"""

from __future__ import annotations

import collections
import sys
from dataclasses import replace

import numpy as np

from blendatten_core import BlendshapeModel, Selection
from blendatten_core.names import NameIndex, slider_groups
from blendatten_core.parts import static_part_vertices
from blendatten_core.solver import HOLD_SHARE, alpha_removing
from blendatten_core.units import UNIT_NAMES, USER_SET, from_mm, size_warning, to_mm

from ..camera import Camera, framed_points
from . import layout, panels
from . import state as edits
from .dragging import AXES, DragTool
from .files import Files
from .interface import Timings
from .scene import Scene
from .session import Source
from .shortcuts import SHORTCUTS, KeyPress
from .state import History, PoseState, Posing
from .transport import Transport
from .view import ViewSettings
from .viewport import Viewport
from .windows import WINDOWS

TITLE = "blendatten"
PROGRESS_INTERVAL = 0.1  # seconds between frames while a big rig is prepared (the progress bar)
IDLE_GAP = 0.25  # seconds: a frame after a longer wait follows a sleep, not a run of frames


class FrameRate:
    """Frames per second over the last run of frames drawn without a sleep between them."""

    def __init__(self, window: int = 30):
        self._seconds: collections.deque[float] = collections.deque(maxlen=window)

    def tick(self, seconds: float) -> None:
        """One frame, ``seconds`` after the one before."""
        if seconds > IDLE_GAP:
            self._seconds.clear()  # the window slept: the run starts again
        else:
            self._seconds.append(seconds)

    @property
    def per_second(self) -> float | None:
        total = sum(self._seconds)
        return len(self._seconds) / total if len(self._seconds) >= 2 and total > 0 else None


class PosingApp:
    """Everything the window shows and does, independent of how the window is made."""

    def __init__(
        self,
        ctx,
        model: BlendshapeModel,
        *,
        size=(1280, 800),
        title: str = "embedded face",
        samples: int = 0,
        source: Source | None = None,
        autosave: bool = False,
    ):
        self.ctx = ctx
        self.wake = lambda: None  # the host's: end the window's wait for input (any thread)
        self.engage_when_ready = False  # engaging was asked while the rig was being prepared
        self.posing = self._posing(model)
        self.history = History()
        self.drag_tool = self._drag_tool(model)
        self.scene = Scene(ctx, model, samples=samples)
        self.viewport = Viewport()
        self.size = size
        self.title = title
        self.message = ""
        self.error = ""  # shown in a popup until dismissed
        #: Keys pressed since the last frame, as the host saw their events (glfw's, a test's).
        self.key_presses: list[KeyPress] = []
        self._presses: list[KeyPress] = []  # this frame's
        self.should_exit = False
        self.show_uncorrected = False  # while Space is held
        self.last_picked: int | None = None
        self.dock = layout.DockLayout()
        #: The central node of the dock space: where the panels leave the 3D view free.
        self.view_rect: layout.Rect = ((0.0, 0.0), (float(size[0]), float(size[1])))
        self._cache: dict[str, tuple[tuple, object]] = {}
        self.camera = Camera(aspect=self.aspect)
        self.transport = Transport()
        self._press_sliders: np.ndarray | None = None  # over a clip: the sliders at a grab's press
        self.clip_rate = 30.0  # frames per second: new clips, and files that give none (asked)
        self.reframe = False  # frame the face again once the view's area has changed
        self.camera_restored = False  # the camera is a session's: no reframing
        self.frame_rate = FrameRate()
        self._alpha_share = HOLD_SHARE  # what the last "a for the hold" asked for
        self._problems_reported = 0  # of the look's problems, printed on stderr
        self._gesture = False  # a mouse button is down (the frames follow the hand)
        self._show(model)
        self.files = Files(self, source, autosave=autosave)

    # -- the frame ------------------------------------------------------------------------------

    def _posing(self, model: BlendshapeModel, state: PoseState | None = None) -> Posing:
        posing = Posing(model, state)
        posing.on_ready = lambda: self.wake()  # a frame at once when the preparation ends
        return posing

    def _drag_tool(self, model: BlendshapeModel) -> DragTool:
        tool = DragTool(model)
        tool.on_prepared = lambda: self.wake()  # a frame at once: the drag's place is solved
        return tool

    def step(self, imgui, implot) -> None:
        """One frame, between imgui's new_frame and render: solve (the panels show the result),
        panels and input, solve again for their edits, update the scene.  ``imgui`` and
        ``implot`` are the modules the host set up (their contexts are the host's)."""
        self._play()
        if self.posing.failure and not self.error:
            self.error, self.posing.failure = self.posing.failure, ""
        if self.engage_when_ready and self.posing.ready:
            self.engage_when_ready = False
            self.action_toggle_attenuation()
        self.solve()
        self.build_ui(imgui, implot)
        self.solve()
        posing = self.posing
        self.scene.update(
            posing.current, self.applied, self.view.shown(self.show_uncorrected),
            heat_reference=posing.heat_reference, policy=posing.policy,
        )  # fmt: skip

    def solve(self) -> None:
        """The applied weights of the document as it is (solved only when it changed)."""
        self.applied = self.posing.applied()

    def build_ui(self, imgui, implot) -> None:
        """Panels, shortcuts and viewport input for one frame."""
        io = imgui.get_io()
        self.frame_rate.tick(io.delta_time)
        self._gesture = any(io.mouse_down[button] for button in range(3))
        self.size = (io.display_size.x, io.display_size.y)
        self.camera = replace(self.camera, aspect=self.aspect)
        panels.menu_bar(self, imgui)
        panels.status_bar(self, imgui)
        self.view_rect = self.dock.space(imgui, WINDOWS)
        self.camera = replace(self.camera, shift=self.view_shift())
        if self.dock.view_resized:
            self.reframe, self.dock.view_resized = True, False
        if self.reframe and self.dock.built:
            # The panels' first layout, or a panel docked into the view (the Timeline): show
            # the face in what they leave free (a session's own camera stays).
            self.reframe = False
            if not self.camera_restored:
                self.frame("face")
        self._found_alpha()  # (a search the "for 90%" button started)
        for window in WINDOWS:
            window.build(self, imgui, implot, window.title)
        panels.dialogs(self, imgui)
        panels.error_popup(self, imgui)
        self.files.tick()
        # The keys pressed since the last frame, each with its own modifiers (the host posts
        # them: glfw's key events, or a test's).
        self._presses, self.key_presses = self.key_presses, []
        if not io.want_capture_keyboard:
            self._shortcuts()
        # Hold Space to see the pose the sliders ask for, without the correction.
        self.show_uncorrected = not io.want_capture_keyboard and imgui.is_key_down(imgui.Key.space)
        self._viewport_input(imgui, io)
        panels.viewport_overlay(self, imgui)

    def _viewport_input(self, imgui, io) -> None:
        # The split view shows two poses side by side: it navigates, it does not select.
        selecting = not (self.view.split and self.posing.state.engaged)
        viewport, scene, state = self.viewport, self.scene, self.posing.current
        if not selecting:
            viewport.box = None
        dragging = selecting and self.view.tool == "drag"
        grab = self.drag_tool.grab
        if grab is not None and not (dragging and io.mouse_down[0]):
            grab.released = True  # released, or the view stopped taking drags (the split view)
        if grab is not None and grab.released:
            self._settle_released_grab()
        grabbing = self.drag_tool.grab is not None
        if not io.want_capture_mouse or viewport.box is not None or grabbing:
            self.camera = viewport.navigate(
                io, self.camera, self.size, toward_cursor=self.view.zoom_to_mouse
            )
        if dragging:
            self._drag_input(imgui, io)
        elif selecting and (not io.want_capture_mouse or viewport.box is not None):
            view = self.view
            picked = viewport.select(
                io, imgui, self.camera, self.size, lambda: scene.positions, scene.renderer.picker,
                state.selection, state.new_axes, scene.renderer.depth_image,
                pickable=scene.renderer.pick_vertices,
                brush=(view.brush_radius, view.brush_strength) if view.brush else None,
            )  # fmt: skip
            if picked is not None:
                picked = self._holdable(picked, state.selection)
                before = set(state.selection.vertices.tolist())
                self.edit(edits.set_selection, picked, merge="brush" if view.brush else None)
                added = sorted(set(picked.vertices.tolist()) - before)
                self.last_picked = added[-1] if added else self.last_picked
        if not io.mouse_down[0] and self.drag_tool.grab is None:
            self.history.end_gesture()  # a drag or a brush stroke is over

    def _holdable(self, picked: Selection, selected: Selection) -> Selection:
        """A pick without what it newly took on parts no target moves (glasses, hair): nothing
        there can be held.  Says so in the status bar."""
        vertex = picked.coordinates // 3
        dropped = self._static_vertices[vertex] & ~np.isin(picked.coordinates, selected.coordinates)
        if not dropped.any():
            return picked
        hit = np.unique(vertex[dropped])
        parts = [part.name for part in self.posing.model.parts
                 if ((hit >= part.vertex_start) & (hit < part.vertex_stop)).any()]  # fmt: skip
        kept = Selection(picked.coordinates[~dropped], picked.weights[~dropped])
        rest = "; the rest is selected" if kept.vertices.size > selected.vertices.size else ""
        self.message = f"no target moves {', '.join(parts)}: nothing there can be held{rest}"
        return kept

    def _drag_input(self, imgui, io) -> None:
        """The drag tool: a press grabs the vertex under the cursor (Ctrl+click pins it),
        dragging moves it and the sliders follow, X/Y/Z constrain, Esc cancels."""
        tool = self.drag_tool
        mouse = (io.mouse_pos.x, io.mouse_pos.y)
        if tool.grab is not None and tool.grab.released:
            return  # waiting for its preparation: the cursor no longer moves it
        if tool.grab is None:
            if io.want_capture_mouse or io.key_alt or not imgui.is_mouse_clicked(0):
                return
            scene = self.scene
            ray = self.camera.ray(mouse[0], mouse[1], *self.size)
            hit = scene.renderer.picker.pick(*ray, scene.positions)
            if hit is None:
                return
            self.last_picked = hit.vertex
            if io.key_ctrl:
                pinned = hit.vertex not in self.posing.state.pins
                self.edit(edits.toggle_pin, hit.vertex)
                self.message = f"vertex {hit.vertex} {'pinned' if pinned else 'unpinned'}"
                return
            tool.begin(hit.vertex, self.camera, mouse, self.size, self.applied)
            self._press_sliders = self.posing.current.sliders.copy()
            return
        if any(press.key == "escape" for press in self._presses):
            self.cancel_grab()
            return
        for press in self._presses:
            if press.key in AXES and not (press.ctrl or press.shift or press.alt):
                tool.toggle_axis(press.key)
        try:
            view = self.view
            weights = tool.follow(self.camera, mouse, self.posing.current,
                                  prior=view.drag_prior, mirror=view.drag_mirror)  # fmt: skip
        except (ValueError, np.linalg.LinAlgError) as error:  # never lose the work to a solve
            self.cancel_grab()
            self.error = f"the drag could not be solved: {error}"
            return
        if weights is not None:
            self._set_drag_pose(weights, tool.grab, "grab")

    def _set_drag_pose(self, weights, grab, merge: str) -> None:
        """A drag's weights into the document (one step per ``merge`` gesture)."""
        if self.posing.state.animation is not None:
            # The drag starts from the applied weights; over a clip the sliders ask for
            # base + edit layer, so the drag's change is keyed on top of what they asked
            # for at the press (unchanged sliders stay unkeyed).
            weights = self._press_sliders + (weights - grab.start_weights)
        self.edit(edits.set_pose, weights, merge=merge)

    def _settle_released_grab(self) -> None:
        """A released grab ends with the pose at the handle's last place, solved: at once, or
        once the drag's preparation (in the worker) is done; Esc (or Ctrl+Z) meanwhile cancels
        it.  The release is never lost, and the undo step holds the pose shown."""
        tool = self.drag_tool
        if any(press.key == "escape" for press in self._presses):
            self.cancel_grab()
            return
        if tool.preparing:
            return
        view, grab = self.view, tool.grab
        try:
            weights = None
            if not grab.moved and not np.array_equal(grab.handle, grab.start_point):
                weights = tool.solve(self.posing.current, prior=view.drag_prior,
                                     mirror=view.drag_mirror)  # fmt: skip
        except (ValueError, np.linalg.LinAlgError) as error:
            self.cancel_grab()
            self.error = f"the drag could not be solved: {error}"
            return
        if tool.preparing:  # (the solve found more to prepare)
            return
        if weights is not None:
            self._set_drag_pose(weights, grab, "grab")
        self._end_grab()

    def _end_grab(self) -> None:
        grab = self.drag_tool.grab
        changed = grab is not None and grab.result is not None
        self.drag_tool.finish(self.posing.current.sliders if changed else None)
        self.history.end_gesture()

    def cancel_grab(self) -> None:
        """Drop the grab in progress and the pose it made (no undo step remains)."""
        if self.drag_tool.grab is None:
            return
        if self.drag_tool.grab.result is not None:
            self.posing.state = self.history.cancel_gesture(self.posing.state)
        self.drag_tool.finish(None)
        self.message = "drag cancelled"

    def _shortcuts(self) -> None:
        for press in self._presses:
            grabbing = self.drag_tool.grab is not None
            for shortcut in SHORTCUTS:
                if grabbing and shortcut.action != "undo":
                    continue  # a drag takes the keys (X, Y, Z, Esc); Ctrl+Z cancels it
                if shortcut.matches(press):
                    getattr(self, f"action_{shortcut.action}")(*shortcut.arguments)

    def wake_in(self) -> float | None:
        """Seconds until a frame is needed with no input: the clip's next frame while it plays,
        the next autosave; None when nothing will change until the user does something (the
        window then sleeps)."""
        busy = not self.posing.ready or self.drag_tool.preparing
        waits = [self.files.wake_in(), PROGRESS_INTERVAL if busy else None]
        animation = self.posing.state.animation
        if self.transport.playing and animation is not None:
            waits.append(self.transport.seconds_to_next_frame(animation))
        waits = [wait for wait in waits if wait is not None]
        return min(waits) if waits else None

    def draw(self, framebuffer, framebuffer_size) -> None:
        """The 3D view into the host's framebuffer (before imgui draws over it)."""
        scale = framebuffer_size[0] / max(self.size[0], 1)
        left, right = self.free_span()
        self.scene.draw(
            framebuffer, framebuffer_size, self.camera, self.view.shown(self.show_uncorrected),
            engaged=self.posing.state.engaged, view_span=(left * scale, right * scale),
        )  # fmt: skip
        problems = self.look_problems
        for problem in problems[self._problems_reported :]:  # once each, as they are found
            print(f"warning: {problem}", file=sys.stderr)
        self._problems_reported = len(problems)

    def after_draw(self, framebuffer, framebuffer_size) -> None:
        """Work that needs the finished frame (a requested screenshot)."""
        self.files.after_draw(lambda: self.scene.screenshot(framebuffer, framebuffer_size))

    def free_rect(self) -> layout.Rect:
        """The part of the window the panels leave free (the dock space's central node), or the
        whole window when they leave almost nothing."""
        (x0, y0), (x1, y1) = self.view_rect
        width, height = self.size
        if x1 - x0 > width / 4 and y1 - y0 > height / 4:
            return (x0, y0), (x1, y1)
        return (0.0, 0.0), (float(width), float(height))

    def view_shift(self) -> tuple[float, float]:
        """The centre of the free view in normalised device coordinates of the window: the
        camera's lens shift."""
        (x0, y0), (x1, y1) = self.free_rect()
        width, height = self.size
        return ((x0 + x1) / max(width, 1) - 1.0, 1.0 - (y0 + y1) / max(height, 1))

    def view_fraction(self) -> tuple[float, float]:
        """How much of the window's width and height the free view takes."""
        (x0, y0), (x1, y1) = self.free_rect()
        return ((x1 - x0) / max(self.size[0], 1), (y1 - y0) / max(self.size[1], 1))

    def free_span(self) -> tuple[float, float]:
        """The horizontal span of the free view (the split view halves it)."""
        (x0, _), (x1, _) = self.free_rect()
        return x0, x1

    # -- what the panels read besides the document (see interface.PanelApp) ---------------------

    @property
    def timings(self) -> Timings:
        """The last frame's blend, where poses are blended, the last drag's solve."""
        renderer = self.scene.renderer
        # Else the window sleeps between frames, drawing only when something changes.
        moving = self._gesture or self.transport.playing or not self.posing.ready
        return Timings(
            self.scene.blend_seconds, renderer.pose_device, renderer.pose_device_reason,
            self.drag_tool.solve_seconds, self.frame_rate.per_second if moving else None,
        )  # fmt: skip

    def shown_positions(self, vertices) -> np.ndarray:
        """Where the 3D view draws ``vertices`` now (the corrected pose), float32 (k, 3)."""
        return self.scene.renderer.vertex_positions(vertices)

    @property
    def look_problems(self) -> list[str]:
        return self.scene.renderer.look_problems

    @property
    def heat_scale(self) -> float | None:
        """The motion the heat map's hottest colour stands for (model units), None while no
        heat map is shown."""
        return self.scene.heat_scale if self.view.heat_map and self.scene.heat_scale else None

    @property
    def grab(self):
        """The drag tool's grab in progress (a dragging.Grab), or None."""
        return self.drag_tool.grab

    @property
    def drag_preparing(self) -> bool:
        """The drag tool's worker is preparing a drag (a new hold on a big rig)."""
        return self.drag_tool.preparing

    def last_grab(self):
        """The drag tool's last grab, while the document still shows its result."""
        return self.drag_tool.last_grab(self.posing.current)

    @property
    def selection_box(self):
        """The box being dragged out in the view to select (a viewport.BoxDrag), or None."""
        return self.viewport.box

    def cached(self, name: str, key: tuple, compute):
        """``compute()``, recomputed only when the objects in ``key`` change (by identity)."""
        entry = self._cache.get(name)
        if (
            entry is None
            or len(entry[0]) != len(key)
            or any(a is not b for a, b in zip(entry[0], key, strict=True))
        ):
            entry = self._cache[name] = (key, compute())
        return entry[1]

    def dismiss_error(self) -> None:
        self.error = ""

    def release(self) -> None:
        self.scene.release()

    # -- the document ---------------------------------------------------------------------------

    def edit(self, function, *args, merge: str | None = None, **kwargs) -> None:
        """Replace the document by ``function(state, ...)``, as one undo step.  ``merge`` names a
        continuous gesture (a slider drag, a brush stroke) whose frames form one step.

        Over a clip the function sees the state as the playhead shows it, and the sliders it
        moves are keyed on the edit layer at that frame (with the transport's interpolation)."""
        previous, shown = self.posing.state, self.posing.current
        new = function(shown, *args, **kwargs)
        if new is shown:
            return
        if previous.animation is not None and new.animation is not None:
            new = self._over_clip(previous, shown, new)
            changed = new.animation is not previous.animation
        elif previous.animation is not None or new.animation is not None:
            changed = True  # a clip opened or closed
        else:
            changed = new.sliders is not previous.sliders and not np.array_equal(
                new.sliders, previous.sliders
            )
        self.history.record(previous, merge, sliders_changed=changed)
        self.posing.state = new

    def _over_clip(self, previous: PoseState, shown: PoseState, new: PoseState) -> PoseState:
        """An edit of the frame the playhead shows, as a state of the clip: the sliders it
        moved keyed at that frame; engaged or not as it says (the reference is the base)."""
        animation = new.animation
        if animation is shown.animation:
            moved = np.flatnonzero(new.sliders != shown.sliders)
            if moved.size:
                frame = animation.clamp(self.posing.frame)
                interpolation = self.transport.interpolation
                animation = animation.keyed(moved, frame, new.sliders[moved], interpolation)
        reference = None
        if new.reference is not None:
            reference = previous.reference if previous.reference is not None else new.reference
        return replace(new, sliders=previous.sliders, reference=reference, animation=animation)

    def set_model(
        self, model: BlendshapeModel, source: Source, state: PoseState | None = None
    ) -> None:
        """Show another model: a new document (and history) around it."""
        self.posing = self._posing(model, state)
        self.engage_when_ready = False
        self.history = History()
        self.drag_tool = self._drag_tool(model)
        self.scene.set_model(model)
        self._problems_reported = 0
        self.last_picked = None
        self._show(model)
        self.files.model_replaced(source)

    def _show(self, model: BlendshapeModel) -> None:
        """View settings for a newly shown model: its units and up axis, every part shown,
        lash-like parts not pickable, the face framed from the front."""
        self.groups = slider_groups(model.names)
        self._static_vertices = static_part_vertices(model)[0]
        self.twins = NameIndex(model.names).mirror_map()
        self.view = ViewSettings.for_model(model)
        self.scene.set_parts(self.view.part_visible, self.view.part_pickable)
        self.applied = self.posing.applied()
        self.camera = replace(self.camera, up=model.up, yaw=0.0, pitch=0.0)
        self.frame("face")
        self.reframe, self.camera_restored = True, False  # again once the panels are laid out

    # -- the view -------------------------------------------------------------------------------

    def set_view(self, **changes) -> None:
        """Change how the model is shown (not undoable): see :class:`ViewSettings`."""
        old, self.view = self.view, replace(self.view, **changes)
        if (old.part_visible, old.part_pickable) != (self.view.part_visible,
                                                     self.view.part_pickable):  # fmt: skip
            self.scene.set_parts(self.view.part_visible, self.view.part_pickable)

    def restore_view(self, camera: dict, view: dict) -> None:
        """A session's camera and view fields, already checked by ``session_state``."""
        self.camera = replace(self.camera, **camera)
        self.camera_restored = True
        changes = {key: view[key] for key in ("wireframe", "heat_map", "shading")}
        if "part_visible" in view:
            changes["part_visible"] = tuple(view["part_visible"])
            changes["part_pickable"] = tuple(view["part_pickable"])
        self.set_view(**changes)
        self.posing.frame = view.get("playhead", 0)

    def set_units(self, units: str) -> None:
        """Say what the model's lengths are (a key of blendatten_core.units.UNITS)."""
        if units == self.view.units:
            return
        self.set_view(units=units, units_source=USER_SET)
        self.files.source = replace(self.files.source, units=units)
        self.message = f"lengths are now read as {UNIT_NAMES[units]}"

    def set_up_axis(self, up: str) -> None:
        if up != self.camera.up:
            self.camera = replace(self.camera, up=up)
            self.frame("face")

    def set_part(self, index: int, *, visible: bool | None = None, pickable: bool | None = None):
        shown, picked = list(self.view.part_visible), list(self.view.part_pickable)
        if visible is not None:
            shown[index] = visible
        if pickable is not None:
            picked[index] = pickable
        self.set_view(part_visible=tuple(shown), part_pickable=tuple(picked))

    @property
    def size_warning(self) -> str:
        """The status bar's line when the face is not a face's size in the view's unit (a glTF
        head 1.9 m across that meant decimetres), unless the user chose the unit."""
        if self.view.units_source == USER_SET:
            return ""
        span = self.posing.model.moved_span
        return size_warning(span, self.view.units, "set the View panel's length unit to {}")

    def to_mm(self, length):
        """A model-unit length in millimetres, in the units the view uses."""
        return to_mm(length, self.view.units)

    def from_mm(self, millimetres):
        return from_mm(millimetres, self.view.units)

    @property
    def aspect(self) -> float:
        return self.size[0] / max(self.size[1], 1)

    def frame(self, which: str) -> None:
        """Move the camera to show the face, everything, or the selection (camera.FRAMES),
        keeping its direction."""
        points = framed_points(
            self.posing.model, self.scene.positions, which, self.posing.state.selection
        )
        self.camera = self.camera.framing_points(points, visible=self.view_fraction())

    # -- actions (shortcuts.SHORTCUTS binds keys to the action_* methods) ----------------------

    # -- the clip (see timeline.py) --------------------------------------------------------------

    def _play(self) -> None:
        """Move the playhead with the clock while playing."""
        animation = self.posing.state.animation
        if animation is None:
            self.transport.pause()
        elif self.transport.playing:
            self.posing.frame = self.transport.frame_now(animation)

    def set_frame(self, frame: int) -> None:
        """Move the playhead (not undoable, like the camera)."""
        animation = self.posing.state.animation
        if animation is not None:
            self.posing.frame = animation.clamp(frame)
            self.transport.seek(self.posing.frame)

    def open_clip(self, animation) -> None:
        """Edit ``animation`` (a blendatten_core.timeline.Animation) from its first frame."""
        self.transport.pause()
        self.edit(edits.set_animation, animation)
        self.posing.frame = 0
        self.message = f"opened {animation.name}: {animation.frame_count} frames"
        notes = getattr(animation.frames, "notes", ())  # what reading its file said
        if notes:
            self.message += "; " + "; ".join(notes)

    def _clip(self):
        animation = self.posing.state.animation
        if animation is None:
            self.message = "open a clip first (Animation menu: New clip, Open clip...)"
        return animation

    def action_new_clip(self) -> None:
        from blendatten_core.timeline import Animation

        self.open_clip(Animation.new(self.posing.model, rate=self.clip_rate))

    def action_close_clip(self) -> None:
        if self._clip() is not None:
            self.transport.pause()
            posing = self.posing
            self.edit(edits.close_animation, posing.current.sliders, posing.heat_reference)
            self.message = "closed the clip: the playhead's pose stays"

    def action_play(self) -> None:
        """Play or pause."""
        animation = self._clip()
        if animation is None:
            return
        if self.transport.playing:
            self.transport.pause()
        else:
            self.transport.play(animation.clamp(self.posing.frame), animation)

    def action_step_frame(self, step: int) -> None:
        animation = self._clip()
        if animation is not None:
            self.transport.pause()
            self.set_frame(animation.clamp(self.posing.frame) + step)

    def action_first_frame(self) -> None:
        if self._clip() is not None:
            self.set_frame(0)

    def action_last_frame(self) -> None:
        animation = self._clip()
        if animation is not None:
            self.set_frame(animation.frame_count - 1)

    def _keyed_sliders(self, which: str) -> list[int]:
        """The sliders a key action acts on: the chosen ones, or all (also when none is
        chosen)."""
        chosen = self.view.chosen_sliders
        if which == "all" or not chosen:
            return list(range(self.posing.model.n_targets))
        return list(chosen)

    def action_step_key(self, step: int) -> None:
        """To the next (step 1) or previous (-1) key of the chosen sliders (of any slider when
        none is chosen)."""
        animation = self._clip()
        if animation is None:
            return
        self.transport.pause()
        keys = animation.edit.key_frames(self.view.chosen_sliders or None)
        frame = animation.clamp(self.posing.frame)
        ahead = keys[keys > frame] if step > 0 else keys[keys < frame][::-1]
        if ahead.size:
            self.set_frame(int(ahead[0]))
        else:
            self.message = "no key further that way"

    def action_key(self, which: str) -> None:
        """Key the chosen (or all) sliders at the playhead, holding what they ask for now."""
        animation = self._clip()
        if animation is None:
            return
        sliders = self._keyed_sliders(which)
        frame = animation.clamp(self.posing.frame)
        self.edit(edits.key_sliders, sliders, frame, self.transport.interpolation)
        self.message = f"keyed {len(sliders)} sliders at frame {frame}"

    def action_delete_keys(self, which: str) -> None:
        animation = self._clip()
        if animation is None:
            return
        frame = animation.clamp(self.posing.frame)
        before = animation.edit.key_count
        self.edit(edits.delete_keys, self._keyed_sliders(which), frame)
        removed = before - self.posing.state.animation.edit.key_count
        self.message = f"deleted {removed} keys at frame {frame}"

    def action_merge_layers(self) -> None:
        """The edit layer becomes part of the base (what the held points follow from now)."""
        animation = self._clip()
        if animation is not None:
            self.edit(edits.set_animation, animation.merged())
            self.message = "merged the edit layer into the base"

    def action_clear_edit_layer(self) -> None:
        from blendatten_core.timeline import EditLayer

        animation = self._clip()
        if animation is not None:
            self.edit(edits.set_animation, animation.with_edit(EditLayer()))

    def action_undo(self) -> None:
        if self.drag_tool.grab is not None:  # undo during a drag undoes the drag
            self.cancel_grab()
            return
        self.posing.state = self.history.undo(self.posing.state)

    def action_redo(self) -> None:
        self.posing.state = self.history.redo(self.posing.state)

    def action_toggle_attenuation(self) -> None:
        applied = self.posing.applied()
        if self.posing.state.engaged and self.posing.state.animation is not None:
            self.edit(edits.bake_correction, self.posing.clip_applied())
            self.message = "released: the corrected sliders are keyed at every frame"
        elif self.posing.state.engaged:
            self.edit(edits.release, applied, self.posing.model)
            self.message = "released: the corrected weights are now the sliders"
        elif not self.posing.state.selection:
            self.message = "select the points to hold before engaging"
        elif not self.posing.ready:
            self.engage_when_ready = True
            self.message = "attenuation engages once the rig is prepared (the status bar)"
        else:
            self.edit(edits.engage, applied)
            self.message = (
                "engaged: the edit layer is corrected at every frame to hold the selection "
                "to the base"
                if self.posing.state.animation is not None
                else "engaged: slider moves are corrected to hold the selection"
            )

    def set_alpha_for_hold(self, fraction: float = HOLD_SHARE) -> None:
        """Set ``a`` to remove ``fraction`` of the selected motion of the present move: the
        last drag's, solved again with it, while the face shows that drag; else the sliders'
        move from the reference (at the playhead, over a clip).  One undo step."""
        posing = self.posing
        current = posing.current
        if not current.engaged or not current.selection:
            self.message = "engage with points selected: a is the weight of their hold"
            return
        if not posing.ready or self.drag_tool.preparing:
            self.message = "a for the hold is found once the rig is prepared (the status bar)"
            return
        grab = self.last_grab()
        if grab is not None and grab.result.held_motion_unheld:
            self.drag_tool.find_alpha(grab, fraction)  # in the worker: see _found_alpha
            self._alpha_share = fraction
            self.message = f"finding the a that removes {100 * fraction:g}% of the drag's motion"
            return
        try:
            solver = posing.solver
            solver.configure(posing.solver_settings(posing.state))
            alpha = alpha_removing(solver, current.sliders, current.reference, fraction)
            metrics = solver.solve(current.sliders, current.reference).metrics
        except (ValueError, np.linalg.LinAlgError) as error:
            self.error = f"no a could be found for the hold: {error}"
            return
        self.edit(edits.set_alpha, alpha)
        self._say_alpha_found(alpha, metrics.selected_motion_removed, fraction)

    def _found_alpha(self) -> None:
        """The drag tool's search for the a of the last drag's hold has ended: the a and the
        drag solved with it, one undo step."""
        try:
            found = self.drag_tool.take_alpha()
        except (ValueError, np.linalg.LinAlgError) as error:
            self.error = f"no a could be found for the hold: {error}"
            return
        if found is None:
            return
        grab, alpha = found
        result = grab.result
        self.edit(edits.set_alpha, alpha, merge="alpha for the hold")
        self._set_drag_pose(result.weights, grab, "alpha for the hold")
        self.history.end_gesture()
        self.drag_tool.last = (self.posing.current.sliders, grab)
        removed = 1.0 - result.held_motion / result.held_motion_unheld
        self._say_alpha_found(alpha, removed, self._alpha_share)

    def _say_alpha_found(self, alpha: float, removed: float, fraction: float) -> None:
        if removed < fraction * (1.0 - 1e-6):
            self.message = (f"no a removes {100 * fraction:g}% of this move's selected motion "
                            f"within the slider ranges: a = {alpha:.4g} removes "
                            f"{100 * removed:.0f}%")  # fmt: skip
        else:
            self.message = f"a = {alpha:.4g} removes {100 * removed:.0f}% of the selected motion"

    def action_frame_selection(self) -> None:
        self.frame("selection")  # the face when nothing is selected

    def action_frame_all(self) -> None:
        self.frame("all")

    def action_frame_face(self) -> None:
        self.frame("face")

    def action_view(self, view: str) -> None:
        """A named view (camera.VIEWS), keeping the target and the distance."""
        self.camera = self.camera.with_view(view)

    def action_tool(self, tool: str) -> None:
        """Make ``tool`` (view.TOOLS) what a press in the 3D view does; again: back to select."""
        self.cancel_grab()
        self.set_view(tool="select" if self.view.tool == tool else tool)

    def action_clear_pins(self) -> None:
        self.edit(edits.set_pins, ())

    def action_toggle(self, setting: str) -> None:
        """Turn a view setting (a bool of ViewSettings) on or off."""
        self.set_view(**{setting: not getattr(self.view, setting)})

    def action_mirror_pose(self) -> None:
        paired = sum(twin is not None and twin != i for i, twin in enumerate(self.twins))
        if not paired:
            self.message = "no left/right slider pairs in this rig's names"
            return
        self.edit(edits.mirror_pose, self.posing.model, self.twins)
        self.message = f"mirrored the pose ({paired // 2} left/right pairs swapped)"

    def action_toggle_axis(self, axis: str) -> None:
        """Hold (or stop holding) ``axis`` of newly selected vertices."""
        self.edit(edits.toggle_new_axis, axis)

    def _selection_edit(self, change) -> None:
        try:
            self.edit(edits.set_selection, change(self.posing.state.selection))
        except ValueError as error:  # e.g. a model without triangles cannot grow
            self.message = str(error)

    def action_grow_selection(self) -> None:
        self._selection_edit(lambda s: s.grow(self.posing.model))

    def action_shrink_selection(self) -> None:
        self._selection_edit(lambda s: s.shrink(self.posing.model))

    def action_mirror_selection(self) -> None:
        mirrored, unmatched = self.posing.state.selection.mirror(self.posing.model)
        self.edit(edits.set_selection, mirrored)
        self.message = (
            f"{unmatched.size} selected vertices have no mirror image"
            if unmatched.size
            else "mirrored"
        )

    def action_invert_selection(self) -> None:
        self._selection_edit(
            lambda s: s.invert(self.posing.model.n_vertices, self.posing.state.new_axes)
        )

    def action_clear_selection(self) -> None:
        self.edit(edits.set_selection, Selection())

    def pose_pair(self, first: int, second: int) -> None:
        """Show two targets together at full weight (the others at rest): how they interfere."""
        model = self.posing.model

        def pair(state):
            sliders = np.clip(np.zeros(model.n_targets), model.ranges[:, 0], model.ranges[:, 1])
            sliders[[first, second]] = model.ranges[[first, second], 1]
            return replace(state, sliders=sliders)

        self.edit(pair)
        self.message = f"posed {model.names[first]} with {model.names[second]}"

    def action_save_session(self) -> None:
        self.files.save_session()

    def action_open_model(self) -> None:
        self.files.ask_path("Open model", "", self.files.open_model)

    def action_quit(self) -> None:
        self.request_quit()

    def request_quit(self) -> None:
        """Quit, asking first when there are unsaved changes."""
        self.files.ask_before("quit", self._quit)

    def _quit(self) -> None:
        self.files.discarded = True  # the work was saved, or the user chose to drop it
        self.should_exit = True
