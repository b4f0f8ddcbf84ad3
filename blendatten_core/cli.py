"""The ``blendatten`` command.

Bad input (a missing or malformed file, an unknown target, a vertex out of range) ends with one
line on stderr naming the file and the problem and exit status 2; nothing is written.
"""

from __future__ import annotations

import os

# Before numpy loads: OpenBLAS worker threads spin after each small product and starve other
# threads (the software rasteriser's among them); the core's products gain nothing from them.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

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

    example = commands.add_parser(
        "example",
        help="show interference and its correction on the embedded face (the default command)",
        description=(
            "Place the left upper eyelid, move three sliders that disturb it, and compare the "
            "result without and with attenuation.  With --out, also write the selection and "
            "weight files to try `blendatten attenuate` on."
        ),
    )
    example.add_argument("model", metavar="MODEL", nargs="?", help="an ARKit-named rig (.npz)")
    example.add_argument("--out", metavar="DIR", help="write sel.json, w.json and ref.json here")
    example.set_defaults(handler=_example)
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


def _example(args: argparse.Namespace) -> int:
    from .examples import eyelid_case
    from .io import write_json
    from .solver import AttenuationSolver

    model = _load(args.model)
    try:
        case = eyelid_case(model)
    except ValueError as error:
        raise InputError(args.model, f"the example needs ARKit target names ({error})") from None
    print(
        f"{args.model or 'embedded face'}: {model.n_vertices} vertices, "
        f"{0 if model.faces is None else len(model.faces)} triangles, {model.n_targets} targets"
    )
    print(f"case: {case.title}")
    held = case.selection.vertices
    solver = AttenuationSolver(model, case.selection)
    print(
        f"selected: vertices {', '.join(map(str, held))} (all axes); "
        f"default a = {solver.default_alpha:.1f}\n"
    )

    def held_motion_mm(weights: np.ndarray) -> float:
        motion = (model.deltas @ (weights - case.w_ref)).reshape(-1, 3)[held]
        return 1000.0 * float(np.linalg.norm(motion, axis=1).max())

    print(f"{'':28}{'held points move':>17}{'selected motion':>17}{'rest of the move':>18}")
    print(f"{'':28}{'(max, mm)':>17}{'removed':>17}{'deviates by':>18}   corrections")
    print(f"{'without attenuation':28}{held_motion_mm(case.w_slider):>17.2f}{'0%':>17}{'0%':>18}")
    for label, free, bounds in [
        ("attenuated, all sliders", "all", False),
        ("attenuated, sliders in use", "used", False),
        ("attenuated, within ranges", "all", True),
    ]:
        solver.free, solver.bounds = free, bounds
        applied = solver.solve(case.w_slider, case.w_ref)
        metrics = solver.metrics
        change = applied - case.w_slider
        biggest = np.argsort(-np.abs(change))[:3]
        corrections = ", ".join(
            f"{model.names[i]} {change[i]:+.2f}" for i in biggest if abs(change[i]) >= 0.005
        )
        print(
            f"{label:28}{held_motion_mm(applied):>17.2f}"
            f"{100 * metrics.selected_motion_removed:>16.0f}%"
            f"{100 * metrics.unselected_deviation:>17.1f}%   {corrections}"
        )
    if args.out:
        out = Path(args.out)
        if not out.is_dir():
            raise InputError(out, "no such folder")
        write_json(out / "sel.json", case.selection.to_json())
        nonzero = lambda w: {k: v for k, v in model.weight_mapping(w).items() if v}  # noqa: E731
        write_json(out / "w.json", {"weights": nonzero(case.w_slider)})
        write_json(out / "ref.json", {"weights": nonzero(case.w_ref)})
        print(
            f"\nwrote {out / 'sel.json'}, w.json and ref.json; try:\n  blendatten attenuate "
            f"--select {out / 'sel.json'} --weights {out / 'w.json'} --ref {out / 'ref.json'} "
            f"--out {out / 'out.json'}"
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        # Until the posing window exists, the default is the interference example.
        args = parser.parse_args(["example", *(argv or [])])
    try:
        return args.handler(args)
    except InputError as error:
        print(f"blendatten: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
