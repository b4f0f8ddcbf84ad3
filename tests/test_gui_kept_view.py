"""A still 3D view is kept and copied, not drawn again; anything it shows that changes draws it
again, and the copy is the view itself, to the pixel."""

from dataclasses import replace

import numpy as np
import pytest
from blendatten_app.gui import state as edits
from gui_driver import Driver

from blendatten_core import Selection, examples
from blendatten_core.resources import default_model


@pytest.fixture(params=["cpu", "gpu"])
def host(request, monkeypatch):
    """The posing tool on the embedded face, its poses blended on the CPU or by the GPU's
    compute shaders (on llvmpipe here): what the GPU writes into the buffers counts too."""
    from blendatten_app.gui.window import HeadlessHost

    monkeypatch.setenv("BLENDATTEN_POSE_DEVICE", request.param)
    host = HeadlessHost(default_model(), size=(640, 480))
    assert host.app.scene.renderer.pose_device == request.param
    yield host
    host.close()


def count_draws(app) -> list:
    """A list that grows by one for each time a renderer of the scene draws the mesh."""
    draws = []
    scene = app.scene
    for renderer in (scene.renderer, scene.uncorrected):
        draw = renderer.draw

        def counted(*args, draw=draw, **kwargs):
            draws.append(1)
            return draw(*args, **kwargs)

        renderer.draw = counted
    return draws


def view_image(host) -> np.ndarray:
    """The 3D view of the frame just drawn, before imgui drew over it (the status bar's timings
    change from frame to frame)."""
    return host.app.last_view


@pytest.fixture(autouse=True)
def keep_the_views(host):
    """Each frame's 3D view read back as ``app.last_view``, before imgui draws over it."""
    from blendatten_app.renderer import read_pixels

    app = host.app
    draw = app.draw

    def draw_and_read(framebuffer, size):
        draw(framebuffer, size)
        app.last_view = read_pixels(framebuffer, size)

    app.draw = draw_and_read


def redrawn_image(host) -> np.ndarray:
    """The view as it is, drawn afresh (none kept)."""
    host.app.scene.forget_view()
    host.frame()
    return view_image(host)


def settle(host, frames: int = 3) -> np.ndarray:
    for _ in range(frames):
        host.frame()
    return view_image(host)


def test_a_still_view_is_copied_into_the_frames_that_follow(host):
    app = host.app
    driver = Driver(host)
    draws = count_draws(app)
    still = settle(host)
    assert len(draws) == 2  # drawn, drawn again and kept, then copied
    # Hovering over the panels, the mouse moving: imgui redraws, the mesh is not drawn.
    for x in range(20, 200, 20):
        driver.move(x, 200)
        driver.frames(1)
    assert len(draws) == 2
    copied = view_image(host)
    assert np.array_equal(copied, still)
    assert np.array_equal(copied, redrawn_image(host))


def eyelid(app):
    case = examples.eyelid_case(app.posing.model)
    app.edit(lambda s: edits.replace(s, sliders=case.w_ref.copy()))
    app.edit(edits.set_selection, case.selection)
    return case


def engage(app):
    case = eyelid(app)
    app.action_toggle_attenuation()
    app.edit(lambda s: edits.replace(s, sliders=case.w_slider.copy()))


def move_slider(app):
    app.edit(edits.set_slider, app.posing.model, 0, 0.8)


def select(app):
    app.edit(edits.set_selection, Selection.from_vertices(np.arange(0, 4000, 7)))


def orbit(app):
    app.camera = replace(app.camera, yaw=app.camera.yaw + 25.0)


def hide_an_eye(app):
    visible = list(app.view.part_visible)
    visible[1] = False
    app.set_view(part_visible=tuple(visible))


def open_another_face(app):
    from blendatten_app.gui.session import Source
    from rigs import head_model

    app.set_model(head_model(), Source(model="head.obj"))


def nothing(app):
    pass


def hold_space(app):
    from imgui_bundle import imgui

    imgui.get_io().add_key_event(imgui.Key.space, True)  # read by the next frame


#: name: (what comes before, settled, the change)
CHANGES = {
    "a slider": (nothing, move_slider),
    "the selection": (nothing, select),
    "the camera": (nothing, orbit),
    "the heat map": (move_slider, lambda app: app.set_view(heat_map=True)),
    "the wireframe": (nothing, lambda app: app.set_view(wireframe=True)),
    "the markers": (select, lambda app: app.set_view(markers=False)),
    "a part hidden": (nothing, hide_an_eye),
    "engaging": (eyelid, lambda app: (app.action_toggle_attenuation(), move_slider(app))),
    "the split view": (engage, lambda app: app.set_view(split=True)),
    "the ghost": (engage, lambda app: app.set_view(ghost=True)),
    "the uncorrected pose held": (engage, hold_space),
    "another model": (nothing, open_another_face),
}


@pytest.mark.parametrize("change", CHANGES)
def test_each_thing_the_view_shows_draws_it_again_when_it_changes(host, change):
    app = host.app
    prepare, make = CHANGES[change]
    prepare(app)
    before = settle(host)
    draws = count_draws(app)
    make(app)
    draws = draws if change != "another model" else count_draws(app)  # its new renderers
    host.frame()
    per_view = len(draws)  # one renderer, or two side by side
    assert per_view
    shown = view_image(host)
    assert not np.array_equal(shown, before)  # the change shows
    assert np.array_equal(shown, redrawn_image(host))
    # Still again: drawn once more and kept, then copied; the same pixels.
    count = len(draws)
    assert np.array_equal(settle(host, 4), shown)
    assert len(draws) - count == per_view


def test_the_view_drawn_for_another_size_is_not_copied(host):
    settle(host)
    host.size = (800, 480)
    host.framebuffer = host.ctx.simple_framebuffer(host.size, components=4)
    host.frame()
    shown = view_image(host)
    assert shown.shape[:2] == (480, 800)
    assert np.array_equal(shown, redrawn_image(host))
