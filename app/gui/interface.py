"""The app as the panels see it (:class:`PanelApp`): they read the document and the view,
change the document only by ``edit`` and everything else by actions.  A test holds panels.py
and timeline.py to exactly these members (and files.py to its own ``FilesApp``), so a change of
the app's insides does not reach them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol

if TYPE_CHECKING:
    import numpy as np

    from ..camera import Camera
    from .dragging import Grab
    from .files import Files
    from .layout import DockLayout
    from .state import Posing
    from .transport import Transport
    from .view import ViewSettings
    from .viewport import BoxDrag


class Timings(NamedTuple):
    """The last frame's work beside the solve (the status bar shows it)."""

    blend_seconds: float  # blending the pose and uploading it
    pose_device: str  # "cpu" or "gpu": where poses are blended
    pose_device_reason: str  # why there
    drag_solve_seconds: float  # the drag tool's last solve
    #: Frames drawn per second while something moves (a clip playing, a gesture); None while
    #: the window draws only when something changes (it sleeps in between: "idle").
    frames_per_second: float | None


class PanelApp(Protocol):
    """What the panels (panels.py, timeline.py) use of the app, and nothing more.

    Besides these, the ``action_*`` methods: the actions the shortcuts bind
    (:data:`.shortcuts.SHORTCUTS`), each a whole user command with its own message."""

    # -- the document, read: the model, the state as edited and as shown, the solve's results
    posing: Posing
    applied: np.ndarray  # the weights the face is drawn with (corrected when engaged)
    groups: list[tuple[str, list[int]]]  # the sliders by name group, as the panel lists them

    # -- the one way to change the document: one undo step (or one gesture's frame) each
    def edit(self, function, *args, merge: str | None = None, **kwargs) -> None: ...

    # -- commands that are not shortcuts (the actions are the rest)
    def set_frame(self, frame: int) -> None: ...
    def pose_pair(self, first: int, second: int) -> None: ...
    def set_units(self, units: str) -> None: ...
    def set_up_axis(self, up: str) -> None: ...
    def set_part(self, index: int, *, visible=None, pickable=None) -> None: ...
    def request_quit(self) -> None: ...
    def dismiss_error(self) -> None: ...
    def set_alpha_for_hold(self) -> None: ...  # "a for 90%" (solver.HOLD_SHARE)

    # -- the view: its settings (not undoable), the camera, the window, lengths in mm
    view: ViewSettings
    camera: Camera
    size: tuple[float, float]

    def set_view(self, **changes) -> None: ...
    def free_rect(self) -> tuple[tuple[float, float], tuple[float, float]]: ...
    def to_mm(self, length): ...
    def from_mm(self, millimetres): ...
    @property
    def size_warning(self) -> str: ...

    # -- the tools and what the 3D view shows of them
    transport: Transport  # the clip's playback
    last_picked: int | None  # the vertex picked last (the Selection panel lists its axes)

    @property
    def grab(self) -> Grab | None: ...
    def last_grab(self) -> Grab | None: ...
    @property
    def drag_preparing(self) -> bool: ...  # a drag is being prepared in the background
    @property
    def selection_box(self) -> BoxDrag | None: ...
    def shown_positions(self, vertices) -> np.ndarray: ...
    @property
    def heat_scale(self) -> float | None: ...  # the heat map's hottest motion (None: none shown)

    # -- what happened: the last message, the error popup's text, the frame's timings
    message: str
    error: str
    look_problems: list[str]  # what of the rig's look could not be drawn (textures), once each

    @property
    def timings(self) -> Timings: ...

    # -- services: files and their prompts, values kept between frames, the dock space
    files: Files
    dock: DockLayout

    def cached(self, name: str, key: tuple, compute): ...
