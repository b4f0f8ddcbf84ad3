#!/usr/bin/env python3
"""Drag priors compared: which sliders a drag moves under each prior, on three rigs.

    python benchmarks/drag_priors.py [--json]

Rigs: the embedded face (MakeHuman's mesh with the 52 ARKit Face Units), the synthetic ARKit head
with visemes of the tests (``tests/rigs.py``), and the same head where every target also drifts
the whole mesh a little (an ICT-style head with neck and shoulders).

Drags, from the rest pose and from a pose in use (the left smile at 0.4, the jaw at 0.3, the inner
brow at 0.4, the left blink at 0.3, the funnel at 0.2): each target that owns a region (smile,
frown, lower lip, outer brow, squint, sneer), its vertex of largest motion dragged by 0.6 of that
target's own motion there (a drag the owner alone can follow), alone and with the left lower
eyelid held; then the issue's plain drags of 1 cm (the corner up and out, the lower lip down, the
brow up 5 mm).  Exact drags in all three axes (``DragTarget.along``), within the slider ranges.

Columns, per prior (medians over the drags, then the worst):
  locality     the share of the change's L1 mass carried by targets whose largest motion lies
               within 2 cm of the dragged vertex (blendatten_core.metrics.drag_locality)
  reach mm     how far the vertex stays from where it was asked to go, beyond where the plain
               prior leaves it (0: as near; the plain prior's own reach in its row)
  used         the share of the change carried by sliders in use (from the pose in use only)
  new          sliders brought in (moved by more than 0.01 from 0; from the pose in use only)

A per-drag table follows: each drag's locality and reach under each prior.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the synthetic rigs

from rigs import head_model, whole_head  # noqa: E402

from blendatten_core import Selection  # noqa: E402
from blendatten_core.examples import holdable_vertices, most_moved_vertices  # noqa: E402
from blendatten_core.manipulation import (  # noqa: E402
    DragTarget,
    ManipulationSettings,
    ManipulationSolver,
)
from blendatten_core.metrics import SLIDER_CHANGE, drag_locality  # noqa: E402
from blendatten_core.names import NameIndex  # noqa: E402
from blendatten_core.resources import default_model  # noqa: E402
from blendatten_core.units import up_vector  # noqa: E402

#: (label, locality exponent, cost of a slider in use); the first is the default.
PRIORS = (
    ("local (default)", 1.0, 0.5),
    ("plain", 0.0, 1.0),
    ("local, no use", 1.0, 1.0),
    ("local x2", 2.0, 0.5),
    ("local, use 0.25", 1.0, 0.25),
)
OWNERS = ("mouthSmileLeft", "mouthFrownLeft", "mouthLowerDownLeft", "browOuterUpLeft",
          "eyeSquintLeft", "noseSneerLeft")  # fmt: skip
IN_USE = {"mouthSmileLeft": 0.4, "jawOpen": 0.3, "browInnerUp": 0.4, "eyeBlinkLeft": 0.3,
          "mouthFunnel": 0.2}  # fmt: skip
OWN_SHARE = 0.6
HELD_VERTICES = 6


def rigs():
    yield "embedded face", default_model()
    head = head_model(visemes=True)
    yield "synthetic head", head
    yield "drifting head", whole_head(head)


def drags(model):
    """(title, vertex, displacement, held) for each drag of the module text."""
    names, among = NameIndex(model.names), holdable_vertices(model)
    up = up_vector(model.up)
    lid = names.find("eyeSquintLeft")
    lid_held = Selection.from_vertices(most_moved_vertices(model, lid, HELD_VERTICES, among=among))
    motion = model.vertex_motion
    for name in OWNERS:
        target = names.find(name)
        if target is None:
            continue
        column = motion[:, target].toarray().ravel()
        vertex = int(np.argmax(np.where(among, column, -1.0)))
        own = model.deltas[3 * vertex : 3 * vertex + 3, target].toarray().ravel()
        yield f"{name}'s own", vertex, OWN_SHARE * own, Selection()
        if name != "eyeSquintLeft":  # (its own vertex is the held lid's)
            yield f"{name}'s own, lid held", vertex, OWN_SHARE * own, lid_held
    cm = model.from_mm(10.0)
    plain = (("mouthSmileLeft", "corner 1 cm up", cm * up, Selection()),
             ("mouthSmileLeft", "corner 1 cm up, lid held", cm * up, lid_held),
             ("mouthSmileLeft", "corner 1 cm out", cm * np.array([1.0, 0.0, 0.0]), Selection()),
             ("mouthLowerDownLeft", "lower lip 1 cm down", -cm * up, Selection()),
             ("browOuterUpLeft", "brow 5 mm up", 0.5 * cm * up, Selection()))  # fmt: skip
    for name, title, displacement, held in plain:
        target = names.find(name)
        if target is not None:
            vertex = int(most_moved_vertices(model, target, 1, among=among)[0])
            yield title, vertex, displacement, held


def measure():
    rows = []
    for rig, model in rigs():
        names = NameIndex(model.names)
        in_use = np.zeros(model.n_targets)
        for name, value in IN_USE.items():
            index = names.find(name)
            if index is not None:
                in_use[index] = value
        for title, vertex, displacement, held in drags(model):
            for start, w_start in (("rest", np.zeros(model.n_targets)), ("in use", in_use)):
                for label, locality, used_cost in PRIORS:
                    settings = ManipulationSettings(held=held, locality=locality,
                                                    used_cost=used_cost)  # fmt: skip
                    result = ManipulationSolver(model, settings).solve(
                        w_start, [DragTarget.along(vertex, displacement)]
                    )
                    change = np.abs(result.change)
                    used = np.abs(w_start) > SLIDER_CHANGE
                    rows.append({
                        "rig": rig, "drag": title, "start": start, "prior": label,
                        "locality": drag_locality(model, [vertex], result.change),
                        "reach_mm": float(model.to_mm(result.reach_errors[0])),
                        "used": float(change[used].sum() / change.sum()) if change.sum() else 0,
                        "new": int(((change > SLIDER_CHANGE) & ~used).sum()),
                    })  # fmt: skip
    return rows


def summary(rows):
    plain = {
        (r["rig"], r["drag"], r["start"]): r["reach_mm"] for r in rows if r["prior"] == "plain"
    }
    table = []
    for rig in dict.fromkeys(r["rig"] for r in rows):
        for label, *_ in PRIORS:
            mine = [r for r in rows if r["rig"] == rig and r["prior"] == label]
            lost = [r["reach_mm"] - plain[(r["rig"], r["drag"], r["start"])] for r in mine]
            used = [r for r in mine if r["start"] == "in use"]
            table.append({
                "rig": rig, "prior": label,
                "locality": statistics.median(r["locality"] for r in mine),
                "locality_worst": min(r["locality"] for r in mine),
                "reach_lost_mm": statistics.median(lost), "reach_lost_worst_mm": max(lost),
                "used": statistics.median(r["used"] for r in used),
                "new": statistics.median(r["new"] for r in used),
            })  # fmt: skip
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    args = parser.parse_args()
    rows = measure()
    table = summary(rows)
    if args.json:
        print(json.dumps({"summary": table, "drags": rows}, indent=1))
        return 0
    print(f"{'rig':15s} {'prior':17s} {'locality':>14s} {'reach lost mm':>15s} {'used':>6s} "
          f"{'new':>4s}")  # fmt: skip
    for r in table:
        print(f"{r['rig']:15s} {r['prior']:17s} {r['locality']:6.2f} ({r['locality_worst']:.2f})"
              f" {r['reach_lost_mm']:6.3f} ({r['reach_lost_worst_mm']:5.2f})"
              f" {r['used']:6.2f} {r['new']:4.0f}")  # fmt: skip
    print()
    labels = [label for label, *_ in PRIORS]
    print(f"{'rig':15s} {'drag':36s} {'start':6s} " + " ".join(f"{x[:15]:>15s}" for x in labels))
    grouped: dict[tuple, dict] = {}
    for r in rows:
        grouped.setdefault((r["rig"], r["drag"], r["start"]), {})[r["prior"]] = r
    for (rig, drag, start), by_prior in grouped.items():
        cells = " ".join(
            f"{by_prior[x]['locality']:6.2f}/{by_prior[x]['reach_mm']:5.2f}mm" for x in labels
        )
        print(f"{rig:15s} {drag[:36]:36s} {start:6s} {cells}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
