"""The posing tool's files: sessions, poses, selection sets, exports, screenshots, dropped files,
undo over every kind of edit, autosave and recovery, quitting with unsaved work."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from blendatten_app.gui import state as edits

from blendatten_core import Selection, examples
from blendatten_core.resources import default_model

HERE = Path(__file__).resolve().parent


@pytest.fixture
def host():
    from blendatten_app.gui.window import HeadlessHost

    host = HeadlessHost(default_model(), size=(1280, 800))
    host.frame()
    yield host
    host.close()


def posed(app):
    """An engaged eyelid case with options set: a state worth saving."""
    face = app.posing.model
    case = examples.eyelid_case(face)
    app.edit(lambda s: edits.replace(s, sliders=case.w_ref.copy()))
    app.edit(edits.set_selection, case.selection.add([10], "y", 0.5))
    app.action_toggle_attenuation()
    app.edit(lambda s: edits.replace(s, sliders=case.w_slider.copy()))
    app.edit(edits.set_alpha, 123.0)
    app.edit(edits.set_options, free_mode="used", bounds=True, sparse=0.05)
    app.edit(edits.toggle_lock, face.target_index("jawOpen"))
    app.edit(edits.toggle_new_axis, "z")
    app.edit(edits.set_pins, (42, 7))
    app.action_toggle("wireframe")
    app.action_view("three-quarter")


def same_document(a, b):
    for field in ("sliders", "reference"):
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None and y is None) or np.array_equal(x, y), field
    assert a.selection == b.selection
    assert (a.alpha, a.free_mode, a.locked, a.bounds, a.sparse, a.new_axes, a.pins) == (
        b.alpha,
        b.free_mode,
        b.locked,
        b.bounds,
        b.sparse,
        b.new_axes,
        b.pins,
    )


def test_session_round_trip(host, tmp_path):
    from blendatten_app.gui.window import HeadlessHost

    app = host.app
    posed(app)
    assert app.files.unsaved
    assert app.files.save_session(tmp_path / "work.json")
    assert not app.files.unsaved
    other = HeadlessHost(default_model(), size=(1280, 800))
    try:
        assert other.app.files.open_session(tmp_path / "work.json")
        other.frame()  # the lens shift follows the panels' layout, drawn once
        same_document(other.app.posing.state, app.posing.state)
        assert other.app.camera == app.camera and other.app.view.wireframe
        assert np.allclose(other.app.posing.applied(), app.posing.applied())
    finally:
        other.close()


def test_bad_session_files_show_an_error_and_keep_the_work(host, tmp_path):
    app = host.app
    posed(app)
    state = app.posing.state
    (tmp_path / "x.json").write_text('{"weights": {}}')
    (tmp_path / "y.json").write_text(
        json.dumps({"blendatten_session": 1, "model": None, "state": {"sliders": {"nope": 1}}})
    )
    for name, message in (
        ("x.json", "not a blendatten session"),
        ("y.json", "unknown target name"),
        ("z.json", "no such file"),
    ):
        assert not app.files.open_session(tmp_path / name)
        assert app.files.question is not None  # unsaved work: asks first
        app.files.answer("discard")
        assert message in app.error
        assert app.posing.state is state  # nothing lost
        host.frame()  # the error popup draws
        app.error = ""


def test_poses_selections_exports_and_screenshots(host, tmp_path):
    app = host.app
    posed(app)
    applied = app.posing.applied().copy()
    assert app.files.save_pose(tmp_path / "pose.json") and app.files.save_selection(
        tmp_path / "sel.json"
    )
    for suffix in (".obj", ".ply", ".glb", ".stl", ".off"):
        assert (
            app.files.export_mesh(tmp_path / f"posed{suffix}")
            and (tmp_path / f"posed{suffix}").stat().st_size > 1000
        )
    assert (
        not app.files.export_mesh(tmp_path / "posed.fbx")
        and "the posed mesh is written as" in app.error
    )
    app.files.save_screenshot(tmp_path / "shot.png")
    host.frame()
    from blendatten_app.images import load_png

    assert load_png(tmp_path / "shot.png").shape == (800, 1280, 3)
    app.action_clear_selection()
    assert (
        app.files.load_selection(tmp_path / "sel.json")
        and app.posing.state.selection.vertices.size == 7
    )
    app.action_toggle_attenuation()  # release
    app.edit(lambda s: edits.replace(s, sliders=np.zeros_like(s.sliders)))
    assert app.files.load_pose(tmp_path / "pose.json")
    assert np.allclose(app.posing.state.sliders, applied)


def test_dropped_files_open_by_kind(host, tmp_path):
    app = host.app
    posed(app)
    app.files.save_selection(tmp_path / "sel.json")
    app.files.save_session(tmp_path / "session.json")
    from blendatten_core.io import write_glb

    write_glb(tmp_path / "rig.glb", default_model())
    app.action_clear_selection()
    app.files.dropped([str(tmp_path / "sel.json")])
    assert app.posing.state.selection.vertices.size == 7
    app.files.dropped([str(tmp_path / "rig.glb")])
    assert app.files.question is not None and app.files.source.model is None  # unsaved: asks first
    app.files.answer("discard")
    assert (
        app.files.source.model == str((tmp_path / "rig.glb").resolve())
        and not app.posing.state.selection
    )
    app.files.dropped([str(tmp_path / "session.json")])
    assert app.files.session_path == tmp_path / "session.json" and app.posing.state.engaged
    host.frame()


def test_the_file_prompt(host, tmp_path):
    """Without a system file dialog the app asks in a prompt of its own."""
    from gui_driver import Driver

    driver = Driver(host)
    app = host.app
    posed(app)
    driver.key("s", ctrl=True)  # never saved: asks where
    assert app.files.prompt is not None
    target = tmp_path / "asked.json"
    driver.key("a", ctrl=True)
    driver.type_text(str(target))
    from imgui_bundle import imgui

    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, True))
    driver.frames(1, lambda io: io.add_key_event(imgui.Key.enter, False))
    assert target.exists() and app.files.session_path == target and not app.files.unsaved


@pytest.mark.parametrize(
    "edit",
    [
        "slider",
        "selection",
        "axes",
        "vertex axes",
        "alpha",
        "engage",
        "release",
        "options",
        "lock",
        "pose",
    ],
)
def test_undo_and_redo_restore_every_kind_of_edit(host, edit, tmp_path):
    app = host.app
    face = app.posing.model
    app.edit(edits.set_selection, Selection.from_vertices([3, 4]))
    app.action_toggle_attenuation()
    if edit == "release":
        app.edit(edits.set_slider, face, 0, 0.7)
    before = app.posing.state
    action = {
        "slider": lambda: app.edit(edits.set_slider, face, 5, 0.4, merge="slider 5"),
        "selection": lambda: app.action_grow_selection(),
        "axes": lambda: app.action_toggle_axis("x"),
        "vertex axes": lambda: app.edit(edits.set_vertex_axes, 3, "y"),
        "alpha": lambda: app.edit(edits.set_alpha, 42.0, merge="alpha"),
        "engage": lambda: (app.action_toggle_attenuation(), app.action_toggle_attenuation()),
        "release": lambda: app.action_toggle_attenuation(),
        "options": lambda: app.edit(edits.set_options, free_mode="used", bounds=True),
        "lock": lambda: app.edit(edits.toggle_lock, 2),
        "pose": lambda: (
            app.files.save_pose(tmp_path / "p.json"),
            app.files.load_pose(tmp_path / "p.json"),
        ),
    }[edit]
    action()
    after = app.posing.state
    assert after is not before
    while app.posing.state is not before:
        assert app.history.can_undo
        app.action_undo()
    assert app.posing.state is before  # the exact state, not a copy
    while app.history.can_redo:
        app.action_redo()
    assert app.posing.state is after


def test_autosave_is_debounced_and_removed_on_a_clean_exit(tmp_path):
    from blendatten_app.gui.autosave import Autosave

    first, second = object(), object()
    autosave = Autosave(first, folder=tmp_path, delay=0.0)
    autosave.changed(first)
    assert not autosave.due()  # nothing changed yet
    autosave.changed(second)
    assert autosave.due()
    autosave.save({"blendatten_session": 1}, second)
    assert autosave.path.exists() and not autosave.due()
    autosave.changed(second)
    assert not autosave.due()
    autosave.close(keep=False)
    assert not autosave.path.exists() and not list(tmp_path.iterdir())


def window(scenario, display, state_dir, *extra):
    env = {
        **os.environ,
        "DISPLAY": display,
        "BLENDATTEN_STATE_DIR": str(state_dir),
        "BLENDATTEN_AUTOSAVE_DELAY": "0",
    }
    return subprocess.run([sys.executable, str(HERE / "gui_scenarios.py"), scenario, *map(str, extra)],
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip


def test_save_quit_relaunch_reload(xvfb_display, tmp_path):
    session = tmp_path / "work.json"
    first = window("save_and_quit", xvfb_display, tmp_path, session)
    assert first.returncode == 0 and "scenario passed" in first.stdout, first.stderr[-3000:]
    assert not list((tmp_path / "autosave").glob("*.json"))  # saved: nothing to recover
    second = window("reload", xvfb_display, tmp_path, session)
    assert second.returncode == 0 and "scenario passed" in second.stdout, second.stderr[-3000:]


def test_a_killed_process_leaves_an_autosave_that_reloads(xvfb_display, tmp_path):
    expected = tmp_path / "expected.json"
    crashed = window("crash", xvfb_display, tmp_path, expected)
    assert crashed.returncode == -signal.SIGKILL, crashed.stderr[-3000:]
    assert len(list((tmp_path / "autosave").glob("*.json"))) == 1
    recovered = window("recover", xvfb_display, tmp_path, expected)
    assert recovered.returncode == 0 and "scenario passed" in recovered.stdout, recovered.stderr[
        -3000:
    ]


def test_closing_with_unsaved_changes_asks_first(xvfb_display, tmp_path):
    result = window("unsaved_quit", xvfb_display, tmp_path)
    assert result.returncode == 0 and "scenario passed" in result.stdout, result.stderr[-3000:]


def test_the_session_option_reopens_a_session(xvfb_display, tmp_path, host):
    app = host.app
    posed(app)
    app.files.save_session(tmp_path / "work.json")
    env = {**os.environ, "DISPLAY": xvfb_display, "BLENDATTEN_STATE_DIR": str(tmp_path)}
    command = [
        sys.executable,
        "-m",
        "blendatten_app.cli",
        "--session",
        str(tmp_path / "work.json"),
        "--frames",
        "3",
        "--screenshot",
        str(tmp_path / "s.png"),
    ]
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    from blendatten_app.images import load_png

    image = load_png(tmp_path / "s.png").astype(int)
    default = subprocess.run(
        [*command[:3], "--frames", "3", "--screenshot", str(tmp_path / "d.png")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert default.returncode == 0
    assert (
        np.abs(image - load_png(tmp_path / "d.png").astype(int)).mean() > 1.0
    )  # the session's pose and view, not the default


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda obj: obj["state"].update(alpha=-1), "alpha must be >= 0"),
        (lambda obj: obj["state"].update(alpha="nan"), "alpha must be >= 0"),
        (lambda obj: obj["camera"].update(distance="far"), "malformed session"),
        (lambda obj: obj["camera"].update(target=[0, 1]), "3 finite numbers"),
        (lambda obj: obj["camera"].update(distance=float("nan")), "finite"),
        (lambda obj: obj["state"].update(pins=[1, 99999]), "pins must be vertex indices"),
        (lambda obj: obj["state"].update(pins="all"), "pins must be vertex indices"),
        (lambda obj: obj["state"].update(pins=[True]), "pins must be vertex indices"),
    ],
)
def test_malformed_sessions_are_refused_whole(host, tmp_path, change, message):
    app = host.app
    posed(app)
    app.files.save_session(tmp_path / "s.json")
    obj = json.loads((tmp_path / "s.json").read_text())
    change(obj)
    (tmp_path / "bad.json").write_text(json.dumps(obj))
    state, camera = app.posing.state, app.camera
    assert not app.files.open_session(tmp_path / "bad.json")
    assert message in app.error
    assert app.posing.state is state and app.camera == camera  # nothing half loaded
    host.frame()


def test_infinite_alpha_with_bounds_from_a_session_never_breaks_the_solve(host):
    app = host.app
    posed(app)
    app.edit(edits.set_alpha, float("inf"))
    applied = app.posing.applied()  # bounds are set aside for a = inf
    assert np.isfinite(applied).all()
    app.edit(edits.set_alpha, 50.0)
    app.posing.applied()
    app.action_undo()
    assert np.isfinite(app.posing.applied()).all()


def test_a_still_brush_changes_nothing(host):
    from gui_driver import Driver

    driver, app = Driver(host), host.app
    driver.key("b")
    app.set_view(brush_radius=0.02)
    face = app.posing.model
    centre = app.scene.renderer.positions[
        examples.most_moved_vertices(face, "cheekSquintLeft", 1)
    ].astype(float)
    x, y = app.camera.project(centre, *app.size)[0]
    driver.move(x, y)
    driver.move(x, y)
    driver.press()
    painted = app.posing.state
    assert painted.selection
    driver.frames(5)  # the button held, the mouse still
    assert app.posing.state is painted  # no new state: no re-solve, no autosave
    driver.release()
