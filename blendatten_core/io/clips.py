"""Slider values over time as the command line reads and writes them, in any file kind.

:func:`read_frames` reads what ``--weights`` names, by suffix and content:

* ``.json``: one pose;
* ``.csv``: a face capture (:mod:`.capture`, header starting ``Timecode``) or the project's
  curve (``frame,<name>,...``);
* ``.glb`` / ``.gltf``: an animation of that file (``animation``: its name or index, default the
  first that animates weights), its targets matched to the model's by name, sampled at its
  keys' even rate or at ``rate``.

Captures and glTF animations are *timed* (their frames have times); a curve is timed when a rate
is given.  :func:`read_reference` reads what ``--ref`` names against those frames: a pose, or a
clip of any kind as a base layer, one reference per frame (sampled at the frames' times; a curve
pairs its rows with the frames one by one).  :func:`write_frames` writes corrected weights as the
output's suffix and the input's kind say: a pose as JSON, a capture as a capture (timecodes and
extra columns kept), a curve as a curve, a glTF animation into the model's own glTF file (GLB).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..animation import Clip
from ..errors import InputError, NoRateError
from ..timeline import Animation, ClipSource
from .capture import is_capture_csv, read_capture_csv, write_capture_csv
from .files import read_frames_csv, read_weights, write_frames_csv
from .gltf import read_gltf
from .gltf_animation import read_gltf_animations, write_animated_glb
from .gltf_source import BakedAnimation

GLTF_SUFFIXES = (".glb", ".gltf")
KINDS = ("pose", "curve", "capture", "gltf")
CLIP_KINDS = KINDS[1:]  # the kinds of many frames


@dataclass(frozen=True, eq=False)
class Frames:
    """Slider values frame by frame and what writing them back needs."""

    kind: str  # one of KINDS
    weights: np.ndarray  # (frames, m)
    times: np.ndarray | None  # (frames,) seconds, where known
    labels: list[str]  # each frame's label (a curve's own; else its number)
    columns: list[str]  # a curve's columns, in its order (else every slider)
    clip: Clip | None = None  # a capture's or an animation's: its rate, start, extras, name

    @property
    def timed(self) -> bool:
        return self.times is not None


def read_frames(path, model, *, rate: float | None = None, animation=None) -> Frames:
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        weights = read_weights(path, model)[None]
        return Frames("pose", weights, None, ["0"], list(model.names))
    if suffix == ".csv" and is_capture_csv(path):
        clip = read_capture_csv(path, model, rate=rate)
        times = clip.tracks[0].times
        return Frames(
            "capture", clip.sample(times), times, _numbers(times), list(model.names), clip
        )
    if suffix == ".csv":
        labels, columns, weights = read_frames_csv(path, model)
        times = None if rate is None else np.arange(len(weights)) / _rate(rate)
        return Frames("curve", weights, times, labels, columns)
    if suffix in GLTF_SUFFIXES:
        clip = read_animation(path, model, animation)
        if rate is None and clip.rate is None:
            raise NoRateError(path, "the animation's keys are not evenly spaced: give its "
                                    "frame rate (--rate)")  # fmt: skip
        try:
            times = clip.frame_times(rate)
        except ValueError as error:
            raise InputError(path, str(error)) from None
        return Frames("gltf", clip.sample(times), times, _numbers(times), list(model.names), clip)
    raise InputError(path, "weights must be a .json pose, a .csv curve or capture, or a glTF file")


def read_animation(path, model, animation=None) -> Clip:
    """The animation ``animation`` (a name, an index, or None for the first) of the glTF file
    ``path``, on ``model``'s sliders (matched by name)."""
    path = Path(path)
    source = model if _same_file(model, path) else read_gltf(path)
    clips = read_gltf_animations(source)
    if not clips:
        raise InputError(path, "no animation of this file animates morph target weights")
    clip = _chosen(path, clips, animation)
    if source is model:
        return clip
    try:
        return clip.on_model(source.names, model)
    except ValueError as error:
        raise InputError(path, str(error)) from None


def _chosen(path: Path, clips: list[Clip], animation) -> Clip:
    if animation is None:
        return clips[0]
    names = [clip.name for clip in clips]
    if str(animation) in names:
        return clips[names.index(str(animation))]
    if str(animation).isdigit() and int(animation) < len(clips):
        return clips[int(animation)]
    listed = ", ".join(f"{k}: {name!r}" for k, name in enumerate(names))
    raise InputError(path, f"no animation {animation!r}; the file has {listed}")


def _same_file(model, path: Path) -> bool:
    origin = getattr(model, "origin", None)
    try:
        return origin is not None and Path(origin.path).resolve() == path.resolve()
    except (OSError, AttributeError):
        return False


def read_reference(path, model, frames: Frames, *, animation=None) -> np.ndarray:
    """``--ref`` for ``frames``: a pose ((m,)), or a clip as a base layer ((frames, m))."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        return read_weights(path, model)
    rate = frames.clip.rate if frames.clip is not None else None
    if frames.timed and rate is None and len(frames.times) > 1:
        rate = 1.0 / float(np.mean(np.diff(frames.times)))
    base = read_frames(path, model, rate=rate, animation=animation)
    if base.kind == "curve" or not frames.timed:
        if base.kind != "curve":
            raise InputError(path, "a timed base layer needs timed frames: give --rate")
        if len(base.weights) != len(frames.weights):
            raise InputError(
                path,
                f"the base curve has {len(base.weights)} frames, the weights "
                f"{len(frames.weights)}: a curve is paired frame by frame",
            )
        return base.weights
    return base.clip.sample(frames.times)


def write_frames(path, frames: Frames, model, weights: np.ndarray, *, name: str | None = None):
    """Corrected ``weights`` ((frames, m)) in the kind the suffix and the input say."""
    path = Path(path)
    suffix = path.suffix.lower()
    if frames.kind == "pose":
        raise ValueError("a pose is written by the caller (with its metrics)")
    if suffix == ".csv" and frames.kind == "capture":
        write_capture_csv(path, frames.clip, model, weights, frames.times)  # its own rows
    elif suffix == ".csv":
        changed = np.flatnonzero(np.abs(weights).max(axis=0) > 0)
        # The input's columns first, then any other slider the correction moved.
        extra = [model.names[i] for i in changed if model.names[i] not in set(frames.columns)]
        write_frames_csv(path, frames.labels, frames.columns + extra, model, weights)
    elif suffix in GLTF_SUFFIXES:
        if not frames.timed:
            raise InputError(path, "a glTF animation needs frame times: give --rate")
        title = name or (frames.clip.name if frames.clip is not None else "corrected")
        write_animated_glb(path, model, BakedAnimation(title, frames.times, weights))
    else:
        raise InputError(path, "the output of an animation must be a .csv or a .glb file")


def read_clip(path, model, *, animation=None, rate: float = 30.0) -> tuple[Animation, str]:
    """A clip to edit (a curve, a capture or a glTF animation) as a base layer, and a note for
    the user ("" when none): files that give no frame rate are read at ``rate``."""
    path = Path(path)
    note = ""
    try:
        frames = read_frames(path, model, animation=animation)
    except NoRateError:
        frames = read_frames(path, model, rate=rate, animation=animation)
        note = f"{path.name} gives no frame rate: read at {rate:g} fps"
    if frames.kind == "pose":
        raise InputError(path, "a pose is one frame, not a clip: load it as a pose")
    if frames.timed and frames.clip is not None and frames.clip.rate is not None:
        rate = frames.clip.rate
    elif frames.timed and len(frames.times) > 1 and not note:
        rate = 1.0 / float(np.mean(np.diff(frames.times)))
    elif not note:
        note = f"{path.name} gives no frame rate: played at {rate:g} fps"
    name = frames.clip.name if frames.clip is not None and frames.clip.name else path.stem
    chosen = frames.clip.name if frames.kind == "gltf" else None
    source = ClipSource(str(path.resolve()), frames.kind, chosen)
    try:
        return Animation(name, frames.weights, rate, source=source, frames=frames), note
    except ValueError as error:
        raise InputError(path, str(error)) from None


def write_clip(path, animation: Animation, model, weights: np.ndarray) -> None:
    """``weights`` ((frames, m), a clip's frames as applied) as :func:`write_frames` writes
    them for the clip's file kind, at the clip's rate (as a curve when the file is unknown)."""
    frames = animation.frames
    times = np.arange(animation.frame_count) / animation.rate
    if not isinstance(frames, Frames) or len(frames.weights) != animation.frame_count:
        frames = Frames("curve", weights, times, _numbers(times), list(model.names))
    elif not frames.timed:
        frames = replace(frames, times=times)
    write_frames(path, frames, model, weights, name=animation.name)


def _numbers(times: np.ndarray) -> list[str]:
    return [str(k) for k in range(len(times))]


def _rate(rate: float) -> float:
    from ..animation import check_rate

    try:
        return check_rate(rate)
    except ValueError as error:
        raise InputError(None, str(error)) from None
