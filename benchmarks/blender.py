#!/usr/bin/env python3
"""What the correction adds to Blender's own shape-key update, side by side in one run.

    .venv-blender/bin/python benchmarks/blender.py [--rigs 24k,100k] [--repeat N] [--json]

Run with the Python that has Blender as a module (``make.py test`` installs it into
``.venv-blender`` with the project beside it).  Each rig is the solver benchmark's synthetic
grid (``benchmarks/solver.py``), built as a Blender mesh with one shape key per target; six
vertices near the middle are held, engaged from a pose with a tenth of the keys at 0.3, the pose
every column but "own, all" starts from.

Columns (medians of ``--repeat`` updates, in ms):
  own          one key's value set (through its property, as the UI does), then the depsgraph
               updated: Blender's own update
  own, all     the same with every key active (at 0.3): what a dense correction costs Blender
  plain        ``api.set_requested`` of one key, not engaged (the values written at once, with
               ``foreach_set``), and the update
  engaged      ``api.set_requested`` of one key while engaged: the correction solved and every
               key's value written, then the update
  solve        of which the correction's solve and writing the values
  ratio        engaged / own, and engaged / plain: what the correction adds
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import blendatten_app.blender as extension  # noqa: E402
import bpy  # noqa: E402
from blendatten_app.blender import api  # noqa: E402
from solver import grid_quads, synthetic_rig  # noqa: E402
from timing import timed  # noqa: E402

RIGS = {"24k": (24_000, 669), "26k": (26_719, 57), "100k": (100_000, 1000)}


def build(n: int, m: int):
    """The synthetic rig as a Blender mesh object with shape keys (grid triangles)."""
    model = synthetic_rig(n, m)
    quads = grid_quads(n)
    mesh = bpy.data.meshes.new(f"grid {n}")
    mesh.from_pydata(model.neutral.tolist(), [], quads.tolist())
    obj = bpy.data.objects.new(f"grid {n}", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.shape_key_add(name="Basis")
    neutral = model.neutral.astype(np.float32).ravel()
    deltas = model.deltas.tocsc()
    for k, name in enumerate(model.names):
        block = obj.shape_key_add(name=name, from_mix=False)
        co = neutral.copy()
        start, stop = deltas.indptr[k], deltas.indptr[k + 1]
        co[deltas.indices[start:stop]] += deltas.data[start:stop].astype(np.float32)
        block.data.foreach_set("co", co)
        block.value = 0.0  # (a new key may start at 1)
    return obj, model


def median_ms(function, repeat: int) -> float:
    return 1000.0 * timed(function, repeat)


def measure(label: str, n: int, m: int, repeat: int) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    extension.register()
    obj, model = build(n, m)
    blocks = obj.data.shape_keys.key_blocks
    names = model.names
    depsgraph = bpy.context.evaluated_depsgraph_get()
    flip = iter(range(10**9))

    def value() -> float:
        return 0.2 + 0.6 * (next(flip) % 2)

    def own() -> None:
        blocks[names[0]].value = value()
        depsgraph.update()

    for name in names:
        blocks[name].value = 0.3
    everything = median_ms(own, repeat)
    for name in names:
        blocks[name].value = 0.0
    in_use = {name: 0.3 for name in names[:: max(1, m // 10)]}
    for name, v in in_use.items():  # the pose every other column starts from
        blocks[name].value = v
    one = median_ms(own, repeat)
    api.set_requested(obj, in_use)

    def request() -> None:
        api.set_requested(obj, {names[1]: value()})
        depsgraph.update()

    plain = median_ms(request, repeat)
    centre = int(np.argmin(np.linalg.norm(model.neutral - model.neutral.mean(axis=0), axis=1)))
    nearest = np.argsort(np.linalg.norm(model.neutral - model.neutral[centre], axis=1))[:6]
    api.hold(obj, nearest.tolist(), "xyz")
    api.engage(obj)
    request()  # the selection's first solve (its modes), once
    engaged = median_ms(request, repeat)
    solve = median_ms(lambda: api.set_requested(obj, {names[1]: value()}), repeat)
    active = int(sum(abs(block.value) > 1e-6 for block in blocks[1:]))
    extension.unregister()
    return {"rig": label, "n": n, "m": m, "own_ms": one, "own_all_ms": everything,
            "plain_ms": plain, "engaged_ms": engaged, "solve_ms": solve,
            "keys_active_engaged": active}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigs", default="24k", help=f"among {', '.join(RIGS)}")
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = [measure(label, *RIGS[label], args.repeat) for label in args.rigs.split(",")]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"# bpy {bpy.app.version_string}")
    print(f"{'rig':6s} {'n':>7s} {'m':>5s} {'own':>7s} {'own, all':>9s} {'plain':>7s} "
          f"{'engaged':>8s} {'solve':>7s} {'ratio':>13s} {'active':>7s}")  # fmt: skip
    for r in rows:
        print(f"{r['rig']:6s} {r['n']:7d} {r['m']:5d} {r['own_ms']:7.1f} {r['own_all_ms']:9.1f} "
              f"{r['plain_ms']:7.1f} {r['engaged_ms']:8.1f} {r['solve_ms']:7.1f} "
              f"{r['engaged_ms'] / r['own_ms']:6.2f}/{r['engaged_ms'] / r['plain_ms']:5.2f} "
              f"{r['keys_active_engaged']:7d}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
