"""The ``blendatten`` command.

Bad input (a missing or malformed file, an unknown target, a vertex out of range) ends with one
line on stderr naming the file and the problem and exit status 2; nothing is written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import InputError

EXIT_BAD_INPUT = 2


def _alpha(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (inf allowed), got {text}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="blendatten",
        description="Pose blendshape faces without interference (selected motion attenuation).",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    attenuate = commands.add_parser(
        "attenuate",
        help="correct a pose or an animation curve so that selected coordinates stay put",
        description=(
            "Correct the slider move from REF to WEIGHTS so that the selected coordinates move as "
            "little as possible while the rest of the face moves as asked."
        ),
    )
    attenuate.add_argument("model", metavar="MODEL", nargs="?", help="model file (.npz)")
    attenuate.add_argument("--select", required=True, metavar="SEL.json", help="selection set")
    attenuate.add_argument(
        "--weights",
        required=True,
        metavar="W.json|FRAMES.csv",
        help='slider weights {"weights": {name: value}}, or a CSV curve "frame,<name>,..."',
    )
    attenuate.add_argument(
        "--ref", metavar="REF.json", help="weights when attenuation was engaged (default: zeros)"
    )
    attenuate.add_argument(
        "--alpha", type=_alpha, metavar="A", help="trade-off a (default: unselected/selected ratio)"
    )
    attenuate.add_argument(
        "--free",
        default="all",
        metavar="all|used|NAME,NAME",
        help="which sliders may be corrected (default all)",
    )
    attenuate.add_argument(
        "--bounds", action="store_true", help="keep corrected weights inside the slider ranges"
    )
    attenuate.add_argument("--out", required=True, metavar="OUT.json|OUT.csv")
    attenuate.set_defaults(handler=_attenuate)
    return parser


def _load(model_path: str | None):
    from .io import load_model
    from .resources import default_model

    return default_model() if model_path is None else load_model(model_path)


def _attenuate(args: argparse.Namespace) -> int:
    from .io import (
        read_frames_csv,
        read_selection,
        read_weights,
        write_frames_csv,
        write_json,
    )
    from .solver import AttenuationSolver

    model = _load(args.model)
    selection = read_selection(args.select, model)
    curve = Path(args.weights).suffix.lower() == ".csv"
    out = Path(args.out)
    expected = ".csv" if curve else ".json"
    if out.suffix.lower() != expected:
        raise InputError(out, f"the output must be a {expected} file for a {expected} --weights")
    if not out.parent.is_dir():
        raise InputError(out, "the output folder does not exist")
    w_ref = read_weights(args.ref, model) if args.ref else np.zeros(model.n_targets)

    free: str | list[str] = args.free
    if free not in ("all", "used"):
        free = [name.strip() for name in free.split(",") if name.strip()]
    try:
        solver = AttenuationSolver(model, selection, free=free, bounds=args.bounds)
        if args.alpha is not None:
            solver.alpha = args.alpha
    except ValueError as error:
        raise InputError(None, str(error)) from None

    if curve:
        labels, columns, frames = read_frames_csv(args.weights, model)
        applied = solver.solve_many(frames, w_ref)
        # The input's columns first, then any other slider the correction moved.
        changed = np.flatnonzero(np.abs(applied).max(axis=0) > 0)
        extra = [model.names[i] for i in changed if model.names[i] not in set(columns)]
        write_frames_csv(out, labels, columns + extra, model, applied)
        print(f"corrected {len(labels)} frames (a = {solver.alpha:.6g}); wrote {out}")
    else:
        w_slider = read_weights(args.weights, model)
        applied = solver.solve(w_slider, w_ref)
        metrics = solver.metrics
        result = {
            "weights": model.weight_mapping(applied),
            "alpha": solver.alpha,
            "metrics": metrics.as_dict(),
        }
        if solver.status:
            result["status"] = solver.status
        write_json(out, result)
        removed = 100.0 * metrics.selected_motion_removed
        print(
            f"a = {solver.alpha:.6g}: selected motion {metrics.selected_motion_before:.6g} -> "
            f"{metrics.selected_motion_after:.6g} ({removed:.1f}% removed), unselected deviation "
            f"{100.0 * metrics.unselected_deviation:.1f}%; wrote {out}"
        )
    if solver.status:
        print(solver.status)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.handler(args)
    except InputError as error:
        print(f"blendatten: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
