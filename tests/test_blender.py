"""blendatten inside Blender (``app/blender``), run headless with Blender as a module: the
embedded face imported by Blender's own glTF importer, held and engaged through the scripting
API, against references computed from the shape keys' own data in the same Blender."""

from __future__ import annotations

import pytest

#: Imports the embedded face, registers the extension; ``head`` and its keys' data (``basis``
#: (n, 3) and ``D`` (3n, m) as Blender evaluates relative keys), read here, not by the
#: extension.
SETUP = """
import json, sys
import numpy as np
import bpy
from blendatten_core.resources import default_face_path
import blendatten_app.blender as extension
from blendatten_app.blender import api

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=str(default_face_path()))
extension.register()
head = bpy.data.objects["head"]
blocks = head.data.shape_keys.key_blocks
n = len(head.data.vertices)

def coordinates(block):
    out = np.empty(3 * n, dtype=np.float32)
    block.data.foreach_get("co", out)
    return out.astype(np.float64)

basis = coordinates(blocks[0])
names = [b.name for b in blocks[1:]]
D = np.column_stack([coordinates(b) - coordinates(b.relative_key) for b in blocks[1:]])

def values():
    return np.array([blocks[name].value for name in names])

def evaluated():
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = head.evaluated_get(depsgraph).to_mesh()
    out = np.empty(3 * n, dtype=np.float32)
    mesh.vertices.foreach_get("co", out)
    head.evaluated_get(depsgraph).to_mesh_clear()
    return out.astype(np.float64)

# the eyelid: the vertices the left blink moves most, all three axes
blink = names.index("eyeBlinkLeft")
motion = np.linalg.norm(D[:, blink].reshape(-1, 3), axis=1)
lid = [int(v) for v in np.argsort(motion)[::-1][:6]]
coordinates_held = np.sort(np.concatenate([3 * np.array(lid) + k for k in range(3)]))
"""

ATTENUATION = (
    SETUP
    + """
out = {}
api.hold(head, lid, "xyz")
api.set_requested(head, {"eyeBlinkLeft": 0.5})
api.engage(head, alpha=None, bounds=False)
a = api.alpha(head)
reference = values()
api.set_requested(head, {"browInnerUp": 0.8, "browOuterUpLeft": 0.6, "cheekSquintLeft": 0.7})
asked = np.array([api.requested(head)[name] for name in names])
applied = api.apply(head)  # the solve, float64 (the keys hold it in float32, Blender's own)
out["stored"] = float(np.abs(values() - applied.astype(np.float32)).max())
# The paper's formula (Lewis et al. 2005, eq. 5), taken literally from the keys' data.
s = np.zeros(3 * n)
s[coordinates_held] = 1.0
P = D.T @ (D * (1.0 - s)[:, None])
Q = D.T @ (D * s[:, None])
literal = reference + np.linalg.lstsq(P + a * Q, P @ (asked - reference), rcond=None)[0]
out["exact"] = float(np.linalg.norm(D @ (applied - literal)) / np.linalg.norm(D @ (asked - reference)))
out["held_before"] = float(np.abs(D[coordinates_held] @ (asked - reference)).max())
out["held_after"] = float(np.abs(D[coordinates_held] @ (applied - reference)).max())
out["evaluated"] = float(np.abs(evaluated() - (basis + D @ applied)).max())

# Bounded: the box-constrained least squares of the same objective (scipy's BVLS).
import scipy.optimize
api.release(head)
api.set_requested(head, {name: 0.0 for name in names} | {"eyeBlinkLeft": 0.5})
api.engage(head, alpha=a, bounds=True)
reference = values()
api.set_requested(head, {"browInnerUp": 0.8, "browOuterUpLeft": 0.6, "cheekSquintLeft": 0.7})
asked = np.array([api.requested(head)[name] for name in names])
bounded = values()
rows = np.vstack([np.sqrt(1.0 - s)[:, None] * D, np.sqrt(a * s)[:, None] * D])
rhs = np.concatenate([np.sqrt(1.0 - s) * (D @ asked), np.sqrt(a * s) * (D @ reference)])
low, high = api.rig(head).model.ranges.T  # the keys' ranges as first read (the unbounded
# correction above widened the keys' own to hold its values)
box = scipy.optimize.lsq_linear(rows, rhs, bounds=(low, high), method="bvls", tol=1e-14).x
cost = lambda w: float(np.sum((rows @ w - rhs) ** 2))
out["bounded_cost"], out["box_cost"] = cost(bounded), cost(box)
out["bounded_in_range"] = bool(np.all(bounded >= low - 1e-9) and np.all(bounded <= high + 1e-9))
out["bounded_gap"] = float(np.abs(bounded - box).max())

# Keyframed requested values: a frame between two keys is corrected, as its own pose.
api.set_requested(head, {"browInnerUp": 0.0, "browOuterUpLeft": 0.0, "cheekSquintLeft": 0.0})
api.keyframe(head, 1)
api.set_requested(head, {"browInnerUp": 1.0, "cheekSquintLeft": 0.9})
api.keyframe(head, 11)
bpy.context.scene.frame_set(6)
asked = np.array([api.requested(head)[name] for name in names])
solver = api.rig(head).solver
out["between"] = float(asked[names.index("browInnerUp")])
from blendatten_core import AttenuationSolver, Selection
expected = AttenuationSolver(api.rig(head).model, Selection.from_vertices(lid, "xyz"), alpha=a,
                             bounds=True).solve(asked, reference).weights
out["frame_gap"] = float(np.abs(values() - expected).max())
out["frame_evaluated"] = float(np.abs(evaluated() - (basis + D @ values())).max())
api.release(head)
out["released"] = float(np.abs(np.array([api.requested(head)[k] for k in names]) - values()).max())
# Keys in use only, and few keys: the core's options, as attenuate's --free used, --few-sliders.
changed = {}
for free, few in (("all", False), ("used", False), ("all", True)):
    api.release(head)
    api.set_requested(head, {name: 0.0 for name in names} | {"eyeBlinkLeft": 0.5, "eyeWideLeft": 0.3})
    api.engage(head, alpha=a, bounds=True, free=free, few_sliders=few)
    start = values()
    api.set_requested(head, {"browDownLeft": 0.8})
    asked = np.array([api.requested(head)[name] for name in names])
    moved = np.abs(values() - asked) > 0.01
    changed[f"{free} {few}"] = [names[i] for i in np.flatnonzero(moved)]
    reference_solver = AttenuationSolver(api.rig(head).model, Selection.from_vertices(lid, "xyz"),
                                         alpha=a, bounds=True, free=free,
                                         sparse=0.05 if few else 0.0)
    expected = reference_solver.solve(asked, start).weights
    changed[f"{free} {few} gap"] = float(np.abs(values() - expected).max())
out["changed"] = changed
out["motion"] = float(np.abs(D).max())
print(json.dumps(out))
"""
)

MANIPULATION = (
    SETUP
    + """
from blendatten_core import BlendshapeModel
from blendatten_core.io import write_npz
smile = names.index("mouthSmileLeft")
corner = int(np.argmax(np.linalg.norm(D[:, smile].reshape(-1, 3), axis=1)))
result = api.manipulate(head, {corner: (0.0, 0.005, 0.0)})
# The same rig for the command: Blender's head, from its keys' data as read here.
ranges = [(blocks[name].slider_min, blocks[name].slider_max) for name in names]
write_npz(sys.argv[1], BlendshapeModel(basis.reshape(-1, 3), D.T.reshape(len(names), n, 3),
                                       names, ranges=ranges))
out = {
    "corner": corner,
    "reach": float(result.reach_errors[0]),
    "requested": api.requested(head),
    "moved": float((D[3 * corner : 3 * corner + 3] @ values())[1]),
}
print(json.dumps(out))
"""
)


def test_engaged_keys_are_the_papers_correction_of_the_requested_ones(blender):
    out = blender(ATTENUATION)
    assert out["exact"] < 1e-9  # unbounded: the paper's formula, to 1e-9 of the motion
    assert out["stored"] == 0.0  # the keys hold exactly that, in their float32
    assert out["held_after"] < out["held_before"]  # (the default a: a gentle hold)
    assert out["evaluated"] < 1e-6  # Blender's evaluated mesh is the pose (to 0.001 mm: its
    # float32 sum of the keys)
    # bounded: the box-constrained least squares, as cheap or cheaper, within the ranges
    assert out["bounded_in_range"]
    assert out["bounded_cost"] <= out["box_cost"] * (1 + 1e-9) + 1e-18
    assert out["bounded_gap"] < 1e-5
    assert out["between"] == pytest.approx(0.5, abs=1e-6)  # frame 6 of keys at 1 and 11
    assert out["frame_gap"] < 1e-6  # corrected at the frame, as its own pose
    assert out["frame_evaluated"] < 1e-6
    assert out["released"] == 0.0  # released: the requested values are the applied ones
    changed = out["changed"]
    assert all(changed[f"{k} gap"] < 1e-6 for k in ("all False", "used False", "all True"))
    assert set(changed["used False"]) <= {"eyeBlinkLeft", "eyeWideLeft", "browDownLeft"}
    assert len(changed["all True"]) < len(changed["all False"])


def test_a_drag_in_blender_reaches_as_the_command_does(blender, tmp_path):
    """``api.manipulate`` and ``blendatten manipulate`` on the same rig (Blender's head, its
    keys' data written to an NPZ): the same weights, the corner where it was asked to go."""
    import json

    from cli_runner import run

    out = blender(MANIPULATION, tmp_path / "head.npz")
    assert out["reach"] < 0.0005
    assert out["moved"] == pytest.approx(0.005, abs=0.0005)
    command = run("manipulate", tmp_path / "head.npz", "--drag", f"{out['corner']}:0,0.005,0",
                  "--out", tmp_path / "drag.json")  # fmt: skip
    assert command.returncode == 0, command.stderr
    weights = json.loads((tmp_path / "drag.json").read_text())["weights"]
    mine = out["requested"]  # (float32 in Blender's properties)
    assert max(abs(mine[name] - weights[name]) for name in weights) < 1e-6
    reached = json.loads((tmp_path / "drag.json").read_text())["metrics"]["reach_errors_mm"][0]
    assert 1000 * out["reach"] == pytest.approx(reached, rel=1e-6)


OPERATORS = (
    SETUP
    + """
out = {}
bpy.context.view_layer.objects.active = head
head.data.vertices.foreach_set("select", np.isin(np.arange(n), lid))
head.blendatten.hold_axes = (False, True, False)  # y only
out["hold"] = sorted(bpy.ops.blendatten.hold_selected())
out["held"] = api.held(head).coordinates.tolist()
out["lid"] = lid
api.set_requested(head, {"eyeBlinkLeft": 0.5, "eyeSquintLeft": 0.4, "cheekSquintLeft": 0.4})
bpy.ops.ed.undo_push(message="held")
bpy.ops.blendatten.engage()
bpy.ops.ed.undo_push(message="engaged")
reference = values()
head.blendatten.requested["browDownLeft"].value = 0.8  # the panel's slider
asked = np.array([api.requested(head)[name] for name in names])
from blendatten_core import AttenuationSolver, Selection
expected = AttenuationSolver(api.rig(head).model, api.held(head), bounds=True).solve(
    asked, reference).weights
out["slider_gap"] = float(np.abs(values() - expected).max())
out["corrected"] = float(np.abs(values() - asked).max())
bpy.ops.ed.undo_push(message="moved")
bpy.ops.ed.undo()
out["forgotten"] = api._rigs == {}  # an undo: the kept models are read again
head = bpy.data.objects["head"]
blocks = head.data.shape_keys.key_blocks
out["undone"] = [head.blendatten.engaged, float(head.blendatten.requested["browDownLeft"].value),
                 float(blocks["browDownLeft"].value)]
# Correct action: the corrected values keyed at every frame of the range, one undo step.
head.blendatten.requested["browInnerUp"].value = 0.0
api.keyframe(head, 1)
head.blendatten.requested["browInnerUp"].value = 1.0
api.keyframe(head, 5)
scene = bpy.context.scene
scene.frame_start, scene.frame_end = 1, 5
bpy.ops.blendatten.correct_action()
from bpy_extras import anim_utils  # Blender 4.4+: layered actions, curves per slot
animation = head.data.shape_keys.animation_data
bag = anim_utils.action_get_channelbag_for_slot(animation.action, animation.action_slot)
fcurves = {c.data_path: c for c in bag.fcurves}
keyed = []
for frame in range(1, 6):
    scene.frame_set(frame)
    curve = fcurves['key_blocks["browInnerUp"].value']
    keyed.append(abs(curve.evaluate(frame) - blocks["browInnerUp"].value))
out["keyed_gap"] = float(max(keyed))
out["keyed_frames"] = len(fcurves['key_blocks["browInnerUp"].value'].keyframe_points)
# Keys removed while engaged: one report line, disengaged, nothing half applied.
bpy.context.view_layer.objects.active = head
head.shape_key_clear()
try:
    bpy.ops.blendatten.engage()
except RuntimeError as error:
    out["removed"] = str(error).strip()
out["removed_engaged"] = head.blendatten.engaged
bpy.ops.mesh.primitive_cube_add()
try:
    bpy.ops.blendatten.engage()
except RuntimeError as error:
    out["no_keys"] = str(error).strip()
print(json.dumps(out))
"""
)


def test_the_operators_hold_engage_correct_an_action_and_undo(blender):
    out = blender(OPERATORS)
    assert out["hold"] == ["FINISHED"]
    assert out["held"] == sorted(3 * v + 1 for v in out["lid"])  # y of the six lid vertices
    assert out["slider_gap"] < 1e-6 and out["corrected"] > 1e-4  # the slider is corrected
    assert out["undone"] == [True, 0.0, 0.0]  # undo: engaged, the slider as before the move
    assert out["forgotten"]
    assert out["keyed_frames"] == 5 and out["keyed_gap"] < 1e-6
    assert out["removed"].endswith("the mesh has no shape keys to pose; disengaged")
    assert out["removed_engaged"] is False
    assert "no shape keys to pose" in out["no_keys"]


INSTALL = """
import json, sys
sys.path.append(sys.argv[2])  # Blender's own modules, without the checkout's editable install
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
installed = bpy.ops.extensions.package_install_files(
    filepath=sys.argv[1], repo="user_default", enable_on_install=True)
import blendatten_core
from blendatten_core.resources import default_face_path
from blendatten_app.blender import api
bpy.ops.import_scene.gltf(filepath=str(default_face_path()))
head = bpy.data.objects["head"]
api.hold(head, [100, 101, 102])
api.engage(head)
api.set_requested(head, {"browDownLeft": 0.6})
print(json.dumps({"installed": sorted(installed), "core": blendatten_core.__file__,
                  "registered": hasattr(bpy.types.Object, "blendatten"),
                  "engaged": head.blendatten.engaged,
                  "brow": head.data.shape_keys.key_blocks["browDownLeft"].value}))
"""


def test_the_extension_zip_installs_into_a_fresh_blender_and_registers(blender_python, tmp_path):
    """``blendatten blender-extension`` builds the zip (scipy downloaded for Blender's Python);
    a fresh Blender installs it from disk, enables it, and its own copy of the core poses."""
    import json
    import os
    import subprocess
    import zipfile

    from blendatten_app import extension
    from cli_runner import run
    from conftest import _make

    assert _make().BLENDER_EXTRAS == (extension.SCIPY, extension.THREADPOOLCTL)  # one scipy
    out = tmp_path / "blendatten.zip"
    built = run("blender-extension", out)
    assert built.returncode == 0, built.stderr
    names = zipfile.ZipFile(out).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert any(name.startswith("wheels/scipy-1.13.1-cp311") for name in names)
    site = subprocess.run([str(blender_python), "-c", "import sysconfig; print(sysconfig."
                           "get_paths()['purelib'])"], capture_output=True, text=True,
                          check=True).stdout.strip()  # fmt: skip
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")}
    result = subprocess.run(
        [str(blender_python), "-S", "-c", INSTALL, str(out), site],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=tmp_path,
    )  # fmt: skip  (not the checkout's folder)
    assert result.returncode == 0, result.stderr[-3000:]
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert out["installed"] == ["FINISHED"] and out["registered"] and out["engaged"]
    assert str(tmp_path / "user") in out["core"]  # the extension's own copy, not the checkout
    assert 0.0 < out["brow"] <= 0.6 + 1e-6  # (float32)


DRAG = (
    SETUP
    + """
from blendatten_app.blender import operators
from blendatten_core import Selection
out = {}
smile = names.index("mouthSmileLeft")
corner = int(np.argmax(np.linalg.norm(D[:, smile].reshape(-1, 3), axis=1)))
before = values()
session = api.DragSession(head, [corner])
plane = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
session.move({corner: (0.0, 0.002, 0.0)}, plane)
result = session.move({corner: (0.0, 0.004, 0.0)}, plane)
out["reach"] = float(result.reach_errors[0])
out["moved"] = float((D[3 * corner : 3 * corner + 3] @ values())[1])
session.cancel()
out["cancelled"] = float(np.abs(values() - before).max())
# Engaged: the held lid stays, the drag's pose becomes the reference; a cancel restores it.
api.hold(head, lid, "xyz")
api.engage(head)
reference = list(head["blendatten_reference"])
session = api.DragSession(head, [corner])
session.move({corner: (0.0, 0.004, 0.0)})
out["held_motion"] = float(np.abs(D[coordinates_held] @ (values() - before)).max())
session.cancel()
out["reference_back"] = list(head["blendatten_reference"]) == reference
session = api.DragSession(head, [corner])
session.move({corner: (0.0, 0.004, 0.0)})
session.finish()
out["reference_is_pose"] = float(np.abs(np.array(head["blendatten_reference"]) - values()).max())
# The overlay's points: one group per held axis set, where the view shows them.
api.set_held(head, Selection(np.concatenate([3 * np.array(lid[:3]) + 1,
                                              np.sort(np.concatenate([3 * np.array(lid[3:]) + k
                                                                      for k in range(3)]))])))
groups = operators.held_points(head, bpy.context.evaluated_depsgraph_get())
out["groups"] = sorted((len(points), colour) for colour, points in groups)
out["colours"] = operators.AXIS_COLOURS
world = np.array(head.matrix_world)
shown = evaluated().reshape(-1, 3)
expected = shown[lid[:3]] @ world[:3, :3].T + world[:3, 3]
green = [points for colour, points in groups if colour == operators.AXIS_COLOURS["y"]][0]
out["overlay_gap"] = float(np.abs(np.sort(np.array(green), axis=0) - np.sort(expected, axis=0)).max())
# A key added while engaged: the next frame disengages cleanly, the keys as requested.
head.shape_key_add(name="added", from_mix=False)
bpy.context.scene.frame_set(3)
out["added_engaged"] = head.blendatten.engaged
asked = api.requested(head)
out["added_gap"] = max(abs(asked[k] - api.applied(head)[k]) for k in asked)
print(json.dumps(out))
"""
)


def test_a_drag_session_follows_cancels_and_holds(blender):
    """The drag operator's session: moves solve from the press, Esc restores the pose; engaged,
    the held lid stays and the drag's pose becomes the reference.  The overlay's dots: one
    colour per held axis set, at the points the view shows."""
    out = blender(DRAG)
    colours = out["colours"]
    assert out["reach"] < 0.0005 and out["moved"] == pytest.approx(0.004, abs=0.0005)
    assert out["cancelled"] == 0.0
    assert out["held_motion"] < 1e-4  # 0.1 mm
    assert out["reference_back"] and out["reference_is_pose"] < 1e-6
    assert out["groups"] == sorted([[3, colours["y"]], [3, colours["xyz"]]])
    assert out["overlay_gap"] < 1e-6
    assert out["added_engaged"] is False and out["added_gap"] == 0.0
