"""Selection: coordinates and weights, set operations, mesh operations and the JSON form."""

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from blendatten_core import BlendshapeModel, Selection


def grid_model(width=5, height=4):
    """A flat grid of quads (split in triangles), symmetric across its vertical centre line."""
    xs, ys = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    neutral = np.column_stack([xs.ravel() - (width - 1) / 2, ys.ravel(), np.zeros(xs.size)])
    faces = []
    for y in range(height - 1):
        for x in range(width - 1):
            a = y * width + x
            faces += [[a, a + 1, a + width], [a + 1, a + width + 1, a + width]]
    return BlendshapeModel(neutral, np.ones((1, xs.size, 3)), ["t"], faces=faces)


def test_axes_are_independent():
    sel = Selection.from_vertices([4], "y").add([4], "z").add([2], "xyz")
    assert sel.coordinates.tolist() == [6, 7, 8, 13, 14]
    assert sel.axes_of(4) == "yz" and sel.axes_of(2) == "xyz" and sel.axes_of(3) == ""
    assert sel.remove([4], "y").axes_of(4) == "z"


def test_weights_and_add_keeps_the_larger():
    sel = Selection.from_vertices([1], "x", weight=0.5).add([1], "x", weight=0.25)
    assert sel.weights.tolist() == [0.5]
    sel = sel.add([1], "xy", weight=0.75)
    assert sel.weights.tolist() == [0.75, 0.75]
    assert sel.with_weight([1], 0.1, axes="y").weights.tolist() == [0.75, 0.1]
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        Selection.from_vertices([1], weight=0.0)
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        Selection.from_vertices([1], weight=1.5)


def test_toggle_clear_invert():
    sel = Selection.from_vertices([0, 1], "x")
    assert sel.toggle([1, 2], "x").coordinates.tolist() == [0, 6]
    assert not sel.clear()
    inverted = Selection.from_vertices([0], "xyz").add([1], "y").invert(3, axes="y")
    assert inverted.axes_of(0) == "xz" and inverted.axes_of(1) == "" and inverted.axes_of(2) == "y"
    assert Selection.from_vertices([0, 1]).invert(3).invert(3) == Selection.from_vertices([0, 1])


def test_bad_axes_and_vertices():
    for axes in ("", "w", "xx", 3):
        with pytest.raises(ValueError, match="axes"):
            Selection.from_vertices([0], axes)
    with pytest.raises(ValueError, match=">= 0"):
        Selection.from_vertices([-1])
    with pytest.raises(ValueError, match="out of range"):
        Selection.from_vertices([10]).check(5)


def test_mirror_reports_vertices_without_a_mirror():
    model = grid_model()
    sel = Selection.from_vertices([0], "y", weight=0.5).add([5], "xz")  # row 0 left end, row 1
    mirrored, unmatched = sel.mirror(model)
    assert mirrored.axes_of(4) == "y" and mirrored.axes_of(9) == "xz"
    assert mirrored.weights[mirrored.coordinates == 13].tolist() == [0.5]
    assert unmatched.size == 0
    replaced, _ = sel.mirror(model, extend=False)
    assert replaced.vertices.tolist() == [4, 9]
    # Break the symmetry of one vertex: it is reported.
    neutral = model.neutral.copy()
    neutral[4, 1] += 0.3
    skewed = BlendshapeModel(neutral, model.deltas, model.names, faces=model.faces)
    _, unmatched = Selection.from_vertices([0, 1]).mirror(skewed)
    assert unmatched.tolist() == [0]


def test_grow_and_shrink_follow_mesh_adjacency():
    model = grid_model()
    centre = 7  # row 1, column 2
    grown = Selection.from_vertices([centre], "y", weight=0.5).grow(model)
    neighbours = model.vertex_adjacency[centre].nonzero()[1]
    assert set(grown.vertices.tolist()) == {centre, *neighbours.tolist()}
    assert all(grown.axes_of(v) == "y" for v in grown.vertices)
    assert np.all(grown.weights == 0.5)
    assert grown.shrink(model).vertices.tolist() == [centre]
    assert Selection.from_vertices([centre]).shrink(model).vertices.size == 0


selections = st.lists(
    st.tuples(
        st.integers(0, 50),
        st.sampled_from(["x", "y", "z", "xy", "xz", "yz", "xyz"]),
        st.sampled_from([1.0, 0.5, 0.125, 0.9]),
    ),
    max_size=20,
)


@given(selections)
def test_json_round_trip(entries):
    sel = Selection()
    for vertex, axes, weight in entries:
        sel = sel.add([vertex], axes, weight)
    text = json.dumps(sel.to_json())
    assert Selection.from_json(json.loads(text)) == sel


def test_json_form():
    sel = Selection.from_json(
        {"selection": [{"vertex": 12, "axes": "xyz"}, {"vertex": 77, "axes": "y", "weight": 0.5}]}
    )
    assert sel.coordinates.tolist() == [36, 37, 38, 232]
    assert sel.weights.tolist() == [1, 1, 1, 0.5]
    assert sel.to_json() == {
        "selection": [{"vertex": 12, "axes": "xyz"}, {"vertex": 77, "axes": "y", "weight": 0.5}]
    }


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        ([], "expected an object"),
        ({"selection": 3}, "must be a list"),
        ({"selection": [{"axes": "x"}]}, 'entry 0: expected an object with "vertex"'),
        ({"selection": [{"vertex": -1}]}, "entry 0: vertex must be an integer >= 0"),
        ({"selection": [{"vertex": 1.5}]}, "vertex must be an integer"),
        ({"selection": [{"vertex": True}]}, "vertex must be an integer"),
        ({"selection": [{"vertex": 3, "axes": "q"}]}, "entry 0: axes"),
        ({"selection": [{"vertex": 3, "weight": 0}]}, r"entry 0: selection weight must be in"),
        ({"selection": [{"vertex": 3, "weight": "1"}]}, "weight must be a number"),
        ({"selection": [{"vertex": 3, "colour": 1}]}, "unknown key 'colour'"),
        ({"selection": [{"vertex": 99}]}, "vertex 99 is out of range"),
        (
            {"selection": [{"vertex": 3, "axes": "x"}, {"vertex": 3, "axes": "x", "weight": 0.5}]},
            "vertex 3 axis x is listed with two weights",
        ),
    ],
)
def test_bad_json_names_the_entry(obj, message):
    with pytest.raises(ValueError, match=message):
        Selection.from_json(obj, n_vertices=10)


def test_selection_is_immutable():
    sel = Selection.from_vertices([1, 2])
    with pytest.raises(ValueError):
        sel.coordinates[0] = 5
    assert sel.add([3]) != sel and len(sel) == 6
