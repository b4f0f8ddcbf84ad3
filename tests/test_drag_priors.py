"""Drag priors, mirror drags and the a for a share of the held motion, on synthetic rigs whose
targets have known owners; the dense references of the definitions; what ``manipulate`` says."""

import json

import numpy as np
import pytest
from reference import dense_manipulation, drag_prior_costs

from blendatten_core import BlendshapeModel, Selection
from blendatten_core.manipulation import (
    DragTarget,
    ManipulationSettings,
    ManipulationSolver,
    drag_costs,
    mirrored_drags,
    slider_locality,
)
from blendatten_core.metrics import drag_locality

PLAIN = dict(locality=0.0, used_cost=1.0)
#: the sheet's mouth corners (metres): the left one at +x
CORNER = np.array([0.03, 0.0, 0.0])


def _bump(points, centre, sigma, direction, amplitude):
    distance = np.linalg.norm(points - centre, axis=1)
    return amplitude * np.exp(-0.5 * (distance / sigma) ** 2)[:, None] * np.asarray(direction)


def sheet_face(extra: dict | None = None) -> BlendshapeModel:
    """A flat 20 cm face (metres, 5 mm grid, symmetric across x = 0) with targets of known
    owners: each corner's own pull (``cornerUp_L``/``_R``, 8 mm wide), a mouth shift that moves
    the whole mouth alike (both corners), and a jaw that lifts the chin 15 mm and the corners
    about 4 mm.  ``extra``: more targets, name -> (n, 3) deltas."""
    axis = np.linspace(-0.1, 0.1, 41)
    x, y = np.meshgrid(axis, axis)
    points = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    mirrored = CORNER * [-1.0, 1.0, 1.0]
    mouth = ((np.abs(points[:, 0]) <= 0.05) & (np.abs(points[:, 1]) <= 0.015))[:, None]
    targets = {
        "cornerUp_L": _bump(points, CORNER, 0.008, (0.3, 1.0, 0.0), 0.01),
        "cornerUp_R": _bump(points, mirrored, 0.008, (-0.3, 1.0, 0.0), 0.01),
        "mouthShift": mouth * np.array([0.008, 0.0, 0.0]),
        "jawUp": _bump(points, (0.0, -0.06, 0.0), 0.04, (0.0, 1.0, 0.0), 0.015),
        **(extra or {}),
    }
    deltas = np.stack(list(targets.values()))
    return BlendshapeModel(points, deltas, list(targets), units="m")


def corner_vertex(model: BlendshapeModel, point=CORNER) -> int:
    return int(np.argmin(np.linalg.norm(model.neutral - point, axis=1)))


def own_drag(model: BlendshapeModel, share: float = 0.6) -> DragTarget:
    """The left corner dragged by ``share`` of its own target's motion there."""
    vertex = corner_vertex(model)
    own = model.deltas[3 * vertex : 3 * vertex + 3, model.target_index("cornerUp_L")]
    return DragTarget.along(vertex, tuple(share * own.toarray().ravel()))


def test_the_corner_drag_uses_the_corners_own_target():
    """Plainly priced, a corner drag takes some of the jaw and the mouth shift; the default
    prior leaves it to the corner's own target, as near to the cursor."""
    model = sheet_face()
    drag = own_drag(model)
    w0 = np.zeros(model.n_targets)
    local = ManipulationSolver(model, ManipulationSettings(bounds=False)).solve(w0, [drag])
    plain = ManipulationSolver(model, ManipulationSettings(bounds=False, **PLAIN)).solve(w0, [drag])
    own = model.target_index("cornerUp_L")

    def share(result):
        return abs(result.change[own]) / np.abs(result.change).sum()

    assert share(plain) < 0.8  # the jaw and the shift join in
    assert share(local) > 0.95
    assert local.reach_errors[0] <= plain.reach_errors[0] + model.from_mm(0.01)
    assert drag_locality(model, [drag.vertex], local.change) > drag_locality(
        model, [drag.vertex], plain.change
    )


def test_slider_locality_follows_its_definition():
    """The corner's own target near 1, the shift (the other corner moves as far) near 1/2,
    the jaw (which lifts the chin far more) low, against the dense definition."""
    model = sheet_face()
    vertex = corner_vertex(model)
    locality = slider_locality(model, [vertex])
    index = {name: model.target_index(name) for name in model.names}
    assert locality[index["cornerUp_L"]] > 0.95
    assert locality[index["mouthShift"]] == pytest.approx(0.5, abs=0.05)
    assert locality[index["jawUp"]] < 0.25
    assert locality[index["cornerUp_R"]] == 0.05  # does not move the corner: the floor
    w0 = np.zeros(model.n_targets)
    drags = [DragTarget.along(vertex, (0.0, 0.001, 0.0))]
    expected = drag_prior_costs(model, drags, w0)
    costs = drag_costs(model, [vertex], w0, ManipulationSettings())
    np.testing.assert_allclose(costs, expected, rtol=1e-12)
    assert drag_costs(model, [vertex], w0, ManipulationSettings(**PLAIN)) is None


def test_sliders_in_use_take_more_of_the_drag():
    """Two targets alike, one in use: it takes twice the change (its cost is USED_COST = 1/2),
    the one at rest the rest; without the discount they share alike."""
    model = sheet_face()
    twin = model.dense_deltas()[model.target_index("cornerUp_L")]
    model = sheet_face({"cornerUp_L_copy": twin})
    own, copy = model.target_index("cornerUp_L"), model.target_index("cornerUp_L_copy")
    w0 = np.zeros(model.n_targets)
    w0[own] = 0.3
    drag = own_drag(model, 0.3)
    result = ManipulationSolver(model, ManipulationSettings(bounds=False)).solve(w0, [drag])
    assert result.change[own] == pytest.approx(2.0 * result.change[copy], rel=1e-6)
    alike = ManipulationSettings(bounds=False, used_cost=1.0)
    even = ManipulationSolver(model, alike).solve(w0, [drag])
    assert even.change[own] == pytest.approx(even.change[copy], rel=1e-9)


@pytest.mark.parametrize("bounds", [False, True])
def test_a_mirrored_drag_poses_both_sides_alike(bounds):
    model = sheet_face()
    drag = own_drag(model, 0.5)
    drags, unmatched = mirrored_drags(model, [drag])
    assert unmatched == [] and len(drags) == 2
    image = drags[1]
    assert image.vertex == corner_vertex(model, CORNER * [-1.0, 1.0, 1.0])
    np.testing.assert_allclose(image.displacement, np.array(drag.displacement) * [-1, 1, 1],
                               atol=1e-15)  # fmt: skip
    result = ManipulationSolver(model, ManipulationSettings(bounds=bounds)).solve(
        np.zeros(model.n_targets), drags
    )
    left, right = model.target_index("cornerUp_L"), model.target_index("cornerUp_R")
    assert result.change[left] == pytest.approx(0.5, abs=0.01)
    assert result.change[right] == pytest.approx(result.change[left], rel=1e-9)
    assert abs(result.change[model.target_index("mouthShift")]) < 1e-3  # no sideways shift
    w0 = np.zeros(model.n_targets)
    costs = drag_prior_costs(model, drags, w0)
    lower, upper = (-w0, 1.0 - w0) if bounds else (None, None)
    expected = dense_manipulation(model, w0, drags, lower=lower, upper=upper, costs=costs)
    np.testing.assert_allclose(result.change, expected, atol=1e-8)


def test_a_vertex_on_the_plane_or_already_dragged_adds_no_mirror():
    model = sheet_face()
    centre = corner_vertex(model, (0.0, 0.0, 0.0))
    left, right = corner_vertex(model), corner_vertex(model, CORNER * [-1.0, 1.0, 1.0])
    drags = [DragTarget.along(centre, (0.0, 0.001, 0.0)),
             DragTarget.along(left, (0.0, 0.001, 0.0)), DragTarget.along(right, (0, 0.002, 0))]  # fmt: skip
    assert mirrored_drags(model, drags) == (drags, [])


def test_the_symmetry_plane_is_found_from_the_pairs_and_the_neutral():
    """The sheet turned 20 degrees about y and moved 7 cm aside (a rig not centred on x = 0):
    the plane follows it, and each corner's mirror is the other corner."""
    model = sheet_face()
    turn = np.radians(20.0)
    rotation = np.array([[np.cos(turn), 0, np.sin(turn)], [0, 1, 0],
                         [-np.sin(turn), 0, np.cos(turn)]])  # fmt: skip
    shift = np.array([0.07, 0.0, 0.0])
    deltas = model.dense_deltas() @ rotation.T
    moved = BlendshapeModel(model.neutral @ rotation.T + shift, deltas, model.names, units="m")
    normal, offset = moved.symmetry_plane
    np.testing.assert_allclose(normal, rotation @ [1.0, 0.0, 0.0], atol=1e-9)
    assert offset == pytest.approx(float(normal @ shift), abs=1e-9)
    mirror = moved.mirror_map()
    assert (mirror >= 0).all()
    left, right = corner_vertex(model), corner_vertex(model, CORNER * [-1.0, 1.0, 1.0])
    assert mirror[left] == right and mirror[right] == left


def test_a_for_a_share_of_the_held_motion_of_a_drag():
    """``alpha_removing``: with the chin held, the a whose drag leaves 10% of the chin's motion
    without the hold, against the dense solves of that a and a little less."""
    model = sheet_face()
    chin = [corner_vertex(model, (0.0, -0.06, 0.0)), corner_vertex(model, (0.005, -0.06, 0.0))]
    held = Selection.from_vertices(chin, "xyz")
    drag = own_drag(model)
    w0 = np.zeros(model.n_targets)
    settings = ManipulationSettings(held=held, bounds=False, **PLAIN)
    solver = ManipulationSolver(model, settings)
    alpha = solver.alpha_removing(w0, [drag], 0.9)
    assert solver.alpha == alpha

    def held_motion(change):
        rows = model.deltas.toarray()
        return max(np.linalg.norm(rows[3 * v : 3 * v + 3] @ change) for v in chin)

    unheld = held_motion(dense_manipulation(model, w0, [drag]))
    assert unheld > 0.0

    def removed(a):
        change = dense_manipulation(model, w0, [drag], held=held, alpha=a)
        return 1.0 - held_motion(change) / unheld

    assert removed(alpha) == pytest.approx(0.9, abs=1e-6)
    assert removed(0.98 * alpha) < 0.9
    result = solver.solve(w0, [drag], compare=True)
    assert 1.0 - result.held_motion / result.held_motion_unheld == pytest.approx(0.9, abs=1e-6)


def test_manipulate_prior_mirror_and_hold_share(tmp_path):
    from blendatten_app.cli import main

    from blendatten_core.io import write_npz

    model = sheet_face()
    write_npz(tmp_path / "sheet.npz", model)
    drag = own_drag(model)
    vertex = drag.vertex
    asked = ",".join(f"{c:.6g}" for c in drag.displacement)
    chin = corner_vertex(model, (0.0, -0.06, 0.0))
    (tmp_path / "chin.json").write_text(json.dumps({"selection": [{"vertex": chin,
                                                                   "axes": "xyz"}]}))  # fmt: skip
    records = {}
    for name, extra in (
        ("local", []),
        ("plain", ["--prior", "plain"]),
        ("mirror", ["--mirror"]),
        ("hold", ["--select", str(tmp_path / "chin.json"), "--alpha", "hold=0.9", "--prior",
                  "plain", "--unbounded"]),
    ):  # fmt: skip
        out = tmp_path / f"{name}.json"
        code = main(["manipulate", str(tmp_path / "sheet.npz"), "--drag", f"{vertex}:{asked}",
                     *extra, "--out", str(out)])  # fmt: skip
        assert code == 0
        records[name] = json.loads(out.read_text())
    local, plain = records["local"], records["plain"]
    assert local["prior"] == "local" and plain["prior"] == "plain"
    assert local["metrics"]["locality"] > plain["metrics"]["locality"]
    assert local["weights"]["jawUp"] < 0.1 * plain["weights"]["jawUp"]
    mirror = records["mirror"]
    assert mirror["mirror"] and len(mirror["drags"]) == 2
    assert mirror["weights"]["cornerUp_R"] == pytest.approx(mirror["weights"]["cornerUp_L"])
    metrics = records["hold"]["metrics"]
    removed = 1.0 - metrics["held_motion_mm"] / metrics["held_motion_unheld_mm"]
    assert removed == pytest.approx(0.9, abs=1e-5)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--drag", "LEFT:0,0.001,0", "--mirror", "--pin", "RIGHT"],
         "vertex RIGHT, the mirror image of a dragged vertex, is pinned"),
        (["--drag", "LONE:0,0.001,0", "--mirror"], "vertex LONE has no mirror image"),
        (["--drag", "LEFT:0,0.001,0", "--prior", "odd"], "invalid choice: 'odd'"),
    ],
)  # fmt: skip
def test_manipulate_mirror_errors(tmp_path, extra, message):
    from cli_runner import run

    from blendatten_core.io import write_npz

    model = sheet_face()
    # one more vertex, off the grid and alone on its side: it has no mirror image
    neutral = np.vstack([model.neutral, [[0.0123, 0.0456, 0.0]]])
    deltas = np.concatenate([model.dense_deltas(), np.zeros((model.n_targets, 1, 3))], axis=1)
    write_npz(tmp_path / "sheet.npz", BlendshapeModel(neutral, deltas, model.names, units="m"))
    names = {"LEFT": corner_vertex(model), "LONE": model.n_vertices,
             "RIGHT": corner_vertex(model, CORNER * [-1.0, 1.0, 1.0])}  # fmt: skip
    for key, value in names.items():
        extra = [word.replace(key, str(value)) for word in extra]
        message = message.replace(key, str(value))
    result = run("manipulate", tmp_path / "sheet.npz", *extra, "--out", tmp_path / "o.json")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert message in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "o.json").exists()
