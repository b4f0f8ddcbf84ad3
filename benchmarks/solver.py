#!/usr/bin/env python3
"""Solver benchmark: per-frame solve, selection change and ``a`` change against the literal formula,
and the constrained solves (slider ranges, few sliders) on a realistic drag.

    python benchmarks/solver.py [--quick] [--json] [--repeat N] [--manipulation] [--held]

Synthetic rigs with realistic sparsity: vertices on a square patch of skin, each target a smooth
bump over a local disc covering 2-10% of the vertices.  Selections are compact clusters of
vertices with all three axes selected (k coordinates = k/3 vertices), where the targets act.

The constrained solves follow a realistic drag: every slider at 0 with range [0, 1] (so that the
unconstrained correction pushes many of them below 0 and the active set is large) except the five
targets that move the selection most, in use at 0.3-0.7, with attenuation engaged on that pose; the
sixth is dragged smoothly from 0 to 1 and back over 120 frames.

Columns (medians, one run):
  model        G = D^T D and its eigendecomposition, once per model (s)
  selection    a selection change (configure) plus the first solve after it (ms)
  alpha        an ``a`` change plus the solve after it (us)
  frame        a solve with new slider values (us)
  drag         a frame of the drag with slider ranges respected (``bounds=True``) (us)
  jump         the dragged slider set far (0.05 <-> 0.95) in one frame, with ranges (us)
  bsel         a selection change plus the first solve with ranges, mid-drag, selections cycling
               between three clusters, each with its own pose (ms)
  few          a frame of the drag with ranges and the few-sliders preference (FEW_SLIDERS) (us)
  literal      the paper's formula taken literally: P and Q from the 3n rows, then a solve (ms)
  ratio        literal / frame

After the table: on the embedded face, how many sliders the correction changes by more than 0.01
under each policy, and how much of the selected motion it removes.

Then direct manipulation (blendatten_core.manipulation), at each n and m with k = 18 held
coordinates engaged: one vertex dragged in the view plane around a circle (120 mouse moves, the
radius a typical target's motion) with two vertices pinned, from a neutral face whose sliders all
sit at 0 in [0, 1] (so that slider ranges bind many sliders):
  rows ms      the first move of a drag: the drag's rows gathered and factorised (ms)
  move us      a mouse move without slider ranges (us)
  bounded us   a mouse move within the ranges (us)
  solves       face solves per bounded move: median, and the most of any move
  compare us   a bounded move plus the same drag without the hold (the live before/after) (us)
(``--manipulation`` measures only this table.)  ``--held``: the same table for holds of 10 to
5,000 vertices (k = 3 x held vertices) on 26,719 x 57 (an ICT-style head's size) and of 10 and
2,000 on 24,000 x 669: a large hold enters the drag through ``S^T L S`` (m x m), so its moves
cost what a small one's do; "rows ms" then includes forming ``S^T L S`` once for the selection.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from timing import timed

from blendatten_core import AttenuationSolver, BlendshapeModel, Selection, examples, literal_solve
from blendatten_core.manipulation import DragTarget, ManipulationSettings, ManipulationSolver
from blendatten_core.resources import default_model
from blendatten_core.solver import FEW_SLIDERS

FULL = {"n": (5_000, 50_000, 200_000), "m": (52, 300, 1000), "k": (18, 300, 3000)}
QUICK = {"n": (5_000, 50_000), "m": (52, 300), "k": (18, 300)}
#: ``--held``: (vertices, targets) -> held vertex counts.
HELD_ROWS = {(26_719, 57): (10, 1000, 3500, 5000), (24_000, 669): (10, 2000)}


def grid_quads(n: int) -> np.ndarray:
    """(q, 4) the quads of :func:`synthetic_rig`'s square grid of ``n`` vertices."""
    side = int(np.ceil(np.sqrt(n)))
    y, x = np.mgrid[0 : side - 1, 0 : side - 1]
    a = (y * side + x).ravel()
    quads = np.column_stack([a, a + 1, a + side + 1, a + side])
    return quads[(quads < n).all(axis=1)]


def synthetic_rig(n: int, m: int, seed: int = 0) -> BlendshapeModel:
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), axis=-1).reshape(-1, 2)[:n]
    uv = grid / side
    neutral = np.column_stack([uv, 0.1 * np.sin(3 * uv[:, 0]) * np.cos(2 * uv[:, 1])])
    data, indices, indptr = [], [], [0]
    for _ in range(m):
        fraction = rng.uniform(0.02, 0.10)
        radius = np.sqrt(fraction / np.pi)
        centre = rng.uniform(radius, 1 - radius, size=2)
        distance = np.linalg.norm(uv - centre, axis=1) / radius
        inside = np.flatnonzero(distance < 1.0)
        falloff = 0.5 * (1 + np.cos(np.pi * distance[inside]))  # smooth bump, 0 at the rim
        direction = rng.normal(size=3) * 0.01
        values = falloff[:, None] * direction[None] * (1 + 0.2 * rng.normal(size=(inside.size, 3)))
        rows = (3 * inside[:, None] + np.arange(3)).ravel()
        data.append(values.ravel())
        indices.append(rows)
        indptr.append(indptr[-1] + rows.size)
    D = sp.csc_matrix(
        (np.concatenate(data), np.concatenate(indices), np.array(indptr)), shape=(3 * n, m)
    )
    return BlendshapeModel(neutral, D, [f"target{i}" for i in range(m)])


def cluster_selection(model: BlendshapeModel, k: int, seed: int) -> Selection:
    """k coordinates: the k/3 active vertices nearest to a random active vertex, all axes."""
    rng = np.random.default_rng(seed)
    active = np.flatnonzero(model.active_coordinates.reshape(-1, 3).any(axis=1))
    centre = model.neutral[rng.choice(active)]
    nearest = active[np.argsort(np.linalg.norm(model.neutral[active] - centre, axis=1))]
    return Selection.from_vertices(nearest[: k // 3])


def drag_pose(model: BlendshapeModel, selection: Selection) -> tuple[np.ndarray, int]:
    """The drag's reference pose (five sliders in use, the targets that move the selection most)
    and the slider it drags (the sixth)."""
    S = model.selected_rows(selection.coordinates)
    order = np.argsort(-np.linalg.norm(S, axis=0), kind="stable")
    reference = np.zeros(model.n_targets)
    used = order[: min(5, model.n_targets - 1)]
    reference[used] = [0.6, 0.4, 0.5, 0.3, 0.7][: used.size]
    return reference, int(order[used.size])


def posed(reference: np.ndarray, dragged: int, value: float) -> np.ndarray:
    sliders = reference.copy()
    sliders[dragged] = value
    return sliders


def constrained(model: BlendshapeModel, selections, repeat: int) -> dict[str, float]:
    """Drag frame, jump and selection change with slider ranges; a drag frame with few sliders."""
    poses = [drag_pose(model, selection) for selection in selections]
    reference, dragged = poses[0]
    sweep = [posed(reference, dragged, 0.5 - 0.5 * np.cos(2 * np.pi * i / 120)) for i in range(120)]

    def drag(sparse: float) -> float:
        solver = AttenuationSolver(model, selections[0], bounds=True, sparse=sparse)
        solver.solve(sweep[0], reference)
        frames = itertools.cycle(sweep)
        return timed(lambda: solver.solve(next(frames), reference), repeat) * 1e6

    times = {"drag_us": drag(0.0), "few_us": drag(FEW_SLIDERS)}
    solver = AttenuationSolver(model, selections[0], bounds=True)
    jumps = itertools.cycle([posed(reference, dragged, 0.05), posed(reference, dragged, 0.95)])
    solver.solve(next(jumps), reference)
    times["jump_us"] = timed(lambda: solver.solve(next(jumps), reference), max(10, repeat // 10))
    times["jump_us"] *= 1e6
    changes = itertools.cycle(
        [(s, r, posed(r, d, 0.5)) for s, (r, d) in zip(selections, poses, strict=True)]
    )

    def change_selection():
        selection, reference, sliders = next(changes)
        solver.configure(selection=selection)
        solver.solve(sliders, reference)

    times["bounded_selection_ms"] = timed(change_selection, max(6, repeat // 30)) * 1e3
    return times


POLICIES = (
    ("unbounded", "all", False, 0.0),
    ("unbounded, used", "used", False, 0.0),
    ("bounded", "all", True, 0.0),
    ("bounded + few", "all", True, FEW_SLIDERS),
)


def policy_counts() -> list[dict]:
    """On the embedded face: sliders the correction changes by more than 0.01, and the selected
    motion removed, for the eyelid and mouth-corner cases under each policy."""
    face = default_model()
    rows = []
    for name, case in (("eyelid", examples.eyelid_case), ("mouth", examples.mouth_corners_case)):
        case = case(face)
        solver = AttenuationSolver(face, case.selection)
        for label, free, bounds, sparse in POLICIES:
            solver.configure(free=free, bounds=bounds, sparse=sparse)
            outcome = solver.solve(case.w_slider, case.w_ref)
            rows.append(
                {
                    "case": name,
                    "policy": label,
                    "changed": int((np.abs(outcome.weights - case.w_slider) > 0.01).sum()),
                    "removed": outcome.metrics.selected_motion_removed,
                }
            )
    return rows


def print_counts(rows: list[dict], file=sys.stdout) -> None:
    print("# embedded face: sliders changed by > 0.01 (selected motion removed)", file=file)
    print(f"{'case':8}" + "".join(f"{label:>18}" for label, *_ in POLICIES), file=file)
    for case in dict.fromkeys(row["case"] for row in rows):
        cells = [
            f"{row['changed']} ({100 * row['removed']:.0f}%)" for row in rows if row["case"] == case
        ]
        print(f"{case:8}" + "".join(f"{cell:>18}" for cell in cells), file=file)


def manipulation(model: BlendshapeModel, held: Selection, repeat: int) -> dict[str, float]:
    """Mouse moves of one drag with two pins and a held selection (module text)."""
    active = np.flatnonzero(model.active_coordinates.reshape(-1, 3).all(axis=1))
    held_vertices = set(held.vertices.tolist())
    candidates = [int(v) for v in active if int(v) not in held_vertices]
    dragged, pins = candidates[len(candidates) // 2], (candidates[0], candidates[-1])
    reach = float(np.linalg.norm(model.selected_rows(3 * dragged + np.arange(3)), axis=0).max())
    circle = [
        (reach * np.cos(2 * np.pi * i / 120) - reach, reach * np.sin(2 * np.pi * i / 120), 0.0)
        for i in range(120)
    ]
    right, up = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    moves = [DragTarget.in_plane(dragged, c, right, up) for c in circle]
    w0 = np.zeros(model.n_targets)

    def solver_for(bounds: bool) -> ManipulationSolver:
        return ManipulationSolver(model, ManipulationSettings(pins=pins, held=held, bounds=bounds))

    def first_move():
        solver_for(True).solve(w0, moves[:1])

    times = {"rows_ms": timed(first_move, max(3, repeat // 30)) * 1e3}
    for name, bounds, compare in (("move_us", False, False), ("bounded_us", True, False),
                                  ("compare_us", True, True)):  # fmt: skip
        times[name] = _mouse_moves(solver_for(bounds), w0, moves, compare, repeat) * 1e6
    solver = solver_for(True)
    solves = [solver.solve(w0, [move]).iterations for move in moves]
    times["solves"], times["most_solves"] = float(np.median(solves)), float(max(solves))
    return times


def _mouse_moves(solver: ManipulationSolver, w0, moves, compare: bool, repeat: int) -> float:
    """Median seconds of a mouse move along ``moves``, the drag's rows already gathered."""
    solver.solve(w0, moves[:1])
    cycle = itertools.cycle(moves)
    return timed(lambda: solver.solve(w0, [next(cycle)], compare=compare), repeat)


def measure(n: int, m: int, ks, repeat: int, rng) -> list[dict]:
    build = time.perf_counter()
    model = synthetic_rig(n, m)
    build = time.perf_counter() - build
    start = time.perf_counter()
    solver = AttenuationSolver(model, cluster_selection(model, 18, seed=1))
    solver.solve(np.zeros(m))  # G and its eigendecomposition: once per model
    per_model = time.perf_counter() - start
    rows = []
    for k in ks:
        selections = itertools.cycle([cluster_selection(model, k, seed=s) for s in range(3)])
        alphas = itertools.cycle([25.0, 335.0, 3000.0])
        sliders = rng.uniform(0, 1, size=(max(repeat, 3), m))
        frames = itertools.cycle(sliders)
        reference = np.zeros(m)
        first = sliders[0]

        def change_selection(selections=selections, first=first, reference=reference):
            solver.configure(selection=next(selections))
            solver.solve(first, reference)

        def change_alpha(alphas=alphas, first=first, reference=reference):
            solver.configure(alpha=next(alphas))
            solver.solve(first, reference)

        def frame(frames=frames, reference=reference):
            solver.solve(next(frames), reference)

        selection_time = timed(change_selection, max(3, repeat // 100))
        alpha_time = timed(change_alpha, repeat)
        solver.configure(alpha=None)
        frame_time = timed(frame, repeat)
        held = solver.selection
        bounded = constrained(
            model, [cluster_selection(model, k, seed=s) for s in range(3)], repeat
        )
        literal_repeat = 3 if n * m <= 50_000 * 300 else 1
        literal_time = timed(
            functools.partial(literal_solve, model, held, solver.alpha, first, reference),
            literal_repeat,
        )
        rows.append(
            {
                "n": n,
                "m": m,
                "k": k,
                "nnz": int(model.deltas.nnz),
                "build_s": build,
                "model_s": per_model,
                "selection_ms": selection_time * 1e3,
                "alpha_us": alpha_time * 1e6,
                "frame_us": frame_time * 1e6,
                **bounded,
                **({"manipulation": manipulation(model, held, repeat)} if k == 18 else {}),
                "literal_ms": literal_time * 1e3,
                "ratio": literal_time / frame_time,
            }
        )
        print_row(rows[-1], file=sys.stderr)
    return rows


HEADER = (
    f"{'n':>7} {'m':>5} {'k':>5} {'model s':>8} {'selection ms':>13} {'alpha us':>9} "
    f"{'frame us':>9} {'drag us':>8} {'jump us':>8} {'bsel ms':>8} {'few us':>7} "
    f"{'literal ms':>11} {'ratio':>9}"
)


def print_row(row: dict, file=sys.stdout) -> None:
    print(
        f"{row['n']:>7} {row['m']:>5} {row['k']:>5} {row['model_s']:>8.3f} "
        f"{row['selection_ms']:>13.2f} {row['alpha_us']:>9.1f} {row['frame_us']:>9.1f} "
        f"{row['drag_us']:>8.1f} {row['jump_us']:>8.1f} {row['bounded_selection_ms']:>8.2f} "
        f"{row['few_us']:>7.1f} {row['literal_ms']:>11.1f} {row['ratio']:>9.3g}",
        file=file,
    )


MANIPULATION_HEADER = (
    f"{'n':>7} {'m':>5} {'k':>5} {'rows ms':>8} {'move us':>8} {'bounded us':>11} "
    f"{'solves':>10} {'compare us':>11}"
)


def print_manipulation(rows: list[dict], file=sys.stdout) -> None:
    print("# direct manipulation: one vertex dragged, two pinned, k held", file=file)
    print(MANIPULATION_HEADER, file=file)
    for row in rows:
        if "manipulation" in row:
            cells = row["manipulation"]
            print(
                f"{row['n']:>7} {row['m']:>5} {row['k']:>5} {cells['rows_ms']:>8.2f} "
                f"{cells['move_us']:>8.1f} {cells['bounded_us']:>11.1f} "
                f"{cells['solves']:>5.0f} /{cells['most_solves']:>3.0f} "
                f"{cells['compare_us']:>11.1f}",
                file=file,
            )


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (a minute)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--repeat", type=int, default=300, help="repetitions of fast steps")
    parser.add_argument(
        "--manipulation", action="store_true", help="only the direct manipulation table"
    )
    parser.add_argument("--held", action="store_true", help="drags under holds of every size")
    args = parser.parse_args()
    if args.held:
        rows = []
        for (n, m), counts in HELD_ROWS.items():
            model = synthetic_rig(n, m)
            for count in counts:
                held = cluster_selection(model, 3 * count, seed=1)
                cells = manipulation(model, held, args.repeat)
                rows.append({"n": n, "m": m, "k": len(held.coordinates), "manipulation": cells})
        print(f"# {machine()}")
        print_manipulation(rows)
        return 0
    if args.manipulation:
        rows = []
        for n in (QUICK if args.quick else FULL)["n"]:
            for m in (QUICK if args.quick else FULL)["m"]:
                model = synthetic_rig(n, m)
                held = cluster_selection(model, 18, seed=1)
                cells = manipulation(model, held, args.repeat)
                rows.append({"n": n, "m": m, "k": 18, "manipulation": cells})
        print(f"# {machine()}")
        print_manipulation(rows)
        return 0
    sizes = QUICK if args.quick else FULL
    rng = np.random.default_rng(7)
    print(f"# {machine()}", file=sys.stderr)
    print(HEADER, file=sys.stderr)
    rows = []
    for n in sizes["n"]:
        for m in sizes["m"]:
            rows += measure(n, m, sizes["k"], args.repeat, rng)
    counts = policy_counts()
    print_counts(counts, file=sys.stderr)
    print_manipulation(rows, file=sys.stderr)
    if args.json:
        print(json.dumps({"machine": machine(), "rows": rows, "policies": counts}, indent=2))
    else:
        print(f"# {machine()}")
        print(HEADER)
        for row in rows:
            print_row(row)
        print_counts(counts)
        print_manipulation(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
