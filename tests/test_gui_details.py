"""Small things an animator meets every minute: the lock button, the slider filter staying in
view, the status bar's frame rate (or "idle"), a click on a part no target moves."""

from __future__ import annotations

import numpy as np
import pytest
import rigs
from gui_driver import Driver

from blendatten_core.resources import default_model


@pytest.fixture
def face_host():
    from blendatten_app.gui.window import HeadlessHost

    host = HeadlessHost(default_model(), size=(1280, 800))
    yield host, Driver(host)
    host.close()


def test_the_lock_button_reads_l_locked_or_not(face_host):
    _, driver = face_host
    app = driver.app
    jaw = app.posing.model.target_index("jawOpen")
    app.set_view(filter_text="jawOpen")
    driver.frames(2)
    for locked in (True, False):
        driver.click(*driver.centre_of(f"Sliders/{jaw}/L"))  # the row's button, "L" both ways
        assert (jaw in app.posing.state.locked) == locked
        driver.frames(1)


def test_the_filter_stays_above_the_scrolled_sliders(face_host):
    _, driver = face_host
    driver.frames(2)
    filter_before = driver.items.rect("Sliders/##filter")
    first = driver.items.rect("Sliders/##browDownLeft")
    x, y = (first[0][0] + first[1][0]) / 2, first[1][1] + 40
    driver.move(x, y)
    for _ in range(3):
        driver.frames(1, lambda io: io.add_mouse_wheel_event(0.0, -5.0))
    driver.frames(2)
    assert driver.items.rect("Sliders/##filter") == filter_before  # still in view, in place
    assert "Sliders/##browDownLeft" not in driver.items  # the rows scrolled under it


def _status(driver) -> str:
    return next(p[-1] for p in driver.items.items if p[0] == "##status" and "vertices" in p[-1])


def test_the_status_bar_says_idle_while_the_window_sleeps(face_host):
    _, driver = face_host

    def waited(io):
        io.delta_time = 2.0  # the window slept two seconds before this frame

    driver.frames(1, waited)
    assert _status(driver).startswith("idle")
    driver.frames(3)  # drawn again at once (input settling): still only when something changes
    assert _status(driver).startswith("idle")

    def pressed(io):
        io.delta_time = 1 / 50
        io.add_mouse_button_event(0, True)

    driver.move(640, 400)
    driver.frames(1, pressed)
    driver.frames(5, lambda io: setattr(io, "delta_time", 1 / 50))  # a drag: frame after frame
    assert _status(driver).startswith(" 50.0 fps")
    driver.release()


def test_a_click_on_a_part_no_target_moves_selects_nothing_and_says_why():
    from blendatten_app.gui.window import HeadlessHost

    model = rigs.with_glasses(rigs.head_model())
    host = HeadlessHost(model, size=(1280, 800))
    try:
        driver, app = Driver(host), host.app
        driver.frames(2)
        pane = model.neutral[-4:].mean(axis=0)
        x, y = app.camera.project(pane[None, :], *app.size)[0]
        driver.click(x, y)
        assert not app.posing.state.selection
        assert app.message == "no target moves glasses: nothing there can be held"
        assert f"   {app.message}" in [p[-1] for p in driver.items.items if p[0] == "##status"]
    finally:
        host.close()


def test_the_heat_map_has_a_colour_bar_in_the_view(face_host):
    import numpy as np
    from blendatten_app.gui import state as edits
    from blendatten_app.gui.panels import LEGEND_INSET, LEGEND_SIZE
    from blendatten_app.renderer import heat_colour

    host, driver = face_host
    app = driver.app
    model = app.posing.model
    app.edit(edits.set_slider, model, model.target_index("jawOpen"), 0.8)
    driver.frames(2)
    (x0, _), (_, y1) = app.free_rect()
    ends = [round(x0 + LEGEND_INSET + f * LEGEND_SIZE[0]) for f in (0.02, 0.98)]
    expected = [255 * np.array(heat_colour(t)) for t in (0.02, 0.98)]

    def bar_rows() -> int:
        """Rows near the view's bottom left whose two ends are the ramp's two ends."""
        image = host.image()[:, :, :3].astype(int)
        rows = range(round(y1) - 120, round(y1))
        return sum(
            all(np.abs(image[y, x] - c).max() <= 12 for x, c in zip(ends, expected, strict=True))
            for y in rows
        )

    assert bar_rows() == 0
    app.set_view(heat_map=True)
    driver.frames(2)
    assert bar_rows() >= LEGEND_SIZE[1] - 2


@pytest.mark.parametrize("rig", ["embedded", "centimetre OBJ with lashes"])
def test_the_brush_starts_at_half_the_eye_opening(rig, tmp_path):
    """The blink's largest travel of a skin vertex (lashes, which may move further, left
    out), halved: about 5 mm on a human face, however much of the body the targets move."""
    import numpy as np
    from blendatten_app.gui.view import ViewSettings

    from blendatten_core.io import load_model
    from blendatten_core.parts import is_shell

    if rig == "embedded":
        model = default_model()
    else:
        model = load_model(rigs.write_obj_rig(tmp_path, lashes=True))
    skin = np.zeros(model.n_vertices, bool)
    for part in model.parts:
        skin[part.vertex_start : part.vertex_stop] = not is_shell(part.name)
    travels = []
    for name in model.names:
        if name.lower().replace("_", "").startswith("eyeblink"):
            column = model.deltas[:, model.names.index(name)].toarray().reshape(-1, 3)
            travels.append(np.linalg.norm(column, axis=1)[skin].max())
    assert len(travels) == 2
    radius = ViewSettings.for_model(model).brush_radius
    assert radius == pytest.approx(np.mean(travels) / 2, rel=1e-12)
    assert 2.5 < model.to_mm(radius) < 8.0


@pytest.mark.parametrize("toward_cursor", [True, False])
def test_the_wheel_zooms_toward_the_cursor(face_host, toward_cursor):
    """Zoom to mouse position (on by default): the point under the cursor, at the target's
    depth, stays under it; off, the view's centre stays."""
    _, driver = face_host
    app = driver.app
    assert app.view.zoom_to_mouse
    app.set_view(zoom_to_mouse=toward_cursor)
    driver.frames(2)
    (x0, y0), (x1, y1) = app.free_rect()
    cursor = (x0 + 0.3 * (x1 - x0), y0 + 0.35 * (y1 - y0))
    before = app.camera
    origin, direction = before.ray(*cursor, *app.size)
    forward = np.asarray(before.target) - before.eye
    forward /= np.linalg.norm(forward)
    under = origin + direction * ((np.asarray(before.target) - origin) @ forward) / (
        direction @ forward
    )
    driver.move(*cursor)
    driver.frames(1, lambda io: io.add_mouse_wheel_event(0.0, 2.0))
    after = app.camera
    assert after.distance < 0.8 * before.distance
    kept = under if toward_cursor else np.asarray(before.target)
    where = cursor if toward_cursor else before.project(kept[None], *app.size)[0]
    np.testing.assert_allclose(after.project(kept[None], *app.size)[0], where, atol=0.5)


def test_the_brush_outline_follows_the_cursor_at_its_radius(face_host):
    import math

    host, driver = face_host
    app = driver.app
    (x0, y0), (x1, y1) = app.free_rect()
    cursor = ((x0 + x1) / 2, (y0 + y1) / 2)
    driver.move(*cursor)
    driver.frames(2)
    without = host.image()[:, :, :3].astype(int)
    app.set_view(tool="brush")
    driver.move(cursor[0] + 1, cursor[1])
    driver.frames(2)
    with_brush = host.image()[:, :, :3].astype(int)
    camera = app.camera
    pixel = 2 * camera.distance * math.tan(math.radians(camera.fov_y) / 2) / app.size[1]
    radius = app.view.brush_radius / pixel
    assert radius > 8  # a circle to see
    changed = []
    for angle in np.linspace(0, 2 * math.pi, 24, endpoint=False):
        x = round(cursor[0] + 1 + radius * math.cos(angle))
        y = round(cursor[1] + radius * math.sin(angle))
        ring = with_brush[y - 1 : y + 2, x - 1 : x + 2] - without[y - 1 : y + 2, x - 1 : x + 2]
        changed.append(np.abs(ring).max() > 40)
    assert sum(changed) >= 20
    inside = with_brush[round(cursor[1]), round(cursor[0] + 1 + radius / 2)]
    assert np.abs(inside - without[round(cursor[1]), round(cursor[0] + 1 + radius / 2)]).max() < 10


def test_every_chord_fires_its_action_when_typed_within_one_frame(face_host):
    """Ctrl down, Z down, Z up, Ctrl up, all before one frame (fast typing, or a busy frame):
    each shortcut reads the modifiers of its key's own event, so Ctrl+Z undoes and never
    toggles the Z axis (as it did when the frame's polled modifiers were read)."""
    from blendatten_app.gui.shortcuts import SHORTCUTS

    _, driver = face_host
    app = driver.app
    driver.frames(2)
    fired = []
    for name in {shortcut.action for shortcut in SHORTCUTS}:
        setattr(app, f"action_{name}", lambda *args, name=name: fired.append((name, args)))
    for shortcut in SHORTCUTS:
        fired.clear()
        driver.chord(shortcut.key, ctrl=shortcut.ctrl, shift=shortcut.shift, alt=shortcut.alt)
        assert fired == [(shortcut.action, shortcut.arguments)], (shortcut.label, fired)


def test_a_fast_ctrl_z_undoes_a_slider_move(face_host):
    from blendatten_app.gui import state as edits

    _, driver = face_host
    app = driver.app
    model = app.posing.model
    jaw = model.target_index("jawOpen")
    before = app.posing.state
    app.edit(edits.set_slider, model, jaw, 0.7)
    driver.frames(2)
    driver.chord("z", ctrl=True)
    after = app.posing.state
    assert after.sliders[jaw] == 0.0  # undone
    assert after.new_axes == before.new_axes  # and no axis toggled


def test_a_windows_key_events_carry_their_own_modifiers():
    """What the window's key callback makes of glfw's events: every bound key has a glfw code,
    and a press keeps the modifiers of its event (releases and repeats make none)."""
    import glfw
    from blendatten_app.gui.shortcuts import SHORTCUTS, KeyPress, glfw_key_names, glfw_press

    names = glfw_key_names(glfw)
    assert {shortcut.key for shortcut in SHORTCUTS} <= set(names.values())
    press = glfw_press(glfw, names, glfw.KEY_Z, glfw.PRESS, glfw.MOD_CONTROL | glfw.MOD_SHIFT)
    assert press == KeyPress("z", ctrl=True, shift=True)
    assert glfw_press(glfw, names, glfw.KEY_3, glfw.PRESS, 0) == KeyPress("_3")
    assert glfw_press(glfw, names, glfw.KEY_Z, glfw.RELEASE, glfw.MOD_CONTROL) is None
    assert glfw_press(glfw, names, glfw.KEY_Z, glfw.REPEAT, glfw.MOD_CONTROL) is None


def _blocked_preparations(monkeypatch, app):
    """Every drag prepared in the worker, each preparation waiting for its event."""
    import threading

    import blendatten_app.gui.state as state_module

    monkeypatch.setattr(state_module, "BACKGROUND_WORK", -1.0)
    solver = app.drag_tool.solver
    real = solver.prepare
    gates: list[threading.Event] = []

    def prepare(w_start, drags):
        gate = threading.Event()
        gates.append(gate)
        assert gate.wait(60), "never let through"
        real(w_start, drags)

    monkeypatch.setattr(solver, "prepare", prepare)
    return gates


def _press_on_the_corner(driver, face):
    from gui_scenarios import visible_vertex

    app = driver.app
    driver.key("d")
    driver.frames(2)
    corner = visible_vertex(app, face, "mouthSmileLeft")
    x, y = app.camera.project(app.scene.renderer.positions[[corner]].astype(np.float64),
                              *app.size)[0]  # fmt: skip
    driver.move(round(x), round(y))
    driver.move(round(x), round(y))
    driver.press()
    return corner, round(x), round(y)


def test_a_drag_being_prepared_keeps_the_window_live_and_its_release(face_host, monkeypatch):
    """While a drag's preparation runs in the worker (a big hold's S^T L S), frames go on, the
    handle follows the cursor and nothing is solved; a release meanwhile is kept: once the
    preparation ends, the pose at the handle's last place is solved and is one undo step."""
    from blendatten_core.manipulation import ManipulationSolver

    _, driver = face_host
    app, face = driver.app, driver.app.posing.model
    gates = _blocked_preparations(monkeypatch, app)
    before = app.posing.state
    corner, x, y = _press_on_the_corner(driver, face)
    for step in range(1, 6):
        driver.move(x, y - 4 * step)
    grab = app.drag_tool.grab
    assert app.drag_preparing and len(gates) == 1
    assert grab.handle[1] > grab.start_point[1]  # the handle follows the cursor
    assert app.posing.state is before and grab.result is None  # nothing solved yet
    driver.release()
    driver.move(x + 40, y + 40)  # after the release: moves nothing
    driver.frames(3)
    assert app.drag_tool.grab is grab and grab.released and app.posing.state is before
    handle = grab.handle.copy()
    gates[0].set()
    assert app.drag_tool.wait_until_prepared(60)
    driver.frames(1)
    assert app.drag_tool.grab is None and not app.drag_preparing
    np.testing.assert_array_equal(grab.handle, handle)
    settings = app.drag_tool.settings(before, {corner})
    expected = ManipulationSolver(face, settings).solve(grab.start_weights, grab.drags)
    np.testing.assert_allclose(app.posing.state.sliders, expected.weights, atol=1e-12)
    app.action_undo()  # the whole drag, as one step
    assert np.array_equal(app.posing.state.sliders, before.sliders)


def test_esc_cancels_a_drag_being_prepared(face_host, monkeypatch):
    _, driver = face_host
    app, face = driver.app, driver.app.posing.model
    gates = _blocked_preparations(monkeypatch, app)
    before, undo_depth = app.posing.state, len(app.history._undo)
    _, x, y = _press_on_the_corner(driver, face)
    driver.move(x, y - 20)
    assert app.drag_preparing
    driver.release()
    driver.key("escape")
    assert app.drag_tool.grab is None and app.message == "drag cancelled"
    gates[0].set()
    assert app.drag_tool.wait_until_prepared(60)
    driver.frames(2)
    assert app.posing.state is before and len(app.history._undo) == undo_depth
