"""``blendatten manipulate``: direct manipulation from the command line (drags, pins, a held
selection), as :mod:`blendatten_core.manipulation` solves it."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.files import check_output_path
from ..units import format_mm
from .options import (
    HoldShare,
    add_alpha,
    add_few_sliders,
    check_vertices,
    drag_argument,
    load_model_arguments,
    vertex_argument,
)

NAME = "manipulate"
HELP = "drag vertices and let the sliders follow, holding pins and a selection"


def add(commands, shared: argparse.ArgumentParser) -> None:
    manipulate = commands.add_parser(
        NAME,
        parents=[shared],
        help=HELP,
        description=(
            "Move each --drag vertex by its displacement (in the model's units) from the pose "
            "--weights: the slider values whose pose comes nearest, keeping --pin vertices where "
            "they are and the --select coordinates as still as a allows, within the slider "
            "ranges.  Writes the weights and how near each vertex came."
        ),
    )
    manipulate.add_argument(
        "--weights", metavar="W.json", help="the pose the drag starts from (default: the rig's)"
    )
    manipulate.add_argument(
        "--drag",
        required=True,
        action="append",
        type=drag_argument,
        metavar="VERTEX:dx,dy,dz",
        help="a vertex and where it should move (repeat for more vertices)",
    )
    manipulate.add_argument(
        "--pin",
        action="extend",
        nargs="+",
        type=vertex_argument,
        default=[],
        metavar="VERTEX",
        help="vertices that must stay where they are (all three axes)",
    )
    manipulate.add_argument(
        "--select", metavar="SEL.json", help="coordinates to hold, with the trade-off a"
    )
    add_alpha(manipulate)
    manipulate.add_argument(
        "--unbounded", action="store_true", help="weights may leave the slider ranges"
    )
    add_few_sliders(manipulate, "drags")
    manipulate.add_argument(
        "--prior",
        choices=("local", "plain"),
        default="local",
        help="which sliders a drag prefers: local (default) those that own the dragged region "
        "and those in use; plain: all alike (Lewis and Anjyo)",
    )
    manipulate.add_argument(
        "--mirror",
        action="store_true",
        help="drag each vertex's mirror image too, by the mirrored displacement (X-mirror)",
    )
    manipulate.add_argument("--out", required=True, metavar="OUT.json")
    manipulate.set_defaults(handler=run)


#: A drag may ask for at most this many times the face (the region the targets move): beyond
#: it the request is a typo (metres for millimetres), which no pose can follow.
DRAG_SPAN_LIMIT = 10.0


def run(args: argparse.Namespace) -> int:
    from ..io import read_selection, read_weights, write_json
    from ..manipulation import (
        PRIORS,
        DragTarget,
        ManipulationSettings,
        ManipulationSolver,
        mirrored_drags,
    )
    from ..metrics import drag_locality
    from ..selection import Selection

    out = Path(args.out)
    if out.suffix.lower() != ".json":
        raise InputError(out, "the output must be a .json file")
    share = args.alpha if isinstance(args.alpha, HoldShare) else None
    if args.alpha is not None and not args.select:
        raise InputError(None, "--alpha is the weight of the --select coordinates; give both")
    check_output_path(out)
    model = load_model_arguments(args)
    source = args.model or "embedded face"
    dragged = [vertex for vertex, _ in args.drag]
    check_vertices(source, dragged + args.pin, model.n_vertices)
    for vertex in dict.fromkeys(dragged + args.pin):
        how = ["dragged"] * dragged.count(vertex) + ["pinned"] * args.pin.count(vertex)
        if len(how) > 1:
            both = "both dragged and pinned" if len(set(how)) > 1 else f"{how[0]} twice"
            raise InputError(None, f"vertex {vertex} is {both}: each vertex is one or the other")
    face = max(model.moved_span, model.delta_threshold, 1e-300)
    for vertex, displacement in args.drag:
        length = float(np.abs(displacement).max())  # no squares: they could overflow
        if length > DRAG_SPAN_LIMIT * face:
            raise InputError(
                None,
                f"the drag of vertex {vertex} asks for {format_mm(length, model.units)}, over "
                f"{DRAG_SPAN_LIMIT:g} times the face ({format_mm(face, model.units)} across)",
            )
    w_start = read_weights(args.weights, model) if args.weights else model.default_weights
    held = read_selection(args.select, model) if args.select else Selection()
    locality, used_cost = PRIORS[args.prior]
    settings = ManipulationSettings(
        pins=tuple(args.pin), held=held, alpha=None if share else args.alpha,
        bounds=not args.unbounded, sparse=args.few_sliders, locality=locality,
        used_cost=used_cost,
    )  # fmt: skip
    solver = ManipulationSolver(model, settings)
    drags = [DragTarget.along(vertex, displacement) for vertex, displacement in args.drag]
    if args.mirror:
        drags = _mirrored(model, source, drags, args.pin, mirrored_drags)
    try:
        if share is not None:
            solver.alpha_removing(w_start, drags, share.fraction)
        result = solver.solve(w_start, drags, compare=True)
    except (ValueError, np.linalg.LinAlgError) as error:
        raise InputError(source, f"the drag cannot be solved ({error})") from None
    record = {
        "weights": model.weight_mapping(result.weights),
        "drags": [
            {"vertex": drag.vertex, "displacement": list(drag.displacement)} for drag in drags
        ],
        "pins": list(args.pin),
        "alpha": None if not held else (solver.alpha if np.isfinite(solver.alpha) else "inf"),
        "bounded": not args.unbounded,
        "few_sliders": args.few_sliders,
        "prior": args.prior,
        "mirror": args.mirror,
        "metrics": {
            **result.as_dict(model.to_mm),
            "locality": drag_locality(model, [d.vertex for d in drags], result.change),
        },
    }
    held_text = ""
    if held:
        held_text = (
            f", held motion {format_mm(result.held_motion_unheld, model.units)} -> "
            f"{format_mm(result.held_motion, model.units)} (a = {solver.alpha:.6g})"
        )
    pins_text = f", pins moved {format_mm(result.pin_motion, model.units)}" if args.pin else ""
    stopped = "" if result.converged else " (the solve stopped early: the nearest pose it found)"
    locality = record["metrics"]["locality"]
    summary = (
        f"reached within {format_mm(max(result.reach_errors), model.units)}{pins_text}"
        f"{held_text}, {result.sliders_changed} sliders changed ({100 * locality:.0f}% of the "
        f"change local){stopped}; wrote {out}"
    )
    write_json(out, record)
    print(summary)
    if share is not None and result.held_motion_unheld:
        removed = 1.0 - result.held_motion / result.held_motion_unheld
        if removed < share.fraction * (1.0 - 1e-6):
            print(
                f"no a removes {100 * share.fraction:g}% of this drag's held motion within the "
                f"slider ranges: a = {solver.alpha:.6g} removes {100 * removed:.1f}%"
            )
    return 0


def _mirrored(model, source, drags, pins, mirrored_drags):
    """The drags with their mirror images (``--mirror``), or an InputError naming the vertex
    that has none, or whose image is pinned."""
    with_images, unmatched = mirrored_drags(model, drags)
    if unmatched:
        raise InputError(source, f"vertex {unmatched[0]} has no mirror image across the "
                                 "symmetry plane (--mirror)")  # fmt: skip
    for drag in with_images[len(drags) :]:
        if drag.vertex in pins:
            raise InputError(None, f"vertex {drag.vertex}, the mirror image of a dragged "
                                   "vertex, is pinned (--mirror)")  # fmt: skip
    return with_images
