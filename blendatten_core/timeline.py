"""An animation being edited: a base layer, an edit layer of keys on top, and their correction.

The paper's workflow over time.  The *base layer* is a clip sampled frame by frame (a captured
performance, a glTF animation, earlier keys merged down; the rest pose for a new clip).  The
*edit layer* holds the animator's keys: per slider, offsets from the base at whole frames, each
key holding its value until the next (``step``) or blending linearly into it (``linear``).
Before a slider's first key its first offset holds, after its last key its last (as glTF does).
So the sliders ask for ``requested(t) = base(t) + edit(t)``, and with a selection held the edit
is corrected frame by frame as a single pose would be: ``applied(t) = base(t) + dw2(t)``, where
``dw2(t)`` corrects ``dw1(t) = edit(t)``, the held coordinates following the base.

:class:`Animation` is one immutable value (edits return new ones, so an undo history can keep
them).  :class:`ClipSolve` keeps every frame's applied weights and re-solves a frame only when its
inputs (its requested and base rows, the solver's settings) changed: scrubbing solves nothing
twice.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .animation import check_rate
from .solver import AttenuationSolver, SolveMetrics, SolverSettings, SolveStatus

KEY_INTERPOLATIONS = ("linear", "step")
#: Frames a new clip without a file gets: 4 s at 30 fps.
NEW_CLIP_FRAMES = 120


@dataclass(frozen=True, eq=False)
class KeyTrack:
    """One slider's keys: ``frames`` (k,) ascending whole frames, ``values`` (k,) offsets from
    the base, ``step`` (k,) whether a key holds its value until the next (else linear)."""

    frames: np.ndarray
    values: np.ndarray
    step: np.ndarray

    def sample(self, count: int) -> np.ndarray:
        """(count,) the offsets at frames 0 .. count - 1."""
        at = np.arange(count)
        frames, values = self.frames, self.values
        k = np.clip(np.searchsorted(frames, at, side="right") - 1, 0, frames.size - 1)
        out = values[k].copy()
        following = np.minimum(k + 1, frames.size - 1)
        blend = (at > frames[k]) & (following > k) & ~self.step[k]
        if blend.any():
            k0, k1 = k[blend], following[blend]
            s = (at[blend] - frames[k0]) / (frames[k1] - frames[k0])
            out[blend] = (1.0 - s) * values[k0] + s * values[k1]
        out[at < frames[0]] = values[0]
        return out

    def at(self, frame: int) -> int | None:
        """The index of the key at ``frame``, or None."""
        index = int(np.searchsorted(self.frames, frame))
        return index if index < self.frames.size and self.frames[index] == frame else None

    def with_key(self, frame: int, value: float, step: bool) -> KeyTrack:
        index = self.at(frame)
        if index is not None:
            values, steps = self.values.copy(), self.step.copy()
            values[index], steps[index] = value, step
            return KeyTrack(self.frames, values, steps)
        where = int(np.searchsorted(self.frames, frame))
        return KeyTrack(
            np.insert(self.frames, where, frame),
            np.insert(self.values, where, value),
            np.insert(self.step, where, step),
        )

    def without_key(self, frame: int) -> KeyTrack | None:
        index = self.at(frame)
        if index is None:
            return self
        if self.frames.size == 1:
            return None
        keep = np.arange(self.frames.size) != index
        return KeyTrack(self.frames[keep], self.values[keep], self.step[keep])


def _track(frames, values, step) -> KeyTrack:
    return KeyTrack(
        np.asarray(frames, dtype=np.int64).reshape(-1),
        np.asarray(values, dtype=np.float64).reshape(-1),
        np.asarray(step, dtype=bool).reshape(-1),
    )


@dataclass(frozen=True, eq=False)
class EditLayer:
    """Keys per slider (``tracks``: slider index -> :class:`KeyTrack`; never modified)."""

    tracks: dict[int, KeyTrack] = field(default_factory=dict)

    @property
    def key_count(self) -> int:
        return sum(track.frames.size for track in self.tracks.values())

    def offsets(self, count: int, n_targets: int) -> np.ndarray:
        """(count, m) the edit layer frame by frame."""
        out = np.zeros((count, n_targets))
        for slider, track in self.tracks.items():
            out[:, slider] = track.sample(count)
        return out

    def with_keys(self, sliders: Iterable[int], frame: int, values, interpolation: str):
        """Keys of ``sliders`` at ``frame`` with these offsets (replacing keys there)."""
        if interpolation not in KEY_INTERPOLATIONS:
            raise ValueError(f"key interpolation must be one of {KEY_INTERPOLATIONS}")
        step = interpolation == "step"
        sliders = [int(s) for s in sliders]
        tracks = dict(self.tracks)
        for slider, value in zip(sliders, np.broadcast_to(values, len(sliders)), strict=True):
            value = float(value)
            track = tracks.get(slider)
            tracks[slider] = (
                _track([frame], [value], [step])
                if track is None
                else track.with_key(frame, value, step)
            )
        return EditLayer(tracks)

    def without_keys(self, sliders: Iterable[int], frame: int) -> EditLayer:
        tracks = dict(self.tracks)
        for slider in sliders:
            track = tracks.get(int(slider))
            if track is None:
                continue
            remaining = track.without_key(frame)
            if remaining is None:
                del tracks[int(slider)]
            else:
                tracks[int(slider)] = remaining
        return EditLayer(tracks)

    def key_frames(self, sliders: Iterable[int] | None = None) -> np.ndarray:
        """The frames holding a key of any of ``sliders`` (default: of any slider), ascending."""
        chosen = self.tracks if sliders is None else [int(s) for s in sliders]
        frames = [self.tracks[s].frames for s in chosen if s in self.tracks]
        return np.unique(np.concatenate(frames)) if frames else np.zeros(0, dtype=np.int64)

    def keyed(self, slider: int, frame: int) -> bool:
        track = self.tracks.get(int(slider))
        return track is not None and track.at(frame) is not None

    @classmethod
    def from_offsets(cls, offsets: np.ndarray) -> EditLayer:
        """The layer that gives these (frames, m) offsets: one key for a constant slider, a
        linear key at every frame for one that varies, none for a slider without offset."""
        tracks = {}
        count = len(offsets)
        for slider in np.flatnonzero(np.abs(offsets).max(axis=0) > 0):
            column = offsets[:, slider]
            if np.all(column == column[0]):
                tracks[int(slider)] = _track([0], [column[0]], [False])
            else:
                tracks[int(slider)] = _track(np.arange(count), column, np.zeros(count, bool))
        return cls(tracks)


@dataclass(frozen=True)
class ClipSource:
    """Where a base layer came from: a file (``kind`` as in ``io.clips.KINDS``, and a glTF
    animation's name), or nothing (``path`` None: a new clip, or layers merged down)."""

    path: str | None = None
    kind: str = "curve"
    animation: str | None = None


@dataclass(frozen=True, eq=False)
class Animation:
    """A clip being edited (see the module text): ``base`` (frames, m), read-only."""

    name: str
    base: np.ndarray
    rate: float
    edit: EditLayer = field(default_factory=EditLayer)
    source: ClipSource = field(default_factory=ClipSource)
    #: What the file's frames need to be written back as they came (io.clips.Frames), if read.
    frames: object | None = None

    def __post_init__(self):
        base = np.asarray(self.base, dtype=np.float64)
        if base.ndim != 2 or len(base) == 0:
            raise ValueError("an animation needs at least one frame")
        if not np.all(np.isfinite(base)):
            raise ValueError("the base layer contains NaN or Inf")
        base.flags.writeable = False
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "rate", check_rate(self.rate))

    @classmethod
    def new(cls, model, *, frames: int = NEW_CLIP_FRAMES, rate: float = 30.0) -> Animation:
        """A clip of the rig's rest pose to key from scratch."""
        rest = np.clip(model.default_weights, model.ranges[:, 0], model.ranges[:, 1])
        return cls("new clip", np.repeat(rest[None], frames, axis=0), rate)

    @property
    def frame_count(self) -> int:
        return len(self.base)

    @property
    def duration(self) -> float:
        return (self.frame_count - 1) / self.rate

    def clamp(self, frame: int) -> int:
        return int(min(max(int(frame), 0), self.frame_count - 1))

    @cached_property
    def offsets(self) -> np.ndarray:
        """(frames, m) the edit layer frame by frame."""
        offsets = self.edit.offsets(self.frame_count, self.base.shape[1])
        offsets.flags.writeable = False
        return offsets

    @cached_property
    def requested(self) -> np.ndarray:
        """(frames, m) what the sliders ask for: base + edit."""
        requested = self.base + self.offsets
        requested.flags.writeable = False
        return requested

    def with_edit(self, edit: EditLayer) -> Animation:
        return replace(self, edit=edit)

    def keyed(self, sliders, frame: int, values, interpolation: str) -> Animation:
        """Keys of ``sliders`` at ``frame`` making them ask for ``values`` (slider values)."""
        sliders = [int(s) for s in sliders]
        offsets = np.asarray(values, dtype=np.float64) - self.base[frame, sliders]
        return self.with_edit(self.edit.with_keys(sliders, frame, offsets, interpolation))

    def merged(self, name: str | None = None) -> Animation:
        """The edit layer merged into the base (the base is now what the sliders asked for);
        an empty edit layer on top."""
        return Animation(
            name or self.name, self.requested.copy(), self.rate, source=ClipSource(kind="curve")
        )


class ClipSolve:
    """Every frame's applied weights for an animation and the solver's settings, solved lazily:
    a frame is solved when first asked for and again only once its requested or base row, or the
    settings, changed.  ``solved_frames`` counts the frames solved (what scrubbing costs)."""

    def __init__(self, solver: AttenuationSolver):
        self.solver = solver
        self.solved_frames = 0
        self._animation: Animation | None = None
        self._settings: SolverSettings | None = None
        self._applied: np.ndarray | None = None  # (frames, m), rows valid where _valid
        self._valid: np.ndarray | None = None
        self.status: SolveStatus | None = None  # the last solve's (the same for every frame)

    def update(self, animation: Animation, settings: SolverSettings) -> None:
        """Solve ``animation`` with ``settings`` from now on, keeping the frames whose inputs
        are the same (settings compare by identity: callers make a new value on a change)."""
        if settings.free == "used":
            raise ValueError("a clip is solved with its free sliders listed (one rule for all)")
        old = self._animation
        if old is animation and self._settings is settings:
            return
        shape = animation.requested.shape
        if (
            old is None
            or settings is not self._settings
            or old.requested.shape != shape
            or self._applied is None
        ):
            self._applied = np.zeros(shape)
            self._valid = np.zeros(shape[0], dtype=bool)
        elif old.requested is not animation.requested or old.base is not animation.base:
            same = np.all(old.requested == animation.requested, axis=1) & np.all(
                old.base == animation.base, axis=1
            )
            self._valid &= same
        self._animation, self._settings = animation, settings

    def _solve(self, frames: np.ndarray) -> None:
        animation = self._animation
        self.solver.configure(self._settings)
        result = self.solver.solve_many(animation.requested[frames], animation.base[frames])
        self._applied[frames] = result.weights
        self._valid[frames] = True
        self.solved_frames += frames.size
        self.status = result.status

    def applied(self, frame: int) -> np.ndarray:
        """(m,) the applied weights at ``frame``."""
        if not self._valid[frame]:
            self._solve(np.array([frame]))
        return self._applied[frame]

    def applied_all(self) -> np.ndarray:
        """(frames, m) the applied weights of every frame (read-only view)."""
        stale = np.flatnonzero(~self._valid)
        if stale.size:
            self._solve(stale)
        view = self._applied.view()
        view.flags.writeable = False
        return view

    def metrics(self, frame: int) -> SolveMetrics:
        """The correction's metrics at ``frame`` (no solve once it is solved)."""
        animation = self._animation
        base = animation.base[frame]
        self.solver.configure(self._settings)
        return self.solver.metrics(animation.requested[frame] - base, self.applied(frame) - base)

    def held_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """(frames,) twice: how far the held coordinates move from the base at each frame, as
        the edit layer asks (``|S dw1(t)|``) and as applied (``|S dw2(t)|``), model units."""
        animation = self._animation
        applied = self.applied_all()
        self.solver.configure(self._settings)
        before = self.solver.held_motion(animation.requested - animation.base)
        return before, self.solver.held_motion(applied - animation.base)
