"""What every command shares: the options that say how a model is read (and the model they
name, loaded), how a clip is read, ``a``, and the argument types with their one-line errors."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..units import UNITS, UP_AXES


def strength_argument(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


def drag_argument(text: str) -> tuple[int, tuple[float, float, float]]:
    """``VERTEX:dx,dy,dz`` for argparse."""
    vertex, colon, rest = text.partition(":")
    problem = f"expected VERTEX:dx,dy,dz (a vertex index and a finite displacement), got {text!r}"
    try:
        displacement = tuple(float(part) for part in rest.split(","))
    except ValueError:
        displacement = ()
    if not colon or len(displacement) != 3 or not np.all(np.isfinite(displacement)):
        raise argparse.ArgumentTypeError(problem)
    return vertex_argument(vertex, problem), displacement


def vertex_argument(text: str, problem: str | None = None) -> int:
    """A vertex index for argparse (an integer: whether the model has it, the command checks
    with :func:`check_vertices`, which names its range)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            problem or f"expected a vertex index, got {text!r}"
        ) from None


def check_vertices(source, vertices, n: int) -> None:
    """InputError on ``source`` (the model) naming the first of ``vertices`` outside 0..n-1."""
    for vertex in vertices:
        if not 0 <= vertex < n:
            raise InputError(source, f"vertex {vertex} is out of range (0..{n - 1})")


@dataclass(frozen=True)
class HoldShare:
    """``--alpha hold=F``: the ``a`` that removes the share ``F`` of the selected motion."""

    fraction: float


def alpha_argument(text: str) -> float | HoldShare:
    """``a`` (>= 0, ``inf`` allowed), or ``hold=F``: the ``a`` that removes the share F (0..1)
    of this move's selected motion."""
    if text.startswith("hold="):
        try:
            fraction = float(text[5:])
        except ValueError:
            fraction = np.nan
        if not 0.0 < fraction < 1.0:
            raise argparse.ArgumentTypeError(
                f"hold=F takes the share of the selected motion to remove, 0 < F < 1, got {text}"
            )
        return HoldShare(fraction)
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (inf allowed), got {text}")
    return value


def parse_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` as a pair of pixels (16 to 8192 each), for argparse."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise argparse.ArgumentTypeError(f"size must be between 16 and 8192 pixels, got {text}")
    return width, height


MODEL_HELP = "model file (.glb, .gltf, .npz, or a neutral .obj); default: the embedded face"


def model_options() -> argparse.ArgumentParser:
    """MODEL and the options of how it is read (OBJ target sets, units, up axis), shared by
    every command that reads a model."""
    options = argparse.ArgumentParser(add_help=False)
    options.add_argument("model", metavar="MODEL", nargs="?", help=MODEL_HELP)
    options.add_argument(
        "--targets",
        metavar="DIR|GLOB",
        help="the target OBJs (or MakeHuman .target files) of a neutral OBJ (default: targets/)",
    )
    options.add_argument(
        "--delta", action="store_true", help="the target OBJs hold deltas, not whole posed faces"
    )
    options.add_argument(
        "--units",
        choices=tuple(UNITS),
        help="the model's length unit (default: metres for glTF, stored in NPZ, else guessed "
        "from the size of the region the targets move)",
    )
    options.add_argument(
        "--up",
        choices=UP_AXES,
        help="the model's up axis (default: y for glTF, else guessed from the targets that move "
        "the face down; z for Z-up files)",
    )
    return options


def add_clip_options(command: argparse.ArgumentParser) -> None:
    """How a clip given as --weights is read: its rate and, for glTF, which animation."""
    command.add_argument(
        "--rate", type=float, metavar="FPS", help="frames per second, where the file does not say"
    )
    command.add_argument(
        "--animation",
        metavar="NAME|INDEX",
        help="which animation of a glTF --weights (default: the first)",
    )


def add_alpha(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--alpha",
        type=alpha_argument,
        metavar="A",
        help="trade-off a (default: unselected/selected ratio); hold=F (one pose, or a drag): "
        "the a that removes the share F of the selected motion, e.g. hold=0.9",
    )


def add_few_sliders(command: argparse.ArgumentParser, what: str) -> None:
    """``--few-sliders [S]``: prefer ``what`` changing few sliders (attenuate, manipulate)."""
    from ..solver import FEW_SLIDERS

    command.add_argument(
        "--few-sliders",
        nargs="?",
        type=strength_argument,
        const=FEW_SLIDERS,
        default=0.0,
        metavar="S",
        help=f"prefer {what} that change few sliders (an L1 term; S from 0 to 1, relative to "
        f"the move, {FEW_SLIDERS:g} when not given)",
    )


class Progress:
    """Reports the progress of loads that take more than a second, on stderr."""

    DELAY = 1.0

    def __init__(self, what: str):
        self.what = what
        self.start = time.monotonic()
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if now - self.start < self.DELAY or (
            now - self.last < (0.25 if self.tty else 1.0) and done < total
        ):
            return
        self.last = now
        start = "\r" if self.tty else ""
        end = "\n" if (not self.tty or done >= total) else ""
        message = f"{start}loading {self.what}: {done}/{total}"
        print(message, end=end, file=sys.stderr, flush=True)


def load_model_arguments(args: argparse.Namespace):
    """The model a command line names (MODEL and the model options), or the embedded face."""
    from ..io import load_model
    from ..io.models import with_chosen_axes
    from ..resources import default_model

    if args.model is None:
        if args.targets or args.delta:
            raise InputError(None, "--targets and --delta need a MODEL (a neutral .obj)")
        return with_chosen_axes(default_model(), units=args.units, up=getattr(args, "up", None))
    return load_model(
        args.model,
        targets=args.targets,
        delta=args.delta,
        progress=Progress(args.model),
        units=args.units,
        up=getattr(args, "up", None),
    )


def part_names(text: str) -> list[str]:
    """``PART[,PART...]`` for argparse (names as ``info`` lists them)."""
    names = [name.strip() for name in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected PART[,PART...], got {text!r}")
    return names


def part_options(*, show: bool = True) -> argparse.ArgumentParser:
    """``--hide`` (and ``--show``): which mesh parts a figure draws and may hold points on.
    Figures leave out the shells over the eyes (tear line, cornea, eye occlusion) unless
    shown."""
    options = argparse.ArgumentParser(add_help=False)
    options.add_argument(
        "--hide", type=part_names, action="extend", default=[], metavar="PART[,PART...]",
        help="leave these mesh parts out (names as `info` lists them)",
    )  # fmt: skip
    if show:
        options.add_argument(
            "--show", type=part_names, action="extend", default=[], metavar="PART[,PART...]",
            help="draw these parts too (the shells over the eyes are left out otherwise)",
        )  # fmt: skip
    return options


def shown_parts(args: argparse.Namespace, model) -> np.ndarray:
    """(p,) bool: the parts this command line's figure draws (see :func:`part_options`)."""
    from ..parts import figure_parts

    try:
        return figure_parts(model, args.hide, getattr(args, "show", []))
    except ValueError as error:
        raise InputError(args.model, str(error)) from None


def model_arguments(args: argparse.Namespace) -> list[str]:
    """The MODEL and model options of this command line, to repeat in a suggested one."""
    words: list[str] = []
    if args.model is not None:
        words.append(args.model)
    if args.targets:
        words += ["--targets", args.targets]
    if args.delta:
        words.append("--delta")
    if args.units:
        words += ["--units", args.units]
    if getattr(args, "up", None):
        words += ["--up", args.up]
    return words
