"""The posing tool itself, independent of how its window is made (see window.py).

Frame order: poll events, feed imgui, build the panels (edits replace the state), handle the
keyboard shortcuts and the viewport's mouse when imgui does not want them, solve and re-blend
only if the state changed, draw the scene (which sets its own GL state), draw imgui, swap.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from blendatten_core import BlendshapeModel, Selection
from blendatten_core.names import NameIndex
from blendatten_core.units import UNIT_NAMES, from_mm, to_mm

from ..camera import Camera, framed_points
from ..images import save_png
from ..renderer import OffscreenTarget, Renderer, RenderOptions
from . import panels
from . import state as edits
from .autosave import Autosave, Orphan, find_orphans
from .session import (
    Source,
    check_session_model,
    read_session_file,
    remember_recent,
    session_json,
    session_source,
    session_state,
    write_session,
)
from .shortcuts import SHORTCUTS
from .state import History, PoseState, Posing
from .viewport import Viewport

TITLE = "blendatten"


@dataclass(frozen=True)
class Question:
    """Unsaved work is about to be replaced or dropped ("quit", "open face.glb"): the user
    answers save / discard / cancel first."""

    verb: str
    proceed: Callable[[], object]


#: The brush's default radius, as a fraction of the face (the region the targets move): about
#: 8 mm on a 20 cm face, an eyelid's width.
BRUSH_FACE_FRACTION = 0.04
#: Parts whose names say they are shells over the skin (eyelashes, brows as cards, eyebrows
#: hair, tear lines): not pickable by default, so clicks reach the skin under them.
OVERLAY_PART_WORDS = ("lash", "brow_hair", "eyebrowhair", "tear", "cornea", "occlusion")


def default_brush_radius_mm(model: BlendshapeModel) -> float:
    return float(model.to_mm(BRUSH_FACE_FRACTION * model.moved_span))


def is_overlay_part(name: str) -> bool:
    lowered = name.lower().replace("-", "_")
    return any(word in lowered for word in OVERLAY_PART_WORDS)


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
        self.samples = samples  # multisampling of the 3D view (0: none)
        self._multisampled: OffscreenTarget | None = None
        self.source = source or Source()
        self.session_path: Path | None = None
        self.posing = Posing(model)
        self.history = History()
        self.saved_state = self.posing.state  # unsaved changes: the state is not this one
        self.autosave = Autosave(self.posing.state) if autosave else None
        #: Autosaves of runs that did not end cleanly, offered one at a time (each claimed).
        self.orphans: list[Orphan] = []
        #: Unsaved work is about to be replaced or dropped: the question asked first.
        self.question: Question | None = None
        #: The user chose to drop the unsaved work (quit without saving).
        self.discarded = False
        #: Files dropped while a question was open, opened once it is answered.
        self.pending_drops: list[str] = []
        self.warning = ""  # a problem that protects nothing until fixed (autosave failing)
        self.should_exit = False
        self.prompt: tuple[str, str, object] | None = None  # (title, path text, action(path))
        self.pending_screenshot: Path | None = None
        self.renderer = Renderer(ctx, model)
        # The uncorrected pose, for the split view and the ghost (made when first needed).
        self._uncorrected: Renderer | None = None
        self._uncorrected_for: tuple | None = None  # the sliders and heat reference it shows
        self._uncorrected_scale = 0.0
        self.split = False
        self.ghost = False
        self.show_uncorrected = False  # while the key is held
        self.show_interference = False
        self.viewport = Viewport()
        self.size = size
        self.title = title
        self.groups = panels.slider_groups(model.names)
        self.twins = NameIndex(model.names).mirror_map()
        self.filter_text = ""
        self.options = RenderOptions()
        self.show_help = False
        self.message = ""
        self.error = ""
        self.last_picked: int | None = None
        self.blend_seconds = 0.0
        self._shown: tuple | None = None
        self._rest = np.zeros(model.n_targets)  # the heat map's reference when not engaged
        self.camera = Camera(aspect=self.aspect)
        self._adopt_model_view(model)
        #: Screen rectangles of named widgets from the last frame (for scripts and tests).
        self.item_rects: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {}
        self.window_rects: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {}
        self._cache: dict[str, tuple[tuple, object]] = {}

    def remember_window(self, name: str, imgui) -> None:
        position, size = imgui.get_window_pos(), imgui.get_window_size()
        self.window_rects[name] = (
            (position.x, position.y),
            (position.x + size.x, position.y + size.y),
        )

    def free_span(self) -> tuple[float, float]:
        """The horizontal span of the window that the panels leave free (for the split view)."""
        width = self.size[0]
        left, right = 0.0, width
        for (x0, _), (x1, _) in self.window_rects.values():
            if x0 < width / 3 and x1 < width / 2:
                left = max(left, x1)
            elif x1 > 2 * width / 3 and x0 > width / 2:
                right = min(right, x0)
        return (left, right) if right - left > width / 4 else (0.0, width)

    def remember_item(self, name: str, imgui, *, width: float | None = None) -> None:
        """Keep the last item's screen rectangle (its first ``width`` pixels, if given)."""
        low, high = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        right = high.x if width is None else low.x + width
        self.item_rects[name] = ((low.x, low.y), (right, high.y))

    # -- edits and actions ------------------------------------------------------------------------

    def edit(self, function, *args, merge: str | None = None, **kwargs) -> None:
        """Replace the state by ``function(state, ...)``, as one undo step.  ``merge`` names a
        continuous gesture (a slider drag, a brush stroke) whose frames form one step."""
        previous = self.posing.state
        new = function(previous, *args, **kwargs)
        if new is previous:
            return
        changed = new.sliders is not previous.sliders and not np.array_equal(
            new.sliders, previous.sliders
        )
        self.history.record(previous, merge, sliders_changed=changed)
        self.posing.state = new

    def action_undo(self) -> None:
        self.posing.state = self.history.undo(self.posing.state)

    def action_redo(self) -> None:
        self.posing.state = self.history.redo(self.posing.state)

    def action_toggle_attenuation(self) -> None:
        applied = self.posing.applied()
        if self.posing.state.engaged:
            self.edit(edits.release, applied, self.posing.model)
            self.message = "released: the corrected weights are now the sliders"
        elif not self.posing.state.selection:
            self.message = "select the points to hold before engaging"
        else:
            self.edit(edits.engage, applied)
            self.message = "engaged: slider moves are corrected to hold the selection"

    @property
    def aspect(self) -> float:
        return self.size[0] / max(self.size[1], 1)

    def frame(self, which: str) -> None:
        """Move the camera to show the face, everything, or the selection (camera.FRAMES),
        keeping its direction."""
        points = framed_points(
            self.posing.model, self.renderer.positions, which, self.posing.state.selection
        )
        self.camera = self.camera.framing_points(points)

    def action_frame_selection(self) -> None:
        self.frame("selection")  # the face when nothing is selected

    def action_frame_all(self) -> None:
        self.frame("all")

    def action_frame_face(self) -> None:
        self.frame("face")

    # -- what the model is: units, up axis, parts ---------------------------------------------

    def _adopt_model_view(self, model: BlendshapeModel) -> None:
        """View settings for a newly shown model: its units and up axis, every part shown,
        lash-like parts not pickable, the face framed from the front."""
        self.units = model.units
        self.units_source = model.units_source
        self.viewport.brush_radius = model.from_mm(default_brush_radius_mm(model))
        self.part_visible = [True] * len(model.parts)
        self.part_pickable = [not is_overlay_part(part.name) for part in model.parts]
        self.renderer.set_parts(self.part_visible, self.part_pickable)
        self.camera = replace(self.camera, up=model.up, yaw=0.0, pitch=0.0)
        self.frame("face")

    def set_units(self, units: str) -> None:
        """Say what the model's lengths are (a key of blendatten_core.units.UNITS)."""
        if units == self.units:
            return
        self.units, self.units_source = units, "set by the user"
        self.source = replace(self.source, units=units)
        model = self.posing.model.with_units(units, "set by the user")
        self.viewport.brush_radius = model.from_mm(default_brush_radius_mm(model))
        self.message = f"lengths are now read as {UNIT_NAMES[units]}"

    def set_up_axis(self, up: str) -> None:
        if up != self.camera.up:
            self.camera = replace(self.camera, up=up)
            self.frame("face")

    def set_part(self, index: int, *, visible: bool | None = None, pickable: bool | None = None):
        if visible is not None:
            self.part_visible[index] = visible
        if pickable is not None:
            self.part_pickable[index] = pickable
        self._upload_parts()

    def _upload_parts(self) -> None:
        for renderer in (self.renderer, self._uncorrected):
            if renderer is not None:
                renderer.set_parts(self.part_visible, self.part_pickable)

    def to_mm(self, length):
        """A model-unit length in millimetres, in the units the view uses."""
        return to_mm(length, self.units)

    def from_mm(self, millimetres):
        return from_mm(millimetres, self.units)

    def action_mirror_pose(self) -> None:
        paired = sum(twin is not None and twin != i for i, twin in enumerate(self.twins))
        if not paired:
            self.message = "no left/right slider pairs in this rig's names"
            return
        self.edit(edits.mirror_pose, self.posing.model, self.twins)
        self.message = f"mirrored the pose ({paired // 2} left/right pairs swapped)"

    def action_view(self, view: str) -> None:
        """A named view (camera.VIEWS), keeping the target and the distance."""
        self.camera = self.camera.with_view(view)

    def action_toggle_wireframe(self) -> None:
        self.options = replace(self.options, wireframe=not self.options.wireframe)

    def action_toggle_heat_map(self) -> None:
        self.options = replace(self.options, heat_map=not self.options.heat_map)
        self._shown = None  # heat values are uploaded with the pose

    def action_toggle_axis(self, axis: str) -> None:
        """Hold (or stop holding) ``axis`` of newly selected vertices."""
        self.edit(edits.toggle_new_axis, axis)

    def action_toggle_brush(self) -> None:
        self.viewport.brush = not self.viewport.brush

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

    def action_toggle_help(self) -> None:
        self.show_help = not self.show_help

    def action_toggle_split(self) -> None:
        self.split = not self.split

    def action_toggle_ghost(self) -> None:
        self.ghost = not self.ghost

    def action_toggle_interference(self) -> None:
        self.show_interference = not self.show_interference

    def pose_pair(self, first: int, second: int) -> None:
        """Show two targets together at full weight (the others at rest): how they interfere."""
        model = self.posing.model

        def pair(state):
            sliders = np.clip(np.zeros(model.n_targets), model.ranges[:, 0], model.ranges[:, 1])
            sliders[[first, second]] = model.ranges[[first, second], 1]
            return replace(state, sliders=sliders)

        self.edit(pair)
        self.message = f"posed {model.names[first]} with {model.names[second]}"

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

    # -- files ----------------------------------------------------------------------------------

    @property
    def unsaved(self) -> bool:
        return self.posing.state is not self.saved_state

    @property
    def view_options(self) -> dict:
        parts = [
            {"name": part.name, "visible": visible, "pickable": pickable}
            for part, visible, pickable in zip(
                self.posing.model.parts, self.part_visible, self.part_pickable, strict=True
            )
        ]
        return {
            "wireframe": self.options.wireframe,
            "heat_map": self.options.heat_map,
            "parts": parts,
        }

    def session(self) -> dict:
        return session_json(
            self.source, self.posing.model, self.posing.state, self.camera, self.view_options
        )

    def _guard(self, operation, *args) -> bool:
        """Run a file operation; bad files and write failures go to the error popup."""
        from blendatten_core import InputError

        try:
            operation(*args)
        except (InputError, OSError) as error:
            self.error = str(error)
            return False
        return True

    def set_model(
        self, model: BlendshapeModel, source: Source, state: PoseState | None = None
    ) -> None:
        """Show another model: a new document (and history) around it."""
        self.renderer.release()
        if self._uncorrected is not None:
            self._uncorrected.release()
            self._uncorrected = None
            self._uncorrected_for = None
        self.posing = Posing(model, state)
        self.history = History()
        self.renderer = Renderer(self.ctx, model)
        self.source = source
        self.groups = panels.slider_groups(model.names)
        self.twins = NameIndex(model.names).mirror_map()
        self.saved_state = self.posing.state
        if self.autosave is not None:
            self.autosave.mark_safe(self.posing.state)  # the old work was saved or discarded
        self.last_picked = None
        self._shown = None
        self._rest = np.zeros(model.n_targets)
        self._adopt_model_view(model)

    def ask_before(self, verb: str, proceed: Callable[[], object]):
        """Run ``proceed`` (which replaces or drops the document: "quit", "open face.glb") now
        when nothing is unsaved, and return what it returns; else ask save / discard / cancel
        first, run it once answered, and return False."""
        if self.unsaved:
            self.question = Question(verb, proceed)
            return False
        return proceed()

    def answer(self, choice: str) -> None:
        """The user's answer to :attr:`question`: "save", "discard" or "cancel"."""
        question, self.question = self.question, None
        if question is None or choice == "cancel":
            return
        if choice == "save":
            self.save_session(then=question.proceed)
        elif choice == "discard":
            question.proceed()
        else:
            raise ValueError(f"unknown answer {choice!r}")

    @property
    def confirm_quit(self) -> bool:
        return self.question is not None and self.question.verb == "quit"

    @property
    def modal_open(self) -> bool:
        """A question is on screen: nothing may change the document until it is answered."""
        return bool(self.question or self.orphans or self.prompt or self.error)

    def open_model(self, path: str | Path) -> bool:
        """Open a model (asking first when the current work is not saved); True once open."""
        return self.ask_before(f"open {Path(path).name}", lambda: self._open_model(path))

    def _open_model(self, path: str | Path) -> bool:
        source = Source(str(Path(path).resolve()))
        if self._guard(lambda: self.set_model(source.load(), source)):
            self.session_path = None
            self.title = str(path)
            self._remember(path)
            return True
        return False

    def _remember(self, path) -> None:
        """Add to the recent files; a state folder that cannot be written costs only the list."""
        from blendatten_core import InputError

        try:
            remember_recent(path)
        except (InputError, OSError):
            pass

    def open_session(self, path: str | Path) -> bool:
        """Open a session (asking first when the current work is not saved); True once open."""
        return self.ask_before(f"open {Path(path).name}", lambda: self._open_session(path))

    def _open_session(self, path: str | Path) -> bool:
        def load():
            obj = read_session_file(path)
            source = session_source(obj, path)
            model = source.load()
            check_session_model(obj, model, path)
            state, camera, view = session_state(obj, model, path)
            self.set_model(model, source, state)
            self._apply_camera(camera, view)
            self.session_path = Path(path)
            self.title = str(path)

        if self._guard(load):
            self._remember(path)
            return True
        return False

    def _apply_camera(self, camera: dict, view: dict) -> None:
        """Camera and view fields already checked by :func:`session_state`."""
        self.camera = replace(self.camera, **camera)
        self.options = replace(self.options, wireframe=view["wireframe"], heat_map=view["heat_map"])
        if "part_visible" in view:
            self.part_visible, self.part_pickable = view["part_visible"], view["part_pickable"]
            self._upload_parts()

    def save_session(self, path: str | Path | None = None, *, then=None) -> bool:
        """Save the session (asking for a file name when it has none yet), then run ``then``."""
        path = Path(path) if path is not None else self.session_path
        if path is None:
            self.ask_path("Save session", "session.json", lambda p: self.save_session(p, then=then))
            return False
        if self._guard(write_session, path, self.session()):
            self.session_path = path
            self.saved_state = self.posing.state
            self.message = f"saved {path}"
            if self.autosave is not None:
                self.autosave.mark_safe(self.posing.state)  # the work is in the session now
            self._remember(path)
            if then is not None:
                then()
            return True
        return False

    def save_pose(self, path: str | Path) -> bool:
        from blendatten_core.io import write_json

        weights = self.posing.model.weight_mapping(self.posing.applied())
        return self._guard(write_json, path, {"weights": weights})

    def load_pose(self, path: str | Path) -> bool:
        from blendatten_core.io import read_weights

        def load():
            weights = read_weights(path, self.posing.model)
            self.edit(lambda state: replace(state, sliders=weights, reference=None))

        return self._guard(load)

    def save_selection(self, path: str | Path) -> bool:
        from blendatten_core.io import write_json

        return self._guard(write_json, path, self.posing.state.selection.to_json())

    def load_selection(self, path: str | Path) -> bool:
        from blendatten_core.io import read_selection

        return self._guard(
            lambda: self.edit(edits.set_selection, read_selection(path, self.posing.model))
        )

    def export_mesh(self, path: str | Path) -> bool:
        from blendatten_core import InputError
        from blendatten_core.io import write_glb, write_obj, write_ply

        def export():
            model, applied = self.posing.model, self.posing.applied()
            suffix = Path(path).suffix.lower()
            if suffix == ".glb":
                write_glb(path, model, pose=applied)
            elif suffix in (".obj", ".ply"):
                (write_obj if suffix == ".obj" else write_ply)(
                    path, model.blend(applied), model.faces
                )
            else:
                raise InputError(path, "export as .obj, .ply or .glb")

        return self._guard(export)

    def save_screenshot(self, path: str | Path) -> None:
        self.pending_screenshot = Path(path)  # taken after the next frame is drawn

    def ask_path(self, title: str, default: str, action) -> None:
        """Ask for a file name (the system's dialog where there is one, else an in-app prompt)."""
        chosen = native_file_dialog(title, default, save=title.startswith(("Save", "Export")))
        if chosen is None:
            self.prompt = (title, default, action)
        elif chosen:
            action(chosen)

    def dropped(self, paths) -> None:
        """Files dropped on the window: a model, a session, a pose or a selection set.  While a
        question is open they wait, so that nothing changes the document under it."""
        from blendatten_core import InputError
        from blendatten_core.io import read_json

        paths = list(paths)
        while paths:
            if self.modal_open:
                self.pending_drops.extend(str(path) for path in paths)
                return
            path = paths.pop(0)
            if Path(path).suffix.lower() != ".json":
                self.open_model(path)
                continue
            try:
                obj = read_json(path)
            except InputError as error:
                self.error = str(error)
                continue
            if isinstance(obj, dict) and "blendatten_session" in obj:
                self.open_session(path)
            elif isinstance(obj, dict) and "selection" in obj:
                self.load_selection(path)
            else:
                self.load_pose(path)

    def action_save_session(self) -> None:
        self.save_session()

    def action_open_model(self) -> None:
        self.ask_path("Open model", "", self.open_model)

    @property
    def recent(self) -> list[str]:
        from .session import recent_files

        return recent_files()

    def action_quit(self) -> None:
        self.request_quit()

    def request_quit(self) -> None:
        """Quit, asking first when there are unsaved changes."""
        self.ask_before("quit", self._quit)

    def _quit(self) -> None:
        self.discarded = True  # the work was saved, or the user chose to drop it
        self.should_exit = True

    def finish(self) -> None:
        """The window closes.  Orphans not answered stay for the next start; this instance's
        autosave goes only when its work is safe (saved, or discarded by choice)."""
        for orphan in self.orphans:
            orphan.release()
        self.orphans = []
        if self.autosave is not None:
            keep = self.unsaved and not self.discarded
            if keep and self.autosave.behind(self.posing.state):
                self.autosave.save(self.session(), self.posing.state)  # the latest, not the last
            self.autosave.close(keep=keep)

    def offer_restore(self) -> None:
        """At start-up: offer the autosaves of runs that did not end cleanly."""
        self.orphans = find_orphans()

    @property
    def restore_offer(self) -> Orphan | None:
        return self.orphans[0] if self.orphans else None

    def restore(self) -> None:
        """Open the offered autosave; it is removed once this instance has autosaved the work."""
        orphan = self.orphans.pop(0)
        if not self._open_session(orphan.path):
            orphan.release()  # kept: the next start offers it again, to discard if it is broken
            return
        self.session_path = None
        self.saved_state = None  # restored work is not saved anywhere yet
        self.title = f"restored work ({orphan.describe()})"
        safe = self.autosave is None or (
            self.autosave.save(self.session(), self.posing.state) is None
            and not self.autosave.failing
        )
        if safe:
            orphan.remove()
            self.message = "restored the autosaved session"
        else:
            orphan.release()
            self.message = "restored; the autosave is kept until this work can be autosaved"

    def discard_orphan(self) -> None:
        """The user does not want the offered autosave: delete it."""
        self.orphans.pop(0).remove()

    def restore_later(self) -> None:
        """Keep the offered autosave for a later start."""
        self.orphans.pop(0).release()

    # -- the frame ------------------------------------------------------------------------------

    def build_ui(self, imgui) -> None:
        """Panels, shortcuts and viewport input for one frame (between new_frame and render)."""
        io = imgui.get_io()
        self.size = (io.display_size.x, io.display_size.y)
        self.camera = replace(self.camera, aspect=self.aspect)
        # Panels dock to the window's edges; the middle stays the 3D view.
        imgui.dock_space_over_viewport(flags=imgui.DockNodeFlags_.passthru_central_node)
        panels.sliders_panel(self, imgui)
        panels.attenuation_panel(self, imgui)
        panels.selection_panel(self, imgui)
        panels.view_panel(self, imgui)
        panels.status_bar(self, imgui)
        panels.help_window(self, imgui)
        panels.interference_window(self, imgui)
        panels.menu_bar(self, imgui)
        panels.dialogs(self, imgui)
        self._error_popup(imgui)
        if self.autosave is not None:
            self.autosave.changed(self.posing.state)
            if self.autosave.due():
                problem = self.autosave.save(self.session(), self.posing.state)
                if problem:
                    self.warning = problem
                elif not self.autosave.failing:
                    self.warning = ""
        if self.pending_drops and not self.modal_open:
            drops, self.pending_drops = self.pending_drops, []
            self.dropped(drops)
        if not io.want_capture_keyboard:
            self._shortcuts(imgui, io)
        # Hold Space to see the pose the sliders ask for, without the correction.
        self.show_uncorrected = not io.want_capture_keyboard and imgui.is_key_down(imgui.Key.space)
        # The split view shows two poses side by side: it navigates, it does not select.
        selecting = not (self.split and self.posing.state.engaged)
        if not selecting:
            self.viewport.box = None
        if not io.want_capture_mouse or self.viewport.box is not None:
            self.camera = self.viewport.navigate(io, self.camera, self.size)
        if selecting and (not io.want_capture_mouse or self.viewport.box is not None):
            picked = self.viewport.select(
                io, imgui, self.camera, self.size, self.renderer.positions,
                self.renderer.pick_faces, self.posing.state.selection, self.posing.state.new_axes,
                self.renderer.depth_image, pickable=self.renderer.pick_vertices,
            )  # fmt: skip
            if picked is not None:
                before = set(self.posing.state.selection.vertices.tolist())
                self.edit(
                    edits.set_selection, picked, merge="brush" if self.viewport.brush else None
                )
                added = sorted(set(picked.vertices.tolist()) - before)
                self.last_picked = added[-1] if added else self.last_picked
        if not io.mouse_down[0]:
            self.history.end_gesture()  # a drag or a brush stroke is over
        panels.box_overlay(self, imgui)

    def _shortcuts(self, imgui, io) -> None:
        for shortcut in SHORTCUTS:
            if (io.key_ctrl, io.key_shift, io.key_alt) != (
                shortcut.ctrl,
                shortcut.shift,
                shortcut.alt,
            ):
                continue
            if imgui.is_key_pressed(getattr(imgui.Key, shortcut.key), False):
                getattr(self, f"action_{shortcut.action}")(*shortcut.arguments)

    def _error_popup(self, imgui) -> None:
        if not self.error:
            return
        imgui.open_popup("Could not open the model")
        if imgui.begin_popup_modal(
            "Could not open the model", None, imgui.WindowFlags_.always_auto_resize
        )[0]:
            imgui.text(self.error)
            if imgui.button("OK"):
                self.error = ""
                imgui.close_current_popup()
            imgui.end_popup()

    @property
    def uncorrected_renderer(self) -> Renderer:
        if self._uncorrected is None:
            self._uncorrected = Renderer(self.ctx, self.posing.model)
            self._uncorrected.set_parts(self.part_visible, self.part_pickable)
        return self._uncorrected

    def update_scene(self) -> None:
        """Solve and re-blend only when the applied weights (or what the view shows) changed."""
        posing = self.posing
        state = posing.state
        applied = state.sliders if self.show_uncorrected else posing.applied()
        heat_reference = None  # motion since engaging (from the neutral face otherwise)
        if self.options.heat_map:
            heat_reference = state.reference if state.reference is not None else self._rest
        heat_scale = None
        if (self.split or self.ghost) and state.engaged:
            uncorrected = self.uncorrected_renderer
            wanted = (state.sliders, heat_reference)  # edits replace the arrays
            if self._uncorrected_for is None or any(
                a is not b for a, b in zip(wanted, self._uncorrected_for, strict=True)
            ):
                self._uncorrected_scale = uncorrected.update_pose(
                    state.sliders, reference_weights=heat_reference
                )
                self._uncorrected_for = wanted
            if uncorrected.selection is not state.selection:
                uncorrected.set_selection(state.selection)
            if self.split and heat_reference is not None:
                # Both halves on the uncorrected motion's scale, so that less heat is less motion.
                heat_scale = self._uncorrected_scale
        key = (applied, heat_reference, state.selection, heat_scale)
        if self._shown is not None and all(a is b for a, b in zip(key, self._shown, strict=True)):
            return
        start = time.perf_counter()
        self.renderer.update_pose(applied, reference_weights=heat_reference, heat_scale=heat_scale)
        if self._shown is None or state.selection is not self._shown[2]:
            self.renderer.set_selection(state.selection)
        self.blend_seconds = time.perf_counter() - start
        self._shown = key

    def draw_scene(self, framebuffer, framebuffer_size) -> None:
        """The 3D view into ``framebuffer``, through a multisampled one when ``samples``."""
        size = tuple(int(v) for v in framebuffer_size)
        if self.samples:
            if self._multisampled is None or self._multisampled.size != size:
                if self._multisampled is not None:
                    self._multisampled.release()
                self._multisampled = OffscreenTarget(self.ctx, size, samples=self.samples)
            target = self._multisampled.multisampled
        else:
            target = framebuffer
        target.use()
        target.viewport = (0, 0, *size)
        comparing = self.posing.state.engaged and not self.show_uncorrected
        if self.split and comparing:
            self.ctx.clear(*self.options.background, 1.0, depth=1.0)
            # Two halves of the space between the panels (window to framebuffer pixels).
            scale = size[0] / max(self.size[0], 1)
            left, right = (round(v * scale) for v in self.free_span())
            half = (right - left) // 2
            camera = replace(self.camera, aspect=half / max(size[1], 1))
            for x, renderer in ((left, self.uncorrected_renderer), (left + half, self.renderer)):
                self.ctx.viewport = (x, 0, half, size[1])
                renderer.draw(camera, self.options, clear=False)
            self.ctx.viewport = (0, 0, *size)
        else:
            self.renderer.draw(self.camera, self.options)
            if self.ghost and comparing:
                self.uncorrected_renderer.draw_ghost(self.camera)
        if self.samples:
            self.ctx.copy_framebuffer(framebuffer, target)  # resolves the samples
        framebuffer.use()

    def after_draw(self, framebuffer, framebuffer_size) -> None:
        """Work that needs the finished frame: a requested screenshot."""
        if self.pending_screenshot is not None:
            path, self.pending_screenshot = self.pending_screenshot, None
            if self._guard(save_png, path, self.screenshot(framebuffer, framebuffer_size)):
                self.message = f"saved {path}"

    def release(self) -> None:
        if self._multisampled is not None:
            self._multisampled.release()
        if self._uncorrected is not None:
            self._uncorrected.release()
        self.renderer.release()

    def screenshot(self, framebuffer, framebuffer_size) -> np.ndarray:
        width, height = framebuffer_size
        data = framebuffer.read(viewport=(0, 0, width, height), components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(height, width, 3)[::-1].copy()


def native_file_dialog(title: str, default: str, *, save: bool) -> str | None:
    """The system's file dialog: the chosen path, "" if cancelled, None where there is none
    (Linux without zenity or kdialog, e.g. a server or a test)."""
    import shutil
    import sys

    if sys.platform.startswith("linux") and not (shutil.which("zenity") or shutil.which("kdialog")):
        return None
    from imgui_bundle import portable_file_dialogs as pfd

    if save:
        return pfd.save_file(title, default).result() or ""
    chosen = pfd.open_file(title, default).result()
    return chosen[0] if chosen else ""
