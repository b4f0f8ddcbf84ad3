"""Scenarios that drive the posing tool with synthetic input, for either host.

Run in the test process with the EGL host, and, for a real glfw window under Xvfb, in a
subprocess of its own (``python tests/gui_scenarios.py NAME``): an EGL and a GLX context do not
share one process well.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from blendatten_app.gui import state as edits

from blendatten_core import Selection, examples
from blendatten_core.timeline import Animation

SIZE = (1280, 800)


def independent_pick(origin, direction, positions, faces):
    """The nearest hit triangle by plane intersection and barycentric coordinates, one triangle
    at a time (another algorithm than the app's), and its corner nearest the hit."""
    best, best_t = None, np.inf
    for index, (a, b, c) in enumerate(positions[faces]):
        normal = np.cross(b - a, c - a)
        denominator = normal @ direction
        if abs(denominator) < 1e-18:
            continue
        t = normal @ (a - origin) / denominator
        if t <= 0 or t >= best_t:
            continue
        point = origin + t * direction
        matrix = np.column_stack([b - a, c - a])
        (u, v), *_ = np.linalg.lstsq(matrix, point - a, rcond=None)
        if u >= -1e-12 and v >= -1e-12 and u + v <= 1 + 1e-12:
            best, best_t = index, t
    point = origin + best_t * direction
    corners = faces[best]
    return int(corners[np.argmin(np.linalg.norm(positions[corners] - point, axis=1))])


def the_papers_workflow(driver, face):
    """Move a slider, select the disturbed points by clicking, engage, move another slider:
    the selection holds while the rest moves; release bakes the pose."""
    app = driver.app
    case = examples.eyelid_case(face)
    before = driver.host.image()
    # 1. Place the eyelid with the slider.
    driver.set_slider("eyeBlinkLeft", 0.6)
    blink = face.target_index("eyeBlinkLeft")
    assert app.posing.state.sliders[blink] == pytest.approx(0.6, abs=0.02)
    # 2. Select the points to hold: click on them in the viewport, Shift adds.
    driver.key("f")  # nothing selected: frame all
    chosen = []
    for k, vertex in enumerate(case.selection.vertices[:3]):
        positions = app.scene.renderer.positions.astype(np.float64)
        # imgui floors the mouse position: the expected pick is at the pixel it sees.
        x, y = np.floor(app.camera.project(positions[[vertex]], *app.size)[0])
        origin, direction = app.camera.ray(x, y, *app.size)
        expected = independent_pick(origin, direction, positions, face.faces)
        driver.click(x, y, shift=k > 0)
        assert app.last_picked == expected
        chosen.append(expected)
    assert set(app.posing.state.selection.vertices.tolist()) == set(chosen)
    # 3. Hold only y of the next vertex: toggle X and Z off, Shift-click it.
    driver.key("x")
    driver.key("z")
    assert app.posing.state.new_axes == "y"
    positions = app.scene.renderer.positions.astype(np.float64)
    x, y = app.camera.project(positions[[case.selection.vertices[3]]], *app.size)[0]
    driver.click(x, y, shift=True)
    height_only = app.last_picked
    selection = app.posing.state.selection
    assert height_only not in chosen and selection.axes_of(height_only) == "y"
    assert all(selection.axes_of(vertex) == "xyz" for vertex in chosen)
    driver.key("x")
    driver.key("z")
    assert app.posing.state.new_axes == "xyz"
    # The screenshot shows the held points as amber markers (all three axes) where they are.
    driver.frames(1)
    image = driver.host.image().astype(int)
    for vertex in chosen:
        px, py = (
            app.camera.project(
                app.scene.renderer.positions[[vertex]].astype(np.float64), *app.size
            )[0]
            .round()
            .astype(int)
        )
        r, g, b = image[py - 1 : py + 2, px - 1 : px + 2].reshape(-1, 3).max(axis=0)
        assert r > 180 and g > 140 and b < 90, (vertex, (r, g, b))
    # 4. Engage (the E key), then move the sliders that disturb the eyelid.
    driver.key("e")
    assert app.posing.state.engaged
    held_before = app.scene.renderer.positions[chosen].astype(np.float64)
    for name in ("browDownLeft", "eyeSquintLeft"):
        driver.set_slider(name, 1.0)
    state = app.posing.state
    applied = app.posing.applied()
    assert state.sliders[face.target_index("browDownLeft")] == pytest.approx(1.0, abs=0.02)
    held_after = face.blend(applied)[chosen]
    asked = face.blend(state.sliders)[chosen]
    moved = np.linalg.norm(held_after - held_before, axis=1).max()
    requested = np.linalg.norm(asked - held_before, axis=1).max()
    assert moved < 0.3 * requested  # the selection stays (within tolerance)...
    rest = np.setdiff1d(np.arange(face.n_vertices), case.selection.grow(face, 2).vertices)
    assert (
        np.linalg.norm(face.blend(applied)[rest] - face.blend(state.reference)[rest], axis=1).max()
        > 0.002
    )  # ...the rest moves
    metrics = app.posing.metrics
    assert metrics is not None and metrics.selected_motion_removed > 0.5
    # 5. Release: the sliders now hold the applied weights, the face does not jump.
    driver.key("e")
    assert not app.posing.state.engaged
    assert np.array_equal(app.posing.state.sliders, applied)
    assert np.array_equal(app.posing.applied(), applied)
    driver.frames(1)
    after = driver.host.image()
    assert (
        after.shape == (*SIZE[::-1], 3)
        and np.abs(after.astype(int) - before.astype(int)).mean() > 0.5
    )


def box_select_takes_only_visible_vertices(driver, face):
    app = driver.app
    driver.key("_3")  # side view: the far side of the head is hidden
    driver.frames(2)
    width, height = app.size
    driver.drag((width * 0.35, height * 0.2), (width * 0.65, height * 0.8))
    selected = app.posing.state.selection.vertices
    assert selected.size > 50
    # Seen from the right (-x), the selected vertices lie on the right half of the head.
    assert np.mean(face.neutral[selected, 0] < 0) > 0.9


def _expected_effect(shortcut, face):
    """What each shortcut must do: a check of (app state before, after) for its action."""
    from blendatten_app.camera import VIEWS

    from blendatten_core.names import NameIndex

    twins = NameIndex(face.names).mirror_map()

    def view(before, after, name):
        return (after.camera.yaw, after.camera.pitch) == VIEWS[name] and (
            after.camera.target == before.camera.target
        )

    def framed(before, after):
        return after.camera.target != before.camera.target and after.camera.yaw == 17.0

    checks = {
        "undo": lambda b, a: a.sliders[0] == b.undone_slider,
        "redo": lambda b, a: a.sliders[0] == b.redone_slider,
        "toggle_attenuation": lambda b, a: a.engaged != b.engaged,
        "frame_selection": framed,
        "frame_all": lambda b, a: framed(b, a) and a.camera.distance > b.face_distance,
        "frame_face": lambda b, a: framed(b, a) and a.camera.distance < b.all_distance,
        "view": lambda b, a: view(b, a, *shortcut.arguments),
        "toggle": lambda b, a: (
            getattr(a.view, shortcut.arguments[0]) != getattr(b.view, shortcut.arguments[0])
        ),
        "tool": lambda b, a: b.view.tool == "select" and a.view.tool == shortcut.arguments[0],
        "toggle_axis": lambda b, a: set(a.new_axes) == set(b.new_axes) ^ set(shortcut.arguments),
        "grow_selection": lambda b, a: set(b.vertices) < set(a.vertices),
        "shrink_selection": lambda b, a: set(a.vertices) < set(b.vertices),
        "mirror_selection": lambda b, a: (
            set(b.vertices) < set(a.vertices) and (face.neutral[a.vertices, 0] < 0).any()
        ),
        "mirror_pose": lambda b, a: all(
            a.sliders[i] == b.sliders[t] for i, t in enumerate(twins) if t is not None
        ),
        "invert_selection": lambda b, a: (
            not set(a.vertices) & set(b.vertices)
            and len(a.vertices) == face.n_vertices - len(b.vertices)
        ),
        "clear_selection": lambda b, a: len(a.vertices) == 0,
        "save_session": lambda b, a: a.prompt == "Save session",  # never saved: asks where
        "open_model": lambda b, a: a.prompt == "Open model",
        "quit": lambda b, a: a.should_exit,  # nothing unsaved: closes at once
        # The clip's (set up with keys of sliders 0 and 1 at frames 2, 5 and 8, but none of
        # slider 0 at 5 before "key"; the playhead at 5, slider 0 chosen):
        "play": lambda b, a: a.playing and not b.playing,
        "step_frame": lambda b, a: a.frame == b.frame + shortcut.arguments[0],
        "step_key": lambda b, a: a.frame == {1: 8, -1: 2}[shortcut.arguments[0]],
        "first_frame": lambda b, a: a.frame == 0,
        "last_frame": lambda b, a: a.frame == b.frame_count - 1,
        "key": lambda b, a: (
            a.keys_here
            == (
                b.keys_here | {0}
                if shortcut.arguments == ("chosen",)
                else set(range(face.n_targets))
            )
        ),
        "delete_keys": lambda b, a: (
            a.keys_here == ({1} if shortcut.arguments == ("chosen",) else set())
        ),
    }
    return checks[shortcut.action]


def every_shortcut_does_what_it_says(driver, face):
    """Each shortcut of the table, pressed as a user does, has its own effect (not merely some
    change: swapped views or toggles that flip the wrong setting would fail)."""
    from types import SimpleNamespace

    from blendatten_app.gui.shortcuts import SHORTCUTS

    app = driver.app

    def snapshot(**extra):
        state = app.posing.state
        animation = state.animation
        if animation is not None:
            frame = app.posing.frame
            extra.update(
                frame=frame, playing=app.transport.playing, frame_count=animation.frame_count,
                keys_here={s for s in animation.edit.tracks if animation.edit.keyed(s, frame)},
            )  # fmt: skip
        return SimpleNamespace(
            sliders=state.sliders.copy(), engaged=state.engaged, new_axes=state.new_axes,
            vertices=state.selection.vertices.tolist(), view=app.view, camera=app.camera,
            prompt=app.files.prompt.title if app.files.prompt else None,
            should_exit=app.should_exit, **extra,
        )  # fmt: skip

    seed = examples.most_moved_vertices(face, "eyeBlinkLeft", 1)
    for shortcut in SHORTCUTS:
        # Give every action something to act on: a selection that grows, shrinks and mirrors,
        # all axes on, an asymmetric pose to mirror, a camera that no named view or framing
        # leaves as it is, something to undo and redo, and nothing unsaved.
        app.posing.state = replace(
            app.posing.state,
            new_axes="xyz",
            sliders=face.weight_vector({"eyeBlinkLeft": 0.5}),
            selection=Selection.from_vertices(seed).grow(face, 2),
            reference=None,
        )
        app.history = edits.History()
        app.edit(edits.set_slider, face, 0, 0.25)
        if shortcut.action == "redo":
            app.action_undo()
        app.files.saved_state = app.posing.state
        app.camera = replace(app.camera, yaw=17.0, pitch=3.0, distance=2.0)
        app.set_view(tool="select")
        app.files.prompt, app.files.question, app.should_exit = None, None, False
        app.set_view(chosen_sliders=())
        app.transport.pause()
        if shortcut.clip:
            clip = Animation.new(face, frames=12)
            for frame in (2, 5, 8):
                clip = clip.keyed([0, 1], frame, [0.1 * frame, 0.2], "linear")
            if shortcut.action == "key":  # slider 0 gets its key at 5 from the shortcut
                clip = clip.with_edit(clip.edit.without_keys([0], 5))
            app.posing.state = replace(app.posing.state, animation=clip)
            app.posing.frame = 5
            app.set_view(chosen_sliders=(0,))
            app.files.saved_state = app.posing.state
        distances = {}
        for which in ("face", "all"):
            probe = replace(app.camera)
            app.frame(which)
            distances[which] = app.camera.distance
            app.camera = probe
        driver.frames(2)
        before = snapshot(
            undone_slider=0.0, redone_slider=0.25,
            face_distance=distances["face"], all_distance=distances["all"],
        )  # fmt: skip
        driver.key(shortcut.key, ctrl=shortcut.ctrl, shift=shortcut.shift, alt=shortcut.alt)
        assert _expected_effect(shortcut, face)(before, snapshot()), shortcut.label


def slider_ctrl_click_types_a_value(driver, face):
    """Filter the sliders by name, then Ctrl+click one and type its value."""
    from imgui_bundle import imgui

    app = driver.app
    driver.click(*driver.centre_of("##filter"))
    driver.type_text("jawOp")
    assert app.view.filter_text == "jawOp"
    driver.frames(2)
    driver.click(*driver.centre_of("##jawOpen"), ctrl=True)
    driver.key("a", ctrl=True)  # select what the field holds
    driver.type_text("0.25")
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, True))
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, False))
    assert app.posing.state.sliders[face.target_index("jawOpen")] == pytest.approx(0.25, abs=1e-6)


def brush_paints_a_soft_selection(driver, face):
    """The brush (B) paints falling-off weights; Ctrl erases; one stroke is one undo step."""
    app = driver.app
    driver.key("b")
    assert app.view.brush
    app.set_view(brush_radius=0.02)
    centre = app.scene.renderer.positions[
        examples.most_moved_vertices(face, "cheekSquintLeft", 1)
    ].astype(float)
    x, y = app.camera.project(centre, *app.size)[0]
    driver.drag((x - 10, y), (x + 10, y))
    selection = app.posing.state.selection
    assert selection.vertices.size > 5 and selection.is_soft
    assert selection.weights.max() > 0.9 and selection.weights.min() < 0.5
    driver.key("z", ctrl=True)
    assert not app.posing.state.selection  # the whole stroke undone at once
    driver.key("z", ctrl=True, shift=True)
    assert app.posing.state.selection == selection
    driver.modifiers(ctrl=True)
    driver.drag((x - 3, y), (x + 3, y))
    driver.modifiers()
    assert app.posing.state.selection.vertices.size < selection.vertices.size


def per_vertex_axes_and_undo(driver, face):
    """Pick a vertex, hold only its y; the slider drag undoes in one step; release redoes."""
    app = driver.app
    vertex = int(examples.most_moved_vertices(face, "jawOpen", 1)[0])
    x, y = app.camera.project(app.scene.renderer.positions[[vertex]].astype(float), *app.size)[0]
    driver.click(x, y)
    picked = app.last_picked
    assert app.posing.state.selection.axes_of(picked) == "xyz"
    for axis in ("x", "z"):
        driver.click(*driver.centre_of(f"{axis.upper()}##vertex"))
    assert app.posing.state.selection.axes_of(picked) == "y"
    before = app.posing.state
    driver.set_slider("browInnerUp", 0.8)
    assert app.posing.state.sliders[face.target_index("browInnerUp")] > 0.7
    driver.key("z", ctrl=True)
    assert app.posing.state is before  # the drag's many frames are one step
    driver.key("y", ctrl=True)
    assert app.posing.state.sliders[face.target_index("browInnerUp")] > 0.7


def the_papers_keystrokes(driver, face):
    """Section 5 of the paper: move, undo the move, select the disturbed points, engage, redo
    the move, release; the points stay where they were and the rest of the move is applied."""
    app = driver.app
    case = examples.eyelid_case(face)
    driver.set_slider("eyeBlinkLeft", 0.6)  # the earlier adjustment
    placed = app.scene.renderer.positions.astype(np.float64).copy()
    driver.set_slider("browDownLeft", 1.0)  # the offending move
    brow = face.target_index("browDownLeft")
    assert app.posing.state.sliders[brow] == pytest.approx(1.0, abs=0.02)
    driver.key("z", ctrl=True)  # undo it
    assert app.posing.state.sliders[brow] == 0.0
    for k, vertex in enumerate(case.selection.vertices):  # select what it disturbed
        driver.click(*pixel_picking(app, face, vertex), shift=k > 0)
    held = app.posing.state.selection.vertices
    assert held.size >= 3
    driver.key("e")  # engage
    driver.key("z", ctrl=True, shift=True)  # redo the move: now corrected
    state = app.posing.state
    assert state.engaged and state.sliders[brow] == pytest.approx(1.0, abs=0.02)
    assert state.selection.vertices.size == held.size  # the redo kept the selection
    asked = face.blend(state.sliders)
    driver.key("e")  # release: the corrected weights become the sliders
    final = face.blend(app.posing.state.sliders)
    moved = np.linalg.norm(final[held] - placed[held], axis=1).max()
    requested = np.linalg.norm(asked[held] - placed[held], axis=1).max()
    assert moved < 0.3 * requested
    brow_vertices = examples.most_moved_vertices(face, "browDownLeft", 20)
    assert (
        np.linalg.norm(final[brow_vertices] - placed[brow_vertices], axis=1).mean() > 0.002
    )  # the brow moved


def visible_vertex(app, face, target: str) -> int:
    """The vertex that ``target`` moves most among those a click on it picks (the most moved
    ones may sit inside the mouth)."""
    positions = app.scene.renderer.positions.astype(np.float64)
    for vertex in examples.most_moved_vertices(face, target, 40):
        x, y = np.floor(app.camera.project(positions[[vertex]], *app.size)[0])
        if independent_pick(*app.camera.ray(x, y, *app.size), positions, face.faces) == vertex:
            return int(vertex)
    raise AssertionError(f"no visible vertex of {target}")


def pixel_picking(app, face, vertex: int) -> tuple[float, float]:
    """A whole pixel (what imgui sees: it floors the mouse position) near ``vertex`` on screen
    where a click picks it, by the independent ray cast."""
    positions = app.scene.renderer.positions.astype(np.float64)
    x, y = np.floor(app.camera.project(positions[[vertex]], *app.size)[0])
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1), (-1, 0), (0, -1), (-1, -1), (1, -1), (-1, 1)):
        ray = app.camera.ray(x + dx, y + dy, *app.size)
        if independent_pick(*ray, positions, face.faces) == vertex:
            return x + dx, y + dy
    raise AssertionError(f"no pixel near vertex {vertex} picks it")


def grab_and_move(driver, vertex: int, up_mm: float, *, keys=(), cancel=False):
    """Press on ``vertex``, move the cursor up by the pixels of ``up_mm`` at its depth in five
    steps (pressing ``keys`` after the first), release (first Esc with ``cancel``, Ctrl+Z with
    ``cancel="undo"``)."""

    app = driver.app
    position = app.scene.renderer.positions[[vertex]].astype(np.float64)
    x, y = app.camera.project(position, *app.size)[0]
    up = np.asarray(app.camera.view_matrix()[1, :3])
    _, y_up = app.camera.project(position + up * up_mm / 1000, *app.size)[0]
    x, y, pixels = round(x), round(y), round(y - y_up)
    driver.move(x, y)
    driver.move(x, y)
    driver.press()
    assert app.drag_tool.grab is not None and app.drag_tool.grab.vertex == vertex
    for step in range(1, 6):
        driver.move(x, y - pixels * step / 5)
        if step == 1:
            for key in keys:
                driver.key(key)
    grab = app.drag_tool.grab
    if cancel == "undo":
        driver.key("z", ctrl=True)
    elif cancel:
        driver.key("escape")
    driver.release()
    assert app.drag_tool.grab is None
    return grab


def dragging_points_moves_the_sliders(driver, face):
    """The drag tool (D): the left mouth corner dragged up 5 mm raises the smile and reaches
    within 0.5 mm; one drag is one undo step; with the lower eyelid held and engaged the eyelid
    stays (under 10% of its motion without the hold) and the corner still reaches; a Ctrl+click pin stays within 0.1 mm;
    X constrains the drag to an axis; Esc cancels; a pin is removed from its list; X-mirror
    drags the mirror image too; "a for 90%" removes that share of the held motion."""
    from blendatten_core.manipulation import ManipulationSolver

    app = driver.app
    driver.key("d")
    assert app.view.tool == "drag"
    driver.frames(2)
    corner = visible_vertex(app, face, "mouthSmileLeft")
    smile = face.target_index("mouthSmileLeft")

    def position(vertex):
        return face.blend(app.posing.applied())[vertex]

    # 1. Drag the corner up: the smile rises, the corner follows.
    before, start = app.posing.state.sliders.copy(), position(corner)
    grab = grab_and_move(driver, corner, 5.0)
    asked = grab.handle - grab.start_point
    assert abs(asked[1] - 0.005) < 0.0005 and abs(asked[0]) < 1e-12  # the cursor's 5 mm up
    reached = position(corner) - start
    assert abs(reached[1] - 0.005) < 0.0005 and abs(reached[0]) < 0.0005
    assert app.posing.state.sliders[smile] > before[smile] + 0.1
    app.action_undo()
    assert np.array_equal(app.posing.state.sliders, before)  # the whole drag, exactly
    app.action_redo()
    assert app.posing.state.sliders[smile] > before[smile] + 0.1
    app.action_undo()

    # 2. Hold the lower eyelid (which the smile pushes up), engage, drag again: it stays.
    eyelid = Selection.from_vertices(examples.most_moved_vertices(face, "eyeSquintLeft", 6))
    app.edit(edits.set_selection, eyelid)
    driver.key("e")
    assert app.posing.state.engaged
    lid_before = face.blend(app.posing.applied())[eyelid.vertices]
    engaged = app.posing.state
    x, y = (round(v) for v in app.camera.project(
        app.scene.renderer.positions[[corner]].astype(np.float64), *app.size)[0])  # fmt: skip
    driver.click(x, y)  # a press that does not move changes nothing
    assert app.posing.state is engaged
    grab = grab_and_move(driver, corner, 5.0)
    lid_after = face.blend(app.posing.applied())[eyelid.vertices]
    held = np.linalg.norm(lid_after - lid_before, axis=1).max()
    plain = ManipulationSolver(face).solve(grab.start_weights, [grab.target()])
    lid_plain = face.blend(plain.weights)[eyelid.vertices]
    unheld = np.linalg.norm(lid_plain - lid_before, axis=1).max()
    assert unheld > 0.0005 and held < 0.1 * unheld
    assert grab.result.held_motion_unheld == pytest.approx(unheld, rel=1e-6)
    reached = position(corner) - start
    assert abs(reached[1] - 0.005) < 0.0005 and abs(reached[0]) < 0.0005
    state = app.posing.state
    assert np.array_equal(app.posing.applied(), state.sliders)  # the drag's pose, as it is
    assert "Attenuation/the drag moved the selection by" in driver.items  # the before/after shown
    driver.key("e")  # release
    app.action_undo()
    app.action_undo()
    app.edit(edits.set_selection, Selection())
    driver.frames(2)  # the scene shows the pose before the drags again

    # 3. Pin the other corner with Ctrl+click, drag: the pin stays.
    other = visible_vertex(app, face, "mouthSmileRight")
    x, y = app.camera.project(app.scene.renderer.positions[[other]].astype(np.float64), *app.size)[
        0
    ]
    driver.click(x, y, ctrl=True)
    assert app.posing.state.pins == (other,)
    driver.frames(2)
    pinned_at = position(other)
    grab_and_move(driver, corner, 5.0)
    assert np.linalg.norm(position(other) - pinned_at) < 0.0001
    assert app.posing.state.sliders[smile] > before[smile] + 0.05

    # A pinned vertex that is grabbed follows the cursor (its pin gives way while it is held).
    moved_pin = grab_and_move(driver, other, 3.0)
    assert moved_pin.result.reach_errors[0] < 0.0005 and app.posing.state.pins == (other,)
    app.action_undo()

    # 4. X while dragging: along x only, however the cursor moves.
    grab = grab_and_move(driver, corner, 4.0, keys=("x",))
    assert grab.axis == 0
    asked = grab.handle - grab.start_point
    assert asked[1] == 0.0 and asked[2] == 0.0

    # 5. Esc cancels: the pose and the undo history as before the press.
    sliders, undo_depth = app.posing.state, len(app.history._undo)
    grab_and_move(driver, corner, 5.0, cancel=True)
    assert app.posing.state is sliders and len(app.history._undo) == undo_depth
    grab_and_move(driver, corner, 5.0, cancel="undo")  # Ctrl+Z while dragging: the same
    assert app.posing.state is sliders and len(app.history._undo) == undo_depth

    # 6. The pin is listed and removed from the list.
    driver.frames(2)
    driver.click(*driver.centre_of(f"unpin##{other}"))
    assert app.posing.state.pins == ()

    # 7. X-mirror: the other corner follows the mirrored drag, the two smiles alike.
    app.edit(edits.set_pose, np.zeros(face.n_targets))
    driver.frames(2)
    driver.click(*driver.centre_of("X-mirror"))
    assert app.view.drag_mirror
    image = int(face.mirror_map()[corner])
    start_image = position(image)
    grab = grab_and_move(driver, corner, 5.0)
    assert [drag.vertex for drag in grab.drags] == [corner, image]
    lifted = position(image) - start_image
    assert abs(lifted[1] - 0.005) < 0.0005 and abs(lifted[0]) < 0.0005
    sliders = app.posing.state.sliders
    right = face.target_index("mouthSmileRight")
    assert sliders[right] == pytest.approx(sliders[smile], abs=0.02) and sliders[smile] > 0.1
    app.action_undo()
    app.action_undo()
    driver.click(*driver.centre_of("X-mirror"))
    assert not app.view.drag_mirror

    # 8. "a for 90%": the lid held, engaged, a drag, one click: the drag solved again with the
    # a that removes 90% of the lid's motion without the hold; one undo step takes both back.
    app.edit(edits.set_selection, eyelid)
    if not app.posing.state.engaged:
        driver.key("e")
    assert app.posing.state.engaged
    grab = grab_and_move(driver, corner, 5.0)
    dragged = app.posing.state
    driver.frames(1)
    driver.click(*driver.centre_of("Attenuation/a for 90%"))
    assert app.drag_tool.wait_until_prepared(60)  # the search runs in the worker
    driver.frames(1)
    assert app.posing.state.alpha is not None, (app.message, app.error)
    result = app.last_grab().result
    assert result.held_motion == pytest.approx(0.1 * result.held_motion_unheld, rel=1e-5)
    lid_start = face.blend(grab.start_weights)[eyelid.vertices]
    lid_now = face.blend(app.posing.applied())[eyelid.vertices]
    assert np.linalg.norm(lid_now - lid_start, axis=1).max() == pytest.approx(
        result.held_motion, rel=1e-6)  # fmt: skip
    assert "90%" in app.message
    app.action_undo()
    assert app.posing.state is dragged


def animation_holds_the_eyelid_over_a_base_blink(driver, face):
    """A clip's base layer blinks; with the eyelid held and engaged, a brow keyed on the edit
    layer plays without disturbing the blink: at every frame the held points follow the base,
    while the brow moves as keyed.  Then the curves, the export and the session."""
    import tempfile

    from imgui_bundle import imgui

    from blendatten_core import AttenuationSolver
    from blendatten_core.io.clips import read_frames

    app = driver.app
    folder = Path(tempfile.mkdtemp())
    blink = np.concatenate([np.linspace(0, 1, 13), np.linspace(1, 0, 13)[1:]])  # 25 frames
    rows = "".join(f"{k},{w:.6f}\n" for k, w in enumerate(blink))
    (folder / "blink.csv").write_text("frame,eyeBlinkLeft\n" + rows)
    assert app.files.open_clip(folder / "blink.csv")
    assert app.posing.state.animation is None  # a curve gives no frame rate: asked first
    driver.frames(2)
    assert app.files.prompt.title == "Frame rate of blink.csv"
    driver.click(*driver.centre_of("##path"))
    driver.key("a", ctrl=True)
    driver.type_text("30")
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, True))
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, False))
    assert app.files.prompt is None
    driver.frames(2)
    animation = app.posing.state.animation
    assert animation.frame_count == 25 and animation.rate == 30.0
    assert "Timeline/##frame" in driver.items and "Timeline/Play" in driver.items  # shown
    blink_index, brow = face.target_index("eyeBlinkLeft"), face.target_index("browDownLeft")
    np.testing.assert_allclose(animation.base[:, blink_index], np.round(blink, 6))

    # Hold the blinking eyelid, engage, key the brow: 0 at frame 0 (K with it chosen), 0.8 at
    # frame 12 (moving the slider there keys it).
    eyelid = Selection.from_vertices(examples.most_moved_vertices(face, "eyeBlinkLeft", 20))
    app.edit(edits.set_selection, eyelid)
    driver.key("e")
    assert app.posing.state.engaged
    driver.click(*driver.centre_of("Sliders/browDownLeft"))
    assert app.view.chosen_sliders == (brow,)
    driver.key("k")
    for _ in range(12):
        driver.key("right_arrow")
    assert app.posing.frame == 12
    driver.set_slider("browDownLeft", 0.8)
    edit = app.posing.state.animation.edit
    np.testing.assert_array_equal(edit.key_frames([brow]), [0, 12])
    assert set(edit.tracks) == {brow}  # only the brow is keyed

    # Play on a clock the test steps: a frame per 1/30 s, then two frames' time at once (one
    # dropped, never slowed).
    seconds = [0.0]
    app.transport.clock = lambda: seconds[0]
    driver.key("home")
    driver.key("p")
    shown = []
    for step in [1 / 30] * 10 + [2 / 30] * 7:
        seconds[0] += step
        driver.frames(1)
        shown.append(app.posing.frame)
    assert shown[:10] == list(range(1, 11)) and shown[10:] == list(range(12, 25, 2))
    driver.key("p")
    assert not app.transport.playing

    # The held motion per frame: what the brow would move the eyelid by, and what remains.
    clip = app.posing.state.animation
    applied = app.posing.clip_applied()
    before, after = app.posing.clip.held_motion()
    moving = before > 0.2 * before.max()
    assert moving.sum() >= 12
    # Within the slider ranges (the default) more than half of it goes (of the furthest held
    # point's motion); each frame is corrected exactly as the same pose alone would be.
    assert np.all(after[moving] < 0.5 * before[moving]), (before, after)
    single = AttenuationSolver(face, eyelid, bounds=True)
    for frame in range(25):
        alone = single.solve(clip.requested[frame], clip.base[frame]).weights
        np.testing.assert_allclose(applied[frame], alone, atol=1e-12)
    # The brow still moves as keyed (the rest of the face follows the edit layer) and the blink
    # is the base's.
    assert np.all(applied[12:, brow] > 0.6)
    for frame in (6, 12, 18):
        app.set_frame(frame)
        driver.frames(1)
        np.testing.assert_array_equal(app.applied, applied[frame])
        held = single.held_motion(applied[frame] - clip.base[frame])[0]
        assert held == pytest.approx(after[frame], rel=1e-12)

    # The curves of the chosen slider and the held motion per frame are drawn.
    assert "Timeline/sliders over time" in driver.items
    assert "Timeline/held motion from the base (mm)" in driver.items

    # Scrubbing back over solved frames solves nothing.
    solved = app.posing.clip.solved_frames
    for frame in range(25):
        app.set_frame(frame)
        driver.frames(1)
    assert app.posing.clip.solved_frames == solved

    # Export the corrected clip: the curve reads back as applied.
    assert app.files.export_animation(folder / "corrected.csv")
    back = read_frames(folder / "corrected.csv", face)
    np.testing.assert_allclose(back.weights, applied, atol=1e-12)

    # The session keeps the clip, its keys, the layers and the playhead.
    app.set_frame(7)
    assert app.files.save_session(folder / "session.json")
    app.edit(edits.delete_keys, [brow], 12)
    assert app.files.open_session(folder / "session.json") or app.files.question
    if app.files.question:
        app.files.answer("discard")
    restored = app.posing.state.animation
    assert app.posing.frame == 7 and app.posing.state.engaged
    np.testing.assert_array_equal(restored.base, clip.base)
    np.testing.assert_array_equal(restored.requested, clip.requested)
    # Solved again: the same curve up to rounding (warm starts and steps along a line of
    # data depend on what the solver met before).
    np.testing.assert_allclose(app.posing.clip_applied(), applied, rtol=0, atol=1e-12)


SCENARIOS = {
    "workflow": the_papers_workflow,
    "keystrokes": the_papers_keystrokes,
    "box": box_select_takes_only_visible_vertices,
    "shortcuts": every_shortcut_does_what_it_says,
    "typing": slider_ctrl_click_types_a_value,
    "brush": brush_paints_a_soft_selection,
    "axes": per_vertex_axes_and_undo,
    "drag": dragging_points_moves_the_sliders,
    "animation": animation_holds_the_eyelid_over_a_base_blink,
}


def run(name: str, host) -> None:
    from gui_driver import Driver

    from blendatten_core.resources import default_model

    driver = Driver(host)
    driver.frames(3)
    SCENARIOS[name](driver, default_model())


# -- whole-process scenarios (a window's life: save, quit, relaunch, crash, recover) --------------


def a_state_worth_saving(app, face):
    case = examples.eyelid_case(face)
    app.edit(lambda s: replace(s, sliders=case.w_ref.copy()))
    app.edit(edits.set_selection, case.selection)
    app.action_toggle_attenuation()
    app.edit(lambda s: replace(s, sliders=case.w_slider.copy()))
    app.edit(edits.set_alpha, 77.0)
    app.action_view("three-quarter")


def save_and_quit(driver, face, path):
    """Save through Ctrl+S and its prompt, then Ctrl+Q: nothing unsaved, so it just quits."""
    from imgui_bundle import imgui

    app = driver.app
    a_state_worth_saving(app, face)
    driver.key("s", ctrl=True)
    driver.key("a", ctrl=True)
    driver.type_text(path)
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, True))
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, False))
    assert Path(path).exists() and not app.files.unsaved
    driver.key("q", ctrl=True)
    assert not driver.host.open


def reload(driver, face, path):
    from blendatten_core.io import read_json

    assert driver.app.files.open_session(path)
    driver.frames(3)
    assert driver.app.files.session() == read_json(path)


def crash(driver, face, expected):
    import json
    import os
    import signal

    app = driver.app
    a_state_worth_saving(app, face)
    driver.frames(2)  # the autosave is due at once (the tests set no delay)
    assert app.files.autosave.path.exists()
    Path(expected).write_text(json.dumps(app.files.session()))
    os.kill(os.getpid(), signal.SIGKILL)  # no clean exit


def recover(driver, face, expected):
    import json

    app = driver.app
    assert app.files.restore_offer is not None  # offered at start-up
    driver.frames(2)
    crashed = app.files.restore_offer.path
    driver.click(*driver.centre_of("Restore the autosaved session?/Restore"))
    assert app.files.restore_offer is None and app.files.unsaved
    assert app.files.session()["state"] == json.loads(Path(expected).read_text())["state"]
    # The crashed run's autosave is gone only now that this run autosaved the work itself.
    assert not crashed.exists() and app.files.autosave.path.exists()


def unsaved_quit(driver, face):
    app, host = driver.app, driver.host
    app.edit(edits.set_slider, face, 3, 0.5)
    host.glfw.set_window_should_close(host.window, True)  # the window's close button
    assert host.open and app.files.confirm_quit  # asks instead of closing
    driver.frames(2)
    driver.click(*driver.centre_of("Unsaved changes/Cancel"))
    assert host.open and not app.files.confirm_quit
    driver.key("q", ctrl=True)
    driver.frames(2)
    driver.click(*driver.centre_of("Unsaved changes/Quit without saving"))
    assert not host.open


PROCESS_SCENARIOS = {
    "save_and_quit": save_and_quit,
    "reload": reload,
    "crash": crash,
    "recover": recover,
    "unsaved_quit": unsaved_quit,
}


if __name__ == "__main__":  # the window variant: python tests/gui_scenarios.py NAME [ARG]
    from blendatten_app.gui.window import WindowHost
    from gui_driver import Driver

    from blendatten_core.resources import default_model

    name, args = sys.argv[1], sys.argv[2:]
    host = WindowHost(default_model(), size=SIZE)
    try:
        if name in PROCESS_SCENARIOS:
            driver = Driver(host)
            driver.frames(3)
            PROCESS_SCENARIOS[name](driver, default_model(), *args)
        else:
            run(name, host)
        host.app.files.finish()
    finally:
        host.close()
    print("scenario passed")
