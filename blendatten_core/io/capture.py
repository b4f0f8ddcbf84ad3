"""Face captures as iPhone face-capture apps write them (Live Link Face's CSV).

One row per captured frame::

    Timecode,BlendShapeCount,EyeBlinkLeft,...,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,...
    17:45:17:29.541,61,0.0312,...

``Timecode`` is ``HH:MM:SS:FF.mmm``: the time of day to the second, the frame within the second
and a fraction of a frame (thousandths).  ``BlendShapeCount`` counts the columns after it.  The 52
ARKit coefficients come in PascalCase (``EyeBlinkLeft``), found on a rig by name in any
convention (``eyeBlink_L``); the head and eye rotations (and any other column) are kept as the
clip's extra columns, written back but never applied.

The frame rate is the file's where it shows: the frame field counts up to the rate minus one
before the seconds turn, so a take that crosses a second gives it (rounded to a common rate);
a shorter take needs it given.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from ..animation import Clip, Track, check_rate
from ..errors import InputError, NoRateError
from ..names import ARKIT_NAMES, NameIndex, arkit_name
from ..tolerances import LIMITS
from .files import read_number_table, read_text, write_atomic, write_number_rows

#: Live Link Face's column order: the coefficients, then the rotations.
CAPTURE_COEFFICIENTS = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft",
    "EyeSquintLeft", "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight",
    "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight", "JawForward",
    "JawRight", "JawLeft", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthRight",
    "MouthLeft", "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight",
    "MouthDimpleLeft", "MouthDimpleRight", "MouthStretchLeft", "MouthStretchRight",
    "MouthRollLower", "MouthRollUpper", "MouthShrugLower", "MouthShrugUpper", "MouthPressLeft",
    "MouthPressRight", "MouthLowerDownLeft", "MouthLowerDownRight", "MouthUpperUpLeft",
    "MouthUpperUpRight", "BrowDownLeft", "BrowDownRight", "BrowInnerUp", "BrowOuterUpLeft",
    "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft", "CheekSquintRight", "NoseSneerLeft",
    "NoseSneerRight", "TongueOut",
)  # fmt: skip
CAPTURE_ROTATIONS = (
    "HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
    "RightEyeYaw", "RightEyePitch", "RightEyeRoll",
)  # fmt: skip
#: Rates a capture's frame field can reveal (the largest frame number plus one, rounded up).
COMMON_RATES = (24, 25, 30, 48, 50, 60, 90, 100, 120, 240)
_TIMECODE = re.compile(r"^(\d{1,2}):(\d{2}):(\d{2})[:;](\d{1,3})(?:\.(\d{1,3}))?$")

assert len(CAPTURE_COEFFICIENTS) == len(ARKIT_NAMES)


def is_capture_csv(path: str | Path) -> bool:
    """Whether a CSV file's header starts like a capture's (``Timecode``).  Read through the
    safe reader (a FIFO or a device is refused, not waited on)."""
    first = read_text(Path(path), "a CSV file").lstrip("\ufeff").split("\n", 1)[0]
    return first.split(",", 1)[0].strip().lower() == "timecode"


def parse_timecode(text: str) -> tuple[int, float]:
    """(whole seconds of the day, frames within the second) of ``HH:MM:SS:FF.mmm``."""
    match = _TIMECODE.match(text.strip())
    if match is None:
        raise ValueError(f"not a timecode HH:MM:SS:FF.mmm: {text!r}")
    hours, minutes, seconds, frame = (int(match.group(k)) for k in range(1, 5))
    if minutes >= 60 or seconds >= 60:
        raise ValueError(f"not a timecode HH:MM:SS:FF.mmm: {text!r}")
    fraction = match.group(5) or "0"
    return 3600 * hours + 60 * minutes + seconds, frame + int(fraction) / 10 ** len(fraction)


def format_timecode(seconds: float, rate: float) -> str:
    """``HH:MM:SS:FF.mmm`` of a time of day in seconds at ``rate`` (counted in thousandths of a
    frame, so that a time written and read back is the same frame)."""
    milli = round(seconds * rate * 1000)
    whole, rest = divmod(milli, round(rate * 1000))
    frame, fraction = divmod(rest, 1000)
    hours, rest = divmod(int(whole) % 86400, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours:02d}:{minutes:02d}:{secs:02d}:{int(frame):02d}.{int(fraction):03d}"


def read_capture_csv(path: str | Path, model, *, rate: float | None = None) -> Clip:
    """A capture as a clip of ``model``'s sliders (see the module text): one LINEAR key per
    row, the extra columns beside.  ``rate``: the frame rate when the file does not show it."""
    path = Path(path)
    text = read_text(path, "a CSV file")
    text = text.lstrip("\ufeff")
    first_line = [cell.strip().strip('"').lower() for cell in text.split("\n", 1)[0].split(",")]
    counted = first_line[1:2] == ["blendshapecount"]  # a column of counts, never read
    header, timecodes, values = read_number_table(path, text, "value", skipped=int(counted))
    if not timecodes:
        raise InputError(path, "a capture needs a header and at least one frame")
    header = [cell.strip() for cell in header]
    if header[:1] != ["Timecode"] and header[0].lower() != "timecode":
        raise InputError(path, 'a capture\'s first column must be "Timecode"')
    first_value = 1 + int(counted)
    columns = header[first_value:]
    if len(set(columns)) != len(columns):
        raise InputError(path, "a column appears twice in the header")
    if len(timecodes) * max(len(columns), model.n_targets) > LIMITS.max_curve_values:
        raise InputError(path, f"more than {LIMITS.max_curve_values} values (the limit)")
    names = NameIndex(model.names)
    sliders, slider_columns, extra_columns, missing = [], [], [], []
    for k, column in enumerate(columns):
        if arkit_name(column) is not None:
            index = names.find(column)
            if index is None:
                missing.append(column)
            elif index in sliders:
                raise InputError(path, f"{column} and another column both set {model.names[index]}")
            else:
                sliders.append(index)
                slider_columns.append(k)
        else:
            extra_columns.append(k)
    if not sliders:
        raise InputError(path, "no column of this capture names a target of the model")
    seconds, frames = [], []
    for line, timecode in enumerate(timecodes, start=2):
        try:
            whole, frame = parse_timecode(timecode)
        except ValueError as error:
            raise InputError(path, f"line {line}: {error}") from None
        seconds.append(whole)
        frames.append(frame)
    if not np.all(np.isfinite(values)):
        raise InputError(path, "the capture contains NaN or Inf")
    if np.abs(values).max(initial=0.0) > LIMITS.max_coordinate:
        raise InputError(path, "a value beyond the limits")
    seconds, frames = np.array(seconds, dtype=np.float64), np.array(frames)
    rate = _capture_rate(path, seconds, frames, rate)
    if frames.max() >= rate:
        raise InputError(path, f"frame numbers reach {frames.max():g}, at {rate:g} fps")
    times = seconds + frames / rate
    start = float(times[0])
    times = times - start
    if np.any(np.diff(times) <= 0):
        line = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 3
        raise InputError(path, f"line {line}: the timecode does not increase")
    notes = []
    if missing:
        notes.append(
            f"{len(missing)} capture columns have no target on this rig and are left out: "
            + ", ".join(missing)
        )
    extra_names = tuple(columns[k] for k in extra_columns)
    extra = None
    if extra_columns:
        extra = Track(np.arange(len(extra_columns)), times, values[:, extra_columns])
    track = Track(np.array(sliders, dtype=np.int64), times, values[:, slider_columns])
    rest = np.clip(np.zeros(model.n_targets), model.ranges[:, 0], model.ranges[:, 1])
    return Clip(path.stem, (track,), rest, rate, extra_names, extra, start, tuple(notes))


def _capture_rate(path: Path, seconds: np.ndarray, frames: np.ndarray, rate) -> float:
    """The rate the frame numbers show (they count to rate - 1 before the seconds turn), else
    ``rate``; InputError when neither says."""
    if rate is not None:
        try:
            return check_rate(rate)
        except ValueError as error:
            raise InputError(None, str(error)) from None
    turned = np.flatnonzero(np.diff(seconds) > 0)
    if turned.size:
        highest = float(frames[turned].max())  # the last frame before a second turns
        for common in COMMON_RATES:
            if highest < common <= highest + 2:
                return float(common)
        return float(math.floor(highest) + 1)
    raise NoRateError(
        path,
        "the timecodes do not show the frame rate (the take is under a second): give it",
    )


def write_capture_csv(
    path: str | Path, clip: Clip, model, frames: np.ndarray, times: np.ndarray | None = None
) -> None:
    """``frames`` ((F, m) weights at ``times``, seconds from the clip's start; default every
    frame at the clip's rate) as a capture: the 52 coefficients (from the rig's targets by
    name; 0 where it has none), then the clip's extra columns sampled at the same times,
    timecodes from the clip's start."""
    rate = clip.rate
    if rate is None:
        raise ValueError("a capture needs a frame rate")
    frames = np.asarray(frames, dtype=np.float64)
    times = np.arange(len(frames)) / rate if times is None else np.asarray(times, np.float64)
    names = NameIndex(model.names)
    found = [names.find(column) for column in CAPTURE_COEFFICIENTS]
    extra = clip.extra.sample(times) if clip.extra is not None else np.zeros((len(frames), 0))

    columns = np.zeros((len(frames), len(found)))
    for k, index in enumerate(found):
        if index is not None:
            columns[:, k] = frames[:, index]
    count = len(CAPTURE_COEFFICIENTS) + len(clip.extra_names)
    firsts = [f"{format_timecode(clip.start + t, rate)},{count}" for t in times]

    def dump(file):
        writer = csv.writer(file, lineterminator="\n")
        writer.writerow(["Timecode", "BlendShapeCount", *CAPTURE_COEFFICIENTS, *clip.extra_names])
        write_number_rows(file, firsts, np.concatenate([columns, extra], axis=1))

    write_atomic(path, dump)
