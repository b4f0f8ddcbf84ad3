"""The posing tool's document: edits, the live solve, undo; and picking (no GL, no imgui)."""

from dataclasses import replace

import numpy as np
import pytest
from blendatten_app.camera import Camera
from blendatten_app.gui import state as edits
from blendatten_app.gui.shortcuts import SHORTCUTS
from blendatten_app.gui.state import History, Posing
from blendatten_app.picking import brush_weights, in_rectangle, pick, visible_vertices
from reference import grid_mesh

from blendatten_core import AttenuationSolver, BlendshapeModel, Selection, examples
from blendatten_core.names import slider_groups
from blendatten_core.resources import default_model


@pytest.fixture(scope="module")
def face():
    return default_model()


def test_engage_holds_and_release_bakes(face):
    case = examples.eyelid_case(face)
    posing = Posing(face)
    posing.state = edits.set_selection(posing.state, case.selection)
    posing.state = edits.replace(posing.state, sliders=case.w_ref.copy())
    posing.state = edits.engage(posing.state, posing.applied())
    assert posing.state.engaged and np.array_equal(posing.state.reference, case.w_ref)
    for name in ("browDownLeft", "eyeSquintLeft", "cheekSquintLeft"):
        posing.state = edits.set_slider(posing.state, face, face.target_index(name), 1.0)
    applied = posing.applied()
    # Within the slider ranges by default.
    solver = AttenuationSolver(face, case.selection, bounds=True)
    expected = solver.solve(case.w_slider, case.w_ref).weights
    assert np.allclose(applied, expected)
    assert posing.metrics.selected_motion_removed > 0.6  # of the furthest held point's motion
    posing.state = edits.release(posing.state, applied, face)
    assert not posing.state.engaged and np.array_equal(posing.applied(), applied)


def test_prefer_few_sliders_changes_fewer_sliders(face):
    from blendatten_core.metrics import sliders_changed
    from blendatten_core.solver import FEW_SLIDERS

    case = examples.eyelid_case(face)
    state = edits.replace(
        edits.initial_state(face), sliders=case.w_ref.copy(), selection=case.selection
    )
    posing = Posing(face, state)
    posing.state = edits.engage(posing.state, posing.applied())
    posing.state = edits.replace(posing.state, sliders=case.w_slider.copy())
    plain = sliders_changed(case.w_slider, posing.applied())
    posing.state = edits.set_options(posing.state, sparse=FEW_SLIDERS)
    few = sliders_changed(case.w_slider, posing.applied())
    assert few < plain and posing.metrics.selected_motion_removed > 0.6
    applied = posing.applied()
    assert (applied >= face.ranges[:, 0]).all() and (applied <= face.ranges[:, 1]).all()


def test_release_bakes_out_of_range_weights_only_when_unbounded_was_chosen(face):
    case = examples.eyelid_case(face)
    low, high = face.ranges[:, 0], face.ranges[:, 1]
    for bounds in (True, False):
        state = edits.replace(
            edits.initial_state(face), sliders=case.w_ref.copy(), selection=case.selection,
            bounds=bounds,
        )  # fmt: skip
        posing = Posing(face, state)
        posing.state = edits.engage(posing.state, posing.applied())
        posing.state = edits.replace(posing.state, sliders=case.w_slider.copy())
        posing.state = edits.release(posing.state, posing.applied(), face)
        outside = (posing.state.sliders < low) | (posing.state.sliders > high)
        # The paper's formula takes eyeLookInLeft to about -0.22 here.
        assert outside.any() == (not bounds)


def test_alpha_follows_the_selection_until_set(face):
    posing = Posing(face)
    posing.state = edits.set_selection(posing.state, Selection.from_vertices([10, 11]))
    first = posing.alpha
    posing.state = edits.set_selection(posing.state, Selection.from_vertices([10, 11, 12, 13]))
    assert posing.alpha < first  # more selected: a smaller ratio
    posing.state = edits.set_alpha(posing.state, 25.0)
    posing.state = edits.set_selection(posing.state, Selection.from_vertices([10]))
    assert posing.alpha == 25.0
    posing.state = edits.set_alpha(posing.state, None)
    assert posing.alpha == posing.default_alpha


def test_changing_a_or_the_selection_while_engaged_resolves_from_the_same_reference(face):
    case = examples.eyelid_case(face)
    posing = Posing(
        face,
        edits.replace(
            edits.initial_state(face), sliders=case.w_ref.copy(), selection=case.selection
        ),
    )
    posing.state = edits.engage(posing.state, posing.applied())
    posing.state = edits.replace(posing.state, sliders=case.w_slider.copy())
    removed = []
    for alpha in (25.0, None, 3000.0):
        posing.state = edits.set_alpha(posing.state, alpha)
        posing.applied()
        removed.append(posing.metrics.selected_motion_removed)
        assert np.array_equal(posing.state.reference, case.w_ref)
    assert removed[0] < removed[1] < removed[2]  # Fig. 5, live


def test_locks_and_used_sliders(face):
    case = examples.eyelid_case(face)
    state = edits.replace(
        edits.initial_state(face), sliders=case.w_ref.copy(), selection=case.selection
    )
    posing = Posing(face, state)
    posing.state = edits.engage(posing.state, posing.applied())
    posing.state = edits.replace(posing.state, sliders=case.w_slider.copy())
    brow = face.target_index("browDownLeft")
    posing.state = edits.toggle_lock(posing.state, brow)
    assert posing.applied()[brow] == 1.0  # locked: never corrected
    posing.state = edits.set_options(posing.state, free_mode="used")
    used = (case.w_slider != 0) | (case.w_ref != 0)
    changed = posing.applied() != case.w_slider
    assert not changed[~used].any() and not changed[brow]
    posing.state = edits.set_options(posing.state, free_mode="all", bounds=True)
    applied = posing.applied()
    assert (applied >= face.ranges[:, 0]).all() and (applied <= face.ranges[:, 1]).all()
    posing.state = edits.set_options(posing.state, bounds=False)
    unbounded = posing.applied()
    assert (unbounded < face.ranges[:, 0]).any()  # the paper's formula leaves the ranges
    with pytest.raises(ValueError):
        edits.set_options(posing.state, free_mode="some")


def test_slider_edits_clamp_to_the_range_and_reset_to_the_default(face):
    state = edits.initial_state(face)
    jaw = face.target_index("jawOpen")
    state = edits.set_slider(state, face, jaw, 7.0)
    assert state.sliders[jaw] == 1.0
    assert edits.reset_slider(state, face, jaw).sliders[jaw] == face.default_weights[jaw]


def test_axes_toggles_keep_one_axis_and_vertex_axes_edit(face):
    state = edits.initial_state(face)
    state = edits.toggle_new_axis(edits.toggle_new_axis(state, "x"), "z")
    assert state.new_axes == "y"
    assert edits.toggle_new_axis(state, "y").new_axes == "y"
    state = edits.set_selection(state, Selection.from_vertices([5], weight=0.5))
    state = edits.set_vertex_axes(state, 5, "xz", 0.5)
    assert state.selection.axes_of(5) == "xz" and state.selection.weights.tolist() == [0.5, 0.5]
    assert not edits.set_vertex_axes(state, 5, "").selection


def test_history_merges_a_gesture_into_one_step(face):
    history = History()
    states = [edits.initial_state(face)]
    for value in (0.1, 0.2, 0.3):  # one drag
        history.record(states[-1], merge="slider 0")
        states.append(edits.set_slider(states[-1], face, 0, value))
    history.end_gesture()
    history.record(states[-1], merge="slider 0")  # a second drag of the same slider
    states.append(edits.set_slider(states[-1], face, 0, 0.9))
    back = history.undo(states[-1])
    assert back is states[3]
    assert history.undo(back) is states[0]
    assert history.redo(states[0]) is states[3]
    assert not History().can_undo and History().undo(states[0]) is states[0]


def test_a_drag_sets_the_pose_and_engaged_the_reference_too(face):
    """A drag's weights become the sliders; while engaged the reference too, so the face shows
    them as found (the drag held the selection itself) and later moves start from there."""
    case = examples.eyelid_case(face)
    posing = Posing(face)
    weights = case.w_slider.copy()
    posing.state = edits.set_pose(posing.state, weights)
    assert np.array_equal(posing.applied(), weights) and not posing.state.engaged
    posing.state = edits.set_selection(posing.state, case.selection)
    posing.state = edits.engage(posing.state, posing.applied())
    posing.state = edits.set_pose(posing.state, case.w_ref)
    assert np.array_equal(posing.state.reference, case.w_ref)
    assert np.allclose(posing.applied(), case.w_ref, atol=1e-12)


def test_pins_are_a_sorted_set():
    state = edits.initial_state(default_model())
    state = edits.toggle_pin(edits.toggle_pin(state, 9), 3)
    assert state.pins == (3, 9)
    assert edits.toggle_pin(state, 9).pins == (3,)
    assert edits.set_pins(state, [5, 5, 1]).pins == (1, 5)


def test_a_cancelled_gesture_leaves_the_history_as_before_it(face):
    history = History()
    start = edits.initial_state(face)
    moved = edits.set_slider(start, face, 1, 0.3)
    history.record(start)
    back = history.undo(moved)  # something to redo
    history.record(back, merge="grab")
    dragged = edits.set_slider(back, face, 0, 0.7)
    assert history.cancel_gesture(dragged) is back
    assert history.can_redo and history.redo(back) is moved  # the redo survives the cancel
    assert history.cancel_gesture(moved) is moved  # no gesture: nothing to cancel


def test_a_gesture_that_moves_sliders_only_later_still_clears_the_redo(face):
    """A gesture whose first frame changes no slider (a press before the cursor moves) keeps
    what can be redone; once a later frame moves sliders, a redo must not bring back the
    sliders from before it (the gesture would be lost)."""
    history = History()
    start = edits.initial_state(face)
    moved = edits.set_slider(start, face, 1, 0.3)
    history.record(start)
    back = history.undo(moved)
    history.record(back, merge="grab", sliders_changed=False)
    dragged = edits.set_slider(back, face, 0, 0.7)
    history.record(back, merge="grab", sliders_changed=True)
    history.end_gesture()
    assert not history.can_redo
    assert history.redo(dragged) is dragged
    assert history.undo(dragged) is back


def test_a_drag_with_any_a_from_a_session_solves(face):
    """A session may hold any a >= 0, infinity included: a drag while engaged still solves,
    holding the selection as firmly as the largest a the solver takes."""
    from blendatten_app.gui.dragging import DragTool

    case = examples.eyelid_case(face)
    camera = Camera(aspect=1.6).framing_points(face.neutral)
    corner = int(examples.most_moved_vertices(face, "mouthSmileLeft", 1)[0])
    x, y = camera.project(face.neutral[[corner]], 1280, 800)[0]
    for alpha in (float("inf"), 1e300, 1e-300):
        state = edits.set_alpha(
            edits.set_selection(edits.initial_state(face), case.selection), alpha
        )
        state = edits.engage(state, state.sliders)
        tool = DragTool(face)
        tool.begin(corner, camera, (x, y), (1280, 800), state.sliders)
        assert tool.follow(camera, (x, y), state) is None  # not moved yet: nothing solved
        weights = tool.follow(camera, (x, y - 10), state)
        assert weights is not None and np.all(np.isfinite(weights))


def test_an_off_centre_lens_keeps_rays_and_projections_together_and_frames_the_free_area(face):
    """The view's centre follows the area the panels leave (a lens shift): a pixel's ray passes
    through the point projected there, and framing fits the face inside that area."""
    size = (1280, 800)
    # The free area: x 380..920, y 20..480 (a Timeline docked under the view).
    (x0, y0), (x1, y1) = (380.0, 20.0), (920.0, 480.0)
    shift = ((x0 + x1) / size[0] - 1.0, 1.0 - (y0 + y1) / size[1])
    visible = ((x1 - x0) / size[0], (y1 - y0) / size[1])
    camera = replace(Camera(aspect=1.6, yaw=20.0, pitch=5.0), shift=shift)
    camera = camera.framing_points(face.neutral, visible=visible)
    pixels = camera.project(face.neutral, *size)
    assert pixels[:, 0].min() >= x0 and pixels[:, 0].max() <= x1
    assert pixels[:, 1].min() >= y0 and pixels[:, 1].max() <= y1
    target = camera.project(np.array([camera.target]), *size)[0]
    np.testing.assert_allclose(target, [(x0 + x1) / 2, (y0 + y1) / 2], atol=1e-6)
    for point, (x, y) in zip(face.neutral[::500], pixels[::500], strict=True):
        origin, direction = camera.ray(x, y, *size)
        off = (point - origin) - ((point - origin) @ direction) * direction
        assert np.linalg.norm(off) < 1e-9 * camera.distance


def test_slider_groups():
    groups = dict(
        slider_groups(
            ["jawOpen", "browDownLeft", "eyeBlinkLeft", "extra", "mouthClose", "tongueOut"]
        )
    )
    assert list(groups) == ["Brow", "Eyes", "Mouth", "Jaw", "Tongue", "Other"]
    assert slider_groups(["b", "a"]) == [("Sliders", [1, 0])]
    # Numbers as numbers and case aside, as a person sorts them.
    names = ["target10", "target2", "Target1", "target1", "target02b", "target", "3", "x"]
    order = slider_groups(names)[0][1]
    assert [names[i] for i in order] == [
        "3", "target", "Target1", "target1", "target2", "target02b", "target10", "x",
    ]  # fmt: skip


def test_shortcut_table_is_unambiguous():
    from blendatten_app.gui.app import PosingApp

    combos = [(s.key, s.ctrl, s.shift, s.alt) for s in SHORTCUTS]
    assert len(combos) == len(set(combos))
    for shortcut in SHORTCUTS:
        assert callable(getattr(PosingApp, f"action_{shortcut.action}"))


# -- picking ----------------------------------------------------------------------------------


def test_pick_on_the_posed_mesh_not_the_neutral():
    neutral = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], float)
    deltas = np.zeros((1, 3, 3))
    deltas[0, :, 0] = 5.0  # the target moves the triangle 5 to the right
    model = BlendshapeModel(neutral, deltas, ["shift"], faces=[[0, 1, 2]])
    posed = model.blend([1.0])
    origin, direction = np.array([5.0, -0.9, 10.0]), np.array([0.0, 0.0, -1.0])
    hit = pick(origin, direction, posed, model.faces)
    assert hit is not None and hit.vertex == 0 and hit.distance == pytest.approx(10.0)
    assert pick(origin, direction, model.neutral, model.faces) is None


def test_pick_takes_the_first_surface_and_its_nearest_corner():
    front = np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1]], float)
    back = front - [0, 0, 2]
    positions = np.concatenate([front, back])
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    hit = pick(np.array([0.6, 0.3, 5.0]), np.array([0.0, 0.0, -1.0]), positions, faces)
    assert hit.triangle == 0 and hit.vertex == 1


def test_box_visibility_and_brush():
    pixels = np.array([[1.0, 1.0], [5.0, 5.0], [9.0, 9.0]])
    assert in_rectangle(pixels, (0, 0), (6, 6)).tolist() == [True, True, False]
    depth_image = np.full((10, 10), 0.5)
    assert visible_vertices(
        pixels, np.array([0.5, 0.7, 0.49]), depth_image, tolerance=1e-3
    ).tolist() == [True, False, True]
    positions = np.array([[0, 0, 0], [0.5, 0, 0], [0.99, 0, 0], [2, 0, 0]], float)
    vertices, weights = brush_weights(positions, np.zeros(3), 1.0)
    assert vertices.tolist() == [0, 1] and weights[0] == 1.0 and 0.4 < weights[1] < 0.6


def test_camera_rays_hit_what_the_projection_shows(face):
    camera = Camera.framing(
        face.neutral.min(axis=0), face.neutral.max(axis=0), view="three-quarter", aspect=1.6
    )
    tip = int(np.argmax(face.neutral[:, 2]))  # the nose tip is visible from there
    x, y = camera.project(face.neutral[[tip]], 1280, 800)[0]
    hit = pick(*camera.ray(x, y, 1280, 800), face.neutral, face.faces)
    assert np.linalg.norm(hit.point - face.neutral[tip]) < 2e-3


def test_the_picker_finds_what_testing_every_triangle_finds(rng):
    """Rays through random points of random triangles of posed meshes (and rays that miss):
    the picker, which tests only the triangles near the ray, gives the same hit as testing them
    all, however far the pose moved the vertices."""
    from blendatten_app.picking import Picker, pick
    from reference import random_model

    model = random_model(rng, n=400, m=6, faces=True)
    picker = Picker(model.faces, model.neutral)
    for scale in (0.0, 0.3, 3.0):
        positions = model.blend(rng.normal(scale=scale, size=model.n_targets)).astype(np.float32)
        for _ in range(40):
            triangle = model.faces[rng.integers(len(model.faces))]
            u, v = rng.dirichlet([1, 1, 1])[:2]
            corners = positions[triangle].astype(float)
            point = corners[0] + u * (corners[1] - corners[0]) + v * (corners[2] - corners[0])
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            origin = point - 5.0 * direction
            expected = pick(origin, direction, positions, model.faces)
            found = picker.pick(origin, direction, positions)
            assert (found is None) == (expected is None)
            if expected is not None:
                assert (found.triangle, found.vertex) == (expected.triangle, expected.vertex)
        far = picker.pick(np.array([100.0, 100.0, 100.0]), np.array([1.0, 0.0, 0.0]), positions)
        assert far is None and pick([100.0, 100, 100], [1.0, 0, 0], positions, model.faces) is None


def test_a_triangle_is_judged_alone_whatever_else_is_tested(rng):
    """The picker tests fewer triangles than brute force, sometimes a single one: each
    triangle's distance along the ray is the same, to the bit, alone or among others."""
    from blendatten_app.picking import ray_triangle_distances

    positions = rng.normal(size=(60, 3))
    faces = rng.integers(60, size=(40, 3))
    for _ in range(400):  # rays through a point of a triangle's first edge: v is about 0
        a, b = positions[faces[rng.integers(len(faces)), :2]]
        direction = rng.normal(size=3)
        origin = a + rng.uniform() * (b - a) - 3.0 * direction
        with np.errstate(divide="ignore", invalid="ignore"):
            together = ray_triangle_distances(origin, direction, positions, faces)
            alone = [ray_triangle_distances(origin, direction, positions, faces[[k]])[0]
                     for k in range(len(faces))]  # fmt: skip
        np.testing.assert_array_equal(together, alone)


def test_the_picker_skips_non_finite_vertices_as_testing_every_triangle_does():
    """A NaN or infinite weight makes the vertices its target moves non-finite: their
    triangles cannot be hit, every other triangle still can (and the depth of part of the
    view draws whatever may be seen)."""
    from blendatten_app.picking import Picker

    rest, faces = grid_mesh(10)
    picker = Picker(faces, rest)
    camera = Camera(aspect=1.0).framing_points(rest)
    clip_from_world = camera.projection_matrix() @ camera.view_matrix()
    for bad in (np.nan, np.inf):
        positions = rest.copy()
        positions[99] = bad
        # Away from the bad vertex, in its chunk, and in its own triangles.
        for point in ([2.3, 2.6], [6.3, 7.6], [8.6, 8.8]):
            origin, direction = np.array([*point, 5.0]), np.array([0.0, 0.0, -1.0])
            with np.errstate(invalid="ignore"):
                expected = pick(origin, direction, positions, faces)
                found = picker.pick(origin, direction, positions)
            assert (found is None) == (expected is None)
            if expected is not None:
                assert (found.triangle, found.vertex) == (expected.triangle, expected.vertex)
        drawn = sum(count for _, count in picker.ranges_in(clip_from_world, positions))
        assert drawn == len(faces)  # the whole grid is in view, the bad chunk drawn too


def test_the_picker_is_exact_on_a_flat_mesh_along_its_axes(rng):
    """A flat grid (boxes of no thickness) and rays along an axis (a direction with zero
    components), through vertices, edge midpoints and random points, from both sides: the
    picker's boxes lose no hit that testing every triangle finds."""
    from blendatten_app.picking import Picker

    rest, faces = grid_mesh(23, 0.01)
    picker = Picker(faces, rest)
    positions = rest.astype(np.float32)
    vertices = positions[rng.integers(len(rest), size=20)].astype(float)
    edges = (positions[faces[:20, 0]] + positions[faces[:20, 1]]).astype(float) / 2
    points = np.concatenate([vertices, edges, rng.uniform(0, 0.22, size=(20, 3)) * [1, 1, 0]])
    for point in points:
        for direction in ([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]):
            direction = np.array(direction)
            origin = point - direction
            expected = pick(origin, direction, positions, faces)
            found = picker.pick(origin, direction, positions)
            assert expected is not None and found is not None
            assert (found.triangle, found.vertex) == (expected.triangle, expected.vertex)


def test_a_documents_arrays_cannot_change_in_place(face):
    """Caches compare states by identity: an in-place change would be neither solved nor
    drawn, so the state's arrays are read-only copies (an edit makes a new state)."""
    given = np.zeros(face.n_targets)
    state = edits.engage(edits.PoseState(sliders=given), given)
    for array in (state.sliders, state.reference):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    given[0] = 1.0  # the caller's array stays its own
    assert state.sliders[0] == 0.0 and state.reference[0] == 0.0
    moved = edits.set_slider(state, face, 0, 0.5)
    assert moved.sliders[0] == 0.5 and state.sliders[0] == 0.0
    assert edits.replace(moved, alpha=2.0).sliders is moved.sliders  # kept, not copied again


def test_a_new_selection_too_big_for_a_frame_is_prepared_in_the_worker(face, monkeypatch):
    """Engaged, a selection whose first solve is more than a frame's work is solved first in a
    worker: meanwhile the face shows the sliders (the window stays live), then the corrected
    pose, the same as solved at once."""
    import threading

    import blendatten_app.gui.state as state_module

    monkeypatch.setattr(state_module, "BACKGROUND_WORK", -1.0)
    case = examples.eyelid_case(face)
    posing = Posing(face)
    gate = threading.Event()
    real = posing.solver.solve

    def solve(*args, **kwargs):
        if threading.current_thread().name == "selection":
            assert gate.wait(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(posing.solver, "solve", solve)
    posing.state = edits.set_selection(posing.state, case.selection)
    posing.state = replace(edits.engage(posing.state, case.w_ref), sliders=case.w_slider)
    shown = posing.applied()
    assert posing.selection_preparing and not posing.ready
    assert np.array_equal(shown, posing.state.sliders)  # as they are, until it is done
    gate.set()
    assert posing.wait_until_ready(60)
    assert not posing.failure, posing.failure
    expected = AttenuationSolver(face)
    expected.configure(posing.solver_settings(posing.state))
    weights = expected.solve(case.w_slider, case.w_ref).weights
    assert not np.array_equal(weights, posing.state.sliders)  # a correction to show
    np.testing.assert_allclose(posing.applied(), weights, atol=1e-12)
    assert not posing.selection_preparing and not posing.failure
